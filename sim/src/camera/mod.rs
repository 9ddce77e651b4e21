//! The Intel RealSense D435i: the colour stream rendered with wgpu, and depth aligned to it. The
//! depth is made as the camera makes it (`stereo`: the IR pair and the emitter's dots rendered
//! and matched, see `stereo`), or drawn from Intel's error model (`noise`, the default):
//! σ_z = z²·s/(f·B) (subpixel s = 0.08, baseline B = 50 mm, f the depth imager's focal length),
//! no data nearer than the minimum range or beyond the maximum, the left invalid band f·B/z pixels
//! wide (the region the right imager does not see; drawn in the aligned image's columns), and
//! dropouts at depth edges. Noise is seeded; z16 millimetres, 0 = no data.
pub mod blur;
mod matcher;
pub mod mesh;
pub mod render;
pub mod stereo;

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use tracker::detect::BBox;
use tracker::sensors::{CameraIntrinsics, ColorImage, DepthImage};

use crate::clock::ClockSpec;
use crate::error::Result;
use crate::world::World;
pub use blur::Motion;
pub use render::{Renderer, SceneState};
pub use stereo::{ActiveStereo, StereoOutput, StereoShot, StereoSpec};

/// How the depth image is made: the scenario's `camera.depth.model`.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum DepthKind {
    /// The IR pair rendered with the emitter's pattern and matched by SGM (`[camera.stereo]`).
    Stereo,
    /// The true depth with Intel's error model added (the keys below; the default until the
    /// tracker holds against the stereo depth everywhere, see docs/SENSORS.md).
    #[default]
    Noise,
    /// The true depth, exact (for error budgets).
    Ideal,
}

/// The D435i's depth error model: the scenario's `[camera.depth]` table. Defaults: Intel's figures.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct DepthModel {
    /// `noise` (default), `stereo` or `ideal`.
    pub model: DepthKind,
    /// s in σ_z = z²·s/(f·B): the stereo matcher's subpixel accuracy (default 0.08).
    pub subpixel: f64,
    /// B, the stereo baseline, m (default 0.05).
    pub baseline_m: f64,
    /// f, the depth imager's focal length, pixels (default 382.7).
    pub depth_focal_px: f64,
    /// No data nearer than this, m (default 0.3).
    pub min_range_m: f64,
    /// No data beyond this, m (default 10; at most 65, z16 millimetres).
    pub max_range_m: f64,
    /// A pixel is on a depth edge when a neighbour differs by more than this fraction of its depth
    /// (default 0.05).
    pub edge_jump: f64,
    /// Probability that an edge pixel has no data (default 0.5).
    pub edge_dropout: f64,
}

impl Default for DepthModel {
    fn default() -> Self {
        DepthModel {
            model: DepthKind::Noise,
            subpixel: 0.08,
            baseline_m: 0.05,
            depth_focal_px: 382.7,
            min_range_m: 0.3,
            max_range_m: 10.0,
            edge_jump: 0.05,
            edge_dropout: 0.5,
        }
    }
}

impl DepthModel {
    /// Depth RMS error at range z (Intel's formula).
    pub fn sigma_m(&self, z: f64) -> f64 {
        z * z * self.subpixel / (self.depth_focal_px * self.baseline_m)
    }

    /// Width in pixels of the left band without data for a surface at range z.
    pub fn invalid_band_px(&self, z: f64) -> f64 {
        self.depth_focal_px * self.baseline_m / z
    }

    /// True camera z as a depth image within the range limits, without error (`ideal`).
    pub fn exact(&self, z_true: &[f32]) -> Vec<u16> {
        z_true
            .iter()
            .map(|&z| z as f64)
            .map(|z| {
                if z > 0.0 && z >= self.min_range_m && z <= self.max_range_m {
                    (z * 1000.0).round().clamp(1.0, 65535.0) as u16
                } else {
                    0
                }
            })
            .collect()
    }

    /// Turns true camera z (m, 0 = nothing) into a D435i depth image (mm, 0 = no data). Rows are
    /// processed in parallel, each with its own noise stream seeded from `rng`, so the image
    /// does not depend on the thread count.
    pub fn apply(&self, z_true: &[f32], width: u32, height: u32, rng: &mut ChaCha8Rng) -> Vec<u16> {
        let (w, h) = (width as usize, height as usize);
        let frame_seed: u64 = rng.random();
        let mut out = vec![0u16; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
            let mut rng = ChaCha8Rng::seed_from_u64(
                frame_seed ^ (v as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            for (u, px) in row.iter_mut().enumerate() {
                let z = z_true[v * w + u] as f64;
                // Draw the noise for every pixel so the stream does not depend on the scene.
                let n: f64 = StandardNormal.sample(&mut rng);
                let drop = rng.random::<f64>() < self.edge_dropout;
                if z <= 0.0
                    || z < self.min_range_m
                    || z > self.max_range_m
                    || (u as f64) < self.invalid_band_px(z)
                {
                    continue;
                }
                let on_edge =
                    [(0isize, -1isize), (0, 1), (-1, 0), (1, 0)].iter().any(|(du, dv)| {
                        let (nu, nv) = (u as isize + du, v as isize + dv);
                        if nu < 0 || nv < 0 || nu >= w as isize || nv >= h as isize {
                            return false;
                        }
                        let zn = z_true[nv as usize * w + nu as usize] as f64;
                        zn <= 0.0 || (zn - z).abs() > self.edge_jump * z
                    });
                if on_edge && drop {
                    continue;
                }
                *px = ((z + self.sigma_m(z) * n) * 1000.0).round().clamp(1.0, 65535.0) as u16;
            }
        });
        out
    }
}

/// The D435i colour stream and its aligned depth: the scenario's `[camera]` table.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    /// `[camera.intrinsics]`: the colour camera's pinhole (default: the authors' 640×480).
    pub intrinsics: CameraIntrinsics,
    /// Frames a second (default 30).
    pub rate_hz: f64,
    /// `[camera.depth]`: how depth is made, and Intel's error model.
    pub depth: DepthModel,
    /// `[camera.stereo]`: the IR pair, the emitter and the matcher of the `stereo` depth.
    pub stereo: StereoSpec,
    /// `[camera.clock]`: the frames' stamps (default exact).
    pub clock: ClockSpec,
    /// The colour sensor's exposure, s: a moving drone (and a moving camera) blur over it
    /// (default 0: sharp; 0.01 is an indoor auto exposure).
    pub exposure_s: f64,
}

impl CameraSpec {
    /// The first value out of range, as (key within `[camera]`, what is expected).
    pub fn validate(&self) -> std::result::Result<(), (&'static str, String)> {
        let check = |ok: bool, key: &'static str, msg: &str| {
            if ok { Ok(()) } else { Err((key, msg.to_string())) }
        };
        let (k, d) = (&self.intrinsics, &self.depth);
        check((16..=4096).contains(&k.width), "intrinsics.width", "expected 16 to 4096 pixels")?;
        check((16..=4096).contains(&k.height), "intrinsics.height", "expected 16 to 4096 pixels")?;
        check(k.fx.is_finite() && k.fx > 0.0, "intrinsics.fx", "expected a positive focal length")?;
        check(k.fy.is_finite() && k.fy > 0.0, "intrinsics.fy", "expected a positive focal length")?;
        check(
            k.cx.is_finite() && k.cx >= 0.0 && k.cx < k.width as f64,
            "intrinsics.cx",
            "expected a column inside the image",
        )?;
        check(
            k.cy.is_finite() && k.cy >= 0.0 && k.cy < k.height as f64,
            "intrinsics.cy",
            "expected a row inside the image",
        )?;
        check(
            self.rate_hz.is_finite() && (1.0..=90.0).contains(&self.rate_hz),
            "rate_hz",
            "expected 1 to 90 Hz",
        )?;
        check(
            d.subpixel.is_finite() && d.subpixel >= 0.0,
            "depth.subpixel",
            "expected a non-negative number",
        )?;
        check(
            d.baseline_m.is_finite() && d.baseline_m > 0.0,
            "depth.baseline_m",
            "expected a positive length",
        )?;
        check(
            d.depth_focal_px.is_finite() && d.depth_focal_px > 0.0,
            "depth.depth_focal_px",
            "expected a positive focal length",
        )?;
        check(
            d.min_range_m.is_finite() && d.min_range_m >= 0.0,
            "depth.min_range_m",
            "expected a non-negative range",
        )?;
        check(
            d.max_range_m.is_finite() && d.max_range_m > d.min_range_m && d.max_range_m <= 65.0,
            "depth.max_range_m",
            "expected a range above min_range_m, at most 65 m (z16 mm)",
        )?;
        check(
            d.edge_jump.is_finite() && d.edge_jump > 0.0,
            "depth.edge_jump",
            "expected a positive fraction",
        )?;
        check(
            (0.0..=1.0).contains(&d.edge_dropout),
            "depth.edge_dropout",
            "expected a probability in [0, 1]",
        )?;
        self.stereo.validate()?;
        self.clock.validate()?;
        check(
            self.exposure_s.is_finite() && (0.0..=0.1).contains(&self.exposure_s),
            "exposure_s",
            "expected 0 to 0.1 s",
        )
    }
}

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec {
            intrinsics: CameraIntrinsics::D435I_640X480,
            rate_hz: 30.0,
            depth: DepthModel::default(),
            stereo: StereoSpec::default(),
            clock: ClockSpec::default(),
            exposure_s: 0.0,
        }
    }
}

/// One capture: the images the driver publishes, and the noiseless camera z (ground truth).
pub struct CameraFrame {
    pub color: ColorImage,
    pub depth: DepthImage,
    pub z_true_m: Vec<f32>,
}

/// A frame's depth, made now or, for stereo, when it is known where it will be read.
#[derive(Clone)]
pub enum PendingDepth {
    Ready(DepthImage),
    Stereo(Box<StereoShot>),
}

pub struct D435i {
    pub spec: CameraSpec,
    renderer: Renderer,
    stereo: ActiveStereo,
    rng: ChaCha8Rng,
}

impl D435i {
    pub fn new(world: &World, spec: CameraSpec, seed: u64) -> Result<D435i> {
        let ambient = world.custom_numeric("ir_ambient").unwrap_or(stereo::INDOOR_AMBIENT);
        let stereo =
            ActiveStereo::new(spec.stereo.clone(), spec.depth.clone(), spec.intrinsics, ambient);
        let renderer = Renderer::new(world, spec.intrinsics)?;
        Ok(D435i { spec, renderer, stereo, rng: ChaCha8Rng::seed_from_u64(seed) })
    }

    pub fn adapter(&self) -> &str {
        &self.renderer.adapter
    }

    /// Captures the world as it is now from the colour optical frame at `t_world_cam`, with the
    /// whole frame's depth.
    pub fn capture(
        &mut self,
        world: &World,
        stamp_s: f64,
        t_world_cam: &Isometry3<f64>,
    ) -> Result<CameraFrame> {
        let (color, z_true_m, pending) =
            self.capture_deferred(world, stamp_s, t_world_cam, None)?;
        let depth = self.resolve(pending, &self.full_frame())?;
        Ok(CameraFrame { color, depth, z_true_m })
    }

    /// Captures the colour image now (blurred over the exposure by `motion`, when given); the
    /// depth is made by `resolve` where it is needed.
    pub fn capture_deferred(
        &mut self,
        world: &World,
        stamp_s: f64,
        t_world_cam: &Isometry3<f64>,
        motion: Option<&Motion>,
    ) -> Result<(ColorImage, Vec<f32>, PendingDepth)> {
        // One scene state for the colour frame and, for stereo, the IR pair made later.
        let state = self.renderer.scene_state(world);
        let mut frame = self.renderer.render_state(&state, t_world_cam)?;
        if let (Some(m), true) = (motion, self.spec.exposure_s > 0.0) {
            blur::blur(
                &mut frame.rgb,
                &frame.z_m,
                &self.spec.intrinsics,
                t_world_cam,
                m,
                self.spec.exposure_s,
            );
        }
        let k = &self.spec.intrinsics;
        let image = |depth_mm| DepthImage { stamp_s, width: k.width, height: k.height, depth_mm };
        let pending = match self.spec.depth.model {
            DepthKind::Noise => PendingDepth::Ready(image(self.spec.depth.apply(
                &frame.z_m,
                k.width,
                k.height,
                &mut self.rng,
            ))),
            DepthKind::Ideal => PendingDepth::Ready(image(self.spec.depth.exact(&frame.z_m))),
            DepthKind::Stereo => {
                let gain = self.stereo.exposure(&frame.rgb, &frame.z_m);
                PendingDepth::Stereo(Box::new(StereoShot {
                    state,
                    t_world_color: *t_world_cam,
                    stamp_s,
                    seed: self.rng.random(),
                    gain,
                }))
            }
        };
        Ok((
            ColorImage { stamp_s, width: k.width, height: k.height, rgb: frame.rgb },
            frame.z_m,
            pending,
        ))
    }

    /// The colour image and camera z of the world now with its scene restyled by `style` first
    /// (a dataset's per-image materials and light), without blur or depth.
    pub fn capture_styled(
        &mut self,
        world: &World,
        t_world_cam: &Isometry3<f64>,
        style: impl FnOnce(&mut SceneState),
    ) -> Result<(Vec<u8>, Vec<f32>)> {
        let mut state = self.renderer.scene_state(world);
        style(&mut state);
        let frame = self.renderer.render_state(&state, t_world_cam)?;
        Ok((frame.rgb, frame.z_m))
    }

    /// The whole colour image as a region.
    pub fn full_frame(&self) -> BBox {
        let k = &self.spec.intrinsics;
        BBox { u0: 0.0, v0: 0.0, u1: k.width as f64 - 1.0, v1: k.height as f64 - 1.0 }
    }

    /// The depth image of a capture, valid at least within `region` of the colour image.
    pub fn resolve(&mut self, pending: PendingDepth, region: &BBox) -> Result<DepthImage> {
        match pending {
            PendingDepth::Ready(d) => Ok(d),
            PendingDepth::Stereo(shot) => {
                Ok(self.stereo.depth(&mut self.renderer, &shot, region)?.depth)
            }
        }
    }

    /// The stereo depth of the whole frame now, with the IR pair that made it.
    pub fn stereo_snapshot(
        &mut self,
        world: &World,
        stamp_s: f64,
        t_world_cam: &Isometry3<f64>,
    ) -> Result<StereoOutput> {
        let state = self.renderer.scene_state(world);
        let frame = self.renderer.render_state(&state, t_world_cam)?;
        let gain = self.stereo.exposure(&frame.rgb, &frame.z_m);
        let shot = StereoShot {
            state,
            t_world_color: *t_world_cam,
            stamp_s,
            seed: self.rng.random(),
            gain,
        };
        let full = self.full_frame();
        self.stereo.depth(&mut self.renderer, &shot, &full)
    }
}

/// A body's drawn geometry, tessellated once, to project its exact image box (the detector's
/// label) frame after frame.
pub struct BodyOutline {
    /// Each geom of the body with its mesh vertices in the geom's frame.
    parts: Vec<(usize, Vec<Vector3<f64>>)>,
}

impl BodyOutline {
    pub fn new(world: &World, body: usize) -> Self {
        let geoms = world.sensed_geoms().into_iter().filter(|&g| world.geom_body(g) == body);
        Self::of_geoms(world, geoms)
    }

    /// The outline of some geoms (a scene thing the oracle mistakes for a drone).
    pub fn of_geoms(world: &World, geoms: impl IntoIterator<Item = usize>) -> Self {
        let parts = geoms
            .into_iter()
            .filter_map(|g| {
                mesh::Mesh::of_geom(world.model(), g).map(|m| {
                    (
                        g,
                        m.vertices
                            .iter()
                            .map(|v| {
                                Vector3::new(v.pos[0] as f64, v.pos[1] as f64, v.pos[2] as f64)
                            })
                            .collect(),
                    )
                })
            })
            .collect();
        BodyOutline { parts }
    }

    /// The tight box around the body as drawn now, clipped to the image; None when no part of it
    /// is in front of the camera and inside the image.
    pub fn image_box(
        &self,
        world: &World,
        k: &CameraIntrinsics,
        t_world_cam: &Isometry3<f64>,
    ) -> Option<BBox> {
        let b = self.extent(world, k, t_world_cam)?;
        let (w, h) = (k.width as f64 - 1.0, k.height as f64 - 1.0);
        let b = BBox { u0: b.u0.max(0.0), v0: b.v0.max(0.0), u1: b.u1.min(w), v1: b.v1.min(h) };
        (b.u0 < b.u1 && b.v0 < b.v1).then_some(b)
    }

    /// The box around the body's projection, not clipped to the image; None when no part of it is
    /// in front of the camera.
    pub fn extent(
        &self,
        world: &World,
        k: &CameraIntrinsics,
        t_world_cam: &Isometry3<f64>,
    ) -> Option<BBox> {
        let cam_from_world = t_world_cam.inverse();
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for (g, vertices) in &self.parts {
            let (p, r) = world.geom_pose(*g);
            for v in vertices {
                if let Some(uv) = k.project(&(cam_from_world * Point3::from(p + r * v))) {
                    lo = [lo[0].min(uv.x), lo[1].min(uv.y)];
                    hi = [hi[0].max(uv.x), hi[1].max(uv.y)];
                }
            }
        }
        (lo[0] <= hi[0]).then_some(BBox { u0: lo[0], v0: lo[1], u1: hi[0], v1: hi[1] })
    }

    /// The box of the vertices nothing nearer hides, given the frame's true camera z per pixel
    /// (transparent parts such as the propeller discs do not write z, so they count as seen when
    /// what lies behind them is farther); None when every vertex is hidden or outside the image.
    pub fn visible_box(
        &self,
        world: &World,
        k: &CameraIntrinsics,
        t_world_cam: &Isometry3<f64>,
        z_true: &[f32],
    ) -> Option<BBox> {
        let cam_from_world = t_world_cam.inverse();
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        let mut seen = false;
        for (g, vertices) in &self.parts {
            let (p, r) = world.geom_pose(*g);
            for v in vertices {
                let pc = cam_from_world * Point3::from(p + r * v);
                let Some(uv) = k.project(&pc) else { continue };
                let (u, vv) = (uv.x.round(), uv.y.round());
                // Beyond the border nothing is known: the part there reaches the border.
                let outside = u < 0.0 || vv < 0.0 || u >= k.width as f64 || vv >= k.height as f64;
                let z = if outside {
                    0.0
                } else {
                    z_true[vv as usize * k.width as usize + u as usize] as f64
                };
                // 3 cm of slack: the vertex may sit on the surface that wrote the pixel.
                seen |= !outside && (z <= 0.0 || z >= pc.z - 0.03);
                if outside || z <= 0.0 || z >= pc.z - 0.03 {
                    lo = [lo[0].min(uv.x), lo[1].min(uv.y)];
                    hi = [hi[0].max(uv.x), hi[1].max(uv.y)];
                }
            }
        }
        if !seen {
            return None; // hidden, or only outside the image
        }
        let (w, h) = (k.width as f64 - 1.0, k.height as f64 - 1.0);
        let b = BBox { u0: lo[0].max(0.0), v0: lo[1].max(0.0), u1: hi[0].min(w), v1: hi[1].min(h) };
        (b.u0 < b.u1 && b.v0 < b.v1).then_some(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_noise_follows_intels_formula_and_the_band_its_width() {
        let m = DepthModel { model: DepthKind::Noise, edge_dropout: 0.0, ..Default::default() };
        assert!((m.sigma_m(1.0) - 0.00418).abs() < 1e-4 && (m.sigma_m(4.0) - 0.0669).abs() < 1e-3);
        let (w, h) = (640, 480);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for z in [1.0f32, 2.0, 4.0] {
            let out = m.apply(&vec![z; w * h], w as u32, h as u32, &mut rng);
            let band = m.invalid_band_px(z as f64).ceil() as usize;
            assert!(
                (0..h).all(|v| out[v * w + band - 1] == 0 && out[v * w + band] > 0),
                "band at {z} m"
            );
        }
        let near = m.apply(&vec![0.2; w * h], w as u32, h as u32, &mut rng);
        let far = m.apply(&vec![12.0; w * h], w as u32, h as u32, &mut rng);
        assert!(near.iter().chain(&far).all(|&d| d == 0), "out of range gives no data");
    }
}
