//! Render counters: rays per class per bounce, packets and lane occupancy per wave, and BVH work.
//! Each worker fills its own `Stats`; they are merged at the end, so counting costs no sharing.

use crate::accel::QueryStats;
use crate::bvh::traverse::WalkStats;

/// Bounces a `Stats` can hold: depth 0 (primary) to 64, the largest accepted `max_depth`.
pub const MAX_WAVES: usize = super::policy::MAX_DEPTH_LIMIT as usize + 1;

#[derive(Clone, Debug, PartialEq)]
pub struct Stats {
    /// `rays[0]` primary rays; `rays[k]` reflection rays of bounce `k`.
    pub rays: [u64; MAX_WAVES],
    /// Shadow rays cast from the hits of bounce `k`.
    pub shadow_rays: [u64; MAX_WAVES],
    /// Packets traced in wave `k` (packet path only).
    pub packets: [u64; MAX_WAVES],
    /// Shadow packets cast from wave `k` (packet path only).
    pub shadow_packets: [u64; MAX_WAVES],
    pub queries: QueryStats,
    /// The closest-hit part of `queries` by wave (packet path only): nodes and leaves visited
    /// by the rays of wave `k`.
    pub wave_walks: [WalkStats; MAX_WAVES],
    /// Packet path with timing on (`bench`): nanoseconds spent in wave `k` (tracing and shading,
    /// shadow packets included), summed over threads.
    pub wave_nanos: [u64; MAX_WAVES],
    /// Of that, the nanoseconds spent in shadow queries cast from wave `k`.
    pub shadow_nanos: [u64; MAX_WAVES],
}

impl Default for Stats {
    fn default() -> Self {
        Stats {
            rays: [0; MAX_WAVES],
            shadow_rays: [0; MAX_WAVES],
            packets: [0; MAX_WAVES],
            shadow_packets: [0; MAX_WAVES],
            queries: QueryStats::default(),
            wave_walks: [WalkStats::default(); MAX_WAVES],
            wave_nanos: [0; MAX_WAVES],
            shadow_nanos: [0; MAX_WAVES],
        }
    }
}

impl Stats {
    pub fn merge(mut self, o: &Stats) -> Stats {
        for k in 0..MAX_WAVES {
            self.rays[k] += o.rays[k];
            self.shadow_rays[k] += o.shadow_rays[k];
            self.packets[k] += o.packets[k];
            self.shadow_packets[k] += o.shadow_packets[k];
            self.wave_nanos[k] += o.wave_nanos[k];
            self.shadow_nanos[k] += o.shadow_nanos[k];
            self.wave_walks[k].nodes += o.wave_walks[k].nodes;
            self.wave_walks[k].leaves += o.wave_walks[k].leaves;
            self.wave_walks[k].cells += o.wave_walks[k].cells;
        }
        self.queries.merge(&o.queries);
        self
    }

    /// Adds the closest-hit walks since `mark` to wave `k` and moves `mark` to now.
    #[inline]
    pub fn record_wave_walk(&mut self, k: usize, mark: &mut WalkStats) {
        let now = self.queries.closest;
        self.wave_walks[k].nodes += now.nodes - mark.nodes;
        self.wave_walks[k].leaves += now.leaves - mark.leaves;
        self.wave_walks[k].cells += now.cells - mark.cells;
        *mark = now;
    }

    pub fn primary_rays(&self) -> u64 {
        self.rays[0]
    }

    pub fn reflection_rays(&self) -> u64 {
        self.rays[1..].iter().sum()
    }

    pub fn total_shadow_rays(&self) -> u64 {
        self.shadow_rays.iter().sum()
    }

    pub fn total_rays(&self) -> u64 {
        self.rays.iter().sum::<u64>() + self.total_shadow_rays()
    }

    /// The deepest wave that traced any ray.
    pub fn deepest_wave(&self) -> usize {
        self.rays.iter().rposition(|&n| n > 0).unwrap_or(0)
    }

    /// Mean active lanes per packet in wave `k`, as a fraction of 8 (packet path only).
    pub fn occupancy(&self, k: usize) -> Option<f64> {
        (self.packets[k] > 0)
            .then(|| self.rays[k] as f64 / (self.packets[k] as f64 * crate::simd::LANES as f64))
    }

    /// Mean active lanes per shadow packet cast from wave `k`, as a fraction of 8.
    pub fn shadow_occupancy(&self, k: usize) -> Option<f64> {
        (self.shadow_packets[k] > 0).then(|| {
            self.shadow_rays[k] as f64 / (self.shadow_packets[k] as f64 * crate::simd::LANES as f64)
        })
    }

    /// The ray counts per class, as lines for the CLI.
    pub fn describe(&self) -> Vec<String> {
        let mut lines = Vec::new();
        for k in 0..=self.deepest_wave() {
            let class = if k == 0 {
                "primary".to_string()
            } else {
                format!("bounce{k}")
            };
            let mut line = format!(
                "{class:>9}: {:>10} rays, {:>10} shadow rays",
                self.rays[k], self.shadow_rays[k]
            );
            if let Some(o) = self.occupancy(k) {
                line += &format!(
                    ", {:>8} packets, occupancy {:5.1}%",
                    self.packets[k],
                    100.0 * o
                );
            }
            if let Some(o) = self.shadow_occupancy(k) {
                line += &format!(", shadow occupancy {:5.1}%", 100.0 * o);
            }
            lines.push(line);
        }
        lines
    }
}
