//! The report's own parts around the sections: the title and verdict
//! (every claim, the paper's first, then our additions), the contents, the
//! glossary (the learning and verdict terms here, each section's own merged
//! in by rank), the figures by group, the time per stage and the settings.

use super::Reproduction;
use crate::paper::section::{
    Block, Cell, Claim, GlossaryEntry, Section, SettingsItem, cell, gap_cell, heading, para, table,
    text_table, verdict_cell,
};
use crate::paper::study::{and_list, seeds_text};
use crate::paper::verdict::{RUNS_GAP, SHARE_GAP, VERDICT_RULES, VERDICT_RULES_END};

/// The document: title, verdict, contents, glossary, the sections in order,
/// figures, time per stage, settings.
pub fn document(r: &Reproduction, sections: &[Section]) -> Vec<Block> {
    let mut d = Vec::new();
    let mode = if r.quick {
        "quick (sample counts / 10: the numbers are rough)"
    } else {
        "full (the paper's sample counts)"
    };
    d.push(heading(
        1,
        "top",
        "Learning feasibility constraints for CBFs: reproduction",
    ));
    d.push(para(format!(
        "A reproduction of W. Xiao, C. G. Cassandras, C. A. Belta, \"Learning Feasibility Constraints for Control Barrier Functions\", ECC 2023 ([arXiv:2303.09403](https://arxiv.org/abs/2303.09403)), by `feasible reproduce`: training seed {}, sensor seeds {}, mode {mode}, {:.0} s. Every number below comes from this run; the method and every default are in `docs/method.md`.",
        r.seed,
        seeds_text(&r.sensor_seeds),
        r.seconds
    )));
    verdict(&mut d, r, sections);

    let mut contents = vec![
        ("summary".to_owned(), "Verdict".to_owned()),
        ("glossary".into(), "Glossary".into()),
    ];
    contents.extend(sections.iter().flat_map(|s| s.contents.iter().cloned()));
    contents.extend([
        ("figures".to_owned(), "Figures".to_owned()),
        ("timing".into(), "Time per stage".into()),
        ("settings".into(), "Settings".into()),
    ]);
    d.push(heading(2, "contents", "Contents"));
    d.push(Block::List(
        contents
            .iter()
            .map(|(id, t)| format!("[{t}](#{id})"))
            .collect(),
    ));

    d.push(heading(2, "glossary", "Glossary"));
    d.push(text_table(&["term", "meaning"], glossary(sections)));

    d.extend(sections.iter().flat_map(|s| s.blocks.iter().cloned()));

    d.push(heading(2, "figures", "Figures"));
    d.push(para("Every figure is also a file (`<name>.svg`) next to this page; figures of closed-loop runs show the first sensor seed."));
    for (group, title) in sections.iter().flat_map(|s| &s.figure_groups) {
        d.push(heading(3, &format!("figures-{group}"), title.clone()));
        d.push(Block::Figures(group.clone()));
    }

    timing(&mut d, r);

    d.push(heading(2, "settings", "Settings"));
    d.push(Block::List(settings(r, sections, mode)));
    d
}

/// The verdict: the paper's claims, then our additions.
fn verdict(d: &mut Vec<Block>, r: &Reproduction, sections: &[Section]) {
    let additions: Vec<String> = sections
        .iter()
        .flat_map(|s| s.additions.iter().cloned())
        .collect();
    d.push(heading(2, "summary", "Verdict"));
    d.push(para(format!("Each claim of the paper with the paper's figure, ours and a word computed from the measured counts: *reproduced*, *better* or *short* (the rules are in the [glossary](#glossary)); ⚠ marks a large gap. \"Ours\" rows are our additions: {}.", and_list(&additions))));
    let header = ["source", "claim", "the paper", "ours", "verdict"];
    let claim_row = |c: &Claim| {
        vec![
            cell(c.source.clone(), ""),
            format!("{} ([details](#{}))", c.claim, c.section).into(),
            c.paper.clone().into(),
            gap_cell(
                match &c.why {
                    Some(why) => format!("{}. Why: {why}", c.ours),
                    None => c.ours.clone(),
                },
                c.large_gap,
            ),
            verdict_cell(c.verdict),
        ]
    };
    d.push(text_table(
        &header,
        r.claims
            .iter()
            .filter(|c| !c.addition)
            .map(claim_row)
            .collect(),
    ));
    d.push(heading(3, "additions", "Our additions"));
    d.push(text_table(
        &header,
        r.claims
            .iter()
            .filter(|c| c.addition)
            .map(claim_row)
            .collect(),
    ));
}

/// The report's own glossary rows: the learning, table and verdict terms
/// (ranks 10, 20, 70-120, 180, 190, 270, 279, 280; a system's own terms,
/// such as what is admissible for it, rank between them, and its verdict
/// rules of closed loops between 270 and 279).
fn own_glossary() -> Vec<GlossaryEntry> {
    let rows: [(u16, &str, String); 13] = [
        (10, "rate (QP infeasibility rate)", "infeasible / admissible among the sampled states of an iteration, labelled with the rows learned so far; `k of n` gives the counts (docs/method.md, section 9)".into()),
        (20, "accuracy", "share of the class-balanced held-out set on which H(z) >= 0 exactly when the label is +1 (feasible)".into()),
        (70, "coverage (ours)", "among in-band test states admissible and feasible without learned rows, the share the learned rows admit (every H_k >= 0): a rate of 0 means little if coverage is low (docs/method.md, section 9)".into()),
        (80, "\"1k (20k)\"", "test column: the accuracy set (1k states) and, in brackets, the states the rate was measured on (20k) (the paper's reading, docs/method.md, section 10)".into()),
        (90, "train", "samples the SVM was fitted on (class-balanced)".into()),
        (100, "infeasible of admissible", "the counts behind a rate: infeasible states among the admissible ones labelled".into()),
        (110, "test (paper) / test (ours)", "the states behind the accuracy and the rate, as \"1k (20k)\"; for the test row the admissible states of the in-band test, for the generalization row the states behind the H >= 0 share".into()),
        (120, "surfaces", "iterations of the feedback loop that ran (the rows of the table above)".into()),
        (180, "iter.", "iteration of the feedback loop; the last iteration only measures the rate of the final rows".into()),
        (190, "features", "the features z of the learned hypersurface (docs/method.md, section 8.1)".into()),
        (270, "reproduced / better / short", VERDICT_RULES.into()),
        (279, "reproduced / better / short", VERDICT_RULES_END.into()),
        (280, "⚠ large gap", format!("a rate at least 10 times the paper's (or at least 0.001 where the paper has 0), H >= 0 on less than {SHARE_GAP} of the generalization band where the paper has all of it, fewer than {:.0} % of the runs succeeding where the paper claims all, or a failed qualitative claim", RUNS_GAP * 100.0)),
    ];
    GlossaryEntry::rows(rows)
}

/// Items sorted by rank (stable), then each run of consecutive items that
/// `same` pairs merged into one: the first one's key, the texts concatenated
/// in order.
fn merged<T>(
    mut items: Vec<T>,
    rank: impl Fn(&T) -> u16,
    same: impl Fn(&T, &T) -> bool,
    text: impl Fn(&mut T) -> &mut String,
) -> Vec<T> {
    items.sort_by_key(&rank);
    let mut out: Vec<T> = Vec::new();
    for mut item in items {
        match out.last_mut() {
            Some(last) if same(last, &item) => {
                let more = std::mem::take(text(&mut item));
                text(last).push_str(&more);
            }
            _ => out.push(item),
        }
    }
    out
}

/// The glossary: the report's rows and every section's, by rank.
fn glossary(sections: &[Section]) -> Vec<Vec<Cell>> {
    let mut rows = own_glossary();
    rows.extend(sections.iter().flat_map(|s| s.glossary.iter().cloned()));
    merged(
        rows,
        |g| g.rank,
        |a, b| a.term == b.term,
        |g| &mut g.meaning,
    )
    .into_iter()
    .map(|g| vec![cell(g.term, ""), g.meaning.into()])
    .collect()
}

/// The time-per-stage table.
fn timing(d: &mut Vec<Block>, r: &Reproduction) {
    d.push(heading(2, "timing", "Time per stage"));
    let total: f64 = r.stages.iter().map(|s| s.seconds).sum();
    let mut rows: Vec<Vec<Cell>> = r
        .stages
        .iter()
        .enumerate()
        .map(|(k, s)| {
            vec![
                cell(format!("[{}/{}] {}", k + 1, r.stages.len(), s.stage), ""),
                format!("{:.1}", s.seconds).into(),
                format!("{:.0} %", 100.0 * s.seconds / total.max(1e-9)).into(),
            ]
        })
        .collect();
    rows.push(vec![
        cell("total (wall, with the page itself)", ""),
        format!("{:.1}", r.seconds).into(),
        String::new().into(),
    ]);
    d.push(table(&["stage", "seconds", "share"], rows));
}

/// The settings list: seeds, scenarios, the sections' items, files.
fn settings(r: &Reproduction, sections: &[Section], mode: &str) -> Vec<String> {
    let scenarios: Vec<String> = sections
        .iter()
        .flat_map(|s| &s.scenarios)
        .map(|s| format!("`{s}`"))
        .collect();
    let mut files: Vec<String> = sections
        .iter()
        .flat_map(|s| s.file_names.iter().cloned())
        .collect();
    files.extend(
        [
            "`summary.csv`",
            "`results.json`",
            "`model_*.json`",
            "one SVG per figure",
            "`report.md`",
        ]
        .map(String::from),
    );
    let mut items = vec![
        SettingsItem {
            rank: 10,
            text: format!(
                "training seed {}; sensor seeds {}; mode {mode}",
                r.seed,
                seeds_text(&r.sensor_seeds)
            ),
        },
        SettingsItem {
            rank: 20,
            text: format!(
                "scenarios {} as shipped (the defaults of docs/method.md)",
                and_list(&scenarios)
            ),
        },
        SettingsItem {
            rank: 60,
            text: format!("files: {}", files.join(", ")),
        },
    ];
    items.extend(sections.iter().flat_map(|s| s.settings.iter().cloned()));
    merged(items, |s| s.rank, |a, b| a.rank == b.rank, |s| &mut s.text)
        .into_iter()
        .map(|s| s.text)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Equal ranks make one item, texts in order; the result sorts by rank.
    #[test]
    fn items_of_equal_rank_merge_in_order() {
        let item = |rank, text: &str| SettingsItem {
            rank,
            text: text.into(),
        };
        let merged = merged(
            vec![item(30, "b"), item(10, "a"), item(30, "; c"), item(20, "x")],
            |s| s.rank,
            |a, b| a.rank == b.rank,
            |s| &mut s.text,
        );
        let texts: Vec<&str> = merged.iter().map(|s| s.text.as_str()).collect();
        assert_eq!(texts, ["a", "x", "b; c"]);
    }

    /// A section's glossary row lands between the report's own by rank;
    /// consecutive rows of one term are one row.
    #[test]
    fn section_terms_rank_between_the_reports_own() {
        let section = Section {
            glossary: GlossaryEntry::rows([
                (185, "mine", "my meaning".to_owned()),
                (190, "features", ". Mine: `m`".to_owned()),
            ]),
            ..Section::default()
        };
        let rows = glossary(&[section]);
        let terms: Vec<&str> = rows.iter().map(|r| r[0].text.as_str()).collect();
        let at = |t: &str| terms.iter().position(|x| *x == t).unwrap_or(usize::MAX);
        assert!(at("iter.") < at("mine") && at("mine") < at("features"));
        let features = &rows[at("features")][1].text;
        assert!(features.ends_with("section 8.1). Mine: `m`"), "{features}");
    }
}
