//! The one loading path of a scene file: read it once (a regular file within the memory budget),
//! parse it once, estimate what it will cost and refuse it before anything large is generated or
//! read, then build it. Every command loads through here.

use std::path::Path;

use super::budget::{self, Estimate};
use super::{Scene, file, read_input_file};
use crate::error::{Error, Result};

/// What the caller knows before loading that changes what the scene costs.
#[derive(Debug, Clone, Copy, Default)]
pub struct LoadOptions {
    /// `--max-memory`: the memory the machine has available is always a limit too.
    pub max_memory: Option<u64>,
    /// The image size the scene will be rendered at, where it overrides the file's camera.
    pub width: Option<u32>,
    pub height: Option<u32>,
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
    // A scene file is read whole; refuse one larger than the budget before reading it. A
    // non-regular file has no meaningful size: `read_input_file` refuses it.
    if let Ok(m) = std::fs::metadata(path)
        && m.is_file()
    {
        let text = Estimate {
            list_bytes: m.len(),
            ..Estimate::default()
        };
        budget::check_memory(&name, &text, opts.max_memory)?;
    }
    let bytes = read_input_file(path, "scene file")?;
    let text = String::from_utf8(bytes)
        .map_err(|_| Error::input(format!("{name}: the scene file is not UTF-8 text")))?;
    // `parent` of a bare file name is the empty path, which joins to the bare list name.
    let base_dir = path.parent().unwrap_or(Path::new(""));
    let parsed = file::parse(&text, &name)?;

    let (w, h) = parsed.image_size();
    let estimate = parsed.estimate(base_dir, opts.width.unwrap_or(w), opts.height.unwrap_or(h));
    // Name the item when one generator holds most of the spheres, as the builder would.
    let what = match parsed.largest_generator() {
        Some((item, n)) if n >= estimate.spheres / 2 => format!("{name}: {item}"),
        _ => name.clone(),
    };
    budget::check_memory(&what, &estimate, opts.max_memory)?;

    let mut scene = parsed.build(base_dir)?;
    if let Some(w) = opts.width {
        scene.camera.width = w;
    }
    if let Some(h) = opts.height {
        scene.camera.height = h;
    }
    budget::check_scene_memory(&name, &scene, opts.max_memory)?;
    Ok(scene)
}

/// Whether a fuzz input is safe to load quickly (see `file::Parsed::is_fuzz_bounded`). Text that
/// does not parse is bounded: the parser refuses it at once. Used by `fuzz/` and its regression
/// test.
pub fn fuzz_input_is_bounded(text: &str) -> bool {
    file::parse(text, "fuzz.toml").map_or(true, |p| p.is_fuzz_bounded())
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
        assert_eq!(e.bytes(), 1025 * BYTES_PER_SPHERE + 5000 * BYTES_PER_PIXEL);
    }

    #[test]
    fn estimate_counts_procedural_triangles() {
        let mesh = |body: &str| estimate(&format!("[[meshes]]\nmaterial = 0\n{body}\n"));
        let e = mesh("kind = \"icosphere\"\nsubdivisions = 3");
        assert_eq!(e.triangles, 20 * 64);
        assert_eq!(
            e.bytes(),
            1280 * BYTES_PER_TRIANGLE + 5000 * BYTES_PER_PIXEL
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
