//! The `feasible` command line: parses and checks arguments, calls the library, prints.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use feasible::figures::{LabelledRun, controls_svg, runs_map_svg};
use feasible::io::{create_dir, parse_numeric_csv, write_atomic};
use feasible::label::LabelSetting;
use feasible::scenario::Scenario;
use feasible::sim::{RunSpec, simulate, trajectory_csv};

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
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: PathBuf,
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
}

fn parse_point(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 2 {
        return Err(format!("expected X,Y (two numbers separated by a comma), got `{s}`"));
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

fn run_simulate(args: SimulateArgs) -> Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let spec = RunSpec {
        start: scenario.start,
        destination: args.destination.unwrap_or(scenario.destination),
        seed: args.seed,
        relax_bounds: args.relax_bounds,
    };
    let traj = simulate(&scenario, &[], &spec)?;
    create_dir(&args.out)?;
    write_file(&args.out, "trajectory.csv", trajectory_csv(&traj).as_bytes())?;
    let runs = [LabelledRun {
        label: format!("({}, {})", spec.destination[0], spec.destination[1]),
        trajectory: &traj,
    }];
    let title = format!("{}: plain CBF-CLF-QP, seed {}", scenario.name, args.seed);
    write_file(&args.out, "trajectory.svg", runs_map_svg(&scenario, &title, &runs)?.as_bytes())?;
    write_file(
        &args.out,
        "controls.svg",
        controls_svg(&scenario, &title, &runs, args.relax_bounds)?.as_bytes(),
    )?;
    println!("{}", traj.summary());
    Ok(())
}

fn run_label(args: LabelArgs) -> Result<()> {
    if args.horizon == 0 {
        bail!("--horizon must be at least 1");
    }
    let scenario = Scenario::load(&args.scenario)?;
    let setting = LabelSetting::from_scenario(&scenario, Some(args.horizon))?;
    let (text, name) = match &args.input {
        Some(p) => (
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.display().to_string(),
        ),
        None => {
            let mut s = String::new();
            std::io::stdin().read_to_string(&mut s).context("reading standard input")?;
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(a) => run_simulate(a),
        Command::Label(a) => run_label(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
