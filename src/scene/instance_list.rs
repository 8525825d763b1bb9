//! A frame's instances in fixed-size chunks that frames share: a commit that changes a few
//! instances copies only their chunks, so its cost follows the change, not the scene's size
//! (reference 4: a cheap top level per frame).

use std::sync::Arc;

use rayon::prelude::*;

use super::frame_instance::FrameInstance;
use crate::error::{try_vec, Result};

/// Instances per chunk: a changed instance copies 2^8 neighbours (tens of kilobytes), and
/// 100,000 instances need a table of only 391 chunks.
const CHUNK_SHIFT: usize = 8;
const CHUNK: usize = 1 << CHUNK_SHIFT;

#[derive(Clone)]
pub(crate) struct InstanceList {
    chunks: Vec<Arc<Vec<FrameInstance>>>,
    len: usize,
}

impl InstanceList {
    pub fn empty() -> Self {
        Self {
            chunks: Vec::new(),
            len: 0,
        }
    }

    /// `len` instances, instance `i` made by `make(i)`, chunks filled in parallel (on the
    /// current rayon pool); fails only with `OutOfMemory`.
    pub fn build(len: usize, make: impl Fn(usize) -> FrameInstance + Sync) -> Result<Self> {
        let count = len.div_ceil(CHUNK);
        let mut chunks: Vec<Result<Arc<Vec<FrameInstance>>>> = try_vec(count)?;
        (0..count)
            .into_par_iter()
            .map(|c| {
                let range = c * CHUNK..len.min((c + 1) * CHUNK);
                let mut v = try_vec(range.len())?;
                v.extend(range.map(&make));
                Ok(Arc::new(v))
            })
            .collect_into_vec(&mut chunks);
        let mut out = try_vec(count)?;
        for c in chunks {
            out.push(c?);
        }
        Ok(Self { chunks: out, len })
    }

    /// This list with instance `p` replaced by `remake(p, &old)` for every `p` in `changed`
    /// (ascending, no repeats, each below `len`). Only the chunks holding them are copied
    /// (in parallel); the others are shared with `self`. Fails only with `OutOfMemory`.
    pub fn with_changes(
        &self,
        changed: &[u32],
        remake: impl Fn(usize, &FrameInstance) -> FrameInstance + Sync,
    ) -> Result<Self> {
        debug_assert!(changed.windows(2).all(|w| w[0] < w[1]));
        // The runs of `changed` that fall in one chunk.
        let mut runs: Vec<&[u32]> = try_vec(changed.len().min(self.chunks.len()))?;
        let mut rest = changed;
        while let Some(&first) = rest.first() {
            let chunk_end = ((first as usize >> CHUNK_SHIFT) + 1) << CHUNK_SHIFT;
            let n = rest.partition_point(|&p| (p as usize) < chunk_end);
            runs.push(&rest[..n]);
            rest = &rest[n..];
        }
        let mut copies: Vec<Result<(usize, Arc<Vec<FrameInstance>>)>> = try_vec(runs.len())?;
        runs.par_iter()
            .map(|run| {
                let c = run[0] as usize >> CHUNK_SHIFT;
                let old = &self.chunks[c];
                let mut v = try_vec(old.len())?;
                let base = c << CHUNK_SHIFT;
                let mut next = run.iter().map(|&p| p as usize - base).peekable();
                for (k, fi) in old.iter().enumerate() {
                    if next.peek() == Some(&k) {
                        next.next();
                        v.push(remake(base + k, fi));
                    } else {
                        v.push(fi.clone());
                    }
                }
                Ok((c, Arc::new(v)))
            })
            .collect_into_vec(&mut copies);
        let mut chunks = try_vec(self.chunks.len())?;
        chunks.extend(self.chunks.iter().cloned());
        for copy in copies {
            let (c, v) = copy?;
            chunks[c] = v;
        }
        Ok(Self {
            chunks,
            len: self.len,
        })
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Instance `i` (below `len`).
    #[inline]
    pub fn get(&self, i: usize) -> &FrameInstance {
        &self.chunks[i >> CHUNK_SHIFT][i & (CHUNK - 1)]
    }

    /// The only instance, when there is exactly one.
    #[inline]
    pub fn single(&self) -> Option<&FrameInstance> {
        (self.len == 1).then(|| &self.chunks[0][0])
    }

    pub fn iter(&self) -> impl Iterator<Item = &FrameInstance> {
        self.chunks.iter().flat_map(|c| c.iter())
    }

    /// Heap bytes of the chunks and their table (shared chunks counted in every frame that
    /// holds them).
    pub fn memory_bytes(&self) -> usize {
        self.chunks.capacity() * std::mem::size_of::<Arc<Vec<FrameInstance>>>()
            + self.len * std::mem::size_of::<FrameInstance>()
    }
}
