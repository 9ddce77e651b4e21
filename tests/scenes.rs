//! Procedural scenes (`tandem scene`) and the dataset drawn from them: every generated scene
//! holds a scenario's vehicles in its clear zone (the placement check passes) and runs the closed
//! loop; a dataset's per-image restyling is seeded.
mod common;

use std::path::PathBuf;

use sim::dataset::{DatasetSpec, Generator};
use sim::procedural::{GROUNDS_CLEAR_M, Layout, ROOM_BAND_M, SceneKind, generate};
use sim::scenario::Scenario;
use sim::world::World;

fn written(kind: SceneKind, seed: u64) -> (PathBuf, Layout) {
    let dir = std::env::temp_dir().join(format!("tandem-scenes-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let s = generate(kind, seed, &common::repo().join("scenes/models"));
    let file = dir.join(format!("{}.xml", s.name));
    std::fs::write(&file, &s.mjcf).unwrap();
    (file, s.layout)
}

/// The shipped scenario of `kind` moved into a generated scene: indoors the head 1 m inside the
/// clear middle's west edge and the drone circling in its middle, outdoors the Scout-mini
/// following a loop of waypoints within the clear disc.
fn moved_in(file: &std::path::Path, layout: Layout, extra: &[&str]) -> Scenario {
    let mut sets = vec![format!("scene={:?}", file.display().to_string())];
    let base = match layout {
        Layout::Room { half, .. } => {
            let clear = [half[0] - ROOM_BAND_M, half[1] - ROOM_BAND_M];
            sets.extend([
                format!("rig.path=[[{:.2},0.0,1.3]]", -clear[0] + 1.0),
                format!("ugv.start=[{:.2},{:.2},0.0]", -clear[0] + 0.5, -clear[1] + 0.5),
                format!(
                    "uav.flight={{kind=\"circle\",center=[{:.2},0.0],radius_m=0.8,speed_mps=1.0,height_m=1.2}}",
                    clear[0] - 1.0
                ),
            ]);
            "indoor_tracking.toml"
        }
        Layout::Grounds => {
            let r = GROUNDS_CLEAR_M - 3.0;
            sets.push(format!(
                "uav.flight={{kind=\"waypoints\",points=[[5.0,0.0,1.2],[{r:.1},2.0,1.5],[6.0,4.0,1.2]],speed_mps=1.0,loop=true}}"
            ));
            "outdoor_follow.toml"
        }
    };
    sets.extend(extra.iter().map(|s| s.to_string()));
    Scenario::load(&common::repo().join("scenes").join(base), &sets)
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn every_generated_scene_holds_the_vehicles_in_its_clear_zone() {
    for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
        for seed in 0..8 {
            let (file, layout) = written(kind, seed);
            let sc = moved_in(&file, layout, &[]);
            let mut world = World::load(&sc.scene_path()).unwrap();
            let trajectory = sc.trajectory().unwrap();
            let start = trajectory.at(0.0).p;
            sim::placement::check(&sc, &mut world, &trajectory, &start)
                .unwrap_or_else(|e| panic!("{kind:?} seed {seed}: {e}"));
        }
    }
}

#[test]
fn the_closed_loop_runs_and_tracks_in_generated_scenes() {
    for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
        let (file, layout) = written(kind, 3);
        let sc = moved_in(&file, layout, &["duration_s=4.0", "detector.kind=\"oracle\""]);
        let out = sim::run::run(&sc).unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        let t = out.score.tracker.expect("the tracker ran");
        assert!(t.false_lock_fraction == 0.0 && t.locked_fraction > 0.8, "{kind:?}: {t:?}");
    }
}

#[test]
fn a_datasets_restyling_is_seeded() {
    let (file, _) = written(SceneKind::Outdoor, 5);
    let images = |seed: u64, restyle: bool| {
        let spec = DatasetSpec { restyle, background_fraction: 0.0, ..Default::default() };
        let mut g = Generator::new(World::load(&file).unwrap(), spec, seed).unwrap();
        (0..3).map(|_| g.sample().unwrap().color.rgb).collect::<Vec<_>>()
    };
    let a = images(9, true);
    assert_eq!(a, images(9, true), "the same seed, the same images");
    assert_ne!(a, images(10, true), "another seed, other images");
    assert_ne!(a, images(9, false), "restyled, the images differ from the scene as it is");
}
