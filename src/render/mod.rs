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
use rayon::prelude::*;
pub use stats::Stats;
use std::mem::MaybeUninit;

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

    /// Renders a `width`×`height` frame in bands of `TILE` rows on the rayon pool and adds up
    /// their `Stats`: `band(scratch, index, pixels)` renders band `index` into its pixels, which
    /// it gets zeroed; `scratch()` makes a worker's reusable buffers (rayon's `map_init`).
    ///
    /// The workers take the bands one at a time in image order (`par_bridge`), not as rayon
    /// splits an indexed range (each worker a half of the frame, stealing halves of halves):
    /// the two threads then trace neighbouring bands, whose rays read much the same grid
    /// cells, and the frame ends with whichever bands are last in the image rather than in a
    /// split (a band's pixels depend on nothing but the band, and `Stats` are sums of counts,
    /// so the order changes neither). Measured 2026-12-24 (AMD EPYC, packet path, in-process
    /// pairs, new / old, medians of 21 pair ratios, 2 threads): dense field 1M 0.973 and 0.974
    /// (faster in 15 and 21 of 21), million_spheres 0.990 and 0.985 (16, 17), dense_field_100k
    /// 0.996 (14), sphere_cube 0.990 (16), mirror_hall 0.953 (21 of 21). Ordered instead by
    /// the bands' times in the previous frame, longest first (for the shortest tail): dense
    /// field 1M 0.992, million_spheres 0.992, sphere_cube 0.981 — no better, and it needs the
    /// previous frame's times, so not kept. Bottom to top instead (so that a frame would end on
    /// its sky): dense field 1M 0.998, million_spheres 1.003, sphere_cube 0.969, mirror_hall
    /// 1.048 (slower in 19 of 21) — not kept.
    ///
    /// Each band is zeroed by the task that renders it, not the whole frame by one `memset`
    /// before the bands start (`Framebuffer::new`: `calloc` of a block the allocator had reused,
    /// 11 MB at 1280×720, on one thread while the other waited; and the band's rows are then in
    /// cache when it is traced). Measured 2026-12-24 (AMD EPYC, packet path, in-process pairs,
    /// new / old, medians of 21 pair ratios, 2 threads): million_spheres 0.977 (faster in 21 of
    /// 21) and 0.983 (17), dense field 1M 0.979 (15) and 0.990 (15), dense_field_100k 0.977
    /// (18), sphere_cube 0.981 (19), mirror_hall 0.995 (16); 1 thread, million_spheres 0.990
    /// (15 of 15).
    ///
    /// What the threads leave idle, measured 2026-12-24 (AMD EPYC, 2 threads, a throwaway build
    /// timing each band: one minus the bands' summed time over wall time × threads, 15 frames
    /// each, medians): 1.0% of the frame on the dense field 1M, 0.4% on million_spheres, 1.2% on
    /// the 100k field, 2.0% on sphere_cube. That bounds what finer tasks at the frame's end
    /// (a last band split in two, say) could recover.
    pub fn render_bands<T: Send>(
        width: u32,
        height: u32,
        scratch: impl Fn() -> T + Sync + Send,
        band: impl Fn(&mut T, usize, &mut [[f32; 3]]) -> Stats + Sync + Send,
    ) -> (Framebuffer, Stats) {
        let n = width as usize * height as usize;
        let mut pixels: Vec<[f32; 3]> = Vec::with_capacity(n);
        let stats = pixels.spare_capacity_mut()[..n]
            .chunks_mut(width as usize * TILE)
            .enumerate()
            .par_bridge()
            .map_init(scratch, |s, (index, pixels)| band(s, index, zeroed(pixels)))
            .reduce(Stats::default, |a, b| a.merge(&b));
        // SAFETY: the chunks cover the first `n` elements of the spare capacity, and `zeroed`
        // wrote every element of each chunk before its band was rendered. (Were a band to panic,
        // the panic would leave this function before here, and the vector would be dropped
        // with length 0.)
        unsafe { pixels.set_len(n) };
        let fb = Framebuffer {
            width,
            height,
            pixels,
        };
        (fb, stats)
    }
}

/// `pixels` set to zero, as the initialised pixels they then are.
fn zeroed(pixels: &mut [MaybeUninit<[f32; 3]>]) -> &mut [[f32; 3]] {
    for p in pixels.iter_mut() {
        p.write([0.0; 3]);
    }
    // SAFETY: every element was written just above, and `MaybeUninit<T>` has the size,
    // alignment and layout of `T`.
    unsafe { &mut *(pixels as *mut [MaybeUninit<[f32; 3]>] as *mut [[f32; 3]]) }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `render_bands` must hand each band its own `TILE` rows (the last one short), zeroed,
    /// and return every pixel as the bands left it: here a frame whose height is not a multiple
    /// of `TILE`, on a pool of 3 workers, where the odd bands write nothing (their pixels must
    /// come back zero) and the even ones write their index and each pixel's position.
    #[test]
    fn render_bands_zeroes_each_band_and_keeps_what_it_wrote() {
        let (w, h) = (7u32, 2 * TILE as u32 + 5);
        let pool = thread_pool(Some(3)).unwrap();
        let (fb, stats) = pool.install(|| {
            Framebuffer::render_bands(
                w,
                h,
                || (),
                |_, index, band| {
                    let rows = if index == 2 { 5 } else { TILE };
                    assert_eq!(band.len(), rows * w as usize, "band {index}");
                    assert!(
                        band.iter().all(|p| *p == [0.0; 3]),
                        "band {index} not zeroed"
                    );
                    if index.is_multiple_of(2) {
                        for (k, p) in band.iter_mut().enumerate() {
                            *p = [index as f32 + 1.0, k as f32, 0.5];
                        }
                    }
                    let mut s = Stats::default();
                    s.rays[0] = 1;
                    s
                },
            )
        });
        assert_eq!(
            (fb.width, fb.height, fb.pixels.len()),
            (w, h, (w * h) as usize)
        );
        assert_eq!(stats.rays[0], 3, "one Stats per band, added up");
        for y in 0..h {
            for x in 0..w {
                let index = y as usize / TILE;
                let k = (y as usize % TILE) * w as usize + x as usize;
                let want = if index.is_multiple_of(2) {
                    [index as f32 + 1.0, k as f32, 0.5]
                } else {
                    [0.0; 3]
                };
                assert_eq!(fb.get(x, y), want, "pixel ({x}, {y})");
            }
        }
    }
}
