//! The loop: one file that steps the world and every controller in it. Each physics step:
//! reference → flight controller → rotors; drag and wind → drone; scripted twist → skid steer →
//! wheels; rig → sensor head; then score against the truth and step MuJoCo.
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::Result;
use crate::lidar::Avia;
use crate::scenario::Scenario;
use crate::score::{ErrorStats, LidarScore, Score, Timing, UavScore, UgvScore};
use crate::uav::{FlightController, Gains};
use crate::ugv::{SkidSteer, achieved_twist};
use crate::world::World;

/// One row of the run's trace, written at 100 Hz.
#[derive(Clone, Debug)]
pub struct Sample {
    pub t: f64,
    pub uav: Vector3<f64>,
    pub reference: Vector3<f64>,
    pub scored: bool,
    pub tilt_deg: f64,
    pub ugv: Vector3<f64>,
    pub ugv_yaw: f64,
    pub v_cmd: f64,
    pub v: f64,
    pub w_cmd: f64,
    pub w: f64,
}

pub struct RunOutput {
    pub score: Score,
    pub timing: Timing,
    pub trace: Vec<Sample>,
    /// One-line notices for the user (e.g. a fallback that was taken).
    pub notices: Vec<String>,
}

/// A wind gust as a seeded Ornstein–Uhlenbeck process per axis.
struct Gust {
    rng: ChaCha8Rng,
    value: Vector3<f64>,
    sigma: f64,
    tau: f64,
}

impl Gust {
    fn step(&mut self, dt: f64) -> Vector3<f64> {
        if self.sigma > 0.0 {
            let a = (-dt / self.tau).exp();
            let b = self.sigma * (1.0 - a * a).sqrt();
            let n = Vector3::from_fn(|_, _| StandardNormal.sample(&mut self.rng));
            self.value = self.value * a + n * b;
        }
        self.value
    }
}

pub fn run(sc: &Scenario) -> Result<RunOutput> {
    let cfg = &sc.cfg;
    let mut world = World::load(&sc.scene_path())?;
    let dt = 1.0 / cfg.physics_hz;
    world.set_timestep(dt);

    let trajectory = sc.trajectory()?;
    let uav = world.uav_params()?;
    let drag = uav.linear_drag;
    let mut fc = FlightController::new(uav, Gains::default());
    let r0 = trajectory.at(0.0);
    let start = cfg.uav.start.map_or(r0.p, |s| Vector3::new(s[0], s[1], s[2]));
    world.set_uav_pose(&start, r0.yaw);
    world.set_uav_motor_state(fc.hover_throttle());

    let g = &cfg.ugv;
    world.set_ugv_pose(g.start[0], g.start[1], g.start[2].to_radians());
    let mut drive = SkidSteer::new(world.ugv_params()?, sc.drive_limits(), g.slip_factor);
    let twists = sc.twist_profile();
    let mut handheld = sc.handheld();

    let w = &cfg.uav.wind;
    let wind_mean = Vector3::from(w.mean_mps);
    // The gust stream is its own, so adding sensors later does not change the flight.
    let mut gust = Gust { rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x9E37_79B9_7F4A_7C15), value: Vector3::zeros(), sigma: w.gust_mps, tau: w.gust_time_s };

    let mut notices = Vec::new();
    let mut lidar = if cfg.lidar.enabled {
        let (pattern, notice) = sc.scan_pattern()?;
        notices.extend(notice);
        Some(Avia::new(&world, sc.lidar_spec(), pattern, cfg.lidar.backend, cfg.seed ^ 0x6C1D_A2A5))
    } else {
        None
    };
    let drone_body = world.uav_body();
    let (mut frames, mut points, mut drone_points) = (0u64, 0u64, 0u64);
    let mut head_prev: Option<(f64, Isometry3<f64>)> = None;

    let steps = (cfg.duration_s * cfg.physics_hz).round() as u64;
    let trace_every = ((cfg.physics_hz / 100.0).round() as u64).max(1);
    let (mut pos_err, mut v_err, mut w_err) = (ErrorStats::default(), ErrorStats::default(), ErrorStats::default());
    let mut max_tilt: f64 = 0.0;
    let mut distance = 0.0;
    let mut trace = Vec::with_capacity((steps / trace_every) as usize + 1);
    let wall = Instant::now();
    for step in 0..steps {
        world.begin_step();
        let t = world.time();
        let s = world.uav_state();
        let reference = trajectory.at(t);
        world.set_uav_throttle(&fc.update(&s, &reference, dt));
        let rot = s.q_world_body.to_rotation_matrix();
        let air = s.v_world - wind_mean - gust.step(dt);
        world.set_uav_external_force(&-(rot * drag.component_mul(&(rot.transpose() * air))));

        let ugv = world.ugv_state();
        let achieved = achieved_twist(&ugv);
        let (wheels, limited) = drive.command(twists.at(t), achieved, dt);
        world.set_wheel_speeds(&wheels);

        let (p_head, q_head) = match handheld.as_mut() {
            Some(h) => h.pose(t, dt, &s.p_world),
            None => world.ugv_mount_pose(),
        };
        world.set_sensor_head_pose(&p_head, &q_head);
        let head = Isometry3::from_parts(Translation3::from(p_head), q_head);
        if let (Some(avia), Some((t_prev, head_then))) = (lidar.as_mut(), head_prev) {
            // The points of the last step, cast from the sensor as it moved then.
            for f in avia.scan(&world, t_prev, t, &head_then, &head) {
                frames += 1;
                points += f.cloud.points.len() as u64;
                drone_points += f.hit_geoms.iter().filter(|&&g| world.geom_body(g) == drone_body).count() as u64;
            }
        }
        head_prev = Some((t, head));

        let scored = trajectory.scored(t);
        let e = (s.p_world - reference.p).norm();
        if scored {
            pos_err.add(e);
        }
        let tilt = FlightController::tilt_deg(&rot);
        max_tilt = max_tilt.max(tilt);
        v_err.add(achieved.v_mps - limited.v_mps);
        w_err.add(achieved.w_radps - limited.w_radps);
        distance += ugv.v_world.xy().norm() * dt;
        if step % trace_every == 0 {
            let (_, _, yaw) = ugv.q_world_body.euler_angles();
            trace.push(Sample {
                t,
                uav: s.p_world,
                reference: reference.p,
                scored,
                tilt_deg: tilt,
                ugv: ugv.p_world,
                ugv_yaw: yaw,
                v_cmd: limited.v_mps,
                v: achieved.v_mps,
                w_cmd: limited.w_radps,
                w: achieved.w_radps,
            });
        }
        world.end_step()?;
    }
    let wall_seconds = wall.elapsed().as_secs_f64();
    let sim_seconds = steps as f64 * dt;
    Ok(RunOutput {
        score: Score {
            scenario: sc.name.clone(),
            seed: cfg.seed,
            sim_seconds,
            uav: UavScore {
                reference_rmse_m: pos_err.rmse(),
                max_error_m: pos_err.max(),
                max_tilt_deg: max_tilt,
                scored_fraction: pos_err.count() as f64 / steps.max(1) as f64,
            },
            ugv: UgvScore { speed_error_rmse_mps: v_err.rmse(), yaw_rate_error_rmse_radps: w_err.rmse(), distance_m: distance },
            lidar: lidar.as_ref().map(|a| LidarScore {
                pattern: a.pattern().name().into(),
                frames,
                points_per_frame: points as f64 / frames.max(1) as f64,
                drone_points_per_frame: drone_points as f64 / frames.max(1) as f64,
            }),
        },
        timing: Timing {
            wall_seconds,
            realtime_factor: sim_seconds / wall_seconds.max(1e-9),
            physics_steps_per_s: steps as f64 / wall_seconds.max(1e-9),
        },
        trace,
        notices,
    })
}
