//! `tandem snapshot`: the sensors' view at one instant of a scenario, written as files to look at.
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use nalgebra::Point3;
use serde_json::json;
use sim::camera::{BodyOutline, D435i, PendingDepth};
use sim::run::Simulation;
use sim::scenario::Scenario;

use crate::CliError;

#[derive(clap::Args)]
pub struct SnapshotArgs {
    /// Scenario file (TOML).
    scenario: PathBuf,
    /// Sim time of the snapshot, seconds.
    #[arg(long)]
    time: f64,
    /// Override a scenario key, validated like the file.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
}

pub fn snapshot(a: SnapshotArgs) -> Result<(), CliError> {
    let SnapshotArgs { scenario, time: time_s, set, out } = a;
    let (scenario, out) = (scenario.as_path(), out.as_path());
    let sc = Scenario::load(scenario, &set)?;
    if !(time_s.is_finite() && time_s >= 0.0 && time_s <= sc.cfg.duration_s) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--time: expected a time within the scenario's 0..{} s, found {time_s}",
            sc.cfg.duration_s
        )));
    }
    let out_dir = crate::output::OutDir::prepare(out, "--out", &FILES)?;
    let out = out_dir.staging();
    let mut sim = Simulation::new(&sc)?;
    let steps = (time_s * sc.cfg.physics_hz).round() as u64;
    for _ in 0..steps {
        sim.step()?;
    }
    let head = sim.sense();
    let world = &sim.world;
    let mounts = world.sensor_mounts()?;
    let (t_world_cam, t_world_lidar) = (head * mounts.head_cam, head * mounts.head_lidar);
    let spec = sc.cfg.camera.clone();
    let mut camera = D435i::new(world, spec.clone(), sc.cfg.seed ^ 0xD435)?;
    let (color, _, pending) = camera.capture_deferred(world, sim.time(), &t_world_cam, None)?;
    // The stereo depth of the whole frame and the IR pair that made it, whatever the model.
    let stereo = camera.stereo_snapshot(world, sim.time(), &t_world_cam)?;
    let depth = match pending {
        PendingDepth::Ready(d) => d,
        PendingDepth::Stereo(_) => stereo.depth.clone(),
    };
    let k = spec.intrinsics;
    image::save_buffer(
        out.join("color.png"),
        &color.rgb,
        k.width,
        k.height,
        image::ExtendedColorType::Rgb8,
    )
    .context("writing color.png")?;
    let z16 = |name: &str, d: &[u16]| -> anyhow::Result<()> {
        let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
            k.width,
            k.height,
            d.to_vec(),
        )
        .context("depth image size")?;
        img.save(out.join(name)).with_context(|| format!("writing {name}"))
    };
    z16("depth.png", &depth.depth_mm)?;
    z16("depth_stereo.png", &stereo.depth.depth_mm)?;
    for (name, ir, (_, _, w, h)) in [
        ("ir_left.png", &stereo.ir_left, stereo.left_window),
        ("ir_right.png", &stereo.ir_right, stereo.right_window),
    ] {
        let grey: Vec<u8> = ir.iter().map(|&v| v as u8).collect();
        image::save_buffer(out.join(name), &grey, w, h, image::ExtendedColorType::L8)
            .with_context(|| format!("writing {name}"))?;
    }

    let mut ply = String::new();
    // No frame yet (the LiDAR off, or the snapshot before its first): an empty cloud saying so.
    let (stamp, points) = sim
        .last_lidar()
        .map_or((None, vec![]), |f| (Some(f.cloud.stamp_s), f.cloud.points.clone()));
    let when = stamp.map_or("no LiDAR frame yet".into(), |s| format!("LiDAR frame at {s:.3} s"));
    write!(ply, "ply\nformat ascii 1.0\ncomment tandem {when}, Livox Avia sensor frame (x forward, y left, z up)\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar intensity\nproperty float offset_s\nend_header\n", points.len()).ok();
    for p in &points {
        writeln!(ply, "{} {} {} {} {}", p.p.x, p.p.y, p.p.z, p.intensity, p.offset_s).ok();
    }
    std::fs::write(out.join("cloud.ply"), ply).context("writing cloud.ply")?;

    let uav = world.uav_state().p_world;
    let p_cam = t_world_cam.inverse() * Point3::from(uav);
    let p_lidar = t_world_lidar.inverse() * Point3::from(uav);
    let t_cam_lidar = mounts.cam_lidar();
    let uv = k.project(&p_cam);
    let drone_points = sim.last_lidar().map_or(0, |f| {
        f.hit_geoms.iter().filter(|&&g| world.geom_body(g) == world.uav_body()).count()
    });
    let truth = json!({
        "time_s": sim.time(),
        "renderer": camera.adapter(),
        "intrinsics": k,
        "drone_box_px": BodyOutline::new(world, world.uav_body()).image_box(world, &k, &t_world_cam).map(|b| [b.u0, b.v0, b.u1, b.v1]),
        "drone_center_px": uv.map(|v| [v.x, v.y]),
        "drone_in_camera_m": [p_cam.x, p_cam.y, p_cam.z],
        "drone_in_lidar_m": [p_lidar.x, p_lidar.y, p_lidar.z],
        "T_cam_lidar": { "translation_m": t_cam_lidar.translation.vector.as_slice(), "quaternion_wxyz": [t_cam_lidar.rotation.w, t_cam_lidar.rotation.i, t_cam_lidar.rotation.j, t_cam_lidar.rotation.k] },
        "lidar_frame": { "stamp_s": stamp, "points": points.len(), "drone_points": drone_points },
    });
    std::fs::write(
        out.join("truth.json"),
        serde_json::to_string_pretty(&truth).context("serialising")? + "\n",
    )
    .context("writing truth.json")?;
    const FILES: [&str; 7] = [
        "color.png",
        "depth.png",
        "depth_stereo.png",
        "ir_left.png",
        "ir_right.png",
        "cloud.ply",
        "truth.json",
    ];
    let dir = out_dir.dir().display().to_string();
    out_dir.commit(&FILES, &FILES)?;
    crate::console::say!(
        "wrote {dir}/{{{}}} at t = {:.3} s ({} LiDAR points, {drone_points} on the drone; rendered on {})",
        FILES.join(","),
        sim.time(),
        points.len(),
        camera.adapter()
    )?;
    Ok(())
}
