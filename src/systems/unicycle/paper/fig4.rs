//! Fig. 4 of the paper: the plain CBF-CLF-QP to (40, 35) on robot-regular
//! goes infeasible near obstacle A (Fig. 4a); with the control box dropped
//! the same run goes through with `u1` beyond its bound (Fig. 4b).

use serde::Serialize;

use crate::core::simulate::Outcome;
use crate::paper::section::{
    Block, Claim, Figure, PaperContext, ReportError, ReproduceOptions, Verdict, para,
};
use crate::paper::study::one_seed;
use crate::systems::unicycle::figures::{
    ControllerRuns, LabelledRun, comparison_map_svg, controls_svg,
};
use crate::systems::unicycle::run::{RobotRun, RunSpec, simulate, trajectory_csv};
use crate::systems::unicycle::scenario::Scenario;

use super::MARKERS;

/// The Fig. 4 runs: the plain QP to (40, 35) and the same run with the control box dropped.
#[derive(Clone, Debug, Serialize)]
pub struct Fig4Facts {
    /// Outcome of the plain run.
    pub plain_outcome: Outcome,
    /// Its first infeasible QP.
    pub plain_infeasible_at: Option<f64>,
    /// The obstacle nearest to where it stopped.
    pub plain_nearest_obstacle: String,
    /// Its clearance to that obstacle there.
    pub plain_nearest_clearance: f64,
    /// Its clearance to obstacle A there (the paper's obstacle).
    pub plain_clearance_a: f64,
    /// The rows that proved the last QP infeasible.
    pub plain_blocking: Vec<String>,
    /// The obstacles whose disk rows are among them.
    pub plain_blocking_obstacles: Vec<String>,
    /// Outcome of the relaxed run.
    pub relaxed_outcome: Outcome,
    /// Its arrival time.
    pub relaxed_arrival: Option<f64>,
    /// Largest `|u1|` before arrival (the bound is `u1_max`).
    pub relaxed_max_u1: f64,
    /// When it is reached (at the start: the turn from the start heading).
    pub relaxed_max_u1_at: f64,
    /// Largest `|u1|` from [`TRANSIENT`] on, before arrival.
    pub relaxed_max_u1_after_transient: f64,
    /// Largest `|u2|` before arrival.
    pub relaxed_max_u2: f64,
    /// The bounds the relaxed run drops.
    pub u_max: [f64; 2],
}

/// The obstacle of `scenario` nearest to `p` (label, clearance to its nearest safe disk).
fn nearest_obstacle(scenario: &Scenario, p: [f64; 2]) -> (String, f64) {
    let mut best = (String::from("-"), f64::INFINITY);
    for (i, o) in scenario.obstacles.iter().enumerate() {
        for d in scenario.obstacle_disks(i) {
            let c = (p[0] - d.center[0]).hypot(p[1] - d.center[1]) - d.radius;
            if c < best.1 {
                best = (o.label.clone(), c);
            }
        }
    }
    best
}

/// Clearance of `p` to the safe disks of the obstacle labelled `label` (NaN if none).
fn clearance_to(scenario: &Scenario, label: &str, p: [f64; 2]) -> f64 {
    scenario
        .obstacles
        .iter()
        .enumerate()
        .filter(|(_, o)| o.label == label)
        .flat_map(|(i, _)| scenario.obstacle_disks(i))
        .map(|d| (p[0] - d.center[0]).hypot(p[1] - d.center[1]) - d.radius)
        .fold(f64::NAN, f64::min)
}

/// Largest `|u_k|` of `run` before its arrival (the whole run if it did not arrive).
fn max_control(run: &RobotRun, k: usize) -> f64 {
    max_control_from(run, k, f64::NEG_INFINITY).0
}

/// The start transient (s) that the Fig. 4b words set apart: the first turn
/// from the start heading towards the destination.
pub const TRANSIENT: f64 = 1.0;

/// Largest `|u_k|` from `t0` up to arrival, and when.
fn max_control_from(run: &RobotRun, k: usize, t0: f64) -> (f64, f64) {
    let until = run.arrival_time.unwrap_or(f64::INFINITY);
    run.steps
        .iter()
        .filter(|s| s.t >= t0 && s.t <= until + 1e-9)
        .filter_map(|s| s.control.map(|u| (u[k].abs(), s.t)))
        .fold((0.0, 0.0), |best, c| if c.0 > best.0 { c } else { best })
}

/// The blocking rows of a robot run in words: `disk row of A`, `control bounds`, ...
fn describe_blocking(scenario: &Scenario, run: &RobotRun) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for t in &run.blocking {
        let s = match (t.kind, scenario.obstacles.get(t.index)) {
            ("disk", Some(o)) => format!("the disk row of {}", o.label),
            ("bound", _) => "the control bounds".to_owned(),
            _ => t.to_string(),
        };
        if !out.contains(&s) {
            out.push(s);
        }
    }
    out
}

/// Runs Fig. 4 on `regular` (the plain and the relaxed run, their CSVs) and
/// draws Figs. 4a and 4b.
pub(super) fn run(
    ctx: &PaperContext<'_>,
    regular: &Scenario,
) -> Result<(Fig4Facts, Vec<Figure>), ReportError> {
    let folder = ctx.folder;
    // Fig. 4: the plain QP to (40, 35), with and without the control box.
    ctx.stage("Fig. 4 (robot-regular: plain and relaxed runs)");
    let spec = RunSpec {
        start: regular.start,
        destination: regular.destination,
        seed: ctx.first_sensor_seed(),
        relax_bounds: false,
    };
    let plain = simulate(regular, &[], &spec)?;
    let relaxed = simulate(
        regular,
        &[],
        &RunSpec {
            relax_bounds: true,
            ..spec.clone()
        },
    )?;
    folder.write("fig4_plain.csv", trajectory_csv(&plain).as_bytes())?;
    folder.write("fig4_relaxed.csv", trajectory_csv(&relaxed).as_bytes())?;
    let end = plain
        .steps
        .last()
        .map_or([0.0; 2], |s| [s.state[0], s.state[1]]);
    let (nearest, nearest_clearance) = nearest_obstacle(regular, end);
    let u1_peak = max_control_from(&relaxed, 0, f64::NEG_INFINITY);
    let fig4 = Fig4Facts {
        plain_outcome: plain.outcome(),
        plain_infeasible_at: plain.infeasible_at,
        plain_nearest_obstacle: nearest,
        plain_nearest_clearance: nearest_clearance,
        plain_clearance_a: clearance_to(regular, "A", end),
        plain_blocking: describe_blocking(regular, &plain),
        plain_blocking_obstacles: plain
            .blocking
            .iter()
            .filter(|t| t.kind == "disk")
            .filter_map(|t| regular.obstacles.get(t.index).map(|o| o.label.clone()))
            .collect(),
        relaxed_outcome: relaxed.outcome(),
        relaxed_arrival: relaxed.arrival_time,
        relaxed_max_u1: u1_peak.0,
        relaxed_max_u1_at: u1_peak.1,
        relaxed_max_u1_after_transient: max_control_from(&relaxed, 0, TRANSIENT).0,
        relaxed_max_u2: max_control(&relaxed, 1),
        u_max: [regular.limits.u1_max, regular.limits.u2_max],
    };
    let figures = figures(ctx.options, regular, &fig4, &plain, &relaxed)?;
    Ok((fig4, figures))
}

/// Figs. 4a (both runs on the map) and 4b (the relaxed run's controls).
fn figures(
    opts: &ReproduceOptions,
    regular: &Scenario,
    fig4: &Fig4Facts,
    plain: &RobotRun,
    relaxed: &RobotRun,
) -> Result<Vec<Figure>, ReportError> {
    let mut figures = Vec::new();
    let dest = format!("({}, {})", regular.destination[0], regular.destination[1]);
    figures.push(Figure {
        stem: "fig4a_trajectories".into(),
        group: "fig4".into(),
        caption: format!(
            "Fig. 4a: the plain CBF-CLF-QP to {dest} ends {}; with the control box dropped the run ends {} (min clearance {:.3} m). {MARKERS}. {}",
            match plain.infeasible_at {
                Some(t) => format!(
                    "with an infeasible QP at t = {t:.1} s, blocked by {}",
                    fig4.plain_blocking.join(" and ")
                ),
                None => plain.outcome().name().to_owned(),
            },
            match relaxed.arrival_time {
                Some(t) => format!("arrived at t = {t:.1} s"),
                None => relaxed.outcome().name().to_owned(),
            },
            relaxed.min_clearance,
            one_seed(opts)
        ),
        svg: comparison_map_svg(
            regular,
            &format!("Fig. 4a: plain QP and relaxed bounds to {dest}"),
            &[
                ControllerRuns {
                    name: "plain".into(),
                    runs: vec![LabelledRun {
                        label: dest.clone(),
                        trajectory: plain,
                    }],
                },
                ControllerRuns {
                    name: "relaxed bounds".into(),
                    runs: vec![LabelledRun {
                        label: dest.clone(),
                        trajectory: relaxed,
                    }],
                },
            ],
        )?,
    });
    figures.push(Figure {
        stem: "fig4b_controls_relaxed".into(),
        group: "fig4".into(),
        caption: format!(
            "Fig. 4b: controls of the run with the control box dropped, up to its arrival (●) at t = {} s; after it the robot circles the destination until t_f (not shown). Dashed: the bounds ±{} rad/s and ±{} m/s² it would violate; {}. {}",
            relaxed
                .arrival_time
                .map_or("-".into(), |t| format!("{t:.1}")),
            regular.limits.u1_max,
            regular.limits.u2_max,
            u1_words(fig4),
            one_seed(opts)
        ),
        svg: controls_svg(
            regular,
            "Fig. 4b: controls of the run to (40, 35)",
            &[LabelledRun {
                label: "relaxed bounds".into(),
                trajectory: relaxed,
            }],
            true,
        )?,
    });
    Ok(figures)
}

/// The claims of Fig. 4: the plain QP goes infeasible near A (4a), the
/// relaxed run goes through (4b).
pub(super) fn claims(f: &Fig4Facts) -> [Claim; 2] {
    let plain_ok =
        f.plain_infeasible_at.is_some() && f.plain_blocking_obstacles.iter().any(|o| o == "A");
    let relaxed_ok = f.relaxed_outcome == Outcome::Arrived;
    [
        Claim::new(
            "Fig. 4a",
            "closed-loop",
            "the plain QP goes infeasible near obstacle A".into(),
            "infeasible close to A".into(),
            match f.plain_infeasible_at {
                Some(t) => format!(
                    "infeasible at t = {t:.1} s, blocked by {} ({:.2} m from the safe circle of A)",
                    f.plain_blocking.join(" and "),
                    f.plain_clearance_a
                ),
                None => format!("no infeasible QP ({})", f.plain_outcome),
            },
            Some(Verdict::of_claim(plain_ok)),
            !plain_ok,
        ),
        Claim::new(
            "Fig. 4b",
            "closed-loop",
            "with the control bounds relaxed the run goes through".into(),
            "every QP feasible, u1 beyond its bound".into(),
            format!(
                "{}{}; {} (bound {}), |u2| up to {:.2} m/s² (bound {})",
                f.relaxed_outcome,
                f.relaxed_arrival
                    .map_or(String::new(), |t| format!(" at t = {t:.1} s")),
                u1_words(f),
                f.u_max[0],
                f.relaxed_max_u2,
                f.u_max[1]
            ),
            Some(Verdict::of_claim(relaxed_ok)),
            !relaxed_ok,
        ),
    ]
}

/// Fig. 4 in words, for the closed-loop section (`seed`: the sensor seed drawn).
pub(super) fn paragraph(f: &Fig4Facts, seed: u64) -> Block {
    para(format!(
        "Fig. 4 (robot-regular, start (0, 0), destination (40, 35), sensor seed {}): the plain QP ends {} {}; with the control box dropped the run ends {}{} with {} against the bound {} (Figs. [4a](#fig4a_trajectories), [4b](#fig4b_controls_relaxed)).",
        seed,
        f.plain_outcome,
        match f.plain_infeasible_at {
            Some(t) => format!(
                "at t = {t:.1} s, blocked by {} ({:.2} m from the safe circle of A, {:.2} m from that of the nearest obstacle, {})",
                f.plain_blocking.join(" and "),
                f.plain_clearance_a,
                f.plain_nearest_clearance,
                f.plain_nearest_obstacle
            ),
            None => String::new(),
        },
        f.relaxed_outcome,
        f.relaxed_arrival
            .map_or(String::new(), |t| format!(" at t = {t:.1} s")),
        u1_words(f),
        f.u_max[0]
    ))
}

/// `|u1|` of the relaxed run in words: its peak, and, when the peak is the
/// start transient, the largest value after it.
fn u1_words(f: &Fig4Facts) -> String {
    let peak = format!("|u1| up to {:.2} rad/s", f.relaxed_max_u1);
    if f.relaxed_max_u1_at < TRANSIENT {
        format!(
            "{peak} at t = {:.1} s (the turn from the start heading), at most {:.2} rad/s from t = {TRANSIENT:.0} s on",
            f.relaxed_max_u1_at, f.relaxed_max_u1_after_transient
        )
    } else {
        format!("{peak} at t = {:.1} s", f.relaxed_max_u1_at)
    }
}
