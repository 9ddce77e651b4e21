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
//!
//! R per source: a box's measurement has its bearing from the box and its range from LiDAR (or
//! the depth image, whose error grows as z²); a cluster's centroid is off the airframe's centre
//! across the ray by more. Each R is diagonal in (across, across, along) the viewing ray. A box
//! taken after its image has R grown by the drone's predicted motion over the latency.
//!
//! The paper applies a box to the next LiDAR frame after it arrives; `latency_aware` instead
//! applies its bearing at its image's timestamp, against the LiDAR frame nearest that time, by
//! rolling the filter back and replaying the frames since, and its range from its ROI in the next
//! frame (LiDAR's range does not lag; extrapolated from the image's time by the filter's velocity,
//! it would). A depth image's range is of the image's instant, like the bearing: when the ROI
//! holds no LiDAR then, it is taken with the bearing at the image's time (R across as the bearing
//! alone's), and the next frame takes its range again if its ROI holds no LiDAR either, as the
//! plain mode does, with R grown by the lag. That counts one range twice, and the second is stale,
//! and outdoor_follow did worse without it: taken once only, by 3 mm on seed 1; carried to now by
//! the range change the filter predicts, on 9 seeds of 12 (docs/PERFORMANCE.md, session 17). A
//! box and the cluster of its instant teach the clusters between boxes their offset from the
//! airframe's centre, across the ray and level (the box's vertical centre is the silhouette's),
//! and each cluster takes the part of it across its own ray, shrunk by the share of it that the
//! noise of its own mean explains (outdoors at 5 m, all of it). How far the boxes'
//! samples scatter about that offset is the corrected clusters' error across the ray, and sets
//! their R there: 0.1 m indoors at 2–4 m, where the airframe returns hundreds of points a frame;
//! 0.35 m outdoors at 5 m, where it returns a dozen.
use std::collections::VecDeque;

use nalgebra::{IsometryMatrix3, Matrix3, Point3, Vector3};

use crate::cluster::{centroid, euclidean_clusters};
use crate::detect::BBox;
use crate::kalman::{KalmanFilter, ProcessNoise};
use crate::poses::PoseBuffer;
use crate::roi::{Measurement, RoiConfig, Source, across_toward_up, measure};
use crate::sensors::{CameraIntrinsics, DepthImage, PointCloud, RigidTransform};
use crate::static_map::{StaticMap, StaticMapConfig};

#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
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

/// The frame the filter's state lives in.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum Frame {
    /// The camera's optical frame, as the paper: the sensor's motion is the drone's.
    Camera,
    /// The world frame of the platform's pose source (`Fusion::on_pose`).
    #[default]
    World,
}

/// The measurement gate: the scenario's `[tracker.gate]`, tagged by `kind`.
#[derive(
    Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Gate {
    /// The innovation's squared Mahalanobis distance under S = HPHᵀ + R below `chi2` (default
    /// 30: the measured errors are not Gaussian, a cluster's centroid is biased across the ray,
    /// and χ²₃'s 99 % point, 11.34, gates out a drone turning hard; measured on the indoor
    /// scenarios, docs/PERFORMANCE.md).
    Mahalanobis {
        #[serde(default = "default_chi2")]
        chi2: f64,
    },
    /// The authors': the squared distance to the prediction below `m2`, m² (default 0.8).
    Distance {
        #[serde(default = "default_gate_m2")]
        m2: f64,
    },
}

fn default_chi2() -> f64 {
    30.0
}
fn default_gate_m2() -> f64 {
    0.8
}

impl Default for Gate {
    fn default() -> Self {
        Gate::Mahalanobis { chi2: default_chi2() }
    }
}

/// R across and along a viewing ray (unit `ray`): σ_lateral² on the two axes across it, σ_range²
/// along it.
fn ray_covariance(ray: &Vector3<f64>, lateral_m: f64, range_m: f64) -> Matrix3<f64> {
    Matrix3::identity() * (lateral_m * lateral_m)
        + ray * ray.transpose() * (range_m * range_m - lateral_m * lateral_m)
}

/// The measurement noise R: the scenario's `[tracker.measurement_noise]`, tagged by `kind`.
#[derive(
    Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum MeasurementNoise {
    /// R = r·I for every source, m² (the authors': r = 0.1).
    Paper {
        #[serde(default = "default_r")]
        r: f64,
    },
    /// R per source, 1σ across (`lateral`) and along (`range`) the viewing ray, m. Defaults from
    /// the errors measured on the shipped indoor scenario (`tracker.measurement_errors` in
    /// score.json; docs/PERFORMANCE.md).
    PerSource {
        /// A box's measurement from the ROI's LiDAR points (default 0.015).
        #[serde(default = "default_lidar_lateral")]
        lidar_lateral_m: f64,
        /// (default 0.03)
        #[serde(default = "default_lidar_range")]
        lidar_range_m: f64,
        /// A box's measurement from the depth image (default 0.015).
        #[serde(default = "default_lidar_lateral")]
        depth_image_lateral_m: f64,
        /// A box's bearing at its image's time (latency-aware; its range later, or then from the
        /// depth image), its error across the ray as an angle, rad (default 0.007): no less than
        /// `lidar_lateral_m` or `depth_image_lateral_m`, and beyond that this times the range. The
        /// boxes' error across the ray is an angle, measured 6 mrad at 2–4 m indoors and 4.4 mrad
        /// at 5 m outdoors (set above both: it repeats from box to box as the silhouette's aspect
        /// changes slowly). A whole box keeps its length: its R across also opens its gate, which
        /// then took a range from behind the drone (docs/PERFORMANCE.md); a bearing alone carries
        /// no range.
        #[serde(default = "default_bearing")]
        bearing_rad: f64,
        /// Plus `depth_image_range_per_m2`·z² (default 0.01).
        #[serde(default = "default_depth_range")]
        depth_image_range_m: f64,
        /// The stereo depth's growth with range, 1/m (default 0.004; the `stereo` depth model's
        /// ROI depth is noisier: σ 0.13 m at 3.5 m and 0.6 m at 7 m, about 0.012).
        #[serde(default = "default_depth_range_per_m2")]
        depth_image_range_per_m2: f64,
        /// A LiDAR cluster between boxes (default 0.1: its measured error is 5 cm, but it is
        /// the same from frame to frame, as the drone's aspect, so it carries less than a white
        /// 5 cm would; 0.1 measured best on the indoor scenarios). Latency-aware, the prior
        /// until the boxes measure the clusters' error across the ray.
        #[serde(default = "default_cluster")]
        cluster_lateral_m: f64,
        /// (default 0.1)
        #[serde(default = "default_cluster")]
        cluster_range_m: f64,
    },
}

fn default_r() -> f64 {
    0.1
}
fn default_lidar_lateral() -> f64 {
    0.015
}
fn default_bearing() -> f64 {
    0.007
}
fn default_lidar_range() -> f64 {
    0.03
}
fn default_depth_range() -> f64 {
    0.01
}
fn default_depth_range_per_m2() -> f64 {
    0.004
}
fn default_cluster() -> f64 {
    0.1
}

impl Default for MeasurementNoise {
    fn default() -> Self {
        MeasurementNoise::PerSource {
            lidar_lateral_m: default_lidar_lateral(),
            lidar_range_m: default_lidar_range(),
            depth_image_lateral_m: default_lidar_lateral(),
            bearing_rad: default_bearing(),
            depth_image_range_m: default_depth_range(),
            depth_image_range_per_m2: default_depth_range_per_m2(),
            cluster_lateral_m: default_cluster(),
            cluster_range_m: default_cluster(),
        }
    }
}

impl MeasurementNoise {
    /// R of a measurement from `source` at `p_cam` (camera frame), in the filter's frame, which is
    /// the camera's rotated by `rot`; `bearing_alone` for a box's bearing taken without its range.
    fn covariance(
        &self,
        source: Source,
        p_cam: &Point3<f64>,
        rot: &Matrix3<f64>,
        bearing_alone: bool,
    ) -> Matrix3<f64> {
        match *self {
            MeasurementNoise::Paper { r } => Matrix3::identity() * r,
            MeasurementNoise::PerSource {
                lidar_lateral_m,
                lidar_range_m,
                depth_image_lateral_m,
                bearing_rad,
                depth_image_range_m,
                depth_image_range_per_m2,
                cluster_lateral_m,
                cluster_range_m,
            } => {
                let z = p_cam.coords.norm().max(1e-6);
                let (lateral, range) = match source {
                    Source::Lidar => (lidar_lateral_m, lidar_range_m),
                    Source::DepthImage => (
                        depth_image_lateral_m,
                        depth_image_range_m + depth_image_range_per_m2 * z * z,
                    ),
                    Source::Cluster => (cluster_lateral_m, cluster_range_m),
                };
                let lateral = if bearing_alone { lateral.max(bearing_rad * z) } else { lateral };
                ray_covariance(&(rot * p_cam.coords / z), lateral, range)
            }
        }
    }

    /// R of a cluster corrected by the learned offset, whose error across the ray the boxes
    /// measured as `spread_m` (latency-aware; None for the paper's one R): known as well as the
    /// boxes' samples scatter about the offset, and never better than the box that corrects it.
    fn corrected_cluster(&self, ray: &Vector3<f64>, spread_m: f64) -> Option<Matrix3<f64>> {
        match *self {
            MeasurementNoise::Paper { .. } => None,
            MeasurementNoise::PerSource { lidar_lateral_m, cluster_range_m, .. } => {
                Some(ray_covariance(
                    ray,
                    (CLUSTER_R_PER_SPREAD * spread_m).max(lidar_lateral_m),
                    cluster_range_m,
                ))
            }
        }
    }

    /// The clusters' spread about their offset before any box has measured it: the one that
    /// gives them `cluster_lateral_m`.
    fn cluster_spread_prior_m(&self) -> f64 {
        match *self {
            MeasurementNoise::Paper { .. } => 0.0,
            MeasurementNoise::PerSource { cluster_lateral_m, .. } => {
                cluster_lateral_m / CLUSTER_R_PER_SPREAD
            }
        }
    }

    fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = |v: f64, key: &'static str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((key, format!("expected a positive number, found {v}")))
            }
        };
        match *self {
            MeasurementNoise::Paper { r } => positive(r, "measurement_noise.r"),
            MeasurementNoise::PerSource {
                lidar_lateral_m,
                lidar_range_m,
                depth_image_lateral_m,
                bearing_rad,
                depth_image_range_m,
                depth_image_range_per_m2,
                cluster_lateral_m,
                cluster_range_m,
            } => {
                positive(lidar_lateral_m, "measurement_noise.lidar_lateral_m")?;
                positive(lidar_range_m, "measurement_noise.lidar_range_m")?;
                positive(depth_image_lateral_m, "measurement_noise.depth_image_lateral_m")?;
                if !(bearing_rad.is_finite() && bearing_rad >= 0.0) {
                    return Err((
                        "measurement_noise.bearing_rad",
                        format!("expected a non-negative angle, found {bearing_rad}"),
                    ));
                }
                positive(depth_image_range_m, "measurement_noise.depth_image_range_m")?;
                if !(depth_image_range_per_m2.is_finite() && depth_image_range_per_m2 >= 0.0) {
                    return Err((
                        "measurement_noise.depth_image_range_per_m2",
                        format!("expected a non-negative number, found {depth_image_range_per_m2}"),
                    ));
                }
                positive(cluster_lateral_m, "measurement_noise.cluster_lateral_m")?;
                positive(cluster_range_m, "measurement_noise.cluster_range_m")
            }
        }
    }
}

/// The tracker's settings: the scenario's `[tracker]`, with `[tracker.roi]`, `[tracker.noise]`,
/// `[tracker.measurement_noise]`, `[tracker.gate]` and `[tracker.static_map]`. Each key may be
/// left out for its default (the authors' code values where the paper is silent, except where
/// this crate goes beyond the paper: the world frame, the Mahalanobis gate, R per source, the
/// static map; `frame = "camera"`, `gate = { kind = "distance" }`, `measurement_noise = { kind =
/// "paper" }` and `static_map.enabled = false` give the paper's method).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FusionConfig {
    /// Which measurements are used: `fusion` (the paper), `camera-only`, `lidar-only`.
    pub mode: Mode,
    /// The filter's frame: `world` (default) or `camera` (the paper's).
    pub frame: Frame,
    /// The ROI measurement.
    pub roi: RoiConfig,
    /// The filter's process noise Q.
    pub noise: ProcessNoise,
    /// The measurement noise R.
    pub measurement_noise: MeasurementNoise,
    /// Initial position variance of a new track, m² (default 0.1).
    pub p0_pos: f64,
    /// Initial velocity variance of a new track, m²/s² (default 1.0).
    pub p0_vel: f64,
    /// Between boxes, LiDAR points within this distance of the prediction are searched for the
    /// drone, m (default 0.3).
    pub search_radius_m: f64,
    /// While tracking, only the LiDAR returns within this distance of the prediction are looked
    /// at: measured in a box's ROI, clustered and counted into the static map, m (default 2;
    /// `inf`: the whole frame, as the paper). 2 m is past the gate's reach at the largest 1σ a track
    /// keeps (`lost_sigma_m`: √χ² · 0.45 m ≈ 1.5 m), and most of a frame's 3 600 returns are
    /// farther: looking at them all was most of an update's time.
    pub look_radius_m: f64,
    /// Points closer than this join one cluster, m (default 0.06).
    pub cluster_tolerance_m: f64,
    /// Smallest cluster taken for the drone, points (default 3).
    pub cluster_min_points: usize,
    /// Largest cluster taken for the drone, points (default 60, the authors').
    pub cluster_max_points: usize,
    /// A cluster wider than this (its largest distance from its centroid, doubled) is not the
    /// drone, m (default 0.5: the F330's 0.45 m from propeller tip to tip, and a margin).
    pub cluster_max_extent_m: f64,
    /// Which measurements are taken.
    pub gate: Gate,
    /// The map of static returns (world frame only).
    pub static_map: StaticMapConfig,
    /// Frames in a row without a measurement before the track is dropped (default 100).
    pub max_failures: u32,
    /// The track is dropped, too, when its predicted position's largest 1σ grows past this, m
    /// (default 0.45; `inf` leaves only `max_failures`, as the paper). Without it a drone that
    /// left the view is reported where it might be for two seconds, metres off (the stress
    /// suite's coasting false locks); 0.3 drops a drone in view between the learned detector's
    /// boxes at 5 m (ci/outdoor_follow: 97 % locked), 0.45 does not. It must exceed √p0_pos.
    pub lost_sigma_m: f64,
    /// Apply a box at its image's time by rolling the filter back, instead of at the next LiDAR
    /// frame as the paper does (default false; scenes/overlays/latency_aware.toml sets it with
    /// the cluster R it measured best at).
    pub latency_aware: bool,
    /// The track is dropped when no box has confirmed it for this long, s (default 1.0; `inf`:
    /// never, as the paper). LiDAR clusters alone can hold a track on a post, a trunk or a
    /// bush for good: once the track sits on it, the static map never learns it (it counts
    /// only returns away from the track). A drone in view at ≤ 8 m gets a box well within a
    /// second; a drone lost is found again by the next box.
    pub max_box_gap_s: f64,
    /// The track is dropped when its prediction has been outside the camera's image for this
    /// long, s (default 0.1; `inf`: never, as the paper). Out there no box can confirm it, and a
    /// drone that left the view at speed is metres from a constant-velocity prediction within a
    /// few tenths of a second, before its 1σ tells.
    pub max_out_of_view_s: f64,
    /// The track is dropped when its prediction, inside the camera's image and beyond the
    /// Avia's 1 m blind zone, has had no admissible LiDAR return within `search_radius_m` (nor a
    /// LiDAR measurement) for this long, s (default 0.1; `inf`: never, as the paper). The drone
    /// there returns points in nearly every frame; when none come the beams pass through the
    /// place, so the drone has left it (or the track sits on the static scene, whose returns
    /// are refused). Requiring a whole cluster instead drops drones in view at 5 m (measured:
    /// the stress suite's mean locked share 0.83 → 0.73).
    pub max_unseen_s: f64,
    /// A new track is reported once this many boxes have been taken into it, the one that
    /// started it included (default 2; 1: at once, as the paper). Until then it is tentative:
    /// filtered, never output. A single false box on a trunk or a wall otherwise starts a track
    /// that is reported metres off until a rule drops it (measured: the stress suite's flight
    /// 1, a box on the tree behind, a track 15 m off for 0.3 s).
    pub confirm_boxes: u32,
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            mode: Mode::Fusion,
            frame: Frame::default(),
            roi: RoiConfig::default(),
            noise: ProcessNoise::default(),
            measurement_noise: MeasurementNoise::default(),
            p0_pos: 0.1,
            p0_vel: 1.0,
            search_radius_m: 0.3,
            look_radius_m: 2.0,
            cluster_tolerance_m: 0.06,
            cluster_min_points: 3,
            cluster_max_points: 60,
            cluster_max_extent_m: 0.5,
            gate: Gate::default(),
            static_map: StaticMapConfig::default(),
            max_failures: 100,
            lost_sigma_m: 0.45,
            latency_aware: false,
            max_box_gap_s: 1.0,
            max_out_of_view_s: 0.1,
            max_unseen_s: 0.1,
            confirm_boxes: 2,
        }
    }
}

impl FusionConfig {
    /// The paper's method as the authors' code has it: the camera frame, R = 0.1·I for every
    /// source, the 0.8 m² distance gate, no static map, no cluster shape test.
    pub fn paper() -> Self {
        FusionConfig {
            frame: Frame::Camera,
            noise: ProcessNoise::paper(),
            measurement_noise: MeasurementNoise::Paper { r: default_r() },
            gate: Gate::Distance { m2: default_gate_m2() },
            static_map: StaticMapConfig { enabled: false, ..Default::default() },
            cluster_max_extent_m: f64::INFINITY,
            lost_sigma_m: f64::INFINITY,
            max_box_gap_s: f64::INFINITY,
            max_out_of_view_s: f64::INFINITY,
            max_unseen_s: f64::INFINITY,
            look_radius_m: f64::INFINITY,
            roi: RoiConfig {
                max_span_m: f64::INFINITY,
                min_span_m: 0.0,
                check_lidar_with_image: false,
                ..Default::default()
            },
            confirm_boxes: 1,
            ..Default::default()
        }
    }

    /// The first value out of range, as (key within `[tracker]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        self.roi.validate()?;
        self.noise.validate()?;
        self.measurement_noise.validate()?;
        self.static_map.validate()?;
        let gate = match self.gate {
            Gate::Mahalanobis { chi2 } => (chi2, "gate.chi2"),
            Gate::Distance { m2 } => (m2, "gate.m2"),
        };
        for (v, key) in [
            (self.p0_pos, "p0_pos"),
            (self.p0_vel, "p0_vel"),
            (self.search_radius_m, "search_radius_m"),
            (self.cluster_tolerance_m, "cluster_tolerance_m"),
            (self.cluster_max_extent_m, "cluster_max_extent_m"),
            (self.lost_sigma_m, "lost_sigma_m"),
            (self.max_box_gap_s, "max_box_gap_s"),
            (self.max_out_of_view_s, "max_out_of_view_s"),
            (self.max_unseen_s, "max_unseen_s"),
            (self.look_radius_m, "look_radius_m"),
            gate,
        ] {
            if !(v > 0.0)
                || v.is_nan()
                || (v.is_infinite()
                    && !matches!(
                        key,
                        "cluster_max_extent_m"
                            | "lost_sigma_m"
                            | "max_box_gap_s"
                            | "max_out_of_view_s"
                            | "max_unseen_s"
                            | "look_radius_m"
                    ))
            {
                return Err((key, format!("expected a positive number, found {v}")));
            }
        }
        if self.look_radius_m <= self.search_radius_m {
            return Err((
                "look_radius_m",
                format!(
                    "expected more than search_radius_m ({}), found {}",
                    self.search_radius_m, self.look_radius_m
                ),
            ));
        }
        if self.cluster_min_points < 1 || self.cluster_max_points < self.cluster_min_points {
            return Err((
                "cluster_max_points",
                format!(
                    "expected at least cluster_min_points (≥ 1), found {} and {}",
                    self.cluster_max_points, self.cluster_min_points
                ),
            ));
        }
        if self.confirm_boxes < 1 {
            return Err(("confirm_boxes", "expected at least 1 box".into()));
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

struct PendingBox {
    image_stamp_s: f64,
    bbox: BBox,
    depth: Option<DepthImage>,
    /// Which part of its measurement the box gives at the next frame.
    part: Part,
}

/// What of a box's measurement the filter takes. The latency-aware mode splits it: the bearing
/// lags by the detector's latency and is taken at the image's time; the range changes little
/// over it (the ROI still holds the drone's returns in the current frame) and is taken now, so
/// that it is not extrapolated over the latency by a velocity known worse than it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Part {
    Whole,
    Bearing,
    Range,
    /// Bearing and range both of the image's instant (a depth image's range), taken then.
    AtImage,
}

/// What became of a late box.
enum Late {
    /// Its bearing was taken at its image's time: its range is for the next frame.
    Applied,
    /// Newer than every frame kept: the next frame takes it whole.
    Newer,
    /// Outside the gate, or no filter then to apply it to.
    Refused,
}

/// The 1σ given to the part of a measurement that is not taken, m: large against any error,
/// small enough to keep S well conditioned.
const UNTAKEN_M: f64 = 100.0;

/// A measurement in the filter's frame, with its R there.
#[derive(Clone, Copy)]
struct Taken {
    m: Measurement,
    z: Vector3<f64>,
    r: Matrix3<f64>,
    /// The unit viewing ray to it, filter frame.
    ray: Vector3<f64>,
}

/// One LiDAR frame as the filter saw it, kept to replay after a late box.
struct Record {
    stamp_s: f64,
    /// The frame's admissible points (not in the static map), in the filter's frame.
    points: Vec<Point3<f64>>,
    /// The filter before this frame's step, and the time it is at (the previous frame's stamp,
    /// or a late box's image time after a replay).
    before: Option<(f64, KalmanFilter)>,
    taken: Option<Taken>,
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
}

/// The clusters' learned offset from the airframe's centre, and how far each box's sample has
/// strayed from it (the clusters' error left after the offset, smoothed).
#[derive(Clone, Copy)]
struct ClusterOffset {
    mean: Vector3<f64>,
    spread_m: f64,
}

impl ClusterOffset {
    /// The offset for a cluster seen along `ray` (unit): its part across that ray. It was learned
    /// across the rays of earlier boxes; as the sensor turns, the rest of it would lie along the
    /// ray and move the cluster's range, which the offset does not know (measured on a taped
    /// outdoor_follow, docs/PERFORMANCE.md: range bias +1.15 → +1.0 cm).
    ///
    /// Shrunk toward none by the share of it that its own noise explains: the mean of samples
    /// that scatter by `spread_m`, smoothed with gain g, is itself off by spread·√(g/(2−g)), so
    /// an offset no larger than that is noise, and taken whole it moves every cluster by it.
    /// Indoors the offset stands out of its noise (spread 3.8 cm at 2–4 m) and is taken nearly
    /// whole; outdoors at 5 m the boxes' samples scatter by 13 cm about a 4 cm mean, and adding it
    /// lost (measured in docs/PERFORMANCE.md).
    fn across(&self, ray: &Vector3<f64>) -> Vector3<f64> {
        let a = self.mean - ray * ray.dot(&self.mean);
        let noise2 = self.spread_m.powi(2) * OFFSET_GAIN / (2.0 - OFFSET_GAIN);
        a * (1.0 - noise2 / a.norm_squared().max(f64::MIN_POSITIVE)).max(0.0)
    }

    /// One more box's sample of the offset taken in.
    fn learn(self, sample: Vector3<f64>) -> Self {
        let spread2 = self.spread_m.powi(2)
            + ((sample - self.mean).norm_squared() - self.spread_m.powi(2)) * SPREAD_GAIN;
        ClusterOffset {
            mean: self.mean + (sample - self.mean) * OFFSET_GAIN,
            spread_m: spread2.sqrt(),
        }
    }
}

/// How long LiDAR frames are kept for a late box.
const HISTORY_S: f64 = 0.5;
/// Each box's sample moves the learned cluster offset this far toward it.
const OFFSET_GAIN: f64 = 0.3;
/// Each box's sample moves the clusters' measured spread this far toward its own.
const SPREAD_GAIN: f64 = 0.1;
/// A corrected cluster's R across the ray (1σ) per metre of the measured spread: more than one,
/// since a cluster's error changes slowly with the drone's aspect and each frame repeats much of
/// the last (2.5 puts indoor_tracking's 3.8 cm spread at the plain mode's 0.1 m).
const CLUSTER_R_PER_SPREAD: f64 = 2.5;
/// A LiDAR frame is de-skewed in this many slices of time, each with its own sensor pose.
const DESKEW_SLICES: usize = 8;
/// The Avia's blind zone, m: no return comes from nearer.
const LIDAR_BLIND_M: f64 = 1.0;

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
        }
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

    /// A gated box for the image taken at `image_stamp_s`, with the depth image aligned to it.
    pub fn on_box(&mut self, bbox: BBox, image_stamp_s: f64, depth: Option<DepthImage>) {
        let depth = depth.filter(|_| self.cfg.mode != Mode::LidarOnly);
        if self.cfg.latency_aware && self.kf.is_some() && !self.history.is_empty() {
            let b = PendingBox { image_stamp_s, bbox, depth, part: Part::Bearing };
            self.pending = match self.apply_late(&b) {
                Late::Applied => Some(PendingBox { part: Part::Range, ..b }),
                Late::Newer => Some(PendingBox { part: Part::Whole, ..b }),
                Late::Refused => return,
            };
        } else {
            self.pending = Some(PendingBox { image_stamp_s, bbox, depth, part: Part::Whole });
        }
    }

    /// A measurement in the camera frame at time t, taken into the filter's frame with its R
    /// (for a part of it, R is opened along the rest). A range alone is placed along the ray to
    /// the prediction `toward` (filter frame), not along its box's stale ray: there it would
    /// carry the drone's motion across the ray since the image into the range. A bearing whose
    /// range is the depth image's takes that range too: both are of the image's instant.
    fn take(&self, mut m: Measurement, t: f64, part: Part, toward: Option<Point3<f64>>) -> Taken {
        let part = if part == Part::Bearing && m.source == Source::DepthImage {
            Part::AtImage
        } else {
            part
        };
        let pose = self.t_f_cam(t);
        if let (Part::Range, Some(toward)) = (part, toward) {
            let at_cam = pose.map_or(toward, |p| p.inverse() * toward);
            m.p_cam = Point3::from(at_cam.coords.normalize() * m.p_cam.coords.norm());
        }
        let (z, rot) = match pose {
            Some(p) => ((p * m.p_cam).coords, *p.rotation.to_rotation_matrix().matrix()),
            None => (m.p_cam.coords, Matrix3::identity()),
        };
        let mut r = self.cfg.measurement_noise.covariance(
            m.source,
            &m.p_cam,
            &rot,
            matches!(part, Part::Bearing | Part::AtImage),
        );
        let ray = rot * m.p_cam.coords.normalize();
        if matches!(part, Part::Bearing | Part::Range) {
            let along = ray * ray.transpose();
            let untaken = if part == Part::Bearing { along } else { Matrix3::identity() - along };
            r += untaken * (UNTAKEN_M * UNTAKEN_M);
        }
        Taken { m, z, r, ray }
    }

    /// The box's ROI measurement, from the points (filter frame) seen from the camera as it was
    /// at `view_s`.
    fn box_measurement(
        &self,
        b: &PendingBox,
        points: &[Point3<f64>],
        view_s: f64,
        prediction: Option<Point3<f64>>,
    ) -> Option<Taken> {
        let pose = self.t_f_cam(view_s);
        let lidar = match (self.cfg.mode, &pose) {
            (Mode::CameraOnly, _) => None,
            (_, Some(pose)) => {
                let inv = matrix_form(&pose.inverse());
                Some(std::borrow::Cow::Owned(points.iter().map(|p| inv * p).collect::<Vec<_>>()))
            }
            (_, None) => Some(std::borrow::Cow::Borrowed(points)),
        };
        // From the box's centre to the tracked point (`roi.outline`; in the camera frame the
        // camera is taken to be level).
        let up_cam = pose.map_or(-Vector3::y(), |p| p.rotation.inverse() * Vector3::z());
        measure(&b.bbox, &self.cfg.roi, &self.k, lidar.as_deref(), b.depth.as_ref())
            .map(|m| Measurement {
                p_cam: m.p_cam - self.cfg.roi.box_centre_offset(&m.p_cam.coords, &up_cam),
                ..m
            })
            .map(|m| self.take(m, view_s, b.part, prediction))
    }

    /// A box's measurement from the image at `image_s`, taken at `now` with the camera's pose
    /// then (R per source only: the paper's R is one number). It lies off the drone's position
    /// now by the drone's motion over the latency less the camera's turning after it, as
    /// predicted: across the ray in its bearing, and along it too in a depth image's range
    /// (LiDAR's is the frame's own). R grows by that error's outer product, so that a box of a
    /// drone flying fast across the view no longer pulls the track back to where it was.
    ///
    /// A LiDAR range is the frame's own only while the drone is still in the ROI: once it has
    /// moved across the ray by the ROI's half-width since the image, the ROI's returns may come
    /// through the airframe's gaps from the background just behind it, up to the depth gap the
    /// image check lets through. So a LiDAR range behind the prediction has R along the ray grown
    /// toward that gap's square as the drone leaves the ROI (a range in front of the prediction
    /// cannot be the background, and keeps its R: grown on both sides, it cost the indoor flights
    /// their range accuracy).
    fn lagged(&self, mut t: Taken, b: &BBox, kf: &KalmanFilter, image_s: f64, now: f64) -> Taken {
        if !matches!(self.cfg.measurement_noise, MeasurementNoise::PerSource { .. }) {
            return t;
        }
        let x = kf.position();
        let then = Point3::from(x - kf.velocity() * (now - image_s).max(0.0));
        let seen = match (self.t_f_cam(image_s), self.t_f_cam(now)) {
            (Some(img), Some(cur)) => cur * img.inverse() * then,
            _ => then,
        };
        let lag = seen.coords - x;
        let error = match t.m.source {
            Source::DepthImage => lag,
            Source::Lidar | Source::Cluster => lag - t.ray * t.ray.dot(&lag),
        };
        t.r += error * error.transpose();
        if t.m.source == Source::Lidar && t.ray.dot(&(t.z - x)) > 0.0 {
            let z = t.m.p_cam.z;
            let roi_half_m = b.width().min(b.height()) * self.cfg.roi.tau / 2.0 * z / self.k.fx;
            let left = (error.norm() / roi_half_m).min(1.0);
            t.r += t.ray * t.ray.transpose() * (left * self.cfg.roi.image_depth_gap(z)).powi(2);
        }
        t
    }

    /// The strict criterion for (re)initialising: the depth must come from the sensor the mode
    /// trusts most.
    fn strict(&self, m: &Measurement) -> bool {
        match self.cfg.mode {
            Mode::CameraOnly => m.source == Source::DepthImage,
            Mode::Fusion | Mode::LidarOnly => m.source == Source::Lidar,
        }
    }

    /// The admissible LiDAR cluster nearest the prediction (filter frame), with the returns
    /// within half an airframe of it; their indices go to `last_cluster`. A cluster counts when
    /// one of its points is within the search radius, and is grown from all points within half an
    /// airframe beyond it: cut at the radius, a cluster would lean toward a prediction that is
    /// off, and hold it there.
    fn cluster_measurement(
        &mut self,
        kf: &KalmanFilter,
        points: &[Point3<f64>],
        stamp_s: f64,
    ) -> Option<Taken> {
        let pred = Point3::from(kf.position());
        let margin = if self.cfg.cluster_max_extent_m.is_finite() {
            self.cfg.cluster_max_extent_m / 2.0
        } else {
            0.0
        };
        let reach = self.cfg.search_radius_m + margin;
        let index: Vec<usize> = (0..points.len())
            .filter(|&i| (points[i] - pred).norm_squared() <= reach * reach)
            .collect();
        let near: Vec<Point3<f64>> = index.iter().map(|&i| points[i]).collect();
        let clusters = euclidean_clusters(
            &near,
            self.cfg.cluster_tolerance_m,
            self.cfg.cluster_min_points,
            self.cfg.cluster_max_points,
        );
        let extent = |c: &[usize], at: &Point3<f64>| {
            2.0 * c.iter().map(|&i| (near[i] - at).norm()).fold(0.0, f64::max)
        };
        let searched =
            |c: &[usize]| c.iter().any(|&i| (near[i] - pred).norm() <= self.cfg.search_radius_m);
        let (members, best) = clusters
            .iter()
            .filter(|c| searched(c))
            .map(|c| (c, centroid(&near, c)))
            .filter(|(c, at)| extent(c, at) <= self.cfg.cluster_max_extent_m)
            .min_by(|a, b| (a.1 - pred).norm().total_cmp(&(b.1 - pred).norm()))?;
        // The airframe's returns fall apart into arms and plates at the clustering's tolerance,
        // and a fragment's centroid is off the drone's centre by up to its half-span: the
        // measurement is all returns within half an airframe of the nearest cluster.
        let (members, best) = if self.cfg.cluster_max_extent_m.is_finite() {
            let r2 = (self.cfg.cluster_max_extent_m / 2.0).powi(2);
            let airframe: Vec<usize> =
                (0..near.len()).filter(|&i| (near[i] - best).norm_squared() <= r2).collect();
            let at = centroid(&near, &airframe);
            (airframe, at)
        } else {
            (members.clone(), best)
        };
        self.last_cluster = members.iter().map(|&j| index[j]).collect();
        // The centroid back in the camera frame: the near surface seen along the ray.
        let at_cam = self.t_f_cam(stamp_s).map_or(best, |p| p.inverse() * best);
        let ray: Vector3<f64> = at_cam.coords.normalize();
        let m = Measurement {
            p_cam: at_cam + ray * self.cfg.roi.surface_offset_m,
            source: Source::Cluster,
            samples: members.len(),
        };
        Some(self.take(m, stamp_s, Part::Whole, None))
    }

    /// The cluster measurement with the offset learned from the boxes (latency-aware only: there
    /// a box and a cluster of the same instant are at hand to learn it from). A cluster's centroid
    /// sits where the LiDAR happens to see the airframe, off its centre by an amount that changes
    /// slowly with the drone's aspect; unlearned, clusters pull the track off between boxes.
    fn corrected_cluster(
        &mut self,
        kf: &KalmanFilter,
        points: &[Point3<f64>],
        stamp_s: f64,
    ) -> Option<Taken> {
        let mut c = self.cluster_measurement(kf, points, stamp_s)?;
        if let Some(o) = self.cluster_offset {
            c.z += o.across(&c.ray);
            if let Some(r) = self.cfg.measurement_noise.corrected_cluster(&c.ray, o.spread_m) {
                c.r = r;
            }
        }
        Some(c)
    }

    /// Indices into the last LiDAR frame of the cluster the filter took, if it took one.
    pub fn cluster_points(&self) -> &[usize] {
        &self.last_cluster
    }

    fn gated(&self, kf: &KalmanFilter, t: &Taken) -> bool {
        match self.cfg.gate {
            Gate::Mahalanobis { chi2 } => kf.mahalanobis2(&t.z, &t.r) < chi2,
            Gate::Distance { m2 } => (t.z - kf.position()).norm_squared() < m2,
        }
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
            return match fresh
                .and_then(|b| self.box_measurement(b, points, b.image_stamp_s, None))
                .filter(|t| self.strict(&t.m))
            {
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
            return (Step::Lost, None);
        }
        self.kf = Some(kf);
        (step, taken)
    }

    /// Whether the LiDAR should have returns from a predicted drone (beyond its blind zone) but
    /// has none within the search radius of it.
    fn unseen(&self, prediction: &Point3<f64>, points: &[Point3<f64>], t: f64) -> bool {
        let range =
            self.t_f_cam(t).map_or(*prediction, |pose| pose.inverse() * prediction).coords.norm();
        let radius2 = self.cfg.search_radius_m * self.cfg.search_radius_m;
        range > LIDAR_BLIND_M && !points.iter().any(|p| (p - prediction).norm_squared() <= radius2)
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
        let near =
            self.kf.as_ref().filter(|_| self.cfg.look_radius_m.is_finite()).map(|kf| {
                (Point3::from(kf.position() + kf.velocity() * dt), self.cfg.look_radius_m)
            });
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
            map.observe(
                &all,
                places,
                &Point3::from(kf.position()),
                &Point3::from(sensor.translation.vector),
                stamp,
            );
        }
        if self.cfg.latency_aware {
            let points = admissible.unwrap_or(all);
            self.history.push_back(Record { stamp_s: stamp, points, before, taken });
            while self.history.front().is_some_and(|r| r.stamp_s < stamp - HISTORY_S) {
                self.history.pop_front();
            }
        }
        self.estimate(stamp, step, taken.map(|t| t.m))
    }

    fn estimate(&self, stamp_s: f64, step: Step, measurement: Option<Measurement>) -> Estimate {
        let pose = self.t_f_cam(stamp_s);
        let kf = self.kf.as_ref().filter(|_| self.boxes_taken >= self.cfg.confirm_boxes);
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

    /// Applies a box at its image's time: back to the filter before the first frame after that
    /// time, the box's measurement (from the frame nearest the image) at the image time, then the
    /// later frames' measurements again.
    fn apply_late(&mut self, b: &PendingBox) -> Late {
        let t = b.image_stamp_s;
        let Some(first_after) = self.history.iter().position(|r| r.stamp_s > t) else {
            return Late::Newer;
        };
        let nearest = (0..self.history.len())
            .min_by(|&x, &y| {
                (self.history[x].stamp_s - t).abs().total_cmp(&(self.history[y].stamp_s - t).abs())
            })
            .expect("history is not empty");
        let points = std::mem::take(&mut self.history[nearest].points);
        let m = self.box_measurement(b, &points, t, None);
        let Some((t_before, mut kf)) = self.history[first_after].before.clone() else {
            self.history[nearest].points = points;
            return Late::Refused;
        };
        kf.predict((t - t_before).max(0.0));
        // The cluster of the same instant, to learn its offset from the box.
        let stamp = self.history[nearest].stamp_s;
        let cluster = m
            .filter(|_| self.cfg.mode != Mode::CameraOnly)
            .and_then(|_| self.cluster_measurement(&kf, &points, stamp));
        self.history[nearest].points = points;
        let Some(m) = m.filter(|m| self.gated(&kf, m)) else { return Late::Refused };
        if let Some(c) = cluster {
            // Across the ray only: the box's range here is the nearest frame's, and its own
            // range is taken in the next frame (measured with scenes/overlays/latency_aware.toml
            // and the oracle: along the ray too, outdoor_follow's range RMSE 0.0233 → 0.0275 m).
            // And level only: a box's vertical centre is where the airframe's silhouette puts it
            // (2 cm below the centre level with it, `roi.outline`), no better than the cluster's.
            let d = m.z - c.z;
            let across = d - c.ray * c.ray.dot(&d);
            let up = self.t_f_cam(t).map_or(-Vector3::y(), |_| Vector3::z());
            let sample =
                across_toward_up(&c.ray, &up).map_or(across, |v| across - v * v.dot(&across));
            self.cluster_offset = Some(match self.cluster_offset {
                None => ClusterOffset {
                    mean: sample,
                    spread_m: self.cfg.measurement_noise.cluster_spread_prior_m(),
                },
                Some(o) => o.learn(sample),
            });
        }
        kf.update(&m.z, &m.r);
        self.last_box_s = self.last_box_s.max(t);
        self.boxes_taken += 1;
        // The frames since: a box's measurement stands as it was; a cluster is associated again
        // with the corrected prediction (the one taken then leaned on the uncorrected one).
        let mut history = std::mem::take(&mut self.history);
        let mut last = t;
        for r in history.iter_mut().skip(first_after) {
            r.before = Some((last, kf.clone()));
            kf.predict(r.stamp_s - last);
            if !r.taken.is_some_and(|tk| tk.m.source != Source::Cluster)
                && self.cfg.mode != Mode::CameraOnly
            {
                r.taken = self
                    .corrected_cluster(&kf, &r.points, r.stamp_s)
                    .filter(|c| self.gated(&kf, c));
            }
            if let Some(rm) = &r.taken {
                kf.update(&rm.z, &rm.r);
            }
            last = r.stamp_s;
        }
        self.history = history;
        self.kf = Some(kf);
        self.failures = 0;
        Late::Applied
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::LidarPoint;
    use nalgebra::{Isometry3, UnitQuaternion};

    /// The camera frame equals the LiDAR frame rotated as on the rig (LiDAR x → camera z).
    fn t_cam_lidar() -> RigidTransform {
        Isometry3::from_parts(
            Default::default(),
            UnitQuaternion::from_matrix(&Matrix3::new(
                0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0,
            )),
        )
    }

    /// A 20 ms LiDAR frame of points given in the camera frame.
    fn cloud(stamp: f64, points_cam: impl IntoIterator<Item = Point3<f64>>) -> PointCloud {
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
    fn frame(stamp: f64, p_cam: Option<Point3<f64>>, n: usize) -> PointCloud {
        let blob = p_cam.into_iter().flat_map(|p| {
            (0..n)
                .map(move |i| i as f64 * 2.4)
                .map(move |a| p + Vector3::new(0.04 * a.cos(), 0.02 * a.sin(), 0.0))
        });
        cloud(stamp, blob)
    }

    /// The defaults, but a track reported from its first box (the rules tested here are not
    /// about confirmation).
    fn immediate() -> FusionConfig {
        FusionConfig { confirm_boxes: 1, ..Default::default() }
    }

    fn box_around(k: &CameraIntrinsics, p: &Point3<f64>) -> BBox {
        let uv = k.project(p).unwrap();
        BBox { u0: uv.x - 40.0, v0: uv.y - 12.0, u1: uv.x + 40.0, v1: uv.y + 12.0 }
    }

    /// An offset learned across one ray, applied to a cluster seen along a ray turned 45° from
    /// it, moves the cluster across the new ray only: its range stays the LiDAR's.
    #[test]
    fn a_learned_offset_moves_a_cluster_across_its_ray_only() {
        let o = ClusterOffset { mean: Vector3::new(0.0, 0.1, 0.0), spread_m: 0.0 };
        let turned = Vector3::new(1.0, 1.0, 0.0).normalize();
        let moved = o.across(&turned);
        assert!(moved.dot(&turned).abs() < 1e-15, "along the ray: {}", moved.dot(&turned));
        assert!((moved - Vector3::new(-0.05, 0.05, 0.0)).norm() < 1e-15, "{moved:?}");
        assert_eq!(o.across(&Vector3::x()), o.mean, "across the ray it was learned on, whole");
    }

    /// A box's bearing taken alone has R across the ray as an angle's, the floor near and the
    /// bearing's error times the range beyond; a whole box keeps its length across the ray (it
    /// also opens the gate on its range); along the ray each keeps its source's.
    #[test]
    fn a_bearing_alone_is_known_as_an_angle_and_a_whole_box_as_a_length() {
        let noise = MeasurementNoise::default();
        let sigmas = |z: f64, bearing_alone: bool| {
            let r = noise.covariance(
                Source::Lidar,
                &Point3::new(0.0, 0.0, z),
                &Matrix3::identity(),
                bearing_alone,
            );
            [r[(0, 0)].sqrt(), r[(1, 1)].sqrt(), r[(2, 2)].sqrt()]
        };
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        assert!(
            close(sigmas(1.0, true), [0.015, 0.015, 0.03]),
            "at 1 m, the floor: {:?}",
            sigmas(1.0, true)
        );
        assert!(
            close(sigmas(5.0, true), [0.035, 0.035, 0.03]),
            "at 5 m, 7 mrad: {:?}",
            sigmas(5.0, true)
        );
        assert!(
            close(sigmas(5.0, false), [0.015, 0.015, 0.03]),
            "a whole box at 5 m: {:?}",
            sigmas(5.0, false)
        );
        let MeasurementNoise::PerSource {
            lidar_lateral_m,
            lidar_range_m,
            depth_image_lateral_m,
            depth_image_range_m,
            depth_image_range_per_m2,
            cluster_lateral_m,
            cluster_range_m,
            ..
        } = noise
        else {
            unreachable!()
        };
        let bad = MeasurementNoise::PerSource {
            lidar_lateral_m,
            lidar_range_m,
            depth_image_lateral_m,
            bearing_rad: -0.001,
            depth_image_range_m,
            depth_image_range_per_m2,
            cluster_lateral_m,
            cluster_range_m,
        };
        assert_eq!(bad.validate().unwrap_err().0, "measurement_noise.bearing_rad");
    }

    /// An offset no larger than the noise of its own mean is not applied; one that stands out of
    /// it is, nearly whole.
    #[test]
    fn a_learned_offset_within_its_own_noise_moves_no_cluster() {
        // Outdoors at 5 m: a 4 cm mean of samples scattered by 13 cm (its noise 5.5 cm).
        let noisy = ClusterOffset { mean: Vector3::new(0.0, 0.04, 0.0), spread_m: 0.13 };
        assert_eq!(noisy.across(&Vector3::x()), Vector3::zeros());
        // Indoors: a 10 cm mean of samples scattered by 3.8 cm (its noise 1.6 cm).
        let steady = ClusterOffset { mean: Vector3::new(0.0, 0.1, 0.0), spread_m: 0.038 };
        let moved = steady.across(&Vector3::x());
        assert!(moved.y > 0.097 && moved.y < 0.1 && moved.x == 0.0 && moved.z == 0.0, "{moved:?}");
    }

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
    fn a_cluster_measurement_takes_the_whole_airframe_not_its_nearest_fragment() {
        // The drone's returns fall into two fragments 0.2 m apart (two arms); the prediction is
        // nearer the left one. The measurement is their common centre, not the left arm.
        let k = CameraIntrinsics::D435I_640X480;
        let target = Point3::new(0.0, 0.0, 3.0);
        let arms = |t: f64| {
            let mut f = frame(t, Some(target - Vector3::new(0.1, 0.0, 0.0)), 8);
            f.points.extend(frame(t, Some(target + Vector3::new(0.1, 0.0, 0.0)), 8).points);
            f
        };
        for (extent, off) in [(0.5, 0.0), (f64::INFINITY, 0.1)] {
            let cfg = FusionConfig {
                cluster_max_extent_m: extent,
                static_map: StaticMapConfig { enabled: false, ..Default::default() },
                ..immediate()
            };
            let mut f = Fusion::new(cfg, k, t_cam_lidar());
            f.on_box(box_around(&k, &(target - Vector3::new(0.05, 0.0, 0.0))), 0.0, None);
            f.on_lidar(&arms(0.0));
            let e = f.on_lidar(&arms(0.02));
            assert_eq!(e.step, Step::Updated(Source::Cluster));
            let m = e.measurement.unwrap().p_cam;
            assert!(
                (m.x - (target.x - off)).abs() < 0.02,
                "extent {extent}: measured x {:.3}",
                m.x
            );
        }
    }

    #[test]
    fn a_cluster_outside_the_gate_is_rejected_and_a_box_without_lidar_uses_the_depth_image() {
        let k = CameraIntrinsics::D435I_640X480;
        let mut f = Fusion::new(immediate(), k, t_cam_lidar());
        let target = Point3::new(0.0, 0.0, 3.0);
        f.on_box(box_around(&k, &target), 0.0, None);
        f.on_lidar(&frame(0.0, Some(target), 8));
        // Points 2 m away are not searched; the track is only predicted.
        assert_eq!(
            f.on_lidar(&frame(0.02, Some(Point3::new(2.0, 0.0, 3.0)), 8)).step,
            Step::Predicted
        );
        let depth =
            DepthImage { stamp_s: 0.03, width: 640, height: 480, depth_mm: vec![3000; 640 * 480] };
        f.on_box(box_around(&k, &target), 0.03, Some(depth.clone()));
        assert_eq!(f.on_lidar(&frame(0.04, None, 0)).step, Step::Updated(Source::DepthImage));
        // Camera-only never initialises from LiDAR and never clusters.
        let mut c =
            Fusion::new(FusionConfig { mode: Mode::CameraOnly, ..immediate() }, k, t_cam_lidar());
        c.on_box(box_around(&k, &target), 0.0, Some(depth.clone()));
        assert_eq!(
            c.on_lidar(&frame(0.0, Some(target), 8)).step,
            Step::Initialised(Source::DepthImage)
        );
        assert_eq!(c.on_lidar(&frame(0.02, Some(target), 8)).step, Step::Predicted);
    }

    #[test]
    fn two_late_boxes_between_the_same_frames_propagate_the_filter_once() {
        // A target moving at 1 m/s; two boxes per LiDAR frame interval, each applied at its
        // image time. Propagating the filter twice over the same interval would push the
        // estimate ahead of the target.
        let k = CameraIntrinsics::D435I_640X480;
        let at = |t: f64| Point3::new(-0.5 + t, 0.0, 3.0);
        let cfg = FusionConfig {
            latency_aware: true,
            noise: ProcessNoise::WhiteAcceleration { sigma_a: 0.5 },
            measurement_noise: MeasurementNoise::Paper { r: 0.0004 },
            max_unseen_s: f64::INFINITY,
            ..Default::default()
        };
        let mut f = Fusion::new(cfg, k, t_cam_lidar());
        let depth =
            DepthImage { stamp_s: 0.0, width: 640, height: 480, depth_mm: vec![3000; 640 * 480] };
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
        // (Propagating twice would put the estimate 20 mm ahead.)
        assert!(worst < 0.007, "estimate off the moving target by {worst:.4} m");
    }

    #[test]
    fn a_late_box_with_the_depth_image_alone_gives_its_range_at_its_image_time() {
        // The drone recedes along the ray at 1.5 m/s; LiDAR sees it only in the first frames, so
        // each box's range is its depth image's, of its image 60 ms old (9 cm short of the drone
        // by the box's arrival). Taken only at the next frame as it was (the paper's timing, and
        // the latency-aware mode before), it held the track 12 cm short on average; taken at its
        // image's time as well, 7 cm.
        let k = CameraIntrinsics::D435I_640X480;
        let at = |t: f64| Point3::new(0.2, 0.0, 3.0 + 1.5 * t);
        let mut biases = [0.0, 0.0];
        for (i, aware) in [false, true].into_iter().enumerate() {
            let cfg =
                FusionConfig { latency_aware: aware, max_unseen_s: f64::INFINITY, ..immediate() };
            let mut f = Fusion::new(cfg, k, t_cam_lidar());
            let mut n = 0.0;
            for step in 0..60 {
                let t = 0.02 * step as f64;
                if step % 3 == 0 && t >= 0.06 {
                    let image_s = t - 0.06;
                    let depth = DepthImage {
                        stamp_s: image_s,
                        width: 640,
                        height: 480,
                        depth_mm: vec![(at(image_s).z * 1000.0).round() as u16; 640 * 480],
                    };
                    f.on_box(box_around(&k, &at(image_s)), image_s, Some(depth));
                }
                let e = f.on_lidar(&frame(t, (step <= 4).then(|| at(t)), 8));
                if t > 0.6 {
                    biases[i] += e.p_cam.unwrap().coords.norm() - at(t + 0.02).coords.norm();
                    n += 1.0;
                }
            }
            biases[i] /= n;
        }
        assert!(
            biases[1].abs() < 0.7 * biases[0].abs(),
            "range off the receding drone by {:+.3} m latency-aware, {:+.3} m plain",
            biases[1],
            biases[0]
        );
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
            let cfg = FusionConfig {
                latency_aware: aware,
                noise: ProcessNoise::WhiteAcceleration { sigma_a: 1.0 },
                measurement_noise: MeasurementNoise::Paper { r: 0.001 },
                ..immediate()
            };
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
        assert!(
            errors[1] < 0.5 * errors[0],
            "latency-aware {:.3} m vs paper {:.3} m",
            errors[1],
            errors[0]
        );
    }

    #[test]
    fn a_late_box_of_a_drone_crossing_the_view_does_not_pull_the_track_back() {
        // The drone crosses at 2 m/s, 3 m away; LiDAR returns from its 0.4 m airframe every
        // frame, a box every third frame from an image 80 ms old (its bearing 0.16 m behind the
        // drone). Taken as current with a box's 1.5 cm across the ray, each box pulls the track
        // back: 0.19 m off on average; with R grown by the lag, 0.05 m.
        let k = CameraIntrinsics::D435I_640X480;
        let at = |t: f64| Point3::new(-0.8 + 2.0 * t, 0.0, 3.0);
        let airframe = |t: f64| {
            cloud(
                t,
                (0..34).map(|i| {
                    at(t) + Vector3::new(-0.2 + 0.025 * (i / 2) as f64, 0.02 * (i % 2) as f64, 0.0)
                }),
            )
        };
        let mut f = Fusion::new(FusionConfig::default(), k, t_cam_lidar());
        let (mut sum, mut n) = (0.0, 0.0);
        for step in 0..40 {
            let t = 0.02 * step as f64;
            if step % 3 == 0 {
                let uv = k.project(&at(t - 0.08)).unwrap();
                f.on_box(
                    BBox { u0: uv.x - 46.0, v0: uv.y - 12.0, u1: uv.x + 46.0, v1: uv.y + 12.0 },
                    t - 0.08,
                    None,
                );
            }
            let e = f.on_lidar(&airframe(t));
            if t > 0.3 {
                sum += (e.p_cam.expect("tracking").x - at(t + 0.02).x).abs();
                n += 1.0;
            }
        }
        assert!(sum / n < 0.08, "mean error across the ray {:.3} m", sum / n);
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
    fn a_late_box_gives_its_bearing_at_its_image_time_and_its_range_now() {
        // The drone recedes along the optical axis at 1 m/s; its boxes come 60 ms late. Taken
        // whole at the image's time, the range would be extrapolated by the velocity; split, the
        // range is the current frame's and the track stays on the drone in range.
        let k = CameraIntrinsics::D435I_640X480;
        let at = |t: f64| Point3::new(0.0, 0.0, 3.0 + t);
        let cfg = FusionConfig { latency_aware: true, ..Default::default() };
        let mut f = Fusion::new(cfg, k, t_cam_lidar());
        let mut worst: f64 = 0.0;
        let mut ranges = 0;
        for step in 0..60 {
            let t = 0.02 * step as f64;
            if step % 4 == 0 && t >= 0.06 {
                f.on_box(box_around(&k, &at(t - 0.06)), t - 0.06, None);
            }
            let e = f.on_lidar(&frame(t, Some(at(t)), 8));
            ranges += (e.step == Step::Updated(Source::Lidar)) as usize;
            if t > 0.6 {
                worst = worst.max((e.p_cam.unwrap().z - at(t).z).abs());
            }
        }
        assert!(ranges > 5, "the range of each late box is taken at the next frame: {ranges}");
        assert!(worst < 0.05, "range off by {worst:.3} m");
    }

    #[test]
    fn the_cluster_offset_a_late_box_teaches_lies_across_the_ray() {
        // The ROI sees the airframe's near face at 4 m; its cluster has the arms too, out to 12 cm
        // either side and 15 cm deeper. Along the ray the box's range at its image is only the
        // nearest frame's (its own is taken in the next frame), so the offset the clusters learn
        // from the box is across the ray alone.
        let k = CameraIntrinsics::D435I_640X480;
        let target = Point3::new(0.0, 0.0, 4.0);
        let airframe = |t: f64| {
            cloud(
                t,
                (-4i32..=4).flat_map(|i| {
                    [
                        Point3::new(0.03 * i as f64, 0.0, 4.0 + 0.0375 * i.abs() as f64),
                        Point3::new(0.03 * i as f64, 0.01, 4.0),
                    ]
                }),
            )
        };
        let mut f =
            Fusion::new(FusionConfig { latency_aware: true, ..immediate() }, k, t_cam_lidar());
        for step in 0..30 {
            let t = 0.02 * step as f64;
            if step % 4 == 0 && t >= 0.06 {
                f.on_box(box_around(&k, &target), t - 0.06, None);
            }
            f.on_lidar(&airframe(t));
        }
        let offset = f.cluster_offset.expect("boxes and clusters met").mean;
        assert!(offset.dot(&target.coords.normalize()).abs() < 1e-3, "along the ray: {offset}");
    }

    #[test]
    fn a_cluster_weighs_across_the_ray_as_little_as_its_offset_from_the_boxes_is_steady() {
        // The airframe hovers 4 m out; its cluster sits 5 cm to one side of it, steadily or
        // wandering ±6 cm from frame to frame (a sparse cluster's aspect). The offset the boxes
        // teach is the same; the wandering clusters' R across the ray is the larger, by their
        // scatter.
        let k = CameraIntrinsics::D435I_640X480;
        let target = Point3::new(0.0, 0.0, 4.0);
        let lateral_r = |wander: f64| {
            let mut f =
                Fusion::new(FusionConfig { latency_aware: true, ..immediate() }, k, t_cam_lidar());
            let cluster = |step: usize| {
                target + Vector3::new(0.05 + wander * (step as f64 * 2.7).sin(), 0.0, 0.0)
            };
            let mut last = None;
            for step in 0..80 {
                let t = 0.02 * step as f64;
                if step % 4 == 0 && t >= 0.06 {
                    f.on_box(box_around(&k, &target), t - 0.06, None);
                }
                let points = frame(t, Some(cluster(step)), 12);
                f.on_lidar(&points);
                last = Some(points);
            }
            let kf = f.kf.clone().expect("tracking");
            let c = f
                .corrected_cluster(&kf, &f.frame_points(&last.unwrap(), None).1, 1.58)
                .expect("a cluster");
            let across: Vector3<f64> = Vector3::x();
            (across.dot(&(c.r * across)).sqrt(), f.cluster_offset.expect("learned").mean.x)
        };
        let (steady, steady_offset) = lateral_r(0.0);
        let (wandering, wandering_offset) = lateral_r(0.06);
        assert!(
            (steady_offset + 0.05).abs() < 0.01 && (wandering_offset + 0.05).abs() < 0.03,
            "offsets {steady_offset:.3}, {wandering_offset:.3}"
        );
        assert!(steady < 0.05, "steady clusters: R across {steady:.3} m");
        assert!(
            wandering > 2.0 * steady && wandering > 0.08,
            "wandering clusters: R across {wandering:.3} m against {steady:.3} m"
        );
    }

    #[test]
    fn a_late_box_whose_roi_the_drone_has_left_does_not_take_the_wall_behind_for_its_range() {
        // The drone crosses at 1.8 m/s, 5.5 m away and 0.27 m in front of a wall (within the
        // depth gap); LiDAR returns from its 0.12 m body every frame, a box every third frame
        // from an image 80 ms old (the first from a current one). By the frame, the drone has
        // moved 0.14 m, more than the ROI's half-width (7 cm at 5.5 m), and the ROI's returns
        // are the wall's. Taken with a box's 3 cm along the ray, each pulled the track 0.25 m back in
        // range.
        let k = CameraIntrinsics::D435I_640X480;
        let at = |t: f64| Point3::new(-1.0 + 1.8 * t, 0.0, 5.5);
        let scene = |t: f64| {
            let body = (0..12)
                .map(|i| at(t) + Vector3::new(-0.06 + 0.01 * i as f64, 0.01 * (i % 3) as f64, 0.0));
            let wall = (0..60).flat_map(|i| {
                (0..9).map(move |j| {
                    Point3::new(-1.5 + 0.05 * i as f64, -0.04 + 0.01 * j as f64, 5.77)
                })
            });
            cloud(t, body.chain(wall))
        };
        let mut f = Fusion::new(
            FusionConfig {
                static_map: StaticMapConfig { enabled: false, ..Default::default() },
                ..immediate()
            },
            k,
            t_cam_lidar(),
        );
        let (mut sum, mut n) = (0.0, 0.0);
        for step in 0..40 {
            let t = 0.02 * step as f64;
            if step % 3 == 0 {
                let image_s = if step == 0 { t } else { t - 0.08 };
                let uv = k.project(&at(image_s)).unwrap();
                f.on_box(
                    BBox { u0: uv.x - 18.0, v0: uv.y - 9.0, u1: uv.x + 18.0, v1: uv.y + 9.0 },
                    image_s,
                    None,
                );
            }
            let e = f.on_lidar(&scene(t));
            if t > 0.3 {
                sum += (e.p_cam.expect("tracking").z - at(t + 0.02).z).abs();
                n += 1.0;
            }
        }
        assert!(sum / n < 0.05, "mean error in range {:.3} m", sum / n);
    }

    /// A wall of returns 0.5 m behind a drone at 3 m, in the camera frame (z forward).
    fn wall_behind(stamp: f64, drone: Option<Point3<f64>>) -> PointCloud {
        let mut c = cloud(
            stamp,
            (0..15).flat_map(|i| {
                (0..15).map(move |j| {
                    Point3::new(-0.35 + 0.05 * i as f64, -0.35 + 0.05 * j as f64, 3.5)
                })
            }),
        );
        c.points.extend(frame(stamp, drone, 8).points);
        c
    }

    #[test]
    fn the_mahalanobis_gate_refuses_a_wall_cluster_behind_the_drone() {
        // A sure track at 3 m; the drone's returns vanish, a wall patch (one compact cluster) sits
        // 0.5 m behind it: the authors' 0.8 m² gate takes the wall, the Mahalanobis gate at χ²₃'s
        // 99 % point with a cluster's measured 4 cm σ does not. (With the defaults, σ 0.1 m and
        // χ² 30, a wall 0.5 m behind is inside the gate: there the static map refuses it.)
        let k = CameraIntrinsics::D435I_640X480;
        let target = Point3::new(0.0, 0.0, 3.0);
        let noise = MeasurementNoise::PerSource {
            lidar_lateral_m: 0.015,
            lidar_range_m: 0.03,
            depth_image_lateral_m: 0.015,
            bearing_rad: 0.007,
            depth_image_range_m: 0.01,
            depth_image_range_per_m2: 0.004,
            cluster_lateral_m: 0.04,
            cluster_range_m: 0.04,
        };
        for (gate, takes_wall) in
            [(Gate::Distance { m2: 0.8 }, true), (Gate::Mahalanobis { chi2: 11.34 }, false)]
        {
            let cfg = FusionConfig {
                gate,
                measurement_noise: noise,
                frame: Frame::Camera,
                search_radius_m: 0.6,
                cluster_max_points: 400,
                cluster_max_extent_m: f64::INFINITY,
                ..Default::default()
            };
            let mut f = Fusion::new(cfg, k, t_cam_lidar());
            for i in 0..30 {
                if i % 3 == 0 {
                    f.on_box(box_around(&k, &target), 0.02 * i as f64, None);
                }
                f.on_lidar(&frame(0.02 * i as f64, Some(target), 8));
            }
            let e = f.on_lidar(&wall_behind(0.6, None));
            assert_eq!(
                e.step == Step::Updated(Source::Cluster),
                takes_wall,
                "{gate:?}: {:?}",
                e.step
            );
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
    fn a_wide_cluster_is_not_the_drone() {
        let k = CameraIntrinsics::D435I_640X480;
        let target = Point3::new(0.0, 0.0, 3.0);
        let cfg = FusionConfig {
            gate: Gate::Distance { m2: 0.8 },
            frame: Frame::Camera,
            search_radius_m: 0.6,
            cluster_max_points: 400,
            ..immediate()
        };
        let mut f = Fusion::new(cfg, k, t_cam_lidar());
        f.on_box(box_around(&k, &target), 0.0, None);
        f.on_lidar(&frame(0.0, Some(target), 8));
        assert_eq!(
            f.on_lidar(&wall_behind(0.02, None)).step,
            Step::Predicted,
            "a 0.7 m patch is wider than the airframe"
        );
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
    fn a_look_radius_within_the_search_radius_is_refused() {
        let bad = FusionConfig { look_radius_m: 0.3, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().0, "look_radius_m");
        assert!(
            FusionConfig { look_radius_m: f64::INFINITY, ..Default::default() }.validate().is_ok()
        );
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
