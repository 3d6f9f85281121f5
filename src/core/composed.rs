//! A [`Plant`] assembled from parts, for bringing one's own system without
//! writing a `Plant` impl: the dynamics, the input bounds, the objective
//! (relaxed CLFs, a reference control `u_ref(x, t)` tracked in the cost
//! `|u - u_ref|^2_W`, or both), a goal with a distance (so that a run reports
//! arrival), and the scene's obstacles as HOCBFs whose rows come from
//! automatic differentiation ([`Hocbf::row`]). Learned features are any
//! [`FeatureMap`] over those HOCBFs. `docs/method.md`, sections 3–5, the ACC
//! example (`crate::systems::acc`) and the expression-defined systems
//! (`crate::systems::expr`) show it in use.

use std::marker::PhantomData;

use crate::core::barrier::{BarrierFunction, Hocbf};
use crate::core::clf::{Lyapunov, clf_row};
use crate::core::controller::{CbfQp, CbfQpSettings, RowError, RowTag};
use crate::core::learned::FeatureMap;
use crate::core::plant::{Plant, Scene};
use crate::core::system::ControlAffine;

/// What a composed plant drives to: its distance from a state, so that a run
/// ends as arrived within the run's arrival radius. `()` has no position.
pub trait GoalDistance<const N: usize>: Sync {
    /// Distance of `x` from the goal, or `None` when the goal has no position.
    fn distance(&self, x: &[f64; N]) -> Option<f64>;
}

impl<const N: usize> GoalDistance<N> for () {
    fn distance(&self, _x: &[f64; N]) -> Option<f64> {
        None
    }
}

/// A reference control `u_ref(x, t)`: the QP minimises
/// `sum_j w_j (u_j - u_ref,j)^2` instead of `sum_j w_j u_j^2`.
/// `()` is no reference (`u_ref = 0`).
pub trait ReferenceControl<const N: usize, const M: usize>: Sync {
    /// `u_ref(x, t)`, or `None` for none.
    fn reference(&self, x: &[f64; N], t: f64) -> Option<[f64; M]>;
}

impl<const N: usize, const M: usize> ReferenceControl<N, M> for () {
    fn reference(&self, _x: &[f64; N], _t: f64) -> Option<[f64; M]> {
        None
    }
}

/// A plant of `system` with step `dt`, QP settings `qp`, the relaxed CLFs
/// `clfs` (each `(V, eps)`), the reference control `reference`, gain `p_h`
/// for learned rows; its obstacles are HOCBFs of barrier type `B`, learned
/// constraints use features `F`, and its goal is a `G`.
#[derive(Clone, Debug)]
pub struct ComposedPlant<Sys, B, V, F, const M: usize, G = (), R = ()> {
    /// The dynamics.
    pub system: Sys,
    /// Zero-order-hold step.
    pub dt: f64,
    /// Input bounds, weights and relaxation.
    pub qp: CbfQpSettings<M>,
    /// Relaxed CLFs `LfV + LgV u + eps V <= delta`, one relaxation each.
    pub clfs: Vec<(V, f64)>,
    /// Reference control tracked in the cost (default: none).
    pub reference: R,
    /// Gain `pH` of learned rows (default: 1).
    pub p_h: f64,
    features: Markers<B, F, G>,
}

/// The type parameters a [`ComposedPlant`] holds no value of.
type Markers<B, F, G> = PhantomData<fn() -> (B, F, G)>;

impl<Sys, B, V, F, const M: usize> ComposedPlant<Sys, B, V, F, M> {
    /// A plant with no CLF and no reference control yet.
    pub fn new(system: Sys, dt: f64, qp: CbfQpSettings<M>) -> Self {
        Self {
            system,
            dt,
            qp,
            clfs: Vec::new(),
            reference: (),
            p_h: 1.0,
            features: PhantomData,
        }
    }
}

impl<Sys, B, V, F, const M: usize, G, R> ComposedPlant<Sys, B, V, F, M, G, R> {
    /// The same plant with goals of type `G2` and the reference control `reference`.
    pub fn with_goal_and_reference<G2, R2>(
        self,
        reference: R2,
    ) -> ComposedPlant<Sys, B, V, F, M, G2, R2> {
        ComposedPlant {
            system: self.system,
            dt: self.dt,
            qp: self.qp,
            clfs: self.clfs,
            reference,
            p_h: self.p_h,
            features: PhantomData,
        }
    }

    /// Adds the relaxed CLF `v` with rate `eps`.
    pub fn with_clf(mut self, v: V, eps: f64) -> Self {
        self.clfs.push((v, eps));
        self
    }
}

impl<Sys, B, V, F, const N: usize, const M: usize, G, R> Plant<N, M>
    for ComposedPlant<Sys, B, V, F, M, G, R>
where
    Sys: ControlAffine<N, M>,
    B: BarrierFunction<N> + Clone,
    V: Lyapunov<N>,
    F: FeatureMap<N, Hocbf<B>> + Clone,
    G: GoalDistance<N>,
    R: ReferenceControl<N, M>,
{
    type System = Sys;
    type Obstacle = Hocbf<B>;
    type Goal = G;
    type Features = F;

    fn system(&self) -> &Sys {
        &self.system
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn qp_settings(&self) -> &CbfQpSettings<M> {
        &self.qp
    }
    fn p_h(&self) -> f64 {
        self.p_h
    }
    fn state_rows(&self, _x: &[f64; N], _t: f64, _qp: &mut CbfQp<M>) -> Result<(), RowError> {
        Ok(())
    }
    fn obstacle_rows(
        &self,
        o: &Hocbf<B>,
        index: usize,
        x: &[f64; N],
        t: f64,
        qp: &mut CbfQp<M>,
    ) -> Result<(), RowError> {
        qp.push_barrier(&o.row(&self.system, x, t)?, RowTag::new("barrier", index));
        Ok(())
    }
    fn objective(
        &self,
        _goal: &G,
        x: &[f64; N],
        t: f64,
        _scene: Scene<'_, Hocbf<B>>,
        qp: &mut CbfQp<M>,
    ) -> Result<(), RowError> {
        if let Some(u_ref) = self.reference.reference(x, t) {
            qp.set_reference(u_ref);
        }
        for (v, eps) in &self.clfs {
            qp.push_clf(clf_row(&self.system, v, *eps, x, t)?);
        }
        Ok(())
    }
    fn clearance(&self, o: &Hocbf<B>, x: &[f64; N], t: f64) -> f64 {
        o.barrier.clearance(x, t)
    }
    fn goal_distance(&self, goal: &G, x: &[f64; N]) -> Option<f64> {
        goal.distance(x)
    }
}
