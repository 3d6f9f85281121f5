//! The unicycle robot's row of the registry: [`SystemScenario`] for
//! [`Scenario`] — label, train (with the Fig. 5 scatters), evaluate,
//! `simulate` into a folder (one destination or every case, with
//! `outcomes.csv` and the figures) and the random-map study (`montecarlo`).

use std::path::Path;

use crate::core::learned::Hypersurface;
use crate::core::plant::Plant;
use crate::learn::feedback::{LearnSettings, Progress, train};
use crate::learn::metrics::{Evaluation, evaluate_with};
use crate::learn::problem::{LearningProblem, Region};
use crate::scenario::{
    AppError, Event, Events, FirstQp, LearnedRows, Model, ModelSource, MonteCarloOptions,
    MonteCarloReport, ObstacleInfo, RunRecord, SimOptions, SimulateReport, SystemScenario,
    TrainedModel, first_qps_of, label_values, pretty_json as pretty, sample_values, typed_model,
    write_file,
};
use crate::scenario::{Implied, SystemEntry};
use crate::systems::model_file_features;
use crate::systems::unicycle::dynamics::Unicycle;
use crate::systems::unicycle::features::RobotFeatures;
use crate::systems::unicycle::figures::{
    LabelledRun, controls_svg, runs_map_svg, training_scatter_svg,
};
use crate::systems::unicycle::learning::RobotLearning;
use crate::systems::unicycle::model::{
    RobotModel, constraint_for, load_model as load_robot_model, model_features, robot_model_file,
    settings_for_features, training_setup, uncovered,
};
use crate::systems::unicycle::montecarlo as mc;
use crate::systems::unicycle::obstacle::RobotObstacle;
use crate::systems::unicycle::run::{RobotRun, RunSpec, TypeConstraint, simulate, trajectory_csv};
use crate::systems::unicycle::scenario::{ObstacleType, Scenario, type_disks_at};

/// The registry row of the unicycle robot.
pub static ENTRY: SystemEntry = SystemEntry {
    key: "unicycle",
    implied: Implied::Otherwise,
    parse: |text, name| Ok(Box::new(Scenario::from_toml(text, name)?)),
    owns_model: |model| RobotFeatures::from_names(&model_file_features(model)).is_some(),
    load_model: |path, needed| Ok(Model::new(&ENTRY, load_robot_model(path, needed)?)),
    model_what: "a robot model",
    model_kind: "a robot model",
    model_tag: "robot",
    model_features_hint: || format!("robot: one of {:?}", RobotFeatures::ALL.map(|f| f.names())),
    feature_key: |key| RobotFeatures::from_key(key).map(|f| f.key()),
    features_hint: || {
        Some(format!(
            "for robot scenarios, one of {}",
            RobotFeatures::ALL
                .iter()
                .map(|f| f.key())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    },
    bench: None,
    paper: Some(super::paper::EXPERIMENTS),
};

fn err(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> AppError {
    AppError::Run(e.into())
}

impl Scenario {
    /// `model` as a robot model file.
    fn robot_model<'a>(&self, model: &'a Model) -> Result<&'a RobotModel, AppError> {
        typed_model::<ObstacleType>(model, &SystemScenario::needed(self))
    }

    /// The robot problem with the model's features, and the model's surfaces
    /// matched to the scenario's type.
    fn problem(
        &self,
        model: Option<&RobotModel>,
        horizon: Option<usize>,
    ) -> Result<(RobotLearning, Vec<Hypersurface>), AppError> {
        let mut setting = RobotLearning::from_scenario(self, horizon)?;
        let mut surfaces = Vec::new();
        if let Some(m) = model {
            surfaces = constraint_for(m, self)?.surfaces;
            setting = setting.with_features(model_features(m));
        }
        Ok((setting, surfaces))
    }

    /// The scenario with the run options' destination ([`Scenario::with_destination`]:
    /// the one check of the file, `--destination` and Python's `destination=`)
    /// and detour clearance, checked.
    fn with_options(&self, opts: &SimOptions) -> Result<Scenario, AppError> {
        if opts.all_cases && opts.destination.is_some() {
            return Err(AppError::Input(
                "--destination and --all-destinations exclude each other".into(),
            ));
        }
        let s = match opts.destination {
            Some(d) => self.with_destination(d)?,
            None => self.clone(),
        };
        let mut s = s.with_controller(opts.controller);
        if let Some(w) = opts.detour_clearance {
            s.closed_loop.detour_clearance = Some(w);
            s.validate()?;
        }
        Ok(s)
    }

    /// The learned constraints of `model` for this scenario.
    fn constraints(&self, model: Option<&Model>) -> Result<Vec<TypeConstraint>, AppError> {
        match model {
            Some(m) => Ok(vec![constraint_for(self.robot_model(m)?, self)?]),
            None => Ok(Vec::new()),
        }
    }

    /// Every case of `simulate` (`opts.all_cases`: the scenario's test
    /// cases; else its start to its destination, which [`Self::with_options`]
    /// set from `opts`).
    fn runs(
        &self,
        constraints: &[TypeConstraint],
        opts: &SimOptions,
    ) -> Result<Vec<(String, RobotRun)>, AppError> {
        let cases: Vec<(String, [f64; 4], [f64; 2])> = if opts.all_cases {
            if self.cases.is_empty() {
                return Err(AppError::Input(format!(
                    "scenario `{}` has no [[cases]] for --all-destinations",
                    self.name
                )));
            }
            self.cases
                .iter()
                .map(|c| (c.name.clone(), self.case_start(c), c.destination))
                .collect()
        } else {
            let d = self.destination;
            vec![(format!("({}, {})", d[0], d[1]), self.start, d)]
        };
        cases
            .into_iter()
            .map(|(name, start, destination)| {
                let spec = RunSpec {
                    start,
                    destination,
                    seed: opts.seed,
                    relax_bounds: opts.relax_bounds,
                };
                Ok((name, simulate(self, constraints, &spec)?))
            })
            .collect()
    }
}

/// The record of a robot run.
fn record(run: &RobotRun) -> RunRecord {
    RunRecord::of(
        &Unicycle,
        &run.trajectory,
        run.summary(),
        trajectory_csv(run),
    )
}

/// `outcomes.csv` of `--all-destinations`: one row per case.
fn outcomes_csv(runs: &[(String, RobotRun)]) -> String {
    let mut table = String::from(
        "case,destination_x,destination_y,feasible,infeasible_at,min_clearance,arrived,arrival_time,final_distance,outcome\n",
    );
    for (name, t) in runs {
        table.push_str(&format!(
            "{name},{},{},{},{},{},{},{},{},{}\n",
            t.destination[0],
            t.destination[1],
            t.infeasible_at.is_none(),
            t.infeasible_at.map(|v| v.to_string()).unwrap_or_default(),
            t.min_clearance,
            t.arrival_time.is_some(),
            t.arrival_time.map(|v| v.to_string()).unwrap_or_default(),
            t.final_distance,
            t.outcome().name()
        ));
    }
    table
}

/// Writes the files of `simulate` for `runs` into `out`.
fn write_runs(
    scenario: &Scenario,
    runs: &[(String, RobotRun)],
    opts: &SimOptions,
    learned: bool,
    out: &Path,
) -> Result<(), AppError> {
    crate::io::create_dir(out)?;
    if opts.all_cases {
        for (name, t) in runs {
            write_file(
                out,
                &format!("trajectory_{name}.csv"),
                trajectory_csv(t).as_bytes(),
            )?;
        }
        write_file(out, "outcomes.csv", outcomes_csv(runs).as_bytes())?;
        let facts: Vec<serde_json::Value> = runs
            .iter()
            .map(|(name, t)| serde_json::json!({ "case": name, "summary": t.run_summary() }))
            .collect();
        let json = pretty(&serde_json::json!({ "cases": facts }))?;
        write_file(out, "summary.json", json.as_bytes())?;
    } else if let Some((_, run)) = runs.first() {
        write_file(out, "trajectory.csv", trajectory_csv(run).as_bytes())?;
        write_file(out, "summary.json", pretty(&run.run_summary())?.as_bytes())?;
    }
    let controller = if learned {
        "with learned feasibility constraint"
    } else {
        "plain CBF-CLF-QP"
    };
    let title = format!("{}: {controller}, seed {}", scenario.name, opts.seed);
    let labelled: Vec<LabelledRun<'_>> = runs
        .iter()
        .map(|(label, t)| LabelledRun {
            label: label.clone(),
            trajectory: t,
        })
        .collect();
    let svg = runs_map_svg(scenario, &title, &labelled).map_err(err)?;
    write_file(out, "trajectory.svg", svg.as_bytes())?;
    let svg = controls_svg(scenario, &title, &labelled, opts.relax_bounds).map_err(err)?;
    write_file(out, "controls.svg", svg.as_bytes())?;
    Ok(())
}

impl SystemScenario for Scenario {
    crate::scenario_basics!(ENTRY);
    fn warnings(&self) -> Vec<String> {
        Scenario::warnings(self)
    }
    fn sample_names(&self) -> Result<Vec<String>, AppError> {
        Ok(RobotLearning::from_scenario(self, None)?.sample_names())
    }
    fn horizon(&self) -> Result<usize, AppError> {
        Ok(RobotLearning::from_scenario(self, None)?.horizon)
    }
    fn needed(&self) -> String {
        format!(
            "scenario `{}` needs a robot model for type `{}`",
            self.name,
            self.training.as_ref().map_or("?", |t| t.type_name.as_str())
        )
    }
    fn label(
        &self,
        values: &[f64],
        horizon: Option<usize>,
        model: Option<&Model>,
    ) -> Result<Vec<i8>, AppError> {
        crate::scenario::check_horizon(horizon)?;
        let model = model.map(|m| self.robot_model(m)).transpose()?;
        let (p, h) = self.problem(model, horizon)?;
        label_values(&p, values, &h, None)
    }
    fn viability(&self, values: &[f64], horizon: Option<usize>) -> Result<Vec<i8>, AppError> {
        crate::scenario::check_horizon(horizon)?;
        let (p, _) = self.problem(None, horizon)?;
        let search = training_setup(self)?.1.viability;
        crate::scenario::viability_values(&p, values, None, &search)
    }
    fn learn_settings(&self) -> Result<LearnSettings, AppError> {
        // What `train` uses with the scenario's own features.
        let (setting, default) = training_setup(self)?;
        Ok(settings_for_features(self, setting.features, default))
    }
    fn train(
        &self,
        features: Option<&str>,
        seed: u64,
        settings: Option<LearnSettings>,
        progress: Progress<'_>,
    ) -> Result<TrainedModel, AppError> {
        let (mut setting, default) = training_setup(self)?;
        if let Some(key) = features {
            let f = RobotFeatures::from_key(key).ok_or_else(|| {
                AppError::Input(format!(
                    "unknown features `{key}` for `{}`: expected `paper` (or `relative`), {}",
                    self.name,
                    RobotFeatures::ALL[1..]
                        .iter()
                        .map(|f| format!("`{}`", f.key()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?;
            if f == RobotFeatures::Polar && setting.disks().len() != 1 {
                return Err(AppError::Input(format!(
                    "features `polar` need a single-disk type (rotation-invariant); `{}` has {} disks",
                    self.name,
                    setting.disks().len()
                )));
            }
            setting = setting.with_features(f);
        }
        let learn =
            settings.unwrap_or_else(|| settings_for_features(self, setting.features, default));
        let trained = train(&setting, &learn, seed, progress)?;
        Ok(TrainedModel {
            features: setting.features.key().to_owned(),
            model: Model::new(
                &ENTRY,
                robot_model_file(self, &setting, &learn, &trained, seed),
            ),
            samples: Some(trained.samples),
        })
    }
    fn has_training_figures(&self) -> bool {
        true
    }
    fn write_training_figures(&self, trained: &TrainedModel, dir: &Path) -> Result<(), AppError> {
        let Some(samples) = &trained.samples else {
            return Ok(());
        };
        crate::io::create_dir(dir)?;
        let setting = RobotLearning::from_scenario(self, None)?;
        for (k, samples) in samples.iter().enumerate() {
            let svg = training_scatter_svg(
                &format!("{}: training samples, iteration {}", self.name, k + 1),
                setting.reference,
                setting.disks(),
                self.sensor.margin,
                samples,
            )
            .map_err(err)?;
            write_file(dir, &format!("training_iter{}.svg", k + 1), svg.as_bytes())?;
        }
        Ok(())
    }
    fn evaluate(&self, model: &Model, samples: usize, seed: u64) -> Result<Evaluation, AppError> {
        crate::scenario::check_samples(samples)?;
        let settings = model.settings();
        let (p, h) = self.problem(Some(self.robot_model(model)?), None)?;
        Ok(evaluate_with(&p, &h, samples, samples, settings, seed)?)
    }
    fn takes_run_options(&self) -> bool {
        true
    }
    fn simulate(&self, model: Option<&Model>, opts: &SimOptions) -> Result<RunRecord, AppError> {
        let s = self.with_options(opts)?;
        let constraints = s.constraints(model)?;
        let single = SimOptions {
            all_cases: false,
            ..opts.clone()
        };
        let runs = s.runs(&constraints, &single)?;
        let (_, run) = runs
            .first()
            .ok_or_else(|| AppError::Input("no run".into()))?;
        Ok(record(run))
    }
    fn simulate_to(
        &self,
        model: Option<&Model>,
        opts: &SimOptions,
        out: Option<&Path>,
    ) -> Result<SimulateReport, AppError> {
        if let Some(out) = out {
            crate::io::check_output_dir(out)?;
        }
        let s = self.with_options(opts)?;
        let constraints = s.constraints(model)?;
        let warnings = if constraints.is_empty() {
            Vec::new()
        } else {
            uncovered(&s, &constraints)
        };
        let runs = s.runs(&constraints, opts)?;
        if let Some(out) = out {
            write_runs(&s, &runs, opts, !constraints.is_empty(), out)?;
        }
        let mut lines: Vec<String> = Vec::new();
        if opts.all_cases {
            lines.extend(
                runs.iter()
                    .map(|(name, t)| format!("{name}: {}", t.summary())),
            );
            let ok = runs.iter().filter(|(_, t)| t.succeeded()).count();
            lines.push(format!(
                "{ok}/{} cases feasible, clear and arrived",
                runs.len()
            ));
        } else {
            lines.extend(runs.iter().map(|(_, t)| t.summary()));
        }
        Ok(SimulateReport {
            warnings,
            lines,
            runs: runs.iter().map(|(n, t)| (n.clone(), record(t))).collect(),
        })
    }
    fn montecarlo(
        &self,
        opts: &MonteCarloOptions,
        events: Events<'_>,
    ) -> Result<MonteCarloReport, AppError> {
        montecarlo(self, opts, events)
    }
    fn sample(&self, n: usize, region: Region, seed: u64) -> Result<Vec<f64>, AppError> {
        Ok(sample_values(&self.problem(None, None)?.0, n, region, seed))
    }
    fn first_qps(
        &self,
        values: &[f64],
        keep: Option<&mut Vec<FirstQp>>,
    ) -> Result<usize, AppError> {
        first_qps_of(&self.problem(None, None)?.0, values, keep)
    }
    fn model_features(&self, model: &Model, values: &[f64]) -> Result<Vec<f64>, AppError> {
        let (p, _) = self.problem(Some(self.robot_model(model)?), None)?;
        Ok(crate::scenario::features_of(&p, values))
    }
    fn learned_rows(&self, model: &Model, values: &[f64]) -> Result<LearnedRows, AppError> {
        let m = self.robot_model(model)?;
        let c = constraint_for(m, self)?;
        let problem = RobotLearning::from_scenario(self, None)?.with_features(model_features(m));
        let reference = m.reference.unwrap_or(problem.reference);
        let obstacle = RobotObstacle::new(
            reference,
            type_disks_at(&self.types[c.type_index], reference),
            c.type_index,
        );
        let plant = problem.robot_plant();
        let surfaces = m.hypersurfaces();
        let (mut a, mut cs) = (Vec::new(), Vec::new());
        for z in values.chunks_exact(4) {
            let x = [reference[0] + z[0], reference[1] + z[1], z[2], z[3]];
            for h in &surfaces {
                let (row, _) = plant
                    .learned_row(&problem.features, h, &x, 0.0, &obstacle)
                    .map_err(|e| AppError::Control(e.into()))?;
                a.extend_from_slice(&row.a);
                cs.push(row.c);
            }
        }
        Ok((a, cs, 2))
    }
    fn obstacles(&self) -> Vec<ObstacleInfo> {
        self.obstacles
            .iter()
            .enumerate()
            .map(|(i, o)| ObstacleInfo {
                label: o.label.clone(),
                type_name: o.type_name.clone(),
                disks: self
                    .obstacle_disks(i)
                    .iter()
                    .map(|k| (k.center[0], k.center[1], k.radius))
                    .collect(),
            })
            .collect()
    }
    fn start(&self) -> Option<Vec<f64>> {
        Some(self.start.to_vec())
    }
    fn destination(&self) -> Option<[f64; 2]> {
        Some(self.destination)
    }
    fn training_reference(&self) -> Option<([f64; 2], [f64; 2])> {
        RobotLearning::from_scenario(self, None)
            .ok()
            .map(|p| (p.reference, p.destination))
    }
}

/// The scenario keys that shape the closed loop besides the map itself.
fn closed_loop_keys(a: &Scenario, b: &Scenario) -> Vec<&'static str> {
    let mut keys = Vec::new();
    let checks = [
        ("dt", a.dt == b.dt),
        ("t_f", a.t_f == b.t_f),
        ("arrival_radius", a.arrival_radius == b.arrival_radius),
        ("limits", a.limits == b.limits),
        ("gains", a.gains == b.gains),
        ("sensor", a.sensor == b.sensor),
        ("closed_loop", a.closed_loop == b.closed_loop),
    ];
    for (key, same) in checks {
        if !same {
            keys.push(key);
        }
    }
    keys
}

/// The controllers of the study from learned models: one per group (each
/// non-empty: [`MonteCarloOptions::validate`] ran first).
fn file_controllers(
    base: &Scenario,
    scenario: &Scenario,
    groups: &[Vec<ModelSource>],
    events: Events<'_>,
) -> Result<Vec<mc::ControllerSpec>, AppError> {
    let mut controllers = Vec::new();
    for group in groups {
        let mut constraints: Vec<TypeConstraint> = Vec::new();
        let (mut keys, mut stems) = (Vec::new(), Vec::new());
        for source in group {
            let loaded = source.model(base)?;
            let model = base.robot_model(&loaded)?;
            keys.push(model_features(model).key().to_owned());
            stems.push(source.name());
            let c = constraint_for(model, scenario)?;
            if constraints.iter().any(|d| d.type_index == c.type_index) {
                let given: Vec<String> = group.iter().map(ToString::to_string).collect();
                return Err(AppError::Input(format!(
                    "--constraint {}: two models for one obstacle type",
                    given.join(",")
                )));
            }
            constraints.push(c);
        }
        let controller = mc::ControllerSpec::learned(
            scenario,
            &format!("learned {} ({})", keys.join("+"), stems.join("+")),
            constraints,
        );
        for (k, t) in scenario.types.iter().enumerate() {
            if !controller.constraints.iter().any(|c| c.type_index == k) {
                events(Event::Warning(&format!(
                    "{}: no model for type `{}`: its obstacles get no learned row",
                    controller.name, t.name
                )));
            }
        }
        controllers.push(controller);
    }
    Ok(controllers)
}

/// `feasible montecarlo` on a robot scenario: every controller (plain,
/// learned, braking-distance CBF, tuned gains) built from the scenario's
/// closed loop as `simulate` builds it, on `opts.episodes` random maps.
pub fn montecarlo(
    base: &Scenario,
    opts: &MonteCarloOptions,
    events: Events<'_>,
) -> Result<MonteCarloReport, AppError> {
    opts.validate()?;
    let base = &base.with_controller(opts.controller);
    let mut sources = vec![base.clone()];
    let mixed;
    let scenario: &Scenario = match &opts.mix {
        Some(name) => {
            let loaded = crate::systems::load(name)?;
            for w in loaded.warnings() {
                events(Event::Warning(&w));
            }
            let Some(other) = loaded.as_any().downcast_ref::<Scenario>() else {
                return Err(AppError::Input(format!(
                    "--mix needs a robot scenario, not `{name}`"
                )));
            };
            for key in closed_loop_keys(base, other) {
                events(Event::Warning(&format!(
                    "--mix {name}: its `{key}` differs from `{}`'s and does not apply: the random maps run `{}`'s closed loop",
                    base.name, base.name
                )));
            }
            mixed = mc::mix_types(base, other);
            sources.push(other.clone());
            &mixed
        }
        None => base,
    };
    let mut controllers = vec![mc::ControllerSpec::plain(scenario)];
    if opts.constraints.is_empty() {
        let mut constraints = Vec::new();
        for source in &sources {
            let what = format!("train {}", source.name);
            let c = mc::train_constraint(source, scenario, 1, &|p, d, t| {
                events(Event::Stage {
                    what: &what,
                    phase: p,
                    done: d,
                    total: t,
                })
            })
            .map_err(AppError::Run)?;
            events(Event::Finished(&what));
            constraints.push(c);
        }
        let names: Vec<String> = constraints
            .iter()
            .map(|c| c.features.key().to_owned())
            .collect();
        controllers.push(mc::ControllerSpec::learned(
            scenario,
            &format!("learned {} (trained in-process, seed 1)", names.join("+")),
            constraints,
        ));
    } else {
        controllers.extend(file_controllers(base, scenario, &opts.constraints, events)?);
    }
    controllers.push(mc::ControllerSpec::braking(scenario, opts.braking_gain));
    let grid = mc::gain_grid(
        scenario,
        mc::DEFAULT_P1,
        mc::DEFAULT_P2,
        opts.grid_samples,
        opts.seed,
    )
    .map_err(err)?;
    if !opts.quiet {
        events(Event::Message(&format!(
            "gain grid (training band, horizon 1, {} samples):",
            opts.grid_samples
        )));
        for g in &grid {
            events(Event::Message(&format!(
                "  p1={:<4} p2={:<4} admissible {:>6}  infeasible {:>5}  rate {:.4}  inadmissible-or-infeasible {:.4}",
                g.p1,
                g.p2,
                g.admissible,
                g.infeasible,
                g.rate(),
                g.failure_share()
            )));
        }
    }
    for (criterion, why) in [
        (mc::GainCriterion::Rate, "by-rate"),
        (mc::GainCriterion::FailureShare, "by-failure-share"),
    ] {
        if let Some(best) = mc::best_gains(&grid, criterion) {
            controllers.push(mc::ControllerSpec::gains(scenario, best.p1, best.p2, why));
        }
    }
    let settings = mc::MonteCarloSettings {
        episodes: opts.episodes,
        seed: opts.seed,
        map: mc::MapSpec::for_scenario(scenario),
    };
    let done = std::sync::atomic::AtomicUsize::new(0);
    let result = mc::run(scenario, &controllers, &settings, &|| {
        let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        events(Event::Count {
            what: "episodes",
            done: k,
            total: opts.episodes,
        });
    })
    .map_err(err)?;
    events(Event::Finished("episodes"));
    let mut written = Vec::new();
    if let Some(dir) = &opts.out {
        crate::io::create_dir(dir)?;
        let csv = mc::episodes_csv(&result, &controllers);
        write_file(dir, "episodes.csv", csv.as_bytes())?;
        for &k in &opts.export_episodes {
            let ep = result.episodes.get(k).ok_or_else(|| {
                AppError::Input(format!(
                    "--export-episode {k}: the run has episodes 0..{}",
                    result.episodes.len()
                ))
            })?;
            let name = format!("episode_{k}.toml");
            write_file(dir, &name, ep.to_toml(scenario).map_err(err)?.as_bytes())?;
        }
        let picked = mc::sample_episodes(&result, 9);
        let svg = mc::montecarlo_svg(scenario, &controllers, &result, &picked).map_err(err)?;
        write_file(dir, "montecarlo.svg", svg.as_bytes())?;
        written.push(dir.join("montecarlo.svg"));
        written.push(dir.join("episodes.csv"));
    }
    let mix = opts
        .mix
        .as_ref()
        .map(|m| format!(" (types mixed with {m}'s)"))
        .unwrap_or_default();
    let mut text = format!(
        "{}{mix}: {} episodes, seed {}\n",
        scenario.name, opts.episodes, opts.seed
    );
    text.push_str(&mc::format_summaries(&result.summaries));
    if !written.is_empty() {
        let shown: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
        text.push_str(&format!("written: {}\n", shown.join(", ")));
    }
    let controllers =
        serde_json::to_value(&result.summaries).map_err(|e| AppError::Input(e.to_string()))?;
    Ok(MonteCarloReport {
        controllers,
        text,
        written,
    })
}
