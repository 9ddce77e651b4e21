//! Euclidean clustering of LiDAR points (as PCL's EuclideanClusterExtraction): points closer
//! than the tolerance join one cluster; clusters outside the size limits are dropped.
use nalgebra::Point3;

use crate::voxel::{VoxelMap, floor_i64};

/// Clusters as lists of indices into `points`, in order of their first point. Neighbours are
/// found through a grid of tolerance-sized cells, so the cost grows linearly with the points.
pub fn euclidean_clusters(
    points: &[Point3<f64>],
    tolerance: f64,
    min_size: usize,
    max_size: usize,
) -> Vec<Vec<usize>> {
    let tol2 = tolerance * tolerance;
    let grid = Grid::new(points, tolerance);
    let mut seen = vec![false; points.len()];
    let (mut clusters, mut members) = (Vec::new(), Vec::new());
    for start in 0..points.len() {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        members.clear();
        members.push(start);
        let mut k = 0;
        while k < members.len() {
            let p = points[members[k]];
            let (cx, cy, cz) = grid.cells[members[k]];
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for &j in grid.column((cx + dx, cy + dy, cz)) {
                        let j = j as usize;
                        if !seen[j] && (points[j] - p).norm_squared() <= tol2 {
                            seen[j] = true;
                            members.push(j);
                        }
                    }
                }
            }
            k += 1;
        }
        if (min_size..=max_size).contains(&members.len()) {
            clusters.push(members.clone());
        }
    }
    clusters
}

type Cell = (i64, i64, i64);

/// The points by cell: each occupied cell's run of indices, ascending, in `order`. Where the
/// points' bounds are small (the tracker's search sphere) the runs are found through a dense
/// array of columns (x, y), whose points are in order of their cell's z: a neighbour column's
/// three cells are then one slice of it, found by bisection (hashing the 27 cells round each
/// point was most of the clustering's time, and a dense array of every cell in the sphere was
/// mostly empty cells to clear and sum). Otherwise (a calibration board's whole scene) in a hash
/// map of cells.
struct Grid {
    cells: Vec<Cell>,
    order: Vec<u32>,
    runs: Runs,
}

enum Runs {
    /// The runs of the columns from `min` (a column of margin round the points) over `dims`,
    /// and the z of each point in `order`.
    Dense {
        min: (i64, i64),
        dims: (i64, i64),
        runs: Vec<(u32, u32)>,
        z: Vec<i64>,
    },
    Sparse(VoxelMap<Cell, (u32, u32)>),
}

/// The most columns a dense grid may have: a floor, and this many per point.
const DENSE_COLUMNS: i64 = 1024;
const DENSE_COLUMNS_PER_POINT: i64 = 16;

/// The place of cell `c`'s column (x, y) in a dense grid from `min` over `dims`.
fn dense_index(min: &(i64, i64), dims: &(i64, i64), c: &Cell) -> usize {
    ((c.0 - min.0) * dims.1 + (c.1 - min.1)) as usize
}

impl Grid {
    fn new(points: &[Point3<f64>], tolerance: f64) -> Self {
        let cells: Vec<Cell> = points
            .iter()
            .map(|p| {
                (floor_i64(p.x / tolerance), floor_i64(p.y / tolerance), floor_i64(p.z / tolerance))
            })
            .collect();
        let (lo, hi) = cells.iter().fold(
            ((i64::MAX, i64::MAX, i64::MAX), (i64::MIN, i64::MIN, i64::MIN)),
            |(lo, hi), c| {
                (
                    (lo.0.min(c.0), lo.1.min(c.1), lo.2.min(c.2)),
                    (hi.0.max(c.0), hi.1.max(c.1), hi.2.max(c.2)),
                )
            },
        );
        // Far-off cells (a saturated ⌊∞⌋) would overflow the dense grid's arithmetic.
        let bounded = !cells.is_empty()
            && [lo.0, lo.1, lo.2, hi.0, hi.1, hi.2].iter().all(|v| v.abs() < 1 << 40);
        let dims = (hi.0 - lo.0 + 3, hi.1 - lo.1 + 3);
        let area = dims.0.saturating_mul(dims.1);
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        let runs =
            if bounded && area <= DENSE_COLUMNS + DENSE_COLUMNS_PER_POINT * points.len() as i64 {
                let min = (lo.0 - 1, lo.1 - 1);
                let at = |c: &Cell| dense_index(&min, &dims, c);
                // A counting sort by column, stable so that each column stays ascending: the counts,
                // then each run's start, then each point placed at its run's end; then each column
                // sorted by z, stably.
                let mut runs = vec![(0u32, 0u32); area as usize];
                for c in &cells {
                    runs[at(c)].0 += 1;
                }
                let mut next = 0;
                for r in runs.iter_mut() {
                    let count = r.0;
                    *r = (next, next);
                    next += count;
                }
                for (i, c) in cells.iter().enumerate() {
                    let r = &mut runs[at(c)];
                    order[r.1 as usize] = i as u32;
                    r.1 += 1;
                }
                for r in runs.iter().filter(|r| r.1 - r.0 > 1) {
                    order[r.0 as usize..r.1 as usize].sort_by_key(|&i| cells[i as usize].2);
                }
                let z = order.iter().map(|&i| cells[i as usize].2).collect();
                Runs::Dense { min, dims, runs, z }
            } else {
                order.sort_by_key(|&i| cells[i as usize]);
                let mut runs = VoxelMap::default();
                let mut s = 0;
                while s < order.len() {
                    let c = cells[order[s] as usize];
                    let e = s + order[s..].iter().take_while(|&&i| cells[i as usize] == c).count();
                    runs.insert(c, (s as u32, e as u32));
                    s = e;
                }
                Runs::Sparse(runs)
            };
        Grid { cells, order, runs }
    }

    /// The indices of the points in the cells `c` − z, `c` and `c` + z (a point's or its
    /// neighbours' column), cell after cell, each ascending: in either layout the three cells'
    /// points lie next to each other in `order`.
    fn column(&self, c: Cell) -> &[u32] {
        let (s, e) = match &self.runs {
            Runs::Dense { min, dims, runs, z } => {
                let (s, e) = runs[dense_index(min, dims, &c)];
                let column = &z[s as usize..e as usize];
                (
                    s + column.partition_point(|&z| z < c.2 - 1) as u32,
                    s + column.partition_point(|&z| z <= c.2 + 1) as u32,
                )
            }
            Runs::Sparse(runs) => {
                let cells =
                    [(c.0, c.1, c.2 - 1), c, (c.0, c.1, c.2 + 1)].map(|c| runs.get(&c).copied());
                let mut found = cells.iter().flatten();
                match (found.next(), found.next_back()) {
                    (Some(first), last) => (first.0, last.unwrap_or(first).1),
                    (None, _) => (0, 0),
                }
            }
        };
        &self.order[s as usize..e as usize]
    }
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
        let mut pts: Vec<Point3<f64>> =
            (0..10).map(|i| Point3::new(0.05 * i as f64, 0.0, 0.0)).collect();
        pts.extend((0..5).map(|i| Point3::new(2.0 + 0.04 * i as f64, 0.0, 0.0)));
        pts.push(Point3::new(5.0, 0.0, 0.0));
        let c = euclidean_clusters(&pts, 0.06, 3, 60);
        assert_eq!(c.len(), 2, "the lone point is too small a cluster");
        assert_eq!((c[0].len(), c[1].len()), (10, 5));
        assert!((centroid(&pts, &c[1]).x - 2.08).abs() < 1e-12);
        assert_eq!(euclidean_clusters(&pts, 0.06, 3, 8).len(), 1, "the 10-point line is too large");
    }

    /// Every point within the tolerance of a member joins, whichever grid finds the neighbours.
    #[test]
    fn both_grids_find_the_clusters_a_brute_force_search_finds() {
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let blob: Vec<Point3<f64>> =
            (0..300).map(|_| Point3::new(next() * 0.6, next() * 0.6 - 3.0, next() * 0.3)).collect();
        let brute = |pts: &[Point3<f64>]| {
            let mut seen = vec![false; pts.len()];
            let mut out = Vec::new();
            for s in 0..pts.len() {
                if seen[s] {
                    continue;
                }
                seen[s] = true;
                let mut m = vec![s];
                let mut k = 0;
                while k < m.len() {
                    for j in 0..pts.len() {
                        if !seen[j] && (pts[j] - pts[m[k]]).norm_squared() <= 0.05 * 0.05 {
                            seen[j] = true;
                            m.push(j);
                        }
                    }
                    k += 1;
                }
                m.sort();
                out.push(m);
            }
            out
        };
        // The blob alone fits a dense grid; one far return makes the grid sparse.
        for far in [None, Some(Point3::new(900.0, -40.0, 7.0))] {
            let mut pts = blob.clone();
            pts.extend(far);
            let mut found = euclidean_clusters(&pts, 0.05, 1, usize::MAX);
            found.iter_mut().for_each(|c| c.sort());
            assert_eq!(found, brute(&pts), "far return: {far:?}");
            assert!(
                found.len() > 3 && found.iter().any(|c| c.len() > 10),
                "{} clusters",
                found.len()
            );
        }
    }
}
