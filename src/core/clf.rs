//! Relaxed control Lyapunov functions (paper eq. "clf" with the relaxation
//! `delta` of eq. "obj"; `docs/method.md`, section 4).
//!
//! A CLF `V(x, t) >= 0` toward a goal enters the QP as the soft row
//! `LfV + LgV u + eps V <= delta` with its own relaxation variable `delta`,
//! penalised in the cost, so that the CLF can always be met and the barrier
//! rows decide feasibility. [`ClfRow`] is that row; [`clf_row`] derives it
//! from any [`Lyapunov`] function by exact forward-mode differentiation.
//! Systems may also write the row in closed form (the unicycle's heading and
//! speed CLFs).

use num_dual::Dual;

use crate::core::barrier::{BarrierFunction, HocbfError, lie_k};
use crate::core::system::{ControlAffine, Scalar};

/// The relaxed CLF row `a . u + c <= delta` (`a = LgV`, `c = LfV + eps V`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClfRow<const M: usize> {
    /// `LgV`.
    pub a: [f64; M],
    /// `LfV + eps V`.
    pub c: f64,
}

/// A candidate Lyapunov function `V(x, t)`.
pub trait Lyapunov<const N: usize>: Sync {
    /// `V(x, t)`, generic over the scalar so that it can be differentiated.
    fn eval<S: Scalar>(&self, x: &[S; N], t: S) -> S;
}

/// `V` seen as a scalar field for the Lie-derivative machinery.
struct Field<'a, V>(&'a V);

impl<V: Lyapunov<N>, const N: usize> BarrierFunction<N> for Field<'_, V> {
    fn eval<S: Scalar>(&self, x: &[S; N], t: S) -> S {
        self.0.eval(x, t)
    }
}

/// The relaxed CLF row of `v` with rate `eps` at `(x, t)`:
/// `LgV u + LfV + eps V <= delta`, derivatives exact by forward-mode AD.
///
/// ```
/// use feasible::core::clf::{Lyapunov, clf_row};
/// use feasible::core::system::{ControlAffine, Scalar};
/// struct Speed;  // v' = u
/// impl ControlAffine<1, 1> for Speed {
///     fn state_names(&self) -> [&'static str; 1] { ["v"] }
///     fn control_names(&self) -> [&'static str; 1] { ["u"] }
///     fn drift<S: Scalar>(&self, _x: &[S; 1], _t: S) -> [S; 1] { [S::from(0.0)] }
///     fn actuation<S: Scalar>(&self, _x: &[S; 1], _t: S) -> [[S; 1]; 1] { [[S::from(1.0)]] }
/// }
/// struct ToTwenty;  // V = (v - 20)^2
/// impl Lyapunov<1> for ToTwenty {
///     fn eval<S: Scalar>(&self, x: &[S; 1], _t: S) -> S { (x[0] - 20.0) * (x[0] - 20.0) }
/// }
/// let row = clf_row(&Speed, &ToTwenty, 10.0, &[18.0], 0.0).unwrap();
/// assert_eq!(row.a, [-4.0]);          // LgV = 2 (v - 20)
/// assert_eq!(row.c, 10.0 * 4.0);      // LfV = 0, eps V = 40
/// ```
pub fn clf_row<Sys, V, const N: usize, const M: usize>(
    sys: &Sys,
    v: &V,
    eps: f64,
    x: &[f64; N],
    t: f64,
) -> Result<ClfRow<M>, HocbfError>
where
    Sys: ControlAffine<N, M> + ?Sized,
    V: Lyapunov<N>,
{
    let field = Field(v);
    let value = lie_k(0, sys, &field, x, t, &[0.0; M])?;
    // `L_f V` is the real part of the first control pass (controls 0 + eps e_j),
    // the same f64 operations, as in `Hocbf::row`.
    let mut lf = if M == 0 {
        lie_k(1, sys, &field, x, t, &[0.0; M])?
    } else {
        0.0
    };
    let xs = x.map(|xi| Dual::new(xi, 0.0));
    let ts = Dual::new(t, 0.0);
    let mut a = [0.0; M];
    for (j, a_j) in a.iter_mut().enumerate() {
        let us: [Dual<f64>; M] =
            std::array::from_fn(|l| Dual::new(0.0, if l == j { 1.0 } else { 0.0 }));
        let pass = lie_k(1, sys, &field, &xs, ts, &us)?;
        if j == 0 {
            lf = pass.re;
        }
        *a_j = pass.eps;
    }
    let c = lf + eps * value;
    if !(c.is_finite() && a.iter().all(|v| v.is_finite())) {
        return Err(HocbfError::Undefined { what: "CLF row" });
    }
    Ok(ClfRow { a, c })
}
