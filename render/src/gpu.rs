//! Opening a GPU device, headless, and proving it renders.

use crate::RenderError;
use std::time::Duration;

/// A wgpu device and queue with the description of the adapter behind them. Clones share the
/// device (wgpu's handles are reference-counted), so several renderers can draw on one.
#[derive(Clone, Debug)]
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter chosen.
    pub adapter_info: wgpu::AdapterInfo,
    /// Whether samplers may use anisotropic filtering.
    pub adapter_downlevel_anisotropic: bool,
}

/// Longest wait for one submission before it counts as a failure.
const POLL_TIMEOUT: Duration = Duration::from_secs(60);

/// One slice of a wait (see [`GpuContext::wait`]).
const WAIT_SLICE: Duration = Duration::from_millis(50);

impl GpuContext {
    /// Open the most capable Vulkan adapter wgpu finds, with no window and no display (on a
    /// machine without a GPU that is lavapipe). `WGPU_ADAPTER_NAME` picks another by name, as
    /// in wgpu's examples.
    /// Fails with one message that names the fix when there is no adapter at all.
    pub fn new() -> Result<Self, RenderError> {
        let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle();
        descriptor.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(descriptor.with_env());
        let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
            &instance, None,
        ))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let adapter_info = adapter.get_info();
        let adapter_downlevel_anisotropic = adapter
            .get_downlevel_capabilities()
            .flags
            .contains(wgpu::DownlevelFlags::ANISOTROPIC_FILTERING);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ctwin"),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::DeviceRefused {
            adapter: adapter_info.name.clone(),
            message: e.to_string(),
        })?;
        Ok(Self {
            device,
            queue,
            adapter_info,
            adapter_downlevel_anisotropic,
        })
    }

    /// A context on a device someone else opened (a window's: the sandbox draws on egui's
    /// device so that one process holds one). The device must have been asked for at least
    /// wgpu's downlevel limits.
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, adapter: &wgpu::Adapter) -> Self {
        Self {
            device,
            queue,
            adapter_info: adapter.get_info(),
            adapter_downlevel_anisotropic: adapter
                .get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::ANISOTROPIC_FILTERING),
        }
    }

    /// One line naming the adapter, its backend and kind (what the renderer prints at start).
    pub fn describe(&self) -> String {
        let i = &self.adapter_info;
        format!(
            "{} ({:?}, {:?}, driver {} {})",
            i.name, i.backend, i.device_type, i.driver, i.driver_info
        )
    }

    /// Whether this is a CPU (software) adapter such as lavapipe.
    pub fn is_software(&self) -> bool {
        self.adapter_info.device_type == wgpu::DeviceType::Cpu
    }

    /// Block until all submitted work is done, for at most a minute.
    ///
    /// The wait is taken in slices of `WAIT_SLICE` (50 ms) until the deadline: Mesa's lavapipe (22.3)
    /// now and then returns `VK_TIMEOUT` from a timeline-semaphore wait milliseconds after it
    /// began, and now and then misses the signal and sleeps out the whole timeout although the
    /// work is done (seen here: a Table I run ended with "GPU did not finish" at frame ~300; a
    /// run with whole views stalled 60 s at a time). A slice that times out is followed by
    /// another, which finds the finished work at once.
    pub fn wait(&self) -> Result<(), RenderError> {
        let deadline = std::time::Instant::now() + POLL_TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.device.poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: Some(left.min(WAIT_SLICE)),
            }) {
                Ok(_) => return Ok(()),
                Err(wgpu::PollError::Timeout) if !left.is_zero() => continue,
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// Wait for the GPU once and copy out several `MAP_READ` buffers' bytes.
    pub fn read_buffers(&self, buffers: &[&wgpu::Buffer]) -> Result<Vec<Vec<u8>>, RenderError> {
        let receivers: Vec<_> = buffers
            .iter()
            .map(|b| {
                let (tx, rx) = std::sync::mpsc::channel();
                b.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                    let _ = tx.send(r);
                });
                rx
            })
            .collect();
        self.wait()?;
        let mut out = Vec::with_capacity(buffers.len());
        for (b, rx) in buffers.iter().zip(receivers) {
            rx.recv()
                .map_err(|e| RenderError::ReadBack(format!("the map callback never ran: {e}")))??;
            out.push(b.slice(..).get_mapped_range()?.to_vec());
            b.unmap();
        }
        Ok(out)
    }

    /// Wait for the GPU and copy out a `MAP_READ` buffer's bytes.
    pub fn read_buffer(&self, buffer: &wgpu::Buffer) -> Result<Vec<u8>, RenderError> {
        Ok(self.read_buffers(&[buffer])?.remove(0))
    }

    /// Clear a `width`×`height` RGBA8 target to `rgba` on the GPU and read it back: the
    /// smallest proof that the adapter executes render passes and copies.
    pub fn clear_and_read_back(
        &self,
        width: u32,
        height: u32,
        rgba: [f64; 4],
    ) -> Result<Vec<u8>, RenderError> {
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("clear-target"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        let unpadded = width * 4;
        let padded = unpadded.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("read-back"),
            size: (padded * height) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let _pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("clear"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: rgba[0],
                            g: rgba[1],
                            b: rgba[2],
                            a: rgba[3],
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                ..Default::default()
            });
        }
        encoder.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: Some(height),
                },
            },
            size,
        );
        self.queue.submit([encoder.finish()]);
        let data = self.read_buffer(&buffer)?;
        let mut out = Vec::with_capacity((unpadded * height) as usize);
        for row in data.chunks(padded as usize) {
            out.extend_from_slice(&row[..unpadded as usize]);
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Needs a Vulkan (or GL) driver; scripts/test installs lavapipe when there is none.
    #[test]
    fn an_adapter_opens_and_renders() {
        let gpu = GpuContext::new().unwrap_or_else(|e| panic!("{e}"));
        eprintln!("adapter: {}", gpu.describe());
        // 5 × 3 makes the rows need padding to the 256-byte copy alignment.
        let pixels = gpu.clear_and_read_back(5, 3, [1.0, 0.0, 0.2, 1.0]).unwrap();
        assert_eq!(pixels.len(), 5 * 3 * 4);
        for px in pixels.chunks(4) {
            assert_eq!(px[0], 255);
            assert_eq!(px[1], 0);
            assert!((px[2] as i32 - 51).abs() <= 1, "{px:?}");
            assert_eq!(px[3], 255);
        }
    }
}
