//! Filling a grid in parallel without locks, the sort-middle way of Ize et al. 2006
//! (reference 7.1): each task buckets its share of the triangles by slab (a range of z
//! layers, aligned to macrocells), then each slab clears, counts, flags and places its own
//! cells, which no other task writes. A rebuild clears only the cells of the macrocells the
//! last frame filled.

use rayon::prelude::*;

use super::macrocells::{Macrocells, MACRO};
use super::overlap::may_overlap;
use super::resolution::{CellRange, Shape};
use crate::accel::kernels::is_degenerate;
use crate::error::{try_refill as refill, Error, Result};
use crate::geometry::TriangleMesh;
use crate::math::{Aabb, Vec3};

/// Where a cell's triangles lie in `Cells::items`. A cell outside every full macrocell has
/// `count` 0 and a `start` left from an earlier frame (never read).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Run {
    pub(super) start: u32,
    pub(super) count: u32,
}

/// The cells' lists: cell `c` holds `items[runs[c].start..][..runs[c].count]`.
pub(super) struct Cells {
    pub(super) runs: Vec<Run>,
    pub(super) items: Vec<u32>,
    pub(super) macrocells: Macrocells,
    /// Sum over cells of one step plus one test per block of eight triangles: the grid's
    /// cost under the shared SAH model, before weighting by a cell's area.
    pub(super) cost_sum: f64,
}

/// Triangles per bucketing task: enough work to amortise a task, small enough to balance.
pub(super) const CHUNK: usize = 8 * 1024;

/// Memory a rebuild reuses from the grid it replaces (reference 7.1: no allocation frame
/// to frame): each vector is resized, never shrunk.
#[derive(Default)]
pub(super) struct Scratch {
    pub(super) runs: Vec<Run>,
    pub(super) items: Vec<u32>,
    pub(super) full: Vec<u8>,
    /// The cell counts `runs` and `full` were last filled for: with the same, only the
    /// cells of full macrocells need clearing (reference 7.1).
    pub(super) dims: [u32; 3],
    ranges: Vec<CellRange>,
    /// Per bucketing task, per slab: the triangles reaching the slab.
    buckets: Vec<Vec<Vec<u32>>>,
}

impl Scratch {
    pub(super) fn memory_bytes(&self) -> usize {
        let buckets: usize = self
            .buckets
            .iter()
            .flat_map(|b| b.iter().map(|v| v.capacity() * 4))
            .sum();
        self.ranges.capacity() * std::mem::size_of::<CellRange>() + buckets
    }
}

/// Copies the triangles of `mesh` into `tris` and fills the cells of `shape` with those
/// that have area, by bounds or, with `overlap`, only where the triangle itself reaches a
/// cell, in the memory of `scratch`. One pass over the triangles copies them and buckets
/// them by slab; then two over each slab's, count and place, with nothing locked and
/// nothing written twice. Also returns the bounds of the triangles with area.
pub(super) fn fill(
    shape: &Shape,
    mesh: &TriangleMesh,
    tris: &mut Vec<[Vec3; 3]>,
    overlap: bool,
    mut scratch: Scratch,
) -> Result<(Cells, Scratch, Aabb)> {
    let [nx, ny, nz] = shape.dims;
    let layer = nx as usize * ny as usize;
    // Slabs of whole macrocell layers: a few per thread, so that slabs of uneven density
    // still balance.
    let macro_layers = nz.div_ceil(MACRO);
    let slabs = (rayon::current_num_threads() * 4).clamp(1, macro_layers as usize);
    let per_slab = macro_layers.div_ceil(slabs as u32) * MACRO;
    let slabs = nz.div_ceil(per_slab) as usize;
    // The slab of each layer (a table: a division per triangle costs more).
    let slab_of: Vec<u16> = (0..nz).map(|z| (z / per_slab) as u16).collect();

    // 1. Each task copies its triangles, computes the cell ranges of those with area (the
    //    others are never hit: they stay out of the cells) and lists them per slab they reach.
    let mut ranges = std::mem::take(&mut scratch.ranges);
    refill(&mut ranges, mesh.len(), [0; 6])?;
    let mut buckets = std::mem::take(&mut scratch.buckets);
    let tasks = mesh.len().div_ceil(CHUNK);
    buckets.resize_with(tasks, Vec::new);
    for b in &mut buckets {
        b.resize_with(slabs, Vec::new);
        b.iter_mut().for_each(Vec::clear);
    }
    // The copies go straight into `tris`' memory (filling it first would write it twice).
    tris.clear();
    tris.try_reserve(mesh.len())?;
    let copies = &mut tris.spare_capacity_mut()[..mesh.len()];
    let bounds = ranges
        .par_chunks_mut(CHUNK)
        .zip(copies.par_chunks_mut(CHUNK))
        .zip(buckets.par_iter_mut())
        .enumerate()
        .map(|(chunk, ((ranges, tris), b))| -> Result<Aabb> {
            let mut bounds = Aabb::EMPTY;
            for (j, (r, slot)) in ranges.iter_mut().zip(tris).enumerate() {
                let t = (chunk * CHUNK + j) as u32;
                // Worked on from registers, then stored: reading back the stored copy would
                // stall on store forwarding.
                let tri = mesh.triangle(t);
                slot.write(tri);
                if is_degenerate(&tri) {
                    continue;
                }
                bounds = bounds.union(self::bounds(&tri));
                let range = shape.cell_range(&tri);
                *r = range;
                let (s0, s1) = (slab_of[range[2] as usize], slab_of[range[5] as usize]);
                for slab in &mut b[s0 as usize..=s1 as usize] {
                    if slab.len() == slab.capacity() {
                        slab.try_reserve(slab.len().max(64))?;
                    }
                    slab.push(t);
                }
            }
            Ok(bounds)
        })
        .try_reduce(|| Aabb::EMPTY, |a, b| Ok(a.union(b)))?;
    // SAFETY: the pass wrote every one of the first `mesh.len()` slots (each iteration writes
    // its slot before anything else).
    unsafe { tris.set_len(mesh.len()) };
    let (ranges_ref, buckets_ref) = (&ranges, &buckets);
    let tris = &tris[..];

    let slabs_of = Slabs {
        shape,
        tris,
        ranges: ranges_ref,
        buckets: buckets_ref,
        per_slab,
        overlap,
    };

    // 2. Each slab clears the cells its last frame filled (those of the macrocells then
    //    full: the others hold nothing), then counts its cells' triangles and flags their
    //    macrocells. Only when the cell counts changed is everything cleared.
    let mdims = shape.dims.map(|d| d.div_ceil(MACRO));
    let macro_count = mdims.iter().map(|&d| d as usize).product();
    let (mut runs, mut full) = (
        std::mem::take(&mut scratch.runs),
        std::mem::take(&mut scratch.full),
    );
    let same = scratch.dims == shape.dims && runs.len() == shape.cells();
    if !same {
        refill(&mut runs, shape.cells(), Run::default())?;
        refill(&mut full, macro_count, 0)?;
    }
    let slab_cells = per_slab as usize * layer;
    let macro_per_slab = mdims[0] as usize * mdims[1] as usize * (per_slab / MACRO) as usize;
    let blocks_of = Macroblocks { shape, mdims };
    let totals: Vec<u64> = runs
        .par_chunks_mut(slab_cells)
        .zip(full.par_chunks_mut(macro_per_slab))
        .enumerate()
        .map(|(s, (runs, full))| {
            if same {
                blocks_of.each_full_cell(full, runs.len(), |c| runs[c].count = 0);
                full.fill(0);
            }
            let mut n = 0u64;
            slabs_of.each_cell(s, |c, m, _| {
                runs[c].count += 1;
                full[m] = 1;
                n += 1;
            });
            n
        })
        .collect();
    let total: u64 = totals.iter().sum();
    if total >= u32::MAX as u64 {
        return Err(Error::out_of_memory(
            "a grid object holds fewer than 2^32 triangle references",
        ));
    }

    // 3. Each slab gives the cells of its full macrocells their runs in its own range of
    //    `items` (each run's end first), then places its items from the ends down, so that
    //    each end becomes its run's start.
    let mut items = std::mem::take(&mut scratch.items);
    items.clear();
    items.try_reserve(total as usize)?;
    items.resize(total as usize, 0);
    let mut item_slices = Vec::with_capacity(slabs);
    let (mut rest, mut offset) = (items.as_mut_slice(), 0u32);
    for &n in &totals {
        let (mine, tail) = rest.split_at_mut(n as usize);
        item_slices.push((offset, mine));
        offset += n as u32;
        rest = tail;
    }
    let blocks: u64 = runs
        .par_chunks_mut(slab_cells)
        .zip(item_slices.into_par_iter())
        .zip(full.par_chunks(macro_per_slab))
        .enumerate()
        .map(|(s, ((runs, (offset, items)), full))| {
            let mut at = offset;
            let mut blocks = 0u64;
            blocks_of.each_full_cell(full, runs.len(), |c| {
                let r = &mut runs[c];
                at += r.count;
                r.start = at;
                blocks += r.count.div_ceil(8) as u64;
            });
            slabs_of.each_cell(s, |c, _, t| {
                runs[c].start -= 1;
                items[(runs[c].start - offset) as usize] = t;
            });
            blocks
        })
        .sum();
    let cells = Cells {
        runs,
        items,
        macrocells: Macrocells { dims: mdims, full },
        cost_sum: (shape.cells() as u64 + blocks) as f64,
    };
    let scratch = Scratch {
        ranges,
        buckets,
        dims: shape.dims,
        ..Scratch::default()
    };
    Ok((cells, scratch, bounds))
}

/// What the passes over one slab's triangles share.
struct Slabs<'a> {
    shape: &'a Shape,
    tris: &'a [[Vec3; 3]],
    ranges: &'a [CellRange],
    buckets: &'a [Vec<Vec<u32>>],
    per_slab: u32,
    overlap: bool,
}

impl Slabs<'_> {
    /// `visit(cell, macrocell, triangle)` for each cell of slab `s` each of its triangles
    /// reaches, cells and macrocells numbered from the slab's first; the same calls in the
    /// same order every time.
    #[inline(always)]
    fn each_cell(&self, s: usize, mut visit: impl FnMut(usize, usize, u32)) {
        let shape = self.shape;
        let z0 = s as u32 * self.per_slab;
        let z1 = (z0 + self.per_slab).min(shape.dims[2]);
        let (nx, layer) = (
            shape.dims[0] as usize,
            shape.dims[0] as usize * shape.dims[1] as usize,
        );
        let base = z0 as usize * layer;
        let mx = shape.dims[0].div_ceil(MACRO) as usize;
        let mlayer = mx * shape.dims[1].div_ceil(MACRO) as usize;
        let m = |x: usize, y: usize, z: usize| {
            let (x, y, z) = (
                x / MACRO as usize,
                y / MACRO as usize,
                (z - z0 as usize) / MACRO as usize,
            );
            x + mx * y + mlayer * z
        };
        for bucket in self.buckets {
            for &t in &bucket[s] {
                let r = self.ranges[t as usize];
                // Exclusive bounds, z cut to the slab: plain counted loops (inclusive ranges
                // and iterator adaptors cost a check per step).
                let (x0, x1) = (r[0] as usize, r[3] as usize + 1);
                let (y0, y1) = (r[1] as usize, r[4] as usize + 1);
                let za = (r[2] as u32).max(z0) as usize;
                let zb = (r[5] as u32 + 1).min(z1) as usize;
                let single = x1 - x0 == 1 && y1 - y0 == 1 && r[2] == r[5];
                if single {
                    visit(za * layer - base + y0 * nx + x0, m(x0, y0, za), t);
                    continue;
                }
                let tri = &self.tris[t as usize];
                for z in za..zb {
                    for y in y0..y1 {
                        let row = z * layer - base + y * nx;
                        for x in x0..x1 {
                            if self.overlap {
                                let c = [x as u32, y as u32, z as u32];
                                if !may_overlap(tri, shape.center(c), shape.cell * 0.5) {
                                    continue;
                                }
                            }
                            visit(row + x, m(x, y, z), t);
                        }
                    }
                }
            }
        }
    }
}

/// The cells of a slab's macrocells.
struct Macroblocks<'a> {
    shape: &'a Shape,
    mdims: [u32; 3],
}

impl Macroblocks<'_> {
    /// `visit(cell)` for each cell of each macrocell flagged in `full` (the flags of one slab
    /// of `cells` cells), macrocell by macrocell, cells numbered from the slab's first.
    #[inline(always)]
    fn each_full_cell(&self, full: &[u8], cells: usize, mut visit: impl FnMut(usize)) {
        let [nx, ny, _] = self.shape.dims.map(|d| d as usize);
        let nz = cells / (nx * ny);
        let (mx, my) = (self.mdims[0] as usize, self.mdims[1] as usize);
        let m = MACRO as usize;
        for (i, _) in full.iter().enumerate().filter(|(_, &f)| f != 0) {
            let (bx, by, bz) = (i % mx * m, i / mx % my * m, i / (mx * my) * m);
            for z in bz..(bz + m).min(nz) {
                for y in by..(by + m).min(ny) {
                    let row = (z * ny + y) * nx;
                    for x in bx..(bx + m).min(nx) {
                        visit(row + x);
                    }
                }
            }
        }
    }
}

#[inline(always)]
pub(super) fn bounds(t: &[Vec3; 3]) -> Aabb {
    Aabb::new(t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]))
}
