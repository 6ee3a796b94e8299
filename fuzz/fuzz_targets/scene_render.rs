//! Fuzzes what happens after a scene loads: BVH build, `validate()`, and a tiny render in both
//! paths. Any scene the loader accepts must render without a panic, however extreme its values.
//! The same bounds as `scene_toml`, tighter: at most `MAX_RENDER_SPHERES` spheres and an 8×8 image.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use wavetrace::accel::{Accel, SphereSearch};
use wavetrace::bvh::BuildParams;
use wavetrace::render::{self, Mode};

const MAX_RENDER_SPHERES: usize = 2000;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if !wavetrace::scene::load::fuzz_input_is_bounded(text) {
        return;
    }
    let Ok(mut scene) =
        wavetrace::scene::load_str(text, "fuzz.toml", Path::new("/nonexistent-fuzz-base"))
    else {
        return;
    };
    if scene.spheres.len() > MAX_RENDER_SPHERES {
        return;
    }
    scene.camera.width = scene.camera.width.min(8);
    scene.camera.height = scene.camera.height.min(8);
    scene.settings.max_depth = scene.settings.max_depth.min(4);
    let bounds = wavetrace::accel::sphere_bounds(&scene);
    let accel = Accel::new(scene, SphereSearch::Bvh, BuildParams::default());
    if let Some(bvh) = &accel.sphere_bvh {
        let leaf_order = wavetrace::accel::sphere_bounds(&accel.scene);
        assert_eq!(bounds.len(), leaf_order.len());
        bvh.validate(&leaf_order).expect("BVH invariants");
    }
    for mode in [Mode::Packet, Mode::Reference] {
        let _ = render::render(&accel, mode, &|| {});
    }
});
