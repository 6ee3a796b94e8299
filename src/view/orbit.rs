//! `wavetrace bench SCENE --orbit N`: N frames along a full orbit around the look-at point (the
//! viewer's left drag), timed one by one; median, p95 and max frame time: the real-time figure.

use std::time::Instant;

use serde::Serialize;

use super::camera::CameraController;
use crate::accel::Accel;
use crate::error::{Error, Result};
use crate::render::{self, Mode};
use crate::scene::Camera;

/// The most orbit frames `--orbit` accepts (as `--frames`).
pub const MAX_ORBIT_FRAMES: usize = 10_000;

#[derive(Serialize, Debug, Clone)]
pub struct OrbitReport {
    pub scene: String,
    pub mode: String,
    pub threads: usize,
    pub width: u32,
    pub height: u32,
    pub max_depth: u32,
    pub spheres: usize,
    pub frames: usize,
    pub frame_ms_median: f64,
    pub frame_ms_p95: f64,
    pub frame_ms_max: f64,
    pub frame_ms_all: Vec<f64>,
    /// Rays of all classes over all orbit frames, per second of their render time.
    pub mrays_per_s: f64,
    /// Frames per second at the median frame time.
    pub fps_median: f64,
    /// CPU time per orbit frame over all threads (10 ms resolution over the whole orbit): on a
    /// shared machine wall time includes other processes' time, CPU time does not.
    pub cpu_ms_per_frame: Option<f64>,
}

fn check_frames(n: usize) -> Result<()> {
    if n == 0 || n > MAX_ORBIT_FRAMES {
        return Err(Error::input(format!(
            "--orbit {n}: must be between 1 and {MAX_ORBIT_FRAMES}"
        )));
    }
    Ok(())
}

/// The camera of frame `k` of `n`: the scene camera turned by k/n of a turn about its up axis,
/// around the look-at point (the same rotation as the viewer's orbit drag).
pub fn orbit_camera(home: Camera, k: usize, n: usize) -> Camera {
    let mut c = CameraController::new(home);
    c.orbit(std::f64::consts::TAU * k as f64 / n as f64, 0.0);
    c.camera()
}

/// Renders the orbit after one untimed warm-up frame at the scene camera.
pub fn orbit(accel: &mut Accel, mode: Mode, n: usize, scene: &str) -> Result<OrbitReport> {
    check_frames(n)?;
    let home = accel.scene.camera;
    let _ = render::render(accel, mode, &|| {});
    let mut times = Vec::with_capacity(n);
    let mut rays = 0u64;
    let cpu_start = crate::report::timing::process_cpu_time();
    for k in 0..n {
        accel.scene.camera = orbit_camera(home, k, n);
        let start = Instant::now();
        let (_, stats) = render::render(accel, mode, &|| {});
        times.push(start.elapsed().as_secs_f64() * 1e3);
        rays += stats.total_rays();
    }
    let cpu = match (cpu_start, crate::report::timing::process_cpu_time()) {
        (Some(a), Some(b)) => Some((b - a).as_secs_f64() * 1e3 / n as f64),
        _ => None,
    };
    accel.scene.camera = home;
    let median = crate::report::timing::median(&times);
    Ok(OrbitReport {
        scene: scene.to_string(),
        mode: mode.name().to_string(),
        threads: rayon::current_num_threads(),
        width: home.width,
        height: home.height,
        max_depth: accel.scene.settings.max_depth,
        spheres: accel.scene.spheres.len(),
        frames: n,
        frame_ms_median: median,
        frame_ms_p95: crate::report::timing::percentile(&times, 0.95),
        frame_ms_max: times.iter().copied().fold(f64::NAN, f64::max),
        mrays_per_s: rays as f64 / (times.iter().sum::<f64>() * 1e-3) / 1e6,
        fps_median: 1e3 / median,
        cpu_ms_per_frame: cpu,
        frame_ms_all: times,
    })
}

pub fn print(r: &OrbitReport) {
    crate::report::bench::print_run_line(
        &r.scene,
        r.spheres,
        (r.width, r.height),
        r.max_depth,
        &r.mode,
        r.threads,
    );
    outln!(
        "orbit: {} frames around the look-at point: median {:.1} ms ({:.1} fps), p95 {:.1} ms, max {:.1} ms, {:.1} Mrays/s",
        r.frames,
        r.frame_ms_median,
        r.fps_median,
        r.frame_ms_p95,
        r.frame_ms_max,
        r.mrays_per_s
    );
    if let Some(c) = r.cpu_ms_per_frame {
        outln!("cpu time per frame: {c:.1} ms over all threads");
    }
}

/// The `bench --orbit` hook: builds the accelerator and prints the report (text or `--json`).
pub fn run(a: &crate::report::bench::BenchArgs, path: &std::path::Path, n: usize) -> Result<()> {
    check_frames(n)?;
    let scene = a.overrides.load(path)?;
    let r = crate::render::with_threads(a.threads, || {
        let mut accel = a.overrides.accel(scene);
        orbit(&mut accel, a.mode, n, &path.display().to_string())
    })?;
    crate::report::print_report(a.json, &r, print);
    Ok(())
}
