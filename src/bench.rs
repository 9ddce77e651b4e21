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
        #[arg(long, default_value_t = 20.0, value_parser = crate::cli::sim_seconds)]
        seconds: f64,
    },
    /// Sensor speed for each scene: camera frames per second (640×480 colour + depth with
    /// readback and the depth error model), LiDAR rays per second on one core and on all cores.
    Sensors {
        #[arg(long = "scene")]
        scenes: Vec<PathBuf>,
        /// Rays cast per measurement.
        #[arg(long, default_value_t = 1_000_000, value_parser = clap::value_parser!(u64).range(1..=100_000_000))]
        rays: u64,
    },
    /// The closed loop with every sensor at its paper rate: real-time factor and the share of wall
    /// time per stage (physics, render, stereo depth, ray casting, detector, tracker, logging).
    Loop {
        #[arg(long, default_value = "scenes/outdoor_follow.toml")]
        scenario: PathBuf,
        /// Simulated seconds.
        #[arg(long, default_value_t = 20.0, value_parser = crate::cli::sim_seconds)]
        seconds: f64,
        /// The scenario's seed; default: a new one each run (printed), so no cache has seen it.
        #[arg(long)]
        seed: Option<u64>,
        /// Run the loop twice, with the `stereo` and with the `noise` depth model (same seed,
        /// one after the other), and report both and their wall-time ratio.
        #[arg(long)]
        compare_depth: bool,
    },
    /// The tracker alone: the boxes, depth images and LiDAR frames of a closed-loop run are taped,
    /// then replayed through a fresh tracker several times; per-update time p50/p99/max, the
    /// p50/p99 of each frame's fastest replay (the machine's interruptions taken out), the p99 of
    /// a fixed loop as long as the p50 (the machine's own spread), and the fastest replays' p50
    /// of the frames a box arrived before and of the others.
    Tracker {
        #[arg(long, default_value = "scenes/indoor_tracking.toml")]
        scenario: PathBuf,
        #[arg(long, default_value_t = 10.0, value_parser = crate::cli::sim_seconds)]
        seconds: f64,
        #[arg(long, default_value_t = 5, value_parser = crate::cli::count::<1, 1000>)]
        repeats: usize,
    },
}

pub fn run(b: Bench) -> Result<(), CliError> {
    match b {
        Bench::Physics { scenes, seconds } => physics(scenes, seconds),
        Bench::Sensors { scenes, rays } => sensors(scenes, rays),
        Bench::Loop { scenario, seconds, seed, compare_depth } => {
            // A seed never run before unless one is given: the renderer's and the driver's caches
            // must not flatter the figure (see tests/render_cache.rs).
            let seed = seed.unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(1, |d| d.as_nanos() as u64 % 1_000_000_000)
            });
            let report = if compare_depth {
                let stereo = closed_loop(&scenario, seconds, seed, Some("stereo"))?;
                let noise = closed_loop(&scenario, seconds, seed, Some("noise"))?;
                let ratio = stereo["wall_seconds"].as_f64().unwrap_or(f64::NAN)
                    / noise["wall_seconds"].as_f64().unwrap_or(f64::NAN);
                json!({ "stereo": stereo, "noise": noise, "stereo_over_noise_wall": ratio })
            } else {
                closed_loop(&scenario, seconds, seed, None)?
            };
            crate::console::say!(
                "{}",
                serde_json::to_string_pretty(&report).context("serialising")?
            )?;
            Ok(())
        }
        Bench::Tracker { scenario, seconds, repeats } => tracker_alone(&scenario, seconds, repeats),
    }
}

fn seconds_set(seconds: f64) -> Result<Vec<String>, CliError> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--seconds: expected a positive number, found {seconds}"
        )));
    }
    Ok(vec![format!("duration_s={seconds}")])
}

/// One closed-loop run's report; `depth_model` overrides `camera.depth.model`.
fn closed_loop(
    scenario: &std::path::Path,
    seconds: f64,
    seed: u64,
    depth_model: Option<&str>,
) -> Result<serde_json::Value, CliError> {
    let mut sets = seconds_set(seconds)?;
    sets.push(format!("seed={seed}"));
    sets.extend(depth_model.map(|m| format!("camera.depth.model=\"{m}\"")));
    let sc = sim::scenario::Scenario::load(scenario, &sets)?;
    let mut sim = sim::run::Simulation::new(&sc)?;
    let dt = 1.0 / sc.cfg.physics_hz;
    let steps = sim.total_steps();
    // The first simulated second holds the cold cost (shader compiles, the model's first runs);
    // then windows of a tenth of the run (at least a second) give the steady rate and memory.
    let first = (sc.cfg.physics_hz.round() as u64).min(steps);
    let window = ((steps - first) / 10).max(sc.cfg.physics_hz.round() as u64);
    let wall = Instant::now();
    for _ in 0..first {
        sim.step()?;
    }
    let first_wall = wall.elapsed().as_secs_f64();
    let mut windows = Vec::new();
    let (mut done, mut mark) = (first, Instant::now());
    while done < steps {
        let n = window.min(steps - done);
        for _ in 0..n {
            sim.step()?;
        }
        done += n;
        let w = mark.elapsed().as_secs_f64();
        // The trace the run keeps for trace.csv and tracker.csv grows with it by design (~1 MB a
        // simulated minute); the rest of the resident memory must stay flat.
        windows.push(json!({
            "sim_time_s": done as f64 * dt,
            "realtime_factor": n as f64 * dt / w.max(1e-9),
            "resident_mb": resident_mb(),
            "trace_mb": sim.trace_bytes() as f64 / 1048576.0,
        }));
        mark = Instant::now();
    }
    let wall_seconds = wall.elapsed().as_secs_f64();
    let warm_wall = wall_seconds - first_wall;
    let t = sim::run::finish(sim, wall_seconds)?.timing;
    let report = json!({
        "scenario": scenario.display().to_string(),
        "seed": seed,
        "sim_seconds": sc.cfg.duration_s,
        "wall_seconds": wall_seconds,
        "realtime_factor": t.realtime_factor,
        "first_second_wall_s": first_wall,
        // A run of a second or less has no steady part: null, not a rate that was never measured.
        "realtime_factor_after_first_second":
            (steps > first).then(|| (steps - first) as f64 * dt / warm_wall.max(1e-9)),
        "windows": windows,
        "detector": format!("{:?}", sc.cfg.detector.kind).to_lowercase(),
        "depth_model": format!("{:?}", sc.cfg.camera.depth.model).to_lowercase(),
        "camera_hz": sc.cfg.camera.rate_hz,
        "detector_hz": sc.cfg.detector.rate_hz,
        "lidar_hz": sc.cfg.lidar.frame_hz,
        "stage_share": t.stage_share,
        "detector_busy_fraction": t.detector_busy_fraction,
        "tracker_update_us_p50": t.tracker_update_us_p50,
        "tracker_update_us_p99": t.tracker_update_us_p99,
    });
    Ok(report)
}

/// This process's resident memory (VmRSS), MB; None where /proc is not there.
fn resident_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

/// What the tracker was fed, in order.
enum Input {
    /// An image's gated boxes.
    Boxes {
        boxes: Vec<tracker::detect::BBox>,
        image_stamp_s: f64,
        depth: tracker::sensors::DepthImage,
    },
    Lidar(tracker::sensors::PointCloud),
    /// The camera's world pose at a frame's end (the world-frame tracker's pose source).
    Pose(f64, nalgebra::Isometry3<f64>),
}

/// The tracker's inputs in order, and the extrinsic it used.
type Taped = (Vec<Input>, Option<nalgebra::Isometry3<f64>>);

/// A recorder that keeps the tracker's inputs (and the extrinsic it used).
#[derive(Default)]
struct Tape {
    inputs: std::rc::Rc<std::cell::RefCell<Taped>>,
    /// Depth images by their capture's stamp.
    depth: Vec<(f64, tracker::sensors::DepthImage)>,
}

impl sim::record::Recorder for Tape {
    fn poses(&mut self, _: f64, _: &sim::record::Poses) {}
    fn camera(
        &mut self,
        _: f64,
        stamp_s: f64,
        _: &tracker::sensors::ColorImage,
        depth: &tracker::sensors::DepthImage,
        _: &nalgebra::Isometry3<f64>,
    ) {
        self.depth.retain(|(s, _)| *s > stamp_s - 1.0);
        self.depth.push((stamp_s, depth.clone()));
    }
    fn detections(
        &mut self,
        _: f64,
        image_stamp_s: f64,
        detections: &[tracker::detect::Detection],
        _: &[tracker::detect::BBox],
    ) {
        if let Some((_, depth)) = self.depth.iter().find(|(s, _)| *s == image_stamp_s) {
            self.inputs.borrow_mut().0.push(Input::Boxes {
                boxes: detections.iter().map(|d| d.bbox).collect(),
                image_stamp_s,
                depth: depth.clone(),
            });
        }
    }
    fn lidar(&mut self, _: f64, v: &sim::record::TrackerView) {
        let mut tape = self.inputs.borrow_mut();
        tape.0.push(Input::Pose(v.cloud.stamp_s + v.cloud.duration_s, v.t_world_cam));
        tape.0.push(Input::Lidar(v.cloud.clone()));
        tape.1 = Some(v.t_world_cam.inverse() * v.t_world_lidar);
    }
    fn command(&mut self, _: f64, _: Option<nalgebra::Vector2<f64>>, _: &tracker::follow::Twist) {}
    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}

fn tracker_alone(scenario: &std::path::Path, seconds: f64, repeats: usize) -> Result<(), CliError> {
    let sc = sim::scenario::Scenario::load(scenario, &seconds_set(seconds)?)?;
    if !sc.cfg.perception.enabled {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "{}: the tracker is off (perception.enabled = false)",
            scenario.display()
        )));
    }
    let tape = Tape::default();
    let inputs = tape.inputs.clone();
    let mut sim = sim::run::Simulation::new(&sc)?;
    sim.set_recorder(Box::new(tape));
    sim::run::run_with(sim)?;
    let (inputs, extrinsic) = std::mem::take(&mut *inputs.borrow_mut());
    let extrinsic = extrinsic.context("the run produced no LiDAR frame")?;
    let mut us = Vec::new();
    for _ in 0..repeats.max(1) {
        let mut fusion = tracker::fusion::Fusion::new(
            sc.cfg.tracker.clone(),
            sc.cfg.camera.intrinsics,
            extrinsic,
        )
        .with_lidar_blind_zone(sc.cfg.lidar.blind_zone_m);
        for input in &inputs {
            match input {
                Input::Boxes { boxes, image_stamp_s, depth } => {
                    fusion.on_boxes(boxes, *image_stamp_s, Some(depth.clone()))
                }
                Input::Pose(t, pose) => fusion.on_pose(*t, *pose),
                Input::Lidar(cloud) => {
                    let start = Instant::now();
                    std::hint::black_box(fusion.on_lidar(cloud));
                    us.push(start.elapsed().as_secs_f64() * 1e6);
                }
            }
        }
    }
    let pct = |p: f64| sim::score::percentile(&us, p);
    let frames = inputs.iter().filter(|i| matches!(i, Input::Lidar(_))).count();
    // Each frame's fastest replay: its cost with the machine's interruptions (a VM's steal, the
    // scheduler) taken out, which the plain percentiles include.
    let best: Vec<f64> = (0..frames)
        .map(|f| us.iter().skip(f).step_by(frames).copied().fold(f64::INFINITY, f64::min))
        .collect();
    // Whether a box arrived before each frame (the frame measures its ROI), from the tape.
    let (mut boxed, mut pending) = (Vec::with_capacity(frames), false);
    for input in &inputs {
        match input {
            Input::Boxes { .. } => pending = true,
            Input::Lidar(_) => boxed.push(std::mem::take(&mut pending)),
            Input::Pose(..) => {}
        }
    }
    let best_where = |with_box: bool| {
        best.iter()
            .zip(&boxed)
            .filter(|(_, b)| **b == with_box)
            .map(|(t, _)| *t)
            .collect::<Vec<f64>>()
    };
    let points = inputs
        .iter()
        .map(|i| if let Input::Lidar(c) = i { c.points.len() } else { 0 })
        .sum::<usize>() as f64
        / frames.max(1) as f64;
    let report = json!({
        "scenario": scenario.display().to_string(),
        "lidar_frames": frames,
        "boxes": inputs.iter().filter(|i| matches!(i, Input::Boxes { .. })).count(),
        "points_per_frame": points,
        "repeats": repeats.max(1),
        "update_us_p50": pct(50.0),
        "update_us_p99": pct(99.0),
        "update_us_max": us.iter().copied().fold(0.0, f64::max),
        "best_of_repeats_us_p50": sim::score::percentile(&best, 50.0),
        "best_of_repeats_us_p99": sim::score::percentile(&best, 99.0),
        "fixed_work_us_p99": fixed_work_p99(pct(50.0), us.len()),
        "box_frames_best_us_p50": sim::score::percentile(&best_where(true), 50.0),
        "other_frames_best_us_p50": sim::score::percentile(&best_where(false), 50.0),
    });
    crate::console::say!("{}", serde_json::to_string_pretty(&report).context("serialising")?)?;
    Ok(())
}

/// This machine's own spread: the p99 of `samples` runs of a fixed loop as long as `us` (the
/// tracker's p50), µs. Where it is far above `us`, the tracker's p99 is as much the machine's.
fn fixed_work_p99(us: f64, samples: usize) -> f64 {
    let spin = |n: u64| {
        let start = Instant::now();
        let mut x = 1u64;
        for i in 0..n {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(i));
        }
        start.elapsed().as_secs_f64() * 1e6
    };
    // Iterations per µs from the fastest of a few long runs.
    let per_us = (0..5).map(|_| 1e6 / spin(1_000_000)).fold(0.0, f64::max);
    let n = (us * per_us).max(1.0) as u64;
    let times: Vec<f64> = (0..samples).map(|_| spin(n)).collect();
    sim::score::percentile(&times, 99.0)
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
            let hits_one =
                dirs.iter().filter(|d| ray_scene.cast(&world, &origin, d, 190.0).is_some()).count();
            let one = rays as f64 / t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let hits_all = dirs
                .par_iter()
                .filter(|d| ray_scene.cast(&world, &origin, d, 190.0).is_some())
                .count();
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
            let (ids, _) = world.data.multi_ray(
                &[p.x, p.y, p.z],
                batch,
                Some(&[1, 1, 1, 0, 0, 0]),
                true,
                Some(head),
                190.0,
                None,
            );
            hits_multi += ids.iter().filter(|g| g.is_some()).count();
        }
        let multi = rays as f64 / t4.elapsed().as_secs_f64();
        if let Some(serde_json::Value::Object(mj)) = entry.get_mut("mujoco") {
            mj.insert("multi_ray_rays_per_s_one_core".into(), json!(multi));
            mj.insert("multi_ray_hit_fraction".into(), json!(hits_multi as f64 / rays as f64));
        }
        entry.insert("lidar_backend".into(), json!("bvh"));
        // Camera: render + readback of colour and depth at 640×480, then with the depth model,
        // from a camera panning along views that never repeat (a fixed or repeated view would
        // flatter the renderer's caches). The cold cost (device, pipelines, the first frame's
        // compiles) is reported apart; then 10 frames of warm-up and the timed frames.
        let spec = sim::camera::CameraSpec::default();
        let head_cam = world.sensor_mounts()?.head_cam;
        let pan = |i: u32| -> nalgebra::Isometry3<f64> {
            let turn = nalgebra::UnitQuaternion::from_euler_angles(
                0.0,
                0.1 * (i as f64 * 0.05).sin(),
                i as f64 * 0.6f64.to_radians(),
            );
            nalgebra::Isometry3::from_parts(p.into(), q * turn) * head_cam
        };
        let t_setup = Instant::now();
        let mut renderer = sim::camera::Renderer::new(&world, spec.intrinsics)?;
        entry.insert("render_setup_ms".into(), json!(t_setup.elapsed().as_secs_f64() * 1e3));
        let t_first = Instant::now();
        renderer.render(&world, &pan(0))?;
        entry.insert("render_first_frame_ms".into(), json!(t_first.elapsed().as_secs_f64() * 1e3));
        let (warm_up, frames) = (10, 120);
        for i in 1..=warm_up {
            renderer.render(&world, &pan(i))?;
        }
        let t2 = Instant::now();
        for i in warm_up + 1..=warm_up + frames {
            renderer.render(&world, &pan(i))?;
        }
        entry.insert("render_fps".into(), json!(frames as f64 / t2.elapsed().as_secs_f64()));
        entry.insert("renderer".into(), json!(renderer.adapter));
        let mut camera = sim::camera::D435i::new(&world, spec, 1)?;
        for i in 0..warm_up {
            camera.capture(&world, 0.0, &pan(1000 + i))?;
        }
        let t3 = Instant::now();
        for i in 0..frames {
            camera.capture(&world, 0.0, &pan(2000 + i))?;
        }
        entry.insert("capture_fps".into(), json!(frames as f64 / t3.elapsed().as_secs_f64()));
        entry.insert("threads".into(), json!(rayon::current_num_threads()));
        out.insert(scene_name(&scene), serde_json::Value::Object(entry));
    }
    crate::console::say!("{}", serde_json::to_string_pretty(&out).context("serialising")?)?;
    Ok(())
}

fn physics(scenes: Vec<PathBuf>, seconds: f64) -> Result<(), CliError> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--seconds: expected a positive number, found {seconds}"
        )));
    }
    let mut out = serde_json::Map::new();
    for scene in default_scenes(scenes) {
        let mut world = World::load(&scene)?;
        let dt = world.timestep();
        let mut fc =
            sim::uav::FlightController::new(world.uav_params()?, sim::uav::Gains::default());
        let hover = sim::uav::Reference::hold(Vector3::new(1.5, 0.0, 1.2), 0.0);
        world.set_uav_pose(&hover.p, 0.0);
        world.set_uav_motor_state(fc.hover_throttle());
        world.set_ugv_pose(-1.0, 0.0, 0.0);
        let mut drive =
            sim::ugv::SkidSteer::new(world.ugv_params()?, sim::ugv::DriveLimits::default(), 3.0);
        let steps = (seconds / dt).round() as u64;
        let (mut t_physics, mut t_loop) = (0.0, 0.0);
        for _ in 0..steps {
            let t0 = Instant::now();
            world.begin_step();
            let t_begun = Instant::now();
            let s = world.uav_state();
            world.set_uav_throttle(&fc.update(&s, &hover, dt));
            let measured = sim::ugv::achieved_twist(&world.ugv_state());
            let (wheels, _) =
                drive.command(tracker::follow::Twist { v_mps: 0.5, w_radps: 0.3 }, measured, dt);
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
    crate::console::say!("{}", serde_json::to_string_pretty(&out).context("serialising")?)?;
    Ok(())
}
