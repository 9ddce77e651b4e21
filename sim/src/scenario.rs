//! Scenario files (TOML): the scene, the run's length and rates, the seed, the drone's flight, the
//! UGV's start and scripted twists, and where the sensor head rides. Unknown keys, wrong types and
//! out-of-range values are errors naming the file, the key and what was expected.
use std::path::{Path, PathBuf};

use nalgebra::{Vector2, Vector3, Vector4};
use serde::Deserialize;
use tracker::follow::{FollowConfig, Twist};
use tracker::fusion::{FusionConfig, Mode};
use tracker::kalman::ProcessNoise;
use tracker::roi::RoiConfig;

use crate::calibration::CalibrationConfig;
use crate::camera::CameraSpec;
use crate::detector::{DetectorKind, DetectorSpec};
use crate::error::{Error, Result};
use crate::pose::PoseSourceSpec;
use crate::lidar::pattern::{ScanPattern, default_recorded_file, read_npy_pattern};
use crate::lidar::{LidarSpec, PatternKind, Rosette};
use crate::rig::{Aim, Handheld};
use crate::uav::pilot::{PilotSpec, pilot};
use crate::uav::replay::{Replay, ReplaySpec};
use crate::uav::trajectory::{Circle, Figure8, Piecewise, Trajectory};
use crate::ugv::{DriveLimits, TwistProfile};

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// MJCF scene, relative to the scenario file.
    pub scene: String,
    pub duration_s: f64,
    #[serde(default = "default_physics_hz")]
    pub physics_hz: f64,
    pub seed: u64,
    pub uav: UavConfig,
    pub ugv: UgvConfig,
    #[serde(default)]
    pub rig: RigConfig,
    #[serde(default)]
    pub lidar: LidarSpec,
    #[serde(default)]
    pub camera: CameraSpec,
    /// Which measurements the tracker uses: `fusion` (the paper), `camera-only`, `lidar-only`.
    #[serde(default)]
    pub mode: Mode,
    #[serde(default)]
    pub detector: DetectorSpec,
    #[serde(default)]
    pub tracker: TrackerConfig,
    #[serde(default)]
    pub follow: FollowConfigToml,
    /// Sensors that fall silent for a while (`[[dropout]] sensor = "lidar", from_s, to_s`).
    #[serde(default)]
    pub dropout: Vec<Dropout>,
    /// The board poses of a calibration run (`tandem calibrate`).
    pub calibration: Option<CalibrationConfig>,
    /// How the run is scored.
    #[serde(default)]
    pub score: ScoreConfig,
    /// Thresholds on score keys, e.g. `"tracker.rmse_3d_m" = "<= 0.03"`; they set the exit code.
    #[serde(default)]
    pub expect: std::collections::BTreeMap<String, String>,
}

/// How the tracker is scored against the truth.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ScoreConfig {
    /// An estimate farther than this from the drone counts as a false lock (m; default 0.5).
    pub false_lock_m: f64,
}

impl Default for ScoreConfig {
    fn default() -> Self {
        ScoreConfig { false_lock_m: 0.5 }
    }
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Sensor {
    Lidar,
    Camera,
}

/// A sensor publishing nothing in [from_s, to_s): a cable pulled, a driver restarting.
#[derive(Debug, Clone, Copy, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Dropout {
    pub sensor: Sensor,
    pub from_s: f64,
    pub to_s: f64,
}

impl Dropout {
    /// Whether this dropout silences `sensor` at time t.
    pub fn covers(&self, sensor: Sensor, t: f64) -> bool {
        self.sensor == sensor && self.from_s <= t && t < self.to_s
    }
}

fn default_physics_hz() -> f64 {
    500.0
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum TrajectoryKind {
    Hover,
    Circle,
    Figure8,
    Climb,
    Waypoints,
    Pilot,
    Replay,
}

impl TrajectoryKind {
    pub fn key(self) -> &'static str {
        match self {
            TrajectoryKind::Hover => "hover",
            TrajectoryKind::Circle => "circle",
            TrajectoryKind::Figure8 => "figure8",
            TrajectoryKind::Climb => "climb",
            TrajectoryKind::Waypoints => "waypoints",
            TrajectoryKind::Pilot => "pilot",
            TrajectoryKind::Replay => "replay",
        }
    }
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct UavConfig {
    pub trajectory: TrajectoryKind,
    /// Where the drone starts, hovering; default: where its reference starts.
    pub start: Option<[f64; 3]>,
    #[serde(default)]
    pub yaw_deg: f64,
    pub hover: Option<HoverConfig>,
    pub circle: Option<CircleConfig>,
    pub figure8: Option<Figure8Config>,
    pub climb: Option<ClimbConfig>,
    pub waypoints: Option<WaypointsConfig>,
    pub pilot: Option<PilotConfig>,
    pub replay: Option<ReplayConfig>,
    #[serde(default)]
    pub wind: WindConfig,
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HoverConfig {
    pub position: [f64; 3],
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CircleConfig {
    pub center: [f64; 2],
    pub radius_m: f64,
    pub speed_mps: f64,
    pub height_m: f64,
    #[serde(default)]
    pub clockwise: bool,
    #[serde(default)]
    pub start_angle_deg: f64,
    #[serde(default = "default_ramp_s")]
    pub ramp_s: f64,
}

fn default_ramp_s() -> f64 {
    2.0
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Figure8Config {
    pub center: [f64; 3],
    pub length_m: f64,
    pub width_m: f64,
    pub speed_mps: f64,
    #[serde(default = "default_ramp_s")]
    pub ramp_s: f64,
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ClimbConfig {
    pub position: [f64; 2],
    pub low_m: f64,
    pub high_m: f64,
    pub speed_mps: f64,
    #[serde(default = "default_hold_s")]
    pub hold_s: f64,
}

fn default_hold_s() -> f64 {
    1.0
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WaypointsConfig {
    pub points: Vec<[f64; 3]>,
    pub speed_mps: f64,
    #[serde(default)]
    pub hold_s: f64,
    /// Fly the list again and again until the run ends.
    #[serde(default, rename = "loop")]
    pub repeat: bool,
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PilotConfig {
    pub box_min: [f64; 3],
    pub box_max: [f64; 3],
    pub max_speed_mps: f64,
    #[serde(default = "default_yaw_step")]
    pub max_yaw_step_deg: f64,
}

fn default_yaw_step() -> f64 {
    60.0
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    /// CSV of x,y,z rows in metres, relative to the scenario file.
    pub file: String,
    /// The rate the rows were logged at.
    pub rate_hz: f64,
    #[serde(default)]
    pub offset: [f64; 3],
    #[serde(default = "default_jump_m")]
    pub jump_m: f64,
    #[serde(default = "default_replay_speed")]
    pub max_speed_mps: f64,
    #[serde(default = "default_smooth_s")]
    pub smooth_s: f64,
    #[serde(default = "default_transfer_speed")]
    pub transfer_speed_mps: f64,
    #[serde(default = "default_settle_s")]
    pub settle_s: f64,
}

fn default_jump_m() -> f64 {
    0.5
}
fn default_replay_speed() -> f64 {
    1.5
}
fn default_smooth_s() -> f64 {
    0.2
}
fn default_transfer_speed() -> f64 {
    1.0
}
fn default_settle_s() -> f64 {
    1.0
}

/// Wind as the airframe's linear drag sees it: a mean and a seeded Ornstein–Uhlenbeck gust.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WindConfig {
    #[serde(default)]
    pub mean_mps: [f64; 3],
    #[serde(default)]
    pub gust_mps: f64,
    #[serde(default = "default_gust_time")]
    pub gust_time_s: f64,
}

fn default_gust_time() -> f64 {
    2.0
}

impl Default for WindConfig {
    fn default() -> Self {
        WindConfig { mean_mps: [0.0; 3], gust_mps: 0.0, gust_time_s: default_gust_time() }
    }
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct UgvConfig {
    /// x, y (m) and heading (degrees).
    pub start: [f64; 3],
    #[serde(default)]
    pub twist: Vec<TwistStep>,
    #[serde(default = "default_slip_factor")]
    pub slip_factor: f64,
    #[serde(default)]
    pub limits: DriveLimits,
}

/// The skid-steer effective-track factor of the drive's feed-forward, identified on the scenes'
/// ground: 3.0 at (0.5 m/s, 0.5 rad/s), 3.2 turning in place (see sim/src/ugv.rs).
fn default_slip_factor() -> f64 {
    3.0
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TwistStep {
    pub at_s: f64,
    pub v_mps: f64,
    pub w_radps: f64,
}

#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Mount {
    #[default]
    Ugv,
    Handheld,
}

#[derive(Debug, Clone, Default, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    #[serde(default)]
    pub mount: Mount,
    pub handheld: Option<HandheldConfig>,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum AimKind {
    Drone,
    Fixed,
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HandheldConfig {
    pub path: Vec<[f64; 3]>,
    pub speed_mps: f64,
    #[serde(default)]
    pub hold_s: f64,
    pub aim: AimKind,
    #[serde(default = "default_lag")]
    pub lag_s: f64,
    #[serde(default)]
    pub yaw_deg: f64,
    #[serde(default)]
    pub pitch_deg: f64,
}

fn default_lag() -> f64 {
    0.3
}

#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum NoiseKind {
    /// The authors' code: Q fixed per step.
    #[default]
    Paper,
    WhiteAcceleration,
}

/// The tracker (Algorithm 1). Defaults: the paper's values, the authors' code where it is silent.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    pub enabled: bool,
    pub tau: f64,
    pub min_lidar_points: usize,
    pub surface_offset_m: f64,
    pub process_noise: NoiseKind,
    pub q_pos: f64,
    pub q_vel: f64,
    pub sigma_a: f64,
    pub r: f64,
    pub search_radius_m: f64,
    pub cluster_tolerance_m: f64,
    pub cluster_min_points: usize,
    pub cluster_max_points: usize,
    pub gate_m2: f64,
    pub max_failures: u32,
    pub latency_aware: bool,
    /// The camera–LiDAR extrinsic file (`tandem calibrate` writes one), relative to the scenario;
    /// without it, or with "truth", the tracker is given the simulator's true extrinsic.
    pub extrinsic: Option<String>,
    /// Error added to the extrinsic the tracker is given (roll, pitch, yaw).
    pub extrinsic_rotation_error_deg: [f64; 3],
    pub extrinsic_translation_error_m: [f64; 3],
}

impl Default for TrackerConfig {
    fn default() -> Self {
        let f = FusionConfig::default();
        TrackerConfig {
            enabled: false,
            tau: f.roi.tau,
            min_lidar_points: f.roi.min_lidar_points,
            surface_offset_m: f.roi.surface_offset_m,
            process_noise: NoiseKind::Paper,
            q_pos: 0.01,
            q_vel: 5.0,
            sigma_a: 3.0,
            r: f.r,
            search_radius_m: f.search_radius_m,
            cluster_tolerance_m: f.cluster_tolerance_m,
            cluster_min_points: f.cluster_min_points,
            cluster_max_points: f.cluster_max_points,
            gate_m2: f.gate_m2,
            max_failures: f.max_failures,
            latency_aware: false,
            extrinsic: None,
            extrinsic_rotation_error_deg: [0.0; 3],
            extrinsic_translation_error_m: [0.0; 3],
        }
    }
}

/// Following: the UGV drives after the estimate instead of the scripted twists.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FollowConfigToml {
    pub enabled: bool,
    pub kp_distance: f64,
    pub ki_distance: f64,
    pub kp_yaw: f64,
    pub ki_yaw: f64,
    pub standoff_m: f64,
    pub stop_radius_m: f64,
    pub turn_in_place_deg: f64,
    pub max_speed_mps: f64,
    pub max_yaw_rate_radps: f64,
    /// `[follow.pose_source]`: where the UGV believes it is (default: VICON).
    pub pose_source: PoseSourceSpec,
}

impl Default for FollowConfigToml {
    fn default() -> Self {
        let f = FollowConfig::default();
        FollowConfigToml {
            enabled: false,
            kp_distance: f.kp_distance,
            ki_distance: f.ki_distance,
            kp_yaw: f.kp_yaw,
            ki_yaw: f.ki_yaw,
            standoff_m: f.standoff_m,
            stop_radius_m: f.stop_radius_m,
            turn_in_place_deg: f.turn_in_place_rad.to_degrees(),
            max_speed_mps: f.max_speed_mps,
            max_yaw_rate_radps: f.max_yaw_rate_radps,
            pose_source: PoseSourceSpec::default(),
        }
    }
}

/// The F330's top speed, about 15 m/s: no flight, transfer or wind beyond it.
pub const MAX_UAV_SPEED_MPS: f64 = 15.0;

/// A loaded, validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub file: PathBuf,
    pub name: String,
    pub cfg: ScenarioConfig,
    /// The keys set by overlays and `--set`, in order, with where they came from.
    origins: Vec<(String, PathBuf)>,
}

/// A key as its segments: `uav.circle.radius_m`, or `expect."uav.max_error_m"` with a quoted
/// segment that holds dots.
pub type KeyPath = Vec<String>;

/// Reads a key written as in TOML (dotted, segments quoted where they hold dots) by TOML's rules.
pub fn parse_key(key: &str) -> std::result::Result<KeyPath, String> {
    let bad = || format!("`{key}`: expected a dotted key such as uav.circle.radius_m");
    let table: toml::Table = format!("{key} = 0").parse().map_err(|_| bad())?;
    let (mut path, mut t) = (Vec::new(), &table);
    loop {
        let mut entries = t.iter();
        let (Some((k, v)), None) = (entries.next(), entries.next()) else { return Err(bad()) };
        path.push(k.clone());
        match v {
            toml::Value::Table(inner) => t = inner,
            toml::Value::Integer(0) => return Ok(path),
            _ => return Err(bad()),
        }
    }
}

/// A key path as it is written in TOML (segments that are not bare keys quoted).
pub fn key_string(path: &[String]) -> String {
    let bare = |k: &str| !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    path.iter().map(|k| if bare(k) { k.clone() } else { format!("{k:?}") }).collect::<Vec<_>>().join(".")
}

/// Parses `KEY=VALUE`; the value is read as a TOML value, or as a string if it is not one.
fn parse_override(s: &str) -> std::result::Result<(KeyPath, toml::Value), String> {
    let (key, value) = s.split_once('=').ok_or_else(|| format!("`{s}`: expected KEY=VALUE"))?;
    let path = parse_key(key.trim())?;
    let value = value.trim();
    let parsed = format!("v = {value}").parse::<toml::Table>().ok().and_then(|mut t| t.remove("v"));
    Ok((path, parsed.unwrap_or_else(|| toml::Value::String(value.to_string()))))
}

/// The leaves of a TOML table as key paths (arrays are leaves).
fn leaves(prefix: &[String], v: &toml::Value, out: &mut Vec<(KeyPath, toml::Value)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                leaves(&[prefix, std::slice::from_ref(k)].concat(), v, out);
            }
        }
        leaf => out.push((prefix.to_vec(), leaf.clone())),
    }
}

/// Sets the value at a key path, making the tables on the way.
pub fn set_path(table: &mut toml::Table, path: &[String], value: toml::Value) -> std::result::Result<(), String> {
    let (last, parents) = path.split_last().ok_or("empty key")?;
    let mut t = table;
    for (i, p) in parents.iter().enumerate() {
        let entry = t.entry(p.clone()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry.as_table_mut().ok_or_else(|| format!("`{}` is not a table", key_string(&parents[..=i])))?;
    }
    t.insert(last.clone(), value);
    Ok(())
}

/// Keys that moved into the owners' types, and where to: a file, overlay or `--set` with an old
/// key is told the new one.
const RENAMED: &[(&str, &str)] = &[
    ("camera.width", "camera.intrinsics.width"),
    ("camera.height", "camera.intrinsics.height"),
    ("camera.fx", "camera.intrinsics.fx"),
    ("camera.fy", "camera.intrinsics.fy"),
    ("camera.cx", "camera.intrinsics.cx"),
    ("camera.cy", "camera.intrinsics.cy"),
    ("camera.depth_subpixel", "camera.depth.subpixel"),
    ("camera.depth_baseline_m", "camera.depth.baseline_m"),
    ("camera.depth_focal_px", "camera.depth.depth_focal_px"),
    ("camera.depth_min_m", "camera.depth.min_range_m"),
    ("camera.depth_max_m", "camera.depth.max_range_m"),
    ("camera.depth_edge_jump", "camera.depth.edge_jump"),
    ("camera.depth_edge_dropout", "camera.depth.edge_dropout"),
    ("detector.pixel_noise_px", "detector.oracle.pixel_noise_px"),
    ("detector.miss_probability", "detector.oracle.miss_probability"),
    ("detector.false_positives_per_image", "detector.oracle.false_positives_per_image"),
    ("detector.confidence", "detector.oracle.confidence"),
    ("detector.input_size", "detector.learned.input_size"),
    ("detector.threads", "detector.learned.threads"),
    ("follow.vicon_noise_m", "follow.pose_source.noise_m (with kind = \"vicon\")"),
    ("follow.vicon_noise_deg", "follow.pose_source.noise_deg (with kind = \"vicon\")"),
    ("follow.lio_drift_per_m", "follow.pose_source.drift_per_m (with kind = \"lio\")"),
    ("follow.lio_drift_deg_per_rad", "follow.pose_source.drift_deg_per_rad (with kind = \"lio\")"),
];

/// The first renamed key the table holds, with its new name.
fn renamed_key(table: &toml::Table) -> Option<(&'static str, &'static str)> {
    RENAMED.iter().copied().find(|(old, _)| {
        let mut v: Option<&toml::Value> = None;
        let mut t = Some(table);
        for part in old.split('.') {
            v = t.and_then(|t| t.get(part));
            t = v.and_then(toml::Value::as_table);
        }
        v.is_some()
    })
}

/// The overlay or `--set` that last set `key` (or a table holding it, or a key inside it).
fn origin<'a>(origins: &'a [(String, PathBuf)], key: &str) -> Option<&'a Path> {
    origins.iter().rev().find(|(k, _)| key_covers(k, key) || key_covers(key, k)).map(|(_, f)| f.as_path())
}

/// Whether key `a` is `b` or holds it (`tracker` holds `tracker.r`, not `tracker.roi`).
fn key_covers(a: &str, b: &str) -> bool {
    b.strip_prefix(a).is_some_and(|rest| rest.is_empty() || rest.starts_with('.') || rest.starts_with('['))
}

impl Scenario {
    /// Reads a scenario file and applies `KEY=VALUE` overrides (as from `--set`), validating both.
    pub fn load(file: &Path, overrides: &[String]) -> Result<Scenario> {
        Scenario::load_with(file, &[], overrides)
    }

    /// As `load`, with overlay files (e.g. the tuned gains from `tandem tune`) applied first, key by
    /// key, then the overrides.
    pub fn load_with(file: &Path, overlays: &[PathBuf], overrides: &[String]) -> Result<Scenario> {
        let read = |f: &Path, what: &str| -> Result<toml::Table> {
            let text = std::fs::read_to_string(f).map_err(|e| Error::Input { file: f.to_path_buf(), msg: format!("cannot read the {what} ({e}); expected a TOML file") })?;
            text.parse().map_err(|e: toml::de::Error| Error::Input { file: f.to_path_buf(), msg: format!("not valid TOML: {}", e.to_string().trim_end()) })
        };
        let mut table = read(file, "scenario")?;
        // Where each overridden key came from, for the error messages.
        let mut origins: Vec<(String, PathBuf)> = Vec::new();
        for o in overlays {
            let mut found = Vec::new();
            leaves(&[], &toml::Value::Table(read(o, "overlay")?), &mut found);
            for (path, value) in found {
                let key = key_string(&path);
                set_path(&mut table, &path, value).map_err(|msg| Error::Scenario { file: o.clone(), key: key.clone(), msg })?;
                origins.push((key, o.clone()));
            }
        }
        for o in overrides {
            let bad = |msg: String| Error::Scenario { file: PathBuf::from("--set"), key: o.clone(), msg };
            let (path, value) = parse_override(o).map_err(bad)?;
            set_path(&mut table, &path, value).map_err(bad)?;
            origins.push((key_string(&path), PathBuf::from("--set")));
        }
        let origin_of = |key: &str| origin(&origins, key).unwrap_or(file).to_path_buf();
        if let Some(kind) = table.get("follow").and_then(|f| f.get("pose_source")).and_then(toml::Value::as_str) {
            return Err(Error::Scenario {
                file: origin_of("follow.pose_source"),
                key: "follow.pose_source".into(),
                msg: format!("now a table: `pose_source = {{ kind = \"{kind}\" }}` in [follow], or `--set follow.pose_source.kind={kind}`"),
            });
        }
        if let Some((old, new)) = renamed_key(&table) {
            return Err(Error::Scenario { file: origin_of(old), key: old.into(), msg: format!("this key is now `{new}`") });
        }
        let cfg: ScenarioConfig = serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
            let key = e.path().to_string();
            Error::Scenario { file: origin_of(&key), key, msg: e.into_inner().to_string() }
        })?;
        let name = file.file_stem().map_or("scenario".into(), |s| s.to_string_lossy().into_owned());
        let s = Scenario { file: file.to_path_buf(), name, cfg, origins };
        s.validate()?;
        Ok(s)
    }

    /// An error at `key`, blamed on where its value came from: the file, an overlay or `--set`.
    pub fn err(&self, key: &str, msg: impl Into<String>) -> Error {
        Error::Scenario { file: origin(&self.origins, key).unwrap_or(&self.file).to_path_buf(), key: key.into(), msg: msg.into() }
    }

    fn check(&self, ok: bool, key: &str, msg: &str) -> Result<()> {
        if ok { Ok(()) } else { Err(self.err(key, msg)) }
    }

    fn check_positive(&self, x: f64, key: &str) -> Result<()> {
        self.check(x.is_finite() && x > 0.0, key, &format!("expected a positive number, found {x}"))
    }

    /// A speed of the drone's flight: positive, and no faster than the F330 flies.
    fn check_uav_speed(&self, v: f64, key: &str) -> Result<()> {
        self.check(v.is_finite() && v > 0.0 && v <= MAX_UAV_SPEED_MPS, key, &format!("expected a speed above 0 and at most {MAX_UAV_SPEED_MPS} m/s (the F330's top speed), found {v}"))
    }

    fn check_finite(&self, xs: &[f64], key: &str) -> Result<()> {
        self.check(xs.iter().all(|x| x.is_finite()), key, "expected finite numbers")
    }

    /// Resolves a path written in the scenario: relative to the scenario file, or `data:PATH` in
    /// the reference data directory (`crate::data_dir`).
    pub fn resolve(&self, rel: &str) -> PathBuf {
        match rel.strip_prefix("data:") {
            Some(data) => crate::data_dir().join(data),
            None => self.file.parent().unwrap_or(Path::new(".")).join(rel),
        }
    }

    /// That a file the scenario names at `key` is there; a missing `data:` file says where the
    /// data directory is and how to fill it.
    fn check_file(&self, rel: &str, key: &str) -> Result<()> {
        let path = self.resolve(rel);
        if path.is_file() {
            return Ok(());
        }
        Err(self.err(key, match rel.strip_prefix("data:") {
            Some(data) => format!(
                "{data} is not in the reference data directory {} (TANDEM_DATA_DIR, default ../shared/reference beside the checkout): tandem does not ship it; the README's \"Reference data\" says where to get it",
                crate::data_dir().display()
            ),
            None => format!("file not found: {}", path.display()),
        }))
    }

    /// The learned detector's model file, resolved against the scenario.
    pub fn detector_model(&self) -> Option<PathBuf> {
        self.cfg.detector.model.as_deref().map(|m| self.resolve(m))
    }

    /// Whether a sensor is silent at time t.
    pub fn silent(&self, sensor: Sensor, t: f64) -> bool {
        self.cfg.dropout.iter().any(|d| d.covers(sensor, t))
    }

    /// The extrinsic file the tracker reads; None for the true extrinsic.
    pub fn extrinsic_file(&self) -> Option<PathBuf> {
        self.cfg.tracker.extrinsic.as_deref().filter(|e| *e != "truth").map(|e| self.resolve(e))
    }

    pub fn scene_path(&self) -> PathBuf {
        self.resolve(&self.cfg.scene)
    }

    fn validate(&self) -> Result<()> {
        let c = &self.cfg;
        self.check_positive(c.duration_s, "duration_s")?;
        self.check(c.duration_s <= 3600.0, "duration_s", "expected at most 3600 s")?;
        self.check(
            c.physics_hz.is_finite() && (100.0..=10000.0).contains(&c.physics_hz),
            "physics_hz",
            &format!("expected a rate between 100 and 10000 Hz, found {}", c.physics_hz),
        )?;
        self.check(self.scene_path().is_file(), "scene", &format!("scene file not found: {}", self.scene_path().display()))?;
        let u = &c.uav;
        self.check_finite(&[u.yaw_deg], "uav.yaw_deg")?;
        if let Some(s) = u.start {
            self.check_finite(&s, "uav.start")?;
        }
        let kind = u.trajectory.key();
        let need = |present: bool| self.check(present, &format!("uav.{kind}"), &format!("table required by uav.trajectory = \"{kind}\""));
        match u.trajectory {
            TrajectoryKind::Hover => {
                need(u.hover.is_some())?;
                self.check_finite(&u.hover.as_ref().unwrap().position, "uav.hover.position")?;
            }
            TrajectoryKind::Circle => {
                need(u.circle.is_some())?;
                let k = u.circle.as_ref().unwrap();
                self.check_finite(&k.center, "uav.circle.center")?;
                self.check_positive(k.radius_m, "uav.circle.radius_m")?;
                self.check_uav_speed(k.speed_mps, "uav.circle.speed_mps")?;
                self.check_positive(k.height_m, "uav.circle.height_m")?;
                self.check_positive(k.ramp_s, "uav.circle.ramp_s")?;
                self.check_finite(&[k.start_angle_deg], "uav.circle.start_angle_deg")?;
            }
            TrajectoryKind::Figure8 => {
                need(u.figure8.is_some())?;
                let k = u.figure8.as_ref().unwrap();
                self.check_finite(&k.center, "uav.figure8.center")?;
                self.check_positive(k.length_m, "uav.figure8.length_m")?;
                self.check_positive(k.width_m, "uav.figure8.width_m")?;
                self.check_uav_speed(k.speed_mps, "uav.figure8.speed_mps")?;
                self.check_positive(k.ramp_s, "uav.figure8.ramp_s")?;
            }
            TrajectoryKind::Climb => {
                need(u.climb.is_some())?;
                let k = u.climb.as_ref().unwrap();
                self.check_finite(&k.position, "uav.climb.position")?;
                self.check_positive(k.low_m, "uav.climb.low_m")?;
                self.check(k.high_m.is_finite() && k.high_m > k.low_m, "uav.climb.high_m", "expected a height above low_m")?;
                self.check_uav_speed(k.speed_mps, "uav.climb.speed_mps")?;
                self.check(k.hold_s.is_finite() && k.hold_s >= 0.0, "uav.climb.hold_s", "expected a non-negative time")?;
            }
            TrajectoryKind::Waypoints => {
                need(u.waypoints.is_some())?;
                let k = u.waypoints.as_ref().unwrap();
                self.check(k.points.len() >= 2, "uav.waypoints.points", "expected at least 2 points [x, y, z]")?;
                self.check_finite(&k.points.concat(), "uav.waypoints.points")?;
                self.check_uav_speed(k.speed_mps, "uav.waypoints.speed_mps")?;
                self.check(k.hold_s.is_finite() && k.hold_s >= 0.0, "uav.waypoints.hold_s", "expected a non-negative time")?;
            }
            TrajectoryKind::Pilot => {
                need(u.pilot.is_some())?;
                let k = u.pilot.as_ref().unwrap();
                self.check_finite(&k.box_min, "uav.pilot.box_min")?;
                self.check_finite(&k.box_max, "uav.pilot.box_max")?;
                self.check(
                    (0..3).all(|i| k.box_max[i] - k.box_min[i] >= 1.0),
                    "uav.pilot.box_max",
                    "expected a box at least 1 m larger than box_min on every axis",
                )?;
                self.check(k.box_min[2] > 0.0, "uav.pilot.box_min", "expected the box above the ground (z > 0)")?;
                self.check_uav_speed(k.max_speed_mps, "uav.pilot.max_speed_mps")?;
                self.check_positive(k.max_yaw_step_deg, "uav.pilot.max_yaw_step_deg")?;
            }
            TrajectoryKind::Replay => {
                need(u.replay.is_some())?;
                let k = u.replay.as_ref().unwrap();
                self.check_file(&k.file, "uav.replay.file")?;
                self.check_positive(k.rate_hz, "uav.replay.rate_hz")?;
                self.check_finite(&k.offset, "uav.replay.offset")?;
                self.check_positive(k.jump_m, "uav.replay.jump_m")?;
                self.check_uav_speed(k.max_speed_mps, "uav.replay.max_speed_mps")?;
                self.check(k.smooth_s.is_finite() && k.smooth_s >= 0.0, "uav.replay.smooth_s", "expected a non-negative time")?;
                self.check_uav_speed(k.transfer_speed_mps, "uav.replay.transfer_speed_mps")?;
                self.check(k.settle_s.is_finite() && k.settle_s >= 0.0, "uav.replay.settle_s", "expected a non-negative time")?;
            }
        }
        let w = &u.wind;
        let mean = Vector3::from(w.mean_mps).norm();
        self.check(mean.is_finite() && mean <= MAX_UAV_SPEED_MPS, "uav.wind.mean_mps", &format!("expected a wind of at most {MAX_UAV_SPEED_MPS} m/s (the F330 cannot hold its position in more), found {mean} m/s"))?;
        self.check(w.gust_mps.is_finite() && (0.0..=MAX_UAV_SPEED_MPS).contains(&w.gust_mps), "uav.wind.gust_mps", &format!("expected a gust of 0 to {MAX_UAV_SPEED_MPS} m/s, found {}", w.gust_mps))?;
        self.check_positive(w.gust_time_s, "uav.wind.gust_time_s")?;

        let g = &c.ugv;
        self.check_finite(&g.start, "ugv.start")?;
        self.check(g.slip_factor.is_finite() && (1.0..=5.0).contains(&g.slip_factor), "ugv.slip_factor", "expected a factor between 1 and 5")?;
        for (i, t) in g.twist.iter().enumerate() {
            let key = format!("ugv.twist[{i}]");
            self.check(t.at_s.is_finite() && t.at_s >= 0.0, &key, "expected at_s >= 0")?;
            self.check_finite(&[t.v_mps, t.w_radps], &key)?;
            if i > 0 {
                self.check(t.at_s > g.twist[i - 1].at_s, &key, "expected at_s to increase from one step to the next")?;
            }
        }
        let l = &g.limits;
        self.check_positive(l.max_speed_mps, "ugv.limits.max_speed_mps")?;
        self.check_positive(l.max_yaw_rate_radps, "ugv.limits.max_yaw_rate_radps")?;
        self.check_positive(l.max_accel_mps2, "ugv.limits.max_accel_mps2")?;
        self.check_positive(l.max_yaw_accel_radps2, "ugv.limits.max_yaw_accel_radps2")?;

        let l = &c.lidar;
        l.validate().map_err(|(key, msg)| self.err(&format!("lidar.{key}"), msg))?;
        if l.pattern == PatternKind::Recorded {
            let f = self.pattern_file();
            self.check(f.is_file(), "lidar.pattern_file", &format!("recorded pattern not found: {} (run `make setup`)", f.display()))?;
        }

        c.camera.validate().map_err(|(key, msg)| self.err(&format!("camera.{key}"), msg))?;

        let d = &c.detector;
        d.validate().map_err(|(key, msg)| self.err(&format!("detector.{key}"), msg))?;
        if d.kind == DetectorKind::Learned {
            let Some(model) = &d.model else {
                return Err(self.err("detector.model", "required by detector.kind = \"learned\": the .onnx file (e.g. \"../models/uav_detector.onnx\")"));
            };
            self.check_file(model, "detector.model")?;
        }
        let t = &c.tracker;
        self.check(t.tau.is_finite() && t.tau > 0.0 && t.tau <= 1.0, "tracker.tau", "expected a scale in (0, 1]")?;
        self.check(t.surface_offset_m.is_finite() && t.surface_offset_m.abs() <= 0.5, "tracker.surface_offset_m", "expected at most 0.5 m")?;
        for (v, key) in [(t.q_pos, "tracker.q_pos"), (t.q_vel, "tracker.q_vel"), (t.sigma_a, "tracker.sigma_a"), (t.r, "tracker.r"), (t.search_radius_m, "tracker.search_radius_m"), (t.cluster_tolerance_m, "tracker.cluster_tolerance_m"), (t.gate_m2, "tracker.gate_m2")] {
            self.check_positive(v, key)?;
        }
        self.check(t.cluster_min_points >= 1 && t.cluster_max_points >= t.cluster_min_points, "tracker.cluster_max_points", "expected at least cluster_min_points (≥ 1)")?;
        self.check_finite(&t.extrinsic_rotation_error_deg, "tracker.extrinsic_rotation_error_deg")?;
        self.check_finite(&t.extrinsic_translation_error_m, "tracker.extrinsic_translation_error_m")?;
        if let Some(path) = self.extrinsic_file() {
            tracker::extrinsic::ExtrinsicFile::load(&path).map_err(|msg| self.err("tracker.extrinsic", msg))?;
        }
        for (i, d) in c.dropout.iter().enumerate() {
            self.check(d.from_s.is_finite() && d.to_s.is_finite() && 0.0 <= d.from_s && d.from_s < d.to_s, &format!("dropout[{i}]"), &format!("expected 0 <= from_s < to_s, found from_s = {}, to_s = {}", d.from_s, d.to_s))?;
        }
        if let Some(cal) = &c.calibration {
            self.check(cal.board_size_m.iter().all(|v| v.is_finite() && (0.1..=3.0).contains(v)), "calibration.board_size_m", "expected [width, height] of 0.1 to 3 m")?;
            self.check(cal.settle_s.is_finite() && cal.settle_s >= 0.0, "calibration.settle_s", "expected a non-negative time")?;
            self.check(cal.hold_s.is_finite() && cal.hold_s >= 2.0 / c.lidar.frame_hz, "calibration.hold_s", "expected at least two LiDAR frames' time")?;
            self.check(cal.poses.len() >= 2, "calibration.poses", "expected at least two board poses")?;
            for (i, p) in cal.poses.iter().enumerate() {
                self.check_finite(&[p.at, p.rpy_deg].concat(), &format!("calibration.poses[{i}]"))?;
                self.check(p.at[0] > 0.0, &format!("calibration.poses[{i}].at"), "expected the board in front of the sensor (x > 0)")?;
            }
            self.check_finite(&[cal.guess_rotation_error_deg, cal.guess_translation_error_m].concat(), "calibration.guess_rotation_error_deg")?;
            self.check(c.duration_s >= cal.schedule_s(), "duration_s", &format!("expected at least the board schedule, {:.2} s (poses × (settle_s + hold_s))", cal.schedule_s()))?;
            self.check(c.lidar.enabled, "lidar.enabled", "calibration needs the LiDAR")?;
        }
        self.check_positive(c.score.false_lock_m, "score.false_lock_m")?;
        let f = &c.follow;
        for (v, key) in [(f.max_speed_mps, "follow.max_speed_mps"), (f.max_yaw_rate_radps, "follow.max_yaw_rate_radps"), (f.stop_radius_m, "follow.stop_radius_m"), (f.turn_in_place_deg, "follow.turn_in_place_deg")] {
            self.check_positive(v, key)?;
        }
        for (v, key) in [(f.kp_distance, "follow.kp_distance"), (f.ki_distance, "follow.ki_distance"), (f.kp_yaw, "follow.kp_yaw"), (f.ki_yaw, "follow.ki_yaw"), (f.standoff_m, "follow.standoff_m")] {
            self.check(v.is_finite() && v >= 0.0, key, "expected a non-negative number")?;
        }
        f.pose_source.validate().map_err(|(key, msg)| self.err(&format!("follow.pose_source.{key}"), msg))?;
        self.check(!f.enabled || t.enabled, "follow.enabled", "following needs tracker.enabled = true")?;
        self.check(!t.enabled || c.lidar.enabled, "tracker.enabled", "the tracker steps on LiDAR frames: it needs lidar.enabled = true")?;
        // Any key a score can hold: a threshold on a section this run does not score (the tracker
        // turned off with --set) is skipped after the run, saying so, rather than refused.
        let scored = crate::score::Score::threshold_keys(true, true, true);
        for (key, rule) in &c.expect {
            let at = key_string(&["expect".into(), key.clone()]);
            self.check(parse_expectation(rule).is_some(), &at, &format!("expected \"<= N\", \">= N\", \"< N\" or \"> N\", found \"{rule}\""))?;
            self.check(scored.contains(key), &at, &format!("`{key}` is not a number of score.json; expected one of: {}", scored.join(", ")))?;
        }

        if c.rig.mount == Mount::Handheld {
            self.check(c.rig.handheld.is_some(), "rig.handheld", "table required by rig.mount = \"handheld\"")?;
            let h = c.rig.handheld.as_ref().unwrap();
            self.check(!h.path.is_empty(), "rig.handheld.path", "expected at least one point [x, y, z]")?;
            self.check_finite(&h.path.concat(), "rig.handheld.path")?;
            self.check(h.speed_mps.is_finite() && h.speed_mps > 0.0 && h.speed_mps <= 3.0, "rig.handheld.speed_mps", &format!("expected a walking speed above 0 and at most 3 m/s, found {}", h.speed_mps))?;
            self.check_positive(h.lag_s, "rig.handheld.lag_s")?;
            self.check_finite(&[h.yaw_deg, h.pitch_deg, h.hold_s], "rig.handheld")?;
        }
        Ok(())
    }

    /// The drone's flight reference.
    pub fn trajectory(&self) -> Result<Trajectory> {
        let u = &self.cfg.uav;
        let yaw = u.yaw_deg.to_radians();
        let v3 = |a: &[f64; 3]| Vector3::new(a[0], a[1], a[2]);
        let with_yaw = |p: &[f64; 3]| Vector4::new(p[0], p[1], p[2], yaw);
        // Repeats a point list until it covers the run.
        let cycle = |pts: &[Vector4<f64>], speed: f64, hold: f64, repeat: bool| {
            let mut all = pts.to_vec();
            let mut path = Piecewise::through_points(&all, speed, hold);
            while repeat && path.duration() < self.cfg.duration_s {
                all.extend_from_slice(&pts[1..]);
                all.push(pts[0]);
                path = Piecewise::through_points(&all, speed, hold);
            }
            path
        };
        Ok(match u.trajectory {
            TrajectoryKind::Hover => Trajectory::Hover { p: v3(&u.hover.as_ref().unwrap().position), yaw },
            TrajectoryKind::Circle => {
                let k = u.circle.as_ref().unwrap();
                Trajectory::Circle(Circle {
                    center: Vector2::new(k.center[0], k.center[1]),
                    radius_m: k.radius_m,
                    speed_mps: k.speed_mps,
                    height_m: k.height_m,
                    start_angle: k.start_angle_deg.to_radians(),
                    direction: if k.clockwise { -1.0 } else { 1.0 },
                    ramp_s: k.ramp_s,
                    yaw,
                })
            }
            TrajectoryKind::Figure8 => {
                let k = u.figure8.as_ref().unwrap();
                Trajectory::Figure8(Figure8::new(v3(&k.center), k.length_m, k.width_m, k.speed_mps, k.ramp_s, yaw))
            }
            TrajectoryKind::Climb => {
                let k = u.climb.as_ref().unwrap();
                let (lo, hi) = (with_yaw(&[k.position[0], k.position[1], k.low_m]), with_yaw(&[k.position[0], k.position[1], k.high_m]));
                Trajectory::Piecewise(cycle(&[lo, hi], k.speed_mps, k.hold_s, true))
            }
            TrajectoryKind::Waypoints => {
                let k = u.waypoints.as_ref().unwrap();
                let pts: Vec<Vector4<f64>> = k.points.iter().map(with_yaw).collect();
                Trajectory::Piecewise(cycle(&pts, k.speed_mps, k.hold_s, k.repeat))
            }
            TrajectoryKind::Pilot => {
                let k = u.pilot.as_ref().unwrap();
                let (lo, hi) = (v3(&k.box_min), v3(&k.box_max));
                let spec = PilotSpec {
                    start: u.start.map_or((lo + hi) / 2.0, |s| v3(&s)),
                    box_min: lo,
                    box_max: hi,
                    max_speed_mps: k.max_speed_mps,
                    max_yaw_step: k.max_yaw_step_deg.to_radians(),
                    duration_s: self.cfg.duration_s,
                    seed: self.cfg.seed,
                };
                Trajectory::Piecewise(pilot(&spec, yaw))
            }
            TrajectoryKind::Replay => {
                let k = u.replay.as_ref().unwrap();
                Trajectory::Replay(Replay::load(&ReplaySpec {
                    file: self.resolve(&k.file),
                    rate_hz: k.rate_hz,
                    jump_m: k.jump_m,
                    max_speed_mps: k.max_speed_mps,
                    smooth_s: k.smooth_s,
                    transfer_speed_mps: k.transfer_speed_mps,
                    settle_s: k.settle_s,
                    offset: v3(&k.offset),
                    yaw,
                })?)
            }
        })
    }

    pub fn twist_profile(&self) -> TwistProfile {
        TwistProfile {
            steps: self.cfg.ugv.twist.iter().map(|s| (s.at_s, Twist { v_mps: s.v_mps, w_radps: s.w_radps })).collect(),
        }
    }


    fn pattern_file(&self) -> PathBuf {
        self.cfg.lidar.pattern_file.as_ref().map_or_else(default_recorded_file, |f| self.resolve(f))
    }

    /// The scan pattern, and a notice when `auto` falls back to the parametric one.
    pub fn scan_pattern(&self) -> Result<(ScanPattern, Option<String>)> {
        let file = self.pattern_file();
        match self.cfg.lidar.pattern {
            PatternKind::Parametric => Ok((ScanPattern::Rosette(Rosette::default()), None)),
            PatternKind::Recorded => Ok((ScanPattern::Recorded(read_npy_pattern(&file)?), None)),
            PatternKind::Auto if file.is_file() => Ok((ScanPattern::Recorded(read_npy_pattern(&file)?), None)),
            PatternKind::Auto => Ok((
                ScanPattern::Rosette(Rosette::default()),
                Some(format!("notice: recorded Avia pattern not found at {}; using the parametric rosette", file.display())),
            )),
        }
    }

    pub fn fusion_config(&self) -> FusionConfig {
        let t = &self.cfg.tracker;
        FusionConfig {
            mode: self.cfg.mode,
            roi: RoiConfig { tau: t.tau, min_lidar_points: t.min_lidar_points, surface_offset_m: t.surface_offset_m, ..Default::default() },
            noise: match t.process_noise {
                NoiseKind::Paper => ProcessNoise::Paper { q_pos: t.q_pos, q_vel: t.q_vel },
                NoiseKind::WhiteAcceleration => ProcessNoise::WhiteAcceleration { sigma_a: t.sigma_a },
            },
            r: t.r,
            search_radius_m: t.search_radius_m,
            cluster_tolerance_m: t.cluster_tolerance_m,
            cluster_min_points: t.cluster_min_points,
            cluster_max_points: t.cluster_max_points,
            gate_m2: t.gate_m2,
            max_failures: t.max_failures,
            latency_aware: t.latency_aware,
            ..Default::default()
        }
    }

    pub fn follow_config(&self) -> FollowConfig {
        let f = &self.cfg.follow;
        FollowConfig {
            kp_distance: f.kp_distance,
            ki_distance: f.ki_distance,
            kp_yaw: f.kp_yaw,
            ki_yaw: f.ki_yaw,
            standoff_m: f.standoff_m,
            stop_radius_m: f.stop_radius_m,
            turn_in_place_rad: f.turn_in_place_deg.to_radians(),
            max_speed_mps: f.max_speed_mps,
            max_yaw_rate_radps: f.max_yaw_rate_radps,
        }
    }


    /// The hand-held rig, when the sensor head is not on the UGV.
    pub fn handheld(&self) -> Option<Handheld> {
        let h = self.cfg.rig.handheld.as_ref().filter(|_| self.cfg.rig.mount == Mount::Handheld)?;
        let pts: Vec<Vector4<f64>> = h.path.iter().map(|p| Vector4::new(p[0], p[1], p[2], 0.0)).collect();
        let path = if pts.len() == 1 {
            Piecewise::through_points(&[pts[0], pts[0]], 1.0, 0.0)
        } else {
            Piecewise::through_points(&pts, h.speed_mps, h.hold_s)
        };
        let aim = match h.aim {
            AimKind::Drone => Aim::Drone { lag_s: h.lag_s },
            AimKind::Fixed => Aim::Fixed { yaw: h.yaw_deg.to_radians(), pitch: h.pitch_deg.to_radians() },
        };
        Some(Handheld::new(path, aim))
    }
}

/// The JSON Schema of a scenario file (`tandem schema`), from the types it is read into.
pub fn json_schema() -> serde_json::Value {
    let mut schema = serde_json::to_value(schemars::schema_for!(ScenarioConfig)).expect("a schema serialises");
    schema["title"] = "tandem scenario".into();
    schema
}

/// `"<= 0.03"` → (operator, threshold).
pub fn parse_expectation(rule: &str) -> Option<(&'static str, f64)> {
    let rule = rule.trim();
    let (op, rest) = ["<=", ">=", "<", ">"].iter().find_map(|op| rule.strip_prefix(op).map(|r| (*op, r)))?;
    rest.trim().parse::<f64>().ok().filter(|x| x.is_finite()).map(|x| (op, x))
}
