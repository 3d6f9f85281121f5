//! The overtaking experiment of `feasible reproduce` (paper §V-B, Fig. 8):
//! the overtaking constraint trained with the paper's features
//! ([`CarFeatures::Relative`]) and with the scenario's own (the default),
//! then the plain CBF-QP and each learned constraint in closed loop. The
//! registry row's `paper` field is [`EXPERIMENTS`].

use crate::core::closed_loop::ControllerKind;
use std::fmt::Write as _;

use serde::Serialize;

use crate::core::learned::Hypersurface;
use crate::io::IoError;
use crate::learn::IterationRow;
use crate::paper::section::{
    Block, Claim, Figure, GlossaryEntry, PaperContext, PaperExperiments, ReportError, Section,
    SettingsItem, Verdict, cell, fact, heading, para, table,
};
use crate::paper::study::{
    PAPER_FEATURES, Study, combine_text, coverage_claim, features_name, features_phrase, file_stem,
    iteration_block, iteration_notes, keys, scaled, suffix, train_timed, yes_no,
};
use crate::paper::verdict::{fmt_rate, measured, measured_or_dash, shortfall_note};
use crate::plot::thousands;
use crate::systems::car::run::{CarRunError, OVERTAKING_FILES};
use crate::systems::car::{
    CarFeatures, CarLearning, DrivingScenario, OvertakingReport, car_model_file, run_overtaking,
};

/// The overtaking experiment: 3 console stages (two trainings, the runs).
pub const EXPERIMENTS: PaperExperiments = PaperExperiments {
    stages: 3,
    run: experiments,
};

impl From<CarRunError> for ReportError {
    fn from(e: CarRunError) -> Self {
        Self::System(Box::new(e))
    }
}

/// The paper's overtaking claim: about this many iterations to a rate below
/// [`OVERTAKING_EPS`] (§V-B).
pub const PAPER_OVERTAKING_ITERATIONS: usize = 6;

/// The rate of the paper's overtaking claim (§V-B).
pub const OVERTAKING_EPS: f64 = 0.001;

/// One overtaking run.
#[derive(Clone, Debug, Serialize)]
pub struct OvertakingRun {
    /// `plain`, `learned` (the paper's features) or `learned (polar)` (the named features).
    pub controller: String,
    /// Features of the learned rows (`none` for the plain QP).
    pub features: String,
    /// The run's report.
    pub report: OvertakingReport,
    /// Overtook (`OvertakingReport::succeeded`).
    pub overtook: bool,
}

/// An overtaking study: the scenario it trained on (its
/// `training.features` name the map), the study and the learned surfaces.
struct DrivingStudied {
    scenario: DrivingScenario,
    study: Study,
    surfaces: Vec<Hypersurface>,
}

/// The overtaking scenario learning with `features` and otherwise its own
/// training settings; `feature_scale` (one divisor per feature of the
/// scenario's map, or none) becomes `[]` when the map changes. Validated.
fn driving_with(
    driving: &DrivingScenario,
    features: CarFeatures,
) -> Result<DrivingScenario, ReportError> {
    let mut s = driving.clone();
    if s.training.features != features {
        s.training.features = features;
        s.training.feature_scale.clear();
    }
    s.validate()?;
    Ok(s)
}

/// Trains the overtaking constraint of `driving` (its `training.features`)
/// and writes `model_overtaking{suffix}.json`.
fn run_driving_study(
    driving: &DrivingScenario,
    ctx: &PaperContext<'_>,
) -> Result<DrivingStudied, ReportError> {
    let (opts, folder) = (ctx.options, ctx.folder);
    let learn = scaled(driving.training.learn_settings(), opts.quick);
    let (trained, train_seconds) = train_timed(&CarLearning::new(driving), &learn, opts)?;
    let model = car_model_file(driving, &learn, &trained, opts.seed);
    let key = driving.training.features.key();
    folder.write(
        &format!("model_{}{}.json", driving.name, suffix(key)),
        model.to_json()?.as_bytes(),
    )?;
    Ok(DrivingStudied {
        scenario: driving.clone(),
        surfaces: model.hypersurfaces(),
        study: Study {
            scenario: driving.name.clone(),
            features: key.to_owned(),
            table: model.table,
            evaluation: model.evaluation,
            train_seconds,
            settings: learn,
        },
    })
}

/// Trains with the paper's features and the default ones, runs the plain
/// QP and each learned constraint, and returns the overtaking section.
fn experiments(ctx: &PaperContext<'_>) -> Result<Vec<Section>, ReportError> {
    let (opts, folder) = (ctx.options, ctx.folder);
    let mut figures = Vec::new();
    // Fig. 8: overtaking, trained with the paper's features and with the
    // scenario's own (the default), then plain and with each learned constraint.
    // The paper's claims are judged with the paper's closed loop.
    let mut driving = DrivingScenario::load("overtaking")?;
    driving.closed_loop.controller = ControllerKind::Paper;
    let drive_default_features = driving.training.features;
    ctx.stage("Fig. 8 (overtaking: training, the paper's features)");
    let drive_paper = run_driving_study(&driving_with(&driving, CarFeatures::Relative)?, ctx)?;
    ctx.stage(&format!(
        "Fig. 8 (overtaking: training, {} features: the default)",
        drive_default_features.key()
    ));
    let drive_default = run_driving_study(&driving, ctx)?;
    ctx.stage("Fig. 8 (overtaking: plain and learned runs)");
    let default_name = format!("learned ({})", drive_default_features.key());
    let drive_runs = [
        ("plain", "the plain CBF-QP".to_owned(), &driving, None),
        (
            "learned",
            format!(
                "learned constraint, {}",
                features_phrase(CarFeatures::Relative.key())
            ),
            &drive_paper.scenario,
            Some(drive_paper.surfaces.as_slice()),
        ),
        (
            default_name.as_str(),
            format!(
                "learned constraint, {}, the default",
                features_phrase(drive_default_features.key())
            ),
            &drive_default.scenario,
            Some(drive_default.surfaces.as_slice()),
        ),
    ];
    let mut overtaking = Vec::new();
    for (name, what, scenario, surfaces) in drive_runs {
        let stem = file_stem(name);
        let sub = format!("overtaking_{stem}");
        for file in OVERTAKING_FILES {
            folder.record(&format!("{sub}/{file}"))?;
        }
        let dir = opts.out.join(&sub);
        let report = run_overtaking(scenario, surfaces, &dir)?;
        for (file, shows) in [
            ("snapshots.svg", "snapshots at the paper's times"),
            (
                "controls.svg",
                &*format!(
                    "controls, speed and lateral position against time, bounds dashed (the speed axis is zoomed to the run: a bound far from every speed, such as v_min = {} m/s, lies off it)",
                    driving.limits.v_min
                ),
            ),
        ] {
            let svg = std::fs::read_to_string(dir.join(file)).map_err(|source| IoError::Os {
                path: dir.join(file),
                source,
            })?;
            figures.push(Figure {
                stem: format!("fig8_overtaking_{stem}_{}", file.trim_end_matches(".svg")),
                group: "fig8".into(),
                caption: format!(
                    "Fig. 8 ({what}): overtaking, {shows}. {}",
                    overtaking_text(&report)
                ),
                svg,
            });
        }
        overtaking.push(OvertakingRun {
            controller: name.to_owned(),
            features: surfaces
                .map_or("none", |_| scenario.training.features.key())
                .to_owned(),
            overtook: report.succeeded(driving.ego.v_desired),
            report,
        });
    }
    Ok(vec![section(
        ctx,
        &drive_paper.study,
        &drive_default.study,
        overtaking,
        figures,
    )?])
}

/// An overtaking run in words.
fn overtaking_text(p: &OvertakingReport) -> String {
    format!(
        "{}: {}; min clearance to the other car's disk {:.2} m, min margin to the road edges {:.2} m; {}; final speed {:.2} m/s at y = {:.2} m{}",
        if p.learned {
            "With the learned constraint"
        } else {
            "Plain CBF-QP"
        },
        match p.infeasible_at {
            Some(t) => format!("QP infeasible at t = {t:.1} s"),
            None => format!("all {} QPs feasible", p.steps),
        },
        p.min_clearance,
        p.min_edge_margin,
        if p.passed {
            "passed the other car"
        } else {
            "did not pass the other car"
        },
        p.final_speed,
        p.final_y,
        if p.relaxed_steps + p.conflict_steps > 0 {
            format!(
                "; {} steps with a learned row relaxed outside H >= 0, {} relaxed on conflict",
                p.relaxed_steps, p.conflict_steps
            )
        } else {
            String::new()
        }
    )
}

/// An overtaking run's outcome in a few words: `all 120 QPs feasible, overtook`.
fn overtaking_outcome(o: &OvertakingRun) -> String {
    let r = &o.report;
    // A feasible QP with the learned row relaxed (H < 0 at the state, or in
    // conflict) is not the hard constraint the paper enforces: say how often.
    let relaxed = match (r.relaxed_steps, r.conflict_steps) {
        (0, 0) => String::new(),
        (k, 0) => format!(" (the learned row relaxed on {k} of them: H < 0)"),
        (k, c) => format!(
            " (the learned row relaxed on {k} of them: H < 0, {c} more in conflict with the other rows)"
        ),
    };
    format!(
        "{}, {}",
        match r.infeasible_at {
            Some(t) => format!("QP infeasible at t = {t:.1} s"),
            None => format!("all {} QPs feasible{relaxed}", r.steps),
        },
        if o.overtook {
            "overtook"
        } else {
            "did not overtake"
        }
    )
}

/// The first iteration of `study` whose rate is below [`OVERTAKING_EPS`].
fn first_below(study: &Study) -> Option<&IterationRow> {
    study
        .table
        .iter()
        .find(|row| row.infeasibility_rate < OVERTAKING_EPS)
}

/// [`first_below`] in words: `iteration 6 (rate 0.0008, 18 of 21,629)`.
fn first_below_text(study: &Study) -> String {
    match first_below(study) {
        Some(row) => format!(
            "iteration {} (rate {}, {} of {})",
            row.iteration,
            fmt_rate(row.infeasibility_rate),
            thousands(row.infeasible),
            thousands(row.admissible)
        ),
        None => format!(
            "not within {} iterations (last rate {})",
            study.table.len(),
            study
                .table
                .last()
                .map_or("-".into(), |row| fmt_rate(row.infeasibility_rate))
        ),
    }
}

/// `relative (the paper's)` or `polar (our default)` for an overtaking study.
fn overtaking_features_label(study: &Study) -> String {
    if study.features == PAPER_FEATURES {
        features_name(&study.features)
    } else {
        format!("{} (our default)", study.features)
    }
}

/// The car features by key as the model files name them: `z = (x - xo, ...)`.
fn car_features_formula(key: &str) -> String {
    CarFeatures::from_key(key).map_or_else(
        || key.to_owned(),
        |f| format!("z = ({})", f.names().join(", ")),
    )
}

/// The claims of Fig. 8 and §V-B: judged on the paper's features, our default shown beside.
fn claims(paper: &Study, default: &Study, runs: &[OvertakingRun]) -> Vec<Claim> {
    let mut out = Vec::new();
    let run_of = |controller: &str| runs.iter().find(|o| o.controller == controller);
    let default_name = format!("learned ({})", default.features);
    let default_phrase = format!("{} features", default.features);
    if let (Some(p), Some(l)) = (run_of("plain"), run_of("learned")) {
        let ok = p.report.infeasible_at.is_some() && l.overtook;
        let mut ours = format!(
            "plain: {}; learned (the paper's features): {}",
            p.report
                .infeasible_at
                .map_or("every QP feasible".into(), |t| format!(
                    "infeasible at t = {t:.1} s"
                )),
            overtaking_outcome(l)
        );
        if let Some(d) = run_of(&default_name) {
            let _ = write!(
                ours,
                "; our default beside, not judged: {default_name}: {}",
                overtaking_outcome(d)
            );
        }
        out.push(Claim::new(
            "Fig. 8",
            "overtaking",
            "overtaking: the plain QP goes infeasible; with the learned constraint every QP is feasible and the ego overtakes".into(),
            "plain infeasible; learned overtakes".into(),
            ours,
            Some(Verdict::of_claim(ok)),
            !ok,
        )
        .because(|| {
            let mut why = Vec::new();
            if p.report.infeasible_at.is_none() {
                why.push("the plain QP stayed feasible, so the scenario did not force the infeasibility the paper shows".to_owned());
            }
            if let Some(t) = l.report.infeasible_at {
                why.push(format!("with the learned rows the QP turned infeasible at t = {t:.1} s"));
            } else if !l.overtook {
                why.push("with the learned rows the ego stayed behind the other car to t_f".to_owned());
            }
            why.join("; ")
        }));
    }
    let p = PAPER_OVERTAKING_ITERATIONS;
    let below = first_below(paper);
    out.push(Claim::new(
        "§V-B",
        "overtaking",
        format!("overtaking: the rate falls below {OVERTAKING_EPS} in about {p} iterations"),
        format!("about {p} iterations"),
        format!(
            "the paper's features: {}; our default beside, not judged: {default_phrase}: {}",
            first_below_text(paper),
            first_below_text(default)
        ),
        Some(match below {
            Some(row) if row.iteration + 2 < p => Verdict::Better,
            Some(row) if row.iteration <= p + 2 => Verdict::Reproduced,
            _ => Verdict::Short,
        }),
        below.is_none(),
    )
    .because(|| match below {
        Some(row) => format!(
            "with the paper's features the rate first fell below {OVERTAKING_EPS} at iteration {}, more than two after the paper's {p}",
            row.iteration
        ),
        None => format!(
            "with the paper's features the rate stayed at or above {OVERTAKING_EPS} through its {} iterations (the table under Iterations shows each)",
            paper.table.len()
        ),
    }));
    out
}

/// The overtaking section: both studies, their iterations, the runs and Fig. 8.
fn section(
    ctx: &PaperContext<'_>,
    paper: &Study,
    default: &Study,
    runs: Vec<OvertakingRun>,
    figures: Vec<Figure>,
) -> Result<Section, ReportError> {
    let claims = claims(paper, default, &runs);
    let mut blocks = Vec::new();
    blocks.push(heading(2, "overtaking", "Overtaking: Fig. 8 (paper §V-B)"));
    blocks.push(para(format!(
        "The paper: about {PAPER_OVERTAKING_ITERATIONS} iterations bring the rate below {OVERTAKING_EPS}; without the learned constraint the QP goes infeasible, with it the ego overtakes and every QP is feasible. Ours, training seed {}, the scenario's training settings with two feature maps: the paper's (`{}`: relative position and velocity of the other car, heading; the verdict is judged on these) and the scenario's own, our default (`{}`). Surfaces: {} (docs/method.md, section 8.9).",
        ctx.options.seed,
        car_features_formula(&paper.features),
        car_features_formula(&default.features),
        combine_text(&paper.settings),
    )));
    blocks.push(studies_table(paper, default));
    for (id, study) in [("overtaking-paper", paper), ("overtaking-default", default)] {
        blocks.push(heading(
            3,
            id,
            format!("Iterations, {}", overtaking_features_label(study)),
        ));
        blocks.push(iteration_block(study));
        blocks.extend(iteration_notes(study));
    }
    if let Some(g) = shortfall_note(&claims, "overtaking") {
        blocks.push(g);
    }
    blocks.push(para(format!(
        "The runs: the plain CBF-QP, the learned constraint with the paper's features (`learned`) and with {} (`{}`); figures in [Fig. 8](#figures-fig8).",
        features_phrase(&default.features),
        format_args!("learned ({})", default.features)
    )));
    blocks.push(runs_table(&runs));

    let summaries: Vec<(String, String, bool)> = runs
        .iter()
        .map(|o| (o.controller.clone(), o.report.summary(), o.overtook))
        .collect();
    Ok(Section {
        facts: vec![
            fact("overtaking", paper)?,
            fact("overtaking_default", default)?,
            fact("overtaking_runs", &summaries)?,
            fact("overtaking_reports", &runs)?,
        ],
        extra_claims: vec![
            coverage_claim(paper, "overtaking"),
            coverage_claim(default, "overtaking"),
        ],
        claims,
        contents: vec![(
            "overtaking".into(),
            format!(
                "Overtaking: Fig. 8, the paper's features and {} (our default)",
                default.features
            ),
        )],
        blocks,
        figures,
        figure_groups: vec![("fig8".into(), "Fig. 8: overtaking".into())],
        glossary: glossary(default),
        settings: vec![SettingsItem {
            rank: 30,
            text: format!(
                "; overtaking: the scenario's `training.features` ({}), and the paper's ({}, `training.feature_scale` = [], the scenario's other training settings)",
                default.features, paper.features
            ),
        }],
        scenarios: vec![paper.scenario.clone()],
        ..Section::default()
    })
}

/// The overtaking rows of the glossary (ranks between the report's own, see [`GlossaryEntry`]).
fn glossary(default: &Study) -> Vec<GlossaryEntry> {
    GlossaryEntry::rows([
        (160, "min edge margin / passed / overtook", "overtaking: the smallest distance of the ego's centre band to the road edges (>= 0: on the road); leading the other car by the pass margin at t_f; overtook = every QP feasible, clear, on the road, passed and back to the desired speed (docs/method.md, section 9)".to_owned()),
        (170, "relaxed steps / relaxed on conflict", "overtaking: steps with a learned row relaxed because H < 0 (docs/method.md, section 8.7), and steps whose learned rows were relaxed because they made the QP infeasible (section 8.9)".to_owned()),
        (190, "features", format!(". Overtaking: {}, `relative` the paper's; *our default* is the scenario's `training.features` ({})",
            keys(CarFeatures::ALL.iter().map(|f| f.key())),
            default.features)),
        (272, "reproduced / better / short", format!(" The overtaking iteration count (judged on the paper's features): *reproduced* within 2 of the paper's {PAPER_OVERTAKING_ITERATIONS}, *better* below, *short* above or never.")),
    ])
}

/// Both overtaking studies side by side: the first iteration below
/// [`OVERTAKING_EPS`] and the final metrics.
fn studies_table(paper: &Study, default: &Study) -> Block {
    table(
        &[
            "features",
            &format!("first iteration below {OVERTAKING_EPS}"),
            "iterations run",
            "test (in band)",
            "generalization rate",
            "H >= 0 (gen.)",
            "coverage (ours)",
            "kernel coverage (ours)",
            "training [s]",
        ],
        [paper, default]
            .iter()
            .map(|s| {
                let e = &s.evaluation;
                vec![
                    cell(overtaking_features_label(s), ""),
                    first_below(s)
                        .map_or("never".into(), |row| row.iteration.to_string())
                        .into(),
                    s.table.len().to_string().into(),
                    measured(&e.in_band_rate).into(),
                    measured(&e.generalization_rate).into(),
                    measured(&e.generalization_h_nonnegative).into(),
                    measured(&e.coverage).into(),
                    measured_or_dash(&e.kernel_coverage).into(),
                    format!("{:.1}", s.train_seconds).into(),
                ]
            })
            .collect(),
    )
}

/// Every overtaking run: feasibility, clearances, speeds, relaxed rows, overtook.
fn runs_table(runs: &[OvertakingRun]) -> Block {
    table(
        &[
            "controller",
            "features",
            "every QP feasible",
            "first infeasible QP [s]",
            "QPs",
            "min clearance [m]",
            "min edge margin [m]",
            "passed",
            "final v [m/s]",
            "final y [m]",
            "min v [m/s]",
            "relaxed steps",
            "relaxed on conflict",
            "overtook",
        ],
        runs.iter()
            .map(|o| {
                let p = &o.report;
                vec![
                    cell(o.controller.clone(), ""),
                    o.features.clone().into(),
                    yes_no(p.all_feasible).into(),
                    p.infeasible_at
                        .map_or("-".into(), |t| format!("{t:.1}"))
                        .into(),
                    p.steps.to_string().into(),
                    format!("{:.3}", p.min_clearance).into(),
                    format!("{:.3}", p.min_edge_margin).into(),
                    yes_no(p.passed).into(),
                    format!("{:.2}", p.final_speed).into(),
                    format!("{:.2}", p.final_y).into(),
                    format!("{:.2}", p.min_speed).into(),
                    p.relaxed_steps.to_string().into(),
                    p.conflict_steps.to_string().into(),
                    cell(
                        yes_no(o.overtook),
                        if o.overtook {
                            "v-reproduced"
                        } else {
                            "v-short"
                        },
                    ),
                ]
            })
            .collect(),
    )
}
