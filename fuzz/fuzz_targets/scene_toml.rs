//! Fuzzes the scene loader: TOML syntax, deserialization and every semantic check.
//!
//! Inputs that would legitimately generate more than `MAX_FUZZ_SPHERES` spheres are skipped: the
//! loader accepts them (a million-sphere field is the headline scene) but they take seconds, which
//! would hide real bugs behind timeouts. Counts too large for memory or a primitive id are still
//! fuzzed, since the loader must refuse those before allocating. Sphere lists with absolute or `..`
//! paths are skipped so the fuzzer cannot read `/dev/zero` or the machine's files.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if !wavetrace::scene::load::fuzz_input_is_bounded(text) {
        return;
    }
    let _ = wavetrace::scene::load_str(text, "fuzz.toml", Path::new("/nonexistent-fuzz-base"));
});
