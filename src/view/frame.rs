//! One frame of the viewer, without a window: the knobs the keys change, applied to the `Accel`;
//! the render at the adaptive scale (or the heat map); its display pixels; its screenshot.
//!
//! At divisor 1 a frame is exactly `wavetrace render` of the same camera, and its screenshot is
//! written by the same encoder, so the two files are equal byte for byte.

use std::path::Path;
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::accel::Accel;
use crate::error::Result;
use crate::output::image as image_io;
use crate::render::policy::DEFAULT_EPSILON;
use crate::render::{self, Framebuffer, Mode, Stats};
use crate::scene::{ApproxMath, Camera, OffsetMode, Settings, SphereFormula};

/// What the keys change: the renderer and the speed-against-error knobs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Knobs {
    /// `Packet` or `Reference` (f32); M switches.
    pub mode: Mode,
    pub settings: Settings,
}

impl Knobs {
    pub fn toggle_mode(&mut self) {
        self.mode = match self.mode {
            Mode::Packet => Mode::Reference,
            _ => Mode::Packet,
        };
    }

    /// `[` and `]`: one bounce less or more, within 0..=the deepest the stats can hold.
    pub fn change_depth(&mut self, delta: i32) {
        let max = (render::stats::MAX_WAVES - 1) as i64;
        self.settings.max_depth =
            (self.settings.max_depth as i64 + delta as i64).clamp(0, max) as u32;
    }

    /// Scaled ↔ a fixed epsilon (the default epsilon of scene files).
    pub fn toggle_offset(&mut self) {
        self.settings.offset = match self.settings.offset {
            OffsetMode::Scaled => OffsetMode::Epsilon(DEFAULT_EPSILON),
            OffsetMode::Epsilon(_) => OffsetMode::Scaled,
        };
    }

    /// exact → estimate → estimate-newton → exact.
    pub fn cycle_approx_math(&mut self) {
        self.settings.approx_math = match self.settings.approx_math {
            ApproxMath::Exact => ApproxMath::Estimate,
            ApproxMath::Estimate => ApproxMath::EstimateNewton,
            ApproxMath::EstimateNewton => ApproxMath::Exact,
        };
    }

    /// One line for the overlay.
    pub fn describe(&self) -> String {
        let offset = match self.settings.offset {
            OffsetMode::Scaled => "scaled".to_string(),
            OffsetMode::Epsilon(e) => format!("epsilon {e:e}"),
        };
        let math = match self.settings.approx_math {
            ApproxMath::Exact => "exact",
            ApproxMath::Estimate => "estimate",
            ApproxMath::EstimateNewton => "estimate-newton",
        };
        format!(
            "max depth {} · offset {offset} · math {math} · {} · cutoff {}",
            self.settings.max_depth,
            match self.settings.sphere_formula {
                SphereFormula::Robust => "robust",
                SphereFormula::Naive => "naive",
            },
            self.settings.weight_cutoff
        )
    }
}

/// What the window loop asks the render thread for.
#[derive(Clone, Copy, Debug)]
pub struct Request {
    /// The camera at full resolution (the window's size).
    pub camera: Camera,
    pub knobs: Knobs,
    /// Render at 1/divisor of the width and height (see `adaptive`).
    pub divisor: u32,
    /// The heat map of |packet − reference| instead of a frame (always full resolution).
    pub heat: bool,
    /// The camera controller's generation this frame shows.
    pub generation: u64,
}

/// A finished frame.
pub struct Frame {
    pub request: Request,
    /// The linear image at the render size (the packet image when `heat`).
    pub fb: Framebuffer,
    /// The heat map as 8-bit RGB at the full size, when asked for.
    pub heat: Option<Vec<u8>>,
    pub stats: Stats,
    pub render_time: Duration,
    /// 0RGB display pixels at the render size (the heat map when `heat`).
    pub pixels: Vec<u32>,
}

impl Frame {
    /// Full resolution: a frame the screenshot may write as it is.
    pub fn is_full(&self) -> bool {
        self.request.divisor == 1 || self.request.heat
    }

    /// Writes the frame (without the overlay) as the PNG `wavetrace render` would write (or, for
    /// the heat map, as `compare -o` would), atomically.
    pub fn write_screenshot(&self, path: &Path) -> Result<()> {
        match &self.heat {
            Some(heat) => {
                image_io::check_writable(path)?;
                let png = image_io::encode_png(self.fb.width, self.fb.height, heat)?;
                image_io::write_atomic(path, &png)
            }
            None => image_io::write_framebuffer(path, &self.fb),
        }
    }
}

/// Applies `knobs` and `camera` to `accel` (the one place a viewer knob reaches the renderer).
fn apply(accel: &mut Accel, camera: Camera, knobs: &Knobs) {
    accel.scene.camera = camera;
    accel.scene.settings = knobs.settings;
    accel.kernels = knobs.settings.kernels();
}

/// Renders `req` on the current rayon pool.
pub fn render_frame(accel: &mut Accel, req: &Request, lut: &SrgbLut) -> Frame {
    let mut camera = req.camera;
    let divisor = if req.heat { 1 } else { req.divisor.max(1) };
    (camera.width, camera.height) =
        super::adaptive::scaled_size(camera.width, camera.height, divisor);
    apply(accel, camera, &req.knobs);
    let start = Instant::now();
    if req.heat {
        let (packet, stats) = render::render(accel, Mode::Packet, &|| {});
        let (reference, _) = render::render(accel, Mode::Reference, &|| {});
        let heat = crate::output::metrics::heatmap(&packet, &reference);
        let render_time = start.elapsed();
        let pixels = heat
            .par_chunks(3)
            .map(|c| (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32)
            .collect();
        return Frame {
            request: *req,
            fb: packet,
            heat: Some(heat),
            stats,
            render_time,
            pixels,
        };
    }
    let (fb, stats) = render::render(accel, req.knobs.mode, &|| {});
    let render_time = start.elapsed();
    let pixels = fb.pixels.par_iter().map(|p| lut.pixel(*p)).collect();
    Frame {
        request: *req,
        fb,
        heat: None,
        stats,
        render_time,
        pixels,
    }
}

/// Linear → 8-bit sRGB for the display, by table: `image_io::to_srgb8` costs a `powf` per
/// channel, ~40 ms per 1280×720 frame on one core. The table is indexed by the top
/// `32 − LUT_SHIFT` bits of the f32 (sign, exponent, 11 mantissa bits), so its relative step is
/// 2⁻¹¹ everywhere and a code is off by at most one, at a rounding boundary. The screenshot does
/// not use it: it is `to_srgb8` exactly.
pub struct SrgbLut {
    table: Vec<u8>,
}

/// f32 bits dropped from the table index (see `SrgbLut`).
const LUT_SHIFT: u32 = 12;

impl Default for SrgbLut {
    fn default() -> Self {
        Self::new()
    }
}

impl SrgbLut {
    pub fn new() -> Self {
        let top = 1.0f32.to_bits() >> LUT_SHIFT;
        let table = (0..=top)
            .into_par_iter()
            .map(|i| {
                // The middle of the bucket of f32 values that share these top bits.
                let mid = f32::from_bits((i << LUT_SHIFT) | (1 << (LUT_SHIFT - 1)));
                image_io::to_srgb8(mid)
            })
            .collect();
        SrgbLut { table }
    }

    /// One channel: NaN and ≤ 0 are black, ≥ 1 is white, as in `to_srgb8`.
    #[inline]
    pub fn code(&self, x: f32) -> u8 {
        if x >= 1.0 {
            return 255;
        }
        if !(x > 0.0) {
            return 0;
        }
        self.table[(x.to_bits() >> LUT_SHIFT) as usize]
    }

    /// A linear RGB pixel as 0RGB (softbuffer's layout).
    #[inline]
    pub fn pixel(&self, p: [f32; 3]) -> u32 {
        (self.code(p[0]) as u32) << 16 | (self.code(p[1]) as u32) << 8 | self.code(p[2]) as u32
    }
}
