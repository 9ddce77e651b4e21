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

#[derive(Clone, Debug)]
pub struct Handheld {
    pub path: Piecewise,
    pub aim: Aim,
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
        Handheld { path, aim, yaw: 0.0, pitch: 0.0, started: false }
    }

    /// The head's pose at time t, given where the drone is now.
    pub fn pose(
        &mut self,
        t: f64,
        dt: f64,
        p_drone: &Vector3<f64>,
    ) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let p = self.path.at(t).p;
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
