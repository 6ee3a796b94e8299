//! The two renderers and what they share: the framebuffer, the shading constants, the modes.
//!
//! `policy` holds every knob, `camera` the primary rays; `reference` is the scalar oracle (f32 or
//! f64), `packet` the 8-wide wavefront product and `wave` its reflection queue. Both renderers
//! take an `Accel` and return a linear-RGB `Framebuffer` and `Stats`.

pub mod camera;
pub mod packet;
pub mod policy;
pub mod reference;
pub mod stats;
pub mod wave;

use crate::accel::Accel;
pub use stats::Stats;

/// Rows per band and the side of a packet-path tile. 16 measured faster than 8 (more reflection
/// rays per wave, so fuller packets) and than 32 (no gain, coarser load balancing).
pub const TILE: usize = 16;

/// Linear RGB, row-major, y down.
#[derive(Clone, Debug, PartialEq)]
pub struct Framebuffer {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
}

impl Framebuffer {
    pub fn new(width: u32, height: u32) -> Self {
        Framebuffer {
            width,
            height,
            pixels: vec![[0.0; 3]; width as usize * height as usize],
        }
    }

    pub fn get(&self, x: u32, y: u32) -> [f32; 3] {
        self.pixels[(y * self.width + x) as usize]
    }
}

/// Which renderer to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Scalar reference in f32: the packet path's formulas, one ray at a time.
    Reference,
    /// Scalar reference in f64: the ground truth.
    Reference64,
    /// The 8-wide packet wavefront.
    Packet,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Reference => "reference",
            Mode::Reference64 => "reference64",
            Mode::Packet => "packet",
        }
    }
}

/// Renders one frame in `mode` on the current rayon pool.
///
/// Measured and not kept (2026-12-23, Intel Xeon, 2 threads, three alternating rounds, frame
/// medians of 7): one framebuffer reused from frame to frame in the benches (reset by a
/// `memset`, no fresh pages for the kernel to fault in and zero): dense field 1M
/// 67.6/67.9/67.6 → 68.3/67.9/67.9 ms, million_spheres 42.2/43.0/42.4 → 42.1/42.4/42.4 ms.
pub fn render(accel: &Accel, mode: Mode, progress: &(dyn Fn() + Sync)) -> (Framebuffer, Stats) {
    match mode {
        Mode::Reference => reference::render::<f32>(accel, progress),
        Mode::Reference64 => reference::render::<f64>(accel, progress),
        Mode::Packet => packet::render(accel, progress),
    }
}

/// How many bands (progress steps) a frame has.
pub fn bands(height: u32) -> u64 {
    (height as usize).div_ceil(TILE) as u64
}

/// Pixels whose primary ray hits a different primitive (or hits where the other misses) in the
/// packet path and in the `reference` mode. Both run on the same `Accel`.
pub fn primary_mismatches(accel: &Accel, reference: Mode) -> usize {
    let packet = packet::primary_ids(accel);
    let other = match reference {
        Mode::Reference => reference::primary_ids::<f32>(accel),
        Mode::Reference64 => reference::primary_ids::<f64>(accel),
        Mode::Packet => packet::primary_ids(accel),
    };
    packet.iter().zip(&other).filter(|(a, b)| a != b).count()
}

/// Runs `f` on a rayon pool of `threads` workers (or the global pool).
pub fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> crate::error::Result<T> + Send,
) -> crate::error::Result<T> {
    match threads {
        None => f(),
        Some(_) => thread_pool(threads)?.install(f),
    }
}

/// A rayon pool of `threads` workers (all cores when `None`), with `--threads` checked. The
/// viewer owns one, since its window loop must stay on the main thread.
pub fn thread_pool(threads: Option<usize>) -> crate::error::Result<rayon::ThreadPool> {
    use crate::error::Error;
    match threads {
        Some(0) => Err(Error::input("--threads 0: need at least one thread")),
        Some(n) if n > 1024 => Err(Error::input(format!("--threads {n}: at most 1024"))),
        t => {
            let n = t.unwrap_or(0);
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| Error::input(format!("cannot start {n} threads: {e}")))
        }
    }
}

/// Worker threads of the pool the caller runs on.
pub fn threads_in_use() -> usize {
    rayon::current_num_threads()
}
