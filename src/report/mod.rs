//! Figures, the reproduction of the paper and the benchmarks.
//!
//! [`plot`] draws SVG figures (no fonts needed); [`reproduce`] runs every
//! experiment of the paper into one self-contained report; [`bench`](mod@bench)
//! measures the solver, the labeller and training against references;
//! [`progress`] shows the progress of long work on the command line.

pub mod bench;
pub mod plot;
pub mod progress;
pub mod reproduce;
pub mod summary;
