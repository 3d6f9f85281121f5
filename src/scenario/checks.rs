//! The checks of numbers every path applies alike (command line, Python,
//! scenario files): counts in range, finite states, thread pools.

use super::*;

/// The most random episodes of `montecarlo` (each keeps its map and its
/// outcomes in memory until the summaries are made).
pub const MAX_EPISODES: usize = 1_000_000;
/// The largest sample count per band of `evaluate` (the learning settings' limit).
pub use crate::learn::settings::MAX_SAMPLES;
/// The most steps `t_f / dt` of a scenario's run.
pub const MAX_STEPS: f64 = 1e7;
/// The largest worker-thread count.
pub const MAX_THREADS: usize = 1024;

/// Rejects a count outside `1..=max`; the message names `what`.
fn check_count(what: &str, value: usize, max: usize) -> Result<(), AppError> {
    if (1..=max).contains(&value) {
        Ok(())
    } else {
        Err(AppError::Input(format!(
            "{what} must be in 1..={max}, got {value}"
        )))
    }
}

/// Rejects a label horizon outside `1..=`[`crate::learn::problem::MAX_HORIZON`].
pub fn check_horizon(horizon: Option<usize>) -> Result<(), AppError> {
    horizon.map_or(Ok(()), |h| {
        check_count("horizon", h, crate::learn::problem::MAX_HORIZON)
    })
}

/// Rejects a sample count outside `1..=`[`MAX_SAMPLES`].
pub fn check_samples(samples: usize) -> Result<(), AppError> {
    check_count("samples", samples, MAX_SAMPLES)
}

/// Rejects a worker-thread count outside `1..=`[`MAX_THREADS`].
pub fn check_threads(threads: usize) -> Result<(), AppError> {
    check_count("threads", threads, MAX_THREADS)
}

/// A rayon pool of `threads` workers (`None`: one per core), checked.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, AppError> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        check_threads(n)?;
        builder = builder.num_threads(n);
    }
    builder
        .build()
        .map_err(|e| AppError::Input(format!("cannot start {threads:?} worker threads: {e}")))
}

/// A command-line parser of a whole number checked by `check`, for
/// `--horizon`, `--samples` and `--threads` (the message names the flag).
fn parse_checked(s: &str, check: fn(usize) -> Result<(), AppError>) -> Result<usize, String> {
    let n: usize = s
        .trim()
        .parse()
        .map_err(|_| format!("expected a whole number, got `{s}`"))?;
    check(n).map_err(|e| e.to_string())?;
    Ok(n)
}

/// Parses `--horizon` ([`check_horizon`]).
pub fn parse_horizon(s: &str) -> Result<usize, String> {
    parse_checked(s, |h| check_horizon(Some(h)))
}

/// Parses `--samples` ([`check_samples`]).
pub fn parse_samples(s: &str) -> Result<usize, String> {
    parse_checked(s, check_samples)
}

/// Parses `--threads` ([`check_threads`]).
pub fn parse_threads(s: &str) -> Result<usize, String> {
    parse_checked(s, check_threads)
}

/// Checks states before they are labelled: `values` (row-major) make rows
/// of the columns `names`, each a finite number of magnitude at most
/// [`MAX_MAGNITUDE`]; the error names the state and column.
pub fn check_states(names: &[String], values: &[f64]) -> Result<(), AppError> {
    let k = names.len();
    if !values.len().is_multiple_of(k) {
        return Err(AppError::Input(format!(
            "{} numbers do not make rows of {k} ({})",
            values.len(),
            names.join(", ")
        )));
    }
    let max = MAX_MAGNITUDE;
    if let Some(i) = values
        .iter()
        .position(|v| !(v.is_finite() && v.abs() <= max))
    {
        return Err(AppError::Input(format!(
            "state {} column `{}` is {:?}: expected a finite number of magnitude at most {max:e}",
            i / k,
            names[i % k],
            values[i]
        )));
    }
    Ok(())
}

/// Errors loading or validating a scenario.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// Neither a built-in name nor a readable file.
    #[error(
        "unknown scenario '{name}': not a built-in ({builtins}) and not a readable file ({reason}){suggestion}"
    )]
    Unknown {
        /// What was asked for.
        name: String,
        /// The built-in names.
        builtins: String,
        /// Why the file could not be read.
        reason: String,
        /// "; did you mean ...?" or empty.
        suggestion: String,
    },
    /// TOML syntax or schema error (the message carries the line and column).
    #[error("{source_name}: {message}")]
    Parse {
        /// File or built-in name.
        source_name: String,
        /// The parser's message.
        message: String,
    },
    /// A value is out of range.
    #[error("{source_name}: field `{field}` = {value}: {expected}")]
    Invalid {
        /// File or built-in name.
        source_name: String,
        /// Dotted field path.
        field: String,
        /// The offending value, printed.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// An expression does not compile (the message names the field and the column).
    #[error("{source_name}: {message}")]
    Expression {
        /// File or built-in name.
        source_name: String,
        /// The compiler's message.
        message: String,
    },
    /// The scenario is for another system than the command expects.
    #[error("{source_name} is a {found} scenario; expected a {expected} scenario")]
    WrongSystem {
        /// File or built-in name.
        source_name: String,
        /// Its system.
        found: &'static str,
        /// The system expected.
        expected: &'static str,
    },
}

impl From<ScenarioError> for crate::paper::ReportError {
    fn from(e: ScenarioError) -> Self {
        crate::paper::ReportError::System(Box::new(e))
    }
}

/// Checks on the numbers of a scenario, naming the field and the source in
/// errors: the generic [`Fields`] checks (through `Deref`) and the ones of
/// scenarios.
pub struct Checker<'a> {
    /// File or built-in name.
    pub source_name: &'a str,
    fields: Fields<'a, ScenarioError>,
}

pub use crate::core::check::{Fields, MAX_MAGNITUDE};

/// The checks of the scenario `source_name` (file or built-in name).
pub fn checker(source_name: &str) -> Checker<'_> {
    Checker {
        source_name,
        fields: Fields::new(move |field, value, expected| ScenarioError::Invalid {
            source_name: source_name.to_owned(),
            field: field.to_owned(),
            value,
            expected: expected.to_owned(),
        }),
    }
}

impl<'a> std::ops::Deref for Checker<'a> {
    type Target = Fields<'a, ScenarioError>;
    fn deref(&self) -> &Self::Target {
        &self.fields
    }
}

impl Checker<'_> {
    /// The learning settings `s` of the table `table` (`training.learning`):
    /// their own checks, each error naming the field under `table`.
    pub fn learn_settings(&self, table: &str, s: &LearnSettings) -> Result<(), ScenarioError> {
        s.validate().map_err(|e| match e {
            LearnError::Settings {
                field,
                value,
                expected,
            } => self.invalid(&format!("{table}.{field}"), value, &expected),
            LearnError::Svm(e) => self.invalid(
                &format!("{table}.svm_c/k1/k2/negative_weight"),
                e,
                "valid SVM parameters",
            ),
            other => self.invalid(table, other, "valid learning settings"),
        })
    }

    /// At most [`MAX_STEPS`] steps of `dt` until `t_f` (both already checked
    /// positive or zero): a run stores every step, so more would exhaust memory.
    pub fn steps(&self, dt: f64, t_f: f64) -> Result<(), ScenarioError> {
        self.require(
            t_f / dt <= MAX_STEPS,
            "t_f",
            t_f,
            "at most 1e7 steps of dt (t_f / dt <= 1e7)",
        )
    }

    /// A label horizon in `1..=`[`crate::learn::problem::MAX_HORIZON`].
    pub fn horizon(&self, field: &str, n: usize) -> Result<(), ScenarioError> {
        crate::learn::problem::check_horizon(n).map_err(|_| {
            self.invalid(
                field,
                n,
                &format!("1 to {} steps", crate::learn::problem::MAX_HORIZON),
            )
        })
    }
}
