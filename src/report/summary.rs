//! The text `feasible reproduce` prints: the paper's tables and the outcome
//! of every closed-loop run.

use std::path::Path;

use crate::learn::format_table;
use crate::report::reproduce::{Reproduction, summarize};

/// The tables, the run counts and where the report is, as printed.
pub fn summary_text(r: &Reproduction, dir: &Path) -> String {
    let mut out = String::from("Table I (robot-regular):\n");
    out.push_str(&format_table(&r.regular.table, &r.regular.evaluation));
    out.push_str(&format!(
        "Table I with {} features (our default):\n",
        r.regular_default.features
    ));
    out.push_str(&format_table(
        &r.regular_default.table,
        &r.regular_default.evaluation,
    ));
    out.push_str("Table II (robot-irregular):\n");
    out.push_str(&format_table(&r.irregular.table, &r.irregular.evaluation));
    out.push_str(&format!(
        "Table II with {} features (our default):\n",
        r.irregular_default.features
    ));
    out.push_str(&format_table(
        &r.irregular_default.table,
        &r.irregular_default.evaluation,
    ));
    for c in summarize(&r.outcomes) {
        out.push_str(&format!(
            "{} {}: {}/{} runs feasible, clear and arrived; {} with an infeasible QP\n",
            c.scenario, c.controller, c.succeeded, c.runs, c.infeasible
        ));
    }
    out.push_str(&format!(
        "report: {} ({:.1} s)\n",
        dir.join("report.html").display(),
        r.seconds
    ));
    out
}
