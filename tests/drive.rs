//! The Scout-mini drives what it is commanded (issue: "The world", done-when bars).
mod common;

use common::fly;

fn twist(v: f64, w: f64) -> String {
    format!("ugv.twist=[{{at_s=0.0,v_mps={v},w_radps={w}}}]")
}

#[test]
fn reaches_1_mps_within_1_5_s() {
    let out = fly("outdoor_drive.toml", &[&twist(1.0, 0.0), "duration_s=4"]);
    let reached = out.trace.iter().find(|s| s.v >= 0.97).map(|s| s.t);
    assert!(reached.is_some_and(|t| t <= 1.5), "reached 1 m/s at {reached:?}");
    let late: Vec<f64> = out.trace.iter().filter(|s| s.t > 2.0).map(|s| s.v).collect();
    assert!(late.iter().all(|v| (v - 1.0).abs() < 0.05), "speed not held at 1 m/s");
}

#[test]
fn holds_a_half_metre_half_radian_arc_within_10_percent() {
    for scene in ["outdoor_field.xml", "indoor_vicon.xml"] {
        // Indoors, start so the 1 m-radius arc stays clear of the furniture.
        let out = fly(
            "outdoor_drive.toml",
            &[
                &twist(0.5, 0.5),
                "duration_s=8",
                &format!("scene={scene}"),
                "ugv.start=[0.0,-1.0,0.0]",
                "uav.flight={kind=\"hover\",position=[2.5,2.5,1.0]}",
            ],
        );
        let steady: Vec<_> = out.trace.iter().filter(|s| s.t > 2.5).collect();
        let n = steady.len() as f64;
        let v = steady.iter().map(|s| s.v).sum::<f64>() / n;
        let w = steady.iter().map(|s| s.w).sum::<f64>() / n;
        assert!(
            (v - 0.5).abs() <= 0.05 && (w - 0.5).abs() <= 0.05,
            "{scene}: mean twist ({v:.3}, {w:.3})"
        );
        // Scrubbing tyres chatter; over any half second the arc is held within 10 %.
        for window in steady.windows(50) {
            let wm = window.iter().map(|s| s.w).sum::<f64>() / 50.0;
            let vm = window.iter().map(|s| s.v).sum::<f64>() / 50.0;
            assert!(
                (wm - 0.5).abs() <= 0.05 && (vm - 0.5).abs() <= 0.05,
                "{scene}: 0.5 s mean twist ({vm:.3}, {wm:.3}) at t = {:.2}",
                window[0].t
            );
        }
        // A 1 m-radius arc: the path curves back on itself.
        let p = &out.trace.last().unwrap().ugv;
        assert!(p.xy().norm() < 2.1, "{scene}: ended {:.2} m from the start", p.xy().norm());
    }
}

#[test]
fn respects_the_speed_limit() {
    let out = fly("outdoor_drive.toml", &[&twist(5.0, 0.0), "duration_s=5"]);
    let vmax = out.trace.iter().map(|s| s.v).fold(0.0, f64::max);
    assert!(vmax <= 3.05 && vmax > 2.5, "top speed {vmax:.2} m/s (Scout-mini: 3 m/s)");
}

#[test]
fn backed_into_the_parked_car_it_turns_away_once_told() {
    // The 600 s follow's wedge (docs/notes/2026-12-23-a-tracker-that-looks-near-its-prediction-the-wedged-base.md): backed at 0.93 m/s into the
    // car's flank for 1.5 s, then told to turn in place. With the base's speed loop wound up
    // against the car it went on pushing back and turned under 0.05 rad a second.
    let profile = "ugv.twist=[{at_s=0.0,v_mps=-0.93,w_radps=0.0},{at_s=3.5,v_mps=0.0,w_radps=-0.5},{at_s=7.0,v_mps=0.0,w_radps=0.0}]";
    let out = fly(
        "outdoor_drive.toml",
        &[
            profile,
            "ugv.start=[9.18,7.02,-69.9]",
            "duration_s=7",
            "uav.flight={kind=\"hover\",position=[4.0,0.0,1.5]}",
        ],
    );
    let at = |t: f64| out.trace.iter().find(|s| s.t >= t).expect("in the run");
    assert!(
        (at(3.4).ugv.xy() - at(2.6).ugv.xy()).norm() < 0.05,
        "not against the car: {:?} → {:?}",
        at(2.6).ugv,
        at(3.4).ugv
    );
    let turned = (at(6.9).ugv_yaw - at(3.5).ugv_yaw).abs();
    assert!(turned > 1.0, "turned {turned:.3} rad in 3.4 s on a 0.5 rad/s command");
}
