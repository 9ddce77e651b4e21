//! PnP for the camera–LiDAR extrinsic (the paper's eq. 1–5): find T_cam_lidar minimising the
//! reprojection error of LiDAR-frame points against their pixels, by Levenberg–Marquardt over SE(3)
//! from a guess, or from a closed-form DLT when there is none.
use nalgebra::{
    DMatrix, Isometry3, Matrix3, Matrix4, Point3, Rotation3, SMatrix, SVector, Translation3,
    UnitQuaternion, Vector2, Vector3,
};

use crate::sensors::CameraIntrinsics;

/// A LiDAR-frame point and the pixel it is seen at.
#[derive(Clone, Copy, Debug)]
pub struct Correspondence {
    pub p_lidar: Point3<f64>,
    pub uv: Vector2<f64>,
}

/// Pixel residual (projection − observation); a point behind the camera gets a large residual so
/// the solver turns away from it.
pub fn residual(
    k: &CameraIntrinsics,
    t_cam_lidar: &Isometry3<f64>,
    c: &Correspondence,
) -> Vector2<f64> {
    let p = t_cam_lidar * c.p_lidar;
    if p.z <= 1e-6 {
        return Vector2::repeat(1e4);
    }
    Vector2::new(k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy) - c.uv
}

/// Root-mean-square reprojection error in pixels (per point, both axes).
pub fn rmse_px(k: &CameraIntrinsics, t: &Isometry3<f64>, cs: &[Correspondence]) -> f64 {
    (cs.iter().map(|c| residual(k, t, c).norm_squared()).sum::<f64>() / cs.len().max(1) as f64)
        .sqrt()
}

/// The pose moved by a 6-vector (rotation vector, translation), applied on the left.
fn perturb(t: &Isometry3<f64>, d: &SVector<f64, 6>) -> Isometry3<f64> {
    let dr = UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2]));
    Isometry3::from_parts(
        Translation3::from(dr * t.translation.vector + Vector3::new(d[3], d[4], d[5])),
        dr * t.rotation,
    )
}

/// Levenberg–Marquardt on the reprojection error from `initial`; returns the refined pose.
pub fn refine(
    k: &CameraIntrinsics,
    cs: &[Correspondence],
    initial: &Isometry3<f64>,
) -> Isometry3<f64> {
    let cost =
        |t: &Isometry3<f64>| cs.iter().map(|c| residual(k, t, c).norm_squared()).sum::<f64>();
    let mut t = *initial;
    let mut f = cost(&t);
    let mut lambda = 1e-3;
    for _ in 0..100 {
        // Normal equations from a central-difference Jacobian (6 columns: cheap and exact enough).
        let (mut jtj, mut jtr) = (SMatrix::<f64, 6, 6>::zeros(), SVector::<f64, 6>::zeros());
        let h = 1e-7;
        for c in cs {
            let r = residual(k, &t, c);
            let mut j = SMatrix::<f64, 2, 6>::zeros();
            for i in 0..6 {
                let mut d = SVector::<f64, 6>::zeros();
                d[i] = h;
                let (plus, minus) =
                    (residual(k, &perturb(&t, &d), c), residual(k, &perturb(&t, &-d), c));
                j.set_column(i, &((plus - minus) / (2.0 * h)));
            }
            jtj += j.transpose() * j;
            jtr += j.transpose() * r;
        }
        let mut improved = false;
        while lambda < 1e12 {
            let mut a = jtj;
            for i in 0..6 {
                a[(i, i)] += lambda * jtj[(i, i)].max(1e-9);
            }
            let Some(step) = a.cholesky().map(|ch| ch.solve(&-jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = perturb(&t, &step);
            let fc = cost(&candidate);
            if fc < f {
                let converged = step.norm() < 1e-12 || (f - fc) < 1e-15 * f.max(1e-300);
                (t, f, lambda) = (candidate, fc, (lambda / 10.0).max(1e-12));
                improved = !converged;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    t
}

/// Closed-form initialisation: the direct linear transform for [R | t] from six or more
/// non-coplanar points (normalised pixel coordinates, Hartley-normalised 3D points), then the
/// nearest rotation. None when the points are too few or degenerate.
pub fn dlt(k: &CameraIntrinsics, cs: &[Correspondence]) -> Option<Isometry3<f64>> {
    if cs.len() < 6 {
        return None;
    }
    let n = cs.len() as f64;
    let centre = cs.iter().fold(Vector3::zeros(), |a, c| a + c.p_lidar.coords) / n;
    let scale = (cs.iter().map(|c| (c.p_lidar.coords - centre).norm()).sum::<f64>() / n).max(1e-9)
        / 3f64.sqrt();
    let mut a = DMatrix::<f64>::zeros(2 * cs.len(), 12);
    for (i, c) in cs.iter().enumerate() {
        let x = (c.p_lidar.coords - centre) / scale;
        let xh = [x.x, x.y, x.z, 1.0];
        let (u, v) = ((c.uv.x - k.cx) / k.fx, (c.uv.y - k.cy) / k.fy);
        for j in 0..4 {
            a[(2 * i, j)] = xh[j];
            a[(2 * i, 8 + j)] = -u * xh[j];
            a[(2 * i + 1, 4 + j)] = xh[j];
            a[(2 * i + 1, 8 + j)] = -v * xh[j];
        }
    }
    // The null vector of A: the right singular vector of its smallest singular value.
    let svd = (a.transpose() * &a).symmetric_eigen();
    let imin = svd.eigenvalues.imin();
    let p = svd.eigenvectors.column(imin);
    let pn = SMatrix::<f64, 3, 4>::from_row_slice(p.as_slice());
    // Undo the 3D normalisation: P = P' · N.
    let mut norm = Matrix4::identity() / scale;
    norm[(3, 3)] = 1.0;
    norm.fixed_view_mut::<3, 1>(0, 3).copy_from(&(-centre / scale));
    let mut pm = pn * norm;
    // The points must lie in front of the camera.
    let front = cs.iter().filter(|c| (pm.row(2) * c.p_lidar.to_homogeneous())[0] > 0.0).count();
    if 2 * front < cs.len() {
        pm = -pm;
    }
    let m: Matrix3<f64> = pm.fixed_view::<3, 3>(0, 0).into_owned();
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let s = svd.singular_values.mean();
    if s <= 1e-12 {
        return None;
    }
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        return None;
    }
    r = Rotation3::from_matrix_unchecked(r).into_inner();
    let t = pm.column(3) / s;
    Some(Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_matrix(&r)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::CameraIntrinsics;

    fn truth() -> Isometry3<f64> {
        // The authors' extrinsic: LiDAR x forward → camera z, a few cm apart.
        let r = UnitQuaternion::from_matrix(&Matrix3::new(
            0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0,
        ));
        Isometry3::from_parts(Translation3::new(0.029, 0.030, -0.006), r)
    }

    /// Board-like corners at 1–4 m in front of the LiDAR, projected with the true pose.
    fn correspondences(noise_px: f64) -> Vec<Correspondence> {
        let k = CameraIntrinsics::D435I_640X480;
        let mut seed = 7u64;
        let mut gauss = move || {
            // Box–Muller on a small LCG, deterministic and dependency-free.
            let mut u = || {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
            };
            (-2.0 * u().ln()).sqrt() * (std::f64::consts::TAU * u()).cos()
        };
        let mut out = Vec::new();
        for (x, y, z) in [
            (1.5, 0.3, 0.1),
            (2.5, -0.4, 0.3),
            (3.5, 0.6, -0.2),
            (2.0, 0.0, 0.5),
            (4.0, -0.8, 0.0),
            (1.2, -0.2, -0.3),
        ] {
            for (dy, dz) in [(-0.45, -0.35), (0.45, -0.35), (0.45, 0.35), (-0.45, 0.35)] {
                let p = Point3::new(x + 0.2 * dy, y + dy, z + dz);
                let uv = k.project(&(truth() * p)).unwrap();
                out.push(Correspondence {
                    p_lidar: p,
                    uv: uv + Vector2::new(gauss(), gauss()) * noise_px,
                });
            }
        }
        out
    }

    fn errors(t: &Isometry3<f64>) -> (f64, f64) {
        let d = t * truth().inverse();
        (
            d.rotation.angle().to_degrees(),
            (t.translation.vector - truth().translation.vector).norm(),
        )
    }

    fn guess() -> Isometry3<f64> {
        let off = Isometry3::from_parts(
            Translation3::new(0.03, -0.04, 0.02),
            UnitQuaternion::from_euler_angles(0.04, -0.05, 0.03),
        );
        off * truth()
    }

    #[test]
    fn recovers_the_pose_exactly_without_noise() {
        let k = CameraIntrinsics::D435I_640X480;
        let cs = correspondences(0.0);
        let t = refine(&k, &cs, &guess());
        let (r, tr) = errors(&t);
        assert!(r < 1e-6 && tr < 1e-7, "rotation {r}°, translation {tr} m");
        assert!(rmse_px(&k, &t, &cs) < 1e-6);
        let t = dlt(&k, &cs).expect("six boards of corners are enough");
        let (r, tr) = errors(&t);
        assert!(r < 1e-6 && tr < 1e-7, "DLT: rotation {r}°, translation {tr} m");
    }

    #[test]
    fn degrades_gracefully_with_pixel_noise() {
        let k = CameraIntrinsics::D435I_640X480;
        for noise in [0.25, 0.5, 1.0] {
            let cs = correspondences(noise);
            let t = refine(&k, &cs, &guess());
            let (r, tr) = errors(&t);
            // Roughly linear in the noise, and small: 24 points at 1–4 m.
            assert!(
                r < 0.5 * noise && tr < 0.02 * noise,
                "{noise} px: rotation {r}°, translation {tr} m"
            );
            // Per point the residual is 2D: about √2 σ.
            let rmse = rmse_px(&k, &t, &cs);
            assert!(
                (rmse / (2f64.sqrt() * noise) - 1.0).abs() < 0.3,
                "{noise} px noise: residual {rmse} px"
            );
            let from_dlt = refine(&k, &cs, &dlt(&k, &cs).unwrap());
            assert!((errors(&from_dlt).0 - r).abs() < 1e-4, "DLT start reaches the same minimum");
        }
    }

    #[test]
    fn dlt_refuses_too_few_points() {
        let cs = correspondences(0.0);
        assert!(dlt(&CameraIntrinsics::D435I_640X480, &cs[..5]).is_none());
    }
}
