//! What feedback training needs from a problem (paper §IV-B): a sampling
//! region around one unsafe-set type, the situation each sample stands for,
//! and the features of the learned constraint; and the generic labeller over
//! it (`docs/method.md`, section 8).
//!
//! Labels are pure functions of the sample, so labelling in parallel (rayon)
//! gives the same labels for any thread count; samples are drawn from one
//! seeded stream before labelling.

use std::borrow::Cow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::core::controller::ControlError;
use crate::core::learned::{FeatureMap, Hypersurface, MAX_FEATURES};
use crate::core::plant::{Label, Learned, Plant, label_run, plant_qp};
use crate::core::viability::{WitnessSearch, witness};

/// Where samples are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Region {
    /// The sampling band around the type (training, rates, in-band test).
    Band,
    /// The generalization band (farther out).
    Generalization,
}

/// One sample's situation: the start state, the start time and the type
/// placed for it (every obstacle active while labelling).
pub struct Situation<'a, const N: usize, O: Clone> {
    /// Start state.
    pub x: [f64; N],
    /// Start time.
    pub t: f64,
    /// The obstacles of the type.
    pub obstacles: Cow<'a, [O]>,
}

/// The obstacle type of `P`.
pub type ObstacleOf<P, const N: usize, const M: usize> = <P as Plant<N, M>>::Obstacle;
/// The feature map of `P`.
pub type FeaturesOf<P, const N: usize, const M: usize> = <P as Plant<N, M>>::Features;

/// A learning problem: sampling, situations and features for one unsafe-set type.
pub trait LearningProblem<const N: usize, const M: usize>: Sync {
    /// The plant whose QP is labelled (labelling settings: no closed-loop-only options).
    type Plant: Plant<N, M>;
    /// A sampled state in the type's frame (its coordinates, e.g. `(dx, dy, θ, v)`).
    type Sample: Copy + Send + Sync + std::fmt::Debug + PartialEq;

    /// The plant.
    fn plant(&self) -> &Self::Plant;
    /// The features of the learned constraint.
    fn features(&self) -> &FeaturesOf<Self::Plant, N, M>;
    /// The objective's goal while labelling.
    fn goal(&self) -> &<Self::Plant as Plant<N, M>>::Goal;
    /// Label horizon `N` (QPs in a row).
    fn horizon(&self) -> usize;
    /// Names of the sample coordinates (CSV columns of `label`).
    fn sample_names(&self) -> Vec<String>;
    /// The sample with these coordinates (`None`: wrong length).
    fn sample_from(&self, values: &[f64]) -> Option<Self::Sample>;
    /// The sample's coordinates.
    fn sample_values(&self, s: &Self::Sample) -> Vec<f64>;
    /// Draws one sample of `region`.
    fn draw<R: Rng>(&self, rng: &mut R, region: Region) -> Self::Sample;
    /// The situation a sample stands for.
    fn situation(&self, s: &Self::Sample) -> Situation<'_, N, ObstacleOf<Self::Plant, N, M>>;
    /// The system's own admissibility conditions on a sample, beyond the
    /// barriers' sets `C_i` and `H >= 0` (a speed range, say): a sample that
    /// fails them is labelled 0 (not admissible) without a QP. `true` by default.
    fn admissible(&self, _s: &Self::Sample) -> bool {
        true
    }
    /// A text naming everything besides the sample and the horizon that a
    /// label without learned rows depends on (plant settings, obstacles,
    /// goal, the map from sample to situation), so that [`label_all`] can
    /// reuse labels computed for an equal key. `None` (the default) never
    /// reuses.
    fn label_key(&self) -> Option<String> {
        None
    }
}

/// `n` samples of `region` from `seed`.
pub fn sample_many<L, const N: usize, const M: usize>(
    problem: &L,
    n: usize,
    region: Region,
    seed: u64,
) -> Vec<L::Sample>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| problem.draw(&mut rng, region)).collect()
}

/// The learned constraint of `surfaces` with the problem's features.
pub fn learned_of<L, const N: usize, const M: usize>(
    problem: &L,
    surfaces: &[Hypersurface],
) -> Learned<FeaturesOf<L::Plant, N, M>>
where
    L: LearningProblem<N, M> + ?Sized,
{
    Learned {
        features: problem.features().clone(),
        surfaces: surfaces.to_vec(),
    }
}

/// Labels one sample at the problem's horizon with the rows of `learned` in
/// the QP (and `H >= 0` in admissibility).
pub fn label_one<L, const N: usize, const M: usize>(
    problem: &L,
    qp: &mut crate::core::controller::CbfQp<M>,
    sample: &L::Sample,
    learned: &Learned<FeaturesOf<L::Plant, N, M>>,
    horizon: usize,
) -> Result<Label, ControlError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    if !problem.admissible(sample) {
        return Ok(Label::NotAdmissible);
    }
    let s = problem.situation(sample);
    let with: [Option<&Learned<_>>; 1] = [(!learned.surfaces.is_empty()).then_some(learned)];
    let per_obstacle: Vec<Option<&Learned<_>>>;
    let learned_rows: &[Option<&Learned<_>>] = if s.obstacles.len() == 1 {
        &with
    } else {
        per_obstacle = vec![with[0]; s.obstacles.len()];
        &per_obstacle
    };
    label_run(
        problem.plant(),
        qp,
        &s.x,
        s.t,
        problem.goal(),
        &s.obstacles,
        learned_rows,
        horizon,
    )
}

static CANCEL: AtomicBool = AtomicBool::new(false);

/// Asks every labelling under way in this process to stop: it returns
/// [`ControlError::Cancelled`] at its next sample (for Ctrl-C in bindings).
pub fn request_cancel() {
    CANCEL.store(true, Ordering::Relaxed);
}

/// Clears a cancel request (before starting new work).
pub fn reset_cancel() {
    CANCEL.store(false, Ordering::Relaxed);
}

/// Whether [`request_cancel`] was called since the last [`reset_cancel`]
/// (for a [`crate::learn::labeller::Labeller`] that waits on other machines).
pub fn cancel_requested() -> bool {
    CANCEL.load(Ordering::Relaxed)
}

/// Labels without learned rows already computed in this process, keyed by
/// [`LearningProblem::label_key`], horizon and a 128-bit digest of the
/// samples' coordinates (`docs/method.md`, section 8: studies of one
/// scenario and seed that differ in their features share these labels, and
/// they are computed once). Labels are pure functions of their key, so a
/// hit returns exactly what labelling would; the cache holds at most
/// [`LABEL_CACHE_ENTRIES`] sets (one byte per label), the oldest dropped first.
struct CachedLabels {
    key: String,
    horizon: usize,
    digest: (u64, u64, usize),
    labels: Vec<Label>,
}

/// Most label sets [`label_all`] keeps (first in, first out).
pub const LABEL_CACHE_ENTRIES: usize = 32;

static LABEL_CACHE: Mutex<Vec<CachedLabels>> = Mutex::new(Vec::new());

/// Empties the label cache of [`label_all`] (its memory: a few bytes per label).
pub fn clear_label_cache() {
    if let Ok(mut c) = LABEL_CACHE.lock() {
        c.clear();
    }
}

/// Two independent 64-bit digests of the samples' coordinates (bit patterns), and their count.
fn samples_digest<L, const N: usize, const M: usize>(
    problem: &L,
    samples: &[L::Sample],
) -> (u64, u64, usize)
where
    L: LearningProblem<N, M> + ?Sized,
{
    use std::hash::{Hash, Hasher};
    let mut a = std::collections::hash_map::DefaultHasher::new();
    let mut b = std::collections::hash_map::DefaultHasher::new();
    0x5851_F42D_4C95_7F2Du64.hash(&mut b);
    for s in samples {
        for v in problem.sample_values(s) {
            let bits = v.to_bits();
            bits.hash(&mut a);
            bits.rotate_left(17).hash(&mut b);
        }
    }
    (a.finish(), b.finish(), samples.len())
}

/// Longest label horizon (QPs in a row) accepted anywhere: by the scenario
/// files, `label --horizon` and the Python `horizon=`.
pub const MAX_HORIZON: usize = 1_000_000;

/// `Ok` for a horizon in `1..=MAX_HORIZON`, else the message.
pub fn check_horizon(horizon: usize) -> Result<(), String> {
    if (1..=MAX_HORIZON).contains(&horizon) {
        Ok(())
    } else {
        Err(format!(
            "horizon {horizon}: expected 1 to {MAX_HORIZON} steps"
        ))
    }
}

/// Labels many samples in parallel with the rows of `surfaces`; the result
/// does not depend on the thread count. `horizon` overrides the problem's.
/// Stops with [`ControlError::Cancelled`] after [`request_cancel`].
///
/// Without learned rows, a problem with a [`LearningProblem::label_key`]
/// reuses the labels of an earlier call with the same key, horizon and
/// samples (the label cache; [`label_all_uncached`] bypasses it).
pub fn label_all<L, const N: usize, const M: usize>(
    problem: &L,
    samples: &[L::Sample],
    surfaces: &[Hypersurface],
    horizon: Option<usize>,
) -> Result<Vec<Label>, ControlError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let key = problem.label_key().filter(|_| surfaces.is_empty());
    let Some(key) = key else {
        return label_all_uncached(problem, samples, surfaces, horizon);
    };
    let horizon = horizon.unwrap_or_else(|| problem.horizon());
    let digest = samples_digest(problem, samples);
    let same = |c: &CachedLabels| c.digest == digest && c.horizon == horizon && c.key == key;
    if let Ok(cache) = LABEL_CACHE.lock()
        && let Some(hit) = cache.iter().find(|c| same(c))
    {
        return Ok(hit.labels.clone());
    }
    let labels = label_all_uncached(problem, samples, surfaces, Some(horizon))?;
    if let Ok(mut cache) = LABEL_CACHE.lock()
        && !cache.iter().any(same)
    {
        if cache.len() >= LABEL_CACHE_ENTRIES {
            cache.remove(0);
        }
        cache.push(CachedLabels {
            key,
            horizon,
            digest,
            labels: labels.clone(),
        });
    }
    Ok(labels)
}

/// [`label_all`] without the label cache (benchmarks).
pub fn label_all_uncached<L, const N: usize, const M: usize>(
    problem: &L,
    samples: &[L::Sample],
    surfaces: &[Hypersurface],
    horizon: Option<usize>,
) -> Result<Vec<Label>, ControlError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let learned = learned_of(problem, surfaces);
    let horizon = horizon.unwrap_or_else(|| problem.horizon());
    check_horizon(horizon).map_err(ControlError::Settings)?;
    // Chunks of at least 256 samples amortise the per-task QP set-up.
    samples
        .par_iter()
        .with_min_len(256)
        .map_init(
            || plant_qp(problem.plant(), 8 + surfaces.len(), 2),
            |qp, s| {
                if CANCEL.load(Ordering::Relaxed) {
                    return Err(ControlError::Cancelled);
                }
                label_one(problem, qp, s, &learned, horizon)
            },
        )
        .collect()
}

/// The viability oracle's labels (`docs/method.md`, section 9.1) of
/// `samples` at `horizon` (default: the problem's): `+1` where the plain QP's
/// own closed loop stays feasible for the horizon or, failing that, some
/// held-vertex control sequence keeps every hard row satisfiable
/// ([`witness`]), with every obstacle of the sample's situation active; `-1`
/// where neither; `0` not admissible. In parallel; the labels do not depend
/// on the thread count.
pub fn viability_all<L, const N: usize, const M: usize>(
    problem: &L,
    samples: &[L::Sample],
    horizon: Option<usize>,
    search: &WitnessSearch,
) -> Result<Vec<Label>, ControlError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let plain = label_all_uncached(problem, samples, &[], horizon)?;
    with_witnesses(problem, samples, plain, horizon, search)
}

/// `plain`, the labels of `samples` without learned rows at `horizon`, with
/// every infeasible one the witness search overturns made feasible: the
/// viability oracle's labels ([`viability_all`]) for callers that hold the
/// plain labels already.
pub fn with_witnesses<L, const N: usize, const M: usize>(
    problem: &L,
    samples: &[L::Sample],
    mut plain: Vec<Label>,
    horizon: Option<usize>,
    search: &WitnessSearch,
) -> Result<Vec<Label>, ControlError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    if plain.len() != samples.len() {
        return Err(ControlError::Settings(format!(
            "{} labels for {} samples",
            plain.len(),
            samples.len()
        )));
    }
    let horizon = horizon.unwrap_or_else(|| problem.horizon());
    check_horizon(horizon).map_err(ControlError::Settings)?;
    search.validate().map_err(ControlError::Settings)?;
    let at: Vec<usize> = (0..plain.len())
        .filter(|&i| plain[i] == Label::Infeasible)
        .collect();
    let found: Vec<Label> = at
        .par_iter()
        .with_min_len(64)
        .map_init(
            || plant_qp(problem.plant(), 8, 2),
            |qp, &i| {
                if CANCEL.load(Ordering::Relaxed) {
                    return Err(ControlError::Cancelled);
                }
                let s = problem.situation(&samples[i]);
                witness(
                    problem.plant(),
                    qp,
                    &s.x,
                    s.t,
                    &s.obstacles,
                    horizon,
                    search,
                )
            },
        )
        .collect::<Result<_, _>>()?;
    for (&i, l) in at.iter().zip(found) {
        if l == Label::Feasible {
            plain[i] = Label::Feasible;
        }
    }
    Ok(plain)
}

/// Features `z` of a sample at its start (what the SVM sees), into `z[..D]`.
pub fn sample_features<L, const N: usize, const M: usize>(
    problem: &L,
    sample: &L::Sample,
    z: &mut [f64],
) where
    L: LearningProblem<N, M> + ?Sized,
{
    let s = problem.situation(sample);
    if let Some(o) = s.obstacles.first() {
        problem.features().features(&s.x, s.t, o, z);
    }
}

/// `H(z) >= 0` at the sample's start for every surface (true without surfaces).
pub fn inside_surfaces<L, const N: usize, const M: usize>(
    problem: &L,
    sample: &L::Sample,
    surfaces: &[Hypersurface],
) -> bool
where
    L: LearningProblem<N, M> + ?Sized,
{
    if surfaces.is_empty() {
        return true;
    }
    let d = problem.features().dim();
    let mut z = [0.0; MAX_FEATURES];
    sample_features(problem, sample, &mut z[..d]);
    surfaces.iter().all(|h| h.value(&z[..d]) >= 0.0)
}

/// A learning problem that samples states uniformly in a box about a fixed
/// scene (the type's obstacles, all active while labelling): the sample is
/// the state itself. For systems whose sampling region is a box of states,
/// such as the ACC example.
#[derive(Clone)]
pub struct BoxLearning<P, const N: usize, const M: usize>
where
    P: Plant<N, M>,
{
    /// The plant (labelling settings).
    pub plant: P,
    /// Features of the learned constraint.
    pub features: FeaturesOf<P, N, M>,
    /// The type's obstacles.
    pub obstacles: Vec<ObstacleOf<P, N, M>>,
    /// The objective's goal while labelling.
    pub goal: P::Goal,
    /// Sampling box `[low, high]` of each state coordinate.
    pub band: [[f64; 2]; N],
    /// Generalization box.
    pub generalization: [[f64; 2]; N],
    /// Label horizon.
    pub horizon: usize,
    /// The system's own admissibility conditions
    /// ([`LearningProblem::admissible`]; `None`: none).
    pub admissible: Option<SampleCondition<N>>,
}

/// A condition on a sampled state (`true`: it holds), shared between threads.
pub type SampleCondition<const N: usize> = Arc<dyn Fn(&[f64; N]) -> bool + Send + Sync>;

impl<P, const N: usize, const M: usize> LearningProblem<N, M> for BoxLearning<P, N, M>
where
    P: Plant<N, M>,
    P::Goal: Clone,
{
    type Plant = P;
    type Sample = [f64; N];

    fn plant(&self) -> &P {
        &self.plant
    }
    fn features(&self) -> &FeaturesOf<P, N, M> {
        &self.features
    }
    fn goal(&self) -> &P::Goal {
        &self.goal
    }
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn sample_names(&self) -> Vec<String> {
        use crate::core::system::ControlAffine;
        self.plant
            .system()
            .state_names()
            .iter()
            .map(|s| (*s).to_owned())
            .collect()
    }
    fn sample_from(&self, values: &[f64]) -> Option<[f64; N]> {
        values.try_into().ok()
    }
    fn sample_values(&self, s: &[f64; N]) -> Vec<f64> {
        s.to_vec()
    }
    fn draw<R: Rng>(&self, rng: &mut R, region: Region) -> [f64; N] {
        let boxes = match region {
            Region::Band => &self.band,
            Region::Generalization => &self.generalization,
        };
        std::array::from_fn(|i| {
            let [lo, hi] = boxes[i];
            if hi > lo {
                rand::RngExt::random_range(rng, lo..hi)
            } else {
                lo
            }
        })
    }
    fn situation(&self, s: &[f64; N]) -> Situation<'_, N, ObstacleOf<P, N, M>> {
        Situation {
            x: *s,
            t: 0.0,
            obstacles: Cow::Borrowed(&self.obstacles),
        }
    }
    fn admissible(&self, s: &[f64; N]) -> bool {
        self.admissible.as_ref().is_none_or(|holds| holds(s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::systems::unicycle::{RobotFeatures, RobotLearning, Scenario};

    /// The cache serves equal labels for an equal key whatever the features,
    /// and never mixes horizons or samples.
    #[test]
    fn label_cache_is_transparent() {
        let scenario = Scenario::load("robot-irregular").unwrap();
        let a = RobotLearning::from_scenario(&scenario, Some(30)).unwrap();
        let b = a.clone().with_features(RobotFeatures::Bearing);
        let states = sample_many(&a, 600, Region::Band, 77);
        let fresh = label_all_uncached(&a, &states, &[], None).unwrap();
        assert_eq!(label_all(&a, &states, &[], None).unwrap(), fresh);
        assert_eq!(label_all(&b, &states, &[], None).unwrap(), fresh);
        assert_eq!(a.label_key(), b.label_key());
        for h in [1, 5] {
            assert_eq!(
                label_all(&a, &states, &[], Some(h)).unwrap(),
                label_all_uncached(&a, &states, &[], Some(h)).unwrap()
            );
        }
        let other = sample_many(&a, 600, Region::Band, 78);
        assert_eq!(
            label_all(&a, &other, &[], None).unwrap(),
            label_all_uncached(&a, &other, &[], None).unwrap()
        );
        let slower = a
            .clone()
            .with_controller(crate::systems::unicycle::ControllerSettings {
                limits: crate::systems::unicycle::RobotLimits {
                    v_max: 1.0,
                    ..Default::default()
                },
                ..Default::default()
            });
        assert_ne!(a.label_key(), slower.label_key());
    }
}
