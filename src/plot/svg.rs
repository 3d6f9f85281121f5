//! A small SVG writer: elements with escaped attributes, numbers with at most
//! two decimals, polylines as relative `<path>` data, dashes as
//! `stroke-dasharray`, clipping by `<clipPath>`, text placed by
//! `text-anchor` and `dominant-baseline`.

use std::fmt::Write as _;

use super::Pt;

/// Coordinates and lengths (display px) are written as whole multiples of
/// `1 / SCALE`: two decimals.
const SCALE: f64 = 100.0;

/// An opaque colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Rgb(pub u8, pub u8, pub u8);

pub(crate) const BLACK: Rgb = Rgb(0, 0, 0);
pub(crate) const WHITE: Rgb = Rgb(0xff, 0xff, 0xff);

impl Rgb {
    /// `#rrggbb`.
    fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

/// How a line is stroked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Stroke {
    pub color: Rgb,
    pub width: f64,
    pub opacity: f64,
    /// On/off lengths in display px (empty: solid).
    pub dash: &'static [f64],
}

impl Stroke {
    /// A solid, opaque line.
    pub fn new(color: Rgb, width: f64) -> Self {
        Stroke {
            color,
            width,
            opacity: 1.0,
            dash: &[],
        }
    }
    /// The same line with on/off lengths `dash`.
    pub fn dash(self, dash: &'static [f64]) -> Self {
        Stroke { dash, ..self }
    }
    /// The same line with `opacity`.
    pub fn opacity(self, opacity: f64) -> Self {
        Stroke { opacity, ..self }
    }
}

/// A fill colour with its opacity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Fill(pub Rgb, pub f64);

impl From<Rgb> for Fill {
    fn from(c: Rgb) -> Self {
        Fill(c, 1.0)
    }
}

/// Horizontal placement of text relative to its point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Anchor {
    Start,
    Middle,
    End,
}

/// Vertical placement of text relative to its point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Baseline {
    Top,
    Middle,
    Bottom,
}

/// Text style.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Font {
    pub size: f64,
    pub color: Rgb,
    pub anchor: Anchor,
    pub baseline: Baseline,
    pub bold: bool,
    /// Rotated a quarter turn counter-clockwise (a y-axis label).
    pub vertical: bool,
}

impl Font {
    /// Upright, normal weight.
    pub fn new(size: f64, color: Rgb, anchor: Anchor, baseline: Baseline) -> Self {
        Font {
            size,
            color,
            anchor,
            baseline,
            bold: false,
            vertical: false,
        }
    }
    /// The same, bold.
    pub fn bold(self) -> Self {
        Font { bold: true, ..self }
    }
}

/// `v` with at most two decimals, no trailing zeros, no `-0`.
pub(crate) fn num(v: f64) -> String {
    hundredths((v * SCALE).round() as i64)
}

/// A count of hundredths as a decimal number.
fn hundredths(h: i64) -> String {
    let sign = if h < 0 { "-" } else { "" };
    let (int, frac) = (h.unsigned_abs() / 100, h.unsigned_abs() % 100);
    match frac {
        0 => format!("{sign}{int}"),
        f if f % 10 == 0 => format!("{sign}{int}.{}", f / 10),
        f => format!("{sign}{int}.{f:02}"),
    }
}

/// `s` with the five XML special characters escaped.
pub(crate) fn escape(s: &str) -> String {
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

fn grid(p: Pt) -> (i64, i64) {
    ((p.0 * SCALE).round() as i64, (p.1 * SCALE).round() as i64)
}

/// Appends one number of path data, with a space only where the sign does
/// not separate it from the previous one.
fn push_coord(d: &mut String, h: i64) {
    if h >= 0 && d.ends_with(|c: char| c.is_ascii_digit() || c == '.') {
        d.push(' ');
    }
    d.push_str(&hundredths(h));
}

/// How far (in hundredths of a pixel) a dropped point may lie from the
/// segment drawn in its place: a tenth of a pixel, below what a screen shows.
const THIN_TOLERANCE: f64 = 10.0;

/// The most points one drawn segment may stand for (bounds the work per point).
const THIN_WINDOW: usize = 64;

/// Distance of `p` from the segment `a`–`b` (grid units).
fn segment_distance(p: (i64, i64), a: (i64, i64), b: (i64, i64)) -> f64 {
    let (dx, dy) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
    let (px, py) = ((p.0 - a.0) as f64, (p.1 - a.1) as f64);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (px - t * dx).hypot(py - t * dy)
}

/// The grid points of `piece` without repeats and without the points that lie
/// within [`THIN_TOLERANCE`] of the segment drawn in their place: each kept
/// point is the last one for which every point since the previous kept one
/// stays that close, so the drawn line never strays further from the data.
fn thinned(piece: &[Pt]) -> Vec<(i64, i64)> {
    let mut pts: Vec<(i64, i64)> = piece.iter().map(|&p| grid(p)).collect();
    pts.dedup();
    if pts.len() <= 2 {
        return pts;
    }
    let mut out = vec![pts[0]];
    let mut anchor = 0;
    for k in 2..pts.len() {
        let fits = k - anchor <= THIN_WINDOW
            && pts[anchor + 1..k]
                .iter()
                .all(|&p| segment_distance(p, pts[anchor], pts[k]) <= THIN_TOLERANCE);
        if !fits {
            anchor = k - 1;
            out.push(pts[anchor]);
        }
    }
    out.push(pts[pts.len() - 1]);
    out
}

/// Path data of polylines: `m dx dy dx dy ...` per piece, relative to the
/// previous point (repeated points and points within a tenth of a pixel of
/// the drawn line dropped, [`thinned`]); `close` ends each with `z`.
pub(crate) fn path_data<'p>(pieces: impl IntoIterator<Item = &'p [Pt]>, close: bool) -> String {
    let mut d = String::new();
    let mut cur = (0, 0);
    for piece in pieces {
        let pts = thinned(piece);
        let Some(&start) = pts.first() else {
            continue;
        };
        d.push('m');
        push_coord(&mut d, start.0 - cur.0);
        push_coord(&mut d, start.1 - cur.1);
        cur = start;
        for &q in &pts[1..] {
            push_coord(&mut d, q.0 - cur.0);
            push_coord(&mut d, q.1 - cur.1);
            cur = q;
        }
        if close {
            d.push('z');
            cur = start;
        }
    }
    d
}

/// Placeholder of the document's clip-id prefix until [`Svg::finish`].
const CLIP_ID: &str = "\u{1}clip";

/// An SVG document being written.
pub(crate) struct Svg {
    buf: String,
    clips: usize,
}

impl Svg {
    /// The root element (display size, a `viewBox` of the same size, scaling
    /// with the page), a `<title>` and a white background.
    pub fn new(w: f64, h: f64, title: &str) -> Self {
        let (w, h) = (num(w), num(h));
        let mut buf = String::with_capacity(16 * 1024);
        let _ = writeln!(
            buf,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" \
             viewBox=\"0 0 {w} {h}\" preserveAspectRatio=\"xMidYMid meet\" \
             style=\"max-width:100%;height:auto\" font-family=\"sans-serif\">"
        );
        let _ = writeln!(buf, "<title>{}</title>", escape(title));
        let _ = writeln!(buf, "<rect width=\"{w}\" height=\"{h}\" fill=\"#ffffff\"/>");
        Svg { buf, clips: 0 }
    }

    /// The finished document. Clip ids are made unique to its content (a
    /// hash), so that figures inlined in one HTML page, or nested in one
    /// SVG, do not clip by each other's paths.
    pub fn finish(mut self) -> String {
        self.buf.push_str("</svg>\n");
        if self.clips == 0 {
            return self.buf;
        }
        // FNV-1a over the document with the placeholder ids.
        let hash = self.buf.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        self.buf.replace(CLIP_ID, &format!("c{:08x}-", hash as u32))
    }

    /// One empty element `<name a="v" .../>`; values are escaped.
    pub fn elem(&mut self, name: &str, attrs: &[(&str, String)]) {
        self.buf.push('<');
        self.buf.push_str(name);
        for (k, v) in attrs {
            let _ = write!(self.buf, " {k}=\"{}\"", escape(v));
        }
        self.buf.push_str("/>\n");
    }

    /// Starts a group clipped to the rectangle (left, top, right, bottom).
    pub fn clip_begin(&mut self, (l, t, r, b): (f64, f64, f64, f64)) {
        self.clips += 1;
        let id = self.clips;
        let _ = writeln!(
            self.buf,
            "<clipPath id=\"{CLIP_ID}{id}\"><rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\"/></clipPath>",
            num(l),
            num(t),
            num(r - l),
            num(b - t)
        );
        let _ = writeln!(self.buf, "<g clip-path=\"url(#{CLIP_ID}{id})\">");
    }

    /// Ends the group of [`Svg::clip_begin`].
    pub fn clip_end(&mut self) {
        self.buf.push_str("</g>\n");
    }

    /// One polyline.
    pub fn line(&mut self, pts: &[Pt], st: Stroke) {
        self.lines(&[pts], st);
    }

    /// Polylines of one style as one `<path>`.
    pub fn lines(&mut self, pieces: &[&[Pt]], st: Stroke) {
        if pieces.iter().all(|p| p.len() < 2) {
            return;
        }
        let d = path_data(pieces.iter().copied().filter(|p| p.len() > 1), false);
        let mut a = vec![("fill", "none".to_string())];
        stroke_attrs(&mut a, Some(st));
        a.push(("d", d));
        self.elem("path", &a);
    }

    /// A closed polygon, filled and/or outlined.
    pub fn polygon(&mut self, pts: &[Pt], fill: Option<Fill>, edge: Option<Stroke>) {
        if pts.len() < 3 {
            return;
        }
        let mut a = Vec::new();
        fill_attrs(&mut a, fill);
        stroke_attrs(&mut a, edge);
        a.push(("d", path_data([pts], true)));
        self.elem("path", &a);
    }

    /// A rectangle (left, top, right, bottom).
    pub fn rect(
        &mut self,
        (l, t, r, b): (f64, f64, f64, f64),
        fill: Option<Fill>,
        edge: Option<Stroke>,
    ) {
        let mut a = vec![
            ("x", num(l)),
            ("y", num(t)),
            ("width", num(r - l)),
            ("height", num(b - t)),
        ];
        fill_attrs(&mut a, fill);
        stroke_attrs(&mut a, edge);
        self.elem("rect", &a);
    }

    /// An ellipse with radii `r` centred on `c` (a circle when they are equal).
    pub fn ellipse(&mut self, c: Pt, r: (f64, f64), fill: Option<Fill>, edge: Option<Stroke>) {
        let mut a = vec![("cx", num(c.0)), ("cy", num(c.1))];
        let name = if num(r.0) == num(r.1) {
            a.push(("r", num(r.0)));
            "circle"
        } else {
            a.push(("rx", num(r.0)));
            a.push(("ry", num(r.1)));
            "ellipse"
        };
        fill_attrs(&mut a, fill);
        stroke_attrs(&mut a, edge);
        self.elem(name, &a);
    }

    /// Round dots of radius `r` as one `<path>` of zero-length round-capped
    /// segments (sorted: the order of same-coloured dots does not show).
    pub fn dots(&mut self, centres: &[Pt], r: f64, fill: Fill) {
        if centres.is_empty() {
            return;
        }
        let mut pts: Vec<(i64, i64)> = centres.iter().map(|p| grid(*p)).collect();
        pts.sort_unstable_by_key(|p| (p.1, p.0));
        let mut d = String::with_capacity(pts.len() * 10);
        let mut cur = (0, 0);
        for p in pts {
            d.push('m');
            push_coord(&mut d, p.0 - cur.0);
            push_coord(&mut d, p.1 - cur.1);
            d.push_str("h0");
            cur = p;
        }
        let st = Stroke::new(fill.0, 2.0 * r).opacity(fill.1);
        let mut a = vec![("fill", "none".to_string())];
        stroke_attrs(&mut a, Some(st));
        a.push(("stroke-linecap", "round".into()));
        a.push(("d", d));
        self.elem("path", &a);
    }

    /// `s` at `at` in `font` (nothing for an empty string).
    pub fn text(&mut self, s: &str, at: Pt, font: &Font) {
        if s.is_empty() {
            return;
        }
        let (x, y) = (num(at.0), num(at.1));
        let _ = write!(
            self.buf,
            "<text x=\"{x}\" y=\"{y}\" font-size=\"{}\"",
            num(font.size)
        );
        let anchor = match font.anchor {
            Anchor::Start => None,
            Anchor::Middle => Some("middle"),
            Anchor::End => Some("end"),
        };
        if let Some(a) = anchor {
            let _ = write!(self.buf, " text-anchor=\"{a}\"");
        }
        let baseline = match font.baseline {
            Baseline::Top => "hanging",
            Baseline::Middle => "central",
            Baseline::Bottom => "text-after-edge",
        };
        let _ = write!(self.buf, " dominant-baseline=\"{baseline}\"");
        if font.color != BLACK {
            let _ = write!(self.buf, " fill=\"{}\"", font.color.hex());
        }
        if font.bold {
            self.buf.push_str(" font-weight=\"bold\"");
        }
        if font.vertical {
            let _ = write!(self.buf, " transform=\"rotate(-90 {x} {y})\"");
        }
        let _ = writeln!(self.buf, ">{}</text>", escape(s));
    }
}

fn fill_attrs(a: &mut Vec<(&str, String)>, fill: Option<Fill>) {
    match fill {
        Some(Fill(c, o)) => {
            a.push(("fill", c.hex()));
            if o < 1.0 {
                a.push(("fill-opacity", num(o)));
            }
        }
        None => a.push(("fill", "none".into())),
    }
}

fn stroke_attrs(a: &mut Vec<(&str, String)>, st: Option<Stroke>) {
    let Some(st) = st else {
        return;
    };
    a.push(("stroke", st.color.hex()));
    a.push(("stroke-width", num(st.width)));
    if st.opacity < 1.0 {
        a.push(("stroke-opacity", num(st.opacity)));
    }
    if !st.dash.is_empty() {
        let d: Vec<String> = st.dash.iter().map(|v| num(*v)).collect();
        a.push(("stroke-dasharray", d.join(" ")));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_path_data() {
        assert_eq!(num(1.0), "1");
        assert_eq!(num(-0.001), "0");
        assert_eq!(num(2.345), "2.35");
        assert_eq!(num(-1.5), "-1.5");
        assert_eq!(num(0.07), "0.07");
        let d = path_data([&[(1.0, 2.0), (3.5, 2.0), (3.5, 1.0)][..]], false);
        assert_eq!(d, "m1 2 2.5 0 0-1");
        let d = path_data(
            [&[(0.0, 0.0), (1.0, 0.0)][..], &[(2.0, 2.0), (2.0, 3.0)][..]],
            true,
        );
        assert_eq!(d, "m0 0 1 0zm2 2 0 1z");
        assert_eq!(escape("a<'&\">"), "a&lt;&apos;&amp;&quot;&gt;");
        // Points on the line (within a tenth of a pixel) go; a corner stays.
        let d = path_data(
            [&[(0.0, 0.0), (1.0, 0.05), (2.0, 0.0), (2.0, 1.0), (2.0, 2.0)][..]],
            false,
        );
        assert_eq!(d, "m0 0 2 0 0 2");
        let d = path_data([&[(0.0, 0.0), (1.0, 0.2), (2.0, 0.0)][..]], false);
        assert_eq!(d, "m0 0 1 0.2 1-0.2");
    }

    /// No dropped point lies further than the tolerance from the drawn line.
    #[test]
    fn thinning_keeps_every_point_within_a_tenth_of_a_pixel() {
        let piece: Vec<Pt> = (0..2000)
            .map(|i| {
                let t = f64::from(i) * 0.01;
                (t * 30.0, 40.0 * (t * 0.7).sin() + 3.0 * (t * 5.0).cos())
            })
            .collect();
        let kept = thinned(&piece);
        assert!(
            kept.len() < piece.len() / 2,
            "{} of {}",
            kept.len(),
            piece.len()
        );
        for p in &piece {
            let g = grid(*p);
            let nearest = kept
                .windows(2)
                .map(|w| segment_distance(g, w[0], w[1]))
                .fold(f64::INFINITY, f64::min);
            assert!(nearest <= THIN_TOLERANCE + 1e-9, "{p:?}: {nearest}");
        }
    }
}
