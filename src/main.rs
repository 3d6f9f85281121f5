//! The `feasible` command line: parses and checks arguments, calls the library, prints.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use feasible::controller::FeatureMap;
use feasible::driving::{DrivingModel, DrivingScenario, run_overtaking, train_overtaking};
use feasible::figures::{LabelledRun, controls_svg, runs_map_svg, training_scatter_svg};
use feasible::io::{create_dir, parse_numeric_csv, write_atomic};
use feasible::label::LabelSetting;
use feasible::learn::{evaluate, format_evaluation, format_table, train};
use feasible::model::{ModelFile, model_file, training_setup};
use feasible::scenario::Scenario;
use feasible::sim::TypeConstraint;
use feasible::sim::{RunSpec, simulate, trajectory_csv};
use indicatif::{ProgressBar, ProgressStyle};

/// Learning feasibility constraints for control barrier functions (Xiao, Cassandras, Belta).
#[derive(Parser)]
#[command(name = "feasible", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the closed loop on a scenario until t_f or the first infeasible QP.
    Simulate(SimulateArgs),
    /// Label states (CSV `dx,dy,theta,v` relative to the training obstacle) as 1, -1 or 0.
    Label(LabelArgs),
    /// Learn a feasibility constraint by feedback training (paper Tables I/II) and write the model.
    Train(TrainArgs),
    /// Measure a learned constraint: in-band rate, generalization, coverage (SPEC §9).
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
    /// Built-in scenario name (robot-regular, robot-irregular) or a TOML file.
    scenario: String,
    /// Learned constraint (model file from `train`); repeat to compare several. Without
    /// it, the scenario's default constraint is trained in-process (as `train SCENARIO`).
    #[arg(long)]
    constraint: Vec<String>,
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
    /// Built-in scenario name or a TOML file with a [training] table.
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
    /// Also write the training scatter of every iteration (paper Fig. 5) into this folder.
    #[arg(long)]
    figures: Option<PathBuf>,
    /// Features of the hypersurface: `relative` (the paper's dx,dy,theta,v), `polar`
    /// (10/d, cos phi, sin phi, v: rotation-invariant, for single-disk types) or `bearing`
    /// (dx, dy, phi, v: heading relative to the bearing of the reference). Default: the scenario's.
    #[arg(long, value_parser = parse_features)]
    features: Option<FeatureMap>,
}

fn parse_features(s: &str) -> Result<FeatureMap, String> {
    match s {
        "relative" => Ok(FeatureMap::Relative),
        "polar" => Ok(FeatureMap::Polar),
        "bearing" => Ok(FeatureMap::Bearing),
        other => Err(format!(
            "unknown features `{other}`: expected `relative`, `polar` or `bearing`"
        )),
    }
}

#[derive(clap::Args)]
struct EvaluateArgs {
    /// Built-in scenario name or a TOML file with a [training] table.
    scenario: String,
    /// Model file written by `train`.
    #[arg(long)]
    constraint: String,
    /// Admissible in-band test states (drawn in batches of this size until
    /// reached, at most 20 batches) and generalization-band samples.
    #[arg(long, default_value_t = 25_000)]
    samples: usize,
    /// Seed.
    #[arg(long, default_value_t = 2)]
    seed: u64,
}

#[derive(clap::Args)]
struct SimulateArgs {
    /// Built-in scenario name (robot-regular, robot-irregular) or a TOML file.
    scenario: String,
    /// Destination `X,Y` (default: the scenario's).
    #[arg(long, value_parser = parse_point)]
    destination: Option<[f64; 2]>,
    /// Sensor seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Drop the control box (paper Fig. 4b).
    #[arg(long)]
    relax_bounds: bool,
    /// Activation clearance (m) of the detour tie-break of the heading CLF
    /// (closed loop only; 0 turns it off). Default: the scenario's
    /// `[closed_loop] detour_clearance` (off when absent).
    #[arg(long)]
    detour_clearance: Option<f64>,
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Learned constraint (model file from `train`).
    #[arg(long)]
    constraint: Option<String>,
    /// Run every test case of the scenario (destinations a-h, irregular cases) into one figure.
    #[arg(long)]
    all_destinations: bool,
}

#[derive(clap::Args)]
struct LabelArgs {
    /// Built-in scenario name or a TOML file (its [training] table is used).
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

fn load_constraints(scenario: &Scenario, path: &Option<String>) -> Result<Vec<TypeConstraint>> {
    Ok(match path {
        Some(p) => vec![ModelFile::load(p)?.constraint_for(scenario)?],
        None => Vec::new(),
    })
}

/// Driving scenarios are the built-in `overtaking` and TOML files with a `[road]` table.
fn is_driving(name_or_path: &str) -> bool {
    name_or_path == "overtaking"
        || (Path::new(name_or_path).is_file()
            && std::fs::read_to_string(name_or_path)
                .is_ok_and(|t| t.lines().any(|l| l.trim() == "[road]")))
}

fn run_simulate_driving(args: &SimulateArgs) -> Result<()> {
    if args.all_destinations
        || args.destination.is_some()
        || args.relax_bounds
        || args.detour_clearance.is_some()
    {
        bail!(
            "--destination, --all-destinations, --relax-bounds and --detour-clearance apply to robot scenarios, not to `{}`",
            args.scenario
        );
    }
    let scenario = DrivingScenario::load(&args.scenario)?;
    let model = match &args.constraint {
        Some(p) => Some(DrivingModel::load(Path::new(p))?),
        None => None,
    };
    let report = run_overtaking(&scenario, model.as_ref(), &args.out)?;
    println!("{}", report.summary());
    Ok(())
}

fn run_simulate(args: SimulateArgs) -> Result<()> {
    if is_driving(&args.scenario) {
        return run_simulate_driving(&args);
    }
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(w) = args.detour_clearance {
        scenario.closed_loop.detour_clearance = (w != 0.0).then_some(w);
        scenario.validate()?;
    }
    let constraints = load_constraints(&scenario, &args.constraint)?;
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
        let d = args.destination.unwrap_or(scenario.destination);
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
    if args.all_destinations {
        let mut table = String::from(
            "case,destination_x,destination_y,feasible,infeasible_at,min_clearance,arrived,arrival_time,final_distance\n",
        );
        for (name, t) in &trajectories {
            let csv_name = format!("trajectory_{name}.csv");
            write_file(&args.out, &csv_name, trajectory_csv(t).as_bytes())?;
            table.push_str(&format!(
                "{name},{},{},{},{},{},{},{},{}\n",
                t.destination[0],
                t.destination[1],
                t.infeasible_at.is_none(),
                t.infeasible_at.map(|v| v.to_string()).unwrap_or_default(),
                t.min_clearance,
                t.arrival_time.is_some(),
                t.arrival_time.map(|v| v.to_string()).unwrap_or_default(),
                t.final_distance
            ));
            println!("{name}: {}", t.summary());
        }
        write_file(&args.out, "outcomes.csv", table.as_bytes())?;
        let ok = trajectories.iter().filter(|(_, t)| t.succeeded()).count();
        println!(
            "{ok}/{} cases feasible, clear and arrived",
            trajectories.len()
        );
    } else {
        write_file(
            &args.out,
            "trajectory.csv",
            trajectory_csv(&trajectories[0].1).as_bytes(),
        )?;
        println!("{}", trajectories[0].1.summary());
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
    Ok(())
}

fn run_label(args: LabelArgs) -> Result<()> {
    if args.horizon == 0 || args.horizon > 1_000_000 {
        bail!("--horizon must be in 1..=1000000, got {}", args.horizon);
    }
    let scenario = Scenario::load(&args.scenario)?;
    let mut setting = LabelSetting::from_scenario(&scenario, Some(args.horizon))?;
    if let Some(c) = load_constraints(&scenario, &args.constraint)?.pop() {
        setting.apply_constraint(c);
    }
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
    let rows = parse_numeric_csv(&text, &["dx", "dy", "theta", "v"], &name)?;
    let states: Vec<[f64; 4]> = rows.iter().map(|r| [r[0], r[1], r[2], r[3]]).collect();
    let labels = setting.label_all(&states)?;
    let mut out = String::from("label\n");
    for l in labels {
        out.push_str(&format!("{}\n", l.as_i8()));
    }
    print!("{out}");
    Ok(())
}

fn progress_bar(total: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(what.to_owned());
    bar
}

fn run_train_driving(args: &TrainArgs, pool: &rayon::ThreadPool) -> Result<()> {
    if args.features.is_some() || args.figures.is_some() {
        bail!(
            "--features and --figures apply to robot scenarios, not to `{}`",
            args.scenario
        );
    }
    let scenario = DrivingScenario::load(&args.scenario)?;
    let bar = ProgressBar::new_spinner();
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let model = pool.install(|| {
        train_overtaking(&scenario, args.seed, &|phase| {
            bar.set_message(phase.to_owned())
        })
    })?;
    bar.finish_and_clear();
    print!("{}", format_table(&model.table, &model.evaluation));
    println!(
        "surfaces in the QP: {} (combine = {:?})",
        model.surfaces.len(),
        model.combine
    );
    model.save(&args.out)?;
    println!("model written to {}", args.out.display());
    Ok(())
}

fn run_train(args: TrainArgs) -> Result<()> {
    let pool = thread_pool(args.threads)?;
    if is_driving(&args.scenario) {
        return run_train_driving(&args, &pool);
    }
    let scenario = Scenario::load(&args.scenario)?;
    let trained = pool.install(|| -> Result<_> {
        let (mut setting, learn) = training_setup(&scenario)?;
        if let Some(f) = args.features {
            if f == FeatureMap::Polar && setting.disks.len() != 1 {
                bail!("--features polar needs a single-disk type (rotation-invariant); `{}` has {} disks", scenario.name, setting.disks.len());
            }
            setting.features = f;
        }
        let bar = progress_bar(learn.max_iterations as u64 + 1, "train");
        let tick = |phase: &str, done: usize, _total: usize| {
            bar.set_position(done as u64);
            bar.set_message(phase.to_owned());
        };
        let generalization_band = scenario.generalization_band();
        let trained = train(&setting, generalization_band, &learn, args.seed, &tick)?;
        bar.finish_and_clear();
        Ok((setting, learn, trained))
    })?;
    let (setting, learn, trained) = trained;
    print!("{}", format_table(&trained.table, &trained.evaluation));
    let model = model_file(&scenario, &setting, &learn, &trained, args.seed)?;
    let json = serde_json::to_string_pretty(&model)?;
    write_atomic(&args.out, json.as_bytes())?;
    if let Some(dir) = &args.figures {
        create_dir(dir)?;
        for (k, samples) in trained.samples.iter().enumerate() {
            let svg = training_scatter_svg(
                &format!("{}: training samples, iteration {}", scenario.name, k + 1),
                setting.reference,
                &setting.disks,
                scenario.sensor.margin,
                samples,
            )?;
            write_file(dir, &format!("training_iter{}.svg", k + 1), svg.as_bytes())?;
        }
    }
    println!("model written to {}", args.out.display());
    Ok(())
}

fn run_evaluate(args: EvaluateArgs) -> Result<()> {
    if args.samples == 0 || args.samples > 10_000_000 {
        bail!("--samples must be in 1..=10000000, got {}", args.samples);
    }
    let scenario = Scenario::load(&args.scenario)?;
    let mut setting = LabelSetting::from_scenario(&scenario, None)?;
    let model = ModelFile::load(&args.constraint)?;
    setting.apply_constraint(model.constraint_for(&scenario)?);
    let generalization_band = scenario.generalization_band();
    let e = evaluate(
        &setting,
        generalization_band,
        args.samples,
        args.samples,
        args.seed,
    )?;
    println!("{}", format_evaluation(&e));
    Ok(())
}

fn run_bench(args: BenchArgs) -> Result<()> {
    let quiet = args.json;
    let report = feasible::bench::run(args.quick, args.skip_irregular, &|phase| {
        if !quiet {
            eprintln!("bench: {phase}");
        }
    })?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", report.to_text());
    }
    Ok(())
}

fn run_reproduce(args: ReproduceArgs) -> Result<()> {
    if args.sensor_seeds.is_empty() {
        bail!("--sensor-seeds needs at least one seed");
    }
    let opts = feasible::report::ReproduceOptions {
        out: args.out.clone(),
        quick: args.quick,
        seed: args.seed,
        sensor_seeds: args.sensor_seeds,
    };
    let bar = ProgressBar::new_spinner();
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let r = feasible::report::reproduce(&opts, &|phase| bar.set_message(phase.to_owned()))?;
    bar.finish_and_clear();
    println!("Table I (robot-regular):");
    print!("{}", format_table(&r.regular.table, &r.regular.evaluation));
    println!("Table I with polar features (ours):");
    print!(
        "{}",
        format_table(&r.regular_polar.table, &r.regular_polar.evaluation)
    );
    println!("Table II (robot-irregular):");
    print!(
        "{}",
        format_table(&r.irregular.table, &r.irregular.evaluation)
    );
    println!("Table II with bearing features (robot-irregular):");
    print!(
        "{}",
        format_table(&r.irregular_bearing.table, &r.irregular_bearing.evaluation)
    );
    for c in feasible::report::summarize(&r.outcomes) {
        println!(
            "{} {}: {}/{} runs feasible, clear and arrived; {} with an infeasible QP",
            c.scenario, c.controller, c.succeeded, c.runs, c.infeasible
        );
    }
    println!(
        "report: {} ({:.1} s)",
        args.out.join("report.html").display(),
        r.seconds
    );
    Ok(())
}

fn run_montecarlo(args: MontecarloArgs) -> Result<()> {
    use feasible::montecarlo as mc;
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if !(args.braking_gain.is_finite() && args.braking_gain > 0.0) {
        bail!("--braking-gain must be a positive number");
    }
    if args.grid_samples == 0 {
        bail!("--grid-samples must be at least 1");
    }
    let pool = thread_pool(args.threads)?;
    let scenario = Scenario::load(&args.scenario)?;
    let quiet = args.json;
    pool.install(|| -> Result<()> {
        let mut controllers = vec![mc::ControllerSpec::plain(&scenario)];
        if args.constraint.is_empty() {
            let bar = progress_bar(0, "train");
            if quiet {
                bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
            }
            let tick = |phase: &str, done: usize, total: usize| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
                bar.set_message(phase.to_owned());
            };
            let c =
                mc::train_constraint(&scenario, 1, &tick).map_err(|e| anyhow::anyhow!("{e}"))?;
            bar.finish_and_clear();
            controllers.push(mc::ControllerSpec::learned(
                &scenario,
                "learned (trained in-process, seed 1)",
                vec![c],
            ));
        } else {
            for path in &args.constraint {
                let model = ModelFile::load(path)?;
                let features = format!("{:?}", model.feature_map()).to_lowercase();
                let stem = Path::new(path)
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| path.clone());
                let name = format!("learned {features} ({stem})");
                controllers.push(mc::ControllerSpec::learned(
                    &scenario,
                    &name,
                    vec![model.constraint_for(&scenario)?],
                ));
            }
        }
        controllers.push(mc::ControllerSpec::braking(&scenario, args.braking_gain));
        let grid = mc::gain_grid(
            &scenario,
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
                controllers.push(mc::ControllerSpec::gains(&scenario, best.p1, best.p2, why));
            }
        }
        let settings = mc::MonteCarloSettings {
            episodes: args.episodes,
            seed: args.seed,
            map: mc::MapSpec::for_scenario(&scenario),
        };
        let bar = progress_bar(args.episodes as u64, "episodes");
        if quiet {
            bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        let result = mc::run(&scenario, &controllers, &settings, &|| bar.inc(1))?;
        bar.finish_and_clear();
        if let Some(dir) = &args.out {
            create_dir(dir)?;
            write_file(
                dir,
                "episodes.csv",
                mc::episodes_csv(&result, &controllers).as_bytes(),
            )?;
            let picked = mc::sample_episodes(&result, 9);
            let svg = mc::montecarlo_svg(&scenario, &controllers, &result, &picked)?;
            write_file(dir, "montecarlo.svg", svg.as_bytes())?;
        }
        if args.json {
            println!("{}", serde_json::json!({ "controllers": result.summaries }));
        } else {
            println!(
                "{}: {} episodes, seed {}",
                scenario.name, args.episodes, args.seed
            );
            print!("{}", mc::format_summaries(&result.summaries));
            if let Some(dir) = &args.out {
                println!(
                    "written: {}, {}",
                    dir.join("montecarlo.svg").display(),
                    dir.join("episodes.csv").display()
                );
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
