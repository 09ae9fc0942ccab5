//! What both render paths (whole frames and regions) keep between frames instead of making
//! per call: the scene's mesh buffers, grown only when a mesh outgrows them, and the
//! whole-frame path's per-lens uniforms, bind groups, output and read-backs.

use super::*;

/// A grow-only buffer holding at least `bytes`.
pub(super) fn buffer_for(
    gpu: &GpuContext,
    buffer: &mut wgpu::Buffer,
    bytes: u64,
    usage: wgpu::BufferUsages,
    label: &str,
) {
    if buffer.size() < bytes {
        *buffer = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.next_power_of_two(),
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
    }
}

/// The scene's vertices and indices on the GPU, shared by both paths (each frame writes its
/// mesh before it draws).
pub(super) struct MeshBuffers {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    /// Bytes of the last mesh written: (vertices, indices).
    written: (u64, u64),
    /// Its index count.
    index_count: u32,
    /// Its runs' boxes, for a part to draw only what reaches it.
    boxes: Vec<super::culling::ChunkBox>,
}

impl MeshBuffers {
    pub(super) fn new(gpu: &GpuContext) -> Self {
        let buffer = |label, usage| {
            gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: 1 << 16,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        Self {
            vertices: buffer("scene vertices", wgpu::BufferUsages::VERTEX),
            indices: buffer("scene indices", wgpu::BufferUsages::INDEX),
            written: (0, 0),
            index_count: 0,
            boxes: Vec::new(),
        }
    }

    /// Write `mesh` (growing the buffers when it does not fit).
    pub(super) fn upload(&mut self, gpu: &GpuContext, mesh: &crate::mesh::Mesh) {
        let (vertex_bytes, index_bytes): (&[u8], &[u8]) = (
            bytemuck::cast_slice(&mesh.vertices),
            bytemuck::cast_slice(&mesh.indices),
        );
        let sizes = (vertex_bytes.len() as u64, index_bytes.len() as u64);
        let usage = wgpu::BufferUsages::VERTEX;
        buffer_for(gpu, &mut self.vertices, sizes.0, usage, "scene vertices");
        let usage = wgpu::BufferUsages::INDEX;
        buffer_for(gpu, &mut self.indices, sizes.1, usage, "scene indices");
        gpu.queue.write_buffer(&self.vertices, 0, vertex_bytes);
        gpu.queue.write_buffer(&self.indices, 0, index_bytes);
        self.written = sizes;
        self.index_count = mesh.indices.len() as u32;
        self.boxes =
            super::culling::chunk_boxes(|i| mesh.vertices[i as usize].position, &mesh.indices);
    }

    /// The index ranges of the last mesh that reach the target of `view`, into `out`.
    pub(super) fn ranges_reaching(&self, view: &ViewUniform, out: &mut Vec<std::ops::Range<u32>>) {
        super::culling::visible_ranges(&self.boxes, self.index_count, view, out);
    }

    /// The last mesh written: its vertices, indices and index count.
    pub(super) fn slices(&self) -> (wgpu::BufferSlice<'_>, wgpu::BufferSlice<'_>, u32) {
        (
            self.vertices.slice(..self.written.0),
            self.indices.slice(..self.written.1),
            self.index_count,
        )
    }
}

/// A uniform buffer of `size` bytes, written each frame.
pub(super) fn uniform_buffer(gpu: &GpuContext, label: &str, size: usize) -> wgpu::Buffer {
    gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size as u64,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// A `MAP_READ` buffer of `bytes`.
pub(super) fn readback_buffer(gpu: &GpuContext, label: &str, bytes: u64) -> wgpu::Buffer {
    gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    })
}

/// One lens of the whole-frame path: its uniforms and the bind groups that read them.
pub(super) struct FrameLens {
    pub(super) view_uniform: wgpu::Buffer,
    pub(super) remap_uniform: wgpu::Buffer,
    /// Scene and remap bind groups, made again when the markers' texture changes.
    pub(super) groups: Option<(wgpu::BindGroup, wgpu::BindGroup)>,
    /// The linear depth's read-back (made the first time the truth asks for it).
    pub(super) depth_readback: Option<wgpu::Buffer>,
}

/// The output of a whole frame (or of a colour region) and its read-back, for one size.
pub(super) struct FrameOutput {
    pub(super) size: (u32, u32),
    pub(super) texture: wgpu::Texture,
    pub(super) view: wgpu::TextureView,
    pub(super) readback: wgpu::Buffer,
}

/// Bytes per row of a read-back of `width` four-byte texels.
pub(super) fn padded_rgba_row(width: u32) -> u32 {
    (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

impl FrameOutput {
    pub(super) fn new(gpu: &GpuContext, (w, h): (u32, u32)) -> Self {
        let texture = texture(
            gpu,
            "output",
            w,
            h,
            OUTPUT_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            1,
            1,
        );
        let view = texture.create_view(&Default::default());
        let readback = readback_buffer(gpu, "read-back", (padded_rgba_row(w) * h) as u64);
        Self {
            size: (w, h),
            texture,
            view,
            readback,
        }
    }
}

/// Everything the whole-frame path reuses.
pub(super) struct FrameResources {
    pub(super) lenses: [FrameLens; 2],
    /// The marker upload the bind groups were built with.
    pub(super) markers_built: u64,
    /// The output of the last size drawn.
    pub(super) output: Option<FrameOutput>,
}

impl FrameResources {
    pub(super) fn new(gpu: &GpuContext) -> Self {
        let lens = || FrameLens {
            view_uniform: uniform_buffer(gpu, "view", std::mem::size_of::<ViewUniform>()),
            remap_uniform: uniform_buffer(gpu, "remap", std::mem::size_of::<RemapUniform>()),
            groups: None,
            depth_readback: None,
        };
        Self {
            lenses: [lens(), lens()],
            markers_built: u64::MAX,
            output: None,
        }
    }

    /// The output for a frame of `size`, made again when the size changed.
    pub(super) fn output_for(&mut self, gpu: &GpuContext, size: (u32, u32)) -> &FrameOutput {
        if self.output.as_ref().is_none_or(|o| o.size != size) {
            self.output = Some(FrameOutput::new(gpu, size));
        }
        self.output.as_ref().expect("made above")
    }
}

/// Copy the top-left `width`×`height` of `texture` into `buffer`, rows `padded` bytes apart.
pub(super) fn copy_to_buffer(
    encoder: &mut wgpu::CommandEncoder,
    texture: &wgpu::Texture,
    buffer: &wgpu::Buffer,
    padded: u32,
    (width, height): (u32, u32),
) {
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded),
                rows_per_image: Some(height),
            },
        },
        wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
    );
}

/// A remap pass into `view`, cleared to black (what no part of a region covers stays black).
pub(super) fn remap_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                store: wgpu::StoreOp::Store,
            },
        })],
        ..Default::default()
    })
}
