//! Resource limits checked before anything big is allocated: the memory a scene and its render
//! need, estimated from the scene text before loading and counted exactly after, against the
//! memory available and the `--max-memory` cap. The one per-sphere figure lives here.

use std::path::{Component, Path, PathBuf};

use crate::error::{Error, Result};
use crate::scene::generate::available_memory_bytes;
use crate::scene::{Scene, prim_id};

/// Peak bytes one sphere costs a render, conservatively; the peak is during the BVH build:
/// - 20 B of SoA scene data: `cx, cy, cz, r` as 4 × f32 plus a u32 material;
/// - 24 B: the sphere's box (`Aabb`, 6 × f32), alive for the whole build;
/// - 64 B: the sparse build array of 2n − 1 nodes of 32 B;
/// - 64 B: the compacted nodes, up to 2n − 1 (leaves average about one sphere: the million-sphere
///   field has 1.93 M nodes), in a `Vec` grown from capacity n, so up to 2n × 32 B;
/// - 4 B: the leaf-order permutation.
///
/// The 32 B `PrimRef` per sphere is dropped before the compacted nodes exist, so it is not in the
/// peak. Measured with `/usr/bin/time -v wavetrace info`: peak RSS grows by 163 B per sphere
/// between a 1 M and a 4 M field, below this figure.
pub const BYTES_PER_SPHERE: u64 = 20 + 24 + 64 + 64 + 4; // 176 bytes per sphere

/// Peak bytes one triangle costs a render, conservatively, in the manner of
/// [`BYTES_PER_SPHERE`]:
/// - 16 B of faces (`v0, v1, v2` and the mesh id as u32);
/// - 48 B of vertices: a closed mesh has about half a vertex per face, at 24 B of position and
///   normal each, and the loader holds an f64 copy (48 B per vertex) while it builds them;
/// - 24 B of box, 64 + 64 B of build and compacted nodes, 4 B of permutation, as for spheres.
///
/// Not measured yet; an estimate from the data layout.
pub const BYTES_PER_TRIANGLE: u64 = 16 + 48 + 24 + 64 + 64 + 4; // 220 bytes per triangle

/// Before an OBJ file is read, its triangles are estimated as its size over this: a face line
/// (`f 1 2 3`) and half a vertex line (`v x y z`) take at least this many bytes in practice.
pub const OBJ_BYTES_PER_TRIANGLE: u64 = 16;

/// The most triangles a fuzz input may ask to generate.
pub const MAX_FUZZ_TRIANGLES: u64 = 100_000;

/// Bytes per pixel of the heaviest command, `compare`: two linear f32 RGB framebuffers (24 B), the
/// two primary-hit id buffers of the mismatch count (8 B), the 8-bit heatmap (3 B), and its PNG
/// encoding (at most about 1 B per pixel beyond the raw 3 B after filtering, rounded up to 1 B).
pub const BYTES_PER_PIXEL: u64 = 24 + 8 + 3 + 1; // 36 bytes per pixel

/// Bytes one render of `count` spheres needs at peak (see [`BYTES_PER_SPHERE`]).
pub fn estimate_sphere_bytes(count: u64) -> u64 {
    count.saturating_mul(BYTES_PER_SPHERE)
}

/// A sphere list's text is read whole; the parser assumes at least this many bytes per sphere line
/// (`sphere_list` reserves `len / 24` spheres per piece), so this is the estimate before parsing.
pub const SPHERE_LIST_BYTES_PER_LINE: u64 = 24;

/// The most spheres a fuzz input may ask to generate. More load legitimately (the headline scene
/// has a million), but take seconds, which would hide real bugs behind fuzzer timeouts.
pub const MAX_FUZZ_SPHERES: u64 = 100_000;

/// What a scene will cost, counted or estimated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Estimate {
    /// Spheres: inline, generated, and (before loading) estimated from sphere-list sizes.
    pub spheres: u64,
    /// Bytes of sphere-list text, held while it is parsed.
    pub list_bytes: u64,
    /// Triangles: generated exactly, and (before loading) estimated from OBJ file sizes.
    pub triangles: u64,
    pub pixels: u64,
}

impl Estimate {
    /// Exact, from a loaded scene.
    pub fn of_scene(scene: &Scene) -> Estimate {
        Estimate {
            spheres: scene.spheres.len() as u64,
            list_bytes: 0,
            triangles: scene.triangles.len() as u64,
            pixels: scene.camera.width as u64 * scene.camera.height as u64,
        }
    }

    pub fn bytes(&self) -> u64 {
        estimate_sphere_bytes(self.spheres)
            .saturating_add(self.list_bytes)
            .saturating_add(self.triangles.saturating_mul(BYTES_PER_TRIANGLE))
            .saturating_add(self.pixels.saturating_mul(BYTES_PER_PIXEL))
    }

    fn describe(&self) -> String {
        let mut parts = vec![format!("{} spheres × {BYTES_PER_SPHERE} B", self.spheres)];
        if self.list_bytes > 0 {
            parts.push(format!(
                "{} of sphere-list text",
                format_bytes(self.list_bytes)
            ));
        }
        if self.triangles > 0 {
            parts.push(format!(
                "{} triangles × {BYTES_PER_TRIANGLE} B",
                self.triangles
            ));
        }
        parts.push(format!("{} pixels × {BYTES_PER_PIXEL} B", self.pixels));
        parts.join(" + ")
    }
}

/// The scene text as a generic TOML table, or `None` when it does not parse (the loader will then
/// report the syntax error with its location).
fn table(text: &str) -> Option<toml::Table> {
    text.parse::<toml::Table>().ok()
}

fn array<'a>(t: &'a toml::Table, key: &str) -> &'a [toml::Value] {
    t.get(key)
        .and_then(|v| v.as_array())
        .map_or(&[], |a| a.as_slice())
}

fn non_negative_int(v: Option<&toml::Value>) -> u64 {
    v.and_then(|v| v.as_integer())
        .map_or(0, |i| u64::try_from(i).unwrap_or(0))
}

/// Spheres the generators and inline spheres of `t` ask for. Values the loader will reject count
/// as nothing: this only has to be right for scenes that load.
fn planned_spheres(t: &toml::Table) -> u64 {
    let mut n = array(t, "spheres").len() as u64;
    for g in array(t, "generators") {
        let Some(g) = g.as_table() else { continue };
        let count = match g.get("kind").and_then(|k| k.as_str()) {
            Some("field") => non_negative_int(g.get("count")),
            Some("grid") => {
                let counts = g.get("counts").and_then(|c| c.as_array());
                counts.map_or(0, |c| {
                    c.iter()
                        .map(|v| non_negative_int(Some(v)))
                        .fold(1u64, u64::saturating_mul)
                })
            }
            _ => 0,
        };
        n = n.saturating_add(count);
    }
    n
}

/// The generator with the largest sphere count, named as the loader names it
/// (`generators[0] (field)`), for messages.
fn largest_generator(t: &toml::Table) -> Option<(String, u64)> {
    let mut best: Option<(String, u64)> = None;
    for (i, g) in array(t, "generators").iter().enumerate() {
        let Some(g) = g.as_table() else { continue };
        let kind = g.get("kind").and_then(|k| k.as_str()).unwrap_or("?");
        let single = toml::Table::from_iter([(
            "generators".to_string(),
            toml::Value::Array(vec![toml::Value::Table(g.clone())]),
        )]);
        let n = planned_spheres(&single);
        if best.as_ref().is_none_or(|(_, b)| n > *b) {
            best = Some((format!("generators[{i}] ({kind}): count {n}"), n));
        }
    }
    best
}

/// Triangles the procedural `[[meshes]]` of `t` ask for (values the loader rejects count as
/// nothing), and the `obj` paths, as written.
fn planned_meshes(t: &toml::Table) -> (u64, Vec<PathBuf>) {
    let mut n = 0u64;
    let mut objs = Vec::new();
    for m in array(t, "meshes") {
        let Some(m) = m.as_table() else { continue };
        if let Some(p) = m.get("obj").and_then(|p| p.as_str()) {
            objs.push(PathBuf::from(p));
        }
        let int_or = |k: &str, d: u64| m.get(k).map_or(d, |v| non_negative_int(Some(v)));
        let count = match m.get("kind").and_then(|k| k.as_str()) {
            Some("icosphere") => {
                let s = int_or("subdivisions", 0);
                if s <= crate::scene::mesh::MAX_ICOSPHERE_SUBDIVISIONS as u64 {
                    20 << (2 * s)
                } else {
                    0
                }
            }
            Some("torus") => 2u64
                .saturating_mul(int_or("segments", 32))
                .saturating_mul(int_or("rings", 16)),
            _ => 0,
        };
        n = n.saturating_add(count);
    }
    (n, objs)
}

/// Whether `p` stays inside the base directory (no root, no `..`).
fn is_inside(p: &Path) -> bool {
    p.components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
}

/// The `path` of every `[[sphere_lists]]` entry, as written.
fn sphere_list_paths(t: &toml::Table) -> Vec<PathBuf> {
    array(t, "sphere_lists")
        .iter()
        .filter_map(|l| l.as_table()?.get("path")?.as_str().map(PathBuf::from))
        .collect()
}

/// Estimates a scene's cost from its text before anything is generated or read: inline and
/// generated spheres exactly, sphere lists from their file sizes. `None` when the text is not TOML.
pub fn estimate_scene_text(text: &str, base_dir: &Path) -> Option<Estimate> {
    let t = table(text)?;
    let list_bytes = sphere_list_paths(&t)
        .iter()
        .filter_map(|p| std::fs::metadata(base_dir.join(p)).ok())
        .fold(0u64, |sum, m| sum.saturating_add(m.len()));
    let camera = t.get("camera").and_then(|c| c.as_table());
    let side = |k: &str| non_negative_int(camera.and_then(|c| c.get(k)));
    let (generated, objs) = planned_meshes(&t);
    let obj_bytes = objs
        .iter()
        .filter_map(|p| std::fs::metadata(base_dir.join(p)).ok())
        .fold(0u64, |sum, m| sum.saturating_add(m.len()));
    Some(Estimate {
        spheres: planned_spheres(&t).saturating_add(list_bytes / SPHERE_LIST_BYTES_PER_LINE),
        list_bytes,
        triangles: generated.saturating_add(obj_bytes / OBJ_BYTES_PER_TRIANGLE),
        pixels: side("width").saturating_mul(side("height")),
    })
}

/// Whether a fuzz input is safe to load quickly: it generates at most [`MAX_FUZZ_SPHERES`]
/// spheres unless it asks for more than a primitive id can name (which the loader must refuse
/// before allocating), and it names no sphere list outside the base directory (so the fuzzer
/// cannot read `/dev/zero` or the machine's files). Used by `fuzz/` and its regression test.
pub fn fuzz_input_is_bounded(text: &str) -> bool {
    let Some(t) = table(text) else { return true };
    let n = planned_spheres(&t);
    if n > MAX_FUZZ_SPHERES && n <= prim_id::MAX_INDEX as u64 {
        return false;
    }
    let (triangles, objs) = planned_meshes(&t);
    if triangles > MAX_FUZZ_TRIANGLES {
        return false;
    }
    sphere_list_paths(&t).iter().all(|p| is_inside(p)) && objs.iter().all(|p| is_inside(p))
}

/// Binary units, as `--max-memory` reads them.
pub fn format_bytes(b: u64) -> String {
    const KIB: f64 = 1024.0;
    let f = b as f64;
    if f >= KIB * KIB * KIB {
        format!("{:.1} GiB", f / (KIB * KIB * KIB))
    } else if f >= KIB * KIB {
        format!("{:.1} MiB", f / (KIB * KIB))
    } else if f >= KIB {
        format!("{:.1} KiB", f / KIB)
    } else {
        format!("{b} B")
    }
}

/// Parses a size for `--max-memory`: plain bytes (`1000000`), or a number with a binary suffix
/// `K`, `M`, `G` or `T` (`512M`, `2G`, `1.5G`), optionally followed by `B` or `iB`.
pub fn parse_size(s: &str) -> std::result::Result<u64, String> {
    let lower = s.trim().to_ascii_lowercase();
    let (body, needs_unit) = if let Some(b) = lower.strip_suffix("ib") {
        (b, true)
    } else if let Some(b) = lower.strip_suffix('b') {
        (b, false)
    } else {
        (lower.as_str(), false)
    };
    let cut = &body[..body.len().saturating_sub(1)];
    let (number, scale) = match body.as_bytes().last() {
        Some(b'k') => (cut, 1u64 << 10),
        Some(b'm') => (cut, 1 << 20),
        Some(b'g') => (cut, 1 << 30),
        Some(b't') => (cut, 1 << 40),
        _ if needs_unit => return Err(bad_size(s)),
        _ => (body, 1),
    };
    let number = number.trim();
    let bytes = if let Ok(n) = number.parse::<u64>() {
        n.checked_mul(scale)
    } else {
        match number.parse::<f64>() {
            Ok(x) if x.is_finite() && x >= 0.0 && scale > 1 => {
                let b = (x * scale as f64).round();
                (b < u64::MAX as f64).then_some(b as u64)
            }
            _ => return Err(bad_size(s)),
        }
    };
    match bytes {
        Some(0) => Err(format!("{s}: the memory limit must be more than 0 bytes")),
        Some(b) => Ok(b),
        None => Err(format!("{s}: too large")),
    }
}

fn bad_size(s: &str) -> String {
    format!("{s}: expected a size in bytes, such as 1000000, 512M or 2G")
}

/// The memory a render may use: the smaller of what is available and `max_memory`, naming which.
fn budget(max_memory: Option<u64>) -> Option<(u64, String)> {
    let avail =
        available_memory_bytes().map(|a| (a, format!("only {} is available", format_bytes(a))));
    let cap = max_memory.map(|m| (m, format!("--max-memory is {}", format_bytes(m))));
    match (avail, cap) {
        (Some(a), Some(c)) => Some(if c.0 <= a.0 { c } else { a }),
        (a, c) => a.or(c),
    }
}

/// Refuses `estimate` when it exceeds the memory available or `max_memory`; `what` names the
/// scene in the message.
pub fn check_memory(what: &str, estimate: &Estimate, max_memory: Option<u64>) -> Result<()> {
    let need = estimate.bytes();
    if let Some((limit, which)) = budget(max_memory)
        && need > limit
    {
        return Err(Error::input(format!(
            "{what}: this render would need about {} ({}), but {which}",
            format_bytes(need),
            estimate.describe()
        )));
    }
    Ok(())
}

/// Before loading: estimates the scene at `path` from its text and refuses it if it cannot fit.
/// A file that cannot be read or parsed passes, so the loader reports it with a location.
pub fn preflight_scene_file(path: &Path, max_memory: Option<u64>) -> Result<()> {
    // A scene file is read whole; refuse one larger than the budget before reading it.
    // Only regular files: a device such as /dev/zero has no size and never ends (the loader's
    // own read of such a path is unbounded; that is `scene::load`'s to refuse).
    let Ok(m) = std::fs::metadata(path) else {
        return Ok(());
    };
    if !m.is_file() {
        return Ok(());
    }
    let file = Estimate {
        list_bytes: m.len(),
        ..Estimate::default()
    };
    check_memory(&path.display().to_string(), &file, max_memory)?;
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(());
    };
    let base_dir = path.parent().unwrap_or(Path::new(""));
    let Some(e) = estimate_scene_text(&text, base_dir) else {
        return Ok(());
    };
    // Name the item when one generator holds most of the spheres, as the loader would.
    let mut what = path.display().to_string();
    if let Some((name, n)) = table(&text).as_ref().and_then(largest_generator)
        && n >= e.spheres / 2
    {
        what = format!("{what}: {name}");
    }
    check_memory(&what, &e, max_memory)
}

/// After loading, before the BVH and the framebuffers: the exact count against the budget.
pub fn check_render_memory(scene: &Scene, max_memory: Option<u64>) -> Result<()> {
    check_memory("scene", &Estimate::of_scene(scene), max_memory)
}

/// [`check_render_memory`] for the scene loaded from `path`, which the message names.
pub fn check_loaded_scene(path: &Path, scene: &Scene, max_memory: Option<u64>) -> Result<()> {
    check_memory(
        &path.display().to_string(),
        &Estimate::of_scene(scene),
        max_memory,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_suffixes() {
        assert_eq!(parse_size("1000000"), Ok(1_000_000));
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("2G"), Ok(2 << 30));
        assert_eq!(parse_size("2g"), Ok(2 << 30));
        assert_eq!(parse_size("64KiB"), Ok(64 << 10));
        assert_eq!(parse_size("1.5G"), Ok(3 << 29));
        assert_eq!(parse_size("100B"), Ok(100));
        assert_eq!(parse_size("1T"), Ok(1 << 40));
        for bad in [
            "",
            "G",
            "-1G",
            "12X",
            "1e400G",
            "nanG",
            "0",
            "1.5",
            "99999999999T",
            "5iB",
        ] {
            assert!(parse_size(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn estimate_counts_generators_and_inline_spheres() {
        let text = r#"
[camera]
width = 100
height = 50
[[spheres]]
center = [0, 0, 0]
[[generators]]
kind = "field"
count = 1000
[[generators]]
kind = "grid"
counts = [2, 3, 4]
[[generators]]
kind = "field"
count = -5
"#;
        let e = estimate_scene_text(text, Path::new("/nonexistent")).unwrap();
        assert_eq!(e.spheres, 1 + 1000 + 24);
        assert_eq!(e.pixels, 5000);
        assert_eq!(e.bytes(), 1025 * BYTES_PER_SPHERE + 5000 * BYTES_PER_PIXEL);
        assert!(estimate_scene_text("not = [toml", Path::new("")).is_none());
    }

    #[test]
    fn max_memory_refusal_names_both_numbers() {
        let e = Estimate {
            spheres: 10_000_000,
            list_bytes: 0,
            triangles: 0,
            pixels: 1280 * 720,
        };
        let msg = check_memory("s.toml", &e, Some(512 << 20))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("would need about 1.7 GiB"), "{msg}");
        assert!(msg.contains("--max-memory is 512.0 MiB"), "{msg}");
        assert!(msg.contains("10000000 spheres × 176 B"), "{msg}");
    }

    #[test]
    fn fuzz_bound_rejects_slow_counts_and_outside_paths() {
        let field = |n: u64| format!("[[generators]]\nkind = \"field\"\ncount = {n}\n");
        assert!(fuzz_input_is_bounded(&field(1000)));
        assert!(!fuzz_input_is_bounded(&field(10_000_000)));
        // Beyond a primitive id: the loader refuses without allocating, so it is worth fuzzing.
        assert!(fuzz_input_is_bounded(&field(u32::MAX as u64)));
        let list = |p: &str| format!("[[sphere_lists]]\npath = \"{p}\"\n");
        assert!(fuzz_input_is_bounded(&list("particles.txt")));
        assert!(!fuzz_input_is_bounded(&list("/dev/zero")));
        assert!(!fuzz_input_is_bounded(&list("../../dev/zero")));
    }

    #[test]
    fn estimate_counts_procedural_triangles_and_fuzz_bound_limits_meshes() {
        let mesh = |body: &str| format!("[camera]\nwidth = 10\nheight = 10\n[[meshes]]\n{body}\n");
        let ico = mesh("kind = \"icosphere\"\nsubdivisions = 3");
        let e = estimate_scene_text(&ico, Path::new("/nonexistent")).unwrap();
        assert_eq!(e.triangles, 20 * 64);
        assert_eq!(e.bytes(), 1280 * BYTES_PER_TRIANGLE + 100 * BYTES_PER_PIXEL);
        let torus = mesh("kind = \"torus\"\nsegments = 10\nrings = 5");
        let e = estimate_scene_text(&torus, Path::new("/nonexistent")).unwrap();
        assert_eq!(e.triangles, 100);
        assert!(fuzz_input_is_bounded(&ico));
        assert!(!fuzz_input_is_bounded(&mesh(
            "kind = \"icosphere\"\nsubdivisions = 8"
        )));
        assert!(!fuzz_input_is_bounded(&mesh("obj = \"/dev/zero\"")));
        assert!(fuzz_input_is_bounded(&mesh("obj = \"m.obj\"")));
    }
}
