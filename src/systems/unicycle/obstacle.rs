//! An obstacle of the robot's world (paper §V-A): an unsafe-set *type* (its
//! disks) placed at a reference point, with the axis and the rotational
//! symmetry the learned features are measured in.

use crate::systems::unicycle::rows::ActiveDisk;

/// An obstacle of the robot's world: a type (its disks) placed at a reference point.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotObstacle {
    /// The reference point (the origin of the learned features).
    pub reference: [f64; 2],
    /// Its disks in world coordinates (safe radii).
    pub disks: Vec<ActiveDisk>,
    /// Index of its type in the scenario.
    pub type_index: usize,
    /// Direction (rad) of the type's axis: from the reference to its first
    /// disk centred elsewhere (0 when every disk is centred on the reference).
    pub axis: f64,
    /// Order `k` of the type's rotational symmetry about the reference (the
    /// largest of 1–6 whose rotation by `2π/k` maps the disks onto themselves;
    /// 2 for the irregular pair).
    pub symmetry: u32,
}

impl RobotObstacle {
    /// The type of `type_index` with `disks` (world coordinates) placed at `reference`.
    pub fn new(reference: [f64; 2], disks: Vec<ActiveDisk>, type_index: usize) -> Self {
        let axis = disks
            .iter()
            .map(|d| [d.center[0] - reference[0], d.center[1] - reference[1]])
            .find(|o| o[0].hypot(o[1]) > 1e-9)
            .map_or(0.0, |o| o[1].atan2(o[0]));
        let maps_onto_itself = |k: u32| {
            let (s, c) = (std::f64::consts::TAU / f64::from(k)).sin_cos();
            disks.iter().all(|d| {
                let (x, y) = (d.center[0] - reference[0], d.center[1] - reference[1]);
                let (rx, ry) = (c * x - s * y + reference[0], s * x + c * y + reference[1]);
                disks.iter().any(|e| {
                    (e.center[0] - rx).hypot(e.center[1] - ry) < 1e-9 * (1.0 + x.hypot(y))
                        && (e.radius - d.radius).abs() < 1e-12 * (1.0 + d.radius)
                })
            })
        };
        let symmetry = (1..=6).rev().find(|&k| maps_onto_itself(k)).unwrap_or(1);
        Self {
            reference,
            disks,
            type_index,
            axis,
            symmetry,
        }
    }
}
