//! ROS messages into the tracker's sensor frames: poses, the /tf_static tree's extrinsic, point
//! clouds with their points' times, depth and colour images.
use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use tracker::sensors::{ColorImage, DepthImage, LidarPoint, PointCloud, RigidTransform};
use tracker::stamp::to_s;

use crate::ros2;

pub(super) fn iso(p: &ros2::Pose) -> Isometry3<f64> {
    let (t, q) = (p.position, p.orientation);
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_unchecked(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

/// T_cam_lidar from /tf_static: the direct transform when one frame is the other's parent, else
/// through their common ancestor.
pub(super) fn extrinsic(
    edges: &HashMap<String, (String, Isometry3<f64>)>,
    cam: &str,
    lidar: &str,
) -> Option<RigidTransform> {
    match (edges.get(lidar), edges.get(cam)) {
        (Some((parent, t)), _) if parent == cam => return Some(*t),
        (_, Some((parent, t))) if parent == lidar => return Some(t.inverse()),
        _ => {}
    }
    let to_root = |frame: &str| {
        let (mut f, mut t) = (frame.to_string(), Isometry3::identity());
        // A cycle in a broken tree ends the walk after as many steps as there are edges.
        for _ in 0..=edges.len() {
            let Some((parent, e)) = edges.get(&f) else { break };
            t = e * t;
            f = parent.clone();
        }
        (f, t)
    };
    let ((root_c, t_c), (root_l, t_l)) = (to_root(cam), to_root(lidar));
    (root_c == root_l && (edges.contains_key(cam) || edges.contains_key(lidar)))
        .then(|| t_c.inverse() * t_l)
}

/// A LiDAR frame from a PointCloud2 with x, y, z (float32) and, if present, intensity (float32)
/// and each point's absolute time in ns (float64 `timestamp`, the Livox driver's layout).
pub(super) fn cloud(m: &ros2::PointCloud2, duration_s: f64) -> Result<PointCloud, String> {
    if m.is_bigendian {
        return Err("big-endian points are not supported".into());
    }
    let field = |name: &str, datatype: u8| {
        m.fields
            .iter()
            .find(|f| f.name == name && f.datatype == datatype)
            .map(|f| f.offset as usize)
    };
    let (Some(x), Some(y), Some(z)) =
        (field("x", ros2::FLOAT32), field("y", ros2::FLOAT32), field("z", ros2::FLOAT32))
    else {
        return Err("expected float32 fields x, y and z".into());
    };
    let (intensity, time) = (field("intensity", ros2::FLOAT32), field("timestamp", ros2::FLOAT64));
    let (step, n) = (m.point_step as usize, (m.width * m.height) as usize);
    let widest =
        [Some(x + 4), Some(y + 4), Some(z + 4), intensity.map(|o| o + 4), time.map(|o| o + 8)]
            .into_iter()
            .flatten()
            .max()
            .unwrap_or(0);
    if widest > step || m.data.len() < n * step {
        return Err(format!(
            "{n} points of {step} bytes need {} bytes; the message has {}",
            n * step,
            m.data.len()
        ));
    }
    let base_ns = m.header.stamp.ns();
    let f32_at = |p: &[u8], o: usize| f32::from_le_bytes(p[o..o + 4].try_into().expect("4 bytes"));
    let points = m.data.chunks_exact(step).take(n).map(|p| LidarPoint {
        p: Point3::new(f32_at(p, x), f32_at(p, y), f32_at(p, z)),
        offset_s: time.map_or(0.0, |o| {
            ((f64::from_le_bytes(p[o..o + 8].try_into().expect("8 bytes")) - base_ns as f64) / 1e9)
                as f32
        }),
        intensity: intensity.map_or(0, |o| f32_at(p, o).clamp(0.0, 255.0) as u8),
    });
    Ok(PointCloud {
        stamp_s: to_s(base_ns),
        duration_s,
        points: points.filter(|q| q.p.coords.iter().all(|v| v.is_finite())).collect(),
    })
}

pub(super) fn depth_image(m: &ros2::Image) -> Result<DepthImage, String> {
    let n = (m.width * m.height) as usize;
    let depth_mm: Vec<u16> = match m.encoding.as_str() {
        "16UC1" | "mono16" if m.data.len() >= n * 2 => {
            m.data.chunks_exact(2).take(n).map(|b| u16::from_le_bytes([b[0], b[1]])).collect()
        }
        "32FC1" if m.data.len() >= n * 4 => m
            .data
            .chunks_exact(4)
            .take(n)
            .map(|b| {
                (f32::from_le_bytes(b.try_into().expect("4 bytes")) * 1000.0).clamp(0.0, 65535.0)
                    as u16
            })
            .collect(),
        e => {
            return Err(format!(
                "expected a 16UC1 (mm) or 32FC1 (m) depth image of {}x{}; found {e} with {} bytes",
                m.width,
                m.height,
                m.data.len()
            ));
        }
    };
    Ok(DepthImage {
        stamp_s: to_s(m.header.stamp.ns()),
        width: m.width,
        height: m.height,
        depth_mm,
    })
}

pub(super) fn color_image(m: &ros2::Image) -> Result<ColorImage, String> {
    let n = (m.width * m.height) as usize;
    let rgb = match m.encoding.as_str() {
        "rgb8" if m.data.len() >= n * 3 => m.data[..n * 3].to_vec(),
        "bgr8" if m.data.len() >= n * 3 => {
            m.data[..n * 3].chunks_exact(3).flat_map(|c| [c[2], c[1], c[0]]).collect()
        }
        e => {
            return Err(format!(
                "expected an rgb8 or bgr8 image of {}x{}; found {e} with {} bytes",
                m.width,
                m.height,
                m.data.len()
            ));
        }
    };
    Ok(ColorImage { stamp_s: to_s(m.header.stamp.ns()), width: m.width, height: m.height, rgb })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_extrinsic_comes_from_tf_static_directly_or_through_a_common_parent() {
        let t_cl = Isometry3::from_parts(
            Translation3::new(0.1, -0.02, 0.03),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
        );
        let direct = HashMap::from([("lidar".to_string(), ("cam".to_string(), t_cl))]);
        assert_eq!(extrinsic(&direct, "cam", "lidar"), Some(t_cl));
        assert_eq!(extrinsic(&direct, "lidar", "cam"), Some(t_cl.inverse()));
        let base_cam = Isometry3::from_parts(
            Translation3::new(0.2, 0.0, 0.5),
            UnitQuaternion::from_euler_angles(-1.57, 0.0, -1.57),
        );
        let tree = HashMap::from([
            ("cam".to_string(), ("base_link".to_string(), base_cam)),
            ("lidar".to_string(), ("base_link".to_string(), base_cam * t_cl)),
        ]);
        let t = extrinsic(&tree, "cam", "lidar").unwrap();
        assert!(
            (t.translation.vector - t_cl.translation.vector).norm() < 1e-12
                && t.rotation.angle_to(&t_cl.rotation) < 1e-12
        );
        assert_eq!(extrinsic(&tree, "cam", "radar"), None);
    }
}
