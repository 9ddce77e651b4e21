//! `tandem`: run scenarios headless, score them against ground truth, benchmark the world.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

mod bench;
mod budget;
mod calibrate;
mod dataset;
mod eval_detector;
mod mcap_record;
mod output;
mod plots;
mod recording;
mod ros2;
mod snapshot;
mod stress;
mod track;
mod tune;

#[derive(Parser)]
#[command(
    name = "tandem",
    version,
    about = "Simulation-in-the-loop testbed for a UGV that finds, tracks and follows a drone \
    with an RGB-D camera and a solid-state LiDAR (Luo & Wen, Aerospace 2023)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario headless, print its score and write score.json, timing.json, trace.csv
    /// (and, when the tracker runs, tracker.csv: estimate and truth per LiDAR frame, camera frame, and
    /// the plots errors.png, error_box.png, estimate.png after the paper's Figures 14–16).
    ///
    /// Exit status: 0 done, 2 bad input (scenario, scene, recorded path).
    Run {
        /// Scenario file (TOML), e.g. scenes/indoor_circle.toml.
        scenario: PathBuf,
        /// Override a scenario key, validated like the file: --set uav.flight.radius_m=3
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Overlay TOML applied key by key before --set (e.g. best.toml from `tandem tune`); a
        /// table given another `kind` replaces the scenario's whole.
        #[arg(long = "config", value_name = "FILE")]
        config: Vec<PathBuf>,
        /// Output folder (default: runs/<scenario name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Record the run for Rerun's viewer (`pip install rerun-sdk==0.36.3 && rerun FILE.rrd`).
        #[arg(long, value_name = "FILE.rrd")]
        rerun: Option<PathBuf>,
        /// Stream the run to a Rerun viewer spawned for it (needs `rerun` on PATH).
        #[arg(long, conflicts_with = "rerun")]
        spawn: bool,
        /// Write the run as a ROS 2 bag (MCAP, CDR) with the robot's drivers' topics, for
        /// Foxglove, `ros2 bag play` or `tandem track`.
        #[arg(long, value_name = "FILE.mcap")]
        mcap: Option<PathBuf>,
    },
    /// Run the tracker on a recorded ROS 2 bag (MCAP, CDR): a `tandem run --mcap` file or the
    /// robot's own recording. Writes OUT/score.json (the tracker's score, with truth topics),
    /// OUT/tracker.csv and the plots, as `run` does.
    ///
    /// Exit status: 0 done, 2 bad input (the file, a topic, the topics file).
    Track {
        /// The MCAP file.
        file: PathBuf,
        /// Which topic holds what, the frames, the tracker's settings (TOML; every key optional,
        /// defaults: the topics `tandem run --mcap` writes). See the README's "ROS 2 bags".
        #[arg(long, value_name = "TOPICS.toml")]
        topics: Option<PathBuf>,
        /// Output folder (default: runs/track-<file name>).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Runs a scenario headless and prints its score (what `run` writes to score.json) on stdout,
    /// writing no files: for scripts and optimisers. `tandem tune` runs each trial's runs so.
    ///
    /// Exit status as `run`: the `[expect]` thresholds are checked (their lines on stderr).
    Score {
        scenario: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[arg(long = "config", value_name = "FILE")]
        config: Vec<PathBuf>,
        /// Do not check the scenario's `[expect]` thresholds (exit 0 whatever the score).
        #[arg(long)]
        no_expect: bool,
    },
    /// The sensors' view at one instant: color.png, depth.png (16-bit mm), cloud.ply (the last
    /// complete LiDAR frame, sensor frame) and truth.json (drone box and position, extrinsic).
    Snapshot {
        scenario: PathBuf,
        /// Sim time of the snapshot, seconds.
        #[arg(long)]
        time: f64,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Calibrate the camera–LiDAR extrinsic from a board scenario (e.g. scenes/calibrate.toml):
    /// prints JSON (rotation_error_deg, translation_error_m, reprojection_rmse_px, poses_used, each
    /// pose's residual or why it was rejected) and writes the extrinsic file that `perception.extrinsic`
    /// reads.
    ///
    /// Exit status: 0 done, 1 too few usable poses, 2 bad input.
    Calibrate {
        scenario: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Extrinsic file to write (default: runs/<scenario name>/extrinsic.toml).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Search scenario keys (Kalman Q/R, PID gains, any --set key) for the lowest weighted cost over
    /// scenarios × seeds: a seeded Latin hypercube or TPE, its runs in parallel here or on a Ray
    /// cluster, with a progress bar. Writes OUT/trials.csv (every trial), OUT/best.toml (an overlay
    /// for `tandem run --config`), OUT/history.png and OUT/params.png, and prints JSON with the
    /// baseline's and the best's cost, on the held-out seeds too. --resume continues it.
    ///
    /// Example: tandem tune --scenarios 'scenes/indoor_tracking.toml' --param tracker.gate.chi2=8..60
    /// --param tracker.noise.sigma_a=log:0.3..10 --trials 50 --seeds 1,2,3 --holdout-seeds 11,12,13
    Tune {
        /// Scenario files (a glob, e.g. 'scenes/ci/*.toml'); repeatable.
        #[arg(long = "scenarios", required = true)]
        scenarios: Vec<String>,
        /// KEY=LO..HI (linear), KEY=log:LO..HI or KEY=int:LO..HI; repeatable.
        #[arg(long = "param", required = true)]
        params: Vec<String>,
        /// Trials besides the scenarios' own values.
        #[arg(long, default_value_t = 50)]
        trials: usize,
        /// lhs: Latin hypercube (stratified random); tpe: Tree-structured Parzen Estimator.
        #[arg(long, value_enum, default_value = "lhs")]
        optimizer: tune::OptimizerKind,
        /// TPE: the Latin-hypercube trials it starts from.
        #[arg(long, default_value_t = 10)]
        startup: usize,
        /// Trials proposed at a time; TPE learns from whole rounds, so the trials depend on it and
        /// the seed, not on --jobs or the executor.
        #[arg(long, default_value_t = 8)]
        batch: usize,
        /// local: --jobs runs at a time on this machine; ray: each run a task on a Ray cluster.
        #[arg(long, value_enum, default_value = "local")]
        executor: Executor,
        /// Runs in parallel (local executor).
        #[arg(long, default_value_t = 2)]
        jobs: usize,
        /// The Ray cluster (ray executor): auto (the one `ray start` made here, or RAY_ADDRESS) or HOST:PORT.
        #[arg(long = "ray-address", default_value = "auto")]
        ray_address: String,
        /// The Python that has Ray (`make ray-env` installs it there).
        #[arg(long = "ray-python", default_value = ".venv-ray/bin/python")]
        ray_python: PathBuf,
        /// CPUs a run reserves on the Ray cluster.
        #[arg(long = "ray-cpus-per-run", default_value_t = 1.0)]
        ray_cpus_per_run: f64,
        /// Scenario seeds each trial is scored on.
        #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
        seeds: Vec<u64>,
        /// Seeds the baseline and the best are scored on afterwards.
        #[arg(long = "holdout-seeds", value_delimiter = ',')]
        holdout_seeds: Vec<u64>,
        /// SCORE_KEY=WEIGHT terms of the cost (default tracker.rmse_3d_m=1); repeatable.
        #[arg(long = "weight")]
        weights: Vec<String>,
        /// Overlay applied to every run (before --set), e.g. scenes/overlays/paper_tracker.toml; repeatable.
        #[arg(long = "config", value_name = "OVERLAY")]
        config: Vec<PathBuf>,
        /// Override applied to every run, e.g. --set duration_s=8.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Seed of the search itself.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, default_value = "runs/tune")]
        out: PathBuf,
        /// Continue the interrupted sweep in --out (same arguments): its recorded trials are kept.
        #[arg(long)]
        resume: bool,
    },
    /// Render a labelled detector dataset (YOLO layout: images/, labels/, data.yaml, meta.csv): the
    /// drone at random poses 1–12 m away in the three training scenes, background-only images, and
    /// the scenes' yellow-ball distractor as a hard negative.
    Dataset {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 12000)]
        n: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Scenes to render (default: the training scenes scenes/indoor_vicon.xml,
        /// scenes/outdoor_field.xml and scenes/warehouse.xml); repeatable.
        #[arg(long = "scene")]
        scenes: Vec<PathBuf>,
        #[arg(long = "background-fraction", default_value_t = 0.4)]
        background_fraction: f64,
        #[arg(long = "min-distance", default_value_t = 1.0)]
        min_distance_m: f64,
        #[arg(long = "max-distance", default_value_t = 12.0)]
        max_distance_m: f64,
    },
    /// Score the learned detector on a labelled folder (from `tandem dataset`): JSON, one object per
    /// input size with input_size, ap50, precision, recall (at the gate), fps, and AP50 per distance band.
    EvalDetector {
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value = "models/uav_detector.onnx")]
        model: PathBuf,
        #[arg(long, value_delimiter = ',', default_value = "320,416,512,608")]
        sizes: Vec<u32>,
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// The confidence gate for precision and recall (paper 0.9).
        #[arg(long, default_value_t = 0.9)]
        gate: f64,
        /// Which images: train, val, or all (a held-out set).
        #[arg(long, default_value = "val", value_parser = ["train", "val", "all"])]
        split: String,
    },
    /// The JSON Schema of scenario files, generated from the types the scenario is read into: for
    /// editors (Taplo / Even Better TOML complete and check `scenes/**/*.toml` with it through
    /// `.taplo.toml`) and other tools. docs/scenario.schema.json is its output.
    Schema,
    /// Runs a seeded suite of generated flights (indoor hand-held near walls and furniture,
    /// outdoor following past trees and the building) and prints per flight the tracker's 3D
    /// RMSE, p95, false-lock share and RMSE within 5 m (stderr, as they finish; JSON on stdout).
    Stress(stress::StressArgs),
    /// The tracker's error budget: the scenario with every error source on, with each one off
    /// alone (ideal depth, LiDAR, detector, extrinsic, timing, UGV pose) and with all off, in
    /// parallel processes; prints the 3D and per-axis RMSE of each and writes them as JSON.
    Budget(budget::BudgetArgs),
    /// Benchmarks, printed as JSON.
    Bench {
        #[command(subcommand)]
        what: bench::Bench,
    },
}

fn write_trace(path: &Path, trace: &[sim::run::Sample]) -> anyhow::Result<()> {
    use std::fmt::Write;
    let mut s = String::from(
        "t_s,uav_x,uav_y,uav_z,ref_x,ref_y,ref_z,scored,tilt_deg,ugv_x,ugv_y,ugv_yaw,v_cmd,v,w_cmd,w\n",
    );
    for r in trace {
        writeln!(
            s,
            "{:.3},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{},{:.3},{:.5},{:.5},{:.5},{:.4},{:.4},{:.4},{:.4}",
            r.t,
            r.uav.x,
            r.uav.y,
            r.uav.z,
            r.reference.x,
            r.reference.y,
            r.reference.z,
            r.scored as u8,
            r.tilt_deg,
            r.ugv.x,
            r.ugv.y,
            r.ugv_yaw,
            r.v_cmd,
            r.v,
            r.w_cmd,
            r.w
        )?;
    }
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

fn write_tracker_trace(path: &Path, samples: &[sim::scorer::TrackSample]) -> anyhow::Result<()> {
    use std::fmt::Write;
    let mut s = String::from("t_s,step,est_x,est_y,est_z,truth_x,truth_y,truth_z\n");
    for r in samples {
        let step = r.step.label();
        let (ex, ey, ez) = r.estimate.map_or((String::new(), String::new(), String::new()), |p| {
            (format!("{:.5}", p.x), format!("{:.5}", p.y), format!("{:.5}", p.z))
        });
        writeln!(
            s,
            "{:.3},{step},{ex},{ey},{ez},{:.5},{:.5},{:.5}",
            r.t, r.truth.x, r.truth.y, r.truth.z
        )?;
    }
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

/// The tracker's headline numbers, as `run` and `track` print them.
fn print_tracker(t: &sim::score::TrackerScore) {
    let rows = [
        ("tracker.rmse_3d_m", t.rmse_3d_m.unwrap_or(f64::NAN)),
        ("tracker.p95_error_m", t.p95_error_m.unwrap_or(f64::NAN)),
        ("tracker.false_lock_fraction", t.false_lock_fraction),
        ("tracker.output_rate_hz", t.output_rate_hz),
        ("tracker.detection_rate_hz", t.detection_rate_hz),
        ("tracker.locked_fraction", t.locked_fraction),
        ("tracker.time_to_lock_s", t.time_to_lock_s.unwrap_or(f64::NAN)),
        ("tracker.reinit_count", t.reinit_count as f64),
    ];
    for (k, v) in rows {
        println!("  {k:<34} {v:>10.4}");
    }
}

/// What `track` may write into its folder.
const TRACK_FILES: [&str; 5] =
    ["score.json", "tracker.csv", "errors.png", "error_box.png", "estimate.png"];

fn track(file: &Path, topics: Option<&Path>, out: Option<PathBuf>) -> Result<(), CliError> {
    let stem = file.file_stem().map_or("mcap".into(), |s| s.to_string_lossy().to_string());
    let out = output::OutDir::prepare(
        &out.unwrap_or_else(|| PathBuf::from("runs").join(format!("track-{stem}"))),
        "--out",
    )?;
    let r = track::track(file, topics)?;
    let staged = out.staging();
    let mut written = vec![];
    if let Some(score) = &r.score {
        let json = serde_json::json!({ "file": file.display().to_string(), "tracker": score });
        std::fs::write(
            staged.join("score.json"),
            serde_json::to_string_pretty(&json).context("serialising the score")? + "\n",
        )
        .context("writing score.json")?;
        write_tracker_trace(&staged.join("tracker.csv"), &r.samples)?;
        written.extend(["score.json", "tracker.csv"]);
        written.extend(plots::write(staged, &r.samples)?);
    }
    let out_dir = out.dir().to_path_buf();
    out.commit(&written, &TRACK_FILES)?;
    println!(
        "tracked {}: {} LiDAR frames, {} boxes from {}",
        file.display(),
        r.frames,
        r.boxes,
        r.source
    );
    if r.without_depth > 0 {
        eprintln!(
            "{} boxes dropped: no depth image within 16 ms of their image's stamp",
            r.without_depth
        );
    }
    match &r.score {
        Some(t) => {
            print_tracker(t);
            println!("wrote {}/{{{}}}", out_dir.display(), written.join(","));
        }
        None => println!("no truth topics in the file: nothing to score, nothing written"),
    }
    Ok(())
}

fn schema() -> Result<(), CliError> {
    println!(
        "{}",
        serde_json::to_string_pretty(&sim::scenario::json_schema())
            .context("serialising the schema")?
    );
    Ok(())
}

/// The score on stdout (nothing else there); the `[expect]` lines on stderr, unless `no_expect`.
fn score(
    scenario: &Path,
    config: &[PathBuf],
    set: &[String],
    no_expect: bool,
) -> Result<(), CliError> {
    let sc = sim::scenario::Scenario::load_with(scenario, config, set)?;
    let result = sim::run::run(&sc)?;
    println!("{}", serde_json::to_string_pretty(&result.score).context("serialising the score")?);
    if no_expect {
        return Ok(());
    }
    check_expectations(
        &sc,
        &serde_json::to_value(&result.score).context("serialising the score")?,
        |l| eprintln!("{l}"),
    )
}

/// What `run` may write into its folder; an earlier run's files under these names are removed.
const RUN_FILES: [&str; 7] = [
    "score.json",
    "timing.json",
    "trace.csv",
    "tracker.csv",
    "errors.png",
    "error_box.png",
    "estimate.png",
];

/// `recording`: Some(Some(file)) to write a Rerun file, Some(None) to spawn a viewer.
fn run(
    scenario: &Path,
    config: &[PathBuf],
    set: &[String],
    out: Option<PathBuf>,
    recording: Option<Option<PathBuf>>,
    mcap: Option<PathBuf>,
) -> Result<(), CliError> {
    let sc = sim::scenario::Scenario::load_with(scenario, config, set)?;
    if mcap.is_some() && !sc.cfg.perception.enabled {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--mcap: {} has no sensors to record (perception.enabled = false)",
            scenario.display()
        )));
    }
    let out = output::OutDir::prepare(
        &out.unwrap_or_else(|| PathBuf::from("runs").join(&sc.name)),
        "--out",
    )?;
    let rrd = match &recording {
        Some(Some(file)) => Some(output::OutFile::prepare(file, "--rerun")?),
        _ => None,
    };
    let bag = mcap.as_deref().map(|f| output::OutFile::prepare(f, "--mcap")).transpose()?;
    let mut sim = sim::run::Simulation::new(&sc)?;
    let mut recorders: Vec<Box<dyn sim::record::Recorder>> = Vec::new();
    if recording.is_some() {
        recorders.push(Box::new(recording::RerunRecorder::create(
            rrd.as_ref().map(output::OutFile::partial),
            &sim.world,
            sc.cfg.camera.intrinsics,
        )?));
    }
    if let Some(bag) = &bag {
        let metadata = mcap_record::run_metadata(&sc, sim.end_time());
        recorders.push(Box::new(mcap_record::McapRecorder::create(
            bag.partial(),
            sc.cfg.camera.intrinsics,
            sim.world.sensor_mounts()?.head_cam,
            metadata,
        )?));
    }
    if !recorders.is_empty() {
        sim.set_recorder(Box::new(recorders));
    }
    let result = sim::run::run_with(sim)?;
    if let Some(bag) = bag {
        let file = bag.path().display().to_string();
        bag.commit()?;
        println!(
            "wrote the ROS 2 bag {file} (open it in Foxglove, or: ros2 bag play {file}; tandem track {file})"
        );
    }
    if let Some(rrd) = rrd {
        let (chunks, entities) = recording::read_back(rrd.partial())?;
        let file = rrd.path().display().to_string();
        rrd.commit()?;
        println!(
            "wrote the Rerun recording {file} ({chunks} chunks, {entities} entities; open it with: rerun {file})"
        );
    }
    for n in &result.notices {
        eprintln!("{n}");
    }
    let staged = out.staging();
    let score =
        serde_json::to_string_pretty(&result.score).context("serialising the score")? + "\n";
    let timing =
        serde_json::to_string_pretty(&result.timing).context("serialising the timing")? + "\n";
    std::fs::write(staged.join("score.json"), score).context("writing score.json")?;
    std::fs::write(staged.join("timing.json"), timing).context("writing timing.json")?;
    write_trace(&staged.join("trace.csv"), &result.trace)?;
    let mut written = vec!["score.json", "timing.json", "trace.csv"];
    if !result.tracker_trace.is_empty() {
        write_tracker_trace(&staged.join("tracker.csv"), &result.tracker_trace)?;
        let plots = plots::write(staged, &result.tracker_trace)?;
        written.push("tracker.csv");
        written.extend(plots);
    }
    let out_dir = out.dir().to_path_buf();
    out.commit(&written, &RUN_FILES)?;
    let s = &result.score;
    println!("scenario {} (seed {}), {:.1} s simulated", s.scenario, s.seed, s.sim_seconds);
    println!("  {:<34} {:>10}", "metric", "value");
    let rows = [
        ("uav.reference_rmse_m", s.uav.reference_rmse_m),
        ("uav.max_error_m", s.uav.max_error_m),
        ("uav.max_tilt_deg", s.uav.max_tilt_deg),
        ("uav.scored_fraction", s.uav.scored_fraction),
        ("ugv.speed_error_rmse_mps", s.ugv.speed_error_rmse_mps),
        ("ugv.yaw_rate_error_rmse_radps", s.ugv.yaw_rate_error_rmse_radps),
        ("ugv.distance_m", s.ugv.distance_m),
        ("lidar.points_per_frame", s.lidar.as_ref().map_or(0.0, |l| l.points_per_frame)),
        (
            "lidar.drone_points_per_frame",
            s.lidar.as_ref().map_or(0.0, |l| l.drone_points_per_frame),
        ),
        ("realtime_factor", result.timing.realtime_factor),
        ("wall_seconds", result.timing.wall_seconds),
    ];
    for (k, v) in rows {
        println!("  {k:<34} {v:>10.4}");
    }
    if let Some(t) = &s.tracker {
        print_tracker(t);
    }
    if let Some(f) = &s.follow {
        println!(
            "  {:<34} {:>10.4}\n  {:<34} {:>10.4}",
            "follow.distance_error_rmse_m",
            f.distance_error_rmse_m,
            "follow.in_fov_fraction",
            f.in_fov_fraction
        );
    }
    println!("wrote {}/{{{}}}", out_dir.display(), written.join(","));
    check_expectations(
        &sc,
        &serde_json::to_value(&result.score).context("serialising the score")?,
        |l| println!("{l}"),
    )
}

/// The scenario's `[expect]` thresholds against the score, each line to `say`: exit 1 when one
/// fails. The keys were checked against the score's when the scenario was loaded; a value the run
/// could not give (null: no lock) fails its threshold, one of a section the run does not score
/// (the tracker turned off) is skipped with a line that says so.
fn check_expectations(
    sc: &sim::scenario::Scenario,
    score: &serde_json::Value,
    say: fn(&str),
) -> Result<(), CliError> {
    let mut failed = Vec::new();
    for (key, rule) in &sc.cfg.expect {
        let (op, limit) = sim::scenario::parse_expectation(rule).expect("validated when loading");
        // Booleans compare as 0 (false) and 1 (true).
        let section = key.split('.').next().unwrap_or_default();
        if key.contains('.') && score.get(section).is_none() {
            say(&format!("  expect {key} {rule}: skipped, this run has no `{section}` score"));
            continue;
        }
        let value = key
            .split('.')
            .try_fold(score, |v, k| v.get(k))
            .and_then(|v| v.as_f64().or_else(|| v.as_bool().map(|b| b as u8 as f64)));
        let ok = value.is_some_and(|value| match op {
            "<=" => value <= limit,
            ">=" => value >= limit,
            "<" => value < limit,
            _ => value > limit,
        });
        let shown = value.map_or_else(|| "none".to_string(), |v| format!("{v:.4}"));
        say(&format!("  expect {key} {rule}: {shown} {}", if ok { "ok" } else { "FAILED" }));
        if !ok {
            failed.push(key.clone());
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(CliError::Failed(anyhow::anyhow!("expectations not met: {}", failed.join(", "))))
    }
}

/// Bad input exits 2, a failed run 1.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Executor {
    Local,
    Ray,
}

pub(crate) enum CliError {
    BadInput(anyhow::Error),
    Failed(anyhow::Error),
}

impl From<sim::Error> for CliError {
    fn from(e: sim::Error) -> Self {
        if e.is_bad_input() { CliError::BadInput(e.into()) } else { CliError::Failed(e.into()) }
    }
}

impl From<anyhow::Error> for CliError {
    fn from(e: anyhow::Error) -> Self {
        CliError::Failed(e)
    }
}

/// The Vulkan and EGL platform libraries print `error: XDG_RUNTIME_DIR is invalid or not set` at
/// every renderer start when the variable is unset (containers, CI, ssh): point it at a private
/// folder of ours first. A valid one the user has is kept.
fn ensure_runtime_dir() {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    let valid = |d: &Path| std::fs::metadata(d).is_ok_and(|m| m.is_dir() && m.mode() & 0o077 == 0);
    if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| valid(Path::new(&d))) {
        return;
    }
    let uid = std::fs::metadata("/proc/self").map_or(0, |m| m.uid());
    let dir = std::env::temp_dir().join(format!("tandem-runtime-{uid}"));
    let _ = std::fs::DirBuilder::new().mode(0o700).create(&dir);
    if valid(&dir) {
        // SAFETY: called first thing in main, before any other thread exists.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
    }
}

fn main() -> ExitCode {
    ensure_runtime_dir();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run { scenario, set, config, out, rerun, spawn, mcap } => {
            run(&scenario, &config, &set, out, (rerun.is_some() || spawn).then_some(rerun), mcap)
        }
        Command::Tune {
            scenarios,
            params,
            trials,
            optimizer,
            startup,
            batch,
            executor,
            jobs,
            ray_address,
            ray_python,
            ray_cpus_per_run,
            seeds,
            holdout_seeds,
            weights,
            config,
            set,
            seed,
            out,
            resume,
        } => {
            let executor = match executor {
                Executor::Local => tune::ExecutorArgs::Local { jobs },
                Executor::Ray => tune::ExecutorArgs::Ray {
                    address: ray_address,
                    python: ray_python,
                    cpus_per_run: ray_cpus_per_run,
                },
            };
            tune::tune(tune::TuneArgs {
                scenarios,
                params,
                trials,
                optimizer,
                startup,
                batch,
                executor,
                seeds,
                holdout_seeds,
                weights,
                config,
                set,
                seed,
                out,
                resume,
            })
        }
        Command::Track { file, topics, out } => track(&file, topics.as_deref(), out),
        Command::Score { scenario, set, config, no_expect } => {
            score(&scenario, &config, &set, no_expect)
        }
        Command::Snapshot { scenario, time, set, out } => {
            snapshot::snapshot(&scenario, &set, time, &out)
        }
        Command::Calibrate { scenario, set, out } => calibrate::calibrate(&scenario, &set, out),
        Command::Dataset {
            out,
            n,
            seed,
            scenes,
            background_fraction,
            min_distance_m,
            max_distance_m,
        } => dataset::dataset(dataset::DatasetArgs {
            out,
            n,
            seed,
            scenes,
            background_fraction,
            min_distance_m,
            max_distance_m,
        }),
        Command::EvalDetector { data, model, sizes, threads, gate, split } => {
            eval_detector::eval_detector(&data, &model, &sizes, threads, gate, &split)
        }
        Command::Schema => schema(),
        Command::Stress(args) => stress::stress(args),
        Command::Budget(args) => budget::budget(args),
        Command::Bench { what } => bench::run(what),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(CliError::BadInput(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
        Err(CliError::Failed(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
