//! The scene uploaded once: every sensed geom's mesh in one vertex and index buffer, each geom's
//! draw (its texture, whether it is transparent, its near-infrared reflectivity, its size), the
//! materials' textures as mip chains, the sky's colours and the ambient light.
use mujoco_rs::prelude::*;
use wgpu::util::DeviceExt;

use super::super::mesh::{Mesh, Vertex};
use crate::world::World;

pub(super) struct Draw {
    pub(super) geom: usize,
    pub(super) first_index: u32,
    pub(super) index_count: u32,
    pub(super) base_vertex: i32,
    pub(super) texture: usize,
    pub(super) transparent: bool,
    /// NIR reflectivity over visible grey: scales the IR albedo (`World::geom_reflectivity`).
    pub(super) nir_scale: f32,
    /// The farthest vertex from the geom's origin: its bounding sphere, to skip what a small
    /// view cannot see.
    pub(super) radius: f32,
}

/// The sensed geoms' meshes and draws (opaque first, grouped by texture), and the texture mip
/// chains they use (0: plain white).
pub(super) struct Geometry {
    pub(super) vertices: wgpu::Buffer,
    pub(super) indices: wgpu::Buffer,
    pub(super) draws: Vec<Draw>,
    pub(super) texture_levels: Vec<Vec<(u32, u32, Vec<u8>)>>,
}

impl Geometry {
    pub(super) fn upload(device: &wgpu::Device, world: &World) -> Geometry {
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
        Geometry { vertices: vbuf, indices: ibuf, draws, texture_levels }
    }
}

/// The materials' textures on the GPU, each bound with a repeating sampler.
pub(super) fn textures(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    texture_levels: &[Vec<(u32, u32, Vec<u8>)>],
    texture_layout: &wgpu::BindGroupLayout,
) -> Vec<wgpu::BindGroup> {
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("repeat"),
        address_mode_u: wgpu::AddressMode::Repeat,
        address_mode_v: wgpu::AddressMode::Repeat,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: wgpu::MipmapFilterMode::Linear,
        ..Default::default()
    });
    texture_levels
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
                layout: texture_layout,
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
        .collect()
}

/// The scene's ambient light: the headlight's and every light's.
pub(super) fn ambient(model: &MjModel) -> [f32; 4] {
    let headlight = model.ffi().vis.headlight.ambient;
    let nlight = model.ffi().nlight as usize;
    let light_ambient: [f32; 3] = (0..nlight).fold([0.0; 3], |a, l| {
        let la = model.light_ambient()[l];
        [a[0] + la[0], a[1] + la[1], a[2] + la[2]]
    });
    [
        headlight[0] + light_ambient[0],
        headlight[1] + light_ambient[1],
        headlight[2] + light_ambient[2],
        1.0,
    ]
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
pub(super) fn sky_colors(model: &MjModel) -> ([f32; 4], [f32; 4]) {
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
