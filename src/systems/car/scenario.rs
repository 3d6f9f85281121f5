//! The overtaking scenario file (`scenarios/overtaking.toml`; paper §V-B,
//! `docs/method.md`, section 7): the road, the ego car (the unicycle with
//! `vmax = 28`), the other car at constant velocity, the lane-change logic
//! of the CLFs and the learning settings of the moving type. Every number
//! the paper leaves open is the project's choice, explained in the file.

use serde::{Deserialize, Serialize};

use crate::learn::feedback::{Combine, IterationCounts, LearnSettings};

use crate::learn::svm::SvmParams;
use crate::scenario::{Checker, ScenarioError, checker};
use crate::systems::car::features::CarFeatures;
use crate::systems::car::rows::ConstantVelocity;
use crate::systems::unicycle::RobotLimits;
use crate::systems::{parse_toml, scenario_text};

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
    /// Closed loop only (labels keep the hard QP, docs/method.md section 8.9): when the QP with
    /// the learned rows whose `H >= 0` hard is infeasible, solve it again with
    /// every learned row relaxed (default: false). The disk, edge and speed
    /// rows stay hard, so "infeasible" then means they conflict; the steps
    /// that needed it are counted in [`crate::systems::car::run::OvertakingReport::conflict_steps`].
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
    /// Per-feature divisors `s`, one per feature of `features`: the SVM (and
    /// its kernel) sees `z_i / s_i`; the saved `Q`, `q`, `c` are converted back
    /// to the raw features (default, or `[]`: the raw features).
    #[serde(default)]
    pub feature_scale: Vec<f64>,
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
    /// Share of the infeasible class filled, after this iteration's
    /// infeasible states, with sampled states outside the current set, which
    /// a replacing surface must keep out too (default: 0;
    /// [`LearnSettings::outside_negative_share`]).
    #[serde(default)]
    pub outside_negative_share: f64,
    /// Share of the SVM set's feasible class added from the generalization
    /// band (`generalization_dx`): the states there that the plain QP keeps
    /// feasible for the horizon (default: 0;
    /// [`LearnSettings::generalization_positive_share`]).
    #[serde(default)]
    pub generalization_positive_share: f64,
    /// How each new surface combines with the earlier ones: `replace` (the
    /// new one alone, the paper's wording; default) or `join` (keep every
    /// surface, one learned row each, admissible where every `H_k >= 0`).
    #[serde(default = "default_combine")]
    pub combine: Combine,
    /// Per-iteration counts (the last repeats).
    pub schedule: Vec<IterationCounts>,
    /// Features of the learned constraint (default: `polar`, the measured best;
    /// `paper` or `relative` for the paper's).
    #[serde(default)]
    pub features: CarFeatures,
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

    /// The generic feedback-loop settings these keys stand for: both classes
    /// shuffled before the split with a share of fresh negatives, the test
    /// drawn once (`docs/method.md`, section 8).
    pub fn learn_settings(&self) -> LearnSettings {
        let unit = self.feature_scale.iter().all(|s| *s == 1.0);
        LearnSettings {
            eps: self.eps,
            confidence: self.confidence,
            max_iterations: self.max_iterations,
            schedule: self.schedule.clone(),
            test_samples: self.test_samples,
            generalization_samples: self.generalization_samples,
            combine: self.combine,
            svm: self.svm(),
            keep_negatives: self.keep_negatives,
            top_up_batches: self.top_up_batches,
            boundary_share: 0.0,
            boundary_width: 1.0,
            boundary_horizon: 1,
            shuffle: true,
            fresh_negative_share: self.fresh_negative_share,
            outside_negative_share: self.outside_negative_share,
            generalization_positive_share: self.generalization_positive_share,
            test_until_admissible: false,
            // Dividing by 1 is exact, so unit scales are the raw features.
            feature_scale: (!unit).then(|| self.feature_scale.clone()),
            ..LearnSettings::default()
        }
    }
}

/// The most lanes of `[road]` (each is drawn and checked).
pub const MAX_LANES: usize = 64;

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
    /// Which closed-loop controller runs it (`[closed_loop] controller`).
    #[serde(default)]
    pub closed_loop: crate::scenario::ClosedLoopTable,
    /// Where it was loaded from.
    #[serde(skip)]
    pub source_name: String,
}

impl DrivingScenario {
    /// Loads the built-in `overtaking` or a TOML file by path, and validates it.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        let (text, name) = scenario_text(name_or_path, "car")?;
        Self::from_toml(&text, &name)
    }

    /// Parses and validates TOML text.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, ScenarioError> {
        let mut s: Self = parse_toml(text, source_name)?;
        s.source_name = source_name.to_owned();
        s.validate()?;
        Ok(s)
    }

    /// Checks every number; errors name the field.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let ck = checker(&self.source_name);
        ck.positive("dt", self.dt)?;
        ck.positive("t_f", self.t_f)?;
        ck.require(self.t_f >= self.dt, "t_f", self.t_f, "at least dt")?;
        ck.steps(self.dt, self.t_f)?;
        for (i, &t) in self.snapshots.iter().enumerate() {
            ck.within(
                &format!("snapshots[{i}]"),
                t,
                [0.0, self.t_f],
                "a time in [0, t_f]",
            )?;
        }
        self.validate_road_and_ego(&ck)?;
        self.validate_gains(&ck)?;
        self.validate_other(&ck)?;
        self.validate_lane_change(&ck)?;
        self.validate_training(&ck)
    }

    fn validate_road_and_ego(&self, ck: &Checker) -> Result<(), ScenarioError> {
        let r = &self.road;
        ck.positive("road.lane_width", r.lane_width)?;
        ck.at_least("road.lanes", r.lanes, 2)?;
        ck.at_most("road.lanes", r.lanes, MAX_LANES)?;
        ck.finite("road.right_edge", r.right_edge)?;
        ck.positive("road.ego_half_width", r.ego_half_width)?;
        ck.require(
            2.0 * r.ego_half_width < r.lane_width,
            "road.ego_half_width",
            r.ego_half_width,
            "less than half the lane width",
        )?;
        ck.all_finite("ego.start", &self.ego.start)?;
        let (lo, hi) = r.ego_band();
        let start = format!("{:?}", self.ego.start);
        ck.require(
            (lo..=hi).contains(&self.ego.start[1]),
            "ego.start",
            &start,
            "y within the road (edges minus the ego half-width)",
        )?;
        ck.positive("ego.length", self.ego.length)?;
        ck.positive("ego.width", self.ego.width)?;
        let l = &self.limits;
        ck.positive("limits.u1_max", l.u1_max)?;
        ck.positive("limits.u2_max", l.u2_max)?;
        ck.positive("limits.v_max", l.v_max)?;
        ck.finite("limits.v_min", l.v_min)?;
        ck.require(
            l.v_min >= 0.0 && l.v_min < l.v_max,
            "limits.v_min",
            l.v_min,
            "in [0, v_max)",
        )?;
        ck.require(
            (l.v_min..=l.v_max).contains(&self.ego.start[3]),
            "ego.start",
            &start,
            "v within [v_min, v_max]",
        )?;
        ck.within(
            "ego.v_desired",
            self.ego.v_desired,
            [l.v_min, l.v_max],
            "within [v_min, v_max]",
        )
    }

    fn validate_gains(&self, ck: &Checker) -> Result<(), ScenarioError> {
        let g = &self.gains;
        for (field, v) in [
            ("gains.p1", g.p1),
            ("gains.p2", g.p2),
            ("gains.edge_p1", g.edge_p1),
            ("gains.edge_p2", g.edge_p2),
            ("gains.pv", g.pv),
            ("gains.clf_eps", g.clf_eps),
            ("gains.heading_scale", g.heading_scale),
            ("gains.speed_scale", g.speed_scale),
            ("gains.p_h", g.p_h),
            ("gains.soft_weight", g.soft_weight),
        ] {
            ck.positive(field, v)?;
        }
        // The class-K gains act through one zero-order-hold step (see the robot's rule).
        let p_max = [g.p1, g.p2, g.edge_p1, g.edge_p2, g.pv, g.p_h]
            .into_iter()
            .fold(0.0, f64::max);
        ck.require(
            self.dt * p_max <= 1.0,
            "dt",
            self.dt,
            &format!("at most 1 / (largest barrier gain) = {:.4} s", 1.0 / p_max),
        )
    }

    fn validate_other(&self, ck: &Checker) -> Result<(), ScenarioError> {
        let o = &self.other;
        ck.all_finite("other.start", &o.start)?;
        ck.all_finite("other.velocity", &o.velocity)?;
        ck.positive("other.disk_radius", o.disk_radius)?;
        ck.positive("other.safe_distance", o.safe_distance)?;
        ck.positive("other.length", o.length)?;
        ck.positive("other.width", o.width)?;
        let d0 = (self.ego.start[0] - o.start[0]).hypot(self.ego.start[1] - o.start[1]);
        ck.require(
            d0 > o.safe_distance,
            "other.start",
            format!("{:?}", o.start),
            "outside the safe distance of the ego start",
        )
    }

    fn validate_lane_change(&self, ck: &Checker) -> Result<(), ScenarioError> {
        let lc = &self.lane_change;
        let lanes = self.road.lanes;
        ck.require(
            lc.ego_lane < lanes,
            "lane_change.ego_lane",
            lc.ego_lane,
            "a lane index below road.lanes",
        )?;
        ck.require(
            lc.passing_lane < lanes && lc.passing_lane != lc.ego_lane,
            "lane_change.passing_lane",
            lc.passing_lane,
            "a lane index below road.lanes, not the ego lane",
        )?;
        ck.finite("lane_change.pass_margin", lc.pass_margin)?;
        ck.positive("lane_change.trigger_gap", lc.trigger_gap)?;
        ck.positive("lane_change.k_lat", lc.k_lat)?;
        ck.positive("lane_change.theta_max", lc.theta_max)?;
        ck.require(
            lc.theta_max < std::f64::consts::FRAC_PI_2,
            "lane_change.theta_max",
            lc.theta_max,
            "below pi/2",
        )
    }

    fn validate_training(&self, ck: &Checker) -> Result<(), ScenarioError> {
        let t = &self.training;
        let l = &self.limits;
        ck.horizon("training.horizon", t.horizon)?;
        ck.interval("training.dx", t.dx)?;
        ck.interval("training.generalization_dx", t.generalization_dx)?;
        ck.interval("training.y", t.y)?;
        ck.interval("training.theta", t.theta)?;
        ck.interval("training.speed", t.speed)?;
        ck.interval("training.relative_speed", t.relative_speed)?;
        ck.require(
            t.speed[0] >= l.v_min && t.speed[1] <= l.v_max,
            "training.speed",
            format!("{:?}", t.speed),
            "within [v_min, v_max]",
        )?;
        ck.require(
            t.relative_speed[0] >= 0.0,
            "training.relative_speed",
            format!("{:?}", t.relative_speed),
            "non-negative",
        )?;
        let dim = t.features.names().len();
        ck.require(
            t.feature_scale.is_empty() || t.feature_scale.len() == dim,
            "training.feature_scale",
            format!("{} numbers", t.feature_scale.len()),
            &format!(
                "one per feature of `{}` ({dim}: {}), or []",
                t.features.key(),
                t.features.names().join(", ")
            ),
        )?;
        ck.learn_settings("training", &t.learn_settings())
    }

    /// The other car's motion.
    pub fn other_motion(&self) -> ConstantVelocity {
        ConstantVelocity {
            start: self.other.start,
            velocity: self.other.velocity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenario_loads_and_validates() {
        let sc = DrivingScenario::load("overtaking").unwrap();
        assert_eq!(sc.limits.v_max, 28.0);
        let mut bad = sc.clone();
        bad.road.lane_width = -4.0;
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("road.lane_width"), "{err}");
        let mut bad = sc.clone();
        bad.training.feature_scale = vec![1.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0];
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("training.feature_scale[4]"), "{err}");
        // One divisor per feature of the chosen map.
        let mut bad = sc.clone();
        assert_eq!(
            bad.training.features,
            crate::systems::car::CarFeatures::Polar
        );
        bad.training.feature_scale = vec![2.0; 5];
        let err = bad.validate().unwrap_err().to_string();
        assert!(
            err.contains("training.feature_scale") && err.contains("7"),
            "{err}"
        );
        bad.training.feature_scale = vec![2.0; 7];
        bad.validate().unwrap();
        let mut bad = sc.clone();
        bad.training.fresh_negative_share = 1.5;
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("training.fresh_negative_share"), "{err}");
        for v in [-0.1, 1.5, f64::NAN] {
            let mut bad = sc.clone();
            bad.training.outside_negative_share = v;
            let err = bad.validate().unwrap_err().to_string();
            assert!(err.contains("training.outside_negative_share"), "{err}");
            let mut bad = sc.clone();
            bad.training.generalization_positive_share = v;
            let err = bad.validate().unwrap_err().to_string();
            assert!(
                err.contains("training.generalization_positive_share"),
                "{err}"
            );
        }
        let mut bad = sc.clone();
        bad.training.schedule[0].rate_samples = 80_000_000_000;
        let err = bad.validate().unwrap_err().to_string();
        assert!(
            err.contains("training.schedule[0].rate_samples") && err.contains("at most"),
            "{err}"
        );
        let mut bad = sc.clone();
        bad.road.lanes = MAX_LANES + 1;
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("road.lanes"), "{err}");
        let mut bad = sc.clone();
        bad.training.confidence = 1.0;
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("training.confidence"), "{err}");
        let text = crate::systems::BUILTIN[2]
            .toml
            .replace("t_f = 12.0", "t_f = 12.0\nbogus = 1");
        assert!(DrivingScenario::from_toml(&text, "x").is_err());
    }

    #[test]
    fn combine_parses_and_the_shipped_file_joins() {
        let sc = DrivingScenario::load("overtaking").unwrap();
        assert_eq!(sc.training.combine, Combine::Join);
        assert!(sc.gains.relax_on_conflict);
        let base = crate::systems::BUILTIN[2].toml;
        let text = base.replace("combine = \"join\"", "combine = \"replace\"");
        let sc = DrivingScenario::from_toml(&text, "x").unwrap();
        assert_eq!(sc.training.combine, Combine::Replace);
        let text = base.replace("combine = \"join\"", "combine = \"both\"");
        let err = DrivingScenario::from_toml(&text, "x")
            .unwrap_err()
            .to_string();
        assert!(err.contains("combine"), "{err}");
    }
}
