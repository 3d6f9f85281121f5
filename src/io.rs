//! File input and output: atomic writes (temp file in the same folder, then
//! rename, so a failed run never leaves a half-written file in place of a good
//! one) and the small CSV formats of the CLI.

use std::io::Write;
use std::path::{Path, PathBuf};

use thiserror::Error;

/// Errors reading or writing files.
#[derive(Debug, Error)]
pub enum IoError {
    /// An operating-system error on a path.
    #[error("{path}: {source}")]
    Os {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A CSV input that does not have the expected shape.
    #[error("{source_name}: line {line}: {message}")]
    Csv {
        /// File name or `<stdin>`.
        source_name: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// Writes `contents` to `path` atomically: a temporary sibling file, flushed, then renamed.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), IoError> {
    let os = |source| IoError::Os {
        path: path.to_owned(),
        source,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(os)
}

/// Creates a directory and its parents.
pub fn create_dir(path: &Path) -> Result<(), IoError> {
    std::fs::create_dir_all(path).map_err(|source| IoError::Os {
        path: path.to_owned(),
        source,
    })
}

/// Parses CSV text with exactly the columns `header` (in order) of finite numbers.
pub fn parse_numeric_csv(
    text: &str,
    header: &[&str],
    source_name: &str,
) -> Result<Vec<Vec<f64>>, IoError> {
    let err = |line: usize, message: String| IoError::Csv {
        source_name: source_name.to_owned(),
        line,
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (first_index, first) = lines.next().ok_or_else(|| {
        err(
            1,
            format!("empty input: expected a header `{}`", header.join(",")),
        )
    })?;
    let got: Vec<&str> = first
        .trim_start_matches('\u{feff}')
        .split(',')
        .map(str::trim)
        .collect();
    if got != header {
        let missing: Vec<&str> = header
            .iter()
            .filter(|h| !got.contains(h))
            .copied()
            .collect();
        let extra: Vec<&str> = got
            .iter()
            .filter(|g| !header.contains(g))
            .copied()
            .collect();
        let mut detail = String::new();
        if !missing.is_empty() {
            detail.push_str(&format!("; missing column(s) `{}`", missing.join("`, `")));
        }
        if !extra.is_empty() {
            detail.push_str(&format!("; unknown column(s) `{}`", extra.join("`, `")));
        }
        return Err(err(
            first_index + 1,
            format!(
                "header is `{}`, expected `{}`{detail}",
                got.join(","),
                header.join(",")
            ),
        ));
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != header.len() {
            return Err(err(
                i + 1,
                format!(
                    "{} fields, expected {} ({})",
                    fields.len(),
                    header.len(),
                    header.join(",")
                ),
            ));
        }
        let mut row = Vec::with_capacity(header.len());
        for (name, f) in header.iter().zip(&fields) {
            let v: f64 = f
                .parse()
                .map_err(|_| err(i + 1, format!("column `{name}`: `{f}` is not a number")))?;
            if !v.is_finite() {
                return Err(err(i + 1, format!("column `{name}`: `{f}` is not finite")));
            }
            row.push(v);
        }
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_errors_name_line_and_column() {
        let h = ["dx", "dy"];
        assert!(
            parse_numeric_csv("", &h, "in")
                .unwrap_err()
                .to_string()
                .contains("empty")
        );
        assert!(
            parse_numeric_csv("dx,dz\n", &h, "in")
                .unwrap_err()
                .to_string()
                .contains("header")
        );
        let e = parse_numeric_csv("dx,dy\n1,2\n1,x\n", &h, "in")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 3") && e.contains("`dy`"), "{e}");
        let e = parse_numeric_csv("dx,dy\n1,NaN\n", &h, "in")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not finite"), "{e}");
        assert_eq!(
            parse_numeric_csv("dx,dy\n1,2\n", &h, "in").unwrap(),
            vec![vec![1.0, 2.0]]
        );
    }

    #[test]
    fn atomic_write_replaces_whole_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.csv");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
