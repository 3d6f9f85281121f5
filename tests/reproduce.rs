//! End to end: `feasible reproduce --quick` writes a report with every table and figure.
use feasible::plot::thousands;
use std::process::Command;

/// `0.00028 (36 of 128,834)`, as the summary prints a measured rate.
fn measured(m: &serde_json::Value) -> String {
    format!(
        "{} ({} of {})",
        feasible::report::reproduce::fmt_rate(m["value"].as_f64().unwrap()),
        thousands(m["count"].as_u64().unwrap() as usize),
        thousands(m["of"].as_u64().unwrap() as usize)
    )
}

/// The features a study of `results.json` ran with.
fn features_of(json: &serde_json::Value, study: &str) -> String {
    json[study]["features"].as_str().unwrap().to_owned()
}

#[test]
fn quick_reproduction_writes_every_table_and_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rep");
    let status = Command::new(env!("CARGO_BIN_EXE_feasible"))
        .args(["reproduce", "--quick", "--sensor-seeds", "0", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let stdout = String::from_utf8_lossy(&status.stdout);
    assert!(
        stdout.contains("Table I") && stdout.contains("Table II"),
        "{stdout}"
    );
    // Progress: the stage number out of the total, the last with the time of each stage.
    let stderr = String::from_utf8_lossy(&status.stderr);
    let n = feasible::report::reproduce::stage_count();
    assert!(
        stderr.contains(&format!("[1/{n}] Fig. 4"))
            && stderr.contains(&format!("[{n}/{n}] writing the report")),
        "{stderr}"
    );
    assert!(stderr.contains("done in"), "{stderr}");

    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>") && html.trim_end().ends_with("</html>"));
    assert!(!html.contains("<script"), "no scripts");
    assert!(
        !html.contains("<link")
            && !html.contains("src=\"http")
            // `url(#id)`: a figure's own clip path, inside the page.
            && !html.replace("url(#", "").contains("url("),
        "self-contained"
    );
    // Figures inlined in one page do not share clip-path ids.
    let ids: Vec<&str> = html.split("<clipPath id=\"").skip(1).collect();
    let unique: std::collections::HashSet<&str> =
        ids.iter().map(|r| &r[..r.find('"').unwrap()]).collect();
    assert_eq!(unique.len(), ids.len(), "clip-path ids are unique");
    assert!(!html.contains("<pre"), "every table is an HTML table");
    assert!(
        html.len() < 2_000_000,
        "report.html is {} bytes",
        html.len()
    );
    let sections = [
        "summary",
        "contents",
        "glossary",
        "table1",
        "table1-default",
        "table2",
        "table2-default",
        "extra",
        "closed-loop",
        "overtaking",
        "acc",
        "figures",
        "timing",
        "settings",
    ];
    for id in sections {
        assert!(
            html.contains(&format!("id=\"{id}\"")),
            "missing section {id}"
        );
    }
    // The report opens with its verdict, and the contents link every section.
    let at = |id: &str| html.find(&format!("id=\"{id}\"")).unwrap();
    for id in &sections[1..] {
        assert!(at("summary") < at(id), "the verdict comes before {id}");
    }
    let contents = &html[at("contents")..at("glossary")];
    for id in &sections[2..] {
        assert!(
            contents.contains(&format!("href=\"#{id}\"")),
            "contents lack {id}"
        );
    }

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    for key in [
        "regular",
        "regular_default",
        "irregular",
        "irregular_default",
        "overtaking",
        "overtaking_default",
        "outcomes",
        "claims",
        "stages",
        "acc",
        "fig4",
    ] {
        assert!(json.get(key).is_some(), "results.json lacks {key}");
    }
    assert!(json["regular"]["table"].as_array().unwrap().len() >= 2);
    // The default studies are named by the features they ran with.
    let reg_default = features_of(&json, "regular_default");
    let irr_default = features_of(&json, "irregular_default");
    assert_eq!(json["regular"]["features"], "relative");
    assert_ne!(reg_default, "relative");
    // Overtaking: the paper's features beside the scenario's default.
    let drive_default = features_of(&json, "overtaking_default");
    assert_eq!(json["overtaking"]["features"], "relative");
    assert_ne!(drive_default, "relative");
    for o in ["overtaking-paper", "overtaking-default"] {
        assert!(html.contains(&format!("id=\"{o}\"")), "missing {o}");
    }
    assert!(html.contains(&format!("Table I with {reg_default} features")));
    assert!(html.contains(&format!("Table II with {irr_default} features")));

    // The summary: every claim of the paper with a verdict computed from the counts.
    let claims = json["claims"].as_array().unwrap();
    let summary = &html[at("summary")..at("contents")];
    for source in [
        "Table I", "Table II", "Fig. 4a", "Fig. 4b", "Fig. 6", "Fig. 7", "Fig. 8",
    ] {
        let c = claims
            .iter()
            .find(|c| c["source"] == source)
            .unwrap_or_else(|| panic!("no claim for {source}"));
        let v = c["verdict"].as_str().unwrap();
        assert!(["reproduced", "better", "short"].contains(&v), "{c}");
        assert!(
            summary.contains(&format!("<td>{source}</td>")),
            "summary lacks {source}"
        );
    }
    assert!(summary.contains("class=\"v-"), "verdict cells");
    for (study, table) in [("regular", "Table I"), ("irregular", "Table II")] {
        let c = claims
            .iter()
            .find(|c| c["claim"] == format!("{table}: in-band test rate"))
            .unwrap();
        assert_eq!(
            c["ours"].as_str().unwrap(),
            measured(&json[study]["evaluation"]["in_band_rate"]),
            "the summary shows the measured rate"
        );
        // 0.0004 on the paper's 25k / 100k: ours is short only above that interval.
        let rate = json[study]["evaluation"]["in_band_rate"]["value"]
            .as_f64()
            .unwrap();
        if rate > 0.002 {
            assert_eq!(c["verdict"], "short", "{c}");
        }
    }
    for addition in ["coverage", "ACC"] {
        assert!(
            claims
                .iter()
                .any(|c| c["addition"] == true && c["claim"].as_str().unwrap().contains(addition)),
            "no addition on {addition}"
        );
    }
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), claims.len() + 1);

    // The glossary names every column and outcome.
    let glossary = &html[at("glossary")..at("table1")];
    for term in [
        "rate",
        "accuracy",
        "admissible",
        "coverage",
        "generalization",
        "\"1k (20k)\"",
        "in band",
        "H &gt;= 0",
        "feasible / clear / arrived",
        "outcome: arrived",
        "outcome: infeasible",
        "outcome: stalled",
        "outcome: timed_out",
        "reproduced / better / short",
        "large gap",
    ] {
        assert!(glossary.contains(term), "glossary lacks {term}");
    }

    // ACC: both runs, the comparison with the closed-form safe set, its figures.
    let acc = &json["acc"];
    assert_eq!(acc["grid"], 400);
    assert!(acc["safe_sets"]["grid"].as_u64().unwrap() == 160_000);
    assert!(acc["plain_outcome"].is_string() && acc["learned_outcome"].is_string());
    let acc_section = &html[at("acc")..at("figures")];
    for f in ["acc_plain", "acc_learned", "acc_safe_sets"] {
        assert!(
            acc_section.contains(&format!("<figure id=\"{f}\">\n<svg")),
            "ACC figure {f}"
        );
    }
    assert!(acc_section.contains("closed-form"));

    // Time per stage, in the report and in results.json.
    let stages = json["stages"].as_array().unwrap();
    assert_eq!(stages.len(), n);
    assert!(stages.iter().all(|s| s["seconds"].as_f64().unwrap() >= 0.0));
    let timing = &html[at("timing")..at("settings")];
    assert!(timing.contains(&format!("[{n}/{n}] writing the report")));

    let figures = [
        "fig4a_trajectories".to_owned(),
        "fig4b_controls_relaxed".to_owned(),
        "fig5_training_regular".to_owned(),
        format!("fig5_training_regular_{reg_default}"),
        "fig5_training_irregular".to_owned(),
        "fig6a_destinations_learned".to_owned(),
        format!("fig6a_destinations_learned_{reg_default}"),
        "fig7_irregular_cases".to_owned(),
        "fig8_overtaking_learned_snapshots".to_owned(),
        format!("fig8_overtaking_learned_{drive_default}_snapshots"),
        format!("fig8_overtaking_learned_{drive_default}_controls"),
        "fig8_overtaking_plain_snapshots".to_owned(),
        "acc_plain".to_owned(),
        "acc_learned".to_owned(),
        "acc_safe_sets".to_owned(),
    ];
    for f in &figures {
        assert!(
            html.contains(&format!("<figure id=\"{f}\">\n<svg")),
            "figure {f} not inlined"
        );
        let svg = std::fs::read_to_string(out.join(format!("{f}.svg"))).unwrap();
        assert!(
            svg.contains("<svg") && svg.trim_end().ends_with("</svg>"),
            "{f}.svg"
        );
        // Axis labels inside the viewBox: no text rotated about x = 0.
        assert!(!svg.contains("rotate(270, 0,"), "{f}.svg: y label at x = 0");
    }
    assert_eq!(html.matches("<svg").count(), html.matches("</svg>").count());
    // Every way a run ends has its marker in the legends.
    let fig7 = std::fs::read_to_string(out.join("fig7_irregular_cases.svg")).unwrap();
    assert!(fig7.contains("start") && fig7.contains("destination"));
    assert!(
        fig7.contains("infeasible QP"),
        "the plain runs end infeasible"
    );
    // No repeated frame: the plain overtaking run ends before the 7 s snapshot.
    let plain = json["overtaking_reports"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["controller"] == "plain")
        .unwrap();
    if plain["report"]["infeasible_at"]
        .as_f64()
        .is_some_and(|t| t < 7.0)
    {
        let snaps =
            std::fs::read_to_string(out.join("fig8_overtaking_plain_snapshots.svg")).unwrap();
        assert!(snaps.contains("no frame at t = 7 s"), "ended panels say so");
        assert!(snaps.contains("no frame at t = 10 s"));
    }
    // The paper's values stand beside ours.
    for paper_value in ["0.0665", "0.8490", "0.0811", "0.8280"] {
        assert!(
            html.contains(paper_value),
            "paper value {paper_value} missing"
        );
    }

    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    // Second-level headings, each after its anchor: `## <a id="x"></a>Title`.
    let h2 = |title: &str| {
        md.lines().any(|l| {
            l.strip_prefix("## ")
                .map(|r| r.split_once("</a>").map_or(r, |(_, t)| t))
                .is_some_and(|t| t.starts_with(title))
        })
    };
    for title in [
        "Verdict",
        "Table I",
        "Table II",
        "Closed loop",
        "Glossary",
        "Adaptive cruise control",
    ] {
        assert!(h2(title), "report.md lacks the heading {title}");
    }
    assert!(!md.contains("```"), "no console dumps in report.md");
    for csv in [
        "table1.csv".to_owned(),
        format!("table1_{reg_default}.csv"),
        "table2.csv".to_owned(),
        format!("table2_{irr_default}.csv"),
        "closed_loop.csv".to_owned(),
    ] {
        let text = std::fs::read_to_string(out.join(&csv)).unwrap();
        assert!(text.lines().count() >= 3, "{csv}");
    }
    let closed = std::fs::read_to_string(out.join("closed_loop.csv")).unwrap();
    assert!(closed.lines().next().unwrap().contains("outcome"));
    // The models load back.
    for m in [
        "model_robot-regular.json".to_owned(),
        format!("model_robot-regular_{reg_default}.json"),
        "model_robot-irregular.json".to_owned(),
        format!("model_robot-irregular_{irr_default}.json"),
    ] {
        feasible::systems::unicycle::model::load_model(out.join(m).to_str().unwrap(), "test")
            .unwrap();
    }
    for m in [
        "model_overtaking.json".to_owned(),
        format!("model_overtaking_{drive_default}.json"),
    ] {
        feasible::systems::car::load_car_model(out.join(m).to_str().unwrap(), "test").unwrap();
    }
    // Three overtaking runs: plain and one per feature map; the verdict judges the paper's.
    let runs = json["overtaking_reports"].as_array().unwrap();
    let controllers: Vec<&str> = runs
        .iter()
        .map(|o| o["controller"].as_str().unwrap())
        .collect();
    assert_eq!(
        controllers,
        ["plain", "learned", &format!("learned ({drive_default})")]
    );
    assert_eq!(runs[1]["features"], "relative");
    assert_eq!(runs[2]["features"], drive_default.as_str());
    let iterations = claims.iter().find(|c| c["source"] == "§V-B").unwrap();
    let ours = iterations["ours"].as_str().unwrap();
    assert!(
        ours.starts_with("the paper's features:") && ours.contains(&drive_default),
        "{ours}"
    );
    assert!(out.join("model_acc.json").exists());
}

/// `evaluate` and `label` use the model's features (a polar model read as relative
/// features would report nonsense).
#[test]
fn evaluate_and_label_use_the_model_features() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("polar.json");
    let bin = env!("CARGO_BIN_EXE_feasible");
    let train = Command::new(bin)
        .args(["train", "robot-regular", "--features", "polar", "--out"])
        .arg(&model)
        .output()
        .unwrap();
    assert!(
        train.status.success(),
        "{}",
        String::from_utf8_lossy(&train.stderr)
    );
    let eval = Command::new(bin)
        .args([
            "evaluate",
            "robot-regular",
            "--samples",
            "5000",
            "--constraint",
        ])
        .arg(&model)
        .output()
        .unwrap();
    assert!(eval.status.success());
    let text = String::from_utf8_lossy(&eval.stdout);
    let rate: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("in-band infeasibility rate: "))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("no rate in {text}"));
    assert!(rate < 0.002, "{text}");
    let coverage: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("coverage: "))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("no coverage in {text}"));
    assert!(coverage > 0.8, "{text}");
}
