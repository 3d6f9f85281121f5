//! The report's one document model ([`Block`]s) rendered to a
//! self-contained HTML page (inline SVG, no scripts, no network) and its
//! Markdown twin.

use std::fmt::Write as _;

use crate::paper::section::{Block, Figure};

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Inline markup to HTML: escaped text, `[label](#id)` as links, `` `x` `` as
/// code, `*x*` as emphasis.
fn inline_html(s: &str) -> String {
    let mut out = String::new();
    let mut rest = s;
    loop {
        let link = rest.find('[').and_then(|i| {
            let close = i + rest[i..].find("](")?;
            let end = close + rest[close..].find(')')?;
            let target = &rest[close + 2..end];
            (target.starts_with('#') || target.starts_with("https://")).then_some((i, close, end))
        });
        let code = rest.find('`').and_then(|i| {
            let end = i + 1 + rest[i + 1..].find('`')?;
            Some((i, end))
        });
        let em = rest.find('*').and_then(|i| {
            let end = i + 1 + rest[i + 1..].find('*')?;
            let inner = &rest[i + 1..end];
            (!inner.is_empty() && !inner.starts_with(' ') && !inner.ends_with(' '))
                .then_some((i, end))
        });
        let first = [link.map(|l| l.0), code.map(|c| c.0), em.map(|e| e.0)]
            .into_iter()
            .flatten()
            .min();
        match first {
            Some(i) if link.is_some_and(|l| l.0 == i) => {
                let (_, close, end) = link.unwrap_or_default();
                out.push_str(&html_escape(&rest[..i]));
                let _ = write!(
                    out,
                    "<a href=\"{}\">{}</a>",
                    html_escape(&rest[close + 2..end]),
                    inline_html(&rest[i + 1..close])
                );
                rest = &rest[end + 1..];
            }
            Some(i) if code.is_some_and(|c| c.0 == i) => {
                let (_, end) = code.unwrap_or_default();
                out.push_str(&html_escape(&rest[..i]));
                let _ = write!(out, "<code>{}</code>", html_escape(&rest[i + 1..end]));
                rest = &rest[end + 1..];
            }
            Some(i) => {
                let (_, end) = em.unwrap_or_default();
                out.push_str(&html_escape(&rest[..i]));
                let _ = write!(out, "<em>{}</em>", html_escape(&rest[i + 1..end]));
                rest = &rest[end + 1..];
            }
            None => {
                out.push_str(&html_escape(rest));
                return out;
            }
        }
    }
}

/// A cell that reads as a number (right-aligned).
fn numeric(s: &str) -> bool {
    s.len() < 28
        && s.chars()
            .next()
            .is_some_and(|c| c.is_ascii_digit() || c == '-' || c == '−')
}

const CSS: &str = "body{font-family:sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\
table{border-collapse:collapse;margin:0.8em 0;font-size:0.88em}td,th{border:1px solid #bbb;padding:0.2em 0.55em;text-align:left;vertical-align:top}\
th{background:#eee}td.n{text-align:right;white-space:nowrap}\
.v-reproduced{background:#dff0d8;font-weight:bold}.v-better{background:#d9edf7;font-weight:bold}.v-short{background:#fbe3d0;font-weight:bold}.v-none{color:#666}\
.gap{background:#f8d7da;font-weight:bold}figure{margin:1.6em 0}figcaption{font-size:0.88em;color:#444;max-width:900px}\
svg{max-width:100%;height:auto}code{background:#f3f3f3;padding:0 0.2em}h2{border-bottom:1px solid #ccc;padding-bottom:0.2em;margin-top:1.8em}\
nav ol{columns:2}details{margin:0.8em 0}summary{cursor:pointer}";

/// The HTML page of `doc`.
pub fn html(doc: &[Block], figures: &[Figure]) -> String {
    let mut h = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>feasible: reproduction report</title>\n<style>",
    );
    h.push_str(CSS);
    h.push_str("</style></head><body>\n");
    html_blocks(&mut h, doc, figures);
    h.push_str("</body></html>\n");
    h
}

fn html_blocks(h: &mut String, doc: &[Block], figures: &[Figure]) {
    for b in doc {
        match b {
            Block::Heading(level, id, text) => {
                let _ = writeln!(h, "<h{level} id=\"{id}\">{}</h{level}>", inline_html(text));
            }
            Block::Para(text) => {
                let _ = writeln!(h, "<p>{}</p>", inline_html(text));
            }
            Block::Table(header, rows, numbers) => {
                h.push_str("<table>\n<thead><tr>");
                for c in header {
                    let _ = write!(h, "<th>{}</th>", inline_html(c));
                }
                h.push_str("</tr></thead>\n<tbody>\n");
                for r in rows {
                    h.push_str("<tr>");
                    for c in r {
                        let class = match (c.class.is_empty(), *numbers && numeric(&c.text)) {
                            (true, false) => String::new(),
                            (true, true) => " class=\"n\"".to_owned(),
                            (false, false) => format!(" class=\"{}\"", c.class),
                            (false, true) => format!(" class=\"{} n\"", c.class),
                        };
                        let _ = write!(h, "<td{class}>{}</td>", inline_html(&c.text));
                    }
                    h.push_str("</tr>\n");
                }
                h.push_str("</tbody></table>\n");
            }
            Block::List(items) => {
                h.push_str("<ul>\n");
                for i in items {
                    let _ = writeln!(h, "<li>{}</li>", inline_html(i));
                }
                h.push_str("</ul>\n");
            }
            Block::Figures(group) => {
                for f in figures.iter().filter(|f| f.group == *group) {
                    let _ = writeln!(
                        h,
                        "<figure id=\"{}\">{}<figcaption><b>{}</b>: {}</figcaption></figure>",
                        f.stem,
                        strip_xml_declaration(&f.svg),
                        f.stem,
                        inline_html(&f.caption)
                    );
                }
            }
            Block::Details(summary, body) => {
                let _ = writeln!(h, "<details><summary>{}</summary>", inline_html(summary));
                html_blocks(h, body, figures);
                h.push_str("</details>\n");
            }
        }
    }
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// The Markdown twin of [`html`].
pub fn markdown(doc: &[Block], figures: &[Figure]) -> String {
    let mut m = String::new();
    md_blocks(&mut m, doc, figures);
    m
}

fn md_blocks(m: &mut String, doc: &[Block], figures: &[Figure]) {
    for b in doc {
        match b {
            Block::Heading(level, id, text) => {
                let hashes = "#".repeat(usize::from(*level));
                let _ = writeln!(m, "<a id=\"{id}\"></a>\n\n{hashes} {text}\n");
            }
            Block::Para(text) => {
                let _ = writeln!(m, "{text}\n");
            }
            Block::Table(header, rows, _) => {
                let _ = writeln!(
                    m,
                    "| {} |\n|{}",
                    header
                        .iter()
                        .map(|h| md_cell(h))
                        .collect::<Vec<_>>()
                        .join(" | "),
                    "---|".repeat(header.len())
                );
                for r in rows {
                    let cells: Vec<String> = r
                        .iter()
                        .map(|c| {
                            if c.class.starts_with("v-") && c.class != "v-none" {
                                format!("**{}**", md_cell(&c.text))
                            } else {
                                md_cell(&c.text)
                            }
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
                        "![{}]({}.svg)\n\n*{}*: {}\n",
                        f.stem, f.stem, f.stem, f.caption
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
