//! Cascaded multicopter controller in the PX4 style:
//! position (P) → velocity (PID) → acceleration / thrust vector (with tilt limit) → attitude (P on
//! the rotation error) → body rates (PI, with gyroscopic feed-forward) → mixer with saturation
//! handling (roll/pitch first, then collective, yaw last, as PX4's mixer prioritises).
//! Gains are in physical units (1/s, 1/s²) so they read against the equations.
use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3, Vector4};

use super::spline::Reference;
use crate::world::{RigidState, UavParams};

pub const GRAVITY: f64 = 9.81;

/// The controller's gains: the scenario's `[uav.controller]`, per axis [x, y, z] (roll, pitch,
/// yaw for the attitude and rate loops). Defaults: tuned on the F330 model.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Gains {
    /// Position P, 1/s (default [2.5, 2.5, 3]).
    pub pos_p: [f64; 3],
    /// Velocity P, 1/s (default [5, 5, 6]).
    pub vel_p: [f64; 3],
    /// Velocity I, 1/s² (default [2, 2, 3]).
    pub vel_i: [f64; 3],
    /// Velocity D, dimensionless (default [0.1, 0.1, 0]).
    pub vel_d: [f64; 3],
    /// Limit on the velocity integrator's acceleration contribution, m/s² (default 3).
    pub vel_i_limit: f64,
    /// Attitude P, 1/s (default [12, 12, 5]).
    pub att_p: [f64; 3],
    /// Body-rate P, 1/s (default [40, 40, 15]).
    pub rate_p: [f64; 3],
    /// Body-rate I, 1/s² (default [10, 10, 5]).
    pub rate_i: [f64; 3],
    /// Tilt limit, degrees (default 45).
    pub max_tilt_deg: f64,
    /// Feed the airframe's known linear drag forward (a model-based term, as rotor-drag-aware
    /// controllers do); the integrator covers any mismatch (default true).
    pub drag_feedforward: bool,
}

impl Default for Gains {
    fn default() -> Self {
        Gains {
            pos_p: [2.5, 2.5, 3.0],
            vel_p: [5.0, 5.0, 6.0],
            vel_i: [2.0, 2.0, 3.0],
            vel_d: [0.1, 0.1, 0.0],
            vel_i_limit: 3.0,
            att_p: [12.0, 12.0, 5.0],
            rate_p: [40.0, 40.0, 15.0],
            rate_i: [10.0, 10.0, 5.0],
            max_tilt_deg: 45.0,
            drag_feedforward: true,
        }
    }
}

impl Gains {
    /// The first value out of range, as (key within `[uav.controller]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let gains = [
            ("pos_p", self.pos_p),
            ("vel_p", self.vel_p),
            ("vel_i", self.vel_i),
            ("vel_d", self.vel_d),
            ("att_p", self.att_p),
            ("rate_p", self.rate_p),
            ("rate_i", self.rate_i),
        ];
        for (key, g) in gains {
            if !g.iter().all(|v| v.is_finite() && *v >= 0.0) {
                return Err((key, format!("expected three non-negative gains, found {g:?}")));
            }
        }
        if !(self.vel_i_limit.is_finite() && self.vel_i_limit >= 0.0) {
            return Err((
                "vel_i_limit",
                format!("expected a non-negative acceleration, found {}", self.vel_i_limit),
            ));
        }
        if !(self.max_tilt_deg.is_finite() && self.max_tilt_deg > 0.0 && self.max_tilt_deg < 90.0) {
            return Err((
                "max_tilt_deg",
                format!("expected a tilt in (0, 90) degrees, found {}", self.max_tilt_deg),
            ));
        }
        Ok(())
    }
}

pub struct FlightController {
    params: UavParams,
    gains: Gains,
    /// Rotor thrusts → [collective, τx, τy, τz] and back.
    alloc_inv: Matrix4<f64>,
    vel_int: Vector3<f64>,
    rate_int: Vector3<f64>,
    prev_vel_err: Option<Vector3<f64>>,
    /// The reference acceleration of the previous step, to difference into jerk.
    prev_ref_acc: Option<Vector3<f64>>,
}

/// The vee map of a skew-symmetric matrix.
fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

impl FlightController {
    pub fn new(params: UavParams, gains: Gains) -> Self {
        let mut alloc = Matrix4::zeros();
        for i in 0..4 {
            let r = params.rotor_pos[i];
            alloc.set_column(i, &Vector4::new(1.0, r.y, -r.x, params.rotor_yaw_coeff[i]));
        }
        let alloc_inv =
            alloc.try_inverse().expect("rotor layout must control thrust, roll, pitch and yaw");
        FlightController {
            params,
            gains,
            alloc_inv,
            vel_int: Vector3::zeros(),
            rate_int: Vector3::zeros(),
            prev_vel_err: None,
            prev_ref_acc: None,
        }
    }

    pub fn hover_throttle(&self) -> f64 {
        self.params.mass_kg * GRAVITY / (4.0 * self.params.rotor_max_thrust_n)
    }

    /// One control step: the state and the reference in, four throttles in [0, 1] out.
    pub fn update(&mut self, s: &RigidState, r: &Reference, dt: f64) -> [f64; 4] {
        let g = &self.gains;
        let m = self.params.mass_kg;
        let rot = s.q_world_body.to_rotation_matrix();

        // Position → velocity set-point.
        let v_sp = r.v + Vector3::from(g.pos_p).component_mul(&(r.p - s.p_world));
        // Velocity → acceleration set-point (PID, D on the error with the reference's rate).
        let e_v = v_sp - s.v_world;
        let d_term = self.prev_vel_err.map_or(Vector3::zeros(), |prev| (e_v - prev) / dt);
        self.prev_vel_err = Some(e_v);
        self.vel_int += Vector3::from(g.vel_i).component_mul(&e_v) * dt;
        self.vel_int = self.vel_int.map(|x| x.clamp(-g.vel_i_limit, g.vel_i_limit));
        let a_sp = r.a
            + Vector3::from(g.vel_p).component_mul(&e_v)
            + self.vel_int
            + Vector3::from(g.vel_d).component_mul(&d_term);

        // Acceleration → thrust vector, with the drag the airframe will feel fed forward.
        let mut f = (a_sp + Vector3::new(0.0, 0.0, GRAVITY)) * m;
        if g.drag_feedforward {
            let drag_body = self.params.linear_drag.component_mul(&(rot.transpose() * s.v_world));
            f += rot * drag_body;
        }
        f.z = f.z.max(0.1 * m * GRAVITY);
        let tilt_max = g.max_tilt_deg.to_radians();
        let horiz = f.xy().norm();
        if horiz > f.z * tilt_max.tan() {
            let scale = f.z * tilt_max.tan() / horiz;
            f.x *= scale;
            f.y *= scale;
        }

        // Thrust vector + yaw → desired attitude.
        let z_d = f.normalize();
        let x_c = Vector3::new(r.yaw.cos(), r.yaw.sin(), 0.0);
        let y_d = z_d.cross(&x_c).normalize();
        let x_d = y_d.cross(&z_d);
        let r_d = Matrix3::from_columns(&[x_d, y_d, z_d]);
        let r_b = rot.matrix();
        let collective = f.dot(&r_b.column(2).into_owned()).max(0.0);

        // Attitude error on SO(3) → body-rate set-point. Fed forward: the yaw rate, and the roll and
        // pitch rates that the reference's jerk implies (differential flatness: the thrust
        // direction turns at m·j⊥/T), so the attitude loop does not lag a changing acceleration.
        let e_r = 0.5 * vee(&(r_d.transpose() * r_b - r_b.transpose() * r_d));
        let jerk = self.prev_ref_acc.map_or(Vector3::zeros(), |prev| (r.a - prev) / dt);
        self.prev_ref_acc = Some(r.a);
        let jerk = if jerk.norm() > 50.0 { jerk * (50.0 / jerk.norm()) } else { jerk };
        let h = (jerk - z_d * z_d.dot(&jerk)) * (m / f.norm());
        let w_ff = Vector3::new(-h.dot(&y_d), h.dot(&x_d), 0.0)
            + r_b.transpose() * Vector3::new(0.0, 0.0, r.yaw_rate);
        let w_sp = -Vector3::from(g.att_p).component_mul(&e_r) + w_ff;

        // Rates → torque (PI on angular acceleration, plus ω × Jω).
        let e_w = w_sp - s.w_body;
        self.rate_int += Vector3::from(g.rate_i).component_mul(&e_w) * dt;
        self.rate_int = self.rate_int.map(|x| x.clamp(-20.0, 20.0));
        let alpha = Vector3::from(g.rate_p).component_mul(&e_w) + self.rate_int;
        let j = &self.params.inertia;
        let torque = j * alpha + s.w_body.cross(&(j * s.w_body));

        let thrust = self.mix(collective, &torque);
        thrust.map(|f| f / self.params.rotor_max_thrust_n)
    }

    /// Rotor thrusts for a collective and body torques within [0, f_max]: roll/pitch are kept
    /// (scaled down only if they alone exceed the range), the collective is shifted to fit, and
    /// yaw gets what is left.
    fn mix(&self, collective: f64, torque: &Vector3<f64>) -> [f64; 4] {
        let fmax = self.params.rotor_max_thrust_n;
        let base = collective / 4.0;
        let mut rp = self.alloc_inv * Vector4::new(0.0, torque.x, torque.y, 0.0);
        let yaw = self.alloc_inv * Vector4::new(0.0, 0.0, 0.0, torque.z);
        let (lo, hi) = (rp.min(), rp.max());
        if hi - lo > fmax {
            rp *= fmax / (hi - lo);
        }
        let (lo, hi) = (rp.min(), rp.max());
        // After scaling, hi − lo ≤ fmax up to rounding; the lower bound wins a tie.
        let base = base.min(fmax - hi).max(-lo);
        let cmd = rp.add_scalar(base);
        // Largest share λ ∈ [0, 1] of the yaw demand that keeps every rotor in range.
        let mut lambda: f64 = 1.0;
        for i in 0..4 {
            if yaw[i] > 0.0 {
                lambda = lambda.min((fmax - cmd[i]) / yaw[i]);
            } else if yaw[i] < 0.0 {
                lambda = lambda.min(-cmd[i] / yaw[i]);
            }
        }
        let out = cmd + yaw * lambda.max(0.0);
        [0, 1, 2, 3].map(|i| out[i].clamp(0.0, fmax))
    }

    /// Tilt of the body z axis from vertical, degrees.
    pub fn tilt_deg(rot: &Rotation3<f64>) -> f64 {
        rot.matrix()[(2, 2)].clamp(-1.0, 1.0).acos().to_degrees()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> UavParams {
        let a = 0.11667;
        UavParams {
            mass_kg: 1.0,
            inertia: Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.018)),
            rotor_pos: [
                Vector3::new(a, -a, 0.0),
                Vector3::new(-a, a, 0.0),
                Vector3::new(a, a, 0.0),
                Vector3::new(-a, -a, 0.0),
            ],
            rotor_yaw_coeff: [-0.016, -0.016, 0.016, 0.016],
            rotor_max_thrust_n: 7.0,
            motor_time_constant_s: 0.03,
            linear_drag: Vector3::new(0.25, 0.25, 0.35),
        }
    }

    #[test]
    fn mixer_reproduces_feasible_demands_exactly() {
        let fc = FlightController::new(params(), Gains::default());
        let tau = Vector3::new(0.05, -0.03, 0.02);
        let f = fc.mix(10.0, &tau);
        let total: f64 = f.iter().sum();
        let p = params();
        let tx: f64 = (0..4).map(|i| p.rotor_pos[i].y * f[i]).sum();
        let tz: f64 = (0..4).map(|i| p.rotor_yaw_coeff[i] * f[i]).sum();
        assert!(
            (total - 10.0).abs() < 1e-9 && (tx - 0.05).abs() < 1e-9 && (tz - 0.02).abs() < 1e-9
        );
    }

    #[test]
    fn mixer_gives_up_yaw_before_roll_when_saturated() {
        let fc = FlightController::new(params(), Gains::default());
        let tau = Vector3::new(0.6, 0.0, 0.3);
        let f = fc.mix(14.0, &tau);
        assert!(f.iter().all(|&x| (0.0..=7.0).contains(&x)));
        let p = params();
        let tx: f64 = (0..4).map(|i| p.rotor_pos[i].y * f[i]).sum();
        let tz: f64 = (0..4).map(|i| p.rotor_yaw_coeff[i] * f[i]).sum();
        assert!((tx - 0.6).abs() < 1e-9, "roll kept: {tx}");
        assert!(tz < 0.3, "yaw reduced: {tz}");
    }

    #[test]
    fn level_hover_at_the_reference_commands_hover_throttle() {
        let mut fc = FlightController::new(params(), Gains::default());
        let s = RigidState {
            p_world: Vector3::new(0.0, 0.0, 1.0),
            q_world_body: nalgebra::UnitQuaternion::identity(),
            v_world: Vector3::zeros(),
            w_body: Vector3::zeros(),
        };
        let u = fc.update(&s, &Reference::hold(s.p_world, 0.0), 0.002);
        for x in u {
            assert!((x - fc.hover_throttle()).abs() < 1e-9);
        }
        assert!((fc.hover_throttle() - 0.350).abs() < 0.001);
    }
}
