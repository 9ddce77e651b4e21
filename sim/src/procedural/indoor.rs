//! A room: its size and height, walls with a door and windows, furniture along the walls (tables,
//! shelves with things on them, cabinets, chairs), lamps, and clutter of a drone's size and shape.
//! Everything stands within 1.3 m of a wall, so the room's middle is clear.
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::Geoms;
use super::look::Look;

/// Where along the walls a piece of furniture stands: a point 0.45–0.8 m in from a wall, facing
/// into the room (its heading, degrees).
fn along_wall(rng: &mut ChaCha8Rng, hx: f64, hy: f64) -> ([f64; 2], f64) {
    let inset = rng.random_range(0.45..0.8);
    match rng.random_range(0..4) {
        0 => ([rng.random_range(-hx + 0.6..hx - 0.6), hy - inset], 0.0),
        1 => ([rng.random_range(-hx + 0.6..hx - 0.6), -hy + inset], 180.0),
        2 => ([hx - inset, rng.random_range(-hy + 0.6..hy - 0.6)], 90.0),
        _ => ([-hx + inset, rng.random_range(-hy + 0.6..hy - 0.6)], 270.0),
    }
}

/// The room's floor (half sizes and material), its height and a summary; its geoms into `g`.
pub(crate) fn room(
    rng: &mut ChaCha8Rng,
    look: &mut Look,
    g: &mut Geoms,
) -> ((f64, f64, String), f64, String) {
    let (hx, hy) = (rng.random_range(4.0..10.0), rng.random_range(3.5..7.5));
    let height = rng.random_range(2.6..5.0);
    let floor = look.material(rng, [0.45, 0.42, 0.38], 0.3);
    let wall = look.material(rng, [0.75, 0.73, 0.68], 0.25);
    let trim = look.material(rng, [0.3, 0.3, 0.32], 0.25);
    let glass = look.material(rng, [0.55, 0.7, 0.85], 0.15);
    // Walls, 0.1 m thick, and a ceiling.
    let h2 = height / 2.0;
    g.add("wall", "box", &[hx + 0.1, 0.05, h2], [0.0, hy + 0.05, h2], 0.0, &wall);
    g.add("wall", "box", &[hx + 0.1, 0.05, h2], [0.0, -hy - 0.05, h2], 0.0, &wall);
    g.add("wall", "box", &[0.05, hy, h2], [hx + 0.05, 0.0, h2], 0.0, &wall);
    g.add("wall", "box", &[0.05, hy, h2], [-hx - 0.05, 0.0, h2], 0.0, &wall);
    g.add("ceiling", "box", &[hx + 0.1, hy + 0.1, 0.05], [0.0, 0.0, height + 0.05], 0.0, &wall);
    // A door and windows on the walls (flush panels: they change the wall's look, not its shape).
    g.add(
        "door",
        "box",
        &[0.45, 0.02, 1.0],
        [rng.random_range(-hx + 1.0..hx - 1.0), hy - 0.01, 1.0],
        0.0,
        &trim,
    );
    for _ in 0..rng.random_range(1..5) {
        let (x, z) =
            (rng.random_range(-hx + 1.0..hx - 1.0), rng.random_range(1.2..(height - 0.6).max(1.3)));
        g.add(
            "window",
            "box",
            &[rng.random_range(0.4..1.0), 0.02, 0.45],
            [x, -hy + 0.01, z],
            0.0,
            &glass,
        );
    }
    let (wood, metal) =
        (look.material(rng, [0.55, 0.4, 0.25], 0.2), look.material(rng, [0.45, 0.47, 0.5], 0.3));
    for _ in 0..rng.random_range(3..9) {
        let ([x, y], heading) = along_wall(rng, hx, hy);
        match rng.random_range(0..4) {
            0 => table(g, rng, [x, y], heading, &wood, &metal),
            1 => shelf(g, rng, look, [x, y], heading, &wood),
            2 => {
                let (w, d, h) = (
                    rng.random_range(0.3..0.6),
                    rng.random_range(0.25..0.4),
                    rng.random_range(0.4..1.0),
                );
                let cabinet = look.material(rng, [0.35, 0.38, 0.45], 0.3);
                g.add("cabinet", "box", &[w, d, h], [x, y, h], heading, &cabinet);
            }
            _ => {
                g.add("chair_seat", "box", &[0.22, 0.22, 0.025], [x, y, 0.45], heading, &wood);
                g.add("chair_back", "box", &[0.22, 0.02, 0.25], [x, y + 0.2, 0.72], heading, &wood);
            }
        }
    }
    // Lamps: a standing one along a wall, hanging ones under the ceiling.
    for _ in 0..rng.random_range(0..3) {
        let ([x, y], _) = along_wall(rng, hx, hy);
        let z = rng.random_range(1.4..(height - 0.3).min(2.2));
        g.add("lamp_pole", "cylinder", &[0.015, z / 2.0], [x, y, z / 2.0], 0.0, &metal);
        g.add("lamp_shade", "cylinder", &[0.15, 0.1], [x, y, z], 0.0, &trim);
        let warm = rng.random_range(0.25..0.45);
        look.lamps.push(([x, y, z], [warm, warm * 0.92, warm * 0.8]));
    }
    clutter(g, rng, look, hx, hy, height);
    let summary = format!("a room of {:.1} × {:.1} m, {height:.1} m high", 2.0 * hx, 2.0 * hy);
    ((hx, hy, floor), height, summary)
}

fn table(
    g: &mut Geoms,
    rng: &mut ChaCha8Rng,
    [x, y]: [f64; 2],
    heading: f64,
    top: &str,
    legs: &str,
) {
    let (w, d, h) =
        (rng.random_range(0.4..0.9), rng.random_range(0.3..0.45), rng.random_range(0.7..0.78));
    g.add("table_top", "box", &[w, d, 0.02], [x, y, h], heading, top);
    let (c, s) = (heading.to_radians().cos(), heading.to_radians().sin());
    for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
        let (lx, ly) = (a * (w - 0.05), b * (d - 0.05));
        g.add(
            "table_leg",
            "cylinder",
            &[0.022, h / 2.0],
            [x + c * lx - s * ly, y + s * lx + c * ly, h / 2.0],
            0.0,
            legs,
        );
    }
}

/// A shelf of two to four boards with things on them.
fn shelf(
    g: &mut Geoms,
    rng: &mut ChaCha8Rng,
    look: &mut Look,
    [x, y]: [f64; 2],
    heading: f64,
    wood: &str,
) {
    let (w, d) = (rng.random_range(0.4..0.9), 0.18);
    let boards = rng.random_range(2..5);
    let top = 0.45 * boards as f64;
    g.add(
        "shelf_side",
        "box",
        &[0.02, d, top / 2.0],
        [x - w * heading.to_radians().cos(), y - w * heading.to_radians().sin(), top / 2.0],
        heading,
        wood,
    );
    g.add(
        "shelf_side",
        "box",
        &[0.02, d, top / 2.0],
        [x + w * heading.to_radians().cos(), y + w * heading.to_radians().sin(), top / 2.0],
        heading,
        wood,
    );
    for b in 1..=boards {
        let z = 0.45 * b as f64 - 0.02;
        g.add("shelf_board", "box", &[w, d, 0.015], [x, y, z], heading, wood);
        if rng.random::<f64>() < 0.7 {
            let thing = look.material(rng, [0.5, 0.5, 0.5], 0.45);
            let s = rng.random_range(0.06..0.16);
            let along = rng.random_range(-w + s..w - s);
            let (c, si) = (heading.to_radians().cos(), heading.to_radians().sin());
            g.add(
                "shelf_thing",
                "box",
                &[s, s * 0.8, s],
                [x + along * c, y + along * si, z + 0.015 + s],
                heading,
                &thing,
            );
        }
    }
}

/// Things of a drone's size and shape near the walls: boxes, bins, bird-sized spheres, fans and
/// struts with discs, some on the floor, some in the air (hung, or on a pole).
fn clutter(g: &mut Geoms, rng: &mut ChaCha8Rng, look: &mut Look, hx: f64, hy: f64, height: f64) {
    for _ in 0..rng.random_range(4..14) {
        let ([x, y], heading) = along_wall(rng, hx, hy);
        let m = look.material(rng, [0.5, 0.5, 0.5], 0.45);
        let z = if rng.random::<f64>() < 0.5 {
            0.0
        } else {
            rng.random_range(0.8..(height - 0.5).min(2.4))
        };
        match rng.random_range(0..5) {
            0 => {
                let s = rng.random_range(0.1..0.3);
                g.add(
                    "crate",
                    "box",
                    &[s, s * rng.random_range(0.6..1.0), s * 0.7],
                    [x, y, z + s * 0.7],
                    heading,
                    &m,
                );
            }
            1 => g.add(
                "bin",
                "cylinder",
                &[rng.random_range(0.12..0.25), 0.3],
                [x, y, z + 0.3],
                0.0,
                &m,
            ),
            2 => {
                let r = rng.random_range(0.06..0.14);
                g.add("ball", "sphere", &[r], [x, y, z.max(r)], 0.0, &m);
            }
            3 => {
                // A fan: a disc on a stand.
                g.add("fan_stand", "cylinder", &[0.015, 0.5], [x, y, 0.5], 0.0, &m);
                g.add("fan_disc", "cylinder", &[0.2, 0.04], [x, y, 1.05], 0.0, &m);
            }
            _ => strut(g, [x, y, z.max(0.3)], heading, &m),
        }
    }
}

/// A cross of two bars with a disc at each end: the look of a quadrotor, 0.3–0.45 m across.
pub(crate) fn strut(g: &mut Geoms, [x, y, z]: [f64; 3], heading: f64, m: &str) {
    let r = 0.17;
    g.add("strut_bar", "box", &[r, 0.012, 0.012], [x, y, z], heading + 45.0, m);
    g.add("strut_bar", "box", &[r, 0.012, 0.012], [x, y, z], heading - 45.0, m);
    for k in 0..4 {
        let a = (heading + 45.0 + 90.0 * k as f64).to_radians();
        g.add(
            "strut_disc",
            "cylinder",
            &[0.1, 0.005],
            [x + r * a.cos(), y + r * a.sin(), z + 0.02],
            0.0,
            m,
        );
    }
}
