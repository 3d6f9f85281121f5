//! Trains the overtaking feasibility constraint (paper §V-B), writes the model, and runs the
//! scenario with and without it.
//!
//! `cargo run --release --example overtaking -- [out_dir] [seed ...]`
use std::path::PathBuf;

use feasible::driving::{DrivingModel, DrivingScenario, run_overtaking, train_overtaking};
use feasible::learn::format_table;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().unwrap_or_else(|| "out/overtaking".into()));
    let seeds: Vec<u64> = args.map(|s| s.parse()).collect::<Result<_, _>>()?;
    let sc = DrivingScenario::load("overtaking")?;
    let seeds = if seeds.is_empty() {
        vec![sc.training.seed]
    } else {
        seeds
    };
    std::fs::create_dir_all(&out)?;
    let plain = run_overtaking(&sc, None, &out.join("plain"))?;
    println!("{}", plain.summary());
    for seed in seeds {
        let t0 = std::time::Instant::now();
        let model = train_overtaking(&sc, seed, &|msg| eprintln!("  [seed {seed}] {msg}"))?;
        println!(
            "seed {seed}: trained in {:.1} s",
            t0.elapsed().as_secs_f64()
        );
        println!("{}", format_table(&model.table, &model.evaluation));
        let path = out.join(format!("model-seed{seed}.json"));
        model.save(&path)?;
        let model = DrivingModel::load(&path)?;
        let learned = run_overtaking(&sc, Some(&model), &out.join(format!("learned-seed{seed}")))?;
        println!("seed {seed}: {}", learned.summary());
        println!(
            "seed {seed}: overtook = {}",
            learned.succeeded(sc.ego.v_desired)
        );
    }
    Ok(())
}
