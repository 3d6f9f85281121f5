//! Tests of the figure kit: content, input checks and SVG structure.

use super::axes::fmt_num;
use super::scatter::{SCATTER_MAX_POINTS, ordinal};
use super::*;

fn well_formed(svg: &str) {
    assert!(svg.starts_with("<svg"), "does not start with <svg");
    // display size and a viewBox of the same size
    let attr = |name: &str| -> Vec<f64> {
        let i = svg.find(&format!(" {name}=\"")).expect(name) + name.len() + 3;
        let j = i + svg[i..].find('"').unwrap();
        svg[i..j].split(' ').map(|v| v.parse().unwrap()).collect()
    };
    let (w, h, vb) = (attr("width")[0], attr("height")[0], attr("viewBox"));
    assert!(w >= 300.0 && h >= 150.0, "{w}x{h}");
    assert_eq!(vb, vec![0.0, 0.0, w, h]);
    assert!(svg.trim_end().ends_with("</svg>"), "no closing </svg>");
    assert_eq!(svg.matches("<svg").count(), 1);
    assert_eq!(svg.matches("</svg>").count(), 1);
    assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
    assert_eq!(
        svg.matches("<title>").count(),
        svg.matches("</title>").count()
    );
    balanced(svg);
}

/// A tiny XML well-formedness check: every tag closes in order, attribute
/// values are quoted, text holds no raw `<` or `&` outside entities.
fn balanced(svg: &str) {
    let mut open: Vec<&str> = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find('<') {
        let text = &rest[..i];
        for (k, _) in text.match_indices('&') {
            let ent = &text[k..];
            assert!(
                ["&lt;", "&gt;", "&amp;", "&quot;", "&apos;"]
                    .iter()
                    .any(|e| ent.starts_with(e)),
                "raw & in text {text:?}"
            );
        }
        let j = i + rest[i..].find('>').expect("unclosed tag");
        let tag = &rest[i + 1..j];
        assert_eq!(
            tag.matches('"').count() % 2,
            0,
            "unbalanced quotes in <{tag}>"
        );
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(open.pop(), Some(name), "</{name}> closes the wrong element");
        } else if !tag.ends_with('/') {
            open.push(tag.split_whitespace().next().expect("tag name"));
        }
        rest = &rest[j + 1..];
    }
    assert!(open.is_empty(), "unclosed {open:?}");
    assert!(rest.trim().is_empty(), "text after the root: {rest:?}");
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
    assert!(svg.contains(">a</text>"));
    assert!(svg.contains(">b</text>"));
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
}

#[test]
fn dashed_series_carry_a_dasharray_and_content_is_clipped() {
    let mut fig = time_fig();
    fig.panels[0].series[1].dash = Dash::Dashed;
    let svg = time_svg(&fig).unwrap();
    well_formed(&svg);
    // The dashed series (7 on, 4 off) and the bounds (also 7 4, at opacity 0.7).
    assert!(svg.contains("stroke-dasharray=\"7 4\""));
    let group = |id: &str| {
        let g = svg.find(&format!("clip-path=\"url(#{id})\"")).unwrap();
        &svg[g..g + svg[g..].find("</g>").unwrap()]
    };
    let dashed_b = |g: &str| {
        g.lines()
            .filter(|l| l.contains("stroke=\"#ff7f0e\"") && l.contains("stroke-dasharray"))
            .count()
    };
    let ids = clip_ids(&svg);
    assert_eq!(dashed_b(group(&ids[0])), 1, "series b dashed in panel 1");
    assert_eq!(dashed_b(group(&ids[1])), 0, "and solid in panel 2");
    // One clipPath per panel, each referenced by one group.
    let ids = clip_ids(&svg);
    assert_eq!(ids.len(), 2);
    for id in &ids {
        assert_eq!(svg.matches(&format!("clip-path=\"url(#{id})\"")).count(), 1);
    }
    // Series lines are inside a clipped group.
    assert!(group(&ids[0]).contains("stroke=\"#1f77b4\""));
    // Another figure has other ids: inlined in one page, neither clips the other.
    let other = time_svg(&TimeFigure {
        title: "other".into(),
        ..time_fig()
    })
    .unwrap();
    assert!(clip_ids(&other).iter().all(|id| !ids.contains(id)));
}

/// The ids of the clip paths of `svg`, in order.
fn clip_ids(svg: &str) -> Vec<String> {
    svg.split("<clipPath id=\"")
        .skip(1)
        .map(|r| r[..r.find('"').unwrap()].to_owned())
        .collect()
}

#[test]
fn maps_clip_their_content_and_dash_safe_circles() {
    let svg = map_svg(&map_fig()).unwrap();
    let ids = clip_ids(&svg);
    assert_eq!(ids.len(), 1);
    assert!(svg.contains(&format!("<g clip-path=\"url(#{})\">", ids[0])));
    assert!(
        svg.contains("stroke-dasharray=\"6 4\""),
        "dashed safe circles"
    );
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
}

#[test]
fn nan_gives_non_finite_with_the_index() {
    let fig = RunMap {
        controllers: vec!["c".into()],
        runs: vec![
            MapRun::default(),
            MapRun {
                points: vec![(0.0, 0.0), (1.0, 1.0), (f64::INFINITY, 2.0)],
                ..Default::default()
            },
        ],
        ..Default::default()
    };
    let err = run_map_svg(&fig).unwrap_err();
    assert_eq!(
        err,
        PlotError::NonFinite {
            item: "run 1 points".into(),
            index: 2
        }
    );
    let fig = ScatterFigure {
        points: vec![(0.0, 0.0, 1), (1.0, 1.0, -1), (0.5, f64::NAN, 1)],
        ..Default::default()
    };
    assert_eq!(
        scatter_svg(&fig).unwrap_err(),
        PlotError::NonFinite {
            item: "scatter points".into(),
            index: 2
        }
    );
}

#[test]
fn titles_are_escaped() {
    let svg = map_svg(&MapFigure {
        title: "a < b & \"c\"".into(),
        ..Default::default()
    })
    .unwrap();
    well_formed(&svg);
    assert!(svg.contains("<title>a &lt; b &amp; &quot;c&quot;</title>"));
}
