//! The reproduction of the paper and the benchmarks (the figures they
//! draw come from [`crate::plot`]).
//!
//! `reproduce` runs every
//! experiment of the paper into one self-contained report; `bench`
//! measures the solver, the labeller and training against references;
//! `progress` shows the progress of long work on the command line.
//! `reproduce` and `summary` need the crate feature `report`, `bench` the
//! feature `bench`, `progress` the feature `cli` (all on by default).

#[cfg(feature = "bench")]
pub mod bench;
#[cfg(feature = "cli")]
pub mod progress;
#[cfg(feature = "report")]
pub mod reproduce;
#[cfg(feature = "report")]
pub mod summary;
