//! Scores of a run against the simulator's ground truth. `score.json` holds only numbers that are
//! a function of the scenario and seed (bit-identical across runs); wall-clock figures are kept
//! apart in `timing.json`.
use serde::Serialize;

/// Root-mean-square and maximum of a stream of errors.
#[derive(Clone, Debug, Default)]
pub struct ErrorStats {
    sum_sq: f64,
    max: f64,
    n: u64,
}

impl ErrorStats {
    pub fn add(&mut self, e: f64) {
        self.sum_sq += e * e;
        self.max = self.max.max(e.abs());
        self.n += 1;
    }
    pub fn rmse(&self) -> f64 {
        if self.n == 0 { 0.0 } else { (self.sum_sq / self.n as f64).sqrt() }
    }
    pub fn max(&self) -> f64 {
        self.max
    }
    pub fn count(&self) -> u64 {
        self.n
    }
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct UavScore {
    /// Position error against the flight reference, over the scored part of the run.
    pub reference_rmse_m: f64,
    pub max_error_m: f64,
    pub max_tilt_deg: f64,
    pub scored_fraction: f64,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct UgvScore {
    /// Achieved forward speed against the command after the robot's acceleration limits.
    pub speed_error_rmse_mps: f64,
    pub yaw_rate_error_rmse_radps: f64,
    pub distance_m: f64,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct LidarScore {
    pub pattern: String,
    pub frames: u64,
    pub points_per_frame: f64,
    /// Returns from the drone per frame (ground truth: the geom each ray hit).
    pub drone_points_per_frame: f64,
}

/// The drone's range bands (metres from the camera) the tracker's error is split by.
pub const RANGE_BANDS_M: [(f64, f64); 5] =
    [(0.0, 2.0), (2.0, 4.0), (4.0, 6.0), (6.0, 8.0), (8.0, f64::INFINITY)];

/// A band's name in the score: "0-2", ..., "8-" (the last is open).
pub fn range_band_name(band: (f64, f64)) -> String {
    if band.1.is_finite() { format!("{}-{}", band.0, band.1) } else { format!("{}-", band.0) }
}

/// The time the drone spent at one range band and the tracker's error there.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RangeBand {
    /// LiDAR frames with the drone at this range, as seconds.
    pub seconds: f64,
    /// 3D RMSE of the estimates while it was; null with none.
    pub rmse_3d_m: Option<f64>,
}

/// The tracker against the truth. The error figures are over the frames after its first lock,
/// and null when it never gave an estimate: a run without one has no error to report, and any
/// threshold on them fails.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct TrackerScore {
    pub mode: String,
    pub rmse_3d_m: Option<f64>,
    /// Camera optical frame (x right, y down, z forward).
    pub rmse_xyz_m: Option<[f64; 3]>,
    pub median_abs_xyz_m: Option<[f64; 3]>,
    pub world_rmse_xyz_m: Option<[f64; 3]>,
    pub world_median_abs_xyz_m: Option<[f64; 3]>,
    /// 95th percentile of the 3D error.
    pub p95_error_m: Option<f64>,
    pub output_rate_hz: f64,
    pub lidar_rate_hz: f64,
    pub detection_rate_hz: f64,
    pub time_to_lock_s: Option<f64>,
    pub locked_fraction: f64,
    /// Share of the run's LiDAR frames with an estimate more than `score.false_lock_m` from the
    /// drone (a track on the background reported as a lock), and within it.
    pub false_lock_fraction: f64,
    pub true_lock_fraction: f64,
    pub reinit_count: u32,
    /// Longest time after the first lock without an estimate (lost, or no LiDAR frames); the
    /// whole run when there never was one.
    pub longest_outage_s: f64,
    /// Whether the run ended with an estimate (re-locked after a dropout).
    pub locked_at_end: bool,
    /// Share of updates by measurement source: lidar (ROI), depth image (ROI), LiDAR cluster.
    pub source_fraction: [f64; 3],
    /// Time and 3D RMSE per range band of the drone (`RANGE_BANDS_M`), by `range_band_name`.
    pub range_bands: std::collections::BTreeMap<String, RangeBand>,
    /// The errors of the measurements the filter took, by source (`lidar`, `depth-image`,
    /// `cluster`), against the truth at the LiDAR frame that took them: what R should be.
    pub measurement_errors: std::collections::BTreeMap<String, MeasurementError>,
}

/// One source's measurement errors, split across and along the camera's viewing ray.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MeasurementError {
    pub count: u64,
    /// RMS of the error across the ray (both axes together, per axis), m.
    pub lateral_rms_m: f64,
    /// Mean of the error across the ray along the world's vertical (positive: above the drone),
    /// m: where a box's centre sits on the airframe (`tracker.roi.outline`).
    pub vertical_bias_m: f64,
    /// Mean and standard deviation of the error along the ray (positive: behind the drone), m.
    pub range_bias_m: f64,
    pub range_std_m: f64,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FollowScore {
    /// Horizontal UGV–drone distance against the stand-off the follower keeps (`follow.standoff_m`,
    /// or farther to keep a high drone in view: `follow.keep_in_view`).
    pub distance_error_rmse_m: f64,
    /// Frames with the drone's centre inside the camera image.
    pub in_fov_fraction: f64,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Score {
    pub scenario: String,
    pub seed: u64,
    pub sim_seconds: f64,
    pub uav: UavScore,
    pub ugv: UgvScore,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lidar: Option<LidarScore>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracker: Option<TrackerScore>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub follow: Option<FollowScore>,
}

impl Score {
    /// The keys an `[expect]` threshold can name in a run with these sections: every number (or
    /// boolean) of its score, dotted (`tracker.rmse_3d_m`).
    pub fn threshold_keys(lidar: bool, tracker: bool, follow: bool) -> Vec<String> {
        let template = Score {
            scenario: String::new(),
            seed: 0,
            sim_seconds: 0.0,
            uav: UavScore {
                reference_rmse_m: 0.0,
                max_error_m: 0.0,
                max_tilt_deg: 0.0,
                scored_fraction: 0.0,
            },
            ugv: UgvScore {
                speed_error_rmse_mps: 0.0,
                yaw_rate_error_rmse_radps: 0.0,
                distance_m: 0.0,
            },
            lidar: lidar.then(|| LidarScore {
                pattern: String::new(),
                frames: 0,
                points_per_frame: 0.0,
                drone_points_per_frame: 0.0,
            }),
            tracker: tracker.then(|| TrackerScore {
                mode: String::new(),
                rmse_3d_m: Some(0.0),
                rmse_xyz_m: Some([0.0; 3]),
                median_abs_xyz_m: Some([0.0; 3]),
                world_rmse_xyz_m: Some([0.0; 3]),
                world_median_abs_xyz_m: Some([0.0; 3]),
                p95_error_m: Some(0.0),
                output_rate_hz: 0.0,
                lidar_rate_hz: 0.0,
                detection_rate_hz: 0.0,
                time_to_lock_s: Some(0.0),
                locked_fraction: 0.0,
                false_lock_fraction: 0.0,
                true_lock_fraction: 0.0,
                reinit_count: 0,
                longest_outage_s: 0.0,
                locked_at_end: false,
                source_fraction: [0.0; 3],
                range_bands: RANGE_BANDS_M
                    .iter()
                    .map(|&b| {
                        (range_band_name(b), RangeBand { seconds: 0.0, rmse_3d_m: Some(0.0) })
                    })
                    .collect(),
                measurement_errors: Default::default(),
            }),
            follow: follow
                .then_some(FollowScore { distance_error_rmse_m: 0.0, in_fov_fraction: 0.0 }),
        };
        fn walk(prefix: &str, v: &serde_json::Value, out: &mut Vec<String>) {
            match v {
                serde_json::Value::Object(m) => m.iter().for_each(|(k, v)| {
                    walk(
                        &if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") },
                        v,
                        out,
                    )
                }),
                serde_json::Value::Number(_) | serde_json::Value::Bool(_) => {
                    out.push(prefix.to_string())
                }
                _ => {}
            }
        }
        let mut keys = Vec::new();
        walk("", &serde_json::to_value(&template).expect("a score serialises"), &mut keys);
        keys
    }
}

/// The p-th percentile (0–100) of unsorted samples; 0 when there are none.
pub fn percentile(samples: &[f64], p: f64) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let mut s = samples.to_vec();
    s.sort_by(f64::total_cmp);
    s[(((s.len() - 1) as f64) * p / 100.0).round() as usize]
}

#[derive(Clone, Debug, Serialize)]
pub struct Timing {
    pub wall_seconds: f64,
    pub realtime_factor: f64,
    pub physics_steps_per_s: f64,
    /// Wall time of one tracker step (one LiDAR frame), microseconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracker_update_us_p50: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracker_update_us_p99: Option<f64>,
    /// Share of the loop's wall time per stage (physics, render, ray_casting, detector, tracker,
    /// logging). The learned detector runs on its own thread: its stage is the loop's wait for it.
    pub stage_share: std::collections::BTreeMap<String, f64>,
    /// The detector's own working time over the run's wall time (beside the loop, for the
    /// learned model).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detector_busy_fraction: Option<f64>,
}
