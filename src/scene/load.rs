//! The one loading path of a scene file: read it once (a regular file within the memory budget),
//! parse it once, estimate what it will cost and refuse it before anything large is generated or
//! read, then build it. Every command loads through here.

use std::path::Path;

use super::budget::{self, Estimate};
use super::{Scene, file, read_input_file};
use crate::error::{Error, Result};

/// What the caller knows before loading that changes what the scene costs.
#[derive(Debug, Clone, Copy, Default)]
pub struct LoadOptions<'a> {
    /// `--max-memory`: the memory the machine has available is always a limit too.
    pub max_memory: Option<u64>,
    /// The image size the scene will be rendered at, where it overrides the file's camera.
    pub width: Option<u32>,
    pub height: Option<u32>,
    /// The files the command will write: refused when one is the scene file or a file the scene
    /// reads, which the write would destroy.
    pub outputs: &'a [&'a Path],
}

/// Loads the scene at `path` with no overrides; sphere-list and OBJ paths resolve against its
/// directory.
pub fn load(path: &Path) -> Result<Scene> {
    load_with(path, &LoadOptions::default())
}

/// Loads the scene at `path`, refusing it when it cannot fit the budget: first by the file's own
/// size, then by the estimate of its parsed shapes, then (after building) by its exact counts.
pub fn load_with(path: &Path, opts: &LoadOptions) -> Result<Scene> {
    let name = path.display().to_string();
    refuse_overwriting_scene(opts.outputs, path)?;
    let text = read_scene_text(path, opts.max_memory)?;
    // `parent` of a bare file name is the empty path, which joins to the bare list name.
    let base_dir = path.parent().unwrap_or(Path::new(""));
    let parsed = file::parse(&text, &name)?;
    refuse_overwriting_inputs(opts.outputs, &parsed, base_dir)?;

    check_parsed(
        &name,
        &parsed,
        base_dir,
        (opts.width, opts.height),
        opts.max_memory,
    )?;

    // The builder reads the particle files; a `.gz` one inflates within `--max-memory` too.
    let mut scene = parsed.build(base_dir, opts.max_memory)?;
    if let Some(w) = opts.width {
        scene.camera.width = w;
    }
    if let Some(h) = opts.height {
        scene.camera.height = h;
    }
    budget::check_scene_memory(&name, &scene, opts.max_memory)?;
    Ok(scene)
}

/// The text of the scene file at `path`. A scene file is read whole and parsed at about 41 bytes
/// per byte: one that cannot be parsed within the budget (`max_memory` and the memory
/// available) is refused before it is read. A non-regular file has no meaningful size:
/// `read_input_file` refuses it.
pub fn read_scene_text(path: &Path, max_memory: Option<u64>) -> Result<String> {
    let name = path.display().to_string();
    if let Ok(m) = std::fs::metadata(path)
        && m.is_file()
    {
        let text = Estimate {
            scene_text_bytes: m.len(),
            ..Estimate::default()
        };
        budget::check_memory(&name, &text, max_memory)?;
    }
    let bytes = read_input_file(path, "scene file")?;
    String::from_utf8(bytes).map_err(|e| {
        // The line of the first byte that is not UTF-8 (a Latin-1 comment, say).
        let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let line = 1 + valid.iter().filter(|&&b| b == b'\n').count();
        Error::input(format!(
            "{name}:{line}: the scene file is not UTF-8 text (a byte 0x{:02X} here)",
            e.as_bytes()[valid.len()]
        ))
    })
}

/// Refuses a parsed scene (`name`, its paths relative to `base_dir`) whose estimate exceeds the
/// budget at the image size it will be rendered at (`width`, `height` where they override the
/// file's camera), naming the generator when one holds most of the spheres, as the builder
/// would.
pub fn check_parsed(
    name: &str,
    parsed: &file::Parsed<'_>,
    base_dir: &Path,
    (width, height): (Option<u32>, Option<u32>),
    max_memory: Option<u64>,
) -> Result<()> {
    let (w, h) = parsed.image_size();
    let estimate = parsed.estimate(base_dir, width.unwrap_or(w), height.unwrap_or(h));
    let what = match parsed.largest_generator() {
        Some((item, n)) if n >= estimate.spheres / 2 => format!("{name}: {item}"),
        _ => name.to_string(),
    };
    budget::check_memory(&what, &estimate, max_memory)
}

/// Refuses `output` when it names the same file as `input` (device and inode, so links and other
/// spellings of the path are caught): writing it would destroy the input. `what` names the input.
/// Refuses an output that is the scene file itself (checked before the scene is read).
pub(crate) fn refuse_overwriting_scene(outputs: &[&Path], scene: &Path) -> Result<()> {
    for out in outputs {
        refuse_same_file(out, scene, "the scene file")?;
    }
    Ok(())
}

/// Refuses an output that is a file the parsed scene reads: a sphere list, an OBJ mesh or a
/// particle file (`base_dir`: the scene file's directory, which their paths are relative to).
pub(crate) fn refuse_overwriting_inputs(
    outputs: &[&Path],
    parsed: &file::Parsed,
    base_dir: &Path,
) -> Result<()> {
    for out in outputs {
        for (p, what) in parsed.read_paths() {
            refuse_same_file(out, &base_dir.join(p), what)?;
        }
    }
    Ok(())
}

fn refuse_same_file(output: &Path, input: &Path, what: &str) -> Result<()> {
    let (Ok(o), Ok(i)) = (std::fs::metadata(output), std::fs::metadata(input)) else {
        return Ok(()); // a missing output or input cannot be the same file
    };
    #[cfg(unix)]
    let same = {
        use std::os::unix::fs::MetadataExt;
        (o.dev(), o.ino()) == (i.dev(), i.ino())
    };
    #[cfg(not(unix))]
    let same = {
        let _ = (o, i);
        std::fs::canonicalize(output).ok() == std::fs::canonicalize(input).ok()
    };
    if same {
        return Err(Error::input(format!(
            "{}: the output is {what} ({}); writing it would destroy the input: choose another \
             output name",
            output.display(),
            input.display()
        )));
    }
    Ok(())
}

/// Whether a fuzz input is safe to load quickly (see `file::Parsed::is_fuzz_bounded`). Text that
/// does not parse is bounded: the parser refuses it at once. Used by `fuzz/` and its regression
/// test.
pub fn fuzz_input_is_bounded(text: &str) -> bool {
    file::parse(text, "fuzz.toml").map_or(true, |p| p.is_fuzz_bounded())
}

/// The values the `generators` fuzz target picks from: ordinary ones, and ones at and beyond the
/// limits of f32 (`f32::MAX` ≈ 3.4028e38, its square root ≈ 1.84e19, the smallest subnormal),
/// where a derived centre, bound or r² can overflow to inf.
const FUZZ_VALUES: [f64; 16] = [
    0.0,
    1.0,
    -1.0,
    0.5,
    3.0,
    1e-30,
    1e-45,
    1e18,
    1.85e19,
    1e30,
    1e38,
    3e38,
    3.4028234e38,
    3.5e38,
    -3e38,
    1e300,
];

/// Decodes fuzz bytes into a scene with one grid or field generator whose parameters are drawn
/// from [`FUZZ_VALUES`] (each scaled by 1 + k/8, k from the byte's top bits), for the
/// `generators` fuzz target and its regression test. Counts stay small (a grid of at most 8³, a
/// field of at most 256) so each input loads and renders in milliseconds.
pub fn fuzz_generator_text(data: &[u8]) -> String {
    let mut bytes = data.iter().copied();
    let mut byte = move || bytes.next().unwrap_or(0);
    let mut value = || {
        let b = byte();
        FUZZ_VALUES[(b & 15) as usize] * (1.0 + (b >> 4) as f64 / 8.0)
    };
    // Draw in a fixed order so an input means the same scene on every run.
    let kind = value();
    let [a, b, c, d, e, f] = [(); 6].map(|_| value());
    let counts = [a, b, c].map(|v| 1 + (v.abs() as u64 % 8));
    let head = "[camera]\nposition = [0.0, 2.0, -10.0]\nlook_at = [0.0, 0.0, 0.0]\nvfov = 60\n\
                width = 8\nheight = 8\n\
                [[materials]]\nkind = \"diffuse\"\ncolor = [0.8, 0.8, 0.8]\n\
                [[materials]]\nkind = \"mirror\"\ncolor = [0.9, 0.9, 0.9]\n\
                [[lights]]\nposition = [0.0, 10.0, -10.0]\nintensity = 100.0\n\
                [[spheres]]\ncenter = [0.0, 0.5, 0.0]\nradius = 0.5\nmaterial = 0\n";
    if kind >= 0.5 {
        format!(
            "{head}[[generators]]\nkind = \"grid\"\ncounts = [{}, {}, {}]\nspacing = {d:?}\n\
             radius = {e:?}\norigin = [{f:?}, {a:?}, {b:?}]\nmaterials = [0, 1]\n",
            counts[0], counts[1], counts[2]
        )
    } else {
        let count = 1 + (a.abs() as u64 % 256);
        format!(
            "{head}[[generators]]\nkind = \"field\"\ncount = {count}\nseed = {}\n\
             spacing = {b:?}\nradius_min = {c:?}\nradius_max = {d:?}\ncenter = [{e:?}, {f:?}]\n\
             mirror_fraction = 0.5\ndiffuse_materials = [0]\nmirror_materials = [1]\n",
            (c.abs() as u64) % 1000
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::budget::{BYTES_PER_PIXEL, BYTES_PER_SPHERE, BYTES_PER_TRIANGLE};

    const CAMERA: &str = "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nvfov = 40\n";

    fn estimate(body: &str) -> Estimate {
        let text = format!("{CAMERA}width = 100\nheight = 50\n{body}");
        let p = file::parse(&text, "t.toml").expect("test scene parses");
        let (w, h) = p.image_size();
        p.estimate(Path::new("/nonexistent"), w, h)
    }

    #[test]
    fn estimate_counts_generators_and_inline_spheres() {
        let e = estimate(
            r#"
[[materials]]
kind = "diffuse"
color = [1, 1, 1]
[[spheres]]
center = [0, 0, 0]
radius = 1
material = 0
[[generators]]
kind = "field"
count = 1000
mirror_fraction = 0.5
[[generators]]
kind = "grid"
counts = [2, 3, 4]
radius = 0.1
materials = [0]
"#,
        );
        assert_eq!(e.spheres, 1 + 1000 + 24);
        assert_eq!(e.pixels, 5000);
        assert_eq!(
            e.bytes(),
            u128::from(1025 * BYTES_PER_SPHERE + 5000 * BYTES_PER_PIXEL)
        );
    }

    #[test]
    fn estimate_counts_procedural_triangles() {
        let mesh = |body: &str| estimate(&format!("[[meshes]]\nmaterial = 0\n{body}\n"));
        let e = mesh("kind = \"icosphere\"\nsubdivisions = 3");
        assert_eq!(e.triangles, 20 * 64);
        assert_eq!(
            e.bytes(),
            u128::from(1280 * BYTES_PER_TRIANGLE + 5000 * BYTES_PER_PIXEL)
        );
        assert_eq!(
            mesh("kind = \"torus\"\nsegments = 10\nrings = 5").triangles,
            100
        );
    }

    #[test]
    fn fuzz_bound_rejects_slow_counts_big_meshes_and_outside_paths() {
        let scene = |body: &str| format!("{CAMERA}width = 8\nheight = 8\n{body}");
        let field = |n: u64| {
            scene(&format!(
                "[[generators]]\nkind = \"field\"\ncount = {n}\nmirror_fraction = 0\n"
            ))
        };
        assert!(fuzz_input_is_bounded(&field(1000)));
        assert!(!fuzz_input_is_bounded(&field(10_000_000)));
        // Beyond a primitive id: the loader refuses without allocating, so it is worth fuzzing.
        assert!(fuzz_input_is_bounded(&field(u32::MAX as u64)));
        let list = |p: &str| scene(&format!("[[sphere_lists]]\npath = \"{p}\"\n"));
        assert!(fuzz_input_is_bounded(&list("particles.txt")));
        assert!(!fuzz_input_is_bounded(&list("/dev/zero")));
        assert!(!fuzz_input_is_bounded(&list("../../dev/zero")));
        let mesh = |body: &str| scene(&format!("[[meshes]]\nmaterial = 0\n{body}\n"));
        assert!(fuzz_input_is_bounded(&mesh(
            "kind = \"icosphere\"\nsubdivisions = 3"
        )));
        assert!(!fuzz_input_is_bounded(&mesh(
            "kind = \"icosphere\"\nsubdivisions = 8"
        )));
        assert!(!fuzz_input_is_bounded(&mesh("obj = \"/dev/zero\"")));
        assert!(fuzz_input_is_bounded(&mesh("obj = \"m.obj\"")));
        assert!(fuzz_input_is_bounded("not = [toml"));
    }
}
