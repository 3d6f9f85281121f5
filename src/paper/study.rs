//! A training study of the reproduction (one table: Tables I and II of the
//! paper, the overtaking and ACC iterations) and how the report shows it: the
//! comparison with the paper's table, our iteration table, and the small
//! wording helpers the experiments share.

use std::fmt::Write as _;
use std::time::Instant;

use serde::Serialize;

use crate::learn::feedback::Combine;
use crate::learn::metrics::wilson_upper;
use crate::learn::{
    Evaluation, IterationRow, LearnError, LearnSettings, LearningProblem, Measured, Trained, train,
};
use crate::plot::thousands;

use crate::io::csv_table;

use super::section::{Block, Cell, Claim, OURS, ReproduceOptions, cell, gap_cell, para, table};
use super::verdict::{counts, fmt_rate, measured, rate_gap, share_gap};

/// A training study (one table).
#[derive(Clone, Debug, Serialize)]
pub struct Study {
    /// Scenario.
    pub scenario: String,
    /// Features of the hypersurfaces: the feature map's key (`relative` is
    /// the paper's for the robot and the car alike).
    pub features: String,
    /// Iteration rows.
    pub table: Vec<IterationRow>,
    /// Final evaluation.
    pub evaluation: Evaluation,
    /// Wall seconds of training.
    pub train_seconds: f64,
    /// Learning settings used.
    pub settings: LearnSettings,
}

/// `settings` with the sample counts divided by 10 in quick mode (at least 100).
pub fn scaled(mut s: LearnSettings, quick: bool) -> LearnSettings {
    if quick {
        for c in &mut s.schedule {
            c.rate_samples = (c.rate_samples / 10).max(100);
        }
        s.test_samples = (s.test_samples / 10).max(100);
        s.generalization_samples = (s.generalization_samples / 10).max(100);
    }
    s
}

/// Trains `problem` with `settings` and the options' seed, timed; returns
/// the trained surfaces and the wall seconds.
pub fn train_timed<L, const N: usize, const M: usize>(
    problem: &L,
    settings: &LearnSettings,
    opts: &ReproduceOptions,
) -> Result<(Trained<L::Sample>, f64), LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let t0 = Instant::now();
    let trained = train(problem, settings, opts.seed, &|_, _, _| {})?;
    Ok((trained, t0.elapsed().as_secs_f64()))
}

/// The paper's Table I/II rows (`docs/method.md`, section 10): `(rate, accuracy, train, test)`.
pub struct PaperTable {
    /// Iteration rows.
    pub rows: &'static [(f64, f64, &'static str, &'static str)],
    /// In-band test rate and count.
    pub test: (f64, &'static str),
    /// Generalization rate, accuracy and count.
    pub generalization: (f64, f64, &'static str),
    /// States behind the in-band test rate (the verdicts compare counts).
    pub test_states: usize,
    /// States behind the generalization rate and `H >= 0` share.
    pub generalization_states: usize,
}

/// The key of the paper's feature maps (robot and car alike).
pub const PAPER_FEATURES: &str = "relative";

/// The file suffix of a feature map by its key (`""` for the paper's, `_polar` for `polar`).
pub fn suffix(key: &str) -> String {
    if key == PAPER_FEATURES {
        String::new()
    } else {
        format!("_{key}")
    }
}

/// "the paper's features" or "polar features", by the map's key.
pub fn features_phrase(key: &str) -> String {
    if key == PAPER_FEATURES {
        "the paper's features".into()
    } else {
        format!("{key} features")
    }
}

/// A feature map's key as a table shows it: `relative (the paper's)`, `polar`.
pub fn features_name(key: &str) -> String {
    if key == PAPER_FEATURES {
        format!("{key} (the paper's)")
    } else {
        key.to_owned()
    }
}

/// A controller name as a file stem: `learned (polar)` -> `learned_polar`.
pub fn file_stem(name: &str) -> String {
    name.split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect::<Vec<_>>()
        .join("_")
}

/// Feature keys as code: `` `relative`, `polar` ``.
pub fn keys<'a>(keys: impl Iterator<Item = &'a str>) -> String {
    keys.map(|k| format!("`{k}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `0, 1, 2`: seeds as a list.
pub fn seeds_text(seeds: &[u64]) -> String {
    seeds
        .iter()
        .map(u64::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Sentence naming one sensor seed, for the captions of figures drawn from one.
pub fn one_seed(opts: &ReproduceOptions) -> String {
    let first = opts.sensor_seeds.first().copied().unwrap_or(0);
    if opts.sensor_seeds.len() > 1 {
        format!(
            "Drawn from sensor seed {first} only; the closed-loop tables count every seed ({}).",
            seeds_text(&opts.sensor_seeds)
        )
    } else {
        format!("Sensor seed {first}.")
    }
}

/// How the surfaces of a study combine, in words.
pub fn combine_text(settings: &LearnSettings) -> &'static str {
    match settings.combine {
        Combine::Join => "joined (every surface kept, one learned row each)",
        Combine::Replace => "replaced (each new surface alone, the paper's wording)",
    }
}

/// `yes` or `no`.
pub fn yes_no(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into())
}

/// Table rows `(iteration, paper rate, ours rate, paper acc, ours acc, paper train, ours train, paper test, ours test)`.
fn comparison_rows(study: &Study, paper: &PaperTable) -> Vec<[String; 9]> {
    let n = study.table.len().max(paper.rows.len());
    let mut rows = Vec::new();
    for i in 0..n {
        let p = paper.rows.get(i);
        let o = study.table.get(i);
        rows.push([
            (i + 1).to_string(),
            p.map(|p| format!("{:.4}", p.0))
                .unwrap_or_else(|| "-".into()),
            o.map(|o| fmt_rate(o.infeasibility_rate))
                .unwrap_or_else(|| "-".into()),
            p.map(|p| format!("{:.4}", p.1))
                .unwrap_or_else(|| "-".into()),
            o.map(|o| fmt_opt(o.accuracy)).unwrap_or_else(|| "-".into()),
            p.map(|p| p.2.to_owned()).unwrap_or_else(|| "-".into()),
            o.map(|o| o.train.to_string()).unwrap_or_else(|| "-".into()),
            p.map(|p| p.3.to_owned()).unwrap_or_else(|| "-".into()),
            o.map(|o| format!("{} ({})", o.accuracy_samples, o.sampled))
                .unwrap_or_else(|| "-".into()),
        ]);
    }
    let e = &study.evaluation;
    rows.push([
        "test (in band)".into(),
        format!("{:.4}", paper.test.0),
        fmt_rate(e.in_band_rate.value),
        String::new(),
        String::new(),
        String::new(),
        String::new(),
        paper.test.1.into(),
        format!("{} admissible", e.in_band_rate.of),
    ]);
    rows.push([
        "generalization".into(),
        format!("{:.4}", paper.generalization.0),
        fmt_rate(e.generalization_rate.value),
        format!("{:.4}", paper.generalization.1),
        format!(
            "{} (H >= 0)",
            fmt_rate(e.generalization_h_nonnegative.value)
        ),
        String::new(),
        String::new(),
        paper.generalization.2.into(),
        format!("{}", e.generalization_h_nonnegative.of),
    ]);
    rows
}

const TABLE_HEADER: [&str; 9] = [
    "iter.",
    "rate (paper)",
    "rate (ours)",
    "accuracy (paper)",
    "accuracy (ours)",
    "train (paper)",
    "train (ours)",
    "test (paper)",
    "test (ours)",
];

/// The comparison of a study with the paper's table, as CSV.
pub fn comparison_csv(study: &Study, paper: &PaperTable) -> String {
    let rows: Vec<Vec<String>> = comparison_rows(study, paper)
        .into_iter()
        .map(Vec::from)
        .collect();
    csv_table(&TABLE_HEADER, &rows)
}

/// The comparison table of a study, with the counts behind each rate and large gaps flagged.
pub fn comparison_block(study: &Study, paper: &PaperTable) -> Block {
    let rows = comparison_rows(study, paper);
    let e = &study.evaluation;
    let n = rows.len();
    let mut out = Vec::new();
    for (i, r) in rows.into_iter().enumerate() {
        let counts = if i + 2 < n {
            study.table.get(i).map_or("-".into(), |o| {
                format!("{} of {}", thousands(o.infeasible), thousands(o.admissible))
            })
        } else if i + 2 == n {
            counts(&e.in_band_rate)
        } else {
            counts(&e.generalization_rate)
        };
        let [a, b, c, d, f, g, h, k, l] = r;
        let (rate_gap_here, share_gap_here) = if i + 2 == n {
            (rate_gap(paper.test.0, e.in_band_rate.value), false)
        } else if i + 1 == n {
            (
                rate_gap(paper.generalization.0, e.generalization_rate.value),
                share_gap(e.generalization_h_nonnegative.value),
            )
        } else {
            (false, false)
        };
        out.push(vec![
            a.into(),
            b.into(),
            gap_cell(c, rate_gap_here),
            counts.into(),
            d.into(),
            gap_cell(f, share_gap_here),
            g.into(),
            h.into(),
            k.into(),
            l.into(),
        ]);
    }
    let mut header = TABLE_HEADER.to_vec();
    header.insert(3, "infeasible of admissible (ours)");
    table(&header, out)
}

/// A study's iteration table, ours only (no paper table to stand beside).
pub fn iteration_block(study: &Study) -> Block {
    let mut rows: Vec<Vec<Cell>> = study
        .table
        .iter()
        .map(|o| {
            vec![
                cell(o.iteration.to_string(), ""),
                fmt_rate(o.infeasibility_rate).into(),
                format!("{} of {}", thousands(o.infeasible), thousands(o.admissible)).into(),
                fmt_opt(o.accuracy).into(),
                o.train.to_string().into(),
                format!("{} ({})", o.accuracy_samples, o.sampled).into(),
            ]
        })
        .collect();
    let e = &study.evaluation;
    let row = |label: &str, m: &Measured, accuracy: String| -> Vec<Cell> {
        vec![
            cell(label, ""),
            fmt_rate(m.value).into(),
            counts(m).into(),
            accuracy.into(),
            String::new().into(),
            String::new().into(),
        ]
    };
    rows.push(row("test (in band)", &e.in_band_rate, String::new()));
    rows.push(row(
        "generalization",
        &e.generalization_rate,
        format!(
            "{} (H >= 0)",
            fmt_rate(e.generalization_h_nonnegative.value)
        ),
    ));
    rows.push(row("coverage (ours)", &e.coverage, String::new()));
    if let Some(k) = &e.kernel_coverage {
        rows.push(row("kernel coverage (ours)", k, String::new()));
    }
    table(
        &[
            "iter.",
            "rate",
            "infeasible of admissible",
            "accuracy",
            "train",
            "test",
        ],
        rows,
    )
}

/// A rise of the rate by more than this factor from one iteration to the
/// next is remarked under the table.
pub const RATE_JUMP: f64 = 3.0;

/// What an iteration table does not say by itself, in words: where the rate
/// jumped up, and iterations whose rate reads as `eps` or less but whose
/// upper confidence bound did not let the loop stop. `None` when neither
/// happened.
pub fn iteration_notes(study: &Study) -> Option<Block> {
    let s = &study.settings;
    let mut notes = Vec::new();
    for pair in study.table.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        if a.infeasibility_rate > 0.0 && b.infeasibility_rate > RATE_JUMP * a.infeasibility_rate {
            notes.push(format!(
                "at iteration {} the rate rose from {} to {}: the surface fitted at iteration {} {} and admits states that the surfaces before it kept out; the next iterations train on them, and the final model is the best measured set of surfaces",
                b.iteration,
                fmt_rate(a.infeasibility_rate),
                fmt_rate(b.infeasibility_rate),
                a.iteration,
                match s.combine {
                    Combine::Replace => "replaced the one before it",
                    Combine::Join => "joined the ones before it",
                }
            ));
        }
    }
    let stopped_at = study.table.last().map(|r| r.iteration);
    for r in &study.table {
        let upper = wilson_upper(r.infeasible, r.admissible, s.confidence);
        let looks_below = r.infeasibility_rate < 1.5 * s.eps;
        if looks_below && upper >= s.eps && Some(r.iteration) != stopped_at {
            notes.push(format!(
                "iteration {}'s rate {} ({} of {}) is not below eps = {} with {:.0} % confidence (upper bound {:.4}), so the loop went on",
                r.iteration,
                fmt_rate(r.infeasibility_rate),
                thousands(r.infeasible),
                thousands(r.admissible),
                s.eps,
                100.0 * s.confidence,
                upper
            ));
        }
    }
    (!notes.is_empty()).then(|| {
        let mut text = and_list(&notes);
        if let Some(first) = text.get(..1) {
            text = first.to_uppercase() + &text[1..];
        }
        para(format!("{text}."))
    })
}

/// `A, B and C`.
pub fn and_list(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => {
            let mut s = init.join(", ");
            let _ = write!(s, " and {last}");
            s
        }
    }
}

/// The coverage of a study as a claim of ours (nothing in the paper to
/// compare with); `section` is the report section with the details.
pub fn coverage_claim(study: &Study, section: &str) -> Claim {
    Claim::new(
        OURS,
        section,
        format!(
            "coverage, {}, {}: the share of the plain-feasible in-band states the learned rows admit",
            study.scenario,
            features_phrase(&study.features)
        ),
        "not reported".into(),
        measured(&study.evaluation.coverage),
        None,
        false,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_read_with_and() {
        let l = |items: &[&str]| and_list(&items.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        assert_eq!(l(&[]), "");
        assert_eq!(l(&["a"]), "a");
        assert_eq!(l(&["a", "b"]), "a and b");
        assert_eq!(l(&["a", "b", "c"]), "a, b and c");
    }

    #[test]
    fn file_names_of_features_and_controllers() {
        assert_eq!(suffix(PAPER_FEATURES), "");
        assert_eq!(suffix("polar"), "_polar");
        assert_eq!(file_stem("learned (polar)"), "learned_polar");
        assert_eq!(file_stem("plain, detour"), "plain_detour");
    }
}
