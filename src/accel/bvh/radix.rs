//! Parallel LSD radix sort of (key, value) pairs by a 32-bit key, 8 bits per pass: each pass
//! counts digits per chunk in parallel, turns the counts into per-chunk output offsets, and
//! scatters every chunk in parallel into its own disjoint slots. Passes whose digit is the
//! same for every key are skipped. Stable, O(N) per pass.

use rayon::prelude::*;

use crate::error::{try_vec, Result};

const CHUNK: usize = 1 << 14;

struct Out(*mut (u32, u32));
unsafe impl Send for Out {}
unsafe impl Sync for Out {}
impl Out {
    /// A method, so closures capture the whole (Sync) wrapper rather than its raw field.
    fn at(&self, i: usize) -> *mut (u32, u32) {
        // SAFETY: callers stay within the buffer (see the scatter below).
        unsafe { self.0.add(i) }
    }
}

/// Sorts `v` by `.0`, stably; fails only with `OutOfMemory`, leaving `v` as it was. Runs on
/// the current rayon pool.
pub(crate) fn sort_by_key(v: &mut Vec<(u32, u32)>) -> Result<()> {
    let n = v.len();
    if n < 2 {
        return Ok(());
    }
    let mut tmp: Vec<(u32, u32)> = try_vec(n)?;
    tmp.resize(n, (0, 0));
    let chunks = n.div_ceil(CHUNK);
    let mut counts: Vec<[usize; 256]> = try_vec(chunks)?;
    let mut offsets: Vec<[usize; 256]> = try_vec(chunks)?;
    for pass in 0..4 {
        let shift = 8 * pass;
        let digit = |k: u32| ((k >> shift) & 0xFF) as usize;
        v.par_chunks(CHUNK)
            .map(|c| {
                let mut h = [0usize; 256];
                for &(k, _) in c {
                    h[digit(k)] += 1;
                }
                h
            })
            .collect_into_vec(&mut counts);
        let mut total = [0usize; 256];
        for h in &counts {
            for d in 0..256 {
                total[d] += h[d];
            }
        }
        if total.contains(&n) {
            continue; // every key has the same digit: the order is unchanged
        }
        // offsets[c][d]: where chunk c writes its first key with digit d.
        let mut start = [0usize; 256];
        let mut acc = 0;
        for d in 0..256 {
            start[d] = acc;
            acc += total[d];
        }
        offsets.clear();
        offsets.extend(counts.iter().map(|h| {
            let o = start;
            for d in 0..256 {
                start[d] += h[d];
            }
            o
        }));
        let out = Out(tmp.as_mut_ptr());
        v.par_chunks(CHUNK)
            .zip(offsets.par_iter())
            .for_each(|(c, o)| {
                let mut o = *o;
                for &e in c {
                    let d = digit(e.0);
                    // SAFETY: offsets partition 0..n into disjoint ranges per (chunk, digit), and
                    // each chunk writes exactly its count of each digit, so every slot is written
                    // once and within bounds.
                    unsafe { out.at(o[d]).write(e) };
                    o[d] += 1;
                }
            });
        std::mem::swap(v, &mut tmp);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sorts_stably_like_the_standard_sort() {
        let mut x = 12345u32;
        let mut v: Vec<(u32, u32)> = (0..100_000u32)
            .map(|i| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (x % 5000 * 997, i)
            })
            .collect();
        let mut want = v.clone();
        want.sort_by_key(|e| e.0); // stable
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        pool.install(|| sort_by_key(&mut v)).unwrap();
        assert_eq!(v, want);
        let mut same = vec![(7u32, 1u32), (7, 0)];
        sort_by_key(&mut same).unwrap();
        assert_eq!(same, vec![(7, 1), (7, 0)]);
    }
}
