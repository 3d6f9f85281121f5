//! Control barrier functions of any relative degree (paper Def. "hocbf",
//! eqs. "functions" and "constraint"), with the Lie derivatives computed
//! exactly by nested forward-mode dual numbers (`num-dual`).
//!
//! A barrier `b(x, t)` (its data — obstacle position, motion, radius — is the
//! [`BarrierFunction`] value itself) keeps the system in `b >= 0`. With linear
//! class-K functions `alpha_i(psi) = p_i psi`, the chain
//! `psi_0 = b`, `psi_i = dpsi_{i-1}/dt + p_i psi_{i-1}` (eq. "functions") gives
//! `psi_{m-1} = sum_k e_k L^k b` with `e_k` the coefficients of
//! `prod_{i<m} (s + p_i)`, and the HOCBF constraint (eq. "constraint") reads
//!
//! `Lg Lf^(m-1) b(x) u + [ sum_k e_k Lf^(k+1) b(x) + p_m psi_{m-1}(x) ] >= 0`,
//!
//! the paper's `Lf^m b + Lg Lf^(m-1) b u + O(b) + alpha_m(psi_{m-1}) >= 0`.
//! Derivatives along the flow include time: `L_F phi = grad_x phi . F + dphi/dt`,
//! so moving obstacles need nothing extra (`docs/method.md`, section 3).
//!
//! A Lie derivative is one directional derivative: evaluate `phi` at the dual
//! point `(x + eps F(x), t + eps)` and read the `eps` part; `L^k b` nests this
//! `k` times, one [`num_dual::Dual`] level each, exact to rounding. The control
//! coefficient `Lg_j Lf^(m-1) b` is the derivative of `L_{f + s g_j}^m b` in
//! `s` at `s = 0` (exact because `Lg Lf^k b = 0` for `k < m - 1`), with one more
//! dual level for `s`. The relative degree is therefore checked, not trusted:
//! [`Hocbf::row`] rejects a control that appears before derivative `m`, and
//! [`check_relative_degree`] also catches a degree set too low over a set of
//! the user's own states.
//!
//! Every hard row has the form `a . u + c >= 0` ([`Row`]). Hand-written closed
//! forms (the unicycle's disk row, the car's rows) are allowed as an
//! optimisation; tests check them equal to these automatic rows.

use num_dual::Dual;
use thiserror::Error;

use crate::core::system::{ControlAffine, Scalar};

/// A hard constraint `a . u + c >= 0` on the control `u ∈ R^M`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row<const M: usize> {
    /// Control coefficients `a`.
    pub a: [f64; M],
    /// Constant term `c`.
    pub c: f64,
}

impl<const M: usize> Default for Row<M> {
    fn default() -> Self {
        Self {
            a: [0.0; M],
            c: 0.0,
        }
    }
}

impl<const M: usize> Row<M> {
    /// `a . u + c`.
    pub fn value(&self, u: &[f64; M]) -> f64 {
        let mut s = self.c;
        for (a, u) in self.a.iter().zip(u) {
            s += a * u;
        }
        s
    }

    /// Every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.c.is_finite() && self.a.iter().all(|v| v.is_finite())
    }
}

/// The largest relative degree whose nested dual type is instantiated.
pub const MAX_RELATIVE_DEGREE: usize = 4;

/// A HOCBF row with the `psi` chain that decides admissibility (`docs/method.md`, section 8).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarrierRow<const M: usize> {
    /// The constraint row.
    pub row: Row<M>,
    /// `psi_0 = b, psi_1, ..., psi_{m-1}` (entries past the degree are 0).
    pub psi: [f64; MAX_RELATIVE_DEGREE],
    /// Relative degree `m`.
    pub degree: usize,
}

impl<const M: usize> BarrierRow<M> {
    /// A row of relative degree `psi.len()` with its `psi` chain.
    ///
    /// # Panics
    /// If `psi` is empty or longer than [`MAX_RELATIVE_DEGREE`] (a programming error).
    pub fn new(row: Row<M>, psi: &[f64]) -> Self {
        assert!(
            !psi.is_empty() && psi.len() <= MAX_RELATIVE_DEGREE,
            "BarrierRow::new: psi chain of length {}",
            psi.len()
        );
        let mut p = [0.0; MAX_RELATIVE_DEGREE];
        p[..psi.len()].copy_from_slice(psi);
        Self {
            row,
            psi: p,
            degree: psi.len(),
        }
    }

    /// `b = psi_0`.
    pub fn b(&self) -> f64 {
        self.psi[0]
    }

    /// The state lies in every set `C_i = {psi_{i-1} >= 0}` (the HOCBF's
    /// forward-invariance condition on the initial state).
    pub fn admissible(&self) -> bool {
        self.psi[..self.degree].iter().all(|p| *p >= 0.0)
    }
}

/// A scalar function `b(x, t)` whose sub-level set `b < 0` is unsafe.
pub trait BarrierFunction<const N: usize>: Sync {
    /// `b(x, t)`, generic over the scalar so that it can be differentiated.
    fn eval<S: Scalar>(&self, x: &[S; N], t: S) -> S;

    /// The safety margin reported as a run's clearance, negative exactly
    /// where `b < 0` (default: `b` itself). A barrier in squared units, such
    /// as `|p - o|^2 - r^2`, can report the distance `|p - o| - r` instead.
    fn clearance(&self, x: &[f64; N], t: f64) -> f64 {
        self.eval(x, t)
    }
}

/// Errors building a HOCBF row.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum HocbfError {
    /// The relative degree is outside `1..=MAX_RELATIVE_DEGREE`.
    #[error("relative degree {0} is not supported (1..={MAX_RELATIVE_DEGREE})")]
    UnsupportedDegree(usize),
    /// A gain is not a positive finite number.
    #[error("class-K gain p{index} = {value} must be positive and finite")]
    BadGain {
        /// 1-based gain index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The control shows up before derivative `m`: `Lg Lf^k b != 0` for `k < m - 1`.
    #[error("control appears in derivative {order} of b (|Lg Lf^{lower} b| = {magnitude:e}): the relative degree is below {degree}", lower = order - 1)]
    RelativeDegreeTooHigh {
        /// The assumed relative degree.
        degree: usize,
        /// The derivative order at which `u` appeared.
        order: usize,
        /// Size of the control coefficient found there.
        magnitude: f64,
    },
    /// `Lg Lf^(m-1) b` vanished on every state checked: the control never
    /// enters the row, so the degree is above `m` (or `b` does not depend on `u`).
    #[error("Lg Lf^{lower} b = 0 on all {states} states checked: the relative degree is above {degree}", lower = degree - 1)]
    RelativeDegreeTooLow {
        /// The assumed relative degree.
        degree: usize,
        /// States checked.
        states: usize,
    },
    /// A check failed at one of the user's states.
    #[error("state {index} {state}: {source}")]
    AtState {
        /// Index of the state in the list checked.
        index: usize,
        /// The state, printed.
        state: String,
        /// What failed there.
        source: Box<HocbfError>,
    },
    /// Some quantity in the row is NaN or infinite at this state (for
    /// instance `b = ||p - o|| - r` at `p = o`).
    #[error("HOCBF row undefined at this state (non-finite {what})")]
    Undefined {
        /// Which quantity was not finite.
        what: &'static str,
    },
}

/// A HOCBF of relative degree `m` with linear class-K gains `p_1..p_m`.
#[derive(Clone, Debug, PartialEq)]
pub struct Hocbf<B> {
    /// The barrier function `b(x, t)`.
    pub barrier: B,
    gains: [f64; MAX_RELATIVE_DEGREE],
    degree: usize,
}

/// Evaluates `(x + eps F(x), t + eps)` with `F = f + g u` on scalar `D`.
fn lift<Sys, D, const N: usize, const M: usize>(
    sys: &Sys,
    x: &[D; N],
    t: D,
    u: &[D; M],
) -> ([Dual<D>; N], Dual<D>)
where
    Sys: ControlAffine<N, M> + ?Sized,
    D: Scalar,
{
    let f = sys.drift(x, t);
    let g = sys.actuation(x, t);
    let y = std::array::from_fn(|i| {
        let mut fi = f[i];
        for j in 0..M {
            fi += g[i][j] * u[j];
        }
        Dual::new(x[i], fi)
    });
    (y, Dual::new(t, D::from(1.0)))
}

fn lie0<Sys, B, D, const N: usize, const M: usize>(
    _sys: &Sys,
    b: &B,
    x: &[D; N],
    t: D,
    _u: &[D; M],
) -> D
where
    Sys: ControlAffine<N, M> + ?Sized,
    B: BarrierFunction<N> + ?Sized,
    D: Scalar,
{
    b.eval(x, t)
}

macro_rules! lie_level {
    ($name:ident, $prev:ident) => {
        /// `L_F` applied once more: the `eps` part of the previous level at `(x + eps F(x), t + eps)`.
        fn $name<Sys, B, D, const N: usize, const M: usize>(
            sys: &Sys,
            b: &B,
            x: &[D; N],
            t: D,
            u: &[D; M],
        ) -> D
        where
            Sys: ControlAffine<N, M> + ?Sized,
            B: BarrierFunction<N> + ?Sized,
            D: Scalar,
        {
            let (y, ty) = lift(sys, x, t, u);
            let u_lifted = u.map(|uj| Dual::new(uj, D::from(0.0)));
            $prev(sys, b, &y, ty, &u_lifted).eps
        }
    };
}
lie_level!(lie1, lie0);
lie_level!(lie2, lie1);
lie_level!(lie3, lie2);
lie_level!(lie4, lie3);

/// `L_F^k b(x, t)` with `F = f + g u`, for `k <= MAX_RELATIVE_DEGREE`.
pub(crate) fn lie_k<Sys, B, D, const N: usize, const M: usize>(
    k: usize,
    sys: &Sys,
    b: &B,
    x: &[D; N],
    t: D,
    u: &[D; M],
) -> Result<D, HocbfError>
where
    Sys: ControlAffine<N, M> + ?Sized,
    B: BarrierFunction<N> + ?Sized,
    D: Scalar,
{
    Ok(match k {
        0 => lie0(sys, b, x, t, u),
        1 => lie1(sys, b, x, t, u),
        2 => lie2(sys, b, x, t, u),
        3 => lie3(sys, b, x, t, u),
        4 => lie4(sys, b, x, t, u),
        other => return Err(HocbfError::UnsupportedDegree(other)),
    })
}

impl<B> Hocbf<B> {
    /// A HOCBF whose relative degree is `gains.len()`; gains must be positive.
    ///
    /// ```
    /// use feasible::core::barrier::{DiskBarrier, Hocbf};
    /// let h = Hocbf::new(DiskBarrier { center: [0.0, 0.0], radius: 7.0 }, &[2.0, 0.5]).unwrap();
    /// assert_eq!(h.degree(), 2);
    /// assert!(Hocbf::new(DiskBarrier { center: [0.0, 0.0], radius: 7.0 }, &[2.0, -1.0]).is_err());
    /// ```
    pub fn new(barrier: B, gains: &[f64]) -> Result<Self, HocbfError> {
        let m = gains.len();
        if m == 0 || m > MAX_RELATIVE_DEGREE {
            return Err(HocbfError::UnsupportedDegree(m));
        }
        for (i, &p) in gains.iter().enumerate() {
            if !(p.is_finite() && p > 0.0) {
                return Err(HocbfError::BadGain {
                    index: i + 1,
                    value: p,
                });
            }
        }
        let mut g = [0.0; MAX_RELATIVE_DEGREE];
        g[..m].copy_from_slice(gains);
        Ok(Self {
            barrier,
            gains: g,
            degree: m,
        })
    }

    /// Relative degree `m`.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// Gains `p_1..p_m` of `alpha_i(psi) = p_i psi`.
    pub fn gains(&self) -> &[f64] {
        &self.gains[..self.degree]
    }

    /// The constraint row of eq. "constraint" at `(x, t)`, with its `psi` chain.
    ///
    /// Also checks the relative degree from below: a control coefficient
    /// `|Lg Lf^k b| > 1e-9 (1 + |Lf^k b|)` for `k < m - 1` is an error.
    pub fn row<Sys, const N: usize, const M: usize>(
        &self,
        sys: &Sys,
        x: &[f64; N],
        t: f64,
    ) -> Result<BarrierRow<M>, HocbfError>
    where
        Sys: ControlAffine<N, M> + ?Sized,
        B: BarrierFunction<N>,
    {
        let m = self.degree;
        // `L^k b` along `f` alone (k >= 1) is the real part of the first
        // control pass below (its controls are 0 + eps e_j): the same f64
        // operations, so no pass of its own.
        let mut lie_drift = [0.0; MAX_RELATIVE_DEGREE + 1];
        lie_drift[0] = self.barrier.eval(x, t);
        if M == 0 {
            for (k, l) in lie_drift.iter_mut().enumerate().take(m + 1).skip(1) {
                *l = lie_k(k, sys, &self.barrier, x, t, &[0.0; M])?;
            }
        }
        // Control coefficients at every order 1..=m: d/ds L_{f + s g_j}^k b at s = 0.
        let xs = x.map(|xi| Dual::new(xi, 0.0));
        let ts = Dual::new(t, 0.0);
        let mut a = [0.0; M];
        for (j, a_j) in a.iter_mut().enumerate() {
            let us: [Dual<f64>; M] =
                std::array::from_fn(|l| Dual::new(0.0, if l == j { 1.0 } else { 0.0 }));
            for (k, drift_k) in lie_drift.iter_mut().enumerate().take(m + 1).skip(1) {
                let value = lie_k(k, sys, &self.barrier, &xs, ts, &us)?;
                if j == 0 {
                    *drift_k = value.re;
                }
                if k < m {
                    let tol = 1e-9 * (1.0 + drift_k.abs());
                    if value.eps.abs() > tol {
                        return Err(HocbfError::RelativeDegreeTooHigh {
                            degree: m,
                            order: k,
                            magnitude: value.eps.abs(),
                        });
                    }
                } else {
                    *a_j = value.eps;
                }
            }
        }
        // psi_i = sum_k coeffs_k L^k b with coeffs of prod_{j<=i} (s + p_j); after
        // the loop the coefficients are the e_k of psi_{m-1}.
        let mut psi = [0.0; MAX_RELATIVE_DEGREE];
        let mut coeffs = [0.0; MAX_RELATIVE_DEGREE + 1];
        coeffs[0] = 1.0;
        psi[0] = lie_drift[0];
        for (i, &p) in self.gains[..m - 1].iter().enumerate() {
            // Multiply the polynomial of degree i by (s + p).
            for k in (0..=i + 1).rev() {
                let lower = if k > 0 { coeffs[k - 1] } else { 0.0 };
                coeffs[k] = p * coeffs[k] + lower;
            }
            psi[i + 1] = (0..=i + 1).map(|k| coeffs[k] * lie_drift[k]).sum();
        }
        let c = (0..m).map(|k| coeffs[k] * lie_drift[k + 1]).sum::<f64>()
            + self.gains[m - 1] * psi[m - 1];
        if !c.is_finite() {
            return Err(HocbfError::Undefined {
                what: "constant term",
            });
        }
        if a.iter().any(|v| !v.is_finite()) {
            return Err(HocbfError::Undefined {
                what: "control coefficient",
            });
        }
        if psi[..m].iter().any(|v| !v.is_finite()) {
            return Err(HocbfError::Undefined { what: "psi chain" });
        }
        Ok(BarrierRow {
            row: Row { a, c },
            psi,
            degree: m,
        })
    }
}

/// What [`check_relative_degree`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DegreeCheck {
    /// States checked.
    pub states: usize,
    /// States where the control coefficient `Lg Lf^(m-1) b` vanished
    /// (legitimate at some states, e.g. a unicycle at rest).
    pub control_free: usize,
}

/// Checks the relative degree of `hocbf` on the user's own states `(x, t)`:
/// an error names the first state where the control appears before
/// derivative `m` (degree too high), or says that `Lg Lf^(m-1) b` vanished on
/// every state (degree too low: the row would never constrain `u`).
///
/// ```
/// use feasible::core::barrier::{DiskBarrier, Hocbf, check_relative_degree};
/// use feasible::systems::unicycle::Unicycle;
/// let states = [([10.0, 0.0, 1.0, 1.0], 0.0), ([0.0, 12.0, -2.0, 0.5], 0.0)];
/// let disk = DiskBarrier { center: [0.0, 0.0], radius: 7.0 };
/// // The disk is relative degree 2 for the unicycle ...
/// let ok = check_relative_degree(&Unicycle, &Hocbf::new(disk, &[2.0, 0.5]).unwrap(), &states);
/// assert_eq!(ok.unwrap().states, 2);
/// // ... so degree 1 never sees the control, and degree 3 sees it too early.
/// assert!(check_relative_degree(&Unicycle, &Hocbf::new(disk, &[1.0]).unwrap(), &states).is_err());
/// assert!(check_relative_degree(&Unicycle, &Hocbf::new(disk, &[1.0, 1.0, 1.0]).unwrap(), &states).is_err());
/// ```
pub fn check_relative_degree<Sys, B, const N: usize, const M: usize>(
    sys: &Sys,
    hocbf: &Hocbf<B>,
    states: &[([f64; N], f64)],
) -> Result<DegreeCheck, HocbfError>
where
    Sys: ControlAffine<N, M> + ?Sized,
    B: BarrierFunction<N>,
{
    let mut control_free = 0;
    for (index, (x, t)) in states.iter().enumerate() {
        let row = hocbf
            .row::<Sys, N, M>(sys, x, *t)
            .map_err(|e| HocbfError::AtState {
                index,
                state: format!("{x:?} at t = {t}"),
                source: Box::new(e),
            })?;
        let scale = 1.0 + row.row.c.abs();
        if row.row.a.iter().all(|a| a.abs() <= 1e-12 * scale) {
            control_free += 1;
        }
    }
    if !states.is_empty() && control_free == states.len() {
        return Err(HocbfError::RelativeDegreeTooLow {
            degree: hocbf.degree(),
            states: states.len(),
        });
    }
    Ok(DegreeCheck {
        states: states.len(),
        control_free,
    })
}

/// `b(x) = ||(x_0, x_1) - o|| - r`: a static disk of radius `r` at `o` in the
/// first two state coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiskBarrier {
    /// Centre `o`.
    pub center: [f64; 2],
    /// Safe distance `r`.
    pub radius: f64,
}

impl<const N: usize> BarrierFunction<N> for DiskBarrier {
    fn eval<S: Scalar>(&self, x: &[S; N], _t: S) -> S {
        let dx = x[0] - self.center[0];
        let dy = x[1] - self.center[1];
        (dx * dx + dy * dy).sqrt() - self.radius
    }
}

/// Wraps an angle into `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = a.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_half_open() {
        use std::f64::consts::PI;
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert_eq!(wrap_angle(0.3), 0.3);
    }

    struct Integrator;
    impl ControlAffine<2, 2> for Integrator {
        fn state_names(&self) -> [&'static str; 2] {
            ["x", "y"]
        }
        fn control_names(&self) -> [&'static str; 2] {
            ["ux", "uy"]
        }
        fn drift<S: Scalar>(&self, _x: &[S; 2], _t: S) -> [S; 2] {
            [S::from(0.0), S::from(0.0)]
        }
        fn actuation<S: Scalar>(&self, _x: &[S; 2], _t: S) -> [[S; 2]; 2] {
            [[S::from(1.0), S::from(0.0)], [S::from(0.0), S::from(1.0)]]
        }
    }

    /// Relative degree 1 on `x' = u` reduces to the ordinary CBF `grad b . u + p b`.
    #[test]
    fn degree_one_is_the_ordinary_cbf() {
        let h = Hocbf::new(
            DiskBarrier {
                center: [0.0, 0.0],
                radius: 1.0,
            },
            &[3.0],
        )
        .unwrap();
        let row = h.row(&Integrator, &[3.0, 4.0], 0.0).unwrap();
        assert!((row.row.a[0] - 0.6).abs() < 1e-15);
        assert!((row.row.a[1] - 0.8).abs() < 1e-15);
        assert!((row.row.c - 3.0 * 4.0).abs() < 1e-14);
        assert_eq!(row.degree, 1);
        assert_eq!(row.b(), 4.0);
    }

    /// A disk moving at constant velocity `w`: `b = ||p - o - w t|| - r`, so
    /// for `x' = u` the row is `n . u - n . w + p b >= 0` with `n` the unit
    /// normal: time enters through `db/dt`.
    #[test]
    fn time_varying_barrier_includes_db_dt() {
        struct Moving;
        impl BarrierFunction<2> for Moving {
            fn eval<S: Scalar>(&self, x: &[S; 2], t: S) -> S {
                let dx = x[0] - t * 2.0;
                let dy = x[1] - t * 1.0;
                (dx * dx + dy * dy).sqrt() - 1.0
            }
        }
        let h = Hocbf::new(Moving, &[3.0]).unwrap();
        // At t = 1 the centre is (2, 1); the robot at (5, 5): n = (0.6, 0.8), b = 4.
        let row = h.row(&Integrator, &[5.0, 5.0], 1.0).unwrap();
        assert!((row.row.a[0] - 0.6).abs() < 1e-15);
        assert!((row.row.a[1] - 0.8).abs() < 1e-15);
        let expected = -(0.6 * 2.0 + 0.8 * 1.0) + 3.0 * 4.0;
        assert!((row.row.c - expected).abs() < 1e-13, "{}", row.row.c);
    }

    /// A triple integrator with `b = x0`: relative degree 3.
    #[test]
    fn degree_three_chain_on_triple_integrator() {
        struct Triple;
        impl ControlAffine<3, 1> for Triple {
            fn state_names(&self) -> [&'static str; 3] {
                ["p", "v", "a"]
            }
            fn control_names(&self) -> [&'static str; 1] {
                ["j"]
            }
            fn drift<S: Scalar>(&self, x: &[S; 3], _t: S) -> [S; 3] {
                [x[1], x[2], S::from(0.0)]
            }
            fn actuation<S: Scalar>(&self, _x: &[S; 3], _t: S) -> [[S; 1]; 3] {
                [[S::from(0.0)], [S::from(0.0)], [S::from(1.0)]]
            }
        }
        struct Position;
        impl BarrierFunction<3> for Position {
            fn eval<S: Scalar>(&self, x: &[S; 3], _t: S) -> S {
                x[0]
            }
        }
        let (p1, p2, p3) = (1.0, 2.0, 3.0);
        let h = Hocbf::new(Position, &[p1, p2, p3]).unwrap();
        let (x0, x1, x2) = (0.5, -0.25, 0.125);
        let row = h.row(&Triple, &[x0, x1, x2], 0.0).unwrap();
        // psi2 = x2 + (p1+p2) x1 + p1 p2 x0; row: u + (p1+p2) x2 + p1p2 x1 + p3 psi2.
        let psi2 = x2 + (p1 + p2) * x1 + p1 * p2 * x0;
        assert!((row.row.a[0] - 1.0).abs() < 1e-15);
        assert!((row.row.c - ((p1 + p2) * x2 + p1 * p2 * x1 + p3 * psi2)).abs() < 1e-14);
        assert!((row.psi[2] - psi2).abs() < 1e-15);
        assert!((row.psi[1] - (x1 + p1 * x0)).abs() < 1e-15);
        // Assuming degree 4 on the same system is caught at the state.
        let wrong = Hocbf::new(Position, &[1.0, 1.0, 1.0, 1.0]).unwrap();
        assert!(matches!(
            wrong.row(&Triple, &[x0, x1, x2], 0.0),
            Err(HocbfError::RelativeDegreeTooHigh { order: 3, .. })
        ));
        // Degree 2 never sees the control: caught over states.
        let low = Hocbf::new(Position, &[1.0, 1.0]).unwrap();
        let states = [([x0, x1, x2], 0.0), ([1.0, 2.0, 3.0], 0.0)];
        assert!(matches!(
            check_relative_degree(&Triple, &low, &states),
            Err(HocbfError::RelativeDegreeTooLow {
                degree: 2,
                states: 2
            })
        ));
        assert!(matches!(
            check_relative_degree(&Triple, &wrong, &states),
            Err(HocbfError::AtState { index: 0, .. })
        ));
    }
}
