//! The generic core: any control-affine system, barriers of any relative
//! degree, one QP assembly, one closed loop.
//!
//! Data flows one way: [`system`] (the dynamics `f`, `g` and the step) →
//! [`barrier`] (HOCBF rows by exact differentiation, paper eqs. "functions",
//! "constraint") and [`clf`] (relaxed CLF rows) → [`qp`] (the dense
//! Goldfarb–Idnani solver) → [`controller`] (the CBF–CLF–QP of eqs. "obj",
//! "objf") → [`learned`] (the learned feasibility row, eq. "feaset") →
//! [`plant`] (a problem stated once: rows of the system, its obstacles and
//! goal) → [`simulate`] (the closed loop, with [`closed_loop`]'s sampled-data
//! check and deadlock escape). [`viability`] asks whether *some* control sequence keeps the
//! rows satisfiable (the kernel learned sets are measured against). [`lp2d`] is the exact 2-D LP
//! feasibility oracle the tests check the solver against. [`expr`] compiles
//! user-written text (`f`, `g`, barriers, CLFs, features) into programs
//! evaluated on the same scalars, so user systems differentiate like built-in ones.

pub mod barrier;
pub mod check;
pub mod clf;
pub mod closed_loop;
pub mod composed;
pub mod controller;
pub mod expr;
pub mod learned;
pub mod lp2d;
pub mod plant;
pub mod qp;
pub mod simulate;
pub mod system;
pub mod viability;
