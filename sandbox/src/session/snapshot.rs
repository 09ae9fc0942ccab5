//! What the window shows of one moment: each arm's view, plots and overlays, taken from the
//! live session.

use super::Session;
use super::VIEW_SCALE;
use super::orbit::Orbit;
use ctwin_controller::control::{CycleOutcome, Mode};
use ctwin_controller::kinematics::Configuration;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::{CameraModel, StereoRig};
use ctwin_scenarios::stats::pose_gap;
use ctwin_tracker::{LossReason, TrackStatus};
use ctwin_twin::{GroundTruth, KeyOverMarker};
use image::RgbImage;
use nalgebra::{Point3, Vector3};
use std::path::PathBuf;
use std::sync::Arc;

/// One arm's figures of one frame, for the plots.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlotSample {
    /// Time (s).
    pub time: f64,
    /// Following error: position (mm).
    pub position_mm: f64,
    /// Following error: orientation (°).
    pub orientation_deg: f64,
    /// Vision error, position (mm), when the tracker saw the marker.
    pub vision_mm: Option<f64>,
    /// The controller's mode.
    pub mode: Mode,
}

/// One marker as the tracker reported it, for the overlay.
#[derive(Clone, Debug, PartialEq)]
pub struct MarkerOverlay {
    /// Marker id.
    pub id: u32,
    /// Tracked, lost, ambiguous…
    pub status: TrackStatus,
    /// Why it was not tracked.
    pub loss: Option<LossReason>,
    /// Per lens: the measured points (px of the camera).
    pub points: [Vec<[f64; 2]>; 2],
    /// Per lens: the fitted `{wm}` axes re-projected, origin then x, y, z ends (px).
    pub axes: [Option<[[f64; 2]; 4]>; 2],
    /// Per lens: the fit's RMS reprojection error (px; NaN for a lens without points).
    pub rms_px: [f64; 2],
}

/// An arm's state for the window.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmView {
    /// Name.
    pub name: String,
    /// Marker id on its wrist.
    pub marker_id: u32,
    /// The controller's mode.
    pub mode: Mode,
    /// The control law it runs (`paper_pd`, `tracking`, a registered controller's name).
    pub law: String,
    /// Forced open loop.
    pub open_loop: bool,
    /// The target in force (`tc_T_tip`).
    pub target: Pose,
    /// Whether the target is a person's (not the scenario's).
    pub manual_target: bool,
    /// True `tc_T_tip`.
    pub truth: Pose,
    /// `tc_T_tip` from vision.
    pub vision: Option<Pose>,
    /// The measured configuration.
    pub joints: Configuration,
    /// Tip mass (g).
    pub load_g: f64,
    /// Following error (m, rad).
    pub error: (f64, f64),
    /// Where its marker is in the left lens (px) and the metres a pixel spans at its depth
    /// (for dragging the key over it).
    pub marker_in_left: Option<([f64; 2], f64)>,
}

/// The endoscope's two views.
#[derive(Clone, Debug)]
pub struct StereoView {
    /// Left and right lens (at [`VIEW_SCALE`](super::VIEW_SCALE)), with the tracker's regions pasted in; `None`
    /// when they were drawn into the window's own textures ([`NativeViews`](super::NativeViews)).
    pub images: Option<[Arc<RgbImage>; 2]>,
    /// Increases whenever the views change.
    pub version: u64,
}

/// Everything the window shows of one moment of the session.
#[derive(Clone, Debug)]
pub struct Snapshot {
    /// The scenario's name.
    pub scenario: String,
    /// Its file, when loaded from one.
    pub source: Option<PathBuf>,
    /// Frames run.
    pub frame: usize,
    /// Seconds of twin time.
    pub time: f64,
    /// The loop's period (s).
    pub dt: f64,
    /// Running (not paused).
    pub running: bool,
    /// The pace (multiple of real time; 0 as fast as it goes).
    pub speed: f64,
    /// Frames per wall second, lately.
    pub loop_fps: f64,
    /// Each arm.
    pub arms: Vec<ArmView>,
    /// Per arm, the plot history.
    pub history: Vec<Vec<PlotSample>>,
    /// The endoscope's views with the tracker's regions drawn in.
    pub views: Option<StereoView>,
    /// The tracker's reading of the last frame, per marker.
    pub markers: Vec<MarkerOverlay>,
    /// The regions the tracker read in the last frame, per lens (px: x0, y0, x1, y1).
    pub regions: [Vec<[f64; 4]>; 2],
    /// The camera's size (px).
    pub camera_size: [u32; 2],
    /// The free 3-D view.
    pub orbit_view: Option<Arc<RgbImage>>,
    /// Its orbit.
    pub orbit: Orbit,
    /// Per arm, in the 3-D view (px of [`ORBIT_SIZE`](super::ORBIT_SIZE)): target, true and vision tip frames,
    /// each origin then x, y, z ends.
    pub orbit_frames: Vec<[Option<[[f64; 2]; 4]>; 3]>,
    /// `px → m` at the first arm's target in the 3-D view, along its image x and y: the
    /// target moves by these for a drag (believed trocar frame).
    pub orbit_drag_axes: Option<[Vector3<f64>; 2]>,
    /// The mismatch is on.
    pub mismatch: bool,
    /// The hex key.
    pub key: Option<KeyOverMarker>,
    /// Frames of dropout left.
    pub dropout_left: bool,
    /// Read noise σ (share of full scale).
    pub noise: f64,
    /// Defocus blur (px).
    pub blur: f64,
    /// The MCAP file being written.
    pub recording: Option<PathBuf>,
    /// The last thing that went wrong (or was done), for the status line.
    pub message: Option<String>,
    /// The path ended (a suture that finished): nothing more runs.
    pub ended: bool,
    /// Wall time (ms, running means) of a frame of the loop, of the endoscope's whole views
    /// and of the 3-D view, each when it is drawn.
    pub stage_ms: [f64; 3],
}

/// `ll_T_wm`'s axes projected into `camera` (origin, x, y, z ends), `length` long.
pub(super) fn axes_in(
    camera: &CameraModel,
    lens_t_frame: &Pose,
    length: f64,
) -> Option<[[f64; 2]; 4]> {
    let points = [
        Point3::origin(),
        Point3::new(length, 0.0, 0.0),
        Point3::new(0.0, length, 0.0),
        Point3::new(0.0, 0.0, length),
    ];
    let mut out = [[0.0; 2]; 4];
    for (slot, p) in out.iter_mut().zip(points) {
        let lens_p = lens_t_frame.transform_point(&p);
        if lens_p.z < 1e-3 {
            return None;
        }
        let px = camera.project(&lens_p).ok()?;
        *slot = [px.x, px.y];
    }
    Some(out)
}

fn marker_overlay(rig: &StereoRig, e: &ctwin_tracker::MarkerEstimate) -> MarkerOverlay {
    let axes = e.ll_t_wm.map_or([None, None], |ll_t_wm| {
        [
            axes_in(&rig.left, &ll_t_wm, 0.006),
            axes_in(&rig.right, &(rig.ll_t_rl.inverse() * ll_t_wm), 0.006),
        ]
    });
    MarkerOverlay {
        id: e.id,
        status: e.status,
        loss: e.loss,
        points: e.measured_px.clone(),
        axes,
        rms_px: e.rms_px,
    }
}

/// A running mean that forgets slowly (a tenth of each new value).
pub(super) fn mean_into(mean: &mut f64, value: f64) {
    *mean = if *mean == 0.0 {
        value
    } else {
        0.9 * *mean + 0.1 * value
    };
}

impl Session {
    /// Everything to show now. The whole views are rendered again when `fresh_views` or when
    /// [`VIEW_EVERY`](super::VIEW_EVERY) frames have passed; the 3-D view when the frame or the orbit changed.
    pub fn snapshot(&mut self, fresh_views: bool) -> anyhow::Result<Snapshot> {
        let frame = self.runner.frame();
        let stale = self
            .views_frame
            .is_none_or(|f| f != frame && (fresh_views || frame >= f + self.view_every));
        if self.view_worker.is_some() {
            self.collect_drawn_views();
            if frame > 0 && stale {
                self.request_views()?;
                self.views_frame = Some(frame);
            } else if frame > 0 && self.orbit_requested != Some(self.orbit) {
                self.request_orbit();
            }
        } else if frame > 0 && (stale || self.views.is_none()) {
            let started = std::time::Instant::now();
            self.render_views()?;
            mean_into(&mut self.stage_ms[1], started.elapsed().as_secs_f64() * 1e3);
            self.views_frame = Some(frame);
            let started = std::time::Instant::now();
            self.render_orbit()?;
            mean_into(&mut self.stage_ms[2], started.elapsed().as_secs_f64() * 1e3);
        } else if self
            .orbit_view
            .as_ref()
            .is_some_and(|(_, o, _)| *o != self.orbit)
        {
            self.render_orbit()?;
        }
        let spec = self.runner.spec();
        let live = self.runner.live();
        let twin = self.runner.twin();
        let report = self.runner.last_report();
        let mut arms = Vec::with_capacity(spec.arms.len());
        for (a, arm_spec) in spec.arms.iter().enumerate() {
            let record = &self.runner.records()[a];
            let last = record.samples.last();
            let truth = twin.arm_truth(a)?.tc_t_tip;
            let target = last.map_or(arm_spec.targets[0], |s| s.target);
            let controller = self.runner.cycle().controller(a);
            let mode = controller.map_or(Mode::OpenLoop, |c| c.mode());
            let law = controller.map_or(String::new(), |c| c.law_name().to_string());
            arms.push(ArmView {
                name: arm_spec.name.clone(),
                marker_id: arm_spec.marker_id,
                mode,
                law,
                open_loop: live.open_loop[a].unwrap_or(!arm_spec.closed_loop),
                target,
                manual_target: live.targets[a].is_some(),
                truth,
                vision: last.and_then(|s| s.vision),
                joints: last.map_or(Configuration::default_start(), |s| s.configuration),
                load_g: twin.arms()[a].sim().load().tip_mass * 1e3,
                error: pose_gap(&target, &truth),
                marker_in_left: twin.scene().markers.get(a).and_then(|m| {
                    let ll_p = twin
                        .world_t_ll()
                        .inverse()
                        .transform_point(&m.world_t_wm.translation.into());
                    let px = spec.rig.left.project(&ll_p).ok()?;
                    (ll_p.z > 1e-3).then(|| ([px.x, px.y], ll_p.z / spec.rig.left.intrinsics.fx))
                }),
            });
        }
        let rig = &spec.tracker_rig;
        let markers = report
            .map(|r| {
                r.arms
                    .iter()
                    .filter_map(|a| a.estimate.as_ref())
                    .map(|e| marker_overlay(rig, e))
                    .collect()
            })
            .unwrap_or_default();
        let regions = report
            .filter(|r| r.outcome == CycleOutcome::Stepped)
            .and_then(|_| twin.camera().last_rendered())
            .map(|r| {
                [&r.left, &r.right].map(|l| {
                    vec![[
                        l.roi.x as f64,
                        l.roi.y as f64,
                        (l.roi.x + l.roi.width) as f64,
                        (l.roi.y + l.roi.height) as f64,
                    ]]
                })
            })
            .unwrap_or_default();
        let (orbit_frames, orbit_drag_axes) = self.orbit_overlay(&arms);
        let settings = twin.camera().settings();
        Ok(Snapshot {
            scenario: self.scenario.name.clone(),
            source: self.source.clone(),
            frame,
            time: frame as f64 * spec.dt,
            dt: spec.dt,
            running: self.running(),
            speed: self.speed,
            loop_fps: self.fps.rate(),
            arms,
            history: self
                .history
                .iter()
                .map(|h| h.iter().copied().collect())
                .collect(),
            views: self.views.clone(),
            markers,
            regions,
            camera_size: [rig.left.width, rig.left.height],
            orbit_view: self.orbit_view.as_ref().map(|(_, _, v)| Arc::clone(v)),
            orbit: self.orbit,
            orbit_frames,
            orbit_drag_axes,
            mismatch: self.mismatch,
            key: live.key.flatten(),
            dropout_left: twin.camera().dropping(),
            noise: settings.sensor.read_noise as f64,
            blur: settings.sensor.defocus_px as f64,
            recording: self.recording.clone(),
            message: self.message.clone(),
            ended: self.ended,
            stage_ms: self.stage_ms,
        })
    }
}

/// A lens's rendered region (full-resolution pixels, grey) pasted into a whole view at
/// [`VIEW_SCALE`], nearest pixel.
pub(super) fn paste_region(view: &mut RgbImage, region: &ctwin_twin::LensPixels) {
    let luma = region.image.to_luma8();
    let (w, h) = view.dimensions();
    let s = VIEW_SCALE;
    let x0 = (region.roi.x as f64 * s).floor() as u32;
    let y0 = (region.roi.y as f64 * s).floor() as u32;
    let x1 = (((region.roi.x + region.roi.width) as f64) * s).ceil() as u32;
    let y1 = (((region.roi.y + region.roi.height) as f64) * s).ceil() as u32;
    for y in y0..y1.min(h) {
        for x in x0..x1.min(w) {
            let sx = ((x as f64 + 0.5) / s) as u32;
            let sy = ((y as f64 + 0.5) / s) as u32;
            if sx < region.roi.x || sy < region.roi.y {
                continue;
            }
            let (lx, ly) = (sx - region.roi.x, sy - region.roi.y);
            // A box of several parts leaves what lies between them undrawn (0): the whole
            // view shows there.
            if lx < luma.width() && ly < luma.height() {
                let g = luma.get_pixel(lx, ly)[0];
                if g > 0 {
                    view.put_pixel(x, y, image::Rgb([g, g, g]));
                }
            }
        }
    }
}
