//! High-order control barrier functions of any relative degree `m` (paper
//! Def. "hocbf", eqs. "functions" and "constraint"), with the Lie derivatives
//! computed automatically by nested forward-mode dual numbers (`num-dual`).
//!
//! With linear class-K functions `alpha_i(psi) = p_i psi` (SPEC §3), the chain
//! `psi_0 = b`, `psi_i = psi_{i-1}' + p_i psi_{i-1}` (eq. "functions") gives
//! `psi_{m-1} = sum_k e_k Lf^k b`, where `e_k` are the coefficients of
//! `prod_{i<m} (s + p_i)`, and the HOCBF constraint (eq. "constraint") reads
//!
//! `Lg Lf^(m-1) b(x) u + [ sum_k e_k Lf^(k+1) b(x) + p_m psi_{m-1}(x) ] >= 0`,
//!
//! which is the term `Lf^m b + O(b) + alpha_m(psi_{m-1})` of the paper.
//!
//! A Lie derivative `L_F phi(x) = grad phi(x) . F(x)` is one directional
//! derivative: evaluate `phi` at the dual point `x + eps F(x)` and read the
//! `eps` part. `L_F^k b` nests this `k` times, each level one more
//! [`num_dual::Dual`] wrapper, so the result is exact to rounding. The control
//! part `Lg_j Lf^(m-1) b` is read as the derivative of `L_{f + s g_j}^m b`
//! with respect to `s` at `s = 0` (exact because `Lg Lf^k b = 0` for
//! `k < m - 1`), using one more dual level for `s`.
//!
//! Relative degrees 1 to [`MAX_RELATIVE_DEGREE`] are supported; the closed
//! forms of [`crate::barrier`] are used on the hot path and checked against
//! this module in tests.

use num_dual::Dual;
use thiserror::Error;

use crate::system::{ControlAffine, Scalar};

/// The largest relative degree whose nested dual type is instantiated.
pub const MAX_RELATIVE_DEGREE: usize = 4;

/// A scalar function `b(x)` whose sub-level set `b < 0` is unsafe.
pub trait BarrierFunction: Sync {
    /// `b(x)`, generic over the scalar so that it can be differentiated.
    fn eval<D: Scalar>(&self, x: &[D]) -> D;
}

/// Errors building a HOCBF row.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum HocbfError {
    /// The relative degree is outside `1..=MAX_RELATIVE_DEGREE`.
    #[error("relative degree {0} is not supported (1..={MAX_RELATIVE_DEGREE})")]
    UnsupportedDegree(usize),
    /// The number of class-K gains does not equal the relative degree.
    #[error("{got} class-K gains given for relative degree {degree}")]
    GainCount {
        /// Relative degree `m`.
        degree: usize,
        /// Number of gains given.
        got: usize,
    },
    /// A gain is not a positive finite number.
    #[error("class-K gain p{index} = {value} must be positive and finite")]
    BadGain {
        /// 1-based gain index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The state has the wrong length.
    #[error("state has {got} entries, the system has {expected}")]
    StateDimension {
        /// System state dimension.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// The control shows up before derivative `m`: `Lg Lf^k b != 0` for `k < m - 1`.
    #[error("control appears in derivative {order} of b (|Lg Lf^{lower} b| = {magnitude:e}): relative degree is below {degree}", lower = order - 1)]
    RelativeDegreeTooHigh {
        /// The assumed relative degree.
        degree: usize,
        /// The derivative order at which `u` appeared.
        order: usize,
        /// Size of the control coefficient found there.
        magnitude: f64,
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
    /// The barrier function `b(x)`.
    pub barrier: B,
    /// Gains `p_i` of `alpha_i(psi) = p_i psi`, `i = 1..=m`.
    pub gains: Vec<f64>,
}

/// One evaluated HOCBF constraint `a . u + c >= 0` with its `psi` chain.
#[derive(Clone, Debug, PartialEq)]
pub struct HocbfRow {
    /// Control coefficients `Lg Lf^(m-1) b(x)` (length `q`).
    pub a: Vec<f64>,
    /// Constant `sum_k e_k Lf^(k+1) b + p_m psi_{m-1}`.
    pub c: f64,
    /// `psi_0 = b, psi_1, ..., psi_{m-1}` at `x` (membership of the sets `C_i`).
    pub psi: Vec<f64>,
    /// `Lf^k b(x)` for `k = 0..=m`.
    pub lie_drift: Vec<f64>,
}

/// Evaluates `x + eps F(x)` with `F = f + g u` on scalar `D`, lifting to `Dual<D>`.
fn lift<S: ControlAffine, D: Scalar>(sys: &S, x: &[D], u: &[D]) -> Vec<Dual<D>> {
    let (n, q) = (sys.state_dim(), sys.control_dim());
    let mut f = vec![D::from(0.0); n];
    let mut g = vec![D::from(0.0); n * q];
    sys.drift(x, &mut f);
    sys.actuation(x, &mut g);
    (0..n)
        .map(|i| {
            let mut fi = f[i];
            for j in 0..q {
                fi += g[i * q + j] * u[j];
            }
            Dual::new(x[i], fi)
        })
        .collect()
}

fn lie0<S: ControlAffine, B: BarrierFunction, D: Scalar>(_sys: &S, b: &B, x: &[D], _u: &[D]) -> D {
    b.eval(x)
}

macro_rules! lie_level {
    ($name:ident, $prev:ident) => {
        /// `L_F` applied once more: the `eps` part of the previous level at `x + eps F(x)`.
        fn $name<S: ControlAffine, B: BarrierFunction, D: Scalar>(
            sys: &S,
            b: &B,
            x: &[D],
            u: &[D],
        ) -> D {
            let y = lift(sys, x, u);
            let u_lifted: Vec<Dual<D>> = u.iter().map(|&uj| Dual::new(uj, D::from(0.0))).collect();
            $prev(sys, b, &y, &u_lifted).eps
        }
    };
}
lie_level!(lie1, lie0);
lie_level!(lie2, lie1);
lie_level!(lie3, lie2);
lie_level!(lie4, lie3);

/// `L_F^k b(x)` with `F = f + g u`, for `k <= MAX_RELATIVE_DEGREE`.
fn lie_k<S: ControlAffine, B: BarrierFunction, D: Scalar>(
    k: usize,
    sys: &S,
    b: &B,
    x: &[D],
    u: &[D],
) -> Result<D, HocbfError> {
    Ok(match k {
        0 => lie0(sys, b, x, u),
        1 => lie1(sys, b, x, u),
        2 => lie2(sys, b, x, u),
        3 => lie3(sys, b, x, u),
        4 => lie4(sys, b, x, u),
        other => return Err(HocbfError::UnsupportedDegree(other)),
    })
}

impl<B: BarrierFunction> Hocbf<B> {
    /// A HOCBF with `gains.len()` = relative degree `m`; gains must be positive.
    pub fn new(barrier: B, gains: Vec<f64>) -> Result<Self, HocbfError> {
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
        Ok(Self { barrier, gains })
    }

    /// Relative degree `m`.
    pub fn degree(&self) -> usize {
        self.gains.len()
    }

    /// The constraint row of eq. "constraint" at state `x`.
    ///
    /// Also checks the relative degree: a control coefficient
    /// `|Lg Lf^k b| > 1e-9 (1 + |Lf^k b|)` for `k < m - 1` is an error.
    pub fn row<S: ControlAffine>(&self, sys: &S, x: &[f64]) -> Result<HocbfRow, HocbfError> {
        let (n, q) = (sys.state_dim(), sys.control_dim());
        if x.len() != n {
            return Err(HocbfError::StateDimension {
                expected: n,
                got: x.len(),
            });
        }
        let m = self.degree();
        let zero_u = vec![0.0; q];
        let mut lie_drift = Vec::with_capacity(m + 1);
        for k in 0..=m {
            lie_drift.push(lie_k(k, sys, &self.barrier, x, &zero_u)?);
        }
        // Control coefficients at every order 1..=m: d/ds L_{f + s g_j}^k b at s = 0.
        let xs: Vec<Dual<f64>> = x.iter().map(|&xi| Dual::new(xi, 0.0)).collect();
        let mut a = vec![0.0; q];
        for j in 0..q {
            let us: Vec<Dual<f64>> = (0..q)
                .map(|l| Dual::new(0.0, if l == j { 1.0 } else { 0.0 }))
                .collect();
            for k in 1..=m {
                let value = lie_k(k, sys, &self.barrier, &xs, &us)?;
                if k < m {
                    let tol = 1e-9 * (1.0 + lie_drift[k].abs());
                    if value.eps.abs() > tol {
                        return Err(HocbfError::RelativeDegreeTooHigh {
                            degree: m,
                            order: k,
                            magnitude: value.eps.abs(),
                        });
                    }
                } else {
                    a[j] = value.eps;
                }
            }
        }
        // psi_i = sum_k coeffs_k Lf^k b with coeffs of prod_{j<=i} (s + p_j); after
        // the loop the coefficients are the e_k of psi_{m-1}.
        let mut psi = Vec::with_capacity(m);
        let mut coeffs = vec![1.0];
        psi.push(lie_drift[0]);
        for &p in &self.gains[..m - 1] {
            let mut next = vec![0.0; coeffs.len() + 1];
            for (k, &ck) in coeffs.iter().enumerate() {
                next[k] += p * ck;
                next[k + 1] += ck;
            }
            coeffs = next;
            psi.push(coeffs.iter().zip(&lie_drift).map(|(c, l)| c * l).sum());
        }
        let psi_last = psi[m - 1];
        let c = coeffs
            .iter()
            .enumerate()
            .map(|(k, ek)| ek * lie_drift[k + 1])
            .sum::<f64>()
            + self.gains[m - 1] * psi_last;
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
        if psi.iter().any(|v| !v.is_finite()) {
            return Err(HocbfError::Undefined { what: "psi chain" });
        }
        Ok(HocbfRow {
            a,
            c,
            psi,
            lie_drift,
        })
    }
}

/// `b(x) = ||(x_0, x_1) - o|| - r`: a disk of radius `r` at `o` in the first two states.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiskBarrier {
    /// Centre `o`.
    pub center: [f64; 2],
    /// Safe distance `r`.
    pub radius: f64,
}

impl BarrierFunction for DiskBarrier {
    fn eval<D: Scalar>(&self, x: &[D]) -> D {
        let dx = x[0] - self.center[0];
        let dy = x[1] - self.center[1];
        (dx * dx + dy * dy).sqrt() - self.radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::barrier::circle_row;
    use crate::system::Unicycle;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(5000))]
        /// The automatic row equals the SPEC §3 closed form to 1e-12.
        #[test]
        fn automatic_circle_row_equals_closed_form(
            x in -30.0..30.0f64, y in -30.0..30.0f64, th in -4.0..4.0f64, v in 0.0..2.5f64,
            ox in -10.0..10.0f64, oy in -10.0..10.0f64,
        ) {
            let d = ((x - ox).powi(2) + (y - oy).powi(2)).sqrt();
            prop_assume!(d > 0.5);
            let h = Hocbf::new(DiskBarrier { center: [ox, oy], radius: 7.0 }, vec![2.0, 0.5]).unwrap();
            let auto = h.row(&Unicycle, &[x, y, th, v]).unwrap();
            let closed = circle_row(&[x, y, th, v], [ox, oy], 7.0, 2.0, 0.5).unwrap();
            let scale = 1.0 + closed.row.c.abs();
            prop_assert!((auto.a[0] - closed.row.a[0]).abs() < 1e-12 * (1.0 + closed.row.a[0].abs()));
            prop_assert!((auto.a[1] - closed.row.a[1]).abs() < 1e-12 * (1.0 + closed.row.a[1].abs()));
            prop_assert!((auto.c - closed.row.c).abs() < 1e-12 * scale);
            prop_assert!((auto.psi[1] - closed.psi1).abs() < 1e-12 * (1.0 + closed.psi1.abs()));
        }
    }

    /// Relative degree 1 on a system `x' = u` reduces to the ordinary CBF `grad b . u + p b`.
    #[test]
    fn degree_one_is_the_ordinary_cbf() {
        struct Integrator;
        impl ControlAffine for Integrator {
            fn state_dim(&self) -> usize {
                2
            }
            fn control_dim(&self) -> usize {
                2
            }
            fn drift<D: Scalar>(&self, _x: &[D], out: &mut [D]) {
                out.iter_mut().for_each(|o| *o = D::from(0.0));
            }
            fn actuation<D: Scalar>(&self, _x: &[D], out: &mut [D]) {
                out.copy_from_slice(&[D::from(1.0), D::from(0.0), D::from(0.0), D::from(1.0)]);
            }
        }
        let h = Hocbf::new(
            DiskBarrier {
                center: [0.0, 0.0],
                radius: 1.0,
            },
            vec![3.0],
        )
        .unwrap();
        let row = h.row(&Integrator, &[3.0, 4.0]).unwrap();
        assert!((row.a[0] - 0.6).abs() < 1e-15);
        assert!((row.a[1] - 0.8).abs() < 1e-15);
        assert!((row.c - 3.0 * 4.0).abs() < 1e-14);
    }

    /// A triple integrator with `b = x0`: relative degree 3, row `u + (p1p2 + p1p3 + p2p3) x2 ... `.
    #[test]
    fn degree_three_chain_on_triple_integrator() {
        struct Triple;
        impl ControlAffine for Triple {
            fn state_dim(&self) -> usize {
                3
            }
            fn control_dim(&self) -> usize {
                1
            }
            fn drift<D: Scalar>(&self, x: &[D], out: &mut [D]) {
                out[0] = x[1];
                out[1] = x[2];
                out[2] = D::from(0.0);
            }
            fn actuation<D: Scalar>(&self, _x: &[D], out: &mut [D]) {
                out.copy_from_slice(&[D::from(0.0), D::from(0.0), D::from(1.0)]);
            }
        }
        struct Position;
        impl BarrierFunction for Position {
            fn eval<D: Scalar>(&self, x: &[D]) -> D {
                x[0]
            }
        }
        let (p1, p2, p3) = (1.0, 2.0, 3.0);
        let h = Hocbf::new(Position, vec![p1, p2, p3]).unwrap();
        let (x0, x1, x2) = (0.5, -0.25, 0.125);
        let row = h.row(&Triple, &[x0, x1, x2]).unwrap();
        // psi2 = x2 + (p1+p2) x1 + p1 p2 x0; row: u + (p1+p2) x2 + p1p2 x1 + p3 psi2.
        let psi2 = x2 + (p1 + p2) * x1 + p1 * p2 * x0;
        assert!((row.a[0] - 1.0).abs() < 1e-15);
        assert!((row.c - ((p1 + p2) * x2 + p1 * p2 * x1 + p3 * psi2)).abs() < 1e-14);
        assert!((row.psi[2] - psi2).abs() < 1e-15);
        // Assuming degree 2 on the same system is caught.
        let wrong = Hocbf::new(Position, vec![1.0, 1.0, 1.0, 1.0]).unwrap();
        assert!(wrong.row(&Triple, &[x0, x1, x2]).is_err());
    }

    #[test]
    fn undefined_at_centre() {
        let h = Hocbf::new(
            DiskBarrier {
                center: [1.0, 2.0],
                radius: 7.0,
            },
            vec![2.0, 0.5],
        )
        .unwrap();
        assert!(matches!(
            h.row(&Unicycle, &[1.0, 2.0, 0.0, 1.0]),
            Err(HocbfError::Undefined { .. })
        ));
    }
}
