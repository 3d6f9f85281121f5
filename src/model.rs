//! The model file written by `feasible train` and read by `--constraint`
//! (JSON; schema in README.md, "Model file").
//!
//! It records the obstacle type and its reference point, the features, the
//! kernel, and for each hypersurface whose row the final QP uses (and only
//! those) its support vectors, dual coefficients, bias, exact quadratic form
//! `H(z) = z^T Q z + q^T z + c` in raw features and gain `pH`, plus the
//! training table and evaluation.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::controller::{FeatureMap, Quadratic4};
use crate::label::LabelSetting;
use crate::learn::{Evaluation, IterationRow, LearnSettings, Trained, quadratic4};
use crate::scenario::{ObstacleType, Scenario};
use crate::sim::TypeConstraint;

/// Format tag of the current schema.
pub const FORMAT: &str = "feasible-model/1";

/// The kernel `k(y, z) = (k1 + k2 y.z)^2`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KernelSpec {
    /// Always `"poly2"`.
    pub kind: String,
    /// `k1`.
    pub k1: f64,
    /// `k2`.
    pub k2: f64,
}

/// One hypersurface used by the final QP.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceRecord {
    /// Training iteration that produced it (1-based).
    pub iteration: usize,
    /// Support vectors `s_i` (raw features).
    pub support_vectors: Vec<Vec<f64>>,
    /// `a_i y_i` for each support vector.
    pub dual_coef: Vec<f64>,
    /// Bias `b0`.
    pub b0: f64,
    /// Exact quadratic form of `H` in raw features.
    pub quadratic: Quadratic4,
    /// Gain of its feasibility row.
    pub p_h: f64,
}

/// The model file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    /// [`FORMAT`].
    pub format: String,
    /// Scenario trained on.
    pub scenario: String,
    /// The obstacle type.
    #[serde(rename = "type")]
    pub obstacle_type: ObstacleType,
    /// Reference point used while training (the origin of `dx, dy`).
    pub reference: [f64; 2],
    /// Feature names.
    pub features: Vec<String>,
    /// Kernel.
    pub kernel: KernelSpec,
    /// Label horizon.
    pub horizon: usize,
    /// Seed of the training run.
    pub seed: u64,
    /// Learning settings used.
    pub settings: LearnSettings,
    /// The hypersurfaces whose rows the final QP uses.
    pub surfaces: Vec<SurfaceRecord>,
    /// The training table.
    pub table: Vec<IterationRow>,
    /// Final evaluation.
    pub evaluation: Evaluation,
    /// Where it was loaded from (not part of the file).
    #[serde(skip)]
    pub source_name: String,
}

/// Errors loading a model file.
#[derive(Debug, Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid JSON for the schema (with line and column).
    #[error("{path}: {message}")]
    Parse {
        /// Path.
        path: String,
        /// Parser message.
        message: String,
    },
    /// A field is invalid.
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        /// Path.
        path: String,
        /// Field.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl ModelFile {
    /// Reads and validates a model file.
    pub fn load(path: &str) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_json(&text, path)
    }

    /// Parses and validates model JSON; `path` names it in errors.
    pub fn from_json(text: &str, path: &str) -> Result<Self, ModelError> {
        let model: ModelFile = serde_json::from_str(text).map_err(|e| ModelError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        model.validate(path)?;
        Ok(ModelFile {
            source_name: path.to_owned(),
            ..model
        })
    }

    fn validate(&self, path: &str) -> Result<(), ModelError> {
        let bad = |field: &str, message: String| ModelError::Invalid {
            path: path.to_owned(),
            field: field.to_owned(),
            message,
        };
        if self.format != FORMAT {
            return Err(bad(
                "format",
                format!("`{}`, expected `{FORMAT}`", self.format),
            ));
        }
        if FeatureMap::from_names(&self.features).is_none() {
            return Err(bad(
                "features",
                format!(
                    "{:?}, expected {:?}, {:?} or {:?}",
                    self.features,
                    FeatureMap::Relative.names(),
                    FeatureMap::Polar.names(),
                    FeatureMap::Bearing.names()
                ),
            ));
        }
        if self.kernel.kind != "poly2" {
            return Err(bad(
                "kernel.kind",
                format!("`{}`, expected `poly2`", self.kernel.kind),
            ));
        }
        let finite = |field: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(bad(field, format!("{v}, expected a finite number")))
            }
        };
        finite("kernel.k1", self.kernel.k1)?;
        finite("kernel.k2", self.kernel.k2)?;
        finite("reference[0]", self.reference[0])?;
        finite("reference[1]", self.reference[1])?;
        if self.horizon == 0 {
            return Err(bad("horizon", "0, expected at least 1".into()));
        }
        if self.obstacle_type.disks.is_empty() {
            return Err(bad("type.disks", "[], expected at least one disk".into()));
        }
        for (k, d) in self.obstacle_type.disks.iter().enumerate() {
            finite(&format!("type.disks[{k}].offset[0]"), d.offset[0])?;
            finite(&format!("type.disks[{k}].offset[1]"), d.offset[1])?;
            if !(d.radius.is_finite() && d.radius > 0.0) {
                return Err(bad(
                    &format!("type.disks[{k}].radius"),
                    format!("{}, expected a positive number", d.radius),
                ));
            }
        }
        self.settings
            .validate()
            .map_err(|e| bad("settings", e.to_string()))?;
        for (i, s) in self.surfaces.iter().enumerate() {
            let q = &s.quadratic;
            let all_finite = q
                .q_mat
                .iter()
                .flatten()
                .chain(q.q_vec.iter())
                .all(|v| v.is_finite())
                && q.c.is_finite();
            if !all_finite {
                return Err(bad(
                    &format!("surfaces[{i}].quadratic"),
                    "contains a non-finite number".into(),
                ));
            }
            finite(&format!("surfaces[{i}].b0"), s.b0)?;
            if let Some(k) = s.dual_coef.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    &format!("surfaces[{i}].dual_coef[{k}]"),
                    "expected a finite number".into(),
                ));
            }
            if !(s.p_h.is_finite() && s.p_h > 0.0) {
                return Err(bad(
                    &format!("surfaces[{i}].p_h"),
                    format!("{} must be positive", s.p_h),
                ));
            }
            if s.dual_coef.len() != s.support_vectors.len() {
                return Err(bad(
                    &format!("surfaces[{i}].dual_coef"),
                    format!(
                        "{} coefficients for {} support vectors",
                        s.dual_coef.len(),
                        s.support_vectors.len()
                    ),
                ));
            }
            if let Some(k) = s
                .support_vectors
                .iter()
                .position(|v| v.len() != 4 || v.iter().any(|x| !x.is_finite()))
            {
                return Err(bad(
                    &format!("surfaces[{i}].support_vectors[{k}]"),
                    "expected 4 finite numbers".into(),
                ));
            }
        }
        Ok(())
    }

    /// The features of the surfaces (validated at load).
    pub fn feature_map(&self) -> FeatureMap {
        FeatureMap::from_names(&self.features).unwrap_or_default()
    }

    /// The constraint for `scenario`: matched by type geometry (same disks).
    pub fn constraint_for(&self, scenario: &Scenario) -> Result<TypeConstraint, ModelError> {
        let index = scenario
            .types
            .iter()
            .position(|t| t.disks == self.obstacle_type.disks)
            .ok_or_else(|| ModelError::Invalid {
                path: if self.source_name.is_empty() { "model".into() } else { self.source_name.clone() },
                field: "type".into(),
                message: format!(
                    "the model's type `{}` ({} disks, trained on scenario `{}`) matches no type of scenario `{}` (same disks expected)",
                    self.obstacle_type.name,
                    self.obstacle_type.disks.len(),
                    self.scenario,
                    scenario.name
                ),
            })?;
        Ok(TypeConstraint {
            features: self.feature_map(),
            type_index: index,
            surfaces: self.surfaces.iter().map(|s| s.quadratic.clone()).collect(),
        })
    }
}

/// The label setting and learning settings of `scenario.training`.
pub fn training_setup(
    scenario: &Scenario,
) -> Result<(LabelSetting, LearnSettings), crate::scenario::ScenarioError> {
    let setting = LabelSetting::from_scenario(scenario, None)?;
    let learn = scenario
        .learn_settings()
        .unwrap_or_else(LearnSettings::table_one);
    Ok((setting, learn))
}

/// The model file of a training run.
pub fn model_file(
    scenario: &Scenario,
    setting: &LabelSetting,
    learn: &LearnSettings,
    trained: &Trained,
    seed: u64,
) -> Result<ModelFile, ModelError> {
    let training = scenario
        .training
        .as_ref()
        .ok_or_else(|| ModelError::Invalid {
            path: scenario.source_name.clone(),
            field: "training".into(),
            message: "absent".into(),
        })?;
    let obstacle_type = scenario
        .type_index(&training.type_name)
        .map(|i| scenario.types[i].clone())
        .ok_or_else(|| ModelError::Invalid {
            path: scenario.source_name.clone(),
            field: "training.type".into(),
            message: format!("unknown type `{}`", training.type_name),
        })?;
    let surfaces = trained
        .active
        .iter()
        .map(|&i| {
            let m = &trained.models[i];
            Ok(SurfaceRecord {
                iteration: trained.model_iterations[i],
                support_vectors: m.support_vectors.clone(),
                dual_coef: m.dual_coef.clone(),
                b0: m.b0,
                quadratic: quadratic4(m).map_err(|e| ModelError::Invalid {
                    path: scenario.source_name.clone(),
                    field: "surfaces".into(),
                    message: e.to_string(),
                })?,
                p_h: scenario.gains.p_h,
            })
        })
        .collect::<Result<Vec<_>, ModelError>>()?;
    Ok(ModelFile {
        format: FORMAT.into(),
        scenario: scenario.name.clone(),
        obstacle_type,
        reference: setting.reference,
        features: setting
            .features
            .names()
            .iter()
            .map(|s| (*s).to_owned())
            .collect(),
        kernel: KernelSpec {
            kind: "poly2".into(),
            k1: learn.svm.k1,
            k2: learn.svm.k2,
        },
        horizon: setting.horizon,
        seed,
        settings: learn.clone(),
        surfaces,
        table: trained.table.clone(),
        evaluation: trained.evaluation.clone(),
        source_name: String::new(),
    })
}
