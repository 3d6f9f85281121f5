//! The reproduction of the paper and the benchmarks (the figures they
//! draw come from [`crate::plot`]).
//!
//! [`reproduce`] runs every
//! experiment of the paper into one self-contained report; `bench`
//! measures the solver, the labeller and training against references;
//! `progress` shows the progress of long work on the command line.
//! `bench` needs the crate feature `bench`, `progress` the feature `cli`
//! (both on by default).

#[cfg(feature = "bench")]
pub mod bench;
#[cfg(feature = "cli")]
pub mod progress;
pub mod reproduce;
pub mod summary;
