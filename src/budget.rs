//! `tandem budget SCENARIO`: the tracker's error budget. The scenario runs with every error source
//! on, then with each source turned off alone, then with all off, each run a `tandem score`
//! process of its own, `--jobs` at a time. A table of the 3D and per-axis RMSE (stdout; and the
//! world-frame 3D RMSE, the one a motion-capture log reports) and a JSON file say at once what
//! limits the accuracy and what a better sensor would buy.
use std::path::PathBuf;

use anyhow::{Context, anyhow};
use indicatif::ProgressBar;
use serde_json::json;

use crate::CliError;
use crate::tune::executor::{Executor, Job, RunError};

#[derive(clap::Args)]
pub struct BudgetArgs {
    scenario: PathBuf,
    /// Overlays applied to every run, before --set; repeatable.
    #[arg(long = "config", value_name = "FILE")]
    config: Vec<PathBuf>,
    /// Overrides applied to every run, e.g. --set duration_s=10; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Runs at a time (default: one per CPU).
    #[arg(long, value_parser = crate::cli::threads)]
    jobs: Option<usize>,
    /// The JSON file written (default runs/budget/<scenario>.json).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Each error source and the overrides that make it ideal.
pub const SOURCES: [(&str, &str, &[&str]); 7] = [
    ("depth", "ideal depth image (true z within range)", &["camera.depth.model=\"ideal\""]),
    (
        "lidar",
        "ideal LiDAR (a thin ray, no range or angle noise)",
        &["lidar.range_noise_m=0", "lidar.angular_noise_deg=0", "lidar.beam.sub_rays=1"],
    ),
    (
        "detector",
        "ideal detector (true boxes, never missed, no false ones)",
        &[
            "detector.kind=\"oracle\"",
            "detector.oracle.pixel_noise_px=0",
            "detector.oracle.miss_probability=0",
            "detector.oracle.false_positives_per_image=0",
        ],
    ),
    (
        "extrinsic",
        "true camera–LiDAR extrinsic",
        &[
            "perception.extrinsic=\"truth\"",
            "perception.extrinsic_rotation_error_deg=[0,0,0]",
            "perception.extrinsic_translation_error_m=[0,0,0]",
        ],
    ),
    (
        "timing",
        "ideal timing (exact clocks, boxes without latency, no blur)",
        &[
            "detector.latency_s=0",
            "detector.latency_jitter_s=0",
            "camera.clock={offset_s=0,jitter_s=0}",
            "lidar.clock={offset_s=0,jitter_s=0}",
            "camera.exposure_s=0",
        ],
    ),
    (
        "pose",
        "true UGV pose (VICON without noise)",
        &["ugv.pose_source={kind=\"vicon\",noise_m=0,noise_deg=0}"],
    ),
    (
        "mocap",
        "the simulator's truth for the world-frame error (no mocap delay or marker offsets)",
        &[
            "mocap.latency_s=0",
            "mocap.head_offset_m=[0,0,0]",
            "mocap.head_rpy_deg=[0,0,0]",
            "mocap.drone_offset_m=[0,0,0]",
        ],
    ),
];

fn rmse(score: &serde_json::Value) -> (Option<f64>, [Option<f64>; 3]) {
    let t = &score["tracker"];
    (t["rmse_3d_m"].as_f64(), std::array::from_fn(|i| t["rmse_xyz_m"][i].as_f64()))
}

/// The 3D RMSE of the world-frame error (the one a motion-capture log reports).
fn world_rmse(score: &serde_json::Value) -> Option<f64> {
    let w = &score["tracker"]["world_rmse_xyz_m"];
    (0..3).map(|i| w[i].as_f64().map(|v| v * v)).sum::<Option<f64>>().map(f64::sqrt)
}

pub fn budget(a: BudgetArgs) -> Result<(), CliError> {
    // Loading it here reports a bad scenario or override once, before any run starts.
    let sc = sim::scenario::Scenario::load_with(&a.scenario, &a.config, &a.set)?;
    if !sc.cfg.perception.enabled {
        return Err(CliError::BadInput(anyhow!(
            "{}: [perception] enabled = false: the tracker does not run, so it has no error budget",
            a.scenario.display()
        )));
    }
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs/budget").join(format!(
            "{}.json",
            a.scenario.file_stem().map_or("budget".into(), |s| s.to_string_lossy())
        ))
    });
    // Checked (and its folder made) before the runs, not found unwritable after them.
    crate::output::distinct(
        &[crate::output::Named::new("--out", &out)],
        &crate::output::Named::scenario(&a.scenario, &a.config),
    )?;
    let file = crate::output::OutFile::prepare(&out, "--out")?;
    let jobs =
        a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let mut variants: Vec<(String, String, Vec<String>)> =
        vec![("all on".into(), "every error source as the scenario has it".into(), vec![])];
    for (name, what, sets) in SOURCES {
        variants.push((
            format!("{name} off"),
            what.into(),
            sets.iter().map(|s| s.to_string()).collect(),
        ));
    }
    variants.push((
        "all off".into(),
        "every source above ideal at once".into(),
        SOURCES.iter().flat_map(|s| s.2.iter().map(|x| x.to_string())).collect(),
    ));
    let runs: Vec<Job> = variants
        .iter()
        .map(|(_, _, sets)| Job {
            file: a.scenario.clone(),
            config: a.config.clone(),
            sets: a.set.iter().cloned().chain(sets.iter().cloned()).collect(),
        })
        .collect();
    let bar = ProgressBar::new(runs.len() as u64);
    let outcomes = Executor::local(jobs)?.run(&runs, &bar)?;
    bar.finish_and_clear();
    let mut rows = Vec::new();
    for ((name, what, sets), outcome) in variants.iter().zip(outcomes) {
        let score = outcome.map_err(|e| match e {
            RunError::BadInput(m) => CliError::BadInput(anyhow!("budget run `{name}`: {m}")),
            RunError::Failed(m) => CliError::Failed(anyhow!("budget run `{name}`: {m}")),
        })?;
        let (r3, rxyz) = rmse(&score);
        rows.push(json!({ "variant": name, "what": what, "sets": sets, "rmse_3d_m": r3, "rmse_xyz_m": rxyz, "world_rmse_3d_m": world_rmse(&score), "false_lock_fraction": score["tracker"]["false_lock_fraction"], "locked_fraction": score["tracker"]["locked_fraction"] }));
    }
    let base = rows[0]["rmse_3d_m"].as_f64();
    let f = |v: Option<f64>| v.map_or("    –".to_string(), |v| format!("{v:.4}"));
    crate::console::say!(
        "error budget of {} (seed {}, {} s): tracker RMSE, m",
        a.scenario.display(),
        sc.cfg.seed,
        sc.cfg.duration_s
    )?;
    crate::console::say!(
        "{:<14} {:>7} {:>7} {:>7} {:>7} {:>9} {:>7}  ",
        "variant",
        "3D",
        "x",
        "y",
        "z",
        "vs all on",
        "world"
    )?;
    for r in &rows {
        let r3 = r["rmse_3d_m"].as_f64();
        let share = match (r3, base) {
            (Some(v), Some(b)) if b > 0.0 => format!("{:+.0} %", 100.0 * (v - b) / b),
            _ => "–".into(),
        };
        let xyz: Vec<String> = (0..3).map(|i| f(r["rmse_xyz_m"][i].as_f64())).collect();
        crate::console::say!(
            "{:<14} {:>7} {:>7} {:>7} {:>7} {:>9} {:>7}  {}",
            r["variant"].as_str().unwrap_or(""),
            f(r3),
            xyz[0],
            xyz[1],
            xyz[2],
            share,
            f(r["world_rmse_3d_m"].as_f64()),
            r["what"].as_str().unwrap_or("")
        )?;
    }
    let report = json!({ "scenario": a.scenario.display().to_string(), "seed": sc.cfg.seed, "sim_seconds": sc.cfg.duration_s, "config": a.config, "set": a.set, "variants": rows });
    file.write(serde_json::to_string_pretty(&report).context("serialising")? + "\n")?;
    crate::console::say!("wrote {}", out.display())?;
    Ok(())
}
