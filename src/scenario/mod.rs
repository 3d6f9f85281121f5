//! What a system provides to be used by every entry point (the command
//! line, the Python package, `feasible bench`): one value behind one trait,
//! [`SystemScenario`], and its registry row [`SystemEntry`]; the errors
//! ([`AppError`], [`ScenarioError`]), the checks every path applies
//! ([`Checker`] and `checks`), model files of any system ([`Model`]), runs
//! and the options of `simulate` and `montecarlo` (`run`), and the bodies a
//! system's implementation calls with its learning problem (`generic`).
//!
//! It sits below [`crate::systems`], which implement it, and names no
//! system; [`crate::api`] adds the entry points that look systems up in the
//! registry (load a scenario by name, a model file by its features).

mod checks;
mod entry;
mod generic;
mod measure;
mod model;
mod run;

pub use checks::*;
pub use entry::*;
pub use generic::*;
pub use measure::*;
pub use model::*;
pub use run::*;

use std::any::Any;
use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

use crate::core::controller::{ControlError, RowError};
use crate::core::learned::{FeatureMap, Hypersurface, MAX_FEATURES};
use crate::core::plant::{Learned, Plant};
use crate::core::simulate::{Outcome, SimError, Trajectory};
use crate::core::system::ControlAffine;
use crate::learn::feedback::{IterationRow, LearnError, LearnSettings, Progress};
use crate::learn::metrics::Evaluation;
use crate::learn::model::{ModelError, ModelFile};
use crate::learn::problem::{
    LearningProblem, Region, label_all_uncached, sample_features, sample_many,
};

/// Errors of the entry points and of a system's implementation.
#[derive(Debug, Error)]
pub enum AppError {
    /// Loading or checking a scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Loading or checking a model file.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Training or evaluating.
    #[error(transparent)]
    Learn(#[from] LearnError),
    /// Simulating.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Labelling.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// An automatic row could not be built.
    #[error(transparent)]
    Hocbf(#[from] crate::core::barrier::HocbfError),
    /// A system's own run failed (writing its files, a random-map study).
    #[error(transparent)]
    Run(Box<dyn std::error::Error + Send + Sync>),
    /// Writing an output file or folder.
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    /// An argument is out of range.
    #[error("{0}")]
    Input(String),
}

/// An obstacle of a scenario's map, as plain data.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ObstacleInfo {
    /// Label on figures.
    pub label: String,
    /// Its type's name.
    pub type_name: String,
    /// Its disks `(x, y, safe radius)` in world coordinates.
    pub disks: Vec<(f64, f64, f64)>,
}

/// The learned rows of a model at states: `a` (n × S × M), `c` (n × S), and `M`.
pub type LearnedRows = (Vec<f64>, Vec<f64>, usize);

/// A scenario of one system kind: everything the command line and the
/// Python package do with it. A system implements this for its scenario type
/// and registers a [`SystemEntry`] row; the defaults are what a system
/// without maps of destinations does (no run options, no random-map study).
pub trait SystemScenario: Send + Sync + Debug {
    /// Its registry row.
    fn entry(&self) -> &'static SystemEntry;
    /// The scenario's name.
    fn name(&self) -> &str;
    /// The scenario itself, for its system's code to downcast.
    fn as_any(&self) -> &dyn Any;
    /// What the scenario allows but probably does not mean (printed as warnings).
    fn warnings(&self) -> Vec<String> {
        Vec::new()
    }
    /// Names of the coordinates of a labelled state.
    fn sample_names(&self) -> Result<Vec<String>, AppError>;
    /// The default label horizon of its learning problem.
    fn horizon(&self) -> Result<usize, AppError>;
    /// What the scenario's model must be, for messages
    /// ("scenario `acc` needs an ACC model").
    fn needed(&self) -> String;
    /// Loads a model file for this scenario, with a plain message when it is
    /// another system's.
    fn load_model(&self, path: &str) -> Result<Model, AppError> {
        (self.entry().load_model)(path, &self.needed())
    }
    /// Labels `values` (row-major, [`Self::sample_names`] per row) at
    /// `horizon` (default: the scenario's) with the learned rows of `model`
    /// in the QP: `1` feasible for the horizon, `-1` infeasible within it,
    /// `0` not admissible.
    fn label(
        &self,
        values: &[f64],
        horizon: Option<usize>,
        model: Option<&Model>,
    ) -> Result<Vec<i8>, AppError>;
    /// Labels `values` as [`Self::label`] does, with the viability oracle
    /// (`docs/method.md`, section 9.1): `1` where the plain QP's closed loop
    /// stays feasible for the horizon or some control sequence holding input
    /// vertices keeps every hard row satisfiable, `-1` where neither, `0` not
    /// admissible. The search is the scenario's [`LearnSettings::viability`].
    fn viability(&self, values: &[f64], horizon: Option<usize>) -> Result<Vec<i8>, AppError>;
    /// The learning settings `train` uses.
    fn learn_settings(&self) -> Result<LearnSettings, AppError>;
    /// Feedback training from `seed`; `features` picks a feature map by key.
    fn train(
        &self,
        features: Option<&str>,
        seed: u64,
        settings: Option<LearnSettings>,
        progress: Progress<'_>,
    ) -> Result<TrainedModel, AppError>;
    /// Whether [`Self::write_training_figures`] applies.
    fn has_training_figures(&self) -> bool {
        false
    }
    /// Writes the training scatter of every iteration into `dir`.
    fn write_training_figures(&self, _trained: &TrainedModel, _dir: &Path) -> Result<(), AppError> {
        Err(AppError::Input(format!(
            "--figures applies to robot scenarios, not to `{}`",
            self.name()
        )))
    }
    /// In-band rate, generalization and coverage of `model` on `samples`
    /// states per band from `seed`.
    fn evaluate(&self, model: &Model, samples: usize, seed: u64) -> Result<Evaluation, AppError>;
    /// Whether the [`SimOptions`] other than the defaults apply.
    fn takes_run_options(&self) -> bool {
        false
    }
    /// One closed-loop run with the learned rows of `model`, if any.
    fn simulate(&self, model: Option<&Model>, opts: &SimOptions) -> Result<RunRecord, AppError>;
    /// The runs of `feasible simulate` (every case with `opts.all_cases`),
    /// writing its files into `out` when given (trajectory CSVs,
    /// `summary.json`, figures, `outcomes.csv`). By default one
    /// [`Self::simulate`] run, written by [`Self::write_run`].
    fn simulate_to(
        &self,
        model: Option<&Model>,
        opts: &SimOptions,
        out: Option<&Path>,
    ) -> Result<SimulateReport, AppError> {
        if let Some(out) = out {
            crate::io::check_output_dir(out)?;
        }
        let run = self.simulate(model, opts)?;
        if let Some(out) = out {
            self.write_run(model, &run, out)?;
        }
        Ok(SimulateReport::single(run))
    }
    /// Writes the files of one run into the folder `out` (checked by
    /// [`crate::io::check_output_dir`]): by default `trajectory.csv`,
    /// `trajectory.svg` when [`Self::run_figure`] draws one, and
    /// `summary.json` (the run's facts).
    fn write_run(
        &self,
        model: Option<&Model>,
        run: &RunRecord,
        out: &Path,
    ) -> Result<(), AppError> {
        crate::io::create_dir(out)?;
        write_file(out, "trajectory.csv", run.csv.as_bytes())?;
        if let Some(svg) = self.run_figure(run, model.is_some())? {
            write_file(out, "trajectory.svg", svg.as_bytes())?;
        }
        write_file(out, "summary.json", pretty_json(&run.facts)?.as_bytes())
    }
    /// The figure of one run (`trajectory.svg`), `learned` when it ran with
    /// a model; `None` (the default) when the system draws none.
    fn run_figure(&self, _run: &RunRecord, _learned: bool) -> Result<Option<String>, AppError> {
        Ok(None)
    }
    /// Compares controllers on random maps (`feasible montecarlo`).
    fn montecarlo(
        &self,
        _opts: &MonteCarloOptions,
        _events: Events<'_>,
    ) -> Result<MonteCarloReport, AppError> {
        Err(AppError::Input(format!(
            "montecarlo is not available for system `{}`: it draws random maps of disk obstacles and needs a robot scenario, not `{}`",
            self.entry().key,
            self.name()
        )))
    }
    /// `n` states of `region` (the band or the generalization band) from
    /// `seed`, row-major in the columns of [`Self::sample_names`].
    fn sample(&self, n: usize, region: Region, seed: u64) -> Result<Vec<f64>, AppError>;
    /// [`first_qps_of`] on this system's learning problem.
    fn first_qps(&self, values: &[f64], keep: Option<&mut Vec<FirstQp>>)
    -> Result<usize, AppError>;
    /// Features `z` (n × D) of the states `values` (n × [`Self::sample_names`])
    /// as `model` reads them.
    fn model_features(&self, model: &Model, values: &[f64]) -> Result<Vec<f64>, AppError>;
    /// The learned rows of `model` at the states `values`.
    fn learned_rows(&self, model: &Model, values: &[f64]) -> Result<LearnedRows, AppError>;
    /// The obstacles of the map (empty for a system without a map).
    fn obstacles(&self) -> Vec<ObstacleInfo> {
        Vec::new()
    }
    /// The start state of a map (`None` for a system without a map).
    fn start(&self) -> Option<Vec<f64>> {
        None
    }
    /// The destination of a map.
    fn destination(&self) -> Option<[f64; 2]> {
        None
    }
    /// The training reference point and destination while labelling.
    fn training_reference(&self) -> Option<([f64; 2], [f64; 2])> {
        None
    }
}

/// The three methods of [`SystemScenario`] every scenario type with a
/// `name` field writes alike: `entry` (the registry row `$entry`), `name`
/// and `as_any`.
#[macro_export]
macro_rules! scenario_basics {
    ($entry:expr) => {
        fn entry(&self) -> &'static $crate::scenario::SystemEntry {
            &$entry
        }
        fn name(&self) -> &str {
            &self.name
        }
        fn as_any(&self) -> &dyn std::any::Any {
            self
        }
    };
}

/// The error of a run option given to a system without them.
pub fn no_run_options(scenario: &dyn SystemScenario, opts: &SimOptions) -> Result<(), AppError> {
    let given = opts.destination.is_some()
        || opts.relax_bounds
        || opts.detour_clearance.is_some()
        || opts.all_cases;
    if given && !scenario.takes_run_options() {
        return Err(AppError::Input(format!(
            "--destination, --all-destinations, --relax-bounds and --detour-clearance apply to robot scenarios, not to `{}`",
            scenario.name()
        )));
    }
    Ok(())
}

/// Writes `contents` to `dir/name` atomically.
pub fn write_file(dir: &Path, name: &str, contents: &[u8]) -> Result<(), AppError> {
    crate::io::write_atomic(&dir.join(name), contents)?;
    Ok(())
}

/// `value` as pretty JSON (the `summary.json` layout).
pub fn pretty_json<T: Serialize>(value: &T) -> Result<String, AppError> {
    serde_json::to_string_pretty(value).map_err(|e| AppError::Input(e.to_string()))
}
