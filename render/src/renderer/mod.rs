//! The stereo renderer: scene pass into an undistorted intermediate image per lens, then a
//! remap pass through the lens model and the sensor, then read-back.
//!
//! Split by job: [`setup`] builds the pipelines, targets and remap tables once, [`markers`]
//! uploads the marker textures a scene needs, [`frame`] renders one stereo frame.

mod culling;
mod frame;
mod markers;
mod parts;
mod regions;
mod remade;
mod reuse;
mod setup;

pub use regions::{GreyRegion, StereoRegions};
pub use remade::RemadeRenderer;

use crate::mesh::{Vertex, build_scene_mesh};
pub use crate::roi::Roi;
use crate::scene::Scene;
use crate::settings::RenderSettings;
use crate::view::LensView;
use crate::{GpuContext, RenderError};
use ctwin_assets::catalog::Catalog;
use ctwin_assets::texture::{TextureMap, render_texture};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::pose::pose_to_glam_mat4;
use image::RgbImage;

/// Near and far planes of the scene pass (m).
const NEAR: f32 = 1e-3;
const FAR: f32 = 2.0;
const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const LINEAR_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
const OUTPUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const GREY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
/// What no surface covers (dark, slightly red, as the inside of a body cavity).
const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.01,
    g: 0.005,
    b: 0.005,
    a: 1.0,
};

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
    source: [f32; 4],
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
    /// Marker texture uploads so far (bind groups built with an older one are stale).
    marker_uploads: u64,
    /// What the region path reuses, made on its first frame.
    regions: Option<regions::RegionResources>,
    catalog: Catalog,
    /// The scene's mesh buffers, shared by both paths.
    mesh: reuse::MeshBuffers,
    /// What the whole-frame path reuses.
    frame: reuse::FrameResources,
    /// The blur reach (px) the intermediate images were sized for.
    built_blur_reach_px: f64,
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

impl StereoRenderer {
    /// The rig.
    pub fn rig(&self) -> &StereoRig {
        &self.rig
    }

    /// The settings.
    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// Change the sensor's effects (noise, blur) from the next frame on. A blur that reaches
    /// further than the one the renderer was built with needs wider intermediate images: that
    /// is refused (build a new renderer).
    pub fn set_sensor(&mut self, sensor: crate::SensorSettings) -> Result<(), RenderError> {
        let built_for = self
            .settings
            .sensor
            .blur_reach_px()
            .max(self.built_blur_reach_px);
        if sensor.blur_reach_px() > built_for {
            return Err(RenderError::Unsupported(format!(
                "a blur reaching {:.1} px; this renderer was built for {built_for:.1} px",
                sensor.blur_reach_px()
            )));
        }
        self.settings.sensor = sensor;
        Ok(())
    }

    /// Draw with `settings` from the next frame on, as a renderer made for them draws, keeping
    /// the device, the pipelines, the samplers and the tissue texture: the sensor's and the
    /// light's settings are uniforms; a blur of another reach re-makes each lens's targets
    /// (the intermediate image is sized for the reach) and whatever refers to them; another
    /// marker resolution uploads the markers again. Refused: settings out of range, and
    /// another supersampling, MSAA or marker anisotropy (the pipelines and the markers'
    /// sampler are built for them; make a new renderer).
    pub fn set_settings(&mut self, settings: RenderSettings) -> Result<(), RenderError> {
        setup::check_settings(&settings)?;
        if settings.marker_anisotropy != self.settings.marker_anisotropy {
            return Err(RenderError::Unsupported(format!(
                "marker anisotropy {} in place of {}: the sampler is made with the renderer; make a new one",
                settings.marker_anisotropy, self.settings.marker_anisotropy
            )));
        }
        if settings.supersampling != self.settings.supersampling
            || settings.msaa_samples != self.settings.msaa_samples
        {
            return Err(RenderError::Unsupported(format!(
                "{}×{} supersampling and {} MSAA samples in place of {}×{} and {}: make a new renderer",
                settings.supersampling,
                settings.supersampling,
                settings.msaa_samples,
                self.settings.supersampling,
                self.settings.supersampling,
                self.settings.msaa_samples
            )));
        }
        let reach = settings.sensor.blur_reach_px();
        if reach != self.built_blur_reach_px {
            self.lenses = [
                setup::lens_targets(&self.gpu, &self.rig.left, &settings)?,
                setup::lens_targets(&self.gpu, &self.rig.right, &settings)?,
            ];
            self.built_blur_reach_px = reach;
            // Both paths' bind groups, outputs and read-backs were made for the old targets.
            self.frame = reuse::FrameResources::new(&self.gpu);
            self.regions = None;
            self.last_depth = [None, None];
        }
        if settings.marker_px_per_mm != self.settings.marker_px_per_mm {
            self.markers = None;
        }
        self.settings = settings;
        Ok(())
    }

    /// The GPU it draws on.
    pub fn gpu(&self) -> &GpuContext {
        &self.gpu
    }

    /// One line naming the adapter.
    pub fn adapter(&self) -> String {
        self.gpu.describe()
    }

    /// The intermediate (undistorted) view of lens 0 (left) or 1 (right).
    pub fn lens_view(&self, lens: usize) -> &LensView {
        &self.lenses[lens].view
    }

    /// Both lenses' scene and remap uniforms for a frame of `scene` from the left lens at
    /// `world_t_ll`, each lens's output being its region of `rois` (whole frames and regions
    /// alike), exposed for the scene's metering distance.
    fn stereo_uniforms(
        &self,
        scene: &Scene,
        world_t_ll: &Pose,
        rois: [&Roi; 2],
        frame_seed: u64,
    ) -> [(ViewUniform, RemapUniform); 2] {
        let exposure = self
            .settings
            .light
            .exposure_at(metering_distance(scene, world_t_ll));
        let world_t_lens = [*world_t_ll, *world_t_ll * self.rig.ll_t_rl];
        std::array::from_fn(|lens| {
            self.lens_uniforms(lens, &world_t_lens[lens], exposure, rois[lens], frame_seed)
        })
    }

    /// Lens `lens`'s scene and remap uniforms for a frame drawn from `world_t_lens` at
    /// `exposure`, its output being region `roi` of the frame (whole frames and regions alike).
    fn lens_uniforms(
        &self,
        lens: usize,
        world_t_lens: &Pose,
        exposure: f32,
        roi: &Roi,
        frame_seed: u64,
    ) -> (ViewUniform, RemapUniform) {
        let (w, h) = (self.rig.left.width, self.rig.left.height);
        let v = &self.lenses[lens].view;
        let light = &self.settings.light;
        let s = &self.settings.sensor;
        let cam = &v.camera;
        let view_uniform = ViewUniform {
            lens_from_world: pose_to_glam_mat4(&world_t_lens.inverse()).to_cols_array(),
            intrinsics: [v.fx as f32, v.fy as f32, v.cx as f32, v.cy as f32],
            size: [v.width as f32, v.height as f32, NEAR, FAR],
            light: [light.power, light.ambient, exposure, 0.0],
        };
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
            source: [0.0; 4],
        };
        (view_uniform, remap_uniform)
    }

    /// The scene's mesh, never empty (a degenerate triangle stands in for nothing), and its
    /// index count.
    fn scene_mesh(&self, scene: &Scene) -> (crate::mesh::Mesh, u32) {
        let markers = self.markers.as_ref().expect("prepared");
        let layer_of = |id: u32| markers.ids.iter().position(|&i| i == id).unwrap_or(0) as u32;
        let mut mesh = build_scene_mesh(
            scene,
            layer_of,
            markers.map.v0_z_mm * 1e-3,
            markers.map.height_mm * 1e-3,
        );
        if mesh.indices.is_empty() {
            mesh.vertices = vec![
                Vertex {
                    position: [0.0; 3],
                    normal: [0.0, 0.0, 1.0],
                    uv: [0.0; 2],
                    material: 0,
                    layer: 0,
                };
                3
            ];
            mesh.indices = vec![0, 0, 0];
        }
        let count = mesh.indices.len() as u32;
        (mesh, count)
    }
}

/// The distance (m) automatic exposure meters at: the nearest marker's label (its radius
/// nearer than its axis), else the nearest instrument tip; `None` when there is neither.
fn metering_distance(scene: &Scene, world_t_ll: &Pose) -> Option<f64> {
    let ll_t_world = world_t_ll.inverse();
    let (points, surface): (Vec<_>, f64) = if scene.markers.is_empty() {
        let tips = scene.instruments.iter().map(|i| i.world_t_tip.translation);
        (tips.collect(), 0.0)
    } else {
        let markers = scene.markers.iter().map(|m| m.world_t_wm.translation);
        (markers.collect(), ctwin_assets::geometry::RADIUS)
    };
    points
        .iter()
        .map(|p| ll_t_world.transform_point(&(*p).into()).coords.norm() - surface)
        .min_by(f64::total_cmp)
}
