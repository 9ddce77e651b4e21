//! The board's four corners in the colour image: the bright panel is segmented (Otsu threshold,
//! largest connected component), its rough corners come from the component's outline, and each
//! edge is refined to sub-pixel precision from the intensity profile across it; the corners are
//! the intersections of the fitted edge lines.
use nalgebra::Vector2;

use crate::sensors::ColorImage;

struct Gray {
    w: usize,
    h: usize,
    v: Vec<f32>,
}

impl Gray {
    fn of(img: &ColorImage) -> Gray {
        let v = img
            .rgb
            .chunks_exact(3)
            .map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32)
            .collect();
        Gray { w: img.width as usize, h: img.height as usize, v }
    }

    /// Bilinear sample at OpenCV pixel coordinates (pixel centres on integers); None outside.
    fn at(&self, p: Vector2<f64>) -> Option<f64> {
        let (x0, y0) = (p.x.floor(), p.y.floor());
        if x0 < 0.0 || y0 < 0.0 || x0 + 1.0 >= self.w as f64 || y0 + 1.0 >= self.h as f64 {
            return None;
        }
        let (fx, fy) = (p.x - x0, p.y - y0);
        let i = y0 as usize * self.w + x0 as usize;
        let g = |j: usize| self.v[j] as f64;
        Some(
            (g(i) * (1.0 - fx) + g(i + 1) * fx) * (1.0 - fy)
                + (g(i + self.w) * (1.0 - fx) + g(i + self.w + 1) * fx) * fy,
        )
    }
}

/// Otsu's threshold on a 256-bin histogram.
fn otsu(g: &Gray) -> f32 {
    let mut hist = [0f64; 256];
    for &v in &g.v {
        hist[v.clamp(0.0, 255.0) as usize] += 1.0;
    }
    let total = g.v.len() as f64;
    let sum_all: f64 = hist.iter().enumerate().map(|(i, h)| i as f64 * h).sum();
    let (mut w0, mut sum0, mut best, mut best_t) = (0.0, 0.0, -1.0, 128);
    for (t, &h) in hist.iter().enumerate() {
        w0 += h;
        sum0 += t as f64 * h;
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let between = w0 * w1 * (sum0 / w0 - (sum_all - sum0) / w1).powi(2);
        if between > best {
            (best, best_t) = (between, t);
        }
    }
    best_t as f32 + 0.5
}

/// The pixels of the largest 4-connected component above the threshold.
fn largest_component(g: &Gray, threshold: f32) -> Vec<(usize, usize)> {
    let mut label = vec![false; g.v.len()];
    let mut best: Vec<(usize, usize)> = Vec::new();
    for start in 0..g.v.len() {
        if label[start] || g.v[start] <= threshold {
            continue;
        }
        label[start] = true;
        let mut comp = vec![(start % g.w, start / g.w)];
        let mut k = 0;
        while k < comp.len() {
            let (x, y) = comp[k];
            let neighbours =
                [(x.wrapping_sub(1), y), (x + 1, y), (x, y.wrapping_sub(1)), (x, y + 1)];
            for (nx, ny) in neighbours {
                if nx < g.w && ny < g.h {
                    let j = ny * g.w + nx;
                    if !label[j] && g.v[j] > threshold {
                        label[j] = true;
                        comp.push((nx, ny));
                    }
                }
            }
            k += 1;
        }
        if comp.len() > best.len() {
            best = comp;
        }
    }
    best
}

/// Rough quadrilateral corners of a convex blob: the farthest pixel from the centroid, the
/// farthest from that, then the farthest on either side of the diagonal between them.
fn rough_corners(px: &[(usize, usize)]) -> [Vector2<f64>; 4] {
    let pts: Vec<Vector2<f64>> =
        px.iter().map(|&(x, y)| Vector2::new(x as f64, y as f64)).collect();
    let c = pts.iter().sum::<Vector2<f64>>() / pts.len() as f64;
    let far = |from: Vector2<f64>| {
        *pts.iter()
            .max_by(|a, b| (*a - from).norm_squared().total_cmp(&(*b - from).norm_squared()))
            .unwrap()
    };
    let a = far(c);
    let b = far(a);
    let d = (b - a).normalize();
    let side = |p: &Vector2<f64>| d.x * (p.y - a.y) - d.y * (p.x - a.x);
    let p1 = *pts.iter().max_by(|p, q| side(p).total_cmp(&side(q))).unwrap();
    let p2 = *pts.iter().min_by(|p, q| side(p).total_cmp(&side(q))).unwrap();
    [a, p1, b, p2]
}

/// A line through `point` with unit `dir`, fitted by total least squares.
#[derive(Clone, Copy, Debug)]
pub struct Line2 {
    pub point: Vector2<f64>,
    pub dir: Vector2<f64>,
}

impl Line2 {
    pub fn fit(pts: &[Vector2<f64>]) -> Option<Line2> {
        if pts.len() < 2 {
            return None;
        }
        let c = pts.iter().sum::<Vector2<f64>>() / pts.len() as f64;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in pts {
            let d = p - c;
            (sxx, sxy, syy) = (sxx + d.x * d.x, sxy + d.x * d.y, syy + d.y * d.y);
        }
        let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        Some(Line2 { point: c, dir: Vector2::new(angle.cos(), angle.sin()) })
    }

    pub fn distance(&self, p: &Vector2<f64>) -> f64 {
        let d = p - self.point;
        (d.x * self.dir.y - d.y * self.dir.x).abs()
    }

    pub fn intersect(&self, o: &Line2) -> Option<Vector2<f64>> {
        let den = self.dir.x * o.dir.y - self.dir.y * o.dir.x;
        if den.abs() < 1e-9 {
            return None;
        }
        let d = o.point - self.point;
        let s = (d.x * o.dir.y - d.y * o.dir.x) / den;
        Some(self.point + self.dir * s)
    }
}

/// Sub-pixel points on the edge from `a` to `b`: along the normal, where the intensity crosses
/// halfway between the panel's and the background's levels next to it (a global threshold would
/// shift the crossing toward the darker side by a fraction of a pixel).
fn edge_points(
    g: &Gray,
    a: Vector2<f64>,
    b: Vector2<f64>,
    inside: Vector2<f64>,
) -> Vec<Vector2<f64>> {
    let along = (b - a).normalize();
    let mut n = Vector2::new(-along.y, along.x);
    if n.dot(&(inside - a)) < 0.0 {
        n = -n; // n points into the panel
    }
    let len = (b - a).norm();
    let samples = (len / 2.0).clamp(8.0, 200.0) as usize;
    let mut out = Vec::new();
    for i in 0..samples {
        // Stay clear of the corners, where two edges blur together.
        let s = 0.12 + 0.76 * (i as f64 + 0.5) / samples as f64;
        let base = a + (b - a) * s;
        let profile: Option<Vec<f64>> =
            (-24..=24).map(|j| g.at(base + n * (j as f64 * 0.25))).collect();
        let Some(profile) = profile else { continue };
        let (outside, inside) = (
            profile[..8].iter().sum::<f64>() / 8.0,
            profile[profile.len() - 8..].iter().sum::<f64>() / 8.0,
        );
        let mid = 0.5 * (outside + inside);
        let crossing =
            profile.windows(2).position(|w| (w[0] - mid) * (w[1] - mid) <= 0.0 && w[0] != w[1]);
        if let Some(j) = crossing.filter(|_| inside - outside > 10.0) {
            let f = (mid - profile[j]) / (profile[j + 1] - profile[j]);
            out.push(base + n * ((j as f64 + f - 24.0) * 0.25));
        }
    }
    out
}

/// The four corners in image order (clockwise on screen), or why the board was not found.
pub fn board_corners(img: &ColorImage, min_pixels: usize) -> Result<[Vector2<f64>; 4], String> {
    let g = Gray::of(img);
    let threshold = otsu(&g);
    let blob = largest_component(&g, threshold);
    if blob.len() < min_pixels {
        return Err(format!(
            "no bright panel of at least {min_pixels} px in the image (largest: {} px)",
            blob.len()
        ));
    }
    if blob.iter().any(|&(x, y)| x == 0 || y == 0 || x + 1 == g.w || y + 1 == g.h) {
        return Err("the board is not fully visible: it touches the image border".into());
    }
    let rough = rough_corners(&blob);
    let centre = rough.iter().sum::<Vector2<f64>>() / 4.0;
    let mut lines = Vec::with_capacity(4);
    for i in 0..4 {
        let (a, b) = (rough[i], rough[(i + 1) % 4]);
        let pts = edge_points(&g, a, b, centre);
        let first = Line2::fit(&pts)
            .ok_or_else(|| format!("edge {i} of the board has no sub-pixel points"))?;
        let kept: Vec<Vector2<f64>> =
            pts.iter().copied().filter(|p| first.distance(p) < 1.0).collect();
        if kept.len() < pts.len() / 2 || kept.len() < 5 {
            return Err(format!(
                "edge {i} of the board is not straight ({} of {} points on one line)",
                kept.len(),
                pts.len()
            ));
        }
        lines.push(Line2::fit(&kept).unwrap());
    }
    let mut corners = [Vector2::zeros(); 4];
    for i in 0..4 {
        corners[i] = lines[(i + 3) % 4]
            .intersect(&lines[i])
            .ok_or("two board edges are parallel in the image")?;
        if (corners[i] - rough[i]).norm() > 6.0 {
            return Err(format!(
                "corner {i} moved {:.1} px from its outline: not a clean quadrilateral",
                (corners[i] - rough[i]).norm()
            ));
        }
    }
    // Clockwise on screen (v down): positive shoelace area.
    let area: f64 = (0..4)
        .map(|i| corners[i].x * corners[(i + 1) % 4].y - corners[(i + 1) % 4].x * corners[i].y)
        .sum();
    if area < 0.0 {
        corners.swap(1, 3);
    }
    Ok(corners)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bright quadrilateral on a dark background, anti-aliased by 8×8 supersampling.
    fn draw(corners: &[Vector2<f64>; 4], w: u32, h: u32) -> ColorImage {
        let inside = |x: f64, y: f64| {
            (0..4).all(|i| {
                let (a, b) = (corners[i], corners[(i + 1) % 4]);
                (b.x - a.x) * (y - a.y) - (b.y - a.y) * (x - a.x) >= 0.0
            })
        };
        let mut rgb = Vec::with_capacity((w * h * 3) as usize);
        for v in 0..h {
            for u in 0..w {
                let mut c = 0.0;
                for sy in 0..8 {
                    for sx in 0..8 {
                        c += inside(
                            u as f64 - 0.5 + (sx as f64 + 0.5) / 8.0,
                            v as f64 - 0.5 + (sy as f64 + 0.5) / 8.0,
                        ) as u8 as f64;
                    }
                }
                let level = (30.0 + 200.0 * c / 64.0) as u8;
                rgb.extend([level; 3]);
            }
        }
        ColorImage { stamp_s: 0.0, width: w, height: h, rgb }
    }

    #[test]
    fn finds_a_tilted_quadrilateral_to_a_tenth_of_a_pixel() {
        let truth = [
            Vector2::new(200.3, 120.7),
            Vector2::new(420.6, 140.2),
            Vector2::new(400.1, 330.9),
            Vector2::new(190.4, 300.5),
        ];
        let found = board_corners(&draw(&truth, 640, 480), 500).unwrap();
        for (f, t) in found.iter().zip(&truth) {
            assert!((f - t).norm() < 0.1, "corner {f:?} vs {t:?}");
        }
    }

    #[test]
    fn reports_a_board_cut_by_the_border() {
        let cut = [
            Vector2::new(-20.0, 100.0),
            Vector2::new(200.0, 110.0),
            Vector2::new(190.0, 300.0),
            Vector2::new(-30.0, 290.0),
        ];
        let e = board_corners(&draw(&cut, 640, 480), 500).unwrap_err();
        assert!(e.contains("not fully visible"), "{e}");
        let dark = ColorImage { stamp_s: 0.0, width: 64, height: 48, rgb: vec![20; 64 * 48 * 3] };
        assert!(board_corners(&dark, 500).unwrap_err().contains("no bright panel"));
    }
}
