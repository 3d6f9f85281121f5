//! Closed-loop simulation of any [`Plant`] (paper §II: one QP per
//! zero-order-hold interval; `docs/method.md`, sections 2, 6 and 9).
//!
//! Each step: sense ([`Sensing`]: which obstacles are active), build the QP
//! from the active obstacles and their learned rows, solve, apply the control
//! for `dt` with the system's step. The run stops at `t_f` or at the first
//! infeasible QP, which is recorded with the rows that blocked it.
//! [`Trajectory::outcome`] says how it ended: arrived, infeasible, stalled
//! (stopped away from the goal) or timed out.

use thiserror::Error;

use crate::core::controller::{ControlError, QpOutcome, RowTag};
use crate::core::plant::{Learned, Plant, Scene, build_qp, plant_qp};
use crate::core::system::ControlAffine;

/// Which obstacles are active at a step.
pub trait Sensing<const N: usize, O> {
    /// Marks the obstacles sensed at `(x, t)`; an obstacle once sensed stays active.
    fn sense(&mut self, x: &[f64; N], t: f64, obstacles: &[O], sensed: &mut [bool]);
}

/// Every obstacle active from the start (no sensor).
#[derive(Clone, Copy, Debug, Default)]
pub struct AllActive;

impl<const N: usize, O> Sensing<N, O> for AllActive {
    fn sense(&mut self, _x: &[f64; N], _t: f64, _obstacles: &[O], sensed: &mut [bool]) {
        sensed.fill(true);
    }
}

/// When a run that is still moving counts as stalled (`docs/method.md`, section 9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StallRule {
    /// Speed below which the system counts as stopped (default: 1e-3).
    pub speed: f64,
    /// Time it must stay below that speed, to the end of the run and away
    /// from the goal (default: 5 s).
    pub duration: f64,
}

impl Default for StallRule {
    fn default() -> Self {
        Self {
            speed: 1e-3,
            duration: 5.0,
        }
    }
}

/// What to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec<const N: usize, G> {
    /// Start state.
    pub start: [f64; N],
    /// The goal of the objective.
    pub goal: G,
    /// Final time `t_f`.
    pub t_f: f64,
    /// Arrival tolerance (distance to the goal).
    pub arrival_radius: f64,
}

/// One recorded step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step<const N: usize, const M: usize> {
    /// Time at the start of the step.
    pub t: f64,
    /// State at `t`.
    pub state: [f64; N],
    /// Control applied over `[t, t + dt)`; `None` on the infeasible step and
    /// on the final row at `t_f`.
    pub control: Option<[f64; M]>,
    /// Indices of the obstacles whose rows were in this step's QP.
    pub active: Vec<usize>,
    /// Hard rows active at the optimum (bounds excluded).
    pub binding: Vec<RowTag>,
    /// Smallest `H` of the learned rows in the QP.
    pub learned_h: Option<f64>,
    /// Some learned row was relaxed because its `H < 0`.
    pub relaxed: bool,
    /// Every learned row was relaxed because the QP with them was infeasible.
    pub relaxed_on_conflict: bool,
}

/// How a run ended (`docs/method.md`, section 9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Within the arrival radius of the goal by `t_f` (and every QP feasible).
    Arrived,
    /// A QP turned infeasible.
    Infeasible,
    /// Stopped short: slower than the stall speed for the stall time, away from the goal.
    Stalled,
    /// Still on its way at `t_f`.
    TimedOut,
    /// Every QP feasible to `t_f`; the goal has no position to arrive at.
    Completed,
}

impl Outcome {
    /// The name used in files (`arrived`, `infeasible`, `stalled`, `timed_out`, `completed`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Arrived => "arrived",
            Self::Infeasible => "infeasible",
            Self::Stalled => "stalled",
            Self::TimedOut => "timed_out",
            Self::Completed => "completed",
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A finished run.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory<const N: usize, const M: usize> {
    /// Recorded steps; the last one is at `t_f` (no control) or infeasible.
    pub steps: Vec<Step<N, M>>,
    /// Time of the first infeasible QP, if any.
    pub infeasible_at: Option<f64>,
    /// The rows whose Farkas multipliers prove that QP infeasible.
    pub blocking: Vec<RowTag>,
    /// `min_t` clearance over every obstacle, sensed or not.
    pub min_clearance: f64,
    /// First time within the arrival radius of the goal.
    pub arrival_time: Option<f64>,
    /// Distance to the goal at the last recorded state (NaN without a goal position).
    pub final_distance: f64,
    /// Obstacles sensed during the run.
    pub sensed: Vec<bool>,
    /// Start of the final stretch below the stall speed, when it lasted at
    /// least the stall time (see [`StallRule`]); arrival takes precedence.
    pub stalled_at: Option<f64>,
}

impl<const N: usize, const M: usize> Trajectory<N, M> {
    /// How the run ended.
    pub fn outcome(&self) -> Outcome {
        if self.infeasible_at.is_some() {
            Outcome::Infeasible
        } else if self.arrival_time.is_some() {
            Outcome::Arrived
        } else if self.stalled_at.is_some() {
            Outcome::Stalled
        } else if self.final_distance.is_nan() {
            Outcome::Completed
        } else {
            Outcome::TimedOut
        }
    }

    /// Every QP feasible, clearance never below `-collision_tol`, and arrived
    /// (or, without a goal position, completed).
    pub fn succeeded(&self, collision_tol: f64) -> bool {
        matches!(self.outcome(), Outcome::Arrived | Outcome::Completed)
            && self.min_clearance >= -collision_tol
    }

    /// The status of row `k`: `ok` on a step whose control was applied; the
    /// last row (no control: the infeasible step, or `t_f`, after which no
    /// control is applied) carries the run's outcome (`infeasible`,
    /// `arrived`, `stalled`, `timed_out`, `completed`).
    pub fn status(&self, k: usize) -> &'static str {
        match self.steps.get(k) {
            Some(s) if s.control.is_some() => "ok",
            _ => self.outcome().name(),
        }
    }

    /// The facts of the run for scripts.
    pub fn run_summary(&self) -> RunSummary {
        RunSummary {
            outcome: self.outcome(),
            end_time: self.steps.last().map_or(0.0, |s| s.t),
            infeasible_at: self.infeasible_at,
            blocking: self.blocking.iter().map(RowTag::to_string).collect(),
            arrival_time: self.arrival_time,
            stalled_at: self.stalled_at,
            min_clearance: self.min_clearance,
            final_distance: (!self.final_distance.is_nan()).then_some(self.final_distance),
            qp_steps: self.steps.iter().filter(|s| s.control.is_some()).count()
                + usize::from(self.infeasible_at.is_some()),
            relaxed_steps: self.relaxed_steps(),
            relaxed_share: self.relaxed_share(),
            conflict_steps: self.conflict_steps(),
        }
    }

    /// Share of the solved QPs with some learned row relaxed (0 without QPs).
    pub fn relaxed_share(&self) -> f64 {
        let solved = self.steps.iter().filter(|s| s.control.is_some()).count();
        if solved == 0 {
            0.0
        } else {
            self.relaxed_steps() as f64 / solved as f64
        }
    }

    /// `" with the learned rows relaxed on 584 of 700 steps (83 %)"` for the
    /// summary lines, empty when no learned row was relaxed: a run that
    /// stayed feasible only because its learned rows were relaxed says so.
    pub fn relaxed_note(&self) -> String {
        let relaxed = self.relaxed_steps();
        if relaxed == 0 {
            return String::new();
        }
        let solved = self.steps.iter().filter(|s| s.control.is_some()).count();
        format!(
            " with the learned rows relaxed (H < 0) on {relaxed} of {solved} steps ({:.0} %)",
            100.0 * self.relaxed_share()
        )
    }

    /// Steps with some learned row relaxed (`H < 0`).
    pub fn relaxed_steps(&self) -> usize {
        self.steps.iter().filter(|s| s.relaxed).count()
    }

    /// Steps whose learned rows were all relaxed on conflict.
    pub fn conflict_steps(&self) -> usize {
        self.steps.iter().filter(|s| s.relaxed_on_conflict).count()
    }
}

/// The facts of a run for scripts (`simulate` writes them as `summary.json`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RunSummary {
    /// How the run ended.
    pub outcome: Outcome,
    /// Time of the last recorded row (`t_f`, or the infeasible step).
    pub end_time: f64,
    /// Time of the first infeasible QP.
    pub infeasible_at: Option<f64>,
    /// The rows that blocked it (`kind[index]`).
    pub blocking: Vec<String>,
    /// First time within the arrival radius.
    pub arrival_time: Option<f64>,
    /// Start of the final stretch below the stall speed, if the run stalled.
    pub stalled_at: Option<f64>,
    /// Minimum clearance over the run.
    pub min_clearance: f64,
    /// Distance to the goal at the end (absent without a goal position).
    pub final_distance: Option<f64>,
    /// QPs solved.
    pub qp_steps: usize,
    /// Steps with some learned row relaxed (`H < 0`).
    pub relaxed_steps: usize,
    /// `relaxed_steps` over the solved QPs.
    pub relaxed_share: f64,
    /// Steps whose learned rows were all relaxed on conflict.
    pub conflict_steps: usize,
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
    /// A learned constraint refers to an obstacle the scene lacks.
    #[error("{got} learned-constraint entries for {expected} obstacles")]
    LearnedCount {
        /// Obstacles in the scene.
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// A setting is out of range.
    #[error("{0}")]
    Settings(String),
}

/// Simulates `plant` from `spec` among `obstacles` (learned constraint
/// `learned[i]` for obstacle `i`, or `None`), sensing with `sensing`.
///
/// `speed` says how fast the system moves at a state, for the stall rule
/// (`None`: never stalled).
#[allow(clippy::too_many_arguments)]
pub fn simulate<P, S, const N: usize, const M: usize>(
    plant: &P,
    spec: &RunSpec<N, P::Goal>,
    obstacles: &[P::Obstacle],
    learned: &[Option<&Learned<P::Features>>],
    sensing: &mut S,
    speed: &dyn Fn(&[f64; N]) -> Option<f64>,
    stall: StallRule,
) -> Result<Trajectory<N, M>, SimError>
where
    P: Plant<N, M> + ?Sized,
    S: Sensing<N, P::Obstacle> + ?Sized,
{
    let n_obs = obstacles.len();
    if learned.len() != n_obs {
        return Err(SimError::LearnedCount {
            expected: n_obs,
            got: learned.len(),
        });
    }
    if !(spec.t_f.is_finite() && spec.t_f >= 0.0 && plant.dt() > 0.0) {
        return Err(SimError::Settings(format!(
            "t_f = {} and dt = {} must be finite, t_f >= 0 and dt > 0",
            spec.t_f,
            plant.dt()
        )));
    }
    let dt = plant.dt();
    let rows_hint = 8 * n_obs.max(1);
    let mut qp = plant_qp(plant, rows_hint, 2);
    qp.reset_warm_start();
    let mut sensed = vec![false; n_obs];
    let mut active: Vec<usize> = Vec::with_capacity(n_obs);
    let mut state = spec.start;
    let steps_total = (spec.t_f / dt).round() as usize;
    let mut steps = Vec::with_capacity(steps_total + 1);
    let mut min_clearance = f64::INFINITY;
    let mut arrival_time = None;
    let mut infeasible_at = None;
    let mut blocking = Vec::new();
    // Start of the current stretch below the stall speed.
    let mut slow_since: Option<f64> = None;
    let mut t_end = 0.0;
    for k in 0..=steps_total {
        let t = k as f64 * dt;
        t_end = t;
        if !state.iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFinite(t));
        }
        for o in obstacles {
            min_clearance = min_clearance.min(plant.clearance(o, &state, t));
        }
        let distance = plant.goal_distance(&spec.goal, &state);
        if arrival_time.is_none() && distance.is_some_and(|d| d <= spec.arrival_radius) {
            arrival_time = Some(t);
        }
        match speed(&state) {
            Some(v) if v.abs() < stall.speed => {
                slow_since.get_or_insert(t);
            }
            _ => slow_since = None,
        }
        if k == steps_total {
            steps.push(Step {
                t,
                state,
                control: None,
                active: active.clone(),
                binding: Vec::new(),
                learned_h: None,
                relaxed: false,
                relaxed_on_conflict: false,
            });
            break;
        }
        sensing.sense(&state, t, obstacles, &mut sensed);
        active.clear();
        active.extend(
            sensed
                .iter()
                .enumerate()
                .filter_map(|(i, &s)| s.then_some(i)),
        );
        let scene = Scene {
            obstacles,
            active: &active,
        };
        build_qp(plant, &mut qp, &state, t, &spec.goal, scene, learned).map_err(|e| {
            SimError::Control {
                t,
                source: e.into(),
            }
        })?;
        let outcome = qp
            .solve()
            .map_err(|source| SimError::Control { t, source })?;
        match outcome {
            QpOutcome::Feasible { u } => {
                steps.push(Step {
                    t,
                    state,
                    control: Some(u),
                    active: active.clone(),
                    binding: qp.binding().collect(),
                    learned_h: qp.min_learned_h(),
                    relaxed: qp.min_learned_h().is_some_and(|h| h < 0.0),
                    relaxed_on_conflict: qp.relaxed_on_conflict(),
                });
                state = plant.system().step(&state, &u, t, dt);
            }
            QpOutcome::Infeasible => {
                blocking = qp.blocking();
                steps.push(Step {
                    t,
                    state,
                    control: None,
                    active: active.clone(),
                    binding: Vec::new(),
                    learned_h: qp.min_learned_h(),
                    relaxed: false,
                    relaxed_on_conflict: qp.relaxed_on_conflict(),
                });
                infeasible_at = Some(t);
                break;
            }
        }
    }
    // Stalled: the run ends in a stretch below the stall speed at least
    // `stall.duration` long (an infeasible run ends as infeasible).
    let stalled_at = slow_since
        .filter(|since| infeasible_at.is_none() && t_end - since >= stall.duration - 1e-9);
    let final_distance = steps
        .last()
        .and_then(|s| plant.goal_distance(&spec.goal, &s.state))
        .unwrap_or(f64::NAN);
    Ok(Trajectory {
        steps,
        infeasible_at,
        blocking,
        min_clearance,
        arrival_time,
        final_distance,
        sensed,
        stalled_at,
    })
}

/// The trajectory as CSV: `t`, the state names, the control names, `status`
/// (see [`Trajectory::status`]), `active` (obstacles in the QP,
/// `;`-separated), `binding` (hard rows active at the optimum,
/// `kind[index]`), then `extra` columns.
pub fn trajectory_csv<Sys, const N: usize, const M: usize>(
    sys: &Sys,
    traj: &Trajectory<N, M>,
    extra_names: &[&str],
    extra: &dyn Fn(&Step<N, M>) -> Vec<f64>,
) -> String
where
    Sys: ControlAffine<N, M> + ?Sized,
{
    let mut out = String::from("t");
    for name in sys.state_names().iter().chain(&sys.control_names()) {
        out.push(',');
        out.push_str(name);
    }
    out.push_str(",status,active,binding");
    for name in extra_names {
        out.push(',');
        out.push_str(name);
    }
    out.push('\n');
    for (k, s) in traj.steps.iter().enumerate() {
        out.push_str(&format!("{}", (s.t * 1e9).round() / 1e9));
        for v in &s.state {
            out.push_str(&format!(",{v}"));
        }
        for j in 0..M {
            match s.control {
                Some(u) => out.push_str(&format!(",{}", u[j])),
                None => out.push(','),
            }
        }
        let status = traj.status(k);
        let active: Vec<String> = s.active.iter().map(usize::to_string).collect();
        let binding: Vec<String> = s.binding.iter().map(RowTag::to_string).collect();
        out.push_str(&format!(
            ",{status},{},{}",
            active.join(";"),
            binding.join(";")
        ));
        for v in extra(s) {
            out.push_str(&format!(",{v}"));
        }
        out.push('\n');
    }
    out
}
