//! The CBF–CLF–QP of the robot (paper eqs. "obj" and "objf", SPEC §5).
//!
//! Variables `x = (u1, u2, delta1, delta2)`, cost `u1² + u2² + delta1² + delta2²`
//! (`H = I`, `p0 = 1`), written for the solver as `0.5 x^T P x` with `P = 2I`.
//! Rows, all as `A x >= b`:
//! - the control box `|u1| <= u1_max`, `|u2| <= u2_max` (dropped by `relax_bounds`),
//! - the speed CBFs and, for every active disk, its HOCBF (SPEC §3),
//! - for every active obstacle of a learned type, the feasibility row
//!   `dH/dz . z' + pH H(z) >= 0` (paper eq. "feaset", SPEC §8),
//! - the two relaxed CLFs (SPEC §4), which the deltas can always meet.
//!
//! One option changes the heading CLF only: the detour tie-break
//! ([`ControllerSettings::detour_clearance`], [`detour_heading`]), off by default
//! and in the shipped scenarios (`simulate --detour-clearance`, and the
//! `detour` rows of `reproduce` on robot-irregular), aims the heading CLF at
//! the edge of the obstacles' angular shadow when a close disk hides the
//! destination, which removes the CLF–CBF standstill on a disk's near side that
//! no barrier row (disk or learned) can remove.
//!
//! "Feasible" is decided by the QP solver with tolerance 1e-9 (SPEC §5); an
//! infeasible QP is an outcome ([`QpOutcome::Infeasible`]), not an error.
//! Buffers are allocated once per controller and reused on every step (the
//! detour tie-break, off by default, allocates two small vectors per step).

use thiserror::Error;

use crate::barrier::{ClfRows, Row, RowError, braking_row, circle_row, speed_rows, wrap_angle};
use crate::qp::{QpError, QpProblem, QpSolver, QpStatus};
use crate::system::{RobotControl, RobotState};

/// Control and state limits of the robot (SPEC §1).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotLimits {
    /// Turn-rate bound `|u1| <= u1_max` in rad/s (default: 0.2).
    pub u1_max: f64,
    /// Acceleration bound `|u2| <= u2_max` in m/s² (default: 0.5).
    pub u2_max: f64,
    /// Minimum speed in m/s, enforced by a CBF (default: 0).
    pub v_min: f64,
    /// Maximum speed in m/s, enforced by a CBF (default: 2).
    pub v_max: f64,
}

impl Default for RobotLimits {
    fn default() -> Self {
        Self {
            u1_max: 0.2,
            u2_max: 0.5,
            v_min: 0.0,
            v_max: 2.0,
        }
    }
}

/// Gains of the barrier and Lyapunov rows (SPEC §3, §4, §8).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// `alpha1(b) = p1 b` of the disk HOCBF (default: 2).
    pub p1: f64,
    /// `alpha2(psi1) = p2 psi1` of the disk HOCBF (default: 0.5).
    pub p2: f64,
    /// Gain of the first-order speed CBFs (default: 1).
    pub pv: f64,
    /// CLF rate `eps` (default: 10).
    pub clf_eps: f64,
    /// Distance in m below which the desired speed falls linearly to 0 (default: 10).
    pub slow_radius: f64,
    /// Gain `pH` of the learned feasibility row (default: 1).
    pub p_h: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            p1: 2.0,
            p2: 0.5,
            pv: 1.0,
            clf_eps: 10.0,
            slow_radius: 10.0,
            p_h: 1.0,
        }
    }
}

/// A learned hypersurface `H(z) = z^T Q z + q^T z + c` on the static-type
/// features `z = (x - xo, y - yo, wrap(θ), v)` (SPEC §7–8).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quadratic4 {
    /// Symmetric `Q`.
    #[serde(rename = "Q")]
    pub q_mat: [[f64; 4]; 4],
    /// Linear term `q`.
    #[serde(rename = "q")]
    pub q_vec: [f64; 4],
    /// Constant `c`.
    pub c: f64,
}

impl Quadratic4 {
    /// `H(z)` and `dH/dz = 2 Q z + q` (with `Q` symmetrised).
    pub fn value_gradient(&self, z: &[f64; 4]) -> (f64, [f64; 4]) {
        let mut grad = self.q_vec;
        let mut value = self.c;
        for i in 0..4 {
            let qz: f64 = (0..4)
                .map(|j| 0.5 * (self.q_mat[i][j] + self.q_mat[j][i]) * z[j])
                .sum();
            grad[i] += 2.0 * qz;
            value += z[i] * (qz + self.q_vec[i]);
        }
        (value, grad)
    }
}

/// Length scale `k` of the polar distance feature `k / d` (m).
pub const POLAR_LENGTH_SCALE: f64 = 10.0;

/// The features `z` a learned hypersurface is a function of (SPEC §7).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeatureMap {
    /// The paper's `z = (x - xo, y - yo, wrap(θ), v)` (default).
    #[default]
    Relative,
    /// `z = (k/d, cos φ, sin φ, v)` with `k` = [`POLAR_LENGTH_SCALE`]: inverse
    /// distance to the reference point and the heading `φ = θ - β` relative to
    /// the bearing `β` of the reference point. Invariant under rotation about
    /// the reference, so only for types that are (a single disk centred
    /// there). The inverse distance keeps `H` from bending negative far away:
    /// with `d` itself, `H >= 0` held on 0.988 of the generalization band, with
    /// `k/d` on 1.000 (robot-regular, training seeds 1–4).
    Polar,
    /// `z = (x - xo, y - yo, wrap(φ), v)`: the paper's position features with the
    /// heading `φ = θ - β` relative to the bearing `β` of the reference point in
    /// place of the raw `θ`, so that "heading at the obstacle" is one region of
    /// `z` whatever the side (a quadratic in raw `θ` cannot express it), while
    /// `dx, dy` keep the orientation a non-circular type needs.
    Bearing,
}

impl FeatureMap {
    /// Feature names, in order.
    pub fn names(&self) -> [&'static str; 4] {
        match self {
            Self::Relative => ["dx", "dy", "theta", "v"],
            Self::Polar => ["k_over_d", "cos_phi", "sin_phi", "v"],
            Self::Bearing => ["dx", "dy", "phi", "v"],
        }
    }

    /// `z(s)` and the Jacobian `dz/ds` (rows: features; columns: `x, y, θ, v`).
    pub fn features_jacobian(
        &self,
        s: &RobotState,
        reference: [f64; 2],
    ) -> ([f64; 4], [[f64; 4]; 4]) {
        let dx = s[0] - reference[0];
        let dy = s[1] - reference[1];
        match self {
            Self::Relative => (
                [dx, dy, wrap_angle(s[2]), s[3]],
                [
                    [1.0, 0.0, 0.0, 0.0],
                    [0.0, 1.0, 0.0, 0.0],
                    [0.0, 0.0, 1.0, 0.0],
                    [0.0, 0.0, 0.0, 1.0],
                ],
            ),
            Self::Polar => {
                let d2 = dx * dx + dy * dy;
                let d = d2.sqrt();
                // β = atan2(-dy, -dx) points at the reference: dβ/dx = -dy/d², dβ/dy = dx/d².
                let phi = s[2] - (-dy).atan2(-dx);
                let (sp, cp) = phi.sin_cos();
                let dphi = [dy / d2, -dx / d2, 1.0, 0.0];
                let k = POLAR_LENGTH_SCALE;
                (
                    [k / d, cp, sp, s[3]],
                    [
                        [-k * dx / (d * d2), -k * dy / (d * d2), 0.0, 0.0],
                        [-sp * dphi[0], -sp * dphi[1], -sp, 0.0],
                        [cp * dphi[0], cp * dphi[1], cp, 0.0],
                        [0.0, 0.0, 0.0, 1.0],
                    ],
                )
            }
            Self::Bearing => {
                let d2 = dx * dx + dy * dy;
                let phi = wrap_angle(s[2] - (-dy).atan2(-dx));
                (
                    [dx, dy, phi, s[3]],
                    [
                        [1.0, 0.0, 0.0, 0.0],
                        [0.0, 1.0, 0.0, 0.0],
                        [dy / d2, -dx / d2, 1.0, 0.0],
                        [0.0, 0.0, 0.0, 1.0],
                    ],
                )
            }
        }
    }

    /// The map whose [`Self::names`] are `names`.
    pub fn from_names(names: &[String]) -> Option<Self> {
        [Self::Relative, Self::Polar, Self::Bearing]
            .into_iter()
            .find(|m| m.names().iter().zip(names).all(|(a, b)| a == b) && names.len() == 4)
    }

    /// `z(s)`.
    pub fn features(&self, s: &RobotState, reference: [f64; 2]) -> [f64; 4] {
        self.features_jacobian(s, reference).0
    }
}

/// Features of a robot state relative to a static obstacle's reference point
/// (the paper's [`FeatureMap::Relative`]).
pub fn static_features(s: &RobotState, reference: [f64; 2]) -> [f64; 4] {
    FeatureMap::Relative.features(s, reference)
}

/// The feasibility row of `H` at `s` (SPEC §8) and the value `H(z)`.
///
/// `dH/dz . z' + pH H >= 0` with `z' = (dz/ds) (f(s) + g(s) u)`, where for the
/// robot `f = (v cos θ, v sin θ, 0, 0)` and `g u = (0, 0, u1, u2)`; for the
/// relative features this is `z' = (v cos θ, v sin θ, u1, u2)`.
pub fn learned_row(
    h: &Quadratic4,
    map: FeatureMap,
    s: &RobotState,
    reference: [f64; 2],
    p_h: f64,
) -> (Row, f64) {
    let (z, jac) = map.features_jacobian(s, reference);
    let (value, grad) = h.value_gradient(&z);
    // dH/ds = grad^T J.
    let mut dh_ds = [0.0; 4];
    for (i, g) in grad.iter().enumerate() {
        for j in 0..4 {
            dh_ds[j] += g * jac[i][j];
        }
    }
    let (sin, cos) = s[2].sin_cos();
    let row = Row {
        a: [dh_ds[2], dh_ds[3]],
        c: dh_ds[0] * s[3] * cos + dh_ds[1] * s[3] * sin + p_h * value,
    };
    (row, value)
}

/// Heading target of the detour tie-break (closed loop only, off by default):
/// the edge of the obstacles' angular shadow nearest the current heading, when
/// a disk closer than `clearance` hides the destination; `None` otherwise.
///
/// The heading CLF of SPEC §4 pulls toward `γ = atan2(yd - y, xd - x)`. When
/// the destination lies behind a disk, a CBF–CLF–QP equilibrium appears on the
/// disk's near side: the disk row (or a learned row) forbids moving along `γ`,
/// the robot slows to `v = 0`, and at `v = 0` nothing in the QP rewards the turn
/// to a tangent, so it stays (a well-known deadlock of CBF–CLF–QPs; no barrier
/// row can remove it, since barriers only forbid). The tie-break changes only
/// the target of the heading CLF, never a hard row, so safety and feasibility
/// are untouched:
/// - every disk is seen from `p` as the angular interval `β ± α` about its
///   bearing `β`, `α = asin(min(1, r/d))` (`π/2` on or inside the safe circle);
/// - the tie-break is active when the segment from `p` to the destination
///   meets a disk whose clearance `d - r` is below `clearance`;
/// - the intervals of that disk and of every disk overlapping it in angle (and
///   nearer than the destination) are merged, so a cluster of overlapping disks
///   is passed as one shadow, not as a gap between them;
/// - the target is the edge of the merged shadow nearest the current heading
///   (so the robot keeps the side it is already turning to, and keeps it along
///   the way: the nearest edge stays nearest as the robot follows it).
///
/// Returns `None` when nothing blocks the destination or the shadow closes all
/// around (no edge to follow). General: it uses only the active disks, the
/// destination and the state, no map-specific data.
///
/// ```
/// use feasible::controller::{ActiveDisk, detour_heading};
/// // A disk between the robot and the destination, the robot heading slightly left:
/// let disk = ActiveDisk { center: [10.0, 0.0], radius: 7.0 };
/// let t = detour_heading(&[0.0, 0.0, 0.1, 1.0], [20.0, 0.0], &[disk], 5.0).unwrap();
/// assert!((t - (0.7f64).asin()).abs() < 1e-12);
/// // Farther than the activation clearance, or not in the way: no detour.
/// assert_eq!(detour_heading(&[-10.0, 0.0, 0.0, 1.0], [20.0, 0.0], &[disk], 5.0), None);
/// assert_eq!(detour_heading(&[0.0, 0.0, 0.0, 1.0], [0.0, 20.0], &[disk], 5.0), None);
/// ```
pub fn detour_heading(
    s: &RobotState,
    dest: [f64; 2],
    disks: &[ActiveDisk],
    clearance: f64,
) -> Option<f64> {
    let (x, y, theta) = (s[0], s[1], s[2]);
    let gx = dest[0] - x;
    let gy = dest[1] - y;
    let goal_dist = gx.hypot(gy);
    if !(goal_dist.is_finite() && goal_dist > 0.0 && theta.is_finite()) {
        return None;
    }
    let gamma = gy.atan2(gx);
    // Interval [lo, hi] of each relevant disk, in angle relative to γ, and whether
    // the segment p -> dest meets the disk.
    let mut intervals: Vec<(f64, f64, bool)> = Vec::with_capacity(disks.len());
    let mut trigger = false;
    for disk in disks {
        let dx = disk.center[0] - x;
        let dy = disk.center[1] - y;
        let d = dx.hypot(dy);
        if !(d.is_finite() && d > 0.0) || d - disk.radius >= goal_dist {
            continue;
        }
        let alpha = (disk.radius / d).min(1.0).asin();
        let offset = wrap_angle(dy.atan2(dx) - gamma);
        // Closest point of the segment to the centre: projection clamped to [0, goal_dist].
        let along = (dx * gx + dy * gy) / goal_dist;
        let t = along.clamp(0.0, goal_dist);
        let cx = t * gx / goal_dist - dx;
        let cy = t * gy / goal_dist - dy;
        let blocks = cx.hypot(cy) < disk.radius;
        if blocks && d - disk.radius < clearance {
            trigger = true;
        }
        intervals.push((offset - alpha, offset + alpha, blocks));
    }
    if !trigger {
        return None;
    }
    // The shadow containing γ (relative angle 0): start from the blocking disks,
    // grow by every overlapping interval until nothing changes.
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    let mut used = vec![false; intervals.len()];
    for (k, iv) in intervals.iter().enumerate() {
        if iv.2 {
            lo = lo.min(iv.0);
            hi = hi.max(iv.1);
            used[k] = true;
        }
    }
    loop {
        let mut grew = false;
        for (k, iv) in intervals.iter().enumerate() {
            if !used[k] && iv.0 <= hi && iv.1 >= lo {
                lo = lo.min(iv.0);
                hi = hi.max(iv.1);
                used[k] = true;
                grew = true;
            }
        }
        if !grew {
            break;
        }
    }
    if hi - lo >= 2.0 * std::f64::consts::PI {
        return None;
    }
    let left = gamma + hi;
    let right = gamma + lo;
    let target = if wrap_angle(theta - left).abs() <= wrap_angle(theta - right).abs() {
        left
    } else {
        right
    };
    Some(wrap_angle(target))
}

/// Everything the controller needs besides the state.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerSettings {
    /// Control and speed limits.
    pub limits: RobotLimits,
    /// Row gains.
    pub gains: Gains,
    /// Drop the control box (paper Fig. 4b) (default: false).
    pub relax_bounds: bool,
    /// Relax a learned row while its `H(z) < 0` (default: true).
    ///
    /// A state outside `H >= 0` (an obstacle first sensed there) makes the hard
    /// row `dH/dz . z' >= -pH H > 0` demand a climb the bounds may not allow;
    /// the relaxed row steers back into `H >= 0` at a cost `soft_weight · s²` on
    /// its slack `s` and never makes the QP infeasible (SPEC §11).
    pub soften_outside: bool,
    /// Weight of the slack of a relaxed learned row (default: 1e4).
    pub soft_weight: f64,
    /// Gain `k` of a minimum-braking-distance CBF added beside every disk HOCBF
    /// (default: `None`, no such row); see [`crate::barrier::braking_row`].
    pub braking_cbf_gain: Option<f64>,
    /// Activation clearance `w` (m) of the detour tie-break of the heading CLF
    /// (default: `None`, the SPEC §4 heading `atan2(yd - y, xd - x)` always);
    /// see [`detour_heading`].
    pub detour_clearance: Option<f64>,
}

impl Default for ControllerSettings {
    fn default() -> Self {
        Self {
            limits: RobotLimits::default(),
            gains: Gains::default(),
            relax_bounds: false,
            soften_outside: true,
            soft_weight: 1e4,
            braking_cbf_gain: None,
            detour_clearance: None,
        }
    }
}

/// The result of one QP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QpOutcome {
    /// The unique optimum.
    Feasible {
        /// Optimal control `(u1, u2)`.
        u: RobotControl,
        /// CLF relaxations `(delta1, delta2)`.
        delta: [f64; 2],
    },
    /// No control in the box meets every hard row.
    Infeasible,
}

impl QpOutcome {
    /// The control, if feasible.
    pub fn control(&self) -> Option<RobotControl> {
        match self {
            Self::Feasible { u, .. } => Some(*u),
            Self::Infeasible => None,
        }
    }
}

/// Errors that stop a controller step (never "infeasible", which is an outcome).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ControlError {
    /// A disk row is undefined at the state.
    #[error(transparent)]
    Row(#[from] RowError),
    /// The QP solver rejected its input.
    #[error("QP solver: {0}")]
    Qp(#[from] QpError),
    /// A learned row is not finite at the state.
    #[error("learned feasibility row is not finite at state {0:?}")]
    LearnedNotFinite(RobotState),
}

/// A disk put into the QP: centre and safe radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveDisk {
    /// Centre.
    pub center: [f64; 2],
    /// Safe distance `r`.
    pub radius: f64,
}

/// A learned row put into the QP: its hypersurface and the obstacle's reference point.
#[derive(Clone, Copy, Debug)]
pub struct ActiveLearned<'a> {
    /// The hypersurface.
    pub h: &'a Quadratic4,
    /// Its features.
    pub features: FeatureMap,
    /// The obstacle reference point (the origin of its features).
    pub reference: [f64; 2],
}

/// The robot CBF–CLF–QP with its reusable buffers.
#[derive(Debug)]
pub struct RobotController {
    /// Settings in force.
    pub settings: ControllerSettings,
    solver: QpSolver,
    a: Vec<f64>,
    b: Vec<f64>,
    hard: Vec<Row>,
    /// Per entry of `hard`: relaxed with a slack variable.
    soft: Vec<bool>,
    diagonal: Vec<f64>,
    linear: Vec<f64>,
    /// Heading target of the detour tie-break at the state of the last
    /// [`Self::solve`] (`None`: toward the destination).
    heading_target: Option<f64>,
}

impl RobotController {
    /// A controller whose buffers hold up to `max_hard_rows` disk and learned rows
    /// before they grow (growth happens only when more obstacles become active).
    pub fn new(settings: ControllerSettings, max_hard_rows: usize) -> Self {
        let rows = max_hard_rows + 8;
        Self {
            settings,
            solver: QpSolver::new(4 + max_hard_rows, rows),
            a: Vec::with_capacity(4 * rows),
            b: Vec::with_capacity(rows),
            hard: Vec::with_capacity(rows),
            soft: Vec::with_capacity(rows),
            diagonal: Vec::with_capacity(rows + 4),
            linear: Vec::with_capacity(rows + 4),
            heading_target: None,
        }
    }

    /// Constraint rows (speed, disks, learned) at `s`, as last built by [`Self::solve`].
    pub fn hard_rows(&self) -> &[Row] {
        &self.hard
    }

    /// The last QP handed to the solver: Hessian diagonal, `A` (row-major) and `b`
    /// of `min 0.5 x^T P x  s.t.  A x >= b` (for benchmarks and reference solvers).
    pub fn last_problem(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.diagonal, &self.a, &self.b)
    }

    /// Which of [`Self::hard_rows`] were relaxed (learned rows with `H < 0`).
    pub fn relaxed_rows(&self) -> &[bool] {
        &self.soft
    }

    /// Builds the hard rows at `s` into the internal buffer.
    pub fn build_hard_rows(
        &mut self,
        s: &RobotState,
        disks: &[ActiveDisk],
        learned: &[ActiveLearned<'_>],
    ) -> Result<(), ControlError> {
        let g = self.settings.gains;
        let lim = self.settings.limits;
        self.hard.clear();
        self.soft.clear();
        self.heading_target = None;
        self.hard
            .extend_from_slice(&speed_rows(s[3], lim.v_min, lim.v_max, g.pv));
        for d in disks {
            self.hard
                .push(circle_row(s, d.center, d.radius, g.p1, g.p2)?.row);
            if let Some(k) = self.settings.braking_cbf_gain {
                self.hard
                    .push(braking_row(s, d.center, d.radius, lim.u2_max, k)?);
            }
        }
        self.soft.resize(self.hard.len(), false);
        for l in learned {
            let (row, value) = learned_row(l.h, l.features, s, l.reference, g.p_h);
            if !(row.c.is_finite()
                && row.a[0].is_finite()
                && row.a[1].is_finite()
                && value.is_finite())
            {
                return Err(ControlError::LearnedNotFinite(*s));
            }
            self.hard.push(row);
            self.soft.push(self.settings.soften_outside && value < 0.0);
        }
        Ok(())
    }

    /// Solves the QP at `s` toward `dest` with the given active disks and learned rows.
    pub fn solve(
        &mut self,
        s: &RobotState,
        dest: [f64; 2],
        disks: &[ActiveDisk],
        learned: &[ActiveLearned<'_>],
    ) -> Result<QpOutcome, ControlError> {
        self.build_hard_rows(s, disks, learned)?;
        self.heading_target = self
            .settings
            .detour_clearance
            .and_then(|w| detour_heading(s, dest, disks, w));
        self.solve_built(s, dest)
    }

    /// The heading target the detour tie-break chose at the last [`Self::solve`]
    /// (`None`: the CLF steered toward the destination).
    pub fn detour_target(&self) -> Option<f64> {
        self.heading_target
    }

    /// Solves with the rows already in the buffer (see [`Self::build_hard_rows`]).
    pub fn solve_built(
        &mut self,
        s: &RobotState,
        dest: [f64; 2],
    ) -> Result<QpOutcome, ControlError> {
        let lim = self.settings.limits;
        let g = self.settings.gains;
        let n_soft = self.soft.iter().filter(|v| **v).count();
        let n = 4 + n_soft;
        self.diagonal.clear();
        self.diagonal.extend_from_slice(&[2.0; 4]);
        self.diagonal.resize(n, 2.0 * self.settings.soft_weight);
        self.linear.clear();
        self.linear.resize(n, 0.0);
        self.a.clear();
        self.b.clear();
        // Row `coef . (u1, u2, delta1, delta2) + slack >= b`, zero-padded to n columns.
        let push =
            |coef: [f64; 4], slack: Option<usize>, b: f64, av: &mut Vec<f64>, bv: &mut Vec<f64>| {
                av.extend_from_slice(&coef);
                for j in 0..n_soft {
                    av.push(if slack == Some(j) { 1.0 } else { 0.0 });
                }
                bv.push(b);
            };
        if !self.settings.relax_bounds {
            push(
                [1.0, 0.0, 0.0, 0.0],
                None,
                -lim.u1_max,
                &mut self.a,
                &mut self.b,
            );
            push(
                [-1.0, 0.0, 0.0, 0.0],
                None,
                -lim.u1_max,
                &mut self.a,
                &mut self.b,
            );
            push(
                [0.0, 1.0, 0.0, 0.0],
                None,
                -lim.u2_max,
                &mut self.a,
                &mut self.b,
            );
            push(
                [0.0, -1.0, 0.0, 0.0],
                None,
                -lim.u2_max,
                &mut self.a,
                &mut self.b,
            );
        }
        let mut next_slack = 0;
        for (r, &soft) in self.hard.iter().zip(&self.soft) {
            let slack = soft.then(|| {
                next_slack += 1;
                next_slack - 1
            });
            push(
                [r.a[0], r.a[1], 0.0, 0.0],
                slack,
                -r.c,
                &mut self.a,
                &mut self.b,
            );
        }
        let clf = ClfRows::toward(s, dest, lim.v_max, g.slow_radius, g.clf_eps);
        let e = match self.heading_target {
            Some(target) => wrap_angle(s[2] - target),
            None => clf.heading_error,
        };
        let ev = clf.speed_error;
        // 2 e u1 + eps e² <= delta1  <=>  -2 e u1 + delta1 >= eps e².
        push(
            [-2.0 * e, 0.0, 1.0, 0.0],
            None,
            clf.eps * e * e,
            &mut self.a,
            &mut self.b,
        );
        push(
            [0.0, -2.0 * ev, 0.0, 1.0],
            None,
            clf.eps * ev * ev,
            &mut self.a,
            &mut self.b,
        );
        let m = self.b.len();
        if n > self.solver.max_vars() || m > self.solver.max_rows() {
            // More active obstacles than sized for: grow once, then reuse.
            self.solver =
                QpSolver::new(n.max(self.solver.max_vars()), m.max(self.solver.max_rows()));
        }
        let problem = QpProblem::diagonal(&self.diagonal, &self.linear, &self.a, &self.b);
        match self.solver.solve(&problem)? {
            QpStatus::Solved => {
                let x = self.solver.x();
                Ok(QpOutcome::Feasible {
                    u: [x[0], x[1]],
                    delta: [x[2], x[3]],
                })
            }
            QpStatus::Infeasible => Ok(QpOutcome::Infeasible),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::unicycle_exact_step;
    use proptest::prelude::*;

    fn random_quadratic(seed: &[f64; 8]) -> Quadratic4 {
        let mut q_mat = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                q_mat[i][j] = 0.1 * (seed[(i + 2 * j) % 8] - 0.5) * (1.0 + (i * j) as f64 * 0.1);
            }
        }
        Quadratic4 {
            q_mat,
            q_vec: [seed[0] - 0.5, seed[1] - 0.5, seed[2] - 0.5, seed[3] - 0.5],
            c: seed[4],
        }
    }

    proptest! {
        /// The learned row is `dH/dt + pH H` along the flow: compare with a
        /// central difference of `H` along the exact step, for both feature maps.
        #[test]
        fn learned_row_is_the_time_derivative(
            x in -20.0..20.0f64, y in -20.0..20.0f64, th in -3.0..3.0f64, v in 0.0..2.0f64,
            u1 in -0.2..0.2f64, u2 in -0.5..0.5f64,
            seed in proptest::array::uniform8(0.0..1.0f64),
        ) {
            prop_assume!(x.hypot(y) > 1.0);
            let h = random_quadratic(&seed);
            for map in [FeatureMap::Relative, FeatureMap::Polar, FeatureMap::Bearing] {
                let s = [x, y, th, v];
                let (row, value) = learned_row(&h, map, &s, [0.0, 0.0], 1.0);
                let eps = 1e-5;
                let fwd = unicycle_exact_step(&s, &[u1, u2], eps);
                let bwd = unicycle_exact_step(&s, &[u1, u2], -eps);
                let hf = h.value_gradient(&map.features(&fwd, [0.0, 0.0])).0;
                let hb = h.value_gradient(&map.features(&bwd, [0.0, 0.0])).0;
                let numeric = (hf - hb) / (2.0 * eps) + value;
                let analytic = row.value(&[u1, u2]);
                prop_assert!((numeric - analytic).abs() < 1e-5 * (1.0 + analytic.abs()), "{map:?}: {numeric} vs {analytic}");
            }
        }
    }

    #[test]
    fn polar_features_are_rotation_invariant() {
        let s = [3.0, 4.0, 0.3, 1.5];
        let z = FeatureMap::Polar.features(&s, [0.0, 0.0]);
        let a: f64 = 1.1;
        let (sa, ca) = a.sin_cos();
        let rotated = [ca * 3.0 - sa * 4.0, sa * 3.0 + ca * 4.0, 0.3 + a, 1.5];
        let zr = FeatureMap::Polar.features(&rotated, [0.0, 0.0]);
        for i in 0..4 {
            assert!((z[i] - zr[i]).abs() < 1e-12);
        }
        // Heading straight at the centre: phi = 0.
        let toward = FeatureMap::Polar.features(&[-5.0, 0.0, 0.0, 1.0], [0.0, 0.0]);
        assert!((toward[1] - 1.0).abs() < 1e-15 && toward[2].abs() < 1e-15);
        assert_eq!(toward[0], POLAR_LENGTH_SCALE / 5.0);
    }

    #[test]
    fn names_round_trip() {
        for m in [FeatureMap::Relative, FeatureMap::Polar, FeatureMap::Bearing] {
            let names: Vec<String> = m.names().iter().map(|s| s.to_string()).collect();
            assert_eq!(FeatureMap::from_names(&names), Some(m));
        }
        assert_eq!(FeatureMap::from_names(&["a".into()]), None);
    }

    /// The detour target is the edge of the merged shadow of overlapping disks
    /// nearest the heading: a pair seen from the side is passed as one obstacle.
    #[test]
    fn detour_merges_overlapping_disks() {
        // The irregular pair, the robot south-west of it heading east-north-east,
        // the destination beyond the junction (robot-irregular case 1, t = 15 s).
        let pair = [
            ActiveDisk {
                center: [22.0, 28.0],
                radius: 7.0,
            },
            ActiveDisk {
                center: [31.0, 19.0],
                radius: 7.0,
            },
        ];
        let s = [20.8, 16.5, 0.4, 1.0];
        let t = detour_heading(&s, [40.0, 40.0], &pair, 5.0).unwrap();
        // The right edge of the lower disk's interval, not its left edge (which
        // points into the junction between the two disks).
        let (dx, dy): (f64, f64) = (31.0 - 20.8, 19.0 - 16.5);
        let right = dy.atan2(dx) - (7.0 / dx.hypot(dy)).asin();
        assert!((t - right).abs() < 1e-12, "{t} vs {right}");
        // Heading the other way, the far edge of the upper disk.
        let t = detour_heading(&[20.8, 16.5, 2.0, 1.0], [40.0, 40.0], &pair, 5.0).unwrap();
        let (dx, dy): (f64, f64) = (22.0 - 20.8, 28.0 - 16.5);
        let left = dy.atan2(dx) + (7.0 / dx.hypot(dy)).asin();
        assert!((t - left).abs() < 1e-12, "{t} vs {left}");
        // Disks all around: no edge, no detour.
        let ring: Vec<ActiveDisk> = (0..8)
            .map(|k| {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                ActiveDisk {
                    center: [8.0 * a.cos(), 8.0 * a.sin()],
                    radius: 7.0,
                }
            })
            .collect();
        assert_eq!(
            detour_heading(&[0.0, 0.0, 0.0, 1.0], [30.0, 1.0], &ring, 5.0),
            None
        );
    }

    /// With the tie-break on, only the heading CLF's target changes.
    #[test]
    fn detour_changes_only_the_heading_target() {
        let disk = [ActiveDisk {
            center: [10.0, 0.5],
            radius: 7.0,
        }];
        let s = [1.0, 0.0, 0.0, 0.5];
        let mut off = RobotController::new(ControllerSettings::default(), 2);
        let mut on = RobotController::new(
            ControllerSettings {
                detour_clearance: Some(5.0),
                ..ControllerSettings::default()
            },
            2,
        );
        let a = off.solve(&s, [20.0, 0.0], &disk, &[]).unwrap();
        let b = on.solve(&s, [20.0, 0.0], &disk, &[]).unwrap();
        assert_eq!(off.detour_target(), None);
        let target = on.detour_target().unwrap();
        assert!(target < 0.0, "{target}");
        assert_eq!(off.hard_rows(), on.hard_rows());
        let (QpOutcome::Feasible { u: ua, .. }, QpOutcome::Feasible { u: ub, .. }) = (a, b) else {
            panic!("both feasible");
        };
        // Toward the goal the CLF holds the heading (e = 0); the detour turns right.
        assert!(ub[0] < ua[0], "{ua:?} {ub:?}");
    }

    /// Outside `H >= 0` a learned row that no control can meet is relaxed, not infeasible.
    #[test]
    fn learned_row_is_soft_only_outside() {
        let impossible = Quadratic4 {
            q_mat: [[0.0; 4]; 4],
            q_vec: [0.0, 0.0, 0.0, 0.0],
            c: -1.0,
        };
        let s = [0.0, 0.0, 0.0, 1.0];
        let learned = [ActiveLearned {
            h: &impossible,
            features: FeatureMap::Relative,
            reference: [10.0, 10.0],
        }];
        let mut soft = RobotController::new(ControllerSettings::default(), 2);
        assert!(matches!(
            soft.solve(&s, [5.0, 0.0], &[], &learned).unwrap(),
            QpOutcome::Feasible { .. }
        ));
        assert_eq!(soft.relaxed_rows(), &[false, false, true]);
        let mut hard = RobotController::new(
            ControllerSettings {
                soften_outside: false,
                ..ControllerSettings::default()
            },
            2,
        );
        assert_eq!(
            hard.solve(&s, [5.0, 0.0], &[], &learned).unwrap(),
            QpOutcome::Infeasible
        );
    }
}
