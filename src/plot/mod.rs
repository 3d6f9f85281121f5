//! Publication-style SVG figures for CBF controller experiments.
//!
//! Every public function renders one figure into an SVG document held in a
//! `String`, written directly by a small writer (`svg`), so callers can
//! write the file atomically or inline the SVG in an HTML report. Text
//! (titles, axis labels, tick labels, legends) is emitted as plain SVG
//! `<text>` elements under `font-family="sans-serif"`, placed with
//! `text-anchor` and `dominant-baseline`; no font files are needed at render
//! time.
//!
//! The root `<svg>` element carries `width`/`height` in display pixels, a
//! `viewBox` of the same size (coordinates have at most two decimals),
//! `preserveAspectRatio="xMidYMid meet"` and an inline style
//! `max-width:100%;height:auto`, so it shows at its native size as a file and
//! shrinks with the page when inlined in HTML. A `<title>` child holds the
//! figure title. Lines are `<path>` elements (dashes by `stroke-dasharray`)
//! and the content of each plot frame is clipped by one `<clipPath>`.
//!
//! Figures:
//! * [`map_svg`]: x–y map with obstacle disks, robot paths, destinations and
//!   failure points, equal aspect ratio.
//! * [`run_map_svg`]: the same map for closed-loop runs of several
//!   controllers and cases (one renderer draws both).
//! * [`time_svg`]: stacked time-series panels sharing the time axis (e.g.
//!   control inputs with their bounds).
//! * [`scatter_svg`]: labelled training samples in the x–y plane.
//! * [`road_snapshots_svg`]: stacked road strips showing an overtaking
//!   manoeuvre at several instants.
//!
//! Input data are validated first: non-finite coordinates (NaN, ±∞) give
//! [`PlotError::NonFinite`] naming the offending item and index. Empty
//! figures are valid and render empty axes.

mod axes;
mod legend;
mod map;
mod road;
mod runs;
mod scatter;
mod svg;
#[cfg(test)]
mod tests;
mod time;

use thiserror::Error;

use svg::Rgb;

pub use map::{map_svg, run_map_svg};
pub use road::road_snapshots_svg;
pub use scatter::{scatter_svg, zero_contour};
pub use time::time_svg;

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
const PALETTE: [Rgb; 10] = [
    Rgb(0x1f, 0x77, 0xb4), // blue
    Rgb(0xff, 0x7f, 0x0e), // orange
    Rgb(0x2c, 0xa0, 0x2c), // green
    Rgb(0x94, 0x67, 0xbd), // purple
    Rgb(0x8c, 0x56, 0x4b), // brown
    Rgb(0xe3, 0x77, 0xc2), // pink
    Rgb(0xbc, 0xbd, 0x22), // olive
    Rgb(0x17, 0xbe, 0xcf), // cyan
    Rgb(0x39, 0x3b, 0x79), // navy
    Rgb(0x84, 0x3c, 0x39), // dark red-brown
];
/// The colour of controller `k` of a [`RunMap`]: the palette without orange
/// (the colour of sensed obstacles), olive after cyan.
fn controller_color(k: usize) -> Rgb {
    const OF_PALETTE: [usize; 8] = [0, 2, 3, 4, 5, 7, 6, 8];
    PALETTE[OF_PALETTE[k % OF_PALETTE.len()]]
}
/// Text colour.
const TEXT: Rgb = Rgb(0x20, 0x20, 0x20);

const TITLE_PX: f64 = 16.0;
const LABEL_PX: f64 = 13.0;
const TICK_PX: f64 = 12.0;
const LEGEND_PX: f64 = 12.0;
/// Legends list at most this many path / series labels.
const MAX_LEGEND_LABELS: usize = 12;
/// Height reserved for the figure title.
const TOP_TITLE: f64 = 36.0;

type Pt = (f64, f64);

/// The figure title, centred at the top.
fn title_text(svg: &mut svg::Svg, s: &str, width: f64) {
    let font = svg::Font::new(TITLE_PX, TEXT, svg::Anchor::Middle, svg::Baseline::Top).bold();
    svg.text(s, (width / 2.0, 10.0), &font);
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
