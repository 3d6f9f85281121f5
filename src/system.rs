//! Control-affine systems `x' = f(x) + g(x) u` (paper eq. "affine") and the
//! unicycle robot of the case studies (paper eq. "robot", SPEC §1–2).
//!
//! A [`ControlAffine`] system exposes its drift `f` and actuation `g` generically
//! over the scalar type, so that the same code evaluates them on `f64` for
//! simulation and on nested dual numbers for the automatic Lie derivatives of
//! [`crate::hocbf`]. Time is a zero-order hold (paper §II, "piece-wise constant
//! control"): [`ControlAffine::step`] integrates one interval with the control held.
//! The robot overrides it with the exact closed-form step of SPEC §2.

use num_dual::DualNum;

/// Scalars on which `f`, `g` and barrier functions are evaluated: `f64` and
/// (nested) forward-mode dual numbers over it.
pub trait Scalar: DualNum<Primitive = f64> + Copy {}
impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

/// A control-affine system `x' = f(x) + g(x) u` with `x ∈ R^n`, `u ∈ R^q`.
///
/// `f` and `g` are written once, generic over the scalar `D`, so that
/// forward-mode automatic differentiation can evaluate them on dual numbers.
pub trait ControlAffine: Sync {
    /// State dimension `n`.
    fn state_dim(&self) -> usize;
    /// Control dimension `q`.
    fn control_dim(&self) -> usize;
    /// Drift `f(x)`, written into `out` (length `n`).
    fn drift<D: Scalar>(&self, x: &[D], out: &mut [D]);
    /// Actuation `g(x)`, row-major `n × q`, written into `out` (length `n q`).
    fn actuation<D: Scalar>(&self, x: &[D], out: &mut [D]);

    /// Vector field `f(x) + g(x) u` at `x` (length `n`).
    fn vector_field(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let (n, q) = (self.state_dim(), self.control_dim());
        self.drift(x, out);
        let mut g = vec![0.0; n * q];
        self.actuation(x, &mut g);
        for i in 0..n {
            for j in 0..q {
                out[i] += g[i * q + j] * u[j];
            }
        }
    }

    /// One zero-order-hold step of length `dt` with `u` held constant.
    ///
    /// The default is classical fourth-order Runge–Kutta; systems with an exact
    /// step (the robot) override it.
    fn step(&self, x: &[f64], u: &[f64], dt: f64, out: &mut [f64]) {
        let n = self.state_dim();
        let mut k1 = vec![0.0; n];
        let mut k2 = vec![0.0; n];
        let mut k3 = vec![0.0; n];
        let mut k4 = vec![0.0; n];
        let mut tmp = vec![0.0; n];
        self.vector_field(x, u, &mut k1);
        for i in 0..n {
            tmp[i] = x[i] + 0.5 * dt * k1[i];
        }
        self.vector_field(&tmp, u, &mut k2);
        for i in 0..n {
            tmp[i] = x[i] + 0.5 * dt * k2[i];
        }
        self.vector_field(&tmp, u, &mut k3);
        for i in 0..n {
            tmp[i] = x[i] + dt * k3[i];
        }
        self.vector_field(&tmp, u, &mut k4);
        for i in 0..n {
            out[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

/// The unicycle robot of SPEC §1: state `(x, y, θ, v)`, control `(u1, u2)`,
/// `x' = v cos θ`, `y' = v sin θ`, `θ' = u1`, `v' = u2`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Unicycle;

/// Robot state `(x, y, θ, v)`.
pub type RobotState = [f64; 4];

/// Robot control `(u1, u2)`: turn rate and acceleration.
pub type RobotControl = [f64; 2];

impl ControlAffine for Unicycle {
    fn state_dim(&self) -> usize {
        4
    }
    fn control_dim(&self) -> usize {
        2
    }
    fn drift<D: Scalar>(&self, x: &[D], out: &mut [D]) {
        out[0] = x[3] * x[2].cos();
        out[1] = x[3] * x[2].sin();
        out[2] = D::from(0.0);
        out[3] = D::from(0.0);
    }
    fn actuation<D: Scalar>(&self, _x: &[D], out: &mut [D]) {
        for o in out.iter_mut() {
            *o = D::from(0.0);
        }
        out[2 * 2] = D::from(1.0);
        out[3 * 2 + 1] = D::from(1.0);
    }
    fn step(&self, x: &[f64], u: &[f64], dt: f64, out: &mut [f64]) {
        let next = unicycle_exact_step(&[x[0], x[1], x[2], x[3]], &[u[0], u[1]], dt);
        out[..4].copy_from_slice(&next);
    }
}

/// Eight-point Gauss–Legendre nodes on `[-1, 1]` (positive half; the rule is symmetric).
const GL8_NODES: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
/// Weights matching [`GL8_NODES`].
const GL8_WEIGHTS: [f64; 4] = [
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

/// Below this `|u1 dt|` the position integral uses Gauss–Legendre quadrature
/// instead of the closed form, whose `1/u1²` term cancels digits as `u1 → 0`.
///
/// With 8 nodes the rule integrates `(v0 + u2 t) cos(θ0 + u1 t)` to a relative
/// error below `(u1 dt)^16 / 16!` (< 1e-18 at 0.5), so both branches are exact
/// to machine precision.
pub const QUADRATURE_TURN_THRESHOLD: f64 = 0.5;

/// Exact zero-order-hold step of the unicycle (SPEC §2).
///
/// With `u` held, `θ(t) = θ0 + u1 t`, `v(t) = v0 + u2 t` and
/// `x(dt) = x0 + ∫₀^dt v(t) cos θ(t) dt` (likewise `y` with `sin`). For
/// `|u1 dt| ≥ 0.5` the integral is the closed form obtained by parts,
/// `Δx = [v(dt) sin θ(dt) − v0 sin θ0]/u1 + u2 [cos θ(dt) − cos θ0]/u1²`;
/// below, an 8-point Gauss–Legendre rule, exact to machine precision there.
///
/// ```
/// use feasible::system::unicycle_exact_step;
/// // Straight line at constant acceleration: x = v0 t + u2 t²/2.
/// let s = unicycle_exact_step(&[0.0, 0.0, 0.0, 1.0], &[0.0, 0.5], 0.1);
/// assert!((s[0] - (0.1 + 0.5 * 0.01 / 2.0)).abs() < 1e-15);
/// assert!((s[3] - 1.05).abs() < 1e-15);
/// ```
pub fn unicycle_exact_step(s: &RobotState, u: &RobotControl, dt: f64) -> RobotState {
    let [x0, y0, th0, v0] = *s;
    let [u1, u2] = *u;
    let th1 = th0 + u1 * dt;
    let v1 = v0 + u2 * dt;
    let (dx, dy) = if (u1 * dt).abs() >= QUADRATURE_TURN_THRESHOLD {
        let (s0, c0) = th0.sin_cos();
        let (s1, c1) = th1.sin_cos();
        let inv = 1.0 / u1;
        let dx = (v1 * s1 - v0 * s0) * inv + u2 * (c1 - c0) * inv * inv;
        let dy = -(v1 * c1 - v0 * c0) * inv + u2 * (s1 - s0) * inv * inv;
        (dx, dy)
    } else {
        let half = 0.5 * dt;
        let mut dx = 0.0;
        let mut dy = 0.0;
        for (node, w) in GL8_NODES.iter().zip(GL8_WEIGHTS.iter()) {
            for t in [half * (1.0 - node), half * (1.0 + node)] {
                let (st, ct) = (th0 + u1 * t).sin_cos();
                let vt = v0 + u2 * t;
                dx += w * vt * ct;
                dy += w * vt * st;
            }
        }
        (dx * half, dy * half)
    };
    [x0 + dx, y0 + dy, th1, v1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_step_matches_rk4_on_fine_grid() {
        let s = [1.0, -2.0, 0.7, 1.3];
        for u in [
            [0.2, -0.5],
            [1e-9, 0.3],
            [-3.0, 0.1],
            [0.0, 0.0],
            [5.0, 2.0],
        ] {
            let exact = unicycle_exact_step(&s, &u, 0.1);
            let mut x = s.to_vec();
            let mut next = vec![0.0; 4];
            for _ in 0..1000 {
                // RK4 on a 1e-4 grid as an independent oracle.
                Unicycle.vector_field(&x, &u, &mut next);
                let mut tmp = x.clone();
                let default_step = {
                    struct Generic;
                    impl ControlAffine for Generic {
                        fn state_dim(&self) -> usize {
                            4
                        }
                        fn control_dim(&self) -> usize {
                            2
                        }
                        fn drift<D: Scalar>(&self, x: &[D], out: &mut [D]) {
                            Unicycle.drift(x, out)
                        }
                        fn actuation<D: Scalar>(&self, x: &[D], out: &mut [D]) {
                            Unicycle.actuation(x, out)
                        }
                    }
                    Generic
                };
                default_step.step(&x, &u, 1e-4, &mut tmp);
                x = tmp;
            }
            for i in 0..4 {
                assert!((exact[i] - x[i]).abs() < 1e-12, "u={u:?} i={i}");
            }
        }
    }

    #[test]
    fn both_branches_agree_at_threshold() {
        let s = [0.0, 0.0, -1.1, 1.7];
        let u1 = QUADRATURE_TURN_THRESHOLD / 0.1;
        // The two inputs differ by 1e-12 relative, so the outputs may by ~1e-12.
        let a = unicycle_exact_step(&s, &[u1 * (1.0 + 1e-12), 0.4], 0.1);
        let b = unicycle_exact_step(&s, &[u1 * (1.0 - 1e-12), 0.4], 0.1);
        for i in 0..4 {
            assert!((a[i] - b[i]).abs() < 1e-11, "{i}: {} vs {}", a[i], b[i]);
        }
    }
}
