//! The measurement behind the learning defaults (README "Design decisions"):
//! trains with the given choices and runs destinations a-h under sensor seeds 0-2.
//!
//! `cargo run --release --example learning_choices -- SCENARIO COMBINE NEG_WEIGHT SEED C BOUNDARY_SHARE BOUNDARY_HORIZON`
//! (defaults: robot-regular replace 1 1 1 0.5 1); `POLAR=1` selects the polar features.
use feasible::label::LabelSetting;
use feasible::learn::{Combine, LearnSettings, quadratic4, train};
use feasible::scenario::Scenario;
use feasible::sim::{RunSpec, TypeConstraint, simulate};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).cloned().unwrap_or("robot-regular".into());
    let combine = args.get(2).cloned().unwrap_or("replace".into());
    let wneg: f64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(1.0);
    let seed: u64 = args.get(4).map(|s| s.parse().unwrap()).unwrap_or(1);
    let sc = Scenario::load(&name).unwrap();
    let mut set = LabelSetting::from_scenario(&sc, None).unwrap();
    if std::env::var("POLAR").is_ok() {
        set.features = feasible::controller::FeatureMap::Polar;
    }
    let mut ls = if name == "robot-regular" {
        LearnSettings::table_one()
    } else {
        LearnSettings::table_two()
    };
    ls.combine = if combine == "join" {
        Combine::Join
    } else {
        Combine::Replace
    };
    ls.svm.negative_weight = wneg;
    ls.svm.c = args.get(5).map(|s| s.parse().unwrap()).unwrap_or(1.0);
    ls.boundary_share = args.get(6).map(|s| s.parse().unwrap()).unwrap_or(0.5);
    ls.boundary_horizon = args.get(7).map(|s| s.parse().unwrap()).unwrap_or(1);
    let t0 = std::time::Instant::now();
    let tr = train(
        &set,
        sc.training.as_ref().unwrap().generalization_band,
        &ls,
        seed,
        &|_, _, _| {},
    )
    .unwrap();
    for r in &tr.table {
        println!(
            "{} rate {:.5} ({} of {}) acc {:?} train {} sv {}",
            r.iteration,
            r.infeasibility_rate,
            r.infeasible,
            r.admissible,
            r.accuracy,
            r.train,
            r.support_vectors
        );
    }
    println!("{:?}", tr.evaluation);
    println!("time {:?}", t0.elapsed());
    let ti = sc
        .type_index(&sc.training.as_ref().unwrap().type_name)
        .unwrap();
    let cons = vec![TypeConstraint {
        features: set.features,
        type_index: ti,
        surfaces: tr
            .active
            .iter()
            .map(|&i| quadratic4(&tr.models[i]).unwrap())
            .collect(),
    }];
    let mut ok = 0;
    let mut total = 0;
    for seed in 0..3u64 {
        for case in &sc.cases {
            let spec = RunSpec {
                start: sc.case_start(case),
                destination: case.destination,
                seed,
                relax_bounds: false,
            };
            let plain = simulate(&sc, &[], &spec).unwrap();
            let t = simulate(&sc, &cons, &spec).unwrap();
            total += 1;
            if t.succeeded() {
                ok += 1;
            }
            println!(
                "seed {seed} case {}: plain [{}] learned [{}]",
                case.name,
                plain.summary(),
                t.summary()
            );
            if let Some(last) = t.steps.last() {
                let s = last.state;
                let hs: Vec<f64> = t.steps.last().unwrap().active.iter().flat_map(|&i| cons[0].surfaces.iter().map(move |h| (i, h))).map(|(i, h)| h.value_gradient(&feasible::controller::static_features(&s, sc.obstacles[i].at) /* diag uses relative */).0).collect();
                let mut ctl =
                    feasible::controller::RobotController::new(sc.controller_settings(false), 8);
                let disks: Vec<_> = last
                    .active
                    .iter()
                    .flat_map(|&i| sc.obstacle_disks(i))
                    .collect();
                ctl.build_hard_rows(&s, &disks, &[]).unwrap();
                let lp = feasible::lp2d::box_lp_feasible(ctl.hard_rows(), 0.2, 0.5, 1e-9);
                println!("    last state {:?} H {:?} plain-feasible {lp}", s, hs);
            }
        }
    }
    println!("closed loop: {ok}/{total} succeeded");
}
#[allow(dead_code)]
fn unused() {}
