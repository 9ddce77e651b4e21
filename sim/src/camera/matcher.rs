//! The D435i's matcher on plain arrays of grey levels: census transforms, semi-global matching
//! along four paths, the winner with its uniqueness and texture checks and a sub-pixel parabola,
//! the left–right check and speckle removal. stereo.rs renders the IR pair it matches.
use super::stereo::StereoSpec;

/// The census window is CENSUS × CENSUS pixels (48 comparisons in a u64).
const CENSUS: usize = 7;
const HALF: usize = CENSUS / 2;
/// Above any census cost (48): a disparity that looks outside the right image.
const INVALID: u16 = 64;

/// Census transform (window CENSUS², centre excluded; clamped at the borders) and the window's
/// grey-level standard deviation (the texture measure).
fn census(img: &[f32], w: usize, h: usize) -> (Vec<u64>, Vec<f32>) {
    let mut bits = vec![0u64; w * h];
    let mut texture = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let c = img[y * w + x];
            let (mut b, mut s, mut s2) = (0u64, 0f64, 0f64);
            for dy in 0..CENSUS {
                let yy = (y + dy).saturating_sub(HALF).min(h - 1);
                for dx in 0..CENSUS {
                    let xx = (x + dx).saturating_sub(HALF).min(w - 1);
                    let v = img[yy * w + xx];
                    s += v as f64;
                    s2 += (v * v) as f64;
                    if dx != HALF || dy != HALF {
                        b = (b << 1) | (v < c) as u64;
                    }
                }
            }
            let n = (CENSUS * CENSUS) as f64;
            bits[y * w + x] = b;
            texture[y * w + x] = ((s2 / n - (s / n).powi(2)).max(0.0)).sqrt() as f32;
        }
    }
    (bits, texture)
}

/// Semi-global matching of the left window against the right one (which starts `shift` columns
/// further left in the imager, so right column of left pixel x at disparity d is x + shift − d).
/// Returns the disparity per left pixel, NaN where there is none.
pub(super) fn sgm(
    left: &[f32],
    right: &[f32],
    w: usize,
    wr: usize,
    h: usize,
    shift: usize,
    spec: &StereoSpec,
) -> Vec<f32> {
    let nd = spec.disparities as usize;
    let (cl, tex) = census(left, w, h);
    let (cr, _) = census(right, wr, h);
    let cost = cost_volume(&cl, &cr, w, wr, h, shift, nd);
    let sum = aggregate(&cost, w, h, nd, spec.p1 as u16, spec.p2 as u16);
    let images = Pair { left, right, w, wr, h, shift };
    let (mut disp, best_d) = winners(&images, &cost, &sum, &tex, nd, spec);
    left_right_check(&mut disp, &best_d, &sum, w, h, shift, nd, spec.lr_max_diff_px);
    remove_speckles(&mut disp, w, h, spec.speckle_px as usize);
    disp
}

/// The IR pair as `sgm` takes it.
struct Pair<'a> {
    left: &'a [f32],
    right: &'a [f32],
    w: usize,
    wr: usize,
    h: usize,
    shift: usize,
}

/// Each left pixel's census cost (Hamming distance) at every disparity, `INVALID` where the
/// disparity looks outside the right image.
fn cost_volume(
    cl: &[u64],
    cr: &[u64],
    w: usize,
    wr: usize,
    h: usize,
    shift: usize,
    nd: usize,
) -> Vec<u16> {
    let mut cost = vec![INVALID; w * h * nd];
    for y in 0..h {
        for x in 0..w {
            let base = (y * w + x) * nd;
            for d in 0..nd.min(x + shift + 1) {
                let xr = x + shift - d;
                if xr < wr {
                    cost[base + d] = (cl[y * w + x] ^ cr[y * wr + xr]).count_ones() as u16;
                }
            }
        }
    }
    cost
}

/// The costs aggregated along four paths, each step penalised by `p1` for a one-pixel change of
/// disparity and `p2` for a larger one.
fn aggregate(cost: &[u16], w: usize, h: usize, nd: usize, p1: u16, p2: u16) -> Vec<u32> {
    // Aggregate along four paths: left→right, right→left, top→bottom, bottom→top.
    let mut sum = vec![0u32; w * h * nd];
    let step = |prev: &[u16], c: &[u16], out: &mut [u16]| {
        let m = *prev.iter().min().expect("disparities > 0");
        for d in 0..nd {
            let mut best = prev[d].min(m + p2);
            if d > 0 {
                best = best.min(prev[d - 1] + p1);
            }
            if d + 1 < nd {
                best = best.min(prev[d + 1] + p1);
            }
            out[d] = c[d] + best - m;
        }
    };
    let mut line = vec![0u16; nd];
    let mut next = vec![0u16; nd];
    for y in 0..h {
        for dir in [false, true] {
            let xs: Box<dyn Iterator<Item = usize>> =
                if dir { Box::new((0..w).rev()) } else { Box::new(0..w) };
            for (i, x) in xs.enumerate() {
                let c = &cost[(y * w + x) * nd..][..nd];
                if i == 0 {
                    next.copy_from_slice(c);
                } else {
                    step(&line, c, &mut next);
                }
                std::mem::swap(&mut line, &mut next);
                for (s, l) in sum[(y * w + x) * nd..][..nd].iter_mut().zip(&line) {
                    *s += *l as u32;
                }
            }
        }
    }
    let mut rows = vec![0u16; w * nd];
    let mut fresh = vec![0u16; w * nd];
    for dir in [false, true] {
        let ys: Box<dyn Iterator<Item = usize>> =
            if dir { Box::new((0..h).rev()) } else { Box::new(0..h) };
        for (i, y) in ys.enumerate() {
            for x in 0..w {
                let c = &cost[(y * w + x) * nd..][..nd];
                if i == 0 {
                    fresh[x * nd..][..nd].copy_from_slice(c);
                } else {
                    step(&rows[x * nd..][..nd], c, &mut fresh[x * nd..][..nd]);
                }
            }
            std::mem::swap(&mut rows, &mut fresh);
            for x in 0..w {
                for (s, l) in sum[(y * w + x) * nd..][..nd].iter_mut().zip(&rows[x * nd..][..nd]) {
                    *s += *l as u32;
                }
            }
        }
    }
    sum
}

/// Winner takes all, with the uniqueness and texture checks; sub-pixel from the grey levels.
/// Returns the disparities (NaN: none) and each pixel's integer winner (usize::MAX: none).
fn winners(
    p: &Pair,
    cost: &[u16],
    sum: &[u32],
    tex: &[f32],
    nd: usize,
    spec: &StereoSpec,
) -> (Vec<f32>, Vec<usize>) {
    let Pair { left, right, w, wr, h, shift } = *p;
    let mut disp = vec![f32::NAN; w * h];
    let mut best_d = vec![usize::MAX; w * h];
    for i in 0..w * h {
        let s = &sum[i * nd..][..nd];
        let x = i % w;
        let valid_nd = nd.min(x + shift + 1);
        let (d, &best) =
            s[..valid_nd].iter().enumerate().min_by_key(|(_, v)| **v).expect("disparities > 0");
        let second = s[..valid_nd]
            .iter()
            .enumerate()
            .filter(|(k, _)| k.abs_diff(d) > 1)
            .map(|(_, v)| *v)
            .min()
            .unwrap_or(u32::MAX);
        if (tex[i] as f64) < spec.texture_threshold_dn
            || (second as f64) * (1.0 - spec.uniqueness) <= best as f64
            || cost[i * nd + d] >= INVALID
        {
            continue;
        }
        if let Some(delta) = ssd_parabola(left, right, w, wr, h, x, i / w, x + shift - d) {
            best_d[i] = d;
            disp[i] = (d as f64 + delta) as f32;
        }
    }
    (disp, best_d)
}

/// Left–right check: the right image's own winner, at the matched column, must agree within
/// `max_diff_px`.
#[allow(clippy::too_many_arguments)]
fn left_right_check(
    disp: &mut [f32],
    best_d: &[usize],
    sum: &[u32],
    w: usize,
    h: usize,
    shift: usize,
    nd: usize,
    max_diff_px: f64,
) {
    for i in 0..w * h {
        let d = best_d[i];
        if d == usize::MAX {
            continue;
        }
        let (x, y) = (i % w, i / w);
        let xr = x + shift - d;
        // The right pixel xr's costs at every disparity: left pixel xr − shift + d'.
        let right_best = (0..nd)
            .filter_map(|dd| {
                (xr + dd)
                    .checked_sub(shift)
                    .filter(|&xl| xl < w)
                    .map(|xl| (dd, sum[(y * w + xl) * nd + dd]))
            })
            .min_by_key(|(_, v)| *v)
            .map(|(dd, _)| dd);
        if right_best.is_none_or(|dr| (dr as f64 - d as f64).abs() > max_diff_px) {
            disp[i] = f32::NAN;
        }
    }
}

/// Sub-pixel offset from a parabola through the window's squared differences at the integer
/// match (right column `xr`) and its two neighbours: no interpolation, so no noise-smoothing bias.
#[allow(clippy::too_many_arguments)]
fn ssd_parabola(
    left: &[f32],
    right: &[f32],
    w: usize,
    wr: usize,
    h: usize,
    x: usize,
    y: usize,
    xr: usize,
) -> Option<f64> {
    let ssd = |off: i64| -> Option<f64> {
        let mut sum = 0.0;
        for yy in y.saturating_sub(HALF)..(y + HALF + 1).min(h) {
            for xx in x.saturating_sub(HALF)..(x + HALF + 1).min(w) {
                let ur = xr as i64 + xx as i64 - x as i64 - off;
                if ur < 0 || ur >= wr as i64 {
                    return None;
                }
                let e = left[yy * w + xx] as f64 - right[yy * wr + ur as usize] as f64;
                sum += e * e;
            }
        }
        Some(sum)
    };
    // Disparity d + off: the right column moves left. The census winner may sit a pixel off the
    // squared difference's minimum: step to it first.
    let (mut o, mut a, mut b, mut c) = (0i64, ssd(-1)?, ssd(0)?, ssd(1)?);
    if a < b && a < c {
        (o, a, b, c) = (-1, ssd(-2)?, a, b);
    } else if c < b && c < a {
        (o, a, b, c) = (1, b, c, ssd(2)?);
    }
    let den = a - 2.0 * b + c;
    (den > 0.0 && b <= a && b <= c).then(|| o as f64 + 0.5 * (a - c) / den)
}

/// Clears 4-connected regions (neighbours within 1 px of disparity) smaller than `min_px`.
fn remove_speckles(disp: &mut [f32], w: usize, h: usize, min_px: usize) {
    let mut label = vec![false; w * h];
    let mut stack = Vec::new();
    let mut region = Vec::new();
    for start in 0..w * h {
        if label[start] || disp[start].is_nan() {
            continue;
        }
        label[start] = true;
        stack.push(start);
        region.clear();
        while let Some(i) = stack.pop() {
            region.push(i);
            let (x, y) = (i % w, i / w);
            let around = [
                (x > 0).then(|| i - 1),
                (x + 1 < w).then(|| i + 1),
                (y > 0).then(|| i - w),
                (y + 1 < h).then(|| i + w),
            ];
            for j in around.into_iter().flatten() {
                if !label[j] && !disp[j].is_nan() && (disp[j] - disp[i]).abs() <= 1.0 {
                    label[j] = true;
                    stack.push(j);
                }
            }
        }
        if region.len() < min_px {
            for &i in &region {
                disp[i] = f32::NAN;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hash::{mix, unit};

    /// A random-dot image of `w` × `h` grey levels (seeded).
    fn dots(w: usize, h: usize, seed: u64) -> Vec<f32> {
        (0..w * h).map(|i| (255.0 * unit(mix(seed ^ i as u64))) as f32).collect()
    }

    /// The left image's content seen `d` columns further left: the right imager of a plane at
    /// disparity `d`, for columns of the left image from `d` on.
    fn shifted(left: &[f32], w: usize, h: usize, d: usize) -> Vec<f32> {
        (0..w * h).map(|i| left[(i / w) * w + ((i % w) + d).min(w - 1)]).collect()
    }

    #[test]
    fn a_plane_of_known_disparity_is_matched_at_it_away_from_the_borders() {
        let (w, h, d) = (64, 40, 7);
        let left = dots(w, h, 1);
        let right = shifted(&left, w, h, d);
        let disp = sgm(&left, &right, w, w, h, 0, &StereoSpec::default());
        let interior: Vec<f32> = (8..h - 8)
            .flat_map(|y| (d + 8..w - 8).map(move |x| (x, y)))
            .map(|(x, y)| disp[y * w + x])
            .collect();
        let matched = interior.iter().filter(|v| !v.is_nan()).count();
        assert!(matched * 10 >= interior.len() * 9, "{matched} of {} matched", interior.len());
        let worst = interior
            .iter()
            .filter(|v| !v.is_nan())
            .map(|v| (v - d as f32).abs())
            .fold(0.0, f32::max);
        assert!(worst < 0.5, "a disparity {worst} px off the plane's {d}");
    }

    #[test]
    fn a_surface_without_texture_gives_no_disparity() {
        let (w, h) = (48, 32);
        let flat = vec![120.0; w * h];
        let disp = sgm(&flat, &flat, w, w, h, 0, &StereoSpec::default());
        assert!(disp.iter().all(|v| v.is_nan()), "matched a textureless surface");
    }

    #[test]
    fn speckles_smaller_than_the_limit_are_cleared_and_larger_regions_kept() {
        let (w, h) = (10, 10);
        let mut disp = vec![f32::NAN; w * h];
        for y in 0..5 {
            for x in 0..5 {
                disp[y * w + x] = 3.0; // 25 px
            }
        }
        disp[8 * w + 8] = 9.0; // 1 px
        remove_speckles(&mut disp, w, h, 20);
        assert_eq!(disp[2 * w + 2], 3.0);
        assert!(disp[8 * w + 8].is_nan());
    }
}
