//! The verdict rules of the report's summary: our 95 % Wilson interval
//! against the paper's ([`compare_rate`], [`compare_share`]), the large-gap
//! rules, and how a measured rate reads ([`fmt_rate`], [`measured`]).

use crate::learn::Measured;
use crate::learn::metrics::wilson_interval;
use crate::plot::thousands;

use super::section::{Block, Claim, Verdict, para};

/// The normal quantile of the two-sided 95 % intervals of the verdicts.
const Z_95: f64 = 1.959_964;

/// Our 95 % Wilson interval of `m` and the paper's of `rate` on `paper_n` states.
fn intervals(m: &Measured, rate: f64, paper_n: usize) -> ((f64, f64), (f64, f64)) {
    let paper_count = (rate * paper_n as f64).round() as usize;
    (
        wilson_interval(m.count, m.of, Z_95),
        wilson_interval(paper_count, paper_n, Z_95),
    )
}

/// Our `k` of `n` against the paper's `rate` of `paper_n` states, lower
/// better: better when our interval lies below the paper's, short when above,
/// reproduced when they overlap (nothing measured: short).
pub fn compare_rate(rate: f64, paper_n: usize, m: &Measured) -> Verdict {
    if m.of == 0 {
        return Verdict::Short;
    }
    let ((lo, hi), (plo, phi)) = intervals(m, rate, paper_n);
    if hi < plo {
        Verdict::Better
    } else if lo > phi {
        Verdict::Short
    } else {
        Verdict::Reproduced
    }
}

/// As [`compare_rate`] for a share where higher is better.
pub fn compare_share(share: f64, paper_n: usize, m: &Measured) -> Verdict {
    let flipped = Measured::new(m.of - m.count.min(m.of), m.of);
    compare_rate(1.0 - share, paper_n, &flipped)
}

/// A large gap from a paper's rate: 10 times it, or at least 0.001 where the paper has 0.
pub fn rate_gap(paper: f64, ours: f64) -> bool {
    if paper > 0.0 {
        ours >= 10.0 * paper
    } else {
        ours >= 0.001
    }
}

/// A large gap from the paper's `H >= 0` on the whole generalization band: below [`SHARE_GAP`].
pub fn share_gap(ours: f64) -> bool {
    ours < SHARE_GAP
}

/// Below this share of the generalization band with `H >= 0`, the gap is large.
pub const SHARE_GAP: f64 = 0.99;
/// Below this share of successful runs where the paper claims all, the gap is large.
pub const RUNS_GAP: f64 = 0.9;

/// The verdict rule of rates and shares, as the glossary states it (the
/// glossary row `reproduced / better / short` opens with it; systems add
/// their closed-loop rules, [`VERDICT_RULES_END`] closes it).
pub const VERDICT_RULES: &str = "Rates and shares: our 95 % Wilson interval against the paper's (its rate on its sample count): *better* when ours lies entirely on the better side, *short* when entirely on the worse side, *reproduced* when they overlap.";

/// The end of the glossary row of the verdicts: what `ours only` means.
pub const VERDICT_RULES_END: &str = " *ours only*: nothing in the paper to compare with.";

/// A measured rate or share: 4 decimals, or 2 significant digits of its
/// distance to 0 or 1 when that is below 0.001 (so that 19 of 19,661 does
/// not print as 0.0010 beside a claim "below 0.001", nor 2 of 143,684 as 0).
pub fn fmt_rate(v: f64) -> String {
    let tail = v.min(1.0 - v);
    if tail > 0.0 && tail < 1e-3 {
        let decimals = (1.0 - tail.log10().floor()) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.4}")
    }
}

/// `36 of 128,834`: the counts behind a measured rate or share.
pub fn counts(m: &Measured) -> String {
    format!("{} of {}", thousands(m.count), thousands(m.of))
}

/// `0.00028 (36 of 128,834)`: a measured rate or share with its counts.
pub fn measured(m: &Measured) -> String {
    format!("{} ({})", fmt_rate(m.value), counts(m))
}

/// [`measured`] of a measurement that may be missing (`-`): the kernel
/// coverage where the viability oracle does not apply.
pub fn measured_or_dash(m: &Option<Measured>) -> String {
    m.as_ref().map_or_else(|| "-".into(), measured)
}

/// Our 95 % interval of `m` against the paper's `figure` on `paper_n`
/// states, in words: "our 95 % interval [0.0012, 0.0041] lies above the
/// paper's 0.0004 (its interval up to 0.0007)".
pub fn interval_words(m: &Measured, figure: f64, paper_n: usize) -> String {
    let ((lo, hi), (plo, phi)) = intervals(m, figure, paper_n);
    let (side, bound) = if lo > phi {
        ("above", format!("up to {}", fmt_rate(phi)))
    } else {
        ("below", format!("from {}", fmt_rate(plo)))
    };
    format!(
        "our 95 % interval [{}, {}] lies {side} the paper's {figure:.4} (its interval {bound})",
        fmt_rate(lo),
        fmt_rate(hi)
    )
}

/// The short verdicts and large gaps of the claims pointing at `section`:
/// each short one with its reason, then the large gaps, as one paragraph.
pub fn shortfall_note(claims: &[Claim], section: &str) -> Option<Block> {
    let here: Vec<&Claim> = claims.iter().filter(|c| c.section == section).collect();
    let mut parts: Vec<String> = here
        .iter()
        .filter_map(|c| {
            c.why
                .as_ref()
                .map(|w| format!("*short*: {}: {w}.", c.claim))
        })
        .collect();
    let gaps: Vec<String> = here
        .iter()
        .filter(|c| c.large_gap)
        .map(|c| {
            format!(
                "{}: ours {} against the paper's {}",
                c.claim, c.ours, c.paper
            )
        })
        .collect();
    if !gaps.is_empty() {
        parts.push(format!("⚠ Large gaps from the paper: {}.", gaps.join("; ")));
    }
    (!parts.is_empty()).then(|| para(parts.join(" ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_near_zero_or_one_keep_two_significant_digits() {
        assert_eq!(fmt_rate(0.0), "0.0000");
        assert_eq!(fmt_rate(1.0), "1.0000");
        assert_eq!(fmt_rate(0.0043), "0.0043");
        assert_eq!(fmt_rate(19.0 / 19_661.0), "0.00097");
        assert_eq!(fmt_rate(2.0 / 143_684.0), "0.000014");
        assert_eq!(fmt_rate(1.0 - 4e-5), "0.999960");
    }
}
