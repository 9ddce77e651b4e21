//! The `tandem` program as a user meets it: exit codes, error messages, reproducible scores.
mod common;

use std::path::Path;
use std::process::Output;

use common::{repo, tandem};

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

/// A valid scenario to break one key at a time (scene path relative to the temp dir).
fn base(scene: &str) -> String {
    format!(
        "scene = \"{scene}\"\nduration_s = 1.0\nseed = 3\n\n[uav.flight]\nkind = \"hover\"\nposition = [0.0, 0.0, 1.0]\n\n[ugv]\nstart = [-1.0, 0.0, 0.0]\n"
    )
}

fn assert_bad_input(out: &Output, must_mention: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(2),
        "expected exit 2, got {:?}; stderr: {err}",
        out.status.code()
    );
    for m in must_mention {
        assert!(err.contains(m), "stderr does not mention `{m}`: {err}");
    }
    assert!(!err.contains("panicked"), "panicked: {err}");
}

#[test]
fn malformed_scenarios_are_clear_errors_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo().join("scenes/indoor_vicon.xml").display().to_string();
    let ok = write(dir.path(), "ok.toml", &base(&scene));
    let out = tandem(&["run", &ok, "--out", &dir.path().join("out").display().to_string()]);
    assert!(
        out.status.success(),
        "the base scenario runs: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    let unknown =
        write(dir.path(), "unknown.toml", &base(&scene).replace("[ugv]\n", "[ugv]\nwheels = 6\n"));
    assert_bad_input(
        &tandem(&["run", &unknown]),
        &["unknown.toml", "ugv", "unknown field `wheels`"],
    );

    let wrong_type = write(
        dir.path(),
        "type.toml",
        &base(&scene).replace("duration_s = 1.0", "duration_s = \"long\""),
    );
    assert_bad_input(&tandem(&["run", &wrong_type]), &["type.toml", "duration_s", "expected f64"]);

    let missing_scene = write(dir.path(), "scene.toml", &base("no_such_scene.xml"));
    assert_bad_input(&tandem(&["run", &missing_scene]), &["scene.toml", "`scene`", "not found"]);

    let negative = write(
        dir.path(),
        "negative.toml",
        &base(&scene).replace("duration_s = 1.0", "duration_s = -5.0"),
    );
    assert_bad_input(&tandem(&["run", &negative]), &["negative.toml", "duration_s", "positive"]);

    let missing_table = write(
        dir.path(),
        "table.toml",
        &base(&scene).replace("kind = \"hover\"\nposition = [0.0, 0.0, 1.0]\n", ""),
    );
    assert_bad_input(
        &tandem(&["run", &missing_table]),
        &["table.toml", "uav.flight", "missing field `kind`"],
    );

    let bad_kind =
        write(dir.path(), "kind.toml", &base(&scene).replace("\"hover\"", "\"loop-the-loop\""));
    assert_bad_input(&tandem(&["run", &bad_kind]), &["kind.toml", "uav.flight", "expected one of"]);

    let not_toml = write(dir.path(), "syntax.toml", "scene = \n");
    assert_bad_input(&tandem(&["run", &not_toml]), &["syntax.toml", "TOML"]);

    assert_bad_input(
        &tandem(&["run", &dir.path().join("absent.toml").display().to_string()]),
        &["absent.toml"],
    );
}

#[test]
fn set_overrides_are_validated_like_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let scene = repo().join("scenes/indoor_vicon.xml").display().to_string();
    let ok = write(dir.path(), "ok.toml", &base(&scene));
    assert_bad_input(
        &tandem(&["run", &ok, "--set", "duration_s=abc"]),
        &["--set", "duration_s", "expected f64"],
    );
    assert_bad_input(
        &tandem(&["run", &ok, "--set", "uav.hovr.position=[0,0,1]"]),
        &["--set", "uav", "hovr"],
    );
    assert_bad_input(
        &tandem(&["run", &ok, "--set", "physics_hz=5"]),
        &["physics_hz", "between 100 and 10000"],
    );
    assert_bad_input(&tandem(&["run", &ok, "--set", "novalue"]), &["--set", "KEY=VALUE"]);
}

#[test]
fn bad_scene_and_recorded_path_files_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let broken =
        write(dir.path(), "broken.xml", "<mujoco><worldbody><geom type=\"box\"/></worldbody>");
    let sc = write(dir.path(), "s.toml", &base(&broken));
    assert_bad_input(&tandem(&["run", &sc]), &["broken.xml", "MuJoCo could not load"]);

    let bare = write(
        dir.path(),
        "bare.xml",
        "<mujoco><worldbody><geom type=\"plane\" size=\"1 1 1\"/></worldbody></mujoco>",
    );
    let sc = write(dir.path(), "s2.toml", &base(&bare));
    assert_bad_input(&tandem(&["run", &sc]), &["bare.xml", "f330"]);

    let scene = repo().join("scenes/indoor_vicon.xml").display().to_string();
    let csv = write(dir.path(), "path.csv", "0,0,1\n0.1,0,1\n0.2,zero,1\n");
    let replay = base(&scene).replace(
        "kind = \"hover\"\nposition = [0.0, 0.0, 1.0]\n",
        &format!("kind = \"replay\"\nfile = \"{csv}\"\nrate_hz = 30.0\n"),
    );
    let sc = write(dir.path(), "s3.toml", &replay);
    assert_bad_input(&tandem(&["run", &sc]), &["path.csv", "line 3", "x,y,z"]);
}

#[test]
fn same_scenario_and_seed_give_a_bit_identical_score() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: &str| {
        let out_dir = dir.path().join(name);
        let out = tandem(&[
            "run",
            "scenes/indoor_pilot.toml",
            "--set",
            "duration_s=6",
            "--set",
            seed,
            "--set",
            "uav.wind.gust_mps=0.3",
            "--out",
            &out_dir.display().to_string(),
        ]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        std::fs::read(out_dir.join("score.json")).unwrap()
    };
    let a = run("a", "seed=5");
    let b = run("b", "seed=5");
    let c = run("c", "seed=6");
    assert_eq!(a, b, "score.json differs between two runs of the same scenario and seed");
    assert_ne!(a, c, "another seed should change the score");
    // `tandem score` prints the same file's content and writes nothing.
    let printed = tandem(&[
        "score",
        "scenes/indoor_pilot.toml",
        "--set",
        "duration_s=6",
        "--set",
        "seed=5",
        "--set",
        "uav.wind.gust_mps=0.3",
    ]);
    assert!(printed.status.success(), "{}", String::from_utf8_lossy(&printed.stderr));
    assert_eq!(printed.stdout, a, "tandem score prints what tandem run writes to score.json");
    let score: serde_json::Value = serde_json::from_slice(&a).unwrap();
    for key in ["reference_rmse_m", "max_error_m"] {
        assert!(score["uav"][key].is_f64(), "score.json lacks uav.{key}");
    }
    assert!(score["ugv"]["speed_error_rmse_mps"].is_f64() && score["sim_seconds"].is_f64());
    let timing: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("a/timing.json")).unwrap()).unwrap();
    assert!(
        timing["wall_seconds"].as_f64().unwrap() > 0.0
            && timing["realtime_factor"].as_f64().unwrap() > 1.0
    );
}

#[test]
fn every_subcommand_explains_itself() {
    for args in [
        &["--help"][..],
        &["run", "--help"],
        &["calibrate", "--help"],
        &["bench", "--help"],
        &["bench", "physics", "--help"],
    ] {
        let out = tandem(args);
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Usage"), "{args:?}: {text}");
    }
}

#[test]
fn every_shipped_scenario_loads() {
    for entry in std::fs::read_dir(repo().join("scenes")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let overrides = if p.file_stem().is_some_and(|s| s == "indoor_replay") {
                vec![format!("uav.flight.file={}", common::authors_flight().display())]
            } else {
                vec![]
            };
            sim::scenario::Scenario::load(&p, &overrides).unwrap_or_else(|e| panic!("{e}"));
        }
    }
    // The shipped overlays apply to the scenarios they were tuned on, and the paper's tracker to any.
    for entry in std::fs::read_dir(repo().join("scenes/tuned"))
        .unwrap()
        .chain(std::fs::read_dir(repo().join("scenes/overlays")).unwrap())
    {
        let overlay = entry.unwrap().path();
        for sc in ["scenes/ci/outdoor_follow.toml", "scenes/ci/indoor_handheld.toml"] {
            sim::scenario::Scenario::load_with(
                &repo().join(sc),
                std::slice::from_ref(&overlay),
                &[],
            )
            .unwrap_or_else(|e| panic!("{e}"));
        }
    }
}

/// An overlay's table of another `kind` replaces the scenario's whole (another kind has other
/// keys); one of the same kind, or none, is laid on key by key.
#[test]
fn an_overlay_of_another_kind_replaces_the_table_it_lands_on() {
    use tracker::fusion::Gate;
    let dir = tempfile::tempdir().unwrap();
    // The first overlay gives the scenario a gate of its own; the second lands on it.
    let chi2 = write(dir.path(), "chi2.toml", "[tracker.gate]\nchi2 = 20.0\n");
    let load = |overlay: &str| {
        sim::scenario::Scenario::load_with(
            &repo().join("scenes/ci/indoor_handheld.toml"),
            &[chi2.clone().into(), write(dir.path(), "o.toml", overlay).into()],
            &[],
        )
        .map(|s| s.cfg.tracker.gate)
    };
    assert_eq!(
        load("[tracker.gate]\nkind = \"distance\"\nm2 = 0.5\n").unwrap(),
        Gate::Distance { m2: 0.5 }
    );
    assert_eq!(
        load("[tracker.gate]\nkind = \"mahalanobis\"\n").unwrap(),
        Gate::Mahalanobis { chi2: 20.0 },
        "the default kind, restated"
    );
    assert_eq!(
        load("[tracker]\nlatency_aware = true\n").unwrap(),
        Gate::Mahalanobis { chi2: 20.0 }
    );
}

#[test]
fn snapshot_writes_the_sensors_view_and_rejects_a_bad_time() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("snap");
    let res = tandem(&[
        "snapshot",
        "scenes/indoor_circle.toml",
        "--time",
        "0.5",
        "--set",
        "ugv.start=[-1.0,0.0,0.0]",
        "--out",
        &out.display().to_string(),
    ]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
    let color = image::open(out.join("color.png")).unwrap();
    assert_eq!((color.width(), color.height()), (640, 480));
    let depth = image::open(out.join("depth.png")).unwrap();
    assert!(matches!(depth, image::DynamicImage::ImageLuma16(_)), "depth.png is 16-bit");
    let ply = std::fs::read_to_string(out.join("cloud.ply")).unwrap();
    let n: usize =
        ply.lines().find_map(|l| l.strip_prefix("element vertex ")).unwrap().parse().unwrap();
    assert!(n > 2000 && ply.lines().count() > n, "{n} LiDAR points");
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("truth.json")).unwrap()).unwrap();
    let b = truth["drone_box_px"].as_array().expect("the drone is in view");
    assert!(b[0].as_f64().unwrap() < b[2].as_f64().unwrap());
    assert!(truth["drone_in_camera_m"][2].as_f64().unwrap() > 2.0);
    assert!(truth["lidar_frame"]["drone_points"].as_u64().unwrap() > 0);
    assert_bad_input(
        &tandem(&[
            "snapshot",
            "scenes/indoor_circle.toml",
            "--time",
            "99",
            "--out",
            &out.display().to_string(),
        ]),
        &["--time"],
    );
}

#[test]
fn a_missing_or_malformed_extrinsic_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let missing = format!("perception.extrinsic={}", dir.path().join("none.toml").display());
    assert_bad_input(
        &tandem(&["run", "scenes/indoor_tracking.toml", "--set", &missing]),
        &["perception.extrinsic", "none.toml", "not found"],
    );
    let bad = write(
        dir.path(),
        "bad.toml",
        "rotation_wxyz = [0.5, 0.0, 0.0, 0.0]\ntranslation_m = [0.0, 0.0, 0.0]\n",
    );
    assert_bad_input(
        &tandem(&[
            "run",
            "scenes/indoor_tracking.toml",
            "--set",
            &format!("perception.extrinsic={bad}"),
        ]),
        &["perception.extrinsic", "bad.toml", "unit quaternion"],
    );
    assert_bad_input(
        &tandem(&["calibrate", "scenes/indoor_tracking.toml"]),
        &["indoor_tracking.toml", "`calibration`", "required"],
    );
}

#[test]
fn the_error_budget_runs_every_source_off_alone_and_all_off() {
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("budget.json");
    let out = common::tandem(&[
        "budget",
        "scenes/indoor_tracking.toml",
        "--set",
        "duration_s=2",
        "--jobs",
        "2",
        "--out",
        &out_file.display().to_string(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = String::from_utf8_lossy(&out.stdout);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_file).unwrap()).unwrap();
    let variants = report["variants"].as_array().unwrap();
    let names: Vec<&str> = variants.iter().map(|v| v["variant"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "all on",
            "depth off",
            "lidar off",
            "detector off",
            "extrinsic off",
            "timing off",
            "pose off",
            "mocap off",
            "all off"
        ]
    );
    for v in variants {
        assert!(
            v["rmse_3d_m"].as_f64().is_some_and(|e| e > 0.0 && e < 0.3)
                && v["rmse_xyz_m"].as_array().unwrap().len() == 3,
            "{v}"
        );
        assert!(table.contains(v["variant"].as_str().unwrap()), "{table}");
    }
    // Turning a source off changes the run: the LiDAR's noise is in every measurement.
    assert_ne!(variants[0]["rmse_3d_m"], variants[2]["rmse_3d_m"]);
    let bad = common::tandem(&[
        "budget",
        "scenes/indoor_tracking.toml",
        "--set",
        "camera.depth.model=\"sonar\"",
    ]);
    assert_eq!(bad.status.code(), Some(2), "{}", String::from_utf8_lossy(&bad.stderr));
}
