//! The closed-loop runs of Figs. 6 and 7 counted: one [`RunRow`] per run,
//! [`OutcomeCounts`] per (scenario, controller) with the paper's claim and
//! our verdict beside them.

use std::fmt::Write as _;

use serde::Serialize;

use crate::core::simulate::Outcome;

use crate::paper::section::{Block, Verdict, cell, gap_cell, table, verdict_cell};
use crate::paper::verdict::RUNS_GAP;
use crate::systems::unicycle::run::{COLLISION_TOLERANCE, RobotRun};
use crate::systems::unicycle::scenario::Scenario;

/// The suffix of a controller's name when it runs our default closed loop
/// (`ControllerKind::Default`); without it, the paper's.
pub(super) const DEFAULT_SUFFIX: &str = ", default controller";

/// The plain QP in our default closed loop.
pub(super) const PLAIN_DEFAULT: &str = "plain, default controller";

/// One closed-loop run, a row of `closed_loop.csv`.
#[derive(Clone, Debug, Serialize)]
pub struct RunRow {
    /// Scenario.
    pub scenario: String,
    /// Controller (`plain`, `learned` with the paper's features, `learned
    /// (polar)` with the named features, in the paper's closed loop; `...,
    /// default controller` in ours).
    pub controller: String,
    /// Features of the learned rows (`none` for the plain QP).
    pub features: String,
    /// Case name.
    pub case: String,
    /// Sensor seed.
    pub seed: u64,
    /// How the run ended.
    pub outcome: Outcome,
    /// Time of the first infeasible QP.
    pub infeasible_at: Option<f64>,
    /// Start of the final stall, when the run stalled.
    pub stalled_at: Option<f64>,
    /// Minimum clearance.
    pub min_clearance: f64,
    /// Arrival time.
    pub arrival_time: Option<f64>,
    /// Final distance to the destination.
    pub final_distance: f64,
}

/// The outcome row of run `t` of `case` under `controller`.
pub(super) fn outcome(
    scenario: &Scenario,
    controller: &str,
    features: &str,
    case: &str,
    seed: u64,
    t: &RobotRun,
) -> RunRow {
    RunRow {
        scenario: scenario.name.clone(),
        controller: controller.to_owned(),
        features: features.to_owned(),
        case: case.to_owned(),
        seed,
        outcome: t.outcome(),
        infeasible_at: t.infeasible_at,
        stalled_at: t.stalled_at,
        min_clearance: t.min_clearance,
        arrival_time: t.arrival_time,
        final_distance: t.final_distance,
    }
}

/// Closed-loop counts of one controller on one scenario, if it ran.
pub(super) fn counts_of<'a>(
    counts: &'a [OutcomeCounts],
    scenario: &str,
    controller: &str,
) -> Option<&'a OutcomeCounts> {
    counts
        .iter()
        .find(|c| c.scenario == scenario && c.controller == controller)
}

pub(super) fn runs_text(c: &OutcomeCounts, what: &str) -> String {
    let mut s = format!(
        "{} of {} runs feasible, clear and arrived ({what})",
        c.succeeded, c.runs
    );
    let mut rest = Vec::new();
    for (n, w) in [
        (c.infeasible, "infeasible QP"),
        (c.collisions, "collision"),
        (c.stalled, "stalled"),
        (c.timed_out, "timed out"),
    ] {
        if n > 0 {
            rest.push(format!("{n} {w}"));
        }
    }
    if !rest.is_empty() {
        let _ = write!(s, "; {}", rest.join(", "));
    }
    s
}

/// Why the runs of one (scenario, controller) pair fall short, in one
/// sentence: the runs that did not succeed, grouped by how they ended, with
/// when and where (`case` is a destination letter or an irregular case).
pub(super) fn shortfall_words(rows: &[RunRow], scenario: &str, controller: &str) -> String {
    let failed: Vec<&RunRow> = rows
        .iter()
        .filter(|o| o.scenario == scenario && o.controller == controller)
        .filter(|o| {
            o.infeasible_at.is_some() || collided(o.min_clearance) || o.arrival_time.is_none()
        })
        .collect();
    let range = |v: &[f64], unit: &str| {
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(*x), b.max(*x))
            });
        if hi - lo < 0.05 {
            format!("{lo:.1} {unit}")
        } else {
            format!("{lo:.1}–{hi:.1} {unit}")
        }
    };
    let mut parts = Vec::new();
    let mut cases: Vec<&str> = Vec::new();
    for o in &failed {
        if !cases.contains(&o.case.as_str()) {
            cases.push(&o.case);
        }
    }
    for case in cases {
        let of_case: Vec<&&RunRow> = failed.iter().filter(|o| o.case == case).collect();
        let seeds = of_case.len();
        let runs = if seeds == 1 { "run" } else { "runs" };
        let what = |f: &dyn Fn(&RunRow) -> Option<f64>, words: &str, unit: &str| {
            let v: Vec<f64> = of_case.iter().filter_map(|o| f(o)).collect();
            (!v.is_empty()).then(|| format!("{} {words} {}", v.len(), range(&v, unit)))
        };
        let ends: Vec<String> = [
            what(&|o| o.infeasible_at, "infeasible at t =", "s"),
            what(
                &|o| collided(o.min_clearance).then_some(o.min_clearance),
                "collided, clearance",
                "m",
            ),
            what(&|o| o.stalled_at, "stalled from t =", "s"),
            what(
                &|o| {
                    (o.outcome == Outcome::TimedOut && o.infeasible_at.is_none())
                        .then_some(o.final_distance)
                },
                "still moving at t_f,",
                "m short",
            ),
        ]
        .into_iter()
        .flatten()
        .collect();
        let what_case = if scenario == "robot-regular" {
            "destination"
        } else {
            "case"
        };
        parts.push(format!(
            "{what_case} {case} ({seeds} {runs}: {})",
            ends.join(", ")
        ));
    }
    let mut s = format!("the runs that fell short: {}", parts.join("; "));
    if failed.iter().any(|o| o.stalled_at.is_some()) {
        s.push_str(
            "; a stalled run stops with every QP feasible where the relaxed heading CLF and the disk rows balance at a standstill, an equilibrium of the controller that no feasibility row removes (docs/method.md, section 11.4)",
        );
    }
    s
}

/// The paper's claim for a closed-loop controller and our verdict with the
/// large-gap flag: robot-regular's learned runs "all 8 feasible and reached"
/// (Fig. 6); robot-irregular's "feasible, trap avoided, reached in most
/// cases" (Fig. 7). `None` for the plain QP (the paper shows no such runs).
pub(super) fn loop_claim(c: &OutcomeCounts) -> Option<(&'static str, Verdict, bool)> {
    // The plain QP is judged only where a claim concerns it: the irregular
    // trap in our closed loop (the paper's plain runs have no claim).
    let plain_ours = c.controller == PLAIN_DEFAULT && c.scenario == "robot-irregular";
    if !c.controller.starts_with("learned") && !plain_ours {
        return None;
    }
    let gap = (c.succeeded as f64) < RUNS_GAP * c.runs as f64;
    let (paper, ok) = match c.scenario.as_str() {
        "robot-regular" => (
            "all 8 feasible and reached (Fig. 6)",
            c.runs > 0 && c.succeeded == c.runs,
        ),
        "robot-irregular" => (
            "feasible, trap avoided, reached in most cases (Fig. 7)",
            c.infeasible == 0 && c.collisions == 0 && 2 * c.succeeded > c.runs,
        ),
        _ => return None,
    };
    Some((paper, Verdict::of_claim(ok), gap))
}

// ---------------------------------------------------------------------------

/// Closed-loop counts of one (scenario, controller) pair over its runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OutcomeCounts {
    /// Scenario.
    pub scenario: String,
    /// Controller.
    pub controller: String,
    /// Features of its learned rows (`none` for the plain QP).
    pub features: String,
    /// Runs.
    pub runs: usize,
    /// Runs with an infeasible QP.
    pub infeasible: usize,
    /// Runs whose min clearance is negative ([`COLLISION_TOLERANCE`] is 0).
    pub collisions: usize,
    /// Runs that arrived.
    pub arrived: usize,
    /// Runs that stalled.
    pub stalled: usize,
    /// Runs still on their way at `t_f`.
    pub timed_out: usize,
    /// Runs feasible, clear and arrived (`docs/method.md`, section 9).
    pub succeeded: usize,
}

/// A collision: the min clearance is below `-COLLISION_TOLERANCE` (0: any
/// negative clearance), as the Monte-Carlo study counts it.
fn collided(min_clearance: f64) -> bool {
    min_clearance < -COLLISION_TOLERANCE
}

/// [`OutcomeCounts`] per (scenario, controller), in order of first appearance.
pub fn summarize(outcomes: &[RunRow]) -> Vec<OutcomeCounts> {
    let mut keys: Vec<(&str, &str)> = Vec::new();
    for o in outcomes {
        let k = (o.scenario.as_str(), o.controller.as_str());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.iter()
        .map(|&(sc, ctl)| {
            let sel: Vec<&RunRow> = outcomes
                .iter()
                .filter(|o| o.scenario == sc && o.controller == ctl)
                .collect();
            let count = |f: &dyn Fn(&RunRow) -> bool| sel.iter().filter(|o| f(o)).count();
            OutcomeCounts {
                scenario: sc.to_owned(),
                controller: ctl.to_owned(),
                features: sel.first().map_or("none".into(), |o| o.features.clone()),
                runs: sel.len(),
                infeasible: count(&|o| o.infeasible_at.is_some()),
                collisions: count(&|o| collided(o.min_clearance)),
                arrived: count(&|o| o.arrival_time.is_some()),
                stalled: count(&|o| o.outcome == Outcome::Stalled),
                timed_out: count(&|o| o.outcome == Outcome::TimedOut),
                succeeded: count(&|o| {
                    o.infeasible_at.is_none()
                        && !collided(o.min_clearance)
                        && o.arrival_time.is_some()
                }),
            }
        })
        .collect()
}

pub(super) const OUTCOME_HEADER: [&str; 11] = [
    "scenario",
    "controller",
    "features",
    "case",
    "sensor seed",
    "outcome",
    "infeasible at [s]",
    "stalled at [s]",
    "min clearance [m]",
    "arrival [s]",
    "final distance [m]",
];

pub(super) fn outcome_rows(outcomes: &[RunRow]) -> Vec<Vec<String>> {
    let t = |v: Option<f64>| v.map(|t| format!("{t:.1}")).unwrap_or_else(|| "-".into());
    outcomes
        .iter()
        .map(|o| {
            vec![
                o.scenario.clone(),
                o.controller.clone(),
                o.features.clone(),
                o.case.clone(),
                o.seed.to_string(),
                o.outcome.name().to_owned(),
                t(o.infeasible_at),
                t(o.stalled_at),
                format!("{:.3}", o.min_clearance),
                t(o.arrival_time),
                format!("{:.3}", o.final_distance),
            ]
        })
        .collect()
}

/// The run counts per (scenario, controller) beside the paper's outcome.
pub(super) fn counts_table(counts: &[OutcomeCounts]) -> Block {
    table(
        &[
            "scenario",
            "controller",
            "features",
            "runs",
            "infeasible QP",
            "collisions",
            "arrived",
            "stalled",
            "timed out",
            "feasible, clear and arrived",
            "the paper",
            "verdict",
        ],
        counts
            .iter()
            .map(|c| {
                let claim = loop_claim(c);
                vec![
                    cell(c.scenario.clone(), ""),
                    c.controller.clone().into(),
                    c.features.clone().into(),
                    c.runs.to_string().into(),
                    c.infeasible.to_string().into(),
                    c.collisions.to_string().into(),
                    c.arrived.to_string().into(),
                    c.stalled.to_string().into(),
                    c.timed_out.to_string().into(),
                    gap_cell(
                        format!("{} of {}", c.succeeded, c.runs),
                        claim.is_some_and(|(_, _, g)| g),
                    ),
                    claim
                        .map_or(
                            if c.controller == "plain" {
                                "not shown (Fig. 4a: one plain run, infeasible)".into()
                            } else {
                                "-".into()
                            },
                            |(p, _, _)| {
                                if c.controller == "learned" {
                                    p.to_owned()
                                } else {
                                    format!("(ours; the claim: {p})")
                                }
                            },
                        )
                        .into(),
                    claim.map_or(cell("-", "v-none"), |(_, v, _)| verdict_cell(Some(v))),
                ]
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(min_clearance: f64) -> RunRow {
        RunRow {
            scenario: "s".into(),
            controller: "learned".into(),
            features: "relative".into(),
            case: "a".into(),
            seed: 0,
            outcome: Outcome::Arrived,
            infeasible_at: None,
            stalled_at: None,
            min_clearance,
            arrival_time: Some(10.0),
            final_distance: 0.5,
        }
    }

    /// A run that touches a barrier (clearance exactly 0) is clear; any
    /// negative clearance, however small, is a collision.
    #[test]
    fn any_negative_clearance_is_a_collision() {
        let c = &summarize(&[run(0.0), run(-1e-15)])[0];
        assert_eq!((c.runs, c.collisions, c.succeeded), (2, 1, 1));
    }
}
