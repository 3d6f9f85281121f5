//! Fuzz-style tests (proptest, stable Rust): the loaders never panic on any
//! input, and a mutated built-in scenario either fails validation or loads as
//! a valid scenario whose short simulation returns `Ok` or `Err`, never panics
//! and never produces a NaN.
//!
//! Case counts are small by default (the file runs in well under a minute);
//! `PROPTEST_CASES=200000 cargo test --release --test fuzz` runs every target
//! that many times.

use std::path::Path;
use std::sync::OnceLock;

use feasible::api::{SimOptions, SystemScenario, from_toml};
use feasible::io::parse_numeric_csv;
use feasible::systems::BUILTIN;
use feasible::systems::acc::AccScenario;
use feasible::systems::car::DrivingScenario;
use feasible::systems::unicycle::model::{RobotModel, constraint_for};
use feasible::systems::unicycle::{RunSpec, Scenario, simulate};
use proptest::prelude::*;

const HEADER: [&str; 4] = ["dx", "dy", "theta", "v"];

/// `PROPTEST_CASES` when set, else `default`.
fn config(default: u32) -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Byte ranges of the numeric literals of a TOML text (outside comments and strings).
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let (mut i, mut in_string, mut in_comment) = (0, false, false);
    while i < bytes.len() {
        let c = bytes[i];
        if in_comment {
            in_comment = c != b'\n';
        } else if in_string {
            in_string = c != b'"';
        } else if c == b'#' {
            in_comment = true;
        } else if c == b'"' {
            in_string = true;
        } else if c.is_ascii_digit()
            || (c == b'-' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit))
        {
            let prev = if i == 0 { b' ' } else { bytes[i - 1] };
            if !(prev.is_ascii_alphanumeric() || prev == b'_') {
                let start = i;
                i += 1;
                while i < bytes.len()
                    && (bytes[i].is_ascii_alphanumeric() || b".+-_".contains(&bytes[i]))
                {
                    i += 1;
                }
                spans.push((start, i));
                continue;
            }
        }
        i += 1;
    }
    spans
}

/// A TOML float literal for `v` (TOML spells the special values `nan`, `inf`, `-inf`).
fn toml_float(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v:?}")
    }
}

fn nasty_float() -> impl Strategy<Value = f64> {
    // Half plausible magnitudes (so mutated scenarios often validate and run), half edge cases.
    prop_oneof![0.01..100.0f64, edge_float()]
}

fn edge_float() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(-1.0),
        Just(1e300),
        Just(-1e300),
        Just(1e-300),
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(1e9),
        Just(1e6),
        Just(1e-6),
        any::<f64>(),
        -1e3..1e3f64,
        -1e12..1e12f64,
    ]
}

/// Replaces the `picks` (index into the spans, modulo their count) by `values`.
fn mutate(text: &str, picks: &[(usize, f64)]) -> String {
    let spans = number_spans(text);
    let mut chosen: Vec<(usize, usize, String)> = picks
        .iter()
        .map(|&(k, v)| {
            let (a, b) = spans[k % spans.len()];
            (a, b, toml_float(v))
        })
        .collect();
    chosen.sort_by_key(|c| std::cmp::Reverse(c.0));
    chosen.dedup_by_key(|c| c.0);
    let mut out = text.to_owned();
    for (a, b, s) in chosen {
        out.replace_range(a..b, &s);
    }
    out
}

/// A loaded scenario validates again (robot), and a short run returns without a NaN.
fn check_loaded(s: &dyn SystemScenario) -> Result<(), TestCaseError> {
    let any = s.as_any();
    let short: Box<dyn SystemScenario> = if let Some(r) = any.downcast_ref::<Scenario>() {
        let mut r = r.clone();
        prop_assert!(r.validate().is_ok());
        r.t_f = (30.0 * r.dt).min(r.t_f);
        Box::new(r)
    } else if let Some(c) = any.downcast_ref::<DrivingScenario>() {
        let mut c = c.clone();
        prop_assert!(c.validate().is_ok());
        c.t_f = (30.0 * c.dt).min(c.t_f);
        c.snapshots.retain(|t| *t <= c.t_f);
        Box::new(c)
    } else if let Some(a) = any.downcast_ref::<AccScenario>() {
        let mut a = a.clone();
        a.t_f = (30.0 * a.dt).min(a.t_f);
        Box::new(a)
    } else {
        return Err(TestCaseError::fail(format!(
            "unknown system `{}`",
            s.entry().key
        )));
    };
    if let Ok(run) = short.simulate(None, &SimOptions::default()) {
        prop_assert!(!run.csv.contains("NaN"), "{}", run.csv);
        prop_assert!(run.states.iter().all(|v| v.is_finite()));
    }
    Ok(())
}

proptest! {
    #![proptest_config(config(3000))]

    #[test]
    fn scenario_from_arbitrary_text_never_panics(text in any::<String>()) {
        let _ = from_toml(&text, "fuzz.toml");
    }

    #[test]
    fn scenario_from_arbitrary_bytes_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = from_toml(&String::from_utf8_lossy(&bytes), "fuzz.toml");
    }

    #[test]
    fn model_from_arbitrary_text_never_panics(text in any::<String>()) {
        let _ = RobotModel::from_json(&text, "fuzz.json");
    }

    #[test]
    fn csv_from_arbitrary_text_never_panics(text in any::<String>()) {
        if let Ok(rows) = parse_numeric_csv(&text, &HEADER, "fuzz.csv") {
            prop_assert!(rows.iter().all(|r| r.len() == 4 && r.iter().all(|v| v.is_finite())));
        }
    }

    /// CSV-shaped text: a header and rows of number-like tokens.
    #[test]
    fn csv_from_structured_text_never_panics(
        header in prop_oneof![Just("dx,dy,theta,v".to_owned()), "[a-z,]{0,20}"],
        rows in proptest::collection::vec(proptest::collection::vec("[-+0-9.eEinfa ]{0,8}", 0..6), 0..6),
    ) {
        let text = std::iter::once(header)
            .chain(rows.iter().map(|r| r.join(",")))
            .collect::<Vec<_>>()
            .join("\n");
        if let Ok(rows) = parse_numeric_csv(&text, &HEADER, "fuzz.csv") {
            prop_assert!(rows.iter().all(|r| r.iter().all(|v| v.is_finite())));
        }
    }
}

proptest! {
    #![proptest_config(config(400))]

    /// The built-in scenarios with 1–6 numbers replaced: `Err`, or a valid
    /// scenario whose short simulation never panics.
    #[test]
    fn mutated_builtin_scenarios_load_or_fail_cleanly(
        which in 0..BUILTIN.len(),
        picks in proptest::collection::vec((any::<usize>(), nasty_float()), 1..6),
    ) {
        let text = mutate(BUILTIN[which].toml, &picks);
        if let Ok(s) = from_toml(&text, "mutated.toml") {
            if std::env::var_os("FUZZ_STATS").is_some() {
                eprintln!("FUZZ_STATS loaded");
            }
            check_loaded(&*s)?;
        }
    }

    /// Line edits of the built-in scenarios (delete, duplicate, swap, truncate):
    /// missing and repeated keys and tables, unknown structure.
    #[test]
    fn line_edited_builtin_scenarios_load_or_fail_cleanly(
        which in 0..BUILTIN.len(),
        edits in proptest::collection::vec((0..4u8, any::<usize>(), any::<usize>()), 1..4),
    ) {
        let mut lines: Vec<&str> = BUILTIN[which].toml.lines().collect();
        for (op, a, b) in edits {
            if lines.is_empty() {
                break;
            }
            let (a, b) = (a % lines.len(), b % lines.len());
            match op {
                0 => {
                    lines.remove(a);
                }
                1 => lines.insert(b, lines[a]),
                2 => lines.swap(a, b),
                _ => lines.truncate(a),
            }
        }
        if let Ok(s) = from_toml(&lines.join("\n"), "edited.toml") {
            check_loaded(&*s)?;
        }
    }

    /// Mutations of the numbers of a model file never panic the loader.
    #[test]
    fn mutated_model_never_panics(picks in proptest::collection::vec((any::<usize>(), nasty_float()), 1..6)) {
        let json = mutate(fresh_model(), &picks);
        if let Ok(m) = RobotModel::from_json(&json, "mutated.json") {
            let s = Scenario::load("robot-regular").unwrap();
            if let Ok(c) = constraint_for(&m, &s) {
                let spec = RunSpec { start: s.start, destination: s.destination, seed: 0, relax_bounds: false };
                let mut short = s.clone();
                short.t_f = 3.0;
                let _ = simulate(&short, &[c], &spec);
            }
        }
    }
}

/// A model file written by `feasible train robot-regular` (trained once, so it
/// always has the current schema).
fn fresh_model() -> &'static str {
    static MODEL: OnceLock<String> = OnceLock::new();
    MODEL.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_feasible"))
            .current_dir(dir.path())
            .args([
                "train",
                "robot-regular",
                "--out",
                "m.json",
                "--threads",
                "2",
            ])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read_to_string(dir.path().join("m.json")).unwrap()
    })
}

#[test]
fn fresh_model_loads() {
    let m = RobotModel::from_json(fresh_model(), "m.json").unwrap();
    assert!(constraint_for(&m, &Scenario::load("robot-regular").unwrap()).is_ok());
}

fn corpus() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/corpus"))
}

/// Every seed file goes through its loader: `ok_*` must load, `bad_*` must fail
/// with an error naming the file.
#[test]
fn corpus_files_load_or_fail_as_named() {
    let mut seen = 0;
    let mut entries: Vec<_> = std::fs::read_dir(corpus())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&path).unwrap();
        let shown = path.display().to_string();
        let result: Result<(), String> = match path.extension().and_then(|e| e.to_str()) {
            Some("toml") => feasible::api::load(&shown)
                .map(|s| check_loaded(&*s).unwrap())
                .map_err(|e| e.to_string()),
            Some("json") => feasible::systems::unicycle::model::load_model(&shown, "test")
                .map(drop)
                .map_err(|e| e.to_string()),
            Some("csv") => parse_numeric_csv(&text, &HEADER, &shown)
                .map(drop)
                .map_err(|e| e.to_string()),
            _ => continue,
        };
        seen += 1;
        match result {
            Ok(()) => assert!(name.starts_with("ok_"), "{name} loaded but is named bad"),
            Err(e) => {
                assert!(name.starts_with("bad_"), "{name}: {e}");
                assert!(
                    e.contains(&name),
                    "{name}: error does not name the file: {e}"
                );
            }
        }
    }
    assert!(seen >= 14, "corpus has only {seen} files");
}

#[test]
fn number_spans_find_every_number() {
    let spans = number_spans("a = 1.0 # 2\nb = [-3e5, 4]\nc = \"5\"\nname_6 = 7\n");
    let text = "a = 1.0 # 2\nb = [-3e5, 4]\nc = \"5\"\nname_6 = 7\n";
    let found: Vec<&str> = spans.iter().map(|&(a, b)| &text[a..b]).collect();
    assert_eq!(found, ["1.0", "-3e5", "4", "7"]);
    assert_eq!(
        mutate(text, &[(0, f64::NAN), (1, f64::NEG_INFINITY)]),
        "a = nan # 2\nb = [-inf, 4]\nc = \"5\"\nname_6 = 7\n"
    );
}
