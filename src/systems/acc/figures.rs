//! Figures and the safe-set comparison of the ACC example: the run against
//! time, and the learned set `H >= 0` beside the exact largest feasible set
//! (the states from which braking at the bound keeps the headway row
//! satisfiable, `docs/method.md` section 9.1) and Ames et al.'s closed-form
//! safe set with bounded braking, `z - T v - (v - v0)² / (2 cd g) >= 0`.

use super::{AccFeatures, AccScenario, Headway};
use feasible::core::barrier::{Hocbf, HocbfError};
use feasible::core::controller::ControlError;
use feasible::core::learned::{FeatureMap, Hypersurface};
use feasible::core::plant::Label;
use feasible::learn::problem::viability_all;
use feasible::plot::{Dash, PlotError, RunEnd, Series, TimeFigure, TimePanel, time_svg};
use feasible::scenario::RunRecord;

/// Speed, gap, headway margin and force (in units of `m g`) against time,
/// with their bounds; a run cut short by an infeasible QP ends in a red cross.
pub fn acc_run_svg(s: &AccScenario, run: &RunRecord, learned: bool) -> Result<String, PlotError> {
    // Rows of (t, state, control); the control is NaN on the last row and at an infeasible step.
    let rows: Vec<(f64, [f64; 2], f64)> = run
        .t
        .iter()
        .zip(run.states.chunks_exact(2))
        .zip(&run.controls)
        .map(|((&t, x), &u)| (t, [x[0], x[1]], u))
        .collect();
    let t: Vec<f64> = rows.iter().map(|r| r.0).collect();
    // The cross sits at the infeasible QP, on the states; the force has no
    // value there (the QP had no solution), so its panel ends a step before.
    let end = |ts: &[f64]| {
        run.infeasible_at
            .and(ts.last())
            .map(|&t| (RunEnd::Infeasible, t))
    };
    let series = |label: &str, f: &dyn Fn(&[f64; 2]) -> f64| Series {
        label: label.into(),
        t: t.clone(),
        y: rows.iter().map(|r| f(&r.1)).collect(),
        end: end(&t),
        ..Default::default()
    };
    let with_u: Vec<_> = rows.iter().filter(|r| !r.2.is_nan()).collect();
    let force_t: Vec<f64> = with_u.iter().map(|r| r.0).collect();
    let force = Series {
        label: "u / (m g)".into(),
        end: None,
        t: force_t,
        y: with_u.iter().map(|r| r.2 / (s.m * s.g)).collect(),
        ..Default::default()
    };
    let ending = match run.infeasible_at {
        Some(at) => format!("QP infeasible at t = {at:.1} s"),
        None => "every QP feasible".into(),
    };
    time_svg(&TimeFigure {
        title: format!(
            "{}: {} ({ending})",
            s.name,
            if learned {
                "with learned feasibility constraint"
            } else {
                "plain CBF-CLF-QP"
            }
        ),
        x_label: "t [s]".into(),
        panels: vec![
            TimePanel {
                y_label: "v [m/s]".into(),
                series: vec![series("v", &|x| x[0])],
                bounds: Some((s.lead_speed, s.desired_speed)),
                ..Default::default()
            },
            TimePanel {
                y_label: "b = z - T v [m]".into(),
                series: vec![series("b", &|x| x[1] - s.headway * x[0])],
                bounds: Some((0.0, 0.0)),
                ..Default::default()
            },
            TimePanel {
                y_label: "u / (m g)".into(),
                series: vec![force],
                bounds: Some((-s.force[0], s.force[1])),
                ..Default::default()
            },
        ],
        ..Default::default()
    })
}

/// How the learned set compares with the closed-form safe set on a grid.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SafeSetComparison {
    /// Grid states with `b >= 0` and every `H >= 0` (the learned set).
    pub learned: usize,
    /// Grid states in the closed-form safe set.
    pub closed_form: usize,
    /// States of the learned set outside the closed-form set.
    pub learned_outside: usize,
    /// States of the closed-form set the learned set admits.
    pub closed_admitted: usize,
    /// Grid states in the exact largest feasible set (the viability oracle).
    pub viable: usize,
    /// States of the exact largest feasible set the learned set admits.
    pub viable_admitted: usize,
    /// States of the learned set outside the exact largest feasible set.
    pub learned_not_viable: usize,
    /// Grid states checked (`n × n` over the training boxes).
    pub grid: usize,
}

impl SafeSetComparison {
    /// Share of the learned set outside the closed-form safe set.
    pub fn outside_share(&self) -> f64 {
        self.learned_outside as f64 / self.learned.max(1) as f64
    }
    /// Share of the closed-form safe set that the learned set admits.
    pub fn admitted_share(&self) -> f64 {
        self.closed_admitted as f64 / self.closed_form.max(1) as f64
    }
    /// Share of the exact largest feasible set that the learned set admits.
    pub fn viable_share(&self) -> f64 {
        self.viable_admitted as f64 / self.viable.max(1) as f64
    }
}

/// The smallest `H` of `surfaces` at `x` (infinite without surfaces).
fn learned_h(
    f: &AccFeatures,
    lead: &Hocbf<Headway>,
    surfaces: &[Hypersurface],
    x: &[f64; 2],
) -> f64 {
    let mut z = [0.0; 2];
    f.features(x, 0.0, lead, &mut z);
    surfaces
        .iter()
        .map(|h| h.value(&z))
        .fold(f64::INFINITY, f64::min)
}

/// Which of the states `xs` of `s` lie in the largest feasible set: braking
/// at the bound (the input box's lower vertex, which the viability oracle
/// tries first) keeps the headway row satisfiable over the horizon. For ACC
/// this is exact (`docs/method.md`, section 9.1): the row is an upper bound
/// on the force, braking is the pointwise best escape, and every state of
/// the speed box is below the lead's speed within the horizon, after which
/// the row only loosens.
pub fn viable(s: &AccScenario, xs: &[[f64; 2]]) -> Result<Vec<bool>, AccFigureError> {
    let search = s.learning.clone().unwrap_or_default().viability;
    let labels = viability_all(&s.learning()?, xs, None, &search)?;
    Ok(labels.into_iter().map(|l| l == Label::Feasible).collect())
}

/// Compares `surfaces` with the closed-form set and the exact largest
/// feasible set on an `n × n` grid of the training boxes (speed × gap).
pub fn compare_safe_sets(
    s: &AccScenario,
    surfaces: &[Hypersurface],
    n: usize,
) -> Result<SafeSetComparison, AccFigureError> {
    let (f, lead) = (AccFeatures(s.lead_speed, s.headway), lead(s)?);
    let grid: Vec<[f64; 2]> = (0..n * n)
        .map(|k| {
            let (i, j) = (k / n, k % n);
            let v = s.speed[0] + (s.speed[1] - s.speed[0]) * (i as f64 + 0.5) / n as f64;
            let z = s.gap[0] + (s.gap[1] - s.gap[0]) * (j as f64 + 0.5) / n as f64;
            [v, z]
        })
        .collect();
    let viable = viable(s, &grid)?;
    let mut c = SafeSetComparison {
        learned: 0,
        closed_form: 0,
        learned_outside: 0,
        closed_admitted: 0,
        viable: 0,
        viable_admitted: 0,
        learned_not_viable: 0,
        grid: n * n,
    };
    for (x, in_viable) in grid.iter().zip(viable) {
        let in_learned = x[1] - s.headway * x[0] >= 0.0 && learned_h(&f, &lead, surfaces, x) >= 0.0;
        let in_closed = s.braking_safe(x) >= 0.0;
        c.learned += usize::from(in_learned);
        c.closed_form += usize::from(in_closed);
        c.learned_outside += usize::from(in_learned && !in_closed);
        c.closed_admitted += usize::from(in_learned && in_closed);
        c.viable += usize::from(in_viable);
        c.viable_admitted += usize::from(in_learned && in_viable);
        c.learned_not_viable += usize::from(in_learned && !in_viable);
    }
    Ok(c)
}

/// The smallest gap in `[T v, z_max]` from which the state is viable, at
/// each speed of `speeds` (`None` where even `z_max` is not): bisection to
/// 1 mm on every speed at once, as viability is monotone in the gap (more
/// gap only loosens the headway row).
fn exact_boundary(
    s: &AccScenario,
    speeds: &[f64],
    z_max: f64,
) -> Result<Vec<Option<f64>>, AccFigureError> {
    let mut lo: Vec<f64> = speeds.iter().map(|v| s.headway * v).collect();
    let mut hi = vec![z_max; speeds.len()];
    let at = |zs: &[f64]| -> Result<Vec<bool>, AccFigureError> {
        let xs: Vec<[f64; 2]> = speeds.iter().zip(zs).map(|(v, z)| [*v, *z]).collect();
        viable(s, &xs)
    };
    let at_lo = at(&lo)?;
    let at_hi = at(&hi)?;
    while lo.iter().zip(&hi).any(|(l, h)| h - l > 1e-3) {
        let mid: Vec<f64> = lo.iter().zip(&hi).map(|(l, h)| 0.5 * (l + h)).collect();
        for (k, inside) in at(&mid)?.into_iter().enumerate() {
            if inside {
                hi[k] = mid[k];
            } else {
                lo[k] = mid[k];
            }
        }
    }
    Ok((0..speeds.len())
        .map(|k| match (at_lo[k], at_hi[k]) {
            (true, _) => Some(s.headway * speeds[k]),
            (false, true) => Some(hi[k]),
            (false, false) => None,
        })
        .collect())
}

/// The boundaries in the `(v, z)` plane: the smallest gap with `b >= 0` and
/// `H >= 0` at each speed (learned), the closed-form boundary, and `b = 0`.
pub fn safe_set_svg(s: &AccScenario, surfaces: &[Hypersurface]) -> Result<String, AccFigureError> {
    let (f, lead) = (AccFeatures(s.lead_speed, s.headway), lead(s)?);
    let n = 321;
    let z_max = s.generalization_gap[1];
    let mut learned = Series {
        label: "learned: H = 0".into(),
        ..Default::default()
    };
    let mut closed = Series {
        label: "Ames et al.: z - T v - (v - v0)²/(2 cd g) = 0".into(),
        dash: Dash::Dashed,
        ..Default::default()
    };
    let mut exact = Series {
        label: "exact largest feasible set (braking at the bound)".into(),
        dash: Dash::DashDot,
        ..Default::default()
    };
    let mut headway = Series {
        label: "b = z - T v = 0".into(),
        dash: Dash::Dotted,
        ..Default::default()
    };
    let speeds: Vec<f64> = (0..n)
        .map(|i| s.speed[0] + (s.speed[1] - s.speed[0]) * i as f64 / (n - 1) as f64)
        .collect();
    let boundary = exact_boundary(s, &speeds, z_max)?;
    for (&v, exact_z) in speeds.iter().zip(boundary) {
        // Smallest admitted gap at this speed, above b = 0: H is not monotone
        // in the gap, so the learned curve is the first grid gap with H >= 0.
        let z0 = s.headway * v;
        let steps = 2000;
        let first = (0..=steps)
            .map(|k| z0 + (z_max - z0) * k as f64 / steps as f64)
            .find(|z| learned_h(&f, &lead, surfaces, &[v, *z]) >= 0.0);
        if let Some(z) = first {
            learned.t.push(v);
            learned.y.push(z);
        }
        if let Some(z) = exact_z {
            exact.t.push(v);
            exact.y.push(z);
        }
        let e = (v - s.lead_speed).max(0.0);
        closed.t.push(v);
        closed.y.push(z0 + e * e / (2.0 * s.force[0] * s.g));
        headway.t.push(v);
        headway.y.push(z0);
    }
    Ok(time_svg(&TimeFigure {
        title: format!(
            "{}: the learned feasible set, the exact largest feasible set and the closed-form safe set (each above its curve)",
            s.name
        ),
        x_label: "follower speed v [m/s]".into(),
        panels: vec![TimePanel {
            y_label: "gap z [m]".into(),
            series: vec![learned, exact, closed, headway],
            ..Default::default()
        }],
        ..Default::default()
    })?)
}

/// The lead car of `s` as the obstacle the features are relative to.
fn lead(s: &AccScenario) -> Result<Hocbf<Headway>, HocbfError> {
    Hocbf::new(Headway(s.headway), &[s.k])
}

/// Errors drawing the safe-set figure.
#[derive(Debug, thiserror::Error)]
pub enum AccFigureError {
    /// The figure.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The lead's barrier.
    #[error(transparent)]
    Hocbf(#[from] HocbfError),
    /// The viability oracle.
    #[error(transparent)]
    Control(#[from] ControlError),
}
