//! Autonomous driving with a moving unsafe set (paper §V-B "Autonomous Driving",
//! Fig. "av"; SPEC §7 "overtaking", §8, §9).
//!
//! - [`Motion`]: a moving obstacle's position and velocity at time `t`
//!   ([`ConstantVelocity`] for the other car).
//! - The ego car is the robot of paper eq. "robot" (SPEC §1) with `vmax = 28`.
//! - [`moving_disk_row`]: the relative-degree-2 HOCBF (paper eqs. "functions",
//!   "constraint") of `b = ||p - o(t)|| - r`, where the obstacle's motion enters
//!   `b'` and `Lf² b` in closed form; a test checks it against [`crate::hocbf`]
//!   on the augmented state (ego, obstacle position) to 1e-12.
//! - [`edge_rows`]: the road edges as relative-degree-2 HOCBFs.
//! - Lane keeping and speed as relaxed CLFs (paper eq. "robotdst", SPEC §4), the
//!   lane through a heading reference `θ_d = clamp(-k (y - y_lane), ±θ_max)`.
//! - [`DrivingController`]: the QP of paper eqs. "obj"/"objf" with the robot's
//!   cost (SPEC §5); the learned row `dH/dz · z' + pH H >= 0` (paper eq.
//!   "feaset") with `z'` including the other car's motion, one row per learned
//!   surface, each relaxed (own slack) while its own `H_k < 0` (SPEC §11).
//!   "Feasible": some `u` in the box meets every hard row (1e-9).
//! - Learning for the moving type (paper §IV, SPEC §8–9) with 5 features
//!   `z = (x - xo, y - yo, vx - vxo, vy - vyo, θ)`, horizon-`N` labels and the
//!   feedback loop of [`crate::learn`] (replace or join, keep negatives,
//!   top-up, stop on the 95 % Wilson bound, keep the best measured surfaces).
//! - [`run_overtaking`], [`train_overtaking`], [`DrivingModel`] (JSON; lists
//!   every surface the QP uses; older files with one `surface` still load).
//!
//! # Training choices (measured; details in `scenarios/overtaking.toml`)
//!
//! - **Sample sizes**: 80k states per iteration (~20k admissible) and a 100k
//!   test (~23k admissible). On the former 20k (~5k admissible) a rate of
//!   0.002 and one of 0.0005 cannot be told apart; the Wilson bound needs ~20k
//!   admissible states to certify 0.001.
//! - **SVM set 10k** (class-balanced), **top-up batches on**, and half of the
//!   infeasible slots reserved for this iteration's infeasible states
//!   (`fresh_negative_share`): with the earlier 2k set and negatives all
//!   shuffled together the tested rate was 0.003–0.006; without top-ups
//!   0.006–0.008; with only fresh negatives the loop forgets earlier regions.
//! - **Raw features**: scaling the kernel's input (`feature_scale`, folded
//!   back exactly into raw-feature `Q`, `q`, `c` by
//!   [`Quadratic5::from_scaled_form`]) made no measurable difference, so the
//!   kernel stays the paper's on raw `z`.
//!
//! - **Combine** (`combine` in `[training]`; `join` in the shipped file): with `join`
//!   every surface is kept (one row each, admissible where all `H_k >= 0`).
//!   Measured on seeds 1–3: iteration rates first below 0.001 at iterations
//!   7 / 5 / 6 (lowest 0.0006–0.0008),
//!   tested 0.0010 / 0.0006 / 0.0010 (23/22215, 12/21629, 23/22534; replace:
//!   23/22561, 55/23545, 28/22983), coverage 0.60–0.62 (replace 0.63–0.65),
//!   generalization rate 0.036–0.050 (replace 0.068–0.081), 6–7 surfaces;
//!   seeds 4, 5: 0.0005 / 0.0008 (replace 0.0008 / 0.0016), closed loop
//!   passes. But the closed loop is lost on seed 2: the start (60 m
//!   behind) lies outside the later surfaces, their relaxed rows turn the ego
//!   left as far as the left-edge row allows, and at 0.6 s the still-hard
//!   first row asks for
//!   more braking or turning than the box and the left-edge row allow (one
//!   shared slack instead of one per row, or `soft_weight` 1e2: the same).
//!   With [`DrivingGains::relax_on_conflict`] (closed loop only: the learned
//!   rows are relaxed on the steps where they make the QP infeasible, the
//!   disk, edge and speed rows stay hard) seed 2 passes after 5 such steps
//!   (0 on seeds 1, 3, 4, 5), so the shipped file uses `join` with it.
//!
//! Result with `join` (seeds 1–3, ~22 s each): iteration rates first below
//! 0.001 at iterations 7 / 5 / 6, tested 0.00104 / 0.00055 / 0.00102 on ~22k
//! admissible states, coverage 0.60–0.62; the closed loop with the learned
//! rows overtakes on every seed (1–5). The certified stop (95 % Wilson bound
//! below 0.001) is not reached within 8 iterations and the test rate sits at
//! 0.001 on two seeds of three: what remains are states
//! just behind and beside the other car with clearance under 1.5 m (the disk
//! row needs more than the 0.2 rad/s turn rate) and states at the back of the
//! band with `H` slightly positive, where keeping `H >= 0` at 10 m/s closing
//! speed asks for a lateral motion the road edge forbids; one quadratic
//! cannot exclude both.

use std::path::Path;

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::barrier::{Row, speed_rows, wrap_angle};
use crate::controller::RobotLimits;
use crate::learn::{Combine, Evaluation, IterationCounts, IterationRow, Measured, wilson_upper};
use crate::plot::{Car, PlotError, RoadSnapshot, Series, TimeFigure, TimePanel};
use crate::qp::{QpError, QpProblem, QpSolver, QpStatus};
use crate::svm::{QuadraticForm, SvmError, SvmParams, fit};
use crate::system::{RobotControl, RobotState, unicycle_exact_step};

/// The built-in driving scenario (`scenarios/overtaking.toml`).
pub const OVERTAKING_TOML: &str = include_str!("../scenarios/overtaking.toml");

/// Number of learned features `z = (x - xo, y - yo, vx - vxo, vy - vyo, θ)`.
pub const FEATURES: usize = 5;

/// Errors of the driving module.
#[derive(Debug, Error)]
pub enum DrivingError {
    /// The scenario file does not parse.
    #[error("{source_name}: {message}")]
    Parse {
        /// File or built-in name.
        source_name: String,
        /// Parser message.
        message: String,
    },
    /// A scenario or model number is out of range.
    #[error("{source_name}: `{field}` = {value}: expected {expected}")]
    Invalid {
        /// File or built-in name.
        source_name: String,
        /// Field path.
        field: String,
        /// Offending value.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// A scenario name that is neither built in nor a readable file.
    #[error("unknown driving scenario `{name}` (built in: overtaking): {reason}")]
    Unknown {
        /// Name or path given.
        name: String,
        /// Why the file could not be read.
        reason: String,
    },
    /// The ego is (numerically) at the obstacle centre, where `b` is not differentiable.
    #[error("moving-disk row undefined: ego at distance {0:e} from the obstacle centre")]
    AtCentre(f64),
    /// A row is not finite.
    #[error("{0} row is not finite at state {1:?}")]
    NotFinite(&'static str, RobotState),
    /// The QP solver rejected its input.
    #[error("QP solver: {0}")]
    Qp(#[from] QpError),
    /// The SVM rejected its data.
    #[error("SVM: {0}")]
    Svm(#[from] SvmError),
    /// A figure could not be drawn.
    #[error("plot: {0}")]
    Plot(#[from] PlotError),
    /// File output failed.
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    /// JSON (de)serialisation of a model failed.
    #[error("model JSON {path}: {message}")]
    Json {
        /// File.
        path: String,
        /// Message.
        message: String,
    },
}

// ---------------------------------------------------------------------------
// Moving obstacles
// ---------------------------------------------------------------------------

/// The motion of a moving unsafe set's centre.
pub trait Motion: Sync {
    /// Centre position at time `t`.
    fn position(&self, t: f64) -> [f64; 2];
    /// Centre velocity at time `t`.
    fn velocity(&self, t: f64) -> [f64; 2];
    /// Centre acceleration at time `t` (default: zero).
    fn acceleration(&self, _t: f64) -> [f64; 2] {
        [0.0, 0.0]
    }
}

/// Motion at a constant velocity from `start` at `t = 0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConstantVelocity {
    /// Position at `t = 0`.
    pub start: [f64; 2],
    /// Velocity.
    pub velocity: [f64; 2],
}

impl Motion for ConstantVelocity {
    fn position(&self, t: f64) -> [f64; 2] {
        [
            self.start[0] + self.velocity[0] * t,
            self.start[1] + self.velocity[1] * t,
        ]
    }
    fn velocity(&self, _t: f64) -> [f64; 2] {
        self.velocity
    }
}

/// The kinematic state of an obstacle centre at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObstacleState {
    /// Position.
    pub p: [f64; 2],
    /// Velocity.
    pub v: [f64; 2],
    /// Acceleration.
    pub a: [f64; 2],
}

impl ObstacleState {
    /// The state of `motion` at `t`.
    pub fn of<M: Motion + ?Sized>(motion: &M, t: f64) -> Self {
        Self {
            p: motion.position(t),
            v: motion.velocity(t),
            a: motion.acceleration(t),
        }
    }
}

/// A HOCBF row with the `psi` values that decide admissibility.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarrierRow {
    /// `a . u + c >= 0`.
    pub row: Row,
    /// `b`.
    pub b: f64,
    /// `psi1 = b' + p1 b`.
    pub psi1: f64,
}

/// HOCBF row (relative degree 2) of the moving disk `b = ||p - o(t)|| - r`.
///
/// With `dx = x - ox`, `dy = y - oy`, `d = ||p - o||`, relative velocity
/// `w = (v cos θ - vox, v sin θ - voy)` and obstacle acceleration `ao`:
/// `b' = (dx wx + dy wy)/d`, `Lf² b = (|w|² - b'²)/d - (dx aox + dy aoy)/d`,
/// `a1 = v (dy cos θ - dx sin θ)/d`, `a2 = (dx cos θ + dy sin θ)/d`,
/// `c = Lf² b + p1 b' + p2 (b' + p1 b)`. For a static obstacle this is SPEC §3.
pub fn moving_disk_row(
    s: &RobotState,
    o: &ObstacleState,
    r: f64,
    p1: f64,
    p2: f64,
) -> Result<BarrierRow, DrivingError> {
    let [x, y, theta, v] = *s;
    let dx = x - o.p[0];
    let dy = y - o.p[1];
    let d = dx.hypot(dy);
    if !d.is_finite() {
        return Err(DrivingError::NotFinite("moving-disk", *s));
    }
    if d < crate::barrier::MIN_CENTRE_DISTANCE {
        return Err(DrivingError::AtCentre(d));
    }
    let (sin, cos) = theta.sin_cos();
    let wx = v * cos - o.v[0];
    let wy = v * sin - o.v[1];
    let b = d - r;
    let b_dot = (dx * wx + dy * wy) / d;
    let lf2 = (wx * wx + wy * wy - b_dot * b_dot) / d - (dx * o.a[0] + dy * o.a[1]) / d;
    let psi1 = b_dot + p1 * b;
    let row = Row {
        a: [v * (dy * cos - dx * sin) / d, (dx * cos + dy * sin) / d],
        c: lf2 + p1 * b_dot + p2 * psi1,
    };
    if !(row.c.is_finite() && row.a[0].is_finite() && row.a[1].is_finite()) {
        return Err(DrivingError::NotFinite("moving-disk", *s));
    }
    Ok(BarrierRow { row, b, psi1 })
}

/// HOCBF rows (relative degree 2, gains `p1`, `p2`) of the road edges
/// `y - lo >= 0` and `hi - y >= 0` (`lo`, `hi` already include the ego half-width).
///
/// `b = y - lo`: `b' = v sin θ`, `Lf² b = 0`, `a = (v cos θ, sin θ)`; the upper
/// edge has the signs flipped. `c = p1 b' + p2 (b' + p1 b)`.
pub fn edge_rows(s: &RobotState, lo: f64, hi: f64, p1: f64, p2: f64) -> [BarrierRow; 2] {
    let [_, y, theta, v] = *s;
    let (sin, cos) = theta.sin_cos();
    let one = |sign: f64, b: f64| {
        let b_dot = sign * v * sin;
        let psi1 = b_dot + p1 * b;
        BarrierRow {
            row: Row {
                a: [sign * v * cos, sign * sin],
                c: p1 * b_dot + p2 * psi1,
            },
            b,
            psi1,
        }
    };
    [one(1.0, y - lo), one(-1.0, hi - y)]
}

// ---------------------------------------------------------------------------
// Scenario
// ---------------------------------------------------------------------------

/// The road: `lanes` lanes of `lane_width` from `right_edge` leftwards.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadSpec {
    /// Lane width.
    pub lane_width: f64,
    /// Number of lanes.
    pub lanes: usize,
    /// `y` of the right road edge.
    pub right_edge: f64,
    /// Half-width of the ego car (its centre keeps this far from each edge).
    pub ego_half_width: f64,
}

impl RoadSpec {
    /// `y` of the left road edge.
    pub fn left_edge(&self) -> f64 {
        self.right_edge + self.lanes as f64 * self.lane_width
    }
    /// Centre `y` of lane `i` (0 = rightmost).
    pub fn lane_center(&self, i: usize) -> f64 {
        self.right_edge + (i as f64 + 0.5) * self.lane_width
    }
    /// The band `[lo, hi]` of the ego centre.
    pub fn ego_band(&self) -> (f64, f64) {
        (
            self.right_edge + self.ego_half_width,
            self.left_edge() - self.ego_half_width,
        )
    }
}

/// The ego car.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoSpec {
    /// Start `(x, y, θ, v)`.
    pub start: [f64; 4],
    /// Desired speed of the speed CLF.
    pub v_desired: f64,
    /// Drawn length.
    pub length: f64,
    /// Drawn width.
    pub width: f64,
}

/// Gains of the driving rows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrivingGains {
    /// Moving-disk `alpha1` gain.
    pub p1: f64,
    /// Moving-disk `alpha2` gain.
    pub p2: f64,
    /// Road-edge `alpha1` gain.
    pub edge_p1: f64,
    /// Road-edge `alpha2` gain.
    pub edge_p2: f64,
    /// Speed CBF gain.
    pub pv: f64,
    /// CLF rate.
    pub clf_eps: f64,
    /// Heading error scale `sigma_theta` of the lane CLF `V = (e / sigma_theta)²` (rad).
    pub heading_scale: f64,
    /// Speed error scale `sigma_v` of the speed CLF `V = (ev / sigma_v)²` (m/s).
    pub speed_scale: f64,
    /// Learned-row gain `pH`.
    pub p_h: f64,
    /// Slack weight of the learned row while `H < 0`.
    pub soft_weight: f64,
    /// Closed loop only (labels keep the hard QP of SPEC §8): when the QP with
    /// the learned rows whose `H >= 0` hard is infeasible, solve it again with
    /// every learned row relaxed (default: false). The disk, edge and speed
    /// rows stay hard, so "infeasible" then means they conflict; the steps
    /// that needed it are counted in [`OvertakingReport::conflict_steps`].
    #[serde(default)]
    pub relax_on_conflict: bool,
}

/// The other car.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OtherSpec {
    /// Position at `t = 0`.
    pub start: [f64; 2],
    /// Constant velocity.
    pub velocity: [f64; 2],
    /// Radius of the disk covering it (drawn).
    pub disk_radius: f64,
    /// Safe distance `r` of the HOCBF.
    pub safe_distance: f64,
    /// Drawn length.
    pub length: f64,
    /// Drawn width.
    pub width: f64,
}

/// The lane-change logic.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaneChange {
    /// The ego's own lane.
    pub ego_lane: usize,
    /// The passing lane.
    pub passing_lane: usize,
    /// Lead after which the ego returns to its lane.
    pub pass_margin: f64,
    /// The ego wants the passing lane only once it is at most this far behind.
    pub trigger_gap: f64,
    /// Heading reference gain (rad per m).
    pub k_lat: f64,
    /// Heading reference clamp (rad).
    pub theta_max: f64,
}

/// Learning settings of the moving type.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrivingTraining {
    /// Seed of the sampling streams.
    pub seed: u64,
    /// Label horizon `N` (QPs in a row).
    pub horizon: usize,
    /// Along-lane gap band `x - xo`.
    pub dx: [f64; 2],
    /// Generalization band of `x - xo`.
    pub generalization_dx: [f64; 2],
    /// Ego lateral position band.
    pub y: [f64; 2],
    /// Heading band.
    pub theta: [f64; 2],
    /// Ego speed band.
    pub speed: [f64; 2],
    /// Relative speed band `v - v_o`.
    pub relative_speed: [f64; 2],
    /// Target infeasibility rate.
    pub eps: f64,
    /// Iteration limit.
    pub max_iterations: usize,
    /// In-band test samples.
    pub test_samples: usize,
    /// Generalization samples.
    pub generalization_samples: usize,
    /// Keep earlier negatives in the training set.
    pub keep_negatives: bool,
    /// Top-up batches while a class is short.
    pub top_up_batches: usize,
    /// SVM `C`.
    pub svm_c: f64,
    /// Kernel offset.
    pub k1: f64,
    /// Kernel scale.
    pub k2: f64,
    /// Weight of the infeasible class.
    pub negative_weight: f64,
    /// Per-feature divisors `s`: the SVM (and its kernel) sees `z_i / s_i`;
    /// the saved `Q`, `q`, `c` are converted back to the raw features
    /// (default: all 1, the raw features).
    #[serde(default = "unit_scale")]
    pub feature_scale: [f64; FEATURES],
    /// One-sided confidence with which the measured rate must be below `eps`
    /// to stop (Wilson bound; 0 stops on the point estimate; default 0).
    #[serde(default)]
    pub confidence: f64,
    /// Share of the infeasible class of the SVM and held-out sets reserved
    /// for this iteration's infeasible states (those the current surface
    /// admits); the rest is drawn from the earlier ones (default: 0, all
    /// infeasible states shuffled together).
    #[serde(default)]
    pub fresh_negative_share: f64,
    /// How each new surface combines with the earlier ones: `replace` (the
    /// new one alone, the paper's wording; default) or `join` (keep every
    /// surface, one learned row each, admissible where every `H_k >= 0`).
    #[serde(default = "default_combine")]
    pub combine: Combine,
    /// Per-iteration counts (the last repeats).
    pub schedule: Vec<IterationCounts>,
}

fn unit_scale() -> [f64; FEATURES] {
    [1.0; FEATURES]
}

fn default_combine() -> Combine {
    Combine::Replace
}

impl DrivingTraining {
    /// The SVM parameters.
    pub fn svm(&self) -> SvmParams {
        SvmParams {
            c: self.svm_c,
            k1: self.k1,
            k2: self.k2,
            negative_weight: self.negative_weight,
            ..SvmParams::default()
        }
    }
    fn counts(&self, k: usize) -> IterationCounts {
        self.schedule[k.min(self.schedule.len().saturating_sub(1))]
    }
}

/// The overtaking scenario (`scenarios/overtaking.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrivingScenario {
    /// Name.
    pub name: String,
    /// One-line description.
    pub description: String,
    /// Step.
    pub dt: f64,
    /// Final time.
    pub t_f: f64,
    /// Snapshot times of `snapshots.svg`.
    pub snapshots: Vec<f64>,
    /// Road.
    pub road: RoadSpec,
    /// Ego car.
    pub ego: EgoSpec,
    /// Control and speed limits.
    pub limits: RobotLimits,
    /// Gains.
    pub gains: DrivingGains,
    /// The other car.
    pub other: OtherSpec,
    /// Lane-change logic.
    pub lane_change: LaneChange,
    /// Learning.
    pub training: DrivingTraining,
    /// Where it was loaded from.
    #[serde(skip)]
    pub source_name: String,
}

impl DrivingScenario {
    /// Loads the built-in `overtaking` or a TOML file by path, and validates it.
    pub fn load(name_or_path: &str) -> Result<Self, DrivingError> {
        if name_or_path == "overtaking" {
            return Self::from_toml(OVERTAKING_TOML, "overtaking");
        }
        match std::fs::read_to_string(name_or_path) {
            Ok(text) => Self::from_toml(&text, name_or_path),
            Err(e) => Err(DrivingError::Unknown {
                name: name_or_path.to_owned(),
                reason: e.to_string(),
            }),
        }
    }

    /// Parses and validates TOML text.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, DrivingError> {
        let mut s: Self = toml::from_str(text).map_err(|e| DrivingError::Parse {
            source_name: source_name.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        s.source_name = source_name.to_owned();
        s.validate()?;
        Ok(s)
    }

    /// Checks every number; errors name the field.
    pub fn validate(&self) -> Result<(), DrivingError> {
        let bad = |field: &str, value: String, expected: &str| DrivingError::Invalid {
            source_name: self.source_name.clone(),
            field: field.to_owned(),
            value,
            expected: expected.to_owned(),
        };
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(field, v.to_string(), "a positive finite number"))
            }
        };
        let finite = |field: &str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(bad(field, format!("{v:?}"), "finite numbers"))
            }
        };
        let range = |field: &str, r: [f64; 2]| {
            if r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] {
                Ok(())
            } else {
                Err(bad(
                    field,
                    format!("{r:?}"),
                    "[lo, hi] with lo <= hi, finite",
                ))
            }
        };
        positive("dt", self.dt)?;
        positive("t_f", self.t_f)?;
        if self.t_f < self.dt {
            return Err(bad("t_f", self.t_f.to_string(), "at least dt"));
        }
        for (i, &t) in self.snapshots.iter().enumerate() {
            if !(t.is_finite() && (0.0..=self.t_f).contains(&t)) {
                return Err(bad(
                    &format!("snapshots[{i}]"),
                    t.to_string(),
                    "a time in [0, t_f]",
                ));
            }
        }
        let r = &self.road;
        positive("road.lane_width", r.lane_width)?;
        if r.lanes < 2 {
            return Err(bad("road.lanes", r.lanes.to_string(), "at least 2"));
        }
        finite("road.right_edge", &[r.right_edge])?;
        positive("road.ego_half_width", r.ego_half_width)?;
        if 2.0 * r.ego_half_width >= r.lane_width {
            return Err(bad(
                "road.ego_half_width",
                r.ego_half_width.to_string(),
                "less than half the lane width",
            ));
        }
        finite("ego.start", &self.ego.start)?;
        let (lo, hi) = r.ego_band();
        if !(lo..=hi).contains(&self.ego.start[1]) {
            return Err(bad(
                "ego.start",
                format!("{:?}", self.ego.start),
                "y within the road (edges minus the ego half-width)",
            ));
        }
        positive("ego.length", self.ego.length)?;
        positive("ego.width", self.ego.width)?;
        let l = &self.limits;
        positive("limits.u1_max", l.u1_max)?;
        positive("limits.u2_max", l.u2_max)?;
        finite("limits.v_min", &[l.v_min])?;
        positive("limits.v_max", l.v_max)?;
        if l.v_min < 0.0 || l.v_min >= l.v_max {
            return Err(bad("limits.v_min", l.v_min.to_string(), "in [0, v_max)"));
        }
        if !(l.v_min..=l.v_max).contains(&self.ego.start[3]) {
            return Err(bad(
                "ego.start",
                format!("{:?}", self.ego.start),
                "v within [v_min, v_max]",
            ));
        }
        if !(self.ego.v_desired.is_finite() && (l.v_min..=l.v_max).contains(&self.ego.v_desired)) {
            return Err(bad(
                "ego.v_desired",
                self.ego.v_desired.to_string(),
                "within [v_min, v_max]",
            ));
        }
        let g = &self.gains;
        positive("gains.p1", g.p1)?;
        positive("gains.p2", g.p2)?;
        positive("gains.edge_p1", g.edge_p1)?;
        positive("gains.edge_p2", g.edge_p2)?;
        positive("gains.pv", g.pv)?;
        positive("gains.clf_eps", g.clf_eps)?;
        positive("gains.heading_scale", g.heading_scale)?;
        positive("gains.speed_scale", g.speed_scale)?;
        positive("gains.p_h", g.p_h)?;
        positive("gains.soft_weight", g.soft_weight)?;
        let o = &self.other;
        finite("other.start", &o.start)?;
        finite("other.velocity", &o.velocity)?;
        positive("other.disk_radius", o.disk_radius)?;
        positive("other.safe_distance", o.safe_distance)?;
        positive("other.length", o.length)?;
        positive("other.width", o.width)?;
        let d0 = (self.ego.start[0] - o.start[0]).hypot(self.ego.start[1] - o.start[1]);
        if d0 <= o.safe_distance {
            return Err(bad(
                "other.start",
                format!("{:?}", o.start),
                "outside the safe distance of the ego start",
            ));
        }
        let lc = &self.lane_change;
        if lc.ego_lane >= r.lanes {
            return Err(bad(
                "lane_change.ego_lane",
                lc.ego_lane.to_string(),
                "a lane index below road.lanes",
            ));
        }
        if lc.passing_lane >= r.lanes || lc.passing_lane == lc.ego_lane {
            return Err(bad(
                "lane_change.passing_lane",
                lc.passing_lane.to_string(),
                "a lane index below road.lanes, not the ego lane",
            ));
        }
        finite("lane_change.pass_margin", &[lc.pass_margin])?;
        positive("lane_change.trigger_gap", lc.trigger_gap)?;
        positive("lane_change.k_lat", lc.k_lat)?;
        positive("lane_change.theta_max", lc.theta_max)?;
        if lc.theta_max >= std::f64::consts::FRAC_PI_2 {
            return Err(bad(
                "lane_change.theta_max",
                lc.theta_max.to_string(),
                "below pi/2",
            ));
        }
        let t = &self.training;
        if t.horizon == 0 {
            return Err(bad("training.horizon", "0".into(), "at least 1"));
        }
        range("training.dx", t.dx)?;
        range("training.generalization_dx", t.generalization_dx)?;
        range("training.y", t.y)?;
        range("training.theta", t.theta)?;
        range("training.speed", t.speed)?;
        range("training.relative_speed", t.relative_speed)?;
        if t.speed[0] < l.v_min || t.speed[1] > l.v_max {
            return Err(bad(
                "training.speed",
                format!("{:?}", t.speed),
                "within [v_min, v_max]",
            ));
        }
        if t.relative_speed[0] < 0.0 {
            return Err(bad(
                "training.relative_speed",
                format!("{:?}", t.relative_speed),
                "non-negative",
            ));
        }
        if !(t.eps.is_finite() && t.eps > 0.0 && t.eps < 1.0) {
            return Err(bad("training.eps", t.eps.to_string(), "in (0, 1)"));
        }
        if t.max_iterations == 0 {
            return Err(bad("training.max_iterations", "0".into(), "at least 1"));
        }
        if t.test_samples == 0 {
            return Err(bad("training.test_samples", "0".into(), "at least 1"));
        }
        if t.generalization_samples == 0 {
            return Err(bad(
                "training.generalization_samples",
                "0".into(),
                "at least 1",
            ));
        }
        if t.schedule.is_empty() {
            return Err(bad(
                "training.schedule",
                "[]".into(),
                "at least one iteration",
            ));
        }
        for (i, c) in t.schedule.iter().enumerate() {
            if c.rate_samples == 0 || c.train < 2 || c.accuracy < 2 {
                return Err(bad(
                    &format!("training.schedule[{i}]"),
                    format!("{c:?}"),
                    "rate_samples >= 1, train >= 2, accuracy >= 2",
                ));
            }
        }
        for (i, &v) in t.feature_scale.iter().enumerate() {
            positive(&format!("training.feature_scale[{i}]"), v)?;
        }
        if !(t.fresh_negative_share.is_finite() && (0.0..=1.0).contains(&t.fresh_negative_share)) {
            return Err(bad(
                "training.fresh_negative_share",
                t.fresh_negative_share.to_string(),
                "in [0, 1]",
            ));
        }
        if !(t.confidence.is_finite() && (0.0..1.0).contains(&t.confidence)) {
            return Err(bad(
                "training.confidence",
                t.confidence.to_string(),
                "in [0, 1)",
            ));
        }
        t.svm().validate().map_err(|e| {
            bad(
                "training.svm_c/k1/k2/negative_weight",
                e.to_string(),
                "valid SVM parameters",
            )
        })?;
        Ok(())
    }

    /// The other car's motion.
    pub fn other_motion(&self) -> ConstantVelocity {
        ConstantVelocity {
            start: self.other.start,
            velocity: self.other.velocity,
        }
    }
}

// ---------------------------------------------------------------------------
// Learned hypersurface and features
// ---------------------------------------------------------------------------

/// Features `z = (x - xo, y - yo, v cos θ - vxo, v sin θ - vyo, θ)` of the ego
/// state relative to a moving obstacle.
pub fn features(s: &RobotState, o: &ObstacleState) -> [f64; FEATURES] {
    let (sin, cos) = s[2].sin_cos();
    [
        s[0] - o.p[0],
        s[1] - o.p[1],
        s[3] * cos - o.v[0],
        s[3] * sin - o.v[1],
        wrap_angle(s[2]),
    ]
}

/// `H(z) = z^T Q z + q^T z + c` on the 5 driving features.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quadratic5 {
    /// Symmetric `Q` (5 × 5).
    #[serde(rename = "Q")]
    pub q_mat: [[f64; FEATURES]; FEATURES],
    /// Linear term `q`.
    #[serde(rename = "q")]
    pub q_vec: [f64; FEATURES],
    /// Constant `c`.
    pub c: f64,
}

impl Quadratic5 {
    /// From an SVM quadratic form of dimension 5.
    pub fn from_form(q: &QuadraticForm) -> Result<Self, DrivingError> {
        let bad = || DrivingError::Invalid {
            source_name: "model".into(),
            field: "quadratic".into(),
            value: format!("dimension {}", q.q_vec.len()),
            expected: "a 5 x 5 Q and a 5-vector q".into(),
        };
        if q.q_vec.len() != FEATURES
            || q.q_mat.len() != FEATURES
            || q.q_mat.iter().any(|r| r.len() != FEATURES)
        {
            return Err(bad());
        }
        let mut out = Self {
            q_mat: [[0.0; FEATURES]; FEATURES],
            q_vec: [0.0; FEATURES],
            c: q.c,
        };
        for i in 0..FEATURES {
            out.q_vec[i] = q.q_vec[i];
            for j in 0..FEATURES {
                out.q_mat[i][j] = q.q_mat[i][j];
            }
        }
        Ok(out)
    }

    /// From an SVM quadratic form fitted on the scaled features `z_i / s_i`:
    /// `H(z) = (z/s)ᵀ Qs (z/s) + qsᵀ (z/s) + c`, i.e. `Q_ij = Qs_ij / (s_i s_j)`,
    /// `q_i = qs_i / s_i`, the same `c` (exact up to rounding).
    pub fn from_scaled_form(
        q: &QuadraticForm,
        scale: &[f64; FEATURES],
    ) -> Result<Self, DrivingError> {
        let mut out = Self::from_form(q)?;
        for i in 0..FEATURES {
            out.q_vec[i] /= scale[i];
            for j in 0..FEATURES {
                out.q_mat[i][j] /= scale[i] * scale[j];
            }
        }
        Ok(out)
    }

    /// `H(z)` and `dH/dz = 2 Q_sym z + q`.
    pub fn value_gradient(&self, z: &[f64; FEATURES]) -> (f64, [f64; FEATURES]) {
        let mut grad = self.q_vec;
        let mut value = self.c;
        for i in 0..FEATURES {
            let mut qz = 0.0;
            for (j, zj) in z.iter().enumerate() {
                qz += 0.5 * (self.q_mat[i][j] + self.q_mat[j][i]) * zj;
            }
            grad[i] += 2.0 * qz;
            value += z[i] * (qz + self.q_vec[i]);
        }
        (value, grad)
    }
}

/// The learned row `dH/dz · z' + pH H >= 0` and `H(z)`.
///
/// `z' = (wx, wy, u2 cos θ - v sin θ u1 - aox, u2 sin θ + v cos θ u1 - aoy, u1)`
/// with `w` the relative velocity: the other car's motion enters through `w`
/// and its acceleration.
pub fn learned_row(h: &Quadratic5, s: &RobotState, o: &ObstacleState, p_h: f64) -> (Row, f64) {
    let z = features(s, o);
    let (value, g) = h.value_gradient(&z);
    let (sin, cos) = s[2].sin_cos();
    let v = s[3];
    let row = Row {
        a: [
            -g[2] * v * sin + g[3] * v * cos + g[4],
            g[2] * cos + g[3] * sin,
        ],
        c: g[0] * z[2] + g[1] * z[3] - g[2] * o.a[0] - g[3] * o.a[1] + p_h * value,
    };
    (row, value)
}

// ---------------------------------------------------------------------------
// Controller
// ---------------------------------------------------------------------------

/// Kinds of hard rows (for the `active` column of the trajectory).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowKind {
    /// Speed CBF.
    Speed,
    /// Road edge.
    Edge,
    /// Moving disk.
    Disk,
    /// Learned feasibility row.
    Learned,
}

impl RowKind {
    fn name(self) -> &'static str {
        match self {
            Self::Speed => "speed",
            Self::Edge => "edge",
            Self::Disk => "disk",
            Self::Learned => "learned",
        }
    }
}

/// One QP result.
#[derive(Clone, Debug, PartialEq)]
pub enum DriveOutcome {
    /// The optimum.
    Feasible {
        /// Control.
        u: RobotControl,
        /// Kinds of the binding hard rows (box rows excluded).
        binding: Vec<RowKind>,
        /// `H` of the learned row (if one was in the QP).
        h: Option<f64>,
    },
    /// No control in the box meets every hard row.
    Infeasible,
}

/// The driving CBF–CLF–QP: variables `(u1, u2, δ1, δ2[, slack])`, cost
/// `u1² + u2² + δ1² + δ2² (+ w slack²)`.
#[derive(Debug)]
pub struct DrivingController {
    scenario: DrivingScenario,
    solver: QpSolver,
    rows: Vec<(Row, RowKind, bool)>,
    a: Vec<f64>,
    b: Vec<f64>,
    /// Hessian diagonal and linear term, reused across solves (the labels
    /// solve millions of these QPs).
    diagonal: Vec<f64>,
    linear: Vec<f64>,
    /// Relax every learned row when the QP with them is infeasible (see
    /// [`DrivingGains::relax_on_conflict`]; default false, as for labelling).
    pub relax_on_conflict: bool,
    relaxed_on_conflict: bool,
}

impl DrivingController {
    /// A controller for `scenario`.
    pub fn new(scenario: &DrivingScenario) -> Self {
        Self {
            scenario: scenario.clone(),
            solver: QpSolver::new(6, 16),
            rows: Vec::with_capacity(12),
            a: Vec::with_capacity(16 * 6),
            b: Vec::with_capacity(16),
            diagonal: Vec::with_capacity(6),
            linear: Vec::with_capacity(6),
            relax_on_conflict: false,
            relaxed_on_conflict: false,
        }
    }

    /// Whether the last [`Self::solve`] relaxed the learned rows because the
    /// QP with them was infeasible.
    pub fn relaxed_on_conflict(&self) -> bool {
        self.relaxed_on_conflict
    }

    /// Target lane centre for the ego at `s` with the other car at `o` (lane-change logic).
    pub fn target_lane_y(&self, s: &RobotState, o: &ObstacleState) -> f64 {
        let lc = &self.scenario.lane_change;
        let gap = s[0] - o.p[0];
        let lane = if gap >= -lc.trigger_gap && gap < lc.pass_margin {
            lc.passing_lane
        } else {
            lc.ego_lane
        };
        self.scenario.road.lane_center(lane)
    }

    /// Hard rows at `s` (speed, edges, disk, one learned row per surface of
    /// `learned`, each relaxed while its own `H < 0`), as used by
    /// [`Self::solve`]. Returns the smallest `H` (None without surfaces).
    pub fn build_rows(
        &mut self,
        s: &RobotState,
        o: &ObstacleState,
        learned: &[Quadratic5],
    ) -> Result<Option<f64>, DrivingError> {
        let sc = &self.scenario;
        let g = sc.gains;
        self.rows.clear();
        for r in speed_rows(s[3], sc.limits.v_min, sc.limits.v_max, g.pv) {
            self.rows.push((r, RowKind::Speed, false));
        }
        let (lo, hi) = sc.road.ego_band();
        for e in edge_rows(s, lo, hi, g.edge_p1, g.edge_p2) {
            self.rows.push((e.row, RowKind::Edge, false));
        }
        let disk = moving_disk_row(s, o, sc.other.safe_distance, g.p1, g.p2)?;
        self.rows.push((disk.row, RowKind::Disk, false));
        let mut h_value: Option<f64> = None;
        for h in learned {
            let (row, value) = learned_row(h, s, o, g.p_h);
            if !(row.c.is_finite() && row.a.iter().all(|v| v.is_finite()) && value.is_finite()) {
                return Err(DrivingError::NotFinite("learned", *s));
            }
            self.rows.push((row, RowKind::Learned, value < 0.0));
            h_value = Some(h_value.map_or(value, |m| m.min(value)));
        }
        Ok(h_value)
    }

    /// The hard rows last built, with their kinds and whether relaxed.
    pub fn rows(&self) -> &[(Row, RowKind, bool)] {
        &self.rows
    }

    /// Solves the QP at `s` with the other car at `o` and one learned row per
    /// surface of `learned` (none: the plain CBF-QP). Each relaxed learned
    /// row has its own slack.
    pub fn solve(
        &mut self,
        s: &RobotState,
        o: &ObstacleState,
        learned: &[Quadratic5],
    ) -> Result<DriveOutcome, DrivingError> {
        let h_value = self.build_rows(s, o, learned)?;
        self.relaxed_on_conflict = false;
        let outcome = self.solve_built(s, o, h_value)?;
        let hard_learned = |r: &(Row, RowKind, bool)| r.1 == RowKind::Learned && !r.2;
        if outcome == DriveOutcome::Infeasible
            && self.relax_on_conflict
            && self.rows.iter().any(hard_learned)
        {
            for r in self.rows.iter_mut().filter(|r| r.1 == RowKind::Learned) {
                r.2 = true;
            }
            self.relaxed_on_conflict = true;
            return self.solve_built(s, o, h_value);
        }
        Ok(outcome)
    }

    /// Solves with the rows of the last [`Self::build_rows`].
    fn solve_built(
        &mut self,
        s: &RobotState,
        o: &ObstacleState,
        h_value: Option<f64>,
    ) -> Result<DriveOutcome, DrivingError> {
        let sc = &self.scenario;
        let lim = sc.limits;
        let g = sc.gains;
        let n_soft = self.rows.iter().filter(|r| r.2).count();
        let n = 4 + n_soft;
        let n_rows = 4 + self.rows.len() + 2;
        if n > self.solver.max_vars() || n_rows > self.solver.max_rows() {
            self.solver = QpSolver::new(n.max(6), n_rows.max(16));
        }
        self.diagonal.clear();
        self.diagonal.resize(4, 2.0);
        self.diagonal.resize(n, 2.0 * g.soft_weight);
        self.linear.clear();
        self.linear.resize(n, 0.0);
        self.a.clear();
        self.b.clear();
        // The k-th relaxed row (in row order) uses slack variable 4 + k.
        let mut soft_seen = 0usize;
        let mut push =
            |coef: [f64; 4], slack: bool, b: f64, av: &mut Vec<f64>, bv: &mut Vec<f64>| {
                av.extend_from_slice(&coef);
                for k in 0..n_soft {
                    av.push(if slack && k == soft_seen { 1.0 } else { 0.0 });
                }
                if slack {
                    soft_seen += 1;
                }
                bv.push(b);
            };
        push(
            [1.0, 0.0, 0.0, 0.0],
            false,
            -lim.u1_max,
            &mut self.a,
            &mut self.b,
        );
        push(
            [-1.0, 0.0, 0.0, 0.0],
            false,
            -lim.u1_max,
            &mut self.a,
            &mut self.b,
        );
        push(
            [0.0, 1.0, 0.0, 0.0],
            false,
            -lim.u2_max,
            &mut self.a,
            &mut self.b,
        );
        push(
            [0.0, -1.0, 0.0, 0.0],
            false,
            -lim.u2_max,
            &mut self.a,
            &mut self.b,
        );
        for (r, _, soft) in &self.rows {
            push(
                [r.a[0], r.a[1], 0.0, 0.0],
                *soft,
                -r.c,
                &mut self.a,
                &mut self.b,
            );
        }
        // Lane CLF through the heading reference, and speed CLF (SPEC §4 forms).
        let lc = sc.lane_change;
        let y_lane = self.target_lane_y(s, o);
        let theta_d = (-lc.k_lat * (s[1] - y_lane)).clamp(-lc.theta_max, lc.theta_max);
        let e = wrap_angle(s[2] - theta_d);
        let ev = s[3] - sc.ego.v_desired;
        // V = (e / sigma)²: 2 e u1 / sigma² + eps e² / sigma² <= delta1 (likewise for speed).
        let (sh, sv) = (
            g.heading_scale * g.heading_scale,
            g.speed_scale * g.speed_scale,
        );
        push(
            [-2.0 * e / sh, 0.0, 1.0, 0.0],
            false,
            g.clf_eps * e * e / sh,
            &mut self.a,
            &mut self.b,
        );
        push(
            [0.0, -2.0 * ev / sv, 0.0, 1.0],
            false,
            g.clf_eps * ev * ev / sv,
            &mut self.a,
            &mut self.b,
        );
        let problem = QpProblem::diagonal(&self.diagonal, &self.linear, &self.a, &self.b);
        match self.solver.solve(&problem)? {
            QpStatus::Solved => {
                let x = self.solver.x();
                let binding = self
                    .solver
                    .active_set()
                    .iter()
                    .filter(|&&i| (4..4 + self.rows.len()).contains(&i))
                    .map(|&i| self.rows[i - 4].1)
                    .collect();
                Ok(DriveOutcome::Feasible {
                    u: [x[0], x[1]],
                    binding,
                    h: h_value,
                })
            }
            QpStatus::Infeasible => Ok(DriveOutcome::Infeasible),
        }
    }
}

// ---------------------------------------------------------------------------
// Closed loop
// ---------------------------------------------------------------------------

/// One recorded step.
#[derive(Clone, Debug, PartialEq)]
pub struct DriveStep {
    /// Time.
    pub t: f64,
    /// Ego state.
    pub state: RobotState,
    /// Control (None on the infeasible step or at `t_f`).
    pub control: Option<RobotControl>,
    /// Binding hard rows.
    pub binding: Vec<RowKind>,
    /// Other car position.
    pub other: [f64; 2],
    /// `H` of the learned row.
    pub h: Option<f64>,
    /// This step's QP was infeasible.
    pub infeasible: bool,
}

/// Outcome of one overtaking run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OvertakingReport {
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
    /// Steps with the learned row relaxed (`H < 0`).
    pub relaxed_steps: usize,
    /// Steps whose learned rows were all relaxed because the QP with them was
    /// infeasible ([`DrivingGains::relax_on_conflict`]).
    pub conflict_steps: usize,
    /// Minimum speed.
    pub min_speed: f64,
}

impl OvertakingReport {
    /// Overtook: every QP feasible, never inside the disk, on the road, passed, back to `v_desired` (within 0.1).
    pub fn succeeded(&self, v_desired: f64) -> bool {
        self.all_feasible
            && self.min_clearance >= 0.0
            && self.min_edge_margin >= 0.0
            && self.passed
            && (self.final_speed - v_desired).abs() < 0.1
    }

    /// A one-line summary.
    pub fn summary(&self) -> String {
        format!(
            "{}: {} | min clearance {:.3} m | min edge margin {:.3} m | passed {} | final v {:.3} m/s, y {:.3} m | min v {:.2} | relaxed steps {} | relaxed on conflict {}",
            if self.learned {
                "with learned row"
            } else {
                "plain CBF-QP"
            },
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

/// Simulates the scenario; stops at `t_f` or at the first infeasible QP.
pub fn simulate_overtaking(
    scenario: &DrivingScenario,
    model: Option<&DrivingModel>,
) -> Result<(Vec<DriveStep>, OvertakingReport), DrivingError> {
    let motion = scenario.other_motion();
    let mut ctl = DrivingController::new(scenario);
    ctl.relax_on_conflict = scenario.gains.relax_on_conflict;
    let h: &[Quadratic5] = model.map_or(&[], |m| &m.surfaces);
    let n = (scenario.t_f / scenario.dt).round() as usize;
    let mut s: RobotState = scenario.ego.start;
    let mut steps = Vec::with_capacity(n + 1);
    let (lo, hi) = scenario.road.ego_band();
    let mut report = OvertakingReport {
        learned: model.is_some(),
        all_feasible: true,
        infeasible_at: None,
        steps: 0,
        min_clearance: f64::INFINITY,
        min_edge_margin: f64::INFINITY,
        passed: false,
        final_speed: s[3],
        final_y: s[1],
        relaxed_steps: 0,
        conflict_steps: 0,
        min_speed: s[3],
    };
    for k in 0..=n {
        let t = k as f64 * scenario.dt;
        let o = ObstacleState::of(&motion, t);
        report.min_clearance = report
            .min_clearance
            .min((s[0] - o.p[0]).hypot(s[1] - o.p[1]) - scenario.other.safe_distance);
        report.min_edge_margin = report.min_edge_margin.min((s[1] - lo).min(hi - s[1]));
        report.min_speed = report.min_speed.min(s[3]);
        report.final_speed = s[3];
        report.final_y = s[1];
        report.passed = s[0] - o.p[0] >= scenario.lane_change.pass_margin;
        if k == n {
            steps.push(DriveStep {
                t,
                state: s,
                control: None,
                binding: vec![],
                other: o.p,
                h: None,
                infeasible: false,
            });
            break;
        }
        let outcome = ctl.solve(&s, &o, h)?;
        report.steps += 1;
        match outcome {
            DriveOutcome::Feasible { u, binding, h } => {
                if h.is_some_and(|v| v < 0.0) {
                    report.relaxed_steps += 1;
                }
                if ctl.relaxed_on_conflict() {
                    report.conflict_steps += 1;
                }
                steps.push(DriveStep {
                    t,
                    state: s,
                    control: Some(u),
                    binding,
                    other: o.p,
                    h,
                    infeasible: false,
                });
                s = unicycle_exact_step(&s, &u, scenario.dt);
            }
            DriveOutcome::Infeasible => {
                report.all_feasible = false;
                report.infeasible_at = Some(t);
                steps.push(DriveStep {
                    t,
                    state: s,
                    control: None,
                    binding: vec![],
                    other: o.p,
                    h: None,
                    infeasible: true,
                });
                break;
            }
        }
    }
    Ok((steps, report))
}

/// `trajectory.csv`: `t,x,y,theta,v,u1,u2,status,active,ox,oy` (`active`: the
/// binding hard rows, `;`-separated, `-` for none).
pub fn trajectory_csv(steps: &[DriveStep]) -> String {
    let mut out = String::from("t,x,y,theta,v,u1,u2,status,active,ox,oy\n");
    for st in steps {
        let (u1, u2, status) = match st.control {
            Some(u) => (format!("{:.12}", u[0]), format!("{:.12}", u[1]), "ok"),
            None if st.infeasible => (String::new(), String::new(), "infeasible"),
            None => (String::new(), String::new(), "end"),
        };
        let active = if st.binding.is_empty() {
            "-".to_owned()
        } else {
            st.binding
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(";")
        };
        out.push_str(&format!(
            "{:.3},{:.12},{:.12},{:.12},{:.12},{},{},{},{},{:.12},{:.12}\n",
            st.t,
            st.state[0],
            st.state[1],
            st.state[2],
            st.state[3],
            u1,
            u2,
            status,
            active,
            st.other[0],
            st.other[1]
        ));
    }
    out
}

/// Runs the scenario and writes `trajectory.csv`, `snapshots.svg` and `controls.svg` to `out_dir`.
pub fn run_overtaking(
    scenario: &DrivingScenario,
    model: Option<&DrivingModel>,
    out_dir: &Path,
) -> Result<OvertakingReport, DrivingError> {
    let (steps, mut report) = simulate_overtaking(scenario, model)?;
    if report.infeasible_at.is_some() {
        // A run cut short passed nothing.
        report.passed = false;
    }
    crate::io::create_dir(out_dir)?;
    crate::io::write_atomic(
        &out_dir.join("trajectory.csv"),
        trajectory_csv(&steps).as_bytes(),
    )?;
    let road = &scenario.road;
    let lane_lines: Vec<f64> = (1..road.lanes)
        .map(|i| road.right_edge + i as f64 * road.lane_width)
        .collect();
    let mut snaps = Vec::new();
    for &ts in &scenario.snapshots {
        let Some(k) = steps.iter().rposition(|st| st.t <= ts + 1e-9) else {
            continue;
        };
        let st = &steps[k];
        let ego_x = st.state[0];
        snaps.push(RoadSnapshot {
            time: st.t,
            lane_lines: lane_lines.clone(),
            road_edges: (road.right_edge, road.left_edge()),
            x_range: (ego_x.min(st.other[0]) - 25.0, ego_x.max(st.other[0]) + 25.0),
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
                    x: st.other[0],
                    y: st.other[1],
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
        });
    }
    let title = format!(
        "{} ({})",
        scenario.name,
        if model.is_some() {
            "with learned feasibility constraint"
        } else {
            "plain CBF-QP"
        }
    );
    let svg = crate::plot::road_snapshots_svg(&title, &snaps)?;
    crate::io::write_atomic(&out_dir.join("snapshots.svg"), svg.as_bytes())?;
    let with_u: Vec<&DriveStep> = steps.iter().filter(|s| s.control.is_some()).collect();
    let t: Vec<f64> = with_u.iter().map(|s| s.t).collect();
    let series = |label: &str, f: &dyn Fn(&DriveStep) -> f64| Series {
        label: label.into(),
        t: t.clone(),
        y: with_u.iter().map(|s| f(s)).collect(),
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
            },
            TimePanel {
                y_label: "u2 [m/s^2]".into(),
                series: vec![series("u2", &|s| s.control.map_or(0.0, |u| u[1]))],
                bounds: Some((-lim.u2_max, lim.u2_max)),
            },
            TimePanel {
                y_label: "v [m/s]".into(),
                series: vec![series("v", &|s| s.state[3])],
                bounds: Some((lim.v_min, lim.v_max)),
            },
            TimePanel {
                y_label: "y [m]".into(),
                series: vec![series("y", &|s| s.state[1])],
                bounds: Some(road.ego_band()),
            },
        ],
    };
    let svg = crate::plot::time_svg(&fig)?;
    crate::io::write_atomic(&out_dir.join("controls.svg"), svg.as_bytes())?;
    Ok(report)
}

// ---------------------------------------------------------------------------
// Labelling and learning
// ---------------------------------------------------------------------------

/// A sampled situation: `(x - xo, y_ego, θ, v, v_o)`, the other car at the
/// origin of its lane (`y_o` = its start `y`) moving along the lane at `v_o`.
pub type Situation = [f64; 5];

/// Label of a situation (SPEC §8).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DriveLabel {
    /// Not admissible (some `b < 0`, `psi1 < 0` or `H < 0`).
    NotAdmissible,
    /// `N` feasible QPs in a row.
    Feasible,
    /// Some QP within `N` steps infeasible.
    Infeasible,
}

impl DriveLabel {
    fn as_i8(self) -> i8 {
        match self {
            Self::NotAdmissible => 0,
            Self::Feasible => 1,
            Self::Infeasible => -1,
        }
    }
}

fn situation_states(sc: &DrivingScenario, z: &Situation) -> (RobotState, ConstantVelocity) {
    let oy = sc.other.start[1];
    (
        [z[0], z[1], z[2], z[3]],
        ConstantVelocity {
            start: [0.0, oy],
            velocity: [z[4], 0.0],
        },
    )
}

/// Features of a situation at its start.
pub fn situation_features(sc: &DrivingScenario, z: &Situation) -> [f64; FEATURES] {
    let (s, m) = situation_states(sc, z);
    features(&s, &ObstacleState::of(&m, 0.0))
}

/// Orders the infeasible class so that the first `train_n` entries (the SVM
/// set) and the next `total - train_n` (the held-out set) each take up to
/// `share` of their slots from `fresh` (this iteration's negatives, which the
/// current surface admits), in proportion, and fill the rest from `old`.
fn fresh_first<T>(fresh: Vec<T>, old: Vec<T>, train_n: usize, total: usize, share: f64) -> Vec<T> {
    let n_fresh = fresh
        .len()
        .min((share.clamp(0.0, 1.0) * total as f64).round() as usize);
    let fresh_train = if total == 0 {
        0
    } else {
        ((n_fresh * train_n) as f64 / total as f64).round() as usize
    }
    .min(train_n);
    let fresh_held = n_fresh - fresh_train.min(n_fresh);
    let mut f = fresh.into_iter();
    let mut o = old.into_iter();
    let mut out: Vec<T> = f.by_ref().take(fresh_train).collect();
    while out.len() < train_n {
        match o.next().or_else(|| f.next()) {
            Some(v) => out.push(v),
            None => break,
        }
    }
    out.extend(f.by_ref().take(fresh_held));
    out.extend(o);
    out.extend(f);
    out
}

/// Features of a situation divided by `training.feature_scale` (what the SVM sees).
pub fn scaled_features(sc: &DrivingScenario, z: &Situation) -> [f64; FEATURES] {
    let mut f = situation_features(sc, z);
    for (fi, si) in f.iter_mut().zip(&sc.training.feature_scale) {
        *fi /= si;
    }
    f
}

/// Labels one situation at horizon `N` with one learned row per surface of
/// `h` (none: the plain QP); admissible needs every `H_k >= 0`.
pub fn label_situation(
    sc: &DrivingScenario,
    ctl: &mut DrivingController,
    z: &Situation,
    h: &[Quadratic5],
) -> Result<DriveLabel, DrivingError> {
    let (mut s, motion) = situation_states(sc, z);
    let o = ObstacleState::of(&motion, 0.0);
    let g = sc.gains;
    let (lo, hi) = sc.road.ego_band();
    let disk = moving_disk_row(&s, &o, sc.other.safe_distance, g.p1, g.p2)?;
    let edges = edge_rows(&s, lo, hi, g.edge_p1, g.edge_p2);
    let admissible = disk.b >= 0.0
        && disk.psi1 >= 0.0
        && edges.iter().all(|e| e.b >= 0.0 && e.psi1 >= 0.0)
        && admits(h, &features(&s, &o));
    if !admissible {
        return Ok(DriveLabel::NotAdmissible);
    }
    for k in 0..sc.training.horizon {
        let o = ObstacleState::of(&motion, k as f64 * sc.dt);
        match ctl.solve(&s, &o, h)? {
            DriveOutcome::Feasible { u, .. } => s = unicycle_exact_step(&s, &u, sc.dt),
            DriveOutcome::Infeasible => return Ok(DriveLabel::Infeasible),
        }
    }
    Ok(DriveLabel::Feasible)
}

/// Fisher–Yates shuffle.
fn shuffle<T, R: Rng>(v: &mut [T], rng: &mut R) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

fn uniform<R: Rng>(rng: &mut R, r: [f64; 2]) -> f64 {
    if r[1] > r[0] {
        rng.random_range(r[0]..r[1])
    } else {
        r[0]
    }
}

/// `n` situations with the along-lane gap in `dx`, from `seed`.
pub fn sample_situations(
    sc: &DrivingScenario,
    n: usize,
    dx: [f64; 2],
    seed: u64,
) -> Vec<Situation> {
    let t = &sc.training;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let gap = uniform(&mut rng, dx);
            let y = uniform(&mut rng, t.y);
            let theta = uniform(&mut rng, t.theta);
            let v = uniform(&mut rng, t.speed);
            let rel = uniform(
                &mut rng,
                [t.relative_speed[0].min(v), t.relative_speed[1].min(v)],
            );
            [gap, y, theta, v, v - rel]
        })
        .collect()
}

/// Every surface of `h` is non-negative at `z` (true without surfaces).
fn admits(h: &[Quadratic5], z: &[f64; FEATURES]) -> bool {
    h.iter().all(|q| q.value_gradient(z).0 >= 0.0)
}

fn label_all(
    sc: &DrivingScenario,
    zs: &[Situation],
    h: &[Quadratic5],
) -> Result<Vec<DriveLabel>, DrivingError> {
    zs.par_iter()
        .map_init(
            || DrivingController::new(sc),
            |ctl, z| label_situation(sc, ctl, z, h),
        )
        .collect()
}

/// A trained model of the moving type, saved as JSON. Files written before
/// `surfaces` existed carry a single `surface`; they load as one surface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, try_from = "DrivingModelFile")]
pub struct DrivingModel {
    /// Scenario it was trained on.
    pub scenario: String,
    /// Feature names, in order.
    pub features: Vec<String>,
    /// Label horizon `N`.
    pub horizon: usize,
    /// Kernel `(k1, k2)`.
    pub kernel: [f64; 2],
    /// Divisors of the features the kernel saw (`z_i / s_i`); `surface` is in the raw features.
    #[serde(default = "unit_scale")]
    pub feature_scale: [f64; FEATURES],
    /// Training seed.
    pub seed: u64,
    /// How the surfaces were combined in training.
    pub combine: Combine,
    /// Every hypersurface `H_k(z) = z^T Q_k z + q_k^T z + c_k` (raw features)
    /// whose row the QP uses, one row each (at least one).
    pub surfaces: Vec<Quadratic5>,
    /// The iteration table.
    pub table: Vec<IterationRow>,
    /// The final evaluation.
    pub evaluation: Evaluation,
}

/// The on-disk form of [`DrivingModel`]: `surfaces`, or the older single `surface`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DrivingModelFile {
    scenario: String,
    features: Vec<String>,
    horizon: usize,
    kernel: [f64; 2],
    #[serde(default = "unit_scale")]
    feature_scale: [f64; FEATURES],
    seed: u64,
    #[serde(default = "default_combine")]
    combine: Combine,
    #[serde(default)]
    surface: Option<Quadratic5>,
    #[serde(default)]
    surfaces: Option<Vec<Quadratic5>>,
    table: Vec<IterationRow>,
    evaluation: Evaluation,
}

impl TryFrom<DrivingModelFile> for DrivingModel {
    type Error = DrivingError;
    fn try_from(f: DrivingModelFile) -> Result<Self, DrivingError> {
        let invalid = |value: &str| DrivingError::Invalid {
            source_name: "model".into(),
            field: "surfaces".into(),
            value: value.into(),
            expected: "either `surfaces` (a non-empty list) or the older single `surface`".into(),
        };
        let surfaces = match (f.surface, f.surfaces) {
            (Some(one), None) => vec![one],
            (None, Some(list)) if !list.is_empty() => list,
            (None, Some(_)) => return Err(invalid("[]")),
            (None, None) => return Err(invalid("missing")),
            (Some(_), Some(_)) => return Err(invalid("both `surface` and `surfaces`")),
        };
        Ok(Self {
            scenario: f.scenario,
            features: f.features,
            horizon: f.horizon,
            kernel: f.kernel,
            feature_scale: f.feature_scale,
            seed: f.seed,
            combine: f.combine,
            surfaces,
            table: f.table,
            evaluation: f.evaluation,
        })
    }
}

impl DrivingModel {
    /// Writes the model as pretty JSON (atomically).
    pub fn save(&self, path: &Path) -> Result<(), DrivingError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| DrivingError::Json {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        crate::io::write_atomic(path, text.as_bytes())?;
        Ok(())
    }

    /// Reads a model; every coefficient must be finite.
    pub fn load(path: &Path) -> Result<Self, DrivingError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            DrivingError::Io(crate::io::IoError::Os {
                path: path.to_owned(),
                source: e,
            })
        })?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// Parses a model from JSON text.
    pub fn from_json(text: &str, path: &str) -> Result<Self, DrivingError> {
        let m: Self = serde_json::from_str(text).map_err(|e| DrivingError::Json {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        for (k, s) in m.surfaces.iter().enumerate() {
            if !(s.c.is_finite()
                && s.q_vec
                    .iter()
                    .chain(s.q_mat.iter().flatten())
                    .all(|v| v.is_finite()))
            {
                return Err(DrivingError::Invalid {
                    source_name: path.to_owned(),
                    field: format!("surfaces[{k}]"),
                    value: "non-finite coefficient".into(),
                    expected: "finite Q, q, c".into(),
                });
            }
        }
        Ok(m)
    }
}

use crate::learn::seed_for;

fn measured(count: usize, of: usize) -> Measured {
    Measured::new(count, of)
}

fn counts(labels: &[DriveLabel]) -> (usize, usize) {
    let adm = labels
        .iter()
        .filter(|l| **l != DriveLabel::NotAdmissible)
        .count();
    let inf = labels
        .iter()
        .filter(|l| **l == DriveLabel::Infeasible)
        .count();
    (adm, inf)
}

/// Feedback training of the moving type (paper §IV-C; SPEC §8): the new
/// hypersurface replaces the old (or, with `combine = "join"`, joins the
/// earlier ones: one more row), earlier infeasible states stay in the
/// training set, and extra batches are drawn while the infeasible class is
/// short. Returns the model (whose `table` is the iteration table; format it
/// with [`crate::learn::format_table`]).
pub fn train_overtaking(
    sc: &DrivingScenario,
    seed: u64,
    progress: &(dyn Fn(&str) + Sync),
) -> Result<DrivingModel, DrivingError> {
    let t = &sc.training;
    let svm = t.svm();
    // The surfaces whose rows the QP uses (one with `replace`, all so far with `join`).
    let mut h: Vec<Quadratic5> = Vec::new();
    let mut table = Vec::new();
    let mut negatives: Vec<Situation> = Vec::new();
    // The surfaces with the lowest measured rate (rate of iteration k+1 belongs to those of k).
    let mut best: Option<(f64, Vec<Quadratic5>)> = None;
    for k in 0..t.max_iterations {
        let c = t.counts(k);
        progress(&format!(
            "iteration {}: labelling {} states",
            k + 1,
            c.rate_samples
        ));
        let zs = sample_situations(sc, c.rate_samples, t.dx, seed_for(seed, k, 1));
        let labels = label_all(sc, &zs, &h)?;
        let (adm, inf) = counts(&labels);
        let rate = measured(inf, adm).value;
        progress(&format!(
            "iteration {}: rate {rate:.5} ({inf} of {adm})",
            k + 1
        ));
        if !h.is_empty() && best.as_ref().is_none_or(|(r, _)| rate < *r) {
            best = Some((rate, h.clone()));
        }
        let mut row = IterationRow {
            iteration: k + 1,
            infeasibility_rate: rate,
            admissible: adm,
            sampled: zs.len(),
            infeasible: inf,
            accuracy: None,
            train: 0,
            accuracy_samples: 0,
            support_vectors: 0,
        };
        let mut pool: Vec<(Situation, i8)> = zs
            .iter()
            .zip(&labels)
            .map(|(z, l)| (*z, l.as_i8()))
            .collect();
        // The last iteration only measures: a surface fitted there would go untested.
        let converged = wilson_upper(inf, adm, t.confidence) < t.eps;
        if converged || inf < 2 || k + 1 == t.max_iterations {
            table.push(row);
            break;
        }
        let needed = (c.train + c.accuracy) / 2;
        let mut batch = 0;
        while pool.iter().filter(|s| s.1 == -1).count() < needed && batch < t.top_up_batches {
            batch += 1;
            let extra = sample_situations(
                sc,
                c.rate_samples,
                t.dx,
                seed_for(seed, k, 16 + batch as u64),
            );
            let extra_labels = label_all(sc, &extra, &h)?;
            pool.extend(
                extra
                    .iter()
                    .zip(&extra_labels)
                    .map(|(z, l)| (*z, l.as_i8())),
            );
        }
        let mut new_negatives: Vec<Situation> =
            pool.iter().filter(|p| p.1 == -1).map(|p| p.0).collect();
        // Class-balanced split after a seeded shuffle, so that the infeasible
        // states of earlier iterations are represented (in sample order they
        // would come last and never be drawn), which keeps the new surface
        // from re-admitting regions the earlier rows had excluded.
        let mut rng = ChaCha8Rng::seed_from_u64(seed_for(seed, k, 99));
        let mut pos: Vec<Situation> = pool.iter().filter(|s| s.1 == 1).map(|s| s.0).collect();
        shuffle(&mut pos, &mut rng);
        let mut fresh = new_negatives.clone();
        shuffle(&mut fresh, &mut rng);
        let mut old = if t.keep_negatives {
            negatives.clone()
        } else {
            Vec::new()
        };
        shuffle(&mut old, &mut rng);
        negatives.append(&mut new_negatives);
        let per_class = needed.min(pos.len()).min(fresh.len() + old.len());
        let train_per =
            ((per_class as f64) * c.train as f64 / (c.train + c.accuracy) as f64).round() as usize;
        let train_per = train_per.clamp(1.min(per_class), per_class);
        let neg = if t.fresh_negative_share > 0.0 {
            fresh_first(fresh, old, train_per, per_class, t.fresh_negative_share)
        } else {
            let mut all = fresh;
            all.append(&mut old);
            shuffle(&mut all, &mut rng);
            all
        };
        let mut x = Vec::new();
        let mut y = Vec::new();
        let mut held = Vec::new();
        for (class, label) in [(&pos, 1i8), (&neg, -1i8)] {
            for s in &class[..train_per] {
                x.extend_from_slice(&scaled_features(sc, s));
                y.push(f64::from(label));
            }
            held.extend(class[train_per..per_class].iter().map(|s| (*s, label)));
        }
        let model = fit(&x, FEATURES, &y, &svm)?;
        let hk = Quadratic5::from_scaled_form(model.quadratic(), &t.feature_scale)?;
        let correct = held
            .iter()
            .filter(|(z, l)| (hk.value_gradient(&situation_features(sc, z)).0 >= 0.0) == (*l == 1))
            .count();
        row.accuracy = Some(measured(correct, held.len()).value);
        row.train = y.len();
        row.accuracy_samples = held.len();
        row.support_vectors = model.support_vectors.len();
        table.push(row);
        match t.combine {
            Combine::Join => h.push(hk),
            Combine::Replace => h = vec![hk],
        }
    }
    // A surface fitted in the last iteration has no measured rate; keep the best measured one.
    let surfaces = best
        .map(|b| b.1)
        .or_else(|| (!h.is_empty()).then_some(h))
        .ok_or_else(|| DrivingError::Invalid {
            source_name: sc.source_name.clone(),
            field: "training".into(),
            value: "no infeasible states found".into(),
            expected: "a band in which the plain QP is sometimes infeasible".into(),
        })?;
    progress("final evaluation");
    let evaluation = evaluate_surface(sc, &surfaces, seed)?;
    Ok(DrivingModel {
        scenario: sc.name.clone(),
        features: ["x - xo", "y - yo", "vx - vxo", "vy - vyo", "theta"]
            .map(String::from)
            .to_vec(),
        horizon: t.horizon,
        kernel: [t.k1, t.k2],
        feature_scale: t.feature_scale,
        seed,
        combine: t.combine,
        surfaces,
        table,
        evaluation,
    })
}

/// In-band rate, generalization and coverage (SPEC §9) of the surfaces `h`
/// (one learned row each; admissible where every `H_k >= 0`).
pub fn evaluate_surface(
    sc: &DrivingScenario,
    h: &[Quadratic5],
    seed: u64,
) -> Result<Evaluation, DrivingError> {
    let t = &sc.training;
    let test = sample_situations(sc, t.test_samples, t.dx, seed_for(seed, 1000, 2));
    let with = label_all(sc, &test, h)?;
    let (adm, inf) = counts(&with);
    let plain = label_all(sc, &test, &[])?;
    let mut feasible_plain = 0;
    let mut covered = 0;
    for (z, l) in test.iter().zip(&plain) {
        if *l == DriveLabel::Feasible {
            feasible_plain += 1;
            if admits(h, &situation_features(sc, z)) {
                covered += 1;
            }
        }
    }
    let gen_states = sample_situations(
        sc,
        t.generalization_samples,
        t.generalization_dx,
        seed_for(seed, 1000, 3),
    );
    let gen_with = label_all(sc, &gen_states, h)?;
    let gen_plain = label_all(sc, &gen_states, &[])?;
    let (gadm, ginf) = counts(&gen_with);
    let gen_in_c = gen_plain
        .iter()
        .filter(|l| **l != DriveLabel::NotAdmissible)
        .count();
    let gen_h_ok = gen_plain
        .iter()
        .zip(&gen_with)
        .filter(|(p, w)| **p != DriveLabel::NotAdmissible && **w != DriveLabel::NotAdmissible)
        .count();
    Ok(Evaluation {
        in_band_rate: measured(inf, adm),
        generalization_rate: measured(ginf, gadm),
        generalization_h_nonnegative: measured(gen_h_ok, gen_in_c),
        coverage: measured(covered, feasible_plain),
    })
}

/// Share of admissible in-band situations the plain QP labels infeasible, with counts.
pub fn plain_infeasibility(
    sc: &DrivingScenario,
    n: usize,
    seed: u64,
) -> Result<Measured, DrivingError> {
    let zs = sample_situations(sc, n, sc.training.dx, seed_for(seed, 0, 1));
    let labels = label_all(sc, &zs, &[])?;
    let (adm, inf) = counts(&labels);
    Ok(measured(inf, adm))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hocbf::{BarrierFunction, Hocbf};
    use crate::system::{ControlAffine, Scalar};
    use proptest::prelude::*;

    /// Ego robot plus the obstacle position, which moves at constant velocity (part of the drift).
    struct Augmented {
        vo: [f64; 2],
    }
    impl ControlAffine for Augmented {
        fn state_dim(&self) -> usize {
            6
        }
        fn control_dim(&self) -> usize {
            2
        }
        fn drift<D: Scalar>(&self, x: &[D], out: &mut [D]) {
            crate::system::Unicycle.drift(&x[..4], &mut out[..4]);
            out[4] = D::from(self.vo[0]);
            out[5] = D::from(self.vo[1]);
        }
        fn actuation<D: Scalar>(&self, _x: &[D], out: &mut [D]) {
            out.iter_mut().for_each(|o| *o = D::from(0.0));
            out[2 * 2] = D::from(1.0);
            out[3 * 2 + 1] = D::from(1.0);
        }
    }
    struct MovingDisk {
        r: f64,
    }
    impl BarrierFunction for MovingDisk {
        fn eval<D: Scalar>(&self, x: &[D]) -> D {
            let dx = x[0] - x[4];
            let dy = x[1] - x[5];
            (dx * dx + dy * dy).sqrt() - self.r
        }
    }
    struct Edge {
        lo: f64,
        sign: f64,
    }
    impl BarrierFunction for Edge {
        fn eval<D: Scalar>(&self, x: &[D]) -> D {
            (x[1] - self.lo) * self.sign
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3000))]
        /// The closed-form moving-disk row equals the automatic HOCBF row of the augmented system to 1e-12.
        #[test]
        fn moving_disk_row_matches_automatic(
            x in -60.0..60.0f64, y in -3.0..7.0f64, th in -0.6..0.6f64, v in 0.0..28.0f64,
            ox in -40.0..40.0f64, oy in -3.0..7.0f64, vox in -5.0..30.0f64, voy in -3.0..3.0f64,
        ) {
            let d = (x - ox).hypot(y - oy);
            prop_assume!(d > 0.5);
            let sys = Augmented { vo: [vox, voy] };
            let hocbf = Hocbf::new(MovingDisk { r: 3.0 }, vec![2.0, 0.5]).unwrap();
            let auto = hocbf.row(&sys, &[x, y, th, v, ox, oy]).unwrap();
            let o = ObstacleState { p: [ox, oy], v: [vox, voy], a: [0.0, 0.0] };
            let closed = moving_disk_row(&[x, y, th, v], &o, 3.0, 2.0, 0.5).unwrap();
            let tol = |a: f64| 1e-12 * (1.0 + a.abs());
            prop_assert!((auto.a[0] - closed.row.a[0]).abs() < tol(closed.row.a[0]));
            prop_assert!((auto.a[1] - closed.row.a[1]).abs() < tol(closed.row.a[1]));
            prop_assert!((auto.c - closed.row.c).abs() < tol(closed.row.c), "{} vs {}", auto.c, closed.row.c);
            prop_assert!((auto.psi[1] - closed.psi1).abs() < tol(closed.psi1));
        }

        /// Road-edge rows equal the automatic rows of the robot.
        #[test]
        fn edge_rows_match_automatic(y in -1.0..5.0f64, th in -0.6..0.6f64, v in 0.0..28.0f64) {
            let sys = Augmented { vo: [0.0, 0.0] };
            let closed = edge_rows(&[3.0, y, th, v], -1.0, 5.0, 1.0, 1.5);
            for (k, (lo, sign)) in [(-1.0, 1.0), (5.0, -1.0)].into_iter().enumerate() {
                let hocbf = Hocbf::new(Edge { lo, sign }, vec![1.0, 1.5]).unwrap();
                let auto = hocbf.row(&sys, &[3.0, y, th, v, 0.0, 0.0]).unwrap();
                prop_assert!((auto.a[0] - closed[k].row.a[0]).abs() < 1e-12 * (1.0 + v));
                prop_assert!((auto.a[1] - closed[k].row.a[1]).abs() < 1e-12);
                prop_assert!((auto.c - closed[k].row.c).abs() < 1e-12 * (1.0 + closed[k].row.c.abs()));
            }
        }
    }

    /// The learned row's `a . u + c` equals `dH/dt + pH H` by finite differences of a random quadratic.
    #[test]
    fn learned_row_is_the_time_derivative() {
        let mut h = Quadratic5 {
            q_mat: [[0.0; 5]; 5],
            q_vec: [0.3, -0.2, 0.1, 0.4, -0.5],
            c: 0.7,
        };
        for i in 0..5 {
            for j in 0..5 {
                h.q_mat[i][j] = 0.01 * ((i * 7 + j * 3) % 5) as f64 - 0.02;
            }
        }
        let s = [-12.0, 1.5, 0.05, 26.0];
        let m = ConstantVelocity {
            start: [0.0, 0.0],
            velocity: [16.0, 0.0],
        };
        let u = [0.1, -0.3];
        let (row, value) = learned_row(&h, &s, &ObstacleState::of(&m, 0.0), 1.0);
        let dt = 1e-6;
        let s1 = unicycle_exact_step(&s, &u, dt);
        let h1 = h
            .value_gradient(&features(&s1, &ObstacleState::of(&m, dt)))
            .0;
        let deriv = (h1 - value) / dt;
        assert!(
            (row.value(&u) - (deriv + value)).abs() < 1e-4,
            "{} vs {}",
            row.value(&u),
            deriv + value
        );
    }

    /// The raw-feature surface of an SVM fitted on scaled features equals the SVM's decision on
    /// the scaled features.
    #[test]
    fn scaled_form_folds_back_into_raw_features() {
        let scale = [10.0, 1.0, 10.0, 2.0, 0.1];
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let raw: Vec<[f64; FEATURES]> = (0..200)
            .map(|_| {
                [
                    rng.random_range(-60.0..15.0),
                    rng.random_range(-1.0..5.0),
                    rng.random_range(0.0..20.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-0.2..0.2),
                ]
            })
            .collect();
        let scaled: Vec<f64> = raw
            .iter()
            .flat_map(|z| (0..FEATURES).map(move |i| z[i] / scale[i]))
            .collect();
        let y: Vec<f64> = raw
            .iter()
            .map(|z| {
                if z[0] + 3.0 * z[1] - z[2] < -20.0 {
                    -1.0
                } else {
                    1.0
                }
            })
            .collect();
        let model = fit(&scaled, FEATURES, &y, &SvmParams::default()).unwrap();
        let h = Quadratic5::from_scaled_form(model.quadratic(), &scale).unwrap();
        for (z, zs) in raw.iter().zip(scaled.chunks_exact(FEATURES)) {
            let want = model.decision(zs);
            let got = h.value_gradient(z).0;
            assert!(
                (got - want).abs() < 1e-9 * (1.0 + want.abs()),
                "{got} vs {want}"
            );
        }
    }

    /// `fresh_first` gives each of the SVM and held-out parts its share of fresh negatives.
    #[test]
    fn fresh_negatives_take_their_share() {
        let fresh: Vec<u32> = (0..100).collect();
        let old: Vec<u32> = (1000..3000).collect();
        let order = fresh_first(fresh.clone(), old.clone(), 800, 1000, 0.5);
        assert_eq!(order.len(), 2100);
        let is_fresh = |v: &u32| *v < 1000;
        // 100 fresh, all kept; 80 to the SVM part, 20 to the held-out part.
        assert_eq!(order[..800].iter().filter(|v| is_fresh(v)).count(), 80);
        assert_eq!(order[800..1000].iter().filter(|v| is_fresh(v)).count(), 20);
        // Many fresh: capped at half of each part.
        let fresh: Vec<u32> = (0..900).collect();
        let order = fresh_first(fresh, old, 800, 1000, 0.5);
        assert_eq!(order[..800].iter().filter(|v| is_fresh(v)).count(), 400);
        assert_eq!(order[800..1000].iter().filter(|v| is_fresh(v)).count(), 100);
    }

    #[test]
    fn scenario_loads_and_validates() {
        let sc = DrivingScenario::load("overtaking").unwrap();
        assert_eq!(sc.limits.v_max, 28.0);
        let mut bad = sc.clone();
        bad.road.lane_width = -4.0;
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("road.lane_width"), "{err}");
        let mut bad = sc.clone();
        bad.training.feature_scale[4] = 0.0;
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("training.feature_scale[4]"), "{err}");
        let mut bad = sc.clone();
        bad.training.fresh_negative_share = 1.5;
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("training.fresh_negative_share"), "{err}");
        let mut bad = sc.clone();
        bad.training.confidence = 1.0;
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("training.confidence"), "{err}");
        let text = OVERTAKING_TOML.replace("t_f = 12.0", "t_f = 12.0\nbogus = 1");
        assert!(DrivingScenario::from_toml(&text, "x").is_err());
    }

    #[test]
    fn combine_parses_and_the_shipped_file_joins() {
        let sc = DrivingScenario::load("overtaking").unwrap();
        assert_eq!(sc.training.combine, Combine::Join);
        assert!(sc.gains.relax_on_conflict);
        let text = OVERTAKING_TOML.replace("combine = \"join\"", "combine = \"replace\"");
        let sc = DrivingScenario::from_toml(&text, "x").unwrap();
        assert_eq!(sc.training.combine, Combine::Replace);
        let text = OVERTAKING_TOML.replace("combine = \"join\"", "combine = \"both\"");
        let err = DrivingScenario::from_toml(&text, "x")
            .unwrap_err()
            .to_string();
        assert!(err.contains("combine"), "{err}");
    }

    fn test_surface(c: f64) -> Quadratic5 {
        Quadratic5 {
            q_mat: [[0.0; 5]; 5],
            q_vec: [0.0, -1.0, 0.0, 0.0, 0.0],
            c,
        }
    }

    fn test_model(surfaces: Vec<Quadratic5>) -> DrivingModel {
        let m = measured(0, 1);
        DrivingModel {
            scenario: "overtaking".into(),
            features: vec![],
            horizon: 30,
            kernel: [0.9, 0.4],
            feature_scale: [1.0; FEATURES],
            seed: 1,
            combine: Combine::Join,
            surfaces,
            table: vec![],
            evaluation: Evaluation {
                in_band_rate: m,
                generalization_rate: m,
                generalization_h_nonnegative: m,
                coverage: m,
            },
        }
    }

    /// Models list every surface; a file with the older single `surface` loads as one surface;
    /// neither, both, an empty list or a non-finite coefficient is rejected, naming the field.
    #[test]
    fn model_files_old_and_new() {
        let model = test_model(vec![test_surface(1.0), test_surface(2.0)]);
        let json = serde_json::to_string(&model).unwrap();
        assert_eq!(DrivingModel::from_json(&json, "m").unwrap(), model);
        let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
        let obj = v.as_object_mut().unwrap();
        let list = obj.remove("surfaces").unwrap();
        obj.remove("combine");
        obj.insert("surface".into(), list[0].clone());
        let old = DrivingModel::from_json(&v.to_string(), "old").unwrap();
        assert_eq!(old.surfaces, vec![test_surface(1.0)]);
        assert_eq!(old.combine, Combine::Replace);
        let obj = v.as_object_mut().unwrap();
        obj.insert("surfaces".into(), list.clone());
        let err = DrivingModel::from_json(&v.to_string(), "both")
            .unwrap_err()
            .to_string();
        assert!(err.contains("surfaces"), "{err}");
        let obj = v.as_object_mut().unwrap();
        obj.remove("surface");
        obj.insert("surfaces".into(), serde_json::json!([]));
        assert!(DrivingModel::from_json(&v.to_string(), "empty").is_err());
        let obj = v.as_object_mut().unwrap();
        obj.remove("surfaces");
        assert!(DrivingModel::from_json(&v.to_string(), "none").is_err());
        let text = json.replacen("\"c\":2.0", "\"c\":1e999", 1);
        assert!(text != json);
        assert!(DrivingModel::from_json(&text, "inf").is_err());
    }

    /// One learned row per surface, each relaxed while its own `H < 0` with its own slack.
    #[test]
    fn one_row_per_surface_each_relaxed_by_its_own_h() {
        let sc = DrivingScenario::load("overtaking").unwrap();
        let mut ctl = DrivingController::new(&sc);
        let o = ObstacleState {
            p: [60.0, 0.0],
            v: [16.0, 0.0],
            a: [0.0, 0.0],
        };
        let s = [0.0, 1.0, 0.0, 28.0];
        // H = c - y: at y = 1 the first is >= 0 (hard), the other two < 0 (relaxed).
        let hs = [test_surface(3.0), test_surface(0.5), test_surface(-2.0)];
        let h = ctl.build_rows(&s, &o, &hs).unwrap();
        assert_eq!(h, Some(-3.0));
        let learned: Vec<bool> = ctl
            .rows()
            .iter()
            .filter(|r| r.1 == RowKind::Learned)
            .map(|r| r.2)
            .collect();
        assert_eq!(learned, vec![false, true, true]);
        let DriveOutcome::Feasible { h, .. } = ctl.solve(&s, &o, &hs).unwrap() else {
            panic!("infeasible");
        };
        assert_eq!(h, Some(-3.0));
        // Many surfaces grow the solver beyond its initial size.
        let many: Vec<Quadratic5> = (0..20).map(|k| test_surface(-(k as f64))).collect();
        assert!(matches!(
            ctl.solve(&s, &o, &many).unwrap(),
            DriveOutcome::Feasible { .. }
        ));
    }

    /// A hard learned row that no control can meet makes the QP infeasible;
    /// with `relax_on_conflict` it is relaxed on that step only, and the
    /// controller says so.
    #[test]
    fn relax_on_conflict_relaxes_only_a_conflicting_learned_row() {
        let sc = DrivingScenario::load("overtaking").unwrap();
        let mut ctl = DrivingController::new(&sc);
        let o = ObstacleState {
            p: [60.0, 0.0],
            v: [16.0, 0.0],
            a: [0.0, 0.0],
        };
        // H = 1.5 - y = 0.5 >= 0 (hard); its row -v sin(theta) + pH H = -0.9 has no
        // control term at all.
        let s = [0.0, 1.0, 0.05, 28.0];
        let hs = [test_surface(1.5)];
        ctl.relax_on_conflict = false;
        assert_eq!(ctl.solve(&s, &o, &hs).unwrap(), DriveOutcome::Infeasible);
        assert!(!ctl.relaxed_on_conflict());
        ctl.relax_on_conflict = true;
        assert!(matches!(
            ctl.solve(&s, &o, &hs).unwrap(),
            DriveOutcome::Feasible { .. }
        ));
        assert!(ctl.relaxed_on_conflict());
        // Heading straight, the row is met and nothing is relaxed.
        let straight = [0.0, 1.0, 0.0, 28.0];
        assert!(matches!(
            ctl.solve(&straight, &o, &hs).unwrap(),
            DriveOutcome::Feasible { .. }
        ));
        assert!(!ctl.relaxed_on_conflict());
    }

    /// Far behind the other car in the free lane the QP is feasible; the rows are met at the optimum.
    #[test]
    fn qp_feasibility_sanity() {
        let sc = DrivingScenario::load("overtaking").unwrap();
        let mut ctl = DrivingController::new(&sc);
        let o = ObstacleState {
            p: [80.0, 0.0],
            v: [16.0, 0.0],
            a: [0.0, 0.0],
        };
        let s = [0.0, 0.0, 0.0, 28.0];
        let DriveOutcome::Feasible { u, .. } = ctl.solve(&s, &o, &[]).unwrap() else {
            panic!("expected feasible");
        };
        assert!(u[0].abs() <= 0.2 + 1e-12 && u[1].abs() <= 0.5 + 1e-12);
        for (r, _, _) in ctl.rows() {
            assert!(r.value(&u) >= -1e-9);
        }
        // 4 m behind at 20 m/s closing speed, straight on: no control in the box avoids it.
        let o = ObstacleState {
            p: [8.0, 0.0],
            v: [8.0, 0.0],
            a: [0.0, 0.0],
        };
        assert_eq!(ctl.solve(&s, &o, &[]).unwrap(), DriveOutcome::Infeasible);
    }
}

#[cfg(test)]
mod closed_loop_tests {
    use super::*;

    /// Without the learned row the QP goes infeasible; with it (trained from seed 1) the ego
    /// overtakes: every QP feasible, never inside the disk, on the road, back to 28 m/s.
    #[test]
    fn learned_row_makes_overtaking_feasible() {
        let sc = DrivingScenario::load("overtaking").unwrap();
        let (_, plain) = simulate_overtaking(&sc, None).unwrap();
        assert!(plain.infeasible_at.is_some(), "{}", plain.summary());
        let model = train_overtaking(&sc, 1, &|_| {}).unwrap();
        let json = serde_json::to_string(&model).unwrap();
        let model = DrivingModel::from_json(&json, "mem").unwrap();
        let (_, learned) = simulate_overtaking(&sc, Some(&model)).unwrap();
        assert!(learned.succeeded(sc.ego.v_desired), "{}", learned.summary());
        assert!(
            learned.all_feasible && learned.min_clearance >= 0.0 && learned.min_edge_margin >= 0.0
        );
    }
}
