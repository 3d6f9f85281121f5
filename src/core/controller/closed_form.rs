//! The closed-form paths of the CBF–CLF–QP (`docs/method.md`, section 5):
//! the separable relaxation (box, single-control rows, CLF rows) and the
//! one-row answer on top of it, which decide most robot QPs exactly before
//! the solver is called ([`CbfQp::solve_closed_form`]).

use super::{CbfQp, CbfQpSettings, HardRow, InputBounds, SolvePath};
use crate::core::barrier::Row;

impl<const M: usize> CbfQp<M> {
    /// The separable relaxation of the pushed rows, with the hard rows outside
    /// it listed in `others`; `None` when the rows do not separate (a polytope
    /// of bounds, two CLF rows on one control or one CLF row on two, a
    /// non-finite number, a non-positive weight, an empty interval).
    pub(super) fn separable(&mut self) -> Option<Separable<M>> {
        let mut sep = self.separable_base?;
        sep.reference = self.reference.unwrap_or([0.0; M]);
        let n_bounds = self.settings.bounds.rows();
        // Hard rows on one control tighten its interval; the others are
        // checked at the relaxation's optimum.
        self.others.clear();
        for (i, r) in self.rows.iter().enumerate() {
            let mut nonzero = M;
            let mut count = 0;
            for (j, &aj) in r.row.a.iter().enumerate() {
                if aj != 0.0 {
                    nonzero = j;
                    count += 1;
                }
            }
            if count != 1 || r.soft {
                self.others.push(i);
                continue;
            }
            let (aj, c) = (r.row.a[nonzero], r.row.c);
            if !(aj.is_finite() && c.is_finite()) {
                return None;
            }
            // aj u + c >= 0.
            let bound = -c / aj;
            if aj > 0.0 {
                if bound > sep.lo[nonzero] {
                    sep.lo[nonzero] = bound;
                    sep.lo_src[nonzero] = n_bounds + i;
                }
            } else if bound < sep.hi[nonzero] {
                sep.hi[nonzero] = bound;
                sep.hi_src[nonzero] = n_bounds + i;
            }
        }
        for clf in &self.clfs {
            let mut count = 0;
            for (j, &aj) in clf.a.iter().enumerate() {
                if aj != 0.0 {
                    if sep.clf[j].is_some() || !aj.is_finite() {
                        return None;
                    }
                    sep.clf[j] = Some((aj, clf.c));
                    count += 1;
                }
            }
            if count > 1 || !clf.c.is_finite() {
                return None;
            }
        }
        for j in 0..M {
            if !(sep.reference[j].is_finite() && sep.lo[j] <= sep.hi[j]) {
                return None;
            }
        }
        Some(sep)
    }

    /// The QP's answer in closed form, when the separable relaxation (box,
    /// single-control rows, CLF rows) plus at most one other row decides it
    /// (`docs/method.md`, section 5); `None` leaves the QP to the solver.
    ///
    /// 1. The relaxation splits into one problem per control,
    ///    `min w (u - r)² + p0 max(0, a u + c)²` over `lo <= u <= hi`
    ///    ([`Separable::minimiser`]). When every other hard row
    ///    holds there (no tolerance), that point is feasible for the QP and
    ///    optimal for a relaxation of it, hence its unique optimum.
    /// 2. Otherwise, without relaxed rows, each violated row `α . u + γ >= 0`
    ///    in turn: if no `u` in the intervals meets it (by a margin of `1e-6`
    ///    of its scale, so that the solver's tolerance cannot disagree), the
    ///    QP is infeasible. Else the optimum of the relaxation with that row
    ///    has it active with a multiplier `λ > 0` where
    ///    `g(λ) = α . u(λ) + γ = 0`, `u(λ)` the relaxation's minimiser with
    ///    the added cost `-λ (α . u)` ([`LambdaPath`]);
    ///    `g` is continuous, non-decreasing and piecewise linear, so `λ` is
    ///    found exactly between two of its at most `3 M` breakpoints. When
    ///    every other hard row holds at that point, it is the QP's optimum
    ///    (KKT of a relaxation, feasible for the QP).
    pub(super) fn solve_closed_form(&mut self) -> Option<ClosedAnswer<M>> {
        let sep = self.separable()?;
        self.closed_active.clear();
        let mut u = [0.0; M];
        let mut rests_on = [None; M];
        for j in 0..M {
            (u[j], rests_on[j]) = sep.minimiser(j);
            if !u[j].is_finite() {
                return None;
            }
        }
        let holds_others = |rows: &[HardRow<M>], others: &[usize], u: &[f64; M], skip: usize| {
            // `false` for NaN.
            others
                .iter()
                .all(|&i| i == skip || rows[i].row.value(u) >= 0.0)
        };
        if holds_others(&self.rows, &self.others, &u, usize::MAX) {
            self.finish_closed_form(&u, &rests_on, None);
            return Some(ClosedAnswer::Optimum {
                u,
                path: SolvePath::ClosedForm,
            });
        }
        if self.rows.iter().any(|r| r.soft) {
            return None;
        }
        let n_bounds = self.settings.bounds.rows();
        for k in 0..self.others.len() {
            let i = self.others[k];
            let row = self.rows[i].row;
            if row.value(&u) >= 0.0 {
                continue;
            }
            match sep.with_row(&row, &mut self.breakpoints) {
                WithRow::Undecided => return None,
                WithRow::Empty => {
                    // Farkas: the row plus, for each control it uses, the
                    // interval end that maximises `α_j u_j`.
                    self.closed_active.clear();
                    self.closed_active.push(n_bounds + i);
                    for (j, &alpha) in row.a.iter().enumerate() {
                        if alpha > 0.0 {
                            self.closed_active.push(sep.hi_src[j]);
                        } else if alpha < 0.0 {
                            self.closed_active.push(sep.lo_src[j]);
                        }
                    }
                    self.closed_active.sort_unstable();
                    return Some(ClosedAnswer::Infeasible);
                }
                WithRow::Optimum { u: u1, rests_on } => {
                    if holds_others(&self.rows, &self.others, &u1, i) {
                        self.finish_closed_form(&u1, &rests_on, Some(n_bounds + i));
                        return Some(ClosedAnswer::Optimum {
                            u: u1,
                            path: SolvePath::OneRow,
                        });
                    }
                }
            }
        }
        None
    }

    /// Records a closed-form optimum `u`: its relaxations `delta` in
    /// `closed_x` and its active rows (ascending) in `closed_active`.
    fn finish_closed_form(
        &mut self,
        u: &[f64; M],
        rests_on: &[Option<usize>; M],
        row: Option<usize>,
    ) {
        let k = self.clfs.len();
        let x = &mut self.closed_x;
        if x.len() < M + k {
            x.resize(M + k, 0.0);
        }
        x[..M].copy_from_slice(u);
        let active = &mut self.closed_active;
        active.clear();
        // The interval ends and the row, in ascending order (insertion: at
        // most M + 1 of them) ...
        for i in rests_on.iter().flatten().copied().chain(row) {
            active.push(i);
            let mut p = active.len() - 1;
            while p > 0 && active[p - 1] > active[p] {
                active.swap(p - 1, p);
                p -= 1;
            }
        }
        // ... then the active CLF rows, which come after every hard row.
        let n_rows = self.settings.bounds.rows() + self.rows.len();
        for (kk, clf) in self.clfs.iter().enumerate() {
            let v = clf.a.iter().zip(u).map(|(a, u)| a * u).sum::<f64>() + clf.c;
            x[M + kk] = if v > 0.0 {
                active.push(n_rows + kk);
                v
            } else {
                0.0
            };
        }
    }
}

/// A closed-form answer of [`CbfQp::solve_closed_form`].
pub(super) enum ClosedAnswer<const M: usize> {
    /// The QP's optimum control and the path that found it.
    Optimum { u: [f64; M], path: SolvePath },
    /// No control in the intervals meets one of the rows.
    Infeasible,
}

/// What the separable relaxation plus one row `α . u + γ >= 0` gives.
enum WithRow<const M: usize> {
    /// The row cannot be met within the intervals.
    Empty,
    /// Too close to call within the solver's tolerance, or not finite.
    Undecided,
    /// The relaxation's optimum with the row, and the interval ends it rests on.
    Optimum {
        u: [f64; M],
        rests_on: [Option<usize>; M],
    },
}

/// The separable relaxation of a CBF–CLF–QP: per control `u_j` its interval
/// `[lo_j, hi_j]` (box and single-control hard rows), its weight and
/// reference, and its CLF row `a u_j + c <= delta`, if any.
#[derive(Clone, Copy, Debug)]
pub(super) struct Separable<const M: usize> {
    lo: [f64; M],
    hi: [f64; M],
    /// QP row index of the bound each interval end comes from.
    lo_src: [usize; M],
    hi_src: [usize; M],
    weight: [f64; M],
    reference: [f64; M],
    /// `(a, c)` of the control's CLF row.
    clf: [Option<(f64, f64)>; M],
    /// Weight of every CLF relaxation.
    p0: f64,
}

impl<const M: usize> Separable<M> {
    /// The part of the relaxation the settings fix: the box, the weights,
    /// `p0`; `None` when they do not separate (a polytope of bounds) or a
    /// weight is not positive and finite. Without bounds the box is all of
    /// `R^M`, with no rows behind its (infinite) ends.
    pub(super) fn base(settings: &CbfQpSettings<M>) -> Option<Self> {
        let p0 = settings.delta_weight;
        let positive = |w: f64| w > 0.0 && w.is_finite();
        if !(positive(p0) && settings.control_weight.iter().all(|&w| positive(w))) {
            return None;
        }
        let (lo, hi, lo_src, hi_src) = match &settings.bounds {
            InputBounds::Box { lo, hi } => (
                *lo,
                *hi,
                std::array::from_fn(|j| 2 * j),
                std::array::from_fn(|j| 2 * j + 1),
            ),
            InputBounds::Unbounded => (
                [f64::NEG_INFINITY; M],
                [f64::INFINITY; M],
                [usize::MAX; M],
                [usize::MAX; M],
            ),
            InputBounds::Polytope { .. } => return None,
        };
        Some(Self {
            lo,
            hi,
            lo_src,
            hi_src,
            weight: settings.control_weight,
            reference: [0.0; M],
            clf: [None; M],
            p0,
        })
    }

    /// The relaxation's minimiser for control `j`, of
    /// `w (u - r)² + p0 max(0, a u + c)²` over `[lo, hi]`, and the bound row
    /// it rests on: `u = r` if the CLF row is slack there, else
    /// `(w r - p0 a c) / (w + p0 a²)`, clamped.
    fn minimiser(&self, j: usize) -> (f64, Option<usize>) {
        let (w, r) = (self.weight[j], self.reference[j]);
        let free = match self.clf[j] {
            Some((a, c)) if a * r + c > 0.0 => (w * r - self.p0 * a * c) / (w + self.p0 * a * a),
            _ => r,
        };
        self.clamp(j, free)
    }

    /// The derivative `φ(u) = 2 w (u - r) + 2 p0 a max(0, a u + c)` of
    /// control `j`'s cost: continuous, strictly increasing, with a kink at
    /// `a u + c = 0`.
    fn slope(&self, j: usize, u: f64) -> f64 {
        let (w, r) = (self.weight[j], self.reference[j]);
        let clf = self.clf[j].map_or(0.0, |(a, c)| 2.0 * self.p0 * a * (a * u + c).max(0.0));
        2.0 * w * (u - r) + clf
    }

    /// `u_j` clamped to its interval, and the bound row it then rests on.
    fn clamp(&self, j: usize, free: f64) -> (f64, Option<usize>) {
        if free < self.lo[j] {
            (self.lo[j], Some(self.lo_src[j]))
        } else if free > self.hi[j] {
            (self.hi[j], Some(self.hi_src[j]))
        } else {
            (free, None)
        }
    }

    /// The relaxation's optimum with the one extra row `α . u + γ >= 0`,
    /// violated at its optimum without it (`λ = 0`). `breakpoints` is a
    /// reusable buffer.
    fn with_row(&self, row: &Row<M>, breakpoints: &mut Vec<f64>) -> WithRow<M> {
        if !row.is_finite() {
            return WithRow::Undecided;
        }
        // The row's largest value over the intervals, and its scale.
        let (mut best, mut scale) = (row.c, row.c.abs());
        for (j, &alpha) in row.a.iter().enumerate() {
            let end = if alpha > 0.0 {
                self.hi[j]
            } else if alpha < 0.0 {
                self.lo[j]
            } else {
                continue;
            };
            best += alpha * end;
            scale += alpha.abs() * end.abs().max(1.0);
        }
        if best.is_nan() {
            return WithRow::Undecided;
        }
        const MARGIN: f64 = 1e-6;
        if best < -MARGIN * scale {
            return WithRow::Empty;
        }
        if best <= MARGIN * scale {
            return WithRow::Undecided;
        }
        let path = LambdaPath::new(self, row);
        // λ where some `u_j` reaches an interval end or its CLF kink.
        breakpoints.clear();
        for (j, &alpha) in row.a.iter().enumerate() {
            if alpha == 0.0 {
                continue;
            }
            let kink = self.clf[j].and_then(|(a, c)| (a != 0.0).then(|| -c / a));
            for u in [Some(self.lo[j]), Some(self.hi[j]), kink]
                .into_iter()
                .flatten()
            {
                let lambda = self.slope(j, u) * path.inv_alpha[j];
                if lambda > 0.0 && lambda.is_finite() {
                    breakpoints.push(lambda);
                }
            }
        }
        breakpoints.sort_unstable_by(f64::total_cmp);
        // The piece [λa, λb] where g crosses 0 (g(0) < 0), by bisection over
        // the breakpoints and a point beyond them; g is linear on it.
        let far = 2.0 * breakpoints.last().copied().unwrap_or(0.0) + 1.0;
        let g = |lambda: f64| path.at(self, row, lambda).2;
        let g_far = g(far);
        let (lambda_a, g_a, lambda_b, g_b) = if g_far >= 0.0 {
            // The first breakpoint with g >= 0 (or `far`).
            let (mut lo, mut hi) = (0, breakpoints.len());
            let mut g_hi = g_far;
            while lo < hi {
                let mid = (lo + hi) / 2;
                let g_mid = g(breakpoints[mid]);
                if g_mid >= 0.0 {
                    (hi, g_hi) = (mid, g_mid);
                } else {
                    lo = mid + 1;
                }
            }
            let lambda_b = breakpoints.get(hi).copied().unwrap_or(far);
            let lambda_a = if hi == 0 { 0.0 } else { breakpoints[hi - 1] };
            (lambda_a, g(lambda_a), lambda_b, g_hi)
        } else {
            // Beyond the last breakpoint g is linear: extend it if it rises.
            let last = breakpoints.last().copied().unwrap_or(0.0);
            let g_last = g(last);
            let rises = g_far > g_last;
            if !rises {
                // `g` stays below 0 although the row can be met: rounding.
                return WithRow::Undecided;
            }
            (last, g_last, far, g_far)
        };
        let lambda = lambda_a + (0.0 - g_a) * (lambda_b - lambda_a) / (g_b - g_a);
        let (u, rests_on, g) = path.at(self, row, lambda);
        // Rounding may leave the row a hair short of active.
        let size = row.c.abs()
            + row
                .a
                .iter()
                .zip(&u)
                .map(|(a, u)| (a * u).abs())
                .sum::<f64>();
        if !(g >= -1e-12 * size && g_a < 0.0 && u.iter().all(|v| v.is_finite())) {
            return WithRow::Undecided;
        }
        WithRow::Optimum { u, rests_on }
    }
}

/// With the row `α . u + γ >= 0` and its multiplier `λ`, control `j`
/// minimises `w (u - r)² + p0 max(0, a u + c)² - λ α_j u` over `[lo, hi]`:
/// it solves `φ(u) = λ α_j` ([`Separable::slope`]), on the CLF row's slack
/// piece if that root lies there, else on its active piece, then clamps.
/// On each piece `u = base + rate λ`, so an evaluation needs no division.
struct LambdaPath<const M: usize> {
    slack_rate: [f64; M],
    clf_base: [f64; M],
    clf_rate: [f64; M],
    inv_alpha: [f64; M],
}

impl<const M: usize> LambdaPath<M> {
    fn new(sep: &Separable<M>, row: &Row<M>) -> Self {
        let mut path = Self {
            slack_rate: [0.0; M],
            clf_base: [0.0; M],
            clf_rate: [0.0; M],
            inv_alpha: [0.0; M],
        };
        for (j, &alpha) in row.a.iter().enumerate() {
            let (w, r) = (sep.weight[j], sep.reference[j]);
            path.slack_rate[j] = 0.5 * alpha / w;
            path.inv_alpha[j] = 1.0 / alpha;
            if let Some((a, c)) = sep.clf[j] {
                let den = w + sep.p0 * a * a;
                path.clf_base[j] = (w * r - sep.p0 * a * c) / den;
                path.clf_rate[j] = 0.5 * alpha / den;
            }
        }
        path
    }

    /// `u(λ)`, the bound rows it rests on, and `g(λ) = α . u(λ) + γ`.
    fn at(
        &self,
        sep: &Separable<M>,
        row: &Row<M>,
        lambda: f64,
    ) -> ([f64; M], [Option<usize>; M], f64) {
        let mut u = [0.0; M];
        let mut rests_on = [None; M];
        for j in 0..M {
            let slack = sep.reference[j] + self.slack_rate[j] * lambda;
            let free = match sep.clf[j] {
                Some((a, c)) if a * slack + c > 0.0 => self.clf_base[j] + self.clf_rate[j] * lambda,
                _ => slack,
            };
            (u[j], rests_on[j]) = sep.clamp(j, free);
        }
        (u, rests_on, row.value(&u))
    }
}
