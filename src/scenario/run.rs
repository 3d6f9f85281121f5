//! Closed-loop runs and the options of `simulate` and `montecarlo`, the same
//! for every system: a run as columns, the options, the events of long work.

use super::*;
use crate::core::closed_loop::{ClosedLoop, ControllerKind};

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
    /// The closed-loop controller (`--controller`; default: the scenario's
    /// `[closed_loop] controller`).
    pub controller: Option<ControllerKind>,
}

/// The `[closed_loop]` table of a scenario file (the robot's adds
/// `detour_clearance`): which closed-loop controller runs it
/// (`docs/method.md`, sections 2.1 and 4.1). Labels never depend on it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClosedLoopTable {
    /// `"default"` (sampled-data check, deadlock escape, learned rows relaxed
    /// on conflict) or `"paper"` (the paper's loop exactly).
    #[serde(default)]
    pub controller: ControllerKind,
}

impl ClosedLoopTable {
    /// The controller of this table unless `opts` names one.
    pub fn kind(&self, opts: &SimOptions) -> ControllerKind {
        opts.controller.unwrap_or(self.controller)
    }

    /// The closed loop of [`Self::kind`].
    pub fn closed_loop(&self, opts: &SimOptions) -> ClosedLoop {
        ClosedLoop::new(self.kind(opts))
    }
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

impl SimulateReport {
    /// The report of one run: its summary line, no warnings.
    pub fn single(run: RunRecord) -> Self {
        Self {
            warnings: Vec::new(),
            lines: vec![run.summary.clone()],
            runs: vec![(String::new(), run)],
        }
    }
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
    /// The closed-loop controller of every compared controller (default:
    /// the scenario's `[closed_loop] controller`).
    pub controller: Option<ControllerKind>,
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
            controller: None,
        }
    }
}

impl MonteCarloOptions {
    /// Checks the numbers, naming the command-line flag.
    pub fn validate(&self) -> Result<(), AppError> {
        let bad = |m: String| Err(AppError::Input(m));
        if !(1..=MAX_EPISODES).contains(&self.episodes) {
            return bad(format!(
                "episodes {}: expected 1 to {MAX_EPISODES}",
                self.episodes
            ));
        }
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
