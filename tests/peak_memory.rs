//! The heap peak of a command against the budget the loader checks its scene against
//! (`scene::budget`): a command that needs more than the estimate can pass the check and
//! still exhaust memory. Its own test binary, because the peak is counted by this binary's global
//! allocator; the tests take a lock so that no two run at once.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use clap::Parser;
use wavetrace::scene::budget::Estimate;

/// The system allocator, counting the bytes allocated now and their highest mark.
struct Counting;

static NOW: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded as is.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = NOW.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as is.
        unsafe { System.dealloc(ptr, layout) };
        NOW.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded as is.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            let now = NOW.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: forwarded as is.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            if new_size >= layout.size() {
                let grow = new_size - layout.size();
                let now = NOW.fetch_add(grow, Ordering::Relaxed) + grow;
                PEAK.fetch_max(now, Ordering::Relaxed);
            } else {
                NOW.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
            }
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The heap bytes `f` takes at its peak beyond what was allocated when it started.
fn peak_of(f: impl FnOnce()) -> usize {
    let start = NOW.load(Ordering::Relaxed);
    PEAK.store(start, Ordering::Relaxed);
    f();
    PEAK.load(Ordering::Relaxed).saturating_sub(start)
}

/// A fresh directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(test: &str) -> TempDir {
        let dir =
            std::env::temp_dir().join(format!("wavetrace-peak-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The shipped dense field resized to `count` spheres at 32×18, written into `dir`.
fn dense_field(dir: &Path, count: u64) -> PathBuf {
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let text = std::fs::read_to_string(scenes.join("dense_field_100k.toml")).unwrap();
    let text = text
        .replace("count = 100000", &format!("count = {count}"))
        .replace("width = 1280", "width = 32")
        .replace("height = 720", "height = 18");
    let path = dir.join("field.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs the command line `args` (after `wavetrace`) in this process; it must succeed.
fn run(args: &[&str]) {
    let cli = wavetrace::cli::Cli::try_parse_from(
        std::iter::once("wavetrace").chain(args.iter().copied()),
    )
    .expect("the command line parses");
    wavetrace::cli::run(cli).expect("the command succeeds");
}

/// The command's heap peak is within the estimate its scene was checked against.
fn assert_within_budget(test: &str, args: impl Fn(&str, &str) -> Vec<String>) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = TempDir::new(test);
    let scene = dense_field(&dir.0, 200_000);
    let out = dir.0.join("out");
    let (scene_s, out_s) = (scene.to_str().unwrap(), out.to_str().unwrap());
    let loaded = wavetrace::scene::load(&scene).unwrap();
    let budget = Estimate::of_scene(&loaded).bytes() as usize;
    drop(loaded);
    let args = args(scene_s, out_s);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let peak = peak_of(|| run(&args));
    assert!(
        peak <= budget,
        "{test}: heap peak {peak} B ({:.0} B per sphere) above the budget's {budget} B",
        peak as f64 / 200_000.0
    );
}

/// `bench` builds the accelerator `--builds` times; it used to hold the previous build through
/// the next one (about 230 B per sphere of RSS at peak against the budget's 176 B).
#[test]
fn bench_peak_is_within_the_budget() {
    assert_within_budget("bench", |scene, _| {
        ["bench", scene, "--frames", "1", "--builds", "3", "--json"]
            .map(String::from)
            .to_vec()
    });
}

/// `accuracy` measures 17 settings and the ground truth; it used to keep an accelerator for
/// each alive at once (about 1200 B per sphere at peak against the budget's 176 B).
#[test]
fn accuracy_peak_is_within_the_budget() {
    assert_within_budget("accuracy", |scene, out| {
        ["accuracy", scene, "--out", out, "--frames", "1"]
            .map(String::from)
            .to_vec()
    });
}
