//! `tandem stress`: a seeded generator of flights the shipped scenarios do not have, run one
//! after the other and scored, to measure the tracker where it is weak rather than where it was
//! tuned. Two kinds alternate:
//! - indoors, hand-held (the authors' room): the head held still or walked, aimed at the drone
//!   (panning) or fixed; the drone flies a figure-eight, a circle or waypoints at 0.5–3 m/s and
//!   0.5–2.3 m high, most flights 0.3–1 m in front of the east wall or its furniture, 1–7 m from
//!   the head;
//! - outdoors, following: the Scout-mini starts facing a tree or the building 6–16 m away and
//!   follows a drone flying waypoints around it, so that trunks, crowns and walls stand along the
//!   line of sight and behind the drone, while the UGV turns after it.
//!
//! Every third flight is flown in a procedural scene instead (`tandem scene`), indoors and
//! outdoors in turn, of a seed never used for training the shipped detector (10 000 on): in a
//! room, the head in its clear middle and the drone near the walls' furniture and clutter; on
//! grounds, the Scout-mini at the clear disc's edge facing out, following a drone among the
//! trees, vehicles, fences and buildings beyond it, which cross the line of sight. The table
//! names each flight's scene.
//!
//! A drawn flight the scene cannot hold (placement, speed), one that comes within 1.2 m of the
//! hand-held head (inside the Avia's blind zone), or one the drone cannot fly (more than
//! `FLYABLE_M` off its reference over the run) is drawn again. The table gives per
//! flight the 3D RMSE, p95, the false-lock share and the RMSE at ranges ≤ 5 m.
use std::path::{Path, PathBuf};

use tracker::sensors::CameraIntrinsics;

use anyhow::Context;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use sim::procedural::{GROUNDS_CLEAR_M, Layout, ROOM_BAND_M, SceneKind};

use crate::CliError;

#[derive(clap::Args)]
pub struct StressArgs {
    /// How many flights.
    #[arg(long, default_value_t = 40, value_parser = crate::cli::count::<1, 10_000>)]
    flights: usize,
    /// The index of the first flight: `--start 16 --flights 1` runs the suite's flight 16 alone.
    #[arg(long, default_value_t = 0, value_parser = crate::cli::count::<0, 1_000_000>)]
    start: usize,
    /// Seeds the generator (and each flight's scenario seed).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Simulated seconds per flight.
    #[arg(long, default_value_t = 15.0, value_parser = crate::cli::sim_seconds)]
    duration_s: f64,
    /// `learned` (the shipped model) or `oracle`.
    #[arg(long, default_value = "learned")]
    detector: String,
    /// Further overrides for every flight, e.g. --set 'tracker.frame="camera"'.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Overlays for every flight, e.g. --config scenes/overlays/paper_tracker.toml.
    #[arg(long = "config", value_name = "FILE")]
    config: Vec<PathBuf>,
}

#[derive(serde::Serialize)]
struct FlightResult {
    name: String,
    /// The scene: a shipped one's file name, or a procedural one's `generated_KIND_SEED`.
    scene: String,
    sets: Vec<String>,
    rmse_3d_m: Option<f64>,
    p95_error_m: Option<f64>,
    false_lock_fraction: f64,
    locked_fraction: f64,
    /// Share of the frames since the first lock (as `locked_fraction`'s) with the drone in the
    /// camera's image: a flight locked far less than this lost a drone it could see; one locked
    /// about as much lost it to the geometry (above or beside the view).
    in_view_fraction: f64,
    /// RMSE over the frames with the drone within 5 m of the camera; null with none.
    rmse_within_5m: Option<f64>,
    seconds_within_5m: f64,
    median_range_m: f64,
    /// How the drone flew its reference: RMSE from it, m, and its largest tilt, degrees.
    uav_reference_rmse_m: f64,
    uav_max_tilt_deg: f64,
}

/// The largest RMSE from its flight's reference at which the drone counts as having flown it, m
/// (flyable flights stay within centimetres; unflyable ones are metres off).
const FLYABLE_M: f64 = 0.2;

fn arr(p: &[f64]) -> String {
    format!("[{}]", p.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>().join(","))
}

/// An indoor hand-held flight, as `--set` overrides of scenes/indoor_tracking.toml.
fn indoor(rng: &mut ChaCha8Rng) -> (String, Vec<String>) {
    let r = |rng: &mut ChaCha8Rng, a: f64, b: f64| rng.random_range(a..b);
    let head = [r(rng, -3.0, 0.5), r(rng, -2.2, 2.2), r(rng, 1.0, 1.6)];
    let walk = rng.random_bool(0.4);
    let path = if walk {
        format!("[{},{}]", arr(&head), arr(&[head[0], -head[1] * 0.5, head[2]]))
    } else {
        format!("[{}]", arr(&head))
    };
    // The flight's centre: most of them a short way in front of the east wall (x = 3.5) or the
    // cabinets along it, else anywhere in the room's far half.
    let near_wall = rng.random_bool(0.7);
    let speed = r(rng, 0.5, 3.0);
    let z = r(rng, 0.5, 2.3);
    let (kind, flight) = match rng.random_range(0..3) {
        0 => {
            let (l, w) = (r(rng, 1.0, 2.6), r(rng, 0.6, 1.8));
            let cx = if near_wall { 3.5 - r(rng, 0.3, 1.0) - l / 2.0 } else { r(rng, -0.5, 2.0) };
            (
                "figure8",
                format!(
                    "{{kind=\"figure8\",center={},length_m={l:.2},width_m={w:.2},speed_mps={speed:.2}}}",
                    arr(&[cx, r(rng, -1.5, 1.5), z])
                ),
            )
        }
        1 => {
            let radius = r(rng, 0.4, 1.2);
            let cx = if near_wall { 3.5 - r(rng, 0.3, 1.0) - radius } else { r(rng, -0.5, 2.0) };
            (
                "circle",
                format!(
                    "{{kind=\"circle\",center={},radius_m={radius:.2},speed_mps={speed:.2},height_m={z:.2}}}",
                    arr(&[cx, r(rng, -1.5, 1.5)])
                ),
            )
        }
        _ => {
            let x = |rng: &mut ChaCha8Rng| {
                if near_wall { 3.5 - r(rng, 0.3, 1.0) } else { r(rng, -0.5, 2.5) }
            };
            let pts: Vec<String> =
                (0..4).map(|_| arr(&[x(rng), r(rng, -2.5, 2.5), r(rng, 0.5, 2.3)])).collect();
            (
                "waypoints",
                format!(
                    "{{kind=\"waypoints\",points=[{}],speed_mps={speed:.2},hold_s=0.3,loop=true}}",
                    pts.join(",")
                ),
            )
        }
    };
    let aim = if rng.random_bool(0.8) { "\"drone\"".to_string() } else { "\"fixed\"".to_string() };
    let name = format!(
        "indoor-{kind}{}{}",
        if near_wall { "-wall" } else { "" },
        if walk { "-walk" } else { "" }
    );
    (
        name,
        vec![
            format!("uav.flight={flight}"),
            format!("rig.path={path}"),
            format!("rig.aim={aim}"),
            "rig.speed_mps=0.4".into(),
        ],
    )
}

/// An outdoor following flight, as `--set` overrides of scenes/outdoor_follow.toml.
fn outdoor(rng: &mut ChaCha8Rng) -> (String, Vec<String>) {
    let r = |rng: &mut ChaCha8Rng, a: f64, b: f64| rng.random_range(a..b);
    // Obstacles of the field (centre, radius to keep clear of).
    let (what, obstacle, clear) = match rng.random_range(0..4) {
        0 => ("tree", [12.0, -6.0], 2.2),
        1 => ("tree", [-10.0, 8.0], 2.8),
        2 => ("tree", [6.0, 18.0], 2.4),
        _ => ("building", [0.0, 0.0], 7.5),
    };
    let bearing = r(rng, 0.0, std::f64::consts::TAU);
    let dist = clear + r(rng, 6.0, 10.0);
    let start = [obstacle[0] + dist * bearing.cos(), obstacle[1] + dist * bearing.sin()];
    let facing = (obstacle[1] - start[1]).atan2(obstacle[0] - start[0]);
    // Waypoints between the UGV and the obstacle and beside it, 3–8 m ahead.
    let pts: Vec<String> = (0..4)
        .map(|_| {
            let ahead = r(rng, 3.0, (dist - clear - 0.3).min(8.0));
            let side = r(rng, -3.0, 3.0);
            let (c, s) = (facing.cos(), facing.sin());
            arr(&[
                start[0] + ahead * c - side * s,
                start[1] + ahead * s + side * c,
                r(rng, 0.5, 2.5),
            ])
        })
        .collect();
    let speed = r(rng, 0.5, 3.0);
    let flight = format!(
        "{{kind=\"waypoints\",points=[{}],speed_mps={speed:.2},hold_s=0.5,loop=true}}",
        pts.join(",")
    );
    let standoff = r(rng, 3.0, 6.0);
    (
        format!("outdoor-{what}"),
        vec![
            format!("uav.flight={flight}"),
            format!("ugv.start={}", arr(&[start[0], start[1], facing.to_degrees()])),
            format!("follow.standoff_m={standoff:.1}"),
        ],
    )
}

/// An indoor hand-held flight in a generated room of half sizes `half` and height `height`: the
/// head in the clear middle, the drone near the far walls' furniture.
fn generated_room(rng: &mut ChaCha8Rng, half: [f64; 2], height: f64) -> (String, Vec<String>) {
    let r = |rng: &mut ChaCha8Rng, a: f64, b: f64| rng.random_range(a..b);
    let clear = [half[0] - ROOM_BAND_M, half[1] - ROOM_BAND_M];
    let head = [r(rng, -clear[0], 0.0), r(rng, -clear[1], clear[1]), r(rng, 1.0, 1.6)];
    let top = (height - 0.5).min(2.3);
    // Waypoints 0.4–1.3 m in from the far wall and along the side walls' far half.
    let pts: Vec<String> = (0..4)
        .map(|_| {
            let (x, y) = if rng.random_bool(0.5) {
                (half[0] - r(rng, 0.4, ROOM_BAND_M), r(rng, -clear[1], clear[1]))
            } else {
                let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                (r(rng, 0.0, clear[0]), side * (half[1] - r(rng, 0.4, ROOM_BAND_M)))
            };
            arr(&[x, y, r(rng, 0.5, top)])
        })
        .collect();
    let speed = r(rng, 0.5, 3.0);
    (
        "indoor-room".into(),
        vec![
            format!(
                "uav.flight={{kind=\"waypoints\",points=[{}],speed_mps={speed:.2},hold_s=0.3,loop=true}}",
                pts.join(",")
            ),
            format!("rig.path=[{}]", arr(&head)),
            "rig.aim=\"drone\"".into(),
            "rig.speed_mps=0.4".into(),
            format!("ugv.start={}", arr(&[-clear[0] + 0.5, -clear[1] + 0.5, 0.0])),
        ],
    )
}

/// An outdoor following flight on generated grounds: the Scout-mini 2–5 m inside the clear
/// disc's edge facing out, the drone 3–8 m ahead of it, among what stands beyond the clear disc.
fn generated_grounds(rng: &mut ChaCha8Rng) -> (String, Vec<String>) {
    let r = |rng: &mut ChaCha8Rng, a: f64, b: f64| rng.random_range(a..b);
    let (bearing, out) = (r(rng, 0.0, std::f64::consts::TAU), GROUNDS_CLEAR_M - r(rng, 2.0, 5.0));
    let start = [out * bearing.cos(), out * bearing.sin()];
    let (c, s) = (bearing.cos(), bearing.sin());
    let pts: Vec<String> = (0..4)
        .map(|_| {
            let (ahead, side) = (r(rng, 3.0, 8.0), r(rng, -3.0, 3.0));
            arr(&[
                start[0] + ahead * c - side * s,
                start[1] + ahead * s + side * c,
                r(rng, 0.5, 2.5),
            ])
        })
        .collect();
    let speed = r(rng, 0.5, 3.0);
    (
        "outdoor-grounds".into(),
        vec![
            format!(
                "uav.flight={{kind=\"waypoints\",points=[{}],speed_mps={speed:.2},hold_s=0.5,loop=true}}",
                pts.join(",")
            ),
            format!("ugv.start={}", arr(&[start[0], start[1], bearing.to_degrees()])),
            format!("follow.standoff_m={:.1}", r(rng, 3.0, 6.0)),
        ],
    )
}

fn rmse_within(trace: &[sim::scorer::TrackSample], max_range: f64) -> (Option<f64>, usize) {
    let errs: Vec<f64> = trace
        .iter()
        .filter(|s| s.truth.coords.norm() <= max_range)
        .filter_map(|s| s.estimate.map(|e| (e - s.truth).norm_squared()))
        .collect();
    let n = trace.iter().filter(|s| s.truth.coords.norm() <= max_range).count();
    ((!errs.is_empty()).then(|| (errs.iter().sum::<f64>() / errs.len() as f64).sqrt()), n)
}

pub fn stress(a: StressArgs) -> Result<(), CliError> {
    if a.flights == 0 || !(a.duration_s.is_finite() && a.duration_s >= 2.0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--flights: expected at least 1, --duration-s at least 2 s; found {} and {}",
            a.flights,
            a.duration_s
        )));
    }
    if !matches!(a.detector.as_str(), "learned" | "oracle") {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--detector: expected `learned` or `oracle`, found `{}`",
            a.detector
        )));
    }
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut results = Vec::new();
    for i in a.start..a.start + a.flights {
        let (name, scene, sets, out, k) = fly(&a, &repo, i)?;
        let r = flight_result(i, name, scene, sets, &out, &k)?;
        let f = |v: Option<f64>| v.map_or("null".to_string(), |v| format!("{v:.3}"));
        crate::console::note!(
            "{:<28} {:<24} rmse {} p95 {} false-lock {:.3} locked {:.3} in view {:.3} ≤5 m {} ({:.0} s) range {:.1} m, drone {:.2} m off its reference",
            r.name,
            r.scene,
            f(r.rmse_3d_m),
            f(r.p95_error_m),
            r.false_lock_fraction,
            r.locked_fraction,
            r.in_view_fraction,
            f(r.rmse_within_5m),
            r.seconds_within_5m,
            r.median_range_m,
            r.uav_reference_rmse_m
        );
        results.push(r);
    }
    let mut within: Vec<f64> = results.iter().filter_map(|r| r.rmse_within_5m).collect();
    within.sort_by(f64::total_cmp);
    let summary = serde_json::json!({
        "flights": results.len(),
        "detector": a.detector,
        "seed": a.seed,
        "flights_with_false_locks": results.iter().filter(|r| r.false_lock_fraction > 0.0).count(),
        "median_rmse_within_5m": within.get(within.len() / 2),
        "worst_false_lock_fraction": results.iter().map(|r| r.false_lock_fraction).fold(0.0, f64::max),
        "results": results,
    });
    crate::console::say!(
        "{}",
        serde_json::to_string_pretty(&summary).context("printing the results")?
    )?;
    Ok(())
}

/// Flight `i` of the suite: drawn (again, until the drone can fly it and the scene hold it) and
/// run; its name, its scene, the keys it set, the run and the camera's intrinsics.
fn fly(
    a: &StressArgs,
    repo: &Path,
    i: usize,
) -> Result<(String, String, Vec<String>, sim::run::RunOutput, CameraIntrinsics), CliError> {
    let mut rng =
        ChaCha8Rng::seed_from_u64(a.seed.wrapping_mul(0x9E37_79B9).wrapping_add(i as u64));
    // Every third flight in a generated scene, indoors and outdoors in turn.
    let generated = i % 3 == 2;
    let indoor_flight = if generated { (i / 3).is_multiple_of(2) } else { i.is_multiple_of(2) };
    let base = repo.join(if indoor_flight {
        "scenes/indoor_tracking.toml"
    } else {
        "scenes/outdoor_follow.toml"
    });
    let scene = generated.then(|| {
        let kind = if indoor_flight { SceneKind::Indoor } else { SceneKind::Outdoor };
        sim::procedural::generate(
            kind,
            10_000 + a.seed * 100 + i as u64,
            &repo.join("scenes/models"),
        )
    });
    let scene_file = match &scene {
        Some(s) => {
            let dir = std::env::temp_dir().join(format!("tandem-stress-{}", std::process::id()));
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let file = dir.join(format!("{}.xml", s.name));
            std::fs::write(&file, &s.mjcf)
                .with_context(|| format!("writing {}", file.display()))?;
            Some(file)
        }
        None => None,
    };
    let mut attempt = 0;
    loop {
        attempt += 1;
        let (name, mut drawn) = match scene.as_ref().map(|s| s.layout) {
            Some(Layout::Room { half, height_m }) => generated_room(&mut rng, half, height_m),
            Some(Layout::Grounds) => generated_grounds(&mut rng),
            None if indoor_flight => indoor(&mut rng),
            None => outdoor(&mut rng),
        };
        // The table names the scene by its file (`tandem scene` writes it again from the seed);
        // the run reads it where it was written, a folder of this process's own.
        let mut sets = drawn.clone();
        if let (Some(f), Some(s)) = (&scene_file, &scene) {
            drawn.push(format!("scene=\"{}.xml\"", s.name));
            sets.push(format!("scene={:?}", f.display().to_string()));
        }
        sets.extend([
            format!("duration_s={}", a.duration_s),
            format!("seed={}", a.seed * 1000 + i as u64),
            format!("detector.kind=\"{}\"", a.detector),
        ]);
        sets.extend(a.set.iter().cloned());
        let sc = sim::scenario::Scenario::load_with(&base, &a.config, &sets)?;
        // Indoors the drone stays 1–8 m from the head (the Avia is blind within 1 m).
        if let Some(h) = sc.handheld() {
            let trajectory = sc.trajectory()?;
            let ranges = (0..=(a.duration_s * 10.0) as usize)
                .map(|k| k as f64 / 10.0)
                .map(|t| (trajectory.at(t).p - h.path.at(t).p.xyz()).norm());
            let (lo, hi) = ranges.fold((f64::MAX, 0.0f64), |(lo, hi), r| (lo.min(r), hi.max(r)));
            if (lo < 1.2 || hi > 8.0) && attempt < 50 {
                continue;
            }
        }
        match sim::run::run(&sc) {
            // A flight the drone cannot fly (it overshoots its reference by metres, flips,
            // or strikes the wall: a tight figure-eight at 2.5 m/s) is outside what the
            // suite stands for, drones flying at up to 3 m/s: draw another.
            Ok(out) if out.score.uav.reference_rmse_m > FLYABLE_M && attempt < 50 => continue,
            Ok(out) => {
                let scene = scene.as_ref().map_or_else(
                    || {
                        sc.scene_path()
                            .file_stem()
                            .map_or(String::new(), |n| n.to_string_lossy().into())
                    },
                    |s| s.name.clone(),
                );
                return Ok((name, scene, drawn, out, sc.cfg.camera.intrinsics));
            }
            // A flight the scene cannot hold: draw another.
            Err(e) if e.is_bad_input() && attempt < 50 => continue,
            Err(e) => {
                return Err(e)
                    .with_context(|| format!("flight {i} ({name})"))
                    .map_err(CliError::Failed);
            }
        }
    }
}

/// A flight's figures from its run.
fn flight_result(
    i: usize,
    name: String,
    scene: String,
    sets: Vec<String>,
    out: &sim::run::RunOutput,
    k: &CameraIntrinsics,
) -> Result<FlightResult, CliError> {
    let t = out.score.tracker.as_ref().context("the tracker did not run")?;
    let (within, n5) = rmse_within(&out.tracker_trace, 5.0);
    let mut ranges: Vec<f64> = out.tracker_trace.iter().map(|s| s.truth.coords.norm()).collect();
    ranges.sort_by(f64::total_cmp);
    // Over the frames `locked_fraction` counts: from the first lock (the whole flight without one).
    let since_lock = &out.tracker_trace
        [out.tracker_trace.iter().position(|s| s.estimate.is_some()).unwrap_or(0)..];
    let in_view = since_lock.iter().filter(|s| sim::perception::drone_in_view(k, &s.truth)).count()
        as f64
        / since_lock.len().max(1) as f64;
    Ok(FlightResult {
        name: format!("{i:02} {name}"),
        scene,
        sets,
        rmse_3d_m: t.rmse_3d_m,
        p95_error_m: t.p95_error_m,
        false_lock_fraction: t.false_lock_fraction,
        locked_fraction: t.locked_fraction,
        in_view_fraction: in_view,
        rmse_within_5m: within,
        seconds_within_5m: n5 as f64 / t.lidar_rate_hz.max(1e-9),
        median_range_m: ranges.get(ranges.len() / 2).copied().unwrap_or(f64::NAN),
        uav_reference_rmse_m: out.score.uav.reference_rmse_m,
        uav_max_tilt_deg: out.score.uav.max_tilt_deg,
    })
}
