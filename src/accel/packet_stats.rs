//! Counts of the packet traversals' child-box decisions, the reference's Table 2 categories
//! (section 6.2.2). A traversal counts into its own `PacketQuery` (the calling thread's); a
//! scene that asked for statistics (`Scene::set_packet_stats`) sums them after each call, so
//! tracing threads share no written cache line unless statistics are on.

use std::sync::atomic::{AtomicU64, Ordering};

/// Counts of child-box decisions in packet traversal.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PacketStats {
    /// Decided by the first active ray hitting the box.
    pub early_hit: u64,
    /// Decided by the interval-arithmetic frustum missing the box.
    pub frustum_exit: u64,
    /// Decided by testing the remaining rays (whether or not one hit).
    pub last_resort: u64,
    /// Traversals of packets (a packet holding rays of two axis permutations counts twice),
    /// and packets of which some rays went ray by ray instead (an axis permutation held by
    /// too few of them, or no AVX2).
    pub packets: u64,
    pub fallback_packets: u64,
    /// Of `packets`, those whose rays share one origin (the cheaper leaf test).
    pub common_origin: u64,
}

impl PacketStats {
    fn fields(&self) -> [u64; 6] {
        [
            self.early_hit,
            self.frustum_exit,
            self.last_resort,
            self.packets,
            self.fallback_packets,
            self.common_origin,
        ]
    }

    fn from_fields(f: [u64; 6]) -> Self {
        let [early_hit, frustum_exit, last_resort, packets, fallback_packets, common_origin] = f;
        PacketStats {
            early_hit,
            frustum_exit,
            last_resort,
            packets,
            fallback_packets,
            common_origin,
        }
    }

    /// Adds `o`'s counts to these.
    pub(crate) fn add(&mut self, o: &PacketStats) {
        let (a, b) = (self.fields(), o.fields());
        *self = Self::from_fields(std::array::from_fn(|i| a[i].wrapping_add(b[i])));
    }
}

/// A scene's running totals, shared by the threads that trace its frames.
#[derive(Debug, Default)]
pub(crate) struct PacketCounters([AtomicU64; 6]);

impl PacketCounters {
    pub(crate) fn add(&self, s: &PacketStats) {
        for (c, x) in self.0.iter().zip(s.fields()) {
            if x != 0 {
                c.fetch_add(x, Ordering::Relaxed);
            }
        }
    }

    /// The totals since the previous call, resetting them.
    pub(crate) fn take(&self) -> PacketStats {
        PacketStats::from_fields(std::array::from_fn(|i| {
            self.0[i].swap(0, Ordering::Relaxed)
        }))
    }
}
