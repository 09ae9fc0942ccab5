//! One stereo frame: the scene pass of each lens into its intermediate image (a region's
//! box only, when a region is asked), the remap through the lens model and the sensor, and
//! the read-back.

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
        pass.set_vertex_buffer(0, self.vertices.slice(..));
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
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
    /// given (then `None` comes back).
    fn render_frame(
        &mut self,
        scene: &Scene,
        world_t_ll: &Pose,
        roi: Option<Roi>,
        frame_seed: u64,
        keep_depth: bool,
        into: Option<[&wgpu::TextureView; 2]>,
    ) -> Result<Option<StereoImages>, RenderError> {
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
        let t0 = std::time::Instant::now();
        let (mesh, index_count) = self.scene_mesh(scene);
        let profile = self.profile;
        if profile {
            eprintln!(
                "  mesh {:.1} ms ({} triangles)",
                t0.elapsed().as_secs_f64() * 1e3,
                index_count / 3
            );
        }
        let markers = self.markers.as_ref().expect("prepared");
        let device = &self.gpu.device;
        let (vertices, indices) = (mesh.vertices, mesh.indices);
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
        let exposure = self
            .settings
            .light
            .exposure_at(metering_distance(scene, world_t_ll));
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
            let (view_uniform, remap_uniform) =
                self.lens_uniforms(lens, pose, exposure, &roi, frame_seed);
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
            let grow = v.scale as f64 * self.settings.sensor.blur_reach_px();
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
                        view: into.map_or(&output_view, |t| t[lens]),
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
            if into.is_some() {
                // Drawn where the caller shows it: nothing to read back.
                self.gpu.queue.submit([encoder.finish()]);
                continue;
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
        if into.is_some() {
            return Ok(None);
        }
        let right = images.pop().expect("two lenses");
        let left = images.pop().expect("two lenses");
        Ok(Some(StereoImages { roi, left, right }))
    }
}
