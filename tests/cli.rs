//! End-to-end tests of the `feasible` binary: every subcommand on good and bad
//! input. Bad input must exit non-zero, name the field or flag on stderr, never
//! panic, and never replace an existing good output file.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::OnceLock;

#[path = "common/binary.rs"]
mod binary;
use binary::{bin, fails, ok, run_in, text, write};

const REGULAR: &str = include_str!("../scenarios/robot-regular.toml");
const GOOD_SENTINEL: &str = "t,x,y,theta,v,u1,u2,status,active\n0,1,2,3,4,5,6,ok,\n";

/// The built-in regular scenario with the first `from` replaced by `to`.
fn mutated(from: &str, to: &str) -> String {
    assert!(
        REGULAR.contains(from),
        "`{from}` is not in robot-regular.toml"
    );
    REGULAR.replacen(from, to, 1)
}

/// A model trained once for all tests of this file (`train robot-regular`).
fn model() -> &'static Path {
    static MODEL: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = MODEL.get_or_init(|| {
        let dir = tempfile::tempdir().expect("tempdir");
        let out = run_in(
            dir.path(),
            &[
                "train",
                "robot-regular",
                "--features",
                "paper",
                "--out",
                "model.json",
                "--threads",
                "2",
            ],
            None,
        );
        let stdout = ok(&out, "train robot-regular");
        assert!(stdout.contains("model written to model.json"), "{stdout}");
        let path = dir.path().join("model.json");
        (dir, path)
    });
    path
}

fn model_arg() -> String {
    model().display().to_string()
}

// ---------------------------------------------------------------- good input

#[test]
fn simulate_regular_is_infeasible_near_obstacle_a() {
    let dir = tempfile::tempdir().unwrap();
    let stdout = ok(
        &run_in(
            dir.path(),
            &["simulate", "robot-regular", "--controller", "paper"],
            None,
        ),
        "simulate",
    );
    assert!(stdout.contains("QP infeasible at t ="), "{stdout}");
    assert!(stdout.contains("did not arrive"), "{stdout}");
    // The default folder is `simulation`, not `reproduce`'s `out`.
    let csv = std::fs::read_to_string(dir.path().join("simulation/trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("t,x,y,theta,v,u1,u2,status,active,binding")
    );
    let last: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    assert_eq!(last.len(), 10, "{last:?}");
    assert_eq!(last[7], "infeasible");
    assert_eq!(
        (last[5], last[6]),
        ("", ""),
        "no control on the infeasible step"
    );
    // Stopped before the destination (40, 35), near obstacle A at (32, 25) (safe radius 7).
    let (x, y): (f64, f64) = (last[1].parse().unwrap(), last[2].parse().unwrap());
    assert!((x - 40.0).hypot(y - 35.0) > 5.0, "({x}, {y})");
    assert!((x - 32.0).hypot(y - 25.0) < 12.0, "({x}, {y}) not near A");
    assert!(
        last[8].split(';').any(|a| a == "0"),
        "A (index 0) active: {last:?}"
    );
    for l in csv.lines().skip(1) {
        assert!(
            !l.to_lowercase().contains("nan") && !l.contains("inf,"),
            "{l}"
        );
    }
    for f in ["trajectory.svg", "controls.svg"] {
        assert!(dir.path().join("simulation").join(f).exists(), "{f}");
    }
}

#[test]
fn simulate_relaxed_bounds_is_feasible_to_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let out = run_in(
        dir.path(),
        &["simulate", "robot-regular", "--relax-bounds", "--out", "r"],
        None,
    );
    let stdout = ok(&out, "simulate --relax-bounds");
    assert!(stdout.contains("feasible to the end"), "{stdout}");
    let csv = std::fs::read_to_string(dir.path().join("r/trajectory.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    // Every step applied a control; the final row at t_f has none and says so.
    let (last, steps) = rows.split_last().unwrap();
    assert!(steps.iter().all(|l| l.split(',').nth(7) == Some("ok")));
    // ... and carries the outcome.
    assert_eq!(last.split(',').nth(7), Some("arrived"), "{last}");
}

/// The shipped robot-irregular file is the heading CLF of docs/method.md
/// section 4 (the plain QP falls into the junction); `--detour-clearance 10` turns the detour tie-break on, and a negative
/// or non-finite clearance is refused with the field named.
#[test]
fn detour_clearance_flag() {
    let dir = tempfile::tempdir().unwrap();
    let on = ok(
        &run_in(
            dir.path(),
            &[
                "simulate",
                "robot-irregular",
                "--controller",
                "paper",
                "--detour-clearance",
                "10",
                "--out",
                "on",
            ],
            None,
        ),
        "detour on",
    );
    assert!(on.contains("arrived at"), "{on}");
    let off = ok(
        &run_in(
            dir.path(),
            &[
                "simulate",
                "robot-irregular",
                "--controller",
                "paper",
                "--out",
                "off",
            ],
            None,
        ),
        "detour off",
    );
    assert!(off.contains("QP infeasible"), "{off}");
    // The default closed loop has the tie-break at v_max / u1_max = 10 m: the
    // same run as `on`, less the paper's loop's one QP per step.
    let ours = ok(
        &run_in(
            dir.path(),
            &["simulate", "robot-irregular", "--out", "ours"],
            None,
        ),
        "default controller",
    );
    assert!(ours.contains("arrived at"), "{ours}");
    fails(
        &run_in(
            dir.path(),
            &["simulate", "robot-irregular", "--controller", "fast"],
            None,
        ),
        &["unknown controller `fast`", "`default` or `paper`"],
        "--controller fast",
    );
    for bad in ["--detour-clearance=-1", "--detour-clearance=nan"] {
        fails(
            &run_in(dir.path(), &["simulate", "robot-irregular", bad], None),
            &["closed_loop.detour_clearance"],
            bad,
        );
    }
}

#[test]
fn simulate_irregular_and_a_user_file() {
    let dir = tempfile::tempdir().unwrap();
    ok(
        &run_in(
            dir.path(),
            &["simulate", "robot-irregular", "--out", "i"],
            None,
        ),
        "irregular",
    );
    let p = write(dir.path(), "mine.toml", REGULAR);
    let out = run_in(
        dir.path(),
        &[
            "simulate",
            p.to_str().unwrap(),
            "--destination",
            "10,5",
            "--out",
            "u",
        ],
        None,
    );
    ok(&out, "user file with --destination");
}

#[test]
fn label_via_stdin_and_input_agree() {
    let dir = tempfile::tempdir().unwrap();
    let csv = "dx,dy,theta,v\n-9,0,0,1\n-7.5,0,0,2\n0,-20,1.57,1\n";
    let a = ok(
        &run_in(
            dir.path(),
            &["label", "robot-regular", "--horizon", "1"],
            Some(csv),
        ),
        "label stdin",
    );
    let p = write(dir.path(), "states.csv", csv);
    let b = ok(
        &run_in(
            dir.path(),
            &[
                "label",
                "robot-regular",
                "--horizon",
                "1",
                "--input",
                p.to_str().unwrap(),
            ],
            None,
        ),
        "label --input",
    );
    assert_eq!(a, b);
    let labels: Vec<&str> = a.lines().collect();
    assert_eq!(labels[0], "label");
    assert_eq!(labels.len(), 4, "{a}");
    assert!(
        labels[1..].iter().all(|l| ["1", "-1", "0"].contains(l)),
        "{a}"
    );
    // Far from the obstacle at moderate speed the QP is feasible.
    assert_eq!(labels[3], "1", "{a}");
}

/// `--shard K/N`: the shards' outputs in order, less their repeated
/// headers, are the output of the whole input; every shard has the header.
#[test]
fn label_shards_concatenate_to_the_whole() {
    let dir = tempfile::tempdir().unwrap();
    let mut csv = String::from("dx,dy,theta,v\n");
    // Around the disk at (-4.5, 4.5) of the type, heading roughly at it.
    for i in 0..23 {
        let a = f64::from(i) * 0.27;
        let r = 7.5 + f64::from(i % 5) * 0.8;
        csv.push_str(&format!(
            "{},{},{},{}\n",
            -4.5 + r * a.cos(),
            4.5 + r * a.sin(),
            a + std::f64::consts::PI - 0.3 * f64::from(i % 3),
            0.3 + 0.08 * f64::from(i)
        ));
    }
    let input = write(dir.path(), "states.csv", &csv);
    let label = |shard: Option<&str>| {
        let mut args = vec![
            "label",
            "robot-irregular",
            "--horizon",
            "60",
            "--input",
            input.to_str().unwrap(),
        ];
        if let Some(s) = shard {
            args.extend(["--shard", s]);
        }
        ok(&run_in(dir.path(), &args, None), "label --shard")
    };
    let whole = label(None);
    assert_eq!(whole.lines().count(), 24, "{whole}");
    for n in [1, 2, 3, 30] {
        let mut joined = String::from("label\n");
        for k in 1..=n {
            let part = label(Some(&format!("{k}/{n}")));
            let (header, rows) = part.split_once('\n').unwrap();
            assert_eq!(header, "label", "shard {k}/{n}");
            // Contiguous shards whose sizes differ by one at most.
            let count = rows.lines().count();
            assert!(count == 23 / n || count == 23 / n + 1, "{k}/{n}: {count}");
            joined.push_str(rows);
        }
        assert_eq!(joined, whole, "{n} shards");
    }
    // Both classes occur, so the comparison is not between constant columns.
    assert!(
        whole.lines().any(|l| l == "1") && whole.lines().any(|l| l == "-1"),
        "{whole}"
    );
}

#[test]
fn train_evaluate_and_simulate_with_the_constraint() {
    let model = model_arg();
    let json = std::fs::read_to_string(&model).unwrap();
    assert!(json.contains("\"format\": \"feasible-model/1\""));
    let dir = tempfile::tempdir().unwrap();
    let eval = ok(
        &run_in(
            dir.path(),
            &[
                "evaluate",
                "robot-regular",
                "--constraint",
                &model,
                "--samples",
                "2000",
            ],
            None,
        ),
        "evaluate",
    );
    assert!(eval.contains("in-band infeasibility rate"), "{eval}");
    let out = run_in(
        dir.path(),
        &[
            "simulate",
            "robot-regular",
            "--constraint",
            &model,
            "--all-destinations",
        ],
        None,
    );
    let stdout = ok(&out, "simulate --constraint --all-destinations");
    assert!(
        stdout.contains("cases feasible, clear and arrived"),
        "{stdout}"
    );
    let outcomes = std::fs::read_to_string(dir.path().join("simulation/outcomes.csv")).unwrap();
    assert_eq!(outcomes.lines().count(), 9, "{outcomes}");
    for c in ["a", "b", "c", "d", "e", "f", "g", "h"] {
        let t = std::fs::read_to_string(dir.path().join(format!("simulation/trajectory_{c}.csv")))
            .unwrap();
        assert!(!t.contains("NaN"), "case {c}");
    }
    let labelled = ok(
        &run_in(
            dir.path(),
            &[
                "label",
                "robot-regular",
                "--horizon",
                "1",
                "--constraint",
                &model,
            ],
            Some("dx,dy,theta,v\n0,-20,1.57,1\n"),
        ),
        "label --constraint",
    );
    assert_eq!(labelled.lines().count(), 2, "{labelled}");
}

// ----------------------------------------------------------------- bad input

/// `simulate` on a scenario file edited by `(from, to)` fails naming `needles`.
fn simulate_bad_scenario(from: &str, to: &str, needles: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "bad.toml", &mutated(from, to));
    let out = run_in(dir.path(), &["simulate", p.to_str().unwrap()], None);
    let stderr = fails(&out, needles, &format!("{from} -> {to}"));
    assert!(stderr.contains("bad.toml"), "file not named: {stderr}");
    assert!(
        !dir.path().join("simulation").exists(),
        "a failed run created output"
    );
    stderr
}

#[test]
fn bad_scenario_values_name_file_and_field() {
    let cases: &[(&str, &str, &[&str])] = &[
        ("dt = 0.1", "dt = -0.1", &["`dt`", "positive"]),
        ("dt = 0.1", "dt = 0.0", &["`dt`", "positive"]),
        ("dt = 0.1", "dt = nan", &["`dt`", "finite"]),
        ("dt = 0.1", "dt = 1e-300", &["`t_f`", "steps"]),
        ("t_f = 70.0", "t_f = inf", &["`t_f`", "finite"]),
        ("t_f = 70.0", "t_f = 0.01", &["`t_f`", "t_f >= dt"]),
        (
            "start = [0.0, 0.0, 0.0, 1.0]",
            "start = [0.0, -inf, 0.0, 1.0]",
            &["start[1]", "finite"],
        ),
        (
            "start = [0.0, 0.0, 0.0, 1.0]",
            "start = [0.0, 0.0, 0.0, -1.0]",
            &["start[3]", "limits.v_min"],
        ),
        (
            "destination = [40.0, 35.0]",
            "destination = [40.0, 1e300]",
            &["destination[1]", "magnitude"],
        ),
        (
            "arrival_radius = 1.0",
            "arrival_radius = -1.0",
            &["arrival_radius", "positive"],
        ),
        (
            "u1_max = 0.2 ",
            "u1_max = -0.2 ",
            &["limits.u1_max", "positive"],
        ),
        (
            "u2_max = 0.5 ",
            "u2_max = nan ",
            &["limits.u2_max", "finite"],
        ),
        ("v_min = 0.0", "v_min = -1.0", &["limits.v_min", ">= 0"]),
        (
            "v_min = 0.0",
            "v_min = 3.0",
            &["limits.v_min", "below limits.v_max"],
        ),
        ("p1 = 2.0", "p1 = 0.0", &["gains.p1", "positive"]),
        ("p_h = 1.0", "p_h = -inf", &["gains.p_h"]),
        (
            "half_angle = 1.04719755119659",
            "half_angle = 4.0 #",
            &["sensor.half_angle", "pi"],
        ),
        ("range = 7.0", "range = 0.0", &["sensor.range", "positive"]),
        (
            "range_jitter = 0.5 ",
            "range_jitter = 8.0 ",
            &["sensor.range_jitter", "below sensor.range"],
        ),
        ("margin = 1.0 ", "margin = -1.0 ", &["sensor.margin"]),
        (
            "radius = 7.0 }]",
            "radius = 0.0 }]",
            &["types[0].disks[0].radius", "positive"],
        ),
        (
            "radius = 7.0 }]",
            "radius = -7.0 }]",
            &["types[0].disks[0].radius"],
        ),
        (
            "radius = 7.0 }]",
            "radius = 0.5 }]",
            &["types[0].disks[0].radius", "sensor.margin"],
        ),
        (
            "offset = [0.0, 0.0]",
            "offset = [nan, 0.0]",
            &["types[0].disks[0].offset[0]"],
        ),
        (
            "disks = [{ offset = [0.0, 0.0], radius = 7.0 }]",
            "disks = []",
            &["types[0].disks", "at least one disk"],
        ),
        (
            "at = [32.0, 25.0]",
            "at = [32.0, inf]",
            &["obstacles[0].at[1]", "finite"],
        ),
        (
            "type = \"circle\"\nat = [32.0",
            "type = \"square\"\nat = [32.0",
            &["obstacles[0].type", "declared type"],
        ),
        ("name = \"a\"", "name = \"../x\"", &["cases[0].name"]),
        ("name = \"b\"", "name = \"a\"", &["cases[1].name", "unique"]),
        (
            "destination = [45.0, 25.0]",
            "destination = [45.0, nan]",
            &["cases[1].destination[1]"],
        ),
        (
            "band = [7.0, 13.0]",
            "band = [13.0, 7.0]",
            &["training.band", "low <= high"],
        ),
        (
            "band = [7.0, 13.0]",
            "band = [-7.0, 13.0]",
            &["training.band[0]", ">= 0"],
        ),
        (
            "speed = [0.0, 2.0]",
            "speed = [-1.0, 2.0]",
            &["training.speed[0]"],
        ),
        ("horizon = 1", "horizon = 0", &["training.horizon"]),
        (
            "[training]\ntype = \"circle\"",
            "[training]\ntype = \"oval\"",
            &["training.type"],
        ),
    ];
    for (from, to, needles) in cases {
        simulate_bad_scenario(from, to, needles);
    }
}

#[test]
fn toml_errors_carry_the_line() {
    // Unknown key at the top level, inside a table, and inside a type.
    let s = simulate_bad_scenario(
        "arrival_radius = 1.0",
        "arrival_radius = 1.0\nbogus = 1",
        &["bogus", "line 11"],
    );
    assert!(s.contains("unknown field"), "{s}");
    simulate_bad_scenario(
        "v_max = 2.0",
        "v_max = 2.0\nv_mid = 1.0",
        &["v_mid", "line 17"],
    );
    simulate_bad_scenario(
        "radius = 7.0 }]",
        "radius = 7.0, colour = 1 }]",
        &["colour", "line 34"],
    );
    // Syntax error, wrong type, wrong length, missing field, duplicate key.
    simulate_bad_scenario("dt = 0.1", "dt = = 0.1", &["line 6"]);
    simulate_bad_scenario("dt = 0.1", "dt = \"fast\"", &["line 6", "f64"]);
    simulate_bad_scenario(
        "start = [0.0, 0.0, 0.0, 1.0]",
        "start = [0.0, 0.0, 0.0]",
        &["line 8", "length"],
    );
    simulate_bad_scenario("arrival_radius = 1.0\n", "", &["arrival_radius", "missing"]);
    simulate_bad_scenario("dt = 0.1", "dt = 0.1\ndt = 0.2", &["line 7", "duplicate"]);
}

#[test]
fn unknown_scenario_name_lists_builtins() {
    let dir = tempfile::tempdir().unwrap();
    for sub in [
        &["simulate", "robot-regulr"][..],
        &["label", "robot-regulr", "--horizon", "1"],
        &["train", "robot-regulr"],
    ] {
        let out = run_in(dir.path(), sub, Some("dx,dy,theta,v\n"));
        fails(
            &out,
            &[
                "unknown scenario 'robot-regulr'",
                "robot-regular, robot-irregular",
            ],
            sub[0],
        );
    }
    let out = run_in(
        dir.path(),
        &["evaluate", "robot-regulr", "--constraint", &model_arg()],
        None,
    );
    fails(&out, &["unknown scenario 'robot-regulr'"], "evaluate");
}

#[test]
fn bad_flags_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let model = model_arg();
    let stdin = Some("dx,dy,theta,v\n0,-20,0,1\n");
    let cases: &[(&[&str], &[&str])] = &[
        (
            &["label", "robot-regular", "--horizon", "0"],
            &["--horizon", "1..=1000000"],
        ),
        (
            &["label", "robot-regular", "--horizon", "-1"],
            &["--horizon"],
        ),
        (
            &["label", "robot-regular", "--horizon", "2000000"],
            &["--horizon"],
        ),
        (&["label", "robot-regular"], &["--horizon"]),
        (
            &["label", "robot-regular", "--horizon", "1", "--shard", "0/2"],
            &["--shard", "K = 0", "1 <= K <= N"],
        ),
        (
            &["label", "robot-regular", "--horizon", "1", "--shard", "3/2"],
            &["--shard", "K = 3"],
        ),
        (
            &["label", "robot-regular", "--horizon", "1", "--shard", "a/b"],
            &["--shard", "`a` is not a whole number"],
        ),
        (
            &["label", "robot-regular", "--horizon", "1", "--shard", "1/0"],
            &["--shard", "N = 0"],
        ),
        (
            &["label", "robot-regular", "--horizon", "1", "--shard", "2"],
            &["--shard", "K/N"],
        ),
        (
            &["train", "robot-regular", "--threads", "0"],
            &["--threads", "1..=1024"],
        ),
        (
            &["train", "robot-regular", "--threads", "x"],
            &["--threads"],
        ),
        (&["train", "robot-regular", "--seed", "-3"], &["-3"]),
        (
            &["simulate", "robot-regular", "--destination", "1"],
            &["--destination", "X,Y"],
        ),
        (
            &["simulate", "robot-regular", "--destination", "1,2,3"],
            &["--destination", "X,Y"],
        ),
        (
            &["simulate", "robot-regular", "--destination", "a,2"],
            &["--destination", "not a number"],
        ),
        (
            &["simulate", "robot-regular", "--destination", "nan,2"],
            &["--destination", "not finite"],
        ),
        (
            &["simulate", "robot-regular", "--destination", "1,inf"],
            &["--destination", "not finite"],
        ),
        (
            &[
                "simulate",
                "robot-regular",
                "--destination",
                "1,2",
                "--all-destinations",
            ],
            &["--all-destinations"],
        ),
        (&["simulate", "robot-regular", "--seed", "x"], &["--seed"]),
        (&["simulate", "robot-regular", "--bogus"], &["--bogus"]),
        (
            &[
                "evaluate",
                "robot-regular",
                "--constraint",
                &model,
                "--samples",
                "0",
            ],
            &["--samples"],
        ),
        (&["evaluate", "robot-regular"], &["--constraint"]),
        (&["frobnicate"], &["frobnicate"]),
        (
            &["train", "robot-regular", "--features", "bogus"],
            &["--features", "bogus"],
        ),
        (&["reproduce", "--sensor-seeds", "x"], &["--sensor-seeds"]),
        (&["reproduce", "--sensor-seeds="], &["--sensor-seeds"]),
        (
            &["reproduce", "--quick", "--out", "/dev/null/x"],
            &["/dev/null/x"],
        ),
        (&["bench", "--bogus"], &["--bogus"]),
    ];
    for (args, needles) in cases {
        fails(&run_in(dir.path(), args, stdin), needles, &args.join(" "));
    }
}

#[test]
fn failed_runs_keep_existing_outputs() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("simulation")).unwrap();
    let traj = write(
        &dir.path().join("simulation"),
        "trajectory.csv",
        GOOD_SENTINEL,
    );
    let model_out = write(dir.path(), "model.json", "{\"good\": true}");
    let bad = write(dir.path(), "bad.toml", &mutated("dt = 0.1", "dt = -1.0"));
    let bad_model = write(dir.path(), "bad.json", "{");
    let runs: &[&[&str]] = &[
        &["simulate", "robot-regular", "--destination", "nan,1"],
        &["simulate", bad.to_str().unwrap()],
        &[
            "simulate",
            "robot-regular",
            "--constraint",
            bad_model.to_str().unwrap(),
        ],
        &["simulate", "robot-regular", "--constraint", "missing.json"],
        &[
            "simulate",
            "robot-regular",
            "--all-destinations",
            "--destination",
            "1,1",
        ],
        &[
            "train",
            "robot-regular",
            "--threads",
            "0",
            "--out",
            "model.json",
        ],
        &["train", bad.to_str().unwrap(), "--out", "model.json"],
    ];
    for args in runs {
        fails(&run_in(dir.path(), args, None), &[], &args.join(" "));
        assert_eq!(
            std::fs::read_to_string(&traj).unwrap(),
            GOOD_SENTINEL,
            "{args:?} replaced trajectory.csv"
        );
        assert_eq!(
            std::fs::read_to_string(&model_out).unwrap(),
            "{\"good\": true}",
            "{args:?} replaced model.json"
        );
    }
    // No temporary files left behind either.
    let names: Vec<String> = std::fs::read_dir(dir.path().join("simulation"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["trajectory.csv"]);
}

#[test]
fn bad_csv_input_names_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &[&str])] = &[
        ("", &["<stdin>", "line 1", "empty input"]),
        ("\n\n  \n", &["<stdin>", "empty input"]),
        ("dx,dy,theta\n1,2,3\n", &["line 1", "missing column(s) `v`"]),
        (
            "dx,dy,heading,v\n1,2,3,4\n",
            &["missing column(s) `theta`", "unknown column(s) `heading`"],
        ),
        (
            "dx,dy,theta,v\n1,2,3,4\n1,2,3\n",
            &["line 3", "3 fields, expected 4"],
        ),
        ("dx,dy,theta,v\n1,2,3,4,5\n", &["line 2", "5 fields"]),
        (
            "dx,dy,theta,v\n1,x,3,4\n",
            &["line 2", "column `dy`", "not a number"],
        ),
        (
            "dx,dy,theta,v\n1,2,NaN,4\n",
            &["line 2", "column `theta`", "not finite"],
        ),
        (
            "dx,dy,theta,v\n1,2,3,inf\n",
            &["line 2", "column `v`", "not finite"],
        ),
        (
            "dx,dy,theta,v\n1,2,3,1e999\n",
            &["line 2", "column `v`", "not finite"],
        ),
        ("\u{0}\u{1}garbage", &["line 1", "header"]),
    ];
    for (input, needles) in cases {
        let out = run_in(
            dir.path(),
            &["label", "robot-regular", "--horizon", "1"],
            Some(input),
        );
        fails(&out, needles, &format!("{input:?}"));
        let p = write(dir.path(), "in.csv", input);
        let out = run_in(
            dir.path(),
            &[
                "label",
                "robot-regular",
                "--horizon",
                "1",
                "--input",
                p.to_str().unwrap(),
            ],
            None,
        );
        fails(&out, &["in.csv"], &format!("--input {input:?}"));
    }
    let out = run_in(
        dir.path(),
        &[
            "label",
            "robot-regular",
            "--horizon",
            "1",
            "--input",
            "nope.csv",
        ],
        None,
    );
    fails(&out, &["nope.csv"], "missing --input");
    // A UTF-8 byte-order mark before the header is accepted.
    ok(
        &run_in(
            dir.path(),
            &["label", "robot-regular", "--horizon", "1"],
            Some("\u{feff}dx,dy,theta,v\n0,-20,0,1\n"),
        ),
        "BOM",
    );
}

#[test]
fn scenario_without_training_cannot_label_or_train() {
    let dir = tempfile::tempdir().unwrap();
    let cut = REGULAR.find("[training]").unwrap();
    let p = write(dir.path(), "plain.toml", &REGULAR[..cut]);
    let p = p.to_str().unwrap();
    ok(
        &run_in(dir.path(), &["simulate", p], None),
        "simulate without [training]",
    );
    fails(
        &run_in(
            dir.path(),
            &["label", p, "--horizon", "1"],
            Some("dx,dy,theta,v\n"),
        ),
        &["plain.toml", "training"],
        "label",
    );
    fails(
        &run_in(dir.path(), &["train", p], None),
        &["plain.toml", "training"],
        "train",
    );
    fails(
        &run_in(
            dir.path(),
            &["evaluate", p, "--constraint", &model_arg()],
            None,
        ),
        &["plain.toml", "training"],
        "evaluate",
    );
}

#[test]
fn bad_model_files_name_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(model()).unwrap();
    let edited = |from: &str, to: &str| {
        assert!(good.contains(from), "{from}");
        good.replacen(from, to, 1)
    };
    let cases: Vec<(String, &[&str])> = vec![
        (String::new(), &["EOF"]),
        ("{".into(), &["line 1"]),
        ("[1, 2]".into(), &["line 1"]),
        (
            edited(
                "\"format\": \"feasible-model/1\"",
                "\"format\": \"feasible-model/9\"",
            ),
            &["field `format`"],
        ),
        (edited("\"dx\"", "\"x\""), &["field `features`"]),
        (
            edited("\"kind\": \"poly2\"", "\"kind\": \"rbf\""),
            &["field `kernel.kind`"],
        ),
        (
            edited("\"horizon\": 1", "\"horizon\": 0"),
            &["field `horizon`"],
        ),
        (
            edited("\"radius\": 7.0", "\"radius\": -7.0"),
            &["field `type.disks[0].radius`"],
        ),
        (
            edited("\"format\"", "\"extra\": 1, \"format\""),
            &["unknown field `extra`", "line"],
        ),
        (edited("\"p_h\": 1.0", "\"p_h\": 0.0"), &["p_h"]),
        (edited("\"p_h\": 1.0", "\"p_h\": 1e999"), &["line"]),
        (edited("\"horizon\": 1", "\"horizon\": -1"), &["line"]),
    ];
    for (k, (json, needles)) in cases.iter().enumerate() {
        let name = format!("bad{k}.json");
        let p = write(dir.path(), &name, json);
        let out = run_in(
            dir.path(),
            &[
                "simulate",
                "robot-regular",
                "--constraint",
                p.to_str().unwrap(),
            ],
            None,
        );
        let stderr = fails(&out, needles, &format!("model case {k}"));
        assert!(stderr.contains(&name), "{stderr}");
        let out = run_in(
            dir.path(),
            &[
                "evaluate",
                "robot-regular",
                "--constraint",
                p.to_str().unwrap(),
            ],
            None,
        );
        fails(&out, needles, &format!("evaluate model case {k}"));
    }
    // A model of the circle type does not fit the irregular scenario's pair type.
    let out = run_in(
        dir.path(),
        &["simulate", "robot-irregular", "--constraint", &model_arg()],
        None,
    );
    fails(
        &out,
        &["model.json", "field `type`", "robot-irregular"],
        "type mismatch",
    );
    let out = run_in(
        dir.path(),
        &[
            "label",
            "robot-irregular",
            "--horizon",
            "1",
            "--constraint",
            &model_arg(),
        ],
        Some("dx,dy,theta,v\n"),
    );
    fails(
        &out,
        &["model.json", "field `type`"],
        "type mismatch in label",
    );
}

#[test]
fn robot_at_an_obstacle_centre_is_a_reported_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "centre.toml",
        &mutated(
            "start = [0.0, 0.0, 0.0, 1.0]",
            "start = [32.0, 25.0, 0.0, 1.0]",
        ),
    );
    // The scenario is refused before anything runs (the run-time check of the
    // row at the centre is tested on the library, tests/robust.rs).
    let out = run_in(dir.path(), &["simulate", p.to_str().unwrap()], None);
    fails(
        &out,
        &["centre.toml", "`start`", "inside the physical disk", "`A`"],
        "robot at centre",
    );
    let stderr = text(&out.stderr);
    assert_eq!(
        stderr.matches("safe disk").count(),
        1,
        "cause printed twice: {stderr}"
    );
}

// --------------------------------------------------------------- determinism

#[test]
fn same_seed_gives_identical_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let sim = |out: &str, seed: &str| {
        ok(
            &run_in(
                dir.path(),
                &["simulate", "robot-irregular", "--seed", seed, "--out", out],
                None,
            ),
            "simulate",
        );
        std::fs::read(dir.path().join(out).join("trajectory.csv")).unwrap()
    };
    assert_eq!(
        sim("a", "5"),
        sim("b", "5"),
        "trajectory.csv differs for one seed"
    );
    let train = |threads: &str| {
        let name = format!("m{threads}.json");
        let out = run_in(
            dir.path(),
            &[
                "train",
                "robot-regular",
                "--seed",
                "3",
                "--threads",
                threads,
                "--out",
                &name,
            ],
            None,
        );
        ok(&out, "train");
        std::fs::read(dir.path().join(name)).unwrap()
    };
    assert!(train("1") == train("2"), "model JSON depends on --threads");
    let states = "dx,dy,theta,v\n-9,0,0,1\n-7.5,0,0,2\n0,-20,1.57,1\n-8,3,-0.5,1.5\n5,8,2,0\n";
    let label = |threads_env: &str| {
        let mut cmd = bin();
        cmd.current_dir(dir.path())
            .args(["label", "robot-irregular", "--horizon", "20"])
            .env("RAYON_NUM_THREADS", threads_env)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut child = cmd.spawn().unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(states.as_bytes())
            .unwrap();
        let out = child.wait_with_output().unwrap();
        ok(&out, "label");
        out.stdout
    };
    assert_eq!(label("1"), label("2"));
}
