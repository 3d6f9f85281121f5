//! Input checks of the two map figures and their lowering to one [`Scene`].

use super::legend::{
    Entry, FAIL_RED, MARKER_GREY, Swatch, color_of, entry, label_entries, unique_labels,
};
use super::map::{Glyph, Mark, START_DOT, Scene, disk_entries};
use super::svg::{BLACK, Stroke};
use super::{
    Dash, MAX_LEGEND_LABELS, MapFigure, MapRun, PALETTE, PlotError, Pt, RunEnd, RunMap, TEXT,
    check_disks, check_num, check_pt, check_pts, controller_color,
};

/// Checks every number of a [`MapFigure`] (bounds: when rendering).
pub(super) fn check_map(fig: &MapFigure) -> Result<(), PlotError> {
    check_disks(&fig.disks)?;
    for (i, p) in fig.paths.iter().enumerate() {
        check_pts(&p.points, || format!("path \"{}\" points", p.label))?;
        if let Some(q) = p.failed_at {
            check_pt(q, || format!("path \"{}\" failed_at", p.label), i)?;
        }
        if let Some(q) = p.destination {
            check_pt(q, || format!("path \"{}\" destination", p.label), i)?;
        }
    }
    if let Some(s) = fig.start {
        check_pt(s, || "start".into(), 0)?;
    }
    Ok(())
}

/// A [`MapFigure`] as a [`Scene`]: paths coloured by label (thin and
/// translucent when there are many), the start dot, destination stars
/// (labelled when one path goes there and has its label alone), failure Xs.
pub(super) fn map_scene(fig: &MapFigure) -> Scene<'_> {
    let labels = unique_labels(fig.paths.iter().map(|p| p.label.as_str()));
    let many = fig.paths.len() > MAX_LEGEND_LABELS;
    let (path_w, alpha) = if many { (1.0, 0.75) } else { (1.8, 1.0) };
    let lines = fig
        .paths
        .iter()
        .map(|p| {
            let st = Stroke::new(color_of(&labels, &p.label), path_w).opacity(alpha);
            (&p.points[..], st)
        })
        .collect();
    let mark = |at, glyph, label: &str| Mark {
        at,
        glyph,
        label: label.to_owned(),
        spread: false,
    };
    let mut marks: Vec<Mark> = fig.start.iter().map(|s| mark(*s, START_DOT, "")).collect();
    let label_dest = fig.paths.len() <= 20;
    for p in &fig.paths {
        if let Some(d) = p.destination {
            // Several runs to one destination would print their labels on top
            // of each other; the legend names them instead.
            let alone =
                |f: &dyn Fn(&super::Path) -> bool| fig.paths.iter().filter(|o| f(o)).count() == 1;
            let unique = alone(&|o| o.label == p.label) && alone(&|o| o.destination == Some(d));
            let star = Glyph::Star(if many { 6.0 } else { 8.0 }, color_of(&labels, &p.label));
            let label = if label_dest && unique {
                p.label.as_str()
            } else {
                ""
            };
            marks.push(mark(d, star, label));
        }
    }
    marks.extend(
        fig.paths
            .iter()
            .filter_map(|p| p.failed_at)
            .map(|q| mark(q, Glyph::Cross, "")),
    );
    Scene {
        title: &fig.title,
        disks: &fig.disks,
        lines,
        marks,
        entries: map_entries(fig, &labels, path_w),
    }
}

/// The legend of a [`MapFigure`].
fn map_entries(fig: &MapFigure, labels: &[&str], path_w: f64) -> Vec<Entry> {
    let mut entries = label_entries(labels, path_w);
    if fig.start.is_some() {
        entries.push(entry(Swatch::Dot(BLACK, 4.0), "start"));
    }
    if fig.paths.iter().any(|p| p.destination.is_some()) {
        entries.push(entry(Swatch::Star(MARKER_GREY), "destination"));
    }
    let n_fail = fig.paths.iter().filter(|p| p.failed_at.is_some()).count();
    if n_fail > 0 {
        let l = if n_fail > 1 {
            format!("failure ({n_fail})")
        } else {
            "failure".into()
        };
        entries.push(entry(Swatch::Cross(FAIL_RED), l));
    }
    entries.extend(disk_entries(&fig.disks, None));
    entries
}

/// Checks every number and index of a [`RunMap`] (bounds: when rendering).
pub(super) fn check_run_map(fig: &RunMap) -> Result<(), PlotError> {
    check_disks(&fig.disks)?;
    for (i, c) in fig.cases.iter().enumerate() {
        if let Some(st) = c.start {
            check_pt((st.0, st.1), || format!("case \"{}\" start", c.label), i)?;
            check_num(st.2, || format!("case \"{}\" start heading", c.label), i)?;
        }
        if let Some(d) = c.destination {
            check_pt(d, || format!("case \"{}\" destination", c.label), i)?;
        }
    }
    for (i, r) in fig.runs.iter().enumerate() {
        if r.controller >= fig.controllers.len().max(1) || r.case >= fig.cases.len().max(1) {
            return Err(PlotError::Invalid {
                item: format!("run {i}"),
                reason: format!(
                    "controller {} of {} or case {} of {}",
                    r.controller,
                    fig.controllers.len(),
                    r.case,
                    fig.cases.len()
                ),
            });
        }
        check_pts(&r.points, || format!("run {i} points"))?;
        if let Some((_, q)) = r.end {
            check_pt(q, || format!("run {i} end"), i)?;
        }
    }
    Ok(())
}

/// How the runs of a [`RunMap`] are told apart.
#[derive(Clone, Copy)]
struct Styling {
    /// Colour per controller (else per case).
    by_controller: bool,
    /// Line style per case.
    dash_by_case: bool,
}

impl Styling {
    fn of(fig: &RunMap) -> Self {
        let by_controller = fig.controllers.len() > 1;
        Styling {
            by_controller,
            dash_by_case: by_controller && fig.cases.len() > 1,
        }
    }
    fn stroke(self, r: &MapRun) -> Stroke {
        let color = if self.by_controller {
            controller_color(r.controller)
        } else {
            PALETTE[r.case % PALETTE.len()]
        };
        let dash = if self.dash_by_case {
            Dash::ALL[r.case % Dash::ALL.len()]
        } else {
            Dash::Solid
        };
        Stroke::new(color, 1.8).dash(dash.pattern())
    }
}

/// Points shared by cases, with the labels of the cases (in order) and the
/// index of the first.
type Shared<P> = Vec<(P, Vec<String>, usize)>;

/// Adds case `k`'s `label` at `p` (`same`: the key of a point).
fn share<P: Copy, K: PartialEq>(
    v: &mut Shared<P>,
    p: P,
    label: &str,
    k: usize,
    key: impl Fn(P) -> K,
) {
    match v.iter_mut().find(|(q, _, _)| key(*q) == key(p)) {
        Some((_, l, _)) => l.push(label.to_owned()),
        None => v.push((p, vec![label.to_owned()], k)),
    }
}

fn join(labels: &[String]) -> String {
    let named: Vec<&str> = labels
        .iter()
        .map(String::as_str)
        .filter(|l| !l.is_empty())
        .collect();
    named.join(", ")
}

/// A [`RunMap`] as a [`Scene`]: runs styled by [`Styling`], starts and
/// destinations merged where cases share them and labelled with the cases,
/// each run's end marker (spread apart where they would hide each other).
pub(super) fn run_scene(fig: &RunMap) -> Scene<'_> {
    let sty = Styling::of(fig);
    let mut starts: Shared<(f64, f64, f64)> = Vec::new();
    let mut dests: Shared<Pt> = Vec::new();
    for (k, c) in fig.cases.iter().enumerate() {
        if let Some(st) = c.start {
            share(&mut starts, st, &c.label, k, |p| (p.0, p.1));
        }
        if let Some(d) = c.destination {
            share(&mut dests, d, &c.label, k, |p| p);
        }
    }
    let mark = |at, glyph, label: String, spread| Mark {
        at,
        glyph,
        label,
        spread,
    };
    let many_starts = starts.len() > 1;
    let mut marks: Vec<Mark> = starts
        .iter()
        .map(|(s, l, _)| {
            mark(
                (s.0, s.1),
                Glyph::Start(s.2),
                if many_starts { join(l) } else { String::new() },
                false,
            )
        })
        .collect();
    for (d, l, k) in &dests {
        let c = if sty.by_controller {
            MARKER_GREY
        } else {
            PALETTE[k % PALETTE.len()]
        };
        marks.push(mark(*d, Glyph::Star(8.0, c), join(l), false));
    }
    for r in &fig.runs {
        if let Some((kind, at)) = r.end {
            marks.push(mark(
                at,
                Glyph::End(kind, sty.stroke(r).color),
                String::new(),
                true,
            ));
        }
    }
    Scene {
        title: &fig.title,
        disks: &fig.disks,
        lines: fig
            .runs
            .iter()
            .map(|r| (&r.points[..], sty.stroke(r)))
            .collect(),
        marks,
        entries: run_entries(fig, sty, !starts.is_empty(), !dests.is_empty()),
    }
}

/// The legend of a [`RunMap`].
fn run_entries(fig: &RunMap, sty: Styling, starts: bool, dests: bool) -> Vec<Entry> {
    let mut entries = Vec::new();
    if sty.by_controller {
        for (k, c) in fig.controllers.iter().enumerate() {
            let color = controller_color(k);
            entries.push(entry(Swatch::Line(color, 2.2), c.clone()));
        }
    } else {
        for (k, c) in fig.cases.iter().enumerate().take(MAX_LEGEND_LABELS) {
            if fig.runs.iter().any(|r| r.case == k) && !c.label.is_empty() {
                let color = PALETTE[k % PALETTE.len()];
                entries.push(entry(Swatch::Line(color, 2.2), c.label.clone()));
            }
        }
    }
    if sty.dash_by_case {
        for (k, c) in fig.cases.iter().enumerate() {
            let dash = Dash::ALL[k % Dash::ALL.len()];
            entries.push(entry(
                Swatch::Pattern(TEXT, 1.8, dash),
                format!("case {}", c.label),
            ));
        }
    }
    if starts {
        entries.push(entry(Swatch::Start, "start"));
    }
    if dests {
        entries.push(entry(Swatch::Star(MARKER_GREY), "destination"));
    }
    for kind in RunEnd::ALL {
        let n = fig
            .runs
            .iter()
            .filter(|r| r.end.is_some_and(|(e, _)| e == kind))
            .count();
        if n > 0 {
            let label = format!("{} ({n})", kind.label());
            entries.push(entry(Swatch::End(kind, MARKER_GREY), label));
        }
    }
    entries.extend(disk_entries(&fig.disks, None));
    entries
}
