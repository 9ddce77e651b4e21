//! The board's four corners in LiDAR points accumulated while it is still: the points are split
//! into Euclidean clusters, the board is the cluster whose RANSAC plane holds a rectangle of the
//! board's size, each point is moved along its beam onto that plane (the Avia's noise is mostly
//! in range), the four edges are fitted to the outermost points and the corners are their
//! intersections. Sparse sampling puts the outermost points inside the true edge; the board's
//! known size corrects that, symmetrically for opposite edges.
use nalgebra::{Point3, Vector2, Vector3};

use super::image_corners::Line2;
use crate::cluster::euclidean_clusters;

/// A plane n·p = d with unit normal n.
#[derive(Clone, Copy, Debug)]
pub struct Plane {
    pub normal: Vector3<f64>,
    pub d: f64,
}

impl Plane {
    fn distance(&self, p: &Point3<f64>) -> f64 {
        (self.normal.dot(&p.coords) - self.d).abs()
    }

    /// Least squares through points: the normal is the direction of least spread.
    fn fit(pts: &[Point3<f64>]) -> Plane {
        let c = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / pts.len() as f64;
        let cov = pts.iter().fold(nalgebra::Matrix3::zeros(), |a, p| {
            a + (p.coords - c) * (p.coords - c).transpose()
        });
        let eig = cov.symmetric_eigen();
        let normal = eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned();
        Plane { normal, d: normal.dot(&c) }
    }
}

/// RANSAC for the dominant plane, with a fixed sampler so that the same points give the same plane.
fn ransac_plane(pts: &[Point3<f64>], tolerance: f64) -> Option<(Plane, Vec<Point3<f64>>)> {
    if pts.len() < 3 {
        return None;
    }
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut pick = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % pts.len() as u64) as usize
    };
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..300 {
        let (a, b, c) = (pts[pick()], pts[pick()], pts[pick()]);
        let n = (b - a).cross(&(c - a));
        if n.norm() < 1e-9 {
            continue;
        }
        let normal = n.normalize();
        let plane = Plane { normal, d: normal.dot(&a.coords) };
        let count = pts.iter().filter(|p| plane.distance(p) < tolerance).count();
        if best.is_none_or(|(n, _)| count > n) {
            best = Some((count, plane));
        }
    }
    let (_, plane) = best?;
    let inliers: Vec<Point3<f64>> =
        pts.iter().copied().filter(|p| plane.distance(p) < tolerance).collect();
    let refined = Plane::fit(&inliers);
    let inliers = pts.iter().copied().filter(|p| refined.distance(p) < tolerance).collect();
    Some((refined, inliers))
}

/// Convex hull (Andrew's monotone chain), counter-clockwise.
fn hull(mut pts: Vec<Vector2<f64>>) -> Vec<Vector2<f64>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut h: Vec<Vector2<f64>> = Vec::new();
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> =
            if pass == 0 { Box::new(pts.iter()) } else { Box::new(pts.iter().rev()) };
        for p in iter {
            while h.len() >= start + 2 && cross(&h[h.len() - 2], &h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(*p);
        }
        h.pop();
    }
    h
}

/// The minimum-area rectangle around points: its long-side direction and side lengths.
fn min_area_rect(pts: &[Vector2<f64>]) -> Option<(Vector2<f64>, f64, f64)> {
    let h = hull(pts.to_vec());
    let mut best: Option<(f64, Vector2<f64>, f64, f64)> = None;
    for i in 0..h.len() {
        let e = h[(i + 1) % h.len()] - h[i];
        if e.norm() < 1e-12 {
            continue;
        }
        let a = e.normalize();
        let b = Vector2::new(-a.y, a.x);
        let (lo_a, hi_a) = h.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, u), p| {
            (l.min(p.dot(&a)), u.max(p.dot(&a)))
        });
        let (lo_b, hi_b) = h.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, u), p| {
            (l.min(p.dot(&b)), u.max(p.dot(&b)))
        });
        let (la, lb) = (hi_a - lo_a, hi_b - lo_b);
        if best.is_none_or(|(area, ..)| la * lb < area) {
            best = Some(if la >= lb { (la * lb, a, la, lb) } else { (la * lb, b, lb, la) });
        }
    }
    best.map(|(_, a, la, lb)| (a, la, lb))
}

/// The board as found in the points.
#[derive(Clone, Debug)]
pub struct BoardInLidar {
    /// Corners in the LiDAR frame, clockwise as the sensor sees them (like the image's corners).
    pub corners: [Point3<f64>; 4],
    pub plane: Plane,
    pub points: usize,
    /// RMS distance of the points from the plane before the beam projection, metres.
    pub plane_rms_m: f64,
}

/// Finds a `width` × `height` board (metres) in `points` (LiDAR frame), or says why not.
pub fn board_corners(
    points: &[Point3<f64>],
    width: f64,
    height: f64,
) -> Result<BoardInLidar, String> {
    let (long, short) = (width.max(height), width.min(height));
    let clusters = euclidean_clusters(points, 0.05, 50, usize::MAX);
    let mut sizes = Vec::new();
    for c in &clusters {
        let pts: Vec<Point3<f64>> = c.iter().map(|&i| points[i]).collect();
        let Some((plane, inliers)) = ransac_plane(&pts, 0.05) else { continue };
        // Along the beam onto the plane: p' = p · d / (n·p).
        let projected: Vec<Point3<f64>> = inliers
            .iter()
            .filter(|p| plane.normal.dot(&p.coords).abs() > 1e-6)
            .map(|p| p * (plane.d / plane.normal.dot(&p.coords)))
            .collect();
        let e1 = plane
            .normal
            .cross(&if plane.normal.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() })
            .normalize();
        let e2 = plane.normal.cross(&e1);
        let origin = Point3::from(plane.normal * plane.d);
        let flat: Vec<Vector2<f64>> = projected
            .iter()
            .map(|p| Vector2::new((p - origin).dot(&e1), (p - origin).dot(&e2)))
            .collect();
        let Some((axis, la, lb)) = min_area_rect(&flat) else { continue };
        sizes.push(format!("{la:.2}×{lb:.2} m ({} points)", flat.len()));
        if (la / long - 1.0).abs() > 0.15 || (lb / short - 1.0).abs() > 0.15 || flat.len() < 200 {
            continue;
        }
        let corners2 = fit_rectangle(&flat, axis, long, short)?;
        let to3 = |q: Vector2<f64>| origin + e1 * q.x + e2 * q.y;
        let mut corners = corners2.map(to3);
        order_as_seen(&mut corners);
        let plane_rms_m = (inliers.iter().map(|p| plane.distance(p).powi(2)).sum::<f64>()
            / inliers.len() as f64)
            .sqrt();
        return Ok(BoardInLidar { corners, plane, points: flat.len(), plane_rms_m });
    }
    sizes.sort();
    Err(format!(
        "no planar cluster of the board's size ({long:.2}×{short:.2} m ±15 %) among {} clusters{}",
        clusters.len(),
        if sizes.is_empty() {
            String::new()
        } else {
            format!("; planar ones: {}", sizes.join(", "))
        }
    ))
}

/// The rectangle's corners in plane coordinates: each edge fitted to the outermost points along
/// it, then moved outward so opposite edges are the known size apart.
fn fit_rectangle(
    flat: &[Vector2<f64>],
    axis: Vector2<f64>,
    long: f64,
    short: f64,
) -> Result<[Vector2<f64>; 4], String> {
    let (a, b) = (axis, Vector2::new(-axis.y, axis.x));
    let centre = flat.iter().sum::<Vector2<f64>>() / flat.len() as f64;
    let local: Vec<Vector2<f64>> =
        flat.iter().map(|p| Vector2::new((p - centre).dot(&a), (p - centre).dot(&b))).collect();
    // Edges as (outward normal in local coordinates, half the known size across it).
    let edges = [
        (Vector2::new(1.0, 0.0), long / 2.0),
        (Vector2::new(0.0, 1.0), short / 2.0),
        (Vector2::new(-1.0, 0.0), long / 2.0),
        (Vector2::new(0.0, -1.0), short / 2.0),
    ];
    let mut lines = Vec::with_capacity(4);
    for (i, (n, half_across)) in edges.iter().enumerate() {
        let t = Vector2::new(-n.y, n.x);
        let half_along = if i % 2 == 0 { short / 2.0 } else { long / 2.0 };
        // The outermost point in each of 24 bins along the edge, clear of the corners.
        let bins = 24;
        let mut outer: Vec<Option<Vector2<f64>>> = vec![None; bins];
        for p in &local {
            let s = p.dot(&t) / half_along;
            if s.abs() > 0.85 || p.dot(n) < 0.5 * half_across {
                continue;
            }
            let k =
                (((s + 0.85) / 1.7) * bins as f64).floor().clamp(0.0, bins as f64 - 1.0) as usize;
            if outer[k].is_none_or(|q| p.dot(n) > q.dot(n)) {
                outer[k] = Some(*p);
            }
        }
        let pts: Vec<Vector2<f64>> = outer.into_iter().flatten().collect();
        if pts.len() < bins / 2 {
            return Err(format!(
                "board edge {i} has too few boundary points ({} of {bins} bins)",
                pts.len()
            ));
        }
        lines.push(Line2::fit(&pts).ok_or("degenerate board edge")?);
    }
    // Known size: move each pair of opposite edges apart to the board's width/height.
    for i in 0..2 {
        let (n, half) = (edges[i].0, edges[i].1);
        let measured =
            lines[i].distance(&Vector2::zeros()) + lines[i + 2].distance(&Vector2::zeros());
        let shift = (2.0 * half - measured) / 2.0;
        lines[i].point += n * shift;
        lines[i + 2].point -= n * shift;
    }
    let mut corners = [Vector2::zeros(); 4];
    for i in 0..4 {
        let q = lines[i].intersect(&lines[(i + 1) % 4]).ok_or("two board edges are parallel")?;
        corners[i] = centre + a * q.x + b * q.y;
    }
    Ok(corners)
}

/// Clockwise as the sensor sees the board, in a right-handed view frame (x right, y down, z along
/// the view): the same sense as the image's corners.
fn order_as_seen(c: &mut [Point3<f64>; 4]) {
    let z = (c.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / 4.0).normalize();
    let x = z.cross(&if z.z.abs() < 0.9 { Vector3::z() } else { Vector3::x() }).normalize();
    let y = z.cross(&x);
    let v: Vec<Vector2<f64>> =
        c.iter().map(|p| Vector2::new(p.coords.dot(&x), p.coords.dot(&y))).collect();
    let area: f64 = (0..4).map(|i| v[i].x * v[(i + 1) % 4].y - v[(i + 1) % 4].x * v[i].y).sum();
    if area < 0.0 {
        c.swap(1, 3);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};

    /// A board sampled like a scan: directions on a fine jittered grid, range noise along the beam,
    /// and a back wall behind it.
    fn scan(
        centre: Vector3<f64>,
        rot: Rotation3<f64>,
        w: f64,
        h: f64,
    ) -> (Vec<Point3<f64>>, [Point3<f64>; 4]) {
        let n = rot * Vector3::z();
        let (ex, ey) = (rot * Vector3::x(), rot * Vector3::y());
        let mut seed = 11u64;
        let mut u = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / (1u64 << 53) as f64
        };
        let mut pts = Vec::new();
        for i in 0..400 {
            for j in 0..400 {
                // LiDAR frame: x forward; directions within ±25° of it.
                let (yaw, pitch) =
                    ((i as f64 + u()) / 400.0 * 0.9 - 0.45, (j as f64 + u()) / 400.0 * 0.9 - 0.45);
                let dir = Vector3::new(1.0, yaw.tan(), pitch.tan()).normalize();
                let noise = 0.02 * ((u() + u() + u() + u() - 2.0) * 1.7);
                let t = n.dot(&centre) / n.dot(&dir);
                let hit = dir * t;
                let local = hit - centre;
                if t > 0.0 && local.dot(&ex).abs() <= w / 2.0 && local.dot(&ey).abs() <= h / 2.0 {
                    pts.push(Point3::from(dir * (t + noise)));
                } else if dir.x * 6.0 > 0.0 {
                    pts.push(Point3::from(dir * (6.0 / dir.x + noise)));
                }
            }
        }
        let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .map(|(sx, sy)| Point3::from(centre + ex * (sx * w / 2.0) + ey * (sy * h / 2.0)));
        (pts, corners)
    }

    #[test]
    fn finds_a_tilted_board_within_a_centimetre() {
        let rot =
            Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::new(0.3, 1.0, 0.2)), 1.9);
        let (pts, truth) = scan(Vector3::new(2.0, 0.2, 0.1), rot, 0.9, 0.7);
        let board = board_corners(&pts, 0.9, 0.7).unwrap();
        for t in &truth {
            let nearest =
                board.corners.iter().map(|c| (c - t).norm()).fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 0.01,
                "corner {t:?}: nearest found {nearest} m away ({:?})",
                board.corners
            );
        }
        assert!(board.plane_rms_m > 0.005, "range noise is in the points");
    }

    #[test]
    fn says_when_no_board_of_that_size_is_there() {
        let (pts, _) = scan(
            Vector3::new(2.0, 0.0, 0.0),
            Rotation3::from_axis_angle(&Vector3::y_axis(), 1.6),
            0.9,
            0.7,
        );
        let e = board_corners(&pts, 1.5, 1.2).unwrap_err();
        assert!(e.contains("no planar cluster of the board's size"), "{e}");
    }
}
