//! The overtaking closed loop (paper §V-B, Fig. "av"; `docs/method.md`,
//! sections 7 and 9): the generic simulator with the other car always
//! active, the run's report, `trajectory.csv` and the figures (snapshots at
//! the paper's times, controls).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::core::plant::Learned;
use crate::core::simulate::{
    AllActive, ClosedLoop, RunSpec, SimError, Step, Trajectory, simulate, trajectory_csv,
};
use crate::io::{create_dir, write_atomic};
use crate::plot::{Car, PlotError, RoadSnapshot, Series, TimeFigure, TimePanel};
use crate::systems::car::features::MovingDisk;
use crate::systems::car::plant::CarPlant;
use crate::systems::car::rows::ConstantVelocity;
use crate::systems::car::scenario::DrivingScenario;
use crate::systems::unicycle::Unicycle;

/// Outcome of one overtaking run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OvertakingReport {
    /// How the run ended, in the vocabulary of every `summary.json`
    /// ([`crate::core::simulate::Outcome`]).
    pub outcome: crate::core::simulate::Outcome,
    /// Whether the learned constraint was in the QP.
    pub learned: bool,
    /// Every QP up to `t_f` feasible.
    pub all_feasible: bool,
    /// Time of the first infeasible QP.
    pub infeasible_at: Option<f64>,
    /// QPs solved.
    pub steps: usize,
    /// `min_t (||p - o|| - r)`.
    pub min_clearance: f64,
    /// Smallest distance of the ego centre band to the road edges (>= 0: on the road).
    pub min_edge_margin: f64,
    /// The ego leads the other car by at least `pass_margin` at the end.
    pub passed: bool,
    /// Final speed.
    pub final_speed: f64,
    /// Final lateral position.
    pub final_y: f64,
    /// Steps with some learned row relaxed (`H < 0`).
    pub relaxed_steps: usize,
    /// Steps whose learned rows were all relaxed because the QP with them was
    /// infeasible ([`crate::systems::car::scenario::DrivingGains::relax_on_conflict`]).
    pub conflict_steps: usize,
    /// Minimum speed.
    pub min_speed: f64,
}

impl OvertakingReport {
    /// Overtook: every QP feasible, never inside the disk, on the road,
    /// passed, back to `v_desired` (within 0.1).
    pub fn succeeded(&self, v_desired: f64) -> bool {
        self.all_feasible
            && self.min_clearance >= -crate::systems::unicycle::run::COLLISION_TOLERANCE
            && self.min_edge_margin >= 0.0
            && self.passed
            && (self.final_speed - v_desired).abs() < 0.1
    }

    /// A one-line summary.
    pub fn summary(&self) -> String {
        format!(
            "{}: {}: {} | min clearance {:.3} m | min edge margin {:.3} m | passed {} | final v {:.3} m/s, y {:.3} m | min v {:.2} | relaxed steps {} | relaxed on conflict {}",
            if self.learned {
                "with learned row"
            } else {
                "plain CBF-QP"
            },
            self.outcome.name(),
            match self.infeasible_at {
                Some(t) => format!("QP infeasible at t = {t:.1} s"),
                None => format!("all {} QPs feasible", self.steps),
            },
            self.min_clearance,
            self.min_edge_margin,
            self.passed,
            self.final_speed,
            self.final_y,
            self.min_speed,
            self.relaxed_steps,
            self.conflict_steps
        )
    }
}

/// The other car of the scenario.
pub fn other_car(scenario: &DrivingScenario) -> MovingDisk {
    MovingDisk {
        motion: ConstantVelocity {
            start: scenario.other.start,
            velocity: scenario.other.velocity,
        },
        safe_distance: scenario.other.safe_distance,
    }
}

/// Simulates the scenario (with the learned `surfaces`, if any); stops at
/// `t_f` or at the first infeasible QP.
pub fn simulate_overtaking(
    scenario: &DrivingScenario,
    surfaces: Option<&[crate::core::learned::Hypersurface]>,
) -> Result<(Trajectory<4, 2>, OvertakingReport), SimError> {
    let plant = CarPlant::new(scenario, true);
    let obstacles = [other_car(scenario)];
    let learned = surfaces.map(|s| Learned {
        features: scenario.training.features,
        surfaces: s.to_vec(),
    });
    let traj = simulate(
        &plant,
        &RunSpec {
            start: scenario.ego.start,
            goal: (),
            t_f: scenario.t_f,
            arrival_radius: 0.0,
        },
        &obstacles,
        &[learned.as_ref()],
        &mut AllActive,
        &|_| None,
        &ClosedLoop::new(scenario.closed_loop.controller),
    )?;
    let report = report_of(scenario, &traj, surfaces.is_some());
    Ok((traj, report))
}

/// The report of a run.
fn report_of(
    scenario: &DrivingScenario,
    traj: &Trajectory<4, 2>,
    learned: bool,
) -> OvertakingReport {
    let other = other_car(scenario);
    let (lo, hi) = scenario.road.ego_band();
    let last = traj.steps.last();
    let states = traj.steps.iter().map(|s| s.state);
    let feasible = traj.infeasible_at.is_none();
    OvertakingReport {
        outcome: traj.outcome(),
        learned,
        all_feasible: feasible,
        infeasible_at: traj.infeasible_at,
        steps: traj.steps.iter().filter(|s| s.control.is_some()).count() + usize::from(!feasible),
        min_clearance: traj.min_clearance,
        min_edge_margin: states
            .clone()
            .map(|s| (s[1] - lo).min(hi - s[1]))
            .fold(f64::INFINITY, f64::min),
        // A run cut short passed nothing.
        passed: feasible
            && last.is_some_and(|s| {
                s.state[0] - other.at(s.t).p[0] >= scenario.lane_change.pass_margin
            }),
        final_speed: last.map_or(f64::NAN, |s| s.state[3]),
        final_y: last.map_or(f64::NAN, |s| s.state[1]),
        relaxed_steps: traj.relaxed_steps(),
        conflict_steps: traj.conflict_steps(),
        min_speed: states.map(|s| s[3]).fold(f64::INFINITY, f64::min),
    }
}

/// `trajectory.csv`: `t,x,y,theta,v,u1,u2,status,active,binding,ox,oy` (the
/// other car's position).
pub fn overtaking_csv(scenario: &DrivingScenario, traj: &Trajectory<4, 2>) -> String {
    let other = other_car(scenario);
    trajectory_csv(&Unicycle, traj, &["ox", "oy"], &|s: &Step<4, 2>| {
        other.at(s.t).p.to_vec()
    })
}

/// The files [`run_overtaking`] writes into its folder.
pub const OVERTAKING_FILES: [&str; 3] = ["trajectory.csv", "snapshots.svg", "controls.svg"];

/// Runs the scenario and writes [`OVERTAKING_FILES`] (`trajectory.csv`,
/// `snapshots.svg`, `controls.svg`) to `out_dir`.
pub fn run_overtaking(
    scenario: &DrivingScenario,
    surfaces: Option<&[crate::core::learned::Hypersurface]>,
    out_dir: &Path,
) -> Result<OvertakingReport, CarRunError> {
    let (traj, report) = simulate_overtaking(scenario, surfaces)?;
    write_overtaking(scenario, &traj, surfaces.is_some(), out_dir)?;
    Ok(report)
}

/// Writes [`OVERTAKING_FILES`] of the run `traj` (with learned rows when
/// `learned`) to `out_dir`.
pub fn write_overtaking(
    scenario: &DrivingScenario,
    traj: &Trajectory<4, 2>,
    learned: bool,
    out_dir: &Path,
) -> Result<(), CarRunError> {
    create_dir(out_dir)?;
    let [csv_file, snapshots_file, controls_file] = OVERTAKING_FILES;
    write_atomic(
        &out_dir.join(csv_file),
        overtaking_csv(scenario, traj).as_bytes(),
    )?;
    let title = match learned {
        true => format!(
            "{} (learned feasibility constraint, {} features)",
            scenario.name,
            scenario.training.features.key()
        ),
        false => format!("{} (plain CBF-QP)", scenario.name),
    };
    let svg = snapshots_svg(scenario, traj, &title)?;
    write_atomic(&out_dir.join(snapshots_file), svg.as_bytes())?;
    let svg = controls_svg(scenario, traj, &title)?;
    write_atomic(&out_dir.join(controls_file), svg.as_bytes())?;
    Ok(())
}

/// Errors of an overtaking run with its files.
#[derive(Debug, thiserror::Error)]
pub enum CarRunError {
    /// The simulation stopped.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A figure could not be drawn.
    #[error("plot: {0}")]
    Plot(#[from] PlotError),
    /// File output failed.
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
}

/// Road shown beyond the two cars in each snapshot panel (m).
const SNAPSHOT_MARGIN: f64 = 25.0;

/// Snapshots of the road at the scenario's times (the paper's Fig. "av"),
/// every panel the same length of road (one scale).
/// When the run ends before a snapshot time (an infeasible QP stops it), its
/// last state gets one panel, marked as the end, and every later time a
/// panel that says the run had ended, instead of repeating the last frame.
pub fn snapshots_svg(
    scenario: &DrivingScenario,
    traj: &Trajectory<4, 2>,
    title: &str,
) -> Result<String, PlotError> {
    let other = other_car(scenario);
    let road = &scenario.road;
    let lane_lines: Vec<f64> = (1..road.lanes)
        .map(|i| road.right_edge + i as f64 * road.lane_width)
        .collect();
    let steps = &traj.steps;
    let why = match traj.infeasible_at {
        Some(_) => "QP infeasible",
        None => "the final time",
    };
    // Every panel spans the same length of road (the widest the snapshots
    // need, 25 m beyond both cars), centred between the cars, so that all
    // share one scale and gaps compare across panels.
    let shown: Vec<usize> = scenario
        .snapshots
        .iter()
        .filter_map(|&ts| steps.iter().rposition(|st| st.t <= ts + 1e-9))
        .collect();
    let span = shown
        .iter()
        .map(|&k| (steps[k].state[0] - other.at(steps[k].t).p[0]).abs())
        .fold(0.0, f64::max)
        + 2.0 * SNAPSHOT_MARGIN;
    let frame = |k: usize, note: Option<String>| {
        let st = &steps[k];
        let op = other.at(st.t).p;
        let mid = 0.5 * (st.state[0] + op[0]);
        RoadSnapshot {
            time: st.t,
            lane_lines: lane_lines.clone(),
            road_edges: (road.right_edge, road.left_edge()),
            x_range: (mid - 0.5 * span, mid + 0.5 * span),
            cars: vec![
                Car {
                    x: st.state[0],
                    y: st.state[1],
                    heading: st.state[2],
                    length: scenario.ego.length,
                    width: scenario.ego.width,
                    disk_radius: None,
                    label: "ego".into(),
                },
                Car {
                    x: op[0],
                    y: op[1],
                    heading: scenario.other.velocity[1].atan2(scenario.other.velocity[0]),
                    length: scenario.other.length,
                    width: scenario.other.width,
                    disk_radius: Some(scenario.other.disk_radius),
                    label: "other".into(),
                },
            ],
            ego_path: steps[..=k]
                .iter()
                .map(|p| (p.state[0], p.state[1]))
                .collect(),
            note,
        }
    };
    let mut snaps: Vec<RoadSnapshot> = Vec::new();
    let mut ended = false;
    for &ts in &scenario.snapshots {
        let Some(k) = steps.iter().rposition(|st| st.t <= ts + 1e-9) else {
            continue;
        };
        let t_end = steps[k].t;
        if t_end >= ts - 1e-6 {
            snaps.push(frame(k, None));
            continue;
        }
        if !ended {
            ended = true;
            snaps.push(frame(k, Some(format!("the run's last state ({why})"))));
        }
        let x_range = snaps.last().map_or((0.0, 100.0), |s| s.x_range);
        snaps.push(RoadSnapshot {
            time: ts,
            lane_lines: lane_lines.clone(),
            road_edges: (road.right_edge, road.left_edge()),
            x_range,
            cars: Vec::new(),
            ego_path: Vec::new(),
            note: Some(format!(
                "no frame at t = {} s: the run ended at t = {t_end:.1} s ({why})",
                fmt_time(ts)
            )),
        });
    }
    crate::plot::road_snapshots_svg(title, &snaps)
}

/// `7` for 7.0, `4.6` otherwise.
fn fmt_time(t: f64) -> String {
    if (t - t.round()).abs() < 1e-9 {
        format!("{t:.0}")
    } else {
        format!("{t:.1}")
    }
}

/// Controls, speed and lateral position against time with their bounds; a
/// run cut short by an infeasible QP ends in a red cross on its last control.
pub fn controls_svg(
    scenario: &DrivingScenario,
    traj: &Trajectory<4, 2>,
    title: &str,
) -> Result<String, PlotError> {
    let with_u: Vec<&Step<4, 2>> = traj.steps.iter().filter(|s| s.control.is_some()).collect();
    let t: Vec<f64> = with_u.iter().map(|s| s.t).collect();
    let end = traj
        .infeasible_at
        .and(t.last())
        .map(|&t| (crate::plot::RunEnd::Infeasible, t));
    let series = |label: &str, f: &dyn Fn(&Step<4, 2>) -> f64| Series {
        label: label.into(),
        t: t.clone(),
        y: with_u.iter().map(|s| f(s)).collect(),
        end,
        ..Default::default()
    };
    let lim = scenario.limits;
    let fig = TimeFigure {
        title: format!("{title}: controls"),
        x_label: "t [s]".into(),
        panels: vec![
            TimePanel {
                y_label: "u1 [rad/s]".into(),
                series: vec![series("u1", &|s| s.control.map_or(0.0, |u| u[0]))],
                bounds: Some((-lim.u1_max, lim.u1_max)),
                ..Default::default()
            },
            TimePanel {
                y_label: "u2 [m/s²]".into(),
                series: vec![series("u2", &|s| s.control.map_or(0.0, |u| u[1]))],
                bounds: Some((-lim.u2_max, lim.u2_max)),
                ..Default::default()
            },
            TimePanel {
                y_label: "v [m/s]".into(),
                series: vec![series("v", &|s| s.state[3])],
                bounds: Some((lim.v_min, lim.v_max)),
                y_range: Some(speed_range(&with_u, lim.v_min, lim.v_max)),
            },
            TimePanel {
                y_label: "y [m]".into(),
                series: vec![series("y", &|s| s.state[1])],
                bounds: Some(scenario.road.ego_band()),
                ..Default::default()
            },
        ],
        ..Default::default()
    };
    crate::plot::time_svg(&fig)
}

/// The speed axis of [`controls_svg`]: the run's speeds and both bounds
/// when they are close (a tenth of `v_max` apart at most), else the speeds and
/// the nearer bound only, so that a speed change of a few m/s near `v_max`
/// stays visible; at least 1 m/s tall, padded by 8 %.
fn speed_range(steps: &[&Step<4, 2>], v_min: f64, v_max: f64) -> (f64, f64) {
    let (lo, hi) = steps
        .iter()
        .map(|s| s.state[3])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo > hi {
        return (v_min, v_max);
    }
    let reach = 0.1 * v_max.abs().max(1.0);
    let lo = if lo - v_min <= reach { v_min } else { lo };
    let hi = if v_max - hi <= reach { v_max } else { hi };
    let (lo, hi) = if hi - lo < 1.0 {
        let mid = 0.5 * (lo + hi);
        (mid - 0.5, mid + 0.5)
    } else {
        (lo, hi)
    };
    let pad = 0.08 * (hi - lo);
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod closed_loop_tests {
    use super::*;
    use crate::learn::train;
    use crate::systems::car::learning::{CarLearning, car_model_file};

    /// Without the learned row the QP goes infeasible; with it (trained from seed 1) the ego
    /// overtakes: every QP feasible, never inside the disk, on the road, back to 28 m/s.
    #[test]
    fn learned_row_makes_overtaking_feasible() {
        let sc = DrivingScenario::load("overtaking").unwrap();
        let (_, plain) = simulate_overtaking(&sc, None).unwrap();
        assert!(plain.infeasible_at.is_some(), "{}", plain.summary());
        let learn = sc.training.learn_settings();
        let trained = train(&CarLearning::new(&sc), &learn, 1, &|_, _, _| {}).unwrap();
        let model = car_model_file(&sc, &learn, &trained, 1);
        let json = model.to_json().unwrap();
        let model = crate::systems::car::learning::CarModel::from_json(&json, "mem").unwrap();
        let (_, learned) = simulate_overtaking(&sc, Some(&model.hypersurfaces())).unwrap();
        assert!(learned.succeeded(sc.ego.v_desired), "{}", learned.summary());
        assert!(
            learned.all_feasible && learned.min_clearance >= 0.0 && learned.min_edge_margin >= 0.0
        );
    }
}
