//! Sampling and labelling states around an unsafe-set type (paper §IV-B,
//! SPEC §7–8).
//!
//! States are drawn in the type's relative coordinates `z = (dx, dy, θ, v)`
//! (features relative to the type's reference point): distance to the nearest
//! centre uniform in the band, bearing uniform about that centre, `θ` and `v`
//! uniform. A state is *admissible* when `b >= 0` and `psi1 >= 0` for every
//! disk of the type and `H(z) >= 0` for every learned row; others get label 0.
//! The label at horizon `N` is +1 iff the closed loop from the state meets `N`
//! feasible QPs in a row (every disk active, no sensing), else -1.
//!
//! Labels are pure functions of the state, so labelling in parallel (rayon)
//! gives the same labels for any thread count; samples are drawn from one
//! seeded stream before labelling.

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::barrier::circle_row;
use crate::controller::{
    ActiveDisk, ActiveLearned, ControlError, ControllerSettings, FeatureMap, QpOutcome, Quadratic4,
    RobotController,
};
use crate::scenario::{Scenario, ScenarioError, TrainingSpec, type_disks_at};
use crate::sim::TypeConstraint;
use crate::system::{RobotState, unicycle_exact_step};

/// A label (SPEC §8).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Label {
    /// `N` feasible QPs in a row.
    Feasible,
    /// Some QP within `N` steps infeasible.
    Infeasible,
    /// Not admissible: outside some `C_i` or `H < 0`.
    NotAdmissible,
}

impl Label {
    /// `1`, `-1` or `0`.
    pub fn as_i8(self) -> i8 {
        match self {
            Self::Feasible => 1,
            Self::Infeasible => -1,
            Self::NotAdmissible => 0,
        }
    }
}

/// Everything labelling needs: one obstacle type placed at its reference point.
#[derive(Clone, Debug)]
pub struct LabelSetting {
    /// Disks of the type in world coordinates.
    pub disks: Vec<ActiveDisk>,
    /// The type's reference point (origin of `z`).
    pub reference: [f64; 2],
    /// CLF destination (world coordinates).
    pub destination: [f64; 2],
    /// Controller settings.
    pub controller: ControllerSettings,
    /// Step.
    pub dt: f64,
    /// Horizon `N`.
    pub horizon: usize,
    /// Learned hypersurfaces in the QP (and in admissibility).
    pub surfaces: Vec<Quadratic4>,
    /// Features of the learned hypersurfaces.
    pub features: FeatureMap,
    /// Sampling band (distance to the nearest centre).
    pub band: [f64; 2],
    /// Heading range.
    pub theta: [f64; 2],
    /// Speed range.
    pub speed: [f64; 2],
}

impl LabelSetting {
    /// The setting of `scenario.training`, with horizon overridden if given.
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
        let ty = scenario
            .type_index(&t.type_name)
            .map(|i| &scenario.types[i])
            .ok_or_else(|| ScenarioError::Invalid {
                source_name: scenario.source_name.clone(),
                field: "training.type".into(),
                value: t.type_name.clone(),
                expected: "a declared type".into(),
            })?;
        Ok(Self {
            disks: type_disks_at(ty, t.at),
            reference: t.at,
            destination: t.destination.unwrap_or(scenario.destination),
            controller: scenario.controller_settings(false),
            dt: scenario.dt,
            horizon: horizon.unwrap_or(t.horizon),
            surfaces: Vec::new(),
            features: t.features.unwrap_or_default(),
            band: t.band,
            theta: t.theta,
            speed: t.speed,
        })
    }

    /// Puts a learned constraint's hypersurfaces, with their features, into the QP
    /// and the admissibility test.
    pub fn apply_constraint(&mut self, constraint: TypeConstraint) {
        self.surfaces = constraint.surfaces;
        self.features = constraint.features;
    }

    /// World state of relative features `z`.
    pub fn world_state(&self, z: &[f64; 4]) -> RobotState {
        [
            self.reference[0] + z[0],
            self.reference[1] + z[1],
            z[2],
            z[3],
        ]
    }

    /// Admissibility of a world state (SPEC §8).
    pub fn admissible(&self, s: &RobotState) -> Result<bool, ControlError> {
        let g = self.controller.gains;
        for d in &self.disks {
            let r = circle_row(s, d.center, d.radius, g.p1, g.p2)?;
            if r.b < 0.0 || r.psi1 < 0.0 {
                return Ok(false);
            }
        }
        Ok(self.inside_surfaces(s))
    }

    /// Features of world state `s` for the hypersurfaces.
    pub fn features_of(&self, s: &RobotState) -> [f64; 4] {
        self.features.features(s, self.reference)
    }

    /// Features of relative sample `z`.
    pub fn sample_features(&self, z: &[f64; 4]) -> [f64; 4] {
        self.features_of(&self.world_state(z))
    }

    /// `H(z) >= 0` for every surface.
    pub fn inside_surfaces(&self, s: &RobotState) -> bool {
        let z = self.features_of(s);
        self.surfaces.iter().all(|h| h.value_gradient(&z).0 >= 0.0)
    }

    /// A controller sized for this setting.
    pub fn controller(&self) -> RobotController {
        RobotController::new(
            self.controller.clone(),
            self.disks.len() + self.surfaces.len(),
        )
    }

    /// Label of relative state `z` at horizon `self.horizon`.
    pub fn label(&self, ctl: &mut RobotController, z: &[f64; 4]) -> Result<Label, ControlError> {
        let mut s = self.world_state(z);
        if !self.admissible(&s)? {
            return Ok(Label::NotAdmissible);
        }
        let learned: Vec<ActiveLearned<'_>> = self
            .surfaces
            .iter()
            .map(|h| ActiveLearned {
                h,
                features: self.features,
                reference: self.reference,
            })
            .collect();
        for _ in 0..self.horizon {
            match ctl.solve(&s, self.destination, &self.disks, &learned)? {
                QpOutcome::Feasible { u, .. } => s = unicycle_exact_step(&s, &u, self.dt),
                QpOutcome::Infeasible => return Ok(Label::Infeasible),
            }
        }
        Ok(Label::Feasible)
    }

    /// Labels many states in parallel; the result does not depend on the thread count.
    pub fn label_all(&self, states: &[[f64; 4]]) -> Result<Vec<Label>, ControlError> {
        // Chunks of at least 256 states amortise the per-task controller set-up.
        states
            .par_iter()
            .with_min_len(256)
            .map_init(|| self.controller(), |ctl, z| self.label(ctl, z))
            .collect()
    }

    /// Draws one state of `band` (distance to the nearest centre), relative to the reference.
    pub fn sample<R: Rng>(&self, rng: &mut R, band: [f64; 2]) -> [f64; 4] {
        loop {
            let k = if self.disks.len() > 1 {
                rng.random_range(0..self.disks.len())
            } else {
                0
            };
            let c = self.disks[k].center;
            let dist = uniform(rng, band);
            let bearing = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            let p = [c[0] + dist * bearing.cos(), c[1] + dist * bearing.sin()];
            let nearest = self
                .disks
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

    /// `n` states of `band` from `seed`.
    pub fn sample_many(&self, n: usize, band: [f64; 2], seed: u64) -> Vec<[f64; 4]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| self.sample(&mut rng, band)).collect()
    }
}

fn uniform<R: Rng>(rng: &mut R, range: [f64; 2]) -> f64 {
    if range[1] > range[0] {
        rng.random_range(range[0]..range[1])
    } else {
        range[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lp2d::box_lp_feasible;

    /// Horizon-1 labels equal the exact 2-D LP verdict on 100,000 band states.
    #[test]
    fn horizon_one_labels_equal_exact_lp() {
        let scenario = Scenario::load("robot-regular").unwrap();
        let setting = LabelSetting::from_scenario(&scenario, Some(1)).unwrap();
        let states = setting.sample_many(100_000, setting.band, 7);
        let labels = setting.label_all(&states).unwrap();
        let mut ctl = setting.controller();
        let lim = setting.controller.limits;
        let (mut checked, mut infeasible, mut near) = (0, 0, 0);
        for (z, label) in states.iter().zip(&labels) {
            if *label == Label::NotAdmissible {
                continue;
            }
            let s = setting.world_state(z);
            ctl.build_hard_rows(&s, &setting.disks, &[]).unwrap();
            let rows = ctl.hard_rows().to_vec();
            let lp = box_lp_feasible(&rows, lim.u1_max, lim.u2_max, 1e-9);
            // States within 1e-7 of the boundary may differ by tolerance (SPEC §12).
            let shifted = |delta: f64| -> Vec<crate::barrier::Row> {
                rows.iter()
                    .map(|r| crate::barrier::Row {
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
