//! Adaptive cruise control (Ames et al., CDC 2014) on the public API only, as
//! a user's own system (`examples/acc.rs` compiles this file outside the
//! crate): `m v' = u - F_r(v)`, `z' = v0 - v`; `b = z - T v >= 0` and the CLF
//! `V = (v - vd)²` by automatic differentiation. Scenario: `scenarios/acc.toml`.
use feasible::core::barrier::{BarrierFunction, Hocbf, HocbfError};
use feasible::core::clf::Lyapunov;
use feasible::core::composed::ComposedPlant;
use feasible::core::controller::{CbfQpSettings, InputBounds};
use feasible::core::learned::FeatureMap;
use feasible::core::plant::Learned;
use feasible::core::simulate::{AllActive, ClosedLoop, RunSpec, SimError, Trajectory, simulate};
use feasible::core::system::{ControlAffine, Scalar};
use feasible::learn::LearnSettings;
use feasible::learn::problem::BoxLearning;
use feasible::scenario::{ClosedLoopTable, Fields, ScenarioError, checker};
use feasible::systems::parse_toml;
use serde::{Deserialize, Serialize};

pub mod figures;
pub mod paper;
pub mod system;

/// The scenario file (`scenarios/acc.toml`): vehicle, speeds, headway `T`, gains, boxes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct AccScenario {
    pub name: String,
    pub dt: f64,
    pub t_f: f64,
    pub start: [f64; 2],
    pub m: f64,
    pub g: f64,
    /// `[f0, f1, f2]` of `F_r = f0 + f1 v + f2 v²`.
    pub drag: [f64; 3],
    /// `[cd, ca]`: `-cd m g <= u <= ca m g`.
    pub force: [f64; 2],
    pub lead_speed: f64,
    pub desired_speed: f64,
    pub headway: f64,
    pub k: f64,
    pub clf_eps: f64,
    pub horizon: usize,
    pub speed: [f64; 2],
    pub gap: [f64; 2],
    pub generalization_gap: [f64; 2],
    /// Gain `p_H` of the learned row `dH/dt + p_H H >= 0` (default: 1).
    #[serde(default)]
    pub p_h: Option<f64>,
    pub learning: Option<LearnSettings>,
    /// Which closed-loop controller runs it (`[closed_loop] controller`).
    #[serde(default)]
    pub closed_loop: ClosedLoopTable,
}

impl AccScenario {
    /// Parses a scenario (`name` names it in errors) and checks every number.
    pub fn from_toml(text: &str, name: &str) -> Result<Self, ScenarioError> {
        let s: Self = parse_toml(text, name)?;
        let ck = checker(name);
        let names = ["dt", "t_f", "m", "g", "headway", "k", "clf_eps", "force[0]"];
        let values = [s.dt, s.t_f, s.m, s.g, s.headway, s.k, s.clf_eps, s.force[0]];
        ck.each(&names, &values, Fields::positive)?;
        ck.steps(s.dt, s.t_f)?;
        ck.positive("force[1]", s.force[1])?;
        let names = [
            "drag[0]",
            "drag[1]",
            "drag[2]",
            "lead_speed",
            "desired_speed",
        ];
        let values = [
            s.drag[0],
            s.drag[1],
            s.drag[2],
            s.lead_speed,
            s.desired_speed,
        ];
        ck.each(&names, &values, Fields::non_negative)?;
        ck.all_finite("start", &s.start)?;
        if s.start[1] < s.headway * s.start[0] {
            return Err(ck.invalid("start", format!("{:?}", s.start), "a safe start: z >= T v"));
        }
        // alpha(b) = k b acts through one step: k dt > 1 overshoots b = 0 in a step.
        if s.dt * s.k > 1.0 {
            return Err(ck.invalid("dt", s.dt, "at most 1 / k"));
        }
        ck.horizon("horizon", s.horizon)?;
        ck.interval("speed", s.speed)?;
        ck.interval("gap", s.gap)?;
        ck.interval("generalization_gap", s.generalization_gap)?;
        if let Some(p_h) = s.p_h {
            // As k: the learned row's gain acts through one step too.
            ck.positive("p_h", p_h)?;
            if s.dt * p_h > 1.0 {
                return Err(ck.invalid("p_h", p_h, "at most 1 / dt"));
            }
        }
        if let Some(l) = &s.learning {
            ck.learn_settings("learning", l)?;
        }
        Ok(s)
    }

    /// The plant: cost `(u/m)² + delta²`, the force box, the speed CLF.
    pub fn plant(&self) -> AccPlant {
        let (m, g) = (self.m, self.g);
        let bounds = InputBounds::Box {
            lo: [-self.force[0] * m * g],
            hi: [self.force[1] * m * g],
        };
        let qp = CbfQpSettings {
            bounds,
            control_weight: [1.0 / (m * m)],
            ..Default::default()
        };
        let acc = Acc(m, self.drag, self.lead_speed);
        let mut plant = ComposedPlant::new(acc, self.dt, qp)
            .with_clf(SpeedError(self.desired_speed), self.clf_eps);
        plant.p_h = self.learned_gain();
        plant
    }

    /// The gain `p_H` of the learned row (`p_h`, default 1).
    pub fn learned_gain(&self) -> f64 {
        self.p_h.unwrap_or(1.0)
    }

    /// The learning problem: `(v, z)` uniform in the training boxes; the lead
    /// car is the HOCBF of `b = z - T v` with `alpha(b) = k b`.
    pub fn learning(&self) -> Result<AccLearning, HocbfError> {
        Ok(BoxLearning {
            plant: self.plant(),
            features: AccFeatures(self.lead_speed, self.headway),
            obstacles: vec![Hocbf::new(Headway(self.headway), &[self.k])?],
            goal: (),
            band: [self.speed, self.gap],
            generalization: [self.speed, self.generalization_gap],
            horizon: self.horizon,
            admissible: None,
        })
    }

    /// The closed loop of `problem` (this scenario's [`Self::learning`]) from
    /// the start to `t_f`, with the learned constraint if given.
    pub fn run(
        &self,
        problem: &AccLearning,
        learned: Option<&Learned<AccFeatures>>,
    ) -> Result<Trajectory<2, 1>, SimError> {
        let spec = RunSpec {
            start: self.start,
            goal: (),
            t_f: self.t_f,
            arrival_radius: 0.0,
        };
        simulate(
            &problem.plant,
            &spec,
            &problem.obstacles,
            &[learned],
            &mut AllActive,
            &|_| None,
            &ClosedLoop::new(self.closed_loop.controller),
        )
    }

    /// Ames et al.'s safe set behind a constant-speed lead with bounded
    /// braking, `z - T v - (v - v0)² / (2 cd g) >= 0` (the square only for `v > v0`).
    pub fn braking_safe(&self, x: &[f64; 2]) -> f64 {
        let e = (x[0] - self.lead_speed).max(0.0);
        x[1] - self.headway * x[0] - e * e / (2.0 * self.force[0] * self.g)
    }
}

/// The follower of mass `m`, resistance `[f0, f1, f2]`, behind a lead at `v0`:
/// `m v' = u - F_r(v)`, `z' = v0 - v`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Acc(pub f64, pub [f64; 3], pub f64);
impl ControlAffine<2, 1> for Acc {
    fn state_names(&self) -> [&'static str; 2] {
        ["v", "z"]
    }
    fn control_names(&self) -> [&'static str; 1] {
        ["u"]
    }
    fn drift<S: Scalar>(&self, x: &[S; 2], _t: S) -> [S; 2] {
        let [f0, f1, f2] = self.1;
        let drag = x[0] * x[0] * f2 + x[0] * f1 + f0;
        [-drag / self.0, -x[0] + self.2]
    }
    fn actuation<S: Scalar>(&self, _x: &[S; 2], _t: S) -> [[S; 1]; 2] {
        [[S::from(1.0 / self.0)], [S::from(0.0)]]
    }
}

/// `b = z - T v`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Headway(pub f64);
impl BarrierFunction<2> for Headway {
    fn eval<S: Scalar>(&self, x: &[S; 2], _t: S) -> S {
        x[1] - x[0] * self.0
    }
}
/// `V = (v - vd)²`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedError(pub f64);
impl Lyapunov<2> for SpeedError {
    fn eval<S: Scalar>(&self, x: &[S; 2], _t: S) -> S {
        (x[0] - self.0) * (x[0] - self.0)
    }
}
/// `z = ((v - v0)/10, (z - T v)/10)` for lead speed `v0` and headway `T`:
/// closing speed and headway margin, O(1) for the kernel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AccFeatures(pub f64, pub f64);
/// Feature names of ACC models.
pub const ACC_FEATURES: [&str; 2] = ["closing_speed_over_10", "headway_margin_over_10"];
impl FeatureMap<2, Hocbf<Headway>> for AccFeatures {
    fn dim(&self) -> usize {
        2
    }
    fn names(&self) -> Vec<String> {
        ACC_FEATURES.map(String::from).to_vec()
    }
    fn eval<S: Scalar>(&self, x: &[S; 2], _t: S, _lead: &Hocbf<Headway>, z: &mut [S]) {
        z[0] = (x[0] - self.0) * 0.1;
        z[1] = (x[1] - x[0] * self.1) * 0.1;
    }
}
/// The ACC plant.
pub type AccPlant = ComposedPlant<Acc, Headway, SpeedError, AccFeatures, 1>;
/// The ACC learning problem.
pub type AccLearning = BoxLearning<AccPlant, 2, 1>;
