//! Fuzzes the Wavefront OBJ parser (`scene::mesh::parse_obj`, which `[[meshes]] obj = ...` uses):
//! it must return a mesh or an error, never panic; an accepted mesh's faces index its vertices.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = wavetrace::scene::mesh::parse_obj(data, "fuzz.obj") {
        let n = mesh.positions.len();
        for f in &mesh.faces {
            assert!(f.iter().all(|&v| (v as usize) < n), "face {f:?} of {n} vertices");
        }
    }
});
