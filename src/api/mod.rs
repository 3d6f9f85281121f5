//! One entry point for every registered system, used by the command line and
//! the Python package: load a scenario of any system by name or path, label
//! states, train and evaluate a learned constraint, simulate the closed loop
//! (into a folder with its figures), run the random-map study where a system
//! has one.
//!
//! A system kind is one value behind one trait, [`SystemScenario`], found
//! through the registry's rows ([`crate::systems::SYSTEMS`]); nothing here
//! names a system. Its models are [`Model`]s: the typed file of the system
//! behind a trait object ([`ModelData`]), so that a file is written back byte
//! for byte as it was trained. Bad input (a sample of the wrong length, NaN, a
//! model of another system) is an [`AppError`] naming what is wrong.
//!
//! The interface a system implements is [`crate::scenario`], re-exported
//! here; this module adds the entry points that look systems up in the
//! registry.

pub use crate::scenario::*;
pub use crate::systems::{from_toml, load};

use crate::learn::model::{ModelError, read_text};
use crate::systems::{SYSTEMS, model_file_features, model_system};

impl Model {
    /// Loads a model file of any system, told apart by its `features`.
    pub fn load(path: &str) -> Result<Self, AppError> {
        let text = read_text(path)?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| ModelError::Parse {
                path: path.to_owned(),
                message: e.to_string(),
            })?;
        let features = model_file_features(&value);
        match model_system(&value) {
            Some(entry) => (entry.load_model)(path, entry.model_kind),
            None => {
                let hints: Vec<String> =
                    SYSTEMS.iter().map(|e| (e.model_features_hint)()).collect();
                Err(ModelError::Invalid {
                    path: path.to_owned(),
                    field: "features".into(),
                    message: format!(
                        "{features:?} are the features of no system's model ({})",
                        hints.join("; ")
                    ),
                }
                .into())
            }
        }
    }
}

/// Parses a scenario of any system from JSON with the fields of its TOML
/// file (Python's `feasible.System`): the JSON becomes TOML, so that one
/// parser and one set of checks serve both.
pub fn from_json(text: &str, source_name: &str) -> Result<Box<dyn SystemScenario>, AppError> {
    let parse_err = |message: String| ScenarioError::Parse {
        source_name: source_name.to_owned(),
        message,
    };
    let value: toml::Value = serde_json::from_str(text).map_err(|e| parse_err(e.to_string()))?;
    let toml = toml::to_string(&value).map_err(|e| {
        parse_err(format!(
            "{e} (a scenario has no null values, and its top level is a table)"
        ))
    })?;
    from_toml(&toml, source_name)
}

/// The canonical key of a `--features` choice of any system, or the message
/// listing every system's choices.
pub fn feature_key(key: &str) -> Result<&'static str, String> {
    if let Some(k) = SYSTEMS.iter().find_map(|e| (e.feature_key)(key)) {
        return Ok(k);
    }
    let hints: Vec<String> = SYSTEMS.iter().filter_map(|e| (e.features_hint)()).collect();
    Err(format!(
        "unknown features `{key}`: expected `paper` or, {}",
        hints.join("; ")
    ))
}

/// What [`label_csv`] asks of each state.
#[derive(Clone, Copy, Debug)]
pub enum LabelOracle<'a> {
    /// The QP's closed loop for the horizon, with the learned rows of the model if any.
    ClosedLoop(Option<&'a Model>),
    /// The viability oracle ([`SystemScenario::viability`]): some control
    /// sequence keeps every hard row satisfiable for the horizon.
    Viability,
}

/// `feasible label`: labels the states of the CSV `text` (named
/// `source_name` in errors; columns [`SystemScenario::sample_names`]) at
/// `horizon` as `oracle` says, and returns the CSV
/// `label` column. With `shard`, every row is read and checked but only
/// the shard's rows are labelled.
pub fn label_csv(
    scenario: &dyn SystemScenario,
    text: &str,
    source_name: &str,
    horizon: usize,
    oracle: LabelOracle<'_>,
    shard: Option<crate::io::Shard>,
) -> Result<String, AppError> {
    check_horizon(Some(horizon))?;
    let names = scenario.sample_names()?;
    let header: Vec<&str> = names.iter().map(String::as_str).collect();
    let rows = crate::io::parse_numeric_csv(text, &header, source_name)?;
    let range = shard.map_or(0..rows.len(), |s| s.range(rows.len()));
    let values: Vec<f64> = rows[range.clone()].iter().flatten().copied().collect();
    let labels = match oracle {
        LabelOracle::ClosedLoop(model) => scenario.label(&values, Some(horizon), model),
        LabelOracle::Viability => scenario.viability(&values, Some(horizon)),
    };
    let labels = labels.map_err(|e| match shard {
        Some(s) => AppError::Input(format!(
            "--shard {s}: data rows {} to {} of the input (its states counted from 0): {e}",
            range.start + 1,
            range.end
        )),
        None => e,
    })?;
    let mut out = String::from("label\n");
    for l in labels {
        out.push_str(&format!("{l}\n"));
    }
    Ok(out)
}
