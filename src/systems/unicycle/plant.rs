//! The robot's CBF–CLF–QP as a [`Plant`] (paper eqs. "obj" and "objf";
//! `docs/method.md`, section 5): variables `(u1, u2, delta1, delta2)`, cost
//! `u1² + u2² + delta1² + delta2²`; rows: the control box `|u1| <= u1_max`,
//! `|u2| <= u2_max` (dropped by `relax_bounds`), the speed CBFs, for every
//! active obstacle the HOCBF of each of its disks (and, as a baseline option,
//! a braking-distance CBF), the learned feasibility rows, and the two relaxed
//! CLFs, which the deltas can always meet.
//!
//! One option changes the heading CLF only: the detour tie-break
//! ([`ControllerSettings::detour_clearance`], [`detour_heading`]), off in
//! these settings' default and in labels, on (at `v_max / u1_max`) in the
//! default closed loop of a scenario ([`crate::systems::unicycle::Scenario::detour_clearance`]).
//! The same heading target is the robot's escape from a standstill
//! (`docs/method.md`, section 4.1).

use crate::core::barrier::{Row, wrap_angle};
use crate::core::clf::ClfRow;
use crate::core::closed_loop::Escape;
use crate::core::controller::{CbfQp, CbfQpSettings, InputBounds, RowError, RowTag};
use crate::core::learned::Hypersurface;
use crate::core::plant::{Plant, Scene, slide_escape};
use crate::systems::unicycle::dynamics::{RobotState, Unicycle};
use crate::systems::unicycle::features::{RobotFeatures, learned_rows};
use crate::systems::unicycle::obstacle::RobotObstacle;
use crate::systems::unicycle::rows::{
    ActiveDisk, ClfRows, braking_row, circle_row_trig, detour_heading, speed_rows,
};

/// Margin (m, m/s) of the early-stop bound of [`RobotPlant`]'s `settled`.
const SETTLED_MARGIN: f64 = 1e-6;

/// Control and state limits of the robot (`docs/method.md`, section 1).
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

/// Gains of the barrier and Lyapunov rows (`docs/method.md`, sections 3, 4, 8).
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

/// Everything the robot controller needs besides the state.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerSettings {
    /// Control and speed limits.
    pub limits: RobotLimits,
    /// Row gains.
    pub gains: Gains,
    /// Drop the control box (paper Fig. 4b) (default: false).
    pub relax_bounds: bool,
    /// Relax a learned row while its `H(z) < 0` (default: true; see
    /// [`CbfQpSettings::soften_learned_outside`]).
    pub soften_outside: bool,
    /// Weight of the slack of a relaxed learned row (default: 1e4).
    pub soft_weight: f64,
    /// Gain `k` of a minimum-braking-distance CBF added beside every disk HOCBF
    /// (default: `None`, no such row); see [`braking_row`].
    pub braking_cbf_gain: Option<f64>,
    /// Activation clearance `w` (m) of the detour tie-break of the heading CLF
    /// (default: `None`: the heading `atan2(yd - y, xd - x)` always); see
    /// [`detour_heading`].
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

/// The robot among disk obstacles.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotPlant {
    settings: ControllerSettings,
    qp: CbfQpSettings<2>,
    dt: f64,
    /// The state-independent part of `settled`, computed once from
    /// `settings` and `dt` (`None`: the bound does not apply).
    settled_bound: Option<SettledBound>,
}

/// Constants of [`RobotPlant`]'s `settled` bound (a function of the settings and `dt`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct SettledBound {
    /// `speed · dt` with `speed = max(|v_max|, |v_min|) + margin`.
    step_reach: f64,
    /// The distance the bound needs beyond the safe radius (with its margin).
    need: f64,
}

impl RobotPlant {
    /// The two CLF rows toward `goal`, the heading aimed at `heading` when given.
    fn push_clfs(&self, goal: &[f64; 2], x: &[f64; 4], heading: Option<f64>, qp: &mut CbfQp<2>) {
        let (lim, g) = (self.settings.limits, self.settings.gains);
        let clf = ClfRows::toward(x, *goal, lim.v_max, g.slow_radius, g.clf_eps);
        let e = match heading {
            Some(target) => wrap_angle(x[2] - target),
            None => clf.heading_error,
        };
        let ev = clf.speed_error;
        // V = e²: 2 e u1 + eps e² <= delta1; V = ev²: 2 ev u2 + eps ev² <= delta2.
        qp.push_clf(ClfRow {
            a: [2.0 * e, 0.0],
            c: clf.eps * e * e,
        });
        qp.push_clf(ClfRow {
            a: [0.0, 2.0 * ev],
            c: clf.eps * ev * ev,
        });
    }

    /// The plant with `settings` and step `dt`.
    pub fn new(settings: ControllerSettings, dt: f64) -> Self {
        let lim = settings.limits;
        let qp = CbfQpSettings {
            bounds: if settings.relax_bounds {
                InputBounds::Unbounded
            } else {
                InputBounds::symmetric([lim.u1_max, lim.u2_max])
            },
            soften_learned_outside: settings.soften_outside,
            soft_weight: settings.soft_weight,
            ..CbfQpSettings::default()
        };
        let g = settings.gains;
        let usable = !settings.relax_bounds
            && settings.braking_cbf_gain.is_none()
            && g.p1 > 0.0
            && g.p2 > 0.0
            && g.pv >= 1e-3
            && g.pv * dt <= 1.0
            && dt > 0.0
            && lim.v_min <= lim.v_max;
        let settled_bound = usable.then(|| {
            let speed = lim.v_max.abs().max(lim.v_min.abs()) + SETTLED_MARGIN;
            SettledBound {
                step_reach: speed * dt,
                need: ((g.p1 + g.p2 + lim.u1_max) * speed + lim.u2_max) / (g.p1 * g.p2)
                    + SETTLED_MARGIN,
            }
        });
        Self {
            settings,
            qp,
            dt,
            settled_bound,
        }
    }

    /// The controller settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// The step `dt`.
    pub fn dt_value(&self) -> f64 {
        self.dt
    }
}

impl Plant<4, 2> for RobotPlant {
    type System = Unicycle;
    type Obstacle = RobotObstacle;
    type Goal = [f64; 2];
    type Features = RobotFeatures;

    fn system(&self) -> &Unicycle {
        &Unicycle
    }
    fn dt(&self) -> f64 {
        self.dt
    }
    fn qp_settings(&self) -> &CbfQpSettings<2> {
        &self.qp
    }
    fn p_h(&self) -> f64 {
        self.settings.gains.p_h
    }
    #[inline]
    fn state_rows(&self, x: &[f64; 4], _t: f64, qp: &mut CbfQp<2>) -> Result<(), RowError> {
        let (lim, g) = (self.settings.limits, self.settings.gains);
        for (k, r) in speed_rows(x[3], lim.v_min, lim.v_max, g.pv)
            .iter()
            .enumerate()
        {
            qp.push_barrier(r, RowTag::new("speed", k));
        }
        Ok(())
    }
    fn obstacle_rows(
        &self,
        o: &RobotObstacle,
        index: usize,
        x: &[f64; 4],
        _t: f64,
        qp: &mut CbfQp<2>,
    ) -> Result<(), RowError> {
        let g = self.settings.gains;
        let trig = x[2].sin_cos();
        for d in &o.disks {
            let row = circle_row_trig(x, trig, d.center, d.radius, g.p1, g.p2)?;
            qp.push_barrier(&row, RowTag::new("disk", index));
            if let Some(k) = self.settings.braking_cbf_gain {
                let row = braking_row(x, d.center, d.radius, self.settings.limits.u2_max, k)?;
                qp.push_hard(row, RowTag::new("braking", index));
            }
        }
        Ok(())
    }
    fn objective(
        &self,
        goal: &[f64; 2],
        x: &[f64; 4],
        _t: f64,
        scene: Scene<'_, RobotObstacle>,
        qp: &mut CbfQp<2>,
    ) -> Result<(), RowError> {
        let detour = self
            .settings
            .detour_clearance
            .and_then(|w| detour_heading(x, *goal, &active_disks(scene), w));
        self.push_clfs(goal, x, detour, qp);
        Ok(())
    }
    /// At rest in front of a disk the disk row does not see the turn rate,
    /// so the generic slide turns in place while the heading CLF turns back.
    /// The escape aims the heading CLF at the edge of the disks' shadow
    /// ([`detour_heading`] at any clearance) while a disk hides the
    /// destination; a standstill no disk explains (a learned row alone)
    /// gets the generic slide.
    fn escape_objective(
        &self,
        goal: &[f64; 2],
        x: &[f64; 4],
        t: f64,
        scene: Scene<'_, RobotObstacle>,
        escape: &Escape<2>,
        qp: &mut CbfQp<2>,
    ) -> Result<bool, RowError> {
        match detour_heading(x, *goal, &active_disks(scene), f64::INFINITY) {
            Some(target) => {
                self.push_clfs(goal, x, Some(target), qp);
                Ok(true)
            }
            None => slide_escape(self, goal, x, t, scene, escape, qp),
        }
    }
    fn learned_rows(
        &self,
        features: &RobotFeatures,
        surfaces: &[Hypersurface],
        x: &[f64; 4],
        _t: f64,
        o: &RobotObstacle,
        emit: &mut dyn FnMut(Row<2>, f64) -> Result<(), RowError>,
    ) -> Result<(), RowError> {
        learned_rows(surfaces, *features, x, o, self.settings.gains.p_h, emit)
    }
    /// Every disk row holds for every control in the box over the next
    /// `steps` steps (so the speed rows, which `u2 = 0` meets, decide
    /// nothing either; `docs/method.md`, section 8). With `|v| <= V`,
    /// `d >= D` and `b = d - r`, the row `a1 u1 + a2 u2 + c >= 0` has
    /// `|a1| <= V`, `|a2| <= 1` and
    /// `c = v²(1 - (m/d)²)/d + (p1 + p2) v m/d + p1 p2 b >= p1 p2 (D - r) - (p1 + p2) V`,
    /// so it holds on the whole box when
    /// `p1 p2 (D - r) >= (p1 + p2 + u1_max) V + u2_max`. `V` bounds the speed
    /// over the horizon (the speed CBFs keep `v` within `[v_min, v_max]` up
    /// to the solver tolerance, given `pv dt <= 1` and `pv >= 1e-3`), and `D` is the distance
    /// now less what `V` covers in `steps` steps. A margin of `1e-6` covers
    /// rounding. `false` with the box dropped, a braking row, or gains
    /// outside the range this bound assumes.
    fn settled(&self, x: &[f64; 4], _t: f64, obstacles: &[RobotObstacle], steps: usize) -> bool {
        // The checks on the settings and the constants are in `settled_bound`.
        let Some(SettledBound { step_reach, need }) = self.settled_bound else {
            return false;
        };
        let lim = self.settings.limits;
        if !x.iter().all(|v| v.is_finite()) {
            return false;
        }
        let v = x[3];
        if !(lim.v_min..=lim.v_max).contains(&v) {
            return false;
        }
        let reach = step_reach * steps as f64 + SETTLED_MARGIN;
        obstacles.iter().flat_map(|o| &o.disks).all(|d| {
            let far = d.radius + need + reach;
            let (dx, dy) = (x[0] - d.center[0], x[1] - d.center[1]);
            dx * dx + dy * dy >= far * far
        })
    }
    fn clearance(&self, o: &RobotObstacle, x: &[f64; 4], _t: f64) -> f64 {
        o.disks
            .iter()
            .map(|d| (x[0] - d.center[0]).hypot(x[1] - d.center[1]) - d.radius)
            .fold(f64::INFINITY, f64::min)
    }
    fn goal_distance(&self, goal: &[f64; 2], x: &[f64; 4]) -> Option<f64> {
        Some((x[0] - goal[0]).hypot(x[1] - goal[1]))
    }
}

/// Every disk of the scene's active obstacles.
fn active_disks(scene: Scene<'_, RobotObstacle>) -> Vec<ActiveDisk> {
    scene
        .active()
        .flat_map(|(_, o)| o.disks.iter().copied())
        .collect()
}

/// The heading target the detour tie-break would choose at `x` (for figures
/// and tests; `None`: the CLF steers toward the destination).
pub fn detour_target(
    settings: &ControllerSettings,
    x: &RobotState,
    goal: [f64; 2],
    disks: &[ActiveDisk],
) -> Option<f64> {
    settings
        .detour_clearance
        .and_then(|w| detour_heading(x, goal, disks, w))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::controller::QpOutcome;
    use crate::core::plant::{Learned, plant_qp, step_qp};
    use crate::core::system::ControlAffine;
    use crate::systems::unicycle::rows::circle_row;

    fn obstacle(center: [f64; 2]) -> RobotObstacle {
        RobotObstacle::new(
            center,
            vec![ActiveDisk {
                center,
                radius: 7.0,
            }],
            0,
        )
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(3000))]
        /// Where `settled` says so, every disk row holds at every corner of the
        /// box (hence on all of it) at every step of the closed loop that
        /// follows, and every QP is feasible.
        #[test]
        fn settled_is_a_proof(
            dist in 12.0..40.0f64, bearing in -3.2..3.2f64, th in -3.2..3.2f64,
            v in 0.0..2.0f64, share in 0.0..=1.0f64, gx in -30.0..30.0f64, gy in -30.0..30.0f64,
        ) {
            let plant = RobotPlant::new(ControllerSettings::default(), 0.1);
            let pair = RobotObstacle::new(
                [0.0, 0.0],
                vec![
                    ActiveDisk { center: [-4.5, 4.5], radius: 7.0 },
                    ActiveDisk { center: [4.5, -4.5], radius: 7.0 },
                ],
                0,
            );
            let obstacles = [pair];
            let mut x = [dist * bearing.cos(), dist * bearing.sin(), th, v];
            // The longest horizon it settles (at most 120 steps), then a share of it.
            let longest = (0..=120).rev().find(|&n| plant.settled(&x, 0.0, &obstacles, n));
            proptest::prop_assume!(longest.is_some_and(|n| n >= 1));
            let steps = ((longest.unwrap_or(1) as f64 * share).ceil() as usize).max(1);
            proptest::prop_assert!(plant.settled(&x, 0.0, &obstacles, steps));
            let scene = Scene { obstacles: &obstacles, active: &[0] };
            let mut q = plant_qp(&plant, 4, 2);
            let g = plant.settings().gains;
            for _ in 0..steps {
                for d in &obstacles[0].disks {
                    let r = circle_row(&x, d.center, d.radius, g.p1, g.p2).unwrap().row;
                    for u in [[0.2, 0.5], [0.2, -0.5], [-0.2, 0.5], [-0.2, -0.5]] {
                        proptest::prop_assert!(r.value(&u) > 0.0, "{x:?}");
                    }
                }
                let out = step_qp(&plant, &mut q, &x, 0.0, &[gx, gy], scene, &[None]).unwrap();
                let Some(u) = out.control() else {
                    return Err(proptest::test_runner::TestCaseError::fail(format!("infeasible at {x:?}")));
                };
                x = plant.system().step(&x, &u, 0.0, 0.1);
            }
        }
    }

    /// Inside the reach of the horizon, or with the box dropped, no early stop.
    #[test]
    fn settled_needs_distance_and_the_box() {
        let plant = RobotPlant::new(ControllerSettings::default(), 0.1);
        let obstacles = [obstacle([0.0, 0.0])];
        // Needs 7 + 5.9 + 0.2 per step (with v_max = 2, dt = 0.1).
        assert!(plant.settled(&[25.0, 0.0, 0.0, 2.0], 0.0, &obstacles, 60));
        assert!(!plant.settled(&[24.8, 0.0, 0.0, 0.0], 0.0, &obstacles, 60));
        assert!(plant.settled(&[13.2, 0.0, 0.0, 1.0], 0.0, &obstacles, 1));
        let relaxed = RobotPlant::new(
            ControllerSettings {
                relax_bounds: true,
                ..ControllerSettings::default()
            },
            0.1,
        );
        assert!(!relaxed.settled(&[100.0, 0.0, 0.0, 1.0], 0.0, &obstacles, 1));
    }

    /// With the tie-break on, only the heading CLF changes.
    #[test]
    fn detour_changes_only_the_heading_target() {
        let obstacles = [obstacle([10.0, 0.5])];
        let scene = Scene {
            obstacles: &obstacles,
            active: &[0],
        };
        let s = [1.0, 0.0, 0.0, 0.5];
        let off = RobotPlant::new(ControllerSettings::default(), 0.1);
        let on = RobotPlant::new(
            ControllerSettings {
                detour_clearance: Some(5.0),
                ..ControllerSettings::default()
            },
            0.1,
        );
        let (mut qa, mut qb) = (plant_qp(&off, 4, 2), plant_qp(&on, 4, 2));
        let a = step_qp(&off, &mut qa, &s, 0.0, &[20.0, 0.0], scene, &[None]).unwrap();
        let b = step_qp(&on, &mut qb, &s, 0.0, &[20.0, 0.0], scene, &[None]).unwrap();
        let target = detour_target(on.settings(), &s, [20.0, 0.0], &obstacles[0].disks).unwrap();
        assert!(target < 0.0, "{target}");
        assert_eq!(qa.rows(), qb.rows());
        let (QpOutcome::Feasible { u: ua }, QpOutcome::Feasible { u: ub }) = (a, b) else {
            panic!("both feasible");
        };
        // Toward the goal the CLF holds the heading (e = 0); the detour turns right.
        assert!(ub[0] < ua[0], "{ua:?} {ub:?}");
    }

    /// Outside `H >= 0` a learned row that no control can meet is relaxed, not infeasible.
    #[test]
    fn learned_row_is_soft_only_outside() {
        let impossible = Hypersurface::new(vec![vec![0.0; 4]; 4], vec![0.0; 4], -1.0).unwrap();
        let learned = Learned {
            features: RobotFeatures::Relative,
            surfaces: vec![impossible],
        };
        let far = RobotObstacle::new([10.0, 10.0], Vec::new(), 0);
        let obstacles = [far];
        let scene = Scene {
            obstacles: &obstacles,
            active: &[0],
        };
        let s = [0.0, 0.0, 0.0, 1.0];
        let soft = RobotPlant::new(ControllerSettings::default(), 0.1);
        let mut q = plant_qp(&soft, 4, 2);
        let out = step_qp(
            &soft,
            &mut q,
            &s,
            0.0,
            &[5.0, 0.0],
            scene,
            &[Some(&learned)],
        )
        .unwrap();
        assert!(matches!(out, QpOutcome::Feasible { .. }));
        let relaxed: Vec<bool> = q.rows().iter().map(|r| r.soft).collect();
        assert_eq!(relaxed, [false, false, true]);
        let hard = RobotPlant::new(
            ControllerSettings {
                soften_outside: false,
                ..ControllerSettings::default()
            },
            0.1,
        );
        let mut q = plant_qp(&hard, 4, 2);
        assert_eq!(
            step_qp(
                &hard,
                &mut q,
                &s,
                0.0,
                &[5.0, 0.0],
                scene,
                &[Some(&learned)]
            )
            .unwrap(),
            QpOutcome::Infeasible
        );
        assert_eq!(q.blocking(), vec![RowTag::new("learned", 0)]);
    }
}
