//! Plot frames: the data→pixel map of a chart, its grid, ticks and labels,
//! nice tick values, data extents and equal aspect ratio.

use super::svg::{Anchor, BLACK, Baseline, Font, Rgb, Stroke, Svg};
use super::{LABEL_PX, Pt, TEXT, TICK_PX};

const GRID: Rgb = Rgb(0xe3, 0xe3, 0xe3);
/// Length of the tick marks outside the frame (display px).
const TICK_MARK: f64 = 4.0;
/// Gap between the frame and the tick labels (display px).
const TICK_GAP: f64 = 8.0;

/// Pixel rectangle (left, top, right, bottom).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Rect {
    pub l: f64,
    pub t: f64,
    pub r: f64,
    pub b: f64,
}

impl Rect {
    /// Whether `p` lies inside (half a pixel of tolerance).
    pub fn contains(&self, p: Pt) -> bool {
        p.0 >= self.l - 0.5 && p.0 <= self.r + 0.5 && p.1 >= self.t - 0.5 && p.1 <= self.b + 0.5
    }
    /// (left, top, right, bottom).
    pub fn ltrb(&self) -> (f64, f64, f64, f64) {
        (self.l, self.t, self.r, self.b)
    }
}

/// Linear map from data coordinates to the pixel rectangle of a chart.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub rc: Rect,
}

impl Frame {
    /// Pixel position of data point `p`.
    pub fn map(&self, p: Pt) -> Pt {
        (
            self.rc.l + (p.0 - self.x.0) * self.sx(),
            self.rc.b - (p.1 - self.y.0) * self.sy(),
        )
    }
    /// Pixel positions of data points.
    pub fn map_all(&self, pts: &[Pt]) -> Vec<Pt> {
        pts.iter().map(|p| self.map(*p)).collect()
    }
    /// Pixels per data unit along x.
    pub fn sx(&self) -> f64 {
        (self.rc.r - self.rc.l) / (self.x.1 - self.x.0)
    }
    /// Pixels per data unit along y.
    pub fn sy(&self) -> f64 {
        (self.rc.b - self.rc.t) / (self.y.1 - self.y.0)
    }
    /// Starts the group of content clipped to the frame.
    pub fn clip(&self, svg: &mut Svg) {
        svg.clip_begin(self.rc.ltrb());
    }
    /// The black box around the plotting area.
    pub fn boxed(&self, svg: &mut Svg) {
        svg.rect(self.rc.ltrb(), None, Some(Stroke::new(BLACK, 1.0)));
    }
}

/// Axis configuration for [`axes`].
pub(crate) struct AxisSpec<'s> {
    pub x_label: &'s str,
    pub y_label: &'s str,
    /// Draw tick labels on the x axis.
    pub x_ticks: bool,
    /// Maximum number of y ticks; `0` chooses from the panel height.
    pub y_ticks: usize,
    /// Label-area sizes (bottom, left) in display pixels.
    pub bottom: f64,
    pub left: f64,
    /// Margins (top, right) in display pixels.
    pub top: f64,
    pub right: f64,
}

impl AxisSpec<'static> {
    /// Axes without labels or x tick labels, y ticks chosen from the height,
    /// with the label areas `left` and `bottom` and the margins `top` and
    /// `right` (display px).
    pub const fn margins(left: f64, top: f64, right: f64, bottom: f64) -> Self {
        AxisSpec {
            x_label: "",
            y_label: "",
            x_ticks: false,
            y_ticks: 0,
            bottom,
            left,
            top,
            right,
        }
    }
}

impl AxisSpec<'_> {
    /// The plotting area inside the chart area `area` (its right and bottom
    /// edges a quarter pixel in, as plotters had them at 4× resolution: the
    /// tick counts, chosen from the area's size, stay the same).
    pub fn plot_rect(&self, area: Rect) -> Rect {
        Rect {
            l: area.l + self.left,
            t: area.t + self.top,
            r: area.r - self.right - 0.25,
            b: area.b - self.bottom - 0.25,
        }
    }
}

/// Chart areas `width` wide stacked down from `top`, of the given heights;
/// each with whether it is the last (bottom) one.
pub(crate) fn stack(top: f64, width: f64, heights: &[f64]) -> Vec<(Rect, bool)> {
    let mut t = top;
    let mut out = Vec::with_capacity(heights.len());
    for (i, h) in heights.iter().enumerate() {
        let r = Rect {
            l: 0.0,
            t,
            r: width,
            b: t + h,
        };
        out.push((r, i + 1 == heights.len()));
        t += h;
    }
    out
}

/// Draws the grid, tick marks, tick labels and axis labels of the chart area
/// `area`; returns the data→pixel frame of its plotting area.
pub(crate) fn axes(
    svg: &mut Svg,
    area: Rect,
    spec: &AxisSpec,
    x: (f64, f64),
    y: (f64, f64),
) -> Frame {
    let rc = spec.plot_rect(area);
    let f = Frame { x, y, rc };
    let nx = (((rc.r - rc.l) / 80.0) as usize).clamp(3, 12);
    let ny = if spec.y_ticks > 0 {
        spec.y_ticks
    } else {
        (((rc.b - rc.t) / 45.0) as usize).clamp(4, 10)
    };
    let xs: Vec<(f64, f64)> = key_points(x, nx)
        .into_iter()
        .map(|v| (v, f.map((v, y.0)).0))
        .collect();
    let ys: Vec<(f64, f64)> = key_points(y, ny)
        .into_iter()
        .map(|v| (v, f.map((x.0, v)).1))
        .collect();
    let grid: Vec<[Pt; 2]> = xs
        .iter()
        .map(|&(_, px)| [(px, rc.b), (px, rc.t)])
        .chain(ys.iter().map(|&(_, py)| [(rc.l, py), (rc.r, py)]))
        .collect();
    let pieces: Vec<&[Pt]> = grid.iter().map(|g| &g[..]).collect();
    svg.lines(&pieces, Stroke::new(GRID, 1.0));
    let marks: Vec<[Pt; 2]> = xs
        .iter()
        .map(|&(_, px)| [(px, rc.b), (px, rc.b + TICK_MARK)])
        .chain(
            ys.iter()
                .map(|&(_, py)| [(rc.l - TICK_MARK, py), (rc.l, py)]),
        )
        .collect();
    let pieces: Vec<&[Pt]> = marks.iter().map(|g| &g[..]).collect();
    svg.lines(&pieces, Stroke::new(BLACK, 1.0));
    let tick = |anchor, baseline| Font::new(TICK_PX, TEXT, anchor, baseline);
    for (v, py) in &ys {
        svg.text(
            &fmt_num(*v),
            (rc.l - TICK_GAP, *py),
            &tick(Anchor::End, Baseline::Middle),
        );
    }
    if spec.x_ticks {
        for (v, px) in &xs {
            svg.text(
                &fmt_num(*v),
                (*px, rc.b + TICK_GAP),
                &tick(Anchor::Middle, Baseline::Top),
            );
        }
    }
    let label = Font::new(LABEL_PX, TEXT, Anchor::Middle, Baseline::Bottom);
    svg.text(spec.x_label, ((rc.l + rc.r) / 2.0, area.b), &label);
    // The y label, rotated, with its top 3 px inside the area's left edge.
    let y_label = Font {
        vertical: true,
        baseline: Baseline::Top,
        ..label
    };
    svg.text(spec.y_label, (area.l + 3.0, (rc.t + rc.b) / 2.0), &y_label);
    f
}

/// Number formatting for tick labels: shortest representation, true minus.
pub(crate) fn fmt_num(v: f64) -> String {
    if v.abs() < 1e-9 {
        return "0".into();
    }
    let r = (v * 1e6).round() / 1e6;
    format!("{r}").replace('-', "\u{2212}")
}

/// `x − y·⌊x / y⌋`, with a remainder within `f64::EPSILON` of `b` taken as 0.
fn rem_euclid(a: f64, b: f64) -> f64 {
    let ret = a - (a / b).floor() * b;
    if (ret - b).abs() < f64::EPSILON {
        0.0
    } else {
        ret
    }
}

/// The step of at most `max` nice ticks (1, 2 or 5 times a power of ten) over `r`.
fn tick_step(r: (f64, f64), max: usize) -> (f64, f64) {
    let mut scale = 10f64.powf((r.1 - r.0).log10().floor());
    let mut granularity = scale / 10.0;
    if 1 + ((r.1 - r.0) / scale).floor() as usize > max {
        scale *= 10.0;
        granularity *= 10.0;
    }
    'outer: loop {
        let old = scale;
        for nxt in [2.0, 5.0, 10.0] {
            let mut left = r.0 - rem_euclid(r.0, old / nxt);
            if left < r.0 {
                left += old / nxt;
            }
            let right = r.1 - rem_euclid(r.1, old / nxt);
            if (1.0 + (right - left) / old * nxt).round() as usize > max {
                break 'outer;
            }
            scale = old / nxt;
        }
        scale = old / 10.0;
        granularity /= 10.0;
    }
    (scale, granularity)
}

/// Nice tick values within `r`, at most `max` of them (the values plotters
/// chose for its labels), except that where that leaves fewer than three, up
/// to two more are allowed: two ticks hardly show a scale (15 and 20 on an
/// axis from 13.5 to 24.5 become 14, 16, ..., 24).
pub(crate) fn key_points(r: (f64, f64), max: usize) -> Vec<f64> {
    let ticks = nice_points(r, max);
    if ticks.len() < 3 && max >= 3 {
        let finer = nice_points(r, max + 2);
        if finer.len() >= 3 {
            return finer;
        }
    }
    ticks
}

/// At most `max` nice tick values within `r`.
fn nice_points(r: (f64, f64), max: usize) -> Vec<f64> {
    if max == 0 {
        return vec![];
    }
    let r = (r.0.min(r.1), r.0.max(r.1));
    if (r.0 - r.1).abs() < f64::EPSILON {
        return vec![r.0];
    }
    let (scale, granularity) = tick_step(r, max);
    let mut left = r.0 - rem_euclid(r.0, scale);
    if left < r.0 {
        left += scale;
    }
    let base = (left / granularity).floor() * granularity;
    let mut rel = left - base;
    let right = r.1 - rem_euclid(r.1, scale);
    let mut out = vec![];
    while right - rel - base >= -f64::EPSILON {
        if (rel / granularity).round() * granularity < 0.0 {
            rel += granularity;
        }
        out.push(rel + base);
        rel += scale;
    }
    out
}

/// Data extent accumulator.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Extent {
    x: (f64, f64),
    y: (f64, f64),
}

impl Extent {
    /// Nothing yet.
    pub fn new() -> Self {
        Extent {
            x: (f64::INFINITY, f64::NEG_INFINITY),
            y: (f64::INFINITY, f64::NEG_INFINITY),
        }
    }
    /// Includes `p`.
    pub fn add(&mut self, p: Pt) {
        self.x = (self.x.0.min(p.0), self.x.1.max(p.0));
        self.y = (self.y.0.min(p.1), self.y.1.max(p.1));
    }
    /// Includes a disk's bounding box.
    pub fn add_disk(&mut self, d: &super::Disk) {
        let r = d.safe_radius.max(d.physical_radius);
        self.add((d.x - r, d.y - r));
        self.add((d.x + r, d.y + r));
    }
    /// Padded (xmin, xmax, ymin, ymax); default square when empty.
    pub fn padded(&self, frac: f64) -> (f64, f64, f64, f64) {
        if self.x.0 > self.x.1 {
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
pub(crate) fn equalize(b: (f64, f64, f64, f64), pw: f64, ph: f64) -> ((f64, f64), (f64, f64)) {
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
pub(crate) fn equal_aspect_size(b: (f64, f64, f64, f64)) -> (f64, f64) {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_the_nice_numbers_plotters_chose() {
        assert_eq!(
            key_points((0.0, 10.0), 6),
            vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
        );
        assert_eq!(key_points((-1.0, 1.0), 5), vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
        let k = key_points((-0.37, 2.9), 10);
        let want = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5];
        assert_eq!(k.len(), want.len(), "{k:?}");
        assert!(
            k.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9),
            "{k:?}"
        );
        // A 639.75 px wide panel over 0..71 s asks for at most 7: steps of 20.
        assert_eq!(key_points((0.0, 71.0), 7), vec![0.0, 20.0, 40.0, 60.0]);
        // Two ticks would be all at most 4 allow here: a finer step instead.
        assert_eq!(nice_points((13.5, 24.5), 4), vec![15.0, 20.0]);
        assert_eq!(
            key_points((13.5, 24.5), 4),
            vec![14.0, 16.0, 18.0, 20.0, 22.0, 24.0]
        );
    }
}
