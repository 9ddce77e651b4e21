//! The renderer compiles its shaders once: a camera moving through a scene along a path it has
//! never taken adds no compiled variant to Mesa's shader cache after warm-up, and resident memory
//! stays flat. (lavapipe specialises a shader on uniform-buffer values it finds in branches and
//! stores, so a pose in a uniform buffer made one variant per frame; see camera/render.rs.)
//!
//! One test in its own binary: the shader cache folder must be set before the driver starts.
mod common;

use std::path::Path;

use common::repo;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sim::camera::{CameraSpec, Renderer};
use sim::world::World;

/// Files in Mesa's on-disk cache (its index file aside): one per compiled variant.
fn cache_entries(dir: &Path) -> usize {
    fn walk(d: &Path) -> usize {
        std::fs::read_dir(d).map_or(0, |rd| {
            rd.flatten()
                .map(|e| {
                    let p = e.path();
                    if p.is_dir() {
                        walk(&p)
                    } else {
                        usize::from(p.file_name().is_some_and(|n| n != "index"))
                    }
                })
                .sum()
        })
    }
    walk(dir)
}

/// Waits until the cache's writer thread has stored what it was given.
fn settled_entries(dir: &Path) -> usize {
    let mut last = cache_entries(dir);
    for _ in 0..20 {
        std::thread::sleep(std::time::Duration::from_millis(100));
        let now = cache_entries(dir);
        if now == last {
            return now;
        }
        last = now;
    }
    last
}

fn resident_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap()
}

/// A pose along a walk through the room that never repeats: position, heading and pitch all move.
fn pose(i: usize, head_cam: &Isometry3<f64>) -> Isometry3<f64> {
    let s = i as f64 * 0.037;
    let p = Vector3::new(
        -2.0 + 2.5 * (0.7 * s).sin(),
        1.8 * (0.43 * s).cos(),
        1.0 + 0.5 * (1.3 * s).sin(),
    );
    let q = UnitQuaternion::from_euler_angles(0.0, 0.25 * (0.9 * s).sin(), 1.1 * s);
    Isometry3::from_parts(Translation3::from(p), q) * head_cam
}

#[test]
fn a_moving_camera_compiles_no_new_shader_variant_and_keeps_its_memory() {
    let cache = tempfile::tempdir().unwrap();
    // SAFETY: set before any thread of this process starts the graphics driver (one test here).
    unsafe {
        std::env::set_var("MESA_SHADER_CACHE_DIR", cache.path());
        std::env::remove_var("MESA_SHADER_CACHE_DISABLE");
        std::env::set_var("XDG_RUNTIME_DIR", cache.path()); // a private 0700 folder: no loader warning
    }
    let mut world =
        World::load(&repo().join("scenes/indoor_vicon.xml")).unwrap_or_else(|e| panic!("{e}"));
    world.set_uav_pose(&Vector3::new(1.0, 0.5, 1.2), 0.3);
    world.data.forward();
    let head_cam = world.sensor_mounts().unwrap().head_cam;
    let mut renderer =
        Renderer::new(&world, CameraSpec::default().intrinsics).unwrap_or_else(|e| panic!("{e}"));
    let (warm_up, n) = (10, 60);
    let mut frame = 0;
    let mut render = |count: usize, renderer: &mut Renderer| {
        for _ in 0..count {
            renderer.render(&world, &pose(frame, &head_cam)).unwrap();
            frame += 1;
        }
    };
    render(warm_up, &mut renderer);
    render(n, &mut renderer);
    let (entries_n, rss_n) = (settled_entries(cache.path()), resident_kb());
    render(n, &mut renderer);
    let (entries_2n, rss_2n) = (settled_entries(cache.path()), resident_kb());
    assert!(
        entries_n > 0,
        "no shader cache entries at all in {}: is Mesa's cache off?",
        cache.path().display()
    );
    assert_eq!(
        entries_2n, entries_n,
        "the shader cache grew from {entries_n} to {entries_2n} entries over {n} new views"
    );
    let growth = rss_2n as f64 / rss_n as f64 - 1.0;
    assert!(
        growth < 0.05,
        "resident memory grew {:.1} % over the second {n} frames ({rss_n} → {rss_2n} kB)",
        100.0 * growth
    );
}
