//! Feedback training of feasibility constraints (paper §IV-C, Fig. "work";
//! SPEC §8–9), with the metrics of SPEC §9.
//!
//! Iteration `k`: sample states in the band, label them with every learned
//! row so far in the QP (and `H >= 0` in admissibility), measure the
//! infeasibility rate; stop if it is below `eps`; else fit the SVM on a
//! class-balanced training set, measure its accuracy on a class-balanced
//! held-out set, and add its hypersurface. The final model is then tested in
//! band (infeasibility rate), out of band (generalization) and for coverage.
//!
//! Choices the paper leaves open, decided by measurement on robot-regular
//! (training seeds 1–3, destinations a–h, sensor seeds 0–2):
//! - **Replace, keeping old negatives** ([`Combine::Replace`], `keep_negatives`):
//!   the literal loop (surfaces joined, each trained on its own iteration's
//!   samples only) ended with coverage 0.22–0.49 and a non-monotone rate, and
//!   7/24 closed-loop successes. A state infeasible with fewer rows stays
//!   infeasible with more (horizon 1), so every earlier negative remains a valid
//!   training point for the surface that replaces the old one. At horizon 60
//!   (robot-irregular, [`LearnSettings::table_two`]) the surfaces are joined
//!   instead: a replacement reshapes the closed loop the labels follow and was
//!   worse than its predecessor on one seed of three; joined, every seed tested
//!   below 0.0004.
//! - **Top-up sampling**: a class short of the training counts is filled from
//!   extra batches (the paper's Table I trains on 0.8k and 0.6k samples in
//!   iterations 2–3, which 10k/60k band samples at rates 0.05/0.006 cannot fill
//!   class-balanced otherwise). The table's rate always uses the first batch.
//! - **Balanced classes, equal weights, `C = 10`** (see [`LearnSettings::svm`]).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::controller::{ControlError, Quadratic4};
use crate::label::{Label, LabelSetting};
use crate::svm::{SvmError, SvmModel, SvmParams, fit};

/// How a new hypersurface combines with the previous ones (paper §IV-C leaves it open).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Combine {
    /// Keep every hypersurface; each adds a row (the intersection of the `H_k >= 0`).
    Join,
    /// The new hypersurface replaces the old (the paper's wording).
    Replace,
}

/// Sample counts of one iteration (paper Tables I–II, "train" and "test" columns).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IterationCounts {
    /// States sampled to measure the infeasibility rate (the bracketed test count).
    pub rate_samples: usize,
    /// Training samples (class-balanced: half per class at most).
    pub train: usize,
    /// Held-out accuracy samples (class-balanced).
    pub accuracy: usize,
}

/// Settings of the feedback loop. Missing fields in a file take the
/// [`LearnSettings::table_one`] values, so older model files still load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnSettings {
    /// Stop when the infeasibility rate is below this (default: 0.001).
    pub eps: f64,
    /// One-sided confidence with which the rate must be below `eps` to stop
    /// (default: 0.95; 0 stops on the point estimate, as the paper).
    ///
    /// The rate is measured on a finite sample (10k states in the paper's
    /// iteration 2): 8 infeasible of 8,916 is a point estimate of 0.0009 but an
    /// upper bound of 0.0016, and that surface tested at 0.0008 on 25k states.
    pub confidence: f64,
    /// Iteration limit, counting the last measurement (default: 6, so at most 5 fits).
    /// The final model is the set of surfaces with the lowest measured rate.
    pub max_iterations: usize,
    /// Counts per iteration; the last entry repeats (default: the paper's Table I).
    pub schedule: Vec<IterationCounts>,
    /// Admissible in-band test states of the final model (default: 25,000;
    /// drawn in batches of this size until reached, see [`evaluate`]).
    pub test_samples: usize,
    /// Generalization-band samples (default: 20,000).
    pub generalization_samples: usize,
    /// How hypersurfaces combine (default: replace; join in
    /// [`Self::table_two`]; see the module doc).
    pub combine: Combine,
    /// SVM parameters (default: the paper's kernel `k1 = 0.9`, `k2 = 0.4`,
    /// `C = 10`, equal class weights on class-balanced sets). `C` is not given
    /// in the paper; measured on robot-regular destinations a–h × 3 sensor
    /// seeds: `C = 1` reached 14/24, `C = 10` 18/24, `C = 100` 15–18/24.
    pub svm: SvmParams,
    /// Keep the infeasible states of every earlier iteration in the training set (default: true).
    ///
    /// Sound at horizon 1: a row added to an infeasible QP leaves it infeasible.
    pub keep_negatives: bool,
    /// Extra sampling batches (each `rate_samples` states) drawn when a class is
    /// short of half the training and accuracy counts (default: 4). They feed the
    /// SVM only; the rate is measured on the first batch.
    pub top_up_batches: usize,
    /// States drawn near the current boundary, `0 <= H(z) < boundary_width`,
    /// as a share of each iteration's rate samples (default: 0, off). They feed
    /// the SVM only: closed-loop trajectories ride `H = 0`, where a uniform band
    /// sample rarely lands (SPEC §11). Measured on robot-regular (share 0.5):
    /// the loop no longer converges (rate 0.005–0.014 after 6 iterations), so
    /// it is off by default.
    pub boundary_share: f64,
    /// Width of the boundary layer in units of `H`, whose SVM margin is 1 (default: 1).
    pub boundary_width: f64,
    /// Label horizon of the boundary states (default: 1, the table's horizon
    /// for regular sets; a longer one asks that the boundary hold for that
    /// many steps).
    pub boundary_horizon: usize,
}

impl Default for LearnSettings {
    fn default() -> Self {
        Self::table_one()
    }
}

impl LearnSettings {
    /// The paper's Table I counts (regular obstacle, horizon 1).
    pub fn table_one() -> Self {
        Self {
            eps: 0.001,
            confidence: 0.95,
            max_iterations: 6,
            schedule: vec![
                IterationCounts {
                    rate_samples: 20_000,
                    train: 2_000,
                    accuracy: 1_000,
                },
                IterationCounts {
                    rate_samples: 10_000,
                    train: 800,
                    accuracy: 200,
                },
                IterationCounts {
                    rate_samples: 60_000,
                    train: 600,
                    accuracy: 200,
                },
            ],
            test_samples: 25_000,
            generalization_samples: 20_000,
            combine: Combine::Replace,
            svm: SvmParams {
                c: 10.0,
                ..SvmParams::default()
            },
            keep_negatives: true,
            top_up_batches: 4,
            boundary_share: 0.0,
            boundary_width: 1.0,
            boundary_horizon: 1,
        }
    }

    /// The paper's Table II rate counts (irregular obstacle, horizon 60), with
    /// larger SVM sets from iteration 2 and a stop at the paper's test rate.
    ///
    /// Measured on seed 1 with the paper's train counts (5k, 1.2k, 1k): rates
    /// 0.1074, 0.0171, 0.0030, 0.0006, then 0.0111 and 0.149 when run on, and
    /// the iteration-4 surface tested at 71 of 130,858 (0.00054). With 20k
    /// (what the pool holds, about 10k–15k) the loop fell monotonically to
    /// 0.0005 and 0.0002 and tested at 41 of 133,382 (0.00031); seed 3
    /// tested at 0.00024, seed 2 rose after its 0.0008 surface and tested at
    /// 0.0008 (relabelling the kept negatives with the current rows, or
    /// `C = 3`, did not stop that rise). Stopping at
    /// SPEC's `eps = 0.001` would end at the 0.0005 surface, above the
    /// paper's in-band test rate of 0.0004, so this table stops at `eps =
    /// 0.0004` (set `eps = 0.001` in `[training.learning]` for SPEC's stop).
    ///
    /// At horizon 60 the surfaces are **joined** ([`Combine::Join`]): a
    /// replacement reshapes the closed loop the labels follow, and seed 2's
    /// replacement after its 0.0008 surface was worse (0.0051). Joined, the
    /// loop fell monotonically on every seed and tested at 36/128,834,
    /// 40/128,281, 24/127,084 (seeds 1–3; 0.00019–0.00031; coverage 0.49
    /// against 0.51–0.52 replaced); with bearing features at 33/105,777,
    /// 28/103,246, 22/103,683.
    pub fn table_two() -> Self {
        Self {
            eps: 0.0004,
            combine: Combine::Join,
            schedule: vec![
                IterationCounts {
                    rate_samples: 36_000,
                    train: 5_000,
                    accuracy: 1_000,
                },
                IterationCounts {
                    rate_samples: 90_000,
                    train: 20_000,
                    accuracy: 2_000,
                },
                IterationCounts {
                    rate_samples: 270_000,
                    train: 20_000,
                    accuracy: 2_000,
                },
            ],
            test_samples: 100_000,
            generalization_samples: 100_000,
            // Measured at horizon 60 (seed 1): C = 1 converged in 4 iterations
            // (rate 0.0006, test 0.00044); C = 10 oscillated (0.0022 to 0.19).
            svm: SvmParams::default(),
            ..Self::table_one()
        }
    }

    /// Checks the settings.
    pub fn validate(&self) -> Result<(), LearnError> {
        let bad = |field: &str, value: String, expected: &str| LearnError::Settings {
            field: field.to_owned(),
            value,
            expected: expected.to_owned(),
        };
        if !(self.eps.is_finite() && self.eps > 0.0 && self.eps < 1.0) {
            return Err(bad("eps", self.eps.to_string(), "a number in (0, 1)"));
        }
        if !(self.confidence.is_finite() && (0.0..1.0).contains(&self.confidence)) {
            return Err(bad(
                "confidence",
                self.confidence.to_string(),
                "a number in [0, 1)",
            ));
        }
        if self.max_iterations == 0 {
            return Err(bad("max_iterations", "0".into(), "at least 1"));
        }
        if self.schedule.is_empty() {
            return Err(bad("schedule", "[]".into(), "at least one iteration"));
        }
        for (i, c) in self.schedule.iter().enumerate() {
            if c.rate_samples == 0 || c.train < 2 || c.accuracy < 2 {
                return Err(bad(
                    &format!("schedule[{i}]"),
                    format!("{c:?}"),
                    "rate_samples >= 1, train >= 2 and accuracy >= 2",
                ));
            }
        }
        self.svm.validate()?;
        Ok(())
    }

    /// Counts of iteration `k` (0-based).
    pub fn counts(&self, k: usize) -> IterationCounts {
        self.schedule[k.min(self.schedule.len() - 1)]
    }
}

/// Errors of the learning loop.
#[derive(Debug, Error)]
pub enum LearnError {
    /// A setting is out of range.
    #[error("learning setting `{field}` = {value}: expected {expected}")]
    Settings {
        /// Field.
        field: String,
        /// Value.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// Labelling failed.
    #[error("labelling: {0}")]
    Control(#[from] ControlError),
    /// The SVM rejected its data.
    #[error("SVM: {0}")]
    Svm(#[from] SvmError),
    /// A hypersurface of the wrong dimension.
    #[error("hypersurface has dimension {0}, the robot features have 4")]
    Dimension(usize),
}

/// One row of the training table (paper Tables I–II).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationRow {
    /// 1-based iteration.
    pub iteration: usize,
    /// Infeasibility rate with the rows learned so far.
    pub infeasibility_rate: f64,
    /// Admissible states behind the rate.
    pub admissible: usize,
    /// States sampled.
    pub sampled: usize,
    /// Infeasible states found.
    pub infeasible: usize,
    /// Held-out accuracy of this iteration's SVM (`None` when the loop stopped here).
    pub accuracy: Option<f64>,
    /// Training samples used.
    pub train: usize,
    /// Accuracy samples used.
    pub accuracy_samples: usize,
    /// Support vectors of this iteration's SVM.
    pub support_vectors: usize,
}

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

/// Final evaluation of a set of hypersurfaces (SPEC §9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// In-band infeasibility rate (over admissible states).
    pub in_band_rate: Measured,
    /// Generalization band infeasibility rate.
    pub generalization_rate: Measured,
    /// Generalization band share with every `H >= 0` (among states with `b, psi1 >= 0`).
    pub generalization_h_nonnegative: Measured,
    /// Among states admissible and feasible without learned rows, the share with every `H >= 0`.
    pub coverage: Measured,
}

/// The outcome of feedback training.
#[derive(Clone, Debug)]
pub struct Trained {
    /// Iteration table.
    pub table: Vec<IterationRow>,
    /// Every SVM fitted, in order.
    pub models: Vec<SvmModel>,
    /// Indices into `models` of the hypersurfaces whose rows the final QP uses.
    pub active: Vec<usize>,
    /// The 1-based iteration that fitted each model.
    pub model_iterations: Vec<usize>,
    /// Samples of each iteration with labels (for the Fig. 5 scatter).
    pub samples: Vec<Vec<([f64; 4], i8)>>,
    /// Final evaluation.
    pub evaluation: Evaluation,
}

/// Converts an SVM's quadratic form on 4 features into the controller's.
pub fn quadratic4(model: &SvmModel) -> Result<Quadratic4, LearnError> {
    let q = model.quadratic();
    if q.q_vec.len() != 4 {
        return Err(LearnError::Dimension(q.q_vec.len()));
    }
    let mut out = Quadratic4 {
        q_mat: [[0.0; 4]; 4],
        q_vec: [0.0; 4],
        c: q.c,
    };
    for i in 0..4 {
        out.q_vec[i] = q.q_vec[i];
        for j in 0..4 {
            out.q_mat[i][j] = q.q_mat[i][j];
        }
    }
    Ok(out)
}

/// One-sided Wilson upper bound of a binomial share `count / of` at `confidence`.
pub fn wilson_upper(count: usize, of: usize, confidence: f64) -> f64 {
    if of == 0 {
        return 1.0;
    }
    let n = of as f64;
    let p = count as f64 / n;
    if confidence <= 0.0 {
        return p;
    }
    let z = standard_normal_quantile(confidence);
    let z2 = z * z;
    (p + z2 / (2.0 * n) + z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt()) / (1.0 + z2 / n)
}

/// The standard normal quantile (Acklam's rational approximation, |error| < 1.2e-9).
fn standard_normal_quantile(p: f64) -> f64 {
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

/// A seed for stream `stream` of iteration `k` (independent draws per purpose).
pub(crate) fn seed_for(seed: u64, k: usize, stream: u64) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((k as u64) << 8)
        .wrapping_add(stream)
}

/// Class-balanced split: up to `train/2` and `accuracy/2` of each class, in sample order.
/// A labelled sample: relative state `z` and label `1`, `-1` or `0`.
pub type Sample = ([f64; 4], i8);

fn balanced_split(samples: &[Sample], train: usize, accuracy: usize) -> (Vec<Sample>, Vec<Sample>) {
    let pos: Vec<_> = samples.iter().filter(|s| s.1 == 1).collect();
    let neg: Vec<_> = samples.iter().filter(|s| s.1 == -1).collect();
    let want = (train + accuracy) / 2;
    let per_class = want.min(pos.len()).min(neg.len());
    // Keep the train:accuracy proportion when a class is short.
    let train_per =
        ((per_class as f64) * train as f64 / (train + accuracy) as f64).round() as usize;
    let train_per = train_per.clamp(1.min(per_class), per_class);
    let mut tr = Vec::new();
    let mut te = Vec::new();
    for class in [&pos, &neg] {
        tr.extend(class[..train_per].iter().map(|s| **s));
        te.extend(class[train_per..per_class].iter().map(|s| **s));
    }
    (tr, te)
}

/// Up to `n` band states with `0 <= H(z) < width` for every surface of `setting`
/// (rejection sampling, at most `50 n` draws).
fn boundary_samples(setting: &LabelSetting, n: usize, width: f64, seed: u64) -> Vec<[f64; 4]> {
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    for _ in 0..n.saturating_mul(50) {
        if out.len() == n {
            break;
        }
        let z = setting.sample(&mut rng, setting.band);
        let f = setting.sample_features(&z);
        let near = setting.surfaces.iter().all(|h| {
            let v = h.value_gradient(&f).0;
            (0.0..width).contains(&v)
        });
        if near {
            out.push(z);
        }
    }
    out
}

/// Labels `states` with `setting` and counts.
fn label_counts(
    setting: &LabelSetting,
    states: &[[f64; 4]],
) -> Result<(Vec<Label>, usize, usize), LearnError> {
    let labels = setting.label_all(states)?;
    let admissible = labels
        .iter()
        .filter(|l| **l != Label::NotAdmissible)
        .count();
    let infeasible = labels.iter().filter(|l| **l == Label::Infeasible).count();
    Ok((labels, admissible, infeasible))
}

/// Progress callback: `(phase, done, total)`.
pub type Progress<'a> = &'a (dyn Fn(&str, usize, usize) + Sync);

/// Runs feedback training on `base` (its surfaces are ignored) from `seed`.
pub fn train(
    base: &LabelSetting,
    generalization_band: [f64; 2],
    settings: &LearnSettings,
    seed: u64,
    progress: Progress<'_>,
) -> Result<Trained, LearnError> {
    settings.validate()?;
    let mut setting = base.clone();
    setting.surfaces.clear();
    let mut table = Vec::new();
    let mut models: Vec<SvmModel> = Vec::new();
    let mut active: Vec<usize> = Vec::new();
    let mut model_iterations = Vec::new();
    // (measured rate, surfaces measured) of the best iteration so far.
    let mut best: Option<(f64, Vec<usize>)> = None;
    let mut all_samples = Vec::new();
    for k in 0..settings.max_iterations {
        let counts = settings.counts(k);
        progress(
            &format!("iteration {} labelling", k + 1),
            k,
            settings.max_iterations,
        );
        let states = setting.sample_many(counts.rate_samples, setting.band, seed_for(seed, k, 1));
        let (labels, admissible, infeasible) = label_counts(&setting, &states)?;
        let rate = Measured::new(infeasible, admissible).value;
        let labelled: Vec<([f64; 4], i8)> = states
            .iter()
            .zip(&labels)
            .map(|(z, l)| (*z, l.as_i8()))
            .collect();
        let mut row = IterationRow {
            iteration: k + 1,
            infeasibility_rate: rate,
            admissible,
            sampled: states.len(),
            infeasible,
            accuracy: None,
            train: 0,
            accuracy_samples: 0,
            support_vectors: 0,
        };
        all_samples.push(labelled.clone());
        if k > 0 && best.as_ref().is_none_or(|(r, _)| rate <= *r) {
            best = Some((rate, active.clone()));
        }
        // The last iteration only measures: a surface fitted there would go untested.
        let converged = wilson_upper(infeasible, admissible, settings.confidence) < settings.eps;
        if converged || infeasible < 2 || k + 1 == settings.max_iterations {
            table.push(row);
            break;
        }
        let needed = (counts.train + counts.accuracy) / 2;
        let mut pool = labelled.clone();
        let mut batch = 0;
        while pool.iter().filter(|s| s.1 == -1).count() < needed && batch < settings.top_up_batches
        {
            batch += 1;
            let extra = setting.sample_many(
                counts.rate_samples,
                setting.band,
                seed_for(seed, k, 16 + batch as u64),
            );
            let (extra_labels, _, _) = label_counts(&setting, &extra)?;
            pool.extend(
                extra
                    .iter()
                    .zip(&extra_labels)
                    .map(|(z, l)| (*z, l.as_i8())),
            );
        }
        if !setting.surfaces.is_empty() && settings.boundary_share > 0.0 {
            let wanted = (counts.rate_samples as f64 * settings.boundary_share).round() as usize;
            let near = boundary_samples(
                &setting,
                wanted,
                settings.boundary_width,
                seed_for(seed, k, 64),
            );
            let mut at_boundary = setting.clone();
            at_boundary.horizon = settings.boundary_horizon.max(1);
            let (near_labels, _, _) = label_counts(&at_boundary, &near)?;
            // Boundary states go first so the balanced split sees them.
            let mut front: Vec<([f64; 4], i8)> = near
                .iter()
                .zip(&near_labels)
                .map(|(z, l)| (*z, l.as_i8()))
                .collect();
            front.append(&mut pool);
            pool = front;
        }
        if settings.keep_negatives {
            for earlier in &all_samples[..all_samples.len() - 1] {
                pool.extend(
                    earlier
                        .iter()
                        .filter(|s: &&([f64; 4], i8)| s.1 == -1)
                        .copied(),
                );
            }
        }
        let (tr, te) = balanced_split(&pool, counts.train, counts.accuracy);
        let x: Vec<f64> = tr
            .iter()
            .flat_map(|(z, _)| setting.sample_features(z))
            .collect();
        let y: Vec<f64> = tr.iter().map(|(_, l)| f64::from(*l)).collect();
        let model = fit(&x, 4, &y, &settings.svm)?;
        let correct = te
            .iter()
            .filter(|(z, l)| (model.decision(&setting.sample_features(z)) >= 0.0) == (*l == 1))
            .count();
        row.accuracy = Some(Measured::new(correct, te.len()).value);
        row.train = tr.len();
        row.accuracy_samples = te.len();
        row.support_vectors = model.support_vectors.len();
        table.push(row);
        models.push(model);
        model_iterations.push(k + 1);
        match settings.combine {
            Combine::Join => active.push(models.len() - 1),
            Combine::Replace => active = vec![models.len() - 1],
        }
        setting.surfaces = active
            .iter()
            .map(|&i| quadratic4(&models[i]))
            .collect::<Result<_, _>>()?;
    }
    // At a long horizon a replacement can be worse than its predecessor (the
    // closed loop changes with the rows); the final model is the best measured one.
    if let Some((_, chosen)) = best {
        active = chosen;
        setting.surfaces = active
            .iter()
            .map(|&i| quadratic4(&models[i]))
            .collect::<Result<_, _>>()?;
    }
    progress(
        "final evaluation",
        settings.max_iterations,
        settings.max_iterations,
    );
    let evaluation = evaluate(
        &setting,
        generalization_band,
        settings.test_samples,
        settings.generalization_samples,
        seed,
    )?;
    Ok(Trained {
        table,
        models,
        active,
        model_iterations,
        samples: all_samples,
        evaluation,
    })
}

/// Most batches of `test_samples` states drawn to reach the admissible target.
pub const MAX_TEST_BATCHES: usize = 20;

/// In-band rate, generalization and coverage of `setting.surfaces` (SPEC §9).
///
/// The in-band rate is a share of *admissible* states, and a conservative `H`
/// discards many (coverage 0.65 admits about 15k of 25k draws), so the test
/// set is drawn in batches of `test_samples` states until at least
/// `test_samples` are admissible, or [`MAX_TEST_BATCHES`] batches are drawn.
/// The first batch is the stream a single draw would use.
pub fn evaluate(
    setting: &LabelSetting,
    generalization_band: [f64; 2],
    test_samples: usize,
    generalization_samples: usize,
    seed: u64,
) -> Result<Evaluation, LearnError> {
    let mut test = Vec::new();
    let (mut admissible, mut infeasible) = (0, 0);
    for batch in 0..MAX_TEST_BATCHES {
        let states =
            setting.sample_many(test_samples, setting.band, seed_for(seed, 1000 + batch, 2));
        let (_, adm, inf) = label_counts(setting, &states)?;
        admissible += adm;
        infeasible += inf;
        test.extend(states);
        if admissible >= test_samples {
            break;
        }
    }
    let in_band_rate = Measured::new(infeasible, admissible);
    let gen_states = setting.sample_many(
        generalization_samples,
        generalization_band,
        seed_for(seed, 1000, 3),
    );
    let (gen_labels, gen_adm, gen_inf) = label_counts(setting, &gen_states)?;
    let generalization_rate = Measured::new(gen_inf, gen_adm);
    // H >= 0 share among states inside every C_i (b >= 0, psi1 >= 0).
    let mut plain = setting.clone();
    plain.surfaces.clear();
    let (gen_plain, _, _) = label_counts(&plain, &gen_states)?;
    let gen_in_c = gen_plain
        .iter()
        .filter(|l| **l != Label::NotAdmissible)
        .count();
    let gen_h_ok = gen_plain
        .iter()
        .zip(&gen_labels)
        .filter(|(p, l)| **p != Label::NotAdmissible && **l != Label::NotAdmissible)
        .count();
    // Coverage: among states admissible and feasible without learned rows, share with every H >= 0.
    let (test_plain, _, _) = label_counts(&plain, &test)?;
    let mut feasible_plain = 0;
    let mut covered = 0;
    for (z, l) in test.iter().zip(&test_plain) {
        if *l == Label::Feasible {
            feasible_plain += 1;
            if setting.inside_surfaces(&setting.world_state(z)) {
                covered += 1;
            }
        }
    }
    Ok(Evaluation {
        in_band_rate,
        generalization_rate,
        generalization_h_nonnegative: Measured::new(gen_h_ok, gen_in_c),
        coverage: Measured::new(covered, feasible_plain),
    })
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
    out
}

/// The evaluation as lines of text.
pub fn format_evaluation(e: &Evaluation) -> String {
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
    )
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
    }
}
