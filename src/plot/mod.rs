//! Publication-style SVG figures for CBF controller experiments.
//!
//! Every public function renders one figure into an SVG document held in a
//! `String` (via plotters' [`SVGBackend::with_string`]), so callers can write
//! the file atomically or inline the SVG in an HTML report. Text (titles, axis
//! labels, tick labels, legends) is emitted as plain SVG `<text>` elements with
//! `font-family="sans-serif"`; no font files are needed at render time.
//!
//! The root `<svg>` element carries `width`/`height` in display pixels, a
//! `viewBox` in internal units (4× the display size: plotters writes integer
//! coordinates, so drawing at 4× gives quarter-pixel precision and smooth
//! circles), `preserveAspectRatio="xMidYMid meet"` and an inline style
//! `max-width:100%;height:auto`, so it shows at its native size as a file and
//! shrinks with the page when inlined in HTML. A `<title>` child holds the
//! figure title.
//!
//! Figures:
//! * [`map_svg`]: x–y map with obstacle disks, robot paths, destinations and
//!   failure points, equal aspect ratio.
//! * [`time_svg`]: stacked time-series panels sharing the time axis (e.g.
//!   control inputs with their bounds).
//! * [`scatter_svg`]: labelled training samples in the x–y plane.
//! * [`road_snapshots_svg`]: stacked road strips showing an overtaking
//!   manoeuvre at several instants.
//!
//! Input data are validated first: non-finite coordinates (NaN, ±∞) give
//! [`PlotError::NonFinite`] naming the offending item and index. Empty
//! figures are valid and render empty axes.

use std::collections::HashSet;
use std::fmt::Write as _;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use thiserror::Error;

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

/// Why a figure could not be rendered.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlotError {
    /// A coordinate or other number is NaN or infinite. `item` names the
    /// series / object and the field, `index` is the position of the offending
    /// point (or object) within it.
    #[error("non-finite value in {item} at index {index}")]
    NonFinite {
        /// Which series / object and field, e.g. `path "a" points`.
        item: String,
        /// Index of the offending entry.
        index: usize,
    },
    /// A time series whose time and value vectors differ in length.
    #[error("series \"{label}\" has {t_len} time stamps but {y_len} values")]
    LengthMismatch {
        /// Label of the series.
        label: String,
        /// Length of `t`.
        t_len: usize,
        /// Length of `y`.
        y_len: usize,
    },
    /// A value that is finite but not meaningful (negative radius, empty
    /// range, label other than ±1, ...).
    #[error("invalid {item}: {reason}")]
    Invalid {
        /// What was invalid.
        item: String,
        /// Why.
        reason: String,
    },
    /// The plotting backend reported an error.
    #[error("SVG drawing failed: {0}")]
    Drawing(String),
}

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for PlotError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        PlotError::Drawing(e.to_string())
    }
}

// ---------------------------------------------------------------------------
// Data structures
// ---------------------------------------------------------------------------

/// A circular obstacle, in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Disk {
    /// Centre x \[m\].
    pub x: f64,
    /// Centre y \[m\].
    pub y: f64,
    /// Radius of the safe set boundary (physical radius plus margin) \[m\],
    /// drawn as a dashed circle. Use `0.0` to omit it.
    pub safe_radius: f64,
    /// Physical radius \[m\], drawn as a filled disk.
    pub physical_radius: f64,
    /// Whether the robot's sensor currently detects the obstacle; sensed
    /// obstacles are drawn in orange instead of grey.
    pub sensed: bool,
    /// Text written at the centre (may be empty).
    pub label: String,
}

/// One robot trajectory in a [`MapFigure`].
///
/// Paths with the same `label` share one colour and one legend entry, so a
/// Monte-Carlo figure can label paths e.g. `"reached"` / `"failed"`.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// Legend label; empty means no legend entry.
    pub label: String,
    /// Positions (x, y) \[m\] in time order.
    pub points: Vec<(f64, f64)>,
    /// Where the run failed (collision / infeasible QP); marked with a red X.
    pub failed_at: Option<(f64, f64)>,
    /// Goal of the run; marked with a star in the path colour and, when the
    /// label identifies a single path, labelled with the path label.
    pub destination: Option<(f64, f64)>,
}

/// An x–y map of obstacles and robot paths (equal aspect ratio).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapFigure {
    /// Figure title.
    pub title: String,
    /// Obstacles.
    pub disks: Vec<Disk>,
    /// Robot paths.
    pub paths: Vec<Path>,
    /// Common start position, marked with a black dot.
    pub start: Option<(f64, f64)>,
    /// Region to show, `(xmin, xmax, ymin, ymax)` \[m\]; `None` fits the data.
    /// The region is enlarged along one axis to keep the aspect ratio equal;
    /// content outside it is clipped.
    pub bounds: Option<(f64, f64, f64, f64)>,
}

/// One time series `y(t)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend label. Series with the same label in different panels share a
    /// colour.
    pub label: String,
    /// Time stamps \[s\].
    pub t: Vec<f64>,
    /// Values, same length as `t`.
    pub y: Vec<f64>,
    /// Line style.
    pub dash: Dash,
    /// From this time on the series is drawn thin and light grey (e.g. the
    /// rest of a run that stalled) and does not enter the y range.
    pub faded_after: Option<f64>,
    /// How the run ended and when: a marker on the series at that time.
    pub end: Option<(RunEnd, f64)>,
}

/// One panel of a [`TimeFigure`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TimePanel {
    /// Y-axis label including the unit, e.g. `"u1 [m/s]"`.
    pub y_label: String,
    /// Series drawn in this panel.
    pub series: Vec<Series>,
    /// Lower and upper bound drawn as dashed horizontal lines (e.g. control
    /// limits).
    pub bounds: Option<(f64, f64)>,
    /// The y range shown; `None` fits the (unfaded) data and the bounds.
    /// Lines outside it are clipped.
    pub y_range: Option<(f64, f64)>,
}

/// Vertically stacked panels sharing one time axis.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TimeFigure {
    /// Figure title.
    pub title: String,
    /// Label of the shared time axis, e.g. `"t [s]"`.
    pub x_label: String,
    /// Panels from top to bottom.
    pub panels: Vec<TimePanel>,
    /// Legend text of the faded parts of series (no entry when empty).
    pub faded_label: String,
}

/// Line style of a path or series.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Dash {
    /// Solid.
    #[default]
    Solid,
    /// Long dashes.
    Dashed,
    /// Dots.
    Dotted,
    /// Dash, dot.
    DashDot,
}

impl Dash {
    /// The styles in the order the cases of a [`RunMap`] get them (dash-dot
    /// before dashed: the safe circles are dashed).
    pub const ALL: [Dash; 4] = [Dash::Solid, Dash::DashDot, Dash::Dotted, Dash::Dashed];

    /// On/off lengths in display px (empty: solid).
    fn pattern(self) -> &'static [f64] {
        match self {
            Dash::Solid => &[],
            Dash::Dashed => &[7.0, 4.0],
            Dash::Dotted => &[1.6, 2.6],
            Dash::DashDot => &[8.0, 3.0, 1.6, 3.0],
        }
    }

    /// Its name in captions: `solid`, `dashed`, `dotted`, `dash-dot`.
    pub fn name(self) -> &'static str {
        match self {
            Dash::Solid => "solid",
            Dash::Dashed => "dashed",
            Dash::Dotted => "dotted",
            Dash::DashDot => "dash-dot",
        }
    }
}

/// How a closed-loop run ended; each has its own marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RunEnd {
    /// Within the arrival radius of the destination: a filled circle in the run's colour.
    Arrived,
    /// A QP turned infeasible: a red cross.
    Infeasible,
    /// Stopped short of the destination: a filled square in the run's colour.
    Stalled,
    /// Still on its way at the final time: a filled diamond in the run's colour.
    TimedOut,
}

impl RunEnd {
    /// Every end, in legend order.
    pub const ALL: [RunEnd; 4] = [
        RunEnd::Arrived,
        RunEnd::Infeasible,
        RunEnd::Stalled,
        RunEnd::TimedOut,
    ];

    /// Legend text.
    pub fn label(self) -> &'static str {
        match self {
            RunEnd::Arrived => "arrived",
            RunEnd::Infeasible => "infeasible QP",
            RunEnd::Stalled => "stalled",
            RunEnd::TimedOut => "timed out",
        }
    }
}

/// A case of a [`RunMap`]: where its runs start and where they go.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapCase {
    /// Name written beside its start and destination markers (may be empty).
    pub label: String,
    /// Start `(x, y, heading)` \[m, m, rad\]: a white triangle pointing along the heading.
    pub start: Option<(f64, f64, f64)>,
    /// Destination: a star.
    pub destination: Option<(f64, f64)>,
}

/// One run of a [`RunMap`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapRun {
    /// Index into [`RunMap::controllers`].
    pub controller: usize,
    /// Index into [`RunMap::cases`].
    pub case: usize,
    /// Positions in time order.
    pub points: Vec<(f64, f64)>,
    /// How it ended, and where.
    pub end: Option<(RunEnd, (f64, f64))>,
}

/// A map of closed-loop runs of one or more controllers on one or more cases.
///
/// With several controllers each controller has a colour and, when there are
/// several cases too, each case a line style; with one controller each case
/// has a colour. Start and destination markers carry their case's label, and
/// every run's end has the marker of its [`RunEnd`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunMap {
    /// Figure title.
    pub title: String,
    /// Obstacles.
    pub disks: Vec<Disk>,
    /// Controller names (legend).
    pub controllers: Vec<String>,
    /// Cases.
    pub cases: Vec<MapCase>,
    /// Runs.
    pub runs: Vec<MapRun>,
    /// Region shown (see [`MapFigure::bounds`]).
    pub bounds: Option<(f64, f64, f64, f64)>,
}

/// The zero level set of a function drawn on a [`ScatterFigure`] (e.g. a
/// learned `H = 0`), as polylines with the negative side on their left.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Boundary {
    /// Legend text.
    pub label: String,
    /// Polylines in data coordinates (see [`zero_contour`]).
    pub lines: Vec<Vec<(f64, f64)>>,
}

/// Labelled samples in the x–y plane (e.g. training data of a feasibility
/// classifier).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScatterFigure {
    /// Figure title.
    pub title: String,
    /// Samples `(x, y, label)` with label `+1` (feasible) or `-1`
    /// (infeasible).
    pub points: Vec<(f64, f64, i8)>,
    /// Obstacles drawn under the samples (outlines on top).
    pub disks: Vec<Disk>,
    /// A zero level set drawn on top, with short ticks on its negative side.
    pub boundary: Option<Boundary>,
}

/// A car drawn as a rotated rectangle in a [`RoadSnapshot`].
#[derive(Debug, Clone, PartialEq)]
pub struct Car {
    /// Centre x \[m\].
    pub x: f64,
    /// Centre y \[m\].
    pub y: f64,
    /// Heading \[rad\], counter-clockwise from the +x axis.
    pub heading: f64,
    /// Length \[m\] (along the heading).
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
    /// Radius of a covering disk \[m\] centred on the car, drawn dashed.
    pub disk_radius: Option<f64>,
    /// Legend label (cars are identified by colour).
    pub label: String,
}

/// The road scene at one instant.
///
/// By convention `cars[0]` is the ego vehicle; `ego_path` is drawn in its
/// colour. Car `i` has the same colour in every snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadSnapshot {
    /// Time of the snapshot \[s\], shown in the panel title.
    pub time: f64,
    /// y of lane markings \[m\], drawn dashed.
    pub lane_lines: Vec<f64>,
    /// y of the two road edges \[m\], drawn solid.
    pub road_edges: (f64, f64),
    /// Visible stretch of road `(xmin, xmax)` \[m\].
    pub x_range: (f64, f64),
    /// Cars; `cars[0]` is the ego vehicle.
    pub cars: Vec<Car>,
    /// Ego positions so far.
    pub ego_path: Vec<(f64, f64)>,
    /// Without cars: written across the empty road (e.g. "no frame: the run
    /// ended at 4.6 s"). With cars: appended to the panel's time.
    pub note: Option<String>,
}

// ---------------------------------------------------------------------------
// Style constants
// ---------------------------------------------------------------------------

/// Colours for paths and series (tab10 without red and grey, which are
/// reserved for failures and obstacles).
const PALETTE: [RGBColor; 10] = [
    RGBColor(0x1f, 0x77, 0xb4), // blue
    RGBColor(0xff, 0x7f, 0x0e), // orange
    RGBColor(0x2c, 0xa0, 0x2c), // green
    RGBColor(0x94, 0x67, 0xbd), // purple
    RGBColor(0x8c, 0x56, 0x4b), // brown
    RGBColor(0xe3, 0x77, 0xc2), // pink
    RGBColor(0xbc, 0xbd, 0x22), // olive
    RGBColor(0x17, 0xbe, 0xcf), // cyan
    RGBColor(0x39, 0x3b, 0x79), // navy
    RGBColor(0x84, 0x3c, 0x39), // dark red-brown
];
/// Colours of the controllers of a [`RunMap`]: the palette without orange,
/// the colour of sensed obstacles.
const CONTROLLER_COLORS: [RGBColor; 8] = [
    RGBColor(0x1f, 0x77, 0xb4), // blue
    RGBColor(0x2c, 0xa0, 0x2c), // green
    RGBColor(0x94, 0x67, 0xbd), // purple
    RGBColor(0x8c, 0x56, 0x4b), // brown
    RGBColor(0xe3, 0x77, 0xc2), // pink
    RGBColor(0x17, 0xbe, 0xcf), // cyan
    RGBColor(0xbc, 0xbd, 0x22), // olive
    RGBColor(0x39, 0x3b, 0x79), // navy
];
/// Colours of cars by index.
const CAR_COLORS: [RGBColor; 6] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
];
const FAIL_RED: RGBColor = RGBColor(0xd6, 0x27, 0x28);
const GRID: RGBColor = RGBColor(0xe3, 0xe3, 0xe3);
const DISK_FILL: RGBColor = RGBColor(0xc8, 0xc8, 0xc8);
const DISK_EDGE: RGBColor = RGBColor(0x6e, 0x6e, 0x6e);
const SENSED_FILL: RGBColor = RGBColor(0xfd, 0xd0, 0xa2);
const SENSED_EDGE: RGBColor = RGBColor(0xd9, 0x5f, 0x02);
const POS_BLUE: RGBColor = RGBColor(0x1f, 0x77, 0xb4);
const NEG_RED: RGBColor = RGBColor(0xd6, 0x27, 0x28);
const ROAD_FILL: RGBColor = RGBColor(0xf0, 0xf0, 0xf0);
const LANE_GREY: RGBColor = RGBColor(0x70, 0x70, 0x70);
const TEXT: RGBColor = RGBColor(0x20, 0x20, 0x20);

const TITLE_PX: f64 = 16.0;
const LABEL_PX: f64 = 13.0;
const TICK_PX: f64 = 12.0;
const LEGEND_PX: f64 = 12.0;
/// Above this many samples, [`scatter_svg`] subsamples the +1 class.
const SCATTER_MAX_POINTS: usize = 20_000;
/// Legends list at most this many path / series labels.
const MAX_LEGEND_LABELS: usize = 12;

/// Internal supersampling: plotters' SVG backend writes integer coordinates,
/// so everything is drawn at `S`× and the root element's `width`/`height`
/// are the display size (the `viewBox` is the internal size). Layout code
/// works in display pixels; the drawing primitives multiply by `S`.
const S: f64 = 4.0;

type Root<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type Pt = (f64, f64);

// ---------------------------------------------------------------------------
// Validation helpers
// ---------------------------------------------------------------------------

fn check_num(v: f64, item: impl FnOnce() -> String, index: usize) -> Result<(), PlotError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(PlotError::NonFinite {
            item: item(),
            index,
        })
    }
}

fn check_pt(p: Pt, item: impl FnOnce() -> String, index: usize) -> Result<(), PlotError> {
    if p.0.is_finite() && p.1.is_finite() {
        Ok(())
    } else {
        Err(PlotError::NonFinite {
            item: item(),
            index,
        })
    }
}

fn check_pts(pts: &[Pt], item: impl Fn() -> String) -> Result<(), PlotError> {
    for (i, p) in pts.iter().enumerate() {
        check_pt(*p, &item, i)?;
    }
    Ok(())
}

fn check_disks(disks: &[Disk]) -> Result<(), PlotError> {
    for (i, d) in disks.iter().enumerate() {
        let name = || format!("disk \"{}\"", d.label);
        check_num(d.x, || format!("{} x", name()), i)?;
        check_num(d.y, || format!("{} y", name()), i)?;
        check_num(d.safe_radius, || format!("{} safe_radius", name()), i)?;
        check_num(
            d.physical_radius,
            || format!("{} physical_radius", name()),
            i,
        )?;
        if d.safe_radius < 0.0 || d.physical_radius < 0.0 {
            return Err(PlotError::Invalid {
                item: format!("disk {i} \"{}\"", d.label),
                reason: "negative radius".into(),
            });
        }
    }
    Ok(())
}

fn check_range(lo: f64, hi: f64, item: &str) -> Result<(), PlotError> {
    check_num(lo, || format!("{item} (min)"), 0)?;
    check_num(hi, || format!("{item} (max)"), 1)?;
    if lo < hi {
        Ok(())
    } else {
        Err(PlotError::Invalid {
            item: item.into(),
            reason: format!("min {lo} is not below max {hi}"),
        })
    }
}

// ---------------------------------------------------------------------------
// Rendering scaffold
// ---------------------------------------------------------------------------

/// Creates a white canvas, runs `draw` on it and returns the finished SVG.
fn render(
    size: (u32, u32),
    title: &str,
    draw: impl FnOnce(&Root) -> Result<(), PlotError>,
) -> Result<String, PlotError> {
    let mut buf = String::new();
    let internal = (
        (f64::from(size.0) * S) as u32,
        (f64::from(size.1) * S) as u32,
    );
    {
        let root = SVGBackend::with_string(&mut buf, internal).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    Ok(finish_svg(buf, title, size, internal))
}

/// Rewrites the root element (display size, internal viewBox, scaling
/// attributes) and adds a `<title>`.
fn finish_svg(buf: String, title: &str, size: (u32, u32), internal: (u32, u32)) -> String {
    let Some(end) = buf.find('>') else {
        return buf;
    };
    let mut out = String::with_capacity(buf.len() + 300);
    out.push_str(&format!(
        "<svg width=\"{}\" height=\"{}\" viewBox=\"0 0 {} {}\" xmlns=\"http://www.w3.org/2000/svg\" \
         preserveAspectRatio=\"xMidYMid meet\" style=\"max-width:100%;height:auto\">\n",
        size.0, size.1, internal.0, internal.1
    ));
    if !title.is_empty() {
        out.push_str("<title>");
        out.push_str(&xml_escape(title));
        out.push_str("</title>");
    }
    out.push_str(&compact(&buf[end + 1..]));
    out
}

// ---------------------------------------------------------------------------
// Compact output
// ---------------------------------------------------------------------------

/// The value of attribute `name` in one element line of plotters' output.
fn attr<'a>(line: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let i = line.find(&key)? + key.len();
    let j = i + line[i..].find('"')?;
    Some(&line[i..j])
}

/// `x,y x,y ...` of a `points` attribute.
fn parse_points(p: &str) -> Vec<(i64, i64)> {
    p.split_whitespace()
        .filter_map(|xy| {
            let (x, y) = xy.split_once(',')?;
            Some((x.parse().ok()?, y.parse().ok()?))
        })
        .collect()
}

/// Appends `v` to path data, with a space only where the sign does not separate it.
fn push_num(d: &mut String, v: i64) {
    if v >= 0 && d.ends_with(|c: char| c.is_ascii_digit()) {
        d.push(' ');
    }
    let _ = write!(d, "{v}");
}

/// Path data `m x y dx dy ...` for `pts` starting from the current point `cur`
/// (relative moves; after `m` further pairs are implicit relative line-tos).
fn push_subpath(d: &mut String, pts: &[(i64, i64)], cur: &mut (i64, i64)) {
    let Some(&first) = pts.first() else {
        return;
    };
    d.push('m');
    push_num(d, first.0 - cur.0);
    push_num(d, first.1 - cur.1);
    let mut last = first;
    for &p in &pts[1..] {
        push_num(d, p.0 - last.0);
        push_num(d, p.1 - last.1);
        last = p;
    }
    *cur = last;
}

/// A run of consecutive elements being merged into one `<path>`.
enum Pending {
    None,
    /// Polylines of one stroke style: `(opacity, stroke, width)`, path data, current point.
    Lines(String, String, (i64, i64)),
    /// Filled dots of one style: `(opacity, fill, r)` and their centres.
    Dots(String, Vec<(i64, i64)>),
}

fn flush(out: &mut String, pending: &mut Pending) {
    match std::mem::replace(pending, Pending::None) {
        Pending::None => {}
        Pending::Lines(head, d, _) => {
            let _ = writeln!(out, "<path fill=\"none\"{head} d=\"{d}\"/>");
        }
        Pending::Dots(head, mut pts) => {
            // Same colour and size: the order does not show; sorted, the moves are short.
            pts.sort_unstable_by_key(|p| (p.1, p.0));
            let mut d = String::with_capacity(pts.len() * 8);
            let mut cur = (0, 0);
            for p in pts {
                push_subpath(&mut d, &[p], &mut cur);
                d.push_str("h0");
            }
            let _ = writeln!(
                out,
                "<path fill=\"none\"{head} stroke-linecap=\"round\" d=\"{d}\"/>"
            );
        }
    }
}

/// Rewrites plotters' one-element-per-line SVG body compactly, without
/// changing what it draws: consecutive polylines of one stroke style become
/// one `<path>` with relative coordinates, consecutive filled circles of one
/// style one `<path>` of round dots, polygons paths with relative
/// coordinates; `opacity="1"` is dropped and font sizes are rounded to 0.01.
fn compact(body: &str) -> String {
    let mut out = String::with_capacity(body.len() / 2);
    let mut pending = Pending::None;
    for line in body.lines() {
        let opacity = |l: &str| match attr(l, "opacity") {
            Some("1") | None => String::new(),
            Some(o) => format!(" opacity=\"{o}\""),
        };
        if line.starts_with("<polyline fill=\"none\"") {
            if let (Some(c), Some(w), Some(p)) = (
                attr(line, "stroke"),
                attr(line, "stroke-width"),
                attr(line, "points"),
            ) {
                let head = format!("{} stroke=\"{c}\" stroke-width=\"{w}\"", opacity(line));
                let pts = parse_points(p);
                if !matches!(&pending, Pending::Lines(h, _, _) if *h == head) {
                    flush(&mut out, &mut pending);
                    pending = Pending::Lines(head, String::new(), (0, 0));
                }
                if let Pending::Lines(_, d, cur) = &mut pending {
                    push_subpath(d, &pts, cur);
                }
                continue;
            }
        } else if line.starts_with("<circle ")
            && attr(line, "stroke") == Some("none")
            && let (Some(x), Some(y), Some(r), Some(c)) = (
                attr(line, "cx").and_then(|v| v.parse::<i64>().ok()),
                attr(line, "cy").and_then(|v| v.parse::<i64>().ok()),
                attr(line, "r").and_then(|v| v.parse::<i64>().ok()),
                attr(line, "fill").filter(|c| *c != "none"),
            )
        {
            {
                let head = format!(
                    "{} stroke=\"{c}\" stroke-width=\"{}\"",
                    opacity(line),
                    2 * r
                );
                if !matches!(&pending, Pending::Dots(h, _) if *h == head) {
                    flush(&mut out, &mut pending);
                    pending = Pending::Dots(head, Vec::new());
                }
                if let Pending::Dots(_, pts) = &mut pending {
                    pts.push((x, y));
                }
                continue;
            }
        }
        flush(&mut out, &mut pending);
        if line.starts_with("<polygon ")
            && let (Some(c), Some(p)) = (attr(line, "fill"), attr(line, "points"))
        {
            let mut d = String::new();
            push_subpath(&mut d, &parse_points(p), &mut (0, 0));
            let _ = writeln!(out, "<path{} fill=\"{c}\" d=\"{d}z\"/>", opacity(line));
            continue;
        }
        let mut l = line.replace(" opacity=\"1\"", "");
        if let Some(fs) = attr(&l, "font-size").and_then(|v| v.parse::<f64>().ok()) {
            let old = format!(
                " font-size=\"{}\"",
                attr(&l, "font-size").unwrap_or_default()
            );
            l = l.replace(
                &old,
                &format!(" font-size=\"{}\"", (fs * 100.0).round() / 100.0),
            );
        }
        out.push_str(&l);
        out.push('\n');
    }
    flush(&mut out, &mut pending);
    out
}

fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '&' => o.push_str("&amp;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c => o.push(c),
        }
    }
    o
}

/// Number formatting for tick labels: shortest representation, true minus.
fn fmt_num(v: f64) -> String {
    if v.abs() < 1e-9 {
        return "0".into();
    }
    let r = (v * 1e6).round() / 1e6;
    let s = format!("{r}");
    s.replace('-', "\u{2212}")
}

/// Estimated rendered width of `s` at `px` font size (sans-serif average).
fn text_width(s: &str, px: f64) -> f64 {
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

/// Text style whose SVG `font-size` is `px` (plotters divides by 1.24).
fn style(px: f64, color: RGBColor, h: HPos, v: VPos, bold: bool) -> TextStyle<'static> {
    let fs = if bold {
        FontStyle::Bold
    } else {
        FontStyle::Normal
    };
    TextStyle {
        font: FontDesc::new(FontFamily::SansSerif, px * S * 1.24, fs),
        color: color.to_backend_color(),
        pos: Pos::new(h, v),
    }
}

fn text(root: &Root, s: &str, at: Pt, st: &TextStyle) -> Result<(), PlotError> {
    if s.is_empty() {
        return Ok(());
    }
    root.draw_text(s, st, ipt(at))?;
    Ok(())
}

fn title_text(root: &Root, s: &str, width: u32) -> Result<(), PlotError> {
    text(
        root,
        s,
        (f64::from(width) / 2.0, 10.0),
        &style(TITLE_PX, TEXT, HPos::Center, VPos::Top, true),
    )
}

/// Display pixels to internal backend coordinates.
fn ipt(p: Pt) -> (i32, i32) {
    ((p.0 * S).round() as i32, (p.1 * S).round() as i32)
}

/// Shape style with a stroke width in display pixels.
fn shape(color: RGBAColor, filled: bool, width: f64) -> ShapeStyle {
    ShapeStyle {
        color,
        filled,
        stroke_width: (width * S).round() as u32,
    }
}

/// Sub-area of `root` at display-pixel position and size.
fn sub_area<'a>(root: &Root<'a>, x: f64, y: f64, w: f64, h: f64) -> Root<'a> {
    root.clone().shrink(
        ((x * S).round() as i32, (y * S).round() as i32),
        ((w * S).round() as u32, (h * S).round() as u32),
    )
}

/// Polyline in pixel coordinates, simplified by [`simplify`].
fn stroke(root: &Root, pts: &[Pt], color: RGBAColor, width: f64) -> Result<(), PlotError> {
    let v = simplify(pts);
    if v.len() < 2 {
        return Ok(());
    }
    root.draw(&PathElement::new(v, shape(color, false, width)))?;
    Ok(())
}

/// Points closer than this to the last kept one are dropped (display px).
const DECIMATE_PX: f64 = 0.75;
/// Douglas–Peucker tolerance (display px): a kept line deviates less than this.
const SIMPLIFY_PX: f64 = 0.2;

/// A polyline in internal coordinates with what does not show removed: points
/// closer than [`DECIMATE_PX`] to the last kept point (the last point is
/// always kept), then the points within [`SIMPLIFY_PX`] of the chord of their
/// neighbours (Douglas–Peucker).
fn simplify(pts: &[Pt]) -> Vec<(i32, i32)> {
    let mut kept: Vec<Pt> = Vec::with_capacity(pts.len());
    for (i, &p) in pts.iter().enumerate() {
        let close = kept
            .last()
            .is_some_and(|q| (p.0 - q.0).hypot(p.1 - q.1) < DECIMATE_PX);
        if !close {
            kept.push(p);
        } else if i + 1 == pts.len() {
            // The end point is exact: it replaces a close predecessor (not the start).
            match kept.len() {
                1 => kept.push(p),
                _ => {
                    if let Some(q) = kept.last_mut() {
                        *q = p;
                    }
                }
            }
        }
    }
    let n = kept.len();
    let mut keep = vec![n <= 2; n];
    if n > 2 {
        keep[0] = true;
        keep[n - 1] = true;
        let mut stack = vec![(0usize, n - 1)];
        while let Some((a, b)) = stack.pop() {
            if b <= a + 1 {
                continue;
            }
            let (pa, pb) = (kept[a], kept[b]);
            let (dx, dy) = (pb.0 - pa.0, pb.1 - pa.1);
            let len = dx.hypot(dy);
            let (mut worst, mut at) = (-1.0, a);
            for (k, p) in kept.iter().enumerate().take(b).skip(a + 1) {
                let dist = if len < 1e-12 {
                    (p.0 - pa.0).hypot(p.1 - pa.1)
                } else {
                    ((p.0 - pa.0) * dy - (p.1 - pa.1) * dx).abs() / len
                };
                if dist > worst {
                    (worst, at) = (dist, k);
                }
            }
            if worst > SIMPLIFY_PX {
                keep[at] = true;
                stack.push((a, at));
                stack.push((at, b));
            }
        }
    }
    let mut v: Vec<(i32, i32)> = Vec::with_capacity(n);
    for (p, k) in kept.iter().zip(&keep) {
        let q = ipt(*p);
        if *k && v.last() != Some(&q) {
            v.push(q);
        }
    }
    v
}

/// Dashed polyline in pixel coordinates (each dash is one short polyline).
fn dashed(
    root: &Root,
    pts: &[Pt],
    color: RGBAColor,
    width: f64,
    dash: f64,
    gap: f64,
) -> Result<(), PlotError> {
    patterned(root, pts, color, width, &[dash, gap])
}

/// Polyline in pixel coordinates drawn with `pattern` (lengths on, off, on,
/// off, ... in display px, repeated; empty: solid).
fn patterned(
    root: &Root,
    pts: &[Pt],
    color: RGBAColor,
    width: f64,
    pattern: &[f64],
) -> Result<(), PlotError> {
    if pattern.is_empty() {
        return stroke(root, pts, color, width);
    }
    if pts.len() < 2 {
        return Ok(());
    }
    let mut k = 0;
    let mut on = true;
    let mut remaining = pattern[0];
    let mut cur: Vec<Pt> = vec![pts[0]];
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let mut start = a;
        let mut len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        while len > 1e-9 {
            let step = remaining.min(len);
            let f = step / len;
            let p = (start.0 + (b.0 - start.0) * f, start.1 + (b.1 - start.1) * f);
            if on {
                cur.push(p);
            }
            len -= step;
            remaining -= step;
            start = p;
            if remaining <= 1e-9 {
                if on {
                    stroke(root, &cur, color, width)?;
                    cur.clear();
                }
                on = !on;
                k = (k + 1) % pattern.len();
                remaining = pattern[k];
                if on {
                    cur.push(start);
                }
            }
        }
    }
    if on {
        stroke(root, &cur, color, width)?;
    }
    Ok(())
}

fn fill_polygon(root: &Root, pts: &[Pt], color: RGBAColor) -> Result<(), PlotError> {
    if pts.len() < 3 {
        return Ok(());
    }
    let v: Vec<(i32, i32)> = pts.iter().map(|p| ipt(*p)).collect();
    root.draw(&Polygon::new(v, shape(color, true, 0.0)))?;
    Ok(())
}

fn closed(pts: &[Pt]) -> Vec<Pt> {
    let mut v = pts.to_vec();
    if let Some(&f) = pts.first() {
        v.push(f);
    }
    v
}

/// Pixel rectangle (left, top, right, bottom).
#[derive(Debug, Clone, Copy)]
struct Rect {
    l: f64,
    t: f64,
    r: f64,
    b: f64,
}

impl Rect {
    fn contains(&self, p: Pt) -> bool {
        p.0 >= self.l - 0.5 && p.0 <= self.r + 0.5 && p.1 >= self.t - 0.5 && p.1 <= self.b + 0.5
    }
}

/// Clips a polyline to `rc`; returns the visible pieces.
fn clip_polyline(pts: &[Pt], rc: Rect) -> Vec<Vec<Pt>> {
    let mut out: Vec<Vec<Pt>> = Vec::new();
    let mut cur: Vec<Pt> = Vec::new();
    if pts.len() == 1 {
        return out;
    }
    for w in pts.windows(2) {
        match clip_segment(w[0], w[1], rc) {
            Some((p, q, cut_end)) => {
                if cur.is_empty() {
                    cur.push(p);
                } else if cur.last() != Some(&p) {
                    out.push(std::mem::take(&mut cur));
                    cur.push(p);
                }
                cur.push(q);
                if cut_end {
                    out.push(std::mem::take(&mut cur));
                }
            }
            None => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out.retain(|v| v.len() >= 2);
    out
}

/// Liang–Barsky; returns the visible part and whether the end was cut.
fn clip_segment(a: Pt, b: Pt, rc: Rect) -> Option<(Pt, Pt, bool)> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let mut t0 = 0.0_f64;
    let mut t1 = 1.0_f64;
    for (p, q) in [
        (-dx, a.0 - rc.l),
        (dx, rc.r - a.0),
        (-dy, a.1 - rc.t),
        (dy, rc.b - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let p = (a.0 + t0 * dx, a.1 + t0 * dy);
    let q = (a.0 + t1 * dx, a.1 + t1 * dy);
    Some((p, q, t1 < 1.0))
}

/// Sutherland–Hodgman clipping of a polygon to `rc`.
fn clip_polygon(pts: &[Pt], rc: Rect) -> Vec<Pt> {
    /// One clipping edge: a vertical (`x = v`) or horizontal (`y = v`) line
    /// and which side is inside.
    #[derive(Clone, Copy)]
    struct Edge {
        vertical: bool,
        v: f64,
        keep_greater: bool,
    }
    let inside = |p: Pt, e: Edge| {
        let c = if e.vertical { p.0 } else { p.1 };
        if e.keep_greater { c >= e.v } else { c <= e.v }
    };
    let cut = |a: Pt, b: Pt, e: Edge| {
        if e.vertical {
            lerp_x(a, b, e.v)
        } else {
            lerp_y(a, b, e.v)
        }
    };
    let edges = [
        Edge {
            vertical: true,
            v: rc.l,
            keep_greater: true,
        },
        Edge {
            vertical: true,
            v: rc.r,
            keep_greater: false,
        },
        Edge {
            vertical: false,
            v: rc.t,
            keep_greater: true,
        },
        Edge {
            vertical: false,
            v: rc.b,
            keep_greater: false,
        },
    ];
    let mut poly = pts.to_vec();
    for e in edges {
        let Some(&last) = poly.last() else {
            break;
        };
        let input = std::mem::take(&mut poly);
        let mut prev = last;
        for &p in &input {
            let (pi, qi) = (inside(p, e), inside(prev, e));
            if pi {
                if !qi {
                    poly.push(cut(prev, p, e));
                }
                poly.push(p);
            } else if qi {
                poly.push(cut(prev, p, e));
            }
            prev = p;
        }
    }
    poly
}

fn lerp_x(a: Pt, b: Pt, x: f64) -> Pt {
    let t = (x - a.0) / (b.0 - a.0);
    (x, a.1 + t * (b.1 - a.1))
}

fn lerp_y(a: Pt, b: Pt, y: f64) -> Pt {
    let t = (y - a.1) / (b.1 - a.1);
    (a.0 + t * (b.0 - a.0), y)
}

// ---------------------------------------------------------------------------
// Axes
// ---------------------------------------------------------------------------

/// Linear map from data coordinates to the pixel rectangle of a chart.
#[derive(Debug, Clone, Copy)]
struct Frame {
    x: (f64, f64),
    y: (f64, f64),
    rc: Rect,
}

impl Frame {
    fn map(&self, p: Pt) -> Pt {
        (
            self.rc.l + (p.0 - self.x.0) / (self.x.1 - self.x.0) * (self.rc.r - self.rc.l),
            self.rc.b - (p.1 - self.y.0) / (self.y.1 - self.y.0) * (self.rc.b - self.rc.t),
        )
    }
    fn map_all(&self, pts: &[Pt]) -> Vec<Pt> {
        pts.iter().map(|p| self.map(*p)).collect()
    }
    /// Pixels per data unit along x.
    fn sx(&self) -> f64 {
        (self.rc.r - self.rc.l) / (self.x.1 - self.x.0)
    }
    /// Pixels per data unit along y.
    fn sy(&self) -> f64 {
        (self.rc.b - self.rc.t) / (self.y.1 - self.y.0)
    }
    /// Clipped solid line through data points.
    fn line(&self, root: &Root, pts: &[Pt], c: RGBAColor, w: f64) -> Result<(), PlotError> {
        for piece in clip_polyline(&self.map_all(pts), self.rc) {
            stroke(root, &piece, c, w)?;
        }
        Ok(())
    }
    /// Clipped dashed line through data points.
    fn dashed_line(
        &self,
        root: &Root,
        pts: &[Pt],
        c: RGBAColor,
        w: f64,
        dash: f64,
        gap: f64,
    ) -> Result<(), PlotError> {
        for piece in clip_polyline(&self.map_all(pts), self.rc) {
            dashed(root, &piece, c, w, dash, gap)?;
        }
        Ok(())
    }
    /// Clipped line through data points with an on/off `pattern` (empty: solid).
    fn patterned_line(
        &self,
        root: &Root,
        pts: &[Pt],
        c: RGBAColor,
        w: f64,
        pattern: &[f64],
    ) -> Result<(), PlotError> {
        for piece in clip_polyline(&self.map_all(pts), self.rc) {
            patterned(root, &piece, c, w, pattern)?;
        }
        Ok(())
    }
    /// Clipped filled polygon from data points.
    fn polygon(&self, root: &Root, pts: &[Pt], c: RGBAColor) -> Result<(), PlotError> {
        let poly = clip_polygon(&self.map_all(pts), self.rc);
        fill_polygon(root, &poly, c)
    }
    /// Black box just outside the plotting area (its left and bottom sides
    /// coincide with the axis lines plotters draws).
    fn boxed(&self, root: &Root) -> Result<(), PlotError> {
        let d = 1.0 / S;
        let (l, t, r, b) = (self.rc.l - d, self.rc.t - d, self.rc.r + d, self.rc.b + d);
        stroke(
            root,
            &[(l, t), (r, t), (r, b), (l, b), (l, t)],
            BLACK.to_rgba(),
            1.0,
        )
    }
}

/// Circle of radius `r` (data units) around `c` as a closed polygon.
fn circle_pts(c: Pt, r: f64, n: usize) -> Vec<Pt> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}

/// Number of vertices for a circle of `r_px` pixels.
fn circle_segments(r_px: f64) -> usize {
    ((r_px * 1.5).ceil() as usize).clamp(48, 400)
}

/// Axis configuration for [`axes`].
struct AxisSpec<'s> {
    x_label: &'s str,
    y_label: &'s str,
    /// Draw tick labels on the x axis.
    x_ticks: bool,
    /// Maximum number of y ticks; `0` chooses from the panel height.
    y_ticks: usize,
    /// Label-area sizes (bottom, left) in display pixels.
    bottom: u32,
    left: u32,
    /// Margins (top, right) in display pixels.
    top: u32,
    right: u32,
}

/// Display pixels to internal pixels for plotters' integer sizes.
fn si(v: u32) -> u32 {
    (f64::from(v) * S) as u32
}

/// Plotting-area size for `area` with `spec`, measured from plotters' layout.
fn plot_dims(area: &Root, spec: &AxisSpec) -> Result<(f64, f64), PlotError> {
    let chart = builder(area, spec).build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    Ok((
        f64::from(xr.end - xr.start - 1) / S,
        f64::from(yr.end - yr.start - 1) / S,
    ))
}

fn builder<'a, 'b>(area: &'a Root<'b>, spec: &AxisSpec) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
    let mut b = ChartBuilder::on(area);
    b.margin_top(si(spec.top))
        .margin_right(si(spec.right))
        .margin_left(0)
        .margin_bottom(0)
        .x_label_area_size(si(spec.bottom))
        .y_label_area_size(si(spec.left));
    b
}

/// Draws grid, ticks, tick labels and axis labels; returns the data→pixel
/// frame of the plotting area.
fn axes(area: &Root, spec: &AxisSpec, x: (f64, f64), y: (f64, f64)) -> Result<Frame, PlotError> {
    let mut chart = builder(area, spec).build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let rc = Rect {
        l: f64::from(xr.start) / S,
        r: f64::from(xr.end - 1) / S,
        t: f64::from(yr.start) / S,
        b: f64::from(yr.end - 1) / S,
    };
    let nx = (((rc.r - rc.l) / 80.0) as usize).clamp(3, 12);
    let ny = if spec.y_ticks > 0 {
        spec.y_ticks
    } else {
        (((rc.b - rc.t) / 45.0) as usize).clamp(4, 10)
    };
    let fmt = |v: &f64| fmt_num(*v);
    let blank = |_: &f64| String::new();
    chart
        .configure_mesh()
        .x_labels(nx)
        .y_labels(ny)
        .x_label_formatter(if spec.x_ticks { &fmt } else { &blank })
        .y_label_formatter(&fmt)
        .x_desc(spec.x_label)
        .bold_line_style(shape(GRID.to_rgba(), false, 1.0))
        .light_line_style(TRANSPARENT)
        .axis_style(shape(BLACK.to_rgba(), false, 1.0))
        .label_style(style(TICK_PX, TEXT, HPos::Center, VPos::Center, false))
        .axis_desc_style(style(LABEL_PX, TEXT, HPos::Center, VPos::Center, false))
        .set_all_tick_mark_size(si(4))
        .draw()?;
    // The y label, rotated, with its top 3 px inside the area's left edge
    // (plotters centres it on the edge, so a standalone file cuts half of it).
    if !spec.y_label.is_empty() {
        let base = area.get_base_pixel();
        let at = (3.0, (rc.t + rc.b) / 2.0 - f64::from(base.1) / S);
        let st = style(LABEL_PX, TEXT, HPos::Center, VPos::Top, false)
            .transform(FontTransform::Rotate270);
        area.draw_text(spec.y_label, &st, ipt(at))?;
    }
    Ok(Frame { x, y, rc })
}

/// Data extent accumulator.
#[derive(Debug, Clone, Copy)]
struct Extent {
    x: (f64, f64),
    y: (f64, f64),
}

impl Extent {
    fn new() -> Self {
        Extent {
            x: (f64::INFINITY, f64::NEG_INFINITY),
            y: (f64::INFINITY, f64::NEG_INFINITY),
        }
    }
    fn add(&mut self, p: Pt) {
        self.x = (self.x.0.min(p.0), self.x.1.max(p.0));
        self.y = (self.y.0.min(p.1), self.y.1.max(p.1));
    }
    fn add_disk(&mut self, d: &Disk) {
        let r = d.safe_radius.max(d.physical_radius);
        self.add((d.x - r, d.y - r));
        self.add((d.x + r, d.y + r));
    }
    fn is_empty(&self) -> bool {
        self.x.0 > self.x.1
    }
    /// Padded (xmin, xmax, ymin, ymax); default square when empty.
    fn padded(&self, frac: f64) -> (f64, f64, f64, f64) {
        if self.is_empty() {
            return (-1.0, 1.0, -1.0, 1.0);
        }
        let span = (self.x.1 - self.x.0).max(self.y.1 - self.y.0);
        let pad = if span > 0.0 { span * frac } else { 1.0 };
        (
            self.x.0 - pad,
            self.x.1 + pad,
            self.y.0 - pad,
            self.y.1 + pad,
        )
    }
}

/// Enlarges `b` along one axis so that one data unit has the same pixel
/// length on both axes of a `pw`×`ph` plotting area.
fn equalize(b: (f64, f64, f64, f64), pw: f64, ph: f64) -> ((f64, f64), (f64, f64)) {
    let (dx, dy) = (b.1 - b.0, b.3 - b.2);
    let scale = (pw / dx).min(ph / dy);
    let (nx, ny) = (pw / scale, ph / scale);
    let (cx, cy) = ((b.0 + b.1) / 2.0, (b.2 + b.3) / 2.0);
    (
        (cx - nx / 2.0, cx + nx / 2.0),
        (cy - ny / 2.0, cy + ny / 2.0),
    )
}

/// Preferred plotting-area size (width, height) for data of aspect `dy/dx`.
fn equal_aspect_size(b: (f64, f64, f64, f64)) -> (f64, f64) {
    let ratio = (b.3 - b.2) / (b.1 - b.0);
    let (w_pref, w_min, w_max, h_min, h_max) = (560.0, 320.0, 760.0, 260.0, 660.0);
    let mut w: f64 = w_pref;
    let mut h = w * ratio;
    if h > h_max {
        h = h_max;
        w = (h / ratio).max(w_min);
    } else if h < h_min {
        w = (h_min / ratio).min(w_max);
        h = (w * ratio).max(h_min);
    }
    (w.round(), h.round())
}

// ---------------------------------------------------------------------------
// Markers and legends
// ---------------------------------------------------------------------------

fn star_pts(c: Pt, r: f64) -> Vec<Pt> {
    (0..10)
        .map(|i| {
            let rr = if i % 2 == 0 { r } else { r * 0.45 };
            let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / 5.0;
            (c.0 + rr * a.cos(), c.1 + rr * a.sin())
        })
        .collect()
}

fn draw_star(root: &Root, c: Pt, r: f64, fill: RGBColor) -> Result<(), PlotError> {
    let pts = star_pts(c, r);
    fill_polygon(root, &pts, fill.to_rgba())?;
    stroke(root, &closed(&pts), BLACK.to_rgba(), 1.0)
}

fn draw_x(root: &Root, c: Pt, h: f64, color: RGBColor, w: f64) -> Result<(), PlotError> {
    stroke(
        root,
        &[(c.0 - h, c.1 - h), (c.0 + h, c.1 + h)],
        color.to_rgba(),
        w,
    )?;
    stroke(
        root,
        &[(c.0 - h, c.1 + h), (c.0 + h, c.1 - h)],
        color.to_rgba(),
        w,
    )
}

fn draw_dot(root: &Root, c: Pt, r: f64, color: RGBAColor) -> Result<(), PlotError> {
    let r = (r * S).round() as i32;
    root.draw(&Circle::new(ipt(c), r, shape(color, true, 0.0)))?;
    Ok(())
}

/// Legend symbol.
#[derive(Debug, Clone, Copy)]
enum Swatch {
    Line(RGBColor, f64),
    Dashed(RGBColor, f64),
    Patch(RGBColor, RGBColor),
    Star(RGBColor),
    Cross(RGBColor),
    Dot(RGBColor, f64),
    Car(RGBColor),
    Pattern(RGBColor, f64, Dash),
    End(RunEnd, RGBColor),
    Start,
    Boundary,
}

struct Entry {
    swatch: Swatch,
    label: String,
}

fn entry(swatch: Swatch, label: impl Into<String>) -> Entry {
    Entry {
        swatch,
        label: label.into(),
    }
}

const SWATCH_W: f64 = 26.0;
const LEGEND_ROW: f64 = 18.0;

fn draw_swatch(root: &Root, s: Swatch, x: f64, y: f64) -> Result<(), PlotError> {
    let (x0, x1, xm) = (x, x + SWATCH_W, x + SWATCH_W / 2.0);
    match s {
        Swatch::Line(c, w) => stroke(root, &[(x0, y), (x1, y)], c.to_rgba(), w),
        Swatch::Dashed(c, w) => dashed(root, &[(x0, y), (x1, y)], c.to_rgba(), w, 5.0, 3.5),
        Swatch::Patch(f, e) => {
            let r = [
                (x0 + 3.0, y - 6.0),
                (x1 - 3.0, y - 6.0),
                (x1 - 3.0, y + 6.0),
                (x0 + 3.0, y + 6.0),
            ];
            fill_polygon(root, &r, f.to_rgba())?;
            stroke(root, &closed(&r), e.to_rgba(), 1.0)
        }
        Swatch::Star(c) => draw_star(root, (xm, y), 7.0, c),
        Swatch::Cross(c) => draw_x(root, (xm, y), 5.0, c, 2.0),
        Swatch::Dot(c, r) => draw_dot(root, (xm, y), r, c.to_rgba()),
        Swatch::Car(c) => {
            let r = [
                (x0 + 2.0, y - 4.5),
                (x1 - 2.0, y - 4.5),
                (x1 - 2.0, y + 4.5),
                (x0 + 2.0, y + 4.5),
            ];
            fill_polygon(root, &r, c.mix(0.85))?;
            stroke(root, &closed(&r), BLACK.to_rgba(), 1.0)
        }
        Swatch::Pattern(c, w, d) => {
            patterned(root, &[(x0, y), (x1, y)], c.to_rgba(), w, d.pattern())
        }
        Swatch::End(e, c) => draw_end(root, e, (xm, y), c),
        Swatch::Start => draw_start(root, (xm, y), 0.0),
        Swatch::Boundary => {
            stroke(
                root,
                &[(x0, y - 2.0), (x1, y - 2.0)],
                BOUNDARY.to_rgba(),
                2.2,
            )?;
            for k in 0..3 {
                let x = x0 + 4.0 + 9.0 * f64::from(k);
                stroke(root, &[(x, y - 2.0), (x, y + 4.0)], BOUNDARY.to_rgba(), 1.6)?;
            }
            Ok(())
        }
    }
}

/// Grey of legend markers whose colour is the run's.
const MARKER_GREY: RGBColor = RGBColor(0x9a, 0x9a, 0x9a);

/// Filled, black-edged polygon.
fn marker_polygon(root: &Root, pts: &[Pt], fill: RGBColor) -> Result<(), PlotError> {
    fill_polygon(root, pts, fill.to_rgba())?;
    stroke(root, &closed(pts), BLACK.to_rgba(), 1.2)
}

/// The end marker of `kind` at pixel `q` in colour `c` (infeasible: red cross).
fn draw_end(root: &Root, kind: RunEnd, q: Pt, c: RGBColor) -> Result<(), PlotError> {
    match kind {
        RunEnd::Arrived => {
            let pts: Vec<Pt> = (0..20)
                .map(|i| {
                    let a = std::f64::consts::TAU * f64::from(i) / 20.0;
                    (q.0 + 4.6 * a.cos(), q.1 + 4.6 * a.sin())
                })
                .collect();
            marker_polygon(root, &pts, c)
        }
        RunEnd::Infeasible => draw_x(root, q, 5.5, FAIL_RED, 2.5),
        RunEnd::Stalled => {
            let h = 4.2;
            marker_polygon(
                root,
                &[
                    (q.0 - h, q.1 - h),
                    (q.0 + h, q.1 - h),
                    (q.0 + h, q.1 + h),
                    (q.0 - h, q.1 + h),
                ],
                c,
            )
        }
        RunEnd::TimedOut => {
            let h = 5.6;
            marker_polygon(
                root,
                &[
                    (q.0, q.1 - h),
                    (q.0 + h, q.1),
                    (q.0, q.1 + h),
                    (q.0 - h, q.1),
                ],
                c,
            )
        }
    }
}

/// A white start triangle centred on pixel `q`, pointing along `heading`
/// (data radians: the pixel y axis points down).
fn draw_start(root: &Root, q: Pt, heading: f64) -> Result<(), PlotError> {
    let (s, c) = heading.sin_cos();
    let (d, n) = ((c, -s), (s, c));
    let pts = [
        (q.0 + 7.0 * d.0, q.1 + 7.0 * d.1),
        (q.0 - 4.5 * d.0 + 5.0 * n.0, q.1 - 4.5 * d.1 + 5.0 * n.1),
        (q.0 - 4.5 * d.0 - 5.0 * n.0, q.1 - 4.5 * d.1 - 5.0 * n.1),
    ];
    fill_polygon(root, &pts, WHITE.to_rgba())?;
    stroke(root, &closed(&pts), BLACK.to_rgba(), 1.4)
}

fn legend_width(entries: &[Entry]) -> f64 {
    let tw = entries
        .iter()
        .map(|e| text_width(&e.label, LEGEND_PX))
        .fold(0.0, f64::max);
    (tw + SWATCH_W + 24.0).ceil()
}

fn legend_height(entries: &[Entry]) -> f64 {
    entries.len() as f64 * LEGEND_ROW + 10.0
}

/// Vertical legend with a frame; top-left corner at (x, y).
fn legend_box(root: &Root, entries: &[Entry], x: f64, y: f64) -> Result<(), PlotError> {
    if entries.is_empty() {
        return Ok(());
    }
    let (w, h) = (legend_width(entries), legend_height(entries));
    let r = [(x, y), (x + w, y), (x + w, y + h), (x, y + h)];
    fill_polygon(root, &r, WHITE.to_rgba())?;
    stroke(root, &closed(&r), RGBColor(0xa0, 0xa0, 0xa0).to_rgba(), 1.0)?;
    let st = style(LEGEND_PX, TEXT, HPos::Left, VPos::Center, false);
    for (i, e) in entries.iter().enumerate() {
        let cy = y + 5.0 + LEGEND_ROW * (i as f64 + 0.5);
        draw_swatch(root, e.swatch, x + 7.0, cy)?;
        text(root, &e.label, (x + 7.0 + SWATCH_W + 6.0, cy), &st)?;
    }
    Ok(())
}

/// Width of a one-row legend.
fn legend_row_width(entries: &[Entry]) -> f64 {
    entries
        .iter()
        .map(|e| SWATCH_W + 6.0 + text_width(&e.label, LEGEND_PX) + 18.0)
        .sum::<f64>()
        - 18.0
}

/// One-row legend centred at (cx, cy).
fn legend_row(root: &Root, entries: &[Entry], cx: f64, cy: f64) -> Result<(), PlotError> {
    let st = style(LEGEND_PX, TEXT, HPos::Left, VPos::Center, false);
    let mut x = cx - legend_row_width(entries) / 2.0;
    for e in entries {
        draw_swatch(root, e.swatch, x, cy)?;
        x += SWATCH_W + 6.0;
        text(root, &e.label, (x, cy), &st)?;
        x += text_width(&e.label, LEGEND_PX) + 18.0;
    }
    Ok(())
}

/// Unique non-empty labels in order of first appearance.
fn unique_labels<'a>(labels: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut seen = HashSet::new();
    let mut out = Vec::new();
    for l in labels {
        if seen.insert(l) {
            out.push(l);
        }
    }
    out
}

fn color_of(labels: &[&str], label: &str) -> RGBColor {
    let i = labels.iter().position(|l| *l == label).unwrap_or(0);
    PALETTE[i % PALETTE.len()]
}

/// Legend entries for labelled lines, truncated after [`MAX_LEGEND_LABELS`].
fn label_entries(labels: &[&str], width: f64) -> Vec<Entry> {
    let mut v: Vec<Entry> = labels
        .iter()
        .filter(|l| !l.is_empty())
        .take(MAX_LEGEND_LABELS)
        .map(|l| entry(Swatch::Line(color_of(labels, l), width.max(2.0)), *l))
        .collect();
    let shown = v.len();
    let total = labels.iter().filter(|l| !l.is_empty()).count();
    if total > shown {
        v.push(entry(
            Swatch::Line(WHITE, 1.0),
            format!("… and {} more", total - shown),
        ));
    }
    v
}

// ---------------------------------------------------------------------------
// Disks (shared by map and scatter)
// ---------------------------------------------------------------------------

fn disk_colors(d: &Disk) -> (RGBColor, RGBColor) {
    if d.sensed {
        (SENSED_FILL, SENSED_EDGE)
    } else {
        (DISK_FILL, DISK_EDGE)
    }
}

fn disk_fills(root: &Root, f: &Frame, disks: &[Disk]) -> Result<(), PlotError> {
    for d in disks {
        if d.physical_radius > 0.0 {
            let n = circle_segments(d.physical_radius * f.sx());
            let pts = circle_pts((d.x, d.y), d.physical_radius, n);
            f.polygon(root, &pts, disk_colors(d).0.to_rgba())?;
        }
    }
    Ok(())
}

/// Physical outline (solid) and safe circle (dashed); `edge` overrides the
/// colour and uses 2 px lines (for drawing on top of dense data).
fn disk_outlines(
    root: &Root,
    f: &Frame,
    disks: &[Disk],
    edge: Option<RGBColor>,
) -> Result<(), PlotError> {
    for d in disks {
        let w = if d.sensed || edge.is_some() { 1.6 } else { 1.0 };
        let edge = edge.unwrap_or(disk_colors(d).1);
        if d.physical_radius > 0.0 {
            let n = circle_segments(d.physical_radius * f.sx());
            let pts = closed(&circle_pts((d.x, d.y), d.physical_radius, n));
            f.line(root, &pts, edge.to_rgba(), w)?;
        }
        if d.safe_radius > 0.0 {
            let n = circle_segments(d.safe_radius * f.sx());
            let pts = closed(&circle_pts((d.x, d.y), d.safe_radius, n));
            f.dashed_line(root, &pts, edge.to_rgba(), w, 6.0, 4.0)?;
        }
    }
    Ok(())
}

fn disk_labels(root: &Root, f: &Frame, disks: &[Disk]) -> Result<(), PlotError> {
    let st = style(11.0, TEXT, HPos::Center, VPos::Center, false);
    for d in disks {
        let c = f.map((d.x, d.y));
        if !d.label.is_empty() && f.rc.contains(c) {
            text(root, &d.label, c, &st)?;
        }
    }
    Ok(())
}

fn disk_entries(disks: &[Disk], edge: Option<RGBColor>) -> Vec<Entry> {
    let mut v = Vec::new();
    let e = |c: RGBColor| edge.unwrap_or(c);
    let any = |sensed: bool, f: fn(&Disk) -> bool| disks.iter().any(|d| d.sensed == sensed && f(d));
    if any(false, |d| d.physical_radius > 0.0) {
        v.push(entry(Swatch::Patch(DISK_FILL, e(DISK_EDGE)), "obstacle"));
    }
    if any(true, |d| d.physical_radius > 0.0) {
        v.push(entry(
            Swatch::Patch(SENSED_FILL, e(SENSED_EDGE)),
            "sensed obstacle",
        ));
    }
    if any(false, |d| d.safe_radius > 0.0) || any(true, |d| d.safe_radius > 0.0) {
        let c = if disks.iter().all(|d| d.sensed) {
            SENSED_EDGE
        } else {
            DISK_EDGE
        };
        v.push(entry(Swatch::Dashed(e(c), 1.2), "safe radius"));
    }
    v
}

// ---------------------------------------------------------------------------
// Map figure
// ---------------------------------------------------------------------------

/// Renders an x–y map: obstacles (filled physical disk, dashed safe circle,
/// orange when sensed, label at the centre), one coloured polyline per path
/// (colour per distinct label, legend on the right), destinations as stars,
/// failures as red X, the start as a black dot. Equal aspect ratio; axes in
/// metres.
pub fn map_svg(fig: &MapFigure) -> Result<String, PlotError> {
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
    let b = match fig.bounds {
        Some(b) => {
            check_range(b.0, b.1, "bounds x")?;
            check_range(b.2, b.3, "bounds y")?;
            b
        }
        None => {
            let mut e = Extent::new();
            fig.disks.iter().for_each(|d| e.add_disk(d));
            for p in &fig.paths {
                p.points.iter().for_each(|q| e.add(*q));
                p.failed_at
                    .iter()
                    .chain(p.destination.iter())
                    .for_each(|q| e.add(*q));
            }
            fig.start.iter().for_each(|q| e.add(*q));
            e.padded(0.05)
        }
    };

    // Legend
    let labels = unique_labels(fig.paths.iter().map(|p| p.label.as_str()));
    let many = fig.paths.len() > MAX_LEGEND_LABELS;
    let path_w = if many { 1.0 } else { 1.8 };
    let mut entries = label_entries(&labels, path_w);
    if fig.start.is_some() {
        entries.push(entry(Swatch::Dot(BLACK, 4.0), "start"));
    }
    if fig.paths.iter().any(|p| p.destination.is_some()) {
        entries.push(entry(
            Swatch::Star(RGBColor(0x9a, 0x9a, 0x9a)),
            "destination",
        ));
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

    let (svg_w, svg_h, spec) = equal_aspect_layout(b, &entries);
    render((svg_w, svg_h), &fig.title, |root| {
        let (f, legend_x) = map_frame(root, &fig.title, svg_w, &entries, &spec, b, &fig.disks)?;
        disk_outlines(root, &f, &fig.disks, None)?;
        let alpha = if many { 0.75 } else { 1.0 };
        for p in &fig.paths {
            let c = color_of(&labels, &p.label);
            f.line(root, &p.points, c.mix(alpha), path_w)?;
        }
        disk_labels(root, &f, &fig.disks)?;
        if let Some(s) = fig.start {
            let q = f.map(s);
            if f.rc.contains(q) {
                draw_dot(root, q, 4.5, BLACK.to_rgba())?;
            }
        }
        let label_dest = fig.paths.len() <= 20;
        for p in &fig.paths {
            if let Some(d) = p.destination {
                let q = f.map(d);
                if f.rc.contains(q) {
                    draw_star(
                        root,
                        q,
                        if many { 6.0 } else { 8.0 },
                        color_of(&labels, &p.label),
                    )?;
                    // Several runs to one destination would print their labels on
                    // top of each other; the legend names them instead.
                    let unique = fig.paths.iter().filter(|o| o.label == p.label).count() == 1
                        && fig
                            .paths
                            .iter()
                            .filter(|o| o.destination == Some(d))
                            .count()
                            == 1;
                    if label_dest && unique {
                        dest_label(root, &f, &p.label, q)?;
                    }
                }
            }
        }
        for p in &fig.paths {
            if let Some(x) = p.failed_at {
                let q = f.map(x);
                if f.rc.contains(q) {
                    draw_x(root, q, 5.5, FAIL_RED, 2.5)?;
                }
            }
        }
        f.boxed(root)?;
        legend_box(root, &entries, legend_x, f.rc.t)?;
        Ok(())
    })
}

/// Destination label up-right of the marker, flipped left / below when it
/// would leave the plotting area.
fn dest_label(root: &Root, f: &Frame, label: &str, q: Pt) -> Result<(), PlotError> {
    let w = text_width(label, LABEL_PX);
    let (x, h) = if q.0 + 7.0 + w > f.rc.r {
        (q.0 - 7.0, HPos::Right)
    } else {
        (q.0 + 7.0, HPos::Left)
    };
    let (y, v) = if q.1 - 5.0 - LABEL_PX < f.rc.t {
        (q.1 + 5.0, VPos::Top)
    } else {
        (q.1 - 5.0, VPos::Bottom)
    };
    text(root, label, (x, y), &style(LABEL_PX, TEXT, h, v, true))
}

/// A start `(x, y, heading)`.
type Pose = (f64, f64, f64);

/// Renders a [`RunMap`]: obstacles as in [`map_svg`]; one polyline per run,
/// coloured by controller (or by case when there is one controller) and styled
/// by case when several controllers share several cases; a white triangle at
/// each case's start pointing along its heading and a star at its
/// destination, both labelled with the case (the star takes the case's colour
/// when colours are per case); at each run's end the marker of its
/// [`RunEnd`]. The legend lists controllers (or cases), line styles, markers
/// with their counts, and obstacles.
pub fn run_map_svg(fig: &RunMap) -> Result<String, PlotError> {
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
    let by_controller = fig.controllers.len() > 1;
    let dash_by_case = by_controller && fig.cases.len() > 1;
    let color = |r: &MapRun| {
        if by_controller {
            CONTROLLER_COLORS[r.controller % CONTROLLER_COLORS.len()]
        } else {
            PALETTE[r.case % PALETTE.len()]
        }
    };
    let dash = |r: &MapRun| {
        if dash_by_case {
            Dash::ALL[r.case % Dash::ALL.len()]
        } else {
            Dash::Solid
        }
    };
    let b = match fig.bounds {
        Some(b) => {
            check_range(b.0, b.1, "bounds x")?;
            check_range(b.2, b.3, "bounds y")?;
            b
        }
        None => {
            let mut e = Extent::new();
            fig.disks.iter().for_each(|d| e.add_disk(d));
            for r in &fig.runs {
                r.points.iter().for_each(|q| e.add(*q));
                r.end.iter().for_each(|(_, q)| e.add(*q));
            }
            for c in &fig.cases {
                c.start.iter().for_each(|s| e.add((s.0, s.1)));
                c.destination.iter().for_each(|q| e.add(*q));
            }
            e.padded(0.05)
        }
    };

    // Starts and destinations, merged where cases share them.
    let mut starts: Vec<(Pose, Vec<&str>)> = Vec::new();
    let mut dests: Vec<((f64, f64), Vec<&str>, usize)> = Vec::new();
    for (k, c) in fig.cases.iter().enumerate() {
        if let Some(st) = c.start {
            match starts.iter_mut().find(|(p, _)| (p.0, p.1) == (st.0, st.1)) {
                Some((_, l)) => l.push(&c.label),
                None => starts.push((st, vec![&c.label])),
            }
        }
        if let Some(d) = c.destination {
            match dests.iter_mut().find(|(p, _, _)| *p == d) {
                Some((_, l, _)) => l.push(&c.label),
                None => dests.push((d, vec![&c.label], k)),
            }
        }
    }
    let label_of = |ls: &[&str]| {
        ls.iter()
            .filter(|l| !l.is_empty())
            .copied()
            .collect::<Vec<_>>()
            .join(", ")
    };

    // Legend.
    let mut entries = Vec::new();
    if by_controller {
        for (k, c) in fig.controllers.iter().enumerate() {
            entries.push(entry(
                Swatch::Line(CONTROLLER_COLORS[k % CONTROLLER_COLORS.len()], 2.2),
                c.clone(),
            ));
        }
    } else {
        for (k, c) in fig.cases.iter().enumerate().take(MAX_LEGEND_LABELS) {
            if fig.runs.iter().any(|r| r.case == k) && !c.label.is_empty() {
                entries.push(entry(
                    Swatch::Line(PALETTE[k % PALETTE.len()], 2.2),
                    c.label.clone(),
                ));
            }
        }
    }
    if dash_by_case {
        for (k, c) in fig.cases.iter().enumerate() {
            entries.push(entry(
                Swatch::Pattern(TEXT, 1.8, Dash::ALL[k % Dash::ALL.len()]),
                format!("case {}", c.label),
            ));
        }
    }
    if !starts.is_empty() {
        entries.push(entry(Swatch::Start, "start"));
    }
    if !dests.is_empty() {
        entries.push(entry(Swatch::Star(MARKER_GREY), "destination"));
    }
    for kind in RunEnd::ALL {
        let n = fig
            .runs
            .iter()
            .filter(|r| r.end.is_some_and(|(e, _)| e == kind))
            .count();
        if n > 0 {
            entries.push(entry(
                Swatch::End(kind, MARKER_GREY),
                format!("{} ({n})", kind.label()),
            ));
        }
    }
    entries.extend(disk_entries(&fig.disks, None));

    let (svg_w, svg_h, spec) = equal_aspect_layout(b, &entries);
    render((svg_w, svg_h), &fig.title, |root| {
        let (f, legend_x) = map_frame(root, &fig.title, svg_w, &entries, &spec, b, &fig.disks)?;
        disk_outlines(root, &f, &fig.disks, None)?;
        for r in &fig.runs {
            f.patterned_line(root, &r.points, color(r).to_rgba(), 1.8, dash(r).pattern())?;
        }
        disk_labels(root, &f, &fig.disks)?;
        let many_starts = starts.len() > 1;
        for (st, labels) in &starts {
            let q = f.map((st.0, st.1));
            if f.rc.contains(q) {
                draw_start(root, q, st.2)?;
                if many_starts {
                    marker_label(root, &f, &label_of(labels), q)?;
                }
            }
        }
        for (d, labels, k) in &dests {
            let q = f.map(*d);
            if f.rc.contains(q) {
                let c = if by_controller {
                    MARKER_GREY
                } else {
                    PALETTE[k % PALETTE.len()]
                };
                draw_star(root, q, 8.0, c)?;
                marker_label(root, &f, &label_of(labels), q)?;
            }
        }
        // Markers that would hide one another are moved aside, with a leader
        // line to the point they mark.
        let mut placed: Vec<Pt> = Vec::new();
        for r in &fig.runs {
            if let Some((kind, at)) = r.end {
                let q = f.map(at);
                if !f.rc.contains(q) {
                    continue;
                }
                let mut m = q;
                let mut k = 0;
                while k < 12 && placed.iter().any(|p| (p.0 - m.0).hypot(p.1 - m.1) < 8.5) {
                    let a = std::f64::consts::FRAC_PI_4
                        + std::f64::consts::FRAC_PI_2 * f64::from(k % 4);
                    let d = 10.0 * f64::from(1 + k / 4);
                    m = (q.0 + d * a.cos(), q.1 - d * a.sin());
                    k += 1;
                }
                if m != q {
                    stroke(root, &[q, m], TEXT.to_rgba(), 0.8)?;
                }
                draw_end(root, kind, m, color(r))?;
                placed.push(m);
            }
        }
        f.boxed(root)?;
        legend_box(root, &entries, legend_x, f.rc.t)?;
        Ok(())
    })
}

/// A marker's label up-right of it (flipped where it would leave the plot).
fn marker_label(root: &Root, f: &Frame, label: &str, q: Pt) -> Result<(), PlotError> {
    if label.is_empty() {
        return Ok(());
    }
    dest_label(root, f, label, q)
}

/// The frame of a map in the [`equal_aspect_layout`]: the title, the chart
/// area beside the legend, equal x and y scales over the bounds `b`, and the
/// physical disks filled (drawn first, under everything else). Returns the
/// frame and the legend's x.
fn map_frame(
    root: &Root,
    title: &str,
    svg_w: u32,
    entries: &[Entry],
    spec: &AxisSpec,
    b: (f64, f64, f64, f64),
    disks: &[Disk],
) -> Result<(Frame, f64), PlotError> {
    title_text(root, title, svg_w)?;
    let (area, legend_x) = chart_area(root, svg_w, entries);
    let (pw, ph) = plot_dims(&area, spec)?;
    let (xr, yr) = equalize(b, pw, ph);
    let f = axes(&area, spec, xr, yr)?;
    disk_fills(root, &f, disks)?;
    Ok((f, legend_x))
}

/// Canvas size and axis spec for an equal-aspect chart with a legend column.
fn equal_aspect_layout(
    b: (f64, f64, f64, f64),
    entries: &[Entry],
) -> (u32, u32, AxisSpec<'static>) {
    let spec = AxisSpec {
        x_label: "x [m]",
        y_label: "y [m]",
        x_ticks: true,
        y_ticks: 0,
        bottom: 46,
        left: 58,
        top: 8,
        right: 16,
    };
    let (pw, ph) = equal_aspect_size(b);
    let legend = if entries.is_empty() {
        0.0
    } else {
        legend_width(entries) + 12.0
    };
    let w = f64::from(spec.left + spec.right) + pw + legend + 14.0;
    let chart_h = f64::from(spec.top + spec.bottom) + ph;
    let h = TOP_TITLE + chart_h.max(legend_height(entries) + f64::from(spec.top) + 20.0);
    (w.round() as u32, h.round() as u32, spec)
}

/// Height reserved for the figure title.
const TOP_TITLE: f64 = 36.0;

/// Splits off the title band and the legend column; returns the chart area
/// and the legend's left x.
fn chart_area<'a>(root: &Root<'a>, svg_w: u32, entries: &[Entry]) -> (Root<'a>, f64) {
    let legend = if entries.is_empty() {
        0.0
    } else {
        legend_width(entries) + 12.0
    };
    let chart_w = (f64::from(svg_w) - legend - 14.0).round();
    let h = f64::from(root.dim_in_pixel().1) / S - TOP_TITLE;
    (sub_area(root, 0.0, TOP_TITLE, chart_w, h), chart_w + 8.0)
}

// ---------------------------------------------------------------------------
// Time figure
// ---------------------------------------------------------------------------

/// Renders vertically stacked time-series panels sharing one time axis. Each
/// panel draws its bounds as dashed lines; series are coloured by label
/// (consistent across panels) and drawn in their [`Dash`] style, their faded
/// parts thin and light grey, their [`RunEnd`] as a marker on the line. A
/// legend (labels when there is more than one, bounds, end markers, the
/// faded style) is drawn to the right of the top panel.
pub fn time_svg(fig: &TimeFigure) -> Result<String, PlotError> {
    for (pi, panel) in fig.panels.iter().enumerate() {
        for s in &panel.series {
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
        }
        if let Some((lo, hi)) = panel.bounds {
            check_num(
                lo,
                || format!("panel {pi} \"{}\" lower bound", panel.y_label),
                pi,
            )?;
            check_num(
                hi,
                || format!("panel {pi} \"{}\" upper bound", panel.y_label),
                pi,
            )?;
        }
        if let Some((lo, hi)) = panel.y_range {
            check_range(lo, hi, &format!("panel {pi} \"{}\" y range", panel.y_label))?;
        }
    }
    let empty = [TimePanel::default()];
    let panels: &[TimePanel] = if fig.panels.is_empty() {
        &empty
    } else {
        &fig.panels
    };

    // Shared time range.
    let mut t_rng = (f64::INFINITY, f64::NEG_INFINITY);
    for s in panels.iter().flat_map(|p| &p.series) {
        for t in &s.t {
            t_rng = (t_rng.0.min(*t), t_rng.1.max(*t));
        }
    }
    if t_rng.0 > t_rng.1 {
        t_rng = (0.0, 1.0);
    } else if t_rng.0 == t_rng.1 {
        t_rng = (t_rng.0 - 0.5, t_rng.1 + 0.5);
    } else if panels
        .iter()
        .flat_map(|p| &p.series)
        .any(|s| s.end.is_some())
    {
        // Room for end markers on the last sample.
        t_rng.1 += 0.015 * (t_rng.1 - t_rng.0);
    }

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
    let all_series = || panels.iter().flat_map(|p| &p.series);
    let mut entries = Vec::new();
    if labels.len() > 1 {
        entries = label_entries(&labels, line_w);
        for e in &mut entries {
            if let Some(s) = all_series().find(|s| s.label == e.label)
                && s.dash != Dash::Solid
            {
                e.swatch = Swatch::Pattern(color_of(&labels, &s.label), line_w.max(2.0), s.dash);
            }
        }
    }
    // Labels name runs when a label recurs across panels (one run's u1 and u2);
    // then the end markers are counted per run.
    let runs_labelled = panels.len() > 1
        && labels.iter().any(|l| {
            panels
                .iter()
                .filter(|p| p.series.iter().any(|s| s.label == *l))
                .count()
                > 1
        });
    for kind in RunEnd::ALL {
        let n = unique_labels(
            all_series()
                .filter(|s| s.end.is_some_and(|(e, _)| e == kind))
                .map(|s| s.label.as_str()),
        )
        .len();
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

    let (plot_w, plot_h) = (640.0, 170.0);
    let left = 64u32;
    let right = 16u32;
    let legend = if entries.is_empty() {
        0.0
    } else {
        legend_width(&entries) + 12.0
    };
    let chart_w = f64::from(left + right) + plot_w;
    let svg_w = (chart_w + legend + 10.0).round() as u32;
    let gap_top = 10u32;
    let mut heights: Vec<u32> = Vec::new();
    for i in 0..panels.len() {
        let bottom = if i + 1 == panels.len() { 46 } else { 8 };
        heights.push(gap_top + plot_h as u32 + bottom);
    }
    let body_h: u32 = heights.iter().sum();
    let body_h = body_h.max(legend_height(&entries) as u32 + 20);
    let svg_h = TOP_TITLE as u32 + body_h;

    render((svg_w, svg_h), &fig.title, |root| {
        title_text(root, &fig.title, svg_w)?;
        let mut y0 = TOP_TITLE as i32;
        let mut first_top = 0.0;
        for (i, panel) in panels.iter().enumerate() {
            let h = heights[i] as i32;
            let last = i + 1 == panels.len();
            let area = sub_area(root, 0.0, f64::from(y0), chart_w, f64::from(h));
            y0 += h;
            let spec = AxisSpec {
                x_label: if last { &fig.x_label } else { "" },
                y_label: &panel.y_label,
                x_ticks: last,
                y_ticks: 0,
                bottom: if last { 46 } else { 8 },
                left,
                top: gap_top,
                right,
            };
            let yr = match panel.y_range {
                Some(r) => r,
                None => fitted_y_range(panel),
            };
            let f = axes(&area, &spec, t_rng, yr)?;
            if i == 0 {
                first_top = f.rc.t;
            }
            if let Some((lo, hi)) = panel.bounds {
                for v in [lo, hi] {
                    f.dashed_line(
                        root,
                        &[(t_rng.0, v), (t_rng.1, v)],
                        BLACK.mix(0.7),
                        1.2,
                        7.0,
                        4.0,
                    )?;
                }
            }
            for s in &panel.series {
                let pts: Vec<Pt> = s.t.iter().copied().zip(s.y.iter().copied()).collect();
                let split = s
                    .faded_after
                    .map_or(pts.len(), |tf| s.t.partition_point(|t| *t < tf));
                if split < pts.len() {
                    // From the last sample before the fade, so that the lines join.
                    f.line(root, &pts[split.saturating_sub(1)..], FADED.to_rgba(), 1.0)?;
                }
            }
            for s in &panel.series {
                let pts: Vec<Pt> = s.t.iter().copied().zip(s.y.iter().copied()).collect();
                let split = s
                    .faded_after
                    .map_or(pts.len(), |tf| s.t.partition_point(|t| *t <= tf));
                let c = color_of(&labels, &s.label).to_rgba();
                f.patterned_line(root, &pts[..split], c, line_w, s.dash.pattern())?;
            }
            for s in &panel.series {
                if let Some((kind, t)) = s.end
                    && let Some(y) = value_at(&s.t, &s.y, t)
                {
                    let q = f.map((t, y));
                    if f.rc.contains(q) {
                        draw_end(root, kind, q, color_of(&labels, &s.label))?;
                    }
                }
            }
            f.boxed(root)?;
        }
        legend_box(root, &entries, chart_w + 2.0, first_top)?;
        Ok(())
    })
}

/// Colour of faded series parts.
const FADED: RGBColor = RGBColor(0xb8, 0xb8, 0xb8);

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

// ---------------------------------------------------------------------------
// Scatter figure
// ---------------------------------------------------------------------------

/// Renders labelled samples in the x–y plane: feasible (+1) as small blue
/// dots, infeasible (−1) as red dots on top, obstacle disks underneath with
/// their outlines on top; equal aspect; legend with class counts.
///
/// With more than 20,000 samples all −1 samples are drawn but only every
/// k-th +1 sample (deterministic stride); the title and legend say so.
/// Samples falling on the same output pixel as an already drawn sample of
/// the same class are skipped (no visible difference, smaller file).
pub fn scatter_svg(fig: &ScatterFigure) -> Result<String, PlotError> {
    check_disks(&fig.disks)?;
    for (i, p) in fig.points.iter().enumerate() {
        check_pt((p.0, p.1), || "scatter points".into(), i)?;
        if p.2 != 1 && p.2 != -1 {
            return Err(PlotError::Invalid {
                item: format!("scatter point {i} label"),
                reason: format!("label must be +1 or -1, got {}", p.2),
            });
        }
    }
    let n_pos = fig.points.iter().filter(|p| p.2 > 0).count();
    let n_neg = fig.points.len() - n_pos;
    let stride = if fig.points.len() > SCATTER_MAX_POINTS && n_pos > 0 {
        let budget = SCATTER_MAX_POINTS.saturating_sub(n_neg).max(2_000);
        n_pos.div_ceil(budget).max(1)
    } else {
        1
    };
    let title = if stride > 1 {
        format!(
            "{} (every {} feasible sample shown)",
            fig.title,
            ordinal(stride)
        )
    } else {
        fig.title.clone()
    };

    let mut e = Extent::new();
    fig.points.iter().for_each(|p| e.add((p.0, p.1)));
    fig.disks.iter().for_each(|d| e.add_disk(d));
    let b = e.padded(0.03);

    let pos_label = if stride > 1 {
        format!(
            "feasible (+1): {} ({} shown)",
            thousands(n_pos),
            thousands(n_pos.div_ceil(stride))
        )
    } else {
        format!("feasible (+1): {}", thousands(n_pos))
    };
    let mut entries = vec![
        entry(Swatch::Dot(POS_BLUE, 2.0), pos_label),
        entry(
            Swatch::Dot(NEG_RED, 3.0),
            format!("infeasible (\u{2212}1): {}", thousands(n_neg)),
        ),
    ];
    entries.extend(disk_entries(&fig.disks, Some(BLACK)));
    if let Some(bd) = &fig.boundary {
        for (k, l) in bd.lines.iter().enumerate() {
            check_pts(l, || format!("boundary line {k}"))?;
        }
        entries.push(entry(Swatch::Boundary, bd.label.clone()));
    }

    let (svg_w, svg_h, spec) = equal_aspect_layout(b, &entries);
    render((svg_w, svg_h), &title, |root| {
        let (f, legend_x) = map_frame(root, &title, svg_w, &entries, &spec, b, &fig.disks)?;

        // Skip samples landing on an already-used display pixel of their class.
        let key = |q: Pt| (q.0.round() as i32, q.1.round() as i32);
        let mut seen: HashSet<(i32, i32)> = HashSet::new();
        let blue = POS_BLUE.mix(0.7);
        for p in fig.points.iter().filter(|p| p.2 > 0).step_by(stride) {
            let q = f.map((p.0, p.1));
            if f.rc.contains(q) && seen.insert(key(q)) {
                draw_dot(root, q, 1.1, blue)?;
            }
        }
        seen.clear();
        let red = NEG_RED.mix(0.85);
        for p in fig.points.iter().filter(|p| p.2 < 0) {
            let q = f.map((p.0, p.1));
            if f.rc.contains(q) && seen.insert(key(q)) {
                draw_dot(root, q, 1.8, red)?;
            }
        }
        disk_outlines(root, &f, &fig.disks, Some(BLACK))?;
        disk_labels(root, &f, &fig.disks)?;
        if let Some(bd) = &fig.boundary {
            for l in &bd.lines {
                boundary_line(root, &f, l)?;
            }
        }
        f.boxed(root)?;
        legend_box(root, &entries, legend_x, f.rc.t)?;
        Ok(())
    })
}

/// Length of a boundary's ticks into its negative side (display px).
const TICK_LEN: f64 = 6.0;

/// Colour of a [`Boundary`].
const BOUNDARY: RGBColor = RGBColor(0x5b, 0x21, 0x8f);

/// One boundary polyline (negative side on its left in data coordinates) with
/// a short tick into the negative side every 10 px.
fn boundary_line(root: &Root, f: &Frame, line: &[Pt]) -> Result<(), PlotError> {
    f.line(root, line, BOUNDARY.to_rgba(), 2.2)?;
    let px = f.map_all(line);
    let mut next = 5.0;
    let mut walked = 0.0;
    for w in px.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        while len > 1e-9 && next <= walked + len {
            let u = (next - walked) / len;
            let p = (a.0 + u * (b.0 - a.0), a.1 + u * (b.1 - a.1));
            // Left of travel in data coordinates is (dy, -dx) in pixels (y down).
            let n = ((b.1 - a.1) / len, -(b.0 - a.0) / len);
            let q = (p.0 + TICK_LEN * n.0, p.1 + TICK_LEN * n.1);
            if f.rc.contains(p) && f.rc.contains(q) {
                stroke(root, &[p, q], BOUNDARY.to_rgba(), 1.6)?;
            }
            next += 11.0;
        }
        walked += len;
    }
    Ok(())
}

/// The zero level set of `f` on an `n × n` grid over `x × y` (marching
/// squares, saddles resolved by the cell's mean), as polylines oriented so
/// that `f < 0` lies on their left (in data coordinates, y up).
pub fn zero_contour(
    f: &dyn Fn(f64, f64) -> f64,
    x: (f64, f64),
    y: (f64, f64),
    n: usize,
) -> Vec<Vec<(f64, f64)>> {
    use std::collections::HashMap;
    let n = n.max(2);
    let gx = |i: usize| x.0 + (x.1 - x.0) * i as f64 / n as f64;
    let gy = |j: usize| y.0 + (y.1 - y.0) * j as f64 / n as f64;
    let w = n + 1;
    let v: Vec<f64> = (0..w * w).map(|k| f(gx(k % w), gy(k / w))).collect();
    let at = |i: usize, j: usize| v[j * w + i];
    // An edge: (vertical, i, j) from corner (i, j) to (i + 1, j) or (i, j + 1).
    type Key = (bool, usize, usize);
    let point = |k: Key| -> (f64, f64) {
        let (i1, j1) = if k.0 { (k.1, k.2 + 1) } else { (k.1 + 1, k.2) };
        let (a, b) = (at(k.1, k.2), at(i1, j1));
        let u = if a == b { 0.5 } else { a / (a - b) };
        (
            gx(k.1) + u * (gx(i1) - gx(k.1)),
            gy(k.2) + u * (gy(j1) - gy(k.2)),
        )
    };
    let mut segs: Vec<(Key, Key)> = Vec::new();
    for j in 0..n {
        for i in 0..n {
            // Corners counter-clockwise; edge e joins corner e and e + 1.
            let c = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            let neg = c.map(|(a, b)| at(a, b) < 0.0);
            let e: [Key; 4] = [
                (false, i, j),
                (true, i + 1, j),
                (false, i, j + 1),
                (true, i, j),
            ];
            let cross: Vec<usize> = (0..4).filter(|&k| neg[k] != neg[(k + 1) % 4]).collect();
            let pairs: Vec<(usize, usize)> = match cross.len() {
                2 => vec![(cross[0], cross[1])],
                4 => {
                    let mean = c.iter().map(|&(a, b)| at(a, b)).sum::<f64>() / 4.0;
                    if neg[0] == (mean < 0.0) {
                        vec![(0, 1), (2, 3)]
                    } else {
                        vec![(3, 0), (1, 2)]
                    }
                }
                _ => Vec::new(),
            };
            let saddle = pairs.len() > 1;
            for (a, b) in pairs {
                let (p, q) = (point(e[a]), point(e[b]));
                let side = |k: usize| {
                    let cc = (gx(c[k].0), gy(c[k].1));
                    (q.0 - p.0) * (cc.1 - p.1) - (q.1 - p.1) * (cc.0 - p.0)
                };
                // The side of a corner tells the side of its sign: in a saddle the
                // corner the segment cuts off (shared by its two edges); else any
                // corner (each side holds one sign), the one farthest from the line.
                let corner = if saddle {
                    if (a + 1) % 4 == b { b } else { a }
                } else {
                    (0..4)
                        .max_by(|&i, &j| side(i).abs().total_cmp(&side(j).abs()))
                        .unwrap_or(0)
                };
                let left = side(corner) > 0.0;
                if left == neg[corner] {
                    segs.push((e[a], e[b]));
                } else {
                    segs.push((e[b], e[a]));
                }
            }
        }
    }
    // Chain the segments: each edge starts at most one segment.
    let mut from: HashMap<Key, usize> = HashMap::new();
    for (k, s) in segs.iter().enumerate() {
        from.insert(s.0, k);
    }
    let ends: std::collections::HashSet<Key> = segs.iter().map(|s| s.1).collect();
    let mut used = vec![false; segs.len()];
    let mut lines = Vec::new();
    let open: Vec<usize> = (0..segs.len())
        .filter(|&k| !ends.contains(&segs[k].0))
        .collect();
    for first in open.into_iter().chain(0..segs.len()) {
        if used[first] {
            continue;
        }
        let mut line = vec![point(segs[first].0)];
        let mut k = first;
        loop {
            used[k] = true;
            line.push(point(segs[k].1));
            match from.get(&segs[k].1) {
                Some(&nk) if !used[nk] => k = nk,
                _ => break,
            }
        }
        lines.push(line);
    }
    lines
}

fn ordinal(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    format!("{n}{suffix}")
}

/// `n` with a comma between groups of three digits: `1234567` → `"1,234,567"`.
pub fn thousands(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

// ---------------------------------------------------------------------------
// Road snapshots
// ---------------------------------------------------------------------------

/// Corners of a car rectangle in data coordinates.
fn car_corners(c: &Car) -> [Pt; 4] {
    let (s, co) = c.heading.sin_cos();
    let (hl, hw) = (c.length / 2.0, c.width / 2.0);
    let f = (co * hl, s * hl);
    let l = (-s * hw, co * hw);
    [
        (c.x + f.0 + l.0, c.y + f.1 + l.1),
        (c.x - f.0 + l.0, c.y - f.1 + l.1),
        (c.x - f.0 - l.0, c.y - f.1 - l.1),
        (c.x + f.0 - l.0, c.y + f.1 - l.1),
    ]
}

fn check_snapshot(i: usize, s: &RoadSnapshot) -> Result<(), PlotError> {
    check_num(s.time, || "snapshot time".into(), i)?;
    check_range(s.x_range.0, s.x_range.1, &format!("snapshot {i} x_range"))?;
    check_num(s.road_edges.0, || format!("snapshot {i} road_edges"), 0)?;
    check_num(s.road_edges.1, || format!("snapshot {i} road_edges"), 1)?;
    for (k, y) in s.lane_lines.iter().enumerate() {
        check_num(*y, || format!("snapshot {i} lane_lines"), k)?;
    }
    check_pts(&s.ego_path, || format!("snapshot {i} ego_path"))?;
    for (k, c) in s.cars.iter().enumerate() {
        let name = || format!("snapshot {i} car \"{}\"", c.label);
        for (v, field) in [
            (c.x, "x"),
            (c.y, "y"),
            (c.heading, "heading"),
            (c.length, "length"),
            (c.width, "width"),
            (c.disk_radius.unwrap_or(0.0), "disk_radius"),
        ] {
            check_num(v, || format!("{} {field}", name()), k)?;
        }
        if c.length <= 0.0 || c.width <= 0.0 || c.disk_radius.is_some_and(|r| r < 0.0) {
            return Err(PlotError::Invalid {
                item: name(),
                reason: "length and width must be positive, disk radius non-negative".into(),
            });
        }
    }
    Ok(())
}

/// Renders road snapshots (e.g. an overtaking manoeuvre) stacked vertically:
/// each panel is a strip of road with solid road edges, dashed lane markings,
/// cars as rotated rectangles (car `i` in the same colour in every panel,
/// `cars[0]` = ego), covering disks as dashed circles and the ego path so
/// far. All panels share the y range. Where the road would be too thin at
/// equal scale, the vertical axis is stretched and the panel title states the
/// factor (circles then appear as ellipses); otherwise the scale is equal.
pub fn road_snapshots_svg(title: &str, snaps: &[RoadSnapshot]) -> Result<String, PlotError> {
    for (i, s) in snaps.iter().enumerate() {
        check_snapshot(i, s)?;
    }
    let placeholder = [RoadSnapshot {
        time: 0.0,
        lane_lines: vec![],
        road_edges: (-1.0, 1.0),
        x_range: (0.0, 10.0),
        cars: vec![],
        ego_path: vec![],
        note: None,
    }];
    let is_empty = snaps.is_empty();
    let snaps: &[RoadSnapshot] = if is_empty { &placeholder } else { snaps };

    // Common y range: road edges, cars and their disks.
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut add = |y: f64| yr = (yr.0.min(y), yr.1.max(y));
    for s in snaps {
        add(s.road_edges.0);
        add(s.road_edges.1);
        for c in &s.cars {
            car_corners(c).iter().for_each(|p| add(p.1));
            if let Some(r) = c.disk_radius {
                add(c.y - r);
                add(c.y + r);
            }
        }
    }
    let pad = ((yr.1 - yr.0) * 0.06).max(0.25);
    let yr = (yr.0 - pad, yr.1 + pad);
    let dy = yr.1 - yr.0;

    let (left, right, top, bottom_mid, bottom_last) = (56u32, 20u32, 24u32, 26u32, 44u32);
    let svg_w = 900u32;
    let plot_w = f64::from(svg_w - left - right);
    let max_dx = snaps
        .iter()
        .map(|s| s.x_range.1 - s.x_range.0)
        .fold(0.0, f64::max);
    let natural_h = plot_w * dy / max_dx;
    let plot_h = natural_h.clamp(100.0, 240.0).round();

    // Legend (one row under the title).
    let mut car_labels: Vec<String> = Vec::new();
    for s in snaps {
        for (k, c) in s.cars.iter().enumerate() {
            if car_labels.len() <= k {
                car_labels.push(c.label.clone());
            }
        }
    }
    let mut entries: Vec<Entry> = car_labels
        .iter()
        .enumerate()
        .map(|(k, l)| entry(Swatch::Car(CAR_COLORS[k % CAR_COLORS.len()]), l.clone()))
        .collect();
    if snaps.iter().any(|s| s.ego_path.len() > 1) {
        entries.push(entry(Swatch::Line(CAR_COLORS[0], 1.8), "ego path"));
    }
    if snaps
        .iter()
        .flat_map(|s| &s.cars)
        .any(|c| c.disk_radius.is_some())
    {
        entries.push(entry(Swatch::Dashed(CAR_COLORS[1], 1.2), "covering disk"));
    }
    entries.push(entry(Swatch::Line(BLACK, 2.0), "road edge"));
    if snaps.iter().any(|s| !s.lane_lines.is_empty()) {
        entries.push(entry(Swatch::Dashed(LANE_GREY, 1.5), "lane marking"));
    }
    let legend_h = 24u32;

    let heights: Vec<u32> = (0..snaps.len())
        .map(|i| {
            let b = if i + 1 == snaps.len() {
                bottom_last
            } else {
                bottom_mid
            };
            top + plot_h as u32 + b
        })
        .collect();
    let svg_h = TOP_TITLE as u32 + legend_h + heights.iter().sum::<u32>() + 4;

    render((svg_w, svg_h), title, |root| {
        title_text(root, title, svg_w)?;
        legend_row(root, &entries, f64::from(svg_w) / 2.0, TOP_TITLE + 6.0)?;
        let mut y0 = (TOP_TITLE as u32 + legend_h) as i32;
        for (i, s) in snaps.iter().enumerate() {
            let last = i + 1 == snaps.len();
            let h = heights[i];
            let area = sub_area(root, 0.0, f64::from(y0), f64::from(svg_w), f64::from(h));
            y0 += h as i32;
            let spec = AxisSpec {
                x_label: if last { "x [m]" } else { "" },
                y_label: "y [m]",
                x_ticks: true,
                y_ticks: 6,
                bottom: if last { bottom_last } else { bottom_mid },
                left,
                top,
                right,
            };
            let (pw, ph) = plot_dims(&area, &spec)?;
            // x range: the snapshot's own, enlarged if y would be compressed.
            let (mut x0, mut x1) = s.x_range;
            let sy = ph / dy;
            if pw / (x1 - x0) > sy {
                let c = (x0 + x1) / 2.0;
                let half = pw / sy / 2.0;
                (x0, x1) = (c - half, c + half);
            }
            let f = axes(&area, &spec, (x0, x1), yr)?;
            let k = f.sy() / f.sx();
            let scale_note = if s.cars.is_empty() && s.note.is_some() {
                String::new()
            } else if k > 1.02 {
                format!("vertical scale \u{d7}{k:.1}")
            } else {
                "equal scale".into()
            };
            let head = if is_empty {
                "(no snapshots)".to_string()
            } else {
                match (&s.note, s.cars.is_empty()) {
                    (Some(n), false) => format!("t = {} s: {n}", fmt_num(s.time)),
                    _ => format!("t = {} s", fmt_num(s.time)),
                }
            };
            let (ta, tb) = (f.rc.l, f.rc.t - 6.0);
            text(
                root,
                &head,
                (ta, tb),
                &style(LABEL_PX, TEXT, HPos::Left, VPos::Bottom, true),
            )?;
            text(
                root,
                &scale_note,
                (f.rc.r, tb),
                &style(
                    11.0,
                    RGBColor(0x60, 0x60, 0x60),
                    HPos::Right,
                    VPos::Bottom,
                    false,
                ),
            )?;

            // Road surface and markings.
            let (e0, e1) = (
                s.road_edges.0.min(s.road_edges.1),
                s.road_edges.0.max(s.road_edges.1),
            );
            f.polygon(
                root,
                &[(x0, e0), (x1, e0), (x1, e1), (x0, e1)],
                ROAD_FILL.to_rgba(),
            )?;
            for y in &s.lane_lines {
                f.dashed_line(
                    root,
                    &[(x0, *y), (x1, *y)],
                    LANE_GREY.to_rgba(),
                    1.5,
                    14.0,
                    10.0,
                )?;
            }
            for y in [e0, e1] {
                f.line(root, &[(x0, y), (x1, y)], BLACK.to_rgba(), 2.0)?;
            }
            if let (Some(note), true) = (&s.note, s.cars.is_empty()) {
                let c = ((f.rc.l + f.rc.r) / 2.0, (f.rc.t + f.rc.b) / 2.0);
                let (hw, hh) = (text_width(note, LABEL_PX) / 2.0 + 12.0, LABEL_PX);
                let r = [
                    (c.0 - hw, c.1 - hh),
                    (c.0 + hw, c.1 - hh),
                    (c.0 + hw, c.1 + hh),
                    (c.0 - hw, c.1 + hh),
                ];
                fill_polygon(root, &r, WHITE.to_rgba())?;
                stroke(root, &closed(&r), LANE_GREY.to_rgba(), 1.0)?;
                text(
                    root,
                    note,
                    c,
                    &style(LABEL_PX, TEXT, HPos::Center, VPos::Center, true),
                )?;
                f.boxed(root)?;
                continue;
            }
            // Ego path, disks, cars.
            f.line(root, &s.ego_path, CAR_COLORS[0].mix(0.9), 1.8)?;
            for (kc, c) in s.cars.iter().enumerate() {
                let col = CAR_COLORS[kc % CAR_COLORS.len()];
                if let Some(r) = c.disk_radius.filter(|r| *r > 0.0) {
                    let n = circle_segments(r * f.sy());
                    let pts = closed(&circle_pts((c.x, c.y), r, n));
                    f.dashed_line(root, &pts, col.to_rgba(), 1.2, 6.0, 4.0)?;
                }
            }
            for (kc, c) in s.cars.iter().enumerate() {
                let col = CAR_COLORS[kc % CAR_COLORS.len()];
                let corners = car_corners(c);
                f.polygon(root, &corners, col.mix(0.85))?;
                let px: Vec<Pt> = closed(&f.map_all(&corners));
                for piece in clip_polyline(&px, f.rc) {
                    stroke(root, &piece, BLACK.to_rgba(), 1.0)?;
                }
                // Heading tick: centre to front.
                let (sn, cs) = c.heading.sin_cos();
                let front = (c.x + cs * c.length * 0.45, c.y + sn * c.length * 0.45);
                f.line(root, &[(c.x, c.y), front], WHITE.to_rgba(), 1.5)?;
            }
            f.boxed(root)?;
        }
        Ok(())
    })
}

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    fn well_formed(svg: &str) {
        assert!(svg.starts_with("<svg"), "does not start with <svg");
        // display size and a viewBox S times larger
        let attr = |name: &str| -> Vec<f64> {
            let i = svg.find(&format!(" {name}=\"")).expect(name) + name.len() + 3;
            let j = i + svg[i..].find('"').unwrap();
            svg[i..j].split(' ').map(|v| v.parse().unwrap()).collect()
        };
        let (w, h, vb) = (attr("width")[0], attr("height")[0], attr("viewBox"));
        assert!(w >= 300.0 && h >= 150.0, "{w}x{h}");
        assert_eq!(vb, vec![0.0, 0.0, w * S, h * S]);
        assert!(svg.trim_end().ends_with("</svg>"), "no closing </svg>");
        assert_eq!(svg.matches("<svg").count(), 1);
        assert_eq!(svg.matches("</svg>").count(), 1);
        assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
        assert_eq!(
            svg.matches("<title>").count(),
            svg.matches("</title>").count()
        );
    }

    fn disk(x: f64, y: f64, sensed: bool, label: &str) -> Disk {
        Disk {
            x,
            y,
            safe_radius: 1.5,
            physical_radius: 1.0,
            sensed,
            label: label.into(),
        }
    }

    fn map_fig() -> MapFigure {
        MapFigure {
            title: "Robot run & obstacles".into(),
            disks: vec![disk(5.0, 5.0, true, "O1"), disk(2.0, 8.0, false, "O2")],
            paths: vec![
                Path {
                    label: "a".into(),
                    points: (0..50).map(|i| (i as f64 * 0.2, i as f64 * 0.15)).collect(),
                    failed_at: None,
                    destination: Some((10.0, 7.5)),
                },
                Path {
                    label: "b".into(),
                    points: vec![(0.0, 0.0), (1.0, 3.0), (1.5, 6.0)],
                    failed_at: Some((1.5, 6.0)),
                    destination: Some((2.0, 10.0)),
                },
            ],
            start: Some((0.0, 0.0)),
            bounds: None,
        }
    }

    #[test]
    fn map_renders_title_legend_and_labels() {
        let svg = map_svg(&map_fig()).unwrap();
        well_formed(&svg);
        assert!(svg.contains("Robot run &amp; obstacles"));
        for l in [
            "start",
            "failure",
            "safe radius",
            "sensed obstacle",
            "x [m]",
            "y [m]",
            "O1",
        ] {
            assert!(svg.contains(l), "missing {l}");
        }
        assert!(svg.contains(">\na\n</text>"));
        assert!(svg.contains(">\nb\n</text>"));
    }

    #[test]
    fn map_equal_aspect() {
        let fig = MapFigure {
            title: "wide".into(),
            bounds: Some((0.0, 40.0, 0.0, 5.0)),
            ..map_fig()
        };
        let svg = map_svg(&fig).unwrap();
        well_formed(&svg);
    }

    #[test]
    fn map_nan_is_error_naming_path() {
        let mut fig = map_fig();
        fig.paths[1].points[2].1 = f64::NAN;
        let err = map_svg(&fig).unwrap_err();
        assert_eq!(
            err,
            PlotError::NonFinite {
                item: "path \"b\" points".into(),
                index: 2
            }
        );
        assert!(err.to_string().contains("\"b\""));
    }

    #[test]
    fn map_invalid_bounds() {
        let fig = MapFigure {
            bounds: Some((1.0, 0.0, 0.0, 1.0)),
            ..map_fig()
        };
        assert!(matches!(map_svg(&fig), Err(PlotError::Invalid { .. })));
    }

    #[test]
    fn empty_figures_render_axes() {
        let svg = map_svg(&MapFigure::default()).unwrap();
        well_formed(&svg);
        assert!(svg.contains("x [m]"));
        let svg = time_svg(&TimeFigure::default()).unwrap();
        well_formed(&svg);
        let svg = scatter_svg(&ScatterFigure::default()).unwrap();
        well_formed(&svg);
        let svg = road_snapshots_svg("empty road", &[]).unwrap();
        well_formed(&svg);
        assert!(svg.contains("no snapshots"));
    }

    #[test]
    fn many_paths_truncate_legend() {
        let paths = (0..40)
            .map(|i| Path {
                label: format!("ep {i}"),
                points: vec![(0.0, 0.0), (i as f64, 10.0)],
                failed_at: (i % 7 == 0).then_some((i as f64, 10.0)),
                destination: None,
            })
            .collect();
        let svg = map_svg(&MapFigure {
            title: "MC".into(),
            paths,
            ..MapFigure::default()
        })
        .unwrap();
        well_formed(&svg);
        assert!(svg.contains("and 28 more"));
        assert!(svg.contains("failure (6)"));
    }

    fn time_fig() -> TimeFigure {
        let t: Vec<f64> = (0..100).map(|i| i as f64 * 0.1).collect();
        let mk = |label: &str, k: f64| Series {
            label: label.into(),
            t: t.clone(),
            y: t.iter().map(|x| (x * k).sin()).collect(),
            ..Default::default()
        };
        TimeFigure {
            title: "Control inputs".into(),
            x_label: "t [s]".into(),
            panels: vec![
                TimePanel {
                    y_label: "u1 [m/s]".into(),
                    series: vec![mk("a", 1.0), mk("b", 2.0)],
                    bounds: Some((-1.0, 1.0)),
                    ..Default::default()
                },
                TimePanel {
                    y_label: "u2 [rad/s]".into(),
                    series: vec![mk("a", 0.5), mk("b", 3.0)],
                    bounds: Some((-0.8, 0.8)),
                    ..Default::default()
                },
            ],
            ..Default::default()
        }
    }

    #[test]
    fn time_renders() {
        let svg = time_svg(&time_fig()).unwrap();
        well_formed(&svg);
        for l in ["Control inputs", "t [s]", "u1 [m/s]", "u2 [rad/s]", "bound"] {
            assert!(svg.contains(l), "missing {l}");
        }
    }

    #[test]
    fn time_nan_and_length_errors() {
        let mut fig = time_fig();
        fig.panels[1].series[0].y[7] = f64::NAN;
        assert_eq!(
            time_svg(&fig).unwrap_err(),
            PlotError::NonFinite {
                item: "series \"a\" y".into(),
                index: 7
            }
        );
        let mut fig = time_fig();
        fig.panels[0].series[1].t.pop();
        assert!(matches!(
            time_svg(&fig),
            Err(PlotError::LengthMismatch {
                t_len: 99,
                y_len: 100,
                ..
            })
        ));
    }

    #[test]
    fn scatter_renders_and_subsamples() {
        let points: Vec<(f64, f64, i8)> = (0..50_000)
            .map(|i| {
                let x = (i % 250) as f64 * 0.04;
                let y = (i / 250) as f64 * 0.05;
                let lab = if (x - 5.0).powi(2) + (y - 5.0).powi(2) < 4.0 {
                    -1
                } else {
                    1
                };
                (x, y, lab)
            })
            .collect();
        let fig = ScatterFigure {
            title: "Training samples".into(),
            points,
            disks: vec![disk(5.0, 5.0, false, "")],
            boundary: None,
        };
        let svg = scatter_svg(&fig).unwrap();
        well_formed(&svg);
        assert!(svg.contains("Training samples"));
        assert!(svg.contains("feasible (+1)"));
        assert!(svg.contains("infeasible"));
        assert!(svg.contains("shown"));
        assert!(svg.matches("<circle").count() <= SCATTER_MAX_POINTS + 10);
        assert!(svg.len() < 3_000_000, "svg is {} bytes", svg.len());
    }

    #[test]
    fn scatter_errors() {
        let fig = ScatterFigure {
            title: "x".into(),
            points: vec![(0.0, 0.0, 1), (f64::INFINITY, 0.0, -1)],
            disks: vec![],
            boundary: None,
        };
        assert!(matches!(
            scatter_svg(&fig),
            Err(PlotError::NonFinite { index: 1, .. })
        ));
        let fig = ScatterFigure {
            title: "x".into(),
            points: vec![(0.0, 0.0, 0)],
            disks: vec![],
            boundary: None,
        };
        assert!(matches!(scatter_svg(&fig), Err(PlotError::Invalid { .. })));
    }

    fn snap(t: f64) -> RoadSnapshot {
        RoadSnapshot {
            time: t,
            lane_lines: vec![0.0],
            road_edges: (-3.5, 3.5),
            x_range: (0.0, 100.0),
            cars: vec![
                Car {
                    x: 10.0 + 8.0 * t,
                    y: -1.75,
                    heading: 0.1,
                    length: 4.5,
                    width: 1.8,
                    disk_radius: None,
                    label: "ego".into(),
                },
                Car {
                    x: 30.0 + 4.0 * t,
                    y: -1.75,
                    heading: 0.0,
                    length: 4.5,
                    width: 1.8,
                    disk_radius: Some(3.0),
                    label: "other".into(),
                },
            ],
            ego_path: vec![(0.0, -1.75), (10.0 + 8.0 * t, -1.75)],
            note: None,
        }
    }

    #[test]
    fn road_renders() {
        let snaps: Vec<_> = [1.0, 3.0, 7.0, 10.0].iter().map(|t| snap(*t)).collect();
        let svg = road_snapshots_svg("Overtaking", &snaps).unwrap();
        well_formed(&svg);
        for l in [
            "Overtaking",
            "t = 1 s",
            "t = 10 s",
            "ego",
            "other",
            "covering disk",
            "lane marking",
        ] {
            assert!(svg.contains(l), "missing {l}");
        }
    }

    #[test]
    fn road_nan_error() {
        let mut s = snap(1.0);
        s.cars[1].heading = f64::NAN;
        let err = road_snapshots_svg("x", &[s]).unwrap_err();
        assert!(err.to_string().contains("other"), "{err}");
    }

    #[test]
    fn zero_contour_is_closed_and_keeps_the_negative_side_on_its_left() {
        // f < 0 inside the unit circle: one closed loop, counter-clockwise.
        let f = |x: f64, y: f64| x * x + y * y - 1.0;
        let lines = zero_contour(&f, (-2.0, 2.0), (-2.0, 2.0), 80);
        assert_eq!(lines.len(), 1, "{}", lines.len());
        let l = &lines[0];
        let (a, b) = (l[0], l[l.len() - 1]);
        assert!(
            (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12,
            "closed"
        );
        for p in l {
            assert!((p.0.hypot(p.1) - 1.0).abs() < 0.01, "{p:?} on the circle");
        }
        let area: f64 = l
            .windows(2)
            .map(|w| w[0].0 * w[1].1 - w[1].0 * w[0].1)
            .sum();
        assert!(
            area > 0.0,
            "counter-clockwise: negative inside, on the left"
        );
        // A half plane: f = x < 0 on the left of travel means travelling toward +y.
        let lines = zero_contour(&|x, _| x + 0.05, (-1.0, 1.0), (-1.0, 1.0), 10);
        assert_eq!(lines.len(), 1);
        let l = &lines[0];
        assert!(l[l.len() - 1].1 > l[0].1, "{l:?}");
    }

    #[test]
    fn compact_output_merges_dots_and_lines() {
        let body = "<circle cx=\"10\" cy=\"20\" r=\"4\" opacity=\"0.7\" fill=\"#1F77B4\" stroke=\"none\" stroke-width=\"0\"/>\n\
<circle cx=\"14\" cy=\"18\" r=\"4\" opacity=\"0.7\" fill=\"#1F77B4\" stroke=\"none\" stroke-width=\"0\"/>\n\
<polyline fill=\"none\" opacity=\"1\" stroke=\"#000000\" stroke-width=\"4\" points=\"0,0 10,5 \"/>\n\
<polyline fill=\"none\" opacity=\"1\" stroke=\"#000000\" stroke-width=\"4\" points=\"20,5 20,-5 \"/>\n\
<polygon opacity=\"1\" fill=\"#C8C8C8\" points=\"0,0 4,0 4,4 \"/>\n";
        let out = compact(body);
        assert_eq!(
            out,
            "<path fill=\"none\" opacity=\"0.7\" stroke=\"#1F77B4\" stroke-width=\"8\" stroke-linecap=\"round\" d=\"m14 18h0m-4 2h0\"/>\n\
<path fill=\"none\" stroke=\"#000000\" stroke-width=\"4\" d=\"m0 0 10 5m10 0 0-10\"/>\n\
<path fill=\"#C8C8C8\" d=\"m0 0 4 0 0 4z\"/>\n"
        );
    }

    #[test]
    fn simplify_drops_what_does_not_show() {
        // 1000 points on a straight line: the two ends remain.
        let line: Vec<Pt> = (0..1000).map(|i| (i as f64 * 0.3, 5.0)).collect();
        assert_eq!(simplify(&line).len(), 2);
        // A zigzag of 3 px is kept; the end point is exact.
        let zig: Vec<Pt> = (0..20)
            .map(|i| (i as f64 * 2.0, 3.0 * (i % 2) as f64))
            .collect();
        let v = simplify(&zig);
        assert_eq!(v.len(), 20);
        assert_eq!(*v.last().unwrap(), ipt(zig[19]));
    }

    #[test]
    fn run_map_marks_every_end_and_ties_markers_to_cases() {
        let run = |controller: usize, case: usize, end: RunEnd| MapRun {
            controller,
            case,
            points: vec![(0.0, 0.0), (5.0, 5.0)],
            end: Some((end, (5.0, 5.0))),
        };
        let fig = RunMap {
            title: "runs".into(),
            disks: vec![disk(3.0, 2.0, true, "A")],
            controllers: vec!["plain".into(), "learned".into()],
            cases: vec![
                MapCase {
                    label: "1".into(),
                    start: Some((0.0, 0.0, 0.0)),
                    destination: Some((10.0, 10.0)),
                },
                MapCase {
                    label: "2".into(),
                    start: Some((10.0, 0.0, 3.0)),
                    destination: Some((0.0, 10.0)),
                },
            ],
            runs: vec![
                run(0, 0, RunEnd::Infeasible),
                run(1, 0, RunEnd::Arrived),
                run(0, 1, RunEnd::Stalled),
                run(1, 1, RunEnd::TimedOut),
            ],
            bounds: None,
        };
        let svg = run_map_svg(&fig).unwrap();
        well_formed(&svg);
        for l in [
            "plain",
            "learned",
            "case 1",
            "case 2",
            "start",
            "destination",
            "arrived (1)",
            "infeasible QP (1)",
            "stalled (1)",
            "timed out (1)",
        ] {
            assert!(svg.contains(l), "missing {l}");
        }
        let bad = RunMap {
            runs: vec![run(2, 0, RunEnd::Arrived)],
            ..fig
        };
        assert!(matches!(run_map_svg(&bad), Err(PlotError::Invalid { .. })));
    }

    #[test]
    fn time_series_end_markers_and_fading() {
        let mut fig = time_fig();
        fig.panels[0].series[0].end = Some((RunEnd::Arrived, 5.0));
        fig.panels[1].series[0].end = Some((RunEnd::Arrived, 5.0));
        fig.panels[0].series[1].faded_after = Some(4.0);
        fig.panels[0].series[1].dash = Dash::Dashed;
        fig.faded_label = "after the stall".into();
        let svg = time_svg(&fig).unwrap();
        well_formed(&svg);
        assert!(svg.contains("arrived (1)") && svg.contains("after the stall"));
        // A y range that leaves data outside still renders (clipped).
        fig.panels[0].y_range = Some((-0.1, 0.1));
        well_formed(&time_svg(&fig).unwrap());
        fig.panels[0].y_range = Some((0.1, -0.1));
        assert!(matches!(time_svg(&fig), Err(PlotError::Invalid { .. })));
    }

    #[test]
    fn road_note_panels() {
        let mut empty = snap(7.0);
        empty.cars.clear();
        empty.ego_path.clear();
        empty.note = Some("no frame at t = 7 s".into());
        let mut last = snap(4.6);
        last.note = Some("the run's last state".into());
        let svg = road_snapshots_svg("ended", &[snap(1.0), last, empty]).unwrap();
        well_formed(&svg);
        assert!(svg.contains("no frame at t = 7 s"));
        assert!(svg.contains("t = 4.6 s: the run&apos;s last state"));
    }

    #[test]
    fn helpers() {
        assert_eq!(fmt_num(0.30000000000000004), "0.3");
        assert_eq!(fmt_num(-2.0), "\u{2212}2");
        assert_eq!(thousands(1234567), "1,234,567");
        assert_eq!(ordinal(3), "3rd");
        assert_eq!(ordinal(12), "12th");
        let pieces = clip_polyline(
            &[(-5.0, 5.0), (5.0, 5.0), (15.0, 5.0)],
            Rect {
                l: 0.0,
                t: 0.0,
                r: 10.0,
                b: 10.0,
            },
        );
        assert_eq!(pieces, vec![vec![(0.0, 5.0), (5.0, 5.0), (10.0, 5.0)]]);
        let rc = Rect {
            l: 0.0,
            t: 0.0,
            r: 10.0,
            b: 10.0,
        };
        // square straddling the right edge is cut to the inside half
        let poly = clip_polygon(&[(5.0, 2.0), (15.0, 2.0), (15.0, 8.0), (5.0, 8.0)], rc);
        assert!(poly.iter().all(|p| p.0 <= 10.0 && p.0 >= 5.0));
        assert!(poly.contains(&(10.0, 2.0)) && poly.contains(&(10.0, 8.0)));
        assert!(clip_polygon(&[(20.0, 2.0), (30.0, 2.0), (30.0, 8.0)], rc).is_empty());
        // a segment entirely outside is dropped
        assert_eq!(clip_polyline(&[(20.0, 2.0), (30.0, 2.0)], rc).len(), 0);
    }
}
