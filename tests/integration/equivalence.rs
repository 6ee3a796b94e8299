//! The packet path against the f32 scalar reference, on the same `Accel` (same BVH, same leaf
//! order) and the same rays: primary ids and `t` bit for bit, images and ray counts on every
//! shipped scene, random and adversarial query rays, inactive lanes, and the counters that show a
//! scene pays only for what it has. Every allowed difference is a constant of `tolerance` (tests/integration/tolerance.rs).

use std::path::Path;
use std::sync::OnceLock;

use crate::tolerance as tol;
use glam::Vec3A;
use wavetrace::accel::{Accel, QueryStats};
use wavetrace::geometry::offset::{offset1, shadow_tmax1};
use wavetrace::geometry::{Hit1, Ray1, RayPacket8};
use wavetrace::output::metrics;
use wavetrace::render::camera::{CENTER, CameraBasis, sample_offset};
use wavetrace::render::{self, Framebuffer, Mode, Stats, packet, reference};
use wavetrace::scene::{
    self, Camera, Light, Material, MaterialKind, OffsetMode, Planes, Projection, Scene, Settings,
    SphereFormula, Spheres, prim_id,
};
use wavetrace::simd::{self, LANES};

use crate::common::{Rng, accel, brute, bvh_only, scenes_dir, shipped_scene_paths};

// ----- shared fixtures (also used by `bvh`) ------------------------------------------------------

/// The resolution a shipped scene is tested at: small, so that the million-sphere build (not the
/// render) dominates.
fn test_size(path: &Path) -> (u32, u32) {
    if path
        .file_name()
        .is_some_and(|n| n == "million_spheres.toml")
    {
        (96, 54)
    } else {
        (128, 72)
    }
}

/// Every shipped scene at its test size, built once for the whole test binary.
pub fn shipped_accels() -> &'static [(String, Accel)] {
    static CELL: OnceLock<Vec<(String, Accel)>> = OnceLock::new();
    CELL.get_or_init(|| {
        let paths = shipped_scene_paths();
        assert!(
            paths.len() >= 3 && paths.iter().any(|p| p.ends_with("million_spheres.toml")),
            "expected the shipped scenes under {}, found {paths:?}",
            scenes_dir().display()
        );
        paths
            .iter()
            .map(|path| {
                let mut s = scene::load(path)
                    .unwrap_or_else(|e| panic!("{} must load: {e}", path.display()));
                (s.camera.width, s.camera.height) = test_size(path);
                let name = path.strip_prefix(scenes_dir()).unwrap_or(path);
                (name.display().to_string(), accel(s))
            })
            .collect()
    })
}

pub fn shipped(name: &str) -> &'static Accel {
    &shipped_accels()
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no shipped scene {name}"))
        .1
}

/// Material indices of `random_sphere_scene` (0 grey and 1 red diffuse, 2 chrome and 3 gold mirror).
const DIFFUSE_GREY: u32 = 0;
const MIRROR_GOLD: u32 = 3;

/// `n` random, possibly overlapping spheres in `[-10, 10]³` (radii 0.05 to 1), optionally with a
/// ground plane through the cloud and a tilted plane below it; half the materials are mirrors.
pub fn random_sphere_scene(n: usize, seed: u64, with_planes: bool) -> Scene {
    let mut rng = Rng::new(seed);
    let mut spheres = Spheres::with_capacity(n);
    for _ in 0..n {
        let c = rng.point_in(Vec3A::splat(-10.0), Vec3A::splat(10.0));
        spheres.push(c.into(), rng.range(0.05, 1.0), rng.below(4) as u32);
    }
    let mut planes = Planes::default();
    if with_planes {
        planes.push([0.0, 1.0, 0.0], 0.0, DIFFUSE_GREY);
        let tilted = Vec3A::new(0.3, 1.0, -0.2).normalize();
        planes.push(tilted.into(), 11.0, MIRROR_GOLD);
    }
    let mat = |kind, color| Material { kind, color };
    Scene {
        spheres,
        planes,
        triangles: Default::default(),
        materials: vec![
            mat(MaterialKind::Diffuse, [0.7, 0.7, 0.7]),
            mat(MaterialKind::Diffuse, [0.8, 0.15, 0.1]),
            mat(MaterialKind::Mirror, [0.92, 0.92, 0.92]),
            mat(MaterialKind::Mirror, [1.0, 0.78, 0.34]),
        ],
        lights: vec![
            Light {
                position: [0.0, 30.0, -20.0],
                color: [1.0, 1.0, 1.0],
                intensity: 900.0,
            },
            Light {
                position: [15.0, 4.0, -25.0],
                color: [0.6, 0.7, 1.0],
                intensity: 300.0,
            },
        ],
        camera: Camera {
            position: [0.0, 6.0, -35.0],
            look_at: [0.0, 0.0, 0.0],
            up: [0.0, 1.0, 0.0],
            vfov_deg: 40.0,
            width: 96,
            height: 54,
            projection: Default::default(),
            fit: false,
        },
        settings: Settings::default(),
    }
}

/// The random scene of the query tests: 500 spheres and two planes.
pub fn random_scene_500() -> Scene {
    random_sphere_scene(500, 0x5eed_0500, true)
}

/// The box around every sphere of the scene.
pub fn sphere_extent(scene: &Scene) -> (Vec3A, Vec3A) {
    let s = &scene.spheres;
    let (mut lo, mut hi) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
    for i in 0..s.len() {
        let c = Vec3A::from(s.center(i));
        lo = lo.min(c - Vec3A::splat(s.r[i]));
        hi = hi.max(c + Vec3A::splat(s.r[i]));
    }
    (lo, hi)
}

pub fn ray(origin: Vec3A, dir: Vec3A, tmax: f32) -> Ray1<f32> {
    Ray1 { origin, dir, tmax }
}

/// A ray whose every component is NaN: what an inactive lane may hold.
pub fn nan_ray() -> Ray1<f32> {
    ray(Vec3A::splat(f32::NAN), Vec3A::splat(f32::NAN), f32::NAN)
}

/// `x <= limit`. A function, so that a tolerance of zero reads the same as any other (clippy
/// flags `x <= 0` on an unsigned type as an extreme comparison).
pub fn within<T: PartialOrd>(x: T, limit: T) -> bool {
    x <= limit
}

/// Distance in units in the last place; `u32::MAX` across signs or for NaN.
pub fn ulps(a: f32, b: f32) -> u32 {
    if a.to_bits() == b.to_bits() {
        0
    } else if a.is_nan() || b.is_nan() || a.is_sign_negative() != b.is_sign_negative() {
        u32::MAX
    } else {
        a.to_bits().abs_diff(b.to_bits())
    }
}

pub fn describe_prim(id: u32) -> String {
    if id == prim_id::MISS {
        return "MISS".into();
    }
    let index = id & prim_id::INDEX_MASK;
    match id & !prim_id::INDEX_MASK {
        prim_id::SPHERE => format!("sphere {index}"),
        prim_id::PLANE => format!("plane {index}"),
        _ => format!("prim {id:#010x}"),
    }
}

pub fn describe_ray(r: &Ray1<f32>) -> String {
    format!(
        "origin {:?} dir {:?} (bits {:#010x} {:#010x} {:#010x}) tmax {:e}",
        r.origin,
        r.dir,
        r.dir.x.to_bits(),
        r.dir.y.to_bits(),
        r.dir.z.to_bits(),
        r.tmax
    )
}

pub fn describe_t(t: f32) -> String {
    format!("{t:e} ({:#010x})", t.to_bits())
}

// ----- ray sets ---------------------------------------------------------------------------------

/// Directions along an axis, each zero component both +0.0 and -0.0, and diagonals in a plane
/// of two axes with the third component ±0: where a safe reciprocal is needed in the slab test.
fn axis_directions() -> Vec<Vec3A> {
    let mut dirs = Vec::new();
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            for zeros in [[0.0f32, 0.0], [-0.0, 0.0], [0.0, -0.0], [-0.0, -0.0]] {
                let mut d = [0.0f32; 3];
                d[axis] = sign;
                d[(axis + 1) % 3] = zeros[0];
                d[(axis + 2) % 3] = zeros[1];
                dirs.push(Vec3A::from(d));
            }
        }
    }
    let h = std::f32::consts::FRAC_1_SQRT_2;
    for zero_axis in 0..3 {
        for (a, b) in [(h, h), (h, -h), (-h, h), (-h, -h)] {
            for z in [0.0f32, -0.0] {
                let mut d = [0.0f32; 3];
                d[zero_axis] = z;
                d[(zero_axis + 1) % 3] = a;
                d[(zero_axis + 2) % 3] = b;
                dirs.push(Vec3A::from(d));
            }
        }
    }
    dirs
}

/// The shading point, its geometric normal facing the incoming ray, and the hit's data.
fn surface(accel: &Accel, r: &Ray1<f32>, h: &Hit1<f32>) -> (Vec3A, Vec3A, Vec3A) {
    let p = r.origin + r.dir * h.t;
    let i = (h.prim & prim_id::INDEX_MASK) as usize;
    let n = if h.prim & !prim_id::INDEX_MASK == prim_id::SPHERE {
        let s = &accel.scene.spheres;
        (p - Vec3A::from(s.center(i))) / s.r[i]
    } else {
        let pl = &accel.scene.planes;
        Vec3A::new(pl.nx[i], pl.ny[i], pl.nz[i])
    };
    let dn = r.dir.dot(n);
    let facing = if dn > 0.0 { -n } else { n };
    (p, n, facing)
}

/// Named sets of query rays over `accel`'s scene: random, aimed at spheres, axis-aligned with
/// ±0 components, grazing BVH box faces, from inside spheres, short and long shadow rays to the
/// closest hit, and secondary rays from offset hit points.
pub fn ray_sets(accel: &Accel, seed: u64, n: usize) -> Vec<(&'static str, Vec<Ray1<f32>>)> {
    let mut rng = Rng::new(seed);
    let s = &accel.scene.spheres;
    let (lo, hi) = sphere_extent(&accel.scene);
    let margin = (hi - lo) * 0.25;
    let (olo, ohi) = (lo - margin, hi + margin);
    let inf = f32::INFINITY;
    let mut sets: Vec<(&'static str, Vec<Ray1<f32>>)> = Vec::new();

    let random = (0..n)
        .map(|_| ray(rng.point_in(olo, ohi), rng.direction(), inf))
        .collect();
    sets.push(("random", random));

    let aimed = (0..n)
        .map(|_| {
            let i = rng.below(s.len());
            let target = Vec3A::from(s.center(i)) + rng.direction() * (s.r[i] * rng.unit());
            let o = rng.point_in(olo, ohi);
            ray(o, (target - o).normalize(), inf)
        })
        .collect();
    sets.push(("aimed at spheres", aimed));

    let dirs = axis_directions();
    let mut axis = Vec::new();
    while axis.len() < n {
        let o = rng.point_in(olo, ohi);
        axis.extend(dirs.iter().map(|&d| ray(o, d, inf)));
        // Through a sphere centre along an axis: the other two origin coordinates are exact.
        let c = Vec3A::from(s.center(rng.below(s.len())));
        for &d in &dirs[..24] {
            axis.push(ray(c - d * 25.0, d, inf));
        }
    }
    sets.push(("axis-aligned and ±0 components", axis));

    if let Some(bvh) = &accel.sphere_bvh {
        // Origins exactly on a node's box face, moving parallel to it (tnear == tfar grazing).
        let mut faces = Vec::new();
        while faces.len() < n {
            // Node 1 is the padding slot after the root (see `Bvh::nodes`).
            let k = rng.below(bvh.nodes().len());
            let node = &bvh.nodes()[if k == 1 { 0 } else { k }];
            let (bmin, bmax) = (Vec3A::from(node.min), Vec3A::from(node.max));
            let axis_k = rng.below(3);
            let mut o = rng.point_in(bmin, bmax);
            o[axis_k] = if rng.below(2) == 0 {
                bmin[axis_k]
            } else {
                bmax[axis_k]
            };
            o[(axis_k + 1) % 3] = bmin[(axis_k + 1) % 3] - 1.0;
            let mut d = [0.0f32; 3];
            d[axis_k] = if rng.below(2) == 0 { 0.0 } else { -0.0 };
            d[(axis_k + 1) % 3] = 1.0;
            faces.push(ray(o, Vec3A::from(d), inf));
        }
        sets.push(("on box faces", faces));
    }

    let inside = (0..n)
        .map(|k| {
            let i = rng.below(s.len());
            let c = Vec3A::from(s.center(i));
            let o = if k % 8 == 0 {
                c
            } else {
                c + rng.direction() * (0.5 * s.r[i] * rng.unit())
            };
            ray(o, rng.direction(), inf)
        })
        .collect();
    sets.push(("from inside spheres", inside));

    // Rays derived from the closest hits of the primary-like sets above.
    let mut qs = QueryStats::default();
    let hits: Vec<(Ray1<f32>, Hit1<f32>)> = sets
        .iter()
        .take(3)
        .flat_map(|(_, rays)| rays.iter())
        .filter_map(|r| {
            let h = accel.closest1(r, &mut qs);
            h.is_hit().then_some((*r, h))
        })
        .collect();
    let short = hits
        .iter()
        .map(|(r, h)| ray(r.origin, r.dir, 0.99 * h.t))
        .collect();
    sets.push(("shadow to 0.99 t of the closest hit", short));
    let long = hits
        .iter()
        .map(|(r, h)| ray(r.origin, r.dir, 1.01 * h.t))
        .collect();
    sets.push(("shadow to 1.01 t of the closest hit", long));

    let mut reflected = Vec::new();
    let mut shadow = Vec::new();
    for (r, h) in &hits {
        let (p, n, facing) = surface(accel, r, h);
        let o = offset1::<f32>(
            p,
            facing,
            wavetrace::geometry::offset::hit_scale1(&accel.scene, r, h),
            OffsetMode::Scaled,
        );
        reflected.push(ray(o, r.dir - n * (2.0 * r.dir.dot(n)), inf));
        let light = match accel.scene.lights.first() {
            Some(l) => Vec3A::from(l.position),
            None => rng.point_in(olo, ohi),
        };
        let to = light - o;
        let d = to.length();
        shadow.push(ray(o, to / d, shadow_tmax1::<f32>(o, to / d, d)));
    }
    sets.push(("reflection from an offset hit point", reflected));
    sets.push(("shadow from an offset hit point", shadow));
    sets
}

// ----- comparing the two query forms ------------------------------------------------------------

/// What a set of rays did, to show a test is not vacuous.
#[derive(Default, Debug)]
pub struct Tally {
    pub rays: usize,
    pub hits: usize,
    pub occluded: usize,
}

/// Traces `rays` eight at a time through `closest8`/`occluded8` (the tail padded with inactive
/// NaN lanes) and one at a time through `closest1::<f32>`/`occluded1`, and returns the first lane
/// that differs in hit/miss, primitive, `t` bits or occlusion.
pub fn compare_queries(accel: &Accel, rays: &[Ray1<f32>]) -> Result<Tally, String> {
    let mut qs = QueryStats::default();
    let mut tally = Tally::default();
    for (k, chunk) in rays.chunks(LANES).enumerate() {
        let mut lanes = [nan_ray(); LANES];
        lanes[..chunk.len()].copy_from_slice(chunk);
        let bits = (1u32 << chunk.len()) - 1;
        let p = RayPacket8::from_rays(&lanes, bits);
        let h8 = accel.closest8(&p, &mut qs);
        let o8 = simd::mask_bits(accel.occluded8(&p, &mut qs));
        for (i, r) in chunk.iter().enumerate() {
            let h1 = accel.closest1(r, &mut qs);
            let l = h8.lane(i);
            let where_ = || {
                format!(
                    "ray {} (packet {k}, lane {i}): {}",
                    k * LANES + i,
                    describe_ray(r)
                )
            };
            if l.prim != h1.prim || !within(ulps(l.t, h1.t), tol::QUERY_T_ULPS_PACKET_VS_F32) {
                return Err(format!(
                    "{}\n  closest8: {} at t = {}\n  closest1: {} at t = {}",
                    where_(),
                    describe_prim(l.prim),
                    describe_t(l.t),
                    describe_prim(h1.prim),
                    describe_t(h1.t)
                ));
            }
            // The wide BVH's single-ray walk: the same kernels lane by lane and the tie rule, so
            // the same primitive and the same t bits, no tolerance.
            let hw = accel.closest1_wide(r, &mut qs);
            if hw.prim != h1.prim || hw.t.to_bits() != h1.t.to_bits() {
                return Err(format!(
                    "{}\n  closest1_wide: {} at t = {}\n  closest1: {} at t = {}",
                    where_(),
                    describe_prim(hw.prim),
                    describe_t(hw.t),
                    describe_prim(h1.prim),
                    describe_t(h1.t)
                ));
            }
            let o1 = accel.occluded1(r, &mut qs);
            let ow = accel.occluded1_wide(r, &mut qs);
            if ow != o1 {
                return Err(format!(
                    "{}\n  occluded1_wide: {ow}, occluded1: {o1}",
                    where_()
                ));
            }
            if o1 != (o8 >> i & 1 == 1) {
                return Err(format!(
                    "{}\n  occluded8: {}, occluded1: {o1} (closest hit {} at t = {})",
                    where_(),
                    o8 >> i & 1 == 1,
                    describe_prim(h1.prim),
                    describe_t(h1.t)
                ));
            }
            tally.rays += 1;
            tally.hits += h1.is_hit() as usize;
            tally.occluded += o1 as usize;
        }
        for i in chunk.len()..LANES {
            let l = h8.lane(i);
            if l.prim != prim_id::MISS || l.t.to_bits() != f32::NAN.to_bits() || o8 >> i & 1 == 1 {
                return Err(format!(
                    "inactive NaN padding lane {i} of packet {k} changed: {} at t = {}, occluded {}",
                    describe_prim(l.prim),
                    describe_t(l.t),
                    o8 >> i & 1 == 1
                ));
            }
        }
    }
    Ok(tally)
}

/// Every ray set of `accel` through both query forms, with the closest/any-hit consistency of
/// the shadow sets (nothing blocks before 0.99 t of the closest hit; it blocks before 1.01 t).
fn check_all_ray_sets(label: &str, accel: &Accel, seed: u64, n: usize) {
    let mut qs = QueryStats::default();
    for (set, rays) in ray_sets(accel, seed, n) {
        let tally = compare_queries(accel, &rays)
            .unwrap_or_else(|e| panic!("{label}, {set}: packet and f32 scalar differ at\n{e}"));
        assert!(tally.rays > 0, "{label}, {set}: no rays");
        let expect_blocked = match set {
            "shadow to 0.99 t of the closest hit" => Some(false),
            "shadow to 1.01 t of the closest hit" => Some(true),
            _ => None,
        };
        if let Some(blocked) = expect_blocked {
            if let Some(r) = rays.iter().find(|r| accel.occluded1(r, &mut qs) != blocked) {
                let full = accel.closest1(&ray(r.origin, r.dir, f32::INFINITY), &mut qs);
                panic!(
                    "{label}, {set}: occluded1 is {} for {} (closest hit {} at t = {})",
                    !blocked,
                    describe_ray(r),
                    describe_prim(full.prim),
                    describe_t(full.t)
                );
            }
        } else if !set.starts_with("shadow") {
            assert!(
                tally.hits > 0,
                "{label}, {set}: {tally:?} has no hits; the set tests little"
            );
        }
        if set == "random" {
            assert!(
                tally.hits < tally.rays,
                "{label}, {set}: {tally:?} has no misses"
            );
        }
    }
}

/// hundred_spheres' packets walk the grid (it has 100 spheres, above `GridRule::min_spheres`);
/// the same scene with `--no-grid` keeps the packet BVH walk under test too.
#[test]
fn packet_queries_match_scalar_on_adversarial_rays_hundred_spheres() {
    let grid = shipped("hundred_spheres.toml");
    assert!(grid.sphere_grid.is_some(), "hundred_spheres: no grid");
    check_all_ray_sets("hundred_spheres (grid)", grid, 0x100, 2048);
    let bvh = bvh_only(grid.scene.clone());
    check_all_ray_sets("hundred_spheres (BVH, --no-grid)", &bvh, 0x101, 2048);
}

#[test]
fn packet_queries_match_scalar_on_adversarial_rays_random_spheres() {
    let scene = random_scene_500();
    let default = accel(scene.clone());
    let label = match default.sphere_grid {
        Some(_) => "random 500 (grid)",
        None => "random 500 (BVH, the grid declined)",
    };
    check_all_ray_sets(label, &default, 0x500, 2048);
    check_all_ray_sets(
        "random 500 (BVH, --no-grid)",
        &bvh_only(scene.clone()),
        0x502,
        2048,
    );
    check_all_ray_sets("random 500 (brute force)", &brute(scene), 0x501, 1024);
}

// ----- inactive lanes ---------------------------------------------------------------------------

/// Packs `rays` with the lanes outside `bits` replaced by `fill`.
fn packet_with(rays: &[Ray1<f32>; LANES], bits: u32, fill: Ray1<f32>) -> RayPacket8 {
    let lanes = std::array::from_fn(|i| if bits >> i & 1 == 1 { rays[i] } else { fill });
    RayPacket8::from_rays(&lanes, bits)
}

#[test]
fn inactive_lanes_are_untouched() {
    let random = accel(random_scene_500());
    let hundred_bvh = bvh_only(shipped("hundred_spheres.toml").scene.clone());
    let cases: [(&str, &Accel); 4] = [
        ("hundred_spheres (grid)", shipped("hundred_spheres.toml")),
        ("hundred_spheres (BVH, --no-grid)", &hundred_bvh),
        ("whitted", shipped("whitted.toml")),
        ("random 500", &random),
    ];
    let mut checked_hits = 0;
    for (label, accel) in cases {
        let rays = ray_sets(accel, 0x1a, 256)
            .into_iter()
            .flat_map(|(_, r)| r)
            .collect::<Vec<_>>();
        let mut rng = Rng::new(0x1a);
        let mut qs = QueryStats::default();
        for (k, chunk) in rays.chunks_exact(LANES).enumerate() {
            let chunk: &[Ray1<f32>; LANES] = chunk.try_into().unwrap();
            // Random masks, and the two extremes: all inactive, one active.
            let bits = match k % 16 {
                0 => 0,
                1 => 1 << (k / 16 % LANES),
                _ => rng.next_u64() as u32 & 0xff,
            };
            // Inactive lanes hold NaN rays, or the real (hitting) ray with a finite tmax.
            let fills = [nan_ray(), ray(chunk[0].origin, chunk[0].dir, 7.5)];
            for fill in fills {
                let p = packet_with(chunk, bits, fill);
                let h8 = accel.closest8(&p, &mut qs);
                let o8 = simd::mask_bits(accel.occluded8(&p, &mut qs));
                for i in 0..LANES {
                    let l = h8.lane(i);
                    if bits >> i & 1 == 1 {
                        let h1 = accel.closest1(&chunk[i], &mut qs);
                        assert!(
                            l.prim == h1.prim && l.t.to_bits() == h1.t.to_bits(),
                            "{label}, packet {k} mask {bits:#04x}: active lane {i} {} gives {} at \
                             {}, closest1 {} at {}",
                            describe_ray(&chunk[i]),
                            describe_prim(l.prim),
                            describe_t(l.t),
                            describe_prim(h1.prim),
                            describe_t(h1.t)
                        );
                        assert_eq!(
                            o8 >> i & 1 == 1,
                            accel.occluded1(&chunk[i], &mut qs),
                            "{label}, packet {k} mask {bits:#04x}: active lane {i} occlusion, {}",
                            describe_ray(&chunk[i])
                        );
                        checked_hits += h1.is_hit() as usize;
                    } else {
                        assert!(
                            l.prim == prim_id::MISS
                                && l.t.to_bits() == fill.tmax.to_bits()
                                && o8 >> i & 1 == 0,
                            "{label}, packet {k} mask {bits:#04x}: inactive lane {i} holding {} \
                             came back as {} at t = {} (want MISS at {}), occluded {}",
                            describe_ray(&fill),
                            describe_prim(l.prim),
                            describe_t(l.t),
                            describe_t(fill.tmax),
                            o8 >> i & 1 == 1
                        );
                    }
                }
            }
        }
    }
    assert!(checked_hits > 0, "no active lane hit anything");
}

// ----- shipped scenes ---------------------------------------------------------------------------

fn xy(fb_width: u32, k: usize) -> (usize, usize) {
    (k % fb_width as usize, k / fb_width as usize)
}

#[test]
fn primary_ids_match_on_every_shipped_scene() {
    for (name, accel) in shipped_accels() {
        let p = packet::primary_ids(accel);
        let r = reference::primary_ids::<f32>(accel);
        let w = accel.scene.camera.width;
        let bad: Vec<usize> = (0..p.len()).filter(|&k| p[k] != r[k]).collect();
        assert!(
            within(bad.len(), tol::PRIMARY_ID_MISMATCHES_PACKET_VS_F32),
            "{name}: {} pixels hit different primitives; first at {:?}: packet {}, f32 reference {}",
            bad.len(),
            xy(w, bad[0]),
            describe_prim(p[bad[0]]),
            describe_prim(r[bad[0]])
        );
        assert!(
            p.iter().any(|&id| id != prim_id::MISS),
            "{name}: no primary ray hits anything"
        );
    }
}

/// Traces every pixel's camera ray in the renderer's 4×2 packets and one at a time: the
/// rays (`primary8` vs `primary1`) and the closest hits must agree bit for bit.
#[test]
fn primary_t_is_bit_identical_on_every_shipped_scene() {
    for (name, accel) in shipped_accels() {
        check_primary_t(name, accel);
    }
}

/// The orthographic camera's rays (one origin per lane, one direction) at the pixel centre and
/// off it: `primary8` against `primary1`, and their hits.
#[test]
fn orthographic_primary_rays_are_bit_identical() {
    let mut scene = random_scene_500();
    scene.camera.projection = Projection::Orthographic { view_height: 24.0 };
    check_primary_t("random 500, orthographic", &accel(scene));
}

fn check_primary_t(name: &str, accel: &Accel) {
    {
        let cam = CameraBasis::<f32>::new(&accel.scene.camera);
        let (w, h) = (accel.scene.camera.width, accel.scene.camera.height);
        let mut qs = QueryStats::default();
        let mut worst = 0u32;
        for y0 in (0..h).step_by(2) {
            for x0 in (0..w).step_by(4) {
                let pix: [(u32, u32); LANES] =
                    std::array::from_fn(|i| (x0 + i as u32 % 4, y0 + i as u32 / 4));
                let bits = (0..LANES)
                    .filter(|&i| pix[i].0 < w && pix[i].1 < h)
                    .fold(0u32, |b, i| b | 1 << i);
                // The centre, and an off-centre sample of the `samples` pattern.
                let off = if (x0 / 4 + y0 / 2) % 2 == 0 {
                    CENTER
                } else {
                    sample_offset(3, 4)
                };
                let (origin8, dir) = cam.primary8(
                    simd::from_array(pix.map(|p| p.0 as f32)),
                    simd::from_array(pix.map(|p| p.1 as f32)),
                    off,
                    &Default::default(),
                );
                let rays8: [Ray1<f32>; LANES] = std::array::from_fn(|i| {
                    ray(
                        Vec3A::from(origin8.lane(i)),
                        Vec3A::from(dir.lane(i)),
                        f32::INFINITY,
                    )
                });
                let hit8 = accel.closest8(&RayPacket8::from_rays(&rays8, bits), &mut qs);
                simd::for_each_lane(bits, |i| {
                    let (x, y) = pix[i];
                    let (o1, d1) = cam.primary1(x, y, off);
                    let r1 = ray(o1, d1, f32::INFINITY);
                    let same = (0..3).all(|c| {
                        r1.dir[c].to_bits() == rays8[i].dir[c].to_bits()
                            && r1.origin[c].to_bits() == rays8[i].origin[c].to_bits()
                    });
                    assert!(
                        same,
                        "{name}: pixel ({x}, {y}): primary8 lane {i} {} differs from primary1 {}",
                        describe_ray(&rays8[i]),
                        describe_ray(&r1)
                    );
                    let h1 = accel.closest1(&r1, &mut qs);
                    let l = hit8.lane(i);
                    let d = ulps(l.t, h1.t);
                    worst = worst.max(if l.prim == h1.prim { d } else { 0 });
                    assert!(
                        l.prim == h1.prim && within(d, tol::PRIMARY_T_ULPS),
                        "{name}: pixel ({x}, {y}), lane {i}, {}:\n  closest8 {} at t = {}\n  \
                         closest1 {} at t = {} ({d} ulps)",
                        describe_ray(&r1),
                        describe_prim(l.prim),
                        describe_t(l.t),
                        describe_prim(h1.prim),
                        describe_t(h1.t)
                    );
                });
            }
        }
        eprintln!("{name}: primary t, packet vs f32: worst {worst} ulps");
    }
}

/// The first pixel whose channels differ, as a message.
fn first_differing_pixel(a: &Framebuffer, b: &Framebuffer, what: (&str, &str)) -> String {
    match (0..a.pixels.len())
        .find(|&k| (0..3).any(|c| a.pixels[k][c].to_bits() != b.pixels[k][c].to_bits()))
    {
        Some(k) => format!(
            "first differing pixel {:?}: {} {:?}, {} {:?}",
            xy(a.width, k),
            what.0,
            a.pixels[k],
            what.1,
            b.pixels[k]
        ),
        None => "no pixel differs".into(),
    }
}

fn first_differing_wave(a: &[u64], b: &[u64]) -> Option<(usize, u64, u64)> {
    (0..a.len())
        .find(|&k| a[k] != b[k])
        .map(|k| (k, a[k], b[k]))
}

#[test]
fn packet_image_and_ray_counts_match_f32_reference_on_every_shipped_scene() {
    for (name, accel) in shipped_accels() {
        let (fp, sp) = render::render(accel, Mode::Packet, &|| {});
        let (fr, sr) = render::render(accel, Mode::Reference, &|| {});
        assert_eq!(
            first_differing_wave(&sp.rays, &sr.rays),
            None,
            "{name}: rays per bounce differ (bounce, packet, reference)"
        );
        assert_eq!(
            first_differing_wave(&sp.shadow_rays, &sr.shadow_rays),
            None,
            "{name}: shadow rays per bounce differ (bounce, packet, reference)"
        );
        let e = metrics::compare(&fp, &fr);
        eprintln!(
            "{name}: packet vs f32: max abs {:e}, 8-bit differ {}, {} rays",
            e.max_abs,
            e.pixels_8bit_differ,
            sp.total_rays()
        );
        let diff = || first_differing_pixel(&fp, &fr, ("packet", "f32 reference"));
        assert_eq!(e.non_finite, 0, "{name}: non-finite pixels; {}", diff());
        assert!(
            within(e.max_abs, tol::IMAGE_MAX_ABS_PACKET_VS_F32),
            "{name}: linear max abs {:e} > {:e}; {}",
            e.max_abs,
            tol::IMAGE_MAX_ABS_PACKET_VS_F32,
            diff()
        );
        assert!(
            within(e.pixels_8bit_differ, tol::PIXELS_8BIT_DIFFER_PACKET_VS_F32),
            "{name}: {} pixels differ in 8 bits; {}",
            e.pixels_8bit_differ,
            diff()
        );
    }
}

/// The packet path looks a packet's colours and mirror flags, and its plane lanes' normals,
/// scales and materials, up in one-vector tables when the scene has at most 8 materials (8
/// planes), and per lane from the lists beyond that; every shipped scene has 8 or fewer. Here
/// the random scene with 8 materials and 8 planes (the tables' edge) and with 12 and 10 (the
/// lists), every material on some spheres and planes, half of them mirrors: the packet image
/// must be the f32 reference's, bit for bit.
#[test]
fn packet_image_matches_reference_with_eight_materials_and_planes_and_with_more() {
    for (count, planes) in [(8usize, 8usize), (12, 10)] {
        let mut scene = random_sphere_scene(1500, 0x3a7e_0000 + count as u64, true);
        scene.materials = (0..count)
            .map(|i| Material {
                kind: if i % 2 == 0 {
                    MaterialKind::Mirror
                } else {
                    MaterialKind::Diffuse
                },
                color: [0.3 + 0.05 * i as f32, 0.9 - 0.04 * i as f32, 0.5],
            })
            .collect();
        let s = &mut scene.spheres;
        for i in 0..s.len() {
            s.material[i] = ((i * 7) % count) as u32;
        }
        // Walls around the cloud (n·x + d = 0): beside it, beyond it and above it, a later
        // plane nearer than the earlier ones of its direction, so that the last four are seen.
        let walls = [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 1.0, 0.0],
        ];
        for k in scene.planes.len()..planes {
            scene.planes.push(walls[k % 4], -(60.0 - 3.0 * k as f32), 0);
        }
        scene.planes.material = (0..planes).map(|k| ((k * 5 + 3) % count) as u32).collect();
        let a = accel(scene);
        let (fp, sp) = render::render(&a, Mode::Packet, &|| {});
        let (fr, _) = render::render(&a, Mode::Reference, &|| {});
        let e = metrics::compare(&fp, &fr);
        assert_eq!(
            (e.max_abs, e.non_finite),
            (0.0, 0),
            "{count} materials, {planes} planes; {}",
            first_differing_pixel(&fp, &fr, ("packet", "f32 reference"))
        );
        // Not vacuous: the mirrors reflect.
        assert!(
            sp.rays[1] > 500,
            "{count} materials: {} reflection rays",
            sp.rays[1]
        );
    }
}

/// With one light the packet path queues shadow rays without records and writes an open ray's
/// radiance straight to its pixel, leaving a blocked or unlit diffuse pixel at the band's zero
/// (`ShadowQueue::push_direct`); with more lights it keeps records. Hard case: a mirror colour
/// of 1e20, so that a path's weight overflows to infinity after two mirrors and the
/// reference's `weight · (colour · 0)` for a dark pixel is NaN, not zero (the packet path must
/// write that NaN itself), and so is a missed ray's `weight · background` under the black sky,
/// which the packet path otherwise leaves unwritten. Both scenes, one light and two: the packet
/// image must be the f32 reference's bit for bit, NaNs included.
#[test]
fn packet_image_matches_reference_with_one_light_and_overflowing_weights() {
    for (lights, mirror) in [(1usize, 0.92f32), (1, 1e20), (2, 1e20)] {
        let mut scene = random_sphere_scene(1500, 0x11_9e7e, true);
        scene.lights.truncate(lights);
        scene.materials[2].color = [mirror; 3];
        let a = accel(scene);
        let (fp, sp) = render::render(&a, Mode::Packet, &|| {});
        let (fr, _) = render::render(&a, Mode::Reference, &|| {});
        let what = format!("{lights} lights, mirror colour {mirror:e}");
        let same = |x: f32, y: f32| x.to_bits() == y.to_bits();
        assert!(
            fp.pixels
                .iter()
                .zip(&fr.pixels)
                .all(|(p, r)| (0..3).all(|c| same(p[c], r[c]))),
            "{what}: {}",
            first_differing_pixel(&fp, &fr, ("packet", "f32 reference"))
        );
        // Not vacuous: shadow rays were cast, and with the huge colour some pixel is NaN.
        assert!(
            sp.total_shadow_rays() > 1000,
            "{what}: {} shadow rays",
            sp.total_shadow_rays()
        );
        let nan = fr
            .pixels
            .iter()
            .filter(|p| p.iter().any(|c| c.is_nan()))
            .count();
        assert_eq!(nan > 0, mirror > 1e10, "{what}: {nan} NaN pixels");
    }
}

/// `scenes/stability/` holds the hard numerical cases, which exist to show f32 error (and one
/// known bug); they take part in every packet-versus-f32 and BVH test, but not in the f32-versus-
/// f64 bounds, which `tests/integration/stability.rs` checks case by case.
fn is_stability_scene(name: &str) -> bool {
    name.starts_with("stability")
}

/// The f32-versus-f64 tolerances of a scene: (max abs, mean abs, share off by more than 1).
fn f32_vs_f64_tolerances(scene: &Scene) -> (f64, f64, f64) {
    let near = scene
        .camera
        .position
        .iter()
        .all(|c| c.abs() <= tol::NEAR_ORIGIN_EXTENT);
    if near {
        (
            tol::IMAGE_MAX_ABS_F32_VS_F64,
            tol::IMAGE_MEAN_ABS_F32_VS_F64,
            tol::PIXELS_8BIT_OFF_BY_MORE_THAN_1_F32_VS_F64,
        )
    } else {
        (
            tol::IMAGE_MAX_ABS_F32_VS_F64_FAR,
            tol::IMAGE_MEAN_ABS_F32_VS_F64_FAR,
            tol::PIXELS_8BIT_OFF_BY_MORE_THAN_1_F32_VS_F64_FAR,
        )
    }
}

#[test]
fn f32_reference_is_within_named_tolerance_of_f64_on_every_shipped_scene() {
    for (name, accel) in shipped_accels() {
        if is_stability_scene(name) {
            continue;
        }
        let (fb32, _) = render::render(accel, Mode::Reference, &|| {});
        let (fb64, _) = render::render(accel, Mode::Reference64, &|| {});
        let e = metrics::compare(&fb32, &fb64);
        let ids32 = reference::primary_ids::<f32>(accel);
        let ids64 = reference::primary_ids::<f64>(accel);
        let id_mismatch = ids32.iter().zip(&ids64).filter(|(a, b)| a != b).count();
        let share = |n: usize| n as f64 / e.pixel_count as f64;
        let (max_abs, mean_abs, off_share) = f32_vs_f64_tolerances(&accel.scene);
        let worst = xy(fb32.width, e.worst_pixel);
        eprintln!(
            "{name}: f32 vs f64: max abs {:e} at {worst:?}, mean abs {:e}, off by more than 1 in \
             8 bits: {}, primary id mismatches: {id_mismatch}",
            e.max_abs, e.mean_abs, e.pixels_8bit_off_by_more_than_1
        );
        assert_eq!(
            e.non_finite, 0,
            "{name}: non-finite pixels in the f32 image"
        );
        assert!(
            e.max_abs <= max_abs,
            "{name}: f32 vs f64 max abs {:e} > {max_abs:e} at pixel {worst:?}: f32 {:?}, f64 {:?}",
            e.max_abs,
            fb32.pixels[e.worst_pixel],
            fb64.pixels[e.worst_pixel]
        );
        assert!(
            e.mean_abs <= mean_abs,
            "{name}: f32 vs f64 mean abs {:e} > {mean_abs:e}",
            e.mean_abs
        );
        assert!(
            share(e.pixels_8bit_off_by_more_than_1) <= off_share,
            "{name}: {} of {} pixels are off by more than 1 in 8 bits (f32 vs f64), more than a \
             share of {off_share}",
            e.pixels_8bit_off_by_more_than_1,
            e.pixel_count
        );
        let first = (0..ids32.len())
            .find(|&k| ids32[k] != ids64[k])
            .unwrap_or(0);
        assert!(
            share(id_mismatch) <= tol::PRIMARY_ID_MISMATCH_SHARE_F32_VS_F64,
            "{name}: {id_mismatch} of {} primary rays hit different primitives in f32 and f64; \
             first at {:?}: f32 {}, f64 {}",
            e.pixel_count,
            xy(fb32.width, first),
            describe_prim(ids32[first]),
            describe_prim(ids64[first])
        );
    }
}

// ----- only what the scene needs ----------------------------------------------------------------

fn render_both(scene: &Scene) -> [(Mode, Stats); 2] {
    let a = accel(scene.clone());
    [Mode::Packet, Mode::Reference].map(|m| (m, render::render(&a, m, &|| {}).1))
}

#[test]
fn scene_without_lights_casts_no_shadow_rays() {
    let mut scene = random_scene_500();
    scene.lights.clear();
    for (mode, s) in render_both(&scene) {
        assert!(
            s.rays[0] > 0 && s.reflection_rays() > 0,
            "{}: {s:?}",
            mode.name()
        );
        assert_eq!(s.total_shadow_rays(), 0, "{}: shadow rays", mode.name());
        assert_eq!(
            s.shadow_packets.iter().sum::<u64>(),
            0,
            "{}: shadow packets",
            mode.name()
        );
        assert_eq!(
            s.queries.occluded.nodes,
            0,
            "{}: any-hit walks",
            mode.name()
        );
    }
}

#[test]
fn scene_without_mirrors_runs_no_reflection_wave() {
    let mut scene = random_scene_500();
    for m in &mut scene.materials {
        m.kind = MaterialKind::Diffuse;
    }
    for (mode, s) in render_both(&scene) {
        assert!(
            s.rays[0] > 0 && s.total_shadow_rays() > 0,
            "{}: the scene traced nothing: {s:?}",
            mode.name()
        );
        for k in 1..s.rays.len() {
            assert_eq!(s.rays[k], 0, "{}: rays[{k}]", mode.name());
            assert_eq!(s.packets[k], 0, "{}: packets[{k}]", mode.name());
            assert_eq!(s.shadow_rays[k], 0, "{}: shadow_rays[{k}]", mode.name());
        }
    }
    // The same scene with its mirrors does run reflection waves: the counters are live.
    for (mode, s) in render_both(&random_scene_500()) {
        assert!(
            s.rays[1] > 0,
            "{}: no bounce-1 rays with mirrors",
            mode.name()
        );
        if mode == Mode::Packet {
            assert!(s.packets[1] > 0, "no bounce-1 packets with mirrors");
        }
    }
}

#[test]
fn planes_are_tested_only_when_the_scene_has_some() {
    let without = random_sphere_scene(500, 0x5eed_0500, false);
    for (mode, s) in render_both(&without) {
        assert!(s.rays[0] > 0, "{}: traced nothing", mode.name());
        assert_eq!(s.queries.plane_tests, 0, "{}: plane tests", mode.name());
    }
    let with = random_scene_500();
    let planes = with.planes.len() as u64;
    for (mode, s) in render_both(&with) {
        assert!(s.queries.plane_tests > 0, "{}: no plane tests", mode.name());
        if mode == Mode::Reference {
            // One test per plane per closest-hit and per any-hit query.
            let queries = s.rays.iter().sum::<u64>() + s.total_shadow_rays();
            assert_eq!(
                s.queries.plane_tests,
                planes * queries,
                "reference plane tests"
            );
        }
    }
}

/// The dense field (SCENE.md), 100,000 spheres in 5 layers: every adversarial ray set through
/// the packet walk, the binary single-ray walk and the wide single-ray walk.
#[test]
fn packet_and_wide_queries_match_scalar_on_dense_field_100k() {
    let accel = shipped("dense_field_100k.toml");
    // The packet queries walk the sphere grid here (the scalar ones the BVH), so this compares
    // the grid's lockstep DDA with the BVH walk on every adversarial ray set.
    assert!(
        accel.sphere_grid.is_some(),
        "dense_field_100k: no sphere grid"
    );
    check_all_ray_sets("dense_field_100k", accel, 0xd3, 2048);
}

/// The prefetching walk (`SphereGrid::prefetch`: the reflection and shadow walks ask the cache
/// for the records two cells ahead, on where the records outgrow the caches, as on the dense
/// field 1M) forced on for the 100k field, whose 3.5 MB of records do not get it by the rule:
/// every adversarial ray set must match the scalar walk (its shadow queries take the
/// prefetching walk; its closest-hit queries do not start on surfaces, so they take the plain
/// one), and the image and ray counts the f32 reference's, bit for bit, which puts every
/// reflection wave through the prefetching closest-hit walk (no tolerance: a prefetch is a
/// hint, and this guards the walk's state around it).
#[test]
fn prefetching_walks_match_the_scalar_walk_and_the_reference_image() {
    let scene = crate::common::shipped_scene("dense_field_100k.toml", 192, 108);
    let mut accel = accel(scene.clone());
    let grid = accel
        .sphere_grid
        .as_mut()
        .expect("dense_field_100k: no sphere grid");
    assert!(
        !grid.prefetch,
        "the 100k field's {} bytes of records prefetch by the default rule",
        grid.bytes()
    );
    let forced = wavetrace::grid::SphereGrid::build(
        &scene.spheres,
        &wavetrace::grid::GridRule {
            prefetch_min_bytes: 0,
            ..Default::default()
        },
    )
    .expect("the 100k field's grid");
    assert!(forced.prefetch, "a rule of 0 bytes does not prefetch");
    grid.prefetch = true;
    check_all_ray_sets("dense_field_100k (prefetching)", &accel, 0xd4, 2048);
    let (_, stats) = packet_equals_reference_on("dense_field_100k (prefetching)", &accel);
    assert!(
        stats.rays[1] > 0,
        "no reflection wave: the prefetching walk is not reached"
    );
}

/// Hard case: **a hit at a sphere's pole with `tmax` a float step from it.** A pole touches its
/// sphere's box face, so the box's entry distance and the kernel's `t` are the same number up to
/// rounding, and the kernel's `t` can come out *below* the box's entry. A BVH walk that culled a
/// box entered past `tmax` then skipped a hit that the grid (which tests no boxes) reported:
/// `closest8` returned a sphere that `closest1` missed. The first ray is the case a review found
/// on this scene (bit patterns below). The rest (`pole_rays`) aim at poles steeply and grazing,
/// with `tmax` a float step around each walk's own `t`. With the robust kernel the box's padding
/// and the cull slack keep every such hit counted; the naive kernel, whose `t` at a grazed pole
/// is off by up to 13% (a review measured), exercises the box check every hit must pass
/// (`sphere::admits1`) and the grid's re-walk of a lane whose final hit fails it: all walks must
/// still agree.
#[test]
fn pole_hits_with_tmax_a_float_step_away_match_the_scalar_walk() {
    let accel = shipped("dense_field_100k.toml");
    let v = |x: u32, y: u32, z: u32| {
        Vec3A::new(f32::from_bits(x), f32::from_bits(y), f32::from_bits(z))
    };
    let found = ray(
        v(0x40b3fe9a, 0x40e42448, 0xc22dc3bd),
        v(0xbf7f22a2, 0x3d2ba13b, 0x3d90a5ba),
        f32::from_bits(0x40b73048),
    );
    compare_queries(accel, &[found]).unwrap_or_else(|e| panic!("the review's ray: {e}"));
    // And it is a hit, met along the pole's normal a float step before the box's face: the
    // cull slack (`aabb::CULL_SLACK`) counts it, so the walks agree by finding it.
    let mut qs = QueryStats::default();
    // The sphere is named by its centre and radius (bit patterns): its id is its place in the
    // BVH's leaf order, which a change of the build's partition moves.
    let h = accel.closest1(&found, &mut qs);
    let s = &accel.scene.spheres;
    let sphere_bits = |i: usize| {
        let [x, y, z] = s.center(i);
        [x, y, z, s.r[i]].map(f32::to_bits)
    };
    let index = (h.prim & prim_id::INDEX_MASK) as usize;
    let is_the_sphere = h.prim & !prim_id::INDEX_MASK == prim_id::SPHERE
        && index < s.len()
        && sphere_bits(index) == [0xbf25ee24, 0x40ebd152, 0xc22c25b6, 0x3f1153ef];
    assert!(
        is_the_sphere && h.t.to_bits() == 0x40b73047,
        "the review's ray: {} at t = {}",
        describe_prim(h.prim),
        describe_t(h.t)
    );

    let mut naive_scene = accel.scene.clone();
    naive_scene.settings.sphere_formula = SphereFormula::Naive;
    let naive = crate::common::accel(naive_scene);
    assert!(naive.sphere_grid.is_some(), "the naive variant has no grid");
    for (label, a) in [("robust", accel), ("naive", &naive)] {
        let rays = pole_rays(a, 0x901e);
        let tally = compare_queries(a, &rays).unwrap_or_else(|e| panic!("{label}: {e}"));
        assert!(tally.hits > rays.len() / 3, "{label}: {tally:?}");
    }
}

/// Rays at the six poles of 4,000 spheres of `accel`: from 0.05 r to 3 r and from 1 to 40 away,
/// steeply (within 1e-3 of the face normal) or grazing (1e-1 to 1e-4 rad to the face, the pole's
/// tangent plane), each with `tmax` one step below, at, and one and two steps above the `t` of
/// `closest1` and of `closest8` (when they hit).
fn pole_rays(accel: &Accel, seed: u64) -> Vec<Ray1<f32>> {
    let s = &accel.scene.spheres;
    let mut rng = Rng::new(seed);
    let mut qs = QueryStats::default();
    let mut rays = Vec::new();
    let mut pole_hits = 0;
    for _ in 0..4000 {
        let i = (rng.unit() * (s.len() - 1) as f32) as usize;
        let (c, r) = (Vec3A::from(s.center(i)), s.r[i]);
        for axis in 0..6 {
            let mut out = Vec3A::ZERO;
            out[axis % 3] = if axis < 3 { 1.0 } else { -1.0 };
            let pole = c + out * r;
            let tilt = Vec3A::new(rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.5);
            let from = if rng.coin() {
                out + tilt * 2e-3
            } else {
                let along = (tilt - out * tilt.dot(out)).normalize();
                let angle = 10f32.powf(-rng.range(1.0, 4.0));
                out * angle.sin() + along * angle.cos()
            };
            // Half from close by (most of the field's poles are hidden from 40 away), half far.
            let dist = if rng.coin() {
                r * rng.range(0.05, 3.0)
            } else {
                rng.range(1.0, 40.0)
            };
            let origin = pole + from.normalize() * dist;
            let dir = (pole - origin).normalize();
            let probe = ray(origin, dir, f32::INFINITY);
            let p = RayPacket8::from_rays(&[probe; LANES], 1);
            let walks = [
                accel.closest1(&probe, &mut qs),
                accel.closest8(&p, &mut qs).lane(0),
            ];
            for h in walks.iter().filter(|h| h.is_hit()) {
                pole_hits += (h.prim == i as u32) as usize;
                let t = h.t;
                for tmax in [t.next_down(), t, t.next_up(), t.next_up().next_up()] {
                    rays.push(ray(origin, dir, tmax));
                }
            }
        }
    }
    assert!(
        pole_hits > 12_000,
        "only {pole_hits} rays hit their pole's sphere"
    );
    rays
}

/// Packets whose origins lie beyond the grid's safe radius take the BVH (a lane far away is
/// enough), and those near it take the grid; both must return the scalar BVH walk's hits. The
/// rays are aimed at random spheres of the 100k field from origins at 1e2, 1e3 and 1e4, mixed
/// within packets (every third lane far), so that both routes and the switch between them run.
#[test]
fn far_and_near_origins_match_the_scalar_walk_on_the_grid_scene() {
    let accel = shipped("dense_field_100k.toml");
    let g = accel.sphere_grid.as_ref().expect("a grid");
    let s = &accel.scene.spheres;
    let mut rng = Rng::new(0xfa_0e);
    let mut rays = Vec::new();
    for k in 0..3000 {
        let i = (rng.unit() * (s.len() - 1) as f32) as usize;
        let target = Vec3A::from(s.center(i));
        let dist = [1e2f32, 1e3, 1e4][k % 3];
        let dir =
            Vec3A::new(rng.unit() - 0.5, rng.unit() * 0.5 + 0.1, rng.unit() - 0.5).normalize();
        let origin = target + dir * dist;
        rays.push(ray(origin, (target - origin).normalize(), f32::INFINITY));
    }
    assert!(
        g.safe_radius > 1e2 && g.safe_radius < 1e4,
        "{}",
        g.safe_radius
    );
    let tally = compare_queries(accel, &rays).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        tally.hits > rays.len() / 2,
        "{tally:?}: too few hits to test much"
    );
    // And the grid did answer some of them.
    let mut qs = QueryStats::default();
    let near: Vec<_> = rays.iter().step_by(3).copied().take(8).collect();
    let p = RayPacket8::from_rays(&near.clone().try_into().expect("8 rays"), 0xff);
    accel.closest8(&p, &mut qs);
    assert!(
        qs.closest.cells > 0,
        "the near packet did not walk the grid"
    );
    assert_eq!(qs.closest.nodes, 0, "the near packet walked the BVH");
    // A packet with one lane at 1e4 takes the BVH.
    let mut mixed = near.clone();
    mixed[5] = rays[2];
    let mut qs = QueryStats::default();
    let p = RayPacket8::from_rays(&mixed.try_into().expect("8 rays"), 0xff);
    accel.closest8(&p, &mut qs);
    assert!(
        qs.closest.nodes > 0 && qs.closest.cells == 0,
        "a packet with a far lane walked the grid: {qs:?}"
    );
}

/// The grid rule: SCENE.md's field gets a grid on its own lattice (one cell per generator cell:
/// 142 × 5 × 142 at N = 100,000, one entry per sphere but those touching a cell face), with the
/// ground sphere beside it; so does the 100-sphere field; a scene of fewer spheres than
/// `GridRule::min_spheres`, a scene of widely varied sizes and one of tight clumps far apart get
/// none; and on
/// the dense field the packet walks really go through the grid.
#[test]
fn the_grid_is_built_where_it_suits_and_walked_there() {
    let dense = shipped("dense_field_100k.toml");
    let g = dense
        .sphere_grid
        .as_ref()
        .expect("dense_field_100k: a grid");
    assert_eq!(g.dims, [142, 5, 142], "the generator's lattice");
    assert_eq!(g.rest.len(), 1, "the ground sphere beside the grid");
    let per_sphere = g.entries as f64 / (dense.scene.spheres.len() - 1) as f64;
    assert!(per_sphere < 1.1, "{per_sphere} cell entries per sphere");
    let (_, stats) = render::render(dense, Mode::Packet, &|| {});
    assert!(
        stats.queries.closest.cells > 0 && stats.queries.occluded.cells > 0,
        "the packet render walked no grid cells: {:?}",
        stats.queries
    );
    // At and above `GridRule::min_spheres` (64) a small field gets one too; below it, none.
    let hundred = shipped("hundred_spheres.toml");
    let g = hundred
        .sphere_grid
        .as_ref()
        .expect("hundred_spheres: a grid");
    assert_eq!(
        g.dims,
        [10, 1, 10],
        "one cell per sphere of the 10 x 10 field"
    );
    assert!(
        shipped("whitted.toml").sphere_grid.is_none(),
        "7 spheres: a grid"
    );
    // `random_sphere_scene(6000, seed)` with each sphere moved and resized by `f(index, centre)`.
    let remapped = |seed: u64, f: &mut dyn FnMut(usize, [f32; 3]) -> ([f32; 3], f32)| {
        let mut scene = random_sphere_scene(6000, seed, false);
        let old = std::mem::take(&mut scene.spheres);
        for i in 0..old.len() {
            let (c, r) = f(i, old.center(i));
            scene.spheres.push(c, r, old.material[i]);
        }
        scene
    };
    // Why `accel` builds no grid for `remapped(seed, f)` (failing if it builds one).
    let declined =
        |what: &str, seed: u64, f: &mut dyn FnMut(usize, [f32; 3]) -> ([f32; 3], f32)| {
            let a = accel(remapped(seed, f));
            assert!(a.sphere_grid.is_none(), "{what}: a grid");
            a.grid_declined.unwrap_or_default()
        };
    // Radii spread over four decades: too many large spheres for the `rest` list.
    let mut rng = Rng::new(7);
    let why = declined("varied radii", 0x7a_12ed, &mut |_, c| {
        (c, 0.01 * 10f32.powf(4.0 * rng.unit()))
    });
    assert!(why.contains("larger than 8x the median"), "varied: {why:?}");
    // `GridRule::max_rest`' edge: 24 spheres of r 5 beside 6000 of r 0.05 go beside the grid;
    // 25 are too many.
    let with_large = |n: usize| {
        let mut scene = remapped(0x24, &mut |_, c| (c, 0.05));
        for k in 0..n {
            let x = -9.0 + 18.0 * (k as f32 / n as f32);
            scene.spheres.push([x, 0.0, 15.0], 5.0, (k % 4) as u32);
        }
        accel(scene)
    };
    let g = with_large(24);
    let rest = g.sphere_grid.as_ref().map(|g| g.rest.len());
    assert_eq!(rest, Some(24), "24 large: {:?}", g.grid_declined);
    let why = with_large(25).grid_declined.unwrap_or_default();
    assert!(
        why.starts_with("25 spheres larger than"),
        "25 large: {why:?}"
    );
    // Clusters: four clumps of 1500 small spheres each, 1 unit across and 100 apart. Their grid
    // would hold a sphere in few of its cells and many spheres in each of those (the walk would
    // cross empty cells and then test a crowd): `GridRule::min_efficiency` declines it.
    let why = declined("clumps", 0xc1_0b5, &mut |i, [x, y, z]| {
        let k = (i % 4) as f32;
        (
            [0.05 * x + 100.0 * k, 0.05 * y, 0.05 * z + 50.0 * (k % 2.0)],
            0.02,
        )
    });
    assert!(why.starts_with("efficiency "), "clumps: {why:?}");
    // A tiny cluster far from the origin: cells of 1e-3 at coordinates of 1e5 would be below the
    // DDA's rounding, so no grid (the BVH answers).
    let why = declined("tiny far cluster", 0xfa_12, &mut |_, [x, y, z]| {
        ([1e5 + 1e-3 * x, 1e-3 * y, 1e-3 * z], 1e-4)
    });
    assert!(why.contains("below the DDA's rounding"), "far: {why:?}");
    // 6000 copies of one sphere: each spans every cell of their grid (`GridRule::
    // max_entries_per_sphere` declines it, from the spans' sum before any cell is counted,
    // which at a million copies had taken the count 55 s).
    let why = declined("coincident", 0xc0_1c, &mut |_, _| ([0.5, 0.5, 0.5], 1.0));
    assert!(
        why.starts_with("more than 8 cell entries per sphere"),
        "coincident: {why:?}"
    );
    // The shipped hollow shell: its grid would cross the empty inside.
    let why = shipped("sphere_shell.toml").grid_declined.as_deref();
    assert!(
        why.is_some_and(|w| w.starts_with("efficiency ")),
        "sphere_shell declined for: {why:?}"
    );
    // `GridRule::min_spheres`' edge: a lattice of 64 spheres gets a grid, one of 63 none.
    let lattice = |n: usize| {
        let mut l = random_sphere_scene(0, 0x64, false);
        for i in 0..n {
            let (x, z) = ((i % 8) as f32, (i / 8) as f32);
            l.spheres.push([x, 0.5, z], 0.3, (i % 4) as u32);
        }
        accel(l)
    };
    assert!(lattice(64).sphere_grid.is_some(), "64 spheres: no grid");
    let l63 = lattice(63);
    let why = l63.grid_declined.as_deref();
    assert_eq!(why, Some("63 spheres, fewer than 64"), "63 spheres");
}

/// The grid walk's exit: a lane leaves the grid exactly when it steps past the last cell along
/// its direction, neither a step early (a sphere missed) nor late. On a 20³ lattice of small
/// spheres, packets whose eight rays run parallel to an axis between the spheres' rows (0.35
/// from every centre line, radius 0.1: every ray misses) walk, in lockstep, exactly the grid's
/// cell count along that axis, in both directions of each axis, for the closest-hit and the
/// shadow walks; and they hit nothing. (The walk stops a lane when its index reaches the first
/// one outside the grid, `Dda::outside`; a stop one step late would count one cell more.)
#[test]
fn a_grid_walk_between_the_spheres_visits_every_cell_of_its_row_once() {
    let mut scene = random_sphere_scene(8, 0x9e1d, false);
    scene.spheres = Spheres::default();
    for i in 0..8000usize {
        let c = [
            (i % 20) as f32 + 0.5,
            ((i / 20) % 20) as f32 + 0.5,
            (i / 400) as f32 + 0.5,
        ];
        scene.spheres.push(c, 0.1, (i % 4) as u32);
    }
    let a = accel(scene);
    let g = a.sphere_grid.as_ref().expect("the lattice gets a grid");
    assert_eq!(g.rest.len(), 0);
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let rays: Vec<Ray1<f32>> = (0..LANES)
                .map(|lane| {
                    let mut o = [0.0f32; 3];
                    o[axis] = if sign > 0.0 { -5.0 } else { 25.0 };
                    o[u] = (lane * 2) as f32 + 0.25;
                    o[v] = (18 - 2 * lane) as f32 + 0.75;
                    let mut d = [0.0f32; 3];
                    d[axis] = sign;
                    ray(Vec3A::from(o), Vec3A::from(d), f32::INFINITY)
                })
                .collect();
            let p = RayPacket8::from_rays(&rays.try_into().expect("8 rays"), 0xff);
            let mut qs = QueryStats::default();
            let hit = a.closest8(&p, &mut qs);
            assert_eq!(
                simd::u_to_array(hit.prim),
                [prim_id::MISS; LANES],
                "axis {axis}, sign {sign}: a ray between the rows hit a sphere"
            );
            let blocked = a.occluded8(&p, &mut qs);
            assert!(simd::none(blocked), "axis {axis}, sign {sign}: blocked");
            let expected = g.dims[axis] as u64;
            assert_eq!(
                (qs.closest.cells, qs.occluded.cells),
                (expected, expected),
                "axis {axis}, sign {sign}: cells walked (grid {:?})",
                g.dims
            );
            assert_eq!(qs.closest.nodes + qs.occluded.nodes, 0, "the BVH answered");
        }
    }
}

/// The tie rule: spheres at exactly the same place give exactly the same `t`, and every walk
/// (binary single-ray, wide single-ray, packet on the default path and on the BVH) must return
/// the lowest id among them, whatever order its traversal met them in.
#[test]
fn equal_t_goes_to_the_lowest_sphere_id_in_every_walk() {
    let mut scene = random_sphere_scene(300, 21, false);
    let s = &mut scene.spheres;
    for k in 0..40 {
        // Three copies of sphere k, far apart in index so that they land in different leaves.
        let (c, r, m) = (s.center(k), s.r[k], s.material[k]);
        s.push(c, r, m);
        s.push(c, r, m);
    }
    // The same spheres with `--no-grid`: the same BVH, so the same leaf order and ids, but the
    // packets walk the BVH (at 380 spheres the default may walk the grid).
    let b = bvh_only(scene.clone());
    let a = accel(scene);
    let mut rng = Rng::new(77);
    let (lo, hi) = sphere_extent(&a.scene);
    let mut qs = QueryStats::default();
    let mut ties = 0;
    for _ in 0..4000 {
        let origin = rng.point_in(lo - Vec3A::splat(5.0), hi + Vec3A::splat(5.0));
        let target = rng.point_in(lo, hi);
        let r = ray(origin, (target - origin).normalize(), f32::INFINITY);
        let h1 = a.closest1(&r, &mut qs);
        if !h1.is_hit() {
            continue;
        }
        let i = (h1.prim & prim_id::INDEX_MASK) as usize;
        let sp = &a.scene.spheres;
        let twins: Vec<usize> = (0..sp.len())
            .filter(|&j| sp.center(j) == sp.center(i) && sp.r[j] == sp.r[i])
            .collect();
        assert_eq!(
            i, twins[0],
            "closest1 took {i} of the equal spheres {twins:?}"
        );
        ties += (twins.len() > 1) as usize;
        let hw = a.closest1_wide(&r, &mut qs);
        let h8 = a.closest8(&RayPacket8::from_rays(&[r; LANES], 0xff), &mut qs);
        let hb = b.closest8(&RayPacket8::from_rays(&[r; LANES], 0xff), &mut qs);
        for (what, h) in [
            ("closest1_wide", hw),
            ("closest8", h8.lane(3)),
            ("closest8 (BVH, --no-grid)", hb.lane(3)),
        ] {
            assert_eq!(
                (h.prim, h.t.to_bits()),
                (h1.prim, h1.t.to_bits()),
                "{what} differs from closest1 for {}",
                describe_ray(&r)
            );
        }
    }
    assert!(ties > 100, "only {ties} rays met a set of equal spheres");
}

/// The tie rule on the sphere grid: a lattice of 8,000 spheres (enough for a grid) with every
/// fifth sphere copied twice, under other materials. Equal spheres share their cells: the
/// lowest id (ids are in BVH leaf order) is the cell's inline sphere and the others its
/// further ones, tested after it at exactly the same `t`. The packet walk (through the grid)
/// must return the lowest id, with its own record (material), as the scalar BVH walk does. (`closest8`'s step reads the ids only at a tie: a walk that let an equal `t`
/// win, or compared against a stale id there, returns a copy.)
#[test]
fn equal_t_goes_to_the_lowest_sphere_id_on_the_grid() {
    let mut scene = random_sphere_scene(8, 0x71e5, false);
    scene.spheres = Spheres::default();
    let n = 8000usize;
    for i in 0..n {
        let c = [
            (i % 20) as f32 + 0.5,
            ((i / 20) % 20) as f32 + 0.5,
            (i / 400) as f32 + 0.5,
        ];
        scene.spheres.push(c, 0.3, 0);
    }
    for copy in 1..=2u32 {
        for i in (0..n).step_by(5) {
            let c = scene.spheres.center(i);
            scene.spheres.push(c, 0.3, copy);
        }
    }
    let a = accel(scene);
    assert!(a.sphere_grid.is_some(), "the lattice gets a grid");
    let s = &a.scene.spheres;
    let mut rng = Rng::new(0x7105);
    let mut qs = QueryStats::default();
    let (mut ties, mut hits) = (0usize, 0usize);
    for _ in 0..500 {
        let rays: [Ray1<f32>; LANES] = std::array::from_fn(|_| {
            let o = rng.point_in(Vec3A::new(-2.0, -2.0, 25.0), Vec3A::new(22.0, 22.0, 30.0));
            let target = rng.point_in(Vec3A::splat(0.0), Vec3A::splat(20.0));
            ray(o, (target - o).normalize(), f32::INFINITY)
        });
        let p = RayPacket8::from_rays(&rays, 0xff);
        let (h8, rec) = a.closest8_with_record(&p, false, &mut qs);
        let materials = simd::u_to_array(rec.material);
        for (lane, r) in rays.iter().enumerate() {
            let h1 = a.closest1(r, &mut qs);
            let h = h8.lane(lane);
            assert_eq!(
                (h.prim, h.t.to_bits()),
                (h1.prim, h1.t.to_bits()),
                "closest8 differs from closest1 for {}",
                describe_ray(r)
            );
            if !h1.is_hit() {
                continue;
            }
            hits += 1;
            let i = (h1.prim & prim_id::INDEX_MASK) as usize;
            assert_eq!(
                materials[lane], s.material[i],
                "lane {lane}: the record's material"
            );
            let twins: Vec<usize> = (0..s.len())
                .filter(|&j| s.center(j) == s.center(i))
                .collect();
            assert_eq!(
                i, twins[0],
                "closest1 took {i} of the equal spheres {twins:?}"
            );
            ties += usize::from(twins.len() > 1);
        }
    }
    assert!(hits > 2000, "only {hits} hits");
    assert!(ties > 300, "only {ties} rays met a set of equal spheres");
}

// ----- per-sphere colour, orthographic camera, samples per pixel --------------------------------

/// The random 500-sphere scene (mirrors, planes, two lights) with `f` applied.
fn variant(f: impl FnOnce(&mut Scene)) -> Scene {
    let mut s = random_scene_500();
    f(&mut s);
    s
}

/// Random per-sphere colours in [0, 1], the same for the same seed.
fn colour_spheres(s: &mut Scene) {
    let mut rng = Rng::new(0xc010_0125);
    let old = std::mem::take(&mut s.spheres);
    for i in 0..old.len() {
        let rgb = [rng.unit(), rng.unit(), rng.unit()];
        s.spheres
            .push_colored(old.center(i), old.r[i], old.material[i], rgb);
    }
}

/// Renders `scene` with the packet path and the f32 reference on one `Accel`, requires the two
/// images and the ray counts per class to be identical (no tolerance: the new features add no
/// operation that the two paths order differently), and returns the packet image.
fn packet_equals_reference(name: &str, scene: Scene) -> Framebuffer {
    packet_equals_reference_on(name, &accel(scene)).0
}

/// `packet_equals_reference` on a given `Accel`; returns the packet image and its counters.
fn packet_equals_reference_on(name: &str, accel: &Accel) -> (Framebuffer, Stats) {
    let (fp, sp) = render::render(accel, Mode::Packet, &|| {});
    let (fr, sr) = render::render(accel, Mode::Reference, &|| {});
    assert_eq!(sp.rays, sr.rays, "{name}: rays per bounce differ");
    assert_eq!(sp.shadow_rays, sr.shadow_rays, "{name}: shadow rays differ");
    assert!(
        fp.pixels
            .iter()
            .flatten()
            .zip(fr.pixels.iter().flatten())
            .all(|(a, b)| a.to_bits() == b.to_bits()),
        "{name}: packet and f32 reference images differ; {}",
        first_differing_pixel(&fp, &fr, ("packet", "f32 reference"))
    );
    (fp, sp)
}

#[test]
fn per_sphere_colours_orthographic_and_samples_match_the_reference_bit_for_bit() {
    let plain = packet_equals_reference("plain", variant(|_| {}));
    let cases: Vec<(&str, Scene)> = vec![
        ("per-sphere colours", variant(colour_spheres)),
        (
            "orthographic",
            variant(|s| s.camera.projection = Projection::Orthographic { view_height: 24.0 }),
        ),
        ("samples = 4", variant(|s| s.settings.samples = 4)),
        (
            "samples = 3, orthographic, colours",
            variant(|s| {
                s.settings.samples = 3;
                s.camera.projection = Projection::Orthographic { view_height: 24.0 };
                colour_spheres(s);
            }),
        ),
    ];
    for (name, scene) in cases {
        let img = packet_equals_reference(name, scene);
        // Each feature changes the image: a path that ignored it would still "match".
        let changed = img
            .pixels
            .iter()
            .zip(&plain.pixels)
            .filter(|(a, b)| a != b)
            .count();
        assert!(
            changed > img.pixels.len() / 20,
            "{name}: only {changed} pixels differ from the plain scene"
        );
    }
}

/// The packet path traces a wave's shadow rays after the wave, compacted across packets
/// (`render::wave::ShadowQueue`), and adds each visible light to its pixel's sum afterwards. With
/// three lights that sum is order-dependent in f32 (`(a + b) + c ≠ (a + c) + b`; two terms
/// commute), so a queue that mixed up the order of one pixel's rays would fail here. No tolerance.
#[test]
fn compacted_shadow_rays_sum_three_lights_in_the_reference_order() {
    let scene = variant(|s| {
        s.lights.push(Light {
            position: [-12.0, 9.0, -30.0],
            color: [1.0, 0.5, 0.25],
            intensity: 417.0,
        })
    });
    let two = packet_equals_reference("two lights", variant(|_| {}));
    let three = packet_equals_reference("three lights", scene);
    assert!(
        three
            .pixels
            .iter()
            .zip(&two.pixels)
            .filter(|(a, b)| a != b)
            .count()
            > two.pixels.len() / 20,
        "the third light changed too few pixels to test the order"
    );
}

/// A sphere list with colour columns makes the colour arrays; one without makes none (the
/// scene models only what it needs), and white colours reproduce the uncoloured image exactly.
#[test]
fn white_per_sphere_colours_reproduce_the_plain_image() {
    let plain = packet_equals_reference("plain", variant(|_| {}));
    let white = variant(|s| {
        let old = std::mem::take(&mut s.spheres);
        for i in 0..old.len() {
            s.spheres
                .push_colored(old.center(i), old.r[i], old.material[i], [1.0; 3]);
        }
    });
    assert!(white.spheres.has_colors());
    assert!(!random_scene_500().spheres.has_colors());
    assert_eq!(packet_equals_reference("white", white).pixels, plain.pixels);
}

/// Samples are summed in a fixed order per pixel, so the image does not depend on how many
/// threads render it.
#[test]
fn samples_are_independent_of_the_thread_count() {
    let a = accel(variant(|s| {
        s.settings.samples = 4;
        colour_spheres(s);
    }));
    let render_on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| render::render(&a, Mode::Packet, &|| {}).0)
    };
    let one = render_on(1);
    assert_eq!(one.pixels, render_on(3).pixels);
    // And the mean of 4 stratified samples is not the centre sample: edges are anti-aliased.
    let mut centre = a.scene.clone();
    centre.settings.samples = 1;
    let c = render::render(&accel(centre), Mode::Packet, &|| {}).0;
    assert_ne!(one.pixels, c.pixels);
}

/// The sample pattern: in the unit square, distinct, stratified in x (one per column of width
/// 1/n) and, for powers of two, in y as well; n = 1 is the pixel centre.
#[test]
fn sample_pattern_is_stratified() {
    assert_eq!(sample_offset(0, 1), CENTER);
    for n in [2u32, 3, 4, 5, 8, 16, 64, 256] {
        let pts: Vec<[f32; 2]> = (0..n).map(|s| sample_offset(s, n)).collect();
        for axis in 0..2 {
            if axis == 1 && !n.is_power_of_two() {
                continue;
            }
            let mut cells: Vec<u32> = pts.iter().map(|p| (p[axis] * n as f32) as u32).collect();
            cells.sort_unstable();
            assert_eq!(cells, (0..n).collect::<Vec<_>>(), "n = {n}, axis {axis}");
        }
        assert!(
            pts.iter().flatten().all(|&c| (0.0..1.0).contains(&c)),
            "n = {n}"
        );
    }
}

/// The scalar walk's hits of `rays` (one packet, every lane active), after asserting that the
/// packet's, with and without the `from_surfaces` hint, are the same bit for bit.
fn assert_grid_hits_match_scalar(
    accel: &Accel,
    rays: &[Ray1<f32>; LANES],
    qs: &mut QueryStats,
) -> [Hit1<f32>; LANES] {
    let p = RayPacket8::from_rays(rays, 0xff);
    let (hinted, _) = accel.closest8_with_record(&p, true, qs);
    let plain = accel.closest8(&p, qs);
    std::array::from_fn(|lane| {
        let (r, h1) = (&rays[lane], accel.closest1(&rays[lane], qs));
        for (what, h) in [("hinted", hinted.lane(lane)), ("plain", plain.lane(lane))] {
            assert_eq!(
                (h.prim, h.t.to_bits()),
                (h1.prim, h1.t.to_bits()),
                "{what} closest8 differs from closest1 for {}",
                describe_ray(r)
            );
        }
        h1
    })
}

/// Hard case: rays that start on the grid's spheres, as reflection rays do, which the walk's
/// first step lets skip the spheres they leave (`closest8_with_record` with `from_surfaces`).
/// Each lane leaves a random sphere of the dense 100k field 10⁻² off its surface, outward into
/// the sphere's hemisphere (the skip's case) or, in one lane in eight, inward through it or
/// from a hair inside it (which must stop the skip for the whole packet, and hit the sphere's
/// far side). Every lane's hit must be the scalar walk's, bit for bit, with and without the hint.
#[test]
fn rays_leaving_grid_spheres_hit_what_the_scalar_walk_hits() {
    let accel = shipped("dense_field_100k.toml");
    assert!(accel.sphere_grid.is_some(), "a grid");
    let s = &accel.scene.spheres;
    let mut rng = Rng::new(0x0ff5_e7ed);
    let mut qs = QueryStats::default();
    let (mut hits, mut own) = (0usize, 0usize);
    for _ in 0..3000 {
        let rays: [Ray1<f32>; LANES] = std::array::from_fn(|_| {
            let i = loop {
                let i = rng.below(s.len());
                if s.r[i] < 1.0 {
                    break i; // a field sphere, not the ground
                }
            };
            let c = Vec3A::new(s.cx[i], s.cy[i], s.cz[i]);
            let n = rng.direction();
            let d = rng.direction();
            let out = if d.dot(n) < 0.0 { -d } else { d };
            match rng.below(8) {
                0 => ray(c + n * (s.r[i] * (1.0 - 1.0e-6)), out, f32::INFINITY),
                1 => ray(c + n * (s.r[i] + 1.0e-2), -n, f32::INFINITY),
                _ => ray(c + n * (s.r[i] + 1.0e-2), out, f32::INFINITY),
            }
        });
        let scalar = assert_grid_hits_match_scalar(accel, &rays, &mut qs);
        for (r, &h1) in rays.iter().zip(&scalar) {
            hits += h1.is_hit() as usize;
            let leaves = |i: usize| {
                let c = Vec3A::new(s.cx[i], s.cy[i], s.cz[i]);
                (r.origin - c).length() < s.r[i]
            };
            own += (h1.is_hit() && leaves(h1.prim as usize)) as usize;
        }
    }
    // Not vacuous: most rays hit a neighbour or the ground, and the ones from inside hit their
    // own sphere's far side.
    assert!(hits > 3000 * LANES / 2, "hits {hits}");
    assert!(own > 3000 * LANES / 16, "far-side hits {own}");
}

/// Hard case: a ground that the closest-hit walk does not bound. `SphereGrid::closest8` tests a
/// ground (a `rest` sphere larger than the grid's box) after the walk, and only on the lanes
/// whose ray enters the ground's box by the walk's hit; here the dense 100k field's ground is
/// raised by 0.8, so that the bottom layer's spheres sink into it, and rays from above the field
/// come down steeply beside them: the walk finds a sunk sphere's hidden part behind the ground
/// surface, and the ground must still win. Other rays hit the spheres' visible parts, with the
/// ground below (skipped on their lanes). Every lane's hit must be the scalar walk's, bit for bit.
#[test]
fn a_ground_tested_after_the_walk_still_wins_where_it_is_nearer() {
    let mut scene = crate::common::shipped_scene("dense_field_100k.toml", 64, 36);
    let is_ground = |s: &Spheres, i: usize| s.r[i] > 1000.0;
    let ground = (0..scene.spheres.len())
        .find(|&i| is_ground(&scene.spheres, i))
        .expect("the ground sphere");
    scene.spheres.cy[ground] += 0.8;
    let accel = accel(scene);
    let g = accel.sphere_grid.as_ref().expect("a grid");
    let s = &accel.scene.spheres;
    let ground = (0..s.len()).find(|&i| is_ground(s, i)).expect("the ground");
    assert_eq!(g.rest, vec![ground as u32], "the ground beside the grid");
    // The same field without the ground (shrunk to a speck far below), for what lies behind it.
    let mut scene = accel.scene.clone();
    scene.spheres.cy[ground] = -1.0e5;
    scene.spheres.r[ground] = 1.0;
    let no_ground = bvh_only(scene);
    let mut rng = Rng::new(0x5c0f_f1e5);
    let mut qs = QueryStats::default();
    let (mut ground_hits, mut sunk_behind, mut sphere_hits) = (0usize, 0usize, 0usize);
    for _ in 0..4000 {
        let rays: [Ray1<f32>; LANES] = std::array::from_fn(|lane| {
            let (i, c) = loop {
                let i = rng.below(s.len());
                let c = Vec3A::new(s.cx[i], s.cy[i], s.cz[i]);
                let top = s.cy[ground] + (s.r[ground].powi(2) - c.x * c.x - c.z * c.z).sqrt();
                if s.r[i] < 1.0 && c.y < top - 0.5 * s.r[i] {
                    break (i, c); // a sphere of the bottom layer, sunk past its centre
                }
            };
            let a = rng.unit() * std::f32::consts::TAU;
            let (aim, tilt) = if lane % 2 == 0 {
                // Just inside its equator, which the ground hides from above: ground, then it.
                let rho = s.r[i] * (0.9 + 0.09 * rng.unit());
                (c + Vec3A::new(a.cos(), 0.0, a.sin()) * rho, 0.3)
            } else {
                // Anywhere near it, from a slant: its cap, its neighbours or the ground.
                let rho = s.r[i] * 1.5 * rng.unit();
                (c + Vec3A::new(a.cos(), 0.0, a.sin()) * rho, 3.0)
            };
            let o = Vec3A::new(
                aim.x + (rng.unit() - 0.5) * tilt,
                12.0,
                aim.z + (rng.unit() - 0.5) * tilt,
            );
            ray(o, (aim - o).normalize(), f32::INFINITY)
        });
        let scalar = assert_grid_hits_match_scalar(&accel, &rays, &mut qs);
        for (r, &h1) in rays.iter().zip(&scalar) {
            if h1.prim == ground as u32 {
                ground_hits += 1;
                let behind = no_ground.closest1(r, &mut qs);
                sunk_behind += (behind.is_hit() && behind.t < 20.0) as usize;
            } else {
                sphere_hits += h1.is_hit() as usize;
            }
        }
    }
    // Not vacuous: many ground hits have a sunk sphere right behind them, which the walk finds
    // first, and many rays hit a sphere with the ground below them.
    assert!(
        sunk_behind > 4000 * LANES / 20,
        "sunk behind {sunk_behind} of {ground_hits}"
    );
    assert!(sphere_hits > 4000 * LANES / 4, "sphere hits {sphere_hits}");
}

/// The sphere records the grid walk hands to shading (`closest8_with_record`) must be the hit
/// sphere's own centre, radius and material, exactly as the scene holds them, on every lane that
/// claims one; and no lane whose hit is not a sphere may claim one. Hard case: on sphere_cube a
/// mirror plane and large spheres beside the grid beat the grid's spheres on many lanes (the
/// plane wins after the walk, the large spheres before it), so a record left from the walk
/// would be stale there. Rays: from random points of the grid's box in random directions, as
/// reflection rays start inside the field.
#[test]
fn grid_sphere_records_are_the_hit_spheres_data() {
    for name in ["sphere_cube.toml", "dense_field_100k.toml"] {
        let accel = shipped(name);
        assert!(accel.sphere_grid.is_some(), "{name}: a grid");
        let s = &accel.scene.spheres;
        let g = accel.sphere_grid.as_ref().expect("a grid");
        let mut rng = Rng::new(0x005e_c04d);
        let (mut claimed, mut other_hits) = (0usize, 0usize);
        for _ in 0..2000 {
            let lo = Vec3A::from(g.bounds.min);
            let hi = Vec3A::from(g.bounds.max);
            let rays: [Ray1<f32>; LANES] = std::array::from_fn(|_| {
                let o = lo + (hi - lo) * Vec3A::new(rng.unit(), rng.unit(), rng.unit());
                let d = Vec3A::new(rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.5);
                ray(o, d.normalize_or(Vec3A::Y), f32::INFINITY)
            });
            let p = RayPacket8::from_rays(&rays, 0xff);
            let mut qs = QueryStats::default();
            let (hit, rec) = accel.closest8_with_record(&p, true, &mut qs);
            assert_eq!(
                simd::u_to_array(hit.prim),
                simd::u_to_array(accel.closest8(&p, &mut qs).prim)
            );
            let prim = simd::u_to_array(hit.prim);
            let bits = simd::mask_bits(rec.lanes);
            let (cx, cy, cz) = (
                simd::to_array(rec.center.x),
                simd::to_array(rec.center.y),
                simd::to_array(rec.center.z),
            );
            let (r, m) = (simd::to_array(rec.radius), simd::u_to_array(rec.material));
            for lane in 0..LANES {
                let is_sphere = prim[lane] != prim_id::MISS
                    && prim[lane] & !prim_id::INDEX_MASK == prim_id::SPHERE;
                assert_eq!(bits & (1 << lane) != 0, is_sphere, "{name}: lane {lane}");
                if !is_sphere {
                    other_hits += usize::from(prim[lane] != prim_id::MISS);
                    continue;
                }
                claimed += 1;
                let i = (prim[lane] & prim_id::INDEX_MASK) as usize;
                let got = [cx[lane], cy[lane], cz[lane], r[lane]].map(f32::to_bits);
                let want = [s.cx[i], s.cy[i], s.cz[i], s.r[i]].map(f32::to_bits);
                assert_eq!(got, want, "{name}: sphere {i}'s record");
                assert_eq!(m[lane], s.material[i], "{name}: sphere {i}'s material");
            }
        }
        assert!(claimed > 1000, "{name}: only {claimed} sphere hits");
        if name == "sphere_cube.toml" {
            assert!(other_hits > 100, "the plane won only {other_hits} lanes");
        }
    }
}
