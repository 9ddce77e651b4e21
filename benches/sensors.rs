//! Criterion benchmarks of the sensors: LiDAR ray casting (both backends) and one camera capture,
//! in the indoor scene from the UGV's mast. `cargo bench --bench sensors`.
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Point3, Vector3};
use sim::camera::{CameraSpec, D435i};
use sim::lidar::{RayBackend, RayScene, Rosette, ScanPattern};
use sim::world::World;

fn world() -> World {
    let mut w = World::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/indoor_vicon.xml"))
        .expect("indoor scene");
    w.set_ugv_pose(-1.5, 0.0, 0.0);
    w.set_uav_pose(&Vector3::new(1.5, 0.0, 0.6), 0.0);
    w.data.forward();
    w
}

fn lidar(c: &mut Criterion) {
    let w = world();
    let (p, q) = w.ugv_mount_pose();
    let pattern = ScanPattern::Rosette(Rosette::default());
    // One 50 Hz frame's worth of rays.
    let dirs: Vec<Vector3<f64>> = (0..4800).map(|k| q * pattern.direction(k)).collect();
    for (name, backend) in
        [("lidar_frame_bvh", RayBackend::Bvh), ("lidar_frame_mujoco", RayBackend::Mujoco)]
    {
        let scene = RayScene::new(&w, backend);
        c.bench_function(name, |b| {
            b.iter(|| {
                dirs.iter().filter(|d| scene.cast(&w, &Point3::from(p), d, 190.0).is_some()).count()
            })
        });
    }
}

fn camera(c: &mut Criterion) {
    let w = world();
    let (p, q) = w.ugv_mount_pose();
    let t_cam = nalgebra::Isometry3::from_parts(p.into(), q)
        * w.sensor_mounts().expect("camera site").head_cam;
    let mut cam = D435i::new(&w, CameraSpec::default(), 1).expect("renderer");
    c.bench_function("camera_capture_640x480", |b| {
        b.iter(|| cam.capture(&w, 0.0, &t_cam).expect("capture"))
    });
}

criterion_group! {
    name = sensors;
    config = Criterion::default().sample_size(20);
    targets = lidar, camera
}
criterion_main!(sensors);
