//! The overtaking car's row of the registry: [`SystemScenario`] for
//! [`DrivingScenario`] (label, train, evaluate, simulate with its figures).

use std::path::Path;

use crate::learn::feedback::{LearnSettings, Progress, train};
use crate::learn::metrics::{Evaluation, evaluate_with};
use crate::learn::problem::{LearningProblem, Region};
use crate::scenario::{
    AppError, FirstQp, LearnedRows, Model, RunRecord, SimOptions, SimulateReport, SystemScenario,
    TrainedModel, features_of, first_qps_of, label_values, no_run_options, pretty_json, rows_of,
    sample_values, typed_model, write_file,
};
use crate::scenario::{Implied, SystemEntry};
use crate::systems::car::features::CarFeatures;
use crate::systems::car::learning::{CarLearning, CarType, car_model_file, load_car_model};
use crate::systems::car::run::{overtaking_csv, simulate_overtaking, write_overtaking};
use crate::systems::car::scenario::DrivingScenario;
use crate::systems::model_file_features;
use crate::systems::unicycle::Unicycle;

/// The registry row of the overtaking car.
pub static ENTRY: SystemEntry = SystemEntry {
    key: "car",
    implied: Implied::ByTable("road"),
    parse: |text, name| Ok(Box::new(DrivingScenario::from_toml(text, name)?)),
    owns_model: |model| CarFeatures::from_names(&model_file_features(model)).is_some(),
    load_model: |path, needed| Ok(Model::new(&ENTRY, load_car_model(path, needed)?)),
    model_what: "an overtaking model (car features)",
    model_kind: "an overtaking model",
    model_tag: "car",
    model_features_hint: || {
        format!(
            "overtaking: one of {:?}",
            CarFeatures::ALL.map(|f| f.names())
        )
    },
    feature_key: |key| CarFeatures::from_key(key).map(|f| f.key()),
    features_hint: || {
        Some(format!(
            "for overtaking, one of {}",
            CarFeatures::ALL
                .iter()
                .map(|f| f.key())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    },
    bench: None,
    paper: Some(super::paper::EXPERIMENTS),
};

/// The overtaking scenario with the features of `model` (a car model), so
/// that its rows are read as they were trained.
pub fn car_with_model(s: &DrivingScenario, model: Option<&Model>) -> DrivingScenario {
    let mut s = s.clone();
    if let Some(m) = model.and_then(|m| m.file::<CarType>())
        && let Some(f) = CarFeatures::from_names(&m.features)
    {
        s.training.features = f;
    }
    s
}

impl DrivingScenario {
    /// `model` checked to be a car model.
    fn car_model<'a>(&self, model: &'a Model) -> Result<&'a Model, AppError> {
        typed_model::<CarType>(model, &self.needed()).map(|_| model)
    }
}

impl SystemScenario for DrivingScenario {
    crate::scenario_basics!(ENTRY);
    fn sample_names(&self) -> Result<Vec<String>, AppError> {
        Ok(CarLearning::new(self).sample_names())
    }
    fn horizon(&self) -> Result<usize, AppError> {
        Ok(CarLearning::new(self).horizon())
    }
    fn needed(&self) -> String {
        format!(
            "scenario `{}` needs an overtaking model (car features)",
            self.name
        )
    }
    fn label(
        &self,
        values: &[f64],
        horizon: Option<usize>,
        model: Option<&Model>,
    ) -> Result<Vec<i8>, AppError> {
        crate::scenario::check_horizon(horizon)?;
        let model = model.map(|m| self.car_model(m)).transpose()?;
        let h = model.map(Model::hypersurfaces).unwrap_or_default();
        label_values(
            &CarLearning::new(&car_with_model(self, model)),
            values,
            &h,
            horizon,
        )
    }
    fn viability(&self, values: &[f64], horizon: Option<usize>) -> Result<Vec<i8>, AppError> {
        crate::scenario::check_horizon(horizon)?;
        let search = self.training.learn_settings().viability;
        crate::scenario::viability_values(
            &CarLearning::new(&car_with_model(self, None)),
            values,
            horizon,
            &search,
        )
    }
    fn learn_settings(&self) -> Result<LearnSettings, AppError> {
        Ok(self.training.learn_settings())
    }
    fn train(
        &self,
        features: Option<&str>,
        seed: u64,
        settings: Option<LearnSettings>,
        progress: Progress<'_>,
    ) -> Result<TrainedModel, AppError> {
        let mut s = self.clone();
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
        let learn = settings.unwrap_or_else(|| s.training.learn_settings());
        let trained = train(&CarLearning::new(&s), &learn, seed, progress)?;
        if trained.active.is_empty() {
            return Err(AppError::Input(format!(
                "{}: no infeasible states found; expected a band in which the plain QP is sometimes infeasible",
                s.name
            )));
        }
        Ok(TrainedModel {
            features: s.training.features.key().into(),
            model: Model::new(&ENTRY, car_model_file(&s, &learn, &trained, seed)),
            samples: None,
        })
    }
    fn evaluate(&self, model: &Model, samples: usize, seed: u64) -> Result<Evaluation, AppError> {
        crate::scenario::check_samples(samples)?;
        let settings = model.settings().clone();
        let model = self.car_model(model)?;
        Ok(evaluate_with(
            &CarLearning::new(&car_with_model(self, Some(model))),
            &model.hypersurfaces(),
            samples,
            samples,
            &settings,
            seed,
        )?)
    }
    fn simulate(&self, model: Option<&Model>, opts: &SimOptions) -> Result<RunRecord, AppError> {
        Ok(self.simulate_to(model, opts, None)?.runs.remove(0).1)
    }
    /// One run, its files (the overtaking figures and `summary.json`) written
    /// from that same run.
    fn simulate_to(
        &self,
        model: Option<&Model>,
        opts: &SimOptions,
        out: Option<&Path>,
    ) -> Result<SimulateReport, AppError> {
        let model = model.map(|m| self.car_model(m)).transpose()?;
        no_run_options(self, opts)?;
        if let Some(out) = out {
            crate::io::check_output_dir(out)?;
        }
        let surfaces = model.map(Model::hypersurfaces);
        let mut s = car_with_model(self, model);
        s.closed_loop.controller = s.closed_loop.kind(opts);
        let (traj, report) = simulate_overtaking(&s, surfaces.as_deref())?;
        if let Some(out) = out {
            write_overtaking(&s, &traj, surfaces.is_some(), out)
                .map_err(|e| AppError::Run(e.into()))?;
            write_file(out, "summary.json", pretty_json(&report)?.as_bytes())?;
        }
        let run = RunRecord::of(
            &Unicycle,
            &traj,
            report.summary(),
            overtaking_csv(&s, &traj),
        );
        Ok(SimulateReport::single(run))
    }
    fn sample(&self, n: usize, region: Region, seed: u64) -> Result<Vec<f64>, AppError> {
        let problem = CarLearning::new(&car_with_model(self, None));
        Ok(sample_values(&problem, n, region, seed))
    }
    fn first_qps(
        &self,
        values: &[f64],
        keep: Option<&mut Vec<FirstQp>>,
    ) -> Result<usize, AppError> {
        first_qps_of(&CarLearning::new(&car_with_model(self, None)), values, keep)
    }
    fn model_features(&self, model: &Model, values: &[f64]) -> Result<Vec<f64>, AppError> {
        let model = self.car_model(model)?;
        Ok(features_of(
            &CarLearning::new(&car_with_model(self, Some(model))),
            values,
        ))
    }
    fn learned_rows(&self, model: &Model, values: &[f64]) -> Result<LearnedRows, AppError> {
        let model = self.car_model(model)?;
        let s = car_with_model(self, Some(model));
        rows_of(&CarLearning::new(&s), values, &model.hypersurfaces())
    }
}
