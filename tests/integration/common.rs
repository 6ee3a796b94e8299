//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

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
