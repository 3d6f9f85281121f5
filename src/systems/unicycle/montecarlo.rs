//! Monte-Carlo comparison of controllers on random maps (issue 8).
//!
//! Each episode is a random map of the scenario's obstacle types (`docs/method.md`, section 7: for
//! `robot-regular`, 3–5 circles of `r = 7` whose safe disks do not overlap; for
//! `robot-irregular`, 1–2 pairs), a random start and destination, and the sensor
//! of `docs/method.md`, section 6, seeded per episode. Every controller runs the same episodes, and
//! each run is summarised by the closed-loop metrics of `docs/method.md`,
//! section 9: an infeasible
//! QP, a collision (min clearance `< 0`), arrival within `arrival_radius` by
//! `t_f`.
//!
//! Controllers ([`ControllerSpec`]):
//! - the plain CBF–CLF–QP (`docs/method.md`, section 5);
//! - the QP with a learned feasibility constraint (section 8);
//! - a minimum-braking-distance CBF beside each disk HOCBF, in the spirit of
//!   Ames, Xu, Grizzle, Tabuada, "Control barrier function based quadratic
//!   programs for safety critical systems", IEEE TAC 62(8), 2017 (the braking
//!   distance barrier of their adaptive-cruise example), see
//!   [`crate::systems::unicycle::braking_row`];
//! - the plain QP with more conservative class-K gains `p1`, `p2`: the tuning
//!   the "penalty method" of Xiao & Belta, "High order control barrier
//!   functions", IEEE TAC 67(7), 2022 (online 2021) addresses; here the gains are
//!   picked by a small grid search ([`gain_grid`]) on the training band's
//!   infeasibility rate (section 9), the grid being reported.
//!
//! The scenario's keys in the episodes (issue 26): every episode is the
//! scenario with its map replaced ([`Episode::scenario`]) and every
//! controller starts from [`Scenario::closed_loop_settings`], the settings
//! `simulate` runs, so each key reaches them as it reaches `simulate`:
//! - `dt`, `t_f`, `arrival_radius`, `sensor` (seeded per episode): the run of
//!   each episode, as in `simulate`;
//! - `limits`, `gains`, `[closed_loop]` (`controller`, `detour_clearance`): every
//!   controller (the tuned-gains baseline replaces `p1`, `p2` by its grid's,
//!   the braking baseline adds its row); `limits` also bound the start speed;
//! - `types`: the obstacles placed on the random maps;
//! - `[training]`: the constraints trained in-process, as `train`;
//! - `obstacles`, `start`, `destination`, `cases`: replaced by each episode's
//!   draw (what a random map is);
//! - with `--mix OTHER`, only OTHER's types (and training) are used; any of
//!   its closed-loop keys that differ are named in a warning.
//!
//! Randomness: one master `ChaCha8Rng` from the user's seed draws one `u64` per
//! episode; the episode's map, start, destination and sensor seed come from a
//! `ChaCha8Rng` of that seed alone. Episodes run in parallel (rayon) and results
//! are collected in episode order, so they are identical for any thread count.

use crate::core::check::Fields;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use thiserror::Error;

use crate::core::controller::ControlError;
use crate::core::plant::Label;
use crate::core::simulate::SimError;
use crate::learn::problem::{Region, label_all, sample_many};
use crate::scenario::ScenarioError;
use crate::systems::unicycle::dynamics::RobotState;
use crate::systems::unicycle::learning::RobotLearning;
use crate::systems::unicycle::plant::ControllerSettings;
use crate::systems::unicycle::rows::ActiveDisk;
use crate::systems::unicycle::run::{
    COLLISION_TOLERANCE, RobotRun, RunSpec, TypeConstraint, simulate_with_settings,
};
use crate::systems::unicycle::scenario::{ObstaclePlacement, Scenario, type_disks_at};

/// Errors of a Monte-Carlo run.
#[derive(Debug, Error)]
pub enum MonteCarloError {
    /// A setting is out of range.
    #[error("invalid Monte-Carlo setting `{field}`: {message}")]
    Invalid {
        /// The setting.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// No map satisfying the placement rules was found.
    #[error(
        "episode {episode}: could not place {what} after {tries} tries (box too small for the obstacles?)"
    )]
    Placement {
        /// Episode index.
        episode: usize,
        /// What could not be placed.
        what: String,
        /// Attempts made.
        tries: usize,
    },
    /// A simulation stopped with an error (not an infeasible QP, which is an outcome).
    #[error("episode {episode}, controller `{controller}`: {source}")]
    Sim {
        /// Episode index.
        episode: usize,
        /// Controller name.
        controller: String,
        /// Cause.
        source: SimError,
    },
    /// The scenario lacks what the run needs.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Labelling for the gain grid failed.
    #[error("gain grid: {0}")]
    Control(#[from] ControlError),
}

/// How random maps, starts and destinations are drawn.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MapSpec {
    /// Inclusive range of the number of obstacles per map.
    pub obstacles: [usize; 2],
    /// Box `[xmin, xmax, ymin, ymax]` for obstacle reference points.
    pub obstacle_box: [f64; 4],
    /// Box `[xmin, xmax, ymin, ymax]` for starts and destinations.
    pub area: [f64; 4],
    /// Minimum gap between the safe circles of different obstacles (m).
    pub gap: f64,
    /// Minimum clearance of the start from every safe circle (m).
    pub start_margin: f64,
    /// Minimum clearance of the destination from every safe circle (m).
    pub destination_margin: f64,
    /// Minimum start–destination distance (m).
    pub min_travel: f64,
    /// Start speed range.
    pub start_speed: [f64; 2],
    /// Rejection-sampling attempts per object before giving up.
    pub max_tries: usize,
}

impl MapSpec {
    /// Defaults for `scenario`. When every type is a single disk: 3–5
    /// obstacles with reference points in `[5, 45]²`, starts and destinations
    /// in `[0, 50]²`. Otherwise (the irregular pair is about 27 m across, and a
    /// mix of types): 1–3 obstacles in `[5, 65]²`, starts and destinations in
    /// `[0, 70]²`, so that three pairs fit with room to pass (the robot covers
    /// up to 140 m in the 70 s of a run). Both: safe circles of different
    /// obstacles at least 1 m apart; the start at least 5 m clear of every safe
    /// circle (so that the robot, up to 2 m/s, can still brake or turn away
    /// after first sensing an obstacle), the destination at least 1 m clear;
    /// start and destination at least 20 m apart; start speed in
    /// `[v_min, v_max]`.
    pub fn for_scenario(scenario: &Scenario) -> Self {
        let single = scenario.types.iter().all(|t| t.disks.len() == 1);
        let (obstacles, side) = if single {
            ([3, 5], 50.0)
        } else {
            ([1, 3], 70.0)
        };
        Self {
            obstacles,
            obstacle_box: [5.0, side - 5.0, 5.0, side - 5.0],
            area: [0.0, side, 0.0, side],
            gap: 1.0,
            start_margin: 5.0,
            destination_margin: 1.0,
            min_travel: 20.0,
            start_speed: [scenario.limits.v_min, scenario.limits.v_max],
            max_tries: 10_000,
        }
    }

    /// Checks the numbers.
    pub fn validate(&self) -> Result<(), MonteCarloError> {
        let ck = Fields::new(
            |field: &str, value, expected: &str| MonteCarloError::Invalid {
                field: field.to_owned(),
                message: format!("{value}, expected {expected}"),
            },
        );
        ck.require(
            self.obstacles[0] <= self.obstacles[1],
            "obstacles",
            format!("{:?}", self.obstacles),
            "[low, high] with low <= high",
        )?;
        for (field, b) in [("obstacle_box", self.obstacle_box), ("area", self.area)] {
            ck.all_finite(field, &b)?;
            ck.require(
                b[0] < b[1] && b[2] < b[3],
                field,
                format!("{b:?}"),
                "[xmin, xmax, ymin, ymax] with min < max",
            )?;
        }
        for (field, v) in [
            ("gap", self.gap),
            ("start_margin", self.start_margin),
            ("destination_margin", self.destination_margin),
            ("min_travel", self.min_travel),
        ] {
            ck.non_negative(field, v)?;
        }
        ck.interval("start_speed", self.start_speed)?;
        ck.at_least("max_tries", self.max_tries, 1)
    }
}

/// `scenario` with the obstacle types of `other` it lacks (same disks)
/// appended, so that random maps mix both (`montecarlo --mix`).
pub fn mix_types(scenario: &Scenario, other: &Scenario) -> Scenario {
    let mut s = scenario.clone();
    for t in &other.types {
        if !s.types.iter().any(|u| u.disks == t.disks) {
            let mut t = t.clone();
            if s.types.iter().any(|u| u.name == t.name) {
                t.name = format!("{}:{}", other.name, t.name);
            }
            s.types.push(t);
        }
    }
    s
}

/// One random episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Episode {
    /// Index in the run.
    pub index: usize,
    /// The seed everything of the episode is drawn from.
    pub seed: u64,
    /// Obstacles of the map.
    pub obstacles: Vec<ObstaclePlacement>,
    /// Start state.
    pub start: RobotState,
    /// Destination.
    pub destination: [f64; 2],
    /// Sensor seed (`docs/method.md`, section 6).
    pub sensor_seed: u64,
}

impl Episode {
    /// `scenario` with its obstacles, start and destination replaced by the episode's.
    pub fn scenario(&self, scenario: &Scenario) -> Scenario {
        let mut s = scenario.clone();
        s.obstacles = self.obstacles.clone();
        // The episode's own start and destination; the scenario's cases are
        // not part of a random map.
        s.start = self.start;
        s.destination = self.destination;
        s.cases.clear();
        s
    }

    /// The episode as a scenario file: `feasible simulate FILE --seed S`
    /// (`S` in its first lines) replays it.
    pub fn to_toml(&self, scenario: &Scenario) -> Result<String, MonteCarloError> {
        let mut map = self.scenario(scenario);
        map.name = format!("{}-episode-{}", scenario.name, self.index);
        map.description = format!(
            "Monte-Carlo episode {} of `{}` (episode seed {})",
            self.index, scenario.name, self.seed
        );
        let body = toml::to_string(&map).map_err(|e| MonteCarloError::Invalid {
            field: "episode".into(),
            message: e.to_string(),
        })?;
        Ok(format!(
            "# Monte-Carlo episode {} of `{}`; replay: feasible simulate THIS_FILE --seed {} [--constraint MODEL]\n{body}",
            self.index, scenario.name, self.sensor_seed
        ))
    }

    /// The run of this episode.
    pub fn run_spec(&self) -> RunSpec {
        RunSpec {
            start: self.start,
            destination: self.destination,
            seed: self.sensor_seed,
            relax_bounds: false,
        }
    }
}

/// One seed per episode from the master `seed`.
pub fn episode_seeds(seed: u64, episodes: usize) -> Vec<u64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..episodes).map(|_| rng.next_u64()).collect()
}

fn uniform<R: Rng>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

/// Smallest clearance of point `p` from the safe circles of `disks`.
pub fn clearance(p: [f64; 2], disks: &[ActiveDisk]) -> f64 {
    disks
        .iter()
        .map(|d| (p[0] - d.center[0]).hypot(p[1] - d.center[1]) - d.radius)
        .fold(f64::INFINITY, f64::min)
}

/// Draws the map, start and destination of episode `index` from `seed`.
pub fn generate_episode(
    scenario: &Scenario,
    spec: &MapSpec,
    index: usize,
    seed: u64,
) -> Result<Episode, MonteCarloError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = rng.random_range(spec.obstacles[0]..=spec.obstacles[1]);
    let ob = spec.obstacle_box;
    let mut obstacles: Vec<ObstaclePlacement> = Vec::with_capacity(n);
    let mut disks: Vec<ActiveDisk> = Vec::new();
    for k in 0..n {
        let ty = &scenario.types[rng.random_range(0..scenario.types.len())];
        let mut placed = false;
        for _ in 0..spec.max_tries {
            let at = [
                uniform(&mut rng, ob[0], ob[1]),
                uniform(&mut rng, ob[2], ob[3]),
            ];
            let new = type_disks_at(ty, at);
            let apart = new.iter().all(|a| {
                disks.iter().all(|b| {
                    (a.center[0] - b.center[0]).hypot(a.center[1] - b.center[1])
                        >= a.radius + b.radius + spec.gap
                })
            });
            if apart {
                disks.extend(new);
                obstacles.push(ObstaclePlacement {
                    label: obstacle_label(k),
                    type_name: ty.name.clone(),
                    at,
                });
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(MonteCarloError::Placement {
                episode: index,
                what: format!("obstacle {} of {n}", k + 1),
                tries: spec.max_tries,
            });
        }
    }
    let a = spec.area;
    let point = |rng: &mut ChaCha8Rng, margin: f64| -> Option<[f64; 2]> {
        (0..spec.max_tries).find_map(|_| {
            let p = [uniform(rng, a[0], a[1]), uniform(rng, a[2], a[3])];
            (clearance(p, &disks) >= margin).then_some(p)
        })
    };
    let fail = |what: &str| MonteCarloError::Placement {
        episode: index,
        what: what.into(),
        tries: spec.max_tries,
    };
    let p0 = point(&mut rng, spec.start_margin).ok_or_else(|| fail("the start"))?;
    let theta = uniform(&mut rng, -std::f64::consts::PI, std::f64::consts::PI);
    let v = uniform(&mut rng, spec.start_speed[0], spec.start_speed[1]);
    let destination = (0..spec.max_tries)
        .find_map(|_| {
            point(&mut rng, spec.destination_margin)
                .filter(|d| (d[0] - p0[0]).hypot(d[1] - p0[1]) >= spec.min_travel)
        })
        .ok_or_else(|| fail("the destination"))?;
    let sensor_seed = rng.next_u64();
    Ok(Episode {
        index,
        seed,
        obstacles,
        start: [p0[0], p0[1], theta, v],
        destination,
        sensor_seed,
    })
}

fn obstacle_label(k: usize) -> String {
    let letters = b"ABCDEFGHIJKLMNOPQRSTUVWXYZ";
    match letters.get(k) {
        Some(c) => (*c as char).to_string(),
        None => format!("O{}", k + 1),
    }
}

/// A controller compared in the run.
#[derive(Clone, Debug)]
pub struct ControllerSpec {
    /// Name in tables, JSON and CSV.
    pub name: String,
    /// Controller settings (gains, limits, optional rows).
    pub settings: ControllerSettings,
    /// Learned constraints in the QP.
    pub constraints: Vec<TypeConstraint>,
}

/// Every controller of the study starts from the scenario's closed loop, as
/// `simulate` does ([`Scenario::closed_loop_settings`]: limits, gains and the
/// `[closed_loop]` table); the baselines then change only what names them.
impl ControllerSpec {
    /// The plain CBF–CLF–QP of the scenario.
    pub fn plain(scenario: &Scenario) -> Self {
        Self {
            name: "plain".into(),
            settings: scenario.closed_loop_settings(false),
            constraints: Vec::new(),
        }
    }

    /// The QP with learned constraints; `name` should contain `learned`.
    pub fn learned(scenario: &Scenario, name: &str, constraints: Vec<TypeConstraint>) -> Self {
        Self {
            name: name.into(),
            settings: scenario.closed_loop_settings(false),
            constraints,
        }
    }

    /// The QP with a braking-distance CBF of gain `k` beside each disk HOCBF.
    pub fn braking(scenario: &Scenario, k: f64) -> Self {
        Self {
            name: format!("braking-cbf (k={k})"),
            settings: ControllerSettings {
                braking_cbf_gain: Some(k),
                ..scenario.closed_loop_settings(false)
            },
            constraints: Vec::new(),
        }
    }

    /// The plain QP with gains `p1`, `p2`.
    pub fn gains(scenario: &Scenario, p1: f64, p2: f64, why: &str) -> Self {
        let mut settings = scenario.closed_loop_settings(false);
        settings.gains.p1 = p1;
        settings.gains.p2 = p2;
        Self {
            name: format!("tuned-gains {why} (p1={p1}, p2={p2})"),
            settings,
            constraints: Vec::new(),
        }
    }
}

/// The outcome of one controller on one episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunOutcome {
    /// Time of the first infeasible QP.
    pub infeasible_at: Option<f64>,
    /// `min_t` clearance over every obstacle (until the run stopped).
    pub min_clearance: f64,
    /// First time within the arrival radius.
    pub arrival_time: Option<f64>,
    /// Start of a stall that lasted to the end, away from the destination
    /// ([`crate::core::simulate::StallRule`]).
    pub stalled_at: Option<f64>,
    /// Distance to the destination at the end.
    pub final_distance: f64,
}

impl RunOutcome {
    fn of(t: &RobotRun) -> Self {
        Self {
            infeasible_at: t.infeasible_at,
            min_clearance: t.min_clearance,
            arrival_time: t.arrival_time,
            stalled_at: t.stalled_at,
            final_distance: t.final_distance,
        }
    }

    /// Min clearance below 0.
    pub fn collided(&self) -> bool {
        self.min_clearance < -COLLISION_TOLERANCE
    }
}

/// Per-controller totals (the `--json` entries).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ControllerSummary {
    /// Controller name.
    pub name: String,
    /// Episodes run.
    pub episodes: usize,
    /// Episodes with an infeasible QP.
    pub infeasible: usize,
    /// Episodes with min clearance `< 0`.
    pub collisions: usize,
    /// Episodes that stalled (feasible, stopped short of the destination).
    pub stalled: usize,
    /// Episodes that arrived within `t_f`.
    pub arrived: usize,
    /// Mean arrival time over the arrivals (`None` without arrivals).
    pub mean_arrival_time: Option<f64>,
    /// Mean of the per-episode min clearance.
    pub mean_min_clearance: f64,
    /// Smallest per-episode min clearance (how deep a collision went).
    pub worst_min_clearance: f64,
}

impl ControllerSummary {
    /// Summarises `outcomes` of controller `name`.
    pub fn of(name: &str, outcomes: &[&RunOutcome]) -> Self {
        let arrivals: Vec<f64> = outcomes.iter().filter_map(|o| o.arrival_time).collect();
        let n = outcomes.len();
        Self {
            name: name.into(),
            episodes: n,
            infeasible: outcomes
                .iter()
                .filter(|o| o.infeasible_at.is_some())
                .count(),
            collisions: outcomes.iter().filter(|o| o.collided()).count(),
            stalled: outcomes.iter().filter(|o| o.stalled_at.is_some()).count(),
            arrived: arrivals.len(),
            mean_arrival_time: (!arrivals.is_empty())
                .then(|| arrivals.iter().sum::<f64>() / arrivals.len() as f64),
            mean_min_clearance: outcomes.iter().map(|o| o.min_clearance).sum::<f64>() / n as f64,
            worst_min_clearance: outcomes
                .iter()
                .map(|o| o.min_clearance)
                .fold(f64::INFINITY, f64::min),
        }
    }
}

/// Settings of a run.
#[derive(Clone, Debug)]
pub struct MonteCarloSettings {
    /// Number of episodes.
    pub episodes: usize,
    /// Master seed.
    pub seed: u64,
    /// Map generator.
    pub map: MapSpec,
}

/// A finished run.
#[derive(Clone, Debug)]
pub struct MonteCarloResult {
    /// The episodes, in order.
    pub episodes: Vec<Episode>,
    /// `outcomes[e][c]`: episode `e`, controller `c`.
    pub outcomes: Vec<Vec<RunOutcome>>,
    /// Per-controller totals, in controller order.
    pub summaries: Vec<ControllerSummary>,
}

pub use crate::scenario::MAX_EPISODES;

/// `Ok` for `1..=`[`MAX_EPISODES`] episodes (checked by [`run`]; callers
/// check before training their controllers).
pub fn check_episodes(episodes: usize) -> Result<(), MonteCarloError> {
    if (1..=MAX_EPISODES).contains(&episodes) {
        Ok(())
    } else {
        Err(MonteCarloError::Invalid {
            field: "episodes".into(),
            message: format!("{episodes}: expected 1 to {MAX_EPISODES}"),
        })
    }
}

/// Runs every controller on `settings.episodes` random episodes, in parallel on
/// the current rayon pool; `progress` is called once per finished episode.
pub fn run(
    scenario: &Scenario,
    controllers: &[ControllerSpec],
    settings: &MonteCarloSettings,
    progress: &(dyn Fn() + Sync),
) -> Result<MonteCarloResult, MonteCarloError> {
    settings.map.validate()?;
    check_episodes(settings.episodes)?;
    if controllers.is_empty() {
        return Err(MonteCarloError::Invalid {
            field: "controllers".into(),
            message: "at least one controller".into(),
        });
    }
    let seeds = episode_seeds(settings.seed, settings.episodes);
    let per_episode: Vec<(Episode, Vec<RunOutcome>)> = seeds
        .par_iter()
        .enumerate()
        .map(|(i, &seed)| {
            let ep = generate_episode(scenario, &settings.map, i, seed)?;
            let outcomes = run_episode(scenario, controllers, &ep)?
                .iter()
                .map(RunOutcome::of)
                .collect();
            progress();
            Ok((ep, outcomes))
        })
        .collect::<Result<_, MonteCarloError>>()?;
    let (episodes, outcomes): (Vec<_>, Vec<_>) = per_episode.into_iter().unzip();
    let summaries = controllers
        .iter()
        .enumerate()
        .map(|(c, spec)| {
            let col: Vec<&RunOutcome> = outcomes.iter().map(|o: &Vec<RunOutcome>| &o[c]).collect();
            ControllerSummary::of(&spec.name, &col)
        })
        .collect();
    Ok(MonteCarloResult {
        episodes,
        outcomes,
        summaries,
    })
}

/// The trajectories of every controller on episode `ep` (in controller order).
pub fn run_episode(
    scenario: &Scenario,
    controllers: &[ControllerSpec],
    ep: &Episode,
) -> Result<Vec<RobotRun>, MonteCarloError> {
    let map = ep.scenario(scenario);
    let spec = ep.run_spec();
    controllers
        .iter()
        .map(|c| {
            simulate_with_settings(&map, &c.constraints, &spec, c.settings.clone()).map_err(
                |source| MonteCarloError::Sim {
                    episode: ep.index,
                    controller: c.name.clone(),
                    source,
                },
            )
        })
        .collect()
}

/// One point of the gain grid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GridPoint {
    /// `alpha1` gain.
    pub p1: f64,
    /// `alpha2` gain.
    pub p2: f64,
    /// States sampled (all in the band, so all with `b >= 0`).
    pub samples: usize,
    /// Sampled states admissible under these gains (`b, psi1 >= 0`).
    pub admissible: usize,
    /// Of those, infeasible at horizon 1 (the first QP has no solution).
    pub infeasible: usize,
}

impl GridPoint {
    /// Infeasibility rate of this point.
    pub fn rate(&self) -> f64 {
        if self.admissible == 0 {
            f64::NAN
        } else {
            self.infeasible as f64 / self.admissible as f64
        }
    }

    /// Share of the sampled states that are inadmissible (`psi1 < 0`) or
    /// infeasible: the rate without the reward for shrinking the admissible set.
    pub fn failure_share(&self) -> f64 {
        if self.samples == 0 {
            f64::NAN
        } else {
            (self.samples - self.admissible + self.infeasible) as f64 / self.samples as f64
        }
    }
}

/// How [`best_gains`] ranks grid points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GainCriterion {
    /// The in-band infeasibility rate (among admissible states).
    Rate,
    /// [`GridPoint::failure_share`].
    FailureShare,
}

/// The default grid of [`gain_grid`]: `p1` in {0.25, 0.5, 1, 2}, `p2` in
/// {0.25, 0.5, 1, 2} (the default `(2, 0.5)` is a grid point).
pub const DEFAULT_P1: &[f64] = &[0.25, 0.5, 1.0, 2.0];
/// See [`DEFAULT_P1`].
pub const DEFAULT_P2: &[f64] = &[0.25, 0.5, 1.0, 2.0];

/// Infeasibility rate of the plain QP on the scenario's training band (its
/// sampling, horizon 1, no learned rows) for every `(p1, p2)`, on the same
/// `samples` states drawn from `seed`. Smaller gains shrink the admissible set
/// (`psi1 = b' + p1 b >= 0`), so each point reports its own admissible count.
pub fn gain_grid(
    scenario: &Scenario,
    p1s: &[f64],
    p2s: &[f64],
    samples: usize,
    seed: u64,
) -> Result<Vec<GridPoint>, MonteCarloError> {
    let base = RobotLearning::from_scenario(scenario, Some(1))?;
    let states = sample_many(&base, samples, Region::Band, seed);
    let mut out = Vec::new();
    for &p1 in p1s {
        for &p2 in p2s {
            if !(p1.is_finite() && p1 > 0.0 && p2.is_finite() && p2 > 0.0) {
                return Err(MonteCarloError::Invalid {
                    field: "gain grid".into(),
                    message: format!("gains must be positive and finite, got p1={p1}, p2={p2}"),
                });
            }
            let mut settings = scenario.controller_settings(false);
            settings.gains.p1 = p1;
            settings.gains.p2 = p2;
            let setting = base.clone().with_controller(settings);
            let labels = label_all(&setting, &states, &[], None)?;
            let admissible = labels
                .iter()
                .filter(|l| **l != Label::NotAdmissible)
                .count();
            let infeasible = labels.iter().filter(|l| **l == Label::Infeasible).count();
            out.push(GridPoint {
                p1,
                p2,
                samples,
                admissible,
                infeasible,
            });
        }
    }
    Ok(out)
}

/// The grid point ranked first by `criterion` (lowest value); ties go to the
/// larger admissible set (the less conservative gains), then to grid order.
pub fn best_gains(grid: &[GridPoint], criterion: GainCriterion) -> Option<&GridPoint> {
    let key = |g: &GridPoint| match criterion {
        GainCriterion::Rate => g.rate(),
        GainCriterion::FailureShare => g.failure_share(),
    };
    let mut best: Option<&GridPoint> = None;
    for g in grid.iter().filter(|g| g.admissible > 0) {
        let better = match best {
            None => true,
            Some(b) => key(g) < key(b) || (key(g) == key(b) && g.admissible > b.admissible),
        };
        if better {
            best = Some(g);
        }
    }
    best
}

/// The controller table printed by the CLI.
pub fn format_summaries(summaries: &[ControllerSummary]) -> String {
    let w = summaries
        .iter()
        .map(|s| s.name.len())
        .max()
        .unwrap_or(10)
        .max(10);
    let mut out = format!(
        "{:<w$}  {:>8}  {:>10}  {:>10}  {:>7}  {:>14}  {:>12}  {:>12}  {:>12}\n",
        "controller",
        "episodes",
        "infeasible",
        "collisions",
        "stalled",
        "arrived",
        "mean t_arr",
        "mean min clr",
        "worst clr"
    );
    for s in summaries {
        let pct = if s.episodes > 0 {
            100.0 * s.arrived as f64 / s.episodes as f64
        } else {
            0.0
        };
        out.push_str(&format!(
            "{:<w$}  {:>8}  {:>10}  {:>10}  {:>7}  {:>14}  {:>12}  {:>12.3}  {:>12.3e}\n",
            s.name,
            s.episodes,
            s.infeasible,
            s.collisions,
            s.stalled,
            format!("{} ({pct:.1} %)", s.arrived),
            s.mean_arrival_time
                .map(|t| format!("{t:.1} s"))
                .unwrap_or_else(|| "-".into()),
            s.mean_min_clearance,
            s.worst_min_clearance,
        ));
    }
    out
}

/// `episodes.csv`: one row per episode and controller.
pub fn episodes_csv(result: &MonteCarloResult, controllers: &[ControllerSpec]) -> String {
    let mut out = String::from(
        "episode,seed,controller,obstacles,start_x,start_y,start_theta,start_v,destination_x,destination_y,infeasible,infeasible_at,collision,min_clearance,stalled,stalled_at,arrived,arrival_time,final_distance\n",
    );
    for (ep, outs) in result.episodes.iter().zip(&result.outcomes) {
        let obstacles: Vec<String> = ep
            .obstacles
            .iter()
            .map(|o| format!("{}@{}:{}", o.type_name, o.at[0], o.at[1]))
            .collect();
        for (c, o) in controllers.iter().zip(outs) {
            let opt = |v: Option<f64>| v.map(|t| t.to_string()).unwrap_or_default();
            out.push_str(&format!(
                "{},{},\"{}\",{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                ep.index,
                ep.seed,
                c.name.replace('"', "'"),
                obstacles.join(";"),
                ep.start[0],
                ep.start[1],
                ep.start[2],
                ep.start[3],
                ep.destination[0],
                ep.destination[1],
                o.infeasible_at.is_some(),
                opt(o.infeasible_at),
                o.collided(),
                o.min_clearance,
                o.stalled_at.is_some(),
                opt(o.stalled_at),
                o.arrival_time.is_some(),
                opt(o.arrival_time),
                o.final_distance,
            ));
        }
    }
    out
}

/// Up to `n` episode indices for the figure: episodes where some controller
/// failed (infeasible, collision or no arrival) first, in order, then the rest.
pub fn sample_episodes(result: &MonteCarloResult, n: usize) -> Vec<usize> {
    let failed = |outs: &Vec<RunOutcome>| {
        outs.iter()
            .any(|o| o.infeasible_at.is_some() || o.collided() || o.arrival_time.is_none())
    };
    let mut pick: Vec<usize> = (0..result.episodes.len())
        .filter(|&i| failed(&result.outcomes[i]))
        .take(n)
        .collect();
    for i in 0..result.episodes.len() {
        if pick.len() >= n {
            break;
        }
        if !pick.contains(&i) {
            pick.push(i);
        }
    }
    pick.sort_unstable();
    pick
}

/// `montecarlo.svg`: a grid of small maps of the episodes `picked` (re-simulated,
/// which is deterministic), one path per controller, failures marked.
pub fn montecarlo_svg(
    scenario: &Scenario,
    controllers: &[ControllerSpec],
    result: &MonteCarloResult,
    picked: &[usize],
) -> Result<String, MonteCarloError> {
    let mut tiles = Vec::new();
    for &i in picked {
        let Some(ep) = result.episodes.get(i) else {
            continue;
        };
        let map = ep.scenario(scenario);
        let trajectories = run_episode(scenario, controllers, ep)?;
        let mut sensed = vec![false; map.obstacles.len()];
        for t in &trajectories {
            for (s, v) in sensed.iter_mut().zip(&t.sensed) {
                *s |= *v;
            }
        }
        let paths = controllers
            .iter()
            .zip(&trajectories)
            .enumerate()
            .map(|(k, (c, t))| {
                let points: Vec<(f64, f64)> =
                    t.steps.iter().map(|s| (s.state[0], s.state[1])).collect();
                let failed = t.infeasible_at.is_some() || t.min_clearance < -COLLISION_TOLERANCE;
                crate::plot::Path {
                    label: c.name.clone(),
                    failed_at: if failed { points.last().copied() } else { None },
                    points,
                    // One star per map (the plot labels it with the path's name).
                    destination: (k == 0).then_some((ep.destination[0], ep.destination[1])),
                }
            })
            .collect();
        let a = result
            .episodes
            .first()
            .map(|_| [-2.0, 52.0, -2.0, 52.0])
            .unwrap_or_default();
        let svg = crate::plot::map_svg(&crate::plot::MapFigure {
            title: format!("episode {} (seed {})", ep.index, ep.seed),
            disks: crate::systems::unicycle::figures::scenario_disks(&map, &sensed),
            paths,
            start: Some((ep.start[0], ep.start[1])),
            bounds: Some((a[0], a[1], a[2], a[3])),
        })
        .map_err(|e| MonteCarloError::Invalid {
            field: "figure".into(),
            message: e.to_string(),
        })?;
        tiles.push(svg);
    }
    Ok(grid_svg(&tiles, 3))
}

/// Places SVG documents (as made by [`crate::plot`]) in a grid of `cols` columns.
fn grid_svg(tiles: &[String], cols: usize) -> String {
    let size = |svg: &str, attr: &str| -> f64 {
        let key = format!("{attr}=\"");
        svg.find(&key)
            .and_then(|i| {
                let rest = &svg[i + key.len()..];
                rest.find('"').and_then(|j| rest[..j].parse().ok())
            })
            .unwrap_or(400.0)
    };
    let (w, h) = tiles.iter().fold((0.0f64, 0.0f64), |(w, h), t| {
        (w.max(size(t, "width")), h.max(size(t, "height")))
    });
    let cols = cols.max(1).min(tiles.len().max(1));
    let rows = tiles.len().div_ceil(cols).max(1);
    let (tw, th) = (w * cols as f64, h * rows as f64);
    let mut out = format!(
        "<svg width=\"{tw}\" height=\"{th}\" viewBox=\"0 0 {tw} {th}\" xmlns=\"http://www.w3.org/2000/svg\" style=\"max-width:100%;height:auto\">\n<title>Monte-Carlo episodes</title>\n<rect width=\"{tw}\" height=\"{th}\" fill=\"white\"/>\n"
    );
    for (k, t) in tiles.iter().enumerate() {
        let x = (k % cols) as f64 * w;
        let y = (k / cols) as f64 * h;
        let body = t.strip_prefix("<svg ").unwrap_or(t);
        // A CSS size on a nested <svg> overrides its x/y placement in some renderers.
        let body = body.replacen(" style=\"max-width:100%;height:auto\"", "", 1);
        out.push_str(&format!("<svg x=\"{x}\" y=\"{y}\" {body}\n"));
    }
    out.push_str("</svg>\n");
    out
}

/// Trains the scenario's default constraint in-process (what `feasible train
/// SCENARIO --seed SEED` writes) and returns it for the types of `target`
/// (the scenario itself, or a map mixing its types with others').
pub fn train_constraint(
    scenario: &Scenario,
    target: &Scenario,
    seed: u64,
    progress: crate::learn::Progress<'_>,
) -> Result<TypeConstraint, Box<dyn std::error::Error + Send + Sync>> {
    let (setting, learn) = crate::systems::unicycle::model::training_setup(scenario)?;
    let trained = crate::learn::train(&setting, &learn, seed, progress)?;
    let mut constraint = crate::systems::unicycle::model::trained_constraint(&setting, &trained);
    let disks = &scenario.types[constraint.type_index].disks;
    constraint.type_index = target
        .types
        .iter()
        .position(|t| &t.disks == disks)
        .ok_or_else(|| format!("type of `{}` missing from `{}`", scenario.name, target.name))?;
    Ok(constraint)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn regular() -> Scenario {
        Scenario::load("robot-regular").unwrap()
    }

    #[test]
    fn maps_respect_the_rules() {
        for name in ["robot-regular", "robot-irregular"] {
            let s = Scenario::load(name).unwrap();
            let spec = MapSpec::for_scenario(&s);
            for (i, seed) in episode_seeds(7, 200).into_iter().enumerate() {
                let ep = generate_episode(&s, &spec, i, seed).unwrap();
                let n = ep.obstacles.len();
                assert!((spec.obstacles[0]..=spec.obstacles[1]).contains(&n), "{n}");
                let map = ep.scenario(&s);
                let per: Vec<Vec<ActiveDisk>> = (0..n).map(|k| map.obstacle_disks(k)).collect();
                for a in 0..n {
                    let o = ep.obstacles[a].at;
                    let b = spec.obstacle_box;
                    assert!(o[0] >= b[0] && o[0] <= b[1] && o[1] >= b[2] && o[1] <= b[3]);
                    for b in 0..a {
                        for da in &per[a] {
                            for db in &per[b] {
                                let d = (da.center[0] - db.center[0])
                                    .hypot(da.center[1] - db.center[1]);
                                assert!(d >= da.radius + db.radius + spec.gap, "{name} ep {i}");
                            }
                        }
                    }
                }
                let all: Vec<ActiveDisk> = per.concat();
                assert!(clearance([ep.start[0], ep.start[1]], &all) >= spec.start_margin);
                assert!(clearance(ep.destination, &all) >= spec.destination_margin);
                let travel =
                    (ep.destination[0] - ep.start[0]).hypot(ep.destination[1] - ep.start[1]);
                assert!(travel >= spec.min_travel);
                assert!((0.0..=2.0).contains(&ep.start[3]));
                assert!(ep.start[2].abs() <= std::f64::consts::PI);
                map.validate().unwrap();
            }
        }
    }

    /// A map of mixed types holds both, and an episode written as a scenario
    /// file reads back as the same map, start and destination.
    #[test]
    fn mixed_maps_and_exported_episodes() {
        let pair = Scenario::load("robot-irregular").unwrap();
        let mixed = mix_types(&pair, &regular());
        assert_eq!(mixed.types.len(), 2);
        assert_eq!(mix_types(&mixed, &regular()).types.len(), 2);
        let spec = MapSpec::for_scenario(&mixed);
        assert_eq!(spec.obstacles, [1, 3]);
        let mut seen = std::collections::BTreeSet::new();
        for (i, seed) in episode_seeds(3, 60).into_iter().enumerate() {
            let ep = generate_episode(&mixed, &spec, i, seed).unwrap();
            seen.extend(ep.obstacles.iter().map(|o| o.type_name.clone()));
            let text = ep.to_toml(&mixed).unwrap();
            let back = Scenario::from_toml(&text, "episode").unwrap();
            assert_eq!(back.obstacles, ep.obstacles);
            assert_eq!(back.start, ep.start);
            assert_eq!(back.destination, ep.destination);
            assert!(text.contains(&format!("--seed {}", ep.sensor_seed)));
        }
        assert_eq!(seen.len(), 2, "{seen:?}");
    }

    #[test]
    fn generation_is_a_function_of_the_seed() {
        let s = regular();
        let spec = MapSpec::for_scenario(&s);
        let a = generate_episode(&s, &spec, 3, 99).unwrap();
        let b = generate_episode(&s, &spec, 3, 99).unwrap();
        let c = generate_episode(&s, &spec, 3, 100).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn impossible_box_is_an_error() {
        let s = regular();
        let mut spec = MapSpec::for_scenario(&s);
        spec.obstacle_box = [0.0, 1.0, 0.0, 1.0];
        spec.max_tries = 50;
        assert!(matches!(
            generate_episode(&s, &spec, 0, 1),
            Err(MonteCarloError::Placement { .. })
        ));
        spec.obstacle_box = [1.0, 0.0, 0.0, 1.0];
        assert!(spec.validate().is_err());
    }

    fn small_run(threads: usize, episodes: usize) -> MonteCarloResult {
        let s = regular();
        let controllers = [
            ControllerSpec::plain(&s),
            ControllerSpec::braking(&s, 1.0),
            ControllerSpec::gains(&s, 1.0, 0.25, "test"),
        ];
        let settings = MonteCarloSettings {
            episodes,
            seed: 5,
            map: MapSpec::for_scenario(&s),
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run(&s, &controllers, &settings, &|| {}))
            .unwrap()
    }

    #[test]
    fn counts_are_consistent_and_thread_independent() {
        let one = small_run(1, 20);
        let two = small_run(2, 20);
        assert_eq!(one.episodes, two.episodes);
        assert_eq!(one.outcomes, two.outcomes);
        assert_eq!(
            serde_json::to_string(&one.summaries).unwrap(),
            serde_json::to_string(&two.summaries).unwrap()
        );
        for (c, s) in one.summaries.iter().enumerate() {
            assert_eq!(s.episodes, 20);
            assert!(s.infeasible <= 20 && s.collisions <= 20 && s.arrived <= 20);
            let col: Vec<&RunOutcome> = one.outcomes.iter().map(|o| &o[c]).collect();
            assert_eq!(
                s.arrived,
                col.iter().filter(|o| o.arrival_time.is_some()).count()
            );
            // A run ends one way: arrived, stalled or neither, never both.
            assert_eq!(
                s.stalled,
                col.iter().filter(|o| o.stalled_at.is_some()).count()
            );
            assert!(
                col.iter()
                    .all(|o| !(o.stalled_at.is_some() && o.arrival_time.is_some()))
            );
            // An arrival lies within t_f; an infeasible run stopped before any later arrival.
            for o in &col {
                if let Some(t) = o.arrival_time {
                    assert!((0.0..=70.0 + 1e-9).contains(&t));
                    if let Some(ti) = o.infeasible_at {
                        assert!(t <= ti);
                    }
                }
                assert!(o.min_clearance.is_finite());
            }
            if let Some(m) = s.mean_arrival_time {
                assert!(m > 0.0 && m <= 70.0);
            } else {
                assert_eq!(s.arrived, 0);
            }
        }
        let csv = episodes_csv(
            &one,
            &[
                ControllerSpec::plain(&regular()),
                ControllerSpec::braking(&regular(), 1.0),
                ControllerSpec::gains(&regular(), 1.0, 0.25, "test"),
            ],
        );
        assert_eq!(csv.lines().count(), 1 + 20 * 3);
        let picked = sample_episodes(&one, 9);
        assert_eq!(picked.len(), 9);
        assert!(picked.windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn grid_reports_rates_and_picks_the_lowest() {
        let s = regular();
        let grid = gain_grid(&s, &[1.0, 2.0], &[0.25, 0.5], 400, 3).unwrap();
        assert_eq!(grid.len(), 4);
        for g in &grid {
            assert!(g.admissible > 0 && g.infeasible <= g.admissible);
        }
        let best = best_gains(&grid, GainCriterion::Rate).unwrap();
        assert!(grid.iter().all(|g| best.rate() <= g.rate()));
        let best = best_gains(&grid, GainCriterion::FailureShare).unwrap();
        assert!(
            grid.iter()
                .all(|g| best.failure_share() <= g.failure_share())
        );
        assert!(
            grid.iter()
                .all(|g| g.failure_share() >= g.rate() * g.admissible as f64 / 400.0)
        );
        assert!(gain_grid(&s, &[0.0], &[1.0], 10, 3).is_err());
    }

    #[test]
    fn grid_figure_nests_tiles() {
        let svg = grid_svg(
            &vec!["<svg width=\"10\" height=\"20\" viewBox=\"0 0 40 80\">a</svg>".to_owned(); 4],
            3,
        );
        assert!(svg.starts_with("<svg width=\"30\" height=\"40\""));
        assert_eq!(svg.matches("<svg").count(), 5);
        assert!(svg.contains("<svg x=\"10\" y=\"0\" width=\"10\""));
    }
}
