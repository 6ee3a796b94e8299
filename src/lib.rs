//! wavetrace: a data-oriented Whitted ray tracer with an 8-wide packet path and a scalar reference.
//!
//! The crate is split by responsibility: `scene` owns the SoA scene and its file format, `simd` is
//! the only module that names `wide`, `geometry` holds the ray/primitive kernels (scalar and 8-wide
//! side by side), `bvh` the acceleration structure, `render` the two renderers, `image_io` output,
//! and `metrics` the comparison of two framebuffers.

pub mod accel;
pub mod accuracy;
pub mod bench;
pub mod bench_scaling;
pub mod bvh;
pub mod cli;
pub mod error;
pub mod geometry;
pub mod image_io;
pub mod interrupt;
pub mod limits;
pub mod metrics;
pub mod plot;
pub mod real;
pub mod render;
pub mod scene;
pub mod simd;
pub mod tolerance;
