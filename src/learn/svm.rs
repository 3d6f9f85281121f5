//! Soft-margin support vector machine with the paper's degree-2 polynomial
//! kernel, trained exactly through the kernel's explicit feature map.
//!
//! # Model
//!
//! The kernel on raw states `y, z ∈ R^d` is
//!
//! ```text
//! k(y, z) = (k1 + k2 y·z)^2            (k1 = 0.9, k2 = 0.4 by default)
//! ```
//!
//! and the learned hypersurface is the usual kernel expansion
//!
//! ```text
//! H(z) = Σ_i a_i y_i k(s_i, z) + b0
//! ```
//!
//! over the support vectors `s_i` (labels `y_i = ±1`, multipliers `a_i`).
//! Because `k` has degree 2 it is an inner product `k(y, z) = φ(y)·φ(z)` of the
//! explicit map ([`feature_map`], dimension `(d+1)(d+2)/2`, 15 for `d = 4`)
//!
//! ```text
//! φ(z) = ( k1,  √(2 k1 k2) z_j,  k2 z_j^2,  √2 k2 z_j z_l (j < l) )
//! ```
//!
//! so `H` is exactly the quadratic ([`QuadraticForm`])
//!
//! ```text
//! H(z) = zᵀ Q z + qᵀ z + c,   Q = k2² Σ a_i y_i s_i s_iᵀ,
//!                             q = 2 k1 k2 Σ a_i y_i s_i,
//!                             c = k1² Σ a_i y_i + b0.
//! ```
//!
//! No standardisation is applied: the kernel acts on raw `z`.
//!
//! # Training problem
//!
//! [`fit`] solves the C-SVM dual exactly as libsvm does,
//!
//! ```text
//! min_a  ½ aᵀ Q a − Σ a_i    s.t.  Σ a_i y_i = 0,  0 ≤ a_i ≤ C_i,
//! Q_ij = y_i y_j k(s_i, s_j),  C_i = C · (positive_weight or negative_weight),
//! ```
//!
//! which is the Lagrange dual of the hinge-loss primal (`x_i = φ(s_i)`)
//!
//! ```text
//! min_{w, b0}  ½ ‖w‖² + Σ C_i max(0, 1 − y_i (w·x_i + b0)),   w = Σ a_i y_i x_i.
//! ```
//!
//! Stopping uses libsvm's criterion: with `β_t = y_t − w·x_t` (so that
//! `β_t = −y_t ∇_t` of the dual) and the index sets
//! `I_up = {y=+1, a<C} ∪ {y=−1, a>0}`, `I_low = {y=+1, a>0} ∪ {y=−1, a<C}`,
//! the solution is accepted when the maximal violating pair satisfies
//!
//! ```text
//! max_{t∈I_up} β_t − min_{t∈I_low} β_t < tol        (libsvm's eps, 1e-3)
//! ```
//!
//! over **all** training samples, and `b0` is computed as libsvm does (mean
//! of `β_t` over free support vectors, else the midpoint of the feasible
//! interval). The result is therefore a libsvm-quality solution of the same
//! problem; [`FitInfo`] records the primal and dual objectives (their gap
//! certifies optimality), the final violation and why the solver stopped.
//!
//! # Method (and why)
//!
//! A dense `n × n` kernel matrix is never formed. Since `k(y, z) = φ(y)·φ(z)`
//! the solver keeps `w = Σ a_i y_i φ(s_i)` (the constant coordinate of `φ`
//! is dropped internally: it only contributes `k1² Σ a_i y_i`, which is 0 on
//! the feasible set), so one dual gradient entry costs `O(dim φ)` instead of
//! `O(n d)`. Training runs in two phases:
//!
//! 1. **Warm start: Newton on the smoothed primal.** The primal has only
//!    `dim φ` unknowns (14 + bias for `d = 4`). The hinge is replaced by its
//!    Huber smoothing of width `h`,
//!    `ℓ_h(m) = 0 (m ≥ 1), (1−m)²/(2h) (1−h < m < 1), 1−m−h/2 (m ≤ 1−h)`,
//!    and `½‖w‖² + Σ C_i ℓ_h(m_i)` is minimised by Newton steps (Jacobi-scaled
//!    Cholesky of the 15 × 15 system, exact line search on the convex
//!    piecewise-quadratic 1-D restriction), continuing `h = 2, 2/5, 2/25, …`
//!    down to `h = tol/10`. The smoothed problem is the dual with an added
//!    `Σ h a_i²/(2 C_i)`, and its multipliers `a_i = C_i clamp((1 − m_i)/h, 0, 1)`
//!    violate libsvm's criterion by at most about `2h`, so at `h = tol/10`
//!    they already satisfy it. Each Newton step is one `O(n·dim φ²)` pass
//!    (only over samples inside the smoothing zone) plus `O(n)` line-search
//!    passes; 40–65 steps in total on the data below.
//! 2. **Exact dual polish: SMO on a working set.** Samples with
//!    `|m_i − 1| ≥ max(4h, 0.05)` stay at their bound (`0` or `C_i`); the rest
//!    (about 2 % of the samples) form the working set, `Σ a_i y_i = 0` is
//!    restored exactly, and libsvm's SMO with second-order working-set
//!    selection (WSS2 of Fan, Chen and Lin, 2005) runs on it, gradients
//!    computed on demand from `w`. Then the criterion is checked on all `n`
//!    samples; violators join the working set and SMO resumes, until it
//!    holds globally. This is libsvm's shrinking/unshrinking with a far
//!    better starting point, so the returned multipliers are a genuine
//!    feasible dual solution whatever the warm start achieved (with
//!    `warm_start = false` the same code is plain SMO from `a = 0`).
//!
//! Why: measured on the class-balanced robot-like data (d = 4), plain SMO
//! needs as many iterations as libsvm (530,327 vs libsvm's 506,595 at
//! n = 2,000) and each costs `O(n·dim φ)` without libsvm's kernel cache and
//! shrinking — 12 s at n = 2,000, hopeless at 100,000 (libsvm itself takes
//! 46 s at 20,000 and most of an hour at 100,000). SMO's slow tail comes
//! from the ill-conditioning of this kernel on raw features (kernel values
//! near 2·10⁴); a Newton method in the 15-dimensional primal does not care.
//! With the warm start the polish needs 0–20 SMO iterations and a fit takes
//! about 0.01 s / 0.1 s / 0.35 s at n = 2,000 / 20,000 / 100,000 on one core
//! (peak memory ≈ 25 MB at 100,000), with a relative duality gap `(P − D)/P`
//! of 6·10⁻⁷ / 4·10⁻⁸ / 1·10⁻⁸. Against scikit-learn's `SVC` with the same
//! kernel the held-out accuracy differs by at most 0.02 percentage points,
//! the predictions agree on 99.9–100 % of test points, and both the primal
//! (lower) and the dual (higher) objective are better than libsvm's. Exact
//! Newton on the *non*-smooth primal is not used because the bias has no
//! curvature off the margin set; the smoothed problem is only a guide, never
//! the returned answer.
//!
//! # Determinism
//!
//! All `O(n)` passes that reduce (sums for the Newton system, the line
//! search and the objectives) are split into fixed chunks of
//! [`CHUNK`] samples whose partial results are combined sequentially in
//! chunk order, so the output is bit-identical for any rayon thread count.
//! Element-wise passes are trivially deterministic and SMO is sequential.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Default `k1` of `k(y, z) = (k1 + k2 y·z)^2`.
pub const DEFAULT_K1: f64 = 0.9;
/// Default `k2` of `k(y, z) = (k1 + k2 y·z)^2`.
pub const DEFAULT_K2: f64 = 0.4;
/// Samples per chunk of every parallel reduction; fixed, so results do not
/// depend on the number of threads.
pub const CHUNK: usize = 4096;

/// Lower bound on the curvature `‖x_i − x_j‖²` of an SMO pair (libsvm's `TAU`).
const TAU: f64 = 1e-12;

/// Errors of [`fit`] and [`SvmParams::validate`]; each names the bad value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SvmError {
    /// No samples were given.
    #[error("empty training set: no samples")]
    Empty,
    /// The state dimension `d` is zero.
    #[error("state dimension d must be at least 1, got 0")]
    ZeroDimension,
    /// `samples.len()` differs from `n · d` with `n = labels.len()`.
    #[error("samples.len() = {len} but labels.len() = {n} and d = {d} need n*d = {}", n * d)]
    ShapeMismatch {
        /// `samples.len()`.
        len: usize,
        /// `labels.len()`.
        n: usize,
        /// State dimension.
        d: usize,
    },
    /// A sample component is NaN or infinite.
    #[error("sample {index} has non-finite component {component} = {value}")]
    NonFiniteSample {
        /// Sample (row) index.
        index: usize,
        /// Component (column) index.
        component: usize,
        /// The offending value.
        value: f64,
    },
    /// A label is not exactly `+1.0` or `-1.0`.
    #[error("label {index} is {value}, expected +1 or -1")]
    InvalidLabel {
        /// Sample index.
        index: usize,
        /// The offending label.
        value: f64,
    },
    /// A sample is so large that its feature map `φ` (squares and products of
    /// components) overflows `f64`.
    #[error("sample {index} is too large: its degree-2 features overflow f64")]
    FeatureOverflow {
        /// Sample (row) index.
        index: usize,
    },
    /// All labels are equal, so there is nothing to separate.
    #[error("only one class present: every label is {label}")]
    OneClass {
        /// The single label present.
        label: f64,
    },
    /// A parameter is out of range.
    #[error("invalid parameter {name} = {value}: {requirement}")]
    InvalidParameter {
        /// Parameter name as in [`SvmParams`].
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What the value must satisfy.
        requirement: &'static str,
    },
}

/// Training parameters.
///
/// Sample `i` gets the box bound `C_i = c · positive_weight` if `y_i = +1`
/// and `C_i = c · negative_weight` if `y_i = −1` (libsvm's class weights).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SvmParams {
    /// Regularisation constant `C > 0` (default `1.0`).
    pub c: f64,
    /// Kernel offset `k1 ≥ 0` of `(k1 + k2 y·z)^2` (default `0.9`).
    pub k1: f64,
    /// Kernel scale `k2 > 0` of `(k1 + k2 y·z)^2` (default `0.4`).
    pub k2: f64,
    /// Weight of class `+1`, multiplies `c` (default `1.0`, must be `> 0`).
    pub positive_weight: f64,
    /// Weight of class `−1`, multiplies `c` (default `1.0`, must be `> 0`).
    pub negative_weight: f64,
    /// Tolerance `eps > 0` on the maximal violating pair,
    /// `max_{I_up} β − min_{I_low} β < eps` (default `1e-3`, libsvm's).
    pub tol: f64,
    /// Maximum number of SMO iterations (default `10_000_000`, libsvm's
    /// floor); when reached the model is returned with
    /// [`StopReason::MaxIterations`].
    pub max_iter: usize,
    /// Use the primal Newton warm start (default `true`). With `false` the
    /// dual is solved by plain SMO from `a = 0` — same problem and stopping
    /// rule, much slower; kept as a reference.
    pub warm_start: bool,
}

impl Default for SvmParams {
    fn default() -> Self {
        Self {
            c: 1.0,
            k1: DEFAULT_K1,
            k2: DEFAULT_K2,
            positive_weight: 1.0,
            negative_weight: 1.0,
            tol: 1e-3,
            max_iter: 10_000_000,
            warm_start: true,
        }
    }
}

impl SvmParams {
    /// Checks `c > 0`, `k1 ≥ 0`, `k2 > 0`, weights `> 0`, `tol > 0` (all
    /// finite) and `max_iter ≥ 1`.
    pub fn validate(&self) -> Result<(), SvmError> {
        let check = |name: &'static str, value: f64, ok: bool, requirement: &'static str| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(SvmError::InvalidParameter {
                    name,
                    value,
                    requirement,
                })
            }
        };
        check("c", self.c, self.c > 0.0, "finite and > 0")?;
        check("k1", self.k1, self.k1 >= 0.0, "finite and >= 0")?;
        check("k2", self.k2, self.k2 > 0.0, "finite and > 0")?;
        check(
            "positive_weight",
            self.positive_weight,
            self.positive_weight > 0.0,
            "finite and > 0",
        )?;
        check(
            "negative_weight",
            self.negative_weight,
            self.negative_weight > 0.0,
            "finite and > 0",
        )?;
        check("tol", self.tol, self.tol > 0.0, "finite and > 0")?;
        check(
            "max_iter",
            self.max_iter as f64,
            self.max_iter >= 1,
            "at least 1",
        )?;
        Ok(())
    }
}

/// Why the solver stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StopReason {
    /// libsvm's criterion `max_{I_up} β − min_{I_low} β < tol` holds on all
    /// samples.
    Converged,
    /// [`SvmParams::max_iter`] SMO iterations were done first.
    MaxIterations,
    /// The best SMO pair step no longer changes the dual objective (round-off
    /// floor reached before `tol`).
    Stalled,
}

/// Record of a fit: why it stopped, iteration counts and certificates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitInfo {
    /// Why the solver stopped.
    pub stop: StopReason,
    /// Newton steps of the warm start (0 without warm start).
    pub newton_iterations: usize,
    /// SMO pair updates.
    pub smo_iterations: usize,
    /// Working-set rounds (SMO on the working set, then a full KKT check).
    pub rounds: usize,
    /// Final working-set size.
    pub working_set: usize,
    /// Final maximal violation `max_{I_up} β − min_{I_low} β` over all samples.
    pub kkt_violation: f64,
    /// Primal objective `½‖w‖² + Σ C_i max(0, 1 − y_i (w·φ(s_i) + b0))` at
    /// the returned `w = Σ a_i y_i φ(s_i)` and `b0`.
    pub primal_objective: f64,
    /// Dual objective `Σ a_i − ½‖w‖²` at the result (`≤` the optimum `≤`
    /// `primal_objective`).
    pub dual_objective: f64,
    /// Support vectors with `0 < a_i < C_i`.
    pub n_free: usize,
    /// Support vectors with `a_i = C_i`.
    pub n_bounded: usize,
}

impl FitInfo {
    /// Relative duality gap `(P − D) / max(|P|, 1)`; an upper bound on the
    /// relative suboptimality of both the primal and the dual objective.
    pub fn relative_gap(&self) -> f64 {
        (self.primal_objective - self.dual_objective) / self.primal_objective.abs().max(1.0)
    }
}

/// `H(z) = zᵀ Q z + qᵀ z + c` with symmetric `Q`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QuadraticForm {
    /// Symmetric `d × d` matrix `Q` (rows).
    pub q_mat: Vec<Vec<f64>>,
    /// Linear coefficient `q` (length `d`).
    pub q_vec: Vec<f64>,
    /// Constant `c`.
    pub c: f64,
}

impl QuadraticForm {
    /// State dimension `d`.
    pub fn dim(&self) -> usize {
        self.q_vec.len()
    }

    /// `H(z) = zᵀ Q z + qᵀ z + c`.
    ///
    /// # Panics
    /// If `z.len() != d`.
    pub fn eval(&self, z: &[f64]) -> f64 {
        assert_eq!(z.len(), self.dim(), "QuadraticForm::eval: wrong dimension");
        let mut acc = self.c;
        for ((row, &qj), &zj) in self.q_mat.iter().zip(&self.q_vec).zip(z) {
            acc += zj * (dot(row, z) + qj);
        }
        acc
    }

    /// The quadratic form of a kernel expansion
    /// `H(z) = Σ_i c_i k(s_i, z) + b0` (`c_i = a_i y_i`):
    /// `Q = k2² Σ c_i s_i s_iᵀ`, `q = 2 k1 k2 Σ c_i s_i`, `c = k1² Σ c_i + b0`
    /// (sums over fixed chunks in order, so the result is deterministic).
    ///
    /// # Panics
    /// If `support_vectors.len() != dual_coef.len()` or a support vector does
    /// not have length `d`.
    pub fn from_expansion(
        d: usize,
        k1: f64,
        k2: f64,
        support_vectors: &[Vec<f64>],
        dual_coef: &[f64],
        b0: f64,
    ) -> Self {
        assert_eq!(
            support_vectors.len(),
            dual_coef.len(),
            "QuadraticForm::from_expansion: one coefficient per support vector"
        );
        assert!(
            support_vectors.iter().all(|s| s.len() == d),
            "QuadraticForm::from_expansion: support vectors must have length d"
        );
        // Layout: [Σ c, Σ c s (d), Σ c s sᵀ (upper triangle, d(d+1)/2)].
        let len = 1 + d + d * (d + 1) / 2;
        let acc = chunked_vec_sum(support_vectors.len(), len, |r, acc| {
            for i in r {
                let (s, c) = (&support_vectors[i], dual_coef[i]);
                acc[0] += c;
                let mut k = 1 + d;
                for j in 0..d {
                    let cs = c * s[j];
                    acc[1 + j] += cs;
                    for &sl in &s[j..] {
                        acc[k] += cs * sl;
                        k += 1;
                    }
                }
            }
        });
        // Packed index of (j, l), j <= l, in the upper triangle.
        let packed = |j: usize, l: usize| 1 + d + j * d - j * j.saturating_sub(1) / 2 + (l - j);
        let q_mat = (0..d)
            .map(|j| {
                (0..d)
                    .map(|l| k2 * k2 * acc[packed(j.min(l), j.max(l))])
                    .collect()
            })
            .collect();
        Self {
            q_mat,
            q_vec: acc[1..1 + d].iter().map(|v| 2.0 * k1 * k2 * v).collect(),
            c: k1 * k1 * acc[0] + b0,
        }
    }

    /// `∇H(z) = 2 Q z + q`.
    ///
    /// # Panics
    /// If `z.len() != d`.
    pub fn gradient(&self, z: &[f64]) -> Vec<f64> {
        assert_eq!(
            z.len(),
            self.dim(),
            "QuadraticForm::gradient: wrong dimension"
        );
        self.q_mat
            .iter()
            .zip(&self.q_vec)
            .map(|(row, &qj)| 2.0 * dot(row, z) + qj)
            .collect()
    }
}

/// A trained SVM: the kernel expansion and its exact quadratic form.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SvmModel {
    /// State dimension `d`.
    pub d: usize,
    /// Kernel offset `k1`.
    pub k1: f64,
    /// Kernel scale `k2`.
    pub k2: f64,
    /// Support vectors `s_i` (samples with `a_i > 0`), in training order.
    pub support_vectors: Vec<Vec<f64>>,
    /// Index of each support vector in the training set.
    pub support_indices: Vec<usize>,
    /// `a_i y_i` for each support vector.
    pub dual_coef: Vec<f64>,
    /// Bias `b0` of `H(z) = Σ a_i y_i k(s_i, z) + b0`.
    pub b0: f64,
    /// `H` as `zᵀ Q z + qᵀ z + c`, computed from the expansion at fit time.
    pub quadratic: QuadraticForm,
    /// How the fit went.
    pub info: FitInfo,
}

impl SvmModel {
    /// `H(z)` through the quadratic form (`O(d²)`).
    ///
    /// # Panics
    /// If `z.len() != d`.
    pub fn decision(&self, z: &[f64]) -> f64 {
        self.quadratic.eval(z)
    }

    /// `H(z) = Σ a_i y_i k(s_i, z) + b0` through the kernel expansion
    /// (`O(n_SV d)`; a reference for [`SvmModel::decision`]).
    ///
    /// # Panics
    /// If `z.len() != d`.
    pub fn kernel_decision(&self, z: &[f64]) -> f64 {
        assert_eq!(
            z.len(),
            self.d,
            "SvmModel::kernel_decision: wrong dimension"
        );
        self.support_vectors
            .iter()
            .zip(&self.dual_coef)
            .map(|(s, &c)| c * kernel(s, z, self.k1, self.k2))
            .sum::<f64>()
            + self.b0
    }

    /// Predicted label: `+1` if `H(z) > 0`, else `−1` (libsvm's convention).
    ///
    /// # Panics
    /// If `z.len() != d`.
    pub fn predict(&self, z: &[f64]) -> f64 {
        if self.decision(z) > 0.0 { 1.0 } else { -1.0 }
    }

    /// The quadratic form `H(z) = zᵀ Q z + qᵀ z + c`.
    pub fn quadratic(&self) -> &QuadraticForm {
        &self.quadratic
    }
}

/// `k(y, z) = (k1 + k2 y·z)^2`.
///
/// # Panics
/// If `y.len() != z.len()`.
pub fn kernel(y: &[f64], z: &[f64], k1: f64, k2: f64) -> f64 {
    assert_eq!(y.len(), z.len(), "kernel: dimension mismatch");
    let t = k1 + k2 * dot(y, z);
    t * t
}

/// Dimension `(d+1)(d+2)/2` of [`feature_map`].
pub fn feature_dim(d: usize) -> usize {
    (d + 1) * (d + 2) / 2
}

/// Explicit map with `φ(y)·φ(z) = (k1 + k2 y·z)^2`:
/// `φ(z) = (k1, √(2k1k2) z_0, …, √(2k1k2) z_{d−1}, k2 z_0², …, k2 z_{d−1}²,
/// √2 k2 z_j z_l for j < l in lexicographic order)`.
///
/// # Panics
/// If `k1 < 0` or `k2 < 0` (the map needs `k1 k2 ≥ 0`).
pub fn feature_map(z: &[f64], k1: f64, k2: f64) -> Vec<f64> {
    assert!(k1 >= 0.0 && k2 >= 0.0, "feature_map: needs k1, k2 >= 0");
    let mut out = Vec::with_capacity(feature_dim(z.len()));
    out.push(k1);
    push_features(z, k1, k2, &mut out);
    out
}

/// Appends the non-constant part of [`feature_map`] (`d(d+3)/2` values).
fn push_features(z: &[f64], k1: f64, k2: f64, out: &mut Vec<f64>) {
    let lin = (2.0 * k1 * k2).sqrt();
    let cross = std::f64::consts::SQRT_2 * k2;
    out.extend(z.iter().map(|&v| lin * v));
    out.extend(z.iter().map(|&v| k2 * v * v));
    for j in 0..z.len() {
        for l in j + 1..z.len() {
            out.push(cross * z[j] * z[l]);
        }
    }
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Runs `f` on fixed chunks of `0..n` in parallel and returns the per-chunk
/// results in chunk order (deterministic for any thread count).
fn chunked<T: Send>(n: usize, f: impl Fn(Range<usize>) -> T + Sync) -> Vec<T> {
    (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| f(c * CHUNK..((c + 1) * CHUNK).min(n)))
        .collect()
}

/// Sum of per-chunk vectors, combined in chunk order.
fn chunked_vec_sum(n: usize, len: usize, f: impl Fn(Range<usize>, &mut [f64]) + Sync) -> Vec<f64> {
    let parts = chunked(n, |r| {
        let mut acc = vec![0.0; len];
        f(r, &mut acc);
        acc
    });
    let mut total = vec![0.0; len];
    for p in parts {
        for (t, v) in total.iter_mut().zip(p) {
            *t += v;
        }
    }
    total
}

/// Training data in feature space (non-constant part of `φ`).
struct Data {
    n: usize,
    p: usize,
    x: Vec<f64>,
    y: Vec<f64>,
    cap: Vec<f64>,
}

impl Data {
    #[inline]
    fn row(&self, i: usize) -> &[f64] {
        &self.x[i * self.p..(i + 1) * self.p]
    }

    /// `F_i = w·x_i` for all `i`.
    fn scores(&self, w: &[f64], out: &mut [f64]) {
        out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, o)| {
            for (k, v) in o.iter_mut().enumerate() {
                *v = dot(self.row(c * CHUNK + k), w);
            }
        });
    }

    /// `w = Σ coef_i x_i` for a per-sample coefficient vector.
    fn combine(&self, coef: &[f64]) -> Vec<f64> {
        chunked_vec_sum(self.n, self.p, |r, acc| {
            for i in r {
                let c = coef[i];
                if c != 0.0 {
                    for (a, &x) in acc.iter_mut().zip(self.row(i)) {
                        *a += c * x;
                    }
                }
            }
        })
    }
}

/// Trains the SVM on `n = labels.len()` samples (`samples` is `n × d`
/// row-major, labels `±1`); see the module documentation for the problem
/// and the method.
pub fn fit(
    samples: &[f64],
    d: usize,
    labels: &[f64],
    params: &SvmParams,
) -> Result<SvmModel, SvmError> {
    params.validate()?;
    if d == 0 {
        return Err(SvmError::ZeroDimension);
    }
    let n = labels.len();
    if n == 0 {
        return Err(SvmError::Empty);
    }
    if samples.len() != n * d {
        return Err(SvmError::ShapeMismatch {
            len: samples.len(),
            n,
            d,
        });
    }
    for (index, &value) in labels.iter().enumerate() {
        if value != 1.0 && value != -1.0 {
            return Err(SvmError::InvalidLabel { index, value });
        }
    }
    if let Some(k) = samples.iter().position(|v| !v.is_finite()) {
        return Err(SvmError::NonFiniteSample {
            index: k / d,
            component: k % d,
            value: samples[k],
        });
    }
    if labels.iter().all(|&l| l == labels[0]) {
        return Err(SvmError::OneClass { label: labels[0] });
    }

    let p = feature_dim(d) - 1;
    let mut x = Vec::with_capacity(n * p);
    for (index, z) in samples.chunks_exact(d).enumerate() {
        push_features(z, params.k1, params.k2, &mut x);
        if !x[index * p..].iter().all(|v| v.is_finite()) {
            return Err(SvmError::FeatureOverflow { index });
        }
    }
    let cap = labels
        .iter()
        .map(|&l| {
            params.c
                * if l > 0.0 {
                    params.positive_weight
                } else {
                    params.negative_weight
                }
        })
        .collect();
    let data = Data {
        n,
        p,
        x,
        y: labels.to_vec(),
        cap,
    };

    let mut solver = DualSolver::new(&data, params);
    if params.warm_start {
        solver.warm_start();
    } else {
        solver.cold_start();
    }
    solver.solve();
    Ok(solver.into_model(samples, d, params))
}

// ---------------------------------------------------------------------------
// Dual solver: warm start, SMO on a working set, global KKT checks.
// ---------------------------------------------------------------------------

/// Working-set rounds at most (each adds violators or makes SMO progress).
const MAX_ROUNDS: usize = 1000;

/// The working set, stored contiguously for the SMO passes.
#[derive(Default)]
struct WorkSet {
    idx: Vec<usize>,
    x: Vec<f64>,
    y: Vec<f64>,
    cap: Vec<f64>,
    a: Vec<f64>,
    beta: Vec<f64>,
}

impl WorkSet {
    fn push(&mut self, data: &Data, i: usize, a: f64) {
        self.idx.push(i);
        self.x.extend_from_slice(data.row(i));
        self.y.push(data.y[i]);
        self.cap.push(data.cap[i]);
        self.a.push(a);
        self.beta.push(0.0);
    }
}

/// `t ∈ I_up`: `y_t a_t` can increase.
#[inline]
fn in_up(y: f64, a: f64, cap: f64) -> bool {
    if y > 0.0 { a < cap } else { a > 0.0 }
}

/// `t ∈ I_low`: `y_t a_t` can decrease.
#[inline]
fn in_low(y: f64, a: f64, cap: f64) -> bool {
    if y > 0.0 { a > 0.0 } else { a < cap }
}

struct DualSolver<'a> {
    data: &'a Data,
    tol: f64,
    max_iter: usize,
    /// Multipliers of all samples; while SMO runs the working-set copies are
    /// authoritative and are written back afterwards.
    a: Vec<f64>,
    in_set: Vec<bool>,
    set: WorkSet,
    /// `w = Σ a_i y_i x_i` (non-constant coordinates of `φ`).
    w: Vec<f64>,
    newton_iterations: usize,
    smo_iterations: usize,
    rounds: usize,
    stop: StopReason,
    /// `β_t = y_t − w·x_t` of all samples after the last global check.
    beta: Vec<f64>,
    gmax: f64,
    gmin: f64,
}

impl<'a> DualSolver<'a> {
    fn new(data: &'a Data, params: &SvmParams) -> Self {
        Self {
            data,
            tol: params.tol,
            max_iter: params.max_iter,
            a: vec![0.0; data.n],
            in_set: vec![false; data.n],
            set: WorkSet::default(),
            w: vec![0.0; data.p],
            newton_iterations: 0,
            smo_iterations: 0,
            rounds: 0,
            stop: StopReason::Converged,
            beta: vec![0.0; data.n],
            gmax: f64::INFINITY,
            gmin: f64::NEG_INFINITY,
        }
    }

    fn add(&mut self, i: usize) {
        if !self.in_set[i] {
            self.in_set[i] = true;
            self.set.push(self.data, i, self.a[i]);
        }
    }

    /// `a = 0`, every sample in the working set (plain SMO).
    fn cold_start(&mut self) {
        self.a.fill(0.0);
        for i in 0..self.data.n {
            self.add(i);
        }
    }

    /// Newton warm start; the working set is the band `|m_i − 1| < δ`.
    fn warm_start(&mut self) {
        let data = self.data;
        let newton = newton(data, self.tol / 10.0, self.tol);
        self.newton_iterations = newton.iterations;
        if !newton.theta.iter().all(|v| v.is_finite()) {
            self.cold_start();
            return;
        }
        let h = newton.h;
        let mut m = vec![0.0; data.n];
        margins(data, &newton.theta, &mut m);
        let band = (4.0 * h).max(0.05);
        self.a = smoothed_dual(data, &m, h);
        for (i, &mi) in m.iter().enumerate() {
            if (mi - 1.0).abs() < band {
                self.add(i);
            }
        }
        self.repair_equality();
    }

    /// Makes `Σ a_i y_i = 0` (to round-off) by moving working-set variables —
    /// and, if they run out of room, further samples in index order, which
    /// then join the working set — toward the bound that shrinks the residual.
    fn repair_equality(&mut self) {
        let data = self.data;
        let mut r: f64 = self.a.iter().zip(&data.y).map(|(a, y)| a * y).sum();
        let scale: f64 = self.a.iter().sum::<f64>().max(1.0);
        let order: Vec<usize> = self
            .set
            .idx
            .iter()
            .copied()
            .chain((0..data.n).filter(|&i| !self.in_set[i]))
            .collect();
        for i in order {
            if r.abs() <= 1e-14 * scale {
                break;
            }
            // Moving y_i a_i by −r: a_i → a_i − y_i r, clipped to the box.
            let yi = data.y[i];
            let old = self.a[i];
            let target = (old - yi * r).clamp(0.0, data.cap[i]);
            if target != old {
                self.a[i] = target;
                r += yi * (target - old);
                self.add(i);
            }
        }
        for (k, &i) in self.set.idx.iter().enumerate() {
            self.set.a[k] = self.a[i];
        }
    }

    /// Rounds of SMO on the working set followed by a KKT check on all
    /// samples, until libsvm's criterion holds globally.
    fn solve(&mut self) {
        let data = self.data;
        self.w = data.combine(&self.signed_alpha());
        loop {
            self.rounds += 1;
            let before = self.smo_iterations;
            let exit = self.smo();
            for (k, &i) in self.set.idx.iter().enumerate() {
                self.a[i] = self.set.a[k];
            }
            // Fresh w (no drift from the incremental SMO updates).
            self.w = data.combine(&self.signed_alpha());
            self.global_check();
            if self.gmax - self.gmin < self.tol {
                self.stop = StopReason::Converged;
                return;
            }
            if exit != StopReason::Converged {
                self.stop = exit;
                return;
            }
            if self.rounds >= MAX_ROUNDS {
                self.stop = StopReason::Stalled;
                return;
            }
            // Violators outside the working set, judged against the
            // working set's bias estimate.
            let (up, low) = self.set_extremes();
            let mid = if (up + low).is_finite() {
                0.5 * (up + low)
            } else {
                0.5 * (self.gmax + self.gmin)
            };
            let slack = 0.25 * self.tol;
            let mut added = 0;
            for i in 0..data.n {
                if self.in_set[i] {
                    continue;
                }
                let (y, a, c, b) = (data.y[i], self.a[i], data.cap[i], self.beta[i]);
                if (in_up(y, a, c) && b > mid + slack) || (in_low(y, a, c) && b < mid - slack) {
                    self.add(i);
                    added += 1;
                }
            }
            if added == 0 {
                added += self.add_global_extremes();
            }
            if added == 0 && self.smo_iterations == before {
                // SMO sees no violation with the same w: round-off floor.
                self.stop = StopReason::Stalled;
                return;
            }
        }
    }

    fn signed_alpha(&self) -> Vec<f64> {
        self.a
            .iter()
            .zip(&self.data.y)
            .map(|(a, y)| a * y)
            .collect()
    }

    /// `(max_{I_up ∩ S} β, min_{I_low ∩ S} β)` with the global `β`.
    fn set_extremes(&self) -> (f64, f64) {
        let s = &self.set;
        let mut up = f64::NEG_INFINITY;
        let mut low = f64::INFINITY;
        for (k, &i) in s.idx.iter().enumerate() {
            let b = self.beta[i];
            if in_up(s.y[k], s.a[k], s.cap[k]) {
                up = up.max(b);
            }
            if in_low(s.y[k], s.a[k], s.cap[k]) {
                low = low.min(b);
            }
        }
        (up, low)
    }

    /// Adds the first samples outside the working set attaining the global
    /// `max_{I_up} β` and `min_{I_low} β`; returns how many were added.
    fn add_global_extremes(&mut self) -> usize {
        let data = self.data;
        let mut found = [None, None];
        for i in (0..data.n).filter(|&i| !self.in_set[i]) {
            let (y, a, c, b) = (data.y[i], self.a[i], data.cap[i], self.beta[i]);
            if found[0].is_none() && in_up(y, a, c) && b == self.gmax {
                found[0] = Some(i);
            }
            if found[1].is_none() && in_low(y, a, c) && b == self.gmin {
                found[1] = Some(i);
            }
        }
        let mut added = 0;
        for i in found.into_iter().flatten() {
            if !self.in_set[i] {
                self.add(i);
                added += 1;
            }
        }
        added
    }

    /// `β` of all samples and the global maximal violating pair values.
    fn global_check(&mut self) {
        let data = self.data;
        let mut beta = std::mem::take(&mut self.beta);
        data.scores(&self.w, &mut beta);
        let mut gmax = f64::NEG_INFINITY;
        let mut gmin = f64::INFINITY;
        for (i, b) in beta.iter_mut().enumerate() {
            let (y, a, c) = (data.y[i], self.a[i], data.cap[i]);
            *b = y - *b;
            if in_up(y, a, c) {
                gmax = gmax.max(*b);
            }
            if in_low(y, a, c) {
                gmin = gmin.min(*b);
            }
        }
        self.beta = beta;
        self.gmax = gmax;
        self.gmin = gmin;
    }

    /// SMO with second-order working-set selection (WSS2 of Fan, Chen and
    /// Lin 2005) on the working set, gradients from `w` on demand.
    fn smo(&mut self) -> StopReason {
        let p = self.data.p;
        let s = &mut self.set;
        let w = &mut self.w;
        let m = s.idx.len();
        loop {
            // Pass 1: β, i = argmax_{I_up} β, and min_{I_low} β.
            let mut gmax = f64::NEG_INFINITY;
            let mut gmin = f64::INFINITY;
            let mut i = usize::MAX;
            for k in 0..m {
                let b = s.y[k] - dot(&s.x[k * p..(k + 1) * p], w);
                s.beta[k] = b;
                if in_up(s.y[k], s.a[k], s.cap[k]) && b > gmax {
                    gmax = b;
                    i = k;
                }
                if in_low(s.y[k], s.a[k], s.cap[k]) && b < gmin {
                    gmin = b;
                }
            }
            if i == usize::MAX || gmax - gmin < self.tol {
                return StopReason::Converged;
            }
            if self.smo_iterations >= self.max_iter {
                return StopReason::MaxIterations;
            }
            // Pass 2: j = argmin_{t ∈ I_low, β_t < gmax} −(gmax − β_t)² / η_it.
            let xi = &s.x[i * p..(i + 1) * p];
            let mut best = f64::INFINITY;
            let mut j = usize::MAX;
            let mut eta_j = 0.0;
            for k in 0..m {
                let b = s.beta[k];
                if b < gmax && in_low(s.y[k], s.a[k], s.cap[k]) {
                    let eta = xi
                        .iter()
                        .zip(&s.x[k * p..(k + 1) * p])
                        .map(|(u, v)| (u - v) * (u - v))
                        .sum::<f64>()
                        .max(TAU);
                    let diff = gmax - b;
                    let gain = -diff * diff / eta;
                    if gain < best {
                        best = gain;
                        j = k;
                        eta_j = eta;
                    }
                }
            }
            if j == usize::MAX {
                return StopReason::Converged;
            }
            // Step y_i a_i += t, y_j a_j −= t, clipped to the box.
            let lim_i = if s.y[i] > 0.0 {
                s.cap[i] - s.a[i]
            } else {
                s.a[i]
            };
            let lim_j = if s.y[j] > 0.0 {
                s.a[j]
            } else {
                s.cap[j] - s.a[j]
            };
            let t = ((gmax - s.beta[j]) / eta_j).min(lim_i).min(lim_j);
            let (old_i, old_j) = (s.a[i], s.a[j]);
            s.a[i] = if t >= lim_i {
                if s.y[i] > 0.0 { s.cap[i] } else { 0.0 }
            } else {
                (old_i + s.y[i] * t).clamp(0.0, s.cap[i])
            };
            s.a[j] = if t >= lim_j {
                if s.y[j] > 0.0 { 0.0 } else { s.cap[j] }
            } else {
                (old_j - s.y[j] * t).clamp(0.0, s.cap[j])
            };
            let di = (s.a[i] - old_i) * s.y[i];
            let dj = (s.a[j] - old_j) * s.y[j];
            if di == 0.0 && dj == 0.0 {
                // The step is below round-off: the objective cannot change.
                return StopReason::Stalled;
            }
            for ((wv, xa), xb) in w
                .iter_mut()
                .zip(&s.x[i * p..(i + 1) * p])
                .zip(&s.x[j * p..(j + 1) * p])
            {
                *wv += di * xa + dj * xb;
            }
            self.smo_iterations += 1;
        }
    }

    /// libsvm's bias: mean of `β` over free support vectors, else the
    /// midpoint of `[max β over I_up∖I_low, min β over I_low∖I_up]`.
    fn bias(&self) -> (f64, usize, usize) {
        let data = self.data;
        let (mut n_free, mut n_bounded) = (0usize, 0usize);
        let mut sum_free = 0.0;
        let mut lower = f64::NEG_INFINITY;
        let mut upper = f64::INFINITY;
        for i in 0..data.n {
            let (y, a, c, b) = (data.y[i], self.a[i], data.cap[i], self.beta[i]);
            if a > 0.0 && a < c {
                n_free += 1;
                sum_free += b;
                continue;
            }
            if a >= c {
                n_bounded += 1;
            }
            match (in_up(y, a, c), in_low(y, a, c)) {
                (true, false) => lower = lower.max(b),
                (false, true) => upper = upper.min(b),
                _ => {}
            }
        }
        let b0 = if n_free > 0 {
            sum_free / n_free as f64
        } else if lower.is_finite() && upper.is_finite() {
            0.5 * (lower + upper)
        } else if lower.is_finite() {
            lower
        } else if upper.is_finite() {
            upper
        } else {
            0.0
        };
        (b0, n_free, n_bounded)
    }

    fn into_model(self, samples: &[f64], d: usize, params: &SvmParams) -> SvmModel {
        let data = self.data;
        let (b0, n_free, n_bounded) = self.bias();
        let ww = dot(&self.w, &self.w);
        let hinge: f64 = chunked(data.n, |r| {
            r.map(|i| {
                // w·x_i = y_i − β_i.
                let f = data.y[i] - self.beta[i];
                data.cap[i] * (1.0 - data.y[i] * (f + b0)).max(0.0)
            })
            .sum::<f64>()
        })
        .into_iter()
        .sum();
        let sum_a: f64 = self.a.iter().sum();
        let mut support_vectors = Vec::new();
        let mut support_indices = Vec::new();
        let mut dual_coef = Vec::new();
        for (i, &a) in self.a.iter().enumerate() {
            if a > 0.0 {
                support_indices.push(i);
                support_vectors.push(samples[i * d..(i + 1) * d].to_vec());
                dual_coef.push(a * data.y[i]);
            }
        }
        let quadratic = QuadraticForm::from_expansion(
            d,
            params.k1,
            params.k2,
            &support_vectors,
            &dual_coef,
            b0,
        );
        SvmModel {
            d,
            k1: params.k1,
            k2: params.k2,
            support_vectors,
            support_indices,
            dual_coef,
            b0,
            quadratic,
            info: FitInfo {
                stop: self.stop,
                newton_iterations: self.newton_iterations,
                smo_iterations: self.smo_iterations,
                rounds: self.rounds,
                working_set: self.set.idx.len(),
                kkt_violation: self.gmax - self.gmin,
                primal_objective: 0.5 * ww + hinge,
                dual_objective: sum_a - 0.5 * ww,
                n_free,
                n_bounded,
            },
        }
    }
}

// ---------------------------------------------------------------------------
// Warm start: damped Newton on the Huber-smoothed primal with continuation.
// ---------------------------------------------------------------------------

/// Smoothed hinge `ℓ_h(m)` and its derivative.
#[inline]
fn huber(m: f64, h: f64) -> (f64, f64) {
    let r = 1.0 - m;
    if r <= 0.0 {
        (0.0, 0.0)
    } else if r < h {
        (0.5 * r * r / h, -r / h)
    } else {
        (r - 0.5 * h, -1.0)
    }
}

/// First smoothing width of the continuation.
const H_START: f64 = 2.0;
/// Ratio between consecutive smoothing widths.
const H_FACTOR: f64 = 5.0;
/// Newton steps per intermediate width at most.
const NEWTON_MAX_PER_LEVEL: usize = 30;
/// Newton steps at the final width at most.
const NEWTON_MAX_FINAL: usize = 100;
/// Floor of the bias curvature in the Newton system, relative to `Σ C_i / h`
/// (the curvature if every sample were in the smoothing zone).
const BIAS_CURVATURE_FLOOR: f64 = 1e-6;

/// Result of the warm start.
struct NewtonResult {
    /// `(w, b)`.
    theta: Vec<f64>,
    /// Final smoothing width.
    h: f64,
    /// Newton steps taken.
    iterations: usize,
}

/// Minimises the Huber-smoothed primal `½‖w‖² + Σ C_i ℓ_h(y_i(w·x_i + b))`
/// for `h = 2, 2/5, …` down to `h_final` by damped Newton steps with an exact
/// line search, each width warm-started from the previous one.
fn newton(data: &Data, h_final: f64, tol: f64) -> NewtonResult {
    let p = data.p;
    let q = p + 1;
    let mut theta = vec![0.0; q];
    let mut m = vec![0.0; data.n];
    let mut delta = vec![0.0; data.n];
    let mut iterations = 0;
    let mut schedule = vec![H_START.max(h_final)];
    while let Some(&last) = schedule.last() {
        if last <= h_final {
            break;
        }
        schedule.push((last / H_FACTOR).max(h_final));
    }
    let levels = schedule.len();
    for (level, &h) in schedule.iter().enumerate() {
        let last_level = level + 1 == levels;
        let (max_steps, floor) = if last_level {
            (NEWTON_MAX_FINAL, 1e-15)
        } else {
            (NEWTON_MAX_PER_LEVEL, 1e-10)
        };
        for _ in 0..max_steps {
            margins(data, &theta, &mut m);
            let (obj, g, hess) = newton_system(data, &theta, &m, h);
            let Some(dir) = solve_spd(&hess, &g, q) else {
                break;
            };
            // Newton decrement gᵀ H⁻¹ g.
            let dec = -dot(&g, &dir);
            let scale = obj.abs().max(1.0);
            if dec.is_nan() || dec <= floor * scale {
                break;
            }
            // At the final width stop as soon as the smoothed dual meets the
            // KKT tolerance with margin (the SMO polish then has nothing to do).
            if last_level && dec <= 1e-6 * scale && induced_violation(data, &m, h) < 0.5 * tol {
                break;
            }
            margins(data, &dir, &mut delta);
            let t = line_search(data, &theta, &dir, &m, &delta, h, -dec);
            if t.is_nan() || t <= 0.0 {
                break;
            }
            for (th, dv) in theta.iter_mut().zip(&dir) {
                *th += t * dv;
            }
            iterations += 1;
        }
    }
    NewtonResult {
        theta,
        h: schedule[levels - 1],
        iterations,
    }
}

/// Smoothed dual `a_i = C_i clamp((1 − m_i) / h, 0, 1)` (the multipliers of
/// the Huber-smoothed primal at margins `m`).
fn smoothed_dual(data: &Data, m: &[f64], h: f64) -> Vec<f64> {
    m.iter()
        .zip(&data.cap)
        .map(|(&mi, &c)| c * ((1.0 - mi) / h).clamp(0.0, 1.0))
        .collect()
}

/// libsvm's maximal violation `max_{I_up} β − min_{I_low} β` of the smoothed
/// dual at margins `m`, with `w` recomputed from it.
fn induced_violation(data: &Data, m: &[f64], h: f64) -> f64 {
    let a = smoothed_dual(data, m, h);
    let coef: Vec<f64> = a.iter().zip(&data.y).map(|(a, y)| a * y).collect();
    let w = data.combine(&coef);
    let mut f = vec![0.0; data.n];
    data.scores(&w, &mut f);
    let mut gmax = f64::NEG_INFINITY;
    let mut gmin = f64::INFINITY;
    for (i, fi) in f.iter().enumerate() {
        let (y, a, c) = (data.y[i], a[i], data.cap[i]);
        let b = y - fi;
        if in_up(y, a, c) {
            gmax = gmax.max(b);
        }
        if in_low(y, a, c) {
            gmin = gmin.min(b);
        }
    }
    gmax - gmin
}

/// Objective, gradient and Hessian (`q × q`, row-major) of the smoothed
/// primal at `θ`, given the margins `m`.
fn newton_system(data: &Data, theta: &[f64], m: &[f64], h: f64) -> (f64, Vec<f64>, Vec<f64>) {
    let p = data.p;
    let q = p + 1;
    let packed = q * (q + 1) / 2;
    let acc = chunked_vec_sum(data.n, 1 + q + packed, |r, acc| {
        let (obj, rest) = acc.split_at_mut(1);
        let (g, hess) = rest.split_at_mut(q);
        let mut block = OuterBlock::new(q);
        for i in r {
            let (l, dl) = huber(m[i], h);
            if dl == 0.0 {
                continue;
            }
            let c = data.cap[i];
            obj[0] += c * l;
            let s = c * dl * data.y[i];
            let x = data.row(i);
            for (gv, &xv) in g.iter_mut().zip(x) {
                *gv += s * xv;
            }
            g[p] += s;
            if dl > -1.0 {
                block.push(c / h, x, hess);
            }
        }
        block.flush(hess);
    });
    let mut obj = acc[0];
    let mut g = acc[1..1 + q].to_vec();
    let mut hess = unpack(&acc[1 + q..], q);
    obj += 0.5 * dot(&theta[..p], &theta[..p]);
    for a in 0..p {
        g[a] += theta[a];
        hess[a * q + a] += 1.0;
    }
    // Curvature floor for the unregularised bias: an (almost) empty smoothing
    // zone gives b no curvature and the Newton step in b explodes. The floor
    // is far below one zone sample's curvature C_i/h, so it only acts then.
    let total_c: f64 = data.cap.iter().sum();
    let hb = &mut hess[p * q + p];
    *hb = hb.max(BIAS_CURVATURE_FLOOR * total_c / h);
    (obj, g, hess)
}

/// Samples whose terms `w vᵀv` (`v = (x, 1)`) [`newton_system`] adds to the
/// packed upper triangle of its Hessian at once.
const OUTER_BLOCK: usize = 4;

/// Rank-one Hessian terms waiting to be added: up to [`OUTER_BLOCK`] of them
/// go into the triangle in one pass, each entry receiving its terms in sample
/// order, so the sums are the same numbers as one rank-one update after
/// another, with a quarter of the passes over the triangle (407 × 407 for
/// the quartic maps).
struct OuterBlock {
    /// `v` of each waiting sample, [`OUTER_BLOCK`] rows of `q`.
    v: Vec<f64>,
    /// Its weight `C_i / h`.
    w: [f64; OUTER_BLOCK],
    len: usize,
    q: usize,
}

impl OuterBlock {
    fn new(q: usize) -> Self {
        Self {
            v: vec![1.0; OUTER_BLOCK * q],
            w: [0.0; OUTER_BLOCK],
            len: 0,
            q,
        }
    }

    /// Queues `w vᵀv` for `v = (x, 1)`; a full block goes into `hess`.
    fn push(&mut self, w: f64, x: &[f64], hess: &mut [f64]) {
        let q = self.q;
        self.v[self.len * q..self.len * q + x.len()].copy_from_slice(x);
        self.w[self.len] = w;
        self.len += 1;
        if self.len == OUTER_BLOCK {
            self.flush(hess);
        }
    }

    /// Adds the waiting terms to `hess` (packed upper triangle by rows).
    fn flush(&mut self, hess: &mut [f64]) {
        let q = self.q;
        let mut k = 0;
        if self.len == OUTER_BLOCK {
            // Destructuring ties the four-way sum below to OUTER_BLOCK.
            let [w0, w1, w2, w3] = self.w;
            let (v0, rest) = self.v.split_at(q);
            let (v1, rest) = rest.split_at(q);
            let (v2, v3) = rest.split_at(q);
            for a in 0..q {
                let (c0, c1, c2, c3) = (w0 * v0[a], w1 * v1[a], w2 * v2[a], w3 * v3[a]);
                let n = q - a;
                for ((((hk, &b0), &b1), &b2), &b3) in hess[k..k + n]
                    .iter_mut()
                    .zip(&v0[a..])
                    .zip(&v1[a..])
                    .zip(&v2[a..])
                    .zip(&v3[a..])
                {
                    *hk = *hk + c0 * b0 + c1 * b1 + c2 * b2 + c3 * b3;
                }
                k += n;
            }
        } else {
            for s in 0..self.len {
                let v = &self.v[s * q..(s + 1) * q];
                let w = self.w[s];
                let mut k = 0;
                for a in 0..q {
                    let ca = w * v[a];
                    let n = q - a;
                    for (hk, &vb) in hess[k..k + n].iter_mut().zip(&v[a..]) {
                        *hk += ca * vb;
                    }
                    k += n;
                }
            }
        }
        self.len = 0;
    }
}

fn unpack(packed: &[f64], q: usize) -> Vec<f64> {
    let mut full = vec![0.0; q * q];
    let mut k = 0;
    for a in 0..q {
        for b in a..q {
            full[a * q + b] = packed[k];
            full[b * q + a] = packed[k];
            k += 1;
        }
    }
    full
}

/// `m_i = y_i (w·x_i + b)`.
fn margins(data: &Data, theta: &[f64], m: &mut [f64]) {
    let (w, b) = theta.split_at(data.p);
    data.scores(w, m);
    m.par_chunks_mut(CHUNK).enumerate().for_each(|(c, o)| {
        for (k, v) in o.iter_mut().enumerate() {
            *v = data.y[c * CHUNK + k] * (*v + b[0]);
        }
    });
}

/// Minimises `φ(t) = P_h(θ + t d)` (convex, piecewise quadratic) by a
/// safeguarded Newton iteration on `φ'`, then makes sure that `φ` really
/// decreased (halving `t` if round-off says otherwise). Returns 0 if no
/// decrease was found.
fn line_search(
    data: &Data,
    theta: &[f64],
    dir: &[f64],
    m: &[f64],
    delta: &[f64],
    h: f64,
    slope0: f64,
) -> f64 {
    let p = data.p;
    // (φ(t), φ'(t), φ''(t)).
    let eval = |t: f64| -> (f64, f64, f64) {
        let parts = chunked(data.n, |r| {
            let (mut f, mut d1, mut d2) = (0.0, 0.0, 0.0);
            for i in r {
                let (l, dl) = huber(m[i] + t * delta[i], h);
                if dl != 0.0 {
                    let c = data.cap[i];
                    f += c * l;
                    d1 += c * dl * delta[i];
                    if dl > -1.0 {
                        d2 += c / h * delta[i] * delta[i];
                    }
                }
            }
            (f, d1, d2)
        });
        let (mut f, mut d1, mut d2) = (0.0, 0.0, 0.0);
        for (tw, dw) in theta[..p].iter().zip(&dir[..p]) {
            let v = tw + t * dw;
            f += 0.5 * v * v;
            d1 += v * dw;
            d2 += dw * dw;
        }
        for (a, b, c) in parts {
            f += a;
            d1 += b;
            d2 += c;
        }
        (f, d1, d2)
    };
    let (f0, _, _) = eval(0.0);
    let tol = 1e-10 * slope0.abs();
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    let mut t = 1.0;
    let mut f_t = f64::INFINITY;
    for _ in 0..60 {
        let (f, d1, d2) = eval(t);
        f_t = f;
        if d1.abs() <= tol {
            break;
        }
        if d1 < 0.0 {
            lo = t;
        } else {
            hi = t;
        }
        let mut next = if d2 > 0.0 { t - d1 / d2 } else { f64::NAN };
        if hi.is_infinite() {
            if next.is_nan() || next <= lo {
                next = 2.0 * lo.max(t);
            }
        } else if next.is_nan() || next <= lo || next >= hi {
            next = 0.5 * (lo + hi);
        }
        if hi.is_finite() && hi - lo <= 1e-14 * hi {
            break;
        }
        t = next;
        f_t = f64::INFINITY;
    }
    if f_t <= f0 {
        return t;
    }
    // Round-off: the located minimiser does not decrease φ; backtrack.
    let mut t = if lo > 0.0 { lo } else { t };
    for _ in 0..40 {
        if eval(t).0 < f0 {
            return t;
        }
        t *= 0.5;
    }
    0.0
}

/// Solves `A x = −g` for symmetric positive (semi)definite `A` (`q × q`,
/// row-major): Cholesky of the Jacobi-scaled matrix `D A D`
/// (`D = diag(A)^{-1/2}`), with a tiny diagonal shift if needed and one step
/// of iterative refinement.
fn solve_spd(a: &[f64], g: &[f64], q: usize) -> Option<Vec<f64>> {
    let dsc: Vec<f64> = (0..q)
        .map(|i| {
            let v = a[i * q + i];
            if v > 0.0 { 1.0 / v.sqrt() } else { 1.0 }
        })
        .collect();
    let scaled: Vec<f64> = (0..q * q).map(|k| a[k] * dsc[k / q] * dsc[k % q]).collect();
    let mut shift = 1e-14;
    for _ in 0..10 {
        if let Some(l) = cholesky(&scaled, q, shift) {
            let rhs: Vec<f64> = g.iter().zip(&dsc).map(|(gv, dv)| -gv * dv).collect();
            let mut y = cholesky_apply(&l, &rhs, q);
            // One refinement step on the scaled system.
            let res: Vec<f64> = (0..q)
                .map(|i| rhs[i] - dot(&scaled[i * q..(i + 1) * q], &y))
                .collect();
            for (yv, cv) in y.iter_mut().zip(cholesky_apply(&l, &res, q)) {
                *yv += cv;
            }
            return Some(y.iter().zip(&dsc).map(|(yv, dv)| yv * dv).collect());
        }
        shift *= 100.0;
    }
    None
}

/// Rows of a column that [`cholesky`] reduces together.
const CHOLESKY_ROWS: usize = 8;

/// Lower Cholesky factor of `A + shift·I`, or `None` if not positive definite.
///
/// Column by column (Crout): each entry is `a_ij − Σ_{k<j} l_ik l_jk` summed
/// in `k` order, divided by `l_jj`, so every entry is the same number as in
/// the row-by-row order; the rows below a diagonal are independent, and
/// [`CHOLESKY_ROWS`] of them are reduced at once so that their sums do not
/// wait on each other (the quartic maps' 407 × 407 Newton systems,
/// `docs/method.md` section 9.1).
fn cholesky(a: &[f64], q: usize, shift: f64) -> Option<Vec<f64>> {
    let mut l = vec![0.0; q * q];
    for j in 0..q {
        let lj = &l[j * q..j * q + j];
        let mut s = a[j * q + j] + shift;
        for &x in lj {
            s -= x * x;
        }
        if s.is_nan() || s <= 0.0 {
            return None;
        }
        let ljj = s.sqrt();
        l[j * q + j] = ljj;
        let mut i = j + 1;
        while i < q {
            let rows = (q - i).min(CHOLESKY_ROWS);
            let mut sums = [0.0; CHOLESKY_ROWS];
            {
                let (above, below) = l.split_at(i * q);
                let lj = &above[j * q..j * q + j];
                for (r, sum) in sums[..rows].iter_mut().enumerate() {
                    *sum = a[(i + r) * q + j];
                }
                if rows == CHOLESKY_ROWS {
                    let li: [&[f64]; CHOLESKY_ROWS] =
                        std::array::from_fn(|r| &below[r * q..r * q + j]);
                    for (k, &x) in lj.iter().enumerate() {
                        for r in 0..CHOLESKY_ROWS {
                            sums[r] -= li[r][k] * x;
                        }
                    }
                } else {
                    for (r, sum) in sums[..rows].iter_mut().enumerate() {
                        for (&y, &x) in below[r * q..r * q + j].iter().zip(lj) {
                            *sum -= y * x;
                        }
                    }
                }
            }
            for (r, sum) in sums[..rows].iter().enumerate() {
                l[(i + r) * q + j] = sum / ljj;
            }
            i += rows;
        }
    }
    Some(l)
}

/// Solves `L Lᵀ x = rhs`.
fn cholesky_apply(l: &[f64], rhs: &[f64], q: usize) -> Vec<f64> {
    let mut y = vec![0.0; q];
    for i in 0..q {
        let mut s = rhs[i];
        for k in 0..i {
            s -= l[i * q + k] * y[k];
        }
        y[i] = s / l[i * q + i];
    }
    let mut x = vec![0.0; q];
    for i in (0..q).rev() {
        let mut s = y[i];
        for k in i + 1..q {
            s -= l[k * q + i] * x[k];
        }
        x[i] = s / l[i * q + i];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn random_vec(rng: &mut rand_chacha::ChaCha8Rng, n: usize) -> Vec<f64> {
        (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
    }

    /// The column-by-column factor is the row-by-row one bit for bit, at sizes
    /// below, at and between multiples of `CHOLESKY_ROWS`, and both refuse the
    /// same indefinite matrix.
    #[test]
    fn cholesky_matches_the_row_by_row_order() {
        let reference = |a: &[f64], q: usize, shift: f64| -> Option<Vec<f64>> {
            let mut l = vec![0.0; q * q];
            for i in 0..q {
                for j in 0..=i {
                    let mut s = a[i * q + j];
                    if i == j {
                        s += shift;
                    }
                    for k in 0..j {
                        s -= l[i * q + k] * l[j * q + k];
                    }
                    if i == j {
                        if s.is_nan() || s <= 0.0 {
                            return None;
                        }
                        l[i * q + i] = s.sqrt();
                    } else {
                        l[i * q + j] = s / l[j * q + j];
                    }
                }
            }
            Some(l)
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for q in [1, 2, 7, 8, 9, 16, 17, 29, 41] {
            let b = random_vec(&mut rng, q * q);
            let mut a = vec![0.0; q * q];
            for i in 0..q {
                for j in 0..q {
                    a[i * q + j] = (0..q).map(|k| b[i * q + k] * b[j * q + k]).sum();
                }
            }
            for shift in [1e-3, 0.5] {
                let got = cholesky(&a, q, shift).expect("positive definite");
                let want = reference(&a, q, shift).expect("positive definite");
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "q {q}, shift {shift}");
            }
            let mut indefinite = a.clone();
            indefinite[(q - 1) * q + q - 1] = -1e3;
            assert!(cholesky(&indefinite, q, 0.0).is_none(), "q {q}");
            assert!(reference(&indefinite, q, 0.0).is_none(), "q {q}");
        }
    }

    /// Blocks of `OUTER_BLOCK` rank-one terms, and the remainder, add to the
    /// packed triangle exactly what one update after another adds.
    #[test]
    fn outer_blocks_add_the_terms_in_sample_order() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        for (p, samples) in [(1, 3), (5, 4), (6, 9), (13, 11)] {
            let q = p + 1;
            let start = random_vec(&mut rng, q * (q + 1) / 2);
            let xs: Vec<Vec<f64>> = (0..samples).map(|_| random_vec(&mut rng, p)).collect();
            let ws = random_vec(&mut rng, samples);
            let mut want = start.clone();
            for (x, &w) in xs.iter().zip(&ws) {
                let v: Vec<f64> = x.iter().copied().chain([1.0]).collect();
                let mut k = 0;
                for a in 0..q {
                    let ca = w * v[a];
                    for &vb in &v[a..] {
                        want[k] += ca * vb;
                        k += 1;
                    }
                }
            }
            let mut got = start;
            let mut block = OuterBlock::new(q);
            for (x, &w) in xs.iter().zip(&ws) {
                block.push(w, x, &mut got);
            }
            block.flush(&mut got);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "p {p}, {samples} samples");
        }
    }
}
