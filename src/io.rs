//! File input and output: atomic writes (temp file in the same folder as the
//! file's real target, then rename, so a failed run never leaves a
//! half-written file in place of a good one), checks of an output path before
//! long work, a checked standard output (a closed pipe is an error, not a
//! panic), and the small CSV formats of the CLI.
//!
//! A process whose reader closed its standard output ends quietly with
//! [`BROKEN_PIPE_EXIT`] once its files are written: [`print()`] returns
//! [`IoError::BrokenPipe`], and [`IoError::is_broken_pipe`] tells it apart.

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
    /// Standard output was closed by its reader (`EPIPE`).
    #[error("standard output closed by its reader (broken pipe)")]
    BrokenPipe,
    /// Writing standard output failed otherwise (`ENOSPC`, `EIO`, ...).
    #[error("writing standard output: {0}")]
    Stdout(std::io::Error),
    /// An output path that names something other than a regular file.
    #[error("{path}: {what}, not a regular file: refusing to write over it")]
    NotRegular {
        /// The path as given.
        path: PathBuf,
        /// What it is ("a directory", "a device or pipe", ...).
        what: &'static str,
    },
    /// An output folder that cannot hold the files.
    #[error("{path}: {message}")]
    Folder {
        /// The folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

impl IoError {
    /// Whether this is a closed standard output (the process should end
    /// quietly with [`BROKEN_PIPE_EXIT`]).
    pub fn is_broken_pipe(&self) -> bool {
        matches!(self, Self::BrokenPipe)
    }
}

/// Exit status of a process whose standard output was closed by its reader:
/// 128 + SIGPIPE (13), what a shell reports for a process ended by that signal.
pub const BROKEN_PIPE_EXIT: u8 = 141;

/// Writes `text` to standard output and flushes it. A closed pipe is
/// [`IoError::BrokenPipe`]; any other failure (a full disk, `/dev/full`) is
/// [`IoError::Stdout`]. Never panics.
pub fn print(text: &str) -> Result<(), IoError> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::BrokenPipe => IoError::BrokenPipe,
            _ => IoError::Stdout(e),
        })
}

/// Writes the line `text` to standard error: progress, warnings and error
/// messages. A closed or failing standard error is ignored, so that a reader
/// of the diagnostics going away never ends the work or loses its files
/// (`eprintln!` would panic there).
pub fn note(text: &str) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{text}").and_then(|()| err.flush());
}

/// At most this many links are followed from an output path to its target.
const MAX_LINKS: usize = 40;

/// What a path names, for messages; `None` for a regular file.
fn not_regular(meta: &std::fs::Metadata) -> Option<&'static str> {
    if meta.is_file() {
        None
    } else if meta.is_dir() {
        Some("a directory")
    } else {
        Some("a device, pipe or socket")
    }
}

/// The file an output path really names: links followed (also a dangling
/// link, whose target is then created), and an error when that target exists
/// and is not a regular file (a directory, `/dev/full`, a pipe).
pub fn output_target(path: &Path) -> Result<PathBuf, IoError> {
    let mut target = path.to_owned();
    for _ in 0..MAX_LINKS {
        let meta = match std::fs::symlink_metadata(&target) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(target),
            Err(source) => {
                return Err(IoError::Os {
                    path: target,
                    source,
                });
            }
            Ok(m) => m,
        };
        if !meta.file_type().is_symlink() {
            return match not_regular(&meta) {
                None => Ok(target),
                Some(what) => Err(IoError::NotRegular {
                    path: path.to_owned(),
                    what,
                }),
            };
        }
        let link = std::fs::read_link(&target).map_err(|source| IoError::Os {
            path: target.clone(),
            source,
        })?;
        target = match target.parent() {
            Some(dir) if link.is_relative() => dir.join(link),
            _ => link,
        };
    }
    Err(IoError::Folder {
        path: path.to_owned(),
        message: format!("more than {MAX_LINKS} symbolic links to follow"),
    })
}

/// The folder a file is written in (`.` for a bare name).
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    }
}

/// Checks that a folder exists, is a folder and takes a new file (a probe
/// file is created and removed).
fn check_folder(dir: &Path) -> Result<(), IoError> {
    let folder = |message: String| IoError::Folder {
        path: dir.to_owned(),
        message,
    };
    match std::fs::metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(folder("no such folder".into()));
        }
        Err(e) => return Err(folder(e.to_string())),
        Ok(m) if !m.is_dir() => return Err(folder("not a folder".into())),
        Ok(_) => {}
    }
    let probe = dir.join(format!(".feasible-probe{}", std::process::id()));
    std::fs::File::create(&probe).map_err(|e| folder(format!("cannot write in it ({e})")))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Checks, before long work, that `path` can take an output file: its real
/// target (links followed) is absent or a regular file, and the folder it is
/// in exists and is writable.
pub fn check_output(path: &Path) -> Result<(), IoError> {
    let target = output_target(path)?;
    check_folder(&folder_of(&target))
}

/// Checks, before long work, that `dir` can take output files: an existing
/// `dir` must be a writable folder; an absent one (created later, with its
/// parents, by the writer) needs its nearest existing ancestor to be one.
/// Creates nothing, so that a run that fails later leaves no folder behind.
pub fn check_output_dir(dir: &Path) -> Result<(), IoError> {
    let mut here = dir.to_owned();
    loop {
        match std::fs::metadata(&here) {
            Ok(m) if !m.is_dir() => {
                let message = if here == dir {
                    "exists and is not a folder".to_owned()
                } else {
                    format!("{} exists and is not a folder", here.display())
                };
                return Err(IoError::Folder {
                    path: dir.to_owned(),
                    message,
                });
            }
            Ok(_) => return check_folder(&here),
            Err(_) => match here.parent() {
                Some(p) if !p.as_os_str().is_empty() => here = p.to_owned(),
                _ => return check_folder(Path::new(".")),
            },
        }
    }
}

/// Writes `contents` to `path` atomically: a temporary file beside the real
/// target ([`output_target`]: a link is followed, not replaced; a directory or
/// device is refused), flushed, then renamed over it.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), IoError> {
    let target = output_target(path)?;
    let os = |source| IoError::Os {
        path: path.to_owned(),
        source,
    };
    let dir = folder_of(&target);
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()?;
        std::fs::rename(&tmp, &target)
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

/// At most this many data rows in one CSV input (memory follows them).
pub const MAX_CSV_ROWS: usize = 10_000_000;

/// A point `X,Y` of a command-line flag: two finite numbers separated by a comma.
pub fn parse_point(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 2 {
        return Err(format!(
            "expected X,Y (two numbers separated by a comma), got `{s}`"
        ));
    }
    let mut p = [0.0; 2];
    for (i, part) in parts.iter().enumerate() {
        let v: f64 = part
            .trim()
            .parse()
            .map_err(|_| format!("`{part}` is not a number"))?;
        if !v.is_finite() {
            return Err(format!("`{part}` is not finite"));
        }
        p[i] = v;
    }
    Ok(p)
}

/// One of `count` contiguous shards of a list of rows, the `index`-th
/// (1-based): `feasible label --shard K/N`, for the array jobs of a batch
/// scheduler (Slurm's `--array=1-N`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// Which shard, `1..=count`.
    pub index: u64,
    /// How many shards.
    pub count: u64,
}

impl Shard {
    /// The rows of this shard among `rows` rows: `[(K-1) rows / N, K rows / N)`,
    /// so that the `N` shards cover the rows in order, their sizes differing
    /// by one at most (a shard past the rows is empty).
    pub fn range(&self, rows: usize) -> std::ops::Range<usize> {
        let at = |k: u64| (u128::from(k) * rows as u128 / u128::from(self.count.max(1))) as usize;
        at(self.index - 1)..at(self.index)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// A shard `K/N` of a command-line flag: whole numbers with `1 <= K <= N`.
pub fn parse_shard(s: &str) -> Result<Shard, String> {
    let expected = "expected K/N, the K-th of N shards with 1 <= K <= N (e.g. 1/4)";
    let Some((k, n)) = s.split_once('/') else {
        return Err(format!("{expected}, got `{s}`"));
    };
    let whole = |part: &str| {
        part.trim()
            .parse::<u64>()
            .map_err(|_| format!("{expected}: `{part}` is not a whole number"))
    };
    let (index, count) = (whole(k)?, whole(n)?);
    if count == 0 {
        return Err(format!(
            "{expected}: N = 0, there must be at least one shard"
        ));
    }
    if !(1..=count).contains(&index) {
        return Err(format!("{expected}: K = {index} is not in 1..={count}"));
    }
    Ok(Shard { index, count })
}

/// Rows as CSV under `header` (cells with a comma or quote quoted).
pub fn csv_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let quote = |c: &str| {
        if c.contains(',') || c.contains('"') {
            format!("\"{}\"", c.replace('"', "\"\""))
        } else {
            c.to_owned()
        }
    };
    let mut s = header
        .iter()
        .map(|h| quote(h))
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    for r in rows {
        s.push_str(&r.iter().map(|c| quote(c)).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

/// Parses CSV text with exactly the columns `header` (in order) of finite
/// numbers, at most [`MAX_CSV_ROWS`] rows.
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
        if rows.len() == MAX_CSV_ROWS {
            return Err(err(
                i + 1,
                format!("more than {MAX_CSV_ROWS} rows: split the input into smaller files"),
            ));
        }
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

/// The manifest of a run folder ([`MANIFEST`]): which run wrote it, with
/// what settings, and every file it wrote (paths relative to the folder).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_FORMAT`].
    pub format: String,
    /// Unique id of the run (process id and start time).
    pub run_id: String,
    /// `running` while the run writes, `complete` once it finished.
    pub status: String,
    /// The run's settings (seed, options), as the caller gave them.
    pub settings: serde_json::Value,
    /// Every file the run wrote, relative to the folder.
    pub files: Vec<String>,
}

/// Name of the manifest file of a run folder.
pub const MANIFEST: &str = "manifest.json";
/// Name of the lock file of a run folder (held while a run writes).
pub const LOCK: &str = ".feasible.lock";
/// Format tag of [`Manifest`].
pub const MANIFEST_FORMAT: &str = "feasible-manifest/1";

/// A folder that holds the files of one run: locked while the run writes
/// (a second run into it fails at once), with a [`Manifest`] that lists every
/// file written. Opening it refuses a folder with files no earlier run listed
/// (foreign files) and removes the files of the earlier run, so that the
/// folder never mixes two runs; the manifest is rewritten before each file
/// (status `running`) and marked `complete` by [`RunFolder::finish`].
pub struct RunFolder {
    dir: PathBuf,
    /// Holds the lock until dropped.
    _lock: std::fs::File,
    manifest: std::sync::Mutex<Manifest>,
}

/// Every file below `dir`, relative to it, except the lock and the manifest.
fn files_below(dir: &Path) -> Result<Vec<String>, IoError> {
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        let here = dir.join(&rel);
        let entries = std::fs::read_dir(&here).map_err(|source| IoError::Os {
            path: here.clone(),
            source,
        })?;
        for entry in entries {
            let entry = entry.map_err(|source| IoError::Os {
                path: here.clone(),
                source,
            })?;
            let rel = rel.join(entry.file_name());
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(rel);
            } else {
                let name = rel.to_string_lossy().replace('\\', "/");
                if name != LOCK && name != MANIFEST {
                    out.push(name);
                }
            }
        }
    }
    out.sort();
    Ok(out)
}

impl RunFolder {
    /// Creates (if needed), checks and locks `dir` for a run with `settings`.
    pub fn open(dir: &Path, settings: serde_json::Value) -> Result<Self, IoError> {
        let folder = |message: String| IoError::Folder {
            path: dir.to_owned(),
            message,
        };
        check_output_dir(dir)?;
        create_dir(dir)?;
        let lock_path = dir.join(LOCK);
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .map_err(|source| IoError::Os {
                path: lock_path.clone(),
                source,
            })?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(folder(
                    "another run is writing into this folder (it holds .feasible.lock); wait for it or choose another folder".into(),
                ));
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(folder(format!("cannot lock {LOCK}: {e}")));
            }
        }
        let manifest_path = dir.join(MANIFEST);
        let previous: Vec<String> = match std::fs::read_to_string(&manifest_path) {
            Ok(text) => serde_json::from_str::<Manifest>(&text)
                .map_err(|e| {
                    folder(format!(
                        "{MANIFEST} is not a run manifest ({e}); remove it or choose another folder"
                    ))
                })?
                .files,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(source) => {
                return Err(IoError::Os {
                    path: manifest_path,
                    source,
                });
            }
        };
        let foreign: Vec<String> = files_below(dir)?
            .into_iter()
            .filter(|f| !previous.contains(f))
            .collect();
        if !foreign.is_empty() {
            let shown: Vec<&str> = foreign.iter().take(5).map(String::as_str).collect();
            return Err(folder(format!(
                "holds {} file(s) that no earlier run listed in {MANIFEST} ({}{}): choose an empty folder or remove them",
                foreign.len(),
                shown.join(", "),
                if foreign.len() > shown.len() {
                    ", ..."
                } else {
                    ""
                }
            )));
        }
        for f in &previous {
            let path = dir.join(f);
            match std::fs::remove_file(&path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(IoError::Os { path, source: e });
                }
                _ => {}
            }
            if let Some(parent) = Path::new(f).parent()
                && !parent.as_os_str().is_empty()
            {
                // Only succeeds once the subfolder is empty.
                let _ = std::fs::remove_dir(dir.join(parent));
            }
        }
        let started = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let run = Self {
            dir: dir.to_owned(),
            _lock: lock,
            manifest: std::sync::Mutex::new(Manifest {
                format: MANIFEST_FORMAT.into(),
                run_id: format!("{}-{started:x}", std::process::id()),
                status: "running".into(),
                settings,
                files: Vec::new(),
            }),
        };
        run.save_manifest(&run.lock_manifest())?;
        Ok(run)
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn lock_manifest(&self) -> std::sync::MutexGuard<'_, Manifest> {
        self.manifest.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn save_manifest(&self, m: &Manifest) -> Result<(), IoError> {
        let json = serde_json::to_string_pretty(m).map_err(|e| IoError::Folder {
            path: self.dir.clone(),
            message: format!("{MANIFEST}: {e}"),
        })?;
        write_atomic(&self.dir.join(MANIFEST), json.as_bytes())
    }

    /// Lists `rel` (a path relative to the folder) in the manifest before a
    /// file is written there by other code.
    pub fn record(&self, rel: &str) -> Result<(), IoError> {
        let mut m = self.lock_manifest();
        if !m.files.iter().any(|f| f == rel) {
            m.files.push(rel.to_owned());
            self.save_manifest(&m)?;
        }
        Ok(())
    }

    /// Writes `contents` to `rel` (relative to the folder) atomically,
    /// listed in the manifest first.
    pub fn write(&self, rel: &str, contents: &[u8]) -> Result<(), IoError> {
        self.record(rel)?;
        write_atomic(&self.dir.join(rel), contents)
    }

    /// Marks the manifest `complete` and releases the lock; returns it.
    pub fn finish(self) -> Result<Manifest, IoError> {
        let mut m = self.lock_manifest().clone();
        m.status = "complete".into();
        m.files.sort();
        self.save_manifest(&m)?;
        Ok(m)
    }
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

    #[test]
    fn writes_follow_links_and_refuse_special_files() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("target.json");
        let link = dir.path().join("link.json");
        std::fs::write(&target, b"old").unwrap();
        std::os::unix::fs::symlink("target.json", &link).unwrap();
        check_output(&link).unwrap();
        write_atomic(&link, b"new").unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        let e = write_atomic(Path::new("/dev/null"), b"x")
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a regular file"), "{e}");
        let e = check_output(dir.path()).unwrap_err().to_string();
        assert!(e.contains("a directory"), "{e}");
        let e = check_output(&dir.path().join("no/such.json"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no such folder"), "{e}");
        let e = check_output_dir(&target).unwrap_err().to_string();
        assert!(e.contains("not a folder"), "{e}");
    }

    #[test]
    fn run_folder_locks_lists_and_replaces_its_files() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let run = RunFolder::open(&out, serde_json::json!({"seed": 1})).unwrap();
        let e = RunFolder::open(&out, serde_json::json!({}))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("another run"), "{e}");
        run.write("a.txt", b"1").unwrap();
        run.write("sub/b.txt", b"1").unwrap_err(); // the subfolder is the caller's
        create_dir(&out.join("sub")).unwrap();
        run.write("sub/b.txt", b"1").unwrap();
        let m = run.finish().unwrap();
        assert_eq!(m.files, ["a.txt", "sub/b.txt"]);
        // A second run removes what the first wrote and it does not.
        let run = RunFolder::open(&out, serde_json::json!({"seed": 2})).unwrap();
        assert!(!out.join("a.txt").exists() && !out.join("sub").exists());
        run.write("c.txt", b"2").unwrap();
        run.finish().unwrap();
        std::fs::write(out.join("mine.txt"), b"user").unwrap();
        let e = RunFolder::open(&out, serde_json::json!({}))
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("mine.txt") && e.contains("no earlier run"),
            "{e}"
        );
        assert!(out.join("c.txt").exists());
    }

    #[test]
    fn shards_cover_the_rows_in_order() {
        for rows in [0usize, 1, 2, 7, 10, 1001] {
            for count in [1u64, 2, 3, 8, 20] {
                let ranges: Vec<_> = (1..=count)
                    .map(|index| Shard { index, count }.range(rows))
                    .collect();
                assert_eq!(ranges[0].start, 0);
                assert_eq!(ranges[ranges.len() - 1].end, rows);
                for w in ranges.windows(2) {
                    assert_eq!(w[0].end, w[1].start, "{rows} rows, {count} shards");
                }
                let sizes: Vec<usize> = ranges.iter().map(|r| r.len()).collect();
                let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
                assert!(hi - lo <= 1, "{rows} rows, {count} shards: {sizes:?}");
            }
        }
        assert_eq!(parse_shard("2/3"), Ok(Shard { index: 2, count: 3 }));
        for (bad, needle) in [
            ("0/2", "K = 0"),
            ("3/2", "K = 3"),
            ("1/0", "N = 0"),
            ("a/b", "`a`"),
            ("1/b", "`b`"),
            ("-1/2", "`-1`"),
            ("12", "got `12`"),
        ] {
            let e = parse_shard(bad).unwrap_err();
            assert!(e.contains(needle) && e.contains("K/N"), "{bad}: {e}");
        }
    }

    #[test]
    fn csv_rows_are_bounded() {
        let mut text = String::from("x\n");
        for _ in 0..=MAX_CSV_ROWS {
            text.push_str("1\n");
        }
        let e = parse_numeric_csv(&text, &["x"], "in")
            .unwrap_err()
            .to_string();
        assert!(e.contains("more than 10000000 rows"), "{e}");
    }
}
