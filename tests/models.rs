//! The MJCF models have the real vehicles' dimensions and masses, and the sensor frames sit as
//! on the authors' rig.
mod common;

use common::repo;
use mujoco_rs::prelude::*;
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use sim::world::World;

fn load(scene: &str) -> World {
    World::load(&repo().join("scenes").join(scene)).unwrap_or_else(|e| panic!("{e}"))
}

fn site(w: &World, name: &str) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let m = w.model();
    let id = m.name_to_id(MjtObjBase::mjOBJ_SITE, name).unwrap_or_else(|| panic!("site {name}"));
    let q = m.site_quat()[id];
    (
        Vector3::from(m.site_pos()[id]),
        UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])),
    )
}

#[test]
fn both_scenes_load_with_every_vehicle_and_frame() {
    for scene in ["indoor_vicon.xml", "outdoor_field.xml"] {
        let w = load(scene);
        w.uav_params().unwrap();
        w.ugv_params().unwrap();
        for name in
            ["f330_center", "f330_bbox", "d435i_color_optical", "livox_avia", "scout_sensor_mount"]
        {
            site(&w, name);
        }
    }
}

#[test]
fn f330_has_its_real_size_mass_and_hover_throttle() {
    let w = load("indoor_vicon.xml");
    let p = w.uav_params().unwrap();
    assert!((p.mass_kg - 1.0).abs() < 0.05, "mass {:.3} kg", p.mass_kg);
    let diagonal = (p.rotor_pos[0] - p.rotor_pos[1]).xy().norm();
    assert!((diagonal - 0.330).abs() < 0.002, "motor-to-motor diagonal {diagonal:.4} m");
    let hover = p.mass_kg * 9.81 / (4.0 * p.rotor_max_thrust_n);
    assert!((0.30..=0.40).contains(&hover), "hover throttle {hover:.3}");
    assert!(p.motor_time_constant_s > 0.0 && p.linear_drag.iter().all(|&c| c > 0.0));
    // Two CCW and two CW rotors, diagonally paired, so yaw is controllable.
    assert_eq!(p.rotor_yaw_coeff.iter().filter(|&&k| k > 0.0).count(), 2);
    assert!(
        p.rotor_yaw_coeff[0] * p.rotor_yaw_coeff[1] > 0.0,
        "rotors 1 and 2 (a diagonal) spin the same way"
    );
}

#[test]
fn scout_mini_has_its_real_size_and_mass() {
    let w = load("outdoor_field.xml");
    let p = w.ugv_params().unwrap();
    assert!((p.mass_kg - 23.0).abs() < 0.5, "mass {:.2} kg", p.mass_kg);
    // Overall 612 x 580 x 245 mm: chassis length, wheel track plus tyre width, chassis top.
    let m = w.model();
    let chassis = m.name_to_id(MjtObjBase::mjOBJ_GEOM, "scout_chassis").unwrap();
    let (half, pos) = (m.geom_size()[chassis], m.geom_pos()[chassis]);
    assert!((2.0 * half[0] - 0.612).abs() < 0.002, "length {:.3}", 2.0 * half[0]);
    let width = p.track_m + 0.08;
    assert!((width - 0.580).abs() < 0.002, "width {width:.3}");
    assert!((pos[2] + half[2] - 0.245).abs() < 0.002, "height {:.3}", pos[2] + half[2]);
    assert!((2.0 * p.wheel_radius_m - 0.175).abs() < 0.001);
}

#[test]
fn camera_sits_above_the_lidar_with_the_authors_extrinsic() {
    let w = load("indoor_vicon.xml");
    let (p_cam, q_cam) = site(&w, "d435i_color_optical");
    let (p_lidar, q_lidar) = site(&w, "livox_avia");
    // T_cam_lidar: a LiDAR point in the camera's optical frame.
    let q = q_cam.inverse() * q_lidar;
    let t = q_cam.inverse() * (p_lidar - p_cam);
    let r = q.to_rotation_matrix();
    let expected = Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0);
    assert!((r.matrix() - expected).norm() < 1e-9, "LiDAR x must map to camera z: {r}");
    assert!((t - Vector3::new(0.029, 0.030, -0.006)).norm() < 1e-9, "translation {t:?}");
    assert!(p_cam.z > p_lidar.z, "camera above the LiDAR");
}

#[test]
fn the_sensor_head_rides_the_mast_or_the_hand() {
    let on_ugv = common::fly("outdoor_drive.toml", &["duration_s=3"]);
    assert!(on_ugv.trace.last().unwrap().ugv.xy().norm() > 1.0, "the UGV drove");
    let sc = common::scenario("outdoor_drive.toml", &["duration_s=3"]);
    let mut w = World::load(&sc.scene_path()).unwrap();
    w.set_ugv_pose(2.0, 1.0, 90f64.to_radians());
    let (p, q) = w.ugv_mount_pose();
    assert!((p - Vector3::new(2.0, 1.245, 0.412)).norm() < 1e-9, "mount at {p:?}");
    assert!((q * Vector3::x() - Vector3::y()).norm() < 1e-9, "mount faces the UGV's heading");
    w.set_sensor_head_pose(&p, &q);
    let (p2, _) = w.sensor_head_pose();
    assert_eq!(p, p2);
}
