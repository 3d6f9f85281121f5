//! Expression-defined systems against their oracles: the ACC written as
//! expressions against the built-in `acc` (labels, training table, closed
//! loop), the double integrator's plain and learned outcomes, and the
//! messages of bad expressions.
use feasible::core::simulate::{ClosedLoop, Outcome};
use feasible::learn::problem::{Region, label_all_uncached, sample_many};
use feasible::learn::train;
use feasible::systems::acc::AccScenario;
use feasible::systems::expr::ExprScenario;

fn scenario(path: &str) -> ExprScenario {
    let text = std::fs::read_to_string(path).unwrap();
    ExprScenario::from_toml(&text, path).unwrap()
}

fn builtin_acc() -> AccScenario {
    AccScenario::from_toml(
        &std::fs::read_to_string("scenarios/acc.toml").unwrap(),
        "acc",
    )
    .unwrap()
}

/// 20,000 random `(v, z)` at horizon 80: the expression ACC labels every
/// state as the built-in does.
#[test]
fn acc_expr_labels_equal_the_builtin() {
    let acc = builtin_acc();
    let problem = acc.learning().unwrap();
    let states = sample_many(&problem, 20_000, Region::Band, 2026);
    let builtin: Vec<i8> = label_all_uncached(&problem, &states, &[], Some(80))
        .unwrap()
        .into_iter()
        .map(|l| l.as_i8())
        .collect();
    let expr = scenario("scenarios/acc_expr.toml");
    let values: Vec<f64> = states.iter().flatten().copied().collect();
    let labels = expr.ops.label(&values, Some(80), &[]).unwrap();
    let differ = labels.iter().zip(&builtin).filter(|(a, b)| a != b).count();
    assert_eq!(differ, 0, "{differ} of 20000 labels differ");
    // Both classes occur: the comparison is not between two constant vectors.
    assert!(builtin.contains(&1) && builtin.contains(&-1));
}

/// Training from one seed gives the same table and the same hypersurfaces,
/// and the learned closed loop keeps every QP feasible with `b >= 0`.
#[test]
fn acc_expr_trains_the_builtin_table() {
    let acc = builtin_acc();
    let settings = acc.learning.clone().unwrap_or_default();
    let trained = train(&acc.learning().unwrap(), &settings, 1, &|_, _, _| {}).unwrap();
    let expr = scenario("scenarios/acc_expr.toml");
    let model = expr.ops.train(&settings, 1, &|_, _, _| {}).unwrap();
    assert_eq!(model.table, trained.table);
    assert_eq!(model.hypersurfaces(), trained.final_surfaces());
    let plain = expr.ops.simulate(None, &ClosedLoop::default()).unwrap();
    assert_eq!(plain.outcome, Outcome::Infeasible, "{}", plain.summary);
    let run = expr
        .ops
        .simulate(Some(&model.hypersurfaces()), &ClosedLoop::default())
        .unwrap();
    assert_eq!(run.outcome, Outcome::Completed, "{}", run.summary);
    assert!(run.min_clearance >= 0.0, "{}", run.summary);
}

/// The double integrator: the plain QP turns infeasible in front of the
/// disk; with the learned row the run arrives without touching it.
#[test]
fn double_integrator_plain_infeasible_learned_arrives() {
    let di = scenario("scenarios/double_integrator.toml");
    let plain = di.ops.simulate(None, &ClosedLoop::default()).unwrap();
    assert_eq!(plain.outcome, Outcome::Infeasible, "{}", plain.summary);
    let settings = di.ops.learn_settings().clone();
    let model = di.ops.train(&settings, 1, &|_, _, _| {}).unwrap();
    let run = di
        .ops
        .simulate(Some(&model.hypersurfaces()), &ClosedLoop::default())
        .unwrap();
    assert_eq!(run.outcome, Outcome::Arrived, "{}", run.summary);
    assert!(run.min_clearance >= 0.0, "{}", run.summary);
}

/// Each bad input names its field (and, for an expression, the column).
#[test]
fn bad_expressions_name_the_field() {
    let base = std::fs::read_to_string("scenarios/double_integrator.toml").unwrap();
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "f = [\"vx\", \"vy\", \"0\", \"0\"]",
            "f = [\"vx\", \"vy +\", \"0\", \"0\"]",
            &["f[1]", "column"],
        ),
        (
            "f = [\"vx\", \"vy\", \"0\", \"0\"]",
            "f = [\"vx\", \"vz\", \"0\", \"0\"]",
            &["f[1]", "vz"],
        ),
        (
            "f = [\"vx\", \"vy\", \"0\", \"0\"]",
            "f = [\"vx\", \"vy\", \"0\"]",
            &["`f`", "one expression per state (4)"],
        ),
        (
            "[\"0\", \"1\"]]",
            "[\"0\"]]",
            &["g[3]", "one expression per control (2)"],
        ),
        (
            "f = [\"vx\", \"vy\", \"0\", \"0\"]",
            "f = [\"vx\", \"vy\", \"ln(px - 20)\", \"0\"]",
            &["f[2]", "finite"],
        ),
        (
            "b = \"(px - cx)^2 + (py - cy)^2 - r^2\"",
            "b = \"(ax - cx)^2 + (py - cy)^2 - r^2\"",
            &["barriers.disk.b", "ax"],
        ),
        (
            "b = \"(px - cx)^2 + (py - cy)^2 - r^2\"",
            "b = \"r - 1\"",
            &["barriers.disk.b", "relative degree"],
        ),
        (
            "gains = [3.0, 3.0]",
            "gains = [3.0]",
            &["barriers.disk.gains", "relative degree"],
        ),
        (
            "gains = [3.0, 3.0]",
            "gains = [3.0, -1.0]",
            &["barriers.disk.gains"],
        ),
        (
            "params = { cx = 5.0, cy = 0.0, r = 2.0 }",
            "params = { cx = 5.0, cy = 0.0 }",
            &["obstacles[0].params", "r"],
        ),
        (
            "params = { cx = 5.0, cy = 0.0, r = 2.0 }",
            "params = { cx = 5.0, cy = 0.0, r = 2.0, q = 1 }",
            &["obstacles[0].params.q"],
        ),
        (
            "type = \"disk\"",
            "type = \"dsik\"",
            &["obstacles[0].type", "disk"],
        ),
        (
            "states = [\"px\", \"py\", \"vx\", \"vy\"]",
            "states = [\"px\", \"py\", \"vx\", \"px\"]",
            &["states[3]", "already used"],
        ),
        ("horizon = 30", "horizon = 0", &["training.horizon"]),
        (
            "horizon = 30",
            "horizon = 30\nadmissible = [\"vx +\"]",
            &["training.admissible[0]", "column"],
        ),
        (
            "horizon = 30",
            "horizon = 30\nadmissible = [\"vx\", \"ax\"]",
            &["training.admissible[1]", "ax"],
        ),
        (
            "horizon = 30",
            "horizon = 30\nadmissible = [\"ln(px - 20)\"]",
            &["training.admissible[0]", "finite"],
        ),
        (
            "horizon = 30",
            "horizon = 30\nadmissible = [\"-1 - px^2\"]",
            &["training.admissible", "some state of the band"],
        ),
    ];
    for (from, to, needles) in cases {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let err = ExprScenario::from_toml(&text, "di.toml")
            .unwrap_err()
            .to_string();
        for n in *needles {
            assert!(err.contains(n), "{to}: `{err}` lacks `{n}`");
        }
    }
    // A CLF of position only never sees the acceleration.
    let text = base.replacen(
        "reference = [\"-0.5*(px - gx) - vx\", \"-0.5*(py - gy) - vy\"]",
        "clf = [{ V = \"(px - gx)^2 + (py - gy)^2\", rate = 1.0 }]",
        1,
    );
    let err = ExprScenario::from_toml(&text, "di.toml")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("clf[0].V") && err.contains("control term"),
        "{err}"
    );
}

/// The sample names are the states, and the labeller sees what the file says.
#[test]
fn expr_samples_are_the_states() {
    let di = scenario("scenarios/double_integrator.toml");
    assert_eq!(di.ops.sample_names(), ["px", "py", "vx", "vy"]);
    // Inside the disk: not admissible (0); at rest beyond the disk, where the
    // reference leads away from it: feasible (1);
    // 1.5 m in front of the disk at 2.5 m/s toward it (admissible: psi_1 =
    // b' + 3 b = 7.25 >= 0), where braking takes 3.1 m: infeasible (-1).
    let labels = di
        .ops
        .label(
            &[5.0, 0.5, 0.0, 0.0, 9.5, 3.5, 0.0, 0.0, 1.5, 0.0, 2.5, 0.0],
            None,
            &[],
        )
        .unwrap();
    assert_eq!(labels, [0, 1, -1]);
}

/// `training.admissible`: a state that fails a condition is labelled 0, every
/// other state as without the condition.
#[test]
fn admissibility_conditions_label_zero() {
    let base = std::fs::read_to_string("scenarios/double_integrator.toml").unwrap();
    let plain = scenario("scenarios/double_integrator.toml");
    let text = base.replacen("horizon = 30", "horizon = 30\nadmissible = [\"vx + 1\"]", 1);
    let with = ExprScenario::from_toml(&text, "di.toml").unwrap();
    let mut values = Vec::new();
    for k in 0..400 {
        let s = k as f64;
        // A spread of states in the band: vx from -2.5 to 2.5.
        values.extend([
            (s * 0.37) % 10.0,
            (s * 0.53) % 8.0 - 4.0,
            (s * 0.0125) - 2.5,
            (s * 0.29) % 5.0 - 2.5,
        ]);
    }
    let a = plain.ops.label(&values, None, &[]).unwrap();
    let b = with.ops.label(&values, None, &[]).unwrap();
    let mut failed = 0;
    for (k, (la, lb)) in a.iter().zip(&b).enumerate() {
        if values[4 * k + 2] + 1.0 < 0.0 {
            assert_eq!(*lb, 0, "state {k}");
            failed += 1;
        } else {
            assert_eq!(la, lb, "state {k}");
        }
    }
    assert!(failed > 100 && a.iter().filter(|&&l| l != 0).count() > 100);
}
