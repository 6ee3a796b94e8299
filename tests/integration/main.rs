//! The integration tests, one binary with one module per area. Every shared helper (scene
//! loading, `Rng`, `TempDir`, the walk over `scenes/`) is defined once, in `common`.

mod analytic;
mod bvh;
mod cli;
mod common;
mod equivalence;
mod kernels;
mod mesh;
mod model;
mod particles;
mod props;
mod reliability;
mod report_input;
mod simd;
mod stability;
mod tolerance;
mod view;
