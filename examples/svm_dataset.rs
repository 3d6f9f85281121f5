//! Writes the synthetic robot-like data sets used by `dev/compare_sklearn.py`.
//!
//! Usage: `cargo run --release --example svm_dataset -- OUT_DIR [N ...]`
//!
//! Writes `OUT_DIR/train_N.csv` (class-balanced, seed `N`) for each `N`
//! (default 2000 20000 100000), `OUT_DIR/test.csv` (class-balanced, 20,000
//! rows, seed 7) and `OUT_DIR/test_natural.csv` (natural class ratio, 20,000
//! rows, seed 8). Each row is `dx,dy,theta,v,label` with `label` in {-1, 1};
//! the first line is a header. Values are written with `{:e}` (shortest
//! round-trip form), so the Rust and Python sides read bit-identical numbers.
#[path = "../tests/common/robot_data.rs"]
mod robot_data;

use std::io::{BufWriter, Write};
use std::path::Path;

fn write_csv(path: &Path, x: &[f64], y: &[f64]) -> std::io::Result<()> {
    let mut f = BufWriter::new(std::fs::File::create(path)?);
    writeln!(f, "dx,dy,theta,v,label")?;
    for (row, l) in x.chunks_exact(robot_data::D).zip(y) {
        writeln!(
            f,
            "{:e},{:e},{:e},{:e},{}",
            row[0], row[1], row[2], row[3], l
        )?;
    }
    f.flush()
}

fn main() -> std::io::Result<()> {
    let mut args = std::env::args().skip(1);
    let out = args.next().unwrap_or_else(|| "dev/data".to_string());
    let mut sizes: Vec<usize> = args
        .map(|a| a.parse().expect("N must be an integer"))
        .collect();
    if sizes.is_empty() {
        sizes = vec![2_000, 20_000, 100_000];
    }
    let out = Path::new(&out);
    std::fs::create_dir_all(out)?;
    for &n in &sizes {
        let (x, y) = robot_data::balanced(n, n as u64);
        write_csv(&out.join(format!("train_{n}.csv")), &x, &y)?;
    }
    let (x, y) = robot_data::balanced(20_000, 7);
    write_csv(&out.join("test.csv"), &x, &y)?;
    let (x, y) = robot_data::natural(20_000, 8);
    write_csv(&out.join("test_natural.csv"), &x, &y)?;
    println!(
        "wrote {} training sets and 2 test sets to {}",
        sizes.len(),
        out.display()
    );
    Ok(())
}
