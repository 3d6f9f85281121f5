//! The car's CBF–CLF–QP as a [`Plant`] (paper §V-B; `docs/method.md`,
//! sections 5 and 7): the robot's cost, the control box, the speed CBFs, the
//! road edges and the other car's moving disk as HOCBFs, one learned row per
//! surface, each relaxed (own slack) while its own `H_k < 0`, and the lane
//! and speed CLFs, the lane through a heading reference
//! `θ_d = clamp(-k (y - y_lane), ±θ_max)`.
//!
//! The learned features and their rows are in [`crate::systems::car::features`].

use crate::core::barrier::{Row, wrap_angle};
use crate::core::clf::ClfRow;
use crate::core::controller::{CbfQp, CbfQpSettings, InputBounds, RowError, RowTag};
use crate::core::learned::Hypersurface;
use crate::core::plant::{Plant, Scene};
use crate::systems::car::features::{CarFeatures, MovingDisk, learned_rows};
use crate::systems::car::rows::{ObstacleState, edge_rows, moving_disk_row};
use crate::systems::car::scenario::DrivingScenario;
use crate::systems::unicycle::rows::speed_rows;
use crate::systems::unicycle::{RobotState, Unicycle};

/// The ego car on the road with the other car.
#[derive(Clone, Debug, PartialEq)]
pub struct CarPlant {
    scenario: DrivingScenario,
    qp: CbfQpSettings<2>,
}

impl CarPlant {
    /// The plant of `scenario`; `closed_loop` turns on the closed-loop-only
    /// relaxation of conflicting learned rows ([`crate::systems::car::scenario::DrivingGains::relax_on_conflict`]).
    pub fn new(scenario: &DrivingScenario, closed_loop: bool) -> Self {
        let lim = scenario.limits;
        let qp = CbfQpSettings {
            bounds: InputBounds::symmetric([lim.u1_max, lim.u2_max]),
            soften_learned_outside: true,
            soft_weight: scenario.gains.soft_weight,
            relax_on_conflict: closed_loop && scenario.gains.relax_on_conflict,
            ..CbfQpSettings::default()
        };
        Self {
            scenario: scenario.clone(),
            qp,
        }
    }

    /// The scenario.
    pub fn scenario(&self) -> &DrivingScenario {
        &self.scenario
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
}

impl Plant<4, 2> for CarPlant {
    type System = Unicycle;
    type Obstacle = MovingDisk;
    type Goal = ();
    type Features = CarFeatures;

    fn system(&self) -> &Unicycle {
        &Unicycle
    }
    fn dt(&self) -> f64 {
        self.scenario.dt
    }
    fn qp_settings(&self) -> &CbfQpSettings<2> {
        &self.qp
    }
    fn p_h(&self) -> f64 {
        self.scenario.gains.p_h
    }
    fn state_rows(&self, x: &[f64; 4], _t: f64, qp: &mut CbfQp<2>) -> Result<(), RowError> {
        let sc = &self.scenario;
        let g = sc.gains;
        for (k, r) in speed_rows(x[3], sc.limits.v_min, sc.limits.v_max, g.pv)
            .iter()
            .enumerate()
        {
            qp.push_barrier(r, RowTag::new("speed", k));
        }
        let (lo, hi) = sc.road.ego_band();
        for (k, e) in edge_rows(x, lo, hi, g.edge_p1, g.edge_p2)
            .iter()
            .enumerate()
        {
            qp.push_barrier(e, RowTag::new("edge", k));
        }
        Ok(())
    }
    fn obstacle_rows(
        &self,
        o: &MovingDisk,
        index: usize,
        x: &[f64; 4],
        t: f64,
        qp: &mut CbfQp<2>,
    ) -> Result<(), RowError> {
        let g = self.scenario.gains;
        let row = moving_disk_row(x, &o.at(t), o.safe_distance, g.p1, g.p2)?;
        qp.push_barrier(&row, RowTag::new("disk", index));
        Ok(())
    }
    fn objective(
        &self,
        _goal: &(),
        x: &[f64; 4],
        t: f64,
        scene: Scene<'_, MovingDisk>,
        qp: &mut CbfQp<2>,
    ) -> Result<(), RowError> {
        let sc = &self.scenario;
        let g = sc.gains;
        let lc = sc.lane_change;
        let y_lane = match scene.active().next() {
            Some((_, o)) => self.target_lane_y(x, &o.at(t)),
            None => sc.road.lane_center(lc.ego_lane),
        };
        let theta_d = (-lc.k_lat * (x[1] - y_lane)).clamp(-lc.theta_max, lc.theta_max);
        let e = wrap_angle(x[2] - theta_d);
        let ev = x[3] - sc.ego.v_desired;
        // V = (e / sigma)²: 2 e u1 / sigma² + eps e² / sigma² <= delta1 (likewise for speed).
        let (sh, sv) = (
            g.heading_scale * g.heading_scale,
            g.speed_scale * g.speed_scale,
        );
        qp.push_clf(ClfRow {
            a: [2.0 * e / sh, 0.0],
            c: g.clf_eps * e * e / sh,
        });
        qp.push_clf(ClfRow {
            a: [0.0, 2.0 * ev / sv],
            c: g.clf_eps * ev * ev / sv,
        });
        Ok(())
    }
    fn learned_rows(
        &self,
        features: &CarFeatures,
        surfaces: &[Hypersurface],
        x: &[f64; 4],
        t: f64,
        o: &MovingDisk,
        emit: &mut dyn FnMut(Row<2>, f64) -> Result<(), RowError>,
    ) -> Result<(), RowError> {
        let p_h = self.scenario.gains.p_h;
        match features {
            CarFeatures::Relative => learned_rows(surfaces, x, &o.at(t), p_h, emit),
            CarFeatures::Polar | CarFeatures::Closing | CarFeatures::PolarQuartic => {
                crate::core::learned::learned_rows(
                    &Unicycle, features, surfaces, x, t, o, p_h, emit,
                )
            }
        }
    }
    fn clearance(&self, o: &MovingDisk, x: &[f64; 4], t: f64) -> f64 {
        let p = o.at(t).p;
        (x[0] - p[0]).hypot(x[1] - p[1]) - o.safe_distance
    }
    fn goal_distance(&self, _goal: &(), _x: &[f64; 4]) -> Option<f64> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::controller::QpOutcome;
    use crate::core::learned;
    use crate::core::learned::FeatureMap;
    use crate::core::plant::{Learned, plant_qp, step_qp};
    use crate::systems::car::features::{features, learned_row};
    use crate::systems::car::rows::ConstantVelocity;
    use crate::systems::unicycle::unicycle_exact_step;

    fn scenario() -> DrivingScenario {
        DrivingScenario::load("overtaking").unwrap()
    }

    fn surface(c: f64) -> Hypersurface {
        Hypersurface::new(vec![vec![0.0; 5]; 5], vec![0.0, -1.0, 0.0, 0.0, 0.0], c).unwrap()
    }

    fn other(start: [f64; 2], velocity: [f64; 2]) -> MovingDisk {
        MovingDisk {
            motion: ConstantVelocity { start, velocity },
            safe_distance: 3.0,
        }
    }

    /// The learned row's `a . u + c` equals `dH/dt + pH H` by finite
    /// differences, and the generic automatic row gives the same.
    #[test]
    fn learned_row_is_the_time_derivative() {
        let mut q = vec![vec![0.0; 5]; 5];
        for (i, row) in q.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = 0.01 * ((i * 7 + j * 3) % 5) as f64 - 0.02;
            }
        }
        let h = Hypersurface::new(q, vec![0.3, -0.2, 0.1, 0.4, -0.5], 0.7).unwrap();
        let s = [-12.0, 1.5, 0.05, 26.0];
        let o = other([0.0, 0.0], [16.0, 0.0]);
        let u = [0.1, -0.3];
        let (row, value) = learned_row(&h, &s, &o.at(0.0), 1.0);
        let dt = 1e-6;
        let s1 = unicycle_exact_step(&s, &u, dt);
        let h1 = h.value(&features(&s1, &o.at(dt)));
        let deriv = (h1 - value) / dt;
        assert!(
            (row.value(&u) - (deriv + value)).abs() < 1e-4,
            "{} vs {}",
            row.value(&u),
            deriv + value
        );
        let (ad, ad_value) =
            learned::learned_row(&Unicycle, &CarFeatures::Relative, &h, &s, 0.0, &o, 1.0).unwrap();
        let tol = 1e-9 * (1.0 + row.c.abs());
        assert!((ad.c - row.c).abs() < tol, "{ad:?} vs {row:?}");
        assert!((ad.a[0] - row.a[0]).abs() < tol && (ad.a[1] - row.a[1]).abs() < tol);
        assert!((ad_value - value).abs() < 1e-12);
    }

    /// For every car map, the generic learned row (AD Jacobian, moving
    /// obstacle: `∂z/∂t` included) is `dH/dt + pH H` by a central difference
    /// along the exact step; and every key names its map.
    #[test]
    fn every_car_map_gives_the_time_derivative() {
        let o = other([5.0, 0.5], [16.0, 0.0]);
        for map in CarFeatures::ALL {
            assert_eq!(CarFeatures::from_key(map.key()), Some(map));
            let d = map.names().len();
            let q: Vec<Vec<f64>> = (0..d)
                .map(|i| {
                    (0..d)
                        .map(|j| 0.02 * ((i * 5 + j * 3) % 7) as f64 - 0.06)
                        .collect()
                })
                .collect();
            let lin: Vec<f64> = (0..d).map(|i| 0.3 - 0.1 * i as f64).collect();
            let h = Hypersurface::new(q, lin, 0.4).unwrap();
            for (s, t, u) in [
                ([-12.0, 1.5, 0.05, 26.0], 0.3, [0.1, -0.3]),
                ([-40.0, 3.0, -0.1, 21.0], 1.7, [-0.2, 0.5]),
            ] {
                let (row, value) =
                    learned::learned_row(&Unicycle, &map, &h, &s, t, &o, 1.0).unwrap();
                let at = |dt: f64| {
                    let mut z = [0.0; crate::core::learned::MAX_FEATURES];
                    FeatureMap::features(
                        &map,
                        &unicycle_exact_step(&s, &u, dt),
                        t + dt,
                        &o,
                        &mut z[..d],
                    );
                    h.value(&z[..d])
                };
                let eps = 1e-5;
                let numeric = (at(eps) - at(-eps)) / (2.0 * eps) + value;
                let analytic = row.value(&u);
                assert!(
                    (numeric - analytic).abs() < 1e-6 * (1.0 + analytic.abs()),
                    "{map:?}: {numeric} vs {analytic}"
                );
            }
        }
        assert_eq!(CarFeatures::from_key("paper"), Some(CarFeatures::Relative));
        assert_eq!(CarFeatures::from_key("bogus"), None);
    }

    /// One learned row per surface, each relaxed while its own `H < 0` with its own slack.
    #[test]
    fn one_row_per_surface_each_relaxed_by_its_own_h() {
        let sc = scenario();
        let plant = CarPlant::new(&sc, false);
        let obstacles = [other([60.0, 0.0], [16.0, 0.0])];
        let scene = Scene {
            obstacles: &obstacles,
            active: &[0],
        };
        let s = [0.0, 1.0, 0.0, 28.0];
        // H = c - y: at y = 1 the first is >= 0 (hard), the other two < 0 (relaxed).
        let learned = Learned {
            features: CarFeatures::Relative,
            surfaces: vec![surface(3.0), surface(0.5), surface(-2.0)],
        };
        let mut qp = plant_qp(&plant, 8, 2);
        let out = step_qp(&plant, &mut qp, &s, 0.0, &(), scene, &[Some(&learned)]).unwrap();
        assert!(matches!(out, QpOutcome::Feasible { .. }));
        assert_eq!(qp.min_learned_h(), Some(-3.0));
        let soft: Vec<bool> = qp
            .rows()
            .iter()
            .filter(|r| r.learned_h.is_some())
            .map(|r| r.soft)
            .collect();
        assert_eq!(soft, vec![false, true, true]);
        // Many surfaces grow the solver beyond its initial size.
        let many = Learned {
            features: CarFeatures::Relative,
            surfaces: (0..20).map(|k| surface(-(k as f64))).collect(),
        };
        assert!(matches!(
            step_qp(&plant, &mut qp, &s, 0.0, &(), scene, &[Some(&many)]).unwrap(),
            QpOutcome::Feasible { .. }
        ));
    }

    /// A hard learned row that no control can meet makes the QP infeasible;
    /// in the closed loop with `relax_on_conflict` it is relaxed on that step only.
    #[test]
    fn relax_on_conflict_relaxes_only_a_conflicting_learned_row() {
        // The row below is worked out for p_H = 1, whatever the shipped gain.
        let mut sc = scenario();
        sc.gains.p_h = 1.0;
        let obstacles = [other([60.0, 0.0], [16.0, 0.0])];
        let scene = Scene {
            obstacles: &obstacles,
            active: &[0],
        };
        // H = 1.5 - y = 0.5 >= 0 (hard); its row -v sin(theta) + pH H = -0.9 has no
        // control term at all.
        let s = [0.0, 1.0, 0.05, 28.0];
        let learned = Learned {
            features: CarFeatures::Relative,
            surfaces: vec![surface(1.5)],
        };
        let labelling = CarPlant::new(&sc, false);
        let mut qp = plant_qp(&labelling, 8, 2);
        assert_eq!(
            step_qp(&labelling, &mut qp, &s, 0.0, &(), scene, &[Some(&learned)]).unwrap(),
            QpOutcome::Infeasible
        );
        assert!(!qp.relaxed_on_conflict());
        let closed = CarPlant::new(&sc, true);
        let mut qp = plant_qp(&closed, 8, 2);
        assert!(matches!(
            step_qp(&closed, &mut qp, &s, 0.0, &(), scene, &[Some(&learned)]).unwrap(),
            QpOutcome::Feasible { .. }
        ));
        assert!(qp.relaxed_on_conflict());
        // Heading straight, the row is met and nothing is relaxed.
        let straight = [0.0, 1.0, 0.0, 28.0];
        assert!(matches!(
            step_qp(
                &closed,
                &mut qp,
                &straight,
                0.0,
                &(),
                scene,
                &[Some(&learned)]
            )
            .unwrap(),
            QpOutcome::Feasible { .. }
        ));
        assert!(!qp.relaxed_on_conflict());
    }

    /// Far behind the other car in the free lane the QP is feasible; 4 m
    /// behind at 20 m/s closing speed it is not, and the disk row is among the blocking rows.
    #[test]
    fn qp_feasibility_sanity() {
        let sc = scenario();
        let plant = CarPlant::new(&sc, false);
        let mut qp = plant_qp(&plant, 8, 2);
        let far = [other([80.0, 0.0], [16.0, 0.0])];
        let s = [0.0, 0.0, 0.0, 28.0];
        let scene = Scene {
            obstacles: &far,
            active: &[0],
        };
        let QpOutcome::Feasible { u } =
            step_qp(&plant, &mut qp, &s, 0.0, &(), scene, &[None]).unwrap()
        else {
            panic!("expected feasible");
        };
        assert!(u[0].abs() <= 0.2 + 1e-12 && u[1].abs() <= 0.5 + 1e-12);
        for r in qp.rows() {
            assert!(r.row.value(&u) >= -1e-9);
        }
        let close = [other([8.0, 0.0], [8.0, 0.0])];
        let scene = Scene {
            obstacles: &close,
            active: &[0],
        };
        assert_eq!(
            step_qp(&plant, &mut qp, &s, 0.0, &(), scene, &[None]).unwrap(),
            QpOutcome::Infeasible
        );
        assert!(
            qp.blocking().contains(&RowTag::new("disk", 0)),
            "{:?}",
            qp.blocking()
        );
    }
}
