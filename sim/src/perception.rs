//! The tracker in the loop: the D435i renders the frames the detector will consume, the detector
//! runs at its rate with its latency in sim time, and the tracker steps on every LiDAR frame; its
//! estimate, moved to the world with the UGV's pose source, drives the follower. Scored against
//! the truth on every LiDAR frame. It holds no simulator: the run hands it the images when it
//! asks for them (`sense`'s capture) and the truth with each LiDAR frame, so it is tested alone.
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use tracker::detect::{BBox, gate};
use tracker::follow::{FollowConfig, Follower, Pose2, Twist};
use tracker::fusion::{Frame, Fusion, FusionConfig};
use tracker::sensors::{CameraIntrinsics, ColorImage, DepthImage, PointCloud, RigidTransform};

use crate::camera::{CameraSpec, PendingDepth};
use crate::delivery::BoxDelivery;
use crate::detector::DetectorSpec;
use crate::detector::SimDetector;
use crate::dropout::{Dropout, Sensor};
use crate::error::Result;
use crate::oracle::OracleTruth;
use crate::pose::PoseSource;
use crate::pose::PoseSourceSpec;
use crate::record::{Recorder, Stages, TrackerView};
use crate::score::{FollowScore, TrackerScore, percentile};
use crate::scorer::{TrackSample, TrackerScorer};
use crate::world::{RigidState, SensorMounts};

/// The tracker in the loop as the simulator runs it: the scenario's `[perception]`. These are the
/// simulator's keys; the method's own are `[tracker]`.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionSpec {
    /// Run the camera, detector and tracker (default false).
    pub enabled: bool,
    /// The camera–LiDAR extrinsic file (`tandem calibrate` writes one), relative to the scenario;
    /// without it, or with "truth", the tracker is given the simulator's true extrinsic.
    pub extrinsic: Option<String>,
    /// Error added to the extrinsic the tracker is given: roll, pitch, yaw, degrees (default 0).
    pub extrinsic_rotation_error_deg: [f64; 3],
    /// Error added to the extrinsic's translation, m (default 0).
    pub extrinsic_translation_error_m: [f64; 3],
}

impl PerceptionSpec {
    /// The first value out of range, as (key within `[perception]`, what is expected).
    pub fn validate(&self) -> std::result::Result<(), (&'static str, String)> {
        let finite = |v: &[f64; 3], key: &'static str| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err((key, format!("expected three finite numbers, found {v:?}")))
            }
        };
        finite(&self.extrinsic_rotation_error_deg, "extrinsic_rotation_error_deg")?;
        finite(&self.extrinsic_translation_error_m, "extrinsic_translation_error_m")
    }
}

/// What a `Perception` is built from (`Scenario::perception_setup`).
pub struct PerceptionSetup {
    pub camera: CameraSpec,
    pub detector: SimDetector,
    /// The detector's rate, latency and gate.
    pub schedule: DetectorSpec,
    pub tracker: FusionConfig,
    /// The camera–LiDAR extrinsic the tracker is given; None: the true one.
    pub extrinsic: Option<RigidTransform>,
    /// Applied on the left of the extrinsic the tracker is given.
    pub extrinsic_error: Isometry3<f64>,
    /// The follower's gains, when following.
    pub follow: Option<FollowConfig>,
    /// The base's acceleration limit, m/s²: the follower judges its stalls against the
    /// commands as the base ramps them.
    pub base_accel_mps2: f64,
    /// Where the UGV believes it is: the follower's pose, and the world-frame tracker's when the
    /// head rides the UGV.
    pub pose_source: PoseSourceSpec,
    /// The head is hand-held: its pose comes from VICON (as in the authors' room), taken as exact.
    pub handheld: bool,
    /// The camera's dropouts are applied here, the LiDAR's by the run.
    pub dropouts: Vec<Dropout>,
    pub lidar_hz: f64,
    /// The LiDAR's blind zone, m (`lidar.blind_zone_m`).
    pub lidar_blind_zone_m: f64,
    /// An estimate farther than this from the drone is a false lock.
    pub false_lock_m: f64,
    pub mocap: crate::mocap::MocapSpec,
    pub seed: u64,
}

/// The truth at a LiDAR frame, to score the estimate and to drive the follower.
pub struct Truth {
    /// The drone's centre in the world.
    pub drone: Vector3<f64>,
    pub ugv: RigidState,
}

/// An image the camera publishes, with the truth of it (the oracle's input).
pub struct Image {
    pub color: ColorImage,
    pub depth: PendingDepth,
    pub truth: OracleTruth,
}

/// Makes a capture's depth image, valid at least within a region of the colour image: stereo
/// depth is computed only where the tracker reads it.
pub type ResolveDepth<'a> = dyn FnMut(PendingDepth, &BBox) -> Result<DepthImage> + 'a;

struct Captured {
    stamp_s: f64,
    depth: PendingDepth,
    color: ColorImage,
    truth: OracleTruth,
}

#[derive(Default)]
struct Stats {
    update_us: Vec<f64>,
    distance_err: Vec<f64>,
    in_fov: u64,
}

pub struct Perception {
    /// The colour optical frame in the sensor head's frame.
    t_head_cam: Isometry3<f64>,
    k: CameraIntrinsics,
    camera_rate: f64,
    next_frame: u64,
    detector: SimDetector,
    detector_rate: f64,
    latency_s: f64,
    latency_jitter_s: f64,
    /// The colour frames' stamps.
    clock: crate::clock::ClockSpec,
    seed: u64,
    confidence_gate: f64,
    next_tick: u64,
    latest: Option<Captured>,
    /// The scenario's sensor dropouts (the camera's are applied here, the LiDAR's by the run).
    dropouts: Vec<Dropout>,
    /// The LiDAR's frame rate: the follower is stepped on each frame, so its PI terms integrate
    /// over the frame period.
    lidar_hz: f64,
    /// The images handed to the detector, each with its depth, until their boxes are due.
    boxes: BoxDelivery<PendingDepth>,
    fusion: Fusion,
    follower: Option<Follower>,
    pose_source: PoseSource,
    handheld: bool,
    /// The UGV's believed pose at the last `on_pose` (world-frame tracker on the UGV).
    believed: Option<Pose2>,
    twist: Twist,
    stats: Stats,
    scorer: TrackerScorer,
    pub stages: Stages,
}

/// Whether the drone's centre (camera frame) is in the camera's image, 0.3 m or more in front of
/// it: `follow.in_fov_fraction` counts these frames.
pub fn drone_in_view(k: &CameraIntrinsics, truth_cam: &nalgebra::Point3<f64>) -> bool {
    truth_cam.z > 0.3 && k.sees(truth_cam)
}

/// The camera as the UGV believes it is: its true mounting on the UGV's believed pose.
fn believed_camera(
    ugv: &RigidState,
    believed: &Pose2,
    t_world_cam: &Isometry3<f64>,
) -> Isometry3<f64> {
    let t_world_ugv = Isometry3::from_parts(Translation3::from(ugv.p_world), ugv.q_world_body);
    let believed_ugv = Isometry3::from_parts(
        Translation3::new(believed.p.x, believed.p.y, ugv.p_world.z),
        UnitQuaternion::from_euler_angles(0.0, 0.0, believed.yaw),
    );
    believed_ugv * (t_world_ugv.inverse() * t_world_cam)
}

impl Perception {
    pub fn new(setup: PerceptionSetup, mounts: SensorMounts) -> Perception {
        let spec = setup.camera;
        let k = spec.intrinsics;
        let t_cam_lidar = setup.extrinsic.unwrap_or_else(|| mounts.cam_lidar());
        let fusion = Fusion::new(setup.tracker, k, setup.extrinsic_error * t_cam_lidar)
            .with_lidar_blind_zone(setup.lidar_blind_zone_m);
        let follower = setup.follow.map(|f| Follower::new(f, setup.base_accel_mps2));
        Perception {
            t_head_cam: mounts.head_cam,
            k,
            camera_rate: spec.rate_hz,
            next_frame: 0,
            detector: setup.detector,
            detector_rate: setup.schedule.rate_hz,
            latency_s: setup.schedule.latency_s,
            latency_jitter_s: setup.schedule.latency_jitter_s,
            clock: spec.clock.clone(),
            seed: setup.seed,
            confidence_gate: setup.schedule.confidence_gate,
            next_tick: 0,
            latest: None,
            dropouts: setup.dropouts,
            lidar_hz: setup.lidar_hz,
            boxes: BoxDelivery::new(fusion.cfg.mode),
            fusion,
            follower,
            pose_source: PoseSource::new(setup.pose_source, setup.seed ^ 0x9051),
            handheld: setup.handheld,
            believed: None,
            twist: Twist::default(),
            stats: Stats::default(),
            scorer: TrackerScorer::new(setup.false_lock_m)
                .with_mocap(crate::mocap::Mocap::new(&setup.mocap)),
            stages: Stages::default(),
        }
    }

    /// The camera's world pose for a sensor-head pose.
    pub fn camera_pose(&self, head: &Isometry3<f64>) -> Isometry3<f64> {
        head * self.t_head_cam
    }

    /// The sensor's pose at time t for the world-frame tracker: the camera's true pose and the
    /// UGV's true state, of which the tracker is given what the platform's pose source reports.
    /// Returns the pose given, on the stamp grid, if the tracker takes one.
    pub fn on_pose(
        &mut self,
        t: f64,
        t_world_cam: &Isometry3<f64>,
        ugv: &RigidState,
    ) -> Option<(f64, Isometry3<f64>)> {
        if self.fusion.cfg.frame != Frame::World {
            return None;
        }
        let t = tracker::stamp::on_grid(t);
        let given = if self.handheld {
            *t_world_cam
        } else {
            let (_, _, yaw) = ugv.q_world_body.euler_angles();
            let believed = self.pose_source.observe(&Pose2 { p: ugv.p_world.xy(), yaw });
            self.believed = Some(believed);
            believed_camera(ugv, &believed, t_world_cam)
        };
        self.fusion.on_pose(t, given);
        Some((t, given))
    }

    /// The follower's twist, when following.
    pub fn twist(&self) -> Option<Twist> {
        self.follower.as_ref().map(|_| self.twist)
    }

    /// Camera and detector work due at time t, given the camera pose; `capture` renders the
    /// image at t, and is called only when one is due and will be used.
    pub fn sense(
        &mut self,
        t: f64,
        t_world_cam: &Isometry3<f64>,
        capture: &mut dyn FnMut() -> Result<Image>,
        rec: Option<&mut (dyn Recorder + '_)>,
    ) -> Result<()> {
        let frame_t = |i: u64| i as f64 / self.camera_rate;
        let tick_t = |i: u64| i as f64 / self.detector_rate;
        if t + 1e-9 >= frame_t(self.next_frame) {
            // Render this frame only if the detector's next tick falls before the next frame.
            let next_tick_t = tick_t(self.next_tick);
            if self.dropouts.iter().any(|d| d.covers(Sensor::Camera, t)) {
                self.latest = None; // nothing published: the detector has no image
            } else if next_tick_t < frame_t(self.next_frame + 1) - 1e-9 {
                let f = self.stages.time(|s| &mut s.render, capture)?;
                // The camera's clock stamps the frame; the tracker knows no other time for it.
                let stamp_s = self.clock.stamp(t, self.seed ^ 0xC10C_CA3E, self.next_frame);
                if let (Some(r), PendingDepth::Ready(depth)) = (rec, &f.depth) {
                    self.stages.time(
                        |s| &mut s.logging,
                        || r.camera(t, stamp_s, &f.color, depth, t_world_cam),
                    );
                }
                self.latest =
                    Some(Captured { stamp_s, depth: f.depth, color: f.color, truth: f.truth });
            }
            self.next_frame += 1;
        }
        if t + 1e-9 >= tick_t(self.next_tick) {
            self.next_tick += 1;
            if let Some(img) = &self.latest {
                let detector = &mut self.detector;
                self.stages.time(|s| &mut s.detector, || detector.submit(&img.color, &img.truth));
                let jitter = if self.latency_jitter_s > 0.0 {
                    self.latency_jitter_s
                        * crate::hash::gaussian(self.seed ^ 0x1A7E, self.next_tick)
                } else {
                    0.0
                };
                let at_s = t + (self.latency_s + jitter).max(0.0);
                self.boxes.schedule(at_s, img.stamp_s, img.depth.clone());
            }
        }
        Ok(())
    }

    /// A finished LiDAR frame at time t: deliver due boxes, step the tracker, score, follow.
    /// `resolve` makes each delivered box's depth image.
    pub fn on_lidar(
        &mut self,
        t: f64,
        cloud: &PointCloud,
        truth: &Truth,
        t_world_cam: &Isometry3<f64>,
        resolve: &mut ResolveDepth,
        mut rec: Option<&mut (dyn Recorder + '_)>,
    ) -> Result<()> {
        // The tracker and the score see the time a driver would stamp.
        let t = tracker::stamp::on_grid(t);
        let mut rois = Vec::new();
        while let Some(d) = self.boxes.next_due(t + 1e-9) {
            let (detector, gate_at) = (&mut self.detector, self.confidence_gate);
            let detections =
                self.stages.time(|s| &mut s.detector, || gate(&detector.take(), gate_at));
            if detections.is_empty() {
                continue;
            }
            let tau = self.fusion.cfg.roi.tau;
            let boxes: Vec<BBox> = detections.iter().map(|d| d.bbox).collect();
            let box_rois: Vec<BBox> = boxes.iter().map(|b| tracker::roi::roi(b, tau)).collect();
            if let Some(r) = rec.as_deref_mut() {
                self.stages.time(
                    |s| &mut s.logging,
                    || r.detections(t, d.image_stamp_s, &detections, &box_rois),
                );
            }
            // One depth image for every box: over the ROIs' bounding region.
            let region = box_rois.iter().skip(1).fold(box_rois[0], |a, b| BBox {
                u0: a.u0.min(b.u0),
                v0: a.v0.min(b.v0),
                u1: a.u1.max(b.u1),
                v1: a.v1.max(b.v1),
            });
            rois.extend(box_rois);
            // The tracker's stage is the hand-over less the depth image's stereo matching.
            let (wall, stereo) = (Instant::now(), self.stages.stereo);
            let stages = &mut self.stages;
            let depth = || stages.time(|s| &mut s.stereo, || resolve(d.item, &region)).map(Some);
            self.boxes.hand_over(
                &mut self.fusion,
                &mut self.scorer,
                &boxes,
                d.image_stamp_s,
                depth,
            )?;
            self.stages.tracker += wall.elapsed() - (self.stages.stereo - stereo);
        }
        let wall = Instant::now();
        let est = self.fusion.on_lidar(cloud);
        let took = wall.elapsed();
        self.stages.tracker += took;
        self.stats.update_us.push(took.as_secs_f64() * 1e6);
        let logging = Instant::now();
        let drone = truth.drone;
        let truth_cam = self.scorer.frame(t, &est, t_world_cam, &drone);
        if let Some(r) = rec.as_deref_mut() {
            let t_cam_lidar = self.fusion.extrinsic();
            let points_cam = tracker::roi::to_camera(cloud, &t_cam_lidar);
            let roi_points = rois
                .iter()
                .flat_map(|roi| {
                    tracker::roi::points_in_roi(&points_cam, &self.k, roi).collect::<Vec<_>>()
                })
                .collect();
            let view = TrackerView {
                cloud,
                t_world_lidar: t_world_cam * t_cam_lidar,
                t_world_cam: *t_world_cam,
                t_cam_lidar,
                roi_points,
                cluster_points: self.fusion.cluster_points(),
                estimate: &est,
                truth_cam,
                truth_world: drone,
            };
            r.lidar(t, &view);
        }
        self.stages.logging += logging.elapsed();
        if let Some(follower) = self.follower.as_mut() {
            let ugv = &truth.ugv;
            let (_, _, yaw) = ugv.q_world_body.euler_angles();
            let believed = match self.believed {
                Some(b) => b,
                None => self.pose_source.observe(&Pose2 { p: ugv.p_world.xy(), yaw }),
            };
            // The world-frame tracker's estimate is in the pose source's world already; the
            // camera-frame one goes there through the camera as the UGV believes it is.
            let waypoint = match est.p_world {
                Some(p) => Some(p.xy().coords),
                None => est
                    .p_cam
                    .map(|p| (believed_camera(ugv, &believed, t_world_cam) * p).xy().coords),
            };
            // The returns in the UGV's levelled body frame, as the robot has them from its
            // sensors' mount and its IMU's gravity.
            let level = UnitQuaternion::from_euler_angles(0.0, 0.0, -yaw);
            let t_level_lidar =
                Isometry3::from_parts(Translation3::from(-(level * ugv.p_world)), level)
                    * t_world_cam
                    * self.fusion.extrinsic();
            let points = cloud.points.iter().map(|p| t_level_lidar * p.p.cast::<f64>());
            follower.observe(t, &believed, points, waypoint);
            // The drone's height above the camera, with the camera's attitude from gravity.
            if let Some(p_cam) = est.p_cam {
                follower.observe_height(
                    (t_world_cam.rotation * p_cam.coords).z,
                    tracker::follow::top_of_view_rad(&self.k, &t_world_cam.rotation),
                );
            }
            self.twist = if est.tentative() {
                follower.hold()
            } else {
                follower.step(waypoint, &believed, 1.0 / self.lidar_hz)
            };
            if let Some(r) = rec {
                r.command(t, waypoint, &self.twist);
            }
            self.stats
                .distance_err
                .push((drone.xy() - ugv.p_world.xy()).norm() - follower.standoff_m());
        }
        self.stats.in_fov += drone_in_view(&self.k, &truth_cam) as u64;
        Ok(())
    }

    pub fn tracker_score(&self, mode: &str, sim_seconds: f64) -> TrackerScore {
        self.scorer.score(mode, sim_seconds, self.lidar_hz, self.fusion.reinit_count)
    }

    pub fn follow_score(&self) -> Option<FollowScore> {
        let s = &self.stats;
        self.follower.as_ref().map(|_| FollowScore {
            distance_error_rmse_m: (s.distance_err.iter().map(|e| e * e).sum::<f64>()
                / s.distance_err.len().max(1) as f64)
                .sqrt(),
            in_fov_fraction: s.in_fov as f64 / self.scorer.lidar_frames().max(1) as f64,
        })
    }

    pub fn samples(&self) -> &[TrackSample] {
        self.scorer.samples()
    }

    /// Wall time the detector worked on the images delivered so far.
    pub fn detector_busy(&self) -> std::time::Duration {
        self.detector.busy
    }

    /// Wall time per tracker step: p50 and p99, microseconds.
    pub fn update_us(&self) -> (f64, f64) {
        (percentile(&self.stats.update_us, 50.0), percentile(&self.stats.update_us, 99.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use tracker::sensors::LidarPoint;

    use crate::detector::{DetectorSpec, SimDetector};

    /// The camera at the world origin looking along +z, the LiDAR at the camera, the drone
    /// hovering 3 m ahead: images of nothing but the drone's true box, LiDAR frames with a patch
    /// of returns on its near side, and a wall of returns 1 m behind it.
    struct Bench {
        perception: Perception,
        captures: usize,
    }

    const DRONE: Vector3<f64> = Vector3::new(0.0, 0.0, 3.0);

    fn bench(dropouts: Vec<Dropout>) -> Bench {
        let camera = CameraSpec::default();
        let schedule = DetectorSpec::default();
        let setup = PerceptionSetup {
            detector: SimDetector::new(&schedule, None, 7).unwrap(),
            camera,
            schedule,
            tracker: FusionConfig::default(),
            extrinsic: None,
            extrinsic_error: Isometry3::identity(),
            follow: None,
            base_accel_mps2: crate::ugv::DriveLimits::default().max_accel_mps2,
            pose_source: PoseSourceSpec::default(),
            handheld: true,
            dropouts,
            lidar_hz: 50.0,
            lidar_blind_zone_m: tracker::sensors::AVIA_BLIND_ZONE_M,
            false_lock_m: 0.5,
            mocap: Default::default(),
            seed: 7,
        };
        let mounts =
            SensorMounts { head_cam: Isometry3::identity(), head_lidar: Isometry3::identity() };
        Bench { perception: Perception::new(setup, mounts), captures: 0 }
    }

    fn image(k: &CameraIntrinsics, t: f64) -> Image {
        let (w, h) = (k.width, k.height);
        let centre = k.project(&Point3::from(DRONE)).unwrap();
        let half = 0.17 * k.fx / DRONE.z;
        let truth_box = BBox {
            u0: centre.x - half,
            v0: centre.y - half / 3.0,
            u1: centre.x + half,
            v1: centre.y + half / 3.0,
        };
        Image {
            color: ColorImage {
                stamp_s: t,
                width: w,
                height: h,
                rgb: vec![0; (w * h * 3) as usize],
            },
            depth: PendingDepth::Ready(DepthImage {
                stamp_s: t,
                width: w,
                height: h,
                // The drone's depth in its box, a wall 3 m behind it elsewhere.
                depth_mm: (0..h)
                    .flat_map(|v| (0..w).map(move |u| (u as f64, v as f64)))
                    .map(|(u, v)| {
                        let on = u >= truth_box.u0
                            && u <= truth_box.u1
                            && v >= truth_box.v0
                            && v <= truth_box.v1;
                        ((DRONE.z + if on { 0.0 } else { 3.0 }) * 1000.0) as u16
                    })
                    .collect(),
            }),
            truth: OracleTruth { drone: Some((truth_box, DRONE.norm())), anchors: Vec::new() },
        }
    }

    fn cloud(t: f64) -> PointCloud {
        let mut points = Vec::new();
        for i in -3..=3 {
            for j in -1..=1 {
                let (x, y) = (i as f32 * 0.03, j as f32 * 0.02);
                points.push(LidarPoint {
                    p: Point3::new(x, y, DRONE.z as f32),
                    offset_s: 0.01,
                    intensity: 30,
                });
                points.push(LidarPoint {
                    p: Point3::new(x * 10.0, y * 10.0, DRONE.z as f32 + 1.0),
                    offset_s: 0.01,
                    intensity: 30,
                });
            }
        }
        PointCloud { stamp_s: t - 0.02, duration_s: 0.02, points }
    }

    /// Steps the loop as the run does: the camera and detector at 500 Hz, a LiDAR frame every 20 ms.
    fn fly(b: &mut Bench, seconds: f64) -> TrackerScore {
        let k = b.perception.k;
        let truth = Truth {
            drone: DRONE,
            ugv: RigidState {
                p_world: Vector3::new(-1.0, 0.0, 0.0),
                q_world_body: UnitQuaternion::identity(),
                v_world: Vector3::zeros(),
                w_body: Vector3::zeros(),
            },
        };
        let cam = Isometry3::identity();
        for step in 0..=(seconds * 500.0).round() as u64 {
            let t = step as f64 / 500.0;
            let captures = &mut b.captures;
            let mut capture = || {
                *captures += 1;
                Ok(image(&k, t))
            };
            b.perception.sense(t, &cam, &mut capture, None).unwrap();
            if step > 0 && step % 10 == 0 {
                let mut ready = |d: PendingDepth, _: &BBox| match d {
                    PendingDepth::Ready(d) => Ok(d),
                    PendingDepth::Stereo(_) => unreachable!("the bench's images come with depth"),
                };
                b.perception.on_lidar(t, &cloud(t), &truth, &cam, &mut ready, None).unwrap();
            }
        }
        b.perception.tracker_score("fusion", seconds)
    }

    #[test]
    fn a_hovering_drone_is_locked_after_the_first_box_arrives_and_held() {
        let mut b = bench(vec![]);
        let s = fly(&mut b, 2.0);
        // The first image at t = 0 is ticked at once, its box arrives after the 60 ms latency and
        // is applied on the LiDAR frame that ends then, starting a track; the second, of the
        // image at 62.5 ms, confirms it on the frame ending at 140 ms.
        assert_eq!(s.time_to_lock_s, Some(0.14));
        // Reported from the first box, at 60 ms; with a 70 ms latency, on the next frame.
        let first = |latency_s: f64| {
            let mut b = bench(vec![]);
            b.perception.fusion.cfg.confirm_boxes = 1;
            b.perception.latency_s = latency_s;
            fly(&mut b, 0.5).time_to_lock_s
        };
        assert_eq!(first(0.06), Some(0.06));
        assert_eq!(first(0.07), Some(0.08));
        assert!(s.locked_fraction > 0.99 && s.false_lock_fraction == 0.0, "{s:?}");
        assert!(s.rmse_3d_m.unwrap() < 0.05, "{s:?}");
        // Frames are rendered only when the detector ticks before the next one: 16 of 30 a second.
        assert!((32..=34).contains(&b.captures), "{} captures in 2 s", b.captures);
        assert!((s.detection_rate_hz - 16.0).abs() < 1.0, "{s:?}");
    }

    #[test]
    fn a_silent_camera_gives_no_box_and_no_lock_until_it_speaks() {
        let mut b =
            bench(vec![Dropout { sensor: crate::dropout::Sensor::Camera, from_s: 0.0, to_s: 1.0 }]);
        let s = fly(&mut b, 2.0);
        let lock = s.time_to_lock_s.expect("locks once the camera is back");
        assert!((1.0..1.2).contains(&lock), "locked at {lock}");
        assert!(
            b.captures <= 17,
            "{} captures while the camera was silent half the run",
            b.captures
        );
    }
}
