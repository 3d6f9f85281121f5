//! Labelled samples in the x–y plane, with a zero level set on top.

use std::collections::{HashMap, HashSet};

use super::legend::{BOUNDARY, Swatch, entry};
use super::map::{disk_entries, disk_labels, disk_outlines, map_frame};
use super::svg::{BLACK, Fill, Rgb, Stroke, Svg};
use super::{PlotError, Pt, ScatterFigure, check_disks, check_pt, check_pts, thousands};
use crate::plot::axes::{Extent, Frame};

const POS_BLUE: Rgb = Rgb(0x1f, 0x77, 0xb4);
const NEG_RED: Rgb = Rgb(0xd6, 0x27, 0x28);
/// Above this many samples, [`scatter_svg`] subsamples the +1 class.
pub(super) const SCATTER_MAX_POINTS: usize = 20_000;
/// Length of a boundary's ticks into its negative side (display px).
const TICK_LEN: f64 = 6.0;

fn check_scatter(fig: &ScatterFigure) -> Result<(), PlotError> {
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
    if let Some(bd) = &fig.boundary {
        for (k, l) in bd.lines.iter().enumerate() {
            check_pts(l, || format!("boundary line {k}"))?;
        }
    }
    Ok(())
}

/// Renders labelled samples in the x–y plane: feasible (+1) as small blue
/// dots, infeasible (−1) as red dots on top, obstacle disks underneath with
/// their outlines on top; equal aspect; legend with class counts.
///
/// With more than 20,000 samples all −1 samples are drawn but only every
/// k-th +1 sample (deterministic stride); the title and legend say so.
/// Samples falling on the same output pixel as an already drawn sample of
/// the same class are skipped (no visible difference, smaller file).
pub fn scatter_svg(fig: &ScatterFigure) -> Result<String, PlotError> {
    check_scatter(fig)?;
    let n_pos = fig.points.iter().filter(|p| p.2 > 0).count();
    let n_neg = fig.points.len() - n_pos;
    let stride = if fig.points.len() > SCATTER_MAX_POINTS && n_pos > 0 {
        let budget = SCATTER_MAX_POINTS.saturating_sub(n_neg).max(2_000);
        n_pos.div_ceil(budget).max(1)
    } else {
        1
    };
    let (title, pos_label) = if stride > 1 {
        let shown = thousands(n_pos.div_ceil(stride));
        (
            format!(
                "{} (every {} feasible sample shown)",
                fig.title,
                ordinal(stride)
            ),
            format!("feasible (+1): {} ({shown} shown)", thousands(n_pos)),
        )
    } else {
        (
            fig.title.clone(),
            format!("feasible (+1): {}", thousands(n_pos)),
        )
    };
    let mut e = Extent::new();
    fig.points.iter().for_each(|p| e.add((p.0, p.1)));
    fig.disks.iter().for_each(|d| e.add_disk(d));
    let neg_label = format!("infeasible (\u{2212}1): {}", thousands(n_neg));
    let mut entries = vec![
        entry(Swatch::Dot(POS_BLUE, 2.0), pos_label),
        entry(Swatch::Dot(NEG_RED, 3.0), neg_label),
    ];
    entries.extend(disk_entries(&fig.disks, Some(BLACK)));
    if let Some(bd) = &fig.boundary {
        entries.push(entry(Swatch::Boundary, bd.label.clone()));
    }

    let (mut svg, f, legend_x) = map_frame(&title, &entries, e.padded(0.03), &fig.disks);
    let pos = fig.points.iter().filter(|p| p.2 > 0).step_by(stride);
    svg.dots(&pixels(&f, pos), 1.1, Fill(POS_BLUE, 0.7));
    svg.dots(
        &pixels(&f, fig.points.iter().filter(|p| p.2 < 0)),
        1.8,
        Fill(NEG_RED, 0.85),
    );
    disk_outlines(&mut svg, &f, &fig.disks, Some(BLACK));
    let lines = fig.boundary.iter().flat_map(|b| &b.lines);
    for l in lines.clone() {
        svg.line(&f.map_all(l), Stroke::new(BOUNDARY, 2.2));
    }
    svg.clip_end();
    disk_labels(&mut svg, &f, &fig.disks);
    for l in lines {
        boundary_ticks(&mut svg, &f, l);
    }
    f.boxed(&mut svg);
    super::legend::legend_box(&mut svg, &entries, legend_x, f.rc.t);
    Ok(svg.finish())
}

/// Pixel positions of the samples inside the frame, one per display pixel.
fn pixels<'a>(f: &Frame, pts: impl Iterator<Item = &'a (f64, f64, i8)>) -> Vec<Pt> {
    let mut seen: HashSet<(i64, i64)> = HashSet::new();
    pts.map(|p| f.map((p.0, p.1)))
        .filter(|q| f.rc.contains(*q) && seen.insert((q.0.round() as i64, q.1.round() as i64)))
        .collect()
}

/// Short ticks every 11 px along a boundary polyline into its negative side
/// (its left in data coordinates).
fn boundary_ticks(svg: &mut Svg, f: &Frame, line: &[Pt]) {
    let px = f.map_all(line);
    let mut ticks: Vec<[Pt; 2]> = Vec::new();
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
                ticks.push([p, q]);
            }
            next += 11.0;
        }
        walked += len;
    }
    let pieces: Vec<&[Pt]> = ticks.iter().map(|t| &t[..]).collect();
    svg.lines(&pieces, Stroke::new(BOUNDARY, 1.6));
}

/// An edge of the contour grid: (vertical, i, j) from corner (i, j) to
/// (i + 1, j) or (i, j + 1).
type Key = (bool, usize, usize);

/// Samples of a function on an `n × n` grid of cells.
struct Grid {
    x: (f64, f64),
    y: (f64, f64),
    n: usize,
    v: Vec<f64>,
}

impl Grid {
    fn gx(&self, i: usize) -> f64 {
        self.x.0 + (self.x.1 - self.x.0) * i as f64 / self.n as f64
    }
    fn gy(&self, j: usize) -> f64 {
        self.y.0 + (self.y.1 - self.y.0) * j as f64 / self.n as f64
    }
    fn at(&self, i: usize, j: usize) -> f64 {
        self.v[j * (self.n + 1) + i]
    }
    /// Where the zero crosses edge `k` (linear interpolation).
    fn point(&self, k: Key) -> Pt {
        let (i1, j1) = if k.0 { (k.1, k.2 + 1) } else { (k.1 + 1, k.2) };
        let (a, b) = (self.at(k.1, k.2), self.at(i1, j1));
        let u = if a == b { 0.5 } else { a / (a - b) };
        (
            self.gx(k.1) + u * (self.gx(i1) - self.gx(k.1)),
            self.gy(k.2) + u * (self.gy(j1) - self.gy(k.2)),
        )
    }
    /// The oriented zero segments of cell (i, j), negative side on the left.
    fn cell(&self, i: usize, j: usize, segs: &mut Vec<(Key, Key)>) {
        // Corners counter-clockwise; edge e joins corner e and e + 1.
        let c = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
        let neg = c.map(|(a, b)| self.at(a, b) < 0.0);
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
                let mean = c.iter().map(|&(a, b)| self.at(a, b)).sum::<f64>() / 4.0;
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
            let (p, q) = (self.point(e[a]), self.point(e[b]));
            let side = |k: usize| {
                let cc = (self.gx(c[k].0), self.gy(c[k].1));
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
            if (side(corner) > 0.0) == neg[corner] {
                segs.push((e[a], e[b]));
            } else {
                segs.push((e[b], e[a]));
            }
        }
    }
}

/// Chains segments into polylines: each edge starts at most one segment;
/// open chains first, from their free ends.
fn chain(g: &Grid, segs: &[(Key, Key)]) -> Vec<Vec<Pt>> {
    let from: HashMap<Key, usize> = segs.iter().enumerate().map(|(k, s)| (s.0, k)).collect();
    let ends: HashSet<Key> = segs.iter().map(|s| s.1).collect();
    let mut used = vec![false; segs.len()];
    let mut lines = Vec::new();
    let open: Vec<usize> = (0..segs.len())
        .filter(|&k| !ends.contains(&segs[k].0))
        .collect();
    for first in open.into_iter().chain(0..segs.len()) {
        if used[first] {
            continue;
        }
        let mut line = vec![g.point(segs[first].0)];
        let mut k = first;
        loop {
            used[k] = true;
            line.push(g.point(segs[k].1));
            match from.get(&segs[k].1) {
                Some(&nk) if !used[nk] => k = nk,
                _ => break,
            }
        }
        lines.push(line);
    }
    lines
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
    let n = n.max(2);
    let w = n + 1;
    let mut g = Grid { x, y, n, v: vec![] };
    g.v = (0..w * w).map(|k| f(g.gx(k % w), g.gy(k / w))).collect();
    let mut segs: Vec<(Key, Key)> = Vec::new();
    for j in 0..n {
        for i in 0..n {
            g.cell(i, j, &mut segs);
        }
    }
    chain(&g, &segs)
}

/// `n` as an English ordinal: 1st, 2nd, 3rd, 4th, 11th, ...
pub(super) fn ordinal(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    format!("{n}{suffix}")
}
