//! The learned feasibility constraint (paper §IV, eqs. "feaset" and "objf";
//! `docs/method.md`, section 8): a hypersurface `H(z) = zᵀ Q z + qᵀ z + c` on
//! features `z = φ(x, t; o)` of the state relative to an obstacle `o`, enforced
//! as one more CBF row of relative degree 1,
//!
//! `dH/dz · (∂φ/∂x (f(x) + g(x) u) + ∂φ/∂t) + pH H(z) >= 0`.
//!
//! A [`FeatureMap`] is written once, generic over the scalar; its Jacobian
//! defaults to exact forward-mode differentiation ([`FeatureMap::jacobian`]),
//! and [`learned_row`] builds the row from it and the system's `f`, `g`.
//! Systems with a closed form (the unicycle, the car) may override the whole
//! rows in their [`crate::core::plant::Plant::learned_rows`]; tests check the
//! two agree.

use num_dual::Dual;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::core::barrier::Row;
use crate::core::controller::RowError;
use crate::core::system::{ControlAffine, Scalar};

/// The largest feature dimension `D` the hot path holds on the stack: a
/// quartic map ([`quartic_dim`]) of up to 7 base features.
pub const MAX_FEATURES: usize = 35;

/// Dimension of a quartic map over `d` base features: the `d` features and
/// their `d (d + 1) / 2` pairwise products `z_i z_j` (`i <= j`).
///
/// The SVM's degree-2 kernel on these numbers makes `H` a quadratic in them,
/// that is, a general polynomial of degree 4 in the base features
/// (`docs/method.md`, section 9.1), while the model file, the learned row and
/// its cost per QP keep the form `zᵀ Q z + qᵀ z + c` of this module.
pub const fn quartic_dim(d: usize) -> usize {
    d + d * (d + 1) / 2
}

/// The products of a quartic map over `d` base features, in order: feature
/// `k` is `z_i z_j` for the `k - d`-th pair `(i, j)`, `i <= j`, row by row.
/// The values, the Jacobian and the names all follow this one order.
fn quartic_pairs(d: usize) -> QuarticPairs {
    QuarticPairs {
        d,
        k: d,
        i: 0,
        j: 0,
    }
}

/// The iterator of [`quartic_pairs`]: a plain counter, which the hot path
/// ([`lift_to_quartic_jacobian`] in every QP of a quartic map) compiles to
/// two nested loops.
struct QuarticPairs {
    d: usize,
    k: usize,
    i: usize,
    j: usize,
}

impl Iterator for QuarticPairs {
    type Item = (usize, (usize, usize));

    fn next(&mut self) -> Option<Self::Item> {
        if self.j == self.d {
            self.i += 1;
            self.j = self.i;
        }
        if self.i >= self.d {
            return None;
        }
        let item = (self.k, (self.i, self.j));
        self.k += 1;
        self.j += 1;
        Some(item)
    }
}

/// Appends to the `d` base features in `z[..d]` their pairwise products
/// `z_i z_j` (`i <= j`, row by row), into `z[d..quartic_dim(d)]`; for any
/// scalar, so maps differentiated by [`forward_jacobian`] lift the same way.
pub fn lift_to_quartic<S: Scalar>(z: &mut [S], d: usize) {
    for (k, (i, j)) in quartic_pairs(d) {
        z[k] = z[i] * z[j];
    }
}

/// [`lift_to_quartic`] with the Jacobian: row `k` of the product `z_i z_j`
/// is `z_i ∂z_j + z_j ∂z_i` (the product rule on the base rows `jac[..d]`).
pub fn lift_to_quartic_jacobian<const N: usize>(z: &mut [f64], jac: &mut [[f64; N]], d: usize) {
    for (k, (i, j)) in quartic_pairs(d) {
        z[k] = z[i] * z[j];
        jac[k] = std::array::from_fn(|c| z[i] * jac[j][c] + z[j] * jac[i][c]);
    }
}

/// The names of a quartic map over `base`: the base names, then `a*b` for
/// each product, in the order of [`lift_to_quartic`].
pub fn quartic_names(base: &[&str]) -> Vec<String> {
    let mut names: Vec<String> = base.iter().map(|n| (*n).to_owned()).collect();
    names.extend(quartic_pairs(base.len()).map(|(_, (i, j))| format!("{}*{}", base[i], base[j])));
    names
}

/// [`quartic_names`] as `'static` strings, for a map's `static` name list
/// (a `LazyLock`): the strings are leaked, so call it once per map.
pub fn static_quartic_names(base: &[&str]) -> Vec<&'static str> {
    quartic_names(base)
        .into_iter()
        .map(|n| &*Box::leak(n.into_boxed_str()))
        .collect()
}

/// Features `z = φ(x, t; o) ∈ R^D` of a state relative to an obstacle of type `O`.
pub trait FeatureMap<const N: usize, O>: Sync {
    /// `D`, at most [`MAX_FEATURES`].
    fn dim(&self) -> usize;
    /// Feature names, in order (the model file's `features`).
    fn names(&self) -> Vec<String>;
    /// `z = φ(x, t; o)` into `z[..D]`, generic over the scalar for differentiation.
    fn eval<S: Scalar>(&self, x: &[S; N], t: S, o: &O, z: &mut [S]);

    /// `z`, the Jacobian `∂φ/∂x` (row `i`: feature `i`) and `∂φ/∂t`, each into
    /// `[..D]`. Default: `N + 1` forward-mode passes, exact to rounding.
    fn jacobian(
        &self,
        x: &[f64; N],
        t: f64,
        o: &O,
        z: &mut [f64],
        jx: &mut [[f64; N]],
        jt: &mut [f64],
    ) {
        forward_jacobian(self, x, t, o, z, jx, jt);
    }

    /// `z = φ(x, t; o)` on `f64`.
    fn features(&self, x: &[f64; N], t: f64, o: &O, z: &mut [f64]) {
        self.eval(x, t, o, z);
    }
}

/// `z`, `∂φ/∂x` and `∂φ/∂t` of `map` by forward-mode automatic
/// differentiation ([`FeatureMap::eval`] on dual numbers): `N + 1` passes,
/// exact to rounding. The default of [`FeatureMap::jacobian`], callable by
/// maps that override it for some variants only.
pub fn forward_jacobian<const N: usize, O, F: FeatureMap<N, O> + ?Sized>(
    map: &F,
    x: &[f64; N],
    t: f64,
    o: &O,
    z: &mut [f64],
    jx: &mut [[f64; N]],
    jt: &mut [f64],
) {
    let d = map.dim();
    let mut zd = [Dual::new(0.0, 0.0); MAX_FEATURES];
    // One pass per state coordinate, then one for time.
    for k in 0..=N {
        let xs: [Dual<f64>; N] =
            std::array::from_fn(|i| Dual::new(x[i], if i == k { 1.0 } else { 0.0 }));
        let ts = Dual::new(t, if k == N { 1.0 } else { 0.0 });
        map.eval(&xs, ts, o, &mut zd[..d]);
        for (i, zi) in zd[..d].iter().enumerate() {
            match jx[i].get_mut(k) {
                Some(slot) => *slot = zi.eps,
                None => jt[i] = zi.eps,
            }
        }
    }
    for (zi, di) in z[..d].iter_mut().zip(&zd[..d]) {
        *zi = di.re;
    }
}

/// A learned hypersurface `H(z) = zᵀ Q z + qᵀ z + c` of any dimension `D`.
///
/// `Q` is kept as given (the model file's numbers) and symmetrised once at
/// construction; [`Self::value_gradient`] uses the symmetric part, so a
/// non-symmetric `Q` read from a file means the same `H`.
#[derive(Clone, Debug, PartialEq)]
pub struct Hypersurface {
    q_mat: Vec<Vec<f64>>,
    q_vec: Vec<f64>,
    c: f64,
    /// `0.5 (Q + Qᵀ)`, row-major `D × D`.
    sym: Vec<f64>,
}

/// Why a hypersurface could not be built.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum SurfaceError {
    /// `Q` is not `D × D` for `D = q.len()`, or `D` is out of range.
    #[error(
        "Q is {rows} x {cols:?} and q has {d} entries: expected a D x D matrix and D <= {MAX_FEATURES}"
    )]
    Shape {
        /// Rows of `Q`.
        rows: usize,
        /// Lengths of its rows.
        cols: Vec<usize>,
        /// Length of `q`.
        d: usize,
    },
    /// A coefficient is NaN or infinite.
    #[error("Q, q and c must be finite")]
    NonFinite,
}

impl Hypersurface {
    /// `H(z) = zᵀ Q z + qᵀ z + c`; `Q` is `D × D` (rows), `q` has `D` entries.
    ///
    /// ```
    /// use feasible::core::learned::Hypersurface;
    /// // H(z) = z0² - 1: inside the band |z0| <= 1.
    /// let h = Hypersurface::new(vec![vec![-1.0, 0.0], vec![0.0, 0.0]], vec![0.0, 0.0], 1.0).unwrap();
    /// let mut grad = [0.0; 2];
    /// assert_eq!(h.value_gradient(&[0.5, 3.0], &mut grad), 0.75);
    /// assert_eq!(grad, [-1.0, 0.0]);
    /// ```
    pub fn new(q_mat: Vec<Vec<f64>>, q_vec: Vec<f64>, c: f64) -> Result<Self, SurfaceError> {
        let d = q_vec.len();
        if d == 0 || d > MAX_FEATURES || q_mat.len() != d || q_mat.iter().any(|r| r.len() != d) {
            return Err(SurfaceError::Shape {
                rows: q_mat.len(),
                cols: q_mat.iter().map(Vec::len).collect(),
                d,
            });
        }
        if !(c.is_finite()
            && q_vec
                .iter()
                .chain(q_mat.iter().flatten())
                .all(|v| v.is_finite()))
        {
            return Err(SurfaceError::NonFinite);
        }
        let mut sym = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..d {
                sym[i * d + j] = 0.5 * (q_mat[i][j] + q_mat[j][i]);
            }
        }
        Ok(Self {
            q_mat,
            q_vec,
            c,
            sym,
        })
    }

    /// From an SVM's quadratic form fitted on the scaled features `z_i / s_i`:
    /// `Q_ij = Qs_ij / (s_i s_j)`, `q_i = qs_i / s_i`, the same `c` (exact up to
    /// rounding; `scale = None` keeps the form as it is).
    pub fn from_scaled_form(
        q_mat: &[Vec<f64>],
        q_vec: &[f64],
        c: f64,
        scale: Option<&[f64]>,
    ) -> Result<Self, SurfaceError> {
        let mut q_mat = q_mat.to_vec();
        let mut q_vec = q_vec.to_vec();
        if let Some(s) = scale {
            if s.len() != q_vec.len() {
                return Err(SurfaceError::Shape {
                    rows: q_mat.len(),
                    cols: q_mat.iter().map(Vec::len).collect(),
                    d: s.len(),
                });
            }
            for i in 0..q_vec.len() {
                q_vec[i] /= s[i];
                for j in 0..q_vec.len() {
                    if let Some(v) = q_mat.get_mut(i).and_then(|r| r.get_mut(j)) {
                        *v /= s[i] * s[j];
                    }
                }
            }
        }
        Self::new(q_mat, q_vec, c)
    }

    /// Dimension `D`.
    pub fn dim(&self) -> usize {
        self.q_vec.len()
    }

    /// `Q` as given.
    pub fn q_mat(&self) -> &[Vec<f64>] {
        &self.q_mat
    }

    /// `q`.
    pub fn q_vec(&self) -> &[f64] {
        &self.q_vec
    }

    /// `c`.
    pub fn c(&self) -> f64 {
        self.c
    }

    /// `H(z)`, writing `dH/dz = 2 Q_sym z + q` into `grad[..D]`.
    ///
    /// Every entry of `Q_sym z` is summed in index order, `Σ_j s_ij z_j` for
    /// `j = 0, 1, …`; up to sixteen entries advance together, a column of
    /// `Q_sym` at a time, so that their sums do not wait on each other (the
    /// quartic maps' 27- and 35-term forms, `docs/method.md`, section 9.1).
    /// The last block ends at `D` and may repeat entries of the one before,
    /// which it computes to the same numbers.
    pub fn value_gradient(&self, z: &[f64], grad: &mut [f64]) -> f64 {
        let d = self.q_vec.len();
        let qz = &mut grad[..d];
        let width = match d {
            16.. => 16,
            8.. => 8,
            4.. => 4,
            _ => 1,
        };
        let mut i = 0;
        while i < d {
            let start = i.min(d - width);
            match width {
                16 => form_rows::<16>(&self.sym, z, start, qz),
                8 => form_rows::<8>(&self.sym, z, start, qz),
                4 => form_rows::<4>(&self.sym, z, start, qz),
                _ => form_rows::<1>(&self.sym, z, start, qz),
            }
            i = start + width;
        }
        let mut value = self.c;
        for ((g, &zi), &qi) in qz.iter_mut().zip(z).zip(&self.q_vec) {
            value += zi * (*g + qi);
            *g = qi + 2.0 * *g;
        }
        value
    }

    /// `H(z)`.
    pub fn value(&self, z: &[f64]) -> f64 {
        let mut grad = [0.0; MAX_FEATURES];
        self.value_gradient(z, &mut grad)
    }
}

/// Entries `i .. i + R` of `sym z` (`sym` symmetric, `D × D` with
/// `D = qz.len()`) into `qz`, each summed in index order.
fn form_rows<const R: usize>(sym: &[f64], z: &[f64], i: usize, qz: &mut [f64]) {
    let d = qz.len();
    let mut acc = [0.0; R];
    for (column, &zj) in sym.chunks_exact(d).zip(z) {
        let column = &column[i..i + R];
        for r in 0..R {
            acc[r] += column[r] * zj;
        }
    }
    qz[i..i + R].copy_from_slice(&acc);
}

/// The model file's form `{"Q": [[..]], "q": [..], "c": x}`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SurfaceJson {
    #[serde(rename = "Q")]
    q_mat: Vec<Vec<f64>>,
    q: Vec<f64>,
    c: f64,
}

impl Serialize for Hypersurface {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        SurfaceJson {
            q_mat: self.q_mat.clone(),
            q: self.q_vec.clone(),
            c: self.c,
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for Hypersurface {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let j = SurfaceJson::deserialize(d)?;
        Hypersurface::new(j.q_mat, j.q, j.c).map_err(serde::de::Error::custom)
    }
}

/// The learned row at `(x, t)` for obstacle `o` by the default route: the
/// feature Jacobian ([`FeatureMap::jacobian`]) chained with `f` and `g`.
/// Returns the row and `H(z)`.
pub fn learned_row<Sys, F, O, const N: usize, const M: usize>(
    sys: &Sys,
    features: &F,
    h: &Hypersurface,
    x: &[f64; N],
    t: f64,
    o: &O,
    p_h: f64,
) -> Result<(Row<M>, f64), RowError>
where
    Sys: ControlAffine<N, M> + ?Sized,
    F: FeatureMap<N, O> + ?Sized,
{
    the_one_row(x, |emit| {
        learned_rows(sys, features, std::slice::from_ref(h), x, t, o, p_h, emit)
    })
}

/// The single row that `rows` hands to its `emit` (the learned rows of one
/// surface), and its `H(z)`.
pub fn the_one_row<const N: usize, const M: usize>(
    x: &[f64; N],
    rows: impl FnOnce(&mut dyn FnMut(Row<M>, f64) -> Result<(), RowError>) -> Result<(), RowError>,
) -> Result<(Row<M>, f64), RowError> {
    let mut out = None;
    rows(&mut |row, value| {
        out = Some((row, value));
        Ok(())
    })?;
    // Every route emits one row per surface; none would be a broken plant.
    out.ok_or_else(|| RowError::NotFinite {
        what: "learned",
        state: format!("{x:?}"),
    })
}

/// The learned rows of every surface of `surfaces` at `(x, t)`, handed to
/// `emit` with their `H(z)`: one Jacobian evaluation and one `f`, `g` for all
/// of them (a joined constraint has several surfaces).
#[allow(clippy::too_many_arguments)]
pub fn learned_rows<Sys, F, O, const N: usize, const M: usize>(
    sys: &Sys,
    features: &F,
    surfaces: &[Hypersurface],
    x: &[f64; N],
    t: f64,
    o: &O,
    p_h: f64,
    emit: &mut dyn FnMut(Row<M>, f64) -> Result<(), RowError>,
) -> Result<(), RowError>
where
    Sys: ControlAffine<N, M> + ?Sized,
    F: FeatureMap<N, O> + ?Sized,
{
    let d = features.dim();
    let mut z = [0.0; MAX_FEATURES];
    let mut jx = [[0.0; N]; MAX_FEATURES];
    let mut jt = [0.0; MAX_FEATURES];
    features.jacobian(x, t, o, &mut z[..d], &mut jx[..d], &mut jt[..d]);
    let f = sys.drift(x, t);
    let g = sys.actuation(x, t);
    for h in surfaces {
        let mut grad = [0.0; MAX_FEATURES];
        let value = h.value_gradient(&z[..d], &mut grad[..d]);
        // dH/dx = grad^T J, dH/dt = grad . jt.
        let mut dh_dx = [0.0; N];
        let mut dh_dt = 0.0;
        for i in 0..d {
            for (k, v) in dh_dx.iter_mut().enumerate() {
                *v += grad[i] * jx[i][k];
            }
            dh_dt += grad[i] * jt[i];
        }
        let mut a = [0.0; M];
        let mut c = dh_dt + p_h * value;
        for k in 0..N {
            c += dh_dx[k] * f[k];
            for (j, aj) in a.iter_mut().enumerate() {
                *aj += dh_dx[k] * g[k][j];
            }
        }
        let row = Row { a, c };
        if !(row.is_finite() && value.is_finite()) {
            return Err(RowError::NotFinite {
                what: "learned",
                state: format!("{x:?}"),
            });
        }
        emit(row, value)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::svm::{SvmParams, fit};
    use rand::{RngExt, SeedableRng};

    /// The products come row by row, `(i, j)` with `i <= j`, numbered from `d`.
    #[test]
    fn quartic_pairs_run_row_by_row() {
        for d in 0..8 {
            let mut expected = Vec::new();
            for i in 0..d {
                for j in i..d {
                    expected.push((d + expected.len(), (i, j)));
                }
            }
            assert_eq!(quartic_pairs(d).collect::<Vec<_>>(), expected, "d {d}");
            assert_eq!(d + expected.len(), quartic_dim(d));
        }
    }

    /// The form is summed row by row in index order, bit for bit, at every
    /// size (the order the quadratic maps' models were measured with; the
    /// quartic maps' former interleaved sums agreed with it to rounding).
    #[test]
    fn form_sums_keep_the_index_order() {
        let reference = |h: &Hypersurface, z: &[f64], grad: &mut [f64]| {
            let d = h.dim();
            let mut value = h.c;
            for i in 0..d {
                let mut qz = 0.0;
                for (s, zj) in h.sym[i * d..(i + 1) * d].iter().zip(z) {
                    qz += s * zj;
                }
                grad[i] = h.q_vec[i] + 2.0 * qz;
                value += z[i] * (qz + h.q_vec[i]);
            }
            value
        };
        let mut x = 0.37_f64;
        let mut next = || {
            x = (x * 9301.0 + 0.49297).fract();
            x * 4.0 - 2.0
        };
        for d in [1, 4, 7, 16, 17, 27, 35] {
            let q_mat: Vec<Vec<f64>> = (0..d).map(|_| (0..d).map(|_| next()).collect()).collect();
            let q_vec: Vec<f64> = (0..d).map(|_| next()).collect();
            let h = Hypersurface::new(q_mat, q_vec, next()).unwrap();
            for _ in 0..20 {
                let z: Vec<f64> = (0..d).map(|_| 3.0 * next()).collect();
                let (mut g, mut g_ref) = ([7.0; MAX_FEATURES], [0.0; MAX_FEATURES]);
                let v = h.value_gradient(&z, &mut g);
                let v_ref = reference(&h, &z, &mut g_ref);
                assert_eq!(v.to_bits(), v_ref.to_bits(), "d {d}");
                assert_eq!(g[..d], g_ref[..d], "d {d}");
            }
        }
    }

    /// The raw-feature surface of an SVM fitted on scaled features equals the
    /// SVM's decision on the scaled features.
    #[test]
    fn scaled_form_folds_back_into_raw_features() {
        let scale = [10.0, 1.0, 10.0, 2.0, 0.1];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let raw: Vec<[f64; 5]> = (0..200)
            .map(|_| {
                [
                    rng.random_range(-60.0..15.0),
                    rng.random_range(-1.0..5.0),
                    rng.random_range(0.0..20.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-0.2..0.2),
                ]
            })
            .collect();
        let scaled: Vec<f64> = raw
            .iter()
            .flat_map(|z| (0..5).map(move |i| z[i] / scale[i]))
            .collect();
        let y: Vec<f64> = raw
            .iter()
            .map(|z| {
                if z[0] + 3.0 * z[1] - z[2] < -20.0 {
                    -1.0
                } else {
                    1.0
                }
            })
            .collect();
        let model = fit(&scaled, 5, &y, &SvmParams::default()).unwrap();
        let q = model.quadratic();
        let h = Hypersurface::from_scaled_form(&q.q_mat, &q.q_vec, q.c, Some(&scale)).unwrap();
        for (z, zs) in raw.iter().zip(scaled.chunks_exact(5)) {
            let want = model.decision(zs);
            let got = h.value(z);
            assert!(
                (got - want).abs() < 1e-9 * (1.0 + want.abs()),
                "{got} vs {want}"
            );
        }
    }

    /// The lifted Jacobian equals forward-mode differentiation of the lifted
    /// values (exact to rounding), and the names follow the values' order.
    #[test]
    fn quartic_lift_matches_its_derivative() {
        struct Base;
        impl FeatureMap<2, ()> for Base {
            fn dim(&self) -> usize {
                quartic_dim(3)
            }
            fn names(&self) -> Vec<String> {
                quartic_names(&["a", "b", "c"])
            }
            fn eval<S: Scalar>(&self, x: &[S; 2], t: S, _o: &(), z: &mut [S]) {
                z[0] = x[0].sin() * x[1];
                z[1] = (x[0] * x[1] + t).exp();
                z[2] = x[1].recip();
                lift_to_quartic(z, 3);
            }
        }
        let (x, t) = ([0.7, -1.3], 0.2);
        let d = quartic_dim(3);
        assert_eq!(d, 9);
        let (mut z, mut jx, mut jt) = (
            [0.0; MAX_FEATURES],
            [[0.0; 2]; MAX_FEATURES],
            [0.0; MAX_FEATURES],
        );
        forward_jacobian(&Base, &x, t, &(), &mut z, &mut jx, &mut jt);
        // The base rows in closed form, then the lift.
        let (sa, ca) = f64::sin_cos(x[0]);
        let e = (x[0] * x[1] + t).exp();
        let mut zl = [0.0; MAX_FEATURES];
        let mut jl = [[0.0; 2]; MAX_FEATURES];
        zl[..3].copy_from_slice(&[sa * x[1], e, 1.0 / x[1]]);
        jl[..3].copy_from_slice(&[
            [ca * x[1], sa],
            [x[1] * e, x[0] * e],
            [0.0, -1.0 / (x[1] * x[1])],
        ]);
        lift_to_quartic_jacobian(&mut zl, &mut jl, 3);
        for k in 0..d {
            assert!(
                (z[k] - zl[k]).abs() <= 1e-14 * (1.0 + zl[k].abs()),
                "z[{k}]"
            );
            for c in 0..2 {
                let (got, want) = (jl[k][c], jx[k][c]);
                assert!(
                    (got - want).abs() <= 1e-13 * (1.0 + want.abs()),
                    "J[{k}][{c}]: {got} vs {want}"
                );
            }
        }
        assert_eq!(zl[3], zl[0] * zl[0]);
        assert_eq!(zl[4], zl[0] * zl[1]);
        assert_eq!(zl[8], zl[2] * zl[2]);
        let names = Base.names();
        assert_eq!(names.len(), d);
        assert_eq!(
            (names[3].as_str(), names[4].as_str(), names[8].as_str()),
            ("a*a", "a*b", "c*c")
        );
        assert!(quartic_dim(7) <= MAX_FEATURES);
    }

    #[test]
    fn shape_and_finiteness_are_checked() {
        assert!(Hypersurface::new(vec![vec![1.0]], vec![0.0, 1.0], 0.0).is_err());
        assert!(Hypersurface::new(vec![vec![f64::NAN]], vec![0.0], 0.0).is_err());
        assert!(Hypersurface::new(vec![], vec![], 0.0).is_err());
        let h =
            Hypersurface::new(vec![vec![1.0, 2.0], vec![0.0, 1.0]], vec![0.0, 0.0], 0.0).unwrap();
        // The symmetric part: z0² + 2 z0 z1 + z1².
        assert_eq!(h.value(&[1.0, 1.0]), 4.0);
        let json = serde_json::to_string(&h).unwrap();
        assert_eq!(json, r#"{"Q":[[1.0,2.0],[0.0,1.0]],"q":[0.0,0.0],"c":0.0}"#);
        let back: Hypersurface = serde_json::from_str(&json).unwrap();
        assert_eq!(back, h);
        assert!(
            serde_json::from_str::<Hypersurface>(r#"{"Q":[[1.0]],"q":[0.0,1.0],"c":0}"#).is_err()
        );
    }
}
