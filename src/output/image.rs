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

pub fn format_of(path: &Path) -> Result<Format> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .as_deref()
    {
        Some("png") => Ok(Format::Png),
        Some("pfm") => Ok(Format::Pfm),
        Some("exr") => Ok(Format::Exr),
        _ => Err(Error::input(format!(
            "{}: unsupported output format (use .png for 8-bit sRGB, .pfm or .exr for linear float)",
            path.display()
        ))),
    }
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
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
    let tmp = temp_path(path);
    let fail = |e: std::io::Error| {
        let _ = fs::remove_file(&tmp);
        Error::input(format!("{}: cannot write output: {e}", path.display()))
    };
    let mut f = fs::File::create(&tmp).map_err(fail)?;
    f.write_all(bytes).map_err(fail)?;
    f.sync_all().map_err(fail)?;
    drop(f);
    fs::rename(&tmp, path).map_err(fail)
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
