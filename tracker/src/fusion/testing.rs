//! What the tracker's tests build their frames and boxes from.
use nalgebra::{Isometry3, Matrix3, Point3, UnitQuaternion, Vector3};

use super::FusionConfig;
use crate::detect::BBox;
use crate::sensors::{CameraIntrinsics, DepthImage, LidarPoint, PointCloud, RigidTransform};

/// The camera frame equals the LiDAR frame rotated as on the rig (LiDAR x → camera z).
pub fn t_cam_lidar() -> RigidTransform {
    Isometry3::from_parts(
        Default::default(),
        UnitQuaternion::from_matrix(&Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0)),
    )
}

/// A 20 ms LiDAR frame of points given in the camera frame.
pub fn cloud(stamp: f64, points_cam: impl IntoIterator<Item = Point3<f64>>) -> PointCloud {
    let inv = t_cam_lidar().inverse();
    let points = points_cam
        .into_iter()
        .map(|p| inv * p)
        .map(|q| LidarPoint {
            p: Point3::new(q.x as f32, q.y as f32, q.z as f32),
            offset_s: 0.0,
            intensity: 50,
        })
        .collect();
    PointCloud { stamp_s: stamp, duration_s: 0.02, points }
}

/// A LiDAR frame with `n` returns on a 10 cm blob around `p_cam` (given in the camera frame).
pub fn frame(stamp: f64, p_cam: Option<Point3<f64>>, n: usize) -> PointCloud {
    let blob = p_cam.into_iter().flat_map(|p| {
        (0..n)
            .map(move |i| i as f64 * 2.4)
            .map(move |a| p + Vector3::new(0.04 * a.cos(), 0.02 * a.sin(), 0.0))
    });
    cloud(stamp, blob)
}

/// The defaults, but a track reported from its first box (the rules tested here are not
/// about confirmation).
pub fn immediate() -> FusionConfig {
    FusionConfig { confirm_boxes: 1, ..Default::default() }
}

pub fn box_around(k: &CameraIntrinsics, p: &Point3<f64>) -> BBox {
    let uv = k.project(p).unwrap();
    BBox { u0: uv.x - 40.0, v0: uv.y - 12.0, u1: uv.x + 40.0, v1: uv.y + 12.0 }
}

/// A wall of returns 0.5 m behind a drone at 3 m, in the camera frame (z forward).
pub fn wall_behind(stamp: f64, drone: Option<Point3<f64>>) -> PointCloud {
    let mut c = cloud(
        stamp,
        (0..15).flat_map(|i| {
            (0..15).map(move |j| Point3::new(-0.35 + 0.05 * i as f64, -0.35 + 0.05 * j as f64, 3.5))
        }),
    );
    c.points.extend(frame(stamp, drone, 8).points);
    c
}

/// A depth image of a drone at `p` (camera frame) before a wall 4 m behind it: its box (as
/// `box_around` makes it) at the drone's depth, the rest at the wall's.
pub fn depth_of(k: &CameraIntrinsics, p: &Point3<f64>, stamp_s: f64) -> DepthImage {
    let b = box_around(k, p);
    let (drone, wall) = ((p.z * 1000.0).round() as u16, ((p.z + 4.0) * 1000.0).round() as u16);
    let depth_mm = (0..k.height)
        .flat_map(|v| (0..k.width).map(move |u| (u as f64, v as f64)))
        .map(|(u, v)| if u >= b.u0 && u <= b.u1 && v >= b.v0 && v <= b.v1 { drone } else { wall })
        .collect();
    DepthImage { stamp_s, width: k.width, height: k.height, depth_mm }
}
