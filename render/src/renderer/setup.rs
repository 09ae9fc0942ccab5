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
        let device = &gpu.device;
        let scene_shader =
            device.create_shader_module(wgpu::include_wgsl!("../shaders/scene.wgsl"));
        let remap_shader =
            device.create_shader_module(wgpu::include_wgsl!("../shaders/remap.wgsl"));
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
        let layout = |bgl: &wgpu::BindGroupLayout| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: None,
                bind_group_layouts: &[Some(bgl)],
                immediate_size: 0,
            })
        };
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Uint32, 4 => Uint32];
        let scene_layout_pipeline = layout(&scene_layout);
        let scene_vertex_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        })];
        let scene_targets_depth = [Some(COLOUR_FORMAT.into()), Some(LINEAR_DEPTH_FORMAT.into())];
        let scene_targets_colour = [Some(COLOUR_FORMAT.into())];
        let make_pipeline = |vertex: &str,
                             entry: &str,
                             targets: &[Option<wgpu::ColorTargetState>],
                             buffers: &[Option<wgpu::VertexBufferLayout>],
                             compare: wgpu::CompareFunction,
                             samples: u32| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(entry),
                layout: Some(&scene_layout_pipeline),
                vertex: wgpu::VertexState {
                    module: &scene_shader,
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
                    module: &scene_shader,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let less = wgpu::CompareFunction::Less;
        let always = wgpu::CompareFunction::Always;
        let scene_pipeline = make_pipeline(
            "vs_main",
            "fs_main",
            &scene_targets_depth,
            &scene_vertex_buffers,
            less,
            1,
        );
        let colour_pipeline = make_pipeline(
            "vs_main",
            "fs_colour",
            &scene_targets_colour,
            &scene_vertex_buffers,
            less,
            1,
        );
        let background_pipelines = [
            make_pipeline(
                "vs_background",
                "fs_background",
                &scene_targets_depth,
                &[],
                always,
                1,
            ),
            make_pipeline(
                "vs_background",
                "fs_background_colour",
                &scene_targets_colour,
                &[],
                always,
                1,
            ),
        ];
        let msaa = settings.msaa_samples;
        let msaa_pipelines = (msaa > 1).then(|| MsaaPipelines {
            scene: make_pipeline(
                "vs_main",
                "fs_colour",
                &scene_targets_colour,
                &scene_vertex_buffers,
                less,
                msaa,
            ),
            background: make_pipeline(
                "vs_background",
                "fs_background_colour",
                &scene_targets_colour,
                &[],
                always,
                msaa,
            ),
        });
        let remap_pipeline = remap_pipeline(
            device,
            &layout(&remap_layout),
            &remap_shader,
            "remap",
            "fs_main",
            OUTPUT_FORMAT,
        );
        let linear_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("linear"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let anisotropic = gpu.adapter_downlevel_anisotropic;
        let marker_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("marker"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            anisotropy_clamp: if anisotropic { 8 } else { 1 },
            ..Default::default()
        });
        let margin = settings.sensor.blur_reach_px();
        let make = |cam: &ctwin_geometry::camera::CameraModel| -> Result<LensTargets, RenderError> {
            let view = LensView::new(cam, settings.supersampling, margin)?;
            let lut = texture(
                &gpu,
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
            Ok(LensTargets {
                colour: texture(
                    &gpu,
                    "colour",
                    view.width,
                    view.height,
                    COLOUR_FORMAT,
                    render | wgpu::TextureUsages::TEXTURE_BINDING,
                    1,
                    1,
                ),
                linear_depth: texture(
                    &gpu,
                    "linear-depth",
                    view.width,
                    view.height,
                    LINEAR_DEPTH_FORMAT,
                    render | wgpu::TextureUsages::COPY_SRC,
                    1,
                    1,
                ),
                depth: texture(
                    &gpu,
                    "depth",
                    view.width,
                    view.height,
                    DEPTH_FORMAT,
                    render,
                    1,
                    1,
                ),
                msaa: (msaa > 1).then(|| {
                    let target = |label, format| {
                        multisampled_texture(
                            &gpu,
                            label,
                            view.width,
                            view.height,
                            format,
                            render,
                            1,
                            1,
                            msaa,
                        )
                    };
                    (
                        target("colour-msaa", COLOUR_FORMAT),
                        target("depth-msaa", DEPTH_FORMAT),
                    )
                }),
                lut,
                view,
            })
        };
        let lenses = [make(&rig.left)?, make(&rig.right)?];
        let side = crate::tissue::SIZE;
        let tissue = texture(
            &gpu,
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
        // Plain bilinear for the tissue: anisotropic filtering over a whole frame is what a
        // software rasteriser pays most for.
        let tissue_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("tissue"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        Ok(Self {
            mesh: super::reuse::MeshBuffers::new(&gpu),
            frame: super::reuse::FrameResources::new(&gpu),
            built_blur_reach_px: settings.sensor.blur_reach_px(),
            background_pipelines,
            colour_pipeline,
            msaa_pipelines,
            tissue,
            tissue_sampler,
            catalog: Catalog::committed()?,
            gpu,
            rig,
            settings,
            lenses,
            scene_pipeline,
            scene_layout,
            remap_pipeline,
            remap_layout,
            linear_sampler,
            marker_sampler,
            markers: None,
            marker_uploads: 0,
            regions: None,
            last_depth: [None, None],
        })
    }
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
