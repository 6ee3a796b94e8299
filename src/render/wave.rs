//! The reflection wave: the queue of reflection rays one bounce hands to the next, as
//! structure-of-arrays. Rays are appended in lane order, packet after packet, so the queue is
//! compacted *stably* (pixel order kept); it is read back as full 8-lane packets plus one masked
//! tail. `render::packet` owns the loop that fills and drains it.

use crate::geometry::RayPacket8;
use crate::simd::{self, LANES, Vec3x8};

/// One wave of reflection rays, structure-of-arrays, reused across tiles.
#[derive(Default)]
pub struct WaveQueue {
    pub origin: [Vec<f32>; 3],
    pub dir: [Vec<f32>; 3],
    pub weight: [Vec<f32>; 3],
    /// Index of the pixel (in the band) that the ray's radiance goes to.
    pub pixel: Vec<u32>,
}

impl WaveQueue {
    pub fn with_capacity(n: usize) -> Self {
        let v = || Vec::with_capacity(n);
        WaveQueue {
            origin: [v(), v(), v()],
            dir: [v(), v(), v()],
            weight: [v(), v(), v()],
            pixel: Vec::with_capacity(n),
        }
    }

    pub fn len(&self) -> usize {
        self.pixel.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pixel.is_empty()
    }

    pub fn clear(&mut self) {
        for k in 0..3 {
            self.origin[k].clear();
            self.dir[k].clear();
            self.weight[k].clear();
        }
        self.pixel.clear();
    }

    /// Appends the lanes in `bits`, lowest lane first (stable compaction).
    pub fn push(
        &mut self,
        bits: u32,
        origin: &Vec3x8,
        dir: &Vec3x8,
        weight: &Vec3x8,
        pixel: &[u32; LANES],
    ) {
        let comps = |v: &Vec3x8| {
            [
                simd::to_array(v.x),
                simd::to_array(v.y),
                simd::to_array(v.z),
            ]
        };
        let (o, d, w) = (comps(origin), comps(dir), comps(weight));
        simd::for_each_lane(bits, |lane| {
            for k in 0..3 {
                self.origin[k].push(o[k][lane]);
                self.dir[k].push(d[k][lane]);
                self.weight[k].push(w[k][lane]);
            }
            self.pixel.push(pixel[lane]);
        });
    }

    /// Regroups the queue by direction octant (stable counting sort, so pixel order is kept
    /// inside each octant), using `out` as the destination; then swaps it in. An experiment in
    /// wave coherence: see `SORT_WAVES`.
    pub fn sort_by_octant(&mut self, out: &mut WaveQueue) {
        let octant = |i: usize| {
            (self.dir[0][i].is_sign_negative() as usize)
                | (self.dir[1][i].is_sign_negative() as usize) << 1
                | (self.dir[2][i].is_sign_negative() as usize) << 2
        };
        let mut start = [0usize; 9];
        for i in 0..self.len() {
            start[octant(i) + 1] += 1;
        }
        for o in 0..8 {
            start[o + 1] += start[o];
        }
        out.clear();
        let n = self.len();
        for k in 0..3 {
            out.origin[k].resize(n, 0.0);
            out.dir[k].resize(n, 0.0);
            out.weight[k].resize(n, 0.0);
        }
        out.pixel.resize(n, 0);
        for i in 0..n {
            let o = octant(i);
            let j = start[o];
            start[o] += 1;
            for k in 0..3 {
                out.origin[k][j] = self.origin[k][i];
                out.dir[k][j] = self.dir[k][i];
                out.weight[k][j] = self.weight[k][i];
            }
            out.pixel[j] = self.pixel[i];
        }
        std::mem::swap(self, out);
    }

    /// The packet of entries `start..start + 8`; past the end lanes are inactive.
    pub fn load(&self, start: usize) -> (RayPacket8, Vec3x8, [u32; LANES]) {
        let v3 = |c: &[Vec<f32>; 3], fill: f32| {
            let (x, m) = simd::load_packet(&c[0], start, fill);
            let (y, _) = simd::load_packet(&c[1], start, fill);
            let (z, _) = simd::load_packet(&c[2], start, fill);
            (Vec3x8::new(x, y, z), m)
        };
        let (origin, active) = v3(&self.origin, 0.0);
        let (dir, _) = v3(&self.dir, 1.0);
        let (weight, _) = v3(&self.weight, 0.0);
        let mut pixel = [0u32; LANES];
        let n = (self.len() - start).min(LANES);
        pixel[..n].copy_from_slice(&self.pixel[start..start + n]);
        let packet = RayPacket8 {
            origin,
            dir,
            tmax: simd::splat(f32::INFINITY),
            active,
        };
        (packet, weight, pixel)
    }
}
