//! The sensor's pose over time, as the platform's pose source gives it (VICON indoors, the
//! drifting LIO outdoors): the tracker looks a pose up at a measurement's own time, as a TF buffer
//! does on the robot, so that each LiDAR point and each box goes to the world from where the
//! sensor was when it was measured.
use std::collections::VecDeque;

use nalgebra::Translation3;

use crate::sensors::RigidTransform;

pub struct PoseBuffer {
    poses: VecDeque<(f64, RigidTransform)>,
    keep_s: f64,
}

impl PoseBuffer {
    /// Keeps the poses of the last `keep_s` seconds.
    pub fn new(keep_s: f64) -> Self {
        PoseBuffer { poses: VecDeque::new(), keep_s }
    }

    /// The pose at time t; times must not decrease (a repeated time replaces the pose).
    pub fn push(&mut self, t: f64, pose: RigidTransform) {
        if self.poses.back().is_some_and(|(last, _)| *last >= t) {
            self.poses.pop_back();
        }
        self.poses.push_back((t, pose));
        while self.poses.front().is_some_and(|(t0, _)| *t0 < t - self.keep_s)
            && self.poses.len() > 2
        {
            self.poses.pop_front();
        }
    }

    /// The pose at t, interpolated between its neighbours (linearly in translation, by slerp in
    /// rotation) and held beyond the ends; None before any pose.
    pub fn at(&self, t: f64) -> Option<RigidTransform> {
        let i = self.poses.partition_point(|(ti, _)| *ti <= t);
        match (i.checked_sub(1).and_then(|j| self.poses.get(j)), self.poses.get(i)) {
            (Some((t0, a)), Some((t1, b))) => {
                let u = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
                let p = a.translation.vector.lerp(&b.translation.vector, u);
                Some(RigidTransform::from_parts(
                    Translation3::from(p),
                    a.rotation.slerp(&b.rotation, u),
                ))
            }
            (Some((_, a)), None) => Some(*a),
            (None, Some((_, b))) => Some(*b),
            (None, None) => None,
        }
    }

    pub fn latest(&self) -> Option<RigidTransform> {
        self.poses.back().map(|(_, p)| *p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn poses_are_interpolated_between_and_held_beyond_the_ends() {
        let mut b = PoseBuffer::new(1.0);
        assert!(b.at(0.0).is_none());
        b.push(0.0, RigidTransform::identity());
        b.push(
            0.1,
            RigidTransform::from_parts(
                Translation3::new(1.0, 0.0, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2),
            ),
        );
        let mid = b.at(0.05).unwrap();
        assert!((mid.translation.vector - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
        assert!((mid.rotation.angle() - 0.1).abs() < 1e-12);
        assert_eq!(b.at(-1.0).unwrap(), RigidTransform::identity());
        assert!((b.at(5.0).unwrap().translation.vector.x - 1.0).abs() < 1e-12);
        for i in 2..100 {
            b.push(i as f64 * 0.1, RigidTransform::identity());
        }
        assert!(b.poses.len() <= 12, "old poses are dropped: {}", b.poses.len());
    }
}
