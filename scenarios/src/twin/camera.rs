//! The twin's stereo endoscope as a [`StereoFrameSource`]: it renders what the world shows at
//! each exposure, only over the regions the cycle asks for (as an industrial camera's region
//! read-out would), and hands the tracker grey images with the calibration it is told to
//! believe.

use ctwin_controller::DriverError;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::driver::{StereoFrame, StereoFrameSource, Timestamp};
use ctwin_controller::tracker::grey::{GreyImage, Rect};
use ctwin_render::{RenderSettings, Roi, Scene, StereoRenderer};
use image::RgbImage;

/// What one exposure shows.
struct Exposure {
    scene: Scene,
    world_t_ll: Pose,
    stamp: Timestamp,
    seed: u64,
}

/// The colour pixels of the last frame, for recordings (not for the control cycle).
#[derive(Clone, Debug)]
pub struct RenderedRegion {
    /// Where in the frame they lie (both lenses).
    pub roi: Roi,
    /// Left lens.
    pub left: RgbImage,
    /// Right lens.
    pub right: RgbImage,
}

/// The rendered endoscope.
pub struct TwinCamera {
    renderer: StereoRenderer,
    calibration: StereoRig,
    requested: Option<[Rect; 2]>,
    pending: Option<Exposure>,
    sequence: u64,
    last: Option<RenderedRegion>,
}

impl TwinCamera {
    /// A camera whose optics are `rig`, rendering with `settings`, whose images are to be read
    /// with `calibration` (the rig, or a deliberately wrong calibration).
    pub fn new(
        rig: StereoRig,
        calibration: StereoRig,
        settings: RenderSettings,
    ) -> Result<Self, ctwin_render::RenderError> {
        Ok(Self {
            renderer: StereoRenderer::new(rig, settings)?,
            calibration,
            requested: None,
            pending: None,
            sequence: 0,
            last: None,
        })
    }

    /// The next frame shows `scene` from `world_t_ll` at `stamp`, its sensor noise seeded by
    /// `seed`. Without a new exposure the next frame does not come.
    pub fn expose(&mut self, scene: Scene, world_t_ll: Pose, stamp: Timestamp, seed: u64) {
        self.pending = Some(Exposure {
            scene,
            world_t_ll,
            stamp,
            seed,
        });
    }

    /// The colour pixels of the last frame delivered.
    pub fn last_rendered(&self) -> Option<&RenderedRegion> {
        self.last.as_ref()
    }

    /// The renderer's adapter (for logs).
    pub fn adapter(&self) -> String {
        self.renderer.adapter()
    }

    /// The region rendered for a request: the union of both lenses' rectangles within the
    /// frame (the renderer draws one region for both lenses).
    fn region(&self) -> Roi {
        let (w, h) = (
            self.renderer.rig().left.width,
            self.renderer.rig().left.height,
        );
        let Some([l, r]) = self.requested else {
            return Roi::full(w, h);
        };
        let x0 = l.x0.min(r.x0).clamp(0, w as i32 - 1) as u32;
        let y0 = l.y0.min(r.y0).clamp(0, h as i32 - 1) as u32;
        let x1 = l.x1.max(r.x1).clamp(x0 as i32 + 1, w as i32) as u32;
        let y1 = l.y1.max(r.y1).clamp(y0 as i32 + 1, h as i32) as u32;
        Roi {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    }
}

impl StereoFrameSource for TwinCamera {
    fn rig(&self) -> &StereoRig {
        &self.calibration
    }

    fn request_regions(&mut self, regions: &[Rect; 2]) {
        self.requested = Some(*regions);
    }

    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        let Some(exposure) = self.pending.take() else {
            return Ok(None);
        };
        let roi = self.region();
        let images = self
            .renderer
            .render(
                &exposure.scene,
                &exposure.world_t_ll,
                Some(roi),
                exposure.seed,
                false,
            )
            .map_err(|e| DriverError::Device(format!("renderer: {e}")))?;
        let (w, h) = (
            self.renderer.rig().left.width,
            self.renderer.rig().left.height,
        );
        let grey = |img: &RgbImage| {
            GreyImage::region_from_rgb(img, w, h, roi.x, roi.y).ok_or_else(|| {
                DriverError::Device(format!("rendered region {roi:?} outside the frame"))
            })
        };
        let frame = StereoFrame::new(
            exposure.stamp,
            self.sequence,
            grey(&images.left)?,
            grey(&images.right)?,
        )?;
        self.sequence += 1;
        self.last = Some(RenderedRegion {
            roi,
            left: images.left,
            right: images.right,
        });
        Ok(Some(frame))
    }
}
