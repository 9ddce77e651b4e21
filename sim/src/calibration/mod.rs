//! The calibration run: the board of the scene is held still at each pose of the scenario's
//! `[calibration]` table in front of the sensor head; while it is still the Avia's scans are
//! accumulated and the D435i takes one colour image; the tracker's calibration finds the corners
//! in both and solves T_cam_lidar, scored against the true extrinsic.
use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};
use serde::Serialize;
use tracker::calibration::{BoardView, image_corners, lidar_corners, solve};
use tracker::sensors::CameraIntrinsics;

use crate::camera::D435i;
use crate::error::{Error, Result};
use crate::run::Simulation;
use crate::scenario::Scenario;
use crate::world::{SensorMounts, names};

pub mod plan;
use plan::{BoardPose, CalibrationConfig, Initial};

/// What happened at one pose.
#[derive(Debug, Clone, Serialize)]
pub struct PoseReport {
    pub index: usize,
    pub used: bool,
    /// Why the pose was rejected (image, LiDAR or residual), when it was.
    pub rejected: Option<String>,
    pub residual_px: Option<f64>,
    pub image_corners_px: Option<[[f64; 2]; 4]>,
    pub lidar_board_points: Option<usize>,
    /// Error of the LiDAR corners against the board's true corners, metres (max of four).
    pub lidar_corner_error_m: Option<f64>,
    /// Error of the image corners against the true corners' projections, pixels (max of four).
    pub image_corner_error_px: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CalibrationReport {
    pub rotation_error_deg: f64,
    pub translation_error_m: f64,
    pub reprojection_rmse_px: f64,
    pub poses_used: usize,
    pub poses_rejected: usize,
    pub initial: String,
    pub guess_rotation_error_deg: Option<f64>,
    pub guess_translation_error_m: Option<f64>,
    pub poses: Vec<PoseReport>,
    #[serde(skip)]
    pub t_cam_lidar: Isometry3<f64>,
    #[serde(skip)]
    pub truth: Isometry3<f64>,
}

fn rpy(deg: &[f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(deg[0].to_radians(), deg[1].to_radians(), deg[2].to_radians())
}

/// The board facing the sensor: its normal (z) back toward the head (−x), its width (x) to the
/// head's right (−y) and its height (y) up (z).
fn facing() -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[-Vector3::y(), Vector3::z(), -Vector3::x()],
    )))
}

/// (rotation error in degrees, translation error in metres) of `t` against `truth`.
pub fn errors(t: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    (
        (t.rotation * truth.rotation.inverse()).angle().to_degrees(),
        (t.translation.vector - truth.translation.vector).norm(),
    )
}

/// The calibration bay: the board's mocap body, the sensor head held still, its mounts and the
/// true extrinsic, the camera's intrinsics and the physics step.
struct Bay {
    board: usize,
    head: Isometry3<f64>,
    mounts: SensorMounts,
    truth: Isometry3<f64>,
    k: CameraIntrinsics,
    dt: f64,
}

impl Bay {
    /// The board moved to `pose`, settled and held: its corners found in the image and in the
    /// LiDAR points accumulated while it was held, each against the truth; the view for the
    /// solver, or why there is none.
    fn view(
        &self,
        sim: &mut Simulation,
        camera: &mut D435i,
        cfg: &CalibrationConfig,
        index: usize,
        pose: &BoardPose,
    ) -> Result<(PoseReport, Option<BoardView>)> {
        let Bay { board, head, mounts, truth, k, dt } = *self;
        let (w, h) = (cfg.board_size_m[0], cfg.board_size_m[1]);
        let t_head_board = Isometry3::from_parts(
            Translation3::from(Vector3::from(pose.at)),
            facing() * rpy(&pose.rpy_deg),
        );
        let t_world_board = head * t_head_board;
        sim.world.set_mocap_pose(board, &t_world_board.translation.vector, &t_world_board.rotation);
        for _ in 0..(cfg.settle_s / dt).round() as u64 {
            sim.step()?;
        }
        let hold_from = sim.time();
        let mut last_stamp = f64::NEG_INFINITY;
        let mut points: Vec<Point3<f64>> = Vec::new();
        for _ in 0..(cfg.hold_s / dt).round() as u64 {
            sim.step()?;
            if let Some(f) = sim
                .last_lidar()
                .filter(|f| f.cloud.stamp_s > last_stamp && f.cloud.stamp_s >= hold_from)
            {
                last_stamp = f.cloud.stamp_s;
                points.extend(
                    f.cloud
                        .points
                        .iter()
                        .map(|p| Point3::new(p.p.x as f64, p.p.y as f64, p.p.z as f64)),
                );
            }
        }
        let frame = camera.capture(&sim.world, sim.time(), &(head * mounts.head_cam))?;
        // The true corners, to report each detector's own error.
        let true_corners: Vec<Point3<f64>> = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
            .iter()
            .map(|(sx, sy)| t_head_board * Point3::new(sx * w / 2.0, sy * h / 2.0, 0.0))
            .map(|p| mounts.head_lidar.inverse() * p)
            .collect();
        let mut report = PoseReport {
            index,
            used: false,
            rejected: None,
            residual_px: None,
            image_corners_px: None,
            lidar_board_points: None,
            lidar_corner_error_m: None,
            image_corner_error_px: None,
        };
        let image = image_corners::board_corners(&frame.color, cfg.min_board_pixels)
            .map_err(|e| format!("image: {e}"));
        if let Ok(c) = &image {
            report.image_corners_px = Some(c.map(|v| [v.x, v.y]));
            let projected: Vec<Vector2<f64>> =
                true_corners.iter().filter_map(|p| k.project(&(truth * p))).collect();
            report.image_corner_error_px = Some(
                c.iter()
                    .map(|v| projected.iter().map(|t| (v - t).norm()).fold(f64::INFINITY, f64::min))
                    .fold(0.0, f64::max),
            );
        }
        let lidar = lidar_corners::board_corners(&points, w, h)
            .map_err(|e| format!("LiDAR ({} points accumulated): {e}", points.len()));
        if let Ok(b) = &lidar {
            report.lidar_board_points = Some(b.points);
            report.lidar_corner_error_m = Some(
                b.corners
                    .iter()
                    .map(|c| {
                        true_corners.iter().map(|t| (c - t).norm()).fold(f64::INFINITY, f64::min)
                    })
                    .fold(0.0, f64::max),
            );
        }
        let view = match (image, lidar) {
            (Ok(image), Ok(lidar)) => Some(BoardView { image, lidar: lidar.corners }),
            (Err(e), _) | (_, Err(e)) => {
                report.rejected = Some(e);
                None
            }
        };
        Ok((report, view))
    }
}

pub fn calibrate(sc: &Scenario) -> Result<CalibrationReport> {
    let cfg = sc
        .cfg
        .calibration
        .as_ref()
        .ok_or_else(|| sc.err("calibration", "table required by `tandem calibrate`"))?;
    let mut sim = Simulation::new(sc)?;
    let board = sim.world.mocap(names::CALIBRATION_BOARD)?;
    let mounts = sim.world.sensor_mounts()?;
    let truth = mounts.cam_lidar();
    let spec = sc.cfg.camera.clone();
    let k = spec.intrinsics;
    let mut camera = D435i::new(&sim.world, spec, sc.cfg.seed ^ 0xCA11)?;
    sim.step()?;
    let (p, q) = sim.world.sensor_head_pose();
    let head = Isometry3::from_parts(Translation3::from(p), q);
    let bay = Bay { board, head, mounts, truth, k, dt: 1.0 / sc.cfg.physics_hz };

    let mut views = Vec::new();
    let mut reports = Vec::new();
    for (index, pose) in cfg.poses.iter().enumerate() {
        let (report, view) = bay.view(&mut sim, &mut camera, cfg, index, pose)?;
        views.extend(view.map(|v| (index, v)));
        reports.push(report);
    }

    let guess = Isometry3::from_parts(
        Translation3::from(Vector3::from(cfg.guess_translation_error_m)),
        rpy(&cfg.guess_rotation_error_deg),
    ) * truth;
    let only: Vec<BoardView> = views.iter().map(|(_, v)| v.clone()).collect();
    let solution =
        solve(&k, &only, (cfg.initial == Initial::Guess).then_some(&guess)).ok_or_else(|| {
            Error::Simulation {
                time_s: sim.time(),
                msg: format!(
                    "calibration needs at least two usable board poses; {} of {} were usable ({})",
                    only.len(),
                    cfg.poses.len(),
                    reports
                        .iter()
                        .filter_map(|r| r
                            .rejected
                            .as_ref()
                            .map(|e| format!("pose {}: {e}", r.index)))
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
            }
        })?;
    for ((index, _), result) in views.iter().zip(&solution.per_view) {
        let r = &mut reports[*index];
        match result {
            Ok(res) => (r.used, r.residual_px) = (true, Some(*res)),
            Err(e) => r.rejected = Some(e.clone()),
        }
    }
    let (rot, tr) = errors(&solution.t_cam_lidar, &truth);
    let guessed = (cfg.initial == Initial::Guess).then(|| errors(&guess, &truth));
    Ok(CalibrationReport {
        rotation_error_deg: rot,
        translation_error_m: tr,
        reprojection_rmse_px: solution.rmse_px,
        poses_used: reports.iter().filter(|r| r.used).count(),
        poses_rejected: reports.iter().filter(|r| !r.used).count(),
        initial: match cfg.initial {
            Initial::Guess => "guess".into(),
            Initial::ClosedForm => "closed-form".into(),
        },
        guess_rotation_error_deg: guessed.map(|g| g.0),
        guess_translation_error_m: guessed.map(|g| g.1),
        poses: reports,
        t_cam_lidar: solution.t_cam_lidar,
        truth,
    })
}
