//! Synthetic data resembling the robot feasibility sets, shared by the SVM
//! tests, examples and benches (included with `#[path]`, so it is not part of
//! the library).
//!
//! A state is `z = (dx, dy, theta, v)`: `(dx, dy)` is the robot position
//! relative to the centre of a disk obstacle, with distance
//! `r = |(dx, dy)|` uniform in `[7, 13]` and bearing uniform in `[-pi, pi]`;
//! `theta` (heading) is uniform in `[-pi, pi]` and `v` (speed) uniform in
//! `[0, 2]`. With `cos(alpha) = -(dx cos(theta) + dy sin(theta)) / r` the
//! cosine of the angle between the heading and the direction to the centre,
//! the label is `-1` ("heading fast toward the disk near it") when
//! `v cos(alpha) > 0.28 (r - 5)` and `+1` otherwise — about 7.4 % negatives.
#![allow(dead_code)]

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// State dimension.
pub const D: usize = 4;

/// Ground-truth label of a state (`+1` feasible, `-1` infeasible).
pub fn label(z: &[f64]) -> f64 {
    let r = z[0].hypot(z[1]);
    let cos_alpha = -(z[0] * z[2].cos() + z[1] * z[2].sin()) / r;
    if z[3] * cos_alpha > 0.28 * (r - 5.0) {
        -1.0
    } else {
        1.0
    }
}

/// One state drawn from the sampling distribution described in the module doc.
pub fn sample_state(rng: &mut ChaCha8Rng) -> [f64; D] {
    let r = rng.random_range(7.0..13.0);
    let bearing: f64 = rng.random_range(-PI..PI);
    let theta = rng.random_range(-PI..PI);
    let v = rng.random_range(0.0..2.0);
    [r * bearing.cos(), r * bearing.sin(), theta, v]
}

/// `n` states from the natural distribution (about 7.4 % negatives):
/// row-major samples (`n * D`) and labels.
pub fn natural(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Vec::with_capacity(n * D);
    let mut y = Vec::with_capacity(n);
    for _ in 0..n {
        let z = sample_state(&mut rng);
        x.extend_from_slice(&z);
        y.push(label(&z));
    }
    (x, y)
}

/// A class-balanced set: `n / 2` negatives and `n - n / 2` positives drawn by
/// rejection from the natural distribution, then shuffled.
pub fn balanced(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let want_neg = n / 2;
    let want_pos = n - want_neg;
    let (mut pos, mut neg) = (Vec::new(), Vec::new());
    while pos.len() < want_pos || neg.len() < want_neg {
        let z = sample_state(&mut rng);
        if label(&z) > 0.0 {
            if pos.len() < want_pos {
                pos.push(z);
            }
        } else if neg.len() < want_neg {
            neg.push(z);
        }
    }
    let mut rows: Vec<([f64; D], f64)> = pos
        .into_iter()
        .map(|z| (z, 1.0))
        .chain(neg.into_iter().map(|z| (z, -1.0)))
        .collect();
    for i in (1..rows.len()).rev() {
        let j = rng.random_range(0..=i);
        rows.swap(i, j);
    }
    let mut x = Vec::with_capacity(n * D);
    let mut y = Vec::with_capacity(n);
    for (z, l) in rows {
        x.extend_from_slice(&z);
        y.push(l);
    }
    (x, y)
}
