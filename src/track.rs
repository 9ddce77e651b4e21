//! `tandem track FILE.mcap --topics TOPICS.toml`: the tracker on a recorded ROS 2 bag, a tandem
//! run's or the robot's. Messages are taken in log-time order, every time from their stamps:
//! the camera's intrinsics from its CameraInfo, the extrinsic from `/tf_static` (or a file),
//! boxes from a Detection2DArray topic or from the learned detector on the colour images, the
//! depth image matched to each box by the nearest stamp, each LiDAR frame with its points'
//! times, the camera's world pose for the world-frame tracker, and the truth for the score.
//! Writes score.json, tracker.csv and the plots as `tandem run` does.
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::path::{Path, PathBuf};

use anyhow::anyhow;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use sim::scorer::TrackerScorer;
use tracker::detect::{BBox, Class, Detection, Detector, gate};
use tracker::fusion::{Frame, Fusion, FusionConfig, Mode};
use tracker::sensors::{
    CameraIntrinsics, ColorImage, DepthImage, LidarPoint, PointCloud, RigidTransform,
};
use tracker::stamp::to_s;
use tracker::yolo::{YoloConfig, YoloDetector};

use crate::CliError;
use crate::mcap_record::{METADATA, topic};
use crate::ros2;

/// The topics file: which topic holds what. Every key has tandem's own name as its default; a
/// topic named here must be in the file, a default one that is absent is done without where it
/// can be (boxes, pose, truth).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicsFile {
    pub topics: Topics,
    /// Frame ids of the camera's optical frame and the LiDAR (their transform in /tf_static).
    pub frames: Frames,
    /// T_cam_lidar from an extrinsic file (`tandem calibrate` writes one) instead of /tf_static,
    /// relative to the topics file.
    pub extrinsic: Option<PathBuf>,
    /// The learned detector, used when no box topic is recorded.
    pub detector: TrackDetector,
    /// The tracker's settings (a scenario's `[tracker]`), laid key by key over those of the
    /// tandem run that wrote the file as a scenario's overlay is (`sim::scenario::lay_over`),
    /// else over the defaults; default: the run's.
    pub tracker: Option<toml::Table>,
    /// The LiDAR's frame rate, Hz (a frame's duration is its period); default: the tandem run's,
    /// else 10 (the Livox driver's default publish rate).
    pub lidar_hz: Option<f64>,
    /// An estimate farther than this from the truth is a false lock, m (default: the run's, else 0.5).
    pub false_lock_m: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Topics {
    pub color: String,
    pub depth: String,
    pub camera_info: String,
    pub lidar: String,
    pub tf_static: String,
    /// vision_msgs/Detection2DArray, each stamped with its image's stamp.
    pub detections: String,
    /// geometry_msgs/PoseStamped of the camera's optical frame in the world (mocap, odometry).
    pub pose: String,
    /// geometry_msgs/PoseStamped of the drone and of the camera's optical frame, true.
    pub truth_drone: String,
    pub truth_camera: String,
}

impl Default for Topics {
    fn default() -> Self {
        Topics {
            color: topic::COLOR.into(),
            depth: topic::DEPTH.into(),
            camera_info: topic::COLOR_INFO.into(),
            lidar: topic::LIDAR.into(),
            tf_static: topic::TF_STATIC.into(),
            detections: topic::DETECTIONS.into(),
            pose: topic::TRACKER_POSE.into(),
            truth_drone: topic::TRUTH_DRONE.into(),
            truth_camera: topic::TRUTH_CAMERA.into(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Frames {
    pub camera: String,
    pub lidar: String,
}

impl Default for Frames {
    fn default() -> Self {
        Frames { camera: topic::CAMERA_FRAME.into(), lidar: topic::LIDAR_FRAME.into() }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackDetector {
    /// The ONNX model, relative to the topics file (default: the shipped models/uav_detector.onnx).
    pub model: Option<PathBuf>,
    /// Images a second it takes at most (default 0: every image).
    pub rate_hz: f64,
    /// A box reaches the tracker this long after its image's log time, s (default 0.06, the
    /// shipped scenarios').
    pub latency_s: f64,
    /// The paper's confidence gate (default: the run's, else 0.9).
    pub confidence_gate: Option<f64>,
    pub learned: YoloConfig,
}

impl Default for TrackDetector {
    fn default() -> Self {
        TrackDetector {
            model: None,
            rate_hz: 0.0,
            latency_s: 0.06,
            confidence_gate: None,
            learned: YoloConfig::default(),
        }
    }
}

fn bad(msg: String) -> CliError {
    CliError::BadInput(anyhow!(msg))
}

/// A message: its topic, log time and CDR bytes.
struct Msg<'a> {
    topic: String,
    log_time: u64,
    data: Cow<'a, [u8]>,
}

/// The recorded file, checked: every message read once (a truncated or corrupt file is an
/// error before anything is tracked), the messages of the small topics `keep` names kept.
struct Bag<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    kept: Vec<Msg<'a>>,
    /// Topic → schema name.
    topics: BTreeMap<String, String>,
    metadata: BTreeMap<String, String>,
}

/// How far a depth image's stamp may be from its colour image's, ns (half a 30 Hz frame).
const DEPTH_MATCH_NS: i64 = 16_000_000;

/// How far behind the latest message one may be logged: rosbag2 writes in arrival order, so
/// log times rise but for what threads interleave.
const REORDER_NS: u64 = 1_000_000_000;

impl<'a> Bag<'a> {
    fn read(path: &'a Path, bytes: &'a [u8], keep: &[&str]) -> Result<Bag<'a>, CliError> {
        let invalid =
            |e: mcap::McapError| bad(format!("{}: not a valid MCAP file ({e})", path.display()));
        // The summary (with the metadata index) is at the end: a file cut short has none.
        let summary = mcap::Summary::read(bytes).map_err(invalid)?.ok_or_else(|| {
            bad(format!(
                "{}: the MCAP file has no summary (cut short while it was written?)",
                path.display()
            ))
        })?;
        let mut metadata = BTreeMap::new();
        for index in &summary.metadata_indexes {
            if index.name == METADATA {
                metadata = mcap::read::metadata(bytes, index).map_err(invalid)?.metadata;
            }
        }
        let mut topics = BTreeMap::new();
        let mut kept = Vec::new();
        for m in mcap::MessageStream::new(bytes).map_err(invalid)? {
            let m = m.map_err(invalid)?;
            if m.channel.message_encoding != "cdr" {
                return Err(bad(format!(
                    "{}: topic {} is encoded as {:?}; expected ROS 2 CDR",
                    path.display(),
                    m.channel.topic,
                    m.channel.message_encoding
                )));
            }
            topics.entry(m.channel.topic.clone()).or_insert_with(|| {
                m.channel.schema.as_ref().map_or(String::new(), |s| s.name.clone())
            });
            if keep.contains(&m.channel.topic.as_str()) {
                kept.push(Msg {
                    topic: m.channel.topic.clone(),
                    log_time: m.log_time,
                    data: m.data,
                });
            }
        }
        Ok(Bag { path, bytes, kept, topics, metadata })
    }

    /// Every message in log-time order (those logged at one time in file order), read as it
    /// goes: at most `REORDER_NS` of them are held.
    fn replay(&self, mut each: impl FnMut(&Msg) -> Result<(), CliError>) -> Result<(), CliError> {
        let invalid = |e: mcap::McapError| {
            bad(format!("{}: not a valid MCAP file ({e})", self.path.display()))
        };
        let mut window: BTreeMap<(u64, u64), Msg> = BTreeMap::new();
        let mut emitted = 0u64;
        for (seq, m) in mcap::MessageStream::new(self.bytes).map_err(invalid)?.enumerate() {
            let m = m.map_err(invalid)?;
            if m.log_time < emitted {
                return Err(bad(format!(
                    "{}: topic {}, message at {} ns is logged over {} s after a later one; rewrite the file in log-time order (mcap merge FILE -o SORTED)",
                    self.path.display(),
                    m.channel.topic,
                    m.log_time,
                    REORDER_NS / 1_000_000_000
                )));
            }
            let latest = m.log_time;
            window.insert(
                (m.log_time, seq as u64),
                Msg { topic: m.channel.topic.clone(), log_time: m.log_time, data: m.data },
            );
            while window.first_key_value().is_some_and(|((t, _), _)| t + REORDER_NS <= latest) {
                let (_, m) = window.pop_first().expect("not empty");
                emitted = m.log_time;
                each(&m)?;
            }
        }
        while let Some((_, m)) = window.pop_first() {
            each(&m)?;
        }
        Ok(())
    }

    /// Checks a topic: present with the expected type, or absent where that is allowed (an
    /// optional topic left at its default name, or set to "" to do without it).
    fn topic(
        &self,
        key: &str,
        name: &str,
        expected: &ros2::MsgType,
        required: bool,
        named: bool,
    ) -> Result<bool, CliError> {
        match self.topics.get(name) {
            Some(s) if s == expected.name => Ok(true),
            Some(s) => Err(bad(format!(
                "{}: topic {name} (topics.{key}) is {s}; expected {}",
                self.path.display(),
                expected.name
            ))),
            None if name.is_empty() && !required => Ok(false),
            None if required || named => Err(bad(format!(
                "{}: topic {name:?} (topics.{key}, {}) is not in the file; its topics are {}",
                self.path.display(),
                expected.name,
                self.topics.keys().cloned().collect::<Vec<_>>().join(", ")
            ))),
            None => Ok(false),
        }
    }

    fn decode<T: serde::de::DeserializeOwned>(&self, m: &Msg) -> Result<T, CliError> {
        ros2::decode::<T>(&m.data).map_err(|e| {
            bad(format!(
                "{}: topic {}, message at {} ns: {e}",
                self.path.display(),
                m.topic,
                m.log_time
            ))
        })
    }

    fn meta<T: std::str::FromStr>(&self, key: &str) -> Result<Option<T>, CliError> {
        self.metadata
            .get(key)
            .map(|v| {
                v.parse::<T>().map_err(|_| {
                    bad(format!(
                        "{}: metadata tandem.{key} = {v:?} is not a valid value",
                        self.path.display()
                    ))
                })
            })
            .transpose()
    }
}

fn iso(p: &ros2::Pose) -> Isometry3<f64> {
    let (t, q) = (p.position, p.orientation);
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_unchecked(Quaternion::new(q.w, q.x, q.y, q.z)),
    )
}

/// T_cam_lidar from /tf_static: the direct transform when one frame is the other's parent, else
/// through their common ancestor.
fn extrinsic(
    edges: &HashMap<String, (String, Isometry3<f64>)>,
    cam: &str,
    lidar: &str,
) -> Option<RigidTransform> {
    match (edges.get(lidar), edges.get(cam)) {
        (Some((parent, t)), _) if parent == cam => return Some(*t),
        (_, Some((parent, t))) if parent == lidar => return Some(t.inverse()),
        _ => {}
    }
    let to_root = |frame: &str| {
        let (mut f, mut t) = (frame.to_string(), Isometry3::identity());
        // A cycle in a broken tree ends the walk after as many steps as there are edges.
        for _ in 0..=edges.len() {
            let Some((parent, e)) = edges.get(&f) else { break };
            t = e * t;
            f = parent.clone();
        }
        (f, t)
    };
    let ((root_c, t_c), (root_l, t_l)) = (to_root(cam), to_root(lidar));
    (root_c == root_l && (edges.contains_key(cam) || edges.contains_key(lidar)))
        .then(|| t_c.inverse() * t_l)
}

/// A LiDAR frame from a PointCloud2 with x, y, z (float32) and, if present, intensity (float32)
/// and each point's absolute time in ns (float64 `timestamp`, the Livox driver's layout).
fn cloud(m: &ros2::PointCloud2, duration_s: f64) -> Result<PointCloud, String> {
    if m.is_bigendian {
        return Err("big-endian points are not supported".into());
    }
    let field = |name: &str, datatype: u8| {
        m.fields
            .iter()
            .find(|f| f.name == name && f.datatype == datatype)
            .map(|f| f.offset as usize)
    };
    let (Some(x), Some(y), Some(z)) =
        (field("x", ros2::FLOAT32), field("y", ros2::FLOAT32), field("z", ros2::FLOAT32))
    else {
        return Err("expected float32 fields x, y and z".into());
    };
    let (intensity, time) = (field("intensity", ros2::FLOAT32), field("timestamp", ros2::FLOAT64));
    let (step, n) = (m.point_step as usize, (m.width * m.height) as usize);
    let widest =
        [Some(x + 4), Some(y + 4), Some(z + 4), intensity.map(|o| o + 4), time.map(|o| o + 8)]
            .into_iter()
            .flatten()
            .max()
            .unwrap_or(0);
    if widest > step || m.data.len() < n * step {
        return Err(format!(
            "{n} points of {step} bytes need {} bytes; the message has {}",
            n * step,
            m.data.len()
        ));
    }
    let base_ns = m.header.stamp.ns();
    let f32_at = |p: &[u8], o: usize| f32::from_le_bytes(p[o..o + 4].try_into().expect("4 bytes"));
    let points = m.data.chunks_exact(step).take(n).map(|p| LidarPoint {
        p: Point3::new(f32_at(p, x), f32_at(p, y), f32_at(p, z)),
        offset_s: time.map_or(0.0, |o| {
            ((f64::from_le_bytes(p[o..o + 8].try_into().expect("8 bytes")) - base_ns as f64) / 1e9)
                as f32
        }),
        intensity: intensity.map_or(0, |o| f32_at(p, o).clamp(0.0, 255.0) as u8),
    });
    Ok(PointCloud {
        stamp_s: to_s(base_ns),
        duration_s,
        points: points.filter(|q| q.p.coords.iter().all(|v| v.is_finite())).collect(),
    })
}

fn depth_image(m: &ros2::Image) -> Result<DepthImage, String> {
    let n = (m.width * m.height) as usize;
    let depth_mm: Vec<u16> = match m.encoding.as_str() {
        "16UC1" | "mono16" if m.data.len() >= n * 2 => {
            m.data.chunks_exact(2).take(n).map(|b| u16::from_le_bytes([b[0], b[1]])).collect()
        }
        "32FC1" if m.data.len() >= n * 4 => m
            .data
            .chunks_exact(4)
            .take(n)
            .map(|b| {
                (f32::from_le_bytes(b.try_into().expect("4 bytes")) * 1000.0).clamp(0.0, 65535.0)
                    as u16
            })
            .collect(),
        e => {
            return Err(format!(
                "expected a 16UC1 (mm) or 32FC1 (m) depth image of {}x{}; found {e} with {} bytes",
                m.width,
                m.height,
                m.data.len()
            ));
        }
    };
    Ok(DepthImage {
        stamp_s: to_s(m.header.stamp.ns()),
        width: m.width,
        height: m.height,
        depth_mm,
    })
}

fn color_image(m: &ros2::Image) -> Result<ColorImage, String> {
    let n = (m.width * m.height) as usize;
    let rgb = match m.encoding.as_str() {
        "rgb8" if m.data.len() >= n * 3 => m.data[..n * 3].to_vec(),
        "bgr8" if m.data.len() >= n * 3 => {
            m.data[..n * 3].chunks_exact(3).flat_map(|c| [c[2], c[1], c[0]]).collect()
        }
        e => {
            return Err(format!(
                "expected an rgb8 or bgr8 image of {}x{}; found {e} with {} bytes",
                m.width,
                m.height,
                m.data.len()
            ));
        }
    };
    Ok(ColorImage { stamp_s: to_s(m.header.stamp.ns()), width: m.width, height: m.height, rgb })
}

/// The item stamped nearest `stamp_ns`, if within `within_ns`.
fn nearest<T>(items: &VecDeque<(i64, T)>, stamp_ns: i64, within_ns: i64) -> Option<&T> {
    items
        .iter()
        .min_by_key(|(s, _)| (s - stamp_ns).abs())
        .filter(|(s, _)| (s - stamp_ns).abs() <= within_ns)
        .map(|(_, x)| x)
}

/// The truth at time t: the sample stamped t, else linear between its neighbours.
fn truth_at(samples: &[(i64, Isometry3<f64>)], t_ns: i64) -> Option<Isometry3<f64>> {
    let i = samples.partition_point(|(s, _)| *s < t_ns);
    match (samples.get(i), i.checked_sub(1).and_then(|j| samples.get(j))) {
        (Some((s, p)), _) if *s == t_ns => Some(*p),
        (Some((s1, p1)), Some((s0, p0))) => {
            let a = (t_ns - s0) as f64 / (s1 - s0) as f64;
            let tr = p0.translation.vector.lerp(&p1.translation.vector, a);
            Some(Isometry3::from_parts(tr.into(), p0.rotation.slerp(&p1.rotation, a)))
        }
        _ => None,
    }
}

/// What `track` reports: the score (with truth) and the per-frame trace.
pub struct Tracked {
    pub score: Option<sim::score::TrackerScore>,
    pub samples: Vec<sim::scorer::TrackSample>,
    pub frames: u64,
    /// Boxes applied, and boxes dropped for want of a depth image near their image's stamp.
    pub boxes: u64,
    pub without_depth: u64,
    pub source: &'static str,
}

/// The topics file, and the topic keys it names (those topics must be in the bag).
fn read_topics_file(path: Option<&Path>) -> Result<(TopicsFile, Vec<String>), CliError> {
    let Some(p) = path else { return Ok((TopicsFile::default(), vec![])) };
    let text = std::fs::read_to_string(p)
        .map_err(|e| bad(format!("{}: cannot read the topics file ({e})", p.display())))?;
    let cfg = toml::from_str(&text).map_err(|e| bad(format!("{}: {e}", p.display())))?;
    let table: toml::Table =
        toml::from_str(&text).map_err(|e| bad(format!("{}: {e}", p.display())))?;
    Ok((
        cfg,
        table
            .get("topics")
            .and_then(|t| t.as_table())
            .map_or(vec![], |t| t.keys().cloned().collect()),
    ))
}

/// The tracker's settings: the topics file's `[tracker]` laid over the run's (the bag's metadata
/// `tandem.tracker`), so that one key changes one thing; either alone; else the defaults.
fn tracker_settings(
    file: &Path,
    metadata: Option<&String>,
    keys: Option<&toml::Table>,
    topics_file: Option<&Path>,
) -> Result<FusionConfig, CliError> {
    let in_metadata = |msg: String| {
        bad(format!(
            "{}: metadata tandem.tracker is not a tracker's settings ({msg})",
            file.display()
        ))
    };
    let mut root = toml::Table::new();
    if let Some(text) = metadata {
        root.insert(
            "tracker".into(),
            toml::Value::Table(toml::from_str(text).map_err(|e| in_metadata(e.to_string()))?),
        );
    }
    let where_ = topics_file.map_or(String::new(), |p| p.display().to_string());
    if let Some(keys) = keys {
        sim::scenario::lay_over(
            &mut root,
            &toml::Table::from_iter([("tracker".to_string(), toml::Value::Table(keys.clone()))]),
        )
        .map_err(|(path, msg)| {
            bad(format!("{where_}: {}: {msg}", sim::scenario::key_string(&path)))
        })?;
    }
    let tracker = toml::Value::Table(
        root.remove("tracker").and_then(|t| t.as_table().cloned()).unwrap_or_default(),
    );
    serde_path_to_error::deserialize(tracker).map_err(|e| {
        let key = e.path().to_string();
        let msg = e.into_inner().to_string();
        match (keys, metadata) {
            (Some(_), Some(_)) => {
                bad(format!("{where_}: tracker.{key}: {msg} (laid over the run's [tracker])"))
            }
            (Some(_), None) => bad(format!("{where_}: tracker.{key}: {msg}")),
            (None, _) => in_metadata(format!("tracker.{key}: {msg}")),
        }
    })
}

/// T_cam_lidar: the topics file's extrinsic file, else from /tf_static.
fn bag_extrinsic(bag: &Bag, cfg: &TopicsFile, base: &Path) -> Result<RigidTransform, CliError> {
    if let Some(f) = &cfg.extrinsic {
        let f = base.join(f);
        return tracker::extrinsic::ExtrinsicFile::load(&f)
            .map_err(|e| bad(format!("extrinsic {}: {e}", f.display())));
    }
    let mut edges = HashMap::new();
    for m in bag.kept.iter().filter(|m| m.topic == cfg.topics.tf_static) {
        let tf: ros2::TfMessage = bag.decode(m)?;
        for e in tf.transforms {
            let tr = e.transform;
            edges.insert(
                e.child_frame_id,
                (
                    e.header.frame_id,
                    iso(&ros2::Pose { position: tr.translation, orientation: tr.rotation }),
                ),
            );
        }
    }
    let (cam, lidar) = (&cfg.frames.camera, &cfg.frames.lidar);
    extrinsic(&edges, cam, lidar).ok_or_else(|| bad(format!("{}: no transform between {cam} and {lidar} (frames.camera, frames.lidar) in {} (topics.tf_static); give `extrinsic = FILE` in the topics file", bag.path.display(), cfg.topics.tf_static)))
}

pub fn track(file: &Path, topics_file: Option<&Path>) -> Result<Tracked, CliError> {
    let (cfg, named) = read_topics_file(topics_file)?;
    let named = |key: &str| named.iter().any(|k| k == key);
    let base = topics_file.and_then(Path::parent).unwrap_or(Path::new("."));
    let bytes = std::fs::read(file)
        .map_err(|e| bad(format!("{}: cannot read the MCAP file ({e})", file.display())))?;
    let t = &cfg.topics;
    let bag =
        Bag::read(file, &bytes, &[&t.camera_info, &t.tf_static, &t.truth_drone, &t.truth_camera])?;
    bag.topic("lidar", &t.lidar, &ros2::POINT_CLOUD2, true, true)?;
    bag.topic("camera_info", &t.camera_info, &ros2::CAMERA_INFO, true, true)?;
    let has_boxes = bag.topic(
        "detections",
        &t.detections,
        &ros2::DETECTION2D_ARRAY,
        false,
        named("detections"),
    )?;
    let has_pose = bag.topic("pose", &t.pose, &ros2::POSE_STAMPED, false, named("pose"))?;
    let has_truth =
        bag.topic("truth_drone", &t.truth_drone, &ros2::POSE_STAMPED, false, named("truth_drone"))?
            & bag.topic(
                "truth_camera",
                &t.truth_camera,
                &ros2::POSE_STAMPED,
                false,
                named("truth_camera"),
            )?;
    let tracker_cfg =
        tracker_settings(file, bag.metadata.get("tracker"), cfg.tracker.as_ref(), topics_file)?;
    tracker_cfg.validate().map_err(|(key, msg)| bad(format!("tracker.{key}: {msg}")))?;
    let needs_depth = tracker_cfg.mode != Mode::LidarOnly;
    if needs_depth {
        bag.topic("depth", &t.depth, &ros2::IMAGE, true, true)?;
    }
    if !has_boxes {
        bag.topic("color", &t.color, &ros2::IMAGE, true, true)?;
    }
    if tracker_cfg.frame == Frame::World && !has_pose {
        return Err(bad(format!(
            "{}: the world-frame tracker needs the camera's pose, and topic {} (topics.pose) is not in the file; set tracker.frame = \"camera\" or name the pose topic",
            file.display(),
            t.pose
        )));
    }
    let lidar_hz = cfg.lidar_hz.or(bag.meta("lidar_hz")?).unwrap_or(10.0);
    let false_lock_m = cfg.false_lock_m.or(bag.meta("false_lock_m")?).unwrap_or(0.5);
    let confidence_gate =
        cfg.detector.confidence_gate.or(bag.meta("confidence_gate")?).unwrap_or(0.9);
    if !(lidar_hz.is_finite() && lidar_hz > 0.0) {
        return Err(bad(format!("lidar_hz: expected a positive rate, found {lidar_hz}")));
    }

    // Intrinsics and the extrinsic come first: the tracker cannot start without them.
    let info: ros2::CameraInfo =
        bag.decode(bag.kept.iter().find(|m| m.topic == t.camera_info).expect("checked above"))?;
    let k = CameraIntrinsics {
        width: info.width,
        height: info.height,
        fx: info.k[0],
        fy: info.k[4],
        cx: info.k[2],
        cy: info.k[5],
    };
    let t_cam_lidar = bag_extrinsic(&bag, &cfg, base)?;
    let truth = |name: &str| -> Result<Vec<(i64, Isometry3<f64>)>, CliError> {
        let mut v = Vec::new();
        for m in bag.kept.iter().filter(|m| has_truth && m.topic == name) {
            let p: ros2::PoseStamped = bag.decode(m)?;
            v.push((p.header.stamp.ns(), iso(&p.pose)));
        }
        v.sort_by_key(|s| s.0);
        Ok(v)
    };
    let (truth_drone, truth_camera) = (truth(&t.truth_drone)?, truth(&t.truth_camera)?);
    let mut detector = if has_boxes {
        None
    } else {
        let model = cfg.detector.model.as_ref().map_or_else(
            || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/uav_detector.onnx"),
            |m| base.join(m),
        );
        Some(
            YoloDetector::load(&model, &sim::detector::ort_library(), cfg.detector.learned.clone())
                .map_err(|e| bad(format!("detector.model {}: {e}", model.display())))?,
        )
    };

    let mode = tracker_cfg.mode;
    // The LiDAR's blind zone: the tandem run's, else the Avia's.
    let blind_zone_m = bag.meta("lidar_blind_zone_m")?.unwrap_or(tracker::sensors::AVIA_BLIND_ZONE_M);
    let mut fusion = Fusion::new(tracker_cfg, k, t_cam_lidar).with_lidar_blind_zone(blind_zone_m);
    let mut scorer = TrackerScorer::new(false_lock_m);
    let mut depth: VecDeque<(i64, DepthImage)> = VecDeque::new();
    // The learned detector's boxes, due at a log time: (due, image stamp, box).
    let mut due: VecDeque<(u64, i64, Detection)> = VecDeque::new();
    let mut next_image_ns = 0u64;
    let (mut frames, mut boxes, mut without_depth) = (0u64, 0u64, 0u64);
    let mut apply = |fusion: &mut Fusion,
                     scorer: &mut TrackerScorer,
                     depth: &VecDeque<(i64, DepthImage)>,
                     stamp_ns: i64,
                     d: Detection| {
        // The depth image of the box's image: the one nearest its stamp (aligned depth may be
        // stamped by the depth sensor, a few ms off the colour frame).
        let image_depth = nearest(depth, stamp_ns, DEPTH_MATCH_NS);
        if needs_depth && image_depth.is_none() {
            without_depth += 1;
            return;
        }
        fusion.on_box(d.bbox, to_s(stamp_ns), image_depth.filter(|_| needs_depth).cloned());
        scorer.detection();
        boxes += 1;
    };
    let (mut first, mut last) = (None, 0);
    bag.replay(|m| {
        first.get_or_insert(m.log_time);
        last = m.log_time;
        let topic = m.topic.as_str();
        if topic == t.pose && has_pose && fusion.cfg.frame == Frame::World {
            let p: ros2::PoseStamped = bag.decode(m)?;
            fusion.on_pose(to_s(p.header.stamp.ns()), iso(&p.pose));
        } else if topic == t.depth && needs_depth {
            let image: ros2::Image = bag.decode(m)?;
            let d = depth_image(&image)
                .map_err(|e| bad(format!("{}: topic {}: {e}", file.display(), t.depth)))?;
            let stamp = image.header.stamp.ns();
            depth.retain(|(s, _)| *s > stamp - 2_000_000_000);
            depth.push_back((stamp, d));
        } else if topic == t.detections && has_boxes {
            let a: ros2::Detection2DArray = bag.decode(m)?;
            let dets: Vec<Detection> = a
                .detections
                .iter()
                .map(|d| {
                    let best = d
                        .results
                        .iter()
                        .max_by(|x, y| x.hypothesis.score.total_cmp(&y.hypothesis.score));
                    let b = d.bbox;
                    Detection {
                        class: Class::Uav,
                        confidence: best.map_or(1.0, |h| h.hypothesis.score),
                        bbox: BBox::from_center_size(
                            b.center.position.x,
                            b.center.position.y,
                            b.size_x,
                            b.size_y,
                        ),
                    }
                })
                .collect();
            if let Some(d) = gate(&dets, confidence_gate) {
                apply(&mut fusion, &mut scorer, &depth, a.header.stamp.ns(), d);
            }
        } else if topic == t.color && !has_boxes && m.log_time >= next_image_ns {
            let image: ros2::Image = bag.decode(m)?;
            let img = color_image(&image)
                .map_err(|e| bad(format!("{}: topic {}: {e}", file.display(), t.color)))?;
            let yolo = detector.as_mut().expect("made when no boxes are recorded");
            if let Some(d) = gate(&yolo.detect(&img), confidence_gate) {
                due.push_back((
                    m.log_time + tracker::stamp::to_ns(cfg.detector.latency_s) as u64,
                    image.header.stamp.ns(),
                    d,
                ));
            }
            if cfg.detector.rate_hz > 0.0 {
                next_image_ns = m.log_time + (1e9 / cfg.detector.rate_hz) as u64;
            }
        } else if topic == t.lidar {
            while due.front().is_some_and(|(at, _, _)| *at <= m.log_time) {
                let (_, stamp, d) = due.pop_front().expect("front exists");
                apply(&mut fusion, &mut scorer, &depth, stamp, d);
            }
            let c = cloud(&bag.decode(m)?, 1.0 / lidar_hz).map_err(|e| {
                bad(format!(
                    "{}: topic {}, message at {} ns: {e}",
                    file.display(),
                    t.lidar,
                    m.log_time
                ))
            })?;
            let est = fusion.on_lidar(&c);
            frames += 1;
            let t_ns = m.log_time as i64;
            if let (Some(drone), Some(cam)) =
                (truth_at(&truth_drone, t_ns), truth_at(&truth_camera, t_ns))
            {
                scorer.frame(to_s(t_ns), &est, &cam, &Vector3::from(drone.translation.vector));
            }
        }
        Ok(())
    })?;
    let duration_s = bag.meta("duration_s")?.unwrap_or(to_s((last - first.unwrap_or(0)) as i64));
    let source = if has_boxes { "recorded boxes" } else { "the learned detector" };
    let scored = scorer.lidar_frames() > 0;
    Ok(Tracked {
        score: scored.then(|| {
            scorer.score(sim::run::mode_name(mode), duration_s, lidar_hz, fusion.reinit_count)
        }),
        samples: scorer.samples().to_vec(),
        frames,
        boxes,
        without_depth,
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An MCAP in memory with one PoseStamped topic logged at these times, in this order.
    fn bag_bytes(log_times_ms: &[u64]) -> Vec<u8> {
        let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
        let schema = w
            .add_schema(ros2::POSE_STAMPED.name, "ros2msg", ros2::POSE_STAMPED.schema().as_bytes())
            .unwrap();
        let ch = w.add_channel(schema, "/p", "cdr", &BTreeMap::new()).unwrap();
        for (i, &ms) in log_times_ms.iter().enumerate() {
            let msg = ros2::PoseStamped {
                header: ros2::Header::default(),
                pose: ros2::Pose {
                    position: ros2::Vector3 { x: i as f64, ..Default::default() },
                    ..Default::default()
                },
            };
            let h = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: ms * 1_000_000,
                publish_time: ms * 1_000_000,
            };
            w.write_to_known_channel(&h, &ros2::encode(&msg)).unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    fn order(bytes: &[u8]) -> Result<Vec<u64>, String> {
        let text = |e: CliError| match e {
            CliError::BadInput(e) | CliError::Failed(e) => e.to_string(),
        };
        let bag = Bag::read(Path::new("t.mcap"), bytes, &[]).map_err(text)?;
        let mut seen = vec![];
        bag.replay(|m| {
            seen.push(m.log_time / 1_000_000);
            Ok(())
        })
        .map_err(text)?;
        Ok(seen)
    }

    #[test]
    fn messages_are_replayed_in_log_time_order_within_the_window() {
        // Interleaved threads a few ms apart, ties kept in file order.
        assert_eq!(
            order(&bag_bytes(&[0, 30, 10, 20, 20, 1500, 1200, 2600])).unwrap(),
            [0, 10, 20, 20, 30, 1200, 1500, 2600]
        );
        let late = order(&bag_bytes(&[0, 1500, 3000, 1000])).unwrap_err();
        assert!(
            late.contains("message at 1000000000 ns is logged over 1 s after a later one"),
            "{late}"
        );
    }

    #[test]
    fn a_box_takes_the_depth_image_stamped_nearest_its_image() {
        let depth: VecDeque<(i64, &str)> = [(0, "a"), (33_000_000, "b"), (66_000_000, "c")].into();
        assert_eq!(nearest(&depth, 33_000_000, DEPTH_MATCH_NS), Some(&"b"), "the same stamp");
        assert_eq!(nearest(&depth, 36_000_000, DEPTH_MATCH_NS), Some(&"b"), "3 ms off");
        assert_eq!(nearest(&depth, 120_000_000, DEPTH_MATCH_NS), None, "none near");
    }

    #[test]
    fn the_extrinsic_comes_from_tf_static_directly_or_through_a_common_parent() {
        let t_cl = Isometry3::from_parts(
            Translation3::new(0.1, -0.02, 0.03),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
        );
        let direct = HashMap::from([("lidar".to_string(), ("cam".to_string(), t_cl))]);
        assert_eq!(extrinsic(&direct, "cam", "lidar"), Some(t_cl));
        assert_eq!(extrinsic(&direct, "lidar", "cam"), Some(t_cl.inverse()));
        let base_cam = Isometry3::from_parts(
            Translation3::new(0.2, 0.0, 0.5),
            UnitQuaternion::from_euler_angles(-1.57, 0.0, -1.57),
        );
        let tree = HashMap::from([
            ("cam".to_string(), ("base_link".to_string(), base_cam)),
            ("lidar".to_string(), ("base_link".to_string(), base_cam * t_cl)),
        ]);
        let t = extrinsic(&tree, "cam", "lidar").unwrap();
        assert!(
            (t.translation.vector - t_cl.translation.vector).norm() < 1e-12
                && t.rotation.angle_to(&t_cl.rotation) < 1e-12
        );
        assert_eq!(extrinsic(&tree, "cam", "radar"), None);
    }
}
