//! The vocabulary of the paper's experiments, shared by every system that
//! takes part in `feasible reproduce` and by the report that assembles them.
//!
//! It sits below [`crate::systems`] (which run the experiments, each in its
//! own `paper` module) and above [`crate::plot`] (the figures they draw), so
//! no system reaches into the report layer:
//!
//! - [`section`]: what an experiment returns ([`Section`]: facts for
//!   `results.json`, claims with verdicts, document blocks, figures, files)
//!   and what it runs with ([`PaperContext`]);
//! - [`verdict`]: the verdict and large-gap rules (a 95 % Wilson interval,
//!   [`crate::learn::metrics::wilson_interval`], against the paper's figure);
//! - [`study`]: a training study (Tables I–II, the overtaking and ACC
//!   iterations) and the tables that compare it with the paper.

pub mod section;
pub mod study;
pub mod verdict;

pub use section::{
    Block, Cell, Claim, Figure, GlossaryEntry, PaperContext, PaperExperiments, ReportError,
    ReproduceOptions, Section, SettingsItem, StageTime, Verdict,
};
pub use study::{PaperTable, Study};
