//! The overlay: lines of text drawn into the window's 0RGB framebuffer over a dimmed box, in the
//! DejaVu Sans Mono the `dejavu` crate embeds, rasterized with `ab_glyph` (no system fonts).
//!
//! The screenshot is written from the frame, not from this buffer, so it never has the overlay.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};

/// Text height in pixels: readable at 1280×720 and small enough for ten lines in a corner.
pub const TEXT_PX: f32 = 15.0;
/// Padding around the text, in pixels.
const PAD: i32 = 6;
/// The box behind the text keeps this share of the picture's brightness (out of 256).
pub const BOX_KEEP: u32 = 90;
/// Text colour (0RGB): a light warm grey, readable on the dimmed box over any picture.
const TEXT_RGB: [u32; 3] = [235, 235, 225];

pub struct Overlay {
    font: FontRef<'static>,
    scale: PxScale,
}

impl Default for Overlay {
    fn default() -> Self {
        Self::new()
    }
}

impl Overlay {
    pub fn new() -> Self {
        let font = FontRef::try_from_slice(dejavu::sans_mono::regular())
            .expect("the embedded DejaVu Sans Mono parses");
        Overlay {
            font,
            scale: PxScale::from(TEXT_PX),
        }
    }

    /// The width and height in pixels the box for `lines` takes.
    pub fn box_size(&self, lines: &[String]) -> (i32, i32) {
        let s = self.font.as_scaled(self.scale);
        let line_h = (s.height() + s.line_gap()).ceil() as i32;
        let widest = lines
            .iter()
            .map(|l| {
                l.chars()
                    .map(|c| s.h_advance(self.font.glyph_id(c)))
                    .sum::<f32>()
            })
            .fold(0.0f32, f32::max);
        (
            widest.ceil() as i32 + 2 * PAD,
            line_h * lines.len() as i32 + 2 * PAD,
        )
    }

    /// Draws `lines` at the top-left corner of `buf` (`width` × `height`, 0RGB, row-major).
    pub fn draw(&self, buf: &mut [u32], width: usize, height: usize, lines: &[String]) {
        if lines.is_empty() || width == 0 || height == 0 {
            return;
        }
        let (bw, bh) = self.box_size(lines);
        let (bw, bh) = ((bw as usize).min(width), (bh as usize).min(height));
        for row in buf.chunks_exact_mut(width).take(bh) {
            for p in &mut row[..bw] {
                let c = |shift: u32| ((*p >> shift & 0xff) * BOX_KEEP / 256) << shift;
                *p = c(16) | c(8) | c(0);
            }
        }
        let s = self.font.as_scaled(self.scale);
        let line_h = (s.height() + s.line_gap()).ceil();
        for (k, line) in lines.iter().enumerate() {
            let baseline = PAD as f32 + s.ascent() + k as f32 * line_h;
            let mut x = PAD as f32;
            for c in line.chars() {
                let id = self.font.glyph_id(c);
                let glyph = id.with_scale_and_position(self.scale, point(x, baseline));
                x += s.h_advance(id);
                let Some(outline) = self.font.outline_glyph(glyph) else {
                    continue;
                };
                let b = outline.px_bounds();
                outline.draw(|gx, gy, coverage| {
                    let px = b.min.x as i32 + gx as i32;
                    let py = b.min.y as i32 + gy as i32;
                    if px < 0 || py < 0 || px as usize >= width || py as usize >= height {
                        return;
                    }
                    let a = (coverage.clamp(0.0, 1.0) * 256.0) as u32;
                    let p = &mut buf[py as usize * width + px as usize];
                    let blend = |shift: u32, t: u32| {
                        let under = *p >> shift & 0xff;
                        ((under * (256 - a) + t * a) / 256) << shift
                    };
                    *p = blend(16, TEXT_RGB[0]) | blend(8, TEXT_RGB[1]) | blend(0, TEXT_RGB[2]);
                });
            }
        }
    }
}
