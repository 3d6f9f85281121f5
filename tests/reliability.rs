//! Issue 23 on the binary: a closed stdout, links and special files as
//! `--out`, two `reproduce` runs into one folder, oversized inputs, and the
//! same destination checks on the flag as in the file.

use std::path::Path;
use std::process::{Output, Stdio};

#[path = "common/binary.rs"]
mod binary;
use binary::{bin, fails_in_library, run_in, text, write};

fn run(dir: &Path, args: &[&str]) -> Output {
    run_in(dir, args, None)
}

/// Runs with standard output a pipe whose reader is gone.
fn closed_stdout(dir: &Path, args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    bin()
        .current_dir(dir)
        .args(args)
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

fn stderr(out: &Output) -> String {
    text(&out.stderr)
}

/// Fails with status 1, no panic, and every needle in the message.
fn fails(out: &Output, needles: &[&str]) {
    fails_in_library(out, needles, "feasible");
}

#[test]
fn closed_stdout_keeps_the_files_and_ends_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = closed_stdout(d, &["train", "robot-regular", "--out", "m.json"]);
    assert_eq!(out.status.code(), Some(141), "{}", stderr(&out));
    assert!(!stderr(&out).contains("panicked"));
    assert!(d.join("m.json").is_file());
    let out = closed_stdout(d, &["simulate", "robot-regular", "--out", "sim"]);
    assert_eq!(out.status.code(), Some(141), "{}", stderr(&out));
    for f in [
        "trajectory.csv",
        "summary.json",
        "trajectory.svg",
        "controls.svg",
    ] {
        assert!(d.join("sim").join(f).is_file(), "{f}");
    }
    let full = std::fs::File::create("/dev/full").unwrap();
    let out = bin()
        .current_dir(d)
        .args(["label", "robot-regular", "--horizon", "1"])
        .stdin(std::fs::File::open(write(d, "rows.csv", "dx,dy,theta,v\n10,0,0,1\n")).unwrap())
        .stdout(full)
        .output()
        .unwrap();
    fails(&out, &["writing standard output", "No space left"]);
}

#[test]
fn out_follows_links_and_refuses_special_files_before_training() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "target.json", "{}");
    std::os::unix::fs::symlink("target.json", d.join("link.json")).unwrap();
    let out = run(d, &["train", "robot-regular", "--out", "link.json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        std::fs::symlink_metadata(d.join("link.json"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(
        std::fs::read_to_string(d.join("target.json"))
            .unwrap()
            .contains("feasible-model/1")
    );
    let out = run(d, &["train", "robot-regular", "--out", "/dev/full"]);
    fails(&out, &["/dev/full", "not a regular file"]);
    assert!(
        !stderr(&out).contains("labelling"),
        "checked before training"
    );
    let out = run(d, &["train", "robot-regular", "--out", "nodir/m.json"]);
    fails(&out, &["nodir", "no such folder"]);
    assert!(
        !stderr(&out).contains("labelling"),
        "checked before training"
    );
    write(d, "afile", "x");
    let out = run(
        d,
        &[
            "montecarlo",
            "robot-regular",
            "--episodes",
            "3",
            "--out",
            "afile",
        ],
    );
    fails(&out, &["afile", "not a folder"]);
    assert!(
        !stderr(&out).contains("episodes"),
        "checked before the episodes"
    );
}

#[test]
fn oversized_inputs_name_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for n in ["18446744073709551615", "1000000000"] {
        let out = run(d, &["montecarlo", "robot-regular", "--episodes", n]);
        fails(&out, &["episodes", "expected 1 to 1000000"]);
    }
    let acc = std::fs::read_to_string("scenarios/acc.toml")
        .unwrap()
        .replace("horizon = 80", "horizon = 100000000");
    write(d, "acc.toml", &acc);
    fails(
        &run(d, &["simulate", "acc.toml"]),
        &["`horizon`", "1 to 1000000"],
    );
    // 10,000 obstacles: the QP holds the sensed ones, so the run goes on.
    let regular = std::fs::read_to_string("scenarios/robot-regular.toml").unwrap();
    let (head, rest) = regular.split_once("[[obstacles]]").unwrap();
    let tail = &rest[rest.find("# Test destinations").unwrap()..];
    let mut toml = head.to_owned();
    for i in 0..10_000 {
        toml.push_str(&format!(
            "[[obstacles]]\nlabel = \"O{i}\"\ntype = \"circle\"\nat = [{}.0, {}.0]\n",
            100 + (i % 100) * 20,
            100 + (i / 100) * 20
        ));
    }
    toml.push_str(tail);
    write(d, "many.toml", &toml);
    let out = run(d, &["simulate", "many.toml", "--out", "many"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let dup = regular.replace("label = \"B\"", "label = \"A\"");
    write(d, "dup.toml", &dup);
    fails(
        &run(d, &["simulate", "dup.toml"]),
        &["obstacles[1].label", "unique"],
    );
}

/// A learned-row gain is refused where it would overshoot one step (ACC, as
/// its headway gain `k`) or where the model file it writes could not be
/// read back (expression systems), naming `p_h`.
#[test]
fn learned_row_gains_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let acc = std::fs::read_to_string("scenarios/acc.toml").unwrap();
    let at = "generalization_gap = [120.0, 200.0]\n";
    for (value, needle) in [
        ("11.0", "at most 1 / dt"),
        ("-1.0", "positive"),
        ("nan", "finite"),
    ] {
        write(
            d,
            "acc.toml",
            &acc.replace(at, &format!("{at}p_h = {value}\n")),
        );
        fails(&run(d, &["simulate", "acc.toml"]), &["`p_h`", needle]);
    }
    let di = std::fs::read_to_string("scenarios/double_integrator.toml").unwrap();
    write(
        d,
        "di.toml",
        &di.replacen("dt = 0.1", "dt = 0.1\np_h = 1e7", 1),
    );
    fails(&run(d, &["simulate", "di.toml"]), &["`p_h`", "at most 1e6"]);
}

#[test]
fn destination_flag_is_checked_as_the_file_is() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (dest, needles) in [
        ("32,25", &["`destination`", "obstacle `A`"][..]),
        ("1e300,0", &["destination[0]", "at most 1e9"][..]),
        ("0,0", &["`destination`", "arrival_radius"][..]),
    ] {
        let out = run(d, &["simulate", "robot-regular", "--destination", dest]);
        fails(&out, needles);
    }
}

#[test]
fn label_names_the_failing_state() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let p = write(d, "c.csv", "dx,dy,theta,v\n10,0,0,1\n0,0,0,1\n");
    let out = run(
        d,
        &[
            "label",
            "robot-regular",
            "--horizon",
            "1",
            "--input",
            p.to_str().unwrap(),
        ],
    );
    fails(&out, &["state 1", "dx = 0", "centre"]);
}

#[test]
fn two_reproduce_runs_into_one_folder() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = [
        "reproduce",
        "--quick",
        "--sensor-seeds",
        "0",
        "--out",
        "rep",
    ];
    let first = bin()
        .current_dir(d)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the first run holds the folder.
    let manifest = d.join("rep").join("manifest.json");
    let t0 = std::time::Instant::now();
    while !manifest.exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let second = run(d, &[&args[..], &["--seed", "2"]].concat());
    fails(&second, &["another run is writing into this folder"]);
    let first = first.wait_with_output().unwrap();
    assert!(first.status.success());
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest).unwrap()).unwrap();
    assert_eq!(m["status"], "complete");
    assert_eq!(m["settings"]["seed"], 1);
    let files = m["files"].as_array().unwrap();
    assert!(files.iter().any(|f| f == "report.html"), "{m}");
    for f in files {
        assert!(d.join("rep").join(f.as_str().unwrap()).is_file(), "{f}");
    }
    // A foreign file: refused, with its name.
    write(&d.join("rep"), "mine.txt", "x");
    fails(&run(d, &args), &["mine.txt", "no earlier run"]);
}
