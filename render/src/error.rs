/// Errors of the renderer.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No GPU adapter at all: not even a software one.
    #[error(
        "no GPU adapter found ({0}). Install a Vulkan driver: on Debian/Ubuntu without a GPU, \
         Mesa's software driver: sudo apt-get install libvulkan1 mesa-vulkan-drivers \
         (scripts/test and scripts/demo do this for you)"
    )]
    NoAdapter(String),
    /// The adapter refused to open a device.
    #[error("GPU adapter '{adapter}' refused to open a device: {message}")]
    DeviceRefused {
        /// Adapter name.
        adapter: String,
        /// Its reason.
        message: String,
    },
    /// A request the renderer cannot honour (bad region, unsupported camera, unknown marker).
    #[error("render: {0}")]
    Unsupported(String),
    /// Mapping a read-back buffer failed.
    #[error("reading back from the GPU failed: {0}")]
    ReadBack(String),
    /// The marker catalog could not be read, or has no such marker.
    #[error(transparent)]
    Catalog(#[from] ctwin_assets::catalog::CatalogError),
    /// A marker texture could not be made.
    #[error(transparent)]
    Texture(#[from] ctwin_assets::texture::TextureError),
    /// The GPU refused to poll.
    #[error("GPU did not finish: {0}")]
    Wait(#[from] wgpu::PollError),
    /// A read-back buffer could not be mapped.
    #[error("reading back from the GPU failed: {0}")]
    Map(#[from] wgpu::BufferAsyncError),
    /// A mapped read-back buffer could not be read.
    #[error("reading back from the GPU failed: {0}")]
    MapRange(#[from] wgpu::MapRangeError),
}
