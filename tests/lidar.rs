//! The Livox Avia model against its specification, its recorded pattern and analytic geometry.
mod common;

use common::repo;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use sim::lidar::pattern::{ScanPattern, default_recorded_file, read_npy_pattern};
use sim::lidar::{Avia, LidarFrame, LidarSpec, RayBackend, RayScene, Rosette};
use sim::world::World;

fn world(scene: &str) -> World {
    World::load(&repo().join("scenes").join(scene)).unwrap_or_else(|e| panic!("{e}"))
}

fn recorded() -> ScanPattern {
    let f = default_recorded_file();
    ScanPattern::Recorded(
        read_npy_pattern(&f).unwrap_or_else(|e| panic!("{e} (make setup fetches it)")),
    )
}

fn pose(p: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(p), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
}

/// Scans `seconds` with the head moving along `pose_at(t)`, in 2 ms steps as the loop does.
fn scan(
    w: &World,
    avia: &mut Avia,
    seconds: f64,
    pose_at: impl Fn(f64) -> Isometry3<f64>,
) -> Vec<LidarFrame> {
    let dt = 0.002;
    let mut frames = vec![];
    let n = (seconds / dt).round() as usize;
    for k in 0..n {
        let (t0, t1) = (k as f64 * dt, (k + 1) as f64 * dt);
        frames.extend(avia.scan(w, t0, t1, &pose_at(t0), &pose_at(t1)));
    }
    frames
}

#[test]
fn bvh_backend_agrees_with_mujoco_mj_ray() {
    for scene in ["indoor_vicon.xml", "outdoor_field.xml"] {
        let mut w = world(scene);
        w.set_ugv_pose(-1.0, 0.3, 0.2);
        w.set_uav_pose(&Vector3::new(1.0, 0.2, 0.6), 0.3);
        w.data.forward();
        let (bvh, mj) = (RayScene::new(&w, RayBackend::Bvh), RayScene::new(&w, RayBackend::Mujoco));
        let pattern = ScanPattern::Rosette(Rosette::default());
        let (p, q) = w.ugv_mount_pose();
        let mut disagree = 0;
        let n = 40_000;
        for k in 0..n {
            // From the mast, and from points around the room in every direction.
            let (o, d) = if k % 2 == 0 {
                (Point3::from(p), q * pattern.direction(k * 7))
            } else {
                let a = k as f64 * 0.618;
                (
                    Point3::new(
                        2.5 * a.sin(),
                        2.5 * (1.3 * a).cos(),
                        0.3 + 1.5 * (0.7 * a).sin().abs(),
                    ),
                    pattern.direction(k * 13) * if k % 4 == 1 { -1.0 } else { 1.0 },
                )
            };
            let (a, b) = (bvh.cast(&w, &o, &d, 190.0), mj.cast(&w, &o, &d, 190.0));
            match (a, b) {
                (Some(a), Some(b))
                    if a.geom == b.geom && (a.distance_m - b.distance_m).abs() < 1e-4 =>
                {
                    assert!(
                        a.normal.dot(&b.normal) > 0.99,
                        "{scene}: normals differ on geom {}",
                        a.geom
                    );
                }
                (None, None) => {}
                _ => disagree += 1,
            }
        }
        assert!(
            disagree * 2000 <= n as usize,
            "{scene}: {disagree} of {n} rays disagree with mj_ray"
        );
    }
}

/// Fraction of the 0.5° cells of the pattern's bounding rectangle that `n` points cover.
fn coverage(p: &ScanPattern, n: u64) -> f64 {
    let (w, h) = (141, 155); // 70.4° × 77.2° in 0.5° cells
    let mut hit = vec![false; w * h];
    for k in 0..n {
        let (th, ph) = p.angles(k);
        let i =
            (((th.to_degrees() + 35.2) / 0.5).floor() as isize).clamp(0, w as isize - 1) as usize;
        let j =
            (((ph.to_degrees() + 38.6) / 0.5).floor() as isize).clamp(0, h as isize - 1) as usize;
        hit[j * w + i] = true;
    }
    hit.iter().filter(|&&b| b).count() as f64 / hit.len() as f64
}

fn density(p: &ScanPattern, n: u64) -> Vec<f64> {
    let mut hist = vec![0.0; 64];
    for k in 0..n {
        let (th, ph) = p.angles(k);
        let i = (((th.to_degrees() + 35.3) / 70.6 * 8.0).floor() as isize).clamp(0, 7) as usize;
        let j = (((ph.to_degrees() + 38.6) / 77.2 * 8.0).floor() as isize).clamp(0, 7) as usize;
        hist[j * 8 + i] += 1.0 / n as f64;
    }
    hist
}

#[test]
fn parametric_pattern_matches_the_recorded_one() {
    let (rec, par) = (recorded(), ScanPattern::Rosette(Rosette::default()));
    for secs in [0.1, 0.5, 1.0] {
        let n = (240_000.0 * secs) as u64;
        let (a, b) = (coverage(&rec, n), coverage(&par, n));
        assert!(
            (a - b).abs() <= 0.05,
            "coverage after {secs} s: recorded {a:.3}, parametric {b:.3}"
        );
    }
    let (a, b) = (density(&rec, 240_000), density(&par, 240_000));
    let tv: f64 = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f64>() / 2.0;
    assert!(tv <= 0.10, "angular density differs: total variation {tv:.3} on an 8×8 grid");
}

#[test]
fn the_recorded_pattern_is_the_default_and_the_parametric_one_the_fallback() {
    let sc = common::scenario("indoor_circle.toml", &[]);
    let (pattern, notice) = sc.scan_pattern().unwrap();
    assert_eq!(
        pattern.name(),
        "recorded",
        "make setup installs {}",
        default_recorded_file().display()
    );
    assert!(notice.is_none());
    let sc = common::scenario("indoor_circle.toml", &["lidar.pattern_file=/nonexistent/avia.npy"]);
    let (pattern, notice) = sc.scan_pattern().unwrap();
    assert_eq!(pattern.name(), "parametric");
    let notice = notice.expect("a notice when falling back");
    assert!(notice.lines().count() == 1 && notice.contains("/nonexistent/avia.npy"), "{notice}");
}

/// Mean returns per 50 Hz frame on the drone hovering `d` metres straight ahead of the head, and
/// the mean number of pattern directions per frame inside its 0.33 m × 0.10 m front silhouette
/// (what the pattern's density implies).
fn drone_returns(d: f64) -> (f64, f64) {
    let mut w = world("indoor_vicon.xml");
    w.set_ugv_pose(-3.0, -3.0, 0.0);
    let head = Vector3::new(-2.0, 0.0, 1.0);
    w.set_uav_pose(&(head + Vector3::new(d, 0.0, 0.0)), 0.0);
    w.data.forward();
    let pattern = recorded();
    let mut avia = Avia::new(&w, LidarSpec::default(), pattern.clone(), 1);
    let frames = scan(&w, &mut avia, 1.0, |_| pose(head, 0.0));
    let body = w.uav_body();
    let hits: usize = frames
        .iter()
        .map(|f| f.hit_geoms.iter().filter(|&&g| w.geom_body(g) == body).count())
        .sum();
    let (half_w, half_h) = ((0.165 / d).atan(), (0.05 / d).atan());
    let implied = (0..240_000u64).filter(|&k| {
        let (th, ph) = pattern.angles(k);
        th.abs() <= half_w && ph.abs() <= half_h
    });
    (hits as f64 / frames.len() as f64, implied.count() as f64 / 50.0)
}

#[test]
fn returns_on_the_drone_are_as_sparse_as_the_density_implies() {
    // paper-notes: ≈ 24 at 2 m and ≈ 6 at 4 m per frame for a uniform density; the recorded
    // rosette is several times denser at its centre, where the drone is here.
    for d in [2.0, 4.0] {
        let (hits, implied) = drone_returns(d);
        let uniform = if d == 2.0 { 24.0 } else { 6.0 };
        assert!(
            hits >= uniform,
            "{hits:.1} returns per frame at {d} m, fewer than a uniform density gives"
        );
        // The airframe does not fill its silhouette box (gaps between arms, thin props).
        assert!(
            hits >= 0.3 * implied && hits <= 1.2 * implied,
            "{hits:.1} returns at {d} m, the density implies {implied:.1}"
        );
    }
    let (at2, at4) = (drone_returns(2.0).0, drone_returns(4.0).0);
    assert!(
        at2 / at4 > 2.5 && at2 / at4 < 6.0,
        "returns should fall roughly with the square of range: {at2:.1} vs {at4:.1}"
    );
}

#[test]
fn wall_points_lie_within_3_sigma_of_the_wall_and_misses_give_no_point() {
    let mut w = world("indoor_vicon.xml");
    w.set_ugv_pose(-3.0, -3.0, 0.0);
    w.set_uav_pose(&Vector3::new(-3.0, 3.0, 0.5), 0.0);
    w.data.forward();
    // Facing the east wall (inner face x = 3.5) from 3 m, level.
    let head = Vector3::new(0.5, 0.0, 1.2);
    let spec = LidarSpec::default();
    let mut avia = Avia::new(&w, spec.clone(), recorded(), 2);
    let frames = scan(&w, &mut avia, 0.2, |_| pose(head, 0.0));
    let wall = mujoco_rs::prelude::MjtObjBase::mjOBJ_GEOM;
    let wall = w.model().name_to_id(wall, "wall_east").unwrap();
    let (mut n, mut within, mut sum) = (0, 0, 0.0);
    for f in &frames {
        for (p, &g) in f.cloud.points.iter().zip(&f.hit_geoms) {
            if g == wall {
                let e = (head.x + p.p.x as f64) - 3.5;
                n += 1;
                within += (e.abs() <= 3.0 * spec.range_noise_m) as usize;
                sum += e;
            }
        }
    }
    assert!(n > 5000, "{n} wall points");
    assert!(within as f64 / n as f64 >= 0.99, "{within} of {n} wall points within 3σ");
    assert!((sum / n as f64).abs() < 0.003, "wall points biased by {:.4} m", sum / n as f64);
    // Looking up out of the open-topped room: no returns, and none faked at the origin.
    let up = Isometry3::from_parts(
        Translation3::from(Vector3::new(0.0, 0.0, 1.2)),
        UnitQuaternion::from_euler_angles(0.0, -1.4, 0.0),
    );
    let frames = scan(&w, &mut avia, 0.1, |_| up);
    let pts: usize = frames.iter().map(|f| f.cloud.points.len()).sum();
    assert!(pts < 100, "{pts} points from the sky");
    assert!(
        frames
            .iter()
            .flat_map(|f| &f.cloud.points)
            .all(|p| p.p.coords.norm() >= spec.blind_zone_m as f32)
    );
}

#[test]
fn a_turning_sensor_skews_its_frame_as_the_points_times_imply() {
    let mut w = world("indoor_vicon.xml");
    w.set_ugv_pose(-3.0, -3.0, 0.0);
    w.set_uav_pose(&Vector3::new(-3.0, 3.0, 0.5), 0.0);
    w.data.forward();
    let head = Vector3::new(0.5, 0.0, 1.2);
    let rate = 1.0; // rad/s, as the UGV turning in place
    let mut avia = Avia::new(&w, LidarSpec::default(), recorded(), 3);
    let frames = scan(&w, &mut avia, 0.1, |t| pose(head, rate * t));
    let f = &frames[2];
    let wall =
        w.model().name_to_id(mujoco_rs::prelude::MjtObjBase::mjOBJ_GEOM, "wall_east").unwrap();
    let (mut on_wall_own, mut n, mut max_shift) = (0, 0, 0.0f64);
    let (mut slope_num, mut slope_den) = (0.0, 0.0);
    for (p, _) in f.cloud.points.iter().zip(&f.hit_geoms).filter(|(_, g)| **g == wall) {
        let t = f.cloud.stamp_s + p.offset_s as f64;
        let local = Vector3::new(p.p.x as f64, p.p.y as f64, p.p.z as f64);
        let own = pose(head, rate * t) * Point3::from(local);
        let start = pose(head, rate * f.cloud.stamp_s) * Point3::from(local);
        {
            n += 1;
            on_wall_own += ((own.x - 3.5).abs() <= 0.06) as usize;
            max_shift = max_shift.max((own - start).norm());
            // Bearing error with the frame-start pose grows with the point's time: ω·offset.
            let bearing_true = own.y.atan2(own.x - head.x);
            let bearing_start = start.y.atan2(start.x - head.x);
            let lag = p.offset_s as f64;
            slope_num += (bearing_true - bearing_start) * lag;
            slope_den += lag * lag;
        }
    }
    assert!(n > 2000, "{n} wall points in the frame");
    assert!(on_wall_own as f64 / n as f64 > 0.99, "with each point's own pose the wall is flat");
    // Read with the frame-start pose, the last points are off by range × ω × 20 ms ≈ 6 cm.
    assert!(max_shift > 0.05 && max_shift < 0.09, "largest shift {max_shift:.3} m");
    let slope = slope_num / slope_den;
    assert!((slope - rate).abs() < 0.05 * rate, "skew rate {slope:.3} rad/s, expected {rate}");
}

#[test]
fn same_seed_gives_bit_identical_clouds() {
    let mut w = world("outdoor_field.xml");
    w.set_ugv_pose(0.0, 0.0, 0.0);
    w.set_uav_pose(&Vector3::new(3.0, 0.0, 0.6), 0.0);
    w.data.forward();
    let run = |seed| {
        let mut avia = Avia::new(&w, LidarSpec::default(), recorded(), seed);
        let (p, q) = w.ugv_mount_pose();
        let head = Isometry3::from_parts(Translation3::from(p), q);
        scan(&w, &mut avia, 0.1, |_| head).into_iter().map(|f| f.cloud).collect::<Vec<_>>()
    };
    let (a, b, c) = (run(7), run(7), run(8));
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(a.len(), 5, "five 50 Hz frames in 0.1 s");
    assert!(a.iter().all(|f| f.points.iter().all(|p| p.offset_s >= 0.0 && p.offset_s < 0.02)));
}

/// One shot of the Avia's beam from (0, 0, 1) along +x in `scene`'s world.
fn shot(w: &World, beam: &sim::lidar::BeamSpec) -> Option<sim::lidar::beam::Return> {
    let scene = RayScene::new(w, RayBackend::Bvh);
    let subs = beam.sub_rays();
    sim::lidar::beam::shoot(
        &scene,
        w,
        beam,
        &subs,
        &Point3::new(0.0, 0.0, 1.0),
        &Vector3::x(),
        &Vector3::z(),
        190.0,
        |_| 0.0,
    )
}

#[test]
fn a_beam_across_an_edge_returns_a_range_between_the_two_surfaces() {
    let dir = tempfile::tempdir().unwrap();
    // A plate 3 m out whose top edge is the beam's axis, a wall 0.5 m behind it.
    let w = common::scene(
        dir.path(),
        r#"<geom type="box" size="0.01 1 0.5" pos="3.01 0 0.5" rgba="0.6 0.6 0.6 1"/><geom type="box" size="0.01 5 5" pos="3.51 0 1" rgba="0.6 0.6 0.6 1"/>"#,
    );
    let mixed = shot(&w, &sim::lidar::BeamSpec::default()).expect("a return");
    assert!(
        mixed.distance_m > 3.05 && mixed.distance_m < 3.45,
        "the edge's return at {:.3} m",
        mixed.distance_m
    );
    let thin =
        shot(&w, &sim::lidar::BeamSpec { sub_rays: 1, ..Default::default() }).expect("a return");
    assert!(
        (thin.distance_m - 3.0).abs() < 0.01 || (thin.distance_m - 3.5).abs() < 0.01,
        "a thin ray sees one surface: {:.3} m",
        thin.distance_m
    );
    // Farther apart than a pulse: the first echo, unmixed.
    let far = common::scene(
        dir.path(),
        r#"<geom type="box" size="0.01 1 0.5" pos="3.01 0 0.5" rgba="0.6 0.6 0.6 1"/><geom type="box" size="0.01 5 5" pos="6.01 0 1" rgba="0.6 0.6 0.6 1"/>"#,
    );
    let first = shot(&far, &sim::lidar::BeamSpec::default()).expect("a return");
    assert!(
        (first.distance_m - 3.0).abs() < 0.01,
        "the first of two separate echoes: {:.3} m",
        first.distance_m
    );
}

#[test]
fn intensity_orders_with_the_materials_reflectivity() {
    let dir = tempfile::tempdir().unwrap();
    let mut last = -1.0;
    for r in [0.05, 0.3, 0.9] {
        // The same grey wall; its reflectivity set by the scene's `reflectivity:MATERIAL` numeric.
        let extra = format!(
            r#"</worldbody><asset><material name="wall" rgba="0.5 0.5 0.5 1"/></asset><custom><numeric name="reflectivity:wall" data="{r}"/></custom><worldbody><geom type="box" size="0.01 5 5" pos="4.01 0 1" material="wall"/>"#
        );
        let w = common::scene(dir.path(), &extra);
        let s = shot(&w, &sim::lidar::BeamSpec::default()).expect("a return").strength;
        assert!((s - r).abs() < 1e-6, "a head-on wall of reflectivity {r} returns {s}");
        assert!(s > last);
        last = s;
    }
}
