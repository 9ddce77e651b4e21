//! The bind group layouts (the views' cameras and the geoms; a material's texture) and the
//! render pipelines: colour and IR, opaque and transparent, and the sky.
use super::super::mesh::Vertex;
use super::CameraGpu;

pub(super) struct Layouts {
    pub(super) global: wgpu::BindGroupLayout,
    pub(super) texture: wgpu::BindGroupLayout,
}

impl Layouts {
    pub(super) fn new(device: &wgpu::Device) -> Layouts {
        let global = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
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
        let texture = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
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
        Layouts { global, texture }
    }

    /// The views' camera slots and the geoms, bound for every draw.
    pub(super) fn globals(
        &self,
        device: &wgpu::Device,
        camera_buf: &wgpu::Buffer,
        geom_buf: &wgpu::Buffer,
    ) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &self.global,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: camera_buf,
                        offset: 0,
                        size: wgpu::BufferSize::new(std::mem::size_of::<CameraGpu>() as u64),
                    }),
                },
                wgpu::BindGroupEntry { binding: 1, resource: geom_buf.as_entire_binding() },
            ],
        })
    }
}

pub(super) struct Pipelines {
    pub(super) sky: wgpu::RenderPipeline,
    pub(super) opaque: wgpu::RenderPipeline,
    pub(super) transparent: wgpu::RenderPipeline,
    pub(super) ir_opaque: wgpu::RenderPipeline,
    pub(super) ir_transparent: wgpu::RenderPipeline,
}

impl Pipelines {
    pub(super) fn new(device: &wgpu::Device, layouts: &Layouts) -> Pipelines {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("camera"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("camera"),
            bind_group_layouts: &[Some(&layouts.global), Some(&layouts.texture)],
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
        Pipelines { sky, opaque, transparent, ir_opaque, ir_transparent }
    }
}
