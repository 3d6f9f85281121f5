//! Where the feedback loop's labels are computed (`docs/method.md`, section
//! 8.4.6): here, on this process's rayon pool ([`label_all`]), or by a
//! [`Labeller`] that ships the states elsewhere (the workers of a cluster,
//! through the Python package's `executor=`).
//!
//! Labels are pure functions of the state, the horizon, the learned
//! surfaces and the problem, so a labeller that computes them with the same
//! problem gives the same labels, and a model trained through it is the
//! same file byte for byte. Only labelling is shipped: the loop draws its
//! samples here, from its seeded streams, and fits the SVM here.
//!
//! The systems build their problem and call [`crate::learn::train`]
//! themselves, so a labeller reaches a [`crate::api::SystemScenario::train`]
//! through [`with_labeller`], which sets it for every `train` that starts on
//! this thread until it returns. On the other side, a worker builds the same
//! problem with [`label_for_training`]: it starts the same training run,
//! whose loop labels the given states with that problem and stops at its entry.

use std::cell::RefCell;
use std::sync::Arc;

use crate::core::controller::ControlError;
use crate::core::learned::Hypersurface;
use crate::core::plant::Label;
use crate::learn::problem::{LearningProblem, check_horizon, label_all};
use crate::learn::settings::LearnError;

/// One labelling call of a feedback loop: states, horizon, surfaces.
#[derive(Clone, Copy, Debug)]
pub struct Batch<'a> {
    /// The states, row-major, [`Self::columns`] numbers each (the problem's
    /// [`LearningProblem::sample_names`]).
    pub values: &'a [f64],
    /// Numbers per state.
    pub columns: usize,
    /// Label horizon (QPs in a row).
    pub horizon: usize,
    /// The learned surfaces, in the QP and in admissibility.
    pub surfaces: &'a [Hypersurface],
}

impl Batch<'_> {
    /// Number of states.
    pub fn len(&self) -> usize {
        self.values.len() / self.columns.max(1)
    }

    /// Whether there is no state.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Labels the states of a feedback loop somewhere other than this
/// process's rayon pool. It must return what [`label_all`] gives for the same
/// states with the same problem (see [`label_for_training`]).
pub trait Labeller: Send + Sync {
    /// Labels the states of `batch` at its horizon with its surfaces in the
    /// QP: `1`, `-1` or `0` per state, in order.
    fn label(&self, batch: Batch<'_>) -> Result<Vec<i8>, LearnError>;
}

/// Where one training run's labelling calls go: here or to a [`Labeller`].
#[derive(Clone, Copy)]
pub struct Via<'a>(Option<&'a dyn Labeller>);

impl<'a> Via<'a> {
    /// This process's rayon pool ([`label_all`], with its label cache).
    pub const LOCAL: Via<'static> = Via(None);

    /// `labeller`, or here when `None`.
    pub fn new(labeller: Option<&'a dyn Labeller>) -> Self {
        Self(labeller)
    }

    /// [`label_all`] here, or the same labels from the labeller.
    pub fn label_all<L, const N: usize, const M: usize>(
        self,
        problem: &L,
        samples: &[L::Sample],
        surfaces: &[Hypersurface],
        horizon: Option<usize>,
    ) -> Result<Vec<Label>, LearnError>
    where
        L: LearningProblem<N, M> + ?Sized,
    {
        let Some(labeller) = self.0 else {
            return Ok(label_all(problem, samples, surfaces, horizon)?);
        };
        if samples.is_empty() {
            return Ok(Vec::new());
        }
        let horizon = horizon.unwrap_or_else(|| problem.horizon());
        check_horizon(horizon).map_err(|m| LearnError::Control(ControlError::Settings(m)))?;
        let columns = problem.sample_names().len();
        let values: Vec<f64> = samples
            .iter()
            .flat_map(|s| problem.sample_values(s))
            .collect();
        let labels = labeller.label(Batch {
            values: &values,
            columns,
            horizon,
            surfaces,
        })?;
        if labels.len() != samples.len() {
            return Err(LearnError::Labeller(format!(
                "{} labels for {} states",
                labels.len(),
                samples.len()
            )));
        }
        labels
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                label_of(v).ok_or_else(|| {
                    LearnError::Labeller(format!("label {v} of state {i}: expected 1, -1 or 0"))
                })
            })
            .collect()
    }
}

/// The label written `v` (`1`, `-1`, `0`).
fn label_of(v: i8) -> Option<Label> {
    [Label::Feasible, Label::Infeasible, Label::NotAdmissible]
        .into_iter()
        .find(|l| l.as_i8() == v)
}

/// A request of [`label_for_training`]: the states, and the labels once the
/// loop has computed them.
struct Probe {
    values: Vec<f64>,
    horizon: usize,
    surfaces: Vec<Hypersurface>,
    labels: Option<Result<Vec<i8>, LearnError>>,
}

/// What `train` does on this thread.
enum Scope {
    /// Every labelling call goes to the labeller.
    Ship(Arc<dyn Labeller>),
    /// The loop labels these states with its problem, here, and stops.
    Probe(Probe),
}

thread_local! {
    static SCOPE: RefCell<Option<Scope>> = const { RefCell::new(None) };
}

/// Sets the scope of this thread and puts the previous one back when
/// dropped (also on a panic).
struct ScopeGuard(Option<Option<Scope>>);

impl ScopeGuard {
    fn set(scope: Scope) -> Self {
        Self(Some(SCOPE.with(|s| s.replace(Some(scope)))))
    }

    /// The scope as it is now (the probe with its labels).
    fn current(&self) -> Option<Scope> {
        SCOPE.with(|s| s.borrow_mut().take())
    }
}

impl Drop for ScopeGuard {
    fn drop(&mut self) {
        if let Some(previous) = self.0.take() {
            SCOPE.with(|s| *s.borrow_mut() = previous);
        }
    }
}

/// Runs `f` with every labelling call of every [`crate::learn::train`] that
/// starts on this thread meanwhile going to `labeller` (sampling, the SVM
/// and everything else stay here).
pub fn with_labeller<T>(labeller: Arc<dyn Labeller>, f: impl FnOnce() -> T) -> T {
    let _guard = ScopeGuard::set(Scope::Ship(labeller));
    f()
}

/// What [`crate::learn::train`] does at its entry.
pub(crate) enum Entry {
    /// Train, labelling with this (here when `None`).
    Train(Option<Arc<dyn Labeller>>),
    /// A [`label_for_training`] request, answered: stop.
    Probed,
}

/// The entry of [`crate::learn::train`] for `problem`: answers a
/// [`label_for_training`] request by labelling its states with `problem`
/// here, or tells where the run's labels go.
pub(crate) fn enter<L, const N: usize, const M: usize>(problem: &L) -> Entry
where
    L: LearningProblem<N, M> + ?Sized,
{
    let scope = SCOPE.with(|s| s.borrow_mut().take());
    let (entry, scope) = match scope {
        None => (Entry::Train(None), None),
        Some(Scope::Ship(l)) => (Entry::Train(Some(l.clone())), Some(Scope::Ship(l))),
        Some(Scope::Probe(mut p)) => {
            p.labels = Some(probe_labels(problem, &p));
            (Entry::Probed, Some(Scope::Probe(p)))
        }
    };
    SCOPE.with(|s| *s.borrow_mut() = scope);
    entry
}

fn probe_labels<L, const N: usize, const M: usize>(
    problem: &L,
    p: &Probe,
) -> Result<Vec<i8>, LearnError>
where
    L: LearningProblem<N, M> + ?Sized,
{
    let k = problem.sample_names().len().max(1);
    if !p.values.len().is_multiple_of(k) {
        return Err(LearnError::Labeller(format!(
            "{} numbers do not make states of {k}",
            p.values.len()
        )));
    }
    let samples = p
        .values
        .chunks(k)
        .map(|c| problem.sample_from(c))
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| LearnError::Labeller(format!("a state of {k} numbers is not a sample")))?;
    let labels = label_all(problem, &samples, &p.surfaces, Some(p.horizon))?;
    Ok(labels.into_iter().map(Label::as_i8).collect())
}

/// Labels `values` (row-major states) at `horizon` with `surfaces` exactly
/// as the feedback loop of the training run `start` labels them: `start`
/// starts that run (a [`crate::api::SystemScenario::train`], on this
/// thread), whose loop labels the states here with the problem it was given
/// and stops at its entry, before drawing a sample. The remote half of a
/// [`Labeller`].
pub fn label_for_training<E: From<LearnError>>(
    values: Vec<f64>,
    horizon: usize,
    surfaces: Vec<Hypersurface>,
    start: impl FnOnce() -> Result<(), E>,
) -> Result<Vec<i8>, E> {
    let guard = ScopeGuard::set(Scope::Probe(Probe {
        values,
        horizon,
        surfaces,
        labels: None,
    }));
    let started = start();
    match guard.current() {
        Some(Scope::Probe(Probe {
            labels: Some(labels),
            ..
        })) => labels.map_err(E::from),
        _ => {
            started?;
            Err(
                LearnError::Labeller("the training run never reached its feedback loop".into())
                    .into(),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::api::{AppError, SystemScenario, from_toml};
    use crate::learn::feedback::{LearnSettings, small_counts};
    use std::sync::Mutex;

    /// A labeller that does what a worker does: parses the scenario from its
    /// text and labels through [`label_for_training`]; it counts its calls
    /// and the horizons it was asked for.
    struct Reparsing {
        text: String,
        features: Option<&'static str>,
        calls: Mutex<Vec<(usize, usize)>>,
    }

    impl Labeller for Reparsing {
        fn label(&self, batch: Batch<'_>) -> Result<Vec<i8>, LearnError> {
            self.calls
                .lock()
                .unwrap()
                .push((batch.len(), batch.horizon));
            let worker = from_toml(&self.text, "robot-irregular")
                .map_err(|e| LearnError::Labeller(e.to_string()))?;
            let (values, surfaces) = (batch.values.to_vec(), batch.surfaces.to_vec());
            label_for_training(values, batch.horizon, surfaces, || {
                worker
                    .train(self.features, 0, None, &|_, _, _| {})
                    .map(|_| ())
            })
            .map_err(|e: AppError| LearnError::Labeller(e.to_string()))
        }
    }

    fn small(scenario: &dyn SystemScenario) -> LearnSettings {
        small_counts(scenario.learn_settings().unwrap())
    }

    /// A horizon-60 run whose labels all come through a labeller that
    /// rebuilds the problem from the scenario's text writes the model file
    /// of the local run byte for byte; the labeller served the rates, the
    /// first-QP (horizon 1) calls of the top-ups and the final evaluation.
    #[test]
    fn training_through_a_labeller_is_the_local_training() {
        let text = crate::systems::BUILTIN
            .iter()
            .find(|b| b.name == "robot-irregular")
            .unwrap()
            .toml;
        let scenario = from_toml(text, "robot-irregular").unwrap();
        // Bearing features leave infeasible states after the first surface,
        // so that the top-ups run (as in the loop's own test).
        let features = Some("bearing");
        let learn = small(&*scenario);
        let run = || {
            scenario
                .train(features, 4, Some(learn.clone()), &|_, _, _| {})
                .unwrap()
                .model
                .to_json()
                .unwrap()
        };
        let local = run();
        let labeller = Arc::new(Reparsing {
            text: text.to_owned(),
            features,
            calls: Mutex::new(Vec::new()),
        });
        let shipped = with_labeller(labeller.clone(), run);
        assert_eq!(local, shipped);
        let calls = labeller.calls.lock().unwrap().clone();
        assert!(
            calls.iter().any(|c| c.1 == 1),
            "no first-QP call: {calls:?}"
        );
        assert!(calls.iter().any(|c| c.1 == 60), "{calls:?}");
        // The evaluation's generalization batch (300 states) is among them.
        assert!(
            calls.iter().filter(|c| c.0 == 300).count() >= 2,
            "{calls:?}"
        );
        // Outside the scope, training labels here again.
        assert_eq!(run(), local);
        assert_eq!(labeller.calls.lock().unwrap().len(), calls.len());
    }

    /// A labeller that fails, or returns a wrong count or value, stops the
    /// run with an error saying so.
    #[test]
    fn a_bad_labeller_is_an_error() {
        /// What a labeller answers for `n` states.
        type Answer = fn(usize) -> Result<Vec<i8>, LearnError>;
        struct Bad(Answer);
        impl Labeller for Bad {
            fn label(&self, batch: Batch<'_>) -> Result<Vec<i8>, LearnError> {
                (self.0)(batch.len())
            }
        }
        let scenario = crate::api::load("robot-regular").unwrap();
        let learn = small(&*scenario);
        let cases: [(Answer, &str); 3] = [
            (
                |_| Err(LearnError::Labeller("worker lost".into())),
                "worker lost",
            ),
            (|n| Ok(vec![1; n - 1]), "labels for"),
            (|n| Ok(vec![2; n]), "label 2 of state 0"),
        ];
        for (f, needle) in cases {
            let e = with_labeller(Arc::new(Bad(f)), || {
                scenario.train(None, 1, Some(learn.clone()), &|_, _, _| {})
            })
            .err()
            .expect("the run fails")
            .to_string();
            assert!(
                e.contains(needle) && e.contains("labelling elsewhere"),
                "{e}"
            );
        }
    }

    /// A request whose training run fails before its loop gets that error;
    /// one whose states are not samples gets a labelling error.
    #[test]
    fn a_request_reports_why_it_has_no_labels() {
        let scenario = crate::api::load("robot-regular").unwrap();
        let start = |features: Option<&'static str>| {
            let scenario = &scenario;
            move || scenario.train(features, 0, None, &|_, _, _| {}).map(|_| ())
        };
        let e = label_for_training(vec![0.0; 4], 1, Vec::new(), start(Some("bogus"))).unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
        let e = label_for_training(vec![0.0; 6], 1, Vec::new(), start(None)).unwrap_err();
        assert!(e.to_string().contains("states of 4"), "{e}");
        let labels =
            label_for_training(vec![-9.0, 0.0, 0.0, 1.0], 1, Vec::new(), start(None)).unwrap();
        assert_eq!(labels.len(), 1);
        let e =
            label_for_training(vec![0.0; 4], 1, Vec::new(), || Ok::<(), AppError>(())).unwrap_err();
        assert!(e.to_string().contains("never reached"), "{e}");
    }
}
