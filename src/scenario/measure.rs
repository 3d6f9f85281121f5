//! What `feasible bench` measures through the registry: the first QP of a
//! state's label run (built, solved, and kept for another solver), timings
//! and a system's own measurements.

use super::*;

/// Median and spread of repeated timings, in nanoseconds per item.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Timing {
    /// Median over batches.
    pub median_ns: f64,
    /// 10th percentile.
    pub p10_ns: f64,
    /// 90th percentile.
    pub p90_ns: f64,
}

impl Timing {
    /// The median and the 10th and 90th percentiles of `per_item` (ns per
    /// item of each batch; NaN when empty).
    pub fn of(mut per_item: Vec<f64>) -> Self {
        per_item.sort_by(f64::total_cmp);
        let at = |q: f64| {
            let last = per_item.len().saturating_sub(1);
            per_item
                .get((last as f64 * q).round() as usize)
                .copied()
                .unwrap_or(f64::NAN)
        };
        Timing {
            median_ns: at(0.5),
            p10_ns: at(0.1),
            p90_ns: at(0.9),
        }
    }
}

/// A system's own measurement in `feasible bench` ([`SystemEntry::bench`]):
/// its line of text and its JSON value.
#[derive(Clone, Debug, Serialize)]
pub struct Measurement {
    /// Its key in the JSON report.
    pub name: String,
    /// The line `feasible bench` prints.
    pub text: String,
    /// The numbers.
    pub value: serde_json::Value,
}

/// A QP as assembled for the solver: minimise `½ uᵀ diag(diagonal) u +
/// linearᵀ u` subject to `a u >= b` (row-major `a`, one row per entry of `b`).
#[derive(Clone, Debug, PartialEq)]
pub struct AssembledQp {
    /// The cost's diagonal (controls, then CLF relaxations).
    pub diagonal: Vec<f64>,
    /// The cost's linear term.
    pub linear: Vec<f64>,
    /// The rows' coefficients.
    pub a: Vec<f64>,
    /// The rows' right-hand sides.
    pub b: Vec<f64>,
}

/// The first QP of a state's label run: how it was answered and, when
/// kept, the assembled problem (to hand to another solver).
#[derive(Clone, Debug, PartialEq)]
pub struct FirstQp {
    /// The optimal control, `None` when infeasible.
    pub u: Option<Vec<f64>>,
    /// Which path answered it.
    pub path: Option<crate::core::controller::SolvePath>,
    /// The assembled problem.
    pub problem: AssembledQp,
}

/// Builds and solves the first QP of each state's label run (rows of
/// [`LearningProblem::sample_names`] in `values`; no learned rows; every
/// placed obstacle active; each from a cold start), in order on this
/// thread, and returns how many; with `keep`, pushes each as a
/// [`FirstQp`]. The work of a QP step, for benchmarks and solver comparisons.
pub fn first_qps_of<L, const N: usize, const M: usize>(
    problem: &L,
    values: &[f64],
    mut keep: Option<&mut Vec<FirstQp>>,
) -> Result<usize, AppError>
where
    L: LearningProblem<N, M>,
{
    let names = problem.sample_names();
    check_states(&names, values)?;
    let mut qp = crate::core::plant::plant_qp(problem.plant(), 8, 2);
    let mut count = 0;
    // No learned rows: one `None` per obstacle, allocated once.
    let mut none: Vec<Option<&Learned<_>>> = Vec::new();
    for chunk in values.chunks(names.len()) {
        let Some(sample) = problem.sample_from(chunk) else {
            continue;
        };
        let s = problem.situation(&sample);
        let active = crate::core::plant::all_active(s.obstacles.len());
        let scene = crate::core::plant::Scene {
            obstacles: &s.obstacles,
            active: &active,
        };
        qp.reset_warm_start();
        none.resize(s.obstacles.len(), None);
        let out = crate::core::plant::step_qp(
            problem.plant(),
            &mut qp,
            &s.x,
            s.t,
            problem.goal(),
            scene,
            &none,
        )?;
        count += 1;
        if let Some(kept) = keep.as_deref_mut() {
            let path = qp.solve_path();
            let (diagonal, linear, a, b) = qp.last_problem();
            kept.push(FirstQp {
                u: match out {
                    crate::core::controller::QpOutcome::Feasible { u } => Some(u.to_vec()),
                    crate::core::controller::QpOutcome::Infeasible => None,
                },
                path,
                problem: AssembledQp {
                    diagonal: diagonal.to_vec(),
                    linear: linear.to_vec(),
                    a: a.to_vec(),
                    b: b.to_vec(),
                },
            });
        } else {
            std::hint::black_box(out);
        }
    }
    Ok(count)
}
