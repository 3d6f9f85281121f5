//! The parts of an expression-defined plant: each wraps compiled
//! [`Expr`]essions and implements the core trait it stands for, generic over
//! the scalar, so that HOCBF rows, CLF rows and feature Jacobians come from
//! the same nested dual numbers as for the built-in systems.

use std::sync::Arc;

use crate::core::barrier::{BarrierFunction, Hocbf};
use crate::core::clf::Lyapunov;
use crate::core::composed::{ComposedPlant, GoalDistance, ReferenceControl};
use crate::core::expr::{Expr, ExprVector};
use crate::core::learned::FeatureMap;
use crate::core::system::{ControlAffine, RK4_SUBSTEPS, Scalar, rk4_with};
use crate::learn::problem::BoxLearning;

/// `dx/dt = f(x, t) + g(x, t) u` with `f` and `g` as expressions of the
/// states and time (and the scenario's parameters, folded in).
#[derive(Clone, Debug)]
pub struct ExprDynamics<const N: usize, const M: usize> {
    /// State names.
    pub states: Arc<[String]>,
    /// Control names.
    pub controls: Arc<[String]>,
    /// `f_i`, `N` of them.
    pub f: Arc<[Expr]>,
    /// `g_ij`, row-major (`N` rows of `M`).
    pub g: Arc<[Expr]>,
    /// `f + g u` as one program over `(x, u)` ([`ExprVector::affine_field`]).
    pub field: Arc<ExprVector>,
}

/// Most states plus controls of an expression system (12 + 4): the size of
/// the input buffer of [`ExprDynamics::vector_field`].
pub const MAX_INPUTS: usize = 16;

impl<const N: usize, const M: usize> ControlAffine<N, M> for ExprDynamics<N, M> {
    fn state_names(&self) -> [&str; N] {
        std::array::from_fn(|i| self.states[i].as_str())
    }
    fn control_names(&self) -> [&str; M] {
        std::array::from_fn(|j| self.controls[j].as_str())
    }
    fn drift<S: Scalar>(&self, x: &[S; N], t: S) -> [S; N] {
        std::array::from_fn(|i| self.f[i].eval(x, t))
    }
    fn actuation<S: Scalar>(&self, x: &[S; N], t: S) -> [[S; M]; N] {
        std::array::from_fn(|i| std::array::from_fn(|j| self.g[i * M + j].eval(x, t)))
    }
    fn vector_field(&self, x: &[f64; N], u: &[f64; M], t: f64) -> [f64; N] {
        self.field_at(u)(x, t)
    }
    fn step(&self, x: &[f64; N], u: &[f64; M], t: f64, dt: f64) -> [f64; N] {
        // One input buffer for the whole step: the 16 evaluations of RK4 only
        // rewrite its states.
        rk4_with(x, t, dt, RK4_SUBSTEPS, self.field_at(u))
    }
}

impl<const N: usize, const M: usize> ExprDynamics<N, M> {
    /// `(x, t) ↦ f(x, t) + g(x, t) u` with `u` held, through the one compiled program.
    fn field_at(&self, u: &[f64; M]) -> impl FnMut(&[f64; N], f64) -> [f64; N] + '_ {
        let mut input = [0.0; MAX_INPUTS];
        input[N..N + M].copy_from_slice(u);
        move |x, t| {
            input[..N].copy_from_slice(x);
            let mut out = [0.0; N];
            self.field.eval_into(&input[..N + M], t, &mut out);
            out
        }
    }
}

/// One obstacle's barrier `b(x, t)` with its type's parameters substituted,
/// its clearance, and the features of the learned row at it.
#[derive(Clone, Debug)]
pub struct ExprBarrier {
    /// Index of the barrier type (in the scenario's sorted type names).
    pub kind: usize,
    /// `b`.
    pub b: Expr,
    /// The reported margin (same sign as `b`), or `b` itself.
    pub clearance: Option<Expr>,
    /// Features `z = φ(x, t)` at this obstacle (empty for a type without a
    /// learned constraint).
    pub features: Arc<[Expr]>,
}

impl<const N: usize> BarrierFunction<N> for ExprBarrier {
    fn eval<S: Scalar>(&self, x: &[S; N], t: S) -> S {
        self.b.eval(x, t)
    }
    fn clearance(&self, x: &[f64; N], t: f64) -> f64 {
        match &self.clearance {
            Some(c) => c.eval(x, t),
            None => self.b.eval(x, t),
        }
    }
}

/// A CLF `V(x, t)`.
#[derive(Clone, Debug)]
pub struct ExprClf(pub Expr);

impl<const N: usize> Lyapunov<N> for ExprClf {
    fn eval<S: Scalar>(&self, x: &[S; N], t: S) -> S {
        self.0.eval(x, t)
    }
}

/// The features of a learned row: their names and count; the expressions
/// themselves sit in each obstacle's [`ExprBarrier::features`] (with that
/// obstacle's parameters substituted).
#[derive(Clone, Debug, PartialEq)]
pub struct ExprFeatures {
    /// Feature names.
    pub names: Arc<[String]>,
}

impl<const N: usize> FeatureMap<N, Hocbf<ExprBarrier>> for ExprFeatures {
    fn dim(&self) -> usize {
        self.names.len()
    }
    fn names(&self) -> Vec<String> {
        self.names.to_vec()
    }
    fn eval<S: Scalar>(&self, x: &[S; N], t: S, o: &Hocbf<ExprBarrier>, z: &mut [S]) {
        for (zi, e) in z.iter_mut().zip(o.barrier.features.iter()) {
            *zi = e.eval(x, t);
        }
    }
}

/// The goal: a distance expression, or none.
#[derive(Clone, Debug, Default)]
pub struct ExprGoal(pub Option<Expr>);

impl<const N: usize> GoalDistance<N> for ExprGoal {
    fn distance(&self, x: &[f64; N]) -> Option<f64> {
        self.0.as_ref().map(|d| d.eval(x, 0.0))
    }
}

/// The reference control `u_ref(x, t)`, or none.
#[derive(Clone, Debug, Default)]
pub struct ExprReference(pub Option<Arc<[Expr]>>);

impl<const N: usize, const M: usize> ReferenceControl<N, M> for ExprReference {
    fn reference(&self, x: &[f64; N], t: f64) -> Option<[f64; M]> {
        self.0
            .as_ref()
            .map(|u| std::array::from_fn(|j| u[j].eval(x, t)))
    }
}

/// The plant of an expression-defined system.
pub type ExprPlant<const N: usize, const M: usize> = ComposedPlant<
    ExprDynamics<N, M>,
    ExprBarrier,
    ExprClf,
    ExprFeatures,
    M,
    ExprGoal,
    ExprReference,
>;

/// Its learning problem: states uniform in the band, the type's obstacles placed.
pub type ExprLearning<const N: usize, const M: usize> = BoxLearning<ExprPlant<N, M>, N, M>;
