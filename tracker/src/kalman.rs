//! The paper's linear Kalman filter (eq. 12–22): state [p v] (6), measurement p (3), constant
//! velocity. The process noise is either the paper's (the authors' code: Q fixed per step,
//! whatever dt) or the properly dt-scaled white-acceleration model. dt always comes from sensor
//! timestamps.
use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};

/// The process noise: the scenario's `[tracker.noise]`, tagged by `kind` (default
/// "white-acceleration" with σ_a = 2; the paper's is "paper").
#[derive(
    Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ProcessNoise {
    /// Q = diag(q_pos, q_pos, q_pos, q_vel, q_vel, q_vel) each step, whatever dt (the authors' code).
    Paper {
        /// Position variance added per step, m² (default 0.01, the authors').
        #[serde(default = "default_q_pos")]
        q_pos: f64,
        /// Velocity variance added per step, m²/s² (default 5, the authors').
        #[serde(default = "default_q_vel")]
        q_vel: f64,
    },
    /// Q from white acceleration of spectral density σ_a² (m²/s³): q·[[dt³/3, dt²/2], [dt²/2, dt]].
    WhiteAcceleration {
        /// σ_a, m/s^1.5 (default 2: a drone turning a 2 m/s figure-eight pulls 6 m/s² at its ends;
        /// measured best of 1–8 on the indoor scenarios, docs/notes/2026-12-16-tandems-tracker-against-the-papers-and-the-600-s-follow.md).
        #[serde(default = "default_sigma_a")]
        sigma_a: f64,
    },
}

fn default_q_pos() -> f64 {
    0.01
}
fn default_q_vel() -> f64 {
    5.0
}
fn default_sigma_a() -> f64 {
    2.0
}

impl Default for ProcessNoise {
    fn default() -> Self {
        ProcessNoise::WhiteAcceleration { sigma_a: default_sigma_a() }
    }
}

impl ProcessNoise {
    /// The first value out of range, as (key within `[tracker]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = |v: f64, key: &'static str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((key, format!("expected a positive number, found {v}")))
            }
        };
        match *self {
            ProcessNoise::Paper { q_pos, q_vel } => {
                positive(q_pos, "noise.q_pos").and(positive(q_vel, "noise.q_vel"))
            }
            ProcessNoise::WhiteAcceleration { sigma_a } => positive(sigma_a, "noise.sigma_a"),
        }
    }

    pub fn q(&self, dt: f64) -> Matrix6<f64> {
        let mut q = Matrix6::zeros();
        match *self {
            ProcessNoise::Paper { q_pos, q_vel } => {
                for i in 0..3 {
                    q[(i, i)] = q_pos;
                    q[(i + 3, i + 3)] = q_vel;
                }
            }
            ProcessNoise::WhiteAcceleration { sigma_a } => {
                let s = sigma_a * sigma_a;
                for i in 0..3 {
                    q[(i, i)] = s * dt.powi(3) / 3.0;
                    q[(i, i + 3)] = s * dt * dt / 2.0;
                    q[(i + 3, i)] = s * dt * dt / 2.0;
                    q[(i + 3, i + 3)] = s * dt;
                }
            }
        }
        q
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct KalmanFilter {
    pub x: Vector6<f64>,
    pub p: Matrix6<f64>,
    pub noise: ProcessNoise,
}

type H = SMatrix<f64, 3, 6>;

fn h() -> H {
    let mut h = H::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
    h
}

impl KalmanFilter {
    /// Starts at a measured position with zero velocity; P0 = diag(p0_pos, p0_vel).
    pub fn new(p0: &Vector3<f64>, noise: ProcessNoise, p0_pos: f64, p0_vel: f64) -> Self {
        let mut x = Vector6::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(p0);
        let p =
            Matrix6::from_diagonal(&Vector6::new(p0_pos, p0_pos, p0_pos, p0_vel, p0_vel, p0_vel));
        KalmanFilter { x, p, noise }
    }

    pub fn position(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    pub fn velocity(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into_owned()
    }

    pub fn position_covariance(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// Prediction (eq. 17–18) over dt seconds.
    pub fn predict(&mut self, dt: f64) {
        let mut f = Matrix6::identity();
        for i in 0..3 {
            f[(i, i + 3)] = dt;
        }
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + self.noise.q(dt);
    }

    /// Correction (eq. 19–21) with a measured position and its noise R.
    pub fn update(&mut self, z: &Vector3<f64>, r: &Matrix3<f64>) {
        let h = h();
        let s = h * self.p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else { return };
        let k = self.p * h.transpose() * s_inv;
        self.x += k * (z - h * self.x);
        self.p = (Matrix6::identity() - k * h) * self.p;
    }

    /// Squared Mahalanobis distance of a measurement from the prediction.
    pub fn mahalanobis2(&self, z: &Vector3<f64>, r: &Matrix3<f64>) -> f64 {
        let h = h();
        let s = h * self.p * h.transpose() + r;
        let e = z - h * self.x;
        s.try_inverse().map_or(f64::INFINITY, |si| (e.transpose() * si * e)[(0, 0)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_matches_the_hand_computation() {
        // Per axis: P0 = I, dt = 0.1, paper Q = diag(0.01, 5), R = 0.1, z = 1.5 from p = 1, v = 0.
        // P⁻ = [[1.02, 0.1], [0.1, 6]]; S = 1.12; K = [0.910714, 0.0892857];
        // x = [1.455357, 0.0446429]; P = [[0.0910714, 0.00892857], [·, 5.991071]].
        let mut kf = KalmanFilter::new(
            &Vector3::new(1.0, 1.0, 1.0),
            ProcessNoise::Paper { q_pos: 0.01, q_vel: 5.0 },
            1.0,
            1.0,
        );
        kf.predict(0.1);
        assert!(
            (kf.p[(0, 0)] - 1.02).abs() < 1e-12
                && (kf.p[(0, 3)] - 0.1).abs() < 1e-12
                && (kf.p[(3, 3)] - 6.0).abs() < 1e-12
        );
        kf.update(&Vector3::new(1.5, 1.5, 1.5), &(Matrix3::identity() * 0.1));
        for i in 0..3 {
            assert!((kf.x[i] - 1.455357142857).abs() < 1e-9, "p {}", kf.x[i]);
            assert!((kf.x[i + 3] - 0.044642857143).abs() < 1e-9, "v {}", kf.x[i + 3]);
            assert!((kf.p[(i, i)] - 0.091071428571).abs() < 1e-9);
            assert!((kf.p[(i, i + 3)] - 0.008928571429).abs() < 1e-9);
            assert!((kf.p[(i + 3, i + 3)] - 5.991071428571).abs() < 1e-9);
        }
    }

    #[test]
    fn white_acceleration_noise_scales_with_dt_and_the_paper_form_does_not() {
        let w = ProcessNoise::WhiteAcceleration { sigma_a: 2.0 };
        assert!((w.q(0.02)[(0, 0)] - 4.0 * 0.02f64.powi(3) / 3.0).abs() < 1e-15);
        assert!((w.q(0.04)[(3, 3)] - 2.0 * w.q(0.02)[(3, 3)]).abs() < 1e-12);
        let p = ProcessNoise::Paper { q_pos: 0.01, q_vel: 5.0 };
        assert_eq!(p.q(0.02), p.q(0.2));
    }

    #[test]
    fn tracks_a_constant_velocity_target() {
        let mut kf = KalmanFilter::new(
            &Vector3::zeros(),
            ProcessNoise::WhiteAcceleration { sigma_a: 0.5 },
            0.1,
            1.0,
        );
        let r = Matrix3::identity() * 0.01;
        for k in 1..=200 {
            kf.predict(0.02);
            kf.update(&Vector3::new(0.02 * k as f64, 0.0, 1.0), &r);
        }
        assert!((kf.velocity() - Vector3::new(1.0, 0.0, 0.0)).norm() < 0.01);
        assert!(
            kf.mahalanobis2(&(kf.position() + Vector3::new(0.0, 0.0, 1.0)), &r)
                > kf.mahalanobis2(&kf.position(), &r)
        );
    }
}
