//! Labelled images for training the detector, rendered by the simulator: the D435i placed at a
//! random spot of a scene looking a random way, the drone at a random distance along a free line of
//! sight inside the view (or beyond its border, to get clipped boxes), at a random attitude, under a
//! random exposure; or no drone at all (background images). The label is the box of the drone's
//! projected geometry (propeller discs included) that nothing nearer hides, clipped to the image:
//! an occluded drone gets the box of what is seen and a fully hidden one no label.
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tracker::detect::BBox;
use tracker::sensors::{CameraIntrinsics, ColorImage};

use crate::camera::{BodyOutline, CameraSpec, D435i};
use crate::error::Result;
use crate::lidar::{RayBackend, RayScene};
use crate::world::World;

#[derive(Clone, Debug)]
pub struct DatasetSpec {
    /// Drone distance from the camera, metres.
    pub distance_m: (f64, f64),
    /// Share of images with no drone in view.
    pub background_fraction: f64,
    /// Exposure gain range applied to the rendered colours (lighting variation).
    pub exposure: (f64, f64),
}

impl Default for DatasetSpec {
    fn default() -> Self {
        DatasetSpec { distance_m: (1.0, 10.0), background_fraction: 0.4, exposure: (0.6, 1.4) }
    }
}

pub struct Sample {
    pub color: ColorImage,
    /// The drone's visible box (pixel-centre coordinates), None when no drone is visible.
    pub label: Option<BBox>,
    /// Distance to the drone when one was placed in view.
    pub distance_m: Option<f64>,
}

pub struct Generator {
    world: World,
    camera: D435i,
    outline: BodyOutline,
    rays: RayScene,
    k: CameraIntrinsics,
    spec: DatasetSpec,
    rng: ChaCha8Rng,
    /// Half extents of the floor the camera stands on.
    area: (f64, f64),
}

/// Where the drone waits when it must not be seen: far below the floor.
const PARKED: Vector3<f64> = Vector3::new(0.0, 0.0, -100.0);

impl Generator {
    pub fn new(world: World, spec: DatasetSpec, seed: u64) -> Result<Generator> {
        let camera = D435i::new(&world, CameraSpec::default(), seed ^ 0xDA7A)?;
        let outline = BodyOutline::new(&world, world.uav_body());
        let rays = RayScene::new(&world, RayBackend::Bvh);
        let k = camera.spec.intrinsics;
        // The floor plane's size bounds the camera's spot (unbounded planes: a 30 m square).
        let area = world.floor_half_size().map_or((15.0, 15.0), |(x, y)| ((x - 0.7).max(0.5), (y - 0.7).max(0.5)));
        Ok(Generator { world, camera, outline, rays, k, spec, rng: ChaCha8Rng::seed_from_u64(seed), area })
    }

    fn place_drone(&mut self, p: &Vector3<f64>, q: &UnitQuaternion<f64>) {
        self.world.set_uav_attitude(p, q);
        self.world.data.forward();
        self.rays.update(&self.world);
    }

    /// A camera pose: a random spot 0.3–2 m up, a random heading, pitch −10° to +30°.
    fn camera_pose(&mut self) -> Isometry3<f64> {
        let r = &mut self.rng;
        let p = Vector3::new(r.random_range(-self.area.0..self.area.0), r.random_range(-self.area.1..self.area.1), r.random_range(0.3..2.0));
        let (yaw, pitch) = (r.random_range(-std::f64::consts::PI..std::f64::consts::PI), r.random_range(-10f64..30.0).to_radians());
        // Optical frame: z forward, x right, y down; body: yaw about z, then pitch up.
        let look = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw) * UnitQuaternion::from_euler_angles(0.0, -pitch, 0.0);
        let optical = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0)));
        Isometry3::from_parts(Translation3::from(p), look * optical)
    }

    pub fn sample(&mut self) -> Result<Sample> {
        let background = self.rng.random::<f64>() < self.spec.background_fraction;
        let mut distance = None;
        let mut t_world_cam = self.camera_pose();
        self.place_drone(&PARKED, &UnitQuaternion::identity());
        if !background {
            // A pixel a little beyond the image on all sides (clipped boxes), a free line of sight.
            for _ in 0..50 {
                let (w, h) = (self.k.width as f64, self.k.height as f64);
                let (u, v) = (self.rng.random_range(-0.05 * w..1.05 * w), self.rng.random_range(-0.05 * h..1.05 * h));
                let dir_cam = self.k.back_project(u, v, 1.0).coords.normalize();
                let dir = t_world_cam.rotation * dir_cam;
                let origin = Point3::from(t_world_cam.translation.vector);
                let free = self.rays.cast(&self.world, &origin, &dir, 60.0).map_or(60.0, |h| h.distance_m);
                let (lo, hi) = (self.spec.distance_m.0, self.spec.distance_m.1.min(free - 0.5));
                if hi <= lo {
                    t_world_cam = self.camera_pose();
                    continue;
                }
                let d = self.rng.random_range(lo..hi);
                let p = origin.coords + dir * d;
                if p.z < 0.25 {
                    continue;
                }
                let r = &mut self.rng;
                let q = UnitQuaternion::from_euler_angles(r.random_range(-0.6..0.6), r.random_range(-0.6..0.6), r.random_range(-3.2..3.2));
                self.place_drone(&p, &q);
                distance = Some(d);
                break;
            }
        }
        let frame = self.camera.capture(&self.world, 0.0, &t_world_cam)?;
        let label = distance.and_then(|_| self.outline.visible_box(&self.world, &self.k, &t_world_cam, &frame.z_true_m));
        let gain = self.rng.random_range(self.spec.exposure.0..self.spec.exposure.1);
        let mut color = frame.color;
        for c in &mut color.rgb {
            *c = (*c as f64 * gain).round().clamp(0.0, 255.0) as u8;
        }
        Ok(Sample { color, label, distance_m: distance })
    }
}
