//! Headless wgpu rendering of the MuJoCo scene from a pinhole camera: colour and camera-z images
//! read back to the CPU. Works on Mesa's lavapipe (Vulkan on the CPU); a GPU is used when
//! present; `WGPU_BACKEND` and `WGPU_ADAPTER_NAME` are respected.
use bytemuck::{Pod, Zeroable};
use nalgebra::{Isometry3, Matrix4};
use tracker::sensors::CameraIntrinsics;

mod pipelines;
mod scene;
mod targets;

use pipelines::{Layouts, Pipelines};
use scene::{Draw, Geometry, sky_colors};
use targets::Targets;

use crate::error::{Error, Result};
use crate::world::World;

const NEAR_M: f32 = 0.05;
/// Views drawn in one pass at most (the IR pair), and the stride of their camera slots (wgpu's
/// storage offset alignment is at most 256 bytes).
const MAX_VIEWS: usize = 2;
const CAMERA_SLOT: u64 = 512;
const FAR_M: f32 = 500.0;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Default)]
struct LightGpu {
    dir: [f32; 4],
    diffuse: [f32; 4],
    specular: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(super) struct CameraGpu {
    world_to_cam: [[f32; 4]; 4],
    cam_to_world: [[f32; 4]; 4],
    intrinsics: [f32; 4],
    viewport: [f32; 4],
    /// The view's left column in the targets (views of one pass sit side by side).
    origin: [f32; 4],
    ambient: [f32; 4],
    sky_top: [f32; 4],
    sky_bottom: [f32; 4],
    lights: [LightGpu; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GeomGpu {
    model: [[f32; 4]; 4],
    color: [f32; 4],
    material: [f32; 4],
    uv_scale: [f32; 4],
}

/// One colour frame and the camera z of every pixel (0 where only sky is seen).
pub struct Frame {
    pub rgb: Vec<u8>,
    pub z_m: Vec<f32>,
}

/// What an IR imager's pixel sees, before the emitter's dots and the sensor: RGBA8 per pixel
/// (r: the scene's light on the surface, g: its albedo, b: the emitter's incidence; where only sky
/// is seen, rgb is the sky's colour), and camera z (0: sky).
pub struct IrFrame {
    pub rgba: Vec<u8>,
    pub z_m: Vec<f32>,
}

/// Every drawn geom's pose and colour and the lights at one instant: a frame's scene, kept to
/// render more views of that instant later (the IR pair, once the detector has said where).
#[derive(Clone)]
pub struct SceneState {
    geoms: Vec<GeomGpu>,
    lights: [LightGpu; 4],
}

impl SceneState {
    /// Each drawn geom's RGBA (multiplying its texture), by geom index: to restyle the scene of
    /// one image before it is drawn.
    pub fn colors_mut(&mut self) -> impl Iterator<Item = (usize, &mut [f32; 4])> {
        self.geoms
            .iter_mut()
            .enumerate()
            .filter(|(_, g)| g.color[3] > 0.0)
            .map(|(i, g)| (i, &mut g.color))
    }

    /// The lights' diffuse colours scaled, each by its own RGB gain.
    pub fn scale_lights(&mut self, gain: impl Fn(usize) -> [f32; 3]) {
        for (i, l) in self.lights.iter_mut().enumerate() {
            let g = gain(i);
            (0..3).for_each(|c| l.diffuse[c] *= g[c]);
        }
    }
}

pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pub adapter: String,
    intrinsics: CameraIntrinsics,
    pipelines: Pipelines,
    camera_buf: wgpu::Buffer,
    geom_buf: wgpu::Buffer,
    globals: wgpu::BindGroup,
    textures: Vec<wgpu::BindGroup>,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    draws: Vec<Draw>,
    ngeom: usize,
    /// The colour view's targets, and the IR windows' (grown to the largest window asked for:
    /// a pass clears its whole targets, so small windows get small ones).
    targets: Targets,
    ir_targets: Option<Targets>,
    ambient: [f32; 4],
    sky_colors: ([f32; 4], [f32; 4]),
}

fn mat4(m: &Matrix4<f64>) -> [[f32; 4]; 4] {
    // WGSL matrices are column-major.
    std::array::from_fn(|c| std::array::from_fn(|r| m[(r, c)] as f32))
}

fn render_error(msg: impl std::fmt::Display) -> Error {
    Error::Render { msg: msg.to_string() }
}

/// The graphics adapter the environment names (`WGPU_BACKEND`, `WGPU_ADAPTER_NAME`), else the
/// default one, and its device.
fn open_device() -> Result<(wgpu::Device, wgpu::Queue, wgpu::AdapterInfo)> {
    let instance =
        wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter =
        pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(&instance, None))
            .map_err(|e| {
                render_error(format!(
                    "no graphics adapter (install mesa-vulkan-drivers: `make setup`): {e}"
                ))
            })?;
    let info = adapter.get_info();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("tandem"),
        required_features: wgpu::Features::empty(),
        required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .map_err(|e| render_error(format!("cannot open the graphics device {}: {e}", info.name)))?;
    Ok((device, queue, info))
}

impl Renderer {
    /// A renderer of `intrinsics` views: the device opened, the scene uploaded, the pipelines
    /// built.
    pub fn new(world: &World, intrinsics: CameraIntrinsics) -> Result<Renderer> {
        let (device, queue, info) = open_device()?;
        let model = world.model();
        let geometry = Geometry::upload(&device, world);
        let ngeom = (model.ffi().ngeom as usize).max(1);
        let geom_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("geoms"),
            size: (std::mem::size_of::<GeomGpu>() * ngeom) as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let camera_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera"),
            size: CAMERA_SLOT * MAX_VIEWS as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        let layouts = Layouts::new(&device);
        let globals = layouts.globals(&device, &camera_buf, &geom_buf);
        let textures = scene::textures(&device, &queue, &geometry.texture_levels, &layouts.texture);
        let pipelines = Pipelines::new(&device, &layouts);
        let targets = Targets::new(&device, intrinsics.width, intrinsics.height);
        Ok(Renderer {
            adapter: format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type),
            intrinsics,
            pipelines,
            camera_buf,
            geom_buf,
            globals,
            textures,
            vertices: geometry.vertices,
            indices: geometry.indices,
            draws: geometry.draws,
            ngeom,
            targets,
            ir_targets: None,
            ambient: scene::ambient(model),
            sky_colors: sky_colors(model),
            device,
            queue,
        })
    }

    /// Bytes per row of a readback buffer: 4 bytes a pixel, padded to wgpu's 256-byte alignment.
    fn padded_row(width: u32) -> u64 {
        (width as u64 * 4).div_ceil(256) * 256
    }

    /// The scene as it is now.
    pub fn scene_state(&self, world: &World) -> SceneState {
        let model = world.model();
        let mut geoms = vec![GeomGpu::zeroed(); self.ngeom];
        for d in &self.draws {
            let g = d.geom;
            let (p, r) = world.geom_pose(g);
            let mut m = Matrix4::identity();
            m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
            m.fixed_view_mut::<3, 1>(0, 3).copy_from(&p);
            let (spec, shin, rep) = match model.geom_matid()[g] {
                id if id >= 0 => {
                    let id = id as usize;
                    (model.mat_specular()[id], model.mat_shininess()[id], model.mat_texrepeat()[id])
                }
                _ => (0.5, 0.5, [1.0, 1.0]),
            };
            geoms[g] = GeomGpu {
                model: mat4(&m),
                color: world.geom_color(g),
                material: [spec, shin, (d.texture > 0) as u8 as f32, d.nir_scale],
                uv_scale: [rep[0], rep[1], 0.0, 0.0],
            };
        }
        let nlight = model.ffi().nlight as usize;
        let mut lights = [LightGpu::default(); 4];
        for (l, slot) in (0..nlight).filter(|&l| model.light_active()[l]).zip(lights.iter_mut()) {
            let d = world.data.light_xdir()[l];
            let (df, sp) = (model.light_diffuse()[l], model.light_specular()[l]);
            *slot = LightGpu {
                dir: [d[0] as f32, d[1] as f32, d[2] as f32, 1.0],
                diffuse: [df[0], df[1], df[2], 1.0],
                specular: [sp[0], sp[1], sp[2], 1.0],
            };
        }
        SceneState { geoms, lights }
    }

    /// Renders the world as it is now from the camera pose `t_world_cam` (optical frame).
    pub fn render(&mut self, world: &World, t_world_cam: &Isometry3<f64>) -> Result<Frame> {
        let state = self.scene_state(world);
        self.render_state(&state, t_world_cam)
    }

    /// Renders the scene `state` from the camera pose `t_world_cam`.
    pub fn render_state(
        &mut self,
        state: &SceneState,
        t_world_cam: &Isometry3<f64>,
    ) -> Result<Frame> {
        let k = self.intrinsics;
        let (rgba, z_m) = self.draw(state, &[(*t_world_cam, k)], false)?.pop().expect("one view");
        Ok(Frame { rgb: rgba.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect(), z_m })
    }

    /// What IR imagers with intrinsics `k` at `t_world_cam` see of the scene `state`, drawn in one
    /// pass (at most two). Each `k` may be a window of a larger imager (its principal point shifted).
    pub fn render_ir(
        &mut self,
        state: &SceneState,
        views: &[(Isometry3<f64>, CameraIntrinsics)],
    ) -> Result<Vec<IrFrame>> {
        let (w, h) = (
            views.iter().map(|v| v.1.width).sum::<u32>(),
            views.iter().map(|v| v.1.height).max().unwrap_or(0),
        );
        if !self.ir_targets.as_ref().is_some_and(|t| w <= t.size.0 && h <= t.size.1) {
            let old = self.ir_targets.as_ref().map_or((0, 0), |t| t.size);
            self.ir_targets = Some(Targets::new(
                &self.device,
                w.max(old.0).next_multiple_of(64),
                h.max(old.1).next_multiple_of(64),
            ));
        }
        Ok(self
            .draw(state, views, true)?
            .into_iter()
            .map(|(rgba, z_m)| IrFrame { rgba, z_m })
            .collect())
    }

    /// Draws `state` from each view, side by side from the targets' top-left corner, in one pass,
    /// and reads back each view's RGBA8 and camera z, row by row.
    fn draw(
        &mut self,
        state: &SceneState,
        views: &[(Isometry3<f64>, CameraIntrinsics)],
        ir: bool,
    ) -> Result<Vec<(Vec<u8>, Vec<f32>)>> {
        if views.is_empty() || views.len() > MAX_VIEWS {
            return Err(render_error(format!(
                "{} views in one pass: expected 1 to {MAX_VIEWS}",
                views.len()
            )));
        }
        self.write_views(state, views);
        let t =
            if ir { self.ir_targets.as_ref().expect("made by render_ir") } else { &self.targets };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        self.encode_pass(&mut encoder, t, state, views, ir);
        let tw = views.iter().map(|v| v.1.width).sum::<u32>();
        let th = views.iter().map(|v| v.1.height).max().expect("a view");
        let row = Self::padded_row(tw);
        for (tex, buf) in [(&t.color, &t.readback[0]), (&t.z, &t.readback[1])] {
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: tex,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: buf,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row as u32),
                        rows_per_image: Some(th),
                    },
                },
                wgpu::Extent3d { width: tw, height: th, depth_or_array_layers: 1 },
            );
        }
        self.queue.submit([encoder.finish()]);
        for buf in &t.readback {
            buf.slice(..).map_async(wgpu::MapMode::Read, |r| r.expect("readback mapping"));
        }
        self.device
            .poll(wgpu::PollType::Wait { submission_index: None, timeout: None })
            .map_err(render_error)?;
        let out = read_back(t, views, row);
        for buf in &t.readback {
            buf.unmap();
        }
        out
    }

    /// Each view's camera into its slot, and the geoms' poses and colours.
    fn write_views(&self, state: &SceneState, views: &[(Isometry3<f64>, CameraIntrinsics)]) {
        let mut origin = 0u32;
        for (i, (t_world_cam, k)) in views.iter().enumerate() {
            let cam = CameraGpu {
                world_to_cam: mat4(&t_world_cam.inverse().to_homogeneous()),
                cam_to_world: mat4(&t_world_cam.to_homogeneous()),
                intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
                viewport: [k.width as f32, k.height as f32, NEAR_M, FAR_M],
                origin: [origin as f32, 0.0, 0.0, 0.0],
                ambient: self.ambient,
                sky_top: self.sky_colors.0,
                sky_bottom: self.sky_colors.1,
                lights: state.lights,
            };
            self.queue.write_buffer(
                &self.camera_buf,
                i as u64 * CAMERA_SLOT,
                bytemuck::bytes_of(&cam),
            );
            origin += k.width;
        }
        self.queue.write_buffer(&self.geom_buf, 0, bytemuck::cast_slice(&state.geoms));
    }

    /// The pass that draws every view: the opaque geoms, then the sky where none is, then the
    /// transparent ones; in an IR window only the geoms that reach into it.
    fn encode_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        t: &Targets,
        state: &SceneState,
        views: &[(Isometry3<f64>, CameraIntrinsics)],
        ir: bool,
    ) {
        let p = &self.pipelines;
        let (opaque, transparent) =
            if ir { (&p.ir_opaque, &p.ir_transparent) } else { (&p.opaque, &p.transparent) };
        let attach = |view| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("frame"),
            color_attachments: &[attach(&t.color_view), attach(&t.z_view)],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &t.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        let mut origin = 0.0;
        for (i, (t_world_cam, k)) in views.iter().enumerate() {
            pass.set_viewport(origin, 0.0, k.width as f32, k.height as f32, 0.0, 1.0);
            origin += k.width as f32;
            pass.set_bind_group(0, &self.globals, &[(i as u64 * CAMERA_SLOT) as u32]);
            // The draws keep one fixed order (grouped by texture): re-sorting them per frame (near
            // to far, for early depth rejection) made lavapipe ten times slower on a moving camera.
            // Opaque geoms, then the sky where none is, then the transparent ones over both.
            let draw = |pass: &mut wgpu::RenderPass, transparent: bool| {
                let seen = |d: &&Draw| !ir || in_view(d, state, t_world_cam, k);
                for d in self.draws.iter().filter(|d| d.transparent == transparent).filter(seen) {
                    pass.set_bind_group(1, &self.textures[d.texture], &[]);
                    let g = d.geom as u32;
                    let indices = d.first_index..d.first_index + d.index_count;
                    pass.draw_indexed(indices, d.base_vertex, g..g + 1);
                }
            };
            pass.set_pipeline(opaque);
            draw(&mut pass, false);
            pass.set_bind_group(1, &self.textures[0], &[]);
            pass.set_pipeline(&p.sky);
            pass.draw(0..3, 0..1);
            pass.set_pipeline(transparent);
            draw(&mut pass, true);
        }
    }
}

/// Whether a draw's bounding sphere reaches into the view of intrinsics `k` at `t_world_cam`.
fn in_view(
    d: &Draw,
    state: &SceneState,
    t_world_cam: &Isometry3<f64>,
    k: &CameraIntrinsics,
) -> bool {
    let m = &state.geoms[d.geom].model;
    let c = t_world_cam.inverse()
        * nalgebra::Point3::new(m[3][0] as f64, m[3][1] as f64, m[3][2] as f64);
    let r = d.radius as f64;
    let edges = [
        (-k.cx - 0.5) / k.fx,
        (k.width as f64 - k.cx - 0.5) / k.fx,
        (-k.cy - 0.5) / k.fy,
        (k.height as f64 - k.cy - 0.5) / k.fy,
    ];
    // Signed distance to each side plane x = a·z (normal (1, 0, −a) normalised), and so on.
    let outside = |x: f64, a: f64, sign: f64| sign * (x - a * c.z) / (1.0 + a * a).sqrt() > r;
    !(c.z < NEAR_M as f64 - r
        || outside(c.x, edges[0], -1.0)
        || outside(c.x, edges[1], 1.0)
        || outside(c.y, edges[2], -1.0)
        || outside(c.y, edges[3], 1.0))
}

/// Each view's RGBA8 and camera z out of the mapped readback buffers (rows of `row` bytes).
fn read_back(
    t: &Targets,
    views: &[(Isometry3<f64>, CameraIntrinsics)],
    row: u64,
) -> Result<Vec<(Vec<u8>, Vec<f32>)>> {
    let mut out = Vec::with_capacity(views.len());
    let map = |b: &wgpu::Buffer| b.slice(..).get_mapped_range().map_err(render_error);
    let (c, z) = (map(&t.readback[0])?, map(&t.readback[1])?);
    let mut x0 = 0usize;
    for (_, k) in views {
        let (w, h) = (k.width as usize, k.height as usize);
        let mut rgba = Vec::with_capacity(w * h * 4);
        let mut z_m = Vec::with_capacity(w * h);
        for y in 0..h {
            let (cr, zr) = (
                &c[y * row as usize + x0 * 4..][..w * 4],
                &z[y * row as usize + x0 * 4..][..w * 4],
            );
            rgba.extend_from_slice(cr);
            z_m.extend(
                zr.chunks_exact(4)
                    .map(|b| f32::from_bits(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))),
            );
        }
        out.push((rgba, z_m));
        x0 += w;
    }
    Ok(out)
}
