//! The unicycle robot of the case studies (paper eq. "robot";
//! `docs/method.md`, sections 1–2): state `(x, y, θ, v)`, control `(u1, u2)`,
//! `x' = v cos θ`, `y' = v sin θ`, `θ' = u1`, `v' = u2`, with its exact
//! zero-order-hold step: a closed form centred on the mid-step, with the
//! series of `sin g/g` near zero turn rate ([`unicycle_exact_step`]), checked
//! against the by-parts closed form with a Gauss–Legendre rule near zero
//! turn rate ([`unicycle_step_quadrature`]).

use crate::core::system::{ControlAffine, Scalar};

/// The unicycle: `x' = v cos θ`, `y' = v sin θ`, `θ' = u1`, `v' = u2`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Unicycle;

/// Robot state `(x, y, θ, v)`.
pub type RobotState = [f64; 4];

/// Robot control `(u1, u2)`: turn rate and acceleration.
pub type RobotControl = [f64; 2];

impl ControlAffine<4, 2> for Unicycle {
    fn state_names(&self) -> [&'static str; 4] {
        ["x", "y", "theta", "v"]
    }
    fn control_names(&self) -> [&'static str; 2] {
        ["u1", "u2"]
    }
    fn drift<S: Scalar>(&self, x: &[S; 4], _t: S) -> [S; 4] {
        [
            x[3] * x[2].cos(),
            x[3] * x[2].sin(),
            S::from(0.0),
            S::from(0.0),
        ]
    }
    fn actuation<S: Scalar>(&self, _x: &[S; 4], _t: S) -> [[S; 2]; 4] {
        let (zero, one) = (S::from(0.0), S::from(1.0));
        [[zero, zero], [zero, zero], [one, zero], [zero, one]]
    }
    fn step(&self, x: &[f64; 4], u: &[f64; 2], _t: f64, dt: f64) -> [f64; 4] {
        unicycle_exact_step(x, u, dt)
    }
}

/// Eight-point Gauss–Legendre nodes on `[-1, 1]` (positive half; the rule is symmetric).
const GL8_NODES: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
/// Weights matching [`GL8_NODES`].
const GL8_WEIGHTS: [f64; 4] = [
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

/// Below this `|u1 dt|` the position integral uses Gauss–Legendre quadrature
/// instead of the closed form, whose `1/u1²` term cancels digits as `u1 → 0`.
///
/// With 8 nodes the rule integrates `(v0 + u2 t) cos(θ0 + u1 t)` to a relative
/// error below `(u1 dt)^16 / 16!` (< 1e-18 at 0.5), so both branches are exact
/// to machine precision.
pub const QUADRATURE_TURN_THRESHOLD: f64 = 0.5;

/// Exact zero-order-hold step of the unicycle (`docs/method.md`, section 2):
/// the closed form [`unicycle_step_closed_form`] (one `sin_cos` per step),
/// equal to the quadrature reference [`unicycle_step_quadrature`] within
/// `1e-13` relative (tests check it on the step vectors and by a property
/// test).
///
/// ```
/// use feasible::systems::unicycle::unicycle_exact_step;
/// // Straight line at constant acceleration: x = v0 t + u2 t²/2.
/// let s = unicycle_exact_step(&[0.0, 0.0, 0.0, 1.0], &[0.0, 0.5], 0.1);
/// assert!((s[0] - (0.1 + 0.5 * 0.01 / 2.0)).abs() < 1e-15);
/// assert!((s[3] - 1.05).abs() < 1e-15);
/// ```
#[inline]
pub fn unicycle_exact_step(s: &RobotState, u: &RobotControl, dt: f64) -> RobotState {
    unicycle_step_closed_form(s, u, dt)
}

/// The exact step by the closed form obtained by parts, with a quadrature
/// near zero turn rate: the test reference of [`unicycle_exact_step`].
///
/// With `u` held, `θ(t) = θ0 + u1 t`, `v(t) = v0 + u2 t` and
/// `x(dt) = x0 + ∫₀^dt v(t) cos θ(t) dt` (likewise `y` with `sin`). For
/// `|u1 dt| ≥ 0.5` the integral is the closed form obtained by parts,
/// `Δx = [v(dt) sin θ(dt) − v0 sin θ0]/u1 + u2 [cos θ(dt) − cos θ0]/u1²`;
/// below, an 8-point Gauss–Legendre rule (16 `sin_cos`), exact to machine
/// precision there.
///
/// ```
/// use feasible::systems::unicycle::dynamics::unicycle_step_quadrature;
/// let s = unicycle_step_quadrature(&[0.0, 0.0, 0.0, 1.0], &[0.0, 0.5], 0.1);
/// assert!((s[0] - (0.1 + 0.5 * 0.01 / 2.0)).abs() < 1e-15);
/// ```
pub fn unicycle_step_quadrature(s: &RobotState, u: &RobotControl, dt: f64) -> RobotState {
    let [x0, y0, th0, v0] = *s;
    let [u1, u2] = *u;
    let th1 = th0 + u1 * dt;
    let v1 = v0 + u2 * dt;
    let (dx, dy) = if (u1 * dt).abs() >= QUADRATURE_TURN_THRESHOLD {
        let (s0, c0) = th0.sin_cos();
        let (s1, c1) = th1.sin_cos();
        let inv = 1.0 / u1;
        let dx = (v1 * s1 - v0 * s0) * inv + u2 * (c1 - c0) * inv * inv;
        let dy = -(v1 * c1 - v0 * c0) * inv + u2 * (s1 - s0) * inv * inv;
        (dx, dy)
    } else {
        let half = 0.5 * dt;
        let mut dx = 0.0;
        let mut dy = 0.0;
        for (node, w) in GL8_NODES.iter().zip(GL8_WEIGHTS.iter()) {
            for t in [half * (1.0 - node), half * (1.0 + node)] {
                let (st, ct) = (th0 + u1 * t).sin_cos();
                let vt = v0 + u2 * t;
                dx += w * vt * ct;
                dy += w * vt * st;
            }
        }
        (dx * half, dy * half)
    };
    [x0 + dx, y0 + dy, th1, v1]
}

// The exact zero-order-hold step of the unicycle in closed form, with at
// most two `sin_cos` evaluations.
//
// With `u = (u1, u2)` held over `[0, dt]`, `θ(t) = θ0 + u1 t`,
// `v(t) = v0 + u2 t`, and the position moves by `Δx = ∫₀^dt v cos θ`,
// `Δy = ∫₀^dt v sin θ`. Centred on the midpoint `t = dt/2 + τ`, with
//
// ```text
//     g = u1·dt/2,   θm = θ0 + g,   vm = v0 + u2·dt/2,
//     S(g) = sin g / g,   T(g) = (sin g − g cos g) / g²,
// ```
//
// the odd parts of the integrand cancel over `τ ∈ [−dt/2, dt/2]` and
//
// ```text
//     Δx = dt·[vm S(g) cos θm − (u2 dt/2) T(g) sin θm]
//     Δy = dt·[vm S(g) sin θm + (u2 dt/2) T(g) cos θm]
// ```
//
// (`∫ cos(u1τ) dτ = dt S(g)`, `∫ τ sin(u1τ) dτ = (dt²/2) T(g)`). This is the
// closed form by parts, `Δx = [v1 sin θ1 − v0 sin θ0]/u1 + u2 [cos θ1 −
// cos θ0]/u1²`, rewritten without its `1/u1²` cancellation: `S` and `T` are
// smooth and bounded (`S(0) = 1`, `T(g) ≈ g/3`), so the formula holds for
// every `u1` (zero, negative, tiny) and either sign of `dt`. One `sin_cos`
// gives `θm`; `S` and `T` come from their Taylor series for `|g| ≤`
// [`SERIES_HALF_TURN`] (every practical step: `|u1 dt| ≤ 0.02`) and from
// one more `sin_cos` above.
//
// # Error bound of the series
//
// `S(g) = Σₖ (−1)ᵏ g²ᵏ/(2k+1)!` and `T(g) = g·C(g)` with
// `C(g) = Σₖ (−1)ᵏ 2(k+1) g²ᵏ/(2k+3)!` are alternating series whose terms
// decrease for `|g| ≤ 1`, so truncating after the `g¹⁶` term errs by at
// most the first omitted term: `g¹⁸/19! ≤ 8.3e-18` for `S` (relative to
// `S ≥ sin 1 = 0.84`: `< 1e-17`) and `20 g¹⁸/21! ≤ 4e-19` for `C`
// (relative to `C ≥ C(1) = sin 1 − cos 1 = 0.30`: `< 1.3e-18`), both far
// below the rounding unit `1.1e-16`. Horner evaluation adds a few
// rounding errors of the partial sums, which stay below `1.2·S` and
// `1.1·C` in magnitude: the series are exact to about one unit in the last
// place. Above the threshold the direct quotients are used; the
// cancellation in `sin g − g cos g` costs at most `(|sin g| + |g cos g|)/|sin
// g − g cos g| ≤ 4.6` rounding units there (largest at `|g| = 1`), and it
// shrinks as `|g|` grows. A smaller threshold would need fewer terms but
// lose more digits in the direct `T` (≈ `3/g²` units), hence `|g| ≤ 1`.

/// Half-turn `|g| = |u1·dt|/2` up to which `S(g) = sin g/g` and
/// `T(g) = (sin g − g cos g)/g²` are evaluated by their Taylor series (the error bound is in the comment above); above, by one `sin_cos`.
pub const SERIES_HALF_TURN: f64 = 1.0;

/// Taylor coefficients of `S(g)` in `g²`: `(−1)ᵏ/(2k+1)!`, `k = 0…8`.
const S_COEF: [f64; 9] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
];

/// Taylor coefficients of `C(g) = T(g)/g` in `g²`: `(−1)ᵏ 2(k+1)/(2k+3)!`, `k = 0…8`.
const C_COEF: [f64; 9] = [
    1.0 / 3.0,
    -1.0 / 30.0,
    1.0 / 840.0,
    -1.0 / 45_360.0,
    1.0 / 3_991_680.0,
    -1.0 / 518_918_400.0,
    1.0 / 93_405_312_000.0,
    -1.0 / 22_230_464_256_000.0,
    1.0 / 6_758_061_133_824_000.0,
];

/// `(S(g), T(g)) = (sin g / g, (sin g − g cos g) / g²)`, both smooth through
/// `g = 0` (`S(0) = 1`, `T(0) = 0`).
#[inline]
fn sinc_pair(g: f64) -> (f64, f64) {
    if g.abs() <= SERIES_HALF_TURN {
        let g2 = g * g;
        let mut s = S_COEF[8];
        let mut c = C_COEF[8];
        for k in (0..8).rev() {
            s = s * g2 + S_COEF[k];
            c = c * g2 + C_COEF[k];
        }
        (s, g * c)
    } else {
        let (sn, cs) = g.sin_cos();
        (sn / g, (sn - g * cs) / (g * g))
    }
}

/// Exact zero-order-hold step of the unicycle `x' = v cos θ`, `y' = v sin θ`,
/// `θ' = u1`, `v' = u2` over `dt` with `u` held:
///
/// ```text
///     Δx = dt·[vm S(g) cos θm − (u2 dt/2) T(g) sin θm],   g = u1 dt/2,  θm = θ0 + g,
///     Δy = dt·[vm S(g) sin θm + (u2 dt/2) T(g) cos θm],   vm = v0 + u2 dt/2,
///     θ1 = θ0 + u1 dt,   v1 = v0 + u2 dt
/// ```
///
/// with `S(g) = sin g/g`, `T(g) = (sin g − g cos g)/g²` (see the comment above [`SERIES_HALF_TURN`]). The
/// same result as the quadrature reference [`unicycle_step_quadrature`] to machine
/// precision (`θ1` and `v1` bitwise), for every `u1` including `0` and
/// either sign of `dt`, with one `sin_cos` when `|u1 dt| ≤ 2` and two above
/// (instead of sixteen in its quadrature branch).
///
/// ```
/// use feasible::systems::unicycle::dynamics::unicycle_step_closed_form;
/// // Straight line at constant acceleration: x = v0 t + u2 t²/2.
/// let s = unicycle_step_closed_form(&[0.0, 0.0, 0.0, 1.0], &[0.0, 0.5], 0.1);
/// assert!((s[0] - (0.1 + 0.5 * 0.01 / 2.0)).abs() < 1e-15);
/// assert_eq!(s[1], 0.0);
/// assert!((s[3] - 1.05).abs() < 1e-15);
/// // A quarter circle of radius 1 at unit speed ends at (1, 1).
/// let h = std::f64::consts::FRAC_PI_2;
/// let s = unicycle_step_closed_form(&[0.0, 0.0, 0.0, 1.0], &[1.0, 0.0], h);
/// assert!((s[0] - 1.0).abs() < 1e-15 && (s[1] - 1.0).abs() < 1e-15);
/// ```
pub fn unicycle_step_closed_form(s: &[f64; 4], u: &[f64; 2], dt: f64) -> [f64; 4] {
    let [x0, y0, th0, v0] = *s;
    let [u1, u2] = *u;
    let g = 0.5 * (u1 * dt);
    let half_dv = 0.5 * (u2 * dt);
    let (sg, tg) = sinc_pair(g);
    let (sm, cm) = (th0 + g).sin_cos();
    let along = (v0 + half_dv) * sg;
    let across = half_dv * tg;
    let dx = dt * (along * cm - across * sm);
    let dy = dt * (along * sm + across * cm);
    [x0 + dx, y0 + dy, th0 + u1 * dt, v0 + u2 * dt]
}

#[cfg(test)]
mod closed_form_tests {
    use super::*;
    use crate::systems::unicycle::dynamics::unicycle_step_quadrature;
    use proptest::prelude::*;

    /// `|a − b| / (|Δ|₁ + |s_i|)` for the position components (`Δ` the
    /// reference displacement), and whether `θ`, `v` agree bitwise.
    fn rel_err(s: &[f64; 4], a: &[f64; 4], b: &[f64; 4]) -> (f64, bool) {
        let step = (b[0] - s[0]).abs() + (b[1] - s[1]).abs();
        let e = (0..2)
            .map(|i| (a[i] - b[i]).abs() / (step + s[i].abs()).max(f64::MIN_POSITIVE))
            .fold(0.0f64, f64::max);
        (
            e,
            a[2].to_bits() == b[2].to_bits() && a[3].to_bits() == b[3].to_bits(),
        )
    }

    /// Rows of `tests/data/robot_step.csv`: state, control, and the exact
    /// state 0.1 s later (to ~1e-15).
    fn csv_rows() -> Vec<([f64; 4], [f64; 2], [f64; 4])> {
        let text = include_str!("../../../tests/data/robot_step.csv");
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
        assert_eq!(
            header,
            [
                "x", "y", "theta", "v", "u1", "u2", "x1", "y1", "theta1", "v1"
            ]
        );
        lines
            .filter(|l| !l.is_empty())
            .map(|l| {
                let v: Vec<f64> = l.split(',').map(|t| t.parse().unwrap()).collect();
                assert_eq!(v.len(), 10, "{l}");
                (
                    [v[0], v[1], v[2], v[3]],
                    [v[4], v[5]],
                    [v[6], v[7], v[8], v[9]],
                )
            })
            .collect()
    }

    #[test]
    fn matches_quadrature_and_exact_data_on_every_csv_row() {
        let rows = csv_rows();
        assert_eq!(rows.len(), 2000);
        let (mut worst_q, mut worst_x) = (0.0f64, 0.0f64);
        for (k, (s, u, exact)) in rows.iter().enumerate() {
            let new = unicycle_step_closed_form(s, u, 0.1);
            let old = unicycle_step_quadrature(s, u, 0.1);
            let (eq, same) = rel_err(s, &new, &old);
            assert!(
                eq <= 1e-13 && same,
                "row {k}: vs quadrature {eq:e}\n{new:?}\n{old:?}"
            );
            let (ex, _) = rel_err(s, &new, exact);
            assert!(ex <= 1e-13, "row {k}: vs exact {ex:e}\n{new:?}\n{exact:?}");
            for i in 2..4 {
                assert!((new[i] - exact[i]).abs() <= 1e-13 * (1.0 + exact[i].abs()));
            }
            worst_q = worst_q.max(eq);
            worst_x = worst_x.max(ex);
        }
        eprintln!("robot_step.csv: max rel. error vs quadrature {worst_q:e}, vs exact {worst_x:e}");
    }

    #[test]
    fn series_and_direct_branches_agree_at_the_threshold() {
        for g0 in [SERIES_HALF_TURN, -SERIES_HALF_TURN] {
            let below = sinc_pair(g0);
            let above = sinc_pair(g0 * (1.0 + f64::EPSILON));
            let (sn, cs) = g0.sin_cos();
            let direct = (sn / g0, (sn - g0 * cs) / (g0 * g0));
            for (a, b) in [
                (below.0, direct.0),
                (below.1, direct.1),
                (above.0, direct.0),
            ] {
                assert!((a - b).abs() <= 4.0 * f64::EPSILON * b.abs(), "{a} vs {b}");
            }
            // Direct T loses ≤ 4.6 units to cancellation at |g| = 1 (the comment above `SERIES_HALF_TURN`).
            assert!((above.1 - below.1).abs() <= 8.0 * f64::EPSILON * below.1.abs());
        }
        assert_eq!(sinc_pair(0.0), (1.0, 0.0));
        assert_eq!(sinc_pair(1e-300), (1.0, 1e-300 / 3.0));
        assert_eq!(sinc_pair(-1e-300).1, -1e-300 / 3.0);
    }

    #[test]
    fn straight_line_and_circle_in_closed_form() {
        // u1 = 0: x = v0 t + u2 t²/2 along θ0, exactly the polynomial.
        let s = [1.0, 2.0, 0.3, 1.5];
        let (sn, cs) = 0.3f64.sin_cos();
        for dt in [0.1, -0.1, 7.0] {
            let r = unicycle_step_closed_form(&s, &[0.0, -0.4], dt);
            let d = 1.5 * dt - 0.2 * dt * dt;
            assert!((r[0] - (1.0 + d * cs)).abs() < 1e-14 * (1.0 + d.abs()));
            assert!((r[1] - (2.0 + d * sn)).abs() < 1e-14 * (1.0 + d.abs()));
        }
        // u2 = 0: a circle of radius v/u1 about the centre (x − R sin θ, y + R cos θ).
        for (u1, dt) in [(0.2, 0.1), (-3.0, 0.7), (50.0, 1.3), (1e-7, 2.0)] {
            let r = unicycle_step_closed_form(&s, &[u1, 0.0], dt);
            let rad = 1.5 / u1;
            let (cx, cy) = (1.0 - rad * sn, 2.0 + rad * cs);
            let (s1, c1) = r[2].sin_cos();
            let scale = 1.5 * dt.abs() + 3.0;
            assert!((r[0] - (cx + rad * s1)).abs() <= 1e-13 * scale.max(rad.abs()));
            assert!((r[1] - (cy - rad * c1)).abs() <= 1e-13 * scale.max(rad.abs()));
        }
    }

    /// `u1` over 0, tiny (1e-300 … 1e-8), and up to 50 in magnitude, both signs.
    fn turn_rate() -> impl Strategy<Value = f64> {
        prop_oneof![
            1 => Just(0.0),
            2 => (-300.0..-8.0f64, any::<bool>()).prop_map(|(e, neg)| {
                let v = 10f64.powf(e);
                if neg { -v } else { v }
            }),
            4 => -50.0..50.0f64,
            2 => -0.5..0.5f64,
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 20_000, ..ProptestConfig::default() })]

        /// Equal to the quadrature/closed-form step of `system` to 1e-13
        /// relative to `|Δ| + |s|`, `θ1`, `v1` bitwise, over wide ranges of
        /// state, control and step length of either sign.
        #[test]
        fn prop_matches_unicycle_exact_step(
            x in -1e3..1e3f64, y in -1e3..1e3f64, th in -50.0..50.0f64, v in -10.0..10.0f64,
            u1 in turn_rate(), u2 in -10.0..10.0f64,
            dt in prop_oneof![-2.0..2.0f64, -0.2..0.2f64, Just(0.0)],
        ) {
            let s = [x, y, th, v];
            let new = unicycle_step_closed_form(&s, &[u1, u2], dt);
            let old = unicycle_step_quadrature(&s, &[u1, u2], dt);
            let (e, same) = rel_err(&s, &new, &old);
            prop_assert!(e <= 1e-13 && same, "{e:e}\n{new:?}\n{old:?}");
        }

        /// Time reversal: stepping back by −dt with the same control returns
        /// to the start (an exact flow has this property; a quadrature need
        /// not be involved).
        #[test]
        fn prop_step_back_returns(
            x in -1e3..1e3f64, y in -1e3..1e3f64, th in -50.0..50.0f64, v in -10.0..10.0f64,
            u1 in turn_rate(), u2 in -10.0..10.0f64, dt in -2.0..2.0f64,
        ) {
            let s = [x, y, th, v];
            let fwd = unicycle_step_closed_form(&s, &[u1, u2], dt);
            let back = unicycle_step_closed_form(&fwd, &[u1, u2], -dt);
            let step = (fwd[0] - x).abs() + (fwd[1] - y).abs();
            for i in 0..2 {
                let tol = 1e-13 * (step + s[i].abs());
                prop_assert!((back[i] - s[i]).abs() <= tol, "{i}: {back:?} vs {s:?}");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::system::rk4_zoh;

    #[test]
    fn exact_step_matches_rk4_on_fine_grid() {
        let s = [1.0, -2.0, 0.7, 1.3];
        for u in [
            [0.2, -0.5],
            [1e-9, 0.3],
            [-3.0, 0.1],
            [0.0, 0.0],
            [5.0, 2.0],
        ] {
            let exact = unicycle_exact_step(&s, &u, 0.1);
            let reference = unicycle_step_quadrature(&s, &u, 0.1);
            for i in 0..4 {
                assert!((exact[i] - reference[i]).abs() < 1e-13 * (1.0 + reference[i].abs()));
            }
            // RK4 on a 1e-4 grid (the generic default step) as an independent oracle.
            let rk4 = rk4_zoh(&Unicycle, &s, &u, 0.0, 0.1, 1000);
            for i in 0..4 {
                assert!((exact[i] - rk4[i]).abs() < 1e-12, "u={u:?} i={i}");
            }
        }
    }

    #[test]
    fn both_branches_agree_at_threshold() {
        let s = [0.0, 0.0, -1.1, 1.7];
        let u1 = QUADRATURE_TURN_THRESHOLD / 0.1;
        // The two inputs differ by 1e-12 relative, so the outputs may by ~1e-12.
        let a = unicycle_step_quadrature(&s, &[u1 * (1.0 + 1e-12), 0.4], 0.1);
        let b = unicycle_step_quadrature(&s, &[u1 * (1.0 - 1e-12), 0.4], 0.1);
        for i in 0..4 {
            assert!((a[i] - b[i]).abs() < 1e-11, "{i}: {} vs {}", a[i], b[i]);
        }
    }
}
