//! The paper applies a box to the next LiDAR frame after it arrives; `latency_aware` instead
//! applies its bearing at its image's timestamp, against the LiDAR frame nearest that time, by
//! rolling the filter back and replaying the frames since, and its range from its ROI in the next
//! frame (LiDAR's range does not lag; extrapolated from the image's time by the filter's velocity,
//! it would). A depth image's range is of the image's instant, like the bearing: when the ROI
//! holds no LiDAR then, it is taken with the bearing at the image's time (R across as the bearing
//! alone's), and the next frame takes its range again if its ROI holds no LiDAR either, as the
//! plain mode does, with R grown by the lag. That counts one range twice, and the second is stale,
//! and outdoor_follow did worse without it: taken once only, by 3 mm on seed 1; carried to now by
//! the range change the filter predicts, on 9 seeds of 12 (docs/notes/2026-12-23-a-late-boxs-depth-image-range-at-its-image-time.md). A
//! box and the cluster of its instant teach the clusters between boxes their offset from the
//! airframe's centre, across the ray and level (the box's vertical centre is the silhouette's),
//! and each cluster takes the part of it across its own ray, shrunk by the share of it that the
//! noise of its own mean explains (outdoors at 5 m, all of it). How far the boxes'
//! samples scatter about that offset is the corrected clusters' error across the ray, and sets
//! their R there: 0.1 m indoors at 2–4 m, where the airframe returns hundreds of points a frame;
//! 0.35 m outdoors at 5 m, where it returns a dozen.
use nalgebra::{Point3, Vector3};

use super::measure::{Part, PendingBox, Taken};
use super::{Fusion, Mode};
use crate::kalman::KalmanFilter;
use crate::roi::{Source, across_toward_up};

/// What became of a late box.
enum Late {
    /// Its bearing was taken at its image's time: its range is for the next frame.
    Applied,
    /// Newer than every frame kept: the next frame takes it whole.
    Newer,
    /// Outside the gate, or no filter then to apply it to.
    Refused,
}

/// One LiDAR frame as the filter saw it, kept to replay after a late box.
pub(super) struct Record {
    pub(super) stamp_s: f64,
    /// The frame's admissible points (not in the static map), in the filter's frame.
    pub(super) points: Vec<Point3<f64>>,
    /// The filter before this frame's step, and the time it is at (the previous frame's stamp,
    /// or a late box's image time after a replay).
    pub(super) before: Option<(f64, KalmanFilter)>,
    pub(super) taken: Option<Taken>,
}

/// The clusters' learned offset from the airframe's centre, and how far each box's sample has
/// strayed from it (the clusters' error left after the offset, smoothed).
#[derive(Clone, Copy)]
pub(super) struct ClusterOffset {
    mean: Vector3<f64>,
    pub(super) spread_m: f64,
}

impl ClusterOffset {
    /// The offset for a cluster seen along `ray` (unit): its part across that ray. It was learned
    /// across the rays of earlier boxes; as the sensor turns, the rest of it would lie along the
    /// ray and move the cluster's range, which the offset does not know (measured on a taped
    /// outdoor_follow, docs/notes/2026-12-21-the-latency-aware-mode-outdoors-three-tries.md: range bias +1.15 → +1.0 cm).
    ///
    /// Shrunk toward none by the share of it that its own noise explains: the mean of samples
    /// that scatter by `spread_m`, smoothed with gain g, is itself off by spread·√(g/(2−g)), so
    /// an offset no larger than that is noise, and taken whole it moves every cluster by it.
    /// Indoors the offset stands out of its noise (spread 3.8 cm at 2–4 m) and is taken nearly
    /// whole; outdoors at 5 m the boxes' samples scatter by 13 cm about a 4 cm mean, and adding it
    /// lost (measured in docs/notes/2026-12-21-the-follower-deadlock-mended-the-offset-shrunk.md).
    pub(super) fn across(&self, ray: &Vector3<f64>) -> Vector3<f64> {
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
pub(super) const HISTORY_S: f64 = 0.5;
/// Each box's sample moves the learned cluster offset this far toward it.
const OFFSET_GAIN: f64 = 0.3;
/// Each box's sample moves the clusters' measured spread this far toward its own.
const SPREAD_GAIN: f64 = 0.1;
/// A corrected cluster's R across the ray (1σ) per metre of the measured spread: more than one,
/// since a cluster's error changes slowly with the drone's aspect and each frame repeats much of
/// the last (2.5 puts indoor_tracking's 3.8 cm spread at the plain mode's 0.1 m).
pub(super) const CLUSTER_R_PER_SPREAD: f64 = 2.5;

impl Fusion {
    /// A box in the latency-aware mode: its bearing applied at its image's time and its range
    /// left for the next frame; left whole for the next frame when it is newer than every frame
    /// kept or there is no track to apply it to; None when it is refused.
    pub(super) fn late_box(&mut self, b: PendingBox) -> Option<PendingBox> {
        if self.kf.is_none() || self.history.is_empty() {
            return Some(b);
        }
        let b = PendingBox { part: Part::Bearing, ..b };
        match self.apply_late(&b) {
            Late::Applied => Some(PendingBox { part: Part::Range, ..b }),
            Late::Newer => Some(PendingBox { part: Part::Whole, ..b }),
            Late::Refused => None,
        }
    }

    /// A frame as the filter saw it, kept for `HISTORY_S` to replay after a late box.
    pub(super) fn remember(&mut self, r: Record) {
        let stamp = r.stamp_s;
        self.history.push_back(r);
        while self.history.front().is_some_and(|r| r.stamp_s < stamp - HISTORY_S) {
            self.history.pop_front();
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
        let m = m.and_then(|m| self.unoccluded(m, b, &kf, t));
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
    use super::super::testing::*;
    use super::super::*;
    use super::*;
    use crate::kalman::ProcessNoise;
    use crate::sensors::{CameraIntrinsics, DepthImage};
    use crate::static_map::StaticMapConfig;
    use nalgebra::{Point3, Vector3};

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
                    let depth = depth_of(&k, &at(image_s), image_s);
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
}
