//! The Whitted model of DESIGN.md, checked by value: each scene is built so that the radiance of a
//! pixel can be written down by hand, and every renderer (f64 and f32 reference, packet) must
//! produce it. Also: the ray-count bookkeeping, f32/f64 agreement, and determinism.

use wavetrace::render::{self, Framebuffer, Mode, Stats};

use crate::common::{accel, scene_from, shipped_scene};

const ALL_MODES: [Mode; 3] = [Mode::Reference64, Mode::Reference, Mode::Packet];

/// Relative tolerance on a pixel computed by hand in f64. The scenes below use integer
/// coordinates and dyadic colours, and the centre pixel of an odd-sized image has its ray on the
/// axis (up to one rounding of `(w/2)·(2/w)`), so what is left is the f32 rounding of sqrt,
/// division and the colour products, and the final rounding of f64 to the f32 framebuffer.
/// Measured: at most 6.7e-8 (about one f32 ulp) in every mode; 3e-7 is 2.5 ulps.
const ANALYTIC_REL_TOL: f64 = 3e-7;

/// The same for a pixel seen through one mirror bounce. The reflected ray starts from the offset
/// origin (`geometry::offset`, 4·ε·scale off the mirror), which is not a round number, so the
/// f32 hit distance over the 14-unit chord rounds by up to ulp(14) ≈ 1e-6; relative to the
/// light distance d = 3 that is 3e-7 in d, doubled by 1/d². Measured 1.05e-6 (f32 reference and
/// packet, identical); 2e-6 is the bound.
const ANALYTIC_REL_TOL_REFLECTED: f64 = 2e-6;

fn render_mode(scene_text: &str, mode: Mode) -> (Framebuffer, Stats) {
    render::render(&accel(scene_from(scene_text)), mode, &|| {})
}

fn centre(fb: &Framebuffer) -> [f32; 3] {
    assert!(fb.width % 2 == 1 && fb.height % 2 == 1, "need an odd size");
    fb.get(fb.width / 2, fb.height / 2)
}

fn assert_close(mode: Mode, what: &str, got: [f32; 3], want: [f64; 3]) {
    assert_close_tol(mode, what, got, want, ANALYTIC_REL_TOL)
}

fn assert_close_tol(mode: Mode, what: &str, got: [f32; 3], want: [f64; 3], tol: f64) {
    for c in 0..3 {
        let err = (got[c] as f64 - want[c]).abs();
        assert!(
            err <= tol * want[c].abs().max(1e-30),
            "{what} ({}): channel {c} is {} but the model gives {} (got {got:?}, want {want:?})",
            mode.name(),
            got[c],
            want[c]
        );
    }
}

/// A camera at the origin looking down +z, `w`×`h` pixels.
fn camera(w: u32, h: u32, vfov: f64) -> String {
    format!(
        "[camera]\nposition = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, 1.0]\nup = [0.0, 1.0, 0.0]\n\
         vfov = {vfov}\nwidth = {w}\nheight = {h}\n"
    )
}

fn material(kind: &str, color: [f64; 3]) -> String {
    format!("[[materials]]\nkind = \"{kind}\"\ncolor = {color:?}\n")
}

fn light(position: [f64; 3], color: [f64; 3], intensity: f64) -> String {
    format!("[[lights]]\nposition = {position:?}\ncolor = {color:?}\nintensity = {intensity}\n")
}

fn sphere(center: [f64; 3], radius: f64, material: u32) -> String {
    format!("[[spheres]]\ncenter = {center:?}\nradius = {radius}\nmaterial = {material}\n")
}

fn plane(normal: [f64; 3], offset: f64, material: u32) -> String {
    format!("[[planes]]\nnormal = {normal:?}\noffset = {offset}\nmaterial = {material}\n")
}

fn render_settings(max_depth: u32, background: [f64; 3]) -> String {
    format!("[render]\nmax_depth = {max_depth}\nbackground = {background:?}\n")
}

/// c · E · (N·L) / d², evaluated in f64 from the scene's (exactly representable) inputs.
fn lambert(albedo: [f64; 3], e: [f64; 3], n_dot_l: f64, d2: f64) -> [f64; 3] {
    [0, 1, 2].map(|c| albedo[c] * (e[c] * n_dot_l / d2))
}

const ALBEDO: [f64; 3] = [0.75, 0.5, 0.25];
const LIGHT_COLOR: [f64; 3] = [1.0, 0.5, 0.25];

/// A diffuse sphere of radius 2 at z = 10: the centre ray hits (0, 0, 8) with N = (0, 0, −1).
fn diffuse_sphere_scene(light_pos: [f64; 3], intensity: f64) -> String {
    camera(9, 9, 30.0)
        + &material("diffuse", ALBEDO)
        + &light(light_pos, LIGHT_COLOR, intensity)
        + &sphere([0.0, 0.0, 10.0], 2.0, 0)
}

#[test]
fn diffuse_sphere_lit_head_on_gives_albedo_e_over_d2() {
    // Light on the axis between camera and sphere: L = (0, 0, −1), N·L = 1, d = 4.
    let text = diffuse_sphere_scene([0.0, 0.0, 4.0], 64.0);
    let e = LIGHT_COLOR.map(|c| c * 64.0);
    let want = lambert(ALBEDO, e, 1.0, 16.0);
    for mode in ALL_MODES {
        let (fb, stats) = render_mode(&text, mode);
        assert_close(mode, "head-on light", centre(&fb), want);
        assert_eq!(stats.primary_rays(), 81, "{}", mode.name());
    }
}

#[test]
fn diffuse_sphere_lit_from_beside_camera_scales_by_n_dot_l() {
    // Light at (0, 3, 4): L = (0, 3, −4)/5, N·L = 4/5, d² = 25.
    let text = diffuse_sphere_scene([0.0, 3.0, 4.0], 100.0);
    let e = LIGHT_COLOR.map(|c| c * 100.0);
    let want = lambert(ALBEDO, e, 0.8, 25.0);
    for mode in ALL_MODES {
        let (fb, _) = render_mode(&text, mode);
        assert_close(mode, "oblique light", centre(&fb), want);
    }
}

/// A diffuse plane at z = 10 filling the whole view, one light at `light_pos`.
fn wall_scene(light_pos: [f64; 3]) -> String {
    camera(9, 7, 60.0)
        + &material("diffuse", ALBEDO)
        + &light(light_pos, [1.0; 3], 50.0)
        + &plane([0.0, 0.0, -1.0], 10.0, 0)
}

#[test]
fn light_behind_surface_contributes_nothing_and_casts_no_shadow_ray() {
    // The plane's normal is flipped to face the camera (−z); a light at z = 20 is behind it.
    let (w, h) = (9u64, 7u64);
    for mode in ALL_MODES {
        let (fb, stats) = render_mode(&wall_scene([0.0, 0.0, 20.0]), mode);
        assert!(
            fb.pixels.iter().all(|p| *p == [0.0; 3]),
            "{}: a light behind the wall lit it",
            mode.name()
        );
        assert_eq!(stats.primary_rays(), w * h, "{}", mode.name());
        assert_eq!(stats.total_shadow_rays(), 0, "{}", mode.name());

        // The control: the same light in front of the wall casts one shadow ray per pixel.
        let (fb, stats) = render_mode(&wall_scene([0.0, 0.0, 5.0]), mode);
        assert!(fb.pixels.iter().all(|p| p[0] > 0.0), "{}", mode.name());
        assert_eq!(stats.total_shadow_rays(), w * h, "{}", mode.name());
    }
}

#[test]
fn occluder_between_light_and_point_gives_zero_and_counts_shadow_ray() {
    // A 1×1 image: its one ray is exactly the axis, so the counts are exact. The shadow ray from
    // (0, 0, 8) to the light at (0, 6, 2) passes through (0, 3, 5), the occluder's centre; the
    // occluder (radius 0.5 at y = 3) is off the camera's axis.
    let base = camera(1, 1, 30.0)
        + &material("diffuse", ALBEDO)
        + &light([0.0, 6.0, 2.0], LIGHT_COLOR, 72.0)
        + &sphere([0.0, 0.0, 10.0], 2.0, 0);
    let occluded = base.clone() + &sphere([0.0, 3.0, 5.0], 0.5, 0);
    // Unoccluded: L = (0, 6, −6)/√72, N·L = 6/√72, d² = 72.
    let want = lambert(
        ALBEDO,
        LIGHT_COLOR.map(|c| c * 72.0),
        6.0 / 72f64.sqrt(),
        72.0,
    );
    for mode in ALL_MODES {
        let (fb, stats) = render_mode(&base, mode);
        assert_close(mode, "unoccluded control", fb.get(0, 0), want);
        assert_eq!(stats.shadow_rays[0], 1, "{}", mode.name());

        let (fb, stats) = render_mode(&occluded, mode);
        assert_eq!(
            fb.get(0, 0),
            [0.0; 3],
            "{}: occluder let light through",
            mode.name()
        );
        assert_eq!(stats.rays[0], 1, "{}", mode.name());
        assert_eq!(
            stats.shadow_rays[0],
            1,
            "{}: shadow ray not counted",
            mode.name()
        );
        assert_eq!(stats.total_shadow_rays(), 1, "{}", mode.name());
    }
}

#[test]
fn mirror_facing_red_sphere_shows_red_times_mirror_colour() {
    // A mirror plane at z = 10 facing the camera; the centre ray reflects straight back along −z,
    // through the pinhole (which is no occluder), to a red sphere of radius 2 at z = −6. It hits
    // (0, 0, −4) with N = (0, 0, 1); the light at (0, 0, −1) is 3 away, head-on.
    let mirror = [0.5, 0.75, 1.0];
    let red = [1.0, 0.25, 0.125];
    let text = camera(9, 9, 30.0)
        + &render_settings(3, [0.0; 3])
        + &material("mirror", mirror)
        + &material("diffuse", red)
        + &light([0.0, 0.0, -1.0], [1.0; 3], 36.0)
        + &plane([0.0, 0.0, 1.0], -10.0, 0)
        + &sphere([0.0, 0.0, -6.0], 2.0, 1);
    let lit = lambert(red, [36.0; 3], 1.0, 9.0);
    let want = [0, 1, 2].map(|c| mirror[c] * lit[c]);
    for mode in ALL_MODES {
        let (fb, stats) = render_mode(&text, mode);
        assert_close_tol(
            mode,
            "mirror → red sphere",
            centre(&fb),
            want,
            ANALYTIC_REL_TOL_REFLECTED,
        );
        // Every primary ray hits the mirror; a mirror casts no shadow rays.
        assert_eq!(stats.rays[0], 81, "{}", mode.name());
        assert_eq!(stats.rays[1], 81, "{}", mode.name());
        assert_eq!(stats.shadow_rays[0], 0, "{}", mode.name());
    }
}

#[test]
fn facing_mirrors_stop_at_max_depth() {
    // Mirror planes at z = ±5 with the camera between them looking along +z: every primary ray
    // has dz > 0, so every path bounces between them forever. With max_depth D each pixel traces
    // D reflection rays and the ray at depth D returns black. The background is not black, so a
    // path that escaped would show.
    let (w, h) = (33u32, 17u32); // not a multiple of the packet or tile size: tails are masked
    let pixels = (w * h) as u64;
    for d in [0u32, 1, 5, 16] {
        let text = camera(w, h, 60.0)
            + &render_settings(d, [0.25, 0.5, 0.75])
            + &material("mirror", [0.9, 0.9, 0.9])
            + &plane([0.0, 0.0, 1.0], -5.0, 0)
            + &plane([0.0, 0.0, 1.0], 5.0, 0);
        for mode in ALL_MODES {
            let (fb, stats) = render_mode(&text, mode);
            let name = format!("{} at max_depth {d}", mode.name());
            assert!(
                fb.pixels.iter().all(|p| *p == [0.0; 3]),
                "{name}: not black"
            );
            for k in 0..=d as usize {
                assert_eq!(stats.rays[k], pixels, "{name}: rays[{k}]");
            }
            assert_eq!(stats.rays[d as usize + 1], 0, "{name}: rays[{}]", d + 1);
            assert_eq!(stats.deepest_wave(), d as usize, "{name}");
            assert_eq!(stats.total_shadow_rays(), 0, "{name}");
        }
    }
}

#[test]
fn miss_gives_background() {
    // One lit sphere off to the right; the centre ray misses everything.
    let bg = [0.25, 0.5, 0.75];
    let text = camera(9, 9, 60.0)
        + &render_settings(5, bg)
        + &material("diffuse", ALBEDO)
        + &light([0.0, 0.0, 0.0], [1.0; 3], 10.0)
        + &sphere([4.0, 0.0, 10.0], 2.0, 0);
    let bg32 = bg.map(|c| c as f32);
    for mode in ALL_MODES {
        let (fb, _) = render_mode(&text, mode);
        assert_eq!(centre(&fb), bg32, "{}", mode.name());
        // The sphere is in view, so not every pixel is the background.
        assert!(fb.pixels.iter().any(|p| *p != bg32), "{}", mode.name());
    }
}

/// Max abs difference of the f32 and f64 reference renders of whitted.toml at 160×90. Measured:
/// 2.28e-4, at a floor point seen in the rim of the chrome sphere (pixel (20, 55), value 0.933).
/// The f32 paths are not wrong there: near a silhouette the ray/sphere problem is ill-conditioned
/// (the root's error grows like ε/√disc), and a grazing reflection carries that to a far-away
/// floor point; a secondary ray can also flip hit/miss near a rim (seen at 640×360: 1.2e-2, one
/// chrome bounce more in f32). So the max grows with resolution, and is bounded ~9× above the
/// measured value at this size.
const F32_F64_MAX_ABS_TOL: f32 = 2e-3;
/// Mean abs difference over all channels. Measured: 1.75e-7, i.e. f32 rounding; bound ~11× above.
const F32_F64_MEAN_ABS_TOL: f64 = 2e-6;
/// "Agrees to f32 precision": about 10 ulps of 1.0, the brightest values in the scene.
const F32_PRECISION: f32 = 1e-5;
/// The share of channels allowed beyond `F32_PRECISION` (the ill-conditioned rims). Measured:
/// 75 of 43,200 channels (0.17%).
const F32_F64_IMPRECISE_SHARE: f64 = 0.005;

/// Max abs, mean abs, and the share of channels that differ by more than `F32_PRECISION`.
fn diff(a: &Framebuffer, b: &Framebuffer) -> (f32, f64, f64) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut max = 0f32;
    let mut sum = 0f64;
    let mut imprecise = 0usize;
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..3 {
            let d = (p[c] - q[c]).abs();
            assert!(d.is_finite(), "non-finite pixel: {p:?} vs {q:?}");
            max = max.max(d);
            sum += d as f64;
            imprecise += (d > F32_PRECISION) as usize;
        }
    }
    let n = (a.pixels.len() * 3) as f64;
    (max, sum / n, imprecise as f64 / n)
}

#[test]
fn f32_and_f64_references_agree_on_whitted() {
    let a = accel(shipped_scene("whitted.toml", 160, 90));
    let (f32_fb, _) = render::render(&a, Mode::Reference, &|| {});
    let (f64_fb, _) = render::render(&a, Mode::Reference64, &|| {});
    let (packet_fb, _) = render::render(&a, Mode::Packet, &|| {});
    for (name, fb) in [("reference", &f32_fb), ("packet", &packet_fb)] {
        let (max, mean, share) = diff(fb, &f64_fb);
        eprintln!(
            "whitted 160x90: {name} vs f64: max abs {max:e}, mean abs {mean:e}, {share:e} of channels beyond {F32_PRECISION:e}"
        );
        assert!(max <= F32_F64_MAX_ABS_TOL, "{name}: max abs {max:e}");
        assert!(mean <= F32_F64_MEAN_ABS_TOL, "{name}: mean abs {mean:e}");
        assert!(
            share <= F32_F64_IMPRECISE_SHARE,
            "{name}: {share:e} of channels beyond {F32_PRECISION:e}"
        );
    }
}

const SHIPPED: [&str; 4] = [
    "whitted.toml",
    "hundred_spheres.toml",
    "examples/particles.toml",
    "million_spheres.toml",
];

#[test]
fn ray_counts_per_class_match_between_reference_and_packet() {
    for name in SHIPPED {
        let a = accel(shipped_scene(name, 64, 36));
        let (_, r) = render::render(&a, Mode::Reference, &|| {});
        let (_, p) = render::render(&a, Mode::Packet, &|| {});
        assert_eq!(r.primary_rays(), 64 * 36, "{name}");
        assert_eq!(r.rays, p.rays, "{name}: rays per bounce");
        assert_eq!(
            r.shadow_rays, p.shadow_rays,
            "{name}: shadow rays per bounce"
        );
    }
}

#[test]
fn packet_matches_f32_reference_bit_for_bit_on_shipped_scenes() {
    // DESIGN rule 1: same formulas in the same order, no implicit FMA difference; measured
    // bit-identical on every shipped scene.
    for name in SHIPPED {
        let a = accel(shipped_scene(name, 64, 36));
        let (r, _) = render::render(&a, Mode::Reference, &|| {});
        let (p, _) = render::render(&a, Mode::Packet, &|| {});
        let differ = r
            .pixels
            .iter()
            .zip(&p.pixels)
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differ, 0, "{name}: {differ} pixels differ");
    }
}

#[test]
fn packet_render_is_deterministic_across_threads_and_runs() {
    for name in ["whitted.toml", "hundred_spheres.toml"] {
        let a = accel(shipped_scene(name, 96, 54));
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| render::render(&a, Mode::Packet, &|| {}))
        };
        let (fb1, s1) = run(1);
        let bits = |fb: &Framebuffer| -> Vec<[u32; 3]> {
            fb.pixels.iter().map(|p| p.map(f32::to_bits)).collect()
        };
        for threads in [1, 2, 7] {
            for attempt in 0..2 {
                let (fb, s) = run(threads);
                assert!(
                    bits(&fb) == bits(&fb1),
                    "{name}: image differs with {threads} threads (run {attempt})"
                );
                assert_eq!(s, s1, "{name}: stats differ with {threads} threads");
            }
        }
    }
}
