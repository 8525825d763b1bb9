//! Split candidates of the exact SAH build (Wald and Havran 2006; reference 5.1.2): per axis,
//! where each triangle's (clipped) bounds start and end, or lie when they are flat. Kept
//! sorted by position, then kind (ends first), then triangle.

use super::sides::Side;
use crate::error::{try_vec, Result};
use crate::math::Aabb;

/// The bounds end here.
pub(super) const END: u32 = 0;
/// The bounds are flat on this axis and lie here.
pub(super) const PLANAR: u32 = 1;
/// The bounds start here.
pub(super) const START: u32 = 2;

/// Triangles an event can name (two bits hold the kind).
pub(super) const MAX_TRIANGLES: usize = 1 << 30;

#[derive(Clone, Copy, Debug)]
pub(super) struct Event {
    pub(super) pos: f32,
    /// `kind << 30 | triangle`.
    tagged: u32,
}

impl Event {
    #[inline]
    pub(super) fn new(pos: f32, kind: u32, tri: u32) -> Self {
        debug_assert!((tri as usize) < MAX_TRIANGLES);
        // `+ 0.0` makes -0 into +0, which the sort would otherwise order apart.
        Self {
            pos: pos + 0.0,
            tagged: kind << 30 | tri,
        }
    }

    #[inline(always)]
    pub(super) fn kind(self) -> u32 {
        self.tagged >> 30
    }

    #[inline(always)]
    pub(super) fn tri(self) -> u32 {
        self.tagged & (MAX_TRIANGLES as u32 - 1)
    }

    /// The sort order as one integer: position (ordered as integers), kind, triangle.
    #[inline(always)]
    pub(super) fn key(self) -> u64 {
        let b = self.pos.to_bits();
        let ordered = if b >> 31 == 1 { !b } else { b | 1 << 31 };
        (ordered as u64) << 32 | self.tagged as u64
    }
}

/// Pushes the events of triangle `tri` with bounds `b` on axis `k`.
#[inline]
pub(super) fn push(out: &mut Vec<Event>, b: &Aabb, k: usize, tri: u32) {
    if b.min[k] == b.max[k] {
        out.push(Event::new(b.min[k], PLANAR, tri));
    } else {
        out.push(Event::new(b.min[k], START, tri));
        out.push(Event::new(b.max[k], END, tri));
    }
}

/// Splits the sorted `a` by side (`side`; `Both` drops an event) and merges each part with
/// that side's sorted `fresh` events; `most` bounds how many of `a` go to each side.
pub(super) fn distribute(
    a: &[Event],
    side: impl Fn(Event) -> Side,
    most: [usize; 2],
    fresh: [&[Event]; 2],
) -> Result<[Vec<Event>; 2]> {
    let mut out = [
        try_vec(most[0].min(a.len()) + fresh[0].len())?,
        try_vec(most[1].min(a.len()) + fresh[1].len())?,
    ];
    let mut next = [0usize; 2];
    for &e in a {
        let s = match side(e) {
            Side::Below => 0,
            Side::Above => 1,
            Side::Both => continue,
        };
        let (f, j) = (fresh[s], &mut next[s]);
        while *j < f.len() && f[*j].key() < e.key() {
            out[s].push(f[*j]);
            *j += 1;
        }
        out[s].push(e);
    }
    for s in 0..2 {
        out[s].extend_from_slice(&fresh[s][next[s]..]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_sort_by_position_then_kind_then_triangle() {
        let mut e = [
            Event::new(1.0, START, 0),
            Event::new(1.0, END, 5),
            Event::new(-0.0, START, 2),
            Event::new(0.0, END, 3),
            Event::new(-2.0, PLANAR, 1),
            Event::new(1.0, PLANAR, 4),
        ];
        e.sort_unstable_by_key(|e| e.key());
        let order: Vec<(u32, u32)> = e.iter().map(|e| (e.tri(), e.kind())).collect();
        assert_eq!(
            order,
            [
                (1, PLANAR),
                (3, END),
                (2, START),
                (5, END),
                (4, PLANAR),
                (0, START)
            ]
        );
        // Odd triangles below, 0 above, the rest dropped; each side merged with one event.
        let side = |e: Event| match e.tri() {
            t if t % 2 == 1 => Side::Below,
            0 => Side::Above,
            _ => Side::Both,
        };
        let fresh = [Event::new(0.5, END, 7), Event::new(9.0, START, 8)];
        let [below, above] = distribute(&e, side, [3, 1], [&fresh[..1], &fresh[1..]]).unwrap();
        let tris = |v: &[Event]| v.iter().map(|e| e.tri()).collect::<Vec<_>>();
        assert_eq!(tris(&below), [1, 3, 7, 5]);
        assert_eq!(tris(&above), [0, 8]);
    }
}
