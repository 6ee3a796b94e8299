//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use glam::{DVec3, Vec3A};
use wavetrace::accel::{Accel, SphereSearch};
use wavetrace::bvh::BuildParams;
use wavetrace::scene::{self, Scene};

/// The repository's `scenes/` directory.
pub fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

/// Loads a scene from text (relative paths resolve against `scenes/`).
pub fn scene_from(text: &str) -> Scene {
    scene::load_str(text, "test.toml", &scenes_dir()).expect("test scene must load")
}

/// Loads `scenes/NAME` and shrinks it to `w`×`h`.
pub fn shipped_scene(name: &str, w: u32, h: u32) -> Scene {
    resized(
        scene::load(&scenes_dir().join(name)).expect("shipped scene must load"),
        w,
        h,
    )
}

/// `s` with its camera set to `w`×`h` pixels.
pub fn resized(mut s: Scene, w: u32, h: u32) -> Scene {
    s.camera.width = w;
    s.camera.height = h;
    s
}

/// The scene with its sphere BVH and the 8-wide copy (so that the tests reach the wide walks).
pub fn accel(scene: Scene) -> Accel {
    let mut a = Accel::new(scene, SphereSearch::Bvh, BuildParams::default());
    a.build_wide();
    a
}

/// `accel` without a sphere grid (`--no-grid`), so that the packet queries walk the sphere BVH
/// whatever `GridRule` says of the scene.
pub fn bvh_only(scene: Scene) -> Accel {
    let mut a = Accel::new(scene, SphereSearch::BvhOnly, BuildParams::default());
    a.build_wide();
    assert!(a.sphere_grid.is_none(), "--no-grid built a grid");
    a
}

pub fn brute(scene: Scene) -> Accel {
    Accel::new(scene, SphereSearch::BruteForce, BuildParams::default())
}

/// A gzipped PDB file whose trailer lies: two members, 4.75 MB of `REMARK` padding and then
/// `scenes/examples/alanine_helix.pdb`, so that the trailer records only the last, small
/// member's size, which the memory estimate before reading believes. Inflating it within a
/// budget of a few MiB must stop in the padding.
pub fn gzip_with_a_lying_trailer() -> Vec<u8> {
    use std::io::Write;
    let member = |text: &[u8]| {
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(text).unwrap();
        gz.finish().unwrap()
    };
    let mut bytes = member("REMARK   1 PADDING\n".repeat(250_000).as_bytes());
    let helix = std::fs::read(scenes_dir().join("examples/alanine_helix.pdb")).unwrap();
    bytes.extend(member(&helix));
    bytes
}

/// A fresh, empty directory under the system temp dir, removed on drop. `test` and a counter
/// make the name unique within the run; the process id makes it unique across runs.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(test: &str) -> TempDir {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("wavetrace-test-{}-{test}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// The names of everything in the directory, hidden files included.
    pub fn listing(&self) -> BTreeSet<String> {
        std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect()
    }

    /// `listing` as a sorted list.
    pub fn entries(&self) -> Vec<String> {
        self.listing().into_iter().collect()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A small deterministic generator (SplitMix64), so the tests need no `rand` dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    pub fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    pub fn coin(&mut self) -> bool {
        self.next_u64() >> 63 == 0
    }

    /// `+0.0` or `-0.0`.
    pub fn zero(&mut self) -> f32 {
        if self.coin() { 0.0 } else { -0.0 }
    }

    /// A point with every coordinate uniform in `[lo, hi)`.
    pub fn vec(&mut self, lo: f32, hi: f32) -> Vec3A {
        Vec3A::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }

    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// A random unit direction (rejection-sampled in the unit ball).
    pub fn direction(&mut self) -> Vec3A {
        loop {
            let v = Vec3A::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let l2 = v.length_squared();
            if l2 > 1e-4 && l2 <= 1.0 {
                return v.normalize();
            }
        }
    }

    pub fn point_in(&mut self, lo: Vec3A, hi: Vec3A) -> Vec3A {
        Vec3A::new(
            self.range(lo.x, hi.x),
            self.range(lo.y, hi.y),
            self.range(lo.z, hi.z),
        )
    }

    /// Uniform in `[0, 1)`, in f64.
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn range_f64(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }

    /// Uniform on the unit sphere, in f64.
    pub fn direction_f64(&mut self) -> DVec3 {
        let z = self.range_f64(-1.0, 1.0);
        let phi = self.range_f64(0.0, std::f64::consts::TAU);
        let s = (1.0 - z * z).sqrt();
        DVec3::new(s * phi.cos(), s * phi.sin(), z)
    }
}

/// Every `*.toml` under `scenes/` and its subdirectories (examples, stability cases), sorted.
pub fn shipped_scene_paths() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).expect("scenes/ must be readable") {
            let path = entry.expect("directory entry").path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "toml") {
                out.push(path);
            }
        }
    }
    let mut out = Vec::new();
    walk(&scenes_dir(), &mut out);
    out.sort();
    out
}
