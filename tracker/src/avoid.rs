//! Obstacle avoidance for the follower, beyond the paper: the authors' scout_ros drives straight
//! at the waypoint, and a long follow in the field ends against a rock. A local costmap, as ROS's
//! costmap_2d keeps, and a heading chosen on it, as a vector-field-histogram planner does:
//! - LiDAR returns between `min_height_m` and `max_height_m` above the ground the UGV stands on
//!   (the band the chassis and the sensor head sweep), within `range_m`, mark cells of a grid in
//!   the world frame; a cell is an obstacle once it has returned points in two frames, so a
//!   single stray return stops nothing;
//! - cells are remembered for `memory_s`: the Avia sees nothing within its 1 m blind zone, nor
//!   beside or behind the UGV, so what it saw ahead must still be there when the UGV closes on
//!   it, turns past it or backs toward it. Returns below the band are the ground: cells seen
//!   free;
//! - returns near the drone's estimate are not obstacles: the UGV follows the drone;
//! - the way toward the waypoint is clear when the footprint, grown by `margin_m`, can drive
//!   `lookahead_m` straight along it without going deeper into an obstacle cell. An obstacle
//!   already within the margin (one being skirted) blocks only the footprint grown by half of
//!   it, so the UGV can drive along it and away from it;
//! - while the way is blocked the follower steers for the clear heading nearest to the
//!   waypoint's bearing instead, keeping to the side it took, at no more than `speed_mps`, and
//!   stands when none is clear;
//! - backing off, it stops when what it saw ahead before is in the way; with `back_unseen =
//!   false` also unless the ground behind was seen: it then backs only over what it drove
//!   toward before (the default backs blind, as the authors' code: standing instead, the UGV
//!   lets the drone pass over it and loses it, measured in docs/notes/2026-12-16-tandems-tracker-against-the-papers-and-the-600-s-follow.md);
//! - driven and not moving (the base driving at 0.2 m/s or more, the commands ramped at its
//!   acceleration limit as it ramps them, the pose source moved it slower than 5 cm/s either
//!   way for a quarter of a second), the UGV is against something it did not see,
//!   behind it or too low: the cells just past the footprint's end it drove toward become
//!   obstacles, as a bumper marks them, so that it stops pushing into it (a blind back into a
//!   parked car wedged it there for the rest of a run); turning in place and not turning (a turn
//!   of 0.2 rad/s or more commanded one way for half a second, under a quarter of it made), it is
//!   held at a corner, and the end it last drove toward is marked so;
//! - turning in place, the footprint's corners sweep the circle of its half-diagonal: with an
//!   obstacle cell inside it (a post the UGV backed against, which the bumper marked), the turn
//!   is made creeping away from it at `CREEP_MPS`, where that way is clear, since in place the
//!   corner holds against it (the simulated Scout-mini, its rear on a traffic cone, turned at
//!   0 rad/s for 5 s on a 0.6 rad/s command and lost the drone passing beside it);
//!
//! It is local: an obstacle wider than the lookahead can see round (a wall between the UGV and
//! the drone) can hold the UGV in front of it. While it steers round, the fixed camera may lose
//! the drone.
use nalgebra::{Point3, UnitComplex, Vector2};

use crate::follow::{Pose2, Twist, wrap};
use crate::voxel::{VoxelMap, floor_i32};

/// The costmap's cell edge, m: finer than the margin, coarse enough to keep a frame's cells few.
const CELL_M: f64 = 0.1;
/// Returns this near the drone's estimate (horizontally) are the drone, m: its 0.23 m half-span
/// and the estimate's error.
const CLEAR_M: f64 = 0.5;
/// The share of the ground behind that must have been seen for the UGV to back over it: the
/// scan pattern leaves some cells without a return.
const SEEN_FRACTION: f64 = 0.8;
/// The speed at which a turn in place creeps away from an obstacle inside its sweep, m/s: a
/// stall's (a creep the obstacle stops is marked as one), slow enough to stay where it is.
const CREEP_MPS: f64 = STALL_SPEED_MPS;
/// Turns in place slower than this are left in place, rad/s: a heading trimmed, not a turn.
pub const CREEP_TURN_RADPS: f64 = 0.2;
/// Headings tried around the UGV when the way to the waypoint is blocked: one per 5°.
const HEADINGS: usize = 72;
/// A stall: driven at this speed or more, m/s...
const STALL_SPEED_MPS: f64 = 0.2;
/// ...the pose source moved it slower than this either way, m/s (an absolute speed, not a share
/// of the command: the base accelerates at its own limit, 1.5 m/s² in the simulator, so from a
/// stand it is far behind its command, yet past this within 0.05 s)...
const STALL_MOVED_MPS: f64 = 0.05;
/// ...for this long, s: longer than the base takes to reverse through a stand.
const STALL_S: f64 = 0.25;
/// A turn in place commanded one way for this long, s...
const TURN_STALL_S: f64 = 0.5;
/// ...that has turned the UGV less than this, rad, is held (a quarter of the slowest turn that
/// counts, `CREEP_TURN_RADPS`, over that time).
const TURN_STALL_RAD: f64 = 0.25 * CREEP_TURN_RADPS * TURN_STALL_S;

/// The follower's obstacle avoidance: the scenario's `[follow.avoid]`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct AvoidConfig {
    /// Check each command against the obstacles the LiDAR saw (default true; false: the
    /// authors' scout_ros, which drives straight at the waypoint).
    pub enabled: bool,
    /// The UGV's footprint, length and width, m (default [0.62, 0.68]: the simulated
    /// Scout-mini's collision geometry, whose wheel spheres stand out of the real one's 0.58 m).
    pub footprint_m: [f64; 2],
    /// Clearance kept around the footprint, m (default 0.15).
    pub margin_m: f64,
    /// Returns this high above the ground or higher are obstacles, m (default 0.08: below the
    /// Scout-mini's 0.107 m ground clearance, above the ground's returns).
    pub min_height_m: f64,
    /// Returns above this height are not: the UGV passes under them, m (default 0.6, over the
    /// sensor head at 0.45 m).
    pub max_height_m: f64,
    /// Returns farther than this from the UGV are not taken, m (default 4).
    pub range_m: f64,
    /// An obstacle cell is forgotten this long after its last return, s (default 30).
    pub memory_s: f64,
    /// The way is checked this far ahead (or behind, backing), m (default 1.5).
    pub lookahead_m: f64,
    /// Forward speed limit while steering round an obstacle, m/s (default 0.5): the UGV turns
    /// toward the clear heading as it drives, so its path cuts inside the heading's.
    pub speed_mps: f64,
    /// Back off over ground the LiDAR has not seen (default true: blind, as the authors' code,
    /// which keeps the stand-off but can back into what it never saw; false: only over ground
    /// seen, else it stands, and the drone passing over it is lost more often).
    pub back_unseen: bool,
}

impl Default for AvoidConfig {
    fn default() -> Self {
        AvoidConfig {
            enabled: true,
            footprint_m: [0.62, 0.68],
            margin_m: 0.15,
            min_height_m: 0.08,
            max_height_m: 0.6,
            range_m: 4.0,
            memory_s: 30.0,
            lookahead_m: 1.5,
            speed_mps: 0.5,
            back_unseen: true,
        }
    }
}

impl AvoidConfig {
    /// The first value out of range, as (key within `[follow]`, what is expected).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        for (v, key) in [
            (self.footprint_m[0], "avoid.footprint_m[0]"),
            (self.footprint_m[1], "avoid.footprint_m[1]"),
            (self.range_m, "avoid.range_m"),
            (self.memory_s, "avoid.memory_s"),
            (self.lookahead_m, "avoid.lookahead_m"),
            (self.speed_mps, "avoid.speed_mps"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((key, format!("expected a positive number, found {v}")));
            }
        }
        for (v, key) in
            [(self.margin_m, "avoid.margin_m"), (self.min_height_m, "avoid.min_height_m")]
        {
            if !(v.is_finite() && v >= 0.0) {
                return Err((key, format!("expected a non-negative number, found {v}")));
            }
        }
        if !(self.max_height_m.is_finite() && self.max_height_m > self.min_height_m) {
            return Err((
                "avoid.max_height_m",
                format!(
                    "expected a number above min_height_m ({}), found {}",
                    self.min_height_m, self.max_height_m
                ),
            ));
        }
        Ok(())
    }
}

struct Cell {
    frames: u32,
    last_s: f64,
}

type Key = (i32, i32);

fn key_of(w: &Vector2<f64>) -> Key {
    (floor_i32(w.x / CELL_M), floor_i32(w.y / CELL_M))
}

fn centre(k: &Key) -> Vector2<f64> {
    Vector2::new(k.0 as f64 + 0.5, k.1 as f64 + 0.5) * CELL_M
}

pub struct Avoidance {
    pub cfg: AvoidConfig,
    cells: VoxelMap<Key, Cell>,
    /// Cells whose ground returned points, and when last: the space seen free (kept only for
    /// `back_unseen = false`, the one thing that reads it).
    ground: VoxelMap<Key, f64>,
    /// The heading last taken round an obstacle (world, rad).
    last_heading: Option<f64>,
    /// The twist commanded after the last frame, and that frame's time and pose.
    commanded: Twist,
    last_frame: Option<(f64, Pose2)>,
    /// Since when, from which heading and which way, a turn in place has been commanded.
    turn_since: Option<(f64, f64, f64)>,
    /// The base's acceleration limit, m/s²: it ramps each commanded speed at it.
    base_accel_mps2: f64,
    /// The forward speed the base is driving at, the commands ramped as the base ramps them, m/s:
    /// what the stall rules judge. A follower's new command is not yet the base's (backed into
    /// a cone at 1.5 m/s and told to creep forward, the base still pushes back for a second).
    driven_mps: f64,
    /// The way (+1 forward, −1 back) the UGV was last driven: where a stalled turn is held
    /// (behind before any drive: the side the Avia does not see).
    last_drive: f64,
    /// How long the UGV has stalled, s.
    stalled_s: f64,
}

impl Avoidance {
    /// `base_accel_mps2`: the base's own acceleration limit (the robot's, not a tuning).
    pub fn new(cfg: AvoidConfig, base_accel_mps2: f64) -> Self {
        Avoidance {
            cfg,
            cells: VoxelMap::default(),
            ground: VoxelMap::default(),
            last_heading: None,
            commanded: Twist::default(),
            last_frame: None,
            turn_since: None,
            base_accel_mps2,
            driven_mps: 0.0,
            last_drive: -1.0,
            stalled_s: 0.0,
        }
    }

    /// A LiDAR frame at time t: `points` in the UGV's levelled body frame (x forward, z up from
    /// the ground under it), the UGV at `ugv` in the world, the drone estimated at `drone`.
    pub fn observe(
        &mut self,
        t: f64,
        ugv: &Pose2,
        points: impl Iterator<Item = Point3<f64>>,
        drone: Option<Vector2<f64>>,
    ) {
        let c = &self.cfg;
        if !c.enabled {
            return;
        }
        let yaw = UnitComplex::new(ugv.yaw);
        for p in points {
            let ground = p.z < c.min_height_m;
            if p.z > c.max_height_m
                || (ground && c.back_unseen)
                || p.xy().coords.norm_squared() > c.range_m * c.range_m
            {
                continue;
            }
            let w = ugv.p + yaw * p.xy().coords;
            let key = key_of(&w);
            if ground {
                self.ground.insert(key, t);
                continue;
            }
            if drone.is_some_and(|d| (w - d).norm_squared() < CLEAR_M * CLEAR_M) {
                continue;
            }
            let cell =
                self.cells.entry(key).or_insert(Cell { frames: 0, last_s: f64::NEG_INFINITY });
            if cell.last_s < t {
                cell.frames += 1;
                cell.last_s = t;
            }
        }
        self.detect_stall(t, ugv);
        let c = &self.cfg;
        let (memory, forget) = (c.memory_s, 2.0 * c.range_m + c.lookahead_m);
        let keep = |k: &Key, last: f64| t - last <= memory && (centre(k) - ugv.p).norm() <= forget;
        self.cells.retain(|k, cell| keep(k, cell.last_s));
        self.ground.retain(|k, last| keep(k, *last));
    }

    /// The twist the follower commanded after this frame: what the next frame's pose is checked
    /// against for a stall.
    pub fn commanded(&mut self, twist: &Twist) {
        self.commanded = *twist;
    }

    /// Driven and not moving, the UGV is against something the LiDAR did not show (behind it,
    /// where the Avia does not look, or under the band): the cells just past the footprint's end
    /// it drove toward become obstacles, so that it does not drive on into it, as a robot's
    /// bumper (costmap_2d's bumper layer) would mark it.
    ///
    /// Turning in place and not turning, it is held by something at a corner, which the contact
    /// jolts too much for the drive's stall to see: the end it last drove toward is marked, so
    /// that the turn creeps away from it (`turn_creep`).
    fn detect_stall(&mut self, t: f64, ugv: &Pose2) {
        let w = self.commanded.w_radps;
        let Some((t0, p0)) = self.last_frame.replace((t, *ugv)) else { return };
        let dt = t - t0;
        self.driven_mps += (self.commanded.v_mps - self.driven_mps)
            .clamp(-self.base_accel_mps2 * dt, self.base_accel_mps2 * dt);
        let v = self.driven_mps;
        if v.abs() >= STALL_SPEED_MPS {
            self.last_drive = v.signum();
        }
        let moved = (ugv.p - p0.p).dot(&Vector2::new(p0.yaw.cos(), p0.yaw.sin()));
        // Either way: a base pushed back against its command, or still running on the other
        // way as it reverses, has met nothing the way it is driven.
        let stalled = v.abs() >= STALL_SPEED_MPS && moved.abs() < STALL_MOVED_MPS * dt;
        self.stalled_s = if stalled { self.stalled_s + dt } else { 0.0 };
        if self.stalled_s >= STALL_S {
            self.stalled_s = 0.0;
            self.bump(t, ugv, v.signum());
        }
        let turning = v.abs() < STALL_SPEED_MPS && w.abs() >= CREEP_TURN_RADPS;
        self.turn_since = match self.turn_since {
            Some((s, yaw0, sign)) if turning && sign == w.signum() => {
                if t - s >= TURN_STALL_S && wrap(ugv.yaw - yaw0).abs() < TURN_STALL_RAD {
                    self.bump(t, ugv, self.last_drive);
                    Some((t, ugv.yaw, sign))
                } else {
                    Some((s, yaw0, sign))
                }
            }
            _ => turning.then_some((t0, p0.yaw, w.signum())),
        };
    }

    /// The cells just past the footprint's end toward `side` (+1 ahead, −1 behind) become
    /// obstacles, as a bumper's hit marks them.
    fn bump(&mut self, t: f64, ugv: &Pose2, side: f64) {
        let half = 0.5 * Vector2::new(self.cfg.footprint_m[0], self.cfg.footprint_m[1]);
        let yaw = UnitComplex::new(ugv.yaw);
        let n = (2.0 * half.y / CELL_M).ceil() as i32;
        for j in 0..=n {
            let b = Vector2::new(side * (half.x + 0.5 * CELL_M), -half.y + j as f64 * CELL_M);
            self.cells.insert(key_of(&(ugv.p + yaw * b)), Cell { frames: 2, last_s: t });
        }
    }

    /// The obstacle cells' centres in the UGV's body frame, those the footprint can reach within
    /// the lookahead.
    fn near(&self, ugv: &Pose2) -> Vec<Vector2<f64>> {
        let c = &self.cfg;
        let reach = c.lookahead_m
            + 0.5 * Vector2::new(c.footprint_m[0], c.footprint_m[1]).norm()
            + c.margin_m
            + CELL_M;
        let yaw = UnitComplex::new(ugv.yaw);
        self.cells
            .iter()
            .filter(|(_, cell)| cell.frames >= 2)
            .map(|(k, _)| centre(k) - ugv.p)
            .filter(|d| d.norm() <= reach)
            .map(|d| yaw.inverse_transform_vector(&d))
            .collect()
    }

    /// How far (m, up to the lookahead) the footprint, turned to `dir` (a unit vector in the body
    /// frame), can drive straight along it before it would go deeper into an obstacle: into the
    /// footprint grown by the margin for an obstacle outside that, grown by half the margin for
    /// one within the margin already (one being skirted).
    fn reach(&self, obstacles: &[Vector2<f64>], dir: Vector2<f64>) -> f64 {
        let c = &self.cfg;
        let half = 0.5 * Vector2::new(c.footprint_m[0], c.footprint_m[1]);
        let full = c.lookahead_m;
        obstacles.iter().fold(full, |reach, o| {
            // The obstacle along the heading (x) and across it (y).
            let (x, y) = (o.dot(&dir), dir.x * o.y - dir.y * o.x);
            let inside_margin =
                (half.x + c.margin_m - x.abs()).min(half.y + c.margin_m - y.abs()) > 0.0;
            let m = if inside_margin { 0.5 * c.margin_m } else { c.margin_m };
            // Behind, or clear to the side: driving on never goes deeper. Beside the footprint
            // (its side the nearer edge) driving on keeps the depth the same.
            if x <= 0.0 || y.abs() >= half.y + m || half.y + m - y.abs() <= half.x + m - x.abs() {
                return reach;
            }
            reach.min((x - half.x - m).max(0.0))
        })
    }

    /// The heading (world, rad) to drive along toward a waypoint at `bearing`: the bearing itself
    /// while the way is clear for the lookahead; else the clear heading nearest to it, of one per
    /// 5° around the UGV (of two as near, the nearer to the heading taken last); None when none
    /// is clear.
    pub fn heading(&mut self, ugv: &Pose2, bearing: f64) -> Option<f64> {
        if !self.cfg.enabled {
            return Some(bearing);
        }
        let obstacles = self.near(ugv);
        let full = self.cfg.lookahead_m;
        let clear = |a: f64| self.reach(&obstacles, Vector2::new(a.cos(), a.sin())) >= full;
        let goal = wrap(bearing - ugv.yaw);
        if obstacles.is_empty() || clear(goal) {
            self.last_heading = None;
            return Some(bearing);
        }
        let last = self.last_heading.map(|h| wrap(h - ugv.yaw));
        let cost = |a: f64| (wrap(a - goal).abs(), last.map_or(0.0, |l| wrap(a - l).abs()));
        let best = (0..HEADINGS)
            .map(|k| std::f64::consts::TAU * k as f64 / HEADINGS as f64)
            .filter(|a| clear(*a))
            .min_by(|a, b| {
                let (ca, cb) = (cost(*a), cost(*b));
                if (ca.0 - cb.0).abs() < 1e-9 {
                    ca.1.total_cmp(&cb.1)
                } else {
                    ca.0.total_cmp(&cb.0)
                }
            })?;
        let h = wrap(ugv.yaw + best);
        self.last_heading = Some(h);
        Some(h)
    }

    /// The forward speed (m/s) with which to make a turn in place: 0 while the circle the
    /// footprint sweeps turning holds no obstacle cell; else `CREEP_MPS` away from the cells
    /// inside it (forward from those behind the centre, back from those ahead), where the
    /// footprint can move that way, and 0 where it cannot.
    pub fn turn_creep(&self, ugv: &Pose2) -> f64 {
        if !self.cfg.enabled {
            return 0.0;
        }
        let sweep = 0.5 * Vector2::new(self.cfg.footprint_m[0], self.cfg.footprint_m[1]).norm()
            + 0.5 * CELL_M;
        let obstacles = self.near(ugv);
        let inside: Vec<&Vector2<f64>> = obstacles.iter().filter(|o| o.norm() < sweep).collect();
        if inside.is_empty() {
            return 0.0;
        }
        let away = if inside.iter().map(|o| o.x).sum::<f64>() < 0.0 { 1.0 } else { -1.0 };
        if self.reach(&obstacles, Vector2::new(away, 0.0)) >= CELL_M {
            away * CREEP_MPS
        } else {
            0.0
        }
    }

    /// Whether backing straight is clear for the lookahead: nothing seen in the way, and the
    /// ground the footprint would sweep seen (the Avia does not see behind: what was not seen
    /// ahead before is not known to be free).
    pub fn clear_behind(&self, ugv: &Pose2) -> bool {
        let c = &self.cfg;
        if !c.enabled {
            return true;
        }
        let ground_seen = || {
            let half = 0.5 * Vector2::new(c.footprint_m[0], c.footprint_m[1]);
            let (nx, ny) =
                ((c.lookahead_m / CELL_M).ceil() as i32, (2.0 * half.y / CELL_M).ceil() as i32);
            let yaw = UnitComplex::new(ugv.yaw);
            let seen = (0..nx)
                .flat_map(|i| {
                    (0..=ny).map(move |j| {
                        Vector2::new(
                            -half.x - (i as f64 + 0.5) * CELL_M,
                            -half.y + j as f64 * CELL_M,
                        )
                    })
                })
                .filter(|b| self.ground.contains_key(&key_of(&(ugv.p + yaw * b))))
                .count();
            seen as f64 >= SEEN_FRACTION * (nx * (ny + 1)) as f64
        };
        (c.back_unseen || ground_seen())
            && self.reach(&self.near(ugv), Vector2::new(-1.0, 0.0)) >= c.lookahead_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The simulated Scout-mini's acceleration limit, m/s².
    const SCOUT_ACCEL: f64 = 1.5;

    fn at(x: f64, y: f64, yaw: f64) -> Pose2 {
        Pose2 { p: Vector2::new(x, y), yaw }
    }

    /// Returns of a standing cylinder (a rock, a trunk) at `c` with radius r, as the Avia would
    /// see them from `ugv`: only its near side, only within its 70° field of view and beyond its
    /// 1 m blind zone, 0.1–0.4 m up; in the levelled body frame.
    fn scan(ugv: &Pose2, c: Vector2<f64>, r: f64) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        for k in 0..72 {
            let a = k as f64 * std::f64::consts::TAU / 72.0;
            let w = c + Vector2::new(a.cos(), a.sin()) * r;
            let rel = w - ugv.p;
            if rel.dot(&Vector2::new(a.cos(), a.sin())) > 0.0 {
                continue; // the far side
            }
            let (s, co) = ugv.yaw.sin_cos();
            let b = Vector2::new(co * rel.x + s * rel.y, -s * rel.x + co * rel.y);
            if b.norm() < 1.0 || b.y.atan2(b.x).abs() > 35.2_f64.to_radians() {
                continue;
            }
            for z in [0.1, 0.25, 0.4] {
                out.push(Point3::new(b.x, b.y, z));
            }
        }
        out
    }

    /// Drives a unicycle toward `goal` with the follower's PID and this avoidance, the rock at
    /// `rock` seen each 0.1 s; returns the closest the footprint's centre came to the rock and
    /// the distance left to the goal.
    fn drive(avoid: bool, rock: Vector2<f64>, r: f64, goal: Vector2<f64>) -> (f64, f64) {
        let mut f = crate::follow::Follower::new(
            crate::follow::FollowConfig {
                max_speed_mps: 1.0,
                avoid: AvoidConfig { enabled: avoid, ..Default::default() },
                ..Default::default()
            },
            SCOUT_ACCEL,
        );
        let mut ugv = at(0.0, 0.0, 0.0);
        let mut closest = f64::INFINITY;
        for i in 0..400 {
            let t = i as f64 * 0.1;
            f.observe(t, &ugv, scan(&ugv, rock, r).into_iter(), None);
            let cmd = f.step(Some(goal), &ugv, 0.1);
            for _ in 0..10 {
                ugv.yaw += cmd.w_radps * 0.01;
                ugv.p += Vector2::new(ugv.yaw.cos(), ugv.yaw.sin()) * cmd.v_mps * 0.01;
                closest = closest.min((ugv.p - rock).norm());
            }
        }
        (closest, (goal - ugv.p).norm())
    }

    #[test]
    fn the_ugv_drives_around_a_rock_on_its_way_and_still_arrives() {
        let (rock, r, goal) = (Vector2::new(3.0, 0.1), 0.4, Vector2::new(7.0, 0.0));
        let (closest, left) = drive(false, rock, r, goal);
        assert!(closest < r, "without avoidance it drives through the rock: {closest:.2} m");
        assert!(left < 0.3);
        let (closest, left) = drive(true, rock, r, goal);
        // The footprint's half-width is 0.34 m: its side must stay off the rock's surface.
        assert!(closest > r + 0.34 + 0.03, "came within {closest:.2} m of the rock's centre");
        assert!(left < 0.3, "stopped {left:.2} m short of the goal");
    }

    #[test]
    fn near_the_standoff_it_stands_facing_the_drone_instead_of_steering_round() {
        // A rock straight between the UGV and the drone: 1 m beyond the stand-off (inside the
        // lookahead) the UGV stands and turns to face the drone; 4 m beyond it, it steers round.
        let (rock, goal) = (Vector2::new(1.6, 0.0), Vector2::new(6.0, 0.0));
        let cmd = |standoff_m: f64| {
            let mut f = crate::follow::Follower::new(
                crate::follow::FollowConfig { standoff_m, ..Default::default() },
                SCOUT_ACCEL,
            );
            let ugv = at(0.0, 0.0, 0.2);
            for t in [0.0, 0.1] {
                f.observe(t, &ugv, scan(&ugv, rock, 0.4).into_iter(), None);
            }
            f.step(Some(goal), &ugv, 0.1)
        };
        let near = cmd(5.0);
        assert!(
            near.v_mps == 0.0 && (near.w_radps + 0.2).abs() < 1e-9,
            "1 m beyond the stand-off: {near:?}"
        );
        let far = cmd(2.0);
        assert!(far.w_radps.abs() > 0.3, "4 m beyond it, round the rock: {far:?}");
    }

    #[test]
    fn only_returns_in_the_chassis_band_near_the_ugv_and_off_the_drone_are_obstacles() {
        let mut a =
            Avoidance::new(AvoidConfig { back_unseen: false, ..Default::default() }, SCOUT_ACCEL);
        let ugv = at(0.0, 0.0, 0.0);
        let ahead = |z: f64| (0..5).map(move |k| Point3::new(1.2, -0.2 + 0.1 * k as f64, z));
        for (t, z) in [(0.0, 0.03), (0.1, 0.9)] {
            a.observe(t, &ugv, ahead(z), None);
        }
        assert_eq!(a.heading(&ugv, 0.0), Some(0.0), "ground and overhead returns");
        a.observe(0.2, &ugv, ahead(0.3), Some(Vector2::new(1.3, 0.0)));
        a.observe(0.3, &ugv, ahead(0.3), Some(Vector2::new(1.3, 0.0)));
        assert_eq!(a.heading(&ugv, 0.0), Some(0.0), "the drone's own returns");
        a.observe(0.4, &ugv, ahead(0.3), None);
        assert_eq!(a.heading(&ugv, 0.0), Some(0.0), "one frame is not an obstacle yet");
        a.observe(0.5, &ugv, ahead(0.3), None);
        let h = a.heading(&ugv, 0.0).expect("a way round");
        assert!(h.abs() > 0.3, "a wall segment 1.2 m ahead: heading {h:.2}");
        assert_eq!(a.heading(&ugv, 0.0), Some(h), "the same side again");
        // Backing goes only over ground seen, and not into what was seen ahead.
        let ground = || {
            (0..50).flat_map(|i| {
                (0..12)
                    .map(move |j| Point3::new(-2.45 + 0.1 * i as f64, -0.55 + 0.1 * j as f64, 0.01))
            })
        };
        assert!(!a.clear_behind(&ugv), "the ground behind not seen");
        assert!(
            Avoidance::new(AvoidConfig::default(), SCOUT_ACCEL).clear_behind(&ugv),
            "blind, as the authors'"
        );
        let turned = at(0.0, 0.0, std::f64::consts::PI);
        a.observe(1.0, &turned, ground(), None);
        assert!(a.clear_behind(&ugv));
        assert!(!a.clear_behind(&turned), "the wall segment, remembered behind");
        assert!(!a.clear_behind(&at(0.0, 5.0, 0.0)), "ground never seen");
        // Obstacles are forgotten after memory_s.
        a.observe(31.0, &turned, ground(), None);
        assert!(a.clear_behind(&turned));
    }

    #[test]
    fn a_ugv_skirting_an_obstacle_may_drive_along_it_and_away_but_not_into_it() {
        let mut a = Avoidance::new(AvoidConfig::default(), SCOUT_ACCEL);
        let ugv = at(0.0, 0.0, 0.0);
        // A wall ending beside the UGV, within the margin on its left.
        let wall = || (0..13).map(|k| Point3::new(-1.0 + 0.1 * k as f64, 0.38, 0.3));
        a.observe(0.0, &ugv, wall(), None);
        a.observe(0.1, &ugv, wall(), None);
        assert_eq!(a.heading(&ugv, 0.0), Some(0.0), "along it");
        assert_eq!(a.heading(&ugv, -0.5), Some(-0.5), "away from it");
        let h = a.heading(&ugv, 1.2).expect("a way");
        assert!(h < 0.3, "into it is blocked: heading {h:.2}");
    }

    #[test]
    fn backing_into_what_it_never_saw_stops_once_it_stalls() {
        // The drone 3 m ahead, the stand-off 5 m: the UGV backs, blind, toward a wall 0.8 m
        // behind its centre that no return shows, and the wall stops it.
        let drive = |wall: Option<f64>| {
            let mut f = crate::follow::Follower::new(
                crate::follow::FollowConfig {
                    standoff_m: 5.0,
                    max_speed_mps: 1.0,
                    ..Default::default()
                },
                SCOUT_ACCEL,
            );
            let mut ugv = at(0.0, 0.0, 0.0);
            let mut pushing_s = 0.0;
            for i in 0..50 {
                f.observe(i as f64 * 0.1, &ugv, std::iter::empty(), None);
                let cmd = f.step(Some(Vector2::new(3.0, 0.0)), &ugv, 0.1);
                let stop = wall.map_or(f64::NEG_INFINITY, |w| w + 0.31);
                if cmd.v_mps < 0.0 && ugv.p.x <= stop + 1e-9 {
                    pushing_s += 0.1;
                }
                ugv.p.x = (ugv.p.x + cmd.v_mps * 0.1).max(stop);
            }
            (pushing_s, ugv.p.x)
        };
        let (pushing_s, x) = drive(Some(-0.8));
        assert!(pushing_s <= 0.31, "pushed against the wall for {pushing_s:.1} s");
        assert!((x + 0.49).abs() < 1e-9, "stopped against the wall: x {x:.2}");
        let (pushing_s, x) = drive(None);
        assert_eq!(pushing_s, 0.0);
        assert!(x < -1.5, "free, it backs on toward the stand-off: x {x:.2}");
    }

    #[test]
    fn accelerating_from_a_stand_is_not_a_stall() {
        // The drone 10 m ahead, nothing in the way: the base, limited to 1 m/s², lags its
        // 1.5 m/s command for 1.5 s and must still drive straight at it.
        let mut f = crate::follow::Follower::new(
            crate::follow::FollowConfig {
                standoff_m: 5.0,
                max_speed_mps: 1.5,
                ..Default::default()
            },
            SCOUT_ACCEL,
        );
        let (mut ugv, mut v) = (at(0.0, 0.0, 0.0), 0.0_f64);
        for i in 0..150 {
            f.observe(i as f64 * 0.02, &ugv, std::iter::empty(), None);
            let cmd = f.step(Some(Vector2::new(10.0, 0.0)), &ugv, 0.02);
            assert!(
                cmd.w_radps.abs() < 1e-9 && cmd.v_mps > 0.0,
                "at {:.2} s: {cmd:?}",
                i as f64 * 0.02
            );
            v += (cmd.v_mps - v).clamp(-0.02, 0.02);
            ugv.p.x += v * 0.02;
        }
    }

    #[test]
    fn moving_against_the_command_is_not_a_stall() {
        // Driven forward at 0.3 m/s while something pushes the base back at 0.5 m/s (against a
        // car's flank, turning), then commanded back at 1 m/s from 1.5 m/s forward: nothing is
        // ahead, nor behind, to mark.
        let mut f = crate::follow::Follower::new(
            crate::follow::FollowConfig {
                standoff_m: 5.0,
                max_speed_mps: 0.3,
                ..Default::default()
            },
            SCOUT_ACCEL,
        );
        let mut ugv = at(0.0, 0.0, 0.0);
        for i in 0..50 {
            f.observe(i as f64 * 0.02, &ugv, std::iter::empty(), None);
            assert_eq!(
                f.step(Some(Vector2::new(10.0, 0.0)), &ugv, 0.02).v_mps,
                0.3,
                "at {:.2} s",
                i as f64 * 0.02
            );
            ugv.p.x -= 0.5 * 0.02;
        }
        let mut f = crate::follow::Follower::new(
            crate::follow::FollowConfig {
                standoff_m: 5.0,
                max_speed_mps: 1.0,
                ..Default::default()
            },
            SCOUT_ACCEL,
        );
        let (mut ugv, mut v) = (at(0.0, 0.0, 0.0), 1.5_f64);
        for i in 0..100 {
            f.observe(i as f64 * 0.02, &ugv, std::iter::empty(), None);
            let cmd = f.step(Some(Vector2::new(ugv.p.x + 3.0, 0.0)), &ugv, 0.02);
            assert!(cmd.v_mps < -0.5, "at {:.2} s: {cmd:?}", i as f64 * 0.02);
            v += (cmd.v_mps - v).clamp(-0.03, 0.03);
            ugv.p.x += v * 0.02;
        }
    }

    #[test]
    fn a_turn_in_place_with_a_post_inside_its_sweep_creeps_away_from_it() {
        // A post just behind the rear (as the bumper marks one backed against), the drone off to
        // the left: the UGV turns toward it creeping forward; with the post ahead instead, it
        // creeps back; with nothing near, or both ways held, it turns in place.
        let post =
            |x: f64| move || (0..8).map(move |j| Point3::new(x, -0.15 + 0.04 * j as f64, 0.3));
        let turn = |posts: &[f64]| {
            let mut f = crate::follow::Follower::new(
                crate::follow::FollowConfig { standoff_m: 3.0, ..Default::default() },
                SCOUT_ACCEL,
            );
            let ugv = at(0.0, 0.0, 0.0);
            for t in [0.0, 0.1] {
                f.observe(t, &ugv, posts.iter().flat_map(|&x| post(x)()), None);
            }
            f.step(Some(Vector2::new(0.0, 3.0)), &ugv, 0.1)
        };
        let t = turn(&[-0.4]);
        assert!(t.v_mps == CREEP_MPS && t.w_radps == 1.0, "post behind: {t:?}");
        let t = turn(&[0.4]);
        assert!(t.v_mps == -CREEP_MPS && t.w_radps == 1.0, "post ahead: {t:?}");
        assert_eq!(turn(&[]).v_mps, 0.0, "nothing near");
        assert_eq!(turn(&[-0.9]).v_mps, 0.0, "a post outside the sweep");
        assert_eq!(turn(&[-0.4, 0.45]).v_mps, 0.0, "held both ways");
    }

    #[test]
    fn a_turn_held_at_a_corner_creeps_away_from_where_it_last_drove() {
        // Backed against a post no return showed, the drone off to the left: the turn is held
        // (the yaw does not change) until the UGV has crept 0.1 m forward. Turning freely, it
        // never creeps.
        let run = |held: bool| {
            let mut f = crate::follow::Follower::new(
                crate::follow::FollowConfig { standoff_m: 3.0, ..Default::default() },
                SCOUT_ACCEL,
            );
            let mut ugv = at(0.0, 0.0, 0.0);
            f.observe(0.0, &ugv, std::iter::empty(), None);
            f.step(Some(Vector2::new(-6.0, 0.0)), &ugv, 0.02); // backing, once
            let mut crept_at = None;
            for i in 1..100 {
                let t = i as f64 * 0.02;
                f.observe(t, &ugv, std::iter::empty(), None);
                let cmd = f.step(Some(Vector2::new(0.0, 3.0)), &ugv, 0.02);
                if cmd.v_mps > 0.0 {
                    crept_at.get_or_insert(t);
                }
                ugv.p.x += cmd.v_mps * 0.02;
                if !held || ugv.p.x > 0.1 {
                    ugv.yaw += cmd.w_radps * 0.02;
                }
            }
            (crept_at, ugv.yaw)
        };
        let (crept_at, yaw) = run(true);
        assert!(crept_at.is_some_and(|t| t < 0.7), "held: crept at {crept_at:?}");
        assert!(yaw > 0.8, "and then turned toward the drone: yaw {yaw:.2}");
        let (crept_at, _) = run(false);
        assert_eq!(crept_at, None, "free: it turns in place");
    }

    #[test]
    fn a_creep_the_base_has_not_yet_ramped_to_is_not_a_stall_ahead() {
        // Backing blind at up to 1.5 m/s into a post no return shows, 0.8 m behind the centre;
        // the moment the UGV stops backing, the drone is off to its left. The base ramps its
        // commands at 1.5 m/s², so it still pushes back for most of a second after the follower
        // turned to creep forward: that is not something ahead. The corner holds the turn until
        // the UGV has crept 0.1 m forward; then it must turn toward the drone.
        let mut f = crate::follow::Follower::new(
            crate::follow::FollowConfig {
                standoff_m: 5.0,
                max_speed_mps: 1.5,
                ..Default::default()
            },
            SCOUT_ACCEL,
        );
        let (mut ugv, mut v, stop) = (at(0.0, 0.0, 0.0), 0.0_f64, -0.8 + 0.31);
        let mut drone = Vector2::new(3.0, 0.0);
        let mut backed = false;
        for i in 0..300 {
            let dt = 0.02;
            f.observe(i as f64 * dt, &ugv, std::iter::empty(), None);
            let cmd = f.step(Some(drone), &ugv, dt);
            backed |= cmd.v_mps < 0.0;
            if backed && cmd.v_mps >= 0.0 {
                drone = Vector2::new(stop, 6.0);
            }
            v += (cmd.v_mps - v).clamp(-SCOUT_ACCEL * dt, SCOUT_ACCEL * dt);
            ugv.p.x = (ugv.p.x + v * dt).max(stop);
            if ugv.p.x > stop + 0.1 {
                ugv.yaw += cmd.w_radps * dt;
            }
        }
        assert!(ugv.yaw > 0.8, "held at the post: x {:.2}, yaw {:.2}", ugv.p.x, ugv.yaw);
    }

    #[test]
    fn boxed_in_there_is_no_heading() {
        let mut a = Avoidance::new(AvoidConfig::default(), SCOUT_ACCEL);
        let ugv = at(0.0, 0.0, 0.0);
        let ring = || {
            (0..64).map(|k| {
                let b = k as f64 * std::f64::consts::TAU / 64.0;
                Point3::new(1.0 * b.cos(), 1.0 * b.sin(), 0.3)
            })
        };
        a.observe(0.0, &ugv, ring(), None);
        a.observe(0.1, &ugv, ring(), None);
        assert_eq!(a.heading(&ugv, 0.3), None);
    }
}
