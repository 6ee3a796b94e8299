//! wavetrace: a data-oriented Whitted ray tracer with an 8-wide packet path and a scalar reference.
//!
//! The modules, in the order the data flows through them:
//! - `scene`: the file format, the one loading path, the memory budget and the SoA `Scene`;
//! - `simd` (the only module that names `wide`) and `real` (f32/f64 for the reference);
//! - `geometry`: ray/primitive kernels, scalar and 8-wide side by side, and the ray offset;
//! - `bvh` and `accel`: the acceleration structures and the closest/any-hit queries;
//! - `render`: the knobs (`policy`), the camera, the packet wavefront, the scalar reference;
//! - `output`: image files written atomically, framebuffer metrics, interruption;
//! - `report`: `bench`, scaling and accuracy reports, tables and plots, built on the above;
//! - `view`: the interactive viewer (window, camera controls, overlay) and `bench --orbit`;
//! - `cli`: arguments and dispatch.

/// `println!` through `output::console::stdout`, which does not panic on a stream that cannot
/// be written. The crate prints only through these three, never `println!` or `eprintln!`.
macro_rules! outln {
    () => {
        $crate::output::console::stdout(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::output::console::stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` through `output::console::stdout`.
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::output::console::stdout(format_args!($($arg)*))
    };
}

/// `eprintln!` through `output::console::stderr`.
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::output::console::stderr(format_args!("{}\n", format_args!($($arg)*)))
    };
}

pub mod scene;

pub mod real;
pub mod simd;

pub mod geometry;

pub mod accel;
pub mod bvh;
pub mod grid;
pub mod huge;

pub mod render;

pub mod output;

pub mod report;

pub mod view;

pub mod cli;
pub mod error;
