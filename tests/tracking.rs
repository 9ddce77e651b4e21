//! The closed loop: the tracker fed by the simulated sensors, scored against the truth.
mod common;

use std::process::Command;

use common::{fly, repo};

#[test]
fn indoor_fusion_tracks_at_the_lidar_rate() {
    let out = fly("indoor_tracking.toml", &["duration_s=12"]);
    let t = out.score.tracker.expect("tracker score");
    let rmse = t.rmse_3d_m.expect("an estimate");
    assert!(rmse <= 0.07, "3D RMSE {rmse:.4} m");
    // Indoors 2–4 m away and never on the background.
    assert_eq!(t.false_lock_fraction, 0.0);
    assert!(
        t.true_lock_fraction > 0.95 && t.p95_error_m.is_some_and(|p| p >= rmse * 0.8 && p < 0.2),
        "{t:?}"
    );
    assert!(t.range_bands["2-4"].seconds > 6.0 && t.range_bands["2-4"].rmse_3d_m.is_some());
    assert!(t.range_bands["8-"].seconds == 0.0 && t.range_bands["8-"].rmse_3d_m.is_none());
    assert!(t.output_rate_hz >= 49.0, "output {:.1} Hz", t.output_rate_hz);
    assert!((t.detection_rate_hz - 16.0).abs() < 0.5 && (t.lidar_rate_hz - 50.0).abs() < 0.5);
    assert!(t.locked_fraction >= 0.99 && t.reinit_count == 0);
    assert!(t.time_to_lock_s.is_some_and(|s| s < 0.5));
    // Most updates between boxes come from LiDAR clusters, as in Algorithm 1.
    assert!(t.source_fraction[2] > 0.5, "sources {:?}", t.source_fraction);
    let timing = out.timing;
    assert!(timing.tracker_update_us_p50.is_some_and(|us| us > 0.0));
}

#[test]
fn camera_only_is_worse_along_the_optical_axis() {
    let fusion = fly("indoor_tracking.toml", &["duration_s=12"]).score.tracker.unwrap();
    let camera = fly("indoor_tracking.toml", &["duration_s=12", "tracker.mode=camera-only"])
        .score
        .tracker
        .unwrap();
    assert_eq!(camera.mode, "camera-only");
    assert_eq!(
        camera.source_fraction[0] + camera.source_fraction[2],
        0.0,
        "camera-only uses the depth image only"
    );
    // Depth-image noise grows as z²: 67 mm σ at 4 m.
    let (c, f) = (camera.rmse_xyz_m.unwrap()[2], fusion.rmse_xyz_m.unwrap()[2]);
    assert!(c > 1.2 * f, "z RMSE camera-only {c:.4} vs fusion {f:.4}");
}

#[test]
fn an_extrinsic_error_shows_in_the_score() {
    let good = fly("indoor_tracking.toml", &["duration_s=8"]).score.tracker.unwrap();
    let bad = fly(
        "indoor_tracking.toml",
        &["duration_s=8", "perception.extrinsic_translation_error_m=[0.0,0.0,0.15]"],
    )
    .score
    .tracker
    .unwrap();
    let (bad, good) = (bad.rmse_3d_m.unwrap(), good.rmse_3d_m.unwrap());
    assert!(bad > good + 0.05, "a 15 cm extrinsic error: {bad:.4} vs {good:.4}");
}

#[test]
fn the_authors_real_path_is_tracked_better_than_their_log() {
    let file = common::authors_flight();
    let out = fly(
        "indoor_replay.toml",
        &[&format!("uav.flight.file={}", file.display()), "duration_s=30"],
    );
    let t = out.score.tracker.unwrap();
    // The authors' own logged run on this path: 0.147 m 3D RMSE after lock.
    let rmse = t.rmse_3d_m.unwrap();
    assert!(rmse < 0.147, "3D RMSE {rmse:.4} m");
    assert!(t.output_rate_hz >= 49.0 && t.locked_fraction > 0.99);
}

#[test]
fn outdoor_following_keeps_the_drone_in_view() {
    let out = fly("outdoor_follow.toml", &["duration_s=20"]);
    let f = out.score.follow.expect("follow score");
    assert!(f.in_fov_fraction >= 0.95, "in view {:.3}", f.in_fov_fraction);
    assert!(f.distance_error_rmse_m < 1.5, "stand-off error {:.2} m", f.distance_error_rmse_m);
    assert!(out.score.ugv.distance_m > 5.0, "the UGV followed: {:.1} m", out.score.ugv.distance_m);
}

#[test]
fn a_drone_hovering_high_is_kept_in_view_from_farther_than_the_standoff() {
    // 2.6 m up, 7 m ahead: in the image from the start, but from the 2 m stand-off it would be
    // 45° up, where the camera's image reaches 21.6°.
    let sets = [
        "duration_s=8",
        "uav.flight={kind=\"hover\",position=[7.0,-2.0,2.6]}",
        "ugv.start=[0.0,-2.0,0.0]",
        "follow.standoff_m=2.0",
        "detector.kind=\"oracle\"",
    ];
    let kept = fly("outdoor_follow.toml", &sets).score.follow.unwrap();
    assert!(kept.in_fov_fraction >= 0.95, "in view {:.3}", kept.in_fov_fraction);
    let fixed = fly("outdoor_follow.toml", &[&sets[..], &["follow.keep_in_view=false"]].concat())
        .score
        .follow
        .unwrap();
    assert!(
        fixed.in_fov_fraction < 0.5,
        "the fixed stand-off drives under it: in view {:.3}",
        fixed.in_fov_fraction
    );
}

#[test]
fn a_drone_beyond_a_traffic_cone_is_never_tracked_on_the_cone() {
    // The drone hovers 10 m ahead at 0.9 m, the field's first cone 4 m ahead on the same line:
    // the box's ROI holds the cone's returns in front of the drone's. Taking the nearest group,
    // the track sat on the cone (97 % of the run more than 0.5 m off the drone).
    let sets = [
        "duration_s=4",
        "uav.flight={kind=\"hover\",position=[10.0,-2.0,0.9]}",
        "ugv.start=[0.0,-2.0,0.0]",
        "follow.standoff_m=2.0",
        "detector.kind=\"oracle\"",
    ];
    let t = fly("outdoor_follow.toml", &sets).score.tracker.unwrap();
    assert_eq!(t.false_lock_fraction, 0.0, "{t:?}");
    let paper = fly("outdoor_follow.toml", &[&sets[..], &["tracker.roi.min_span_m=0.0"]].concat())
        .score
        .tracker
        .unwrap();
    assert!(paper.false_lock_fraction > 0.5, "the nearest group is the cone: {paper:?}");
}

#[test]
fn the_follower_drives_round_the_cones_in_its_way() {
    // The drone hovers beyond the field's row of traffic cones (capsules of 0.12 m radius at
    // x = 4, 6, 8 on y = −2), the UGV starts on that row: the straight way runs through them.
    // The stand-off stays 2 m (kept in view, the drone 1.2 m up would be followed from 2.4 m).
    let sets = [
        "duration_s=11",
        "uav.flight={kind=\"hover\",position=[10.0,-2.0,1.2]}",
        "ugv.start=[0.0,-2.0,0.0]",
        "follow.standoff_m=2.0",
        "follow.keep_in_view=false",
        "detector.kind=\"oracle\"",
    ];
    // The UGV's wheel spheres stand out to 0.34 m from its centre line.
    let clearance = |trace: &[sim::run::Sample]| {
        let cones = [[4.0, -2.0], [6.0, -2.0]];
        trace
            .iter()
            .map(|s| {
                cones
                    .iter()
                    .map(|c| (s.ugv.x - c[0]).hypot(s.ugv.y - c[1]))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(f64::INFINITY, f64::min)
    };
    let avoid = fly("outdoor_follow.toml", &sets);
    let end = avoid.trace.last().unwrap().ugv;
    assert!(
        clearance(&avoid.trace) > 0.12 + 0.34,
        "came within {:.2} m of a cone's axis",
        clearance(&avoid.trace)
    );
    assert!(end.x > 6.5, "got past the cones: ended at x = {:.2}", end.x);
    let blind = fly("outdoor_follow.toml", &[&sets[..], &["follow.avoid.enabled=false"]].concat());
    assert!(
        clearance(&blind.trace) < 0.12 + 0.34,
        "the authors' follower drives into the first cone"
    );
}

#[test]
fn expectations_set_the_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(repo().join("scenes/indoor_tracking.toml")).unwrap();
    let base = base
        .split("[expect]")
        .next()
        .unwrap()
        .replace(
            "scene = \"indoor_vicon.xml\"",
            &format!("scene = \"{}\"", repo().join("scenes/indoor_vicon.xml").display()),
        )
        .replace("duration_s = 20.0", "duration_s = 2.0")
        .replace(
            "\"calibration/extrinsic.toml\"",
            &format!("\"{}\"", repo().join("scenes/calibration/extrinsic.toml").display()),
        )
        .replace(
            "\"../models/uav_detector.onnx\"",
            &format!("\"{}\"", repo().join("models/uav_detector.onnx").display()),
        );
    let run = |expect: &str| {
        let f = dir.path().join("s.toml");
        std::fs::write(&f, format!("{base}\n[expect]\n{expect}\n")).unwrap();
        let out = Command::new(env!("CARGO_BIN_EXE_tandem"))
            .args([
                "run",
                &f.display().to_string(),
                "--out",
                &dir.path().join("o").display().to_string(),
            ])
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned()
                + &String::from_utf8_lossy(&out.stderr),
        )
    };
    let (code, text) = run("\"tracker.output_rate_hz\" = \">= 40\"");
    assert_eq!(code, Some(0), "{text}");
    let csv = std::fs::read_to_string(dir.path().join("o/tracker.csv")).unwrap();
    assert!(
        csv.starts_with("t_s,step,est_x") && csv.lines().count() > 90,
        "tracker.csv: one row per LiDAR frame"
    );
    assert!(
        csv.lines().any(|l| l.contains(",initialised-lidar,"))
            && csv.lines().any(|l| l.contains(",updated-cluster,"))
    );
    // The paper's Figures 14–16: error per axis, its box plot, estimate against truth.
    for png in ["errors.png", "error_box.png", "estimate.png"] {
        let img = image::open(dir.path().join("o").join(png))
            .unwrap_or_else(|e| panic!("{png}: {e}"))
            .to_rgb8();
        assert!(img.width() >= 1000 && img.height() >= 700, "{png}");
        let coloured =
            img.pixels().filter(|p| p[0].abs_diff(p[1]) > 60 || p[1].abs_diff(p[2]) > 60).count();
        assert!(coloured > 2000, "{png}: the series are drawn ({coloured} coloured pixels)");
    }
    let (code, text) = run("\"tracker.rmse_3d_m\" = \"< 0.0001\"");
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("FAILED"));
    let (code, text) = run("\"tracker.no_such_key\" = \"< 1\"");
    assert_eq!(code, Some(2), "{text}");
    assert!(text.contains("expect.\"tracker.no_such_key\""), "{text}");
    let (code, text) = run("\"tracker.rmse_3d_m\" = \"about 1\"");
    assert_eq!(code, Some(2), "{text}");
}

#[test]
fn a_run_without_any_estimate_fails_its_thresholds() {
    // Both sensors silent the whole run: no estimate, so no error to report, and the outage is
    // the whole run; thresholds on them fail (exit 1) instead of passing on zeros.
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(["run", "scenes/indoor_tracking.toml", "--out", dir.path().to_str().unwrap(), "--set", "duration_s=2"])
        .args(["--set", "dropout=[{sensor = \"lidar\", from_s = 0.0, to_s = 3.0}, {sensor = \"camera\", from_s = 0.0, to_s = 3.0}]"])
        .args(["--set", "expect={\"tracker.rmse_3d_m\" = \"<= 1\", \"tracker.longest_outage_s\" = \"<= 1\", \"tracker.time_to_lock_s\" = \"<= 1\"}"])
        .current_dir(repo())
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{text}");
    for key in [
        "tracker.rmse_3d_m <= 1: none FAILED",
        "tracker.longest_outage_s <= 1: 2.0000 FAILED",
        "tracker.time_to_lock_s <= 1: none FAILED",
    ] {
        assert!(text.contains(key), "`{key}` missing: {text}");
    }
    let score: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("score.json")).unwrap()).unwrap();
    let t = &score["tracker"];
    assert!(
        t["rmse_3d_m"].is_null() && t["rmse_xyz_m"].is_null() && t["p95_error_m"].is_null(),
        "{t}"
    );
    assert_eq!(
        (t["false_lock_fraction"].as_f64(), t["true_lock_fraction"].as_f64()),
        (Some(0.0), Some(0.0))
    );
}

/// The motion-capture truth chain changes the world-frame error as the log has it, never the
/// tracker: zero values are the simulator's truth, bit for bit; a marker frame yawed 2° against
/// the LiDAR's turns each world-frame estimate about the head by 2°.
#[test]
fn the_mocap_chain_moves_the_logged_world_error_only() {
    let sets = |extra: &'static [&'static str]| [&["duration_s=2"][..], extra].concat();
    let base = fly("ci/indoor_handheld.toml", &sets(&[]));
    let zero = fly(
        "ci/indoor_handheld.toml",
        &sets(&["mocap.latency_s=0", "mocap.head_rpy_deg=[0,0,0]", "mocap.rate_hz=30"]),
    );
    let json = |o: &sim::run::RunOutput| serde_json::to_string(&o.score).unwrap();
    assert_eq!(json(&base), json(&zero));
    let yawed = fly("ci/indoor_handheld.toml", &sets(&["mocap.head_rpy_deg=[0,0,2]"]));
    let (b, y) = (base.score.tracker.unwrap(), yawed.score.tracker.as_ref().unwrap().clone());
    assert_eq!(b.rmse_3d_m, y.rmse_3d_m, "the camera-frame error is the tracker's own");
    assert_ne!(b.world_rmse_xyz_m, y.world_rmse_xyz_m);
    let chord = 2.0 * 1f64.to_radians().sin();
    let mut compared = 0;
    for (a, c) in base.tracker_trace.iter().zip(&yawed.tracker_trace) {
        if let (Some(p), Some(q), Some(cam)) = (a.estimate_world, c.estimate_world, a.estimate) {
            // About the LiDAR's up (the camera's −y): the part of the ray across it turns.
            let across = (cam.x * cam.x + cam.z * cam.z).sqrt();
            let d = (q - p).norm();
            assert!((d - across * chord).abs() < 1e-6, "{d} against {}", across * chord);
            compared += 1;
        }
    }
    assert!(compared > 50);
}
