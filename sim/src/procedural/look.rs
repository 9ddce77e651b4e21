//! How a generated scene looks: its materials (colour, texture, scale, specularity, near-infrared
//! reflectivity), its light for the hour (the sun's elevation, colour temperature and intensity,
//! the sky, lamps indoors) and the ambient near-infrared light the IR camera sees.
use std::fmt::Write as _;

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::SceneKind;

/// The hour a scene is lit for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Daylight {
    Dawn,
    Morning,
    Noon,
    Afternoon,
    Dusk,
}

impl Daylight {
    /// The sun's elevation, degrees, and its colour (a low sun is warm and dim).
    fn sun(self) -> (f64, [f64; 3]) {
        match self {
            Daylight::Dawn => (6.0, [1.0, 0.62, 0.40]),
            Daylight::Morning => (30.0, [1.0, 0.88, 0.74]),
            Daylight::Noon => (70.0, [1.0, 0.98, 0.94]),
            Daylight::Afternoon => (40.0, [1.0, 0.93, 0.82]),
            Daylight::Dusk => (4.0, [0.95, 0.52, 0.36]),
        }
    }
}

pub(crate) struct Look {
    kind: SceneKind,
    hour: Daylight,
    /// Sun intensity, headlight ambient, lamps (positions, colour).
    sun_gain: f64,
    azimuth_deg: f64,
    ambient: f64,
    pub(crate) lamps: Vec<([f64; 3], [f64; 3])>,
    assets: String,
    reflectivity: Vec<(String, f64)>,
    materials: usize,
}

impl Look {
    pub(crate) fn new(kind: SceneKind, rng: &mut ChaCha8Rng) -> Look {
        let hours = [
            Daylight::Dawn,
            Daylight::Morning,
            Daylight::Noon,
            Daylight::Afternoon,
            Daylight::Dusk,
        ];
        let hour = hours[rng.random_range(0..hours.len())];
        let (elevation, _) = hour.sun();
        let mut look = Look {
            kind,
            hour,
            sun_gain: rng.random_range(0.6..1.1) * (0.35 + 0.65 * (elevation / 70.0).min(1.0)),
            azimuth_deg: rng.random_range(0.0..360.0),
            ambient: rng.random_range(0.15..0.45),
            lamps: Vec::new(),
            assets: String::new(),
            reflectivity: Vec::new(),
            materials: 0,
        };
        look.sky(rng);
        look
    }

    pub(crate) fn hour(&self) -> String {
        format!("{:?}", self.hour).to_lowercase()
    }

    fn sky(&mut self, rng: &mut ChaCha8Rng) {
        let (zenith, horizon) = match self.hour {
            Daylight::Dawn | Daylight::Dusk => ([0.18, 0.24, 0.45], [0.95, 0.62, 0.42]),
            Daylight::Noon => ([0.32, 0.55, 0.90], [0.82, 0.90, 1.0]),
            _ => ([0.40, 0.60, 0.88], [0.90, 0.92, 0.96]),
        };
        let j = |c: [f64; 3], rng: &mut ChaCha8Rng| {
            c.map(|v: f64| (v * rng.random_range(0.85..1.1)).min(1.0))
        };
        let (z, h) = (j(zenith, rng), j(horizon, rng));
        let _ = writeln!(
            self.assets,
            r#"    <texture name="sky" type="skybox" builtin="gradient" rgb1="{}" rgb2="{}" width="256" height="256"/>"#,
            rgb(z),
            rgb(h)
        );
    }

    /// A new material of a random look drawn around `base` (an RGB the part's kind suggests):
    /// flat, checker, gradient or noise, at a random scale; its name.
    pub(crate) fn material(&mut self, rng: &mut ChaCha8Rng, base: [f64; 3], spread: f64) -> String {
        self.materials += 1;
        let name = format!("m{}", self.materials);
        let c = base.map(|v| (v + rng.random_range(-spread..spread)).clamp(0.02, 0.98));
        let d = c.map(|v| (v * rng.random_range(0.6..0.95)).clamp(0.01, 0.98));
        let pattern = rng.random_range(0..4);
        let repeat = rng.random_range(1.0..12.0);
        let (specular, shininess) = (rng.random_range(0.0..0.8), rng.random_range(0.05..0.9));
        let texture = match pattern {
            0 => None,
            1 => Some(format!(r#"builtin="checker" rgb1="{}" rgb2="{}""#, rgb(c), rgb(d))),
            2 => Some(format!(r#"builtin="gradient" rgb1="{}" rgb2="{}""#, rgb(c), rgb(d))),
            _ => Some(format!(
                r#"builtin="flat" rgb1="{}" mark="random" random="{:.2}" markrgb="{}""#,
                rgb(c),
                rng.random_range(0.05..0.4),
                rgb(d)
            )),
        };
        match texture {
            Some(t) => {
                let _ = writeln!(
                    self.assets,
                    r#"    <texture name="{name}" type="2d" {t} width="128" height="128"/>"#
                );
                let _ = writeln!(
                    self.assets,
                    r#"    <material name="{name}" texture="{name}" texrepeat="{repeat:.1} {repeat:.1}" specular="{specular:.2}" shininess="{shininess:.2}"/>"#
                );
            }
            None => {
                let _ = writeln!(
                    self.assets,
                    r#"    <material name="{name}" rgba="{} 1" specular="{specular:.2}" shininess="{shininess:.2}"/>"#,
                    rgb(c)
                );
            }
        }
        // Near-infrared reflectivity: loosely the visible brightness, with the spread real
        // materials have (foliage and paint bright in NIR, some dark plastics dark).
        let grey = (c[0] + c[1] + c[2]) / 3.0;
        self.reflectivity
            .push((name.clone(), (grey * rng.random_range(0.5..1.6)).clamp(0.03, 0.95)));
        name
    }

    pub(crate) fn headlight(&self) -> String {
        let a = self.ambient;
        format!(r#"    <headlight ambient="{a:.2} {a:.2} {a:.2}" diffuse="0.3 0.3 0.3"/>"#)
    }

    pub(crate) fn assets(&self) -> &str {
        &self.assets
    }

    /// The ambient near-infrared light (in units of the emitter's dots at 1 m: a lit room about
    /// 0.02, daylight 1–3) and each material's reflectivity.
    pub(crate) fn numerics(&self) -> String {
        let ir = match self.kind {
            SceneKind::Indoor => 0.01 + 0.04 * self.ambient,
            SceneKind::Outdoor => 3.0 * self.sun_gain,
        };
        let mut s = format!("    <numeric name=\"ir_ambient\" data=\"{ir:.3}\"/>\n");
        for (m, r) in &self.reflectivity {
            let _ = writeln!(s, "    <numeric name=\"reflectivity:{m}\" data=\"{r:.3}\"/>");
        }
        s
    }

    pub(crate) fn lights(&self) -> String {
        let (elevation, colour) = self.hour.sun();
        let (el, az) = (elevation.to_radians(), self.azimuth_deg.to_radians());
        let dir = [-el.cos() * az.cos(), -el.cos() * az.sin(), -el.sin().max(0.15)];
        let gain = match self.kind {
            SceneKind::Indoor => 0.5 * self.sun_gain,
            SceneKind::Outdoor => self.sun_gain,
        };
        let mut s = format!(
            r#"    <light name="sun" directional="true" pos="0 0 50" dir="{:.3} {:.3} {:.3}" diffuse="{}" specular="0.3 0.3 0.3" castshadow="false"/>
"#,
            dir[0],
            dir[1],
            dir[2],
            rgb(colour.map(|c| c * gain))
        );
        for (i, (p, c)) in self.lamps.iter().enumerate() {
            let _ = writeln!(
                s,
                r#"    <light name="lamp_{i}" pos="{:.2} {:.2} {:.2}" dir="0 0 -1" diffuse="{}" attenuation="1 0.1 0.02" castshadow="false"/>"#,
                p[0],
                p[1],
                p[2],
                rgb(*c)
            );
        }
        s
    }
}

pub(crate) fn rgb(c: [f64; 3]) -> String {
    format!("{:.3} {:.3} {:.3}", c[0], c[1], c[2])
}
