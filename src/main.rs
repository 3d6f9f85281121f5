//! The `feasible` command line: parses and checks arguments, calls the library, prints.

use std::io::{IsTerminal, Read};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use feasible::api::{AnyModel, AnyScenario, acc_run};
use feasible::io::{
    BROKEN_PIPE_EXIT, IoError, check_output, check_output_dir, create_dir, parse_numeric_csv,
    write_atomic,
};
use feasible::learn::{format_evaluation, format_table};
use feasible::systems::car::run_overtaking;
use feasible::systems::unicycle::figures::{
    LabelledRun, controls_svg, runs_map_svg, training_scatter_svg,
};
use feasible::systems::unicycle::model::constraint_for;
use feasible::systems::unicycle::{RobotLearning, RunSpec, Scenario, simulate, trajectory_csv};

/// Learning feasibility constraints for control barrier functions (Xiao, Cassandras, Belta, ECC 2023).
///
/// Built-in scenarios: robot-regular, robot-irregular (the paper's robot), overtaking
/// (the paper's driving study), acc (adaptive cruise control). Any of them can be
/// replaced by the path of a TOML file of the same form. The method and every
/// default: docs/method.md.
#[derive(Parser)]
#[command(name = "feasible", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the closed loop on a scenario until t_f or the first infeasible QP.
    Simulate(SimulateArgs),
    /// Label states (CSV, one state per row, the scenario's sample columns) as 1, -1 or 0.
    Label(LabelArgs),
    /// Learn a feasibility constraint by feedback training (paper Tables I/II) and write the model.
    Train(TrainArgs),
    /// Measure a learned constraint: in-band rate, generalization, coverage (docs/method.md, section 9).
    Evaluate(EvaluateArgs),
    /// Benchmarks: QP solve vs Clarabel, label throughput, SVM fit, training, memory.
    Bench(BenchArgs),
    /// Reproduce every experiment of the paper into DIR/report.html (the main job).
    Reproduce(ReproduceArgs),
    /// Compare controllers (plain, learned, braking-distance CBF, tuned gains) on random maps.
    Montecarlo(MontecarloArgs),
}

#[derive(clap::Args)]
struct MontecarloArgs {
    /// Robot scenario: robot-regular, robot-irregular, or a TOML file.
    scenario: String,
    /// Learned constraint (model file from `train`); repeat to compare several; join
    /// files with commas (`a.json,b.json`) for one controller with a model per type.
    /// Without it, each type's default constraint is trained in-process (as `train
    /// SCENARIO`).
    #[arg(long)]
    constraint: Vec<String>,
    /// With --out: also write episode K as a scenario file `episode_K.toml` (repeatable),
    /// to replay it with `simulate`.
    #[arg(long = "export-episode")]
    export_episode: Vec<usize>,
    /// Also place the obstacle types of this robot scenario (e.g. `robot-regular`'s
    /// disk beside `robot-irregular`'s pair): maps then mix the types.
    #[arg(long)]
    mix: Option<String>,
    /// Number of random episodes.
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Master seed (maps, starts, destinations, sensor seeds).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print one JSON object `{"controllers": [...]}` instead of the table.
    #[arg(long)]
    json: bool,
    /// Write montecarlo.svg and episodes.csv into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Gain k of the braking-distance CBF baseline.
    #[arg(long, default_value_t = 1.0)]
    braking_gain: f64,
    /// Samples per point of the (p1, p2) grid that tunes the gains baseline.
    #[arg(long, default_value_t = 10_000)]
    grid_samples: usize,
}

#[derive(clap::Args)]
struct ReproduceArgs {
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Sample counts divided by 10 (what the test suite runs).
    #[arg(long)]
    quick: bool,
    /// Training seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Sensor seeds of the closed-loop runs, comma-separated.
    #[arg(long, default_value = "0,1,2", value_delimiter = ',')]
    sensor_seeds: Vec<u64>,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Smaller counts (seconds instead of a minute).
    #[arg(long)]
    quick: bool,
    /// Skip the end-to-end robot-irregular training.
    #[arg(long)]
    skip_irregular: bool,
}

#[derive(clap::Args)]
struct TrainArgs {
    /// Scenario: robot-regular, robot-irregular, overtaking, acc, or a TOML file.
    scenario: String,
    /// Model file to write (JSON).
    #[arg(long, default_value = "model.json")]
    out: PathBuf,
    /// Seed of the sampling streams.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    threads: Option<usize>,
    /// Also write the training scatter of every iteration (paper Fig. 5) into this folder (robot scenarios).
    #[arg(long)]
    figures: Option<PathBuf>,
    /// Features of the hypersurface (docs/method.md, section 8.1). `paper` (alias
    /// `relative`) is the paper's: dx, dy, theta, v for the robot, the relative position,
    /// velocity and heading for overtaking. Robot: `polar` (10/d, cos phi, sin phi, v;
    /// single-disk types), `oriented` (polar plus where the robot is around the type),
    /// `bearing` (dx, dy, phi, v), `nearest` (about the type's nearest point). Overtaking:
    /// `polar`, `closing`. Default: the scenario's `[training] features`, else the map that
    /// measured best for the type: polar for a single disk, oriented for several, polar
    /// for overtaking.
    #[arg(long, value_parser = parse_features)]
    features: Option<String>,
}

#[derive(clap::Args)]
struct EvaluateArgs {
    /// Scenario: robot-regular, robot-irregular, overtaking, acc, or a TOML file.
    scenario: String,
    /// Model file written by `train`.
    #[arg(long)]
    constraint: String,
    /// In-band test states (robot: admissible ones, drawn in batches of this size
    /// until reached, at most 20 batches) and generalization-band samples.
    #[arg(long, default_value_t = 25_000)]
    samples: usize,
    /// Seed.
    #[arg(long, default_value_t = 2)]
    seed: u64,
}

#[derive(clap::Args)]
struct SimulateArgs {
    /// Scenario: robot-regular, robot-irregular, overtaking, acc, or a TOML file.
    scenario: String,
    /// Destination `X,Y` (robot; default: the scenario's).
    #[arg(long, value_parser = parse_point)]
    destination: Option<[f64; 2]>,
    /// Sensor seed (robot).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Drop the control box (robot; paper Fig. 4b).
    #[arg(long)]
    relax_bounds: bool,
    /// Activation clearance (m) of the detour tie-break of the heading CLF
    /// (robot, closed loop only; 0 turns it off). Default: the scenario's
    /// `[closed_loop] detour_clearance` (off when absent).
    #[arg(long)]
    detour_clearance: Option<f64>,
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Learned constraint (model file from `train`).
    #[arg(long)]
    constraint: Option<String>,
    /// Run every test case of the scenario (destinations a-h, irregular cases) into one figure (robot).
    #[arg(long)]
    all_destinations: bool,
}

#[derive(clap::Args)]
struct LabelArgs {
    /// Scenario: robot-regular, robot-irregular, overtaking, acc, or a TOML file.
    scenario: String,
    /// Label horizon N (1 = the QP at the state itself).
    #[arg(long)]
    horizon: usize,
    /// Input CSV (default: standard input).
    #[arg(long)]
    input: Option<PathBuf>,
    /// Learned constraint in the QP and in admissibility.
    #[arg(long)]
    constraint: Option<String>,
}

/// `println!` to the checked standard output ([`feasible::io::print`]): a
/// closed pipe or a full disk is an error, never a panic.
macro_rules! outln {
    ($($arg:tt)*) => {
        feasible::io::print(&format!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` to the checked standard output (see [`outln`]).
macro_rules! out {
    ($($arg:tt)*) => {
        feasible::io::print(&format!($($arg)*))
    };
}

fn parse_features(s: &str) -> Result<String, String> {
    use feasible::systems::car::CarFeatures;
    use feasible::systems::unicycle::RobotFeatures;
    if let Some(f) = RobotFeatures::from_key(s) {
        return Ok(f.key().to_owned());
    }
    if let Some(f) = CarFeatures::from_key(s) {
        return Ok(f.key().to_owned());
    }
    let robot: Vec<&str> = RobotFeatures::ALL.iter().map(|f| f.key()).collect();
    let car: Vec<&str> = CarFeatures::ALL.iter().map(|f| f.key()).collect();
    Err(format!(
        "unknown features `{s}`: expected `paper` or, for robot scenarios, one of {}; for overtaking, one of {}",
        robot.join(", "),
        car.join(", ")
    ))
}

fn parse_point(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 2 {
        return Err(format!(
            "expected X,Y (two numbers separated by a comma), got `{s}`"
        ));
    }
    let mut p = [0.0; 2];
    for (i, part) in parts.iter().enumerate() {
        let v: f64 = part
            .trim()
            .parse()
            .map_err(|_| format!("`{part}` is not a number"))?;
        if !v.is_finite() {
            return Err(format!("`{part}` is not finite"));
        }
        p[i] = v;
    }
    Ok(p)
}

fn write_file(dir: &Path, name: &str, contents: &[u8]) -> Result<()> {
    write_atomic(&dir.join(name), contents)?;
    Ok(())
}

/// Progress of long work: a bar on a terminal, else one line per stage on
/// stderr with the elapsed time (so logs of piped runs show where time goes).
struct Reporter {
    bar: Option<ProgressBar>,
    t0: Instant,
    last: Mutex<String>,
    quiet: bool,
}

impl Reporter {
    fn new(what: &str, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::new(0);
            bar.set_style(
                ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_prefix(what.to_owned());
            bar.enable_steady_tick(std::time::Duration::from_millis(200));
            bar
        });
        Self {
            bar,
            t0: Instant::now(),
            last: Mutex::new(String::new()),
            quiet,
        }
    }

    /// Stage `phase`, `done` of `total` steps (`total` 0: unknown).
    fn tick(&self, phase: &str, done: usize, total: usize) {
        if let Some(bar) = &self.bar {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(phase.to_owned());
            return;
        }
        if self.quiet {
            return;
        }
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        if *last != phase {
            let of = if total > 0 {
                format!(" [{}/{total}]", done + 1)
            } else {
                String::new()
            };
            eprintln!("[{:7.1} s]{of} {phase}", self.t0.elapsed().as_secs_f64());
            *last = phase.to_owned();
        }
    }

    /// `done` of `total` items finished (episodes, runs): a line every tenth.
    fn count(&self, what: &str, done: usize, total: usize) {
        if let Some(bar) = &self.bar {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(what.to_owned());
            return;
        }
        let step = (total / 10).max(1);
        if !self.quiet && (done.is_multiple_of(step) || done == total) {
            eprintln!(
                "[{:7.1} s] {done}/{total} {what}",
                self.t0.elapsed().as_secs_f64()
            );
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }

    fn elapsed(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }
}

fn load_model(scenario: &AnyScenario, path: &Option<String>) -> Result<Option<AnyModel>> {
    Ok(match path {
        Some(p) => Some(scenario.load_model(p)?),
        None => None,
    })
}

/// Loads a scenario and prints its warnings on stderr.
fn load_scenario(name: &str) -> Result<AnyScenario> {
    let scenario = AnyScenario::load(name)?;
    for w in scenario.warnings() {
        eprintln!("warning: {w}");
    }
    Ok(scenario)
}

fn run_simulate(args: SimulateArgs) -> Result<()> {
    check_output_dir(&args.out)?;
    let scenario = load_scenario(&args.scenario)?;
    let model = load_model(&scenario, &args.constraint)?;
    if let AnyScenario::Robot(robot) = &scenario {
        return run_simulate_robot(&args, robot, model.as_ref());
    }
    if args.all_destinations
        || args.destination.is_some()
        || args.relax_bounds
        || args.detour_clearance.is_some()
    {
        bail!(
            "--destination, --all-destinations, --relax-bounds and --detour-clearance apply to robot scenarios, not to `{}`",
            scenario.name()
        );
    }
    match &scenario {
        AnyScenario::Car(car) => {
            let surfaces = model.as_ref().map(AnyModel::hypersurfaces);
            let car = feasible::api::car_with_model(car, model.as_ref());
            let report = run_overtaking(&car, surfaces.as_deref(), &args.out)?;
            write_file(
                &args.out,
                "summary.json",
                serde_json::to_string_pretty(&report)?.as_bytes(),
            )?;
            outln!("{}", report.summary())?;
        }
        AnyScenario::Acc(acc) => {
            let (traj, summary) = acc_run(acc, model.as_ref())?;
            create_dir(&args.out)?;
            let plant = acc.plant();
            let csv = feasible::core::simulate::trajectory_csv(&plant.system, &traj, &[], &|_| {
                Vec::new()
            });
            write_file(&args.out, "trajectory.csv", csv.as_bytes())?;
            let svg = feasible::systems::acc::figures::acc_run_svg(acc, &traj, model.is_some())?;
            write_file(&args.out, "trajectory.svg", svg.as_bytes())?;
            write_file(
                &args.out,
                "summary.json",
                serde_json::to_string_pretty(&traj.run_summary())?.as_bytes(),
            )?;
            outln!("{summary}")?;
        }
        AnyScenario::Robot(_) => {}
    }
    Ok(())
}

fn run_simulate_robot(
    args: &SimulateArgs,
    robot: &Scenario,
    model: Option<&AnyModel>,
) -> Result<()> {
    let mut scenario = robot.clone();
    if let Some(d) = args.destination {
        scenario = scenario.with_destination(d)?;
    }
    if let Some(w) = args.detour_clearance {
        scenario.closed_loop.detour_clearance = (w != 0.0).then_some(w);
        scenario.validate()?;
    }
    let constraints = match model {
        Some(AnyModel::Robot(m)) => vec![constraint_for(m, &scenario)?],
        Some(m) => bail!("{} is {}, not a robot model", scenario.name, m.kind()),
        None => Vec::new(),
    };
    if !constraints.is_empty() {
        for w in feasible::systems::unicycle::model::uncovered(&scenario, &constraints) {
            eprintln!("warning: {w}");
        }
    }
    let controller_name = if constraints.is_empty() {
        "plain CBF-CLF-QP"
    } else {
        "with learned feasibility constraint"
    };
    if args.all_destinations && args.destination.is_some() {
        bail!("--destination and --all-destinations exclude each other");
    }
    let cases: Vec<(String, [f64; 4], [f64; 2])> = if args.all_destinations {
        if scenario.cases.is_empty() {
            bail!(
                "scenario `{}` has no [[cases]] for --all-destinations",
                scenario.name
            );
        }
        scenario
            .cases
            .iter()
            .map(|c| (c.name.clone(), scenario.case_start(c), c.destination))
            .collect()
    } else {
        let d = scenario.destination;
        vec![(format!("({}, {})", d[0], d[1]), scenario.start, d)]
    };
    let mut trajectories = Vec::new();
    for (name, start, destination) in &cases {
        let spec = RunSpec {
            start: *start,
            destination: *destination,
            seed: args.seed,
            relax_bounds: args.relax_bounds,
        };
        trajectories.push((name.clone(), simulate(&scenario, &constraints, &spec)?));
    }
    create_dir(&args.out)?;
    let runs: Vec<LabelledRun<'_>> = trajectories
        .iter()
        .map(|(label, t)| LabelledRun {
            label: label.clone(),
            trajectory: t,
        })
        .collect();
    let title = format!("{}: {controller_name}, seed {}", scenario.name, args.seed);
    // Printed once every file is written.
    let mut lines = String::new();
    if args.all_destinations {
        let mut table = String::from(
            "case,destination_x,destination_y,feasible,infeasible_at,min_clearance,arrived,arrival_time,final_distance,outcome\n",
        );
        for (name, t) in &trajectories {
            let csv_name = format!("trajectory_{name}.csv");
            write_file(&args.out, &csv_name, trajectory_csv(t).as_bytes())?;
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
            lines.push_str(&format!("{name}: {}\n", t.summary()));
        }
        write_file(&args.out, "outcomes.csv", table.as_bytes())?;
        let facts: Vec<serde_json::Value> = trajectories
            .iter()
            .map(|(name, t)| serde_json::json!({ "case": name, "summary": t.run_summary() }))
            .collect();
        write_file(
            &args.out,
            "summary.json",
            serde_json::to_string_pretty(&serde_json::json!({ "cases": facts }))?.as_bytes(),
        )?;
        let ok = trajectories.iter().filter(|(_, t)| t.succeeded()).count();
        lines.push_str(&format!(
            "{ok}/{} cases feasible, clear and arrived\n",
            trajectories.len()
        ));
    } else {
        let run = &trajectories[0].1;
        write_file(&args.out, "trajectory.csv", trajectory_csv(run).as_bytes())?;
        write_file(
            &args.out,
            "summary.json",
            serde_json::to_string_pretty(&run.run_summary())?.as_bytes(),
        )?;
        lines.push_str(&format!("{}\n", run.summary()));
    }
    write_file(
        &args.out,
        "trajectory.svg",
        runs_map_svg(&scenario, &title, &runs)?.as_bytes(),
    )?;
    write_file(
        &args.out,
        "controls.svg",
        controls_svg(&scenario, &title, &runs, args.relax_bounds)?.as_bytes(),
    )?;
    out!("{lines}")?;
    Ok(())
}

fn run_label(args: LabelArgs) -> Result<()> {
    if args.horizon == 0 || args.horizon > 1_000_000 {
        bail!("--horizon must be in 1..=1000000, got {}", args.horizon);
    }
    let scenario = load_scenario(&args.scenario)?;
    let model = load_model(&scenario, &args.constraint)?;
    let (text, name) = match &args.input {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.display().to_string(),
        ),
        None => {
            let mut s = String::new();
            std::io::stdin()
                .read_to_string(&mut s)
                .context("reading standard input")?;
            (s, "<stdin>".to_owned())
        }
    };
    let names = scenario.sample_names()?;
    let header: Vec<&str> = names.iter().map(String::as_str).collect();
    let rows = parse_numeric_csv(&text, &header, &name)?;
    let values: Vec<f64> = rows.into_iter().flatten().collect();
    let labels = scenario.label(&values, Some(args.horizon), model.as_ref())?;
    let mut out = String::from("label\n");
    for l in labels {
        out.push_str(&format!("{l}\n"));
    }
    out!("{out}")?;
    Ok(())
}

fn run_train(args: TrainArgs) -> Result<()> {
    check_output(&args.out)?;
    if let Some(dir) = &args.figures {
        check_output_dir(dir)?;
    }
    let pool = thread_pool(args.threads)?;
    let scenario = load_scenario(&args.scenario)?;
    if args.figures.is_some() && !matches!(scenario, AnyScenario::Robot(_)) {
        bail!(
            "--figures applies to robot scenarios, not to `{}`",
            scenario.name()
        );
    }
    let reporter = Reporter::new("train", false);
    let trained = pool.install(|| {
        scenario.train(args.features.as_deref(), args.seed, None, &|p, d, t| {
            reporter.tick(p, d, t)
        })
    })?;
    reporter.finish();
    let model = &trained.model;
    let seconds = reporter.elapsed();
    model.save(&args.out)?;
    if let (Some(dir), AnyScenario::Robot(robot), Some(samples)) =
        (&args.figures, &scenario, &trained.robot_samples)
    {
        create_dir(dir)?;
        let setting = RobotLearning::from_scenario(robot, None)?;
        for (k, samples) in samples.iter().enumerate() {
            let svg = training_scatter_svg(
                &format!("{}: training samples, iteration {}", robot.name, k + 1),
                setting.reference,
                setting.disks(),
                robot.sensor.margin,
                samples,
            )?;
            write_file(dir, &format!("training_iter{}.svg", k + 1), svg.as_bytes())?;
        }
    }
    out!("{}", format_table(model.table(), model.evaluation()))?;
    outln!(
        "features: {}; surfaces in the QP: {} (combine = {:?}); {seconds:.1} s",
        trained.features,
        model.hypersurfaces().len(),
        model.settings().combine,
    )?;
    outln!("model written to {}", args.out.display())?;
    Ok(())
}

fn run_evaluate(args: EvaluateArgs) -> Result<()> {
    if args.samples == 0 || args.samples > 10_000_000 {
        bail!("--samples must be in 1..=10000000, got {}", args.samples);
    }
    let scenario = load_scenario(&args.scenario)?;
    let model = scenario.load_model(&args.constraint)?;
    let e = scenario.evaluate(&model, args.samples, args.seed)?;
    outln!("{}", format_evaluation(&e))?;
    Ok(())
}

fn run_bench(args: BenchArgs) -> Result<()> {
    let reporter = Reporter::new("bench", args.json);
    let report = feasible::report::bench::run(args.quick, args.skip_irregular, &|phase| {
        reporter.tick(phase, 0, 0)
    })?;
    reporter.finish();
    if args.json {
        outln!("{}", serde_json::to_string(&report)?)?;
    } else {
        out!("{}", report.to_text())?;
    }
    Ok(())
}

fn run_reproduce(args: ReproduceArgs) -> Result<()> {
    if args.sensor_seeds.is_empty() {
        bail!("--sensor-seeds needs at least one seed");
    }
    let opts = feasible::report::reproduce::ReproduceOptions {
        out: args.out.clone(),
        quick: args.quick,
        seed: args.seed,
        sensor_seeds: args.sensor_seeds,
    };
    let reporter = Reporter::new("reproduce", false);
    let r = feasible::report::reproduce::reproduce(&opts, &|phase| reporter.tick(phase, 0, 0))?;
    reporter.finish();
    outln!("Table I (robot-regular):")?;
    out!("{}", format_table(&r.regular.table, &r.regular.evaluation))?;
    outln!(
        "Table I with {} features (our default):",
        r.regular_default.features
    )?;
    out!(
        "{}",
        format_table(&r.regular_default.table, &r.regular_default.evaluation)
    )?;
    outln!("Table II (robot-irregular):")?;
    out!(
        "{}",
        format_table(&r.irregular.table, &r.irregular.evaluation)
    )?;
    outln!(
        "Table II with {} features (our default):",
        r.irregular_default.features
    )?;
    out!(
        "{}",
        format_table(&r.irregular_default.table, &r.irregular_default.evaluation)
    )?;
    for c in feasible::report::reproduce::summarize(&r.outcomes) {
        outln!(
            "{} {}: {}/{} runs feasible, clear and arrived; {} with an infeasible QP",
            c.scenario,
            c.controller,
            c.succeeded,
            c.runs,
            c.infeasible
        )?;
    }
    outln!(
        "report: {} ({:.1} s)",
        args.out.join("report.html").display(),
        r.seconds
    )?;
    Ok(())
}

fn run_montecarlo(args: MontecarloArgs) -> Result<()> {
    use feasible::systems::unicycle::montecarlo as mc;
    mc::check_episodes(args.episodes)?;
    if !(args.braking_gain.is_finite() && args.braking_gain > 0.0) {
        bail!("--braking-gain must be a positive number");
    }
    if !args.export_episode.is_empty() && args.out.is_none() {
        bail!("--export-episode needs --out DIR");
    }
    if let Some(&k) = args.export_episode.iter().find(|&&k| k >= args.episodes) {
        bail!(
            "--export-episode {k}: the run has episodes 0..{}",
            args.episodes
        );
    }
    if args.grid_samples == 0 {
        bail!("--grid-samples must be at least 1");
    }
    if let Some(dir) = &args.out {
        check_output_dir(dir)?;
    }
    let pool = thread_pool(args.threads)?;
    let any = load_scenario(&args.scenario)?;
    let AnyScenario::Robot(scenario) = &any else {
        bail!(
            "montecarlo draws random maps of disk obstacles: it needs a robot scenario, not `{}`",
            any.name()
        );
    };
    let base: &Scenario = scenario;
    let mut sources = vec![base.clone()];
    let mixed;
    let scenario: &Scenario = match &args.mix {
        Some(name) => {
            let AnyScenario::Robot(other) = load_scenario(name)? else {
                bail!("--mix needs a robot scenario, not `{name}`");
            };
            mixed = mc::mix_types(base, &other);
            sources.push(*other);
            &mixed
        }
        None => base,
    };
    let quiet = args.json;
    pool.install(|| -> Result<()> {
        let mut controllers = vec![mc::ControllerSpec::plain(scenario)];
        if args.constraint.is_empty() {
            let mut constraints = Vec::new();
            for source in &sources {
                let reporter = Reporter::new(&format!("train {}", source.name), quiet);
                let c = mc::train_constraint(source, scenario, 1, &|p, d, t| {
                    reporter.tick(p, d, t)
                })
                .map_err(|e| anyhow::anyhow!("{e}"))?;
                reporter.finish();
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
            for group in &args.constraint {
                let mut constraints = Vec::new();
                let (mut keys, mut stems) = (Vec::new(), Vec::new());
                for path in group.split(',').filter(|p| !p.is_empty()) {
                    let Some(AnyModel::Robot(model)) =
                        load_model(&any, &Some(path.to_owned()))?
                    else {
                        bail!("{path}: not a robot model");
                    };
                    keys.push(
                        feasible::systems::unicycle::model::model_features(&model)
                            .key()
                            .to_owned(),
                    );
                    stems.push(
                        Path::new(path)
                            .file_stem()
                            .map(|s| s.to_string_lossy().into_owned())
                            .unwrap_or_else(|| path.to_owned()),
                    );
                    let c = constraint_for(&model, scenario)?;
                    if constraints
                        .iter()
                        .any(|d: &feasible::systems::unicycle::TypeConstraint| {
                            d.type_index == c.type_index
                        })
                    {
                        bail!("--constraint {group}: two models for one obstacle type");
                    }
                    constraints.push(c);
                }
                if constraints.is_empty() {
                    bail!("--constraint {group:?}: no model file in it");
                }
                let controller = mc::ControllerSpec::learned(
                    scenario,
                    &format!("learned {} ({})", keys.join("+"), stems.join("+")),
                    constraints,
                );
                for (k, t) in scenario.types.iter().enumerate() {
                    if !controller.constraints.iter().any(|c| c.type_index == k) {
                        eprintln!(
                            "warning: {}: no model for type `{}`: its obstacles get no learned row",
                            controller.name, t.name
                        );
                    }
                }
                controllers.push(controller);
            }
        }
        controllers.push(mc::ControllerSpec::braking(scenario, args.braking_gain));
        let grid = mc::gain_grid(
            scenario,
            mc::DEFAULT_P1,
            mc::DEFAULT_P2,
            args.grid_samples,
            args.seed,
        )?;
        if !quiet {
            eprintln!(
                "gain grid (training band, horizon 1, {} samples):",
                args.grid_samples
            );
            for g in &grid {
                eprintln!(
                    "  p1={:<4} p2={:<4} admissible {:>6}  infeasible {:>5}  rate {:.4}  inadmissible-or-infeasible {:.4}",
                    g.p1,
                    g.p2,
                    g.admissible,
                    g.infeasible,
                    g.rate(),
                    g.failure_share()
                );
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
            episodes: args.episodes,
            seed: args.seed,
            map: mc::MapSpec::for_scenario(scenario),
        };
        let bar = Reporter::new("episodes", quiet);
        let done = std::sync::atomic::AtomicUsize::new(0);
        let result = mc::run(scenario, &controllers, &settings, &|| {
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            bar.count("episodes", k, args.episodes);
        })?;
        bar.finish();
        if let Some(dir) = &args.out {
            create_dir(dir)?;
            write_file(
                dir,
                "episodes.csv",
                mc::episodes_csv(&result, &controllers).as_bytes(),
            )?;
            for &k in &args.export_episode {
                let Some(ep) = result.episodes.get(k) else {
                    bail!(
                        "--export-episode {k}: the run has episodes 0..{}",
                        result.episodes.len()
                    );
                };
                write_file(
                    dir,
                    &format!("episode_{k}.toml"),
                    ep.to_toml(scenario)?.as_bytes(),
                )?;
            }
            let picked = mc::sample_episodes(&result, 9);
            let svg = mc::montecarlo_svg(scenario, &controllers, &result, &picked)?;
            write_file(dir, "montecarlo.svg", svg.as_bytes())?;
        }
        if args.json {
            outln!("{}", serde_json::json!({ "controllers": result.summaries }))?;
        } else {
            let mix = args
                .mix
                .as_ref()
                .map(|m| format!(" (types mixed with {m}'s)"))
                .unwrap_or_default();
            outln!(
                "{}{mix}: {} episodes, seed {}",
                scenario.name, args.episodes, args.seed
            )?;
            out!("{}", mc::format_summaries(&result.summaries))?;
            if let Some(dir) = &args.out {
                outln!(
                    "written: {}, {}",
                    dir.join("montecarlo.svg").display(),
                    dir.join("episodes.csv").display()
                )?;
            }
        }
        Ok(())
    })
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    if let Some(n @ (0 | 1025..)) = threads {
        bail!("--threads must be in 1..=1024, got {n}");
    }
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        b = b.num_threads(n);
    }
    Ok(b.build()?)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(a) => run_simulate(a),
        Command::Label(a) => run_label(a),
        Command::Train(a) => run_train(a),
        Command::Evaluate(a) => run_evaluate(a),
        Command::Bench(a) => run_bench(a),
        Command::Reproduce(a) => run_reproduce(a),
        Command::Montecarlo(a) => run_montecarlo(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of standard output went away: the files are written, end quietly.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<IoError>()
                    .is_some_and(IoError::is_broken_pipe)
            }) =>
        {
            ExitCode::from(BROKEN_PIPE_EXIT)
        }
        Err(e) => {
            // Library errors already print their cause; show each link of the chain once.
            let mut message = String::new();
            for cause in e.chain().map(|c| c.to_string()) {
                if !message.contains(&cause) {
                    message.push_str(if message.is_empty() { "" } else { ": " });
                    message.push_str(&cause);
                }
            }
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}
