//! Which of an image's gated boxes is the track's: the one whose centre lies nearest the
//! track's predicted bearing, by its Mahalanobis distance in the image (the prediction's
//! covariance projected through the camera, plus the box centre's own scatter), not the most
//! confident. A learned detector boxes a static thing of a drone's size and shape at 0.998 in
//! nearly every frame; taking only its most confident box, the paper's tracker never takes the
//! drone's 0.997 box beside it (measured in a procedural outdoor scene: locked 0 % of 38 s).
//! The boxes the track does not take go to the rivals (rivals.rs).
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Point3, Vector2};

use super::Fusion;
use crate::detect::BBox;
use crate::kalman::KalmanFilter;

/// The scatter of a box's centre about the drone's projected centre, 1σ in pixels: this share of
/// the box's larger side (the silhouette's centre moves with the view) and a floor.
const CENTRE_SHARE: f64 = 0.15;
const CENTRE_FLOOR_PX: f64 = 2.0;

impl Fusion {
    /// The index in `boxes` (of the image taken at `image_s`) of the track's box.
    pub(super) fn track_box(&self, kf: &KalmanFilter, boxes: &[BBox], image_s: f64) -> usize {
        (0..boxes.len())
            .min_by(|&a, &b| {
                let d = |i: usize| self.bearing_distance2(kf, &boxes[i], image_s);
                d(a).total_cmp(&d(b))
            })
            .unwrap_or(0)
    }

    /// The squared Mahalanobis distance of a box's centre from the track's prediction at the
    /// image's time, in pixels; infinite when the prediction is behind the camera.
    fn bearing_distance2(&self, kf: &KalmanFilter, b: &BBox, image_s: f64) -> f64 {
        // The mean back to the image's time by the velocity; the covariance as it is (it only
        // grows forward, so this is the wider of the two).
        let x = Point3::from(kf.position() + kf.velocity() * (image_s - self.last_stamp));
        let (p, rot) = match self.t_f_cam(image_s) {
            Some(pose) => {
                (pose.inverse() * x, pose.rotation.inverse().to_rotation_matrix().into_inner())
            }
            None => (x, Matrix3::identity()),
        };
        let Some(uv) = self.k.project(&p).filter(|_| p.z > 0.1) else { return f64::INFINITY };
        let (fx, fy, z) = (self.k.fx, self.k.fy, p.z);
        let j = Matrix2x3::new(fx / z, 0.0, -fx * p.x / (z * z), 0.0, fy / z, -fy * p.y / (z * z))
            * rot;
        let centre = (CENTRE_SHARE * b.width().max(b.height())).max(CENTRE_FLOOR_PX);
        let s =
            j * kf.position_covariance() * j.transpose() + Matrix2::identity() * (centre * centre);
        let (cu, cv) = b.center();
        let e = Vector2::new(cu - uv.x, cv - uv.y);
        s.try_inverse().map_or(f64::INFINITY, |si| e.dot(&(si * e)))
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::super::*;
    use crate::sensors::CameraIntrinsics;
    use nalgebra::Point3;

    /// With a track on the drone, the box at its bearing is the track's, however much more
    /// confident (first in the list) a box elsewhere is.
    #[test]
    fn the_track_takes_the_box_at_its_bearing_not_the_most_confident() {
        let k = CameraIntrinsics::D435I_640X480;
        let (drone, other) = (Point3::new(0.2, 0.0, 4.0), Point3::new(-0.9, 0.3, 2.5));
        let mut f = Fusion::new(immediate(), k, t_cam_lidar());
        f.on_box(box_around(&k, &drone), 0.0, None);
        f.on_lidar(&frame(0.0, Some(drone), 8));
        let kf = f.kf.clone().expect("a track");
        let boxes = [box_around(&k, &other), box_around(&k, &drone)];
        assert_eq!(f.track_box(&kf, &boxes, 0.01), 1);
        assert_eq!(f.track_box(&kf, &boxes[..1], 0.01), 0, "a lone box is the one weighed");
    }
}
