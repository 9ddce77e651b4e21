//! What an error series says about its tracker: size, bias and spread per axis, how slowly the
//! error changes (autocorrelation at a few row lags), whether a latency explains it (a fit on the
//! drone's velocity), whether the position does (an affine fit), how it grows with range and over
//! the room, and the false-lock share. The same numbers for the authors' log and for the replay.
use nalgebra::{Matrix4, Vector3, Vector4};
use serde::Serialize;
use sim::score::percentile;

/// Rows apart at which the autocorrelation is reported.
pub const LAGS_ROWS: [usize; 3] = [1, 10, 30];
/// A row-to-row speed above this is a jump where runs were appended, not flight (m/s).
const MAX_SPEED_MPS: f64 = 5.0;
/// Range bands of `by_range`, m.
const RANGE_BANDS_M: [(f64, f64); 4] = [(0.0, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 12.0)];
/// Bins per axis of `by_position` (equal row counts).
const POSITION_BINS: usize = 4;

/// An error series on a row clock: the drone's true position per row, the estimate's error
/// (estimate − truth, world frame) where there is an estimate, and the range where known.
pub struct Series {
    pub rate_hz: f64,
    pub truth: Vec<Vector3<f64>>,
    pub error: Vec<Option<Vector3<f64>>>,
    pub range: Option<Vec<f64>>,
}

#[derive(Serialize, Debug)]
pub struct Autocorrelation {
    pub lag_rows: usize,
    pub lag_s: f64,
    /// Per axis; null with too few pairs of rows.
    pub xyz: [Option<f64>; 3],
}

/// The error regressed on the drone's velocity with one delay for all axes: e = b − τ v.
#[derive(Serialize, Debug)]
pub struct VelocityFit {
    /// τ, s: positive when the estimate trails the drone.
    pub lag_s: f64,
    /// The share of the error's variance (about its mean) the fit explains.
    pub explained: f64,
    /// The intercept b: the bias with the lag taken out, m.
    pub bias_xyz_m: [f64; 3],
}

/// The error regressed on the drone's position: e = A p + b.
#[derive(Serialize, Debug)]
pub struct PositionFit {
    /// ∂e_i/∂p_j, row i.
    pub slope: [[f64; 3]; 3],
    /// The share of the error's variance (about its mean) the fit explains.
    pub explained: f64,
    /// The 3D RMSE of what the fit leaves, m.
    pub rmse_3d_after_m: f64,
}

#[derive(Serialize, Debug)]
pub struct Bin {
    pub lo: f64,
    pub hi: f64,
    pub rows: usize,
    pub rmse_3d_m: Option<f64>,
}

#[derive(Serialize, Debug)]
pub struct Stats {
    /// Rows on the clock, and those with an estimate.
    pub rows: usize,
    pub locked_rows: usize,
    pub rmse_3d_m: f64,
    pub median_3d_m: f64,
    pub p95_3d_m: f64,
    pub max_3d_m: f64,
    pub rmse_xyz_m: [f64; 3],
    pub bias_xyz_m: [f64; 3],
    pub std_xyz_m: [f64; 3],
    pub median_abs_xyz_m: [f64; 3],
    pub autocorrelation: Vec<Autocorrelation>,
    pub velocity_fit: Option<VelocityFit>,
    pub position_fit: Option<PositionFit>,
    /// Null where the series has no range (the authors' log holds no head pose).
    pub by_range: Option<Vec<Bin>>,
    /// Per axis x, y, z: the 3D RMSE in bins of the drone's coordinate.
    pub by_position: [Vec<Bin>; 3],
    /// Rows whose 3D error exceeds the false-lock distance, of all rows.
    pub false_lock_share: f64,
}

fn rms(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    (n > 0).then(|| (s / n as f64).sqrt())
}

/// The series' statistics; None without a single row with an estimate.
pub fn stats(s: &Series, false_lock_m: f64) -> Option<Stats> {
    let rows: Vec<(usize, Vector3<f64>)> =
        s.error.iter().enumerate().filter_map(|(i, e)| e.map(|e| (i, e))).collect();
    if rows.is_empty() {
        return None;
    }
    let n = rows.len() as f64;
    let norms: Vec<f64> = rows.iter().map(|(_, e)| e.norm()).collect();
    let mean = rows.iter().map(|(_, e)| e).sum::<Vector3<f64>>() / n;
    let axis = |f: &dyn Fn(usize) -> f64| [f(0), f(1), f(2)];
    let std =
        axis(&|k| (rows.iter().map(|(_, e)| (e[k] - mean[k]).powi(2)).sum::<f64>() / n).sqrt());
    Some(Stats {
        rows: s.error.len(),
        locked_rows: rows.len(),
        rmse_3d_m: rms(norms.iter().copied()).unwrap_or(0.0),
        median_3d_m: percentile(&norms, 50.0),
        p95_3d_m: percentile(&norms, 95.0),
        max_3d_m: norms.iter().copied().fold(0.0, f64::max),
        rmse_xyz_m: axis(&|k| rms(rows.iter().map(|(_, e)| e[k])).unwrap_or(0.0)),
        bias_xyz_m: [mean.x, mean.y, mean.z],
        std_xyz_m: std,
        median_abs_xyz_m: axis(&|k| {
            percentile(&rows.iter().map(|(_, e)| e[k].abs()).collect::<Vec<_>>(), 50.0)
        }),
        autocorrelation: LAGS_ROWS
            .iter()
            .map(|&lag| Autocorrelation {
                lag_rows: lag,
                lag_s: lag as f64 / s.rate_hz,
                xyz: std::array::from_fn(|k| autocorrelation(&s.error, k, lag, mean[k])),
            })
            .collect(),
        velocity_fit: velocity_fit(s),
        position_fit: position_fit(s, &rows),
        by_range: s.range.as_ref().map(|range| {
            RANGE_BANDS_M
                .iter()
                .map(|&(lo, hi)| {
                    let e: Vec<f64> = rows
                        .iter()
                        .filter(|(i, _)| lo <= range[*i] && range[*i] < hi)
                        .map(|(_, e)| e.norm())
                        .collect();
                    Bin { lo, hi, rows: e.len(), rmse_3d_m: rms(e.into_iter()) }
                })
                .collect()
        }),
        by_position: std::array::from_fn(|k| by_position(s, &rows, k)),
        false_lock_share: norms.iter().filter(|&&e| e > false_lock_m).count() as f64
            / s.error.len() as f64,
    })
}

/// The axis' autocorrelation `lag` rows apart, over the pairs with both errors, about the
/// series' mean; None with fewer than 10 pairs or no variance.
fn autocorrelation(e: &[Option<Vector3<f64>>], k: usize, lag: usize, mean: f64) -> Option<f64> {
    let (mut num, mut pairs) = (0.0, 0usize);
    for w in e.windows(lag + 1) {
        if let (Some(a), Some(b)) = (w[0], w[lag]) {
            num += (a[k] - mean) * (b[k] - mean);
            pairs += 1;
        }
    }
    let present: Vec<f64> = e.iter().flatten().map(|v| v[k] - mean).collect();
    let var = present.iter().map(|d| d * d).sum::<f64>() / present.len() as f64;
    (pairs >= 10 && var > 0.0).then(|| num / pairs as f64 / var)
}

/// The drone's velocity at row i from its neighbours (central difference), where both exist and
/// neither step is a jump.
fn velocity(s: &Series, i: usize) -> Option<Vector3<f64>> {
    let (a, b) = (s.truth.get(i.checked_sub(1)?)?, s.truth.get(i + 1)?);
    let step = |p: &Vector3<f64>, q: &Vector3<f64>| (q - p).norm() * s.rate_hz;
    let ok = step(a, &s.truth[i]) <= MAX_SPEED_MPS && step(&s.truth[i], b) <= MAX_SPEED_MPS;
    ok.then(|| (b - a) * s.rate_hz / 2.0)
}

fn velocity_fit(s: &Series) -> Option<VelocityFit> {
    let pairs: Vec<(Vector3<f64>, Vector3<f64>)> =
        (0..s.error.len()).filter_map(|i| Some((s.error[i]?, velocity(s, i)?))).collect();
    if pairs.len() < 10 {
        return None;
    }
    let n = pairs.len() as f64;
    let em = pairs.iter().map(|p| p.0).sum::<Vector3<f64>>() / n;
    let vm = pairs.iter().map(|p| p.1).sum::<Vector3<f64>>() / n;
    let (mut ev, mut vv, mut ee) = (0.0, 0.0, 0.0);
    for (e, v) in &pairs {
        let (de, dv) = (e - em, v - vm);
        ev += de.dot(&dv);
        vv += dv.norm_squared();
        ee += de.norm_squared();
    }
    if vv <= 0.0 || ee <= 0.0 {
        return None;
    }
    // e − ē = −τ (v − v̄): least squares over the three axes together.
    let lag_s = -ev / vv;
    let b = em + vm * lag_s;
    Some(VelocityFit { lag_s, explained: (ev * ev / vv) / ee, bias_xyz_m: [b.x, b.y, b.z] })
}

fn position_fit(s: &Series, rows: &[(usize, Vector3<f64>)]) -> Option<PositionFit> {
    if rows.len() < 10 {
        return None;
    }
    let mut ata = Matrix4::<f64>::zeros();
    let mut atb = [Vector4::<f64>::zeros(); 3];
    for (i, e) in rows {
        let p = s.truth[*i];
        let a = Vector4::new(p.x, p.y, p.z, 1.0);
        ata += a * a.transpose();
        for k in 0..3 {
            atb[k] += a * e[k];
        }
    }
    let chol = ata.cholesky()?;
    let coef: [Vector4<f64>; 3] = std::array::from_fn(|k| chol.solve(&atb[k]));
    let n = rows.len() as f64;
    let mean = rows.iter().map(|(_, e)| e).sum::<Vector3<f64>>() / n;
    let (mut res, mut tot) = (0.0, 0.0);
    for (i, e) in rows {
        let p = s.truth[*i];
        let a = Vector4::new(p.x, p.y, p.z, 1.0);
        let fit = Vector3::from_fn(|k, _| coef[k].dot(&a));
        res += (e - fit).norm_squared();
        tot += (e - mean).norm_squared();
    }
    Some(PositionFit {
        slope: std::array::from_fn(|k| [coef[k][0], coef[k][1], coef[k][2]]),
        explained: if tot > 0.0 { 1.0 - res / tot } else { 0.0 },
        rmse_3d_after_m: (res / n).sqrt(),
    })
}

/// The 3D RMSE in bins of equal row counts along the drone's coordinate k.
fn by_position(s: &Series, rows: &[(usize, Vector3<f64>)], k: usize) -> Vec<Bin> {
    let mut sorted: Vec<(f64, f64)> =
        rows.iter().map(|(i, e)| (s.truth[*i][k], e.norm())).collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    sorted
        .chunks(sorted.len().div_ceil(POSITION_BINS))
        .map(|c| Bin {
            lo: c[0].0,
            hi: c[c.len() - 1].0,
            rows: c.len(),
            rmse_3d_m: rms(c.iter().map(|x| x.1)),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Laps of a circle at 30 rows/s, the estimate `lag` rows behind the drone plus `bias`.
    fn lagged(lag: usize, bias: Vector3<f64>) -> Series {
        let rate = 30.0;
        let at = |i: f64| {
            let a = 0.4 * i / rate; // 0.4 rad/s on a 2 m radius: 0.8 m/s
            Vector3::new(2.0 * a.cos(), 2.0 * a.sin(), 1.0 + 0.3 * (0.5 * a).sin())
        };
        let truth: Vec<Vector3<f64>> = (0..3000).map(|i| at(i as f64)).collect();
        let error = (0..3000).map(|i| Some(at(i as f64 - lag as f64) + bias - truth[i])).collect();
        Series { rate_hz: rate, truth, error, range: None }
    }

    #[test]
    fn a_lag_and_a_bias_are_recovered() {
        let bias = Vector3::new(0.05, -0.03, 0.02);
        let st = stats(&lagged(6, bias), 0.5).unwrap();
        let fit = st.velocity_fit.unwrap();
        assert!((fit.lag_s - 0.2).abs() < 0.005, "lag {}", fit.lag_s);
        assert!(fit.explained > 0.99, "explained {}", fit.explained);
        for k in 0..3 {
            assert!((fit.bias_xyz_m[k] - bias[k]).abs() < 0.003, "{:?}", fit.bias_xyz_m);
            assert!((st.bias_xyz_m[k] - bias[k]).abs() < 0.01, "{:?}", st.bias_xyz_m);
        }
        // A lag's error follows the velocity: it changes slowly.
        assert!(st.autocorrelation[0].xyz.iter().all(|r| r.unwrap() > 0.99));
        assert_eq!(st.false_lock_share, 0.0);
    }

    #[test]
    fn white_noise_has_no_memory_and_no_lag() {
        let mut s = lagged(0, Vector3::zeros());
        for (i, e) in s.error.iter_mut().enumerate() {
            let g = |k: u64| sim::hash::gaussian(7 + k, i as u64);
            *e = Some(Vector3::new(g(0), g(1), g(2)) * 0.1);
        }
        let st = stats(&s, 0.5).unwrap();
        for r in st.autocorrelation.iter().flat_map(|a| a.xyz) {
            assert!(r.unwrap().abs() < 0.06, "{r:?}");
        }
        assert!(st.velocity_fit.unwrap().explained < 0.01);
        assert!(st.position_fit.unwrap().explained < 0.01);
        assert!((st.std_xyz_m[0] - 0.1).abs() < 0.005);
    }

    #[test]
    fn an_error_affine_in_position_is_explained_by_it() {
        let mut s = lagged(0, Vector3::zeros());
        for (e, p) in s.error.iter_mut().zip(&s.truth) {
            *e = Some(Vector3::new(0.01, 0.0, 0.83 * p.z - 0.7));
        }
        let fit = stats(&s, 0.5).unwrap().position_fit.unwrap();
        assert!((fit.slope[2][2] - 0.83).abs() < 1e-6 && fit.explained > 0.999999);
    }

    #[test]
    fn rows_without_an_estimate_count_as_unlocked() {
        let mut s = lagged(0, Vector3::new(0.6, 0.0, 0.0));
        for e in s.error.iter_mut().skip(1000) {
            *e = None;
        }
        let st = stats(&s, 0.5).unwrap();
        assert_eq!((st.rows, st.locked_rows), (3000, 1000));
        assert!((st.false_lock_share - 1.0 / 3.0).abs() < 1e-12);
        assert!(
            stats(&Series { error: vec![None; 3], ..lagged(0, Vector3::zeros()) }, 0.5).is_none()
        );
    }
}
