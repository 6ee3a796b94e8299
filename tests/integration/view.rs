//! The viewer without a window: input events → camera, the adaptive-resolution rule, the frame
//! and its screenshot (a still frame is `render` bit for bit), the overlay, `bench --orbit`; and
//! one run of the real window under Xvfb.

use std::path::Path;
use std::process::{Command, Output};

use glam::DVec3;
use wavetrace::render::{self, Mode};
use wavetrace::scene::{ApproxMath, Camera, OffsetMode};
use wavetrace::view::adaptive::{self, FRAME_BUDGET_MS, MAX_DIVISOR};
use wavetrace::view::camera::{self, Button, CameraController, FlyKey};
use wavetrace::view::frame::{Knobs, Request, SrgbLut, render_frame};
use wavetrace::view::orbit;
use wavetrace::view::overlay::Overlay;

use crate::common::{TempDir, accel, scene_from, scenes_dir, shipped_scene};

fn v(a: [f32; 3]) -> DVec3 {
    DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64)
}

fn offset(c: &Camera) -> DVec3 {
    v(c.position) - v(c.look_at)
}

fn forward(c: &Camera) -> DVec3 {
    -offset(c).normalize()
}

fn home() -> Camera {
    shipped_scene("whitted.toml", 64, 36).camera
}

/// f32 positions round to ~1e-7 relative; the controller's f64 math adds nothing visible.
const CAMERA_TOL: f64 = 1e-5;

fn drag(c: &mut CameraController, button: Button, from: (f64, f64), to: (f64, f64)) {
    c.on_pointer(from.0, from.1, 36);
    c.on_button(button, true);
    c.on_pointer(to.0, to.1, 36);
    c.on_button(button, false);
}

#[test]
fn left_drag_orbits_around_the_look_at_point() {
    let h = home();
    let mut c = CameraController::new(h);
    drag(&mut c, Button::Left, (100.0, 100.0), (160.0, 100.0));
    let cam = c.camera();
    assert_eq!(cam.look_at, h.look_at, "orbit keeps the look-at point");
    let (a, b) = (offset(&h), offset(&cam));
    assert!((a.length() - b.length()).abs() < CAMERA_TOL * a.length());
    // A horizontal drag turns about the up axis (y) only: height kept, angle = pixels · rate.
    assert!((a.y - b.y).abs() < CAMERA_TOL * a.length());
    let turned = (a.x * b.z - a.z * b.x).atan2(a.x * b.x + a.z * b.z);
    let want = 60.0 * camera::ORBIT_RADIANS_PER_PIXEL;
    assert!(
        (turned.abs() - want).abs() < 1e-4,
        "turned {turned}, want ±{want}"
    );
    assert!(c.generation() > 0);
}

#[test]
fn vertical_orbit_stops_short_of_the_pole() {
    let mut c = CameraController::new(home());
    // Ten thousand pixels down would pass over the top many times without the clamp.
    drag(&mut c, Button::Left, (0.0, 0.0), (0.0, 10_000.0));
    let o = offset(&c.camera()).normalize();
    let polar = o.y.clamp(-1.0, 1.0).acos();
    assert!(
        (camera::POLE_MARGIN * 0.99..0.1).contains(&polar),
        "camera at {polar} rad from the up axis"
    );
}

#[test]
fn shift_drag_and_right_drag_pan_without_turning() {
    let h = home();
    for shift in [true, false] {
        let mut c = CameraController::new(h);
        c.on_shift(shift);
        let button = if shift { Button::Left } else { Button::Right };
        drag(&mut c, button, (10.0, 10.0), (30.0, 10.0));
        let cam = c.camera();
        assert!(
            (forward(&cam) - forward(&h)).length() < CAMERA_TOL,
            "pan must not turn"
        );
        // 20 pixels right moves the look-at point left by 20 pixels' worth at its distance.
        let per_pixel =
            2.0 * (h.vfov_deg as f64 / 2.0).to_radians().tan() * offset(&h).length() / 36.0;
        let moved = v(cam.look_at) - v(h.look_at);
        let right = forward(&h).cross(v(h.up)).normalize();
        assert!(
            (moved.dot(right) + 20.0 * per_pixel).abs() < 1e-4,
            "moved {moved:?}"
        );
    }
}

#[test]
fn wheel_dollies_towards_the_look_at_point_and_never_reaches_it() {
    let h = home();
    let mut c = CameraController::new(h);
    c.on_wheel_lines(1.0);
    let ratio = offset(&c.camera()).length() / offset(&h).length();
    assert!((ratio - (1.0 - camera::DOLLY_PER_NOTCH)).abs() < CAMERA_TOL);
    assert!((forward(&c.camera()) - forward(&h)).length() < CAMERA_TOL);
    c.on_wheel_pixels(1e6);
    let ratio = offset(&c.camera()).length() / offset(&h).length();
    assert!(
        ratio >= camera::MIN_DISTANCE_FRACTION * 0.99,
        "ratio {ratio}"
    );
    c.on_wheel_lines(-2.0);
    assert!(offset(&c.camera()).length() > ratio * offset(&h).length());
}

#[test]
fn fly_keys_move_camera_and_look_at_together_while_held() {
    let h = home();
    let mut c = CameraController::new(h);
    c.on_fly_key(FlyKey::Forward, true);
    assert!(c.is_interacting());
    c.advance(0.5);
    let cam = c.camera();
    let moved = v(cam.position) - v(h.position);
    let want = offset(&h).length() * camera::FLY_DISTANCES_PER_SECOND * 0.5;
    assert!(
        (moved - forward(&h) * want).length() < 1e-4,
        "moved {moved:?}"
    );
    assert!(((v(cam.look_at) - v(h.look_at)) - moved).length() < 1e-4);
    c.on_fly_key(FlyKey::Forward, false);
    c.on_fly_key(FlyKey::Up, true);
    c.advance(0.1);
    assert!(c.camera().position[1] > cam.position[1], "E rises");
    c.on_fly_key(FlyKey::Up, false);
    let before = c.camera();
    c.advance(1.0);
    assert_eq!(c.camera(), before, "released keys do not move");
    // A key held when the window loses focus never sees its release: losing focus ends it.
    c.on_fly_key(FlyKey::Left, true);
    c.on_button(Button::Left, true);
    c.on_focus_lost();
    assert!(!c.is_interacting());
    c.advance(1.0);
    assert_eq!(c.camera(), before);
}

#[test]
fn reset_restores_the_scene_camera_bit_for_bit() {
    let h = home();
    let mut c = CameraController::new(h);
    drag(&mut c, Button::Left, (0.0, 0.0), (33.0, -17.0));
    c.on_wheel_lines(3.0);
    assert_ne!(c.camera(), h);
    c.reset();
    assert_eq!(c.camera(), h);
}

#[test]
fn camera_toml_pastes_back_into_a_scene_bit_for_bit() {
    let mut c = CameraController::new(home());
    drag(&mut c, Button::Left, (0.0, 0.0), (41.0, 13.0));
    let text = format!(
        "{}\n[[materials]]\nkind = \"diffuse\"\ncolor = [1, 1, 1]\n",
        c.toml()
    );
    assert_eq!(scene_from(&text).camera, c.camera());
}

#[test]
fn adaptive_scale_follows_the_rule() {
    // Still: full resolution, whatever the last frame cost.
    assert_eq!(adaptive::next_divisor(false, 4, 500.0), 1);
    // Moving and within budget at full size: stays full.
    assert_eq!(adaptive::next_divisor(true, 1, FRAME_BUDGET_MS), 1);
    // Twice the budget: area must halve, so ⌈√2⌉ = 2.
    assert_eq!(adaptive::next_divisor(true, 1, 2.0 * FRAME_BUDGET_MS), 2);
    // 200 ms at 1/2: d' = ⌈2·√(200/33)⌉ = 5.
    assert_eq!(adaptive::next_divisor(true, 2, 200.0), 5);
    // Fast at 1/4 (5 ms): back up to ⌈4·√(5/33)⌉ = 2.
    assert_eq!(adaptive::next_divisor(true, 4, 5.0), 2);
    assert_eq!(adaptive::next_divisor(true, 1, 1e6), MAX_DIVISOR);
    assert_eq!(adaptive::next_divisor(true, 3, f64::NAN), 1);
    assert_eq!(adaptive::scaled_size(1280, 720, 3), (427, 240));
    assert_eq!(adaptive::scaled_size(5, 3, 8), (1, 1));
}

fn request(camera: Camera, knobs: Knobs, divisor: u32, heat: bool) -> Request {
    Request {
        camera,
        knobs,
        divisor,
        heat,
        generation: 0,
    }
}

fn knobs_of(s: &wavetrace::scene::Scene) -> Knobs {
    Knobs {
        mode: Mode::Packet,
        settings: s.settings,
    }
}

#[test]
fn still_frame_and_its_screenshot_equal_render_bit_for_bit() {
    let scene = shipped_scene("whitted.toml", 96, 54);
    let knobs = knobs_of(&scene);
    let want = render::render(&accel(scene.clone()), Mode::Packet, &|| {}).0;
    let mut a = accel(scene.clone());
    // A moved and reset camera first, so the frame really is re-rendered from the request.
    let mut moved = scene.camera;
    moved.position[0] += 1.0;
    let lut = SrgbLut::new();
    let _ = render_frame(&mut a, &request(moved, knobs, 2, false), &lut);
    let frame = render_frame(&mut a, &request(scene.camera, knobs, 1, false), &lut);
    assert!(frame.is_full());
    assert_eq!(frame.fb, want);
    let dir = TempDir::new("view-still");
    frame.write_screenshot(&dir.path("shot.png")).unwrap();
    wavetrace::output::image::write_framebuffer(&dir.path("still.png"), &want).unwrap();
    assert_eq!(
        std::fs::read(dir.path("shot.png")).unwrap(),
        std::fs::read(dir.path("still.png")).unwrap()
    );
    assert_eq!(
        dir.entries(),
        ["shot.png", "still.png"],
        "no temporary left"
    );
}

#[test]
fn reduced_frame_is_the_scene_rendered_at_the_smaller_size() {
    let scene = shipped_scene("whitted.toml", 96, 54);
    let mut small = scene.clone();
    (small.camera.width, small.camera.height) = (32, 18);
    let want = render::render(&accel(small), Mode::Packet, &|| {}).0;
    let mut a = accel(scene.clone());
    let frame = render_frame(
        &mut a,
        &request(scene.camera, knobs_of(&scene), 3, false),
        &SrgbLut::new(),
    );
    assert!(!frame.is_full());
    assert_eq!(frame.fb, want);
    assert_eq!(frame.pixels.len(), 32 * 18);
}

#[test]
fn knobs_reach_the_renderer() {
    let scene = shipped_scene("whitted.toml", 48, 27);
    let mut knobs = knobs_of(&scene);
    knobs.change_depth(-100);
    assert_eq!(knobs.settings.max_depth, 0);
    knobs.toggle_mode();
    assert_eq!(knobs.mode, Mode::Reference);
    knobs.toggle_offset();
    assert!(matches!(knobs.settings.offset, OffsetMode::Epsilon(_)));
    knobs.cycle_approx_math();
    assert_eq!(knobs.settings.approx_math, ApproxMath::Estimate);
    let mut want_scene = scene.clone();
    want_scene.settings = knobs.settings;
    let want = render::render(&accel(want_scene), Mode::Reference, &|| {});
    let mut a = accel(scene.clone());
    let frame = render_frame(
        &mut a,
        &request(scene.camera, knobs, 1, false),
        &SrgbLut::new(),
    );
    assert_eq!(frame.fb, want.0);
    assert_eq!(frame.stats.total_rays(), want.1.total_rays());
    assert_eq!(
        frame.stats.reflection_rays(),
        0,
        "depth 0 casts no reflection"
    );
    knobs.change_depth(1000);
    assert_eq!(
        knobs.settings.max_depth as usize,
        render::stats::MAX_WAVES - 1
    );
}

#[test]
fn heat_frame_is_the_compare_heatmap() {
    let mut scene = shipped_scene("whitted.toml", 48, 27);
    // Approximate math makes packet and reference differ, so the map is not all black.
    scene.settings.approx_math = ApproxMath::Estimate;
    let a0 = accel(scene.clone());
    let p = render::render(&a0, Mode::Packet, &|| {}).0;
    let r = render::render(&a0, Mode::Reference, &|| {}).0;
    let want = wavetrace::output::metrics::heatmap(&p, &r);
    assert!(want.iter().any(|&b| b > 0));
    let mut a = accel(scene.clone());
    let frame = render_frame(
        &mut a,
        &request(scene.camera, knobs_of(&scene), 4, true),
        &SrgbLut::new(),
    );
    assert!(frame.is_full(), "the heat map is always full resolution");
    assert_eq!(frame.heat.as_deref(), Some(&want[..]));
    let dir = TempDir::new("view-heat");
    frame.write_screenshot(&dir.path("heat.png")).unwrap();
    let png = wavetrace::output::image::encode_png(48, 27, &want).unwrap();
    assert_eq!(std::fs::read(dir.path("heat.png")).unwrap(), png);
}

#[test]
fn display_table_is_within_one_code_of_the_png_encoding() {
    let lut = SrgbLut::new();
    let mut worst = 0i32;
    let mut x = 1e-9f32;
    while x < 1.5 {
        let d = lut.code(x) as i32 - wavetrace::output::image::to_srgb8(x) as i32;
        worst = worst.max(d.abs());
        x *= 1.0 + 1.0 / 4096.0;
    }
    assert!(worst <= 1, "off by {worst} codes");
    for x in [0.0, -0.0, -1.0, f32::NAN, 1.0, f32::INFINITY] {
        assert_eq!(lut.code(x), wavetrace::output::image::to_srgb8(x), "at {x}");
    }
}

#[test]
fn overlay_draws_text_inside_its_box_and_nothing_outside() {
    let (w, h) = (400usize, 200usize);
    let grey = 0x0080_8080u32;
    let mut buf = vec![grey; w * h];
    let lines = vec!["12.3 ms/frame · 81 fps".to_string(), "M packet".to_string()];
    let overlay = Overlay::new();
    overlay.draw(&mut buf, w, h, &lines);
    let (bw, bh) = overlay.box_size(&lines);
    let (bw, bh) = (bw as usize, bh as usize);
    assert!(bw < w && bh < h && bw > 50 && bh > 20, "box {bw}×{bh}");
    // Inside the box: mostly the dimmed picture, plus the light text.
    let dimmed = 0x80 * wavetrace::view::overlay::BOX_KEEP / 256;
    let (mut bright, mut dim) = (0, 0);
    for y in 0..h {
        for x in 0..w {
            let p = buf[y * w + x];
            if x >= bw || y >= bh {
                assert_eq!(p, grey, "({x}, {y}) outside the box changed");
            } else if p & 0xff > 0xc0 {
                bright += 1;
            } else if p & 0xff == dimmed {
                dim += 1;
            }
        }
    }
    assert!(
        dim > bw * bh / 2,
        "the box dims the picture: {dim} dimmed pixels"
    );
    assert!(bright > 100, "text drawn: {bright} bright pixels");
}

#[test]
fn orbit_turns_a_full_circle_around_the_look_at_point() {
    let h = home();
    assert_eq!(orbit::orbit_camera(h, 0, 8), h);
    let half = orbit::orbit_camera(h, 4, 8);
    assert_eq!(half.look_at, h.look_at);
    let (a, b) = (offset(&h), offset(&half));
    assert!(
        (a.x + b.x).abs() < 1e-4 && (a.z + b.z).abs() < 1e-4 && (a.y - b.y).abs() < 1e-4,
        "half a turn is the opposite side: {a:?} vs {b:?}"
    );
    let mut acc = accel(shipped_scene("whitted.toml", 32, 18));
    let r = orbit::orbit(&mut acc, Mode::Packet, 5, "whitted").unwrap();
    assert_eq!((r.frames, r.frame_ms_all.len()), (5, 5));
    assert!(r.frame_ms_median <= r.frame_ms_p95 && r.frame_ms_p95 <= r.frame_ms_max);
    assert!(r.mrays_per_s > 0.0);
    assert_eq!(
        acc.scene.camera,
        shipped_scene("whitted.toml", 32, 18).camera
    );
}

#[test]
fn percentile_is_nearest_rank() {
    let v: Vec<f64> = (1..=20).map(f64::from).collect();
    assert_eq!(wavetrace::report::timing::percentile(&v, 0.95), 19.0);
    assert_eq!(wavetrace::report::timing::percentile(&v, 1.0), 20.0);
    assert_eq!(wavetrace::report::timing::percentile(&[3.0], 0.95), 3.0);
    assert!(wavetrace::report::timing::percentile(&[], 0.5).is_nan());
}

fn wavetrace(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_wavetrace"));
    c.args(args);
    c
}

fn run(mut c: Command) -> Output {
    c.output().expect("the command runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn shipped(name: &str) -> String {
    scenes_dir().join(name).display().to_string()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn view_without_a_display_exits_2_and_writes_nothing() {
    let dir = TempDir::new("view-nodisplay");
    let shot = dir.path("shot.png");
    let mut c = wavetrace(&["view", &shipped("whitted.toml"), "--screenshot", s(&shot)]);
    c.env_remove("DISPLAY").env("WAYLAND_DISPLAY", "");
    let o = run(c);
    assert_eq!(o.status.code(), Some(2), "stderr: {}", text(&o.stderr));
    assert!(
        text(&o.stderr)
            .contains("no display (DISPLAY and WAYLAND_DISPLAY unset); use `wavetrace render`"),
        "stderr: {}",
        text(&o.stderr)
    );
    assert!(dir.entries().is_empty(), "left {:?}", dir.entries());
}

#[test]
fn view_and_orbit_reject_bad_frame_counts() {
    for args in [
        vec!["view", "SCENE", "--exit-after", "0"],
        vec!["bench", "SCENE", "--orbit", "0"],
        vec!["bench", "SCENE", "--orbit", "10001"],
    ] {
        let scene = shipped("whitted.toml");
        let args: Vec<&str> = args
            .iter()
            .map(|a| if *a == "SCENE" { scene.as_str() } else { a })
            .collect();
        let o = run(wavetrace(&args));
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o.stderr));
        assert!(
            text(&o.stderr).contains("must be between 1 and"),
            "{}",
            text(&o.stderr)
        );
    }
}

#[test]
fn bench_orbit_reports_median_p95_and_max_in_json() {
    let o = run(wavetrace(&[
        "bench",
        &shipped("whitted.toml"),
        "--orbit",
        "4",
        "--width",
        "48",
        "--height",
        "27",
        "--threads",
        "1",
        "--json",
    ]));
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    assert_eq!(j["frames"], 4);
    assert_eq!(j["threads"], 1);
    assert_eq!(j["width"], 48);
    let (m, p, x) = (
        j["frame_ms_median"].as_f64().unwrap(),
        j["frame_ms_p95"].as_f64().unwrap(),
        j["frame_ms_max"].as_f64().unwrap(),
    );
    assert!(0.0 < m && m <= p && p <= x, "{m} {p} {x}");
}

/// Set by `.ci/run` (to the reason) when Xvfb cannot be installed: the one test that needs a
/// display server then says why and skips.
const SKIP_XVFB: &str = "WAVETRACE_SKIP_XVFB";

/// Set by `.ci/run` once Xvfb is present: a missing `xvfb-run` then fails the test. Unset (a
/// new user's `cargo test --release` on a machine without Xvfb), the test says why and skips,
/// so that the README's test command passes on a machine with only the Rust toolchain.
const REQUIRE_XVFB: &str = "WAVETRACE_REQUIRE_XVFB";

/// The real window, under Xvfb: a scripted run exits 0, prints its summary line, and its
/// screenshot is `wavetrace render` of the same scene byte for byte, and not black.
#[test]
fn real_window_under_xvfb_screenshot_equals_render() {
    if let Ok(reason) = std::env::var(SKIP_XVFB) {
        eprintln!("skipped: {SKIP_XVFB} is set: {reason}");
        return;
    }
    let dir = TempDir::new("view-xvfb");
    let (shot, still) = (dir.path("shot.png"), dir.path("still.png"));
    let scene = shipped("whitted.toml");
    let size = ["--width", "160", "--height", "90"];
    let mut c = Command::new("xvfb-run");
    c.args(["-a", env!("CARGO_BIN_EXE_wavetrace"), "view", &scene])
        .args(size)
        .args(["--exit-after", "5", "--screenshot", s(&shot)]);
    let o = match c.output() {
        Ok(o) => o,
        Err(e)
            if e.kind() == std::io::ErrorKind::NotFound && std::env::var(REQUIRE_XVFB).is_err() =>
        {
            eprintln!(
                "skipped: xvfb-run not found ({e}); install xvfb (apt-get install xvfb) to run \
                 the viewer's window test, as .ci/run does"
            );
            return;
        }
        Err(e) => {
            panic!("xvfb-run: {e} (install xvfb, as .ci/run does, or set {SKIP_XVFB}=reason)")
        }
    };
    assert_eq!(o.status.code(), Some(0), "stderr: {}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(out.contains("frames 5, median"), "summary line: {out}");
    let mut render = wavetrace(&["render", &scene, "-q", "-o", s(&still)]);
    render.args(size);
    let o = run(render);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let (a, b) = (
        std::fs::read(&shot).unwrap(),
        std::fs::read(&still).unwrap(),
    );
    assert!(a == b, "the screenshot differs from `wavetrace render`");
    let img = image::load_from_memory(&a).unwrap().to_rgb8();
    let lit = img.pixels().filter(|p| p.0.iter().any(|&c| c > 40)).count();
    assert!(
        lit > img.pixels().len() / 4,
        "screenshot mostly black: {lit} lit pixels"
    );
}
