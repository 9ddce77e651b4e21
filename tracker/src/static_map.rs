//! A map of the static scene in the world frame: voxels that returned LiDAR points in several
//! frames while the track was elsewhere. The drone is what is not in it, so a cluster or an ROI
//! sample in a static voxel is the wall, the floor or a tree behind the drone, never the drone.
//! - A voxel counts a frame once, whatever the number of its points.
//! - Points near the track (within `clear_m` of the estimate) are not counted: the drone's own
//!   returns never make their voxels static, however long it hovers.
//! - Nothing is counted while searching: without a track the drone could be anywhere.
//! - Voxels far from the sensor are forgotten, so a long drive keeps the map small.
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::Point3;

/// A voxel key's hash: a multiply–rotate over its three integers. The map is looked up for every
/// return of every frame, and the standard SipHash (made against hostile keys) was most of the
/// tracker's time; voxel keys are not hostile.
#[derive(Default)]
struct VoxelHasher(u64);

impl Hasher for VoxelHasher {
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(*b as u64);
        }
    }
    fn write_i32(&mut self, i: i32) {
        self.write_u64(i as u32 as u64);
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(21) ^ i).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

/// The static map's settings: the scenario's `[tracker.static_map]`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct StaticMapConfig {
    /// Keep a static map and refuse the returns in it (needs `frame = "world"`; default true).
    pub enabled: bool,
    /// Voxel edge, m (default 0.15).
    pub voxel_m: f64,
    /// Frames a voxel must have returned points in to be static (default 3).
    pub min_frames: u32,
    /// Returns this near the track's estimate are not counted, m (default 0.4: the F330's
    /// 0.23 m half-span, and the estimate's error).
    pub clear_m: f64,
    /// Voxels farther than this from the sensor are forgotten, m (default 40).
    pub forget_m: f64,
}

impl Default for StaticMapConfig {
    fn default() -> Self {
        StaticMapConfig { enabled: true, voxel_m: 0.15, min_frames: 3, clear_m: 0.4, forget_m: 40.0 }
    }
}

impl StaticMapConfig {
    /// The first value out of range, as (key within `[tracker]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (v, key) in [(self.voxel_m, "static_map.voxel_m"), (self.clear_m, "static_map.clear_m"), (self.forget_m, "static_map.forget_m")] {
            if !(v.is_finite() && v > 0.0) {
                return Err((key, format!("expected a positive distance, found {v}")));
            }
        }
        if self.min_frames < 1 {
            return Err(("static_map.min_frames", "expected at least 1 frame".into()));
        }
        Ok(())
    }
}

#[derive(Clone, Copy)]
struct Cell {
    frames: u32,
    last_frame: u64,
}

pub struct StaticMap {
    cfg: StaticMapConfig,
    cells: HashMap<(i32, i32, i32), Cell, BuildHasherDefault<VoxelHasher>>,
    frame: u64,
}

impl StaticMap {
    pub fn new(cfg: StaticMapConfig) -> Self {
        StaticMap { cfg, cells: HashMap::default(), frame: 0 }
    }

    fn key(&self, p: &Point3<f64>) -> (i32, i32, i32) {
        let v = self.cfg.voxel_m;
        ((p.x / v).floor() as i32, (p.y / v).floor() as i32, (p.z / v).floor() as i32)
    }

    /// Whether a world point lies in a static voxel.
    pub fn is_static(&self, p: &Point3<f64>) -> bool {
        self.cells.get(&self.key(p)).is_some_and(|c| c.frames >= self.cfg.min_frames)
    }

    /// Counts one frame's world points, except those within `clear_m` of the track; forgets the
    /// voxels far from the sensor now and then.
    pub fn observe(&mut self, points: &[Point3<f64>], track: &Point3<f64>, sensor: &Point3<f64>) {
        self.frame += 1;
        let clear2 = self.cfg.clear_m * self.cfg.clear_m;
        for p in points {
            if (p - track).norm_squared() < clear2 {
                continue;
            }
            let (key, frame) = (self.key(p), self.frame);
            let c = self.cells.entry(key).or_insert(Cell { frames: 0, last_frame: 0 });
            if c.last_frame != frame {
                c.frames = c.frames.saturating_add(1);
                c.last_frame = frame;
            }
        }
        if self.frame % 256 == 0 {
            let (v, forget2) = (self.cfg.voxel_m, self.cfg.forget_m * self.cfg.forget_m);
            self.cells.retain(|k, _| (Point3::new(k.0 as f64 * v, k.1 as f64 * v, k.2 as f64 * v) - sensor).norm_squared() < forget2);
        }
    }

    pub fn len(&self) -> usize {
        self.cells.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(x0: f64) -> Vec<Point3<f64>> {
        (0..20).flat_map(|i| (0..20).map(move |j| Point3::new(x0, -1.0 + 0.1 * i as f64, 0.1 * j as f64))).collect()
    }

    #[test]
    fn a_wall_seen_in_a_few_frames_is_static_and_the_hovering_drone_never_is() {
        let mut m = StaticMap::new(StaticMapConfig::default());
        let drone = Point3::new(4.5, 0.0, 1.0);
        let drone_points: Vec<Point3<f64>> = (0..10).map(|i| drone + nalgebra::Vector3::new(-0.1, 0.02 * i as f64 - 0.1, 0.0)).collect();
        for _ in 0..100 {
            let mut frame = wall(5.0);
            frame.extend_from_slice(&drone_points);
            m.observe(&frame, &drone, &Point3::origin());
        }
        assert!(m.is_static(&Point3::new(5.0, 0.7, 1.5)), "the wall far from the track");
        assert!(!m.is_static(&drone_points[3]), "the drone's own returns");
        assert!(!m.is_static(&Point3::new(2.0, 0.0, 1.0)), "free space");
        // Two frames are not enough.
        let mut young = StaticMap::new(StaticMapConfig::default());
        for _ in 0..2 {
            young.observe(&wall(5.0), &drone, &Point3::origin());
        }
        assert!(!young.is_static(&Point3::new(5.0, 0.7, 1.5)));
    }

    #[test]
    fn voxels_far_from_the_sensor_are_forgotten() {
        let mut m = StaticMap::new(StaticMapConfig { forget_m: 10.0, ..Default::default() });
        for _ in 0..256 {
            m.observe(&wall(5.0), &Point3::new(0.0, 0.0, -9.0), &Point3::origin());
        }
        let before = m.len();
        for _ in 0..256 {
            m.observe(&[], &Point3::origin(), &Point3::new(100.0, 0.0, 0.0));
        }
        assert!(before > 0 && m.is_empty(), "{before} voxels, then {}", m.len());
    }
}
