//! Building the renderer: the device, the pipelines, each lens's targets and remap table.

use super::*;

impl StereoRenderer {
    /// Open the GPU (printing the adapter chosen on stderr), build the pipelines and the remap
    /// tables of both lenses.
    pub fn new(rig: StereoRig, settings: RenderSettings) -> Result<Self, RenderError> {
        let gpu = GpuContext::new()?;
        eprintln!("ctwin-render: adapter {}", gpu.describe());
        Self::with_gpu(gpu, rig, settings)
    }

    /// As [`new`](Self::new), on a GPU already open (another renderer's, [`Self::gpu`]).
    pub fn with_gpu(
        gpu: GpuContext,
        rig: StereoRig,
        settings: RenderSettings,
    ) -> Result<Self, RenderError> {
        check_settings(&settings)?;
        let device = &gpu.device;
        let (scene_layout, remap_layout) = bind_group_layouts(device);
        let scene = ScenePipelines::new(device, &scene_layout, settings.msaa_samples);
        let remap_shader =
            device.create_shader_module(wgpu::include_wgsl!("../shaders/remap.wgsl"));
        let remap_pipeline = remap_pipeline(
            device,
            &pipeline_layout(device, &remap_layout),
            &remap_shader,
            "remap",
            "fs_main",
            OUTPUT_FORMAT,
        );
        let samplers = Samplers::new(&gpu, settings.marker_anisotropy);
        let lenses = [
            lens_targets(&gpu, &rig.left, &settings)?,
            lens_targets(&gpu, &rig.right, &settings)?,
        ];
        Ok(Self {
            mesh: super::reuse::MeshBuffers::new(&gpu),
            frame: super::reuse::FrameResources::new(&gpu),
            built_blur_reach_px: settings.sensor.blur_reach_px(),
            background_pipelines: scene.background,
            colour_pipeline: scene.colour,
            msaa_pipelines: scene.msaa,
            tissue: tissue_texture(&gpu),
            tissue_sampler: samplers.tissue,
            catalog: Catalog::committed()?,
            gpu,
            rig,
            settings,
            lenses,
            scene_pipeline: scene.scene,
            scene_layout,
            remap_pipeline,
            remap_layout,
            linear_sampler: samplers.linear,
            marker_sampler: samplers.marker,
            markers: None,
            marker_uploads: 0,
            regions: None,
            last_depth: [None, None],
        })
    }
}

/// Supersampling 1–4, MSAA 1 or 4 (the counts every Vulkan device supports), anisotropy 1,
/// 2, 4, 8 or 16 (the clamps wgpu takes).
pub(super) fn check_settings(settings: &RenderSettings) -> Result<(), RenderError> {
    if !crate::settings::MARKER_ANISOTROPY_CLAMPS.contains(&settings.marker_anisotropy) {
        return Err(RenderError::Unsupported(format!(
            "marker anisotropy must be 1 (off), 2, 4, 8 or 16, got {}",
            settings.marker_anisotropy
        )));
    }
    if !(1..=4).contains(&settings.supersampling) {
        return Err(RenderError::Unsupported(format!(
            "supersampling must be 1–4, got {}",
            settings.supersampling
        )));
    }
    if ![1, 4].contains(&settings.msaa_samples) {
        return Err(RenderError::Unsupported(format!(
            "MSAA samples must be 1 or 4 (the counts every Vulkan device supports), got {}",
            settings.msaa_samples
        )));
    }
    Ok(())
}

/// The scene pass's bind group layout (view uniform, marker array and sampler, tissue and
/// sampler) and the remap pass's (remap uniform, lens table, intermediate image, sampler).
fn bind_group_layouts(device: &wgpu::Device) -> (wgpu::BindGroupLayout, wgpu::BindGroupLayout) {
    let uniform_entry = |binding, visibility| wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let texture_entry = |binding, dim, filterable| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable },
            view_dimension: dim,
            multisampled: false,
        },
        count: None,
    };
    let sampler_entry = |binding| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    };
    let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("scene"),
        entries: &[
            uniform_entry(0, wgpu::ShaderStages::VERTEX_FRAGMENT),
            texture_entry(1, wgpu::TextureViewDimension::D2Array, true),
            sampler_entry(2),
            texture_entry(3, wgpu::TextureViewDimension::D2, true),
            sampler_entry(4),
        ],
    });
    let remap_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("remap"),
        entries: &[
            uniform_entry(0, wgpu::ShaderStages::FRAGMENT),
            texture_entry(1, wgpu::TextureViewDimension::D2, false),
            texture_entry(2, wgpu::TextureViewDimension::D2, true),
            sampler_entry(3),
        ],
    });
    (scene_layout, remap_layout)
}

/// A pipeline layout of the one bind group `bgl`.
fn pipeline_layout(device: &wgpu::Device, bgl: &wgpu::BindGroupLayout) -> wgpu::PipelineLayout {
    device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: None,
        bind_group_layouts: &[Some(bgl)],
        immediate_size: 0,
    })
}

/// The scene pass's pipelines: with the truth's linear depth and colour-only, the region
/// clears of each, and the colour-only pair at the MSAA sample count.
struct ScenePipelines {
    scene: wgpu::RenderPipeline,
    colour: wgpu::RenderPipeline,
    background: [wgpu::RenderPipeline; 2],
    msaa: Option<MsaaPipelines>,
}

impl ScenePipelines {
    fn new(device: &wgpu::Device, layout: &wgpu::BindGroupLayout, msaa: u32) -> Self {
        let shader = device.create_shader_module(wgpu::include_wgsl!("../shaders/scene.wgsl"));
        let layout = pipeline_layout(device, layout);
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Uint32, 4 => Uint32];
        let mesh = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        })];
        let with_depth = [Some(COLOUR_FORMAT.into()), Some(LINEAR_DEPTH_FORMAT.into())];
        let colour = [Some(COLOUR_FORMAT.into())];
        let make = |vertex: &str,
                    entry: &str,
                    targets: &[Option<wgpu::ColorTargetState>],
                    buffers: &[Option<wgpu::VertexBufferLayout>],
                    compare: wgpu::CompareFunction,
                    samples: u32| {
            scene_pipeline(
                device,
                (&layout, &shader),
                (vertex, entry),
                targets,
                buffers,
                compare,
                samples,
            )
        };
        let (less, always) = (wgpu::CompareFunction::Less, wgpu::CompareFunction::Always);
        Self {
            scene: make("vs_main", "fs_main", &with_depth, &mesh, less, 1),
            colour: make("vs_main", "fs_colour", &colour, &mesh, less, 1),
            background: [
                make(
                    "vs_background",
                    "fs_background",
                    &with_depth,
                    &[],
                    always,
                    1,
                ),
                make(
                    "vs_background",
                    "fs_background_colour",
                    &colour,
                    &[],
                    always,
                    1,
                ),
            ],
            msaa: (msaa > 1).then(|| MsaaPipelines {
                scene: make("vs_main", "fs_colour", &colour, &mesh, less, msaa),
                background: make(
                    "vs_background",
                    "fs_background_colour",
                    &colour,
                    &[],
                    always,
                    msaa,
                ),
            }),
        }
    }
}

/// One scene-pass pipeline: `vertex` and `entry` of the scene shader drawing into `targets`
/// with a depth test of `compare`, at `samples` per pixel.
fn scene_pipeline(
    device: &wgpu::Device,
    (layout, shader): (&wgpu::PipelineLayout, &wgpu::ShaderModule),
    (vertex, entry): (&str, &str),
    targets: &[Option<wgpu::ColorTargetState>],
    buffers: &[Option<wgpu::VertexBufferLayout>],
    compare: wgpu::CompareFunction,
    samples: u32,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(entry),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
            entry_point: Some(vertex),
            compilation_options: Default::default(),
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(compare),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: wgpu::MultisampleState {
            count: samples,
            ..Default::default()
        },
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The samplers: bilinear (the remap's), the markers' (trilinear, anisotropic when the
/// settings ask for it and the adapter has it) and the tissue's (plain bilinear: anisotropic filtering over a whole frame
/// is what a software rasteriser pays most for).
struct Samplers {
    linear: wgpu::Sampler,
    marker: wgpu::Sampler,
    tissue: wgpu::Sampler,
}

impl Samplers {
    fn new(gpu: &GpuContext, marker_anisotropy: u16) -> Self {
        let device = &gpu.device;
        let anisotropic = gpu.adapter_downlevel_anisotropic;
        Self {
            linear: device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("linear"),
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                ..Default::default()
            }),
            marker: device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("marker"),
                address_mode_u: wgpu::AddressMode::Repeat,
                address_mode_v: wgpu::AddressMode::Repeat,
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                mipmap_filter: wgpu::MipmapFilterMode::Linear,
                anisotropy_clamp: if anisotropic { marker_anisotropy } else { 1 },
                ..Default::default()
            }),
            tissue: device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("tissue"),
                address_mode_u: wgpu::AddressMode::Repeat,
                address_mode_v: wgpu::AddressMode::Repeat,
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                ..Default::default()
            }),
        }
    }
}

/// One lens's intermediate view, its remap table on the GPU and its targets (the
/// intermediate image's colour, linear depth and depth; multisampled ones under MSAA).
pub(super) fn lens_targets(
    gpu: &GpuContext,
    cam: &ctwin_geometry::camera::CameraModel,
    settings: &RenderSettings,
) -> Result<LensTargets, RenderError> {
    let view = LensView::new(cam, settings.supersampling, settings.sensor.blur_reach_px())?;
    let lut = texture(
        gpu,
        "lut",
        cam.width,
        cam.height,
        wgpu::TextureFormat::Rg32Float,
        wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        1,
        1,
    );
    gpu.queue.write_texture(
        lut.as_image_copy(),
        bytemuck::cast_slice(&view.lut),
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(cam.width * 8),
            rows_per_image: Some(cam.height),
        },
        wgpu::Extent3d {
            width: cam.width,
            height: cam.height,
            depth_or_array_layers: 1,
        },
    );
    let render = wgpu::TextureUsages::RENDER_ATTACHMENT;
    let (w, h, msaa) = (view.width, view.height, settings.msaa_samples);
    let target = |label, format, usage, samples| {
        multisampled_texture(gpu, label, w, h, format, usage, 1, 1, samples)
    };
    Ok(LensTargets {
        colour: target(
            "colour",
            COLOUR_FORMAT,
            render | wgpu::TextureUsages::TEXTURE_BINDING,
            1,
        ),
        linear_depth: target(
            "linear-depth",
            LINEAR_DEPTH_FORMAT,
            render | wgpu::TextureUsages::COPY_SRC,
            1,
        ),
        depth: target("depth", DEPTH_FORMAT, render, 1),
        msaa: (msaa > 1).then(|| {
            (
                target("colour-msaa", COLOUR_FORMAT, render, msaa),
                target("depth-msaa", DEPTH_FORMAT, render, msaa),
            )
        }),
        lut,
        view,
    })
}

/// The tissue's texture, uploaded.
fn tissue_texture(gpu: &GpuContext) -> wgpu::Texture {
    let side = crate::tissue::SIZE;
    let tissue = texture(
        gpu,
        "tissue",
        side,
        side,
        wgpu::TextureFormat::Rgba8Unorm,
        wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        1,
        1,
    );
    gpu.queue.write_texture(
        tissue.as_image_copy(),
        &crate::tissue::tissue_texture(),
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(side * 4),
            rows_per_image: Some(side),
        },
        wgpu::Extent3d {
            width: side,
            height: side,
            depth_or_array_layers: 1,
        },
    );
    tissue
}

/// The remap pass (full-screen triangle, `remap.wgsl`) writing `format` through `entry`.
pub(super) fn remap_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    shader: &wgpu::ShaderModule,
    label: &str,
    entry: &str,
    format: wgpu::TextureFormat,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            targets: &[Some(format.into())],
        }),
        multiview_mask: None,
        cache: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anisotropy_is_one_of_the_clamps_wgpu_takes() {
        for (anisotropy, ok) in [
            (0, false),
            (1, true),
            (3, false),
            (8, true),
            (16, true),
            (32, false),
        ] {
            let settings = RenderSettings {
                marker_anisotropy: anisotropy,
                ..RenderSettings::default()
            };
            assert_eq!(check_settings(&settings).is_ok(), ok, "{anisotropy}");
        }
    }
}
