//! The viability oracle (`docs/method.md`, section 9.1): is there *some*
//! admissible control sequence that keeps every hard row of the QP
//! (eqs. "constraint", the plant's state rows) satisfiable for `N` steps?
//!
//! The paper's labels ask whether *the QP's own* controls stay feasible; the
//! largest set a learned constraint could keep is the set from which some
//! controls do (the `N`-step viability kernel of the sampled-data loop). A
//! learned set is judged by how much of it it covers.
//!
//! The oracle's label (`crate::learn::problem::viability_all`) is `+1`
//! where the plain QP's own controls already are such a sequence, else where
//! [`witness`] finds one. [`witness`] searches among the controls that hold one
//! vertex of the input box for [`WitnessSearch::segment`] steps at a time
//! (depth first, the lower vertex first, at most
//! [`WitnessSearch::budget`] segments per state). Its answer is one-sided:
//! a [`Label::Feasible`] carries a witness (the state *is* in the kernel);
//! a [`Label::Infeasible`] means no witness of that form was found. Where
//! the best escape is a held vertex, it is exact: for ACC (one control, a
//! row that is an upper bound on the force) braking at the bound is the
//! pointwise best control, and every state of the band reaches `v < v0`,
//! after which the row only loosens, within the label horizon (section 9.1
//! gives the argument).

use crate::core::check::Fields;
use crate::core::controller::{CbfQp, ControlError, InputBounds};
use crate::core::plant::{Label, Plant, Scene, all_active, push_hard_rows};
use crate::core::system::ControlAffine;

/// How [`witness`] searches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WitnessSearch {
    /// Steps each vertex is held before the search branches (default: 10).
    pub segment: usize,
    /// Most held segments tried per state (default: 256); a search that
    /// runs out answers "not found".
    pub budget: usize,
}

impl Default for WitnessSearch {
    fn default() -> Self {
        Self {
            segment: 10,
            budget: 256,
        }
    }
}

impl WitnessSearch {
    /// Checks that both counts are at least 1, naming them `{table}segment`
    /// and `{table}budget` through `ck` (the learning settings check them as
    /// `viability.segment`, `viability.budget`).
    pub fn check<E>(&self, ck: &Fields<'_, E>, table: &str) -> Result<(), E> {
        ck.at_least(&format!("{table}segment"), self.segment, 1)?;
        ck.at_least(&format!("{table}budget"), self.budget, 1)
    }

    /// [`Self::check`] with a message naming the field.
    pub fn validate(&self) -> Result<(), String> {
        let ck = Fields::new(|field: &str, value, expected: &str| {
            format!("viability search: {field} = {value}: expected {expected}")
        });
        self.check(&ck, "")
    }
}

/// The vertices of a box of inputs, lower bounds first (vertex `i` takes
/// the upper bound of control `j` where bit `j` of `i` is set).
fn vertices<const M: usize>(bounds: &InputBounds<M>) -> Result<Vec<[f64; M]>, ControlError> {
    let InputBounds::Box { lo, hi } = bounds else {
        return Err(ControlError::Settings(
            "the viability oracle searches the vertices of a box of inputs; this QP's input set is not a box".into(),
        ));
    };
    if M >= 16 {
        return Err(ControlError::Settings(format!(
            "the viability oracle searches 2^M input vertices: M = {M} controls is too many"
        )));
    }
    Ok((0..1usize << M)
        .map(|i| std::array::from_fn(|j| if i >> j & 1 == 1 { hi[j] } else { lo[j] }))
        .collect())
}

/// `u` satisfies every hard (not relaxed) row of `qp`.
fn meets_rows<const M: usize>(qp: &CbfQp<M>, u: &[f64; M]) -> bool {
    qp.rows().iter().filter(|r| !r.soft).all(|r| {
        let s: f64 = r.row.a.iter().zip(u).map(|(a, v)| a * v).sum();
        s + r.row.c >= 0.0
    })
}

/// The label of the `N`-step viability oracle at `x0`, time `t0`, with every
/// obstacle of `obstacles` active and no learned row: not admissible as
/// [`crate::core::plant::label_run`] says, [`Label::Feasible`] with a
/// witness, else [`Label::Infeasible`] (none found; see the module doc).
#[allow(clippy::too_many_arguments)]
pub fn witness<P, const N: usize, const M: usize>(
    plant: &P,
    qp: &mut CbfQp<M>,
    x0: &[f64; N],
    t0: f64,
    obstacles: &[P::Obstacle],
    horizon: usize,
    search: &WitnessSearch,
) -> Result<Label, ControlError>
where
    P: Plant<N, M> + ?Sized,
{
    search.validate().map_err(ControlError::Settings)?;
    let active = all_active(obstacles.len());
    let scene = Scene {
        obstacles,
        active: &active,
    };
    push_hard_rows(plant, qp, x0, t0, scene)?;
    if !qp.admissible() {
        return Ok(Label::NotAdmissible);
    }
    let corners = vertices(&plant.qp_settings().bounds)?;
    let mut search = Search {
        plant,
        qp,
        scene,
        t0,
        horizon,
        segment: search.segment,
        budget: search.budget,
        corners: &corners,
    };
    Ok(if search.from(x0, 0)? {
        Label::Feasible
    } else {
        Label::Infeasible
    })
}

/// The depth-first search of [`witness`].
struct Search<'a, P: Plant<N, M> + ?Sized, const N: usize, const M: usize> {
    plant: &'a P,
    qp: &'a mut CbfQp<M>,
    scene: Scene<'a, P::Obstacle>,
    t0: f64,
    horizon: usize,
    segment: usize,
    budget: usize,
    corners: &'a [[f64; M]],
}

impl<P: Plant<N, M> + ?Sized, const N: usize, const M: usize> Search<'_, P, N, M> {
    /// A witness from `x` at step `k` exists among the remaining budget.
    fn from(&mut self, x: &[f64; N], k: usize) -> Result<bool, ControlError> {
        if k >= self.horizon {
            return Ok(true);
        }
        let dt = self.plant.dt();
        let t = self.t0 + k as f64 * dt;
        // Every QP left is feasible whatever the controls: any control is a witness.
        if self
            .plant
            .settled(x, t, self.scene.obstacles, self.horizon - k)
        {
            return Ok(true);
        }
        let end = (k + self.segment).min(self.horizon);
        for c in 0..self.corners.len() {
            if self.budget == 0 {
                return Ok(false);
            }
            self.budget -= 1;
            let u = self.corners[c];
            let mut y = *x;
            let mut held = true;
            for j in k..end {
                let tj = self.t0 + j as f64 * dt;
                push_hard_rows(self.plant, self.qp, &y, tj, self.scene)?;
                if !meets_rows(self.qp, &u) {
                    held = false;
                    break;
                }
                y = self.plant.system().step(&y, &u, tj, dt);
            }
            if held && self.from(&y, end)? {
                return Ok(true);
            }
        }
        Ok(false)
    }
}
