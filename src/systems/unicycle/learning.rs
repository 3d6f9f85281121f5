//! Sampling and labelling states around a robot obstacle type (paper §IV-B;
//! `docs/method.md`, sections 7–8), as a [`LearningProblem`].
//!
//! Samples are relative coordinates `z = (dx, dy, θ, v)` about the type's
//! reference point: distance to the nearest centre uniform in the band,
//! bearing uniform about that centre, `θ` and `v` uniform. While labelling,
//! every disk of the type is active from the start (no sensing) and the CLFs
//! drive toward the training destination.

use std::borrow::Cow;

use rand::{Rng, RngExt};

use crate::learn::problem::{LearningProblem, Region, Situation};
use crate::scenario::ScenarioError;
use crate::systems::unicycle::dynamics::RobotState;
use crate::systems::unicycle::features::RobotFeatures;
use crate::systems::unicycle::obstacle::RobotObstacle;
use crate::systems::unicycle::plant::RobotPlant;
use crate::systems::unicycle::rows::ActiveDisk;
use crate::systems::unicycle::scenario::{Scenario, TrainingSpec, type_disks_at};

/// One obstacle type placed at its reference point, with the sampling bands.
#[derive(Clone, Debug)]
pub struct RobotLearning {
    plant: RobotPlant,
    /// Features of the learned hypersurfaces.
    pub features: RobotFeatures,
    obstacles: Vec<RobotObstacle>,
    /// The type's reference point (origin of `z`).
    pub reference: [f64; 2],
    /// CLF destination while labelling (world coordinates).
    pub destination: [f64; 2],
    /// Label horizon `N`.
    pub horizon: usize,
    /// Sampling band (distance to the nearest centre).
    pub band: [f64; 2],
    /// Generalization band.
    pub generalization_band: [f64; 2],
    /// Heading range.
    pub theta: [f64; 2],
    /// Speed range.
    pub speed: [f64; 2],
}

impl RobotLearning {
    /// The setting of `scenario.training`, with the horizon overridden if given.
    pub fn from_scenario(
        scenario: &Scenario,
        horizon: Option<usize>,
    ) -> Result<Self, ScenarioError> {
        let t: &TrainingSpec =
            scenario
                .training
                .as_ref()
                .ok_or_else(|| ScenarioError::Invalid {
                    source_name: scenario.source_name.clone(),
                    field: "training".into(),
                    value: "(absent)".into(),
                    expected: "a [training] table to label or learn with".into(),
                })?;
        let type_index =
            scenario
                .type_index(&t.type_name)
                .ok_or_else(|| ScenarioError::Invalid {
                    source_name: scenario.source_name.clone(),
                    field: "training.type".into(),
                    value: t.type_name.clone(),
                    expected: "a declared type".into(),
                })?;
        let ty = &scenario.types[type_index];
        Ok(Self {
            plant: RobotPlant::new(scenario.controller_settings(false), scenario.dt),
            features: t
                .features
                .unwrap_or_else(|| RobotFeatures::default_for(ty.disks.len())),
            obstacles: vec![RobotObstacle::new(
                t.at,
                type_disks_at(ty, t.at),
                type_index,
            )],
            reference: t.at,
            destination: t.destination.unwrap_or(scenario.destination),
            horizon: horizon.unwrap_or(t.horizon),
            band: t.band,
            generalization_band: t.generalization_band,
            theta: t.theta,
            speed: t.speed,
        })
    }

    /// The same setting with other features.
    pub fn with_features(mut self, features: RobotFeatures) -> Self {
        self.features = features;
        self
    }

    /// The same setting with other controller settings (gains, limits).
    pub fn with_controller(
        mut self,
        settings: crate::systems::unicycle::ControllerSettings,
    ) -> Self {
        self.plant = RobotPlant::new(settings, self.plant.dt_value());
        self
    }

    /// The plant labels are computed with.
    pub fn robot_plant(&self) -> &RobotPlant {
        &self.plant
    }

    /// The disks of the type at its reference point.
    pub fn disks(&self) -> &[ActiveDisk] {
        &self.obstacles[0].disks
    }

    /// The type placed at its reference point.
    pub fn obstacle(&self) -> &RobotObstacle {
        &self.obstacles[0]
    }

    /// World state of relative coordinates `z`.
    pub fn world_state(&self, z: &[f64; 4]) -> RobotState {
        [
            self.reference[0] + z[0],
            self.reference[1] + z[1],
            z[2],
            z[3],
        ]
    }

    /// Draws one state of `band` (distance to the nearest centre), relative to the reference.
    pub fn sample<R: Rng>(&self, rng: &mut R, band: [f64; 2]) -> [f64; 4] {
        let disks = self.disks();
        loop {
            let k = if disks.len() > 1 {
                rng.random_range(0..disks.len())
            } else {
                0
            };
            let c = disks[k].center;
            let dist = uniform(rng, band);
            let bearing = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let p = [c[0] + dist * bearing.cos(), c[1] + dist * bearing.sin()];
            let nearest = disks
                .iter()
                .map(|d| (p[0] - d.center[0]).hypot(p[1] - d.center[1]))
                .fold(f64::INFINITY, f64::min);
            // The draw about disk k is kept only if k's distance is the nearest one's band.
            if nearest < band[0] {
                continue;
            }
            let theta = uniform(rng, self.theta);
            let v = uniform(rng, self.speed);
            return [p[0] - self.reference[0], p[1] - self.reference[1], theta, v];
        }
    }
}

/// `U(range)`, or the point when the range is empty.
pub(crate) fn uniform<R: Rng>(rng: &mut R, range: [f64; 2]) -> f64 {
    if range[1] > range[0] {
        rng.random_range(range[0]..range[1])
    } else {
        range[0]
    }
}

impl LearningProblem<4, 2> for RobotLearning {
    type Plant = RobotPlant;
    type Sample = [f64; 4];

    fn plant(&self) -> &RobotPlant {
        &self.plant
    }
    fn features(&self) -> &RobotFeatures {
        &self.features
    }
    fn goal(&self) -> &[f64; 2] {
        &self.destination
    }
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn sample_names(&self) -> Vec<String> {
        ["dx", "dy", "theta", "v"].map(String::from).to_vec()
    }
    fn sample_from(&self, values: &[f64]) -> Option<[f64; 4]> {
        values.try_into().ok()
    }
    fn sample_values(&self, s: &[f64; 4]) -> Vec<f64> {
        s.to_vec()
    }
    fn draw<R: Rng>(&self, rng: &mut R, region: Region) -> [f64; 4] {
        let band = match region {
            Region::Band => self.band,
            Region::Generalization => self.generalization_band,
        };
        self.sample(rng, band)
    }
    fn situation(&self, z: &[f64; 4]) -> Situation<'_, 4, RobotObstacle> {
        Situation {
            x: self.world_state(z),
            t: 0.0,
            obstacles: Cow::Borrowed(&self.obstacles),
        }
    }
    /// Plant, obstacles, reference and destination (not the features, which
    /// only learned rows read).
    fn label_key(&self) -> Option<String> {
        Some(format!(
            "robot|{:?}|{:?}|{:?}|{:?}",
            self.plant, self.obstacles, self.reference, self.destination
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::lp2d::box_lp_feasible;
    use crate::core::plant::{Label, Scene, build_qp, plant_qp};
    use crate::learn::problem::{label_all, sample_many};

    /// Horizon-1 labels equal the exact 2-D LP verdict on 100,000 band states.
    #[test]
    fn horizon_one_labels_equal_exact_lp() {
        let scenario = Scenario::load("robot-regular").unwrap();
        let setting = RobotLearning::from_scenario(&scenario, Some(1)).unwrap();
        let states = sample_many(&setting, 100_000, Region::Band, 7);
        let labels = label_all(&setting, &states, &[], None).unwrap();
        let mut qp = plant_qp(&setting.plant, 4, 2);
        let lim = setting.plant.settings().limits;
        let (mut checked, mut infeasible, mut near) = (0, 0, 0);
        for (z, label) in states.iter().zip(&labels) {
            if *label == Label::NotAdmissible {
                continue;
            }
            let s = setting.world_state(z);
            let scene = Scene {
                obstacles: &setting.obstacles,
                active: &[0],
            };
            build_qp(
                &setting.plant,
                &mut qp,
                &s,
                0.0,
                &setting.destination,
                scene,
                &[None],
            )
            .unwrap();
            let rows: Vec<_> = qp.rows().iter().map(|r| r.row).collect();
            let lp = box_lp_feasible(&rows, lim.u1_max, lim.u2_max, 1e-9);
            // States within 1e-7 of the boundary may differ by tolerance (docs/method.md, section 12).
            let shifted = |delta: f64| -> Vec<crate::core::barrier::Row<2>> {
                rows.iter()
                    .map(|r| crate::core::barrier::Row {
                        a: r.a,
                        c: r.c + delta,
                    })
                    .collect()
            };
            let robust = box_lp_feasible(&shifted(-1e-7), lim.u1_max, lim.u2_max, 1e-9)
                == box_lp_feasible(&shifted(1e-7), lim.u1_max, lim.u2_max, 1e-9);
            if !robust {
                near += 1;
                continue;
            }
            checked += 1;
            infeasible += usize::from(!lp);
            assert_eq!(lp, *label == Label::Feasible, "state {z:?}");
        }
        eprintln!(
            "label vs exact LP: {checked} admissible states agree, {infeasible} infeasible, {near} within 1e-7 of the boundary skipped"
        );
        assert!(checked > 90_000, "{checked}");
        assert!(near < 10, "{near} states near the boundary");
        let rate = infeasible as f64 / checked as f64;
        assert!((0.05..0.09).contains(&rate), "infeasibility rate {rate}");
    }
}
