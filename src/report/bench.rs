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

use crate::core::controller::{ControlError, QpOutcome, SolvePath};
use crate::core::plant::{Label, Scene, plant_qp, step_qp};
use crate::learn::LearnError;
use crate::learn::problem::{Region, label_all, label_all_uncached, sample_many};
use crate::learn::train;
use crate::systems::ScenarioError;
use crate::systems::car::{CarLearning, DrivingScenario};
use crate::systems::unicycle::model::training_setup;
use crate::systems::unicycle::{RobotLearning, RobotObstacle, RobotState, Scenario};

/// Median and spread of repeated timings, in nanoseconds per item.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Timing {
    /// Median over batches.
    pub median_ns: f64,
    /// 10th percentile.
    pub p10_ns: f64,
    /// 90th percentile.
    pub p90_ns: f64,
}

fn timing(mut per_item: Vec<f64>) -> Timing {
    per_item.sort_by(f64::total_cmp);
    let at = |q: f64| per_item[((per_item.len() - 1) as f64 * q).round() as usize];
    Timing {
        median_ns: at(0.5),
        p10_ns: at(0.1),
        p90_ns: at(0.9),
    }
}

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
    /// Expression-defined systems against hand-written ones.
    pub expressions: ExprBench,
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

/// A captured robot QP: state, active disk set, destination.
struct Captured<'a> {
    setting: &'a RobotLearning,
    state: RobotState,
}

fn capture(setting: &RobotLearning, n: usize) -> Vec<Captured<'_>> {
    sample_many(setting, n, Region::Band, 99)
        .into_iter()
        .map(|z| Captured {
            setting,
            state: setting.world_state(&z),
        })
        .collect()
}

/// Builds and solves the robot QP of `c` in `qp`.
fn solve_captured(
    qp: &mut crate::core::controller::CbfQp<2>,
    c: &Captured<'_>,
) -> Result<QpOutcome<2>, ControlError> {
    let obstacles: &[RobotObstacle] = std::slice::from_ref(c.setting.obstacle());
    let scene = Scene {
        obstacles,
        active: &[0],
    };
    // Each captured QP is the first of its sequence: no warm-start hint.
    qp.reset_warm_start();
    step_qp(
        c.setting.robot_plant(),
        qp,
        &c.state,
        0.0,
        &c.setting.destination,
        scene,
        &[None],
    )
}

fn clarabel_solve(diag: &[f64], a: &[f64], b: &[f64]) -> Option<Vec<f64>> {
    let n = diag.len();
    let m = b.len();
    let p = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), diag.to_vec());
    let rows: Vec<Vec<f64>> = (0..m)
        .map(|i| a[i * n..(i + 1) * n].iter().map(|v| -v).collect())
        .collect();
    let a_csc = CscMatrix::from(&rows);
    let rhs: Vec<f64> = b.iter().map(|v| -v).collect();
    let q = vec![0.0; n];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .ok()?;
    let mut solver =
        DefaultSolver::new(&p, &q, &a_csc, &rhs, &[NonnegativeConeT(m)], settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Some(solver.solution.x.clone()),
        _ => None,
    }
}

/// Runs every measurement; `quick` shrinks the counts, `skip_irregular` skips its training.
pub fn run(
    quick: bool,
    skip_irregular: bool,
    progress: &dyn Fn(&str),
) -> Result<BenchReport, LearnError> {
    let scenario_err = |e: ScenarioError| LearnError::Settings {
        field: "scenario".into(),
        value: e.to_string(),
        expected: "a built-in scenario".into(),
    };
    let regular = Scenario::load("robot-regular").map_err(scenario_err)?;
    let irregular = Scenario::load("robot-irregular").map_err(scenario_err)?;
    let (reg_setting, reg_learn) = training_setup(&regular).map_err(scenario_err)?;
    let (irr_setting, irr_learn) = training_setup(&irregular).map_err(scenario_err)?;

    progress("QP solve: ours vs Clarabel");
    let n_qp = if quick { 500 } else { 2000 };
    let mut captured = capture(&reg_setting, n_qp / 2);
    captured.extend(capture(&irr_setting, n_qp / 2));
    let mut qp = plant_qp(reg_setting.robot_plant(), 4, 2);
    let mut problems = Vec::with_capacity(captured.len());
    let mut ours = Vec::with_capacity(captured.len());
    let mut qp_paths = [0; 4];
    for c in &captured {
        let out = solve_captured(&mut qp, c)?;
        if let Some(path) = qp.solve_path() {
            qp_paths[match path {
                SolvePath::ClosedForm => 0,
                SolvePath::OneRow => 1,
                SolvePath::Warm => 2,
                SolvePath::Cold => 3,
            }] += 1;
        }
        let (d, _, a, b) = qp.last_problem();
        problems.push((d.to_vec(), a.to_vec(), b.to_vec()));
        ours.push(out);
    }
    // A batch takes well under a millisecond: many of them, so that the
    // median is not one burst of load on a shared machine.
    let batches = if quick { 21 } else { 201 };
    let mut built_and_solved = Vec::new();
    for _ in 0..batches {
        let t0 = Instant::now();
        for c in &captured {
            let out = solve_captured(&mut qp, c)?;
            std::hint::black_box(out);
        }
        built_and_solved.push(t0.elapsed().as_nanos() as f64 / captured.len() as f64);
    }
    let mut solver = crate::core::qp::QpSolver::new(8, 16);
    let mut solve_only = Vec::new();
    for _ in 0..batches {
        let t0 = Instant::now();
        for (d, a, b) in &problems {
            let q = [0.0; 8];
            let pr = crate::core::qp::QpProblem::diagonal(d, &q[..d.len()], a, b);
            std::hint::black_box(solver.solve(&pr).map_err(ControlError::from)?);
        }
        solve_only.push(t0.elapsed().as_nanos() as f64 / problems.len() as f64);
    }
    let clarabel_batches = if quick { 3 } else { 5 };
    let mut clarabel_times = Vec::new();
    let (mut mismatches, mut max_diff) = (0usize, 0.0f64);
    for batch in 0..clarabel_batches {
        let t0 = Instant::now();
        for (k, (d, a, b)) in problems.iter().enumerate() {
            let x = std::hint::black_box(clarabel_solve(d, a, b));
            if batch == 0 {
                match (&ours[k], x) {
                    (QpOutcome::Feasible { u }, Some(x)) => {
                        max_diff = max_diff.max((u[0] - x[0]).abs()).max((u[1] - x[1]).abs());
                    }
                    (QpOutcome::Infeasible, None) => {}
                    _ => mismatches += 1,
                }
            }
        }
        clarabel_times.push(t0.elapsed().as_nanos() as f64 / problems.len() as f64);
    }
    let qp_solve = timing(built_and_solved);
    let clarabel = timing(clarabel_times);

    progress("labelling throughput");
    let threads = rayon::current_num_threads();
    let label_rate =
        |setting: &RobotLearning, n: usize, threads: usize| -> Result<f64, LearnError> {
            let states = sample_many(setting, n, Region::Band, 5);
            let pool = thread_pool(threads)?;
            // Best of five runs: the first also pays for page faults and a
            // cold cache, and a shared machine slows single runs by a third.
            let mut best = f64::INFINITY;
            for _ in 0..5 {
                let t0 = Instant::now();
                let labels = pool.install(|| label_all_uncached(setting, &states, &[], None))?;
                std::hint::black_box(labels);
                best = best.min(t0.elapsed().as_secs_f64());
            }
            Ok(n as f64 / best)
        };
    let n1 = if quick { 20_000 } else { 200_000 };
    // About 0.2 s per run on one thread, so that scheduling noise and the
    // fixed cost of a parallel call stay small against the work.
    let n60 = if quick { 4_000 } else { 40_000 };
    let mut irr60 = irr_setting.clone();
    irr60.horizon = 60;
    let labels_per_s_h1 = [
        label_rate(&reg_setting, n1, 1)?,
        label_rate(&reg_setting, n1, threads)?,
    ];
    let labels_per_s_h60 = [
        label_rate(&irr60, n60, 1)?,
        label_rate(&irr60, n60, threads)?,
    ];

    progress("SVM fit");
    let sizes: &[usize] = if quick {
        &[2_000, 20_000]
    } else {
        &[2_000, 20_000, 100_000]
    };
    let largest = *sizes.last().unwrap_or(&2_000);
    // A class-balanced pool of labelled band states (horizon 1).
    let mut pos = Vec::new();
    let mut neg = Vec::new();
    let mut seed = 11;
    while neg.len() < largest / 2 {
        let states = sample_many(&reg_setting, 100_000, Region::Band, seed);
        seed += 1;
        for (z, l) in states
            .iter()
            .zip(label_all(&reg_setting, &states, &[], None)?)
        {
            match l {
                Label::Feasible if pos.len() < largest / 2 => pos.push(*z),
                Label::Infeasible => neg.push(*z),
                _ => {}
            }
        }
    }
    let mut svm_fit_s = Vec::new();
    for &n in sizes {
        let half = n / 2;
        let mut x = Vec::with_capacity(n * 4);
        let mut y = Vec::with_capacity(n);
        for i in 0..half {
            x.extend_from_slice(&pos[i]);
            y.push(1.0);
            x.extend_from_slice(&neg[i]);
            y.push(-1.0);
        }
        let t0 = Instant::now();
        std::hint::black_box(crate::learn::svm::fit(&x, 4, &y, &reg_learn.svm)?);
        svm_fit_s.push((n, t0.elapsed().as_secs_f64()));
    }

    progress("train robot-regular");
    let t0 = Instant::now();
    train(&reg_setting, &reg_learn, 1, &|_, _, _| {})?;
    let train_regular_s = t0.elapsed().as_secs_f64();
    let train_irregular_s = if skip_irregular {
        None
    } else {
        progress("train robot-irregular");
        let t0 = Instant::now();
        train(&irr_setting, &irr_learn, 1, &|_, _, _| {})?;
        Some(t0.elapsed().as_secs_f64())
    };
    progress("train overtaking");
    let driving = DrivingScenario::load("overtaking").map_err(scenario_err)?;
    let t0 = Instant::now();
    train(
        &CarLearning::new(&driving),
        &driving.training.learn_settings(),
        1,
        &|_, _, _| {},
    )?;
    let train_overtaking_s = t0.elapsed().as_secs_f64();
    progress("expression-defined systems");
    let expressions = expressions(quick)?;
    Ok(BenchReport {
        qp_count: problems.len(),
        qp_solve_ns_median: qp_solve.median_ns,
        qp_solve,
        qp_solve_only: timing(solve_only),
        clarabel,
        clarabel_ratio: clarabel.median_ns / qp_solve.median_ns,
        qp_paths,
        verdict_mismatches: mismatches,
        max_optimum_difference: max_diff,
        labels_per_s_h1,
        labels_per_s_h60,
        threads,
        svm_fit_s,
        train_regular_s,
        train_irregular_s,
        train_overtaking_s,
        expressions,
        peak_memory_mb: peak_memory_mb(),
    })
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
        if let Some(m) = self.peak_memory_mb {
            s.push_str(&format!("peak memory: {m:.0} MB\n"));
        }
        s
    }
}

/// Expression-defined systems against hand-written ones, measured side by side.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ExprBench {
    /// Horizon-80 labels per second on one thread: built-in `acc`, `acc_expr`.
    pub acc_labels_per_s: [f64; 2],
    /// One HOCBF row of relative degree 2 (double integrator, disk), ns:
    /// hand-written Rust types, expressions.
    pub row_ns: [Timing; 2],
    /// Largest difference between the two rows over the timed states,
    /// relative to `1 + |c|`.
    pub row_max_difference: f64,
}

/// A rayon pool of `threads` threads.
fn thread_pool(threads: usize) -> Result<rayon::ThreadPool, LearnError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| LearnError::Settings {
            field: "threads".into(),
            value: e.to_string(),
            expected: "a thread pool".into(),
        })
}

/// A shipped expression scenario compiled with `N` states and `M` controls, and its learning problem.
fn expr_problem<const N: usize, const M: usize>(
    toml: &str,
    name: &str,
) -> Result<
    (
        crate::systems::expr::Compiled<N, M>,
        crate::systems::expr::model::ExprLearning<N, M>,
    ),
    LearnError,
> {
    let err = |value: String| LearnError::Settings {
        field: name.into(),
        value,
        expected: "a shipped expression scenario with a [training] table".into(),
    };
    let spec: crate::systems::expr::SystemSpec =
        crate::systems::parse_toml(toml, name).map_err(|e| err(e.to_string()))?;
    let compiled =
        crate::systems::expr::compile_typed::<N, M>(&spec, name).map_err(|e| err(e.to_string()))?;
    let problem = compiled
        .training
        .as_ref()
        .map(|t| t.problem.clone())
        .ok_or_else(|| err("no [training]".into()))?;
    Ok((compiled, problem))
}

/// A planar double integrator written in Rust, the oracle of the expression one.
struct DoubleIntegrator;
impl crate::core::system::ControlAffine<4, 2> for DoubleIntegrator {
    fn state_names(&self) -> [&str; 4] {
        ["px", "py", "vx", "vy"]
    }
    fn control_names(&self) -> [&str; 2] {
        ["ax", "ay"]
    }
    fn drift<S: crate::core::system::Scalar>(&self, x: &[S; 4], _t: S) -> [S; 4] {
        [x[2], x[3], S::from(0.0), S::from(0.0)]
    }
    fn actuation<S: crate::core::system::Scalar>(&self, _x: &[S; 4], _t: S) -> [[S; 2]; 4] {
        let (o, l) = (S::from(0.0), S::from(1.0));
        [[o, o], [o, o], [l, o], [o, l]]
    }
}
/// `b = (px - 5)^2 + py^2 - 4`.
#[derive(Clone, Copy)]
struct Disk;
impl crate::core::barrier::BarrierFunction<4> for Disk {
    fn eval<S: crate::core::system::Scalar>(&self, x: &[S; 4], _t: S) -> S {
        (x[0] - 5.0) * (x[0] - 5.0) + x[1] * x[1] - 4.0
    }
}

/// Runs the expression benchmarks (`quick`: fewer states and repeats).
pub fn expressions(quick: bool) -> Result<ExprBench, LearnError> {
    use crate::core::barrier::Hocbf;
    use crate::systems::acc::AccScenario;
    let scenario_err = |e: ScenarioError| LearnError::Settings {
        field: "scenario".into(),
        value: e.to_string(),
        expected: "a shipped scenario".into(),
    };
    let builtin = AccScenario::from_toml(include_str!("../../scenarios/acc.toml"), "acc")
        .map_err(scenario_err)?
        .learning()
        .map_err(|e| LearnError::Settings {
            field: "acc".into(),
            value: e.to_string(),
            expected: "its HOCBF".into(),
        })?;
    let (_, expr) =
        expr_problem::<2, 1>(include_str!("../../scenarios/acc_expr.toml"), "acc_expr")?;
    let n = if quick { 2_000 } else { 20_000 };
    let states = sample_many(&builtin, n, Region::Band, 5);
    let pool = thread_pool(1)?;
    let mut best = [f64::INFINITY; 2];
    // Alternate the two, best of five each, so that load hits both alike.
    for _ in 0..5 {
        let t0 = Instant::now();
        std::hint::black_box(pool.install(|| label_all_uncached(&builtin, &states, &[], None))?);
        best[0] = best[0].min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        std::hint::black_box(pool.install(|| label_all_uncached(&expr, &states, &[], None))?);
        best[1] = best[1].min(t0.elapsed().as_secs_f64());
    }
    let acc_labels_per_s = best.map(|s| n as f64 / s);

    let (di, di_problem) = expr_problem::<4, 2>(
        include_str!("../../scenarios/double_integrator.toml"),
        "double_integrator",
    )?;
    let hocbf_err = |e: crate::core::barrier::HocbfError| LearnError::Settings {
        field: "hocbf".into(),
        value: e.to_string(),
        expected: "a row".into(),
    };
    let from_expr = &di.obstacles[0];
    let hand = Hocbf::new(Disk, from_expr.gains()).map_err(hocbf_err)?;
    let xs: Vec<[f64; 4]> = sample_many(&di_problem, 1000, Region::Band, 9);
    // The two rows agree (the oracle), up to rounding.
    let mut row_max_difference = 0.0f64;
    for x in &xs {
        let a = hand
            .row::<_, 4, 2>(&DoubleIntegrator, x, 0.0)
            .map_err(hocbf_err)?
            .row;
        let b = from_expr
            .row::<_, 4, 2>(&di.plant.system, x, 0.0)
            .map_err(hocbf_err)?
            .row;
        let d = (a.c - b.c)
            .abs()
            .max((a.a[0] - b.a[0]).abs())
            .max((a.a[1] - b.a[1]).abs());
        row_max_difference = row_max_difference.max(d / (1.0 + a.c.abs()));
    }
    let batches = if quick { 11 } else { 101 };
    let (mut hand_ns, mut expr_ns) = (Vec::new(), Vec::new());
    for _ in 0..batches {
        let t0 = Instant::now();
        for x in &xs {
            std::hint::black_box(
                hand.row::<_, 4, 2>(&DoubleIntegrator, x, 0.0)
                    .map_err(hocbf_err)?,
            );
        }
        hand_ns.push(t0.elapsed().as_nanos() as f64 / xs.len() as f64);
        let t0 = Instant::now();
        for x in &xs {
            std::hint::black_box(
                from_expr
                    .row::<_, 4, 2>(&di.plant.system, x, 0.0)
                    .map_err(hocbf_err)?,
            );
        }
        expr_ns.push(t0.elapsed().as_nanos() as f64 / xs.len() as f64);
    }
    Ok(ExprBench {
        acc_labels_per_s,
        row_ns: [timing(hand_ns), timing(expr_ns)],
        row_max_difference,
    })
}

impl ExprBench {
    /// Human-readable lines.
    pub fn to_text(&self) -> String {
        let [b, e] = self.acc_labels_per_s;
        let [h, x] = self.row_ns;
        format!(
            "labels/s horizon 80, 1 thread: acc {b:.0}, acc_expr {e:.0} (expressions at {:.2}x the built-in)\n\
             HOCBF row of relative degree 2 (double integrator, disk): hand-written {:.0} ns, expressions {:.0} ns median (p10 {:.0}, p90 {:.0}); rows differ by at most {:.1e}\n",
            e / b,
            h.median_ns,
            x.median_ns,
            x.p10_ns,
            x.p90_ns,
            self.row_max_difference
        )
    }
}
