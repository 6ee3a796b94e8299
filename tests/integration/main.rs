//! The integration tests, one binary with one module per area.

mod bvh;
mod cli;
mod common;
mod equivalence;
mod mesh;
mod model;
mod props;
mod reliability;
