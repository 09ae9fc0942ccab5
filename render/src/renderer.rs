//! The stereo renderer: scene pass into an undistorted intermediate image per lens, then a
//! remap pass through the lens model and the sensor, then read-back.

use crate::mesh::{Vertex, build_scene_mesh};
use crate::scene::Scene;
use crate::settings::RenderSettings;
use crate::view::LensView;
use crate::{GpuContext, RenderError};
use ctwin_assets::catalog::Catalog;
use ctwin_assets::texture::{TextureMap, render_texture};
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::pose::pose_to_glam_mat4;
use image::RgbImage;
use wgpu::util::DeviceExt;

/// Near and far planes of the scene pass (m).
const NEAR: f32 = 1e-3;
const FAR: f32 = 2.0;
const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const LINEAR_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
const OUTPUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// A rectangle of the output image (px), as an industrial camera's region of interest.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Roi {
    /// Left column.
    pub x: u32,
    /// Top row.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

impl Roi {
    /// The whole image.
    pub fn full(width: u32, height: u32) -> Self {
        Self {
            x: 0,
            y: 0,
            width,
            height,
        }
    }
}

/// One rendered stereo frame (both lenses cover the same region).
#[derive(Clone, Debug, PartialEq)]
pub struct StereoImages {
    /// Region rendered.
    pub roi: Roi,
    /// Left lens.
    pub left: RgbImage,
    /// Right lens.
    pub right: RgbImage,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ViewUniform {
    lens_from_world: [f32; 16],
    intrinsics: [f32; 4],
    size: [f32; 4],
    light: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct RemapUniform {
    roi: [f32; 4],
    taps: [f32; 4],
    sensor: [f32; 4],
    optics: [f32; 4],
    seed: [u32; 4],
}

struct LensTargets {
    view: LensView,
    lut: wgpu::Texture,
    colour: wgpu::Texture,
    linear_depth: wgpu::Texture,
    depth: wgpu::Texture,
    /// Multisampled colour and depth targets, resolved into `colour`, when MSAA is on.
    msaa: Option<(wgpu::Texture, wgpu::Texture)>,
}

/// The colour-only pipelines at the MSAA sample count: the scene and the region clear.
struct MsaaPipelines {
    scene: wgpu::RenderPipeline,
    background: wgpu::RenderPipeline,
}

struct MarkerTextures {
    ids: Vec<u32>,
    texture: wgpu::Texture,
    map: TextureMap,
}

/// Renders stereo frames of a [`Scene`] through a [`StereoRig`].
pub struct StereoRenderer {
    gpu: GpuContext,
    rig: StereoRig,
    settings: RenderSettings,
    lenses: [LensTargets; 2],
    scene_pipeline: wgpu::RenderPipeline,
    /// Clears of the region only: with and without the linear-depth target.
    background_pipelines: [wgpu::RenderPipeline; 2],
    colour_pipeline: wgpu::RenderPipeline,
    msaa_pipelines: Option<MsaaPipelines>,
    tissue: wgpu::Texture,
    tissue_sampler: wgpu::Sampler,
    scene_layout: wgpu::BindGroupLayout,
    remap_pipeline: wgpu::RenderPipeline,
    remap_layout: wgpu::BindGroupLayout,
    linear_sampler: wgpu::Sampler,
    marker_sampler: wgpu::Sampler,
    markers: Option<MarkerTextures>,
    catalog: Catalog,
    /// Print per-frame timings to stderr (`CTWIN_PROFILE` set when the renderer was made).
    profile: bool,
    /// The linear depth (m) of the last frame's intermediate images, when kept for truth.
    pub(crate) last_depth: [Option<Vec<f32>>; 2],
}

#[allow(clippy::too_many_arguments)] // a texture descriptor's fields, spelled out once
fn texture(
    gpu: &GpuContext,
    label: &str,
    w: u32,
    h: u32,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
    mips: u32,
    layers: u32,
) -> wgpu::Texture {
    multisampled_texture(gpu, label, w, h, format, usage, mips, layers, 1)
}

#[allow(clippy::too_many_arguments)] // as `texture`, plus the sample count
fn multisampled_texture(
    gpu: &GpuContext,
    label: &str,
    w: u32,
    h: u32,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
    mips: u32,
    layers: u32,
    sample_count: u32,
) -> wgpu::Texture {
    gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: layers,
        },
        mip_level_count: mips,
        sample_count,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// The attachments of one scene pass.
struct SceneTargets<'a> {
    colour: &'a wgpu::TextureView,
    /// Where a multisampled `colour` resolves to.
    resolve: Option<&'a wgpu::TextureView>,
    depth: &'a wgpu::TextureView,
    /// The linear-depth target, when the truth needs it.
    linear_depth: Option<&'a wgpu::TextureView>,
}

/// What one scene pass draws, and where.
struct SceneDraw<'a> {
    group: &'a wgpu::BindGroup,
    vertices: &'a wgpu::Buffer,
    indices: &'a wgpu::Buffer,
    index_count: u32,
    /// The source box (x, y, width, height) of the intermediate image.
    scissor: (u32, u32, u32, u32),
    /// Whether only the box is drawn (a region), so the rest of the targets is kept.
    partial: bool,
}

impl SceneDraw<'_> {
    fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &SceneTargets,
        background: &wgpu::RenderPipeline,
        scene: &wgpu::RenderPipeline,
    ) {
        let partial = self.partial;
        let clear = |c: wgpu::Color| wgpu::Operations {
            load: if partial {
                wgpu::LoadOp::Load
            } else {
                wgpu::LoadOp::Clear(c)
            },
            store: wgpu::StoreOp::Store,
        };
        let colour = Some(wgpu::RenderPassColorAttachment {
            view: targets.colour,
            depth_slice: None,
            resolve_target: targets.resolve,
            ops: clear(wgpu::Color {
                r: 0.01,
                g: 0.005,
                b: 0.005,
                a: 1.0,
            }),
        });
        let linear_depth = targets
            .linear_depth
            .map(|view| wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: clear(wgpu::Color {
                    r: f64::INFINITY,
                    g: 0.0,
                    b: 0.0,
                    a: 0.0,
                }),
            });
        let attachments = [colour, linear_depth];
        let count = if targets.linear_depth.is_some() { 2 } else { 1 };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene"),
            color_attachments: &attachments[..count],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: targets.depth,
                depth_ops: Some(wgpu::Operations {
                    load: if partial {
                        wgpu::LoadOp::Load
                    } else {
                        wgpu::LoadOp::Clear(1.0)
                    },
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        let (sx, sy, sw, sh) = self.scissor;
        pass.set_bind_group(0, self.group, &[]);
        pass.set_scissor_rect(sx, sy, sw, sh);
        if partial {
            pass.set_pipeline(background);
            pass.draw(0..3, 0..1);
        }
        pass.set_pipeline(scene);
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..self.index_count, 0, 0..1);
    }
}

impl StereoRenderer {
    /// Open the GPU (printing the adapter chosen on stderr), build the pipelines and the remap
    /// tables of both lenses.
    pub fn new(rig: StereoRig, settings: RenderSettings) -> Result<Self, RenderError> {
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
        let gpu = GpuContext::new()?;
        eprintln!("ctwin-render: adapter {}", gpu.describe());
        let device = &gpu.device;
        let scene_shader = device.create_shader_module(wgpu::include_wgsl!("shaders/scene.wgsl"));
        let remap_shader = device.create_shader_module(wgpu::include_wgsl!("shaders/remap.wgsl"));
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
        let remap_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("remap"),
            layout: Some(&layout(&remap_layout)),
            vertex: wgpu::VertexState {
                module: &remap_shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &remap_shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(OUTPUT_FORMAT.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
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
        let make =
            |cam: &ctwin_controller::camera::CameraModel| -> Result<LensTargets, RenderError> {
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
            background_pipelines,
            colour_pipeline,
            msaa_pipelines,
            tissue,
            tissue_sampler,
            catalog: Catalog::committed().map_err(|e| RenderError::Unsupported(e.to_string()))?,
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
            last_depth: [None, None],
            profile: std::env::var_os("CTWIN_PROFILE").is_some(),
        })
    }

    /// The rig.
    pub fn rig(&self) -> &StereoRig {
        &self.rig
    }

    /// The settings.
    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// One line naming the adapter.
    pub fn adapter(&self) -> String {
        self.gpu.describe()
    }

    /// The intermediate (undistorted) view of lens 0 (left) or 1 (right).
    pub fn lens_view(&self, lens: usize) -> &LensView {
        &self.lenses[lens].view
    }

    /// Upload the textures of the scene's markers when the set changed.
    fn prepare_markers(&mut self, scene: &Scene) -> Result<(), RenderError> {
        let mut ids: Vec<u32> = scene.markers.iter().map(|m| m.id).collect();
        ids.sort_unstable();
        ids.dedup();
        if ids.is_empty() {
            ids.push(0);
        }
        if self.markers.as_ref().is_some_and(|m| m.ids == ids) {
            return Ok(());
        }
        let elements = self.catalog.element_set();
        let mut images = Vec::new();
        let mut map = None;
        for &id in &ids {
            let design = self
                .catalog
                .marker(id)
                .map_err(|e| RenderError::Unsupported(e.to_string()))?;
            let (img, m) = render_texture(&elements, &design, self.settings.marker_px_per_mm)
                .map_err(|e| RenderError::Unsupported(e.to_string()))?;
            images.push(img);
            map = Some(m);
        }
        let map = map.expect("at least one marker");
        let (w, h) = (map.width_px, map.height_px);
        let mips = 32 - w.max(h).leading_zeros();
        let tex = texture(
            &self.gpu,
            "markers",
            w,
            h,
            wgpu::TextureFormat::R8Unorm,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            mips,
            ids.len() as u32,
        );
        for (layer, img) in images.iter().enumerate() {
            let mut level = img.clone();
            for mip in 0..mips {
                let (lw, lh) = level.dimensions();
                self.gpu.queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &tex,
                        mip_level: mip,
                        origin: wgpu::Origin3d {
                            x: 0,
                            y: 0,
                            z: layer as u32,
                        },
                        aspect: wgpu::TextureAspect::All,
                    },
                    level.as_raw(),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(lw),
                        rows_per_image: Some(lh),
                    },
                    wgpu::Extent3d {
                        width: lw,
                        height: lh,
                        depth_or_array_layers: 1,
                    },
                );
                // Box-filtered next level (mipmaps for distant markers).
                let (nw, nh) = ((lw / 2).max(1), (lh / 2).max(1));
                level =
                    image::imageops::resize(&level, nw, nh, image::imageops::FilterType::Triangle);
            }
        }
        self.markers = Some(MarkerTextures {
            ids,
            texture: tex,
            map,
        });
        Ok(())
    }

    /// Render `scene` seen from the left lens at `world_t_ll`, over `roi` (the whole image when
    /// `None`); `frame_seed` seeds the sensor noise. With `keep_depth`, the intermediate depth
    /// is read back for ground-truth visibility.
    pub fn render(
        &mut self,
        scene: &Scene,
        world_t_ll: &Pose,
        roi: Option<Roi>,
        frame_seed: u64,
        keep_depth: bool,
    ) -> Result<StereoImages, RenderError> {
        let (w, h) = (self.rig.left.width, self.rig.left.height);
        let roi = roi.unwrap_or(Roi::full(w, h));
        if roi.width == 0 || roi.height == 0 || roi.x + roi.width > w || roi.y + roi.height > h {
            return Err(RenderError::Unsupported(format!(
                "region {roi:?} is not inside the {w}×{h} image"
            )));
        }
        if !world_t_ll.is_finite() {
            return Err(RenderError::Unsupported("camera pose is not finite".into()));
        }
        self.prepare_markers(scene)?;
        let markers = self.markers.as_ref().expect("prepared");
        let layer_of = |id: u32| markers.ids.iter().position(|&i| i == id).unwrap_or(0) as u32;
        let t0 = std::time::Instant::now();
        let mesh = build_scene_mesh(
            scene,
            layer_of,
            markers.map.v0_z_mm * 1e-3,
            markers.map.height_mm * 1e-3,
        );
        let profile = self.profile;
        if profile {
            eprintln!(
                "  mesh {:.1} ms ({} triangles)",
                t0.elapsed().as_secs_f64() * 1e3,
                mesh.indices.len() / 3
            );
        }
        let device = &self.gpu.device;
        let (vertices, indices) = if mesh.indices.is_empty() {
            (
                vec![
                    Vertex {
                        position: [0.0; 3],
                        normal: [0.0, 0.0, 1.0],
                        uv: [0.0; 2],
                        material: 0,
                        layer: 0
                    };
                    3
                ],
                vec![0u32, 0, 0],
            )
        } else {
            (mesh.vertices, mesh.indices)
        };
        let vertex_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("vertices"),
            contents: bytemuck::cast_slice(&vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let index_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("indices"),
            contents: bytemuck::cast_slice(&indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        let tissue_view = self.tissue.create_view(&Default::default());
        let marker_view = markers.texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let world_t_lens = [*world_t_ll, *world_t_ll * self.rig.ll_t_rl];
        // Metering distance for automatic exposure: the nearest marker, else instrument tip.
        let ll_t_world = world_t_ll.inverse();
        let metered_points: Vec<_> = if scene.markers.is_empty() {
            scene
                .instruments
                .iter()
                .map(|i| i.world_t_tip.translation)
                .collect()
        } else {
            scene
                .markers
                .iter()
                .map(|m| m.world_t_wm.translation)
                .collect()
        };
        // A marker's label is its radius nearer than its axis.
        let surface = if scene.markers.is_empty() {
            0.0
        } else {
            ctwin_assets::geometry::RADIUS
        };
        let metered = metered_points
            .iter()
            .map(|p| ll_t_world.transform_point(&(*p).into()).coords.norm() - surface)
            .min_by(f64::total_cmp);
        let exposure = self.settings.light.exposure_at(metered);
        let output = texture(
            &self.gpu,
            "output",
            roi.width,
            roi.height,
            OUTPUT_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            1,
            1,
        );
        let output_view = output.create_view(&Default::default());
        let padded = (roi.width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let mut images = Vec::new();
        for (lens, pose) in world_t_lens.iter().enumerate() {
            let t = &self.lenses[lens];
            let v = &t.view;
            let light = &self.settings.light;
            let view_uniform = ViewUniform {
                lens_from_world: pose_to_glam_mat4(&pose.inverse()).to_cols_array(),
                intrinsics: [v.fx as f32, v.fy as f32, v.cx as f32, v.cy as f32],
                size: [v.width as f32, v.height as f32, NEAR, FAR],
                light: [light.power, light.ambient, exposure, 0.0],
            };
            let s = &self.settings.sensor;
            let cam = &v.camera;
            let remap_uniform = RemapUniform {
                roi: [roi.x as f32, roi.y as f32, w as f32, h as f32],
                taps: [
                    v.scale as f32,
                    s.defocus_px,
                    s.motion_blur_px[0],
                    s.motion_blur_px[1],
                ],
                sensor: [s.read_noise, s.shot_noise, s.vignetting, s.gamma],
                optics: [
                    cam.intrinsics.cx as f32,
                    cam.intrinsics.cy as f32,
                    0.5 * (w as f32).hypot(h as f32),
                    0.0,
                ],
                seed: [frame_seed as u32, (frame_seed >> 32) as u32, lens as u32, 0],
            };
            let view_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("view"),
                contents: bytemuck::bytes_of(&view_uniform),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let remap_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("remap"),
                contents: bytemuck::bytes_of(&remap_uniform),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let scene_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("scene"),
                layout: &self.scene_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: view_buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(&marker_view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::Sampler(&self.marker_sampler),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: wgpu::BindingResource::TextureView(&tissue_view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 4,
                        resource: wgpu::BindingResource::Sampler(&self.tissue_sampler),
                    },
                ],
            });
            let colour_view = t.colour.create_view(&Default::default());
            let lut_view = t.lut.create_view(&Default::default());
            let remap_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("remap"),
                layout: &self.remap_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: remap_buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(&lut_view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::TextureView(&colour_view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: wgpu::BindingResource::Sampler(&self.linear_sampler),
                    },
                ],
            });
            let grow = v.scale as f64 * s.blur_reach_px();
            let (sx, sy, sw, sh) = if roi == Roi::full(w, h) {
                (0, 0, v.width, v.height)
            } else {
                v.source_box(&roi, grow)
            };
            let mut encoder = device.create_command_encoder(&Default::default());
            // A region clears only its source box (by the background pipeline below); a full
            // frame clears the whole targets.
            let partial = (sx, sy, sw, sh) != (0, 0, v.width, v.height);
            let linear_view = keep_depth.then(|| t.linear_depth.create_view(&Default::default()));
            let targets = SceneTargets {
                colour: &colour_view,
                resolve: None,
                depth: &t.depth.create_view(&Default::default()),
                linear_depth: linear_view.as_ref(),
            };
            let draw = SceneDraw {
                group: &scene_group,
                vertices: &vertex_buffer,
                indices: &index_buffer,
                index_count: indices.len() as u32,
                scissor: (sx, sy, sw, sh),
                partial,
            };
            match (&t.msaa, &self.msaa_pipelines) {
                (Some((colour_ms, depth_ms)), Some(msaa)) => {
                    // The truth's linear depth is drawn single-sampled (an average of depths
                    // across an edge is no surface's depth); the MSAA pass then resolves over
                    // its colour.
                    if keep_depth {
                        let (background, scene) =
                            (&self.background_pipelines[0], &self.scene_pipeline);
                        draw.encode(&mut encoder, &targets, background, scene);
                    }
                    let ms_targets = SceneTargets {
                        colour: &colour_ms.create_view(&Default::default()),
                        resolve: Some(&colour_view),
                        depth: &depth_ms.create_view(&Default::default()),
                        linear_depth: None,
                    };
                    draw.encode(&mut encoder, &ms_targets, &msaa.background, &msaa.scene);
                }
                _ => {
                    let (background, scene) = if keep_depth {
                        (&self.background_pipelines[0], &self.scene_pipeline)
                    } else {
                        (&self.background_pipelines[1], &self.colour_pipeline)
                    };
                    draw.encode(&mut encoder, &targets, background, scene);
                }
            }
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("remap"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &output_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    ..Default::default()
                });
                pass.set_pipeline(&self.remap_pipeline);
                pass.set_bind_group(0, &remap_group, &[]);
                pass.draw(0..3, 0..1);
            }
            let readback = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("read-back"),
                size: (padded * roi.height) as u64,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            });
            encoder.copy_texture_to_buffer(
                output.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: &readback,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(padded),
                        rows_per_image: Some(roi.height),
                    },
                },
                wgpu::Extent3d {
                    width: roi.width,
                    height: roi.height,
                    depth_or_array_layers: 1,
                },
            );
            let depth_padded = (v.width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
                * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
            let depth_readback = keep_depth.then(|| {
                let b = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("depth read-back"),
                    size: (depth_padded * v.height) as u64,
                    usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                    mapped_at_creation: false,
                });
                encoder.copy_texture_to_buffer(
                    t.linear_depth.as_image_copy(),
                    wgpu::TexelCopyBufferInfo {
                        buffer: &b,
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: 0,
                            bytes_per_row: Some(depth_padded),
                            rows_per_image: Some(v.height),
                        },
                    },
                    wgpu::Extent3d {
                        width: v.width,
                        height: v.height,
                        depth_or_array_layers: 1,
                    },
                );
                b
            });
            let t1 = std::time::Instant::now();
            self.gpu.queue.submit([encoder.finish()]);
            let bytes = self.gpu.read_buffer(&readback)?;
            if profile {
                eprintln!(
                    "  lens {lens}: GPU {:.1} ms",
                    t1.elapsed().as_secs_f64() * 1e3
                );
            }
            let t2 = std::time::Instant::now();
            let mut img = RgbImage::new(roi.width, roi.height);
            for (y, row) in bytes
                .chunks(padded as usize)
                .take(roi.height as usize)
                .enumerate()
            {
                for x in 0..roi.width as usize {
                    img.put_pixel(
                        x as u32,
                        y as u32,
                        image::Rgb([row[4 * x], row[4 * x + 1], row[4 * x + 2]]),
                    );
                }
            }
            if profile {
                eprintln!(
                    "  lens {lens}: convert {:.1} ms",
                    t2.elapsed().as_secs_f64() * 1e3
                );
            }
            images.push(img);
            self.last_depth[lens] = match depth_readback {
                Some(b) => {
                    let raw = self.gpu.read_buffer(&b)?;
                    let mut depth = Vec::with_capacity((v.width * v.height) as usize);
                    for row in raw.chunks(depth_padded as usize).take(v.height as usize) {
                        depth.extend(
                            bytemuck::cast_slice::<u8, f32>(&row[..(v.width * 4) as usize])
                                .iter()
                                .copied(),
                        );
                    }
                    Some(depth)
                }
                None => None,
            };
        }
        let right = images.pop().expect("two lenses");
        let left = images.pop().expect("two lenses");
        Ok(StereoImages { roi, left, right })
    }
}
