//! `tandem realgap SCENARIO --log DIR`: a replayed flight's tracking error against the error the
//! real rig logged on the same path, side by side. The log is the authors' layout
//! (`uav_gt.txt`: the drone's motion-capture position per row; `uav_tracked.txt`: their tracker's
//! estimate on the same row; world frame, m); the scenario replays `uav_gt.txt` as its flight.
//! The replay's tracker is sampled on the log's row clock (the replay's `rate_hz`), each row taking
//! the latest LiDAR frame's estimate, as the authors' logger paired the latest messages; rows
//! before `--from-row` (before the real tracker locked) are left out of both.
mod plots;
pub mod stats;

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use nalgebra::Vector3;
use serde_json::json;
use sim::scorer::TrackSample;
use sim::uav::replay::read_positions;

use crate::CliError;
use crate::run::ScenarioArgs;
use stats::{Series, Stats};

#[derive(clap::Args)]
pub struct RealgapArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The log's folder, with uav_gt.txt and uav_tracked.txt (default: gta-indoor in the
    /// reference data directory, $TANDEM_DATA_DIR).
    #[arg(long, value_name = "DIR")]
    log: Option<PathBuf>,
    /// The first row compared: the authors' tracker had locked by row 300.
    #[arg(long, default_value_t = 300, value_parser = crate::cli::count::<0, 1_000_000>)]
    from_row: usize,
    /// Output folder (default runs/realgap/<scenario name>).
    #[arg(long)]
    out: Option<PathBuf>,
}

const FILES: [&str; 3] = ["realgap.json", "realgap_errors.png", "realgap_clouds.png"];

type Rows = Vec<Vector3<f64>>;

/// The log's rows: the drone's true position and the logged estimate's error.
fn read_log(dir: &Path) -> Result<(Rows, Rows), CliError> {
    let bad = |e: sim::Error| CliError::BadInput(e.into());
    let gt = read_positions(&dir.join("uav_gt.txt")).map_err(bad)?;
    let tracked = read_positions(&dir.join("uav_tracked.txt")).map_err(bad)?;
    if gt.len() != tracked.len() {
        return Err(CliError::BadInput(anyhow!(
            "{}: {} rows, but uav_gt.txt has {}: the log pairs one estimate with each true position",
            dir.join("uav_tracked.txt").display(),
            tracked.len(),
            gt.len()
        )));
    }
    let error = tracked.iter().zip(&gt).map(|(t, g)| t - g).collect();
    Ok((gt, error))
}

/// The replay's tracker on the row clock from `from_s`: each row the latest LiDAR frame at or
/// before it (rows before the first frame are left out).
fn replay_series(trace: &[TrackSample], rate_hz: f64, from_s: f64) -> Series {
    let (mut truth, mut error, mut range) = (Vec::new(), Vec::new(), Vec::new());
    let end = trace.last().map_or(0.0, |s| s.t);
    let mut j = 0;
    for k in 0.. {
        let t = from_s + k as f64 / rate_hz;
        if t > end + 1e-9 {
            break;
        }
        while j + 1 < trace.len() && trace[j + 1].t <= t + 1e-9 {
            j += 1;
        }
        let s = &trace[j];
        if s.t > t + 1e-9 {
            continue;
        }
        truth.push(s.truth_world.coords);
        error.push(s.estimate_world.map(|e| e - s.truth_world));
        range.push(s.truth.coords.norm());
    }
    Series { rate_hz, truth, error, range: Some(range) }
}

fn f(v: f64) -> String {
    format!("{v:.3}")
}

/// The side-by-side table on stdout.
fn table(log: &Stats, sim: &Stats) -> Result<(), CliError> {
    let xyz = |v: [f64; 3], scale: f64| {
        format!("{:.1} / {:.1} / {:.1}", v[0] * scale, v[1] * scale, v[2] * scale)
    };
    let opt = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.2}"));
    let ac = |s: &Stats, i: usize| {
        let a = &s.autocorrelation[i];
        format!("{} / {} / {}", opt(a.xyz[0]), opt(a.xyz[1]), opt(a.xyz[2]))
    };
    let lag = |s: &Stats| {
        s.velocity_fit
            .as_ref()
            .map_or("–".into(), |v| format!("{:.3} s ({:.0} %)", v.lag_s, 100.0 * v.explained))
    };
    let affine = |s: &Stats| {
        s.position_fit.as_ref().map_or("–".into(), |p| {
            format!(
                "{} m ({:.0} %), z/z {:.2}",
                f(p.rmse_3d_after_m),
                100.0 * p.explained,
                p.slope[2][2]
            )
        })
    };
    let mut rows: Vec<(String, String, String)> = vec![
        (
            "rows compared (with an estimate)".into(),
            format!("{} ({})", log.rows, log.locked_rows),
            format!("{} ({})", sim.rows, sim.locked_rows),
        ),
        ("3D RMSE, m".into(), f(log.rmse_3d_m), f(sim.rmse_3d_m)),
        (
            "3D median / p95 / max, m".into(),
            format!("{} / {} / {}", f(log.median_3d_m), f(log.p95_3d_m), f(log.max_3d_m)),
            format!("{} / {} / {}", f(sim.median_3d_m), f(sim.p95_3d_m), f(sim.max_3d_m)),
        ),
        ("bias x / y / z, cm".into(), xyz(log.bias_xyz_m, 100.0), xyz(sim.bias_xyz_m, 100.0)),
        ("std x / y / z, cm".into(), xyz(log.std_xyz_m, 100.0), xyz(sim.std_xyz_m, 100.0)),
        (
            "median |error| x / y / z, cm".into(),
            xyz(log.median_abs_xyz_m, 100.0),
            xyz(sim.median_abs_xyz_m, 100.0),
        ),
    ];
    for (i, a) in log.autocorrelation.iter().enumerate() {
        rows.push((
            format!("autocorrelation {} rows ({:.2} s)", a.lag_rows, a.lag_s),
            ac(log, i),
            ac(sim, i),
        ));
    }
    rows.push(("lag from velocity (explained)".into(), lag(log), lag(sim)));
    rows.push(("affine in position: RMSE left".into(), affine(log), affine(sim)));
    rows.push(("false-lock share".into(), f(log.false_lock_share), f(sim.false_lock_share)));
    crate::console::say!("{:<36} {:>30} {:>30}", "", "log", "replay")?;
    for (k, a, b) in rows {
        crate::console::say!("{k:<36} {a:>30} {b:>30}")?;
    }
    Ok(())
}

pub fn realgap(a: RealgapArgs) -> Result<(), CliError> {
    let sc = a.scenario.load()?;
    let bad = |m: String| CliError::BadInput(anyhow!(m));
    let sim::scenario::Flight::Replay(replay) = &sc.cfg.uav.flight else {
        return Err(bad(format!(
            "{}: key uav.flight: realgap compares a replayed flight with its log; expected kind = \"replay\"",
            sc.file.display()
        )));
    };
    if !sc.cfg.perception.enabled {
        return Err(bad(format!(
            "{}: [perception] enabled = false: the tracker does not run, so there is nothing to compare",
            sc.file.display()
        )));
    }
    let log_dir = a.log.clone().unwrap_or_else(|| sim::data_dir().join("gta-indoor"));
    if !log_dir.is_dir() {
        return Err(bad(format!(
            "--log {}: not a folder (expected one holding uav_gt.txt and uav_tracked.txt; the authors' log is not shipped: the README's \"Reference data\" says where to get it)",
            log_dir.display()
        )));
    }
    let (gt, log_error) = read_log(&log_dir)?;
    let flown = read_positions(&sc.resolve(&replay.file))?;
    if flown != gt {
        return Err(bad(format!(
            "{}: key uav.flight.file: the scenario replays {}, not the log's {}",
            sc.file.display(),
            replay.file,
            log_dir.join("uav_gt.txt").display()
        )));
    }
    if a.from_row + 10 > gt.len() {
        return Err(bad(format!(
            "--from-row {}: the log has {} rows; expected a row at least 10 before its end",
            a.from_row,
            gt.len()
        )));
    }
    let out_dir = a.out.clone().unwrap_or_else(|| PathBuf::from("runs/realgap").join(&sc.name));
    let mut inputs = crate::output::Named::scenario(&sc.file, &a.scenario.config);
    inputs.extend(
        ["uav_gt.txt", "uav_tracked.txt"]
            .map(|f| crate::output::Named::new("--log", log_dir.join(f))),
    );
    crate::output::distinct(&crate::output::Named::folder("--out", &out_dir, &FILES), &inputs)?;
    let out = crate::output::OutDir::prepare(&out_dir, "--out", &FILES)?;

    let offset = Vector3::from(replay.offset);
    let log = Series {
        rate_hz: replay.rate_hz,
        truth: gt[a.from_row..].iter().map(|p| p + offset).collect(),
        error: log_error[a.from_row..].iter().map(|e| Some(*e)).collect(),
        range: None,
    };
    let result = sim::run::run(&sc)?;
    let replayed =
        replay_series(&result.tracker_trace, replay.rate_hz, a.from_row as f64 / replay.rate_hz);
    let false_lock_m = sc.cfg.score.false_lock_m;
    let log_stats = stats::stats(&log, false_lock_m).expect("every log row has an estimate");
    let Some(sim_stats) = stats::stats(&replayed, false_lock_m) else {
        return Err(CliError::Failed(anyhow!(
            "{}: the replay's tracker gave no estimate after row {}: nothing to compare",
            sc.file.display(),
            a.from_row
        )));
    };
    let staged = out.staging();
    let report = json!({
        "scenario": sc.file.display().to_string(),
        "config": a.scenario.config,
        "set": a.scenario.set,
        "seed": sc.cfg.seed,
        "log": log_dir.display().to_string(),
        "rate_hz": replay.rate_hz,
        "from_row": a.from_row,
        "false_lock_m": false_lock_m,
        "error": "estimate − truth, world frame, m",
        "log_error": log_stats,
        "replay_error": sim_stats,
    });
    std::fs::write(
        staged.join("realgap.json"),
        serde_json::to_string_pretty(&report).context("serialising")? + "\n",
    )
    .context("writing realgap.json")?;
    plots::errors(&staged.join("realgap_errors.png"), &log, &replayed)?;
    plots::clouds(&staged.join("realgap_clouds.png"), &log, &replayed)?;
    crate::console::say!(
        "{} against the log {} (rows {}.., {} rows/s; error = estimate − truth, world frame)",
        sc.file.display(),
        log_dir.display(),
        a.from_row,
        replay.rate_hz
    )?;
    table(&log_stats, &sim_stats)?;
    let dir = out.dir().to_path_buf();
    out.commit(&FILES, &FILES)?;
    crate::console::say!("wrote {}/{{{}}}", dir.display(), FILES.join(","))?;
    Ok(())
}
