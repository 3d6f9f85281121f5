//! The `feasible bench` measurements: our QP solver against Clarabel on the
//! same robot CBF-QPs, label throughput, SVM fit times, end-to-end training
//! and peak memory. Inputs are captured from the shipped scenarios, so both
//! solvers see identical problems in one run.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use serde::Serialize;

use crate::api::{AppError, AssembledQp, FirstQp, Measurement, SystemScenario, Timing};
use crate::core::controller::SolvePath;
use crate::learn::problem::Region;
use crate::systems::SYSTEMS;

/// Everything `feasible bench` reports.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// Robot QPs in the captured set.
    pub qp_count: usize,
    /// Our solver, rows built and solved, per robot QP: median ns.
    pub qp_solve_ns_median: f64,
    /// Our solver timing.
    pub qp_solve: Timing,
    /// The active-set solver alone on the prebuilt matrices (no row
    /// building, no closed forms).
    pub qp_solve_only: Timing,
    /// Clarabel on the same QPs (matrices prebuilt, solver set up and solved each time).
    pub clarabel: Timing,
    /// Clarabel's median over ours (rows built and solved).
    pub clarabel_ratio: f64,
    /// How the captured QPs were answered: the separable closed form, the
    /// one-row closed form, the solver warm, the solver cold.
    pub qp_paths: [usize; 4],
    /// QPs where the two verdicts differ.
    pub verdict_mismatches: usize,
    /// Largest optimum difference on QPs both solved.
    pub max_optimum_difference: f64,
    /// Labels per second at horizon 1: one thread, all threads.
    pub labels_per_s_h1: [f64; 2],
    /// Labels per second at horizon 60: one thread, all threads.
    pub labels_per_s_h60: [f64; 2],
    /// Threads used for "all".
    pub threads: usize,
    /// SVM fit seconds at (samples, seconds).
    pub svm_fit_s: Vec<(usize, f64)>,
    /// Wall seconds of `train robot-regular`.
    pub train_regular_s: f64,
    /// Wall seconds of `train robot-irregular` (None when skipped).
    pub train_irregular_s: Option<f64>,
    /// Wall seconds of `train overtaking`.
    pub train_overtaking_s: f64,
    /// An expression-defined system against the hand-written one.
    pub expressions: ExprBench,
    /// The systems' own measurements ([`crate::scenario::SystemEntry::bench`]).
    pub systems: Vec<Measurement>,
    /// Peak resident memory in MB (VmHWM).
    pub peak_memory_mb: Option<f64>,
}

/// Peak resident set size of this process in MB, from `/proc/self/status`.
pub fn peak_memory_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Clarabel on `qp` (minimise `½ uᵀ diag u + linearᵀ u`, `a u >= b`): its
/// optimum, `None` when it does not report one.
fn clarabel_solve(qp: &AssembledQp) -> Option<Vec<f64>> {
    let n = qp.diagonal.len();
    let m = qp.b.len();
    let p = CscMatrix::new(
        n,
        n,
        (0..=n).collect(),
        (0..n).collect(),
        qp.diagonal.clone(),
    );
    let rows: Vec<Vec<f64>> = (0..m)
        .map(|i| qp.a[i * n..(i + 1) * n].iter().map(|v| -v).collect())
        .collect();
    let a_csc = CscMatrix::from(&rows);
    let rhs: Vec<f64> = qp.b.iter().map(|v| -v).collect();
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(
        &p,
        &qp.linear,
        &a_csc,
        &rhs,
        &[NonnegativeConeT(m)],
        settings,
    )
    .ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Some(solver.solution.x.clone()),
        _ => None,
    }
}

/// Seconds of the fastest of five runs of `work` (the first also pays for
/// page faults and a cold cache; a shared machine slows single runs).
fn best_of_five(mut work: impl FnMut() -> Result<(), AppError>) -> Result<f64, AppError> {
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Instant::now();
        work()?;
        best = best.min(t0.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// Labels per second of `scenario` on `values` at `horizon` (`None`: the
/// scenario's) with `threads` threads, best of five.
fn label_rate(
    scenario: &dyn SystemScenario,
    values: &[f64],
    horizon: Option<usize>,
    threads: usize,
) -> Result<f64, AppError> {
    let pool = crate::api::thread_pool(Some(threads))?;
    let n = values.len() / scenario.sample_names()?.len();
    let best = best_of_five(|| {
        std::hint::black_box(pool.install(|| scenario.label(values, horizon, None))?);
        Ok(())
    })?;
    Ok(n as f64 / best)
}

/// Runs every measurement; `quick` shrinks the counts, `skip_irregular` skips its training.
pub fn run(
    quick: bool,
    skip_irregular: bool,
    progress: &dyn Fn(&str),
) -> Result<BenchReport, AppError> {
    let regular = crate::api::load("robot-regular")?;
    let irregular = crate::api::load("robot-irregular")?;

    progress("QP solve: ours vs Clarabel");
    let qp = qp_bench(quick, &*regular, &*irregular)?;
    progress("labelling throughput");
    let threads = rayon::current_num_threads();
    let (labels_per_s_h1, labels_per_s_h60) = label_rates(quick, &*regular, &*irregular, threads)?;
    progress("SVM fit");
    let svm_fit_s = svm_fit_times(quick, &*regular)?;
    let train_time = |scenario: &dyn SystemScenario| -> Result<f64, AppError> {
        progress(&format!("train {}", scenario.name()));
        let t0 = Instant::now();
        scenario.train(None, 1, None, &|_, _, _| {})?;
        Ok(t0.elapsed().as_secs_f64())
    };
    let train_regular_s = train_time(&*regular)?;
    let train_irregular_s = if skip_irregular {
        None
    } else {
        Some(train_time(&*irregular)?)
    };
    let train_overtaking_s = train_time(&*crate::api::load("overtaking")?)?;
    progress("expression-defined systems");
    let expressions = expressions(quick)?;
    let mut systems = Vec::new();
    for entry in SYSTEMS {
        if let Some(own) = entry.bench {
            systems.extend(own(quick)?);
        }
    }
    Ok(BenchReport {
        qp_count: qp.count,
        qp_solve_ns_median: qp.built_and_solved.median_ns,
        qp_solve: qp.built_and_solved,
        qp_solve_only: qp.solve_only,
        clarabel: qp.clarabel,
        clarabel_ratio: qp.clarabel.median_ns / qp.built_and_solved.median_ns,
        qp_paths: qp.paths,
        verdict_mismatches: qp.mismatches,
        max_optimum_difference: qp.max_diff,
        labels_per_s_h1,
        labels_per_s_h60,
        threads,
        svm_fit_s,
        train_regular_s,
        train_irregular_s,
        train_overtaking_s,
        expressions,
        systems,
        peak_memory_mb: peak_memory_mb(),
    })
}

/// The QP part of the bench: first QPs of both robot scenarios, their solve
/// paths, ours timed (rows built and solved; the solver alone) and Clarabel
/// timed and compared on the same QPs.
struct QpBench {
    count: usize,
    paths: [usize; 4],
    built_and_solved: Timing,
    solve_only: Timing,
    clarabel: Timing,
    mismatches: usize,
    max_diff: f64,
}

fn qp_bench(
    quick: bool,
    regular: &dyn SystemScenario,
    irregular: &dyn SystemScenario,
) -> Result<QpBench, AppError> {
    let n_qp = if quick { 500 } else { 2000 };
    let states = [
        regular.sample(n_qp / 2, Region::Band, 99)?,
        irregular.sample(n_qp / 2, Region::Band, 99)?,
    ];
    let robots = [regular, irregular];
    let mut captured: Vec<FirstQp> = Vec::with_capacity(n_qp);
    for (robot, values) in robots.iter().zip(&states) {
        robot.first_qps(values, Some(&mut captured))?;
    }
    let mut qp_paths = [0; 4];
    for q in &captured {
        if let Some(path) = q.path {
            qp_paths[match path {
                SolvePath::ClosedForm => 0,
                SolvePath::OneRow => 1,
                SolvePath::Warm => 2,
                SolvePath::Cold => 3,
            }] += 1;
        }
    }
    // A batch takes well under a millisecond: many of them, so that the
    // median is not one burst of load on a shared machine.
    let batches = if quick { 21 } else { 201 };
    let mut built_and_solved = Vec::new();
    for _ in 0..batches {
        let t0 = Instant::now();
        let mut count = 0;
        for (robot, values) in robots.iter().zip(&states) {
            count += robot.first_qps(values, None)?;
        }
        built_and_solved.push(t0.elapsed().as_nanos() as f64 / count.max(1) as f64);
    }
    let mut solver = crate::core::qp::QpSolver::new(8, 16);
    let mut solve_only = Vec::new();
    for _ in 0..batches {
        let t0 = Instant::now();
        for q in &captured {
            let p = &q.problem;
            let pr = crate::core::qp::QpProblem::diagonal(&p.diagonal, &p.linear, &p.a, &p.b);
            std::hint::black_box(
                solver
                    .solve(&pr)
                    .map_err(crate::core::controller::ControlError::from)?,
            );
        }
        solve_only.push(t0.elapsed().as_nanos() as f64 / captured.len().max(1) as f64);
    }
    let (clarabel, mismatches, max_diff) = clarabel_bench(&captured, if quick { 3 } else { 5 });
    Ok(QpBench {
        count: captured.len(),
        paths: qp_paths,
        built_and_solved: Timing::of(built_and_solved),
        solve_only: Timing::of(solve_only),
        clarabel,
        mismatches,
        max_diff,
    })
}

/// Clarabel on the captured QPs, `batches` times: its time per QP, and, on
/// the first batch, the verdicts that differ from ours and the largest
/// difference of the optima.
fn clarabel_bench(captured: &[FirstQp], batches: usize) -> (Timing, usize, f64) {
    let mut clarabel_times = Vec::new();
    let (mut mismatches, mut max_diff) = (0usize, 0.0f64);
    for batch in 0..batches {
        let t0 = Instant::now();
        for q in captured {
            let x = std::hint::black_box(clarabel_solve(&q.problem));
            if batch == 0 {
                match (&q.u, x) {
                    (Some(u), Some(x)) => {
                        for (a, b) in u.iter().zip(&x) {
                            max_diff = max_diff.max((a - b).abs());
                        }
                    }
                    (None, None) => {}
                    _ => mismatches += 1,
                }
            }
        }
        clarabel_times.push(t0.elapsed().as_nanos() as f64 / captured.len().max(1) as f64);
    }
    (Timing::of(clarabel_times), mismatches, max_diff)
}

/// Labels per second at horizons 1 (robot-regular) and 60 (robot-irregular),
/// on one thread and on `threads`.
fn label_rates(
    quick: bool,
    regular: &dyn SystemScenario,
    irregular: &dyn SystemScenario,
    threads: usize,
) -> Result<([f64; 2], [f64; 2]), AppError> {
    let n1 = if quick { 20_000 } else { 200_000 };
    // About 0.2 s per run on one thread, so that scheduling noise and the
    // fixed cost of a parallel call stay small against the work.
    let n60 = if quick { 4_000 } else { 40_000 };
    let h1 = regular.sample(n1, Region::Band, 5)?;
    let h60 = irregular.sample(n60, Region::Band, 5)?;
    let labels_per_s_h1 = [
        label_rate(regular, &h1, None, 1)?,
        label_rate(regular, &h1, None, threads)?,
    ];
    let labels_per_s_h60 = [
        label_rate(irregular, &h60, Some(60), 1)?,
        label_rate(irregular, &h60, Some(60), threads)?,
    ];
    Ok((labels_per_s_h1, labels_per_s_h60))
}

/// Seconds of one SVM fit on class-balanced labelled band states of
/// `regular`, per training-set size.
fn svm_fit_times(quick: bool, regular: &dyn SystemScenario) -> Result<Vec<(usize, f64)>, AppError> {
    let sizes: &[usize] = if quick {
        &[2_000, 20_000]
    } else {
        &[2_000, 20_000, 100_000]
    };
    let largest = *sizes.last().unwrap_or(&2_000);
    let dim = regular.sample_names()?.len();
    // A class-balanced pool of labelled band states (the scenario's horizon).
    let (mut pos, mut neg): (Vec<Vec<f64>>, Vec<Vec<f64>>) = (Vec::new(), Vec::new());
    let mut seed = 11;
    // At most 1,000 draws: a scenario with almost no infeasible states ends the pool.
    while neg.len() < largest / 2 && seed < 1011 {
        let values = regular.sample(100_000, Region::Band, seed)?;
        seed += 1;
        for (z, l) in values.chunks(dim).zip(regular.label(&values, None, None)?) {
            match l {
                1 if pos.len() < largest / 2 => pos.push(z.to_vec()),
                -1 => neg.push(z.to_vec()),
                _ => {}
            }
        }
    }
    let svm = regular.learn_settings()?.svm;
    let mut svm_fit_s = Vec::new();
    for &n in sizes {
        let half = (n / 2).min(pos.len()).min(neg.len());
        let mut x = Vec::with_capacity(2 * half * dim);
        let mut y = Vec::with_capacity(2 * half);
        for i in 0..half {
            x.extend_from_slice(&pos[i]);
            y.push(1.0);
            x.extend_from_slice(&neg[i]);
            y.push(-1.0);
        }
        let t0 = Instant::now();
        std::hint::black_box(
            crate::learn::svm::fit(&x, dim, &y, &svm).map_err(crate::learn::LearnError::from)?,
        );
        svm_fit_s.push((2 * half, t0.elapsed().as_secs_f64()));
    }
    Ok(svm_fit_s)
}

impl BenchReport {
    /// Human-readable lines.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "robot CBF-QP ({} captured QPs): ours {:.0} ns median (p10 {:.0}, p90 {:.0}) rows built and solved; the active-set solver alone on the assembled QPs {:.0} ns\n",
            self.qp_count, self.qp_solve.median_ns, self.qp_solve.p10_ns, self.qp_solve.p90_ns, self.qp_solve_only.median_ns
        ));
        let [closed, one_row, warm, cold] = self.qp_paths;
        s.push_str(&format!(
            "answered by: closed form {closed}, one-row closed form {one_row}, solver warm {warm}, solver cold {cold}\n"
        ));
        s.push_str(&format!(
            "Clarabel on the same QPs: {:.0} ns median (p10 {:.0}, p90 {:.0}); ratio {:.1}x; verdict mismatches {}; max |u| difference {:.2e}\n",
            self.clarabel.median_ns, self.clarabel.p10_ns, self.clarabel.p90_ns, self.clarabel_ratio, self.verdict_mismatches, self.max_optimum_difference
        ));
        s.push_str(&format!(
            "labels/s horizon 1: {:.0} (1 thread), {:.0} ({} threads), scaling {:.2}x\n",
            self.labels_per_s_h1[0],
            self.labels_per_s_h1[1],
            self.threads,
            self.labels_per_s_h1[1] / self.labels_per_s_h1[0]
        ));
        s.push_str(&format!(
            "labels/s horizon 60: {:.0} (1 thread), {:.0} ({} threads), scaling {:.2}x\n",
            self.labels_per_s_h60[0],
            self.labels_per_s_h60[1],
            self.threads,
            self.labels_per_s_h60[1] / self.labels_per_s_h60[0]
        ));
        for (n, t) in &self.svm_fit_s {
            s.push_str(&format!("SVM fit {n} samples: {t:.3} s\n"));
        }
        s.push_str(&format!(
            "train robot-regular: {:.2} s\n",
            self.train_regular_s
        ));
        match self.train_irregular_s {
            Some(t) => s.push_str(&format!("train robot-irregular: {t:.2} s\n")),
            None => s.push_str("train robot-irregular: skipped\n"),
        }
        s.push_str(&format!(
            "train overtaking: {:.2} s\n",
            self.train_overtaking_s
        ));
        s.push_str(&self.expressions.to_text());
        for m in &self.systems {
            s.push_str(&m.text);
            s.push('\n');
        }
        if let Some(m) = self.peak_memory_mb {
            s.push_str(&format!("peak memory: {m:.0} MB\n"));
        }
        s
    }
}

/// An expression-defined system against the hand-written one it restates,
/// measured side by side.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ExprBench {
    /// Labels per second on one thread at the scenario's horizon (80):
    /// built-in `acc`, `acc_expr`.
    pub acc_labels_per_s: [f64; 2],
}

/// Labels per second of `acc` and `acc_expr` on the same states, one
/// thread, alternating (best of five each, so that load hits both alike).
pub fn expressions(quick: bool) -> Result<ExprBench, AppError> {
    let builtin = crate::api::load("acc")?;
    let expr = crate::api::from_toml(include_str!("../../scenarios/acc_expr.toml"), "acc_expr")?;
    let n = if quick { 2_000 } else { 20_000 };
    let states = builtin.sample(n, Region::Band, 5)?;
    let pool = crate::api::thread_pool(Some(1))?;
    let mut best = [f64::INFINITY; 2];
    for _ in 0..5 {
        for (k, scenario) in [&builtin, &expr].into_iter().enumerate() {
            let t0 = Instant::now();
            std::hint::black_box(pool.install(|| scenario.label(&states, None, None))?);
            best[k] = best[k].min(t0.elapsed().as_secs_f64());
        }
    }
    Ok(ExprBench {
        acc_labels_per_s: best.map(|s| n as f64 / s),
    })
}

impl ExprBench {
    /// Human-readable lines.
    pub fn to_text(&self) -> String {
        let [b, e] = self.acc_labels_per_s;
        format!(
            "labels/s horizon 80, 1 thread: acc {b:.0}, acc_expr {e:.0} (expressions at {:.2}x the built-in)\n",
            e / b
        )
    }
}
