//! Euclidean clustering of LiDAR points (as PCL's EuclideanClusterExtraction): points closer
//! than the tolerance join one cluster; clusters outside the size limits are dropped.
use nalgebra::Point3;

use crate::voxel::{VoxelMap, floor_i64};

/// Clusters as lists of indices into `points`, in order of their first point. Neighbours are
/// found through a hash grid of tolerance-sized cells, so the cost grows linearly with the points.
pub fn euclidean_clusters(points: &[Point3<f64>], tolerance: f64, min_size: usize, max_size: usize) -> Vec<Vec<usize>> {
    let tol2 = tolerance * tolerance;
    let cell = |p: &Point3<f64>| (floor_i64(p.x / tolerance), floor_i64(p.y / tolerance), floor_i64(p.z / tolerance));
    let mut grid: VoxelMap<(i64, i64, i64), Vec<usize>> = VoxelMap::default();
    for (i, p) in points.iter().enumerate() {
        grid.entry(cell(p)).or_default().push(i);
    }
    let mut seen = vec![false; points.len()];
    let mut clusters = Vec::new();
    for start in 0..points.len() {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        let mut members = vec![start];
        let mut k = 0;
        while k < members.len() {
            let p = points[members[k]];
            let (cx, cy, cz) = cell(&p);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        for &j in grid.get(&(cx + dx, cy + dy, cz + dz)).map_or(&[][..], Vec::as_slice) {
                            if !seen[j] && (points[j] - p).norm_squared() <= tol2 {
                                seen[j] = true;
                                members.push(j);
                            }
                        }
                    }
                }
            }
            k += 1;
        }
        if (min_size..=max_size).contains(&members.len()) {
            clusters.push(members);
        }
    }
    clusters
}

pub fn centroid(points: &[Point3<f64>], members: &[usize]) -> Point3<f64> {
    let sum = members.iter().fold(nalgebra::Vector3::zeros(), |a, &i| a + points[i].coords);
    Point3::from(sum / members.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_by_tolerance_and_drops_by_size() {
        let mut pts: Vec<Point3<f64>> = (0..10).map(|i| Point3::new(0.05 * i as f64, 0.0, 0.0)).collect();
        pts.extend((0..5).map(|i| Point3::new(2.0 + 0.04 * i as f64, 0.0, 0.0)));
        pts.push(Point3::new(5.0, 0.0, 0.0));
        let c = euclidean_clusters(&pts, 0.06, 3, 60);
        assert_eq!(c.len(), 2, "the lone point is too small a cluster");
        assert_eq!((c[0].len(), c[1].len()), (10, 5));
        assert!((centroid(&pts, &c[1]).x - 2.08).abs() < 1e-12);
        assert_eq!(euclidean_clusters(&pts, 0.06, 3, 8).len(), 1, "the 10-point line is too large");
    }
}
