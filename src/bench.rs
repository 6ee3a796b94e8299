//! `wavetrace bench`: frame timing of a scene, and the field-generator scaling study.

use clap::Args;
use std::path::PathBuf;

use crate::error::Result;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// The scene file (TOML); not needed with --scaling.
    pub scene: Option<PathBuf>,
}

pub fn run(_a: &BenchArgs) -> Result<()> {
    Err(crate::error::Error::input("bench: not yet implemented"))
}
