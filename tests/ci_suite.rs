//! The CI scenario suite: every scenario in scenes/ci/ runs headless through `tandem run`, and the
//! thresholds in its `[expect]` table set the exit code.
mod common;

use std::process::{Command, Stdio};

use common::repo;

#[test]
fn every_ci_scenario_meets_its_expectations() {
    common::authors_flight(); // the replay scenario reads it
    let dir = tempfile::tempdir().unwrap();
    let mut files: Vec<_> = std::fs::read_dir(repo().join("scenes/ci"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 6, "{files:?}");
    // Two at a time: each run is mostly one thread.
    let mut failures = Vec::new();
    for pair in files.chunks(2) {
        let children: Vec<_> = pair
            .iter()
            .map(|f| {
                let out = dir.path().join(f.file_stem().unwrap());
                let child = Command::new(env!("CARGO_BIN_EXE_tandem"))
                    .args(["run", &f.display().to_string(), "--out", &out.display().to_string()])
                    .current_dir(repo())
                    .stdout(Stdio::piped())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap();
                (f.clone(), child)
            })
            .collect();
        for (f, child) in children {
            let out = child.wait_with_output().unwrap();
            if !out.status.success() {
                failures.push(format!(
                    "{}: exit {:?}\n{}{}",
                    f.display(),
                    out.status.code(),
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn a_dropout_is_an_outage_the_tracker_recovers_from() {
    let out = common::fly("ci/dropout.toml", &[]);
    let t = out.score.tracker.unwrap();
    // The LiDAR is silent for 1 s: no frames, so no estimate, for at least that long.
    assert!(t.longest_outage_s >= 1.0, "{}", t.longest_outage_s);
    assert!(t.locked_at_end, "re-locked after the dropouts");
    assert!(
        (t.lidar_rate_hz - 50.0 * 11.0 / 12.0).abs() < 1.0,
        "LiDAR silent 1 s of 12: {}",
        t.lidar_rate_hz
    );
}

#[test]
fn make_scenarios_passes_a_met_expectation_and_fails_a_missed_one() {
    let dir = tempfile::tempdir().unwrap();
    let hover = std::fs::read_to_string(repo().join("scenes/indoor_hover.toml"))
        .unwrap()
        .replace(
            "scene = \"indoor_vicon.xml\"",
            &format!("scene = \"{}\"", repo().join("scenes/indoor_vicon.xml").display()),
        )
        .replace("duration_s = 10.0", "duration_s = 1.0");
    let (ok, missed) = (dir.path().join("ok.toml"), dir.path().join("missed.toml"));
    std::fs::write(&ok, format!("{hover}\n[expect]\n\"uav.reference_rmse_m\" = \"< 0.1\"\n"))
        .unwrap();
    std::fs::write(&missed, format!("{hover}\n[expect]\n\"uav.reference_rmse_m\" = \"< 0\"\n"))
        .unwrap();
    let run = |files: &[&std::path::Path]| {
        let list = files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(" ");
        Command::new("bash")
            .arg(repo().join("scripts/scenarios.sh"))
            .env("SCENARIOS", list)
            .env("TANDEM", env!("CARGO_BIN_EXE_tandem"))
            .output()
            .unwrap()
    };
    let out = run(&[&ok]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success() && text.contains("pass") && text.contains("all passed"), "{text}");
    let out = run(&[&ok, &missed]);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains("FAIL")
            && text.contains("1 missed")
            && text.contains("missed.toml")
            && text.contains("uav.reference_rmse_m"),
        "{text}"
    );
}
