//! The CBF–CLF–QP (paper eqs. "obj" and "objf"; `docs/method.md`, section 5):
//! one QP assembly for every system.
//!
//! Variables `x = (u, delta, s)`: the control `u ∈ R^M`, one relaxation
//! `delta_k` per CLF row and one slack `s_l` per relaxed (soft) row. Cost
//! `sum_j w_j (u_j - u_ref,j)^2 + p0 sum_k delta_k^2 + w_s sum_l s_l^2`, written
//! for the solver as `½ xᵀ P x + qᵀ x` with a diagonal `P`. Rows, all as
//! `A x >= b`, in this order:
//! - the input bounds ([`InputBounds`]: a box or a polytope `A u <= b`),
//! - the hard rows `a . u + c >= 0` in the order they were pushed (barrier
//!   rows, extra state rows such as speed limits, learned feasibility rows;
//!   a learned row outside its `H >= 0` may be relaxed with a slack),
//! - the CLF rows `a . u + c <= delta_k`.
//!
//! "Feasible" is the solver's verdict with tolerance 1e-9: some `u` within the
//! bounds meets every hard row. Before the solver, closed forms answer the QPs
//! that the separable relaxation plus at most one row decides, exactly and only
//! where the solver's tolerance cannot disagree (`CbfQp::solve_closed_form`).
//! An infeasible QP is an outcome
//! ([`QpOutcome::Infeasible`]), never an error, and [`CbfQp::blocking`] names
//! the rows of the Farkas certificate that prove it. All buffers are
//! allocated once and reused, so a solve allocates nothing.

use thiserror::Error;

use crate::core::barrier::{BarrierRow, HocbfError, Row};
use crate::core::clf::ClfRow;
use crate::core::qp::{QpError, QpProblem, QpSolver, QpStatus};

mod closed_form;

use closed_form::{ClosedAnswer, Separable};

/// Input bounds `u ∈ U`.
#[derive(Clone, Debug, PartialEq)]
pub enum InputBounds<const M: usize> {
    /// `lo_j <= u_j <= hi_j`.
    Box {
        /// Lower bounds.
        lo: [f64; M],
        /// Upper bounds.
        hi: [f64; M],
    },
    /// `A u <= b`, one row of `A` per entry of `b`.
    Polytope {
        /// Rows of `A`.
        a: Vec<[f64; M]>,
        /// Right-hand sides.
        b: Vec<f64>,
    },
    /// No bounds (the paper's Fig. 4b with the box dropped).
    Unbounded,
}

impl<const M: usize> InputBounds<M> {
    /// The symmetric box `|u_j| <= max_j`.
    pub fn symmetric(max: [f64; M]) -> Self {
        Self::Box {
            lo: max.map(|m| -m),
            hi: max,
        }
    }

    /// Number of QP rows the bounds add.
    pub fn rows(&self) -> usize {
        match self {
            Self::Box { .. } => 2 * M,
            Self::Polytope { b, .. } => b.len(),
            Self::Unbounded => 0,
        }
    }

    /// `u ∈ U` within `tol`.
    pub fn contains(&self, u: &[f64; M], tol: f64) -> bool {
        match self {
            Self::Box { lo, hi } => (0..M).all(|j| u[j] >= lo[j] - tol && u[j] <= hi[j] + tol),
            Self::Polytope { a, b } => a.iter().zip(b).all(|(ai, bi)| {
                let s: f64 = ai.iter().zip(u).map(|(x, y)| x * y).sum();
                s <= bi + tol
            }),
            Self::Unbounded => true,
        }
    }

    /// Checks that every number is finite, the box is not empty and the polytope rows match.
    pub fn validate(&self) -> Result<(), ControlError> {
        let bad = |what: String| Err(ControlError::Settings(what));
        match self {
            Self::Box { lo, hi } => {
                for j in 0..M {
                    if !(lo[j].is_finite() && hi[j].is_finite() && lo[j] <= hi[j]) {
                        return bad(format!(
                            "input bounds: component {j}: [{}, {}] is not a finite interval",
                            lo[j], hi[j]
                        ));
                    }
                }
            }
            Self::Polytope { a, b } => {
                if a.len() != b.len() {
                    return bad(format!(
                        "input bounds: {} rows of A for {} entries of b",
                        a.len(),
                        b.len()
                    ));
                }
                if a.iter().flatten().chain(b).any(|v| !v.is_finite()) {
                    return bad("input bounds: A and b must be finite".into());
                }
            }
            Self::Unbounded => {}
        }
        Ok(())
    }
}

/// Settings of the QP assembly.
#[derive(Clone, Debug, PartialEq)]
pub struct CbfQpSettings<const M: usize> {
    /// Input bounds (default: none).
    pub bounds: InputBounds<M>,
    /// Control weights `w_j` of the cost (default: 1, the paper's `H = I`).
    pub control_weight: [f64; M],
    /// Weight `p0` of every CLF relaxation `delta_k^2` (default: 1).
    pub delta_weight: f64,
    /// Relax a learned row while its `H(z) < 0` (default: true).
    ///
    /// A state outside `H >= 0` (an obstacle first sensed there) makes the hard
    /// row `dH/dz . z' >= -pH H > 0` demand a climb the bounds may not allow;
    /// the relaxed row steers back into `H >= 0` at the cost `soft_weight s^2`
    /// of its slack `s` and never makes the QP infeasible
    /// (`docs/method.md`, section 11).
    pub soften_learned_outside: bool,
    /// Weight `w_s` of the slack of a relaxed row (default: 1e4).
    pub soft_weight: f64,
    /// When the QP with the learned rows is infeasible, solve it again with
    /// every learned row relaxed; the other hard rows stay hard (default:
    /// false; closed loop only, never while labelling).
    pub relax_on_conflict: bool,
}

impl<const M: usize> Default for CbfQpSettings<M> {
    fn default() -> Self {
        Self {
            bounds: InputBounds::Unbounded,
            control_weight: [1.0; M],
            delta_weight: 1.0,
            soften_learned_outside: true,
            soft_weight: 1e4,
            relax_on_conflict: false,
        }
    }
}

/// What a row stands for: a short kind (`"disk"`, `"speed"`, `"edge"`,
/// `"learned"`, `"bound"`, ...) and an index within that kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RowTag {
    /// Kind of the row.
    pub kind: &'static str,
    /// Index (obstacle, surface or component) within the kind.
    pub index: usize,
}

impl RowTag {
    /// A tag.
    pub const fn new(kind: &'static str, index: usize) -> Self {
        Self { kind, index }
    }
}

impl std::fmt::Display for RowTag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}[{}]", self.kind, self.index)
    }
}

/// A hard row as held by the QP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HardRow<const M: usize> {
    /// `a . u + c >= 0`.
    pub row: Row<M>,
    /// What it stands for.
    pub tag: RowTag,
    /// `H(z)` when it is a learned feasibility row.
    pub learned_h: Option<f64>,
    /// Relaxed with its own slack variable.
    pub soft: bool,
}

/// A barrier row as the closed loop's sampled-data check sees it
/// ([`CbfQp::chains`]): where it sits among the hard rows, whose it is, and
/// its `psi` chain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainRow<const M: usize> {
    /// Index in [`CbfQp::rows`].
    pub index: usize,
    /// The obstacle whose row it is (`None`: a row of the plant's own, such
    /// as a speed limit; set by [`CbfQp::set_owner`]).
    pub owner: Option<usize>,
    /// The row with its chain.
    pub barrier: BarrierRow<M>,
}

/// The result of one QP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum QpOutcome<const M: usize> {
    /// The unique optimum (relaxations and slacks through [`CbfQp::deltas`]).
    Feasible {
        /// The optimal control.
        u: [f64; M],
    },
    /// No control within the bounds meets every hard row.
    Infeasible,
}

impl<const M: usize> QpOutcome<M> {
    /// The control, if feasible.
    pub fn control(&self) -> Option<[f64; M]> {
        match self {
            Self::Feasible { u } => Some(*u),
            Self::Infeasible => None,
        }
    }
}

/// Errors that stop a controller step (never "infeasible", which is an outcome).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ControlError {
    /// A row is undefined at the state.
    #[error(transparent)]
    Row(#[from] RowError),
    /// The QP solver rejected its input.
    #[error("QP solver: {0}")]
    Qp(#[from] QpError),
    /// A setting is out of range.
    #[error("{0}")]
    Settings(String),
    /// More rows or variables in one QP than [`MAX_QP_SIZE`] (memory grows
    /// with their square).
    #[error(
        "the QP has {rows} rows and {vars} variables (one hard row and one relaxation per sensed unsafe set): at most {MAX_QP_SIZE} each"
    )]
    TooLarge {
        /// Rows of the QP.
        rows: usize,
        /// Variables of the QP.
        vars: usize,
    },
    /// The work was cancelled ([`crate::learn::problem::request_cancel`]).
    #[error("cancelled")]
    Cancelled,
}

/// A row that cannot be evaluated at a state.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RowError {
    /// The state is (numerically) at a disk centre, where `b = ||p - o|| - r` is not differentiable.
    #[error("disk row undefined: state at distance {distance:e} from the centre ({x}, {y})")]
    AtCentre {
        /// Distance to the centre.
        distance: f64,
        /// Centre x.
        x: f64,
        /// Centre y.
        y: f64,
    },
    /// The state contains NaN or an infinity.
    #[error("state is not finite: {0}")]
    NonFiniteState(String),
    /// A row came out non-finite.
    #[error("{what} row is not finite at state {state}")]
    NotFinite {
        /// Which row.
        what: &'static str,
        /// The state, printed.
        state: String,
    },
    /// An automatic HOCBF or CLF row failed.
    #[error(transparent)]
    Hocbf(#[from] HocbfError),
}

/// The CBF–CLF–QP with its reusable buffers.
#[derive(Debug)]
pub struct CbfQp<const M: usize> {
    settings: CbfQpSettings<M>,
    solver: QpSolver,
    rows: Vec<HardRow<M>>,
    clfs: Vec<ClfRow<M>>,
    reference: Option<[f64; M]>,
    /// The obstacle of the rows being pushed ([`Self::set_owner`]).
    owner: Option<usize>,
    /// Record the barrier rows' chains ([`Self::record_chains`]).
    record_chains: bool,
    /// The chains recorded since [`Self::clear`].
    chains: Vec<ChainRow<M>>,
    admissible: bool,
    a: Vec<f64>,
    b: Vec<f64>,
    diagonal: Vec<f64>,
    linear: Vec<f64>,
    relaxed_on_conflict: bool,
    solved: Option<QpStatus>,
    /// `a`, `b` hold the QP of the rows pushed since the last change.
    assembled: bool,
    /// Active set of the previous solve of this sequence (the warm-start hint).
    hint: Vec<usize>,
    /// The closed-form path that answered the last solve, if one did
    /// ([`Self::solve_closed_form`]).
    closed: Option<SolvePath>,
    /// Its solution `(u, delta)` and active rows (ascending; after an
    /// infeasible verdict, the rows of its Farkas certificate).
    closed_x: Vec<f64>,
    closed_active: Vec<usize>,
    /// What the settings fix of the separable relaxation ([`Separable::base`]).
    separable_base: Option<Separable<M>>,
    /// Hard rows outside the separable relaxation (reused buffer).
    others: Vec<usize>,
    /// Breakpoints of the one-row closed form (reused buffer).
    breakpoints: Vec<f64>,
}

/// Where the solution of a QP came from (for benchmarks and tests).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SolvePath {
    /// The optimum of the separable relaxation (box, single-coordinate rows and
    /// CLF rows) met every other row.
    ClosedForm,
    /// The optimum of the separable relaxation with one more row, active at
    /// its multiplier, met every other row; or that row alone could not be
    /// met (an infeasible verdict).
    OneRow,
    /// The solver accepted the previous step's active set.
    Warm,
    /// The solver's cold start (Goldfarb–Idnani from the unconstrained minimum).
    Cold,
}

/// Most rows, and most variables, of one QP: the solver's buffers grow with
/// their square (2048 take about 200 MB), so a larger QP is an error
/// ([`ControlError::TooLarge`]) rather than an allocation that aborts.
pub const MAX_QP_SIZE: usize = 2048;

impl<const M: usize> CbfQp<M> {
    /// A QP whose buffers hold `hard_rows` hard rows and `clf_rows` CLF rows
    /// before they grow (growth happens only when more rows arrive, up to
    /// [`MAX_QP_SIZE`]).
    pub fn new(settings: CbfQpSettings<M>, hard_rows: usize, clf_rows: usize) -> Self {
        let rows = (settings.bounds.rows() + hard_rows + clf_rows).min(MAX_QP_SIZE);
        let vars = (M + clf_rows + hard_rows).min(MAX_QP_SIZE);
        let hard_rows = hard_rows.min(MAX_QP_SIZE);
        let clf_rows = clf_rows.min(MAX_QP_SIZE);
        Self {
            separable_base: Separable::base(&settings),
            settings,
            solver: QpSolver::new(vars, rows),
            rows: Vec::with_capacity(hard_rows),
            clfs: Vec::with_capacity(clf_rows),
            reference: None,
            owner: None,
            record_chains: false,
            chains: Vec::new(),
            admissible: true,
            a: Vec::with_capacity(vars * rows),
            b: Vec::with_capacity(rows),
            diagonal: Vec::with_capacity(vars),
            linear: Vec::with_capacity(vars),
            relaxed_on_conflict: false,
            solved: None,
            assembled: false,
            hint: Vec::with_capacity(vars),
            closed: None,
            closed_x: vec![0.0; vars],
            closed_active: Vec::with_capacity(vars),
            others: Vec::with_capacity(hard_rows),
            breakpoints: Vec::with_capacity(3 * M),
        }
    }

    /// Forgets the active set carried from solve to solve (the warm-start
    /// hint). Call it at the start of every sequence (a trajectory, a label)
    /// so that its results do not depend on what this workspace solved before.
    pub fn reset_warm_start(&mut self) {
        self.hint.clear();
    }

    /// Which path answered the last solve (`None` before a solve or after an error).
    pub fn solve_path(&self) -> Option<SolvePath> {
        match (self.solved, self.closed) {
            (None, _) => None,
            (Some(_), Some(path)) => Some(path),
            (Some(_), None) if self.solver.warm_started() => Some(SolvePath::Warm),
            (Some(_), None) => Some(SolvePath::Cold),
        }
    }

    /// The settings in force.
    pub fn settings(&self) -> &CbfQpSettings<M> {
        &self.settings
    }

    /// Empties the rows (keeps the buffers).
    pub fn clear(&mut self) {
        self.rows.clear();
        self.clfs.clear();
        self.reference = None;
        self.owner = None;
        self.chains.clear();
        self.admissible = true;
        self.relaxed_on_conflict = false;
        self.solved = None;
        self.assembled = false;
        self.closed = None;
    }

    /// Adds the hard row `a . u + c >= 0`.
    #[inline]
    pub fn push_hard(&mut self, row: Row<M>, tag: RowTag) {
        self.rows.push(HardRow {
            row,
            tag,
            learned_h: None,
            soft: false,
        });
    }

    /// Adds a barrier row and records whether the state lies in its sets `C_i`.
    #[inline]
    pub fn push_barrier(&mut self, row: &BarrierRow<M>, tag: RowTag) {
        self.admissible &= row.admissible();
        self.push_hard(row.row, tag);
        if self.record_chains {
            self.chains.push(ChainRow {
                index: self.rows.len() - 1,
                owner: self.owner,
                barrier: *row,
            });
        }
    }

    /// Keep each barrier row's chain and owner from now on (off by default:
    /// only the closed loop's sampled-data check reads them, and labelling
    /// should not pay for them).
    pub fn record_chains(&mut self, on: bool) {
        self.record_chains = on;
    }

    /// The barrier rows pushed since [`Self::clear`] with their chains, in
    /// push order (empty unless [`Self::record_chains`]).
    pub fn chains(&self) -> &[ChainRow<M>] {
        &self.chains
    }

    /// Marks the rows pushed from now on as obstacle `owner`'s (`None`: rows
    /// of no obstacle); [`crate::core::plant::build_qp`] sets it around each
    /// obstacle's rows.
    pub fn set_owner(&mut self, owner: Option<usize>) {
        self.owner = owner;
    }

    /// Tightens hard row `index` (in [`Self::rows`] order) to `a . u + c >= margin`
    /// (the sampled-data margin of the closed loop, `docs/method.md`, section 2.1).
    pub fn tighten(&mut self, index: usize, margin: f64) {
        if let Some(r) = self.rows.get_mut(index) {
            r.row.c -= margin;
            self.solved = None;
            self.assembled = false;
            self.closed = None;
        }
    }

    /// The reference control of the cost, if one was set.
    pub fn reference(&self) -> Option<[f64; M]> {
        self.reference
    }

    /// After a feasible solve with control `u`: the objective gave way, i.e.
    /// some CLF relaxation is positive or `u` is off the reference (above
    /// `tol`), as at the standstill equilibria of `docs/method.md`, section 4.1.
    pub fn objective_unmet(&self, u: &[f64; M], tol: f64) -> bool {
        self.deltas().iter().any(|d| *d > tol)
            || self
                .reference
                .is_some_and(|r| r.iter().zip(u).any(|(r, u)| (r - u).abs() > tol))
    }

    /// Adds a learned feasibility row `dH/dz . z' + pH H >= 0` with its `H`;
    /// relaxed while `H < 0` when [`CbfQpSettings::soften_learned_outside`].
    pub fn push_learned(&mut self, row: Row<M>, h: f64, tag: RowTag) -> Result<(), RowError> {
        if !(row.is_finite() && h.is_finite()) {
            return Err(RowError::NotFinite {
                what: "learned",
                state: format!("(a = {:?}, c = {}, H = {h})", row.a, row.c),
            });
        }
        self.admissible &= h >= 0.0;
        self.rows.push(HardRow {
            row,
            tag,
            learned_h: Some(h),
            soft: self.settings.soften_learned_outside && h < 0.0,
        });
        Ok(())
    }

    /// Adds the CLF row `a . u + c <= delta_k` with a new relaxation `delta_k`.
    pub fn push_clf(&mut self, row: ClfRow<M>) {
        self.clfs.push(row);
    }

    /// Tracks `u_ref` in the cost: `sum_j w_j (u_j - u_ref,j)^2` (default: `u_ref = 0`).
    pub fn set_reference(&mut self, u_ref: [f64; M]) {
        self.reference = Some(u_ref);
    }

    /// Every barrier row pushed so far had its state in all `C_i`, and every
    /// learned row `H >= 0` (admissibility, `docs/method.md`, section 8).
    pub fn admissible(&self) -> bool {
        self.admissible
    }

    /// The hard rows in QP order (after the bounds).
    pub fn rows(&self) -> &[HardRow<M>] {
        &self.rows
    }

    /// The CLF rows.
    pub fn clf_rows(&self) -> &[ClfRow<M>] {
        &self.clfs
    }

    /// The smallest `H` of the learned rows (`None` without learned rows).
    pub fn min_learned_h(&self) -> Option<f64> {
        self.rows
            .iter()
            .filter_map(|r| r.learned_h)
            .fold(None, |m, h| Some(m.map_or(h, |m: f64| m.min(h))))
    }

    /// Whether any row was relaxed with a slack in the last solve.
    pub fn any_relaxed(&self) -> bool {
        self.rows.iter().any(|r| r.soft)
    }

    /// Whether the last [`Self::solve`] relaxed every learned row because the
    /// QP with them was infeasible ([`CbfQpSettings::relax_on_conflict`]).
    pub fn relaxed_on_conflict(&self) -> bool {
        self.relaxed_on_conflict
    }

    /// The QP of the rows pushed since [`Self::clear`] as the solver sees it:
    /// Hessian diagonal, linear term, `A` (row-major) and `b` of
    /// `min ½ xᵀ P x + qᵀx s.t. A x >= b` (for benchmarks and reference
    /// solvers; assembled here when the last solve did not need it).
    pub fn last_problem(&mut self) -> (&[f64], &[f64], &[f64], &[f64]) {
        if !self.assembled {
            self.assemble();
        }
        (&self.diagonal, &self.linear, &self.a, &self.b)
    }

    /// The relaxations `delta` (one per CLF row) of the last feasible solve.
    pub fn deltas(&self) -> &[f64] {
        let k = self.clfs.len();
        match self.solved {
            Some(QpStatus::Solved) if self.closed.is_some() => &self.closed_x[M..M + k],
            Some(QpStatus::Solved) => &self.solver.x()[M..M + k],
            _ => &[],
        }
    }

    /// Tags of the hard rows active at the last optimum (bounds excluded).
    pub fn binding(&self) -> impl Iterator<Item = RowTag> + '_ {
        let offset = self.settings.bounds.rows();
        let n = self.rows.len();
        let active: &[usize] = match self.solved {
            Some(QpStatus::Solved) if self.closed.is_some() => &self.closed_active,
            Some(QpStatus::Solved) => self.solver.active_set(),
            _ => &[],
        };
        active
            .iter()
            .filter(move |&&i| (offset..offset + n).contains(&i))
            .map(move |&i| self.rows[i - offset].tag)
    }

    /// After an infeasible solve: the rows with a positive Farkas multiplier,
    /// which together admit no control (input bounds tagged `"bound"`), each
    /// tag once (the rows of one obstacle, such as the two disks of a pair,
    /// are adjacent and share its tag).
    pub fn blocking(&self) -> Vec<RowTag> {
        let mut tags = self.blocking_rows();
        tags.dedup();
        tags
    }

    fn blocking_rows(&self) -> Vec<RowTag> {
        if self.solved != Some(QpStatus::Infeasible) {
            return Vec::new();
        }
        let offset = self.settings.bounds.rows();
        let tag = |i: usize| {
            if i < offset {
                Some(RowTag::new("bound", i))
            } else {
                self.rows.get(i - offset).map(|r| r.tag)
            }
        };
        if self.closed.is_some() {
            return self.closed_active.iter().filter_map(|&i| tag(i)).collect();
        }
        let Some(y) = self.solver.infeasibility_certificate() else {
            return Vec::new();
        };
        y.iter()
            .enumerate()
            .filter(|(_, v)| **v > 0.0)
            .filter_map(|(i, _)| tag(i))
            .collect()
    }

    /// Solves the QP with the rows pushed since [`Self::clear`].
    pub fn solve(&mut self) -> Result<QpOutcome<M>, ControlError> {
        self.solve_relaxing(false)
    }

    /// [`Self::solve`]; when the QP is infeasible with hard learned rows and
    /// `relax_on_conflict` or [`CbfQpSettings::relax_on_conflict`] is set,
    /// solves it again with every learned row relaxed (the closed loop's
    /// default controller, `docs/method.md`, section 8.7).
    #[inline]
    pub fn solve_relaxing(
        &mut self,
        relax_on_conflict: bool,
    ) -> Result<QpOutcome<M>, ControlError> {
        self.relaxed_on_conflict = false;
        let outcome = self.solve_rows()?;
        let hard_learned = |r: &HardRow<M>| r.learned_h.is_some() && !r.soft;
        if outcome == QpOutcome::Infeasible
            && (relax_on_conflict || self.settings.relax_on_conflict)
            && self.rows.iter().any(hard_learned)
        {
            for r in self.rows.iter_mut().filter(|r| r.learned_h.is_some()) {
                r.soft = true;
            }
            self.relaxed_on_conflict = true;
            return self.solve_rows();
        }
        Ok(outcome)
    }

    fn solve_rows(&mut self) -> Result<QpOutcome<M>, ControlError> {
        self.assembled = false;
        self.closed = None;
        if let Some(answer) = self.solve_closed_form() {
            self.hint.clear();
            return Ok(match answer {
                ClosedAnswer::Optimum { u, path } => {
                    self.closed = Some(path);
                    self.solved = Some(QpStatus::Solved);
                    self.hint.extend_from_slice(&self.closed_active);
                    QpOutcome::Feasible { u }
                }
                ClosedAnswer::Infeasible => {
                    self.closed = Some(SolvePath::OneRow);
                    self.solved = Some(QpStatus::Infeasible);
                    QpOutcome::Infeasible
                }
            });
        }
        self.assemble();
        let (n, m) = (self.diagonal.len(), self.b.len());
        if n > MAX_QP_SIZE || m > MAX_QP_SIZE {
            return Err(ControlError::TooLarge { rows: m, vars: n });
        }
        if n > self.solver.max_vars() || m > self.solver.max_rows() {
            // More rows than sized for: grow once, then reuse.
            self.solver =
                QpSolver::new(n.max(self.solver.max_vars()), m.max(self.solver.max_rows()));
        }
        let problem = QpProblem::diagonal(&self.diagonal, &self.linear, &self.a, &self.b);
        let status = self.solver.solve_with_hint(&problem, &self.hint);
        self.hint.clear();
        let status = status?;
        self.solved = Some(status);
        Ok(match status {
            QpStatus::Solved => {
                self.hint.extend_from_slice(self.solver.active_set());
                let x = self.solver.x();
                QpOutcome::Feasible {
                    u: std::array::from_fn(|j| x[j]),
                }
            }
            QpStatus::Infeasible => QpOutcome::Infeasible,
        })
    }

    /// Writes the QP of the pushed rows into `diagonal`, `linear`, `a`, `b`.
    fn assemble(&mut self) {
        let k = self.clfs.len();
        let n_soft = self.rows.iter().filter(|r| r.soft).count();
        let n = M + k + n_soft;
        self.diagonal.clear();
        for w in &self.settings.control_weight {
            self.diagonal.push(2.0 * w);
        }
        self.diagonal
            .resize(M + k, 2.0 * self.settings.delta_weight);
        self.diagonal.resize(n, 2.0 * self.settings.soft_weight);
        self.linear.clear();
        self.linear.resize(n, 0.0);
        if let Some(r) = self.reference {
            for ((q, w), rj) in self
                .linear
                .iter_mut()
                .zip(&self.settings.control_weight)
                .zip(r)
            {
                *q = -2.0 * w * rj;
            }
        }
        let m = self.settings.bounds.rows() + self.rows.len() + k;
        self.a.clear();
        self.a.resize(m * n, 0.0);
        self.b.clear();
        let b = &mut self.b;
        let mut rows_out = self.a.chunks_exact_mut(n);
        // Row `coef_u . u + delta_k + slack_l >= rhs` into the next zeroed row.
        let mut push = |u: &[f64; M], delta: Option<usize>, slack: Option<usize>, rhs: f64| {
            let Some(row) = rows_out.next() else {
                unreachable!("assemble: {m} rows sized");
            };
            row[..M].copy_from_slice(u);
            if let Some(kk) = delta {
                row[M + kk] = 1.0;
            }
            if let Some(j) = slack {
                row[M + k + j] = 1.0;
            }
            b.push(rhs);
        };
        match &self.settings.bounds {
            InputBounds::Box { lo, hi } => {
                for j in 0..M {
                    let mut e = [0.0; M];
                    e[j] = 1.0;
                    push(&e, None, None, lo[j]);
                    e[j] = -1.0;
                    push(&e, None, None, -hi[j]);
                }
            }
            InputBounds::Polytope { a: rows, b: rhs } => {
                // A u <= b  <=>  -A u >= -b.
                for (r, bi) in rows.iter().zip(rhs) {
                    push(&r.map(|v| 0.0 - v), None, None, -bi);
                }
            }
            InputBounds::Unbounded => {}
        }
        let mut next_slack = 0;
        for r in &self.rows {
            let slack = r.soft.then(|| {
                next_slack += 1;
                next_slack - 1
            });
            push(&r.row.a, None, slack, -r.row.c);
        }
        // a . u + c <= delta  <=>  -a . u + delta >= c (0 - a keeps zeros positive).
        for (kk, clf) in self.clfs.iter().enumerate() {
            push(&clf.a.map(|v| 0.0 - v), Some(kk), None, clf.c);
        }
        self.assembled = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]
        /// Robot-like QPs (box, speed rows, up to three dense rows, one of them
        /// perhaps relaxed, two CLF rows, a reference): whichever path answers
        /// (closed form, one-row closed form, warm start from the previous QP,
        /// cold start), the verdict is the cold solver's, an infeasible one
        /// names its blocking rows, and the optimum agrees to 1e-9.
        #[test]
        fn every_path_matches_the_cold_solver(
            v in 0.0..2.0f64,
            dense in proptest::collection::vec((-3.0..3.0f64, -3.0..3.0f64, -2.0..4.0f64), 0..4),
            soft_last in any::<bool>(),
            e in -3.0..3.0f64, ev in -2.0..2.0f64,
            reference in proptest::option::of((-0.5..0.5f64, -1.0..1.0f64)),
            repeat in 0..3usize,
        ) {
            let mut q = qp();
            let mut cold = QpSolver::new(8, 16);
            for step in 0..=repeat {
                q.clear();
                let shift = 0.05 * step as f64;
                q.push_hard(Row { a: [0.0, 1.0], c: v }, RowTag::new("speed", 0));
                q.push_hard(Row { a: [0.0, -1.0], c: 2.0 - v }, RowTag::new("speed", 1));
                for (i, &(a1, a2, c)) in dense.iter().enumerate() {
                    let row = Row { a: [a1, a2], c: c - shift };
                    if soft_last && i + 1 == dense.len() {
                        q.push_learned(row, -0.5, RowTag::new("learned", i)).unwrap();
                    } else {
                        q.push_hard(row, RowTag::new("disk", i));
                    }
                }
                q.push_clf(ClfRow { a: [2.0 * e, 0.0], c: 10.0 * e * e });
                q.push_clf(ClfRow { a: [0.0, 2.0 * ev], c: 10.0 * ev * ev });
                if let Some((r1, r2)) = reference {
                    q.set_reference([r1, r2]);
                }
                let out = q.solve().unwrap();
                let path = q.solve_path().unwrap();
                let (d, l, a, b) = q.last_problem();
                let status = cold.solve(&QpProblem::diagonal(d, l, a, b)).unwrap();
                match out {
                    QpOutcome::Feasible { u } => {
                        prop_assert_eq!(status, QpStatus::Solved, "{:?}", path);
                        let x = cold.x();
                        for j in 0..2 {
                            prop_assert!((u[j] - x[j]).abs() < 1e-9, "{:?}: {:?} vs {:?}", path, u, x);
                        }
                        for (kk, dl) in q.deltas().iter().enumerate() {
                            prop_assert!((dl - x[2 + kk]).abs() < 1e-9 * (1.0 + dl.abs()));
                        }
                    }
                    QpOutcome::Infeasible => {
                        prop_assert!(matches!(path, SolvePath::Cold | SolvePath::OneRow), "{:?}", path);
                        prop_assert_eq!(status, QpStatus::Infeasible);
                        prop_assert!(!q.blocking().is_empty());
                    }
                }
            }
        }
    }

    /// On 20,000 robot-like QPs (seed 3) both one-row answers occur; each
    /// optimum is the cold solver's to 1e-9 and each infeasible verdict
    /// carries a valid Farkas certificate of the assembled QP:
    /// `y >= 0`, `Aᵀ y = 0`, `bᵀ y > 0`, with `y = 1` on the row and
    /// `|α_j|` (over the bound's coefficient) on the interval ends.
    #[test]
    fn one_row_answers_match_the_solver_and_certify_infeasibility() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut cold = QpSolver::new(8, 16);
        let (mut optima, mut verdicts) = (0, 0);
        for _ in 0..20_000 {
            let mut q = qp();
            let v: f64 = rng.random_range(0.0..2.0);
            q.push_hard(
                Row {
                    a: [0.0, 1.0],
                    c: v,
                },
                RowTag::new("speed", 0),
            );
            for i in 0..rng.random_range(1..3) {
                let a = [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)];
                let row = Row {
                    a,
                    c: rng.random_range(-2.0..1.0),
                };
                q.push_hard(row, RowTag::new("disk", i));
            }
            let (e, ev): (f64, f64) = (rng.random_range(-3.0..3.0), rng.random_range(-2.0..2.0));
            q.push_clf(ClfRow {
                a: [2.0 * e, 0.0],
                c: 10.0 * e * e,
            });
            q.push_clf(ClfRow {
                a: [0.0, 2.0 * ev],
                c: 10.0 * ev * ev,
            });
            let out = q.solve().unwrap();
            if q.solve_path() != Some(SolvePath::OneRow) {
                continue;
            }
            let certificate = q.closed_active.clone();
            let (d, l, a, b) = q.last_problem();
            let n = d.len();
            let status = cold.solve(&QpProblem::diagonal(d, l, a, b)).unwrap();
            match out {
                QpOutcome::Feasible { u } => {
                    optima += 1;
                    assert_eq!(status, QpStatus::Solved);
                    assert!((u[0] - cold.x()[0]).abs() < 1e-9 && (u[1] - cold.x()[1]).abs() < 1e-9);
                }
                QpOutcome::Infeasible => {
                    verdicts += 1;
                    assert_eq!(status, QpStatus::Infeasible);
                    // The interval ends act on one control each; the row does not.
                    let on_one =
                        |i: usize| a[i * n..i * n + 2].iter().filter(|v| **v != 0.0).count() == 1;
                    let (ends, dense): (Vec<usize>, Vec<usize>) =
                        certificate.iter().partition(|&&i| on_one(i));
                    assert_eq!(dense.len(), 1, "{certificate:?}");
                    let row = &a[dense[0] * n..dense[0] * n + n];
                    let mut y = vec![0.0; b.len()];
                    y[dense[0]] = 1.0;
                    for &i in &ends {
                        let j = (0..2).find(|&j| a[i * n + j] != 0.0).unwrap();
                        y[i] = -row[j] / a[i * n + j];
                        assert!(y[i] > 0.0);
                    }
                    for col in 0..n {
                        let s: f64 = (0..b.len()).map(|i| y[i] * a[i * n + col]).sum();
                        assert!(s.abs() < 1e-12, "column {col}: {s}");
                    }
                    let by: f64 = y.iter().zip(b).map(|(y, b)| y * b).sum();
                    assert!(by > 0.0, "{by}");
                }
            }
        }
        assert!(
            optima > 1_000 && verdicts > 500,
            "{optima} optima, {verdicts} verdicts"
        );
    }

    /// The closed form answers when no dense row binds, and reports the
    /// bound that clamps as binding; a binding dense row goes to the solver.
    #[test]
    fn closed_form_answers_only_when_no_other_row_binds() {
        let mut q = qp();
        q.push_hard(
            Row {
                a: [0.0, 1.0],
                c: 0.3,
            },
            RowTag::new("speed", 0),
        );
        q.push_hard(
            Row {
                a: [1.0, 1.0],
                c: 5.0,
            },
            RowTag::new("disk", 0),
        );
        q.push_clf(ClfRow {
            a: [0.0, 2.0],
            c: 10.0,
        });
        let QpOutcome::Feasible { u } = q.solve().unwrap() else {
            panic!("feasible")
        };
        assert_eq!(q.solve_path(), Some(SolvePath::ClosedForm));
        // min u2² + d² s.t. d >= 2 u2 + 10: u2 = -20/5 = -4, clamped by the speed row to -0.3.
        assert_eq!(u, [0.0, -0.3]);
        assert_eq!(q.binding().collect::<Vec<_>>(), [RowTag::new("speed", 0)]);
        assert!((q.deltas()[0] - 9.4).abs() < 1e-15);
        // A dense row that the relaxed optimum violates: active at its
        // multiplier. min u1² + u2² + d² s.t. d >= 2 u2 + 10, u1 + u2 >= 0.1:
        // u1 = λ/2 clamps at 0.2 (λ = 0.4), u2 = (λ - 40)/10 leaves -0.5 at
        // λ = 35 and meets the row at λ = 39: u = (0.2, -0.1).
        let disk = |c: f64| Row { a: [1.0, 1.0], c };
        let push = |q: &mut CbfQp<2>, rows: &[Row<2>]| {
            q.clear();
            for (i, r) in rows.iter().enumerate() {
                q.push_hard(*r, RowTag::new("disk", i));
            }
            q.push_clf(ClfRow {
                a: [0.0, 2.0],
                c: 10.0,
            });
        };
        push(&mut q, &[disk(-0.1)]);
        let QpOutcome::Feasible { u } = q.solve().unwrap() else {
            panic!("feasible")
        };
        assert_eq!(q.solve_path(), Some(SolvePath::OneRow));
        assert!(
            (u[0] - 0.2).abs() < 1e-15 && (u[1] + 0.1).abs() < 1e-15,
            "{u:?}"
        );
        assert!((q.deltas()[0] - 9.8).abs() < 1e-14);
        assert_eq!(q.binding().collect::<Vec<_>>(), [RowTag::new("disk", 0)]);
        // That row alone out of reach (u1 + u2 <= 0.7 on the box): infeasible,
        // certified by the row and the two upper bounds.
        push(&mut q, &[disk(-0.8)]);
        assert_eq!(q.solve().unwrap(), QpOutcome::Infeasible);
        assert_eq!(q.solve_path(), Some(SolvePath::OneRow));
        assert_eq!(
            q.blocking(),
            [
                RowTag::new("bound", 1),
                RowTag::new("bound", 3),
                RowTag::new("disk", 0)
            ]
        );
        // Two rows, each violated at the other's one-row optimum ((0.2, -0.1)
        // and (-0.2, -0.45)): the solver decides, warm from the last active
        // set, unless reset.
        let both = |c: f64| [disk(-0.1), Row { a: [-1.0, 1.0], c }];
        push(&mut q, &both(0.25));
        let QpOutcome::Feasible { u } = q.solve().unwrap() else {
            panic!("feasible")
        };
        assert_eq!(q.solve_path(), Some(SolvePath::Cold));
        assert!(
            u[0] + u[1] >= 0.1 - 1e-12 && u[1] - u[0] >= -0.25 - 1e-12,
            "{u:?}"
        );
        assert_eq!(q.binding().count(), 2);
        push(&mut q, &both(0.24));
        q.solve().unwrap();
        assert_eq!(q.solve_path(), Some(SolvePath::Warm));
        q.reset_warm_start();
        push(&mut q, &both(0.24));
        q.solve().unwrap();
        assert_eq!(q.solve_path(), Some(SolvePath::Cold));
    }

    fn qp() -> CbfQp<2> {
        CbfQp::new(
            CbfQpSettings {
                bounds: InputBounds::symmetric([0.2, 0.5]),
                ..CbfQpSettings::default()
            },
            4,
            2,
        )
    }

    /// Minimise `u1² + u2² + delta²` with the CLF `u1 + 1 <= delta`: the
    /// optimum splits the unit between `u1` and `delta`.
    #[test]
    fn clf_row_is_relaxed_and_shared_with_the_control() {
        let mut q = qp();
        q.push_clf(ClfRow {
            a: [1.0, 0.0],
            c: 1.0,
        });
        let QpOutcome::Feasible { u } = q.solve().unwrap() else {
            panic!("feasible")
        };
        // min u1² + d² s.t. d >= u1 + 1: u1 = -1/2 (clamped to the box -0.2).
        assert!((u[0] + 0.2).abs() < 1e-12 && u[1].abs() < 1e-12, "{u:?}");
        assert!((q.deltas()[0] - 0.8).abs() < 1e-12);
        assert_eq!(q.binding().count(), 0);
    }

    /// Two hard rows that no control in the box can meet are named by the certificate.
    #[test]
    fn infeasible_names_the_blocking_rows() {
        let mut q = qp();
        q.push_hard(
            Row {
                a: [0.0, 1.0],
                c: -0.4,
            },
            RowTag::new("speed", 0),
        );
        q.push_hard(
            Row {
                a: [1.0, 0.0],
                c: -1.0,
            },
            RowTag::new("disk", 3),
        );
        assert_eq!(q.solve().unwrap(), QpOutcome::Infeasible);
        let blocking = q.blocking();
        assert!(blocking.contains(&RowTag::new("disk", 3)), "{blocking:?}");
        assert!(!blocking.contains(&RowTag::new("speed", 0)), "{blocking:?}");
    }

    /// A learned row with `H < 0` is relaxed; with relaxation off it is hard.
    #[test]
    fn learned_row_is_soft_only_outside() {
        let impossible = Row {
            a: [0.0, 0.0],
            c: -1.0,
        };
        let mut soft = qp();
        soft.push_learned(impossible, -1.0, RowTag::new("learned", 0))
            .unwrap();
        assert!(!soft.admissible());
        assert!(matches!(soft.solve().unwrap(), QpOutcome::Feasible { .. }));
        let mut hard = CbfQp::new(
            CbfQpSettings {
                soften_learned_outside: false,
                ..qp().settings().clone()
            },
            2,
            0,
        );
        hard.push_learned(impossible, -1.0, RowTag::new("learned", 0))
            .unwrap();
        assert_eq!(hard.solve().unwrap(), QpOutcome::Infeasible);
        // ... unless the closed loop relaxes learned rows on conflict.
        let mut relaxing = CbfQp::new(
            CbfQpSettings {
                soften_learned_outside: false,
                relax_on_conflict: true,
                ..qp().settings().clone()
            },
            2,
            0,
        );
        relaxing
            .push_learned(impossible, 0.5, RowTag::new("learned", 0))
            .unwrap();
        assert!(matches!(
            relaxing.solve().unwrap(),
            QpOutcome::Feasible { .. }
        ));
        assert!(relaxing.relaxed_on_conflict());
    }

    /// A reference control is tracked: without rows the optimum is `u_ref` (clamped).
    #[test]
    fn reference_control_is_tracked() {
        let mut q = qp();
        q.set_reference([0.1, 1.0]);
        let QpOutcome::Feasible { u } = q.solve().unwrap() else {
            panic!("feasible")
        };
        assert!(
            (u[0] - 0.1).abs() < 1e-12 && (u[1] - 0.5).abs() < 1e-12,
            "{u:?}"
        );
    }

    #[test]
    fn polytope_bounds_are_rows() {
        // u1 + u2 <= 1, -u1 <= 0, -u2 <= 0; reference (2, 2): optimum (0.5, 0.5).
        let mut q = CbfQp::new(
            CbfQpSettings {
                bounds: InputBounds::Polytope {
                    a: vec![[1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]],
                    b: vec![1.0, 0.0, 0.0],
                },
                ..CbfQpSettings::default()
            },
            0,
            0,
        );
        q.set_reference([2.0, 2.0]);
        let QpOutcome::Feasible { u } = q.solve().unwrap() else {
            panic!("feasible")
        };
        assert!(
            (u[0] - 0.5).abs() < 1e-12 && (u[1] - 0.5).abs() < 1e-12,
            "{u:?}"
        );
        assert!(q.settings().bounds.contains(&u, 1e-12));
    }
}
