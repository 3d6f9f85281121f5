//! What the command line and Python do with an expression-defined system:
//! label, train, evaluate, simulate. [`ExprOps`] hides the compile-time
//! counts `N`, `M` behind one object; each method calls the generic core
//! ([`crate::learn::train`], [`crate::learn::metrics::evaluate_with`],
//! [`crate::core::simulate::simulate`]) on the compiled plant.

use serde::{Deserialize, Serialize};

use crate::core::learned::Hypersurface;
use crate::core::plant::Learned;
use crate::core::simulate::{AllActive, ClosedLoop, RunSpec, simulate, trajectory_csv};
use crate::learn::LearnSettings;
use crate::learn::feedback::{Progress, train};
use crate::learn::metrics::{Evaluation, evaluate_with};
use crate::learn::model::{ModelFile, ModelMeta, model_file};
use crate::learn::problem::Region;
use crate::scenario::{
    AppError, FirstQp, LearnedRows, RunRecord, features_of, first_qps_of, label_values, rows_of,
    sample_values,
};

use super::Compiled;

/// The obstacle type of an expression-defined model: the barrier type's
/// name and expression, and the parameters of the obstacles it was trained at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExprType {
    /// Always `expr`: tells these models from the built-in systems' ones,
    /// whose feature names a user may reuse.
    pub system: String,
    /// The barrier type's name.
    pub name: String,
    /// Its barrier expression.
    pub b: String,
}

/// The operations of one compiled expression-defined system.
pub trait ExprOps: Send + Sync + std::fmt::Debug {
    /// The scenario's name.
    fn name(&self) -> &str;
    /// The barrier type a model is learned for, if the scenario trains.
    fn training_type(&self) -> Option<&str>;
    /// Feature names of its learned constraint.
    fn feature_names(&self) -> &[String];
    /// Names of the coordinates of a labelled state (the states).
    fn sample_names(&self) -> Vec<String>;
    /// The label horizon of `[training]`.
    fn horizon(&self) -> Option<usize>;
    /// Labels `values` with the viability oracle at `horizon` (default: the scenario's).
    fn viability(&self, values: &[f64], horizon: Option<usize>) -> Result<Vec<i8>, AppError>;
    /// Feedback-training settings of the scenario.
    fn learn_settings(&self) -> &LearnSettings;
    /// Labels `values` (row-major states) at `horizon` (default: the
    /// scenario's) with the rows of `surfaces`.
    fn label(
        &self,
        values: &[f64],
        horizon: Option<usize>,
        surfaces: &[Hypersurface],
    ) -> Result<Vec<i8>, AppError>;
    /// Feedback training from `seed`.
    fn train(
        &self,
        settings: &LearnSettings,
        seed: u64,
        progress: Progress<'_>,
    ) -> Result<ModelFile<ExprType>, AppError>;
    /// In-band rate, generalization and coverage of `surfaces`.
    fn evaluate(
        &self,
        surfaces: &[Hypersurface],
        samples: usize,
        settings: &LearnSettings,
        seed: u64,
    ) -> Result<Evaluation, AppError>;
    /// The closed loop from the start, with the rows of `surfaces` at every
    /// obstacle of the trained type.
    fn simulate(
        &self,
        surfaces: Option<&[Hypersurface]>,
        closed_loop: &ClosedLoop,
    ) -> Result<RunRecord, AppError>;
    /// `n` states of `region` from `seed` (rows of the states).
    fn sample(&self, n: usize, region: Region, seed: u64) -> Result<Vec<f64>, AppError>;
    /// [`crate::scenario::first_qps_of`] on the learning problem.
    fn first_qps(&self, values: &[f64], keep: Option<&mut Vec<FirstQp>>)
    -> Result<usize, AppError>;
    /// Features `z` (n × D) of the states `values`.
    fn features_at(&self, values: &[f64]) -> Result<Vec<f64>, AppError>;
    /// The learned rows of `surfaces` at the states `values`.
    fn rows_at(&self, values: &[f64], surfaces: &[Hypersurface]) -> Result<LearnedRows, AppError>;
    /// The figure of a run: states, controls with their box, and the
    /// smallest clearance over the obstacles, against time.
    fn run_svg(&self, run: &RunRecord, learned: bool) -> Result<String, AppError>;
}

impl<const N: usize, const M: usize> Compiled<N, M> {
    fn training_or_err(&self) -> Result<&super::Training<N, M>, AppError> {
        self.training.as_ref().ok_or_else(|| {
            AppError::Input(format!(
                "scenario `{}` has no [training] table: give the band, the horizon and (optionally) the features of the learned constraint",
                self.name
            ))
        })
    }
}

impl<const N: usize, const M: usize> ExprOps for Compiled<N, M> {
    fn name(&self) -> &str {
        &self.name
    }
    fn training_type(&self) -> Option<&str> {
        self.training.as_ref().map(|t| t.kind_name.as_str())
    }
    fn feature_names(&self) -> &[String] {
        &self.feature_names
    }
    fn sample_names(&self) -> Vec<String> {
        self.plant.system.states.to_vec()
    }
    fn horizon(&self) -> Option<usize> {
        self.training.as_ref().map(|t| t.problem.horizon)
    }
    fn learn_settings(&self) -> &LearnSettings {
        &self.learning
    }

    fn label(
        &self,
        values: &[f64],
        horizon: Option<usize>,
        surfaces: &[Hypersurface],
    ) -> Result<Vec<i8>, AppError> {
        let t = self.training_or_err()?;
        label_values(&t.problem, values, surfaces, horizon)
    }
    fn viability(&self, values: &[f64], horizon: Option<usize>) -> Result<Vec<i8>, AppError> {
        let t = self.training_or_err()?;
        crate::scenario::viability_values(&t.problem, values, horizon, &self.learning.viability)
    }

    fn train(
        &self,
        settings: &LearnSettings,
        seed: u64,
        progress: Progress<'_>,
    ) -> Result<ModelFile<ExprType>, AppError> {
        let t = self.training_or_err()?;
        let trained = train(&t.problem, settings, seed, progress)?;
        let b = t
            .problem
            .obstacles
            .first()
            .map(|o| o.barrier.b.text().to_owned())
            .unwrap_or_default();
        let meta = ModelMeta {
            scenario: self.name.clone(),
            obstacle_type: ExprType {
                system: super::system::ENTRY.key.to_owned(),
                name: t.kind_name.clone(),
                b,
            },
            reference: None,
            features: self.feature_names.clone(),
            horizon: t.problem.horizon,
            seed,
            p_h: self.plant.p_h,
        };
        Ok(model_file(meta, settings, &trained))
    }

    fn evaluate(
        &self,
        surfaces: &[Hypersurface],
        samples: usize,
        settings: &LearnSettings,
        seed: u64,
    ) -> Result<Evaluation, AppError> {
        let t = self.training_or_err()?;
        Ok(evaluate_with(
            &t.problem, surfaces, samples, samples, settings, seed,
        )?)
    }

    fn simulate(
        &self,
        surfaces: Option<&[Hypersurface]>,
        closed_loop: &ClosedLoop,
    ) -> Result<RunRecord, AppError> {
        let learned = match surfaces {
            Some(s) => Some(Learned {
                features: self.training_or_err()?.problem.features.clone(),
                surfaces: s.to_vec(),
            }),
            None => None,
        };
        let kind = self.training.as_ref().map(|t| t.kind);
        let per_obstacle: Vec<Option<&Learned<_>>> = self
            .obstacles
            .iter()
            .map(|o| learned.as_ref().filter(|_| Some(o.barrier.kind) == kind))
            .collect();
        let spec = RunSpec {
            start: self.start,
            goal: self.goal.clone(),
            t_f: self.t_f,
            arrival_radius: self.arrival_radius,
        };
        let speed = |x: &[f64; N]| self.speed.as_ref().map(|s| s.eval(x, 0.0));
        let traj = simulate(
            &self.plant,
            &spec,
            &self.obstacles,
            &per_obstacle,
            &mut AllActive,
            &speed,
            closed_loop,
        )?;
        let csv = trajectory_csv(&self.plant.system, &traj, &[], &|_| Vec::new());
        let summary = self.summary_line(&traj);
        Ok(RunRecord::of(&self.plant.system, &traj, summary, csv))
    }

    fn sample(&self, n: usize, region: Region, seed: u64) -> Result<Vec<f64>, AppError> {
        Ok(sample_values(
            &self.training_or_err()?.problem,
            n,
            region,
            seed,
        ))
    }
    fn first_qps(
        &self,
        values: &[f64],
        keep: Option<&mut Vec<FirstQp>>,
    ) -> Result<usize, AppError> {
        first_qps_of(&self.training_or_err()?.problem, values, keep)
    }
    fn features_at(&self, values: &[f64]) -> Result<Vec<f64>, AppError> {
        let t = self.training_or_err()?;
        Ok(features_of(&t.problem, values))
    }

    fn rows_at(&self, values: &[f64], surfaces: &[Hypersurface]) -> Result<LearnedRows, AppError> {
        let t = self.training_or_err()?;
        rows_of(&t.problem, values, surfaces)
    }

    fn run_svg(&self, run: &RunRecord, learned: bool) -> Result<String, AppError> {
        super::figures::run_svg(self, run, learned).map_err(|e| AppError::Run(e.into()))
    }
}

impl<const N: usize, const M: usize> Compiled<N, M> {
    /// The one-line summary of a run.
    fn summary_line(&self, traj: &crate::core::simulate::Trajectory<N, M>) -> String {
        let mut parts = Vec::new();
        match traj.infeasible_at {
            Some(t) => parts.push(format!(
                "QP infeasible at t = {t:.2} s (blocked by {})",
                traj.blocking
                    .iter()
                    .map(|r| self.row_name(r))
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
            None => parts.push(format!("feasible to the end{}", traj.relaxed_note())),
        }
        let relaxed = traj.relaxed_steps();
        if relaxed > 0 && traj.infeasible_at.is_some() {
            parts.push(format!("learned row relaxed on {relaxed} steps"));
        }
        parts.push(format!("min clearance {:.4}", traj.min_clearance));
        if !traj.final_distance.is_nan() {
            parts.push(format!("distance to goal {:.3}", traj.final_distance));
        }
        if let Some(t) = traj.arrival_time {
            parts.push(format!("arrived at t = {t:.2} s"));
        }
        format!("{}: {}", traj.outcome().name(), parts.join("; "))
    }

    /// A row tag with obstacle labels (`barrier[1]` reads `disk[1]` or its label).
    fn row_name(&self, r: &crate::core::controller::RowTag) -> String {
        match (r.kind, self.obstacle_labels.get(r.index)) {
            ("barrier", Some(label)) => label.clone(),
            _ => r.to_string(),
        }
    }
}
