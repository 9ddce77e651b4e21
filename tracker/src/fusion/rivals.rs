//! Rivals: the hypotheses the boxes the track does not take start (`boxes = "all"`). A learned
//! detector in a scene it was not trained in boxes a static thing of a drone's size (a stack of
//! boxes, a lamp, a strut) at 0.998 in nearly every frame; the drone's own box comes beside it.
//! Which one the track started on is chance; which one moves is not. So:
//! - every gated box the track does not take, with a measurement that could start a track (the
//!   strict criterion), updates the rival whose gate it falls in, or starts one (at most
//!   `MAX_RIVALS`; a rival no box has come to for `max_box_gap_s` is dropped). Rivals take
//!   boxes only, never clusters, and their boxes are judged by their own prediction for
//!   occlusion;
//! - a track or rival has *moved* once its estimate has been `still_m` from where it was, beyond
//!   twice its own 1σ;
//! - a track that starts while rivals are about, or where a thing that never moved was boxed,
//!   is contested: it is reported only once it has moved (confirmed as usual otherwise);
//! - a rival that has moved and has `confirm_boxes` boxes takes over a track that has never
//!   moved, or has been still for `YIELD_STILL_S`: the rival becomes the track, reported at
//!   once, and the old track a rival; where it never moved, its place is remembered as a
//!   thing's (`MAX_STILL_PLACES`, in the filter's frame), so a box there later does not start a
//!   reported track until it moves.
//!
//! In the camera frame (the paper's) the sensor's motion is every estimate's: there a UGV that
//! drives makes static things move, and only the association by bearing helps.
use nalgebra::{Point3, Vector3};

use super::measure::PendingBox;
use super::{Fusion, Source, Step};
use crate::kalman::KalmanFilter;

/// Rivals kept at once: a scene's few confident false boxes, and the drone's.
const MAX_RIVALS: usize = 4;
/// A moving rival takes over a track that has been still this long, s: longer than a drone
/// hovering in a gust stays within `still_m`, shorter than a false lock is worth keeping.
const YIELD_STILL_S: f64 = 1.0;
/// Places of things that never moved, remembered.
const MAX_STILL_PLACES: usize = 8;

/// Whether an estimate has moved: where it was when it last moved `still_m`, and when.
#[derive(Clone, Copy, Debug)]
pub(super) struct Motion {
    anchor: Vector3<f64>,
    since_s: f64,
    pub(super) moved: bool,
}

impl Motion {
    pub(super) fn new(p: Vector3<f64>, t: f64) -> Self {
        Motion { anchor: p, since_s: t, moved: false }
    }

    /// The filter's estimate at `t`: it has moved when it is `still_m` from the anchor beyond
    /// twice its own 1σ (a thing 6 m out measured by the depth image wanders by a 1σ of 0.15 m
    /// along the ray, and does not move).
    pub(super) fn observe(&mut self, kf: &KalmanFilter, t: f64, still_m: f64) {
        let p = kf.position();
        let sigma = kf.position_covariance().symmetric_eigenvalues().max().max(0.0).sqrt();
        if (p - self.anchor).norm() > still_m + 2.0 * sigma {
            *self = Motion { anchor: p, since_s: t, moved: true };
        }
    }

    /// Never moved, or not for `window_s`.
    fn still(&self, t: f64, window_s: f64) -> bool {
        !self.moved || t - self.since_s > window_s
    }
}

/// A hypothesis of boxes the track did not take.
#[derive(Clone)]
pub(super) struct Rival {
    kf: KalmanFilter,
    /// The time the filter is at.
    at_s: f64,
    boxes: u32,
    last_box_s: f64,
    motion: Motion,
}

impl Rival {
    /// Its estimate, as last updated.
    pub(super) fn position(&self) -> Vector3<f64> {
        self.kf.position()
    }

    /// Its filter predicted to `t`.
    fn predicted(&self, t: f64) -> KalmanFilter {
        let mut kf = self.kf.clone();
        kf.predict((t - self.at_s).max(0.0));
        kf
    }
}

impl Fusion {
    /// Whether a new track at `p` (filter frame) is contested: rivals about, or a thing that never
    /// moved was boxed there.
    pub(super) fn contested_at(&self, p: &Vector3<f64>) -> bool {
        let near = self.cfg.static_map.clear_m;
        !self.rivals.is_empty() || self.still_places.iter().any(|s| (s - p).norm() < near)
    }

    /// The rivals' boxes of this frame taken in (`points`: the frame's admissible returns, filter
    /// frame); rivals no box has come to for `max_box_gap_s` dropped.
    pub(super) fn step_rivals(&mut self, stamp_s: f64, points: &[Point3<f64>]) {
        for b in std::mem::take(&mut self.rival_boxes) {
            self.take_rival_box(&b, stamp_s, points);
        }
        let gap = self.cfg.max_box_gap_s;
        self.rivals.retain(|r| stamp_s - r.last_box_s <= gap);
    }

    fn take_rival_box(&mut self, b: &PendingBox, stamp_s: f64, points: &[Point3<f64>]) {
        let Some(t) =
            self.box_measurement(b, points, b.image_stamp_s, None).filter(|t| self.strict(&t.m))
        else {
            return;
        };
        // The track's own place (its box seen twice, or the track's second box): no rival.
        if self
            .kf
            .as_ref()
            .is_some_and(|kf| (t.z - kf.position()).norm() < self.cfg.static_map.clear_m)
        {
            return;
        }
        let nearest = self
            .rivals
            .iter()
            .enumerate()
            .map(|(i, r)| (i, r.predicted(stamp_s)))
            .filter(|(_, kf)| self.gated(kf, &t))
            .min_by(|a, b| a.1.mahalanobis2(&t.z, &t.r).total_cmp(&b.1.mahalanobis2(&t.z, &t.r)));
        match nearest {
            Some((i, mut kf)) => {
                if let Some(t) = self.unoccluded(t, b, &kf, b.image_stamp_s) {
                    kf.update(&t.z, &t.r);
                    let r = &mut self.rivals[i];
                    r.motion.observe(&kf, stamp_s, self.cfg.still_m);
                    (r.kf, r.at_s, r.last_box_s) = (kf, stamp_s, stamp_s);
                    r.boxes += 1;
                }
            }
            None if self.beyond_box(&t, b, points, b.image_stamp_s) => {}
            None => {
                if self.rivals.len() == MAX_RIVALS {
                    let oldest = (0..self.rivals.len())
                        .min_by(|&a, &b| {
                            self.rivals[a].last_box_s.total_cmp(&self.rivals[b].last_box_s)
                        })
                        .expect("rivals are kept");
                    self.rivals.swap_remove(oldest);
                }
                let kf = KalmanFilter::new(&t.z, self.cfg.noise, self.cfg.p0_pos, self.cfg.p0_vel);
                self.rivals.push(Rival {
                    kf,
                    at_s: stamp_s,
                    boxes: 1,
                    last_box_s: stamp_s,
                    motion: Motion::new(t.z, stamp_s),
                });
                self.contested |= !self.confirmed;
            }
        }
    }

    /// A rival that has moved and has its boxes takes over a track that has not moved (or there
    /// is none); the step that reports it, if one did.
    pub(super) fn yield_to_rival(&mut self, stamp_s: f64) -> Option<Step> {
        let track_still =
            self.kf.is_none() || self.motion.is_none_or(|m| m.still(stamp_s, YIELD_STILL_S));
        let due = |r: &Rival| {
            (r.motion.moved || self.cfg.still_m == 0.0)
                && r.boxes >= self.cfg.confirm_boxes
                && stamp_s - r.last_box_s <= self.cfg.max_box_gap_s
        };
        let i = self.rivals.iter().position(due).filter(|_| track_still)?;
        let rival = self.rivals.swap_remove(i);
        if let (Some(kf), Some(motion)) = (self.kf.take(), self.motion) {
            if !motion.moved {
                if self.still_places.len() == MAX_STILL_PLACES {
                    self.still_places.remove(0);
                }
                self.still_places.push(kf.position());
            }
            self.rivals.push(Rival {
                kf,
                at_s: self.last_stamp.min(stamp_s),
                boxes: self.boxes_taken,
                last_box_s: self.last_box_s,
                motion,
            });
        }
        self.kf = Some(rival.predicted(stamp_s));
        self.motion = Some(rival.motion);
        (self.boxes_taken, self.last_box_s) = (rival.boxes, rival.last_box_s);
        (self.confirmed, self.contested) = (true, false);
        self.failures = 0;
        self.cluster_offset = None;
        self.out_of_view_since = None;
        self.unseen_since = None;
        // A late box rolls back to the filter of its image's time: the old track's, no more.
        self.history.clear();
        Some(Step::Initialised(Source::Lidar))
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::super::*;
    use crate::sensors::CameraIntrinsics;
    use nalgebra::{Point3, Vector3};

    /// A static thing boxed more confidently than the drone, in every image from the first: the
    /// paper's one-best-box rule tracks the thing; with every box weighed, the drone, which
    /// moves, is locked within half a second and never lost to the thing.
    #[test]
    fn a_static_false_positive_more_confident_than_the_drone_does_not_block_the_lock() {
        let k = CameraIntrinsics::D435I_640X480;
        let thing = Point3::new(-0.6, 0.2, 2.5);
        let drone = |t: f64| Point3::new(0.3 + 0.8 * (t * 1.3).sin(), -0.1, 4.0 + 0.5 * t.cos());
        for (boxes, locks) in [(Boxes::All, true), (Boxes::MostConfident, false)] {
            let mut f = Fusion::new(FusionConfig { boxes, ..Default::default() }, k, t_cam_lidar());
            let (mut on_drone, mut on_thing) = (0, 0);
            for i in 0..250 {
                let t = 0.02 * i as f64;
                f.on_pose(t + 0.02, RigidTransform::identity());
                if i % 3 == 0 {
                    // The detector's list: the thing's box first, more confident.
                    f.on_boxes(&[box_around(&k, &thing), box_around(&k, &drone(t))], t, None);
                }
                let mut c = frame(t, Some(drone(t)), 8);
                c.points.extend(frame(t, Some(thing), 8).points);
                if let Some(p) = f.on_lidar(&c).p_cam {
                    let truth = drone(t + 0.02);
                    if (p - truth).norm() < 0.3 {
                        on_drone += 1;
                    } else if (p - thing).norm() < 0.3 {
                        on_thing += 1;
                    }
                }
            }
            if locks {
                assert_eq!(on_thing, 0, "never reported on the thing");
                assert!(on_drone >= 225, "locked on the drone {on_drone} frames of 250");
            } else {
                assert!(
                    on_thing > 200 && on_drone == 0,
                    "the paper's rule: {on_thing} on the thing"
                );
            }
        }
    }

    /// A rival never starts a reported track from a thing that never moves, however long it is
    /// boxed; a drone seen alone is locked as before.
    #[test]
    fn a_thing_that_never_moves_is_never_reported_once_a_drone_has_passed_it_by() {
        let k = CameraIntrinsics::D435I_640X480;
        let thing = Point3::new(-0.6, 0.2, 2.5);
        let drone = |t: f64| Point3::new(0.5 + 0.8 * t, 0.0, 4.0);
        let mut f = Fusion::new(FusionConfig::default(), k, t_cam_lidar());
        let mut reported_on_thing = 0;
        for i in 0..300 {
            let t = 0.02 * i as f64;
            f.on_pose(t + 0.02, RigidTransform::identity());
            // The drone flies out of the image after 2 s; the thing stays boxed.
            let drone_in_view = t < 2.0;
            if i % 3 == 0 {
                let mut boxes = vec![box_around(&k, &thing)];
                if drone_in_view {
                    boxes.push(box_around(&k, &drone(t)));
                }
                f.on_boxes(&boxes, t, None);
            }
            let mut c = frame(t, Some(thing), 8);
            if drone_in_view {
                c.points.extend(frame(t, Some(drone(t)), 8).points);
            }
            if f.on_lidar(&c).p_cam.is_some_and(|p| (p - thing).norm() < 0.3) {
                reported_on_thing += 1;
            }
        }
        assert_eq!(reported_on_thing, 0);
        assert!(f.still_places.iter().any(|p| (p - Vector3::new(-0.6, 0.2, 2.5)).norm() < 0.1));
    }
}
