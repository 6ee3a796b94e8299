//! Timing shared by the reports: wall and CPU time of frames and builds, medians, milliseconds.

use std::time::{Duration, Instant};

use crate::accel::Accel;
use crate::render::{self, Framebuffer, Mode, Stats};

/// Milliseconds of `d`.
pub fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// The median of `v` (the mean of the middle two for an even count); NaN for no values.
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return f64::NAN;
    }
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}

/// The nearest-rank percentile `q` (0..=1) of `v`; NaN when empty.
pub fn percentile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let rank = (q * s.len() as f64).ceil() as usize;
    s[rank.clamp(1, s.len()) - 1]
}

/// CPU time this process has used (user + system), from /proc/self/stat; `None` elsewhere.
/// On a shared machine wall time includes the time other processes took; CPU time does not.
pub fn process_cpu_time() -> Option<Duration> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    // The kernel reports in USER_HZ, which is 100 on every Linux target Rust supports.
    Some(Duration::from_millis(ticks * 10))
}

/// Renders `accel` in `mode`, returning the image, stats and wall time.
pub fn timed_render(accel: &Accel, mode: Mode) -> (Framebuffer, Stats, Duration) {
    let start = Instant::now();
    let (fb, stats) = render::render(accel, mode, &|| {});
    (fb, stats, start.elapsed())
}

/// Times `frames` frames after a warm-up; returns per-frame wall times, the CPU time per frame
/// (all threads, averaged over the frames) and the stats of one frame.
pub fn time_frames(accel: &Accel, mode: Mode, frames: usize) -> (Vec<f64>, Option<f64>, Stats) {
    let (_, stats) = render::render(accel, mode, &|| {});
    let mut times = Vec::new();
    let cpu_start = process_cpu_time();
    for _ in 0..frames.max(1) {
        times.push(ms(timed_render(accel, mode).2));
    }
    let cpu = cpu_start
        .zip(process_cpu_time())
        .map(|(a, b)| ms(b.saturating_sub(a)) / times.len() as f64);
    (times, cpu, stats)
}
