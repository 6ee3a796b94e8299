//! `wavetrace bench --scaling`: build and frame time over 1e3..1e6 field spheres, 1 and 2 threads,
//! written as a markdown table, a CSV and a log-log plot into the `--out` directory.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::render::with_threads;
use crate::report::bench::{BenchArgs, field_scene_with_count, timed_builds};
use crate::report::plot::{Line, Marker, Plot, Series};
use crate::report::table::{self, Align};
use crate::report::timing::{median, time_frames};
use crate::report::{machine_name, prepare_out_dir};

/// Sphere counts of the study: the decades up to the headline million.
pub const COUNTS: [u64; 4] = [1_000, 10_000, 100_000, 1_000_000];

/// The field scene resized when no scene is given.
pub const DEFAULT_SCENE: &str = "scenes/million_spheres.toml";

/// One measurement: one sphere count at one thread count.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct ScalingRow {
    pub spheres: usize,
    pub threads: usize,
    pub build_ms_median: f64,
    pub builds: usize,
    pub frame_ms_median: f64,
    pub frame_ms_min: f64,
    pub frame_ms_max: f64,
    pub frames: usize,
    pub rays_per_frame: u64,
    pub mrays_per_s: f64,
    pub bytes_per_sphere: f64,
}

#[derive(Serialize, Debug, Clone)]
pub struct ScalingReport {
    pub scene: String,
    pub machine: String,
    pub mode: String,
    pub width: u32,
    pub height: u32,
    pub max_depth: u32,
    pub rows: Vec<ScalingRow>,
}

/// The thread counts timed: 1 and 2 (this machine's cores), or 1 and `--threads T`.
fn thread_counts(threads: Option<usize>) -> Vec<usize> {
    let mut t = vec![1, threads.unwrap_or(2)];
    t.dedup();
    t
}

fn measure(scene: &crate::scene::Scene, a: &BenchArgs) -> ScalingRow {
    let (accel, build_times) = timed_builds(scene, a.builds, &a.overrides);
    let (frame_times, _cpu_ms, stats) = time_frames(&accel, a.mode, a.frames);
    let frame = median(&frame_times);
    ScalingRow {
        spheres: scene.spheres.len(),
        threads: rayon::current_num_threads(),
        build_ms_median: median(&build_times),
        builds: build_times.len(),
        frame_ms_median: frame,
        frame_ms_min: frame_times.iter().copied().fold(f64::INFINITY, f64::min),
        frame_ms_max: frame_times.iter().copied().fold(0.0, f64::max),
        frames: frame_times.len(),
        rays_per_frame: stats.total_rays(),
        mrays_per_s: stats.total_rays() as f64 / frame / 1e3,
        bytes_per_sphere: accel.bytes() as f64 / scene.spheres.len().max(1) as f64,
    }
}

pub fn markdown(r: &ScalingReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# BVH build and frame time against sphere count\n");
    let _ = writeln!(
        s,
        "Field generator of `{}` resized to N spheres; {}x{}, max depth {}, mode {}; machine: {}. \
         Build: median of the builds; frame: median of the timed frames after one warm-up.\n",
        r.scene, r.width, r.height, r.max_depth, r.mode, r.machine
    );
    let columns = [
        "spheres",
        "threads",
        "build ms",
        "frame ms (median)",
        "frame ms (min–max)",
        "rays/frame",
        "Mrays/s",
        "bytes/sphere",
    ]
    .map(|c| (c, Align::Right));
    let rows: Vec<Vec<String>> = r
        .rows
        .iter()
        .map(|row| {
            vec![
                row.spheres.to_string(),
                row.threads.to_string(),
                format!("{:.1}", row.build_ms_median),
                format!("{:.1}", row.frame_ms_median),
                format!("{:.1}–{:.1}", row.frame_ms_min, row.frame_ms_max),
                row.rays_per_frame.to_string(),
                format!("{:.1}", row.mrays_per_s),
                format!("{:.1}", row.bytes_per_sphere),
            ]
        })
        .collect();
    s.push_str(&table::markdown(&columns, &rows));
    s
}

pub fn csv(r: &ScalingReport) -> String {
    let columns = [
        "spheres",
        "threads",
        "build_ms_median",
        "builds",
        "frame_ms_median",
        "frame_ms_min",
        "frame_ms_max",
        "frames",
        "rays_per_frame",
        "mrays_per_s",
        "bytes_per_sphere",
    ];
    let rows: Vec<Vec<String>> = r
        .rows
        .iter()
        .map(|row| {
            vec![
                row.spheres.to_string(),
                row.threads.to_string(),
                format!("{:.3}", row.build_ms_median),
                row.builds.to_string(),
                format!("{:.3}", row.frame_ms_median),
                format!("{:.3}", row.frame_ms_min),
                format!("{:.3}", row.frame_ms_max),
                row.frames.to_string(),
                row.rays_per_frame.to_string(),
                format!("{:.3}", row.mrays_per_s),
                format!("{:.2}", row.bytes_per_sphere),
            ]
        })
        .collect();
    table::csv(&columns, &rows)
}

/// Build time (dashed, squares) and frame time (solid, circles) against N, one colour per
/// thread count.
pub fn plot(r: &ScalingReport) -> Plot {
    let mut p = Plot::new(
        format!(
            "BVH build and frame time vs spheres ({}x{}, depth {}, {})",
            r.width, r.height, r.max_depth, r.mode
        ),
        "spheres (N)",
        "time (ms), median",
    );
    p.log_x = true;
    p.log_y = true;
    p.width = 1100;
    p.height = 720;
    let mut threads: Vec<usize> = r.rows.iter().map(|row| row.threads).collect();
    threads.sort_unstable();
    threads.dedup();
    for (k, &t) in threads.iter().enumerate() {
        let rows = || r.rows.iter().filter(move |row| row.threads == t);
        let plural = if t == 1 { "" } else { "s" };
        p.series.push(
            Series::new(
                format!("frame, {t} thread{plural}"),
                rows()
                    .map(|row| (row.spheres as f64, row.frame_ms_median))
                    .collect(),
            )
            .color(k)
            .marker(Marker::Circle),
        );
        p.series.push(
            Series::new(
                format!("BVH build, {t} thread{plural}"),
                rows()
                    .map(|row| (row.spheres as f64, row.build_ms_median))
                    .collect(),
            )
            .color(k)
            .line(Line::Dashed)
            .marker(Marker::Square),
        );
    }
    p
}

pub fn run(a: &BenchArgs) -> Result<()> {
    if a.frames == 0 || a.frames > 10_000 {
        return Err(Error::input(format!(
            "--frames {}: must be between 1 and 10000",
            a.frames
        )));
    }
    if a.builds == 0 || a.builds > 1000 {
        return Err(Error::input(format!(
            "--builds {}: must be between 1 and 1000",
            a.builds
        )));
    }
    let path = a
        .scene
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE));
    let threads = thread_counts(a.threads);
    // Fail on a bad scene, a bad override or an unwritable --out before any timing.
    let mut probe = field_scene_with_count(&path, COUNTS[0])?;
    a.overrides.apply(&mut probe)?;
    with_threads(threads.last().copied(), || Ok(()))?;
    prepare_out_dir(&a.out)?;

    let mut rows = Vec::new();
    for &n in &COUNTS {
        let mut scene = field_scene_with_count(&path, n)?;
        a.overrides.apply(&mut scene)?;
        crate::scene::budget::check_scene_memory("scene", &scene, a.overrides.max_memory)?;
        for &t in &threads {
            let row = with_threads(Some(t), || Ok(measure(&scene, a)))?;
            eprintln!(
                "N = {:>7}, {t} thread(s): build {:8.1} ms, frame {:8.1} ms",
                row.spheres, row.build_ms_median, row.frame_ms_median
            );
            rows.push(row);
        }
    }
    let report = ScalingReport {
        scene: path.display().to_string(),
        machine: machine_name(),
        mode: a.mode.name().into(),
        width: probe.camera.width,
        height: probe.camera.height,
        max_depth: probe.settings.max_depth,
        rows,
    };
    let md = markdown(&report);
    let png = crate::report::plot::png(&plot(&report))?;
    crate::output::image::write_all_atomic(&[
        (a.out.join("scaling.md"), md.as_bytes()),
        (a.out.join("scaling.csv"), csv(&report).as_bytes()),
        (a.out.join("scaling.png"), &png),
    ])?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).expect("report serializes")
        );
    } else {
        print!("{md}");
        println!(
            "\nwrote {}/scaling.md, scaling.csv, scaling.png",
            a.out.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn default_scene() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(DEFAULT_SCENE)
    }

    #[test]
    fn scaling_scene_with_count_n_has_n_spheres() {
        for n in [1_000u64, 1_234, 10_000] {
            let scene = field_scene_with_count(&default_scene(), n).unwrap();
            assert_eq!(scene.spheres.len(), n as usize, "count {n}");
        }
    }

    #[test]
    fn scaling_field_stays_in_front_of_the_camera() {
        // The resized field keeps its near edge where the camera looks, so small N still
        // fill the frame with spheres rather than sky.
        let scene = field_scene_with_count(&default_scene(), 1_000).unwrap();
        let min_z = scene
            .spheres
            .cz
            .iter()
            .copied()
            .fold(f32::INFINITY, f32::min);
        assert!(
            (-502.0..-498.0).contains(&min_z),
            "near edge at z = {min_z}"
        );
    }

    #[test]
    fn thread_counts_are_one_and_two_or_one_and_t() {
        assert_eq!(thread_counts(None), vec![1, 2]);
        assert_eq!(thread_counts(Some(4)), vec![1, 4]);
        assert_eq!(thread_counts(Some(1)), vec![1]);
    }

    #[test]
    fn scaling_outputs_have_one_line_per_row() {
        let row = |spheres, threads| ScalingRow {
            spheres,
            threads,
            build_ms_median: 1.0,
            builds: 3,
            frame_ms_median: 2.0,
            frame_ms_min: 1.5,
            frame_ms_max: 2.5,
            frames: 3,
            rays_per_frame: 100,
            mrays_per_s: 0.05,
            bytes_per_sphere: 40.0,
        };
        let r = ScalingReport {
            scene: "s".into(),
            machine: "m".into(),
            mode: "packet".into(),
            width: 64,
            height: 32,
            max_depth: 5,
            rows: vec![row(1000, 1), row(1000, 2), row(10000, 1), row(10000, 2)],
        };
        assert_eq!(csv(&r).lines().count(), 1 + 4);
        assert_eq!(
            markdown(&r)
                .lines()
                .filter(|l| l.starts_with("| 1"))
                .count(),
            4
        );
        let p = plot(&r);
        assert_eq!(p.series.len(), 4);
        assert!(p.series.iter().all(|s| s.points.len() == 2));
    }
}
