//! `feasible reproduce`: every experiment of the paper from the built-in
//! defaults, into one self-contained HTML report (inline SVG, no scripts, no
//! network), a Markdown twin, and the tables as CSV and JSON.
//!
//! The experiments live with their systems, each reached through the
//! `paper` field of its registry row ([`crate::scenario::SystemEntry`]):
//! `systems/unicycle/paper/` runs Tables I and II (iteration rows, in-band
//! test, generalization; `docs/method.md`, section 10) with the paper's and
//! the default features, Fig. 4 (the plain and relaxed runs), Fig. 5 (the
//! training scatter with the learned `H = 0`), Fig. 6 (destinations a–h)
//! and Fig. 7 (the irregular cases, also with the detour tie-break);
//! `systems/car/paper.rs` the overtaking study and runs (Fig. 8);
//! `systems/acc/paper.rs` the adaptive-cruise-control example
//! (`scenarios/acc.toml`, not in the paper). Each returns [`Section`]s; this
//! module runs the rows in registry order and assembles the report.
//!
//! The report opens with its verdict: one row per claim of the paper with
//! the paper's figure, ours and a word computed from the measured counts
//! ([`Verdict`]; the rules are in the report's glossary, [`crate::paper::verdict`]), then
//! our additions.
//!
//! What an experiment returns and runs with, the verdict rules and the
//! training studies are the shared vocabulary of [`crate::paper`] (below the
//! systems); here live only the report's own parts: `page` (verdict,
//! contents, glossary, figures, timing, settings around the sections) and
//! `render` (the document to HTML and Markdown).

use std::fmt::Write as _;
use std::time::Instant;

use crate::io::RunFolder;
use crate::systems::SYSTEMS;

mod page;
mod render;

pub use crate::paper::section::{Claim, ReportError, ReproduceOptions, StageTime, Verdict};
pub use crate::paper::verdict::fmt_rate;

use crate::io::csv_table;
use crate::paper::section::{Figure, PaperContext, Section, fact};

/// Everything `reproduce` measured.
#[derive(Clone, Debug)]
pub struct Reproduction {
    /// The sections' facts in section order: (key, the value as pretty
    /// JSON), the top-level entries of `results.json` before the ones below.
    pub facts: Vec<(String, String)>,
    /// The summary: each claim with its verdict.
    pub claims: Vec<Claim>,
    /// Wall time per stage.
    pub stages: Vec<StageTime>,
    /// Training seed.
    pub seed: u64,
    /// Sensor seeds of the closed loops (figures use the first).
    pub sensor_seeds: Vec<u64>,
    /// Quick mode.
    pub quick: bool,
    /// Wall seconds.
    pub seconds: f64,
    /// The sections' text for the console, in order (not in `results.json`).
    pub summary: String,
}

impl Reproduction {
    /// The fact `key` of a section, if one gave it.
    pub fn fact(&self, key: &str) -> Option<serde_json::Value> {
        self.facts
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, v)| serde_json::from_str(v).ok())
    }

    /// `results.json`: the facts, then `claims`, `stages`, `seed`,
    /// `sensor_seeds`, `quick` and `seconds`, as pretty JSON.
    pub fn results_json(&self) -> Result<String, ReportError> {
        let mut entries = self.facts.clone();
        entries.extend([
            fact("claims", &self.claims)?,
            fact("stages", &self.stages)?,
            fact("seed", &self.seed)?,
            fact("sensor_seeds", &self.sensor_seeds)?,
            fact("quick", &self.quick)?,
            fact("seconds", &self.seconds)?,
        ]);
        let mut body = Vec::with_capacity(entries.len());
        for (key, value) in &entries {
            // A value one level down: every line after its first indented once more.
            body.push(format!(
                "  {}: {}",
                serde_json::to_string(key)?,
                value.replace('\n', "\n  ")
            ));
        }
        Ok(format!("{{\n{}\n}}", body.join(",\n")))
    }
}

/// Number of stages of `reproduce` (the console shows `[k/N]`): every
/// registry row's experiments and the writing of the report.
pub fn stage_count() -> usize {
    1 + SYSTEMS
        .iter()
        .filter_map(|e| e.paper)
        .map(|p| p.stages)
        .sum::<usize>()
}

/// The stage times as console lines (`[k/N] stage: 12.3 s`) with the total.
pub fn stage_times_text(r: &Reproduction) -> String {
    let mut s = String::from("time per stage:\n");
    for (k, st) in r.stages.iter().enumerate() {
        let _ = writeln!(
            s,
            "  [{}/{}] {}: {:.1} s",
            k + 1,
            r.stages.len(),
            st.stage,
            st.seconds
        );
    }
    let _ = writeln!(s, "  total: {:.1} s", r.seconds);
    s
}

/// Runs everything and writes the report into `opts.out`. `progress`
/// receives one line per stage, `[k/N] name`, and at the end the time of
/// each stage.
pub fn reproduce(
    opts: &ReproduceOptions,
    progress: &dyn Fn(&str),
) -> Result<Reproduction, ReportError> {
    let t0 = Instant::now();
    // One folder, one run: locked while it writes, with a manifest of every file.
    let folder = RunFolder::open(
        &opts.out,
        serde_json::json!({
            "command": "reproduce",
            "seed": opts.seed,
            "quick": opts.quick,
            "sensor_seeds": opts.sensor_seeds,
        }),
    )?;
    let total = stage_count();
    let ctx = PaperContext::new(opts, &folder, progress, total);
    let mut sections = Vec::new();
    for paper in SYSTEMS.iter().filter_map(|e| e.paper) {
        sections.extend((paper.run)(&ctx)?);
    }

    ctx.stage("writing the report");
    let mut reproduction = Reproduction {
        facts: sections.iter().flat_map(|s| s.facts.clone()).collect(),
        claims: sections
            .iter()
            .flat_map(|s| &s.claims)
            .chain(sections.iter().flat_map(|s| &s.extra_claims))
            .cloned()
            .collect(),
        stages: Vec::new(),
        seed: opts.seed,
        sensor_seeds: opts.sensor_seeds.clone(),
        quick: opts.quick,
        seconds: 0.0,
        summary: sections.iter().map(|s| s.summary.as_str()).collect(),
    };
    let figures: Vec<Figure> = sections
        .iter()
        .flat_map(|s| s.figures.iter().cloned())
        .collect();
    // Everything but the page itself is written inside the last stage.
    write_files(&folder, &reproduction, &sections, &figures)?;
    reproduction.stages = ctx.finish();
    reproduction.seconds = t0.elapsed().as_secs_f64();
    folder.write("results.json", reproduction.results_json()?.as_bytes())?;
    let doc = page::document(&reproduction, &sections);
    let markdown = render::markdown(&doc, &figures);
    folder.write("report.md", markdown.as_bytes())?;
    folder.write("report.html", render::html(&markdown, &figures).as_bytes())?;
    folder.finish()?;
    progress(&format!(
        "done in {:.1} s; {}",
        reproduction.seconds,
        reproduction
            .stages
            .iter()
            .enumerate()
            .map(|(k, s)| format!("[{}/{}] {:.1} s", k + 1, total, s.seconds))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    Ok(reproduction)
}

/// Writes the sections' files, `summary.csv` and the figures.
fn write_files(
    out: &RunFolder,
    r: &Reproduction,
    sections: &[Section],
    figures: &[Figure],
) -> Result<(), ReportError> {
    for (name, contents) in sections.iter().flat_map(|s| &s.files) {
        out.write(name, contents.as_bytes())?;
    }
    let claims: Vec<Vec<String>> = r
        .claims
        .iter()
        .map(|c| {
            vec![
                c.source.clone(),
                c.claim.clone(),
                c.paper.clone(),
                c.ours.clone(),
                c.verdict.map_or("-".into(), |v| v.word().to_owned()),
                c.large_gap.to_string(),
            ]
        })
        .collect();
    out.write(
        "summary.csv",
        csv_table(
            &["source", "claim", "paper", "ours", "verdict", "large gap"],
            &claims,
        )
        .as_bytes(),
    )?;
    for f in figures {
        out.write(&format!("{}.svg", f.stem), f.svg.as_bytes())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `results.json` is, to the byte, `serde_json::to_string_pretty` of a
    /// struct with the same entries in the same order.
    #[test]
    fn results_json_is_pretty_json_of_the_entries_in_order() {
        #[derive(serde::Serialize)]
        struct Expected {
            a_list: Vec<[f64; 2]>,
            b_empty: Vec<u8>,
            c_nested: serde_json::Value,
            claims: Vec<Claim>,
            stages: Vec<StageTime>,
            seed: u64,
            sensor_seeds: Vec<u64>,
            quick: bool,
            seconds: f64,
        }
        let nested = serde_json::json!({"k": {"deep": [true, null], "e": {}}, "s": "x\ny"});
        let stages = vec![StageTime {
            stage: "one".into(),
            seconds: 0.25,
        }];
        let r = Reproduction {
            facts: vec![
                fact("a_list", &vec![[1.5, 2.0]]).unwrap(),
                fact("b_empty", &Vec::<u8>::new()).unwrap(),
                fact("c_nested", &nested).unwrap(),
            ],
            claims: Vec::new(),
            stages: stages.clone(),
            seed: 7,
            sensor_seeds: vec![0, 1],
            quick: true,
            seconds: 1.0,
            summary: String::new(),
        };
        let expected = Expected {
            a_list: vec![[1.5, 2.0]],
            b_empty: Vec::new(),
            c_nested: nested.clone(),
            claims: Vec::new(),
            stages,
            seed: 7,
            sensor_seeds: vec![0, 1],
            quick: true,
            seconds: 1.0,
        };
        assert_eq!(
            r.results_json().unwrap(),
            serde_json::to_string_pretty(&expected).unwrap()
        );
        assert_eq!(r.fact("c_nested"), Some(nested));
        assert_eq!(r.fact("missing"), None);
    }
}
