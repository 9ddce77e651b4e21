//! Procedural scenes: an MJCF world drawn from a seed, indoors (a room of its own size with
//! furniture, shelves, doors, windows and lamps) or outdoors (a field, yard, park, street or
//! forest edge with buildings, vehicles, fences and trees), every material of a random colour,
//! texture (flat, checker, gradient, noise), texture scale, specularity and near-infrared
//! reflectivity, lit from dawn through noon to dusk (the sun's elevation and colour temperature,
//! its intensity, lamps), under a sky of that hour, and scattered with clutter of a drone's size
//! and shape (boxes, bins, bird-sized spheres, lamps, fans, struts with discs).
//!
//! The same seed and kind give the same bytes. Every scene keeps a clear zone where nothing stands
//! but the floor: indoors the room less 1.3 m along its walls (at least ±2.7 × ±2.2 m), outdoors a
//! disc of 15 m about the origin; the vehicles of a scenario are placed there (the placement check
//! still judges each scenario). The scene includes the F330, the Scout-mini and the sensor head
//! from the checkout's scenes/models by absolute path: it opens in MuJoCo's viewer where it is
//! written, as long as the checkout stays.
mod indoor;
mod look;
mod outdoor;

use std::fmt::Write as _;
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use look::Daylight;
use look::Look;

/// Which world to draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SceneKind {
    Indoor,
    Outdoor,
}

/// Where a drawn scene is clear, for the vehicles and the flights of a scenario in it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Layout {
    /// A room of these half sizes and height, m, clear but for `ROOM_BAND_M` along its walls.
    Room { half: [f64; 2], height_m: f64 },
    /// Grounds clear within `GROUNDS_CLEAR_M` of the origin.
    Grounds,
}

/// Indoors, furniture and clutter stand within this of the walls, m.
pub const ROOM_BAND_M: f64 = 1.3;
/// Outdoors, nothing but low ground cover stands within this of the origin, m.
pub const GROUNDS_CLEAR_M: f64 = outdoor::CLEAR_M;

/// A drawn scene: its MJCF, and what was drawn, for the record.
pub struct Scene {
    /// `generated_KIND_SEED`: the MJCF model's name, and a file name for it.
    pub name: String,
    pub mjcf: String,
    /// A line a reader can check the scene by: its kind, layout, size and hour.
    pub summary: String,
    pub layout: Layout,
}

/// Geoms added to a world body: each one line of MJCF.
#[derive(Default)]
pub(crate) struct Geoms {
    pub(crate) xml: String,
    count: usize,
}

impl Geoms {
    /// A geom of `kind` ("box", "cylinder", ...) with MuJoCo's `size`, at `pos` (and `euler`,
    /// degrees) in material `mat`.
    pub(crate) fn add(
        &mut self,
        name: &str,
        kind: &str,
        size: &[f64],
        pos: [f64; 3],
        euler: f64,
        mat: &str,
    ) {
        self.count += 1;
        let size: Vec<String> = size.iter().map(|v| format!("{v:.3}")).collect();
        let _ = writeln!(
            self.xml,
            r#"    <geom name="{name}_{n}" type="{kind}" size="{}" pos="{:.3} {:.3} {:.3}" euler="0 0 {euler:.1}" material="{mat}"/>"#,
            size.join(" "),
            pos[0],
            pos[1],
            pos[2],
            n = self.count,
        );
    }
}

/// The scene of `kind` drawn from `seed`, including the vehicle and sensor models from
/// `models` (the checkout's scenes/models).
pub fn generate(kind: SceneKind, seed: u64, models: &Path) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5CE7_E5EE);
    let mut look = Look::new(kind, &mut rng);
    let mut geoms = Geoms::default();
    let (floor, layout, summary) = match kind {
        SceneKind::Indoor => {
            let (floor, height_m, summary) = indoor::room(&mut rng, &mut look, &mut geoms);
            (floor.clone(), Layout::Room { half: [floor.0, floor.1], height_m }, summary)
        }
        SceneKind::Outdoor => {
            let (floor, summary) = outdoor::grounds(&mut rng, &mut look, &mut geoms);
            (floor, Layout::Grounds, summary)
        }
    };
    let (distractor, shape) = distractor(&mut rng, &mut look);
    let name = format!(
        "generated_{}_{seed}",
        if kind == SceneKind::Indoor { "indoor" } else { "outdoor" }
    );
    let include = |f: &str| format!(r#"  <include file="{}"/>"#, models.join(f).display());
    let mjcf = format!(
        r#"<!-- A generated scene: `tandem scene --kind {kind:?} --seed {seed}` ({summary}). Its clear zone
     (see sim/src/procedural) holds nothing but the floor. Open it with:
     python -m mujoco.viewer --mjcf=THIS_FILE -->
<mujoco model="{name}">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
{headlight}
    <map zfar="300"/>
  </visual>
{f330}
{scout}
{head}
  <asset>
{assets}  </asset>
  <custom>
{numerics}  </custom>
  <worldbody>
{lights}    <geom name="floor" type="plane" size="{fx:.2} {fy:.2} 0.1" material="{floor_mat}"/>
{geoms}{distractor}  </worldbody>
</mujoco>
"#,
        kind = kind,
        headlight = look.headlight(),
        f330 = include("f330.xml"),
        scout = include("scout_mini.xml"),
        head = include("sensor_head.xml"),
        assets = look.assets(),
        numerics = look.numerics(),
        lights = look.lights(),
        fx = floor.0,
        fy = floor.1,
        floor_mat = floor.2,
        geoms = geoms.xml,
    );
    Scene {
        name,
        mjcf,
        summary: format!("{summary}, {}, a {shape} distractor", look.hour()),
        layout,
    }
}

/// The scene's hard negative, a mocap body `distractor` the dataset moves into view (near and
/// behind the drone too), parked below the floor: a ball, a box, a bin, a bird or a strut with
/// discs, of a drone's size, in a random material. Its geoms collide with nothing.
fn distractor(rng: &mut ChaCha8Rng, look: &mut Look) -> (String, &'static str) {
    let base =
        [rng.random_range(0.05..0.95), rng.random_range(0.05..0.95), rng.random_range(0.05..0.95)];
    let m = look.material(rng, base, 0.05);
    let geom = |kind: &str, size: &str, pos: &str, euler: &str| {
        format!(
            r#"      <geom type="{kind}" size="{size}" pos="{pos}" euler="{euler}" material="{m}" contype="0" conaffinity="0"/>
"#
        )
    };
    let (shape, geoms) = match rng.random_range(0..5) {
        0 => (
            "ball",
            geom("sphere", &format!("{:.3}", rng.random_range(0.07..0.16)), "0 0 0", "0 0 0"),
        ),
        1 => {
            let s: Vec<String> =
                (0..3).map(|_| format!("{:.3}", rng.random_range(0.05..0.2))).collect();
            ("box", geom("box", &s.join(" "), "0 0 0", "0 0 0"))
        }
        2 => (
            "bin",
            geom(
                "cylinder",
                &format!("{:.3} {:.3}", rng.random_range(0.08..0.16), rng.random_range(0.06..0.16)),
                "0 0 0",
                "0 0 0",
            ),
        ),
        3 => {
            let span = rng.random_range(0.12..0.25);
            let body = geom("ellipsoid", "0.11 0.045 0.04", "0 0 0", "0 0 0");
            let wings = [1.0, -1.0].map(|s| {
                geom(
                    "box",
                    &format!("0.06 {span:.3} 0.004"),
                    &format!("0 {:.3} 0.01", s * span),
                    &format!("{:.0} 0 0", s * 15.0),
                )
            });
            ("bird", body + &wings.concat())
        }
        _ => {
            let r = rng.random_range(0.12..0.2);
            let bars = ["45", "-45"]
                .map(|a| geom("box", &format!("{r:.3} 0.012 0.012"), "0 0 0", &format!("0 0 {a}")));
            let discs = (0..4).map(|k| {
                let a = (45.0 + 90.0 * k as f64).to_radians();
                geom(
                    "cylinder",
                    "0.1 0.005",
                    &format!("{:.3} {:.3} 0.02", r * a.cos(), r * a.sin()),
                    "0 0 0",
                )
            });
            ("strut", bars.concat() + &discs.collect::<String>())
        }
    };
    let xml = format!(
        "    <body name=\"{}\" mocap=\"true\" pos=\"0 0 -50\">\n{geoms}    </body>\n",
        crate::dataset::DISTRACTOR
    );
    (xml, shape)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn models() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/models")
    }

    #[test]
    fn a_seed_gives_the_same_scene_and_another_seed_another() {
        for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
            let a = generate(kind, 7, &models()).mjcf;
            assert_eq!(a, generate(kind, 7, &models()).mjcf);
            assert_ne!(a, generate(kind, 8, &models()).mjcf);
        }
    }

    #[test]
    fn every_generated_scene_loads_in_mujoco_with_the_vehicles() {
        let dir = std::env::temp_dir().join(format!("tandem-procedural-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for kind in [SceneKind::Indoor, SceneKind::Outdoor] {
            for seed in 0..12 {
                let file = dir.join(format!("{kind:?}-{seed}.xml"));
                std::fs::write(&file, generate(kind, seed, &models()).mjcf).unwrap();
                let w = crate::world::World::load(&file)
                    .unwrap_or_else(|e| panic!("{kind:?} {seed}: {e}"));
                assert!(w.floor_half_size().is_some(), "{kind:?} {seed}: no floor");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
