//! Every runtime parameter of the method does something: each key of `[tracker]` (with its
//! nested tables, the other kinds' keys included) and of `[follow]`, changed, changes what the
//! tracker estimates or what the follower commands on a recorded-like sequence of sensor frames.
//! A key that no setting of it can change is a key the code does not read. Set from the command
//! line, each key reaches the configuration the loop's tracker and follower are built from; the
//! flight controller's gains reach the flight.
mod common;

use common::{fly, scenario};
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use tracker::detect::BBox;
use tracker::follow::{FollowConfig, Follower, Pose2, Twist};
use tracker::fusion::{Fusion, FusionConfig};
use tracker::sensors::{CameraIntrinsics, DepthImage, LidarPoint, PointCloud};

/// The leaves of a serialised config, as dotted keys (arrays are leaves).
fn leaves(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    match v {
        toml::Value::Table(t) => t.iter().for_each(|(k, v)| {
            leaves(&if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") }, v, out)
        }),
        leaf => out.push((prefix.to_string(), leaf.clone())),
    }
}

/// Other values a leaf can take: a number scaled down and up (an integer halved and doubled),
/// a bool flipped, a kebab-case name of the known alternatives.
fn changes(v: &toml::Value) -> Vec<toml::Value> {
    use toml::Value::*;
    match v {
        Boolean(b) => vec![Boolean(!b)],
        Integer(i) => vec![Integer(i / 2), Integer(i * 2 + 1)],
        Float(x) if *x == 0.0 => vec![Float(0.05), Float(0.5)],
        Float(x) => vec![Float(x * 0.1), Float(x * 0.3), Float(x * 3.0)],
        // An empty list: the one list of points the config has (the airframe's outline).
        Array(a) if a.is_empty() => {
            let point = |x: f64, z: f64| Array(vec![Float(x), Float(z)]);
            vec![Array(vec![point(0.2, 0.0), point(0.0, 0.06), point(0.0, -0.03)])]
        }
        Array(_) => vec![scaled(v, 0.3), scaled(v, 3.0)],
        String(s) => {
            let names: [&[&str]; 3] = [
                &["fusion", "camera-only", "lidar-only"],
                &["world", "camera"],
                &["all", "most-confident"],
            ];
            let names = names.iter().find(|n| n.contains(&s.as_str()));
            names
                .unwrap_or_else(|| panic!("no other value for {s}"))
                .iter()
                .filter(|o| **o != s)
                .map(|o| String(o.to_string()))
                .collect()
        }
        other => panic!("no other value for {other}"),
    }
}

/// Every number in a value times `f`.
fn scaled(v: &toml::Value, f: f64) -> toml::Value {
    match v {
        toml::Value::Array(a) => toml::Value::Array(a.iter().map(|x| scaled(x, f)).collect()),
        x => {
            toml::Value::Float(x.as_float().or(x.as_integer().map(|i| i as f64)).unwrap_or(0.0) * f)
        }
    }
}

/// `cfg` with `key` set to `value`, if that is a valid config.
fn with<T: serde::Serialize + serde::de::DeserializeOwned>(
    cfg: &T,
    key: &str,
    value: &toml::Value,
) -> Option<T> {
    let mut t = toml::Value::try_from(cfg).unwrap();
    let mut at = &mut t;
    let (last, path) = key
        .split('.')
        .collect::<Vec<_>>()
        .split_last()
        .map(|(l, p)| (l.to_string(), p.to_vec()))
        .unwrap();
    for k in path {
        at = at.get_mut(k).unwrap();
    }
    at.as_table_mut().unwrap().insert(last, value.clone());
    t.try_into().ok()
}

/// A key that some change of it, in some context, changes the outcome of; the contexts' keys
/// that none does.
fn inert_keys<T: serde::Serialize + serde::de::DeserializeOwned + Clone>(
    contexts: &[T],
    valid: impl Fn(&T) -> bool,
    outcome: impl Fn(&T) -> String,
) -> Vec<String> {
    let mut all: Vec<String> = Vec::new();
    let mut live: Vec<String> = Vec::new();
    for c in contexts {
        let base = outcome(c);
        let mut keys = Vec::new();
        leaves("", &toml::Value::try_from(c).unwrap(), &mut keys);
        for (key, value) in keys.into_iter().filter(|(k, _)| !k.ends_with("kind")) {
            all.push(key.clone());
            let changed = changes(&value)
                .iter()
                .filter_map(|v| with(c, &key, v))
                .filter(|c| valid(c))
                .any(|c| outcome(&c) != base);
            if changed {
                live.push(key);
            }
        }
    }
    all.sort();
    all.dedup();
    all.retain(|k| !live.contains(k));
    all
}

/// The camera's optical frame in a world with z up, looking along +x from 1 m high, panning
/// slowly.
fn camera_at(t: f64) -> Isometry3<f64> {
    let look = Matrix3::from_columns(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
    let pan = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.08 * (0.7 * t).sin());
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 1.0),
        pan * UnitQuaternion::from_matrix(&look),
    )
}

/// The LiDAR in the camera's frame: x forward, as on the rig.
fn t_cam_lidar() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.03, 0.03, -0.006),
        UnitQuaternion::from_matrix(&Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0)),
    )
}

/// The drone: crossing the view 4 m out and climbing, hidden from 5.6 to 6.2 s, when it passes a
/// post, speeding up from 8 s and out of the view from about 9.3 s.
fn drone_at(t: f64) -> Point3<f64> {
    let y = -1.2 + 0.3 * t + 0.5 * (t - 8.0).max(0.0).powi(2);
    Point3::new(4.0 + 0.3 * (0.9 * t).sin(), y, 1.3 + 0.08 * t)
}

fn hidden(t: f64) -> bool {
    (5.6..6.2).contains(&t)
}

/// The foot of the post the drone passes while hidden, 0.25 m behind where it is then; the post
/// stands 0.55 m high, its top 0.1 m above the drone.
fn post() -> Point3<f64> {
    drone_at(5.9) + Vector3::new(0.25, 0.0, -0.45)
}

/// The drone's returns miss the LiDAR a while it is in the camera's view (a gap in the pattern):
/// its boxes' ROIs then hold the wall behind.
fn lidar_misses_drone(t: f64) -> bool {
    (2.0..2.3).contains(&t)
}

/// A deterministic jitter in [-1, 1].
fn jitter(i: u64) -> f64 {
    let x = (i.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64;
    2.0 * x - 1.0
}

/// The LiDAR frame ending at t: the drone's returns (while in view and not hidden; every 25th
/// frame a fragment 0.3 m off), a wall 7 m out behind its path and the post (but for a gap
/// before the drone reaches it), each return from the LiDAR as it was at the frame's end.
fn frame(t: f64, i: u64) -> PointCloud {
    let k = CameraIntrinsics::D435I_640X480;
    let mut world = Vec::new();
    let d = drone_at(t);
    if !hidden(t) && !lidar_misses_drone(t) && k.sees(&(camera_at(t).inverse() * d)) {
        let off = if i.is_multiple_of(25) { Vector3::new(0.0, 0.3, 0.0) } else { Vector3::zeros() };
        world.extend((0..25).map(|k| {
            d + off
                + Vector3::new(
                    -0.05 + 0.04 * jitter(i * 13 + k),
                    0.18 * jitter(i * 31 + k),
                    0.03 * jitter(i * 17 + k),
                )
        }));
    }
    if (1.0..1.6).contains(&t) || (7.0..7.3).contains(&t) {
        // A branch a metre in front of the drone, on the line of sight; later a leaf half a
        // metre in front.
        let gap = if t < 7.0 { 1.0 } else { 0.5 };
        let nearer = d - (d.coords - camera_at(t).translation.vector).normalize() * gap;
        world.extend((0..6).map(|k| {
            nearer + Vector3::new(0.0, 0.01 * jitter(i * 5 + k), 0.01 * jitter(i * 3 + k))
        }));
    }
    for a in 0..50 {
        for b in 0..30 {
            world.push(Point3::new(
                7.0,
                -1.0 + 0.05 * a as f64 + 0.01 * jitter(i + a),
                1.0 + 0.05 * b as f64,
            ));
        }
    }
    if !(4.8..5.6).contains(&t) {
        let p = post();
        world.extend((0..111).map(|k| {
            p + Vector3::new(
                0.0,
                0.02 * (k % 3) as f64,
                0.015 * (k / 3) as f64 + 0.003 * jitter(i * 7 + k),
            )
        }));
    }
    let to_lidar = (camera_at(t) * t_cam_lidar()).inverse();
    let points = world
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let q = to_lidar * p;
            LidarPoint {
                p: q.cast::<f32>(),
                offset_s: 0.02 * (k % 10) as f32 / 10.0,
                intensity: 40,
            }
        })
        .collect();
    PointCloud { stamp_s: t - 0.02, duration_s: 0.02, points }
}

/// The box of the drone in the image taken at t, and the depth image of that instant.
fn image(k: &CameraIntrinsics, t: f64) -> Option<(BBox, DepthImage)> {
    let c = camera_at(t).inverse() * drone_at(t);
    let uv = k.project(&c).filter(|_| !hidden(t) && k.sees(&c))?;
    let (hw, hh) = (0.2 * k.fx / c.z, 0.07 * k.fy / c.z);
    let b = BBox { u0: uv.x - hw, v0: uv.y - hh, u1: uv.x + hw, v1: uv.y + hh };
    let mut depth_mm = vec![7000u16; (k.width * k.height) as usize];
    for v in b.v0.max(0.0) as u32..(b.v1 as u32).min(k.height) {
        for u in b.u0.max(0.0) as u32..(b.u1 as u32).min(k.width) {
            depth_mm[(v * k.width + u) as usize] = (c.z * 1000.0) as u16;
        }
    }
    Some((b, DepthImage { stamp_s: t, width: k.width, height: k.height, depth_mm }))
}

/// The post's box in the image taken at t.
fn post_box(t: f64) -> BBox {
    let k = CameraIntrinsics::D435I_640X480;
    let post = camera_at(t).inverse() * (post() + Vector3::new(0.0, 0.02, 0.27));
    let uv = k.project(&post).unwrap();
    BBox { u0: uv.x - 10.0, v0: uv.y - 20.0, u1: uv.x + 10.0, v1: uv.y + 20.0 }
}

/// The tracker's estimates over 12 s: poses every frame, a box (60 ms late) every third frame
/// and once on the post, for the first second with a more confident box on the post beside it
/// every time (a static false positive), a LiDAR frame every 20 ms.
fn track(cfg: &FusionConfig) -> String {
    let k = CameraIntrinsics::D435I_640X480;
    let mut f = Fusion::new(cfg.clone(), k, t_cam_lidar());
    let mut out = String::new();
    for i in 1..=600u64 {
        let t = i as f64 * 0.02;
        f.on_pose(t - 0.02, camera_at(t - 0.02));
        f.on_pose(t, camera_at(t));
        if i % 3 == 0
            && let Some((b, depth)) = image(&k, t - 0.06)
        {
            if t < 1.0 {
                f.on_boxes(&[post_box(t), b], t - 0.06, Some(depth));
            } else {
                f.on_box(b, t - 0.06, Some(depth));
            }
        }
        if i == 150 {
            f.on_box(post_box(t), t, None);
        }
        let e = f.on_lidar(&frame(t, i));
        out += &format!("{:?} {:?} {:?}\n", e.step, e.p_cam, e.covariance);
    }
    out
}

#[test]
fn every_tracker_key_changes_what_the_tracker_estimates() {
    // The paper's tracker, as its overlay gives it.
    let overlay =
        std::fs::read_to_string(common::repo().join("scenes/overlays/paper_tracker.toml")).unwrap();
    let paper: FusionConfig =
        overlay.parse::<toml::Table>().unwrap()["tracker"].clone().try_into().unwrap();
    let coasting = FusionConfig {
        max_unseen_s: f64::INFINITY,
        max_box_gap_s: f64::INFINITY,
        max_out_of_view_s: f64::INFINITY,
        ..Default::default()
    };
    let contexts = [
        FusionConfig::default(),
        FusionConfig { max_unseen_s: f64::INFINITY, ..Default::default() },
        FusionConfig { latency_aware: true, ..Default::default() },
        FusionConfig { lost_sigma_m: f64::INFINITY, ..coasting.clone() },
        coasting,
        paper,
    ];
    let base = track(&contexts[0]);
    assert!(
        base.contains("Updated(Cluster)")
            && base.contains("Updated(Lidar)")
            && base.contains("Lost"),
        "the sequence exercises too little:\n{base}"
    );
    let inert = inert_keys(&contexts, |c| c.validate().is_ok(), track);
    assert!(inert.is_empty(), "[tracker] keys no change of which changes the estimates: {inert:?}");
}

/// The follower's twists over 20 s: the UGV starts with its back to the drone, which circles
/// 2–8 m around, lost for a while and for good from 14 s; a wall, a low kerb, a branch and a
/// crate seen only at first in the LiDAR's returns (those within its field of view and beyond
/// its blind zone); the UGV moving as commanded.
fn follow(cfg: &FollowConfig) -> String {
    let mut f = Follower::new(cfg.clone(), 1.5);
    let mut ugv = Pose2 { p: Vector2::zeros(), yaw: std::f64::consts::PI };
    let mut out = String::new();
    let mut obstacles: Vec<Point3<f64>> = (0..30)
        .flat_map(|k| {
            let k = k as f64;
            [
                Point3::new(3.0, -1.5 + 0.1 * k, 0.3),
                Point3::new(-1.0, 0.8 + 0.05 * k, 0.1),
                Point3::new(1.8, -0.5 + 0.03 * k, 1.0),
            ]
        })
        .collect();
    // The ground, which tells the follower where it has seen the way clear.
    obstacles.extend(
        (0..400)
            .map(|k| Point3::new(-5.0 + 0.5 * (k % 20) as f64, -5.0 + 0.5 * (k / 20) as f64, 0.0)),
    );
    for i in 0..1000u64 {
        let t = i as f64 * 0.02;
        let r = 5.0 + 3.0 * (0.3 * t + 3.2).sin();
        let drone = Vector2::new(r * (0.25 * t).cos(), r * (0.25 * t).sin());
        let seen = !(8.0..10.0).contains(&t) && t < 14.0;
        // The returns in the UGV's levelled frame.
        let (s, c) = ugv.yaw.sin_cos();
        // A crate the UGV faces at first, then turns its back on to face the drone: it is seen
        // for the first 1.5 s only, and is behind the UGV when it backs off.
        let crate_ =
            (0..10).map(|k| Point3::new(-1.5, -0.15 + 0.03 * k as f64, 0.3)).filter(|_| t < 1.5);
        let points = obstacles
            .iter()
            .copied()
            .chain(crate_)
            .map(|p| {
                let d = p.xy() - ugv.p;
                Point3::new(c * d.x + s * d.y, -s * d.x + c * d.y, p.z)
            })
            .filter(|p| p.x > 1.0 && p.y.abs() < p.x * 0.7);
        f.observe(t, &ugv, points, seen.then_some(drone));
        f.observe_height(1.0 + 0.5 * (0.5 * t).sin(), 0.37);
        let tw: Twist = f.step(seen.then_some(drone), &ugv, 0.02);
        ugv.yaw += tw.w_radps * 0.02;
        ugv.p += Vector2::new(ugv.yaw.cos(), ugv.yaw.sin()) * tw.v_mps * 0.02;
        out += &format!("{:.9} {:.9}\n", tw.v_mps, tw.w_radps);
    }
    out
}

#[test]
fn every_follower_key_changes_what_the_follower_commands() {
    let near = FollowConfig { standoff_m: 3.0, ki_yaw: 0.1, ..Default::default() };
    let fast = FollowConfig { max_speed_mps: 1.5, ..Default::default() };
    let contexts = [FollowConfig::default(), near, fast];
    let inert = inert_keys(&contexts, |c| c.validate().is_ok(), follow);
    assert!(inert.is_empty(), "[follow] keys no change of which changes the commands: {inert:?}");
}

#[test]
fn a_tracker_or_follower_key_set_from_the_command_line_reaches_the_loops_tracker() {
    let sc = scenario(
        "outdoor_follow.toml",
        &[
            "detector.kind=oracle",
            "tracker.roi.tau=0.4",
            "tracker.gate={kind=\"distance\",m2=0.5}",
            "follow.avoid.margin_m=0.3",
        ],
    );
    let setup = sc.perception_setup().unwrap();
    assert_eq!(setup.tracker.roi.tau, 0.4);
    assert_eq!(setup.tracker.gate, tracker::fusion::Gate::Distance { m2: 0.5 });
    assert_eq!(setup.follow.expect("outdoor_follow follows").avoid.margin_m, 0.3);
}

#[test]
fn the_flight_controllers_gains_reach_the_flight() {
    let error = |sets: &[&str]| {
        let mut all = vec!["duration_s=3"];
        all.extend_from_slice(sets);
        fly("indoor_circle.toml", &all).score.uav.reference_rmse_m
    };
    let stock = error(&[]);
    let soft = error(&["uav.controller.pos_p=[0.5,0.5,0.5]"]);
    assert!(soft > 1.5 * stock, "a softer position loop tracked as well: {soft} vs {stock}");
}
