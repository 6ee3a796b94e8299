//! The SIMD layer: the only module that names `wide`.
//!
//! It holds the 8-lane float and mask aliases, `Vec3x8`, the safe reciprocal, approximate
//! reciprocal/square-root variants, and the lane-compaction helpers the reflection wave uses.
//! A mask is an `F8` whose lanes are all-ones (true) or all-zeros (false), as `wide` produces.

use wide::{f32x8, u32x8};

/// Lanes per packet.
pub const LANES: usize = 8;

/// Eight `f32` lanes.
pub type F8 = f32x8;
/// Eight lane masks, stored as floats whose bits are all ones or all zeros.
pub type Mask8 = f32x8;
/// Eight `u32` lanes (primitive ids).
pub type U8 = u32x8;

/// Below this magnitude a divisor is replaced by `±SAFE_RCP_MIN` before taking `1/x`, so that a
/// zero direction component yields a huge finite reciprocal instead of ±inf; the slab test then
/// never forms `0 · inf = NaN`. The value is the smallest normal f32, so every nonzero normal
/// divisor is left exactly as it is.
pub const SAFE_RCP_MIN: f32 = f32::MIN_POSITIVE;

#[inline]
pub fn splat(x: f32) -> F8 {
    F8::splat(x)
}

#[inline]
pub fn from_array(a: [f32; LANES]) -> F8 {
    F8::new(a)
}

#[inline]
pub fn to_array(v: F8) -> [f32; LANES] {
    v.to_array()
}

// ----- masks -----------------------------------------------------------------------------------

/// The mask with every lane true.
#[inline]
pub fn mask_all() -> Mask8 {
    F8::from_bits(u32x8::splat(u32::MAX))
}

/// The mask with every lane false.
#[inline]
pub fn mask_none() -> Mask8 {
    F8::splat(0.0)
}

/// The mask whose lane `i` is set when bit `i` of `bits` is.
#[inline]
pub fn mask_from_bits(bits: u32) -> Mask8 {
    let lane_bit = u32x8::new([1, 2, 4, 8, 16, 32, 64, 128]);
    let set = (u32x8::splat(bits) & lane_bit).simd_eq(lane_bit);
    F8::from_bits(set)
}

/// Bit `i` of the result is lane `i` of the mask.
#[inline]
pub fn mask_bits(m: Mask8) -> u32 {
    m.to_bitmask()
}

#[inline]
pub fn any(m: Mask8) -> bool {
    m.any()
}

#[inline]
pub fn none(m: Mask8) -> bool {
    !m.any()
}

#[inline]
pub fn and(a: Mask8, b: Mask8) -> Mask8 {
    a & b
}

#[inline]
pub fn or(a: Mask8, b: Mask8) -> Mask8 {
    a | b
}

/// `a & !b`.
#[inline]
pub fn and_not(a: Mask8, b: Mask8) -> Mask8 {
    a & !b
}

#[inline]
pub fn lt(a: F8, b: F8) -> Mask8 {
    a.simd_lt(b)
}

#[inline]
pub fn le(a: F8, b: F8) -> Mask8 {
    a.simd_le(b)
}

#[inline]
pub fn gt(a: F8, b: F8) -> Mask8 {
    a.simd_gt(b)
}

#[inline]
pub fn ge(a: F8, b: F8) -> Mask8 {
    a.simd_ge(b)
}

#[inline]
pub fn eq(a: F8, b: F8) -> Mask8 {
    a.simd_eq(b)
}

/// `a == b` on `u32` lanes, as a float mask.
#[inline]
pub fn u_eq(a: U8, b: U8) -> Mask8 {
    F8::from_bits(a.simd_eq(b))
}

/// Unsigned `a < b` on `u32` lanes, as a float mask.
#[inline]
pub fn u_lt(a: U8, b: U8) -> Mask8 {
    F8::from_bits(a.simd_lt(b))
}

/// Lane-wise `m ? a : b`. Lanes of `b` where `m` is false come back bit for bit.
#[inline]
pub fn select(m: Mask8, a: F8, b: F8) -> F8 {
    m.select(a, b)
}

/// Lane-wise `m ? a : b` on `u32` lanes.
#[inline]
pub fn select_u(m: Mask8, a: U8, b: U8) -> U8 {
    let mu = m.to_bits();
    (mu & a) | (!mu & b)
}

#[inline]
pub fn u_splat(x: u32) -> U8 {
    U8::splat(x)
}

#[inline]
pub fn u_to_array(v: U8) -> [u32; LANES] {
    v.to_array()
}

#[inline]
pub fn u_from_array(a: [u32; LANES]) -> U8 {
    U8::new(a)
}

// ----- arithmetic --------------------------------------------------------------------------------

/// IEEE square root, correctly rounded: bit-identical to `f32::sqrt`.
#[inline]
pub fn sqrt(x: F8) -> F8 {
    x.sqrt()
}

/// `|v|² − r²` evaluated in f64 and rounded once to f32: the square of an f32 is exact in f64
/// (24 + 24 bits ≤ 53), and the two f64 sums add at most ~2⁻⁵² relative to `|v|²`, so the result
/// is correctly rounded whatever the cancellation (a ray origin near a huge sphere: `|v|² ≈ r²`).
/// The scalar twin is `Real::norm2_minus_sq` for `f32`: `((x² + y²) + z²) − r²`, the same order.
#[inline]
pub fn norm2_minus_sq(v: Vec3x8, r: F8) -> F8 {
    let (x, y, z, r) = (v.x.to_array(), v.y.to_array(), v.z.to_array(), r.to_array());
    let half = |k: usize| {
        let w = |a: &[f32; LANES]| wide::f64x4::new(std::array::from_fn(|i| a[k + i] as f64));
        let (x, y, z, r) = (w(&x), w(&y), w(&z), w(&r));
        ((x * x + y * y) + z * z - r * r).to_array()
    };
    let (lo, hi) = (half(0), half(4));
    F8::new(std::array::from_fn(|i| {
        if i < 4 {
            lo[i] as f32
        } else {
            hi[i - 4] as f32
        }
    }))
}

/// `min` and `max` with a known NaN rule: when either operand is NaN the result is the other one
/// (like `f32::min`). The slab test relies on this to drop NaN slabs.
#[inline]
pub fn min(a: F8, b: F8) -> F8 {
    a.min(b)
}

#[inline]
pub fn max(a: F8, b: F8) -> F8 {
    a.max(b)
}

/// `min`/`max` as one instruction; with a NaN operand they return `b`. Only for operands that are
/// known not to be NaN (slab distances built from `safe_rcp`).
#[inline]
pub fn fast_min(a: F8, b: F8) -> F8 {
    a.fast_min(b)
}

#[inline]
pub fn fast_max(a: F8, b: F8) -> F8 {
    a.fast_max(b)
}

/// `|x| < SAFE_RCP_MIN ? ±SAFE_RCP_MIN : x`, keeping the sign of `x` (so -0 maps to -MIN).
#[inline]
pub fn safe_divisor1(x: f32) -> f32 {
    if x.abs() < SAFE_RCP_MIN {
        SAFE_RCP_MIN.copysign(x)
    } else {
        x
    }
}

/// The scalar form of `safe_rcp`: `1 / safe_divisor1(x)`, finite for every finite or zero `x`.
#[inline]
pub fn safe_rcp1(x: f32) -> f32 {
    1.0 / safe_divisor1(x)
}

/// The 8-wide safe reciprocal; lane for lane identical to `safe_rcp1`.
#[inline]
pub fn safe_rcp(x: F8) -> F8 {
    let tiny = x.abs().simd_lt(F8::splat(SAFE_RCP_MIN));
    let d = select(tiny, F8::splat(SAFE_RCP_MIN).copysign(x), x);
    F8::splat(1.0) / d
}

/// The hardware reciprocal estimate (`vrcpps`, relative error below 1.5·2⁻¹²) of the safe divisor.
/// It has no scalar twin: it exists to measure what the estimate costs in error.
#[inline]
pub fn safe_rcp_estimate(x: F8) -> F8 {
    let tiny = x.abs().simd_lt(F8::splat(SAFE_RCP_MIN));
    select(tiny, F8::splat(SAFE_RCP_MIN).copysign(x), x).recip()
}

/// The estimate refined by one Newton–Raphson step, `r' = r·(2 − x·r)`: about 22 good bits.
#[inline]
pub fn safe_rcp_newton(x: F8) -> F8 {
    let tiny = x.abs().simd_lt(F8::splat(SAFE_RCP_MIN));
    let d = select(tiny, F8::splat(SAFE_RCP_MIN).copysign(x), x);
    let r = d.recip();
    r * (F8::splat(2.0) - d * r)
}

/// The hardware reciprocal square root estimate (`vrsqrtps`, relative error below 1.5·2⁻¹²).
#[inline]
pub fn rsqrt_estimate(x: F8) -> F8 {
    x.recip_sqrt()
}

/// `rsqrt_estimate` refined by one Newton step, `r' = r·(1.5 − 0.5·x·r²)`.
#[inline]
pub fn rsqrt_newton(x: F8) -> F8 {
    let r = x.recip_sqrt();
    r * (F8::splat(1.5) - F8::splat(0.5) * x * r * r)
}

/// Scalar twin of a lane's `gather`: used by tests.
#[inline]
pub fn gather(values: &[f32], idx: [u32; LANES], mask: u32) -> F8 {
    let mut out = [0.0f32; LANES];
    for lane in 0..LANES {
        if mask & (1 << lane) != 0 {
            out[lane] = values[idx[lane] as usize];
        }
    }
    F8::new(out)
}

// ----- Vec3x8 ------------------------------------------------------------------------------------

/// Eight 3-vectors in SoA form: one `F8` per component.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3x8 {
    pub x: F8,
    pub y: F8,
    pub z: F8,
}

impl Vec3x8 {
    #[inline]
    pub fn new(x: F8, y: F8, z: F8) -> Self {
        Vec3x8 { x, y, z }
    }

    /// Every lane holds `v`.
    #[inline]
    pub fn splat(v: [f32; 3]) -> Self {
        Vec3x8 {
            x: F8::splat(v[0]),
            y: F8::splat(v[1]),
            z: F8::splat(v[2]),
        }
    }

    /// Builds a packet from eight scalar vectors.
    #[inline]
    pub fn from_lanes(v: [[f32; 3]; LANES]) -> Self {
        let mut x = [0.0; LANES];
        let mut y = [0.0; LANES];
        let mut z = [0.0; LANES];
        for i in 0..LANES {
            x[i] = v[i][0];
            y[i] = v[i][1];
            z[i] = v[i][2];
        }
        Vec3x8::new(F8::new(x), F8::new(y), F8::new(z))
    }

    /// Lane `i` as a scalar vector.
    #[inline]
    pub fn lane(&self, i: usize) -> [f32; 3] {
        [
            self.x.as_array()[i],
            self.y.as_array()[i],
            self.z.as_array()[i],
        ]
    }

    #[inline]
    pub fn set_lane(&mut self, i: usize, v: [f32; 3]) {
        self.x.as_mut_array()[i] = v[0];
        self.y.as_mut_array()[i] = v[1];
        self.z.as_mut_array()[i] = v[2];
    }

    /// `(x·x' + y·y') + z·z'`, the order `Real::dot` uses.
    #[inline]
    pub fn dot(self, o: Self) -> F8 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    #[inline]
    pub fn cross(self, o: Self) -> Self {
        Vec3x8::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }

    /// `v / |v|`, dividing each component by the length: bit-identical to `Real::normalize`.
    #[inline]
    pub fn normalize(self) -> Self {
        let len = self.dot(self).sqrt();
        Vec3x8::new(self.x / len, self.y / len, self.z / len)
    }

    /// `v · rsqrt(v·v)` with the hardware estimate, optionally Newton-refined.
    #[inline]
    pub fn normalize_approx(self, newton: bool) -> Self {
        let d = self.dot(self);
        let inv = if newton {
            rsqrt_newton(d)
        } else {
            rsqrt_estimate(d)
        };
        self * inv
    }

    /// Lane-wise `m ? a : b`.
    #[inline]
    pub fn select(m: Mask8, a: Self, b: Self) -> Self {
        Vec3x8::new(
            select(m, a.x, b.x),
            select(m, a.y, b.y),
            select(m, a.z, b.z),
        )
    }

    /// Component-wise product.
    #[inline]
    pub fn mul_v(self, o: Self) -> Self {
        Vec3x8::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }

    /// Component-wise division by one scalar per lane.
    #[inline]
    pub fn div_s(self, s: F8) -> Self {
        Vec3x8::new(self.x / s, self.y / s, self.z / s)
    }
}

impl std::ops::Add for Vec3x8 {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        Vec3x8::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl std::ops::Sub for Vec3x8 {
    type Output = Self;
    #[inline]
    fn sub(self, o: Self) -> Self {
        Vec3x8::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl std::ops::Neg for Vec3x8 {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        Vec3x8::new(-self.x, -self.y, -self.z)
    }
}

impl std::ops::Mul<F8> for Vec3x8 {
    type Output = Self;
    #[inline]
    fn mul(self, s: F8) -> Self {
        Vec3x8::new(self.x * s, self.y * s, self.z * s)
    }
}

// ----- lane compaction ---------------------------------------------------------------------------

/// Calls `f(lane)` for every set bit of `bits`, lowest lane first: the stable order in which the
/// reflection wave appends its rays, so that neighbouring pixels stay neighbours.
#[inline]
pub fn for_each_lane(mut bits: u32, mut f: impl FnMut(usize)) {
    while bits != 0 {
        let lane = bits.trailing_zeros() as usize;
        f(lane);
        bits &= bits - 1;
    }
}

/// For each 8-bit lane mask, the permutation that moves its lanes to the front in lane order
/// (the rest after them): the table a left-packing store indexes (8 KiB). Only the AVX2 path
/// of `compact_into` uses it.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
static LEFT_PACK: [[u32; LANES]; 256] = {
    let mut t = [[0u32; LANES]; 256];
    let mut m = 0;
    while m < 256 {
        let (mut n, mut lane) = (0, 0);
        while lane < LANES {
            if m & (1 << lane) != 0 {
                t[m][n] = lane as u32;
                n += 1;
            }
            lane += 1;
        }
        m += 1;
    }
    t
};

/// Appends the lanes of `v` selected by `bits` (the low 8 bits) to `out`, in lane order;
/// returns how many. Where AVX2 is enabled that is one permute and one unaligned 8-lane store
/// past the end (into reserved capacity, of which only the selected lanes are kept) instead of
/// a push per lane: the queues of the reflection wave and of the shadow rays append this way.
/// Measured against a push per lane, dense field 100k, 1 thread, six alternating rounds (each
/// the fastest of 3 frames): frame median 198.1 → 181.4 ms; 2 threads on the 1M field, no
/// change beyond the noise (121.2 → 122.9 ms).
#[inline]
pub fn compact_into(v: F8, bits: u32, out: &mut Vec<f32>) -> usize {
    left_pack(wide::bytemuck::cast(v), bits, out)
}

/// `compact_into` for `u32` lanes.
#[inline]
pub fn compact_into_u(v: U8, bits: u32, out: &mut Vec<u32>) -> usize {
    left_pack(v, bits, out)
}

/// `compact_into` for any 4-byte plain-data lane type, the lanes given as their bits.
#[inline]
fn left_pack<T: wide::bytemuck::Pod>(v: U8, bits: u32, out: &mut Vec<T>) -> usize {
    const { assert!(size_of::<T>() == 4) };
    let bits = bits & 0xff;
    let n = bits.count_ones() as usize;
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::*;
        out.reserve(LANES);
        let perm = U8::from(LEFT_PACK[bits as usize]);
        // SAFETY: `reserve` made room for 8 more 4-byte elements past `len`; the first `n` of
        // them are written with the selected lanes (any bits are a valid `T`: it is `Pod`)
        // before `set_len` makes them part of the vector, and the other stored lanes stay in
        // the spare capacity. AVX2 is enabled for this build.
        unsafe {
            let packed = _mm256_permutevar8x32_epi32(__m256i::from(v), __m256i::from(perm));
            _mm256_storeu_si256(out.as_mut_ptr().add(out.len()).cast::<__m256i>(), packed);
            out.set_len(out.len() + n);
        }
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        let a = v.to_array();
        for_each_lane(bits, |lane| out.push(wide::bytemuck::cast(a[lane])));
    }
    n
}

/// Loads lanes `start..start + LANES` of `src` (padding past the end with `fill`) and returns the
/// packet with the mask of lanes that hold real entries: the full packets and the masked tail of a
/// compacted queue.
///
/// A full packet is one 8-lane load. (It was the tail's copy into a padded array for every
/// packet, a `memmove` call of a run-time length per component: in-process pair ratios, new /
/// old, 15 pairs each, 2026-12-21: million_spheres 0.962 (1 thread, faster in 15) and 0.955 (2
/// threads, 14), dense field 1M 0.972 (2 threads, 13).)
#[inline]
pub fn load_packet(src: &[f32], start: usize, fill: f32) -> (F8, Mask8) {
    let (a, n) = load_lanes(src, start, fill);
    (F8::new(a), mask_from_bits((1u32 << n) - 1))
}

/// Elements `start..start + LANES` of `src` as an array (padded past the end with `fill`) and
/// how many of them exist: one 8-element copy for a full packet, a copy by the tail's length
/// otherwise. `load_packet` for any element type (the queues' pixel indices, too).
#[inline]
pub fn load_lanes<T: Copy>(src: &[T], start: usize, fill: T) -> ([T; LANES], usize) {
    if let Some(lanes) = start.checked_add(LANES).and_then(|end| src.get(start..end)) {
        return (lanes.try_into().expect("eight lanes"), LANES);
    }
    let n = src.len().saturating_sub(start).min(LANES);
    let mut a = [fill; LANES];
    a[..n].copy_from_slice(&src[start.min(src.len())..][..n]);
    (a, n)
}

/// `F8` lanes holding non-negative integers (< 2²⁴, so exact) as `u32` lanes. Any other lane
/// (negative, NaN, too large) gives an unspecified value (x86's truncation gives 2³¹), so a
/// caller that indexes with the result must clamp it, as `load_rows8` and `gather8` do. One
/// instruction: the saturating `trunc_int` added four per grid step to mend the lanes that
/// the clamp already makes harmless.
#[inline]
pub fn f_to_u(x: F8) -> U8 {
    x.fast_trunc_int().cast_unsigned()
}

/// `table[idx[i]]` for every lane, for indices below 8: one permute where AVX2 is enabled (a
/// lookup in a table that fits in one vector, such as a scene's materials). An index of 8 or
/// more reads `table[idx % 8]` (the permute uses its low three bits).
#[inline]
pub fn lookup8(table: F8, idx: U8) -> F8 {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::{__m256i, _mm256_permutevar8x32_ps};
        // SAFETY: AVX2 is enabled for this build; the permute reads no memory.
        F8::from(unsafe { _mm256_permutevar8x32_ps(table.into(), __m256i::from(idx)) })
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        let (t, i) = (table.to_array(), idx.to_array());
        F8::new(std::array::from_fn(|lane| t[i[lane] as usize % LANES]))
    }
}

/// `src[idx[i]]` for every lane: one gather instruction where AVX2 is enabled. Indices past the
/// end are clamped to the last element, so the load is always in bounds (callers pass valid
/// indices; the clamp only makes this function sound for any input). `src` must not be empty.
#[inline]
pub fn gather8(src: &[f32], idx: U8) -> F8 {
    assert!(!src.is_empty(), "gather from an empty slice");
    let idx = idx.min(u_splat((src.len() - 1).min(i32::MAX as usize) as u32));
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::{__m256i, _mm256_i32gather_ps};
        // SAFETY: every index is clamped into `src` above (and below 2³¹, so the signed 32-bit
        // indices of the instruction are non-negative); AVX2 is enabled for this build.
        F8::from(unsafe { _mm256_i32gather_ps::<4>(src.as_ptr(), __m256i::from(idx)) })
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        let i = idx.to_array();
        F8::new(std::array::from_fn(|k| src[i[k] as usize]))
    }
}

/// The lanes' row indices clamped to the last of `len` rows (which must not be zero), as
/// `load_rows8` and `load_rows4` read them.
#[inline(always)]
fn clamped_rows(len: usize, idx: U8) -> U8 {
    assert!(len > 0, "load from an empty slice");
    idx.min(u_splat((len - 1).min(u32::MAX as usize) as u32))
}

/// The 32-byte rows `rows[idx[i]]` of eight lanes, transposed: vector `k` holds word `k` of
/// every lane's row. Where AVX2 is enabled that is eight 256-bit loads and an 8×8 transpose (24
/// shuffles) instead of one gather per word: on AMD Zen 3 a gather of eight lanes is microcoded
/// and waited on for about as long as the rest of a grid step (see `grid::SphereGrid::
/// test_cells`, where this replaced five to seven gathers per step). Indices past the end are
/// clamped to the last row, as in `gather8`. `rows` must not be empty.
///
/// The byte offsets are formed in the vector (one shift, not one per lane) and, with `f_to_u`
/// a plain truncation, a grid step runs about ten instructions fewer. Measured together,
/// frame medians of 5 in alternating rounds: dense field 1M, 1 thread, eight rounds, median
/// of rounds 390.6 → 341.8 ms (faster in 7 of 8); 2 threads, five rounds, 192.7 → 194.3 ms;
/// million_spheres, 2 threads, 128.4/127.3/128.4 → 110.8/125.3/122.0 ms; dense_field_100k,
/// 1 thread, medians of four rounds 308.5 → 273.6 ms, 2 threads 172.3 → 178.8 ms; sphere_cube,
/// 2 threads, 137.2/149.0/149.4 → 145.7/137.1/138.7 ms. Faster in 20 of 27 rounds, by less
/// than the machine's noise in most; images byte-identical.
///
/// Measured after that and not kept: the walk checking the rows' length once (a table type
/// holding the checked slice, so that a step keeps only the clamp, not the length tests and
/// their two branches) together with the cell id formed by two fused multiply-adds (exact:
/// integers below 2²⁴). Against this version, frame medians of 5: dense field 1M, 1 thread,
/// four rounds, 354.0/365.4/381.8/382.5 → 375.4/378.0/331.6/356.2 ms; 2 threads, four rounds,
/// 193.9/235.7/226.9/219.2 → 199.9/207.8/183.1/201.9 ms; million_spheres, 2 threads,
/// 113.7/109.3/125.1 → 122.7/117.1/129.0 ms. No clear gain.
#[inline(always)]
pub fn load_rows8(rows: &[[u32; 8]], idx: U8) -> [U8; 8] {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    if rows.len() <= ROWS8_MAX {
        use std::arch::x86_64::*;
        // The rows' byte offsets, formed in the vector (one shift instead of one per lane).
        let offsets = lane_offsets(clamped_rows(rows.len(), idx) << 5u32);
        // SAFETY: every index is clamped into `rows` above (and below 2²⁷, so its byte offset
        // fits in a `u32`), each row is 32 readable bytes (`loadu` needs no alignment), and
        // AVX2 is enabled for this build.
        return unsafe {
            let row = |i: usize| {
                _mm256_castsi256_ps(_mm256_loadu_si256(
                    rows.as_ptr().cast::<u8>().add(offsets[i]).cast::<__m256i>(),
                ))
            };
            let (r0, r1, r2, r3) = (row(0), row(1), row(2), row(3));
            let (r4, r5, r6, r7) = (row(4), row(5), row(6), row(7));
            // Pairs of rows interleaved, then quadruples, then the 128-bit halves swapped in.
            let (t0, t1) = (_mm256_unpacklo_ps(r0, r1), _mm256_unpackhi_ps(r0, r1));
            let (t2, t3) = (_mm256_unpacklo_ps(r2, r3), _mm256_unpackhi_ps(r2, r3));
            let (t4, t5) = (_mm256_unpacklo_ps(r4, r5), _mm256_unpackhi_ps(r4, r5));
            let (t6, t7) = (_mm256_unpacklo_ps(r6, r7), _mm256_unpackhi_ps(r6, r7));
            let q0 = _mm256_shuffle_ps::<0x44>(t0, t2);
            let q1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let q2 = _mm256_shuffle_ps::<0x44>(t1, t3);
            let q3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
            let q4 = _mm256_shuffle_ps::<0x44>(t4, t6);
            let q5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
            let q6 = _mm256_shuffle_ps::<0x44>(t5, t7);
            let q7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
            let word = |v: __m256| U8::from(_mm256_castps_si256(v));
            [
                word(_mm256_permute2f128_ps::<0x20>(q0, q4)),
                word(_mm256_permute2f128_ps::<0x20>(q1, q5)),
                word(_mm256_permute2f128_ps::<0x20>(q2, q6)),
                word(_mm256_permute2f128_ps::<0x20>(q3, q7)),
                word(_mm256_permute2f128_ps::<0x31>(q0, q4)),
                word(_mm256_permute2f128_ps::<0x31>(q1, q5)),
                word(_mm256_permute2f128_ps::<0x31>(q2, q6)),
                word(_mm256_permute2f128_ps::<0x31>(q3, q7)),
            ]
        };
    }
    let idx = clamped_rows(rows.len(), idx).to_array();
    std::array::from_fn(|k| U8::new(std::array::from_fn(|i| rows[idx[i] as usize][k])))
}

/// Asks the cache for the 32-byte rows `rows[idx[i]]` (a hint: nothing is read, and an index
/// outside `rows` is harmless, its address never dereferenced).
#[inline(always)]
pub fn prefetch_rows8(rows: &[[u32; 8]], idx: U8) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        #[cfg(target_feature = "avx2")]
        let offsets = lane_offsets(idx << 5u32);
        #[cfg(not(target_feature = "avx2"))]
        let offsets = (idx << 5u32).to_array().map(|off| off as usize);
        for off in offsets {
            // SAFETY: `_mm_prefetch` is a hint that never faults; the address is formed by
            // wrapping arithmetic and never read.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(rows.as_ptr().cast::<i8>().wrapping_add(off)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (rows, idx);
}

/// The eight lanes of `v` as `usize`s (the row offsets of `load_rows8`, `load_half_rows8`,
/// `load_rows4` and `prefetch_rows8`), moved to the integer registers two at a time: two
/// `vmovq`, two `vpextrq` and an extract of the upper half, then a shift and a move for each
/// pair on the integer side, which the grid's step leaves idle. Seven vector macro-ops
/// instead of the fifteen of one `vmovd`/`vpextrd` per lane (two each on Zen 3).
///
/// Measured 2026-12-24 (AMD EPYC, 2 threads, in-process pairs of 21, the two forms as separate
/// copies of the grid's queries, medians of the pair ratios, this / per lane), the walks' half
/// rows only, frame and primary class: dense field 1M 0.982 / 0.986 and again 0.986 / 0.984
/// (primary faster in 21 of 21), million_spheres 0.993 / 0.988, the 100k field 0.987 / 0.992,
/// sphere_cube 0.997 / 0.996; the prefetch too, dense field 1M 1.003 and 0.984.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
fn lane_offsets(v: U8) -> [usize; 8] {
    use std::arch::x86_64::*;
    // SAFETY: register-only moves; AVX2 is enabled for this build.
    unsafe {
        let v: __m256i = wide::bytemuck::cast(v);
        let lo = _mm256_castsi256_si128(v);
        let hi = _mm256_extracti128_si256::<1>(v);
        let pairs = [
            _mm_cvtsi128_si64(lo),
            _mm_extract_epi64::<1>(lo),
            _mm_cvtsi128_si64(hi),
            _mm_extract_epi64::<1>(hi),
        ]
        .map(|pair| pair as u64);
        // Lane 2k is the low half of pair k, lane 2k + 1 its high half.
        std::array::from_fn(|i| ((pairs[i / 2] >> (32 * (i % 2))) & 0xFFFF_FFFF) as usize)
    }
}

/// The most rows `load_rows8`'s AVX2 path takes (byte offsets below 2³²); more take the plain
/// path.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
const ROWS8_MAX: usize = 1 << 27;

/// Words `4·HALF .. 4·HALF + 4` of the 32-byte rows `rows[idx[i]]`, transposed as in
/// `load_rows8`: eight 128-bit loads and a 4×4 transpose in each half (8 shuffles and 4
/// inserts, against the full transpose's 24 shuffles) where AVX2 is enabled. For a walk that
/// needs only one half of a record on most steps (`grid::SphereGrid::closest8`).
///
/// Measured and not kept (2026-12-21): the eight offsets stored to the stack once and read back
/// as scalars (one store and eight loads instead of an extract and seven `vpextrd`, two
/// macro-ops each on Zen 3), with the two forms alternating frame by frame in one process,
/// medians of the pair ratios: dense field 1M, 1 thread, 1.016 (faster in 4 of 15); 2 threads,
/// 1.010 (6 of 15); million_spheres 0.986 (9 of 15). The store-to-load forwarding lengthens
/// the path from the cell id to the record by about what the fewer macro-ops save. Again on
/// the Intel Xeon (Sapphire Rapids class, AVX-512; 2026-12-23, 1 thread, 10 pairs each):
/// dense field 1M 1.019, million_spheres 1.015 (slower in every pair).
///
/// Also measured and not kept there (same day and form): four `vpgatherdd` (one per word of
/// the half row) instead of the loads and the transpose: dense field 1M 1.220, million_spheres
/// 1.218 (slower in every pair). What was kept instead: the offsets moved out two lanes at a
/// time (`lane_offsets`). The four gathers again on the AMD EPYC Zen 5 (2026-12-25, 2 threads,
/// cross-binary, two alternating rounds, medians of 7 frames): dense field 1M frame 52.5/51.6
/// → 71.3/63.8 ms, primary class 20.3/20.2 → 25.3/26.1 ms, bounce 1 12.9/13.9 → 17.7/17.1 ms.
#[inline(always)]
pub fn load_half_rows8<const HALF: usize>(rows: &[[u32; 8]], idx: U8) -> [U8; 4] {
    const { assert!(HALF < 2) };
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    if rows.len() <= ROWS8_MAX {
        use std::arch::x86_64::*;
        let offsets =
            lane_offsets((clamped_rows(rows.len(), idx) << 5u32) + u_splat(16 * HALF as u32));
        // SAFETY: as in `load_rows8`; each half row is 16 readable bytes within its row.
        return unsafe {
            transpose_rows4(|i| {
                _mm_loadu_ps(rows.as_ptr().cast::<u8>().add(offsets[i]).cast::<f32>())
            })
            .map(|v| U8::from(_mm256_castps_si256(v)))
        };
    }
    let idx = clamped_rows(rows.len(), idx).to_array();
    std::array::from_fn(|k| U8::new(std::array::from_fn(|i| rows[idx[i] as usize][4 * HALF + k])))
}

/// Eight lanes' 16-byte rows, `row(i)` for lane `i`, transposed: vector `k` holds element `k`
/// of every lane's row. Lane i's row goes to the low 128 bits and lane i + 4's to the high
/// ones, then a 4×4 transpose in each half (the one piece behind `load_rows4` and
/// `load_half_rows8`).
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline(always)]
fn transpose_rows4(
    row: impl Fn(usize) -> std::arch::x86_64::__m128,
) -> [std::arch::x86_64::__m256; 4] {
    use std::arch::x86_64::*;
    // SAFETY: register-only shuffles; AVX2 is enabled for this build.
    unsafe {
        let pair = |i: usize| _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(row(i)), row(i + 4));
        let (r0, r1, r2, r3) = (pair(0), pair(1), pair(2), pair(3));
        let (t0, t1) = (_mm256_unpacklo_ps(r0, r1), _mm256_unpackhi_ps(r0, r1));
        let (t2, t3) = (_mm256_unpacklo_ps(r2, r3), _mm256_unpackhi_ps(r2, r3));
        [
            _mm256_shuffle_ps::<0x44>(t0, t2),
            _mm256_shuffle_ps::<0xEE>(t0, t2),
            _mm256_shuffle_ps::<0x44>(t1, t3),
            _mm256_shuffle_ps::<0xEE>(t1, t3),
        ]
    }
}

/// `load_rows8` for 16-byte rows of `f32`: vector `k` holds element `k` of every lane's row
/// (eight 128-bit loads and a 4×4 transpose in each half where AVX2 is enabled).
#[inline(always)]
pub fn load_rows4(rows: &[[f32; 4]], idx: U8) -> [F8; 4] {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::*;
        let idx = lane_offsets(clamped_rows(rows.len(), idx));
        // SAFETY: as in `load_rows8`; each row is 16 readable bytes.
        unsafe {
            transpose_rows4(|i| _mm_loadu_ps(rows.as_ptr().add(idx[i]).cast::<f32>())).map(F8::from)
        }
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        let idx = clamped_rows(rows.len(), idx).to_array();
        std::array::from_fn(|k| F8::new(std::array::from_fn(|i| rows[idx[i] as usize][k])))
    }
}

/// `gather8` for `u32` lanes.
#[inline]
pub fn gather8_u(src: &[u32], idx: U8) -> U8 {
    assert!(!src.is_empty(), "gather from an empty slice");
    let idx = idx.min(u_splat((src.len() - 1).min(i32::MAX as usize) as u32));
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::{__m256i, _mm256_i32gather_epi32};
        // SAFETY: as in `gather8`.
        U8::from(unsafe {
            _mm256_i32gather_epi32::<4>(src.as_ptr().cast::<i32>(), __m256i::from(idx))
        })
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        let i = idx.to_array();
        U8::new(std::array::from_fn(|k| src[i[k] as usize]))
    }
}
