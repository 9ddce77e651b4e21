//! The log's error and the replay's on one page: per axis over the path, and as clouds.
use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;

use super::stats::Series;
use crate::plots::{plot_err, range};

const LOG: RGBColor = RGBColor(110, 110, 110);
const REPLAY: RGBColor = RGBColor(31, 119, 180);
const AXES: [&str; 3] = ["x", "y", "z"];

/// The runs of consecutive rows with an error, as (seconds on the row clock, error).
fn runs(s: &Series, k: usize) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
    for (i, e) in s.error.iter().enumerate() {
        match e {
            Some(e) => out.last_mut().expect("never empty").push((i as f64 / s.rate_hz, e[k])),
            None if !out.last().expect("never empty").is_empty() => out.push(Vec::new()),
            None => {}
        }
    }
    out.retain(|r| !r.is_empty());
    out
}

/// estimate − truth per world axis over the compared rows, one panel per axis.
pub fn errors(path: &Path, log: &Series, replay: &Series) -> Result<()> {
    let root = BitMapBackend::new(path, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let panels = root.split_evenly((3, 1));
    for (k, panel) in panels.iter().enumerate() {
        let (log_runs, replay_runs) = (runs(log, k), runs(replay, k));
        let all = || log_runs.iter().chain(&replay_runs).flatten();
        let (t0, t1) = range(all().map(|p| p.0));
        let (lo, hi) = range(all().map(|p| p.1));
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("{} error: log (grey) and replay (blue), world frame", AXES[k]),
                ("sans-serif", 22),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(t0..t1, lo..hi)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("s from the first compared row (row clock)")
            .y_desc("m")
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(plot_err)?;
        for (series, color) in [(&log_runs, LOG), (&replay_runs, REPLAY)] {
            chart
                .draw_series(
                    series.iter().map(|r| PathElement::new(r.clone(), color.stroke_width(1))),
                )
                .map_err(plot_err)?;
        }
    }
    root.present().map_err(plot_err).with_context(|| format!("drawing {}", path.display()))
}

/// The error vectors as clouds: x against y, and x against z, on equal scales.
pub fn clouds(path: &Path, log: &Series, replay: &Series) -> Result<()> {
    let root = BitMapBackend::new(path, (1400, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let panels = root.split_evenly((1, 2));
    let points = |s: &Series| s.error.iter().flatten().copied().collect::<Vec<_>>();
    let (l, r) = (points(log), points(replay));
    let (lo, hi) = range(l.iter().chain(&r).flat_map(|e| [e.x, e.y, e.z]));
    for (panel, k) in panels.iter().zip([1, 2]) {
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("error x against {}: log (grey), replay (blue)", AXES[k]),
                ("sans-serif", 22),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, lo..hi)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("x error (m)")
            .y_desc(format!("{} error (m)", AXES[k]))
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(plot_err)?;
        for (pts, color) in [(&l, LOG), (&r, REPLAY)] {
            chart
                .draw_series(
                    pts.iter().map(|e| Circle::new((e.x, e[k]), 2, color.mix(0.5).filled())),
                )
                .map_err(plot_err)?;
        }
    }
    root.present().map_err(plot_err).with_context(|| format!("drawing {}", path.display()))
}
