//! Scenario files (TOML): the scene, the run's length and rates, the seed, the drone's flight, the
//! UGV's start and scripted twists, and where the sensor head rides. Unknown keys, wrong types and
//! out-of-range values are errors naming the file, the key and what was expected.
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3, Vector4};
use serde::Deserialize;
use tracker::follow::{FollowConfig, Twist};
use tracker::fusion::FusionConfig;

use crate::calibration::plan::CalibrationConfig;
use crate::camera::CameraSpec;
use crate::detector::{DetectorKind, DetectorSpec, SimDetector};
pub use crate::dropout::{Dropout, Sensor};
use crate::error::{Error, Result};
use crate::lidar::pattern::{ScanPattern, default_recorded_file, read_npy_pattern};
use crate::lidar::{LidarSpec, PatternKind, Rosette};
use crate::perception::{PerceptionSetup, PerceptionSpec};
use crate::pose::PoseSourceSpec;
use crate::rig::{Aim, Handheld};
use crate::uav::Gains;
use crate::uav::pilot::{PilotSpec, pilot};
use crate::uav::replay::{Replay, ReplaySpec};
use crate::uav::spline::Piecewise;
use crate::uav::trajectory::{Circle, Figure8, Trajectory};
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
    /// `[rig]`: where the sensor head rides, tagged by `kind` (default "ugv").
    #[serde(default)]
    pub rig: Rig,
    #[serde(default)]
    pub lidar: LidarSpec,
    #[serde(default)]
    pub camera: CameraSpec,
    #[serde(default)]
    pub detector: DetectorSpec,
    /// `[perception]`: whether the tracker runs, and the extrinsic it is given.
    #[serde(default)]
    pub perception: PerceptionSpec,
    /// `[tracker]`: the method's own settings (the tracker crate's `FusionConfig`).
    #[serde(default)]
    pub tracker: FusionConfig,
    /// `[follow]`: the follower's gains (the tracker crate's `FollowConfig`); `ugv.follow` turns
    /// following on.
    #[serde(default)]
    pub follow: FollowConfig,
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

fn default_physics_hz() -> f64 {
    500.0
}

/// The drone's flight: the scenario's `[uav.flight]`, tagged by `kind`.
#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Flight {
    /// Hold one position.
    Hover(HoverConfig),
    /// A horizontal circle at constant speed.
    Circle(CircleConfig),
    /// A horizontal figure-eight (a lemniscate of Gerono).
    Figure8(Figure8Config),
    /// Up and down on the spot.
    Climb(ClimbConfig),
    /// Straight legs through a list of points.
    Waypoints(WaypointsConfig),
    /// A seeded random pilot inside a box.
    Pilot(PilotConfig),
    /// A logged path (CSV), e.g. the authors' real flight.
    Replay(ReplayConfig),
}

#[derive(Debug, Clone, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct UavConfig {
    /// `[uav.flight]`: the reference the drone flies, tagged by `kind`.
    pub flight: Flight,
    /// Where the drone starts, hovering; default: where its reference starts.
    pub start: Option<[f64; 3]>,
    #[serde(default)]
    pub yaw_deg: f64,
    #[serde(default)]
    pub wind: WindConfig,
    /// `[uav.controller]`: the flight controller's gains.
    #[serde(default)]
    pub controller: Gains,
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
    /// Drive after the tracker's estimate (the `[follow]` gains) instead of the scripted twists;
    /// needs `perception.enabled` (default false).
    #[serde(default)]
    pub follow: bool,
    /// `[ugv.pose_source]`: where the UGV believes it is, tagged by `kind` (default: VICON).
    #[serde(default)]
    pub pose_source: PoseSourceSpec,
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

/// Where the sensor head rides: the scenario's `[rig]`, tagged by `kind` (default: on the UGV).
#[derive(Debug, Clone, Default, Deserialize, schemars::JsonSchema)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Rig {
    /// On the Scout-mini's mast, as on the robot.
    #[default]
    Ugv,
    /// Carried by hand along a path (the authors' indoor experiment), aimed at the drone or fixed.
    Handheld(HandheldConfig),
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
    let bare = |k: &str| {
        !k.is_empty() && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    };
    path.iter()
        .map(|k| if bare(k) { k.clone() } else { format!("{k:?}") })
        .collect::<Vec<_>>()
        .join(".")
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

/// Lays `over` on `table` (both scenario roots) key by key, as an overlay is laid: each of its
/// leaves set at its path, except that a tagged table given another `kind` (its own, or left out,
/// its default) replaces the one it lands on whole, since another kind has other keys. The leaf
/// paths set; on failure, the path that failed and why.
pub fn lay_over(
    table: &mut toml::Table,
    over: &toml::Table,
) -> std::result::Result<Vec<KeyPath>, (KeyPath, String)> {
    drop_other_kinds(table, over, &[]);
    let mut found = Vec::new();
    leaves(&[], &toml::Value::Table(over.clone()), &mut found);
    for (path, value) in &found {
        set_path(table, path, value.clone()).map_err(|msg| (path.clone(), msg))?;
    }
    Ok(found.into_iter().map(|(path, _)| path).collect())
}

/// Removes each table of `table` (at key path `at`) that `over` gives another kind.
fn drop_other_kinds(table: &mut toml::Table, over: &toml::Table, at: &[String]) {
    for (k, v) in over {
        let Some(o) = v.as_table() else { continue };
        let path = [at, std::slice::from_ref(k)].concat();
        let kind = |t: &toml::Table| {
            t.get("kind")
                .and_then(toml::Value::as_str)
                .or_else(|| {
                    DEFAULT_KINDS
                        .iter()
                        .find(|(s, n, _)| path == [*s, *n])
                        .map(|(_, _, kind)| *kind)
                })
                .map(str::to_owned)
        };
        let other = matches!(table.get(k), Some(toml::Value::Table(t)) if o.contains_key("kind") && kind(o) != kind(t));
        if other {
            table.remove(k);
        } else if let Some(toml::Value::Table(t)) = table.get_mut(k) {
            drop_other_kinds(t, o, &path);
        }
    }
}

/// Sets the value at a key path, making the tables on the way.
pub fn set_path(
    table: &mut toml::Table,
    path: &[String],
    value: toml::Value,
) -> std::result::Result<(), String> {
    let (last, parents) = path.split_last().ok_or("empty key")?;
    let mut t = table;
    for (i, p) in parents.iter().enumerate() {
        let entry = t.entry(p.clone()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("`{}` is not a table", key_string(&parents[..=i])))?;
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
    ("uav.trajectory", "uav.flight.kind (the flight's own keys go in [uav.flight] beside it)"),
    ("uav.hover", "uav.flight (with kind = \"hover\")"),
    ("uav.circle", "uav.flight (with kind = \"circle\")"),
    ("uav.figure8", "uav.flight (with kind = \"figure8\")"),
    ("uav.climb", "uav.flight (with kind = \"climb\")"),
    ("uav.waypoints", "uav.flight (with kind = \"waypoints\")"),
    ("uav.pilot", "uav.flight (with kind = \"pilot\")"),
    ("uav.replay", "uav.flight (with kind = \"replay\")"),
    ("rig.mount", "rig.kind"),
    ("rig.handheld", "rig (with kind = \"handheld\"; the hand-held keys go in [rig] beside it)"),
    ("follow.vicon_noise_m", "ugv.pose_source.noise_m (with kind = \"vicon\")"),
    ("follow.vicon_noise_deg", "ugv.pose_source.noise_deg (with kind = \"vicon\")"),
    ("follow.lio_drift_per_m", "ugv.pose_source.drift_per_m (with kind = \"lio\")"),
    ("follow.lio_drift_deg_per_rad", "ugv.pose_source.drift_deg_per_rad (with kind = \"lio\")"),
    (
        "follow.pose_source",
        "ugv.pose_source (a table: `pose_source = { kind = \"lio\" }` in [ugv])",
    ),
    ("follow.enabled", "ugv.follow"),
    ("mode", "tracker.mode"),
    ("tracker.enabled", "perception.enabled"),
    ("tracker.extrinsic", "perception.extrinsic"),
    ("tracker.extrinsic_rotation_error_deg", "perception.extrinsic_rotation_error_deg"),
    ("tracker.extrinsic_translation_error_m", "perception.extrinsic_translation_error_m"),
    ("tracker.tau", "tracker.roi.tau"),
    ("tracker.min_lidar_points", "tracker.roi.min_lidar_points"),
    ("tracker.surface_offset_m", "tracker.roi.surface_offset_m"),
    ("tracker.process_noise", "tracker.noise.kind"),
    ("tracker.q_pos", "tracker.noise.q_pos"),
    ("tracker.q_vel", "tracker.noise.q_vel"),
    ("tracker.sigma_a", "tracker.noise.sigma_a (with kind = \"white-acceleration\")"),
    ("tracker.r", "tracker.measurement_noise.r (with kind = \"paper\")"),
    ("tracker.gate_m2", "tracker.gate.m2 (with kind = \"distance\")"),
];

/// Tagged tables whose `kind` may be left out for its default: a `--set` or overlay can then
/// reach a key inside (`--set tracker.noise.q_vel=3`) without restating the kind.
const DEFAULT_KINDS: &[(&str, &str, &str)] = &[
    ("tracker", "noise", "white-acceleration"),
    ("tracker", "measurement_noise", "per-source"),
    ("tracker", "gate", "mahalanobis"),
    ("ugv", "pose_source", "vicon"),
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
    origins
        .iter()
        .rev()
        .find(|(k, _)| key_covers(k, key) || key_covers(key, k))
        .map(|(_, f)| f.as_path())
}

/// Whether key `a` is `b` or holds it (`tracker` holds `tracker.r`, not `tracker.roi`).
fn key_covers(a: &str, b: &str) -> bool {
    b.strip_prefix(a)
        .is_some_and(|rest| rest.is_empty() || rest.starts_with('.') || rest.starts_with('['))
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
            let text = std::fs::read_to_string(f).map_err(|e| Error::Input {
                file: f.to_path_buf(),
                msg: format!("cannot read the {what} ({e}); expected a TOML file"),
            })?;
            text.parse().map_err(|e: toml::de::Error| Error::Input {
                file: f.to_path_buf(),
                msg: format!("not valid TOML: {}", e.to_string().trim_end()),
            })
        };
        let mut table = read(file, "scenario")?;
        // Where each overridden key came from, for the error messages.
        let mut origins: Vec<(String, PathBuf)> = Vec::new();
        for o in overlays {
            let set = lay_over(&mut table, &read(o, "overlay")?).map_err(|(path, msg)| {
                Error::Scenario { file: o.clone(), key: key_string(&path), msg }
            })?;
            origins.extend(set.iter().map(|path| (key_string(path), o.clone())));
        }
        for o in overrides {
            let bad =
                |msg: String| Error::Scenario { file: PathBuf::from("--set"), key: o.clone(), msg };
            let (path, value) = parse_override(o).map_err(bad)?;
            set_path(&mut table, &path, value).map_err(bad)?;
            origins.push((key_string(&path), PathBuf::from("--set")));
        }
        let origin_of = |key: &str| origin(&origins, key).unwrap_or(file).to_path_buf();
        if let Some((old, new)) = renamed_key(&table) {
            return Err(Error::Scenario {
                file: origin_of(old),
                key: old.into(),
                msg: format!("this key is now `{new}`"),
            });
        }
        for (section, name, kind) in DEFAULT_KINDS {
            if let Some(t) = table
                .get_mut(*section)
                .and_then(|s| s.get_mut(*name))
                .and_then(toml::Value::as_table_mut)
            {
                t.entry("kind").or_insert_with(|| toml::Value::String((*kind).into()));
            }
        }
        let cfg: ScenarioConfig = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| {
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
        Error::Scenario {
            file: origin(&self.origins, key).unwrap_or(&self.file).to_path_buf(),
            key: key.into(),
            msg: msg.into(),
        }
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
        self.cfg.perception.extrinsic.as_deref().filter(|e| *e != "truth").map(|e| self.resolve(e))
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
        self.check(
            self.scene_path().is_file(),
            "scene",
            &format!("scene file not found: {}", self.scene_path().display()),
        )?;
        let u = &c.uav;
        self.check_finite(&[u.yaw_deg], "uav.yaw_deg")?;
        if let Some(s) = u.start {
            self.check_finite(&s, "uav.start")?;
        }
        match &u.flight {
            Flight::Hover(k) => self.check_finite(&k.position, "uav.flight.position")?,
            Flight::Circle(k) => {
                self.check_finite(&k.center, "uav.flight.center")?;
                self.check_positive(k.radius_m, "uav.flight.radius_m")?;
                self.check_uav_speed(k.speed_mps, "uav.flight.speed_mps")?;
                self.check_positive(k.height_m, "uav.flight.height_m")?;
                self.check_positive(k.ramp_s, "uav.flight.ramp_s")?;
                self.check_finite(&[k.start_angle_deg], "uav.flight.start_angle_deg")?;
            }
            Flight::Figure8(k) => {
                self.check_finite(&k.center, "uav.flight.center")?;
                self.check_positive(k.length_m, "uav.flight.length_m")?;
                self.check_positive(k.width_m, "uav.flight.width_m")?;
                self.check_uav_speed(k.speed_mps, "uav.flight.speed_mps")?;
                self.check_positive(k.ramp_s, "uav.flight.ramp_s")?;
            }
            Flight::Climb(k) => {
                self.check_finite(&k.position, "uav.flight.position")?;
                self.check_positive(k.low_m, "uav.flight.low_m")?;
                self.check(
                    k.high_m.is_finite() && k.high_m > k.low_m,
                    "uav.flight.high_m",
                    "expected a height above low_m",
                )?;
                self.check_uav_speed(k.speed_mps, "uav.flight.speed_mps")?;
                self.check(
                    k.hold_s.is_finite() && k.hold_s >= 0.0,
                    "uav.flight.hold_s",
                    "expected a non-negative time",
                )?;
            }
            Flight::Waypoints(k) => {
                self.check(
                    k.points.len() >= 2,
                    "uav.flight.points",
                    "expected at least 2 points [x, y, z]",
                )?;
                self.check_finite(&k.points.concat(), "uav.flight.points")?;
                self.check_uav_speed(k.speed_mps, "uav.flight.speed_mps")?;
                self.check(
                    k.hold_s.is_finite() && k.hold_s >= 0.0,
                    "uav.flight.hold_s",
                    "expected a non-negative time",
                )?;
            }
            Flight::Pilot(k) => {
                self.check_finite(&k.box_min, "uav.flight.box_min")?;
                self.check_finite(&k.box_max, "uav.flight.box_max")?;
                self.check(
                    (0..3).all(|i| k.box_max[i] - k.box_min[i] >= 1.0),
                    "uav.flight.box_max",
                    "expected a box at least 1 m larger than box_min on every axis",
                )?;
                self.check(
                    k.box_min[2] > 0.0,
                    "uav.flight.box_min",
                    "expected the box above the ground (z > 0)",
                )?;
                self.check_uav_speed(k.max_speed_mps, "uav.flight.max_speed_mps")?;
                self.check_positive(k.max_yaw_step_deg, "uav.flight.max_yaw_step_deg")?;
            }
            Flight::Replay(k) => {
                self.check_file(&k.file, "uav.flight.file")?;
                self.check_positive(k.rate_hz, "uav.flight.rate_hz")?;
                self.check_finite(&k.offset, "uav.flight.offset")?;
                self.check_positive(k.jump_m, "uav.flight.jump_m")?;
                self.check_uav_speed(k.max_speed_mps, "uav.flight.max_speed_mps")?;
                self.check(
                    k.smooth_s.is_finite() && k.smooth_s >= 0.0,
                    "uav.flight.smooth_s",
                    "expected a non-negative time",
                )?;
                self.check_uav_speed(k.transfer_speed_mps, "uav.flight.transfer_speed_mps")?;
                self.check(
                    k.settle_s.is_finite() && k.settle_s >= 0.0,
                    "uav.flight.settle_s",
                    "expected a non-negative time",
                )?;
            }
        }
        let w = &u.wind;
        let mean = Vector3::from(w.mean_mps).norm();
        self.check(mean.is_finite() && mean <= MAX_UAV_SPEED_MPS, "uav.wind.mean_mps", &format!("expected a wind of at most {MAX_UAV_SPEED_MPS} m/s (the F330 cannot hold its position in more), found {mean} m/s"))?;
        self.check(
            w.gust_mps.is_finite() && (0.0..=MAX_UAV_SPEED_MPS).contains(&w.gust_mps),
            "uav.wind.gust_mps",
            &format!("expected a gust of 0 to {MAX_UAV_SPEED_MPS} m/s, found {}", w.gust_mps),
        )?;
        self.check_positive(w.gust_time_s, "uav.wind.gust_time_s")?;
        u.controller
            .validate()
            .map_err(|(key, msg)| self.err(&format!("uav.controller.{key}"), msg))?;

        let g = &c.ugv;
        self.check_finite(&g.start, "ugv.start")?;
        self.check(
            g.slip_factor.is_finite() && (1.0..=5.0).contains(&g.slip_factor),
            "ugv.slip_factor",
            "expected a factor between 1 and 5",
        )?;
        for (i, t) in g.twist.iter().enumerate() {
            let key = format!("ugv.twist[{i}]");
            self.check(t.at_s.is_finite() && t.at_s >= 0.0, &key, "expected at_s >= 0")?;
            self.check_finite(&[t.v_mps, t.w_radps], &key)?;
            if i > 0 {
                self.check(
                    t.at_s > g.twist[i - 1].at_s,
                    &key,
                    "expected at_s to increase from one step to the next",
                )?;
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
            self.check(
                f.is_file(),
                "lidar.pattern_file",
                &format!("recorded pattern not found: {} (run `make setup`)", f.display()),
            )?;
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
        c.perception
            .validate()
            .map_err(|(key, msg)| self.err(&format!("perception.{key}"), msg))?;
        if let Some(path) = self.extrinsic_file() {
            tracker::extrinsic::ExtrinsicFile::load(&path)
                .map_err(|msg| self.err("perception.extrinsic", msg))?;
        }
        c.tracker.validate().map_err(|(key, msg)| self.err(&format!("tracker.{key}"), msg))?;
        for (i, d) in c.dropout.iter().enumerate() {
            self.check(
                d.from_s.is_finite() && d.to_s.is_finite() && 0.0 <= d.from_s && d.from_s < d.to_s,
                &format!("dropout[{i}]"),
                &format!(
                    "expected 0 <= from_s < to_s, found from_s = {}, to_s = {}",
                    d.from_s, d.to_s
                ),
            )?;
        }
        if let Some(cal) = &c.calibration {
            self.check(
                cal.board_size_m.iter().all(|v| v.is_finite() && (0.1..=3.0).contains(v)),
                "calibration.board_size_m",
                "expected [width, height] of 0.1 to 3 m",
            )?;
            self.check(
                cal.settle_s.is_finite() && cal.settle_s >= 0.0,
                "calibration.settle_s",
                "expected a non-negative time",
            )?;
            self.check(
                cal.hold_s.is_finite() && cal.hold_s >= 2.0 / c.lidar.frame_hz,
                "calibration.hold_s",
                "expected at least two LiDAR frames' time",
            )?;
            self.check(
                cal.poses.len() >= 2,
                "calibration.poses",
                "expected at least two board poses",
            )?;
            for (i, p) in cal.poses.iter().enumerate() {
                self.check_finite(&[p.at, p.rpy_deg].concat(), &format!("calibration.poses[{i}]"))?;
                self.check(
                    p.at[0] > 0.0,
                    &format!("calibration.poses[{i}].at"),
                    "expected the board in front of the sensor (x > 0)",
                )?;
            }
            self.check_finite(
                &[cal.guess_rotation_error_deg, cal.guess_translation_error_m].concat(),
                "calibration.guess_rotation_error_deg",
            )?;
            self.check(
                c.duration_s >= cal.schedule_s(),
                "duration_s",
                &format!(
                    "expected at least the board schedule, {:.2} s (poses × (settle_s + hold_s))",
                    cal.schedule_s()
                ),
            )?;
            self.check(c.lidar.enabled, "lidar.enabled", "calibration needs the LiDAR")?;
        }
        self.check_positive(c.score.false_lock_m, "score.false_lock_m")?;
        c.follow.validate().map_err(|(key, msg)| self.err(&format!("follow.{key}"), msg))?;
        c.ugv
            .pose_source
            .validate()
            .map_err(|(key, msg)| self.err(&format!("ugv.pose_source.{key}"), msg))?;
        self.check(
            !c.ugv.follow || c.perception.enabled,
            "ugv.follow",
            "following needs perception.enabled = true",
        )?;
        self.check(
            !c.perception.enabled || c.lidar.enabled,
            "perception.enabled",
            "the tracker steps on LiDAR frames: it needs lidar.enabled = true",
        )?;
        // Any key a score can hold: a threshold on a section this run does not score (the tracker
        // turned off with --set) is skipped after the run, saying so, rather than refused.
        let scored = crate::score::Score::threshold_keys(true, true, true);
        for (key, rule) in &c.expect {
            let at = key_string(&["expect".into(), key.clone()]);
            self.check(
                parse_expectation(rule).is_some(),
                &at,
                &format!("expected \"<= N\", \">= N\", \"< N\" or \"> N\", found \"{rule}\""),
            )?;
            self.check(
                scored.contains(key),
                &at,
                &format!(
                    "`{key}` is not a number of score.json; expected one of: {}",
                    scored.join(", ")
                ),
            )?;
        }

        if let Rig::Handheld(h) = &c.rig {
            self.check(!h.path.is_empty(), "rig.path", "expected at least one point [x, y, z]")?;
            self.check_finite(&h.path.concat(), "rig.path")?;
            self.check(
                h.speed_mps.is_finite() && h.speed_mps > 0.0 && h.speed_mps <= 3.0,
                "rig.speed_mps",
                &format!(
                    "expected a walking speed above 0 and at most 3 m/s, found {}",
                    h.speed_mps
                ),
            )?;
            self.check_positive(h.lag_s, "rig.lag_s")?;
            self.check_finite(&[h.yaw_deg, h.pitch_deg, h.hold_s], "rig")?;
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
        Ok(match &u.flight {
            Flight::Hover(k) => Trajectory::Hover { p: v3(&k.position), yaw },
            Flight::Circle(k) => Trajectory::Circle(Circle {
                center: Vector2::new(k.center[0], k.center[1]),
                radius_m: k.radius_m,
                speed_mps: k.speed_mps,
                height_m: k.height_m,
                start_angle: k.start_angle_deg.to_radians(),
                direction: if k.clockwise { -1.0 } else { 1.0 },
                ramp_s: k.ramp_s,
                yaw,
            }),
            Flight::Figure8(k) => Trajectory::Figure8(Figure8::new(
                v3(&k.center),
                k.length_m,
                k.width_m,
                k.speed_mps,
                k.ramp_s,
                yaw,
            )),
            Flight::Climb(k) => {
                let (lo, hi) = (
                    with_yaw(&[k.position[0], k.position[1], k.low_m]),
                    with_yaw(&[k.position[0], k.position[1], k.high_m]),
                );
                Trajectory::Piecewise(cycle(&[lo, hi], k.speed_mps, k.hold_s, true))
            }
            Flight::Waypoints(k) => {
                let pts: Vec<Vector4<f64>> = k.points.iter().map(with_yaw).collect();
                Trajectory::Piecewise(cycle(&pts, k.speed_mps, k.hold_s, k.repeat))
            }
            Flight::Pilot(k) => {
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
            Flight::Replay(k) => Trajectory::Replay(Replay::load(&ReplaySpec {
                file: self.resolve(&k.file),
                rate_hz: k.rate_hz,
                jump_m: k.jump_m,
                max_speed_mps: k.max_speed_mps,
                smooth_s: k.smooth_s,
                transfer_speed_mps: k.transfer_speed_mps,
                settle_s: k.settle_s,
                offset: v3(&k.offset),
                yaw,
            })?),
        })
    }

    pub fn twist_profile(&self) -> TwistProfile {
        TwistProfile {
            steps: self
                .cfg
                .ugv
                .twist
                .iter()
                .map(|s| (s.at_s, Twist { v_mps: s.v_mps, w_radps: s.w_radps }))
                .collect(),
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
            PatternKind::Auto if file.is_file() => {
                Ok((ScanPattern::Recorded(read_npy_pattern(&file)?), None))
            }
            PatternKind::Auto => Ok((
                ScanPattern::Rosette(Rosette::default()),
                Some(format!(
                    "notice: recorded Avia pattern not found at {}; using the parametric rosette",
                    file.display()
                )),
            )),
        }
    }

    /// What the tracker in the loop is built from: the detector (its model loaded), the
    /// extrinsic the tracker is given (read from its file) and the method's settings.
    pub fn perception_setup(&self) -> Result<PerceptionSetup> {
        let c = &self.cfg;
        let p = &c.perception;
        let extrinsic = match self.extrinsic_file() {
            Some(f) => Some(
                tracker::extrinsic::ExtrinsicFile::load(&f)
                    .map_err(|msg| self.err("perception.extrinsic", msg))?,
            ),
            None => None,
        };
        let rpy = p.extrinsic_rotation_error_deg.map(f64::to_radians);
        let model = self.detector_model();
        Ok(PerceptionSetup {
            camera: c.camera.clone(),
            detector: SimDetector::new(&c.detector, model.as_deref(), c.seed)
                .map_err(|(key, msg)| self.err(&format!("detector.{key}"), msg))?,
            schedule: c.detector.clone(),
            tracker: c.tracker.clone(),
            extrinsic,
            extrinsic_error: Isometry3::from_parts(
                Translation3::from(Vector3::from(p.extrinsic_translation_error_m)),
                UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
            ),
            follow: c.ugv.follow.then(|| c.follow.clone()),
            base_accel_mps2: c.ugv.limits.max_accel_mps2,
            pose_source: c.ugv.pose_source.clone(),
            handheld: matches!(c.rig, Rig::Handheld(_)),
            dropouts: c.dropout.clone(),
            lidar_hz: c.lidar.frame_hz,
            lidar_blind_zone_m: c.lidar.blind_zone_m,
            false_lock_m: c.score.false_lock_m,
            seed: c.seed,
        })
    }

    /// The hand-held rig, when the sensor head is not on the UGV.
    pub fn handheld(&self) -> Option<Handheld> {
        let Rig::Handheld(h) = &self.cfg.rig else { return None };
        let pts: Vec<Vector4<f64>> =
            h.path.iter().map(|p| Vector4::new(p[0], p[1], p[2], 0.0)).collect();
        let path = if pts.len() == 1 {
            Piecewise::through_points(&[pts[0], pts[0]], 1.0, 0.0)
        } else {
            Piecewise::through_points(&pts, h.speed_mps, h.hold_s)
        };
        let aim = match h.aim {
            AimKind::Drone => Aim::Drone { lag_s: h.lag_s },
            AimKind::Fixed => {
                Aim::Fixed { yaw: h.yaw_deg.to_radians(), pitch: h.pitch_deg.to_radians() }
            }
        };
        Some(Handheld::new(path, aim))
    }
}

/// The JSON Schema of a scenario file (`tandem schema`), from the types it is read into.
pub fn json_schema() -> serde_json::Value {
    let mut schema =
        serde_json::to_value(schemars::schema_for!(ScenarioConfig)).expect("a schema serialises");
    schema["title"] = "tandem scenario".into();
    schema
}

/// `"<= 0.03"` → (operator, threshold).
pub fn parse_expectation(rule: &str) -> Option<(&'static str, f64)> {
    let rule = rule.trim();
    let (op, rest) =
        ["<=", ">=", "<", ">"].iter().find_map(|op| rule.strip_prefix(op).map(|r| (*op, r)))?;
    rest.trim().parse::<f64>().ok().filter(|x| x.is_finite()).map(|x| (op, x))
}
