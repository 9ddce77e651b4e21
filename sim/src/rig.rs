//! Where the sensor head (D435i above Avia) is: on the Scout-mini's mast, or carried by hand along
//! a scripted path as in the paper's indoor test, where the operator kept the drone in view.
use nalgebra::{UnitQuaternion, Vector3};
use tracker::follow::wrap;

use crate::uav::spline::Piecewise;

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
    pub fn new(path: Piecewise, aim: Aim) -> Self {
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
