//! `wavetrace bench --scaling`: build and frame time over 1e3..1e6 field spheres, 1 and 2 threads,
//! written as a markdown table, a CSV and a log-log plot into the `--out` directory.

use std::fmt::Write as _;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::error::{Error, Result};
use crate::render::policy::SceneOverrides;
use crate::render::with_threads;
use crate::report::bench::{BenchArgs, timed_builds};
use crate::report::plot::{Line, Marker, Plot, Series};
use crate::report::table::{self, Align};
use crate::report::timing::{median, time_frames};
use crate::report::{machine_name, prepare_out_dir};
use crate::scene::Scene;
use crate::scene::budget;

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

/// The scene file of the study, read once through the guarded reader every command loads through
/// (`scene::read_input_file`: a regular file, its size checked against the memory budget first),
/// with its first generator, which must be a field, located in the user's text.
///
/// Each size of the study is the user's text with that generator's `count` (and `center`)
/// replaced in place, loaded with the budget checks of `scene::load::load_with`. Every line up
/// to the generator's `count` stays where the user wrote it, and the text with the count alone
/// replaced (every line in place) is loaded first, so errors name the user's lines. (The study
/// used to read the file with a plain `read_to_string`, which read `/dev/zero` until memory ran
/// out and waited on a FIFO forever, and to re-serialize it with the keys injected, so that a
/// grid's error was `unknown field 'center'` at a line of the copy.)
pub struct FieldSource {
    name: String,
    text: String,
    base: PathBuf,
    /// The byte range of the first generator's `count` value in `text`.
    count: Range<usize>,
    /// The byte range of its `center` value, where it has one.
    center: Option<Range<usize>>,
    /// Whether the generator is an inline table (`generators = [{ ... }]`), where an added key
    /// follows a comma rather than a newline.
    inline: bool,
    spacing: f64,
}

/// The keys of a generator `FieldSource` reads; the file's parse has checked the rest.
#[derive(Deserialize)]
struct GeneratorHead {
    kind: String,
    count: Option<Spanned<toml::Value>>,
    center: Option<Spanned<toml::Value>>,
    spacing: Option<f64>,
}

#[derive(Deserialize)]
struct GeneratorsHead {
    #[serde(default)]
    generators: Vec<Spanned<GeneratorHead>>,
}

impl FieldSource {
    /// Reads `path` as `scene::load::load_with` does (`load::read_scene_text`: a non-regular
    /// file is refused, and one whose parse cannot fit the budget is refused before it is read);
    /// then checks its syntax and types, and finds its first generator.
    /// `outputs`: the files the study will write, refused when one is the scene or a file it
    /// reads, as `load_with` refuses them.
    pub fn read(path: &Path, max_memory: Option<u64>, outputs: &[&Path]) -> Result<FieldSource> {
        let name = path.display().to_string();
        crate::scene::load::refuse_overwriting_scene(outputs, path)?;
        let text = crate::scene::load::read_scene_text(path, max_memory)?;
        // The first generator's kind before the rest: a grid with a field's keys is refused for
        // being a grid. Then syntax and types, located in the user's text.
        let head = toml::from_str::<GeneratorsHead>(&text);
        let needs = "bench --scaling needs a scene whose first generator is a field";
        let first_kind = |h: &GeneratorsHead| {
            h.generators
                .first()
                .map(|g| (g.span(), g.get_ref().kind.clone()))
        };
        if let Some((span, kind)) = head.as_ref().ok().and_then(first_kind)
            && kind != "field"
        {
            let (line, col) = crate::scene::file::line_col(&text, span.start);
            return Err(Error::input(format!(
                "{name}:{line}:{col}: {needs}; {name}'s first generator is a {kind}"
            )));
        }
        let parsed = crate::scene::file::parse(&text, &name)?;
        let base = path.parent().unwrap_or(Path::new(""));
        crate::scene::load::refuse_overwriting_inputs(outputs, &parsed, base)?;
        let head = head.map_err(|e| Error::input(format!("{name}: {}", e.message())))?;
        let Some(first) = head.generators.into_iter().next() else {
            return Err(Error::input(format!(
                "{name}: {needs}; {name} has no [[generators]]"
            )));
        };
        let span = first.span();
        let (line, col) = crate::scene::file::line_col(&text, span.start);
        let g = first.into_inner();
        // A field's `count` is required: the parse above has checked that it is there.
        let count = g
            .count
            .ok_or_else(|| Error::input(format!("{name}:{line}:{col}: the field has no count")))?
            .span();
        Ok(FieldSource {
            inline: text[span.start..].starts_with('{'),
            base: base.to_path_buf(),
            count,
            center: g.center.map(|c| c.span()),
            spacing: g.spacing.unwrap_or(1.0),
            name,
            text,
        })
    }

    /// The text with the first generator's count set to `count` and, with `center`, its centre,
    /// each value replaced where it stands (a centre the user did not write is added after the
    /// count).
    fn text_with(&self, count: u64, center: Option<[f64; 2]>) -> String {
        let mut edits = vec![(self.count.clone(), count.to_string())];
        if let Some([x, z]) = center {
            let value = format!("[{x:?}, {z:?}]");
            match &self.center {
                Some(r) => edits.push((r.clone(), value)),
                None => {
                    let sep = if self.inline { ", " } else { "\n" };
                    let at = self.count.end;
                    edits.push((at..at, format!("{sep}center = {value}")));
                }
            }
        }
        edits.sort_by_key(|(r, _)| std::cmp::Reverse(r.start));
        let mut text = self.text.clone();
        for (r, value) in edits {
            text.replace_range(r, &value);
        }
        text
    }

    /// The centre that keeps the near edge of a field of `count` spheres where the camera looks
    /// (z = −500 for spacing 1), as the study's default scene places its million.
    fn center_for(&self, count: u64) -> Result<[f64; 2]> {
        let side = (count as f64).sqrt().ceil() * self.spacing;
        let center = [0.0, -500.0 * self.spacing + side / 2.0];
        if !center[1].is_finite() {
            return Err(Error::input(format!(
                "{}: bench --scaling cannot place a field of spacing {}: its centre is not finite",
                self.name, self.spacing
            )));
        }
        Ok(center)
    }

    /// Parses `text`, refuses it when its estimate exceeds the budget (`load::check_parsed`, as
    /// `load_with` does: the image size is the overridden one, `(width, height)`), and returns
    /// what was parsed.
    fn checked<'a>(
        &'a self,
        text: &'a str,
        (width, height): (Option<u32>, Option<u32>),
        max_memory: Option<u64>,
    ) -> Result<crate::scene::file::Parsed<'a>> {
        let parsed = crate::scene::file::parse(text, &self.name)?;
        let sizes = (width, height);
        crate::scene::load::check_parsed(&self.name, &parsed, &self.base, sizes, max_memory)?;
        Ok(parsed)
    }

    /// Refuses the study before anything is timed when its field at `count` spheres cannot fit
    /// the budget at the `width`×`height` it will be rendered at.
    pub fn check(
        &self,
        count: u64,
        width: u32,
        height: u32,
        max_memory: Option<u64>,
    ) -> Result<()> {
        let text = self.text_with(count, Some(self.center_for(count)?));
        self.checked(&text, (Some(width), Some(height)), max_memory)
            .map(drop)
    }

    /// The scene with the first generator's count set to `count` and its centre moved to keep
    /// the near edge in front of the camera (`resize`), or left where the user put it; with the
    /// overrides applied and the camera fitted where they or the file ask, as `render` loads.
    pub fn scene(&self, count: u64, overrides: &SceneOverrides, resize: bool) -> Result<Scene> {
        let center = resize.then(|| self.center_for(count)).transpose()?;
        let text = self.text_with(count, center);
        // The pixels are counted once the overrides' image size is known to be in range.
        let parsed = self.checked(&text, (None, None), overrides.max_memory)?;
        let mut scene = parsed.build(&self.base, overrides.max_memory)?;
        overrides.apply(&mut scene)?;
        budget::check_scene_memory(&self.name, &scene, overrides.max_memory)?;
        if scene.camera.fit {
            crate::render::camera::fit(&mut scene)
                .map_err(|e| Error::input(format!("{}: camera: {e}", self.name)))?;
        }
        Ok(scene)
    }
}

/// Refuses the bench flags the study does not honour, rather than ignoring them.
fn refuse_unused_flags(a: &BenchArgs) -> Result<()> {
    if let Some(n) = a.orbit {
        return Err(Error::input(format!(
            "--orbit {n}: bench --scaling times a fixed camera at each sphere count and does not \
             orbit; run `bench SCENE --orbit {n}` without --scaling"
        )));
    }
    Ok(())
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
    refuse_unused_flags(a)?;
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
    // Fail on a bad scene, a bad override, a study larger than the budget or an unwritable
    // --out before any timing. The probe is the user's scene with only the count changed, so
    // its errors name the user's lines.
    let files = ["scaling.md", "scaling.csv", "scaling.png"].map(|f| a.out.join(f));
    let outputs = files.each_ref().map(PathBuf::as_path);
    let source = FieldSource::read(&path, a.overrides.max_memory, &outputs)?;
    let probe = source.scene(COUNTS[0], &a.overrides, false)?;
    let largest = *COUNTS.last().expect("counts");
    let (w, h) = (probe.camera.width, probe.camera.height);
    source.check(largest, w, h, a.overrides.max_memory)?;
    with_threads(threads.last().copied(), || Ok(()))?;
    prepare_out_dir(&a.out)?;

    let mut rows = Vec::new();
    for &n in &COUNTS {
        let scene = source.scene(n, &a.overrides, true)?;
        for &t in &threads {
            let row = with_threads(Some(t), || Ok(measure(&scene, a)))?;
            errln!(
                "N = {:>7}, {t} thread(s): build {:8.1} ms, frame {:8.1} ms",
                row.spheres,
                row.build_ms_median,
                row.frame_ms_median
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
    let [md_file, csv_file, png_file] = files;
    crate::output::image::write_all_atomic(&[
        (md_file, md.as_bytes()),
        (csv_file, csv(&report).as_bytes()),
        (png_file, &png),
    ])?;
    if a.json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&report).expect("report serializes")
        );
    } else {
        out!("{md}");
        outln!(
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

    fn resized(path: &Path, n: u64) -> Scene {
        let source = FieldSource::read(path, None, &[]).unwrap();
        source.scene(n, &SceneOverrides::default(), true).unwrap()
    }

    fn min_z(scene: &Scene) -> f32 {
        scene
            .spheres
            .cz
            .iter()
            .copied()
            .fold(f32::INFINITY, f32::min)
    }

    /// A small field scene: the generator opens on line 12, its count on line 14.
    const FIELD: &str = "[camera]
position = [0.0, 8.0, -505.0]
look_at = [0.0, 0.0, -470.0]
vfov = 40.0
width = 32
height = 18

[[materials]]
kind = \"diffuse\"
color = [0.5, 0.5, 0.5]

[[generators]]
kind = \"field\"
count = 1_000_000 # the headline size
spacing = 1.0
mirror_fraction = 0.0
diffuse_materials = [0]

[[lights]]
position = [0.0, 50.0, -470.0]
intensity = 2500.0
";

    fn write(test: &str, text: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("wavetrace-scaling-{}-{test}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.toml");
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn scaling_scene_with_count_n_has_n_spheres() {
        for n in [1_000u64, 1_234, 10_000] {
            let scene = resized(&default_scene(), n);
            assert_eq!(scene.spheres.len(), n as usize, "count {n}");
        }
    }

    #[test]
    fn scaling_field_stays_in_front_of_the_camera() {
        // The resized field keeps its near edge where the camera looks, so small N still
        // fill the frame with spheres rather than sky.
        let z = min_z(&resized(&default_scene(), 1_000));
        assert!((-502.0..-498.0).contains(&z), "near edge at z = {z}");
    }

    #[test]
    fn the_count_is_replaced_where_it_stands_and_no_line_moves() {
        let path = write("lines", FIELD);
        let source = FieldSource::read(&path, None, &[]).unwrap();
        let text = source.text_with(1000, None);
        let (a, b): (Vec<&str>, Vec<&str>) = (FIELD.lines().collect(), text.lines().collect());
        assert_eq!(a.len(), b.len());
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            if k == 13 {
                assert_eq!(*y, "count = 1000 # the headline size");
            } else {
                assert_eq!(x, y, "line {}", k + 1);
            }
        }
        // With a centre added, every line up to the count's stays too.
        let text = source.text_with(1000, Some([0.0, -484.0]));
        assert_eq!(text.lines().nth(13), Some("count = 1000"));
        assert_eq!(
            text.lines().nth(14),
            Some("center = [0.0, -484.0] # the headline size")
        );
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn a_written_centre_an_inline_table_and_an_integer_spacing_are_resized() {
        let cases = [
            // The user's centre is replaced.
            FIELD.replace("spacing = 1.0", "spacing = 1.0\ncenter = [3.0, 4.0]"),
            // An inline table (top-level keys come before the tables) gets its centre after a
            // comma.
            format!(
                "generators = [{{ kind = \"field\", count = 7, mirror_fraction = 0.0, \
                 diffuse_materials = [0] }}]\n{}",
                FIELD.replace(
                    "[[generators]]\nkind = \"field\"\ncount = 1_000_000 # the headline size\n\
                     spacing = 1.0\nmirror_fraction = 0.0\ndiffuse_materials = [0]\n",
                    "",
                )
            ),
        ];
        for (k, text) in cases.iter().enumerate() {
            let path = write(&format!("forms{k}"), text);
            let scene = resized(&path, 1_000);
            assert_eq!(scene.spheres.len(), 1_000, "{text}");
            let z = min_z(&scene);
            assert!(
                (-502.0..-498.0).contains(&z),
                "case {k}: near edge at z = {z}"
            );
            std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
        }
        // `spacing = 2`, an integer, is the spacing 2.0 the loader reads: the near edge at −1000.
        let path = write("spacing", &FIELD.replace("spacing = 1.0", "spacing = 2"));
        let z = min_z(&resized(&path, 1_000));
        assert!((-1004.0..-996.0).contains(&z), "near edge at z = {z}");
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn fit_is_honoured_as_render_honours_it() {
        let path = write("fit", FIELD);
        let source = FieldSource::read(&path, None, &[]).unwrap();
        let plain = source
            .scene(1_000, &SceneOverrides::default(), true)
            .unwrap();
        let fit = SceneOverrides {
            fit: true,
            ..Default::default()
        };
        let fitted = source.scene(1_000, &fit, true).unwrap();
        assert_ne!(plain.camera.position, fitted.camera.position);
        // The camera `fit` gives the same scene, as render fits it after the overrides.
        let mut want = plain.clone();
        want.camera.fit = true;
        crate::render::camera::fit(&mut want).unwrap();
        assert_eq!(fitted.camera.position, want.camera.position);
        assert_eq!(fitted.camera.look_at, want.camera.look_at);
        assert!(!fitted.camera.fit);
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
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
