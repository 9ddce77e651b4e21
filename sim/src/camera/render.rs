//! Headless wgpu rendering of the MuJoCo scene from a pinhole camera: colour and camera-z images
//! read back to the CPU. Works on Mesa's lavapipe (Vulkan on the CPU); a GPU is used when
//! present; `WGPU_BACKEND` and `WGPU_ADAPTER_NAME` are respected.
use bytemuck::{Pod, Zeroable};
use mujoco_rs::prelude::*;
use nalgebra::{Isometry3, Matrix4};
use tracker::sensors::CameraIntrinsics;
use wgpu::util::DeviceExt;

use super::mesh::{Mesh, Vertex};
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
struct CameraGpu {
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

struct Draw {
    geom: usize,
    first_index: u32,
    index_count: u32,
    base_vertex: i32,
    texture: usize,
    transparent: bool,
    /// NIR reflectivity over visible grey: scales the IR albedo (`World::geom_reflectivity`).
    nir_scale: f32,
    /// The farthest vertex from the geom's origin: its bounding sphere, to skip what a small
    /// view cannot see.
    radius: f32,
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

/// Colour and z render targets, the depth buffer and their readback buffers.
struct Targets {
    size: (u32, u32),
    color: wgpu::Texture,
    z: wgpu::Texture,
    color_view: wgpu::TextureView,
    z_view: wgpu::TextureView,
    depth: wgpu::TextureView,
    readback: [wgpu::Buffer; 2],
}

impl Targets {
    fn new(device: &wgpu::Device, w: u32, h: u32) -> Targets {
        let target = |format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some("target"),
                size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let copy_src = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let color = target(wgpu::TextureFormat::Rgba8Unorm, copy_src);
        let z = target(wgpu::TextureFormat::R32Uint, copy_src);
        let depth =
            target(wgpu::TextureFormat::Depth32Float, wgpu::TextureUsages::RENDER_ATTACHMENT)
                .create_view(&Default::default());
        let row = Renderer::padded_row(w);
        let readback = std::array::from_fn(|_| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: row * h as u64,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        });
        Targets {
            size: (w, h),
            color_view: color.create_view(&Default::default()),
            z_view: z.create_view(&Default::default()),
            color,
            z,
            depth,
            readback,
        }
    }
}

/// Every drawn geom's pose and colour and the lights at one instant: a frame's scene, kept to
/// render more views of that instant later (the IR pair, once the detector has said where).
#[derive(Clone)]
pub struct SceneState {
    geoms: Vec<GeomGpu>,
    lights: [LightGpu; 4],
}

pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pub adapter: String,
    intrinsics: CameraIntrinsics,
    sky: wgpu::RenderPipeline,
    opaque: wgpu::RenderPipeline,
    transparent: wgpu::RenderPipeline,
    ir_opaque: wgpu::RenderPipeline,
    ir_transparent: wgpu::RenderPipeline,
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

/// RGBA8 mip chain of a MuJoCo 2D texture (box filter), so far floors do not shimmer.
fn mip_chain(model: &MjModel, t: usize) -> Vec<(u32, u32, Vec<u8>)> {
    let (w, h, nc) = (
        model.tex_width()[t] as usize,
        model.tex_height()[t] as usize,
        model.tex_nchannel()[t] as usize,
    );
    let adr = model.tex_adr()[t] as usize;
    let src = &model.tex_data()[adr..adr + w * h * nc];
    let mut level: Vec<u8> = (0..w * h)
        .flat_map(|i| {
            let p = &src[i * nc..i * nc + nc];
            match nc {
                1 => [p[0], p[0], p[0], 255],
                3 => [p[0], p[1], p[2], 255],
                _ => [p[0], p[1], p[2], p[3]],
            }
        })
        .collect();
    let (mut lw, mut lh) = (w, h);
    let mut out = vec![(lw as u32, lh as u32, level.clone())];
    while lw > 1 || lh > 1 {
        let (nw, nh) = ((lw / 2).max(1), (lh / 2).max(1));
        let mut next = vec![0u8; nw * nh * 4];
        for y in 0..nh {
            for x in 0..nw {
                for c in 0..4 {
                    let mut sum = 0u32;
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let (sx, sy) = ((2 * x + dx).min(lw - 1), (2 * y + dy).min(lh - 1));
                        sum += level[(sy * lw + sx) * 4 + c] as u32;
                    }
                    next[(y * nw + x) * 4 + c] = (sum / 4) as u8;
                }
            }
        }
        (level, lw, lh) = (next, nw, nh);
        out.push((lw as u32, lh as u32, level.clone()));
    }
    out
}

/// Zenith and nadir colours of the scene's skybox texture (MuJoCo cube faces +Z and −Z).
fn sky_colors(model: &MjModel) -> ([f32; 4], [f32; 4]) {
    let ntex = model.ffi().ntex as usize;
    for t in 0..ntex {
        if model.tex_type()[t] == MjtTexture::mjTEXTURE_SKYBOX {
            let (w, h, nc) = (
                model.tex_width()[t] as usize,
                model.tex_height()[t] as usize,
                model.tex_nchannel()[t] as usize,
            );
            if h == 6 * w && nc >= 3 {
                let adr = model.tex_adr()[t] as usize;
                let px = |face: usize| {
                    let i = adr + ((face * w + w / 2) * w + w / 2) * nc;
                    let d = &model.tex_data()[i..i + 3];
                    [d[0] as f32 / 255.0, d[1] as f32 / 255.0, d[2] as f32 / 255.0, 1.0]
                };
                return (px(4), px(5));
            }
        }
    }
    ([0.7, 0.75, 0.8, 1.0], [0.4, 0.4, 0.42, 1.0])
}

impl Renderer {
    /// A renderer of `intrinsics` views, whose targets also hold views up to `target_size`.
    pub fn new(world: &World, intrinsics: CameraIntrinsics) -> Result<Renderer> {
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

        let model = world.model();
        // Geometry: every geom the sensors see, in its own frame.
        let (mut vertices, mut indices, mut draws) =
            (Vec::<Vertex>::new(), Vec::<u32>::new(), Vec::new());
        let mut texture_of_material = std::collections::HashMap::new();
        let mut texture_levels = vec![vec![(1u32, 1u32, vec![255u8; 4])]]; // 0: white
        for g in world.sensed_geoms() {
            let Some(mesh) = Mesh::of_geom(model, g) else { continue };
            let mat = model.geom_matid()[g];
            let texture = match mat {
                m if m >= 0 => {
                    let tex = model.mat_texid()[m as usize].iter().copied().find(|&t| {
                        t >= 0 && model.tex_type()[t as usize] == MjtTexture::mjTEXTURE_2D
                    });
                    match tex {
                        Some(t) => *texture_of_material.entry(t).or_insert_with(|| {
                            texture_levels.push(mip_chain(model, t as usize));
                            texture_levels.len() - 1
                        }),
                        None => 0,
                    }
                }
                _ => 0,
            };
            draws.push(Draw {
                geom: g,
                first_index: indices.len() as u32,
                index_count: mesh.indices.len() as u32,
                base_vertex: vertices.len() as i32,
                texture,
                transparent: world.geom_color(g)[3] < 0.999,
                radius: mesh
                    .vertices
                    .iter()
                    .map(|v| {
                        (v.pos[0] * v.pos[0] + v.pos[1] * v.pos[1] + v.pos[2] * v.pos[2]).sqrt()
                    })
                    .fold(0.0, f32::max),
                nir_scale: match world.geom_grey(g) {
                    grey if grey > 1e-6 => (world.geom_reflectivity(g) / grey) as f32,
                    _ => 0.0,
                },
            });
            vertices.extend_from_slice(&mesh.vertices);
            indices.extend_from_slice(&mesh.indices);
        }
        draws.sort_by_key(|d| (d.transparent, d.texture));
        let vbuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("vertices"),
            contents: bytemuck::cast_slice(&vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let ibuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("indices"),
            contents: bytemuck::cast_slice(&indices),
            usage: wgpu::BufferUsages::INDEX,
        });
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

        let global_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    // Storage, not uniform: see the camera's binding in shader.wgsl.
                    // One slot per view of a pass, picked by a dynamic offset.
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: true },
                        has_dynamic_offset: true,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: true },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let texture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("texture"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let globals = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &global_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &camera_buf,
                        offset: 0,
                        size: wgpu::BufferSize::new(std::mem::size_of::<CameraGpu>() as u64),
                    }),
                },
                wgpu::BindGroupEntry { binding: 1, resource: geom_buf.as_entire_binding() },
            ],
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("repeat"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let textures = texture_levels
            .iter()
            .map(|levels| {
                let (w, h, _) = levels[0];
                let tex = device.create_texture(&wgpu::TextureDescriptor {
                    label: Some("material"),
                    size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
                    mip_level_count: levels.len() as u32,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: wgpu::TextureFormat::Rgba8Unorm,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                    view_formats: &[],
                });
                for (level, (lw, lh, data)) in levels.iter().enumerate() {
                    queue.write_texture(
                        wgpu::TexelCopyTextureInfo {
                            texture: &tex,
                            mip_level: level as u32,
                            origin: wgpu::Origin3d::ZERO,
                            aspect: wgpu::TextureAspect::All,
                        },
                        data,
                        wgpu::TexelCopyBufferLayout {
                            offset: 0,
                            bytes_per_row: Some(lw * 4),
                            rows_per_image: Some(*lh),
                        },
                        wgpu::Extent3d { width: *lw, height: *lh, depth_or_array_layers: 1 },
                    );
                }
                let view = tex.create_view(&wgpu::TextureViewDescriptor::default());
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("material"),
                    layout: &texture_layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: wgpu::BindingResource::TextureView(&view),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: wgpu::BindingResource::Sampler(&sampler),
                        },
                    ],
                })
            })
            .collect();

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("camera"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("camera"),
            bind_group_layouts: &[Some(&global_layout), Some(&texture_layout)],
            immediate_size: 0,
        });
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2],
        };
        let pipeline = |vs: &str,
                        fs: &str,
                        buffers: &[Option<wgpu::VertexBufferLayout>],
                        blend: bool,
                        depth_write: bool,
                        depth_compare: wgpu::CompareFunction| {
            let color = wgpu::ColorTargetState {
                format: wgpu::TextureFormat::Rgba8Unorm,
                blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                write_mask: wgpu::ColorWrites::ALL,
            };
            let z = wgpu::ColorTargetState {
                format: wgpu::TextureFormat::R32Uint,
                blend: None,
                write_mask: if blend { wgpu::ColorWrites::empty() } else { wgpu::ColorWrites::ALL },
            };
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(vs),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: wgpu::TextureFormat::Depth32Float,
                    depth_write_enabled: Some(depth_write),
                    depth_compare: Some(depth_compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(color), Some(z)],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        // The sky is drawn last at the far plane, so only pixels no geom covered are shaded.
        let sky = pipeline("vs_sky", "fs_sky", &[], false, false, wgpu::CompareFunction::LessEqual);
        let opaque = pipeline(
            "vs_geom",
            "fs_geom",
            &[Some(vertex_layout.clone())],
            false,
            true,
            wgpu::CompareFunction::Less,
        );
        let transparent = pipeline(
            "vs_geom",
            "fs_geom",
            &[Some(vertex_layout.clone())],
            true,
            false,
            wgpu::CompareFunction::Less,
        );
        let ir_opaque = pipeline(
            "vs_geom",
            "fs_ir",
            &[Some(vertex_layout.clone())],
            false,
            true,
            wgpu::CompareFunction::Less,
        );
        let ir_transparent = pipeline(
            "vs_geom",
            "fs_ir",
            &[Some(vertex_layout.clone())],
            true,
            false,
            wgpu::CompareFunction::Less,
        );

        let targets = Targets::new(&device, intrinsics.width, intrinsics.height);
        let headlight = model.ffi().vis.headlight.ambient;
        let nlight = model.ffi().nlight as usize;
        let light_ambient: [f32; 3] = (0..nlight).fold([0.0; 3], |a, l| {
            let la = model.light_ambient()[l];
            [a[0] + la[0], a[1] + la[1], a[2] + la[2]]
        });
        let ambient = [
            headlight[0] + light_ambient[0],
            headlight[1] + light_ambient[1],
            headlight[2] + light_ambient[2],
            1.0,
        ];
        Ok(Renderer {
            device,
            queue,
            adapter: format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type),
            intrinsics,
            sky,
            opaque,
            transparent,
            ir_opaque,
            ir_transparent,
            camera_buf,
            geom_buf,
            globals,
            textures,
            vertices: vbuf,
            indices: ibuf,
            draws,
            ngeom,
            targets,
            ir_targets: None,
            ambient,
            sky_colors: sky_colors(model),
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
        let (opaque, transparent) = if ir {
            (&self.ir_opaque, &self.ir_transparent)
        } else {
            (&self.opaque, &self.transparent)
        };
        // An IR window is a narrow view: geoms whose bounding sphere lies outside it are not drawn
        // (on a CPU rasteriser every vertex costs, in view or not).
        let in_view = |d: &Draw, t_world_cam: &Isometry3<f64>, k: &CameraIntrinsics| {
            if !ir {
                return true;
            }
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
            let outside =
                |x: f64, a: f64, sign: f64| sign * (x - a * c.z) / (1.0 + a * a).sqrt() > r;
            !(c.z < NEAR_M as f64 - r
                || outside(c.x, edges[0], -1.0)
                || outside(c.x, edges[1], 1.0)
                || outside(c.y, edges[2], -1.0)
                || outside(c.y, edges[3], 1.0))
        };
        let t =
            if ir { self.ir_targets.as_ref().expect("made by render_ir") } else { &self.targets };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        {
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
                pass.set_pipeline(opaque);
                for d in self.draws.iter().filter(|d| !d.transparent && in_view(d, t_world_cam, k))
                {
                    pass.set_bind_group(1, &self.textures[d.texture], &[]);
                    let g = d.geom as u32;
                    pass.draw_indexed(
                        d.first_index..d.first_index + d.index_count,
                        d.base_vertex,
                        g..g + 1,
                    );
                }
                pass.set_bind_group(1, &self.textures[0], &[]);
                pass.set_pipeline(&self.sky);
                pass.draw(0..3, 0..1);
                pass.set_pipeline(transparent);
                for d in self.draws.iter().filter(|d| d.transparent && in_view(d, t_world_cam, k)) {
                    pass.set_bind_group(1, &self.textures[d.texture], &[]);
                    let g = d.geom as u32;
                    pass.draw_indexed(
                        d.first_index..d.first_index + d.index_count,
                        d.base_vertex,
                        g..g + 1,
                    );
                }
            }
        }
        let (tw, th) = (origin, views.iter().map(|v| v.1.height).max().expect("a view"));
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
        let mut out = Vec::with_capacity(views.len());
        {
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
        }
        for buf in &t.readback {
            buf.unmap();
        }
        Ok(out)
    }
}
