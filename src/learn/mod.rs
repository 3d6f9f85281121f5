//! Learning feasibility constraints (paper §IV; `docs/method.md`, section 8),
//! for any problem stated through the core.
//!
//! [`problem`] (a sampling region around an unsafe-set type, the situation
//! each sample stands for, and the parallel, deterministic labeller) →
//! [`svm`] (the poly-2 SVM and its exact quadratic form `H(z) = zᵀQz + qᵀz + c`)
//! → [`feedback`] (the feedback loop: replace or join, Wilson stop, best
//! measured surface) → [`metrics`] (rate, generalization, coverage) →
//! [`model`] (the model file). [`labeller`] says where the loop's labels are
//! computed: here, or by a labeller that ships them to other machines.

pub mod feedback;
pub mod labeller;
pub mod metrics;
pub mod model;
pub mod problem;
pub mod settings;
pub mod svm;

pub use feedback::{
    Combine, IterationCounts, IterationRow, LearnError, LearnSettings, Progress, Trained, train,
    train_with,
};
pub use metrics::{Evaluation, Measured, evaluate, evaluate_with, format_evaluation, format_table};
pub use problem::{LearningProblem, Region};
