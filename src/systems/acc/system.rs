//! Adaptive cruise control's row of the registry: [`SystemScenario`] for
//! [`AccScenario`], written against the public API only, as a user's own
//! system registers (`examples/acc.rs` compiles it outside the crate).

use feasible::core::plant::Learned;
use feasible::core::simulate::Trajectory;
use feasible::learn::feedback::{LearnSettings, Progress, train};
use feasible::learn::metrics::{Evaluation, evaluate_with};
use feasible::learn::model::{ModelError, ModelFile, ModelMeta, model_file, read_text};
use feasible::learn::problem::Region;
use feasible::scenario::{
    AppError, FirstQp, LearnedRows, Model, RunRecord, SimOptions, SystemScenario, TrainedModel,
    features_of, first_qps_of, label_values, no_run_options, rows_of, sample_values, typed_model,
    viability_values,
};
use feasible::scenario::{Implied, SystemEntry};
use feasible::systems::{model_file_features, model_text_system};

use super::{ACC_FEATURES, AccScenario};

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

/// The registry row of adaptive cruise control.
pub static ENTRY: SystemEntry = SystemEntry {
    key: "acc",
    implied: Implied::Never,
    parse: |text, name| Ok(Box::new(AccScenario::from_toml(text, name)?)),
    // The expression ACC (`scenarios/acc_expr.toml`) may name its features
    // alike: the type's headway tells the built-in's models.
    owns_model: |model| {
        model_file_features(model) == ACC_FEATURES && model.pointer("/type/headway").is_some()
    },
    load_model,
    model_what: "an adaptive-cruise-control model",
    model_kind: "an ACC model",
    model_tag: "acc",
    model_features_hint: || format!("acc: {ACC_FEATURES:?}"),
    feature_key: |_| None,
    features_hint: || None,
    bench: None,
    paper: Some(super::paper::EXPERIMENTS),
};

/// Loads an ACC model, with a plain message when the file is another system's.
fn load_model(path: &str, needed: &str) -> Result<Model, AppError> {
    let text = read_text(path)?;
    match model_text_system(&text) {
        Some(entry) if entry.key == ENTRY.key => {
            Ok(Model::new(&ENTRY, AccModel::from_json(&text, path)?))
        }
        other => Err(ModelError::WrongKind {
            path: path.to_owned(),
            what: other.map_or("not an ACC model", |e| e.model_what).into(),
            needed: needed.to_owned(),
        }
        .into()),
    }
}

/// The ACC closed loop from the scenario's start, and its summary line.
pub fn acc_run(
    s: &AccScenario,
    model: Option<&Model>,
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

impl AccScenario {
    /// What a model file trained on this scenario from `seed` says of itself.
    pub fn model_meta(&self, seed: u64) -> ModelMeta<AccType> {
        ModelMeta {
            scenario: self.name.clone(),
            obstacle_type: AccType {
                name: "lead car".into(),
                headway: self.headway,
                lead_speed: self.lead_speed,
            },
            reference: None,
            features: ACC_FEATURES.map(String::from).to_vec(),
            horizon: self.horizon,
            seed,
            p_h: self.learned_gain(),
        }
    }

    /// `model` checked to be an ACC model.
    fn acc_model<'a>(&self, model: &'a Model) -> Result<&'a Model, AppError> {
        typed_model::<AccType>(model, &self.needed()).map(|_| model)
    }

    /// The trajectory `traj` with its summary line as a record.
    pub fn record_of(&self, traj: &Trajectory<2, 1>, summary: String) -> RunRecord {
        let plant = self.plant();
        let csv =
            feasible::core::simulate::trajectory_csv(&plant.system, traj, &[], &|_| Vec::new());
        RunRecord::of(&plant.system, traj, summary, csv)
    }
}

impl SystemScenario for AccScenario {
    feasible::scenario_basics!(ENTRY);
    fn sample_names(&self) -> Result<Vec<String>, AppError> {
        use feasible::learn::problem::LearningProblem;
        Ok(self.learning()?.sample_names())
    }
    fn horizon(&self) -> Result<usize, AppError> {
        Ok(self.horizon)
    }
    fn needed(&self) -> String {
        format!("scenario `{}` needs an ACC model", self.name)
    }
    fn label(
        &self,
        values: &[f64],
        horizon: Option<usize>,
        model: Option<&Model>,
    ) -> Result<Vec<i8>, AppError> {
        feasible::scenario::check_horizon(horizon)?;
        let model = model.map(|m| self.acc_model(m)).transpose()?;
        let h = model.map(Model::hypersurfaces).unwrap_or_default();
        label_values(&self.learning()?, values, &h, horizon)
    }
    fn viability(&self, values: &[f64], horizon: Option<usize>) -> Result<Vec<i8>, AppError> {
        feasible::scenario::check_horizon(horizon)?;
        let search = self.learn_settings()?.viability;
        viability_values(&self.learning()?, values, horizon, &search)
    }
    fn learn_settings(&self) -> Result<LearnSettings, AppError> {
        Ok(self.learning.clone().unwrap_or_default())
    }
    fn train(
        &self,
        features: Option<&str>,
        seed: u64,
        settings: Option<LearnSettings>,
        progress: Progress<'_>,
    ) -> Result<TrainedModel, AppError> {
        let learn = match settings {
            Some(l) => l,
            None => self.learn_settings()?,
        };
        if features.is_some() {
            return Err(AppError::Input(format!(
                "--features applies to robot and overtaking scenarios; `{}` has one feature map",
                self.name
            )));
        }
        let problem = self.learning()?;
        let trained = train(&problem, &learn, seed, progress)?;
        let meta = self.model_meta(seed);
        Ok(TrainedModel {
            features: "acc".into(),
            model: Model::new(&ENTRY, model_file(meta, &learn, &trained)),
            samples: None,
        })
    }
    fn evaluate(&self, model: &Model, samples: usize, seed: u64) -> Result<Evaluation, AppError> {
        feasible::scenario::check_samples(samples)?;
        let settings = model.settings().clone();
        let model = self.acc_model(model)?;
        Ok(evaluate_with(
            &self.learning()?,
            &model.hypersurfaces(),
            samples,
            samples,
            &settings,
            seed,
        )?)
    }
    fn simulate(&self, model: Option<&Model>, opts: &SimOptions) -> Result<RunRecord, AppError> {
        let model = model.map(|m| self.acc_model(m)).transpose()?;
        no_run_options(self, opts)?;
        let mut s = self.clone();
        s.closed_loop.controller = s.closed_loop.kind(opts);
        let (traj, summary) = acc_run(&s, model)?;
        Ok(self.record_of(&traj, summary))
    }
    fn run_figure(&self, run: &RunRecord, learned: bool) -> Result<Option<String>, AppError> {
        super::figures::acc_run_svg(self, run, learned)
            .map(Some)
            .map_err(|e| AppError::Run(e.into()))
    }
    fn sample(&self, n: usize, region: Region, seed: u64) -> Result<Vec<f64>, AppError> {
        Ok(sample_values(&self.learning()?, n, region, seed))
    }
    fn first_qps(
        &self,
        values: &[f64],
        keep: Option<&mut Vec<FirstQp>>,
    ) -> Result<usize, AppError> {
        first_qps_of(&self.learning()?, values, keep)
    }
    fn model_features(&self, model: &Model, values: &[f64]) -> Result<Vec<f64>, AppError> {
        self.acc_model(model)?;
        Ok(features_of(&self.learning()?, values))
    }
    fn learned_rows(&self, model: &Model, values: &[f64]) -> Result<LearnedRows, AppError> {
        let model = self.acc_model(model)?;
        rows_of(&self.learning()?, values, &model.hypersurfaces())
    }
}
