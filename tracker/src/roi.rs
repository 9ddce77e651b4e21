//! 3D position estimation from a box (paper §4.3): the region of interest is the box scaled by τ
//! about its centre; its depth comes from the LiDAR points projected into it with the extrinsic
//! (preferred) or from the aligned depth image, each with outliers rejected before averaging; the
//! ROI centre back-projected at that depth is the measurement, in the camera frame.
//! Outliers: a small airframe lets the background through its gaps, so samples behind it can
//! outnumber those on it. The depth is the mean of the nearest compact group of samples (the
//! object in front), after dropping samples far from that group's median, and samples nearer than
//! the box's size allows the airframe to be (`min_span_m`: an occluder in front of the drone).
use nalgebra::{Point3, Vector3};

use crate::detect::BBox;
use crate::sensors::{CameraIntrinsics, DepthImage, PointCloud, RigidTransform};

/// Where a measurement's depth came from (or how a track step was made).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Source {
    /// LiDAR points inside the ROI.
    Lidar,
    /// The aligned depth image inside the ROI.
    DepthImage,
    /// A LiDAR cluster found near the predicted track (no fresh box).
    Cluster,
}

impl Source {
    /// `lidar`, `depth-image`, `cluster`: as in tracker.csv and score.json.
    pub fn name(&self) -> &'static str {
        match self {
            Source::Lidar => "lidar",
            Source::DepthImage => "depth-image",
            Source::Cluster => "cluster",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    pub p_cam: Point3<f64>,
    pub source: Source,
    /// Samples behind the depth (points or pixels).
    pub samples: usize,
}

/// Settings of the ROI measurement: the scenario's `[tracker.roi]`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RoiConfig {
    /// ROI = box scaled by τ about its centre (default 0.25, the paper; the authors' code 0.30).
    pub tau: f64,
    /// Fewer LiDAR points than this in the ROI: use the depth image (default 2).
    pub min_lidar_points: usize,
    /// Samples further than this many scaled MADs from the median are outliers (default 3).
    pub outlier_mads: f64,
    /// Sorted depths more than this apart start a new group (foreground vs background), m
    /// (default 0.15).
    pub depth_gap_m: f64,
    /// In the depth image the gap grows by this times z², 1/m (default 0.0042, the D435i's
    /// per-pixel σ_z = z²·s/(f·B) with s = 0.08): a stereo matcher's depths of one surface
    /// 7 m out spread over half a metre, and a fixed gap splits them.
    pub depth_gap_per_m2: f64,
    /// Pushes the measurement this far along the viewing ray: LiDAR and depth see the airframe's
    /// near surface, not its centre (paper-notes), m (default 0 = the paper's plain mean).
    pub surface_offset_m: f64,
    /// The airframe's outline about the point the truth tracks (VICON's), as the extreme points
    /// of its silhouette: each [horizontal reach, height], m (default none: the box's centre is
    /// that point, as the paper). A box spans the silhouette, and its centre moves with the view:
    /// level with an F330, whose legs reach 10 cm below its centre and its GPS mast 6 cm above,
    /// the box's centre is 1.8 cm low; 20° below it, the propeller disks lift the box's top and
    /// the centre is within 3 mm (`vertical_bias_m` in score.json's `measurement_errors`). It
    /// describes exact boxes (the oracle's); the learned detector's box centre moves with the
    /// flight (0.5 to 2.1 cm low indoors, docs/notes/2026-12-17-where-a-boxs-centre-sits-on-the-airframe.md), so no shipped scenario sets it.
    pub outline: Vec<[f64; 2]>,
    /// A depth at which the box would be wider or taller than this is refused, m: the drone
    /// cannot be that far, so the depth is the background seen past it (default 0.8: the
    /// F330's 0.53 m from prop tip to prop tip, and half again for a loose box; `inf` = the
    /// paper, which takes any depth).
    pub max_span_m: f64,
    /// Samples nearer than the depth at which the box's wider side would span less than this are
    /// dropped before the nearest group is taken, m: no airframe is that small, so they are
    /// something between the camera and the drone (a cone, a branch, a chair's back), and the
    /// drone's own samples lie behind them (default 0.2: an F330 seen from any side spans 0.33 m
    /// or more, and a tight box cuts some of it; 0 = the paper, which takes the nearest group).
    /// Without it, a drone 10 m away beyond a traffic cone was tracked on the cone at 3 m for the
    /// whole run, every box confirming the track.
    pub min_span_m: f64,
    /// A LiDAR depth behind the depth image's in the same ROI by more than the image's depth
    /// gap is refused, and the image's taken (default true; false: the paper). The depth image
    /// is of the box's own instant, the LiDAR frame of a later one: when the drone has moved
    /// out of the ROI since, the ROI's returns come from the wall behind it.
    pub check_lidar_with_image: bool,
}

impl Default for RoiConfig {
    fn default() -> Self {
        RoiConfig {
            tau: 0.25,
            min_lidar_points: 2,
            outlier_mads: 3.0,
            depth_gap_m: 0.15,
            depth_gap_per_m2: 0.0042,
            surface_offset_m: 0.0,
            outline: Vec::new(),
            max_span_m: 0.8,
            min_span_m: 0.2,
            check_lidar_with_image: true,
        }
    }
}

/// The unit vector across the viewing ray `ray` (a unit vector) toward the world's `up`; None
/// when the ray is vertical.
pub fn across_toward_up(ray: &Vector3<f64>, up: &Vector3<f64>) -> Option<Vector3<f64>> {
    (up - ray * ray.dot(up)).try_normalize(1e-9)
}

impl RoiConfig {
    /// The first value out of range, as (key within `[tracker]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.tau.is_finite() && self.tau > 0.0 && self.tau <= 1.0) {
            return Err(("roi.tau", format!("expected a scale in (0, 1], found {}", self.tau)));
        }
        if self.min_lidar_points < 1 {
            return Err(("roi.min_lidar_points", "expected at least 1 point".into()));
        }
        if !(self.outlier_mads.is_finite() && self.outlier_mads > 0.0) {
            return Err((
                "roi.outlier_mads",
                format!("expected a positive number, found {}", self.outlier_mads),
            ));
        }
        if !(self.depth_gap_m.is_finite() && self.depth_gap_m > 0.0) {
            return Err((
                "roi.depth_gap_m",
                format!("expected a positive distance, found {}", self.depth_gap_m),
            ));
        }
        if !(self.depth_gap_per_m2.is_finite() && self.depth_gap_per_m2 >= 0.0) {
            return Err((
                "roi.depth_gap_per_m2",
                format!("expected a non-negative number, found {}", self.depth_gap_per_m2),
            ));
        }
        if !(self.surface_offset_m.is_finite() && self.surface_offset_m.abs() <= 0.5) {
            return Err((
                "roi.surface_offset_m",
                format!("expected at most 0.5 m either way, found {}", self.surface_offset_m),
            ));
        }
        if let Some([reach, height]) = self.outline.iter().find(|[r, h]| {
            !(r.is_finite() && *r >= 0.0 && *r <= 2.0 && h.is_finite() && h.abs() <= 2.0)
        }) {
            return Err((
                "roi.outline",
                format!(
                    "expected [horizontal reach 0 to 2 m, height within 2 m] pairs, found [{reach}, {height}]"
                ),
            ));
        }
        if !(self.max_span_m > 0.0) {
            return Err((
                "roi.max_span_m",
                format!("expected a positive distance or inf, found {}", self.max_span_m),
            ));
        }
        if !(self.min_span_m >= 0.0 && self.min_span_m < self.max_span_m) {
            return Err((
                "roi.min_span_m",
                format!(
                    "expected a distance from 0 to below roi.max_span_m ({}), found {}",
                    self.max_span_m, self.min_span_m
                ),
            ));
        }
        Ok(())
    }

    /// Where a box's centre lies off the tracked point of a drone at `p_cam`, camera frame, with
    /// the world's up `up_cam`: across the ray, in the vertical plane, half-way between the
    /// outline's highest and lowest points as seen along the ray (zero without an outline).
    pub fn box_centre_offset(&self, p_cam: &Vector3<f64>, up_cam: &Vector3<f64>) -> Vector3<f64> {
        if self.outline.is_empty() {
            return Vector3::zeros();
        }
        // The unit vector across the ray toward the world's up, and the ray's elevation e.
        let ray = p_cam.normalize();
        let Some(u) = across_toward_up(&ray, up_cam) else { return Vector3::zeros() };
        let (cos_e, sin_e) = (u.dot(up_cam), ray.dot(up_cam).abs());
        let top = self
            .outline
            .iter()
            .map(|[r, h]| h * cos_e + r * sin_e)
            .fold(f64::NEG_INFINITY, f64::max);
        let bottom =
            self.outline.iter().map(|[r, h]| h * cos_e - r * sin_e).fold(f64::INFINITY, f64::min);
        u * ((top + bottom) / 2.0)
    }

    /// The depth image's gap between a foreground group and what is behind it, at depth z.
    pub fn image_depth_gap(&self, z: f64) -> f64 {
        self.depth_gap_m + self.depth_gap_per_m2 * z * z
    }
}

/// The ROI: the box scaled by τ about its centre.
pub fn roi(b: &BBox, tau: f64) -> BBox {
    let (cu, cv) = b.center();
    let (hw, hh) = (b.width() * tau / 2.0, b.height() * tau / 2.0);
    BBox { u0: cu - hw, v0: cv - hh, u1: cu + hw, v1: cv + hh }
}

/// Mean of the samples within `mads` scaled median absolute deviations of the median (a floor
/// of 1 cm keeps identical samples).
pub fn robust_mean(samples: &mut [f64], mads: f64) -> Option<(f64, usize)> {
    if samples.is_empty() {
        return None;
    }
    samples.sort_by(f64::total_cmp);
    let med = samples[samples.len() / 2];
    let mut dev: Vec<f64> = samples.iter().map(|x| (x - med).abs()).collect();
    dev.sort_by(f64::total_cmp);
    let limit = (1.4826 * dev[dev.len() / 2] * mads).max(0.01);
    let kept: Vec<f64> = samples.iter().copied().filter(|x| (x - med).abs() <= limit).collect();
    (!kept.is_empty()).then(|| (kept.iter().sum::<f64>() / kept.len() as f64, kept.len()))
}

/// The nearest group of at least `min_count` depths (consecutive sorted depths closer than
/// `gap(z)` at the nearer one), then its robust mean.
pub fn foreground_mean(
    samples: &mut [f64],
    gap: impl Fn(f64) -> f64,
    min_count: usize,
    mads: f64,
) -> Option<(f64, usize)> {
    samples.sort_by(f64::total_cmp);
    let mut start = 0;
    for i in 1..=samples.len() {
        if i == samples.len() || samples[i] - samples[i - 1] > gap(samples[i - 1]) {
            if i - start >= min_count.max(1) {
                return robust_mean(&mut samples[start..i], mads);
            }
            start = i;
        }
    }
    None
}

/// Depth in the ROI from the aligned depth image, from its pixels at `z_min` or farther (0, no
/// data, is dropped).
pub fn depth_from_image(
    depth: &DepthImage,
    r: &BBox,
    cfg: &RoiConfig,
    z_min: f64,
) -> Option<(f64, usize)> {
    let (u0, v0) = (r.u0.ceil().max(0.0) as u32, r.v0.ceil().max(0.0) as u32);
    let (u1, v1) =
        ((r.u1.floor() as u32).min(depth.width - 1), (r.v1.floor() as u32).min(depth.height - 1));
    if r.u1 < 0.0 || r.v1 < 0.0 || u0 > u1 || v0 > v1 {
        return None;
    }
    let mut z: Vec<f64> = (v0..=v1)
        .flat_map(|v| (u0..=u1).map(move |u| (u, v)))
        .map(|(u, v)| depth.at(u, v))
        .filter(|&d| d > 0)
        .map(|d| d as f64 / 1000.0)
        .filter(|&z| z >= z_min)
        .collect();
    // Depth noise grows as z², so a foreground group needs a few pixels, not a fixed count.
    let min = (z.len() / 10).max(3);
    foreground_mean(&mut z, |z| cfg.image_depth_gap(z), min, cfg.outlier_mads)
}

/// The cloud's points in the camera frame.
pub fn to_camera(cloud: &PointCloud, t_cam_lidar: &RigidTransform) -> Vec<Point3<f64>> {
    cloud
        .points
        .iter()
        .map(|p| t_cam_lidar * Point3::new(p.p.x as f64, p.p.y as f64, p.p.z as f64))
        .collect()
}

/// Indices of the points (camera frame) that project into the ROI.
pub fn points_in_roi<'a>(
    points_cam: &'a [Point3<f64>],
    k: &'a CameraIntrinsics,
    r: &'a BBox,
) -> impl Iterator<Item = usize> + 'a {
    points_cam.iter().enumerate().filter_map(|(i, p)| {
        k.project(p)
            .filter(|uv| uv.x >= r.u0 && uv.x <= r.u1 && uv.y >= r.v0 && uv.y <= r.v1)
            .map(|_| i)
    })
}

/// Depth (camera z) in the ROI from LiDAR points already in the camera frame, from the points at
/// `z_min` or farther.
pub fn depth_from_lidar(
    points_cam: &[Point3<f64>],
    k: &CameraIntrinsics,
    r: &BBox,
    cfg: &RoiConfig,
    z_min: f64,
) -> Option<(f64, usize)> {
    let mut z: Vec<f64> =
        points_in_roi(points_cam, k, r).map(|i| points_cam[i].z).filter(|&z| z >= z_min).collect();
    foreground_mean(&mut z, |_| cfg.depth_gap_m, cfg.min_lidar_points, cfg.outlier_mads)
}

/// Whether the surface an ROI's depth `z` came from reaches past the box all round: in a band
/// about the box (a quarter of its size wide, 3 px at least), on at least three of its four sides
/// most of the depth image's pixels (or, without it, of the LiDAR points, camera frame) with a
/// depth lie within the foreground gap of `z` (two samples a side at least). A drone is smaller
/// than its box's surroundings, and past its outline lies the background, farther; a car or a
/// wall in front of it fills the band at its own depth. Three sides, not four: the occluder's
/// edge may cross one; not two: a drone that moved since its late box reaches past one or two.
pub fn surface_beyond_box(
    b: &BBox,
    z: f64,
    cfg: &RoiConfig,
    k: &CameraIntrinsics,
    points_cam: Option<&[Point3<f64>]>,
    depth: Option<&DepthImage>,
) -> bool {
    let (du, dv) = ((b.width() / 4.0).max(3.0), (b.height() / 4.0).max(3.0));
    let outer = BBox { u0: b.u0 - du, v0: b.v0 - dv, u1: b.u1 + du, v1: b.v1 + dv };
    // The band's side a pixel is on (left, right, top, bottom), if any.
    let side = |u: f64, v: f64| {
        if u < outer.u0 || u > outer.u1 || v < outer.v0 || v > outer.v1 {
            None
        } else if u < b.u0 {
            Some(0)
        } else if u > b.u1 {
            Some(1)
        } else if v < b.v0 {
            Some(2)
        } else if v > b.v1 {
            Some(3)
        } else {
            None
        }
    };
    // Per side: samples at the ROI's depth, and samples with a depth.
    let mut sides = [(0usize, 0usize); 4];
    let mut count = |s: Option<usize>, same: bool| {
        if let Some(s) = s {
            sides[s].0 += usize::from(same);
            sides[s].1 += 1;
        }
    };
    match depth {
        Some(d) => {
            let gap = cfg.image_depth_gap(z);
            let (u0, v0) = (outer.u0.max(0.0) as u32, outer.v0.max(0.0) as u32);
            let (u1, v1) = (
                (outer.u1.max(0.0) as u32).min(d.width - 1),
                (outer.v1.max(0.0) as u32).min(d.height - 1),
            );
            // Every pixel of a small band, a grid of about 2 000 of a large one.
            let area = (u1.saturating_sub(u0) + 1) * (v1.saturating_sub(v0) + 1);
            let step = (area as f64 / 2000.0).sqrt().max(1.0) as usize;
            for v in (v0..=v1).step_by(step) {
                for u in (u0..=u1).step_by(step) {
                    let mm = d.at(u, v);
                    if mm > 0 {
                        count(side(u as f64, v as f64), (mm as f64 / 1000.0 - z).abs() <= gap);
                    }
                }
            }
        }
        None => {
            for p in points_cam.into_iter().flatten() {
                if let Some(uv) = k.project(p) {
                    count(side(uv.x, uv.y), (p.z - z).abs() <= cfg.depth_gap_m);
                }
            }
        }
    }
    sides.iter().filter(|&&(same, n)| n >= 2 && 2 * same > n).count() >= 3
}

/// The measurement for a box: LiDAR first, the depth image when LiDAR has too few points.
pub fn measure(
    b: &BBox,
    cfg: &RoiConfig,
    k: &CameraIntrinsics,
    points_cam: Option<&[Point3<f64>]>,
    depth: Option<&DepthImage>,
) -> Option<Measurement> {
    let r = roi(b, cfg.tau);
    // The depths at which the box's wider side spans the airframe's largest and smallest size:
    // beyond the first it is the background, before the second something in front of the drone.
    let per_m = (k.fx / b.width()).min(k.fy / b.height());
    let (z_min, z_max) = (cfg.min_span_m * per_m, cfg.max_span_m * per_m);
    let image =
        || depth.and_then(|d| depth_from_image(d, &r, cfg, z_min)).filter(|&(z, _)| z <= z_max);
    let lidar = points_cam
        .and_then(|p| depth_from_lidar(p, k, &r, cfg, z_min))
        .filter(|&(z, n)| n >= cfg.min_lidar_points && z <= z_max);
    // The image's depth when the LiDAR's lies behind it (read only when the check is on).
    let behind = |z: f64| {
        cfg.check_lidar_with_image
            .then(image)
            .flatten()
            .filter(|&(zi, _)| z > zi + cfg.image_depth_gap(zi))
    };
    let (z, samples, source) = match lidar {
        Some((z, n)) => match behind(z) {
            Some((zi, ni)) => (zi, ni, Source::DepthImage),
            None => (z, n, Source::Lidar),
        },
        None => {
            let (z, n) = image()?;
            (z, n, Source::DepthImage)
        }
    };
    let (cu, cv) = r.center();
    let p = k.back_project(cu, cv, z);
    let ray: Vector3<f64> = p.coords.normalize();
    Some(Measurement { p_cam: p + ray * cfg.surface_offset_m, source, samples })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> CameraIntrinsics {
        CameraIntrinsics::D435I_640X480
    }

    /// A box on a drone with the wall 1 m behind it: its surroundings are farther. The same box
    /// on a car in front of the drone: the car fills them at its own depth.
    #[test]
    fn a_surface_that_fills_the_band_round_the_box_is_not_a_drone() {
        let k = k();
        let b = BBox { u0: 300.0, v0: 220.0, u1: 340.0, v1: 235.0 };
        let cfg = RoiConfig::default();
        let image = |mm: u16| DepthImage {
            stamp_s: 0.0,
            width: 640,
            height: 480,
            depth_mm: vec![mm; 640 * 480],
        };
        assert!(!surface_beyond_box(&b, 5.0, &cfg, &k, None, Some(&image(6000))));
        assert!(surface_beyond_box(&b, 5.0, &cfg, &k, None, Some(&image(5020))));
        // Without a depth image, the LiDAR's points in the band.
        let ring: Vec<Point3<f64>> = (0..40)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 40.0;
                k.back_project(320.0 + 26.0 * a.cos(), 227.5 + 10.0 * a.sin(), 5.01)
            })
            .collect();
        assert!(surface_beyond_box(&b, 5.0, &cfg, &k, Some(&ring), None));
        assert!(!surface_beyond_box(&b, 4.0, &cfg, &k, Some(&ring), None));
        let right: Vec<Point3<f64>> =
            ring.iter().copied().filter(|p| k.project(p).unwrap().x > b.u1).collect();
        assert!(!surface_beyond_box(&b, 5.0, &cfg, &k, Some(&right), None), "past one side only");
    }

    #[test]
    fn roi_is_the_box_scaled_about_its_centre() {
        let r = roi(&BBox { u0: 100.0, v0: 50.0, u1: 140.0, v1: 70.0 }, 0.25);
        assert_eq!((r.u0, r.v0, r.u1, r.v1), (115.0, 57.5, 125.0, 62.5));
    }

    #[test]
    fn image_depth_drops_invalid_pixels_and_outliers() {
        let mut d =
            DepthImage { stamp_s: 0.0, width: 640, height: 480, depth_mm: vec![0; 640 * 480] };
        for v in 200..220 {
            for u in 300..320 {
                d.depth_mm[v * 640 + u] = match (u + v) % 10 {
                    0 => 0,    // no data
                    1 => 9000, // the wall behind, seen past the airframe
                    _ => 3000 + ((u * 7 + v) % 5) as u16,
                };
            }
        }
        let (z, n) = depth_from_image(
            &d,
            &BBox { u0: 300.0, v0: 200.0, u1: 319.0, v1: 219.0 },
            &RoiConfig::default(),
            0.0,
        )
        .unwrap();
        assert!((z - 3.002).abs() < 0.002, "{z}");
        assert_eq!(n, 320, "zeros and the 9 m outliers are dropped");
    }

    #[test]
    fn the_foreground_wins_even_when_the_background_outnumbers_it() {
        // 4 returns on the airframe at ~3 m, 10 on the wall 0.3 m behind it.
        let mut z = vec![
            3.00, 3.01, 3.02, 2.99, 3.30, 3.31, 3.29, 3.30, 3.32, 3.28, 3.30, 3.31, 3.29, 3.30,
        ];
        let (d, n) = foreground_mean(&mut z, |_| 0.15, 2, 3.0).unwrap();
        assert!((d - 3.005).abs() < 1e-9 && n == 4, "{d} from {n}");
        let mut lone = vec![2.0, 3.3, 3.31, 3.29];
        assert!(
            (foreground_mean(&mut lone, |_| 0.15, 2, 3.0).unwrap().0 - 3.3).abs() < 0.01,
            "one stray point is not a foreground"
        );
    }

    #[test]
    fn lidar_first_then_the_depth_image_and_back_projection_of_the_roi_centre() {
        let k = k();
        // The F330 at 2 m: 160 px wide.
        let b = BBox { u0: 240.0, v0: 200.0, u1: 400.0, v1: 280.0 };
        let (cu, cv) = roi(&b, 0.25).center();
        let target = k.back_project(cu, cv, 2.0);
        let near: Vec<Point3<f64>> =
            (0..5).map(|i| target + Vector3::new(0.002 * i as f64, 0.0, 0.01 * i as f64)).collect();
        let depth =
            DepthImage { stamp_s: 0.0, width: 640, height: 480, depth_mm: vec![2500; 640 * 480] };
        let cfg = RoiConfig::default();
        let m = measure(&b, &cfg, &k, Some(&near), Some(&depth)).unwrap();
        let from_lidar = m;
        assert_eq!(m.source, Source::Lidar);
        assert!((m.p_cam.z - 2.02).abs() < 1e-9 && m.samples == 5);
        assert!(
            (k.project(&m.p_cam).unwrap() - nalgebra::Vector2::new(cu, cv)).norm() < 1e-9,
            "on the ROI centre's ray"
        );
        let m = measure(&b, &cfg, &k, Some(&near[..1]), Some(&depth)).unwrap();
        assert_eq!(m.source, Source::DepthImage, "one LiDAR point is too few");
        assert!((m.p_cam.z - 2.5).abs() < 1e-9);
        let pushed =
            measure(&b, &RoiConfig { surface_offset_m: 0.1, ..cfg.clone() }, &k, Some(&near), None)
                .unwrap();
        assert!(
            ((pushed.p_cam - from_lidar.p_cam).norm() - 0.1).abs() < 1e-9,
            "pushed 0.1 m along the ray"
        );
        assert!(
            (pushed.p_cam.coords.normalize() - from_lidar.p_cam.coords.normalize()).norm() < 1e-12
        );
        assert!(measure(&b, &cfg, &k, Some(&[]), None).is_none());
    }

    #[test]
    fn a_depth_at_which_the_box_is_wider_than_the_airframe_is_the_background() {
        // A 60 px box: the F330 (0.53 m) at 5.4 m. The ROI missed the drone and holds only the
        // wall 9 m out, at which the box would be 0.89 m wide; the depth image has the drone.
        let k = k();
        let b = BBox { u0: 290.0, v0: 225.0, u1: 350.0, v1: 255.0 };
        let (cu, cv) = roi(&b, 0.25).center();
        let wall: Vec<Point3<f64>> =
            (0..6).map(|i| k.back_project(cu + i as f64 * 0.5, cv, 9.0)).collect();
        let depth =
            DepthImage { stamp_s: 0.0, width: 640, height: 480, depth_mm: vec![5400; 640 * 480] };
        let cfg = RoiConfig::default();
        let m = measure(&b, &cfg, &k, Some(&wall), Some(&depth)).unwrap();
        assert_eq!(m.source, Source::DepthImage, "the wall's depth is refused");
        assert!((m.p_cam.z - 5.4).abs() < 1e-9);
        assert!(measure(&b, &cfg, &k, Some(&wall), None).is_none(), "nothing else to take");
        let far = DepthImage { depth_mm: vec![9000; 640 * 480], ..depth };
        assert!(
            measure(&b, &cfg, &k, None, Some(&far)).is_none(),
            "the depth image's wall neither"
        );
        let paper = RoiConfig { max_span_m: f64::INFINITY, ..cfg };
        assert_eq!(
            measure(&b, &paper, &k, Some(&wall), None).map(|m| m.source),
            Some(Source::Lidar),
            "the paper takes it"
        );
    }

    #[test]
    fn returns_nearer_than_the_box_allows_are_in_front_of_the_drone() {
        // A 32 px box: the F330 (0.53 m) at 10 m. A traffic cone 3 m out fills the ROI's lower
        // half (at 3 m the box would be 0.16 m wide: no airframe), the drone's returns lie
        // behind it at 10 m; the depth image sees the cone too, and the drone past it.
        let k = k();
        let b = BBox { u0: 304.0, v0: 232.0, u1: 336.0, v1: 248.0 };
        let (cu, cv) = roi(&b, 0.25).center();
        let at = |z: f64, dv: f64| -> Vec<Point3<f64>> {
            (0..6).map(|i| k.back_project(cu + i as f64 * 0.5, cv + dv, z)).collect()
        };
        let points = [at(3.0, 0.5), at(10.0, -0.5)].concat();
        let mut depth =
            DepthImage { stamp_s: 0.0, width: 640, height: 480, depth_mm: vec![10_000; 640 * 480] };
        for v in 240..480 {
            depth.depth_mm[v * 640..(v + 1) * 640].fill(3000);
        }
        let cfg = RoiConfig::default();
        let m = measure(&b, &cfg, &k, Some(&points), Some(&depth)).unwrap();
        assert_eq!(m.source, Source::Lidar);
        assert!((m.p_cam.z - 10.0).abs() < 1e-9, "the drone behind the cone: {}", m.p_cam.z);
        let m = measure(&b, &cfg, &k, None, Some(&depth)).unwrap();
        assert!(
            (m.p_cam.z - 10.0).abs() < 0.05,
            "the depth image's drone past the cone: {}",
            m.p_cam.z
        );
        assert!(
            measure(&b, &cfg, &k, Some(&at(3.0, 0.5)), None).is_none(),
            "the cone alone is not the drone"
        );
        let paper = RoiConfig { min_span_m: 0.0, ..cfg.clone() };
        assert!(
            (measure(&b, &paper, &k, Some(&points), None).unwrap().p_cam.z - 3.0).abs() < 1e-9,
            "the paper takes the cone"
        );
        assert_eq!(
            RoiConfig { min_span_m: 0.9, ..cfg }.validate().unwrap_err().0,
            "roi.min_span_m"
        );
    }

    #[test]
    fn a_lidar_depth_behind_the_depth_image_of_the_boxs_instant_is_the_wall() {
        // The drone (5.0 m) has left the ROI since the image: the LiDAR frame's returns there
        // are the wall 0.5 m behind it; the depth image, of the box's instant, has the drone.
        let k = k();
        let b = BBox { u0: 290.0, v0: 225.0, u1: 350.0, v1: 255.0 };
        let (cu, cv) = roi(&b, 0.25).center();
        let at = |z: f64| -> Vec<Point3<f64>> {
            (0..6).map(|i| k.back_project(cu + i as f64 * 0.5, cv, z)).collect()
        };
        let depth =
            DepthImage { stamp_s: 0.0, width: 640, height: 480, depth_mm: vec![5000; 640 * 480] };
        let cfg = RoiConfig::default();
        let m = measure(&b, &cfg, &k, Some(&at(5.5)), Some(&depth)).unwrap();
        assert_eq!((m.source, m.p_cam.z), (Source::DepthImage, 5.0));
        // The drone's own returns agree with the image within its depth gap (0.26 m at 5 m).
        let m = measure(&b, &cfg, &k, Some(&at(5.1)), Some(&depth)).unwrap();
        assert_eq!(m.source, Source::Lidar);
        let paper = RoiConfig { check_lidar_with_image: false, ..cfg };
        assert_eq!(
            measure(&b, &paper, &k, Some(&at(5.5)), Some(&depth)).map(|m| m.source),
            Some(Source::Lidar),
            "the paper takes the wall"
        );
    }

    #[test]
    fn a_box_centre_is_where_the_silhouette_seen_along_the_ray_is_centred() {
        // The F330's: propeller tips, GPS mast, leg feet.
        let cfg = RoiConfig {
            outline: vec![[0.24, 0.0425], [0.04, 0.062], [0.085, -0.099]],
            ..Default::default()
        };
        let up = -Vector3::y();
        // Level: from the mast's top (6.2 cm) to the feet (−9.9 cm), 1.85 cm low, straight down.
        let level = cfg.box_centre_offset(&Vector3::new(0.0, 0.0, 4.0), &up);
        assert!((level - Vector3::new(0.0, 0.0185, 0.0)).norm() < 1e-9, "{level}");
        // 20° below it the propeller disks lift the top as much as the feet's reach lowers the
        // bottom: within 3 mm, across the ray.
        let ray = Vector3::new(0.0, -20f64.to_radians().sin(), 20f64.to_radians().cos());
        let below = cfg.box_centre_offset(&(ray * 5.0), &up);
        assert!(below.norm() < 0.003 && below.dot(&ray).abs() < 1e-12, "{below}");
        // No outline: the box's centre is the drone's, as the paper.
        assert_eq!(
            RoiConfig::default().box_centre_offset(&Vector3::new(0.0, 0.0, 4.0), &up),
            Vector3::zeros()
        );
        assert!(
            RoiConfig { outline: vec![[0.1, f64::NAN]], ..Default::default() }.validate().is_err()
        );
    }
}
