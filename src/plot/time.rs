//! Stacked time-series panels sharing one time axis.

use super::axes::{AxisSpec, Frame, axes, stack};
use super::legend::{
    BOUND_DASH, Entry, MARKER_GREY, Swatch, color_of, draw_end, entry, label_entries, legend_box,
    legend_column, legend_height, unique_labels,
};
use super::svg::{BLACK, Rgb, Stroke, Svg};
use super::{
    Dash, MAX_LEGEND_LABELS, PlotError, Pt, RunEnd, Series, TOP_TITLE, TimeFigure, TimePanel,
    check_num, check_range, title_text,
};

/// Colour of faded series parts.
const FADED: Rgb = Rgb(0xb8, 0xb8, 0xb8);
const PLOT_W: f64 = 640.0;
const PLOT_H: f64 = 170.0;
/// The axes of a panel (labels, ticks and bottom set per panel).
const PANEL: AxisSpec<'static> = AxisSpec::margins(64.0, 10.0, 16.0, 8.0);

fn check_series(s: &Series) -> Result<(), PlotError> {
    if s.t.len() != s.y.len() {
        return Err(PlotError::LengthMismatch {
            label: s.label.clone(),
            t_len: s.t.len(),
            y_len: s.y.len(),
        });
    }
    for (i, (t, y)) in s.t.iter().zip(&s.y).enumerate() {
        check_num(*t, || format!("series \"{}\" t", s.label), i)?;
        check_num(*y, || format!("series \"{}\" y", s.label), i)?;
    }
    if let Some(t) = s.faded_after {
        check_num(t, || format!("series \"{}\" faded_after", s.label), 0)?;
    }
    if let Some((_, t)) = s.end {
        check_num(t, || format!("series \"{}\" end", s.label), 0)?;
    }
    Ok(())
}

fn check_time(fig: &TimeFigure) -> Result<(), PlotError> {
    for (pi, panel) in fig.panels.iter().enumerate() {
        panel.series.iter().try_for_each(check_series)?;
        let name = |what: &str| format!("panel {pi} \"{}\" {what}", panel.y_label);
        if let Some((lo, hi)) = panel.bounds {
            check_num(lo, || name("lower bound"), pi)?;
            check_num(hi, || name("upper bound"), pi)?;
        }
        if let Some((lo, hi)) = panel.y_range {
            check_range(lo, hi, &name("y range"))?;
        }
    }
    Ok(())
}

/// The shared time range, with room for end markers on the last sample.
fn time_range(panels: &[TimePanel]) -> (f64, f64) {
    let series = || panels.iter().flat_map(|p| &p.series);
    let mut r = (f64::INFINITY, f64::NEG_INFINITY);
    for t in series().flat_map(|s| &s.t) {
        r = (r.0.min(*t), r.1.max(*t));
    }
    if r.0 > r.1 {
        (0.0, 1.0)
    } else if r.0 == r.1 {
        (r.0 - 0.5, r.1 + 0.5)
    } else if series().any(|s| s.end.is_some()) {
        (r.0, r.1 + 0.015 * (r.1 - r.0))
    } else {
        r
    }
}

/// Legend: labels (when more than one) in their line styles, end markers
/// (counted per run when labels name runs), the faded style and the bounds.
fn time_entries(
    fig: &TimeFigure,
    panels: &[TimePanel],
    labels: &[&str],
    line_w: f64,
) -> Vec<Entry> {
    let all_series = || panels.iter().flat_map(|p| &p.series);
    let mut entries = Vec::new();
    if labels.len() > 1 {
        entries = label_entries(labels, line_w);
        for e in &mut entries {
            if let Some(s) = all_series().find(|s| s.label == e.label)
                && s.dash != Dash::Solid
            {
                e.swatch = Swatch::Pattern(color_of(labels, &s.label), line_w.max(2.0), s.dash);
            }
        }
    }
    // Labels name runs when a label recurs across panels (one run's u1 and u2);
    // then the end markers are counted per run.
    let in_panels = |l: &str| {
        panels
            .iter()
            .filter(|p| p.series.iter().any(|s| s.label == l))
            .count()
    };
    let runs_labelled = panels.len() > 1 && labels.iter().any(|l| in_panels(l) > 1);
    for kind in RunEnd::ALL {
        let ended = all_series().filter(|s| s.end.is_some_and(|(e, _)| e == kind));
        let n = unique_labels(ended.map(|s| s.label.as_str())).len();
        if n > 0 {
            let text = if runs_labelled && labels.len() > 1 {
                format!("{} ({n})", kind.label())
            } else {
                kind.label().to_owned()
            };
            entries.push(entry(Swatch::End(kind, MARKER_GREY), text));
        }
    }
    if !fig.faded_label.is_empty() && all_series().any(|s| s.faded_after.is_some()) {
        entries.push(entry(Swatch::Line(FADED, 1.0), fig.faded_label.clone()));
    }
    if !entries.is_empty() && panels.iter().any(|p| p.bounds.is_some()) {
        entries.push(entry(Swatch::Dashed(BLACK, 1.2), "bound"));
    }
    entries
}

/// Renders vertically stacked time-series panels sharing one time axis. Each
/// panel draws its bounds as dashed lines; series are coloured by label
/// (consistent across panels) and drawn in their [`Dash`] style, their faded
/// parts thin and light grey, their [`RunEnd`] as a marker on the line. A
/// legend (labels when there is more than one, bounds, end markers, the
/// faded style) is drawn to the right of the top panel.
pub fn time_svg(fig: &TimeFigure) -> Result<String, PlotError> {
    check_time(fig)?;
    let empty = [TimePanel::default()];
    let panels: &[TimePanel] = if fig.panels.is_empty() {
        &empty
    } else {
        &fig.panels
    };
    let t_rng = time_range(panels);
    let labels = unique_labels(
        panels
            .iter()
            .flat_map(|p| &p.series)
            .map(|s| s.label.as_str()),
    );
    let n_series: usize = panels.iter().map(|p| p.series.len()).sum();
    let line_w = if n_series > 2 * MAX_LEGEND_LABELS {
        1.0
    } else {
        1.6
    };
    let entries = time_entries(fig, panels, &labels, line_w);
    let chart_w = PANEL.left + PANEL.right + PLOT_W;
    let svg_w = (chart_w + legend_column(&entries) + 10.0).round();
    let bottom = |i: usize| if i + 1 == panels.len() { 46.0 } else { 8.0 };
    let heights: Vec<f64> = (0..panels.len())
        .map(|i| PANEL.top + PLOT_H + bottom(i))
        .collect();
    let body_h: f64 = heights.iter().sum();
    let svg_h = TOP_TITLE + body_h.max((legend_height(&entries) as u32 + 20) as f64);

    let mut svg = Svg::new(svg_w, svg_h, &fig.title);
    title_text(&mut svg, &fig.title, svg_w);
    let mut first_top = 0.0;
    let areas = stack(TOP_TITLE, chart_w, &heights);
    for (i, (panel, (area, last))) in panels.iter().zip(areas).enumerate() {
        let spec = AxisSpec {
            x_label: if last { &fig.x_label } else { "" },
            y_label: &panel.y_label,
            x_ticks: last,
            bottom: bottom(i),
            ..PANEL
        };
        let yr = panel.y_range.unwrap_or_else(|| fitted_y_range(panel));
        let f = axes(&mut svg, area, &spec, t_rng, yr);
        if i == 0 {
            first_top = f.rc.t;
        }
        draw_panel(&mut svg, &f, panel, &labels, line_w);
    }
    legend_box(&mut svg, &entries, chart_w + 2.0, first_top);
    Ok(svg.finish())
}

/// A panel's bounds, series (faded parts first) and end markers.
fn draw_panel(svg: &mut Svg, f: &Frame, panel: &TimePanel, labels: &[&str], line_w: f64) {
    f.clip(svg);
    if let Some((lo, hi)) = panel.bounds {
        let st = Stroke::new(BLACK, 1.2).opacity(0.7).dash(BOUND_DASH);
        let (a, b) = ([(f.x.0, lo), (f.x.1, lo)], [(f.x.0, hi), (f.x.1, hi)]);
        svg.lines(&[&f.map_all(&a), &f.map_all(&b)], st);
    }
    let pts = |s: &Series| -> Vec<Pt> { s.t.iter().copied().zip(s.y.iter().copied()).collect() };
    for s in &panel.series {
        if let Some(tf) = s.faded_after {
            let split = s.t.partition_point(|t| *t < tf);
            if split < s.t.len() {
                // From the last sample before the fade, so that the lines join.
                let px = f.map_all(&pts(s)[split.saturating_sub(1)..]);
                svg.line(&px, Stroke::new(FADED, 1.0));
            }
        }
    }
    for s in &panel.series {
        let split = s
            .faded_after
            .map_or(s.t.len(), |tf| s.t.partition_point(|t| *t <= tf));
        let st = Stroke::new(color_of(labels, &s.label), line_w).dash(s.dash.pattern());
        svg.line(&f.map_all(&pts(s)[..split]), st);
    }
    svg.clip_end();
    for s in &panel.series {
        if let Some((kind, t)) = s.end
            && let Some(y) = value_at(&s.t, &s.y, t)
        {
            let q = f.map((t, y));
            if f.rc.contains(q) {
                draw_end(svg, kind, q, color_of(labels, &s.label));
            }
        }
    }
    f.boxed(svg);
}

/// A panel's y range: its unfaded data and its bounds, padded by 8 %.
fn fitted_y_range(panel: &TimePanel) -> (f64, f64) {
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &panel.series {
        for (t, y) in s.t.iter().zip(&s.y) {
            if s.faded_after.is_none_or(|tf| *t <= tf) {
                yr = (yr.0.min(*y), yr.1.max(*y));
            }
        }
    }
    if let Some((lo, hi)) = panel.bounds {
        yr = (yr.0.min(lo.min(hi)), yr.1.max(lo.max(hi)));
    }
    if yr.0 > yr.1 {
        (-1.0, 1.0)
    } else if yr.1 - yr.0 < 1e-12 {
        let pad = if yr.0.abs() > 0.0 {
            yr.0.abs() * 0.1
        } else {
            1.0
        };
        (yr.0 - pad, yr.1 + pad)
    } else {
        let pad = (yr.1 - yr.0) * 0.08;
        (yr.0 - pad, yr.1 + pad)
    }
}

/// `y(t)` by linear interpolation (`None` outside the samples).
fn value_at(ts: &[f64], ys: &[f64], t: f64) -> Option<f64> {
    let k = ts.partition_point(|s| *s < t);
    if k < ts.len() && (ts[k] - t).abs() < 1e-12 {
        return Some(ys[k]);
    }
    if k == 0 || k >= ts.len() {
        return None;
    }
    let (t0, t1) = (ts[k - 1], ts[k]);
    let w = (t - t0) / (t1 - t0);
    Some(ys[k - 1] + w * (ys[k] - ys[k - 1]))
}
