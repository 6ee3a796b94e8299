//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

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
    let mut s = scene::load(&scenes_dir().join(name)).expect("shipped scene must load");
    s.camera.width = w;
    s.camera.height = h;
    s
}

pub fn accel(scene: Scene) -> Accel {
    Accel::new(scene, SphereSearch::Bvh, BuildParams::default())
}

pub fn brute(scene: Scene) -> Accel {
    Accel::new(scene, SphereSearch::BruteForce, BuildParams::default())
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
