//! The render targets a pass draws into (colour, camera z, depth) and their readback buffers.
/// Colour and z render targets, the depth buffer and their readback buffers.
pub(super) struct Targets {
    pub(super) size: (u32, u32),
    pub(super) color: wgpu::Texture,
    pub(super) z: wgpu::Texture,
    pub(super) color_view: wgpu::TextureView,
    pub(super) z_view: wgpu::TextureView,
    pub(super) depth: wgpu::TextureView,
    pub(super) readback: [wgpu::Buffer; 2],
}

impl Targets {
    pub(super) fn new(device: &wgpu::Device, w: u32, h: u32) -> Targets {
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
        let row = super::Renderer::padded_row(w);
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
