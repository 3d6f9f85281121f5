//! The viability oracle (`docs/method.md`, section 9.1) against exact
//! oracles: for ACC, an independent braking run with the headway row's
//! closed form, to the infinite horizon; the plain labels as a lower bound on
//! any system; the built-in ACC against its expression-defined twin; and the
//! kernel coverage and the `viable` positives of training.

use feasible::core::plant::Label;
use feasible::learn::feedback::Positives;
use feasible::learn::problem::{Region, label_all, sample_many, viability_all};
use feasible::scenario::SystemScenario;
use feasible::systems::acc::AccScenario;
use feasible::systems::from_toml;
use proptest::prelude::*;

#[path = "common/binary.rs"]
mod binary;
use binary::{fails, ok, run_in, write};

const ACC: &str = include_str!("../scenarios/acc.toml");
const ACC_EXPR: &str = include_str!("../scenarios/acc_expr.toml");
const DOUBLE_INTEGRATOR: &str = include_str!("../scenarios/double_integrator.toml");

fn acc() -> AccScenario {
    AccScenario::from_toml(ACC, "acc").expect("acc.toml parses")
}

/// Braking at the bound from `x`, checked with the headway row's closed form
/// `u <= m/T ((v0 - v) + k (z - T v)) + F_r(v)` at every step until the
/// speed is below the lead's (from then on the row only loosens), written
/// here from the model's equations, not through the QP assembly.
fn brakes_safely_forever(s: &AccScenario, x: [f64; 2]) -> bool {
    use feasible::core::system::ControlAffine;
    let [f0, f1, f2] = s.drag;
    let plant = s.plant();
    let system = feasible::core::plant::Plant::system(&plant);
    let u = -s.force[0] * s.m * s.g;
    let mut x = x;
    for k in 0..100_000 {
        let (v, z) = (x[0], x[1]);
        let bound = s.m / s.headway * ((s.lead_speed - v) + s.k * (z - s.headway * v))
            + f0
            + f1 * v
            + f2 * v * v;
        if u > bound {
            return false;
        }
        if v < s.lead_speed {
            return true;
        }
        x = system.step(&x, &[u], k as f64 * s.dt, s.dt);
    }
    true
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    /// The oracle at the training horizon is ACC's infinite-horizon kernel.
    #[test]
    fn acc_oracle_is_the_exact_kernel(v in 0.0..32.0f64, z in 0.0..120.0f64) {
        let s = acc();
        prop_assume!(z >= s.headway * v);
        let problem = s.learning().expect("learning problem");
        let search = s.learn_settings().expect("settings").viability;
        let label = viability_all(&problem, &[[v, z]], None, &search).expect("oracle")[0];
        prop_assert_eq!(label == Label::Feasible, brakes_safely_forever(&s, [v, z]), "v = {}, z = {}", v, z);
    }
}

#[test]
fn acc_kernel_holds_the_plain_feasible_set_and_more() {
    let s = acc();
    let problem = s.learning().expect("learning problem");
    let search = s.learn_settings().expect("settings").viability;
    let states = sample_many(&problem, 3000, Region::Band, 5);
    let plain = label_all(&problem, &states, &[], None).expect("labels");
    let viable = viability_all(&problem, &states, None, &search).expect("oracle");
    let mut extra = 0;
    for (p, v) in plain.iter().zip(&viable) {
        match p {
            Label::Feasible => assert_eq!(*v, Label::Feasible),
            Label::NotAdmissible => assert_eq!(*v, Label::NotAdmissible),
            Label::Infeasible => extra += usize::from(*v == Label::Feasible),
        }
    }
    // About a third of the band: states the plain QP drives into infeasibility
    // from which braking at once keeps every row satisfiable.
    let admissible = plain.iter().filter(|l| **l != Label::NotAdmissible).count();
    assert!(
        extra * 5 > admissible,
        "{extra} of {admissible} admissible states viable but not plain-feasible"
    );
}

#[test]
fn built_in_and_expression_acc_have_the_same_kernel() {
    let built_in = from_toml(ACC, "acc").expect("acc");
    let expr = from_toml(ACC_EXPR, "acc_expr").expect("acc_expr");
    let values: Vec<f64> = built_in.sample(2000, Region::Band, 9).expect("samples");
    let a = built_in.viability(&values, Some(80)).expect("built-in");
    let b = expr.viability(&values, Some(80)).expect("expression");
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    assert_eq!(differ, 0, "{differ} of {} labels differ", a.len());
    assert!(a.contains(&1) && a.contains(&-1) && a.contains(&0));
}

#[test]
fn any_system_kernel_contains_its_plain_feasible_states() {
    let s = from_toml(DOUBLE_INTEGRATOR, "double_integrator").expect("scenario");
    let values = s.sample(1500, Region::Band, 3).expect("samples");
    let plain = s.label(&values, None, None).expect("labels");
    let viable = s.viability(&values, None).expect("oracle");
    for (i, (p, v)) in plain.iter().zip(&viable).enumerate() {
        assert!(
            *p != 1 || *v == 1,
            "state {i}: plain-feasible but not viable"
        );
        assert_eq!(*p == 0, *v == 0, "state {i}: admissibility differs");
    }
}

/// ACC trained with `positives` on small counts, evaluated on 4,000 states.
fn small_acc_evaluation(positives: Positives) -> feasible::learn::Evaluation {
    let s = acc();
    let mut settings = s.learn_settings().expect("settings");
    settings.positives = positives;
    for c in &mut settings.schedule {
        c.rate_samples = 4000;
    }
    settings.test_samples = 4000;
    settings.generalization_samples = 1000;
    let model = s
        .train(None, 1, Some(settings), &|_, _, _| {})
        .expect("train");
    s.evaluate(&model.model, 4000, 2).expect("evaluate")
}

#[test]
fn viable_positives_learn_most_of_the_acc_kernel() {
    let e = small_acc_evaluation(Positives::Viable);
    let k = e.kernel_coverage.expect("ACC's inputs are a box");
    assert!(k.value >= 0.9, "kernel coverage {k:?}");
    assert!(e.coverage.value >= 0.95, "coverage {:?}", e.coverage);
    assert!(e.in_band_rate.value < 1e-3, "rate {:?}", e.in_band_rate);
    // The paper's labels on the same counts: the plain-feasible set only.
    let paper = small_acc_evaluation(Positives::ClosedLoop);
    let pk = paper.kernel_coverage.expect("box");
    assert!(
        pk.value + 0.2 < k.value,
        "paper labels {pk:?} against {k:?}"
    );
}

#[test]
fn label_viability_on_the_command_line() {
    let dir = tempfile::tempdir().expect("tempdir");
    let input = write(
        dir.path(),
        "states.csv",
        "v,z\n30,60\n30,100\n10,30\n20,10\n",
    );
    let out = run_in(
        dir.path(),
        &[
            "label",
            "acc",
            "--horizon",
            "80",
            "--viability",
            "--input",
            input.to_str().expect("path"),
        ],
        None,
    );
    // Too close at 30 m/s; far enough; slower than the lead; inside b < 0.
    assert_eq!(ok(&out, "label --viability"), "label\n-1\n1\n1\n0\n");
    let out = run_in(
        dir.path(),
        &[
            "label",
            "acc",
            "--horizon",
            "80",
            "--viability",
            "--constraint",
            "m.json",
        ],
        None,
    );
    fails(&out, &["--viability", "--constraint"], "both oracles");
    let bad = write(
        dir.path(),
        "bad.toml",
        &ACC.replace("[learning]", "[learning]\nviability = { segment = 0 }"),
    );
    let out = run_in(
        dir.path(),
        &[
            "label",
            bad.to_str().expect("path"),
            "--horizon",
            "80",
            "--viability",
            "--input",
            input.to_str().expect("path"),
        ],
        None,
    );
    fails(&out, &["learning.viability.segment"], "a zero segment");
}

/// `learn_settings` reports what `train` uses with the scenario's own
/// features: the oriented robot features at horizon 60 learn from viable
/// positives, weighed twice, at `eps = 1e-4`; at horizon 1 (robot-regular) the file's
/// settings are kept.
#[test]
fn robot_learn_settings_are_the_ones_train_uses() {
    let learn = |name: &str| {
        feasible::systems::load(name)
            .expect("a built-in scenario")
            .learn_settings()
            .expect("settings")
    };
    let irregular = learn("robot-irregular");
    assert_eq!(irregular.positives, Positives::Viable);
    assert_eq!(irregular.svm.positive_weight, 2.0);
    assert_eq!(irregular.eps, 1e-4);
    assert_eq!(learn("robot-regular").positives, Positives::ClosedLoop);
}

/// The loop stops only with a confident rate, at its last iteration, or with
/// nothing more to measure: an iteration that finds fewer than two infeasible
/// states (too few to fit) while its 95 % bound is above `eps` draws more
/// batches first. ACC with `p_H = 5`, replaced surfaces and `eps = 1e-4`,
/// seed 4, had stopped at iteration 2 on 1 infeasible of 7,297 admissible
/// states (bound 6.1e-4) and left 26 of 36,360 held-out states infeasible.
#[test]
fn training_stops_only_with_a_confident_rate() {
    use feasible::learn::feedback::{Combine, train};
    use feasible::learn::metrics::wilson_upper;
    let mut s = acc();
    s.p_h = Some(5.0);
    let mut settings = s.learning.clone().expect("acc.toml has [learning]");
    settings.combine = Combine::Replace;
    settings.eps = 1e-4;
    let problem = s.learning().expect("the ACC problem");
    let trained = train(&problem, &settings, 4, &|_, _, _| {}).expect("trains");
    let table = &trained.table;
    let last = table.last().expect("one row at least");
    let batch = settings.counts(last.iteration - 1).rate_samples;
    let confident =
        wilson_upper(last.infeasible, last.admissible, settings.confidence) < settings.eps;
    // Extra batches are sized to the bound's need, so an iteration that ran
    // out of them shows only as more states than its one batch.
    let measured_more = last.infeasible < 2 && last.sampled > batch;
    assert!(
        confident || measured_more || last.iteration == settings.max_iterations,
        "stopped without confidence: {last:?}"
    );
    // The case itself: iteration 2 measured beyond its one batch, and found
    // enough to fit a surface that the held-out states confirm.
    assert!(table.len() > 2, "{table:?}");
    assert!(
        table[1].sampled > settings.counts(1).rate_samples,
        "{:?}",
        table[1]
    );
    let held_out = trained.evaluation.in_band_rate;
    assert!(
        wilson_upper(held_out.count, held_out.of, 0.95) < 2.0 * settings.eps,
        "held-out {held_out:?}"
    );
}
