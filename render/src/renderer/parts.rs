//! The intermediate targets of a region frame: one per part (a marker's region) and lens, the
//! size of that part's box of the intermediate image, with the projection offset to match.
//!
//! The whole-frame intermediate image at 2×2 supersampling is ~4000×2300 texels of colour and
//! depth; drawing a 300-px region into it, scissored, still made lavapipe touch and clear
//! whole-frame targets in every pass. A part's own target holds its box and nothing else:
//! the scene pass clears and draws only those texels and the remap reads them with the box's
//! origin subtracted (`RemapUniform::source`). The box already holds every tap the remap
//! takes (the blur's reach and the supersampling filter's footprint), so nothing outside it
//! is ever read.
//!
//! An earlier attempt kept the whole-frame projection and shrank the viewport instead; lavapipe
//! then spent seconds on triangles reaching far outside so small a viewport. Offsetting the
//! principal point keeps the viewport the target's own, so the clipper sees what it always
//! sees: triangles against a viewport of ordinary size.

use super::*;

/// One part's intermediate target and its uniforms and bind groups, kept between frames and
/// grown (or shrunk when much too large) as boxes change.
pub(super) struct PartTarget {
    colour: wgpu::Texture,
    colour_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    capacity: (u32, u32),
    view_uniform: wgpu::Buffer,
    remap_uniform: wgpu::Buffer,
    /// Scene and remap bind groups, made again when the target or the markers change.
    groups: Option<(wgpu::BindGroup, wgpu::BindGroup)>,
}

/// The size a target of `have` texels should have for `need`: kept while it holds `need` and
/// is not more than twice as large (a pass clears its whole target), else `need` rounded up
/// so that a moving box rarely changes it.
pub(super) fn grown(need: u32, have: u32) -> u32 {
    if need <= have && 2 * need >= have {
        have
    } else {
        need.div_ceil(32) * 32
    }
}

impl PartTarget {
    pub(super) fn new(gpu: &GpuContext) -> Self {
        let uniform = |label, size: usize| {
            gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let capacity = (64, 64);
        let (colour, colour_view, depth_view) = Self::targets(gpu, capacity);
        Self {
            colour,
            colour_view,
            depth_view,
            capacity,
            view_uniform: uniform("part view", std::mem::size_of::<ViewUniform>()),
            remap_uniform: uniform("part remap", std::mem::size_of::<RemapUniform>()),
            groups: None,
        }
    }

    fn targets(
        gpu: &GpuContext,
        (w, h): (u32, u32),
    ) -> (wgpu::Texture, wgpu::TextureView, wgpu::TextureView) {
        let colour = texture(
            gpu,
            "part colour",
            w,
            h,
            COLOUR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            1,
            1,
        );
        let depth = texture(
            gpu,
            "part depth",
            w,
            h,
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
            1,
            1,
        );
        let colour_view = colour.create_view(&Default::default());
        let depth_view = depth.create_view(&Default::default());
        (colour, colour_view, depth_view)
    }

    /// Make room for a box of `need` texels (its bind groups go when its target does).
    pub(super) fn reserve(&mut self, gpu: &GpuContext, need: (u32, u32)) {
        let cap = (
            grown(need.0, self.capacity.0),
            grown(need.1, self.capacity.1),
        );
        if cap != self.capacity {
            (self.colour, self.colour_view, self.depth_view) = Self::targets(gpu, cap);
            self.capacity = cap;
            self.groups = None;
        }
    }

    /// Forget the bind groups (the marker textures changed).
    pub(super) fn forget_groups(&mut self) {
        self.groups = None;
    }

    /// Write this frame's uniforms: the lens's, with the principal point moved to the box's
    /// corner and the image the box's size (scene), and the box's origin (remap). The scene's
    /// comes back.
    pub(super) fn write_uniforms(
        &self,
        gpu: &GpuContext,
        lens_view: &LensView,
        (view, remap): (ViewUniform, RemapUniform),
        source: (u32, u32, u32, u32),
    ) -> ViewUniform {
        let (sx, sy, sw, sh) = source;
        let mut view = view;
        view.intrinsics[2] = (lens_view.cx - sx as f64) as f32;
        view.intrinsics[3] = (lens_view.cy - sy as f64) as f32;
        view.size[0] = sw as f32;
        view.size[1] = sh as f32;
        let mut remap = remap;
        remap.source = [sx as f32, sy as f32, 0.0, 0.0];
        gpu.queue
            .write_buffer(&self.view_uniform, 0, bytemuck::bytes_of(&view));
        gpu.queue
            .write_buffer(&self.remap_uniform, 0, bytemuck::bytes_of(&remap));
        view
    }

    /// The scene and remap bind groups, made on first use.
    pub(super) fn groups(
        &mut self,
        renderer: &PartBindings<'_>,
        lut: &wgpu::TextureView,
    ) -> &(wgpu::BindGroup, wgpu::BindGroup) {
        if self.groups.is_none() {
            let device = &renderer.gpu.device;
            let entry = |binding, resource| wgpu::BindGroupEntry { binding, resource };
            let scene = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("part scene"),
                layout: renderer.scene_layout,
                entries: &[
                    entry(0, self.view_uniform.as_entire_binding()),
                    entry(1, wgpu::BindingResource::TextureView(renderer.markers)),
                    entry(2, wgpu::BindingResource::Sampler(renderer.marker_sampler)),
                    entry(3, wgpu::BindingResource::TextureView(renderer.tissue)),
                    entry(4, wgpu::BindingResource::Sampler(renderer.tissue_sampler)),
                ],
            });
            let remap = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("part remap"),
                layout: renderer.remap_layout,
                entries: &[
                    entry(0, self.remap_uniform.as_entire_binding()),
                    entry(1, wgpu::BindingResource::TextureView(lut)),
                    entry(2, wgpu::BindingResource::TextureView(&self.colour_view)),
                    entry(3, wgpu::BindingResource::Sampler(renderer.linear_sampler)),
                ],
            });
            self.groups = Some((scene, remap));
        }
        self.groups.as_ref().expect("made above")
    }

    /// The scene pass of this part: clear the box's target, draw into it the mesh's index
    /// `ranges` (those that reach it).
    pub(super) fn encode_scene(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::RenderPipeline,
        mesh: (&wgpu::BufferSlice<'_>, &wgpu::BufferSlice<'_>),
        ranges: &[std::ops::Range<u32>],
        source: (u32, u32, u32, u32),
    ) {
        let (_, _, sw, sh) = source;
        let (vertices, indices) = mesh;
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("part scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &self.colour_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(BACKGROUND),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        let (scene_group, _) = self.groups.as_ref().expect("groups made before encoding");
        pass.set_viewport(0.0, 0.0, sw as f32, sh as f32, 0.0, 1.0);
        pass.set_scissor_rect(0, 0, sw, sh);
        pass.set_bind_group(0, scene_group, &[]);
        pass.set_pipeline(pipeline);
        pass.set_vertex_buffer(0, *vertices);
        pass.set_index_buffer(*indices, wgpu::IndexFormat::Uint32);
        for range in ranges {
            pass.draw_indexed(range.clone(), 0, 0..1);
        }
    }

    /// The remap bind group (after [`groups`](Self::groups)).
    pub(super) fn remap_group(&self) -> &wgpu::BindGroup {
        &self.groups.as_ref().expect("groups made before encoding").1
    }
}

/// What a part's bind groups bind besides its own buffers and target.
pub(super) struct PartBindings<'a> {
    pub gpu: &'a GpuContext,
    pub scene_layout: &'a wgpu::BindGroupLayout,
    pub remap_layout: &'a wgpu::BindGroupLayout,
    pub markers: &'a wgpu::TextureView,
    pub marker_sampler: &'a wgpu::Sampler,
    pub tissue: &'a wgpu::TextureView,
    pub tissue_sampler: &'a wgpu::Sampler,
    pub linear_sampler: &'a wgpu::Sampler,
}

#[cfg(test)]
mod tests {
    use super::grown;

    #[test]
    fn targets_grow_with_the_box_and_shrink_when_twice_too_large() {
        assert_eq!(grown(100, 64), 128);
        assert_eq!(grown(100, 128), 128);
        assert_eq!(grown(64, 128), 128);
        assert_eq!(grown(60, 128), 64);
        assert_eq!(grown(1, 64), 32);
    }
}
