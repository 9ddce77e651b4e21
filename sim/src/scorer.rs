//! The tracker scored against the truth, one LiDAR frame at a time: the same scorer for the
//! live loop (`perception`) and for a recorded run tracked again (`tandem track`).
use nalgebra::{Isometry3, Point3, Vector3};
use tracker::fusion::{Estimate, Step};
use tracker::roi::Source;

use crate::mocap::Mocap;
use crate::score::{
    MeasurementError, RANGE_BANDS_M, RangeBand, TrackerScore, percentile, range_band_name,
};

/// One LiDAR frame of the tracker, for `tracker.csv`.
#[derive(Clone, Debug)]
pub struct TrackSample {
    pub t: f64,
    pub step: Step,
    /// Estimate and truth in the camera frame; the estimate is None while searching.
    pub estimate: Option<Point3<f64>>,
    pub truth: Point3<f64>,
    /// The same in the world frame, the estimate through the camera's pose.
    pub estimate_world: Option<Point3<f64>>,
    pub truth_world: Point3<f64>,
}

/// One source's measurement errors, summed.
#[derive(Clone, Copy, Default)]
struct ErrorSums {
    count: u64,
    /// Squared errors across the ray.
    across2: f64,
    /// Errors along the ray, and their squares.
    along: f64,
    along2: f64,
    /// Errors across the ray on the world's vertical.
    up: f64,
}

/// The tracker's errors against the truth, accumulated one LiDAR frame at a time.
#[derive(Default)]
pub struct TrackerScorer {
    false_lock_m: f64,
    /// Per range band: LiDAR frames, and the squared 3D errors' sum and count.
    band_frames: [u64; RANGE_BANDS_M.len()],
    band_err: [(f64, u64); RANGE_BANDS_M.len()],
    /// LiDAR frames with an estimate farther than the false-lock distance, and within it.
    false_locks: u64,
    true_locks: u64,
    frames_after_lock: u64,
    outputs: u64,
    lidar_frames: u64,
    detections: u64,
    first_lock_s: Option<f64>,
    /// Time of the last output, and the longest gap between outputs so far.
    last_output_s: Option<f64>,
    longest_outage_s: f64,
    locked_now: bool,
    sources: [u64; 3],
    measurement_err: [ErrorSums; 3],
    samples: Vec<TrackSample>,
    /// The truth chain the world-frame error is logged through; None: the simulator's truth.
    mocap: Option<Mocap>,
}

fn source_index(s: Source) -> usize {
    match s {
        Source::Lidar => 0,
        Source::DepthImage => 1,
        Source::Cluster => 2,
    }
}

impl TrackerScorer {
    /// An estimate farther than `false_lock_m` from the drone is a false lock.
    pub fn new(false_lock_m: f64) -> TrackerScorer {
        TrackerScorer { false_lock_m, ..Default::default() }
    }

    /// World-frame errors through a motion-capture truth chain.
    pub fn with_mocap(self, mocap: Option<Mocap>) -> TrackerScorer {
        TrackerScorer { mocap, ..self }
    }

    /// A LiDAR frame's estimate at time t, against the drone's true centre (world) and the
    /// camera's true pose; returns the drone's true centre in the camera frame.
    pub fn frame(
        &mut self,
        t: f64,
        est: &Estimate,
        t_world_cam: &Isometry3<f64>,
        drone: &Vector3<f64>,
    ) -> Point3<f64> {
        let truth_cam = t_world_cam.inverse() * Point3::from(*drone);
        let s = self;
        // The world frame as the log has it: through the mocap's poses where there is a chain.
        let (cam_w, drone_w) = match s.mocap.as_mut() {
            Some(m) => m.observe(t, t_world_cam, drone),
            None => (*t_world_cam, *drone),
        };
        s.lidar_frames += 1;
        s.samples.push(TrackSample {
            t,
            step: est.step,
            estimate: est.p_cam,
            truth: truth_cam,
            estimate_world: est.p_cam.map(|p| cam_w * p),
            truth_world: Point3::from(drone_w),
        });
        if est.p_cam.is_some() && s.first_lock_s.is_none() {
            s.first_lock_s = Some(t);
        }
        if let Step::Updated(src) | Step::Initialised(src) = est.step {
            let i = source_index(src);
            s.sources[i] += 1;
            if let Some(m) = est.measurement {
                let ray = truth_cam.coords.normalize();
                let e = m.p_cam - truth_cam;
                let along = e.dot(&ray);
                let across = e - ray * along;
                let up_cam = t_world_cam.rotation.inverse() * Vector3::z();
                let up =
                    tracker::roi::across_toward_up(&ray, &up_cam).map_or(0.0, |v| across.dot(&v));
                let acc = &mut s.measurement_err[i];
                acc.count += 1;
                acc.across2 += across.norm_squared();
                acc.along += along;
                acc.along2 += along * along;
                acc.up += up;
            }
        }
        let range = truth_cam.coords.norm();
        let band = RANGE_BANDS_M
            .iter()
            .position(|&(lo, hi)| lo <= range && range < hi)
            .unwrap_or(RANGE_BANDS_M.len() - 1);
        s.band_frames[band] += 1;
        if let Some(p) = est.p_cam {
            let e = (p - truth_cam).norm();
            s.band_err[band].0 += e * e;
            s.band_err[band].1 += 1;
            if e > s.false_lock_m {
                s.false_locks += 1;
            } else {
                s.true_locks += 1;
            }
        }
        // The outputs count from the first lock on.
        if s.first_lock_s.is_some() {
            s.frames_after_lock += 1;
            s.locked_now = est.p_cam.is_some();
            if s.locked_now {
                let since = s.last_output_s.unwrap_or(t);
                s.longest_outage_s = s.longest_outage_s.max(t - since);
                s.last_output_s = Some(t);
                s.outputs += 1;
            }
        }
        truth_cam
    }

    /// A gated box reached the tracker.
    pub fn detection(&mut self) {
        self.detections += 1;
    }

    pub fn lidar_frames(&self) -> u64 {
        self.lidar_frames
    }

    pub fn samples(&self) -> &[TrackSample] {
        &self.samples
    }

    /// The score over a run of `sim_seconds` whose LiDAR ran at `lidar_hz`.
    pub fn score(
        &self,
        mode: &str,
        sim_seconds: f64,
        lidar_hz: f64,
        reinit_count: u32,
    ) -> TrackerScore {
        let s = self;
        // None without a single estimate: no error to report (and a threshold on it fails).
        let per_axis = |e: &[[f64; 3]], f: &dyn Fn(&[[f64; 3]], usize) -> f64| {
            (!e.is_empty()).then(|| [f(e, 0), f(e, 1), f(e, 2)])
        };
        let rmse = |e: &[[f64; 3]], k: usize| {
            (e.iter().map(|x| x[k] * x[k]).sum::<f64>() / e.len() as f64).sqrt()
        };
        let median_abs = |e: &[[f64; 3]], k: usize| {
            percentile(&e.iter().map(|x| x[k].abs()).collect::<Vec<_>>(), 50.0)
        };
        let tracked_s = s.first_lock_s.map_or(0.0, |t0| (sim_seconds - t0).max(1e-9));
        let updates = s.sources.iter().sum::<u64>().max(1) as f64;
        let frames = s.lidar_frames.max(1) as f64;
        // The outputs' errors (every frame with an estimate is after the first lock).
        let errors = |e: &dyn Fn(&TrackSample) -> Option<Vector3<f64>>| -> Vec<[f64; 3]> {
            s.samples.iter().filter_map(e).map(|e| [e.x, e.y, e.z]).collect()
        };
        let err_cam = errors(&|x| x.estimate.map(|p| p - x.truth));
        let err_world = errors(&|x| x.estimate_world.map(|p| p - x.truth_world));
        let rx = per_axis(&err_cam, &rmse);
        let errors_3d: Vec<f64> =
            err_cam.iter().map(|e| (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()).collect();
        TrackerScore {
            mode: mode.into(),
            rmse_3d_m: rx.map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()),
            rmse_xyz_m: rx,
            median_abs_xyz_m: per_axis(&err_cam, &median_abs),
            world_rmse_xyz_m: per_axis(&err_world, &rmse),
            world_median_abs_xyz_m: per_axis(&err_world, &median_abs),
            p95_error_m: (!errors_3d.is_empty()).then(|| percentile(&errors_3d, 95.0)),
            output_rate_hz: if tracked_s > 0.0 { s.outputs as f64 / tracked_s } else { 0.0 },
            lidar_rate_hz: s.lidar_frames as f64 / sim_seconds.max(1e-9),
            detection_rate_hz: s.detections as f64 / sim_seconds.max(1e-9),
            time_to_lock_s: s.first_lock_s,
            locked_fraction: s.outputs as f64 / s.frames_after_lock.max(1) as f64,
            false_lock_fraction: s.false_locks as f64 / frames,
            true_lock_fraction: s.true_locks as f64 / frames,
            reinit_count,
            // A gap still open at the end counts too; without any estimate, the whole run.
            longest_outage_s: match s.last_output_s {
                Some(t) => s.longest_outage_s.max(sim_seconds - t),
                None => sim_seconds,
            },
            locked_at_end: s.locked_now,
            source_fraction: s.sources.map(|n| n as f64 / updates),
            range_bands: RANGE_BANDS_M
                .iter()
                .enumerate()
                .map(|(i, &b)| {
                    let (sq, n) = s.band_err[i];
                    (
                        range_band_name(b),
                        RangeBand {
                            seconds: s.band_frames[i] as f64 / lidar_hz,
                            rmse_3d_m: (n > 0).then(|| (sq / n as f64).sqrt()),
                        },
                    )
                })
                .collect(),
            measurement_errors: [Source::Lidar, Source::DepthImage, Source::Cluster]
                .into_iter()
                .filter_map(|src| {
                    let sums = s.measurement_err[source_index(src)];
                    let n = sums.count;
                    let mean = sums.along / n.max(1) as f64;
                    (n > 0).then(|| {
                        let e = MeasurementError {
                            count: n,
                            lateral_rms_m: (sums.across2 / (2 * n) as f64).sqrt(),
                            vertical_bias_m: sums.up / n as f64,
                            range_bias_m: mean,
                            range_std_m: (sums.along2 / n as f64 - mean * mean).max(0.0).sqrt(),
                        };
                        (src.name().to_string(), e)
                    })
                })
                .collect(),
        }
    }
}
