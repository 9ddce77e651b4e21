//! R per source: a box's measurement has its bearing from the box and its range from LiDAR (or
//! the depth image, whose error grows as z²); a cluster's centroid is off the airframe's centre
//! across the ray by more. Each R is diagonal in (across, across, along) the viewing ray. A box
//! taken after its image has R grown by the drone's predicted motion over the latency.
//!
use nalgebra::{Matrix3, Point3, Vector3};

use super::late::CLUSTER_R_PER_SPREAD;
use super::{Fusion, Gate, MeasurementNoise, Mode, matrix_form};
use crate::cluster::{centroid, euclidean_clusters};
use crate::detect::BBox;
use crate::kalman::KalmanFilter;
use crate::roi::{Measurement, Source, measure};
use crate::sensors::DepthImage;

/// R across and along a viewing ray (unit `ray`): σ_lateral² on the two axes across it, σ_range²
/// along it.
fn ray_covariance(ray: &Vector3<f64>, lateral_m: f64, range_m: f64) -> Matrix3<f64> {
    Matrix3::identity() * (lateral_m * lateral_m)
        + ray * ray.transpose() * (range_m * range_m - lateral_m * lateral_m)
}

impl MeasurementNoise {
    /// R of a measurement from `source` at `p_cam` (camera frame), in the filter's frame, which is
    /// the camera's rotated by `rot`; `bearing_alone` for a box's bearing taken without its range.
    pub(super) fn covariance(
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
    pub(super) fn corrected_cluster(
        &self,
        ray: &Vector3<f64>,
        spread_m: f64,
    ) -> Option<Matrix3<f64>> {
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
    pub(super) fn cluster_spread_prior_m(&self) -> f64 {
        match *self {
            MeasurementNoise::Paper { .. } => 0.0,
            MeasurementNoise::PerSource { cluster_lateral_m, .. } => {
                cluster_lateral_m / CLUSTER_R_PER_SPREAD
            }
        }
    }
}

pub(super) struct PendingBox {
    pub(super) image_stamp_s: f64,
    pub(super) bbox: BBox,
    pub(super) depth: Option<DepthImage>,
    /// Which part of its measurement the box gives at the next frame.
    pub(super) part: Part,
}

/// What of a box's measurement the filter takes. The latency-aware mode splits it: the bearing
/// lags by the detector's latency and is taken at the image's time; the range changes little
/// over it (the ROI still holds the drone's returns in the current frame) and is taken now, so
/// that it is not extrapolated over the latency by a velocity known worse than it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Part {
    Whole,
    Bearing,
    Range,
    /// Bearing and range both of the image's instant (a depth image's range), taken then.
    AtImage,
    /// The bearing, its range refused: something hides the drone (occlusion.rs).
    BearingAlone,
}

/// The 1σ given to the part of a measurement that is not taken, m: large against any error,
/// small enough to keep S well conditioned.
const UNTAKEN_M: f64 = 100.0;

/// A measurement in the filter's frame, with its R there.
#[derive(Clone, Copy)]
pub(super) struct Taken {
    pub(super) m: Measurement,
    pub(super) z: Vector3<f64>,
    pub(super) r: Matrix3<f64>,
    /// The unit viewing ray to it, filter frame.
    pub(super) ray: Vector3<f64>,
}

impl Fusion {
    /// A measurement in the camera frame at time t, taken into the filter's frame with its R
    /// (for a part of it, R is opened along the rest). A range alone is placed along the ray to
    /// the prediction `toward` (filter frame), not along its box's stale ray: there it would
    /// carry the drone's motion across the ray since the image into the range. A bearing whose
    /// range is the depth image's takes that range too: both are of the image's instant.
    pub(super) fn take(
        &self,
        mut m: Measurement,
        t: f64,
        part: Part,
        toward: Option<Point3<f64>>,
    ) -> Taken {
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
            matches!(part, Part::Bearing | Part::BearingAlone | Part::AtImage),
        );
        let ray = rot * m.p_cam.coords.normalize();
        if matches!(part, Part::Bearing | Part::BearingAlone | Part::Range) {
            let along = ray * ray.transpose();
            let untaken = if part == Part::Range { Matrix3::identity() - along } else { along };
            r += untaken * (UNTAKEN_M * UNTAKEN_M);
        }
        Taken { m, z, r, ray }
    }

    /// The box's ROI measurement, from the points (filter frame) seen from the camera as it was
    /// at `view_s`.
    pub(super) fn box_measurement(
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
    pub(super) fn lagged(
        &self,
        mut t: Taken,
        b: &BBox,
        kf: &KalmanFilter,
        image_s: f64,
        now: f64,
    ) -> Taken {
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
    pub(super) fn strict(&self, m: &Measurement) -> bool {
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
    pub(super) fn cluster_measurement(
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
    pub(super) fn corrected_cluster(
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

    pub(super) fn gated(&self, kf: &KalmanFilter, t: &Taken) -> bool {
        match self.cfg.gate {
            Gate::Mahalanobis { chi2 } => kf.mahalanobis2(&t.z, &t.r) < chi2,
            Gate::Distance { m2 } => (t.z - kf.position()).norm_squared() < m2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::*;
    use super::super::*;
    use super::*;
    use crate::sensors::CameraIntrinsics;
    use crate::static_map::StaticMapConfig;
    use nalgebra::{Matrix3, Point3, Vector3};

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
        let depth = depth_of(&k, &target, 0.03);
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
}
