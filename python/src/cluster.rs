//! Labels on an executor (`executor=` of `Scenario.label` and
//! `Scenario.train`): the task text a worker receives, the worker's entry
//! point (`_label_task`, called by `feasible._cluster.label_shard`), and the
//! [`Labeller`] that sends a training run's labelling calls to the executor.
//!
//! A task is one JSON text (the scenario's own text, the model file or the
//! learned surfaces, the horizon) plus a shard of the states; the worker
//! parses it into the same scenario and labels the shard by the code a local
//! call runs (`SystemScenario::label`, or the training run's own problem
//! through [`label_for_training`]). The splitting into shards, the waiting
//! and the merging are in Python (`feasible/_cluster.py`), one piece of
//! code for both calls.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyValueError};
use pyo3::prelude::*;
use serde::{Deserialize, Serialize};

use feasible::api::{AppError, Model as AnyModel, SystemScenario};
use feasible::learn::feedback::LearnError;
use feasible::learn::labeller::Batch;

use super::{
    Hypersurface, Labeller, Scenario, Sink, label_for_training, path_str, py_err, run_blocking,
    slice_of, states_array, value_err, vec2,
};

/// Tag of a task text; a worker refuses another.
const TASK_FORMAT: &str = "feasible-task/1";

/// Where a scenario came from: its text, parsed the same way by every
/// process that receives it.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "format", rename_all = "lowercase", deny_unknown_fields)]
pub(crate) enum Source {
    /// TOML (a built-in scenario's, a file's, or `Scenario.from_toml`'s).
    Toml {
        /// The text.
        text: String,
        /// The name it has in messages.
        name: String,
    },
    /// JSON with the fields of the TOML file (`Scenario.from_json`, `feasible.System`).
    Json {
        /// The text.
        text: String,
        /// The name it has in messages.
        name: String,
    },
}

impl Source {
    /// The scenario of this text (the one parser of each format).
    pub(crate) fn load(&self) -> Result<Box<dyn SystemScenario>, AppError> {
        match self {
            Self::Toml { text, name } => feasible::api::from_toml(text, name),
            Self::Json { text, name } => feasible::api::from_json(text, name),
        }
    }
}

/// A hypersurface as the task carries it: the numbers of the model file
/// (JSON numbers round-trip exactly).
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Surface {
    q_mat: Vec<Vec<f64>>,
    q_vec: Vec<f64>,
    c: f64,
}

/// A labelling call of a training run.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrainingCall {
    /// The `features` argument of the run (`None`: the scenario's default).
    features: Option<String>,
    /// The surfaces learned so far, in the QP and in admissibility.
    surfaces: Vec<Surface>,
}

/// What one executor task labels its shard of states with.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Task {
    format: String,
    /// The package version of the process that made it (a worker with
    /// another refuses it: its labels might differ).
    version: String,
    scenario: Source,
    /// `None`: the scenario's default.
    horizon: Option<usize>,
    /// Threads of the task's pool on its worker (`None`: all its cores).
    threads: Option<u64>,
    /// A `Scenario.label` call's model file (JSON).
    model: Option<String>,
    /// Set for a labelling call of a training run (then `model` is `None`).
    training: Option<TrainingCall>,
}

impl Task {
    fn new(scenario: &Scenario, horizon: Option<usize>, threads: Option<u64>) -> Self {
        Self {
            format: TASK_FORMAT.into(),
            version: env!("CARGO_PKG_VERSION").into(),
            scenario: (*scenario.source).clone(),
            horizon,
            threads,
            model: None,
            training: None,
        }
    }

    fn text(&self) -> PyResult<String> {
        serde_json::to_string(self).map_err(|e| value_err(format!("task: {e}")))
    }
}

/// `feasible._cluster`, where the sharding and the waiting are.
fn cluster(py: Python<'_>) -> PyResult<Bound<'_, PyModule>> {
    py.import("feasible._cluster")
}

/// Checks the `executor` argument (a `submit` method) before any work.
pub(crate) fn check_executor(executor: &Bound<'_, PyAny>) -> PyResult<()> {
    cluster(executor.py())?.call_method1("check_executor", (executor,))?;
    Ok(())
}

/// `task_size`, checked (`None`: the default of `feasible._cluster`).
pub(crate) fn task_size(obj: Option<&Bound<'_, PyAny>>, executor: bool) -> PyResult<Option<u64>> {
    let size = super::opt_u64(obj, "task_size")?;
    match size {
        Some(_) if !executor => Err(value_err(
            "task_size applies with an executor (executor=...): it is the number of states per task",
        )),
        Some(n) if !(1..=10_000_000).contains(&n) => Err(value_err(format!(
            "task_size must be in 1..=10000000 states, got {n}"
        ))),
        other => Ok(other),
    }
}

/// Runs the task `text` on `states` at `horizon` through the executor,
/// shard by shard, merged in order (`feasible._cluster.label`).
fn run_task<'py>(
    executor: &Bound<'py, PyAny>,
    text: String,
    states: &Bound<'py, PyAny>,
    horizon: usize,
    task_size: Option<u64>,
) -> PyResult<Bound<'py, PyArray1<i8>>> {
    let labels = cluster(executor.py())?
        .call_method1("label", (executor, text, states, horizon, task_size))?;
    Ok(labels.cast_into::<PyArray1<i8>>()?)
}

/// `Scenario.label(..., executor=)`: the states checked here (as the local
/// call checks them), the shards labelled on the executor.
#[allow(clippy::too_many_arguments)]
pub(crate) fn label<'py>(
    scenario: &Scenario,
    executor: &Bound<'py, PyAny>,
    states: &Bound<'py, PyAny>,
    values: &[f64],
    horizon: Option<usize>,
    model: Option<&AnyModel>,
    threads: Option<u64>,
    task_size: Option<u64>,
) -> PyResult<Bound<'py, PyArray1<i8>>> {
    check_executor(executor)?;
    feasible::api::check_states(&scenario.names()?, values).map_err(py_err)?;
    let mut task = Task::new(scenario, horizon, threads);
    task.model = model
        .map(|m| m.to_json())
        .transpose()
        .map_err(|e| py_err(e.into()))?;
    let horizon = match horizon {
        Some(h) => h,
        None => scenario.inner.horizon().map_err(py_err)?,
    };
    run_task(executor, task.text()?, states, horizon, task_size)
}

/// The labeller of `Scenario.train(..., executor=)`: every labelling call
/// of the run becomes one task text (the surfaces so far) and its shards.
pub(crate) struct TrainLabeller {
    executor: Py<PyAny>,
    task: Mutex<Task>,
    task_size: Option<u64>,
    /// The Python exception of the call that failed, raised as it is.
    error: Mutex<Option<PyErr>>,
}

impl TrainLabeller {
    /// The labeller of a run of `scenario` with `features`, checking `executor`.
    pub(crate) fn new(
        scenario: &Scenario,
        executor: &Bound<'_, PyAny>,
        features: Option<String>,
        threads: Option<u64>,
        task_size: Option<u64>,
    ) -> PyResult<Self> {
        check_executor(executor)?;
        let mut task = Task::new(scenario, None, threads);
        task.training = Some(TrainingCall {
            features,
            surfaces: Vec::new(),
        });
        Ok(Self {
            executor: executor.clone().unbind(),
            task: Mutex::new(task),
            task_size,
            error: Mutex::new(None),
        })
    }

    /// The exception to raise for the run's error `e`: Ctrl-C as it is, else
    /// the executor's exception when a labelling call failed there.
    pub(crate) fn error_for(&self, py: Python<'_>, e: PyErr) -> PyErr {
        if e.is_instance_of::<PyKeyboardInterrupt>(py) {
            return e;
        }
        self.error
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .take()
            .unwrap_or(e)
    }

    fn call(&self, py: Python<'_>, batch: Batch<'_>) -> PyResult<Vec<i8>> {
        let text = {
            let mut task = self.task.lock().unwrap_or_else(|p| p.into_inner());
            task.horizon = Some(batch.horizon);
            if let Some(t) = task.training.as_mut() {
                t.surfaces = batch
                    .surfaces
                    .iter()
                    .map(|h| Surface {
                        q_mat: h.q_mat().to_vec(),
                        q_vec: h.q_vec().to_vec(),
                        c: h.c(),
                    })
                    .collect();
            }
            task.text()?
        };
        let states = vec2(py, batch.values.to_vec(), batch.len(), batch.columns)?;
        let labels = run_task(
            self.executor.bind(py),
            text,
            &states,
            batch.horizon,
            self.task_size,
        )?;
        Ok(labels.to_vec()?)
    }
}

impl Labeller for TrainLabeller {
    fn label(&self, batch: Batch<'_>) -> Result<Vec<i8>, LearnError> {
        Python::attach(|py| self.call(py, batch)).map_err(|e| {
            let message = e.to_string();
            *self.error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
            LearnError::Labeller(message)
        })
    }
}

/// A model file's text as a model: each system loads its files from a
/// path, so the text goes through a temporary file of this process.
fn model_from_json(text: &str) -> PyResult<AnyModel> {
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let path = std::env::temp_dir().join(format!(
        "feasible-task-model-{}-{}.json",
        std::process::id(),
        COUNT.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::write(&path, text)
        .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
    let model = AnyModel::load(&path_str(&path));
    // The model is read; a file left behind would only take space.
    let _ = std::fs::remove_file(&path);
    model.map_err(py_err)
}

/// Labels one shard of states of an executor task (the worker side of
/// `executor=`; `feasible._cluster.label_shard` calls it): the task's
/// scenario parsed from its text, the shard labelled by the code a local
/// call runs, on a pool of the task's `threads` (default: every core).
#[pyfunction]
#[pyo3(name = "_label_task")]
pub(crate) fn label_task<'py>(
    py: Python<'py>,
    task: &str,
    states: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<i8>>> {
    let task: Task = serde_json::from_str(task)
        .map_err(|e| value_err(format!("task: not a feasible task ({e})")))?;
    if task.format != TASK_FORMAT {
        return Err(value_err(format!(
            "task: format {:?}, expected {TASK_FORMAT:?}",
            task.format
        )));
    }
    let version = env!("CARGO_PKG_VERSION");
    if task.version != version {
        return Err(value_err(format!(
            "task: made by feasible {}, and this worker has feasible {version}: install the same version on every worker",
            task.version
        )));
    }
    let scenario: Arc<dyn SystemScenario> = task.scenario.load().map_err(py_err)?.into();
    let names = scenario.sample_names().map_err(py_err)?;
    let (array, _, _) = states_array(states, "states", &names, false)?;
    let values = slice_of(&array, "states")?;
    // A pool of this process always: a forked worker cannot use the global
    // pool its parent may have started.
    let threads = task
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get() as u64));
    let labels = match task.training {
        Some(call) => {
            let horizon = task
                .horizon
                .ok_or_else(|| value_err("task: a training call needs its horizon"))?;
            let surfaces = call
                .surfaces
                .into_iter()
                .map(|s| Hypersurface::new(s.q_mat, s.q_vec, s.c))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| PyValueError::new_err(format!("task: surfaces: {e}")))?;
            let values = values.to_vec();
            let features = call.features;
            run_blocking(py, Some(threads), Sink::Quiet, move |_| {
                label_for_training(values, horizon, surfaces, || {
                    scenario
                        .train(features.as_deref(), 0, None, &|_, _, _| {})
                        .map(|_| ())
                })
            })?
        }
        None => {
            let model = task.model.as_deref().map(model_from_json).transpose()?;
            let horizon = task.horizon;
            run_blocking(py, Some(threads), Sink::Quiet, move |_| {
                scenario.label(values, horizon, model.as_ref())
            })?
        }
    };
    drop(array);
    Ok(PyArray1::from_vec(py, labels))
}

/// Whether Ctrl-C asked the work under way to stop (`feasible._cluster`
/// polls it while it waits on the executor's futures).
#[pyfunction]
#[pyo3(name = "_cancel_requested")]
pub(crate) fn cancel_requested() -> bool {
    super::cancel_requested()
}
