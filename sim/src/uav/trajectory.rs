//! Flight references: what the drone is told to fly, as position, velocity, acceleration and yaw
//! over sim time. Every shape is C2 in position so the controller's feed-forward is smooth.
use nalgebra::Vector3;

use super::replay::Replay;
use super::spline::{Piecewise, Reference};

/// Smooth speed ramp-in: speed rises as 3u² − 2u³ over `ramp_s`, then stays at `speed`.
/// Returns distance, speed and tangential acceleration along the path.
fn ramped(t: f64, speed: f64, ramp_s: f64) -> (f64, f64, f64) {
    if t >= ramp_s {
        return (speed * (t - ramp_s / 2.0), speed, 0.0);
    }
    let u = (t / ramp_s).max(0.0);
    let s = speed * ramp_s * (u.powi(3) - u.powi(4) / 2.0);
    (s, speed * (3.0 * u * u - 2.0 * u.powi(3)), speed / ramp_s * (6.0 * u - 6.0 * u * u))
}

/// A horizontal circle at constant speed after a smooth ramp-in: the scenario's `[uav.flight]`
/// with `kind = "circle"`.
#[derive(Clone, Debug, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Circle {
    /// [x, y] of the centre, m.
    pub center: [f64; 2],
    pub radius_m: f64,
    pub speed_mps: f64,
    pub height_m: f64,
    /// Clockwise seen from above (default false).
    #[serde(default)]
    pub clockwise: bool,
    /// Where on the circle the drone starts, degrees from +x (default 0).
    #[serde(default)]
    pub start_angle_deg: f64,
    /// The speed rises smoothly over this time, s (default 2).
    #[serde(default = "default_ramp_s")]
    pub ramp_s: f64,
}

/// The ramp-in of the circle and the figure-eight, s.
pub fn default_ramp_s() -> f64 {
    2.0
}

impl Circle {
    /// The reference at time t, flown at heading `yaw`.
    pub fn at(&self, t: f64, yaw: f64) -> Reference {
        let (s, sd, sdd) = ramped(t, self.speed_mps, self.ramp_s);
        let r = self.radius_m;
        let direction = if self.clockwise { -1.0 } else { 1.0 };
        let th = self.start_angle_deg.to_radians() + direction * s / r;
        let thd = direction * sd / r;
        let thdd = direction * sdd / r;
        let u = Vector3::new(th.cos(), th.sin(), 0.0);
        let du = Vector3::new(-th.sin(), th.cos(), 0.0);
        Reference {
            p: Vector3::new(self.center[0], self.center[1], self.height_m) + u * r,
            v: du * (r * thd),
            a: du * (r * thdd) - u * (r * thd * thd),
            yaw,
            yaw_rate: 0.0,
        }
    }
}

/// A figure-eight (lemniscate of Gerono, x = A sin φ, y = B/2 sin 2φ) flown at constant speed
/// along its arc after a smooth ramp-in; the arc length is tabulated to invert s(φ).
#[derive(Clone, Debug)]
pub struct Figure8 {
    center: Vector3<f64>,
    half_length: f64,
    width: f64,
    speed_mps: f64,
    ramp_s: f64,
    yaw: f64,
    /// Cumulative arc length at φ = 2π k / (n − 1).
    arc: Vec<f64>,
}

impl Figure8 {
    const SAMPLES: usize = 4097;

    pub fn new(
        center: Vector3<f64>,
        length_m: f64,
        width_m: f64,
        speed_mps: f64,
        ramp_s: f64,
        yaw: f64,
    ) -> Self {
        let mut f = Figure8 {
            center,
            half_length: length_m / 2.0,
            width: width_m,
            speed_mps,
            ramp_s,
            yaw,
            arc: vec![],
        };
        let n = Self::SAMPLES;
        let h = std::f64::consts::TAU / (n - 1) as f64;
        let mut arc = vec![0.0; n];
        for k in 1..n {
            // Simpson's rule on each step keeps the table accurate to ~1e-9 m.
            let (a, b) = ((k - 1) as f64 * h, k as f64 * h);
            let speed = |phi: f64| f.derivs(phi).0.norm();
            arc[k] = arc[k - 1] + h / 6.0 * (speed(a) + 4.0 * speed((a + b) / 2.0) + speed(b));
        }
        f.arc = arc;
        f
    }

    /// dp/dφ and d²p/dφ².
    fn derivs(&self, phi: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (a, b) = (self.half_length, self.width);
        (
            Vector3::new(a * phi.cos(), b * (2.0 * phi).cos(), 0.0),
            Vector3::new(-a * phi.sin(), -2.0 * b * (2.0 * phi).sin(), 0.0),
        )
    }

    /// Arc length from the table node below φ to φ (Simpson's rule on the sub-interval).
    fn arc_from_node(&self, k: usize, phi: f64) -> f64 {
        let h = std::f64::consts::TAU / (self.arc.len() - 1) as f64;
        let a = k as f64 * h;
        let speed = |x: f64| self.derivs(x).0.norm();
        self.arc[k] + (phi - a) / 6.0 * (speed(a) + 4.0 * speed((a + phi) / 2.0) + speed(phi))
    }

    fn phi_at(&self, s: f64) -> f64 {
        let total = *self.arc.last().expect("arc table");
        let laps = (s / total).floor();
        let s_lap = s - laps * total;
        let k = self.arc.partition_point(|&x| x < s_lap).clamp(1, self.arc.len() - 1) - 1;
        let h = std::f64::consts::TAU / (self.arc.len() - 1) as f64;
        let mut phi = k as f64 * h + h * (s_lap - self.arc[k]) / (self.arc[k + 1] - self.arc[k]);
        // Newton on s(φ) = s: two steps take the linear guess to machine precision.
        for _ in 0..2 {
            phi += (s_lap - self.arc_from_node(k, phi)) / self.derivs(phi).0.norm();
        }
        phi + laps * std::f64::consts::TAU
    }

    pub fn at(&self, t: f64) -> Reference {
        let (s, sd, sdd) = ramped(t, self.speed_mps, self.ramp_s);
        let phi = self.phi_at(s);
        let (d1, d2) = self.derivs(phi);
        let n1 = d1.norm();
        let phid = sd / n1;
        let phidd = sdd / n1 - sd * phid * d1.dot(&d2) / n1.powi(3);
        let (a, b) = (self.half_length, self.width);
        Reference {
            p: self.center + Vector3::new(a * phi.sin(), b / 2.0 * (2.0 * phi).sin(), 0.0),
            v: d1 * phid,
            a: d2 * phid * phid + d1 * phidd,
            yaw: self.yaw,
            yaw_rate: 0.0,
        }
    }
}

/// Every flight the scenario can ask for.
#[derive(Clone, Debug)]
pub enum Trajectory {
    Hover {
        p: Vector3<f64>,
        yaw: f64,
    },
    Circle {
        circle: Circle,
        yaw: f64,
    },
    Figure8(Figure8),
    /// Waypoints, climb/descend and the seeded pilot are all chains of quintic moves.
    Piecewise(Piecewise),
    Replay(Replay),
}

impl Trajectory {
    pub fn at(&self, t: f64) -> Reference {
        match self {
            Trajectory::Hover { p, yaw } => Reference::hold(*p, *yaw),
            Trajectory::Circle { circle, yaw } => circle.at(t, *yaw),
            Trajectory::Figure8(f) => f.at(t),
            Trajectory::Piecewise(p) => p.at(t),
            Trajectory::Replay(r) => r.at(t),
        }
    }

    /// Whether the error at time t counts in the score (replay excludes its transfers).
    pub fn scored(&self, t: f64) -> bool {
        match self {
            Trajectory::Replay(r) => r.scored(t),
            _ => true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::uav::spline::tests::numeric_check;
    use nalgebra::Vector2;

    #[test]
    fn circle_has_the_commanded_radius_speed_and_derivatives() {
        let c = Circle {
            center: [0.5, -0.5],
            radius_m: 2.0,
            speed_mps: 1.0,
            height_m: 1.2,
            clockwise: false,
            start_angle_deg: 0.0,
            ramp_s: 2.0,
        };
        for t in [0.5, 1.9, 4.0, 11.0] {
            numeric_check(|t| c.at(t, 0.0), t);
            let r = c.at(t, 0.0);
            assert!(((r.p.xy() - Vector2::from(c.center)).norm() - 2.0).abs() < 1e-12);
        }
        assert!((c.at(5.0, 0.0).v.norm() - 1.0).abs() < 1e-12);
        assert!((c.at(5.0, 0.0).a.norm() - 0.5).abs() < 1e-12, "centripetal v²/r");
        assert_eq!(c.at(0.0, 0.0).v.norm(), 0.0);
    }

    #[test]
    fn figure8_flies_at_constant_speed_along_its_arc() {
        let f = Figure8::new(Vector3::new(0.0, 0.0, 1.0), 5.0, 2.5, 2.0, 2.0, 0.0);
        for k in 0..40 {
            let t = 3.0 + 0.37 * k as f64;
            let r = f.at(t);
            assert!((r.v.norm() - 2.0).abs() < 1e-6, "speed {} at t={t}", r.v.norm());
            numeric_check(|t| f.at(t), t);
            assert!(r.p.x.abs() <= 2.5 + 1e-9 && r.p.y.abs() <= 1.25 + 1e-9);
        }
    }
}
