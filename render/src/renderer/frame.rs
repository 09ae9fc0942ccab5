//! One stereo frame: the scene pass of each lens into its intermediate image (a region's
//! box only, when a region is asked), the remap through the lens model and the sensor, and
//! the read-back.

use super::reuse::{copy_to_buffer, padded_rgba_row, readback_buffer, remap_pass};
use super::*;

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
    vertices: wgpu::BufferSlice<'a>,
    indices: wgpu::BufferSlice<'a>,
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
            ops: clear(BACKGROUND),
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
        pass.set_vertex_buffer(0, self.vertices);
        pass.set_index_buffer(self.indices, wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..self.index_count, 0, 0..1);
    }
}

impl StereoRenderer {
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
        self.render_frame(scene, world_t_ll, roi, frame_seed, keep_depth, None)
            .map(|images| images.expect("read back without targets"))
    }

    /// The whole frame of both lenses drawn into `targets` (left, right) on the GPU and not
    /// read back: for a window that shows the frames as textures of the same device. Each
    /// target must be a view of an `Rgba8Unorm` texture of the rig's size made with
    /// `RENDER_ATTACHMENT` (and whatever use the caller makes of it).
    pub fn render_into(
        &mut self,
        scene: &Scene,
        world_t_ll: &Pose,
        frame_seed: u64,
        targets: [&wgpu::TextureView; 2],
    ) -> Result<(), RenderError> {
        self.render_frame(scene, world_t_ll, None, frame_seed, false, Some(targets))
            .map(|_| ())
    }

    /// [`render`](Self::render), or [`render_into`](Self::render_into) when `targets` are
    /// given (then `None` comes back): per lens its scene pass, its remap through the lens
    /// and the sensor, and its read-back, on the resources kept between frames.
    fn render_frame(
        &mut self,
        scene: &Scene,
        world_t_ll: &Pose,
        roi: Option<Roi>,
        frame_seed: u64,
        keep_depth: bool,
        into: Option<[&wgpu::TextureView; 2]>,
    ) -> Result<Option<StereoImages>, RenderError> {
        let _frame = tracing::debug_span!("render_frame", keep_depth).entered();
        let roi = self.whole_frame_roi(roi, world_t_ll)?;
        self.prepare_markers(scene)?;
        self.upload_mesh(scene);
        self.frame_groups();
        let uniforms = self.stereo_uniforms(scene, world_t_ll, [&roi, &roi], frame_seed);
        if into.is_none() {
            self.frame.output_for(&self.gpu, (roi.width, roi.height));
        }
        let mut images = Vec::new();
        for (lens, (view, remap)) in uniforms.iter().enumerate() {
            let _lens = tracing::debug_span!("lens", lens).entered();
            let f = &self.frame.lenses[lens];
            self.gpu
                .queue
                .write_buffer(&f.view_uniform, 0, bytemuck::bytes_of(view));
            self.gpu
                .queue
                .write_buffer(&f.remap_uniform, 0, bytemuck::bytes_of(remap));
            let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
            self.encode_scene(&mut encoder, lens, &roi, keep_depth);
            self.encode_remap(&mut encoder, lens, into.map(|t| t[lens]));
            if into.is_some() {
                // Drawn where the caller shows it: nothing to read back.
                self.gpu.queue.submit([encoder.finish()]);
                continue;
            }
            images.push(self.read_lens(encoder, lens, &roi, keep_depth)?);
        }
        if into.is_some() {
            return Ok(None);
        }
        let right = images.pop().expect("two lenses");
        let left = images.pop().expect("two lenses");
        Ok(Some(StereoImages { roi, left, right }))
    }

    /// The region of a whole-frame render (the whole image when `None`), refused when it is
    /// not inside the image or the camera pose is not finite.
    fn whole_frame_roi(&self, roi: Option<Roi>, world_t_ll: &Pose) -> Result<Roi, RenderError> {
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
        Ok(roi)
    }

    /// The scene's mesh into the shared mesh buffers.
    pub(super) fn upload_mesh(&mut self, scene: &Scene) {
        let span = tracing::debug_span!("mesh", triangles = tracing::field::Empty).entered();
        let (mesh, index_count) = self.scene_mesh(scene);
        span.record("triangles", index_count / 3);
        self.mesh.upload(&self.gpu, &mesh);
    }

    /// The whole-frame path's bind groups, made again when the markers' texture changed.
    fn frame_groups(&mut self) {
        if self.frame.markers_built == self.marker_uploads {
            return;
        }
        let markers = self.markers.as_ref().expect("prepared");
        let marker_view = markers.texture.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let tissue_view = self.tissue.create_view(&Default::default());
        let device = &self.gpu.device;
        for (lens, f) in self.frame.lenses.iter_mut().enumerate() {
            let t = &self.lenses[lens];
            let scene_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("scene"),
                layout: &self.scene_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: f.view_uniform.as_entire_binding(),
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
                        resource: f.remap_uniform.as_entire_binding(),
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
            f.groups = Some((scene_group, remap_group));
        }
        self.frame.markers_built = self.marker_uploads;
    }

    /// Lens `lens`'s scene pass into its intermediate image (a region's source box only),
    /// multisampled when MSAA is on; with `keep_depth`, also the truth's linear depth.
    fn encode_scene(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        lens: usize,
        roi: &Roi,
        keep_depth: bool,
    ) {
        let t = &self.lenses[lens];
        let v = &t.view;
        let (w, h) = (self.rig.left.width, self.rig.left.height);
        let grow = v.scale as f64 * self.settings.sensor.blur_reach_px();
        let (sx, sy, sw, sh) = if *roi == Roi::full(w, h) {
            (0, 0, v.width, v.height)
        } else {
            v.source_box(roi, grow)
        };
        // A region clears only its source box (by the background pipeline below); a full
        // frame clears the whole targets.
        let partial = (sx, sy, sw, sh) != (0, 0, v.width, v.height);
        let colour_view = t.colour.create_view(&Default::default());
        let linear_view = keep_depth.then(|| t.linear_depth.create_view(&Default::default()));
        let targets = SceneTargets {
            colour: &colour_view,
            resolve: None,
            depth: &t.depth.create_view(&Default::default()),
            linear_depth: linear_view.as_ref(),
        };
        let (vertices, indices, index_count) = self.mesh.slices();
        let (scene_group, _) = self.frame.lenses[lens].groups.as_ref().expect("made");
        let draw = SceneDraw {
            group: scene_group,
            vertices,
            indices,
            index_count,
            scissor: (sx, sy, sw, sh),
            partial,
        };
        match (&t.msaa, &self.msaa_pipelines) {
            (Some((colour_ms, depth_ms)), Some(msaa)) => {
                // The truth's linear depth is drawn single-sampled (an average of depths
                // across an edge is no surface's depth); the MSAA pass then resolves over
                // its colour.
                if keep_depth {
                    let (background, scene) = (&self.background_pipelines[0], &self.scene_pipeline);
                    draw.encode(encoder, &targets, background, scene);
                }
                let ms_targets = SceneTargets {
                    colour: &colour_ms.create_view(&Default::default()),
                    resolve: Some(&colour_view),
                    depth: &depth_ms.create_view(&Default::default()),
                    linear_depth: None,
                };
                draw.encode(encoder, &ms_targets, &msaa.background, &msaa.scene);
            }
            _ => {
                let (background, scene) = if keep_depth {
                    (&self.background_pipelines[0], &self.scene_pipeline)
                } else {
                    (&self.background_pipelines[1], &self.colour_pipeline)
                };
                draw.encode(encoder, &targets, background, scene);
            }
        }
    }

    /// Lens `lens`'s remap of its intermediate image through the lens model and the sensor,
    /// into `into` or the kept output.
    fn encode_remap(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        lens: usize,
        into: Option<&wgpu::TextureView>,
    ) {
        let output = into.or(self.frame.output.as_ref().map(|o| &o.view));
        let (_, remap_group) = self.frame.lenses[lens].groups.as_ref().expect("made");
        let mut pass = remap_pass(encoder, "remap", output.expect("an output to draw into"));
        pass.set_pipeline(&self.remap_pipeline);
        pass.set_bind_group(0, remap_group, &[]);
        pass.draw(0..3, 0..1);
    }

    /// Submit lens `lens`'s passes with the copies of its output (and, with `keep_depth`, its
    /// linear depth, kept in `last_depth`) and read them back: its image of `roi`.
    fn read_lens(
        &mut self,
        mut encoder: wgpu::CommandEncoder,
        lens: usize,
        roi: &Roi,
        keep_depth: bool,
    ) -> Result<RgbImage, RenderError> {
        let v = &self.lenses[lens].view;
        let (vw, vh) = (v.width, v.height);
        let padded = padded_rgba_row(roi.width);
        let depth_padded = padded_rgba_row(vw);
        let output = self.frame.output.as_ref().expect("made for the frame");
        copy_to_buffer(
            &mut encoder,
            &output.texture,
            &output.readback,
            padded,
            (roi.width, roi.height),
        );
        let f = &mut self.frame.lenses[lens];
        if keep_depth {
            let depth = f.depth_readback.get_or_insert_with(|| {
                readback_buffer(&self.gpu, "depth read-back", (depth_padded * vh) as u64)
            });
            let linear_depth = &self.lenses[lens].linear_depth;
            copy_to_buffer(&mut encoder, linear_depth, depth, depth_padded, (vw, vh));
        }
        let bytes = {
            let _gpu = tracing::debug_span!("gpu").entered();
            self.gpu.queue.submit([encoder.finish()]);
            self.gpu.read_buffer(&output.readback)?
        };
        let img = {
            let _convert = tracing::debug_span!("convert").entered();
            rgb_of(&bytes, padded, roi)
        };
        self.last_depth[lens] = match f.depth_readback.as_ref().filter(|_| keep_depth) {
            Some(b) => {
                let raw = self.gpu.read_buffer(b)?;
                let mut depth = Vec::with_capacity((vw * vh) as usize);
                for row in raw.chunks(depth_padded as usize).take(vh as usize) {
                    depth.extend(
                        bytemuck::cast_slice::<u8, f32>(&row[..(vw * 4) as usize])
                            .iter()
                            .copied(),
                    );
                }
                Some(depth)
            }
            None => None,
        };
        Ok(img)
    }
}

/// The RGB image of `roi` from read-back RGBA rows `padded` bytes apart.
fn rgb_of(bytes: &[u8], padded: u32, roi: &Roi) -> RgbImage {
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
    img
}
