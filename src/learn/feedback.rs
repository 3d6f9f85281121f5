//! Feedback training of feasibility constraints (paper §IV-C, Fig. "work";
//! `docs/method.md`, section 8), for any [`LearningProblem`].
//!
//! Iteration `k`: sample states in the band, label them with every learned
//! row so far in the QP (and `H >= 0` in admissibility), measure the
//! infeasibility rate; stop when it is below `eps` with the requested
//! confidence; else fit the SVM on a class-balanced training set, measure its
//! accuracy on a class-balanced held-out set, and add its hypersurface. The
//! final model, the best measured set of surfaces, is then tested in band,
//! out of band (generalization) and for coverage ([`crate::learn::metrics`]).
//!
//! Choices the paper leaves open, each a setting of [`LearnSettings`] and
//! each decided by measurement (`docs/method.md`, section 8):
//! - **Replace or join** ([`Combine`]): at horizon 1 a new surface replaces
//!   the old one and is trained on this iteration's samples plus every
//!   earlier infeasible state (a row added to an infeasible QP keeps it
//!   infeasible); the literal join loop ended with coverage 0.22–0.49 and
//!   7/24 closed-loop successes on robot-regular. At horizon 60 the surfaces
//!   are joined: a replacement reshapes the closed loop the labels follow and
//!   was worse than its predecessor on one training seed of three.
//! - **Top-up sampling**: a class short of the training counts is filled from
//!   extra batches that feed the SVM only; the table's rate is the first batch's
//!   (with the extra rate batches of the stop rule below).
//!   No label is computed that the split cannot use: in sample order, once
//!   the first batch fills the feasible class, a batch keeps only the states
//!   whose first QP is infeasible (exact `-1` labels) and runs no trajectory
//!   for the others, where the first batch shows that nearly all infeasible
//!   states fail there ([`FIRST_QP_SHARE`]; with learned rows on the robot
//!   98–100 %); a batch whose classes are both short is labelled chunk by
//!   chunk until both are full (shuffled: whole); and the top-up ends once a
//!   batch yields nothing ([`TOP_UP_MIN_YIELD`]).
//! - **How the SVM sets are drawn** ([`LearnSettings::shuffle`]): in sample
//!   order, this iteration's states first (the robot), or both classes
//!   shuffled with a share of the infeasible slots reserved for this
//!   iteration's infeasible states ([`LearnSettings::fresh_negative_share`];
//!   overtaking, where in sample order the old negatives were never drawn).
//! - **Refitting against the outside** ([`LearnSettings::outside_negative_share`],
//!   off by default): a replacing surface also sees, as infeasible, sampled
//!   states outside the current set, so that it keeps out what it replaces
//!   kept out while it carves the new pockets, with one learned row in the QP
//!   (the quartic features, where joined rows conflict).
//! - **Stop with confidence**: the one-sided Wilson bound of the rate below
//!   `eps`; a batch with too few infeasible states to fit but no confident
//!   rate is measured on more batches before the loop stops; the last
//!   iteration only measures; the best measured surfaces win.

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::core::learned::{FeatureMap, Hypersurface, MAX_FEATURES};
use crate::core::plant::Label;
use crate::learn::labeller::{Entry, Labeller, Via, enter};
use crate::learn::metrics::{Evaluation, Measured, evaluate_via, wilson_upper};
use crate::learn::problem::{
    LearningProblem, Region, inside_surfaces, sample_features, sample_many, with_witnesses,
};
pub use crate::learn::settings::{
    Combine, IterationCounts, IterationRow, LearnError, LearnSettings, Positives, seed_for,
};
use crate::learn::svm::{SvmModel, fit};

/// The outcome of feedback training.
#[derive(Clone, Debug)]
pub struct Trained<S> {
    /// Iteration table.
    pub table: Vec<IterationRow>,
    /// Every SVM fitted, in order.
    pub models: Vec<SvmModel>,
    /// The hypersurface of each model, in raw features.
    pub surfaces: Vec<Hypersurface>,
    /// Indices into `models` of the hypersurfaces whose rows the final QP uses.
    pub active: Vec<usize>,
    /// The 1-based iteration that fitted each model.
    pub model_iterations: Vec<usize>,
    /// The first batch of each iteration with its labels (for the Fig. 5
    /// scatter; empty with [`LearnSettings::shuffle`], which does not keep them).
    pub samples: Vec<Vec<(S, i8)>>,
    /// Final evaluation.
    pub evaluation: Evaluation,
}

impl<S> Trained<S> {
    /// The hypersurfaces whose rows the final QP uses.
    pub fn final_surfaces(&self) -> Vec<Hypersurface> {
        self.active
            .iter()
            .map(|&i| self.surfaces[i].clone())
            .collect()
    }
}

/// The yield rule of the top-up: another batch is drawn only while the last
/// batch (for the first top-up, the iteration's first batch) yielded at
/// least this many infeasible states. A batch is drawn from the same band
/// as the last one, so it expects the same yield; once the feasible class is
/// full, it costs about one QP per state, so any yield is worth it, and a
/// batch that yielded none ends the top-up (`docs/method.md`, section 8).
pub const TOP_UP_MIN_YIELD: usize = 1;

/// The share of a first batch's infeasible states that must fail at their
/// first QP for the top-up to collect infeasible states by their first QP
/// alone (with learned rows at horizon 60 on the robot: 98–100 %; where
/// infeasibility builds up over many steps, as in `acc`, far fewer, and the
/// top-up labels every state at the full horizon).
pub const FIRST_QP_SHARE: f64 = 0.95;

/// Among the infeasible states of `pool`, the share whose first QP is
/// infeasible (1 when there are none).
fn first_qp_share<L, const N: usize, const M: usize>(
    problem: &L,
    pool: &[(L::Sample, i8)],
    current: &[Hypersurface],
    via: Via<'_>,
) -> Result<f64, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let negatives: Vec<L::Sample> = pool.iter().filter(|s| s.1 == -1).map(|s| s.0).collect();
    if negatives.is_empty() {
        return Ok(1.0);
    }
    let first = via.label_all(problem, &negatives, current, Some(1))?;
    let failing = first.iter().filter(|l| **l == Label::Infeasible).count();
    Ok(failing as f64 / negatives.len() as f64)
}

/// States labelled at a time by a top-up batch whose two classes are both short.
const TOP_UP_CHUNK: usize = 16_384;

/// Seed stream of the extra rate batches of an iteration that found fewer
/// than two infeasible states without a confident rate (after the top-up
/// batches' streams, `16 + batch`).
const MORE_RATE_STREAM: u64 = 32;

/// Seed stream of the generalization-band positives of a fit
/// ([`LearnSettings::generalization_positive_share`]).
const GENERALIZATION_POSITIVE_STREAM: u64 = 128;

/// Progress callback: `(phase, done, total)`.
pub type Progress<'a> = &'a (dyn Fn(&str, usize, usize) + Sync);

/// Samples with their labels `1` or `-1`.
type Labelled<S> = Vec<(S, i8)>;

/// Splits ordered classes into training and held-out sets: up to
/// `(train + accuracy) / 2` per class, in the train:accuracy proportion when
/// a class is short.
fn balanced_split<S: Copy>(
    pos: &[S],
    neg: &[S],
    train: usize,
    accuracy: usize,
) -> (Labelled<S>, Labelled<S>) {
    let want = (train + accuracy) / 2;
    let per_class = want.min(pos.len()).min(neg.len());
    let train_per =
        ((per_class as f64) * train as f64 / (train + accuracy) as f64).round() as usize;
    let train_per = train_per.clamp(1.min(per_class), per_class);
    let mut tr = Vec::new();
    let mut te = Vec::new();
    for (class, label) in [(pos, 1i8), (neg, -1i8)] {
        tr.extend(class[..train_per].iter().map(|s| (*s, label)));
        te.extend(class[train_per..per_class].iter().map(|s| (*s, label)));
    }
    (tr, te)
}

/// The states of `pool` outside the current set (label 0 with some
/// `H_k < 0`), in pool order, as many as fill the infeasible class up to
/// `share` of its `needed` slots after `fresh` infeasible states
/// ([`LearnSettings::outside_negative_share`]). They were never labelled:
/// a replacement that admits them again has lost what it replaces.
fn outside_negatives<L, const N: usize, const M: usize>(
    problem: &L,
    pool: &[(L::Sample, i8)],
    current: &[Hypersurface],
    share: f64,
    needed: usize,
    fresh: usize,
) -> Vec<L::Sample>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let want = ((needed as f64) * share).floor() as usize;
    let take = want.saturating_sub(fresh);
    if take == 0 || current.is_empty() {
        return Vec::new();
    }
    pool.iter()
        .filter(|(s, label)| *label == 0 && !inside_surfaces(problem, s, current))
        .map(|(s, _)| *s)
        .take(take)
        .collect()
}

/// States of the generalization band for the feasible class of a fit: `share`
/// of the SVM set's feasible count are drawn there, and those the plain QP
/// (no learned row) keeps feasible for the horizon are returned, in draw
/// order ([`LearnSettings::generalization_positive_share`]).
fn generalization_positives<L, const N: usize, const M: usize>(
    problem: &L,
    train: &[(L::Sample, i8)],
    share: f64,
    stream_seed: u64,
    via: Via<'_>,
) -> Result<Vec<L::Sample>, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let feasible = train.iter().filter(|s| s.1 == 1).count();
    let n = ((feasible as f64) * share).round() as usize;
    if n == 0 {
        return Ok(Vec::new());
    }
    let far = sample_many(problem, n, Region::Generalization, stream_seed);
    let labels = via.label_all(problem, &far, &[], None)?;
    Ok(far
        .into_iter()
        .zip(labels)
        .filter(|(_, l)| *l == Label::Feasible)
        .map(|(s, _)| s)
        .collect())
}

fn shuffle<T, R: Rng>(v: &mut [T], rng: &mut R) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

/// Orders the infeasible class so that the first `train_n` entries (the SVM
/// set) and the next `total - train_n` (the held-out set) each take up to
/// `share` of their slots from `fresh` (this iteration's negatives, which the
/// current surfaces admit), in proportion, and fill the rest from `old`.
fn fresh_first<T>(fresh: Vec<T>, old: Vec<T>, train_n: usize, total: usize, share: f64) -> Vec<T> {
    let n_fresh = fresh
        .len()
        .min((share.clamp(0.0, 1.0) * total as f64).round() as usize);
    let fresh_train = if total == 0 {
        0
    } else {
        ((n_fresh * train_n) as f64 / total as f64).round() as usize
    }
    .min(train_n);
    let fresh_held = n_fresh - fresh_train.min(n_fresh);
    let mut f = fresh.into_iter();
    let mut o = old.into_iter();
    let mut out: Vec<T> = f.by_ref().take(fresh_train).collect();
    while out.len() < train_n {
        match o.next().or_else(|| f.next()) {
            Some(v) => out.push(v),
            None => break,
        }
    }
    out.extend(f.by_ref().take(fresh_held));
    out.extend(o);
    out.extend(f);
    out
}

/// Labels `samples` with `surfaces` and counts admissible and infeasible.
fn label_counts<L, const N: usize, const M: usize>(
    problem: &L,
    samples: &[L::Sample],
    surfaces: &[Hypersurface],
    horizon: Option<usize>,
    via: Via<'_>,
) -> Result<(Vec<Label>, usize, usize), LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let labels = via.label_all(problem, samples, surfaces, horizon)?;
    let admissible = labels
        .iter()
        .filter(|l| **l != Label::NotAdmissible)
        .count();
    let infeasible = labels.iter().filter(|l| **l == Label::Infeasible).count();
    Ok((labels, admissible, infeasible))
}

/// The band states to draw so that, if none of them is infeasible, the
/// Wilson bound of `infeasible` in `admissible` (of `sampled`) falls below
/// `eps`: the admissible count the bound needs, over the admissible share
/// so far (5 % more for the share's noise).
fn states_for_bound(
    infeasible: usize,
    admissible: usize,
    sampled: usize,
    settings: &LearnSettings,
) -> usize {
    let holds = |n: usize| wilson_upper(infeasible, n, settings.confidence) < settings.eps;
    // The bound falls with n: double to an n that holds, then bisect.
    let (mut lo, mut hi) = (admissible.max(1), admissible.max(1) * 2);
    while !holds(hi) {
        if hi > usize::MAX / 4 {
            return usize::MAX;
        }
        lo = hi;
        hi *= 2;
    }
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if holds(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let share = admissible.max(1) as f64 / sampled.max(1) as f64;
    (((hi - admissible) as f64 / share) * 1.05).ceil().max(1.0) as usize
}

/// Up to `n` band samples with `0 <= H(z) < width` for every surface
/// (rejection sampling, at most `50 n` draws).
fn boundary_samples<L, const N: usize, const M: usize>(
    problem: &L,
    surfaces: &[Hypersurface],
    n: usize,
    width: f64,
    seed: u64,
) -> Vec<L::Sample>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let d = problem.features().dim();
    let mut z = [0.0; MAX_FEATURES];
    let mut out = Vec::with_capacity(n);
    for _ in 0..n.saturating_mul(50) {
        if out.len() == n {
            break;
        }
        let s = problem.draw(&mut rng, Region::Band);
        sample_features(problem, &s, &mut z[..d]);
        if surfaces
            .iter()
            .all(|h| (0.0..width).contains(&h.value(&z[..d])))
        {
            out.push(s);
        }
    }
    out
}

/// The SVM's view of a sample: its features divided by `scale`.
fn svm_features<L, const N: usize, const M: usize>(
    problem: &L,
    s: &L::Sample,
    scale: Option<&[f64]>,
    out: &mut Vec<f64>,
) where
    L: LearningProblem<N, M> + ?Sized,
{
    let d = problem.features().dim();
    let mut z = [0.0; MAX_FEATURES];
    sample_features(problem, s, &mut z[..d]);
    if let Some(scale) = scale {
        for (zi, si) in z[..d].iter_mut().zip(scale) {
            *zi /= si;
        }
    }
    out.extend_from_slice(&z[..d]);
}

/// Runs feedback training on `problem` from `seed`, labelling on this
/// process's rayon pool, or with the labeller that
/// [`crate::learn::labeller::with_labeller`] set on this thread (a
/// [`crate::learn::labeller::label_for_training`] request is answered
/// instead, with [`LearnError::Probed`]).
pub fn train<L, const N: usize, const M: usize>(
    problem: &L,
    settings: &LearnSettings,
    seed: u64,
    progress: Progress<'_>,
) -> Result<Trained<L::Sample>, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    match enter(problem) {
        Entry::Probed => Err(LearnError::Probed),
        Entry::Train(labeller) => {
            train_with(problem, settings, seed, progress, labeller.as_deref())
        }
    }
}

/// [`train`] with every labelling call (rates, top-ups, boundary states,
/// the final evaluation) going to `labeller` (`None`: this process's rayon
/// pool). The samples are drawn here whatever the labeller, so the result
/// is the same for a labeller that returns the labels [`label_all`] gives.
///
/// [`label_all`]: crate::learn::problem::label_all
pub fn train_with<L, const N: usize, const M: usize>(
    problem: &L,
    settings: &LearnSettings,
    seed: u64,
    progress: Progress<'_>,
    labeller: Option<&dyn Labeller>,
) -> Result<Trained<L::Sample>, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let via = Via::new(labeller);
    settings.validate()?;
    let d = problem.features().dim();
    let scale = settings.feature_scale.as_deref();
    if let Some(s) = scale
        && s.len() != d
    {
        return Err(LearnError::Settings {
            field: "feature_scale".into(),
            value: format!("{} entries", s.len()),
            expected: format!("one divisor per feature ({d})"),
        });
    }
    let mut current: Vec<Hypersurface> = Vec::new();
    let mut table = Vec::new();
    let mut models: Vec<SvmModel> = Vec::new();
    let mut surfaces: Vec<Hypersurface> = Vec::new();
    let mut active: Vec<usize> = Vec::new();
    let mut model_iterations = Vec::new();
    // (measured rate, surfaces measured) of the best iteration so far.
    let mut best: Option<(f64, Vec<usize>)> = None;
    let mut all_samples: Vec<Vec<(L::Sample, i8)>> = Vec::new();
    // With `shuffle`: every infeasible state of every earlier pool.
    let mut kept_negatives: Vec<L::Sample> = Vec::new();
    for k in 0..settings.max_iterations {
        let counts = settings.counts(k);
        // Stages: the iterations, then the final evaluation.
        progress(
            &format!("iteration {} labelling", k + 1),
            k,
            settings.max_iterations + 1,
        );
        let mut states = sample_many(
            problem,
            counts.rate_samples,
            Region::Band,
            seed_for(seed, k, 1),
        );
        let (mut labels, mut admissible, mut infeasible) =
            label_counts(problem, &states, &current, None, via)?;
        // Fewer than two infeasible states cannot be fitted, but they do not
        // show the rate is below eps either: measure on more states until
        // the bound holds or there is something to fit. Each extra batch is
        // what the bound needs if it holds no infeasible state (at most one
        // batch of the schedule), so a near miss costs a near-miss batch.
        let mut more = 0;
        while infeasible < 2
            && more < settings.top_up_batches
            && k + 1 < settings.max_iterations
            && wilson_upper(infeasible, admissible, settings.confidence) >= settings.eps
        {
            more += 1;
            let n = states_for_bound(infeasible, admissible, states.len(), settings)
                .min(counts.rate_samples);
            let batch = sample_many(
                problem,
                n,
                Region::Band,
                seed_for(seed, k, MORE_RATE_STREAM + more as u64),
            );
            let (batch_labels, a, i) = label_counts(problem, &batch, &current, None, via)?;
            states.extend(batch);
            labels.extend(batch_labels);
            admissible += a;
            infeasible += i;
        }
        let rate = Measured::new(infeasible, admissible).value;
        let first_fit_viable = current.is_empty() && settings.positives == Positives::Viable;
        // Positives::Viable: the first fit's infeasible states that the
        // viability oracle admits become feasible. Local, whatever the
        // labeller: the oracle's search is no QP run.
        if first_fit_viable {
            labels = with_witnesses(problem, &states, labels, None, &settings.viability)?;
        }
        let labelled: Vec<(L::Sample, i8)> = states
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
        // The ordered split keeps earlier first batches' negatives; the
        // shuffled one keeps its own list, so it stores no batches.
        if !settings.shuffle {
            all_samples.push(labelled.clone());
        }
        if !active.is_empty() && best.as_ref().is_none_or(|(r, _)| rate <= *r) {
            best = Some((rate, active.clone()));
        }
        // The last iteration only measures: a surface fitted there would go untested.
        let converged = wilson_upper(infeasible, admissible, settings.confidence) < settings.eps;
        if converged || infeasible < 2 || k + 1 == settings.max_iterations {
            table.push(row);
            break;
        }
        let needed = (counts.train + counts.accuracy) / 2;
        let mut pool = labelled;
        let class_count =
            |pool: &[(L::Sample, i8)], class: i8| pool.iter().filter(|s| s.1 == class).count();
        // The expected yield of a batch is that of the last one drawn (the
        // same distribution); the first batch's is this iteration's count.
        let mut last_yield = infeasible;
        // The first-QP shortcut below collects only the infeasible states that
        // fail at their first QP: used only where this iteration's first batch
        // shows that (nearly) all of them do.
        let first_qp_decides = !settings.shuffle
            && class_count(&pool, -1) < needed
            && first_qp_share(problem, &pool, &current, via)? >= FIRST_QP_SHARE;
        let mut batch = 0;
        while class_count(&pool, -1) < needed
            && batch < settings.top_up_batches
            && last_yield >= TOP_UP_MIN_YIELD
        {
            batch += 1;
            let extra = sample_many(
                problem,
                counts.rate_samples,
                Region::Band,
                seed_for(seed, k, 16 + batch as u64),
            );
            let before = class_count(&pool, -1);
            // In sample order the split takes the first batch's positives
            // first, so once they fill the class a top-up positive is never
            // used (shuffled, any positive may be drawn: every state is run).
            if first_qp_decides && class_count(&pool, 1) >= needed {
                // The feasible class is full: only infeasible states can be
                // used, and those whose first QP is infeasible are decided
                // there (their horizon-N label is -1); the rest are not run.
                let first = via.label_all(problem, &extra, &current, Some(1))?;
                pool.extend(
                    extra
                        .iter()
                        .zip(&first)
                        .filter(|(_, l)| **l == Label::Infeasible)
                        .map(|(z, _)| (*z, -1)),
                );
            } else if settings.shuffle {
                // Shuffled, the split may draw any state of the pool: the
                // whole batch is labelled, as its draw depends on the pool.
                let mut labels = via.label_all(problem, &extra, &current, None)?;
                if first_fit_viable {
                    labels = with_witnesses(problem, &extra, labels, None, &settings.viability)?;
                }
                pool.extend(extra.iter().zip(&labels).map(|(z, l)| (*z, l.as_i8())));
            } else {
                // Both classes may be short: label in order, chunk by chunk,
                // until both are full (later states are never reached).
                for chunk in extra.chunks(TOP_UP_CHUNK) {
                    let mut labels = via.label_all(problem, chunk, &current, None)?;
                    if first_fit_viable {
                        labels = with_witnesses(problem, chunk, labels, None, &settings.viability)?;
                    }
                    pool.extend(chunk.iter().zip(&labels).map(|(z, l)| (*z, l.as_i8())));
                    if class_count(&pool, 1) >= needed && class_count(&pool, -1) >= needed {
                        break;
                    }
                }
            }
            last_yield = class_count(&pool, -1) - before;
        }
        if !current.is_empty() && settings.boundary_share > 0.0 {
            let wanted = (counts.rate_samples as f64 * settings.boundary_share).round() as usize;
            let near = boundary_samples(
                problem,
                &current,
                wanted,
                settings.boundary_width,
                seed_for(seed, k, 64),
            );
            let (near_labels, _, _) = label_counts(
                problem,
                &near,
                &current,
                Some(settings.boundary_horizon.max(1)),
                via,
            )?;
            // Boundary states go first so the balanced split sees them.
            let mut front: Vec<(L::Sample, i8)> = near
                .iter()
                .zip(&near_labels)
                .map(|(z, l)| (*z, l.as_i8()))
                .collect();
            front.append(&mut pool);
            pool = front;
        }
        // This iteration's infeasible states, then the states outside the
        // current set (both split branches take them in this order).
        let mut new_negatives: Vec<L::Sample> =
            pool.iter().filter(|p| p.1 == -1).map(|p| p.0).collect();
        let outside = outside_negatives(
            problem,
            &pool,
            &current,
            settings.outside_negative_share,
            needed,
            new_negatives.len(),
        );
        let (mut tr, te) = if settings.shuffle {
            let mut rng = ChaCha8Rng::seed_from_u64(seed_for(seed, k, 99));
            let mut pos: Vec<L::Sample> = pool.iter().filter(|s| s.1 == 1).map(|s| s.0).collect();
            shuffle(&mut pos, &mut rng);
            let mut fresh = new_negatives.clone();
            fresh.extend(outside);
            shuffle(&mut fresh, &mut rng);
            let mut old = if settings.keep_negatives {
                kept_negatives.clone()
            } else {
                Vec::new()
            };
            shuffle(&mut old, &mut rng);
            kept_negatives.append(&mut new_negatives);
            let per_class = needed.min(pos.len()).min(fresh.len() + old.len());
            let train_per = ((per_class as f64) * counts.train as f64
                / (counts.train + counts.accuracy) as f64)
                .round() as usize;
            let train_per = train_per.clamp(1.min(per_class), per_class);
            let neg = if settings.fresh_negative_share > 0.0 {
                fresh_first(
                    fresh,
                    old,
                    train_per,
                    per_class,
                    settings.fresh_negative_share,
                )
            } else {
                let mut all = fresh;
                all.append(&mut old);
                shuffle(&mut all, &mut rng);
                all
            };
            balanced_split(&pos, &neg, counts.train, counts.accuracy)
        } else {
            // Then the earlier batches' infeasible states.
            let mut neg = new_negatives;
            neg.extend(outside);
            if settings.keep_negatives {
                for earlier in &all_samples[..all_samples.len() - 1] {
                    neg.extend(earlier.iter().filter(|s| s.1 == -1).map(|s| s.0));
                }
            }
            let pos: Vec<L::Sample> = pool.iter().filter(|s| s.1 == 1).map(|s| s.0).collect();
            balanced_split(&pos, &neg, counts.train, counts.accuracy)
        };
        tr.extend(
            generalization_positives(
                problem,
                &tr,
                settings.generalization_positive_share,
                seed_for(seed, k, GENERALIZATION_POSITIVE_STREAM),
                via,
            )?
            .into_iter()
            .map(|s| (s, 1)),
        );
        let mut x = Vec::with_capacity(tr.len() * d);
        for (s, _) in &tr {
            svm_features(problem, s, scale, &mut x);
        }
        let y: Vec<f64> = tr.iter().map(|(_, l)| f64::from(*l)).collect();
        let model = fit(&x, d, &y, &settings.svm)?;
        let q = model.quadratic();
        let surface = Hypersurface::from_scaled_form(&q.q_mat, &q.q_vec, q.c, scale)?;
        let mut z = [0.0; MAX_FEATURES];
        let correct = te
            .iter()
            .filter(|(s, l)| {
                sample_features(problem, s, &mut z[..d]);
                (surface.value(&z[..d]) >= 0.0) == (*l == 1)
            })
            .count();
        row.accuracy = Some(Measured::new(correct, te.len()).value);
        row.train = tr.len();
        row.accuracy_samples = te.len();
        row.support_vectors = model.support_vectors.len();
        table.push(row);
        models.push(model);
        surfaces.push(surface);
        model_iterations.push(k + 1);
        match settings.combine {
            Combine::Join => active.push(models.len() - 1),
            Combine::Replace => active = vec![models.len() - 1],
        }
        current = active.iter().map(|&i| surfaces[i].clone()).collect();
    }
    // At a long horizon a replacement can be worse than its predecessor (the
    // closed loop changes with the rows); the final model is the best measured one.
    if let Some((_, chosen)) = best {
        active = chosen;
        current = active.iter().map(|&i| surfaces[i].clone()).collect();
    }
    // The last stage of the count the iterations began (iterations the stop
    // rule made unneeded are skipped), so a log reads [1/7] ... [3/7], [7/7].
    progress(
        &format!(
            "final evaluation (after {} of at most {} iterations)",
            table.len(),
            settings.max_iterations
        ),
        settings.max_iterations,
        settings.max_iterations + 1,
    );
    let evaluation = evaluate_via(problem, &current, settings, seed, via)?;
    Ok(Trained {
        table,
        models,
        surfaces,
        active,
        model_iterations,
        samples: all_samples,
        evaluation,
    })
}

/// `learn` with the counts of a test run: three iterations of 1,500 states
/// (SVM sets of 1,000 and 200), 300 test and generalization states.
#[cfg(test)]
pub(crate) fn small_counts(mut learn: LearnSettings) -> LearnSettings {
    learn.schedule = vec![IterationCounts {
        rate_samples: 1500,
        train: 1000,
        accuracy: 200,
    }];
    learn.max_iterations = 3;
    learn.test_samples = 300;
    learn.generalization_samples = 300;
    learn
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::problem::label_all;
    use crate::systems::unicycle::Scenario;
    use crate::systems::unicycle::model::training_setup;

    /// A horizon-60 loop whose top-ups run with the feasible class full: the
    /// same tables and surfaces on 1 and 2 threads, and every top-up
    /// negative (first QP infeasible) is a -1 at the full horizon.
    #[test]
    fn top_up_is_thread_independent_and_exact() {
        let mut scenario = Scenario::load("robot-irregular").unwrap();
        // Bearing features leave infeasible states in the band at this budget
        // (the default oriented ones leave almost none), so the check of the
        // first-step shortcut below is not vacuous.
        if let Some(t) = scenario.training.as_mut() {
            t.features = Some(crate::systems::unicycle::RobotFeatures::Bearing);
        }
        let (setting, learn) = training_setup(&scenario).unwrap();
        let learn = small_counts(learn);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| train(&setting, &learn, 4, &|_, _, _| {}).unwrap())
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.table, b.table);
        assert_eq!(a.surfaces, b.surfaces);
        assert_eq!(a.evaluation, b.evaluation);
        // Iteration 2 is short of negatives (at most 1500 states for 600): its top-ups ran.
        assert!(a.table[1].train < 1000, "{:?}", a.table[1]);
        let surfaces = vec![a.surfaces[0].clone()];
        let extra = sample_many(&setting, 1500, Region::Band, seed_for(4, 1, 17));
        let first = label_all(&setting, &extra, &surfaces, Some(1)).unwrap();
        let full = label_all(&setting, &extra, &surfaces, None).unwrap();
        let mut negatives = 0;
        for (f, l) in first.iter().zip(&full) {
            if *f == Label::Infeasible {
                negatives += 1;
                assert_eq!(*l, Label::Infeasible);
            }
        }
        assert!(negatives > 0);
    }

    /// The generalization positives are the generalization band's draw of
    /// the given stream, `share` of the feasible count of the SVM set, less
    /// those the plain QP does not keep feasible, in draw order.
    #[test]
    fn generalization_positives_are_the_far_states_the_plain_qp_keeps() {
        let scenario = Scenario::load("robot-irregular").unwrap();
        let (setting, _) = training_setup(&scenario).unwrap();
        let states = sample_many(&setting, 300, Region::Band, 5);
        // 200 feasible and 100 infeasible entries in the SVM set.
        let train: Vec<([f64; 4], i8)> = states
            .iter()
            .enumerate()
            .map(|(i, s)| (*s, if i % 3 == 2 { -1 } else { 1 }))
            .collect();
        let via = Via::new(None);
        let got = generalization_positives(&setting, &train, 0.5, 77, via).unwrap();
        let far = sample_many(&setting, 100, Region::Generalization, 77);
        let labels = label_all(&setting, &far, &[], None).unwrap();
        let want: Vec<[f64; 4]> = far
            .iter()
            .zip(&labels)
            .filter(|(_, l)| **l == Label::Feasible)
            .map(|(s, _)| *s)
            .collect();
        assert_eq!(got, want);
        // Far from the pair nearly every state is feasible, but not every one.
        assert!(want.len() >= 90, "{}", want.len());
        assert!(
            generalization_positives(&setting, &train, 0.0, 77, via)
                .unwrap()
                .is_empty()
        );
    }

    /// `outside_negatives` returns, in pool order, the unlabelled states that
    /// some current surface excludes, as many as the share leaves after the
    /// fresh negatives, and nothing without a share or a surface.
    #[test]
    fn outside_negatives_are_the_states_the_set_excludes() {
        let scenario = Scenario::load("robot-irregular").unwrap();
        let (setting, _) = training_setup(&scenario).unwrap();
        let d = setting.features().dim();
        // H = v - 1 (v is the oriented features' fourth): the set is v >= 1.
        let mut q = vec![0.0; d];
        q[3] = 1.0;
        let surface = Hypersurface::new(vec![vec![0.0; d]; d], q, -1.0).unwrap();
        let states = sample_many(&setting, 400, Region::Band, 11);
        let labels = [0i8, 1, -1, 0];
        let pool: Vec<([f64; 4], i8)> = states
            .iter()
            .enumerate()
            .map(|(i, s)| (*s, labels[i % 4]))
            .collect();
        let want: Vec<[f64; 4]> = pool
            .iter()
            .filter(|(s, l)| *l == 0 && s[3] < 1.0)
            .map(|(s, _)| *s)
            .collect();
        assert!(want.len() > 60, "{}", want.len());
        let current = std::slice::from_ref(&surface);
        // All of them fit in 0.5 of 400 slots after 10 fresh ones.
        let all = outside_negatives(&setting, &pool, current, 0.5, 400, 10);
        assert_eq!(all, want);
        // 0.25 of 200 slots after 10 fresh: the first 40.
        let some = outside_negatives(&setting, &pool, current, 0.25, 200, 10);
        assert_eq!(some, want[..40]);
        assert!(outside_negatives(&setting, &pool, current, 0.0, 400, 0).is_empty());
        assert!(outside_negatives(&setting, &pool, &[], 0.5, 400, 0).is_empty());
        assert!(outside_negatives(&setting, &pool, current, 0.1, 400, 40).is_empty());
    }

    /// `fresh_first` gives each of the SVM and held-out parts its share of fresh negatives.
    #[test]
    fn fresh_negatives_take_their_share() {
        let fresh: Vec<u32> = (0..100).collect();
        let old: Vec<u32> = (1000..3000).collect();
        let order = fresh_first(fresh.clone(), old.clone(), 800, 1000, 0.5);
        assert_eq!(order.len(), 2100);
        let is_fresh = |v: &u32| *v < 1000;
        // 100 fresh, all kept; 80 to the SVM part, 20 to the held-out part.
        assert_eq!(order[..800].iter().filter(|v| is_fresh(v)).count(), 80);
        assert_eq!(order[800..1000].iter().filter(|v| is_fresh(v)).count(), 20);
        // Many fresh: capped at half of each part.
        let fresh: Vec<u32> = (0..900).collect();
        let order = fresh_first(fresh, old, 800, 1000, 0.5);
        assert_eq!(order[..800].iter().filter(|v| is_fresh(v)).count(), 400);
        assert_eq!(order[800..1000].iter().filter(|v| is_fresh(v)).count(), 100);
    }

    /// The balanced split keeps the train:accuracy proportion when a class is short.
    #[test]
    fn balanced_split_keeps_the_proportion() {
        let pos: Vec<u32> = (0..1000).collect();
        let neg: Vec<u32> = (0..90).collect();
        let (tr, te) = balanced_split(&pos, &neg, 800, 200);
        assert_eq!(tr.len(), 2 * 72);
        assert_eq!(te.len(), 2 * 18);
        assert!(tr[..72].iter().all(|s| s.1 == 1) && tr[72..].iter().all(|s| s.1 == -1));
    }

    /// With no infeasible state the one-sided Wilson bound is the closed form
    /// `z² / (n + z²)`, so the admissible count it needs is
    /// `floor(z² (1 - eps) / eps) + 1`; with one, the count found is the
    /// smallest that holds. Drawn states scale by the admissible share.
    #[test]
    fn extra_rate_states_are_what_the_bound_needs() {
        use crate::learn::metrics::standard_normal_quantile;
        let settings = LearnSettings {
            eps: 5e-5,
            ..LearnSettings::default()
        };
        let z = standard_normal_quantile(settings.confidence);
        let needed = (z * z * (1.0 - settings.eps) / settings.eps).floor() as usize + 1;
        for admissible in [1, 7_318, 43_245] {
            let extra = ((needed - admissible) as f64 * 1.05).ceil() as usize;
            assert_eq!(
                states_for_bound(0, admissible, admissible, &settings),
                extra
            );
            // Half the states admissible: twice as many drawn.
            let drawn = ((needed - admissible) as f64 * 2.0 * 1.05).ceil() as usize;
            let got = states_for_bound(0, admissible, 2 * admissible, &settings);
            assert!(got.abs_diff(drawn) <= 1, "{got} against {drawn}");
        }
        let holds = |n: usize| wilson_upper(1, n, settings.confidence) < settings.eps;
        let extra = states_for_bound(1, 43_034, 43_034, &settings);
        let least = 43_034 + (extra as f64 / 1.05).floor() as usize;
        assert!(holds(least + 1) && !holds(least - 1), "{extra}");
    }

    #[test]
    fn settings_name_the_bad_field() {
        let mut s = LearnSettings::table_one();
        s.feature_scale = Some(vec![1.0, 0.0]);
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .contains("feature_scale[1]")
        );
        let mut s = LearnSettings::table_one();
        s.fresh_negative_share = 1.5;
        assert!(
            s.validate()
                .unwrap_err()
                .to_string()
                .contains("fresh_negative_share")
        );
        for v in [-0.5, 1.5, f64::NAN, f64::INFINITY] {
            let mut s = LearnSettings::table_one();
            s.outside_negative_share = v;
            let err = s.validate().unwrap_err().to_string();
            assert!(err.contains("outside_negative_share"), "{v}: {err}");
            let mut s = LearnSettings::table_one();
            s.generalization_positive_share = v;
            let err = s.validate().unwrap_err().to_string();
            assert!(err.contains("generalization_positive_share"), "{v}: {err}");
        }
        // Counts beyond MAX_SAMPLES are refused before anything is allocated.
        let mut s = LearnSettings::table_one();
        s.schedule[1].rate_samples = crate::learn::settings::MAX_SAMPLES + 1;
        let err = s.validate().unwrap_err().to_string();
        assert!(err.contains("schedule[1].rate_samples"), "{err}");
        let mut s = LearnSettings::table_one();
        s.test_samples = usize::MAX;
        let err = s.validate().unwrap_err().to_string();
        assert!(
            err.contains("test_samples") && err.contains("at most"),
            "{err}"
        );
        let mut s = LearnSettings::table_one();
        s.generalization_samples = crate::learn::settings::MAX_SAMPLES;
        s.validate().unwrap();
        // Defaults are not written into model files (robot files keep their layout).
        let json = serde_json::to_value(LearnSettings::table_one()).unwrap();
        for key in [
            "shuffle",
            "fresh_negative_share",
            "outside_negative_share",
            "generalization_positive_share",
            "test_until_admissible",
            "feature_scale",
        ] {
            assert!(json.get(key).is_none(), "{key}");
        }
    }
}
