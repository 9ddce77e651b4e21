//! The spline primitives every flight is made of: the reference at an instant, quintic segments
//! fixed by their end states, and contiguous runs of them.
use nalgebra::{Vector3, Vector4};

/// The reference at one instant, world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub yaw: f64,
    pub yaw_rate: f64,
}

impl Reference {
    pub fn hold(p: Vector3<f64>, yaw: f64) -> Self {
        Reference { p, v: Vector3::zeros(), a: Vector3::zeros(), yaw, yaw_rate: 0.0 }
    }
}

/// A quintic polynomial in (x, y, z, yaw) over [t0, t0 + duration], fixed by position, velocity
/// and acceleration at both ends. Rest-to-rest it is the minimum-jerk move.
#[derive(Clone, Copy, Debug)]
pub struct Quintic {
    pub t0: f64,
    pub duration: f64,
    c: [Vector4<f64>; 6],
}

/// A boundary state of a quintic: position+yaw, their rates and accelerations.
#[derive(Clone, Copy, Debug, Default)]
pub struct Knot {
    pub p: Vector4<f64>,
    pub v: Vector4<f64>,
    pub a: Vector4<f64>,
}

impl Knot {
    pub fn rest(p: Vector3<f64>, yaw: f64) -> Self {
        Knot { p: Vector4::new(p.x, p.y, p.z, yaw), ..Default::default() }
    }
}

impl Quintic {
    pub fn new(t0: f64, duration: f64, k0: &Knot, k1: &Knot) -> Self {
        let t = duration;
        let (p0, v0, a0, p1, v1, a1) = (k0.p, k0.v, k0.a, k1.p, k1.v, k1.a);
        let c3 = (p1 * 20.0 - p0 * 20.0 - (v1 * 8.0 + v0 * 12.0) * t - (a0 * 3.0 - a1) * t * t)
            / (2.0 * t.powi(3));
        let c4 =
            (p0 * 30.0 - p1 * 30.0 + (v1 * 14.0 + v0 * 16.0) * t + (a0 * 3.0 - a1 * 2.0) * t * t)
                / (2.0 * t.powi(4));
        let c5 = (p1 * 12.0 - p0 * 12.0 - (v1 * 6.0 + v0 * 6.0) * t - (a0 - a1) * t * t)
            / (2.0 * t.powi(5));
        Quintic { t0, duration, c: [p0, v0, a0 * 0.5, c3, c4, c5] }
    }

    pub fn end(&self) -> f64 {
        self.t0 + self.duration
    }

    /// Position, velocity, acceleration at time t (clamped to the segment).
    pub fn eval(&self, t: f64) -> (Vector4<f64>, Vector4<f64>, Vector4<f64>) {
        let s = (t - self.t0).clamp(0.0, self.duration);
        let c = &self.c;
        let p = c[0] + (c[1] + (c[2] + (c[3] + (c[4] + c[5] * s) * s) * s) * s) * s;
        let v = c[1] + (c[2] * 2.0 + (c[3] * 3.0 + (c[4] * 4.0 + c[5] * 5.0 * s) * s) * s) * s;
        let a = c[2] * 2.0 + (c[3] * 6.0 + (c[4] * 12.0 + c[5] * 20.0 * s) * s) * s;
        (p, v, a)
    }

    pub fn knot_at(&self, t: f64) -> Knot {
        let (p, v, a) = self.eval(t);
        Knot { p, v, a }
    }

    pub fn reference(&self, t: f64) -> Reference {
        let (p, v, a) = self.eval(t);
        Reference { p: p.xyz(), v: v.xyz(), a: a.xyz(), yaw: p.w, yaw_rate: v.w }
    }
}

/// Contiguous quintic segments; before the first it holds the start, after the last the end.
#[derive(Clone, Debug)]
pub struct Piecewise {
    segments: Vec<Quintic>,
}

impl Piecewise {
    pub fn new(segments: Vec<Quintic>) -> Self {
        assert!(!segments.is_empty(), "a piecewise reference needs a segment");
        Piecewise { segments }
    }

    /// Rest-to-rest minimum-jerk moves through `points` (x, y, z, yaw), each move timed so its
    /// peak speed is `speed` (the minimum-jerk peak is 1.875 × mean), with `hold_s` at each point.
    pub fn through_points(points: &[Vector4<f64>], speed: f64, hold_s: f64) -> Self {
        let mut segs = Vec::new();
        let mut t = 0.0;
        for w in points.windows(2) {
            let k0 = Knot { p: w[0], ..Default::default() };
            let k1 = Knot { p: w[1], ..Default::default() };
            if hold_s > 0.0 {
                segs.push(Quintic::new(t, hold_s, &k0, &k0));
                t += hold_s;
            }
            let d = (w[1].xyz() - w[0].xyz()).norm();
            let dur = (1.875 * d / speed).max(0.5);
            segs.push(Quintic::new(t, dur, &k0, &k1));
            t += dur;
        }
        if segs.is_empty() {
            let k = Knot { p: points[0], ..Default::default() };
            segs.push(Quintic::new(0.0, 1.0, &k, &k));
        }
        Piecewise::new(segs)
    }

    pub fn duration(&self) -> f64 {
        self.segments.last().map_or(0.0, Quintic::end)
    }

    pub fn at(&self, t: f64) -> Reference {
        let i = self.segments.partition_point(|s| s.end() < t).min(self.segments.len() - 1);
        self.segments[i].reference(t)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// That a reference's velocity and acceleration are the derivatives of its position at t.
    pub(crate) fn numeric_check(f: impl Fn(f64) -> Reference, t: f64) {
        let h = 1e-4;
        let (a, b) = (f(t - h), f(t + h));
        let r = f(t);
        assert!(((b.p - a.p) / (2.0 * h) - r.v).norm() < 1e-5, "velocity at t={t}");
        assert!(((b.v - a.v) / (2.0 * h) - r.a).norm() < 1e-4, "acceleration at t={t}");
    }

    #[test]
    fn quintic_meets_its_boundary_conditions() {
        let k0 = Knot {
            p: Vector4::new(0.0, 1.0, 2.0, 0.0),
            v: Vector4::new(1.0, 0.0, 0.0, 0.1),
            a: Vector4::zeros(),
        };
        let k1 = Knot {
            p: Vector4::new(3.0, -1.0, 1.0, 1.0),
            v: Vector4::zeros(),
            a: Vector4::new(0.0, 1.0, 0.0, 0.0),
        };
        let q = Quintic::new(2.0, 3.0, &k0, &k1);
        let (s, e) = (q.knot_at(2.0), q.knot_at(5.0));
        assert!(
            (s.p - k0.p).norm() < 1e-12
                && (s.v - k0.v).norm() < 1e-12
                && (s.a - k0.a).norm() < 1e-12
        );
        assert!(
            (e.p - k1.p).norm() < 1e-9 && (e.v - k1.v).norm() < 1e-9 && (e.a - k1.a).norm() < 1e-9
        );
        numeric_check(|t| q.reference(t), 3.3);
    }

    #[test]
    fn waypoint_moves_respect_the_speed_limit() {
        let pts = [
            Vector4::new(0.0, 0.0, 1.0, 0.0),
            Vector4::new(2.0, 1.0, 1.5, 0.5),
            Vector4::new(-1.0, 0.0, 0.5, 0.0),
        ];
        let p = Piecewise::through_points(&pts, 1.2, 0.5);
        let mut vmax: f64 = 0.0;
        let mut t = 0.0;
        while t < p.duration() {
            vmax = vmax.max(p.at(t).v.norm());
            t += 0.01;
        }
        assert!(vmax <= 1.2 + 1e-9 && vmax > 1.1, "peak speed {vmax}");
        assert!((p.at(p.duration() + 5.0).p - pts[2].xyz()).norm() < 1e-9);
    }
}
