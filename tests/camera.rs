//! The D435i model against the pinhole model, Intel's depth error formula and its invalid band.
mod common;

use common::{camera_pose, scene};
use nalgebra::{Point3, Vector3};
use sim::camera::{BodyOutline, CameraSpec, D435i, DepthKind, DepthModel};
use tracker::sensors::CameraIntrinsics;

#[test]
fn a_known_point_lands_where_the_intrinsics_say() {
    let dir = tempfile::tempdir().unwrap();
    let spheres = [(2.0, 0.3, 1.2), (3.0, -0.5, 0.7), (1.5, 0.1, 0.9)];
    let extra: String = spheres
        .iter()
        .map(|(x, y, z)| {
            format!(r#"<geom type="sphere" size="0.01" pos="{x} {y} {z}" rgba="1 1 1 1"/>"#)
        })
        .collect();
    let w = scene(dir.path(), &extra);
    let spec = CameraSpec::default();
    let t_cam = camera_pose(&w);
    let mut cam = D435i::new(&w, spec.clone(), 1).unwrap_or_else(|e| panic!("{e}"));
    let f = cam.capture(&w, 0.0, &t_cam).unwrap();
    let k = spec.intrinsics;
    for (x, y, z) in spheres {
        let p_cam = t_cam.inverse() * Point3::new(x, y, z);
        let uv = k.project(&p_cam).unwrap();
        // Centroid of the sphere's pixels: those within 2 cm of its depth.
        let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
        for v in 0..k.height as usize {
            for u in 0..k.width as usize {
                let zt = f.z_true_m[v * k.width as usize + u] as f64;
                if zt > 0.0
                    && (zt - p_cam.z).abs() < 0.02
                    && (u as f64 - uv.x).abs() < 15.0
                    && (v as f64 - uv.y).abs() < 15.0
                {
                    (su, sv, n) = (su + u as f64, sv + v as f64, n + 1.0);
                }
            }
        }
        assert!(n >= 4.0, "sphere at {x},{y},{z}: {n} pixels");
        let (cu, cv) = (su / n, sv / n);
        assert!(
            (cu - uv.x).abs() <= 0.5 && (cv - uv.y).abs() <= 0.5,
            "sphere at ({x},{y},{z}): centroid ({cu:.2}, {cv:.2}), projection ({:.2}, {:.2})",
            uv.x,
            uv.y
        );
    }
}

#[test]
fn a_plane_reads_back_at_its_depth_with_the_predicted_spread_and_band() {
    let dir = tempfile::tempdir().unwrap();
    let spec = CameraSpec {
        depth: DepthModel { model: DepthKind::Noise, edge_dropout: 0.0, ..Default::default() },
        ..Default::default()
    };
    let k: CameraIntrinsics = spec.intrinsics;
    for z in [1.0, 2.0, 4.0] {
        // A wall facing the camera, its face at camera z = `z`.
        let w0 = scene(dir.path(), "");
        let cam_x = camera_pose(&w0).translation.x;
        let w = scene(
            dir.path(),
            &format!(
                r#"<geom type="box" size="0.05 20 20" pos="{} 0 1" rgba="0.8 0.8 0.8 1"/>"#,
                cam_x + z + 0.05
            ),
        );
        let t_cam = camera_pose(&w);
        let mut cam = D435i::new(&w, spec.clone(), 2).unwrap();
        let f = cam.capture(&w, 0.0, &t_cam).unwrap();
        let (wd, hd) = (k.width as usize, k.height as usize);
        let band = spec.depth.invalid_band_px(z).ceil() as usize;
        for v in (0..hd).step_by(7) {
            assert_eq!(
                f.depth.depth_mm[v * wd + band - 1],
                0,
                "column {} at {z} m must be in the invalid band",
                band - 1
            );
            assert!(f.depth.depth_mm[v * wd + band] > 0, "column {band} at {z} m must have data");
        }
        let vals: Vec<f64> = (100..380)
            .flat_map(|v| (200..440).map(move |u| (u, v)))
            .map(|(u, v)| f.depth.depth_mm[v * wd + u] as f64 / 1000.0)
            .collect();
        let n = vals.len() as f64;
        let mean = vals.iter().sum::<f64>() / n;
        let sd = (vals.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        let expected = spec.depth.sigma_m(z);
        assert!(
            (sd - expected).abs() <= 0.2 * expected,
            "σ at {z} m: {sd:.5} m, model {expected:.5} m"
        );
        assert!((mean - z).abs() < 0.002, "mean depth at {z} m: {mean:.5}");
    }
}

#[test]
fn same_seed_gives_bit_identical_images_and_the_drone_box_is_tight() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = scene(
        dir.path(),
        r#"<geom type="box" size="0.05 20 20" pos="6 0 1" rgba="0.6 0.6 0.6 1"/>"#,
    );
    w.set_uav_pose(&Vector3::new(2.5, 0.2, 1.1), 0.4);
    w.data.forward();
    let t_cam = camera_pose(&w);
    let spec = CameraSpec {
        depth: DepthModel { model: DepthKind::Noise, ..Default::default() },
        ..Default::default()
    };
    let shot = |seed| D435i::new(&w, spec.clone(), seed).unwrap().capture(&w, 0.0, &t_cam).unwrap();
    let (a, b, c) = (shot(5), shot(5), shot(6));
    assert_eq!(a.color, b.color);
    assert_eq!(a.depth, b.depth);
    assert_ne!(a.depth, c.depth, "another seed, other depth noise");
    // The drone's pixels (translucent propellers included: those that change when it is gone)
    // lie inside its projected box, which they fill.
    let k = spec.intrinsics;
    let b = BodyOutline::new(&w, w.uav_body()).image_box(&w, &k, &t_cam).expect("drone in view");
    let bx = [b.u0, b.v0, b.u1, b.v1];
    let mut gone = scene(
        dir.path(),
        r#"<geom type="box" size="0.05 20 20" pos="6 0 1" rgba="0.6 0.6 0.6 1"/>"#,
    );
    gone.set_uav_pose(&Vector3::new(-6.0, 2.0, 1.0), 0.0);
    gone.data.forward();
    let empty = D435i::new(&gone, spec.clone(), 5).unwrap().capture(&gone, 0.0, &t_cam).unwrap();
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for v in 0..k.height as usize {
        for u in 0..k.width as usize {
            let i = (v * k.width as usize + u) * 3;
            if a.color.rgb[i..i + 3] != empty.color.rgb[i..i + 3] {
                lo = [lo[0].min(u as f64), lo[1].min(v as f64)];
                hi = [hi[0].max(u as f64), hi[1].max(v as f64)];
            }
        }
    }
    for (i, (p, b)) in
        [(lo[0], bx[0]), (lo[1], bx[1]), (hi[0], bx[2]), (hi[1], bx[3])].into_iter().enumerate()
    {
        assert!((p - b).abs() <= 1.5, "box edge {i}: pixels reach {p}, box {b:.2}");
    }
}
