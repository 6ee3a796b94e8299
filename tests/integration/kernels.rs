//! The 8-wide kernels checked lane by lane against their scalar `*1::<f32>` twins (bit for bit),
//! the active-mask contract, and a few hits whose distances are worked out by hand.

use glam::Vec3A;
use wavetrace::geometry::aabb::{Aabb, SlabRay1, SlabRay8, slab1, slab8};
use wavetrace::geometry::offset::{OFFSET_ERROR_ULPS, offset1, offset8};
use wavetrace::geometry::{Hit1, Hit8, KernelConfig, Ray1, RayPacket8, plane, sphere};
use wavetrace::real::Real;
use wavetrace::scene::{OffsetMode, Planes, SphereFormula, Spheres, prim_id};
use wavetrace::simd::{self, F8, LANES, Vec3x8};

use crate::common::Rng;

const FORMULAS: [SphereFormula; 2] = [SphereFormula::Robust, SphereFormula::Naive];

/// Packets per lane-vs-scalar test (eight rays each).
const PACKETS: usize = 3000;

// ----- deterministic inputs ----------------------------------------------------------------------

fn center(s: &Spheres, i: usize) -> Vec3A {
    Vec3A::new(s.cx[i], s.cy[i], s.cz[i])
}

/// Spheres that exercise the formulas: a unit sphere at the origin, a small sphere far away, a
/// huge "ground" sphere, a tiny one near the origin, and random ones.
fn test_spheres(rng: &mut Rng) -> Spheres {
    let mut s = Spheres::default();
    s.push([0.0, 0.0, 0.0], 1.0, 0);
    s.push([3.0, -2.0, 7.0], 0.5, 0);
    s.push([1000.0, 2000.0, -3000.0], 0.01, 0);
    s.push([0.0, -10_001.0, 0.0], 10_000.0, 0);
    s.push([0.001, 0.0, 0.0], 1.0e-3, 0);
    for _ in 0..11 {
        let c = rng.vec(-10.0, 10.0);
        s.push([c.x, c.y, c.z], rng.range(0.1, 3.0), 0);
    }
    s
}

fn test_planes(rng: &mut Rng) -> Planes {
    let mut p = Planes::default();
    p.push([0.0, 1.0, 0.0], 1.0, 0); // y = -1
    p.push([0.0, 0.0, -1.0], 20.0, 0); // z = 20
    p.push([1.0, 0.0, 0.0], -0.0, 0); // x = 0, with a -0 offset
    for _ in 0..5 {
        let n = rng.direction();
        p.push([n.x, n.y, n.z], rng.range(-10.0, 10.0), 0);
    }
    p
}

/// One ray of a random kind; most kinds are aimed at sphere `target` of `s`.
fn adversarial_ray(rng: &mut Rng, s: &Spheres) -> Ray1<f32> {
    let k = rng.below(s.len());
    let (c, r) = (center(s, k), s.r[k]);
    let (origin, dir) = match rng.below(11) {
        // Anywhere, any direction.
        0 => (rng.vec(-20.0, 20.0), rng.direction()),
        // Axis-aligned, the other components ±0, lined up with a sphere centre half of the time.
        1 => {
            let axis = rng.below(3);
            let mut d = [rng.zero(), rng.zero(), rng.zero()];
            d[axis] = if rng.coin() { 1.0 } else { -1.0 };
            let mut o = rng.vec(-20.0, 20.0).to_array();
            if rng.coin() {
                for j in 0..3 {
                    if j != axis {
                        o[j] = c[j] + rng.range(-r, r);
                    }
                }
            }
            (Vec3A::from_array(o), Vec3A::from_array(d))
        }
        // Aimed at a sphere with one direction component ±0 (the origin shares that coordinate).
        2 => {
            let mut o = rng.vec(-20.0, 20.0).to_array();
            let axis = rng.below(3);
            o[axis] = c[axis];
            let mut d = (c - Vec3A::from_array(o)).to_array();
            d[axis] = rng.zero();
            (Vec3A::from_array(o), f32::normalize(Vec3A::from_array(d)))
        }
        // Starting inside a sphere.
        3 => (
            c + rng.direction() * (r * rng.range(0.0, 0.99)),
            rng.direction(),
        ),
        // Tangent to a sphere: through a surface point, perpendicular to its normal.
        4 => {
            let u = rng.direction();
            let w = f32::normalize(f32::cross(u, rng.direction()));
            let p = c + u * r;
            let back = rng.range(0.1, 20.0);
            (p - w * back, w * rng.range(0.5, 2.0))
        }
        // From far away, aimed at a centre (the small far sphere among them).
        5 => {
            let o = c + rng.direction() * rng.range(10.0, 5000.0);
            (o, f32::normalize(c - o))
        }
        // Starting on a surface, either hemisphere (what a secondary ray sees without offset).
        6 => (c + rng.direction() * r, rng.direction()),
        // Unnormalized directions.
        7 => (
            rng.vec(-20.0, 20.0),
            rng.direction() * 10f32.powf(rng.range(-3.0, 3.0)),
        ),
        // Large coordinates.
        8 => (rng.vec(-1.0e4, 1.0e4), rng.direction()),
        // Axis-aligned and perpendicular to `O − C`, so `b = −f·d` is exactly ±0: the branch of
        // `q = b ± √disc` is decided by the sign rule alone. Mostly from inside the sphere.
        9 => {
            let axis = rng.below(3);
            let mut d = [rng.zero(), rng.zero(), rng.zero()];
            d[axis] = if rng.coin() { 1.0 } else { -1.0 };
            let mut o = (c + rng.direction() * (r * rng.range(0.0, 1.2))).to_array();
            o[axis] = c[axis];
            (Vec3A::from_array(o), Vec3A::from_array(d))
        }
        // Aimed at a centre through a random point of the sphere, from nearby.
        _ => {
            let target = c + rng.direction() * (r * rng.unit());
            let o = rng.vec(-20.0, 20.0);
            (o, f32::normalize(target - o))
        }
    };
    let tmax = match rng.below(4) {
        0 => rng.range(0.0, 50.0),
        _ => f32::INFINITY,
    };
    Ray1 { origin, dir, tmax }
}

fn rand_packet(rng: &mut Rng, s: &Spheres) -> ([Ray1<f32>; LANES], u32) {
    let rays: [Ray1<f32>; LANES] = std::array::from_fn(|_| adversarial_ray(rng, s));
    let bits = match rng.below(4) {
        0 => rng.next_u32() & 0xFF,
        _ => 0xFF,
    };
    (rays, bits)
}

fn fmt(x: f32) -> String {
    format!("{x:e} (0x{:08x})", x.to_bits())
}

fn fmt_ray(r: &Ray1<f32>) -> String {
    format!(
        "origin [{}, {}, {}], dir [{}, {}, {}], tmax {}",
        fmt(r.origin.x),
        fmt(r.origin.y),
        fmt(r.origin.z),
        fmt(r.dir.x),
        fmt(r.dir.y),
        fmt(r.dir.z),
        fmt(r.tmax)
    )
}

/// Panics with the first lane whose 8-wide hit differs from the scalar one.
fn assert_hits_match(
    what: &str,
    rays: &[Ray1<f32>; LANES],
    bits: u32,
    h8: &Hit8,
    h1: &[Hit1<f32>],
) {
    for lane in 0..LANES {
        if bits & (1 << lane) == 0 {
            continue;
        }
        let (got, want) = (h8.lane(lane), h1[lane]);
        assert!(
            got.t.to_bits() == want.t.to_bits() && got.prim == want.prim,
            "{what}: first mismatch at lane {lane}, ray {}: intersect8 t = {}, prim = {:#010x}; \
             intersect1 t = {}, prim = {:#010x}",
            fmt_ray(&rays[lane]),
            fmt(got.t),
            got.prim,
            fmt(want.t),
            want.prim
        );
    }
}

fn assert_occlusion_matches(what: &str, rays: &[Ray1<f32>; LANES], bits: u32, m: u32, o1: &[bool]) {
    for lane in 0..LANES {
        let want = bits & (1 << lane) != 0 && o1[lane];
        assert_eq!(
            m & (1 << lane) != 0,
            want,
            "{what}: first mismatch at lane {lane} (active {}), ray {}: occluded8 {}, occluded1 {}",
            bits & (1 << lane) != 0,
            fmt_ray(&rays[lane]),
            m & (1 << lane) != 0,
            o1[lane]
        );
    }
}

// ----- (a) the active mask -----------------------------------------------------------------------

/// Inactive lanes hold NaN rays or rays that would hit if they were active; their hit records hold
/// NaN payloads, -0 and +inf. After every kernel they must come back bit for bit, and no inactive
/// lane may be reported occluded.
#[test]
fn inactive_lanes_are_untouched() {
    let mut rng = Rng::new(1);
    let s = test_spheres(&mut rng);
    let pl = test_planes(&mut rng);
    let nan = f32::from_bits(0x7FC0_0BAD);
    let mut active_hits = 0usize;
    for round in 0..2048u32 {
        let bits = round & 0xFF;
        // Every ray is aimed into the unit sphere from outside (and crosses y = -1 or x = 0 often),
        // so that dropping the mask would change inactive lanes.
        let mut rays: [Ray1<f32>; LANES] = std::array::from_fn(|_| {
            let o = rng.direction() * rng.range(3.0, 8.0);
            Ray1 {
                origin: o,
                dir: f32::normalize(rng.direction() * 0.5 - o),
                tmax: f32::INFINITY,
            }
        });
        let mut t0 = [0.0f32; LANES];
        let mut prim0 = [0u32; LANES];
        for lane in 0..LANES {
            if bits & (1 << lane) != 0 {
                t0[lane] = rays[lane].tmax;
                prim0[lane] = prim_id::MISS;
                continue;
            }
            prim0[lane] = rng.next_u32();
            if (round as usize + lane).is_multiple_of(2) {
                // A NaN ray with a NaN-payload hit record.
                rays[lane] = Ray1 {
                    origin: Vec3A::splat(nan),
                    dir: Vec3A::new(nan, -0.0, f32::from_bits(0xFF80_0001)),
                    tmax: nan,
                };
                t0[lane] = f32::from_bits(0x7FC0_0000 | lane as u32);
            } else {
                // A ray that would hit; its record says "nothing closer than +inf" (or -0).
                t0[lane] = if lane % 3 == 0 { -0.0 } else { f32::INFINITY };
            }
        }
        let p = RayPacket8::from_rays(&rays, bits);
        let fresh = Hit8 {
            t: simd::from_array(t0),
            prim: simd::u_from_array(prim0),
        };
        let check = |what: &str, h: &Hit8| {
            for lane in 0..LANES {
                if bits & (1 << lane) != 0 {
                    continue;
                }
                let got = h.lane(lane);
                assert!(
                    got.t.to_bits() == t0[lane].to_bits() && got.prim == prim0[lane],
                    "{what}: inactive lane {lane} (mask {bits:#010b}), ray {}, changed: t {} -> {}, \
                     prim {:#010x} -> {:#010x}",
                    fmt_ray(&rays[lane]),
                    fmt(t0[lane]),
                    fmt(got.t),
                    prim0[lane],
                    got.prim
                );
            }
        };
        for formula in FORMULAS {
            let mut h = fresh;
            for i in 0..s.len() {
                sphere::intersect8(&p, &s, i, formula, &mut h);
                let m = simd::mask_bits(sphere::occluded8(&p, &s, i, formula));
                assert_eq!(
                    m & !bits,
                    0,
                    "sphere::occluded8 ({formula:?}) set inactive lanes"
                );
            }
            check(&format!("sphere::intersect8 ({formula:?})"), &h);
            active_hits += (0..LANES)
                .filter(|&l| bits & (1 << l) != 0 && h.lane(l).prim != prim_id::MISS)
                .count();
        }
        let mut h = fresh;
        for i in 0..pl.len() {
            plane::intersect8(&p, &pl, i, &mut h);
            let m = simd::mask_bits(plane::occluded8(&p, &pl, i));
            assert_eq!(m & !bits, 0, "plane::occluded8 set inactive lanes");
        }
        check("plane::intersect8", &h);
    }
    // Every active ray is aimed into the unit sphere: the kernels did write active lanes.
    assert!(
        active_hits > 10_000,
        "only {active_hits} active hits: the test exercised nothing"
    );
}

// ----- (b) lane against scalar -------------------------------------------------------------------

#[test]
fn sphere_intersect8_matches_intersect1_bit_for_bit() {
    let mut rng = Rng::new(2);
    let s = test_spheres(&mut rng);
    let mut hits = [0usize; 2];
    for _ in 0..PACKETS {
        let (rays, bits) = rand_packet(&mut rng, &s);
        let p = RayPacket8::from_rays(&rays, bits);
        for (fi, formula) in FORMULAS.into_iter().enumerate() {
            // Sphere by sphere, each from a fresh record, so that no hit hides behind a closer one.
            for i in 0..s.len() {
                let mut h8 = Hit8::miss(p.tmax);
                sphere::intersect8(&p, &s, i, formula, &mut h8);
                let h1: Vec<Hit1<f32>> = rays
                    .iter()
                    .map(|r| {
                        let mut h = Hit1::miss(r.tmax);
                        sphere::intersect1(r, &s, i, formula, &mut h);
                        h
                    })
                    .collect();
                let what = format!(
                    "sphere {i} ({formula:?}, c = {:?}, r = {})",
                    center(&s, i),
                    s.r[i]
                );
                assert_hits_match(&what, &rays, bits, &h8, &h1);
                hits[fi] += (0..LANES)
                    .filter(|&l| bits & (1 << l) != 0 && h1[l].is_hit())
                    .count();
            }
            // And the closest hit over all spheres, as traversal accumulates it.
            let mut h8 = Hit8::miss(p.tmax);
            let mut h1: Vec<Hit1<f32>> = rays.iter().map(|r| Hit1::miss(r.tmax)).collect();
            for i in 0..s.len() {
                sphere::intersect8(&p, &s, i, formula, &mut h8);
                for (r, h) in rays.iter().zip(h1.iter_mut()) {
                    sphere::intersect1(r, &s, i, formula, h);
                }
            }
            assert_hits_match(&format!("all spheres ({formula:?})"), &rays, bits, &h8, &h1);
        }
    }
    for (fi, n) in hits.iter().enumerate() {
        assert!(
            *n > PACKETS,
            "{:?}: only {n} hits, the rays miss too often",
            FORMULAS[fi]
        );
    }
}

#[test]
fn sphere_occluded8_matches_occluded1() {
    let mut rng = Rng::new(3);
    let s = test_spheres(&mut rng);
    let mut blocked = 0usize;
    for _ in 0..PACKETS {
        let (rays, bits) = rand_packet(&mut rng, &s);
        let p = RayPacket8::from_rays(&rays, bits);
        for formula in FORMULAS {
            for i in 0..s.len() {
                let m = simd::mask_bits(sphere::occluded8(&p, &s, i, formula));
                let o1: Vec<bool> = rays
                    .iter()
                    .map(|r| sphere::occluded1(r, &s, i, formula))
                    .collect();
                let what = format!("sphere {i} ({formula:?})");
                assert_occlusion_matches(&what, &rays, bits, m, &o1);
                blocked += m.count_ones() as usize;
            }
        }
    }
    assert!(blocked > PACKETS, "only {blocked} occluded lanes");
}

/// Rays for the plane kernels: the sphere-aimed kinds plus rays parallel to a plane, rays lying in
/// one, and rays starting on one.
fn plane_ray(rng: &mut Rng, s: &Spheres, pl: &Planes) -> Ray1<f32> {
    let mut r = adversarial_ray(rng, s);
    let i = rng.below(pl.len());
    let n = Vec3A::new(pl.nx[i], pl.ny[i], pl.nz[i]);
    match rng.below(5) {
        0 => {
            // Parallel to plane i (N·d = 0 exactly when the plane is axis-aligned).
            r.dir = f32::normalize(f32::cross(n, rng.direction()));
        }
        1 => {
            // Starting on plane i: O = -D·N.
            r.origin = n * -pl.d[i] + f32::cross(n, rng.direction()) * rng.range(0.0, 10.0);
        }
        _ => {}
    }
    r
}

#[test]
fn plane_kernels_match_scalar() {
    let mut rng = Rng::new(4);
    let s = test_spheres(&mut rng);
    let pl = test_planes(&mut rng);
    let mut hits = 0usize;
    for _ in 0..PACKETS {
        let rays: [Ray1<f32>; LANES] = std::array::from_fn(|_| plane_ray(&mut rng, &s, &pl));
        let bits = if rng.coin() {
            0xFF
        } else {
            rng.next_u32() & 0xFF
        };
        let p = RayPacket8::from_rays(&rays, bits);
        for i in 0..pl.len() {
            let mut h8 = Hit8::miss(p.tmax);
            plane::intersect8(&p, &pl, i, &mut h8);
            let h1: Vec<Hit1<f32>> = rays
                .iter()
                .map(|r| {
                    let mut h = Hit1::miss(r.tmax);
                    plane::intersect1(r, &pl, i, &mut h);
                    h
                })
                .collect();
            let what = format!(
                "plane {i} (n = [{}, {}, {}], d = {})",
                pl.nx[i], pl.ny[i], pl.nz[i], pl.d[i]
            );
            assert_hits_match(&what, &rays, bits, &h8, &h1);
            hits += h1.iter().filter(|h| h.is_hit()).count();
            let m = simd::mask_bits(plane::occluded8(&p, &pl, i));
            let o1: Vec<bool> = rays.iter().map(|r| plane::occluded1(r, &pl, i)).collect();
            assert_occlusion_matches(&what, &rays, bits, m, &o1);
        }
        let mut h8 = Hit8::miss(p.tmax);
        let mut h1: Vec<Hit1<f32>> = rays.iter().map(|r| Hit1::miss(r.tmax)).collect();
        for i in 0..pl.len() {
            plane::intersect8(&p, &pl, i, &mut h8);
            for (r, h) in rays.iter().zip(h1.iter_mut()) {
                plane::intersect1(r, &pl, i, h);
            }
        }
        assert_hits_match("all planes", &rays, bits, &h8, &h1);
    }
    assert!(hits > PACKETS, "only {hits} plane hits");
}

/// The facing plane normal (what both renderers shade a plane with) is the same lane for lane,
/// bit for bit, including rays parallel to the plane (`N·d = 0`: not flipped) and rays from
/// either side; and it does face the ray wherever `N·d ≠ 0`.
#[test]
fn plane_facing_normal_matches_scalar() {
    let mut rng = Rng::new(11);
    let s = test_spheres(&mut rng);
    let pl = test_planes(&mut rng);
    let (mut flipped, mut kept) = (0usize, 0usize);
    for _ in 0..PACKETS {
        let rays: [Ray1<f32>; LANES] = std::array::from_fn(|_| plane_ray(&mut rng, &s, &pl));
        let p = RayPacket8::from_rays(&rays, 0xFF);
        for i in 0..pl.len() {
            let n = Vec3A::new(pl.nx[i], pl.ny[i], pl.nz[i]);
            let n8 = plane::facing8(Vec3x8::splat(n.to_array()), p.dir);
            let lanes = [n8.x, n8.y, n8.z].map(simd::to_array);
            for (lane, r) in rays.iter().enumerate() {
                let n1 = plane::facing1::<f32>(n, r.dir);
                let got = [lanes[0][lane], lanes[1][lane], lanes[2][lane]];
                assert_eq!(
                    got.map(f32::to_bits),
                    n1.to_array().map(f32::to_bits),
                    "plane {i}, lane {lane}, ray {r:?}"
                );
                assert!(
                    n1.dot(r.dir) <= 0.0,
                    "plane {i}: {n1:?} does not face {r:?}"
                );
                if n1 == -n { flipped += 1 } else { kept += 1 }
            }
        }
    }
    assert!(
        flipped > PACKETS && kept > PACKETS,
        "flipped {flipped}, kept {kept}"
    );
}

/// A box of a random kind: ordinary, flat in one axis, a sphere's box, or a point.
fn rand_box(rng: &mut Rng) -> Aabb {
    let a = rng.vec(-10.0, 10.0);
    let b = rng.vec(-10.0, 10.0);
    let mut bx = Aabb {
        min: a.min(b).to_array(),
        max: a.max(b).to_array(),
    };
    match rng.below(5) {
        0 => {
            let k = rng.below(3);
            bx.max[k] = bx.min[k];
        }
        1 => bx = Aabb::of_sphere(rng.vec(-10.0, 10.0).to_array(), rng.range(0.01, 3.0)),
        2 => bx.max = bx.min,
        _ => {}
    }
    bx
}

/// A ray against box `bx`: from anywhere, from a face or edge, from inside, with ±0 components.
fn slab_ray(rng: &mut Rng, bx: &Aabb) -> (Vec3A, Vec3A, f32) {
    let mut o = rng.vec(-15.0, 15.0).to_array();
    match rng.below(4) {
        0 => {
            // On a face plane (or several), possibly on the box.
            for k in 0..3 {
                if rng.coin() {
                    o[k] = if rng.coin() { bx.min[k] } else { bx.max[k] };
                }
            }
        }
        1 => {
            for k in 0..3 {
                o[k] = rng.range(bx.min[k], bx.max[k]);
            }
        }
        _ => {}
    }
    let mut d = match rng.below(3) {
        0 => rng.direction().to_array(),
        1 => {
            // At a point of the box.
            let t: [f32; 3] = std::array::from_fn(|k| rng.range(bx.min[k], bx.max[k]));
            f32::normalize(Vec3A::from_array(t) - Vec3A::from_array(o)).to_array()
        }
        _ => {
            let mut d = [0.0; 3];
            d[rng.below(3)] = if rng.coin() { 1.0 } else { -1.0 };
            d
        }
    };
    for k in 0..3 {
        if d[k] == 0.0 || rng.below(4) == 0 {
            d[k] = rng.zero();
        }
        if d[k].is_nan() {
            d[k] = 1.0; // normalize of a zero vector
        }
    }
    let tmax = if rng.coin() {
        f32::INFINITY
    } else {
        rng.range(0.0, 30.0)
    };
    (Vec3A::from_array(o), Vec3A::from_array(d), tmax)
}

#[test]
fn slab8_matches_slab1_without_nan() {
    let mut rng = Rng::new(5);
    let mut entered = 0usize;
    for _ in 0..PACKETS * 2 {
        let bx = rand_box(&mut rng);
        let rays: [(Vec3A, Vec3A, f32); LANES] = std::array::from_fn(|_| slab_ray(&mut rng, &bx));
        let o = Vec3x8::from_lanes(rays.map(|r| r.0.to_array()));
        let d = Vec3x8::from_lanes(rays.map(|r| r.1.to_array()));
        let tmax = simd::from_array(rays.map(|r| r.2));
        let r8 = SlabRay8::new(o, d, &KernelConfig::default());
        let (tnear, m) = slab8(&r8, &bx, tmax);
        let tnear = simd::to_array(tnear);
        let m = simd::mask_bits(m);
        for lane in 0..LANES {
            let (ro, rd, rt) = rays[lane];
            let r1 = SlabRay1::<f32>::new(ro, rd);
            let ctx = || {
                format!(
                    "lane {lane}, box {bx:?}, origin {ro:?}, dir [{}, {}, {}], tmax {}",
                    fmt(rd.x),
                    fmt(rd.y),
                    fmt(rd.z),
                    fmt(rt)
                )
            };
            let inv8 = r8.inv_dir.lane(lane);
            assert_eq!(
                inv8.map(f32::to_bits),
                r1.inv_dir.to_array().map(f32::to_bits),
                "safe reciprocal of the direction differs: {}",
                ctx()
            );
            assert!(!tnear[lane].is_nan(), "slab8 tnear is NaN: {}", ctx());
            let s1 = slab1(&r1, &bx, rt);
            assert_eq!(
                m & (1 << lane) != 0,
                s1.is_some(),
                "hit decision differs (slab8 tnear {}, slab1 {:?}): {}",
                fmt(tnear[lane]),
                s1,
                ctx()
            );
            if let Some(t1) = s1 {
                assert_eq!(
                    tnear[lane].to_bits(),
                    t1.to_bits(),
                    "entry distance differs: slab8 {} vs slab1 {}: {}",
                    fmt(tnear[lane]),
                    fmt(t1),
                    ctx()
                );
                entered += 1;
            }
        }
    }
    assert!(entered > PACKETS, "only {entered} rays entered their box");
}

/// Points, normals and error scales for the offset kernels: coordinates near 0, ±0, negative,
/// up to 1e5; normals with ±0 and ±1 components; scales from 0 to 1e6.
fn offset_inputs(rng: &mut Rng) -> ([f32; 3], [f32; 3], f32) {
    let coord = |rng: &mut Rng| -> f32 {
        let v = match rng.below(6) {
            0 => rng.zero(),
            1 => 1.0 / 32.0,
            2 => rng.range(-0.05, 0.05),
            3 => rng.range(-1.0e5, 1.0e5),
            4 => 10f32.powf(rng.range(-6.0, 5.0)),
            _ => rng.range(-10.0, 10.0),
        };
        if rng.coin() { v } else { -v }
    };
    let p = [coord(rng), coord(rng), coord(rng)];
    let n = match rng.below(3) {
        0 => {
            let mut n = [rng.zero(), rng.zero(), rng.zero()];
            n[rng.below(3)] = if rng.coin() { 1.0 } else { -1.0 };
            n
        }
        _ => rng.direction().to_array(),
    };
    let scale = match rng.below(3) {
        0 => 0.0,
        _ => 10f32.powf(rng.range(-3.0, 6.0)),
    };
    (p, n, scale)
}

#[test]
fn offset8_matches_offset1_bit_for_bit() {
    let mut rng = Rng::new(6);
    for mode in [
        OffsetMode::Scaled,
        OffsetMode::Epsilon(1.0e-4),
        OffsetMode::Epsilon(0.0),
    ] {
        for _ in 0..PACKETS {
            let inputs: [([f32; 3], [f32; 3], f32); LANES] =
                std::array::from_fn(|_| offset_inputs(&mut rng));
            let p8 = Vec3x8::from_lanes(inputs.map(|x| x.0));
            let n8 = Vec3x8::from_lanes(inputs.map(|x| x.1));
            let s8 = simd::from_array(inputs.map(|x| x.2));
            let got = offset8(p8, n8, s8, mode);
            for lane in 0..LANES {
                let (p, n, scale) = inputs[lane];
                let want = offset1::<f32>(Vec3A::from_array(p), Vec3A::from_array(n), scale, mode);
                let g = got.lane(lane);
                assert_eq!(
                    g.map(f32::to_bits),
                    want.to_array().map(f32::to_bits),
                    "offset ({mode:?}): lane {lane}, p = {p:?}, n = {n:?}: offset8 {g:?} vs offset1 {want:?}"
                );
            }
        }
    }
}

#[test]
fn sphere_surface8_matches_surface1_bit_for_bit() {
    // The hit point and the facing normal that shading rebuilds from a hit, over the adversarial
    // rays (inside origins, grazing, the tiny far and the huge sphere included).
    let mut rng = Rng::new(7);
    let s = test_spheres(&mut rng);
    let mut checked = [0usize; 2];
    for _ in 0..PACKETS {
        let (rays, bits) = rand_packet(&mut rng, &s);
        let p = RayPacket8::from_rays(&rays, bits);
        for (fi, formula) in FORMULAS.into_iter().enumerate() {
            for i in 0..s.len() {
                let mut h8 = Hit8::miss(p.tmax);
                sphere::intersect8(&p, &s, i, formula, &mut h8);
                let c = Vec3x8::splat(s.center(i));
                let r: F8 = simd::splat(s.r[i]);
                let (pt8, n8) = sphere::surface8(&p, c, r, h8.t, formula);
                for lane in 0..LANES {
                    let h = h8.lane(lane);
                    if bits & (1 << lane) == 0 || !h.is_hit() {
                        continue;
                    }
                    checked[fi] += 1;
                    let (pt1, n1) = sphere::surface1(&rays[lane], &s, i, h.t, formula);
                    let bits_of = |v: [f32; 3]| v.map(f32::to_bits);
                    assert_eq!(
                        (bits_of(pt8.lane(lane)), bits_of(n8.lane(lane))),
                        (bits_of(pt1.to_array()), bits_of(n1.to_array())),
                        "{formula:?}: lane {lane}, sphere {i}, ray {:?}, t = {}",
                        rays[lane],
                        h.t
                    );
                }
            }
        }
    }
    assert!(checked.iter().all(|&n| n > PACKETS), "{checked:?}");
}

// ----- (c) distances worked out by hand ----------------------------------------------------------

fn unit_sphere() -> Spheres {
    let mut s = Spheres::default();
    s.push([0.0, 0.0, 0.0], 1.0, 0);
    s
}

fn ray(o: [f32; 3], d: [f32; 3], tmax: f32) -> Ray1<f32> {
    Ray1 {
        origin: Vec3A::from_array(o),
        dir: Vec3A::from_array(d),
        tmax,
    }
}

/// The closest hit of `r` against sphere 0 of `s`, from `intersect1::<f32>`, `intersect1::<f64>`
/// and every lane of `intersect8`, which must all agree.
fn sphere_hit(s: &Spheres, r: Ray1<f32>, formula: SphereFormula) -> Option<f32> {
    let mut h1 = Hit1::miss(r.tmax);
    sphere::intersect1(&r, s, 0, formula, &mut h1);
    let r64 = Ray1::<f64> {
        origin: f64::v_f32(r.origin.to_array()),
        dir: f64::v_f32(r.dir.to_array()),
        tmax: r.tmax as f64,
    };
    let mut h64 = Hit1::miss(r64.tmax);
    sphere::intersect1(&r64, s, 0, formula, &mut h64);
    let p = RayPacket8::from_rays(&[r; LANES], 0xFF);
    let mut h8 = Hit8::miss(p.tmax);
    sphere::intersect8(&p, s, 0, formula, &mut h8);
    for lane in 0..LANES {
        assert_eq!(h8.lane(lane), h1, "{formula:?}: lane {lane} of intersect8");
    }
    assert_eq!(
        h64.prim, h1.prim,
        "{formula:?}: f64 and f32 disagree on hitting"
    );
    assert_eq!(h64.t as f32, h1.t, "{formula:?}: f64 and f32 disagree on t");
    let occ = sphere::occluded1(&r, s, 0, formula);
    assert_eq!(occ, h1.is_hit(), "{formula:?}: occluded1 vs intersect1");
    assert_eq!(
        simd::mask_bits(sphere::occluded8(&p, s, 0, formula)),
        if occ { 0xFF } else { 0 }
    );
    h1.is_hit().then_some(h1.t)
}

#[test]
fn ray_along_z_hits_unit_sphere_at_t_4() {
    // |(0, 0, -5 + t)| = 1  =>  t = 4 (and 6).
    let s = unit_sphere();
    for formula in FORMULAS {
        let t = sphere_hit(
            &s,
            ray([0.0, 0.0, -5.0], [0.0, 0.0, 1.0], f32::INFINITY),
            formula,
        );
        assert_eq!(t, Some(4.0), "{formula:?}");
    }
}

#[test]
fn unnormalized_direction_hits_offset_sphere_at_exact_t() {
    // Sphere at (1, 2, 3), r = 2; from (1, 2, -7) along (0, 0, 2): z = -7 + 2t = 1  =>  t = 4.
    let mut s = Spheres::default();
    s.push([1.0, 2.0, 3.0], 2.0, 0);
    for formula in FORMULAS {
        let t = sphere_hit(
            &s,
            ray([1.0, 2.0, -7.0], [0.0, 0.0, 2.0], f32::INFINITY),
            formula,
        );
        assert_eq!(t, Some(4.0), "{formula:?}");
    }
}

#[test]
fn ray_starting_inside_hits_far_side() {
    let s = unit_sphere();
    for formula in FORMULAS {
        // From the centre: the near root is -1, the far one +1.
        let t = sphere_hit(
            &s,
            ray([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], f32::INFINITY),
            formula,
        );
        assert_eq!(t, Some(1.0), "{formula:?}: from the centre");
        // From z = 0.5 along +z the far side is at 0.5; along -z at 1.5.
        let t = sphere_hit(
            &s,
            ray([0.0, 0.0, 0.5], [0.0, 0.0, 1.0], f32::INFINITY),
            formula,
        );
        assert_eq!(t, Some(0.5), "{formula:?}: from z = 0.5 along +z");
        let t = sphere_hit(
            &s,
            ray([0.0, 0.0, 0.5], [0.0, 0.0, -1.0], f32::INFINITY),
            formula,
        );
        assert_eq!(t, Some(1.5), "{formula:?}: from z = 0.5 along -z");
    }
}

#[test]
fn ray_pointing_away_misses() {
    let s = unit_sphere();
    for formula in FORMULAS {
        let t = sphere_hit(
            &s,
            ray([0.0, 0.0, -5.0], [0.0, 0.0, -1.0], f32::INFINITY),
            formula,
        );
        assert_eq!(t, None, "{formula:?}: sphere behind the ray");
        let t = sphere_hit(
            &s,
            ray([0.0, 2.0, -5.0], [0.0, 0.0, 1.0], f32::INFINITY),
            formula,
        );
        assert_eq!(t, None, "{formula:?}: line passes beside the sphere");
    }
}

/// Hard case: a ray that starts on, or within a few ulps of, a sphere's surface and leaves it
/// (a shadow or reflection ray at its own sphere, which the grid walk's first step skips when
/// `moves_away8` holds for every busy lane). A lane the predicate admits must get no candidate
/// (`valid` and `t > 0`) from `sphere_t8` in either formula, with or without the early exit;
/// lanes a hair inside the sphere, or exactly on it, must be left to the kernel, which may find
/// their far side. Spheres from r = 10⁻³ to the 10⁴ ground, near and far from the origin;
/// directions from straight out to a few 10⁻⁶ off the tangent plane.
#[test]
fn rays_leaving_a_sphere_from_its_surface_are_skipped_only_where_they_cannot_hit_it() {
    let mut rng = Rng::new(0x005e_ed0f_a1a7);
    let spheres: [([f32; 3], f32); 5] = [
        ([0.0, 0.0, 0.0], 1.0),
        ([3.0, -2.0, 7.0], 0.2),
        ([1000.0, 2000.0, -3000.0], 0.01),
        ([0.0, -10_000.0, 0.0], 10_000.0),
        ([0.001, 0.0, 0.0], 1.0e-3),
    ];
    let (mut admitted, mut declined_hits) = (0usize, 0usize);
    for _ in 0..PACKETS {
        let (c, r) = spheres[rng.below(spheres.len())];
        let c = Vec3A::from_array(c);
        let mut o = [Vec3A::ZERO; LANES];
        let mut d = [Vec3A::ZERO; LANES];
        for lane in 0..LANES {
            let n = rng.direction();
            // On the surface as f32 rounds it, or off it by a few ulps of the radius, or by the
            // renderer's 10⁻² offset.
            let gap = match rng.below(4) {
                0 => 0.0,
                1 => r * f32::EPSILON * rng.range(-8.0, 8.0),
                2 => r * f32::EPSILON * rng.range(8.0, 64.0),
                _ => 1.0e-2,
            };
            o[lane] = c + n * (r + gap);
            // Away from the centre: the normal's half-space, down to grazing.
            let t = rng.direction();
            let tangent = (t - n * t.dot(n)).normalize_or_zero();
            let lift = [1.0, 0.3, 1.0e-3, 1.0e-6][rng.below(4)] * rng.unit();
            d[lane] = (n * lift + tangent).normalize_or_zero();
        }
        let v = |a: &[Vec3A; LANES]| {
            Vec3x8::new(
                simd::from_array(a.map(|p| p.x)),
                simd::from_array(a.map(|p| p.y)),
                simd::from_array(a.map(|p| p.z)),
            )
        };
        let (ov, dv) = (v(&o), v(&d));
        let cv = Vec3x8::splat(c.to_array());
        let rv = simd::splat(r);
        let away = simd::mask_bits(sphere::moves_away8(ov, dv, cv, rv));
        let pre = sphere::SphereRay8::new(dv);
        for formula in FORMULAS {
            let (t8, valid8) = sphere::sphere_t8::<true>(ov, dv, &pre, cv, rv, formula);
            let (t, valid) = sphere::sphere_t8::<false>(ov, dv, &pre, cv, rv, formula);
            let cand = simd::mask_bits(simd::and(valid, simd::gt(t, simd::splat(0.0))));
            let cand8 = simd::mask_bits(simd::and(valid8, simd::gt(t8, simd::splat(0.0))));
            assert_eq!(
                cand, cand8,
                "{formula:?}: the early exit changed a candidate"
            );
            for lane in 0..LANES {
                let bit = 1 << lane;
                assert!(
                    away & bit == 0 || cand & bit == 0,
                    "{formula:?}: lane {lane} was skipped but hits: origin {:?}, dir {:?}, \
                     sphere {c:?} r {r}, t = {}",
                    o[lane],
                    d[lane],
                    simd::to_array(t)[lane]
                );
                admitted += (away & bit != 0) as usize;
                declined_hits += (away & bit == 0 && cand & bit != 0) as usize;
            }
        }
    }
    // Not vacuous: most lanes are admitted, and some declined ones (inside by an ulp, or on
    // the surface) do hit the sphere, which a looser predicate would have skipped.
    assert!(admitted > PACKETS * LANES, "admitted {admitted}");
    assert!(declined_hits > 0, "no declined lane hit its sphere");
}

#[test]
fn hit_beyond_tmax_is_not_reported() {
    let s = unit_sphere();
    for formula in FORMULAS {
        assert_eq!(
            sphere_hit(&s, ray([0.0, 0.0, -5.0], [0.0, 0.0, 1.0], 4.0), formula),
            None
        );
        assert_eq!(
            sphere_hit(&s, ray([0.0, 0.0, -5.0], [0.0, 0.0, 1.0], 4.5), formula),
            Some(4.0)
        );
    }
}

#[test]
fn plane_hit_distance_is_exact() {
    // The plane y = -1 (N = (0, 1, 0), D = 1); from y = 3 straight down: t = 4; along (0, -2, 0):
    // t = 2; parallel or pointing away: no hit.
    let mut pl = Planes::default();
    pl.push([0.0, 1.0, 0.0], 1.0, 0);
    let cases = [
        (
            ray([5.0, 3.0, -2.0], [0.0, -1.0, 0.0], f32::INFINITY),
            Some(4.0),
        ),
        (
            ray([5.0, 3.0, -2.0], [0.0, -2.0, 0.0], f32::INFINITY),
            Some(2.0),
        ),
        (
            ray([0.0, -3.0, 0.0], [0.0, 1.0, 0.0], f32::INFINITY),
            Some(2.0),
        ),
        (
            ray([0.0, 3.0, 0.0], [0.6, -0.8, 0.0], f32::INFINITY),
            Some(5.0),
        ),
        (ray([0.0, 3.0, 0.0], [1.0, 0.0, 0.0], f32::INFINITY), None),
        (ray([0.0, 3.0, 0.0], [1.0, -0.0, 0.0], f32::INFINITY), None),
        (ray([0.0, 3.0, 0.0], [0.0, 1.0, 0.0], f32::INFINITY), None),
        (ray([0.0, 3.0, 0.0], [0.0, -1.0, 0.0], 3.5), None),
        (ray([0.0, -1.0, 0.0], [0.0, -1.0, 0.0], f32::INFINITY), None),
    ];
    for (r, want) in cases {
        let mut h1 = Hit1::miss(r.tmax);
        plane::intersect1(&r, &pl, 0, &mut h1);
        assert_eq!(
            h1.is_hit().then_some(h1.t),
            want,
            "intersect1: {}",
            fmt_ray(&r)
        );
        if want.is_some() {
            assert_eq!(h1.prim, prim_id::PLANE);
        }
        assert_eq!(
            plane::occluded1(&r, &pl, 0),
            want.is_some(),
            "occluded1: {}",
            fmt_ray(&r)
        );
        let p = RayPacket8::from_rays(&[r; LANES], 0xFF);
        let mut h8 = Hit8::miss(p.tmax);
        plane::intersect8(&p, &pl, 0, &mut h8);
        for lane in 0..LANES {
            assert_eq!(h8.lane(lane), h1, "intersect8 lane {lane}: {}", fmt_ray(&r));
        }
        let occ = simd::mask_bits(plane::occluded8(&p, &pl, 0));
        assert_eq!(occ, if want.is_some() { 0xFF } else { 0 });
    }
}

#[test]
fn slab_with_zero_direction_components_has_exact_entry() {
    let bx = Aabb {
        min: [-1.0; 3],
        max: [1.0; 3],
    };
    // Along +x from x = -5: enters at 4; the ±0 components give huge finite reciprocals, no NaN.
    let cases = [
        ([-5.0, 0.0, 0.0], [1.0, 0.0, -0.0], Some(4.0)),
        ([-5.0, 1.0, -1.0], [1.0, -0.0, 0.0], Some(4.0)), // grazing an edge still enters
        ([-5.0, 2.0, 0.0], [1.0, 0.0, 0.0], None),        // beside the box
        ([0.0, 0.0, 0.0], [0.0, -0.0, 0.0], Some(0.0)),   // inside, zero direction
        ([5.0, 0.0, 0.0], [1.0, 0.0, 0.0], None),         // box behind
    ];
    for (o, d, want) in cases {
        let (o, d) = (Vec3A::from_array(o), Vec3A::from_array(d));
        let r1 = SlabRay1::<f32>::new(o, d);
        assert_eq!(
            slab1(&r1, &bx, f32::INFINITY),
            want,
            "slab1 o = {o:?}, d = {d:?}"
        );
        let r8 = SlabRay8::new(
            Vec3x8::splat(o.to_array()),
            Vec3x8::splat(d.to_array()),
            &KernelConfig::default(),
        );
        let (t8, m8) = slab8(&r8, &bx, simd::splat(f32::INFINITY));
        assert_eq!(simd::mask_bits(m8), if want.is_some() { 0xFF } else { 0 });
        if let Some(t) = want {
            assert_eq!(simd::to_array(t8), [t; LANES], "slab8 o = {o:?}, d = {d:?}");
        }
    }
}

#[test]
fn scaled_offset_moves_by_the_error_bound_of_the_larger_scale() {
    // The push is OFFSET_ERROR_ULPS · ε · max(|P|∞, scale) along n, computed independently here.
    let n = Vec3A::new(0.0, 1.0, 0.0);
    for (p, scale, magnitude) in [
        (Vec3A::new(1000.0, -1000.0, 0.01), 0.5, 1000.0f64),
        // A point near the origin on a huge sphere: the sphere's scale wins.
        (Vec3A::new(0.25, 0.0, -0.5), 1.0e4, 1.0e4),
    ] {
        let got = offset1::<f32>(p, n, scale, OffsetMode::Scaled);
        let want = p.y as f64 + OFFSET_ERROR_ULPS as f64 * f32::EPSILON as f64 * magnitude;
        assert!(
            ((got.y as f64) - want).abs() <= (want.abs() * 1e-6).max(1e-12),
            "offset of {p:?} at scale {scale}: got y = {}, want {want}",
            got.y
        );
        assert_eq!((got.x, got.z), (p.x, p.z), "moves only along n");
        let got8 = offset8(
            Vec3x8::splat(p.to_array()),
            Vec3x8::splat(n.to_array()),
            simd::splat(scale),
            OffsetMode::Scaled,
        );
        for lane in 0..LANES {
            assert_eq!(
                got8.lane(lane).map(f32::to_bits),
                got.to_array().map(f32::to_bits)
            );
        }
    }
}
