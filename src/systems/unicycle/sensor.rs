//! The on-board sensor of the paper's §V (`docs/method.md`, section 6): a
//! sector of half-angle `pi/3` about the heading with a range drawn each step
//! from `7 ± 0.5 m`. An obstacle becomes active the first step any point of
//! its physical disk (radius `r - margin`) lies in the sector, and stays
//! active ([`SectorSensor`]).

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::core::simulate::Sensing;
use crate::systems::unicycle::obstacle::RobotObstacle;
use crate::systems::unicycle::scenario::SensorSettings;

/// Euclidean distance from point `c` to the segment `[p, q]`.
fn point_segment_distance(c: [f64; 2], p: [f64; 2], q: [f64; 2]) -> f64 {
    let (ex, ey) = (q[0] - p[0], q[1] - p[1]);
    let len2 = ex * ex + ey * ey;
    let t = if len2 > 0.0 {
        (((c[0] - p[0]) * ex + (c[1] - p[1]) * ey) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (c[0] - p[0] - t * ex).hypot(c[1] - p[1] - t * ey)
}

/// Distance from `c` to the closed sector with apex `p`, axis `heading`,
/// half-angle `half_angle` (at most π) and radius `range` (0 inside).
pub fn distance_to_sector(
    c: [f64; 2],
    p: [f64; 2],
    heading: f64,
    half_angle: f64,
    range: f64,
) -> f64 {
    let (dx, dy) = (c[0] - p[0], c[1] - p[1]);
    let dist = dx.hypot(dy);
    let bearing = crate::core::barrier::wrap_angle(dy.atan2(dx) - heading);
    let within_wedge = bearing.abs() <= half_angle || dist == 0.0;
    if within_wedge {
        return (dist - range).max(0.0);
    }
    let edge = |a: f64| [p[0] + range * a.cos(), p[1] + range * a.sin()];
    let d1 = point_segment_distance(c, p, edge(heading + half_angle));
    let d2 = point_segment_distance(c, p, edge(heading - half_angle));
    d1.min(d2)
}

/// Does the disk (centre `c`, radius `rho`) meet the sensor sector?
pub fn disk_in_sector(
    c: [f64; 2],
    rho: f64,
    p: [f64; 2],
    heading: f64,
    half_angle: f64,
    range: f64,
) -> bool {
    distance_to_sector(c, p, heading, half_angle, range) <= rho
}

/// The per-step range `range + U(-jitter, jitter)`.
pub fn draw_range<R: Rng>(settings: &SensorSettings, rng: &mut R) -> f64 {
    if settings.range_jitter > 0.0 {
        settings.range + rng.random_range(-settings.range_jitter..settings.range_jitter)
    } else {
        settings.range
    }
}

/// The sector sensor with its per-run random stream of ranges.
#[derive(Clone, Debug)]
pub struct SectorSensor {
    settings: SensorSettings,
    rng: ChaCha8Rng,
}

impl SectorSensor {
    /// A sensor drawing its ranges from `seed`.
    pub fn new(settings: SensorSettings, seed: u64) -> Self {
        Self {
            settings,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }
}

impl Sensing<4, RobotObstacle> for SectorSensor {
    fn sense(&mut self, x: &[f64; 4], _t: f64, obstacles: &[RobotObstacle], sensed: &mut [bool]) {
        let s = &self.settings;
        let range = draw_range(s, &mut self.rng);
        for (o, seen) in obstacles.iter().zip(sensed.iter_mut()) {
            if !*seen
                && o.disks.iter().any(|d| {
                    disk_in_sector(
                        d.center,
                        d.radius - s.margin,
                        [x[0], x[1]],
                        x[2],
                        s.half_angle,
                        range,
                    )
                })
            {
                *seen = true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The closed-form distance agrees with a dense sampling of the sector.
        #[test]
        fn distance_matches_sampling(cx in -12.0..12.0f64, cy in -12.0..12.0f64, heading in -4.0..4.0f64) {
            let (p, half, range) = ([0.0, 0.0], std::f64::consts::FRAC_PI_3, 7.0);
            let exact = distance_to_sector([cx, cy], p, heading, half, range);
            let mut best = f64::INFINITY;
            for i in 0..=200 {
                let a = heading - half + 2.0 * half * i as f64 / 200.0;
                for j in 0..=200 {
                    let r = range * j as f64 / 200.0;
                    best = best.min((cx - r * a.cos()).hypot(cy - r * a.sin()));
                }
            }
            prop_assert!(exact <= best + 1e-12);
            prop_assert!(best - exact < 0.06, "exact {} sampled {}", exact, best);
        }
    }

    #[test]
    fn behind_is_not_seen() {
        assert!(!disk_in_sector(
            [-10.0, 0.0],
            6.0,
            [0.0, 0.0],
            0.0,
            1.0,
            7.0
        ));
        assert!(disk_in_sector([12.0, 0.0], 6.0, [0.0, 0.0], 0.0, 1.0, 7.0));
        assert!(!disk_in_sector([13.5, 0.0], 6.0, [0.0, 0.0], 0.0, 1.0, 7.0));
    }
}
