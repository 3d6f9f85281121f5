//! Figures of robot runs and training data (paper Figs. 4–7), built from
//! library results and drawn by [`crate::plot`] as SVG strings.
//!
//! Every run ends in the marker of its outcome ([`RunEnd`]): arrived, QP
//! infeasible, stalled or timed out. A run that arrived is drawn only up to
//! its arrival (after it the robot circles the destination until `t_f`), and
//! so are its controls; after a stall the controls are drawn light grey.

use crate::core::learned::Hypersurface;
use crate::core::simulate::Outcome;
use crate::plot::{
    Boundary, Disk, MapCase, MapRun, PlotError, RunEnd, RunMap, ScatterFigure, Series, TimeFigure,
    TimePanel, zero_contour,
};
use crate::systems::unicycle::learning::RobotLearning;
use crate::systems::unicycle::rows::ActiveDisk;
use crate::systems::unicycle::run::RobotRun;
use crate::systems::unicycle::scenario::Scenario;

/// The obstacles of a scenario, marked sensed where `sensed[i]`.
pub fn scenario_disks(scenario: &Scenario, sensed: &[bool]) -> Vec<Disk> {
    let mut out = Vec::new();
    for (i, o) in scenario.obstacles.iter().enumerate() {
        let disks = scenario.obstacle_disks(i);
        let many = disks.len() > 1;
        for (k, d) in disks.iter().enumerate() {
            out.push(Disk {
                x: d.center[0],
                y: d.center[1],
                safe_radius: d.radius,
                physical_radius: (d.radius - scenario.sensor.margin).max(0.0),
                sensed: sensed.get(i).copied().unwrap_or(false),
                label: if many {
                    format!("{}{}", o.label, k + 1)
                } else {
                    o.label.clone()
                },
            });
        }
    }
    out
}

/// A labelled run for a map figure.
pub struct LabelledRun<'a> {
    /// Legend label (the case name).
    pub label: String,
    /// The run.
    pub trajectory: &'a RobotRun,
}

/// The runs of one controller, labelled by case, for [`comparison_map_svg`].
pub struct ControllerRuns<'a> {
    /// Controller name (legend).
    pub name: String,
    /// Its runs; runs of different controllers with the same label are one case.
    pub runs: Vec<LabelledRun<'a>>,
}

/// How `run` ended and the index of the step the marker goes on (arrival:
/// the first step within the arrival radius; stall: the step at `stalled_at`;
/// otherwise the last step). `None` without steps or a goal position.
pub fn run_end(run: &RobotRun) -> Option<(RunEnd, usize)> {
    let steps = &run.steps;
    let last = steps.len().checked_sub(1)?;
    let at = |t: f64| steps.partition_point(|s| s.t < t - 1e-9).min(last);
    Some(match run.outcome() {
        Outcome::Arrived => (
            RunEnd::Arrived,
            at(run.arrival_time.unwrap_or(f64::INFINITY)),
        ),
        Outcome::Infeasible => (RunEnd::Infeasible, last),
        Outcome::Stalled => (RunEnd::Stalled, at(run.stalled_at.unwrap_or(f64::INFINITY))),
        Outcome::TimedOut => (RunEnd::TimedOut, last),
        Outcome::Completed => return None,
    })
}

/// Positions to draw: up to the arrival for a run that arrived, all otherwise.
fn drawn_points(run: &RobotRun) -> Vec<(f64, f64)> {
    let n = match run_end(run) {
        Some((RunEnd::Arrived, k)) => k + 1,
        _ => run.steps.len(),
    };
    run.steps[..n]
        .iter()
        .map(|s| (s.state[0], s.state[1]))
        .collect()
}

fn map_run(controller: usize, case: usize, run: &RobotRun) -> MapRun {
    MapRun {
        controller,
        case,
        points: drawn_points(run),
        end: run_end(run).map(|(e, k)| (e, (run.steps[k].state[0], run.steps[k].state[1]))),
    }
}

fn map_case(label: &str, run: &RobotRun) -> MapCase {
    MapCase {
        label: label.to_owned(),
        start: run
            .steps
            .first()
            .map(|s| (s.state[0], s.state[1], s.state[2])),
        destination: Some((run.destination[0], run.destination[1])),
    }
}

/// Obstacles sensed in any of `runs`.
fn sensed_disks<'a>(scenario: &Scenario, runs: impl Iterator<Item = &'a RobotRun>) -> Vec<Disk> {
    let mut sensed = vec![false; scenario.obstacles.len()];
    for r in runs {
        for (s, t) in sensed.iter_mut().zip(&r.sensed) {
            *s |= *t;
        }
    }
    scenario_disks(scenario, &sensed)
}

/// Map of one controller's runs, one colour per run (case): obstacles (safe
/// and physical radii, sensed ones marked), paths, start and destination
/// markers labelled by case, and each run's end marker.
pub fn runs_map_svg(
    scenario: &Scenario,
    title: &str,
    runs: &[LabelledRun<'_>],
) -> Result<String, PlotError> {
    crate::plot::run_map_svg(&RunMap {
        title: title.to_owned(),
        disks: sensed_disks(scenario, runs.iter().map(|r| r.trajectory)),
        controllers: vec![String::new()],
        cases: runs
            .iter()
            .map(|r| map_case(&r.label, r.trajectory))
            .collect(),
        runs: runs
            .iter()
            .enumerate()
            .map(|(k, r)| map_run(0, k, r.trajectory))
            .collect(),
        bounds: None,
    })
}

/// Map of several controllers on the same cases: one colour per controller,
/// one line style per case (cases matched by label, in order of first
/// appearance), start and destination markers labelled by case, and each
/// run's end marker. With one case, the case label is not written (the
/// caption names it).
pub fn comparison_map_svg(
    scenario: &Scenario,
    title: &str,
    controllers: &[ControllerRuns<'_>],
) -> Result<String, PlotError> {
    let mut cases: Vec<MapCase> = Vec::new();
    let mut runs = Vec::new();
    for (c, ctl) in controllers.iter().enumerate() {
        for r in &ctl.runs {
            let k = match cases.iter().position(|m| m.label == r.label) {
                Some(k) => k,
                None => {
                    cases.push(map_case(&r.label, r.trajectory));
                    cases.len() - 1
                }
            };
            runs.push(map_run(c, k, r.trajectory));
        }
    }
    if cases.len() == 1 {
        cases[0].label.clear();
    }
    crate::plot::run_map_svg(&RunMap {
        title: title.to_owned(),
        disks: sensed_disks(
            scenario,
            controllers
                .iter()
                .flat_map(|c| c.runs.iter().map(|r| r.trajectory)),
        ),
        controllers: controllers.iter().map(|c| c.name.clone()).collect(),
        cases,
        runs,
        bounds: None,
    })
}

/// `u1` and `u2` against time with their bounds, one series per run, each
/// drawn until its arrival (or to its end) with its end marker; after a stall
/// the series is light grey. With `relaxed` the title says the bounds were
/// dropped (the dashed lines are the bounds the run would violate).
pub fn controls_svg(
    scenario: &Scenario,
    title: &str,
    runs: &[LabelledRun<'_>],
    relaxed: bool,
) -> Result<String, PlotError> {
    let series = |k: usize| -> Vec<Series> {
        runs.iter()
            .map(|r| {
                let run = r.trajectory;
                let end = run_end(run);
                let n = match end {
                    Some((RunEnd::Arrived, i)) => i + 1,
                    _ => run.steps.len(),
                };
                let (t, y): (Vec<f64>, Vec<f64>) = run.steps[..n]
                    .iter()
                    .filter_map(|s| s.control.map(|u| (s.t, u[k])))
                    .unzip();
                // On the last control of an infeasible or timed-out run.
                let end = end.and_then(|(e, i)| match e {
                    RunEnd::Infeasible | RunEnd::TimedOut => t.last().map(|&t| (e, t)),
                    _ => Some((e, run.steps[i].t)),
                });
                Series {
                    label: r.label.clone(),
                    t,
                    y,
                    end,
                    faded_after: run.stalled_at.filter(|_| run.arrival_time.is_none()),
                    ..Default::default()
                }
            })
            .collect()
    };
    let lim = scenario.limits;
    let bounds = |b: f64| Some((-b, b));
    crate::plot::time_svg(&TimeFigure {
        title: if relaxed {
            format!("{title} (control bounds relaxed)")
        } else {
            title.to_owned()
        },
        x_label: "t [s]".into(),
        panels: vec![
            TimePanel {
                y_label: "u1 [rad/s]".into(),
                series: series(0),
                bounds: bounds(lim.u1_max),
                y_range: None,
            },
            TimePanel {
                y_label: "u2 [m/s²]".into(),
                series: series(1),
                bounds: bounds(lim.u2_max),
                y_range: None,
            },
        ],
        faded_label: "after the stall".into(),
    })
}

/// Training samples of one iteration in the x–y plane (paper Fig. 5), with the type's disks.
pub fn training_scatter_svg(
    title: &str,
    reference: [f64; 2],
    disks: &[ActiveDisk],
    margin: f64,
    samples: &[([f64; 4], i8)],
) -> Result<String, PlotError> {
    crate::plot::scatter_svg(&scatter_figure(title, reference, disks, margin, samples))
}

fn scatter_figure(
    title: &str,
    reference: [f64; 2],
    disks: &[ActiveDisk],
    margin: f64,
    samples: &[([f64; 4], i8)],
) -> ScatterFigure {
    ScatterFigure {
        title: title.to_owned(),
        points: samples
            .iter()
            .filter(|(_, l)| *l != 0)
            .map(|(z, l)| (z[0] + reference[0], z[1] + reference[1], *l))
            .collect(),
        disks: disks
            .iter()
            .map(|d| Disk {
                x: d.center[0],
                y: d.center[1],
                safe_radius: d.radius,
                physical_radius: (d.radius - margin).max(0.0),
                sensed: false,
                label: String::new(),
            })
            .collect(),
        boundary: None,
    }
}

/// [`training_scatter_svg`] with the boundary `H = 0` of `surfaces` (the
/// smallest `H_k`, every `H_k >= 0` being the admitted set) on the slice of
/// heading `theta` and speed `v`, drawn outside the safe disks with ticks on
/// the `H < 0` side.
pub fn training_scatter_with_boundary_svg(
    title: &str,
    setting: &RobotLearning,
    margin: f64,
    samples: &[([f64; 4], i8)],
    surfaces: &[Hypersurface],
    (theta, v): (f64, f64),
    label: &str,
) -> Result<String, PlotError> {
    let mut fig = scatter_figure(title, setting.reference, setting.disks(), margin, samples);
    // The region the scatter shows (samples and disks), a little enlarged.
    let (mut x, mut y) = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    let mut add = |p: (f64, f64)| {
        x = (x.0.min(p.0), x.1.max(p.0));
        y = (y.0.min(p.1), y.1.max(p.1));
    };
    fig.points.iter().for_each(|p| add((p.0, p.1)));
    for d in setting.disks() {
        add((d.center[0] - d.radius, d.center[1] - d.radius));
        add((d.center[0] + d.radius, d.center[1] + d.radius));
    }
    if x.0 > x.1 || surfaces.is_empty() {
        return crate::plot::scatter_svg(&fig);
    }
    let pad = 0.1 * (x.1 - x.0).max(y.1 - y.0);
    let (x, y) = ((x.0 - pad, x.1 + pad), (y.0 - pad, y.1 + pad));
    let obstacle = setting.obstacle();
    let mut z = [0.0; crate::core::learned::MAX_FEATURES];
    let h = |px: f64, py: f64| {
        setting
            .features
            .features(&[px, py, theta, v], obstacle, &mut z);
        let d = setting.features.dim();
        let v = surfaces
            .iter()
            .map(|s| s.value(&z[..d]))
            .fold(f64::INFINITY, f64::min);
        if v.is_finite() { v } else { 1.0 }
    };
    let h = std::cell::RefCell::new(h);
    let lines = zero_contour(&|px, py| (h.borrow_mut())(px, py), x, y, 160);
    // Inside a safe disk no state is admissible: split the lines there.
    let inside = |p: &(f64, f64)| {
        setting
            .disks()
            .iter()
            .any(|d| (p.0 - d.center[0]).hypot(p.1 - d.center[1]) < d.radius)
    };
    let mut pieces = Vec::new();
    for l in lines {
        let mut cur = Vec::new();
        for p in l {
            if inside(&p) {
                if cur.len() > 1 {
                    pieces.push(std::mem::take(&mut cur));
                }
                cur.clear();
            } else {
                cur.push(p);
            }
        }
        if cur.len() > 1 {
            pieces.push(cur);
        }
    }
    fig.boundary = Some(Boundary {
        label: label.to_owned(),
        lines: pieces,
    });
    crate::plot::scatter_svg(&fig)
}
