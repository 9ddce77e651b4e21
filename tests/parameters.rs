//! Every runtime parameter of the method is reachable from the command line: each key of
//! `[tracker]` (with its nested tables) and `[follow]`, set with `--set`, reaches
//! the configuration the tracker and the follower are built from; the flight controller's gains
//! reach the flight.
mod common;

use common::{fly, scenario};

/// A different valid value for a leaf of the defaults.
fn changed(key: &str, v: &toml::Value) -> toml::Value {
    match v {
        toml::Value::Boolean(b) => toml::Value::Boolean(!b),
        toml::Value::Integer(i) => toml::Value::Integer(i + 1),
        toml::Value::Float(x) => toml::Value::Float(if *x == 0.0 { 0.01 } else { x * 0.75 }),
        toml::Value::String(s) if key == "tracker.mode" => {
            toml::Value::String(if s == "fusion" { "lidar-only" } else { "fusion" }.into())
        }
        toml::Value::String(s) if key == "tracker.frame" => {
            toml::Value::String(if s == "world" { "camera" } else { "world" }.into())
        }
        toml::Value::Array(a) => toml::Value::Array(a.iter().map(|x| changed(key, x)).collect()),
        other => panic!("no changed value for {key} = {other}"),
    }
}

fn leaves(prefix: &str, v: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    match v {
        toml::Value::Table(t) => {
            t.iter().for_each(|(k, v)| leaves(&format!("{prefix}.{k}"), v, out))
        }
        leaf => out.push((prefix.to_string(), leaf.clone())),
    }
}

/// The value at a dotted key of a serialised config.
fn at<'a>(v: &'a toml::Value, key: &str) -> &'a toml::Value {
    key.split('.').skip(1).fold(v, |v, k| v.get(k).unwrap_or_else(|| panic!("{key}: no `{k}`")))
}

#[test]
fn every_tracker_and_follower_key_set_from_the_command_line_reaches_the_runtime() {
    let defaults = [
        ("tracker", toml::Value::try_from(tracker::fusion::FusionConfig::default()).unwrap()),
        ("follow", toml::Value::try_from(tracker::follow::FollowConfig::default()).unwrap()),
    ];
    let mut keys = Vec::new();
    for (table, v) in &defaults {
        leaves(table, v, &mut keys);
    }
    // The tagged tables' kinds are checked below, with their other variants' keys.
    keys.retain(|(k, _)| !k.ends_with(".kind"));
    assert!(keys.len() >= 25, "{keys:?}");
    for (key, default) in keys {
        let value = changed(&key, &default);
        let set = format!("{key}={value}");
        let sc = scenario("outdoor_follow.toml", &["detector.kind=oracle", &set]);
        let setup = sc.perception_setup().unwrap_or_else(|e| panic!("{set}: {e}"));
        let follow = setup.follow.expect("outdoor_follow follows");
        let built = if key.starts_with("tracker.") {
            toml::Value::try_from(&setup.tracker)
        } else {
            toml::Value::try_from(&follow)
        }
        .unwrap();
        assert_eq!(at(&built, &key), &value, "{set} did not reach the runtime");
    }
    let paper = scenario(
        "outdoor_follow.toml",
        &[
            "detector.kind=oracle",
            "tracker.noise={kind=\"paper\",q_vel=3.0}",
            "tracker.gate={kind=\"distance\",m2=0.5}",
            "tracker.measurement_noise={kind=\"paper\",r=0.2}",
        ],
    );
    let t = paper.perception_setup().unwrap().tracker;
    assert_eq!(t.noise, tracker::kalman::ProcessNoise::Paper { q_pos: 0.01, q_vel: 3.0 });
    assert_eq!(t.gate, tracker::fusion::Gate::Distance { m2: 0.5 });
    assert_eq!(t.measurement_noise, tracker::fusion::MeasurementNoise::Paper { r: 0.2 });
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
