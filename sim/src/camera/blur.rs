//! Motion blur over the colour sensor's exposure: each pixel's surface point moves across the image
//! as the camera moves and, on the drone, as the drone flies and turns. The scene's pixels are
//! averaged along their own image motion (the camera's ego-motion); the drone's are smeared along
//! theirs over what lies behind, which shows through in proportion to the time the drone is
//! elsewhere. An approximation of rendering sub-frames over the exposure at the cost of one frame:
//! the background hidden behind the drone at mid-exposure is taken from along the scene's motion.
use nalgebra::{Isometry3, Point3, Vector3};
use tracker::sensors::CameraIntrinsics;

use crate::world::RigidState;

/// How the camera and the drone move during the exposure (world frame).
pub struct Motion {
    pub camera_v: Vector3<f64>,
    pub camera_w: Vector3<f64>,
    pub drone: RigidState,
    /// Points within this of the drone's centre move with it, m.
    pub drone_radius_m: f64,
}

/// Blurs the RGB image `rgb` (camera z `z_m`, 0: sky) over `exposure_s`.
pub fn blur(
    rgb: &mut [u8],
    z_m: &[f32],
    k: &CameraIntrinsics,
    t_world_cam: &Isometry3<f64>,
    motion: &Motion,
    exposure_s: f64,
) {
    let (w, h) = (k.width as usize, k.height as usize);
    let cam_from_world = t_world_cam.inverse();
    let eye = t_world_cam.translation.vector;
    let w_drone = motion.drone.q_world_body * motion.drone.w_body;
    // Image motion over the exposure per pixel, and whether the pixel is on the drone.
    let mut flow = vec![(0.0f32, 0.0f32, false); w * h];
    for v in 0..h {
        for u in 0..w {
            let z = match z_m[v * w + u] as f64 {
                z if z > 0.0 => z,
                _ => 1e3, // sky: far, moved by the camera's turning only
            };
            let p_cam = Point3::new((u as f64 - k.cx) / k.fx * z, (v as f64 - k.cy) / k.fy * z, z);
            let p = t_world_cam * p_cam;
            let rel = p.coords - motion.drone.p_world;
            let on_drone = z_m[v * w + u] > 0.0 && rel.norm() < motion.drone_radius_m;
            let v_point = if on_drone {
                motion.drone.v_world + w_drone.cross(&rel)
            } else {
                Vector3::zeros()
            };
            let v_rel = cam_from_world.rotation
                * (v_point - motion.camera_v - motion.camera_w.cross(&(p.coords - eye)));
            let du = k.fx * (v_rel.x * z - p_cam.x * v_rel.z) / (z * z) * exposure_s;
            let dv = k.fy * (v_rel.y * z - p_cam.y * v_rel.z) / (z * z) * exposure_s;
            flow[v * w + u] = (du as f32, dv as f32, on_drone);
        }
    }
    let sharp = rgb.to_vec();
    let at = |x: f32, y: f32| -> Option<usize> {
        let (xi, yi) = (x.round() as i64, y.round() as i64);
        (xi >= 0 && yi >= 0 && xi < w as i64 && yi < h as i64)
            .then(|| yi as usize * w + xi as usize)
    };
    let taps = |du: f32, dv: f32| (du.hypot(dv).ceil() as usize + 1).min(33);
    // The scene: averaged along its own motion, drone pixels left out.
    let mut background = vec![[0f32; 3]; w * h];
    for i in 0..w * h {
        let (du, dv, _) = flow[i];
        let (x, y) = ((i % w) as f32, (i / w) as f32);
        let n = taps(du, dv);
        let (mut sum, mut count) = ([0f32; 3], 0.0);
        for s in 0..n {
            let f = if n == 1 { 0.0 } else { s as f32 / (n - 1) as f32 - 0.5 };
            if let Some(j) = at(x + f * du, y + f * dv).filter(|&j| !flow[j].2) {
                for c in 0..3 {
                    sum[c] += sharp[j * 3 + c] as f32;
                }
                count += 1.0;
            }
        }
        background[i] = if count > 0.0 { sum.map(|s| s / count) } else { [f32::NAN; 3] };
    }
    // The drone: each of its pixels spread along its motion, weighted by the time it spends there.
    let mut drone = vec![([0f32; 3], 0f32); w * h];
    for i in (0..w * h).filter(|&i| flow[i].2) {
        let (du, dv, _) = flow[i];
        let (x, y) = ((i % w) as f32, (i / w) as f32);
        let n = taps(du, dv);
        for s in 0..n {
            let f = if n == 1 { 0.0 } else { s as f32 / (n - 1) as f32 - 0.5 };
            if let Some(j) = at(x + f * du, y + f * dv) {
                for c in 0..3 {
                    drone[j].0[c] += sharp[i * 3 + c] as f32 / n as f32;
                }
                drone[j].1 += 1.0 / n as f32;
            }
        }
    }
    for i in 0..w * h {
        let (acc, cover) = drone[i];
        let alpha = cover.min(1.0);
        let behind = match background[i] {
            b if !b[0].is_nan() => b,
            // No scene along this pixel's motion (deep inside the drone): keep the sharp pixel.
            _ => [0, 1, 2].map(|c| sharp[i * 3 + c] as f32),
        };
        for c in 0..3 {
            let front = if cover > 0.0 { acc[c] / cover } else { 0.0 };
            rgb[i * 3 + c] =
                (alpha * front + (1.0 - alpha) * behind[c]).round().clamp(0.0, 255.0) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    /// A white 20 px square 2 m out (the "drone", centred on the optical axis) before a black
    /// wall 6 m out, 200 × 100 pixels, f = 400.
    fn square() -> (Vec<u8>, Vec<f32>, CameraIntrinsics) {
        let k =
            CameraIntrinsics { width: 200, height: 100, fx: 400.0, fy: 400.0, cx: 99.5, cy: 49.5 };
        let (mut rgb, mut z) = (vec![0u8; 200 * 100 * 3], vec![6.0f32; 200 * 100]);
        for v in 40..60 {
            for u in 90..110 {
                rgb[(v * 200 + u) * 3..][..3].copy_from_slice(&[255, 255, 255]);
                z[v * 200 + u] = 2.0;
            }
        }
        (rgb, z, k)
    }

    fn drone(v: Vector3<f64>) -> RigidState {
        RigidState {
            p_world: Vector3::new(0.0, 0.0, 2.0),
            q_world_body: UnitQuaternion::identity(),
            v_world: v,
            w_body: Vector3::zeros(),
        }
    }

    /// Columns of row 50 brighter than `level`.
    fn lit(rgb: &[u8], level: u8) -> Vec<usize> {
        (0..200).filter(|&u| rgb[(50 * 200 + u) * 3] > level).collect()
    }

    #[test]
    fn a_moving_drone_smears_by_its_image_motion_and_a_still_one_stays_sharp() {
        let (sharp, z, k) = square();
        // The camera frame is the world frame; the drone moves 2 m/s along x: 400·2·0.02/2 = 8 px.
        let at_rest = Isometry3::identity();
        let mut rgb = sharp.clone();
        blur(
            &mut rgb,
            &z,
            &k,
            &at_rest,
            &Motion {
                camera_v: Vector3::zeros(),
                camera_w: Vector3::zeros(),
                drone: drone(Vector3::new(2.0, 0.0, 0.0)),
                drone_radius_m: 0.3,
            },
            0.02,
        );
        let touched = lit(&rgb, 0);
        assert_eq!((touched[0], *touched.last().unwrap()), (86, 113), "smeared 4 px each way");
        assert!(
            rgb[(50 * 200 + 86) * 3] < 60 && rgb[(50 * 200 + 100) * 3] == 255,
            "the smear fades at its ends, the middle stays covered"
        );
        let mut still = sharp.clone();
        blur(
            &mut still,
            &z,
            &k,
            &at_rest,
            &Motion {
                camera_v: Vector3::zeros(),
                camera_w: Vector3::zeros(),
                drone: drone(Vector3::zeros()),
                drone_radius_m: 0.3,
            },
            0.02,
        );
        assert_eq!(still, sharp);
    }

    #[test]
    fn a_turning_camera_blurs_the_whole_view() {
        let (sharp, z, k) = square();
        let mut rgb = sharp.clone();
        // Turning 1 rad/s about the vertical (the optical y axis) for 20 ms: 400·0.02 = 8 px.
        blur(
            &mut rgb,
            &z,
            &k,
            &Isometry3::identity(),
            &Motion {
                camera_v: Vector3::zeros(),
                camera_w: Vector3::new(0.0, 1.0, 0.0),
                drone: drone(Vector3::zeros()),
                drone_radius_m: 0.0,
            },
            0.02,
        );
        let touched = lit(&rgb, 0);
        assert_eq!(*touched.last().unwrap() - touched[0], 19 + 8, "{touched:?}");
    }
}
