//! Progress of long work on the command line: a bar on a terminal, else
//! lines on stderr with the elapsed time; [`EventLog`] shows the
//! [`Event`]s of a library operation so.

use std::collections::HashMap;
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

use crate::api::Event;

/// Progress of long work: a bar on a terminal, else one line per stage on
/// stderr with the elapsed time (so logs of piped runs show where time goes).
pub struct Reporter {
    bar: Option<ProgressBar>,
    t0: Instant,
    last: Mutex<String>,
    quiet: bool,
}

impl Reporter {
    /// A reporter for `what` (`quiet`: nothing but the bar's absence).
    pub fn new(what: &str, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::new(0);
            bar.set_style(
                ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed})")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            bar.set_prefix(what.to_owned());
            bar.enable_steady_tick(std::time::Duration::from_millis(200));
            bar
        });
        Self {
            bar,
            t0: Instant::now(),
            last: Mutex::new(String::new()),
            quiet,
        }
    }

    /// Stage `phase`, `done` of `total` steps (`total` 0: unknown).
    pub fn tick(&self, phase: &str, done: usize, total: usize) {
        if let Some(bar) = &self.bar {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(phase.to_owned());
            return;
        }
        if self.quiet {
            return;
        }
        let mut last = self.last.lock().unwrap_or_else(|e| e.into_inner());
        if *last != phase {
            let of = if total > 0 {
                format!(" [{}/{total}]", done + 1)
            } else {
                String::new()
            };
            crate::io::note(&format!(
                "[{:7.1} s]{of} {phase}",
                self.t0.elapsed().as_secs_f64()
            ));
            *last = phase.to_owned();
        }
    }

    /// `done` of `total` items finished (episodes, runs): a line every tenth.
    pub fn count(&self, what: &str, done: usize, total: usize) {
        if let Some(bar) = &self.bar {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(what.to_owned());
            return;
        }
        let step = (total / 10).max(1);
        if !self.quiet && (done.is_multiple_of(step) || done == total) {
            crate::io::note(&format!(
                "[{:7.1} s] {done}/{total} {what}",
                self.t0.elapsed().as_secs_f64()
            ));
        }
    }

    /// Clears the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }

    /// Seconds since it was made.
    pub fn elapsed(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }
}

/// Shows the [`Event`]s of an operation: one [`Reporter`] per named stage,
/// messages and warnings on stderr.
pub struct EventLog {
    reporters: Mutex<HashMap<String, Reporter>>,
    quiet: bool,
}

impl EventLog {
    /// A log; `quiet` shows warnings only.
    pub fn new(quiet: bool) -> Self {
        Self {
            reporters: Mutex::new(HashMap::new()),
            quiet,
        }
    }

    /// Shows one event.
    pub fn handle(&self, e: Event<'_>) {
        let mut reporters = self.reporters.lock().unwrap_or_else(|e| e.into_inner());
        let quiet = self.quiet;
        let with = |reporters: &mut HashMap<String, Reporter>, what: &str| {
            if !reporters.contains_key(what) {
                reporters.insert(what.to_owned(), Reporter::new(what, quiet));
            }
        };
        match e {
            Event::Stage {
                what,
                phase,
                done,
                total,
            } => {
                with(&mut reporters, what);
                if let Some(r) = reporters.get(what) {
                    r.tick(phase, done, total);
                }
            }
            Event::Count { what, done, total } => {
                with(&mut reporters, what);
                if let Some(r) = reporters.get(what) {
                    r.count(what, done, total);
                }
            }
            Event::Finished(what) => {
                if let Some(r) = reporters.remove(what) {
                    r.finish();
                }
            }
            Event::Message(m) => crate::io::note(m),
            Event::Warning(w) => crate::io::note(&format!("warning: {w}")),
        }
    }
}
