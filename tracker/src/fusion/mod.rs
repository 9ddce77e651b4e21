//! Algorithm 1 of the paper, as a small state machine stepped on every LiDAR frame (50 Hz),
//! decoupled from the slower detector (≈16 Hz):
//! - Searching: a fresh gated box whose ROI yields a measurement (strict criterion: its depth from
//!   LiDAR, or from the depth image in camera-only mode) initialises the filter → Tracking.
//! - Tracking: predict to the frame's stamp; a fresh box refreshes the ROI measurement; without
//!   one, LiDAR points near the prediction are clustered and the nearest admissible cluster, if
//!   inside the gate, is the measurement; with none, the prediction is the output. More than
//!   `max_failures` frames in a row without a measurement → Searching again.
//!
//! The frame of the filter: the paper's is the camera's (`frame = "camera"`), so the sensor's own
//! motion is folded into the drone's. `frame = "world"` keeps the state in the frame of the
//! platform's pose source (`on_pose`): every LiDAR point goes to the world from the sensor's pose
//! at its own time (the frame is de-skewed in slices), a box from the camera's pose when its image
//! was taken (latency-aware) or now (the paper's timing), and the prediction no longer has to
//! absorb the sensor turning. A track is always started from the box seen from the camera's pose
//! at its image: from the pose now, a turning camera's ROI misses the drone's returns.
//!
//! Association, each rule because a wall behind a small drone otherwise wins:
//! - while tracking, only the returns within `look_radius_m` of the prediction are looked at
//!   (measured, clustered, counted into the static map): farther ones are outside the gate of
//!   any track that is kept, and they are most of a frame;
//! - the gate is the innovation's Mahalanobis distance under the filter's covariance and the
//!   source's R (χ², 3 degrees of freedom), so it is tight when the track is sure and opens when
//!   it is not; the authors' fixed squared distance stays as `gate = { kind = "distance" }`;
//! - a cluster wider than the airframe (`cluster_max_extent_m`) is a patch of wall, floor or
//!   foliage, never the drone; the measurement is then every admissible return within half that
//!   extent of the cluster, since the airframe's own returns fall apart into fragments whose
//!   centroids are off its centre;
//! - in the world frame, returns in the static map (voxels that returned points in earlier frames
//!   while the track was elsewhere, and in the last few seconds: static_map.rs) are the scene:
//!   they are neither clustered nor taken in an ROI;
//! - in the ROI the nearest compact group of depths is taken (roi.rs);
//! - a track no box has confirmed for `max_box_gap_s` is dropped: clusters alone hold a track on
//!   a post or a trunk for good, since the static map never learns what the track sits on;
//! - a track whose predicted 1σ passes `lost_sigma_m`, or whose prediction has been outside the
//!   camera's image for `max_out_of_view_s`, is dropped rather than reported where the drone
//!   might be (a drone that left the view);
//! - a track whose prediction, in view, has had no admissible LiDAR return near it for
//!   `max_unseen_s` is dropped: the beams pass through where it says the drone is;
//! - a box's ROI samples nearer than the depth at which the box would be narrower than any view of
//!   the airframe (`roi.min_span_m`) are something in front of the drone, and are passed over for
//!   the group behind them: taken, a cone between the UGV and the drone held the track for good,
//!   each box confirming it;
//! - a box's ROI depth at which the box would be wider than the airframe can be (`roi.max_span_m`)
//!   is the background seen past a drone the ROI missed, and is refused; so is a LiDAR depth
//!   behind the depth image's of the box's own instant (`roi.check_lidar_with_image`, roi.rs);
//! - a new track is tentative, filtered but not reported, until `confirm_boxes` boxes have been
//!   taken into it: one false box on a trunk starts a track the other rules drop only later.

mod associate;
mod config;
mod late;
mod measure;
mod occlusion;
mod rivals;
#[cfg(test)]
mod testing;

pub use config::{Boxes, Frame, FusionConfig, Gate, MeasurementNoise, Mode};

use std::collections::VecDeque;

use nalgebra::{IsometryMatrix3, Matrix3, Point3, Vector3};

use late::{ClusterOffset, HISTORY_S, Record};
use measure::{Part, PendingBox, Taken};
use rivals::{Motion, Rival};

use crate::detect::BBox;
use crate::kalman::KalmanFilter;
use crate::poses::PoseBuffer;
use crate::roi::{Measurement, Source};
use crate::sensors::{AVIA_BLIND_ZONE_M, CameraIntrinsics, DepthImage, PointCloud, RigidTransform};
use crate::static_map::StaticMap;

/// What a frame's step did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Step {
    /// No track, and nothing to start one from.
    Searching,
    /// A track started from a box (output from now on only with `confirm_boxes = 1`).
    Initialised(Source),
    /// A track not yet confirmed by `confirm_boxes` boxes: filtered, not output.
    Tentative,
    Updated(Source),
    /// Tracking without a measurement: the prediction is the output.
    Predicted,
    /// Too many frames without a measurement: back to searching.
    Lost,
}

impl Step {
    /// A short label: `searching`, `initialised-lidar`, `updated-cluster`, `predicted`, `lost`.
    pub fn label(&self) -> String {
        match self {
            Step::Searching => "searching".into(),
            Step::Initialised(s) => format!("initialised-{}", s.name()),
            Step::Tentative => "tentative".into(),
            Step::Updated(s) => format!("updated-{}", s.name()),
            Step::Predicted => "predicted".into(),
            Step::Lost => "lost".into(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub stamp_s: f64,
    /// In the camera's optical frame at the stamp; None while searching.
    pub p_cam: Option<Point3<f64>>,
    pub v_cam: Option<Vector3<f64>>,
    pub covariance: Option<Matrix3<f64>>,
    /// In the world frame of the pose source (world-frame filter only).
    pub p_world: Option<Point3<f64>>,
    pub step: Step,
    /// The measurement the filter took this frame, if any.
    pub measurement: Option<Measurement>,
}

impl Estimate {
    /// A track that awaits the box to confirm it: filtered, not output.
    pub fn tentative(&self) -> bool {
        self.p_cam.is_none() && matches!(self.step, Step::Initialised(_) | Step::Tentative)
    }
}

pub struct Fusion {
    pub cfg: FusionConfig,
    k: CameraIntrinsics,
    t_cam_lidar: RigidTransform,
    kf: Option<KalmanFilter>,
    last_stamp: f64,
    failures: u32,
    pub reinit_count: u32,
    pending: Option<PendingBox>,
    history: VecDeque<Record>,
    last_cluster: Vec<usize>,
    /// T_world_cam over time (world frame).
    poses: PoseBuffer,
    map: Option<StaticMap>,
    /// When a box last confirmed the track (its image's time when latency-aware).
    last_box_s: f64,
    /// Since when the track's prediction has been outside the camera's image.
    out_of_view_since: Option<f64>,
    /// Since when the prediction, in view, has had no LiDAR return near it.
    unseen_since: Option<f64>,
    /// Boxes taken into the track since it started.
    boxes_taken: u32,
    /// Latency-aware: how far a box's measurement lies from the cluster of the same instant
    /// across the ray, smoothed; added to the clusters between boxes (filter frame).
    cluster_offset: Option<ClusterOffset>,
    /// The LiDAR's blind zone, m: a drone nearer returns nothing.
    lidar_blind_m: f64,
    /// Whether the track has moved `still_m` (rivals.rs), and whether it is reported.
    motion: Option<Motion>,
    confirmed: bool,
    /// Whether rivals contested the track before it was confirmed: it must move to be.
    contested: bool,
    /// The hypotheses of the boxes the track did not take, and this frame's such boxes.
    rivals: Vec<Rival>,
    rival_boxes: Vec<PendingBox>,
    /// Where things that never moved were tracked (filter frame).
    still_places: Vec<Vector3<f64>>,
}

/// A LiDAR frame is de-skewed in this many slices of time, each with its own sensor pose.
const DESKEW_SLICES: usize = 8;

/// Whether `condition` has held for longer than `limit_s` at `t`; `since` keeps when it began.
fn held_for(since: &mut Option<f64>, condition: bool, t: f64, limit_s: f64) -> bool {
    *since = if condition { Some(since.unwrap_or(t)) } else { None };
    since.is_some_and(|t0| t - t0 > limit_s)
}

/// A rigid transform with its rotation as a matrix, for moving whole frames of points: a
/// matrix–vector product a point, where a quaternion rotation costs about twice that.
fn matrix_form(t: &RigidTransform) -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(t.translation, t.rotation.to_rotation_matrix())
}

impl Fusion {
    pub fn new(cfg: FusionConfig, k: CameraIntrinsics, t_cam_lidar: RigidTransform) -> Self {
        let map = (cfg.frame == Frame::World && cfg.static_map.enabled)
            .then(|| StaticMap::new(cfg.static_map.clone()));
        Fusion {
            cfg,
            k,
            t_cam_lidar,
            kf: None,
            last_stamp: f64::NEG_INFINITY,
            failures: 0,
            reinit_count: 0,
            pending: None,
            history: VecDeque::new(),
            last_cluster: Vec::new(),
            poses: PoseBuffer::new(2.0 * HISTORY_S),
            map,
            cluster_offset: None,
            last_box_s: f64::NEG_INFINITY,
            out_of_view_since: None,
            unseen_since: None,
            boxes_taken: 0,
            lidar_blind_m: AVIA_BLIND_ZONE_M,
            motion: None,
            confirmed: false,
            contested: false,
            rivals: Vec::new(),
            rival_boxes: Vec::new(),
            still_places: Vec::new(),
        }
    }

    /// The tracker for a LiDAR whose blind zone is not the Avia's.
    pub fn with_lidar_blind_zone(self, blind_m: f64) -> Self {
        Fusion { lidar_blind_m: blind_m, ..self }
    }

    /// The camera–LiDAR extrinsic the tracker was given.
    pub fn extrinsic(&self) -> RigidTransform {
        self.t_cam_lidar
    }

    pub fn tracking(&self) -> bool {
        self.kf.is_some()
    }

    /// The camera's pose in the world at time t (from the platform's pose source), for the
    /// world-frame filter; times must not decrease.
    pub fn on_pose(&mut self, t: f64, t_world_cam: RigidTransform) {
        self.poses.push(t, t_world_cam);
    }

    /// T_filter_cam at t: None for the identity (the camera-frame filter, or no pose yet).
    fn t_f_cam(&self, t: f64) -> Option<RigidTransform> {
        match self.cfg.frame {
            Frame::Camera => None,
            Frame::World => self.poses.at(t),
        }
    }

    /// An image's gated boxes, the most confident first, for the image taken at
    /// `image_stamp_s`, with the depth image aligned to it. The track takes the box at its
    /// predicted bearing (searching, the most confident); the rest go to the rivals
    /// (`boxes = "all"`) or are dropped (`most-confident`).
    pub fn on_boxes(&mut self, boxes: &[BBox], image_stamp_s: f64, depth: Option<DepthImage>) {
        let depth = depth.filter(|_| self.cfg.mode != Mode::LidarOnly);
        let boxes = match self.cfg.boxes {
            Boxes::All => boxes,
            Boxes::MostConfident => &boxes[..boxes.len().min(1)],
        };
        let Some(first) = boxes.first() else { return };
        let (chosen, mut bbox) = (0, *first);
        let chosen = match &self.kf {
            Some(kf) if boxes.len() > 1 => self.track_box(kf, boxes, image_stamp_s),
            _ => chosen,
        };
        for (i, b) in boxes.iter().enumerate() {
            if i == chosen {
                bbox = *b;
            } else {
                let part = Part::Whole;
                self.rival_boxes.push(PendingBox {
                    image_stamp_s,
                    bbox: *b,
                    depth: depth.clone(),
                    part,
                });
            }
        }
        let b = PendingBox { image_stamp_s, bbox, depth, part: Part::Whole };
        self.pending = if self.cfg.latency_aware { self.late_box(b) } else { Some(b) };
    }

    /// One gated box (`on_boxes` with one).
    pub fn on_box(&mut self, bbox: BBox, image_stamp_s: f64, depth: Option<DepthImage>) {
        self.on_boxes(&[bbox], image_stamp_s, depth);
    }

    /// Indices into the last LiDAR frame of the cluster the filter took, if it took one.
    pub fn cluster_points(&self) -> &[usize] {
        &self.last_cluster
    }

    /// One step of the filter at `stamp_s`; returns what it did.
    fn advance(
        &mut self,
        stamp_s: f64,
        points: &[Point3<f64>],
        fresh: Option<&PendingBox>,
    ) -> (Step, Option<Taken>) {
        self.last_cluster.clear();
        let Some(mut kf) = self.kf.take() else {
            // A track starts from the box's ROI seen from the camera as it was when the image was
            // taken: seen from where it is now, a turning camera puts the ROI beside the drone's
            // returns (at 1 rad/s and 0.1 s latency, by about a box's width at 4 m).
            return match fresh.and_then(|b| {
                self.box_measurement(b, points, b.image_stamp_s, None)
                    .filter(|t| self.strict(&t.m))
                    .filter(|t| !self.beyond_box(t, b, points, b.image_stamp_s))
            }) {
                Some(t) => {
                    self.kf = Some(KalmanFilter::new(
                        &t.z,
                        self.cfg.noise,
                        self.cfg.p0_pos,
                        self.cfg.p0_vel,
                    ));
                    self.failures = 0;
                    self.last_box_s = stamp_s;
                    self.boxes_taken = 1;
                    self.motion = Some(Motion::new(t.z, stamp_s));
                    self.contested = self.contested_at(&t.z);
                    self.confirm();
                    (Step::Initialised(t.m.source), Some(t))
                }
                None => (Step::Searching, None),
            };
        };
        kf.predict((stamp_s - self.last_stamp).max(0.0));
        let prediction = Point3::from(kf.position());
        let mut taken = fresh
            .and_then(|b| {
                self.box_measurement(b, points, stamp_s, Some(prediction))
                    .and_then(|t| self.unoccluded(t, b, &kf, stamp_s))
                    .map(|t| self.lagged(t, &b.bbox, &kf, b.image_stamp_s, stamp_s))
            })
            .filter(|t| self.gated(&kf, t));
        if taken.is_none() && self.cfg.mode != Mode::CameraOnly {
            taken = self.corrected_cluster(&kf, points, stamp_s).filter(|c| self.gated(&kf, c));
            if taken.is_none() {
                self.last_cluster.clear();
            }
        }
        if taken.is_some_and(|t| t.m.source != Source::Cluster) {
            self.last_box_s = stamp_s;
            // A late box's range is the second part of a box counted with its bearing.
            if fresh.is_some_and(|b| b.part != Part::Range) {
                self.boxes_taken += 1;
            }
        }
        let step = match &taken {
            Some(t) => {
                kf.update(&t.z, &t.r);
                self.failures = 0;
                Step::Updated(t.m.source)
            }
            None => {
                self.failures += 1;
                Step::Predicted
            }
        };
        let sigma2 = kf.position_covariance().symmetric_eigenvalues().max();
        let in_view = self.in_view(&Point3::from(kf.position()), stamp_s);
        let out_too_long =
            held_for(&mut self.out_of_view_since, !in_view, stamp_s, self.cfg.max_out_of_view_s);
        let unseen = in_view
            && self.cfg.mode != Mode::CameraOnly
            && !taken.is_some_and(|t| t.m.source != Source::DepthImage)
            && self.unseen(&prediction, points, stamp_s);
        let unseen_too_long =
            held_for(&mut self.unseen_since, unseen, stamp_s, self.cfg.max_unseen_s);
        if self.failures > self.cfg.max_failures
            || sigma2 > self.cfg.lost_sigma_m * self.cfg.lost_sigma_m
            || stamp_s - self.last_box_s > self.cfg.max_box_gap_s
            || out_too_long
            || unseen_too_long
        {
            self.reinit_count += 1;
            self.failures = 0;
            self.cluster_offset = None;
            self.out_of_view_since = None;
            self.unseen_since = None;
            self.last_cluster.clear();
            (self.motion, self.confirmed, self.contested) = (None, false, false);
            return (Step::Lost, None);
        }
        if let Some(m) = self.motion.as_mut() {
            m.observe(&kf, stamp_s, self.cfg.still_m);
        }
        self.kf = Some(kf);
        self.confirm();
        (step, taken)
    }

    /// The track is reported once `confirm_boxes` boxes have been taken into it and, where it
    /// was contested (rivals.rs), once it has moved.
    fn confirm(&mut self) {
        let moved = self.cfg.still_m == 0.0 || self.motion.is_some_and(|m| m.moved);
        self.confirmed |= self.boxes_taken >= self.cfg.confirm_boxes && (!self.contested || moved);
    }

    /// Whether the LiDAR should have returns from a predicted drone (beyond its blind zone) but
    /// has none within the search radius of it.
    fn unseen(&self, prediction: &Point3<f64>, points: &[Point3<f64>], t: f64) -> bool {
        let range =
            self.t_f_cam(t).map_or(*prediction, |pose| pose.inverse() * prediction).coords.norm();
        let radius2 = self.cfg.search_radius_m * self.cfg.search_radius_m;
        range > self.lidar_blind_m
            && !points.iter().any(|p| (p - prediction).norm_squared() <= radius2)
    }

    /// Whether a point of the filter's frame is inside the camera's image at time t.
    fn in_view(&self, p: &Point3<f64>, t: f64) -> bool {
        let p_cam = self.t_f_cam(t).map_or(*p, |pose| pose.inverse() * p);
        self.k.sees(&p_cam)
    }

    /// The frame's points in the filter's frame: each from the camera's pose at its own time in
    /// the world frame (in slices of the frame's duration), by the extrinsic alone in the camera
    /// frame. With `near` (a centre and a radius in the filter's frame), only the points within
    /// it, and their indices in the frame.
    fn frame_points(
        &self,
        cloud: &PointCloud,
        near: Option<(Point3<f64>, f64)>,
    ) -> (Option<Vec<usize>>, Vec<Point3<f64>>) {
        let lidar =
            |p: &crate::sensors::LidarPoint| Point3::new(p.p.x as f64, p.p.y as f64, p.p.z as f64);
        // Each slice's LiDAR-to-filter transform composed into one matrix.
        let slice_s = cloud.duration_s.max(1e-9) / DESKEW_SLICES as f64;
        let slices: Vec<IsometryMatrix3<f64>> = match self.t_f_cam(cloud.stamp_s) {
            None => vec![matrix_form(&self.t_cam_lidar)],
            Some(_) => (0..DESKEW_SLICES)
                .map(|i| {
                    matrix_form(
                        &(self
                            .t_f_cam(cloud.stamp_s + (i as f64 + 0.5) * slice_s)
                            .expect("a pose exists")
                            * self.t_cam_lidar),
                    )
                })
                .collect(),
        };
        let slice = |p: &crate::sensors::LidarPoint| {
            ((p.offset_s as f64 / slice_s) as usize).min(slices.len() - 1)
        };
        let Some((at, radius)) = near else {
            return (None, cloud.points.iter().map(|p| slices[slice(p)] * lidar(p)).collect());
        };
        // The centre in each slice's LiDAR frame: the transforms are rigid, so a point is chosen
        // there before it is transformed (most are not chosen).
        let centres: Vec<Point3<f64>> =
            slices.iter().map(|m| m.inverse_transform_point(&at)).collect();
        let (mut index, mut points) = (Vec::new(), Vec::new());
        for (i, p) in cloud.points.iter().enumerate() {
            let (s, q) = (slice(p), lidar(p));
            if (q - centres[s]).norm_squared() <= radius * radius {
                index.push(i);
                points.push(slices[s] * q);
            }
        }
        (Some(index), points)
    }

    /// One LiDAR frame: the filter steps here.
    pub fn on_lidar(&mut self, cloud: &PointCloud) -> Estimate {
        let stamp = cloud.stamp_s + cloud.duration_s;
        // While tracking, the returns within `look_radius_m` of the predicted position (and their
        // places in the frame); searching, the whole frame. Only the mean is needed here: the
        // filter itself is predicted in `advance`.
        let dt = (stamp - self.last_stamp).max(0.0);
        // A rival's box is measured anywhere in the frame.
        let near = self
            .kf
            .as_ref()
            .filter(|_| self.cfg.look_radius_m.is_finite() && self.rival_boxes.is_empty())
            .map(|kf| (Point3::from(kf.position() + kf.velocity() * dt), self.cfg.look_radius_m));
        let (index, all) = self.frame_points(cloud, near);
        // With a static map, the admissible points and where each stands in the frame; without
        // one, the frame as it is.
        let (places, kept) = self.map.as_ref().map(|map| map.classify(&all, stamp)).unzip();
        let admissible: Option<Vec<Point3<f64>>> =
            kept.as_ref().map(|k| k.iter().map(|&i| all[i]).collect());
        let points = admissible.as_deref().unwrap_or(&all);
        let fresh = self.pending.take();
        let before = self.kf.clone().map(|k| (self.last_stamp, k));
        let (step, taken) = self.advance(stamp, points, fresh.as_ref());
        self.step_rivals(stamp, points);
        let step = self.yield_to_rival(stamp).unwrap_or(step);
        self.last_stamp = stamp;
        // The cluster's members as places in the frame: through the map's kept points, then the
        // returns looked at.
        for i in self.last_cluster.iter_mut() {
            if let Some(k) = &kept {
                *i = k[*i];
            }
            if let Some(k) = &index {
                *i = k[*i];
            }
        }
        // The map counts every return looked at: the points it refused are static still.
        if let (Some(map), Some(places), Some(kf), Some(sensor)) =
            (self.map.as_mut(), places.as_ref(), self.kf.as_ref(), self.poses.at(stamp))
        {
            let tracked: Vec<Point3<f64>> = std::iter::once(kf.position())
                .chain(self.rivals.iter().map(|r| r.position()))
                .map(Point3::from)
                .collect();
            map.observe(&all, places, &tracked, &Point3::from(sensor.translation.vector), stamp);
        }
        if self.cfg.latency_aware {
            self.remember(Record {
                stamp_s: stamp,
                points: admissible.unwrap_or(all),
                before,
                taken,
            });
        }
        self.estimate(stamp, step, taken.map(|t| t.m))
    }

    fn estimate(&self, stamp_s: f64, step: Step, measurement: Option<Measurement>) -> Estimate {
        let pose = self.t_f_cam(stamp_s);
        let kf = self.kf.as_ref().filter(|_| self.confirmed);
        let step = if self.kf.is_some() && kf.is_none() && !matches!(step, Step::Initialised(_)) {
            Step::Tentative
        } else {
            step
        };
        let to_cam = |kf: &KalmanFilter| match pose {
            Some(p) => {
                let r = p.rotation.inverse();
                let rm = *r.to_rotation_matrix().matrix();
                (
                    p.inverse() * Point3::from(kf.position()),
                    r * kf.velocity(),
                    rm * kf.position_covariance() * rm.transpose(),
                )
            }
            None => (Point3::from(kf.position()), kf.velocity(), kf.position_covariance()),
        };
        let cam = kf.map(to_cam);
        Estimate {
            stamp_s,
            p_cam: cam.map(|c| c.0),
            v_cam: cam.map(|c| c.1),
            covariance: cam.map(|c| c.2),
            p_world: pose.and(kf).map(|k| Point3::from(k.position())),
            step,
            measurement,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testing::*;
    use super::*;
    use crate::sensors::{CameraIntrinsics, LidarPoint, PointCloud};
    use crate::static_map::StaticMapConfig;
    use nalgebra::Point3;

    #[test]
    fn every_branch_of_algorithm_1() {
        let k = CameraIntrinsics::D435I_640X480;
        let cfg = FusionConfig { max_failures: 5, ..immediate() };
        let mut f = Fusion::new(cfg, k, t_cam_lidar());
        let target = Point3::new(0.1, -0.2, 3.0);
        // Searching: no box yet, LiDAR alone does not start a track.
        assert_eq!(f.on_lidar(&frame(0.0, Some(target), 8)).step, Step::Searching);
        // Init from a box whose ROI has LiDAR points.
        f.on_box(box_around(&k, &target), 0.02, None);
        let e = f.on_lidar(&frame(0.02, Some(target), 8));
        assert_eq!(e.step, Step::Initialised(Source::Lidar));
        assert!((e.p_cam.unwrap() - target).norm() < 0.05);
        // Between boxes: the LiDAR cluster near the prediction updates the track.
        assert_eq!(f.on_lidar(&frame(0.04, Some(target), 8)).step, Step::Updated(Source::Cluster));
        // A fresh box updates from its ROI.
        f.on_box(box_around(&k, &target), 0.05, None);
        assert_eq!(f.on_lidar(&frame(0.06, Some(target), 8)).step, Step::Updated(Source::Lidar));
        // No returns: predict only, then lost after max_failures, then searching.
        for i in 0..5 {
            let e = f.on_lidar(&frame(0.08 + 0.02 * i as f64, None, 0));
            assert_eq!(e.step, Step::Predicted);
            assert!(e.p_cam.is_some(), "the prediction is the output");
        }
        assert_eq!(f.on_lidar(&frame(0.2, None, 0)).step, Step::Lost);
        assert_eq!(f.reinit_count, 1);
        assert_eq!(f.on_lidar(&frame(0.22, Some(target), 8)).step, Step::Searching);
        // Re-initialised by the strict criterion: a box with LiDAR behind it.
        f.on_box(box_around(&k, &target), 0.23, None);
        assert_eq!(
            f.on_lidar(&frame(0.24, Some(target), 8)).step,
            Step::Initialised(Source::Lidar)
        );
    }

    #[test]
    fn a_track_is_reported_once_a_second_box_confirms_it_and_a_lone_box_never_is() {
        let k = CameraIntrinsics::D435I_640X480;
        let target = Point3::new(0.1, -0.2, 3.0);
        let mut f = Fusion::new(FusionConfig::default(), k, t_cam_lidar());
        f.on_box(box_around(&k, &target), 0.0, None);
        let e = f.on_lidar(&frame(0.0, Some(target), 8));
        assert_eq!(
            (e.step, e.p_cam),
            (Step::Initialised(Source::Lidar), None),
            "one box is not yet a track"
        );
        assert_eq!(f.on_lidar(&frame(0.02, Some(target), 8)).step, Step::Tentative);
        f.on_box(box_around(&k, &target), 0.03, None);
        let e = f.on_lidar(&frame(0.04, Some(target), 8));
        assert_eq!(e.step, Step::Updated(Source::Lidar));
        assert!((e.p_cam.expect("confirmed") - target).norm() < 0.05);
        // A lone box on a trunk whose returns hold the track: never reported, and dropped when
        // no box has come for max_box_gap_s.
        let trunk = Point3::new(-0.5, 0.3, 6.0);
        let mut f = Fusion::new(
            FusionConfig {
                static_map: StaticMapConfig { enabled: false, ..Default::default() },
                ..Default::default()
            },
            k,
            t_cam_lidar(),
        );
        f.on_box(box_around(&k, &trunk), 0.0, None);
        let steps: Vec<Estimate> =
            (0..60).map(|i| f.on_lidar(&frame(0.02 * i as f64, Some(trunk), 8))).collect();
        assert!(steps.iter().all(|e| e.p_cam.is_none()), "a lone box is never reported");
        assert!(steps.iter().any(|e| e.step == Step::Lost));
        // Latency-aware, a box's bearing and its range taken a frame apart are one box.
        let mut f = Fusion::new(
            FusionConfig { latency_aware: true, confirm_boxes: 3, ..Default::default() },
            k,
            t_cam_lidar(),
        );
        f.on_box(box_around(&k, &target), 0.0, None);
        assert_eq!(f.on_lidar(&frame(0.0, Some(target), 8)).step, Step::Initialised(Source::Lidar));
        f.on_lidar(&frame(0.02, Some(target), 8));
        f.on_box(box_around(&k, &target), 0.03, None);
        let e = f.on_lidar(&frame(0.04, Some(target), 8));
        assert!(e.tentative(), "the second box's range does not count again: {:?}", e.step);
        f.on_box(box_around(&k, &target), 0.05, None);
        f.on_lidar(&frame(0.06, Some(target), 8));
        assert!(
            f.on_lidar(&frame(0.08, Some(target), 8)).p_cam.is_some(),
            "the third box confirms"
        );
        // As the paper, reported from its first box.
        let mut f = Fusion::new(immediate(), k, t_cam_lidar());
        f.on_box(box_around(&k, &trunk), 0.0, None);
        assert!(f.on_lidar(&frame(0.0, Some(trunk), 8)).p_cam.is_some());
    }

    #[test]
    fn a_drone_that_left_the_view_is_dropped_before_its_prediction_is_metres_off() {
        // A drone crossing at 2 m/s vanishes from both sensors. With no LiDAR return where the
        // prediction is, the track is dropped 0.1 s on; without that rule, the prediction's 1σ
        // passes lost_sigma_m within half a second; without that either, the prediction leaves
        // the image 0.6 s later and is dropped 0.1 s after; with none (the paper), the track
        // coasts for max_failures' 2 s.
        let k = CameraIntrinsics::D435I_640X480;
        let at = |t: f64| Point3::new(-0.4 + 2.0 * t, 0.0, 3.0);
        let inf = f64::INFINITY;
        let coasted = |max_unseen_s: f64, lost_sigma_m: f64, max_out_of_view_s: f64| {
            let mut f = Fusion::new(
                FusionConfig {
                    max_unseen_s,
                    lost_sigma_m,
                    max_out_of_view_s,
                    max_box_gap_s: inf,
                    ..Default::default()
                },
                k,
                t_cam_lidar(),
            );
            let mut coasted = 0.0;
            for step in 0..150 {
                let t = 0.02 * step as f64;
                if step < 20 && step % 3 == 0 {
                    f.on_box(box_around(&k, &at(t)), t, None);
                }
                let e = f.on_lidar(&frame(t, (step < 20).then(|| at(t)), 8));
                if step >= 20 && e.p_cam.is_some() {
                    coasted += 0.02;
                }
            }
            coasted
        };
        let by_unseen = coasted(0.1, inf, inf);
        assert!(by_unseen > 0.05 && by_unseen < 0.15, "max_unseen_s: coasted {by_unseen:.2} s");
        let by_sigma = coasted(inf, 0.45, inf);
        assert!(by_sigma > 0.1 && by_sigma < 0.5, "lost_sigma_m: coasted {by_sigma:.2} s");
        let by_view = coasted(inf, inf, 0.1);
        assert!(by_view > 0.5 && by_view < 0.9, "max_out_of_view_s: coasted {by_view:.2} s");
        let paper = coasted(inf, inf, inf);
        assert!(paper > 1.9, "max_failures alone: coasted {paper:.2} s");
    }

    #[test]
    fn a_track_no_box_confirms_is_dropped_though_clusters_hold_it() {
        // One box starts a track on a compact group of returns (a post, say); from then on only
        // LiDAR clusters come. The paper's setting keeps it for good; max_box_gap_s drops it.
        let k = CameraIntrinsics::D435I_640X480;
        let post = Point3::new(0.2, 0.1, 4.0);
        for (gap, dropped) in [(1.0, true), (f64::INFINITY, false)] {
            let mut f = Fusion::new(
                FusionConfig {
                    max_box_gap_s: gap,
                    static_map: StaticMapConfig { enabled: false, ..Default::default() },
                    ..immediate()
                },
                k,
                t_cam_lidar(),
            );
            f.on_box(box_around(&k, &post), 0.0, None);
            let steps: Vec<Step> =
                (0..100).map(|i| f.on_lidar(&frame(0.02 * i as f64, Some(post), 8)).step).collect();
            let lost = steps.iter().position(|s| *s == Step::Lost);
            if dropped {
                assert!(lost.is_some_and(|i| (49..=52).contains(&i)), "dropped at frame {lost:?}");
            } else {
                assert!(
                    lost.is_none() && steps[99] == Step::Updated(Source::Cluster),
                    "{:?}",
                    &steps[95..]
                );
            }
        }
    }

    #[test]
    fn a_wall_in_the_static_map_is_never_taken_for_the_drone() {
        // The world-frame tracker with a wide gate: it sees the wall while the track is on the
        // drone, then the drone's returns vanish; the wall is in the static map and refused.
        let k = CameraIntrinsics::D435I_640X480;
        let target = Point3::new(0.0, 0.0, 3.0);
        for (map, takes_wall) in [(false, true), (true, false)] {
            let cfg = FusionConfig {
                gate: Gate::Distance { m2: 0.8 },
                search_radius_m: 0.6,
                cluster_max_points: 400,
                cluster_max_extent_m: f64::INFINITY,
                static_map: StaticMapConfig { enabled: map, ..Default::default() },
                ..Default::default()
            };
            let mut f = Fusion::new(cfg, k, t_cam_lidar());
            for i in 0..30 {
                let t = 0.02 * i as f64;
                f.on_pose(t + 0.02, RigidTransform::identity());
                if i % 3 == 0 {
                    f.on_box(box_around(&k, &target), t, None);
                }
                f.on_lidar(&wall_behind(t, Some(target)));
            }
            f.on_pose(0.62, RigidTransform::identity());
            let e = f.on_lidar(&wall_behind(0.6, None));
            assert_eq!(
                e.step == Step::Updated(Source::Cluster),
                takes_wall,
                "static map {map}: {:?}",
                e.step
            );
        }
    }

    #[test]
    fn a_track_starts_on_a_late_box_while_the_head_turns() {
        // The head yaws at 1 rad/s; the box comes 0.1 s after its image, with the LiDAR frame
        // then. Seen from the camera as it is by then, the box's ROI is 0.1 rad (60 px) beside
        // the drone's returns; seen from where it was at the image, it holds them.
        let k = CameraIntrinsics::D435I_640X480;
        let drone_world = Point3::new(0.0, 0.0, 4.0);
        let head = |t: f64| {
            RigidTransform::from_parts(
                Default::default(),
                nalgebra::UnitQuaternion::from_euler_angles(0.0, t, 0.0),
            )
        };
        let mut f = Fusion::new(immediate(), k, t_cam_lidar());
        for i in 0..=21 {
            f.on_pose(0.02 * i as f64, head(0.02 * i as f64));
        }
        f.on_box(box_around(&k, &(head(0.3).inverse() * drone_world)), 0.3, None);
        let e = f.on_lidar(&frame(0.4, Some(head(0.4).inverse() * drone_world), 8));
        assert_eq!(e.step, Step::Initialised(Source::Lidar));
        assert!((e.p_world.unwrap() - drone_world).norm() < 0.1, "started at {:?}", e.p_world);
    }

    #[test]
    fn the_returns_looked_at_are_those_the_whole_frame_puts_near_the_prediction() {
        // The head yaws at 3 rad/s, so each of the frame's slices has its own pose: the returns
        // chosen in a slice's LiDAR frame are the de-skewed frame's within the radius, each
        // where the whole frame has it.
        let k = CameraIntrinsics::D435I_640X480;
        let head = |t: f64| {
            RigidTransform::from_parts(
                Default::default(),
                nalgebra::UnitQuaternion::from_euler_angles(0.0, 3.0 * t, 0.0),
            )
        };
        let mut f = Fusion::new(immediate(), k, t_cam_lidar());
        for i in 0..=4 {
            f.on_pose(0.005 * i as f64, head(0.005 * i as f64));
        }
        let points = (0..400)
            .map(|i| {
                let a = i as f64 * 0.37;
                LidarPoint {
                    p: Point3::new(
                        2.0 + 0.01 * i as f32,
                        (1.5 * a.sin()) as f32,
                        (0.8 * a.cos()) as f32,
                    ),
                    offset_s: 0.02 * (i % 97) as f32 / 97.0,
                    intensity: 50,
                }
            })
            .collect();
        let c = PointCloud { stamp_s: 0.0, duration_s: 0.02, points };
        let (none, all) = f.frame_points(&c, None);
        assert!(none.is_none());
        let centre = Point3::new(0.3, -0.2, 3.5);
        let (index, near) = f.frame_points(&c, Some((centre, 1.0)));
        let index = index.expect("indices with a centre");
        let expected: Vec<usize> =
            (0..all.len()).filter(|&i| (all[i] - centre).norm() <= 1.0).collect();
        assert!(
            !expected.is_empty() && expected.len() < all.len() / 2,
            "{} of {}",
            expected.len(),
            all.len()
        );
        assert_eq!(index, expected);
        for (q, &i) in near.iter().zip(&index) {
            assert!((q - all[i]).norm() < 1e-9);
        }
    }

    #[test]
    fn a_hovering_drone_stays_put_in_the_world_frame_while_the_head_turns() {
        // The drone hovers 3 m ahead; the head yaws at 1 rad/s and no measurement comes after
        // the first: the camera-frame filter keeps the drone where it was in the image (now off
        // by the turn), the world-frame one keeps it where it is.
        let k = CameraIntrinsics::D435I_640X480;
        let drone_world = Point3::new(0.0, 0.0, 3.0);
        let head = |t: f64| {
            RigidTransform::from_parts(
                Default::default(),
                nalgebra::UnitQuaternion::from_euler_angles(0.0, t, 0.0),
            )
        };
        let mut worst = [0.0f64; 2];
        for (i, frame_kind) in [Frame::Camera, Frame::World].into_iter().enumerate() {
            // (lost_sigma_m and max_unseen_s off: the point is the prediction, which would be
            // dropped after 0.4 s, or 0.1 s without a return where it is.)
            let mut f = Fusion::new(
                FusionConfig {
                    frame: frame_kind,
                    lost_sigma_m: f64::INFINITY,
                    max_unseen_s: f64::INFINITY,
                    ..immediate()
                },
                k,
                t_cam_lidar(),
            );
            f.on_pose(0.0, head(0.0));
            f.on_box(box_around(&k, &(head(0.0).inverse() * drone_world)), 0.0, None);
            f.on_lidar(&frame(0.0, Some(drone_world), 8));
            f.on_pose(0.02, head(0.02));
            for s in 1..=25 {
                let t = 0.02 * s as f64;
                // The pose at the frame's end, as the platform publishes it.
                f.on_pose(t + 0.02, head(t + 0.02));
                let e = f.on_lidar(&frame(t, None, 0));
                let truth_cam = head(t + 0.02).inverse() * drone_world;
                worst[i] = worst[i].max((e.p_cam.unwrap() - truth_cam).norm());
            }
        }
        assert!(worst[1] < 0.02, "world frame drifted {:.3} m", worst[1]);
        assert!(worst[0] > 1.0, "camera frame {:.3} m", worst[0]);
    }
}
