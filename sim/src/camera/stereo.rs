//! The D435i's depth as the camera makes it: two IR imagers 50 mm apart see the scene lit by its
//! own light and by the emitter's dot pattern; semi-global matching on their census transforms
//! gives a disparity per left pixel, which is checked (left–right, uniqueness, texture, speckles),
//! turned into depth and aligned to the colour image. Where the emitter is weak (far, dark
//! surfaces, sunlight) and the scene has no texture of its own, there is no depth; thin parts
//! narrower than the matching window vanish; foreground edges grow by about half the window.
//!
//! Only the pixels asked for are computed: the window of the IR pair that can see a colour-image
//! region (the ROI in the loop, the whole frame for snapshots and recordings).
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use tracker::detect::BBox;
use tracker::sensors::{CameraIntrinsics, DepthImage};

use super::DepthModel;
use super::matcher::sgm;
use super::render::{IrFrame, Renderer, SceneState};
use crate::error::Result;
use crate::hash::{gaussian, mix, unit};

/// The ambient NIR light of a scene without an `ir_ambient` numeric: a lit room, in units of the
/// emitter's dot irradiance at 1 m.
pub const INDOOR_AMBIENT: f64 = 0.02;

/// The pattern's mean over the field (`dots` averaged), for the exposure estimate.
const MEAN_DOT: f64 = 0.16;

/// Pixels computed around the requested region so that SGM's paths have run in before it.
const RUN_IN: i64 = 12;

/// The active-stereo camera: the scenario's `[camera.stereo]`. Defaults: the D435i's geometry and
/// settings in the spirit of the RealSense D4 defaults (see docs/SENSORS.md).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct StereoSpec {
    /// IR imager width, pixels (default 640; focal length `depth.depth_focal_px`, centred).
    pub ir_width: u32,
    /// IR imager height, pixels (default 480).
    pub ir_height: u32,
    /// The left imager (the depth origin) in the colour optical frame, m (default [-0.015, 0, 0]).
    pub left_imager_m: [f64; 3],
    /// The emitter in the left imager's frame, m (default [0.025, 0, 0]: between the imagers).
    pub emitter_m: [f64; 3],
    /// The emitter's dot irradiance at 1 m, in units of the scene's ambient light (default 1).
    pub emitter_power: f64,
    /// Mean spacing of the dots, pixels of the imager (default 4).
    pub dot_pitch_px: f64,
    /// A dot's Gaussian radius, pixels (default 1).
    pub dot_sigma_px: f64,
    /// Read noise, 1σ in grey levels of the 8-bit IR image (default 4).
    pub read_noise_dn: f64,
    /// Shot noise variance per grey level (default 0.5: 8 levels 1σ at mid grey).
    pub shot_noise: f64,
    /// Disparities searched, pixels (default 64: down to 0.3 m at 640×480).
    pub disparities: u32,
    /// SGM penalty for a disparity step of one pixel (census bits; default 8).
    pub p1: u32,
    /// SGM penalty for a larger step (default 96).
    pub p2: u32,
    /// The best cost must beat the next best outside ±1 px by this fraction (default 0.1).
    pub uniqueness: f64,
    /// No match where the window's grey levels vary by less than this, 1σ (default 2).
    pub texture_threshold_dn: f64,
    /// Left and right disparities must agree within this, pixels (default 1).
    pub lr_max_diff_px: f64,
    /// Regions of consistent disparity smaller than this are removed, pixels (default 20).
    pub speckle_px: u32,
}

impl Default for StereoSpec {
    fn default() -> Self {
        StereoSpec {
            ir_width: 640,
            ir_height: 480,
            left_imager_m: [-0.015, 0.0, 0.0],
            emitter_m: [0.025, 0.0, 0.0],
            emitter_power: 1.0,
            dot_pitch_px: 4.0,
            dot_sigma_px: 1.0,
            read_noise_dn: 4.0,
            shot_noise: 0.5,
            disparities: 64,
            p1: 8,
            p2: 96,
            uniqueness: 0.1,
            texture_threshold_dn: 2.0,
            lr_max_diff_px: 1.0,
            speckle_px: 20,
        }
    }
}

impl StereoSpec {
    /// The first value out of range, as (key within `[camera.stereo]`, what is expected).
    pub fn validate(&self) -> std::result::Result<(), (&'static str, String)> {
        let check = |ok: bool, key: &'static str, msg: &str| {
            if ok { Ok(()) } else { Err((key, msg.to_string())) }
        };
        let fin = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        check(
            (16..=4096).contains(&self.ir_width),
            "stereo.ir_width",
            "expected 16 to 4096 pixels",
        )?;
        check(
            (16..=4096).contains(&self.ir_height),
            "stereo.ir_height",
            "expected 16 to 4096 pixels",
        )?;
        check(fin(&self.left_imager_m), "stereo.left_imager_m", "expected three finite numbers")?;
        check(fin(&self.emitter_m), "stereo.emitter_m", "expected three finite numbers")?;
        check(
            self.emitter_power.is_finite() && self.emitter_power >= 0.0,
            "stereo.emitter_power",
            "expected a non-negative number (0: emitter off)",
        )?;
        check(
            self.dot_pitch_px.is_finite() && self.dot_pitch_px >= 1.0,
            "stereo.dot_pitch_px",
            "expected at least 1 pixel",
        )?;
        check(
            self.dot_sigma_px.is_finite()
                && self.dot_sigma_px > 0.0
                && self.dot_sigma_px <= self.dot_pitch_px,
            "stereo.dot_sigma_px",
            "expected a positive radius no larger than dot_pitch_px",
        )?;
        check(
            self.read_noise_dn.is_finite() && self.read_noise_dn >= 0.0,
            "stereo.read_noise_dn",
            "expected a non-negative number",
        )?;
        check(
            self.shot_noise.is_finite() && self.shot_noise >= 0.0,
            "stereo.shot_noise",
            "expected a non-negative number",
        )?;
        check((2..=256).contains(&self.disparities), "stereo.disparities", "expected 2 to 256")?;
        check(self.p1 <= self.p2 && self.p2 <= 1000, "stereo.p1", "expected p1 <= p2 <= 1000")?;
        check(
            (0.0..1.0).contains(&self.uniqueness),
            "stereo.uniqueness",
            "expected a fraction in [0, 1)",
        )?;
        check(
            self.texture_threshold_dn.is_finite() && self.texture_threshold_dn >= 0.0,
            "stereo.texture_threshold_dn",
            "expected a non-negative number",
        )?;
        check(
            self.lr_max_diff_px.is_finite() && self.lr_max_diff_px >= 0.0,
            "stereo.lr_max_diff_px",
            "expected a non-negative number",
        )?;
        check(self.speckle_px <= 100_000, "stereo.speckle_px", "expected at most 100000")
    }

    /// The full left (and right) imager's pinhole.
    pub fn ir_intrinsics(&self, depth: &DepthModel) -> CameraIntrinsics {
        let f = depth.depth_focal_px;
        CameraIntrinsics {
            width: self.ir_width,
            height: self.ir_height,
            fx: f,
            fy: f,
            cx: (self.ir_width as f64 - 1.0) / 2.0,
            cy: (self.ir_height as f64 - 1.0) / 2.0,
        }
    }
}

/// A rectangle of an image's pixels, [u0, u1) × [v0, v1).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Window {
    u0: i64,
    v0: i64,
    u1: i64,
    v1: i64,
}

impl Window {
    fn width(&self) -> usize {
        (self.u1 - self.u0).max(0) as usize
    }
    fn height(&self) -> usize {
        (self.v1 - self.v0).max(0) as usize
    }
    /// The pinhole of this window of an imager `k`.
    fn intrinsics(&self, k: &CameraIntrinsics) -> CameraIntrinsics {
        CameraIntrinsics {
            width: self.width() as u32,
            height: self.height() as u32,
            fx: k.fx,
            fy: k.fy,
            cx: k.cx - self.u0 as f64,
            cy: k.cy - self.v0 as f64,
        }
    }
}

/// The emitter's pattern at the direction (a, b) = (x/z, y/z) of its frame, in [0, 1]: one dot
/// per cell of a `pitch` grid (in pixels of focal length `f`), jittered and of varied brightness.
fn dots(a: f64, b: f64, f: f64, spec: &StereoSpec) -> f64 {
    let (x, y) = (a * f / spec.dot_pitch_px, b * f / spec.dot_pitch_px);
    let (ci, cj) = (x.floor() as i64, y.floor() as i64);
    let s2 = 2.0 * (spec.dot_sigma_px / spec.dot_pitch_px).powi(2);
    let mut sum = 0.0;
    for j in cj - 1..=cj + 1 {
        for i in ci - 1..=ci + 1 {
            let h = mix((i as u64).wrapping_mul(0x1_0000_0001)
                ^ (j as u64).wrapping_mul(0x2545_F491_4F6C_DD1D));
            let (dx, dy) =
                (i as f64 + 0.15 + 0.7 * unit(h) - x, j as f64 + 0.15 + 0.7 * unit(mix(h)) - y);
            sum += (0.5 + 0.5 * unit(mix(h ^ 1))) * (-(dx * dx + dy * dy) / s2).exp();
        }
    }
    sum.min(1.0)
}

/// The active-stereo depth of one frame: the scene as it was, and where the colour camera was.
#[derive(Clone)]
pub struct StereoShot {
    pub state: SceneState,
    pub t_world_color: Isometry3<f64>,
    pub stamp_s: f64,
    /// Keys the frame's sensor noise.
    pub seed: u64,
    /// Grey levels per unit of NIR radiance: the IR auto exposure of this frame.
    pub gain: f64,
}

/// The IR pair, the matcher and the alignment to colour.
pub struct ActiveStereo {
    pub spec: StereoSpec,
    depth: DepthModel,
    color: CameraIntrinsics,
    /// The scene's ambient NIR light relative to the emitter's dots at 1 m (MJCF numeric `ir_ambient`).
    ambient: f64,
}

/// What one call computed, for inspection (`snapshot` writes the IR pair).
pub struct StereoOutput {
    pub depth: DepthImage,
    /// The left and right IR windows (grey levels) and their size and origin in the imager.
    pub ir_left: Vec<f32>,
    pub ir_right: Vec<f32>,
    pub left_window: (u32, u32, u32, u32),
    pub right_window: (u32, u32, u32, u32),
}

impl ActiveStereo {
    pub fn new(
        spec: StereoSpec,
        depth: DepthModel,
        color: CameraIntrinsics,
        ambient: f64,
    ) -> ActiveStereo {
        ActiveStereo { spec, depth, color, ambient }
    }

    /// Auto exposure from the whole view, estimated from the colour frame (grey level as albedo,
    /// camera z as range): the mean IR level lands at a quarter of full scale, which leaves the
    /// dots head room. So in sunlight the dots fade into the ambient light, and up close the
    /// exposure drops.
    pub fn exposure(&self, rgb: &[u8], z_m: &[f32]) -> f64 {
        let (mut sum, mut n) = (0.0, 0usize);
        for (i, &z) in z_m.iter().enumerate().step_by(7) {
            let p = &rgb[i * 3..i * 3 + 3];
            let grey = (0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64) / 255.0;
            let dots = if z > 0.0 {
                grey * self.spec.emitter_power * MEAN_DOT / (z as f64).max(0.1).powi(2)
            } else {
                0.0
            };
            sum += self.ambient * grey + dots;
            n += 1;
        }
        0.15 * 255.0 / (sum / n.max(1) as f64).max(1e-3)
    }

    /// Left imager in the colour optical frame.
    fn t_color_left(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.spec.left_imager_m)),
            Default::default(),
        )
    }

    /// The left window that sees `region` of the colour image at any range, with SGM's run-in.
    fn left_window(&self, region: &BBox, k_ir: &CameraIntrinsics) -> Window {
        let left_from_color = self.t_color_left().inverse();
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for (u, v) in [
            (region.u0, region.v0),
            (region.u1, region.v0),
            (region.u0, region.v1),
            (region.u1, region.v1),
        ] {
            for z in [self.depth.min_range_m.max(0.1), self.depth.max_range_m] {
                let p = Point3::new(
                    (u - self.color.cx) / self.color.fx * z,
                    (v - self.color.cy) / self.color.fy * z,
                    z,
                );
                if let Some(uv) = k_ir.project(&(left_from_color * p)) {
                    lo = [lo[0].min(uv.x), lo[1].min(uv.y)];
                    hi = [hi[0].max(uv.x), hi[1].max(uv.y)];
                }
            }
        }
        Window {
            u0: (lo[0].floor() as i64 - RUN_IN).max(0),
            v0: (lo[1].floor() as i64 - RUN_IN).max(0),
            u1: (hi[0].ceil() as i64 + 1 + RUN_IN).min(k_ir.width as i64),
            v1: (hi[1].ceil() as i64 + 1 + RUN_IN).min(k_ir.height as i64),
        }
    }

    /// One IR image (grey levels, 8-bit) of a window from what the renderer saw and the emitter.
    /// `imager` is this imager's origin in the left imager's frame; `view` and `seed` key its noise.
    fn ir_image(
        &self,
        frame: &IrFrame,
        win: &Window,
        k: &CameraIntrinsics,
        imager: &Vector3<f64>,
        shot: &StereoShot,
        view: u64,
    ) -> Vec<f32> {
        let (spec, ambient) = (&self.spec, self.ambient);
        let (gain, seed) = (shot.gain, shot.seed);
        let emitter = Vector3::from(spec.emitter_m);
        let (w, h) = (win.width(), win.height());
        let mut out = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let px = &frame.rgba[i * 4..i * 4 + 4];
                let z = frame.z_m[i] as f64;
                let radiance = if z <= 0.0 {
                    ambient * (0.299 * px[0] as f64 + 0.587 * px[1] as f64 + 0.114 * px[2] as f64)
                        / 255.0
                } else {
                    let (lit, albedo, facing) =
                        (px[0] as f64 / 255.0, px[1] as f64 / 255.0, px[2] as f64 / 255.0);
                    let p =
                        Vector3::new((x as f64 - k.cx) / k.fx * z, (y as f64 - k.cy) / k.fy * z, z)
                            + imager
                            - emitter;
                    let pattern =
                        if p.z > 0.0 { dots(p.x / p.z, p.y / p.z, k.fx, spec) } else { 0.0 };
                    ambient * lit
                        + albedo * facing * spec.emitter_power * pattern / p.norm_squared()
                };
                let dn = gain * radiance;
                // Keyed by the pixel's place in the imager, not in the window.
                let (au, av) = ((x as i64 + win.u0) as u64, (y as i64 + win.v0) as u64);
                let n = gaussian(seed ^ mix(view), au | (av << 32));
                let sigma = (spec.read_noise_dn.powi(2) + spec.shot_noise * dn).sqrt();
                out[i] = (dn + sigma * n).round().clamp(0.0, 255.0) as f32;
            }
        }
        out
    }

    /// Depth aligned to colour for the colour-image `region` of `shot` (zero elsewhere).
    pub fn depth(
        &self,
        renderer: &mut Renderer,
        shot: &StereoShot,
        region: &BBox,
    ) -> Result<StereoOutput> {
        let k_ir = self.spec.ir_intrinsics(&self.depth);
        let lw = self.left_window(region, &k_ir);
        let nd = self.spec.disparities as i64;
        let rw = Window { u0: (lw.u0 - nd + 1).max(0), ..lw };
        let (w, h) = (lw.width(), lw.height());
        let mut out = DepthImage {
            stamp_s: shot.stamp_s,
            width: self.color.width,
            height: self.color.height,
            depth_mm: vec![0; (self.color.width * self.color.height) as usize],
        };
        let window = |w: &Window| (w.u0 as u32, w.v0 as u32, w.width() as u32, w.height() as u32);
        if w == 0 || h == 0 {
            return Ok(StereoOutput {
                depth: out,
                ir_left: vec![],
                ir_right: vec![],
                left_window: window(&lw),
                right_window: window(&rw),
            });
        }
        let t_world_left = shot.t_world_color * self.t_color_left();
        let baseline = Vector3::new(self.depth.baseline_m, 0.0, 0.0);
        let t_world_right = t_world_left * Translation3::from(baseline);
        let (kl, kr) = (lw.intrinsics(&k_ir), rw.intrinsics(&k_ir));
        // Both imagers in one pass: on a CPU rasteriser a pass has a fixed cost.
        let frames = renderer.render_ir(&shot.state, &[(t_world_left, kl), (t_world_right, kr)])?;
        let left = self.ir_image(&frames[0], &lw, &kl, &Vector3::zeros(), shot, 0);
        let right = self.ir_image(&frames[1], &rw, &kr, &baseline, shot, 1);
        let disp = sgm(&left, &right, w, rw.width(), h, (lw.u0 - rw.u0) as usize, &self.spec);
        // Align to colour: each depth pixel's footprint, projected, is filled nearest-first.
        let fb = k_ir.fx * self.depth.baseline_m;
        let color_from_left = self.t_color_left();
        let (cw, ch) = (self.color.width as i64, self.color.height as i64);
        for y in 0..h {
            for x in 0..w {
                let d = disp[y * w + x] as f64;
                if d.is_nan() || d <= 0.0 {
                    continue;
                }
                let z = fb / d;
                if z < self.depth.min_range_m || z > self.depth.max_range_m {
                    continue;
                }
                let (u, v) = ((x as i64 + lw.u0) as f64, (y as i64 + lw.v0) as f64);
                let corner = |du: f64, dv: f64| {
                    let p = Point3::new(
                        (u + du - k_ir.cx) / k_ir.fx * z,
                        (v + dv - k_ir.cy) / k_ir.fy * z,
                        z,
                    );
                    self.color.project(&(color_from_left * p))
                };
                let (Some(a), Some(b)) = (corner(-0.5, -0.5), corner(0.5, 0.5)) else { continue };
                let z_color = (color_from_left
                    * Point3::new((u - k_ir.cx) / k_ir.fx * z, (v - k_ir.cy) / k_ir.fy * z, z))
                .z;
                let mm = (z_color * 1000.0).round().clamp(1.0, 65535.0) as u16;
                for cv in (a.y.round() as i64).max(0)
                    ..=(b.y.round() as i64 - 1).max(a.y.round() as i64).min(ch - 1)
                {
                    for cu in (a.x.round() as i64).max(0)
                        ..=(b.x.round() as i64 - 1).max(a.x.round() as i64).min(cw - 1)
                    {
                        let px = &mut out.depth_mm[(cv * cw + cu) as usize];
                        if *px == 0 || mm < *px {
                            *px = mm;
                        }
                    }
                }
            }
        }
        Ok(StereoOutput {
            depth: out,
            ir_left: left,
            ir_right: right,
            left_window: window(&lw),
            right_window: window(&rw),
        })
    }
}
