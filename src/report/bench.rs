//! `wavetrace bench`: frame timing of one scene, and the field-generator scaling study.
//!
//! Figures are medians over repeated runs on this (shared, noisy) machine. Per-class throughput
//! comes from extra instrumented frames (timers around each wave and each shadow query; as many
//! as the timed frames, at most `CLASS_FRAMES`), each class's time the median over them, so the
//! timed frames themselves carry no timer overhead. (Until 2026-12-23 one instrumented frame:
//! its class times moved by up to ~10% from run to run on a quiet machine.)

use std::path::PathBuf;

use clap::Args;
use serde::Serialize;

use crate::accel::Accel;
use crate::error::{Error, Result};
use crate::render::policy::SceneOverrides;
use crate::render::with_threads;
use crate::render::{self, Mode};
use crate::report::timing::{median, ms, time_frames};
use crate::scene::Scene;

/// Most instrumented frames the class figures are taken from.
const CLASS_FRAMES: usize = 5;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// The scene file (TOML). With --scaling, the field scene whose generator is resized
    /// (default scenes/million_spheres.toml).
    pub scene: Option<PathBuf>,
    /// Timed frames after one warm-up frame.
    #[arg(long, default_value_t = 10)]
    pub frames: usize,
    /// BVH builds to time (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub builds: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Renderer to time.
    #[arg(long, value_enum, default_value_t = Mode::Packet)]
    pub mode: Mode,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Time build and frame over N = 1e3, 1e4, 1e5, 1e6 field spheres at 1 and 2 threads.
    #[arg(long)]
    pub scaling: bool,
    /// Time N frames along an orbit around the look-at point (the viewer's real-time figure):
    /// median, p95 and max frame time.
    #[arg(long, value_name = "N")]
    pub orbit: Option<usize>,
    /// Where --scaling writes its table (.md) and plot (.png).
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    #[command(flatten)]
    pub overrides: SceneOverrides,
}

/// Throughput of one ray class.
#[derive(Serialize, Debug, Clone)]
pub struct ClassFigure {
    pub class: String,
    pub rays: u64,
    /// Lane occupancy of this class's packets, 0..1 (packet mode only).
    pub occupancy: Option<f64>,
    pub packets: u64,
    /// This class's rays over `ms` (packet mode only).
    pub mrays_per_s: Option<f64>,
    /// Wall time of this class (packet mode only): the median over the instrumented frames of
    /// its thread time summed over threads, divided by the thread count.
    pub ms: Option<f64>,
    /// BVH nodes visited per ray of this class (leaves included; packet mode: a packet's visits
    /// divided by its active lanes; wide-BVH walks count one visit per wide node).
    pub nodes_per_ray: Option<f64>,
    /// Leaves opened per ray of this class.
    pub leaves_per_ray: Option<f64>,
    /// Sphere-grid cells visited per ray of this class (packet mode: a packet's steps divided
    /// by its active lanes); zero where the packets walk the BVH.
    pub cells_per_ray: Option<f64>,
}

#[derive(Serialize, Debug, Clone)]
pub struct BenchReport {
    pub scene: String,
    pub mode: String,
    pub threads: usize,
    pub width: u32,
    pub height: u32,
    pub max_depth: u32,
    pub spheres: usize,
    pub build_ms_median: f64,
    pub build_ms_all: Vec<f64>,
    pub frame_ms_median: f64,
    pub frame_ms_min: f64,
    pub frame_ms_max: f64,
    pub frames: usize,
    /// Instrumented frames the class figures' times are medians of (0 outside packet mode).
    pub class_frames: usize,
    /// CPU time per frame over all threads (10 ms resolution over the whole run).
    pub cpu_ms_per_frame: Option<f64>,
    pub rays_total: u64,
    pub mrays_per_s_total: f64,
    pub classes: Vec<ClassFigure>,
    pub nodes_per_closest_ray: f64,
    pub nodes_per_shadow_ray: f64,
    /// Sphere-grid cells per closest-hit and per shadow ray (packet steps over active lanes).
    pub cells_per_closest_ray: f64,
    pub cells_per_shadow_ray: f64,
    /// Leaves opened per closest-hit ray (a subset of the nodes visited).
    pub leaves_per_closest_ray: f64,
    pub bvh_nodes: usize,
    pub bvh_depth: u32,
    /// SAH cost of the sphere BVH (`Bvh::sah_cost`, in sphere tests per ray through the root).
    pub sah_cost: Option<f64>,
    /// Nodes of the 8-wide sphere BVH walked by single rays.
    pub wide_nodes: usize,
    /// The sphere grid the packet queries walk (`None`: the BVH), its cells per axis, cell
    /// entries per gridded sphere, spheres beside it, and its build time.
    pub grid_dims: Option<[u32; 3]>,
    pub grid_entries_per_sphere: Option<f64>,
    pub grid_rest: Option<usize>,
    pub grid_build_ms: Option<f64>,
    /// The grid's `SphereGrid::efficiency`.
    pub grid_efficiency: Option<f64>,
    /// Whether the grid's reflection and shadow walks prefetch (`SphereGrid::prefetch`).
    pub grid_prefetch: Option<bool>,
    /// Why there is no grid (`Accel::grid_declined`).
    pub grid_declined: Option<String>,
    pub memory_bytes: usize,
    pub bytes_per_sphere: f64,
}

/// Builds the accelerator `builds` times with the overrides' build and traversal settings;
/// returns the last one and every build time.
///
/// Each build's accelerator is dropped before the next build starts, so none is alive beside the
/// build in progress: the budget (`scene::budget::BYTES_PER_SPHERE`, checked when the scene is
/// loaded) counts one build's peak, and the previous accelerator (scene copy, BVH and grid) held
/// through the next build added its whole size. Peak RSS of `/usr/bin/time -v wavetrace bench S
/// --frames 3 --builds 3`, S the dense field at 160×90, per sphere between 1k and 300k spheres
/// and between 300k and 600k: 227 and 200 B with the previous accelerator held, 143 and 151 B
/// with it dropped (`info` on the same scenes: 120 and 116 B; the rest is the caller's scene,
/// which each build copies).
pub fn timed_builds(scene: &Scene, builds: usize, overrides: &SceneOverrides) -> (Accel, Vec<f64>) {
    let mut times = Vec::new();
    let mut accel = None;
    for _ in 0..builds.max(1) {
        // Free the previous build before this one allocates.
        drop(accel.take());
        let a = overrides.accel(scene.clone());
        times.push(ms(a.build_time));
        accel = Some(a);
    }
    (accel.expect("at least one build"), times)
}

fn report(name: &str, scene: Scene, a: &BenchArgs) -> BenchReport {
    let spheres = scene.spheres.len();
    let (w, h, depth) = (
        scene.camera.width,
        scene.camera.height,
        scene.settings.max_depth,
    );
    let (accel, build_times) = timed_builds(&scene, a.builds, &a.overrides);
    drop(scene);
    let (frame_times, cpu_ms_per_frame, stats) = time_frames(&accel, a.mode, a.frames);
    // The instrumented frames (packet mode only), after the timed ones.
    let instrumented: Vec<render::Stats> = if a.mode == Mode::Packet {
        (0..a.frames.clamp(1, CLASS_FRAMES))
            .map(|_| render::packet::render_with(&accel, &|| {}, true).1)
            .collect()
    } else {
        Vec::new()
    };
    let timed = (!instrumented.is_empty()).then_some(&instrumented);
    let threads = rayon::current_num_threads() as f64;
    // A class's thread time in each instrumented frame, and its median: the nanoseconds the
    // class figures are formed from.
    let median_nanos = |frames: &Vec<render::Stats>, nanos: &dyn Fn(&render::Stats) -> u64| {
        let v: Vec<f64> = frames.iter().map(|f| nanos(f) as f64).collect();
        median(&v) as u64
    };
    // Instrumented times are summed over threads; divide by the thread count for wall time.
    let mrays =
        |rays: u64, nanos: u64| (nanos > 0).then(|| rays as f64 / (nanos as f64 / threads) * 1e3);
    let wall_ms = |nanos: u64| (nanos > 0).then(|| nanos as f64 / threads / 1e6);
    let per_ray = |count: u64, rays: u64| {
        (a.mode == Mode::Packet && rays > 0).then(|| count as f64 / rays as f64)
    };
    let mut classes = Vec::new();
    for k in 0..=stats.deepest_wave() {
        let t =
            timed.map(|f| median_nanos(f, &|s| s.wave_nanos[k].saturating_sub(s.shadow_nanos[k])));
        classes.push(ClassFigure {
            class: if k == 0 {
                "primary".into()
            } else {
                format!("bounce{k}")
            },
            rays: stats.rays[k],
            occupancy: stats.occupancy(k),
            packets: stats.packets[k],
            mrays_per_s: t.and_then(|t| mrays(stats.rays[k], t)),
            ms: t.and_then(wall_ms),
            nodes_per_ray: per_ray(stats.wave_walks[k].nodes, stats.rays[k]),
            leaves_per_ray: per_ray(stats.wave_walks[k].leaves, stats.rays[k]),
            cells_per_ray: per_ray(stats.wave_walks[k].cells, stats.rays[k]),
        });
    }
    let shadow_rays = stats.total_shadow_rays();
    let shadow_packets: u64 = stats.shadow_packets.iter().sum();
    let t = timed.map(|f| median_nanos(f, &|s| s.shadow_nanos.iter().sum()));
    classes.push(ClassFigure {
        class: "shadow".into(),
        rays: shadow_rays,
        occupancy: (shadow_packets > 0).then(|| shadow_rays as f64 / (shadow_packets as f64 * 8.0)),
        packets: shadow_packets,
        mrays_per_s: t.and_then(|t| mrays(shadow_rays, t)),
        ms: t.and_then(wall_ms),
        nodes_per_ray: per_ray(stats.queries.occluded.nodes, shadow_rays),
        leaves_per_ray: per_ray(stats.queries.occluded.leaves, shadow_rays),
        cells_per_ray: per_ray(stats.queries.occluded.cells, shadow_rays),
    });
    let closest_rays = stats.rays.iter().sum::<u64>().max(1);
    let frame_median = median(&frame_times);
    BenchReport {
        scene: name.to_string(),
        mode: a.mode.name().into(),
        threads: rayon::current_num_threads(),
        width: w,
        height: h,
        max_depth: depth,
        spheres,
        build_ms_median: median(&build_times),
        build_ms_all: build_times,
        frame_ms_median: frame_median,
        frame_ms_min: frame_times.iter().copied().fold(f64::INFINITY, f64::min),
        frame_ms_max: frame_times.iter().copied().fold(0.0, f64::max),
        frames: frame_times.len(),
        class_frames: instrumented.len(),
        cpu_ms_per_frame,
        rays_total: stats.total_rays(),
        mrays_per_s_total: stats.total_rays() as f64 / frame_median / 1e3,
        classes,
        nodes_per_closest_ray: stats.queries.closest.nodes as f64 / closest_rays as f64,
        nodes_per_shadow_ray: stats.queries.occluded.nodes as f64 / shadow_rays.max(1) as f64,
        cells_per_closest_ray: stats.queries.closest.cells as f64 / closest_rays as f64,
        cells_per_shadow_ray: stats.queries.occluded.cells as f64 / shadow_rays.max(1) as f64,
        leaves_per_closest_ray: stats.queries.closest.leaves as f64 / closest_rays as f64,
        bvh_nodes: accel.sphere_bvh.as_ref().map_or(0, |b| b.node_count()),
        bvh_depth: accel.sphere_bvh.as_ref().map_or(0, |b| b.depth),
        sah_cost: accel
            .sphere_bvh
            .as_ref()
            .map(|b| b.sah_cost(a.overrides.build_params())),
        wide_nodes: accel.sphere_wide.as_ref().map_or(0, |w| w.nodes.len()),
        grid_dims: accel.sphere_grid.as_ref().map(|g| g.dims),
        grid_entries_per_sphere: accel
            .sphere_grid
            .as_ref()
            .map(|g| g.entries as f64 / (accel.scene.spheres.len() - g.rest.len()).max(1) as f64),
        grid_rest: accel.sphere_grid.as_ref().map(|g| g.rest.len()),
        grid_build_ms: accel
            .sphere_grid
            .as_ref()
            .map(|_| ms(accel.grid_build_time)),
        grid_efficiency: accel.sphere_grid.as_ref().map(|g| g.efficiency()),
        grid_prefetch: accel.sphere_grid.as_ref().map(|g| g.prefetch),
        grid_declined: accel.grid_declined.clone(),
        memory_bytes: accel.bytes(),
        bytes_per_sphere: accel.bytes() as f64 / spheres.max(1) as f64,
    }
}

/// The first line of `bench`'s report and of `bench --orbit`'s (`view::orbit::print`): the
/// scene, its size and depth, the mode and the threads.
pub(crate) fn print_run_line(
    scene: &str,
    spheres: usize,
    (width, height): (u32, u32),
    max_depth: u32,
    mode: &str,
    threads: usize,
) {
    outln!(
        "scene: {scene} ({spheres} spheres) at {width}x{height}, depth {max_depth}, mode {mode}, \
         {threads} threads"
    );
}

fn print_report(r: &BenchReport) {
    print_run_line(
        &r.scene,
        r.spheres,
        (r.width, r.height),
        r.max_depth,
        &r.mode,
        r.threads,
    );
    outln!(
        "BVH build: median {:.1} ms over {} builds ({} nodes, depth {}, SAH cost {}; {} wide nodes)",
        r.build_ms_median,
        r.build_ms_all.len(),
        r.bvh_nodes,
        r.bvh_depth,
        r.sah_cost.map_or("-".into(), |c| format!("{c:.2}")),
        r.wide_nodes
    );
    match (
        r.grid_dims,
        r.grid_entries_per_sphere,
        r.grid_efficiency,
        r.grid_rest,
        r.grid_build_ms,
    ) {
        (Some(d), Some(e), Some(eff), Some(rest), Some(ms)) => outln!(
            "sphere grid: {}x{}x{} cells, {e:.2} entries per sphere, efficiency {eff:.2}, {rest} spheres beside it, built in {ms:.1} ms (the packet queries walk it{})",
            d[0],
            d[1],
            d[2],
            crate::report::info::prefetch_note(r.grid_prefetch == Some(true))
        ),
        _ => outln!(
            "sphere grid: none (the packet queries walk the BVH){}",
            crate::report::info::declined_note(r.grid_declined.as_deref())
        ),
    }
    outln!(
        "frame: median {:.2} ms, min {:.2} ms, max {:.2} ms over {} frames ({:.1} fps)",
        r.frame_ms_median,
        r.frame_ms_min,
        r.frame_ms_max,
        r.frames,
        1e3 / r.frame_ms_median
    );
    if let Some(cpu) = r.cpu_ms_per_frame {
        outln!(
            "CPU time: {cpu:.1} ms per frame over {} threads (wall x threads = {:.1} ms; more means the machine was shared)",
            r.threads,
            r.frame_ms_median * r.threads as f64
        );
    }
    outln!(
        "rays: {} per frame, {:.1} Mrays/s in total",
        r.rays_total,
        r.mrays_per_s_total
    );
    for c in &r.classes {
        let mut line = format!("{:>9}: {:>9} rays", c.class, c.rays);
        if let Some(m) = c.mrays_per_s {
            line += &format!(", {m:7.1} Mrays/s");
        }
        if let Some(ms) = c.ms {
            line += &format!(", {ms:6.1} ms");
        }
        match (c.nodes_per_ray, c.leaves_per_ray, c.cells_per_ray) {
            (_, _, Some(g)) if g > 0.0 => line += &format!(", {g:5.2} cells/ray"),
            (Some(n), Some(l), _) => line += &format!(", {n:5.2} nodes/ray ({l:.2} leaves)"),
            _ => {}
        }
        if let Some(o) = c.occupancy {
            line += &format!(", {:>8} packets, occupancy {:5.1}%", c.packets, 100.0 * o);
        }
        outln!("{line}");
    }
    outln!(
        "nodes visited: {:.2} per closest-hit ray ({:.2} of them leaves), {:.2} per shadow ray (packet mode: node visits of a packet divided by its active lanes)",
        r.nodes_per_closest_ray,
        r.leaves_per_closest_ray,
        r.nodes_per_shadow_ray
    );
    if r.cells_per_closest_ray > 0.0 || r.cells_per_shadow_ray > 0.0 {
        outln!(
            "grid cells visited: {:.2} per closest-hit ray, {:.2} per shadow ray (packet steps divided by active lanes; packets outside the grid's safe radius walk the BVH)",
            r.cells_per_closest_ray,
            r.cells_per_shadow_ray
        );
    }
    outln!(
        "memory: {} bytes scene + BVH (+ grid), {:.1} bytes per sphere",
        r.memory_bytes,
        r.bytes_per_sphere
    );
}

pub fn run(a: &BenchArgs) -> Result<()> {
    let path = a
        .scene
        .as_ref()
        .ok_or_else(|| Error::input("bench: give a scene file (or --scaling)"))?;
    if a.frames == 0 || a.frames > 10_000 {
        return Err(Error::input(format!(
            "--frames {}: must be between 1 and 10000",
            a.frames
        )));
    }
    // Refused like --frames 0 rather than silently timing one build.
    if a.builds == 0 || a.builds > 10_000 {
        return Err(Error::input(format!(
            "--builds {}: must be between 1 and 10000",
            a.builds
        )));
    }
    if let Some(n) = a.orbit {
        return crate::view::orbit::run(a, path, n);
    }
    let scene = a.overrides.load(path)?;
    let r = with_threads(a.threads, || {
        Ok(report(&path.display().to_string(), scene, a))
    })?;
    crate::report::print_report(a.json, &r, print_report);
    Ok(())
}
