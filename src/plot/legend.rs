//! Markers (stars, crosses, run ends, start triangles) and legends.

use std::collections::HashSet;

use super::svg::{Anchor, BLACK, Baseline, Fill, Font, Rgb, Stroke, Svg, WHITE};
use super::{Dash, LEGEND_PX, MAX_LEGEND_LABELS, PALETTE, Pt, RunEnd, TEXT};

/// Red of failures and infeasible QPs.
pub(crate) const FAIL_RED: Rgb = Rgb(0xd6, 0x27, 0x28);
/// Grey of legend markers whose colour is the run's.
pub(crate) const MARKER_GREY: Rgb = Rgb(0x9a, 0x9a, 0x9a);
/// Colour of a [`super::Boundary`].
pub(crate) const BOUNDARY: Rgb = Rgb(0x5b, 0x21, 0x8f);
/// Dashes of safe circles and covering disks (display px).
pub(crate) const CIRCLE_DASH: &[f64] = &[6.0, 4.0];
/// Dashes of bounds (display px).
pub(crate) const BOUND_DASH: &[f64] = &[7.0, 4.0];
/// Dashes of dashed legend swatches (display px).
const SWATCH_DASH: &[f64] = &[5.0, 3.5];

const SWATCH_W: f64 = 26.0;
const LEGEND_ROW: f64 = 18.0;

/// Legend symbol.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Swatch {
    Line(Rgb, f64),
    Dashed(Rgb, f64),
    Patch(Rgb, Rgb),
    Star(Rgb),
    Cross(Rgb),
    Dot(Rgb, f64),
    Car(Rgb),
    Pattern(Rgb, f64, Dash),
    End(RunEnd, Rgb),
    Start,
    Boundary,
}

/// One legend row: symbol and text.
pub(crate) struct Entry {
    pub swatch: Swatch,
    pub label: String,
}

/// A legend entry.
pub(crate) fn entry(swatch: Swatch, label: impl Into<String>) -> Entry {
    Entry {
        swatch,
        label: label.into(),
    }
}

/// Estimated rendered width of `s` at `px` font size (sans-serif average);
/// only sizes boxes and rows, text itself is placed by `text-anchor`.
pub(crate) fn text_width(s: &str, px: f64) -> f64 {
    s.chars()
        .map(|c| {
            if c.is_ascii_uppercase() || c == 'm' || c == 'w' || c == '\u{2026}' {
                0.82
            } else if "ijlt.,:;'|!()[] ".contains(c) {
                0.38
            } else {
                0.64
            }
        })
        .sum::<f64>()
        * px
}

fn square(c: Pt, hw: f64, hh: f64) -> [Pt; 4] {
    [
        (c.0 - hw, c.1 - hh),
        (c.0 + hw, c.1 - hh),
        (c.0 + hw, c.1 + hh),
        (c.0 - hw, c.1 + hh),
    ]
}

fn star_pts(c: Pt, r: f64) -> Vec<Pt> {
    (0..10)
        .map(|i| {
            let rr = if i % 2 == 0 { r } else { r * 0.45 };
            let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * f64::from(i) / 5.0;
            (c.0 + rr * a.cos(), c.1 + rr * a.sin())
        })
        .collect()
}

/// A star of radius `r` px, black-edged.
pub(crate) fn draw_star(svg: &mut Svg, c: Pt, r: f64, fill: Rgb) {
    svg.polygon(
        &star_pts(c, r),
        Some(fill.into()),
        Some(Stroke::new(BLACK, 1.0)),
    );
}

/// An X of half-size `h` px.
pub(crate) fn draw_x(svg: &mut Svg, c: Pt, h: f64, color: Rgb, w: f64) {
    let a = [(c.0 - h, c.1 - h), (c.0 + h, c.1 + h)];
    let b = [(c.0 - h, c.1 + h), (c.0 + h, c.1 - h)];
    svg.lines(&[&a, &b], Stroke::new(color, w));
}

/// The end marker of `kind` at pixel `q` in colour `c` (infeasible: red cross).
pub(crate) fn draw_end(svg: &mut Svg, kind: RunEnd, q: Pt, c: Rgb) {
    let edge = Some(Stroke::new(BLACK, 1.2));
    match kind {
        RunEnd::Arrived => svg.ellipse(q, (4.6, 4.6), Some(c.into()), edge),
        RunEnd::Infeasible => draw_x(svg, q, 5.5, FAIL_RED, 2.5),
        RunEnd::Stalled => svg.polygon(&square(q, 4.2, 4.2), Some(c.into()), edge),
        RunEnd::TimedOut => {
            let h = 5.6;
            let pts = [
                (q.0, q.1 - h),
                (q.0 + h, q.1),
                (q.0, q.1 + h),
                (q.0 - h, q.1),
            ];
            svg.polygon(&pts, Some(c.into()), edge);
        }
    }
}

/// A white start triangle centred on pixel `q`, pointing along `heading`
/// (data radians: the pixel y axis points down).
pub(crate) fn draw_start(svg: &mut Svg, q: Pt, heading: f64) {
    let (s, c) = heading.sin_cos();
    let (d, n) = ((c, -s), (s, c));
    let pts = [
        (q.0 + 7.0 * d.0, q.1 + 7.0 * d.1),
        (q.0 - 4.5 * d.0 + 5.0 * n.0, q.1 - 4.5 * d.1 + 5.0 * n.1),
        (q.0 - 4.5 * d.0 - 5.0 * n.0, q.1 - 4.5 * d.1 - 5.0 * n.1),
    ];
    svg.polygon(&pts, Some(WHITE.into()), Some(Stroke::new(BLACK, 1.4)));
}

fn draw_swatch(svg: &mut Svg, s: Swatch, x: f64, y: f64) {
    let (x0, x1, xm) = (x, x + SWATCH_W, x + SWATCH_W / 2.0);
    let span = [(x0, y), (x1, y)];
    match s {
        Swatch::Line(c, w) => svg.line(&span, Stroke::new(c, w)),
        Swatch::Dashed(c, w) => svg.line(&span, Stroke::new(c, w).dash(SWATCH_DASH)),
        Swatch::Pattern(c, w, d) => svg.line(&span, Stroke::new(c, w).dash(d.pattern())),
        Swatch::Patch(f, e) => {
            let r = square((xm, y), SWATCH_W / 2.0 - 3.0, 6.0);
            svg.polygon(&r, Some(f.into()), Some(Stroke::new(e, 1.0)));
        }
        Swatch::Car(c) => {
            let r = square((xm, y), SWATCH_W / 2.0 - 2.0, 4.5);
            svg.polygon(&r, Some(Fill(c, 0.85)), Some(Stroke::new(BLACK, 1.0)));
        }
        Swatch::Star(c) => draw_star(svg, (xm, y), 7.0, c),
        Swatch::Cross(c) => draw_x(svg, (xm, y), 5.0, c, 2.0),
        Swatch::Dot(c, r) => svg.ellipse((xm, y), (r, r), Some(c.into()), None),
        Swatch::End(e, c) => draw_end(svg, e, (xm, y), c),
        Swatch::Start => draw_start(svg, (xm, y), 0.0),
        Swatch::Boundary => {
            svg.line(&[(x0, y - 2.0), (x1, y - 2.0)], Stroke::new(BOUNDARY, 2.2));
            let ticks: Vec<[Pt; 2]> = (0..3)
                .map(|k| x0 + 4.0 + 9.0 * f64::from(k))
                .map(|x| [(x, y - 2.0), (x, y + 4.0)])
                .collect();
            let pieces: Vec<&[Pt]> = ticks.iter().map(|t| &t[..]).collect();
            svg.lines(&pieces, Stroke::new(BOUNDARY, 1.6));
        }
    }
}

/// Width of a vertical legend box.
pub(crate) fn legend_width(entries: &[Entry]) -> f64 {
    let tw = entries
        .iter()
        .map(|e| text_width(&e.label, LEGEND_PX))
        .fold(0.0, f64::max);
    (tw + SWATCH_W + 24.0).ceil()
}

/// Height of a vertical legend box.
pub(crate) fn legend_height(entries: &[Entry]) -> f64 {
    entries.len() as f64 * LEGEND_ROW + 10.0
}

/// Width of a legend column beside a chart, with its gap (0 without entries).
pub(crate) fn legend_column(entries: &[Entry]) -> f64 {
    if entries.is_empty() {
        0.0
    } else {
        legend_width(entries) + 12.0
    }
}

fn legend_font() -> Font {
    Font::new(LEGEND_PX, TEXT, Anchor::Start, Baseline::Middle)
}

/// Vertical legend with a frame; top-left corner at (x, y).
pub(crate) fn legend_box(svg: &mut Svg, entries: &[Entry], x: f64, y: f64) {
    if entries.is_empty() {
        return;
    }
    let (w, h) = (legend_width(entries), legend_height(entries));
    let edge = Stroke::new(Rgb(0xa0, 0xa0, 0xa0), 1.0);
    svg.rect((x, y, x + w, y + h), Some(WHITE.into()), Some(edge));
    for (i, e) in entries.iter().enumerate() {
        let cy = y + 5.0 + LEGEND_ROW * (i as f64 + 0.5);
        draw_swatch(svg, e.swatch, x + 7.0, cy);
        svg.text(&e.label, (x + 7.0 + SWATCH_W + 6.0, cy), &legend_font());
    }
}

/// One-row legend centred at (cx, cy).
pub(crate) fn legend_row(svg: &mut Svg, entries: &[Entry], cx: f64, cy: f64) {
    let width = |e: &Entry| SWATCH_W + 6.0 + text_width(&e.label, LEGEND_PX) + 18.0;
    let mut x = cx - (entries.iter().map(width).sum::<f64>() - 18.0) / 2.0;
    for e in entries {
        draw_swatch(svg, e.swatch, x, cy);
        svg.text(&e.label, (x + SWATCH_W + 6.0, cy), &legend_font());
        x += width(e);
    }
}

/// Unique labels in order of first appearance.
pub(crate) fn unique_labels<'a>(labels: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut seen = HashSet::new();
    labels.filter(|l| seen.insert(*l)).collect()
}

/// The palette colour of `label` among `labels`.
pub(crate) fn color_of(labels: &[&str], label: &str) -> Rgb {
    let i = labels.iter().position(|l| *l == label).unwrap_or(0);
    PALETTE[i % PALETTE.len()]
}

/// Legend entries for labelled lines, truncated after [`MAX_LEGEND_LABELS`].
pub(crate) fn label_entries(labels: &[&str], width: f64) -> Vec<Entry> {
    let named = || labels.iter().filter(|l| !l.is_empty());
    let mut v: Vec<Entry> = named()
        .take(MAX_LEGEND_LABELS)
        .map(|l| entry(Swatch::Line(color_of(labels, l), width.max(2.0)), *l))
        .collect();
    let total = named().count();
    if total > v.len() {
        let more = format!("\u{2026} and {} more", total - v.len());
        v.push(entry(Swatch::Line(WHITE, 1.0), more));
    }
    v
}
