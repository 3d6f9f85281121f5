//! The value every experiment of `feasible reproduce` returns, and what it
//! gets to run with: a [`Section`] of the report (its facts for
//! `results.json`, claims with verdicts, document blocks, figures and files)
//! and the [`PaperContext`] (options, run folder, console stages).
//!
//! A system takes part in the reproduction through its registry row's
//! `paper` field ([`PaperExperiments`]); the report layer assembles the
//! sections of every row in registry order. Nothing here names a system.

use std::cell::RefCell;
use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;
use thiserror::Error;

use crate::core::barrier::HocbfError;
use crate::core::simulate::SimError;
use crate::io::{IoError, RunFolder};
use crate::learn::LearnError;
use crate::learn::model::ModelError;
use crate::plot::PlotError;

/// Errors of `reproduce`.
#[derive(Debug, Error)]
pub enum ReportError {
    /// Training.
    #[error(transparent)]
    Learn(#[from] LearnError),
    /// Simulation.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Figures.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Files.
    #[error(transparent)]
    Io(#[from] IoError),
    /// Model file.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A barrier of an experiment.
    #[error(transparent)]
    Hocbf(#[from] HocbfError),
    /// A system's own error (loading a built-in scenario, an overtaking
    /// run, a safe-set figure, ...); systems convert theirs with a `From`
    /// impl beside their experiments.
    #[error(transparent)]
    System(Box<dyn std::error::Error + Send + Sync>),
    /// JSON encoding.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Options of `reproduce`.
#[derive(Clone, Debug)]
pub struct ReproduceOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Sample counts divided by 10 (the test suite's end-to-end run).
    pub quick: bool,
    /// Training seed.
    pub seed: u64,
    /// Sensor seeds of the closed-loop runs.
    pub sensor_seeds: Vec<u64>,
}

/// A system's experiments of the paper: the `paper` field of its registry row.
#[derive(Clone, Copy, Debug)]
pub struct PaperExperiments {
    /// How many console stages [`PaperExperiments::run`] announces with
    /// [`PaperContext::stage`] (the console shows `[k/N]`).
    pub stages: usize,
    /// Runs the experiments (writing model files and run folders into the
    /// context's folder) and returns their sections, in document order.
    pub run: fn(&PaperContext<'_>) -> Result<Vec<Section>, ReportError>,
}

/// Wall time of one stage of `reproduce`.
#[derive(Clone, Debug, Serialize)]
pub struct StageTime {
    /// Stage name, as shown on the console.
    pub stage: String,
    /// Wall seconds.
    pub seconds: f64,
}

/// Stage bookkeeping: `[k/N] name` on the console, wall time per stage.
struct Stages<'a> {
    progress: &'a dyn Fn(&str),
    total: usize,
    done: Vec<StageTime>,
    current: Option<(String, Instant)>,
}

impl Stages<'_> {
    fn start(&mut self, name: &str) {
        self.finish();
        let k = self.done.len() + 1;
        (self.progress)(&format!("[{k}/{}] {name}", self.total));
        self.current = Some((name.to_owned(), Instant::now()));
    }

    fn finish(&mut self) {
        if let Some((stage, t)) = self.current.take() {
            self.done.push(StageTime {
                stage,
                seconds: t.elapsed().as_secs_f64(),
            });
        }
    }
}

/// What an experiment runs with: the options, the run folder and the stages.
pub struct PaperContext<'a> {
    /// The options of `reproduce`.
    pub options: &'a ReproduceOptions,
    /// The run folder (every file written through it is in its manifest).
    pub folder: &'a RunFolder,
    stages: RefCell<Stages<'a>>,
}

impl<'a> PaperContext<'a> {
    /// The context of a run with `total` console stages, each announced to
    /// `progress` as `[k/N] name`.
    pub fn new(
        options: &'a ReproduceOptions,
        folder: &'a RunFolder,
        progress: &'a dyn Fn(&str),
        total: usize,
    ) -> Self {
        Self {
            options,
            folder,
            stages: RefCell::new(Stages {
                progress,
                total,
                done: Vec::new(),
                current: None,
            }),
        }
    }

    /// Ends the last stage; the wall time of every stage, in order.
    pub fn finish(self) -> Vec<StageTime> {
        let mut stages = self.stages.into_inner();
        stages.finish();
        stages.done
    }

    /// Starts the console stage `name` (ending the one before it).
    pub fn stage(&self, name: &str) {
        self.stages.borrow_mut().start(name);
    }

    /// The first sensor seed (figures of closed-loop runs draw it).
    pub fn first_sensor_seed(&self) -> u64 {
        self.options.sensor_seeds.first().copied().unwrap_or(0)
    }
}

/// The word of a claim: how our measurement compares with the paper's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Within the paper's figure (95 % intervals overlap; a closed-loop claim holds).
    Reproduced,
    /// Ours is better (our 95 % interval lies entirely on the better side).
    Better,
    /// Ours falls short (our 95 % interval lies entirely on the worse side; a closed-loop claim fails).
    Short,
}

impl Verdict {
    /// The word.
    pub fn word(self) -> &'static str {
        match self {
            Self::Reproduced => "reproduced",
            Self::Better => "better",
            Self::Short => "short",
        }
    }

    /// [`Verdict::Reproduced`] when `holds`, else [`Verdict::Short`] (a qualitative claim).
    pub fn of_claim(holds: bool) -> Self {
        if holds { Self::Reproduced } else { Self::Short }
    }
}

/// One row of the report's summary.
#[derive(Clone, Debug, Serialize)]
pub struct Claim {
    /// Where in the paper (`Table I`, `Fig. 6`, ...) or `ours`.
    pub source: String,
    /// What is claimed or measured.
    pub claim: String,
    /// The paper's figure.
    pub paper: String,
    /// Ours.
    pub ours: String,
    /// The word (`None`: nothing in the paper to compare with).
    pub verdict: Option<Verdict>,
    /// A large gap from the paper (the rules are in the report's glossary).
    pub large_gap: bool,
    /// Our addition (not a claim of the paper).
    pub addition: bool,
    /// Report section with the details.
    pub section: String,
    /// Why the verdict is *short*, in one sentence from the measurements
    /// (shown beside the verdict and in the section).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
}

impl Claim {
    /// A row of the summary; a row whose `source` is `ours` is our addition
    /// (not a claim of the paper). `section` is the id of the report section
    /// with the details.
    pub fn new(
        source: &str,
        section: &str,
        claim: String,
        paper: String,
        ours: String,
        verdict: Option<Verdict>,
        large_gap: bool,
    ) -> Self {
        Self {
            source: source.to_owned(),
            claim,
            paper,
            ours,
            verdict,
            large_gap,
            addition: source == OURS,
            section: section.to_owned(),
            why: None,
        }
    }

    /// The claim with the sentence that explains its *short* verdict (kept
    /// only when the verdict is short).
    pub fn because(mut self, why: impl FnOnce() -> String) -> Self {
        if self.verdict == Some(Verdict::Short) {
            self.why = Some(why());
        }
        self
    }
}

/// The source of our additions in the summary.
pub const OURS: &str = "ours";

/// A figure: file stem, figure group it is shown in, caption, SVG.
#[derive(Clone, Debug)]
pub struct Figure {
    /// File stem (`<stem>.svg`) and HTML id.
    pub stem: String,
    /// The group ([`Block::Figures`]) that shows it.
    pub group: String,
    /// Caption (inline markup).
    pub caption: String,
    /// The SVG text.
    pub svg: String,
}

/// One glossary row. Rows sort by `rank` (the report's own are listed in
/// `page`; equal ranks keep registry order), and consecutive rows of the
/// same term are one row, their meanings concatenated: a system adds to the
/// report's `features` (rank 190) and to the verdict rules (between 270 and 279).
#[derive(Clone, Debug)]
pub struct GlossaryEntry {
    /// Place in the glossary.
    pub rank: u16,
    /// The term.
    pub term: String,
    /// Its meaning (inline markup).
    pub meaning: String,
}

impl GlossaryEntry {
    /// Rows from `(rank, term, meaning)`.
    pub fn rows<'a>(rows: impl IntoIterator<Item = (u16, &'a str, String)>) -> Vec<Self> {
        rows.into_iter()
            .map(|(rank, term, meaning)| Self {
                rank,
                term: term.to_owned(),
                meaning,
            })
            .collect()
    }
}

/// One item of the report's settings list. Items sort by `rank` (the
/// report's own are 10, 20 and 60); items of equal rank are one item, their
/// texts concatenated in registry order.
#[derive(Clone, Debug)]
pub struct SettingsItem {
    /// Place in the list.
    pub rank: u16,
    /// The text (inline markup).
    pub text: String,
}

/// A table cell with an optional CSS class (`v-reproduced`, `v-better`, `v-short`, `gap`).
#[derive(Clone, Debug)]
pub struct Cell {
    /// The text (inline Markdown).
    pub text: String,
    /// Its CSS class (`v-short`, `gap`, ...; empty: none).
    pub class: &'static str,
}

impl From<String> for Cell {
    fn from(text: String) -> Self {
        Self { text, class: "" }
    }
}

impl From<&str> for Cell {
    fn from(text: &str) -> Self {
        Self {
            text: text.to_owned(),
            class: "",
        }
    }
}

/// A cell of `class`.
pub fn cell(text: impl Into<String>, class: &'static str) -> Cell {
    Cell {
        text: text.into(),
        class,
    }
}

/// The cell of a verdict (`ours only` without one).
pub fn verdict_cell(v: Option<Verdict>) -> Cell {
    match v {
        Some(v) => cell(
            v.word(),
            match v {
                Verdict::Reproduced => "v-reproduced",
                Verdict::Better => "v-better",
                Verdict::Short => "v-short",
            },
        ),
        None => cell("ours only", "v-none"),
    }
}

/// A cell flagged as a large gap from the paper.
pub fn gap_cell(text: String, gap: bool) -> Cell {
    if gap {
        cell(format!("{text} ⚠"), "gap")
    } else {
        text.into()
    }
}

/// A block of the document, rendered to HTML and Markdown alike. Text has
/// inline markup: `[label](#id)` links, `` `code` `` and `*emphasis*`.
#[derive(Clone, Debug)]
pub enum Block {
    /// Level, id, text.
    Heading(u8, String, String),
    /// A paragraph.
    Para(String),
    /// Header, rows, and whether columns of numbers are right-aligned.
    Table(Vec<String>, Vec<Vec<Cell>>, bool),
    /// A bulleted list.
    List(Vec<String>),
    /// Every figure of the group, in the order drawn.
    Figures(String),
    /// A collapsed part: summary, body.
    Details(String, Vec<Block>),
}

/// A heading of `level` with the HTML id `id`.
pub fn heading(level: u8, id: &str, text: impl Into<String>) -> Block {
    Block::Heading(level, id.to_owned(), text.into())
}

/// A paragraph.
pub fn para(text: impl Into<String>) -> Block {
    Block::Para(text.into())
}

/// A table of numbers: number-like cells right-aligned.
pub fn table(header: &[&str], rows: Vec<Vec<Cell>>) -> Block {
    Block::Table(header.iter().map(|h| (*h).to_owned()).collect(), rows, true)
}

/// A table of prose: every cell left-aligned.
pub fn text_table(header: &[&str], rows: Vec<Vec<Cell>>) -> Block {
    Block::Table(
        header.iter().map(|h| (*h).to_owned()).collect(),
        rows,
        false,
    )
}

/// A top-level entry of `results.json`: `key` and `value` as pretty JSON
/// (its fields in declaration order).
pub fn fact(key: &str, value: &impl Serialize) -> Result<(String, String), ReportError> {
    Ok((key.to_owned(), serde_json::to_string_pretty(value)?))
}

/// One part of the report, as an experiment returns it.
#[derive(Clone, Debug, Default)]
pub struct Section {
    /// Top-level entries of `results.json` in order: (key, the value as
    /// pretty JSON, [`fact`]).
    pub facts: Vec<(String, String)>,
    /// Claims of the paper (and our variants of them), listed in the verdict
    /// in section order.
    pub claims: Vec<Claim>,
    /// Measurements beyond the paper's claims (coverage, other systems),
    /// listed after every section's [`Section::claims`].
    pub extra_claims: Vec<Claim>,
    /// What the verdict's "ours" rows add, as phrases ("the ACC example").
    pub additions: Vec<String>,
    /// Entries of the contents: (id, title).
    pub contents: Vec<(String, String)>,
    /// Its part of the document.
    pub blocks: Vec<Block>,
    /// Its figures, in the order drawn.
    pub figures: Vec<Figure>,
    /// Figure groups listed under the report's Figures: (group, title).
    pub figure_groups: Vec<(String, String)>,
    /// Files written with the report: (name, contents).
    pub files: Vec<(String, String)>,
    /// Its glossary rows.
    pub glossary: Vec<GlossaryEntry>,
    /// Its items of the settings list.
    pub settings: Vec<SettingsItem>,
    /// Built-in scenarios it ran (the settings list names them).
    pub scenarios: Vec<String>,
    /// Files it writes, as the settings list names them (`` `table1*.csv` ``).
    pub file_names: Vec<String>,
    /// Its part of the text printed at the end.
    pub summary: String,
}
