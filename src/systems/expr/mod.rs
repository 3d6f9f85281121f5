//! Systems defined by expressions: a user's own control-affine system
//! `dx/dt = f(x) + g(x) u` (paper eq. "affine"), its barrier types and
//! obstacles, CLFs or a reference control, input bounds, goal and learning
//! settings, all stated as data — a scenario file with `system = "expr"`
//! (`scenarios/double_integrator.toml`, `scenarios/acc_expr.toml`) or
//! `feasible.System(...)` in Python — and compiled once into
//! [`crate::core::expr::Expr`] programs.
//!
//! The compiled parts implement the core traits ([`model`]): the dynamics
//! are a [`crate::core::system::ControlAffine`], each obstacle a
//! [`crate::core::barrier::Hocbf`] whose rows (paper eq. "constraint") come
//! from nested dual numbers exactly as for the built-in systems, the
//! objective a [`crate::core::composed::ComposedPlant`]'s relaxed CLFs
//! (eq. "clf") and reference control, and learning a
//! [`crate::learn::problem::BoxLearning`] over the band box. The state and
//! control counts are compile-time constants of the hot path, so a file's
//! counts are matched against [`SUPPORTED_STATES`] × [`SUPPORTED_CONTROLS`]
//! once, when it is loaded.
//!
//! Checks ([`ExprScenario::from_spec`]) name the field and, for an
//! expression, the column: syntax, unknown symbols, counts and shapes, values
//! that are not finite at sampled states, the relative degree of every
//! barrier (found by AD on sampled states; an error when the control never
//! appears up to degree 4 or appears at different degrees), gains that do
//! not match it, and CLFs whose row has no control term.

mod bench;
mod figures;
pub mod model;
mod ops;
pub mod spec;
pub mod system;
#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::core::barrier::{Hocbf, MAX_RELATIVE_DEGREE};
use crate::core::clf::clf_row;
use crate::core::composed::{ComposedPlant, ReferenceControl};
use crate::core::controller::{CbfQpSettings, InputBounds};
use crate::core::expr::{Binding, Expr, ExprVector, MAX_STACK, Scope};
use crate::core::learned::MAX_FEATURES;
use crate::core::system::ControlAffine;
use crate::learn::model::MAX_P_H;
use crate::learn::problem::{BoxLearning, LearningProblem, SampleCondition};
use crate::scenario::{Checker, ScenarioError, checker};
use crate::systems::parse_toml;

use model::{
    ExprBarrier, ExprClf, ExprDynamics, ExprFeatures, ExprGoal, ExprLearning, ExprPlant,
    ExprReference,
};
pub use ops::{ExprOps, ExprType};
pub use spec::SystemSpec;

/// State counts an expression-defined system may have.
pub const SUPPORTED_STATES: &[usize] = &[1, 2, 3, 4, 5, 6, 7, 8, 10, 12];
/// Control counts an expression-defined system may have.
pub const SUPPORTED_CONTROLS: &[usize] = &[1, 2, 3, 4];
// The input buffer of the compiled vector field holds the most states and controls.
const _: () = assert!(
    SUPPORTED_STATES[SUPPORTED_STATES.len() - 1] + SUPPORTED_CONTROLS[SUPPORTED_CONTROLS.len() - 1]
        <= model::MAX_INPUTS
);
/// States drawn from the band (or about the start) to check values and degrees.
pub const CHECK_STATES: usize = 64;

/// A checked expression-defined scenario: its file form and the compiled
/// system behind [`ExprOps`].
#[derive(Debug)]
pub struct ExprScenario {
    /// The file form, as given.
    pub spec: SystemSpec,
    /// The compiled system.
    pub ops: Box<dyn ExprOps>,
}

impl ExprScenario {
    /// Parses scenario TOML (`source_name` names it in errors) and checks it.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, ScenarioError> {
        Self::from_spec(parse_toml(text, source_name)?, source_name)
    }

    /// Checks `spec` and compiles it.
    pub fn from_spec(spec: SystemSpec, source_name: &str) -> Result<Self, ScenarioError> {
        let ck = checker(source_name);
        let (n, m) = (spec.states.len(), spec.controls.len());
        let supported = |list: &[usize]| {
            list.iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        };
        if !SUPPORTED_STATES.contains(&n) {
            return Err(ck.invalid(
                "states",
                format!("{n} states"),
                &format!("a state count among {}", supported(SUPPORTED_STATES)),
            ));
        }
        if !SUPPORTED_CONTROLS.contains(&m) {
            return Err(ck.invalid(
                "controls",
                format!("{m} controls"),
                &format!("a control count among {}", supported(SUPPORTED_CONTROLS)),
            ));
        }
        let ops = dispatch(&spec, &ck, n, m)?;
        Ok(Self { spec, ops })
    }
}

/// The compiled system for the counts `(n, m)`: the one place where the
/// run-time counts become compile-time constants.
fn dispatch(
    spec: &SystemSpec,
    ck: &Checker<'_>,
    n: usize,
    m: usize,
) -> Result<Box<dyn ExprOps>, ScenarioError> {
    macro_rules! controls {
        ($nn:literal) => {
            if m == 1 {
                return Ok(Box::new(Compiled::<$nn, 1>::new(spec, ck)?));
            }
            if m == 2 {
                return Ok(Box::new(Compiled::<$nn, 2>::new(spec, ck)?));
            }
            if m == 3 {
                return Ok(Box::new(Compiled::<$nn, 3>::new(spec, ck)?));
            }
            if m == 4 {
                return Ok(Box::new(Compiled::<$nn, 4>::new(spec, ck)?));
            }
        };
    }
    macro_rules! states {
        ($($nn:literal)*) => {
            $(if n == $nn {
                controls!($nn);
            })*
        };
    }
    states!(1 2 3 4 5 6 7 8 10 12);
    Err(ck.invalid(
        "states",
        format!("{n} states and {m} controls"),
        "supported counts",
    ))
}

/// The compiled system with the counts `N`, `M` fixed by the caller
/// (benchmarks and tests that need the typed plant).
pub(crate) fn compile_typed<const N: usize, const M: usize>(
    spec: &SystemSpec,
    source_name: &str,
) -> Result<Compiled<N, M>, ScenarioError> {
    let ck = checker(source_name);
    if spec.states.len() != N || spec.controls.len() != M {
        return Err(ck.invalid(
            "states",
            format!(
                "{} states and {} controls",
                spec.states.len(),
                spec.controls.len()
            ),
            &format!("{N} states and {M} controls"),
        ));
    }
    Compiled::new(spec, &ck)
}

/// The learned constraint's setup: its barrier type and learning problem.
#[derive(Clone)]
pub(crate) struct Training<const N: usize, const M: usize> {
    /// The barrier type's name.
    pub kind_name: String,
    /// The barrier type's index.
    pub kind: usize,
    /// The admissibility conditions (`training.admissible`), each `>= 0`.
    pub conditions: Vec<Expr>,
    /// The learning problem (band, generalization, horizon, features, the type's obstacles).
    pub problem: ExprLearning<N, M>,
}

/// A compiled expression-defined system with `N` states and `M` controls.
#[derive(Clone)]
pub(crate) struct Compiled<const N: usize, const M: usize> {
    /// The scenario's name.
    pub name: String,
    /// The plant of closed-loop runs.
    pub plant: ExprPlant<N, M>,
    /// The scene.
    pub obstacles: Vec<Hocbf<ExprBarrier>>,
    /// Obstacle names for messages.
    pub obstacle_labels: Vec<String>,
    /// The goal.
    pub goal: ExprGoal,
    /// Arrival radius (0 without a goal).
    pub arrival_radius: f64,
    /// Speed for stall detection.
    pub speed: Option<Expr>,
    /// Start state.
    pub start: [f64; N],
    /// Run length.
    pub t_f: f64,
    /// Learned-constraint setup, if the scenario has a `[training]` table.
    pub training: Option<Training<N, M>>,
    /// Feature names (the model file's `features`).
    pub feature_names: Vec<String>,
    /// Feedback-training settings.
    pub learning: crate::learn::LearnSettings,
}

impl<const N: usize, const M: usize> std::fmt::Debug for Compiled<N, M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Compiled")
            .field("name", &self.name)
            .field("states", &N)
            .field("controls", &M)
            .field("obstacles", &self.obstacle_labels)
            .field("features", &self.feature_names)
            .finish_non_exhaustive()
    }
}

/// Is `name` an identifier of the expression language?
fn identifier(name: &str) -> bool {
    let mut chars = name.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// The scope of the bindings `parts`, in order.
fn scope<'a>(parts: &[&[(&'a str, Binding<'a>)]]) -> Scope<'a> {
    Scope {
        names: parts.iter().flat_map(|p| p.iter().copied()).collect(),
    }
}

/// Compiles `text` in `scope`, the error naming `field`.
fn compile(
    text: &str,
    scope: &Scope<'_>,
    field: &str,
    ck: &Checker<'_>,
) -> Result<Expr, ScenarioError> {
    Expr::compile(text, scope, field).map_err(|e| ScenarioError::Expression {
        source_name: ck.source_name.to_owned(),
        message: e.to_string(),
    })
}

/// A constant of the parameters (bounds, weights), the error naming `field`.
fn constant(
    v: &spec::Value,
    params: &Scope<'_>,
    field: &str,
    ck: &Checker<'_>,
) -> Result<f64, ScenarioError> {
    let value = match v {
        spec::Value::Number(x) => *x,
        spec::Value::Text(text) => {
            let e = compile(text, params, field, ck)?;
            e.constant().ok_or_else(|| {
                ck.invalid(
                    field,
                    format!("{text:?}"),
                    "a constant: numbers and parameters only",
                )
            })?
        }
    };
    ck.finite(field, value)?;
    Ok(value)
}

impl<const N: usize, const M: usize> Compiled<N, M> {
    fn new(spec: &SystemSpec, ck: &Checker<'_>) -> Result<Self, ScenarioError> {
        if spec.name.trim().is_empty() {
            return Err(ck.invalid("name", "\"\"", "a non-empty name"));
        }
        // Names: states, controls and parameters, each an identifier, all distinct.
        let mut seen: BTreeMap<String, String> = BTreeMap::new();
        let mut claim = |name: &'_ str, field: String| -> Result<(), ScenarioError> {
            if !identifier(name) {
                return Err(ck.invalid(
                    &field,
                    format!("{name:?}"),
                    "a name of letters, digits and `_`, not starting with a digit",
                ));
            }
            if name == "t" {
                return Err(ck.invalid(&field, "\"t\"", "a name other than `t` (time)"));
            }
            if let Some(other) = seen.get(name) {
                return Err(ck.invalid(
                    &field,
                    format!("{name:?}"),
                    &format!("a name not already used by `{other}`"),
                ));
            }
            seen.insert(name.to_owned(), field);
            Ok(())
        };
        for (i, s) in spec.states.iter().enumerate() {
            claim(s, format!("states[{i}]"))?;
        }
        for (j, c) in spec.controls.iter().enumerate() {
            claim(c, format!("controls[{j}]"))?;
        }
        for (p, v) in &spec.parameters {
            claim(p, format!("parameters.{p}"))?;
            ck.finite(&format!("parameters.{p}"), *v)?;
        }
        for (kind, b) in &spec.barriers {
            for p in &b.parameters {
                if !identifier(p)
                    || p == "t"
                    || spec.states.contains(p)
                    || spec.parameters.contains_key(p)
                    || spec.controls.contains(p)
                {
                    return Err(ck.invalid(
                        &format!("barriers.{kind}.parameters"),
                        format!("{p:?}"),
                        "a name of letters, digits and `_` used by no state, control or parameter",
                    ));
                }
            }
        }
        let params: Vec<(&str, Binding<'_>)> = spec
            .parameters
            .iter()
            .map(|(k, v)| (k.as_str(), Binding::Value(*v)))
            .collect();
        let states: Vec<(&str, Binding<'_>)> = spec
            .states
            .iter()
            .enumerate()
            .map(|(i, s)| (s.as_str(), Binding::State(i)))
            .collect();
        let time = [("t", Binding::Time)];
        let const_scope = scope(&[&params]);
        // Dynamics: f of N, g of N x M, of the states and parameters.
        if spec.f.len() != N {
            return Err(ck.invalid(
                "f",
                format!("{} expressions", spec.f.len()),
                &format!("one expression per state ({N})"),
            ));
        }
        if spec.g.len() != N {
            return Err(ck.invalid(
                "g",
                format!("{} rows", spec.g.len()),
                &format!("one row per state ({N}), each of one expression per control ({M})"),
            ));
        }
        // f and g: of the states, parameters and time (a time-varying plant).
        let time_scope = scope(&[&states, &params, &time]);
        let entry = |text: &str, field: String| compile(text, &time_scope, &field, ck);
        // The goal's distance and speed: of the states (arrival is a place).
        let dyn_scope = scope(&[&states, &params]);
        let mut f = Vec::with_capacity(N);
        for (i, text) in spec.f.iter().enumerate() {
            f.push(entry(text, format!("f[{i}]"))?);
        }
        let mut g = Vec::with_capacity(N * M);
        for (i, row) in spec.g.iter().enumerate() {
            if row.len() != M {
                return Err(ck.invalid(
                    &format!("g[{i}]"),
                    format!("{} expressions", row.len()),
                    &format!("one expression per control ({M})"),
                ));
            }
            for (j, text) in row.iter().enumerate() {
                g.push(entry(text, format!("g[{i}][{j}]"))?);
            }
        }
        let field = ExprVector::affine_field(&f, &g, M).ok_or_else(|| {
            ck.invalid(
                "f",
                format!("{:?}", spec.f),
                &format!("f + g u within {MAX_STACK} stack slots per entry"),
            )
        })?;
        let system = ExprDynamics::<N, M> {
            states: spec.states.clone().into(),
            controls: spec.controls.clone().into(),
            f: f.into(),
            g: g.into(),
            field: Arc::new(field),
        };

        // Time, start, bounds, weights.
        ck.positive("dt", spec.dt)?;
        ck.non_negative("t_f", spec.t_f)?;
        ck.steps(spec.dt, spec.t_f)?;
        if spec.start.len() != N {
            return Err(ck.invalid(
                "start",
                format!("{} numbers", spec.start.len()),
                &format!("one number per state ({N})"),
            ));
        }
        for (i, v) in spec.start.iter().enumerate() {
            ck.finite(&format!("start[{i}]"), *v)?;
        }
        let start: [f64; N] = std::array::from_fn(|i| spec.start[i]);
        let bounds = match &spec.bounds {
            spec::BoundsSpec::Box { lo, hi } => {
                if lo.len() != M || hi.len() != M {
                    return Err(ck.invalid(
                        "bounds",
                        format!("{} lower and {} upper bounds", lo.len(), hi.len()),
                        &format!("one of each per control ({M})"),
                    ));
                }
                let mut l = [0.0; M];
                let mut h = [0.0; M];
                for j in 0..M {
                    l[j] = constant(&lo[j], &const_scope, &format!("bounds.lo[{j}]"), ck)?;
                    h[j] = constant(&hi[j], &const_scope, &format!("bounds.hi[{j}]"), ck)?;
                    if l[j] > h[j] {
                        return Err(ck.invalid(
                            &format!("bounds.lo[{j}]"),
                            l[j],
                            &format!("at most bounds.hi[{j}] = {}", h[j]),
                        ));
                    }
                }
                InputBounds::Box { lo: l, hi: h }
            }
            spec::BoundsSpec::Polytope { a, b } => {
                if a.len() != b.len() || a.is_empty() {
                    return Err(ck.invalid(
                        "bounds",
                        format!("{} rows of a and {} entries of b", a.len(), b.len()),
                        "as many rows of `a` as entries of `b`, at least one",
                    ));
                }
                let mut rows = Vec::with_capacity(a.len());
                for (r, row) in a.iter().enumerate() {
                    if row.len() != M {
                        return Err(ck.invalid(
                            &format!("bounds.a[{r}]"),
                            format!("{} entries", row.len()),
                            &format!("one entry per control ({M})"),
                        ));
                    }
                    let mut out = [0.0; M];
                    for j in 0..M {
                        out[j] =
                            constant(&row[j], &const_scope, &format!("bounds.a[{r}][{j}]"), ck)?;
                    }
                    rows.push(out);
                }
                let mut rhs = Vec::with_capacity(b.len());
                for (r, v) in b.iter().enumerate() {
                    rhs.push(constant(v, &const_scope, &format!("bounds.b[{r}]"), ck)?);
                }
                InputBounds::Polytope { a: rows, b: rhs }
            }
        };
        let mut control_weight = [1.0; M];
        if let Some(w) = &spec.control_weight {
            if w.len() != M {
                return Err(ck.invalid(
                    "control_weight",
                    format!("{} weights", w.len()),
                    &format!("one weight per control ({M})"),
                ));
            }
            for j in 0..M {
                let field = format!("control_weight[{j}]");
                control_weight[j] = constant(&w[j], &const_scope, &field, ck)?;
                ck.positive(&field, control_weight[j])?;
            }
        }
        let delta_weight = spec.delta_weight.unwrap_or(1.0);
        ck.positive("delta_weight", delta_weight)?;
        let qp = CbfQpSettings {
            bounds,
            control_weight,
            delta_weight,
            ..Default::default()
        };
        qp.bounds
            .validate()
            .map_err(|e| ck.invalid("bounds", e, "finite bounds"))?;

        // The objective: CLFs and/or a reference control.
        let mut plant = ComposedPlant::new(system, spec.dt, qp);
        for (k, c) in spec.clf.iter().enumerate() {
            let v = compile(&c.v, &time_scope, &format!("clf[{k}].V"), ck)?;
            ck.positive(&format!("clf[{k}].rate"), c.rate)?;
            plant = plant.with_clf(ExprClf(v), c.rate);
        }
        let reference = match &spec.reference {
            None => ExprReference(None),
            Some(u) => {
                if u.len() != M {
                    return Err(ck.invalid(
                        "reference",
                        format!("{} expressions", u.len()),
                        &format!("one expression per control ({M})"),
                    ));
                }
                let mut out = Vec::with_capacity(M);
                for (j, text) in u.iter().enumerate() {
                    out.push(compile(text, &time_scope, &format!("reference[{j}]"), ck)?);
                }
                ExprReference(Some(out.into()))
            }
        };
        let mut plant: ExprPlant<N, M> = plant.with_goal_and_reference(reference);
        let p_h = spec.p_h.unwrap_or(1.0);
        ck.positive("p_h", p_h)?;
        // A gain a model file could not be read back with is refused here.
        ck.require(p_h <= MAX_P_H, "p_h", p_h, &format!("at most {MAX_P_H:e}"))?;
        plant.p_h = p_h;

        // The goal.
        let (goal, arrival_radius, speed) = match &spec.goal {
            None => (ExprGoal(None), 0.0, None),
            Some(gs) => {
                let d = compile(&gs.distance, &dyn_scope, "goal.distance", ck)?;
                ck.positive("goal.radius", gs.radius)?;
                let speed = match &gs.speed {
                    Some(s) => Some(compile(s, &dyn_scope, "goal.speed", ck)?),
                    None => None,
                };
                (ExprGoal(Some(d)), gs.radius, speed)
            }
        };

        // Training: which type, its features.
        let kinds: Vec<&String> = spec.barriers.keys().collect();
        let kind_index = |name: &str| kinds.iter().position(|k| k.as_str() == name);
        let kind_list = kinds
            .iter()
            .map(|k| format!("`{k}`"))
            .collect::<Vec<_>>()
            .join(", ");
        for (k, o) in spec.obstacles.iter().enumerate() {
            if kind_index(&o.kind).is_none() {
                return Err(ck.invalid(
                    &format!("obstacles[{k}].type"),
                    format!("{:?}", o.kind),
                    &format!("a barrier type: one of {kind_list}"),
                ));
            }
        }
        let training_kind = match &spec.training {
            None => None,
            Some(t) => {
                let name = match (&t.kind, spec.obstacles.first()) {
                    (Some(k), _) => k.clone(),
                    (None, Some(o)) => o.kind.clone(),
                    (None, None) => {
                        return Err(ck.invalid(
                            "training.type",
                            "none",
                            "a barrier type (the scene has no obstacle to take it from)",
                        ));
                    }
                };
                let idx = kind_index(&name).ok_or_else(|| {
                    ck.invalid(
                        "training.type",
                        format!("{name:?}"),
                        &format!("a barrier type: one of {kind_list}"),
                    )
                })?;
                Some((name, idx, t))
            }
        };
        let feature_texts: Vec<String> = match &training_kind {
            None => Vec::new(),
            Some((_, _, t)) => {
                if t.band.len() != N {
                    return Err(ck.invalid(
                        "training.band",
                        format!("{} intervals", t.band.len()),
                        &format!("one interval per state ({N})"),
                    ));
                }
                match &t.features {
                    Some(f) => f.clone(),
                    None => default_features(&spec.states, &t.band),
                }
            }
        };
        if feature_texts.len() > MAX_FEATURES
            || (training_kind.is_some() && feature_texts.is_empty())
        {
            return Err(ck.invalid(
                "training.features",
                format!("{} features", feature_texts.len()),
                &format!("between 1 and {MAX_FEATURES} features"),
            ));
        }
        let feature_names: Vec<String> = match training_kind
            .as_ref()
            .and_then(|(_, _, t)| t.feature_names.clone())
        {
            Some(names) => {
                if names.len() != feature_texts.len() {
                    return Err(ck.invalid(
                        "training.feature_names",
                        format!("{} names", names.len()),
                        &format!("one name per feature ({})", feature_texts.len()),
                    ));
                }
                names
            }
            None => feature_texts.clone(),
        };

        // The scene: each obstacle's barrier with its type's parameters substituted.
        let param_scope = scope(&[&params, &time]);
        let mut obstacles = Vec::with_capacity(spec.obstacles.len());
        let mut labels = Vec::with_capacity(spec.obstacles.len());
        for (k, o) in spec.obstacles.iter().enumerate() {
            let field = format!("obstacles[{k}]");
            // Checked above: every obstacle's type exists.
            let kind = kind_index(&o.kind).unwrap_or_default();
            let b = &spec.barriers[&o.kind];
            for given in o.params.keys() {
                if !b.parameters.contains(given) {
                    return Err(ck.invalid(
                        &format!("{field}.params.{given}"),
                        "given",
                        &format!("a parameter of type `{}`: {:?}", o.kind, b.parameters),
                    ));
                }
            }
            let mut values = Vec::with_capacity(b.parameters.len());
            for p in &b.parameters {
                let v = o.params.get(p).ok_or_else(|| {
                    ck.invalid(
                        &format!("{field}.params"),
                        format!("no `{p}`"),
                        &format!(
                            "a value for each parameter of type `{}`: {:?}",
                            o.kind, b.parameters
                        ),
                    )
                })?;
                let e = compile(&v.text(), &param_scope, &format!("{field}.params.{p}"), ck)?;
                values.push(e);
            }
            let bound: Vec<(&str, Binding<'_>)> = b
                .parameters
                .iter()
                .map(String::as_str)
                .zip(values.iter().map(Binding::Expr))
                .collect();
            let at_obstacle = scope(&[&bound, &states, &params, &time]);
            let bexpr = compile(&b.b, &at_obstacle, &format!("barriers.{}.b", o.kind), ck)?;
            let clearance = match &b.clearance {
                Some(c) => Some(compile(
                    c,
                    &at_obstacle,
                    &format!("barriers.{}.clearance", o.kind),
                    ck,
                )?),
                None => None,
            };
            let mut features = Vec::new();
            if training_kind
                .as_ref()
                .is_some_and(|(_, idx, _)| *idx == kind)
            {
                for (i, text) in feature_texts.iter().enumerate() {
                    features.push(compile(
                        text,
                        &at_obstacle,
                        &format!("training.features[{i}]"),
                        ck,
                    )?);
                }
            }
            let hocbf = Hocbf::new(
                ExprBarrier { kind, b: bexpr, clearance, features: features.into() },
                &b.gains,
            )
            .map_err(|e| ck.invalid(&format!("barriers.{}.gains", o.kind), format!("{:?}", b.gains), &format!("positive gains, one per order of the relative degree (at most {MAX_RELATIVE_DEGREE}): {e}")))?;
            obstacles.push(hocbf);
            labels.push(
                o.label
                    .clone()
                    .unwrap_or_else(|| format!("{}[{k}]", o.kind)),
            );
        }
        let mut seen_labels = std::collections::BTreeSet::new();
        for (k, l) in labels.iter().enumerate() {
            if !seen_labels.insert(l) {
                return Err(ck.invalid(
                    &format!("obstacles[{k}].label"),
                    format!("{l:?}"),
                    "a label no other obstacle has",
                ));
            }
        }

        let learning = spec.learning.clone().unwrap_or_default();
        ck.learn_settings("learning", &learning)?;
        let features = ExprFeatures {
            names: feature_names.clone().into(),
        };
        let training = match training_kind {
            None => None,
            Some((kind_name, kind, t)) => {
                for (i, r) in t.band.iter().enumerate() {
                    ck.interval(&format!("training.band[{i}]"), *r)?;
                }
                let generalization = t.generalization.clone().unwrap_or_else(|| t.band.clone());
                if generalization.len() != N {
                    return Err(ck.invalid(
                        "training.generalization",
                        format!("{} intervals", generalization.len()),
                        &format!("one interval per state ({N})"),
                    ));
                }
                for (i, r) in generalization.iter().enumerate() {
                    ck.interval(&format!("training.generalization[{i}]"), *r)?;
                }
                ck.horizon("training.horizon", t.horizon)?;
                let chosen: Vec<usize> = match &t.obstacles {
                    Some(list) => list.clone(),
                    None => (0..obstacles.len())
                        .filter(|&k| obstacles[k].barrier.kind == kind)
                        .collect(),
                };
                if chosen.is_empty() {
                    return Err(ck.invalid(
                        "training.obstacles",
                        "none",
                        &format!("at least one obstacle of type `{kind_name}` to learn at"),
                    ));
                }
                for &k in &chosen {
                    if obstacles.get(k).is_none_or(|o| o.barrier.kind != kind) {
                        return Err(ck.invalid(
                            "training.obstacles",
                            k,
                            &format!("indices of obstacles of type `{kind_name}`"),
                        ));
                    }
                }
                let conditions = t
                    .admissible
                    .iter()
                    .flatten()
                    .enumerate()
                    .map(|(i, text)| {
                        compile(text, &time_scope, &format!("training.admissible[{i}]"), ck)
                    })
                    .collect::<Result<Vec<Expr>, _>>()?;
                let admissible = (!conditions.is_empty()).then(|| {
                    let conditions = conditions.clone();
                    // A NaN fails `>= 0`: such a state is not admissible.
                    Arc::new(move |x: &[f64; N]| conditions.iter().all(|c| c.eval(x, 0.0) >= 0.0))
                        as SampleCondition<N>
                });
                let goal_for_labels = goal.clone();
                Some(Training {
                    kind_name,
                    kind,
                    conditions,
                    problem: BoxLearning {
                        plant: plant.clone(),
                        features: features.clone(),
                        obstacles: chosen.iter().map(|&k| obstacles[k].clone()).collect(),
                        goal: goal_for_labels,
                        band: std::array::from_fn(|i| t.band[i]),
                        generalization: std::array::from_fn(|i| generalization[i]),
                        horizon: t.horizon,
                        admissible,
                    },
                })
            }
        };
        let compiled = Self {
            name: spec.name.clone(),
            plant,
            obstacles,
            obstacle_labels: labels,
            goal,
            arrival_radius,
            speed,
            start,
            t_f: spec.t_f,
            training,
            feature_names,
            learning,
        };
        compiled.check_at_states(spec, ck)?;
        Ok(compiled)
    }

    /// The states the checks run on: the start, and [`CHECK_STATES`] drawn
    /// from the band (or from the unit box about the start without one).
    fn check_states(&self) -> Vec<[f64; N]> {
        let boxes: [[f64; 2]; N] = match &self.training {
            Some(t) => t.problem.band,
            None => std::array::from_fn(|i| [self.start[i] - 1.0, self.start[i] + 1.0]),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0x0e_c4_ec);
        let mut out = vec![self.start];
        for _ in 0..CHECK_STATES {
            out.push(std::array::from_fn(|i| {
                let [lo, hi] = boxes[i];
                if hi > lo {
                    rand::RngExt::random_range(&mut rng, lo..hi)
                } else {
                    lo
                }
            }));
        }
        out
    }

    /// Values finite at the check states; each barrier's relative degree (by
    /// AD) equal to its number of gains; each CLF with a control term.
    fn check_at_states(&self, spec: &SystemSpec, ck: &Checker<'_>) -> Result<(), ScenarioError> {
        let states = self.check_states();
        let sys = &self.plant.system;
        let at = |x: &[f64; N]| format!("{x:?}");
        if let Some(t) = &self.training {
            for (i, c) in t.conditions.iter().enumerate() {
                if let Some(x) = states.iter().find(|x| !c.eval(&x[..], 0.0).is_finite()) {
                    return Err(ck.invalid(
                        &format!("training.admissible[{i}]"),
                        format!("{} at state {}", c.eval(&x[..], 0.0), at(x)),
                        "a finite value at every sampled state",
                    ));
                }
            }
            if !t.conditions.is_empty() && !states.iter().any(|x| t.problem.admissible(x)) {
                return Err(ck.invalid(
                    "training.admissible",
                    format!(
                        "false at each of {} states sampled in the band",
                        states.len()
                    ),
                    "conditions that some state of the band meets",
                ));
            }
        }
        for x in &states {
            let f = sys.drift(x, 0.0);
            if let Some(i) = f.iter().position(|v| !v.is_finite()) {
                return Err(ck.invalid(
                    &format!("f[{i}]"),
                    format!("{} at state {}", f[i], at(x)),
                    "a finite value at every sampled state",
                ));
            }
            let g = sys.actuation(x, 0.0);
            for (i, row) in g.iter().enumerate() {
                if let Some(j) = row.iter().position(|v| !v.is_finite()) {
                    return Err(ck.invalid(
                        &format!("g[{i}][{j}]"),
                        format!("{} at state {}", row[j], at(x)),
                        "a finite value at every sampled state",
                    ));
                }
            }
            if let Some(u) = ReferenceControl::<N, M>::reference(&self.plant.reference, x, 0.0)
                && let Some(j) = u.iter().position(|v| !v.is_finite())
            {
                return Err(ck.invalid(
                    &format!("reference[{j}]"),
                    format!("{} at state {}", u[j], at(x)),
                    "a finite value at every sampled state",
                ));
            }
            if let Some(d) = &self.goal.0 {
                let v = d.eval(x, 0.0);
                if !v.is_finite() {
                    return Err(ck.invalid(
                        "goal.distance",
                        format!("{v} at state {}", at(x)),
                        "a finite value at every sampled state",
                    ));
                }
            }
        }
        // Relative degree of each obstacle, found by AD.
        for (k, o) in self.obstacles.iter().enumerate() {
            let kind = &spec.obstacles[k].kind;
            let mut found: Option<(usize, [f64; N])> = None;
            for x in &states {
                let v: f64 = crate::core::barrier::BarrierFunction::<N>::eval(&o.barrier, x, 0.0);
                if !v.is_finite() {
                    return Err(ck.invalid(
                        &format!("barriers.{kind}.b"),
                        format!("{v} at state {} (obstacle {k})", at(x)),
                        "a finite value at every sampled state",
                    ));
                }
                let Some(d) = degree_at(sys, &o.barrier, x).map_err(|e| {
                    ck.invalid(
                        &format!("barriers.{kind}.b"),
                        format!("at state {} (obstacle {k})", at(x)),
                        &format!("derivatives that exist: {e}"),
                    )
                })?
                else {
                    continue;
                };
                match found {
                    None => found = Some((d, *x)),
                    Some((d0, x0)) if d0 != d => {
                        return Err(ck.invalid(
                            &format!("barriers.{kind}.b"),
                            format!(
                                "relative degree {d0} at {} but {d} at {} (obstacle {k})",
                                at(&x0),
                                at(x)
                            ),
                            "one relative degree over the sampling box",
                        ));
                    }
                    _ => {}
                }
            }
            let Some((degree, _)) = found else {
                return Err(ck.invalid(&format!("barriers.{kind}.b"), format!("no control in its derivatives up to order {MAX_RELATIVE_DEGREE} at {} sampled states (obstacle {k})", states.len()), "a barrier whose derivatives reach the control (relative degree at most 4)"));
            };
            if o.degree() != degree {
                return Err(ck.invalid(&format!("barriers.{kind}.gains"), format!("{:?} ({} gains)", o.gains(), o.degree()), &format!("{degree} gains: the relative degree found by AD on {} sampled states is {degree}", states.len())));
            }
            for x in &states {
                if let Some(feats) = (!o.barrier.features.is_empty()).then_some(&o.barrier.features)
                {
                    for (i, e) in feats.iter().enumerate() {
                        let v = e.eval(x, 0.0);
                        if !v.is_finite() {
                            return Err(ck.invalid(
                                &format!("training.features[{i}]"),
                                format!("{v} at state {} (obstacle {k})", at(x)),
                                "a finite value at every sampled state",
                            ));
                        }
                    }
                }
            }
        }
        // Each CLF must see the control somewhere, else its row never acts.
        for (k, (v, eps)) in self.plant.clfs.iter().enumerate() {
            let mut any = false;
            for x in &states {
                let row = clf_row::<_, _, N, M>(sys, v, *eps, x, 0.0).map_err(|e| {
                    ck.invalid(
                        &format!("clf[{k}].V"),
                        format!("at state {}", at(x)),
                        &format!("a CLF defined there: {e}"),
                    )
                })?;
                any |= row.a.iter().any(|a| a.abs() > 1e-12 * (1.0 + row.c.abs()));
            }
            if !any {
                return Err(ck.invalid(&format!("clf[{k}].V"), format!("{:?}", spec.clf[k].v), &format!("a CLF whose row has a control term: LgV = 0 at all {} sampled states, so the row never acts (a position CLF of a second-order system needs its velocities, e.g. V = (v + k (p - p_goal))^2)", states.len())));
            }
        }
        Ok(())
    }
}

/// The relative degree of `b` at `x`: the first order `k <= 4` whose
/// control coefficient `Lg Lf^(k-1) b` is non-zero, or `None` when none is.
fn degree_at<Sys, const N: usize, const M: usize>(
    sys: &Sys,
    b: &ExprBarrier,
    x: &[f64; N],
) -> Result<Option<usize>, crate::core::barrier::HocbfError>
where
    Sys: ControlAffine<N, M>,
{
    for k in 1..=MAX_RELATIVE_DEGREE {
        let h = Hocbf::new(b.clone(), &[1.0; MAX_RELATIVE_DEGREE][..k])?;
        match h.row::<Sys, N, M>(sys, x, 0.0) {
            Ok(row) => {
                if row
                    .row
                    .a
                    .iter()
                    .any(|a| a.abs() > 1e-12 * (1.0 + row.row.c.abs()))
                {
                    return Ok(Some(k));
                }
            }
            Err(crate::core::barrier::HocbfError::RelativeDegreeTooHigh { order, .. }) => {
                return Ok(Some(order));
            }
            Err(e) => return Err(e),
        }
    }
    Ok(None)
}

/// The default features: each state scaled to `[-1, 1]` over the band,
/// `(x_i - mid_i) / half_i` (a state of zero width stays unscaled).
pub fn default_features(states: &[String], band: &[[f64; 2]]) -> Vec<String> {
    states
        .iter()
        .zip(band)
        .map(|(s, [lo, hi])| {
            let mid = 0.5 * (lo + hi);
            let half = 0.5 * (hi - lo);
            if half > 0.0 {
                format!("({s} - {mid:?}) / {half:?}")
            } else {
                format!("{s} - {mid:?}")
            }
        })
        .collect()
}
