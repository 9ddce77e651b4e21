//! Grounds: a field, a yard (fenced), a park (paths, benches, trees), a street (buildings on both
//! sides, parked cars, lamp posts) or a forest edge (a wall of trees on one side), with clutter of a
//! drone's size and shape. Nothing stands within 15 m of the origin but low ground cover.
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::Geoms;
use super::indoor::strut;
use super::look::Look;

/// The clear disc's radius, m.
pub(crate) const CLEAR_M: f64 = 15.0;

/// A point of the ring from `reach` m beyond the clear disc's edge to `outer` m, at a random
/// angle: a thing that reaches `reach` from its centre stays out of the disc.
fn in_ring(rng: &mut ChaCha8Rng, reach: f64, outer: f64) -> [f64; 2] {
    let inner = CLEAR_M + reach;
    let (r, a) = (
        rng.random_range(inner..outer.max(inner + 1.0)),
        rng.random_range(0.0..std::f64::consts::TAU),
    );
    [r * a.cos(), r * a.sin()]
}

pub(crate) fn grounds(
    rng: &mut ChaCha8Rng,
    look: &mut Look,
    g: &mut Geoms,
) -> ((f64, f64, String), String) {
    let layouts = ["field", "yard", "park", "street", "forest edge"];
    let layout = layouts[rng.random_range(0..layouts.len())];
    let ground = look.material(rng, [0.32, 0.42, 0.22], 0.2);
    let half = rng.random_range(45.0..80.0);
    let bark = look.material(rng, [0.35, 0.25, 0.16], 0.1);
    let leaves =
        [look.material(rng, [0.2, 0.4, 0.15], 0.12), look.material(rng, [0.15, 0.32, 0.13], 0.1)];
    // A tree reaches 3.4 m from its trunk at most (its crown).
    let tree = |g: &mut Geoms, rng: &mut ChaCha8Rng, [x, y]: [f64; 2]| {
        let (trunk, crown) = (rng.random_range(1.0..2.2), rng.random_range(1.0..2.6));
        g.add(
            "tree_trunk",
            "cylinder",
            &[rng.random_range(0.1..0.3), trunk],
            [x, y, trunk],
            0.0,
            &bark,
        );
        let leaf = &leaves[rng.random_range(0..2)];
        let kind = if rng.random::<bool>() { "sphere" } else { "ellipsoid" };
        let size =
            if kind == "sphere" { vec![crown] } else { vec![crown, crown * 0.9, crown * 1.3] };
        g.add("tree_crown", kind, &size, [x, y, 2.0 * trunk + crown * 0.9], 0.0, leaf);
    };
    let trees = match layout {
        "forest edge" => 0,
        "street" => rng.random_range(2..6),
        _ => rng.random_range(4..14),
    };
    for _ in 0..trees {
        let p = in_ring(rng, 3.5, half - 5.0);
        tree(g, rng, p);
    }
    match layout {
        "forest edge" => {
            let a = rng.random_range(0.0..std::f64::consts::TAU);
            for _ in 0..rng.random_range(25..50) {
                let (r, t) = (
                    rng.random_range(CLEAR_M + 3.5..CLEAR_M + 14.0),
                    rng.random_range(-12.0..12.0),
                );
                let (c, s) = (a.cos(), a.sin());
                tree(g, rng, [r * c - t * s, r * s + t * c]);
            }
        }
        "street" => {
            let road = look.material(rng, [0.25, 0.25, 0.27], 0.06);
            g.add("road", "box", &[half, 4.0, 0.005], [0.0, 0.0, 0.005], 0.0, &road);
            for side in [-1.0, 1.0] {
                let mut x = -half + 8.0;
                while x < half - 8.0 {
                    let (w, d) = (rng.random_range(4.0..10.0), rng.random_range(3.0..7.0));
                    // Along the street, its front beyond the clear disc.
                    building(g, rng, look, [x + w, side * (CLEAR_M + d + 1.0)], w, d, 0.0);
                    x += 2.0 * w + rng.random_range(1.0..6.0);
                }
                for _ in 0..rng.random_range(1..4) {
                    let x = rng.random_range(CLEAR_M + 2.5..half - 5.0)
                        * if rng.random::<bool>() { 1.0 } else { -1.0 };
                    car(g, rng, look, [x, side * 5.5], 0.0);
                }
            }
        }
        _ => {
            for _ in 0..rng.random_range(1..4) {
                let (w, d): (f64, f64) = (rng.random_range(4.0..9.0), rng.random_range(3.0..7.0));
                let p = in_ring(rng, (w * w + d * d).sqrt() + 0.5, half - 12.0);
                let heading = rng.random_range(0.0..90.0);
                building(g, rng, look, p, w, d, heading);
            }
            for _ in 0..rng.random_range(0..4) {
                let p = in_ring(rng, 2.5, half - 6.0);
                let heading = rng.random_range(0.0..180.0);
                car(g, rng, look, p, heading);
            }
        }
    }
    if layout == "yard" {
        fence(g, rng, look, CLEAR_M + 3.0);
    }
    if layout == "park" {
        let path = look.material(rng, [0.6, 0.56, 0.48], 0.1);
        g.add(
            "path",
            "box",
            &[half, 1.2, 0.005],
            [0.0, rng.random_range(-8.0..8.0), 0.005],
            rng.random_range(0.0..180.0),
            &path,
        );
        for _ in 0..rng.random_range(1..4) {
            let [x, y] = in_ring(rng, 1.0, half - 5.0);
            let wood = look.material(rng, [0.45, 0.32, 0.2], 0.1);
            g.add(
                "bench",
                "box",
                &[0.9, 0.25, 0.22],
                [x, y, 0.22],
                rng.random_range(0.0..180.0),
                &wood,
            );
        }
    }
    // Clutter of a drone's size: crates, bins, bird-sized balls, struts with discs, lamp posts.
    for _ in 0..rng.random_range(6..20) {
        let [x, y] = in_ring(rng, 1.0, half - 4.0);
        let m = look.material(rng, [0.5, 0.5, 0.5], 0.45);
        match rng.random_range(0..5) {
            0 => g.add(
                "crate",
                "box",
                &[0.25, 0.2, 0.2],
                [x, y, 0.2],
                rng.random_range(0.0..90.0),
                &m,
            ),
            1 => g.add("bin", "cylinder", &[0.3, 0.45], [x, y, 0.45], 0.0, &m),
            2 => g.add(
                "ball",
                "sphere",
                &[rng.random_range(0.08..0.2)],
                [x, y, rng.random_range(0.2..3.0)],
                0.0,
                &m,
            ),
            3 => {
                g.add("post", "cylinder", &[0.03, 0.8], [x, y, 0.8], 0.0, &m);
                strut(g, [x, y, 1.62], rng.random_range(0.0..90.0), &m);
            }
            _ => {
                let z = rng.random_range(3.0..5.0);
                g.add("lamp_post", "cylinder", &[0.06, z / 2.0], [x, y, z / 2.0], 0.0, &m);
                g.add("lamp_head", "box", &[0.25, 0.12, 0.06], [x, y, z], 0.0, &m);
            }
        }
    }
    ((half, half, ground), format!("outdoors, a {layout} of {:.0} m square", 2.0 * half))
}

/// A building of half sizes `w` × `d`, its height drawn, its walls with windows' look.
fn building(
    g: &mut Geoms,
    rng: &mut ChaCha8Rng,
    look: &mut Look,
    [x, y]: [f64; 2],
    w: f64,
    d: f64,
    heading: f64,
) {
    let h = rng.random_range(2.5..9.0);
    let wall = look.material(rng, [0.6, 0.45, 0.38], 0.3);
    let glass = look.material(rng, [0.25, 0.35, 0.45], 0.1);
    g.add("building", "box", &[w, d, h], [x, y, h], heading, &wall);
    g.add(
        "building_roof",
        "box",
        &[w + 0.2, d + 0.2, 0.15],
        [x, y, 2.0 * h + 0.15],
        heading,
        &glass,
    );
}

fn car(g: &mut Geoms, rng: &mut ChaCha8Rng, look: &mut Look, [x, y]: [f64; 2], heading: f64) {
    let paint = look.material(rng, [0.45, 0.45, 0.5], 0.45);
    let glass = look.material(rng, [0.2, 0.25, 0.3], 0.08);
    g.add("car_body", "box", &[2.2, 0.9, 0.5], [x, y, 0.7], heading, &paint);
    g.add("car_cabin", "box", &[1.2, 0.8, 0.35], [x, y, 1.5], heading, &glass);
}

/// A fence of posts and rails on a square of half side `r`, with a gap for a gate.
fn fence(g: &mut Geoms, rng: &mut ChaCha8Rng, look: &mut Look, r: f64) {
    let wood = look.material(rng, [0.5, 0.4, 0.3], 0.2);
    for (cx, cy, along_x) in [(0.0, r, true), (0.0, -r, true), (r, 0.0, false), (-r, 0.0, false)] {
        let mut t = -r;
        while t <= r {
            let (x, y) = if along_x { (t, cy) } else { (cx, t) };
            g.add("fence_post", "box", &[0.05, 0.05, 0.6], [x, y, 0.6], 0.0, &wood);
            t += 2.5;
        }
        let heading = if along_x { 0.0 } else { 90.0 };
        for z in [0.45, 0.95] {
            g.add("fence_rail", "box", &[r, 0.02, 0.05], [cx, cy, z], heading, &wood);
        }
    }
}
