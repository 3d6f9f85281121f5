//! TEMPORARY shim over Clarabel until the Goldfarb–Idnani solver lands.
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use thiserror::Error;

/// QP `min 0.5 x'Px + q'x  s.t. A x >= b`.
pub struct QpProblem<'a> { pub p: &'a [f64], pub q: &'a [f64], pub a: &'a [f64], pub b: &'a [f64] }
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus { Solved, Infeasible }
#[derive(Debug, Error, Clone, PartialEq)]
pub enum QpError { #[error("bad")] Bad }
#[derive(Debug)]
pub struct QpSolver { x: Vec<f64> }
impl QpSolver {
    pub fn new(n: usize, _m: usize) -> Self { Self { x: vec![0.0; n] } }
    pub fn x(&self) -> &[f64] { &self.x }
    pub fn solve(&mut self, pr: &QpProblem<'_>) -> Result<QpStatus, QpError> {
        let n = pr.q.len(); let m = pr.b.len();
        let mut rows = vec![]; for i in 0..n { rows.push(pr.p[i*n..(i+1)*n].to_vec()); }
        let p = CscMatrix::from(&rows).to_triu();
        let mut arows = vec![]; for i in 0..m { arows.push(pr.a[i*n..(i+1)*n].iter().map(|v| -v).collect::<Vec<_>>()); }
        let a = CscMatrix::from(&arows);
        let b: Vec<f64> = pr.b.iter().map(|v| -v).collect();
        let cones = [NonnegativeConeT(m)];
        let settings = DefaultSettingsBuilder::default().verbose(false).tol_gap_abs(1e-12).tol_gap_rel(1e-12).tol_feas(1e-12).build().map_err(|_| QpError::Bad)?;
        let mut s = DefaultSolver::new(&p, pr.q, &a, &b, &cones, settings).map_err(|_| QpError::Bad)?;
        s.solve();
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => { self.x.copy_from_slice(&s.solution.x); Ok(QpStatus::Solved) }
            _ => Ok(QpStatus::Infeasible),
        }
    }
}
