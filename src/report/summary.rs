//! The text `feasible reproduce` prints: each section's part (the paper's
//! tables, the outcome of every closed-loop run) and where the report is.

use std::path::Path;

use crate::report::reproduce::Reproduction;

/// The sections' text and where the report is, as printed.
pub fn summary_text(r: &Reproduction, dir: &Path) -> String {
    format!(
        "{}report: {} ({:.1} s)\n",
        r.summary,
        dir.join("report.html").display(),
        r.seconds
    )
}
