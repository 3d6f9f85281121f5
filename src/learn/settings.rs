//! The settings of feedback training ([`LearnSettings`]: the iteration
//! schedule, `eps`, the confidence, the SVM, how surfaces combine), its
//! errors and the row it records per iteration (paper Tables I–II), shared
//! by the loop ([`crate::learn::feedback`]), the labeller and the metrics.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::core::check::Fields;
use crate::core::controller::ControlError;
use crate::core::learned::SurfaceError;
use crate::core::viability::WitnessSearch;
use crate::learn::svm::{SvmError, SvmParams};

/// Largest sample, iteration or batch count of [`LearnSettings`] (and of
/// `evaluate`'s samples): a larger one would exhaust memory before any work.
pub const MAX_SAMPLES: usize = 10_000_000;

/// Which states the first fit takes as the feasible class (`docs/method.md`, section 9.1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Positives {
    /// The paper's: the QP's own closed loop stays feasible for the horizon.
    #[default]
    ClosedLoop,
    /// The viability oracle's: some held-vertex control sequence keeps every
    /// hard row satisfiable for the horizon (a superset of the paper's).
    /// Only the first fit's labels change; later iterations label with the
    /// learned rows in the QP, as always.
    Viable,
}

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

fn is_false(v: &bool) -> bool {
    !*v
}
fn is_true(v: &bool) -> bool {
    *v
}
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}
fn yes() -> bool {
    true
}
fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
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
    /// In-band test states of the final model (default: 25,000; with
    /// [`Self::test_until_admissible`], admissible states, drawn in batches
    /// of this size until reached).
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
    /// SVM only; the rate is measured on the first batch. Without
    /// [`Self::shuffle`], once the first batch fills the feasible class, a
    /// batch only collects the states whose first QP is infeasible (exact
    /// `-1` labels at any horizon) and runs no trajectory for the others,
    /// whose positives the split would never use.
    /// A top-up also stops at a batch not worth drawing ([`crate::learn::feedback::TOP_UP_MIN_YIELD`]).
    pub top_up_batches: usize,
    /// States drawn near the current boundary, `0 <= H(z) < boundary_width`,
    /// as a share of each iteration's rate samples (default: 0, off). They feed
    /// the SVM only: closed-loop trajectories ride `H = 0`, where a uniform band
    /// sample rarely lands. Measured on robot-regular (share 0.5): the loop no
    /// longer converges (rate 0.005–0.014 after 6 iterations), so it is off.
    pub boundary_share: f64,
    /// Width of the boundary layer in units of `H`, whose SVM margin is 1 (default: 1).
    pub boundary_width: f64,
    /// Label horizon of the boundary states (default: 1).
    pub boundary_horizon: usize,
    /// Shuffle both classes (seeded) before the class-balanced split, and keep
    /// the infeasible states of every earlier pool, top-ups included (default:
    /// false: sample order, this iteration's states first, earlier first
    /// batches' infeasible states after them).
    #[serde(skip_serializing_if = "is_false")]
    pub shuffle: bool,
    /// With [`Self::shuffle`]: share of the infeasible slots of the SVM and
    /// held-out sets reserved for this iteration's infeasible states, the rest
    /// drawn from the earlier ones (default: 0, all shuffled together).
    #[serde(skip_serializing_if = "is_zero")]
    pub fresh_negative_share: f64,
    /// Share of the infeasible class of the SVM and held-out sets filled,
    /// after this iteration's infeasible states, with sampled states outside
    /// the current set (some `H_k < 0`), up to this share of the class
    /// (default: 0, none). With [`Combine::Replace`] it keeps a replacement
    /// from admitting again what the surface it replaces kept out, so one
    /// row, refitted each iteration, carves the new pockets without a second
    /// row to conflict with: with the quartic features on the irregular pair,
    /// share 0.5 (`docs/method.md`, section 9.1).
    #[serde(skip_serializing_if = "is_zero")]
    pub outside_negative_share: f64,
    /// Share of the SVM set's feasible class added to it from the
    /// generalization band: that many states are drawn there and those the
    /// plain QP keeps feasible for the horizon join the feasible class of the
    /// fit (default: 0, none). The paper expects the band it never samples
    /// on the positive side; a quartic surface can bend negative there
    /// without them (with the quartic features on the irregular pair, share
    /// 0.25; `docs/method.md`, section 9.1). The generalization row then
    /// tests held-out states of a band the fit saw.
    #[serde(skip_serializing_if = "is_zero")]
    pub generalization_positive_share: f64,
    /// Draw the in-band test until it holds `test_samples` admissible states
    /// (default: true; false draws `test_samples` states once).
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub test_until_admissible: bool,
    /// Per-feature divisors `s`: the kernel sees `z_i / s_i`, and the saved
    /// `Q`, `q`, `c` are converted back exactly to the raw features (default:
    /// none, the raw features).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feature_scale: Option<Vec<f64>>,
    /// Which states the first fit takes as feasible (default: the paper's
    /// closed-loop labels).
    #[serde(skip_serializing_if = "is_default")]
    pub positives: Positives,
    /// The viability oracle's search, for the kernel coverage of the
    /// evaluation and for [`Positives::Viable`] (default: vertices held 10
    /// steps, at most 256 segments per state).
    #[serde(skip_serializing_if = "is_default")]
    pub viability: WitnessSearch,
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
            shuffle: false,
            fresh_negative_share: 0.0,
            outside_negative_share: 0.0,
            generalization_positive_share: 0.0,
            test_until_admissible: true,
            feature_scale: None,
            positives: Positives::ClosedLoop,
            viability: WitnessSearch::default(),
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
    /// 0.0008. Stopping at `eps = 0.001` would end at the 0.0005 surface,
    /// above the paper's in-band test rate of 0.0004, so this table stops at
    /// `eps = 0.0004` (set `eps = 0.001` in `[training.learning]` for the
    /// method document's default stop).
    ///
    /// At horizon 60 the surfaces are **joined** ([`Combine::Join`]): a
    /// replacement reshapes the closed loop the labels follow, and seed 2's
    /// replacement after its 0.0008 surface was worse (0.0051). Joined, the
    /// loop fell monotonically on every seed and tested at 36/128,834,
    /// 40/128,281, 24/127,084 (seeds 1–3; 0.00019–0.00031; coverage 0.49
    /// against 0.51–0.52 replaced).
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
        let ck = Fields::new(|field: &str, value, expected: &str| LearnError::Settings {
            field: field.to_owned(),
            value,
            expected: expected.to_owned(),
        });
        ck.finite("eps", self.eps)?;
        ck.require(
            self.eps > 0.0 && self.eps < 1.0,
            "eps",
            self.eps,
            "a number in (0, 1)",
        )?;
        ck.finite("confidence", self.confidence)?;
        ck.require(
            (0.0..1.0).contains(&self.confidence),
            "confidence",
            self.confidence,
            "a number in [0, 1)",
        )?;
        ck.at_least("max_iterations", self.max_iterations, 1)?;
        ck.require(
            !self.schedule.is_empty(),
            "schedule",
            "[]",
            "at least one iteration",
        )?;
        for (i, c) in self.schedule.iter().enumerate() {
            ck.require(
                c.rate_samples >= 1 && c.train >= 2 && c.accuracy >= 2,
                &format!("schedule[{i}]"),
                format!("{c:?}"),
                "rate_samples >= 1, train >= 2 and accuracy >= 2",
            )?;
            for (name, n) in [
                ("rate_samples", c.rate_samples),
                ("train", c.train),
                ("accuracy", c.accuracy),
            ] {
                ck.at_most(&format!("schedule[{i}].{name}"), n, MAX_SAMPLES)?;
            }
        }
        for (name, n) in [
            ("test_samples", self.test_samples),
            ("generalization_samples", self.generalization_samples),
            ("max_iterations", self.max_iterations),
            ("top_up_batches", self.top_up_batches),
        ] {
            ck.at_most(name, n, MAX_SAMPLES)?;
        }
        ck.at_least("test_samples", self.test_samples, 1)?;
        ck.at_least("generalization_samples", self.generalization_samples, 1)?;
        ck.share("boundary_share", self.boundary_share)?;
        ck.positive("boundary_width", self.boundary_width)?;
        ck.share("fresh_negative_share", self.fresh_negative_share)?;
        ck.share("outside_negative_share", self.outside_negative_share)?;
        ck.share(
            "generalization_positive_share",
            self.generalization_positive_share,
        )?;
        if let Some(scale) = &self.feature_scale {
            for (i, &v) in scale.iter().enumerate() {
                ck.positive(&format!("feature_scale[{i}]"), v)?;
            }
        }
        self.viability.check(&ck, "viability.")?;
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
    /// A fitted surface is unusable.
    #[error("hypersurface: {0}")]
    Surface(#[from] SurfaceError),
    /// A [`crate::learn::labeller::Labeller`] failed, or returned other than one label per state.
    #[error("labelling elsewhere: {0}")]
    Labeller(String),
    /// The loop was entered only to label states
    /// ([`crate::learn::labeller::label_for_training`]) and stopped there.
    #[error("the training run was started only to label states, and stopped at its entry")]
    Probed,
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

/// A seed for stream `stream` of iteration `k` (independent draws per purpose).
pub fn seed_for(seed: u64, k: usize, stream: u64) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((k as u64) << 8)
        .wrapping_add(stream)
}
