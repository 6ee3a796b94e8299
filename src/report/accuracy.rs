//! `wavetrace accuracy`: speed against error for every knob, against the f64 reference.
//!
//! Per scene, the ground truth is the f64 scalar reference with the accurate defaults at a high
//! depth; each setting changes one knob of the accurate base and is timed, compared and plotted.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Args;
use serde::Serialize;

use crate::accel::{Accel, SphereSearch};
use crate::bvh::BuildParams;
use crate::error::{Error, Result};
use crate::output::metrics::ImageError;
use crate::render::policy::SceneOverrides;
use crate::render::with_threads;
use crate::render::{self, Framebuffer, Mode, Stats};
use crate::report::plot::{Line, Marker, Plot, Series};
use crate::report::table::{self, Align};
use crate::report::timing::{median, ms};
use crate::scene::{ApproxMath, OffsetMode, Scene, Settings, SphereFormula};

#[derive(Args, Debug)]
pub struct AccuracyArgs {
    /// Scene files (TOML).
    #[arg(required = true)]
    pub scenes: Vec<PathBuf>,
    /// Directory for accuracy.md, accuracy.csv and accuracy.png.
    #[arg(long, default_value = "accuracy-out")]
    pub out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Image width in pixels (default: the scene's).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (default: the scene's).
    #[arg(long)]
    pub height: Option<u32>,
    /// Timing rounds at least (the median frame time is reported); all settings are timed in
    /// interleaved rounds after one untimed frame each that gives the image and the ray count,
    /// with more rounds and several frames per round when frames are fast.
    #[arg(long, default_value_t = 3)]
    pub frames: usize,
    /// `max_depth` of the f64 ground truth.
    #[arg(long, default_value_t = 16)]
    pub truth_depth: u32,
    /// Refuse a scene whose estimated memory exceeds this: bytes, or with a binary suffix
    /// (512M, 2G). The memory the machine has available is always a limit.
    #[arg(long, value_name = "SIZE", value_parser = crate::scene::budget::parse_size)]
    pub max_memory: Option<u64>,
}

/// The one knob a setting changes in the accurate base.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Knob {
    /// Nothing: the accurate defaults at the scene's own depth.
    Base,
    Formula(SphereFormula),
    Epsilon(f32),
    Approx(ApproxMath),
    Depth(u32),
    Cutoff(f32),
}

impl Knob {
    pub fn apply(self, s: &mut Settings) {
        match self {
            Knob::Base => {}
            Knob::Formula(f) => s.sphere_formula = f,
            Knob::Epsilon(e) => s.offset = OffsetMode::Epsilon(e),
            Knob::Approx(a) => s.approx_math = a,
            Knob::Depth(d) => s.max_depth = d,
            Knob::Cutoff(c) => s.weight_cutoff = c,
        }
    }
}

/// One measured configuration: a renderer and a knob.
#[derive(Clone, Debug)]
pub struct Setting {
    /// For the table.
    pub name: String,
    /// For the plot's point labels.
    pub short: String,
    pub mode: Mode,
    pub knob: Knob,
}

fn setting(name: &str, short: &str, mode: Mode, knob: Knob) -> Setting {
    Setting {
        name: name.into(),
        short: short.into(),
        mode,
        knob,
    }
}

/// Every setting the report measures, in table order.
pub fn settings() -> Vec<Setting> {
    use Mode::{Packet, Reference, Reference64};
    let mut v = vec![
        setting("packet, accurate defaults", "default", Packet, Knob::Base),
        setting(
            "packet, sphere formula naive",
            "naive",
            Packet,
            Knob::Formula(SphereFormula::Naive),
        ),
    ];
    for (e, s) in [(1e-2, "1e-2"), (1e-4, "1e-4"), (1e-6, "1e-6")] {
        v.push(setting(
            &format!("packet, offset epsilon {s}"),
            &format!("eps {s}"),
            Packet,
            Knob::Epsilon(e),
        ));
    }
    v.push(setting(
        "packet, approx math estimate",
        "estimate",
        Packet,
        Knob::Approx(ApproxMath::Estimate),
    ));
    v.push(setting(
        "packet, approx math estimate-newton",
        "est+newton",
        Packet,
        Knob::Approx(ApproxMath::EstimateNewton),
    ));
    for d in [1, 2, 3, 5, 8] {
        v.push(setting(
            &format!("packet, max depth {d}"),
            &format!("depth {d}"),
            Packet,
            Knob::Depth(d),
        ));
    }
    for c in [0.01f32, 0.05, 0.2] {
        v.push(setting(
            &format!("packet, weight cutoff {c}"),
            &format!("cutoff {c}"),
            Packet,
            Knob::Cutoff(c),
        ));
    }
    v.push(setting("f32 reference", "f32 ref", Reference, Knob::Base));
    v.push(setting(
        "f64 reference, scene depth",
        "f64 ref",
        Reference64,
        Knob::Base,
    ));
    v
}

/// One row of the report.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct Row {
    pub scene: String,
    pub setting: String,
    pub short: String,
    pub mode: String,
    pub max_depth: u32,
    pub frame_ms: f64,
    pub rays: u64,
    pub mrays_per_s: f64,
    pub max_abs: f64,
    pub mean_abs: f64,
    pub psnr: f64,
    pub pixels_off_by_more_than_1: usize,
    pub primary_mismatches: usize,
    pub non_finite: usize,
    /// Not dominated in (faster, lower mean error) by another setting of the same scene.
    pub pareto: bool,
    /// The ground-truth row itself (error 0 by definition; not a setting, not plotted).
    pub truth: bool,
    /// The knob's value is the base's (a depth equal to the scene's): the same configuration as
    /// the accurate defaults, measured again; not plotted and not a Pareto candidate.
    pub same_as_default: bool,
}

/// Per scene: what was rendered and the rows.
#[derive(Serialize, Debug, Clone)]
pub struct SceneReport {
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub spheres: usize,
    pub planes: usize,
    pub scene_depth: u32,
    pub truth_depth: u32,
    /// Knobs the scene file set away from the accurate defaults (reset for the base).
    pub reset_knobs: Vec<String>,
    pub truth_non_finite: usize,
    pub rows: Vec<Row>,
}

/// For each point `(speed, error)`, whether no other point is at least as fast and at least as
/// accurate while strictly better in one of the two. NaN points are never on the front.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<bool> {
    points
        .iter()
        .map(|&(x, y)| {
            !x.is_nan()
                && !y.is_nan()
                && !points
                    .iter()
                    .any(|&(qx, qy)| qx >= x && qy <= y && (qx > x || qy < y))
        })
        .collect()
}

/// Primary-hit ids of `accel` as `mode` computes them (packet ids for the packet path).
fn primary_ids(accel: &Accel, mode: Mode) -> Vec<u32> {
    match mode {
        Mode::Packet => render::packet::primary_ids(accel),
        Mode::Reference => render::reference::primary_ids::<f32>(accel),
        Mode::Reference64 => render::reference::primary_ids::<f64>(accel),
    }
}

/// Pixels whose primary hit, as `mode` computes it on `accel` with its current settings, differs
/// from `truth_ids`, the ground truth's ids on the same accelerator (so that primitive ids name
/// the same primitives).
pub fn primary_mismatches(accel: &Accel, mode: Mode, truth_ids: &[u32]) -> usize {
    let ids = primary_ids(accel, mode);
    assert_eq!(ids.len(), truth_ids.len());
    ids.iter().zip(truth_ids).filter(|(a, b)| a != b).count()
}

/// Each setting renders this long per timing round at least (several frames when frames are
/// fast), and the rounds go on until the slowest setting has been timed `MIN_TIMED_MS`.
const ROUND_MS: f64 = 10.0;
const MIN_TIMED_MS: f64 = 300.0;
/// At most this many frames of one setting per round.
const MAX_REPS: usize = 50;

/// One untimed frame: the image, its stats and a first time in ms.
fn render_once(accel: &Accel, mode: Mode) -> (Framebuffer, Stats, f64) {
    let (fb, stats, time) = crate::report::timing::timed_render(accel, mode);
    (fb, stats, ms(time))
}

/// The median frame time of each job (its settings and renderer, on `accel`), timed in
/// interleaved rounds (every job a few frames per round) so that load from other processes on
/// this shared machine falls on all settings alike rather than on whichever ran during a burst:
/// timed one after the other, settings with identical work differed by 2 to 5x. `first_ms` is
/// each job's untimed frame, which sets how many frames it renders per round.
fn time_interleaved(
    accel: &mut Accel,
    jobs: &[(Settings, Mode)],
    first_ms: &[f64],
    frames: usize,
) -> Vec<f64> {
    let reps: Vec<usize> = first_ms
        .iter()
        .map(|&t| ((ROUND_MS / t.max(1e-3)).ceil() as usize).clamp(1, MAX_REPS))
        .collect();
    let slowest = first_ms.iter().copied().fold(ROUND_MS, f64::max);
    let rounds = frames.max(1).max((MIN_TIMED_MS / slowest).ceil() as usize);
    let mut times = vec![Vec::new(); jobs.len()];
    for _ in 0..rounds {
        for (j, &(settings, mode)) in jobs.iter().enumerate() {
            use_settings(accel, settings);
            for _ in 0..reps[j] {
                let start = std::time::Instant::now();
                let _ = render::render(accel, mode, &|| {});
                times[j].push(ms(start.elapsed()));
            }
        }
    }
    times.iter().map(|t| median(t)).collect()
}

/// Switches `accel` to `settings`: what a fresh build of its scene with them would render. The
/// build (BVH, sphere order, grid) depends on the geometry alone; the settings are read from the
/// scene at render time and, for the kernels, from `kernels`, formed from them at build.
fn use_settings(accel: &mut Accel, settings: Settings) {
    accel.scene.settings = settings;
    accel.kernels = settings.kernels();
}

fn accel_of(scene: Scene) -> Accel {
    Accel::new(scene, SphereSearch::Bvh, BuildParams::default())
}

/// The accurate defaults, keeping what is the scene's and not a knob: depth and background.
fn accurate(s: &Settings) -> Settings {
    Settings {
        max_depth: s.max_depth,
        background: s.background,
        ..Settings::default()
    }
}

fn knobs_away_from_default(s: &Settings) -> Vec<String> {
    let d = Settings::default();
    let mut v = Vec::new();
    if s.sphere_formula != d.sphere_formula {
        v.push(format!("sphere_formula {:?}", s.sphere_formula));
    }
    if s.offset != d.offset {
        v.push(format!("offset {:?}", s.offset));
    }
    if s.approx_math != d.approx_math {
        v.push(format!("approx_math {:?}", s.approx_math));
    }
    if s.weight_cutoff != d.weight_cutoff {
        v.push(format!("weight_cutoff {}", s.weight_cutoff));
    }
    v
}

#[allow(clippy::too_many_arguments)]
fn row(
    scene: &str,
    name: &str,
    short: &str,
    mode: Mode,
    max_depth: u32,
    frame_ms: f64,
    stats: &Stats,
    err: &ImageError,
    mismatches: usize,
) -> Row {
    Row {
        scene: scene.into(),
        setting: name.into(),
        short: short.into(),
        mode: mode.name().into(),
        max_depth,
        frame_ms,
        rays: stats.total_rays(),
        mrays_per_s: stats.total_rays() as f64 / frame_ms / 1e3,
        max_abs: err.max_abs,
        mean_abs: err.mean_abs,
        psnr: err.psnr,
        pixels_off_by_more_than_1: err.pixels_8bit_off_by_more_than_1,
        primary_mismatches: mismatches,
        non_finite: err.non_finite,
        pareto: false,
        truth: false,
        same_as_default: false,
    }
}

/// The load options and overrides of `accuracy`: the image size and the memory limit.
fn overrides(a: &AccuracyArgs) -> SceneOverrides {
    SceneOverrides {
        width: a.width,
        height: a.height,
        max_memory: a.max_memory,
        ..Default::default()
    }
}

/// Renders the ground truth and every setting on one accelerator, switching its settings between
/// renders (`use_settings`): the settings change no part of the build, so one build serves them
/// all, and the peak is one render's, which the loader checks the scene against
/// (`scene::budget::BYTES_PER_SPHERE`). Each setting had its own accelerator before, all 17 and
/// the ground truth's kept alive for the timing rounds. Peak RSS of `/usr/bin/time -v wavetrace
/// accuracy S --frames 1`, S the dense field at 160×90, per sphere between 1k and 300k spheres
/// and between 300k and 600k: 1239 and 1195 B with an accelerator per setting (2.45 GB for 2M
/// spheres, against the budget's 176 B per sphere), 112 and 118 B with one (`render` of the same
/// scenes: 118 and 123 B).
fn measure_scene(path: &Path, a: &AccuracyArgs) -> Result<SceneReport> {
    let scene = overrides(a).load(path)?;
    let name = path.display().to_string();
    let reset_knobs = knobs_away_from_default(&scene.settings);
    let base = accurate(&scene.settings);
    let truth_settings = Settings {
        max_depth: a.truth_depth,
        ..base
    };

    let mut accel = accel_of(scene);
    use_settings(&mut accel, truth_settings);
    let (truth_fb, truth_stats, truth_first) = render_once(&accel, Mode::Reference64);
    let truth_ids = primary_ids(&accel, Mode::Reference64);
    let truth_err = crate::output::metrics::compare(&truth_fb, &truth_fb);
    let mut rows = vec![Row {
        truth: true,
        ..row(
            &name,
            &format!("f64 reference, depth {} (ground truth)", a.truth_depth),
            "truth",
            Mode::Reference64,
            a.truth_depth,
            truth_first,
            &truth_stats,
            &truth_err,
            0,
        )
    }];

    // Images and errors first, one setting at a time (only the numbers are kept); then all
    // settings are timed together.
    let list = settings();
    let mut jobs = vec![(truth_settings, Mode::Reference64)];
    let mut first_ms = vec![truth_first];
    for s in &list {
        let mut settings = base;
        s.knob.apply(&mut settings);
        let same_as_default = s.knob != Knob::Base && s.mode == Mode::Packet && settings == base;
        use_settings(&mut accel, settings);
        let (fb, stats, first) = render_once(&accel, s.mode);
        let err = crate::output::metrics::compare(&fb, &truth_fb);
        drop(fb);
        let mismatches = primary_mismatches(&accel, s.mode, &truth_ids);
        rows.push(Row {
            same_as_default,
            ..row(
                &name,
                &s.name,
                &s.short,
                s.mode,
                settings.max_depth,
                first,
                &stats,
                &err,
                mismatches,
            )
        });
        first_ms.push(first);
        jobs.push((settings, s.mode));
    }
    drop(truth_fb);
    drop(truth_ids);
    errln!(
        "{name}: images compared; timing {} settings",
        list.len() + 1
    );
    let medians = time_interleaved(&mut accel, &jobs, &first_ms, a.frames);
    for (r, m) in rows.iter_mut().zip(medians) {
        r.frame_ms = m;
        r.mrays_per_s = r.rays as f64 / m / 1e3;
        errln!(
            "{name}: {:<44} {:8.2} ms {:8.2} Mrays/s  mean abs {:.3e}",
            r.setting,
            r.frame_ms,
            r.mrays_per_s,
            r.mean_abs
        );
    }
    let candidates: Vec<usize> = (0..rows.len())
        .filter(|&i| !rows[i].truth && !rows[i].same_as_default)
        .collect();
    let points: Vec<(f64, f64)> = candidates
        .iter()
        .map(|&i| (rows[i].mrays_per_s, rows[i].mean_abs))
        .collect();
    for (&i, on) in candidates.iter().zip(pareto_front(&points)) {
        rows[i].pareto = on;
    }
    Ok(SceneReport {
        scene: name,
        width: accel.scene.camera.width,
        height: accel.scene.camera.height,
        spheres: accel.scene.spheres.len(),
        planes: accel.scene.planes.len(),
        scene_depth: base.max_depth,
        truth_depth: a.truth_depth,
        reset_knobs,
        truth_non_finite: truth_err.non_finite,
        rows,
    })
}

fn fmt_psnr(p: f64) -> String {
    if p.is_infinite() {
        "inf".into()
    } else {
        format!("{p:.2}")
    }
}

pub fn markdown(reports: &[SceneReport], machine: &str, threads: usize) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Speed against error\n");
    let _ = writeln!(
        s,
        "Machine: {machine}; {threads} threads. Each setting changes one knob of the accurate defaults \
         at the scene's own depth and is compared with the f64 scalar reference with the accurate \
         defaults at a high depth. Speed: total rays (primary, reflection, shadow) over the median \
         frame time. Error: linear RGB, all channels; PSNR over [0, 1]-clamped linear RGB; \"8-bit > 1\": \
         pixels whose sRGB codes differ by more than 1; \"primary\": pixels whose primary ray hits \
         another primitive than in the ground truth. Pareto: not beaten in both speed and mean error \
         by another setting of the scene; a setting whose knob equals the default (a depth equal to the \
         scene's) is the default configuration measured again and is not a candidate.\n"
    );
    for r in reports {
        let _ = writeln!(s, "## {}\n", r.scene);
        let _ = writeln!(
            s,
            "{}x{}, {} spheres, {} planes; scene depth {}, ground truth depth {}.{}{}\n",
            r.width,
            r.height,
            r.spheres,
            r.planes,
            r.scene_depth,
            r.truth_depth,
            if r.reset_knobs.is_empty() {
                String::new()
            } else {
                format!(
                    " The scene file's knobs {} were reset to the accurate defaults.",
                    r.reset_knobs.join(", ")
                )
            },
            if r.truth_non_finite > 0 {
                format!(
                    " **The ground truth has {} NaN/inf pixels.**",
                    r.truth_non_finite
                )
            } else {
                String::new()
            }
        );
        let columns = [
            ("setting", Align::Left),
            ("depth", Align::Right),
            ("frame ms", Align::Right),
            ("Mrays/s", Align::Right),
            ("max abs", Align::Right),
            ("mean abs", Align::Right),
            ("PSNR dB", Align::Right),
            ("8-bit > 1", Align::Right),
            ("primary", Align::Right),
            ("NaN/inf", Align::Right),
            ("Pareto", Align::Center),
        ];
        let rows: Vec<Vec<String>> = r
            .rows
            .iter()
            .map(|row| {
                vec![
                    row.setting.clone(),
                    row.max_depth.to_string(),
                    format!("{:.2}", row.frame_ms),
                    format!("{:.2}", row.mrays_per_s),
                    format!("{:.2e}", row.max_abs),
                    format!("{:.2e}", row.mean_abs),
                    fmt_psnr(row.psnr),
                    row.pixels_off_by_more_than_1.to_string(),
                    row.primary_mismatches.to_string(),
                    if row.non_finite > 0 {
                        format!("**{}**", row.non_finite)
                    } else {
                        "0".into()
                    },
                    if row.truth {
                        "–"
                    } else if row.same_as_default {
                        "= defaults"
                    } else if row.pareto {
                        "yes"
                    } else {
                        ""
                    }
                    .to_string(),
                ]
            })
            .collect();
        s.push_str(&table::markdown(&columns, &rows));
        let _ = writeln!(s);
    }
    s
}

pub fn csv(reports: &[SceneReport]) -> String {
    let columns = [
        "scene",
        "setting",
        "mode",
        "max_depth",
        "frame_ms",
        "rays",
        "mrays_per_s",
        "max_abs",
        "mean_abs",
        "psnr_db",
        "pixels_8bit_off_by_more_than_1",
        "primary_mismatches",
        "non_finite",
        "pareto",
        "ground_truth",
    ];
    let rows: Vec<Vec<String>> = reports
        .iter()
        .flat_map(|r| &r.rows)
        .map(|row| {
            vec![
                row.scene.clone(),
                row.setting.clone(),
                row.mode.to_string(),
                row.max_depth.to_string(),
                format!("{:.4}", row.frame_ms),
                row.rays.to_string(),
                format!("{:.4}", row.mrays_per_s),
                format!("{:e}", row.max_abs),
                format!("{:e}", row.mean_abs),
                fmt_psnr(row.psnr),
                row.pixels_off_by_more_than_1.to_string(),
                row.primary_mismatches.to_string(),
                row.non_finite.to_string(),
                row.pareto.to_string(),
                row.truth.to_string(),
            ]
        })
        .collect();
    table::csv(&columns, &rows)
}

/// Mean errors of exactly 0 cannot sit on a log axis: they are drawn a decade below the smallest
/// positive error, and their label says "= 0".
fn zero_floor(reports: &[SceneReport]) -> f64 {
    reports
        .iter()
        .flat_map(|r| r.rows.iter())
        .filter(|r| !r.truth && r.mean_abs > 0.0 && r.mean_abs.is_finite())
        .map(|r| r.mean_abs)
        .fold(f64::INFINITY, f64::min)
        .min(1e-6)
        / 10.0
}

/// Speed (x) against mean abs error (y, log); one colour and marker per scene, every point
/// labelled, the Pareto front of each scene dashed and ringed.
pub fn plot(reports: &[SceneReport], machine: &str, threads: usize) -> Plot {
    let mut p = Plot::new(
        format!("Speed against error vs f64 reference ({machine}, {threads} threads)"),
        "Mrays/s (total rays / median frame time)",
        "mean abs error, linear RGB (log)",
    );
    p.log_y = true;
    p.width = 1400;
    p.height = 900;
    let floor = zero_floor(reports);
    let markers = [
        Marker::Circle,
        Marker::Triangle,
        Marker::Square,
        Marker::Cross,
    ];
    for (k, r) in reports.iter().enumerate() {
        let rows: Vec<&Row> = r
            .rows
            .iter()
            .filter(|row| !row.truth && !row.same_as_default)
            .collect();
        let y = |row: &Row| {
            if row.mean_abs > 0.0 {
                row.mean_abs
            } else {
                floor
            }
        };
        let stem = Path::new(&r.scene)
            .file_stem()
            .map_or(r.scene.clone(), |s| s.to_string_lossy().into_owned());
        p.series.push(
            Series::new(
                stem.clone(),
                rows.iter().map(|row| (row.mrays_per_s, y(row))).collect(),
            )
            .line(Line::None)
            .marker(markers[k % markers.len()])
            .color(k)
            .labels(
                rows.iter()
                    .map(|row| {
                        if row.mean_abs == 0.0 {
                            format!("{} (= 0)", row.short)
                        } else {
                            row.short.clone()
                        }
                    })
                    .collect(),
            ),
        );
        let mut front: Vec<(f64, f64)> = rows
            .iter()
            .filter(|row| row.pareto)
            .map(|row| (row.mrays_per_s, y(row)))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        p.series.push(
            Series::new(format!("Pareto front, {stem}"), front)
                .line(Line::Dashed)
                .marker(Marker::Ring)
                .color(k),
        );
    }
    p
}

pub fn run(a: &AccuracyArgs) -> Result<()> {
    if a.frames == 0 || a.frames > 1000 {
        return Err(Error::input(format!(
            "--frames {}: must be between 1 and 1000",
            a.frames
        )));
    }
    if a.truth_depth as usize >= render::stats::MAX_WAVES {
        return Err(Error::input(format!(
            "--truth-depth {}: must be at most {}",
            a.truth_depth,
            render::stats::MAX_WAVES - 1
        )));
    }
    // Bad scenes, flags, an unwritable --out or one whose files would overwrite a scene's
    // input fail before any rendering.
    let files = ["accuracy.md", "accuracy.csv", "accuracy.png"].map(|f| a.out.join(f));
    let outputs = files.each_ref().map(PathBuf::as_path);
    for path in &a.scenes {
        overrides(a).load_writing(path, &outputs)?;
    }
    crate::report::prepare_out_dir(&a.out)?;
    let machine = crate::report::machine_name();
    let (reports, threads) = with_threads(a.threads, || {
        let reports = a
            .scenes
            .iter()
            .map(|p| measure_scene(p, a))
            .collect::<Result<Vec<_>>>()?;
        Ok((reports, rayon::current_num_threads()))
    })?;
    let md = markdown(&reports, &machine, threads);
    let png = crate::report::plot::png(&plot(&reports, &machine, threads))?;
    let [md_file, csv_file, png_file] = files;
    crate::output::image::write_all_atomic(&[
        (md_file, md.as_bytes()),
        (csv_file, csv(&reports).as_bytes()),
        (png_file, &png),
    ])?;
    out!("{md}");
    outln!(
        "wrote {}/accuracy.md, accuracy.csv, accuracy.png",
        a.out.display()
    );
    let bad: Vec<String> = reports
        .iter()
        .flat_map(|r| r.rows.iter())
        .filter(|row| row.non_finite > 0)
        .map(|row| format!("{}: {} ({} pixels)", row.scene, row.setting, row.non_finite))
        .collect();
    if bad.is_empty() {
        Ok(())
    } else {
        Err(Error::Check(format!(
            "NaN or inf pixels in: {}",
            bad.join("; ")
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_exactly_the_undominated_points() {
        // (speed, error): higher speed and lower error are better.
        let pts = [
            (10.0, 1e-3), // 0: front, the fastest
            (5.0, 1e-5),  // 1: front
            (4.0, 1e-4),  // 2: dominated by 1 (slower and worse)
            (8.0, 1e-4),  // 3: front, between 0 and 1
            (8.0, 2e-4),  // 4: dominated by 3 (as fast, worse)
            (1.0, 1e-7),  // 5: front, the most accurate
            (10.0, 1e-3), // 6: a duplicate of 0: neither dominates the other
            (9.0, f64::NAN),
        ];
        let front = pareto_front(&pts);
        assert_eq!(
            front,
            vec![true, true, false, true, false, true, true, false]
        );
    }

    #[test]
    fn pareto_front_of_one_point_is_that_point() {
        assert_eq!(pareto_front(&[(1.0, 0.0)]), vec![true]);
        assert!(pareto_front(&[]).is_empty());
    }

    #[test]
    fn every_knob_is_measured_once_and_only_references_leave_packet_mode() {
        let s = settings();
        assert_eq!(s.len(), 17);
        let mut names: Vec<&str> = s.iter().map(|x| x.name.as_str()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), s.len(), "duplicate setting names");
        assert_eq!(s.iter().filter(|x| x.mode != Mode::Packet).count(), 2);
        let mut st = Settings::default();
        Knob::Epsilon(1e-2).apply(&mut st);
        assert_eq!(st.offset, OffsetMode::Epsilon(1e-2));
        Knob::Depth(3).apply(&mut st);
        assert_eq!(st.max_depth, 3);
    }

    fn whitted() -> Scene {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/whitted.toml");
        let mut scene = crate::scene::load(&path).unwrap();
        scene.camera.width = 48;
        scene.camera.height = 32;
        scene
    }

    #[test]
    fn primary_mismatches_are_zero_for_the_same_settings() {
        let accel = accel_of(whitted());
        let ids = primary_ids(&accel, Mode::Reference64);
        assert_eq!(primary_mismatches(&accel, Mode::Reference64, &ids), 0);
    }

    #[test]
    fn primary_mismatches_count_every_differing_pixel() {
        let accel = accel_of(whitted());
        let mut ids = primary_ids(&accel, Mode::Reference64);
        let n = ids.len();
        ids[0] ^= 1;
        ids[n - 1] = crate::scene::prim_id::MISS ^ 1;
        assert_eq!(primary_mismatches(&accel, Mode::Reference64, &ids), 2);
    }

    /// The dense field at 20k spheres and 40×24: a scene the packet queries walk a grid in.
    fn small_dense_field() -> Scene {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
        let text = std::fs::read_to_string(dir.join("dense_field_100k.toml")).unwrap();
        let text = text.replace("count = 100000", "count = 20000");
        let mut scene = crate::scene::load_str(&text, "dense.toml", &dir).unwrap();
        scene.camera.width = 40;
        scene.camera.height = 24;
        scene
    }

    /// The report renders every setting on one accelerator whose settings it switches: each
    /// image, ray count and primary-hit id must be what an accelerator built for that setting
    /// alone gives (as the report measured before it shared one).
    #[test]
    fn switching_settings_renders_what_a_fresh_build_renders() {
        let dense = small_dense_field();
        assert!(accel_of(dense.clone()).sphere_grid.is_some(), "no grid");
        for scene in [whitted(), dense] {
            switching_settings_matches_fresh_builds(scene);
        }
    }

    fn switching_settings_matches_fresh_builds(scene: Scene) {
        let base = accurate(&scene.settings);
        let mut all = vec![(
            Settings {
                max_depth: 16,
                ..base
            },
            Mode::Reference64,
        )];
        for s in settings() {
            let mut st = base;
            s.knob.apply(&mut st);
            all.push((st, s.mode));
        }
        let mut shared = accel_of(scene.clone());
        // Every setting, then every setting again after the others: nothing is left behind.
        for &(st, mode) in all.iter().chain(all.iter().rev()) {
            let mut sc = scene.clone();
            sc.settings = st;
            let fresh = accel_of(sc);
            use_settings(&mut shared, st);
            let (want, want_stats) = render::render(&fresh, mode, &|| {});
            let (got, got_stats) = render::render(&shared, mode, &|| {});
            let bits = |fb: &Framebuffer| -> Vec<[u32; 3]> {
                fb.pixels.iter().map(|p| p.map(f32::to_bits)).collect()
            };
            assert_eq!(bits(&got), bits(&want), "{st:?} {mode:?}");
            assert_eq!(got_stats.total_rays(), want_stats.total_rays(), "{st:?}");
            assert_eq!(primary_ids(&shared, mode), primary_ids(&fresh, mode));
        }
    }

    #[test]
    fn zero_error_points_sit_below_every_positive_error() {
        let mk = |mean_abs| Row {
            scene: "s".into(),
            setting: "x".into(),
            short: "x".into(),
            mode: "packet".into(),
            max_depth: 5,
            frame_ms: 1.0,
            rays: 1,
            mrays_per_s: 1.0,
            max_abs: mean_abs,
            mean_abs,
            psnr: 1.0,
            pixels_off_by_more_than_1: 0,
            primary_mismatches: 0,
            non_finite: 0,
            pareto: false,
            truth: false,
            same_as_default: false,
        };
        let r = SceneReport {
            scene: "s".into(),
            width: 1,
            height: 1,
            spheres: 0,
            planes: 0,
            scene_depth: 5,
            truth_depth: 16,
            reset_knobs: vec![],
            truth_non_finite: 0,
            rows: vec![mk(0.0), mk(3e-4), mk(2e-8)],
        };
        let f = zero_floor(std::slice::from_ref(&r));
        assert!(f > 0.0 && f < 2e-8, "floor {f}");
    }
}
