//! Cross-checks `feasible::core::qp` against Clarabel on random instances
//! (feasible and infeasible, with degenerate families), checks KKT
//! conditions independently, and runs proptest properties.

// Dense numerical test code indexes several arrays with the same loop index.
#![allow(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT::NonnegativeConeT,
};
use feasible::core::qp::{QpProblem, QpSettings, QpSolver, QpStatus};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------------------
// Instances
// ---------------------------------------------------------------------------

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Expect {
    Feasible,
    Infeasible,
}

#[derive(Debug, Clone)]
struct Instance {
    n: usize,
    m: usize,
    /// Dense P (always filled, row-major, symmetric).
    p: Vec<f64>,
    /// Diagonal of P when P is diagonal (then the diagonal fast path is used).
    p_diag: Option<Vec<f64>>,
    q: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    expect: Expect,
}

impl Instance {
    fn problem(&self) -> QpProblem<'_> {
        match &self.p_diag {
            Some(d) => QpProblem::diagonal(d, &self.q, &self.a, &self.b),
            None => QpProblem::dense(&self.p, &self.q, &self.a, &self.b),
        }
    }
    fn row(&self, i: usize) -> &[f64] {
        &self.a[i * self.n..(i + 1) * self.n]
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |acc, x| acc.max(x.abs()))
}

fn unit_vec(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    loop {
        let v: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let nv = norm(&v);
        if nv > 0.1 {
            return v.iter().map(|x| x / nv).collect();
        }
    }
}

fn log_uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    10f64.powf(rng.random_range(lo..hi))
}

/// Random P: 1/3 diagonal, 1/6 = 2I (diagonal path), rest dense SPD.
fn random_p(rng: &mut ChaCha8Rng, n: usize) -> (Vec<f64>, Option<Vec<f64>>) {
    let kind = rng.random_range(0..6);
    if kind == 0 {
        let d = vec![2.0; n];
        (diag_dense(&d), Some(d))
    } else if kind <= 2 {
        let d: Vec<f64> = (0..n).map(|_| log_uniform(rng, -1.0, 1.0)).collect();
        (diag_dense(&d), Some(d))
    } else {
        let mm: Vec<f64> = (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let delta = log_uniform(rng, -2.0, 0.0);
        let mut p = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let mut s = 0.0;
                for k in 0..n {
                    s += mm[i * n + k] * mm[j * n + k];
                }
                p[i * n + j] = s + if i == j { delta } else { 0.0 };
            }
        }
        (p, None)
    }
}

fn diag_dense(d: &[f64]) -> Vec<f64> {
    let n = d.len();
    let mut p = vec![0.0; n * n];
    for i in 0..n {
        p[i * n + i] = d[i];
    }
    p
}

/// Random row scaling (10^U(-6,6)) and objective scaling (10^U(-3,3)),
/// each with probability 0.3. Preserves the verdict and the optimum.
fn random_rescale(rng: &mut ChaCha8Rng, inst: &mut Instance) {
    if rng.random_bool(0.3) {
        for i in 0..inst.m {
            let c = log_uniform(rng, -6.0, 6.0);
            for v in &mut inst.a[i * inst.n..(i + 1) * inst.n] {
                *v *= c;
            }
            inst.b[i] *= c;
        }
    }
    if rng.random_bool(0.3) {
        let c = log_uniform(rng, -3.0, 3.0);
        inst.p.iter_mut().for_each(|v| *v *= c);
        if let Some(d) = &mut inst.p_diag {
            d.iter_mut().for_each(|v| *v *= c);
        }
        inst.q.iter_mut().for_each(|v| *v *= c);
    }
}

fn random_n(rng: &mut ChaCha8Rng) -> usize {
    if rng.random_bool(0.1) {
        rng.random_range(9..=16)
    } else {
        rng.random_range(1..=8)
    }
}

/// Appends `row` with a right-hand side that `xf` satisfies with normalised
/// slack in [1e-3, 1].
fn push_feasible_row(
    rng: &mut ChaCha8Rng,
    a: &mut Vec<f64>,
    b: &mut Vec<f64>,
    row: &[f64],
    xf: &[f64],
) {
    let margin = rng.random_range(1e-3..1.0) * norm(row);
    a.extend_from_slice(row);
    b.push(dot(row, xf) - margin);
}

fn new_instance(rng: &mut ChaCha8Rng, n: usize) -> (Vec<f64>, Option<Vec<f64>>, Vec<f64>) {
    let (p, pd) = random_p(rng, n);
    let q: Vec<f64> = (0..n).map(|_| rng.random_range(-3.0..3.0)).collect();
    (p, pd, q)
}

fn finish(
    n: usize,
    p: Vec<f64>,
    p_diag: Option<Vec<f64>>,
    q: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    expect: Expect,
) -> Instance {
    let m = b.len();
    assert_eq!(a.len(), m * n);
    Instance {
        n,
        m,
        p,
        p_diag,
        q,
        a,
        b,
        expect,
    }
}

/// Family 1: random rows around a strictly feasible point.
fn gen_random_feasible(rng: &mut ChaCha8Rng) -> Instance {
    let n = random_n(rng);
    let m = rng.random_range(1..=64);
    let (p, pd, q) = new_instance(rng, n);
    let xf: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..m {
        let row = unit_vec(rng, n);
        push_feasible_row(rng, &mut a, &mut b, &row, &xf);
    }
    finish(n, p, pd, q, a, b, Expect::Feasible)
}

/// Family 2: duplicated rows, scaled duplicates, parallel rows with different
/// offsets, slabs (opposite parallel rows) — all strictly feasible.
fn gen_duplicated_parallel(rng: &mut ChaCha8Rng) -> Instance {
    let n = random_n(rng);
    let (p, pd, q) = new_instance(rng, n);
    let xf: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let base = rng.random_range(1..=8);
    for _ in 0..base {
        let row = unit_vec(rng, n);
        push_feasible_row(rng, &mut a, &mut b, &row, &xf);
        let bi = *b.last().unwrap();
        match rng.random_range(0..4) {
            0 => {
                // exact duplicate(s)
                for _ in 0..rng.random_range(1..=3) {
                    a.extend_from_slice(&row);
                    b.push(bi);
                }
            }
            1 => {
                // positively scaled duplicate
                let c = log_uniform(rng, -2.0, 2.0);
                a.extend(row.iter().map(|v| v * c));
                b.push(bi * c);
            }
            2 => {
                // parallel, different offset (still satisfied by xf with margin)
                let c = log_uniform(rng, -2.0, 2.0);
                a.extend(row.iter().map(|v| v * c));
                b.push((dot(&row, &xf) - rng.random_range(1e-3..1.0)) * c);
            }
            _ => {
                // slab: -row·x ≥ -(row·xf + margin)
                a.extend(row.iter().map(|v| -v));
                b.push(-(dot(&row, &xf) + rng.random_range(1e-3..1.0)));
            }
        }
    }
    finish(n, p, pd, q, a, b, Expect::Feasible)
}

/// Family 3: redundant rows (nonnegative combinations of other rows, with
/// right-hand side equal to or below the combination — possibly passing
/// exactly through vertices).
fn gen_redundant(rng: &mut ChaCha8Rng) -> Instance {
    let n = random_n(rng);
    let (p, pd, q) = new_instance(rng, n);
    let xf: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let base = rng.random_range(1..=10);
    for _ in 0..base {
        let row = unit_vec(rng, n);
        push_feasible_row(rng, &mut a, &mut b, &row, &xf);
    }
    for _ in 0..rng.random_range(1..=8) {
        let mut row = vec![0.0; n];
        let mut rhs = 0.0;
        for _ in 0..rng.random_range(2..=3) {
            let k = rng.random_range(0..base);
            let w = rng.random_range(0.1..2.0);
            for c in 0..n {
                row[c] += w * a[k * n + c];
            }
            rhs += w * b[k];
        }
        if norm(&row) < 1e-3 {
            continue;
        }
        if rng.random_bool(0.5) {
            rhs -= rng.random_range(0.0..1.0);
        }
        a.extend_from_slice(&row);
        b.push(rhs);
    }
    finish(n, p, pd, q, a, b, Expect::Feasible)
}

/// Family 4: k > n rows passing exactly through a constructed optimum x* with
/// strictly positive multipliers, normals inside a cone (so the feasible set
/// has an interior), plus inactive rows.
fn gen_many_active(rng: &mut ChaCha8Rng) -> Instance {
    let n = random_n(rng).min(10);
    let (p, pd, _) = new_instance(rng, n);
    let xs: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
    let v = unit_vec(rng, n);
    let k = rng.random_range(n + 1..=2 * n + 3);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let mut grad = vec![0.0; n]; // Σ λ_i a_i
    for _ in 0..k {
        // normal with a·v ≥ 0.4
        let row = loop {
            let w = unit_vec(rng, n);
            let row: Vec<f64> = w.iter().zip(&v).map(|(wi, vi)| wi + 1.2 * vi).collect();
            let nr = norm(&row);
            let row: Vec<f64> = row.iter().map(|x| x / nr).collect();
            if dot(&row, &v) >= 0.4 {
                break row;
            }
        };
        let lam = rng.random_range(0.1..2.0);
        for c in 0..n {
            grad[c] += lam * row[c];
        }
        b.push(dot(&row, &xs));
        a.extend_from_slice(&row);
    }
    // inactive rows, satisfied at x* with margin
    for _ in 0..rng.random_range(0..=6) {
        let row = unit_vec(rng, n);
        push_feasible_row(rng, &mut a, &mut b, &row, &xs);
    }
    // q = Σ λ_i a_i − P x*
    let q: Vec<f64> = (0..n)
        .map(|i| grad[i] - (0..n).map(|j| p[i * n + j] * xs[j]).sum::<f64>())
        .collect();
    // shuffle rows
    let m = b.len();
    let mut perm: Vec<usize> = (0..m).collect();
    for i in (1..m).rev() {
        perm.swap(i, rng.random_range(0..=i));
    }
    let a2: Vec<f64> = perm
        .iter()
        .flat_map(|&i| a[i * n..(i + 1) * n].to_vec())
        .collect();
    let b2: Vec<f64> = perm.iter().map(|&i| b[i]).collect();
    finish(n, p, pd, q, a2, b2, Expect::Feasible)
}

/// Family 5: infeasible instances with an infeasibility margin: a Farkas
/// combination of k rows with y ≥ 0, Aᵀy = 0, bᵀy ≥ 0.05·Σ yᵢ‖aᵢ‖ (so
/// relaxing every normalised row by 0.05 keeps it infeasible), embedded in
/// random other rows. Includes the plain pair a·x ≥ 1, −a·x ≥ 0.
fn gen_infeasible(rng: &mut ChaCha8Rng) -> Instance {
    let n = random_n(rng);
    let (p, pd, q) = new_instance(rng, n);
    let xf: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..rng.random_range(0..=10) {
        let row = unit_vec(rng, n);
        push_feasible_row(rng, &mut a, &mut b, &row, &xf);
    }
    let kind = rng.random_range(0..3);
    let k = if kind == 0 {
        2
    } else {
        rng.random_range(2..=n + 2)
    };
    // rows r_1..r_{k-1} random, r_k = -(Σ y_i r_i)/y_k.
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    let mut sum = vec![0.0; n];
    for _ in 0..k - 1 {
        let row = unit_vec(rng, n);
        let y = rng.random_range(0.2..2.0);
        for c in 0..n {
            sum[c] += y * row[c];
        }
        rows.push(row);
        ys.push(y);
    }
    let yk = rng.random_range(0.2..2.0);
    let last: Vec<f64> = sum.iter().map(|s| -s / yk).collect();
    if norm(&last) < 1e-2 {
        // degenerate combination; fall back to a pair
        return gen_infeasible_pair(rng, n, p, pd, q, a, b);
    }
    rows.push(last);
    ys.push(yk);
    // b_i = r_i·x0 + t_i, with Σ y_i t_i = margin·Σ y_i‖r_i‖ (x0 arbitrary).
    let x0: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
    let weight: f64 = rows.iter().zip(&ys).map(|(r, y)| y * norm(r)).sum();
    let margin = rng.random_range(0.05..1.0) * weight;
    let raw: Vec<f64> = (0..k).map(|_| rng.random_range(-1.0..1.0)).collect();
    let raw_sum: f64 = raw.iter().zip(&ys).map(|(t, y)| t * y).sum();
    // shift so that Σ y_i t_i = margin
    let ysum: f64 = ys.iter().sum();
    let shift = (margin - raw_sum) / ysum;
    for i in 0..k {
        a.extend_from_slice(&rows[i]);
        b.push(dot(&rows[i], &x0) + raw[i] + shift);
    }
    finish(n, p, pd, q, a, b, Expect::Infeasible)
}

fn gen_infeasible_pair(
    rng: &mut ChaCha8Rng,
    n: usize,
    p: Vec<f64>,
    pd: Option<Vec<f64>>,
    q: Vec<f64>,
    mut a: Vec<f64>,
    mut b: Vec<f64>,
) -> Instance {
    let row = unit_vec(rng, n);
    let off = rng.random_range(-2.0..2.0);
    a.extend_from_slice(&row);
    b.push(off + rng.random_range(0.05..1.0));
    a.extend(row.iter().map(|v| -v));
    b.push(-off);
    finish(n, p, pd, q, a, b, Expect::Infeasible)
}

/// Robot-like hot-path instance: n = 4, P = 2I, box rows on x₁, x₂, a few
/// dense CBF rows in (x₁, x₂), two rows coupling x₁–x₃ and x₂–x₄.
/// `infeasible_prob`: probability of a CBF row that conflicts with the box.
fn gen_robot(rng: &mut ChaCha8Rng, infeasible_prob: f64) -> Instance {
    let n = 4;
    let d = vec![2.0; 4];
    let p = diag_dense(&d);
    let umax = rng.random_range(0.5..2.0);
    let unom = [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
    let q = vec![
        -2.0 * unom[0],
        -2.0 * unom[1],
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    ];
    let (mut a, mut b) = (Vec::new(), Vec::new());
    // box on x1, x2
    for c in 0..2 {
        let mut r = [0.0; 4];
        r[c] = 1.0;
        a.extend_from_slice(&r);
        b.push(-umax);
        r[c] = -1.0;
        a.extend_from_slice(&r);
        b.push(-umax);
    }
    // CBF rows: satisfied with margin by a point inside the box
    let xf = [
        rng.random_range(-0.8..0.8) * umax,
        rng.random_range(-0.8..0.8) * umax,
    ];
    let k = rng.random_range(2..=6);
    for _ in 0..k {
        let th: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let scale = log_uniform(rng, -1.0, 1.0);
        let (g0, g1) = (scale * th.cos(), scale * th.sin());
        a.extend_from_slice(&[g0, g1, 0.0, 0.0]);
        b.push(g0 * xf[0] + g1 * xf[1] - scale * rng.random_range(1e-3..1.0));
    }
    // coupling rows x1 + α x3 ≥ c, x2 + α x4 ≥ c
    for c in 0..2 {
        let mut r = [0.0; 4];
        r[c] = rng.random_range(0.2..1.0);
        r[c + 2] = rng.random_range(0.2..2.0);
        a.extend_from_slice(&r);
        b.push(rng.random_range(-1.0..1.0));
    }
    let mut expect = Expect::Feasible;
    if rng.random_bool(infeasible_prob) {
        // g·u ≥ |g|₁ umax + margin is impossible inside the box
        let th: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let (g0, g1) = (th.cos(), th.sin());
        a.extend_from_slice(&[g0, g1, 0.0, 0.0]);
        b.push((g0.abs() + g1.abs()) * umax + rng.random_range(0.05..1.0));
        expect = Expect::Infeasible;
    }
    finish(n, p.clone(), Some(d), q, a, b, expect)
}

// ---------------------------------------------------------------------------
// Reference solver and checks
// ---------------------------------------------------------------------------

/// Clarabel's answer, reduced to what the comparison needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RefVerdict {
    /// `Solved`, with a point that satisfies every row: x is compared.
    Feasible,
    /// `AlmostSolved` (reduced accuracy): only the verdict is compared.
    FeasibleLowAccuracy,
    /// `PrimalInfeasible` or `AlmostPrimalInfeasible`.
    Infeasible,
    /// Clarabel did not reach a trustworthy conclusion.
    Inconclusive,
}

fn classify(inst: &Instance, status: SolverStatus, x: &[f64]) -> RefVerdict {
    match status {
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            RefVerdict::Infeasible
        }
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            // Clarabel 0.11 occasionally reports AlmostSolved for a clearly
            // infeasible problem; only accept a point that (nearly) satisfies
            // every row.
            let ok = (0..inst.m).all(|i| {
                let nr = norm(inst.row(i));
                dot(inst.row(i), x) - inst.b[i] >= -1e-6 * nr.max(inst.b[i].abs()).max(1e-300)
            });
            match (ok, status) {
                (false, _) => RefVerdict::Inconclusive,
                (true, SolverStatus::Solved) => RefVerdict::Feasible,
                (true, _) => RefVerdict::FeasibleLowAccuracy,
            }
        }
        _ => RefVerdict::Inconclusive,
    }
}

/// Reference solve: a ladder of Clarabel runs, stopping at the first
/// full-accuracy verdict (`Solved` or `PrimalInfeasible`):
/// 1. the row- and objective-normalised equivalent of the instance (same
///    feasible set, same minimiser) at gap/feasibility tolerance 1e-14;
/// 2. the same at 1e-12;
/// 3. the instance exactly as given at 1e-12.
///
/// Why: with the default 1e-8 tolerances Clarabel's x is off by up to
/// ~1e-6 (error ≈ gap / smallest active multiplier), and on rows scaled by
/// 1e±6 it reports `Solved` with x off by ~1e-6 even at 1e-12. If no run is
/// at full accuracy, the first reduced-accuracy verdict is returned.
/// Returns (verdict, x, status, number of runs − 1).
fn clarabel_solve(inst: &Instance) -> (RefVerdict, Vec<f64>, SolverStatus, usize) {
    let mut c = inst.clone();
    normalize_instance(&mut c);
    let mut fallback: Option<(RefVerdict, Vec<f64>, SolverStatus)> = None;
    let ladder = [(&c, 1e-14), (&c, 1e-12), (inst, 1e-12)];
    for (k, (problem, tol)) in ladder.into_iter().enumerate() {
        let (st, x) = clarabel_solve_raw(problem, tol);
        let v = classify(inst, st, &x);
        let full = matches!(st, SolverStatus::Solved | SolverStatus::PrimalInfeasible);
        if v != RefVerdict::Inconclusive && full {
            return (v, x, st, k);
        }
        let better = match &fallback {
            None => true,
            Some((fv, _, _)) => *fv == RefVerdict::Inconclusive && v != RefVerdict::Inconclusive,
        };
        if better {
            fallback = Some((v, x, st));
        }
    }
    let (v, x, st) = fallback.unwrap();
    (v, x, st, ladder.len() - 1)
}

/// Scales every row to unit norm and the objective so that max |Pᵢⱼ| = 1
/// (an equivalent problem: same verdict, same optimum).
fn normalize_instance(inst: &mut Instance) {
    let n = inst.n;
    for i in 0..inst.m {
        let nr = norm(inst.row(i));
        if nr > 0.0 {
            inst.a[i * n..(i + 1) * n].iter_mut().for_each(|v| *v /= nr);
            inst.b[i] /= nr;
        }
    }
    let c = inf_norm(&inst.p);
    inst.p.iter_mut().for_each(|v| *v /= c);
    inst.q.iter_mut().for_each(|v| *v /= c);
}

fn clarabel_solve_raw(inst: &Instance, tol: f64) -> (SolverStatus, Vec<f64>) {
    let (n, m) = (inst.n, inst.m);
    // P: upper triangle, CSC.
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        for i in 0..=j {
            let v = inst.p[i * n + j];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    let pc = CscMatrix::new(n, n, colptr, rowval, nzval);
    // -A x + s = -b, s ≥ 0.
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        for i in 0..m {
            let v = inst.a[i * n + j];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(-v);
            }
        }
        colptr.push(rowval.len());
    }
    let ac = CscMatrix::new(m, n, colptr, rowval, nzval);
    let bc: Vec<f64> = inst.b.iter().map(|v| -v).collect();
    let settings = DefaultSettings {
        verbose: false,
        // Tight tolerances and strong iterative refinement: the default
        // 1e-8 gap tolerance leaves x errors around 1e-6.
        tol_gap_abs: tol,
        tol_gap_rel: tol,
        tol_feas: tol,
        tol_ktratio: 1e-10,
        max_iter: 400,
        iterative_refinement_reltol: 1e-16,
        iterative_refinement_abstol: 1e-16,
        iterative_refinement_max_iter: 30,
        ..DefaultSettings::default()
    };
    let cones = [NonnegativeConeT(m)];
    let mut solver = DefaultSolver::new(&pc, &inst.q, &ac, &bc, &cones, settings).unwrap();
    solver.solve();
    (solver.solution.status, solver.solution.x.clone())
}

/// Independent KKT check of a `Solved` answer; returns a description of the
/// first violation.
fn check_kkt(inst: &Instance, s: &QpSolver) -> Result<(), String> {
    let n = inst.n;
    let x = s.x();
    let lam = s.multipliers();
    let tol = QpSettings::default().feasibility_tol;
    let xs = inf_norm(x).max(1.0);
    // primal feasibility (normalised rows, 10× the solver tolerance)
    for i in 0..inst.m {
        let r = inst.row(i);
        let nr = norm(r);
        let slack = dot(r, x) - inst.b[i];
        if nr == 0.0 {
            if inst.b[i] > tol {
                return Err(format!("zero row {i} with b > tol accepted"));
            }
            continue;
        }
        if slack < -10.0 * tol * nr.max(inst.b[i].abs()) {
            return Err(format!("row {i} violated: slack {slack:e}, norm {nr:e}"));
        }
        if lam[i] < 0.0 {
            return Err(format!("negative multiplier {i}: {}", lam[i]));
        }
        // complementarity on normalised rows
        if lam[i] > 0.0 && (slack / nr).abs() > 1e-9 * xs.max((inst.b[i] / nr).abs()) {
            return Err(format!(
                "complementarity row {i}: λ={:e} ŝ={:e}",
                lam[i],
                slack / nr
            ));
        }
    }
    // stationarity P x + q − Aᵀλ = 0
    let mut scale = inf_norm(&inst.q).max(1e-300);
    let mut g = inst.q.clone();
    for r in 0..n {
        for c in 0..n {
            g[r] += inst.p[r * n + c] * x[c];
            scale = scale.max((inst.p[r * n + c] * x[c]).abs());
        }
    }
    for i in 0..inst.m {
        for c in 0..n {
            g[c] -= inst.a[i * n + c] * lam[i];
            scale = scale.max((inst.a[i * n + c] * lam[i]).abs());
        }
    }
    if inf_norm(&g) > 1e-9 * scale * (n as f64) {
        return Err(format!(
            "stationarity residual {:e} (scale {scale:e})",
            inf_norm(&g)
        ));
    }
    // the objective is reported consistently
    let mut obj = dot(&inst.q, x);
    for r in 0..n {
        for c in 0..n {
            obj += 0.5 * x[r] * inst.p[r * n + c] * x[c];
        }
    }
    if (obj - s.objective()).abs() > 1e-9 * obj.abs().max(scale * xs) {
        return Err(format!("objective {} vs recomputed {obj}", s.objective()));
    }
    Ok(())
}

/// Farkas certificate check of an `Infeasible` answer.
fn check_certificate(inst: &Instance, s: &QpSolver) -> Result<(), String> {
    let Some(y) = s.infeasibility_certificate() else {
        return Err("no certificate".into());
    };
    let n = inst.n;
    if y.iter().any(|&v| v < 0.0 || !v.is_finite()) {
        return Err("certificate has negative/non-finite entries".into());
    }
    let mut aty = vec![0.0; n];
    let mut weight = 0.0;
    for i in 0..inst.m {
        for c in 0..n {
            aty[c] += inst.a[i * n + c] * y[i];
        }
        weight += y[i] * norm(inst.row(i)).max(if norm(inst.row(i)) == 0.0 { 1.0 } else { 0.0 });
    }
    let bty = dot(&inst.b, y);
    if norm(&aty) > 1e-9 * weight {
        return Err(format!("‖Aᵀy‖ = {:e} (weight {weight:e})", norm(&aty)));
    }
    if bty <= 0.0 {
        return Err(format!("bᵀy = {bty:e} ≤ 0"));
    }
    Ok(())
}

#[derive(Default, Debug)]
struct Stats {
    solved: usize,
    infeasible: usize,
    /// Instances where Clarabel needed more than one run of the ladder.
    reference_retried: usize,
    /// Instances where Clarabel reached only reduced accuracy (`Almost*`):
    /// verdict compared, x not.
    reference_low_accuracy: usize,
    /// Instances where both Clarabel solves were inconclusive (only our own
    /// KKT / certificate checks and the construction apply).
    reference_inconclusive: usize,
    max_rel_err: f64,
    max_iters: usize,
    /// Warm starts run (three hints per instance) and accepted from the hint.
    warm_runs: usize,
    warm_accepted: usize,
    /// Solved instances with a non-empty optimal active set (an empty hint
    /// is a cold start), and how many of those were accepted from it.
    warm_own_nonempty: usize,
    warm_own_accepted: usize,
    /// Largest warm−cold difference in x, relative to max(1, ‖x‖∞).
    warm_max_dx: f64,
}

/// Relative x tolerance between a warm and a cold answer (each satisfies
/// the rows to the solver tolerance 1e-9, so their optima may differ by a
/// few times that).
const WARM_X_TOL: f64 = 1e-8;

/// Solves `inst` warm-started from `hint` and checks it against the cold
/// answer in `cold`: same verdict; `Solved` ⇒ the independent KKT check,
/// x and objective equal to the cold ones within [`WARM_X_TOL`], active set
/// sorted and carrying every positive multiplier, no GI step when the hint
/// was accepted; `Infeasible` ⇒ a valid Farkas certificate and no warm
/// acceptance. Returns (accepted from the hint, relative x difference).
fn check_warm(
    inst: &Instance,
    cold_status: QpStatus,
    cold: &QpSolver,
    warm: &mut QpSolver,
    hint: &[usize],
) -> Result<(bool, f64), String> {
    let st = warm
        .solve_with_hint(&inst.problem(), hint)
        .map_err(|e| format!("warm error {e} (hint {hint:?})"))?;
    if st != cold_status {
        return Err(format!(
            "warm verdict {st:?} vs cold {cold_status:?} (hint {hint:?})"
        ));
    }
    let accepted = warm.warm_started();
    if st == QpStatus::Infeasible {
        if accepted {
            return Err("Infeasible answered from a hint".into());
        }
        check_certificate(inst, warm).map_err(|e| format!("warm certificate: {e}"))?;
        return Ok((false, 0.0));
    }
    check_kkt(inst, warm)
        .map_err(|e| format!("warm KKT (hint {hint:?}, accepted {accepted}): {e}"))?;
    let xs = inf_norm(cold.x()).max(1.0);
    let dx = warm
        .x()
        .iter()
        .zip(cold.x())
        .fold(0.0f64, |acc, (a, b)| acc.max((a - b).abs()))
        / xs;
    if dx > WARM_X_TOL {
        return Err(format!(
            "warm x {:?} vs cold {:?}: {dx:e} (hint {hint:?}, accepted {accepted})",
            warm.x(),
            cold.x()
        ));
    }
    let (fw, fc) = (warm.objective(), cold.objective());
    if (fw - fc).abs() > 1e-8 * fc.abs().max(1.0) {
        return Err(format!("warm objective {fw} vs cold {fc} (hint {hint:?})"));
    }
    let act = warm.active_set();
    if act.windows(2).any(|w| w[0] >= w[1]) || act.len() > inst.n {
        return Err(format!("warm active set {act:?} not sorted/independent"));
    }
    for (i, &l) in warm.multipliers().iter().enumerate() {
        if l != 0.0 && !act.contains(&i) {
            return Err(format!("multiplier {i} = {l:e} outside active set {act:?}"));
        }
    }
    if accepted && warm.iterations() != 0 {
        return Err("accepted hint but GI steps counted".into());
    }
    Ok((accepted, dx))
}

/// The three hints of the warm-start checks for one instance: (a) the cold
/// answer's own active set, (b) a random wrong hint (random rows, sometimes
/// a repeated or out-of-range index, sometimes more than n of them), (c) the
/// active set of a neighbour instance (every entry of `a` and `b` perturbed
/// by up to 1e-3 relative).
fn warm_hints(inst: &Instance, cold: &QpSolver, rng: &mut ChaCha8Rng) -> [Vec<usize>; 3] {
    let own = cold.active_set().to_vec();
    let len = rng.random_range(0..=inst.n + 1);
    let mut wrong: Vec<usize> = (0..len)
        .map(|_| rng.random_range(0..inst.m.max(1)))
        .collect();
    if rng.random_bool(0.05) {
        wrong.push(inst.m + rng.random_range(0..3));
    }
    let mut nb = inst.clone();
    for v in nb.a.iter_mut().chain(nb.b.iter_mut()) {
        *v *= 1.0 + 1e-3 * rng.random_range(-1.0..1.0);
    }
    let mut s = QpSolver::new(inst.n, inst.m.max(1));
    let neighbour = match s.solve(&nb.problem()) {
        Ok(QpStatus::Solved) => s.active_set().to_vec(),
        _ => Vec::new(),
    };
    [own, wrong, neighbour]
}

/// Runs `count` instances of a family against Clarabel.
///
/// Every instance is constructed to be clearly feasible or clearly
/// infeasible (margin ≥ 1e-3 in normalised units), so the expected verdict is
/// known. Checked for each instance: our verdict equals the construction;
/// `Solved` passes the independent KKT check, `Infeasible` has a valid Farkas
/// certificate; Clarabel's verdict equals ours and its x agrees to 1e-7
/// relative to max(1, ‖x‖∞). Clarabel failing to conclude at all (rare, see
/// `classify`) is counted and bounded, not silently skipped.
fn run_family(
    name: &str,
    seed: u64,
    count: usize,
    mut generator: impl FnMut(&mut ChaCha8Rng) -> Instance,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Hints draw from their own stream, so the instances are unchanged.
    let mut hint_rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5741_524d);
    let mut solver = QpSolver::new(16, 64);
    let mut warm = QpSolver::new(16, 64);
    let mut stats = Stats::default();
    for it in 0..count {
        let mut inst = generator(&mut rng);
        random_rescale(&mut rng, &mut inst);
        assert!(inst.m <= 64, "{name}: generator made {} rows", inst.m);
        let status = solver
            .solve(&inst.problem())
            .unwrap_or_else(|e| panic!("{name}#{it}: error {e}\n{inst:?}"));
        stats.max_iters = stats.max_iters.max(solver.iterations());
        let expected = match inst.expect {
            Expect::Feasible => QpStatus::Solved,
            Expect::Infeasible => QpStatus::Infeasible,
        };
        assert_eq!(status, expected, "{name}#{it}: verdict\n{inst:?}");
        match status {
            QpStatus::Solved => {
                if let Err(e) = check_kkt(&inst, &solver) {
                    panic!("{name}#{it}: KKT: {e}\n{inst:?}");
                }
                stats.solved += 1;
            }
            QpStatus::Infeasible => {
                if let Err(e) = check_certificate(&inst, &solver) {
                    panic!("{name}#{it}: certificate: {e}\n{inst:?}");
                }
                stats.infeasible += 1;
            }
        }
        for (h, hint) in warm_hints(&inst, &solver, &mut hint_rng).iter().enumerate() {
            let (accepted, dx) = check_warm(&inst, status, &solver, &mut warm, hint)
                .unwrap_or_else(|e| panic!("{name}#{it}: warm start {h}: {e}\n{inst:?}"));
            stats.warm_runs += 1;
            stats.warm_accepted += usize::from(accepted);
            if h == 0 && status == QpStatus::Solved && !hint.is_empty() {
                stats.warm_own_nonempty += 1;
                stats.warm_own_accepted += usize::from(accepted);
            }
            stats.warm_max_dx = stats.warm_max_dx.max(dx);
        }
        let (verdict, cx, cstatus, retried) = clarabel_solve(&inst);
        stats.reference_retried += usize::from(retried > 0);
        match verdict {
            RefVerdict::Inconclusive => stats.reference_inconclusive += 1,
            RefVerdict::FeasibleLowAccuracy => {
                stats.reference_low_accuracy += 1;
                assert_eq!(
                    status,
                    QpStatus::Solved,
                    "{name}#{it}: clarabel says feasible ({cstatus:?})\n{inst:?}"
                );
            }
            RefVerdict::Infeasible => assert_eq!(
                status,
                QpStatus::Infeasible,
                "{name}#{it}: clarabel says infeasible ({cstatus:?})\n{inst:?}"
            ),
            RefVerdict::Feasible => {
                assert_eq!(
                    status,
                    QpStatus::Solved,
                    "{name}#{it}: clarabel says feasible ({cstatus:?})\n{inst:?}"
                );
                let x = solver.x();
                let err = x
                    .iter()
                    .zip(&cx)
                    .fold(0.0f64, |acc, (a, b)| acc.max((a - b).abs()));
                let rel = err / inf_norm(x).max(1.0);
                stats.max_rel_err = stats.max_rel_err.max(rel);
                assert!(
                    rel <= 1e-7,
                    "{name}#{it}: x differs from clarabel ({cstatus:?}) by {rel:e}\nours {x:?}\nclarabel {cx:?}\n{inst:?}"
                );
            }
        }
    }
    eprintln!("{name}: {stats:?}");
    // The own optimal active set is accepted nearly always (it can fail only
    // for nearly dependent or ill-conditioned active sets).
    assert!(
        stats.warm_own_accepted * 1000 >= stats.warm_own_nonempty * 999,
        "{name}: own active set accepted for only {} of {} instances",
        stats.warm_own_accepted,
        stats.warm_own_nonempty
    );
    // Clarabel falling short of full accuracy must stay rare (≤ 0.05%).
    let short = stats.reference_inconclusive + stats.reference_low_accuracy;
    assert!(
        short * 2000 <= count,
        "{name}: Clarabel inconclusive/low-accuracy on {short} of {count} instances"
    );
}

/// 6 families × 17,000 = 102,000 Clarabel comparisons (each family is its own
/// test, so they run in parallel).
const PER_FAMILY: usize = 17_000;

#[test]
fn clarabel_random_feasible() {
    run_family("random_feasible", 1, PER_FAMILY, gen_random_feasible);
}

#[test]
fn clarabel_duplicated_parallel() {
    run_family(
        "duplicated_parallel",
        2,
        PER_FAMILY,
        gen_duplicated_parallel,
    );
}

#[test]
fn clarabel_redundant() {
    run_family("redundant", 3, PER_FAMILY, gen_redundant);
}

#[test]
fn clarabel_many_active() {
    run_family("many_active", 4, PER_FAMILY, gen_many_active);
}

#[test]
fn clarabel_infeasible() {
    run_family("infeasible", 5, PER_FAMILY, gen_infeasible);
}

#[test]
fn clarabel_robot_like() {
    run_family("robot_like", 6, PER_FAMILY, |rng| gen_robot(rng, 0.2));
}

// ---------------------------------------------------------------------------
// proptest properties (no reference solver)
// ---------------------------------------------------------------------------

/// Entry that is sometimes exactly zero (sparse rows, zero rows).
fn entry(range: f64) -> impl Strategy<Value = f64> {
    prop_oneof![4 => -range..range, 1 => Just(0.0)]
}

/// Random instance with `n ∈ ns`, `m ∈ ms`; dense or diagonal P.
fn arb_instance(
    ns: std::ops::RangeInclusive<usize>,
    ms: std::ops::RangeInclusive<usize>,
) -> impl Strategy<Value = Instance> {
    (ns, ms, any::<bool>())
        .prop_flat_map(|(n, m, diag)| {
            (
                Just((n, m, diag)),
                prop::collection::vec(-1.0..1.0f64, n * n),
                prop::collection::vec(0.05..2.0f64, n),
                prop::collection::vec(-3.0..3.0f64, n),
                prop::collection::vec(entry(2.0), m * n),
                prop::collection::vec(-2.0..2.0f64, m),
            )
        })
        .prop_map(|((n, m, diag), mm, dg, q, a, b)| {
            let (p, p_diag) = if diag {
                (diag_dense(&dg), Some(dg))
            } else {
                let mut p = vec![0.0; n * n];
                for i in 0..n {
                    for j in 0..n {
                        p[i * n + j] = (0..n).map(|k| mm[i * n + k] * mm[j * n + k]).sum::<f64>()
                            + if i == j { dg[i] } else { 0.0 };
                    }
                }
                (p, None)
            };
            let expect = Expect::Feasible; // unknown; not used by the properties
            Instance {
                n,
                m,
                p,
                p_diag,
                q,
                a,
                b,
                expect,
            }
        })
}

fn solve(inst: &Instance) -> (QpStatus, QpSolver) {
    let mut s = QpSolver::new(inst.n, inst.m);
    let st = s.solve(&inst.problem()).expect("valid problem");
    (st, s)
}

/// Exact 2-D feasibility test: is {x : âᵢ·x ≥ b̂ᵢ + shift ∀i, |xⱼ| ≤ bound}
/// non-empty? The set is a bounded polygon, so it is non-empty iff one of
/// the pairwise intersections of its boundary lines satisfies every row.
fn polygon_nonempty(inst: &Instance, shift: f64, bound: f64) -> bool {
    assert_eq!(inst.n, 2);
    let mut lines: Vec<([f64; 2], f64)> = Vec::new();
    for i in 0..inst.m {
        let r = inst.row(i);
        let nr = norm(r);
        assert!(nr > 0.0);
        lines.push(([r[0] / nr, r[1] / nr], inst.b[i] / nr + shift));
    }
    for (c, s) in [
        ([1.0, 0.0], -bound),
        ([-1.0, 0.0], -bound),
        ([0.0, 1.0], -bound),
        ([0.0, -1.0], -bound),
    ] {
        lines.push((c, s));
    }
    // A computed vertex carries rounding error; 1e-10·(1 + |x|) is far below
    // the 1e-7 shifts used by the property.
    let ok = |x: [f64; 2]| {
        let tol = 1e-10 * (1.0 + x[0].abs().max(x[1].abs()));
        lines
            .iter()
            .all(|(a, b)| a[0] * x[0] + a[1] * x[1] - b >= -tol)
    };
    for i in 0..lines.len() {
        for j in i + 1..lines.len() {
            let ((a1, b1), (a2, b2)) = (lines[i], lines[j]);
            let det = a1[0] * a2[1] - a1[1] * a2[0];
            if det.abs() < 1e-12 {
                continue;
            }
            let x = [
                (b1 * a2[1] - a1[1] * b2) / det,
                (a1[0] * b2 - b1 * a2[0]) / det,
            ];
            if ok(x) {
                return true;
            }
        }
    }
    false
}

fn unconstrained_objective(inst: &Instance) -> f64 {
    let mut s = QpSolver::new(inst.n, 0);
    let p = match &inst.p_diag {
        Some(d) => QpProblem::diagonal(d, &inst.q, &[], &[]),
        None => QpProblem::dense(&inst.p, &inst.q, &[], &[]),
    };
    assert_eq!(s.solve(&p), Ok(QpStatus::Solved));
    s.objective()
}

fn permuted(inst: &Instance, seed: u64) -> (Instance, Vec<usize>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = inst.m;
    let mut perm: Vec<usize> = (0..m).collect();
    for i in (1..m).rev() {
        perm.swap(i, rng.random_range(0..=i));
    }
    let mut out = inst.clone();
    for (k, &i) in perm.iter().enumerate() {
        out.a[k * inst.n..(k + 1) * inst.n].copy_from_slice(inst.row(i));
        out.b[k] = inst.b[i];
    }
    (out, perm)
}

fn assert_same_solution(s1: &QpSolver, s2: &QpSolver, map: impl Fn(usize) -> (usize, f64)) {
    let x1 = s1.x();
    let x2 = s2.x();
    let xs = inf_norm(x1).max(1.0);
    for (a, b) in x1.iter().zip(x2) {
        assert!((a - b).abs() <= 1e-9 * xs, "x {x1:?} vs {x2:?}");
    }
    assert!((s1.objective() - s2.objective()).abs() <= 1e-9 * s1.objective().abs().max(1.0));
    let l1 = s1.multipliers();
    let l2 = s2.multipliers();
    let ls = inf_norm(l1).max(1.0);
    for (k, &v2) in l2.iter().enumerate() {
        let (i, factor) = map(k);
        assert!(
            (l1[i] - v2 * factor).abs() <= 1e-7 * ls,
            "λ {l1:?} vs {l2:?}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    /// Solved ⇒ every row satisfied within tolerance, KKT holds, objective
    /// ≥ unconstrained optimum. Infeasible ⇒ valid Farkas certificate.
    #[test]
    fn prop_solution_or_certificate(inst in arb_instance(1..=6, 0..=14)) {
        let (st, s) = solve(&inst);
        match st {
            QpStatus::Solved => {
                prop_assert!(check_kkt(&inst, &s).is_ok(), "{:?}", check_kkt(&inst, &s));
                let f0 = unconstrained_objective(&inst);
                prop_assert!(s.objective() >= f0 - 1e-12 * f0.abs().max(1.0));
                prop_assert!(s.multipliers().iter().all(|&l| l >= 0.0));
                for &i in s.active_set() {
                    prop_assert!(i < inst.m);
                }
            }
            QpStatus::Infeasible => {
                prop_assert!(check_certificate(&inst, &s).is_ok(), "{:?}", check_certificate(&inst, &s));
                prop_assert_eq!(s.objective(), f64::INFINITY);
            }
        }
    }

    /// n = 2: the verdict agrees with an exact vertex-enumeration LP.
    /// Infeasible ⇒ no point satisfies every row with margin 1e-7;
    /// Solved ⇒ the rows relaxed by 1e-7 admit a point.
    #[test]
    fn prop_2d_verdict_matches_exact_lp(
        inst in arb_instance(2..=2, 1..=10).prop_filter("no zero rows", |i| {
            (0..i.m).all(|k| norm(i.row(k)) > 0.1)
        })
    ) {
        let (st, s) = solve(&inst);
        match st {
            QpStatus::Infeasible => prop_assert!(!polygon_nonempty(&inst, 1e-7, 1e4)),
            QpStatus::Solved => {
                // Nearly parallel rows can put the optimum far out: widen the box to contain it.
                let bound = (2.0 * inf_norm(s.x())).max(1e4);
                prop_assert!(polygon_nonempty(&inst, -1e-7, bound));
            }
        }
    }

    /// Permuting the rows permutes the multipliers and changes nothing else.
    #[test]
    fn prop_row_permutation_invariance(inst in arb_instance(1..=6, 0..=14), seed in any::<u64>()) {
        let (st1, s1) = solve(&inst);
        let (pinst, perm) = permuted(&inst, seed);
        let (st2, s2) = solve(&pinst);
        prop_assert_eq!(st1, st2);
        if st1 == QpStatus::Solved {
            assert_same_solution(&s1, &s2, |k| (perm[k], 1.0));
        }
    }

    /// A warm start from any hint — the cold answer's own active set, a
    /// random subset of the rows, or indices out of range — gives the cold
    /// verdict and optimum, with the same certificate checks.
    #[test]
    fn prop_warm_start_equals_cold(
        inst in arb_instance(1..=6, 0..=14),
        picks in prop::collection::vec(0..16usize, 0..=7),
    ) {
        let (st, s) = solve(&inst);
        let mut warm = QpSolver::new(inst.n, inst.m.max(1));
        let random: Vec<usize> = picks.clone();
        for hint in [s.active_set().to_vec(), random] {
            let r = check_warm(&inst, st, &s, &mut warm, &hint);
            prop_assert!(r.is_ok(), "{:?}", r);
        }
    }

    /// Scaling row i by cᵢ > 0 divides its multiplier by cᵢ and changes
    /// nothing else (the tolerance acts on normalised rows).
    #[test]
    fn prop_row_scaling_invariance(
        inst in arb_instance(1..=6, 0..=14),
        exps in prop::collection::vec(-6.0..6.0f64, 14),
    ) {
        let (st1, s1) = solve(&inst);
        let mut sc = inst.clone();
        let c: Vec<f64> = (0..inst.m).map(|i| 10f64.powf(exps[i])).collect();
        for i in 0..inst.m {
            sc.a[i * inst.n..(i + 1) * inst.n].iter_mut().for_each(|v| *v *= c[i]);
            sc.b[i] *= c[i];
        }
        let (st2, s2) = solve(&sc);
        prop_assert_eq!(st1, st2);
        if st1 == QpStatus::Solved {
            assert_same_solution(&s1, &s2, |k| (k, c[k]));
        }
    }
}

// ---------------------------------------------------------------------------
// Warm starts along a closed loop (the hot path they are for)
// ---------------------------------------------------------------------------

fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// The robot CBF–CLF QP at `s = (x, y, θ, v)` toward `dest`: variables
/// `(u1, u2, δ1, δ2)`, P = 2I, q = 0; rows: box |u1| ≤ 0.2, |u2| ≤ 0.5; the
/// HOCBF of a disk of radius 7 at (32, 25) (p1 = 2, p2 = 0.5); speed rows
/// 0 ≤ v ≤ 2; CLF rows −2e·u1 + δ1 ≥ 10e², −2ev·u2 + δ2 ≥ 10ev².
fn robot_step_qp(s: &[f64; 4], dest: [f64; 2]) -> Instance {
    let [x, y, th, v] = *s;
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let mut push = |row: [f64; 4], rhs: f64| {
        a.extend_from_slice(&row);
        b.push(rhs);
    };
    push([1.0, 0.0, 0.0, 0.0], -0.2);
    push([-1.0, 0.0, 0.0, 0.0], -0.2);
    push([0.0, 1.0, 0.0, 0.0], -0.5);
    push([0.0, -1.0, 0.0, 0.0], -0.5);
    let (dx, dy) = (x - 32.0, y - 25.0);
    let d = dx.hypot(dy);
    let (sn, cs) = th.sin_cos();
    let m = dx * cs + dy * sn;
    let db = v * m / d;
    let c = v * v / d - v * v * m * m / (d * d * d) + 2.0 * db + 0.5 * (db + 2.0 * (d - 7.0));
    push([v * (dy * cs - dx * sn) / d, m / d, 0.0, 0.0], -c);
    push([0.0, 1.0, 0.0, 0.0], -v);
    push([0.0, -1.0, 0.0, 0.0], -(2.0 - v));
    let e = wrap(th - (dest[1] - y).atan2(dest[0] - x));
    let ev = v - 2.0f64.min(2.0 * (dest[0] - x).hypot(dest[1] - y) / 10.0);
    push([-2.0 * e, 0.0, 1.0, 0.0], 10.0 * e * e);
    push([0.0, -2.0 * ev, 0.0, 1.0], 10.0 * ev * ev);
    let d2 = vec![2.0; 4];
    finish(
        4,
        diag_dense(&d2),
        Some(d2),
        vec![0.0; 4],
        a,
        b,
        Expect::Feasible,
    )
}

/// Eight closed-loop trajectories past the disk (dt = 0.1 s, up to 400
/// steps), each step warm-started from the previous step's active set (the
/// hint reset at the start of each trajectory). Every step: warm = cold
/// ([`check_warm`], with the KKT or Farkas check), and the cold answer
/// agrees with Clarabel (verdict; objective to 1e-9). The hint must be
/// accepted in most steps.
#[test]
fn warm_chain_on_closed_loop_sequence() {
    let mut cold = QpSolver::new(4, 16);
    let mut warm = QpSolver::new(4, 16);
    let (mut steps, mut accepted, mut infeasible) = (0usize, 0usize, 0usize);
    for k in 0..8 {
        let f = k as f64 / 8.0;
        let dest = [50.0 + 5.0 * f, 35.0 - 20.0 * f];
        let mut s = [
            2.0 + 6.0 * f,
            15.0 + 20.0 * ((k * 5) % 8) as f64 / 8.0,
            0.0,
            2.0 * f,
        ];
        s[2] = (dest[1] - s[1]).atan2(dest[0] - s[0]) + 0.6 * (f - 0.5);
        let mut hint: Vec<usize> = Vec::new();
        for it in 0..400 {
            if (dest[0] - s[0]).hypot(dest[1] - s[1]) < 0.5 {
                break;
            }
            let inst = robot_step_qp(&s, dest);
            let st = cold.solve(&inst.problem()).unwrap();
            let (ok, _) = check_warm(&inst, st, &cold, &mut warm, &hint)
                .unwrap_or_else(|e| panic!("trajectory {k} step {it}: {e}\n{inst:?}"));
            steps += 1;
            accepted += usize::from(ok);
            let (verdict, cx, cstatus, _) = clarabel_solve(&inst);
            let u = match st {
                QpStatus::Solved => {
                    assert!(
                        matches!(
                            verdict,
                            RefVerdict::Feasible | RefVerdict::FeasibleLowAccuracy
                        ),
                        "trajectory {k} step {it}: clarabel {cstatus:?}"
                    );
                    if verdict == RefVerdict::Feasible {
                        // Weakly active rows (e = 0 makes the heading row
                        // δ1 ≥ 0 with a zero multiplier) leave Clarabel's x
                        // off by ~1e-5 at a 1e-14 gap: compare objectives
                        // (P = 2I, q = 0); x itself is certified by the KKT
                        // check inside check_warm.
                        let fc: f64 = cx.iter().map(|v| v * v).sum();
                        let f = cold.objective();
                        assert!(
                            (f - fc).abs() <= 1e-9 * f.abs().max(1.0),
                            "trajectory {k} step {it}: objective {f} vs clarabel {fc}\n{inst:?}"
                        );
                    }
                    [warm.x()[0], warm.x()[1]]
                }
                QpStatus::Infeasible => {
                    infeasible += 1;
                    assert_eq!(verdict, RefVerdict::Infeasible, "trajectory {k} step {it}");
                    [0.0, (-s[3] / 0.1).max(-0.5)]
                }
            };
            hint.clear();
            hint.extend_from_slice(warm.active_set());
            s = feasible::systems::unicycle::unicycle_exact_step(&s, &u, 0.1);
        }
    }
    eprintln!(
        "closed loop: {steps} steps, {accepted} answered from the hint, {infeasible} infeasible"
    );
    assert!(
        steps > 1500 && accepted * 10 >= steps * 8,
        "{accepted} of {steps}"
    );
}

// ---------------------------------------------------------------------------
// Stress without a reference: harsh degeneracy (our own checks only)
// ---------------------------------------------------------------------------

/// Rows through one point x* whose normals positively span ℝⁿ (so the
/// feasible set is {x*} up to rounding), nearly-LP objectives (P tiny), and
/// rows duplicated many times. Checks: no error (in particular no iteration
/// limit), `Solved` with KKT, and x = x* for the single-point family.
#[test]
fn stress_degenerate_without_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let mut solver = QpSolver::new(16, 64);
    let mut max_iters = 0;
    for it in 0..30_000 {
        let n = rng.random_range(1..=6);
        let family = it % 3;
        let (mut p, mut pd, mut q) = new_instance(&mut rng, n);
        let xs: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        match family {
            0 => {
                // ±e_k through x* plus random rows through x*: feasible set {x*}.
                for k in 0..n {
                    for sgn in [1.0, -1.0] {
                        let mut r = vec![0.0; n];
                        r[k] = sgn;
                        b.push(dot(&r, &xs));
                        a.extend_from_slice(&r);
                    }
                }
                for _ in 0..rng.random_range(0..=20) {
                    let r = unit_vec(&mut rng, n);
                    b.push(dot(&r, &xs));
                    a.extend_from_slice(&r);
                }
            }
            1 => {
                // Nearly an LP: P scaled by 1e-6, many random rows around x*.
                p.iter_mut().for_each(|v| *v *= 1e-6);
                if let Some(d) = &mut pd {
                    d.iter_mut().for_each(|v| *v *= 1e-6);
                }
                for _ in 0..rng.random_range(2 * n..=40) {
                    let r = unit_vec(&mut rng, n);
                    let slack = if rng.random_bool(0.3) {
                        0.0
                    } else {
                        rng.random_range(0.0..1.0)
                    };
                    b.push(dot(&r, &xs) - slack);
                    a.extend_from_slice(&r);
                }
                // box keeps it bounded in every direction
                for k in 0..n {
                    for sgn in [1.0, -1.0] {
                        let mut r = vec![0.0; n];
                        r[k] = sgn;
                        b.push(sgn * xs[k] - 5.0);
                        a.extend_from_slice(&r);
                    }
                }
            }
            _ => {
                // A few rows through x*, each duplicated up to 8 times
                // (some scaled), objective pulling away from the feasible set.
                for _ in 0..rng.random_range(1..=n + 2) {
                    let r = unit_vec(&mut rng, n);
                    for _ in 0..rng.random_range(1..=8) {
                        let c = if rng.random_bool(0.5) {
                            1.0
                        } else {
                            log_uniform(&mut rng, -3.0, 3.0)
                        };
                        a.extend(r.iter().map(|v| v * c));
                        b.push(dot(&r, &xs) * c);
                    }
                }
                q = q.iter().map(|v| v * 10.0).collect();
            }
        }
        let inst = finish(n, p, pd, q, a, b, Expect::Feasible);
        let st = solver
            .solve(&inst.problem())
            .unwrap_or_else(|e| panic!("stress#{it} (family {family}): error {e}\n{inst:?}"));
        max_iters = max_iters.max(solver.iterations());
        assert_eq!(
            st,
            QpStatus::Solved,
            "stress#{it} (family {family})\n{inst:?}"
        );
        if let Err(e) = check_kkt(&inst, &solver) {
            panic!("stress#{it} (family {family}): KKT: {e}\n{inst:?}");
        }
        if family == 0 {
            let err = solver
                .x()
                .iter()
                .zip(&xs)
                .fold(0.0f64, |acc, (a, b)| acc.max((a - b).abs()));
            assert!(
                err < 1e-8,
                "stress#{it}: x far from the single feasible point ({err:e})"
            );
        }
    }
    eprintln!("stress: max iterations {max_iters}");
}

// ---------------------------------------------------------------------------
// No allocation per solve
// ---------------------------------------------------------------------------

/// Global allocator that counts allocations made by the current thread while
/// `ARMED` is set (other test threads are unaffected).
struct CountingAlloc;

thread_local! {
    static ARMED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static COUNT: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl std::alloc::GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        // SAFETY: same contract as the caller's.
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

#[test]
fn solve_does_not_allocate() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let insts: Vec<Instance> = (0..2000)
        .map(|k| match k % 4 {
            0 => gen_robot(&mut rng, 0.3),
            1 => gen_random_feasible(&mut rng),
            2 => gen_infeasible(&mut rng),
            _ => gen_many_active(&mut rng),
        })
        .collect();
    let mut solver = QpSolver::new(16, 64);
    let mut verdicts = [0usize; 2];
    let mut hint = Vec::with_capacity(32);
    let mut warm = 0usize;
    ARMED.with(|a| a.set(true));
    for inst in &insts {
        let st = solver.solve(&inst.problem()).unwrap();
        verdicts[usize::from(st == QpStatus::Infeasible)] += 1;
        // Warm starts (accepted and rejected) must not allocate either.
        hint.clear();
        hint.extend_from_slice(solver.active_set());
        solver.solve_with_hint(&inst.problem(), &hint).unwrap();
        warm += usize::from(solver.warm_started());
        hint.push(0);
        solver.solve_with_hint(&inst.problem(), &hint).unwrap();
    }
    // Errors must not allocate either.
    let bad = [f64::NAN];
    let _ = solver.solve(&QpProblem::diagonal(&[1.0], &[0.0], &[1.0], &bad));
    ARMED.with(|a| a.set(false));
    let count = COUNT.with(|c| c.get());
    assert_eq!(count, 0, "solve allocated {count} times");
    assert!(verdicts[0] > 0 && verdicts[1] > 0 && warm > 0);
}

/// The first QP of each state's label run, through the registry
/// (`SystemScenario::first_qps`), on every built-in system and two
/// expression systems: our verdict and optimal control against Clarabel's.
#[test]
fn first_qps_of_every_system_match_clarabel() {
    use feasible::api::{FirstQp, SystemScenario, from_toml, load};
    use feasible::learn::problem::Region;
    let expr = |path: &str| from_toml(&std::fs::read_to_string(path).unwrap(), path).unwrap();
    let scenarios: Vec<Box<dyn SystemScenario>> = vec![
        load("robot-regular").unwrap(),
        load("robot-irregular").unwrap(),
        load("overtaking").unwrap(),
        load("acc").unwrap(),
        expr("scenarios/acc_expr.toml"),
        expr("scenarios/double_integrator.toml"),
    ];
    for sc in &scenarios {
        let values = sc.sample(300, Region::Band, 21).unwrap();
        let mut qps: Vec<FirstQp> = Vec::new();
        let count = sc.first_qps(&values, Some(&mut qps)).unwrap();
        assert_eq!(count, 300, "{}", sc.name());
        assert_eq!(sc.first_qps(&values, None).unwrap(), 300);
        let (mut compared, mut infeasible) = (0, 0);
        for (k, q) in qps.iter().enumerate() {
            let p = &q.problem;
            let (n, m) = (p.diagonal.len(), p.b.len());
            let inst = Instance {
                n,
                m,
                p: diag_dense(&p.diagonal),
                p_diag: Some(p.diagonal.clone()),
                q: p.linear.clone(),
                a: p.a.clone(),
                b: p.b.clone(),
                expect: if q.u.is_some() {
                    Expect::Feasible
                } else {
                    Expect::Infeasible
                },
            };
            let (verdict, x, _, _) = clarabel_solve(&inst);
            let what = format!("{} state {k}", sc.name());
            match (&q.u, verdict) {
                (Some(u), RefVerdict::Feasible) => {
                    for (j, uj) in u.iter().enumerate() {
                        assert!(
                            (uj - x[j]).abs() <= 1e-6 * (1.0 + uj.abs()),
                            "{what}: u[{j}] = {uj}, Clarabel {}",
                            x[j]
                        );
                    }
                    compared += 1;
                }
                (None, RefVerdict::Infeasible) => infeasible += 1,
                (_, RefVerdict::Inconclusive | RefVerdict::FeasibleLowAccuracy) => {}
                (u, v) => panic!("{what}: ours {u:?}, Clarabel {v:?}"),
            }
        }
        // Measured: 221-269 optima compared and 31-79 infeasible verdicts per system.
        assert!(
            compared + infeasible >= 280 && compared >= 150 && infeasible >= 20,
            "{}: {compared} + {infeasible}",
            sc.name()
        );
    }
}
