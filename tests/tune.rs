//! `tandem tune`: a seeded search that writes every trial, an overlay `tandem run --config` takes,
//! and the baseline's and best's held-out costs.
mod common;

use common::tandem;

#[test]
fn tune_writes_trials_and_an_overlay_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let tune = |out: &str| {
        tandem(&[
            "tune",
            "--scenarios",
            "scenes/ci/indoor_handheld.toml",
            "--param",
            "tracker.noise.sigma_a=log:0.5..5",
            "--param",
            "tracker.gate.chi2=10..50",
            "--trials",
            "3",
            "--seeds",
            "1",
            "--holdout-seeds",
            "2",
            "--jobs",
            "2",
            "--set",
            "duration_s=1.5",
            "--out",
            out,
        ])
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let out = tune(&a.display().to_string());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["best_cost"].as_f64().unwrap() <= summary["baseline_cost"].as_f64().unwrap());
    assert!(
        summary["holdout_baseline_cost"].is_f64() && summary["holdout_best_cost"].is_f64(),
        "{summary}"
    );
    let csv = std::fs::read_to_string(a.join("trials.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "header, baseline and three trials: {csv}");
    assert!(
        csv.starts_with("trial,tracker.noise.sigma_a,tracker.gate.chi2,cost,indoor_handheld@seed1")
    );
    assert!(tune(&b.display().to_string()).status.success());
    assert_eq!(
        csv,
        std::fs::read_to_string(b.join("trials.csv")).unwrap(),
        "same seed, same trials"
    );
    // The overlay is what `tandem run --config` applies.
    let overlay = a.join("best.toml").display().to_string();
    let run = tandem(&[
        "run",
        "scenes/ci/indoor_handheld.toml",
        "--config",
        &overlay,
        "--set",
        "duration_s=1.0",
        "--out",
        &dir.path().join("run").display().to_string(),
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
}

/// A sweep cut short (trials.csv holds its first rounds) and resumed ends where the whole sweep
/// did, running only what was missing; resuming with other arguments is refused.
#[test]
fn an_interrupted_tpe_sweep_resumes_where_it_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().display().to_string();
    let sweep = |extra: &[&str]| {
        let mut args = vec![
            "tune",
            "--scenarios",
            "scenes/ci/indoor_handheld.toml",
            "--param",
            "tracker.noise.q_vel=log:0.5..50",
            "--param",
            "follow.kp_yaw=log:0.3..3",
            "--config",
            "scenes/overlays/paper_tracker.toml",
            "--optimizer",
            "tpe",
            "--startup",
            "2",
            "--batch",
            "2",
            "--trials",
            "5",
            "--seeds",
            "1",
            "--set",
            "duration_s=1.5",
            "--out",
            &out,
        ];
        args.extend_from_slice(extra);
        tandem(&args)
    };
    let whole = sweep(&[]);
    assert!(whole.status.success(), "{}", String::from_utf8_lossy(&whole.stderr));
    let csv = std::fs::read_to_string(dir.path().join("trials.csv")).unwrap();
    assert_eq!(csv.lines().count(), 7, "{csv}");
    for png in ["history.png", "params.png"] {
        assert!(image::open(dir.path().join(png)).is_ok(), "{png}");
    }
    // The first round (baseline and trials 1–2) survived; the rest is run again.
    std::fs::write(
        dir.path().join("trials.csv"),
        csv.lines().take(4).map(|l| format!("{l}\n")).collect::<String>(),
    )
    .unwrap();
    let resumed = sweep(&["--resume"]);
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    assert!(
        String::from_utf8_lossy(&resumed.stderr).contains("resumed: 3 of 6 trials"),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&resumed.stdout).unwrap();
    assert_eq!(summary["runs"], 3, "only the missing trials ran: {summary}");
    assert_eq!(std::fs::read_to_string(dir.path().join("trials.csv")).unwrap(), csv);
    let other = sweep(&["--resume", "--seed", "9"]);
    assert_eq!(other.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&other.stderr).contains("seed (was 1, now 9)"),
        "{}",
        String::from_utf8_lossy(&other.stderr)
    );
}

#[test]
fn bad_tune_arguments_are_clear_errors() {
    let out = tandem(&[
        "tune",
        "--scenarios",
        "scenes/ci/indoor_handheld.toml",
        "--param",
        "tracker.noise.sigma_a=0.5..0.1",
        "--trials",
        "2",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("LO < HI"));
    let out = tandem(&[
        "tune",
        "--scenarios",
        "scenes/ci/indoor_handheld.toml",
        "--param",
        "tracker.roi.tau=0..3",
        "--trials",
        "2",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("tracker.roi.tau"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = tandem(&[
        "tune",
        "--scenarios",
        "scenes/nothing/*.toml",
        "--param",
        "tracker.noise.sigma_a=0.1..0.2",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no scenario file matches"));
    let bad = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(bad.path(), "[tracker]\np0_pos = \"high\"\n").unwrap();
    let out = tandem(&[
        "run",
        "scenes/ci/indoor_handheld.toml",
        "--config",
        &bad.path().display().to_string(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&bad.path().display().to_string()) && err.contains("tracker.p0_pos"),
        "{err}"
    );
}

#[test]
fn the_shipped_tuned_gains_beat_the_defaults_on_an_unseen_seed() {
    let score = |extra: &[&str]| {
        let mut args = vec![
            "score",
            "scenes/ci/outdoor_follow.toml",
            "--set",
            "seed=31",
            "--set",
            "duration_s=10",
        ];
        args.extend_from_slice(extra);
        let out = tandem(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        (
            s["follow"]["distance_error_rmse_m"].as_f64().unwrap(),
            s["tracker"]["rmse_3d_m"].as_f64().unwrap(),
        )
    };
    // Tuned with the paper's tracker, so compared on it.
    let (follow, track) = score(&["--config", "scenes/overlays/paper_tracker.toml"]);
    let (follow_tuned, track_tuned) = score(&[
        "--config",
        "scenes/overlays/paper_tracker.toml",
        "--config",
        "scenes/tuned/ci_follow.toml",
    ]);
    assert!(
        follow_tuned < 0.7 * follow,
        "stand-off error {follow_tuned} tuned vs {follow} default"
    );
    assert!(track_tuned < track, "tracking RMSE {track_tuned} tuned vs {track} default");
}
