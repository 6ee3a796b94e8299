//! `wavetrace accuracy`: speed against error for every knob, against the f64 reference.

use clap::Args;
use std::path::PathBuf;

use crate::error::Result;

#[derive(Args, Debug)]
pub struct AccuracyArgs {
    /// Scene files (TOML).
    pub scenes: Vec<PathBuf>,
}

pub fn run(_a: &AccuracyArgs) -> Result<()> {
    Err(crate::error::Error::input("accuracy: not yet implemented"))
}
