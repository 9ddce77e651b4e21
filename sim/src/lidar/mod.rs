//! The Livox Avia, ray-cast: 240,000 points/s in frames of a set rate (50 Hz in the paper), each
//! point at its own time, cast from where the sensor is at that time (interpolated within the
//! physics step) against the scene's visible geometry, the moving drone included. The beam's
//! footprint, mixed returns at edges and the detection probability are `beam`'s; range and angle
//! noise, blind zone and maximum range as specified; a shot that returns nothing gives no point.
pub mod beam;
pub mod pattern;
pub mod raycast;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tracker::sensors::{LidarPoint, PointCloud};

use crate::clock::ClockSpec;
use crate::hash::{mix, unit};
use crate::world::World;
pub use beam::BeamSpec;
use beam::Return;
pub use pattern::{Rosette, ScanPattern};
pub use raycast::{Hit, RayBackend, RayScene};

/// Which scan pattern the Avia replays.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    serde::Serialize,
    serde::Deserialize,
    PartialEq,
    Eq,
    schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum PatternKind {
    /// The recorded pattern when its file is there, else the parametric one (with a notice).
    #[default]
    Auto,
    /// The recorded Avia pattern (`pattern_file`, which must exist).
    Recorded,
    /// The two-prism rosette fitted to it.
    Parametric,
}

/// The Livox Avia as simulated: the scenario's `[lidar]` table. Defaults are its specification and
/// the paper's 50 Hz frames. `Scenario` checks it with `validate`.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LidarSpec {
    /// Whether the LiDAR runs (default true; the tracker needs it).
    pub enabled: bool,
    /// Points a second (Avia: 240,000).
    pub points_per_s: f64,
    /// Frames a second (the paper: 50 Hz).
    pub frame_hz: f64,
    /// 1σ along the beam, m (Avia: 0.02).
    pub range_noise_m: f64,
    /// 1σ of the reported direction per axis, degrees (Avia: < 0.05).
    pub angular_noise_deg: f64,
    /// No return nearer than this, m (Avia: 1).
    pub blind_zone_m: f64,
    /// No return beyond this, m (Avia: 190 at 10 % reflectivity).
    pub max_range_m: f64,
    /// Index into the pattern of the first point at t = 0 (default 0).
    pub start_offset: u64,
    /// The scan pattern (default `auto`).
    pub pattern: PatternKind,
    /// The recorded pattern (.npy), relative to the scenario; default: where `make setup` puts it.
    pub pattern_file: Option<String>,
    /// Ray casting: `bvh` (default, faster) or `mujoco` (mj_ray).
    pub backend: RayBackend,
    /// `[lidar.beam]`: the footprint, echo merging and detection.
    pub beam: BeamSpec,
    /// `[lidar.clock]`: the frames' stamps (default exact).
    pub clock: ClockSpec,
}

impl Default for LidarSpec {
    fn default() -> Self {
        LidarSpec {
            enabled: true,
            points_per_s: 240_000.0,
            frame_hz: 50.0,
            range_noise_m: 0.02,
            angular_noise_deg: 0.05,
            blind_zone_m: tracker::sensors::AVIA_BLIND_ZONE_M,
            max_range_m: 190.0,
            start_offset: 0,
            pattern: PatternKind::Auto,
            pattern_file: None,
            backend: RayBackend::Bvh,
            beam: BeamSpec::default(),
            clock: ClockSpec::default(),
        }
    }
}

impl LidarSpec {
    /// The first value out of range, as (key within `[lidar]`, what is expected).
    pub fn validate(&self) -> std::result::Result<(), (&'static str, String)> {
        let check =
            |ok: bool, key: &'static str, msg: String| if ok { Ok(()) } else { Err((key, msg)) };
        check(
            self.frame_hz.is_finite() && (1.0..=100.0).contains(&self.frame_hz),
            "frame_hz",
            "expected a frame rate between 1 and 100 Hz".into(),
        )?;
        check(
            self.points_per_s.is_finite() && self.points_per_s > 0.0 && self.points_per_s <= 5e6,
            "points_per_s",
            format!(
                "expected 1 to 5,000,000 points a second (the Avia gives 240,000), found {}",
                self.points_per_s
            ),
        )?;
        check(
            self.range_noise_m.is_finite() && self.range_noise_m >= 0.0,
            "range_noise_m",
            "expected a non-negative length".into(),
        )?;
        check(
            self.angular_noise_deg.is_finite() && self.angular_noise_deg >= 0.0,
            "angular_noise_deg",
            "expected a non-negative angle".into(),
        )?;
        check(
            self.blind_zone_m.is_finite() && self.blind_zone_m >= 0.0,
            "blind_zone_m",
            "expected a non-negative length".into(),
        )?;
        check(
            self.max_range_m.is_finite() && self.max_range_m > self.blind_zone_m,
            "max_range_m/blind_zone_m",
            format!(
                "expected max_range_m beyond blind_zone_m, found max_range_m = {} and blind_zone_m = {}",
                self.max_range_m, self.blind_zone_m
            ),
        )?;
        self.beam.validate()?;
        self.clock.validate()
    }
}

/// A finished frame with, per point, the geom it came from (ground truth, not for the tracker).
#[derive(Clone, Debug)]
pub struct LidarFrame {
    /// Stamped by the sensor's clock.
    pub cloud: PointCloud,
    pub hit_geoms: Vec<usize>,
    /// When the frame began, true time.
    pub start_s: f64,
}

pub struct Avia {
    pub spec: LidarSpec,
    pattern: ScanPattern,
    scene: RayScene,
    rng: ChaCha8Rng,
    /// Keys each shot's detection draw (by its index, so the noise stream does not depend on it).
    detection_seed: u64,
    /// The beam's sub-rays: angle off the axis, weight.
    subs: Vec<(f64, f64)>,
    /// Global index of the next point to measure (point k is measured at k / points_per_s).
    next: u64,
    frame: LidarFrame,
    frame_index: u64,
}

impl Avia {
    pub fn new(world: &World, spec: LidarSpec, pattern: ScanPattern, seed: u64) -> Self {
        let detection_seed = seed ^ 0xDE7E_C7ED;
        let frame = LidarFrame {
            cloud: PointCloud {
                stamp_s: spec.clock.stamp(0.0, detection_seed ^ 0xC10C, 0),
                duration_s: 1.0 / spec.frame_hz,
                points: vec![],
            },
            hit_geoms: vec![],
            start_s: 0.0,
        };
        let subs = spec.beam.sub_rays();
        Avia {
            scene: RayScene::new(world, spec.backend),
            spec,
            pattern,
            rng: ChaCha8Rng::seed_from_u64(seed),
            detection_seed,
            subs,
            next: 0,
            frame,
            frame_index: 0,
        }
    }

    pub fn pattern(&self) -> &ScanPattern {
        &self.pattern
    }

    /// Measures every point due in [t0, t1), the sensor moving from `pose0` (at t0) to `pose1`
    /// (at t1), and returns the frames completed by t1. One physics step holds ~480 rays (0.1 ms):
    /// too little to pay for waking worker threads 500 times a second (measured: 10× real time
    /// with rayon, 16× without), so they are cast on this thread.
    pub fn scan(
        &mut self,
        world: &World,
        t0: f64,
        t1: f64,
        pose0: &Isometry3<f64>,
        pose1: &Isometry3<f64>,
    ) -> Vec<LidarFrame> {
        self.scene.update(world);
        let pps = self.spec.points_per_s;
        let end = (t1 * pps - 1e-6).ceil().max(0.0) as u64;
        // Two passes, casting first: the tight casting loop runs faster than one interleaved with
        // the noise draws (measured: 15.7× vs 11.5× real time on outdoor_drive).
        // Per shot: index, origin, direction in the sensor and in the world, the footprint's axis.
        type Shot = (u64, Point3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>);
        let rays: Vec<Shot> = (self.next..end)
            .map(|k| {
                let s = ((k as f64 / pps - t0) / (t1 - t0)).clamp(0.0, 1.0);
                let origin = pose0.translation.vector.lerp(&pose1.translation.vector, s);
                let dir_sensor = self.pattern.direction(k + self.spec.start_offset);
                // The footprint's wide axis: the sensor's vertical, square to the beam.
                let up = Vector3::z();
                let across_sensor = (up - dir_sensor * up.dot(&dir_sensor)).normalize();
                let rot = pose0.rotation.slerp(&pose1.rotation, s);
                (k, Point3::from(origin), dir_sensor, rot * dir_sensor, rot * across_sensor)
            })
            .collect();
        let max = self.spec.max_range_m;
        let (scene, beam, subs, seed) =
            (&self.scene, &self.spec.beam, &self.subs, self.detection_seed);
        let hits: Vec<Option<Return>> = rays
            .iter()
            .map(|(k, o, _, d, across)| {
                beam::shoot(scene, world, beam, subs, o, d, across, max, |echo| {
                    unit(mix(seed ^ mix(k.wrapping_mul(64) + echo as u64)))
                })
            })
            .collect();
        self.next = end;

        let mut done = Vec::new();
        let sigma_ang = self.spec.angular_noise_deg.to_radians();
        for ((k, _, dir_sensor, _, _), hit) in rays.iter().zip(hits) {
            let t = *k as f64 / pps;
            while t >= (self.frame_index + 1) as f64 / self.spec.frame_hz - 1e-12 {
                done.push(self.finish_frame());
            }
            let Some(hit) = hit else { continue };
            let range = hit.distance_m
                + self.spec.range_noise_m
                    * Distribution::<f64>::sample(&StandardNormal, &mut self.rng);
            let jitter: Vector3<f64> = Vector3::from_fn(|_, _| {
                sigma_ang * Distribution::<f64>::sample(&StandardNormal, &mut self.rng)
            });
            if range < self.spec.blind_zone_m || range > max {
                continue;
            }
            let p = UnitQuaternion::from_scaled_axis(jitter) * dir_sensor * range;
            let intensity = (100.0 * hit.strength).round().clamp(0.0, 150.0) as u8;
            let offset_s = (t - self.frame.start_s) as f32;
            self.frame.cloud.points.push(LidarPoint {
                p: Point3::new(p.x as f32, p.y as f32, p.z as f32),
                offset_s,
                intensity,
            });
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
        let next = LidarFrame {
            cloud: PointCloud {
                stamp_s: self.spec.clock.stamp(
                    stamp,
                    self.detection_seed ^ 0xC10C,
                    self.frame_index,
                ),
                duration_s: 1.0 / self.spec.frame_hz,
                points: vec![],
            },
            hit_geoms: vec![],
            start_s: stamp,
        };
        std::mem::replace(&mut self.frame, next)
    }
}
