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
}

pub fn run(b: Bench) -> Result<(), CliError> {
    match b {
        Bench::Physics { scenes, seconds } => physics(scenes, seconds),
    }
}

fn physics(mut scenes: Vec<PathBuf>, seconds: f64) -> Result<(), CliError> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(CliError::BadInput(anyhow::anyhow!("--seconds: expected a positive number, found {seconds}")));
    }
    if scenes.is_empty() {
        scenes = vec![PathBuf::from("scenes/indoor_vicon.xml"), PathBuf::from("scenes/outdoor_field.xml")];
    }
    let mut out = serde_json::Map::new();
    for scene in scenes {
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
            let s = world.uav_state();
            world.set_uav_throttle(&fc.update(&s, &hover, dt));
            let measured = sim::ugv::achieved_twist(&world.ugv_state());
            let (wheels, _) = drive.command(tracker::follow::Twist { v_mps: 0.5, w_radps: 0.3 }, measured, dt);
            world.set_wheel_speeds(&wheels);
            let t1 = Instant::now();
            world.step()?;
            let t2 = Instant::now();
            t_loop += (t2 - t0).as_secs_f64();
            t_physics += (t2 - t1).as_secs_f64();
        }
        let name = scene.file_stem().map_or("scene".into(), |s| s.to_string_lossy().into_owned());
        out.insert(
            name,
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
