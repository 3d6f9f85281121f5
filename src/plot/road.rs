//! Road snapshots: stacked strips of road at several instants.

use super::axes::{AxisSpec, Frame, axes, fmt_num, stack};
use super::legend::{CIRCLE_DASH, Entry, Swatch, entry, legend_row, text_width};
use super::svg::{Anchor, BLACK, Baseline, Fill, Font, Rgb, Stroke, Svg, WHITE};
use super::{
    Car, LABEL_PX, PlotError, Pt, RoadSnapshot, TEXT, TOP_TITLE, check_num, check_pts, check_range,
    title_text,
};

/// Colours of cars by index.
const CAR_COLORS: [Rgb; 6] = [
    Rgb(0x1f, 0x77, 0xb4),
    Rgb(0xd6, 0x27, 0x28),
    Rgb(0x2c, 0xa0, 0x2c),
    Rgb(0xff, 0x7f, 0x0e),
    Rgb(0x94, 0x67, 0xbd),
    Rgb(0x8c, 0x56, 0x4b),
];
const ROAD_FILL: Rgb = Rgb(0xf0, 0xf0, 0xf0);
const LANE_GREY: Rgb = Rgb(0x70, 0x70, 0x70);
const LANE_DASH: &[f64] = &[14.0, 10.0];
const SVG_W: f64 = 900.0;
/// The axes of a panel (the x label and bottom set per panel).
const PANEL: AxisSpec<'static> = AxisSpec {
    y_label: "y [m]",
    x_ticks: true,
    y_ticks: 6,
    ..AxisSpec::margins(56.0, 24.0, 20.0, 26.0)
};
const LEGEND_H: f64 = 24.0;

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

/// The common y range: road edges, cars and their disks, padded.
fn road_y_range(snaps: &[RoadSnapshot]) -> (f64, f64) {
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
    (yr.0 - pad, yr.1 + pad)
}

/// The one-row legend: cars by index, ego path, disks, road edge, lanes.
fn road_entries(snaps: &[RoadSnapshot]) -> Vec<Entry> {
    let mut car_labels: Vec<String> = Vec::new();
    for s in snaps {
        for c in s.cars.iter().skip(car_labels.len()) {
            car_labels.push(c.label.clone());
        }
    }
    let mut entries: Vec<Entry> = car_labels
        .into_iter()
        .enumerate()
        .map(|(k, l)| entry(Swatch::Car(CAR_COLORS[k % CAR_COLORS.len()]), l))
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
    entries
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
    let yr = road_y_range(snaps);
    let max_dx = snaps
        .iter()
        .map(|s| s.x_range.1 - s.x_range.0)
        .fold(0.0, f64::max);
    let plot_h = ((SVG_W - PANEL.left - PANEL.right) * (yr.1 - yr.0) / max_dx)
        .clamp(100.0, 240.0)
        .round();
    let bottom = |i: usize| if i + 1 == snaps.len() { 44.0 } else { 26.0 };
    let heights: Vec<f64> = (0..snaps.len())
        .map(|i| PANEL.top + plot_h + bottom(i))
        .collect();
    let svg_h = TOP_TITLE + LEGEND_H + heights.iter().sum::<f64>() + 4.0;

    let mut svg = Svg::new(SVG_W, svg_h, title);
    title_text(&mut svg, title, SVG_W);
    legend_row(&mut svg, &road_entries(snaps), SVG_W / 2.0, TOP_TITLE + 6.0);
    let areas = stack(TOP_TITLE + LEGEND_H, SVG_W, &heights);
    for (i, (s, (area, last))) in snaps.iter().zip(areas).enumerate() {
        let spec = AxisSpec {
            x_label: if last { "x [m]" } else { "" },
            bottom: bottom(i),
            ..PANEL
        };
        // x range: the snapshot's own, enlarged if y would be compressed.
        let rc = spec.plot_rect(area);
        let (mut x0, mut x1) = s.x_range;
        let sy = (rc.b - rc.t) / (yr.1 - yr.0);
        if (rc.r - rc.l) / (x1 - x0) > sy {
            let (c, half) = ((x0 + x1) / 2.0, (rc.r - rc.l) / sy / 2.0);
            (x0, x1) = (c - half, c + half);
        }
        let f = axes(&mut svg, area, &spec, (x0, x1), yr);
        panel_head(&mut svg, &f, s, is_empty);
        draw_snapshot(&mut svg, &f, s);
        f.boxed(&mut svg);
    }
    Ok(svg.finish())
}

/// The panel's time (and note) on the left above it, the scale on the right.
fn panel_head(svg: &mut Svg, f: &Frame, s: &RoadSnapshot, is_empty: bool) {
    let k = f.sy() / f.sx();
    let scale_note = if s.cars.is_empty() && s.note.is_some() {
        String::new()
    } else if k > 1.02 {
        format!("vertical scale \u{d7}{k:.1}")
    } else {
        "equal scale".into()
    };
    let head = match (&s.note, s.cars.is_empty()) {
        _ if is_empty => "(no snapshots)".to_string(),
        (Some(n), false) => format!("t = {} s: {n}", fmt_num(s.time)),
        _ => format!("t = {} s", fmt_num(s.time)),
    };
    let y = f.rc.t - 6.0;
    let bold = Font::new(LABEL_PX, TEXT, Anchor::Start, Baseline::Bottom).bold();
    svg.text(&head, (f.rc.l, y), &bold);
    let grey = Font::new(11.0, Rgb(0x60, 0x60, 0x60), Anchor::End, Baseline::Bottom);
    svg.text(&scale_note, (f.rc.r, y), &grey);
}

/// Road surface and markings, then the note of an empty road, or the ego
/// path, covering disks and cars.
fn draw_snapshot(svg: &mut Svg, f: &Frame, s: &RoadSnapshot) {
    let (x0, x1) = f.x;
    let (e0, e1) = (
        s.road_edges.0.min(s.road_edges.1),
        s.road_edges.0.max(s.road_edges.1),
    );
    f.clip(svg);
    let (a, b) = (f.map((x0, e1)), f.map((x1, e0)));
    svg.rect((a.0, a.1, b.0, b.1), Some(ROAD_FILL.into()), None);
    let across = |y: f64| f.map_all(&[(x0, y), (x1, y)]);
    let lanes: Vec<Vec<Pt>> = s.lane_lines.iter().map(|y| across(*y)).collect();
    let lanes: Vec<&[Pt]> = lanes.iter().map(|l| &l[..]).collect();
    svg.lines(&lanes, Stroke::new(LANE_GREY, 1.5).dash(LANE_DASH));
    svg.lines(&[&across(e0), &across(e1)], Stroke::new(BLACK, 2.0));
    if let (Some(note), true) = (&s.note, s.cars.is_empty()) {
        svg.clip_end();
        let c = ((f.rc.l + f.rc.r) / 2.0, (f.rc.t + f.rc.b) / 2.0);
        let (hw, hh) = (text_width(note, LABEL_PX) / 2.0 + 12.0, LABEL_PX);
        let edge = Stroke::new(LANE_GREY, 1.0);
        svg.rect(
            (c.0 - hw, c.1 - hh, c.0 + hw, c.1 + hh),
            Some(WHITE.into()),
            Some(edge),
        );
        let font = Font::new(LABEL_PX, TEXT, Anchor::Middle, Baseline::Middle).bold();
        svg.text(note, c, &font);
        return;
    }
    svg.line(
        &f.map_all(&s.ego_path),
        Stroke::new(CAR_COLORS[0], 1.8).opacity(0.9),
    );
    for (kc, c) in s.cars.iter().enumerate() {
        if let Some(r) = c.disk_radius.filter(|r| *r > 0.0) {
            let st = Stroke::new(CAR_COLORS[kc % CAR_COLORS.len()], 1.2).dash(CIRCLE_DASH);
            svg.ellipse(f.map((c.x, c.y)), (r * f.sx(), r * f.sy()), None, Some(st));
        }
    }
    for (kc, c) in s.cars.iter().enumerate() {
        let fill = Fill(CAR_COLORS[kc % CAR_COLORS.len()], 0.85);
        svg.polygon(
            &f.map_all(&car_corners(c)),
            Some(fill),
            Some(Stroke::new(BLACK, 1.0)),
        );
        // Heading tick: centre to front.
        let (sn, cs) = c.heading.sin_cos();
        let front = (c.x + cs * c.length * 0.45, c.y + sn * c.length * 0.45);
        svg.line(&f.map_all(&[(c.x, c.y), front]), Stroke::new(WHITE, 1.5));
    }
    svg.clip_end();
}
