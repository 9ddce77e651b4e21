//! The D435i's active-stereo depth on analytic scenes: Intel's error law on a flat wall, thin parts,
//! depth edges, and a dark textureless wall without the emitter.
mod common;

use common::{camera_pose, scene};
use sim::camera::{CameraSpec, D435i, DepthKind, DepthModel, StereoSpec};
use sim::world::World;

fn stereo() -> CameraSpec {
    CameraSpec {
        depth: DepthModel { model: DepthKind::Stereo, ..Default::default() },
        ..Default::default()
    }
}

/// The whole frame's stereo depth, m (0: no data), and the true camera z.
fn stereo_depth(w: &World, spec: &CameraSpec, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut cam = D435i::new(w, spec.clone(), seed).unwrap_or_else(|e| panic!("{e}"));
    let t_cam = camera_pose(w);
    let out = cam.stereo_snapshot(w, 0.0, &t_cam).unwrap_or_else(|e| panic!("{e}"));
    let truth = cam.capture_deferred(w, 0.0, &t_cam, None).unwrap().1;
    (
        out.depth.depth_mm.iter().map(|&d| d as f64 / 1000.0).collect(),
        truth.iter().map(|&z| z as f64).collect(),
    )
}

/// A wall facing the camera, its face at camera z = `z`, of colour `rgba`.
fn wall(dir: &std::path::Path, z: f64, rgba: &str, extra: &str) -> World {
    let cam_x = camera_pose(&scene(dir, "")).translation.x;
    scene(
        dir,
        &format!(
            r#"<geom type="box" size="0.05 20 20" pos="{} 0 1" rgba="{rgba}"/>{extra}"#,
            cam_x + z + 0.05
        ),
    )
}

/// The wall's depth statistics in the image centre: valid fraction, mean, σ.
fn wall_stats(depth: &[f64], width: usize) -> (f64, f64, f64) {
    let vals: Vec<f64> = (140..340)
        .flat_map(|v| (220..420).map(move |u| (u, v)))
        .map(|(u, v)| depth[v * width + u])
        .collect();
    let ok: Vec<f64> = vals.iter().copied().filter(|&z| z > 0.0).collect();
    let n = ok.len() as f64;
    let mean = ok.iter().sum::<f64>() / n;
    (n / vals.len() as f64, mean, (ok.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / n).sqrt())
}

#[test]
fn a_flat_walls_depth_spreads_as_intels_formula_says() {
    let dir = tempfile::tempdir().unwrap();
    let spec = stereo();
    let mut failures = Vec::new();
    for z in [1.0, 2.0, 4.0] {
        let w = wall(dir.path(), z, "0.7 0.7 0.7 1", "");
        let (valid, mean, sd) =
            wall_stats(&stereo_depth(&w, &spec, 3).0, spec.intrinsics.width as usize);
        let expected = spec.depth.sigma_m(z);
        eprintln!(
            "wall at {z} m: valid {valid:.3}, mean {mean:.4}, σ {sd:.5} (Intel {expected:.5}, ratio {:.2})",
            sd / expected
        );
        if valid < 0.9 {
            failures.push(format!("wall at {z} m: only {valid:.2} of the pixels have depth"));
        }
        if (mean - z).abs() > 3.0 * expected {
            failures.push(format!("wall at {z} m read at {mean:.4} m"));
        }
        if (sd - expected).abs() > 0.25 * expected {
            failures.push(format!("σ at {z} m: {sd:.5} m, Intel's formula {expected:.5} m"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn a_rod_thinner_than_the_matching_window_reads_as_background_or_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let spec = stereo();
    // A 1 cm rod 1.5 m out (2.6 IR pixels wide; the census window is 7) before a wall at 3 m.
    let cam_x = camera_pose(&scene(dir.path(), "")).translation.x;
    let rod = format!(
        r#"<geom type="cylinder" size="0.005 1.5" pos="{} 0 1" rgba="0.7 0.7 0.7 1"/>"#,
        cam_x + 1.5
    );
    let w = wall(dir.path(), 3.0, "0.7 0.7 0.7 1", &rod);
    let (depth, truth) = stereo_depth(&w, &spec, 4);
    let on_rod: Vec<usize> = (0..truth.len()).filter(|&i| (truth[i] - 1.5).abs() < 0.05).collect();
    assert!(on_rod.len() > 300, "{} rod pixels", on_rod.len());
    let at_rod_depth = on_rod.iter().filter(|&&i| (depth[i] - 1.5).abs() < 0.15).count() as f64
        / on_rod.len() as f64;
    assert!(at_rod_depth < 0.15, "{:.2} of the rod's pixels read at its depth", at_rod_depth);
}

#[test]
fn a_depth_edge_loses_about_half_the_window_and_never_grows_the_background() {
    let dir = tempfile::tempdir().unwrap();
    let spec = stereo();
    // A board 1.5 m out whose edge runs down the image centre (it covers the left half), a wall at
    // 3 m. Its right edge: the background beside it is seen by both imagers (beside its left edge
    // it is hidden from the right imager, and the left–right check leaves a hole as wide as the
    // disparities' difference).
    let cam_x = camera_pose(&scene(dir.path(), "")).translation.x;
    let board = format!(
        r#"<geom type="box" size="0.01 2 2" pos="{} 2 1" rgba="0.7 0.7 0.7 1"/>"#,
        cam_x + 1.5 + 0.01
    );
    let w = wall(dir.path(), 3.0, "0.7 0.7 0.7 1", &board);
    let (depth, truth) = stereo_depth(&w, &spec, 5);
    let k = spec.intrinsics;
    let width = k.width as usize;
    // Per row, around the true edge: the board's last column with depth and the wall's first.
    let (mut board_edge, mut gap, mut rows) = (0.0, 0.0, 0.0);
    for v in 150..330 {
        let Some(edge) =
            (0..width).rev().find(|&u| truth[v * width + u] > 0.0 && truth[v * width + u] < 2.0)
        else {
            continue;
        };
        let near = |u: usize| depth[v * width + u] > 0.0 && depth[v * width + u] < 2.25;
        let far = |u: usize| depth[v * width + u] > 2.25;
        let (Some(last_board), Some(first_wall)) = (
            (edge - 30..edge + 30).rev().find(|&u| near(u)),
            (edge - 30..edge + 30).find(|&u| far(u) && u > edge - 30),
        ) else {
            continue;
        };
        board_edge += last_board as f64 - edge as f64;
        gap += first_wall as f64 - last_board as f64 - 1.0;
        rows += 1.0;
    }
    assert!(rows > 150.0, "{rows} rows with the edge");
    // In IR pixels (the colour image is finer by fx / depth focal length).
    let ir = spec.depth.depth_focal_px / k.fx;
    let (board_edge, gap) = (board_edge / rows * ir, gap / rows * ir);
    let half_window = 3.5;
    assert!(
        board_edge.abs() < 1.5,
        "the board's depth ends {board_edge:.2} IR pixels from its edge"
    );
    assert!(
        gap > 0.5 * half_window && gap < 2.0 * half_window,
        "{gap:.2} IR pixels without depth at the edge; half the window is {half_window}"
    );
}

#[test]
fn a_dark_textureless_wall_has_depth_only_under_the_emitter() {
    let dir = tempfile::tempdir().unwrap();
    let w = wall(dir.path(), 2.0, "0.06 0.06 0.06 1", "");
    let on = stereo();
    let off =
        CameraSpec { stereo: StereoSpec { emitter_power: 0.0, ..Default::default() }, ..stereo() };
    let width = on.intrinsics.width as usize;
    let (valid_on, _, _) = wall_stats(&stereo_depth(&w, &on, 6).0, width);
    let valid_off = wall_stats(&stereo_depth(&w, &off, 6).0, width).0;
    assert!(valid_off < 0.05, "{valid_off:.3} of the dark wall has depth without the emitter");
    assert!(valid_on > 0.5, "{valid_on:.3} of the dark wall has depth with the emitter");
}

/// The paper's Figure 13, with depth as the camera makes it: tracking on the depth image alone is
/// clearly worse than fusing the LiDAR (with Intel's noise model it was within a few per cent).
#[test]
fn with_stereo_depth_camera_only_tracking_is_clearly_worse_than_fusion() {
    let rmse = |mode: &str| {
        let out = common::fly(
            "indoor_tracking.toml",
            &["duration_s=6", "camera.depth.model=\"stereo\"", &format!("tracker.mode=\"{mode}\"")],
        );
        out.score.tracker.expect("the tracker ran").rmse_3d_m.expect("a lock")
    };
    let (fusion, camera_only) = (rmse("fusion"), rmse("camera-only"));
    assert!(camera_only > 2.0 * fusion, "camera-only {camera_only:.4} m, fusion {fusion:.4} m");
}
