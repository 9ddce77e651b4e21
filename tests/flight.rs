//! The drone flies what it is told (issue: "The world", done-when bars).
mod common;

use common::{authors_flight, fly};
use sim::run::Sample;

/// The room's inner walls are at ±3.5 m; the airframe's half-span is 0.22 m.
fn assert_stays_upright_in_the_room(trace: &[Sample]) {
    for s in trace {
        assert!(s.tilt_deg < 60.0, "tilted {:.1}° at t = {:.2}", s.tilt_deg, s.t);
        assert!(
            s.uav.x.abs() < 3.28 && s.uav.y.abs() < 3.28,
            "left the room at t = {:.2}: {:?}",
            s.t,
            s.uav
        );
        assert!(s.uav.z > 0.1 && s.uav.z < 2.5, "height {:.2} at t = {:.2}", s.uav.z, s.t);
    }
}

#[test]
fn hover_holds_within_3_cm_for_10_s() {
    let out = fly("indoor_hover.toml", &[]);
    assert!(out.score.sim_seconds >= 10.0);
    assert!(
        out.score.uav.max_error_m <= 0.03,
        "max hover error {:.4} m",
        out.score.uav.max_error_m
    );
    assert_stays_upright_in_the_room(&out.trace);
}

#[test]
fn hover_holds_in_gusts() {
    // 0.5 m/s gusts through the airframe's drag: still within 3 cm.
    let out = fly("indoor_hover.toml", &["uav.wind.gust_mps=0.5"]);
    assert!(
        out.score.uav.max_error_m <= 0.03,
        "max hover error in gusts {:.4} m",
        out.score.uav.max_error_m
    );
    assert!(out.score.uav.max_error_m > 1e-4, "gusts should disturb the hover");
}

#[test]
fn circle_of_2_m_at_1_mps_within_5_cm_rmse() {
    let out = fly("indoor_circle.toml", &[]);
    let u = &out.score.uav;
    assert!(u.reference_rmse_m <= 0.05, "circle RMSE {:.4} m", u.reference_rmse_m);
    // It really flew the circle: 1 m/s for most of 20 s covers ~18 m.
    let path: f64 = out.trace.windows(2).map(|w| (w[1].uav - w[0].uav).norm()).sum();
    assert!(path > 17.0 && path < 19.5, "path length {path:.2} m");
    assert_stays_upright_in_the_room(&out.trace);
}

#[test]
fn figure_eight_at_2_mps_within_10_cm_rmse() {
    let out = fly("indoor_figure8.toml", &[]);
    let u = &out.score.uav;
    assert!(u.reference_rmse_m <= 0.10, "figure-eight RMSE {:.4} m", u.reference_rmse_m);
    assert!(u.max_tilt_deg > 20.0, "a 2 m/s figure-eight needs a bank: {:.1}°", u.max_tilt_deg);
    assert_stays_upright_in_the_room(&out.trace);
}

#[test]
fn climb_and_descend_within_5_cm_rmse() {
    let out = fly("indoor_climb.toml", &[]);
    assert!(
        out.score.uav.reference_rmse_m <= 0.05,
        "climb RMSE {:.4}",
        out.score.uav.reference_rmse_m
    );
    let (lo, hi) =
        out.trace.iter().fold((f64::MAX, f64::MIN), |(a, b), s| (a.min(s.uav.z), b.max(s.uav.z)));
    assert!((lo - 0.5).abs() < 0.05 && (hi - 2.0).abs() < 0.05, "heights {lo:.2}..{hi:.2}");
}

#[test]
fn authors_real_path_replayed_within_10_cm_outside_discontinuities() {
    let file = authors_flight();
    let out = fly(
        "indoor_replay.toml",
        &[&format!("uav.flight.file={}", file.display()), "perception.enabled=false"],
    );
    let u = &out.score.uav;
    assert!(u.reference_rmse_m <= 0.10, "replay RMSE {:.4} m", u.reference_rmse_m);
    // The log's three jumps (2.9 m, 1.0 m, 1.7 m) are transfers, excluded; the rest is scored.
    assert!(
        u.scored_fraction > 0.8 && u.scored_fraction < 0.95,
        "scored fraction {:.3}",
        u.scored_fraction
    );
    // The flight covers the log's extent (x -1.6..2.6, y -2.8..2.1 m, smoothed inward a little).
    let (xmin, xmax) =
        out.trace.iter().fold((f64::MAX, f64::MIN), |(a, b), s| (a.min(s.uav.x), b.max(s.uav.x)));
    assert!(xmin < -1.2 && xmax > 2.3, "x range {xmin:.2}..{xmax:.2}");
    assert_stays_upright_in_the_room(&out.trace);
}

#[test]
fn pilot_flights_stay_in_the_room_under_the_speed_limit() {
    for seed in ["seed=1", "seed=2", "seed=3"] {
        let out = fly("indoor_pilot.toml", &[seed]);
        assert!(
            out.score.uav.reference_rmse_m <= 0.05,
            "{seed}: RMSE {:.4}",
            out.score.uav.reference_rmse_m
        );
        assert_stays_upright_in_the_room(&out.trace);
        let vmax = out
            .trace
            .windows(2)
            .map(|w| (w[1].reference - w[0].reference).norm() / (w[1].t - w[0].t))
            .fold(0.0, f64::max);
        assert!(vmax <= 1.02, "{seed}: reference speed {vmax:.3} m/s over the 1 m/s limit");
    }
}

#[test]
fn another_seed_flies_another_pilot_flight() {
    let a = fly("indoor_pilot.toml", &["seed=1", "duration_s=10"]);
    let b = fly("indoor_pilot.toml", &["seed=2", "duration_s=10"]);
    let apart =
        a.trace.iter().zip(&b.trace).map(|(x, y)| (x.uav - y.uav).norm()).fold(0.0, f64::max);
    assert!(apart > 0.5, "seeds 1 and 2 flew within {apart:.3} m of each other");
}
