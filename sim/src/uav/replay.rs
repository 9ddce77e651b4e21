//! Replay of a recorded flight: a CSV of positions at a stated row rate, turned into a flyable
//! reference. Recorded logs have outlier rows and jumps where runs were appended, so the rows are
//! median-filtered and split into segments at jumps. Rows further apart than the speed cap allows
//! (dropped log entries) are given the time the cap implies instead of one row period; each
//! segment is then resampled at the row rate, padded with a short hover at both ends,
//! Gaussian-smoothed, and becomes a uniform cubic B-spline (C2) that starts and ends at rest. Segments are joined by minimum-jerk
//! transfers, which (plus a settling time) are left out of the score.
use std::path::Path;

use nalgebra::Vector3;

use super::spline::{Knot, Quintic, Reference};
use crate::error::{Error, Result};

/// How to read and condition a recorded path: the scenario's `[uav.flight]` with
/// `kind = "replay"`.
#[derive(Clone, Debug, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ReplaySpec {
    /// CSV of x,y,z rows in metres, relative to the scenario file (or `data:PATH`).
    pub file: String,
    /// The rate the rows were logged at, Hz.
    pub rate_hz: f64,
    /// Added to every row, m (default [0, 0, 0]).
    #[serde(default)]
    pub offset: [f64; 3],
    /// A row-to-row step longer than this is a discontinuity, not flight, m (default 0.5).
    #[serde(default = "default_jump_m")]
    pub jump_m: f64,
    /// Fastest the replayed drone moves between two rows, m/s (default 1.5).
    #[serde(default = "default_max_speed")]
    pub max_speed_mps: f64,
    /// The Gaussian smoothing's σ, s (default 0.2).
    #[serde(default = "default_smooth_s")]
    pub smooth_s: f64,
    /// The minimum-jerk flight across a discontinuity, m/s (default 1.0).
    #[serde(default = "default_transfer_speed")]
    pub transfer_speed_mps: f64,
    /// Time after a transfer also left out of the score, s (default 1.0).
    #[serde(default = "default_settle_s")]
    pub settle_s: f64,
}

fn default_jump_m() -> f64 {
    0.5
}
fn default_max_speed() -> f64 {
    1.5
}
fn default_smooth_s() -> f64 {
    0.2
}
fn default_transfer_speed() -> f64 {
    1.0
}
fn default_settle_s() -> f64 {
    1.0
}

#[derive(Clone, Debug)]
enum Piece {
    Spline { t0: f64, dt: f64, ctrl: Vec<Vector3<f64>> },
    Transfer(Quintic),
}

impl Piece {
    fn end(&self) -> f64 {
        match self {
            // Padded control points: n + 4 of them give n + 1 spans.
            Piece::Spline { t0, dt, ctrl } => t0 + (ctrl.len() - 3) as f64 * dt,
            Piece::Transfer(q) => q.end(),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Replay {
    pieces: Vec<Piece>,
    excluded: Vec<(f64, f64)>,
    yaw: f64,
    pub rows: usize,
    pub segments: usize,
}

/// Reads `x,y,z` rows (metres; a trailing comma and one header row are accepted).
pub fn read_positions(file: &Path) -> Result<Vec<Vector3<f64>>> {
    let fail = |msg: String| Error::Input { file: file.to_path_buf(), msg };
    let bytes = tracker::file::read_bounded(file, "the recorded path", tracker::file::CSV_LIMIT)
        .map_err(|e| fail(format!("{e} (expected a CSV of x,y,z rows in metres)")))?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(bytes.as_slice());
    let mut rows = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| fail(e.to_string()))?;
        let fields: Vec<&str> = rec.iter().filter(|f| !f.is_empty()).collect();
        let nums: Vec<Option<f64>> =
            fields.iter().map(|f| f.parse::<f64>().ok().filter(|x| x.is_finite())).collect();
        if i == 0 && nums.iter().all(Option::is_none) {
            continue; // header row
        }
        match nums.as_slice() {
            [Some(x), Some(y), Some(z)] => rows.push(Vector3::new(*x, *y, *z)),
            _ => {
                return Err(fail(format!(
                    "line {}: expected 3 numbers `x,y,z` in metres, found `{}`",
                    i + 1,
                    fields.join(",")
                )));
            }
        }
    }
    if rows.len() < 8 {
        return Err(fail(format!("expected at least 8 rows of x,y,z, found {}", rows.len())));
    }
    Ok(rows)
}

/// Median of 5 per axis; the window shrinks symmetrically at the ends so they stay put.
fn median5(rows: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let n = rows.len();
    (0..n)
        .map(|i| {
            let half = 2.min(i).min(n - 1 - i);
            let w = &rows[i - half..=i + half];
            Vector3::from_fn(|k, _| {
                let mut v: Vec<f64> = w.iter().map(|p| p[k]).collect();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            })
        })
        .collect()
}

/// Times each row at one row period, or longer where the step exceeds the speed cap, then
/// resamples the path uniformly at the row period by linear interpolation.
fn retime(rows: &[Vector3<f64>], dt: f64, max_speed: f64) -> Vec<Vector3<f64>> {
    let mut t = vec![0.0];
    for w in rows.windows(2) {
        let last = t[t.len() - 1];
        t.push(last + dt.max((w[1] - w[0]).norm() / max_speed));
    }
    let n = (t[t.len() - 1] / dt).floor() as usize + 1;
    let mut k = 0;
    (0..n)
        .map(|i| {
            let ti = i as f64 * dt;
            while k + 2 < t.len() && t[k + 1] < ti {
                k += 1;
            }
            let u = ((ti - t[k]) / (t[k + 1] - t[k])).clamp(0.0, 1.0);
            rows[k] + (rows[k + 1] - rows[k]) * u
        })
        .collect()
}

/// Gaussian smoothing with the window truncated and renormalised at the ends.
fn gaussian(rows: &[Vector3<f64>], sigma: f64) -> Vec<Vector3<f64>> {
    if sigma < 0.5 {
        return rows.to_vec();
    }
    let half = (3.0 * sigma).ceil() as isize;
    let n = rows.len() as isize;
    (0..n)
        .map(|i| {
            let (mut acc, mut wsum) = (Vector3::zeros(), 0.0);
            for j in (i - half).max(0)..=(i + half).min(n - 1) {
                let w = (-(((j - i) as f64) / sigma).powi(2) / 2.0).exp();
                acc += rows[j as usize] * w;
                wsum += w;
            }
            acc / wsum
        })
        .collect()
}

/// Uniform cubic B-spline span through control points p0..p3 at local parameter u ∈ [0, 1].
fn bspline(p: &[Vector3<f64>], u: f64, dt: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let (u2, u3, m) = (u * u, u * u * u, 1.0 - u);
    let pos = (p[0] * m.powi(3)
        + p[1] * (3.0 * u3 - 6.0 * u2 + 4.0)
        + p[2] * (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0)
        + p[3] * u3)
        / 6.0;
    let vel = (p[0] * (-3.0 * m * m)
        + p[1] * (9.0 * u2 - 12.0 * u)
        + p[2] * (-9.0 * u2 + 6.0 * u + 3.0)
        + p[3] * (3.0 * u2))
        / (6.0 * dt);
    let acc =
        (p[0] * (6.0 * m) + p[1] * (18.0 * u - 12.0) + p[2] * (6.0 - 18.0 * u) + p[3] * (6.0 * u))
            / (6.0 * dt * dt);
    (pos, vel, acc)
}

impl Replay {
    /// The path in `file` (the spec's, resolved), flown at heading `yaw`.
    pub fn load(spec: &ReplaySpec, file: &Path, yaw: f64) -> Result<Replay> {
        let raw = read_positions(file)?;
        Ok(Replay::from_rows(&raw, spec, yaw))
    }

    pub fn from_rows(raw: &[Vector3<f64>], spec: &ReplaySpec, yaw: f64) -> Replay {
        let offset = Vector3::from(spec.offset);
        let rows: Vec<Vector3<f64>> = median5(raw).into_iter().map(|p| p + offset).collect();
        let mut cuts = vec![0];
        cuts.extend((1..rows.len()).filter(|&i| (rows[i] - rows[i - 1]).norm() > spec.jump_m));
        cuts.push(rows.len());
        let dt = 1.0 / spec.rate_hz;
        let sigma = spec.smooth_s * spec.rate_hz;
        let (mut pieces, mut excluded) = (Vec::new(), Vec::new());
        let mut t = 0.0;
        let mut segments = 0;
        for w in cuts.windows(2) {
            let seg = &rows[w[0]..w[1]];
            if seg.len() < 4 {
                continue; // a few stray rows between two jumps are not a flight
            }
            // A hover of 3σ before and after: the smoothing then eases the drone into and out of
            // the recorded motion instead of stopping it within one row.
            let pad = (3.0 * sigma).ceil() as usize;
            let mut held = vec![seg[0]; pad];
            held.extend(retime(seg, dt, spec.max_speed_mps));
            held.extend(vec![seg[seg.len() - 1]; pad]);
            let smooth = gaussian(&held, sigma);
            let (first, last) = (smooth[0], smooth[smooth.len() - 1]);
            if let Some(prev) = pieces.last() {
                let from = match prev {
                    Piece::Spline { ctrl, .. } => ctrl[ctrl.len() - 1],
                    Piece::Transfer(_) => unreachable!("transfers sit between splines"),
                };
                let dur = (1.875 * (first - from).norm() / spec.transfer_speed_mps).max(1.0);
                pieces.push(Piece::Transfer(Quintic::new(
                    t,
                    dur,
                    &Knot::rest(from, yaw),
                    &Knot::rest(first, yaw),
                )));
                excluded.push((t, t + dur + spec.settle_s));
                t += dur;
            }
            let mut ctrl = vec![first, first];
            ctrl.extend_from_slice(&smooth);
            ctrl.extend_from_slice(&[last, last]);
            let piece = Piece::Spline { t0: t, dt, ctrl };
            t = piece.end();
            pieces.push(piece);
            segments += 1;
        }
        Replay { pieces, excluded, yaw, rows: raw.len(), segments }
    }

    pub fn duration(&self) -> f64 {
        self.pieces.last().map_or(0.0, Piece::end)
    }

    pub fn at(&self, t: f64) -> Reference {
        let i = self.pieces.partition_point(|p| p.end() < t).min(self.pieces.len() - 1);
        match &self.pieces[i] {
            Piece::Transfer(q) => q.reference(t),
            Piece::Spline { t0, dt, ctrl } => {
                let spans = ctrl.len() - 3;
                let tau = ((t - t0) / dt).clamp(0.0, spans as f64);
                let k = (tau.floor() as usize).min(spans - 1);
                let (p, v, a) = bspline(&ctrl[k..k + 4], tau - k as f64, *dt);
                if t > self.pieces[i].end() {
                    return Reference::hold(p, self.yaw);
                }
                Reference { p, v, a, yaw: self.yaw, yaw_rate: 0.0 }
            }
        }
    }

    pub fn scored(&self, t: f64) -> bool {
        !self.excluded.iter().any(|&(a, b)| t >= a && t <= b)
    }

    /// Time intervals left out of the score (transfers plus settling).
    pub fn excluded(&self) -> &[(f64, f64)] {
        &self.excluded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> ReplaySpec {
        ReplaySpec {
            file: String::new(),
            rate_hz: 30.0,
            offset: [0.0; 3],
            jump_m: 0.5,
            max_speed_mps: 1.5,
            smooth_s: 0.15,
            transfer_speed_mps: 1.0,
            settle_s: 1.0,
        }
    }

    #[test]
    fn splits_at_jumps_and_excludes_the_transfer() {
        let mut rows: Vec<Vector3<f64>> =
            (0..60).map(|i| Vector3::new(i as f64 * 0.03, 0.0, 1.0)).collect();
        rows.extend((0..60).map(|i| Vector3::new(-1.0, i as f64 * 0.03, 1.0)));
        let r = Replay::from_rows(&rows, &spec(), 0.0);
        assert_eq!(r.segments, 2);
        assert_eq!(r.excluded().len(), 1);
        let (a, b) = r.excluded()[0];
        assert!(!r.scored((a + b) / 2.0) && r.scored(0.5) && r.scored(r.duration()));
        // Starts at rest at the first row; continuous through the transfer.
        assert!((r.at(0.0).p - rows[0]).norm() < 0.01, "starts at {:?}", r.at(0.0).p);
        assert!(r.at(0.0).v.norm() < 1e-9);
        let mut t = 0.0;
        while t < r.duration() {
            assert!((r.at(t + 0.01).p - r.at(t).p).norm() < 0.05, "jump in the reference at {t}");
            t += 0.01;
        }
    }

    #[test]
    fn rows_too_far_apart_for_the_speed_cap_are_slowed_down() {
        // 0.1 m per row at 30 rows/s would be 3 m/s; the cap of 1.5 m/s doubles the time.
        let rows: Vec<Vector3<f64>> =
            (0..60).map(|i| Vector3::new(i as f64 * 0.1, 0.0, 1.0)).collect();
        let r = Replay::from_rows(&rows, &spec(), 0.0);
        assert!((r.at(2.0).v.norm() - 1.5).abs() < 0.05, "speed {}", r.at(2.0).v.norm());
        // The path's time at the cap, plus the 3σ hovers padded at both ends.
        let pad = 2.0 * (3.0_f64 * 0.15 * 30.0).ceil() / 30.0;
        assert!((r.duration() - 5.9 / 1.5 - pad).abs() < 0.1, "duration {}", r.duration());
    }

    #[test]
    fn isolated_outlier_rows_are_removed() {
        let mut rows: Vec<Vector3<f64>> =
            (0..90).map(|i| Vector3::new(i as f64 * 0.02, 0.0, 1.0)).collect();
        rows[40].z += 0.3;
        rows[41].z -= 0.25;
        let r = Replay::from_rows(&rows, &spec(), 0.0);
        let t40 = (40.0 + 2.0) / 30.0;
        assert!(
            (r.at(t40).p.z - 1.0).abs() < 0.01,
            "outliers leak into the reference: {}",
            r.at(t40).p.z
        );
    }
}
