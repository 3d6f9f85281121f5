//! The figure of an expression-defined run: states, controls with their
//! box, and the smallest clearance over the obstacles, against time.

use crate::core::barrier::BarrierFunction;
use crate::core::controller::InputBounds;
use crate::plot::{PlotError, RunEnd, Series, TimeFigure, TimePanel, time_svg};
use crate::scenario::RunRecord;

use super::Compiled;

/// `run` of `system` as an SVG with three panels.
pub(crate) fn run_svg<const N: usize, const M: usize>(
    system: &Compiled<N, M>,
    run: &RunRecord,
    learned: bool,
) -> Result<String, PlotError> {
    let rows = run.t.len();
    let end = |t: &[f64]| {
        run.infeasible_at
            .and(t.last())
            .map(|&at| (RunEnd::Infeasible, at))
    };
    let state = |i: usize| -> Vec<f64> { (0..rows).map(|k| run.states[k * N + i]).collect() };
    let states: Vec<Series> = (0..N)
        .map(|i| Series {
            label: run.state_names[i].clone(),
            t: run.t.clone(),
            y: state(i),
            end: end(&run.t),
            ..Default::default()
        })
        .collect();
    let applied: Vec<usize> = (0..rows)
        .filter(|&k| run.controls[k * M].is_finite())
        .collect();
    let control_t: Vec<f64> = applied.iter().map(|&k| run.t[k]).collect();
    let controls: Vec<Series> = (0..M)
        .map(|j| Series {
            label: run.control_names[j].clone(),
            y: applied.iter().map(|&k| run.controls[k * M + j]).collect(),
            end: end(&control_t),
            t: control_t.clone(),
            ..Default::default()
        })
        .collect();
    // One dashed pair of bounds when every control shares the same box.
    let bounds = match &system.plant.qp.bounds {
        InputBounds::Box { lo, hi }
            if lo.iter().all(|l| *l == lo[0]) && hi.iter().all(|h| *h == hi[0]) =>
        {
            Some((lo[0], hi[0]))
        }
        _ => None,
    };
    let clearance: Vec<f64> = (0..rows)
        .map(|k| {
            let x: [f64; N] = std::array::from_fn(|i| run.states[k * N + i]);
            system
                .obstacles
                .iter()
                .map(|o| BarrierFunction::<N>::clearance(&o.barrier, &x, run.t[k]))
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let mut panels = vec![
        TimePanel {
            y_label: "states".into(),
            series: states,
            ..Default::default()
        },
        TimePanel {
            y_label: "controls".into(),
            series: controls,
            bounds,
            ..Default::default()
        },
    ];
    if !system.obstacles.is_empty() {
        panels.push(TimePanel {
            y_label: "min clearance".into(),
            series: vec![Series {
                label: "clearance".into(),
                t: run.t.clone(),
                y: clearance,
                end: end(&run.t),
                ..Default::default()
            }],
            bounds: Some((0.0, 0.0)),
            ..Default::default()
        });
    }
    time_svg(&TimeFigure {
        title: format!(
            "{}: {} ({})",
            system.name,
            if learned {
                "with learned feasibility constraint"
            } else {
                "plain CBF-CLF-QP"
            },
            run.outcome.name()
        ),
        x_label: "t [s]".into(),
        panels,
        ..Default::default()
    })
}
