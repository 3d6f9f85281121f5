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

use std::any::Any;
use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

use crate::core::controller::{ControlError, RowError};
use crate::core::learned::{FeatureMap, Hypersurface, MAX_FEATURES};
use crate::core::plant::Plant;
use crate::core::simulate::{Outcome, SimError, Trajectory};
use crate::core::system::ControlAffine;
use crate::learn::feedback::{IterationRow, LearnError, LearnSettings, Progress};
use crate::learn::metrics::Evaluation;
use crate::learn::model::{ModelError, ModelFile, read_text};
use crate::learn::problem::{LearningProblem, label_all_uncached, sample_features};
use crate::systems::{
    SYSTEMS, ScenarioError, SystemEntry, model_file_features, model_system, scenario_source,
    system_of,
};

/// Errors of the entry points.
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

/// The typed model file of a system, behind a trait object: what every
/// system's model has ([`ModelFile`] of the system's obstacle type).
pub trait ModelData: Send + Sync + Debug {
    /// The file as pretty JSON (the bytes `feasible train` writes).
    fn to_json(&self) -> Result<String, ModelError>;
    /// The training table.
    fn table(&self) -> &[IterationRow];
    /// The final evaluation.
    fn evaluation(&self) -> &Evaluation;
    /// Feature names.
    fn features(&self) -> &[String];
    /// The hypersurfaces whose rows the QP uses.
    fn hypersurfaces(&self) -> Vec<Hypersurface>;
    /// The learning settings it was trained with.
    fn settings(&self) -> &LearnSettings;
    /// Label horizon it was trained at.
    fn horizon(&self) -> usize;
    /// The scenario it was trained on.
    fn scenario(&self) -> &str;
    /// The training seed.
    fn seed(&self) -> u64;
    /// The typed file, for its system to downcast.
    fn as_any(&self) -> &dyn Any;
}

impl<T> ModelData for ModelFile<T>
where
    T: Serialize + DeserializeOwned + Debug + Send + Sync + 'static,
{
    fn to_json(&self) -> Result<String, ModelError> {
        ModelFile::to_json(self)
    }
    fn table(&self) -> &[IterationRow] {
        &self.table
    }
    fn evaluation(&self) -> &Evaluation {
        &self.evaluation
    }
    fn features(&self) -> &[String] {
        &self.features
    }
    fn hypersurfaces(&self) -> Vec<Hypersurface> {
        ModelFile::hypersurfaces(self)
    }
    fn settings(&self) -> &LearnSettings {
        &self.settings
    }
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn scenario(&self) -> &str {
        &self.scenario
    }
    fn seed(&self) -> u64 {
        self.seed
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// A model file of any registered system: its registry row and the typed file.
#[derive(Clone, Debug)]
pub struct Model {
    entry: &'static SystemEntry,
    file: Arc<dyn ModelData>,
}

impl Model {
    /// The model `file` of the system of `entry`.
    pub fn new<T>(entry: &'static SystemEntry, file: ModelFile<T>) -> Self
    where
        T: Serialize + DeserializeOwned + Debug + Send + Sync + 'static,
    {
        Self {
            entry,
            file: Arc::new(file),
        }
    }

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

    /// The typed file, when it is a `ModelFile<T>` (its system's obstacle type `T`).
    pub fn file<T: 'static>(&self) -> Option<&ModelFile<T>> {
        self.file.as_any().downcast_ref()
    }

    /// Its system's registry key.
    pub fn system(&self) -> &'static str {
        self.entry.key
    }
    /// What kind of model it is, for messages ("a robot model").
    pub fn kind(&self) -> &'static str {
        self.entry.model_kind
    }
    /// The short tag of its kind ("robot", "car", "acc").
    pub fn tag(&self) -> &'static str {
        self.entry.model_tag
    }
    /// The file as pretty JSON.
    pub fn to_json(&self) -> Result<String, ModelError> {
        self.file.to_json()
    }
    /// Writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), AppError> {
        let json = self.to_json()?;
        crate::io::write_atomic(path, json.as_bytes()).map_err(|e| AppError::Input(e.to_string()))
    }
    /// The training table.
    pub fn table(&self) -> &[IterationRow] {
        self.file.table()
    }
    /// The final evaluation.
    pub fn evaluation(&self) -> &Evaluation {
        self.file.evaluation()
    }
    /// Feature names.
    pub fn features(&self) -> &[String] {
        self.file.features()
    }
    /// The hypersurfaces whose rows the QP uses.
    pub fn hypersurfaces(&self) -> Vec<Hypersurface> {
        self.file.hypersurfaces()
    }
    /// The learning settings it was trained with.
    pub fn settings(&self) -> &LearnSettings {
        self.file.settings()
    }
    /// Label horizon it was trained at.
    pub fn horizon(&self) -> usize {
        self.file.horizon()
    }
    /// The scenario it was trained on.
    pub fn scenario(&self) -> &str {
        self.file.scenario()
    }
    /// The training seed.
    pub fn seed(&self) -> u64 {
        self.file.seed()
    }
}

/// The typed file of `model`, or the error that it is not the model `needed`
/// says (`"scenario `x` needs an ACC model"`).
pub fn typed_model<'a, T: 'static>(
    model: &'a Model,
    needed: &str,
) -> Result<&'a ModelFile<T>, AppError> {
    model
        .file::<T>()
        .ok_or_else(|| AppError::Input(format!("the model is {}; {needed}", model.kind())))
}

/// One iteration's first batch of robot samples with their labels.
pub type LabelledBatch = Vec<([f64; 4], i8)>;

/// What `train` produced.
pub struct TrainedModel {
    /// The model file.
    pub model: Model,
    /// The first batch of each iteration (robot scenarios, for the Fig. 5 scatter).
    pub samples: Option<Vec<LabelledBatch>>,
    /// The name of the feature map used.
    pub features: String,
}

/// One closed-loop run, as columns.
#[derive(Clone, Debug)]
pub struct RunRecord {
    /// Names of the state coordinates.
    pub state_names: Vec<String>,
    /// Names of the controls.
    pub control_names: Vec<String>,
    /// Time of each row.
    pub t: Vec<f64>,
    /// States, row-major (rows × state dimension).
    pub states: Vec<f64>,
    /// Controls, row-major (rows × control dimension), NaN where none was applied.
    pub controls: Vec<f64>,
    /// `ok` per row with a control; the last row carries the outcome.
    pub status: Vec<&'static str>,
    /// How the run ended.
    pub outcome: Outcome,
    /// The one-line summary.
    pub summary: String,
    /// Minimum clearance over the run.
    pub min_clearance: f64,
    /// Time of the first infeasible QP.
    pub infeasible_at: Option<f64>,
    /// Rows that blocked it.
    pub blocking: Vec<String>,
    /// The trajectory as CSV.
    pub csv: String,
    /// The facts of the run (`summary.json`).
    pub facts: crate::core::simulate::RunSummary,
}

impl RunRecord {
    /// The record of `traj`, a run of `sys`, with its summary line and CSV.
    pub fn of<Sys: ControlAffine<N, M>, const N: usize, const M: usize>(
        sys: &Sys,
        traj: &Trajectory<N, M>,
        summary: String,
        csv: String,
    ) -> Self {
        Self {
            state_names: sys.state_names().map(String::from).to_vec(),
            control_names: sys.control_names().map(String::from).to_vec(),
            t: traj.steps.iter().map(|s| s.t).collect(),
            states: traj.steps.iter().flat_map(|s| s.state).collect(),
            controls: traj
                .steps
                .iter()
                .flat_map(|s| s.control.unwrap_or([f64::NAN; M]))
                .collect(),
            status: (0..traj.steps.len()).map(|k| traj.status(k)).collect(),
            outcome: traj.outcome(),
            summary,
            min_clearance: traj.min_clearance,
            infeasible_at: traj.infeasible_at,
            blocking: traj.blocking.iter().map(|t| t.to_string()).collect(),
            csv,
            facts: traj.run_summary(),
        }
    }
}

/// Options of [`SystemScenario::simulate`] and [`SystemScenario::simulate_to`].
/// Systems without a map of destinations take only the defaults
/// ([`SystemScenario::takes_run_options`]).
#[derive(Clone, Debug, Default)]
pub struct SimOptions {
    /// Destination (default: the scenario's).
    pub destination: Option<[f64; 2]>,
    /// Sensor seed.
    pub seed: u64,
    /// Drop the control box.
    pub relax_bounds: bool,
    /// Activation clearance of the detour tie-break (0: off; default: the scenario's).
    pub detour_clearance: Option<f64>,
    /// Run every test case of the scenario (`--all-destinations`).
    pub all_cases: bool,
}

/// What [`SystemScenario::simulate_to`] ran and printed.
#[derive(Clone, Debug, Default)]
pub struct SimulateReport {
    /// Warnings (printed on stderr).
    pub warnings: Vec<String>,
    /// The lines `simulate` prints.
    pub lines: Vec<String>,
    /// Each run with its case name (one entry without `all_cases`).
    pub runs: Vec<(String, RunRecord)>,
}

/// A learned constraint of a Monte-Carlo controller: a model file, or a
/// model in memory (Python's `Model`).
#[derive(Clone, Debug)]
pub enum ModelSource {
    /// The path of a model file.
    File(String),
    /// A loaded or trained model, `name`d in the controller's name.
    Loaded {
        /// How the controller's name shows it.
        name: String,
        /// The model.
        model: Model,
    },
}

impl ModelSource {
    /// The command line's `--constraint` values: one controller per value,
    /// files joined by commas (`a.json,b.json`) for one controller with a
    /// model per type.
    pub fn groups(flags: &[String]) -> Result<Vec<Vec<ModelSource>>, AppError> {
        flags
            .iter()
            .map(|flag| {
                let group: Vec<ModelSource> = flag
                    .split(',')
                    .filter(|p| !p.is_empty())
                    .map(|p| ModelSource::File(p.to_owned()))
                    .collect();
                if group.is_empty() {
                    return Err(AppError::Input(format!(
                        "--constraint {flag:?}: no model file in it"
                    )));
                }
                Ok(group)
            })
            .collect()
    }

    /// How the controller's name shows it (a file's stem).
    pub fn name(&self) -> String {
        match self {
            ModelSource::File(path) => Path::new(path)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| path.clone()),
            ModelSource::Loaded { name, .. } => name.clone(),
        }
    }

    /// The model, read from its file if it is one.
    pub fn model(&self, scenario: &dyn SystemScenario) -> Result<Model, AppError> {
        match self {
            ModelSource::File(path) => scenario.load_model(path),
            ModelSource::Loaded { model, .. } => Ok(model.clone()),
        }
    }
}

impl std::fmt::Display for ModelSource {
    /// The path of a file, the name of a model in memory.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModelSource::File(path) => f.write_str(path),
            ModelSource::Loaded { name, .. } => f.write_str(name),
        }
    }
}

/// Options of [`SystemScenario::montecarlo`] (`feasible montecarlo`).
#[derive(Clone, Debug)]
pub struct MonteCarloOptions {
    /// Learned constraints, one controller per group (a model per obstacle
    /// type in a group). Empty: train each type's default in-process.
    pub constraints: Vec<Vec<ModelSource>>,
    /// Episodes exported as scenario files into `out`.
    pub export_episodes: Vec<usize>,
    /// Another scenario whose types the maps mix in.
    pub mix: Option<String>,
    /// Number of random episodes.
    pub episodes: usize,
    /// Master seed.
    pub seed: u64,
    /// Folder for the figure, the CSV and exported episodes.
    pub out: Option<PathBuf>,
    /// Gain of the braking-distance baseline.
    pub braking_gain: f64,
    /// Samples per point of the gain grid.
    pub grid_samples: usize,
    /// No messages (the grid) on the log.
    pub quiet: bool,
}

impl Default for MonteCarloOptions {
    fn default() -> Self {
        Self {
            constraints: Vec::new(),
            export_episodes: Vec::new(),
            mix: None,
            episodes: 1000,
            seed: 1,
            out: None,
            braking_gain: 1.0,
            grid_samples: 10_000,
            quiet: false,
        }
    }
}

impl MonteCarloOptions {
    /// Checks the numbers, naming the command-line flag.
    pub fn validate(&self) -> Result<(), AppError> {
        let bad = |m: String| Err(AppError::Input(m));
        crate::systems::unicycle::montecarlo::check_episodes(self.episodes)
            .map_err(|e| AppError::Input(e.to_string()))?;
        if !(self.braking_gain.is_finite() && self.braking_gain > 0.0) {
            return bad("--braking-gain must be a positive number".into());
        }
        if !self.export_episodes.is_empty() && self.out.is_none() {
            return bad("--export-episode needs --out DIR".into());
        }
        if let Some(&k) = self.export_episodes.iter().find(|&&k| k >= self.episodes) {
            return bad(format!(
                "--export-episode {k}: the run has episodes 0..{}",
                self.episodes
            ));
        }
        if self.grid_samples == 0 {
            return bad("--grid-samples must be at least 1".into());
        }
        if let Some(k) = self.constraints.iter().position(Vec::is_empty) {
            return bad(format!("constraints: group {k} has no model in it"));
        }
        // Before the controllers are trained and the episodes run.
        if let Some(dir) = &self.out {
            crate::io::check_output_dir(dir)?;
        }
        Ok(())
    }
}

/// What a long operation reports while it runs.
pub enum Event<'a> {
    /// Stage `phase` of `what` (a training run), `done` of `total` steps.
    Stage {
        /// Which run ("train robot-regular").
        what: &'a str,
        /// The stage.
        phase: &'a str,
        /// Steps done.
        done: usize,
        /// Steps in all (0: unknown).
        total: usize,
    },
    /// `done` of `total` items (episodes) finished.
    Count {
        /// What is counted.
        what: &'a str,
        /// Finished.
        done: usize,
        /// In all.
        total: usize,
    },
    /// A stage of `what` ended.
    Finished(&'a str),
    /// A line for the log (stderr).
    Message(&'a str),
    /// A warning (stderr, `warning: ` in front).
    Warning(&'a str),
}

/// Where [`Event`]s go.
pub type Events<'a> = &'a (dyn Fn(Event<'_>) + Sync);

/// What [`SystemScenario::montecarlo`] measured.
#[derive(Clone, Debug)]
pub struct MonteCarloReport {
    /// One summary per controller (`{"name", "episodes", "infeasible", ...}`).
    pub controllers: serde_json::Value,
    /// The table `feasible montecarlo` prints (with its heading and the files written).
    pub text: String,
    /// Files written.
    pub written: Vec<PathBuf>,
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
        Ok(SimulateReport {
            warnings: Vec::new(),
            lines: vec![run.summary.clone()],
            runs: vec![(String::new(), run)],
        })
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
        fn entry(&self) -> &'static $crate::systems::SystemEntry {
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

/// Loads a built-in scenario by name or a TOML file by path.
pub fn load(name_or_path: &str) -> Result<Box<dyn SystemScenario>, AppError> {
    let (text, name, entry) = scenario_source(name_or_path)?;
    (entry.parse)(&text, &name)
}

/// Parses scenario TOML of any system (`source_name` names it in errors).
pub fn from_toml(text: &str, source_name: &str) -> Result<Box<dyn SystemScenario>, AppError> {
    (system_of(text, source_name)?.parse)(text, source_name)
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

/// The largest sample count per band of `evaluate`.
pub const MAX_SAMPLES: usize = 10_000_000;
/// The largest worker-thread count.
pub const MAX_THREADS: usize = 1024;

/// Rejects a count outside `1..=max`; the message names `what`.
fn check_count(what: &str, value: usize, max: usize) -> Result<(), AppError> {
    if (1..=max).contains(&value) {
        Ok(())
    } else {
        Err(AppError::Input(format!(
            "{what} must be in 1..={max}, got {value}"
        )))
    }
}

/// Rejects a label horizon outside `1..=`[`crate::learn::problem::MAX_HORIZON`].
pub fn check_horizon(horizon: Option<usize>) -> Result<(), AppError> {
    horizon.map_or(Ok(()), |h| {
        check_count("horizon", h, crate::learn::problem::MAX_HORIZON)
    })
}

/// Rejects a sample count outside `1..=`[`MAX_SAMPLES`].
pub fn check_samples(samples: usize) -> Result<(), AppError> {
    check_count("samples", samples, MAX_SAMPLES)
}

/// Rejects a worker-thread count outside `1..=`[`MAX_THREADS`].
pub fn check_threads(threads: usize) -> Result<(), AppError> {
    check_count("threads", threads, MAX_THREADS)
}

/// A rayon pool of `threads` workers (`None`: one per core), checked.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, AppError> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        check_threads(n)?;
        builder = builder.num_threads(n);
    }
    builder
        .build()
        .map_err(|e| AppError::Input(format!("cannot start {threads:?} worker threads: {e}")))
}

/// A command-line parser of a whole number checked by `check`, for
/// `--horizon`, `--samples` and `--threads` (the message names the flag).
fn parse_checked(s: &str, check: fn(usize) -> Result<(), AppError>) -> Result<usize, String> {
    let n: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("expected a whole number, got `{s}`"))?;
    check(n).map_err(|e| e.to_string())?;
    Ok(n)
}

/// Parses `--horizon` ([`check_horizon`]).
pub fn parse_horizon(s: &str) -> Result<usize, String> {
    parse_checked(s, |h| check_horizon(Some(h)))
}

/// Parses `--samples` ([`check_samples`]).
pub fn parse_samples(s: &str) -> Result<usize, String> {
    parse_checked(s, check_samples)
}

/// Parses `--threads` ([`check_threads`]).
pub fn parse_threads(s: &str) -> Result<usize, String> {
    parse_checked(s, check_threads)
}

/// `feasible label`: labels the states of the CSV `text` (named
/// `source_name` in errors; columns [`SystemScenario::sample_names`]) at
/// `horizon` with the learned rows of `model`, and returns the CSV
/// `label` column. With `shard`, every row is read and checked but only
/// the shard's rows are labelled.
pub fn label_csv(
    scenario: &dyn SystemScenario,
    text: &str,
    source_name: &str,
    horizon: usize,
    model: Option<&Model>,
    shard: Option<crate::io::Shard>,
) -> Result<String, AppError> {
    check_horizon(Some(horizon))?;
    let names = scenario.sample_names()?;
    let header: Vec<&str> = names.iter().map(String::as_str).collect();
    let rows = crate::io::parse_numeric_csv(text, &header, source_name)?;
    let range = shard.map_or(0..rows.len(), |s| s.range(rows.len()));
    let values: Vec<f64> = rows[range.clone()].iter().flatten().copied().collect();
    let labels = scenario
        .label(&values, Some(horizon), model)
        .map_err(|e| match shard {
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

/// Checks states before they are labelled: `values` (row-major) make rows
/// of the columns `names`, each a finite number of magnitude at most
/// [`crate::systems::MAX_MAGNITUDE`]; the error names the state and column.
pub fn check_states(names: &[String], values: &[f64]) -> Result<(), AppError> {
    let k = names.len();
    if !values.len().is_multiple_of(k) {
        return Err(AppError::Input(format!(
            "{} numbers do not make rows of {k} ({})",
            values.len(),
            names.join(", ")
        )));
    }
    let max = crate::systems::MAX_MAGNITUDE;
    if let Some(i) = values
        .iter()
        .position(|v| !(v.is_finite() && v.abs() <= max))
    {
        return Err(AppError::Input(format!(
            "state {} column `{}` is {:?}: expected a finite number of magnitude at most {max:e}",
            i / k,
            names[i % k],
            values[i]
        )));
    }
    Ok(())
}

/// Parses `values` (row-major, one sample per row) into samples of `problem`
/// and labels them with `surfaces`.
pub fn label_values<L, const N: usize, const M: usize>(
    problem: &L,
    values: &[f64],
    surfaces: &[Hypersurface],
    horizon: Option<usize>,
) -> Result<Vec<i8>, AppError>
where
    L: LearningProblem<N, M>,
{
    let names = problem.sample_names();
    let k = names.len();
    check_states(&names, values)?;
    let samples: Vec<L::Sample> = values
        .chunks(k)
        .filter_map(|c| problem.sample_from(c))
        .collect();
    // A user's own states: labelled every time (the label cache serves the
    // repeated draws of training, and would make a timing loop measure it).
    match label_all_uncached(problem, &samples, surfaces, horizon) {
        Ok(labels) => Ok(labels.into_iter().map(|l| l.as_i8()).collect()),
        Err(e) => {
            // Name the first state that fails (labelled alone, on the error path only).
            let bad = (0..samples.len()).find(|&i| {
                label_all_uncached(problem, &samples[i..=i], surfaces, horizon).is_err()
            });
            Err(match bad {
                Some(i) => AppError::Input(format!(
                    "state {i} ({}): {e}",
                    names
                        .iter()
                        .zip(&values[i * k..(i + 1) * k])
                        .map(|(n, v)| format!("{n} = {v}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )),
                None => e.into(),
            })
        }
    }
}

/// Features `z` (n × D) of the samples in `values` (n × k).
pub fn features_of<L, const N: usize, const M: usize>(problem: &L, values: &[f64]) -> Vec<f64>
where
    L: LearningProblem<N, M>,
{
    let k = problem.sample_names().len();
    let d = problem.features().dim();
    let mut out = Vec::with_capacity(values.len() / k.max(1) * d);
    let mut z = [0.0; MAX_FEATURES];
    for chunk in values.chunks_exact(k.max(1)) {
        if let Some(sample) = problem.sample_from(chunk) {
            sample_features(problem, &sample, &mut z[..d]);
            out.extend_from_slice(&z[..d]);
        }
    }
    out
}

/// The learned rows of `surfaces` at each sample of `values` (its first obstacle).
pub fn rows_of<L, const N: usize, const M: usize>(
    problem: &L,
    values: &[f64],
    surfaces: &[Hypersurface],
) -> Result<LearnedRows, AppError>
where
    L: LearningProblem<N, M>,
{
    let k = problem.sample_names().len();
    let mut a = Vec::new();
    let mut c = Vec::new();
    for chunk in values.chunks_exact(k.max(1)) {
        let sample = problem
            .sample_from(chunk)
            .ok_or_else(|| AppError::Input(format!("a state needs {k} numbers")))?;
        let s = problem.situation(&sample);
        let o = s
            .obstacles
            .first()
            .ok_or_else(|| AppError::Input("the scenario places no obstacle".into()))?;
        for h in surfaces {
            let (row, _) = problem
                .plant()
                .learned_row(problem.features(), h, &s.x, s.t, o)
                .map_err(|e: RowError| AppError::Control(e.into()))?;
            a.extend_from_slice(&row.a);
            c.push(row.c);
        }
    }
    Ok((a, c, M))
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
