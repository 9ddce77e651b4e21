//! `tandem stress`: generated flights the shipped scenarios do not have; here a small subset of
//! the suite (docs/PERFORMANCE.md has the whole one), with the ground-truth detector.
mod common;

use common::tandem;

#[test]
fn a_generated_indoor_and_outdoor_flight_are_tracked_without_a_false_lock() {
    let out = tandem(&[
        "stress",
        "--start",
        "8",
        "--flights",
        "2",
        "--detector",
        "oracle",
        "--duration-s",
        "5",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let results = s["results"].as_array().unwrap();
    assert_eq!(results.len(), 2);
    assert!(
        results[0]["name"].as_str().unwrap().starts_with("08 indoor")
            && results[1]["name"].as_str().unwrap().contains("outdoor"),
        "{s}"
    );
    for r in results {
        assert_eq!(r["false_lock_fraction"].as_f64(), Some(0.0), "{r}");
        // These two keep the drone in the image throughout.
        assert!(r["in_view_fraction"].as_f64().is_some_and(|v| v > 0.95 && v <= 1.0), "{r}");
        assert!(r["rmse_3d_m"].as_f64().is_some_and(|e| e < 0.3), "{r}");
        // A flight the drone cannot fly is drawn again.
        assert!(r["uav_reference_rmse_m"].as_f64().is_some_and(|e| e <= 0.2), "{r}");
    }
    // The same seed draws the same flights.
    let again = tandem(&[
        "stress",
        "--start",
        "8",
        "--flights",
        "2",
        "--detector",
        "oracle",
        "--duration-s",
        "5",
    ]);
    assert_eq!(out.stdout, again.stdout);
}

#[test]
fn stress_arguments_that_mean_nothing_are_refused() {
    for args in [
        &["stress", "--flights", "0"][..],
        &["stress", "--detector", "yolo"],
        &["stress", "--duration-s", "0.5"],
    ] {
        let out = tandem(args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
