//! Helpers shared by the integration tests.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::PathBuf;

pub mod mutate;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use sim::run::{RunOutput, run};
use sim::scenario::Scenario;
use sim::world::World;

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The `tandem` program run from the repository root, as a user runs it.
pub fn tandem(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("tandem runs")
}

pub fn scenario(name: &str, overrides: &[&str]) -> Scenario {
    let file = repo().join("scenes").join(name);
    let sets: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scenario::load(&file, &sets).unwrap_or_else(|e| panic!("{e}"))
}

pub fn fly(name: &str, overrides: &[&str]) -> RunOutput {
    run(&scenario(name, overrides)).unwrap_or_else(|e| panic!("{e}"))
}

/// The authors' logged indoor flight, read from the reference data directory at run time (never
/// copied here): `$TANDEM_DATA_DIR`, default ../shared/reference beside the checkout. The tests that
/// call this say so in their names' module docs and fail with this message when it is absent.
pub fn authors_flight() -> PathBuf {
    let p = sim::data_dir().join("gta-indoor/uav_gt.txt");
    assert!(
        p.is_file(),
        "this test uses the authors' logged flight, {}, which is not there: set TANDEM_DATA_DIR to the folder holding gta-indoor/uav_gt.txt (README, \"Reference data\")",
        p.display()
    );
    p
}

/// A test room: the vehicles parked behind the camera, the sensor head at (0, 0, 1) facing +x,
/// `extra` geoms in the world body.
pub fn scene(dir: &std::path::Path, extra: &str) -> World {
    let models = repo().join("scenes/models");
    let xml = format!(
        r#"<mujoco><compiler angle="degree"/>
        <include file="{m}/f330.xml"/><include file="{m}/scout_mini.xml"/><include file="{m}/sensor_head.xml"/>
        <worldbody><light directional="true" dir="0 0 -1" diffuse="0.8 0.8 0.8"/>{extra}</worldbody></mujoco>"#,
        m = models.display()
    );
    let file = dir.join("scene.xml");
    std::fs::write(&file, xml).unwrap();
    let mut w = World::load(&file).unwrap_or_else(|e| panic!("{e}"));
    w.set_ugv_pose(-6.0, 0.0, 0.0);
    w.set_uav_pose(&Vector3::new(-6.0, 2.0, 1.0), 0.0);
    w.set_sensor_head_pose(&Vector3::new(0.0, 0.0, 1.0), &UnitQuaternion::identity());
    w.data.forward();
    w
}

pub fn camera_pose(w: &World) -> Isometry3<f64> {
    let (p, q) = w.sensor_head_pose();
    Isometry3::from_parts(p.into(), q) * w.sensor_mounts().unwrap().head_cam
}
