//! The `feasible` command line: parses and checks arguments, calls the library, prints.

use std::io::Read;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use feasible::api::{Event, Model, MonteCarloOptions, SimOptions, SystemScenario};
use feasible::core::closed_loop::ControllerKind;
use feasible::io::{BROKEN_PIPE_EXIT, IoError, Shard, check_output, check_output_dir};
use feasible::learn::{format_evaluation, format_table};
use feasible::report::progress::{EventLog, Reporter};
use feasible::report::summary::summary_text;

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
    #[arg(long, value_parser = feasible::api::parse_threads)]
    threads: Option<usize>,
    /// Gain k of the braking-distance CBF baseline.
    #[arg(long, default_value_t = 1.0)]
    braking_gain: f64,
    /// Samples per point of the (p1, p2) grid that tunes the gains baseline.
    #[arg(long, default_value_t = 10_000)]
    grid_samples: usize,
    /// Closed-loop controller of every compared controller: `default` (sampled-data
    /// check, deadlock escape, detour tie-break, learned rows relaxed on conflict) or
    /// `paper` (one QP per step, nothing else). Default: the scenario's
    /// `[closed_loop] controller`.
    #[arg(long, value_parser = parse_controller)]
    controller: Option<ControllerKind>,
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
    #[arg(long, value_parser = feasible::api::parse_threads)]
    threads: Option<usize>,
    /// Also write the training scatter of every iteration (paper Fig. 5) into this folder (robot scenarios).
    #[arg(long)]
    figures: Option<PathBuf>,
    /// Features of the hypersurface (docs/method.md, section 8.1). `paper` (alias
    /// `relative`) is the paper's: dx, dy, theta, v for the robot, the relative position,
    /// velocity and heading for overtaking. Robot: `polar` (10/d, cos phi, sin phi, v;
    /// single-disk types), `oriented` (polar plus where the robot is around the type),
    /// `bearing` (dx, dy, phi, v), `nearest` (about the type's nearest point),
    /// `oriented-quartic` (oriented and their pairwise products: H a quartic, one surface
    /// refitted each iteration). Overtaking: `polar`, `closing`, `polar-quartic`. Default:
    /// the scenario's `[training] features`, else the map that measured best for the type:
    /// polar for a single disk, oriented for several, polar for overtaking.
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
    #[arg(long, default_value_t = 25_000, value_parser = feasible::api::parse_samples)]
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
    #[arg(long, value_parser = feasible::io::parse_point)]
    destination: Option<[f64; 2]>,
    /// Sensor seed (robot).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Drop the control box (robot; paper Fig. 4b).
    #[arg(long)]
    relax_bounds: bool,
    /// Activation clearance (m) of the detour tie-break of the heading CLF
    /// (robot, closed loop only; 0 turns it off). Default: the scenario's
    /// `[closed_loop] detour_clearance`, else v_max / u1_max with the default
    /// controller and off with the paper's.
    #[arg(long)]
    detour_clearance: Option<f64>,
    /// Closed-loop controller: `default` (sampled-data check, deadlock escape,
    /// learned rows relaxed on conflict; the robot adds the detour tie-break) or
    /// `paper` (one QP per step, nothing else). Default: the scenario's
    /// `[closed_loop] controller`.
    #[arg(long, value_parser = parse_controller)]
    controller: Option<ControllerKind>,
    /// Output folder (not `out`, which is `reproduce`'s).
    #[arg(long, default_value = "simulation")]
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
    #[arg(long, value_parser = feasible::api::parse_horizon)]
    horizon: usize,
    /// Input CSV (default: standard input).
    #[arg(long)]
    input: Option<PathBuf>,
    /// Learned constraint in the QP and in admissibility.
    #[arg(long)]
    constraint: Option<String>,
    /// Label with the viability oracle: 1 where the plain QP stays feasible for
    /// the horizon or some control sequence holding input vertices keeps every
    /// hard row satisfiable, -1 where neither (docs/method.md, section 9.1).
    /// Not with --constraint.
    #[arg(long, conflicts_with = "constraint")]
    viability: bool,
    /// Label only the K-th of N contiguous shards of the input rows (1 <= K <= N), for
    /// array jobs (Slurm: `--shard $SLURM_ARRAY_TASK_ID/N` with `--array=1-N`). Every
    /// shard's output has the header; the N outputs in order, less their repeated
    /// headers, are the labels of the whole input.
    #[arg(long, value_name = "K/N", value_parser = feasible::io::parse_shard)]
    shard: Option<Shard>,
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

fn parse_controller(s: &str) -> Result<ControllerKind, String> {
    ControllerKind::from_name(s)
        .ok_or_else(|| format!("unknown controller `{s}`: `default` or `paper`"))
}

fn parse_features(s: &str) -> Result<String, String> {
    feasible::api::feature_key(s).map(str::to_owned)
}

fn load_model(scenario: &dyn SystemScenario, path: &Option<String>) -> Result<Option<Model>> {
    Ok(path
        .as_deref()
        .map(|p| scenario.load_model(p))
        .transpose()?)
}

/// Loads a scenario and prints its warnings on stderr.
fn load_scenario(name: &str) -> Result<Box<dyn SystemScenario>> {
    let scenario = feasible::api::load(name)?;
    for w in scenario.warnings() {
        feasible::io::note(&format!("warning: {w}"));
    }
    Ok(scenario)
}

fn run_simulate(args: SimulateArgs) -> Result<()> {
    check_output_dir(&args.out)?;
    let scenario = load_scenario(&args.scenario)?;
    let model = load_model(&*scenario, &args.constraint)?;
    let opts = SimOptions {
        destination: args.destination,
        seed: args.seed,
        relax_bounds: args.relax_bounds,
        detour_clearance: args.detour_clearance,
        all_cases: args.all_destinations,
        controller: args.controller,
    };
    feasible::api::no_run_options(&*scenario, &opts)?;
    let report = scenario.simulate_to(model.as_ref(), &opts, Some(&args.out))?;
    for w in &report.warnings {
        feasible::io::note(&format!("warning: {w}"));
    }
    // The library writes every file before it returns the lines.
    for line in &report.lines {
        outln!("{line}")?;
    }
    Ok(())
}

fn run_label(args: LabelArgs) -> Result<()> {
    let scenario = load_scenario(&args.scenario)?;
    let model = load_model(&*scenario, &args.constraint)?;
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
    let csv = feasible::api::label_csv(
        &*scenario,
        &text,
        &name,
        args.horizon,
        if args.viability {
            feasible::api::LabelOracle::Viability
        } else {
            feasible::api::LabelOracle::ClosedLoop(model.as_ref())
        },
        args.shard,
    )?;
    out!("{csv}")?;
    Ok(())
}

fn run_train(args: TrainArgs) -> Result<()> {
    check_output(&args.out)?;
    if let Some(dir) = &args.figures {
        check_output_dir(dir)?;
    }
    let pool = feasible::api::thread_pool(args.threads)?;
    let scenario = load_scenario(&args.scenario)?;
    if args.figures.is_some() && !scenario.has_training_figures() {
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
    // Files first, then the table: a closed standard output loses no work.
    model.save(&args.out)?;
    if let Some(dir) = &args.figures {
        scenario.write_training_figures(&trained, dir)?;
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
    out!("{}", summary_text(&r, &args.out))?;
    Ok(())
}

fn run_montecarlo(args: MontecarloArgs) -> Result<()> {
    let opts = MonteCarloOptions {
        constraints: feasible::api::ModelSource::groups(&args.constraint)?,
        export_episodes: args.export_episode,
        mix: args.mix,
        episodes: args.episodes,
        seed: args.seed,
        out: args.out,
        braking_gain: args.braking_gain,
        grid_samples: args.grid_samples,
        quiet: args.json,
        controller: args.controller,
    };
    opts.validate()?;
    let pool = feasible::api::thread_pool(args.threads)?;
    let scenario = load_scenario(&args.scenario)?;
    let log = EventLog::new(args.json);
    let events = |e: Event<'_>| log.handle(e);
    let report = pool.install(|| scenario.montecarlo(&opts, &events))?;
    if args.json {
        outln!(
            "{}",
            serde_json::json!({ "controllers": report.controllers })
        )?;
    } else {
        out!("{}", report.text)?;
    }
    Ok(())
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
            feasible::io::note(&format!("error: {message}"));
            ExitCode::FAILURE
        }
    }
}
