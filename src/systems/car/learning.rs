//! Learning for the moving type (paper §IV and §V-B; `docs/method.md`,
//! section 8) as a [`LearningProblem`]: a sampled situation
//! `(x - xo, y_ego, θ, v, v_o)` places the other car at the origin of its
//! lane moving along it at `v_o`; the label runs the closed loop for `N`
//! steps with the other car keeping its velocity. Also the car's model file.

use std::borrow::Cow;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::core::learned::Hypersurface;
use crate::learn::feedback::{Combine, IterationRow, LearnSettings, Trained};
use crate::learn::metrics::Evaluation;
use crate::learn::model::{ModelError, ModelFile, ModelMeta, SurfaceRecord, model_file, read_text};
use crate::learn::problem::{LearningProblem, Region, Situation};
use crate::systems::car::features::FEATURES;
use crate::systems::car::features::{CarFeatures, MovingDisk};
use crate::systems::car::plant::CarPlant;
use crate::systems::car::rows::ConstantVelocity;
use crate::systems::car::scenario::DrivingScenario;
use crate::systems::unicycle::learning::uniform;
use crate::systems::{model_file_features, model_system};

/// A sampled situation: `(x - xo, y_ego, θ, v, v_o)`.
pub type Situation5 = [f64; FEATURES];

/// The moving type with its sampling bands.
#[derive(Clone, Debug)]
pub struct CarLearning {
    plant: CarPlant,
    scenario: DrivingScenario,
}

impl CarLearning {
    /// The learning problem of `scenario` (labelling plant: no closed-loop relaxation).
    pub fn new(scenario: &DrivingScenario) -> Self {
        Self {
            plant: CarPlant::new(scenario, false),
            scenario: scenario.clone(),
        }
    }

    /// The other car of situation `z`, at the origin of its lane.
    pub fn other_of(&self, z: &Situation5) -> MovingDisk {
        MovingDisk {
            motion: ConstantVelocity {
                start: [0.0, self.scenario.other.start[1]],
                velocity: [z[4], 0.0],
            },
            safe_distance: self.scenario.other.safe_distance,
        }
    }
}

impl LearningProblem<4, 2> for CarLearning {
    type Plant = CarPlant;
    type Sample = Situation5;

    fn plant(&self) -> &CarPlant {
        &self.plant
    }
    fn features(&self) -> &CarFeatures {
        &self.scenario.training.features
    }
    fn goal(&self) -> &() {
        &()
    }
    fn horizon(&self) -> usize {
        self.scenario.training.horizon
    }
    fn sample_names(&self) -> Vec<String> {
        ["gap", "y", "theta", "v", "v_other"]
            .map(String::from)
            .to_vec()
    }
    fn sample_from(&self, values: &[f64]) -> Option<Situation5> {
        values.try_into().ok()
    }
    fn sample_values(&self, s: &Situation5) -> Vec<f64> {
        s.to_vec()
    }
    fn draw<R: Rng>(&self, rng: &mut R, region: Region) -> Situation5 {
        let t = &self.scenario.training;
        let dx = match region {
            Region::Band => t.dx,
            Region::Generalization => t.generalization_dx,
        };
        let gap = uniform(rng, dx);
        let y = uniform(rng, t.y);
        let theta = uniform(rng, t.theta);
        let v = uniform(rng, t.speed);
        let rel = uniform(
            rng,
            [t.relative_speed[0].min(v), t.relative_speed[1].min(v)],
        );
        [gap, y, theta, v, v - rel]
    }
    fn situation(&self, z: &Situation5) -> Situation<'_, 4, MovingDisk> {
        Situation {
            x: [z[0], z[1], z[2], z[3]],
            t: 0.0,
            obstacles: Cow::Owned(vec![self.other_of(z)]),
        }
    }
}

/// The moving type of a car model: the other car's safe distance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarType {
    /// Name.
    pub name: String,
    /// Safe distance `r` of its disk.
    pub safe_distance: f64,
}

/// A car model file.
pub type CarModel = ModelFile<CarType>;

/// The model file of a training run on `scenario`.
pub fn car_model_file(
    scenario: &DrivingScenario,
    learn: &LearnSettings,
    trained: &Trained<Situation5>,
    seed: u64,
) -> CarModel {
    model_file(
        ModelMeta {
            scenario: scenario.name.clone(),
            obstacle_type: CarType {
                name: "other car".into(),
                safe_distance: scenario.other.safe_distance,
            },
            reference: None,
            features: scenario
                .training
                .features
                .names()
                .iter()
                .map(|s| (*s).to_owned())
                .collect(),
            horizon: scenario.training.horizon,
            seed,
            p_h: scenario.gains.p_h,
        },
        learn,
        trained,
    )
}

/// Model files written before the generic model format: the hypersurfaces
/// without their support vectors, a single `surface` in the oldest ones.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LegacyCarModel {
    scenario: String,
    features: Vec<String>,
    horizon: usize,
    kernel: [f64; 2],
    #[serde(default)]
    feature_scale: Option<Vec<f64>>,
    seed: u64,
    #[serde(default)]
    combine: Option<Combine>,
    #[serde(default)]
    surface: Option<Hypersurface>,
    #[serde(default)]
    surfaces: Option<Vec<Hypersurface>>,
    table: Vec<IterationRow>,
    evaluation: Evaluation,
}

/// Loads a car model: the current format, or one written before it.
pub fn load_car_model(path: &str, needed: &str) -> Result<CarModel, ModelError> {
    let text = read_text(path)?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| ModelError::Parse {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    let features = model_file_features(&value);
    if CarFeatures::from_names(&features).is_none() {
        let what = match model_system(&value) {
            Some(entry) => entry.model_what.to_owned(),
            None => format!("not an overtaking model (features {features:?})"),
        };
        return Err(ModelError::WrongKind {
            path: path.to_owned(),
            what,
            needed: needed.to_owned(),
        });
    }
    if value.get("format").is_some() {
        return CarModel::from_json(&text, path);
    }
    let old: LegacyCarModel = serde_json::from_value(value).map_err(|e| ModelError::Parse {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    let invalid = |message: &str| ModelError::Invalid {
        path: path.to_owned(),
        field: "surfaces".into(),
        message: message.into(),
    };
    let surfaces = match (old.surface, old.surfaces) {
        (Some(one), None) => vec![one],
        (None, Some(list)) if !list.is_empty() => list,
        (None, Some(_)) => return Err(invalid("[], expected at least one surface")),
        (None, None) => return Err(invalid("missing: either `surfaces` or `surface`")),
        (Some(_), Some(_)) => return Err(invalid("both `surface` and `surfaces`")),
    };
    let settings = LearnSettings {
        combine: old.combine.unwrap_or(Combine::Replace),
        feature_scale: old.feature_scale.filter(|s| s.iter().any(|v| *v != 1.0)),
        svm: crate::learn::svm::SvmParams {
            k1: old.kernel[0],
            k2: old.kernel[1],
            ..crate::learn::svm::SvmParams::default()
        },
        ..LearnSettings::table_one()
    };
    let model = ModelFile {
        format: crate::learn::model::FORMAT.into(),
        scenario: old.scenario,
        obstacle_type: CarType {
            name: "other car".into(),
            safe_distance: 3.0,
        },
        reference: None,
        features: old.features,
        kernel: crate::learn::model::KernelSpec {
            kind: "poly2".into(),
            k1: old.kernel[0],
            k2: old.kernel[1],
        },
        horizon: old.horizon,
        seed: old.seed,
        settings,
        surfaces: surfaces
            .into_iter()
            .map(|quadratic| SurfaceRecord {
                iteration: 0,
                support_vectors: Vec::new(),
                dual_coef: Vec::new(),
                b0: 0.0,
                quadratic,
                p_h: 1.0,
            })
            .collect(),
        table: old.table,
        evaluation: old.evaluation,
        source_name: path.to_owned(),
    };
    // Round-trip through the current format's checks.
    let json = model.to_json()?;
    CarModel::from_json(&json, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::systems::car::features::CAR_FEATURE_NAMES;

    fn legacy(surfaces: serde_json::Value) -> String {
        let m = serde_json::json!({"count": 0, "of": 1, "value": 0.0});
        serde_json::json!({
            "scenario": "overtaking",
            "features": CAR_FEATURE_NAMES,
            "horizon": 30,
            "kernel": [0.9, 0.4],
            "seed": 1,
            "combine": "join",
            "surfaces": surfaces,
            "table": [],
            "evaluation": {"in_band_rate": m, "generalization_rate": m,
                "generalization_h_nonnegative": m, "coverage": m},
        })
        .to_string()
    }

    fn surface(c: f64) -> serde_json::Value {
        serde_json::json!({"Q": vec![vec![0.0; 5]; 5], "q": [0.0, -1.0, 0.0, 0.0, 0.0], "c": c})
    }

    /// Files written before the generic format load (a list of surfaces or the
    /// oldest single `surface`); neither, both, an empty list or a non-finite
    /// coefficient is rejected, naming the field; a robot model gets a plain message.
    #[test]
    fn legacy_model_files_load() {
        let dir = tempfile::tempdir().unwrap();
        let path = |name: &str, text: &str| {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            p.display().to_string()
        };
        let two = path(
            "two.json",
            &legacy(serde_json::json!([surface(1.0), surface(2.0)])),
        );
        let m = load_car_model(&two, "needs").unwrap();
        assert_eq!(m.hypersurfaces().len(), 2);
        assert_eq!(m.settings.combine, Combine::Join);
        let mut v: serde_json::Value =
            serde_json::from_str(&legacy(serde_json::json!([]))).unwrap();
        let empty = path("empty.json", &v.to_string());
        assert!(
            load_car_model(&empty, "needs")
                .unwrap_err()
                .to_string()
                .contains("surfaces")
        );
        let obj = v.as_object_mut().unwrap();
        obj.remove("surfaces");
        obj.insert("surface".into(), surface(3.0));
        let one = path("one.json", &v.to_string());
        assert_eq!(
            load_car_model(&one, "needs").unwrap().hypersurfaces().len(),
            1
        );
        let inf = path(
            "inf.json",
            &legacy(serde_json::json!([surface(1.0)])).replace("\"c\":1.0", "\"c\":1e999"),
        );
        assert!(load_car_model(&inf, "needs").is_err());
        let robot = path("robot.json", r#"{"features": ["dx", "dy", "theta", "v"]}"#);
        let err = load_car_model(&robot, "overtaking needs a car model")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("robot model") && err.contains("overtaking needs a car model"),
            "{err}"
        );
    }
}
