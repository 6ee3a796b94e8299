//! Measurement reports built on the library's API: `bench` (frame and per-class timing), the
//! generator-size scaling sweep, the speed-against-error `accuracy` report, and the table, timing
//! and plot helpers they share.

pub mod accuracy;
pub mod bench;
pub mod plot;
pub mod scaling;
pub mod table;
pub mod timing;
