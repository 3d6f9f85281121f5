//! Tables I and II of the paper (regular and irregular obstacle, the
//! paper's features and our default ones; `docs/method.md`, section 10) and
//! the Fig. 5 training scatters, with the coverage table beside them.

use std::fmt::Write as _;

use crate::learn::Measured;
use crate::learn::{LearnSettings, Trained, format_table};
use crate::paper::section::{
    Block, Claim, Figure, OURS, PaperContext, ReportError, Section, cell, fact, gap_cell, heading,
    para, table,
};
use crate::paper::study::{
    PaperTable, Study, comparison_block, comparison_csv, coverage_claim, features_name,
    features_phrase, iteration_notes, scaled, suffix, train_timed,
};
use crate::paper::verdict::{
    compare_rate, compare_share, interval_words, measured, measured_or_dash, rate_gap, share_gap,
    shortfall_note,
};
use crate::plot::thousands;
use crate::systems::unicycle::features::RobotFeatures;
use crate::systems::unicycle::figures::training_scatter_with_boundary_svg;
use crate::systems::unicycle::learning::RobotLearning;
use crate::systems::unicycle::model::{
    robot_model_file, settings_for_features, trained_constraint, training_setup,
};
use crate::systems::unicycle::run::TypeConstraint;
use crate::systems::unicycle::scenario::Scenario;

/// Table I of the paper.
pub const PAPER_TABLE_I: PaperTable = PaperTable {
    rows: &[
        (0.0665, 0.8490, "2k", "1k (20k)"),
        (0.0528, 0.9150, "0.8k", "0.2k (10k)"),
        (0.0058, 0.9600, "0.6k", "0.2k (60k)"),
    ],
    test: (0.0004, "25k"),
    generalization: (0.0, 1.0, "20k"),
    test_states: 25_000,
    generalization_states: 20_000,
};

/// Table II of the paper.
pub const PAPER_TABLE_II: PaperTable = PaperTable {
    rows: &[
        (0.0811, 0.8280, "5k", "1k (36k)"),
        (0.0109, 0.8400, "1.2k", "0.8k (90k)"),
        (0.0021, 0.9250, "1k", "0.2k (270k)"),
    ],
    test: (0.0004, "100k"),
    generalization: (0.0, 1.0, "100k"),
    test_states: 100_000,
    generalization_states: 100_000,
};

/// A trained robot study: the report's study, the surfaces and the setting.
pub(super) struct Studied {
    pub(super) study: Study,
    trained: Trained<[f64; 4]>,
    setting: RobotLearning,
}

impl Studied {
    /// The learned constraint of the study's obstacle type.
    pub(super) fn constraint(&self) -> Vec<TypeConstraint> {
        vec![trained_constraint(&self.setting, &self.trained)]
    }
}

/// The default features of `scenario`'s type ([`RobotFeatures::default_for`]).
pub(super) fn default_features(scenario: &Scenario) -> Result<RobotFeatures, ReportError> {
    let (setting, _) = training_setup(scenario)?;
    Ok(RobotFeatures::default_for(setting.disks().len()))
}

/// Trains the constraint of `scenario` with `features` and writes
/// `model_<scenario><suffix>.json`.
pub(super) fn run_study(
    ctx: &PaperContext<'_>,
    scenario: &Scenario,
    features: RobotFeatures,
) -> Result<Studied, ReportError> {
    let opts = ctx.options;
    let (setting, learn) = training_setup(scenario)?;
    let setting = setting.with_features(features);
    let learn = settings_for_features(scenario, features, learn);
    let mut learn: LearnSettings = scaled(learn, opts.quick);
    if opts.quick && setting.horizon > 1 {
        learn.max_iterations = learn.max_iterations.min(4);
    }
    let (trained, train_seconds) = train_timed(&setting, &learn, opts)?;
    let study = Study {
        scenario: scenario.name.clone(),
        features: setting.features.key().to_owned(),
        table: trained.table.clone(),
        evaluation: trained.evaluation.clone(),
        train_seconds,
        settings: learn.clone(),
    };
    let model = robot_model_file(scenario, &setting, &learn, &trained, opts.seed);
    ctx.folder.write(
        &format!(
            "model_{}{}.json",
            scenario.name,
            suffix(setting.features.key())
        ),
        model.to_json()?.as_bytes(),
    )?;
    Ok(Studied {
        study,
        trained,
        setting,
    })
}

/// The Fig. 5 slice: heading 0 (toward +x) and the fastest training speed.
fn scatter_slice(setting: &RobotLearning) -> (f64, f64) {
    (0.0, setting.speed[1])
}

/// The Fig. 5 scatter of one study: the iteration-3 samples (or the last
/// one's) with the final `H = 0` on the slice of [`scatter_slice`].
pub(super) fn scatter_figure(
    scenario: &Scenario,
    s: &Studied,
    stem: &str,
    what: &str,
) -> Result<Figure, ReportError> {
    let it = s.trained.samples.len().min(3).saturating_sub(1);
    let (theta, v) = scatter_slice(&s.setting);
    let surfaces = s.trained.final_surfaces();
    let samples = s.trained.samples.get(it).map_or(&[][..], |v| v.as_slice());
    let features = features_phrase(s.setting.features.key());
    Ok(Figure {
        stem: stem.into(),
        group: "fig5".into(),
        caption: format!(
            "{what} ({}, {features}): the training samples of iteration {} in the x-y plane (every heading and speed; blue feasible, red infeasible). Purple: H = 0 of the final learned constraint ({} surface(s); the admitted set is where every H_k >= 0) on the slice heading θ = {theta} rad (toward +x) and speed v = {v} m/s, ticks on the H < 0 side, not drawn inside the safe disks. Other headings and speeds have other slices, so red samples can lie on the H >= 0 side of this one{}",
            scenario.name,
            it + 1,
            surfaces.len(),
            if s.setting.features == RobotFeatures::Relative {
                "; a quadratic in the paper's raw features can also turn negative far from the obstacle (the generalization H >= 0 share measures it)."
            } else {
                "."
            }
        ),
        svg: training_scatter_with_boundary_svg(
            &format!(
                "{what}: {}, {features}, iteration {}",
                scenario.name,
                it + 1
            ),
            &s.setting,
            scenario.sensor.margin,
            samples,
            &surfaces,
            (theta, v),
            &format!("H = 0 at θ = {theta}, v = {v}"),
        )?,
    })
}

/// The four studies of Tables I and II.
pub(super) struct TableStudies<'a> {
    pub(super) regular: &'a Study,
    pub(super) regular_default: &'a Study,
    pub(super) irregular: &'a Study,
    pub(super) irregular_default: &'a Study,
}

/// One table of the report.
struct TableOf<'a> {
    /// Section id.
    id: &'static str,
    /// `Table I` or `Table II`.
    name: &'static str,
    /// Our default features (an addition), not the paper's.
    default: bool,
    /// Heading.
    title: String,
    /// Contents entry.
    entry: String,
    /// CSV file.
    file: String,
    study: &'a Study,
    paper: &'static PaperTable,
}

impl<'a> TableStudies<'a> {
    /// The tables in document order.
    fn tables(&self) -> [TableOf<'a>; 4] {
        let paper = |id, name, what: &str, horizon: &str, study, paper| TableOf {
            id,
            name,
            default: false,
            title: format!("{name}: {what}, {horizon}, the paper's features"),
            entry: format!("{name}: {what}, the paper's features"),
            file: format!("{id}.csv"),
            study,
            paper,
        };
        let default = |id: &'static str, name, of: &str, study: &'a Study, paper| TableOf {
            id,
            name,
            default: true,
            title: format!(
                "{name} with {} features (our default for {of})",
                study.features
            ),
            entry: format!("{name} with {} features (our default)", study.features),
            file: format!("{}_{}.csv", id.trim_end_matches("-default"), study.features),
            study,
            paper,
        };
        [
            paper(
                "table1",
                "Table I",
                "regular obstacle",
                "horizon 1",
                self.regular,
                &PAPER_TABLE_I,
            ),
            default(
                "table1-default",
                "Table I",
                "a single disk",
                self.regular_default,
                &PAPER_TABLE_I,
            ),
            paper(
                "table2",
                "Table II",
                "irregular obstacle",
                "horizon 60",
                self.irregular,
                &PAPER_TABLE_II,
            ),
            default(
                "table2-default",
                "Table II",
                "the pair",
                self.irregular_default,
                &PAPER_TABLE_II,
            ),
        ]
    }
}

/// The claims of one table: in-band test rate, generalization rate, `H >= 0` share.
fn table_claims(t: &TableOf<'_>) -> [Claim; 3] {
    let (study, paper, table, id) = (t.study, t.paper, t.name, t.id);
    let e = &study.evaluation;
    let with = if t.default {
        format!(", {} features (our default)", study.features)
    } else {
        String::new()
    };
    let source = if t.default { OURS } else { table };
    // (what, the paper's figure, its count, ours, the paper's states, a share: higher is better)
    let rows = [
        (
            "in-band test rate",
            paper.test.0,
            paper.test.1,
            &e.in_band_rate,
            paper.test_states,
            false,
        ),
        (
            "generalization rate",
            paper.generalization.0,
            paper.generalization.2,
            &e.generalization_rate,
            paper.generalization_states,
            false,
        ),
        (
            "H >= 0 on the generalization band",
            paper.generalization.1,
            paper.generalization.2,
            &e.generalization_h_nonnegative,
            paper.generalization_states,
            true,
        ),
    ];
    rows.map(|(what, figure, count, ours, states, share)| {
        Claim::new(
            source,
            id,
            format!("{table}{with}: {what}"),
            format!("{figure:.4} ({count})"),
            measured(ours),
            Some(if share {
                compare_share(figure, states, ours)
            } else {
                compare_rate(figure, states, ours)
            }),
            if share {
                share_gap(ours.value)
            } else {
                rate_gap(figure, ours.value)
            },
        )
        .because(|| table_why(what, ours, figure, states))
    })
}

/// Why a table claim falls short, from its counts.
fn table_why(what: &str, m: &Measured, figure: f64, paper_n: usize) -> String {
    let interval = interval_words(m, figure, paper_n);
    match what {
        "in-band test rate" => format!(
            "{} of {} in-band states inside H >= 0 went infeasible within the horizon; {interval}",
            thousands(m.count),
            thousands(m.of)
        ),
        "generalization rate" => format!(
            "{} of {} states with H >= 0 in the generalization band, beyond the training band the surface was fitted on, went infeasible; {interval}",
            thousands(m.count),
            thousands(m.of)
        ),
        _ => format!(
            "H < 0 on {} of {} states of the generalization band: the quadratic fitted inside the training band turns negative beyond it; {interval}",
            thousands(m.of - m.count.min(m.of)),
            thousands(m.of)
        ),
    }
}

/// The features as the model files name them: `z = (dx, dy, theta, v)`.
fn features_formula(features: RobotFeatures) -> String {
    format!("z = ({})", features.names().join(", "))
}

/// The features, coverage and training time of a study, under its table.
fn study_note(study: &Study) -> Block {
    let features = RobotFeatures::from_key(&study.features);
    let e = &study.evaluation;
    para(format!(
        "Features: {}: {}. Coverage {} (ours), kernel coverage {}. Training {:.1} s. The bracketed test counts are the states drawn; the rate is over the admissible ones (column 4).",
        features_name(&study.features),
        features.map_or(String::new(), features_formula),
        measured(&e.coverage),
        measured_or_dash(&e.kernel_coverage),
        study.train_seconds
    ))
}

/// The Tables I and II section: their claims, comparison tables, CSVs and
/// the Fig. 5 scatters (`figures`).
pub(super) fn tables_section(
    s: &TableStudies<'_>,
    figures: Vec<Figure>,
) -> Result<Section, ReportError> {
    let tables = s.tables();
    let mut section = Section {
        facts: vec![
            fact("regular", s.regular)?,
            fact("regular_default", s.regular_default)?,
            fact("irregular", s.irregular)?,
            fact("irregular_default", s.irregular_default)?,
        ],
        additions: vec!["the default feature maps".into()],
        contents: tables
            .iter()
            .map(|t| (t.id.to_owned(), t.entry.clone()))
            .collect(),
        figures,
        file_names: vec!["`table1*.csv`".into(), "`table2*.csv`".into()],
        ..Section::default()
    };
    // The claims in the summary's order: the paper's features, then the defaults.
    for t in tables
        .iter()
        .filter(|t| !t.default)
        .chain(tables.iter().filter(|t| t.default))
    {
        section.claims.extend(table_claims(t));
    }
    for t in &tables {
        section
            .files
            .push((t.file.clone(), comparison_csv(t.study, t.paper)));
        section.blocks.push(heading(2, t.id, t.title.clone()));
        section.blocks.push(comparison_block(t.study, t.paper));
        section.blocks.push(study_note(t.study));
        section.blocks.extend(iteration_notes(t.study));
        if let Some(g) = shortfall_note(&section.claims, t.id) {
            section.blocks.push(g);
        }
        let _ = if t.default {
            writeln!(
                section.summary,
                "{} with {} features (our default):",
                t.name, t.study.features
            )
        } else {
            writeln!(section.summary, "{} ({}):", t.name, t.study.scenario)
        };
        section
            .summary
            .push_str(&format_table(&t.study.table, &t.study.evaluation));
    }
    Ok(section)
}

/// The coverage section (ours): every metric of the four studies side by side.
pub(super) fn coverage_section(s: &TableStudies<'_>) -> Section {
    let tables = s.tables();
    let extra_claims = tables
        .iter()
        .map(|t| coverage_claim(t.study, "extra"))
        .collect();
    let rows = tables
        .iter()
        .map(|t| {
            let (st, p) = (t.study, t.paper);
            let e = &st.evaluation;
            vec![
                cell(st.scenario.clone(), ""),
                st.features.clone().into(),
                measured(&e.coverage).into(),
                measured_or_dash(&e.kernel_coverage).into(),
                gap_cell(
                    measured(&e.in_band_rate),
                    rate_gap(p.test.0, e.in_band_rate.value),
                ),
                gap_cell(
                    measured(&e.generalization_rate),
                    rate_gap(p.generalization.0, e.generalization_rate.value),
                ),
                gap_cell(
                    measured(&e.generalization_h_nonnegative),
                    share_gap(e.generalization_h_nonnegative.value),
                ),
                st.table.len().to_string().into(),
                format!("{:.1}", st.train_seconds).into(),
            ]
        })
        .collect();
    Section {
        extra_claims,
        additions: vec!["coverage".into()],
        contents: vec![("extra".into(), "Coverage and the other metrics".into())],
        blocks: vec![
            heading(
                2,
                "extra",
                "Coverage and the other metrics (coverage is ours)",
            ),
            table(
                &[
                    "scenario",
                    "features",
                    "coverage",
                    "kernel coverage",
                    "in-band rate",
                    "generalization rate",
                    "H >= 0 (gen.)",
                    "surfaces",
                    "training [s]",
                ],
                rows,
            ),
            para(
                "The rate counts only admissible states and the learned rows decide which states are admissible, so a conservative surface has a low rate and a low coverage; read the two together (docs/method.md, section 9). Coverage is of the states the plain QP keeps feasible for the horizon; kernel coverage is of the states from which some control sequence does (the viability oracle, section 9.1). \"surfaces\" is the number of iterations run.",
            ),
        ],
        ..Section::default()
    }
}
