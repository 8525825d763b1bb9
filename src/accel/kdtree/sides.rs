//! Which side of a split each of a node's triangles goes to, by triangle index: the
//! classification step of the exact SAH build (Wald and Havran 2006, reference 5.1.2) in a
//! per-thread table, so that splitting costs time linear in the node's events.

use std::cell::RefCell;

use crate::error::Result;

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Side {
    Below,
    Above,
    /// The triangle straddles the plane; it is clipped to both children.
    Both,
}

/// Entries are valid only under the current stamp: a node's classification starts without
/// clearing the table (and a panic mid-build leaves nothing stale behind).
struct Table {
    stamp: u32,
    entries: Vec<(u32, Side)>,
}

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
            t.entries.resize(triangles, (0, Side::Both));
        }
        t.stamp = t.stamp.wrapping_add(1);
        if t.stamp == 0 {
            t.entries.fill((0, Side::Both));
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
    entries: &'a mut [(u32, Side)],
}

impl Sides<'_> {
    #[inline(always)]
    pub(super) fn set(&mut self, tri: u32, side: Side) {
        self.entries[tri as usize] = (self.stamp, side);
    }

    #[inline(always)]
    pub(super) fn get(&self, tri: u32) -> Side {
        match self.entries[tri as usize] {
            (s, side) if s == self.stamp => side,
            _ => Side::Both,
        }
    }
}
