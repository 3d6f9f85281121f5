//! The expression systems' own measurement in `feasible bench`: one HOCBF
//! row of relative degree 2 (section 3 of `docs/method.md`) built by AD from
//! expressions, against the same row of hand-written Rust types, on the
//! double integrator of `scenarios/double_integrator.toml`.

use std::time::Instant;

use crate::core::barrier::{BarrierFunction, Hocbf};
use crate::core::system::{ControlAffine, Scalar};
use crate::learn::problem::{Region, sample_many};
use crate::scenario::{AppError, Measurement, Timing};
use crate::systems::parse_toml;

use super::{SystemSpec, compile_typed};

/// A planar double integrator written in Rust, the oracle of the expression one.
struct DoubleIntegrator;

impl ControlAffine<4, 2> for DoubleIntegrator {
    fn state_names(&self) -> [&str; 4] {
        ["px", "py", "vx", "vy"]
    }
    fn control_names(&self) -> [&str; 2] {
        ["ax", "ay"]
    }
    fn drift<S: Scalar>(&self, x: &[S; 4], _t: S) -> [S; 4] {
        [x[2], x[3], S::from(0.0), S::from(0.0)]
    }
    fn actuation<S: Scalar>(&self, _x: &[S; 4], _t: S) -> [[S; 2]; 4] {
        let (o, l) = (S::from(0.0), S::from(1.0));
        [[o, o], [o, o], [l, o], [o, l]]
    }
}

/// `b = (px - 5)^2 + py^2 - 4`.
#[derive(Clone, Copy)]
struct Disk;

impl BarrierFunction<4> for Disk {
    fn eval<S: Scalar>(&self, x: &[S; 4], _t: S) -> S {
        (x[0] - 5.0) * (x[0] - 5.0) + x[1] * x[1] - 4.0
    }
}

/// The HOCBF row of the double integrator's disk, hand-written and from
/// expressions, timed alternately on 1,000 band states (`quick`: fewer
/// repeats); the rows must agree (the oracle).
pub fn measurements(quick: bool) -> Result<Vec<Measurement>, AppError> {
    let name = "double_integrator";
    let spec: SystemSpec = parse_toml(
        include_str!("../../../scenarios/double_integrator.toml"),
        name,
    )?;
    let di = compile_typed::<4, 2>(&spec, name)?;
    let problem = &di
        .training
        .as_ref()
        .ok_or_else(|| AppError::Input(format!("{name}: no [training]")))?
        .problem;
    let from_expr = &di.obstacles[0];
    let hand = Hocbf::new(Disk, from_expr.gains())?;
    let xs: Vec<[f64; 4]> = sample_many(problem, 1000, Region::Band, 9);
    let hand_row = |x: &[f64; 4]| hand.row::<_, 4, 2>(&DoubleIntegrator, x, 0.0);
    let expr_row = |x: &[f64; 4]| from_expr.row::<_, 4, 2>(&di.plant.system, x, 0.0);
    let mut max_difference = 0.0f64;
    for x in &xs {
        let (a, b) = (hand_row(x)?.row, expr_row(x)?.row);
        let d = (a.c - b.c)
            .abs()
            .max((a.a[0] - b.a[0]).abs())
            .max((a.a[1] - b.a[1]).abs());
        max_difference = max_difference.max(d / (1.0 + a.c.abs()));
    }
    let batches = if quick { 11 } else { 101 };
    let (mut hand_ns, mut expr_ns) = (Vec::new(), Vec::new());
    let per_row = |t0: Instant| t0.elapsed().as_nanos() as f64 / xs.len() as f64;
    for _ in 0..batches {
        let t0 = Instant::now();
        for x in &xs {
            std::hint::black_box(hand_row(x)?);
        }
        hand_ns.push(per_row(t0));
        let t0 = Instant::now();
        for x in &xs {
            std::hint::black_box(expr_row(x)?);
        }
        expr_ns.push(per_row(t0));
    }
    let (hand, expr) = (Timing::of(hand_ns), Timing::of(expr_ns));
    Ok(vec![Measurement {
        name: "hocbf_row_degree_2".into(),
        text: format!(
            "HOCBF row of relative degree 2 (double integrator, disk): hand-written {:.0} ns, expressions {:.0} ns median (p10 {:.0}, p90 {:.0}); rows differ by at most {max_difference:.1e}",
            hand.median_ns, expr.median_ns, expr.p10_ns, expr.p90_ns
        ),
        value: serde_json::json!({
            "hand_written": hand,
            "expressions": expr,
            "max_difference": max_difference,
        }),
    }])
}
