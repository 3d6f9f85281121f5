//! The x–y map: one renderer for [`MapFigure`] and [`RunMap`], both lowered
//! to a [`Scene`] (obstacles, styled polylines, markers, legend), and the
//! equal-aspect frame that the scatter figure shares.

use super::axes::{AxisSpec, Extent, Frame, Rect, axes, equal_aspect_size, equalize};
use super::legend::{
    CIRCLE_DASH, Entry, FAIL_RED, Swatch, draw_end, draw_star, draw_start, draw_x, entry,
    legend_box, legend_column, legend_height, text_width,
};
use super::svg::{Anchor, BLACK, Baseline, Font, Rgb, Stroke, Svg};
use super::{Disk, LABEL_PX, MapFigure, PlotError, Pt, RunEnd, RunMap, TEXT, TOP_TITLE};
use super::{check_range, title_text};

const DISK_FILL: Rgb = Rgb(0xc8, 0xc8, 0xc8);
const DISK_EDGE: Rgb = Rgb(0x6e, 0x6e, 0x6e);
const SENSED_FILL: Rgb = Rgb(0xfd, 0xd0, 0xa2);
const SENSED_EDGE: Rgb = Rgb(0xd9, 0x5f, 0x02);

/// What a marker of a [`Scene`] looks like.
#[derive(Debug, Clone, Copy)]
pub(super) enum Glyph {
    /// Filled circle of a radius (px) and colour.
    Dot(f64, Rgb),
    /// Star of a radius (px) and colour.
    Star(f64, Rgb),
    /// Red X of a failure.
    Cross,
    /// White start triangle pointing along a heading (rad).
    Start(f64),
    /// The marker of a run's end in a colour.
    End(RunEnd, Rgb),
}

/// A marker of a [`Scene`] at a data point.
#[derive(Debug, Clone)]
pub(super) struct Mark {
    pub at: Pt,
    pub glyph: Glyph,
    /// Written up-right of the marker (empty: none).
    pub label: String,
    /// Moved aside, with a leader line, where it would hide another such marker.
    pub spread: bool,
}

/// A map as drawn: what [`map_svg`] and [`run_map_svg`] lower their figures to.
pub(super) struct Scene<'a> {
    pub title: &'a str,
    pub disks: &'a [Disk],
    /// Polylines in data coordinates, drawn in order over the obstacles.
    pub lines: Vec<(&'a [Pt], Stroke)>,
    /// Markers, drawn in order over the lines.
    pub marks: Vec<Mark>,
    pub entries: Vec<Entry>,
}

impl Scene<'_> {
    /// The region shown: `bounds` if given (checked), else the data padded by 5 %.
    fn bounds(
        &self,
        bounds: Option<(f64, f64, f64, f64)>,
    ) -> Result<(f64, f64, f64, f64), PlotError> {
        if let Some(b) = bounds {
            check_range(b.0, b.1, "bounds x")?;
            check_range(b.2, b.3, "bounds y")?;
            return Ok(b);
        }
        let mut e = Extent::new();
        self.disks.iter().for_each(|d| e.add_disk(d));
        self.lines.iter().flat_map(|l| l.0).for_each(|p| e.add(*p));
        self.marks.iter().for_each(|m| e.add(m.at));
        Ok(e.padded(0.05))
    }

    /// Renders the scene over `bounds` (see [`Scene::bounds`]).
    pub fn render(&self, bounds: Option<(f64, f64, f64, f64)>) -> Result<String, PlotError> {
        let b = self.bounds(bounds)?;
        let (mut svg, f, legend_x) = map_frame(self.title, &self.entries, b, self.disks);
        disk_outlines(&mut svg, &f, self.disks, None);
        for (pts, st) in &self.lines {
            svg.line(&f.map_all(pts), *st);
        }
        svg.clip_end();
        disk_labels(&mut svg, &f, self.disks);
        draw_marks(&mut svg, &f, &self.marks);
        f.boxed(&mut svg);
        legend_box(&mut svg, &self.entries, legend_x, f.rc.t);
        Ok(svg.finish())
    }
}

/// Draws the markers that fall inside the frame, spread ones moved aside
/// from each other.
fn draw_marks(svg: &mut Svg, f: &Frame, marks: &[Mark]) {
    let mut placed: Vec<Pt> = Vec::new();
    for m in marks {
        let q = f.map(m.at);
        if !f.rc.contains(q) {
            continue;
        }
        let at = if m.spread { spread(q, &placed) } else { q };
        if at != q {
            svg.line(&[q, at], Stroke::new(TEXT, 0.8));
        }
        match m.glyph {
            Glyph::Dot(r, c) => svg.ellipse(at, (r, r), Some(c.into()), None),
            Glyph::Star(r, c) => draw_star(svg, at, r, c),
            Glyph::Cross => draw_x(svg, at, 5.5, FAIL_RED, 2.5),
            Glyph::Start(heading) => draw_start(svg, at, heading),
            Glyph::End(kind, c) => draw_end(svg, kind, at, c),
        }
        if m.spread {
            placed.push(at);
        }
        marker_label(svg, f, &m.label, at);
    }
}

/// Where a marker at `q` goes so as not to hide the `placed` ones: `q`, or
/// up to 12 steps around it.
fn spread(q: Pt, placed: &[Pt]) -> Pt {
    let mut m = q;
    let mut k = 0;
    while k < 12 && placed.iter().any(|p| (p.0 - m.0).hypot(p.1 - m.1) < 8.5) {
        let a = std::f64::consts::FRAC_PI_4 + std::f64::consts::FRAC_PI_2 * f64::from(k % 4);
        let d = 10.0 * f64::from(1 + k / 4);
        m = (q.0 + d * a.cos(), q.1 - d * a.sin());
        k += 1;
    }
    m
}

/// A marker's label up-right of it, flipped left / below where it would
/// leave the plotting area.
fn marker_label(svg: &mut Svg, f: &Frame, label: &str, q: Pt) {
    if label.is_empty() {
        return;
    }
    let (x, anchor) = if q.0 + 7.0 + text_width(label, LABEL_PX) > f.rc.r {
        (q.0 - 7.0, Anchor::End)
    } else {
        (q.0 + 7.0, Anchor::Start)
    };
    let (y, baseline) = if q.1 - 5.0 - LABEL_PX < f.rc.t {
        (q.1 + 5.0, Baseline::Top)
    } else {
        (q.1 - 5.0, Baseline::Bottom)
    };
    svg.text(
        label,
        (x, y),
        &Font::new(LABEL_PX, TEXT, anchor, baseline).bold(),
    );
}

/// The axes of an equal-aspect map.
fn map_spec() -> AxisSpec<'static> {
    AxisSpec {
        x_label: "x [m]",
        y_label: "y [m]",
        x_ticks: true,
        ..AxisSpec::margins(58.0, 8.0, 16.0, 46.0)
    }
}

/// A new document for an equal-aspect map over `b` with a legend column:
/// the title, the axes with equal x and y scales, and, in the clipped group
/// it leaves open, the physical disks filled. Returns the document, the
/// frame and the legend's x.
pub(super) fn map_frame(
    title: &str,
    entries: &[Entry],
    b: (f64, f64, f64, f64),
    disks: &[Disk],
) -> (Svg, Frame, f64) {
    let spec = map_spec();
    let (pw, ph) = equal_aspect_size(b);
    let legend = legend_column(entries);
    let w = (spec.left + spec.right + pw + legend + 14.0).round();
    let chart_h = spec.top + spec.bottom + ph;
    let h = (TOP_TITLE + chart_h.max(legend_height(entries) + spec.top + 20.0)).round();
    let mut svg = Svg::new(w, h, title);
    title_text(&mut svg, title, w);
    let chart_w = (w - legend - 14.0).round();
    let area = Rect {
        l: 0.0,
        t: TOP_TITLE,
        r: chart_w,
        b: h,
    };
    let rc = spec.plot_rect(area);
    let (xr, yr) = equalize(b, rc.r - rc.l, rc.b - rc.t);
    let f = axes(&mut svg, area, &spec, xr, yr);
    f.clip(&mut svg);
    for d in disks.iter().filter(|d| d.physical_radius > 0.0) {
        let r = d.physical_radius * f.sx();
        svg.ellipse(
            f.map((d.x, d.y)),
            (r, r),
            Some(disk_colors(d).0.into()),
            None,
        );
    }
    (svg, f, chart_w + 8.0)
}

fn disk_colors(d: &Disk) -> (Rgb, Rgb) {
    if d.sensed {
        (SENSED_FILL, SENSED_EDGE)
    } else {
        (DISK_FILL, DISK_EDGE)
    }
}

/// Physical outline (solid) and safe circle (dashed); `edge` overrides the
/// colour and uses 1.6 px lines (for drawing on top of dense data).
pub(super) fn disk_outlines(svg: &mut Svg, f: &Frame, disks: &[Disk], edge: Option<Rgb>) {
    for d in disks {
        let w = if d.sensed || edge.is_some() { 1.6 } else { 1.0 };
        let st = Stroke::new(edge.unwrap_or(disk_colors(d).1), w);
        let c = f.map((d.x, d.y));
        if d.physical_radius > 0.0 {
            let r = d.physical_radius * f.sx();
            svg.ellipse(c, (r, r), None, Some(st));
        }
        if d.safe_radius > 0.0 {
            let r = d.safe_radius * f.sx();
            svg.ellipse(c, (r, r), None, Some(st.dash(CIRCLE_DASH)));
        }
    }
}

/// Each disk's label at its centre (when inside the frame).
pub(super) fn disk_labels(svg: &mut Svg, f: &Frame, disks: &[Disk]) {
    let font = Font::new(11.0, TEXT, Anchor::Middle, Baseline::Middle);
    for d in disks {
        let c = f.map((d.x, d.y));
        if f.rc.contains(c) {
            svg.text(&d.label, c, &font);
        }
    }
}

/// Legend entries of the obstacles (in `edge` when given).
pub(super) fn disk_entries(disks: &[Disk], edge: Option<Rgb>) -> Vec<Entry> {
    let mut v = Vec::new();
    let e = |c: Rgb| edge.unwrap_or(c);
    let any = |sensed: bool| {
        disks
            .iter()
            .any(|d| d.sensed == sensed && d.physical_radius > 0.0)
    };
    if any(false) {
        v.push(entry(Swatch::Patch(DISK_FILL, e(DISK_EDGE)), "obstacle"));
    }
    if any(true) {
        v.push(entry(
            Swatch::Patch(SENSED_FILL, e(SENSED_EDGE)),
            "sensed obstacle",
        ));
    }
    if disks.iter().any(|d| d.safe_radius > 0.0) {
        let c = if disks.iter().all(|d| d.sensed) {
            SENSED_EDGE
        } else {
            DISK_EDGE
        };
        v.push(entry(Swatch::Dashed(e(c), 1.2), "safe radius"));
    }
    v
}

/// Renders an x–y map: obstacles (filled physical disk, dashed safe circle,
/// orange when sensed, label at the centre), one coloured polyline per path
/// (colour per distinct label, legend on the right), destinations as stars,
/// failures as red X, the start as a black dot. Equal aspect ratio; axes in
/// metres.
pub fn map_svg(fig: &MapFigure) -> Result<String, PlotError> {
    super::runs::check_map(fig)?;
    super::runs::map_scene(fig).render(fig.bounds)
}

/// Renders a [`RunMap`]: obstacles as in [`map_svg`]; one polyline per run,
/// coloured by controller (or by case when there is one controller) and styled
/// by case when several controllers share several cases; a white triangle at
/// each case's start pointing along its heading and a star at its
/// destination, both labelled with the case (the star takes the case's colour
/// when colours are per case); at each run's end the marker of its
/// [`RunEnd`]. The legend lists controllers (or cases), line styles, markers
/// with their counts, and obstacles.
pub fn run_map_svg(fig: &RunMap) -> Result<String, PlotError> {
    super::runs::check_run_map(fig)?;
    super::runs::run_scene(fig).render(fig.bounds)
}

/// The start marker of a [`MapFigure`]: a black dot.
pub(super) const START_DOT: Glyph = Glyph::Dot(4.5, BLACK);
