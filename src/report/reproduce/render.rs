//! The report's one document model ([`Block`]s) written once, as Markdown
//! (`report.md`), and that Markdown rendered by `pulldown-cmark` to a
//! self-contained HTML page (inline SVG, no scripts, no network).
//!
//! The Markdown carries what plain Markdown cannot say as inline HTML,
//! which both readers understand: anchors in headings (`<a id>`), verdict and
//! gap cells as `<span class>`, figures inside `<figure>` with a
//! `<figcaption>`, and folded parts in `<details>`. The HTML page differs
//! only in that each figure's image is the SVG itself.

use std::fmt::Write as _;

use pulldown_cmark::{Event, Options, Parser, Tag, TagEnd, html::push_html};

use crate::paper::section::{Block, Cell, Figure};

const CSS: &str = "body{font-family:sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\
table{border-collapse:collapse;margin:0.8em 0;font-size:0.88em}td,th{border:1px solid #bbb;padding:0.2em 0.55em;text-align:left;vertical-align:top}\
th{background:#eee}td[style*=right]{white-space:nowrap}\
td:has(>.v-reproduced){background:#dff0d8}td:has(>.v-better){background:#d9edf7}td:has(>.v-short){background:#fbe3d0}td:has(>.gap){background:#f8d7da}\
.v-reproduced,.v-better,.v-short,.gap{font-weight:bold}.v-none{color:#666}figure{margin:1.6em 0}figcaption{font-size:0.88em;color:#444;max-width:900px}\
svg{max-width:100%;height:auto}code{background:#f3f3f3;padding:0 0.2em}h2{border-bottom:1px solid #ccc;padding-bottom:0.2em;margin-top:1.8em}\
nav ol{columns:2}details{margin:0.8em 0}summary{cursor:pointer}";

/// The HTML page of the Markdown `markdown` (from [`markdown`]), with the
/// image of each of `figures` replaced by its SVG.
pub fn html(markdown: &str, figures: &[Figure]) -> String {
    let events: Vec<Event> = Parser::new_ext(markdown, Options::ENABLE_TABLES).collect();
    let mut body = Vec::with_capacity(events.len());
    let mut i = 0;
    while i < events.len() {
        // A paragraph of one figure image: the SVG itself, unwrapped.
        if let (Event::Start(Tag::Paragraph), Some(Event::Start(Tag::Image { dest_url, .. }))) =
            (&events[i], events.get(i + 1))
        {
            let svg = figures
                .iter()
                .find(|f| dest_url.strip_suffix(".svg") == Some(f.stem.as_str()));
            if let Some(f) = svg {
                let end = events[i..]
                    .iter()
                    .position(|e| matches!(e, Event::End(TagEnd::Paragraph)))
                    .map_or(events.len(), |k| i + k + 1);
                body.push(Event::Html(strip_xml_declaration(&f.svg).to_owned().into()));
                i = end;
                continue;
            }
        }
        body.push(events[i].clone());
        i += 1;
    }
    let mut h = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>feasible: reproduction report</title>\n<style>",
    );
    h.push_str(CSS);
    h.push_str("</style></head><body>\n");
    push_html(&mut h, body.into_iter());
    h.push_str("</body></html>\n");
    h
}

/// A cell that reads as a number.
fn numeric(s: &str) -> bool {
    s.len() < 28
        && s.chars()
            .next()
            .is_some_and(|c| c.is_ascii_digit() || c == '-' || c == '−')
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// The report as Markdown: the one rendering of `doc` ([`html`] renders it on).
pub fn markdown(doc: &[Block], figures: &[Figure]) -> String {
    let mut m = String::new();
    md_blocks(&mut m, doc, figures);
    m
}

/// The Markdown alignment row: right for a column of numbers (every cell
/// numeric or `-`) when the table asks for it.
fn alignment(header: &[String], rows: &[Vec<Cell>], numbers: bool) -> String {
    (0..header.len())
        .map(|k| {
            let mut cells = rows
                .iter()
                .filter_map(|r| r.get(k))
                .map(|c| c.text.as_str());
            let right = numbers
                && cells.clone().any(numeric)
                && cells.all(|t| t == "-" || t.is_empty() || numeric(t));
            if right { "---:|" } else { "---|" }
        })
        .collect()
}

fn md_blocks(m: &mut String, doc: &[Block], figures: &[Figure]) {
    for b in doc {
        match b {
            Block::Heading(level, id, text) => {
                let hashes = "#".repeat(usize::from(*level));
                let _ = writeln!(m, "{hashes} <a id=\"{id}\"></a>{text}\n");
            }
            Block::Para(text) => {
                let _ = writeln!(m, "{text}\n");
            }
            Block::Table(header, rows, numbers) => {
                let head: Vec<String> = header.iter().map(|h| md_cell(h)).collect();
                let _ = writeln!(
                    m,
                    "| {} |\n|{}",
                    head.join(" | "),
                    alignment(header, rows, *numbers)
                );
                for r in rows {
                    let cells: Vec<String> = r
                        .iter()
                        .map(|c| match c.class {
                            "" => md_cell(&c.text),
                            class => format!("<span class=\"{class}\">{}</span>", md_cell(&c.text)),
                        })
                        .collect();
                    let _ = writeln!(m, "| {} |", cells.join(" | "));
                }
                m.push('\n');
            }
            Block::List(items) => {
                for i in items {
                    let _ = writeln!(m, "- {i}");
                }
                m.push('\n');
            }
            Block::Figures(group) => {
                for f in figures.iter().filter(|f| f.group == *group) {
                    let _ = writeln!(
                        m,
                        "<figure id=\"{0}\">\n\n![{0}]({0}.svg)\n\n<figcaption>\n\n**{0}**: {1}\n\n</figcaption>\n</figure>\n",
                        f.stem, f.caption
                    );
                }
            }
            Block::Details(summary, body) => {
                let _ = writeln!(m, "<details><summary>{summary}</summary>\n");
                md_blocks(m, body, figures);
                m.push_str("</details>\n\n");
            }
        }
    }
}

fn strip_xml_declaration(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}
