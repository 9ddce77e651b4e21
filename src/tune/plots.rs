//! A sweep's pictures: history.png (each trial's cost in the order it ran, the best so far, the
//! scenarios' own cost) and params.png (the cost against each parameter's value, one panel each,
//! on a log axis for `log:` ranges). Failed trials (infinite cost) are left out.
use std::path::Path;

use anyhow::{Context, Result};
use plotters::prelude::*;

use super::{Param, Scale};
use crate::plots::plot_err;

const SIZE: (u32, u32) = (1200, 800);
const POINT: RGBColor = RGBColor(31, 119, 180);
const BEST: RGBColor = RGBColor(214, 39, 40);

fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

/// `trials`: (the values, none for the baseline; the cost) in trial order. Returns the files
/// written: none when no trial has a finite cost.
pub fn write(
    out: &Path,
    params: &[Param],
    trials: &[(Option<Vec<f64>>, f64)],
) -> Result<Vec<&'static str>> {
    if !trials.iter().any(|t| t.1.is_finite()) {
        return Ok(Vec::new());
    }
    history(&out.join("history.png"), trials)
        .with_context(|| format!("drawing {}", out.join("history.png").display()))?;
    effects(&out.join("params.png"), params, trials)
        .with_context(|| format!("drawing {}", out.join("params.png").display()))?;
    Ok(vec!["history.png", "params.png"])
}

fn history(path: &Path, trials: &[(Option<Vec<f64>>, f64)]) -> Result<()> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let (lo, hi) = span(trials.iter().map(|t| t.1).filter(|c| c.is_finite()));
    let mut chart = ChartBuilder::on(&root)
        .caption("Optimization history", ("sans-serif", 28))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(90)
        .build_cartesian_2d(-0.5..trials.len() as f64 - 0.5, lo..hi)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("trial")
        .y_desc("cost")
        .label_style(("sans-serif", 18))
        .draw()
        .map_err(plot_err)?;
    let finite = || trials.iter().enumerate().filter(|(_, t)| t.1.is_finite());
    chart
        .draw_series(
            finite()
                .filter(|(_, t)| t.0.is_some())
                .map(|(i, t)| Circle::new((i as f64, t.1), 5, POINT.filled())),
        )
        .map_err(plot_err)?
        .label("trial")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, POINT.filled()));
    let mut best = f64::INFINITY;
    let best_so_far: Vec<(f64, f64)> = trials
        .iter()
        .enumerate()
        .filter_map(|(i, t)| {
            best = best.min(t.1);
            best.is_finite().then_some((i as f64, best))
        })
        .collect();
    chart
        .draw_series(LineSeries::new(best_so_far, BEST.stroke_width(3)))
        .map_err(plot_err)?
        .label("best so far")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BEST.stroke_width(3)));
    if let Some(base) = Some(trials[0].1).filter(|c| c.is_finite()) {
        chart
            .draw_series(LineSeries::new(
                [(-0.5, base), (trials.len() as f64 - 0.5, base)],
                BLACK.mix(0.5).stroke_width(2),
            ))
            .map_err(plot_err)?
            .label("the scenarios' own values")
            .legend(|(x, y)| {
                PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.5).stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 20))
        .draw()
        .map_err(plot_err)?;
    root.present().map_err(plot_err)
}

fn effects(path: &Path, params: &[Param], trials: &[(Option<Vec<f64>>, f64)]) -> Result<()> {
    let cols = params.len().min(3);
    let rows = params.len().div_ceil(cols);
    let root =
        BitMapBackend::new(path, (cols as u32 * 500, rows as u32 * 400 + 50)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let root = root
        .titled("Cost against each parameter (red: the best trial)", ("sans-serif", 26))
        .map_err(plot_err)?;
    let sampled: Vec<(&[f64], f64)> = trials
        .iter()
        .filter_map(|t| t.0.as_deref().map(|v| (v, t.1)))
        .filter(|t| t.1.is_finite())
        .collect();
    let best = sampled.iter().min_by(|a, b| a.1.total_cmp(&b.1));
    let (lo, hi) = span(sampled.iter().map(|t| t.1));
    for (k, (p, panel)) in params.iter().zip(root.split_evenly((rows, cols))).enumerate() {
        // A log range is drawn in log10 and labelled with the values themselves.
        let log = p.scale == Scale::Log;
        let x = |v: f64| if log { v.log10() } else { v };
        let (x0, x1) = span([x(p.lo), x(p.hi)].into_iter());
        let mut chart = ChartBuilder::on(&panel)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, lo..hi)
            .map_err(plot_err)?;
        let fmt = |v: &f64| short(if log { 10f64.powf(*v) } else { *v });
        chart
            .configure_mesh()
            .x_desc(p.key.as_str())
            .y_desc("cost")
            .x_label_formatter(&fmt)
            .x_labels(6)
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(plot_err)?;
        chart
            .draw_series(sampled.iter().map(|t| Circle::new((x(t.0[k]), t.1), 4, POINT.filled())))
            .map_err(plot_err)?;
        if let Some((values, cost)) = best {
            chart
                .draw_series([Circle::new((x(values[k]), *cost), 7, BEST.filled())])
                .map_err(plot_err)?;
        }
    }
    root.present().map_err(plot_err)
}

/// A tick label with three significant digits or so.
fn short(v: f64) -> String {
    match v.abs() {
        a if a >= 100.0 => format!("{v:.0}"),
        a if a >= 10.0 => format!("{v:.1}"),
        a if a >= 1.0 => format!("{v:.2}"),
        _ => format!("{v:.3}"),
    }
}
