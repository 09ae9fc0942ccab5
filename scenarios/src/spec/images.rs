//! The images a recording keeps.

/// How whole views are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageEncoding {
    /// JPEG of this quality (1–100).
    Jpeg {
        /// Quality.
        quality: u8,
    },
    /// PNG (lossless).
    Png,
}

/// The images a recording keeps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageOptions {
    /// Frames between whole views of both lenses (0: none).
    pub every: usize,
    /// Their encoding.
    pub format: ImageEncoding,
    /// Their resolution against the camera's, in (0, 1].
    pub scale: f64,
    /// Frames between the tracker's regions, lossless (0: none; `ctwin replay` needs 1).
    pub regions_every: usize,
}

impl Default for ImageOptions {
    /// A whole view every 30 frames (half a second at 60 Hz) as JPEG of quality 85 at half
    /// resolution; no tracker regions.
    fn default() -> Self {
        Self {
            every: 30,
            format: ImageEncoding::Jpeg { quality: 85 },
            scale: 0.5,
            regions_every: 0,
        }
    }
}

impl ImageOptions {
    /// Whether frame `k` records a whole view.
    pub fn view_at(&self, k: usize) -> bool {
        self.every > 0 && k.is_multiple_of(self.every)
    }

    /// Whether frame `k` records the tracker's regions.
    pub fn regions_at(&self, k: usize) -> bool {
        self.regions_every > 0 && k.is_multiple_of(self.regions_every)
    }
}
