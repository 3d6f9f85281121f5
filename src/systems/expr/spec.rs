//! The file form of an expression-defined system: every field of a scenario
//! with `system = "expr"` (TOML) or of `feasible.System(...)` (Python, sent
//! as JSON), before any check. [`super::ExprScenario::from_spec`] checks it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::learn::LearnSettings;

/// A number, or an expression text (of the parameters; of `t` too where the
/// field says so).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Value {
    /// A number.
    Number(f64),
    /// An expression.
    Text(String),
}

impl Value {
    /// The expression text of this value (a number printed exactly).
    pub fn text(&self) -> String {
        match self {
            Self::Number(v) => format!("{v:?}"),
            Self::Text(s) => s.clone(),
        }
    }
}

/// Input bounds: a box `lo <= u <= hi`, or a polytope `A u <= b`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum BoundsSpec {
    /// `lo_j <= u_j <= hi_j` (numbers or expressions of the parameters).
    Box {
        /// Lower bounds, one per control.
        lo: Vec<Value>,
        /// Upper bounds, one per control.
        hi: Vec<Value>,
    },
    /// `A u <= b`.
    Polytope {
        /// Rows of `A`, one entry per control each.
        a: Vec<Vec<Value>>,
        /// Right-hand sides, one per row.
        b: Vec<Value>,
    },
}

/// A barrier type: `b(x, t; params) >= 0` is safe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BarrierSpec {
    /// Names of the type's own parameters (a disk: its centre and radius),
    /// given per obstacle.
    #[serde(default)]
    pub parameters: Vec<String>,
    /// `b` as an expression of the states, `t`, the scenario's parameters
    /// and the type's parameters.
    pub b: String,
    /// Class-K gains `p_1..p_m` of `alpha_i(psi) = p_i psi`: exactly one per
    /// order of the relative degree, which is found by AD.
    pub gains: Vec<f64>,
    /// The margin reported as clearance (same sign as `b`; default: `b`).
    #[serde(default)]
    pub clearance: Option<String>,
}

/// One obstacle: a barrier type placed in the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// The barrier type (a key of `barriers`).
    #[serde(rename = "type")]
    pub kind: String,
    /// A name for messages (default: `<type>[<index>]`).
    #[serde(default)]
    pub label: Option<String>,
    /// Values of the type's parameters: numbers, or expressions of `t` and
    /// the scenario's parameters (a moving obstacle).
    #[serde(default)]
    pub params: BTreeMap<String, Value>,
}

/// A relaxed CLF `LfV + LgV u + rate V <= delta`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClfSpec {
    /// `V(x, t) >= 0`.
    #[serde(rename = "V")]
    pub v: String,
    /// Its rate `eps > 0`.
    pub rate: f64,
}

/// Where the objective drives to, so that a run reports arrival.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSpec {
    /// Distance from the goal, an expression of the states (`>= 0`).
    pub distance: String,
    /// A run has arrived once `distance < radius`.
    pub radius: f64,
    /// A speed expression: a run whose speed stays below 0.01 for 10 s away
    /// from the goal has stalled (default: no stall detection).
    #[serde(default)]
    pub speed: Option<String>,
}

/// Training: where states are sampled and what the learned row sees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingSpec {
    /// The barrier type the constraint is learned for (default: the type of
    /// the first obstacle).
    #[serde(default, rename = "type")]
    pub kind: Option<String>,
    /// The obstacles of that type placed while labelling, as indices into
    /// `obstacles` (default: every obstacle of the type).
    #[serde(default)]
    pub obstacles: Option<Vec<usize>>,
    /// Sampling box of each state, `[low, high]` (the band).
    pub band: Vec<[f64; 2]>,
    /// Generalization box of each state (default: the band).
    #[serde(default)]
    pub generalization: Option<Vec<[f64; 2]>>,
    /// Label horizon: QPs in a row that must stay feasible.
    pub horizon: usize,
    /// Admissibility conditions beyond the barriers: expressions of the
    /// states, the scenario's parameters and `t`, each `>= 0` at a sampled
    /// state that counts (default: none). A state that fails one is labelled
    /// 0 (not admissible), like a state inside an obstacle.
    #[serde(default)]
    pub admissible: Option<Vec<String>>,
    /// Features `z = φ(x, t)` of the learned row, expressions of the states,
    /// `t`, the scenario's and the type's parameters (default: each state
    /// scaled to `[-1, 1]` over the band).
    #[serde(default)]
    pub features: Option<Vec<String>>,
    /// Names of the features (the model file's `features`; default: the
    /// feature texts).
    #[serde(default)]
    pub feature_names: Option<Vec<String>>,
}

/// A whole expression-defined scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemSpec {
    /// The scenario's name.
    pub name: String,
    /// Names of the states, in order.
    pub states: Vec<String>,
    /// Names of the controls, in order.
    pub controls: Vec<String>,
    /// Named numbers usable in every expression.
    #[serde(default)]
    pub parameters: BTreeMap<String, f64>,
    /// Drift `f(x, t)`, one expression per state.
    pub f: Vec<String>,
    /// Actuation `g(x, t)`, one row per state of one expression per control.
    pub g: Vec<Vec<String>>,
    /// Zero-order-hold step (s).
    pub dt: f64,
    /// Length of a closed-loop run (s).
    pub t_f: f64,
    /// Start state of a run.
    pub start: Vec<f64>,
    /// Input bounds.
    pub bounds: BoundsSpec,
    /// Control weights `w_j` of the cost (default: 1 each).
    #[serde(default)]
    pub control_weight: Option<Vec<Value>>,
    /// Weight of each CLF relaxation `delta^2` (default: 1).
    #[serde(default)]
    pub delta_weight: Option<f64>,
    /// Barrier types by name.
    pub barriers: BTreeMap<String, BarrierSpec>,
    /// The scene.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// Relaxed CLFs of the objective.
    #[serde(default)]
    pub clf: Vec<ClfSpec>,
    /// Reference control `u_ref(x, t)`, one expression per control: the QP
    /// minimises `|u - u_ref|^2_W`.
    #[serde(default)]
    pub reference: Option<Vec<String>>,
    /// The goal (arrival).
    #[serde(default)]
    pub goal: Option<GoalSpec>,
    /// Gain `p_H` of learned rows (default: 1).
    #[serde(default)]
    pub p_h: Option<f64>,
    /// Sampling and features of the learned constraint.
    #[serde(default)]
    pub training: Option<TrainingSpec>,
    /// Which closed-loop controller runs it (`[closed_loop] controller`).
    #[serde(default)]
    pub closed_loop: crate::scenario::ClosedLoopTable,
    /// Feedback-training settings (default: the method's).
    #[serde(default)]
    pub learning: Option<LearnSettings>,
}
