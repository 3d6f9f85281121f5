//! One entry point for the built-in systems, used by the command line and the
//! Python package: load a scenario of any system by name or path, label
//! states, train and evaluate a learned constraint, simulate the closed loop.
//!
//! Each operation dispatches to the system's own module and to the generic
//! core ([`crate::learn::train`], [`crate::learn::problem::label_all`],
//! [`crate::core::simulate::simulate`]); nothing here is specific to a method
//! step. Bad input (a sample of the wrong length, NaN, a model of another
//! system) is an [`AppError`] naming what is wrong.

use std::path::Path;

use thiserror::Error;

use crate::core::controller::ControlError;
use crate::core::learned::Hypersurface;
use crate::core::plant::Learned;
use crate::core::simulate::{Outcome, SimError, Trajectory};
use crate::core::system::ControlAffine;
use crate::learn::feedback::{IterationRow, LearnError, LearnSettings, Progress, train};
use crate::learn::metrics::{Evaluation, evaluate_with};
use crate::learn::model::{ModelError, ModelFile, ModelMeta, model_file, read_text};
use crate::learn::problem::{LearningProblem, label_all_uncached};
use crate::systems::acc::{ACC_FEATURES, AccScenario};
use crate::systems::car::run::{CarRunError, overtaking_csv};
use crate::systems::car::{
    CarFeatures, CarLearning, CarModel, DrivingScenario, car_model_file, load_car_model,
    simulate_overtaking,
};
use crate::systems::unicycle::model::{
    RobotModel, constraint_for, load_model as load_robot_model, model_features, robot_model_file,
    training_setup,
};
use crate::systems::unicycle::{
    RobotFeatures, RobotLearning, RobotRun, RunSpec as RobotRunSpec, Scenario,
};
use crate::systems::{
    ScenarioError, SystemKind, model_file_features, model_system, scenario_source, system_of,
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
    /// The overtaking run with its files.
    #[error(transparent)]
    CarRun(#[from] CarRunError),
    /// An argument is out of range.
    #[error("{0}")]
    Input(String),
}

/// The obstacle type of an ACC model: the lead car's headway barrier.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccType {
    /// Name.
    pub name: String,
    /// Time headway `T` of `b = z - T v`.
    pub headway: f64,
    /// Lead speed `v0`.
    pub lead_speed: f64,
}

/// An ACC model file.
pub type AccModel = ModelFile<AccType>;

/// A scenario of any built-in system.
#[derive(Clone, Debug)]
pub enum AnyScenario {
    /// A robot scenario.
    Robot(Box<Scenario>),
    /// An overtaking scenario.
    Car(Box<DrivingScenario>),
    /// An adaptive-cruise-control scenario.
    Acc(Box<AccScenario>),
}

/// A model file of any built-in system.
#[derive(Clone, Debug)]
pub enum AnyModel {
    /// A robot model.
    Robot(RobotModel),
    /// An overtaking model.
    Car(CarModel),
    /// An ACC model.
    Acc(AccModel),
}

macro_rules! each_model {
    ($m:expr, $x:ident => $body:expr) => {
        match $m {
            AnyModel::Robot($x) => $body,
            AnyModel::Car($x) => $body,
            AnyModel::Acc($x) => $body,
        }
    };
}

impl AnyModel {
    /// Loads a model file of any system, told apart by its `features`.
    pub fn load(path: &str) -> Result<Self, AppError> {
        let text = read_text(path)?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| ModelError::Parse {
                path: path.to_owned(),
                message: e.to_string(),
            })?;
        let features = model_file_features(&value);
        Ok(match model_system(&features) {
            Some((SystemKind::Unicycle, _)) => {
                Self::Robot(load_robot_model(path, "a robot model")?)
            }
            Some((SystemKind::Car, _)) => Self::Car(load_car_model(path, "an overtaking model")?),
            Some((SystemKind::Acc, _)) => Self::Acc(AccModel::from_json(&text, path)?),
            None => {
                return Err(ModelError::Invalid {
                    path: path.to_owned(),
                    field: "features".into(),
                    message: format!(
                        "{features:?} are the features of no system's model (robot: one of {:?}; overtaking: one of {:?}; acc: {:?})",
                        RobotFeatures::ALL.map(|f| f.names()),
                        CarFeatures::ALL.map(|f| f.names()),
                        ACC_FEATURES
                    ),
                }
                .into());
            }
        })
    }

    /// The file as pretty JSON.
    pub fn to_json(&self) -> Result<String, ModelError> {
        each_model!(self, m => m.to_json())
    }
    /// Writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), AppError> {
        let json = self.to_json()?;
        crate::io::write_atomic(path, json.as_bytes()).map_err(|e| AppError::Input(e.to_string()))
    }
    /// The training table.
    pub fn table(&self) -> &[IterationRow] {
        each_model!(self, m => &m.table)
    }
    /// The final evaluation.
    pub fn evaluation(&self) -> &Evaluation {
        each_model!(self, m => &m.evaluation)
    }
    /// Feature names.
    pub fn features(&self) -> &[String] {
        each_model!(self, m => &m.features)
    }
    /// The hypersurfaces whose rows the QP uses.
    pub fn hypersurfaces(&self) -> Vec<Hypersurface> {
        each_model!(self, m => m.hypersurfaces())
    }
    /// The learning settings it was trained with.
    pub fn settings(&self) -> &LearnSettings {
        each_model!(self, m => &m.settings)
    }
    /// What kind of model it is, for messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Robot(_) => "a robot model",
            Self::Car(_) => "an overtaking model",
            Self::Acc(_) => "an ACC model",
        }
    }
    /// Label horizon it was trained at.
    pub fn horizon(&self) -> usize {
        each_model!(self, m => m.horizon)
    }
}

/// One iteration's first batch of robot samples with their labels.
pub type LabelledBatch = Vec<([f64; 4], i8)>;

/// What `train` produced.
pub struct TrainedModel {
    /// The model file.
    pub model: AnyModel,
    /// The first batch of each iteration (robot scenarios, for the Fig. 5 scatter).
    pub robot_samples: Option<Vec<LabelledBatch>>,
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
    fn of<Sys: ControlAffine<N, M>, const N: usize, const M: usize>(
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

/// Options of [`AnyScenario::simulate`].
#[derive(Clone, Debug, Default)]
pub struct SimOptions {
    /// Destination (robot; default: the scenario's).
    pub destination: Option<[f64; 2]>,
    /// Sensor seed (robot).
    pub seed: u64,
    /// Drop the control box (robot).
    pub relax_bounds: bool,
}

/// Parses `values` (row-major, one sample per row) into samples of `problem`
/// and labels them with `surfaces`.
fn label_values<L, const N: usize, const M: usize>(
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

impl AnyScenario {
    /// Loads a built-in scenario by name or a TOML file by path.
    pub fn load(name_or_path: &str) -> Result<Self, AppError> {
        let (text, name, kind) = scenario_source(name_or_path)?;
        Self::parse(&text, &name, kind)
    }

    /// Parses scenario TOML of any system (`source_name` names it in errors).
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, AppError> {
        Self::parse(text, source_name, system_of(text, source_name)?)
    }

    fn parse(text: &str, name: &str, kind: SystemKind) -> Result<Self, AppError> {
        Ok(match kind {
            SystemKind::Unicycle => Self::Robot(Box::new(Scenario::from_toml(text, name)?)),
            SystemKind::Car => Self::Car(Box::new(DrivingScenario::from_toml(text, name)?)),
            SystemKind::Acc => Self::Acc(Box::new(AccScenario::from_toml(text, name)?)),
        })
    }

    /// The scenario's name.
    pub fn name(&self) -> &str {
        match self {
            Self::Robot(s) => &s.name,
            Self::Car(s) => &s.name,
            Self::Acc(s) => &s.name,
        }
    }

    /// Its system.
    pub fn system(&self) -> SystemKind {
        match self {
            Self::Robot(_) => SystemKind::Unicycle,
            Self::Car(_) => SystemKind::Car,
            Self::Acc(_) => SystemKind::Acc,
        }
    }

    /// What the scenario allows but probably does not mean (printed as warnings).
    pub fn warnings(&self) -> Vec<String> {
        match self {
            Self::Robot(s) => s.warnings(),
            _ => Vec::new(),
        }
    }

    /// Names of the coordinates of a labelled state.
    pub fn sample_names(&self) -> Result<Vec<String>, AppError> {
        Ok(match self {
            Self::Robot(s) => RobotLearning::from_scenario(s, None)?.sample_names(),
            Self::Car(s) => CarLearning::new(s).sample_names(),
            Self::Acc(s) => s.learning()?.sample_names(),
        })
    }

    /// What the scenario's model must be, for messages.
    fn needed(&self) -> String {
        match self {
            Self::Robot(s) => format!(
                "scenario `{}` needs a robot model for type `{}`",
                s.name,
                s.training.as_ref().map_or("?", |t| t.type_name.as_str())
            ),
            Self::Car(s) => format!(
                "scenario `{}` needs an overtaking model (car features)",
                s.name
            ),
            Self::Acc(s) => format!("scenario `{}` needs an ACC model", s.name),
        }
    }

    /// Loads a model file for this scenario, with a plain message when it is another system's.
    pub fn load_model(&self, path: &str) -> Result<AnyModel, AppError> {
        let needed = self.needed();
        Ok(match self {
            Self::Robot(_) => AnyModel::Robot(load_robot_model(path, &needed)?),
            Self::Car(_) => AnyModel::Car(load_car_model(path, &needed)?),
            Self::Acc(_) => {
                let text = read_text(path)?;
                let kind = serde_json::from_str::<serde_json::Value>(&text)
                    .ok()
                    .and_then(|v| model_system(&model_file_features(&v)));
                match kind {
                    Some((SystemKind::Acc, _)) => AnyModel::Acc(AccModel::from_json(&text, path)?),
                    other => {
                        return Err(ModelError::WrongKind {
                            path: path.to_owned(),
                            what: other.map_or("not an ACC model", |(_, what)| what).into(),
                            needed,
                        }
                        .into());
                    }
                }
            }
        })
    }

    fn model_mismatch(&self, model: &AnyModel) -> AppError {
        AppError::Input(format!("the model is {}; {}", model.kind(), self.needed()))
    }

    /// The robot problem with the model's features, and the model's surfaces
    /// matched to the scenario's type.
    fn robot_problem(
        s: &Scenario,
        model: Option<&RobotModel>,
        horizon: Option<usize>,
    ) -> Result<(RobotLearning, Vec<Hypersurface>), AppError> {
        let mut setting = RobotLearning::from_scenario(s, horizon)?;
        let mut surfaces = Vec::new();
        if let Some(m) = model {
            surfaces = constraint_for(m, s)?.surfaces;
            setting = setting.with_features(model_features(m));
        }
        Ok((setting, surfaces))
    }

    /// Labels `values` (row-major, [`Self::sample_names`] per row) at `horizon`
    /// (default: the scenario's) with the learned rows of `model` in the QP:
    /// `1` feasible for the horizon, `-1` infeasible within it, `0` not admissible.
    pub fn label(
        &self,
        values: &[f64],
        horizon: Option<usize>,
        model: Option<&AnyModel>,
    ) -> Result<Vec<i8>, AppError> {
        if horizon == Some(0) {
            return Err(AppError::Input("horizon must be at least 1".into()));
        }
        match (self, model) {
            (Self::Robot(s), None) => {
                let (p, h) = Self::robot_problem(s, None, horizon)?;
                label_values(&p, values, &h, None)
            }
            (Self::Robot(s), Some(AnyModel::Robot(m))) => {
                let (p, h) = Self::robot_problem(s, Some(m), horizon)?;
                label_values(&p, values, &h, None)
            }
            (Self::Car(s), m @ (None | Some(AnyModel::Car(_)))) => {
                let h = m.map(AnyModel::hypersurfaces).unwrap_or_default();
                label_values(
                    &CarLearning::new(&car_with_model(s, m)),
                    values,
                    &h,
                    horizon,
                )
            }
            (Self::Acc(s), m @ (None | Some(AnyModel::Acc(_)))) => {
                let h = m.map(AnyModel::hypersurfaces).unwrap_or_default();
                label_values(&s.learning()?, values, &h, horizon)
            }
            (_, Some(m)) => Err(self.model_mismatch(m)),
        }
    }

    /// The learning settings `train` uses.
    pub fn learn_settings(&self) -> Result<LearnSettings, AppError> {
        Ok(match self {
            Self::Robot(s) => training_setup(s)?.1,
            Self::Car(s) => s.training.learn_settings(),
            Self::Acc(s) => s.learning.clone().unwrap_or_default(),
        })
    }

    /// Feedback training from `seed`; `features` picks the feature map of a
    /// robot or overtaking scenario by its key (`paper`, `polar`, `oriented`, ...;
    /// default: the scenario's, else the type's best measured map).
    pub fn train(
        &self,
        features: Option<&str>,
        seed: u64,
        settings: Option<LearnSettings>,
        progress: Progress<'_>,
    ) -> Result<TrainedModel, AppError> {
        let settings_given = settings.is_some();
        let learn = match settings {
            Some(l) => l,
            None => self.learn_settings()?,
        };
        if features.is_some() && matches!(self, Self::Acc(_)) {
            return Err(AppError::Input(format!(
                "--features applies to robot and overtaking scenarios; `{}` has one feature map",
                self.name()
            )));
        }
        Ok(match self {
            Self::Robot(s) => {
                let (mut setting, _) = training_setup(s)?;
                if let Some(key) = features {
                    let f = RobotFeatures::from_key(key).ok_or_else(|| {
                        AppError::Input(format!(
                            "unknown features `{key}` for `{}`: expected `paper` (or `relative`), {}",
                            s.name,
                            RobotFeatures::ALL[1..].iter().map(|f| format!("`{}`", f.key())).collect::<Vec<_>>().join(", ")
                        ))
                    })?;
                    if f == RobotFeatures::Polar && setting.disks().len() != 1 {
                        return Err(AppError::Input(format!(
                            "features `polar` need a single-disk type (rotation-invariant); `{}` has {} disks",
                            s.name,
                            setting.disks().len()
                        )));
                    }
                    setting = setting.with_features(f);
                }
                let trained = train(&setting, &learn, seed, progress)?;
                TrainedModel {
                    features: setting.features.key().to_owned(),
                    model: AnyModel::Robot(robot_model_file(s, &setting, &learn, &trained, seed)),
                    robot_samples: Some(trained.samples),
                }
            }
            Self::Car(s) => {
                let mut s = s.clone();
                if let Some(key) = features {
                    s.training.features = CarFeatures::from_key(key).ok_or_else(|| {
                        AppError::Input(format!(
                            "unknown features `{key}` for `{}`: expected one of {}",
                            s.name,
                            CarFeatures::ALL.map(|f| f.key()).join(", ")
                        ))
                    })?;
                    // Unit divisors are the raw features whatever their number.
                    if s.training.feature_scale.iter().all(|v| *v == 1.0) {
                        s.training.feature_scale.clear();
                    }
                    s.validate()?;
                }
                let s = &s;
                let learn = match settings_given {
                    true => learn,
                    false => s.training.learn_settings(),
                };
                let trained = train(&CarLearning::new(s), &learn, seed, progress)?;
                if trained.active.is_empty() {
                    return Err(AppError::Input(format!(
                        "{}: no infeasible states found; expected a band in which the plain QP is sometimes infeasible",
                        s.name
                    )));
                }
                TrainedModel {
                    features: s.training.features.key().into(),
                    model: AnyModel::Car(car_model_file(s, &learn, &trained, seed)),
                    robot_samples: None,
                }
            }
            Self::Acc(s) => {
                let problem = s.learning()?;
                let trained = train(&problem, &learn, seed, progress)?;
                let meta = ModelMeta {
                    scenario: s.name.clone(),
                    obstacle_type: AccType {
                        name: "lead car".into(),
                        headway: s.headway,
                        lead_speed: s.lead_speed,
                    },
                    reference: None,
                    features: ACC_FEATURES.map(String::from).to_vec(),
                    horizon: s.horizon,
                    seed,
                    p_h: 1.0,
                };
                TrainedModel {
                    features: "acc".into(),
                    model: AnyModel::Acc(model_file(meta, &learn, &trained)),
                    robot_samples: None,
                }
            }
        })
    }

    /// In-band rate, generalization and coverage of `model` on `samples`
    /// states per band from `seed` (robot: admissible in-band states).
    pub fn evaluate(
        &self,
        model: &AnyModel,
        samples: usize,
        seed: u64,
    ) -> Result<Evaluation, AppError> {
        if samples == 0 {
            return Err(AppError::Input("samples must be at least 1".into()));
        }
        let until = model.settings().test_until_admissible;
        Ok(match (self, model) {
            (Self::Robot(s), AnyModel::Robot(m)) => {
                let (p, h) = Self::robot_problem(s, Some(m), None)?;
                evaluate_with(&p, &h, samples, samples, until, seed)?
            }
            (Self::Car(s), AnyModel::Car(m)) => evaluate_with(
                &CarLearning::new(&car_with_model(s, Some(model))),
                &m.hypersurfaces(),
                samples,
                samples,
                until,
                seed,
            )?,
            (Self::Acc(s), AnyModel::Acc(m)) => evaluate_with(
                &s.learning()?,
                &m.hypersurfaces(),
                samples,
                samples,
                until,
                seed,
            )?,
            (_, m) => return Err(self.model_mismatch(m)),
        })
    }

    /// One closed-loop run with the learned rows of `model`, if any.
    pub fn simulate(
        &self,
        model: Option<&AnyModel>,
        opts: &SimOptions,
    ) -> Result<RunRecord, AppError> {
        if let Some(m) = model
            && !matches!(
                (self, m),
                (Self::Robot(_), AnyModel::Robot(_))
                    | (Self::Car(_), AnyModel::Car(_))
                    | (Self::Acc(_), AnyModel::Acc(_))
            )
        {
            return Err(self.model_mismatch(m));
        }
        match self {
            Self::Robot(s) => {
                let run = self.robot_run(s, model, opts)?;
                Ok(RunRecord::of(
                    &crate::systems::unicycle::Unicycle,
                    &run.trajectory,
                    run.summary(),
                    crate::systems::unicycle::trajectory_csv(&run),
                ))
            }
            Self::Car(s) => {
                let surfaces = model.map(AnyModel::hypersurfaces);
                let s = &car_with_model(s, model);
                let (traj, report) = simulate_overtaking(s, surfaces.as_deref())?;
                Ok(RunRecord::of(
                    &crate::systems::unicycle::Unicycle,
                    &traj,
                    report.summary(),
                    overtaking_csv(s, &traj),
                ))
            }
            Self::Acc(s) => {
                let (traj, summary) = acc_run(s, model)?;
                let plant = s.plant();
                let csv = crate::core::simulate::trajectory_csv(&plant.system, &traj, &[], &|_| {
                    Vec::new()
                });
                Ok(RunRecord::of(&plant.system, &traj, summary, csv))
            }
        }
    }

    /// The robot run of `opts` (the scenario's start and destination unless given).
    pub fn robot_run(
        &self,
        s: &Scenario,
        model: Option<&AnyModel>,
        opts: &SimOptions,
    ) -> Result<RobotRun, AppError> {
        let constraints = match model {
            Some(AnyModel::Robot(m)) => vec![constraint_for(m, s)?],
            _ => Vec::new(),
        };
        let moved;
        let s = match opts.destination {
            Some(d) => {
                moved = s.with_destination(d)?;
                &moved
            }
            None => s,
        };
        let spec = RobotRunSpec {
            start: s.start,
            destination: s.destination,
            seed: opts.seed,
            relax_bounds: opts.relax_bounds,
        };
        Ok(crate::systems::unicycle::simulate(s, &constraints, &spec)?)
    }
}

/// The overtaking scenario with the features of `model` (a car model), so
/// that its rows are read as they were trained.
pub fn car_with_model(s: &DrivingScenario, model: Option<&AnyModel>) -> DrivingScenario {
    let mut s = s.clone();
    if let Some(AnyModel::Car(m)) = model
        && let Some(f) = CarFeatures::from_names(&m.features)
    {
        s.training.features = f;
    }
    s
}

/// The ACC closed loop from the scenario's start, and its summary line.
pub fn acc_run(
    s: &AccScenario,
    model: Option<&AnyModel>,
) -> Result<(Trajectory<2, 1>, String), AppError> {
    let problem = s.learning()?;
    let learned = model.map(|m| Learned {
        features: problem.features,
        surfaces: m.hypersurfaces(),
    });
    let traj = s.run(&problem, learned.as_ref())?;
    let end = traj.steps.last().map(|st| (st.t, st.state));
    let min_gap = traj
        .steps
        .iter()
        .map(|st| st.state[1])
        .fold(f64::INFINITY, f64::min);
    let summary = match (traj.infeasible_at, end) {
        (Some(t), Some((_, x))) => format!(
            "{}: QP infeasible at t = {t:.1} s at v = {:.3} m/s, z = {:.3} m (b = z - T v = {:.3} m; blocked by {}); min b {:.3} m",
            traj.outcome().name(),
            x[0],
            x[1],
            x[1] - s.headway * x[0],
            traj.blocking
                .iter()
                .map(|r| r.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            traj.min_clearance
        ),
        (None, Some((t, x))) => format!(
            "{}: all QPs feasible to t = {t:.1} s{}; min b = z - T v {:.3} m, min gap {min_gap:.3} m; final v = {:.3} m/s, z = {:.3} m",
            traj.outcome().name(),
            traj.relaxed_note(),
            traj.min_clearance,
            x[0],
            x[1]
        ),
        _ => "empty run".into(),
    };
    Ok((traj, summary))
}
