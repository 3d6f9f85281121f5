//! The metrics of a learned constraint (`docs/method.md`, section 9), each
//! with the number of samples behind it: the in-band infeasibility rate,
//! generalization (rate and `H >= 0` share), and coverage, our addition
//! (among states feasible without learned rows, the share the learned rows
//! admit: an `H` that admits nothing has rate 0 and coverage 0, so the two
//! must be read together), and kernel coverage, the same share among the
//! states the viability oracle admits ([`crate::core::viability`], section
//! 9.1). Also the one-sided Wilson bound of the stop rule and the
//! paper-layout tables.

use serde::{Deserialize, Serialize};

use crate::core::controller::InputBounds;
use crate::core::learned::Hypersurface;
use crate::core::plant::{Label, Plant};
use crate::core::viability::WitnessSearch;
use crate::learn::labeller::Via;
use crate::learn::problem::{
    LearningProblem, Region, inside_surfaces, sample_many, with_witnesses,
};
use crate::learn::settings::{IterationRow, LearnError, LearnSettings, seed_for};

/// A rate with the count behind it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Measured {
    /// The share.
    pub value: f64,
    /// Numerator.
    pub count: usize,
    /// Denominator.
    pub of: usize,
}

impl Measured {
    /// `count / of` (0 when `of` is 0) with its counts.
    pub fn new(count: usize, of: usize) -> Self {
        Self {
            value: if of == 0 {
                0.0
            } else {
                count as f64 / of as f64
            },
            count,
            of,
        }
    }
}

/// Final evaluation of a set of hypersurfaces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// In-band infeasibility rate (over admissible states).
    pub in_band_rate: Measured,
    /// Generalization band infeasibility rate.
    pub generalization_rate: Measured,
    /// Generalization band share with every `H >= 0` (among states inside every `C_i`).
    pub generalization_h_nonnegative: Measured,
    /// Among states admissible and feasible without learned rows, the share with every `H >= 0`.
    pub coverage: Measured,
    /// Kernel coverage: among admissible states from which some control
    /// sequence keeps every hard row satisfiable for the horizon (the
    /// viability oracle, [`crate::core::viability`]; plain-feasible states
    /// included), the share with every `H >= 0`. `None` where the oracle
    /// does not apply (inputs not a box) and in files written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernel_coverage: Option<Measured>,
}

/// Most batches of `test_samples` states drawn to reach the admissible target.
pub const MAX_TEST_BATCHES: usize = 20;

/// [`evaluate_with`] with the counts of `settings`.
pub fn evaluate<L, const N: usize, const M: usize>(
    problem: &L,
    surfaces: &[Hypersurface],
    settings: &LearnSettings,
    seed: u64,
) -> Result<Evaluation, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    evaluate_via(problem, surfaces, settings, seed, Via::LOCAL)
}

/// [`evaluate`] with its labels from `via` (the final evaluation of a
/// training run whose labels go to a [`crate::learn::labeller::Labeller`]).
pub fn evaluate_via<L, const N: usize, const M: usize>(
    problem: &L,
    surfaces: &[Hypersurface],
    settings: &LearnSettings,
    seed: u64,
    via: Via<'_>,
) -> Result<Evaluation, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    measure(
        problem,
        surfaces,
        settings.test_samples,
        settings.generalization_samples,
        settings,
        seed,
        via,
    )
}

/// In-band rate, generalization and coverage of `surfaces`.
///
/// The in-band rate is a share of *admissible* states, and a conservative `H`
/// discards many (coverage 0.65 admits about 15k of 25k draws), so with
/// `until_admissible` the test set is drawn in batches of `test_samples`
/// states until at least `test_samples` are admissible, or
/// [`MAX_TEST_BATCHES`] batches are drawn; otherwise one batch. The first
/// batch is the stream a single draw would use. `settings` gives
/// [`LearnSettings::test_until_admissible`] and the oracle's search
/// ([`LearnSettings::viability`]); the counts are the arguments.
pub fn evaluate_with<L, const N: usize, const M: usize>(
    problem: &L,
    surfaces: &[Hypersurface],
    test_samples: usize,
    generalization_samples: usize,
    settings: &LearnSettings,
    seed: u64,
) -> Result<Evaluation, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    measure(
        problem,
        surfaces,
        test_samples,
        generalization_samples,
        settings,
        seed,
        Via::LOCAL,
    )
}

/// [`evaluate_with`], labelling through `via`.
#[allow(clippy::too_many_arguments)]
fn measure<L, const N: usize, const M: usize>(
    problem: &L,
    surfaces: &[Hypersurface],
    test_samples: usize,
    generalization_samples: usize,
    settings: &LearnSettings,
    seed: u64,
    via: Via<'_>,
) -> Result<Evaluation, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let until_admissible = settings.test_until_admissible;
    let count = |labels: &[Label], which: Label| labels.iter().filter(|l| **l == which).count();
    let mut test = Vec::new();
    let mut with = Vec::new();
    let batches = if until_admissible {
        MAX_TEST_BATCHES
    } else {
        1
    };
    for batch in 0..batches {
        let states = sample_many(
            problem,
            test_samples,
            Region::Band,
            seed_for(seed, 1000 + batch, 2),
        );
        with.extend(via.label_all(problem, &states, surfaces, None)?);
        test.extend(states);
        if with.len() - count(&with, Label::NotAdmissible) >= test_samples {
            break;
        }
    }
    let admissible = with.len() - count(&with, Label::NotAdmissible);
    let in_band_rate = Measured::new(count(&with, Label::Infeasible), admissible);
    let gen_states = sample_many(
        problem,
        generalization_samples,
        Region::Generalization,
        seed_for(seed, 1000, 3),
    );
    let gen_with = via.label_all(problem, &gen_states, surfaces, None)?;
    let gen_adm = gen_with.len() - count(&gen_with, Label::NotAdmissible);
    let generalization_rate = Measured::new(count(&gen_with, Label::Infeasible), gen_adm);
    // H >= 0 share among states inside every C_i (admissible without learned rows).
    let gen_plain = via.label_all(problem, &gen_states, &[], None)?;
    let gen_in_c = gen_plain.len() - count(&gen_plain, Label::NotAdmissible);
    let gen_h_ok = gen_plain
        .iter()
        .zip(&gen_with)
        .filter(|(p, l)| **p != Label::NotAdmissible && **l != Label::NotAdmissible)
        .count();
    // Coverage: among states admissible and feasible without learned rows, share with every H >= 0.
    // Batch by batch, as drawn: another study of the same problem and seed
    // draws the same batches, and the label cache then serves them.
    let mut test_plain = Vec::with_capacity(test.len());
    for batch in test.chunks(test_samples.max(1)) {
        test_plain.extend(via.label_all(problem, batch, &[], None)?);
    }
    let coverage = covered_share(problem, surfaces, &test, &test_plain);
    let kernel_coverage =
        kernel_coverage(problem, surfaces, &test, &test_plain, &settings.viability)?;
    Ok(Evaluation {
        in_band_rate,
        generalization_rate,
        generalization_h_nonnegative: Measured::new(gen_h_ok, gen_in_c),
        coverage,
        kernel_coverage,
    })
}

/// Among the states of `test` the viability oracle admits, the share inside
/// every surface; `plain` are their labels without learned rows, whose
/// feasible states need no search (the QP's own controls are a witness).
/// `None` where the input set is not a box.
fn kernel_coverage<L, const N: usize, const M: usize>(
    problem: &L,
    surfaces: &[Hypersurface],
    test: &[L::Sample],
    plain: &[Label],
    search: &WitnessSearch,
) -> Result<Option<Measured>, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    if !matches!(
        problem.plant().qp_settings().bounds,
        InputBounds::Box { .. }
    ) {
        return Ok(None);
    }
    let labels = with_witnesses(problem, test, plain.to_vec(), None, search)?;
    Ok(Some(covered_share(problem, surfaces, test, &labels)))
}

/// Among the states of `test` labelled feasible in `labels`, the share with
/// every `H >= 0` of `surfaces` (coverage against the set the labels name).
fn covered_share<L, const N: usize, const M: usize>(
    problem: &L,
    surfaces: &[Hypersurface],
    test: &[L::Sample],
    labels: &[Label],
) -> Measured
where
    L: LearningProblem<N, M> + ?Sized,
{
    let mut feasible = 0;
    let mut covered = 0;
    for (s, l) in test.iter().zip(labels) {
        if *l == Label::Feasible {
            feasible += 1;
            if inside_surfaces(problem, s, surfaces) {
                covered += 1;
            }
        }
    }
    Measured::new(covered, feasible)
}

/// One-sided Wilson upper bound of a binomial share `count / of` at `confidence`.
pub fn wilson_upper(count: usize, of: usize, confidence: f64) -> f64 {
    if of == 0 {
        return 1.0;
    }
    if confidence <= 0.0 {
        return count as f64 / of as f64;
    }
    wilson_score(count, of, standard_normal_quantile(confidence)).1
}

/// The Wilson score interval of a binomial share `count / of` at the normal
/// quantile `z` (1.96 for two-sided 95 %), clamped to `[0, 1]`; `(0, 1)`
/// when nothing was counted.
pub fn wilson_interval(count: usize, of: usize, z: f64) -> (f64, f64) {
    if of == 0 {
        return (0.0, 1.0);
    }
    let (lo, hi) = wilson_score(count, of, z);
    (lo.max(0.0), hi.min(1.0))
}

/// The Wilson score bounds `(p + z²/2n ∓ z √(p(1-p)/n + z²/4n²)) / (1 + z²/n)`
/// of `count / of` (`of > 0`), unclamped.
fn wilson_score(count: usize, of: usize, z: f64) -> (f64, f64) {
    let n = of as f64;
    let p = count as f64 / n;
    let z2 = z * z;
    let centre = p + z2 / (2.0 * n);
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    let scale = 1.0 + z2 / n;
    ((centre - half) / scale, (centre + half) / scale)
}

/// The standard normal quantile (Acklam's rational approximation, |error| < 1.2e-9).
pub fn standard_normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let p = p.clamp(1e-12, 1.0 - 1e-12);
    let tail = |q: f64| {
        let r = (-2.0 * q.ln()).sqrt();
        (((((C[0] * r + C[1]) * r + C[2]) * r + C[3]) * r + C[4]) * r + C[5])
            / ((((D[0] * r + D[1]) * r + D[2]) * r + D[3]) * r + 1.0)
    };
    if p < 0.02425 {
        tail(p)
    } else if p > 1.0 - 0.02425 {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

fn thousands(n: usize) -> String {
    if n >= 1000 {
        let k = n as f64 / 1000.0;
        if (k - k.round()).abs() < 1e-9 {
            format!("{}k", k.round())
        } else {
            format!("{k:.1}k")
        }
    } else {
        n.to_string()
    }
}

/// The training table in the layout of the paper's Tables I/II, then the test rows.
pub fn format_table(table: &[IterationRow], evaluation: &Evaluation) -> String {
    let mut out = String::from("iter. | QP inf. rate | classi. accu. | train | test\n");
    out.push_str("------+--------------+---------------+-------+------------------\n");
    for r in table {
        let acc = r
            .accuracy
            .map(|a| format!("{a:.4}"))
            .unwrap_or_else(|| "-".into());
        out.push_str(&format!(
            "{:<5} | {:<12.4} | {:<13} | {:<5} | {} ({})   [{} infeasible of {} admissible]\n",
            r.iteration,
            r.infeasibility_rate,
            acc,
            thousands(r.train),
            thousands(r.accuracy_samples),
            thousands(r.sampled),
            r.infeasible,
            r.admissible
        ));
    }
    let e = evaluation;
    out.push_str(&format!(
        "test  | {:<12.4} |               |       | {}   [{} infeasible of {} admissible]\n",
        e.in_band_rate.value,
        thousands(e.in_band_rate.of),
        e.in_band_rate.count,
        e.in_band_rate.of
    ));
    out.push_str(&format!(
        "gen.  | {:<12.4} | {:<13.4} |       | {}   [H >= 0 on {} of {}]\n",
        e.generalization_rate.value,
        e.generalization_h_nonnegative.value,
        thousands(e.generalization_h_nonnegative.of),
        e.generalization_h_nonnegative.count,
        e.generalization_h_nonnegative.of
    ));
    out.push_str(&format!(
        "coverage (not in the paper): {:.4} ({} of {} plain-feasible states admitted)\n",
        e.coverage.value, e.coverage.count, e.coverage.of
    ));
    if let Some(k) = &e.kernel_coverage {
        out.push_str(&format!(
            "kernel coverage (not in the paper): {:.4} ({} of {} viable states admitted)\n",
            k.value, k.count, k.of
        ));
    }
    out
}

/// The evaluation as lines of text.
pub fn format_evaluation(e: &Evaluation) -> String {
    let kernel = e.kernel_coverage.map_or(String::new(), |k| {
        format!(
            "\nkernel coverage: {:.6} ({} of {} viable)",
            k.value, k.count, k.of
        )
    });
    format!(
        "in-band infeasibility rate: {:.6} ({} of {} admissible)\ngeneralization infeasibility rate: {:.6} ({} of {})\ngeneralization H >= 0: {:.6} ({} of {})\ncoverage: {:.6} ({} of {})",
        e.in_band_rate.value,
        e.in_band_rate.count,
        e.in_band_rate.of,
        e.generalization_rate.value,
        e.generalization_rate.count,
        e.generalization_rate.of,
        e.generalization_h_nonnegative.value,
        e.generalization_h_nonnegative.count,
        e.generalization_h_nonnegative.of,
        e.coverage.value,
        e.coverage.count,
        e.coverage.of
    ) + &kernel
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_quantile_and_wilson_bound() {
        assert!((standard_normal_quantile(0.95) - 1.6448536269514722).abs() < 1e-8);
        assert!((standard_normal_quantile(0.5)).abs() < 1e-12);
        assert!((standard_normal_quantile(0.001) + 3.090232306167813).abs() < 1e-8);
        // 8 of 8916 at 95 %: well above the point estimate 0.0009.
        let up = wilson_upper(8, 8916, 0.95);
        assert!(up > 0.0015 && up < 0.0017, "{up}");
        assert_eq!(wilson_upper(3, 10, 0.0), 0.3);
        assert!(wilson_upper(0, 100_000, 0.95) < 3e-5);
        // Two-sided 95 %: 3 of 10 lies in (0.108, 0.603); nothing counted: (0, 1).
        let (lo, hi) = wilson_interval(3, 10, 1.959_964);
        assert!(
            (lo - 0.1078).abs() < 1e-3 && (hi - 0.6032).abs() < 1e-3,
            "{lo} {hi}"
        );
        assert_eq!(wilson_interval(0, 0, 1.96), (0.0, 1.0));
        assert_eq!(wilson_interval(0, 50, 1.96).0, 0.0);
    }
}
