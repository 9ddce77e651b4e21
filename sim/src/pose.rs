//! Where the UGV thinks it is: the pose source its follower uses. "vicon": the true pose with
//! motion-capture noise; "lio": LiDAR-inertial odometry whose position error grows by
//! `drift_per_m` for each metre driven, along a slowly wandering seeded direction, and whose
//! heading error grows by `drift_deg_per_rad` for each radian turned.
use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tracker::follow::{Pose2, wrap};

/// The UGV's pose source: the scenario's `[follow.pose_source]` table, tagged by `kind`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PoseSourceSpec {
    /// Motion capture: the true pose with white noise (the default).
    Vicon {
        /// 1σ of each position axis, m (default 0.001).
        #[serde(default = "default_vicon_noise_m")]
        noise_m: f64,
        /// 1σ of the heading, degrees (default 0.1).
        #[serde(default = "default_vicon_noise_deg")]
        noise_deg: f64,
    },
    /// LiDAR-inertial odometry, drifting with distance driven and angle turned.
    Lio {
        /// Position drift per metre driven, m/m (default 0.01).
        #[serde(default = "default_lio_drift_per_m")]
        drift_per_m: f64,
        /// Heading drift per radian turned, degrees/rad (default 0.5).
        #[serde(default = "default_lio_drift_deg_per_rad")]
        drift_deg_per_rad: f64,
    },
}

fn default_vicon_noise_m() -> f64 {
    0.001
}
fn default_vicon_noise_deg() -> f64 {
    0.1
}
fn default_lio_drift_per_m() -> f64 {
    0.01
}
fn default_lio_drift_deg_per_rad() -> f64 {
    0.5
}

impl Default for PoseSourceSpec {
    fn default() -> Self {
        PoseSourceSpec::Vicon {
            noise_m: default_vicon_noise_m(),
            noise_deg: default_vicon_noise_deg(),
        }
    }
}

impl PoseSourceSpec {
    /// The first value out of range, as (key within the table, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let non_negative = |v: f64, key: &'static str| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err((key, format!("expected a non-negative number, found {v}")))
            }
        };
        match *self {
            PoseSourceSpec::Vicon { noise_m, noise_deg } => {
                non_negative(noise_m, "noise_m").and(non_negative(noise_deg, "noise_deg"))
            }
            PoseSourceSpec::Lio { drift_per_m, drift_deg_per_rad } => {
                non_negative(drift_per_m, "drift_per_m")
                    .and(non_negative(drift_deg_per_rad, "drift_deg_per_rad"))
            }
        }
    }
}

pub struct PoseSource {
    spec: PoseSourceSpec,
    rng: ChaCha8Rng,
    offset: Vector2<f64>,
    yaw_offset: f64,
    /// Direction of the position drift, and the sign of the heading drift.
    drift_dir: f64,
    yaw_sign: f64,
    last: Option<Pose2>,
}

impl PoseSource {
    pub fn new(spec: PoseSourceSpec, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let drift_dir = rng.random_range(0.0..std::f64::consts::TAU);
        let yaw_sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
        PoseSource {
            spec,
            rng,
            offset: Vector2::zeros(),
            yaw_offset: 0.0,
            drift_dir,
            yaw_sign,
            last: None,
        }
    }

    fn normal(&mut self) -> f64 {
        Distribution::<f64>::sample(&StandardNormal, &mut self.rng)
    }

    /// The pose reported for the true pose `truth`.
    pub fn observe(&mut self, truth: &Pose2) -> Pose2 {
        match self.spec.clone() {
            PoseSourceSpec::Vicon { noise_m, noise_deg } => {
                let (nx, ny, nyaw) = (self.normal(), self.normal(), self.normal());
                Pose2 {
                    p: truth.p + Vector2::new(nx, ny) * noise_m,
                    yaw: truth.yaw + nyaw * noise_deg.to_radians(),
                }
            }
            PoseSourceSpec::Lio { drift_per_m, drift_deg_per_rad } => {
                if let Some(last) = self.last {
                    let moved = (truth.p - last.p).norm();
                    // Wrapped: a heading crossing ±π has turned by the small angle, not by 2π.
                    let turned = wrap(truth.yaw - last.yaw).abs();
                    self.drift_dir += 0.3 * moved.sqrt() * self.normal();
                    self.offset += Vector2::new(self.drift_dir.cos(), self.drift_dir.sin())
                        * drift_per_m
                        * moved;
                    self.yaw_offset += self.yaw_sign * drift_deg_per_rad.to_radians() * turned;
                }
                self.last = Some(*truth);
                Pose2 { p: truth.p + self.offset, yaw: truth.yaw + self.yaw_offset }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lio_drifts_with_distance_and_vicon_does_not() {
        let mut lio =
            PoseSource::new(PoseSourceSpec::Lio { drift_per_m: 0.01, drift_deg_per_rad: 1.0 }, 4);
        let mut vicon =
            PoseSource::new(PoseSourceSpec::Vicon { noise_m: 0.001, noise_deg: 0.1 }, 4);
        let mut worst: f64 = 0.0;
        for k in 0..=1000 {
            // 20 m straight, then a full turn in place.
            let truth = if k <= 500 {
                Pose2 { p: Vector2::new(0.04 * k as f64, 0.0), yaw: 0.0 }
            } else {
                Pose2 {
                    p: Vector2::new(20.0, 0.0),
                    yaw: (k - 500) as f64 * std::f64::consts::TAU / 500.0,
                }
            };
            let l = lio.observe(&truth);
            worst = worst.max((vicon.observe(&truth).p - truth.p).norm());
            if k == 500 {
                let e = (l.p - truth.p).norm();
                assert!(
                    e > 0.1 && e <= 0.2 + 1e-9,
                    "LIO error after 20 m: {e:.3} m (1 % drift, wandering)"
                );
            }
            if k == 1000 {
                assert!(
                    ((l.yaw - truth.yaw).abs().to_degrees() - std::f64::consts::TAU).abs() < 1e-6,
                    "1°/rad over 2π rad"
                );
            }
        }
        assert!(worst < 0.006, "VICON stays within mm: {worst}");
    }

    #[test]
    fn lio_heading_drifts_by_the_angle_turned_across_the_wrap() {
        // Facing −x, the heading (as the simulator's Euler angles give it) swings ±0.01 rad
        // across ±π: 0.02 rad turned each step, not 2π.
        let mut lio =
            PoseSource::new(PoseSourceSpec::Lio { drift_per_m: 0.01, drift_deg_per_rad: 0.5 }, 4);
        let mut err = 0.0;
        for k in 0..100 {
            let yaw =
                if k % 2 == 0 { std::f64::consts::PI - 0.01 } else { -std::f64::consts::PI + 0.01 };
            let truth = Pose2 { p: Vector2::zeros(), yaw };
            err = wrap(lio.observe(&truth).yaw - yaw).abs().to_degrees();
        }
        assert!(
            (err - 0.5 * 99.0 * 0.02).abs() < 1e-6,
            "heading error {err:.3}° after 99 swings of 0.02 rad"
        );
    }
}
