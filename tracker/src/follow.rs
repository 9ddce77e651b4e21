//! Vehicle control: what the follower sends to the UGV's base.

/// A planar velocity command for a differential or skid-steer base (ROS `cmd_vel`).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Twist {
    /// Forward speed, m/s.
    pub v_mps: f64,
    /// Yaw rate, rad/s (counter-clockwise positive).
    pub w_radps: f64,
}
