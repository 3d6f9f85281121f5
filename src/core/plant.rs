//! A control problem stated once: the [`Plant`] trait ties a system to its
//! hard rows, objective and learned feasibility rows, and [`build_qp`] /
//! [`step_qp`] assemble and solve the CBF–CLF–QP of one zero-order-hold step
//! (paper eq. "objf") for any plant. The simulator ([`crate::core::simulate`])
//! and the labeller ([`crate::learn::problem::label_all`]) are generic over it.
//!
//! A scene is a list of obstacles (unsafe sets placed in the world: a type at
//! a pose, with its motion); at each step some of them are *active* (sensed)
//! and put rows in the QP: their barrier rows, and for each active obstacle
//! whose type has a learned constraint, one learned row per hypersurface.

use crate::core::barrier::Row;
use crate::core::closed_loop::Escape;
use crate::core::controller::{CbfQp, CbfQpSettings, ControlError, QpOutcome, RowError, RowTag};
use crate::core::learned::{FeatureMap, Hypersurface, learned_rows};
use crate::core::system::ControlAffine;

/// A learned constraint: the hypersurfaces of one obstacle type and their features.
#[derive(Clone, Debug, PartialEq)]
pub struct Learned<F> {
    /// Features `z = φ(x, t; o)`.
    pub features: F,
    /// Every hypersurface whose row the QP uses (one learned row each).
    pub surfaces: Vec<Hypersurface>,
}

/// A CBF–CLF–QP control problem with `N` states and `M` controls.
///
/// Implementations push rows into the [`CbfQp`]; the generic code decides
/// which obstacles are active and adds the learned rows.
pub trait Plant<const N: usize, const M: usize>: Sync {
    /// The dynamics.
    type System: ControlAffine<N, M>;
    /// One unsafe set placed in the world.
    type Obstacle: Sync + Clone;
    /// What the objective drives to (a destination, a desired speed, a lane logic).
    type Goal: Sync;
    /// Features of learned constraints.
    type Features: FeatureMap<N, Self::Obstacle> + Clone;

    /// The dynamics.
    fn system(&self) -> &Self::System;
    /// The zero-order-hold step `dt`.
    fn dt(&self) -> f64;
    /// Settings of the QP assembly (bounds, weights, relaxation).
    fn qp_settings(&self) -> &CbfQpSettings<M>;
    /// Gain `pH` of the learned rows (default: 1).
    fn p_h(&self) -> f64 {
        1.0
    }
    /// Hard rows that belong to no obstacle (speed limits, road edges).
    fn state_rows(&self, x: &[f64; N], t: f64, qp: &mut CbfQp<M>) -> Result<(), RowError>;
    /// The barrier rows of obstacle `o` (index `index` in the scene).
    fn obstacle_rows(
        &self,
        o: &Self::Obstacle,
        index: usize,
        x: &[f64; N],
        t: f64,
        qp: &mut CbfQp<M>,
    ) -> Result<(), RowError>;
    /// The objective (CLF rows and/or a reference control) toward `goal`,
    /// knowing the scene's active obstacles.
    fn objective(
        &self,
        goal: &Self::Goal,
        x: &[f64; N],
        t: f64,
        scene: Scene<'_, Self::Obstacle>,
        qp: &mut CbfQp<M>,
    ) -> Result<(), RowError>;
    /// The objective while the closed loop resolves a standstill
    /// (`docs/method.md`, section 4.1); `Ok(false)` when no escape applies
    /// any more (then nothing is pushed and the loop returns to
    /// [`Self::objective`]).
    ///
    /// Default, for any plant: the objective, with the reference control
    /// moved by half the input box along a direction orthogonal to every row
    /// that held the system ([`Escape::reference`]): the escape slides along
    /// the blocking barriers instead of pushing into them, and ends once the
    /// system moves again ([`Escape::released`]). A plant whose
    /// standstill no control direction resolves (the unicycle at rest, whose
    /// disk row does not see the turn rate) overrides it.
    #[allow(clippy::too_many_arguments)]
    fn escape_objective(
        &self,
        goal: &Self::Goal,
        x: &[f64; N],
        t: f64,
        scene: Scene<'_, Self::Obstacle>,
        escape: &Escape<M>,
        qp: &mut CbfQp<M>,
    ) -> Result<bool, RowError> {
        slide_escape(self, goal, x, t, scene, escape, qp)
    }
    /// The learned rows of `surfaces` at `(x, t)` for obstacle `o`, each
    /// handed to `emit` with its `H(z)`. Default: [`learned_rows`] (one
    /// feature Jacobian by forward-mode AD for all surfaces).
    fn learned_rows(
        &self,
        features: &Self::Features,
        surfaces: &[Hypersurface],
        x: &[f64; N],
        t: f64,
        o: &Self::Obstacle,
        emit: &mut dyn FnMut(Row<M>, f64) -> Result<(), RowError>,
    ) -> Result<(), RowError> {
        learned_rows(self.system(), features, surfaces, x, t, o, self.p_h(), emit)
    }
    /// The learned row of one surface `h` at `(x, t)` for obstacle `o`, and
    /// `H(z)` ([`Self::learned_rows`] of one surface).
    fn learned_row(
        &self,
        features: &Self::Features,
        h: &Hypersurface,
        x: &[f64; N],
        t: f64,
        o: &Self::Obstacle,
    ) -> Result<(Row<M>, f64), RowError> {
        crate::core::learned::the_one_row(x, |emit| {
            self.learned_rows(features, std::slice::from_ref(h), x, t, o, emit)
        })
    }
    /// `true` only if every QP of the next `steps` steps from `(x, t)` is
    /// feasible whatever controls the QP picks, with the rows of `obstacles`
    /// and no learned row: the labeller then stops early with `+1`
    /// (`docs/method.md`, section 8). It must be provably exact (a bound, not
    /// an estimate). Default: `false` (never stop early).
    fn settled(&self, x: &[f64; N], t: f64, obstacles: &[Self::Obstacle], steps: usize) -> bool {
        let _ = (x, t, obstacles, steps);
        false
    }
    /// Safety margin of obstacle `o` at `(x, t)` (negative inside its
    /// unsafe set), for the minimum clearance of a run.
    fn clearance(&self, o: &Self::Obstacle, x: &[f64; N], t: f64) -> f64;
    /// Distance to the goal, or `None` when the goal has no position.
    fn goal_distance(&self, goal: &Self::Goal, x: &[f64; N]) -> Option<f64>;
}

/// The generic escape of [`Plant::escape_objective`]: `plant`'s objective
/// with the reference control moved along [`Escape::tangent`] by half the
/// input box; `Ok(false)` (nothing pushed) once released or without a tangent.
#[allow(clippy::too_many_arguments)]
pub fn slide_escape<P, const N: usize, const M: usize>(
    plant: &P,
    goal: &P::Goal,
    x: &[f64; N],
    t: f64,
    scene: Scene<'_, P::Obstacle>,
    escape: &Escape<M>,
    qp: &mut CbfQp<M>,
) -> Result<bool, RowError>
where
    P: Plant<N, M> + ?Sized,
{
    if escape.released || escape.tangent().is_none() {
        return Ok(false);
    }
    plant.objective(goal, x, t, scene, qp)?;
    let base = qp.reference().unwrap_or([0.0; M]);
    if let Some(r) = escape.reference(base, &plant.qp_settings().bounds) {
        qp.set_reference(r);
    }
    Ok(true)
}

/// The obstacles of a scene and which of them are active.
#[derive(Debug)]
pub struct Scene<'a, O> {
    /// Every obstacle.
    pub obstacles: &'a [O],
    /// Indices of the active ones, ascending.
    pub active: &'a [usize],
}

impl<O> Clone for Scene<'_, O> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<O> Copy for Scene<'_, O> {}

impl<'a, O> Scene<'a, O> {
    /// The active obstacles with their indices.
    pub fn active(&self) -> impl Iterator<Item = (usize, &'a O)> + 'a {
        let obstacles = self.obstacles;
        self.active.iter().map(move |&i| (i, &obstacles[i]))
    }
}

/// `0, 1, 2, ...`: the "every obstacle active" list for small scenes.
const ALL: [usize; 64] = {
    let mut a = [0usize; 64];
    let mut i = 0;
    while i < 64 {
        a[i] = i;
        i += 1;
    }
    a
};

/// Indices `0..n` as a slice, without allocating for `n <= 64`.
pub fn all_active(n: usize) -> std::borrow::Cow<'static, [usize]> {
    if n <= ALL.len() {
        std::borrow::Cow::Borrowed(&ALL[..n])
    } else {
        std::borrow::Cow::Owned((0..n).collect())
    }
}

/// Fills `qp` with every row of the step at `(x, t)`: the plant's state rows,
/// the rows of each active obstacle, one learned row per hypersurface of each
/// active obstacle's constraint (`learned[i]` for obstacle `i`), then the objective.
#[allow(clippy::too_many_arguments)]
pub fn build_qp<P, const N: usize, const M: usize>(
    plant: &P,
    qp: &mut CbfQp<M>,
    x: &[f64; N],
    t: f64,
    goal: &P::Goal,
    scene: Scene<'_, P::Obstacle>,
    learned: &[Option<&Learned<P::Features>>],
) -> Result<(), RowError>
where
    P: Plant<N, M> + ?Sized,
{
    build_qp_escaping(plant, qp, x, t, goal, scene, learned, None).map(|_| ())
}

/// Clears `qp` and pushes the rows that do not depend on learning or the
/// goal: the plant's state rows, then each active obstacle's rows (marked
/// with its index, [`CbfQp::set_owner`]), in the order [`build_qp`] uses.
#[inline]
pub fn push_hard_rows<P, const N: usize, const M: usize>(
    plant: &P,
    qp: &mut CbfQp<M>,
    x: &[f64; N],
    t: f64,
    scene: Scene<'_, P::Obstacle>,
) -> Result<(), RowError>
where
    P: Plant<N, M> + ?Sized,
{
    qp.clear();
    plant.state_rows(x, t, qp)?;
    for (i, o) in scene.active() {
        qp.set_owner(Some(i));
        plant.obstacle_rows(o, i, x, t, qp)?;
    }
    qp.set_owner(None);
    Ok(())
}

/// [`build_qp`] with the escape objective of a standstill being resolved
/// ([`Plant::escape_objective`]); `Ok(true)` when the escape objective was used.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn build_qp_escaping<P, const N: usize, const M: usize>(
    plant: &P,
    qp: &mut CbfQp<M>,
    x: &[f64; N],
    t: f64,
    goal: &P::Goal,
    scene: Scene<'_, P::Obstacle>,
    learned: &[Option<&Learned<P::Features>>],
    escape: Option<&Escape<M>>,
) -> Result<bool, RowError>
where
    P: Plant<N, M> + ?Sized,
{
    push_hard_rows(plant, qp, x, t, scene)?;
    for (i, o) in scene.active() {
        if let Some(Some(l)) = learned.get(i) {
            qp.set_owner(Some(i));
            plant.learned_rows(&l.features, &l.surfaces, x, t, o, &mut |row, value| {
                qp.push_learned(row, value, RowTag::new("learned", i))
            })?;
        }
    }
    qp.set_owner(None);
    // A declined escape pushes nothing; the objective follows.
    if let Some(e) = escape
        && plant.escape_objective(goal, x, t, scene, e, qp)?
    {
        return Ok(true);
    }
    plant.objective(goal, x, t, scene, qp)?;
    Ok(false)
}

/// [`build_qp`] then solve.
#[allow(clippy::too_many_arguments)]
pub fn step_qp<P, const N: usize, const M: usize>(
    plant: &P,
    qp: &mut CbfQp<M>,
    x: &[f64; N],
    t: f64,
    goal: &P::Goal,
    scene: Scene<'_, P::Obstacle>,
    learned: &[Option<&Learned<P::Features>>],
) -> Result<QpOutcome<M>, ControlError>
where
    P: Plant<N, M> + ?Sized,
{
    build_qp(plant, qp, x, t, goal, scene, learned)?;
    qp.solve()
}

/// A QP sized for `hard_rows` hard rows and `clf_rows` CLF rows of `plant`.
pub fn plant_qp<P, const N: usize, const M: usize>(
    plant: &P,
    hard_rows: usize,
    clf_rows: usize,
) -> CbfQp<M>
where
    P: Plant<N, M> + ?Sized,
{
    CbfQp::new(plant.qp_settings().clone(), hard_rows, clf_rows)
}

/// The label of a state (`docs/method.md`, section 8).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Label {
    /// `N` feasible QPs in a row.
    Feasible,
    /// Some QP within `N` steps infeasible.
    Infeasible,
    /// Not admissible: outside some barrier's sets `C_i`, or `H < 0`.
    NotAdmissible,
}

impl Label {
    /// `1`, `-1` or `0`.
    pub fn as_i8(self) -> i8 {
        match self {
            Self::Feasible => 1,
            Self::Infeasible => -1,
            Self::NotAdmissible => 0,
        }
    }
}

/// Labels the state `x0` at time `t0` with horizon `horizon`: not admissible
/// when the first step's barrier rows or learned rows say so, else +1 iff the
/// closed loop with every obstacle of `obstacles` active meets `horizon`
/// feasible QPs in a row.
///
/// Without learned rows the run stops early with `+1` once
/// [`Plant::settled`] proves the remaining QPs feasible (exact: the label is
/// the one the full run gives).
#[allow(clippy::too_many_arguments)]
pub fn label_run<P, const N: usize, const M: usize>(
    plant: &P,
    qp: &mut CbfQp<M>,
    x0: &[f64; N],
    t0: f64,
    goal: &P::Goal,
    obstacles: &[P::Obstacle],
    learned: &[Option<&Learned<P::Features>>],
    horizon: usize,
) -> Result<Label, ControlError>
where
    P: Plant<N, M> + ?Sized,
{
    let active = all_active(obstacles.len());
    let scene = Scene {
        obstacles,
        active: &active,
    };
    let dt = plant.dt();
    let mut x = *x0;
    let no_learned = learned.iter().all(Option::is_none);
    // Each label starts its own sequence of warm starts (thread-independent).
    qp.reset_warm_start();
    for k in 0..horizon {
        let t = t0 + k as f64 * dt;
        build_qp(plant, qp, &x, t, goal, scene, learned)?;
        if k == 0 && !qp.admissible() {
            return Ok(Label::NotAdmissible);
        }
        if no_learned && plant.settled(&x, t, obstacles, horizon - k) {
            return Ok(Label::Feasible);
        }
        match qp.solve()? {
            QpOutcome::Feasible { u } => x = plant.system().step(&x, &u, t, dt),
            QpOutcome::Infeasible => return Ok(Label::Infeasible),
        }
    }
    Ok(Label::Feasible)
}
