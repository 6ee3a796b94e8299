//! Procedural sphere sets: the `field` of non-overlapping spheres resting on y = 0, and a regular
//! `grid`. Each checks the memory budget (`budget::check_sphere_budget`) before it allocates.
//!
//! Generation is counter-based: every random number is splitmix64 evaluated at counter
//! `8k + stream` for sphere `k`, so a sphere is a pure function of `(seed, k)`. Chunks therefore run
//! in parallel on rayon and the result is bit-identical whatever the thread count.

use rayon::prelude::*;

use super::{Spheres, check};

use crate::scene::budget::check_sphere_budget;

// ---------------------------------------------------------------------------------------------
// Counter-based random numbers.

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// The splitmix64 output function (Steele, Lea & Flood 2014).
#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Random streams per sphere: counter `8k + stream`.
const STREAMS: u64 = 8;
const STREAM_RADIUS: u64 = 0;
const STREAM_JITTER_X: u64 = 1;
const STREAM_JITTER_Z: u64 = 2;
const STREAM_MIRROR: u64 = 3;
const STREAM_PICK: u64 = 4;

/// splitmix64 at position `STREAMS·k + stream` of the sequence seeded by `key`.
#[inline]
fn rand_u64(key: u64, k: u64, stream: u64) -> u64 {
    mix64(
        key.wrapping_add(
            k.wrapping_mul(STREAMS)
                .wrapping_add(stream)
                .wrapping_add(1)
                .wrapping_mul(GOLDEN),
        ),
    )
}

/// Uniform in [0, 1), 53 bits.
#[inline]
fn unit(x: u64) -> f64 {
    (x >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Uniform index in `0..len` (Lemire's multiply-shift; the bias is below 2⁻³²).
#[inline]
fn pick(x: u64, len: usize) -> usize {
    ((x as u128 * len as u128) >> 64) as usize
}

// ---------------------------------------------------------------------------------------------
// Field.

/// A field of `count` spheres on a square grid of cells, each jittered inside its own cell so
/// that no two overlap, all resting on the plane y = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldParams {
    pub count: u64,
    pub seed: u64,
    /// Cell size in world units.
    pub spacing: f64,
    pub radius_min: f64,
    pub radius_max: f64,
    /// Probability that a sphere takes a mirror material.
    pub mirror_fraction: f64,
    pub diffuse_materials: Vec<u32>,
    pub mirror_materials: Vec<u32>,
    /// xz centre of the field.
    pub center: [f64; 2],
}

impl Default for FieldParams {
    fn default() -> Self {
        FieldParams {
            count: 100,
            seed: 1,
            spacing: 1.0,
            radius_min: 0.2,
            radius_max: 0.4,
            mirror_fraction: 0.5,
            diffuse_materials: vec![0],
            mirror_materials: vec![1],
            center: [0.0, 0.0],
        }
    }
}

/// Cells per side: the smallest `n` with `n² >= count`.
fn cells_per_side(count: u64) -> u64 {
    let mut n = (count as f64).sqrt().ceil() as u64;
    while n.saturating_mul(n) < count {
        n += 1;
    }
    while n > 0 && (n - 1) * (n - 1) >= count {
        n -= 1;
    }
    n
}

/// Precomputed layout of a field; `sphere(k)` is the whole generator.
struct FieldLayout<'a> {
    p: &'a FieldParams,
    key: u64,
    n: u64,
    x0: f64,
    z0: f64,
    half: f64,
    margin: f64,
}

impl<'a> FieldLayout<'a> {
    fn new(p: &'a FieldParams) -> Self {
        let n = cells_per_side(p.count);
        let half_extent = n as f64 * p.spacing * 0.5;
        FieldLayout {
            p,
            key: mix64(p.seed),
            n,
            x0: p.center[0] - half_extent,
            z0: p.center[1] - half_extent,
            half: p.spacing * 0.5,
            margin: rounding_margin(p, half_extent),
        }
    }

    /// Sphere `k` sits in cell `(k % n, k / n)`. Its radius is `r`, and its centre is jittered in x
    /// and z by at most `spacing/2 − r − margin`, so the sphere stays inside its cell shrunk by
    /// `margin` on every side. Spheres in different cells are then at least `2·margin` apart in x
    /// or z before rounding, and rounding to f32 moves each centre and radius by far less than
    /// `margin` (see [`rounding_margin`]): the stored spheres never overlap.
    #[inline]
    fn sphere(&self, k: u64) -> ([f32; 3], f32, u32) {
        let p = self.p;
        let (i, j) = (k % self.n, k / self.n);
        let r = p.radius_min
            + (p.radius_max - p.radius_min) * unit(rand_u64(self.key, k, STREAM_RADIUS));
        // validate() guarantees radius_max <= half - margin, so this is never negative.
        let jitter = (self.half - r - self.margin).max(0.0);
        let jx = 2.0 * unit(rand_u64(self.key, k, STREAM_JITTER_X)) - 1.0;
        let jz = 2.0 * unit(rand_u64(self.key, k, STREAM_JITTER_Z)) - 1.0;
        let x = self.x0 + (i as f64 + 0.5) * p.spacing + jitter * jx;
        let z = self.z0 + (j as f64 + 0.5) * p.spacing + jitter * jz;
        let mirror = unit(rand_u64(self.key, k, STREAM_MIRROR)) < p.mirror_fraction;
        let list = if mirror {
            &p.mirror_materials
        } else {
            &p.diffuse_materials
        };
        let material = list[pick(rand_u64(self.key, k, STREAM_PICK), list.len())];
        let rf = r as f32;
        // y = r exactly (the same f32), so every sphere touches y = 0 from above.
        ([x as f32, rf, z as f32], rf, material)
    }
}

/// The gap kept between a sphere and its cell wall so that f32 rounding cannot make neighbours
/// overlap. Rounding moves a centre by at most |x|·2⁻²⁴ and a radius by r·2⁻²⁴; for two
/// neighbours that is below E·2⁻²² with E the largest coordinate, so E·2⁻²⁰ leaves a factor 4.
fn rounding_margin(p: &FieldParams, half_extent: f64) -> f64 {
    let extent = p.center[0].abs().max(p.center[1].abs()) + half_extent;
    extent * (1.0 / (1u64 << 20) as f64)
}

impl FieldParams {
    /// Checks ranges; messages name the field but no location.
    pub fn validate(&self) -> Result<(), String> {
        if self.count == 0 {
            return Err("count must be at least 1".into());
        }
        // The count first: a count beyond memory or a primitive id makes the rounding margin
        // below meaningless (it suggested a negative radius_max for a count above 2^63 − 1).
        check_sphere_budget(self.count, 0)?;
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return Err(format!(
                "spacing must be finite and positive, got {}",
                self.spacing
            ));
        }
        if !(self.radius_min.is_finite() && self.radius_min > 0.0) {
            return Err(format!(
                "radius_min must be finite and positive, got {}",
                self.radius_min
            ));
        }
        if !(self.radius_max.is_finite() && self.radius_max >= self.radius_min) {
            return Err(format!(
                "radius_max must be at least radius_min = {}, got {}",
                self.radius_min, self.radius_max
            ));
        }
        let half = self.spacing * 0.5;
        if self.radius_max >= half {
            return Err(format!(
                "radius_max must be below spacing/2 = {half} so that spheres cannot overlap, got {}",
                self.radius_max
            ));
        }
        if !(self.center[0].is_finite() && self.center[1].is_finite()) {
            return Err(format!("center must be finite, got {:?}", self.center));
        }
        check::radius("radius_max", self.radius_max)?;
        let n = cells_per_side(self.count);
        let half_extent = n as f64 * half;
        // The derived centres: the field spans `center ± half_extent` in x and z.
        let reach = |c: f64| c.abs() + half_extent;
        check::sphere_bounds(
            "the field",
            [
                reach(self.center[0]),
                self.radius_max,
                reach(self.center[1]),
            ],
            self.radius_max,
        )?;
        let margin = rounding_margin(self, half_extent);
        if half - margin <= self.radius_min {
            return Err(format!(
                "spacing {} leaves no room for f32 rounding in a field reaching {:e}: \
                 move center nearer the origin or use a larger spacing",
                self.spacing,
                reach(self.center[0]).max(reach(self.center[1]))
            ));
        }
        if self.radius_max > half - margin {
            return Err(format!(
                "radius_max {} leaves no room for f32 rounding in a field this large: keep it at or below {}",
                self.radius_max,
                half - margin
            ));
        }
        if !(0.0..=1.0).contains(&self.mirror_fraction) {
            return Err(format!(
                "mirror_fraction must be in [0, 1], got {}",
                self.mirror_fraction
            ));
        }
        if self.mirror_fraction > 0.0 && self.mirror_materials.is_empty() {
            return Err(format!(
                "mirror_materials must not be empty when mirror_fraction = {} > 0",
                self.mirror_fraction
            ));
        }
        if self.mirror_fraction < 1.0 && self.diffuse_materials.is_empty() {
            return Err(format!(
                "diffuse_materials must not be empty when mirror_fraction = {} < 1",
                self.mirror_fraction
            ));
        }
        Ok(())
    }
}

/// Appends `n` zeroed slots to each array of `out`, failing cleanly instead of aborting when the
/// allocation cannot be made.
fn grow(out: &mut Spheres, n: usize) -> Result<(), String> {
    let fail = |_| format!("could not allocate memory for {n} more spheres");
    out.cx.try_reserve_exact(n).map_err(fail)?;
    out.cy.try_reserve_exact(n).map_err(fail)?;
    out.cz.try_reserve_exact(n).map_err(fail)?;
    out.r.try_reserve_exact(n).map_err(fail)?;
    out.material.try_reserve_exact(n).map_err(fail)?;
    let len = out.len() + n;
    out.cx.resize(len, 0.0);
    out.cy.resize(len, 0.0);
    out.cz.resize(len, 0.0);
    out.r.resize(len, 0.0);
    out.material.resize(len, 0);
    if out.has_colors() {
        // Generated spheres have no colour of their own: white leaves their material's.
        for c in &mut out.rgb {
            c.try_reserve_exact(n).map_err(fail)?;
            c.resize(len, 1.0);
        }
    }
    Ok(())
}

/// Spheres per rayon task; large enough that scheduling is noise next to the work.
const CHUNK: usize = 1 << 14;

/// Appends the field's spheres to `out`. Checks the parameters and the memory budget first.
pub fn field(p: &FieldParams, out: &mut Spheres) -> Result<(), String> {
    p.validate()?;
    check_sphere_budget(p.count, out.len())?;
    let start = out.len();
    grow(out, p.count as usize)?;
    let layout = FieldLayout::new(p);
    let Spheres {
        cx,
        cy,
        cz,
        r,
        material,
        ..
    } = out;
    cx[start..]
        .par_chunks_mut(CHUNK)
        .zip(cy[start..].par_chunks_mut(CHUNK))
        .zip(cz[start..].par_chunks_mut(CHUNK))
        .zip(r[start..].par_chunks_mut(CHUNK))
        .zip(material[start..].par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(c, ((((cx, cy), cz), r), m))| {
            let k0 = (c * CHUNK) as u64;
            for i in 0..cx.len() {
                let (center, radius, mat) = layout.sphere(k0 + i as u64);
                cx[i] = center[0];
                cy[i] = center[1];
                cz[i] = center[2];
                r[i] = radius;
                m[i] = mat;
            }
        });
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Grid.

/// A regular `counts[0] × counts[1] × counts[2]` lattice of equal spheres, the first centred at
/// `origin`, with materials cycling as `(i + j + l) % materials.len()` (a checkerboard for two).
#[derive(Debug, Clone, PartialEq)]
pub struct GridParams {
    pub counts: [u32; 3],
    pub spacing: f64,
    pub radius: f64,
    pub origin: [f64; 3],
    pub materials: Vec<u32>,
}

impl GridParams {
    pub fn count(&self) -> u64 {
        self.counts.iter().map(|&c| c as u64).product()
    }

    pub fn validate(&self) -> Result<(), String> {
        if self.count() == 0 {
            return Err(format!(
                "counts must all be at least 1, got {:?}",
                self.counts
            ));
        }
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return Err(format!(
                "spacing must be finite and positive, got {}",
                self.spacing
            ));
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(format!(
                "radius must be finite and positive, got {}",
                self.radius
            ));
        }
        if !self.origin.iter().all(|v| v.is_finite()) {
            return Err(format!("origin must be finite, got {:?}", self.origin));
        }
        check::radius("radius", self.radius)?;
        // The derived centres: the last one on each axis is origin + (count − 1) · spacing.
        let last = |a: usize| self.origin[a] + (self.counts[a] as f64 - 1.0) * self.spacing;
        let extent = [0, 1, 2].map(|a| self.origin[a].abs().max(last(a).abs()));
        check::sphere_bounds("the grid", extent, self.radius)?;
        if self.materials.is_empty() {
            return Err("materials must not be empty".into());
        }
        Ok(())
    }
}

/// Appends the grid's spheres to `out`, x fastest, then y, then z.
pub fn grid(p: &GridParams, out: &mut Spheres) -> Result<(), String> {
    p.validate()?;
    check_sphere_budget(p.count(), out.len())?;
    let fail = |_| format!("could not allocate memory for {} more spheres", p.count());
    let n = p.count() as usize;
    out.cx.try_reserve_exact(n).map_err(fail)?;
    out.cy.try_reserve_exact(n).map_err(fail)?;
    out.cz.try_reserve_exact(n).map_err(fail)?;
    out.r.try_reserve_exact(n).map_err(fail)?;
    out.material.try_reserve_exact(n).map_err(fail)?;
    let [nx, ny, nz] = p.counts;
    let radius = p.radius as f32;
    for l in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let c = [
                    (p.origin[0] + i as f64 * p.spacing) as f32,
                    (p.origin[1] + j as f64 * p.spacing) as f32,
                    (p.origin[2] + l as f64 * p.spacing) as f32,
                ];
                let m = p.materials[(i as usize + j as usize + l as usize) % p.materials.len()];
                out.push(c, radius, m);
            }
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Dense field (the anchor scene of ../shared/anchors/SCENE.md).

/// SCENE.md's "field": `count` spheres in layers of cells filling the box
/// `[-W, W] × [0, H] × [-W, W]`, picked by Knuth's algorithm S, plus the ground sphere of radius
/// 1e4 as the last sphere. Reproduces `gen_spheres.c` exactly: same spheres, same order.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseFieldParams {
    pub count: u64,
    pub seed: u64,
    pub diffuse_material: u32,
    pub mirror_material: u32,
    /// The ground sphere's material; `None` leaves the ground out (SCENE.md's no-ground variant).
    pub ground_material: Option<u32>,
}

/// SCENE.md's box half-width `W` and height `H`.
const DENSE_W: f64 = 100.0;
const DENSE_H: f64 = 8.0;
/// The ground sphere of SCENE.md section 3: centre (0, −1e4, 0), radius 1e4.
const DENSE_GROUND: [f64; 4] = [0.0, -10000.0, 0.0, 10000.0];

/// One sphere of the dense field in the generator's f64, before the `%.6f` text is read as f32.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DenseSphere {
    /// `x y z radius`.
    pub xyzr: [f64; 4],
    pub mirror: bool,
}

/// SCENE.md's sequential splitmix64 (`state` advances by the golden gamma per call).
struct SplitMix(u64);

impl SplitMix {
    #[inline]
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GOLDEN);
        mix64(self.0)
    }

    /// `(next() >> 40) · 2⁻²⁴`: 24 bits, exact in f64.
    #[inline]
    fn unit(&mut self) -> f64 {
        (self.next() >> 40) as f64 * (1.0 / 16_777_216.0)
    }
}

/// Layers `m`, columns `n` and cells `M = n·n·m` for `count` spheres (SCENE.md section 2).
pub fn dense_field_layout(count: u64) -> (u64, u64, u64) {
    let cube = |m: u64| (2 * m - 1).pow(3);
    let mut m = 1u64;
    while 625 * cube(m + 1) <= 8 * count {
        m += 1;
    }
    let mut n = 1u64;
    while n * n * m < count {
        n += 1;
    }
    (m, n, n * n * m)
}

/// The dense field's spheres in f64, field spheres in SCENE.md's order then the ground (if
/// `ground`). Sequential: algorithm S draws one number per visited cell, so a sphere's draws
/// depend on every earlier selection. Rust does not contract `a * b + c` into FMA, so this is
/// the same double arithmetic as `gcc -ffp-contract=off`.
pub fn dense_field_f64(count: u64, seed: u64, ground: bool) -> Vec<DenseSphere> {
    let (m, n, cells) = dense_field_layout(count);
    let cx = 2.0 * DENSE_W / n as f64;
    let cy = DENSE_H / m as f64;
    let cz = cx;
    let cmin = cx.min(cy);
    let mut rng = SplitMix(seed);
    let mut out = Vec::with_capacity(count as usize + ground as usize);
    let mut k = 0u64;
    'cells: for iy in 0..m {
        for iz in 0..n {
            for ix in 0..n {
                if out.len() as u64 == count {
                    break 'cells;
                }
                let selected = out.len() as u64;
                let pick = rng.next() % (cells - k) < count - selected;
                k += 1;
                if !pick {
                    continue;
                }
                let r = cmin * (0.20 + 0.25 * rng.unit());
                let x = -DENSE_W + ix as f64 * cx + r + rng.unit() * (cx - 2.0 * r);
                let y = iy as f64 * cy + r + rng.unit() * (cy - 2.0 * r);
                let z = -DENSE_W + iz as f64 * cz + r + rng.unit() * (cz - 2.0 * r);
                let mirror = rng.next() >> 63 == 1;
                out.push(DenseSphere {
                    xyzr: [x, y, z, r],
                    mirror,
                });
            }
        }
    }
    if ground {
        out.push(DenseSphere {
            xyzr: DENSE_GROUND,
            mirror: false,
        });
    }
    out
}

/// `v` as SCENE.md's file holds it: printed with `%.6f`, then parsed into f32. Going through the
/// decimal text is what makes the spheres equal the file's: rounding the f64 straight to f32
/// differs from the file in the last bit for most coordinates of magnitude above 1.
///
/// Most values take `via_decimal_exact`, the same result without the text, which was most of
/// the dense field's load time: `wavetrace info`, 2 threads, three alternating rounds, load
/// 346/326/392 → 108/145/103 ms at 1M spheres, 45.7 → 11.4 ms at 100k (the same spheres, bit
/// for bit: the SHA-256 and decimal tests below). The rare value it cannot settle goes through
/// the text.
fn via_decimal(v: f64, buf: &mut String) -> f32 {
    via_decimal_exact(v).unwrap_or_else(|| via_decimal_text(v, buf))
}

/// `via_decimal` by integer arithmetic, or `None` where that would need more care than it
/// takes (a tie at the sixth decimal, a magnitude beyond 2⁵³ millionths, a quotient next to
/// an f32 rounding midpoint; none of them occurs in SCENE.md's field).
///
/// 1. The six-decimal rounding: `v = m · 2^e` exactly (`m` < 2⁵³), so `v · 10⁶ = m · 10⁶ · 2^e`
///    is an exact 128-bit integer shifted right by `−e`; the shifted-out bits decide the
///    rounding to nearest, and an exact tie (which `{:.6}` and printf might round differently
///    from each other's conventions) is left to the text.
/// 2. The parse: `N / 10⁶` for the rounded integer `N` < 2⁵³ is one correctly rounded f64
///    division (both operands exact), then a rounding to f32. Rounding twice can differ from
///    rounding once only when the f64 quotient lies within an f64 ulp of a midpoint between
///    two f32s (the true quotient is within half an ulp of it): the 29 mantissa bits f32
///    drops are then `2²⁸` or next to it, and those are left to the text.
fn via_decimal_exact(v: f64) -> Option<f32> {
    const SCALE: u128 = 1_000_000;
    let bits = v.to_bits();
    let negative = bits >> 63 == 1;
    let exp_bits = ((bits >> 52) & 0x7ff) as i32;
    let frac = bits & ((1u64 << 52) - 1);
    if exp_bits == 0x7ff {
        return None; // inf or NaN
    }
    // v = m · 2^e, subnormals included.
    let (m, e) = if exp_bits == 0 {
        (frac, -1074)
    } else {
        (frac | 1u64 << 52, exp_bits - 1075)
    };
    let p = m as u128 * SCALE;
    let n: u128 = if e >= 0 {
        if e > 20 {
            return None;
        }
        p << e
    } else {
        let s = -e as u32;
        if s >= 127 {
            // Below 2⁻⁷⁴ · 10⁶: rounds to zero (the tie at half a millionth is far above).
            0
        } else {
            let (q, rem, half) = (p >> s, p & ((1u128 << s) - 1), 1u128 << (s - 1));
            if rem == half {
                return None;
            }
            q + (rem > half) as u128
        }
    };
    if n >= 1 << 53 {
        return None;
    }
    // `n` < 2⁵³ (checked above): through u64, one instruction instead of a 128-bit conversion.
    let quotient = n as u64 as f64 / SCALE as f64;
    if n != 0 {
        let dropped = quotient.to_bits() & ((1u64 << 29) - 1);
        if dropped.abs_diff(1 << 28) <= 1 {
            return None;
        }
    }
    let f = quotient as f32;
    Some(if negative { -f } else { f })
}

/// `via_decimal` through the text itself.
fn via_decimal_text(v: f64, buf: &mut String) -> f32 {
    use std::fmt::Write;
    buf.clear();
    // Rust's `{:.6}` is exact decimal rounding like C's printf (ties at 6 decimals need an odd
    // multiple of 2⁻⁷, which the generator's 24-bit draws never produce away from the ground).
    write!(buf, "{v:.6}").expect("writing to a String cannot fail");
    buf.parse().expect("a formatted f64 parses as f32")
}

/// The line of `gen_spheres.c`'s output for `s` (with its newline).
pub fn dense_field_line(s: &DenseSphere) -> String {
    let [x, y, z, r] = s.xyzr;
    format!("{x:.6} {y:.6} {z:.6} {r:.6} {}\n", s.mirror as u8)
}

impl DenseFieldParams {
    pub fn validate(&self) -> Result<(), String> {
        if self.count == 0 {
            return Err("count must be at least 1".into());
        }
        Ok(())
    }

    /// Spheres this generator appends, the ground included.
    pub fn total(&self) -> u64 {
        self.count
            .saturating_add(self.ground_material.is_some() as u64)
    }
}

/// Appends the dense field's spheres (and the ground sphere, if it has a material) to `out`.
pub fn dense_field(p: &DenseFieldParams, out: &mut Spheres) -> Result<(), String> {
    p.validate()?;
    check_sphere_budget(p.total(), out.len())?;
    let spheres = dense_field_f64(p.count, p.seed, p.ground_material.is_some());
    let start = out.len();
    grow(out, spheres.len())?;
    let Spheres {
        cx,
        cy,
        cz,
        r,
        material,
        ..
    } = out;
    let ground_index = p.count as usize;
    cx[start..]
        .par_chunks_mut(CHUNK)
        .zip(cy[start..].par_chunks_mut(CHUNK))
        .zip(cz[start..].par_chunks_mut(CHUNK))
        .zip(r[start..].par_chunks_mut(CHUNK))
        .zip(material[start..].par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(c, ((((cx, cy), cz), r), m))| {
            let mut buf = String::with_capacity(32);
            for i in 0..cx.len() {
                let k = c * CHUNK + i;
                let s = &spheres[k];
                cx[i] = via_decimal(s.xyzr[0], &mut buf);
                cy[i] = via_decimal(s.xyzr[1], &mut buf);
                cz[i] = via_decimal(s.xyzr[2], &mut buf);
                r[i] = via_decimal(s.xyzr[3], &mut buf);
                m[i] = match (k == ground_index, s.mirror) {
                    (true, _) => p.ground_material.unwrap_or(p.diffuse_material),
                    (false, true) => p.mirror_material,
                    (false, false) => p.diffuse_material,
                };
            }
        });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(count: u64) -> FieldParams {
        FieldParams {
            count,
            seed: 7,
            diffuse_materials: vec![0, 1],
            mirror_materials: vec![2],
            ..FieldParams::default()
        }
    }

    fn generate(p: &FieldParams) -> Spheres {
        let mut s = Spheres::default();
        field(p, &mut s).unwrap();
        s
    }

    fn overlap(s: &Spheres, a: usize, b: usize) -> bool {
        let (ca, cb) = (s.center(a), s.center(b));
        let d2: f64 = (0..3).map(|i| (ca[i] as f64 - cb[i] as f64).powi(2)).sum();
        let rr = s.r[a] as f64 + s.r[b] as f64;
        d2 < rr * rr
    }

    /// SHA-256 of `gen_spheres N` (SCENE.md section 2), N = 1000 and 100,000.
    const DENSE_SHA_1000: &str = "14c51f89687e602f680305652efa6856cdc9799aa998863ec84df47abfc2757a";
    const DENSE_SHA_100K: &str = "57935c09f99c599a41783a58e98c6f3701e397e3850ab63e0b0d54322785ffdd";

    fn dense_sha(count: u64) -> String {
        use sha2::{Digest, Sha256};
        let mut h = Sha256::new();
        for s in dense_field_f64(count, 1, true) {
            h.update(dense_field_line(&s).as_bytes());
        }
        h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }

    #[test]
    fn dense_field_text_matches_scene_md_sha256() {
        assert_eq!(dense_sha(1000), DENSE_SHA_1000);
        assert_eq!(dense_sha(100_000), DENSE_SHA_100K);
    }

    #[test]
    fn dense_field_layout_matches_scene_md_table() {
        assert_eq!(dense_field_layout(1000), (1, 32, 1024));
        assert_eq!(dense_field_layout(100_000), (5, 142, 100_820));
        assert_eq!(dense_field_layout(1_000_000), (12, 289, 1_002_252));
    }

    /// The integer route of `via_decimal` must give the text's f32 wherever it answers, and
    /// leave the hard cases to the text: exact ties at the sixth decimal (odd multiples of
    /// 2⁻⁷), quotients next to an f32 midpoint, huge and non-finite values. The values: the
    /// generator's own (dense field 100k), uniform draws at the field's and the ground's
    /// scales, values a hair either side of half a millionth, and random bit patterns.
    #[test]
    fn decimal_round_trip_by_integers_matches_the_text() {
        let mut buf = String::new();
        let mut check = |v: f64| {
            let text = via_decimal_text(v, &mut buf);
            match via_decimal_exact(v) {
                Some(f) => {
                    assert_eq!(f.to_bits(), text.to_bits(), "{v:e}: {f:e} against {text:e}");
                    1
                }
                None => 0,
            }
        };
        let mut settled = 0u64;
        let field = dense_field_f64(100_000, 1, true);
        for s in &field {
            for v in s.xyzr {
                settled += check(v);
            }
        }
        // The field's values nearly all take the integer route (or the speed-up is lost).
        assert!(
            settled as f64 >= 0.999 * 4.0 * field.len() as f64,
            "{settled}"
        );
        let mut rng = SplitMix(7);
        for _ in 0..200_000 {
            let u = rng.unit() * 2.0 - 1.0;
            check(u * 200.0);
            check(u * 1.0e4);
            check(u * 1.0e-5);
            check(f64::from_bits(rng.next() >> 2) * if u < 0.0 { -1.0 } else { 1.0 });
        }
        for k in 0..10_000u64 {
            let half = (k as f64 + 0.5) * 1e-6;
            for v in [
                half,
                f64::from_bits(half.to_bits() + 1),
                f64::from_bits(half.to_bits() - 1),
            ] {
                check(v);
                check(-v);
            }
            // An exact tie: an odd multiple of 2⁻⁷.
            let tie = (2 * k + 1) as f64 / 128.0;
            assert_eq!(via_decimal_exact(tie), None, "{tie}");
        }
        // The integer route's other branches and limits: magnitudes from 2⁵² to 2⁷³ (the
        // left shift), around 2⁵³ millionths (its upper limit), negative subnormals, ties far
        // above 1 (2²⁰ + 2⁻⁷), and values at an f32 midpoint above 2¹⁸ (`2¹⁸ + 2⁻⁶` and its
        // neighbours; there the midpoint guard sends them to the text).
        let limit = 9_007_199_254.740_992f64;
        for step in 0..2_000u64 {
            let u = rng.unit();
            check(2f64.powi(52) * (1.0 + u) * 2f64.powi((step % 22) as i32));
            check(f64::from_bits(limit.to_bits() - 1_000 + step));
            check(-f64::from_bits(step + 1));
            let tie = 2f64.powi(20) + (2 * step + 1) as f64 / 128.0;
            assert_eq!(via_decimal_exact(tie), None, "{tie}");
            let midpoint = 262_144.0 + (2 * step + 1) as f64 / 64.0;
            for v in [
                midpoint,
                f64::from_bits(midpoint.to_bits() - 1),
                f64::from_bits(midpoint.to_bits() + 1),
            ] {
                // On the midpoint itself the guard must leave the value to the text.
                assert!(v != midpoint || via_decimal_exact(v).is_none(), "{v}");
                check(v);
            }
        }
        for v in [
            0.0,
            -0.0,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NAN,
            5e-324,
            0.5e-6,
            9.0e9,
        ] {
            let want = via_decimal_text(v, &mut buf);
            let got = via_decimal(v, &mut buf);
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "{v:e}"
            );
        }
    }

    #[test]
    fn dense_field_spheres_are_the_files_decimals_read_as_f32() {
        let p = DenseFieldParams {
            count: 1000,
            seed: 1,
            diffuse_material: 3,
            mirror_material: 4,
            ground_material: Some(5),
        };
        let mut s = Spheres::default();
        dense_field(&p, &mut s).unwrap();
        let reference = dense_field_f64(1000, 1, true);
        assert_eq!(s.len(), 1001);
        let mut mirrors = 0;
        for (k, line) in reference.iter().map(dense_field_line).enumerate() {
            // What a reader of the file gets: each field parsed as f32.
            let f: Vec<&str> = line.split_whitespace().collect();
            let v: Vec<f32> = f[..4].iter().map(|x| x.parse().unwrap()).collect();
            assert_eq!(
                [s.cx[k], s.cy[k], s.cz[k], s.r[k]],
                [v[0], v[1], v[2], v[3]],
                "{k}"
            );
            let want = match (k, f[4]) {
                (1000, _) => 5,
                (_, "1") => 4,
                _ => 3,
            };
            assert_eq!(s.material[k], want, "sphere {k}");
            mirrors += (s.material[k] == 4) as u32;
        }
        // SCENE.md's table: 497 mirrors at N = 1000.
        assert_eq!(mirrors, 497);
        assert_eq!(
            [s.cx[1000], s.cy[1000], s.r[1000]],
            [0.0, -10000.0, 10000.0]
        );
        // Without a ground material the ground sphere is left out.
        let mut t = Spheres::default();
        dense_field(
            &DenseFieldParams {
                ground_material: None,
                ..p
            },
            &mut t,
        )
        .unwrap();
        assert_eq!(t.len(), 1000);
        assert_eq!(t.cx[..], s.cx[..1000]);
    }

    #[test]
    fn field_is_deterministic_across_runs_and_thread_counts() {
        let p = params(100_000);
        let a = generate(&p);
        let b = generate(&p);
        assert_eq!(a, b);
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| generate(&p));
        assert_eq!(a, one);
        let three = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap()
            .install(|| generate(&p));
        assert_eq!(a, three);
        // A different seed gives a different field.
        let c = generate(&FieldParams { seed: 8, ..p });
        assert_ne!(a.cx, c.cx);
    }

    #[test]
    fn field_spheres_do_not_overlap_brute_force() {
        let s = generate(&params(3000));
        assert_eq!(s.len(), 3000);
        for a in 0..s.len() {
            for b in a + 1..s.len() {
                assert!(!overlap(&s, a, b), "spheres {a} and {b} overlap");
            }
        }
    }

    #[test]
    fn field_spheres_do_not_overlap_neighbours_far_from_origin() {
        // Far from the origin f32 rounding is coarsest; the margin must still keep cells apart.
        let p = FieldParams {
            center: [20000.0, -35000.0],
            // margin here is 35100·2⁻²⁰ ≈ 0.033, so 0.46 leaves the jitter ~0.007 at most.
            radius_min: 0.3,
            radius_max: 0.46,
            ..params(40_000)
        };
        let s = generate(&p);
        let n = cells_per_side(p.count) as usize;
        let mut checked = 0;
        for k in 0..s.len() {
            let (i, j) = (k % n, k / n);
            for (di, dj) in [(1i64, 0i64), (0, 1), (1, 1), (-1, 1)] {
                let (ni, nj) = (i as i64 + di, j as i64 + dj);
                if ni < 0 || ni >= n as i64 {
                    continue;
                }
                let other = nj as usize * n + ni as usize;
                if other < s.len() {
                    assert!(!overlap(&s, k, other), "spheres {k} and {other} overlap");
                    checked += 1;
                }
            }
        }
        assert!(checked > 100_000);
    }

    #[test]
    fn field_spheres_rest_on_ground_within_radius_range() {
        let p = params(5000);
        let s = generate(&p);
        for k in 0..s.len() {
            assert_eq!(s.cy[k], s.r[k], "sphere {k} does not touch y = 0");
            assert!(s.r[k] >= p.radius_min as f32 && s.r[k] <= p.radius_max as f32);
        }
    }

    #[test]
    fn field_is_centred_and_spans_n_cells() {
        let p = FieldParams {
            center: [10.0, -4.0],
            ..params(10_000)
        };
        let s = generate(&p);
        let (min_x, max_x) =
            s.cx.iter()
                .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        let (min_z, max_z) =
            s.cz.iter()
                .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        // 100 cells of 1.0 centred at (10, -4): centres within [-40, 60] x [-54, 46], near the edges.
        assert!(
            min_x >= -40.0 && max_x <= 60.0 && min_x < -39.0 && max_x > 59.0,
            "{min_x} {max_x}"
        );
        assert!(
            min_z >= -54.0 && max_z <= 46.0 && min_z < -53.0 && max_z > 45.0,
            "{min_z} {max_z}"
        );
    }

    #[test]
    fn field_mirror_fraction_is_close_to_requested() {
        for fraction in [0.5, 0.2] {
            let p = FieldParams {
                mirror_fraction: fraction,
                ..params(100_000)
            };
            let s = generate(&p);
            let mirrors = s.material.iter().filter(|&&m| m == 2).count() as f64;
            let expected = fraction * 100_000.0;
            // 5 sigma of a binomial with n = 1e5 is at most ~790.
            assert!(
                (mirrors - expected).abs() < 800.0,
                "fraction {fraction}: {mirrors} mirrors"
            );
            // The diffuse pick is uniform between the two diffuse materials.
            let zeros = s.material.iter().filter(|&&m| m == 0).count() as f64;
            let ones = s.material.iter().filter(|&&m| m == 1).count() as f64;
            assert!((zeros - ones).abs() < 1600.0, "{zeros} vs {ones}");
        }
    }

    #[test]
    fn field_with_no_mirrors_uses_only_diffuse() {
        let p = FieldParams {
            mirror_fraction: 0.0,
            mirror_materials: vec![],
            ..params(1000)
        };
        assert!(generate(&p).material.iter().all(|&m| m < 2));
    }

    #[test]
    fn field_appends_after_existing_spheres() {
        let mut s = Spheres::default();
        s.push([1.0, 2.0, 3.0], 0.5, 9);
        field(&params(100), &mut s).unwrap();
        assert_eq!(s.len(), 101);
        assert_eq!(s.center(0), [1.0, 2.0, 3.0]);
        assert_eq!(s.cx[1..], generate(&params(100)).cx[..]);
    }

    #[test]
    fn field_rejects_bad_parameters() {
        let cases: Vec<(FieldParams, &str)> = vec![
            (params(0), "count"),
            (
                FieldParams {
                    spacing: 0.0,
                    ..params(10)
                },
                "spacing",
            ),
            (
                FieldParams {
                    radius_min: -0.1,
                    ..params(10)
                },
                "radius_min",
            ),
            (
                FieldParams {
                    radius_max: 0.1,
                    ..params(10)
                },
                "radius_max",
            ),
            (
                FieldParams {
                    radius_max: 0.5,
                    ..params(10)
                },
                "spacing/2",
            ),
            (
                FieldParams {
                    mirror_fraction: 1.5,
                    ..params(10)
                },
                "mirror_fraction",
            ),
            (
                FieldParams {
                    mirror_fraction: f64::NAN,
                    ..params(10)
                },
                "mirror_fraction",
            ),
            (
                FieldParams {
                    mirror_materials: vec![],
                    ..params(10)
                },
                "mirror_materials",
            ),
            (
                FieldParams {
                    diffuse_materials: vec![],
                    ..params(10)
                },
                "diffuse_materials",
            ),
            (
                FieldParams {
                    count: 5_000_000_000,
                    ..params(10)
                },
                "count 5000000000",
            ),
            (
                FieldParams {
                    center: [1e9, 0.0],
                    ..params(10)
                },
                "rounding",
            ),
        ];
        for (p, needle) in cases {
            let err = field(&p, &mut Spheres::default()).unwrap_err();
            assert!(err.contains(needle), "{needle:?} not in {err:?}");
        }
    }

    #[test]
    fn cells_per_side_is_the_ceiling_square_root() {
        for (count, n) in [
            (1, 1),
            (2, 2),
            (4, 2),
            (5, 3),
            (100, 10),
            (101, 11),
            (1_000_000, 1000),
        ] {
            assert_eq!(cells_per_side(count), n, "count {count}");
        }
    }

    #[test]
    fn grid_lays_out_lattice_with_cycling_materials() {
        let p = GridParams {
            counts: [3, 2, 2],
            spacing: 2.0,
            radius: 0.5,
            origin: [1.0, 0.0, 0.0],
            materials: vec![4, 5],
        };
        let mut s = Spheres::default();
        grid(&p, &mut s).unwrap();
        assert_eq!(s.len(), 12);
        assert_eq!(s.center(0), [1.0, 0.0, 0.0]);
        assert_eq!(s.center(1), [3.0, 0.0, 0.0]);
        assert_eq!(s.center(3), [1.0, 2.0, 0.0]);
        assert_eq!(s.center(11), [5.0, 2.0, 2.0]);
        assert_eq!(&s.material[..4], &[4, 5, 4, 5]);
        assert!(
            grid(
                &GridParams {
                    counts: [0, 1, 1],
                    ..p.clone()
                },
                &mut s
            )
            .unwrap_err()
            .contains("counts")
        );
        assert!(
            grid(
                &GridParams {
                    materials: vec![],
                    ..p
                },
                &mut s
            )
            .unwrap_err()
            .contains("materials")
        );
    }
}
