//! The command line: `render`, `info`, `compare`, `bench` and `accuracy`.
//!
//! `main` is thin: it parses, runs, prints the error and maps it to an exit code (0 success, 1 a
//! failed check such as `compare --max-error`, 2 bad input; clap's own usage errors are 2 too).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Args, Parser, Subcommand};

use crate::accel::{Accel, SphereSearch};
use crate::bvh::BuildParams;
use crate::error::{Error, Result};
use crate::render::{self, Framebuffer, Mode, Stats};
use crate::scene::{self, ApproxMath, MaterialKind, OffsetMode, Scene, SphereFormula};

#[derive(Parser, Debug)]
#[command(
    name = "wavetrace",
    version,
    about = "A data-oriented SIMD packet Whitted ray tracer"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene to a PNG (8-bit sRGB) or PFM (linear float) file.
    Render(RenderArgs),
    /// Describe a scene: primitive and material counts, lights, camera, memory.
    Info(InfoArgs),
    /// Render with the packet path and a reference, and report how far apart they are.
    Compare(CompareArgs),
    /// Time frames of a scene (or, with --scaling, the field generator at several sizes).
    Bench(crate::report::bench::BenchArgs),
    /// Measure speed against error for each speed/accuracy knob, against the f64 reference.
    Accuracy(crate::report::accuracy::AccuracyArgs),
}

/// Settings a command line can override in a scene file.
#[derive(Args, Debug, Clone, Default)]
pub struct SceneOverrides {
    /// Image width in pixels (1..=16384).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (1..=16384).
    #[arg(long)]
    pub height: Option<u32>,
    /// Deepest reflection bounce (0..=64); primary rays are depth 0.
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Ray/sphere formula.
    #[arg(long, value_enum)]
    pub sphere_formula: Option<FormulaArg>,
    /// Secondary-ray offset: `scaled` (an error bound that grows with coordinate magnitude) or
    /// `epsilon` (a fixed distance, see --epsilon).
    #[arg(long, value_enum)]
    pub offset: Option<OffsetArg>,
    /// The fixed offset distance for `--offset epsilon`.
    #[arg(long, allow_negative_numbers = true)]
    pub epsilon: Option<f32>,
    /// Reciprocal/rsqrt in the packet kernels: exact, estimate, or estimate-newton.
    #[arg(long, value_enum)]
    pub approx_math: Option<ApproxArg>,
    /// Drop reflection rays whose largest colour-weight component falls below this.
    #[arg(long, allow_negative_numbers = true)]
    pub weight_cutoff: Option<f32>,
    /// Search spheres by brute force instead of the BVH (for testing the BVH).
    #[arg(long, hide = true)]
    pub brute_force: bool,
    /// SAH cost of a node visit relative to one primitive test (BVH tuning).
    #[arg(long, hide = true)]
    pub bvh_traversal_cost: Option<f32>,
    /// Most primitives per BVH leaf (BVH tuning).
    #[arg(long, hide = true)]
    pub bvh_max_leaf: Option<usize>,
    /// Refuse a scene whose estimated memory exceeds this: bytes, or with a binary suffix
    /// (512M, 2G). The memory the machine has available is always a limit.
    #[arg(long, value_name = "SIZE", value_parser = crate::scene::budget::parse_size)]
    pub max_memory: Option<u64>,
    /// Trace packets with at most this many active lanes one ray at a time (tuning).
    #[arg(long, hide = true)]
    pub single_ray_max_lanes: Option<u32>,
    /// Regroup reflection waves by direction octant before tracing them (tuning).
    #[arg(long, hide = true)]
    pub sort_waves: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FormulaArg {
    Robust,
    Naive,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum OffsetArg {
    Scaled,
    Epsilon,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ApproxArg {
    Exact,
    Estimate,
    EstimateNewton,
}

impl SceneOverrides {
    /// Applies the overrides, with the same limits the scene file has.
    pub fn apply(&self, scene: &mut Scene) -> Result<()> {
        for (name, v) in [("--width", self.width), ("--height", self.height)] {
            if let Some(v) = v
                && (v == 0 || v > scene::MAX_RESOLUTION)
            {
                return Err(Error::input(format!(
                    "{name} {v}: must be between 1 and {}",
                    scene::MAX_RESOLUTION
                )));
            }
        }
        if let Some(w) = self.width {
            scene.camera.width = w;
        }
        if let Some(h) = self.height {
            scene.camera.height = h;
        }
        if let Some(d) = self.max_depth {
            if d as usize >= render::stats::MAX_WAVES {
                return Err(Error::input(format!(
                    "--max-depth {d}: must be at most {}",
                    render::stats::MAX_WAVES - 1
                )));
            }
            scene.settings.max_depth = d;
        }
        let s = &mut scene.settings;
        if let Some(f) = self.sphere_formula {
            s.sphere_formula = match f {
                FormulaArg::Robust => SphereFormula::Robust,
                FormulaArg::Naive => SphereFormula::Naive,
            };
        }
        if let Some(e) = self.epsilon
            && !(e.is_finite() && e > 0.0)
        {
            return Err(Error::input(format!(
                "--epsilon {e}: must be finite and positive"
            )));
        }
        match (self.offset, self.epsilon) {
            (Some(OffsetArg::Scaled), _) => s.offset = OffsetMode::Scaled,
            (Some(OffsetArg::Epsilon), e) => {
                let current = match s.offset {
                    OffsetMode::Epsilon(e) => e,
                    OffsetMode::Scaled => 1e-4,
                };
                s.offset = OffsetMode::Epsilon(e.unwrap_or(current));
            }
            (None, Some(e)) => {
                if let OffsetMode::Epsilon(_) = s.offset {
                    s.offset = OffsetMode::Epsilon(e);
                }
            }
            (None, None) => {}
        }
        if let Some(a) = self.approx_math {
            s.approx_math = match a {
                ApproxArg::Exact => ApproxMath::Exact,
                ApproxArg::Estimate => ApproxMath::Estimate,
                ApproxArg::EstimateNewton => ApproxMath::EstimateNewton,
            };
        }
        if let Some(c) = self.weight_cutoff {
            if !(c.is_finite() && c >= 0.0) {
                return Err(Error::input(format!(
                    "--weight-cutoff {c}: must be finite and >= 0"
                )));
            }
            s.weight_cutoff = c;
        }
        Ok(())
    }

    /// The BVH build parameters, with any tuning overrides.
    pub fn build_params(&self) -> BuildParams {
        let mut p = BuildParams::default();
        if let Some(c) = self.bvh_traversal_cost {
            p.traversal_cost = c;
        }
        if let Some(m) = self.bvh_max_leaf {
            p.max_leaf = m.max(1);
        }
        p
    }

    /// Applies the traversal-policy overrides to a built accelerator.
    pub fn apply_policy(&self, accel: &mut Accel) {
        if let Some(n) = self.single_ray_max_lanes {
            accel.single_ray_max_lanes = n.min(8);
        }
        if self.sort_waves {
            accel.sort_waves = true;
        }
    }

    pub fn search(&self) -> SphereSearch {
        if self.brute_force {
            SphereSearch::BruteForce
        } else {
            SphereSearch::Bvh
        }
    }
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    /// Output file: .png (8-bit sRGB) or .pfm (linear float).
    #[arg(short, long, default_value = "out.png")]
    pub out: PathBuf,
    /// Which renderer to run.
    #[arg(long, value_enum, default_value_t = Mode::Packet)]
    pub mode: Mode,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors; no progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    #[command(flatten)]
    pub overrides: SceneOverrides,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    #[command(flatten)]
    pub overrides: SceneOverrides,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// The scene file (TOML).
    pub scene: PathBuf,
    /// The reference to compare the packet path against.
    #[arg(long, value_enum, default_value_t = Against::Reference)]
    pub against: Against,
    /// Write a difference heatmap PNG here.
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Exit with status 1 when the max abs linear difference exceeds this.
    #[arg(long, allow_negative_numbers = true)]
    pub max_error: Option<f64>,
    /// Worker threads for both renders (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub overrides: SceneOverrides,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Against {
    Reference,
    Reference64,
}

/// Parses the command line, runs it, and maps the outcome to an exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render(a) => with_threads(a.threads, || cmd_render(&a)),
        Command::Info(a) => cmd_info(&a),
        Command::Compare(a) => with_threads(a.threads, || cmd_compare(&a)),
        Command::Bench(a) => crate::report::bench::run(&a),
        Command::Accuracy(a) => crate::report::accuracy::run(&a),
    }
}

/// Runs `f` on a rayon pool of `threads` workers (or the global pool).
pub fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> Result<T> + Send,
) -> Result<T> {
    match threads {
        None => f(),
        Some(0) => Err(Error::input("--threads 0: need at least one thread")),
        Some(n) if n > 1024 => Err(Error::input(format!("--threads {n}: at most 1024"))),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| Error::input(format!("cannot start {n} threads: {e}")))?
            .install(f),
    }
}

pub fn threads_in_use() -> usize {
    rayon::current_num_threads()
}

/// Loads a scene and applies the command-line overrides, timing the load.
pub fn load_scene(path: &Path, overrides: &SceneOverrides) -> Result<(Scene, Duration)> {
    let start = Instant::now();
    crate::scene::budget::preflight_scene_file(path, overrides.max_memory)?;
    let mut scene = scene::load(path)?;
    overrides.apply(&mut scene)?;
    crate::scene::budget::check_loaded_scene(path, &scene, overrides.max_memory)?;
    Ok((scene, start.elapsed()))
}

/// A progress bar over a frame's bands, hidden when stderr is not a terminal or when `quiet`.
pub fn progress_bar(height: u32, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(render::bands(height)),
        indicatif::ProgressDrawTarget::stderr_with_hz(10),
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {wide_bar} {pos}/{len} bands {elapsed}")
            .expect("static template"),
    );
    bar
}

pub fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn counts_line(scene: &Scene) -> String {
    let triangles = match scene.triangles.len() {
        0 => String::new(),
        n => format!(", {n} triangles"),
    };
    format!(
        "{} spheres, {} planes{triangles}, {} materials, {} lights",
        scene.spheres.len(),
        scene.planes.len(),
        scene.materials.len(),
        scene.lights.len()
    )
}

fn cmd_render(a: &RenderArgs) -> Result<()> {
    crate::output::image::check_writable(&a.out)?;
    crate::output::interrupt::install(Some(&a.out));
    let (scene, load_time) = load_scene(&a.scene, &a.overrides)?;
    let (w, h) = (scene.camera.width, scene.camera.height);
    let say = |s: String| {
        if !a.quiet {
            println!("{s}");
        }
    };
    say(format!(
        "scene: {} ({})",
        a.scene.display(),
        counts_line(&scene)
    ));
    say(format!(
        "resolution: {w}x{h}, max depth {}, mode {}, {} threads",
        scene.settings.max_depth,
        a.mode.name(),
        threads_in_use()
    ));
    let mut accel = Accel::new(scene, a.overrides.search(), a.overrides.build_params());
    a.overrides.apply_policy(&mut accel);
    let bar = progress_bar(h, a.quiet);
    let start = Instant::now();
    let (fb, stats) = render::render(&accel, a.mode, &|| bar.inc(1));
    let render_time = start.elapsed();
    bar.finish_and_clear();
    let start = Instant::now();
    crate::output::interrupt::write_guarded(|| {
        crate::output::image::write_framebuffer(&a.out, &fb)
    })?;
    let write_time = start.elapsed();
    say(format!(
        "time: load {:.1} ms, build {:.1} ms, render {:.1} ms, write {:.1} ms",
        ms(load_time),
        ms(accel.build_time),
        ms(render_time),
        ms(write_time)
    ));
    for line in stats.describe() {
        say(line);
    }
    say(format!(
        "rays: {} total ({} primary, {} shadow, {} reflection), {:.2} Mrays/s",
        stats.total_rays(),
        stats.primary_rays(),
        stats.total_shadow_rays(),
        stats.reflection_rays(),
        stats.total_rays() as f64 / render_time.as_secs_f64() / 1e6
    ));
    say(format!("wrote {}", a.out.display()));
    Ok(())
}

fn cmd_info(a: &InfoArgs) -> Result<()> {
    let (scene, load_time) = load_scene(&a.scene, &a.overrides)?;
    let mut by_kind = [[0usize; 2]; 2]; // [spheres, planes] x [diffuse, mirror]
    let kind = |m: u32| match scene.materials[m as usize].kind {
        MaterialKind::Diffuse => 0,
        MaterialKind::Mirror => 1,
    };
    for &m in &scene.spheres.material {
        by_kind[0][kind(m)] += 1;
    }
    for &m in &scene.planes.material {
        by_kind[1][kind(m)] += 1;
    }
    println!("scene: {}", a.scene.display());
    println!(
        "spheres: {} ({} diffuse, {} mirror)",
        scene.spheres.len(),
        by_kind[0][0],
        by_kind[0][1]
    );
    println!(
        "planes: {} ({} diffuse, {} mirror)",
        scene.planes.len(),
        by_kind[1][0],
        by_kind[1][1]
    );
    if !scene.triangles.is_empty() {
        let t = &scene.triangles;
        let smooth = t
            .meshes
            .iter()
            .filter(|m| m.shading == crate::scene::Shading::Smooth)
            .count();
        println!(
            "meshes: {} ({smooth} smooth, {} flat), {} triangles, {} vertices",
            t.meshes.len(),
            t.meshes.len() - smooth,
            t.len(),
            t.vertex_count()
        );
    }
    println!("materials: {}", scene.materials.len());
    for (i, m) in scene.materials.iter().enumerate() {
        println!("  [{i}] {:?} {:?}", m.kind, m.color);
    }
    println!("lights: {}", scene.lights.len());
    for l in &scene.lights {
        println!(
            "  at {:?}, colour {:?}, intensity {}",
            l.position, l.color, l.intensity
        );
    }
    let c = &scene.camera;
    println!(
        "camera: at {:?} looking at {:?}, up {:?}, vfov {}°, {}x{}",
        c.position, c.look_at, c.up, c.vfov_deg, c.width, c.height
    );
    println!(
        "render: max depth {}, background {:?}, sphere formula {:?}, offset {:?}, math {:?}, weight cutoff {}",
        scene.settings.max_depth,
        scene.settings.background,
        scene.settings.sphere_formula,
        scene.settings.offset,
        scene.settings.approx_math,
        scene.settings.weight_cutoff
    );
    let scene_bytes = scene.bytes();
    let n = scene.spheres.len();
    let accel = Accel::new(scene, a.overrides.search(), a.overrides.build_params());
    let bvh_bytes = accel.sphere_bvh.as_ref().map_or(0, |b| b.bytes());
    println!(
        "memory: scene {} bytes, BVH {} bytes ({} nodes, depth {}), total {} bytes{}",
        scene_bytes,
        bvh_bytes,
        accel.sphere_bvh.as_ref().map_or(0, |b| b.node_count()),
        accel.sphere_bvh.as_ref().map_or(0, |b| b.depth),
        accel.bytes(),
        if n > 0 {
            format!(", {:.1} bytes per sphere", accel.bytes() as f64 / n as f64)
        } else {
            String::new()
        }
    );
    if let Some(b) = &accel.triangle_bvh {
        // Its bytes are in the total above (and so in the per-sphere figure of a mixed scene).
        println!(
            "triangle BVH: {} bytes ({} nodes, depth {})",
            b.bytes(),
            b.node_count(),
            b.depth
        );
    }
    println!(
        "time: load {:.1} ms, BVH build {:.1} ms",
        ms(load_time),
        ms(accel.build_time)
    );
    Ok(())
}

/// Renders `accel` in `mode`, returning the image, stats and wall time.
pub fn timed_render(accel: &Accel, mode: Mode) -> (Framebuffer, Stats, Duration) {
    let start = Instant::now();
    let (fb, stats) = render::render(accel, mode, &|| {});
    (fb, stats, start.elapsed())
}

fn cmd_compare(a: &CompareArgs) -> Result<()> {
    if let Some(out) = &a.out {
        crate::output::image::check_writable(out)?;
    }
    crate::output::interrupt::install(a.out.as_deref());
    if let Some(m) = a.max_error
        && !(m >= 0.0)
    {
        return Err(Error::input(format!("--max-error {m}: must be >= 0")));
    }
    let (scene, _) = load_scene(&a.scene, &a.overrides)?;
    let accel = Accel::new(scene, a.overrides.search(), a.overrides.build_params());
    let reference_mode = match a.against {
        Against::Reference => Mode::Reference,
        Against::Reference64 => Mode::Reference64,
    };
    let (pfb, pstats, ptime) = timed_render(&accel, Mode::Packet);
    let (rfb, rstats, rtime) = timed_render(&accel, reference_mode);
    let err = crate::output::metrics::compare(&pfb, &rfb);
    let mismatches = render::primary_mismatches(&accel, reference_mode);
    println!(
        "scene: {} at {}x{}, {} threads",
        a.scene.display(),
        pfb.width,
        pfb.height,
        threads_in_use()
    );
    println!(
        "packet {:.1} ms, {} {:.1} ms: speedup {:.2}x",
        ms(ptime),
        reference_mode.name(),
        ms(rtime),
        rtime.as_secs_f64() / ptime.as_secs_f64()
    );
    println!(
        "linear RGB: max abs error {:.3e}, mean abs error {:.3e}, PSNR {:.2} dB",
        err.max_abs, err.mean_abs, err.psnr
    );
    println!(
        "8-bit sRGB: {} pixels differ ({:.4}%), {} by more than 1",
        err.pixels_8bit_differ,
        100.0 * err.share_8bit_differ(),
        err.pixels_8bit_off_by_more_than_1
    );
    println!(
        "primary hits: {} mismatches (hit/miss or primitive) of {}",
        mismatches,
        pfb.pixels.len()
    );
    println!(
        "rays: packet {} , {} {}{}",
        pstats.total_rays(),
        reference_mode.name(),
        rstats.total_rays(),
        if pstats.rays == rstats.rays && pstats.shadow_rays == rstats.shadow_rays {
            " (equal per class)"
        } else {
            " (differ per class)"
        }
    );
    if err.non_finite > 0 {
        println!("non-finite pixels in the packet image: {}", err.non_finite);
    }
    if let Some(out) = &a.out {
        let heat = crate::output::metrics::heatmap(&pfb, &rfb);
        let png = crate::output::image::encode_png(pfb.width, pfb.height, &heat)?;
        crate::output::interrupt::write_guarded(|| crate::output::image::write_atomic(out, &png))?;
        println!(
            "wrote heatmap {}: per-pixel max channel |difference|, log scale: black <= {:.0e}, blue, magenta, red, yellow, white >= {:.0e}",
            out.display(),
            crate::output::metrics::HEAT_MIN,
            crate::output::metrics::HEAT_MAX
        );
    }
    if let Some(max) = a.max_error
        && !(err.max_abs <= max)
    {
        return Err(Error::Check(format!(
            "max abs error {:.3e} exceeds --max-error {max:.3e}",
            err.max_abs
        )));
    }
    Ok(())
}
