//! A map of the static scene in the world frame: voxels that returned LiDAR points in several
//! frames while the track was elsewhere. The drone is what is not in it, so a cluster or an ROI
//! sample in a static voxel is the wall, the floor or a tree behind the drone, never the drone.
//! - A voxel counts a frame once, whatever the number of its points.
//! - Points near the track (within `clear_m` of the estimate, or of a rival's: fusion/rivals.rs)
//!   are not counted: the drone's own returns never make their voxels static, however long it
//!   hovers, nor do a rival drone's while the track is elsewhere.
//! - Nothing is counted while searching: without a track the drone could be anywhere. While
//!   tracking, only the returns the tracker looks at (near the prediction, `look_radius_m`) are
//!   counted: the map is asked about nowhere else.
//! - A voxel no return has come from for `keep_s` is no longer static, and starts its count
//!   again: the map is built in the pose source's world, and a drifting one (the LIO outdoors)
//!   moves the scene's returns across voxels as it drifts. Kept for good, the voxels a building
//!   filled minutes ago lie a metre in front of it by then, where the drone flies, and its returns
//!   there are refused: the track is lost and cannot start again. (Measured: the 600 s follow's
//!   losses at 541 s and 577 s, the learned detector boxing the drone at 0.99 throughout.)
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
    /// A voxel that has returned no point for this long is not static, s (default 5: the LIO's
    /// heading drift of 0.5°/rad moves a return 10 m away by a voxel in about that long on the
    /// follow's turns; the Avia's 70° view sees a wall again within a few frames of facing it).
    pub keep_s: f64,
}

impl Default for StaticMapConfig {
    fn default() -> Self {
        StaticMapConfig {
            enabled: true,
            voxel_m: 0.15,
            min_frames: 3,
            clear_m: 0.4,
            forget_m: 40.0,
            keep_s: 5.0,
        }
    }
}

impl StaticMapConfig {
    /// The first value out of range, as (key within `[tracker]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (v, key, what) in [
            (self.voxel_m, "static_map.voxel_m", "distance"),
            (self.clear_m, "static_map.clear_m", "distance"),
            (self.forget_m, "static_map.forget_m", "distance"),
            (self.keep_s, "static_map.keep_s", "time"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((key, format!("expected a positive {what}, found {v}")));
            }
        }
        if self.min_frames < 1 {
            return Err(("static_map.min_frames", "expected at least 1 frame".into()));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Default)]
struct Cell {
    /// Frames the voxel returned points in since its count last started; 0: never, or forgotten.
    frames: u32,
    /// When it was last counted, s since the map's first frame (f32: 8 bytes a cell keep a block
    /// at 512; at 50 Hz, frames stay distinct for a day).
    last_s: f32,
}

impl Cell {
    fn fresh(&self, now: f32, keep_s: f32) -> bool {
        self.frames > 0 && now - self.last_s <= keep_s
    }
}

/// A voxel's integer coordinates.
type Voxel = (i32, i32, i32);

/// The voxel of a point, at `per_m` voxels a metre.
fn voxel(p: &Point3<f64>, per_m: f64) -> Voxel {
    (floor_i32(p.x * per_m), floor_i32(p.y * per_m), floor_i32(p.z * per_m))
}

/// Where a return falls in the map: its block's place in `blocks` (`NO_BLOCK`: none yet) and its
/// cell's in the block.
#[derive(Clone, Copy)]
pub struct Place {
    block: u32,
    cell: u8,
}

const NO_BLOCK: u32 = u32::MAX;

/// Voxels are kept in blocks of 4×4×4 (0.6 m at the default edge): a laser's successive returns
/// mostly fall in one block, so with the blocks recently found at hand (`Recent`) a frame costs
/// a hash lookup per block it enters, not one per return.
const BLOCK_BITS: u32 = 2;
const BLOCK_MASK: i32 = (1 << BLOCK_BITS) - 1;
const BLOCK_CELLS: usize = 1 << (3 * BLOCK_BITS);
type Block = [Cell; BLOCK_CELLS];

/// The block holding a voxel, and the voxel's place in it (the shift floors negative indices too).
fn block_of(k: &Voxel) -> (Voxel, usize) {
    let (b, m) = (BLOCK_BITS, BLOCK_MASK);
    (
        (k.0 >> b, k.1 >> b, k.2 >> b),
        (((k.0 & m) << (2 * b)) | ((k.1 & m) << b) | (k.2 & m)) as usize,
    )
}

/// The voxel at place `i` of a block: `block_of`'s inverse.
fn voxel_in(key: &Voxel, i: usize) -> Voxel {
    let (b, m, i) = (BLOCK_BITS, BLOCK_MASK, i as i32);
    ((key.0 << b) | ((i >> (2 * b)) & m), (key.1 << b) | ((i >> b) & m), (key.2 << b) | (i & m))
}

/// The blocks a frame's latest lookups found, by their key's hash: the Avia's lasers interleave
/// their returns, so a frame's runs alternate between a few blocks, not one.
struct Recent([Option<(Voxel, Option<u32>)>; RECENT]);

/// Slots in `Recent`: a frame's runs alternate between a few blocks, and its 3600 returns enter
/// a few hundred.
const RECENT: usize = 64;

impl Recent {
    fn new() -> Self {
        Recent([None; RECENT])
    }

    /// A slot from three independent products (not the map's chained hash: this is asked for
    /// every return, the map only on a miss).
    fn slot(key: &Voxel) -> usize {
        let h = (key.0 as u32).wrapping_mul(0x9E37_79B1)
            ^ (key.1 as u32).wrapping_mul(0x85EB_CA77)
            ^ (key.2 as u32).wrapping_mul(0xC2B2_AE3D);
        (h >> (32 - RECENT.trailing_zeros())) as usize
    }

    /// The block's place in the map (None: not in it), looked up in `index` unless recent.
    fn find(&mut self, key: &Voxel, index: impl FnOnce() -> Option<u32>) -> Option<u32> {
        let slot = &mut self.0[Self::slot(key)];
        match *slot {
            Some((k, place)) if k == *key => place,
            _ => {
                let place = index();
                *slot = Some((*key, place));
                place
            }
        }
    }
}

pub struct StaticMap {
    cfg: StaticMapConfig,
    /// Each block's key and place in `blocks`.
    index: VoxelMap<Voxel, u32>,
    blocks: Vec<(Voxel, Block)>,
    frame: u64,
    /// The first frame's time, s: cells keep theirs from it.
    origin_s: Option<f64>,
    /// 1 / `voxel_m`: a product a coordinate instead of a division.
    per_m: f64,
}

impl StaticMap {
    pub fn new(cfg: StaticMapConfig) -> Self {
        StaticMap {
            per_m: 1.0 / cfg.voxel_m,
            cfg,
            index: VoxelMap::default(),
            blocks: Vec::new(),
            frame: 0,
            origin_s: None,
        }
    }

    /// Time `t_s` on the cells' clock.
    fn clock(&self, t_s: f64) -> f32 {
        self.origin_s.map_or(0.0, |o| (t_s - o) as f32)
    }

    /// Whether a cell of a block (None: no block) is static at `now`; without a branch on the
    /// cell, whose answer changes from return to return at the drone's and the scene's edges.
    fn is_static_cell(&self, block: Option<u32>, cell: usize, now: f32) -> bool {
        let (min, keep) = (self.cfg.min_frames, self.cfg.keep_s as f32);
        block.is_some_and(|b| {
            let c = &self.blocks[b as usize].1[cell];
            // min_frames ≥ 1 (validated): a counted cell is a fresh one.
            (c.frames >= min) & (now - c.last_s <= keep)
        })
    }

    /// Where each world point falls in the map (for `observe`), and the indices of the points
    /// outside static voxels at time `t_s`: one lookup a return serves both.
    pub fn classify(&self, points: &[Point3<f64>], t_s: f64) -> (Vec<Place>, Vec<usize>) {
        let (mut recent, now) = (Recent::new(), self.clock(t_s));
        let mut places = Vec::with_capacity(points.len());
        let (mut kept, mut n) = (vec![0; points.len()], 0);
        for (i, p) in points.iter().enumerate() {
            let (key, cell) = block_of(&voxel(p, self.per_m));
            let block = recent.find(&key, || self.index.get(&key).copied());
            kept[n] = i;
            n += !self.is_static_cell(block, cell, now) as usize;
            places.push(Place { block: block.unwrap_or(NO_BLOCK), cell: cell as u8 });
        }
        kept.truncate(n);
        (places, kept)
    }

    /// Whether a world point lies in a static voxel at time `t_s`.
    pub fn is_static(&self, p: &Point3<f64>, t_s: f64) -> bool {
        let (key, cell) = block_of(&voxel(p, self.per_m));
        self.is_static_cell(self.index.get(&key).copied(), cell, self.clock(t_s))
    }

    /// Counts one frame's world points (with their places from `classify`, made before this
    /// frame changed the map) at time `t_s`, except those within `clear_m` of what is tracked
    /// (the track's estimate, and its rivals'); forgets
    /// the voxels far from the sensor or long without a return now and then.
    pub fn observe(
        &mut self,
        points: &[Point3<f64>],
        places: &[Place],
        tracked: &[Point3<f64>],
        sensor: &Point3<f64>,
        t_s: f64,
    ) {
        self.frame += 1;
        self.origin_s.get_or_insert(t_s);
        let (now, keep) = (self.clock(t_s), self.cfg.keep_s as f32);
        let clear2 = self.cfg.clear_m * self.cfg.clear_m;
        let mut recent = Recent::new();
        for (p, place) in points.iter().zip(places) {
            if tracked.iter().any(|q| (p - q).norm_squared() < clear2) {
                continue;
            }
            let block = if place.block != NO_BLOCK {
                place.block
            } else {
                // A block this frame is the first to enter: made once, found again in `recent`.
                let (key, _) = block_of(&voxel(p, self.per_m));
                let (index, blocks) = (&mut self.index, &mut self.blocks);
                let made = recent.find(&key, || {
                    Some(*index.entry(key).or_insert_with(|| {
                        blocks.push((key, [Cell::default(); BLOCK_CELLS]));
                        (blocks.len() - 1) as u32
                    }))
                });
                made.expect("a block is made when missing")
            };
            // A voxel counts a frame once, whatever the number of its points; one long without a
            // return starts again.
            let c = &mut self.blocks[block as usize].1[place.cell as usize];
            if c.frames == 0 || c.last_s != now {
                c.frames = if c.fresh(now, keep) { c.frames.saturating_add(1) } else { 1 };
                c.last_s = now;
            }
        }
        if self.frame.is_multiple_of(256) {
            let (v, forget2) = (self.cfg.voxel_m, self.cfg.forget_m * self.cfg.forget_m);
            self.blocks.retain_mut(|(key, block)| {
                for (i, c) in block.iter_mut().enumerate() {
                    let k = voxel_in(key, i);
                    if !c.fresh(now, keep)
                        || (Point3::new(k.0 as f64 * v, k.1 as f64 * v, k.2 as f64 * v) - sensor)
                            .norm_squared()
                            >= forget2
                    {
                        *c = Cell::default();
                    }
                }
                block.iter().any(|c| c.frames > 0)
            });
            self.index = self
                .blocks
                .iter()
                .enumerate()
                .map(|(place, (key, _))| (*key, place as u32))
                .collect();
        }
    }

    /// How many voxels have returned points (and are not forgotten).
    pub fn len(&self) -> usize {
        self.blocks.iter().map(|(_, b)| b.iter().filter(|c| c.frames > 0).count()).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(x0: f64) -> Vec<Point3<f64>> {
        (0..20)
            .flat_map(|i| {
                (0..20).map(move |j| Point3::new(x0, -1.0 + 0.1 * i as f64, 0.1 * j as f64))
            })
            .collect()
    }

    #[test]
    fn a_wall_seen_in_a_few_frames_is_static_and_the_hovering_drone_never_is() {
        let mut m = StaticMap::new(StaticMapConfig::default());
        let drone = Point3::new(4.5, 0.0, 1.0);
        let drone_points: Vec<Point3<f64>> = (0..10)
            .map(|i| drone + nalgebra::Vector3::new(-0.1, 0.02 * i as f64 - 0.1, 0.0))
            .collect();
        for f in 0..100 {
            let mut frame = wall(5.0);
            frame.extend_from_slice(&drone_points);
            m.observe(
                &frame,
                &m.classify(&frame, 0.0).0,
                &[drone],
                &Point3::origin(),
                f as f64 * 0.02,
            );
        }
        assert!(m.is_static(&Point3::new(5.0, 0.7, 1.5), 2.0), "the wall far from the track");
        assert!(!m.is_static(&drone_points[3], 2.0), "the drone's own returns");
        assert!(!m.is_static(&Point3::new(2.0, 0.0, 1.0), 2.0), "free space");
        // Two frames are not enough.
        let mut young = StaticMap::new(StaticMapConfig::default());
        for f in 0..2 {
            young.observe(
                &wall(5.0),
                &young.classify(&wall(5.0), 0.0).0,
                &[drone],
                &Point3::origin(),
                f as f64 * 0.02,
            );
        }
        assert!(!young.is_static(&Point3::new(5.0, 0.7, 1.5), 0.04));
    }

    #[test]
    fn each_voxel_has_its_own_place_in_one_block() {
        let mut places = std::collections::HashSet::new();
        for x in -9..9 {
            for y in -9..9 {
                for z in [-5, -1, 0, 3, i32::MIN, i32::MAX] {
                    let (key, i) = block_of(&(x, y, z));
                    assert_eq!(voxel_in(&key, i), (x, y, z));
                    assert!(places.insert((key, i)), "{x} {y} {z}");
                }
            }
        }
    }

    #[test]
    fn voxels_far_from_the_sensor_are_forgotten() {
        let mut m = StaticMap::new(StaticMapConfig { forget_m: 10.0, ..Default::default() });
        for f in 0..256 {
            m.observe(
                &wall(5.0),
                &m.classify(&wall(5.0), 0.0).0,
                &[Point3::new(0.0, 0.0, -9.0)],
                &Point3::origin(),
                f as f64 * 0.01,
            );
        }
        let before = m.len();
        for f in 0..256 {
            m.observe(
                &[],
                &[],
                &[Point3::origin()],
                &Point3::new(100.0, 0.0, 0.0),
                2.56 + f as f64 * 0.01,
            );
        }
        assert!(before > 0 && m.is_empty(), "{before} voxels, then {}", m.len());
    }

    /// The pose source's world drifts: the same wall's returns land a little nearer each frame.
    /// The voxels it filled a minute ago must not still be static where the drone now flies in
    /// front of it, while the wall as it is seen now stays static.
    #[test]
    fn voxels_a_drifting_world_has_left_are_not_static_for_long() {
        let mut m = StaticMap::new(StaticMapConfig::default());
        let far = Point3::new(0.0, 0.0, -9.0);
        // 60 s at 50 Hz, the wall seen 1 m nearer by the end: 1.7 cm a second.
        let at = |f: u32| 5.0 - f as f64 / 3000.0;
        for f in 0..3000 {
            let frame = wall(at(f));
            m.observe(
                &frame,
                &m.classify(&frame, 0.0).0,
                &[far],
                &Point3::origin(),
                f as f64 * 0.02,
            );
        }
        let now = 60.0;
        assert!(
            m.is_static(&Point3::new(at(2999), 0.7, 1.5), now),
            "the wall where it is seen now"
        );
        for x in [4.6, 4.8, 5.0] {
            assert!(
                !m.is_static(&Point3::new(x, 0.7, 1.5), now),
                "where the wall was seen at {x} m"
            );
        }
        // Seen again after that long, a voxel needs its frames again.
        let back = wall(5.0);
        m.observe(&back, &m.classify(&back, 0.0).0, &[far], &Point3::origin(), now);
        assert!(!m.is_static(&Point3::new(5.0, 0.7, 1.5), now + 0.02));
    }
}
