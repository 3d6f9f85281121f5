//! Python bindings of `feasible` (module `feasible._feasible`, re-exported by
//! the `feasible` package): scenarios, labels, training, evaluation, closed
//! loops, model files and the dense QP solver, with numpy arrays in and out.
//!
//! Everything goes through the library's public API ([`feasible::api`] and
//! the public items of its systems); nothing here computes a method step of
//! its own. Long calls run on a worker thread with the GIL released (on a
//! rayon pool of `threads` threads when given), and the calling thread polls
//! for Ctrl-C meanwhile: on `KeyboardInterrupt` it asks the labeller to stop
//! ([`feasible::learn::problem::request_cancel`]) and waits for the worker.
//! Library errors become Python exceptions (`ValueError` for bad input, the
//! library's message naming the field); a panic becomes `RuntimeError`.

use std::collections::HashMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use numpy::ndarray::{Array2, Array3};
use numpy::{
    IntoPyArray, PyArray1, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods,
};
use pyo3::exceptions::{
    PyFileNotFoundError, PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyTypeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList, PyTuple};

use feasible::api::{
    AppError, Event, Model as AnyModel, ModelSource, MonteCarloOptions, RunRecord, SimOptions,
    SystemScenario,
};
use feasible::core::closed_loop::ControllerKind;
use feasible::core::controller::ControlError;
use feasible::core::learned::Hypersurface;
use feasible::core::qp::{QpError, QpProblem, QpSettings, QpSolver, QpStatus};
use feasible::learn::feedback::LearnError;
use feasible::learn::labeller::{Labeller, label_for_training, with_labeller};
use feasible::learn::model::ModelError;
use feasible::learn::problem::{Region, cancel_requested, request_cancel, reset_cancel};
use feasible::systems::{BUILTIN, builtin_names, closest_builtin};

mod cluster;
use cluster::Source;

// ---------------------------------------------------------------------------
// Errors

/// The library's error as the Python exception a caller expects.
fn py_err(e: AppError) -> PyErr {
    let msg = e.to_string();
    let cancelled = matches!(
        &e,
        AppError::Control(ControlError::Cancelled)
            | AppError::Learn(LearnError::Control(ControlError::Cancelled))
    );
    if cancelled {
        return PyKeyboardInterrupt::new_err("cancelled");
    }
    match &e {
        AppError::Model(ModelError::Read { source, .. }) => {
            if source.kind() == std::io::ErrorKind::NotFound {
                PyFileNotFoundError::new_err(msg)
            } else {
                PyOSError::new_err(msg)
            }
        }
        AppError::Sim(_)
        | AppError::Run(_)
        | AppError::Io(_)
        | AppError::Control(ControlError::Qp(_))
        | AppError::Learn(LearnError::Svm(_) | LearnError::Labeller(_) | LearnError::Probed)
        | AppError::Learn(LearnError::Control(ControlError::Qp(_))) => PyRuntimeError::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

fn value_err(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// A non-negative integer argument, with a `ValueError` naming it otherwise.
fn arg_u64(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<u64> {
    if obj.is_instance_of::<PyBool>() {
        return Err(value_err(format!("{name} must be an integer, got a bool")));
    }
    obj.extract::<u64>().map_err(|_| {
        let shown = obj
            .repr()
            .map(|r| r.to_string())
            .unwrap_or_else(|_| "?".into());
        value_err(format!(
            "{name} must be a non-negative integer (at most 2**64 - 1), got {shown}"
        ))
    })
}

/// The ``controller`` argument: ``"default"``, ``"paper"`` or ``None`` (the scenario's).
fn controller_arg(name: Option<String>) -> PyResult<Option<ControllerKind>> {
    name.map(|n| {
        ControllerKind::from_name(&n).ok_or_else(|| {
            value_err(format!(
                "controller must be \"default\" or \"paper\", got {n:?}"
            ))
        })
    })
    .transpose()
}

fn opt_u64(obj: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<u64>> {
    match obj {
        None => Ok(None),
        Some(o) if o.is_none() => Ok(None),
        Some(o) => arg_u64(o, name).map(Some),
    }
}

/// The `horizon` argument (`None`: the scenario's), with the library's check.
fn horizon_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<usize>> {
    let horizon = opt_u64(obj, "horizon")?.map(|h| usize::try_from(h).unwrap_or(usize::MAX));
    feasible::api::check_horizon(horizon).map_err(py_err)?;
    Ok(horizon)
}

// ---------------------------------------------------------------------------
// Work off the GIL, interruptible

enum Msg<T> {
    Progress(String, usize, usize),
    Done(std::thread::Result<T>),
}

/// The rayon pool of `threads` threads (cached per process; `None`: the global pool).
///
/// Cached per process id: a process forked from this one (a
/// `ProcessPoolExecutor` worker) inherits the cache but not the pools'
/// threads, and builds its own.
fn pool_for(threads: Option<u64>) -> PyResult<Option<Arc<rayon::ThreadPool>>> {
    let Some(n) = threads else { return Ok(None) };
    check_threads(n)?;
    type Pools = HashMap<(u32, u64), Arc<rayon::ThreadPool>>;
    static POOLS: Mutex<Option<Pools>> = Mutex::new(None);
    let key = (std::process::id(), n);
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    let pools = pools.get_or_insert_with(HashMap::new);
    if let Some(p) = pools.get(&key) {
        return Ok(Some(p.clone()));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n as usize)
        .thread_name(|i| format!("feasible-{i}"))
        .build()
        .map_err(|e| PyRuntimeError::new_err(format!("thread pool: {e}")))?;
    let pool = Arc::new(pool);
    pools.insert(key, pool.clone());
    Ok(Some(pool))
}

/// Rejects a thread count outside `1..=1024` (the library's check).
fn check_threads(n: u64) -> PyResult<()> {
    feasible::api::check_threads(usize::try_from(n).unwrap_or(usize::MAX)).map_err(py_err)
}

/// The `progress` argument: a flag, or anything else (`None`: quiet; a callable).
#[derive(FromPyObject)]
enum ProgressArg<'py> {
    Flag(bool),
    Other(Bound<'py, PyAny>),
}

/// Where progress of long work goes.
enum Sink<'py> {
    Quiet,
    /// Lines on `sys.stderr`, one per stage, with the elapsed time.
    Print {
        t0: Instant,
        last: String,
    },
    /// A Python callable `f(phase, done, total)`.
    Call(Bound<'py, PyAny>),
}

impl<'py> Sink<'py> {
    fn of(progress: Option<&Bound<'py, PyAny>>) -> PyResult<Self> {
        let Some(p) = progress else {
            return Ok(Self::Quiet);
        };
        if p.is_none() {
            return Ok(Self::Quiet);
        }
        if let Ok(b) = p.cast::<PyBool>() {
            return Ok(if b.is_true() {
                Self::Print {
                    t0: Instant::now(),
                    last: String::new(),
                }
            } else {
                Self::Quiet
            });
        }
        if p.is_callable() {
            return Ok(Self::Call(p.clone()));
        }
        Err(PyTypeError::new_err(
            "progress must be a bool or a callable f(phase: str, done: int, total: int)",
        ))
    }

    fn report(&mut self, py: Python<'py>, phase: &str, done: usize, total: usize) -> PyResult<()> {
        match self {
            Self::Quiet => Ok(()),
            Self::Print { t0, last } => {
                if last == phase {
                    return Ok(());
                }
                let of = if total > 0 {
                    format!(" [{}/{total}]", (done + 1).min(total))
                } else {
                    String::new()
                };
                let line = format!("[{:7.1} s]{of} {phase}\n", t0.elapsed().as_secs_f64());
                *last = phase.to_owned();
                let stderr = py.import("sys")?.getattr("stderr")?;
                if !stderr.is_none() {
                    stderr.call_method1("write", (line,))?;
                    stderr.call_method0("flush")?;
                }
                Ok(())
            }
            Self::Call(f) => f.call1((phase, done, total)).map(|_| ()),
        }
    }
}

/// Runs `work` on a worker thread (inside the pool of `threads`) with the
/// GIL released; polls for signals every 50 ms and reports progress on the
/// calling thread. On an exception there (Ctrl-C, or one raised by the
/// progress callable) it cancels the labeller, waits for the worker to stop
/// and raises that exception.
fn run_blocking<'py, T, F>(
    py: Python<'py>,
    threads: Option<u64>,
    mut sink: Sink<'py>,
    work: F,
) -> PyResult<T>
where
    T: Send,
    F: FnOnce(&(dyn Fn(&str, usize, usize) + Sync)) -> Result<T, AppError> + Send,
{
    let pool = pool_for(threads)?;
    reset_cancel();
    let (tx, rx) = mpsc::channel::<Msg<Result<T, AppError>>>();
    let rx = Mutex::new(rx);
    std::thread::scope(|scope| {
        let progress_tx = tx.clone();
        scope.spawn(move || {
            let report = move |phase: &str, done: usize, total: usize| {
                let _ = progress_tx.send(Msg::Progress(phase.to_owned(), done, total));
            };
            let result = catch_unwind(AssertUnwindSafe(|| match &pool {
                Some(p) => p.install(|| work(&report)),
                None => work(&report),
            }));
            let _ = tx.send(Msg::Done(result));
        });
        let mut pending: Option<PyErr> = None;
        let stop = |pending: &mut Option<PyErr>, e: PyErr| {
            if pending.is_none() {
                request_cancel();
                *pending = Some(e);
            }
        };
        const SIGNAL_CHECK: Duration = Duration::from_millis(50);
        let mut last_check = Instant::now();
        loop {
            let msg = py.detach(|| {
                rx.lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .recv_timeout(SIGNAL_CHECK)
            });
            // Ctrl-C is seen every 50 ms, also while progress messages come
            // faster than that.
            if pending.is_none() && last_check.elapsed() >= SIGNAL_CHECK {
                last_check = Instant::now();
                if let Err(e) = py.check_signals() {
                    stop(&mut pending, e);
                }
            }
            match msg {
                Ok(Msg::Progress(phase, done, total)) => {
                    if pending.is_none()
                        && let Err(e) = sink.report(py, &phase, done, total)
                    {
                        stop(&mut pending, e);
                    }
                }
                Ok(Msg::Done(result)) => {
                    if let Some(e) = pending {
                        reset_cancel();
                        return Err(e);
                    }
                    return match result {
                        Ok(Ok(v)) => Ok(v),
                        Ok(Err(e)) => Err(py_err(e)),
                        Err(panic) => {
                            let what = panic
                                .downcast_ref::<&str>()
                                .map(|s| (*s).to_owned())
                                .or_else(|| panic.downcast_ref::<String>().cloned())
                                .unwrap_or_else(|| "unknown panic".into());
                            Err(PyRuntimeError::new_err(format!(
                                "internal error in feasible (please report): {what}"
                            )))
                        }
                    };
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(PyRuntimeError::new_err("the worker thread vanished"));
                }
            }
        }
    })
}

// ---------------------------------------------------------------------------
// numpy in and out

/// Whether numpy says the array's data are aligned (an array that Dask
/// sends may not be: its buffer starts anywhere in a message).
fn is_aligned(a: &Bound<'_, PyAny>) -> bool {
    a.getattr("flags")
        .and_then(|f| f.getattr("aligned"))
        .and_then(|v| v.extract::<bool>())
        .unwrap_or(false)
}

/// `obj` as an aligned C-contiguous float64 array: the array itself when it
/// already is one (no copy), else numpy's conversion.
fn f64_array<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>()
        && a.is_c_contiguous()
        && is_aligned(a.as_any())
    {
        return a
            .try_readonly()
            .map_err(|e| value_err(format!("{what}: {e}")));
    }
    // numpy would turn booleans into 0/1, drop imaginary parts and unpack
    // objects: an array of another kind is refused, naming the argument.
    if let Ok(dtype) = obj.getattr("dtype")
        && let Ok(kind) = dtype.getattr("kind").and_then(|k| k.extract::<String>())
        && matches!(kind.as_str(), "b" | "c" | "O" | "U" | "S" | "V" | "M" | "m")
    {
        return Err(value_err(format!(
            "{what}: expected an array of real numbers, got dtype {dtype}"
        )));
    }
    let py = obj.py();
    let np = py.import("numpy")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", "float64")?;
    let mut converted = np
        .call_method("ascontiguousarray", (obj,), Some(&kwargs))
        .map_err(|e| value_err(format!("{what}: expected an array of numbers ({e})")))?;
    if !is_aligned(&converted) {
        converted = converted.call_method0("copy")?;
    }
    let a = converted
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|e| value_err(format!("{what}: {e}")))?;
    a.try_readonly()
        .map_err(|e| value_err(format!("{what}: {e}")))
}

fn slice_of<'a>(a: &'a PyReadonlyArrayDyn<'_, f64>, what: &str) -> PyResult<&'a [f64]> {
    a.as_slice().map_err(|e| value_err(format!("{what}: {e}")))
}

/// A `(n, k)` array of states with the columns `names`; a 1-D array of `k`
/// numbers counts as one state when `one_ok`. Returns the array, `n`, and
/// whether the input was one state.
fn states_array<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    names: &[String],
    one_ok: bool,
) -> PyResult<(PyReadonlyArrayDyn<'py, f64>, usize, bool)> {
    let a = f64_array(obj, what)?;
    let k = names.len();
    let shape = a.shape().to_vec();
    let expected = || {
        format!(
            "{what} must be a (n, {k}) array (columns {}){}; got shape {shape:?}",
            names.join(", "),
            if one_ok {
                " or one state of length {k}"
            } else {
                ""
            }
        )
        .replace("{k}", &k.to_string())
    };
    match shape.as_slice() {
        [n, c] if *c == k => Ok((a, *n, false)),
        [c] if one_ok && *c == k => Ok((a, 1, true)),
        [0] if !one_ok => Ok((a, 0, false)),
        _ => Err(value_err(expected())),
    }
}

/// A `ValueError` naming the first non-finite entry of `values`.
fn check_finite(values: &[f64], names: &[String], what: &str) -> PyResult<()> {
    let k = names.len().max(1);
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let column = names.get(i % k).map(String::as_str).unwrap_or("?");
        return Err(value_err(format!(
            "{what}: row {} column `{column}` is {}: expected a finite number",
            i / k,
            values[i]
        )));
    }
    Ok(())
}

fn vec2<'py>(
    py: Python<'py>,
    v: Vec<f64>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let a = Array2::from_shape_vec((rows, cols), v)
        .map_err(|e| PyRuntimeError::new_err(format!("shape: {e}")))?;
    Ok(a.into_pyarray(py).into_any())
}

/// A serde value as plain Python objects (dicts in field order, lists,
/// numbers, strings, None), through Python's `json` module.
fn to_py<'py, S: serde::Serialize>(py: Python<'py>, v: &S) -> PyResult<Bound<'py, PyAny>> {
    let text =
        serde_json::to_string(v).map_err(|e| PyRuntimeError::new_err(format!("serialize: {e}")))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Each of `warnings` as a Python `UserWarning`.
fn warn_all(py: Python<'_>, warnings: &[String]) -> PyResult<()> {
    let category = py.get_type::<pyo3::exceptions::PyUserWarning>();
    for w in warnings {
        let msg = std::ffi::CString::new(w.as_str())
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        PyErr::warn(py, &category, &msg, 1)?;
    }
    Ok(())
}

fn path_str(p: &std::path::Path) -> String {
    p.to_string_lossy().into_owned()
}

// ---------------------------------------------------------------------------
// Scenario

/// A scenario of any built-in system (robot, overtaking car, adaptive cruise
/// control), loaded by built-in name, from a TOML file or from TOML text.
///
/// The built-in names are in ``feasible.BUILTIN``. Unknown keys and
/// out-of-range numbers are rejected with a ``ValueError`` naming the field.
#[pyclass(frozen, module = "feasible")]
struct Scenario {
    inner: Arc<dyn SystemScenario>,
    /// Its text: what an executor task sends, for a worker to parse into
    /// the same scenario.
    source: Arc<Source>,
}

impl Scenario {
    fn load(source: Source) -> PyResult<Self> {
        let inner = source.load().map_err(py_err)?;
        Ok(Self {
            inner: inner.into(),
            source: Arc::new(source),
        })
    }

    /// The model argument: a `Model`, or the path of a model file (loaded
    /// and checked for this scenario).
    fn model_arg(&self, model: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Arc<AnyModel>>> {
        let Some(m) = model else { return Ok(None) };
        if m.is_none() {
            return Ok(None);
        }
        if let Ok(m) = m.cast::<Model>() {
            return Ok(Some(m.get().inner.clone()));
        }
        if let Ok(path) = m.extract::<PathBuf>() {
            let loaded = self.inner.load_model(&path_str(&path)).map_err(py_err)?;
            return Ok(Some(Arc::new(loaded)));
        }
        Err(PyTypeError::new_err(
            "model must be a feasible.Model, the path of a model file, or None",
        ))
    }

    fn names(&self) -> PyResult<Vec<String>> {
        self.inner.sample_names().map_err(py_err)
    }
}

#[pymethods]
impl Scenario {
    /// The built-in scenario ``name`` (one of ``feasible.BUILTIN``:
    /// ``robot-regular``, ``robot-irregular``, ``overtaking``, ``acc``).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        let Some(b) = BUILTIN.iter().find(|b| b.name == name) else {
            let hint = closest_builtin(name)
                .map(|n| format!("; did you mean `{n}`?"))
                .unwrap_or_default();
            return Err(value_err(format!(
                "unknown scenario '{name}': the built-in scenarios are {}{hint}",
                builtin_names()
            )));
        };
        // What `feasible::api::load(name)` parses, kept as text.
        Self::load(Source::Toml {
            text: b.toml.to_owned(),
            name: b.name.to_owned(),
        })
    }

    /// The scenario in the TOML file at ``path`` (its system from the
    /// top-level ``system`` key, else ``car`` with a ``[road]`` table, else
    /// ``unicycle``).
    #[staticmethod]
    fn from_file(path: PathBuf) -> PyResult<Self> {
        let name = path_str(&path);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                PyFileNotFoundError::new_err(format!("{name}: {e}"))
            } else {
                PyOSError::new_err(format!("{name}: {e}"))
            }
        })?;
        Self::load(Source::Toml { text, name })
    }

    /// The scenario in TOML ``text``; ``name`` names it in error messages.
    #[staticmethod]
    #[pyo3(signature = (text, name = "<string>"))]
    fn from_toml(text: &str, name: &str) -> PyResult<Self> {
        Self::load(Source::Toml {
            text: text.to_owned(),
            name: name.to_owned(),
        })
    }

    /// The scenario in JSON ``text`` with the fields of its TOML file (what
    /// ``feasible.System`` sends); ``name`` names it in error messages.
    #[staticmethod]
    #[pyo3(signature = (text, name = "<json>"))]
    fn from_json(text: &str, name: &str) -> PyResult<Self> {
        Self::load(Source::Json {
            text: text.to_owned(),
            name: name.to_owned(),
        })
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_owned()
    }

    /// Its system: ``"unicycle"``, ``"car"`` or ``"acc"``.
    #[getter]
    fn system(&self) -> &'static str {
        self.inner.entry().key
    }

    /// Names of the coordinates of a labelled state (the columns of
    /// ``label``'s states), e.g. ``["dx", "dy", "theta", "v"]`` for a robot,
    /// relative to the training reference point.
    #[getter]
    fn sample_names(&self) -> PyResult<Vec<String>> {
        self.names()
    }

    /// ``n`` states drawn as training draws them, from the band
    /// (``region="band"``) or the generalization band
    /// (``"generalization"``), seeded: an ``(n, len(sample_names))`` array
    /// for ``label``.
    #[pyo3(signature = (n, region = "band", seed = None))]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        n: &Bound<'py, PyAny>,
        region: &str,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let n = opt_u64(Some(n), "n")?.unwrap_or(0);
        feasible::api::check_samples(usize::try_from(n).unwrap_or(usize::MAX))
            .map_err(|e| value_err(format!("n: {e}")))?;
        let region = match region {
            "band" => Region::Band,
            "generalization" => Region::Generalization,
            other => {
                return Err(value_err(format!(
                    "region must be \"band\" or \"generalization\", got {other:?}"
                )));
            }
        };
        let seed = opt_u64(seed, "seed")?.unwrap_or(0);
        let cols = self.names()?.len();
        let scenario = self.inner.clone();
        let values = py
            .detach(move || scenario.sample(n as usize, region, seed))
            .map_err(py_err)?;
        vec2(py, values, n as usize, cols)
    }

    /// What the scenario allows but probably does not mean.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings()
    }

    /// The default label horizon of the scenario's learning problem.
    #[getter]
    fn horizon(&self) -> PyResult<usize> {
        self.inner.horizon().map_err(py_err)
    }

    /// Robot scenarios: the obstacles of the map, each a dict ``{"label",
    /// "type", "disks": [(x, y, safe_radius), ...]}`` in world coordinates;
    /// an empty list for the other systems.
    #[getter]
    fn obstacles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for o in self.inner.obstacles() {
            let d = PyDict::new(py);
            d.set_item("label", &o.label)?;
            d.set_item("type", &o.type_name)?;
            d.set_item("disks", o.disks)?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// Robot scenarios: the start state ``(x, y, theta, v)``; ``None`` for the other systems.
    #[getter]
    fn start<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyTuple>>> {
        self.inner.start().map(|s| PyTuple::new(py, s)).transpose()
    }

    /// Robot scenarios: the destination ``(x, y)``; ``None`` for the other systems.
    #[getter]
    fn destination(&self) -> Option<(f64, f64)> {
        self.inner.destination().map(|d| (d[0], d[1]))
    }

    /// Robot scenarios: the training reference point ``(x, y)`` (the origin of
    /// ``dx, dy``) and destination while labelling; ``None`` otherwise.
    #[getter]
    fn training_reference(&self) -> Option<((f64, f64), (f64, f64))> {
        self.inner
            .training_reference()
            .map(|(r, d)| ((r[0], r[1]), (d[0], d[1])))
    }

    /// The model file at ``path``, checked for this scenario (system and,
    /// for a robot, the obstacle type).
    fn load_model(&self, path: PathBuf) -> PyResult<Model> {
        let m = self.inner.load_model(&path_str(&path)).map_err(py_err)?;
        Ok(Model { inner: Arc::new(m) })
    }

    /// Labels states by QP feasibility: ``1`` feasible for ``horizon`` QPs in
    /// a row, ``-1`` infeasible within them, ``0`` not admissible (outside a
    /// barrier's sets, or ``H < 0`` of the model).
    ///
    /// ``states`` is a ``(n, k)`` float64 array whose columns are
    /// ``sample_names`` (read in place when C-contiguous). ``horizon``
    /// defaults to the scenario's. With ``model``, its learned rows are in the
    /// QP. ``threads`` sizes the rayon pool (default: all cores); the labels do
    /// not depend on it. Returns an ``int8`` array of length ``n``.
    /// Ctrl-C stops the labelling (``KeyboardInterrupt``).
    ///
    /// With ``executor`` (any object with ``submit(fn, *args)`` returning
    /// futures with ``result()``: a ``concurrent.futures`` executor, Dask's
    /// ``client.get_executor()``), the states are split into contiguous
    /// tasks of ``task_size`` states (default: ``feasible._cluster.task_states(horizon)``,
    /// 2**19 QP steps: 8,739 states at horizon 60),
    /// each sent with the scenario's text (and the model file) and labelled
    /// on a worker by the same code, and merged in order: the labels are the
    /// same. ``threads`` then sizes each task's pool on its worker (default:
    /// all its cores). Workers need the same version of ``feasible``.
    #[pyo3(signature = (states, horizon = None, model = None, threads = None, executor = None, task_size = None))]
    #[allow(clippy::too_many_arguments)]
    fn label<'py>(
        &self,
        py: Python<'py>,
        states: &Bound<'py, PyAny>,
        horizon: Option<&Bound<'py, PyAny>>,
        model: Option<&Bound<'py, PyAny>>,
        threads: Option<&Bound<'py, PyAny>>,
        executor: Option<&Bound<'py, PyAny>>,
        task_size: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<i8>>> {
        let horizon = horizon_arg(horizon)?;
        let threads = opt_u64(threads, "threads")?;
        let task_size = cluster::task_size(task_size, executor.is_some())?;
        let model = self.model_arg(model)?;
        let names = self.names()?;
        let (array, _, _) = states_array(states, "states", &names, false)?;
        let values = slice_of(&array, "states")?;
        if let Some(executor) = executor {
            if let Some(n) = threads {
                check_threads(n)?;
            }
            return cluster::label(
                self,
                executor,
                array.as_any(),
                values,
                horizon,
                model.as_deref(),
                threads,
                task_size,
            );
        }
        let scenario = self.inner.clone();
        let labels = run_blocking(py, threads, Sink::Quiet, move |_| {
            scenario.label(values, horizon, model.as_deref())
        })?;
        Ok(PyArray1::from_vec(py, labels))
    }

    /// Labels ``states`` (an ``(n, k)`` array in :attr:`sample_names` columns)
    /// with the viability oracle (docs/method.md, section 9.1) at ``horizon``
    /// (default: the scenario's): ``1`` where the plain QP stays feasible for
    /// the horizon or some control sequence holding input vertices keeps every
    /// hard row satisfiable (a witness), ``-1`` where neither, ``0`` not
    /// admissible.
    /// Returns an ``int8`` array of length ``n``; ``threads`` sizes the pool.
    #[pyo3(signature = (states, horizon = None, threads = None))]
    fn viability<'py>(
        &self,
        py: Python<'py>,
        states: &Bound<'py, PyAny>,
        horizon: Option<&Bound<'py, PyAny>>,
        threads: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<i8>>> {
        let horizon = horizon_arg(horizon)?;
        let threads = opt_u64(threads, "threads")?;
        let names = self.names()?;
        let (array, _, _) = states_array(states, "states", &names, false)?;
        let values = slice_of(&array, "states")?;
        let scenario = self.inner.clone();
        let labels = run_blocking(py, threads, Sink::Quiet, move |_| {
            scenario.viability(values, horizon)
        })?;
        Ok(PyArray1::from_vec(py, labels))
    }

    /// Feedback training (the paper's Tables I/II) from ``seed``: samples
    /// around the scenario's obstacle type, labels them, fits an SVM
    /// hypersurface ``H(z) >= 0`` and repeats until few sampled states fail.
    ///
    /// ``features`` picks the feature map: for a robot ``"paper"``/``"relative"``,
    /// ``"polar"``, ``"bearing"``, ``"oriented"``, ``"nearest"``,
    /// ``"oriented-quartic"``; for overtaking ``"paper"``/``"relative"``,
    /// ``"polar"``, ``"closing"``, ``"polar-quartic"`` (default: the
    /// scenario's ``[training] features``, else the measured best for the type).
    /// ``progress``: ``True`` prints one line per stage on ``sys.stderr``,
    /// ``False`` or ``None`` nothing, or a callable ``f(phase, done, total)``
    /// called on this thread.
    /// ``threads`` sizes the rayon pool; the model does not depend on it.
    /// The result equals ``feasible train SCENARIO --seed SEED`` byte for byte
    /// once saved. Ctrl-C stops it (``KeyboardInterrupt``).
    ///
    /// With ``executor`` (as for ``label``), every labelling call of the
    /// feedback loop (rates, top-ups, the final evaluation) is sent to the
    /// executor in tasks of ``task_size`` states with the surfaces learned so
    /// far; the sampling and the SVM fits stay here, so the model is the same
    /// file byte for byte. ``threads`` then also sizes each task's pool on
    /// its worker. An exception of a task is raised here (``RuntimeError``
    /// naming the task, the worker's exception as its cause).
    #[pyo3(
        signature = (features = None, seed = None, progress = ProgressArg::Flag(true), threads = None, executor = None, task_size = None),
        text_signature = "($self, features=None, seed=1, progress=True, threads=None, executor=None, task_size=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn train<'py>(
        &self,
        py: Python<'py>,
        features: Option<String>,
        seed: Option<&Bound<'py, PyAny>>,
        progress: ProgressArg<'py>,
        threads: Option<&Bound<'py, PyAny>>,
        executor: Option<&Bound<'py, PyAny>>,
        task_size: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Model> {
        let seed = opt_u64(seed, "seed")?.unwrap_or(1);
        let threads = opt_u64(threads, "threads")?;
        let task_size = cluster::task_size(task_size, executor.is_some())?;
        let sink = match &progress {
            ProgressArg::Flag(b) => Sink::of(Some(PyBool::new(py, *b).as_any()))?,
            ProgressArg::Other(p) => Sink::of(Some(p))?,
        };
        let labeller = executor
            .map(|ex| {
                cluster::TrainLabeller::new(self, ex, features.clone(), threads, task_size)
                    .map(Arc::new)
            })
            .transpose()?;
        let scenario = self.inner.clone();
        let shipped = labeller.clone();
        let trained = run_blocking(py, threads, sink, move |report| {
            let run = || {
                scenario
                    .train(features.as_deref(), seed, None, report)
                    .map(|t| t.model)
            };
            match shipped {
                Some(l) => with_labeller(l, run),
                None => run(),
            }
        })
        .map_err(|e| match &labeller {
            Some(l) => l.error_for(py, e),
            None => e,
        })?;
        Ok(Model {
            inner: Arc::new(trained),
        })
    }

    /// Measures ``model`` (docs/method.md, section 9): the in-band
    /// infeasibility rate on ``samples`` admissible band states (robot; drawn
    /// in batches), the generalization band, and coverage, from ``seed``
    /// (defaults as ``feasible evaluate``: 25,000 and 2). Returns a dict.
    #[pyo3(
        signature = (model, samples = None, seed = None, threads = None),
        text_signature = "($self, model, samples=25000, seed=2, threads=None)"
    )]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        model: &Bound<'py, PyAny>,
        samples: Option<&Bound<'py, PyAny>>,
        seed: Option<&Bound<'py, PyAny>>,
        threads: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let samples = opt_u64(samples, "samples")?.unwrap_or(25_000);
        feasible::api::check_samples(usize::try_from(samples).unwrap_or(usize::MAX))
            .map_err(py_err)?;
        let seed = opt_u64(seed, "seed")?.unwrap_or(2);
        let threads = opt_u64(threads, "threads")?;
        let model = self
            .model_arg(Some(model))?
            .ok_or_else(|| PyTypeError::new_err("model must be a feasible.Model or a path"))?;
        let scenario = self.inner.clone();
        let e = run_blocking(py, threads, Sink::Quiet, move |_| {
            scenario.evaluate(&model, samples as usize, seed)
        })?;
        to_py(py, &e)
    }

    /// One closed-loop run until ``t_f`` or the first infeasible QP, with the
    /// learned rows of ``model`` if given. Robot options: ``destination``
    /// ``(x, y)`` (default: the scenario's), sensor ``seed``,
    /// ``relax_bounds`` (drop the control box), ``detour_clearance`` (m; 0
    /// turns it off; default: the scenario's), ``all_cases`` (every test case
    /// of the scenario, ``feasible simulate --all-destinations``). Returns a
    /// ``Trajectory`` (its ``csv`` equals ``feasible simulate``'s
    /// ``trajectory.csv``), or with ``all_cases`` a dict case name ->
    /// ``Trajectory``. With ``out``, writes the files ``feasible simulate
    /// --out OUT`` writes (CSVs, ``summary.json``, figures, ``outcomes.csv``).
    /// ``controller``: ``"default"`` (our closed loop) or ``"paper"`` (the
    /// paper's, one QP per step); default: the scenario's ``[closed_loop]
    /// controller``.
    #[pyo3(
        signature = (model = None, destination = None, seed = None, relax_bounds = false, detour_clearance = None, all_cases = false, out = None, controller = None),
        text_signature = "($self, model=None, destination=None, seed=0, relax_bounds=False, detour_clearance=None, all_cases=False, out=None, controller=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        model: Option<&Bound<'py, PyAny>>,
        destination: Option<(f64, f64)>,
        seed: Option<&Bound<'py, PyAny>>,
        relax_bounds: bool,
        detour_clearance: Option<f64>,
        all_cases: bool,
        out: Option<PathBuf>,
        controller: Option<String>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let controller = controller_arg(controller)?;
        let seed = opt_u64(seed, "seed")?;
        let model = self.model_arg(model)?;
        if self.inner.takes_run_options() {
            if let Some((x, y)) = destination
                && !(x.is_finite() && y.is_finite())
            {
                return Err(value_err(format!(
                    "destination must be two finite numbers, got ({x}, {y})"
                )));
            }
        } else if destination.is_some()
            || seed.is_some()
            || relax_bounds
            || detour_clearance.is_some()
            || all_cases
        {
            return Err(value_err(format!(
                "destination, seed, relax_bounds, detour_clearance and all_cases apply to robot scenarios, not to `{}`",
                self.inner.name()
            )));
        }
        let opts = SimOptions {
            destination: destination.map(|(x, y)| [x, y]),
            seed: seed.unwrap_or(0),
            relax_bounds,
            detour_clearance,
            all_cases,
            controller,
        };
        let scenario = self.inner.clone();
        if !all_cases && out.is_none() {
            let record = run_blocking(py, None, Sink::Quiet, move |_| {
                scenario.simulate(model.as_deref(), &opts)
            })?;
            return Ok(Py::new(py, Trajectory::new(py, record)?)?
                .into_bound(py)
                .into_any());
        }
        let report = run_blocking(py, None, Sink::Quiet, move |_| {
            scenario.simulate_to(model.as_deref(), &opts, out.as_deref())
        })?;
        warn_all(py, &report.warnings)?;
        if !all_cases {
            let (_, record) = report
                .runs
                .into_iter()
                .next()
                .ok_or_else(|| PyRuntimeError::new_err("no run"))?;
            return Ok(Py::new(py, Trajectory::new(py, record)?)?
                .into_bound(py)
                .into_any());
        }
        let cases = PyDict::new(py);
        for (name, record) in report.runs {
            cases.set_item(name, Py::new(py, Trajectory::new(py, record)?)?)?;
        }
        Ok(cases.into_any())
    }

    /// The random-map study of ``feasible montecarlo`` (robot scenarios):
    /// the plain QP, learned constraints (``constraints``: model files or
    /// ``Model``s, one controller each; a list of them for one controller with
    /// a model per type; default: each type's constraint trained in-process),
    /// the braking-distance CBF and tuned gains, on ``episodes`` random maps
    /// from ``seed``, every controller built from the scenario's closed loop
    /// as ``simulate`` builds it. With ``out``, writes ``episodes.csv``,
    /// ``montecarlo.svg`` and the episodes of ``export_episodes`` as scenario
    /// files. Returns a dict ``{"controllers": [...], "table": str}`` (the
    /// JSON and the table of the command line). ``progress`` as for ``train``.
    /// ``controller``: the closed loop of every compared controller, as for
    /// ``simulate``.
    #[pyo3(
        signature = (constraints = None, episodes = None, seed = None, mix = None, out = None, export_episodes = None, braking_gain = 1.0, grid_samples = None, progress = ProgressArg::Flag(false), threads = None, controller = None),
        text_signature = "($self, constraints=None, episodes=1000, seed=1, mix=None, out=None, export_episodes=None, braking_gain=1.0, grid_samples=10000, progress=False, threads=None, controller=None)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn montecarlo<'py>(
        &self,
        py: Python<'py>,
        constraints: Option<&Bound<'py, PyList>>,
        episodes: Option<&Bound<'py, PyAny>>,
        seed: Option<&Bound<'py, PyAny>>,
        mix: Option<String>,
        out: Option<PathBuf>,
        export_episodes: Option<Vec<usize>>,
        braking_gain: f64,
        grid_samples: Option<&Bound<'py, PyAny>>,
        progress: ProgressArg<'py>,
        threads: Option<&Bound<'py, PyAny>>,
        controller: Option<String>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let controller = controller_arg(controller)?;
        let mut groups = Vec::new();
        for item in constraints.into_iter().flatten() {
            let members: Vec<Bound<'py, PyAny>> = match item.cast::<PyList>() {
                Ok(list) => list.iter().collect(),
                Err(_) => vec![item],
            };
            let mut group = Vec::new();
            for m in members {
                if let Ok(model) = m.cast::<Model>() {
                    let model = model.borrow().inner.clone();
                    group.push(ModelSource::Loaded {
                        name: format!("Model of {}", model.scenario()),
                        model: (*model).clone(),
                    });
                    continue;
                }
                let path: PathBuf = m.extract().map_err(|_| {
                    PyTypeError::new_err(
                        "constraints must be Models or model file paths, or lists of them",
                    )
                })?;
                group.push(ModelSource::File(path_str(&path)));
            }
            groups.push(group);
        }
        let opts = MonteCarloOptions {
            constraints: groups,
            export_episodes: export_episodes.unwrap_or_default(),
            mix,
            episodes: opt_u64(episodes, "episodes")?.unwrap_or(1000) as usize,
            seed: opt_u64(seed, "seed")?.unwrap_or(1),
            out,
            braking_gain,
            grid_samples: opt_u64(grid_samples, "grid_samples")?.unwrap_or(10_000) as usize,
            quiet: true,
            controller,
        };
        let threads = opt_u64(threads, "threads")?;
        let sink = match &progress {
            ProgressArg::Flag(b) => Sink::of(Some(PyBool::new(py, *b).as_any()))?,
            ProgressArg::Other(p) => Sink::of(Some(p))?,
        };
        let scenario = self.inner.clone();
        let (report, warnings) = run_blocking(py, threads, sink, move |report| {
            let warnings = Mutex::new(Vec::new());
            let events = |e: Event<'_>| match e {
                Event::Stage {
                    phase, done, total, ..
                } => report(phase, done, total),
                Event::Count { what, done, total } => report(what, done, total),
                Event::Warning(w) => warnings
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(w.to_owned()),
                Event::Finished(_) | Event::Message(_) => {}
            };
            let r = scenario.montecarlo(&opts, &events)?;
            Ok((r, warnings.into_inner().unwrap_or_else(|e| e.into_inner())))
        })?;
        warn_all(py, &warnings)?;
        let d = PyDict::new(py);
        d.set_item("controllers", to_py(py, &report.controllers)?)?;
        d.set_item("table", report.text)?;
        Ok(d.into_any())
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, system={:?})",
            self.inner.name(),
            self.inner.entry().key
        )
    }
}

// ---------------------------------------------------------------------------
// Model

/// A trained model (the ``feasible train`` file, ``feasible-model/1``) of
/// any system: its hypersurfaces ``H(z) = zᵀQz + qᵀz + c``, features,
/// training table and evaluation.
#[pyclass(frozen, module = "feasible")]
struct Model {
    inner: Arc<AnyModel>,
}

impl Model {
    fn mismatch(&self, scenario: &dyn SystemScenario) -> PyErr {
        value_err(format!(
            "the model is {}; scenario `{}` is a {} scenario",
            self.inner.kind(),
            scenario.name(),
            scenario.entry().key
        ))
    }

    /// `scenario`, checked to be of the model's system.
    fn check<'a>(&self, scenario: &'a Scenario) -> PyResult<&'a dyn SystemScenario> {
        let s = &*scenario.inner;
        if s.entry().key != self.inner.system() {
            return Err(self.mismatch(s));
        }
        Ok(s)
    }
}

#[pymethods]
impl Model {
    /// The model file at ``path``, of any system (robot, overtaking, ACC);
    /// a scenario checks that it fits when it is used.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        AnyModel::load(&path_str(&path))
            .map(|m| Self { inner: Arc::new(m) })
            .map_err(py_err)
    }

    /// Writes the model file (pretty JSON, the bytes ``feasible train`` writes), atomically.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.inner.save(&path).map_err(|e| match e {
            AppError::Input(msg) => PyOSError::new_err(msg),
            other => py_err(other),
        })
    }

    /// The model file as JSON text.
    fn to_json(&self) -> PyResult<String> {
        self.inner.to_json().map_err(|e| py_err(e.into()))
    }

    /// ``"robot"``, ``"car"`` or ``"acc"``.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.tag()
    }

    /// Feature names, in the order of ``z``.
    #[getter]
    fn features(&self) -> Vec<String> {
        self.inner.features().to_vec()
    }

    /// Label horizon it was trained at.
    #[getter]
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }

    /// The scenario it was trained on.
    #[getter]
    fn scenario(&self) -> String {
        self.inner.scenario().to_owned()
    }

    /// The training seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed()
    }

    /// The training table: one dict per iteration (``iteration``,
    /// ``infeasibility_rate``, ``admissible``, ``sampled``, ``infeasible``,
    /// ``accuracy``, ``train``, ``accuracy_samples``, ``support_vectors``).
    #[getter]
    fn table<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner.table())
    }

    /// The final evaluation (dict).
    #[getter]
    fn evaluation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, self.inner.evaluation())
    }

    /// The learning settings it was trained with (dict).
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, self.inner.settings())
    }

    /// The hypersurfaces whose rows the QP uses, each as ``(Q, q, c)``:
    /// ``Q`` a ``(D, D)`` array as stored, ``q`` a ``(D,)`` array, ``c`` a
    /// float, with ``H(z) = zᵀQz + qᵀz + c``.
    #[getter]
    fn quadratic<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for h in self.inner.hypersurfaces() {
            let d = h.dim();
            let q_mat: Vec<f64> = h.q_mat().iter().flatten().copied().collect();
            let item = PyTuple::new(
                py,
                [
                    vec2(py, q_mat, d, d)?,
                    PyArray1::from_vec(py, h.q_vec().to_vec()).into_any(),
                    h.c().into_pyobject(py)?.into_any(),
                ],
            )?;
            list.append(item)?;
        }
        Ok(list)
    }

    /// ``H`` at feature vectors ``z`` (shape ``(n, D)``, or ``(D,)`` for one):
    /// the minimum over the surfaces (admissible where ``>= 0``), or every
    /// surface's with ``per_surface=True`` (shape ``(n, S)``). With
    /// ``scenario``, ``z`` holds states in the scenario's ``sample_names``
    /// coordinates instead, and their features are computed first.
    #[pyo3(signature = (z, scenario = None, per_surface = false))]
    fn h<'py>(
        &self,
        py: Python<'py>,
        z: &Bound<'py, PyAny>,
        scenario: Option<&Bound<'py, Scenario>>,
        per_surface: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let surfaces = self.inner.hypersurfaces();
        let d = self.inner.features().len();
        let (array, n, one, what, names);
        let features: Vec<f64>;
        match scenario {
            None => {
                names = self.inner.features().to_vec();
                what = "z";
                (array, n, one) = states_array(z, what, &names, true)?;
                let values = slice_of(&array, what)?;
                check_finite(values, &names, what)?;
                features = values.to_vec();
            }
            Some(sc) => {
                let sc = sc.get();
                names = sc.names()?;
                what = "states";
                (array, n, one) = states_array(z, what, &names, true)?;
                let values = slice_of(&array, what)?;
                check_finite(values, &names, what)?;
                features = self
                    .check(sc)?
                    .model_features(&self.inner, values)
                    .map_err(py_err)?;
                if features.len() != n * d {
                    return Err(value_err(format!(
                        "the scenario's features have {} entries per state; the model has {d}",
                        features.len() / n.max(1)
                    )));
                }
            }
        }
        let s_count = surfaces.len();
        let values = py.detach(|| {
            let mut out = Vec::with_capacity(n * if per_surface { s_count } else { 1 });
            for zi in features.chunks_exact(d.max(1)).take(n) {
                if per_surface {
                    out.extend(surfaces.iter().map(|h| h.value(zi)));
                } else {
                    out.push(
                        surfaces
                            .iter()
                            .map(|h| h.value(zi))
                            .fold(f64::INFINITY, f64::min),
                    );
                }
            }
            out
        });
        drop(array);
        match (one, per_surface) {
            (true, false) => Ok(values[0].into_pyobject(py)?.into_any()),
            (true, true) => Ok(PyArray1::from_vec(py, values).into_any()),
            (false, false) => Ok(PyArray1::from_vec(py, values).into_any()),
            (false, true) => vec2(py, values, n, s_count),
        }
    }

    /// The learned CBF rows ``a · u + c >= 0`` at ``state`` in ``scenario``:
    /// one row per surface, ``dH/dz · (∂z/∂x (f + g u)) + pH H``. ``state``
    /// is in the scenario's ``sample_names`` coordinates (for a robot,
    /// ``(dx, dy, theta, v)`` relative to the model's reference point, where
    /// the obstacle type is placed); shape ``(k,)`` gives ``a`` of shape
    /// ``(S, M)`` and ``c`` of shape ``(S,)``, shape ``(n, k)`` gives
    /// ``(n, S, M)`` and ``(n, S)``.
    fn row<'py>(
        &self,
        py: Python<'py>,
        state: &Bound<'py, PyAny>,
        scenario: &Bound<'py, Scenario>,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let sc = scenario.get();
        let names = sc.names()?;
        let (array, n, one) = states_array(state, "state", &names, true)?;
        let values = slice_of(&array, "state")?;
        check_finite(values, &names, "state")?;
        let surfaces = self.inner.hypersurfaces();
        let (a, c, m) = self
            .check(sc)?
            .learned_rows(&self.inner, values)
            .map_err(py_err)?;
        drop(array);
        let s_count = surfaces.len();
        if one {
            Ok((
                vec2(py, a, s_count, m)?,
                PyArray1::from_vec(py, c).into_any(),
            ))
        } else {
            let a = Array3::from_shape_vec((n, s_count, m), a)
                .map_err(|e| PyRuntimeError::new_err(format!("shape: {e}")))?;
            Ok((a.into_pyarray(py).into_any(), vec2(py, c, n, s_count)?))
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(kind={:?}, scenario={:?}, features={:?}, surfaces={}, horizon={})",
            self.kind(),
            self.scenario(),
            self.inner.features(),
            self.inner.hypersurfaces().len(),
            self.inner.horizon()
        )
    }
}

// ---------------------------------------------------------------------------
// Trajectory

/// One closed-loop run as numpy columns: ``t`` ``(n,)``, ``states``
/// ``(n, N)``, ``controls`` ``(n, M)`` (NaN where none was applied: the
/// infeasible row and the last row), ``status`` (``"ok"`` per row with a
/// control, the last row the outcome), with the outcome, the one-line
/// summary, the minimum clearance, the time of the first infeasible QP and
/// the rows that blocked it, and the CSV text ``feasible simulate`` writes.
#[pyclass(frozen, module = "feasible")]
struct Trajectory {
    /// Time of each row (s).
    #[pyo3(get)]
    t: Py<PyAny>,
    /// States, shape ``(n, N)``; columns ``state_names``.
    #[pyo3(get)]
    states: Py<PyAny>,
    /// Controls, shape ``(n, M)``; columns ``control_names``; NaN where none.
    #[pyo3(get)]
    controls: Py<PyAny>,
    /// Row status: ``"ok"`` with a control; the last row carries the outcome.
    #[pyo3(get)]
    status: Py<PyAny>,
    /// Names of the state columns.
    #[pyo3(get)]
    state_names: Vec<String>,
    /// Names of the control columns.
    #[pyo3(get)]
    control_names: Vec<String>,
    /// How the run ended: ``arrived``, ``infeasible``, ``stalled``, ``timed_out`` or ``completed``.
    #[pyo3(get)]
    outcome: String,
    /// The one-line summary ``feasible simulate`` prints.
    #[pyo3(get)]
    summary: String,
    /// Minimum clearance over the run (m; negative inside an unsafe set).
    #[pyo3(get)]
    min_clearance: f64,
    /// Time of the first infeasible QP, or ``None``.
    #[pyo3(get)]
    infeasible_at: Option<f64>,
    /// Rows of the Farkas certificate at the infeasible QP (``kind[index]``).
    #[pyo3(get)]
    blocking: Vec<String>,
    /// The trajectory as CSV (``trajectory.csv`` of ``feasible simulate``).
    #[pyo3(get)]
    csv: String,
    /// The facts of the run (``summary.json``), a dict.
    #[pyo3(get)]
    facts: Py<PyAny>,
}

impl Trajectory {
    fn new(py: Python<'_>, r: RunRecord) -> PyResult<Self> {
        let n = r.t.len();
        let (sn, cn) = (r.state_names.len(), r.control_names.len());
        let status = PyList::new(py, r.status.iter().copied())?;
        let status = py
            .import("numpy")?
            .call_method1("array", (status,))?
            .unbind();
        Ok(Self {
            t: PyArray1::from_vec(py, r.t).into_any().unbind(),
            states: vec2(py, r.states, n, sn)?.unbind(),
            controls: vec2(py, r.controls, n, cn)?.unbind(),
            status,
            state_names: r.state_names,
            control_names: r.control_names,
            outcome: r.outcome.name().to_owned(),
            summary: r.summary,
            min_clearance: r.min_clearance,
            infeasible_at: r.infeasible_at,
            blocking: r.blocking,
            csv: r.csv,
            facts: to_py(py, &r.facts)?.unbind(),
        })
    }
}

#[pymethods]
impl Trajectory {
    /// Number of rows.
    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        self.t.bind(py).len()
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        Ok(format!(
            "Trajectory(rows={}, outcome={:?}, min_clearance={:.4})",
            self.__len__(py)?,
            self.outcome,
            self.min_clearance
        ))
    }
}

// ---------------------------------------------------------------------------
// QP

/// The answer of ``qp_solve``: ``status`` ``"solved"`` (``x``, ``objective``,
/// ``multipliers`` with ``P x + q = Aᵀ multipliers``, ``active_set``) or
/// ``"infeasible"`` (``certificate``: Farkas multipliers ``y >= 0`` with
/// ``Aᵀy ≈ 0`` and ``bᵀy > 0``; ``x`` and ``multipliers`` are ``None``).
#[pyclass(frozen, module = "feasible")]
struct QpResult {
    /// ``"solved"`` or ``"infeasible"``.
    #[pyo3(get)]
    status: &'static str,
    /// The optimum, shape ``(n,)`` (``None`` when infeasible).
    #[pyo3(get)]
    x: Option<Py<PyAny>>,
    /// ``½xᵀPx + qᵀx`` at ``x`` (``inf`` when infeasible).
    #[pyo3(get)]
    objective: f64,
    /// Lagrange multipliers ``λ >= 0`` of the rows, shape ``(m,)`` (``None`` when infeasible).
    #[pyo3(get)]
    multipliers: Option<Py<PyAny>>,
    /// Indices of the active rows, ascending.
    #[pyo3(get)]
    active_set: Vec<usize>,
    /// The Farkas certificate, shape ``(m,)`` (``None`` when solved).
    #[pyo3(get)]
    certificate: Option<Py<PyAny>>,
    /// Goldfarb–Idnani steps taken.
    #[pyo3(get)]
    iterations: usize,
}

#[pymethods]
impl QpResult {
    /// ``True`` when solved.
    #[getter]
    fn feasible(&self) -> bool {
        self.status == "solved"
    }

    fn __repr__(&self) -> String {
        format!(
            "QpResult(status={:?}, objective={}, iterations={})",
            self.status, self.objective, self.iterations
        )
    }
}

/// Solves the small dense strictly convex QP
/// ``minimize ½ xᵀ P x + qᵀ x  subject to  A x >= b`` exactly (the
/// library's Goldfarb–Idnani dual active-set solver, the one every CBF–QP
/// step uses). ``P``: ``(n, n)`` symmetric positive definite, or ``(n,)`` for
/// a diagonal; ``q``: ``(n,)``; ``A``: ``(m, n)``; ``b``: ``(m,)``.
/// Infeasibility is an answer (``status == "infeasible"`` with a Farkas
/// certificate), not an exception; bad input raises ``ValueError``.
#[pyfunction]
#[pyo3(name = "qp_solve", signature = (P, q, A, b, *, feasibility_tol = None))]
#[allow(non_snake_case)]
fn qp_solve<'py>(
    py: Python<'py>,
    P: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    A: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    feasibility_tol: Option<f64>,
) -> PyResult<QpResult> {
    let (pa, qa, aa, ba) = (
        f64_array(P, "P")?,
        f64_array(q, "q")?,
        f64_array(A, "A")?,
        f64_array(b, "b")?,
    );
    let (qs, bs) = (qa.shape().to_vec(), ba.shape().to_vec());
    let n = match qs.as_slice() {
        [n] if *n > 0 => *n,
        _ => {
            return Err(value_err(format!(
                "q must be a 1-D array of n >= 1 numbers; got shape {qs:?}"
            )));
        }
    };
    let m = match bs.as_slice() {
        [m] => *m,
        _ => {
            return Err(value_err(format!(
                "b must be a 1-D array of m numbers; got shape {bs:?}"
            )));
        }
    };
    let ashape = aa.shape().to_vec();
    let a_ok = match ashape.as_slice() {
        [r, c] => *r == m && *c == n,
        [0] => m == 0,
        [c] => m == 1 && *c == n,
        _ => false,
    };
    if !a_ok {
        return Err(value_err(format!(
            "A must be an (m, n) = ({m}, {n}) array (m from b, n from q); got shape {ashape:?}"
        )));
    }
    let pshape = pa.shape().to_vec();
    let diagonal = match pshape.as_slice() {
        [r, c] if *r == n && *c == n => false,
        [d] if *d == n => true,
        _ => {
            return Err(value_err(format!(
                "P must be an (n, n) = ({n}, {n}) array or its diagonal of {n} numbers; got shape {pshape:?}"
            )));
        }
    };
    let (p, qv, a, bv) = (
        slice_of(&pa, "P")?,
        slice_of(&qa, "q")?,
        slice_of(&aa, "A")?,
        slice_of(&ba, "b")?,
    );
    if !diagonal {
        let scale = p.iter().fold(1.0f64, |s, v| s.max(v.abs()));
        for i in 0..n {
            for j in 0..i {
                let (x, y) = (p[i * n + j], p[j * n + i]);
                if (x - y).abs() > 1e-12 * scale {
                    return Err(value_err(format!(
                        "P must be symmetric: P[{i}, {j}] = {x} but P[{j}, {i}] = {y}"
                    )));
                }
            }
        }
    }
    let mut settings = QpSettings::default();
    if let Some(t) = feasibility_tol {
        settings.feasibility_tol = t;
    }
    let mut solver = QpSolver::with_settings(n, m, settings);
    let problem = if diagonal {
        QpProblem::diagonal(p, qv, a, bv)
    } else {
        QpProblem::dense(p, qv, a, bv)
    };
    let status = solver.solve(&problem).map_err(|e: QpError| {
        let msg = e.to_string().replace("`p`", "`P`").replace("`a`", "`A`");
        value_err(format!("qp_solve: {msg}"))
    })?;
    let arr = |v: &[f64]| PyArray1::from_vec(py, v.to_vec()).into_any().unbind();
    Ok(match status {
        QpStatus::Solved => QpResult {
            status: "solved",
            x: Some(arr(solver.x())),
            objective: solver.objective(),
            multipliers: Some(arr(solver.multipliers())),
            active_set: solver.active_set().to_vec(),
            certificate: None,
            iterations: solver.iterations(),
        },
        QpStatus::Infeasible => QpResult {
            status: "infeasible",
            x: None,
            objective: f64::INFINITY,
            multipliers: None,
            active_set: Vec::new(),
            certificate: solver.infeasibility_certificate().map(arr),
            iterations: solver.iterations(),
        },
    })
}

// ---------------------------------------------------------------------------
// Module

/// Native part of the ``feasible`` package; import ``feasible`` instead.
#[pymodule]
fn _feasible(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Scenario>()?;
    m.add_class::<Model>()?;
    m.add_class::<Trajectory>()?;
    m.add_class::<QpResult>()?;
    m.add_function(wrap_pyfunction!(qp_solve, m)?)?;
    m.add_function(wrap_pyfunction!(cluster::label_task, m)?)?;
    m.add_function(wrap_pyfunction!(cluster::cancel_requested, m)?)?;
    m.add(
        "BUILTIN",
        PyTuple::new(m.py(), BUILTIN.iter().map(|b| b.name))?,
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
