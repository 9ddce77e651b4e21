//! The Livox Avia, ray-cast: 240,000 points/s in frames of a set rate (50 Hz in the paper), each
//! point at its own time, cast from where the sensor is at that time (interpolated within the
//! physics step) against the scene's visible geometry, the moving drone included. Range and angle
//! noise, blind zone and maximum range as specified; a ray that hits nothing gives no point.
pub mod pattern;
pub mod raycast;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tracker::sensors::{LidarPoint, PointCloud};

use crate::world::World;
pub use pattern::{Rosette, ScanPattern};
pub use raycast::{Hit, RayBackend, RayScene};

#[derive(Clone, Debug)]
pub struct LidarSpec {
    pub points_per_s: f64,
    pub frame_hz: f64,
    /// 1σ along the beam (Avia: 2 cm).
    pub range_noise_m: f64,
    /// 1σ of the reported direction per axis (Avia: < 0.05°).
    pub angular_noise_deg: f64,
    pub blind_zone_m: f64,
    pub max_range_m: f64,
    /// Index into the pattern of the first point at t = 0.
    pub start_offset: u64,
}

impl Default for LidarSpec {
    fn default() -> Self {
        LidarSpec {
            points_per_s: 240_000.0,
            frame_hz: 50.0,
            range_noise_m: 0.02,
            angular_noise_deg: 0.05,
            blind_zone_m: 1.0,
            max_range_m: 190.0,
            start_offset: 0,
        }
    }
}

/// A finished frame with, per point, the geom it came from (ground truth, not for the tracker).
#[derive(Clone, Debug)]
pub struct LidarFrame {
    pub cloud: PointCloud,
    pub hit_geoms: Vec<usize>,
}

pub struct Avia {
    pub spec: LidarSpec,
    pattern: ScanPattern,
    scene: RayScene,
    rng: ChaCha8Rng,
    /// Global index of the next point to measure (point k is measured at k / points_per_s).
    next: u64,
    frame: LidarFrame,
    frame_index: u64,
}

impl Avia {
    pub fn new(world: &World, spec: LidarSpec, pattern: ScanPattern, backend: RayBackend, seed: u64) -> Self {
        let frame = LidarFrame { cloud: PointCloud { stamp_s: 0.0, duration_s: 1.0 / spec.frame_hz, points: vec![] }, hit_geoms: vec![] };
        Avia { spec, pattern, scene: RayScene::new(world, backend), rng: ChaCha8Rng::seed_from_u64(seed), next: 0, frame, frame_index: 0 }
    }

    pub fn pattern(&self) -> &ScanPattern {
        &self.pattern
    }

    /// Measures every point due in [t0, t1), the sensor moving from `pose0` (at t0) to `pose1`
    /// (at t1), and returns the frames completed by t1. One physics step holds ~480 rays (0.1 ms):
    /// too little to pay for waking worker threads 500 times a second (measured: 10× real time
    /// with rayon, 16× without), so they are cast on this thread.
    pub fn scan(&mut self, world: &World, t0: f64, t1: f64, pose0: &Isometry3<f64>, pose1: &Isometry3<f64>) -> Vec<LidarFrame> {
        self.scene.update(world);
        let pps = self.spec.points_per_s;
        let end = (t1 * pps - 1e-6).ceil().max(0.0) as u64;
        // Two passes, casting first: the tight casting loop runs faster than one interleaved with
        // the noise draws (measured: 15.7× vs 11.5× real time on outdoor_drive).
        let rays: Vec<(u64, Point3<f64>, Vector3<f64>, Vector3<f64>)> = (self.next..end)
            .map(|k| {
                let s = ((k as f64 / pps - t0) / (t1 - t0)).clamp(0.0, 1.0);
                let origin = pose0.translation.vector.lerp(&pose1.translation.vector, s);
                let dir_sensor = self.pattern.direction(k + self.spec.start_offset);
                (k, Point3::from(origin), dir_sensor, pose0.rotation.slerp(&pose1.rotation, s) * dir_sensor)
            })
            .collect();
        let max = self.spec.max_range_m;
        let scene = &self.scene;
        let hits: Vec<Option<Hit>> = rays.iter().map(|(_, o, _, d)| scene.cast(world, o, d, max)).collect();
        self.next = end;

        let mut done = Vec::new();
        let sigma_ang = self.spec.angular_noise_deg.to_radians();
        for ((k, _, dir_sensor, dir_world), hit) in rays.iter().zip(hits) {
            let t = *k as f64 / pps;
            while t >= (self.frame_index + 1) as f64 / self.spec.frame_hz - 1e-12 {
                done.push(self.finish_frame());
            }
            let Some(hit) = hit else { continue };
            let range = hit.distance_m + self.spec.range_noise_m * Distribution::<f64>::sample(&StandardNormal, &mut self.rng);
            let jitter: Vector3<f64> = Vector3::from_fn(|_, _| sigma_ang * Distribution::<f64>::sample(&StandardNormal, &mut self.rng));
            if range < self.spec.blind_zone_m || range > max {
                continue;
            }
            let p = UnitQuaternion::from_scaled_axis(jitter) * dir_sensor * range;
            let incidence = hit.normal.dot(dir_world).abs();
            let intensity = (100.0 * self.scene.reflectivity(hit.geom) * incidence).round().clamp(0.0, 150.0) as u8;
            let offset_s = (t - self.frame.cloud.stamp_s) as f32;
            self.frame.cloud.points.push(LidarPoint { p: Point3::new(p.x as f32, p.y as f32, p.z as f32), offset_s, intensity });
            self.frame.hit_geoms.push(hit.geom);
        }
        if end as f64 / pps >= (self.frame_index + 1) as f64 / self.spec.frame_hz - 1e-12 {
            done.push(self.finish_frame());
        }
        done
    }

    fn finish_frame(&mut self) -> LidarFrame {
        self.frame_index += 1;
        let stamp = self.frame_index as f64 / self.spec.frame_hz;
        let next = LidarFrame { cloud: PointCloud { stamp_s: stamp, duration_s: 1.0 / self.spec.frame_hz, points: vec![] }, hit_geoms: vec![] };
        std::mem::replace(&mut self.frame, next)
    }
}
