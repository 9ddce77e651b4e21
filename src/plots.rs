//! PNG plots of a tracked run, after the paper's Figures 14–16: the estimate's error per camera
//! axis over time, the error's distribution per axis as box plots, and estimate against truth.
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;
use sim::scorer::TrackSample;

const AXES: [&str; 3] = ["x", "y", "z"];
const COLORS: [RGBColor; 3] =
    [RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(31, 119, 180)];
const SIZE: (u32, u32) = (1200, 800);

type Row = (f64, [f64; 3], [f64; 3]);

/// (t, estimate, truth) for the frames with an estimate, camera frame, in runs of consecutive
/// frames: a line drawn across the frames without one would show a track that was not there.
fn tracked(samples: &[TrackSample]) -> Vec<Vec<Row>> {
    samples
        .split(|s| s.estimate.is_none())
        .filter(|run| !run.is_empty())
        .map(|run| {
            run.iter()
                .filter_map(|s| {
                    s.estimate.map(|e| (s.t, [e.x, e.y, e.z], [s.truth.x, s.truth.y, s.truth.z]))
                })
                .collect()
        })
        .collect()
}

/// One line per run, as one series, 1 px wide: plotters strokes a wider line's steep segments
/// past their ends, out of the chart (plotters-rs/plotters#549: a one-frame jump of 7 cm drew a
/// spike through the whole of errors.png).
fn lines<'a>(
    runs: &'a [Vec<Row>],
    y: impl Fn(&Row) -> f64 + Copy + 'a,
    color: RGBColor,
) -> impl Iterator<Item = PathElement<(f64, f64)>> + 'a {
    runs.iter().map(move |run| {
        PathElement::new(run.iter().map(|r| (r.0, y(r))).collect::<Vec<_>>(), color.stroke_width(1))
    })
}

pub(crate) fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo - pad, hi + pad)
}

/// Writes errors.png, error_box.png and estimate.png into `out`; returns their names. Nothing is
/// written when the tracker never output an estimate.
pub fn write(out: &Path, samples: &[TrackSample]) -> Result<Vec<&'static str>> {
    let runs = tracked(samples);
    if runs.is_empty() {
        return Ok(Vec::new());
    }
    let rows: Vec<Row> = runs.concat();
    let draw = |name: &str, f: &dyn Fn(&Path) -> Result<()>| {
        f(&out.join(name)).with_context(|| format!("drawing {}", out.join(name).display()))
    };
    draw("errors.png", &|p| errors(p, &rows, &runs))?;
    draw("error_box.png", &|p| error_box(p, &rows))?;
    draw("estimate.png", &|p| estimate(p, &rows, &runs))?;
    Ok(vec!["errors.png", "error_box.png", "estimate.png"])
}

pub(crate) fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("{e:?}")
}

/// Figure 14: estimate − truth per axis over time.
fn errors(path: &Path, rows: &[Row], runs: &[Vec<Row>]) -> Result<()> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let (t0, t1) = range(rows.iter().map(|r| r.0));
    let (lo, hi) = range(rows.iter().flat_map(|r| (0..3).map(move |a| r.1[a] - r.2[a])));
    let mut chart = ChartBuilder::on(&root)
        .caption("Tracking error per axis (camera frame)", ("sans-serif", 28))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(t0..t1, lo..hi)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("sim time (s)")
        .y_desc("estimate − truth (m)")
        .label_style(("sans-serif", 18))
        .draw()
        .map_err(plot_err)?;
    for a in 0..3 {
        chart
            .draw_series(lines(runs, move |r| r.1[a] - r.2[a], COLORS[a]))
            .map_err(plot_err)?
            .label(AXES[a])
            .legend(move |(x, y)| {
                PathElement::new([(x, y), (x + 20, y)], COLORS[a].stroke_width(3))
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

/// Figure 15: the distribution of the error per axis (box: quartiles, whiskers: 1.5 IQR).
fn error_box(path: &Path, rows: &[Row]) -> Result<()> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let quartiles: Vec<Quartiles> = (0..3)
        .map(|a| Quartiles::new(&rows.iter().map(|r| r.1[a] - r.2[a]).collect::<Vec<_>>()))
        .collect();
    let (lo, hi) = range(quartiles.iter().flat_map(|q| q.values()).map(f64::from));
    let mut chart = ChartBuilder::on(&root)
        .caption("Error distribution per axis (camera frame)", ("sans-serif", 28))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(AXES.into_segmented(), lo as f32..hi as f32)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .y_desc("estimate − truth (m)")
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(axis) => axis.to_string(),
            _ => String::new(),
        })
        .label_style(("sans-serif", 20))
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series((0..3).map(|a| {
            Boxplot::new_vertical(SegmentValue::CenterOf(&AXES[a]), &quartiles[a])
                .width(60)
                .style(COLORS[a].stroke_width(2))
        }))
        .map_err(plot_err)?;
    root.present().map_err(plot_err)
}

/// Figure 16: estimate and truth per axis over time, one panel per axis.
fn estimate(path: &Path, rows: &[Row], runs: &[Vec<Row>]) -> Result<()> {
    let root = BitMapBackend::new(path, (SIZE.0, SIZE.1 + 200)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let root =
        root.titled("Estimate and truth (camera frame)", ("sans-serif", 28)).map_err(plot_err)?;
    let (t0, t1) = range(rows.iter().map(|r| r.0));
    for (a, panel) in root.split_evenly((3, 1)).iter().enumerate() {
        let (lo, hi) = range(rows.iter().flat_map(|r| [r.1[a], r.2[a]]));
        let mut chart = ChartBuilder::on(panel)
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(80)
            .build_cartesian_2d(t0..t1, lo..hi)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("sim time (s)")
            .y_desc(format!("{} (m)", AXES[a]))
            .label_style(("sans-serif", 16))
            .draw()
            .map_err(plot_err)?;
        chart
            .draw_series(lines(runs, move |r| r.2[a], BLACK))
            .map_err(plot_err)?
            .label("truth")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(3)));
        chart
            .draw_series(lines(runs, move |r| r.1[a], COLORS[a]))
            .map_err(plot_err)?
            .label("estimate")
            .legend(move |(x, y)| {
                PathElement::new([(x, y), (x + 20, y)], COLORS[a].stroke_width(3))
            });
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .draw()
            .map_err(plot_err)?;
    }
    root.present().map_err(plot_err)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use tracker::fusion::Step;

    #[test]
    fn frames_without_an_estimate_split_the_lines() {
        let at = |t: f64, tracked: bool| TrackSample {
            t,
            step: if tracked { Step::Predicted } else { Step::Searching },
            estimate: tracked.then(|| Point3::new(t, 0.0, 3.0)),
            truth: Point3::new(t, 0.0, 3.0),
            estimate_world: None,
            truth_world: Point3::origin(),
        };
        let samples: Vec<TrackSample> = [false, true, true, false, false, true, false]
            .iter()
            .enumerate()
            .map(|(i, &on)| at(i as f64 * 0.02, on))
            .collect();
        let runs = tracked(&samples);
        assert_eq!(runs.iter().map(Vec::len).collect::<Vec<_>>(), [2, 1]);
        assert_eq!(runs[1][0].0, 0.1);
    }
}
