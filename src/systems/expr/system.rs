//! The registry row of expression-defined systems: [`SystemScenario`] for
//! [`ExprScenario`], forwarding to its compiled [`super::ExprOps`].

use crate::learn::feedback::{LearnSettings, Progress};
use crate::learn::metrics::Evaluation;
use crate::learn::model::{ModelError, ModelFile, read_text};
use crate::learn::problem::Region;
use crate::scenario::{
    AppError, FirstQp, LearnedRows, Model, RunRecord, SimOptions, SystemScenario, TrainedModel,
    check_horizon, check_samples, no_run_options, typed_model,
};
use crate::scenario::{Implied, SystemEntry};

use super::{ExprScenario, ExprType};

/// An expression-defined model file.
pub type ExprModel = ModelFile<ExprType>;

/// The registry row of expression-defined systems (`system = "expr"`).
pub static ENTRY: SystemEntry = SystemEntry {
    key: "expr",
    implied: Implied::Never,
    parse: |text, name| Ok(Box::new(ExprScenario::from_toml(text, name)?)),
    owns_model: |model| model.pointer("/type/system").and_then(|v| v.as_str()) == Some("expr"),
    load_model,
    model_what: "an expression-defined model",
    model_kind: "an expression-defined model",
    model_tag: "expr",
    model_features_hint: || "expr: any, with `type.system` = \"expr\"".into(),
    feature_key: |_| None,
    features_hint: || None,
    bench: Some(super::bench::measurements),
    paper: None,
};

/// Loads an expression-defined model, with a plain message when the file is another system's.
fn load_model(path: &str, needed: &str) -> Result<Model, AppError> {
    let text = read_text(path)?;
    match crate::systems::model_text_system(&text) {
        Some(entry) if entry.key == ENTRY.key => {
            Ok(Model::new(&ENTRY, ExprModel::from_json(&text, path)?))
        }
        other => Err(ModelError::WrongKind {
            path: path.to_owned(),
            what: other
                .map_or("not an expression-defined model", |e| e.model_what)
                .into(),
            needed: needed.to_owned(),
        }
        .into()),
    }
}

impl ExprScenario {
    /// `model` checked to be a model of this scenario: an expression model
    /// of its training type with its feature names.
    fn model<'a>(&self, model: &'a Model) -> Result<&'a ExprModel, AppError> {
        let file = typed_model::<ExprType>(model, &self.needed())?;
        let kind = self.ops.training_type();
        if kind != Some(file.obstacle_type.name.as_str())
            || file.features.as_slice() != self.ops.feature_names()
        {
            return Err(AppError::Input(format!(
                "the model is for barrier type `{}` with features {:?}; {} (type `{}`, features {:?})",
                file.obstacle_type.name,
                file.features,
                self.needed(),
                kind.unwrap_or("none"),
                self.ops.feature_names()
            )));
        }
        Ok(file)
    }
}

impl SystemScenario for ExprScenario {
    fn entry(&self) -> &'static SystemEntry {
        &ENTRY
    }
    fn name(&self) -> &str {
        self.ops.name()
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
    fn sample_names(&self) -> Result<Vec<String>, AppError> {
        Ok(self.ops.sample_names())
    }
    fn horizon(&self) -> Result<usize, AppError> {
        self.ops.horizon().ok_or_else(|| {
            AppError::Input(format!(
                "scenario `{}` has no [training] table",
                self.name()
            ))
        })
    }
    fn needed(&self) -> String {
        format!(
            "scenario `{}` needs an expression-defined model of its [training] type",
            self.name()
        )
    }
    fn label(
        &self,
        values: &[f64],
        horizon: Option<usize>,
        model: Option<&Model>,
    ) -> Result<Vec<i8>, AppError> {
        check_horizon(horizon)?;
        let surfaces = match model {
            Some(m) => self.model(m)?.hypersurfaces(),
            None => Vec::new(),
        };
        self.ops.label(values, horizon, &surfaces)
    }
    fn viability(&self, values: &[f64], horizon: Option<usize>) -> Result<Vec<i8>, AppError> {
        check_horizon(horizon)?;
        self.ops.viability(values, horizon)
    }
    fn learn_settings(&self) -> Result<LearnSettings, AppError> {
        Ok(self.ops.learn_settings().clone())
    }
    fn train(
        &self,
        features: Option<&str>,
        seed: u64,
        settings: Option<LearnSettings>,
        progress: Progress<'_>,
    ) -> Result<TrainedModel, AppError> {
        if features.is_some() {
            return Err(AppError::Input(format!(
                "--features picks a built-in feature map; `{}` states its features in [training] features",
                self.name()
            )));
        }
        let settings = settings.unwrap_or_else(|| self.ops.learn_settings().clone());
        let file = self.ops.train(&settings, seed, progress)?;
        Ok(TrainedModel {
            model: Model::new(&ENTRY, file),
            samples: None,
            features: "expr".into(),
        })
    }
    fn evaluate(&self, model: &Model, samples: usize, seed: u64) -> Result<Evaluation, AppError> {
        check_samples(samples)?;
        let file = self.model(model)?;
        self.ops
            .evaluate(&file.hypersurfaces(), samples, &file.settings, seed)
    }
    fn simulate(&self, model: Option<&Model>, opts: &SimOptions) -> Result<RunRecord, AppError> {
        no_run_options(self, opts)?;
        let surfaces = model
            .map(|m| self.model(m).map(|f| f.hypersurfaces()))
            .transpose()?;
        self.ops.simulate(
            surfaces.as_deref(),
            &self.spec.closed_loop.closed_loop(opts),
        )
    }
    fn run_figure(&self, run: &RunRecord, learned: bool) -> Result<Option<String>, AppError> {
        self.ops.run_svg(run, learned).map(Some)
    }
    fn sample(&self, n: usize, region: Region, seed: u64) -> Result<Vec<f64>, AppError> {
        self.ops.sample(n, region, seed)
    }
    fn first_qps(
        &self,
        values: &[f64],
        keep: Option<&mut Vec<FirstQp>>,
    ) -> Result<usize, AppError> {
        self.ops.first_qps(values, keep)
    }
    fn model_features(&self, model: &Model, values: &[f64]) -> Result<Vec<f64>, AppError> {
        self.model(model)?;
        self.ops.features_at(values)
    }
    fn learned_rows(&self, model: &Model, values: &[f64]) -> Result<LearnedRows, AppError> {
        let file = self.model(model)?;
        self.ops.rows_at(values, &file.hypersurfaces())
    }
    fn start(&self) -> Option<Vec<f64>> {
        Some(self.spec.start.clone())
    }
}
