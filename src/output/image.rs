//! Output: 8-bit sRGB PNG (clamped to [0, 1]), and linear float PFM and OpenEXR, written
//! atomically (a temporary file in the target's directory, then a rename), so a failed or
//! interrupted run never leaves a partial file under the requested name.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::render::Framebuffer;

/// The linear → sRGB transfer function (IEC 61966-2-1).
#[inline]
pub fn linear_to_srgb(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// One linear channel quantized to an 8-bit sRGB code: clamped to [0, 1] (NaN → 0), rounded.
#[inline]
pub fn to_srgb8(x: f32) -> u8 {
    let c = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
    (linear_to_srgb(c) * 255.0 + 0.5) as u8
}

/// The framebuffer as 8-bit sRGB RGB bytes.
pub fn to_srgb8_image(fb: &Framebuffer) -> Vec<u8> {
    fb.pixels.iter().flat_map(|p| p.map(to_srgb8)).collect()
}

/// The output format, from the file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Pfm,
    /// OpenEXR, linear RGB 32-bit float (through the `image` crate's `exr`).
    Exr,
}

/// Every extension the writer takes (in any case), with its format: [`format_of`]'s table, and
/// the list a test holds the `-o` help to.
pub const EXTENSIONS: [(&str, Format); 3] = [
    ("png", Format::Png),
    ("pfm", Format::Pfm),
    ("exr", Format::Exr),
];

/// The format of `path`, from its extension ([`EXTENSIONS`]).
pub fn format_of(path: &Path) -> Result<Format> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    EXTENSIONS
        .iter()
        .find(|(e, _)| ext.as_deref() == Some(*e))
        .map(|&(_, f)| f)
        .ok_or_else(|| {
            Error::input(format!(
                "{}: unsupported output format (use .png for 8-bit sRGB, .pfm or .exr for linear \
                 float)",
                path.display()
            ))
        })
}

/// The longest file name (one path component, in bytes) the temporary name may take: `NAME_MAX`
/// on Linux, macOS and the BSDs, and the limit of ext4, XFS, btrfs, APFS and tmpfs.
const NAME_MAX: usize = 255;

/// `.NAME.PID.tmp` beside `path`. The decoration takes up to 16 bytes (a u32 PID has 10 digits),
/// so a valid name near `NAME_MAX` would become an invalid temporary name: the copy of `NAME` is
/// cut (at a character boundary) to keep the whole within `NAME_MAX`. The PID still keeps
/// concurrent writers apart; within one process, writes run one at a time.
fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let suffix = format!(".{}.tmp", std::process::id());
    let room = NAME_MAX - 1 - suffix.len();
    let mut cut = name.len().min(room);
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    path.with_file_name(format!(".{}{suffix}", &name[..cut]))
}

/// Fails unless `path` has a known extension and its directory accepts a new file. Called before
/// a render starts, so an unwritable output costs nothing.
pub fn check_writable(path: &Path) -> Result<()> {
    format_of(path)?;
    if path.is_dir() {
        return Err(Error::input(format!(
            "{}: output path is a directory",
            path.display()
        )));
    }
    let tmp = temp_path(path);
    fs::File::create(&tmp)
        .map_err(|e| Error::input(format!("{}: cannot write output: {e}", path.display())))?;
    let _ = fs::remove_file(&tmp);
    Ok(())
}

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_all_atomic(&[(path.to_path_buf(), bytes)])
}

/// Writes several files all or none: every temporary file is written and synced first, and only
/// then are they renamed, so a full disk or any other write failure leaves none of them (a report
/// of `.md` and `.csv` without its `.png` would look complete). Only a failing rename, in the
/// same directory after the data is on disk, could leave some renamed and not others.
pub fn write_all_atomic(files: &[(PathBuf, &[u8])]) -> Result<()> {
    let temps: Vec<PathBuf> = files.iter().map(|(p, _)| temp_path(p)).collect();
    let fail = |path: &Path, e: std::io::Error| {
        for t in &temps {
            let _ = fs::remove_file(t);
        }
        Error::input(format!("{}: cannot write output: {e}", path.display()))
    };
    for ((path, bytes), tmp) in files.iter().zip(&temps) {
        let write = || -> std::io::Result<()> {
            let mut f = fs::File::create(tmp)?;
            f.write_all(bytes)?;
            f.sync_all()
        };
        write().map_err(|e| fail(path, e))?;
    }
    for ((path, _), tmp) in files.iter().zip(&temps) {
        fs::rename(tmp, path).map_err(|e| fail(path, e))?;
    }
    Ok(())
}

/// Encodes 8-bit RGB bytes as PNG.
pub fn encode_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| Error::input(format!("PNG encoding failed: {e}")))?;
    Ok(out)
}

use image::ImageEncoder;

/// Encodes the linear framebuffer as a PFM (Portable Float Map, little-endian, bottom row first).
pub fn encode_pfm(fb: &Framebuffer) -> Vec<u8> {
    let mut out = format!("PF\n{} {}\n-1.0\n", fb.width, fb.height).into_bytes();
    for y in (0..fb.height).rev() {
        for x in 0..fb.width {
            for c in fb.get(x, y) {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    out
}

/// Encodes the linear framebuffer as OpenEXR: RGB, 32-bit float, top row first, the values
/// exactly as rendered.
pub fn encode_exr(fb: &Framebuffer) -> Result<Vec<u8>> {
    let bytes: Vec<u8> = fb
        .pixels
        .iter()
        .flat_map(|p| p.iter().flat_map(|c| c.to_ne_bytes()))
        .collect();
    let mut out = std::io::Cursor::new(Vec::new());
    image::codecs::openexr::OpenExrEncoder::new(&mut out)
        .write_image(
            &bytes,
            fb.width,
            fb.height,
            image::ExtendedColorType::Rgb32F,
        )
        .map_err(|e| Error::input(format!("EXR encoding failed: {e}")))?;
    Ok(out.into_inner())
}

/// Reads a PFM written by `encode_pfm` (used by tests and `compare`).
pub fn decode_pfm(bytes: &[u8]) -> Result<Framebuffer> {
    let bad = || Error::input("not a PFM file wavetrace can read");
    let mut fields = Vec::new();
    let mut pos = 0;
    while fields.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(bad());
        }
        fields.push(std::str::from_utf8(&bytes[start..pos]).map_err(|_| bad())?);
    }
    pos += 1;
    if fields[0] != "PF" || fields[3] != "-1.0" {
        return Err(bad());
    }
    let w: u32 = fields[1].parse().map_err(|_| bad())?;
    let h: u32 = fields[2].parse().map_err(|_| bad())?;
    let mut fb = Framebuffer::new(w, h);
    let data = &bytes[pos..];
    if data.len() != w as usize * h as usize * 12 {
        return Err(bad());
    }
    for (k, chunk) in data.chunks_exact(12).enumerate() {
        let (x, row) = (k % w as usize, k / w as usize);
        let y = h as usize - 1 - row;
        let c = |i: usize| f32::from_le_bytes(chunk[i..i + 4].try_into().unwrap());
        fb.pixels[y * w as usize + x] = [c(0), c(4), c(8)];
    }
    Ok(fb)
}

/// Writes the framebuffer to `path` in the format its extension names.
pub fn write_framebuffer(path: &Path, fb: &Framebuffer) -> Result<()> {
    let bytes = match format_of(path)? {
        Format::Png => encode_png(fb.width, fb.height, &to_srgb8_image(fb))?,
        Format::Pfm => encode_pfm(fb),
        Format::Exr => encode_exr(fb)?,
    };
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `accuracy` and `bench --scaling` write their report all or none: when one file cannot be
    /// written (here its directory is missing, as a full disk fails a write), none is left.
    #[test]
    fn write_all_atomic_writes_all_or_none() {
        let dir =
            std::env::temp_dir().join(format!("wavetrace-all-or-none-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let files = [
            (dir.join("a.md"), &b"a"[..]),
            (dir.join("missing/b.png"), &b"b"[..]),
        ];
        assert!(write_all_atomic(&files).is_err());
        let left: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert!(left.is_empty(), "left behind: {left:?}");
        let ok = [
            (dir.join("a.md"), &b"a"[..]),
            (dir.join("b.png"), &b"b"[..]),
        ];
        write_all_atomic(&ok).unwrap();
        assert_eq!(fs::read(dir.join("b.png")).unwrap(), b"b");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn temp_name_stays_within_name_max() {
        for len in [2, 200, 240, 245, 250] {
            let name = format!("{}.png", "é".repeat(len / 2));
            let tmp = temp_path(&Path::new("/d").join(&name));
            let tmp_name = tmp.file_name().unwrap().to_str().unwrap();
            assert!(tmp_name.len() <= NAME_MAX, "{len}: {}", tmp_name.len());
            assert!(tmp_name.starts_with(".é") && tmp_name.ends_with(".tmp"));
            assert_eq!(tmp.parent(), Some(Path::new("/d")));
        }
    }
}
