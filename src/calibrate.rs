//! `tandem calibrate`: the camera–LiDAR extrinsic from a board scenario, printed as JSON with its
//! error against the truth, and written as the extrinsic file the tracker reads.
use std::path::PathBuf;

use anyhow::Context;
use sim::scenario::Scenario;
use tracker::extrinsic::ExtrinsicFile;

use crate::CliError;

#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// Scenario file (TOML), e.g. scenes/calibrate.toml.
    scenario: PathBuf,
    /// Override a scenario key, validated like the file.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Extrinsic file to write (default: runs/<scenario name>/extrinsic.toml).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn calibrate(a: CalibrateArgs) -> Result<(), CliError> {
    let CalibrateArgs { scenario, set, out } = a;
    let scenario = scenario.as_path();
    let sc = Scenario::load(scenario, &set)?;
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&sc.name).join("extrinsic.toml"));
    crate::output::distinct(
        &[crate::output::Named::new("--out", &out)],
        &crate::output::Named::scenario(scenario, &[]),
    )?;
    let file = crate::output::OutFile::prepare(&out, "--out")?;
    let report = sim::calibration::calibrate(&sc)?;
    let comment = format!(
        "Camera–LiDAR extrinsic T_cam_lidar (p_cam = R·p_lidar + t), from `tandem calibrate {}`\n(seed {}): {} of {} board poses, reprojection RMSE {:.3} px; against the simulator's truth\n{:.3}° and {:.4} m.",
        scenario.display(),
        sc.cfg.seed,
        report.poses_used,
        report.poses.len(),
        report.reprojection_rmse_px,
        report.rotation_error_deg,
        report.translation_error_m
    );
    file.write(ExtrinsicFile::of(&report.t_cam_lidar).to_toml(&comment))?;
    for p in report.poses.iter().filter(|p| !p.used) {
        crate::console::note!(
            "pose {} rejected: {}",
            p.index,
            p.rejected.as_deref().unwrap_or("unknown")
        );
    }
    let mut json = serde_json::to_value(&report).context("serialising the report")?;
    json["extrinsic_file"] = out.display().to_string().into();
    crate::console::say!(
        "{}",
        serde_json::to_string_pretty(&json).context("serialising the report")?
    )?;
    Ok(())
}
