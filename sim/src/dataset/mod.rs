//! Labelled images for training the detector, rendered by the simulator: the D435i placed at a
//! random spot of a scene looking a random way, the drone at a random distance along a free line of
//! sight inside the view (or beyond its border, to get clipped boxes), at a random attitude, under a
//! random exposure; or no drone at all (background images). The label is the box of the drone's
//! projected geometry (propeller discs included) that nothing nearer hides, clipped to the image:
//! an occluded drone gets the box of what is seen and a fully hidden one no label.
//!
//! The distance is drawn first, uniform over the range, and a line of sight long enough is looked
//! for, so far drones are as common as near ones wherever the scene is deep enough. A scene with a
//! mocap body named `distractor` (the yellow ball the paper trained beside the drone) gets it
//! placed in view of some images, with or without the drone: a hard negative, never labelled.
//! The Scout-mini and its sensor head are parked out of sight: the robot never sees itself. A drone
//! of which only a sliver shows (less than a quarter of its box, or under 4 px across), cut by the
//! border or hidden behind something, is neither a fair positive nor a background: the image is
//! drawn again.
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tracker::detect::BBox;
use tracker::sensors::{CameraIntrinsics, ColorImage};

mod restyle;

use restyle::Restyle;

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
    /// Largest roll and pitch of the drone, radians (yaw is any).
    pub max_tilt_rad: f64,
    /// Share of images with the scene's distractor in view (where the scene has one).
    pub distractor_fraction: f64,
    /// Whether each image gets a look of its own (`Restyle`): materials, lights, the drone's
    /// colours, white balance, noise, blur. Off, only the exposure varies (for scoring a
    /// detector on the scene as a scenario renders it).
    pub restyle: bool,
}

impl Default for DatasetSpec {
    fn default() -> Self {
        DatasetSpec {
            distance_m: (1.0, 12.0),
            background_fraction: 0.4,
            exposure: (0.6, 1.4),
            max_tilt_rad: 0.8,
            distractor_fraction: 0.3,
            restyle: true,
        }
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
    /// The scene's `distractor` mocap body, if it has one.
    distractor: Option<usize>,
}

/// Where the drone waits when it must not be seen: far below the floor.
const PARKED: Vector3<f64> = Vector3::new(0.0, 0.0, -100.0);
/// Where the Scout-mini and its sensor head wait: beyond the camera's far plane.
const FAR_AWAY: Vector3<f64> = Vector3::new(900.0, 900.0, 0.0);
/// A label must show this share of the drone's whole box (and 4 px each way).
const MIN_VISIBLE_SHARE: f64 = 0.25;
/// The mocap body a scene may hold as a hard negative.
pub const DISTRACTOR: &str = "distractor";

impl Generator {
    pub fn new(mut world: World, spec: DatasetSpec, seed: u64) -> Result<Generator> {
        world.set_ugv_pose(FAR_AWAY.x, FAR_AWAY.y, 0.0);
        world.set_sensor_head_pose(&FAR_AWAY, &UnitQuaternion::identity());
        world.data.forward();
        let camera = D435i::new(&world, CameraSpec::default(), seed ^ 0xDA7A)?;
        let outline = BodyOutline::new(&world, world.uav_body());
        let rays = RayScene::new(&world, RayBackend::Bvh);
        let k = camera.spec.intrinsics;
        // The floor plane's size bounds the camera's spot (unbounded planes: a 30 m square).
        let area = world
            .floor_half_size()
            .map_or((15.0, 15.0), |(x, y)| ((x - 0.7).max(0.5), (y - 0.7).max(0.5)));
        let distractor =
            if world.has_body(DISTRACTOR) { Some(world.mocap(DISTRACTOR)?) } else { None };
        Ok(Generator {
            world,
            camera,
            outline,
            rays,
            k,
            spec,
            rng: ChaCha8Rng::seed_from_u64(seed),
            area,
            distractor,
        })
    }

    fn place_drone(&mut self, p: &Vector3<f64>, q: &UnitQuaternion<f64>) {
        self.world.set_uav_attitude(p, q);
        self.settle();
    }

    /// The bodies moved take their places for the renderer and the ray caster.
    fn settle(&mut self) {
        self.world.data.forward();
        self.rays.update(&self.world);
    }

    /// A camera pose: a random spot 0.3–2 m up, a random heading, pitch −10° to +30°.
    fn camera_pose(&mut self) -> Isometry3<f64> {
        let r = &mut self.rng;
        let p = Vector3::new(
            r.random_range(-self.area.0..self.area.0),
            r.random_range(-self.area.1..self.area.1),
            r.random_range(0.3..2.0),
        );
        let (yaw, pitch) = (
            r.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            r.random_range(-10f64..30.0).to_radians(),
        );
        // Optical frame: z forward, x right, y down; body: yaw about z, then pitch up.
        let look = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
            * UnitQuaternion::from_euler_angles(0.0, -pitch, 0.0);
        let optical =
            UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(
                nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0),
            ));
        Isometry3::from_parts(Translation3::from(p), look * optical)
    }

    /// A direction through a random pixel a little beyond the image on all sides (clipped boxes)
    /// and the free distance along it.
    fn line_of_sight(&mut self, t_world_cam: &Isometry3<f64>) -> (Point3<f64>, Vector3<f64>, f64) {
        let (w, h) = (self.k.width as f64, self.k.height as f64);
        let (u, v) = (
            self.rng.random_range(-0.05 * w..1.05 * w),
            self.rng.random_range(-0.05 * h..1.05 * h),
        );
        let dir = t_world_cam.rotation * self.k.back_project(u, v, 1.0).coords.normalize();
        let origin = Point3::from(t_world_cam.translation.vector);
        let free = self.rays.cast(&self.world, &origin, &dir, 60.0).map_or(60.0, |h| h.distance_m);
        (origin, dir, free)
    }

    /// A spot `d` away in view with a free line of sight and above the floor: up to 60 tries, a
    /// new camera pose every 10; None when the scene has no such line.
    fn spot_at(
        &mut self,
        t_world_cam: &mut Isometry3<f64>,
        d: f64,
        new_pose: bool,
    ) -> Option<Vector3<f64>> {
        for k in 0..60 {
            if new_pose && k > 0 && k % 10 == 0 {
                *t_world_cam = self.camera_pose();
            }
            let (origin, dir, free) = self.line_of_sight(t_world_cam);
            let p = origin.coords + dir * d;
            if free - 0.5 >= d && p.z >= 0.25 {
                return Some(p);
            }
        }
        None
    }

    /// One image: a background, a drone fairly in view, or a drone wholly hidden.
    pub fn sample(&mut self) -> Result<Sample> {
        loop {
            if let Some(s) = self.draw()? {
                return Ok(s);
            }
        }
    }

    /// A draw; None when it shows only a sliver of the drone.
    fn draw(&mut self) -> Result<Option<Sample>> {
        let background = self.rng.random::<f64>() < self.spec.background_fraction;
        let with_distractor =
            self.distractor.is_some() && self.rng.random::<f64>() < self.spec.distractor_fraction;
        let style = Restyle::draw(&mut self.rng, self.spec.exposure, self.spec.restyle);
        let mut drone = None;
        let mut t_world_cam = self.camera_pose();
        if let Some(m) = self.distractor {
            self.world.set_mocap_pose(m, &PARKED, &UnitQuaternion::identity());
        }
        self.place_drone(&PARKED, &UnitQuaternion::identity());
        if !background {
            // The distance first (far ones as common as near), then a line of sight that long;
            // in a scene too small for it, the longest free line found in the tries.
            let (lo, hi) = self.spec.distance_m;
            let mut d = self.rng.random_range(lo..hi);
            let mut spot = self.spot_at(&mut t_world_cam, d, true);
            while spot.is_none() && d > lo + 0.5 {
                d = lo + (d - lo) * 0.7;
                spot = self.spot_at(&mut t_world_cam, d, true);
            }
            if let Some(p) = spot {
                let (r, tilt) = (&mut self.rng, self.spec.max_tilt_rad);
                let q = UnitQuaternion::from_euler_angles(
                    r.random_range(-tilt..tilt),
                    r.random_range(-tilt..tilt),
                    r.random_range(-3.2..3.2),
                );
                self.place_drone(&p, &q);
                drone = Some((p, d));
            }
        }
        if let (true, Some(m)) = (with_distractor, self.distractor)
            && let Some(p) = self.distractor_spot(&t_world_cam, drone)
        {
            let q = UnitQuaternion::from_euler_angles(
                self.rng.random_range(-0.5..0.5),
                self.rng.random_range(-0.5..0.5),
                self.rng.random_range(-3.2..3.2),
            );
            self.world.set_mocap_pose(m, &p, &q);
            self.settle();
        }
        let uav = self.world.uav_body();
        let world = &self.world;
        let (mut rgb, z_m) = self.camera.capture_styled(world, &t_world_cam, |s| {
            style.scene(s, |g| world.geom_body(g) == uav)
        })?;
        let label =
            drone.and_then(|_| self.outline.visible_box(&self.world, &self.k, &t_world_cam, &z_m));
        // The visible box against the drone's whole one (unclipped, unoccluded).
        if let Some(l) = label {
            let whole =
                self.outline.extent(&self.world, &self.k, &t_world_cam).map_or(0.0, |e| e.area());
            if l.width() < 4.0 || l.height() < 4.0 || l.area() < MIN_VISIBLE_SHARE * whole {
                return Ok(None);
            }
        }
        style.image(&mut rgb, self.k.width as usize, self.k.height as usize);
        let color = ColorImage { stamp_s: 0.0, width: self.k.width, height: self.k.height, rgb };
        Ok(Some(Sample { color, label, distance_m: drone.map(|(_, d)| d) }))
    }

    /// Where the distractor goes: half the time near the drone, beside it or behind it on about
    /// the same line of sight (the confusions a detector meets while tracking), else anywhere in
    /// view; always where the camera sees it, above the floor.
    fn distractor_spot(
        &mut self,
        t_world_cam: &Isometry3<f64>,
        drone: Option<(Vector3<f64>, f64)>,
    ) -> Option<Vector3<f64>> {
        let origin = Point3::from(t_world_cam.translation.vector);
        if let (Some((p, d)), true) = (drone, self.rng.random::<bool>()) {
            for _ in 0..10 {
                let dir = (p - origin.coords) / d;
                let side = dir.cross(&Vector3::z()).try_normalize(1e-9).unwrap_or(Vector3::x());
                let q = p
                    + dir * self.rng.random_range(-0.3..4.0)
                    + side * self.rng.random_range(-1.2..1.2)
                    + Vector3::z() * self.rng.random_range(-0.6..0.6);
                let (to, range) = ((q - origin.coords).normalize(), (q - origin.coords).norm());
                let free = self
                    .rays
                    .cast(&self.world, &origin, &to, range)
                    .map_or(range, |h| h.distance_m);
                if free >= range - 0.3 && q.z > 0.15 && range > 0.5 {
                    return Some(q);
                }
            }
        }
        let d = self.rng.random_range(self.spec.distance_m.0..self.spec.distance_m.1);
        self.spot_at(&mut t_world_cam.clone(), d, false)
    }
}
