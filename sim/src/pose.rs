//! Where the UGV thinks it is: the pose source its follower uses. "vicon": the true pose with
//! motion-capture noise; "lio": LiDAR-inertial odometry whose position error grows by
//! `drift_per_m` for each metre driven, along a slowly wandering seeded direction, and whose
//! heading error grows by `drift_deg_per_rad` for each radian turned.
use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tracker::follow::Pose2;

#[derive(Clone, Debug, PartialEq)]
pub enum PoseSourceSpec {
    Vicon { noise_m: f64, noise_deg: f64 },
    Lio { drift_per_m: f64, drift_deg_per_rad: f64 },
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
        PoseSource { spec, rng, offset: Vector2::zeros(), yaw_offset: 0.0, drift_dir, yaw_sign, last: None }
    }

    fn normal(&mut self) -> f64 {
        Distribution::<f64>::sample(&StandardNormal, &mut self.rng)
    }

    /// The pose reported for the true pose `truth`.
    pub fn observe(&mut self, truth: &Pose2) -> Pose2 {
        match self.spec.clone() {
            PoseSourceSpec::Vicon { noise_m, noise_deg } => {
                let (nx, ny, nyaw) = (self.normal(), self.normal(), self.normal());
                Pose2 { p: truth.p + Vector2::new(nx, ny) * noise_m, yaw: truth.yaw + nyaw * noise_deg.to_radians() }
            }
            PoseSourceSpec::Lio { drift_per_m, drift_deg_per_rad } => {
                if let Some(last) = self.last {
                    let moved = (truth.p - last.p).norm();
                    let turned = (truth.yaw - last.yaw).abs();
                    self.drift_dir += 0.3 * moved.sqrt() * self.normal();
                    self.offset += Vector2::new(self.drift_dir.cos(), self.drift_dir.sin()) * drift_per_m * moved;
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
        let mut lio = PoseSource::new(PoseSourceSpec::Lio { drift_per_m: 0.01, drift_deg_per_rad: 1.0 }, 4);
        let mut vicon = PoseSource::new(PoseSourceSpec::Vicon { noise_m: 0.001, noise_deg: 0.1 }, 4);
        let mut worst: f64 = 0.0;
        for k in 0..=1000 {
            // 20 m straight, then a full turn in place.
            let truth = if k <= 500 { Pose2 { p: Vector2::new(0.04 * k as f64, 0.0), yaw: 0.0 } } else { Pose2 { p: Vector2::new(20.0, 0.0), yaw: (k - 500) as f64 * std::f64::consts::TAU / 500.0 } };
            let l = lio.observe(&truth);
            worst = worst.max((vicon.observe(&truth).p - truth.p).norm());
            if k == 500 {
                let e = (l.p - truth.p).norm();
                assert!(e > 0.1 && e <= 0.2 + 1e-9, "LIO error after 20 m: {e:.3} m (1 % drift, wandering)");
            }
            if k == 1000 {
                assert!(((l.yaw - truth.yaw).abs().to_degrees() - std::f64::consts::TAU).abs() < 1e-6, "1°/rad over 2π rad");
            }
        }
        assert!(worst < 0.006, "VICON stays within mm: {worst}");
    }
}
