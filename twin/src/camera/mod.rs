//! The twin's stereo endoscope as a [`StereoFrameSource`]: it renders what the world shows at
//! each exposure, only over the regions the cycle asks for (as an industrial camera's region
//! read-out would), and hands the tracker grey images with the calibration it is told to
//! believe.

use ctwin_controller::DriverError;
use ctwin_controller::driver::{StereoFrame, StereoFrameSource, Timestamp};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use ctwin_render::{RenderSettings, Roi, Scene, StereoRenderer};
use image::{DynamicImage, RgbImage};
use std::collections::VecDeque;

/// What one exposure shows.
#[derive(Clone)]
pub(crate) struct Exposure {
    pub(crate) scene: Scene,
    pub(crate) world_t_ll: Pose,
    pub(crate) stamp: Timestamp,
    pub(crate) seed: u64,
}

/// One frame being taken: the instants its exposure integrates over (at least one; more
/// blur the motion between them), its mid-exposure stamp and when it arrives.
struct Take {
    subs: Vec<Exposure>,
    stamp: Timestamp,
    arrival: Timestamp,
}

/// A frame rendered and on its way.
struct InFlight {
    arrival: Timestamp,
    frame: StereoFrame,
    pixels: RenderedRegion,
    shown: Exposure,
}

/// Everything a whole view is drawn from: the frame's scene, pose and noise seed, and the
/// (scaled) rig and settings of the view's renderer.
#[derive(Clone, Debug)]
pub struct WholeViewRequest {
    /// The scene as the frame showed it.
    pub scene: Scene,
    /// The left lens's pose.
    pub world_t_ll: Pose,
    /// The frame's noise seed.
    pub seed: u64,
    /// The rig at the view's scale.
    pub rig: StereoRig,
    /// The view renderer's settings (no supersampling, no MSAA).
    pub settings: RenderSettings,
}

impl WholeViewRequest {
    /// Draw it with `renderer` (one built for `rig` and `settings`).
    pub fn render(
        &self,
        renderer: &mut StereoRenderer,
    ) -> Result<(RgbImage, RgbImage), ctwin_render::RenderError> {
        let images = renderer.render(&self.scene, &self.world_t_ll, None, self.seed, false)?;
        Ok((images.left, images.right))
    }
}

/// One lens's pixels of the last frame, for recordings (not for the control cycle).
#[derive(Clone, Debug)]
pub struct LensPixels {
    /// Where in the frame they lie.
    pub roi: Roi,
    /// Grey (the region path) or colour (with MSAA).
    pub image: DynamicImage,
}

/// Both lenses' pixels of the last frame.
#[derive(Clone, Debug)]
pub struct RenderedRegion {
    /// Left lens.
    pub left: LensPixels,
    /// Right lens.
    pub right: LensPixels,
    /// Pixels drawn, both lenses (the regions' parts; less than their boxes when a lens drew
    /// several apart).
    pub drawn: u64,
}

/// The rendered endoscope.
pub struct TwinCamera {
    renderer: StereoRenderer,
    calibration: StereoRig,
    /// The rectangles asked for, per lens.
    requested: Option<[Vec<Rect>; 2]>,
    pending: Option<Take>,
    /// Frames rendered, not yet arrived.
    in_flight: VecDeque<InFlight>,
    /// The twin's clock: frames arrived by now are delivered.
    now: Timestamp,
    /// Frames that arrived but were passed over for a newer one (a driver keeps its newest).
    superseded: u64,
    /// What the last frame showed (for a whole view of it).
    shown: Option<Exposure>,
    sequence: u64,
    last: Option<RenderedRegion>,
    /// The renderer of whole views, at a scale of the camera's resolution.
    viewer: Option<(f64, StereoRenderer)>,
    /// Frames still to be lost (a vision dropout).
    dropping: u32,
}

impl TwinCamera {
    /// A camera whose optics are `rig`, rendering with `settings`, whose images are to be read
    /// with `calibration` (the rig, or a deliberately wrong calibration).
    pub fn new(
        rig: StereoRig,
        calibration: StereoRig,
        settings: RenderSettings,
    ) -> Result<Self, ctwin_render::RenderError> {
        Ok(Self::with_renderer(
            StereoRenderer::new(rig, settings)?,
            calibration,
        ))
    }

    /// [`new`](Self::new) on a GPU already open (a window's).
    pub fn with_gpu(
        gpu: ctwin_render::GpuContext,
        rig: StereoRig,
        calibration: StereoRig,
        settings: RenderSettings,
    ) -> Result<Self, ctwin_render::RenderError> {
        Ok(Self::with_renderer(
            StereoRenderer::with_gpu(gpu, rig, settings)?,
            calibration,
        ))
    }

    fn with_renderer(renderer: StereoRenderer, calibration: StereoRig) -> Self {
        Self {
            renderer,
            calibration,
            requested: None,
            pending: None,
            in_flight: VecDeque::new(),
            now: Timestamp(0),
            superseded: 0,
            shown: None,
            sequence: 0,
            last: None,
            viewer: None,
            dropping: 0,
        }
    }

    /// Lose the next `frames` frames (a vision dropout: the cycle gets no frame and predicts).
    pub fn drop_frames(&mut self, frames: u32) {
        self.dropping = frames;
    }

    /// Whether the next frame will be lost.
    pub fn dropping(&self) -> bool {
        self.dropping > 0
    }

    /// The settings it renders with.
    pub fn settings(&self) -> &RenderSettings {
        self.renderer.settings()
    }

    /// Change the sensor's noise and blur from the next frame on (the renderer's targets
    /// made again for the new reach when the blur reaches further than they were made for).
    pub fn set_sensor(
        &mut self,
        sensor: ctwin_render::SensorSettings,
    ) -> Result<(), ctwin_render::RenderError> {
        if self.renderer.set_sensor(sensor).is_err() {
            self.renderer.set_settings(RenderSettings {
                sensor,
                ..*self.renderer.settings()
            })?;
        }
        if let Some((_, viewer)) = &mut self.viewer
            && viewer.set_sensor(sensor).is_err()
        {
            let settings = RenderSettings {
                sensor,
                ..*viewer.settings()
            };
            viewer.set_settings(settings)?;
        }
        Ok(())
    }

    /// The renderer's GPU.
    pub fn gpu(&self) -> &ctwin_render::GpuContext {
        self.renderer.gpu()
    }

    /// The next frame shows `scene` from `world_t_ll` at `stamp`, its sensor noise seeded by
    /// `seed`. Without a new exposure the next frame does not come.
    pub fn expose(&mut self, scene: Scene, world_t_ll: Pose, stamp: Timestamp, seed: u64) {
        self.now = self.now.max(stamp);
        self.pending = Some(Take {
            subs: vec![Exposure {
                scene,
                world_t_ll,
                stamp,
                seed,
            }],
            stamp,
            arrival: stamp,
        });
    }

    /// A frame integrated over the instants `subs` (oldest first), stamped `stamp` (their
    /// mid-exposure), rendered with the regions asked for by then and arriving at `arrival`
    /// (not before its stamp, nor before the twin's clock passes it).
    pub(crate) fn expose_over(
        &mut self,
        subs: Vec<Exposure>,
        stamp: Timestamp,
        arrival: Timestamp,
    ) {
        if subs.is_empty() {
            return;
        }
        self.pending = Some(Take {
            subs,
            stamp,
            arrival: arrival.max(stamp),
        });
    }

    /// The twin's clock is at `now`: frames that have arrived by then may be delivered.
    pub fn set_now(&mut self, now: Timestamp) {
        self.now = now;
    }

    /// Frames that arrived but were passed over for a newer one before the cycle read them.
    pub fn superseded(&self) -> u64 {
        self.superseded
    }

    /// The whole view of both lenses of the last frame delivered, at `scale` of the camera's
    /// resolution (its own renderer, without supersampling: a record for people to look at,
    /// not for the tracker), and the rig it was imaged through. `None` before any frame.
    pub fn whole_view(
        &mut self,
        scale: f64,
    ) -> Result<Option<(RgbImage, RgbImage, &StereoRig)>, ctwin_render::RenderError> {
        if self.shown.is_none() {
            return Ok(None);
        }
        self.viewer(scale)?;
        let shown = self.shown.as_ref().expect("checked");
        let (_, viewer) = self.viewer.as_mut().expect("made above");
        let images = viewer.render(&shown.scene, &shown.world_t_ll, None, shown.seed, false)?;
        Ok(Some((images.left, images.right, viewer.rig())))
    }

    /// What a whole view of the last frame delivered is drawn from, at `scale`, for a renderer
    /// of its own elsewhere (a recording's thread): `None` before any frame. The view it
    /// draws equals [`whole_view`](Self::whole_view)'s.
    pub fn whole_view_request(
        &self,
        scale: f64,
    ) -> Result<Option<WholeViewRequest>, ctwin_render::RenderError> {
        let Some(shown) = &self.shown else {
            return Ok(None);
        };
        let rig = self
            .renderer
            .rig()
            .scaled(scale)
            .map_err(|e| ctwin_render::RenderError::Unsupported(e.to_string()))?;
        Ok(Some(WholeViewRequest {
            scene: shown.scene.clone(),
            world_t_ll: shown.world_t_ll,
            seed: shown.seed,
            rig,
            settings: RenderSettings {
                supersampling: 1,
                msaa_samples: 1,
                ..*self.renderer.settings()
            },
        }))
    }

    /// The size (px) of a whole view at `scale`.
    pub fn whole_view_size(&self, scale: f64) -> Result<(u32, u32), ctwin_render::RenderError> {
        let rig = self
            .renderer
            .rig()
            .scaled(scale)
            .map_err(|e| ctwin_render::RenderError::Unsupported(e.to_string()))?;
        Ok((rig.left.width, rig.left.height))
    }

    /// [`whole_view`](Self::whole_view) drawn into `targets` (left, right; `Rgba8Unorm`
    /// textures of [`whole_view_size`](Self::whole_view_size) on this camera's GPU) and not
    /// read back. `false` before any frame.
    pub fn whole_view_into(
        &mut self,
        scale: f64,
        targets: [&wgpu::TextureView; 2],
    ) -> Result<bool, ctwin_render::RenderError> {
        if self.shown.is_none() {
            return Ok(false);
        }
        self.viewer(scale)?;
        let shown = self.shown.as_ref().expect("checked");
        let (_, viewer) = self.viewer.as_mut().expect("made above");
        viewer.render_into(&shown.scene, &shown.world_t_ll, shown.seed, targets)?;
        Ok(true)
    }

    /// The renderer of whole views at `scale`, made when missing.
    fn viewer(&mut self, scale: f64) -> Result<(), ctwin_render::RenderError> {
        if self.viewer.as_ref().is_none_or(|(s, _)| *s != scale) {
            let rig = self
                .renderer
                .rig()
                .scaled(scale)
                .map_err(|e| ctwin_render::RenderError::Unsupported(e.to_string()))?;
            let settings = RenderSettings {
                supersampling: 1,
                msaa_samples: 1,
                ..*self.renderer.settings()
            };
            let gpu = self.renderer.gpu().clone();
            self.viewer = Some((scale, StereoRenderer::with_gpu(gpu, rig, settings)?));
        }
        Ok(())
    }

    /// The pixels of the last frame delivered.
    pub fn last_rendered(&self) -> Option<&RenderedRegion> {
        self.last.as_ref()
    }

    /// The renderer's adapter (for logs).
    pub fn adapter(&self) -> String {
        self.renderer.adapter()
    }

    /// The rectangles rendered for a request, per lens: each within the frame (at least one
    /// pixel), the whole frames when nothing was asked.
    fn parts(&self) -> [Vec<Roi>; 2] {
        let (w, h) = (
            self.renderer.rig().left.width,
            self.renderer.rig().left.height,
        );
        let Some(requested) = &self.requested else {
            return [vec![Roi::full(w, h)], vec![Roi::full(w, h)]];
        };
        let roi = |r: &Rect| {
            let x0 = r.x0.clamp(0, w as i32 - 1) as u32;
            let y0 = r.y0.clamp(0, h as i32 - 1) as u32;
            let x1 = r.x1.clamp(x0 as i32 + 1, w as i32) as u32;
            let y1 = r.y1.clamp(y0 as i32 + 1, h as i32) as u32;
            Roi {
                x: x0,
                y: y0,
                width: x1 - x0,
                height: y1 - y0,
            }
        };
        requested.each_ref().map(|parts| {
            let mut rois: Vec<Roi> = parts.iter().map(roi).collect();
            if rois.is_empty() {
                rois.push(Roi::full(w, h));
            }
            rois
        })
    }
}

impl StereoFrameSource for TwinCamera {
    fn rig(&self) -> &StereoRig {
        &self.calibration
    }

    fn request_regions(&mut self, regions: &[Rect; 2]) {
        self.requested = Some(regions.each_ref().map(|r| vec![*r]));
    }

    fn request_region_parts(&mut self, parts: &[Vec<Rect>; 2]) {
        self.requested = Some(parts.clone());
    }

    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        if let Some(take) = self.pending.take() {
            if self.dropping > 0 {
                self.dropping -= 1;
            } else {
                self.take(take)?;
            }
        }
        // The newest frame that has arrived; older arrivals are passed over.
        let mut newest = None;
        while self
            .in_flight
            .front()
            .is_some_and(|f| f.arrival <= self.now)
        {
            if newest.is_some() {
                self.superseded += 1;
            }
            newest = self.in_flight.pop_front();
        }
        Ok(newest.map(|f| {
            self.last = Some(f.pixels);
            self.shown = Some(f.shown);
            f.frame
        }))
    }
}

impl TwinCamera {
    /// Render `take` with the regions asked for now and send it on its way (arrivals keep
    /// their order, as a camera's driver delivers them).
    fn take(&mut self, take: Take) -> Result<(), DriverError> {
        let parts = self.parts();
        let last = take.subs.last().expect("a take has an instant").clone();
        let (left, right, pixels) = if self.renderer.settings().msaa_samples == 1 {
            self.render_grey_parts(&take.subs, &parts)?
        } else {
            self.render_colour_union(&take.subs, &parts)?
        };
        let frame = StereoFrame::new(take.stamp, self.sequence, left, right)?;
        self.sequence += 1;
        let arrival = self
            .in_flight
            .back()
            .map_or(take.arrival, |f| f.arrival.max(take.arrival));
        self.in_flight.push_back(InFlight {
            arrival,
            frame,
            pixels,
            shown: Exposure {
                stamp: take.stamp,
                ..last
            },
        });
        Ok(())
    }
}

mod readout;
