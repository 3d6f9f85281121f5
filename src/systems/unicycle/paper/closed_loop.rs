//! The closed loops of the paper: destinations a–h on robot-regular
//! (Fig. 6) and the irregular cases 1 and 2 (Fig. 7), in the paper's closed
//! loop and again in our default one, every run counted over the sensor
//! seeds, beside Fig. 4.

use std::fmt::Write as _;

use crate::core::closed_loop::ControllerKind;
use crate::core::simulate::Outcome;
use crate::io::csv_table;
use crate::paper::section::{
    Block, Cell, Claim, Figure, OURS, PaperContext, ReportError, Section, Verdict, fact, heading,
    para, table,
};
use crate::paper::study::{features_phrase, one_seed, seeds_text, suffix};
use crate::paper::verdict::shortfall_note;
use crate::plot::Dash;
use crate::systems::unicycle::features::RobotFeatures;
use crate::systems::unicycle::figures::{
    ControllerRuns, LabelledRun, comparison_map_svg, controls_svg, runs_map_svg,
};
use crate::systems::unicycle::run::{RobotRun, RunSpec, TypeConstraint, simulate};
use crate::systems::unicycle::scenario::Scenario;

use super::MARKERS;
use super::fig4::{self, Fig4Facts};
use super::outcomes::{
    DEFAULT_SUFFIX, OUTCOME_HEADER, OutcomeCounts, PLAIN_DEFAULT, RunRow, counts_of, counts_table,
    loop_claim, outcome, outcome_rows, runs_text, shortfall_words, summarize,
};

/// A closed-loop controller: name, features key (`none` for plain), learned rows.
type Variant<'a> = (&'a str, &'a str, &'a [TypeConstraint]);

/// Runs every case of `scenario` under each variant and sensor seed; returns
/// the first seed's trajectories per variant.
fn closed_loop(
    scenario: &Scenario,
    variants: &[Variant<'_>],
    ctx: &PaperContext<'_>,
    outcomes: &mut Vec<RunRow>,
) -> Result<Vec<Vec<(String, RobotRun)>>, ReportError> {
    let mut first = vec![Vec::new(); variants.len()];
    for (k, &seed) in ctx.options.sensor_seeds.iter().enumerate() {
        for case in &scenario.cases {
            let spec = RunSpec {
                start: scenario.case_start(case),
                destination: case.destination,
                seed,
                relax_bounds: false,
            };
            for (v, (name, features, constraints)) in variants.iter().enumerate() {
                let t = simulate(scenario, constraints, &spec)?;
                outcomes.push(outcome(scenario, name, features, &case.name, seed, &t));
                if k == 0 {
                    first[v].push((case.name.clone(), t));
                }
            }
        }
    }
    Ok(first)
}

/// The plain QP and both learned constraints of `rows` run again in our
/// default closed loop (`scenario` is judged in the paper's), their names
/// ending in [`DEFAULT_SUFFIX`]; `default_name` names the default features'
/// controller. Returns the first seed's runs, as [`closed_loop`].
fn in_default_loop(
    scenario: &Scenario,
    rows: &LearnedConstraints<'_>,
    default_name: &str,
    ctx: &PaperContext<'_>,
    outcomes: &mut Vec<RunRow>,
) -> Result<Vec<Vec<(String, RobotRun)>>, ReportError> {
    let mut ours = scenario.clone();
    ours.closed_loop.controller = ControllerKind::Default;
    closed_loop(
        &ours,
        &[
            (PLAIN_DEFAULT, "none", &[]),
            (
                &format!("learned{DEFAULT_SUFFIX}"),
                RobotFeatures::Relative.key(),
                rows.paper,
            ),
            (
                &format!("{default_name}{DEFAULT_SUFFIX}"),
                rows.default_key,
                rows.default,
            ),
        ],
        ctx,
        outcomes,
    )
}

fn runs(v: &[(String, RobotRun)]) -> Vec<LabelledRun<'_>> {
    v.iter()
        .map(|(l, t)| LabelledRun {
            label: l.clone(),
            trajectory: t,
        })
        .collect()
}

/// "5 arrived, 2 infeasible, 1 stalled" for runs of one seed.
fn run_counts(runs: &[(String, RobotRun)]) -> String {
    let mut parts = Vec::new();
    for outcome in [
        Outcome::Arrived,
        Outcome::Infeasible,
        Outcome::Stalled,
        Outcome::TimedOut,
    ] {
        let n = runs.iter().filter(|(_, t)| t.outcome() == outcome).count();
        if n > 0 {
            parts.push(format!("{n} {}", outcome.name().replace('_', " ")));
        }
    }
    if parts.is_empty() {
        "no runs".into()
    } else {
        parts.join(", ")
    }
}

/// The learned rows of one robot scenario: the paper's features and the default ones (key, rows).
pub(super) struct LearnedConstraints<'a> {
    /// Rows learned with the paper's features.
    pub(super) paper: &'a [TypeConstraint],
    /// Key of the default features.
    pub(super) default_key: &'a str,
    /// Rows learned with them.
    pub(super) default: &'a [TypeConstraint],
}

/// Fig. 6: destinations a-h of `regular`, plain and with each learned
/// constraint, every sensor seed; maps and controls of the first seed.
pub(super) fn fig6(
    ctx: &PaperContext<'_>,
    regular: &Scenario,
    rows: &LearnedConstraints<'_>,
    outcomes: &mut Vec<RunRow>,
) -> Result<Vec<Figure>, ReportError> {
    let mut figures = Vec::new();
    ctx.stage(&format!(
        "Fig. 6 (robot-regular: destinations a-h, sensor seeds {})",
        seeds_text(&ctx.options.sensor_seeds)
    ));
    let regd_name = format!("learned ({})", rows.default_key);
    let first = closed_loop(
        regular,
        &[
            ("plain", "none", &[]),
            ("learned", RobotFeatures::Relative.key(), rows.paper),
            (&regd_name, rows.default_key, rows.default),
        ],
        ctx,
        outcomes,
    )?;
    in_default_loop(regular, rows, &regd_name, ctx, outcomes)?;
    for (runs_of, stem, title) in [
        (
            &first[0],
            "fig6_destinations_plain".to_owned(),
            "plain CBF-CLF-QP".to_owned(),
        ),
        (
            &first[1],
            "fig6a_destinations_learned".to_owned(),
            "learned constraint, the paper's features".to_owned(),
        ),
        (
            &first[2],
            format!("fig6a_destinations_learned{}", suffix(rows.default_key)),
            format!(
                "learned constraint, {} (the default)",
                features_phrase(rows.default_key)
            ),
        ),
    ] {
        let counts = run_counts(runs_of);
        figures.push(Figure {
            stem: stem.clone(),
            group: "fig6".into(),
            caption: format!(
                "Fig. 6a: destinations a-h, {title}: {counts}. {MARKERS}. {}",
                one_seed(ctx.options)
            ),
            svg: runs_map_svg(
                regular,
                &format!("Destinations a-h: {title}"),
                &runs(runs_of),
            )?,
        });
        figures.push(Figure {
            stem: format!("{stem}_controls"),
            group: "fig6".into(),
            caption: format!(
                "Fig. 6b-c: u1 and u2 of the eight runs, {title}, each up to its arrival (●), infeasible QP (×) or stall (■; grey after it); dashed: the bounds.{} {}",
                chatter_words(runs_of, regular.limits.u1_max),
                one_seed(ctx.options)
            ),
            svg: controls_svg(
                regular,
                &format!("Controls: {title}"),
                &runs(runs_of),
                false,
            )?,
        });
    }
    Ok(figures)
}

/// Consecutive steps whose `u1` jump from one bound to the other (both
/// within 10 % of `u1_max`) before a run counts as chattering in words.
const CHATTER_SWITCHES: usize = 20;

/// The runs whose `u1` chatters between its bounds, in words (empty when
/// none does): when it starts, how many switches, and the speed meanwhile.
fn chatter_words(runs: &[(String, RobotRun)], u1_max: f64) -> String {
    let mut parts = Vec::new();
    for (name, run) in runs {
        let steps: Vec<(f64, f64, f64)> = run
            .steps
            .iter()
            .filter_map(|s| s.control.map(|u| (s.t, u[0], s.state[3])))
            .collect();
        let near = |u: f64| u.abs() >= 0.9 * u1_max;
        let switches: Vec<(f64, f64)> = steps
            .windows(2)
            .filter(|w| near(w[0].1) && near(w[1].1) && w[0].1 * w[1].1 < 0.0)
            .map(|w| (w[1].0, w[1].2.abs()))
            .collect();
        if switches.len() >= CHATTER_SWITCHES {
            let (from, to) = (switches[0].0, switches[switches.len() - 1].0);
            let v_max = switches.iter().map(|s| s.1).fold(0.0, f64::max);
            parts.push(format!(
                "run {name}'s u1 jumps between -{u1_max} and +{u1_max} {} times from t = {from:.1} s to {to:.1} s, at speeds of at most {v_max:.2} m/s: at a near standstill in front of the obstacle the QP's optimum jumps from one bound of u1 to the other from step to step",
                switches.len()
            ));
        }
    }
    if parts.is_empty() {
        String::new()
    } else {
        format!(" Chattering: {}.", parts.join("; "))
    }
}

/// Fig. 7: cases 1 and 2 of `irregular` (the paper's closed loop), plain and
/// with each learned constraint, and again in our default closed loop; one
/// map of the first seed.
pub(super) fn fig7(
    ctx: &PaperContext<'_>,
    irregular: &Scenario,
    rows: &LearnedConstraints<'_>,
    outcomes: &mut Vec<RunRow>,
) -> Result<Figure, ReportError> {
    ctx.stage("Fig. 7 (robot-irregular: cases 1 and 2, the paper's closed loop and ours)");
    let irrd_name = format!("learned ({})", rows.default_key);
    let first = closed_loop(
        irregular,
        &[
            ("plain", "none", &[]),
            ("learned", RobotFeatures::Relative.key(), rows.paper),
            (&irrd_name, rows.default_key, rows.default),
        ],
        ctx,
        outcomes,
    )?;
    let ours = in_default_loop(irregular, rows, &irrd_name, ctx, outcomes)?;
    let fig7 = [
        ("plain", &first[0]),
        ("learned, paper features", &first[1]),
        (
            &*format!("learned, {} (default)", features_phrase(rows.default_key)),
            &first[2],
        ),
        (
            &*format!(
                "learned, {}, default controller",
                features_phrase(rows.default_key)
            ),
            &ours[2],
        ),
    ];
    let fig7_controllers: Vec<ControllerRuns<'_>> = fig7
        .iter()
        .map(|(name, rs)| ControllerRuns {
            name: (*name).to_owned(),
            runs: runs(rs),
        })
        .collect();
    let fig7_counts: Vec<String> = fig7
        .iter()
        .map(|(name, rs)| format!("{name}: {}", run_counts(rs)))
        .collect();
    // Why a Fig. 7 run stalls, where it does (the verdict's "short").
    let stalled = fig7
        .iter()
        .flat_map(|(_, rs)| rs.iter())
        .any(|(_, t)| t.outcome() == Outcome::Stalled);
    let why_stalled = if stalled {
        " A run that stalls stops in front of the junction with every QP feasible: the relaxed heading CLF and the two disks' rows balance at a standstill, an equilibrium of the controller that no feasibility row removes (docs/method.md, section 11.4)."
    } else {
        ""
    };
    Ok(Figure {
        stem: "fig7_irregular_cases".into(),
        group: "fig7".into(),
        caption: format!(
            "Fig. 7: irregular obstacle, cases 1 and 2 (colour: controller; line style: case, 1 {}, 2 {}; start and destination markers carry the case number). {}.{why_stalled} The default controller is our closed loop (sampled-data check, deadlock escape, the detour tie-break that aims the heading CLF past the disks' shadow; docs/method.md, sections 2.1, 4 and 4.1). {MARKERS}. {}",
            Dash::ALL[0].name(),
            Dash::ALL[1].name(),
            fig7_counts.join("; "),
            one_seed(ctx.options)
        ),
        svg: comparison_map_svg(
            irregular,
            "Fig. 7: irregular obstacle, cases 1 and 2",
            &fig7_controllers,
        )?,
    })
}

/// The claims of Figs. 6 and 7: each learned controller's runs against the
/// paper's claim (the paper's features judged, ours beside).
fn loop_claims(l: &ClosedLoop, counts: &[OutcomeCounts], seeds: usize) -> Vec<Claim> {
    let seeds_word = if seeds == 1 {
        "sensor seed"
    } else {
        "sensor seeds"
    };
    let (reg_default, irr_default) = (&l.regular_default, &l.irregular_default);
    let regular = [
        (
            "learned".to_owned(),
            false,
            "the paper's features".to_owned(),
        ),
        (
            format!("learned ({reg_default})"),
            true,
            format!("{reg_default} features, our default"),
        ),
        (
            format!("learned{DEFAULT_SUFFIX}"),
            true,
            "the paper's features, our default closed loop".to_owned(),
        ),
        (
            format!("learned ({reg_default}){DEFAULT_SUFFIX}"),
            true,
            format!("{reg_default} features, our default closed loop"),
        ),
    ];
    let irregular = [
        (
            "learned".to_owned(),
            false,
            "learned constraint, the paper's features".to_owned(),
        ),
        (
            format!("learned ({irr_default})"),
            true,
            format!("learned constraint, {irr_default} features (our default)"),
        ),
        (
            format!("learned{DEFAULT_SUFFIX}"),
            true,
            "learned constraint (paper features) in our default closed loop".to_owned(),
        ),
        (
            format!("learned ({irr_default}){DEFAULT_SUFFIX}"),
            true,
            format!("learned constraint, {irr_default} features, in our default closed loop"),
        ),
        (
            PLAIN_DEFAULT.to_owned(),
            true,
            "plain QP in our default closed loop, no learned rows".to_owned(),
        ),
    ];
    let mut out = Vec::new();
    for (scenario, source, controllers) in [
        ("robot-regular", "Fig. 6", &regular[..]),
        ("robot-irregular", "Fig. 7", &irregular[..]),
    ] {
        for (controller, addition, what) in controllers {
            let Some(c) = counts_of(counts, scenario, controller) else {
                continue;
            };
            let (_, v, gap) = loop_claim(c).unwrap_or(("", Verdict::Short, true));
            let (claim, paper, runs) = if scenario == "robot-regular" {
                (
                    format!(
                        "learned constraint ({what}): all 8 destinations feasible, clear and reached"
                    ),
                    "all 8 feasible and reached",
                    format!(
                        "{} destinations × {seeds} {seeds_word}",
                        c.runs / seeds.max(1)
                    ),
                )
            } else {
                (
                    format!(
                        "irregular cases 1 and 2, {what}: every QP feasible, trap avoided, destination reached in most cases"
                    ),
                    "feasible, trap avoided, reached in most cases",
                    format!("2 cases × {seeds} {seeds_word}"),
                )
            };
            out.push(
                Claim::new(
                    if *addition { OURS } else { source },
                    "closed-loop",
                    claim,
                    paper.into(),
                    runs_text(c, &runs),
                    Some(v),
                    gap,
                )
                .because(|| shortfall_words(&l.outcomes, scenario, controller)),
            );
        }
    }
    out
}

/// The closed-loop part of the reproduction: Fig. 4 and every run of Figs. 6 and 7.
pub(super) struct ClosedLoop {
    /// Fig. 4.
    pub(super) fig4: Fig4Facts,
    /// Every run of Figs. 6 and 7.
    pub(super) outcomes: Vec<RunRow>,
    /// Figs. 4, 6 and 7.
    pub(super) figures: Vec<Figure>,
    /// Key of the default features on robot-regular.
    pub(super) regular_default: String,
    /// Key of the default features on robot-irregular.
    pub(super) irregular_default: String,
}

/// The closed-loop section: claims of Figs. 4, 6, 7, the run counts against
/// the paper's outcome, every run (also as `closed_loop.csv`).
pub(super) fn section(ctx: &PaperContext<'_>, l: ClosedLoop) -> Result<Section, ReportError> {
    let opts = ctx.options;
    let counts = summarize(&l.outcomes);
    let mut claims = fig4::claims(&l.fig4).to_vec();
    claims.extend(loop_claims(&l, &counts, opts.sensor_seeds.len()));
    let mut blocks = vec![
        heading(2, "closed-loop", "Closed loop: Figs. 4, 6 and 7"),
        fig4::paragraph(&l.fig4, ctx.first_sensor_seed()),
        para(format!(
            "Destinations a-h (robot-regular) and cases 1-2 (robot-irregular), each with sensor seeds {}; the paper's outcome beside ours, ⚠ where ours falls far short of it.",
            seeds_text(&opts.sensor_seeds)
        )),
        counts_table(&counts),
    ];
    blocks.extend(shortfall_note(&claims, "closed-loop"));
    let rows = outcome_rows(&l.outcomes);
    blocks.push(Block::Details(
        "every run".into(),
        vec![table(
            &OUTCOME_HEADER,
            rows.iter()
                .map(|row| row.iter().map(|c| Cell::from(c.as_str())).collect())
                .collect(),
        )],
    ));
    let mut summary = String::new();
    for c in &counts {
        let _ = writeln!(
            summary,
            "{} {}: {}/{} runs feasible, clear and arrived; {} with an infeasible QP",
            c.scenario, c.controller, c.succeeded, c.runs, c.infeasible
        );
    }
    Ok(Section {
        facts: vec![fact("outcomes", &l.outcomes)?, fact("fig4", &l.fig4)?],
        claims,
        contents: vec![("closed-loop".into(), "Closed loop: Figs. 4, 6, 7".into())],
        blocks,
        figures: l.figures,
        // Fig. 5's scatters are the tables section's; the groups list here in the paper's order.
        figure_groups: [
            ("fig4", "Fig. 4: the plain QP and relaxed bounds"),
            ("fig5", "Fig. 5: training samples and the learned H = 0"),
            ("fig6", "Fig. 6: destinations a-h"),
            ("fig7", "Fig. 7: the irregular obstacle"),
        ]
        .map(|(g, t)| (g.to_owned(), t.to_owned()))
        .to_vec(),
        files: vec![("closed_loop.csv".into(), csv_table(&OUTCOME_HEADER, &rows))],
        file_names: vec!["`closed_loop.csv`".into()],
        summary,
        additions: vec!["our default closed loop".into()],
        ..Section::default()
    })
}
