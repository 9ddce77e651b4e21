//! A seeded "pilot": smooth random manoeuvres inside a box under a speed limit, like a person
//! flying by hand in a motion-capture room. Legs are quintics through random via points with
//! non-zero pass-through velocities and occasional pauses; each leg is stretched until its peak
//! speed is within the limit.
use nalgebra::{Vector3, Vector4};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::spline::{Knot, Piecewise, Quintic};

/// The pilot's box and limits: the scenario's `[uav.flight]` with `kind = "pilot"`.
#[derive(Clone, Debug, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Pilot {
    /// The box the via points are drawn in, its lowest corner [x, y, z], m.
    pub box_min: [f64; 3],
    /// Its highest corner, m (at least 1 m above `box_min` on every axis).
    pub box_max: [f64; 3],
    /// The peak speed of any leg, m/s.
    pub max_speed_mps: f64,
    /// Largest yaw change per leg, degrees (default 60).
    #[serde(default = "default_yaw_step")]
    pub max_yaw_step_deg: f64,
}

fn default_yaw_step() -> f64 {
    60.0
}

fn peak_speed(q: &Quintic) -> f64 {
    (0..=40).map(|k| q.eval(q.t0 + q.duration * k as f64 / 40.0).1.xyz().norm()).fold(0.0, f64::max)
}

/// The pilot's flight from `start` (position, yaw) for at least `duration_s`, drawn from `seed`.
pub fn pilot(
    spec: &Pilot,
    start: Vector3<f64>,
    start_yaw: f64,
    duration_s: f64,
    seed: u64,
) -> Piecewise {
    let max_yaw_step = spec.max_yaw_step_deg.to_radians();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut uniform = |a: f64, b: f64| a + (b - a) * rng.random::<f64>();
    let vmax = spec.max_speed_mps;
    // Via points first, then velocities through them, then timing.
    let mut points = vec![Vector4::new(start.x, start.y, start.z, start_yaw)];
    let mut holds = vec![0.0];
    let mut durations = vec![];
    let mut total = 0.0;
    while total < duration_s + 2.0 {
        let prev = points[points.len() - 1];
        let target = loop {
            let p = Vector3::from_fn(|k, _| uniform(spec.box_min[k], spec.box_max[k]));
            if (p - prev.xyz()).norm() > 0.6 {
                break p;
            }
        };
        let yaw = prev.w + uniform(-max_yaw_step, max_yaw_step);
        let d = (target - prev.xyz()).norm();
        let dur = (1.875 * d / vmax) * uniform(1.0, 1.6);
        let hold = if uniform(0.0, 1.0) < 0.3 { uniform(0.5, 2.0) } else { 0.0 };
        points.push(Vector4::new(target.x, target.y, target.z, yaw));
        durations.push(dur);
        holds.push(hold);
        total += dur + hold;
    }
    let n = points.len();
    let mut knots: Vec<Knot> =
        points.iter().map(|p| Knot { p: *p, ..Default::default() }).collect();
    for i in 1..n - 1 {
        if holds[i] > 0.0 {
            continue; // stops here
        }
        let chord = (points[i + 1] - points[i - 1]) / (durations[i - 1] + durations[i]);
        let mut v = chord * 0.8;
        let s = v.xyz().norm();
        if s > 0.7 * vmax {
            v *= 0.7 * vmax / s;
        }
        knots[i].v = v;
    }
    let mut segs = Vec::new();
    let mut t = 0.0;
    for i in 0..n - 1 {
        if holds[i] > 0.0 {
            segs.push(Quintic::new(t, holds[i], &knots[i], &knots[i]));
            t += holds[i];
        }
        let mut dur = durations[i];
        let mut q = Quintic::new(t, dur, &knots[i], &knots[i + 1]);
        for _ in 0..20 {
            let peak = peak_speed(&q);
            if peak <= vmax {
                break;
            }
            dur *= peak / vmax * 1.02;
            q = Quintic::new(t, dur, &knots[i], &knots[i + 1]);
        }
        t += dur;
        segs.push(q);
    }
    Piecewise::new(segs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> Pilot {
        Pilot {
            box_min: [-2.0, -2.0, 0.5],
            box_max: [2.0, 2.0, 1.8],
            max_speed_mps: 1.0,
            max_yaw_step_deg: 1f64.to_degrees(),
        }
    }

    fn fly(seed: u64) -> Piecewise {
        pilot(&spec(), Vector3::new(0.0, 0.0, 1.0), 0.0, 60.0, seed)
    }

    #[test]
    fn stays_in_its_box_under_its_speed_limit_and_depends_on_the_seed() {
        let a = fly(1);
        let b = fly(2);
        assert!(a.duration() >= 60.0);
        let mut differs = false;
        let mut t = 0.0;
        while t < 60.0 {
            let r = a.at(t);
            assert!(r.v.norm() <= 1.0 + 1e-6, "speed {} at {t}", r.v.norm());
            // Pass-through velocities can overshoot the via points slightly.
            assert!(
                (0..3)
                    .all(|k| r.p[k] > spec().box_min[k] - 0.4 && r.p[k] < spec().box_max[k] + 0.4)
            );
            differs |= (r.p - b.at(t).p).norm() > 0.1;
            t += 0.05;
        }
        assert!(differs);
        assert_eq!(fly(1).at(17.3), a.at(17.3), "same seed, same flight");
    }
}
