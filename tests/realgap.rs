//! `tandem realgap`: a synthetic log whose tracker trails the drone by a known lag with a known
//! bias is read back with that lag and bias; a log the scenario does not replay is refused.
mod common;

use std::fmt::Write;
use std::path::Path;

use common::tandem;

const RATE_HZ: f64 = 30.0;
const LAG_ROWS: f64 = 6.0;
const BIAS: [f64; 3] = [0.05, -0.03, 0.02];

/// The drone in front of the hand-held head of indoor_replay.toml: a 1 m circle at 0.6 m/s.
fn path(row: f64) -> [f64; 3] {
    let a = 0.6 * row / RATE_HZ;
    [0.5 + a.cos(), a.sin(), 0.8 + 0.1 * (0.5 * a).sin()]
}

fn write_log(dir: &Path, rows: usize) {
    let (mut gt, mut tracked) = (String::new(), String::new());
    for i in 0..rows {
        let (p, q) = (path(i as f64), path(i as f64 - LAG_ROWS));
        writeln!(gt, "{},{},{},", p[0], p[1], p[2]).unwrap();
        let t: Vec<f64> = (0..3).map(|k| q[k] + BIAS[k]).collect();
        writeln!(tracked, "{},{},{},", t[0], t[1], t[2]).unwrap();
    }
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("uav_gt.txt"), gt).unwrap();
    std::fs::write(dir.join("uav_tracked.txt"), tracked).unwrap();
}

fn realgap(log: &Path, file: &Path, out: &Path) -> std::process::Output {
    let flight = format!("uav.flight.file=\"{}\"", file.display());
    tandem(&[
        "realgap",
        "scenes/indoor_replay.toml",
        "--set",
        &flight,
        "--set",
        "duration_s=4",
        "--set",
        "detector.kind=\"oracle\"",
        "--log",
        log.to_str().unwrap(),
        "--from-row",
        "0",
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn a_known_lag_and_bias_are_recovered_from_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log");
    // Two laps: the circle's centripetal term (a τ²/2) averages out of the bias.
    write_log(&log, 628);
    let out = dir.path().join("gap");
    let o = realgap(&log, &log.join("uav_gt.txt"), &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("3D RMSE, m") && stdout.contains("autocorrelation 10 rows"),
        "{stdout}"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("realgap.json")).unwrap()).unwrap();
    let fit = &report["log_error"]["velocity_fit"];
    let lag = fit["lag_s"].as_f64().unwrap();
    assert!((lag - LAG_ROWS / RATE_HZ).abs() < 0.005, "lag {lag}");
    assert!(fit["explained"].as_f64().unwrap() > 0.99, "{fit}");
    for (k, b) in BIAS.iter().enumerate() {
        let got = fit["bias_xyz_m"][k].as_f64().unwrap();
        assert!((got - b).abs() < 0.003, "bias {k}: {got}");
    }
    assert_eq!(report["log_error"]["rows"], 628);
    // The replay of the same path, tracked with the oracle detector, is compared row by row.
    let replay = &report["replay_error"];
    assert!(replay["locked_rows"].as_u64().unwrap() > 60, "{replay}");
    assert!(replay["rmse_3d_m"].as_f64().unwrap() < 0.1, "{replay}");
    assert!(replay["by_range"].as_array().is_some_and(|b| !b.is_empty()));
    for f in ["realgap_errors.png", "realgap_clouds.png"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 10_000, "{f}");
    }
}

#[test]
fn a_log_the_scenario_does_not_replay_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (log, other) = (dir.path().join("log"), dir.path().join("other"));
    write_log(&log, 120);
    write_log(&other, 150);
    let out = dir.path().join("gap");
    let o = realgap(&log, &other.join("uav_gt.txt"), &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("uav.flight.file") && stderr.contains("not the log's"), "{stderr}");
    assert!(!out.exists(), "a refused run leaves no folder");
    // A log folder without the tracked file names the file it lacks.
    std::fs::remove_file(log.join("uav_tracked.txt")).unwrap();
    let o = realgap(&log, &log.join("uav_gt.txt"), &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("uav_tracked.txt"), "{stderr}");
}
