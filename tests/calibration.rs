//! Camera–LiDAR calibration in the simulator: the board found by both sensors, PnP against the
//! true extrinsic, and the tracker fed the calibrated extrinsic.
mod common;

use common::{fly, repo, tandem};

#[test]
fn calibrate_recovers_the_extrinsic_and_says_which_poses_it_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("extrinsic.toml");
    let out = tandem(&["calibrate", "scenes/calibrate.toml", "--out", &file.display().to_string()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (rot, tr) =
        (r["rotation_error_deg"].as_f64().unwrap(), r["translation_error_m"].as_f64().unwrap());
    assert!(rot < 0.5 && tr < 0.01, "rotation {rot}°, translation {tr} m");
    assert!(r["poses_used"].as_u64().unwrap() >= 6, "{r:#}");
    assert!(r["reprojection_rmse_px"].as_f64().unwrap() < 1.5);
    // The scenario's last pose puts the board half out of the image.
    let last = &r["poses"][8];
    assert_eq!(last["used"], false);
    assert!(last["rejected"].as_str().unwrap().contains("not fully visible"), "{last}");
    assert!(stderr.contains("pose 8 rejected: image: the board is not fully visible"), "{stderr}");
    // The file it wrote is the one the tracker reads, and matches the one the scenarios ship.
    let written = tracker::extrinsic::ExtrinsicFile::load(&file).unwrap();
    let shipped =
        tracker::extrinsic::ExtrinsicFile::load(&repo().join("scenes/calibration/extrinsic.toml"))
            .unwrap();
    assert!(
        (written.translation.vector - shipped.translation.vector).norm() < 1e-4
            && written.rotation.angle_to(&shipped.rotation) < 1e-5,
        "scenes/calibration/extrinsic.toml is stale: rerun the command in scenes/calibrate.toml"
    );
}

#[test]
fn closed_form_start_needs_no_guess() {
    let sc = common::scenario(
        "calibrate.toml",
        &["calibration.initial=closed-form", "calibration.guess_translation_error_m=[0.5,0.5,0.5]"],
    );
    let r = sim::calibration::calibrate(&sc).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        r.rotation_error_deg < 0.5 && r.translation_error_m < 0.01,
        "{} °, {} m",
        r.rotation_error_deg,
        r.translation_error_m
    );
    assert!(r.guess_rotation_error_deg.is_none());
}

#[test]
fn tracking_with_the_calibrated_extrinsic_is_within_ten_percent_of_the_truth() {
    let calibrated = fly("indoor_tracking.toml", &["duration_s=10"]).score.tracker.unwrap();
    let truth = fly("indoor_tracking.toml", &["duration_s=10", "perception.extrinsic=truth"]);
    let truth = truth.score.tracker.unwrap();
    let (calibrated, truth) = (calibrated.rmse_3d_m.unwrap(), truth.rmse_3d_m.unwrap());
    let ratio = calibrated / truth;
    assert!((ratio - 1.0).abs() <= 0.10, "calibrated {calibrated:.4} m vs true {truth:.4} m");
}
