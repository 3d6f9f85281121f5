//! `feasible montecarlo --json`: one JSON object, one entry per controller.
#[path = "common/binary.rs"]
mod binary;
use binary::bin as feasible;

#[test]
fn json_has_one_entry_per_controller() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    let train = feasible()
        .args(["train", "robot-regular", "--features", "polar", "--out"])
        .arg(&model)
        .output()
        .unwrap();
    assert!(
        train.status.success(),
        "{}",
        String::from_utf8_lossy(&train.stderr)
    );
    let out_dir = dir.path().join("mc");
    let run = |threads: &str| {
        let out = feasible()
            .args([
                "montecarlo",
                "robot-regular",
                "--episodes",
                "12",
                "--seed",
                "3",
            ])
            .args([
                "--json",
                "--grid-samples",
                "500",
                "--threads",
                threads,
                "--constraint",
            ])
            .arg(&model)
            .arg("--out")
            .arg(&out_dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let stdout = run("1");
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let obj = v.as_object().unwrap();
    assert_eq!(obj.len(), 1);
    let controllers = obj["controllers"].as_array().unwrap();
    assert!(controllers.len() >= 3);
    let keys = [
        "name",
        "episodes",
        "infeasible",
        "collisions",
        "stalled",
        "arrived",
        "mean_arrival_time",
        "mean_min_clearance",
        "worst_min_clearance",
    ];
    for c in controllers {
        let c = c.as_object().unwrap();
        assert_eq!(c.len(), keys.len(), "{c:?}");
        for k in keys {
            assert!(c.contains_key(k), "{k} missing in {c:?}");
        }
        assert_eq!(c["episodes"], 12);
        for k in ["infeasible", "collisions", "stalled", "arrived"] {
            assert!(c[k].as_u64().unwrap() <= 12);
        }
    }
    let names: Vec<&str> = controllers
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert!(names.iter().any(|n| n.contains("learned")), "{names:?}");
    assert!(names.contains(&"plain"));
    let csv = std::fs::read_to_string(out_dir.join("episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 12 * controllers.len());
    let svg = std::fs::read_to_string(out_dir.join("montecarlo.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // Same result on two threads.
    assert_eq!(run("2"), stdout);
}

#[test]
fn bad_arguments_are_errors() {
    for args in [
        &["montecarlo", "robot-regular", "--episodes", "0"][..],
        &["montecarlo", "no-such-scenario", "--episodes", "2"][..],
        &[
            "montecarlo",
            "robot-regular",
            "--constraint",
            "/no/such/model.json",
        ][..],
    ] {
        let out = feasible().args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        assert!(
            String::from_utf8_lossy(&out.stderr).starts_with("error:"),
            "{args:?}"
        );
    }
}

/// Runs `feasible ARGS`, failing the test on a non-zero exit; returns stdout.
fn run_ok(args: &[&str]) -> String {
    binary::ok(
        &feasible().args(args).output().unwrap(),
        &format!("{args:?}"),
    )
}

/// The `plain` rows of episodes.csv: episode -> (infeasible, collision, stalled, arrived, min_clearance).
fn plain_rows(csv: &str) -> Vec<[String; 5]> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let cols = [
        col("infeasible"),
        col("collision"),
        col("stalled"),
        col("arrived"),
        col("min_clearance"),
    ];
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[col("controller")] == "\"plain\"")
        .map(|f| cols.map(|c| f[c].to_owned()))
        .collect()
}

/// Issue 26: a `[closed_loop]` setting of the scenario file reaches the
/// Monte-Carlo episodes as it reaches `simulate`: the counts change, and an
/// exported episode replayed by `simulate` gives the episode's row.
#[test]
fn closed_loop_settings_reach_the_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let text = include_str!("../scenarios/robot-regular.toml");
    let file = dir.path().join("detour.toml");
    std::fs::write(
        &file,
        format!("{text}\n[closed_loop]\ncontroller = \"paper\"\n"),
    )
    .unwrap();
    let file = file.to_str().unwrap();
    let episodes = 40;
    let exported: Vec<String> = (0..episodes).map(|k| k.to_string()).collect();
    let study = |scenario: &str, out: &std::path::Path| {
        let mut args = vec![
            "montecarlo",
            scenario,
            "--episodes",
            "40",
            "--seed",
            "5",
            "--grid-samples",
            "300",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ];
        for k in &exported {
            args.extend(["--export-episode", k.as_str()]);
        }
        let json: serde_json::Value = serde_json::from_str(&run_ok(&args)).unwrap();
        let csv = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
        (json, plain_rows(&csv))
    };
    let (default_json, default_rows) = study("robot-regular", &dir.path().join("default"));
    let (detour_json, detour_rows) = study(file, &dir.path().join("detour"));
    assert_ne!(
        default_json, detour_json,
        "the paper's closed loop changed no count"
    );
    let changed: Vec<usize> = (0..episodes)
        .filter(|&k| default_rows[k] != detour_rows[k])
        .collect();
    assert!(!changed.is_empty());
    // Each changed episode, replayed by `simulate` from its exported file (which
    // carries the `[closed_loop]` table), gives the row of the paper-loop study.
    for &k in changed.iter().take(3) {
        let episode = dir.path().join("detour").join(format!("episode_{k}.toml"));
        let toml = std::fs::read_to_string(&episode).unwrap();
        assert!(toml.contains("controller = \"paper\""), "{toml}");
        let seed = toml
            .split("--seed ")
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .unwrap()
            .to_owned();
        let out = dir.path().join(format!("replay_{k}"));
        run_ok(&[
            "simulate",
            episode.to_str().unwrap(),
            "--seed",
            &seed,
            "--out",
            out.to_str().unwrap(),
        ]);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let row = &detour_rows[k];
        assert_eq!(
            row[0],
            summary["infeasible_at"].is_number().to_string(),
            "episode {k}"
        );
        assert_eq!(
            row[2],
            summary["stalled_at"].is_number().to_string(),
            "episode {k}"
        );
        assert_eq!(
            row[3],
            summary["arrival_time"].is_number().to_string(),
            "episode {k}"
        );
        let min: f64 = row[4].parse().unwrap();
        assert_eq!(
            min,
            summary["min_clearance"].as_f64().unwrap(),
            "episode {k}"
        );
    }
}
