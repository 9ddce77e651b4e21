//! The truth chain of a motion-capture room: how a tracker's world-frame error is logged there,
//! after the authors' own code (HKPolyU-UAV/GTA, commit 44ca683). Their tracker's estimate (in the
//! LiDAR frame) is carried to the world by the sensor rig's mocap pose
//! (`gta/src/visualization.cpp`: `body_to_world * obj_meas_body`, no hand–eye transform between
//! the rig's marker body and the LiDAR), and compared with the drone's mocap pose
//! (`/mavros/vision_pose/pose`, `gta/src/include/record.h`) paired by time (`ApproximateTime`).
//! So the log's "truth" is the drone's marker body origin, which Vicon Tracker places "more or less
//! arbitrary in the object" (ethz-asl/vicon_bridge README), and its estimate goes through the rig's
//! marker frame as if it were the LiDAR's; both poses come from a client sampling the mocap at its
//! `update_frequency` (100 Hz, `gta/src/log/vrpn.launch`) and stamping them on receipt
//! (`use_server_time: false`), a delay behind the sensors' stamps. Scoring only: the tracker
//! itself is given the rig's true pose.
use std::collections::VecDeque;

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// `[mocap]`: the truth chain's errors; all zero (the default) scores against the simulator's
/// own truth.
#[derive(Debug, Clone, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MocapSpec {
    /// The rig's marker body origin in the LiDAR frame (x forward, y left, z up), m.
    pub head_offset_m: [f64; 3],
    /// The rig's marker body axes against the LiDAR's: roll, pitch, yaw, degrees.
    pub head_rpy_deg: [f64; 3],
    /// The drone's marker body origin from its geometric centre, world axes, m (the drone keeps
    /// its heading in a replay).
    pub drone_offset_m: [f64; 3],
    /// The poses' delay behind the sensors' stamps, s.
    pub latency_s: f64,
    /// The mocap client's rate, Hz: each pose is the latest sample (default 100). Unused while
    /// the four keys above are zero: the chain is then off.
    pub rate_hz: f64,
}

impl Default for MocapSpec {
    fn default() -> Self {
        MocapSpec {
            head_offset_m: [0.0; 3],
            head_rpy_deg: [0.0; 3],
            drone_offset_m: [0.0; 3],
            latency_s: 0.0,
            rate_hz: 100.0,
        }
    }
}

impl MocapSpec {
    /// Every error zero: the simulator's truth, untouched.
    pub fn ideal(&self) -> bool {
        let zero = |v: &[f64]| v.iter().all(|&x| x == 0.0);
        zero(&self.head_offset_m)
            && zero(&self.head_rpy_deg)
            && zero(&self.drone_offset_m)
            && self.latency_s == 0.0
    }
}

/// The LiDAR's axes in the camera's optical frame: x forward ↦ z, y left ↦ −x, z up ↦ −y.
fn camera_from_lidar_axes() -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[
        Vector3::z(),
        -Vector3::x(),
        -Vector3::y(),
    ]))
}

/// One second of the camera's pose and the drone's centre, to sample the mocap in the past.
#[derive(Clone, Debug)]
pub struct Mocap {
    /// The marker frame taken for the LiDAR's, as a transform of camera-frame points.
    misread: Isometry3<f64>,
    drone_offset: Vector3<f64>,
    latency_s: f64,
    rate_hz: f64,
    history: VecDeque<(f64, Isometry3<f64>, Vector3<f64>)>,
}

impl Mocap {
    /// None when the spec is ideal.
    pub fn new(spec: &MocapSpec) -> Option<Mocap> {
        if spec.ideal() {
            return None;
        }
        let r = spec.head_rpy_deg.map(f64::to_radians);
        let t_lidar_marker = Isometry3::from_parts(
            Translation3::from(Vector3::from(spec.head_offset_m)),
            UnitQuaternion::from_euler_angles(r[0], r[1], r[2]),
        );
        let axes = Isometry3::from_parts(Translation3::identity(), camera_from_lidar_axes());
        Some(Mocap {
            misread: axes * t_lidar_marker * axes.inverse(),
            drone_offset: Vector3::from(spec.drone_offset_m),
            latency_s: spec.latency_s,
            rate_hz: spec.rate_hz,
            history: VecDeque::new(),
        })
    }

    /// The camera pose the log carries a camera-frame estimate to the world with, and the
    /// drone's position it is compared with, for the sensors' time t.
    pub fn observe(
        &mut self,
        t: f64,
        t_world_cam: &Isometry3<f64>,
        drone: &Vector3<f64>,
    ) -> (Isometry3<f64>, Vector3<f64>) {
        self.history.push_back((t, *t_world_cam, *drone));
        while self.history.len() > 2 && self.history[1].0 < t - self.latency_s - 1.0 {
            self.history.pop_front();
        }
        let at = ((t - self.latency_s) * self.rate_hz + 1e-9).floor() / self.rate_hz;
        let i = self.history.partition_point(|h| h.0 <= at);
        let (pose, p) = match (i.checked_sub(1).map(|j| &self.history[j]), self.history.get(i)) {
            (Some(a), Some(b)) => {
                let u = (at - a.0) / (b.0 - a.0);
                let q = a.1.rotation.slerp(&b.1.rotation, u);
                let tr = a.1.translation.vector.lerp(&b.1.translation.vector, u);
                (Isometry3::from_parts(Translation3::from(tr), q), a.2.lerp(&b.2, u))
            }
            (Some(a), None) => (a.1, a.2),
            (None, _) => (self.history[0].1, self.history[0].2),
        };
        (pose * self.misread, p + self.drone_offset)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn spec() -> MocapSpec {
        MocapSpec::default()
    }

    #[test]
    fn an_ideal_chain_is_none() {
        assert!(Mocap::new(&spec()).is_none());
        assert!(Mocap::new(&MocapSpec { rate_hz: 30.0, ..spec() }).is_none());
    }

    #[test]
    fn a_yaw_of_the_marker_frame_turns_the_estimate_about_the_lidars_up() {
        let mut m = Mocap::new(&MocapSpec { head_rpy_deg: [0.0, 0.0, 2.0], ..spec() }).unwrap();
        let (pose, _) = m.observe(0.0, &Isometry3::identity(), &Vector3::zeros());
        // 5 m ahead (camera z): 2° to the LiDAR's left is the camera's −x, level.
        let p = pose * Point3::new(0.0, 0.0, 5.0);
        assert!((p.x + 5.0 * 2f64.to_radians().sin()).abs() < 1e-9, "{p}");
        assert!(p.y.abs() < 1e-12);
    }

    #[test]
    fn the_poses_are_the_mocap_samples_a_latency_ago() {
        let mut m = Mocap::new(&MocapSpec { latency_s: 0.05, ..spec() }).unwrap();
        let mut got = Vector3::zeros();
        for k in 0..=50 {
            let t = k as f64 * 0.02;
            // The drone moves at 1 m/s along x.
            got = m.observe(t, &Isometry3::identity(), &Vector3::new(t, 0.0, 0.0)).1;
        }
        // At t = 1 s: the sample of 0.95 s.
        assert!((got.x - 0.95).abs() < 1e-9, "{got}");
    }
}
