//! Checks, before anything runs, that a scenario's vehicles fit its scene: the drone's start and its
//! whole reference (sampled every 50 ms) clear of the scene's geometry and over its floor, and the
//! UGV's start clear of walls, furniture and trees. Without them MuJoCo runs impossible worlds and
//! they "succeed": a drone started inside a wall is thrown out of it, one under the floor or 1e9 m
//! away flies in the void.
use mujoco_rs::prelude::*;
use nalgebra::Vector3;

use crate::error::Result;
use crate::scenario::Scenario;
use crate::uav::trajectory::Trajectory;
use crate::world::World;

/// Where the scene ends when its floor is an unbounded plane.
const UNBOUNDED_M: f64 = 10_000.0;
const SAMPLE_S: f64 = 0.05;
/// Penetration MuJoCo may report for bodies that merely touch.
const TOUCH_M: f64 = 1e-3;
/// How far from z = 0 the ground under the UGV may be (a mat, a rug, a lawn's thickness).
const GROUND_TOLERANCE_M: f64 = 0.05;

/// The geom the body rooted at `root` penetrates, after a forward pass. With `grounded` (the UGV),
/// contacts of its wheels (its sphere geoms: they carry it, and a mat under a wheel is no
/// obstacle) and with planes are not counted.
fn collision(world: &World, root: usize, grounded: bool) -> Option<usize> {
    let m = world.model();
    let is = |g: usize, t: MjtGeomBase| m.geom_type()[g] == t;
    world.data.contact().iter().find_map(|c| {
        let (a, b) = (c.geom[0] as usize, c.geom[1] as usize);
        let mine = |g: usize| world.root_body(world.geom_body(g)) == root;
        let (own, other) = match (mine(a), mine(b)) {
            (true, false) => (a, b),
            (false, true) => (b, a),
            _ => return None,
        };
        let ground = grounded
            && (is(own, MjtGeomBase::mjGEOM_SPHERE) || is(other, MjtGeomBase::mjGEOM_PLANE));
        (c.dist < -TOUCH_M && !ground).then_some(other)
    })
}

fn geom_name(world: &World, g: usize) -> String {
    world
        .model()
        .id_to_name(MjtObjBase::mjOBJ_GEOM, g)
        .map_or_else(|| format!("#{g}"), |n| format!("`{n}`"))
}

/// The height of the first surface below (x, y, 0.2 m), among the geoms the LiDAR sees (groups
/// 0–2), with both vehicles moved out of the way; None when there is nothing down there.
fn ground_under(world: &World, x: f64, y: f64) -> Option<f64> {
    const FROM_Z: f64 = 0.2;
    let groups: [u8; 6] = [1, 1, 1, 0, 0, 0];
    world.ray([x, y, FROM_Z], [0.0, 0.0, -1.0], &groups, None).map(|(d, _, _)| FROM_Z - d)
}

/// Whether `p` is over a floor of half sizes (hx, hy).
fn over_floor((hx, hy): (f64, f64), p: &Vector3<f64>) -> bool {
    p.iter().all(|v| v.is_finite()) && p.x.abs() <= hx && p.y.abs() <= hy
}

/// The drone at its start and along its reference, and the UGV at its start. Leaves the world
/// with both vehicles moved: the caller places them afterwards.
pub fn check(
    sc: &Scenario,
    world: &mut World,
    trajectory: &Trajectory,
    uav_start: &Vector3<f64>,
) -> Result<()> {
    let c = &sc.cfg;
    let floor = world.floor_half_size().unwrap_or((UNBOUNDED_M, UNBOUNDED_M));
    let (hx, hy) = floor;
    let ugv = world.ugv_body();
    let ugv_at = Vector3::new(c.ugv.start[0], c.ugv.start[1], 0.0);
    if !over_floor(floor, &ugv_at) {
        return Err(sc.err(
            "ugv.start",
            format!(
                "({:.1}, {:.1}) is off the scene's floor (|x| <= {hx} m, |y| <= {hy} m)",
                ugv_at.x, ugv_at.y
            ),
        ));
    }
    // The drone far away while the UGV is probed, and the reverse.
    world.set_uav_pose(&Vector3::new(0.0, 0.0, 1e4), 0.0);
    world.set_ugv_pose(1e4, 1e4, 0.0);
    world.data.forward();
    match ground_under(world, ugv_at.x, ugv_at.y) {
        Some(z) if z.abs() <= GROUND_TOLERANCE_M => {}
        found => {
            let what =
                found.map_or("nothing".to_string(), |z| format!("a surface at z = {z:.2} m"));
            return Err(sc.err(
                "scene",
                format!(
                    "the scene has {what} under the UGV's start ({:.1}, {:.1}); expected ground at z = 0 (a geom `floor`) for it to stand on",
                    ugv_at.x, ugv_at.y
                ),
            ));
        }
    }
    world.set_ugv_pose(ugv_at.x, ugv_at.y, c.ugv.start[2].to_radians());
    world.data.forward();
    if let Some(g) = collision(world, ugv, true) {
        return Err(sc.err("ugv.start", format!("the UGV at ({:.2}, {:.2}) m is inside the scene's geom {}; expected a free spot on the floor", ugv_at.x, ugv_at.y, geom_name(world, g))));
    }
    let uav = world.uav_body();
    let at = |p: &Vector3<f64>| format!("({:.2}, {:.2}, {:.2}) m", p.x, p.y, p.z);
    let key = match c.uav.flight {
        crate::scenario::Flight::Replay(_) => "uav.flight.file",
        _ => "uav.flight",
    };
    let start_key = if c.uav.start.is_some() { "uav.start" } else { key };
    // The UGV still at its start: the drone must not start inside (or touching) it.
    world.set_uav_pose(uav_start, c.uav.yaw_deg.to_radians());
    world.data.forward();
    if let Some(g) =
        collision(world, uav, false).filter(|&g| world.root_body(world.geom_body(g)) == ugv)
    {
        return Err(sc.err(
            start_key,
            format!(
                "the drone's start {} is inside the UGV at ugv.start (its geom {}); expected the two apart",
                at(uav_start),
                geom_name(world, g)
            ),
        ));
    }
    world.set_ugv_pose(1e4, 1e4, 0.0);
    let mut probe = |p: &Vector3<f64>, yaw: f64| -> std::result::Result<(), String> {
        if !over_floor(floor, p) {
            return Err(format!("is off the scene's floor (|x| <= {hx} m, |y| <= {hy} m)"));
        }
        world.set_uav_pose(p, yaw);
        world.data.forward();
        match collision(world, uav, false) {
            Some(g) => Err(format!(
                "puts the drone inside the scene's geom {} (under the floor, in a wall or an object)",
                geom_name(world, g)
            )),
            None => Ok(()),
        }
    };
    probe(uav_start, c.uav.yaw_deg.to_radians())
        .map_err(|msg| sc.err(start_key, format!("the drone's start {} {msg}", at(uav_start))))?;
    let samples = (c.duration_s / SAMPLE_S).ceil() as usize;
    for i in 0..=samples {
        let t = (i as f64 * SAMPLE_S).min(c.duration_s);
        let r = trajectory.at(t);
        probe(&r.p, r.yaw).map_err(|msg| {
            sc.err(key, format!("the flight reference at t = {t:.2} s, {}, {msg}", at(&r.p)))
        })?;
    }
    Ok(())
}
