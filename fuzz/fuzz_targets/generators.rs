//! Fuzzes the generators and the values derived from them near the f32 limits (grid and field
//! spacings, radii, origins and centres up to and beyond 3.4e38): any scene the loader accepts
//! has finite sphere centres, radii and r², and renders an 8×8 frame of finite pixels in both
//! paths. The bytes pick the parameters (`scene::load::fuzz_generator_text`); the same check
//! runs on tests/fuzz_regressions/generators in the normal test suite.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use wavetrace::accel::{Accel, SphereSearch};
use wavetrace::bvh::BuildParams;
use wavetrace::render::{self, Mode};

fuzz_target!(|data: &[u8]| {
    let text = wavetrace::scene::load::fuzz_generator_text(data);
    let Ok(scene) = wavetrace::scene::load_str(&text, "fuzz.toml", Path::new("/nonexistent")) else {
        return;
    };
    let s = &scene.spheres;
    for i in 0..s.len() {
        let (c, r) = (s.center(i), s.r[i]);
        assert!(c.iter().all(|v| v.is_finite()), "sphere {i} centre {c:?}\n{text}");
        assert!(r.is_finite() && (r * r).is_finite(), "sphere {i} radius {r}\n{text}");
    }
    let accel = Accel::new(scene, SphereSearch::Bvh, BuildParams::default());
    for mode in [Mode::Packet, Mode::Reference] {
        let (fb, _) = render::render(&accel, mode, &|| {});
        assert!(
            fb.pixels.iter().flatten().all(|v| v.is_finite()),
            "{} frame has a non-finite pixel\n{text}",
            mode.name()
        );
    }
});
