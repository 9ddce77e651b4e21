//! The tracker's settings: the scenario's `[tracker]` and its tables, each key's default in
//! its type's `Default`.
use crate::kalman::ProcessNoise;
use crate::roi::RoiConfig;
use crate::static_map::StaticMapConfig;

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

/// Which of an image's gated boxes the tracker weighs.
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
pub enum Boxes {
    /// Every box: the track takes the one nearest its predicted bearing, the others are rival
    /// hypotheses (rivals.rs).
    #[default]
    All,
    /// The most confident only, as the paper: one confident false box hides the drone's.
    MostConfident,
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
    /// scenarios, docs/notes/2026-12-16-tandems-tracker-against-the-papers-and-the-600-s-follow.md).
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
    /// score.json; docs/notes/2026-12-16-tandems-tracker-against-the-papers-and-the-600-s-follow.md).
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
        /// then took a range from behind the drone (docs/notes/2026-12-21-a-late-boxs-bearing-known-as-an-angle.md); a bearing alone carries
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
    pub(super) fn validate(&self) -> Result<(), (&'static str, String)> {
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
    /// Which of an image's gated boxes are weighed: `all` (default) or `most-confident` (the
    /// paper's).
    pub boxes: Boxes,
    /// A track or rival counts as moving once its estimate has been this far from where it
    /// was, beyond twice its 1σ, m (default 0.15; 0: everything moves, as the paper). Where rivals contest a track,
    /// or it starts where a thing that never moved was boxed, it is reported only once it
    /// moves, and a still track yields to a moving rival (rivals.rs): the gated boxes of a static
    /// thing stay within 5 cm of their first place, a flying drone leaves it within a few boxes.
    pub still_m: f64,
    /// Take a box's bearing alone, not its range, when its ROI's range is nearer than the
    /// prediction's by more than `occlusion_sigmas` of their uncertainty or the box is smaller
    /// than the airframe at the predicted range (default true; false: the paper, occlusion.rs).
    pub occlusion: bool,
    /// (default 3)
    pub occlusion_sigmas: f64,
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
    /// LiDAR's blind zone (the Avia's 1 m), has had no admissible LiDAR return within `search_radius_m` (nor a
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
            boxes: Boxes::default(),
            still_m: 0.15,
            occlusion: true,
            occlusion_sigmas: 3.0,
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
        if !(self.still_m.is_finite() && self.still_m >= 0.0) {
            return Err((
                "still_m",
                format!("expected a distance of 0 or more, found {}", self.still_m),
            ));
        }
        if !(self.occlusion_sigmas.is_finite() && self.occlusion_sigmas > 0.0) {
            return Err((
                "occlusion_sigmas",
                format!("expected a positive number, found {}", self.occlusion_sigmas),
            ));
        }
        if self.look_radius_m <= self.search_radius_m {
            return Err((
                "look_radius_m/search_radius_m",
                format!(
                    "expected look_radius_m above search_radius_m, found look_radius_m = {} and search_radius_m = {}",
                    self.look_radius_m, self.search_radius_m
                ),
            ));
        }
        // A new track starts with σ = √p0_pos: a loss radius within it drops every track at once.
        if self.lost_sigma_m <= self.p0_pos.sqrt() {
            return Err((
                "lost_sigma_m/p0_pos",
                format!(
                    "expected lost_sigma_m above √p0_pos (a new track's 1σ), found lost_sigma_m = {} and √p0_pos = {:.4}",
                    self.lost_sigma_m,
                    self.p0_pos.sqrt()
                ),
            ));
        }
        if self.cluster_min_points < 1 || self.cluster_max_points < self.cluster_min_points {
            return Err((
                "cluster_max_points/cluster_min_points",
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_look_radius_within_the_search_radius_is_refused() {
        let bad = FusionConfig { look_radius_m: 0.3, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().0, "look_radius_m/search_radius_m");
        assert!(
            FusionConfig { look_radius_m: f64::INFINITY, ..Default::default() }.validate().is_ok()
        );
    }
}
