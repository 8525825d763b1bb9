//! Which side of a split each of a node's triangles goes to, by triangle index: the
//! classification step of the exact SAH build (Wald and Havran 2006, reference 5.1.2) in a
//! per-thread table, so that splitting costs time linear in the node's events.

use std::cell::RefCell;

use crate::error::Result;

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Side {
    Below = 0,
    Above = 1,
    /// The triangle straddles the plane; it is clipped to both children.
    Both,
}

/// Entries are valid only under the current stamp: a node's classification starts without
/// clearing the table (and a panic mid-build leaves nothing stale behind). An entry is
/// `stamp << 2 | side`, four bytes, so the table of a large mesh stays in cache.
struct Table {
    stamp: u32,
    entries: Vec<u32>,
}

/// Stamps take 30 bits.
const MAX_STAMP: u32 = (1 << 30) - 1;

thread_local! {
    static TABLE: RefCell<Table> = const { RefCell::new(Table { stamp: 0, entries: Vec::new() }) };
}

/// A classification of triangles with indices below `triangles`; every triangle is `Both`
/// until set. `f` must not start another classification on this thread (it does not recurse).
pub(super) fn classify<R>(triangles: usize, f: impl FnOnce(&mut Sides) -> R) -> Result<R> {
    TABLE.with(|t| {
        let mut t = t.borrow_mut();
        if t.entries.len() < triangles {
            let more = triangles - t.entries.len();
            t.entries.try_reserve_exact(more)?;
            t.entries.resize(triangles, 0);
        }
        t.stamp += 1;
        if t.stamp > MAX_STAMP {
            t.entries.fill(0);
            t.stamp = 1;
        }
        let stamp = t.stamp;
        Ok(f(&mut Sides {
            stamp,
            entries: &mut t.entries,
        }))
    })
}

pub(super) struct Sides<'a> {
    stamp: u32,
    entries: &'a mut [u32],
}

impl Sides<'_> {
    #[inline(always)]
    pub(super) fn set(&mut self, tri: u32, side: Side) {
        self.entries[tri as usize] = self.stamp << 2 | side as u32;
    }

    #[inline(always)]
    pub(super) fn get(&self, tri: u32) -> Side {
        let e = self.entries[tri as usize];
        match (e >> 2 == self.stamp, e & 3) {
            (true, 0) => Side::Below,
            (true, 1) => Side::Above,
            _ => Side::Both,
        }
    }
}
