//! `feasible`: control-barrier-function controllers that stay feasible.
//!
//! An implementation of "Learning Feasibility Constraints for Control Barrier
//! Functions" (W. Xiao, C. G. Cassandras, C. A. Belta, European Control
//! Conference 2023, arXiv:2303.09403), with every choice the paper leaves open
//! fixed and explained in `docs/method.md`. A control-affine system
//! `x' = f(x) + g(x) u` (paper eq. "affine") is driven by one QP per
//! zero-order-hold step (eq. "obj"): minimise `u^T H u + p0 delta^2` subject to
//! the input bounds, relaxed CLFs, and one HOCBF row per unsafe set (eq.
//! "constraint"). Under tight bounds that QP turns infeasible; the method
//! samples states around each unsafe-set *type*, labels them by QP feasibility
//! over a horizon, fits an SVM hypersurface `H(z) >= 0` and enforces it as one
//! more CBF row (eqs. "feaset", "objf"), repeating until few sampled states fail.
//!
//! | paper | code |
//! |---|---|
//! | `f(x)`, `g(x)` | [`core::system::ControlAffine::drift`], [`core::system::ControlAffine::actuation`] |
//! | `b(x)`, its relative degree `m` | [`core::barrier::BarrierFunction`], [`core::barrier::Hocbf::degree`] |
//! | `psi_i` (eq. "functions") | [`core::barrier::BarrierRow::psi`] |
//! | `alpha_i(psi) = p_i psi` | [`core::barrier::Hocbf::gains`] |
//! | `Lf^m b + Lg Lf^(m-1) b u + ...` (eq. "constraint") | [`core::barrier::Hocbf::row`] |
//! | CLFs with relaxations `delta` | [`core::clf::clf_row`], [`core::clf::ClfRow`] |
//! | the QP (eqs. "obj", "objf") | [`core::controller::CbfQp`], solved by [`core::qp::QpSolver`] |
//! | a problem: system, rows, objective | [`core::plant::Plant`], [`core::composed::ComposedPlant`] |
//! | `z = φ(x)` | [`core::learned::FeatureMap`] |
//! | `H(z) = z^T Q z + q^T z + c` | [`core::learned::Hypersurface`], fitted by [`learn::svm::fit`] |
//! | feasibility row (eq. "feaset") | [`core::learned::learned_row`], [`core::plant::Plant::learned_rows`] |
//! | labels, `H_t` | [`learn::problem::label_all`], [`core::plant::label_run`] |
//! | feedback training (Fig. "work") | [`learn::feedback::train`] |
//!
//! Data flows one way: [`core`] (system → barriers and CLFs → QP → controller
//! → learned row → plant → simulation) → [`learn`] (sampling and labels → SVM
//! → feedback loop → metrics → model file) → [`plot`] (SVG figures from plain
//! data) → [`paper`] (what an experiment of `reproduce` returns) →
//! [`scenario`] (the interface a system implements) → [`systems`] (the
//! unicycle robot, the overtaking car, adaptive cruise control and systems
//! from expressions, and their registry) → [`api`] (entry points that look
//! systems up) → [`report`] (`reproduce`'s page, benchmarks). [`io`] writes
//! files atomically.
#![deny(missing_docs)]

// Lets `systems::acc`, written as a user's own system would be, name the
// crate `feasible` from inside it (examples/acc.rs compiles it from outside).
extern crate self as feasible;

pub mod api;
pub mod core;
pub mod io;
pub mod learn;
pub mod paper;
pub mod plot;
pub mod report;
pub mod scenario;
pub mod systems;
