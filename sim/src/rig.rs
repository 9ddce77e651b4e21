//! Where the sensor head (D435i above Avia) is: on the Scout-mini's mast, or carried by hand along
//! a scripted path as in the paper's indoor test, where the operator kept the drone in view.
use nalgebra::{UnitQuaternion, Vector3, Vector4};
use tracker::follow::wrap;

use crate::uav::spline::Piecewise;

/// Where the sensor head rides: the scenario's `[rig]`, tagged by `kind` (default: on the UGV).
#[derive(Debug, Clone, serde::Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Rig {
    /// On the Scout-mini's mast, as on the robot.
    // A variant without fields, not a unit one: serde lets any key past a unit variant.
    Ugv {},
    /// Carried by hand along a path (the authors' indoor experiment), aimed at the drone or fixed.
    Handheld(HandheldSpec),
}

impl Default for Rig {
    fn default() -> Self {
        Rig::Ugv {}
    }
}

#[derive(Debug, Clone, Copy, serde::Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum AimKind {
    /// Kept on the drone with a first-order lag.
    Drone,
    /// A fixed heading and pitch.
    Fixed,
}

/// The hand-held head's path and aim: `[rig]` with `kind = "handheld"`.
#[derive(Debug, Clone, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HandheldSpec {
    /// [[x, y, z], ...], m; one point: held still.
    pub path: Vec<[f64; 3]>,
    /// Walking speed, m/s.
    pub speed_mps: f64,
    /// Pause at each point of the path, s (default 0).
    #[serde(default)]
    pub hold_s: f64,
    pub aim: AimKind,
    /// The aim's lag behind the drone, s (default 0.3).
    #[serde(default = "default_lag")]
    pub lag_s: f64,
    /// The fixed aim's heading, degrees (default 0).
    #[serde(default)]
    pub yaw_deg: f64,
    /// The fixed aim's pitch, degrees up (default 0).
    #[serde(default)]
    pub pitch_deg: f64,
    /// `[rig.follow]`: the holder walks after the drone, from the path's one point, instead of
    /// along the path.
    pub follow: Option<FollowSpec>,
}

/// A holder who walks after the drone to keep it at a distance, as the authors' operator
/// "manually tracked the flying UAV": toward the point `standoff_m` short of the drone
/// (horizontally), at most at the walking speed, with the aim's lag, inside `area`; the holder
/// stops short of anything in the way rather than walk through it.
#[derive(Debug, Clone, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FollowSpec {
    /// The horizontal distance kept to the drone, m.
    pub standoff_m: f64,
    /// Where the holder can walk: [x_min, y_min, x_max, y_max], m.
    pub area: [f64; 4],
}

fn default_lag() -> f64 {
    0.3
}

#[derive(Clone, Debug)]
pub enum Aim {
    /// Fixed heading and pitch (radians; pitch up positive).
    Fixed { yaw: f64, pitch: f64 },
    /// Turn toward the drone like a person would, lagging by a first-order time constant.
    Drone { lag_s: f64 },
}

/// Whether a holder can step from the first point to the second.
pub type Clear<'a> = &'a dyn Fn(&Vector3<f64>, &Vector3<f64>) -> bool;

/// A holder walking after the drone: the spec, the pace and where the holder is now.
#[derive(Clone, Debug)]
struct Walker {
    spec: FollowSpec,
    speed_mps: f64,
    lag_s: f64,
    p: Vector3<f64>,
}

impl Walker {
    /// One step of `dt` toward the standoff, taken where `clear` says nothing is in the way.
    fn step(&mut self, dt: f64, p_drone: &Vector3<f64>, clear: Clear) -> Vector3<f64> {
        let (f, p) = (&self.spec, self.p);
        let d = (p_drone - p).xy();
        let goal = if d.norm() > 1e-9 { d - d.normalize() * f.standoff_m } else { d };
        let mut v = goal / self.lag_s;
        if v.norm() > self.speed_mps {
            v *= self.speed_mps / v.norm();
        }
        let mut next = p;
        next.x = (p.x + v.x * dt).clamp(f.area[0], f.area[2]);
        next.y = (p.y + v.y * dt).clamp(f.area[1], f.area[3]);
        if clear(&p, &next) {
            self.p = next;
        }
        self.p
    }
}

#[derive(Clone, Debug)]
pub struct Handheld {
    pub path: Piecewise,
    pub aim: Aim,
    /// When the holder follows the drone instead of walking the path.
    walker: Option<Walker>,
    yaw: f64,
    pitch: f64,
    started: bool,
}

impl Handheld {
    pub fn new(spec: &HandheldSpec) -> Self {
        let pts: Vec<Vector4<f64>> =
            spec.path.iter().map(|p| Vector4::new(p[0], p[1], p[2], 0.0)).collect();
        let path = if pts.len() == 1 {
            Piecewise::through_points(&[pts[0], pts[0]], 1.0, 0.0)
        } else {
            Piecewise::through_points(&pts, spec.speed_mps, spec.hold_s)
        };
        let aim = match spec.aim {
            AimKind::Drone => Aim::Drone { lag_s: spec.lag_s },
            AimKind::Fixed => {
                Aim::Fixed { yaw: spec.yaw_deg.to_radians(), pitch: spec.pitch_deg.to_radians() }
            }
        };
        let walker = spec.follow.clone().map(|f| Walker {
            spec: f,
            speed_mps: spec.speed_mps,
            lag_s: spec.lag_s,
            p: Vector3::from(spec.path[0]),
        });
        Handheld { path, aim, walker, yaw: 0.0, pitch: 0.0, started: false }
    }

    /// The head's pose at time t, given where the drone is now and what stands in a walking
    /// holder's way.
    pub fn pose(
        &mut self,
        t: f64,
        dt: f64,
        p_drone: &Vector3<f64>,
        clear: Clear,
    ) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let p = match self.walker.as_mut() {
            Some(w) => w.step(dt, p_drone, clear),
            None => self.path.at(t).p,
        };
        let (yaw, pitch) = match self.aim {
            Aim::Fixed { yaw, pitch } => (yaw, pitch),
            Aim::Drone { lag_s } => {
                let d = p_drone - p;
                let (yaw_t, pitch_t) = (d.y.atan2(d.x), d.z.atan2(d.xy().norm()));
                if !self.started {
                    (yaw_t, pitch_t)
                } else {
                    let k = (dt / lag_s).min(1.0);
                    (self.yaw + k * wrap(yaw_t - self.yaw), self.pitch + k * (pitch_t - self.pitch))
                }
            }
        };
        self.started = true;
        self.yaw = wrap(yaw);
        self.pitch = pitch;
        // Yaw about world z, then pitch about the head's y (positive y-rotation dips the nose).
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw)
            * UnitQuaternion::from_euler_angles(0.0, -self.pitch, 0.0);
        (p, q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn follower(standoff_m: f64) -> Handheld {
        Handheld::new(&HandheldSpec {
            path: vec![[-2.6, 0.0, 1.1]],
            speed_mps: 1.0,
            hold_s: 0.0,
            aim: AimKind::Drone,
            lag_s: 0.4,
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            follow: Some(FollowSpec { standoff_m, area: [-3.2, -3.2, 3.2, 3.2] }),
        })
    }

    #[test]
    fn the_holder_walks_to_the_standoff_and_no_faster_than_walking() {
        let mut h = follower(3.0);
        let (dt, drone) = (0.01, Vector3::new(2.0, 1.0, 0.8));
        let mut last = Vector3::new(-2.6, 0.0, 1.1);
        for i in 0..2000 {
            let (p, _) = h.pose(i as f64 * dt, dt, &drone, &|_, _| true);
            assert!((p - last).norm() <= 1.0 * dt + 1e-12, "faster than walking at step {i}");
            assert_eq!(p.z, 1.1);
            last = p;
        }
        assert!(((drone - last).xy().norm() - 3.0).abs() < 1e-3, "{last}");
    }

    #[test]
    fn the_holder_stays_in_the_area() {
        let mut h = follower(3.0);
        // The drone near the west wall: the point 3 m short of it lies outside the room.
        let drone = Vector3::new(-2.1, 0.0, 0.8);
        let mut p = Vector3::zeros();
        for i in 0..3000 {
            p = h.pose(i as f64 * 0.01, 0.01, &drone, &|_, _| true).0;
            assert!((-3.2..=3.2).contains(&p.x) && (-3.2..=3.2).contains(&p.y), "{p}");
        }
        assert_eq!(p.x, -3.2, "backed up to the wall");
    }

    #[test]
    fn the_holder_stops_short_of_what_is_in_the_way() {
        let mut h = follower(1.0);
        // A wall across x = 0: the drone beyond it.
        let clear = |_: &Vector3<f64>, b: &Vector3<f64>| b.x < -0.3;
        let mut p = Vector3::zeros();
        for i in 0..3000 {
            p = h.pose(i as f64 * 0.01, 0.01, &Vector3::new(3.0, 0.0, 0.8), &clear).0;
        }
        assert!(p.x < -0.3 && p.x > -0.32, "{p}");
    }
}
