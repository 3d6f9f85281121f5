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

pub use crate::core::closed_loop::{ClosedLoop, ControllerKind, StallRule};
use crate::core::closed_loop::{DeadlockRule, Escape, SampledData};
use crate::core::controller::{CbfQp, ControlError, QpOutcome, RowTag};
use crate::core::plant::{Learned, Plant, Scene, build_qp_escaping, plant_qp, push_hard_rows};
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
    /// Largest sampled-data margin applied to a row of this step (0: none;
    /// `docs/method.md`, section 2.1).
    pub margin: f64,
    /// The escape objective of a standstill was used (section 4.1).
    pub escaping: bool,
}

impl<const N: usize, const M: usize> Step<N, M> {
    /// A step with no control applied (the last one, or the infeasible one).
    fn without_control(t: f64, state: [f64; N], active: Vec<usize>) -> Self {
        Self {
            t,
            state,
            control: None,
            active,
            binding: Vec::new(),
            learned_h: None,
            relaxed: false,
            relaxed_on_conflict: false,
            margin: 0.0,
            escaping: false,
        }
    }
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
    /// Steps whose sampled-data check could not be met (the last feasible
    /// control was applied; `docs/method.md`, section 2.1).
    pub sampled_shortfalls: usize,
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
            margin_steps: self.steps.iter().filter(|s| s.margin > 0.0).count(),
            escape_steps: self.steps.iter().filter(|s| s.escaping).count(),
            sampled_shortfalls: self.sampled_shortfalls,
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
    /// Steps with a sampled-data margin on some row (`docs/method.md`, section 2.1).
    pub margin_steps: usize,
    /// Steps that used the escape objective of a standstill (section 4.1).
    pub escape_steps: usize,
    /// Steps whose sampled-data check could not be met.
    pub sampled_shortfalls: usize,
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
/// `learned[i]` for obstacle `i`, or `None`), sensing with `sensing`, with
/// the closed-loop mechanisms of `closed_loop` (`docs/method.md`, sections
/// 2.1 and 4.1).
///
/// `speed` says how fast the system moves at a state, for the stall and
/// deadlock rules (`None`: never at rest).
#[allow(clippy::too_many_arguments)]
pub fn simulate<P, S, const N: usize, const M: usize>(
    plant: &P,
    spec: &RunSpec<N, P::Goal>,
    obstacles: &[P::Obstacle],
    learned: &[Option<&Learned<P::Features>>],
    sensing: &mut S,
    speed: &dyn Fn(&[f64; N]) -> Option<f64>,
    closed_loop: &ClosedLoop,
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
    closed_loop.validate().map_err(SimError::Settings)?;
    let dt = plant.dt();
    let rows_hint = 8 * n_obs.max(1);
    let mut qp = plant_qp(plant, rows_hint, 2);
    qp.reset_warm_start();
    let mut probe = plant_qp(plant, rows_hint, 2);
    let check = closed_loop.sampled_data.is_some();
    qp.record_chains(check);
    probe.record_chains(check);
    let mut sensed = vec![false; n_obs];
    let mut active: Vec<usize> = Vec::with_capacity(n_obs);
    let mut state = spec.start;
    let steps_total = (spec.t_f / dt).round() as usize;
    let mut steps = Vec::with_capacity(steps_total + 1);
    let mut min_clearance = f64::INFINITY;
    for o in obstacles {
        min_clearance = min_clearance.min(plant.clearance(o, &state, 0.0));
    }
    let mut arrival_time = None;
    let mut infeasible_at = None;
    let mut blocking = Vec::new();
    let mut sampled_shortfalls = 0;
    // Start of the current stretch below the stall speed.
    let mut slow_since: Option<f64> = None;
    let mut standstill = Standstill::default();
    let mut t_end = 0.0;
    for k in 0..=steps_total {
        let t = k as f64 * dt;
        t_end = t;
        if !state.iter().all(|v| v.is_finite()) {
            return Err(SimError::NonFinite(t));
        }
        let distance = plant.goal_distance(&spec.goal, &state);
        let arrived_now = distance.is_some_and(|d| d <= spec.arrival_radius);
        if arrival_time.is_none() && arrived_now {
            arrival_time = Some(t);
        }
        let v = speed(&state);
        match v {
            Some(v) if v.abs() < closed_loop.stall.speed => {
                slow_since.get_or_insert(t);
            }
            _ => slow_since = None,
        }
        if k == steps_total {
            steps.push(Step::without_control(t, state, active.clone()));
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
        let control_error = |t: f64| move |e: ControlError| SimError::Control { t, source: e };
        standstill.update(closed_loop.deadlock, v, t);
        let escaping = build_qp_escaping(
            plant,
            &mut qp,
            &state,
            t,
            &spec.goal,
            scene,
            learned,
            standstill.escape.as_ref(),
        )
        .map_err(|e| control_error(t)(e.into()))?;
        if !escaping {
            standstill.escape = None;
        }
        let outcome = qp
            .solve_relaxing(closed_loop.relax_on_conflict)
            .map_err(control_error(t))?;
        match outcome {
            QpOutcome::Feasible { u } => {
                let step = StepInput {
                    state: &state,
                    t,
                    dt,
                    goal: &spec.goal,
                    scene,
                    learned,
                    escape: standstill.escape.as_ref(),
                    points: closed_loop.clearance_points,
                };
                let (u, margin, points) = match closed_loop.sampled_data {
                    Some(sd) => {
                        let relax = closed_loop.relax_on_conflict;
                        let c =
                            sampled_data_control(plant, &mut qp, &mut probe, &step, u, sd, relax)
                                .map_err(control_error(t))?;
                        sampled_shortfalls += usize::from(!c.met);
                        (c.u, c.margin, c.points)
                    }
                    None => (u, 0.0, step_points(plant, &step, &u)),
                };
                steps.push(Step {
                    t,
                    state,
                    control: Some(u),
                    active: active.clone(),
                    binding: qp.binding().collect(),
                    learned_h: qp.min_learned_h(),
                    relaxed: qp.min_learned_h().is_some_and(|h| h < 0.0),
                    relaxed_on_conflict: qp.relaxed_on_conflict(),
                    margin,
                    escaping,
                });
                if let Some(rule) = closed_loop.deadlock {
                    let held = v.is_some_and(|v| v.abs() < rule.speed)
                        && !arrived_now
                        && qp.objective_unmet(&u, 1e-6)
                        && qp.binding().next().is_some();
                    standstill.detect(rule, held, t, &qp);
                }
                for (j, x) in points.iter().enumerate() {
                    let tj = t + dt * (j + 1) as f64 / points.len() as f64;
                    for o in obstacles {
                        min_clearance = min_clearance.min(plant.clearance(o, x, tj));
                    }
                }
                state = *points.last().unwrap_or(&state);
            }
            QpOutcome::Infeasible => {
                blocking = qp.blocking();
                let mut s = Step::without_control(t, state, active.clone());
                s.learned_h = qp.min_learned_h();
                s.relaxed_on_conflict = qp.relaxed_on_conflict();
                s.escaping = escaping;
                steps.push(s);
                infeasible_at = Some(t);
                break;
            }
        }
    }
    // Stalled: the run ends in a stretch below the stall speed at least
    // `stall.duration` long, without having arrived (an infeasible run ends
    // as infeasible, an arrived one as arrived).
    let stalled_at = slow_since.filter(|since| {
        infeasible_at.is_none()
            && arrival_time.is_none()
            && t_end - since >= closed_loop.stall.duration - 1e-9
    });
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
        sampled_shortfalls,
    })
}

/// The standstill rule's state (`docs/method.md`, section 4.1): since when
/// the system has been held at rest, and the escape under way.
#[derive(Debug)]
struct Standstill<const M: usize> {
    held_since: Option<f64>,
    escape: Option<Escape<M>>,
}

impl<const M: usize> Default for Standstill<M> {
    fn default() -> Self {
        Self {
            held_since: None,
            escape: None,
        }
    }
}

impl<const M: usize> Standstill<M> {
    /// Before the step at `t` (speed `v`): marks the escape released once
    /// the system moves again, and ends it after `max_escape`.
    fn update(&mut self, rule: Option<DeadlockRule>, v: Option<f64>, t: f64) {
        if let (Some(e), Some(rule)) = (&mut self.escape, rule) {
            e.released = v.is_some_and(|v| v.abs() >= 10.0 * rule.speed);
            if t - e.since > rule.max_escape {
                self.escape = None;
            }
        }
    }

    /// After the step's solve: `held` says whether the system is at rest,
    /// held by a binding row, away from the goal; held for `rule.duration`
    /// starts an escape along the rows that bind in `qp`.
    fn detect(&mut self, rule: DeadlockRule, held: bool, t: f64, qp: &CbfQp<M>) {
        if self.escape.is_some() {
            return;
        }
        if !held {
            self.held_since = None;
        } else if t - *self.held_since.get_or_insert(t) >= rule.duration - 1e-9 {
            self.escape = Some(Escape {
                since: t,
                blocking: binding_directions(qp),
                released: false,
            });
            self.held_since = None;
        }
    }
}

/// One step of the loop as the sampled-data check sees it.
struct StepInput<'a, 's, G, O, F, const N: usize, const M: usize> {
    state: &'a [f64; N],
    t: f64,
    dt: f64,
    goal: &'a G,
    scene: Scene<'s, O>,
    learned: &'a [Option<&'a Learned<F>>],
    escape: Option<&'a Escape<M>>,
    points: usize,
}

/// The control the sampled-data check settled on.
struct Checked<const N: usize, const M: usize> {
    u: [f64; M],
    /// Largest margin applied (0: the QP's own control passed).
    margin: f64,
    /// The states at the step's measuring points, the end state last.
    points: Vec<[f64; N]>,
    /// Every check passed (otherwise the last feasible control is kept).
    met: bool,
}

/// The states at `points` equal parts of the step with `u` held, the last
/// one the system's own step over the whole of `dt` (the state the loop moves to).
fn step_points<P, G, O, F, const N: usize, const M: usize>(
    plant: &P,
    s: &StepInput<'_, '_, G, O, F, N, M>,
    u: &[f64; M],
) -> Vec<[f64; N]>
where
    P: Plant<N, M> + ?Sized,
{
    let h = s.dt / s.points as f64;
    let mut out = Vec::with_capacity(s.points);
    let mut x = *s.state;
    for j in 1..s.points {
        x = plant.system().step(&x, u, s.t + (j - 1) as f64 * h, h);
        out.push(x);
    }
    out.push(plant.system().step(s.state, u, s.t, s.dt));
    out
}

/// `a` of every hard row binding at the last optimum.
fn binding_directions<const M: usize>(qp: &CbfQp<M>) -> Vec<[f64; M]> {
    let tags: Vec<RowTag> = qp.binding().collect();
    qp.rows()
        .iter()
        .filter(|r| tags.contains(&r.tag))
        .map(|r| r.row.a)
        .collect()
}

/// The sampled-data check of one step (`docs/method.md`, section 2.1).
///
/// With `u` held, every `psi_j` of every barrier row's chain must stay `>= 0`
/// at the next state (or not fall further where it already is below 0), and
/// each active obstacle's clearance
/// must stay `>= 0` at every measuring point of the step, less the sag a
/// smooth clearance can have between two points (`max(0, -c'') h^2 / 8`,
/// with `c''` from second differences). A row that fails gets a margin
/// (`a . u + c >= nu`): the shortfall scaled by how much a margin moves the
/// failing quantity over one step (`k! / dt^k` for `psi_{m-k}`), doubled on
/// every further failure, until the check passes, the QP turns infeasible
/// (the last feasible control is kept) or `max_tries` runs out.
fn sampled_data_control<P, const N: usize, const M: usize>(
    plant: &P,
    qp: &mut CbfQp<M>,
    probe: &mut CbfQp<M>,
    s: &StepInput<'_, '_, P::Goal, P::Obstacle, P::Features, N, M>,
    u0: [f64; M],
    sd: SampledData,
    relax: bool,
) -> Result<Checked<N, M>, ControlError>
where
    P: Plant<N, M> + ?Sized,
{
    let mut margins = vec![0.0; qp.rows().len()];
    let mut u = u0;
    // The margins of the last control the QP accepted.
    let mut accepted = margins.clone();
    for _ in 0..sd.max_tries {
        let points = step_points(plant, s, &u);
        let shortfalls = shortfalls(plant, qp, probe, s, &points)?;
        if shortfalls.iter().all(|d| *d <= 0.0) {
            let margin = accepted.iter().copied().fold(0.0, f64::max);
            return Ok(Checked {
                u,
                margin,
                points,
                met: true,
            });
        }
        for (m, d) in margins.iter_mut().zip(&shortfalls) {
            if *d > 0.0 {
                *m = (2.0 * *m).max(*d);
            }
        }
        match solve_with_margins(plant, qp, s, &margins, relax)? {
            QpOutcome::Feasible { u: v } => {
                u = v;
                accepted.clone_from(&margins);
            }
            QpOutcome::Infeasible => break,
        }
    }
    // The check could not be met: keep the last control the QP accepted
    // (solved again, so that the QP's state is that solve's).
    let u = match solve_with_margins(plant, qp, s, &accepted, relax)? {
        QpOutcome::Feasible { u } => u,
        QpOutcome::Infeasible => u0,
    };
    let margin = accepted.iter().copied().fold(0.0, f64::max);
    Ok(Checked {
        u,
        margin,
        points: step_points(plant, s, &u),
        met: false,
    })
}

/// Rebuilds the step's QP with `margins[i]` on hard row `i` and solves it.
fn solve_with_margins<P, const N: usize, const M: usize>(
    plant: &P,
    qp: &mut CbfQp<M>,
    s: &StepInput<'_, '_, P::Goal, P::Obstacle, P::Features, N, M>,
    margins: &[f64],
    relax: bool,
) -> Result<QpOutcome<M>, ControlError>
where
    P: Plant<N, M> + ?Sized,
{
    build_qp_escaping(
        plant, qp, s.state, s.t, s.goal, s.scene, s.learned, s.escape,
    )?;
    for (i, m) in margins.iter().enumerate() {
        if *m > 0.0 {
            qp.tighten(i, *m);
        }
    }
    qp.solve_relaxing(relax)
}

/// For each hard row of `qp`, the margin the check asks of it when the step
/// passes through `points` (0 or less: none); see [`sampled_data_control`].
fn shortfalls<P, const N: usize, const M: usize>(
    plant: &P,
    qp: &CbfQp<M>,
    probe: &mut CbfQp<M>,
    s: &StepInput<'_, '_, P::Goal, P::Obstacle, P::Features, N, M>,
    points: &[[f64; N]],
) -> Result<Vec<f64>, ControlError>
where
    P: Plant<N, M> + ?Sized,
{
    let rows = qp.rows();
    let mut need = vec![0.0_f64; rows.len()];
    let next = points.last().unwrap_or(s.state);
    let t_next = s.t + s.dt;
    // The barrier rows at the next state, in the same order as `qp`'s own
    // (state rows, then each active obstacle's rows, learned rows after them).
    push_hard_rows(plant, probe, next, t_next, s.scene)?;
    for (now, later) in qp.chains().iter().zip(probe.chains()) {
        let (c_now, c_next) = (now.barrier, later.barrier);
        let same = rows[now.index].tag == probe.rows()[later.index].tag;
        if !same || c_now.degree != c_next.degree {
            continue;
        }
        let m = c_now.degree;
        for j in 0..m {
            let floor = c_now.psi[j].min(0.0);
            let short = floor - c_next.psi[j];
            if short > 0.0 {
                let k = now.index;
                need[k] = need[k].max(short * lift(m - j, s.dt));
            }
        }
    }
    // The clearance between samples, per active obstacle.
    let h = s.dt / points.len() as f64;
    for (i, o) in s.scene.active() {
        let mut c = Vec::with_capacity(points.len() + 1);
        c.push(plant.clearance(o, s.state, s.t));
        for (j, x) in points.iter().enumerate() {
            c.push(plant.clearance(o, x, s.t + h * (j + 1) as f64));
        }
        let curvature = c
            .windows(3)
            .map(|w| -(w[2] - 2.0 * w[1] + w[0]) / (h * h))
            .fold(0.0, f64::max);
        let lowest = c[1..].iter().copied().fold(f64::INFINITY, f64::min);
        let short = c[0].min(0.0) - (lowest - curvature * h * h / 8.0);
        if short > 0.0 {
            for c in qp.chains().iter().filter(|c| c.owner == Some(i)) {
                let k = c.index;
                need[k] = need[k].max(short * lift(c.barrier.degree, s.dt));
            }
        }
    }
    Ok(need)
}

/// How much a margin `nu` on a row of relative degree `k` below the
/// quantity moves it over one step, inverted: `k! / dt^k` (a margin raises
/// `psi_{m-1}` by about `nu dt`, `psi_{m-2}` by `nu dt^2 / 2`, ...).
fn lift(k: usize, dt: f64) -> f64 {
    let factorial: f64 = (1..=k).map(|i| i as f64).product();
    factorial / dt.powi(k as i32)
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
