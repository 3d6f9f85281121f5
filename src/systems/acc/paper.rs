//! The adaptive-cruise-control example of `feasible reproduce` (Ames et
//! al., CDC 2014; not in the paper): trained and run the way `examples/acc.rs`
//! does, the learned set compared with Ames et al.'s closed-form safe set.
//! Written against the public API only, like the rest of this system
//! (`examples/acc.rs` compiles it outside the crate). The registry row's
//! `paper` field is [`EXPERIMENTS`].

use feasible::core::closed_loop::ControllerKind;
use feasible::core::learned::Hypersurface;
use feasible::core::plant::Learned;
use feasible::core::simulate::Outcome;
use feasible::core::simulate::Trajectory;
use feasible::learn::model::model_file;
use feasible::paper::section::{
    Block, Claim, Figure, OURS, PaperContext, PaperExperiments, ReportError, Section, Verdict,
    fact, heading, para,
};
use feasible::paper::study::{Study, iteration_block, iteration_notes, scaled, train_timed};
use feasible::plot::thousands;
use feasible::systems::scenario_text;
use serde::Serialize;

use super::figures::{
    AccFigureError, SafeSetComparison, acc_run_svg, compare_safe_sets, safe_set_svg,
};
use super::{AccFeatures, AccScenario};

/// The ACC example: 1 console stage.
pub const EXPERIMENTS: PaperExperiments = PaperExperiments {
    stages: 1,
    run: experiments,
};

impl From<AccFigureError> for ReportError {
    fn from(e: AccFigureError) -> Self {
        Self::System(Box::new(e))
    }
}

/// The adaptive-cruise-control example (`scenarios/acc.toml`).
#[derive(Clone, Debug, Serialize)]
pub struct AccFacts {
    /// Training study (the example's settings, seed from the options).
    pub study: Study,
    /// Plain run: outcome.
    pub plain_outcome: Outcome,
    /// Plain run: first infeasible QP.
    pub plain_infeasible_at: Option<f64>,
    /// Plain run: last state `(v, z)`.
    pub plain_state: [f64; 2],
    /// Plain run: rows that proved the last QP infeasible.
    pub plain_blocking: Vec<String>,
    /// Learned run: outcome.
    pub learned_outcome: Outcome,
    /// Learned run: first infeasible QP.
    pub learned_infeasible_at: Option<f64>,
    /// Learned run: QPs solved.
    pub learned_qps: usize,
    /// Learned run: smallest `b = z - T v`.
    pub learned_min_b: f64,
    /// Learned run: smallest gap `z`.
    pub learned_min_gap: f64,
    /// The learned set against Ames et al.'s closed-form safe set.
    pub safe_sets: SafeSetComparison,
    /// Grid side of the comparison.
    pub grid: usize,
}

/// Trains and runs the ACC example the way `examples/acc.rs` does, with the
/// seed of the options; pushes its three figures.
fn run_acc(ctx: &PaperContext<'_>, figures: &mut Vec<Figure>) -> Result<AccFacts, ReportError> {
    let (opts, folder) = (ctx.options, ctx.folder);
    let (text, name) = scenario_text("acc", "acc")?;
    // The paper's claims are judged with the paper's closed loop.
    let mut s = AccScenario::from_toml(&text, &name)?;
    s.closed_loop.controller = ControllerKind::Paper;
    let problem = s.learning()?;
    let run = |learned: Option<&Learned<AccFeatures>>| s.run(&problem, learned);
    let plain = run(None)?;
    let settings = scaled(s.learning.clone().unwrap_or_default(), opts.quick);
    let (trained, train_seconds) = train_timed(&problem, &settings, opts)?;
    let model = model_file(s.model_meta(opts.seed), &settings, &trained);
    folder.write("model_acc.json", model.to_json()?.as_bytes())?;
    let learned = Learned {
        features: problem.features,
        surfaces: trained.final_surfaces(),
    };
    let with = run(Some(&learned))?;
    let grid = 400;
    let safe_sets = compare_safe_sets(&s, &learned.surfaces, grid)?;
    let last = plain.steps.last().map_or([f64::NAN; 2], |st| st.state);
    let facts = AccFacts {
        study: Study {
            scenario: s.name.clone(),
            features: "acc".into(),
            table: trained.table.clone(),
            evaluation: trained.evaluation.clone(),
            train_seconds,
            settings,
        },
        plain_outcome: plain.outcome(),
        plain_infeasible_at: plain.infeasible_at,
        plain_state: last,
        plain_blocking: plain
            .blocking
            .iter()
            .map(|t| match t.kind {
                "bound" => "the force bound".to_owned(),
                "barrier" => "the headway barrier row".to_owned(),
                _ => t.to_string(),
            })
            .fold(Vec::new(), |mut v, b| {
                if !v.contains(&b) {
                    v.push(b);
                }
                v
            }),
        learned_outcome: with.outcome(),
        learned_infeasible_at: with.infeasible_at,
        learned_qps: with.steps.iter().filter(|st| st.control.is_some()).count(),
        learned_min_b: with.min_clearance,
        learned_min_gap: with
            .steps
            .iter()
            .map(|st| st.state[1])
            .fold(f64::INFINITY, f64::min),
        safe_sets,
        grid,
    };
    figures.extend(acc_figures(&s, &facts, &plain, &with, &learned.surfaces)?);
    Ok(facts)
}

/// The plain run, the learned run and the two safe sets.
fn acc_figures(
    s: &AccScenario,
    facts: &AccFacts,
    plain: &Trajectory<2, 1>,
    with: &Trajectory<2, 1>,
    surfaces: &[Hypersurface],
) -> Result<Vec<Figure>, ReportError> {
    Ok(vec![
        Figure {
            stem: "acc_plain".into(),
            group: "acc".into(),
            caption: format!(
                "ACC, plain CBF-CLF-QP: speed v, headway margin b = z − T v and force against time; {}{}",
                acc_plain_text(facts, s),
                if facts.plain_infeasible_at.is_some() {
                    " (× on the states at the infeasible QP; the force ends a step before it, since that QP has no solution)"
                } else {
                    ""
                }
            ),
            svg: acc_run_svg(s, &s.record_of(plain, String::new()), false)?,
        },
        Figure {
            stem: "acc_learned".into(),
            group: "acc".into(),
            caption: format!(
                "ACC with the learned feasibility constraint: {}",
                acc_learned_text(facts)
            ),
            svg: acc_run_svg(s, &s.record_of(with, String::new()), true)?,
        },
        Figure {
            stem: "acc_safe_sets".into(),
            group: "acc".into(),
            caption: format!(
                "ACC: the smallest admitted gap at each speed: the learned set (b >= 0 and every H >= 0), the exact largest feasible set, Ames et al.'s closed-form safe set with bounded braking, and b = 0. {}",
                acc_sets_text(facts)
            ),
            svg: safe_set_svg(s, surfaces)?,
        },
    ])
}

/// The plain run's end in words.
fn acc_plain_text(a: &AccFacts, s: &AccScenario) -> String {
    match a.plain_infeasible_at {
        Some(t) => format!(
            "QP infeasible at t = {t:.1} s at v = {:.2} m/s, z = {:.2} m (b = {:.2} m; blocked by {})",
            a.plain_state[0],
            a.plain_state[1],
            a.plain_state[1] - s.headway * a.plain_state[0],
            if a.plain_blocking.is_empty() {
                "-".into()
            } else {
                a.plain_blocking.join(" and ")
            }
        ),
        None => format!("every QP feasible to t_f ({})", a.plain_outcome),
    }
}

/// The learned run in words.
fn acc_learned_text(a: &AccFacts) -> String {
    match a.learned_infeasible_at {
        Some(t) => format!("QP infeasible at t = {t:.1} s"),
        None => format!(
            "every QP feasible ({} QPs), min b = z − T v {:.3} m, min gap {:.2} m",
            a.learned_qps, a.learned_min_b, a.learned_min_gap
        ),
    }
}

/// The learned set against the closed-form one, in words.
fn acc_sets_text(a: &AccFacts) -> String {
    let c = &a.safe_sets;
    format!(
        "On a {g} × {g} grid of the training box the learned set ({} states) admits {:.4} of the exact largest feasible set ({} states; the states from which braking at the bound keeps the headway row satisfiable, docs/method.md section 9.1) and {} states outside it; {:.4} of the learned set lies outside Ames et al.'s closed-form safe set, which it admits {:.4} of ({} states).",
        thousands(c.learned),
        c.viable_share(),
        thousands(c.viable),
        c.learned_not_viable,
        c.outside_share(),
        c.admitted_share(),
        thousands(c.closed_form),
        g = a.grid
    )
}

// ---------------------------------------------------------------------------
// Verdicts

/// The ACC claims (ours): the plain QP fails and the learned row keeps it
/// feasible; the learned set against the exact largest feasible set and
/// against Ames et al.'s closed form.
fn acc_claims(a: &AccFacts) -> Vec<Claim> {
    let acc_ok = a.plain_infeasible_at.is_some() && a.learned_infeasible_at.is_none();
    let kernel_ok = a.safe_sets.viable_share() >= 0.9 && a.safe_sets.learned_not_viable == 0;
    vec![
        Claim::new(
            OURS,
            "acc",
            "ACC (Ames et al.'s cruise control, not in the paper): the plain QP goes infeasible, the learned constraint keeps every QP feasible".into(),
            "the method's claim, on another system".into(),
            format!(
                "plain: {}; learned: {}",
                a.plain_infeasible_at
                    .map_or("every QP feasible".into(), |t| format!("infeasible at t = {t:.1} s")),
                acc_learned_text(a)
            ),
            Some(Verdict::of_claim(acc_ok)),
            !acc_ok,
        )
        .because(|| match (a.plain_infeasible_at, a.learned_infeasible_at) {
            (None, _) => "the plain QP stayed feasible to t_f, so this run shows nothing to learn".into(),
            (_, Some(t)) => format!(
                "with the learned row the QP still turned infeasible at t = {t:.1} s: the headway row asked for more braking than the bound from a state the learned set admits"
            ),
            (Some(_), None) => String::new(),
        }),
        Claim::new(
            OURS,
            "acc",
            "ACC: the learned set holds at least 0.9 of the exact largest feasible set, and nothing outside it".into(),
            "ours (docs/method.md, section 9.1)".into(),
            format!(
                "{:.4} of the exact largest feasible set admitted; {} grid states of the learned set outside it",
                a.safe_sets.viable_share(),
                a.safe_sets.learned_not_viable
            ),
            Some(Verdict::of_claim(kernel_ok)),
            !kernel_ok,
        )
        .because(|| {
            format!(
                "the learned set admits {:.4} of the exact largest feasible set and {} grid states outside it",
                a.safe_sets.viable_share(),
                a.safe_sets.learned_not_viable
            )
        }),
        Claim::new(
            OURS,
            "acc",
            "ACC: the learned set against Ames et al.'s closed-form safe set".into(),
            "not in the paper".into(),
            format!(
                "{:.4} of the learned set outside the closed-form set; {:.4} of the closed-form set admitted",
                a.safe_sets.outside_share(),
                a.safe_sets.admitted_share()
            ),
            None,
            false,
        ),
    ]
}

/// Trains and runs the ACC example; returns its section.
fn experiments(ctx: &PaperContext<'_>) -> Result<Vec<Section>, ReportError> {
    ctx.stage("ACC (adaptive cruise control: training and runs)");
    let mut figures = Vec::new();
    let a = run_acc(ctx, &mut figures)?;
    let extra_claims = acc_claims(&a);
    let mut blocks = vec![
        heading(2, "acc", "Adaptive cruise control (ours, not in the paper)"),
        para(format!(
            "Ames et al.'s cruise control (CDC 2014) as a user's own system on the public API (`src/systems/acc/`, `scenarios/acc.toml`, `examples/acc.rs`): a follower behind a lead car at constant speed, the headway barrier b = z − T v >= 0, braking bounded by cd m g. Trained as `examples/acc.rs` does, training seed {}. Plain CBF-CLF-QP: {}. With the learned constraint: {}. {}",
            ctx.options.seed,
            match a.plain_infeasible_at {
                Some(t) => format!(
                    "QP infeasible at t = {t:.1} s, at v = {:.2} m/s, z = {:.2} m (blocked by {})",
                    a.plain_state[0],
                    a.plain_state[1],
                    a.plain_blocking.join(" and ")
                ),
                None => format!("every QP feasible ({})", a.plain_outcome),
            },
            acc_learned_text(&a),
            acc_sets_text(&a)
        )),
        iteration_block(&a.study),
    ];
    blocks.extend(iteration_notes(&a.study));
    blocks.push(Block::Figures("acc".into()));
    Ok(vec![Section {
        facts: vec![fact("acc", &a)?],
        extra_claims,
        additions: vec!["the ACC example".into()],
        contents: vec![("acc".into(), "Adaptive cruise control (ours)".into())],
        blocks,
        figures,
        scenarios: vec![a.study.scenario.clone()],
        ..Section::default()
    }])
}
