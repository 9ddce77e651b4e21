//! The sensor frames the tracker consumes, as the robot's drivers deliver them: an RGB image and a
//! depth image aligned to it (RealSense `aligned_depth_to_color`), the camera intrinsics, and a
//! LiDAR point cloud with per-point times (Livox `CustomMsg`). Every frame is stamped with sim
//! time in seconds; frames are named as in the paper (T_cam_lidar maps LiDAR points into the
//! camera's optical frame).
use nalgebra::{Isometry3, Point3, Vector2};

/// Pinhole intrinsics of the colour camera (OpenCV optical frame: x right, y down, z forward).
/// Defaults: the D435i at 640×480 as the authors calibrated it.
#[derive(
    Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(deny_unknown_fields, default)]
pub struct CameraIntrinsics {
    /// Image width, pixels (default 640).
    pub width: u32,
    /// Image height, pixels (default 480).
    pub height: u32,
    /// Focal length along u, pixels (default 607.505).
    pub fx: f64,
    /// Focal length along v, pixels (default 607.673).
    pub fy: f64,
    /// Principal point u, pixels (default 319.462).
    pub cx: f64,
    /// Principal point v, pixels (default 240.815).
    pub cy: f64,
}

impl Default for CameraIntrinsics {
    fn default() -> Self {
        CameraIntrinsics::D435I_640X480
    }
}

impl CameraIntrinsics {
    /// The D435i colour stream at 640×480 as the authors used it.
    pub const D435I_640X480: CameraIntrinsics = CameraIntrinsics {
        width: 640,
        height: 480,
        fx: 607.505,
        fy: 607.673,
        cx: 319.462,
        cy: 240.815,
    };

    /// Pixel coordinates (u right, v down) of a point in the camera frame; None behind the camera.
    pub fn project(&self, p_cam: &Point3<f64>) -> Option<Vector2<f64>> {
        (p_cam.z > 0.0).then(|| {
            Vector2::new(
                self.fx * p_cam.x / p_cam.z + self.cx,
                self.fy * p_cam.y / p_cam.z + self.cy,
            )
        })
    }

    /// Whether a point in the camera frame falls inside the image.
    pub fn sees(&self, p_cam: &Point3<f64>) -> bool {
        self.project(p_cam).is_some_and(|uv| {
            uv.x >= 0.0 && uv.y >= 0.0 && uv.x < self.width as f64 && uv.y < self.height as f64
        })
    }

    /// The point at depth z (m) seen at pixel (u, v).
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }
}

/// 8-bit RGB, row-major, 3 bytes a pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct ColorImage {
    pub stamp_s: f64,
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

/// Depth aligned to the colour image: z16 millimetres along the optical axis, 0 = no data.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    pub stamp_s: f64,
    pub width: u32,
    pub height: u32,
    pub depth_mm: Vec<u16>,
}

impl DepthImage {
    pub fn at(&self, u: u32, v: u32) -> u16 {
        self.depth_mm[(v * self.width + u) as usize]
    }
}

/// The Livox Avia's blind zone, m: no return comes from nearer (its datasheet).
pub const AVIA_BLIND_ZONE_M: f64 = 1.0;

/// One LiDAR return, in the sensor frame at the time the point was measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarPoint {
    pub p: Point3<f32>,
    /// Seconds after the frame's stamp.
    pub offset_s: f32,
    /// Livox convention: 0–150 diffuse reflectivity in percent.
    pub intensity: u8,
}

/// A LiDAR frame: the points measured in [stamp_s, stamp_s + duration_s).
#[derive(Clone, Debug, PartialEq)]
pub struct PointCloud {
    pub stamp_s: f64,
    pub duration_s: f64,
    pub points: Vec<LidarPoint>,
}

/// A rigid transform with its frames in its name, e.g. `T_cam_lidar`: x_cam = T · x_lidar.
pub type RigidTransform = Isometry3<f64>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_and_back_projection_invert() {
        let k = CameraIntrinsics::D435I_640X480;
        let p = Point3::new(0.3, -0.2, 2.5);
        let uv = k.project(&p).unwrap();
        assert!((uv.x - (607.505 * 0.12 + 319.462)).abs() < 1e-9);
        let q = k.back_project(uv.x, uv.y, 2.5);
        assert!((q - p).norm() < 1e-12);
        assert!(k.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }
}
