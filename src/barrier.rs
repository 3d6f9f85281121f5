//! Closed-form constraint rows for the robot (SPEC §3–4): the relative-degree-2
//! HOCBF of a disk (paper eq. "robotobs"), first-order CBFs for the speed
//! limits, the relaxed CLFs for heading and speed (paper eq. "robotdst"), and a
//! minimum-braking-distance CBF used as a baseline by `montecarlo` ([`braking_row`]).
//!
//! Every hard row has the form `a1 u1 + a2 u2 + c >= 0` ([`Row`]). The generic
//! automatic version is [`crate::hocbf`]; a test there checks that it equals
//! [`circle_row`] to 1e-12.

use thiserror::Error;

use crate::system::RobotState;

/// A hard constraint `a . u + c >= 0` on the robot control `u = (u1, u2)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Row {
    /// Control coefficients `(a1, a2)`.
    pub a: [f64; 2],
    /// Constant term `c`.
    pub c: f64,
}

impl Row {
    /// `a . u + c`.
    pub fn value(&self, u: &[f64; 2]) -> f64 {
        self.a[0] * u[0] + self.a[1] * u[1] + self.c
    }
}

/// A disk row with the barrier values that decide admissibility (SPEC §8).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CircleRow {
    /// The HOCBF constraint row.
    pub row: Row,
    /// `b = ||p - o|| - r`.
    pub b: f64,
    /// `psi1 = b' + p1 b`.
    pub psi1: f64,
}

/// A row that cannot be evaluated at a state.
#[derive(Debug, Error, Clone, Copy, PartialEq)]
pub enum RowError {
    /// The robot is (numerically) at the disk centre, where `b` is not differentiable.
    #[error("disk row undefined: robot at distance {distance:e} from the centre ({x}, {y})")]
    AtCentre {
        /// Distance to the centre.
        distance: f64,
        /// Centre x.
        x: f64,
        /// Centre y.
        y: f64,
    },
    /// The state contains NaN or an infinity.
    #[error("state is not finite: {0:?}")]
    NonFiniteState([f64; 4]),
}

/// Smallest distance to a disk centre at which its row is evaluated.
pub const MIN_CENTRE_DISTANCE: f64 = 1e-9;

/// The robot's position and heading relative to a disk centre, shared by the disk rows.
struct DiskGeometry {
    dx: f64,
    dy: f64,
    /// `||p - o||`.
    d: f64,
    sin: f64,
    cos: f64,
    /// `dx cos θ + dy sin θ`.
    m: f64,
}

/// Checks the state is finite and away from the centre, then computes [`DiskGeometry`].
fn disk_geometry(s: &RobotState, center: [f64; 2]) -> Result<DiskGeometry, RowError> {
    let [x, y, theta, v] = *s;
    if !(x.is_finite() && y.is_finite() && theta.is_finite() && v.is_finite()) {
        return Err(RowError::NonFiniteState(*s));
    }
    let dx = x - center[0];
    let dy = y - center[1];
    let d = dx.hypot(dy);
    if d < MIN_CENTRE_DISTANCE {
        return Err(RowError::AtCentre {
            distance: d,
            x: center[0],
            y: center[1],
        });
    }
    let (sin, cos) = theta.sin_cos();
    Ok(DiskGeometry {
        dx,
        dy,
        d,
        sin,
        cos,
        m: dx * cos + dy * sin,
    })
}

/// HOCBF row of a disk of safe radius `r` at `o` (SPEC §3), linear class-K gains `p1`, `p2`.
///
/// With `dx = x - ox`, `dy = y - oy`, `d = ||p - o||`, `m = dx cos θ + dy sin θ`:
/// `b = d - r`, `b' = v m / d`, `psi1 = b' + p1 b`, `Lf² b = v²/d - v² m²/d³`,
/// `a1 = v (dy cos θ - dx sin θ)/d`, `a2 = m/d`, `c = Lf² b + p1 b' + p2 psi1`.
///
/// ```
/// use feasible::barrier::circle_row;
/// // Robot 10 m east of the centre, heading away at 1 m/s: b = 3, b' = 1.
/// let r = circle_row(&[10.0, 0.0, 0.0, 1.0], [0.0, 0.0], 7.0, 2.0, 0.5).unwrap();
/// assert_eq!(r.b, 3.0);
/// assert_eq!(r.psi1, 1.0 + 2.0 * 3.0);
/// assert_eq!(r.row.a, [0.0, 1.0]);
/// assert_eq!(r.row.c, 0.0 + 2.0 * 1.0 + 0.5 * 7.0);
/// ```
pub fn circle_row(
    s: &RobotState,
    center: [f64; 2],
    r: f64,
    p1: f64,
    p2: f64,
) -> Result<CircleRow, RowError> {
    let DiskGeometry {
        dx,
        dy,
        d,
        sin,
        cos,
        m,
    } = disk_geometry(s, center)?;
    let v = s[3];
    let inv_d = 1.0 / d;
    let b = d - r;
    let b_dot = v * m * inv_d;
    let psi1 = b_dot + p1 * b;
    let lf2 = v * v * inv_d - v * v * m * m * inv_d * inv_d * inv_d;
    let row = Row {
        a: [v * (dy * cos - dx * sin) * inv_d, m * inv_d],
        c: lf2 + p1 * b_dot + p2 * psi1,
    };
    Ok(CircleRow { row, b, psi1 })
}

/// First-order CBF rows for `v_min <= v <= v_max` with gain `pv` (SPEC §3):
/// `u2 + pv (v - v_min) >= 0` and `-u2 + pv (v_max - v) >= 0`.
pub fn speed_rows(v: f64, v_min: f64, v_max: f64, pv: f64) -> [Row; 2] {
    [
        Row {
            a: [0.0, 1.0],
            c: pv * (v - v_min),
        },
        Row {
            a: [0.0, -1.0],
            c: pv * (v_max - v),
        },
    ]
}

/// Wraps an angle into `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut w = a.rem_euclid(two_pi);
    if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

/// The relaxed CLF rows of SPEC §4 as `(coefficient, constant)` pairs:
/// heading `2 e u1 + eps e² <= delta1`, speed `2 ev u2 + eps ev² <= delta2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClfRows {
    /// Heading error `e = wrap(θ - θ_d)`.
    pub heading_error: f64,
    /// Speed error `ev = v - vd`.
    pub speed_error: f64,
    /// Exponential rate `eps` (`c3` of eq. "clf").
    pub eps: f64,
}

impl ClfRows {
    /// CLF errors toward `dest`: `θ_d = atan2(yd - y, xd - x)` (constant over the
    /// step, `LfV = 0`), `vd = min(v_max, v_max ||p - dest|| / slow_radius)`.
    pub fn toward(s: &RobotState, dest: [f64; 2], v_max: f64, slow_radius: f64, eps: f64) -> Self {
        let [x, y, theta, v] = *s;
        let theta_d = (dest[1] - y).atan2(dest[0] - x);
        let dist = (dest[0] - x).hypot(dest[1] - y);
        let vd = v_max.min(v_max * dist / slow_radius);
        Self {
            heading_error: wrap_angle(theta - theta_d),
            speed_error: v - vd,
            eps,
        }
    }
}

/// Minimum-braking-distance CBF of a disk (in the spirit of Ames et al., "Control
/// barrier function based quadratic programs for safety critical systems", IEEE TAC
/// 2017, and its adaptive-cruise-control example, ACC 2014): the robot must be able to
/// stop before the safe circle by full braking,
/// `b_brake = ||p - o|| - r - v² / (2 u2_max)`, relative degree 1 in `u2`:
/// `b_brake' = v m / d - (v / u2_max) u2`, so the row is
/// `-(v / u2_max) u2 + v m / d + k b_brake >= 0` (same `m`, `d` as [`circle_row`]).
///
/// ```
/// use feasible::barrier::braking_row;
/// // 10 m east of the centre, heading at it at 1 m/s: b_brake = 3 - 1 = 2, m/d = -1.
/// let r = braking_row(&[10.0, 0.0, std::f64::consts::PI, 1.0], [0.0, 0.0], 7.0, 0.5, 1.0).unwrap();
/// assert_eq!(r.a, [0.0, -2.0]);
/// assert!((r.c - (-1.0 + 2.0)).abs() < 1e-12);
/// ```
pub fn braking_row(
    s: &RobotState,
    center: [f64; 2],
    r: f64,
    u2_max: f64,
    k: f64,
) -> Result<Row, RowError> {
    let DiskGeometry { d, m, .. } = disk_geometry(s, center)?;
    let v = s[3];
    let b = d - r - v * v / (2.0 * u2_max);
    Ok(Row {
        a: [0.0, -v / u2_max],
        c: v * m / d + k * b,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_is_half_open() {
        use std::f64::consts::PI;
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-15);
        assert_eq!(wrap_angle(0.3), 0.3);
    }

    #[test]
    fn centre_is_reported() {
        assert!(matches!(
            circle_row(&[1.0, 1.0, 0.0, 1.0], [1.0, 1.0], 7.0, 2.0, 0.5),
            Err(RowError::AtCentre { .. })
        ));
        assert!(matches!(
            circle_row(&[f64::NAN, 1.0, 0.0, 1.0], [1.0, 1.0], 7.0, 2.0, 0.5),
            Err(RowError::NonFiniteState(_))
        ));
    }
}
