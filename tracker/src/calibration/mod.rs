//! Camera–LiDAR extrinsic calibration with a planar board (the paper's §4.1): the board's corners
//! found in the image and in accumulated LiDAR points, matched pose by pose, and T_cam_lidar
//! solved by PnP. Poses whose residual stands out are rejected and the solve repeated.
pub mod image_corners;
pub mod lidar_corners;
pub mod pnp;

use nalgebra::{Isometry3, Point3, Vector2};

use crate::sensors::CameraIntrinsics;
use pnp::Correspondence;

/// One held pose of the board as both sensors saw it.
#[derive(Clone, Debug)]
pub struct BoardView {
    /// Image corners, clockwise on screen.
    pub image: [Vector2<f64>; 4],
    /// LiDAR corners, clockwise as the sensor sees them; which one comes first is not known.
    pub lidar: [Point3<f64>; 4],
}

impl BoardView {
    /// The correspondences with the LiDAR corners shifted cyclically by `shift`.
    fn pairs(&self, shift: usize) -> impl Iterator<Item = Correspondence> + '_ {
        (0..4).map(move |i| Correspondence {
            p_lidar: self.lidar[(i + shift) % 4],
            uv: self.image[i],
        })
    }

    /// The cyclic shift that best matches the image under `t`, and its RMS residual.
    fn best_shift(&self, k: &CameraIntrinsics, t: &Isometry3<f64>) -> (usize, f64) {
        (0..4)
            .map(|s| (s, pnp::rmse_px(k, t, &self.pairs(s).collect::<Vec<_>>())))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap()
    }
}

#[derive(Clone, Debug)]
pub struct Solution {
    pub t_cam_lidar: Isometry3<f64>,
    /// RMS reprojection error over the poses used, pixels.
    pub rmse_px: f64,
    /// Per view given: Ok(its RMS residual) when used, Err(why) when rejected.
    pub per_view: Vec<Result<f64, String>>,
}

/// A view is an outlier when its residual exceeds this many times the median, and this floor.
const OUTLIER_RATIO: f64 = 3.0;
const OUTLIER_FLOOR_PX: f64 = 1.5;

/// Solves T_cam_lidar from the views: from `guess` (CAD-like) when given, else from a DLT over
/// the first two views' corner matchings. None when fewer than two views remain.
pub fn solve(
    k: &CameraIntrinsics,
    views: &[BoardView],
    guess: Option<&Isometry3<f64>>,
) -> Option<Solution> {
    let mut used: Vec<bool> = vec![true; views.len()];
    let mut per_view: Vec<Result<f64, String>> = vec![Ok(0.0); views.len()];
    let mut t = match guess {
        Some(g) => *g,
        None => closed_form(k, views)?,
    };
    loop {
        let active: Vec<usize> = (0..views.len()).filter(|&i| used[i]).collect();
        if active.len() < 2 {
            return None;
        }
        // Match corners under the current pose, then refine on all active views.
        let shifts: Vec<usize> = views.iter().map(|v| v.best_shift(k, &t).0).collect();
        let cs: Vec<Correspondence> =
            active.iter().flat_map(|&i| views[i].pairs(shifts[i])).collect();
        t = pnp::refine(k, &cs, &t);
        let res: Vec<(usize, f64)> = active
            .iter()
            .map(|&i| (i, pnp::rmse_px(k, &t, &views[i].pairs(shifts[i]).collect::<Vec<_>>())))
            .collect();
        let mut sorted: Vec<f64> = res.iter().map(|r| r.1).collect();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let limit = (OUTLIER_RATIO * median).max(OUTLIER_FLOOR_PX);
        // Least squares spreads one bad view's error over all: judge each view by its residual
        // under the pose solved without it.
        let held_out = |i: usize| {
            let others: Vec<Correspondence> = active
                .iter()
                .filter(|&&j| j != i)
                .flat_map(|&j| views[j].pairs(shifts[j]))
                .collect();
            pnp::rmse_px(
                k,
                &pnp::refine(k, &others, &t),
                &views[i].pairs(shifts[i]).collect::<Vec<_>>(),
            )
        };
        if active.len() > 2 {
            let (worst, r) = active
                .iter()
                .map(|&i| (i, held_out(i)))
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            if r > limit {
                used[worst] = false;
                per_view[worst] = Err(format!(
                    "reprojection residual {r:.2} px when solved without it, over {limit:.2} px ({OUTLIER_RATIO}× the median {median:.2} px, at least {OUTLIER_FLOOR_PX} px)"
                ));
                continue;
            }
        }
        for (i, r) in res {
            per_view[i] = Ok(r);
        }
        return Some(Solution { t_cam_lidar: t, rmse_px: pnp::rmse_px(k, &t, &cs), per_view });
    }
}

/// No guess: try every corner matching of the first two views (16), solve each by DLT, match the
/// other views under it, and keep the one with the least residual.
fn closed_form(k: &CameraIntrinsics, views: &[BoardView]) -> Option<Isometry3<f64>> {
    if views.len() < 2 {
        return None;
    }
    let mut best: Option<(f64, Isometry3<f64>)> = None;
    for s0 in 0..4 {
        for s1 in 0..4 {
            let cs: Vec<Correspondence> = views[0].pairs(s0).chain(views[1].pairs(s1)).collect();
            let Some(t) = pnp::dlt(k, &cs) else { continue };
            let cost: f64 = views.iter().map(|v| v.best_shift(k, &t).1).sum();
            if best.is_none_or(|(c, _)| cost < c) {
                best = Some((cost, t));
            }
        }
    }
    let (_, t) = best?;
    let all: Vec<Correspondence> =
        views.iter().flat_map(|v| v.pairs(v.best_shift(k, &t).0)).collect();
    Some(pnp::dlt(k, &all).unwrap_or(t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Translation3, UnitQuaternion, Vector3};

    fn truth() -> Isometry3<f64> {
        let r = UnitQuaternion::from_matrix(&Matrix3::new(
            0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0,
        ));
        Isometry3::from_parts(Translation3::new(0.029, 0.030, -0.006), r)
    }

    /// Board views at several poses, the LiDAR corners starting at a different corner each time.
    fn views() -> Vec<BoardView> {
        let k = CameraIntrinsics::D435I_640X480;
        let mut out = Vec::new();
        for (n, (x, y, z, yaw)) in [
            (1.5, 0.3, 0.1, 0.2f64),
            (2.5, -0.4, 0.3, -0.3),
            (3.5, 0.6, -0.2, 0.4),
            (2.0, 0.0, 0.5, 0.0),
            (3.0, -0.5, 0.0, -0.2),
            (1.8, 0.2, -0.3, 0.3),
        ]
        .into_iter()
        .enumerate()
        {
            let centre = Vector3::new(x, y, z);
            let (across, up) = (Vector3::new(yaw.sin(), yaw.cos(), 0.0), Vector3::z());
            // Clockwise as the sensor sees it: from top-left (+y, +z) to top-right to bottom-right.
            let c = [(0.45, 0.35), (-0.45, 0.35), (-0.45, -0.35), (0.45, -0.35)]
                .map(|(a, b)| Point3::from(centre + across * a + up * b));
            let image = c.map(|p| k.project(&(truth() * p)).unwrap());
            let lidar = [c[n % 4], c[(n + 1) % 4], c[(n + 2) % 4], c[(n + 3) % 4]];
            out.push(BoardView { image, lidar });
        }
        out
    }

    #[test]
    fn solves_from_a_guess_and_without_one() {
        let k = CameraIntrinsics::D435I_640X480;
        let guess = Isometry3::from_parts(
            Translation3::new(0.03, -0.02, 0.04),
            UnitQuaternion::from_euler_angles(0.05, -0.03, 0.04),
        ) * truth();
        for g in [Some(&guess), None] {
            let s = solve(&k, &views(), g).unwrap();
            let d = s.t_cam_lidar * truth().inverse();
            assert!(
                d.rotation.angle() < 1e-6 && d.translation.vector.norm() < 1e-6,
                "guess {}: {d:?}",
                g.is_some()
            );
            assert!(s.per_view.iter().all(|r| r.as_ref().is_ok_and(|e| *e < 1e-4)));
        }
    }

    #[test]
    fn rejects_a_view_whose_corners_are_wrong() {
        let k = CameraIntrinsics::D435I_640X480;
        let mut v = views();
        for c in &mut v[2].lidar {
            c.z += 0.1;
        }
        let s = solve(&k, &v, None).unwrap();
        assert!(
            s.per_view[2].as_ref().is_err_and(|e| e.contains("reprojection residual")),
            "{:?}",
            s.per_view
        );
        let d = s.t_cam_lidar * truth().inverse();
        assert!(d.rotation.angle() < 1e-6 && d.translation.vector.norm() < 1e-6);
    }
}
