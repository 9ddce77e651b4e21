//! The learned detector: labels from the drone's geometry, ONNX Runtime against PyTorch, the
//! evaluation command, and the model in the loop.
mod common;

use common::{repo, tandem};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use sim::camera::{BodyOutline, CameraSpec, D435i};
use sim::world::World;
use tracker::yolo::{YoloConfig, YoloDetector};

/// The camera at the room's west side looking +x (optical z forward, x right, y down).
fn camera() -> Isometry3<f64> {
    let optical = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0,
    ));
    Isometry3::from_parts(
        Translation3::new(-2.0, 0.0, 1.2),
        UnitQuaternion::from_rotation_matrix(&optical),
    )
}

#[test]
fn a_drone_at_a_known_pose_gets_the_box_its_projection_implies() {
    let mut w = World::load(&repo().join("scenes/indoor_vicon.xml")).unwrap();
    let k = CameraSpec::default().intrinsics;
    let mut cam = D435i::new(&w, CameraSpec::default(), 1).unwrap();
    let outline = BodyOutline::new(&w, w.uav_body());
    // 3 m ahead, level, 0.2 m left of the axis: the box spans the airframe's projected extent.
    w.set_uav_attitude(&Vector3::new(1.0, 0.2, 1.2), &UnitQuaternion::identity());
    w.data.forward();
    let t = camera();
    let f = cam.capture(&w, 0.0, &t).unwrap();
    let visible = outline.visible_box(&w, &k, &t, &f.z_true_m).expect("in plain view");
    let projected = outline.image_box(&w, &k, &t).unwrap();
    for (a, b) in [
        (visible.u0, projected.u0),
        (visible.v0, projected.v0),
        (visible.u1, projected.u1),
        (visible.v1, projected.v1),
    ] {
        assert!((a - b).abs() < 1.0, "visible {visible:?} vs projected {projected:?}");
    }
    // The F330's 0.33 m motor diagonal plus 0.2 m propellers at 3 m: about 0.45 m across, ≈ 90 px.
    assert!((70.0..110.0).contains(&(visible.u1 - visible.u0)), "{visible:?}");
    let centre = k.project(&(t.inverse() * Point3::new(1.0, 0.2, 1.2))).unwrap();
    assert!(
        (visible.center().0 - centre.x).abs() < 3.0 && (visible.center().1 - centre.y).abs() < 6.0
    );
    // Behind the east wall: hidden, so no label.
    w.set_uav_attitude(&Vector3::new(4.5, 0.0, 1.2), &UnitQuaternion::identity());
    w.data.forward();
    let f = cam.capture(&w, 0.0, &t).unwrap();
    assert!(outline.visible_box(&w, &k, &t, &f.z_true_m).is_none());
}

/// Each shipped model: the default and the one trained across procedural scenes.
#[test]
fn onnx_runtime_matches_pytorch_on_the_reference_input() {
    for name in ["uav_detector", "uav_detector_scenes"] {
        matches_pytorch(name);
    }
}

fn matches_pytorch(name: &str) {
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo().join(format!("models/{name}.json"))).unwrap(),
    )
    .unwrap();
    let probe = &meta["probe"];
    let size = probe["size"].as_u64().unwrap() as u32;
    // The pattern train.py fed PyTorch: ((7x + 13y + 29c) mod 255) / 255.
    let n = size as usize;
    let chw: Vec<f32> = (0..3 * n * n)
        .map(|i| ((7 * (i % n) + 13 * ((i / n) % n) + 29 * (i / (n * n))) % 255) as f32 / 255.0)
        .collect();
    let mut det = YoloDetector::load(
        &repo().join(format!("models/{name}.onnx")),
        &sim::detector::ort_library(),
        YoloConfig { input_size: size, threads: 1, ..Default::default() },
    )
    .unwrap();
    let rows = det.raw(&chw, size).unwrap();
    for (cell, want) in
        probe["cells"].as_array().unwrap().iter().zip(probe["rows"].as_array().unwrap())
    {
        let got = rows[cell.as_u64().unwrap() as usize];
        for (g, w) in got.iter().zip(want.as_array().unwrap()) {
            let w = w.as_f64().unwrap();
            assert!(
                (*g as f64 - w).abs() <= 1e-4 * w.abs().max(1.0),
                "{name}: cell {cell}: ort {got:?} vs PyTorch {want}"
            );
        }
    }
    let sum: f64 = rows.iter().flatten().map(|&v| v as f64).sum();
    let want = probe["checksum"].as_f64().unwrap();
    assert!((sum - want).abs() <= 1e-4 * want.abs(), "{name}: checksum {sum} vs {want}");
}

#[test]
fn eval_detector_reports_each_input_size_and_rejects_bad_labels() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("ds");
    let out =
        tandem(&["dataset", "--out", &data.display().to_string(), "--n", "10", "--seed", "5"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(data.join("data.yaml")).unwrap().contains("nc: 1"));
    let labels = std::fs::read_dir(data.join("labels/train")).unwrap().count()
        + std::fs::read_dir(data.join("labels/val")).unwrap().count();
    assert_eq!(labels, 10);
    let out = tandem(&[
        "eval-detector",
        "--data",
        &data.display().to_string(),
        "--split",
        "train",
        "--sizes",
        "320,416",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r.as_array().unwrap().len(), 2);
    for (o, size) in r.as_array().unwrap().iter().zip([320, 416]) {
        assert_eq!(o["input_size"], size);
        for key in ["ap50", "precision", "recall", "fps"] {
            assert!(o[key].is_number(), "{key} in {o}");
        }
    }
    let first =
        std::fs::read_dir(data.join("labels/train")).unwrap().next().unwrap().unwrap().path();
    std::fs::write(&first, "0 0.5 0.5 wide 0.1\n").unwrap();
    let out = tandem(&[
        "eval-detector",
        "--data",
        &data.display().to_string(),
        "--split",
        "train",
        "--sizes",
        "320",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains(&first.file_name().unwrap().to_string_lossy().to_string())
    );
    let out = tandem(&[
        "eval-detector",
        "--data",
        &data.display().to_string(),
        "--model",
        "no/such.onnx",
        "--sizes",
        "320",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such.onnx"));
}

#[test]
fn the_learned_detector_closes_the_loop() {
    let out = common::fly("indoor_tracking.toml", &["duration_s=6"]);
    let t = out.score.tracker.clone().unwrap();
    assert!(
        t.detection_rate_hz > 10.0,
        "the model sees the drone: {} boxes/s",
        t.detection_rate_hz
    );
    assert!(t.locked_fraction > 0.95 && t.rmse_3d_m.is_some_and(|r| r < 0.1), "{t:?}");
    // The model runs on its own thread while the loop goes on: its timing must not show.
    let again = common::fly("indoor_tracking.toml", &["duration_s=6"]);
    assert_eq!(out.score, again.score, "same scenario and seed, same score");
}

#[test]
fn the_dataset_draws_far_drones_no_slivers_and_the_yellow_ball_as_an_unlabelled_hard_negative() {
    use sim::dataset::{DatasetSpec, Generator};
    // Backgrounds only, the ball in every one or in none: the same first view (same seed) shows
    // more ball-yellow with it (the hall's pillar stripes are that yellow too), and no label.
    let yellow = |share: f64, seed: u64| {
        let spec = DatasetSpec {
            background_fraction: 1.0,
            distractor_fraction: share,
            ..Default::default()
        };
        let s =
            Generator::new(World::load(&repo().join("scenes/warehouse.xml")).unwrap(), spec, seed)
                .unwrap()
                .sample()
                .unwrap();
        assert!(s.label.is_none() && s.distance_m.is_none());
        s.color
            .rgb
            .chunks_exact(3)
            .filter(|p| p[0] > 150 && p[1] > 130 && p[2] < 60 && p[0] as i32 - p[2] as i32 > 120)
            .count()
    };
    let seen = (1..=8).filter(|&seed| yellow(1.0, seed) > yellow(0.0, seed)).count();
    assert!(seen >= 5, "the yellow ball in view in {seen} of 8 images");
    // Drones only, outdoors: the distance is uniform over 1–12 m, so far ones are common.
    let spec = DatasetSpec { background_fraction: 0.0, ..Default::default() };
    let mut g =
        Generator::new(World::load(&repo().join("scenes/outdoor_field.xml")).unwrap(), spec, 4)
            .unwrap();
    let samples: Vec<_> = (0..24).map(|_| g.sample().unwrap()).collect();
    // No slivers: a label shows at least 4 px each way.
    assert!(
        samples.iter().filter_map(|s| s.label).all(|b| b.u1 - b.u0 >= 4.0 && b.v1 - b.v0 >= 4.0)
    );
    let d: Vec<f64> = samples.iter().filter_map(|s| s.distance_m).collect();
    assert!(d.len() >= 22 && d.iter().all(|d| (1.0..12.0).contains(d)), "{d:?}");
    assert!(d.iter().filter(|&&d| d > 8.0).count() >= 4, "far drones: {d:?}");
}

#[test]
fn the_int8_model_finds_what_the_float_one_finds() {
    let mut w = World::load(&repo().join("scenes/indoor_vicon.xml")).unwrap();
    let mut cam = D435i::new(&w, CameraSpec::default(), 1).unwrap();
    let load = |f: &str| {
        YoloDetector::load(
            &repo().join(f),
            &sim::detector::ort_library(),
            YoloConfig { threads: 1, ..Default::default() },
        )
        .unwrap()
    };
    let (mut fp32, mut int8) =
        (load("models/uav_detector.onnx"), load("models/uav_detector_int8.onnx"));
    // Near and far, level and banked: the same box, a score on the same side of the 0.9 gate.
    for (x, roll) in [(0.0, 0.0), (1.5, 0.4), (3.0, -0.3)] {
        w.set_uav_attitude(
            &Vector3::new(x, 0.3, 1.3),
            &UnitQuaternion::from_euler_angles(roll, 0.0, 0.5),
        );
        w.data.forward();
        let f = cam.capture(&w, 0.0, &camera()).unwrap();
        let (a, b) = (fp32.try_detect(&f.color).unwrap(), int8.try_detect(&f.color).unwrap());
        let (a, b) =
            (a.first().expect("float finds the drone"), b.first().expect("int8 finds the drone"));
        assert!(
            a.confidence > 0.9 && b.confidence > 0.9,
            "at {x} m: {} vs {}",
            a.confidence,
            b.confidence
        );
        assert!(a.bbox.iou(&b.bbox) > 0.85, "at {x} m: {:?} vs {:?}", a.bbox, b.bbox);
    }
}
