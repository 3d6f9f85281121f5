//! Closed-loop simulation (paper §II: one QP per zero-order-hold interval;
//! SPEC §2, §6, §9 "closed loop").
//!
//! Each step: sense (SPEC §6), build the QP from the active obstacles (and the
//! learned rows of their types), solve, apply the control for `dt` with the
//! exact robot step. The run stops at `t_f` or at the first infeasible QP.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use crate::controller::{
    ActiveDisk, ActiveLearned, ControlError, ControllerSettings, FeatureMap, QpOutcome, Quadratic4,
    RobotController,
};
use crate::scenario::Scenario;
use crate::sensor::{disk_in_sector, draw_range};
use crate::system::{RobotControl, RobotState, unicycle_exact_step};

/// A learned hypersurface attached to an obstacle type (by index in `Scenario::types`).
#[derive(Clone, Debug, PartialEq)]
pub struct TypeConstraint {
    /// Index of the type it applies to.
    pub type_index: usize,
    /// The hypersurfaces whose rows enter the QP for every active obstacle of the type.
    pub surfaces: Vec<Quadratic4>,
    /// Their features.
    pub features: FeatureMap,
}

/// What to simulate.
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// Start state.
    pub start: RobotState,
    /// Destination.
    pub destination: [f64; 2],
    /// Sensor seed.
    pub seed: u64,
    /// Drop the control box.
    pub relax_bounds: bool,
}

/// One recorded step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// Time at the start of the step.
    pub t: f64,
    /// State at `t`.
    pub state: RobotState,
    /// Control applied over `[t, t + dt)`; `None` on the infeasible step.
    pub control: Option<RobotControl>,
    /// Indices of the obstacles whose rows were in this step's QP.
    pub active: Vec<usize>,
}

/// A finished run.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Recorded steps; the last one is at `t_f` (no control) or infeasible.
    pub steps: Vec<Step>,
    /// Time of the first infeasible QP, if any.
    pub infeasible_at: Option<f64>,
    /// `min_t (||p - o|| - r)` over every disk of every obstacle.
    pub min_clearance: f64,
    /// First time within `arrival_radius` of the destination.
    pub arrival_time: Option<f64>,
    /// Distance to the destination at the last recorded state.
    pub final_distance: f64,
    /// Obstacles sensed during the run.
    pub sensed: Vec<bool>,
    /// Destination.
    pub destination: [f64; 2],
}

impl Trajectory {
    /// Every QP feasible, min clearance >= 0 and arrived by `t_f` (SPEC §9).
    pub fn succeeded(&self) -> bool {
        self.infeasible_at.is_none() && self.min_clearance >= 0.0 && self.arrival_time.is_some()
    }

    /// The one-line summary printed by `simulate`.
    pub fn summary(&self) -> String {
        let feas = match self.infeasible_at {
            None => "feasible to the end".to_owned(),
            Some(t) => format!("QP infeasible at t = {t:.1} s"),
        };
        let arrival = match self.arrival_time {
            Some(t) => format!("arrived at t = {t:.1} s"),
            None => "did not arrive".to_owned(),
        };
        format!(
            "{feas}; min clearance {:.3} m; distance to destination {:.3} m; {arrival}",
            self.min_clearance, self.final_distance
        )
    }
}

/// Errors that stop a simulation.
#[derive(Debug, Error)]
pub enum SimError {
    /// The controller could not build or solve a step.
    #[error("at t = {t:.2} s: {source}")]
    Control {
        /// Time of the step.
        t: f64,
        /// Cause.
        source: ControlError,
    },
    /// The state left the finite numbers.
    #[error("state became non-finite at t = {0:.2} s")]
    NonFinite(f64),
    /// A learned constraint refers to a type the scenario lacks.
    #[error("learned constraint for type index {0}, but the scenario has {1} types")]
    BadType(usize, usize),
}

/// Simulates `scenario` with the learned `constraints` from `spec`.
pub fn simulate(
    scenario: &Scenario,
    constraints: &[TypeConstraint],
    spec: &RunSpec,
) -> Result<Trajectory, SimError> {
    let settings = scenario.closed_loop_settings(spec.relax_bounds);
    simulate_with_settings(scenario, constraints, spec, settings)
}

/// [`simulate`] with explicit controller settings (gains, limits, optional rows) in
/// place of the scenario's; `spec.relax_bounds` is ignored in favour of `settings`.
pub fn simulate_with_settings(
    scenario: &Scenario,
    constraints: &[TypeConstraint],
    spec: &RunSpec,
    settings: ControllerSettings,
) -> Result<Trajectory, SimError> {
    for c in constraints {
        if c.type_index >= scenario.types.len() {
            return Err(SimError::BadType(c.type_index, scenario.types.len()));
        }
    }
    let n_obs = scenario.obstacles.len();
    let disks_of: Vec<Vec<ActiveDisk>> = (0..n_obs).map(|i| scenario.obstacle_disks(i)).collect();
    let type_of: Vec<usize> = scenario
        .obstacles
        .iter()
        .map(|o| scenario.type_index(&o.type_name).unwrap_or(0))
        .collect();
    let max_rows = disks_of.iter().map(Vec::len).sum::<usize>()
        + n_obs * constraints.iter().map(|c| c.surfaces.len()).sum::<usize>();
    let mut controller = RobotController::new(settings, max_rows);
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let sensor = scenario.sensor;
    let mut sensed = vec![false; n_obs];
    let mut state = spec.start;
    let steps_total = (scenario.t_f / scenario.dt).round() as usize;
    let mut steps = Vec::with_capacity(steps_total + 1);
    let mut min_clearance = f64::INFINITY;
    let mut arrival_time = None;
    let mut infeasible_at = None;
    let mut active_disks = Vec::new();
    let dist_to_dest =
        |s: &RobotState| (s[0] - spec.destination[0]).hypot(s[1] - spec.destination[1]);
    for k in 0..=steps_total {
        let t = k as f64 * scenario.dt;
        if !state.iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFinite(t));
        }
        for disks in &disks_of {
            for d in disks {
                let clearance = (state[0] - d.center[0]).hypot(state[1] - d.center[1]) - d.radius;
                min_clearance = min_clearance.min(clearance);
            }
        }
        if arrival_time.is_none() && dist_to_dest(&state) <= scenario.arrival_radius {
            arrival_time = Some(t);
        }
        if k == steps_total {
            steps.push(Step {
                t,
                state,
                control: None,
                active: active_list(&sensed),
            });
            break;
        }
        let range = draw_range(&sensor, &mut rng);
        for (i, disks) in disks_of.iter().enumerate() {
            if !sensed[i]
                && disks.iter().any(|d| {
                    disk_in_sector(
                        d.center,
                        d.radius - sensor.margin,
                        [state[0], state[1]],
                        state[2],
                        sensor.half_angle,
                        range,
                    )
                })
            {
                sensed[i] = true;
            }
        }
        active_disks.clear();
        let mut learned = Vec::new();
        for i in 0..n_obs {
            if sensed[i] {
                active_disks.extend_from_slice(&disks_of[i]);
                for c in constraints.iter().filter(|c| c.type_index == type_of[i]) {
                    for h in &c.surfaces {
                        learned.push(ActiveLearned {
                            h,
                            features: c.features,
                            reference: scenario.obstacles[i].at,
                        });
                    }
                }
            }
        }
        let outcome = controller
            .solve(&state, spec.destination, &active_disks, &learned)
            .map_err(|source| SimError::Control { t, source })?;
        match outcome {
            QpOutcome::Feasible { u, .. } => {
                steps.push(Step {
                    t,
                    state,
                    control: Some(u),
                    active: active_list(&sensed),
                });
                state = unicycle_exact_step(&state, &u, scenario.dt);
            }
            QpOutcome::Infeasible => {
                steps.push(Step {
                    t,
                    state,
                    control: None,
                    active: active_list(&sensed),
                });
                infeasible_at = Some(t);
                break;
            }
        }
    }
    let final_distance = steps
        .last()
        .map(|s| dist_to_dest(&s.state))
        .unwrap_or(f64::NAN);
    Ok(Trajectory {
        steps,
        infeasible_at,
        min_clearance,
        arrival_time,
        final_distance,
        sensed,
        destination: spec.destination,
    })
}

fn active_list(sensed: &[bool]) -> Vec<usize> {
    sensed
        .iter()
        .enumerate()
        .filter_map(|(i, &s)| s.then_some(i))
        .collect()
}

/// The trajectory as CSV with header `t,x,y,theta,v,u1,u2,status,active`.
pub fn trajectory_csv(traj: &Trajectory) -> String {
    let mut out = String::from("t,x,y,theta,v,u1,u2,status,active\n");
    let last = traj.steps.len().saturating_sub(1);
    for (k, s) in traj.steps.iter().enumerate() {
        let (u1, u2) = match s.control {
            Some(u) => (format!("{}", u[0]), format!("{}", u[1])),
            None => (String::new(), String::new()),
        };
        let status = if k == last && traj.infeasible_at.is_some() {
            "infeasible"
        } else {
            "ok"
        };
        let active: Vec<String> = s.active.iter().map(usize::to_string).collect();
        out.push_str(&format!(
            "{},{},{},{},{},{u1},{u2},{status},{}\n",
            (s.t * 1e9).round() / 1e9,
            s.state[0],
            s.state[1],
            s.state[2],
            s.state[3],
            active.join(";")
        ));
    }
    out
}
