//! A system's row of the registry ([`SystemEntry`]): how its scenario files
//! are recognised and parsed, its model files loaded, and what it adds to
//! `feasible bench` and `feasible reproduce`. The list of rows is
//! [`crate::systems::SYSTEMS`].

use crate::paper::PaperExperiments;

use super::{AppError, Measurement, Model, SystemScenario};

/// How a scenario file without a top-level `system` key is recognised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Implied {
    /// Only by its `system` key.
    Never,
    /// By a top-level table of this name (`[road]`: the car).
    ByTable(&'static str),
    /// When no other row claims the file (the unicycle robot).
    Otherwise,
}

/// A system's own measurements in `feasible bench` (`quick`: fewer repeats).
pub type OwnBench = fn(bool) -> Result<Vec<Measurement>, AppError>;

/// Parses and checks scenario TOML of one system (text, source name).
pub type ParseScenario = fn(&str, &str) -> Result<Box<dyn SystemScenario>, AppError>;

/// One row of the registry: a system kind, how to recognise and parse its
/// scenario files, and how to recognise and load its model files.
///
/// A new system registers by adding its row to [`crate::systems::SYSTEMS`]; the command
/// line, the Python package and the loaders find it there.
#[derive(Debug)]
pub struct SystemEntry {
    /// The value of a scenario file's top-level `system` key.
    pub key: &'static str,
    /// How a file without a `system` key is recognised.
    pub implied: Implied,
    /// Parses and checks scenario TOML (`source_name` names it in errors).
    pub parse: ParseScenario,
    /// Whether a model file (its JSON) is this system's (by its `features`,
    /// or its `type`).
    pub owns_model: fn(&serde_json::Value) -> bool,
    /// Loads a model file of this system; `needed` says, in a wrong-kind
    /// error, what the caller needs.
    pub load_model: fn(&str, &str) -> Result<Model, AppError>,
    /// How a model file of this system is named in wrong-kind errors
    /// ("an overtaking model (car features)").
    pub model_what: &'static str,
    /// How a loaded model is named in mismatch errors ("an overtaking model").
    pub model_kind: &'static str,
    /// Short tag of its models (Python's `Model.kind`: "robot", "car", "acc").
    pub model_tag: &'static str,
    /// Its model files' feature names, for the message on a file of no system.
    pub model_features_hint: fn() -> String,
    /// The canonical key of a `--features` choice of this system, if it is one.
    pub feature_key: fn(&str) -> Option<&'static str>,
    /// Its `--features` choices, for the message on an unknown one (`None`: it has none).
    pub features_hint: fn() -> Option<String>,
    /// Its own measurements in `feasible bench` (`quick`: fewer repeats),
    /// beside the ones every system gets; `None`: none.
    pub bench: Option<OwnBench>,
    /// Its experiments of `feasible reproduce` (the paper's tables and
    /// figures, or an example beside them), run in registry order; `None`:
    /// it takes no part in the reproduction.
    pub paper: Option<PaperExperiments>,
}
