//! Fuzzes the plain-text sphere-list parser (`x y z radius material_index` per line).
//! The first byte picks the scene's material count (0..=7) so the range check is fuzzed too.
#![no_main]

use libfuzzer_sys::fuzz_target;
use wavetrace::scene::Spheres;

fuzz_target!(|data: &[u8]| {
    let Some((&first, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    let mut out = Spheres::default();
    let before = out.clone();
    match wavetrace::scene::sphere_list::parse_sphere_list(
        text,
        "fuzz.txt",
        (first & 7) as usize,
        &mut out,
    ) {
        Ok(()) => {
            // Everything accepted is finite with a positive radius and an in-range material.
            for i in 0..out.len() {
                assert!(out.cx[i].is_finite() && out.cy[i].is_finite() && out.cz[i].is_finite());
                assert!(out.r[i] > 0.0 && out.r[i].is_finite());
                assert!((out.material[i] as usize) < (first & 7) as usize);
            }
        }
        Err(_) => assert_eq!(
            out, before,
            "a failed parse must leave the output unchanged"
        ),
    }
});
