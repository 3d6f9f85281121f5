//! Bring your own system: adaptive cruise control (Ames et al., CDC 2014)
//! from outside the crate, with the public API only.
//!
//! The system, its barrier, CLF, features and learning problem are
//! `src/systems/acc/mod.rs`, compiled here as this example's own module (the
//! CLI's `feasible simulate acc` uses the same file). This program checks the
//! barrier's relative degree on sample states, runs the plain CBF–CLF–QP
//! (it goes infeasible), learns the feasibility constraint, runs again with
//! it, and compares the learned set with Ames et al.'s closed-form safe set.
//!
//! ```text
//! cargo run --release --example acc -- [OUT_DIR]
//! ```

#[path = "../src/systems/acc/mod.rs"]
mod acc;

use feasible::core::barrier::check_relative_degree;
use feasible::core::plant::Learned;
use feasible::learn::train;
use feasible::systems::scenario_text;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "out/acc".into()));
    std::fs::create_dir_all(&out)?;
    let (text, name) = scenario_text("acc", "acc")?;
    let s = acc::AccScenario::from_toml(&text, &name)?;
    let problem = s.learning()?;

    // The headway barrier has relative degree 1: checked, not trusted.
    let states: Vec<([f64; 2], f64)> = (0..20)
        .map(|k| ([2.0 * k as f64, 30.0 + 5.0 * k as f64], 0.0))
        .collect();
    let check = check_relative_degree(&problem.plant.system, &problem.obstacles[0], &states)?;
    println!("relative degree 1 confirmed on {} states", check.states);

    let run = |learned: Option<&Learned<acc::AccFeatures>>| s.run(&problem, learned);
    let plain = run(None)?;
    std::fs::write(
        out.join("acc_plain.svg"),
        acc::figures::acc_run_svg(&s, &s.record_of(&plain, String::new()), false)?,
    )?;
    match (plain.infeasible_at, plain.steps.last()) {
        (Some(t), Some(step)) => println!(
            "plain CBF-QP: infeasible at t = {t:.1} s, state (v, z) = ({:.3} m/s, {:.3} m), blocked by {}",
            step.state[0],
            step.state[1],
            plain
                .blocking
                .iter()
                .map(|r| r.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        _ => println!("plain CBF-QP: feasible to t_f"),
    }

    let settings = s.learning.clone().unwrap_or_default();
    let trained = train(&problem, &settings, 1, &|_, _, _| {})?;
    let e = &trained.evaluation;
    println!(
        "trained: in-band rate {:.4} ({} of {}), coverage {:.3}",
        e.in_band_rate.value, e.in_band_rate.count, e.in_band_rate.of, e.coverage.value
    );
    let learned = Learned {
        features: problem.features,
        surfaces: trained.final_surfaces(),
    };
    let with = run(Some(&learned))?;
    std::fs::write(
        out.join("acc_learned.svg"),
        acc::figures::acc_run_svg(&s, &s.record_of(&with, String::new()), true)?,
    )?;
    println!(
        "with the learned constraint: {} of {} QPs feasible, min b = z - T v {:.3} m, min gap {:.3} m",
        with.steps.iter().filter(|st| st.control.is_some()).count(),
        with.steps.len() - 1,
        with.min_clearance,
        with.steps
            .iter()
            .map(|st| st.state[1])
            .fold(f64::INFINITY, f64::min)
    );

    let c = acc::figures::compare_safe_sets(&s, &learned.surfaces, 400)?;
    println!(
        "on a 400 x 400 grid: {:.4} of the learned set ({} states) lies outside the closed-form safe set; the learned set admits {:.4} of it ({} states)",
        c.outside_share(),
        c.learned,
        c.admitted_share(),
        c.closed_form
    );
    let svg = acc::figures::safe_set_svg(&s, &learned.surfaces)?;
    std::fs::write(out.join("acc_safe_sets.svg"), svg)?;
    println!("figure: {}", out.join("acc_safe_sets.svg").display());
    Ok(())
}
