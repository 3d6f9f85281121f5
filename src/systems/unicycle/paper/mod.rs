//! The robot's experiments of `feasible reproduce` (paper §V-A): Fig. 4
//! ([`fig4`]), Tables I and II with the Fig. 5 scatters ([`tables`]), and
//! the closed loops of Figs. 6 and 7 ([`closed_loop`], counted by
//! [`outcomes`]), each with the paper's features and the default ones of
//! [`RobotFeatures::default_for`]. The registry row's `paper` field is
//! [`EXPERIMENTS`].

use crate::core::closed_loop::ControllerKind;
use crate::paper::section::{
    GlossaryEntry, PaperContext, PaperExperiments, ReportError, Section, SettingsItem,
};
use crate::paper::study::{keys, suffix};
use crate::systems::unicycle::features::RobotFeatures;
use crate::systems::unicycle::run::COLLISION_TOLERANCE;
use crate::systems::unicycle::scenario::Scenario;

pub mod closed_loop;
pub mod fig4;
pub mod outcomes;
pub mod tables;

use tables::{
    TableStudies, coverage_section, default_features, run_study, scatter_figure, tables_section,
};

/// The robot's experiments: 7 console stages (Fig. 4, two per table, Figs. 6 and 7).
pub const EXPERIMENTS: PaperExperiments = PaperExperiments {
    stages: 7,
    run: experiments,
};

/// What the map markers mean (for captions).
const MARKERS: &str = "▷ start (pointing along the start heading), ★ destination, ● arrived, × QP infeasible, ■ stalled, ◆ timed out; a run that arrived is drawn up to its arrival";

/// Runs Fig. 4, Table I, Fig. 6, Table II and Fig. 7 in that order; returns
/// the Tables, coverage and closed-loop sections.
fn experiments(ctx: &PaperContext<'_>) -> Result<Vec<Section>, ReportError> {
    // The paper's claims are judged with the paper's closed loop; Figs. 6
    // and 7 add our default one beside it.
    let mut regular = Scenario::load("robot-regular")?;
    let mut irregular = Scenario::load("robot-irregular")?;
    regular.closed_loop.controller = ControllerKind::Paper;
    irregular.closed_loop.controller = ControllerKind::Paper;
    let reg_default = default_features(&regular)?;
    let irr_default = default_features(&irregular)?;
    let (fig4, mut loop_figures) = fig4::run(ctx, &regular)?;

    // Table I and Fig. 5, with the paper's features and with the default ones.
    ctx.stage("Table I (robot-regular, paper features)");
    let reg = run_study(ctx, &regular, RobotFeatures::Relative)?;
    let mut scatters = vec![scatter_figure(
        &regular,
        &reg,
        "fig5_training_regular",
        "Fig. 5",
    )?];
    ctx.stage(&format!(
        "Table I (robot-regular, {} features: the default)",
        reg_default.key()
    ));
    let regd = run_study(ctx, &regular, reg_default)?;
    scatters.push(scatter_figure(
        &regular,
        &regd,
        &format!("fig5_training_regular{}", suffix(reg_default.key())),
        "Fig. 5",
    )?);

    let mut outcomes = Vec::new();
    loop_figures.extend(closed_loop::fig6(
        ctx,
        &regular,
        &closed_loop::LearnedConstraints {
            paper: &reg.constraint(),
            default_key: reg_default.key(),
            default: &regd.constraint(),
        },
        &mut outcomes,
    )?);

    // Table II.
    ctx.stage("Table II (robot-irregular, paper features)");
    let irr = run_study(ctx, &irregular, RobotFeatures::Relative)?;
    scatters.push(scatter_figure(
        &irregular,
        &irr,
        "fig5_training_irregular",
        "Irregular twin of Fig. 5",
    )?);
    ctx.stage(&format!(
        "Table II (robot-irregular, {} features: the default)",
        irr_default.key()
    ));
    let irrd = run_study(ctx, &irregular, irr_default)?;
    loop_figures.push(closed_loop::fig7(
        ctx,
        &irregular,
        &closed_loop::LearnedConstraints {
            paper: &irr.constraint(),
            default_key: irr_default.key(),
            default: &irrd.constraint(),
        },
        &mut outcomes,
    )?);

    let studies = TableStudies {
        regular: &reg.study,
        regular_default: &regd.study,
        irregular: &irr.study,
        irregular_default: &irrd.study,
    };
    let tables = tables_section(&studies, scatters)?;
    let coverage = coverage_section(&studies);
    let mut closed = closed_loop::section(
        ctx,
        closed_loop::ClosedLoop {
            fig4,
            outcomes,
            figures: loop_figures,
            regular_default: reg_default.key().to_owned(),
            irregular_default: irr_default.key().to_owned(),
        },
    )?;
    closed.glossary = glossary(reg_default, irr_default);
    closed.settings = settings(reg_default, irr_default);
    closed.scenarios = vec![regular.name.clone(), irregular.name.clone()];
    Ok(vec![tables, coverage, closed])
}

/// The robot's glossary rows: what is admissible and the bands of Tables I
/// and II, the closed-loop terms, its feature maps (ranks between the
/// report's own, see [`GlossaryEntry`]).
fn glossary(reg_default: RobotFeatures, irr_default: RobotFeatures) -> Vec<GlossaryEntry> {
    let rows: [(u16, &str, String); 16] = [
        (30, "admissible", "a state inside the sets the HOCBFs keep invariant (b >= 0 and ψ1 >= 0 for every disk of the type) and with every learned H_k >= 0 so far; only admissible states are labelled (docs/method.md, section 8.3)".into()),
        (40, "in band / test (in band)", "states drawn in the sampling band (distance 7-13 m to the nearest centre); the final test draws batches until it holds at least the paper's count of admissible states".into()),
        (50, "generalization", "states of the band outside the sampling band (distance 13-32 m): their infeasibility rate, and the share with H >= 0".into()),
        (60, "H >= 0 (gen.)", "among generalization states with b >= 0 and ψ1 >= 0 for every disk, the share with every H_k >= 0 (the paper's \"accuracy 100 % (i.e. H >= 0)\")".into()),
        (130, "controller", "`plain`: the CBF-CLF-QP (overtaking: CBF-QP) without learned rows; `learned`: with the learned constraint, the paper's features; `learned (polar)` and the like: with the named features; all of these run the paper's closed loop; `..., default controller`: the same rows in our default closed loop (sampled-data check, deadlock escape, detour tie-break, learned rows relaxed on conflict; docs/method.md, sections 2.1 and 4.1)".into()),
        (140, "min clearance [m]", format!("the smallest distance to the safe circle of any obstacle (or the other car's covering disk) over the run, measured at eight points of every step; any negative value is a collision (COLLISION_TOLERANCE = {COLLISION_TOLERANCE}; the Monte-Carlo study counts the same way)")),
        (150, "final distance [m]", "distance to the destination at the last recorded state".into()),
        (190, "features", format!(". Robot: {}, `relative` the paper's; *our default* is what `RobotFeatures::default_for` picks for the type's number of disks ({} for a single disk, {} for the irregular pair)",
            keys(RobotFeatures::ALL.iter().map(|f| f.key())),
            reg_default.key(),
            irr_default.key())),
        (200, "feasible / clear / arrived", "every QP of the run feasible / minimum clearance to every obstacle not negative / within the arrival radius (1 m) of the destination by t_f; \"feasible, clear and arrived\" is the closed-loop success (docs/method.md, section 9)".into()),
        (210, "outcome: arrived", "the run reached its destination (feasible throughout)".into()),
        (220, "outcome: infeasible", "a QP turned infeasible; the run stops there (a red × on figures)".into()),
        (230, "outcome: stalled", "the robot stopped short of the destination: slower than the stall speed for the stall time (docs/method.md, section 11.4); ■ on figures, at the start of the stall".into()),
        (240, "outcome: timed_out", "still on its way at t_f; ◆ on figures".into()),
        (250, "sensor seed", "seed of the sensor's noise; the closed-loop tables count every seed, the figures show the first".into()),
        (260, "default controller", "our closed loop, the default of `simulate` and `montecarlo` (`[closed_loop] controller = \"default\"`; `\"paper\"` or `--controller paper` is the paper's): every step's control is checked over the step and re-solved with a margin when a barrier would dip below 0 between samples; a standstill held by a barrier row is escaped; the heading CLF aims past a disk's shadow within v_max / u1_max = 10 m (the detour tie-break); learned rows that conflict with the hard rows are relaxed for that step (docs/method.md, sections 2.1, 4 and 4.1)".into()),
        (271, "reproduced / better / short", " Closed loops: *reproduced* when the claim holds on every run counted (Fig. 7: every QP feasible, no collision, and more than half of the runs arrive, the paper's \"in most cases\"), else *short*.".into()),
    ];
    GlossaryEntry::rows(rows)
}

/// The robot's items of the settings list (ranks 30-50, see [`SettingsItem`]).
fn settings(reg_default: RobotFeatures, irr_default: RobotFeatures) -> Vec<SettingsItem> {
    [
        (30, format!(
            "default features (`RobotFeatures::default_for`): {} for a single disk, {} for the irregular pair",
            reg_default.key(),
            irr_default.key()
        )),
        (40, "the paper's claims are judged with the paper's closed loop (`--controller paper`); the `default controller` rows beside them run our default closed loop".into()),
        (50, "Fig. 5 slice: heading θ = 0 (toward +x), speed = the fastest training speed".into()),
    ]
    .into_iter()
    .map(|(rank, text)| SettingsItem { rank, text })
    .collect()
}
