//! How far one framebuffer is from another: linear-RGB max and mean absolute error, PSNR, the
//! 8-bit sRGB pixels that differ, non-finite pixels; and the difference heatmap.

use crate::output::image::to_srgb8;
use crate::render::Framebuffer;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImageError {
    /// Largest absolute channel difference, linear RGB.
    pub max_abs: f64,
    /// Mean absolute channel difference, linear RGB.
    pub mean_abs: f64,
    /// Peak signal-to-noise ratio in dB with peak 1.0 over linear RGB clamped to [0, 1] (what the
    /// PNG shows); infinite when the clamped images are identical.
    pub psnr: f64,
    /// Pixels whose 8-bit sRGB codes differ in any channel.
    pub pixels_8bit_differ: usize,
    /// Pixels whose 8-bit sRGB codes differ by more than 1 in any channel.
    pub pixels_8bit_off_by_more_than_1: usize,
    /// Pixels of the tested image with a NaN or infinite channel.
    pub non_finite: usize,
    /// Index of the pixel with the largest difference.
    pub worst_pixel: usize,
    pub pixel_count: usize,
}

impl ImageError {
    pub fn share_8bit_differ(&self) -> f64 {
        self.pixels_8bit_differ as f64 / self.pixel_count.max(1) as f64
    }
}

/// Compares `test` against `reference` (same size).
pub fn compare(test: &Framebuffer, reference: &Framebuffer) -> ImageError {
    assert_eq!(
        (test.width, test.height),
        (reference.width, reference.height)
    );
    let mut e = ImageError {
        pixel_count: test.pixels.len(),
        ..Default::default()
    };
    let (mut sum_abs, mut sum_sq) = (0.0f64, 0.0f64);
    for (i, (a, b)) in test.pixels.iter().zip(&reference.pixels).enumerate() {
        if a.iter().any(|c| !c.is_finite()) {
            e.non_finite += 1;
        }
        let mut code_diff = 0i32;
        for c in 0..3 {
            let d = (a[c] as f64 - b[c] as f64).abs();
            let d = if d.is_nan() { f64::INFINITY } else { d };
            if d > e.max_abs {
                e.max_abs = d;
                e.worst_pixel = i;
            }
            sum_abs += d;
            let clamp = |x: f32| {
                if x.is_nan() {
                    0.0
                } else {
                    x.clamp(0.0, 1.0) as f64
                }
            };
            let dc = clamp(a[c]) - clamp(b[c]);
            sum_sq += dc * dc;
            code_diff = code_diff.max((to_srgb8(a[c]) as i32 - to_srgb8(b[c]) as i32).abs());
        }
        if code_diff > 0 {
            e.pixels_8bit_differ += 1;
        }
        if code_diff > 1 {
            e.pixels_8bit_off_by_more_than_1 += 1;
        }
    }
    let n = (3 * e.pixel_count.max(1)) as f64;
    e.mean_abs = sum_abs / n;
    let mse = sum_sq / n;
    e.psnr = if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (1.0 / mse).log10()
    };
    e
}

/// The heatmap's scale: errors at or below `HEAT_MIN` are black, at or above `HEAT_MAX` white,
/// log-spaced in between through blue, magenta, red and yellow.
pub const HEAT_MIN: f64 = 1e-7;
pub const HEAT_MAX: f64 = 1e-1;

/// Maps an absolute error to a heat colour (8-bit RGB) on the log scale above.
pub fn heat_color(err: f64) -> [u8; 3] {
    if err.is_nan() || err >= HEAT_MAX {
        return [255, 255, 255];
    }
    if err <= HEAT_MIN {
        return [0, 0, 0];
    }
    let s = ((err.log10() - HEAT_MIN.log10()) / (HEAT_MAX.log10() - HEAT_MIN.log10())) as f32;
    // Piecewise ramp: black → blue → magenta → red → yellow.
    let stops: [[f32; 3]; 5] = [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    let f = s * 4.0;
    let i = (f as usize).min(3);
    let t = f - i as f32;
    let c = |k: usize| ((stops[i][k] * (1.0 - t) + stops[i + 1][k] * t) * 255.0 + 0.5) as u8;
    [c(0), c(1), c(2)]
}

/// The per-pixel maximum channel difference as a heatmap, 8-bit RGB bytes.
pub fn heatmap(test: &Framebuffer, reference: &Framebuffer) -> Vec<u8> {
    test.pixels
        .iter()
        .zip(&reference.pixels)
        .flat_map(|(a, b)| {
            let d = (0..3)
                .map(|c| (a[c] as f64 - b[c] as f64).abs())
                .fold(0.0f64, |m, x| if x.is_nan() { f64::NAN } else { m.max(x) });
            heat_color(d)
        })
        .collect()
}
