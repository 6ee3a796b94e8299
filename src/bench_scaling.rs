//! `wavetrace bench --scaling`: build and frame time over 1e3..1e6 field spheres, 1 and 2 threads.

use crate::bench::BenchArgs;
use crate::error::Result;

pub fn run(_a: &BenchArgs) -> Result<()> {
    Err(crate::error::Error::input(
        "bench --scaling: not yet implemented",
    ))
}
