//! Features of the robot's learned constraints (`docs/method.md`, section 8):
//! functions of the state relative to an obstacle's reference point.
//!
//! Each map has a closed-form Jacobian (the hot path,
//! [`RobotFeatures::features_jacobian`]) and a generic form for automatic
//! differentiation ([`FeatureMap::eval`]); a test checks the two agree, and
//! [`learned_row`] is the closed-form feasibility row `dH/dz · z' + pH H >= 0`
//! with `z' = (dz/ds)(f(s) + g(s) u)`.

use crate::core::barrier::{Row, wrap_angle};
use crate::core::controller::RowError;
use crate::core::learned::{
    FeatureMap, Hypersurface, MAX_FEATURES, lift_to_quartic, lift_to_quartic_jacobian,
    static_quartic_names,
};
use crate::core::system::Scalar;
use crate::systems::unicycle::dynamics::RobotState;
use crate::systems::unicycle::obstacle::RobotObstacle;

/// Length scale `k` of the inverse-distance features `k / d` (m).
pub const POLAR_LENGTH_SCALE: f64 = 10.0;

/// The features `z` a learned hypersurface of the robot is a function of.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RobotFeatures {
    /// The paper's `z = (x - xo, y - yo, wrap(θ), v)`.
    #[default]
    #[serde(alias = "paper")]
    Relative,
    /// `z = (k/d, cos φ, sin φ, v)` with `k` = [`POLAR_LENGTH_SCALE`]: inverse
    /// distance to the reference point and the heading `φ = θ - β` relative to
    /// the bearing `β` of the reference point. Invariant under rotation about
    /// the reference, so only for types that are (a single disk centred
    /// there). The inverse distance keeps `H` from bending negative far away:
    /// with `d` itself, `H >= 0` held on 0.988 of the generalization band, with
    /// `k/d` on 1.000 (robot-regular, training seeds 1–4).
    Polar,
    /// `z = (x - xo, y - yo, wrap(φ), v)`: the paper's position features with the
    /// heading `φ = θ - β` relative to the bearing `β` of the reference point in
    /// place of the raw `θ`, so that "heading at the obstacle" is one region of
    /// `z` whatever the side (a quadratic in raw `θ` cannot express it), while
    /// `dx, dy` keep the orientation a non-circular type needs.
    Bearing,
    /// `z = (k/d, cos φ, sin φ, v, cos nψ, sin nψ)`: the polar features about
    /// the reference point, plus where the robot is around the type, `ψ` = the
    /// bearing of the robot from the reference measured from the type's axis
    /// (the direction from the reference to its first off-centre disk), times
    /// the order `n` of the type's rotational symmetry (2 for the irregular
    /// pair, whose two sides then share one region of `z`). Every feature is
    /// bounded, so `H` cannot bend negative far away as a quadratic in
    /// `dx, dy` does, and the type's orientation is kept, which polar loses.
    Oriented,
    /// `z = (k/d, cos φ, sin φ, v, cos nψ, sin nψ, σ)` about the type's nearest
    /// point rather than its reference: with the clearances `c_i = ‖p - o_i‖ - r_i`
    /// of its safe disks and soft-min weights `w_i ∝ exp(-c_i / τ)`
    /// (`τ` = [`SOFTMIN_LENGTH`]), `d = Σ w_i ‖p - o_i‖` (the distance to the
    /// nearest disk's centre), `φ = θ - β` the heading relative to the bearing
    /// `β` of the nearest point (the direction of `-Σ w_i n_i`, `n_i` the
    /// outward unit normals), `ψ` the direction of that normal from the type's
    /// axis (where the nearest point lies along the set) times the symmetry
    /// order `n`, and `σ = Σ w_i² / (Σ w_i)²`, 1 where one disk is nearest and
    /// `1/m` where `m` disks are equally near (a concave junction). Every
    /// feature is bounded and smooth; for one disk it is the polar map
    /// (plus two features constant along the disk).
    Nearest,
    /// The [`Self::Oriented`] features and their 21 pairwise products
    /// ([`crate::core::learned::lift_to_quartic`]), so that `H` is a quartic in
    /// the oriented features. An option (`--features oriented-quartic`): on
    /// the irregular pair, with a single surface refitted each iteration
    /// against the states outside the current set, it covers 0.96 of the
    /// plain-feasible states where the oriented default covers 0.90, at
    /// 1.1–1.7 times the training time (`docs/method.md`, section 9.1).
    #[serde(rename = "oriented-quartic")]
    OrientedQuartic,
}

/// The base features of [`RobotFeatures::Oriented`].
const ORIENTED_NAMES: [&str; 6] = ["k_over_d", "cos_phi", "sin_phi", "v", "cos_psi", "sin_psi"];

/// The names of [`RobotFeatures::OrientedQuartic`], built once.
static ORIENTED_QUARTIC_NAMES: std::sync::LazyLock<Vec<&'static str>> =
    std::sync::LazyLock::new(|| static_quartic_names(&ORIENTED_NAMES));

/// Length `τ` (m) of the soft minimum over a type's disks in
/// [`RobotFeatures::Nearest`]: the width of the band about a junction in which
/// two disks share the nearest point.
pub const SOFTMIN_LENGTH: f64 = 1.0;

impl RobotFeatures {
    /// Every map.
    pub const ALL: [RobotFeatures; 6] = [
        Self::Relative,
        Self::Polar,
        Self::Bearing,
        Self::Oriented,
        Self::Nearest,
        Self::OrientedQuartic,
    ];

    /// Feature names, in order.
    pub fn names(&self) -> &'static [&'static str] {
        match self {
            Self::Relative => &["dx", "dy", "theta", "v"],
            Self::Polar => &["k_over_d", "cos_phi", "sin_phi", "v"],
            Self::Bearing => &["dx", "dy", "phi", "v"],
            Self::Oriented => &ORIENTED_NAMES,
            Self::OrientedQuartic => &ORIENTED_QUARTIC_NAMES,
            Self::Nearest => &[
                "k_over_d_nearest",
                "cos_phi_nearest",
                "sin_phi_nearest",
                "v",
                "cos_psi_nearest",
                "sin_psi_nearest",
                "junction",
            ],
        }
    }

    /// Number of features `D`.
    pub fn dim(&self) -> usize {
        self.names().len()
    }

    /// The name used on the command line and in scenario files.
    pub fn key(&self) -> &'static str {
        match self {
            Self::Relative => "relative",
            Self::Polar => "polar",
            Self::Bearing => "bearing",
            Self::Oriented => "oriented",
            Self::OrientedQuartic => "oriented-quartic",
            Self::Nearest => "nearest",
        }
    }

    /// `z(s)` and the Jacobian `dz/ds` (rows: features; columns: `x, y, θ, v`)
    /// for obstacle `o`, into `z[..D]` and `jac[..D]`.
    pub fn features_jacobian(
        &self,
        s: &RobotState,
        o: &RobotObstacle,
        z: &mut [f64],
        jac: &mut [[f64; 4]],
    ) {
        let dx = s[0] - o.reference[0];
        let dy = s[1] - o.reference[1];
        match self {
            Self::Relative => {
                z[..4].copy_from_slice(&[dx, dy, wrap_angle(s[2]), s[3]]);
                jac[..4].copy_from_slice(&IDENTITY);
            }
            Self::Polar | Self::Oriented | Self::OrientedQuartic => {
                let d2 = dx * dx + dy * dy;
                let d = d2.sqrt();
                // φ = θ - β, β = atan2(-dy, -dx) pointing at the reference (dβ/dx = -dy/d²,
                // dβ/dy = dx/d²); cos φ and sin φ come from the unit vector (dx, dy)/d with
                // no atan2, which cut robot-irregular training by 12 % (docs/method.md 9.1).
                let (st, ct) = s[2].sin_cos();
                let (ux, uy) = (dx / d, dy / d);
                let cp = -(ux * ct + uy * st);
                let sp = uy * ct - ux * st;
                let dphi = [dy / d2, -dx / d2, 1.0, 0.0];
                let k = POLAR_LENGTH_SCALE;
                z[..4].copy_from_slice(&[k / d, cp, sp, s[3]]);
                jac[..4].copy_from_slice(&[
                    [-k * dx / (d * d2), -k * dy / (d * d2), 0.0, 0.0],
                    [-sp * dphi[0], -sp * dphi[1], -sp, 0.0],
                    [cp * dphi[0], cp * dphi[1], cp, 0.0],
                    [0.0, 0.0, 0.0, 1.0],
                ]);
                if *self != Self::Polar {
                    // nψ = n (atan2(dy, dx) - axis): d(nψ)/dx = -n dy/d², d(nψ)/dy = n dx/d²;
                    // (cos nψ, sin nψ) is the n-th power of (cos ψ, sin ψ) as a complex number.
                    let n = f64::from(o.symmetry);
                    let (sa, ca) = o.axis.sin_cos();
                    let (c1, s1) = (ux * ca + uy * sa, uy * ca - ux * sa);
                    let (mut cpsi, mut spsi) = (1.0, 0.0);
                    for _ in 0..o.symmetry {
                        (cpsi, spsi) = (cpsi * c1 - spsi * s1, spsi * c1 + cpsi * s1);
                    }
                    let dpsi = [-n * dy / d2, n * dx / d2];
                    z[4] = cpsi;
                    z[5] = spsi;
                    jac[4] = [-spsi * dpsi[0], -spsi * dpsi[1], 0.0, 0.0];
                    jac[5] = [cpsi * dpsi[0], cpsi * dpsi[1], 0.0, 0.0];
                }
                if *self == Self::OrientedQuartic {
                    lift_to_quartic_jacobian(z, jac, ORIENTED_NAMES.len());
                }
            }
            Self::Nearest => {
                let mut jt = [0.0; MAX_FEATURES];
                crate::core::learned::forward_jacobian(self, s, 0.0, o, z, jac, &mut jt);
            }
            Self::Bearing => {
                let d2 = dx * dx + dy * dy;
                let phi = wrap_angle(s[2] - (-dy).atan2(-dx));
                z[..4].copy_from_slice(&[dx, dy, phi, s[3]]);
                jac[..4].copy_from_slice(&[
                    [1.0, 0.0, 0.0, 0.0],
                    [0.0, 1.0, 0.0, 0.0],
                    [dy / d2, -dx / d2, 1.0, 0.0],
                    [0.0, 0.0, 0.0, 1.0],
                ]);
            }
        }
    }

    /// The map whose [`Self::names`] are `names`.
    pub fn from_names(names: &[String]) -> Option<Self> {
        Self::ALL.into_iter().find(|m| {
            m.names().len() == names.len() && m.names().iter().zip(names).all(|(a, b)| a == b)
        })
    }

    /// The map called `key` (`relative`, or its alias `paper`; `polar`, `bearing`, `oriented`).
    pub fn from_key(key: &str) -> Option<Self> {
        if key == "paper" {
            return Some(Self::Relative);
        }
        Self::ALL.into_iter().find(|m| m.key() == key)
    }

    /// The map that measured best for a type of `disks` disks, the default of
    /// `train` (`docs/method.md`, section 8): polar for a single disk (on 1,000
    /// random maps: 0 infeasible, 0 collisions, 99.7 % arrived, against 71,
    /// 15 and 53 % with the paper's features); oriented for several (the
    /// irregular pair on 300 random maps of 1–3 pairs: 0 infeasible QPs and
    /// 95.3 % arrived, against 37 and 80.7 % with bearing features, whose
    /// quadratic in `dx, dy` bends `H` to 0 beyond the training band).
    pub fn default_for(disks: usize) -> Self {
        if disks == 1 {
            Self::Polar
        } else {
            Self::Oriented
        }
    }

    /// `z(s)` for obstacle `o`, into `z[..D]`.
    pub fn features(&self, s: &RobotState, o: &RobotObstacle, z: &mut [f64]) {
        let mut jac = [[0.0; 4]; MAX_FEATURES];
        self.features_jacobian(s, o, z, &mut jac);
    }
}

const IDENTITY: [[f64; 4]; 4] = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// `wrap(a)` for any scalar: the same shift as [`wrap_angle`] on the real part,
/// derivative 1.
fn wrap_scalar<S: Scalar>(a: S) -> S {
    let re = a.re();
    a - (re - wrap_angle(re))
}

impl FeatureMap<4, RobotObstacle> for RobotFeatures {
    fn dim(&self) -> usize {
        RobotFeatures::dim(self)
    }
    fn names(&self) -> Vec<String> {
        RobotFeatures::names(self)
            .iter()
            .map(|s| (*s).to_owned())
            .collect()
    }
    fn eval<S: Scalar>(&self, x: &[S; 4], _t: S, o: &RobotObstacle, z: &mut [S]) {
        let dx = x[0] - o.reference[0];
        let dy = x[1] - o.reference[1];
        match self {
            Self::Relative => {
                z[0] = dx;
                z[1] = dy;
                z[2] = wrap_scalar(x[2]);
                z[3] = x[3];
            }
            Self::Polar | Self::Oriented | Self::OrientedQuartic => {
                let d = (dx * dx + dy * dy).sqrt();
                let phi = x[2] - (-dy).atan2(-dx);
                z[0] = d.recip() * POLAR_LENGTH_SCALE;
                z[1] = phi.cos();
                z[2] = phi.sin();
                z[3] = x[3];
                if *self != Self::Polar {
                    let psi = (dy.atan2(dx) - o.axis) * f64::from(o.symmetry);
                    z[4] = psi.cos();
                    z[5] = psi.sin();
                }
                if *self == Self::OrientedQuartic {
                    lift_to_quartic(z, ORIENTED_NAMES.len());
                }
            }
            Self::Bearing => {
                z[0] = dx;
                z[1] = dy;
                z[2] = wrap_scalar(x[2] - (-dy).atan2(-dx));
                z[3] = x[3];
            }
            Self::Nearest => nearest_features(x, o, z),
        }
    }
    fn jacobian(
        &self,
        x: &[f64; 4],
        _t: f64,
        o: &RobotObstacle,
        z: &mut [f64],
        jx: &mut [[f64; 4]],
        jt: &mut [f64],
    ) {
        self.features_jacobian(x, o, z, jx);
        jt[..RobotFeatures::dim(self)].fill(0.0);
    }
    fn features(&self, x: &[f64; 4], _t: f64, o: &RobotObstacle, z: &mut [f64]) {
        RobotFeatures::features(self, x, o, z);
    }
}

/// [`RobotFeatures::Nearest`] at `x` for `o`, into `z[..7]`.
fn nearest_features<S: Scalar>(x: &[S; 4], o: &RobotObstacle, z: &mut [S]) {
    // Shifting every clearance by the smallest (a constant) leaves the
    // normalised weights, and so the derivatives, unchanged, and keeps exp finite.
    let clearance = |d: &crate::systems::unicycle::rows::ActiveDisk| {
        (x[0].re() - d.center[0]).hypot(x[1].re() - d.center[1]) - d.radius
    };
    let c_min = o.disks.iter().map(clearance).fold(f64::INFINITY, f64::min);
    let zero = S::from(0.0);
    let (mut w_sum, mut w2_sum, mut dist, mut nx, mut ny) = (zero, zero, zero, zero, zero);
    for disk in &o.disks {
        let ex = x[0] - disk.center[0];
        let ey = x[1] - disk.center[1];
        let rho = (ex * ex + ey * ey).sqrt();
        let w = (-(rho - disk.radius - c_min) / SOFTMIN_LENGTH).exp();
        w_sum += w;
        w2_sum += w * w;
        dist += w * rho;
        nx += w * ex / rho;
        ny += w * ey / rho;
    }
    let d = dist / w_sum;
    let phi = x[2] - (-ny).atan2(-nx);
    let psi = (ny.atan2(nx) - o.axis) * f64::from(o.symmetry);
    z[0] = d.recip() * POLAR_LENGTH_SCALE;
    z[1] = phi.cos();
    z[2] = phi.sin();
    z[3] = x[3];
    z[4] = psi.cos();
    z[5] = psi.sin();
    z[6] = w2_sum / (w_sum * w_sum);
}

/// The feasibility row of `h` at `s` for obstacle `o`, and `H(z)`
/// (one surface of [`learned_rows`]).
pub fn learned_row(
    h: &Hypersurface,
    map: RobotFeatures,
    s: &RobotState,
    o: &RobotObstacle,
    p_h: f64,
) -> (Row<2>, f64) {
    let mut out = (Row::default(), f64::NAN);
    let _ = learned_rows(
        std::slice::from_ref(h),
        map,
        s,
        o,
        p_h,
        &mut |row, value| {
            out = (row, value);
            Ok(())
        },
    );
    out
}

/// The feasibility rows of `surfaces` at `s` for obstacle `o`, each handed
/// to `emit` with its `H(z)`; the features and their Jacobian are computed
/// once for all surfaces.
///
/// `dH/dz . z' + pH H >= 0` with `z' = (dz/ds) (f(s) + g(s) u)`, where for the
/// robot `f = (v cos θ, v sin θ, 0, 0)` and `g u = (0, 0, u1, u2)`; for the
/// relative features this is `z' = (v cos θ, v sin θ, u1, u2)`.
pub fn learned_rows(
    surfaces: &[Hypersurface],
    map: RobotFeatures,
    s: &RobotState,
    o: &RobotObstacle,
    p_h: f64,
    emit: &mut dyn FnMut(Row<2>, f64) -> Result<(), RowError>,
) -> Result<(), RowError> {
    let d = map.dim();
    let mut z = [0.0; MAX_FEATURES];
    let mut jac = [[0.0; 4]; MAX_FEATURES];
    map.features_jacobian(s, o, &mut z[..d], &mut jac[..d]);
    let (sin, cos) = s[2].sin_cos();
    for h in surfaces {
        let mut grad = [0.0; MAX_FEATURES];
        let value = h.value_gradient(&z[..d], &mut grad[..d]);
        // dH/ds = grad^T J.
        let mut dh_ds = [0.0; 4];
        for (g, row) in grad[..d].iter().zip(&jac[..d]) {
            for j in 0..4 {
                dh_ds[j] += g * row[j];
            }
        }
        let row = Row {
            a: [dh_ds[2], dh_ds[3]],
            c: dh_ds[0] * s[3] * cos + dh_ds[1] * s[3] * sin + p_h * value,
        };
        emit(row, value)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::learned;
    use crate::systems::unicycle::rows::ActiveDisk;
    use crate::systems::unicycle::{Unicycle, unicycle_exact_step};
    use proptest::prelude::*;

    fn random_surface(seed: &[f64; 8], d: usize) -> Hypersurface {
        let q_mat = (0..d)
            .map(|i| {
                (0..d)
                    .map(|j| 0.1 * (seed[(i + 2 * j) % 8] - 0.5) * (1.0 + (i * j) as f64 * 0.1))
                    .collect()
            })
            .collect();
        let q_vec = (0..d).map(|i| seed[i % 8] - 0.5).collect();
        Hypersurface::new(q_mat, q_vec, seed[4]).unwrap()
    }

    /// The irregular pair about the origin.
    fn obstacle() -> RobotObstacle {
        RobotObstacle::new(
            [0.0, 0.0],
            vec![
                ActiveDisk {
                    center: [-4.5, 4.5],
                    radius: 7.0,
                },
                ActiveDisk {
                    center: [4.5, -4.5],
                    radius: 7.0,
                },
            ],
            0,
        )
    }

    /// For one disk centred on the reference, the nearest-point map is the
    /// polar map, with `σ = 1` and `ψ` the bearing of the robot (axis 0).
    #[test]
    fn nearest_of_one_disk_is_polar() {
        let o = RobotObstacle::new(
            [3.0, -2.0],
            vec![ActiveDisk {
                center: [3.0, -2.0],
                radius: 7.0,
            }],
            0,
        );
        for s in [[12.0, 4.0, 0.3, 1.5], [-9.0, -11.0, 2.9, 0.2]] {
            let (mut zn, mut zp) = ([0.0; 7], [0.0; 4]);
            RobotFeatures::Nearest.features(&s, &o, &mut zn);
            RobotFeatures::Polar.features(&s, &o, &mut zp);
            for i in 0..4 {
                assert!((zn[i] - zp[i]).abs() < 1e-14, "{i}: {zn:?} vs {zp:?}");
            }
            let psi = f64::from(o.symmetry) * (s[1] + 2.0).atan2(s[0] - 3.0);
            assert!((zn[4] - psi.cos()).abs() < 1e-12 && (zn[5] - psi.sin()).abs() < 1e-12);
            assert!((zn[6] - 1.0).abs() < 1e-15);
        }
        // At the pair's junction both disks are equally near: σ = 1/2.
        let mut z = [0.0; 7];
        RobotFeatures::Nearest.features(&[-9.0, -9.0, 0.0, 1.0], &obstacle(), &mut z);
        assert!((z[6] - 0.5).abs() < 1e-12, "{z:?}");
    }

    /// The same features with the generic Jacobian (AD).
    struct Ad(RobotFeatures);
    impl FeatureMap<4, RobotObstacle> for Ad {
        fn dim(&self) -> usize {
            RobotFeatures::dim(&self.0)
        }
        fn names(&self) -> Vec<String> {
            FeatureMap::names(&self.0)
        }
        fn eval<S: Scalar>(&self, x: &[S; 4], t: S, o: &RobotObstacle, z: &mut [S]) {
            self.0.eval(x, t, o, z)
        }
    }

    proptest! {
        /// The learned row is `dH/dt + pH H` along the flow: compare with a
        /// central difference of `H` along the exact step, for every feature
        /// map; and the closed form equals the generic row by AD.
        #[test]
        fn learned_row_is_the_time_derivative(
            x in -20.0..20.0f64, y in -20.0..20.0f64, th in -3.0..3.0f64, v in 0.0..2.0f64,
            u1 in -0.2..0.2f64, u2 in -0.5..0.5f64,
            seed in proptest::array::uniform8(0.0..1.0f64),
        ) {
            prop_assume!(x.hypot(y) > 1.0);
            let o = obstacle();
            for map in RobotFeatures::ALL {
                let h = random_surface(&seed, map.dim());
                let s = [x, y, th, v];
                let (row, value) = learned_row(&h, map, &s, &o, 1.0);
                let eps = 1e-5;
                let at = |s: &RobotState| {
                    let mut z = [0.0; MAX_FEATURES];
                    map.features(s, &o, &mut z[..map.dim()]);
                    h.value(&z[..map.dim()])
                };
                let numeric = (at(&unicycle_exact_step(&s, &[u1, u2], eps))
                    - at(&unicycle_exact_step(&s, &[u1, u2], -eps)))
                    / (2.0 * eps)
                    + value;
                let analytic = row.value(&[u1, u2]);
                prop_assert!((numeric - analytic).abs() < 1e-5 * (1.0 + analytic.abs()), "{map:?}: {numeric} vs {analytic}");
                let (ad, ad_value) = learned::learned_row(&Unicycle, &Ad(map), &h, &s, 0.0, &o, 1.0).unwrap();
                let tol = 1e-10 * (1.0 + row.c.abs() + row.a[0].abs() + row.a[1].abs());
                prop_assert!((ad.c - row.c).abs() < tol && (ad.a[0] - row.a[0]).abs() < tol && (ad.a[1] - row.a[1]).abs() < tol, "{map:?}: AD {ad:?} vs closed {row:?}");
                prop_assert!((ad_value - value).abs() < 1e-12 * (1.0 + value.abs()));
            }
        }
    }

    #[test]
    fn polar_features_are_rotation_invariant() {
        let disk = RobotObstacle::new(
            [0.0, 0.0],
            vec![ActiveDisk {
                center: [0.0, 0.0],
                radius: 7.0,
            }],
            0,
        );
        let f = |s: &RobotState| {
            let mut z = [0.0; 4];
            RobotFeatures::Polar.features(s, &disk, &mut z);
            z
        };
        let z = f(&[3.0, 4.0, 0.3, 1.5]);
        let a: f64 = 1.1;
        let (sa, ca) = a.sin_cos();
        let zr = f(&[ca * 3.0 - sa * 4.0, sa * 3.0 + ca * 4.0, 0.3 + a, 1.5]);
        for i in 0..4 {
            assert!((z[i] - zr[i]).abs() < 1e-12);
        }
        // Heading straight at the centre: phi = 0.
        let toward = f(&[-5.0, 0.0, 0.0, 1.0]);
        assert!((toward[1] - 1.0).abs() < 1e-15 && toward[2].abs() < 1e-15);
        assert_eq!(toward[0], POLAR_LENGTH_SCALE / 5.0);
    }

    /// The oriented features respect the pair's symmetry: rotating the robot
    /// by 180° about the midpoint (which maps the pair onto itself) leaves
    /// them unchanged.
    #[test]
    fn oriented_features_respect_the_pair_symmetry() {
        let o = obstacle();
        let f = |s: &RobotState| {
            let mut z = [0.0; 6];
            RobotFeatures::Oriented.features(s, &o, &mut z);
            z
        };
        let z = f(&[10.0, 3.0, 0.4, 1.0]);
        let zr = f(&[-10.0, -3.0, 0.4 + std::f64::consts::PI, 1.0]);
        for i in 0..6 {
            assert!((z[i] - zr[i]).abs() < 1e-12, "{i}: {z:?} vs {zr:?}");
        }
        assert_eq!(o.symmetry, 2);
        // On the axis toward disk 1: psi = 0.
        let on_axis = f(&[-20.0, 20.0, 0.0, 1.0]);
        assert!((on_axis[4] - 1.0).abs() < 1e-12 && on_axis[5].abs() < 1e-12);
    }

    #[test]
    fn names_round_trip() {
        for m in RobotFeatures::ALL {
            let names: Vec<String> = m.names().iter().map(|s| s.to_string()).collect();
            assert_eq!(RobotFeatures::from_names(&names), Some(m));
            assert_eq!(RobotFeatures::from_key(m.key()), Some(m));
        }
        assert_eq!(
            RobotFeatures::from_key("paper"),
            Some(RobotFeatures::Relative)
        );
        assert_eq!(RobotFeatures::from_names(&["a".into()]), None);
        let quartic = RobotFeatures::OrientedQuartic;
        assert_eq!(quartic.dim(), crate::core::learned::quartic_dim(6));
        assert_eq!(quartic.names()[..6], RobotFeatures::Oriented.names()[..]);
        assert_eq!(quartic.names()[6], "k_over_d*k_over_d");
    }
}
