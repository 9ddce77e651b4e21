//! Occlusion: a box's bearing is the drone's even when something stands in front of it, but its
//! ROI's range then is the thing in front. Two rules, each against the track's prediction (so
//! neither can start a track: a box with no prediction to judge it by is taken whole, and a
//! rival's box is judged by the rival's own):
//! - the ROI's range nearer than the predicted range by more than `occlusion_sigmas` of their
//!   joint uncertainty along the ray (the prediction's and the source's R), and by more than
//!   the depth gap that parts a foreground from what is behind it (`roi.depth_gap_m`): the
//!   drone cannot have come that much nearer since the last measurement, so the range is an
//!   occluder's. Measured: the drone passing 7.5–8.5 m out behind a parked car
//!   (outdoor_field), the oracle's box taken whole put the estimate at 3.2 m for 11 % of the
//!   run, 3D RMSE 3.6 m;
//! - the box's larger side shorter than the airframe's smallest span (`roi.min_span_m`)
//!   projects at the predicted range: only part of the drone shows, and the ROI, a quarter of
//!   that box, may hold the thing that hides the rest.
//!
//! The bearing is then taken alone (R along the ray opened, across it the bearing's), and a
//! late box's range part is dropped. With no prediction to judge a box by, one more rule keeps a
//! track from starting (or a rival) on the occluder:
//! - the surface the ROI's range came from reaches past the box all round (roi.rs's
//!   `surface_beyond_box`: most of a band about the box at that depth): a drone is smaller than
//!   its box's surroundings, a car in front of it is not. Measured on scenes/ci/occluded.toml: a
//!   track lost behind the car started again on the car from the next box, 3 m in front of the
//!   drone, false-locked 14 % of the run.
use nalgebra::Point3;

use super::measure::{Part, PendingBox, Taken};
use super::{Fusion, Mode, matrix_form};
use crate::kalman::KalmanFilter;
use crate::roi::{Source, surface_beyond_box};

impl Fusion {
    /// The box's measurement as the track may take it: whole when nothing hides the drone, its
    /// bearing alone when something does, nothing when only its range was left to take.
    pub(super) fn unoccluded(
        &self,
        t: Taken,
        b: &PendingBox,
        kf: &KalmanFilter,
        view_s: f64,
    ) -> Option<Taken> {
        if !self.hidden(&t, b, kf, view_s) {
            return Some(t);
        }
        match b.part {
            Part::Range => None,
            _ => Some(self.take(t.m, view_s, Part::BearingAlone, None)),
        }
    }

    /// Whether the surface the range of `t` (from box `b`, the frame's `points` in the filter's
    /// frame, seen from the camera at `view_s`) came from reaches past the box all round.
    pub(super) fn beyond_box(
        &self,
        t: &Taken,
        b: &PendingBox,
        points: &[Point3<f64>],
        view_s: f64,
    ) -> bool {
        if !self.cfg.occlusion {
            return false;
        }
        let cam: Option<Vec<Point3<f64>>> =
            (self.cfg.mode != Mode::CameraOnly).then(|| match self.t_f_cam(view_s) {
                Some(pose) => {
                    let inv = matrix_form(&pose.inverse());
                    points.iter().map(|p| inv * p).collect()
                }
                None => points.to_vec(),
            });
        let z = t.m.p_cam.z;
        surface_beyond_box(&b.bbox, z, &self.cfg.roi, &self.k, cam.as_deref(), b.depth.as_ref())
    }

    /// Whether the range of `t` (from box `b`, seen from the camera at `view_s`) is something in
    /// front of the drone the filter `kf` predicts.
    fn hidden(&self, t: &Taken, b: &PendingBox, kf: &KalmanFilter, view_s: f64) -> bool {
        // A late box's bearing takes no range, but for the depth image's (of its instant).
        if !self.cfg.occlusion || (b.part == Part::Bearing && t.m.source != Source::DepthImage) {
            return false;
        }
        let eye = self.t_f_cam(view_s).map_or(nalgebra::Vector3::zeros(), |p| p.translation.vector);
        let to = kf.position() - eye;
        let predicted = to.norm();
        if predicted < 1e-6 {
            return false;
        }
        let ray = to / predicted;
        let airframe_px = self.cfg.roi.min_span_m * self.k.fx / predicted;
        if b.bbox.width().max(b.bbox.height()) < airframe_px {
            return true;
        }
        let range = ray.dot(&(t.z - eye));
        let sigma = ray.dot(&((kf.position_covariance() + t.r) * ray)).sqrt();
        predicted - range > (self.cfg.occlusion_sigmas * sigma).max(self.cfg.roi.depth_gap_m)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::super::*;
    use crate::sensors::CameraIntrinsics;
    use nalgebra::Point3;

    /// A track on a drone 5 m out; then its boxes' ROIs hold only a thing 1.5 m nearer (the
    /// drone behind it). The range stays the drone's; without the rule the track is pulled in
    /// (a gate wide enough to let it: the prediction's range grows uncertain while the drone
    /// hides, and the gate opens with it).
    #[test]
    fn a_nearer_depth_in_the_roi_does_not_pull_the_range() {
        let k = CameraIntrinsics::D435I_640X480;
        let drone = Point3::new(0.1, 0.0, 5.0);
        let occluder = Point3::new(0.1, 0.0, 3.5);
        for (occlusion, held) in [(true, true), (false, false)] {
            let cfg = FusionConfig {
                occlusion,
                gate: Gate::Distance { m2: 9.0 },
                look_radius_m: f64::INFINITY,
                max_unseen_s: f64::INFINITY,
                lost_sigma_m: f64::INFINITY,
                ..immediate()
            };
            let mut f = Fusion::new(cfg, k, t_cam_lidar());
            let mut last = None;
            for i in 0..40 {
                let t = 0.02 * i as f64;
                let hidden = i >= 20;
                if i % 3 == 0 {
                    f.on_box(box_around(&k, &drone), t, None);
                }
                let e = f.on_lidar(&frame(t, Some(if hidden { occluder } else { drone }), 8));
                last = e.p_cam;
            }
            let z = last.expect("tracked").z;
            assert_eq!((z - 5.0).abs() < 0.2, held, "occlusion {occlusion}: range {z:.2} m");
        }
    }

    /// A box much smaller than the airframe at the predicted range gives its bearing alone: its
    /// ROI's range (here the background 12 m out, seen past the part that shows) is not taken.
    #[test]
    fn a_box_smaller_than_the_airframe_gives_its_bearing_alone() {
        let k = CameraIntrinsics::D435I_640X480;
        let drone = Point3::new(0.0, 0.0, 4.0);
        for (occlusion, held) in [(true, true), (false, false)] {
            let cfg = FusionConfig {
                occlusion,
                gate: Gate::Distance { m2: 100.0 },
                look_radius_m: f64::INFINITY,
                ..immediate()
            };
            let mut f = Fusion::new(cfg, k, t_cam_lidar());
            f.on_box(box_around(&k, &drone), 0.0, None);
            f.on_lidar(&frame(0.0, Some(drone), 8));
            let uv = k.project(&drone).unwrap();
            // The airframe's 0.2 m at 4 m is 30 px: a 14 px box is a part of the drone.
            let part = crate::detect::BBox {
                u0: uv.x - 7.0,
                v0: uv.y - 4.0,
                u1: uv.x + 7.0,
                v1: uv.y + 4.0,
            };
            f.on_box(part, 0.02, None);
            let background = (0..49).map(|i| {
                Point3::new(0.01 * (i % 7) as f64 - 0.03, 0.01 * (i / 7) as f64 - 0.03, 12.0)
            });
            let e = f.on_lidar(&cloud(0.02, background));
            let z = e.p_cam.expect("tracked").z;
            assert_eq!((z - 4.0).abs() < 0.2, held, "occlusion {occlusion}: range {z:.2} m");
        }
    }
}
