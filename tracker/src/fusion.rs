//! Algorithm 1 of the paper, as a small state machine stepped on every LiDAR frame (50 Hz),
//! decoupled from the slower detector (≈16 Hz):
//! - Searching: a fresh gated box whose ROI yields a measurement (strict criterion: its depth from
//!   LiDAR, or from the depth image in camera-only mode) initialises the filter → Tracking.
//! - Tracking: predict to the frame's stamp; a fresh box refreshes the ROI measurement; without
//!   one, LiDAR points near the prediction are clustered and the nearest cluster, if inside the
//!   gate, is the measurement; with none, the prediction is the output. More than
//!   `max_failures` frames in a row without a measurement → Searching again.
//! The paper applies a box to the next LiDAR frame after it arrives; `latency_aware` instead
//! applies it at its image's timestamp, against the LiDAR frame nearest that time, by rolling the
//! filter back and replaying the frames since.
use std::collections::VecDeque;

use nalgebra::{Matrix3, Point3, Vector3};

use crate::cluster::{centroid, euclidean_clusters};
use crate::detect::BBox;
use crate::kalman::{KalmanFilter, ProcessNoise};
use crate::roi::{Measurement, RoiConfig, Source, measure, to_camera};
use crate::sensors::{CameraIntrinsics, DepthImage, PointCloud, RigidTransform};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// The paper's method: LiDAR in the ROI first, the depth image as fall-back, LiDAR clusters
    /// between boxes.
    #[default]
    Fusion,
    /// The depth image only (the paper's Figure 13 baseline).
    CameraOnly,
    /// LiDAR only: boxes are used for their ROI's LiDAR points, never the depth image.
    LidarOnly,
}

/// The tracker's settings: the scenario's `[tracker]` table, with `[tracker.roi]` and
/// `[tracker.noise]`. Each key may be left out for its default (the authors' code values where
/// the paper is silent).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FusionConfig {
    /// Which measurements are used: `fusion` (the paper), `camera-only`, `lidar-only`.
    pub mode: Mode,
    /// The ROI measurement.
    pub roi: RoiConfig,
    /// The filter's process noise Q.
    pub noise: ProcessNoise,
    /// Measurement noise R = r·I, m² (default 0.1, the authors').
    pub r: f64,
    /// Initial position variance of a new track, m² (default 0.1).
    pub p0_pos: f64,
    /// Initial velocity variance of a new track, m²/s² (default 1.0).
    pub p0_vel: f64,
    /// Between boxes, LiDAR points within this distance of the prediction are searched for the
    /// drone, m (default 0.3).
    pub search_radius_m: f64,
    /// Points closer than this join one cluster, m (default 0.06).
    pub cluster_tolerance_m: f64,
    /// Smallest cluster taken for the drone, points (default 3).
    pub cluster_min_points: usize,
    /// Largest cluster taken for the drone, points (default 60, the authors').
    pub cluster_max_points: usize,
    /// A measurement farther than √gate from the prediction is rejected, m² (default 0.8, the
    /// authors').
    pub gate_m2: f64,
    /// Frames in a row without a measurement before the track is dropped (default 100).
    pub max_failures: u32,
    /// Apply a box at its image's time by rolling the filter back, instead of at the next LiDAR
    /// frame as the paper does (default false).
    pub latency_aware: bool,
}

impl Default for FusionConfig {
    /// The authors' code values where the paper is silent.
    fn default() -> Self {
        FusionConfig {
            mode: Mode::Fusion,
            roi: RoiConfig::default(),
            noise: ProcessNoise::default(),
            r: 0.1,
            p0_pos: 0.1,
            p0_vel: 1.0,
            search_radius_m: 0.3,
            cluster_tolerance_m: 0.06,
            cluster_min_points: 3,
            cluster_max_points: 60,
            gate_m2: 0.8,
            max_failures: 100,
            latency_aware: false,
        }
    }
}

impl FusionConfig {
    /// The first value out of range, as (key within `[tracker]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        self.roi.validate()?;
        self.noise.validate()?;
        for (v, key) in [(self.r, "r"), (self.p0_pos, "p0_pos"), (self.p0_vel, "p0_vel"), (self.search_radius_m, "search_radius_m"), (self.cluster_tolerance_m, "cluster_tolerance_m"), (self.gate_m2, "gate_m2")] {
            if !(v.is_finite() && v > 0.0) {
                return Err((key, format!("expected a positive number, found {v}")));
            }
        }
        if self.cluster_min_points < 1 || self.cluster_max_points < self.cluster_min_points {
            return Err(("cluster_max_points", format!("expected at least cluster_min_points (≥ 1), found {} and {}", self.cluster_max_points, self.cluster_min_points)));
        }
        if self.max_failures < 1 {
            return Err(("max_failures", "expected at least 1 frame".into()));
        }
        Ok(())
    }
}

/// What a frame's step did.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Step {
    /// No track, and nothing to start one from.
    Searching,
    Initialised(Source),
    Updated(Source),
    /// Tracking without a measurement: the prediction is the output.
    Predicted,
    /// Too many frames without a measurement: back to searching.
    Lost,
}

impl Step {
    /// A short label: `searching`, `initialised-lidar`, `updated-cluster`, `predicted`, `lost`.
    pub fn label(&self) -> String {
        let src = |s: &Source| match s {
            Source::Lidar => "lidar",
            Source::DepthImage => "depth-image",
            Source::Cluster => "cluster",
        };
        match self {
            Step::Searching => "searching".into(),
            Step::Initialised(s) => format!("initialised-{}", src(s)),
            Step::Updated(s) => format!("updated-{}", src(s)),
            Step::Predicted => "predicted".into(),
            Step::Lost => "lost".into(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub stamp_s: f64,
    /// In the camera's optical frame; None while searching.
    pub p_cam: Option<Point3<f64>>,
    pub v_cam: Option<Vector3<f64>>,
    pub covariance: Option<Matrix3<f64>>,
    pub step: Step,
    /// The measurement the filter took this frame, if any.
    pub measurement: Option<Measurement>,
}

struct PendingBox {
    image_stamp_s: f64,
    bbox: BBox,
    depth: Option<DepthImage>,
}

/// One LiDAR frame as the filter saw it, kept to replay after a late box.
struct Record {
    stamp_s: f64,
    points_cam: Vec<Point3<f64>>,
    /// The filter before this frame's step, and the time it is at (the previous frame's stamp,
    /// or a late box's image time after a replay).
    before: Option<(f64, KalmanFilter)>,
    measurement: Option<Measurement>,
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
}

/// How long LiDAR frames are kept for a late box.
const HISTORY_S: f64 = 0.5;

impl Fusion {
    pub fn new(cfg: FusionConfig, k: CameraIntrinsics, t_cam_lidar: RigidTransform) -> Self {
        Fusion { cfg, k, t_cam_lidar, kf: None, last_stamp: f64::NEG_INFINITY, failures: 0, reinit_count: 0, pending: None, history: VecDeque::new(), last_cluster: Vec::new() }
    }

    /// The camera–LiDAR extrinsic the tracker was given.
    pub fn extrinsic(&self) -> RigidTransform {
        self.t_cam_lidar
    }

    pub fn tracking(&self) -> bool {
        self.kf.is_some()
    }

    /// A gated box for the image taken at `image_stamp_s`, with the depth image aligned to it.
    pub fn on_box(&mut self, bbox: BBox, image_stamp_s: f64, depth: Option<DepthImage>) {
        let depth = depth.filter(|_| self.cfg.mode != Mode::LidarOnly);
        let pending = PendingBox { image_stamp_s, bbox, depth };
        if self.cfg.latency_aware && self.kf.is_some() && !self.history.is_empty() {
            self.apply_late(pending);
        } else {
            self.pending = Some(pending);
        }
    }

    fn box_measurement(&self, b: &PendingBox, points_cam: &[Point3<f64>]) -> Option<Measurement> {
        let lidar = (self.cfg.mode != Mode::CameraOnly).then_some(points_cam);
        measure(&b.bbox, &self.cfg.roi, &self.k, lidar, b.depth.as_ref())
    }

    /// The strict criterion for (re)initialising: the depth must come from the sensor the mode
    /// trusts most.
    fn strict(&self, m: &Measurement) -> bool {
        match self.cfg.mode {
            Mode::CameraOnly => m.source == Source::DepthImage,
            Mode::Fusion | Mode::LidarOnly => m.source == Source::Lidar,
        }
    }

    /// The LiDAR cluster nearest the prediction; its points' indices go to `last_cluster`.
    fn cluster_measurement(&mut self, kf: &KalmanFilter, points_cam: &[Point3<f64>]) -> Option<Measurement> {
        let pred = Point3::from(kf.position());
        let index: Vec<usize> = (0..points_cam.len()).filter(|&i| (points_cam[i] - pred).norm() <= self.cfg.search_radius_m).collect();
        let near: Vec<Point3<f64>> = index.iter().map(|&i| points_cam[i]).collect();
        let clusters = euclidean_clusters(&near, self.cfg.cluster_tolerance_m, self.cfg.cluster_min_points, self.cfg.cluster_max_points);
        let (members, best) = clusters.iter().map(|c| (c, centroid(&near, c))).min_by(|a, b| (a.1 - pred).norm().total_cmp(&(b.1 - pred).norm()))?;
        self.last_cluster = members.iter().map(|&j| index[j]).collect();
        let ray: Vector3<f64> = best.coords.normalize();
        Some(Measurement { p_cam: best + ray * self.cfg.roi.surface_offset_m, source: Source::Cluster, samples: near.len() })
    }

    /// Indices into the last LiDAR frame of the cluster the filter took, if it took one.
    pub fn cluster_points(&self) -> &[usize] {
        &self.last_cluster
    }

    fn gated(&self, kf: &KalmanFilter, m: &Measurement) -> bool {
        (m.p_cam.coords - kf.position()).norm_squared() < self.cfg.gate_m2
    }

    /// One step of the filter at `stamp_s`; returns what it did.
    fn advance(&mut self, stamp_s: f64, points_cam: &[Point3<f64>], fresh: Option<&PendingBox>) -> (Step, Option<Measurement>) {
        let from_box = fresh.and_then(|b| self.box_measurement(b, points_cam));
        self.last_cluster.clear();
        let Some(mut kf) = self.kf.take() else {
            return match from_box.filter(|m| self.strict(m)) {
                Some(m) => {
                    self.kf = Some(KalmanFilter::new(&m.p_cam.coords, self.cfg.noise, self.cfg.r, self.cfg.p0_pos, self.cfg.p0_vel));
                    self.failures = 0;
                    (Step::Initialised(m.source), Some(m))
                }
                None => (Step::Searching, None),
            };
        };
        kf.predict((stamp_s - self.last_stamp).max(0.0));
        let mut m = from_box.filter(|m| self.gated(&kf, m));
        if m.is_none() && self.cfg.mode != Mode::CameraOnly {
            m = self.cluster_measurement(&kf, points_cam).filter(|c| self.gated(&kf, c));
            if m.is_none() {
                self.last_cluster.clear();
            }
        }
        let step = match m {
            Some(m) => {
                kf.update(&m.p_cam.coords);
                self.failures = 0;
                Step::Updated(m.source)
            }
            None => {
                self.failures += 1;
                if self.failures > self.cfg.max_failures {
                    self.reinit_count += 1;
                    self.failures = 0;
                    return (Step::Lost, None);
                }
                Step::Predicted
            }
        };
        self.kf = Some(kf);
        (step, m)
    }

    /// One LiDAR frame: the filter steps here.
    pub fn on_lidar(&mut self, cloud: &PointCloud) -> Estimate {
        let stamp = cloud.stamp_s + cloud.duration_s;
        let points_cam = to_camera(cloud, &self.t_cam_lidar);
        let fresh = self.pending.take();
        let before = self.kf.clone().map(|k| (self.last_stamp, k));
        let (step, measurement) = self.advance(stamp, &points_cam, fresh.as_ref());
        self.last_stamp = stamp;
        if self.cfg.latency_aware {
            self.history.push_back(Record { stamp_s: stamp, points_cam, before, measurement });
            while self.history.front().is_some_and(|r| r.stamp_s < stamp - HISTORY_S) {
                self.history.pop_front();
            }
        }
        self.estimate(stamp, step, measurement)
    }

    fn estimate(&self, stamp_s: f64, step: Step, measurement: Option<Measurement>) -> Estimate {
        Estimate {
            stamp_s,
            p_cam: self.kf.as_ref().map(|k| Point3::from(k.position())),
            v_cam: self.kf.as_ref().map(KalmanFilter::velocity),
            covariance: self.kf.as_ref().map(KalmanFilter::position_covariance),
            step,
            measurement,
        }
    }

    /// Applies a box at its image's time: back to the filter before the first frame after that
    /// time, the box's measurement (from the frame nearest the image) at the image time, then the
    /// later frames' measurements again.
    fn apply_late(&mut self, b: PendingBox) {
        let t = b.image_stamp_s;
        let Some(first_after) = self.history.iter().position(|r| r.stamp_s > t) else {
            self.pending = Some(b); // newer than every frame: the next frame takes it
            return;
        };
        let nearest = self.history.iter().min_by(|x, y| (x.stamp_s - t).abs().total_cmp(&(y.stamp_s - t).abs())).expect("history is not empty");
        let Some(m) = self.box_measurement(&b, &nearest.points_cam) else { return };
        let Some((t_before, mut kf)) = self.history[first_after].before.clone() else { return };
        kf.predict((t - t_before).max(0.0));
        if !self.gated(&kf, &m) {
            return;
        }
        kf.update(&m.p_cam.coords);
        let mut last = t;
        for r in self.history.iter_mut().skip(first_after) {
            r.before = Some((last, kf.clone()));
            kf.predict(r.stamp_s - last);
            if let Some(rm) = &r.measurement {
                kf.update(&rm.p_cam.coords);
            }
            last = r.stamp_s;
        }
        self.kf = Some(kf);
        self.failures = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::LidarPoint;
    use nalgebra::{Isometry3, UnitQuaternion};

    /// The camera frame equals the LiDAR frame rotated as on the rig (LiDAR x → camera z).
    fn t_cam_lidar() -> RigidTransform {
        Isometry3::from_parts(Default::default(), UnitQuaternion::from_matrix(&Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0)))
    }

    /// A LiDAR frame with `n` returns on a 10 cm blob around `p_cam` (given in the camera frame).
    fn frame(stamp: f64, p_cam: Option<Point3<f64>>, n: usize) -> PointCloud {
        let inv = t_cam_lidar().inverse();
        let points = p_cam
            .map(|p| {
                (0..n)
                    .map(|i| {
                        let a = i as f64 * 2.4;
                        let q = inv * (p + Vector3::new(0.04 * a.cos(), 0.02 * a.sin(), 0.0));
                        LidarPoint { p: Point3::new(q.x as f32, q.y as f32, q.z as f32), offset_s: 0.0, intensity: 50 }
                    })
                    .collect()
            })
            .unwrap_or_default();
        PointCloud { stamp_s: stamp, duration_s: 0.02, points }
    }

    fn box_around(k: &CameraIntrinsics, p: &Point3<f64>) -> BBox {
        let uv = k.project(p).unwrap();
        BBox { u0: uv.x - 40.0, v0: uv.y - 12.0, u1: uv.x + 40.0, v1: uv.y + 12.0 }
    }

    #[test]
    fn every_branch_of_algorithm_1() {
        let k = CameraIntrinsics::D435I_640X480;
        let cfg = FusionConfig { max_failures: 5, ..Default::default() };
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
        assert_eq!(f.on_lidar(&frame(0.24, Some(target), 8)).step, Step::Initialised(Source::Lidar));
    }

    #[test]
    fn a_cluster_outside_the_gate_is_rejected_and_a_box_without_lidar_uses_the_depth_image() {
        let k = CameraIntrinsics::D435I_640X480;
        let mut f = Fusion::new(FusionConfig::default(), k, t_cam_lidar());
        let target = Point3::new(0.0, 0.0, 3.0);
        f.on_box(box_around(&k, &target), 0.0, None);
        f.on_lidar(&frame(0.0, Some(target), 8));
        // Points 2 m away are not searched; the track is only predicted.
        assert_eq!(f.on_lidar(&frame(0.02, Some(Point3::new(2.0, 0.0, 3.0)), 8)).step, Step::Predicted);
        let depth = DepthImage { stamp_s: 0.03, width: 640, height: 480, depth_mm: vec![3000; 640 * 480] };
        f.on_box(box_around(&k, &target), 0.03, Some(depth.clone()));
        assert_eq!(f.on_lidar(&frame(0.04, None, 0)).step, Step::Updated(Source::DepthImage));
        // Camera-only never initialises from LiDAR and never clusters.
        let mut c = Fusion::new(FusionConfig { mode: Mode::CameraOnly, ..Default::default() }, k, t_cam_lidar());
        c.on_box(box_around(&k, &target), 0.0, Some(depth.clone()));
        assert_eq!(c.on_lidar(&frame(0.0, Some(target), 8)).step, Step::Initialised(Source::DepthImage));
        assert_eq!(c.on_lidar(&frame(0.02, Some(target), 8)).step, Step::Predicted);
    }

    #[test]
    fn two_late_boxes_between_the_same_frames_propagate_the_filter_once() {
        // A target moving at 1 m/s; two boxes per LiDAR frame interval, each applied at its
        // image time. Propagating the filter twice over the same interval would push the
        // estimate ahead of the target.
        let k = CameraIntrinsics::D435I_640X480;
        let at = |t: f64| Point3::new(-0.5 + t, 0.0, 3.0);
        let cfg = FusionConfig { latency_aware: true, noise: ProcessNoise::WhiteAcceleration { sigma_a: 0.5 }, r: 0.0004, ..Default::default() };
        let mut f = Fusion::new(cfg, k, t_cam_lidar());
        let depth = DepthImage { stamp_s: 0.0, width: 640, height: 480, depth_mm: vec![3000; 640 * 480] };
        f.on_box(box_around(&k, &at(0.0)), 0.0, None);
        let mut worst: f64 = 0.0;
        for step in 0..40 {
            let t = 0.02 * step as f64;
            if step > 3 {
                f.on_box(box_around(&k, &at(t - 0.045)), t - 0.045, Some(depth.clone()));
                f.on_box(box_around(&k, &at(t - 0.035)), t - 0.035, Some(depth.clone()));
            }
            // No LiDAR on the target after the first frame: only the late boxes (with the depth
            // image) inform the track.
            let e = f.on_lidar(&frame(t, (step == 0).then(|| at(t)), 8));
            if step > 20 {
                // The estimate is for the frame's end, 20 ms after its start.
                worst = worst.max((e.p_cam.unwrap() - at(t + 0.02)).norm());
            }
        }
        assert!(worst < 0.002, "estimate off the moving target by {worst:.4} m");
    }

    #[test]
    fn a_late_box_is_applied_at_its_image_time() {
        // The target moves at 1 m/s along camera x; boxes arrive 60 ms after their image. With
        // no LiDAR between boxes, the paper's mode applies each stale box as if it were current
        // and lags; the latency-aware mode does not.
        let k = CameraIntrinsics::D435I_640X480;
        let at = |t: f64| Point3::new(-0.5 + t, 0.0, 3.0);
        let mut errors = [0.0, 0.0];
        for (i, aware) in [false, true].into_iter().enumerate() {
            let cfg = FusionConfig { latency_aware: aware, noise: ProcessNoise::WhiteAcceleration { sigma_a: 1.0 }, r: 0.001, ..Default::default() };
            let mut f = Fusion::new(cfg, k, t_cam_lidar());
            let mut n = 0.0;
            for step in 0..50 {
                let t = 0.02 * step as f64;
                if step % 3 == 0 && t >= 0.06 {
                    f.on_box(box_around(&k, &at(t - 0.06)), t - 0.06, None);
                }
                // LiDAR sees the target only on frames that carry a box's image time (for the
                // ROI); between them the track is predicted.
                let lidar = (step % 3 == 0).then(|| at(t));
                let e = f.on_lidar(&frame(t, lidar, 8));
                if t > 0.5 {
                    errors[i] += (e.p_cam.unwrap() - at(t + 0.02)).norm();
                    n += 1.0;
                }
            }
            errors[i] /= n;
        }
        assert!(errors[1] < 0.5 * errors[0], "latency-aware {:.3} m vs paper {:.3} m", errors[1], errors[0]);
    }
}
