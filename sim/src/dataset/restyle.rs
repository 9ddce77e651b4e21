//! A new look for each image of a dataset (domain randomisation, as synthetic-only drone detectors
//! do to carry to real images): the scene's materials tinted, the lights' colour and strength, the
//! drone in the colours an F330 comes in; after the render, a white balance, an exposure, sensor
//! noise and, now and then, motion blur. Every draw is from the image's own seed, so a dataset is
//! the same for the same seed.
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::camera::SceneState;
use crate::hash::{gaussian, mix, unit};

/// The colours an F330's parts come in: black, white, red, orange, grey, blue.
const F330_COLOURS: [[f32; 3]; 6] = [
    [0.06, 0.06, 0.06],
    [0.88, 0.88, 0.86],
    [0.78, 0.10, 0.08],
    [0.95, 0.45, 0.05],
    [0.45, 0.45, 0.47],
    [0.10, 0.20, 0.60],
];

pub struct Restyle {
    seed: u64,
    /// Whether the scene's materials, and the drone's colours, are restyled in this image.
    materials: bool,
    drone: bool,
    /// A tint over the whole scene and each light's gain.
    tint: [f32; 3],
    lights: [[f32; 3]; 4],
    /// After the render: the channels' gains (white balance times exposure), the noise's 1σ in
    /// grey levels, and a blur's extent in pixels (dx, dy), if any.
    gains: [f64; 3],
    noise_dn: f64,
    blur_px: Option<(f64, f64)>,
}

impl Restyle {
    /// A look drawn from `rng`; with `full` false, only the exposure (a gain in `exposure`).
    pub fn draw(rng: &mut ChaCha8Rng, exposure: (f64, f64), full: bool) -> Restyle {
        let gain = rng.random_range(exposure.0..exposure.1);
        if !full {
            return Restyle {
                seed: 0,
                materials: false,
                drone: false,
                tint: [1.0; 3],
                lights: [[1.0; 3]; 4],
                gains: [gain; 3],
                noise_dn: 0.0,
                blur_px: None,
            };
        }
        let mut around = |spread: f32| 1.0 + rng.random_range(-spread..spread);
        let tint = [around(0.12), around(0.12), around(0.12)];
        let lights = std::array::from_fn(|_| {
            let g: f32 = rng.random_range(0.5..1.5);
            [g * rng.random_range(0.85..1.15), g, g * rng.random_range(0.8..1.15)]
        });
        let gains = std::array::from_fn(|_| gain * rng.random_range(0.88..1.12));
        let blur = rng.random::<f64>() < 0.25;
        let (len, angle) =
            (rng.random_range(2.0..7.0), rng.random_range(0.0..std::f64::consts::PI));
        Restyle {
            seed: rng.random(),
            materials: rng.random::<f64>() < 0.7,
            drone: rng.random::<f64>() < 0.5,
            tint,
            lights,
            gains,
            noise_dn: rng.random_range(0.0..5.0),
            blur_px: blur.then(|| (len * angle.cos(), len * angle.sin())),
        }
    }

    /// The scene before it is drawn: each geom tinted (its own gains about the scene's tint), the
    /// drone's (`is_drone`) coloured as an F330's part, the lights scaled.
    pub fn scene(&self, state: &mut SceneState, is_drone: impl Fn(usize) -> bool) {
        let r = |g: usize, k: u64| unit(mix(self.seed ^ mix((g as u64) << 4 | k))) as f32;
        for (g, c) in state.colors_mut() {
            if is_drone(g) {
                if self.drone {
                    let p = F330_COLOURS
                        [(r(g, 7) * F330_COLOURS.len() as f32) as usize % F330_COLOURS.len()];
                    c[..3].copy_from_slice(&p);
                }
            } else if self.materials {
                for (k, ck) in c.iter_mut().take(3).enumerate() {
                    *ck = (*ck * self.tint[k] * (0.6 + 0.8 * r(g, k as u64))).min(1.0);
                }
            }
        }
        state.scale_lights(|i| self.lights[i % 4]);
    }

    /// The rendered RGB (`w` × `h`) as the camera's sensor gives it.
    pub fn image(&self, rgb: &mut [u8], w: usize, h: usize) {
        if let Some((dx, dy)) = self.blur_px {
            let src = rgb.to_vec();
            let taps = 5;
            for y in 0..h {
                for x in 0..w {
                    for c in 0..3 {
                        let mut sum = 0u32;
                        for t in 0..taps {
                            let f = t as f64 / (taps - 1) as f64 - 0.5;
                            let sx =
                                (x as f64 + f * dx).round().clamp(0.0, w as f64 - 1.0) as usize;
                            let sy =
                                (y as f64 + f * dy).round().clamp(0.0, h as f64 - 1.0) as usize;
                            sum += src[(sy * w + sx) * 3 + c] as u32;
                        }
                        rgb[(y * w + x) * 3 + c] = (sum / taps as u32) as u8;
                    }
                }
            }
        }
        for (i, v) in rgb.iter_mut().enumerate() {
            let noise = if self.noise_dn > 0.0 {
                self.noise_dn * gaussian(self.seed ^ 0x0015E, i as u64)
            } else {
                0.0
            };
            *v = (*v as f64 * self.gains[i % 3] + noise).round().clamp(0.0, 255.0) as u8;
        }
    }
}
