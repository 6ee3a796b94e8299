//! The reflection wave: the queue of reflection rays one bounce hands to the next, as
//! structure-of-arrays; and the shadow queue, the shadow rays of one wave traced together after
//! it (`ShadowQueue`). Rays are appended in lane order, packet after packet, so the queue is
//! compacted *stably* (pixel order kept); it is read back as full 8-lane packets plus one masked
//! tail. `render::packet` owns the loop that fills and drains it.

use crate::geometry::RayPacket8;
use crate::simd::{self, F8, LANES, Vec3x8};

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
        for c in [&mut self.origin, &mut self.dir, &mut self.weight] {
            c.iter_mut().for_each(Vec::clear);
        }
        self.pixel.clear();
    }

    /// Appends the lanes in `bits`, lowest lane first (stable compaction).
    ///
    /// Forced inline into `shade8`, as are `ShadowQueue::push_records` and `push_rays`: LLVM
    /// kept the three out of line (4.6% of a 1-thread profile of the dense field 1M between
    /// them), their vectors passed through memory. Measured 2026-12-24 (AMD EPYC, 2 threads,
    /// in-process pairs of 21, the two forms as separate copies of `shade8`, medians of the pair
    /// ratios, inlined / out of line), frame and primary class, two rounds each: dense field 1M
    /// 0.980 / 0.981 and 0.980 / 0.983; million_spheres 1.002 / 0.992 and 0.986 / 0.985;
    /// sphere_cube 1.007 / 0.986 and 0.966 / 0.968; the 100k field, one round, 0.991 / 0.979.
    ///
    /// Measured and not kept (2026-12-24, AMD EPYC, the same kind of pairs, 2 threads, the
    /// shading loops as separate copies): this push and `ShadowQueue::push_direct` with one
    /// capacity bound per queue (the minimum of its arrays' capacities, kept beside them) and
    /// each array's left-packed lanes stored at the shared length, instead of a `reserve` and a
    /// length load per array (`simd::compact_into`): four instructions an array instead of ten.
    /// Frame: dense field 1M 0.988 and 1.010, million_spheres 0.994 and 1.007, the 100k field
    /// 0.998, sphere_cube 0.981. Within the noise: the per-array checks are scalar work beside
    /// the shading's vector work, and it needed an unchecked store.
    #[inline(always)]
    pub fn push(
        &mut self,
        bits: u32,
        origin: &Vec3x8,
        dir: &Vec3x8,
        weight: &Vec3x8,
        pixel: &[u32; LANES],
    ) {
        compact3(origin, bits, &mut self.origin);
        compact3(dir, bits, &mut self.dir);
        compact3(weight, bits, &mut self.weight);
        simd::compact_into_u(simd::U8::from(*pixel), bits, &mut self.pixel);
    }

    /// Appends every entry of `other` (in its order).
    pub fn append(&mut self, other: &WaveQueue) {
        for k in 0..3 {
            self.origin[k].extend_from_slice(&other.origin[k]);
            self.dir[k].extend_from_slice(&other.dir[k]);
            self.weight[k].extend_from_slice(&other.weight[k]);
        }
        self.pixel.extend_from_slice(&other.pixel);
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
    ///
    /// Inlined: out of line (as LLVM left it once the wave loop became a function of its own,
    /// `render::packet::Ctx::trace_wave`) its packet came back through memory, 6.5% of
    /// mirror_hall's samples, and the frame took 3.5% longer (2 threads, four alternating
    /// rounds, frame medians of 9).
    #[inline(always)]
    pub fn load(&self, start: usize) -> (RayPacket8, Vec3x8, [u32; LANES]) {
        let (origin, active) = load3(&self.origin, start, 0.0);
        let (dir, _) = load3(&self.dir, start, 1.0);
        let (weight, _) = load3(&self.weight, start, 0.0);
        // One 8-element copy for a full packet (each packet's copy by a run-time length was a
        // `memmove` call; with `ShadowQueue::push_records` appending the zero sums, instead of
        // `Vec::resize`: in-process pair ratios, new / old, 15 pairs each, million_spheres 0.988
        // (1 thread) and 0.981 (2 threads), dense field 1M 0.987 (2 threads), 2026-12-21).
        let (pixel, _) = simd::load_lanes(&self.pixel, start, 0);
        let packet = RayPacket8 {
            origin,
            dir,
            tmax: simd::splat(f32::INFINITY),
            active,
        };
        (packet, weight, pixel)
    }
}

/// The shadow rays of one wave, queued so that they are traced as dense packets: a primary
/// packet's lit diffuse lanes fill a shadow packet only about half (46% on the dense field), so
/// the wave's shadow rays are compacted in queue order (stably, as the reflection queue is) and
/// traced once the wave is shaded. Each diffuse lane leaves a `record` (its weight, colour and
/// pixel); each of its shadow rays carries the light's contribution, which is added to the
/// record's sum when the ray is unblocked. The rays of one record are queued in light order, so
/// the sum is formed in the same order as the scalar reference forms it.
#[derive(Default)]
pub struct ShadowQueue {
    pub origin: [Vec<f32>; 3],
    pub dir: [Vec<f32>; 3],
    pub tmax: Vec<f32>,
    /// The light's radiance at the surface, `emission · N·L / d²`, added if the ray is open;
    /// for rays queued by `push_direct`, the radiance their pixel takes if open.
    pub energy: [Vec<f32>; 3],
    /// The index of the ray's diffuse record (empty for rays queued by `push_direct`).
    pub record: Vec<u32>,
    /// Per diffuse lane (a record): path weight, surface colour, the sum of visible lights,
    /// target pixel; components in separate arrays, appended 8 lanes at a time like the rays.
    pub weight: [Vec<f32>; 3],
    pub color: [Vec<f32>; 3],
    pub sum: [Vec<f32>; 3],
    /// The record's pixel; for rays queued by `push_direct`, the ray's.
    pub pixel: Vec<u32>,
    /// Per traced packet of rays (`8·k .. 8·k + 8`), the lanes found unblocked
    /// (`mark_open`), whose light `add_open` adds to their records (or whose radiance
    /// `write_open` writes to their pixels).
    pub open: Vec<u8>,
}

impl ShadowQueue {
    pub fn with_capacity(n: usize) -> Self {
        let v = || Vec::with_capacity(n);
        ShadowQueue {
            origin: [v(), v(), v()],
            dir: [v(), v(), v()],
            tmax: v(),
            energy: [v(), v(), v()],
            record: Vec::with_capacity(n),
            weight: [v(), v(), v()],
            color: [v(), v(), v()],
            sum: [v(), v(), v()],
            pixel: Vec::with_capacity(n),
            open: Vec::with_capacity(n.div_ceil(LANES)),
        }
    }

    /// Shadow rays queued.
    pub fn rays(&self) -> usize {
        self.tmax.len()
    }

    pub fn clear(&mut self) {
        for c in [
            &mut self.origin,
            &mut self.dir,
            &mut self.energy,
            &mut self.weight,
            &mut self.color,
            &mut self.sum,
        ] {
            c.iter_mut().for_each(Vec::clear);
        }
        self.tmax.clear();
        self.record.clear();
        self.pixel.clear();
        self.open.clear();
    }

    /// Opens one record per lane of `bits` (lowest lane first) with a zero sum; returns the
    /// index of the first, so that lane `k`'s record is `first + rank of k in bits`.
    #[inline(always)]
    pub fn push_records(
        &mut self,
        bits: u32,
        weight: &Vec3x8,
        color: &Vec3x8,
        pixel: &[u32; LANES],
    ) -> u32 {
        let first = self.pixel.len();
        compact3(weight, bits, &mut self.weight);
        compact3(color, bits, &mut self.color);
        simd::compact_into_u(simd::U8::from(*pixel), bits, &mut self.pixel);
        // The new records' sums start at zero, appended as the lanes are.
        let zero = simd::splat(0.0);
        self.sum
            .iter_mut()
            .for_each(|s| _ = simd::compact_into(zero, bits, s));
        first as u32
    }

    /// Queues the shadow rays of the lanes in `lit`, a subset of `records` (the lanes whose
    /// records start at `first`, as `push_records` returned).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub fn push_rays(
        &mut self,
        lit: u32,
        records: u32,
        first: u32,
        origin: &Vec3x8,
        dir: &Vec3x8,
        tmax: F8,
        energy: &Vec3x8,
    ) {
        compact3(origin, lit, &mut self.origin);
        compact3(dir, lit, &mut self.dir);
        compact3(energy, lit, &mut self.energy);
        simd::compact_into(tmax, lit, &mut self.tmax);
        // Lane k's record is `first` plus the number of record lanes below k.
        let rank: [u32; LANES] =
            std::array::from_fn(|lane| first + (records & ((1u32 << lane) - 1)).count_ones());
        simd::compact_into_u(simd::U8::from(rank), lit, &mut self.record);
    }

    /// A scene with one light: queues the shadow rays of the lanes in `lit` without records,
    /// each with the radiance its pixel takes when the ray is open (in `energy`: the record's
    /// `weight · (colour · e)`) and that pixel (in `pixel`, one per ray); `write_open` writes
    /// them. A queue holds either such rays or records (`push_records`), not both.
    ///
    /// With one light a record has at most one ray, and its sum is that ray's light or
    /// nothing: the records (ten compacting stores a packet, a scalar sum per open ray and a
    /// write-back per record) only carried the product to the pixel. Measured 2026-12-24 (AMD
    /// EPYC, in-process pairs, both forms in one build, medians of the pair ratios, new /
    /// records; 21 pairs, 2 threads, unless said), frame: dense field 1M 0.975 and 0.967 (18
    /// of 21 faster), 0.969 with 1 thread (15 pairs), primary class 0.954, 0.934, 0.953;
    /// million_spheres 0.985, the 100k field 0.960 (21 of 21), sphere_cube 0.991; mirror_hall
    /// (two lights, unchanged) 1.004. The shadow class reads 1.02–1.04 only because the pixels'
    /// writes (`write_open`) are now timed with it, where the records' write-back was not.
    #[inline(always)]
    pub fn push_direct(
        &mut self,
        lit: u32,
        origin: &Vec3x8,
        dir: &Vec3x8,
        tmax: F8,
        radiance: &Vec3x8,
        pixel: &[u32; LANES],
    ) {
        compact3(origin, lit, &mut self.origin);
        compact3(dir, lit, &mut self.dir);
        compact3(radiance, lit, &mut self.energy);
        simd::compact_into(tmax, lit, &mut self.tmax);
        simd::compact_into_u(simd::U8::from(*pixel), lit, &mut self.pixel);
    }

    /// Writes the radiance of every open ray queued by `push_direct` (`mark_open`) to its
    /// pixel in `band`.
    pub fn write_open(&self, band: &mut [[f32; 3]]) {
        let rays = self.tmax.len();
        let pixel = &self.pixel[..rays];
        let radiance = self.energy.each_ref().map(|v| &v[..rays]);
        for (packet, &bits) in self.open.iter().enumerate() {
            simd::for_each_lane(bits as u32, |lane| {
                let i = packet * LANES + lane;
                band[pixel[i] as usize] = [radiance[0][i], radiance[1][i], radiance[2][i]];
            });
        }
    }

    /// The packet of rays `start..start + 8`; past the end lanes are inactive. Inlined, as
    /// `load3` is (see there).
    #[inline(always)]
    pub fn load(&self, start: usize) -> RayPacket8 {
        let (origin, active) = load3(&self.origin, start, 0.0);
        let (dir, _) = load3(&self.dir, start, 1.0);
        let (tmax, _) = simd::load_packet(&self.tmax, start, 0.0);
        RayPacket8 {
            origin,
            dir,
            tmax,
            active,
        }
    }

    /// Notes the unblocked lanes (`bits`) of the next packet of rays, the packets being
    /// traced in queue order from ray 0 (`load(8·k)` for the `k`-th call).
    #[inline]
    pub fn mark_open(&mut self, bits: u32) {
        debug_assert!(bits < 1 << LANES);
        self.open.push(bits as u8);
    }

    /// Adds every unblocked ray's light (`mark_open`) to its record's sum, in ray order (so that
    /// a record's lights are summed in light order, as the reference sums them).
    ///
    /// After the shadow packets, not as each is traced: with the arrays cut to their lengths
    /// first, the loop checks one bound per array group (ray, record) instead of seven per ray,
    /// and the shadow loop carries none of it. Measured 2026-12-24 (AMD EPYC, 2 threads,
    /// in-process pairs of 21, both forms in one build, medians of the pair ratios, new / a sum
    /// added per open lane as each packet was traced; together with `SphereGrid::rest_grounds`,
    /// which alone measured within the noise): shadow class 0.962, 0.968 and, 1 thread, 0.955
    /// on the dense field 1M (frame 0.963, 0.993, 0.980), 0.961 on million_spheres, 0.965 on the
    /// 100k field, 0.990 on sphere_cube.
    pub fn add_open(&mut self) {
        let (rays, records) = (self.record.len(), self.pixel.len());
        let record = &self.record[..rays];
        let energy = self.energy.each_ref().map(|v| &v[..rays]);
        let [sx, sy, sz] = &mut self.sum;
        let (sx, sy, sz) = (&mut sx[..records], &mut sy[..records], &mut sz[..records]);
        for (packet, &bits) in self.open.iter().enumerate() {
            simd::for_each_lane(bits as u32, |lane| {
                let i = packet * LANES + lane;
                let r = record[i] as usize;
                sx[r] += energy[0][i];
                sy[r] += energy[1][i];
                sz[r] += energy[2][i];
            });
        }
    }
}

/// Entries `start..start + 8` of three component arrays as a `Vec3x8` (past the end: `fill`),
/// and the mask of the entries that exist.
///
/// Forced inline, with `ShadowQueue::load`: LLVM kept both out of line (`load3` 1.9% of a
/// 1-thread profile of the dense field 1M, `ShadowQueue::load` 0.5%), each packet's components
/// then coming back through memory. Measured 2026-12-24 (AMD EPYC, 2 threads, in-process pairs
/// of 21, the two forms as separate copies of the wave and shadow loops, medians of the pair
/// ratios, inlined / out of line), frame, shadow class, bounce 1: dense field 1M 0.994 / 0.980
/// / 0.992 (faster in 15, 19, 17 of 21), million_spheres 0.999 / 0.977 / 0.991, the 100k field
/// 0.995 / 0.984 / 0.990, sphere_cube 0.996 / 0.986 / 0.982; the primary class, which loads no
/// queue, 1.001–1.005. Small, but the same sign on all four scenes. (Before, 2026-12-23, Intel
/// Xeon, four alternating rounds of separate binaries, frame medians of 7: no faster, dense
/// field 1M 68.2/68.2/67.6/71.8 → 68.8/69.1/68.5/71.5 ms, million_spheres 42.5/42.5 →
/// 42.5/42.4 ms; those rounds could not see a change this small.)
#[inline(always)]
fn load3(c: &[Vec<f32>; 3], start: usize, fill: f32) -> (Vec3x8, crate::simd::Mask8) {
    let (x, m) = simd::load_packet(&c[0], start, fill);
    let (y, _) = simd::load_packet(&c[1], start, fill);
    let (z, _) = simd::load_packet(&c[2], start, fill);
    (Vec3x8::new(x, y, z), m)
}

/// Appends the lanes `bits` of `v` to three component arrays (`simd::compact_into`).
#[inline]
fn compact3(v: &Vec3x8, bits: u32, out: &mut [Vec<f32>; 3]) {
    simd::compact_into(v.x, bits, &mut out[0]);
    simd::compact_into(v.y, bits, &mut out[1]);
    simd::compact_into(v.z, bits, &mut out[2]);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A shadow ray must land in its own lane's record: lane k's record is the rank of k among
    /// the diffuse lanes, whatever subset of them a light lights.
    #[test]
    fn shadow_rays_find_their_lanes_records() {
        let mut q = ShadowQueue::with_capacity(16);
        let lane_values = Vec3x8::new(
            simd::from_array(std::array::from_fn(|i| i as f32)),
            simd::splat(0.0),
            simd::splat(0.0),
        );
        let pixel: [u32; LANES] = std::array::from_fn(|i| 100 + i as u32);
        let diffuse = 0b1011_0110;
        q.push_records(0b11, &lane_values, &lane_values, &pixel); // an earlier packet
        let first = q.push_records(diffuse, &lane_values, &lane_values, &pixel);
        assert_eq!(first, 2);
        assert_eq!(q.pixel, [100, 101, 101, 102, 104, 105, 107]);
        // The records' weights and colours are the same lanes' values, in the same order.
        assert_eq!(q.weight[0], [0.0, 1.0, 1.0, 2.0, 4.0, 5.0, 7.0]);
        assert_eq!(q.color[0], q.weight[0]);
        assert_eq!(q.sum[0].len(), 7);
        let tmax = simd::splat(1.0);
        q.push_rays(
            0b0010_0100,
            diffuse,
            first,
            &lane_values,
            &lane_values,
            tmax,
            &lane_values,
        );
        q.push_rays(
            0b1000_0010,
            diffuse,
            first,
            &lane_values,
            &lane_values,
            tmax,
            &lane_values,
        );
        // Lanes 2, 5, then 1, 7: ranks 1, 3, then 0, 4 among the diffuse lanes 1, 2, 4, 5, 7.
        assert_eq!(q.record, [3, 5, 2, 6]);
        // Rays 0, 1 and 3 open (the first packet's lanes), ray 2 (record 2) blocked.
        q.mark_open(0b1011);
        q.add_open();
        assert_eq!(q.sum[0], [0.0, 0.0, 0.0, 2.0, 0.0, 5.0, 7.0]);
        // The packet of the queued rays carries the lanes' values in queue order.
        let p = q.load(0);
        assert_eq!(simd::mask_bits(p.active), 0b1111);
        assert_eq!(simd::to_array(p.origin.x)[..4], [2.0, 5.0, 1.0, 7.0]);
    }

    /// One light: each lit lane's ray carries its pixel and radiance, and only the open rays'
    /// pixels are written, over two packets of rays.
    #[test]
    fn direct_shadow_rays_write_only_their_open_pixels() {
        let mut q = ShadowQueue::with_capacity(16);
        let lanes = simd::from_array(std::array::from_fn(|i| i as f32));
        let radiance = Vec3x8::new(lanes, lanes + simd::splat(10.0), simd::splat(-1.0));
        let pixel: [u32; LANES] = std::array::from_fn(|i| 2 * i as u32);
        let tmax = simd::splat(1.0);
        q.push_direct(0b1111_1011, &radiance, &radiance, tmax, &radiance, &pixel);
        q.push_direct(0b0000_0110, &radiance, &radiance, tmax, &radiance, &pixel);
        // Rays: lanes 0, 1, 3, 4, 5, 6, 7 of the first push, then lanes 1, 2 of the second.
        assert_eq!(q.rays(), 9);
        assert_eq!(q.pixel, [0, 2, 6, 8, 10, 12, 14, 2, 4]);
        assert!(q.record.is_empty());
        // Packet 0 (rays 0..8): rays 1 and 3 open; packet 1 (ray 8): open.
        q.mark_open(0b0000_1010);
        q.mark_open(0b0000_0001);
        let mut band = vec![[0.0f32; 3]; 16];
        q.write_open(&mut band);
        let mut want = vec![[0.0f32; 3]; 16];
        want[2] = [1.0, 11.0, -1.0];
        want[8] = [4.0, 14.0, -1.0];
        want[4] = [2.0, 12.0, -1.0];
        assert_eq!(band, want);
    }
}
