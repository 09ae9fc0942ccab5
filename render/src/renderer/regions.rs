//! The closed loop's frame: each lens renders its own region (a camera's region read-out) as
//! grey, with everything set up once and reused.
//!
//! Against [`StereoRenderer::render`] (whole frames, colour, ground truth, MSAA), this path
//! keeps grow-only vertex, index, output and read-back buffers, and per part (one marker's
//! region) an intermediate target the size of its box with its uniforms and bind groups
//! ([`parts`](super::parts)); both lenses and every part go in one submission with one wait,
//! and only the regions' grey pixels come back. No pass touches a whole-frame target.

use super::parts::{PartBindings, PartTarget, grown};
use super::reuse::{copy_to_buffer, remap_pass};
use super::*;

/// One lens's region of a frame, as grey.
#[derive(Clone, Debug, PartialEq)]
pub struct GreyRegion {
    /// Where in the frame.
    pub roi: Roi,
    /// Row-major Rec. 601 luma of the encoded colour (8 bit), `roi.width × roi.height`.
    pub pixels: Vec<u8>,
}

/// Both lenses' regions of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct StereoRegions {
    /// Left lens.
    pub left: GreyRegion,
    /// Right lens.
    pub right: GreyRegion,
}

/// The output and read-back of one lens, resized when a frame needs more (or much less), and
/// its parts' intermediate targets.
pub(super) struct RegionLens {
    output: wgpu::Texture,
    output_view: wgpu::TextureView,
    output_capacity: (u32, u32),
    readback: wgpu::Buffer,
    parts: Vec<PartTarget>,
}

/// Everything the region path reuses (beside the mesh buffers both paths share).
pub(super) struct RegionResources {
    lenses: [RegionLens; 2],
    /// The marker upload the bind groups were built with.
    markers_built: u64,
    grey_pipeline: wgpu::RenderPipeline,
    /// Whether a part draws only the mesh's runs that reach it ([`culling`](super::culling));
    /// off only to show, in a test, that the images are the same either way.
    cull: bool,
}

/// `source` grown to start on even texels: fragments shade in 2×2 quads, whose texture
/// derivatives (and so the label's filtering) must be those of the whole image.
fn quad_aligned((x, y, w, h): (u32, u32, u32, u32)) -> (u32, u32, u32, u32) {
    let (ax, ay) = (x & !1, y & !1);
    (ax, ay, w + (x - ax), h + (y - ay))
}

/// Bytes per row of a read-back of `width` one-byte texels.
fn padded_row(width: u32) -> u32 {
    width.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

impl RegionLens {
    fn new(gpu: &GpuContext) -> Self {
        let (output, output_view, readback) = Self::outputs(gpu, (64, 64));
        Self {
            output,
            output_view,
            output_capacity: (64, 64),
            readback,
            parts: Vec::new(),
        }
    }

    fn outputs(
        gpu: &GpuContext,
        (w, h): (u32, u32),
    ) -> (wgpu::Texture, wgpu::TextureView, wgpu::Buffer) {
        let output = texture(
            gpu,
            "region-grey",
            w,
            h,
            GREY_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            1,
            1,
        );
        let view = output.create_view(&Default::default());
        let readback = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("region read-back"),
            size: (padded_row(w) * h) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        (output, view, readback)
    }

    /// Make room for an output of `out` pixels.
    fn reserve(&mut self, gpu: &GpuContext, out: (u32, u32)) {
        let cap = (
            grown(out.0, self.output_capacity.0),
            grown(out.1, self.output_capacity.1),
        );
        if cap != self.output_capacity {
            (self.output, self.output_view, self.readback) = Self::outputs(gpu, cap);
            self.output_capacity = cap;
        }
    }
}

/// One lens's regions of a frame as the encoder draws them: each part's scene pass into its
/// own target, their remap into the lens's grey output, and the copy to its read-back.
struct LensRegionDraw<'a> {
    lens: &'a LensTargets,
    blur_reach_px: f64,
    parts: &'a [Roi],
    /// Their bounding box: the lens's region.
    roi: &'a Roi,
    uniforms: (ViewUniform, RemapUniform),
    mesh: &'a super::reuse::MeshBuffers,
    cull: bool,
    colour_pipeline: &'a wgpu::RenderPipeline,
    grey_pipeline: &'a wgpu::RenderPipeline,
}

impl LensRegionDraw<'_> {
    fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        r: &mut RegionLens,
        bindings: &PartBindings<'_>,
    ) {
        let (t, roi, gpu) = (self.lens, self.roi, bindings.gpu);
        let v = &t.view;
        // The box holds the blur's taps and the supersampling filter's (half a sample
        // each side, and the bilinear neighbour).
        let grow = v.scale as f64 * self.blur_reach_px + 0.5 * v.scale as f64 + 1.0;
        r.reserve(gpu, (roi.width, roi.height));
        while r.parts.len() < self.parts.len() {
            r.parts.push(PartTarget::new(gpu));
        }
        let lut_view = t.lut.create_view(&Default::default());
        let (vertices, indices, index_count) = self.mesh.slices();
        let mut ranges = Vec::new();
        for (part, target) in self.parts.iter().zip(&mut r.parts) {
            let source = quad_aligned(v.source_box(part, grow));
            target.reserve(gpu, (source.2, source.3));
            let view = target.write_uniforms(gpu, v, self.uniforms, source);
            if self.cull {
                self.mesh.ranges_reaching(&view, &mut ranges);
            } else {
                ranges.clear();
                ranges.push(0..index_count);
            }
            target.groups(bindings, &lut_view);
            let slices = (&vertices, &indices);
            target.encode_scene(encoder, self.colour_pipeline, slices, &ranges, source);
        }
        {
            let mut pass = remap_pass(encoder, "region remap", &r.output_view);
            pass.set_viewport(0.0, 0.0, roi.width as f32, roi.height as f32, 0.0, 1.0);
            pass.set_pipeline(self.grey_pipeline);
            for (part, target) in self.parts.iter().zip(&r.parts) {
                pass.set_bind_group(0, target.remap_group(), &[]);
                pass.set_scissor_rect(part.x - roi.x, part.y - roi.y, part.width, part.height);
                pass.draw(0..3, 0..1);
            }
        }
        let size = (roi.width, roi.height);
        copy_to_buffer(encoder, &r.output, &r.readback, padded_row(roi.width), size);
    }
}

impl StereoRenderer {
    /// Each lens's region: its parts' bounding box. Refused: a part outside the image, a
    /// lens without parts, MSAA (the region path draws without it), a camera pose not finite.
    fn region_boxes(&self, parts: [&[Roi]; 2], world_t_ll: &Pose) -> Result<[Roi; 2], RenderError> {
        let (w, h) = (self.rig.left.width, self.rig.left.height);
        for roi in parts.iter().flat_map(|p| p.iter()) {
            if roi.width == 0 || roi.height == 0 || roi.x + roi.width > w || roi.y + roi.height > h
            {
                return Err(RenderError::Unsupported(format!(
                    "region {roi:?} is not inside the {w}×{h} image"
                )));
            }
        }
        let bounds = |p: &[Roi]| {
            let first = p.first()?;
            Some(p.iter().skip(1).fold(*first, |u, r| u.union(r)))
        };
        let (Some(left_box), Some(right_box)) = (bounds(parts[0]), bounds(parts[1])) else {
            return Err(RenderError::Unsupported(
                "every lens needs at least one region".into(),
            ));
        };
        if self.settings.msaa_samples > 1 {
            return Err(RenderError::Unsupported(
                "region frames are drawn without MSAA; use render()".into(),
            ));
        }
        if !world_t_ll.is_finite() {
            return Err(RenderError::Unsupported("camera pose is not finite".into()));
        }
        Ok([left_box, right_box])
    }

    fn region_resources(&mut self) -> &mut RegionResources {
        if self.regions.is_none() {
            let device = &self.gpu.device;
            let remap_shader =
                device.create_shader_module(wgpu::include_wgsl!("../shaders/remap.wgsl"));
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: None,
                bind_group_layouts: &[Some(&self.remap_layout)],
                immediate_size: 0,
            });
            let grey_pipeline = super::setup::remap_pipeline(
                device,
                &layout,
                &remap_shader,
                "remap-grey",
                "fs_grey",
                GREY_FORMAT,
            );
            self.regions = Some(RegionResources {
                lenses: [RegionLens::new(&self.gpu), RegionLens::new(&self.gpu)],
                markers_built: u64::MAX,
                grey_pipeline,
                cull: true,
            });
        }
        let uploads = self.marker_uploads;
        let resources = self.regions.as_mut().expect("made above");
        // Bind groups built with an older marker texture are stale.
        if resources.markers_built != uploads {
            resources
                .lenses
                .iter_mut()
                .flat_map(|l| l.parts.iter_mut())
                .for_each(PartTarget::forget_groups);
            resources.markers_built = uploads;
        }
        resources
    }

    /// Render `scene` from the left lens at `world_t_ll` over `regions` (left, right: each
    /// lens its own), as grey; `frame_seed` seeds the sensor noise. The pixels equal the luma
    /// of the same pixels of [`render`](Self::render) to the rounding of one 8-bit step, but
    /// for the rare one whose sample centre lies on a triangle edge. Without MSAA only (the
    /// closed loop's setting); ground truth comes from `render`.
    pub fn render_regions(
        &mut self,
        scene: &Scene,
        world_t_ll: &Pose,
        regions: [Roi; 2],
        frame_seed: u64,
    ) -> Result<StereoRegions, RenderError> {
        self.render_region_parts(
            scene,
            world_t_ll,
            [&regions[..1], &regions[1..]],
            frame_seed,
        )
    }

    /// As [`render_regions`](Self::render_regions), each lens drawing only its `parts` (one
    /// per marker, say): its region is their bounding box, and what lies outside every part
    /// is black, undrawn. Two markers far apart cost their own regions, not the whole span.
    pub fn render_region_parts(
        &mut self,
        scene: &Scene,
        world_t_ll: &Pose,
        parts: [&[Roi]; 2],
        frame_seed: u64,
    ) -> Result<StereoRegions, RenderError> {
        let regions = self.region_boxes(parts, world_t_ll)?;
        let _span = tracing::debug_span!(
            "render_regions",
            left = ?(regions[0].width, regions[0].height, parts[0].len()),
            right = ?(regions[1].width, regions[1].height, parts[1].len()),
        )
        .entered();
        self.prepare_markers(scene)?;
        self.upload_mesh(scene);
        let uniforms =
            self.stereo_uniforms(scene, world_t_ll, [&regions[0], &regions[1]], frame_seed);
        self.region_resources();
        let resources = self.regions.as_mut().expect("made above");
        let gpu = &self.gpu;
        let markers = self.markers.as_ref().expect("prepared");
        let marker_view = markers.texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let tissue_view = self.tissue.create_view(&Default::default());
        let bindings = PartBindings {
            gpu,
            scene_layout: &self.scene_layout,
            remap_layout: &self.remap_layout,
            markers: &marker_view,
            marker_sampler: &self.marker_sampler,
            tissue: &tissue_view,
            tissue_sampler: &self.tissue_sampler,
            linear_sampler: &self.linear_sampler,
        };
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        let s = &self.settings.sensor;
        for (lens, roi) in regions.iter().enumerate() {
            let draw = LensRegionDraw {
                lens: &self.lenses[lens],
                blur_reach_px: s.blur_reach_px(),
                parts: parts[lens],
                roi,
                uniforms: uniforms[lens],
                mesh: &self.mesh,
                cull: resources.cull,
                colour_pipeline: &self.colour_pipeline,
                grey_pipeline: &resources.grey_pipeline,
            };
            draw.encode(&mut encoder, &mut resources.lenses[lens], &bindings);
        }
        let bytes = {
            let _gpu = tracing::debug_span!("gpu").entered();
            gpu.queue.submit([encoder.finish()]);
            let [left, right] = &resources.lenses;
            gpu.read_buffers(&[&left.readback, &right.readback])?
        };
        let unpad = |raw: &[u8], roi: &Roi| GreyRegion {
            roi: *roi,
            pixels: raw
                .chunks(padded_row(roi.width) as usize)
                .take(roi.height as usize)
                .flat_map(|row| row[..roi.width as usize].iter().copied())
                .collect(),
        };
        Ok(StereoRegions {
            left: unpad(&bytes[0], &regions[0]),
            right: unpad(&bytes[1], &regions[1]),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::example_scene;

    /// The marker's part, one on the tissue beside it, one at the image's corner.
    fn parts() -> Vec<Roi> {
        let roi = |x, y, width, height| Roi {
            x,
            y,
            width,
            height,
        };
        vec![
            roi(860, 460, 200, 200),
            roi(300, 700, 120, 90),
            roi(0, 0, 64, 48),
        ]
    }

    #[test]
    fn parts_drawing_only_the_runs_that_reach_them_draw_the_same_pixels() {
        for supersampling in [1, 2] {
            let settings = RenderSettings {
                supersampling,
                ..RenderSettings::default()
            };
            let mut r = StereoRenderer::new(StereoRig::default_endoscope(), settings).unwrap();
            let scene = example_scene(3, true);
            let parts = parts();
            let mut draw = |cull: bool| {
                r.region_resources().cull = cull;
                r.render_region_parts(&scene, &Pose::identity(), [&parts, &parts[..2]], 5)
                    .unwrap()
            };
            let culled = draw(true);
            let whole = draw(false);
            assert!(
                culled.left.pixels.iter().any(|&p| p > 50),
                "something drawn"
            );
            assert_eq!(culled, whole, "supersampling {supersampling}");
        }
    }
}
