//! Control-affine systems `dx/dt = f(x, t) + g(x, t) u` (paper eq. "affine",
//! with time allowed for a time-varying plant),
//! with `x ∈ R^N` and `u ∈ R^M` fixed at compile time.
//!
//! A [`ControlAffine`] system writes its drift `f` and actuation `g` once,
//! generic over the [`Scalar`]: the same code runs on `f64` for simulation
//! and on nested dual numbers for the exact Lie derivatives of
//! [`crate::core::barrier`] and [`crate::core::clf`]. Time is a zero-order
//! hold (paper §II, "piece-wise constant control"): [`ControlAffine::step`]
//! integrates one interval with `u` held. Its default is classical RK4 with
//! [`RK4_SUBSTEPS`] substeps ([`rk4_zoh`]); a system with an exact step (the
//! unicycle of [`crate::systems::unicycle`]) overrides it
//! (`docs/method.md`, section 2).

use num_dual::DualNum;

/// Scalars on which `f`, `g`, barriers, CLFs and features are evaluated:
/// `f64` and (nested) forward-mode dual numbers over it.
pub trait Scalar: DualNum<Primitive = f64> + Copy {}
impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

/// Substeps of the default RK4 zero-order-hold step ([`rk4_zoh`]).
///
/// Four substeps of `dt / 4` make the local error of classical RK4 about
/// `(dt/4)^5 ‖f^(5)‖ / 120` per substep: below 1e-12 for the smooth vehicle
/// models of this crate at `dt = 0.1 s`, at four times the cost of one step.
pub const RK4_SUBSTEPS: usize = 4;

/// A control-affine system `dx/dt = f(x) + g(x) u` with `N` states and `M` controls.
///
/// ```
/// use feasible::core::system::{ControlAffine, Scalar};
/// /// A double integrator: position and velocity, acceleration as control.
/// struct DoubleIntegrator;
/// impl ControlAffine<2, 1> for DoubleIntegrator {
///     fn state_names(&self) -> [&'static str; 2] { ["p", "v"] }
///     fn control_names(&self) -> [&'static str; 1] { ["a"] }
///     fn drift<S: Scalar>(&self, x: &[S; 2], _t: S) -> [S; 2] { [x[1], S::from(0.0)] }
///     fn actuation<S: Scalar>(&self, _x: &[S; 2], _t: S) -> [[S; 1]; 2] {
///         [[S::from(0.0)], [S::from(1.0)]]
///     }
/// }
/// // The default step is RK4 with zero-order hold: exact for this linear system.
/// let x = DoubleIntegrator.step(&[0.0, 1.0], &[2.0], 0.0, 0.5);
/// assert!((x[0] - (0.5 + 0.25)).abs() < 1e-14 && (x[1] - 2.0).abs() < 1e-14);
/// ```
pub trait ControlAffine<const N: usize, const M: usize>: Sync {
    /// Names of the state coordinates (CSV headers, messages); a system
    /// defined at run time (expressions) lends its own.
    fn state_names(&self) -> [&str; N];
    /// Names of the controls.
    fn control_names(&self) -> [&str; M];
    /// Drift `f(x, t)`. Time is a scalar like the states, so that the Lie
    /// derivatives of a time-varying plant are exact in `t` too; a
    /// time-invariant system ignores it.
    fn drift<S: Scalar>(&self, x: &[S; N], t: S) -> [S; N];
    /// Actuation `g(x, t)`: row `i` holds `g_i1 .. g_iM`.
    fn actuation<S: Scalar>(&self, x: &[S; N], t: S) -> [[S; M]; N];

    /// `f(x, t) + g(x, t) u`.
    fn vector_field(&self, x: &[f64; N], u: &[f64; M], t: f64) -> [f64; N] {
        let mut out = self.drift(x, t);
        let g = self.actuation(x, t);
        for (o, gi) in out.iter_mut().zip(&g) {
            for (gij, uj) in gi.iter().zip(u) {
                *o += gij * uj;
            }
        }
        out
    }

    /// One zero-order-hold step from time `t` of length `dt` with `u` held constant.
    ///
    /// Default: [`rk4_zoh`] with [`RK4_SUBSTEPS`] substeps.
    fn step(&self, x: &[f64; N], u: &[f64; M], t: f64, dt: f64) -> [f64; N] {
        rk4_zoh(self, x, u, t, dt, RK4_SUBSTEPS)
    }
}

/// Classical fourth-order Runge–Kutta from time `t` over `dt` in `substeps`
/// equal substeps, with the control held (zero-order hold).
pub fn rk4_zoh<Sys, const N: usize, const M: usize>(
    sys: &Sys,
    x: &[f64; N],
    u: &[f64; M],
    t: f64,
    dt: f64,
    substeps: usize,
) -> [f64; N]
where
    Sys: ControlAffine<N, M> + ?Sized,
{
    rk4_with(x, t, dt, substeps, |x, t| sys.vector_field(x, u, t))
}

/// [`rk4_zoh`] on any vector field `field(x, t)` (the control already held in
/// it): a system that evaluates `f + g u` faster with state of its own (the
/// compiled expressions of [`crate::systems::expr`]) steps through this.
pub fn rk4_with<const N: usize>(
    x: &[f64; N],
    t: f64,
    dt: f64,
    substeps: usize,
    mut field: impl FnMut(&[f64; N], f64) -> [f64; N],
) -> [f64; N] {
    let substeps = substeps.max(1);
    let h = dt / substeps as f64;
    let mut x = *x;
    let along = |x: &[f64; N], k: &[f64; N], s: f64| -> [f64; N] {
        std::array::from_fn(|i| x[i] + s * k[i])
    };
    for s in 0..substeps {
        let ts = t + s as f64 * h;
        let k1 = field(&x, ts);
        let k2 = field(&along(&x, &k1, 0.5 * h), ts + 0.5 * h);
        let k3 = field(&along(&x, &k2, 0.5 * h), ts + 0.5 * h);
        let k4 = field(&along(&x, &k3, h), ts + h);
        for i in 0..N {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    x
}

/// Index of the first non-finite entry of `v`, if any.
pub fn first_non_finite(v: &[f64]) -> Option<usize> {
    v.iter().position(|x| !x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x' = -x + u`: the zero-order-hold solution is `x e^{-h} + u (1 - e^{-h})`.
    struct Decay;
    impl ControlAffine<1, 1> for Decay {
        fn state_names(&self) -> [&'static str; 1] {
            ["x"]
        }
        fn control_names(&self) -> [&'static str; 1] {
            ["u"]
        }
        fn drift<S: Scalar>(&self, x: &[S; 1], _t: S) -> [S; 1] {
            [-x[0]]
        }
        fn actuation<S: Scalar>(&self, _x: &[S; 1], _t: S) -> [[S; 1]; 1] {
            [[S::from(1.0)]]
        }
    }

    #[test]
    fn rk4_matches_the_exact_zero_order_hold_solution() {
        for (x0, u, dt) in [(1.0, 0.0, 0.1), (-2.0, 3.0, 0.1), (0.5, -1.0, 1.0)] {
            let exact = x0 * f64::exp(-dt) + u * (1.0 - f64::exp(-dt));
            let got = Decay.step(&[x0], &[u], 0.0, dt)[0];
            // Local error of RK4 with 4 substeps: ~ (dt/4)^5 / 120 per substep.
            let bound = 4.0 * (dt / 4.0_f64).powi(5) / 120.0 * (x0.abs() + u.abs()) + 1e-15;
            assert!((got - exact).abs() <= bound, "{got} vs {exact}");
        }
    }
}
