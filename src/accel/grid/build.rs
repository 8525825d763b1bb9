//! Filling a grid in parallel without locks, the sort-middle way of Ize et al. 2006
//! (reference 7.1): each task buckets its share of the triangles by slab (a range of z
//! layers, aligned to macrocells), then each slab counts, places and flags its own cells,
//! which no other task writes.

use rayon::prelude::*;

use super::macrocells::{Macrocells, MACRO};
use super::overlap::may_overlap;
use super::resolution::Shape;
use crate::error::{try_vec, Error, Result};
use crate::math::{Aabb, Vec3};

/// Cell lists in compressed rows: cell `c` holds `items[start[c]..start[c + 1]]`.
pub(super) struct Cells {
    pub(super) start: Vec<u32>,
    pub(super) items: Vec<u32>,
    pub(super) macrocells: Macrocells,
    /// Sum over cells of one step plus one test per block of eight triangles: the grid's
    /// cost under the shared SAH model, before weighting by a cell's area.
    pub(super) cost_sum: f64,
}

/// Triangles per bucketing task: enough work to amortise a task, small enough to balance.
const CHUNK: usize = 16 * 1024;

/// Fills the cells of `shape` with the triangles `live` of `tris`, by bounds or, with
/// `overlap`, only where the triangle itself reaches a cell.
pub(super) fn fill(
    shape: &Shape,
    tris: &[[Vec3; 3]],
    live: &[u32],
    overlap: bool,
) -> Result<Cells> {
    let [nx, ny, nz] = shape.dims;
    let layer = nx as usize * ny as usize;
    // Slabs of whole macrocell layers: a few per thread, so that slabs of uneven density
    // still balance.
    let macro_layers = nz.div_ceil(MACRO);
    let slabs = (rayon::current_num_threads() * 4).clamp(1, macro_layers as usize);
    let per_slab = macro_layers.div_ceil(slabs as u32) * MACRO;
    let slabs = nz.div_ceil(per_slab) as usize;
    let slab_of = |z: u32| (z / per_slab) as usize;
    let range = |t: u32| shape.cell_range(&bounds(&tris[t as usize]));

    // 1. Bucket: each task lists its triangles per slab they reach.
    let buckets: Vec<Vec<Vec<u32>>> = live
        .par_chunks(CHUNK)
        .map(|chunk| {
            let mut b: Vec<Vec<u32>> = vec![Vec::new(); slabs];
            for &t in chunk {
                let (lo, hi) = range(t);
                for slab in &mut b[slab_of(lo[2])..=slab_of(hi[2])] {
                    slab.push(t);
                }
            }
            b
        })
        .collect();

    // 2. Each slab lists its (cell, triangle) pairs and counts its cells.
    let mut start: Vec<u32> = try_vec(shape.cells() + 1)?;
    start.resize(shape.cells() + 1, 0);
    let pairs: Vec<Result<Vec<(u32, u32)>>> = start[..shape.cells()]
        .par_chunks_mut(per_slab as usize * layer)
        .enumerate()
        .map(|(s, counts)| {
            let z0 = s as u32 * per_slab;
            let z1 = (z0 + per_slab).min(nz) - 1;
            let base = z0 as usize * layer;
            let n: usize = buckets.iter().map(|b| b[s].len()).sum();
            let mut out: Vec<(u32, u32)> = try_vec(n * 2)?;
            for &t in buckets.iter().flat_map(|b| b[s].iter()) {
                let (lo, hi) = range(t);
                let several = lo != hi;
                for z in lo[2].max(z0)..=hi[2].min(z1) {
                    for y in lo[1]..=hi[1] {
                        for x in lo[0]..=hi[0] {
                            if overlap
                                && several
                                && !may_overlap(
                                    &tris[t as usize],
                                    shape.center([x, y, z]),
                                    shape.cell * 0.5,
                                )
                            {
                                continue;
                            }
                            let c = shape.index([x, y, z]) - base;
                            counts[c] += 1;
                            if out.len() == out.capacity() {
                                out.try_reserve(out.len())?;
                            }
                            out.push((c as u32, t));
                        }
                    }
                }
            }
            Ok(out)
        })
        .collect();
    let pairs: Vec<Vec<(u32, u32)>> = pairs.into_iter().collect::<Result<_>>()?;

    // 3. Offsets of the slabs, then each slab places its items and flags its macrocells.
    let total: u64 = pairs.iter().map(|p| p.len() as u64).sum();
    if total >= u32::MAX as u64 {
        return Err(Error::out_of_memory(
            "a grid object holds fewer than 2^32 triangle references",
        ));
    }
    let mut items: Vec<u32> = try_vec(total as usize)?;
    items.resize(total as usize, 0);
    let mut macrocells = Macrocells::new(shape)?;
    let mut item_slices = Vec::with_capacity(slabs);
    let mut rest = items.as_mut_slice();
    let mut offset = 0u32;
    for p in &pairs {
        let (mine, tail) = rest.split_at_mut(p.len());
        item_slices.push((offset, mine));
        offset += p.len() as u32;
        rest = tail;
    }
    let macro_per_slab = macrocells.per_layer() * (per_slab / MACRO) as usize;
    let cost_sum = start[..shape.cells()]
        .par_chunks_mut(per_slab as usize * layer)
        .zip(item_slices.into_par_iter())
        .zip(pairs.par_iter())
        .zip(macrocells.full.par_chunks_mut(macro_per_slab))
        .enumerate()
        .map(|(s, (((counts, (offset, items)), pairs), full))| {
            let mut cursor: Vec<u32> = Vec::with_capacity(counts.len());
            let mut at = offset;
            let mut blocks = 0u64;
            for (c, n) in counts.iter_mut().enumerate() {
                let k = *n;
                *n = at;
                cursor.push(at - offset);
                at += k;
                if k != 0 {
                    blocks += k.div_ceil(8) as u64;
                    full[macrocells_local(shape, s as u32 * per_slab, c)] = 1;
                }
            }
            for &(c, t) in pairs {
                let i = &mut cursor[c as usize];
                items[*i as usize] = t;
                *i += 1;
            }
            (counts.len() as u64 + blocks) as f64
        })
        .sum();
    start[shape.cells()] = total as u32;
    Ok(Cells {
        start,
        items,
        macrocells,
        cost_sum,
    })
}

/// Index, within its slab's macrocells, of the macrocell of local cell `c` of the slab that
/// starts at layer `z0`.
#[inline]
fn macrocells_local(shape: &Shape, z0: u32, c: usize) -> usize {
    let [nx, ny, _] = shape.dims;
    let x = (c % nx as usize) as u32;
    let y = ((c / nx as usize) % ny as usize) as u32;
    let z = (c / (nx as usize * ny as usize)) as u32 + z0;
    let (mx, my) = (nx.div_ceil(MACRO) as usize, ny.div_ceil(MACRO) as usize);
    let mz_local = ((z - z0) / MACRO) as usize;
    (x / MACRO) as usize + mx * ((y / MACRO) as usize + my * mz_local)
}

#[inline(always)]
pub(super) fn bounds(t: &[Vec3; 3]) -> Aabb {
    Aabb::new(t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]))
}
