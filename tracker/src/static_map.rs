//! A map of the static scene in the world frame: voxels that returned LiDAR points in several
//! frames while the track was elsewhere. The drone is what is not in it, so a cluster or an ROI
//! sample in a static voxel is the wall, the floor or a tree behind the drone, never the drone.
//! - A voxel counts a frame once, whatever the number of its points.
//! - Points near the track (within `clear_m` of the estimate) are not counted: the drone's own
//!   returns never make their voxels static, however long it hovers.
//! - Nothing is counted while searching: without a track the drone could be anywhere.
//! - Voxels far from the sensor are forgotten, so a long drive keeps the map small.
use nalgebra::Point3;

use crate::voxel::{VoxelMap, floor_i32};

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

/// A voxel's integer coordinates.
pub type Voxel = (i32, i32, i32);

pub struct StaticMap {
    cfg: StaticMapConfig,
    cells: VoxelMap<Voxel, Cell>,
    frame: u64,
    /// 1 / `voxel_m`: a product a coordinate instead of a division.
    per_m: f64,
}

impl StaticMap {
    pub fn new(cfg: StaticMapConfig) -> Self {
        StaticMap { per_m: 1.0 / cfg.voxel_m, cfg, cells: VoxelMap::default(), frame: 0 }
    }

    fn voxel(&self, p: &Point3<f64>) -> Voxel {
        let s = self.per_m;
        (floor_i32(p.x * s), floor_i32(p.y * s), floor_i32(p.z * s))
    }

    fn is_static_voxel(&self, k: &Voxel) -> bool {
        self.cells.get(k).is_some_and(|c| c.frames >= self.cfg.min_frames)
    }

    /// The voxel of each world point.
    pub fn voxels(&self, points: &[Point3<f64>]) -> Vec<Voxel> {
        points.iter().map(|p| self.voxel(p)).collect()
    }

    /// Whether each voxel is static. Neighbouring returns of a scan mostly share a voxel, so a run
    /// of the same voxel is looked up once.
    pub fn static_voxels(&self, voxels: &[Voxel]) -> Vec<bool> {
        let mut last: Option<(Voxel, bool)> = None;
        voxels
            .iter()
            .map(|k| match last {
                Some((l, s)) if l == *k => s,
                _ => {
                    let s = self.is_static_voxel(k);
                    last = Some((*k, s));
                    s
                }
            })
            .collect()
    }

    /// Whether a world point lies in a static voxel.
    pub fn is_static(&self, p: &Point3<f64>) -> bool {
        self.is_static_voxel(&self.voxel(p))
    }

    /// Counts one frame's world points (with their voxels), except those within `clear_m` of the
    /// track; forgets the voxels far from the sensor now and then.
    pub fn observe(&mut self, points: &[Point3<f64>], voxels: &[Voxel], track: &Point3<f64>, sensor: &Point3<f64>) {
        self.frame += 1;
        let clear2 = self.cfg.clear_m * self.cfg.clear_m;
        let frame = self.frame;
        let mut last = None;
        for (p, key) in points.iter().zip(voxels) {
            // A voxel counts a frame once: the rest of a run of it changes nothing.
            if last == Some(*key) || (p - track).norm_squared() < clear2 {
                continue;
            }
            last = Some(*key);
            let c = self.cells.entry(*key).or_insert(Cell { frames: 0, last_frame: 0 });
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
            m.observe(&frame, &m.voxels(&frame), &drone, &Point3::origin());
        }
        assert!(m.is_static(&Point3::new(5.0, 0.7, 1.5)), "the wall far from the track");
        assert!(!m.is_static(&drone_points[3]), "the drone's own returns");
        assert!(!m.is_static(&Point3::new(2.0, 0.0, 1.0)), "free space");
        // Two frames are not enough.
        let mut young = StaticMap::new(StaticMapConfig::default());
        for _ in 0..2 {
            young.observe(&wall(5.0), &young.voxels(&wall(5.0)), &drone, &Point3::origin());
        }
        assert!(!young.is_static(&Point3::new(5.0, 0.7, 1.5)));
    }

    #[test]
    fn voxels_far_from_the_sensor_are_forgotten() {
        let mut m = StaticMap::new(StaticMapConfig { forget_m: 10.0, ..Default::default() });
        for _ in 0..256 {
            m.observe(&wall(5.0), &m.voxels(&wall(5.0)), &Point3::new(0.0, 0.0, -9.0), &Point3::origin());
        }
        let before = m.len();
        for _ in 0..256 {
            m.observe(&[], &[], &Point3::origin(), &Point3::new(100.0, 0.0, 0.0));
        }
        assert!(before > 0 && m.is_empty(), "{before} voxels, then {}", m.len());
    }
}
