//! Robot scenarios: TOML files that fix a map, the robot limits, gains,
//! sensor and the learning setting (`docs/method.md`, sections 1–8). The
//! paper's maps ship with the crate (`robot-regular`, `robot-irregular`, see
//! [`crate::systems::BUILTIN`]) and are selected by name; a user file works
//! the same way.
//!
//! Parsing rejects unknown keys (with the TOML line), and [`Scenario::validate`]
//! checks every number before anything runs, naming the field.

use crate::core::closed_loop::ControllerKind;
use crate::learn::LearnSettings;
use crate::scenario::{Checker, ScenarioError, checker};
use crate::systems::unicycle::dynamics::RobotState;
use crate::systems::unicycle::features::RobotFeatures;
use crate::systems::unicycle::obstacle::RobotObstacle;
use crate::systems::unicycle::plant::{ControllerSettings, Gains, RobotLimits};
use crate::systems::unicycle::rows::ActiveDisk;
use crate::systems::{parse_toml, scenario_text};
use serde::{Deserialize, Serialize};

/// One disk of an obstacle type, relative to the type's reference point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TypeDisk {
    /// Centre relative to the reference point.
    pub offset: [f64; 2],
    /// Safe radius `r` (the physical disk has radius `r - sensor.margin`).
    pub radius: f64,
}

/// An obstacle type: a geometry that can be placed anywhere (paper §III, "type").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleType {
    /// Name used by obstacles and training.
    pub name: String,
    /// Its disks (one for the regular circle, two for the irregular pair).
    pub disks: Vec<TypeDisk>,
}

/// An obstacle: a type placed at a reference point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstaclePlacement {
    /// Label shown on figures.
    pub label: String,
    /// Name of its type.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Reference point.
    pub at: [f64; 2],
}

/// A test case: a destination and optionally its own start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Name (a–h in the paper's Fig. 6).
    pub name: String,
    /// Start state; the scenario's `start` when absent.
    pub start: Option<[f64; 4]>,
    /// Destination.
    pub destination: [f64; 2],
}

/// The sensor (`docs/method.md`, section 6).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSettings {
    /// Half-angle of the field of view about the heading (default: π/3).
    pub half_angle: f64,
    /// Nominal range (default: 7 m).
    pub range: f64,
    /// Range drawn per step uniformly in `range ± range_jitter` (default: 0.5 m).
    pub range_jitter: f64,
    /// Safe radius minus physical radius (default: 1 m).
    pub margin: f64,
}

impl Default for SensorSettings {
    fn default() -> Self {
        Self {
            half_angle: std::f64::consts::FRAC_PI_3,
            range: 7.0,
            range_jitter: 0.5,
            margin: 1.0,
        }
    }
}

/// Where and how a type is learned (`docs/method.md`, sections 7–8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingSpec {
    /// Type learned.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Reference point at which the type is placed for sampling.
    pub at: [f64; 2],
    /// Label horizon `N` (1 for regular, `H_t` for irregular).
    pub horizon: usize,
    /// Sampling band: distance to the nearest centre.
    pub band: [f64; 2],
    /// Generalization band.
    pub generalization_band: [f64; 2],
    /// Heading range sampled.
    pub theta: [f64; 2],
    /// Speed range sampled.
    pub speed: [f64; 2],
    /// Destination the CLFs drive to while labelling; the scenario's when absent.
    pub destination: Option<[f64; 2]>,
    /// Features of the learned hypersurface (default: the map that measured best
    /// for the type, [`RobotFeatures::default_for`]; `relative` is the paper's).
    pub features: Option<RobotFeatures>,
    /// Feedback-loop settings; when absent, the paper's Table I counts at
    /// horizon 1 and Table II counts otherwise.
    pub learning: Option<LearnSettings>,
}

/// Controller settings used in the closed loop (`simulate`) but never while
/// labelling, so that labels stay exactly those of `docs/method.md`, section 8:
/// the `[closed_loop]` table of every scenario file
/// ([`crate::scenario::ClosedLoopTable`]) with the robot's detour tie-break.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClosedLoopSettings {
    /// `"default"` or `"paper"` ([`ControllerKind`]).
    #[serde(default)]
    pub controller: ControllerKind,
    /// Activation clearance (m) of the detour tie-break of the heading CLF;
    /// 0 turns it off. Default: the turning radius `v_max / u1_max` for the
    /// default controller, off for the paper's; see
    /// [`crate::systems::unicycle::detour_heading`].
    pub detour_clearance: Option<f64>,
}

/// A scenario file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// One-line description.
    #[serde(default)]
    pub description: String,
    /// Zero-order-hold step (default: 0.1 s).
    pub dt: f64,
    /// Final time `t_f`.
    pub t_f: f64,
    /// Start state `(x, y, θ, v)`.
    pub start: [f64; 4],
    /// Default destination.
    pub destination: [f64; 2],
    /// Arrival tolerance (default: 1 m).
    pub arrival_radius: f64,
    /// Control and speed limits.
    pub limits: RobotLimits,
    /// Row gains.
    pub gains: Gains,
    /// Sensor.
    #[serde(default)]
    pub sensor: SensorSettings,
    /// Obstacle types.
    pub types: Vec<ObstacleType>,
    /// Obstacles on the map.
    #[serde(default)]
    pub obstacles: Vec<ObstaclePlacement>,
    /// Test cases (`--all-destinations`).
    #[serde(default)]
    pub cases: Vec<Case>,
    /// Learning setting.
    pub training: Option<TrainingSpec>,
    /// Settings of the closed loop only (`simulate`), not of labelling.
    #[serde(default)]
    pub closed_loop: ClosedLoopSettings,
    /// Where it was loaded from (not part of the file).
    #[serde(skip)]
    pub source_name: String,
}

impl Scenario {
    /// Loads a built-in scenario by name or a TOML file by path, and validates it.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        let (text, name) = scenario_text(name_or_path, "unicycle")?;
        Self::from_toml(&text, &name)
    }

    /// Parses and validates TOML text; `source_name` names it in errors.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self, ScenarioError> {
        let mut s: Scenario = parse_toml(text, source_name)?;
        s.source_name = source_name.to_owned();
        s.validate()?;
        Ok(s)
    }

    fn invalid(&self, field: &str, value: impl std::fmt::Display, expected: &str) -> ScenarioError {
        self.checker().invalid(field, value, expected)
    }

    fn checker(&self) -> Checker<'_> {
        checker(&self.source_name)
    }

    /// Checks every number and reference; errors name the field.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let ck = self.checker();
        if self.name.trim().is_empty() {
            return Err(self.invalid("name", "\"\"", "a non-empty name"));
        }
        ck.positive("dt", self.dt)?;
        if let Some(w) = self.closed_loop.detour_clearance {
            ck.non_negative("closed_loop.detour_clearance", w)?;
        }
        ck.positive("t_f", self.t_f)?;
        if self.t_f < self.dt {
            return Err(self.invalid("t_f", self.t_f, "at least one step (t_f >= dt)"));
        }
        ck.steps(self.dt, self.t_f)?;
        for (i, v) in self.start.iter().enumerate() {
            ck.finite(&format!("start[{i}]"), *v)?;
        }
        ck.finite("destination[0]", self.destination[0])?;
        ck.finite("destination[1]", self.destination[1])?;
        ck.positive("arrival_radius", self.arrival_radius)?;
        ck.positive("limits.u1_max", self.limits.u1_max)?;
        ck.positive("limits.u2_max", self.limits.u2_max)?;
        ck.non_negative("limits.v_min", self.limits.v_min)?;
        ck.positive("limits.v_max", self.limits.v_max)?;
        if self.limits.v_min >= self.limits.v_max {
            return Err(self.invalid("limits.v_min", self.limits.v_min, "below limits.v_max"));
        }
        self.check_speed(&ck, "start[3]", self.start[3])?;
        let g = &self.gains;
        for (field, v) in [
            ("gains.p1", g.p1),
            ("gains.p2", g.p2),
            ("gains.pv", g.pv),
            ("gains.clf_eps", g.clf_eps),
            ("gains.slow_radius", g.slow_radius),
            ("gains.p_h", g.p_h),
        ] {
            ck.positive(field, v)?;
        }
        // The class-K functions alpha(b) = p b act through one zero-order-hold
        // step: with p dt > 1 the sampled barrier can overshoot zero in a single
        // step (explicit Euler of b' = -p b), so the step is bounded by the gains.
        let p_max = g.p1.max(g.p2).max(g.pv).max(g.p_h);
        if self.dt * p_max > 1.0 {
            return Err(self.invalid(
                "dt",
                self.dt,
                &format!(
                    "at most 1 / max(p1, p2, pv, p_h) = {:.4} s (the barrier gains act through one step)",
                    1.0 / p_max
                ),
            ));
        }
        self.validate_sensor_and_types(&ck)?;
        self.validate_obstacles_and_cases(&ck)?;
        self.check_positions()?;
        self.check_destinations_leave_start()?;
        self.validate_training(&ck)
    }

    /// A speed within the limits.
    fn check_speed(&self, ck: &Checker, field: &str, v: f64) -> Result<(), ScenarioError> {
        let l = &self.limits;
        ck.require(
            (l.v_min..=l.v_max).contains(&v),
            field,
            v,
            "a speed within [limits.v_min, limits.v_max]",
        )
    }

    fn validate_sensor_and_types(&self, ck: &Checker) -> Result<(), ScenarioError> {
        let sn = &self.sensor;
        ck.positive("sensor.half_angle", sn.half_angle)?;
        if sn.half_angle > std::f64::consts::PI {
            return Err(self.invalid("sensor.half_angle", sn.half_angle, "at most pi"));
        }
        ck.positive("sensor.range", sn.range)?;
        ck.non_negative("sensor.range_jitter", sn.range_jitter)?;
        if sn.range_jitter >= sn.range {
            return Err(self.invalid("sensor.range_jitter", sn.range_jitter, "below sensor.range"));
        }
        ck.non_negative("sensor.margin", sn.margin)?;
        if self.types.is_empty() {
            return Err(self.invalid("types", "[]", "at least one obstacle type"));
        }
        for (i, t) in self.types.iter().enumerate() {
            if self.types[..i].iter().any(|o| o.name == t.name) {
                return Err(self.invalid(
                    &format!("types[{i}].name"),
                    &t.name,
                    "a unique type name",
                ));
            }
            if t.disks.is_empty() {
                return Err(self.invalid(&format!("types[{i}].disks"), "[]", "at least one disk"));
            }
            for (k, d) in t.disks.iter().enumerate() {
                let f = format!("types[{i}].disks[{k}]");
                ck.finite(&format!("{f}.offset[0]"), d.offset[0])?;
                ck.finite(&format!("{f}.offset[1]"), d.offset[1])?;
                ck.positive(&format!("{f}.radius"), d.radius)?;
                if d.radius <= sn.margin {
                    return Err(self.invalid(
                        &format!("{f}.radius"),
                        d.radius,
                        "larger than sensor.margin (the physical radius is radius - margin)",
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_obstacles_and_cases(&self, ck: &Checker) -> Result<(), ScenarioError> {
        for (i, o) in self.obstacles.iter().enumerate() {
            if self.obstacles[..i].iter().any(|p| p.label == o.label) {
                return Err(self.invalid(
                    &format!("obstacles[{i}].label"),
                    format!("{:?}", o.label),
                    "a unique obstacle label (messages and figures name obstacles by it)",
                ));
            }
            if self.type_index(&o.type_name).is_none() {
                return Err(self.invalid(
                    &format!("obstacles[{i}].type"),
                    &o.type_name,
                    "the name of a declared type",
                ));
            }
            ck.finite(&format!("obstacles[{i}].at[0]"), o.at[0])?;
            ck.finite(&format!("obstacles[{i}].at[1]"), o.at[1])?;
        }
        for (i, c) in self.cases.iter().enumerate() {
            let file_safe = c
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_');
            if c.name.is_empty() || !file_safe {
                return Err(self.invalid(
                    &format!("cases[{i}].name"),
                    format!("{:?}", c.name),
                    "a non-empty name of letters, digits, '-' and '_' (it names trajectory_<name>.csv)",
                ));
            }
            if self.cases[..i].iter().any(|o| o.name == c.name) {
                return Err(self.invalid(
                    &format!("cases[{i}].name"),
                    format!("{:?}", c.name),
                    "a unique case name",
                ));
            }
            if let Some(st) = c.start {
                for (k, v) in st.iter().enumerate() {
                    ck.finite(&format!("cases[{i}].start[{k}]"), *v)?;
                }
                self.check_speed(ck, &format!("cases[{i}].start[3]"), st[3])?;
            }
            ck.finite(&format!("cases[{i}].destination[0]"), c.destination[0])?;
            ck.finite(&format!("cases[{i}].destination[1]"), c.destination[1])?;
        }
        Ok(())
    }

    fn validate_training(&self, ck: &Checker) -> Result<(), ScenarioError> {
        if let Some(t) = &self.training {
            if self.type_index(&t.type_name).is_none() {
                return Err(self.invalid(
                    "training.type",
                    &t.type_name,
                    "the name of a declared type",
                ));
            }
            ck.finite("training.at[0]", t.at[0])?;
            ck.finite("training.at[1]", t.at[1])?;
            ck.horizon("training.horizon", t.horizon)?;
            ck.interval("training.band", t.band)?;
            ck.non_negative("training.band[0]", t.band[0])?;
            ck.interval("training.generalization_band", t.generalization_band)?;
            ck.non_negative("training.generalization_band[0]", t.generalization_band[0])?;
            ck.interval("training.theta", t.theta)?;
            ck.interval("training.speed", t.speed)?;
            ck.non_negative("training.speed[0]", t.speed[0])?;
            if let Some(d) = t.destination {
                ck.finite("training.destination[0]", d[0])?;
                ck.finite("training.destination[1]", d[1])?;
            }
            if let Some(l) = &t.learning {
                ck.learn_settings("training.learning", l)?;
            }
        }
        Ok(())
    }

    /// Starts and destinations lie outside every safe disk: inside one `b < 0`,
    /// and the HOCBF has nothing to keep (`docs/method.md`, section 3).
    fn check_positions(&self) -> Result<(), ScenarioError> {
        let mut points = vec![
            ("start".to_owned(), [self.start[0], self.start[1]]),
            ("destination".to_owned(), self.destination),
        ];
        for (i, c) in self.cases.iter().enumerate() {
            if let Some(st) = c.start {
                points.push((format!("cases[{i}].start"), [st[0], st[1]]));
            }
            points.push((format!("cases[{i}].destination"), c.destination));
        }
        for (field, p) in &points {
            for (k, o) in self.obstacles.iter().enumerate() {
                for d in self.obstacle_disks(k) {
                    let clearance = (p[0] - d.center[0]).hypot(p[1] - d.center[1]) - d.radius;
                    if clearance < 0.0 {
                        let physical = clearance + self.sensor.margin < 0.0;
                        return Err(self.invalid(
                            field,
                            format!("({}, {})", p[0], p[1]),
                            &format!(
                                "a point outside the safe disk of obstacle `{}` (it lies {:.3} m inside it{})",
                                o.label,
                                -clearance,
                                if physical { ", inside the physical disk" } else { "" }
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// What the file allows but probably does not mean, one message each: safe
    /// disks of different obstacles that overlap where their physical disks
    /// leave a gap (the robot, kept outside the safe disks, cannot pass a gap
    /// that is physically there).
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        for a in 0..self.obstacles.len() {
            for b in a + 1..self.obstacles.len() {
                for da in self.obstacle_disks(a) {
                    for db in self.obstacle_disks(b) {
                        let d = (da.center[0] - db.center[0]).hypot(da.center[1] - db.center[1]);
                        let physical_gap = d - (da.radius + db.radius) + 2.0 * self.sensor.margin;
                        if d < da.radius + db.radius && physical_gap > 0.0 {
                            out.push(format!(
                                "{}: the safe disks of obstacles `{}` and `{}` overlap and close a physical gap of {:.3} m: the robot will not pass between them",
                                self.source_name, self.obstacles[a].label, self.obstacles[b].label, physical_gap
                            ));
                        }
                    }
                }
            }
        }
        out
    }

    /// Controller settings of the closed loop: [`Self::controller_settings`] plus
    /// [`ClosedLoopSettings`].
    pub fn closed_loop_settings(&self, relax_bounds: bool) -> ControllerSettings {
        ControllerSettings {
            detour_clearance: self.detour_clearance(),
            ..self.controller_settings(relax_bounds)
        }
    }

    /// This scenario in the closed loop of `kind` (the file's when `None`).
    pub fn with_controller(&self, kind: Option<ControllerKind>) -> Scenario {
        let mut s = self.clone();
        if let Some(kind) = kind {
            s.closed_loop.controller = kind;
        }
        s
    }

    /// The detour tie-break's activation clearance in the closed loop: the
    /// file's (0: off), else the turning radius `v_max / u1_max` for the
    /// default controller and none for the paper's.
    pub fn detour_clearance(&self) -> Option<f64> {
        match self.closed_loop.detour_clearance {
            Some(w) => (w > 0.0).then_some(w),
            None => (self.closed_loop.controller == ControllerKind::Default)
                .then(|| self.limits.v_max / self.limits.u1_max),
        }
    }

    /// Index of the type called `name`.
    pub fn type_index(&self, name: &str) -> Option<usize> {
        self.types.iter().position(|t| t.name == name)
    }

    /// Controller settings of this scenario.
    pub fn controller_settings(&self, relax_bounds: bool) -> ControllerSettings {
        ControllerSettings {
            limits: self.limits,
            gains: self.gains,
            relax_bounds,
            ..ControllerSettings::default()
        }
    }

    /// The disks of obstacle `index` in world coordinates (safe radii).
    pub fn obstacle_disks(&self, index: usize) -> Vec<ActiveDisk> {
        let o = &self.obstacles[index];
        let t = self.type_index(&o.type_name).map(|i| &self.types[i]);
        t.map(|t| type_disks_at(t, o.at)).unwrap_or_default()
    }

    /// Every obstacle of the map in world coordinates.
    pub fn world_obstacles(&self) -> Vec<RobotObstacle> {
        (0..self.obstacles.len())
            .map(|i| {
                RobotObstacle::new(
                    self.obstacles[i].at,
                    self.obstacle_disks(i),
                    self.type_index(&self.obstacles[i].type_name).unwrap_or(0),
                )
            })
            .collect()
    }

    /// This scenario with the destination `d`, checked as the file's
    /// `destination` is (finite and at most 1e9, outside every safe disk,
    /// farther than `arrival_radius` from the start): the one check of the
    /// file, `simulate --destination` and Python's `destination=`.
    pub fn with_destination(&self, d: [f64; 2]) -> Result<Scenario, ScenarioError> {
        let mut s = self.clone();
        s.destination = d;
        s.validate()?;
        Ok(s)
    }

    /// A destination within `arrival_radius` of its start would "arrive" at t = 0.
    fn check_destinations_leave_start(&self) -> Result<(), ScenarioError> {
        let main = ("destination".to_owned(), self.start, self.destination);
        let cases = self.cases.iter().enumerate().map(|(i, c)| {
            (
                format!("cases[{i}].destination"),
                self.case_start(c),
                c.destination,
            )
        });
        for (field, start, d) in std::iter::once(main).chain(cases) {
            if (d[0] - start[0]).hypot(d[1] - start[1]) <= self.arrival_radius {
                return Err(self.invalid(
                    &field,
                    format!("({}, {})", d[0], d[1]),
                    &format!(
                        "a point farther than arrival_radius = {} m from the start ({}, {})",
                        self.arrival_radius, start[0], start[1]
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The start state of a case.
    pub fn case_start(&self, case: &Case) -> RobotState {
        case.start.unwrap_or(self.start)
    }

    /// The feedback-loop settings of `[training]` (see [`TrainingSpec::learning`]).
    pub fn learn_settings(&self) -> Option<LearnSettings> {
        self.training.as_ref().map(|t| match &t.learning {
            Some(l) => l.clone(),
            None if t.horizon == 1 => LearnSettings::table_one(),
            None => LearnSettings::table_two(),
        })
    }

    /// The generalization band of `[training]`, or the default `[13, 32]` without one.
    pub fn generalization_band(&self) -> [f64; 2] {
        self.training
            .as_ref()
            .map(|t| t.generalization_band)
            .unwrap_or([13.0, 32.0])
    }

    /// The learning destination (`docs/method.md`, section 8).
    pub fn training_destination(&self) -> Option<[f64; 2]> {
        self.training
            .as_ref()
            .map(|t| t.destination.unwrap_or(self.destination))
    }
}

/// The disks of type `t` placed at reference point `at`.
pub fn type_disks_at(t: &ObstacleType, at: [f64; 2]) -> Vec<ActiveDisk> {
    t.disks
        .iter()
        .map(|d| ActiveDisk {
            center: [at[0] + d.offset[0], at[1] + d.offset[1]],
            radius: d.radius,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both shipped robot files run the default controller, whose detour
    /// tie-break acts at the turning radius `v_max / u1_max` (10 m); the
    /// paper's controller has none, and 0 turns it off.
    #[test]
    fn shipped_closed_loop_settings_are_spec() {
        for name in ["robot-regular", "robot-irregular"] {
            let mut s = Scenario::load(name).unwrap();
            assert_eq!(s.closed_loop, ClosedLoopSettings::default(), "{name}");
            assert_eq!(s.closed_loop.controller, ControllerKind::Default);
            assert_eq!(s.detour_clearance(), Some(10.0), "{name}");
            s.closed_loop.controller = ControllerKind::Paper;
            assert_eq!(s.detour_clearance(), None, "{name}");
            s.closed_loop.detour_clearance = Some(5.0);
            assert_eq!(s.detour_clearance(), Some(5.0), "{name}");
            s.closed_loop.controller = ControllerKind::Default;
            s.closed_loop.detour_clearance = Some(0.0);
            assert_eq!(s.detour_clearance(), None, "{name}");
        }
    }

    #[test]
    fn builtins_load_and_match_spec() {
        let s = Scenario::load("robot-regular").unwrap();
        assert_eq!(s.limits, RobotLimits::default());
        assert_eq!(s.gains, Gains::default());
        assert_eq!(s.sensor, SensorSettings::default());
        assert_eq!(s.obstacles.len(), 3);
        assert_eq!(s.cases.len(), 8);
        assert_eq!(s.dt, 0.1);
        assert_eq!(s.t_f, 70.0);
        let irr = Scenario::load("robot-irregular").unwrap();
        let disks = irr.obstacle_disks(0);
        assert_eq!(disks[0].center, [22.0, 28.0]);
        assert_eq!(disks[1].center, [31.0, 19.0]);
        assert_eq!(irr.training.as_ref().unwrap().horizon, 60);
    }

    #[test]
    fn documented_defaults_match_spec() {
        let g = Gains::default();
        assert_eq!(
            (g.p1, g.p2, g.pv, g.clf_eps, g.slow_radius, g.p_h),
            (2.0, 0.5, 1.0, 10.0, 10.0, 1.0)
        );
        let l = RobotLimits::default();
        assert_eq!((l.u1_max, l.u2_max, l.v_min, l.v_max), (0.2, 0.5, 0.0, 2.0));
    }

    #[test]
    fn bad_values_name_the_field() {
        let base = crate::systems::BUILTIN[0].toml;
        let cases = [
            ("dt = 0.1", "dt = -0.1", "`dt`"),
            ("u1_max = 0.2 ", "u1_max = nan ", "limits.u1_max"),
            (
                "radius = 7.0 }]",
                "radius = 0.0 }]",
                "types[0].disks[0].radius",
            ),
            ("v_min = 0.0", "v_min = 3.0", "limits.v_min"),
            (
                "type = \"circle\"\nat = [32.0",
                "type = \"square\"\nat = [32.0",
                "obstacles[0].type",
            ),
        ];
        for (from, to, field) in cases {
            assert!(base.contains(from), "{from}");
            let text = base.replacen(from, to, 1);
            let err = Scenario::from_toml(&text, "x.toml")
                .unwrap_err()
                .to_string();
            assert!(err.contains(field), "{err}");
        }
        let err = Scenario::from_toml(&format!("{base}\nbogus = 1\n"), "x.toml").unwrap_err();
        assert!(err.to_string().contains("bogus"), "{err}");
        assert!(Scenario::load("no-such-scenario").is_err());
    }
}
