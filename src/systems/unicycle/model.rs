//! Robot model files ([`crate::learn::model::ModelFile`] with the robot's
//! obstacle type) and the bridge from a scenario's `[training]` table to the
//! generic feedback loop.

use crate::learn::LearnSettings;
use crate::learn::feedback::Positives;
use crate::learn::feedback::Trained;
use crate::learn::model::{ModelError, ModelFile, ModelMeta, model_file, read_text};
use crate::learn::settings::Combine;
use crate::scenario::ScenarioError;
use crate::systems::model_system;
use crate::systems::unicycle::dynamics::RobotState;
use crate::systems::unicycle::features::RobotFeatures;
use crate::systems::unicycle::features::learned_row;
use crate::systems::unicycle::learning::RobotLearning;
use crate::systems::unicycle::obstacle::RobotObstacle;
use crate::systems::unicycle::run::TypeConstraint;
use crate::systems::unicycle::scenario::{ObstacleType, Scenario, type_disks_at};

/// A robot model file: the obstacle type is its disks.
pub type RobotModel = ModelFile<ObstacleType>;

/// Feature names of the other systems' models, for a helpful message.
/// Loads a robot model, with a plain message when the file is another system's.
pub fn load_model(path: &str, needed: &str) -> Result<RobotModel, ModelError> {
    let text = read_text(path)?;
    if let Ok(value) = serde_json::from_str::<serde_json::Value>(&text)
        && let Some(entry) = model_system(&value)
        && entry.key != super::system::ENTRY.key
    {
        return Err(ModelError::WrongKind {
            path: path.to_owned(),
            what: entry.model_what.to_owned(),
            needed: needed.to_owned(),
        });
    }
    let model = RobotModel::from_json(&text, path)?;
    if RobotFeatures::from_names(&model.features).is_none() {
        return Err(ModelError::Invalid {
            path: path.to_owned(),
            field: "features".into(),
            message: format!(
                "{:?}, expected one of {:?}",
                model.features,
                RobotFeatures::ALL.map(|m| m.names())
            ),
        });
    }
    if model.obstacle_type.disks.is_empty() {
        return Err(ModelError::Invalid {
            path: path.to_owned(),
            field: "type.disks".into(),
            message: "[], expected at least one disk".into(),
        });
    }
    for (k, d) in model.obstacle_type.disks.iter().enumerate() {
        let bad = |field: String, message: String| ModelError::Invalid {
            path: path.to_owned(),
            field,
            message,
        };
        for (i, v) in d.offset.iter().enumerate() {
            if !v.is_finite() {
                return Err(bad(
                    format!("type.disks[{k}].offset[{i}]"),
                    format!("{v}, expected a finite number"),
                ));
            }
        }
        if !(d.radius.is_finite() && d.radius > 0.0) {
            return Err(bad(
                format!("type.disks[{k}].radius"),
                format!("{}, expected a positive number", d.radius),
            ));
        }
    }
    Ok(model)
}

/// The features of a loaded robot model.
pub fn model_features(model: &RobotModel) -> RobotFeatures {
    RobotFeatures::from_names(&model.features).unwrap_or_default()
}

/// The constraint of `model` for `scenario`: matched by type geometry (same disks).
pub fn constraint_for(
    model: &RobotModel,
    scenario: &Scenario,
) -> Result<TypeConstraint, ModelError> {
    let index = scenario
        .types
        .iter()
        .position(|t| t.disks == model.obstacle_type.disks)
        .ok_or_else(|| ModelError::Invalid {
            path: model.name().to_owned(),
            field: "type".into(),
            message: format!(
                "the model's type `{}` ({} disks, trained on scenario `{}`) matches no type of scenario `{}` (same disks expected)",
                model.obstacle_type.name,
                model.obstacle_type.disks.len(),
                model.scenario,
                scenario.name
            ),
        })?;
    Ok(TypeConstraint {
        features: model_features(model),
        type_index: index,
        surfaces: model.hypersurfaces(),
    })
}

/// The learned rows `a · u + c >= 0` of `model` at robot state `s` (`x, y, θ,
/// v`) for an obstacle of the model's type placed at `at`, one per surface,
/// each with its `H(z)`: what to add to one's own QP (hard while `H >= 0`;
/// `docs/method.md`, sections 8.6 and 8.7). Uses each surface's `p_h`.
///
/// ```no_run
/// use feasible::scenario::Model;
/// use feasible::systems::unicycle::model::learned_rows_at;
/// use feasible::systems::unicycle::scenario::ObstacleType;
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let loaded = Model::load("regular.json")?;
/// let model = loaded.file::<ObstacleType>().ok_or("not a robot model")?;
/// for (row, h) in learned_rows_at(model, [32.0, 25.0], &[20.0, 30.0, 0.3, 1.5]) {
///     println!("H = {h:.4}: {:.4} u1 + {:.4} u2 + {:.4} >= 0", row.a[0], row.a[1], row.c);
/// }
/// # Ok(())
/// # }
/// ```
pub fn learned_rows_at(
    model: &RobotModel,
    at: [f64; 2],
    s: &RobotState,
) -> Vec<(crate::core::barrier::Row<2>, f64)> {
    let obstacle = RobotObstacle::new(at, type_disks_at(&model.obstacle_type, at), 0);
    let features = model_features(model);
    model
        .surfaces
        .iter()
        .map(|surface| learned_row(&surface.quadratic, features, s, &obstacle, surface.p_h))
        .collect()
}

/// Obstacles of `scenario` that get no learned row from `constraints`
/// (their type has none), one message each.
pub fn uncovered(scenario: &Scenario, constraints: &[TypeConstraint]) -> Vec<String> {
    scenario
        .obstacles
        .iter()
        .filter(|o| {
            scenario
                .type_index(&o.type_name)
                .is_none_or(|t| !constraints.iter().any(|c| c.type_index == t))
        })
        .map(|o| {
            format!(
                "obstacle `{}` (type `{}`) gets no learned row: the model is for another type",
                o.label, o.type_name
            )
        })
        .collect()
}

/// The learning problem and settings of `scenario.training`.
pub fn training_setup(
    scenario: &Scenario,
) -> Result<(RobotLearning, LearnSettings), ScenarioError> {
    let setting = RobotLearning::from_scenario(scenario, None)?;
    let learn = scenario
        .learn_settings()
        .unwrap_or_else(LearnSettings::table_one);
    Ok((setting, learn))
}

/// The learning settings `learn` of `scenario` (from [`training_setup`])
/// for a run with `features`: unchanged when the file sets
/// `[training.learning]` or the horizon is 1; otherwise oriented features
/// learn their first fit from the viability oracle, weigh the feasible class
/// twice in the SVM and stop at `eps = 1e-4` (`docs/method.md`, section
/// 9.1). Measured on robot-irregular, training seeds 1–3: coverage 0.82 →
/// 0.90, generalization `H >= 0` 0.985–0.990 → 0.999–1.000, in-band rate at
/// most 6.4e-5 on 158k states, at the training time of the unweighted
/// oracle labels (0.86–0.89 coverage). The paper's
/// features keep the paper's labels: with the oracle's their rate rose on
/// two of three seeds (to 0.0024 and 4.1e-4). The quartic oriented features
/// add one surface refitted each iteration against the states outside the
/// current set (replace, outside share 0.5), with a quarter of its feasible
/// class from the generalization band (share 0.25): coverage 0.957–0.960 at
/// in-band rates of 1.2e-5 to 4.2e-5, generalization `H >= 0` 0.9992–0.9997
/// (0.9813 on seed 3 without the far states).
pub fn settings_for_features(
    scenario: &Scenario,
    features: RobotFeatures,
    mut learn: LearnSettings,
) -> LearnSettings {
    let explicit = scenario
        .training
        .as_ref()
        .is_some_and(|t| t.learning.is_some());
    let horizon = scenario.training.as_ref().map_or(1, |t| t.horizon);
    let oriented = matches!(
        features,
        RobotFeatures::Oriented | RobotFeatures::OrientedQuartic
    );
    if !explicit && horizon > 1 && oriented {
        learn.positives = Positives::Viable;
        learn.svm.positive_weight = 2.0;
        learn.eps = 1e-4;
        // One quartic surface, refitted against what it replaces: joined, the
        // rows of two quartic surfaces conflict; far states keep the quartic
        // from bending negative outside the band (docs/method.md, section 9.1).
        if features == RobotFeatures::OrientedQuartic {
            learn.combine = Combine::Replace;
            learn.outside_negative_share = 0.5;
            learn.generalization_positive_share = 0.25;
        }
    }
    learn
}

/// The model file of a training run on `scenario`.
pub fn robot_model_file(
    scenario: &Scenario,
    setting: &RobotLearning,
    learn: &LearnSettings,
    trained: &Trained<[f64; 4]>,
    seed: u64,
) -> RobotModel {
    let obstacle_type = scenario.types[setting.obstacle().type_index].clone();
    model_file(
        ModelMeta {
            scenario: scenario.name.clone(),
            obstacle_type,
            reference: Some(setting.reference),
            features: setting
                .features
                .names()
                .iter()
                .map(|s| (*s).to_owned())
                .collect(),
            horizon: setting.horizon,
            seed,
            p_h: scenario.gains.p_h,
        },
        learn,
        trained,
    )
}

/// The constraint of a training run, for the closed loop of the same scenario.
pub fn trained_constraint(setting: &RobotLearning, trained: &Trained<[f64; 4]>) -> TypeConstraint {
    TypeConstraint {
        type_index: setting.obstacle().type_index,
        surfaces: trained.final_surfaces(),
        features: setting.features,
    }
}
