//! `wavetrace view`: the interactive viewer. One module per concern: `camera` (input → camera),
//! `adaptive` (the resolution rule), `frame` (knobs, one render, screenshot), `overlay` (text),
//! `window` (winit + softbuffer loop), and `orbit` (the `bench --orbit` figure).

pub mod adaptive;
pub mod camera;
pub mod frame;
pub mod orbit;
pub mod overlay;
pub mod window;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Args;

use crate::error::{Error, Result};
use crate::render::policy::SceneOverrides;
use crate::report::timing::{median, ms, percentile};

/// The most frames `--exit-after` accepts: a scripted run, not a soak test.
pub const MAX_EXIT_AFTER: u64 = 1_000_000;

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    /// Worker threads for rendering (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Render this many frames, then exit 0 (a scripted run).
    #[arg(long, value_name = "N")]
    pub exit_after: Option<u64>,
    /// Write the last frame (full resolution, no overlay) to this PNG at exit.
    #[arg(long, value_name = "OUT.png")]
    pub screenshot: Option<PathBuf>,
    #[command(flatten)]
    pub overrides: SceneOverrides,
}

/// The controls, as the overlay lists them (the README has the same table).
pub fn controls_help() -> [&'static str; 3] {
    [
        "drag orbit · shift/right drag pan · wheel dolly",
        "WASD QE fly · R reset · C print camera · P screenshot",
        "M packet/ref · H heat · [ ] depth · O offset · X math · Esc",
    ]
}

/// The message when neither X11 nor Wayland is reachable.
pub const NO_DISPLAY: &str =
    "no display (DISPLAY and WAYLAND_DISPLAY unset); use `wavetrace render`";

fn env_set(name: &str) -> bool {
    std::env::var_os(name).is_some_and(|v| !v.is_empty())
}

/// Frame times of a run, for the exit line.
#[derive(Clone, Debug)]
pub struct Summary {
    started: Instant,
    ms: Vec<f64>,
    wall: Duration,
}

impl Default for Summary {
    fn default() -> Self {
        Self::new()
    }
}

impl Summary {
    pub fn new() -> Self {
        Summary {
            started: Instant::now(),
            ms: Vec::new(),
            wall: Duration::ZERO,
        }
    }

    pub fn record(&mut self, render_time: Duration) {
        self.ms.push(render_time.as_secs_f64() * 1e3);
        self.wall = self.started.elapsed();
    }

    pub fn frames(&self) -> u64 {
        self.ms.len() as u64
    }

    /// `frames 30, median 41.2 ms, p95 47.9 ms, 22.8 fps`: render times of the frames, and
    /// frames per second of wall time from the first request to the last frame.
    pub fn line(&self) -> String {
        format!(
            "frames {}, median {:.1} ms, p95 {:.1} ms, {:.1} fps",
            self.ms.len(),
            median(&self.ms),
            percentile(&self.ms, 0.95),
            self.ms.len() as f64 / self.wall.as_secs_f64().max(1e-9)
        )
    }
}

/// `wavetrace view`: checks the arguments and the display, loads the scene, runs the window.
pub fn run(a: &ViewArgs) -> Result<()> {
    if let Some(n) = a.exit_after
        && !(1..=MAX_EXIT_AFTER).contains(&n)
    {
        return Err(Error::input(format!(
            "--exit-after {n}: must be between 1 and {MAX_EXIT_AFTER}"
        )));
    }
    if let Some(p) = &a.screenshot {
        crate::output::image::check_writable(p)?;
    }
    let pool = crate::render::thread_pool(a.threads)?;
    if !env_set("DISPLAY") && !env_set("WAYLAND_DISPLAY") {
        return Err(Error::input(NO_DISPLAY));
    }
    let start = Instant::now();
    let scene = a.overrides.load(&a.scene)?;
    let load_time = start.elapsed();
    let accel = a.overrides.accel(scene);
    for w in accel.overlap_warnings(a.overrides.build_params()) {
        errln!("warning: {w}");
    }
    let name = a
        .scene
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    errln!(
        "scene: {} ({} spheres), load {:.0} ms, BVH build {:.0} ms, {} threads",
        a.scene.display(),
        accel.scene.spheres.len(),
        ms(load_time),
        ms(accel.build_time),
        pool.current_num_threads()
    );
    let opts = window::Options {
        title: format!("wavetrace view: {name}"),
        scene_name: name,
        threads: pool.current_num_threads(),
        exit_after: a.exit_after,
        screenshot: a.screenshot.clone(),
    };
    let summary = window::run(accel, pool, opts)?;
    outln!("{}", summary.line());
    Ok(())
}
