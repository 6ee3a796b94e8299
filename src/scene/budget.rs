//! Resource limits checked before anything big is allocated: the memory a scene and its render
//! need, estimated from the scene text before loading and counted exactly after, against the
//! memory available and the `--max-memory` cap. The one per-sphere figure lives here.

use crate::error::{Error, Result};
use crate::scene::{Scene, prim_id};

/// Peak bytes one sphere costs a render, conservatively; the peak is at the end of the BVH
/// build, where the nodes are laid out beside the spheres' reordering:
/// - 20 B of SoA scene data (`cx, cy, cz, r` as 4 × f32 plus a u32 material), and 20 B for its
///   copy reordered into leaf order;
/// - up to 64 B: the serial subtrees' node vectors (2n − 1 nodes of 32 B at worst, with leaves
///   of one sphere, e.g. `--bvh-max-leaf 1`; the dense field 1M has 355,173 nodes), each shrunk
///   to its length, and still held (the allocator may keep freed memory) while
/// - up to 64 B: the node array is filled from them;
/// - 4 B: the leaf-order permutation.
///
/// That is 172 B (during the recursion: 20 B, the 32 B primitive reference, the subtrees'
/// nodes, 116 B). The figure keeps the 176 B of earlier builds (a 64 B sparse node array and a
/// 24 B box per sphere, no longer made). Per-sphere colours (12 B more in the scene and in its
/// copy) are not counted: with them the worst case is 196 B, but on the shipped scenes' trees
/// (at most 0.36 nodes per sphere) each node figure above is about 12 B, not 64.
/// Measured with `/usr/bin/time -v wavetrace info`: peak RSS grows by 106 B per sphere between
/// the dense field at 1 M and at 4 M spheres (126.0 → 436.0 MB; 120 B with the sparse array,
/// 163 B with earlier builds), below this figure. The sphere grid (`grid`) is built after the
/// BVH's temporaries are freed and peaks lower (spans 24 B, cell arrays about 12 B, entries and
/// records 22 B per sphere).
pub const BYTES_PER_SPHERE: u64 = 176;

/// Peak bytes one triangle costs a render, conservatively, in the manner of
/// [`BYTES_PER_SPHERE`]:
/// - 16 B of faces (`v0, v1, v2` and the mesh id as u32);
/// - 48 B of vertices: a closed mesh has about half a vertex per face, at 24 B of position and
///   normal each, and the loader holds an f64 copy (48 B per vertex) while it builds them;
/// - 24 B of box, alive for the whole build; then, as for spheres, up to 64 + 64 B of nodes
///   (the subtrees' vectors and the node array) and 8 B of permutation (and its copy; the
///   32 B build reference is gone by then).
///
/// Not measured yet; an estimate from the data layout.
pub const BYTES_PER_TRIANGLE: u64 = 16 + 48 + 24 + 64 + 64 + 8; // 224 bytes per triangle

/// Before an OBJ file is read, its triangles are estimated as its size over this: a face line
/// (`f 1 2 3`) and half a vertex line (`v x y z`) take at least this many bytes in practice.
pub const OBJ_BYTES_PER_TRIANGLE: u64 = 16;

/// The most triangles a fuzz input may ask to generate.
pub const MAX_FUZZ_TRIANGLES: u64 = 100_000;

/// Bytes per pixel of the heaviest command, `compare`: two linear f32 RGB framebuffers (24 B), the
/// two primary-hit id buffers of the mismatch count (8 B), the 8-bit heatmap (3 B), and its PNG
/// encoding (at most about 1 B per pixel beyond the raw 3 B after filtering, rounded up to 1 B).
pub const BYTES_PER_PIXEL: u64 = 24 + 8 + 3 + 1; // 36 bytes per pixel

/// Bytes one render of `count` spheres needs at peak (see [`BYTES_PER_SPHERE`]). In u128, so
/// that the message for an absurd count states its real size (u64 saturated at 16 EiB: a count
/// of 10¹⁹ was said to need "17179869184.0 GiB").
pub fn estimate_sphere_bytes(count: u64) -> u128 {
    u128::from(count) * u128::from(BYTES_PER_SPHERE)
}

/// A sphere list's text is read whole; the parser assumes at least this many bytes per sphere line
/// (`sphere_list` reserves `len / 24` spheres per piece), so this is the estimate before parsing.
pub const SPHERE_LIST_BYTES_PER_LINE: u64 = 24;

/// Peak bytes of memory the TOML parser takes per byte of scene text, while it builds the document
/// and deserializes it into the scene's shapes. Measured by the adversarial run of issue 13 (a
/// 100 MB file of 1.28 M `[[spheres]]` peaked at 4.1 GB: 41 B per byte). Checked against the file
/// size before the file is read, so a huge scene file is refused instead of exhausting memory.
pub const TOML_PARSE_BYTES_PER_BYTE: u64 = 41;

/// The most spheres a fuzz input may ask to generate. More load legitimately (the headline scene
/// has a million), but take seconds, which would hide real bugs behind fuzzer timeouts.
pub const MAX_FUZZ_SPHERES: u64 = 100_000;

/// What a scene will cost, counted or estimated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Estimate {
    /// Spheres: inline, generated, and (before loading) estimated from sphere-list sizes.
    pub spheres: u64,
    /// Bytes held while sphere lists and particle files are read: a list's text, a particle
    /// file's text and what its parse holds (`particles::estimate`).
    pub list_bytes: u64,
    /// Bytes of the scene file itself, before it is parsed (each costs
    /// [`TOML_PARSE_BYTES_PER_BYTE`]); zero once the scene has been parsed.
    pub scene_text_bytes: u64,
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
            scene_text_bytes: 0,
            triangles: scene.triangles.len() as u64,
            pixels: scene.camera.width as u64 * scene.camera.height as u64,
        }
    }

    /// The sum, exact (each term is a u64 count times a small constant, so it cannot overflow).
    pub fn bytes(&self) -> u128 {
        let times = |n: u64, each: u64| u128::from(n) * u128::from(each);
        estimate_sphere_bytes(self.spheres)
            + u128::from(self.list_bytes)
            + times(self.scene_text_bytes, TOML_PARSE_BYTES_PER_BYTE)
            + times(self.triangles, BYTES_PER_TRIANGLE)
            + times(self.pixels, BYTES_PER_PIXEL)
    }

    /// The terms of [`Estimate::bytes`] that are not zero, so a message describes only what the
    /// scene has (before parsing, only its text is known).
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if self.scene_text_bytes > 0 {
            parts.push(format!(
                "{} of scene TOML × {TOML_PARSE_BYTES_PER_BYTE} B to parse",
                format_bytes(self.scene_text_bytes)
            ));
        }
        if self.spheres > 0 {
            parts.push(format!("{} spheres × {BYTES_PER_SPHERE} B", self.spheres));
        }
        if self.list_bytes > 0 {
            parts.push(format!(
                "{} to read sphere lists or particle files (their text and what parsing holds)",
                format_bytes(self.list_bytes)
            ));
        }
        if self.triangles > 0 {
            parts.push(format!(
                "{} triangles × {BYTES_PER_TRIANGLE} B",
                self.triangles
            ));
        }
        if self.pixels > 0 {
            parts.push(format!("{} pixels × {BYTES_PER_PIXEL} B", self.pixels));
        }
        parts.join(" + ")
    }
}

/// Binary units, as `--max-memory` reads them.
pub fn format_bytes(b: impl Into<u128>) -> String {
    const KIB: f64 = 1024.0;
    let b: u128 = b.into();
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

/// The memory a render may use: the smallest of what is available, the process's address-space
/// limit (`ulimit -v`) and `max_memory`, naming which. Also what a `.gz` particle file may
/// inflate within (`particles::inflate_limit`).
pub(crate) fn budget(max_memory: Option<u64>) -> Option<(u64, String)> {
    let avail =
        available_memory_bytes().map(|a| (a, format!("only {} is available", format_bytes(a))));
    let rlimit = address_space_limit().map(|l| {
        (
            l,
            format!("the address-space limit (ulimit -v) is {}", format_bytes(l)),
        )
    });
    let cap = max_memory.map(|m| (m, format!("--max-memory is {}", format_bytes(m))));
    // `min_by_key` keeps the first of equal limits: name `--max-memory` when it is the limit.
    [cap, rlimit, avail]
        .into_iter()
        .flatten()
        .min_by_key(|(b, _)| *b)
}

/// `RLIMIT_AS`, the address-space limit `ulimit -v` sets: past it an allocation fails and Rust
/// aborts (exit 134), so it is a limit like the available memory. `None` when unlimited or not
/// Unix.
fn address_space_limit() -> Option<u64> {
    #[cfg(unix)]
    {
        let mut r = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: `getrlimit` only writes the struct it is given.
        let ok = unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut r) } == 0;
        // `rlim_t` is u64 on Linux but not on every Unix.
        #[allow(clippy::unnecessary_cast)]
        let limit = r.rlim_cur as u64;
        (ok && r.rlim_cur != libc::RLIM_INFINITY).then_some(limit)
    }
    #[cfg(not(unix))]
    None
}

/// Refuses `estimate` when it exceeds the memory available or `max_memory`; `what` names the
/// scene in the message.
pub fn check_memory(what: &str, estimate: &Estimate, max_memory: Option<u64>) -> Result<()> {
    let need = estimate.bytes();
    if let Some((limit, which)) = budget(max_memory)
        && need > u128::from(limit)
    {
        // When the text alone is too big to parse, say where large data belongs.
        let hint = if estimate
            .scene_text_bytes
            .saturating_mul(TOML_PARSE_BYTES_PER_BYTE)
            > limit
        {
            "; put large sets of spheres in a sphere list ([[sphere_lists]], one `x y z radius \
             material` line per sphere), which is read without the TOML parser"
        } else {
            ""
        };
        return Err(Error::input(format!(
            "{what}: this render would need about {} ({}), but {which}{hint}",
            format_bytes(need),
            estimate.describe()
        )));
    }
    Ok(())
}

/// After loading, before the BVH and the framebuffers: the exact count against the budget;
/// `what` names the scene in the message.
pub fn check_scene_memory(what: &str, scene: &Scene, max_memory: Option<u64>) -> Result<()> {
    check_memory(what, &Estimate::of_scene(scene), max_memory)
}

// The per-sphere memory figure has one source, this module, which also checks whole renders.

/// `MemAvailable` from `/proc/meminfo`, in bytes; `None` where it cannot be read (not Linux).
pub fn available_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_mem_available(&text)
}

fn parse_mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut fields = line["MemAvailable:".len()..].split_ascii_whitespace();
    let value: u64 = fields.next()?.parse().ok()?;
    let scale = match fields.next() {
        Some("kB") | Some("KB") => 1024,
        None => 1,
        Some(_) => return None,
    };
    value.checked_mul(scale)
}

fn gigabytes(bytes: u128) -> String {
    format!("{:.1} GB", bytes as f64 / 1e9)
}

/// Checks that `count` more spheres on top of `existing` ones fit a primitive id and the memory
/// available now. The message names no location: the caller prefixes the item.
pub fn check_sphere_budget(count: u64, existing: usize) -> std::result::Result<(), String> {
    let total = count.saturating_add(existing as u64);
    let with = if existing > 0 {
        format!(" (with the {existing} spheres before it)")
    } else {
        String::new()
    };
    let need = estimate_sphere_bytes(total);
    if let Some(avail) = available_memory_bytes()
        && need > u128::from(avail)
    {
        return Err(format!(
            "count {count} would need about {}{with}, but only {} is available",
            gigabytes(need),
            gigabytes(avail.into())
        ));
    }
    if total > prim_id::MAX_INDEX as u64 {
        return Err(format!(
            "count {count}{with} is more than the {} spheres a primitive id can name",
            prim_id::MAX_INDEX
        ));
    }
    Ok(())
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
    fn max_memory_refusal_names_both_numbers() {
        let e = Estimate {
            spheres: 10_000_000,
            list_bytes: 0,
            triangles: 0,
            pixels: 1280 * 720,
            ..Estimate::default()
        };
        let msg = check_memory("s.toml", &e, Some(512 << 20))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("would need about 1.7 GiB"), "{msg}");
        assert!(msg.contains("--max-memory is 512.0 MiB"), "{msg}");
        assert!(msg.contains("10000000 spheres × 176 B"), "{msg}");
    }

    /// Hard case: a count whose bytes overflow u64. Saturated, 10¹⁹ spheres were said to need
    /// 16 EiB ("17179869184.0 GiB") instead of 1.76 × 10²¹ B.
    #[test]
    fn an_absurd_count_is_refused_with_its_real_size() {
        let e = Estimate {
            spheres: 10_000_000_000_000_000_000,
            pixels: 64 * 64,
            ..Estimate::default()
        };
        assert_eq!(e.bytes(), 1_760_000_000_000_000_000_000 + 64 * 64 * 36);
        let msg = check_memory("s.toml", &e, Some(1 << 30))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("would need about 1639127731323.2 GiB"),
            "{msg}"
        );
        let err = check_sphere_budget(10_000_000_000_000_000_000, 0).unwrap_err();
        assert!(err.contains("would need about 1760000000000.0 GB"), "{err}");
    }

    #[test]
    fn budget_names_both_numbers() {
        // More than any machine has: 1e9 spheres is 176 GB by the estimate here, but the index
        // limit catches it on small machines too. Either way the count is named.
        let err = check_sphere_budget(prim_id::MAX_INDEX as u64 + 1, 0).unwrap_err();
        assert!(err.contains("count 1073741824"), "{err}");
        if let Some(avail) = available_memory_bytes() {
            let too_many = avail / BYTES_PER_SPHERE + 1;
            let err = check_sphere_budget(too_many, 0).unwrap_err();
            assert!(
                err.contains("would need about") && err.contains("is available"),
                "{err}"
            );
        }
        assert!(check_sphere_budget(1000, 10).is_ok());
    }

    #[test]
    fn meminfo_is_parsed_in_kilobytes() {
        let text = "MemTotal:       32000000 kB\nMemFree:  1 kB\nMemAvailable:   24418512 kB\n";
        assert_eq!(parse_mem_available(text), Some(24418512 * 1024));
        assert_eq!(parse_mem_available("MemTotal: 5 kB\n"), None);
    }
}
