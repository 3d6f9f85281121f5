//! The model file written by `feasible train` and read by `--constraint`
//! (JSON, `"format": "feasible-model/1"`; schema in README.md, "Model file").
//!
//! It records the obstacle type (its description is the system's own `T`)
//! and, for types placed at a point, the reference point; the feature names
//! (any number `D`), the kernel, and for each hypersurface whose row the
//! final QP uses (and only those) its support vectors, dual coefficients,
//! bias, exact quadratic form `H(z) = z^T Q z + q^T z + c` in raw features
//! and gain `pH`, plus the training table and evaluation. Learning settings
//! at their defaults are not written, so files of the robot scenarios keep
//! the layout they always had.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::core::learned::Hypersurface;
use crate::learn::feedback::{IterationRow, LearnSettings, Trained};
use crate::learn::metrics::Evaluation;

/// Largest gain `pH` of a learned row a model file may carry.
pub const MAX_P_H: f64 = 1e6;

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
    /// Support vectors `s_i` (the features the kernel saw).
    pub support_vectors: Vec<Vec<f64>>,
    /// `a_i y_i` for each support vector.
    pub dual_coef: Vec<f64>,
    /// Bias `b0`.
    pub b0: f64,
    /// Exact quadratic form of `H` in raw features.
    pub quadratic: Hypersurface,
    /// Gain of its feasibility row.
    pub p_h: f64,
}

/// The model file, with the obstacle type described by the system's `T`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFile<T> {
    /// [`FORMAT`].
    pub format: String,
    /// Scenario trained on.
    pub scenario: String,
    /// The obstacle type.
    #[serde(rename = "type")]
    pub obstacle_type: T,
    /// Reference point used while training (the origin of the relative
    /// features), for types placed at a point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<[f64; 2]>,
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
    /// The model is for another system or type than the scenario needs.
    #[error("{path} is {what}; {needed}")]
    WrongKind {
        /// Path.
        path: String,
        /// What the file is ("an overtaking model", ...).
        what: String,
        /// What the scenario needs.
        needed: String,
    },
}

/// Reads a file into a string, naming the path in the error.
pub fn read_text(path: &str) -> Result<String, ModelError> {
    std::fs::read_to_string(path).map_err(|source| ModelError::Read {
        path: path.to_owned(),
        source,
    })
}

impl<T: Serialize + DeserializeOwned> ModelFile<T> {
    /// Reads and validates a model file.
    pub fn load(path: &str) -> Result<Self, ModelError> {
        Self::from_json(&read_text(path)?, path)
    }

    /// Parses and validates model JSON; `path` names it in errors.
    pub fn from_json(text: &str, path: &str) -> Result<Self, ModelError> {
        let model: ModelFile<T> = serde_json::from_str(text).map_err(|e| ModelError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        model.validate(path)?;
        Ok(ModelFile {
            source_name: path.to_owned(),
            ..model
        })
    }

    /// The file as pretty JSON.
    pub fn to_json(&self) -> Result<String, ModelError> {
        serde_json::to_string_pretty(self).map_err(|e| ModelError::Parse {
            path: self.source_name.clone(),
            message: e.to_string(),
        })
    }

    /// The name used in messages: the file, or "model".
    pub fn name(&self) -> &str {
        if self.source_name.is_empty() {
            "model"
        } else {
            &self.source_name
        }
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
        if let Some(r) = self.reference {
            finite("reference[0]", r[0])?;
            finite("reference[1]", r[1])?;
        }
        if self.horizon == 0 {
            return Err(bad("horizon", "0, expected at least 1".into()));
        }
        let d = self.features.len();
        if d == 0 {
            return Err(bad("features", "[], expected at least one name".into()));
        }
        self.settings
            .validate()
            .map_err(|e| bad("settings", e.to_string()))?;
        if self.surfaces.is_empty() {
            return Err(bad(
                "surfaces",
                "[], expected at least one hypersurface (a model without one adds no row)".into(),
            ));
        }
        for (i, s) in self.surfaces.iter().enumerate() {
            let q = s.quadratic.q_mat();
            let scale = q.iter().flatten().fold(1.0_f64, |m, v| m.max(v.abs()));
            for (a, row) in q.iter().enumerate() {
                for (b, &v) in row.iter().enumerate().skip(a + 1) {
                    let w = q.get(b).and_then(|r| r.get(a)).copied().unwrap_or(v);
                    if (v - w).abs() > 1e-9 * scale {
                        return Err(bad(
                            &format!("surfaces[{i}].quadratic.Q"),
                            format!("not symmetric: Q[{a}][{b}] = {v} but Q[{b}][{a}] = {w}"),
                        ));
                    }
                }
            }
            if s.quadratic.dim() != d {
                return Err(bad(
                    &format!("surfaces[{i}].quadratic"),
                    format!(
                        "dimension {}, but the model has {d} features",
                        s.quadratic.dim()
                    ),
                ));
            }
            finite(&format!("surfaces[{i}].b0"), s.b0)?;
            if let Some(k) = s.dual_coef.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    &format!("surfaces[{i}].dual_coef[{k}]"),
                    "expected a finite number".into(),
                ));
            }
            if !(s.p_h.is_finite() && s.p_h > 0.0 && s.p_h <= MAX_P_H) {
                return Err(bad(
                    &format!("surfaces[{i}].p_h"),
                    format!(
                        "{:?}, expected a positive gain of at most {MAX_P_H:e}",
                        s.p_h
                    ),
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
                .position(|v| v.len() != d || v.iter().any(|x| !x.is_finite()))
            {
                return Err(bad(
                    &format!("surfaces[{i}].support_vectors[{k}]"),
                    format!("expected {d} finite numbers"),
                ));
            }
        }
        Ok(())
    }

    /// The hypersurfaces whose rows the QP uses.
    pub fn hypersurfaces(&self) -> Vec<Hypersurface> {
        self.surfaces.iter().map(|s| s.quadratic.clone()).collect()
    }
}

/// What a training run records besides its result.
pub struct ModelMeta<T> {
    /// Scenario trained on.
    pub scenario: String,
    /// The obstacle type.
    pub obstacle_type: T,
    /// Reference point of the type while training.
    pub reference: Option<[f64; 2]>,
    /// Feature names.
    pub features: Vec<String>,
    /// Label horizon.
    pub horizon: usize,
    /// Seed.
    pub seed: u64,
    /// Gain of the learned rows.
    pub p_h: f64,
}

/// The model file of a training run.
pub fn model_file<T, S>(
    meta: ModelMeta<T>,
    settings: &LearnSettings,
    trained: &Trained<S>,
) -> ModelFile<T> {
    let surfaces = trained
        .active
        .iter()
        .map(|&i| {
            let m = &trained.models[i];
            SurfaceRecord {
                iteration: trained.model_iterations[i],
                support_vectors: m.support_vectors.clone(),
                dual_coef: m.dual_coef.clone(),
                b0: m.b0,
                quadratic: trained.surfaces[i].clone(),
                p_h: meta.p_h,
            }
        })
        .collect();
    ModelFile {
        format: FORMAT.into(),
        scenario: meta.scenario,
        obstacle_type: meta.obstacle_type,
        reference: meta.reference,
        features: meta.features,
        kernel: KernelSpec {
            kind: "poly2".into(),
            k1: settings.svm.k1,
            k2: settings.svm.k2,
        },
        horizon: meta.horizon,
        seed: meta.seed,
        settings: settings.clone(),
        surfaces,
        table: trained.table.clone(),
        evaluation: trained.evaluation.clone(),
        source_name: String::new(),
    }
}
