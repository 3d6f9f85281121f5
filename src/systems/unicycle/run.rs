//! Closed-loop runs of a robot scenario (paper §V-A; `docs/method.md`,
//! sections 6 and 9): the generic simulator ([`crate::core::simulate`]) with
//! the scenario's obstacles, the sector sensor and the learned constraints
//! attached to obstacle types.

use crate::core::learned::Hypersurface;
use crate::core::plant::Learned;
use crate::core::simulate::{
    ClosedLoop, RunSpec as CoreRunSpec, SimError, Trajectory, simulate as core_simulate,
    trajectory_csv as core_csv,
};
use crate::systems::unicycle::dynamics::{RobotState, Unicycle};
use crate::systems::unicycle::features::RobotFeatures;
use crate::systems::unicycle::plant::{ControllerSettings, RobotPlant};
use crate::systems::unicycle::scenario::Scenario;
use crate::systems::unicycle::sensor::SectorSensor;

/// A collision is a clearance below minus this (m): none is tolerated. The
/// clearance is measured at every eighth of a step (the end of the step
/// included, [`crate::core::closed_loop::ClosedLoop::clearance_points`]), so
/// a run that cuts into a disk between samples counts too
/// (`docs/method.md`, section 2.1).
pub const COLLISION_TOLERANCE: f64 = 0.0;

/// A learned hypersurface set attached to an obstacle type (by index in `Scenario::types`).
#[derive(Clone, Debug, PartialEq)]
pub struct TypeConstraint {
    /// Index of the type it applies to.
    pub type_index: usize,
    /// The hypersurfaces whose rows enter the QP for every active obstacle of the type.
    pub surfaces: Vec<Hypersurface>,
    /// Their features.
    pub features: RobotFeatures,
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

/// A finished robot run: the trajectory and its destination.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotRun {
    /// The trajectory.
    pub trajectory: Trajectory<4, 2>,
    /// The destination of the run.
    pub destination: [f64; 2],
}

impl std::ops::Deref for RobotRun {
    type Target = Trajectory<4, 2>;
    fn deref(&self) -> &Trajectory<4, 2> {
        &self.trajectory
    }
}

impl RobotRun {
    /// Every QP feasible, no collision (clearance `>= -1e-9` m) and arrived by `t_f`.
    pub fn succeeded(&self) -> bool {
        self.trajectory.succeeded(COLLISION_TOLERANCE)
    }

    /// The one-line summary printed by `simulate`.
    pub fn summary(&self) -> String {
        let t = &self.trajectory;
        let feas = match t.infeasible_at {
            None => format!("feasible to the end{}", t.relaxed_note()),
            Some(at) => {
                let blocking: Vec<String> = t.blocking.iter().map(|r| r.to_string()).collect();
                format!(
                    "QP infeasible at t = {at:.1} s (blocked by {})",
                    blocking.join(", ")
                )
            }
        };
        let ending = match (t.arrival_time, t.stalled_at) {
            (Some(at), _) => format!("arrived at t = {at:.1} s"),
            (None, Some(at)) => format!("stalled from t = {at:.1} s"),
            (None, None) => "did not arrive".to_owned(),
        };
        format!(
            "{}: {feas}; min clearance {:.3} m; distance to destination {:.3} m; {ending}",
            t.outcome().name(),
            t.min_clearance,
            t.final_distance
        )
    }
}

/// Simulates `scenario` with the learned `constraints` from `spec`.
pub fn simulate(
    scenario: &Scenario,
    constraints: &[TypeConstraint],
    spec: &RunSpec,
) -> Result<RobotRun, SimError> {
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
) -> Result<RobotRun, SimError> {
    let per_type = learned_per_type(scenario, constraints)?;
    let obstacles = scenario.world_obstacles();
    let learned: Vec<Option<&Learned<RobotFeatures>>> = obstacles
        .iter()
        .map(|o| per_type.get(o.type_index).and_then(Option::as_ref))
        .collect();
    let plant = RobotPlant::new(settings, scenario.dt);
    let mut sensor = SectorSensor::new(scenario.sensor, spec.seed);
    let run = CoreRunSpec {
        start: spec.start,
        goal: spec.destination,
        t_f: scenario.t_f,
        arrival_radius: scenario.arrival_radius,
    };
    let trajectory = core_simulate(
        &plant,
        &run,
        &obstacles,
        &learned,
        &mut sensor,
        &|x| Some(x[3]),
        &ClosedLoop::new(scenario.closed_loop.controller),
    )?;
    Ok(RobotRun {
        trajectory,
        destination: spec.destination,
    })
}

/// One learned constraint per obstacle type of `scenario`: the surfaces of
/// every constraint given for the type, which must share their features.
fn learned_per_type(
    scenario: &Scenario,
    constraints: &[TypeConstraint],
) -> Result<Vec<Option<Learned<RobotFeatures>>>, SimError> {
    let mut per_type: Vec<Option<Learned<RobotFeatures>>> = vec![None; scenario.types.len()];
    for c in constraints {
        let slot = per_type.get_mut(c.type_index).ok_or_else(|| {
            SimError::Settings(format!(
                "learned constraint for type index {}, but the scenario has {} types",
                c.type_index,
                scenario.types.len()
            ))
        })?;
        match slot {
            None => {
                *slot = Some(Learned {
                    features: c.features,
                    surfaces: c.surfaces.clone(),
                })
            }
            Some(l) if l.features == c.features => l.surfaces.extend(c.surfaces.iter().cloned()),
            Some(l) => {
                return Err(SimError::Settings(format!(
                    "two learned constraints for type `{}` with different features ({} and {})",
                    scenario.types[c.type_index].name,
                    l.features.key(),
                    c.features.key()
                )));
            }
        }
    }
    Ok(per_type)
}

/// The trajectory as CSV (see [`crate::core::simulate::trajectory_csv`]):
/// `t,x,y,theta,v,u1,u2,status,active,binding`.
pub fn trajectory_csv(run: &RobotRun) -> String {
    core_csv(&Unicycle, &run.trajectory, &[], &|_| Vec::new())
}
