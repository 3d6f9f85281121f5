//! The features of the car's moving unsafe-set type (paper §V-B) and their
//! learned rows: the other car as a [`MovingDisk`], the feature maps
//! [`CarFeatures`] (the paper's relative state, and the polar and closing
//! variants), and the row `dH/dz · z' + pH H >= 0` whose `z'` includes the
//! other car's motion ([`learned_row`], closed form; the generic automatic
//! row agrees, see the plant's tests).

use crate::core::barrier::{Row, wrap_angle};
use crate::core::controller::RowError;
use crate::core::learned::{FeatureMap, Hypersurface, lift_to_quartic, static_quartic_names};
use crate::core::system::Scalar;
use crate::systems::car::rows::{ConstantVelocity, ObstacleState};
use crate::systems::unicycle::RobotState;

/// Number of learned features `z = (x - xo, y - yo, vx - vxo, vy - vyo, θ)`.
pub const FEATURES: usize = 5;

/// The other car: a disk of safe distance `r` moving at constant velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingDisk {
    /// Its motion.
    pub motion: ConstantVelocity,
    /// Safe distance `r` of the HOCBF.
    pub safe_distance: f64,
}

impl MovingDisk {
    /// Its kinematic state at `t`.
    pub fn at(&self, t: f64) -> ObstacleState {
        ObstacleState::of(&self.motion, t)
    }
}

/// The features of the moving type.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CarFeatures {
    /// `z = (x - xo, y - yo, v cos θ - vxo, v sin θ - vyo, wrap(θ))`: the ego
    /// state relative to the other car (the paper's relative position and velocity).
    #[serde(alias = "paper")]
    Relative,
    /// `z = (k/d, cos ψ, sin ψ, (vx - vxo)/10, (vy - vyo)/10, y/4, wrap(θ))`:
    /// the inverse distance `k/d` (`k` = 10 m) to the other car and the
    /// direction `ψ` to it in place of the raw relative position (so `H` stays
    /// bounded far behind), the relative velocity, the ego's lateral position
    /// (the road edges) and its heading. The default: it measured best
    /// (`docs/method.md`, section 8.1).
    #[default]
    Polar,
    /// `z = (k/d, w/d, cos ψ, sin ψ, (vx - vxo)/10, (vy - vyo)/10, y/4, wrap(θ))`:
    /// the polar features plus the inverse time to contact `w/d` (1/s),
    /// `w = -(p - po)·(v - vo)/d` the closing speed, so that "the gap closes
    /// within the horizon" is one half-space of `z` at every distance, and a
    /// state far behind at a given closing rate looks like a near one.
    Closing,
    /// The [`Self::Polar`] features and their 28 pairwise products
    /// ([`crate::core::learned::lift_to_quartic`]), so that `H` is a quartic in
    /// the polar features. An option (`features = "polar-quartic"`): with a
    /// single surface refitted each iteration against the states outside the
    /// current set, training seeds 1–8 covered 0.74–0.90 of the feasible
    /// states (the default 0.69–0.75) and the run spent 26–33 steps outside
    /// `H >= 0` (51–54), at 3–8 times the training time (`docs/method.md`,
    /// section 9.1).
    #[serde(rename = "polar-quartic")]
    PolarQuartic,
}

/// The names of [`CarFeatures::PolarQuartic`], built once.
static CAR_POLAR_QUARTIC_NAMES: std::sync::LazyLock<Vec<&'static str>> =
    std::sync::LazyLock::new(|| static_quartic_names(&CAR_POLAR_NAMES));

/// The feature names of [`CarFeatures::Relative`] (the model file's `features`).
pub const CAR_FEATURE_NAMES: [&str; FEATURES] =
    ["x - xo", "y - yo", "vx - vxo", "vy - vyo", "theta"];

/// The feature names of [`CarFeatures::Closing`].
pub const CAR_CLOSING_NAMES: [&str; 8] = [
    "k_over_d",
    "closing_over_d",
    "cos_psi",
    "sin_psi",
    "vx_rel_over_10",
    "vy_rel_over_10",
    "y_over_4",
    "theta",
];

/// The feature names of [`CarFeatures::Polar`].
pub const CAR_POLAR_NAMES: [&str; 7] = [
    "k_over_d",
    "cos_psi",
    "sin_psi",
    "vx_rel_over_10",
    "vy_rel_over_10",
    "y_over_4",
    "theta",
];

impl CarFeatures {
    /// Every map.
    pub const ALL: [CarFeatures; 4] = [
        Self::Relative,
        Self::Polar,
        Self::Closing,
        Self::PolarQuartic,
    ];

    /// Feature names, in order.
    pub fn names(&self) -> &'static [&'static str] {
        match self {
            Self::Relative => &CAR_FEATURE_NAMES,
            Self::Polar => &CAR_POLAR_NAMES,
            Self::Closing => &CAR_CLOSING_NAMES,
            Self::PolarQuartic => &CAR_POLAR_QUARTIC_NAMES,
        }
    }

    /// The name used on the command line and in scenario files.
    pub fn key(&self) -> &'static str {
        match self {
            Self::Relative => "relative",
            Self::Polar => "polar",
            Self::Closing => "closing",
            Self::PolarQuartic => "polar-quartic",
        }
    }

    /// The map called `key` (`relative`, or its alias `paper`; `polar`, `closing`).
    pub fn from_key(key: &str) -> Option<Self> {
        if key == "paper" {
            return Some(Self::Relative);
        }
        Self::ALL.into_iter().find(|m| m.key() == key)
    }

    /// The map with these names.
    pub fn from_names(names: &[String]) -> Option<Self> {
        Self::ALL.into_iter().find(|m| {
            m.names().len() == names.len() && m.names().iter().zip(names).all(|(a, b)| a == b)
        })
    }
}

/// `z` at the obstacle state `o` (closed form, as used by the learned row).
pub fn features(s: &RobotState, o: &ObstacleState) -> [f64; FEATURES] {
    let (sin, cos) = s[2].sin_cos();
    [
        s[0] - o.p[0],
        s[1] - o.p[1],
        s[3] * cos - o.v[0],
        s[3] * sin - o.v[1],
        wrap_angle(s[2]),
    ]
}

impl FeatureMap<4, MovingDisk> for CarFeatures {
    fn dim(&self) -> usize {
        CarFeatures::names(self).len()
    }
    fn names(&self) -> Vec<String> {
        CarFeatures::names(self)
            .iter()
            .map(|s| (*s).to_owned())
            .collect()
    }
    fn eval<S: Scalar>(&self, x: &[S; 4], t: S, o: &MovingDisk, z: &mut [S]) {
        let m = &o.motion;
        let dx = x[0] - (t * m.velocity[0] + m.start[0]);
        let dy = x[1] - (t * m.velocity[1] + m.start[1]);
        let wx = x[3] * x[2].cos() - m.velocity[0];
        let wy = x[3] * x[2].sin() - m.velocity[1];
        let re = x[2].re();
        let theta = x[2] - (re - wrap_angle(re));
        match self {
            Self::Relative => {
                z[0] = dx;
                z[1] = dy;
                z[2] = wx;
                z[3] = wy;
                z[4] = theta;
            }
            Self::Polar | Self::PolarQuartic => {
                let d = (dx * dx + dy * dy).sqrt();
                // ψ: the direction from the ego to the other car.
                z[0] = d.recip() * 10.0;
                z[1] = -dx / d;
                z[2] = -dy / d;
                z[3] = wx * 0.1;
                z[4] = wy * 0.1;
                z[5] = x[1] * 0.25;
                z[6] = theta;
                if *self == Self::PolarQuartic {
                    lift_to_quartic(z, CAR_POLAR_NAMES.len());
                }
            }
            Self::Closing => {
                let d = (dx * dx + dy * dy).sqrt();
                let closing = -(dx * wx + dy * wy) / d;
                z[0] = d.recip() * 10.0;
                z[1] = closing / d;
                z[2] = -dx / d;
                z[3] = -dy / d;
                z[4] = wx * 0.1;
                z[5] = wy * 0.1;
                z[6] = x[1] * 0.25;
                z[7] = theta;
            }
        }
    }
    fn features(&self, x: &[f64; 4], t: f64, o: &MovingDisk, z: &mut [f64]) {
        match self {
            Self::Relative => z[..FEATURES].copy_from_slice(&features(x, &o.at(t))),
            Self::Polar | Self::Closing | Self::PolarQuartic => self.eval(x, t, o, z),
        }
    }
}

/// The learned row `dH/dz · z' + pH H >= 0` and `H(z)` (one surface of [`learned_rows`]).
pub fn learned_row(h: &Hypersurface, s: &RobotState, o: &ObstacleState, p_h: f64) -> (Row<2>, f64) {
    let mut out = (Row::default(), f64::NAN);
    let _ = learned_rows(std::slice::from_ref(h), s, o, p_h, &mut |row, value| {
        out = (row, value);
        Ok(())
    });
    out
}

/// The learned rows of `surfaces`, each handed to `emit` with its `H(z)`.
///
/// `z' = (wx, wy, u2 cos θ - v sin θ u1 - aox, u2 sin θ + v cos θ u1 - aoy, u1)`
/// with `w` the relative velocity: the other car's motion enters through `w`
/// and its acceleration. The features are computed once for all surfaces.
pub fn learned_rows(
    surfaces: &[Hypersurface],
    s: &RobotState,
    o: &ObstacleState,
    p_h: f64,
    emit: &mut dyn FnMut(Row<2>, f64) -> Result<(), RowError>,
) -> Result<(), RowError> {
    let z = features(s, o);
    let (sin, cos) = s[2].sin_cos();
    let v = s[3];
    for h in surfaces {
        let mut g = [0.0; FEATURES];
        let value = h.value_gradient(&z, &mut g);
        let row = Row {
            a: [
                -g[2] * v * sin + g[3] * v * cos + g[4],
                g[2] * cos + g[3] * sin,
            ],
            c: g[0] * z[2] + g[1] * z[3] - g[2] * o.a[0] - g[3] * o.a[1] + p_h * value,
        };
        emit(row, value)?;
    }
    Ok(())
}
