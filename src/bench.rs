//! `tandem bench ...`: speed figures as JSON on stdout (recorded in docs/PERFORMANCE.md).
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Subcommand;
use nalgebra::Vector3;
use serde_json::json;
use sim::world::World;

use crate::CliError;

#[derive(Subcommand)]
pub enum Bench {
    /// Physics steps per second for each scene: the drone hovering on its controller, the UGV
    /// driving an arc, at the scenes' 500 Hz timestep.
    Physics {
        /// Scenes to measure (default: the indoor and outdoor scenes).
        #[arg(long = "scene")]
        scenes: Vec<PathBuf>,
        /// Simulated seconds per scene.
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
    },
    /// Sensor speed for each scene: camera frames per second (640×480 colour + depth with
    /// readback and the depth error model), LiDAR rays per second on one core and on all cores.
    Sensors {
        #[arg(long = "scene")]
        scenes: Vec<PathBuf>,
        /// Rays cast per measurement.
        #[arg(long, default_value_t = 1_000_000)]
        rays: u64,
    },
}

pub fn run(b: Bench) -> Result<(), CliError> {
    match b {
        Bench::Physics { scenes, seconds } => physics(scenes, seconds),
        Bench::Sensors { scenes, rays } => sensors(scenes, rays),
    }
}

fn default_scenes(scenes: Vec<PathBuf>) -> Vec<PathBuf> {
    if scenes.is_empty() {
        vec![PathBuf::from("scenes/indoor_vicon.xml"), PathBuf::from("scenes/outdoor_field.xml")]
    } else {
        scenes
    }
}

fn scene_name(scene: &std::path::Path) -> String {
    scene.file_stem().map_or("scene".into(), |s| s.to_string_lossy().into_owned())
}

/// LiDAR ray casting against each scene from the UGV's mast, the drone hovering 3 m ahead.
fn sensors(scenes: Vec<PathBuf>, rays: u64) -> Result<(), CliError> {
    use rayon::prelude::*;
    use sim::lidar::{RayBackend, RayScene, Rosette, ScanPattern};
    let mut out = serde_json::Map::new();
    for scene in default_scenes(scenes) {
        let mut world = World::load(&scene)?;
        world.set_ugv_pose(-1.5, 0.0, 0.0);
        world.set_uav_pose(&Vector3::new(1.5, 0.0, 0.6), 0.0);
        world.data.forward();
        let (p, q) = world.ugv_mount_pose();
        let pattern = ScanPattern::Rosette(Rosette::default());
        let dirs: Vec<Vector3<f64>> = (0..rays).map(|k| q * pattern.direction(k)).collect();
        let origin = nalgebra::Point3::from(p);
        let mut entry = serde_json::Map::new();
        for backend in [RayBackend::Bvh, RayBackend::Mujoco] {
            let ray_scene = RayScene::new(&world, backend);
            let t0 = Instant::now();
            let hits_one = dirs.iter().filter(|d| ray_scene.cast(&world, &origin, d, 190.0).is_some()).count();
            let one = rays as f64 / t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let hits_all = dirs.par_iter().filter(|d| ray_scene.cast(&world, &origin, d, 190.0).is_some()).count();
            let all = rays as f64 / t1.elapsed().as_secs_f64();
            let name = if backend == RayBackend::Bvh { "bvh" } else { "mujoco" };
            entry.insert(
                name.into(),
                json!({ "rays_per_s_one_core": one, "rays_per_s_all_cores": all, "hit_fraction": hits_one as f64 / rays as f64, "hits_agree": hits_one == hits_all }),
            );
            if backend == RayBackend::Bvh {
                entry.insert("lidar_rays_per_s_one_core".into(), json!(one));
                entry.insert("lidar_rays_per_s_all_cores".into(), json!(all));
            }
        }
        // MuJoCo's multi_ray: batches of one physics step's rays (480) from one origin.
        let arr: Vec<[f64; 3]> = dirs.iter().map(|d| [d.x, d.y, d.z]).collect();
        let head = world.sensor_head_body();
        let t4 = Instant::now();
        let mut hits_multi = 0;
        for batch in arr.chunks(480) {
            let (ids, _) = world.data.multi_ray(&[p.x, p.y, p.z], batch, Some(&[1, 1, 1, 0, 0, 0]), true, Some(head), 190.0, None);
            hits_multi += ids.iter().filter(|g| g.is_some()).count();
        }
        let multi = rays as f64 / t4.elapsed().as_secs_f64();
        if let Some(serde_json::Value::Object(mj)) = entry.get_mut("mujoco") {
            mj.insert("multi_ray_rays_per_s_one_core".into(), json!(multi));
            mj.insert("multi_ray_hit_fraction".into(), json!(hits_multi as f64 / rays as f64));
        }
        entry.insert("lidar_backend".into(), json!("bvh"));
        // Camera: render + readback of colour and depth at 640×480, then with the depth model,
        // from a camera panning 0.6°/frame (a fixed view would flatter the renderer's caches).
        let spec = sim::camera::CameraSpec::default();
        let head_cam = world.sensor_mounts()?.head_cam;
        let pan = |i: u32| -> anyhow::Result<nalgebra::Isometry3<f64>> {
            let turn = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, (i as f64 * 0.6).to_radians().sin() * 0.5);
            Ok(nalgebra::Isometry3::from_parts(p.into(), q * turn) * head_cam)
        };
        let mut renderer = sim::camera::Renderer::new(&world, spec.intrinsics)?;
        renderer.render(&world, &pan(0)?)?; // warm-up: pipelines and first upload
        let frames = 120;
        let t2 = Instant::now();
        for i in 0..frames {
            renderer.render(&world, &pan(i)?)?;
        }
        entry.insert("render_fps".into(), json!(frames as f64 / t2.elapsed().as_secs_f64()));
        entry.insert("renderer".into(), json!(renderer.adapter));
        let mut camera = sim::camera::D435i::new(&world, spec, 1)?;
        let t3 = Instant::now();
        for i in 0..frames {
            camera.capture(&world, 0.0, &pan(i)?)?;
        }
        entry.insert("capture_fps".into(), json!(frames as f64 / t3.elapsed().as_secs_f64()));
        entry.insert("threads".into(), json!(rayon::current_num_threads()));
        out.insert(scene_name(&scene), serde_json::Value::Object(entry));
    }
    println!("{}", serde_json::to_string_pretty(&out).context("serialising")?);
    Ok(())
}

fn physics(scenes: Vec<PathBuf>, seconds: f64) -> Result<(), CliError> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(CliError::BadInput(anyhow::anyhow!("--seconds: expected a positive number, found {seconds}")));
    }
    let mut out = serde_json::Map::new();
    for scene in default_scenes(scenes) {
        let mut world = World::load(&scene)?;
        let dt = world.timestep();
        let mut fc = sim::uav::FlightController::new(world.uav_params()?, sim::uav::Gains::default());
        let hover = sim::uav::Reference::hold(Vector3::new(1.5, 0.0, 1.2), 0.0);
        world.set_uav_pose(&hover.p, 0.0);
        world.set_uav_motor_state(fc.hover_throttle());
        world.set_ugv_pose(-1.0, 0.0, 0.0);
        let mut drive = sim::ugv::SkidSteer::new(world.ugv_params()?, sim::ugv::DriveLimits::default(), 3.0);
        let steps = (seconds / dt).round() as u64;
        let (mut t_physics, mut t_loop) = (0.0, 0.0);
        for _ in 0..steps {
            let t0 = Instant::now();
            world.begin_step();
            let t_begun = Instant::now();
            let s = world.uav_state();
            world.set_uav_throttle(&fc.update(&s, &hover, dt));
            let measured = sim::ugv::achieved_twist(&world.ugv_state());
            let (wheels, _) = drive.command(tracker::follow::Twist { v_mps: 0.5, w_radps: 0.3 }, measured, dt);
            world.set_wheel_speeds(&wheels);
            let t1 = Instant::now();
            world.end_step()?;
            let t2 = Instant::now();
            t_loop += (t2 - t0).as_secs_f64();
            t_physics += (t2 - t1 + (t_begun - t0)).as_secs_f64();
        }
        out.insert(
            scene_name(&scene),
            json!({
                "timestep_s": dt,
                "bodies": world.model().ffi().nbody,
                "geoms": world.model().ffi().ngeom,
                "physics_steps_per_s": steps as f64 / t_physics,
                "loop_steps_per_s": steps as f64 / t_loop,
                "realtime_factor": steps as f64 * dt / t_loop,
            }),
        );
    }
    println!("{}", serde_json::to_string_pretty(&out).context("serialising")?);
    Ok(())
}
