//! `feasible reproduce`: every experiment of the paper from the built-in
//! defaults, into one self-contained HTML report (inline SVG, no scripts, no
//! network), a Markdown twin, and the tables as CSV and JSON.
//!
//! Experiments: Tables I and II (iteration rows, in-band test, generalization;
//! `docs/method.md`, section 10) with the paper's features and with the
//! default features of [`RobotFeatures::default_for`]; the plain and relaxed
//! robot runs (Fig. 4); the training scatter with the learned `H = 0` (Fig. 5
//! and its irregular twin); destinations a–h (Fig. 6); the irregular cases
//! (Fig. 7, also with the detour tie-break); overtaking (Fig. 8); and the
//! adaptive-cruise-control example (`scenarios/acc.toml`, not in the paper).
//!
//! The report opens with its verdict: one row per claim of the paper with
//! the paper's figure, ours and a word computed from the measured counts
//! ([`Verdict`]; the rules are in the report's glossary), then our additions.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;
use thiserror::Error;

use crate::core::barrier::HocbfError;
use crate::core::learned::Hypersurface;
use crate::core::plant::Learned;
use crate::core::simulate::SimError;
use crate::io::{IoError, RunFolder};
use crate::learn::feedback::Combine;
use crate::learn::model::{ModelError, ModelMeta, model_file};
use crate::learn::{Evaluation, IterationRow, LearnError, LearnSettings, Measured, Trained, train};
use crate::report::plot::{Dash, PlotError, thousands};
use crate::systems::acc::AccScenario;
use crate::systems::acc::figures::{
    AccFigureError, SafeSetComparison, acc_run_svg, compare_safe_sets, safe_set_svg,
};
use crate::systems::car::{
    CarFeatures, CarLearning, DrivingScenario, OvertakingReport, car_model_file,
    run::OVERTAKING_FILES, run_overtaking,
};
use crate::systems::unicycle::figures::{
    ControllerRuns, LabelledRun, comparison_map_svg, controls_svg, runs_map_svg,
    training_scatter_with_boundary_svg,
};
use crate::systems::unicycle::model::{robot_model_file, trained_constraint, training_setup};
use crate::systems::unicycle::run::COLLISION_TOLERANCE;
use crate::systems::unicycle::{
    RobotFeatures, RobotLearning, RobotRun, RunSpec, Scenario, TypeConstraint, simulate,
    trajectory_csv,
};
use crate::systems::{ScenarioError, scenario_text};

/// Errors of `reproduce`.
#[derive(Debug, Error)]
pub enum ReportError {
    /// Loading a built-in scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Training.
    #[error(transparent)]
    Learn(#[from] LearnError),
    /// Simulation.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Figures.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Files.
    #[error(transparent)]
    Io(#[from] IoError),
    /// Model file.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The overtaking run.
    #[error(transparent)]
    Car(#[from] crate::systems::car::run::CarRunError),
    /// The ACC example's barrier.
    #[error(transparent)]
    Hocbf(#[from] HocbfError),
    /// The ACC example's safe-set figure.
    #[error(transparent)]
    AccFigure(#[from] AccFigureError),
    /// JSON encoding.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Options of `reproduce`.
#[derive(Clone, Debug)]
pub struct ReproduceOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Sample counts divided by 10 (the test suite's end-to-end run).
    pub quick: bool,
    /// Training seed.
    pub seed: u64,
    /// Sensor seeds of the closed-loop runs.
    pub sensor_seeds: Vec<u64>,
}

/// The paper's Table I/II rows (`docs/method.md`, section 10): `(rate, accuracy, train, test)`.
pub struct PaperTable {
    /// Iteration rows.
    pub rows: &'static [(f64, f64, &'static str, &'static str)],
    /// In-band test rate and count.
    pub test: (f64, &'static str),
    /// Generalization rate, accuracy and count.
    pub generalization: (f64, f64, &'static str),
    /// States behind the in-band test rate (the verdicts compare counts).
    pub test_states: usize,
    /// States behind the generalization rate and `H >= 0` share.
    pub generalization_states: usize,
}

/// Table I of the paper.
pub const PAPER_TABLE_I: PaperTable = PaperTable {
    rows: &[
        (0.0665, 0.8490, "2k", "1k (20k)"),
        (0.0528, 0.9150, "0.8k", "0.2k (10k)"),
        (0.0058, 0.9600, "0.6k", "0.2k (60k)"),
    ],
    test: (0.0004, "25k"),
    generalization: (0.0, 1.0, "20k"),
    test_states: 25_000,
    generalization_states: 20_000,
};

/// Table II of the paper.
pub const PAPER_TABLE_II: PaperTable = PaperTable {
    rows: &[
        (0.0811, 0.8280, "5k", "1k (36k)"),
        (0.0109, 0.8400, "1.2k", "0.8k (90k)"),
        (0.0021, 0.9250, "1k", "0.2k (270k)"),
    ],
    test: (0.0004, "100k"),
    generalization: (0.0, 1.0, "100k"),
    test_states: 100_000,
    generalization_states: 100_000,
};

/// The paper's overtaking claim: about this many iterations to a rate below
/// [`OVERTAKING_EPS`] (§V-B).
pub const PAPER_OVERTAKING_ITERATIONS: usize = 6;

/// The rate of the paper's overtaking claim (§V-B).
pub const OVERTAKING_EPS: f64 = 0.001;

/// One closed-loop outcome row.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    /// Scenario.
    pub scenario: String,
    /// Controller (`plain`, `learned` with the paper's features, `learned
    /// (polar)` with the named features, `..., detour` with the tie-break).
    pub controller: String,
    /// Features of the learned rows (`none` for the plain QP).
    pub features: String,
    /// Case name.
    pub case: String,
    /// Sensor seed.
    pub seed: u64,
    /// How the run ended: `arrived`, `infeasible`, `stalled`, `timed_out`.
    pub outcome: String,
    /// Time of the first infeasible QP.
    pub infeasible_at: Option<f64>,
    /// Start of the final stall, when the run stalled.
    pub stalled_at: Option<f64>,
    /// Minimum clearance.
    pub min_clearance: f64,
    /// Arrival time.
    pub arrival_time: Option<f64>,
    /// Final distance to the destination.
    pub final_distance: f64,
}

/// A training study (one table).
#[derive(Clone, Debug, Serialize)]
pub struct Study {
    /// Scenario.
    pub scenario: String,
    /// Features of the hypersurfaces: a [`RobotFeatures`] key for the robot,
    /// a [`CarFeatures`] key for overtaking (`relative` is the paper's in
    /// both), `acc` for ACC.
    pub features: String,
    /// Iteration rows.
    pub table: Vec<IterationRow>,
    /// Final evaluation.
    pub evaluation: Evaluation,
    /// Wall seconds of training.
    pub train_seconds: f64,
    /// Learning settings used.
    pub settings: LearnSettings,
}

/// Wall time of one stage of `reproduce`.
#[derive(Clone, Debug, Serialize)]
pub struct StageTime {
    /// Stage name, as shown on the console.
    pub stage: String,
    /// Wall seconds.
    pub seconds: f64,
}

/// The Fig. 4 runs: the plain QP to (40, 35) and the same run with the control box dropped.
#[derive(Clone, Debug, Serialize)]
pub struct Fig4Facts {
    /// Outcome of the plain run.
    pub plain_outcome: String,
    /// Its first infeasible QP.
    pub plain_infeasible_at: Option<f64>,
    /// The obstacle nearest to where it stopped.
    pub plain_nearest_obstacle: String,
    /// Its clearance to that obstacle there.
    pub plain_nearest_clearance: f64,
    /// Its clearance to obstacle A there (the paper's obstacle).
    pub plain_clearance_a: f64,
    /// The rows that proved the last QP infeasible.
    pub plain_blocking: Vec<String>,
    /// The obstacles whose disk rows are among them.
    pub plain_blocking_obstacles: Vec<String>,
    /// Outcome of the relaxed run.
    pub relaxed_outcome: String,
    /// Its arrival time.
    pub relaxed_arrival: Option<f64>,
    /// Largest `|u1|` before arrival (the bound is `u1_max`).
    pub relaxed_max_u1: f64,
    /// Largest `|u2|` before arrival.
    pub relaxed_max_u2: f64,
    /// The bounds the relaxed run drops.
    pub u_max: [f64; 2],
}

/// One overtaking run.
#[derive(Clone, Debug, Serialize)]
pub struct OvertakingRun {
    /// `plain`, `learned` (the paper's features) or `learned (polar)` (the named features).
    pub controller: String,
    /// Features of the learned rows (`none` for the plain QP).
    pub features: String,
    /// The run's report.
    pub report: OvertakingReport,
    /// Overtook (`OvertakingReport::succeeded`).
    pub overtook: bool,
}

/// The adaptive-cruise-control example (`scenarios/acc.toml`).
#[derive(Clone, Debug, Serialize)]
pub struct AccFacts {
    /// Training study (the example's settings, seed from the options).
    pub study: Study,
    /// Plain run: outcome.
    pub plain_outcome: String,
    /// Plain run: first infeasible QP.
    pub plain_infeasible_at: Option<f64>,
    /// Plain run: last state `(v, z)`.
    pub plain_state: [f64; 2],
    /// Plain run: rows that proved the last QP infeasible.
    pub plain_blocking: Vec<String>,
    /// Learned run: outcome.
    pub learned_outcome: String,
    /// Learned run: first infeasible QP.
    pub learned_infeasible_at: Option<f64>,
    /// Learned run: QPs solved.
    pub learned_qps: usize,
    /// Learned run: smallest `b = z - T v`.
    pub learned_min_b: f64,
    /// Learned run: smallest gap `z`.
    pub learned_min_gap: f64,
    /// The learned set against Ames et al.'s closed-form safe set.
    pub safe_sets: SafeSetComparison,
    /// Grid side of the comparison.
    pub grid: usize,
}

/// The word of a claim: how our measurement compares with the paper's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Within the paper's figure (95 % intervals overlap; a closed-loop claim holds).
    Reproduced,
    /// Ours is better (our 95 % interval lies entirely on the better side).
    Better,
    /// Ours falls short (our 95 % interval lies entirely on the worse side; a closed-loop claim fails).
    Short,
}

impl Verdict {
    /// The word.
    pub fn word(self) -> &'static str {
        match self {
            Self::Reproduced => "reproduced",
            Self::Better => "better",
            Self::Short => "short",
        }
    }
}

/// One row of the report's summary.
#[derive(Clone, Debug, Serialize)]
pub struct Claim {
    /// Where in the paper (`Table I`, `Fig. 6`, ...) or `ours`.
    pub source: String,
    /// What is claimed or measured.
    pub claim: String,
    /// The paper's figure.
    pub paper: String,
    /// Ours.
    pub ours: String,
    /// The word (`None`: nothing in the paper to compare with).
    pub verdict: Option<Verdict>,
    /// A large gap from the paper (the rules are in the report's glossary).
    pub large_gap: bool,
    /// Our addition (not a claim of the paper).
    pub addition: bool,
    /// Report section with the details.
    pub section: String,
}

/// Everything `reproduce` measured.
#[derive(Clone, Debug, Serialize)]
pub struct Reproduction {
    /// Table I study.
    pub regular: Study,
    /// Table I study with the default features of a single disk
    /// ([`RobotFeatures::default_for`]; its `features` names them).
    pub regular_default: Study,
    /// Table II study.
    pub irregular: Study,
    /// Table II study with the default features of the irregular pair.
    pub irregular_default: Study,
    /// Closed-loop outcomes.
    pub outcomes: Vec<Outcome>,
    /// Overtaking training study with the paper's features (relative
    /// position and velocity, heading: [`CarFeatures::Relative`]).
    pub overtaking: Study,
    /// Overtaking training study with the scenario's own features (the
    /// default, [`CarFeatures::Polar`]; its `features` names them).
    pub overtaking_default: Study,
    /// Overtaking runs: (controller, summary, overtook).
    pub overtaking_runs: Vec<(String, String, bool)>,
    /// Overtaking runs with their reports.
    pub overtaking_reports: Vec<OvertakingRun>,
    /// Fig. 4.
    pub fig4: Fig4Facts,
    /// The ACC example.
    pub acc: AccFacts,
    /// The summary: each claim with its verdict.
    pub claims: Vec<Claim>,
    /// Wall time per stage.
    pub stages: Vec<StageTime>,
    /// Training seed.
    pub seed: u64,
    /// Sensor seeds of the closed loops (figures use the first).
    pub sensor_seeds: Vec<u64>,
    /// Quick mode.
    pub quick: bool,
    /// Wall seconds.
    pub seconds: f64,
}

fn scaled(mut s: LearnSettings, quick: bool) -> LearnSettings {
    if quick {
        for c in &mut s.schedule {
            c.rate_samples = (c.rate_samples / 10).max(100);
        }
        s.test_samples = (s.test_samples / 10).max(100);
        s.generalization_samples = (s.generalization_samples / 10).max(100);
    }
    s
}

/// The key of the paper's feature maps (robot and car alike).
const PAPER_FEATURES: &str = "relative";

/// The file suffix of a feature map by its key (`""` for the paper's, `_polar` for `polar`).
fn suffix(key: &str) -> String {
    if key == PAPER_FEATURES {
        String::new()
    } else {
        format!("_{key}")
    }
}

/// "the paper's features" or "polar features", by the map's key.
fn features_phrase(key: &str) -> String {
    if key == PAPER_FEATURES {
        "the paper's features".into()
    } else {
        format!("{key} features")
    }
}

/// A controller name as a file stem: `learned (polar)` -> `learned_polar`.
fn file_stem(name: &str) -> String {
    name.split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect::<Vec<_>>()
        .join("_")
}

/// The features as the model files name them: `z = (dx, dy, theta, v)`.
fn features_formula(features: RobotFeatures) -> String {
    format!("z = ({})", features.names().join(", "))
}

/// The Fig. 5 slice: heading 0 (toward +x) and the fastest training speed.
fn scatter_slice(setting: &RobotLearning) -> (f64, f64) {
    (0.0, setting.speed[1])
}

struct Studied {
    study: Study,
    trained: Trained<[f64; 4]>,
    setting: RobotLearning,
}

fn run_study(
    scenario: &Scenario,
    features: RobotFeatures,
    opts: &ReproduceOptions,
    folder: &RunFolder,
) -> Result<Studied, ReportError> {
    let (setting, learn) = training_setup(scenario)?;
    let setting = setting.with_features(features);
    let mut learn = scaled(learn, opts.quick);
    if opts.quick && setting.horizon > 1 {
        learn.max_iterations = learn.max_iterations.min(4);
    }
    let t0 = Instant::now();
    let trained = train(&setting, &learn, opts.seed, &|_, _, _| {})?;
    let study = Study {
        scenario: scenario.name.clone(),
        features: setting.features.key().to_owned(),
        table: trained.table.clone(),
        evaluation: trained.evaluation.clone(),
        train_seconds: t0.elapsed().as_secs_f64(),
        settings: learn.clone(),
    };
    let model = robot_model_file(scenario, &setting, &learn, &trained, opts.seed);
    folder.write(
        &format!(
            "model_{}{}.json",
            scenario.name,
            suffix(setting.features.key())
        ),
        model.to_json()?.as_bytes(),
    )?;
    Ok(Studied {
        study,
        trained,
        setting,
    })
}

/// An overtaking study: the scenario it trained on (its
/// `training.features` name the map), the study and the learned surfaces.
struct DrivingStudied {
    scenario: DrivingScenario,
    study: Study,
    surfaces: Vec<Hypersurface>,
}

/// The overtaking scenario learning with `features` and otherwise its own
/// training settings; `feature_scale` (one divisor per feature of the
/// scenario's map, or none) becomes `[]` when the map changes. Validated.
fn driving_with(
    driving: &DrivingScenario,
    features: CarFeatures,
) -> Result<DrivingScenario, ReportError> {
    let mut s = driving.clone();
    if s.training.features != features {
        s.training.features = features;
        s.training.feature_scale.clear();
    }
    s.validate()?;
    Ok(s)
}

/// Trains the overtaking constraint of `driving` (its `training.features`)
/// and writes `model_overtaking{suffix}.json`.
fn run_driving_study(
    driving: &DrivingScenario,
    opts: &ReproduceOptions,
    folder: &RunFolder,
) -> Result<DrivingStudied, ReportError> {
    let learn = scaled(driving.training.learn_settings(), opts.quick);
    let t0 = Instant::now();
    let trained = train(&CarLearning::new(driving), &learn, opts.seed, &|_, _, _| {})?;
    let train_seconds = t0.elapsed().as_secs_f64();
    let model = car_model_file(driving, &learn, &trained, opts.seed);
    let key = driving.training.features.key();
    folder.write(
        &format!("model_{}{}.json", driving.name, suffix(key)),
        model.to_json()?.as_bytes(),
    )?;
    Ok(DrivingStudied {
        scenario: driving.clone(),
        surfaces: model.hypersurfaces(),
        study: Study {
            scenario: driving.name.clone(),
            features: key.to_owned(),
            table: model.table,
            evaluation: model.evaluation,
            train_seconds,
            settings: learn,
        },
    })
}

fn outcome(
    scenario: &Scenario,
    controller: &str,
    features: &str,
    case: &str,
    seed: u64,
    t: &RobotRun,
) -> Outcome {
    Outcome {
        scenario: scenario.name.clone(),
        controller: controller.to_owned(),
        features: features.to_owned(),
        case: case.to_owned(),
        seed,
        outcome: t.outcome().name().to_owned(),
        infeasible_at: t.infeasible_at,
        stalled_at: t.stalled_at,
        min_clearance: t.min_clearance,
        arrival_time: t.arrival_time,
        final_distance: t.final_distance,
    }
}

/// A closed-loop controller: name, features key (`none` for plain), learned rows.
type Variant<'a> = (&'a str, &'a str, &'a [TypeConstraint]);

/// Runs every case of `scenario` under each variant and sensor seed; returns
/// the first seed's trajectories per variant.
fn closed_loop(
    scenario: &Scenario,
    variants: &[Variant<'_>],
    opts: &ReproduceOptions,
    outcomes: &mut Vec<Outcome>,
) -> Result<Vec<Vec<(String, RobotRun)>>, ReportError> {
    let mut first = vec![Vec::new(); variants.len()];
    for (k, &seed) in opts.sensor_seeds.iter().enumerate() {
        for case in &scenario.cases {
            let spec = RunSpec {
                start: scenario.case_start(case),
                destination: case.destination,
                seed,
                relax_bounds: false,
            };
            for (v, (name, features, constraints)) in variants.iter().enumerate() {
                let t = simulate(scenario, constraints, &spec)?;
                outcomes.push(outcome(scenario, name, features, &case.name, seed, &t));
                if k == 0 {
                    first[v].push((case.name.clone(), t));
                }
            }
        }
    }
    Ok(first)
}

fn runs(v: &[(String, RobotRun)]) -> Vec<LabelledRun<'_>> {
    v.iter()
        .map(|(l, t)| LabelledRun {
            label: l.clone(),
            trajectory: t,
        })
        .collect()
}

/// A figure: file stem, section it belongs to, caption, SVG.
struct Figure {
    stem: String,
    group: &'static str,
    caption: String,
    svg: String,
}

/// Stage bookkeeping: `[k/N] name` on the console, wall time per stage.
struct Stages<'a> {
    progress: &'a dyn Fn(&str),
    total: usize,
    done: Vec<StageTime>,
    current: Option<(String, Instant)>,
}

impl<'a> Stages<'a> {
    fn new(progress: &'a dyn Fn(&str), total: usize) -> Self {
        Self {
            progress,
            total,
            done: Vec::new(),
            current: None,
        }
    }

    fn start(&mut self, name: &str) {
        self.finish();
        let k = self.done.len() + 1;
        (self.progress)(&format!("[{k}/{}] {name}", self.total));
        self.current = Some((name.to_owned(), Instant::now()));
    }

    fn finish(&mut self) {
        if let Some((stage, t)) = self.current.take() {
            self.done.push(StageTime {
                stage,
                seconds: t.elapsed().as_secs_f64(),
            });
        }
    }
}

/// Number of stages of `reproduce` (the console shows `[k/N]`).
pub const STAGES: usize = 12;

/// The stage times as console lines (`[k/N] stage: 12.3 s`) with the total.
pub fn stage_times_text(r: &Reproduction) -> String {
    let mut s = String::from("time per stage:\n");
    for (k, st) in r.stages.iter().enumerate() {
        let _ = writeln!(
            s,
            "  [{}/{}] {}: {:.1} s",
            k + 1,
            r.stages.len(),
            st.stage,
            st.seconds
        );
    }
    let _ = writeln!(s, "  total: {:.1} s", r.seconds);
    s
}

/// The obstacle of `scenario` nearest to `p` (label, clearance to its nearest safe disk).
fn nearest_obstacle(scenario: &Scenario, p: [f64; 2]) -> (String, f64) {
    let mut best = (String::from("-"), f64::INFINITY);
    for (i, o) in scenario.obstacles.iter().enumerate() {
        for d in scenario.obstacle_disks(i) {
            let c = (p[0] - d.center[0]).hypot(p[1] - d.center[1]) - d.radius;
            if c < best.1 {
                best = (o.label.clone(), c);
            }
        }
    }
    best
}

/// Clearance of `p` to the safe disks of the obstacle labelled `label` (NaN if none).
fn clearance_to(scenario: &Scenario, label: &str, p: [f64; 2]) -> f64 {
    scenario
        .obstacles
        .iter()
        .enumerate()
        .filter(|(_, o)| o.label == label)
        .flat_map(|(i, _)| scenario.obstacle_disks(i))
        .map(|d| (p[0] - d.center[0]).hypot(p[1] - d.center[1]) - d.radius)
        .fold(f64::NAN, f64::min)
}

/// Largest `|u_k|` of `run` before its arrival (the whole run if it did not arrive).
fn max_control(run: &RobotRun, k: usize) -> f64 {
    let until = run.arrival_time.unwrap_or(f64::INFINITY);
    run.steps
        .iter()
        .filter(|s| s.t <= until + 1e-9)
        .filter_map(|s| s.control.map(|u| u[k].abs()))
        .fold(0.0, f64::max)
}

/// The blocking rows of a robot run in words: `disk row of A`, `control bounds`, ...
fn describe_blocking(scenario: &Scenario, run: &RobotRun) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for t in &run.blocking {
        let s = match (t.kind, scenario.obstacles.get(t.index)) {
            ("disk", Some(o)) => format!("the disk row of {}", o.label),
            ("bound", _) => "the control bounds".to_owned(),
            _ => t.to_string(),
        };
        if !out.contains(&s) {
            out.push(s);
        }
    }
    out
}

/// Sentence naming one sensor seed, for the captions of figures drawn from one.
fn one_seed(opts: &ReproduceOptions) -> String {
    let first = opts.sensor_seeds.first().copied().unwrap_or(0);
    if opts.sensor_seeds.len() > 1 {
        format!(
            "Drawn from sensor seed {first} only; the closed-loop tables count every seed ({}).",
            seeds_text(&opts.sensor_seeds)
        )
    } else {
        format!("Sensor seed {first}.")
    }
}

fn seeds_text(seeds: &[u64]) -> String {
    seeds
        .iter()
        .map(u64::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// What the map markers mean (for captions).
const MARKERS: &str = "▷ start (pointing along the start heading), ★ destination, ● arrived, × QP infeasible, ■ stalled, ◆ timed out; a run that arrived is drawn up to its arrival";

/// Runs everything and writes the report into `opts.out`. `progress`
/// receives one line per stage, `[k/N] name`, and at the end the time of
/// each stage.
pub fn reproduce(
    opts: &ReproduceOptions,
    progress: &dyn Fn(&str),
) -> Result<Reproduction, ReportError> {
    let t0 = Instant::now();
    // One folder, one run: locked while it writes, with a manifest of every file.
    let folder = RunFolder::open(
        &opts.out,
        serde_json::json!({
            "command": "reproduce",
            "seed": opts.seed,
            "quick": opts.quick,
            "sensor_seeds": opts.sensor_seeds,
        }),
    )?;
    let regular = Scenario::load("robot-regular")?;
    let irregular = Scenario::load("robot-irregular")?;
    let (setting_reg, _) = training_setup(&regular)?;
    let (setting_irr, _) = training_setup(&irregular)?;
    let reg_default = RobotFeatures::default_for(setting_reg.disks().len());
    let irr_default = RobotFeatures::default_for(setting_irr.disks().len());
    let mut stages = Stages::new(progress, STAGES);
    let mut figures = Vec::new();
    let mut outcomes = Vec::new();
    let seed0 = opts.sensor_seeds.first().copied().unwrap_or(0);

    // Fig. 4: the plain QP to (40, 35), with and without the control box.
    stages.start("Fig. 4 (robot-regular: plain and relaxed runs)");
    let spec = RunSpec {
        start: regular.start,
        destination: regular.destination,
        seed: seed0,
        relax_bounds: false,
    };
    let plain = simulate(&regular, &[], &spec)?;
    let relaxed = simulate(
        &regular,
        &[],
        &RunSpec {
            relax_bounds: true,
            ..spec.clone()
        },
    )?;
    folder.write("fig4_plain.csv", trajectory_csv(&plain).as_bytes())?;
    folder.write("fig4_relaxed.csv", trajectory_csv(&relaxed).as_bytes())?;
    let end = plain
        .steps
        .last()
        .map_or([0.0; 2], |s| [s.state[0], s.state[1]]);
    let (nearest, nearest_clearance) = nearest_obstacle(&regular, end);
    let fig4 = Fig4Facts {
        plain_outcome: plain.outcome().name().into(),
        plain_infeasible_at: plain.infeasible_at,
        plain_nearest_obstacle: nearest,
        plain_nearest_clearance: nearest_clearance,
        plain_clearance_a: clearance_to(&regular, "A", end),
        plain_blocking: describe_blocking(&regular, &plain),
        plain_blocking_obstacles: plain
            .blocking
            .iter()
            .filter(|t| t.kind == "disk")
            .filter_map(|t| regular.obstacles.get(t.index).map(|o| o.label.clone()))
            .collect(),
        relaxed_outcome: relaxed.outcome().name().into(),
        relaxed_arrival: relaxed.arrival_time,
        relaxed_max_u1: max_control(&relaxed, 0),
        relaxed_max_u2: max_control(&relaxed, 1),
        u_max: [regular.limits.u1_max, regular.limits.u2_max],
    };
    let dest = format!("({}, {})", regular.destination[0], regular.destination[1]);
    figures.push(Figure {
        stem: "fig4a_trajectories".into(),
        group: "fig4",
        caption: format!(
            "Fig. 4a: the plain CBF-CLF-QP to {dest} ends {}; with the control box dropped the run ends {} (min clearance {:.3} m). {MARKERS}. {}",
            match plain.infeasible_at {
                Some(t) => format!(
                    "with an infeasible QP at t = {t:.1} s, blocked by {}",
                    fig4.plain_blocking.join(" and ")
                ),
                None => plain.outcome().name().to_owned(),
            },
            match relaxed.arrival_time {
                Some(t) => format!("arrived at t = {t:.1} s"),
                None => relaxed.outcome().name().to_owned(),
            },
            relaxed.min_clearance,
            one_seed(opts)
        ),
        svg: comparison_map_svg(
            &regular,
            &format!("Fig. 4a: plain QP and relaxed bounds to {dest}"),
            &[
                ControllerRuns {
                    name: "plain".into(),
                    runs: vec![LabelledRun {
                        label: dest.clone(),
                        trajectory: &plain,
                    }],
                },
                ControllerRuns {
                    name: "relaxed bounds".into(),
                    runs: vec![LabelledRun {
                        label: dest.clone(),
                        trajectory: &relaxed,
                    }],
                },
            ],
        )?,
    });
    figures.push(Figure {
        stem: "fig4b_controls_relaxed".into(),
        group: "fig4",
        caption: format!(
            "Fig. 4b: controls of the run with the control box dropped, up to its arrival (●) at t = {} s; after it the robot circles the destination until t_f (not shown). Dashed: the bounds ±{} rad/s and ±{} m/s² it would violate; |u1| reaches {:.2} rad/s. {}",
            relaxed
                .arrival_time
                .map_or("-".into(), |t| format!("{t:.1}")),
            regular.limits.u1_max,
            regular.limits.u2_max,
            fig4.relaxed_max_u1,
            one_seed(opts)
        ),
        svg: controls_svg(
            &regular,
            "Fig. 4b: controls of the run to (40, 35)",
            &[LabelledRun {
                label: "relaxed bounds".into(),
                trajectory: &relaxed,
            }],
            true,
        )?,
    });

    // Table I and Fig. 5, with the paper's features and with the default ones.
    stages.start("Table I (robot-regular, paper features)");
    let reg = run_study(&regular, RobotFeatures::Relative, opts, &folder)?;
    figures.push(scatter_figure(
        &regular,
        &reg,
        "fig5_training_regular",
        "Fig. 5",
    )?);
    stages.start(&format!(
        "Table I (robot-regular, {} features: the default)",
        reg_default.key()
    ));
    let regd = run_study(&regular, reg_default, opts, &folder)?;
    figures.push(scatter_figure(
        &regular,
        &regd,
        &format!("fig5_training_regular{}", suffix(reg_default.key())),
        "Fig. 5",
    )?);
    let reg_constraint = vec![trained_constraint(&reg.setting, &reg.trained)];
    let regd_constraint = vec![trained_constraint(&regd.setting, &regd.trained)];

    // Fig. 6: destinations a-h.
    stages.start(&format!(
        "Fig. 6 (robot-regular: destinations a-h, sensor seeds {})",
        seeds_text(&opts.sensor_seeds)
    ));
    let regd_name = format!("learned ({})", reg_default.key());
    let first = closed_loop(
        &regular,
        &[
            ("plain", "none", &[]),
            ("learned", RobotFeatures::Relative.key(), &reg_constraint),
            (&regd_name, reg_default.key(), &regd_constraint),
        ],
        opts,
        &mut outcomes,
    )?;
    for (runs_of, stem, title) in [
        (
            &first[0],
            "fig6_destinations_plain".to_owned(),
            "plain CBF-CLF-QP".to_owned(),
        ),
        (
            &first[1],
            "fig6a_destinations_learned".to_owned(),
            "learned constraint, the paper's features".to_owned(),
        ),
        (
            &first[2],
            format!("fig6a_destinations_learned{}", suffix(reg_default.key())),
            format!(
                "learned constraint, {} (the default)",
                features_phrase(reg_default.key())
            ),
        ),
    ] {
        let counts = run_counts(runs_of);
        figures.push(Figure {
            stem: stem.clone(),
            group: "fig6",
            caption: format!(
                "Fig. 6a: destinations a-h, {title}: {counts}. {MARKERS}. {}",
                one_seed(opts)
            ),
            svg: runs_map_svg(
                &regular,
                &format!("Destinations a-h: {title}"),
                &runs(runs_of),
            )?,
        });
        figures.push(Figure {
            stem: format!("{stem}_controls"),
            group: "fig6",
            caption: format!(
                "Fig. 6b-c: u1 and u2 of the eight runs, {title}, each up to its arrival (●), infeasible QP (×) or stall (■; grey after it); dashed: the bounds. {}",
                one_seed(opts)
            ),
            svg: controls_svg(
                &regular,
                &format!("Controls: {title}"),
                &runs(runs_of),
                false,
            )?,
        });
    }

    // Table II.
    stages.start("Table II (robot-irregular, paper features)");
    let irr = run_study(&irregular, RobotFeatures::Relative, opts, &folder)?;
    figures.push(scatter_figure(
        &irregular,
        &irr,
        "fig5_training_irregular",
        "Irregular twin of Fig. 5",
    )?);
    stages.start(&format!(
        "Table II (robot-irregular, {} features: the default)",
        irr_default.key()
    ));
    let irrd = run_study(&irregular, irr_default, opts, &folder)?;
    let irr_constraint = vec![trained_constraint(&irr.setting, &irr.trained)];
    let irrd_constraint = vec![trained_constraint(&irrd.setting, &irrd.trained)];

    // Fig. 7: the irregular cases, also with the detour tie-break.
    stages.start("Fig. 7 (robot-irregular: cases 1 and 2, with and without the detour tie-break)");
    let irrd_name = format!("learned ({})", irr_default.key());
    let first = closed_loop(
        &irregular,
        &[
            ("plain", "none", &[]),
            ("learned", RobotFeatures::Relative.key(), &irr_constraint),
            (&irrd_name, irr_default.key(), &irrd_constraint),
        ],
        opts,
        &mut outcomes,
    )?;
    // The same runs with the detour tie-break of the heading CLF (off in the
    // shipped scenario, which is the default controller) at the turning radius
    // v_max / u1_max, so that its share in the outcome stays visible.
    let mut irregular_detour = irregular.clone();
    irregular_detour.closed_loop.detour_clearance =
        Some(irregular.limits.v_max / irregular.limits.u1_max);
    let detour = closed_loop(
        &irregular_detour,
        &[
            ("plain, detour", "none", &[]),
            (
                "learned, detour",
                RobotFeatures::Relative.key(),
                &irr_constraint,
            ),
        ],
        opts,
        &mut outcomes,
    )?;
    let fig7 = [
        ("plain", &first[0]),
        ("learned, paper features", &first[1]),
        (
            &*format!("learned, {} (default)", features_phrase(irr_default.key())),
            &first[2],
        ),
        ("learned, paper features + detour", &detour[1]),
    ];
    let fig7_controllers: Vec<ControllerRuns<'_>> = fig7
        .iter()
        .map(|(name, rs)| ControllerRuns {
            name: (*name).to_owned(),
            runs: runs(rs),
        })
        .collect();
    let fig7_counts: Vec<String> = fig7
        .iter()
        .map(|(name, rs)| format!("{name}: {}", run_counts(rs)))
        .collect();
    figures.push(Figure {
        stem: "fig7_irregular_cases".into(),
        group: "fig7",
        caption: format!(
            "Fig. 7: irregular obstacle, cases 1 and 2 (colour: controller; line style: case, 1 {}, 2 {}; start and destination markers carry the case number). {}. The detour tie-break aims the heading CLF past the disks' shadow (docs/method.md, sections 4 and 11.4). {MARKERS}. {}",
            Dash::ALL[0].name(),
            Dash::ALL[1].name(),
            fig7_counts.join("; "),
            one_seed(opts)
        ),
        svg: comparison_map_svg(
            &irregular,
            "Fig. 7: irregular obstacle, cases 1 and 2",
            &fig7_controllers,
        )?,
    });

    // Fig. 8: overtaking, trained with the paper's features and with the
    // scenario's own (the default), then plain and with each learned constraint.
    let driving = DrivingScenario::load("overtaking")?;
    let drive_default_features = driving.training.features;
    stages.start("Fig. 8 (overtaking: training, the paper's features)");
    let drive_paper = run_driving_study(
        &driving_with(&driving, CarFeatures::Relative)?,
        opts,
        &folder,
    )?;
    stages.start(&format!(
        "Fig. 8 (overtaking: training, {} features: the default)",
        drive_default_features.key()
    ));
    let drive_default = run_driving_study(&driving, opts, &folder)?;
    stages.start("Fig. 8 (overtaking: plain and learned runs)");
    let default_name = format!("learned ({})", drive_default_features.key());
    let drive_runs = [
        ("plain", "the plain CBF-QP".to_owned(), &driving, None),
        (
            "learned",
            format!(
                "learned constraint, {}",
                features_phrase(CarFeatures::Relative.key())
            ),
            &drive_paper.scenario,
            Some(drive_paper.surfaces.as_slice()),
        ),
        (
            default_name.as_str(),
            format!(
                "learned constraint, {}, the default",
                features_phrase(drive_default_features.key())
            ),
            &drive_default.scenario,
            Some(drive_default.surfaces.as_slice()),
        ),
    ];
    let mut overtaking = Vec::new();
    for (name, what, scenario, surfaces) in drive_runs {
        let stem = file_stem(name);
        let sub = format!("overtaking_{stem}");
        for file in OVERTAKING_FILES {
            folder.record(&format!("{sub}/{file}"))?;
        }
        let dir = opts.out.join(&sub);
        let report = run_overtaking(scenario, surfaces, &dir)?;
        for (file, shows) in [
            ("snapshots.svg", "snapshots at the paper's times"),
            (
                "controls.svg",
                &*format!(
                    "controls, speed and lateral position against time, bounds dashed (the speed axis is zoomed to the run: a bound far from every speed, such as v_min = {} m/s, lies off it)",
                    driving.limits.v_min
                ),
            ),
        ] {
            let svg = std::fs::read_to_string(dir.join(file)).map_err(|source| IoError::Os {
                path: dir.join(file),
                source,
            })?;
            figures.push(Figure {
                stem: format!("fig8_overtaking_{stem}_{}", file.trim_end_matches(".svg")),
                group: "fig8",
                caption: format!(
                    "Fig. 8 ({what}): overtaking, {shows}. {}",
                    overtaking_text(&report)
                ),
                svg,
            });
        }
        overtaking.push(OvertakingRun {
            controller: name.to_owned(),
            features: surfaces
                .map_or("none", |_| scenario.training.features.key())
                .to_owned(),
            overtook: report.succeeded(driving.ego.v_desired),
            report,
        });
    }

    // The ACC example.
    stages.start("ACC (adaptive cruise control: training and runs)");
    let acc = run_acc(opts, &folder, &mut figures)?;

    stages.start("writing the report");
    let mut reproduction = Reproduction {
        overtaking_runs: overtaking
            .iter()
            .map(|o| (o.controller.clone(), o.report.summary(), o.overtook))
            .collect(),
        overtaking_reports: overtaking,
        overtaking: drive_paper.study,
        overtaking_default: drive_default.study,
        regular: reg.study,
        regular_default: regd.study,
        irregular: irr.study,
        irregular_default: irrd.study,
        outcomes,
        fig4,
        acc,
        claims: Vec::new(),
        stages: Vec::new(),
        seed: opts.seed,
        sensor_seeds: opts.sensor_seeds.clone(),
        quick: opts.quick,
        seconds: 0.0,
    };
    reproduction.claims = claims(&reproduction);
    // Everything but the page itself is written inside the last stage.
    write_files(&folder, &reproduction, &figures)?;
    stages.finish();
    reproduction.stages = stages.done.clone();
    reproduction.seconds = t0.elapsed().as_secs_f64();
    write_report(&folder, &reproduction, &figures)?;
    folder.finish()?;
    progress(&format!(
        "done in {:.1} s; {}",
        reproduction.seconds,
        reproduction
            .stages
            .iter()
            .enumerate()
            .map(|(k, s)| format!("[{}/{}] {:.1} s", k + 1, STAGES, s.seconds))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    Ok(reproduction)
}

/// "5 arrived, 2 infeasible, 1 stalled" for runs of one seed.
fn run_counts(runs: &[(String, RobotRun)]) -> String {
    let mut parts = Vec::new();
    for name in ["arrived", "infeasible", "stalled", "timed_out"] {
        let n = runs
            .iter()
            .filter(|(_, t)| t.outcome().name() == name)
            .count();
        if n > 0 {
            parts.push(format!("{n} {}", name.replace('_', " ")));
        }
    }
    if parts.is_empty() {
        "no runs".into()
    } else {
        parts.join(", ")
    }
}

/// The Fig. 5 scatter of one study: the iteration-3 samples (or the last
/// one's) with the final `H = 0` on the slice of [`scatter_slice`].
fn scatter_figure(
    scenario: &Scenario,
    s: &Studied,
    stem: &str,
    what: &str,
) -> Result<Figure, ReportError> {
    let it = s.trained.samples.len().min(3).saturating_sub(1);
    let (theta, v) = scatter_slice(&s.setting);
    let surfaces = s.trained.final_surfaces();
    let samples = s.trained.samples.get(it).map_or(&[][..], |v| v.as_slice());
    let features = features_phrase(s.setting.features.key());
    Ok(Figure {
        stem: stem.into(),
        group: "fig5",
        caption: format!(
            "{what} ({}, {features}): the training samples of iteration {} in the x-y plane (every heading and speed; blue feasible, red infeasible). Purple: H = 0 of the final learned constraint ({} surface(s); the admitted set is where every H_k >= 0) on the slice heading θ = {theta} rad (toward +x) and speed v = {v} m/s, ticks on the H < 0 side, not drawn inside the safe disks. Other headings and speeds have other slices, so red samples can lie on the H >= 0 side of this one; a quadratic in the paper's raw features can also turn negative far from the obstacle (the generalization H >= 0 share measures it).",
            scenario.name,
            it + 1,
            surfaces.len()
        ),
        svg: training_scatter_with_boundary_svg(
            &format!(
                "{what}: {}, {features}, iteration {}",
                scenario.name,
                it + 1
            ),
            &s.setting,
            scenario.sensor.margin,
            samples,
            &surfaces,
            (theta, v),
            &format!("H = 0 at θ = {theta}, v = {v}"),
        )?,
    })
}

/// Trains and runs the ACC example the way `examples/acc.rs` does, with the
/// seed of the options; pushes its three figures.
fn run_acc(
    opts: &ReproduceOptions,
    folder: &RunFolder,
    figures: &mut Vec<Figure>,
) -> Result<AccFacts, ReportError> {
    let (text, name) = scenario_text("acc", "acc")?;
    let s = AccScenario::from_toml(&text, &name)?;
    let problem = s.learning()?;
    let run =
        |learned: Option<&Learned<crate::systems::acc::AccFeatures>>| s.run(&problem, learned);
    let plain = run(None)?;
    let settings = scaled(s.learning.clone().unwrap_or_default(), opts.quick);
    let t0 = Instant::now();
    let trained = train(&problem, &settings, opts.seed, &|_, _, _| {})?;
    let train_seconds = t0.elapsed().as_secs_f64();
    let model = model_file(
        ModelMeta {
            scenario: s.name.clone(),
            obstacle_type: crate::systems::acc::system::AccType {
                name: "lead car".into(),
                headway: s.headway,
                lead_speed: s.lead_speed,
            },
            reference: None,
            features: crate::systems::acc::ACC_FEATURES.map(String::from).to_vec(),
            horizon: s.horizon,
            seed: opts.seed,
            p_h: 1.0,
        },
        &settings,
        &trained,
    );
    folder.write("model_acc.json", model.to_json()?.as_bytes())?;
    let learned = Learned {
        features: problem.features,
        surfaces: trained.final_surfaces(),
    };
    let with = run(Some(&learned))?;
    let grid = 400;
    let safe_sets = compare_safe_sets(&s, &learned.surfaces, grid)?;
    let last = plain.steps.last().map_or([f64::NAN; 2], |st| st.state);
    let facts = AccFacts {
        study: Study {
            scenario: s.name.clone(),
            features: "acc".into(),
            table: trained.table.clone(),
            evaluation: trained.evaluation.clone(),
            train_seconds,
            settings,
        },
        plain_outcome: plain.outcome().name().into(),
        plain_infeasible_at: plain.infeasible_at,
        plain_state: last,
        plain_blocking: plain
            .blocking
            .iter()
            .map(|t| match t.kind {
                "bound" => "the force bound".to_owned(),
                "barrier" => "the headway barrier row".to_owned(),
                _ => t.to_string(),
            })
            .fold(Vec::new(), |mut v, b| {
                if !v.contains(&b) {
                    v.push(b);
                }
                v
            }),
        learned_outcome: with.outcome().name().into(),
        learned_infeasible_at: with.infeasible_at,
        learned_qps: with.steps.iter().filter(|st| st.control.is_some()).count(),
        learned_min_b: with.min_clearance,
        learned_min_gap: with
            .steps
            .iter()
            .map(|st| st.state[1])
            .fold(f64::INFINITY, f64::min),
        safe_sets,
        grid,
    };
    figures.push(Figure {
        stem: "acc_plain".into(),
        group: "acc",
        caption: format!(
            "ACC, plain CBF-CLF-QP: speed v, headway margin b = z − T v and force against time; {}",
            acc_plain_text(&facts, &s)
        ),
        svg: acc_run_svg(&s, &s.record_of(&plain, String::new()), false)?,
    });
    figures.push(Figure {
        stem: "acc_learned".into(),
        group: "acc",
        caption: format!(
            "ACC with the learned feasibility constraint: {}",
            acc_learned_text(&facts)
        ),
        svg: acc_run_svg(&s, &s.record_of(&with, String::new()), true)?,
    });
    figures.push(Figure {
        stem: "acc_safe_sets".into(),
        group: "acc",
        caption: format!(
            "ACC: the smallest admitted gap at each speed: the learned set (b >= 0 and every H >= 0), Ames et al.'s closed-form safe set with bounded braking, and b = 0. {}",
            acc_sets_text(&facts)
        ),
        svg: safe_set_svg(&s, &learned.surfaces)?,
    });
    Ok(facts)
}

/// An overtaking run in words.
fn overtaking_text(p: &OvertakingReport) -> String {
    format!(
        "{}: {}; min clearance to the other car's disk {:.2} m, min margin to the road edges {:.2} m; {}; final speed {:.2} m/s at y = {:.2} m{}",
        if p.learned {
            "With the learned constraint"
        } else {
            "Plain CBF-QP"
        },
        match p.infeasible_at {
            Some(t) => format!("QP infeasible at t = {t:.1} s"),
            None => format!("all {} QPs feasible", p.steps),
        },
        p.min_clearance,
        p.min_edge_margin,
        if p.passed {
            "passed the other car"
        } else {
            "did not pass the other car"
        },
        p.final_speed,
        p.final_y,
        if p.relaxed_steps + p.conflict_steps > 0 {
            format!(
                "; {} steps with a learned row relaxed outside H >= 0, {} relaxed on conflict",
                p.relaxed_steps, p.conflict_steps
            )
        } else {
            String::new()
        }
    )
}

/// An overtaking run's outcome in a few words: `all 120 QPs feasible, overtook`.
fn overtaking_outcome(o: &OvertakingRun) -> String {
    format!(
        "{}, {}",
        match o.report.infeasible_at {
            Some(t) => format!("QP infeasible at t = {t:.1} s"),
            None => format!("all {} QPs feasible", o.report.steps),
        },
        if o.overtook {
            "overtook"
        } else {
            "did not overtake"
        }
    )
}

/// The first iteration of `study` whose rate is below [`OVERTAKING_EPS`].
fn first_below(study: &Study) -> Option<&IterationRow> {
    study
        .table
        .iter()
        .find(|row| row.infeasibility_rate < OVERTAKING_EPS)
}

/// [`first_below`] in words: `iteration 6 (rate 0.0008, 18 of 21,629)`.
fn first_below_text(study: &Study) -> String {
    match first_below(study) {
        Some(row) => format!(
            "iteration {} (rate {}, {} of {})",
            row.iteration,
            fmt_rate(row.infeasibility_rate),
            thousands(row.infeasible),
            thousands(row.admissible)
        ),
        None => format!(
            "not within {} iterations (last rate {})",
            study.table.len(),
            study
                .table
                .last()
                .map_or("-".into(), |row| fmt_rate(row.infeasibility_rate))
        ),
    }
}

fn acc_plain_text(a: &AccFacts, s: &AccScenario) -> String {
    match a.plain_infeasible_at {
        Some(t) => format!(
            "QP infeasible at t = {t:.1} s at v = {:.2} m/s, z = {:.2} m (b = {:.2} m; blocked by {})",
            a.plain_state[0],
            a.plain_state[1],
            a.plain_state[1] - s.headway * a.plain_state[0],
            if a.plain_blocking.is_empty() {
                "-".into()
            } else {
                a.plain_blocking.join(" and ")
            }
        ),
        None => format!("every QP feasible to t_f ({})", a.plain_outcome),
    }
}

fn acc_learned_text(a: &AccFacts) -> String {
    match a.learned_infeasible_at {
        Some(t) => format!("QP infeasible at t = {t:.1} s"),
        None => format!(
            "every QP feasible ({} QPs), min b = z − T v {:.3} m, min gap {:.2} m",
            a.learned_qps, a.learned_min_b, a.learned_min_gap
        ),
    }
}

fn acc_sets_text(a: &AccFacts) -> String {
    let c = &a.safe_sets;
    format!(
        "On a {g} × {g} grid of the training box: {:.4} of the learned set ({} states) lies outside the closed-form safe set, and the learned set admits {:.4} of the closed-form set ({} states).",
        c.outside_share(),
        thousands(c.learned),
        c.admitted_share(),
        thousands(c.closed_form),
        g = a.grid
    )
}

// ---------------------------------------------------------------------------
// Verdicts
// ---------------------------------------------------------------------------

/// The two-sided 95 % Wilson score interval of `k` of `n`.
fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_964;
    let (nf, p) = (n as f64, k as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * nf)) / (1.0 + z2 / nf);
    let half = z * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt() / (1.0 + z2 / nf);
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Our `k` of `n` against the paper's `rate` of `paper_n` states, lower
/// better: better when our interval lies below the paper's, short when above,
/// reproduced when they overlap (nothing measured: short).
fn compare_rate(rate: f64, paper_n: usize, m: &Measured) -> Verdict {
    if m.of == 0 {
        return Verdict::Short;
    }
    let (plo, phi) = wilson((rate * paper_n as f64).round() as usize, paper_n);
    let (lo, hi) = wilson(m.count, m.of);
    if hi < plo {
        Verdict::Better
    } else if lo > phi {
        Verdict::Short
    } else {
        Verdict::Reproduced
    }
}

/// As [`compare_rate`] for a share where higher is better.
fn compare_share(share: f64, paper_n: usize, m: &Measured) -> Verdict {
    let flipped = Measured::new(m.of - m.count.min(m.of), m.of);
    compare_rate(1.0 - share, paper_n, &flipped)
}

/// A large gap from a paper's rate: 10 times it, or at least 0.001 where the paper has 0.
fn rate_gap(paper: f64, ours: f64) -> bool {
    if paper > 0.0 {
        ours >= 10.0 * paper
    } else {
        ours >= 0.001
    }
}

/// A large gap from the paper's `H >= 0` on the whole generalization band: below 0.99.
fn share_gap(ours: f64) -> bool {
    ours < SHARE_GAP
}

/// Below this share of the generalization band with `H >= 0`, the gap is large.
const SHARE_GAP: f64 = 0.99;
/// Below this share of successful runs where the paper claims all, the gap is large.
const RUNS_GAP: f64 = 0.9;

/// A measured rate or share: 4 decimals, or 2 significant digits of its
/// distance to 0 or 1 when that is below 0.001 (so that 19 of 19,661 does
/// not print as 0.0010 beside a claim "below 0.001", nor 2 of 143,684 as 0).
pub fn fmt_rate(v: f64) -> String {
    let tail = v.min(1.0 - v);
    if tail > 0.0 && tail < 1e-3 {
        let decimals = (1.0 - tail.log10().floor()) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.4}")
    }
}

/// `36 of 128,834`: the counts behind a measured rate or share.
fn counts(m: &Measured) -> String {
    format!("{} of {}", thousands(m.count), thousands(m.of))
}

fn measured(m: &Measured) -> String {
    format!("{} ({})", fmt_rate(m.value), counts(m))
}

/// Closed-loop counts of one controller on one scenario, if it ran.
fn counts_of(r: &Reproduction, scenario: &str, controller: &str) -> Option<OutcomeCounts> {
    summarize(&r.outcomes)
        .into_iter()
        .find(|c| c.scenario == scenario && c.controller == controller)
}

fn runs_text(c: &OutcomeCounts, what: &str) -> String {
    let mut s = format!(
        "{} of {} runs feasible, clear and arrived ({what})",
        c.succeeded, c.runs
    );
    let mut rest = Vec::new();
    for (n, w) in [
        (c.infeasible, "infeasible QP"),
        (c.collisions, "collision"),
        (c.stalled, "stalled"),
        (c.timed_out, "timed out"),
    ] {
        if n > 0 {
            rest.push(format!("{n} {w}"));
        }
    }
    if !rest.is_empty() {
        let _ = write!(s, "; {}", rest.join(", "));
    }
    s
}

/// The summary rows: the paper's claims with our measurement and a verdict
/// computed from the counts, then our additions.
pub fn claims(r: &Reproduction) -> Vec<Claim> {
    let mut out = Vec::new();
    let mut push = |source: &str,
                    claim: String,
                    paper: String,
                    ours: String,
                    verdict: Option<Verdict>,
                    large_gap: bool,
                    addition: bool,
                    section: &str| {
        out.push(Claim {
            source: source.into(),
            claim,
            paper,
            ours,
            verdict,
            large_gap,
            addition,
            section: section.into(),
        })
    };
    let seeds = r.sensor_seeds.len();
    let seeds_word = if seeds == 1 {
        "sensor seed"
    } else {
        "sensor seeds"
    };
    let dests = |n: usize| format!("{} destinations × {seeds} {seeds_word}", n / seeds.max(1));
    // Tables I and II, with the paper's features and (additions) the defaults.
    for (study, paper, table, id, addition) in [
        (&r.regular, &PAPER_TABLE_I, "Table I", "table1", false),
        (&r.irregular, &PAPER_TABLE_II, "Table II", "table2", false),
        (
            &r.regular_default,
            &PAPER_TABLE_I,
            "Table I",
            "table1-default",
            true,
        ),
        (
            &r.irregular_default,
            &PAPER_TABLE_II,
            "Table II",
            "table2-default",
            true,
        ),
    ] {
        let e = &study.evaluation;
        let with = if addition {
            format!(", {} features (our default)", study.features)
        } else {
            String::new()
        };
        let source = if addition { "ours" } else { table };
        push(
            source,
            format!("{table}{with}: in-band test rate"),
            format!("{:.4} ({})", paper.test.0, paper.test.1),
            measured(&e.in_band_rate),
            Some(compare_rate(
                paper.test.0,
                paper.test_states,
                &e.in_band_rate,
            )),
            rate_gap(paper.test.0, e.in_band_rate.value),
            addition,
            id,
        );
        push(
            source,
            format!("{table}{with}: generalization rate"),
            format!("{:.4} ({})", paper.generalization.0, paper.generalization.2),
            measured(&e.generalization_rate),
            Some(compare_rate(
                paper.generalization.0,
                paper.generalization_states,
                &e.generalization_rate,
            )),
            rate_gap(paper.generalization.0, e.generalization_rate.value),
            addition,
            id,
        );
        push(
            source,
            format!("{table}{with}: H >= 0 on the generalization band"),
            format!("{:.4} ({})", paper.generalization.1, paper.generalization.2),
            measured(&e.generalization_h_nonnegative),
            Some(compare_share(
                paper.generalization.1,
                paper.generalization_states,
                &e.generalization_h_nonnegative,
            )),
            share_gap(e.generalization_h_nonnegative.value),
            addition,
            id,
        );
    }
    // Fig. 4.
    let f = &r.fig4;
    let plain_ok =
        f.plain_infeasible_at.is_some() && f.plain_blocking_obstacles.iter().any(|o| o == "A");
    push(
        "Fig. 4a",
        "the plain QP goes infeasible near obstacle A".into(),
        "infeasible close to A".into(),
        match f.plain_infeasible_at {
            Some(t) => format!(
                "infeasible at t = {t:.1} s, blocked by {} ({:.2} m from the safe circle of A)",
                f.plain_blocking.join(" and "),
                f.plain_clearance_a
            ),
            None => format!("no infeasible QP ({})", f.plain_outcome),
        },
        Some(if plain_ok {
            Verdict::Reproduced
        } else {
            Verdict::Short
        }),
        !plain_ok,
        false,
        "closed-loop",
    );
    let relaxed_ok = f.relaxed_outcome == "arrived";
    push(
        "Fig. 4b",
        "with the control bounds relaxed the run goes through".into(),
        "every QP feasible, u1 beyond its bound".into(),
        format!(
            "{}{}; |u1| up to {:.2} rad/s (bound {}), |u2| up to {:.2} m/s² (bound {})",
            f.relaxed_outcome,
            f.relaxed_arrival
                .map_or(String::new(), |t| format!(" at t = {t:.1} s")),
            f.relaxed_max_u1,
            f.u_max[0],
            f.relaxed_max_u2,
            f.u_max[1]
        ),
        Some(if relaxed_ok {
            Verdict::Reproduced
        } else {
            Verdict::Short
        }),
        !relaxed_ok,
        false,
        "closed-loop",
    );
    // Figs. 6 and 7.
    let reg_default = format!("learned ({})", r.regular_default.features);
    let irr_default = format!("learned ({})", r.irregular_default.features);
    for (controller, addition, what) in [
        ("learned", false, "the paper's features".to_owned()),
        (
            reg_default.as_str(),
            true,
            format!("{} features, our default", r.regular_default.features),
        ),
    ] {
        if let Some(c) = counts_of(r, "robot-regular", controller) {
            let (_, v, gap) = loop_claim(&c).unwrap_or(("", Verdict::Short, true));
            let v = Some(v);
            push(
                if addition { "ours" } else { "Fig. 6" },
                format!(
                    "learned constraint ({what}): all 8 destinations feasible, clear and reached"
                ),
                "all 8 feasible and reached".into(),
                runs_text(&c, &dests(c.runs)),
                v,
                gap,
                addition,
                "closed-loop",
            );
        }
    }
    for (controller, addition, what) in [
        (
            "learned",
            false,
            "learned constraint, the paper's features".to_owned(),
        ),
        (
            irr_default.as_str(),
            true,
            format!(
                "learned constraint, {} features (our default)",
                r.irregular_default.features
            ),
        ),
        (
            "learned, detour",
            true,
            "learned constraint (paper features) with the detour tie-break".to_owned(),
        ),
        (
            "plain, detour",
            true,
            "plain QP with the detour tie-break, no learned rows".to_owned(),
        ),
    ] {
        if let Some(c) = counts_of(r, "robot-irregular", controller) {
            let (_, v, gap) = loop_claim(&c).unwrap_or(("", Verdict::Short, true));
            let v = Some(v);
            push(
                if addition { "ours" } else { "Fig. 7" },
                format!(
                    "irregular cases 1 and 2, {what}: every QP feasible, trap avoided, destination reached in most cases"
                ),
                "feasible, trap avoided, reached in most cases".into(),
                runs_text(&c, &format!("2 cases × {seeds} {seeds_word}")),
                v,
                gap,
                addition,
                "closed-loop",
            );
        }
    }
    // Fig. 8 and the overtaking loop: judged on the paper's features, our
    // default shown beside.
    let run_of = |controller: &str| {
        r.overtaking_reports
            .iter()
            .find(|o| o.controller == controller)
    };
    let default_name = format!("learned ({})", r.overtaking_default.features);
    let default_phrase = format!("{} features", r.overtaking_default.features);
    if let (Some(p), Some(l)) = (run_of("plain"), run_of("learned")) {
        let ok = p.report.infeasible_at.is_some() && l.overtook;
        let mut ours = format!(
            "plain: {}; learned (the paper's features): {}",
            p.report
                .infeasible_at
                .map_or("every QP feasible".into(), |t| format!(
                    "infeasible at t = {t:.1} s"
                )),
            overtaking_outcome(l)
        );
        if let Some(d) = run_of(&default_name) {
            let _ = write!(
                ours,
                "; our default beside, not judged: {default_name}: {}",
                overtaking_outcome(d)
            );
        }
        push(
            "Fig. 8",
            "overtaking: the plain QP goes infeasible; with the learned constraint every QP is feasible and the ego overtakes".into(),
            "plain infeasible; learned overtakes".into(),
            ours,
            Some(if ok { Verdict::Reproduced } else { Verdict::Short }),
            !ok,
            false,
            "overtaking",
        );
    }
    let p = PAPER_OVERTAKING_ITERATIONS;
    let below = first_below(&r.overtaking);
    push(
        "§V-B",
        format!("overtaking: the rate falls below {OVERTAKING_EPS} in about {p} iterations"),
        format!("about {p} iterations"),
        format!(
            "the paper's features: {}; our default beside, not judged: {default_phrase}: {}",
            first_below_text(&r.overtaking),
            first_below_text(&r.overtaking_default)
        ),
        Some(match below {
            Some(row) if row.iteration + 2 < p => Verdict::Better,
            Some(row) if row.iteration <= p + 2 => Verdict::Reproduced,
            _ => Verdict::Short,
        }),
        below.is_none(),
        false,
        "overtaking",
    );
    // Our additions: coverage, ACC.
    for (study, id) in [
        (&r.regular, "extra"),
        (&r.regular_default, "extra"),
        (&r.irregular, "extra"),
        (&r.irregular_default, "extra"),
        (&r.overtaking, "overtaking"),
        (&r.overtaking_default, "overtaking"),
    ] {
        push(
            "ours",
            format!(
                "coverage, {}, {} features: the share of the plain-feasible in-band states the learned rows admit",
                study.scenario, study.features
            ),
            "not reported".into(),
            measured(&study.evaluation.coverage),
            None,
            false,
            true,
            id,
        );
    }
    let a = &r.acc;
    let acc_ok = a.plain_infeasible_at.is_some() && a.learned_infeasible_at.is_none();
    push(
        "ours",
        "ACC (Ames et al.'s cruise control, not in the paper): the plain QP goes infeasible, the learned constraint keeps every QP feasible".into(),
        "the method's claim, on another system".into(),
        format!(
            "plain: {}; learned: {}",
            a.plain_infeasible_at
                .map_or("every QP feasible".into(), |t| format!("infeasible at t = {t:.1} s")),
            acc_learned_text(a)
        ),
        Some(if acc_ok { Verdict::Reproduced } else { Verdict::Short }),
        !acc_ok,
        true,
        "acc",
    );
    push(
        "ours",
        "ACC: the learned set against Ames et al.'s closed-form safe set".into(),
        "not in the paper".into(),
        format!(
            "{:.4} of the learned set outside the closed-form set; {:.4} of the closed-form set admitted",
            a.safe_sets.outside_share(),
            a.safe_sets.admitted_share()
        ),
        None,
        false,
        true,
        "acc",
    );
    out
}

/// The paper's claim for a closed-loop controller and our verdict with the
/// large-gap flag: robot-regular's learned runs "all 8 feasible and reached"
/// (Fig. 6); robot-irregular's "feasible, trap avoided, reached in most
/// cases" (Fig. 7). `None` for the plain QP (the paper shows no such runs).
fn loop_claim(c: &OutcomeCounts) -> Option<(&'static str, Verdict, bool)> {
    if !c.controller.starts_with("learned") && c.controller != "plain, detour" {
        return None;
    }
    let gap = (c.succeeded as f64) < RUNS_GAP * c.runs as f64;
    let (paper, ok) = match c.scenario.as_str() {
        "robot-regular" => (
            "all 8 feasible and reached (Fig. 6)",
            c.runs > 0 && c.succeeded == c.runs,
        ),
        "robot-irregular" => (
            "feasible, trap avoided, reached in most cases (Fig. 7)",
            c.infeasible == 0 && c.collisions == 0 && 2 * c.succeeded > c.runs,
        ),
        _ => return None,
    };
    Some((
        paper,
        if ok {
            Verdict::Reproduced
        } else {
            Verdict::Short
        },
        gap,
    ))
}

// ---------------------------------------------------------------------------
// Tables
// ---------------------------------------------------------------------------

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into())
}

/// Table rows `(iteration, paper rate, ours rate, paper acc, ours acc, paper train, ours train, paper test, ours test)`.
fn comparison_rows(study: &Study, paper: &PaperTable) -> Vec<[String; 9]> {
    let n = study.table.len().max(paper.rows.len());
    let mut rows = Vec::new();
    for i in 0..n {
        let p = paper.rows.get(i);
        let o = study.table.get(i);
        rows.push([
            (i + 1).to_string(),
            p.map(|p| format!("{:.4}", p.0))
                .unwrap_or_else(|| "-".into()),
            o.map(|o| fmt_rate(o.infeasibility_rate))
                .unwrap_or_else(|| "-".into()),
            p.map(|p| format!("{:.4}", p.1))
                .unwrap_or_else(|| "-".into()),
            o.map(|o| fmt_opt(o.accuracy)).unwrap_or_else(|| "-".into()),
            p.map(|p| p.2.to_owned()).unwrap_or_else(|| "-".into()),
            o.map(|o| o.train.to_string()).unwrap_or_else(|| "-".into()),
            p.map(|p| p.3.to_owned()).unwrap_or_else(|| "-".into()),
            o.map(|o| format!("{} ({})", o.accuracy_samples, o.sampled))
                .unwrap_or_else(|| "-".into()),
        ]);
    }
    let e = &study.evaluation;
    rows.push([
        "test (in band)".into(),
        format!("{:.4}", paper.test.0),
        fmt_rate(e.in_band_rate.value),
        String::new(),
        String::new(),
        String::new(),
        String::new(),
        paper.test.1.into(),
        format!("{} admissible", e.in_band_rate.of),
    ]);
    rows.push([
        "generalization".into(),
        format!("{:.4}", paper.generalization.0),
        fmt_rate(e.generalization_rate.value),
        format!("{:.4}", paper.generalization.1),
        format!(
            "{} (H >= 0)",
            fmt_rate(e.generalization_h_nonnegative.value)
        ),
        String::new(),
        String::new(),
        paper.generalization.2.into(),
        format!("{}", e.generalization_h_nonnegative.of),
    ]);
    rows
}

const TABLE_HEADER: [&str; 9] = [
    "iter.",
    "rate (paper)",
    "rate (ours)",
    "accuracy (paper)",
    "accuracy (ours)",
    "train (paper)",
    "train (ours)",
    "test (paper)",
    "test (ours)",
];

fn csv_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let quote = |c: &str| {
        if c.contains(',') || c.contains('"') {
            format!("\"{}\"", c.replace('"', "\"\""))
        } else {
            c.to_owned()
        }
    };
    let mut s = header
        .iter()
        .map(|h| quote(h))
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    for r in rows {
        s.push_str(&r.iter().map(|c| quote(c)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

/// Closed-loop counts of one (scenario, controller) pair over its runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutcomeCounts {
    /// Scenario.
    pub scenario: String,
    /// Controller.
    pub controller: String,
    /// Features of its learned rows (`none` for the plain QP).
    pub features: String,
    /// Runs.
    pub runs: usize,
    /// Runs with an infeasible QP.
    pub infeasible: usize,
    /// Runs whose min clearance is negative beyond [`COLLISION_TOLERANCE`].
    pub collisions: usize,
    /// Runs that arrived.
    pub arrived: usize,
    /// Runs that stalled.
    pub stalled: usize,
    /// Runs still on their way at `t_f`.
    pub timed_out: usize,
    /// Runs feasible, clear and arrived (`docs/method.md`, section 9).
    pub succeeded: usize,
}

/// A collision: the min clearance is negative beyond [`COLLISION_TOLERANCE`]
/// (the numerical tolerance of a run that slides along a barrier), as the
/// Monte-Carlo study counts it.
fn collided(min_clearance: f64) -> bool {
    min_clearance < -COLLISION_TOLERANCE
}

/// [`OutcomeCounts`] per (scenario, controller), in order of first appearance.
pub fn summarize(outcomes: &[Outcome]) -> Vec<OutcomeCounts> {
    let mut keys: Vec<(&str, &str)> = Vec::new();
    for o in outcomes {
        let k = (o.scenario.as_str(), o.controller.as_str());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.iter()
        .map(|&(sc, ctl)| {
            let sel: Vec<&Outcome> = outcomes
                .iter()
                .filter(|o| o.scenario == sc && o.controller == ctl)
                .collect();
            let count = |f: &dyn Fn(&Outcome) -> bool| sel.iter().filter(|o| f(o)).count();
            OutcomeCounts {
                scenario: sc.to_owned(),
                controller: ctl.to_owned(),
                features: sel.first().map_or("none".into(), |o| o.features.clone()),
                runs: sel.len(),
                infeasible: count(&|o| o.infeasible_at.is_some()),
                collisions: count(&|o| collided(o.min_clearance)),
                arrived: count(&|o| o.arrival_time.is_some()),
                stalled: count(&|o| o.outcome == "stalled"),
                timed_out: count(&|o| o.outcome == "timed_out"),
                succeeded: count(&|o| {
                    o.infeasible_at.is_none()
                        && !collided(o.min_clearance)
                        && o.arrival_time.is_some()
                }),
            }
        })
        .collect()
}

const OUTCOME_HEADER: [&str; 11] = [
    "scenario",
    "controller",
    "features",
    "case",
    "sensor seed",
    "outcome",
    "infeasible at [s]",
    "stalled at [s]",
    "min clearance [m]",
    "arrival [s]",
    "final distance [m]",
];

fn outcome_rows(outcomes: &[Outcome]) -> Vec<Vec<String>> {
    let t = |v: Option<f64>| v.map(|t| format!("{t:.1}")).unwrap_or_else(|| "-".into());
    outcomes
        .iter()
        .map(|o| {
            vec![
                o.scenario.clone(),
                o.controller.clone(),
                o.features.clone(),
                o.case.clone(),
                o.seed.to_string(),
                o.outcome.clone(),
                t(o.infeasible_at),
                t(o.stalled_at),
                format!("{:.3}", o.min_clearance),
                t(o.arrival_time),
                format!("{:.3}", o.final_distance),
            ]
        })
        .collect()
}

/// Writes the CSV tables, `results.json`, the figures and `report.md`.
fn write_files(out: &RunFolder, r: &Reproduction, figures: &[Figure]) -> Result<(), ReportError> {
    for (study, paper, file) in [
        (&r.regular, &PAPER_TABLE_I, "table1.csv".to_owned()),
        (
            &r.regular_default,
            &PAPER_TABLE_I,
            format!("table1_{}.csv", r.regular_default.features),
        ),
        (&r.irregular, &PAPER_TABLE_II, "table2.csv".to_owned()),
        (
            &r.irregular_default,
            &PAPER_TABLE_II,
            format!("table2_{}.csv", r.irregular_default.features),
        ),
    ] {
        let rows: Vec<Vec<String>> = comparison_rows(study, paper)
            .into_iter()
            .map(Vec::from)
            .collect();
        out.write(&file, csv_table(&TABLE_HEADER, &rows).as_bytes())?;
    }
    out.write(
        "closed_loop.csv",
        csv_table(&OUTCOME_HEADER, &outcome_rows(&r.outcomes)).as_bytes(),
    )?;
    let claims: Vec<Vec<String>> = r
        .claims
        .iter()
        .map(|c| {
            vec![
                c.source.clone(),
                c.claim.clone(),
                c.paper.clone(),
                c.ours.clone(),
                c.verdict.map_or("-".into(), |v| v.word().to_owned()),
                c.large_gap.to_string(),
            ]
        })
        .collect();
    out.write(
        "summary.csv",
        csv_table(
            &["source", "claim", "paper", "ours", "verdict", "large gap"],
            &claims,
        )
        .as_bytes(),
    )?;
    for f in figures {
        out.write(&format!("{}.svg", f.stem), f.svg.as_bytes())?;
    }
    Ok(())
}

/// Writes `results.json`, `report.md` and `report.html` (after the stage times are known).
fn write_report(out: &RunFolder, r: &Reproduction, figures: &[Figure]) -> Result<(), ReportError> {
    out.write("results.json", serde_json::to_string_pretty(r)?.as_bytes())?;
    let doc = document(r);
    out.write("report.md", markdown(&doc, figures).as_bytes())?;
    out.write("report.html", html(&doc, figures).as_bytes())?;
    Ok(())
}

// ---------------------------------------------------------------------------
// The document (one model, rendered to HTML and Markdown)
// ---------------------------------------------------------------------------

/// A table cell with an optional CSS class (`v-reproduced`, `v-better`, `v-short`, `gap`).
struct Cell {
    text: String,
    class: &'static str,
}

impl From<String> for Cell {
    fn from(text: String) -> Self {
        Self { text, class: "" }
    }
}

impl From<&str> for Cell {
    fn from(text: &str) -> Self {
        Self {
            text: text.to_owned(),
            class: "",
        }
    }
}

fn cell(text: impl Into<String>, class: &'static str) -> Cell {
    Cell {
        text: text.into(),
        class,
    }
}

fn verdict_cell(v: Option<Verdict>) -> Cell {
    match v {
        Some(v) => cell(
            v.word(),
            match v {
                Verdict::Reproduced => "v-reproduced",
                Verdict::Better => "v-better",
                Verdict::Short => "v-short",
            },
        ),
        None => cell("ours only", "v-none"),
    }
}

/// A cell flagged as a large gap from the paper.
fn gap_cell(text: String, gap: bool) -> Cell {
    if gap {
        cell(format!("{text} ⚠"), "gap")
    } else {
        text.into()
    }
}

/// Text with inline markup: `[label](#id)` links and `` `code` ``.
enum Block {
    Heading(u8, String, String),
    Para(String),
    /// Header, rows, and whether number-like cells are right-aligned.
    Table(Vec<String>, Vec<Vec<Cell>>, bool),
    List(Vec<String>),
    Figures(&'static str),
    Details(String, Vec<Block>),
}

fn heading(level: u8, id: &str, text: impl Into<String>) -> Block {
    Block::Heading(level, id.to_owned(), text.into())
}

fn para(text: impl Into<String>) -> Block {
    Block::Para(text.into())
}

fn table(header: &[&str], rows: Vec<Vec<Cell>>) -> Block {
    Block::Table(header.iter().map(|h| (*h).to_owned()).collect(), rows, true)
}

/// A table of prose: every cell left-aligned.
fn text_table(header: &[&str], rows: Vec<Vec<Cell>>) -> Block {
    Block::Table(
        header.iter().map(|h| (*h).to_owned()).collect(),
        rows,
        false,
    )
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Inline markup to HTML: escaped text, `[label](#id)` as links, `` `x` `` as
/// code, `*x*` as emphasis.
fn inline_html(s: &str) -> String {
    let mut out = String::new();
    let mut rest = s;
    loop {
        let link = rest.find('[').and_then(|i| {
            let close = i + rest[i..].find("](")?;
            let end = close + rest[close..].find(')')?;
            let target = &rest[close + 2..end];
            (target.starts_with('#') || target.starts_with("https://")).then_some((i, close, end))
        });
        let code = rest.find('`').and_then(|i| {
            let end = i + 1 + rest[i + 1..].find('`')?;
            Some((i, end))
        });
        let em = rest.find('*').and_then(|i| {
            let end = i + 1 + rest[i + 1..].find('*')?;
            let inner = &rest[i + 1..end];
            (!inner.is_empty() && !inner.starts_with(' ') && !inner.ends_with(' '))
                .then_some((i, end))
        });
        let first = [link.map(|l| l.0), code.map(|c| c.0), em.map(|e| e.0)]
            .into_iter()
            .flatten()
            .min();
        match first {
            Some(i) if link.is_some_and(|l| l.0 == i) => {
                let (_, close, end) = link.unwrap_or_default();
                out.push_str(&html_escape(&rest[..i]));
                let _ = write!(
                    out,
                    "<a href=\"{}\">{}</a>",
                    html_escape(&rest[close + 2..end]),
                    inline_html(&rest[i + 1..close])
                );
                rest = &rest[end + 1..];
            }
            Some(i) if code.is_some_and(|c| c.0 == i) => {
                let (_, end) = code.unwrap_or_default();
                out.push_str(&html_escape(&rest[..i]));
                let _ = write!(out, "<code>{}</code>", html_escape(&rest[i + 1..end]));
                rest = &rest[end + 1..];
            }
            Some(i) => {
                let (_, end) = em.unwrap_or_default();
                out.push_str(&html_escape(&rest[..i]));
                let _ = write!(out, "<em>{}</em>", html_escape(&rest[i + 1..end]));
                rest = &rest[end + 1..];
            }
            None => {
                out.push_str(&html_escape(rest));
                return out;
            }
        }
    }
}

/// A cell that reads as a number (right-aligned).
fn numeric(s: &str) -> bool {
    s.len() < 28
        && s.chars()
            .next()
            .is_some_and(|c| c.is_ascii_digit() || c == '-' || c == '−')
}

const CSS: &str = "body{font-family:sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\
table{border-collapse:collapse;margin:0.8em 0;font-size:0.88em}td,th{border:1px solid #bbb;padding:0.2em 0.55em;text-align:left;vertical-align:top}\
th{background:#eee}td.n{text-align:right;white-space:nowrap}\
.v-reproduced{background:#dff0d8;font-weight:bold}.v-better{background:#d9edf7;font-weight:bold}.v-short{background:#fbe3d0;font-weight:bold}.v-none{color:#666}\
.gap{background:#f8d7da;font-weight:bold}figure{margin:1.6em 0}figcaption{font-size:0.88em;color:#444;max-width:900px}\
svg{max-width:100%;height:auto}code{background:#f3f3f3;padding:0 0.2em}h2{border-bottom:1px solid #ccc;padding-bottom:0.2em;margin-top:1.8em}\
nav ol{columns:2}details{margin:0.8em 0}summary{cursor:pointer}";

fn html(doc: &[Block], figures: &[Figure]) -> String {
    let mut h = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>feasible: reproduction report</title>\n<style>",
    );
    h.push_str(CSS);
    h.push_str("</style></head><body>\n");
    html_blocks(&mut h, doc, figures);
    h.push_str("</body></html>\n");
    h
}

fn html_blocks(h: &mut String, doc: &[Block], figures: &[Figure]) {
    for b in doc {
        match b {
            Block::Heading(level, id, text) => {
                let _ = writeln!(h, "<h{level} id=\"{id}\">{}</h{level}>", inline_html(text));
            }
            Block::Para(text) => {
                let _ = writeln!(h, "<p>{}</p>", inline_html(text));
            }
            Block::Table(header, rows, numbers) => {
                h.push_str("<table>\n<thead><tr>");
                for c in header {
                    let _ = write!(h, "<th>{}</th>", inline_html(c));
                }
                h.push_str("</tr></thead>\n<tbody>\n");
                for r in rows {
                    h.push_str("<tr>");
                    for c in r {
                        let class = match (c.class.is_empty(), *numbers && numeric(&c.text)) {
                            (true, false) => String::new(),
                            (true, true) => " class=\"n\"".to_owned(),
                            (false, false) => format!(" class=\"{}\"", c.class),
                            (false, true) => format!(" class=\"{} n\"", c.class),
                        };
                        let _ = write!(h, "<td{class}>{}</td>", inline_html(&c.text));
                    }
                    h.push_str("</tr>\n");
                }
                h.push_str("</tbody></table>\n");
            }
            Block::List(items) => {
                h.push_str("<ul>\n");
                for i in items {
                    let _ = writeln!(h, "<li>{}</li>", inline_html(i));
                }
                h.push_str("</ul>\n");
            }
            Block::Figures(group) => {
                for f in figures.iter().filter(|f| f.group == *group) {
                    let _ = writeln!(
                        h,
                        "<figure id=\"{}\">{}<figcaption><b>{}</b>: {}</figcaption></figure>",
                        f.stem,
                        strip_xml_declaration(&f.svg),
                        f.stem,
                        inline_html(&f.caption)
                    );
                }
            }
            Block::Details(summary, body) => {
                let _ = writeln!(h, "<details><summary>{}</summary>", inline_html(summary));
                html_blocks(h, body, figures);
                h.push_str("</details>\n");
            }
        }
    }
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

fn markdown(doc: &[Block], figures: &[Figure]) -> String {
    let mut m = String::new();
    md_blocks(&mut m, doc, figures);
    m
}

fn md_blocks(m: &mut String, doc: &[Block], figures: &[Figure]) {
    for b in doc {
        match b {
            Block::Heading(level, id, text) => {
                let hashes = "#".repeat(usize::from(*level));
                let _ = writeln!(m, "<a id=\"{id}\"></a>\n\n{hashes} {text}\n");
            }
            Block::Para(text) => {
                let _ = writeln!(m, "{text}\n");
            }
            Block::Table(header, rows, _) => {
                let _ = writeln!(
                    m,
                    "| {} |\n|{}",
                    header
                        .iter()
                        .map(|h| md_cell(h))
                        .collect::<Vec<_>>()
                        .join(" | "),
                    "---|".repeat(header.len())
                );
                for r in rows {
                    let cells: Vec<String> = r
                        .iter()
                        .map(|c| {
                            if c.class.starts_with("v-") && c.class != "v-none" {
                                format!("**{}**", md_cell(&c.text))
                            } else {
                                md_cell(&c.text)
                            }
                        })
                        .collect();
                    let _ = writeln!(m, "| {} |", cells.join(" | "));
                }
                m.push('\n');
            }
            Block::List(items) => {
                for i in items {
                    let _ = writeln!(m, "- {i}");
                }
                m.push('\n');
            }
            Block::Figures(group) => {
                for f in figures.iter().filter(|f| f.group == *group) {
                    let _ = writeln!(
                        m,
                        "![{}]({}.svg)\n\n*{}*: {}\n",
                        f.stem, f.stem, f.stem, f.caption
                    );
                }
            }
            Block::Details(summary, body) => {
                let _ = writeln!(m, "<details><summary>{summary}</summary>\n");
                md_blocks(m, body, figures);
                m.push_str("</details>\n\n");
            }
        }
    }
}

fn strip_xml_declaration(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

/// Feature keys as code: `` `relative`, `polar` ``.
fn keys<'a>(keys: impl Iterator<Item = &'a str>) -> String {
    keys.map(|k| format!("`{k}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The verdict and gap rules, as the glossary states them.
const VERDICT_RULES: &str = "Rates and shares: our 95 % Wilson interval against the paper's (its rate on its sample count): *better* when ours lies entirely on the better side, *short* when entirely on the worse side, *reproduced* when they overlap. Closed loops: *reproduced* when the claim holds on every run counted (Fig. 7: every QP feasible, no collision, and more than half of the runs arrive, the paper's \"in most cases\"), else *short*. The overtaking iteration count (judged on the paper's features): *reproduced* within 2 of the paper's 6, *better* below, *short* above or never. *ours only*: nothing in the paper to compare with.";

fn glossary(r: &Reproduction) -> Vec<Vec<Cell>> {
    let rows: [(&str, String); 28] = [
        ("rate (QP infeasibility rate)", "infeasible / admissible among the sampled states of an iteration, labelled with the rows learned so far; `k of n` gives the counts (docs/method.md, section 9)".into()),
        ("accuracy", "share of the class-balanced held-out set on which H(z) >= 0 exactly when the label is +1 (feasible)".into()),
        ("admissible", "a state inside the sets the HOCBFs keep invariant (b >= 0 and ψ1 >= 0 for every disk of the type) and with every learned H_k >= 0 so far; only admissible states are labelled (docs/method.md, section 8.3)".into()),
        ("in band / test (in band)", "states drawn in the sampling band (distance 7-13 m to the nearest centre); the final test draws batches until it holds at least the paper's count of admissible states".into()),
        ("generalization", "states of the band outside the sampling band (distance 13-32 m): their infeasibility rate, and the share with H >= 0".into()),
        ("H >= 0 (gen.)", "among generalization states with b >= 0 and ψ1 >= 0 for every disk, the share with every H_k >= 0 (the paper's \"accuracy 100 % (i.e. H >= 0)\")".into()),
        ("coverage (ours)", "among in-band test states admissible and feasible without learned rows, the share the learned rows admit (every H_k >= 0): a rate of 0 means little if coverage is low (docs/method.md, section 9)".into()),
        ("\"1k (20k)\"", "test column: the accuracy set (1k states) and, in brackets, the states the rate was measured on (20k) (the paper's reading, docs/method.md, section 10)".into()),
        ("train", "samples the SVM was fitted on (class-balanced)".into()),
        ("infeasible of admissible", "the counts behind a rate: infeasible states among the admissible ones labelled".into()),
        ("test (paper) / test (ours)", "the states behind the accuracy and the rate, as \"1k (20k)\"; for the test row the admissible states of the in-band test, for the generalization row the states behind the H >= 0 share".into()),
        ("surfaces", "iterations of the feedback loop that ran (the rows of the table above)".into()),
        ("controller", "`plain`: the CBF-CLF-QP (overtaking: CBF-QP) without learned rows; `learned`: with the learned constraint, the paper's features; `learned (polar)` and the like: with the named features; `..., detour`: with the detour tie-break".into()),
        ("min clearance [m]", format!("the smallest distance to the safe circle of any obstacle (or the other car's covering disk) over the run; negative beyond {COLLISION_TOLERANCE:e} m is a collision (within it, a run sliding along a barrier; the Monte-Carlo study counts the same way)")),
        ("final distance [m]", "distance to the destination at the last recorded state".into()),
        ("min edge margin / passed / overtook", "overtaking: the smallest distance of the ego's centre band to the road edges (>= 0: on the road); leading the other car by the pass margin at t_f; overtook = every QP feasible, clear, on the road, passed and back to the desired speed (docs/method.md, section 9)".into()),
        ("relaxed steps / relaxed on conflict", "overtaking: steps with a learned row relaxed because H < 0 (docs/method.md, section 8.7), and steps whose learned rows were relaxed because they made the QP infeasible (section 8.9)".into()),
        ("iter.", "iteration of the feedback loop; the last iteration only measures the rate of the final rows".into()),
        ("features", format!("the features z of the learned hypersurface (docs/method.md, section 8.1). Robot: {}, `relative` the paper's; *our default* is what `RobotFeatures::default_for` picks for the type's number of disks ({} for a single disk, {} for the irregular pair). Overtaking: {}, `relative` the paper's; *our default* is the scenario's `training.features` ({})",
            keys(RobotFeatures::ALL.iter().map(|f| f.key())),
            r.regular_default.features,
            r.irregular_default.features,
            keys(CarFeatures::ALL.iter().map(|f| f.key())),
            r.overtaking_default.features)),
        ("feasible / clear / arrived", format!("every QP of the run feasible / minimum clearance to every obstacle not negative beyond {COLLISION_TOLERANCE:e} m / within the arrival radius (1 m) of the destination by t_f; \"feasible, clear and arrived\" is the closed-loop success (docs/method.md, section 9)")),
        ("outcome: arrived", "the run reached its destination (feasible throughout)".into()),
        ("outcome: infeasible", "a QP turned infeasible; the run stops there (a red × on figures)".into()),
        ("outcome: stalled", "the robot stopped short of the destination: slower than the stall speed for the stall time (docs/method.md, section 11.4); ■ on figures, at the start of the stall".into()),
        ("outcome: timed_out", "still on its way at t_f; ◆ on figures".into()),
        ("sensor seed", "seed of the sensor's noise; the closed-loop tables count every seed, the figures show the first".into()),
        ("detour", "the optional tie-break of the heading CLF (`[closed_loop] detour_clearance`, here v_max / u1_max = 10 m): when a near disk hides the destination, aim past the disks' shadow (docs/method.md, sections 4 and 11.4); off in the shipped scenarios".into()),
        ("reproduced / better / short", VERDICT_RULES.into()),
        ("⚠ large gap", format!("a rate at least 10 times the paper's (or at least 0.001 where the paper has 0), H >= 0 on less than {SHARE_GAP} of the generalization band where the paper has all of it, fewer than {:.0} % of the runs succeeding where the paper claims all, or a failed qualitative claim", RUNS_GAP * 100.0)),
    ];
    rows.into_iter()
        .map(|(t, d)| vec![cell(t, ""), d.into()])
        .collect()
}

/// The comparison table of a study, with the counts behind each rate and large gaps flagged.
fn comparison_block(study: &Study, paper: &PaperTable) -> Block {
    let rows = comparison_rows(study, paper);
    let e = &study.evaluation;
    let n = rows.len();
    let mut out = Vec::new();
    for (i, r) in rows.into_iter().enumerate() {
        let counts = if i + 2 < n {
            study.table.get(i).map_or("-".into(), |o| {
                format!("{} of {}", thousands(o.infeasible), thousands(o.admissible))
            })
        } else if i + 2 == n {
            counts(&e.in_band_rate)
        } else {
            counts(&e.generalization_rate)
        };
        let [a, b, c, d, f, g, h, k, l] = r;
        let (rate_gap_here, share_gap_here) = if i + 2 == n {
            (rate_gap(paper.test.0, e.in_band_rate.value), false)
        } else if i + 1 == n {
            (
                rate_gap(paper.generalization.0, e.generalization_rate.value),
                share_gap(e.generalization_h_nonnegative.value),
            )
        } else {
            (false, false)
        };
        out.push(vec![
            a.into(),
            b.into(),
            gap_cell(c, rate_gap_here),
            counts.into(),
            d.into(),
            gap_cell(f, share_gap_here),
            g.into(),
            h.into(),
            k.into(),
            l.into(),
        ]);
    }
    table(
        &[
            "iter.",
            "rate (paper)",
            "rate (ours)",
            "infeasible of admissible (ours)",
            "accuracy (paper)",
            "accuracy (ours)",
            "train (paper)",
            "train (ours)",
            "test (paper)",
            "test (ours)",
        ],
        out,
    )
}

/// The large gaps of the claims pointing at `section`, as a sentence.
fn gap_note(r: &Reproduction, section: &str) -> Option<Block> {
    let gaps: Vec<String> = r
        .claims
        .iter()
        .filter(|c| c.section == section && c.large_gap)
        .map(|c| {
            format!(
                "{}: ours {} against the paper's {}",
                c.claim, c.ours, c.paper
            )
        })
        .collect();
    (!gaps.is_empty()).then(|| para(format!("⚠ Large gaps from the paper: {}.", gaps.join("; "))))
}

fn study_note(study: &Study) -> Block {
    let features = RobotFeatures::from_key(&study.features);
    let e = &study.evaluation;
    para(format!(
        "Features: {} ({}). Coverage {} (ours). Training {:.1} s. The bracketed test counts are the states drawn; the rate is over the admissible ones (column 4).",
        study.features,
        features.map_or(String::new(), features_formula),
        measured(&e.coverage),
        study.train_seconds
    ))
}

fn document(r: &Reproduction) -> Vec<Block> {
    let mut d = Vec::new();
    let mode = if r.quick {
        "quick (sample counts / 10: the numbers are rough)"
    } else {
        "full (the paper's sample counts)"
    };
    d.push(heading(
        1,
        "top",
        "Learning feasibility constraints for CBFs: reproduction",
    ));
    d.push(para(format!(
        "A reproduction of W. Xiao, C. G. Cassandras, C. A. Belta, \"Learning Feasibility Constraints for Control Barrier Functions\", ECC 2023 ([arXiv:2303.09403](https://arxiv.org/abs/2303.09403)), by `feasible reproduce`: training seed {}, sensor seeds {}, mode {mode}, {:.0} s. Every number below comes from this run; the method and every default are in `docs/method.md`.",
        r.seed,
        seeds_text(&r.sensor_seeds),
        r.seconds
    )));

    // The verdict.
    d.push(heading(2, "summary", "Verdict"));
    d.push(para("Each claim of the paper with the paper's figure, ours and a word computed from the measured counts: *reproduced*, *better* or *short* (the rules are in the [glossary](#glossary)); ⚠ marks a large gap. \"Ours\" rows are our additions: the default feature maps, coverage and the ACC example."));
    let header = ["source", "claim", "the paper", "ours", "verdict"];
    let claim_row = |c: &Claim| {
        vec![
            cell(c.source.clone(), ""),
            format!("{} ([details](#{}))", c.claim, c.section).into(),
            c.paper.clone().into(),
            gap_cell(c.ours.clone(), c.large_gap),
            verdict_cell(c.verdict),
        ]
    };
    d.push(text_table(
        &header,
        r.claims
            .iter()
            .filter(|c| !c.addition)
            .map(claim_row)
            .collect(),
    ));
    d.push(heading(3, "additions", "Our additions"));
    d.push(text_table(
        &header,
        r.claims
            .iter()
            .filter(|c| c.addition)
            .map(claim_row)
            .collect(),
    ));

    // Contents.
    let contents = [
        ("summary", "Verdict"),
        ("glossary", "Glossary"),
        ("table1", "Table I: regular obstacle, the paper's features"),
        (
            "table1-default",
            &*format!(
                "Table I with {} features (our default)",
                r.regular_default.features
            ),
        ),
        (
            "table2",
            "Table II: irregular obstacle, the paper's features",
        ),
        (
            "table2-default",
            &*format!(
                "Table II with {} features (our default)",
                r.irregular_default.features
            ),
        ),
        ("extra", "Coverage and the other metrics"),
        ("closed-loop", "Closed loop: Figs. 4, 6, 7"),
        (
            "overtaking",
            &*format!(
                "Overtaking: Fig. 8, the paper's features and {} (our default)",
                r.overtaking_default.features
            ),
        ),
        ("acc", "Adaptive cruise control (ours)"),
        ("figures", "Figures"),
        ("timing", "Time per stage"),
        ("settings", "Settings"),
    ]
    .map(|(id, t)| format!("[{t}](#{id})"))
    .to_vec();
    d.push(heading(2, "contents", "Contents"));
    d.push(Block::List(contents));

    d.push(heading(2, "glossary", "Glossary"));
    d.push(text_table(&["term", "meaning"], glossary(r)));

    // Tables I and II.
    for (id, title, study, paper) in [
        (
            "table1",
            "Table I: regular obstacle, horizon 1, the paper's features".to_owned(),
            &r.regular,
            &PAPER_TABLE_I,
        ),
        (
            "table1-default",
            format!(
                "Table I with {} features (our default for a single disk)",
                r.regular_default.features
            ),
            &r.regular_default,
            &PAPER_TABLE_I,
        ),
        (
            "table2",
            "Table II: irregular obstacle, horizon 60, the paper's features".to_owned(),
            &r.irregular,
            &PAPER_TABLE_II,
        ),
        (
            "table2-default",
            format!(
                "Table II with {} features (our default for the pair)",
                r.irregular_default.features
            ),
            &r.irregular_default,
            &PAPER_TABLE_II,
        ),
    ] {
        d.push(heading(2, id, title));
        d.push(comparison_block(study, paper));
        d.push(study_note(study));
        if let Some(g) = gap_note(r, id) {
            d.push(g);
        }
    }

    // Extra metrics.
    d.push(heading(
        2,
        "extra",
        "Coverage and the other metrics (coverage is ours)",
    ));
    d.push(table(
        &[
            "scenario",
            "features",
            "coverage",
            "in-band rate",
            "generalization rate",
            "H >= 0 (gen.)",
            "surfaces",
            "training [s]",
        ],
        [
            (&r.regular, &PAPER_TABLE_I),
            (&r.regular_default, &PAPER_TABLE_I),
            (&r.irregular, &PAPER_TABLE_II),
            (&r.irregular_default, &PAPER_TABLE_II),
        ]
        .iter()
        .map(|(s, p)| {
            let e = &s.evaluation;
            vec![
                cell(s.scenario.clone(), ""),
                s.features.clone().into(),
                measured(&e.coverage).into(),
                gap_cell(
                    measured(&e.in_band_rate),
                    rate_gap(p.test.0, e.in_band_rate.value),
                ),
                gap_cell(
                    measured(&e.generalization_rate),
                    rate_gap(p.generalization.0, e.generalization_rate.value),
                ),
                gap_cell(
                    measured(&e.generalization_h_nonnegative),
                    share_gap(e.generalization_h_nonnegative.value),
                ),
                s.table.len().to_string().into(),
                format!("{:.1}", s.train_seconds).into(),
            ]
        })
        .collect(),
    ));
    d.push(para("The rate counts only admissible states and the learned rows decide which states are admissible, so a conservative surface has a low rate and a low coverage; read the two together (docs/method.md, section 9). \"surfaces\" is the number of iterations run."));

    // Closed loop.
    d.push(heading(2, "closed-loop", "Closed loop: Figs. 4, 6 and 7"));
    let f = &r.fig4;
    d.push(para(format!(
        "Fig. 4 (robot-regular, start (0, 0), destination (40, 35), sensor seed {}): the plain QP ends {} {}; with the control box dropped the run ends {}{} with |u1| up to {:.2} rad/s against the bound {} (Figs. [4a](#fig4a_trajectories), [4b](#fig4b_controls_relaxed)).",
        r.sensor_seeds.first().copied().unwrap_or(0),
        f.plain_outcome,
        match f.plain_infeasible_at {
            Some(t) => format!(
                "at t = {t:.1} s, blocked by {} ({:.2} m from the safe circle of A, {:.2} m from that of the nearest obstacle, {})",
                f.plain_blocking.join(" and "),
                f.plain_clearance_a,
                f.plain_nearest_clearance,
                f.plain_nearest_obstacle
            ),
            None => String::new(),
        },
        f.relaxed_outcome,
        f.relaxed_arrival.map_or(String::new(), |t| format!(" at t = {t:.1} s")),
        f.relaxed_max_u1,
        f.u_max[0]
    )));
    d.push(para(format!(
        "Destinations a-h (robot-regular) and cases 1-2 (robot-irregular), each with sensor seeds {}; the paper's outcome beside ours, ⚠ where ours falls far short of it.",
        seeds_text(&r.sensor_seeds)
    )));
    d.push(table(
        &[
            "scenario",
            "controller",
            "features",
            "runs",
            "infeasible QP",
            "collisions",
            "arrived",
            "stalled",
            "timed out",
            "feasible, clear and arrived",
            "the paper",
            "verdict",
        ],
        summarize(&r.outcomes)
            .iter()
            .map(|c| {
                let claim = loop_claim(c);
                vec![
                    cell(c.scenario.clone(), ""),
                    c.controller.clone().into(),
                    c.features.clone().into(),
                    c.runs.to_string().into(),
                    c.infeasible.to_string().into(),
                    c.collisions.to_string().into(),
                    c.arrived.to_string().into(),
                    c.stalled.to_string().into(),
                    c.timed_out.to_string().into(),
                    gap_cell(
                        format!("{} of {}", c.succeeded, c.runs),
                        claim.is_some_and(|(_, _, g)| g),
                    ),
                    claim
                        .map_or(
                            if c.controller == "plain" {
                                "not shown (Fig. 4a: one plain run, infeasible)".into()
                            } else {
                                "-".into()
                            },
                            |(p, _, _)| {
                                if c.controller == "learned" {
                                    p.to_owned()
                                } else {
                                    format!("(ours; the claim: {p})")
                                }
                            },
                        )
                        .into(),
                    claim.map_or(cell("-", "v-none"), |(_, v, _)| verdict_cell(Some(v))),
                ]
            })
            .collect(),
    ));
    if let Some(g) = gap_note(r, "closed-loop") {
        d.push(g);
    }
    d.push(Block::Details(
        "every run".into(),
        vec![table(
            &OUTCOME_HEADER,
            outcome_rows(&r.outcomes)
                .into_iter()
                .map(|row| row.into_iter().map(Cell::from).collect())
                .collect(),
        )],
    ));

    // Overtaking.
    d.push(heading(2, "overtaking", "Overtaking: Fig. 8 (paper §V-B)"));
    d.push(para(format!(
        "The paper: about {PAPER_OVERTAKING_ITERATIONS} iterations bring the rate below {OVERTAKING_EPS}; without the learned constraint the QP goes infeasible, with it the ego overtakes and every QP is feasible. Ours, training seed {}, the scenario's training settings with two feature maps: the paper's (`{}`: relative position and velocity of the other car, heading; the verdict is judged on these) and the scenario's own, our default (`{}`). Surfaces: {} (docs/method.md, section 8.9).",
        r.seed,
        car_features_formula(&r.overtaking.features),
        car_features_formula(&r.overtaking_default.features),
        combine_text(&r.overtaking.settings),
    )));
    d.push(table(
        &[
            "features",
            &format!("first iteration below {OVERTAKING_EPS}"),
            "iterations run",
            "test (in band)",
            "generalization rate",
            "H >= 0 (gen.)",
            "coverage (ours)",
            "training [s]",
        ],
        [&r.overtaking, &r.overtaking_default]
            .iter()
            .map(|s| {
                let e = &s.evaluation;
                vec![
                    cell(overtaking_features_label(s), ""),
                    first_below(s)
                        .map_or("never".into(), |row| row.iteration.to_string())
                        .into(),
                    s.table.len().to_string().into(),
                    measured(&e.in_band_rate).into(),
                    measured(&e.generalization_rate).into(),
                    measured(&e.generalization_h_nonnegative).into(),
                    measured(&e.coverage).into(),
                    format!("{:.1}", s.train_seconds).into(),
                ]
            })
            .collect(),
    ));
    for (id, study) in [
        ("overtaking-paper", &r.overtaking),
        ("overtaking-default", &r.overtaking_default),
    ] {
        d.push(heading(
            3,
            id,
            format!("Iterations, {}", overtaking_features_label(study)),
        ));
        d.push(iteration_block(study));
    }
    if let Some(g) = gap_note(r, "overtaking") {
        d.push(g);
    }
    d.push(para(format!(
        "The runs: the plain CBF-QP, the learned constraint with the paper's features (`learned`) and with {} (`{}`); figures in [Fig. 8](#figures-fig8).",
        features_phrase(&r.overtaking_default.features),
        format_args!("learned ({})", r.overtaking_default.features)
    )));
    d.push(table(
        &[
            "controller",
            "features",
            "every QP feasible",
            "first infeasible QP [s]",
            "QPs",
            "min clearance [m]",
            "min edge margin [m]",
            "passed",
            "final v [m/s]",
            "final y [m]",
            "min v [m/s]",
            "relaxed steps",
            "relaxed on conflict",
            "overtook",
        ],
        r.overtaking_reports
            .iter()
            .map(|o| {
                let p = &o.report;
                vec![
                    cell(o.controller.clone(), ""),
                    o.features.clone().into(),
                    yes_no(p.all_feasible).into(),
                    p.infeasible_at
                        .map_or("-".into(), |t| format!("{t:.1}"))
                        .into(),
                    p.steps.to_string().into(),
                    format!("{:.3}", p.min_clearance).into(),
                    format!("{:.3}", p.min_edge_margin).into(),
                    yes_no(p.passed).into(),
                    format!("{:.2}", p.final_speed).into(),
                    format!("{:.2}", p.final_y).into(),
                    format!("{:.2}", p.min_speed).into(),
                    p.relaxed_steps.to_string().into(),
                    p.conflict_steps.to_string().into(),
                    cell(
                        yes_no(o.overtook),
                        if o.overtook {
                            "v-reproduced"
                        } else {
                            "v-short"
                        },
                    ),
                ]
            })
            .collect(),
    ));

    // ACC.
    let a = &r.acc;
    d.push(heading(
        2,
        "acc",
        "Adaptive cruise control (ours, not in the paper)",
    ));
    d.push(para(format!(
        "Ames et al.'s cruise control (CDC 2014) as a user's own system on the public API (`src/systems/acc/`, `scenarios/acc.toml`, `examples/acc.rs`): a follower behind a lead car at constant speed, the headway barrier b = z − T v >= 0, braking bounded by cd m g. Trained as `examples/acc.rs` does, training seed {}. Plain CBF-CLF-QP: {}. With the learned constraint: {}. {}",
        r.seed,
        match a.plain_infeasible_at {
            Some(t) => format!(
                "QP infeasible at t = {t:.1} s, at v = {:.2} m/s, z = {:.2} m (blocked by {})",
                a.plain_state[0],
                a.plain_state[1],
                a.plain_blocking.join(" and ")
            ),
            None => format!("every QP feasible ({})", a.plain_outcome),
        },
        acc_learned_text(a),
        acc_sets_text(a)
    )));
    d.push(iteration_block(&a.study));
    d.push(Block::Figures("acc"));

    // Figures.
    d.push(heading(2, "figures", "Figures"));
    d.push(para("Every figure is also a file (`<name>.svg`) next to this page; figures of closed-loop runs show the first sensor seed."));
    for (group, title) in [
        ("fig4", "Fig. 4: the plain QP and relaxed bounds"),
        ("fig5", "Fig. 5: training samples and the learned H = 0"),
        ("fig6", "Fig. 6: destinations a-h"),
        ("fig7", "Fig. 7: the irregular obstacle"),
        ("fig8", "Fig. 8: overtaking"),
    ] {
        d.push(heading(3, &format!("figures-{group}"), title));
        d.push(Block::Figures(group));
    }

    // Timing.
    d.push(heading(2, "timing", "Time per stage"));
    let total: f64 = r.stages.iter().map(|s| s.seconds).sum();
    let mut rows: Vec<Vec<Cell>> = r
        .stages
        .iter()
        .enumerate()
        .map(|(k, s)| {
            vec![
                cell(format!("[{}/{}] {}", k + 1, r.stages.len(), s.stage), ""),
                format!("{:.1}", s.seconds).into(),
                format!("{:.0} %", 100.0 * s.seconds / total.max(1e-9)).into(),
            ]
        })
        .collect();
    rows.push(vec![
        cell("total (wall, with the page itself)", ""),
        format!("{:.1}", r.seconds).into(),
        String::new().into(),
    ]);
    d.push(table(&["stage", "seconds", "share"], rows));

    // Settings.
    d.push(heading(2, "settings", "Settings"));
    d.push(Block::List(vec![
        format!("training seed {}; sensor seeds {}; mode {mode}", r.seed, seeds_text(&r.sensor_seeds)),
        "scenarios `robot-regular`, `robot-irregular`, `overtaking` and `acc` as shipped (the defaults of docs/method.md)".into(),
        format!(
            "default features (`RobotFeatures::default_for`): {} for a single disk, {} for the irregular pair; overtaking: the scenario's `training.features` ({}), and the paper's ({}, `training.feature_scale` = [], the scenario's other training settings)",
            r.regular_default.features, r.irregular_default.features, r.overtaking_default.features, r.overtaking.features
        ),
        "the robot-irregular `detour` rows add the detour tie-break of the heading CLF at clearance v_max / u1_max (off in the shipped scenario)".into(),
        "Fig. 5 slice: heading θ = 0 (toward +x), speed = the fastest training speed".into(),
        "files: `table1*.csv`, `table2*.csv`, `closed_loop.csv`, `summary.csv`, `results.json`, `model_*.json`, one SVG per figure, `report.md`".into(),
    ]));
    d
}

/// `relative (the paper's)` or `polar (our default)` for an overtaking study.
fn overtaking_features_label(study: &Study) -> String {
    if study.features == PAPER_FEATURES {
        format!("{} (the paper's)", study.features)
    } else {
        format!("{} (our default)", study.features)
    }
}

/// The car features by key as the model files name them: `z = (x - xo, ...)`.
fn car_features_formula(key: &str) -> String {
    CarFeatures::from_key(key).map_or_else(
        || key.to_owned(),
        |f| format!("z = ({})", f.names().join(", ")),
    )
}

/// How the surfaces of a study combine, in words.
fn combine_text(settings: &LearnSettings) -> &'static str {
    match settings.combine {
        Combine::Join => "joined (every surface kept, one learned row each)",
        Combine::Replace => "replaced (each new surface alone, the paper's wording)",
    }
}

fn yes_no(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}

/// A study's iteration table, ours only (no paper table to stand beside).
fn iteration_block(study: &Study) -> Block {
    let mut rows: Vec<Vec<Cell>> = study
        .table
        .iter()
        .map(|o| {
            vec![
                cell(o.iteration.to_string(), ""),
                fmt_rate(o.infeasibility_rate).into(),
                format!("{} of {}", thousands(o.infeasible), thousands(o.admissible)).into(),
                fmt_opt(o.accuracy).into(),
                o.train.to_string().into(),
                format!("{} ({})", o.accuracy_samples, o.sampled).into(),
            ]
        })
        .collect();
    let e = &study.evaluation;
    let row = |label: &str, m: &Measured, accuracy: String| -> Vec<Cell> {
        vec![
            cell(label, ""),
            fmt_rate(m.value).into(),
            counts(m).into(),
            accuracy.into(),
            String::new().into(),
            String::new().into(),
        ]
    };
    rows.push(row("test (in band)", &e.in_band_rate, String::new()));
    rows.push(row(
        "generalization",
        &e.generalization_rate,
        format!(
            "{} (H >= 0)",
            fmt_rate(e.generalization_h_nonnegative.value)
        ),
    ));
    rows.push(row("coverage (ours)", &e.coverage, String::new()));
    table(
        &[
            "iter.",
            "rate",
            "infeasible of admissible",
            "accuracy",
            "train",
            "test",
        ],
        rows,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_near_zero_or_one_keep_two_significant_digits() {
        assert_eq!(fmt_rate(0.0), "0.0000");
        assert_eq!(fmt_rate(1.0), "1.0000");
        assert_eq!(fmt_rate(0.0043), "0.0043");
        assert_eq!(fmt_rate(19.0 / 19_661.0), "0.00097");
        assert_eq!(fmt_rate(2.0 / 143_684.0), "0.000014");
        assert_eq!(fmt_rate(1.0 - 4e-5), "0.999960");
    }

    fn run(min_clearance: f64) -> Outcome {
        Outcome {
            scenario: "s".into(),
            controller: "learned".into(),
            features: "relative".into(),
            case: "a".into(),
            seed: 0,
            outcome: "arrived".into(),
            infeasible_at: None,
            stalled_at: None,
            min_clearance,
            arrival_time: Some(10.0),
            final_distance: 0.5,
        }
    }

    /// A run sliding along a barrier (clearance within the tolerance) is
    /// clear, as the Monte-Carlo study counts it; beyond it, a collision.
    #[test]
    fn collisions_count_beyond_the_tolerance() {
        let c = &summarize(&[
            run(-0.5 * COLLISION_TOLERANCE),
            run(-2.0 * COLLISION_TOLERANCE),
        ])[0];
        assert_eq!((c.runs, c.collisions, c.succeeded), (2, 1, 1));
    }
}
