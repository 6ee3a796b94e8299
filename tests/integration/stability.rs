//! Numerical stability on the hard cases of DESIGN.md ("Numerics: known hard cases and known
//! remedies"). Every case runs the f32 scalar reference and the 8-wide packet path on the same f32
//! scene as the f64 reference, which is the ground truth.
//!
//! The checks are functions that return what they measured, so the `*_is_caught_by_*` tests run
//! the very same checks under the naive sphere formula or a fixed epsilon offset and assert that
//! they report failures: a check that can only pass is a defect (STYLE.md).

use crate::common::{Rng, accel, resized, scenes_dir, shipped_scene_paths};

use glam::{DVec3, Vec3A};
use wavetrace::accel::{Accel, QueryStats};
use wavetrace::geometry::offset::{offset1, offset8, shadow_tmax1, shadow_tmax8};
use wavetrace::geometry::{Hit1, Hit8, Ray1, RayPacket8, sphere};
use wavetrace::real::{Real, Vec3R};
use wavetrace::render::{self, Framebuffer, Mode, Stats};
use wavetrace::scene::{
    self, Camera, Material, MaterialKind, OffsetMode, Planes, Scene, Settings, SphereFormula,
    Spheres, prim_id,
};
use wavetrace::simd::{self, LANES, Vec3x8};

// ---------------------------------------------------------------------------------------------
// Tolerances. Each names the rounding it absorbs.

const EPS32: f64 = f32::EPSILON as f64;

/// Relative `t` error allowed where the quadratic is well conditioned: `t = c/q` or `q/a` is a
/// handful of roundings from exact with no cancellation (Ray Tracing Gems, ch. 7).
const T_TOL: f64 = 4.0 * EPS32;

/// Half-width, relative to `r`, of the silhouette band of a sphere seen along a coordinate axis.
/// There the perpendicular part `l = f + (b/a)·d` of Hearn & Baker's discriminant has only small
/// components, so `r² − |l|²` is a few roundings of `r²`: hit/miss may flip only within ~ε·r.
const SILHOUETTE_BAND_ON_AXIS: f64 = 8.0 * EPS32;

/// Half-width, in units in the last place of `|O − C|`, of the silhouette band of a far sphere in
/// a generic direction. Then `l` is the difference of two vectors of length `|O − C|` rounded to
/// f32, so its error is a fraction of an ULP of that distance whatever the formula: the limit of
/// f32 itself (measured worst: 0.45 ULP).
const SILHOUETTE_BAND_ULPS: f64 = 1.0;

/// The relative `t` error allowed for a hit seen from `h` above a sphere of radius `R`. The kernel
/// forms `c = |f|² − r²` correctly rounded and `b² − a·c` without cancellation there, so where
/// `f = O − C` is exact in f32 (the planet layout, and the floor layout at h = 1) `t` is a few
/// roundings from f64's: `GROUND_T_TOL` (the bound, 8.4 ε). Where `O − C` itself rounds
/// (the floor layout at h = 1e-2: |f| ≈ R, ulp 9.8e-4), the sphere is moved by up to half an
/// ulp of R against h, which no formula can undo: `ε·R/h`. (Before c was correctly rounded,
/// c = |f|² − r² cancelled from R² down to 2Rh and this was the bound everywhere: measured up to
/// 1.8e-4 at R = 1e4, h = 1.)
const GROUND_T_TOL: f64 = 1e-6;

fn ground_t_tol(radius: f32, height: f32, layout: Layout) -> f64 {
    let (o, c) = match layout {
        Layout::Floor => (height, -radius),
        Layout::Planet => (radius + height, 0.0),
    };
    if (o - c) as f64 == o as f64 - c as f64 {
        GROUND_T_TOL
    } else {
        EPS32 * radius as f64 / height as f64
    }
}

// ---------------------------------------------------------------------------------------------
// Scenes, rays and the three paths.

/// The fixed-epsilon setting the "can fail" tests use: the scene file's default `epsilon`.
const FIXED_EPSILON: OffsetMode = OffsetMode::Epsilon(1e-4);

fn settings(formula: SphereFormula, offset: OffsetMode) -> Settings {
    Settings {
        sphere_formula: formula,
        offset,
        ..Settings::default()
    }
}

fn robust() -> Settings {
    Settings::default()
}

fn naive() -> Settings {
    settings(SphereFormula::Naive, OffsetMode::Scaled)
}

fn fixed_epsilon() -> Settings {
    settings(SphereFormula::Robust, FIXED_EPSILON)
}

/// A sphere as `(centre, radius)`.
type Sphere = ([f32; 3], f32);

/// A scene of diffuse spheres `(centre, radius)` and planes `(normal, offset)`, no lights.
fn scene_of(spheres: &[Sphere], planes: &[([f32; 3], f32)], settings: Settings) -> Scene {
    let mut s = Spheres::default();
    for &(c, r) in spheres {
        s.push(c, r, 0);
    }
    let mut p = Planes::default();
    for &(n, d) in planes {
        p.push(n, d, 0);
    }
    Scene {
        spheres: s,
        planes: p,
        triangles: Default::default(),
        materials: vec![Material {
            kind: MaterialKind::Diffuse,
            color: [0.8; 3],
        }],
        lights: Vec::new(),
        camera: Camera {
            position: [0.0, 0.0, -1.0],
            look_at: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            vfov_deg: 40.0,
            width: 8,
            height: 8,
            projection: Default::default(),
            fit: false,
        },
        settings,
    }
}

fn ray32(o: [f32; 3], d: [f32; 3], tmax: f32) -> Ray1<f32> {
    Ray1 {
        origin: Vec3A::from_array(o),
        dir: Vec3A::from_array(d),
        tmax,
    }
}

/// The same f32 ray, exactly, in f64.
fn ray64(r: &Ray1<f32>) -> Ray1<f64> {
    Ray1 {
        origin: r.origin.as_dvec3(),
        dir: r.dir.as_dvec3(),
        tmax: r.tmax as f64,
    }
}

fn a3(v: Vec3A) -> [f32; 3] {
    v.to_array()
}

/// `v` rounded to f32 and normalized in f32, as the renderers normalize.
fn unit32(v: DVec3) -> [f32; 3] {
    a3(f32::normalize(v.as_vec3a()))
}

/// The paths a result is compared over; f64 is the ground truth.
const F64: usize = 0;
const F32: usize = 1;
const PACKET: usize = 2;
const PATHS: [&str; 3] = ["f64", "f32", "packet"];

/// Runs `f` on `rays` in packets of eight. The tail packet's missing lanes are inactive and hold
/// NaN rays, which the kernels must leave alone.
fn for_packets(rays: &[Ray1<f32>], mut f: impl FnMut(usize, &RayPacket8)) {
    let nan = ray32([f32::NAN; 3], [f32::NAN; 3], f32::NAN);
    for (k, chunk) in rays.chunks(LANES).enumerate() {
        let lanes = std::array::from_fn(|i| chunk.get(i).copied().unwrap_or(nan));
        f(
            k * LANES,
            &RayPacket8::from_rays(&lanes, (1u32 << chunk.len()) - 1),
        );
    }
}

/// A hit in any path, widened to f64.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Hit {
    t: f64,
    prim: u32,
}

impl Hit {
    fn is_hit(&self) -> bool {
        self.prim != prim_id::MISS
    }
}

fn widen<R: Real>(h: Hit1<R>) -> Hit {
    Hit {
        t: h.t.to_f64(),
        prim: h.prim,
    }
}

/// Closest hits of `rays` in the three paths: `[f64, f32, packet][ray]`.
fn closest_all(accel: &Accel, rays: &[Ray1<f32>]) -> [Vec<Hit>; 3] {
    let mut q = QueryStats::default();
    let h64 = rays
        .iter()
        .map(|r| widen(accel.closest1(&ray64(r), &mut q)))
        .collect();
    let h32 = rays
        .iter()
        .map(|r| widen(accel.closest1(r, &mut q)))
        .collect();
    let mut h8 = vec![Hit { t: 0.0, prim: 0 }; rays.len()];
    for_packets(rays, |first, p| {
        let hit = accel.closest8(p, &mut q);
        for i in 0..LANES.min(rays.len() - first) {
            h8[first + i] = widen(hit.lane(i));
        }
    });
    [h64, h32, h8]
}

/// The shading normals the three paths rebuild for the hits of `rays` (`sphere::surface1` in
/// f64 and f32, `sphere::surface8` in packets), widened to f64; `None` where a path missed or
/// hit something other than a sphere.
fn normals_all(accel: &Accel, rays: &[Ray1<f32>]) -> [Vec<Option<DVec3>>; 3] {
    let n64 = rays
        .iter()
        .map(|r| surface1(accel, &ray64(r)).map(|(_, _, n)| n))
        .collect();
    let n32 = rays
        .iter()
        .map(|r| surface1(accel, r).map(|(_, _, n)| n.as_dvec3()))
        .collect();
    let mut n8 = vec![None; rays.len()];
    for_packets(rays, |first, p| {
        let (bits, _, _, n) = surface8(accel, p);
        for i in 0..LANES.min(rays.len() - first) {
            if bits & (1 << i) != 0 {
                n8[first + i] = Some(Vec3A::from_array(n.lane(i)).as_dvec3());
            }
        }
    });
    [n64, n32, n8]
}

/// `|t − t64| / t64`.
fn rel_err(t: f64, t64: f64) -> f64 {
    ((t - t64) / t64).abs()
}

/// Distance of the ray's line from `c`, in f64 from the f32 inputs: `|f × d| / |d|`, which does
/// not cancel the way `|f|² − (f·d)²` does.
fn line_distance(r: &Ray1<f32>, c: [f32; 3]) -> f64 {
    let f = r.origin.as_dvec3() - Vec3A::from_array(c).as_dvec3();
    let d = r.dir.as_dvec3();
    f.cross(d).length() / d.length()
}

// ---------------------------------------------------------------------------------------------
// Hit/miss near a silhouette: tiny spheres far away, and grazing rays.

/// Hit/miss and t of a set of rays against one sphere, each path compared with f64.
#[derive(Debug, Default)]
struct Silhouette {
    rays: usize,
    f64_hits: usize,
    /// Rays whose hit/miss differs from f64 (for f64: from the exact geometry, `ρ < r`) although
    /// their line passes farther than the band from the silhouette.
    wrong: [usize; 3],
    /// Disagreements inside the band, which are allowed.
    in_band: [usize; 3],
    /// The largest `|ρ − r|` of any disagreement, in world units.
    worst_gap: [f64; 3],
    /// Hits (in f64 and the path) whose `t` is farther than `t_tol` (relative) from f64's.
    t_wrong: [usize; 3],
    t_err: [f64; 3],
    /// Hits whose shading normal is farther from f64's than `NORMAL_ULPS` allows (when checked),
    /// and the largest error in units of that bound.
    n_wrong: [usize; 3],
    n_err: [f64; 3],
}

impl Silhouette {
    fn failures(&self) -> usize {
        self.wrong.iter().sum::<usize>()
            + self.t_wrong.iter().sum::<usize>()
            + self.n_wrong.iter().sum::<usize>()
    }
}

/// The shading normal's allowed error against f64, in units of `ε·(1 + r/s)` with
/// `s = √(r² − ρ²)` the half-chord: its components across the ray are `l/r`, a few roundings;
/// along the ray it is `s/r`, whose error grows as `ε·r/s` towards the rim (the discriminant's
/// few-ε error under the square root). Before shading used the hit's offset in the sphere's
/// frame, a world-space `P` at 1e4 put this error at ~1 (the f32 spacing is the radius).
const NORMAL_ULPS: f64 = 8.0;

/// Compares the shading normals of the hits of `rays` on the one sphere `(c, r)` with f64's.
fn normal_check(accel: &Accel, c: [f32; 3], r: f32, rays: &[Ray1<f32>], s: &mut Silhouette) {
    let n = normals_all(accel, rays);
    for (i, ray) in rays.iter().enumerate() {
        let Some(n64) = n[F64][i] else { continue };
        let rho = line_distance(ray, c);
        let r = r as f64;
        let half_chord = ((r - rho).max(0.0) * (r + rho)).sqrt();
        let unit = EPS32 * (1.0 + r / half_chord);
        for path in [F32, PACKET] {
            if let Some(n) = n[path][i] {
                let e = (n - n64).length() / unit;
                s.n_err[path] = s.n_err[path].max(e);
                s.n_wrong[path] += (e > NORMAL_ULPS) as usize;
            }
        }
    }
}

/// Compares hit/miss against the one sphere `(c, r)` of `accel`. `band` is the distance from the
/// silhouette (`|ρ − r|`, world units) within which a path may disagree with f64.
fn silhouette_check(
    accel: &Accel,
    c: [f32; 3],
    r: f32,
    rays: &[Ray1<f32>],
    band: f64,
    t_tol: f64,
) -> Silhouette {
    let hits = closest_all(accel, rays);
    let mut s = Silhouette {
        rays: rays.len(),
        ..Default::default()
    };
    for (i, ray) in rays.iter().enumerate() {
        let rho = line_distance(ray, c);
        let gap = (rho - r as f64).abs();
        let h64 = hits[F64][i];
        s.f64_hits += h64.is_hit() as usize;
        // The exact geometry for f64 (the sphere is in front of every origin used here).
        let truth = [rho < r as f64, h64.is_hit(), h64.is_hit()];
        for path in [F64, F32, PACKET] {
            let h = hits[path][i];
            if h.t.is_nan() {
                s.wrong[path] += 1;
                continue;
            }
            if h.is_hit() != truth[path] {
                if gap > band {
                    s.wrong[path] += 1;
                } else {
                    s.in_band[path] += 1;
                }
                s.worst_gap[path] = s.worst_gap[path].max(gap);
            } else if path != F64 && h.is_hit() {
                let e = rel_err(h.t, h64.t);
                s.t_err[path] = s.t_err[path].max(e);
                if e > t_tol {
                    s.t_wrong[path] += 1;
                }
            }
        }
    }
    s
}

/// An `n`×`n` grid of rays from `o` through the square of side `3r` around the sphere `(c, r)`,
/// seen face on: the middle hits, the corners miss, and a ring of rays crosses the silhouette.
fn silhouette_grid(o: [f32; 3], c: [f32; 3], r: f32, n: usize) -> Vec<Ray1<f32>> {
    let (o64, c64) = (
        Vec3A::from_array(o).as_dvec3(),
        Vec3A::from_array(c).as_dvec3(),
    );
    let axis = (c64 - o64).normalize();
    let e1 = axis.any_orthonormal_vector();
    let e2 = axis.cross(e1);
    let mut rays = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            let u = 3.0 * i as f64 / (n - 1) as f64 - 1.5;
            let v = 3.0 * j as f64 / (n - 1) as f64 - 1.5;
            let target = c64 + (e1 * u + e2 * v) * r as f64;
            rays.push(ray32(o, unit32(target - o64), f32::INFINITY));
        }
    }
    rays
}

// ---------------------------------------------------------------------------------------------
// Secondary rays spawned the way the renderers spawn them.

/// Where a ray hit a sphere, and the sphere's normal there (facing the ray), rebuilt as the
/// scalar reference rebuilds them (`sphere::surface1`).
fn surface1<R: Real>(accel: &Accel, ray: &Ray1<R>) -> Option<(Hit1<R>, R::V, R::V)> {
    let hit = accel.closest1(ray, &mut QueryStats::default());
    if !hit.is_hit() || hit.prim & !prim_id::INDEX_MASK != prim_id::SPHERE {
        return None;
    }
    let i = (hit.prim & prim_id::INDEX_MASK) as usize;
    let formula = accel.kernels.sphere_formula;
    let (p, n) = sphere::surface1(ray, &accel.scene.spheres, i, hit.t, formula);
    Some((hit, p, n))
}

/// The per-lane offset scale of the hit lanes in `bits`, as `packet::shade8` gathers it.
fn scale8(accel: &Accel, p: &RayPacket8, hits: &[Hit; LANES], bits: u32) -> simd::F8 {
    // The widened `t` came from f32, so narrowing it back is exact.
    let hit = Hit8 {
        t: simd::from_array(hits.map(|h| h.t as f32)),
        prim: simd::u_from_array(hits.map(|h| h.prim)),
    };
    wavetrace::geometry::offset::hit_scale8(&accel.scene, p, &hit, bits)
}

/// `surface1` for a packet, as the packet renderer rebuilds them: the lanes that hit a sphere,
/// their hit, points and normals (`surface8` over the gathered centres and radii).
fn surface8(accel: &Accel, p: &RayPacket8) -> (u32, [Hit; LANES], Vec3x8, Vec3x8) {
    let hit = accel.closest8(p, &mut QueryStats::default());
    let s = &accel.scene.spheres;
    let mut bits = 0;
    let mut c = [[0.0f32; 3]; LANES];
    let mut r = [1.0f32; LANES];
    let prim = simd::u_to_array(hit.prim);
    simd::for_each_lane(simd::mask_bits(p.active), |lane| {
        if prim[lane] != prim_id::MISS && prim[lane] & !prim_id::INDEX_MASK == prim_id::SPHERE {
            bits |= 1 << lane;
            let i = (prim[lane] & prim_id::INDEX_MASK) as usize;
            c[lane] = s.center(i);
            r[lane] = s.r[i];
        }
    });
    let (point, normal) = sphere::surface8(
        p,
        Vec3x8::from_lanes(c),
        simd::from_array(r),
        hit.t,
        accel.kernels.sphere_formula,
    );
    (
        bits,
        std::array::from_fn(|i| widen(hit.lane(i))),
        point,
        normal,
    )
}

/// What happened to the secondary rays of one path.
#[derive(Clone, Copy, Debug, Default)]
struct Secondary {
    cast: usize,
    /// Secondary rays that hit (or were blocked by) the geometry they left.
    rehit: usize,
}

impl Secondary {
    fn add(&mut self, rehit: bool) {
        self.cast += 1;
        self.rehit += rehit as usize;
    }
}

/// The shadow rays (one per light with `N·L > 0`) and the reflection ray of the scalar reference
/// at the hit of `ray`, exactly as `reference::trace1` builds them; they are traced at the same
/// precision. Returns the primary hit and whether each secondary ray hit anything.
fn shadow_and_reflection1<R: Real>(
    accel: &Accel,
    ray: &Ray1<R>,
    lights: &[[f32; 3]],
    shadow: &mut Secondary,
    reflection: &mut Secondary,
) -> Hit {
    let Some((hit, p, n)) = surface1(accel, ray) else {
        return Hit {
            t: f64::INFINITY,
            prim: prim_id::MISS,
        };
    };
    let mode = accel.scene.settings.offset;
    let mut q = QueryStats::default();
    for &light in lights {
        let to_light = R::v_f32(light) - p;
        let d2 = R::dot(to_light, to_light);
        let d = d2.sqrt();
        let l = R::v(to_light.x() / d, to_light.y() / d, to_light.z() / d);
        if !(R::dot(n, l) > R::ZERO) {
            continue;
        }
        let origin = offset1::<R>(
            p,
            n,
            wavetrace::geometry::offset::hit_scale1(&accel.scene, ray, &hit),
            mode,
        );
        let s = Ray1 {
            origin,
            dir: l,
            tmax: shadow_tmax1::<R>(origin, l, d),
        };
        shadow.add(accel.occluded1(&s, &mut q));
    }
    let dn = R::dot(ray.dir, n);
    let facing = if dn > R::ZERO { -n } else { n };
    let r = Ray1 {
        origin: offset1::<R>(
            p,
            facing,
            wavetrace::geometry::offset::hit_scale1(&accel.scene, ray, &hit),
            mode,
        ),
        dir: ray.dir - n * (R::from_f32(2.0) * dn),
        tmax: R::INFINITY,
    };
    reflection.add(accel.closest1(&r, &mut q).is_hit());
    widen(hit)
}

/// `shadow_and_reflection1` for a packet, exactly as `packet::shade8` builds the rays.
fn shadow_and_reflection8(
    accel: &Accel,
    p: &RayPacket8,
    lights: &[[f32; 3]],
    shadow: &mut Secondary,
    reflection: &mut Secondary,
) -> [Hit; LANES] {
    let (bits, hits, point, n) = surface8(accel, p);
    let mode = accel.scene.settings.offset;
    let mut q = QueryStats::default();
    let zero = simd::splat(0.0);
    let hit_mask = simd::mask_from_bits(bits);
    for &light in lights {
        let to_light = Vec3x8::splat(light) - point;
        let d2 = to_light.dot(to_light);
        let d = simd::sqrt(d2);
        let l = to_light.div_s(d);
        let lit = simd::and(hit_mask, simd::gt(n.dot(l), zero));
        let origin = offset8(point, n, scale8(accel, p, &hits, bits), mode);
        let s = RayPacket8 {
            origin,
            dir: l,
            tmax: shadow_tmax8(origin, l, d),
            active: lit,
        };
        let blocked = simd::mask_bits(accel.occluded8(&s, &mut q));
        simd::for_each_lane(simd::mask_bits(lit), |lane| {
            shadow.add(blocked & (1 << lane) != 0)
        });
    }
    let dn = p.dir.dot(n);
    let facing = Vec3x8::select(simd::gt(dn, zero), -n, n);
    let r = RayPacket8 {
        origin: offset8(point, facing, scale8(accel, p, &hits, bits), mode),
        dir: p.dir - n * (simd::splat(2.0) * dn),
        tmax: simd::splat(f32::INFINITY),
        active: hit_mask,
    };
    let again = simd::u_to_array(accel.closest8(&r, &mut q).prim);
    simd::for_each_lane(bits, |lane| reflection.add(again[lane] != prim_id::MISS));
    hits
}

// ---------------------------------------------------------------------------------------------
// Huge sphere as ground.

/// Primary rays from a camera `height` above the top of a sphere of `radius`, aimed at it, and
/// the shadow and reflection rays leaving it, in each path.
#[derive(Debug, Default)]
struct Ground {
    /// Primary rays f64 sees hit the ground.
    primary: usize,
    /// Of those, the rays a path misses, or hits farther than `GROUND_T_TOL` from f64's `t`.
    holes: [usize; 3],
    t_err: [f64; 3],
    /// Shadow rays toward the lights above, and those the ground blocks (acne).
    shadow: [Secondary; 3],
    /// Reflection rays, and those that hit the ground again.
    reflection: [Secondary; 3],
}

impl Ground {
    fn failures(&self) -> usize {
        (0..3)
            .map(|p| self.holes[p] + self.shadow[p].rehit + self.reflection[p].rehit)
            .sum()
    }
}

/// Where the ground sphere sits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    /// Centre `(0, −R, 0)`: the top touches the world origin, the usual "huge sphere as floor".
    /// Hit points have small coordinates while the kernel works with `|O − C| ≈ R`.
    Floor,
    /// Centre at the world origin, the camera at `(0, R + h, 0)`: a planet. Every coordinate of a
    /// hit point is about `R`, so a Wächter–Binder offset scales with the kernel's error.
    Planet,
}

fn ground_check(
    layout: Layout,
    radius: f32,
    height: f32,
    settings: Settings,
    t_tol: f64,
) -> Ground {
    let (centre, eye) = match layout {
        Layout::Floor => ([0.0, -radius, 0.0], [0.0, height, 0.0]),
        Layout::Planet => ([0.0; 3], [0.0, radius + height, 0.0]),
    };
    let accel = accel(scene_of(&[(centre, radius)], &[], settings));
    // The horizon lies acos(R / (R + h)) ≈ √(2h/R) below the horizontal; rays steeper than twice
    // that are aimed at the ground with a clear margin.
    let dip = (2.0 * height as f64 / radius as f64).sqrt();
    let lights = [
        [0.0, eye[1] + 100.0, 0.0],
        [30.0, eye[1] + 5.0, -40.0],
        [-1.0, eye[1] + 0.5, 2.0],
    ];
    let mut rays = Vec::new();
    let elevations = 24;
    for e in 0..elevations {
        // Geometric from 2·dip to 80° below the horizontal.
        let lo = (2.0 * dip).ln();
        let hi = 80f64.to_radians().ln();
        let theta = (lo + (hi - lo) * e as f64 / (elevations - 1) as f64).exp();
        for a in 0..16 {
            // Whole eighths of a turn are axis-aligned or diagonal; the others are generic.
            let phi = std::f64::consts::TAU * a as f64 / 16.0 + if a % 2 == 1 { 0.1 } else { 0.0 };
            let d = DVec3::new(
                theta.cos() * phi.cos(),
                -theta.sin(),
                theta.cos() * phi.sin(),
            );
            rays.push(ray32(eye, unit32(d), f32::INFINITY));
        }
    }
    let mut g = Ground::default();
    let mut hits: [Vec<Hit>; 3] = Default::default();
    for ray in &rays {
        let (s, r) = (&mut g.shadow, &mut g.reflection);
        hits[F64].push(shadow_and_reflection1(
            &accel,
            &ray64(ray),
            &lights,
            &mut s[F64],
            &mut r[F64],
        ));
        hits[F32].push(shadow_and_reflection1(
            &accel,
            ray,
            &lights,
            &mut s[F32],
            &mut r[F32],
        ));
    }
    for_packets(&rays, |first, p| {
        let (s, r) = (&mut g.shadow[PACKET], &mut g.reflection[PACKET]);
        let h = shadow_and_reflection8(&accel, p, &lights, s, r);
        hits[PACKET].extend_from_slice(&h[..LANES.min(rays.len() - first)]);
    });
    for i in 0..rays.len() {
        let h64 = hits[F64][i];
        if !h64.is_hit() {
            continue;
        }
        g.primary += 1;
        for path in [F32, PACKET] {
            let h = hits[path][i];
            let e = if h.is_hit() {
                rel_err(h.t, h64.t)
            } else {
                f64::INFINITY
            };
            g.t_err[path] = g.t_err[path].max(e);
            if !(e <= t_tol) {
                g.holes[path] += 1;
            }
        }
    }
    g
}

// ---------------------------------------------------------------------------------------------
// Re-intersection (pbrt-v4's `Reintersect` test): rays leaving a sphere never hit it again.

#[derive(Debug, Default)]
struct Reintersect {
    /// Primary hits in each path, and the rays spawned from them (traced for the closest hit
    /// and, separately, as shadow rays for any hit).
    primary: [usize; 3],
    closest: [Secondary; 3],
    occluded: [Secondary; 3],
}

impl Reintersect {
    fn failures(&self) -> usize {
        (0..3)
            .map(|p| self.closest[p].rehit + self.occluded[p].rehit)
            .sum()
    }
}

/// A direction on the outward hemisphere of `n` at precision `R`: uniform on the sphere, flipped
/// when the rounded direction points inwards.
fn outward<R: Real>(rng: &mut Rng, n: R::V) -> R::V {
    let w = R::v_f32(unit32(rng.direction_f64()));
    if R::dot(w, n) > R::ZERO { w } else { -w }
}

/// `directions` rays leaving the hit of `ray` toward its outward hemisphere, from the origin
/// `offset1(p, n)` the renderer uses; each is traced for the closest hit and as a shadow ray.
fn reintersect1<R: Real>(
    accel: &Accel,
    ray: &Ray1<R>,
    rng: &mut Rng,
    directions: usize,
    r: &mut Reintersect,
    path: usize,
) {
    let Some((hit, p, n)) = surface1(accel, ray) else {
        return;
    };
    r.primary[path] += 1;
    let origin = offset1::<R>(
        p,
        n,
        wavetrace::geometry::offset::hit_scale1(&accel.scene, ray, &hit),
        accel.scene.settings.offset,
    );
    let mut q = QueryStats::default();
    for _ in 0..directions {
        let s = Ray1 {
            origin,
            dir: outward::<R>(rng, n),
            tmax: R::INFINITY,
        };
        r.closest[path].add(accel.closest1(&s, &mut q).is_hit());
        r.occluded[path].add(accel.occluded1(&s, &mut q));
    }
}

fn reintersect8(
    accel: &Accel,
    p: &RayPacket8,
    rng: &mut Rng,
    directions: usize,
    r: &mut Reintersect,
) {
    let (bits, hits, point, n) = surface8(accel, p);
    r.primary[PACKET] += bits.count_ones() as usize;
    let origin = offset8(
        point,
        n,
        scale8(accel, p, &hits, bits),
        accel.scene.settings.offset,
    );
    let mut q = QueryStats::default();
    for _ in 0..directions {
        let dirs =
            std::array::from_fn(|lane| a3(outward::<f32>(rng, Vec3A::from_array(n.lane(lane)))));
        let s = RayPacket8 {
            origin,
            dir: Vec3x8::from_lanes(dirs),
            tmax: simd::splat(f32::INFINITY),
            active: simd::mask_from_bits(bits),
        };
        let again = simd::u_to_array(accel.closest8(&s, &mut q).prim);
        let blocked = simd::mask_bits(accel.occluded8(&s, &mut q));
        simd::for_each_lane(bits, |lane| {
            r.closest[PACKET].add(again[lane] != prim_id::MISS);
            r.occluded[PACKET].add(blocked & (1 << lane) != 0);
        });
    }
}

/// `trials` random spheres with coordinates and radius of magnitude `scale`, each hit by eight
/// rays from outside, each hit spawning `directions` outward rays.
fn reintersection_check(scale: f64, settings: Settings, trials: usize) -> Reintersect {
    const DIRECTIONS: usize = 8;
    let mut rng = Rng::new(0x5EED ^ scale.to_bits());
    let mut r = Reintersect::default();
    for _ in 0..trials {
        let c = DVec3::new(
            rng.range_f64(-1.0, 1.0),
            rng.range_f64(-1.0, 1.0),
            rng.range_f64(-1.0, 1.0),
        ) * scale;
        let radius = scale * rng.range_f64(0.05, 1.0);
        let (c32, r32) = (a3(c.as_vec3a()), radius as f32);
        let accel = accel(scene_of(&[(c32, r32)], &[], settings));
        let c = Vec3A::from_array(c32).as_dvec3();
        let rays: Vec<Ray1<f32>> = (0..LANES)
            .map(|_| {
                let o = c + rng.direction_f64() * (r32 as f64 * rng.range_f64(1.2, 4.0));
                let target = c + rng.direction_f64() * (r32 as f64 * 0.95 * rng.f64());
                ray32(a3(o.as_vec3a()), unit32(target - o), f32::INFINITY)
            })
            .collect();
        // Each path draws its own directions from the same stream.
        let seed = rng.next_u64();
        let mut dirs = Rng::new(seed);
        for ray in &rays {
            reintersect1::<f64>(&accel, &ray64(ray), &mut dirs, DIRECTIONS, &mut r, F64);
        }
        let mut dirs = Rng::new(seed);
        for ray in &rays {
            reintersect1::<f32>(&accel, ray, &mut dirs, DIRECTIONS, &mut r, F32);
        }
        let mut dirs = Rng::new(seed);
        for_packets(&rays, |_, p| {
            reintersect8(&accel, p, &mut dirs, DIRECTIONS, &mut r)
        });
    }
    r
}

// ---------------------------------------------------------------------------------------------
// Closest-hit choice among several primitives: close contacts, nested spheres, planes.

/// The f64 distances along `ray` to every primitive of `accel` in `(0, tmax)`, nearest first.
fn all_t64(accel: &Accel, ray: &Ray1<f32>) -> Vec<f64> {
    let r = ray64(ray);
    let (s, p) = (&accel.scene.spheres, &accel.scene.planes);
    let mut ts: Vec<f64> = (0..s.len())
        .filter_map(|i| {
            let c = DVec3::from_array(s.center(i).map(f64::from));
            let pre = sphere::SphereRay1::new(r.dir);
            sphere::sphere_t1::<f64>(
                r.origin,
                r.dir,
                &pre,
                c,
                s.r[i] as f64,
                SphereFormula::Robust,
            )
        })
        .chain((0..p.len()).map(|i| {
            let n = DVec3::new(p.nx[i] as f64, p.ny[i] as f64, p.nz[i] as f64);
            wavetrace::geometry::plane::plane_t1::<f64>(r.origin, r.dir, n, p.d[i] as f64)
        }))
        .filter(|&t| t > 0.0 && t < r.tmax)
        .collect();
    ts.sort_by(f64::total_cmp);
    ts
}

#[derive(Debug, Default)]
struct Choice {
    /// Rays whose closest primitive (or miss) differs from f64's, although the two nearest f64
    /// distances are farther apart than the tolerance.
    wrong: [usize; 3],
    /// Disagreements where the two nearest primitives are within the tolerance (allowed).
    ambiguous: [usize; 3],
    t_err: [f64; 3],
    t_wrong: [usize; 3],
    nan: [usize; 3],
}

impl Choice {
    fn failures(&self) -> usize {
        (0..3)
            .map(|p| self.wrong[p] + self.t_wrong[p] + self.nan[p])
            .sum()
    }
}

/// The `t` tolerance for a hit on primitive `prim` of `accel`, following the conditioning of the
/// f64 geometry: `T_TOL` where the quadratic is well conditioned, widened by `r²/|c|` where
/// `c = |f|² − r²` cancels (origin near the surface), by `r²/(s·(t + s))` where `s = √disc` is
/// small (near the silhouette, √ amplifies the discriminant's error of a few ε·r²), and for a
/// plane by `1/|N·d|`.
fn t_tol(accel: &Accel, ray: &Ray1<f32>, prim: u32, t64: f64) -> f64 {
    let i = (prim & prim_id::INDEX_MASK) as usize;
    if prim & !prim_id::INDEX_MASK == prim_id::PLANE {
        let p = &accel.scene.planes;
        let n = DVec3::new(p.nx[i] as f64, p.ny[i] as f64, p.nz[i] as f64);
        return T_TOL + PLANE_PARALLEL_BAND / n.dot(ray.dir.as_dvec3()).abs();
    }
    let s = &accel.scene.spheres;
    let r = s.r[i] as f64;
    let f = ray.origin.as_dvec3() - DVec3::from_array(s.center(i).map(f64::from));
    let c = f.length_squared() - r * r;
    let rho = line_distance(ray, s.center(i));
    let sq = (r * r - rho * rho).max(0.0).sqrt();
    T_TOL * (1.0 + r * r / c.abs() + r * r / (sq * (t64 + sq)))
}

/// Whether `ray` is within the named band of grazing primitive `prim`, where hit/miss is not
/// resolved in f32 (`GRAZING_BAND`, `PLANE_PARALLEL_BAND`).
fn grazes(accel: &Accel, ray: &Ray1<f32>, prim: u32) -> bool {
    if prim == prim_id::MISS {
        return false;
    }
    let i = (prim & prim_id::INDEX_MASK) as usize;
    if prim & !prim_id::INDEX_MASK == prim_id::PLANE {
        let p = &accel.scene.planes;
        let n = DVec3::new(p.nx[i] as f64, p.ny[i] as f64, p.nz[i] as f64);
        return n.dot(ray.dir.as_dvec3()).abs() <= PLANE_PARALLEL_BAND;
    }
    let s = &accel.scene.spheres;
    let c = s.center(i);
    let dist = (ray.origin - Vec3A::from_array(c)).length() as f64;
    (line_distance(ray, c) - s.r[i] as f64).abs() <= GRAZING_BAND * EPS32 * dist
}

/// Compares the closest primitive and its `t` with f64's. Where the two nearest primitives are
/// within `tie` (relative) of each other, or the ray grazes one of the two primitives in
/// question, either answer is right.
fn choice_check(accel: &Accel, rays: &[Ray1<f32>], tie: f64) -> Choice {
    let hits = closest_all(accel, rays);
    let mut c = Choice::default();
    for (i, ray) in rays.iter().enumerate() {
        let ts = all_t64(accel, ray);
        let tied = ts.len() >= 2 && ts[1] - ts[0] <= tie * ts[0];
        let h64 = hits[F64][i];
        for path in [F32, PACKET] {
            let h = hits[path][i];
            if h.t.is_nan() {
                c.nan[path] += 1;
            } else if h.prim != h64.prim {
                if tied || grazes(accel, ray, h.prim) || grazes(accel, ray, h64.prim) {
                    c.ambiguous[path] += 1
                } else {
                    c.wrong[path] += 1
                }
            } else if h.is_hit() {
                let e = rel_err(h.t, h64.t);
                c.t_err[path] = c.t_err[path].max(e);
                c.t_wrong[path] += (e > t_tol(accel, ray, h.prim, h64.t)) as usize;
            }
        }
        c.nan[F64] += h64.t.is_nan() as usize;
    }
    c
}

/// Rays from `o` through an `n`×`n` grid of points spanning `half` around `target`, in the plane
/// facing `o`.
fn grid_toward(o: [f32; 3], target: [f64; 3], half: f64, n: usize) -> Vec<Ray1<f32>> {
    let o64 = Vec3A::from_array(o).as_dvec3();
    let t = DVec3::from_array(target);
    let axis = (t - o64).normalize();
    let (e1, e2) = axis.any_orthonormal_pair();
    let mut rays = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let u = half * (2.0 * i as f64 / (n - 1) as f64 - 1.0);
            let v = half * (2.0 * j as f64 / (n - 1) as f64 - 1.0);
            rays.push(ray32(o, unit32(t + e1 * u + e2 * v - o64), f32::INFINITY));
        }
    }
    rays
}

// ---------------------------------------------------------------------------------------------
// Images: whole renders in each path.

fn load(rel: &str) -> Scene {
    scene::load(&scenes_dir().join(rel)).expect("stability scene must load")
}

fn render3(scene: Scene) -> [(Framebuffer, Stats); 3] {
    let a = accel(scene);
    [Mode::Reference64, Mode::Reference, Mode::Packet].map(|m| render::render(&a, m, &|| {}))
}

fn non_finite(fb: &Framebuffer) -> usize {
    fb.pixels
        .iter()
        .filter(|p| p.iter().any(|c| !c.is_finite()))
        .count()
}

/// The whole scene moved by `d`: geometry, lights and camera.
fn translated(mut s: Scene, d: [f32; 3]) -> Scene {
    let add = |p: &mut [f32; 3]| (0..3).for_each(|k| p[k] += d[k]);
    for i in 0..s.spheres.len() {
        s.spheres.cx[i] += d[0];
        s.spheres.cy[i] += d[1];
        s.spheres.cz[i] += d[2];
    }
    // P·N + D = 0 moved by d: (P − d)·N + D = 0, so D' = D − d·N.
    for i in 0..s.planes.len() {
        let p = &mut s.planes;
        p.d[i] -= d[0] * p.nx[i] + d[1] * p.ny[i] + d[2] * p.nz[i];
    }
    s.lights.iter_mut().for_each(|l| add(&mut l.position));
    add(&mut s.camera.position);
    add(&mut s.camera.look_at);
    s
}

// ---------------------------------------------------------------------------------------------
// The tests.

/// A tiny sphere straight ahead along +z (the axis case), and in a generic direction.
const TINY: [(f64, f32); 2] = [(1e4, 1e-3), (1e6, 1.0)];

fn tiny_on_axis(dist: f64, r: f32, settings: Settings) -> Silhouette {
    let c = [0.0, 0.0, dist as f32];
    let a = accel(scene_of(&[(c, r)], &[], settings));
    let rays = silhouette_grid([0.0; 3], c, r, 64);
    let mut s = silhouette_check(&a, c, r, &rays, SILHOUETTE_BAND_ON_AXIS * r as f64, T_TOL);
    // Off the axis the f32 ray itself is only good to ε·|O − C| ≈ r across, so the normal is
    // compared on the axis, where f32 resolves the sphere.
    normal_check(&a, c, r, &rays, &mut s);
    s
}

fn tiny_off_axis(dist: f64, r: f32, settings: Settings) -> Silhouette {
    let dirs = [DVec3::new(1.0, 2.0, 3.0), DVec3::new(-0.3, 0.1, -1.0)];
    let mut total = Silhouette::default();
    for d in dirs {
        let c = a3((d.normalize() * dist).as_vec3a());
        let a = accel(scene_of(&[(c, r)], &[], settings));
        let rays = silhouette_grid([0.0; 3], c, r, 64);
        let ulp = (dist as f32).next_up() as f64 - dist;
        let s = silhouette_check(&a, c, r, &rays, SILHOUETTE_BAND_ULPS * ulp, T_TOL);
        total.rays += s.rays;
        total.f64_hits += s.f64_hits;
        for p in 0..3 {
            total.n_wrong[p] += s.n_wrong[p];
            total.n_err[p] = total.n_err[p].max(s.n_err[p]);
            total.wrong[p] += s.wrong[p];
            total.in_band[p] += s.in_band[p];
            total.t_wrong[p] += s.t_wrong[p];
            total.worst_gap[p] = total.worst_gap[p].max(s.worst_gap[p] / ulp);
            total.t_err[p] = total.t_err[p].max(s.t_err[p]);
        }
    }
    total
}

#[test]
fn tiny_sphere_far_away_is_hit_where_f64_says() {
    for (dist, r) in TINY {
        let s = tiny_on_axis(dist, r, robust());
        eprintln!("tiny sphere r={r:e} at {dist:e} on the z axis: {s:?}");
        assert!(s.f64_hits > s.rays / 4 && s.f64_hits < s.rays / 2, "{s:?}");
        assert_eq!(s.failures(), 0, "r={r:e} at {dist:e}: {s:?}");
    }
}

#[test]
fn tiny_sphere_far_away_off_axis_is_hit_where_f64_says_outside_one_ulp_of_its_distance() {
    for (dist, r) in TINY {
        let s = tiny_off_axis(dist, r, robust());
        eprintln!(
            "tiny sphere r={r:e} at {dist:e} off axis (worst_gap in ULPs of {dist:e}): {s:?}"
        );
        assert_eq!(s.failures(), 0, "r={r:e} at {dist:e}: {s:?}");
    }
}

#[test]
fn naive_formula_is_caught_by_tiny_sphere_check() {
    for (dist, r) in TINY {
        let on = tiny_on_axis(dist, r, naive());
        let off = tiny_off_axis(dist, r, naive());
        eprintln!("naive, r={r:e} at {dist:e}: on axis {on:?}\n  off axis {off:?}");
        assert!(on.wrong[F32] > 0 && on.wrong[PACKET] > 0, "{on:?}");
        assert!(off.wrong[F32] > 0 && off.wrong[PACKET] > 0, "{off:?}");
    }
}

/// The ground cases a planet-layout f32 scene can express. At R = 1e6 a camera 1e-2 above the
/// top would round onto the surface (ULP(1e6) = 1/16); the floor layout covers that case.
const PLANET: [(f32, f32); 3] = [(1e4, 1.0), (1e4, 1e-2), (1e6, 1.0)];

fn assert_ground_clean(layout: Layout, cases: &[(f32, f32)]) {
    for &(radius, height) in cases {
        let g = ground_check(
            layout,
            radius,
            height,
            robust(),
            ground_t_tol(radius, height, layout),
        );
        eprintln!("{layout:?} R={radius:e} h={height:e}: {g:?}");
        assert!(g.primary == 384, "{g:?}");
        assert!(g.shadow.iter().all(|s| s.cast > 0) && g.reflection.iter().all(|s| s.cast > 0));
        assert_eq!(
            g.failures(),
            0,
            "{layout:?} R={radius:e} h={height:e}: {g:?}"
        );
    }
}

#[test]
fn huge_ground_sphere_has_no_acne_or_holes() {
    assert_ground_clean(Layout::Planet, &PLANET);
}

#[test]
fn huge_floor_sphere_under_the_origin_has_no_acne() {
    assert_ground_clean(Layout::Floor, &[(1e4, 1.0), (1e6, 1.0), (1e4, 1e-2)]);
}

#[test]
#[ignore = "known f32 limit: at |C| = 1e6 the ulp is 0.0625, so a camera 1e-2 above the surface rounds onto it in O − C (and in its own position); the f64 reference passes"]
fn huge_floor_sphere_seen_from_1e_2_above_has_no_holes() {
    assert_ground_clean(Layout::Floor, &[(1e6, 1e-2)]);
}

#[test]
fn fixed_epsilon_is_caught_by_huge_ground_check() {
    for (radius, height) in PLANET {
        let g = ground_check(
            Layout::Planet,
            radius,
            height,
            fixed_epsilon(),
            ground_t_tol(radius, height, Layout::Planet),
        );
        eprintln!("epsilon 1e-4, R={radius:e} h={height:e}: {g:?}");
        // At R = 1e6 the hit points (spacing 0.0625) near the top of the planet all round to
        // y = 1e6, above the surface, so even 1e-4 shows no acne there (measured: 0 re-hits);
        // at R = 1e4 (spacing 9.8e-4 > 1e-4) a fixed 1e-4 must show it.
        if radius > 1e4 {
            continue;
        }
        assert!(
            g.shadow[F32].rehit > 0 && g.shadow[PACKET].rehit > 0,
            "{g:?}"
        );
        assert!(
            g.reflection[F32].rehit > 0 && g.reflection[PACKET].rehit > 0,
            "{g:?}"
        );
    }
}

const REINTERSECT_SCALES: [f64; 3] = [1e-3, 1.0, 1e5];

#[test]
fn reflection_and_shadow_rays_do_not_reintersect_their_sphere() {
    for scale in REINTERSECT_SCALES {
        let r = reintersection_check(scale, robust(), 200);
        eprintln!("re-intersection at scale {scale:e}: {r:?}");
        assert!(r.primary.iter().all(|&n| n == 1600), "{r:?}");
        assert_eq!(r.failures(), 0, "scale {scale:e}: {r:?}");
    }
}

#[test]
fn fixed_epsilon_is_caught_by_reintersection_check() {
    let r = reintersection_check(1e5, fixed_epsilon(), 200);
    eprintln!("epsilon 1e-4 at scale 1e5: {r:?}");
    assert!(
        r.closest[F32].rehit > 0 && r.closest[PACKET].rehit > 0,
        "{r:?}"
    );
    assert!(
        r.occluded[F32].rehit > 0 && r.occluded[PACKET].rehit > 0,
        "{r:?}"
    );
}

/// Half-width of the band around exact tangency within which grazing rays may disagree with f64,
/// in units of `ε·|O − C|`: `l`'s components are formed from terms of size `|O − C|`.
const GRAZING_BAND: f64 = 4.0;

fn grazing_rays(o: [f32; 3], c: [f32; 3], r: f32) -> Vec<Ray1<f32>> {
    let (o64, c64) = (
        Vec3A::from_array(o).as_dvec3(),
        Vec3A::from_array(c).as_dvec3(),
    );
    let to_c = c64 - o64;
    let axis = to_c.normalize();
    let (e1, e2) = axis.any_orthonormal_pair();
    let alpha = (r as f64 / to_c.length()).asin();
    let mut rays = Vec::new();
    for k in 0..24 {
        let phi = std::f64::consts::TAU * k as f64 / 24.0;
        let side = e1 * phi.cos() + e2 * phi.sin();
        let tangent = unit32(axis * alpha.cos() + side * alpha.sin());
        // The rounded tangent, then each component stepped a few ULPs either way.
        for comp in 0..3 {
            for ulps in -6i32..=6 {
                let mut d = tangent;
                d[comp] = f32::from_bits((d[comp].to_bits() as i32 + ulps) as u32);
                rays.push(ray32(o, d, f32::INFINITY));
            }
        }
    }
    rays
}

#[test]
fn grazing_rays_agree_with_f64_outside_a_named_band() {
    let cases = [
        ([0.0, 0.0, -10.0], [0.0, 0.0, 0.0], 1.0),
        ([-1.0, 4.0, -9.0], [3.0, -2.0, 7.0], 0.5),
        ([0.0, 0.0, 0.0], [300.0, 200.0, 1000.0], 7.0),
        ([1e-3, 2e-3, 0.0], [0.0, 0.0, 5e-3], 1e-3),
    ];
    for (o, c, r) in cases {
        let a = accel(scene_of(&[(c, r)], &[], robust()));
        let rays = grazing_rays(o, c, r);
        let dist = (Vec3A::from_array(c) - Vec3A::from_array(o)).length() as f64;
        // t near tangency is ill conditioned (√disc), so only hit/miss is compared.
        let s = silhouette_check(&a, c, r, &rays, GRAZING_BAND * EPS32 * dist, f64::INFINITY);
        eprintln!("grazing o={o:?} c={c:?} r={r}: {s:?}");
        assert!(s.f64_hits > 0 && s.f64_hits < s.rays);
        assert_eq!(s.failures(), 0, "o={o:?} c={c:?} r={r}: {s:?}");
    }
}

#[test]
fn ray_starting_inside_a_sphere_hits_the_far_side() {
    let mut rng = Rng::new(7);
    for (c, r) in [
        ([0.0, 0.0, 0.0], 1.0),
        ([3.0, -2.0, 7.0], 0.25),
        ([1e3, 2e3, -5e2], 40.0),
    ] {
        let a = accel(scene_of(&[(c, r)], &[], robust()));
        let c64 = Vec3A::from_array(c).as_dvec3();
        let mut rays = vec![];
        for k in 0..256 {
            // The centre itself, then random interior points.
            let o = if k < 8 {
                c64
            } else {
                c64 + rng.direction_f64() * (r as f64 * 0.99 * rng.f64())
            };
            rays.push(ray32(
                a3(o.as_vec3a()),
                unit32(rng.direction_f64()),
                f32::INFINITY,
            ));
        }
        let ch = choice_check(&a, &rays, 0.0);
        eprintln!("inside c={c:?} r={r}: {ch:?}");
        let hits = closest_all(&a, &rays);
        assert!(hits[F64].iter().all(Hit::is_hit));
        assert_eq!(
            ch.failures() + ch.ambiguous.iter().sum::<usize>(),
            0,
            "{ch:?}"
        );
    }
}

/// Origins exactly on a sphere: Pythagorean points are exact in f32, so `c = |f|² − r² = 0`.
const ON_SURFACE: [([f32; 3], f32, [f32; 3]); 5] = [
    ([0.0; 3], 5.0, [3.0, 4.0, 0.0]),
    ([0.0; 3], 13.0, [0.0, -5.0, 12.0]),
    ([1.0, 1.0, 1.0], 3.0, [2.0, 3.0, 3.0]),
    ([0.0; 3], 7.0, [-2.0, 3.0, -6.0]),
    ([0.0; 3], 0.75, [0.0, 0.0, 0.75]),
];

#[derive(Debug, Default)]
struct OnSurface {
    rays: usize,
    /// Rays whose hit/miss is not the geometric one: inward rays hit the far side, outward and
    /// tangent rays hit nothing (t > 0 is strict).
    wrong: [usize; 3],
    nan: [usize; 3],
    /// Inward hits whose t is farther than `tol(w·n)` from f64's, and the worst `|Δt|/t`.
    t_wrong: [usize; 3],
    t_err: [f64; 3],
}

/// Rays from the exact surface points of `ON_SURFACE` toward random directions with
/// `min_cos ≤ |w·n| ≤ max_cos`, plus eight tangent directions; `tol(w·n)` bounds t's error.
fn on_surface_check(min_cos: f64, max_cos: f64, tol: impl Fn(f64) -> f64) -> OnSurface {
    let mut rng = Rng::new(11);
    let mut out = OnSurface::default();
    for (c, r, o) in ON_SURFACE {
        let a = accel(scene_of(&[(c, r)], &[], robust()));
        let n = (Vec3A::from_array(o) - Vec3A::from_array(c)).as_dvec3() / r as f64;
        let (e1, e2) = n.any_orthonormal_pair();
        let mut rays = vec![];
        // (expected hit, w·n)
        let mut expect = vec![];
        while rays.len() < 256 {
            let w = rng.direction_f64();
            let cos = w.dot(n).abs();
            if cos < min_cos || cos > max_cos {
                continue;
            }
            rays.push(ray32(o, unit32(w), f32::INFINITY));
            expect.push((w.dot(n) < 0.0, w.dot(n)));
        }
        for k in 0..8 {
            let phi = std::f64::consts::TAU * k as f64 / 8.0;
            rays.push(ray32(
                o,
                unit32(e1 * phi.cos() + e2 * phi.sin()),
                f32::INFINITY,
            ));
            expect.push((false, 0.0));
        }
        let hits = closest_all(&a, &rays);
        out.rays += rays.len();
        for (i, &(want, cos)) in expect.iter().enumerate() {
            for path in [F64, F32, PACKET] {
                let h = hits[path][i];
                out.nan[path] += h.t.is_nan() as usize;
                // A tangent direction rounded to f32 points a hair in or out, in the grazing band
                // of any precision: it may miss, or hit after a chord of rounding size.
                let ok = if cos == 0.0 {
                    !h.is_hit() || h.t <= 8.0 * EPS32 * r as f64
                } else {
                    h.is_hit() == want
                };
                out.wrong[path] += !ok as usize;
                if cos == 0.0 {
                    continue;
                }
                if path != F64 && h.is_hit() && hits[F64][i].is_hit() {
                    let e = rel_err(h.t, hits[F64][i].t);
                    out.t_err[path] = out.t_err[path].max(e);
                    out.t_wrong[path] += (e > tol(cos)) as usize;
                }
            }
        }
    }
    out
}

impl OnSurface {
    fn failures(&self) -> usize {
        (0..3)
            .map(|p| self.wrong[p] + self.nan[p] + self.t_wrong[p])
            .sum()
    }
}

/// Below this `|w·n|` an inward ray from the surface is "grazing": Hearn & Baker's
/// `r² − |l|²` cancels to `r²·(w·n)²`, so its relative error grows as `ε/(w·n)²`.
const ON_SURFACE_GRAZING: f64 = 0.05;

#[test]
fn rays_starting_exactly_on_a_sphere_hit_the_far_side_or_nothing() {
    let s = on_surface_check(ON_SURFACE_GRAZING, 1.0, |cos| T_TOL / (cos * cos));
    eprintln!("on the surface, |w·n| >= {ON_SURFACE_GRAZING}: {s:?}");
    assert_eq!(s.failures(), 0, "{s:?}");
}

/// Grazing inward rays from the surface. The kernel uses `b² − a·c` when the origin is on or
/// inside the sphere (`c ≤ 0`), which has no cancellation; what remains is the conditioning of
/// the problem itself: an f32 origin is only on the surface to `δc ≈ ε·r²`, which moves the far
/// root `t ≈ 2r·(w·n)` by `δc / (2r·(w·n))`, a relative error of `ε / (4(w·n)²)`. So the bound is
/// the same `T_TOL / (w·n)²` as above. (With Hearn & Baker's `r² − |l|²` here, t was off by up
/// to 60%.)
#[test]
fn grazing_inward_rays_from_a_sphere_surface_hit_where_f64_says() {
    let s = on_surface_check(1e-4, ON_SURFACE_GRAZING, |cos| T_TOL / (cos * cos));
    eprintln!("on the surface, |w·n| < {ON_SURFACE_GRAZING}: {s:?}");
    assert_eq!(s.failures(), 0, "{s:?}");
}

#[test]
fn axis_aligned_and_signed_zero_directions_give_no_nan_and_agree_with_f64() {
    // A 5×5×5 lattice of spheres, so the rays cross many BVH boxes edge-on.
    let mut spheres = vec![];
    for i in -2..=2 {
        for j in -2..=2 {
            for k in -2..=2 {
                spheres.push(([2.0 * i as f32, 2.0 * j as f32, 2.0 * k as f32], 0.5));
            }
        }
    }
    let a = accel(scene_of(&spheres, &[], robust()));
    let (z, nz) = (0.0f32, -0.0f32);
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let dirs = [
        [z, z, 1.0],
        [nz, z, 1.0],
        [z, nz, 1.0],
        [nz, nz, 1.0],
        [z, z, -1.0],
        [nz, nz, -1.0],
        [1.0, z, z],
        [-1.0, nz, z],
        [1.0, nz, nz],
        [z, 1.0, z],
        [nz, -1.0, nz],
        [z, -1.0, nz],
        [s, z, s],
        [s, nz, -s],
        [z, s, s],
        [nz, -s, s],
        [-s, -s, nz],
    ];
    // On lattice lines (through centres), exactly tangent (0.5 off), between spheres, and on the
    // padded box faces of the BVH.
    let offsets = [0.0, 0.5, -0.5, 1.0, 0.25, 2.0, -2.0];
    let mut rays = vec![];
    for d in dirs {
        for &u in &offsets {
            for &v in &offsets {
                for start in [-10.0f32, -0.0, 0.0, 1.0] {
                    // Start on the line through (u, v) across the direction, `start` along it.
                    let o = [u + start * d[0], v + start * d[1], start * d[2] + u - v];
                    rays.push(ray32(o, d, f32::INFINITY));
                }
            }
        }
    }
    let ch = choice_check(&a, &rays, 0.0);
    eprintln!("awkward directions: {ch:?}");
    assert_eq!(ch.failures(), 0, "{ch:?}");
    // Diagonal rays whose rounded origin passes within the grazing band of a sphere.
    assert!(
        ch.ambiguous[F32] <= 2 && ch.ambiguous[PACKET] <= 2,
        "{ch:?}"
    );
}

/// Relative gap between the two nearest f64 distances below which either primitive may be the
/// closest hit: each `t` carries a few roundings of its own (`T_TOL`), and where two surfaces
/// touch their distances meet.
const CONTACT_TIE: f64 = 2.0 * T_TOL;

#[test]
fn touching_and_nested_spheres_give_the_right_closest_hit() {
    let scenes: [(&str, Vec<Sphere>, [f32; 3]); 3] = [
        (
            "touching",
            vec![([-1.0, 0.0, 0.0], 1.0), ([1.0, 0.0, 0.0], 1.0)],
            [0.3, 0.2, -5.0],
        ),
        // An outer sphere, one inner sphere touching it from inside at (2, 0, 0), one free.
        (
            "nested",
            vec![
                ([0.0; 3], 2.0),
                ([1.0, 0.0, 0.0], 1.0),
                ([-1.0, 0.5, 0.0], 0.5),
            ],
            [0.1, 0.3, -6.0],
        ),
        // The same seen from between the shells, and from inside the inner sphere.
        (
            "nested, inside",
            vec![
                ([0.0; 3], 2.0),
                ([1.0, 0.0, 0.0], 1.0),
                ([-1.0, 0.5, 0.0], 0.5),
            ],
            [-1.5, -1.0, 0.2],
        ),
    ];
    for (name, spheres, eye) in scenes {
        let a = accel(scene_of(&spheres, &[], robust()));
        let mut rays = grid_toward(eye, [0.0, 0.0, 0.0], 2.5, 48);
        rays.extend(grid_toward(eye, [2.0, 0.0, 0.0], 0.05, 24));
        rays.extend(grid_toward([1.2, 0.1, 0.0], [2.0, 0.0, 0.0], 0.5, 24));
        let ch = choice_check(&a, &rays, CONTACT_TIE);
        eprintln!("{name}: {ch:?}");
        assert_eq!(ch.failures(), 0, "{name}: {ch:?}");
    }
}

#[test]
fn plane_touching_sphere_gives_the_right_closest_hit() {
    let a = accel(scene_of(
        &[([0.0, 1.0, 0.0], 1.0)],
        &[([0.0, 1.0, 0.0], 0.0)],
        robust(),
    ));
    let mut rays = grid_toward([0.2, 0.6, -4.0], [0.0, 0.0, 0.0], 0.3, 48);
    rays.extend(grid_toward([3.0, 0.05, -2.0], [0.0, 0.0, 0.0], 0.02, 32));
    let ch = choice_check(&a, &rays, CONTACT_TIE);
    eprintln!("plane touching sphere: {ch:?}");
    assert_eq!(ch.failures(), 0, "{ch:?}");
}

/// `|N·d|` below which the sign of `N·d`, and so a nearly parallel ray's hit or miss, is not
/// resolved in f32: `N·d` is a dot product of unit vectors, a few ε from exact.
const PLANE_PARALLEL_BAND: f64 = 4.0 * EPS32;

#[test]
fn rays_nearly_parallel_to_a_plane_agree_with_f64() {
    let n = unit32(DVec3::new(1.0, 2.0, 3.0));
    let planes = [
        ([0.0, 1.0, 0.0], 0.0f32),
        (n, -0.5),
        ([0.0, 0.0, -1.0], 3.0),
    ];
    let mut report = [0usize; 4];
    for &(normal, d) in &planes {
        let a = accel(scene_of(&[], &[(normal, d)], robust()));
        let n64 = Vec3A::from_array(normal).as_dvec3();
        let (e1, _) = n64.any_orthonormal_pair();
        let mut rays = vec![];
        for o in [[0.0, 1.0, 0.0], [3.0, 1e-3, -2.0], [-50.0, 20.0, 7.0]] {
            for k in 0..40 {
                // Tilts of ±2^-k out of the plane, down to below f32's resolution, and exactly 0.
                let tilt = if k == 39 { 0.0 } else { 2f64.powi(-k) };
                for sign in [-1.0, 1.0] {
                    rays.push(ray32(o, unit32(e1 + n64 * (sign * tilt)), f32::INFINITY));
                }
            }
        }
        let hits = closest_all(&a, &rays);
        for (i, ray) in rays.iter().enumerate() {
            let nd = ray.dir.as_dvec3().dot(n64).abs();
            let h64 = hits[F64][i];
            for path in [F32, PACKET] {
                let h = hits[path][i];
                assert!(!h.t.is_nan(), "NaN t for {ray:?}");
                if h.is_hit() != h64.is_hit() {
                    assert!(
                        nd <= PLANE_PARALLEL_BAND,
                        "{} {ray:?}: {h:?} vs f64 {h64:?}",
                        PATHS[path]
                    );
                    report[0] += 1;
                } else if h.is_hit() {
                    // t = −(N·O + D)/(N·d): N·d's absolute error of a few ε is relative error
                    // ε/|N·d|, which t inherits.
                    let tol = T_TOL + PLANE_PARALLEL_BAND / nd;
                    assert!(
                        rel_err(h.t, h64.t) <= tol,
                        "{} {ray:?}: t {} vs {}",
                        PATHS[path],
                        h.t,
                        h64.t
                    );
                    report[1] += 1;
                }
            }
        }
    }
    eprintln!(
        "nearly parallel: {} disagreements within the band, {} hits checked",
        report[0], report[1]
    );
}

/// Bounds on the image of translation.toml moved by (1e5, 1e5, 1e5), against the untranslated
/// f64 image. Storing the scene at 1e5 (ULP 1/128) already costs f64 a mean error of ~5e-4 and
/// ~0.6% of pixels. f32 loses far more, and the cause is the offset, not the kernels: 256 ULPs
/// at 1e5 is 2 world units, which lifts shadow and reflection origins clear of the contact
/// regions of spheres of radius 0.35–1 (a fixed 0.02 offset brings f32 to f64's level). These
/// bounds hold the current degradation (measured: mean 0.014, 5.4% of pixels) from growing.
const TRANSLATED_MEAN_ABS: f64 = 0.02;
const TRANSLATED_SHARE_OFF_BY_MORE_THAN_1: f64 = 0.08;
/// The untranslated scene: f32 and packet against f64 (measured: 0 pixels off by more than 1).
const ORIGIN_SHARE_OFF_BY_MORE_THAN_1: f64 = 0.005;

/// Renders translation.toml and its translation by 1e5; returns the error against the
/// untranslated f64 image of: f32 and packet at the origin, then f64, f32 and packet at 1e5.
fn translation_errors() -> [wavetrace::output::metrics::ImageError; 5] {
    let (w, h) = (160, 90);
    let base = resized(load("stability/translation.toml"), w, h);
    let moved = translated(base.clone(), [1e5; 3]);
    assert_eq!(
        moved,
        resized(load("stability/translated_1e5.toml"), w, h),
        "translated_1e5.toml is out of date"
    );
    let [o64, o32, o8] = render3(base);
    let [t64, t32, t8] = render3(moved);
    let err = |fb: &Framebuffer| wavetrace::output::metrics::compare(fb, &o64.0);
    let e = [
        err(&o32.0),
        err(&o8.0),
        err(&t64.0),
        err(&t32.0),
        err(&t8.0),
    ];
    let names = [
        "f32 at 0",
        "packet at 0",
        "f64 at 1e5",
        "f32 at 1e5",
        "packet at 1e5",
    ];
    for (name, e) in names.iter().zip(&e) {
        eprintln!(
            "{name:>13} vs f64 at 0: max {:.4} mean {:.5} PSNR {:.1} dB, {} of {} pixels off by >1 in 8 bits",
            e.max_abs, e.mean_abs, e.psnr, e.pixels_8bit_off_by_more_than_1, e.pixel_count
        );
        assert_eq!(e.non_finite, 0, "{name}");
    }
    e
}

fn share_off(e: &wavetrace::output::metrics::ImageError) -> f64 {
    e.pixels_8bit_off_by_more_than_1 as f64 / e.pixel_count as f64
}

#[test]
fn translated_by_1e5_image_degrades_within_bounds() {
    let e = translation_errors();
    for e in &e[..2] {
        assert!(share_off(e) <= ORIGIN_SHARE_OFF_BY_MORE_THAN_1, "{e:?}");
    }
    for e in &e[2..] {
        assert!(e.mean_abs <= TRANSLATED_MEAN_ABS, "{e:?}");
        assert!(share_off(e) <= TRANSLATED_SHARE_OFF_BY_MORE_THAN_1, "{e:?}");
    }
}

#[test]
fn translated_by_1e5_f32_image_is_as_close_as_f64s() {
    let [_, _, t64, t32, t8] = translation_errors();
    for e in [t32, t8] {
        assert!(e.mean_abs <= 2.0 * t64.mean_abs, "{e:?} vs f64 {t64:?}");
        assert!(
            share_off(&e) <= 2.0 * share_off(&t64),
            "{e:?} vs f64 {t64:?}"
        );
    }
}

#[test]
fn facing_mirrors_terminate_at_depth_16() {
    // Two facing mirror planes and nothing else: no ray ever escapes, so every primary ray
    // bounces until the cap, each wave holds every pixel, and the image is black.
    let mut s = scene_of(
        &[],
        &[([1.0, 0.0, 0.0], 2.0), ([-1.0, 0.0, 0.0], 2.0)],
        robust(),
    );
    s.materials = vec![Material {
        kind: MaterialKind::Mirror,
        color: [0.9; 3],
    }];
    s.settings.max_depth = 16;
    s.settings.background = [1.0; 3];
    s.camera = Camera {
        position: [0.0, 0.3, 0.0],
        look_at: [0.5, 0.0, 4.0],
        up: [0.0, 1.0, 0.0],
        vfov_deg: 60.0,
        width: 32,
        height: 18,
        projection: Default::default(),
        fit: false,
    };
    let n = 32 * 18;
    for (path, (fb, stats)) in render3(s).iter().enumerate() {
        for k in 0..=16 {
            assert_eq!(stats.rays[k], n, "{}: rays at depth {k}", PATHS[path]);
        }
        assert_eq!(stats.rays[17], 0, "{}", PATHS[path]);
        assert_eq!(stats.total_shadow_rays(), 0);
        assert!(fb.pixels.iter().all(|p| *p == [0.0; 3]), "{}", PATHS[path]);
    }
    // The corridor with a sphere in it (scenes/stability/facing_mirrors.toml): rays that miss the
    // sphere still run to the cap, and no path traces a ray past it.
    let r = render3(resized(load("stability/facing_mirrors.toml"), 64, 36));
    eprintln!(
        "facing_mirrors.toml rays per bounce: {:?}",
        &r[F32].1.rays[..18]
    );
    for (path, (_, stats)) in r.iter().enumerate() {
        assert!(
            stats.rays[16] > 0 && stats.rays[17] == 0,
            "{}: {:?}",
            PATHS[path],
            &stats.rays[..18]
        );
        assert!(stats.rays[..17].windows(2).all(|w| w[0] >= w[1]));
    }
    assert_eq!(r[F32].1.rays, r[PACKET].1.rays);
}

#[test]
fn mirror_chain_runs_to_the_cap() {
    // mirror_chain.toml: every ray makes exactly 16 mirror bounces, then meets the diffuse wall.
    let full = render3(load("stability/mirror_chain.toml"));
    let n = 32 * 32;
    for (path, (fb, stats)) in full.iter().enumerate() {
        assert!(
            (0..=16).all(|k| stats.rays[k] == n) && stats.rays[17] == 0,
            "{}: {:?}",
            PATHS[path],
            &stats.rays[..18]
        );
        assert_eq!(stats.shadow_rays[16], n, "{}", PATHS[path]);
        assert!(
            fb.pixels.iter().all(|p| p[0] > 0.01),
            "{}: the wall is seen at depth 16",
            PATHS[path]
        );
    }
    let e = wavetrace::output::metrics::compare(&full[PACKET].0, &full[F64].0);
    assert!(e.max_abs <= 1e-4, "{e:?}");
    // One bounce less: the 16th mirror hit is at the cap and returns black.
    let mut s = load("stability/mirror_chain.toml");
    s.settings.max_depth = 15;
    for (path, (fb, stats)) in render3(s).iter().enumerate() {
        assert!(
            (0..=15).all(|k| stats.rays[k] == n) && stats.rays[16] == 0,
            "{}",
            PATHS[path]
        );
        assert_eq!(stats.total_shadow_rays(), 0);
        assert!(fb.pixels.iter().all(|p| *p == [0.0; 3]), "{}", PATHS[path]);
    }
}

/// scenes/stability/tiny_sphere.toml (r = 1e-3 at 1e4): every pixel of f32 and packet within
/// this of f64. The bound; measured 1.4e-6 (f32 rounding of values ~0.5). Before the
/// normal came from the hit's offset in the sphere's frame it was 0.39, and 15 lit pixels of
/// the model's 97 cast no shadow ray.
const TINY_SPHERE_SHADING_TOL: f64 = 1e-3;

#[test]
fn tiny_sphere_image_shades_within_1e_3_of_f64_with_its_shadow_rays() {
    let [(f64_fb, f64_stats), rest @ ..] = render3(load("stability/tiny_sphere.toml"));
    assert!(f64_stats.total_shadow_rays() > 1000, "{f64_stats:?}");
    for (path, (fb, stats)) in rest.iter().enumerate() {
        let name = PATHS[path + 1];
        let e = wavetrace::output::metrics::compare(fb, &f64_fb);
        eprintln!("tiny_sphere.toml, {name} vs f64: {e:?}");
        assert!(e.max_abs <= TINY_SPHERE_SHADING_TOL, "{name}: {e:?}");
        assert_eq!(stats.shadow_rays, f64_stats.shadow_rays, "{name}");
    }
}

/// Every stability scene, f32 and packet against f64 at the same depth: shading, not only hit
/// or miss. The mean absolute error of an image holds f32 rounding (1e-8–1e-7 per channel)
/// plus the few pixels where a grazing or contact ray is decided differently (measured worst:
/// 2.5e-5, huge_ground.toml, whose horizon grazes a sphere of radius 1e4).
const SCENE_MEAN_ABS_TOL: f64 = 1e-4;
/// Of the pixels, the share allowed to differ by more than one 8-bit step: measured worst
/// 2 of 57,600 (huge_ground.toml and huge_floor.toml, contact shadows under spheres standing
/// on the ground).
const SCENE_SHARE_OFF_BY_MORE_THAN_1: f64 = 1e-3;

#[test]
fn stability_scenes_shade_like_f64() {
    let stability = scenes_dir().join("stability");
    for file in shipped_scene_paths()
        .into_iter()
        .filter(|f| f.starts_with(&stability))
    {
        // translated_1e5.toml has its own bounds (`translated_by_1e5_*`): its f64 image is off too.
        if file.ends_with("translated_1e5.toml") {
            continue;
        }
        let [(f64_fb, f64_stats), rest @ ..] =
            render3(scene::load(&file).expect("stability scene loads"));
        for (path, (fb, stats)) in rest.iter().enumerate() {
            let e = wavetrace::output::metrics::compare(fb, &f64_fb);
            let name = format!("{} ({})", file.display(), PATHS[path + 1]);
            eprintln!(
                "{name}: max {:.2e} mean {:.2e}, {} px off by >1",
                e.max_abs, e.mean_abs, e.pixels_8bit_off_by_more_than_1
            );
            assert_eq!(e.non_finite, 0, "{name}");
            assert!(e.mean_abs <= SCENE_MEAN_ABS_TOL, "{name}: {e:?}");
            assert!(
                share_off(&e) <= SCENE_SHARE_OFF_BY_MORE_THAN_1,
                "{name}: {e:?}"
            );
            let diff = stats
                .total_shadow_rays()
                .abs_diff(f64_stats.total_shadow_rays());
            assert!(
                diff as f64
                    <= SCENE_SHARE_OFF_BY_MORE_THAN_1 * f64_stats.total_shadow_rays() as f64,
                "{name}: {} shadow rays, f64 {}",
                stats.total_shadow_rays(),
                f64_stats.total_shadow_rays()
            );
        }
    }
}

#[test]
fn no_nan_or_inf_pixel_in_any_scene_in_either_path() {
    let files = shipped_scene_paths();
    assert!(files.len() >= 15, "{files:?}");
    for file in &files {
        let scene = resized(scene::load(file).expect("shipped scene loads"), 64, 36);
        let a = accel(scene);
        for mode in [Mode::Reference, Mode::Packet] {
            let (fb, _) = render::render(&a, mode, &|| {});
            assert_eq!(non_finite(&fb), 0, "{} in {}", file.display(), mode.name());
        }
    }
}
