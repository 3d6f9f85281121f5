//! What the closed loop adds around the QP (`docs/method.md`, sections 2.1
//! and 4.1): the controller kind ([`ControllerKind`]), the sampled-data check
//! that keeps every barrier `>= 0` at and between samples ([`SampledData`]),
//! the standstill (deadlock) rule and its escape ([`DeadlockRule`],
//! [`Escape`]), and the stall rule of the outcome ([`StallRule`]).
//!
//! The paper's controller (`ControllerKind::Paper`) is the plain zero-order
//! hold of paper §II: one QP per step, its control held for `dt`. The default
//! adds the two closed-loop mechanisms; labels never use them.

use crate::core::check::Fields;
use crate::core::controller::InputBounds;

/// Which closed-loop controller runs the QP (scenario key
/// `[closed_loop] controller`, flag `--controller`).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's loop with the sampled-data check and deadlock resolution.
    #[default]
    Default,
    /// The paper's loop exactly: one QP per step, nothing else.
    Paper,
}

impl ControllerKind {
    /// Every kind with its name.
    pub const ALL: [(&'static str, Self); 2] = [("default", Self::Default), ("paper", Self::Paper)];

    /// `default` or `paper`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Default => "default",
            Self::Paper => "paper",
        }
    }

    /// The kind called `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().find(|(n, _)| *n == name).map(|(_, k)| *k)
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// When a run that is still moving counts as stalled (`docs/method.md`, section 9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StallRule {
    /// Speed below which the system counts as stopped (default: 1e-3).
    pub speed: f64,
    /// Time it must stay below that speed, to the end of the run and away
    /// from the goal (default: 5 s).
    pub duration: f64,
}

impl Default for StallRule {
    fn default() -> Self {
        Self {
            speed: 1e-3,
            duration: 5.0,
        }
    }
}

/// The sampled-data check (`docs/method.md`, section 2.1): after each QP the
/// step is predicted with the held control; if an obstacle's clearance would
/// fall below zero at one of the [`ClosedLoop::clearance_points`] of the
/// step, or the next state would leave a set `C_i` of a HOCBF chain, the QP
/// is solved again with the failing rows tightened by a margin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampledData {
    /// How often a step's margins may grow before the step keeps its best
    /// control (default: 16; each try doubles the margin).
    pub max_tries: usize,
}

impl Default for SampledData {
    fn default() -> Self {
        Self { max_tries: 16 }
    }
}

/// When the loop counts as standing still in front of a barrier, and how long
/// an escape may last (`docs/method.md`, section 4.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeadlockRule {
    /// Speed below which the system counts as at rest (default: 0.01).
    pub speed: f64,
    /// Time at rest, with a barrier or learned row binding and the objective
    /// giving way, before the escape starts (default: 1 s).
    pub duration: f64,
    /// Longest escape before the objective returns (default: 20 s).
    pub max_escape: f64,
}

impl Default for DeadlockRule {
    fn default() -> Self {
        Self {
            speed: 0.01,
            duration: 1.0,
            max_escape: 20.0,
        }
    }
}

/// Everything the closed loop does beyond one QP per step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosedLoop {
    /// Which controller this is.
    pub kind: ControllerKind,
    /// The stall rule of the outcome.
    pub stall: StallRule,
    /// Points per step at which the clearance is measured (the step's end
    /// included; default: 8). The same for every controller, so that a
    /// collision between samples is counted whichever controller ran.
    pub clearance_points: usize,
    /// The sampled-data check (`None` for the paper's controller).
    pub sampled_data: Option<SampledData>,
    /// The deadlock rule (`None` for the paper's controller).
    pub deadlock: Option<DeadlockRule>,
    /// When the QP with the learned rows is infeasible, solve it again with
    /// every learned row relaxed; barrier rows stay hard (`true` for the
    /// default controller; `docs/method.md`, section 8.7).
    pub relax_on_conflict: bool,
}

impl ClosedLoop {
    /// The loop of controller `kind` with the default rules.
    pub fn new(kind: ControllerKind) -> Self {
        let on = kind == ControllerKind::Default;
        Self {
            kind,
            stall: StallRule::default(),
            clearance_points: 8,
            sampled_data: on.then(SampledData::default),
            deadlock: on.then(DeadlockRule::default),
            relax_on_conflict: on,
        }
    }

    /// Checks the numbers (a message naming the field).
    pub fn validate(&self) -> Result<(), String> {
        let ck = Fields::new(|field: &str, value, expected: &str| {
            format!("closed loop: {field} = {value}: expected {expected}")
        });
        ck.positive("stall.speed", self.stall.speed)?;
        ck.positive("stall.duration", self.stall.duration)?;
        let points = self.clearance_points;
        ck.require(
            (1..=1000).contains(&points),
            "clearance_points",
            points,
            "1 to 1000",
        )?;
        if let Some(s) = self.sampled_data {
            let tries = s.max_tries;
            ck.require(
                (1..=64).contains(&tries),
                "sampled_data.max_tries",
                tries,
                "1 to 64",
            )?;
        }
        if let Some(d) = self.deadlock {
            ck.positive("deadlock.speed", d.speed)?;
            ck.positive("deadlock.duration", d.duration)?;
            ck.positive("deadlock.max_escape", d.max_escape)?;
        }
        Ok(())
    }
}

impl Default for ClosedLoop {
    fn default() -> Self {
        Self::new(ControllerKind::Default)
    }
}

/// A standstill being resolved: when it was detected and the control
/// directions of the rows that held the system ([`crate::core::plant::Plant::escape_objective`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Escape<const M: usize> {
    /// Time the escape started.
    pub since: f64,
    /// `a` of every hard row binding when the standstill was detected.
    pub blocking: Vec<[f64; M]>,
    /// The system moves again (speed at least ten times the rest speed):
    /// the generic escape then ends.
    pub released: bool,
}

impl<const M: usize> Escape<M> {
    /// A unit control direction orthogonal to every blocking row's `a`: the
    /// first coordinate axis with a component left after projecting out the
    /// blocking directions (Gram–Schmidt), normalised. `None` when the
    /// blocking rows span every direction.
    pub fn tangent(&self) -> Option<[f64; M]> {
        let mut basis: Vec<[f64; M]> = Vec::with_capacity(self.blocking.len());
        for a in &self.blocking {
            if let Some(q) = orthonormal_rest(*a, &basis) {
                basis.push(q);
            }
        }
        (0..M).find_map(|j| {
            let mut e = [0.0; M];
            e[j] = 1.0;
            orthonormal_rest(e, &basis)
        })
    }

    /// The reference of the generic escape: `base` plus `tangent` scaled to
    /// half the input box along it (1 without bounds).
    pub fn reference(&self, base: [f64; M], bounds: &InputBounds<M>) -> Option<[f64; M]> {
        let dir = self.tangent()?;
        let scale = match bounds {
            InputBounds::Box { lo, hi } => {
                // Half the box's reach along `dir` from its centre.
                0.5 * (0..M)
                    .filter(|&j| dir[j].abs() > 1e-12)
                    .map(|j| 0.5 * (hi[j] - lo[j]) / dir[j].abs())
                    .fold(f64::INFINITY, f64::min)
            }
            InputBounds::Polytope { .. } | InputBounds::Unbounded => 1.0,
        };
        let scale = if scale.is_finite() { scale } else { 1.0 };
        Some(std::array::from_fn(|j| base[j] + scale * dir[j]))
    }
}

/// `v` with its components along `basis` removed, normalised; `None` when
/// nothing (relative 1e-9) is left.
fn orthonormal_rest<const M: usize>(mut v: [f64; M], basis: &[[f64; M]]) -> Option<[f64; M]> {
    let norm0 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(norm0.is_finite() && norm0 > 0.0) {
        return None;
    }
    for q in basis {
        let dot: f64 = v.iter().zip(q).map(|(a, b)| a * b).sum();
        for (vi, qi) in v.iter_mut().zip(q) {
            *vi -= dot * qi;
        }
    }
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    (norm > 1e-9 * norm0).then(|| v.map(|x| x / norm))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangent_is_orthogonal_to_the_blocking_rows() {
        let e = Escape {
            since: 0.0,
            blocking: vec![[1.0, 1.0, 0.0]],
            released: false,
        };
        let t = e.tangent().unwrap();
        assert!((t[0] + t[1]).abs() < 1e-12);
        assert!((t.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-12);
        // Rows spanning the plane leave no direction.
        let full = Escape {
            since: 0.0,
            blocking: vec![[1.0, 0.0], [1.0, 1.0]],
            released: false,
        };
        assert_eq!(full.tangent(), None);
        // A unicycle at rest: the disk row has no turn-rate part, so the
        // escape turns.
        let robot = Escape {
            since: 0.0,
            blocking: vec![[0.0, -0.8]],
            released: false,
        };
        assert_eq!(robot.tangent(), Some([1.0, 0.0]));
        let r = robot
            .reference([0.0, 0.5], &InputBounds::symmetric([0.2, 0.5]))
            .unwrap();
        assert!((r[0] - 0.1).abs() < 1e-12 && (r[1] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn paper_kind_adds_nothing() {
        let p = ClosedLoop::new(ControllerKind::Paper);
        assert!(p.sampled_data.is_none() && p.deadlock.is_none() && !p.relax_on_conflict);
        assert!(ClosedLoop::default().sampled_data.is_some());
        assert_eq!(
            ControllerKind::from_name("paper"),
            Some(ControllerKind::Paper)
        );
        assert_eq!(ControllerKind::from_name("x"), None);
        let bad = ClosedLoop {
            clearance_points: 0,
            ..ClosedLoop::default()
        };
        assert!(bad.validate().unwrap_err().contains("clearance_points"));
    }
}
