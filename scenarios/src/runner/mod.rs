//! The closed loop of the paper's Fig. 9 on the twin: at a fixed rate, the simulated arm's
//! true shape is rendered (only the regions the tracker reads), tracked, fed to the pose
//! controller, and the controller's rate goes back to the arm through the driver trait.
//! Everything the controller sees comes through `ctwin-controller`'s interfaces: the measured
//! configuration (`ManipulatorDriver::measured_js`) and grey images.

pub mod plots;
pub mod recording;
pub mod scenario;

use anyhow::Context;
use ctwin_assets::catalog::Catalog;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::control::{ControllerConfig, Mode, ModeEvent, PoseController};
use ctwin_controller::driver::ManipulatorDriver;
use ctwin_controller::kinematics::{ConfigurationRate, IkOptions, ManipulatorGeometry, solve_ik};
use ctwin_controller::tracker::grey::GreyImage;
use ctwin_controller::tracker::{RoiHint, Tracker, TrackerConfig};
use ctwin_render::scene::{Instrument, MARKER_OFFSET, MarkerInstance, Occluder, Tissue};
use ctwin_render::{RenderSettings, Roi, Scene, StereoRenderer};
use ctwin_sim::manipulator::{ArmLoad, ArmParameters, ArmState, SimulatedArm};
use nalgebra::{Rotation3, Vector3};
use serde::Serialize;

/// What one run does. [`LoopSpec::default`] is the documented default twin (default arm with
/// its mismatch, default rig and registration, marker 3, 60 Hz, no load, closed loop); set
/// `targets` at least.
#[derive(Clone, Debug)]
pub struct LoopSpec {
    /// Tip load (kg).
    pub load_kg: f64,
    /// The simulated arm (mounting, geometry, mismatch); its geometry is also the
    /// controller's model.
    pub arm: ArmParameters,
    /// Closed loop (vision feedback) or open loop throughout.
    pub closed_loop: bool,
    /// The controller's settings (its `dt` is replaced by this spec's).
    pub control: ControllerConfig,
    /// Control period (s).
    pub dt: f64,
    /// Target `tc_T_tip` per frame (the believed trocar frame).
    pub targets: Vec<Pose>,
    /// Frames during which a hex key hides the marker (half-open range); the key slides in
    /// during the [`OCCLUDER_TRANSIT_S`] before and out during the same time after.
    pub occlusion: Option<std::ops::Range<usize>>,
    /// Frames (half-open ranges) in which an operation transition forces open loop (the
    /// paper's dual-arm hand-over), closed loop again after each.
    pub operation_transitions: Vec<std::ops::Range<usize>>,
    /// Marker on the wrist.
    pub marker_id: u32,
    /// The rig that renders.
    pub rig: StereoRig,
    /// The calibration the tracker uses.
    pub tracker_rig: StereoRig,
    /// `tc_T_ll`, the endoscope's registration (true and believed).
    pub tc_t_ll: Pose,
    /// Sensor-noise seed.
    pub seed: u64,
    /// Render settings.
    pub render: RenderSettings,
    /// Write an MCAP file here, with images every this many frames (0: none).
    pub record: Option<(std::path::PathBuf, usize)>,
}

impl Default for LoopSpec {
    fn default() -> Self {
        Self {
            load_kg: 0.0,
            arm: ArmParameters::default(),
            closed_loop: true,
            control: ControllerConfig::default(),
            dt: 1.0 / 60.0,
            targets: Vec::new(),
            occlusion: None,
            operation_transitions: Vec::new(),
            marker_id: 3,
            rig: StereoRig::default_endoscope(),
            tracker_rig: StereoRig::default_endoscope(),
            tc_t_ll: scenario::default_tc_t_ll(),
            seed: 0,
            render: RenderSettings::default(),
            record: None,
        }
    }
}

/// Seconds the occluding key takes to slide over the marker (and away again).
pub const OCCLUDER_TRANSIT_S: f64 = 0.25;

/// One frame of the record.
#[derive(Clone, Debug, Serialize)]
pub struct Sample {
    /// Time (s).
    pub time: f64,
    /// Target `tc_T_tip`.
    pub target: Pose,
    /// True `tc_T_tip` (in the believed trocar frame, where the target is given).
    pub truth: Pose,
    /// `tc_T_tip` from vision (eq. 7), when the tracker reported the marker.
    pub vision: Option<Pose>,
    /// Mode of the cycle.
    pub mode: Mode,
    /// Pixels rendered (both lenses).
    pub pixels: u64,
    /// The measured configuration the cycle started from.
    pub configuration: ctwin_controller::kinematics::Configuration,
    /// The configuration rate it commanded.
    pub rate: [f64; 6],
}

/// How far pose `a` is from pose `b`: distance between origins (m), rotation angle (rad).
pub fn pose_gap(a: &Pose, b: &Pose) -> (f64, f64) {
    (
        (a.translation - b.translation).norm(),
        ctwin_controller::pose::angle_error(&a.rotation, &b.rotation).norm(),
    )
}

impl Sample {
    /// The following error: target against the true tip (m, rad).
    pub fn following_gap(&self) -> (f64, f64) {
        pose_gap(&self.target, &self.truth)
    }

    /// The vision error: the tracker's tip against the true tip (m, rad), when it saw one.
    pub fn vision_gap(&self) -> Option<(f64, f64)> {
        self.vision.map(|v| pose_gap(&v, &self.truth))
    }
}

/// Wall time of one frame's stages (s).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StageTimes {
    /// Reading the arm's state and building the scene.
    pub scene: f64,
    /// Rendering the regions the tracker reads (and reading them back).
    pub render: f64,
    /// Tracking.
    pub track: f64,
    /// The controller's cycle and the command.
    pub control: f64,
    /// Recording (MCAP).
    pub record: f64,
    /// Advancing the simulated arm by one period.
    pub sim: f64,
}

impl StageTimes {
    fn add(&mut self, o: &StageTimes) {
        self.scene += o.scene;
        self.render += o.render;
        self.track += o.track;
        self.control += o.control;
        self.record += o.record;
        self.sim += o.sim;
    }

    fn scaled(&self, s: f64) -> StageTimes {
        StageTimes {
            scene: self.scene * s,
            render: self.render * s,
            track: self.track * s,
            control: self.control * s,
            record: self.record * s,
            sim: self.sim * s,
        }
    }
}

/// A finished run.
#[derive(Clone, Debug, Serialize)]
pub struct LoopRecord {
    /// Every frame.
    pub samples: Vec<Sample>,
    /// Mode changes and rejected measurements.
    pub events: Vec<ModeEvent>,
    /// Wall time per frame (s), mean.
    pub wall_per_frame: f64,
    /// Wall time per frame and stage (s), mean.
    pub stages: StageTimes,
}

/// `wm_T_tip` of the instrument drawn by the renderer (the marker 4.5 mm past `2e`).
pub fn wm_t_tip(params: &ArmParameters) -> Pose {
    Pose::translation_z(params.geometry.tip_offset - MARKER_OFFSET)
}

/// The scene of the arm in `state` (true mounting `true_world_t_tc`) seen from `world_t_ll`,
/// with the hex key `occluder_offset` (m) to the side of the line of sight to the marker when
/// there is one.
fn frame_scene(
    geometry: &ManipulatorGeometry,
    state: &ArmState,
    true_world_t_tc: &Pose,
    world_t_ll: &Pose,
    marker_id: u32,
    occluder_offset: Option<f64>,
) -> Scene {
    // The simulated centre line runs to the tip; the instrument's tube (and its spacer disks)
    // ends at the wrist, which carries the marker.
    let end = state
        .centerline
        .iter()
        .enumerate()
        .min_by(|a, b| {
            let d = |p: &Pose| (p.translation - state.frames.tc_t_2e.translation).norm();
            d(a.1).total_cmp(&d(b.1))
        })
        .map_or(0, |(i, _)| i);
    let mut centerline: Vec<Pose> = state.centerline[..end]
        .iter()
        .map(|p| *true_world_t_tc * *p)
        .collect();
    centerline.push(*true_world_t_tc * state.frames.tc_t_2e);
    let (instrument, world_t_wm) = Instrument::with_marker(
        geometry,
        centerline,
        *true_world_t_tc * state.frames.tc_t_2e,
        *true_world_t_tc * state.frames.tc_t_tip,
    );
    let mut scene = Scene {
        instruments: vec![instrument],
        markers: vec![MarkerInstance {
            id: marker_id,
            world_t_wm,
        }],
        tissue: Some(Tissue {
            world_t_plane: *world_t_ll
                * Pose::from_rpy(std::f64::consts::PI, 0.0, 0.0, Vector3::new(0.0, 0.0, 0.14)),
            size: 0.4,
        }),
        ..Scene::default()
    };
    if let Some(offset) = occluder_offset {
        // A hex key 12 mm in front of the marker, across the image's vertical, `offset` to
        // the side of the line of sight.
        let ll_p = world_t_ll
            .inverse()
            .transform_point(&world_t_wm.translation.into());
        let at = world_t_ll.transform_point(&nalgebra::Point3::new(
            ll_p.x + offset,
            ll_p.y,
            ll_p.z - 0.012,
        ));
        scene.occluders.push(Occluder::HexKey {
            world_t_key: Pose::new(
                world_t_ll.rotation
                    * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
                at.coords,
            ),
            across_flats: 8e-3,
            length: 0.08,
        });
    }
    scene
}

/// Lateral offset (m) of the occluding key in frame `k`: 0 over the window, sliding from (and
/// back to) 20 mm to the side during `transit` frames before and after; `None` when it is out
/// of view.
fn occluder_offset(window: &std::ops::Range<usize>, transit: usize, k: usize) -> Option<f64> {
    const SPAN: f64 = 0.02;
    let t = transit.max(1) as f64;
    if window.contains(&k) {
        Some(0.0)
    } else if k < window.start && window.start - k <= transit {
        Some(-SPAN * (window.start - k) as f64 / t)
    } else if k >= window.end && k - window.end < transit {
        Some(SPAN * (k - window.end + 1) as f64 / t)
    } else {
        None
    }
}

/// Margin of the predicted region (m) around a vision-anchored pose: 3 mm, growing by 5 mm per
/// second blind, at most 15 mm.
const HINT_MARGIN: [f64; 3] = [3e-3, 5e-3, 15e-3];

/// Margin (m) around the nominal kinematics when vision no longer vouches for any pose: the
/// model's error under a heavy load (about 20 mm at 120 g).
const UNANCHORED_MARGIN: f64 = 20e-3;

/// Blind frames between whole-image searches that ignore the prediction (in case it is wrong).
const BLIND_FULL_SEARCH_EVERY: usize = 30;

/// [`HINT_MARGIN`] after `blind_frames` of period `dt`.
fn blind_margin(blind_frames: usize, dt: f64) -> f64 {
    let [base, per_second, most] = HINT_MARGIN;
    (base + per_second * blind_frames as f64 * dt).min(most)
}

/// The tracker's region for a marker lost for `blind_frames`, predicted at `ll_t_wm` with
/// `margin` (m); none while it is tracked (its own memory is better) and every
/// [`BLIND_FULL_SEARCH_EVERY`] blind frames.
fn predicted_region(
    tracker: &Tracker,
    id: u32,
    ll_t_wm: &Pose,
    blind_frames: usize,
    margin: f64,
) -> Option<RoiHint> {
    if blind_frames == 0 || blind_frames.is_multiple_of(BLIND_FULL_SEARCH_EVERY) {
        return None;
    }
    tracker.hint_from_pose(id, ll_t_wm, margin)
}

/// Run a loop.
pub fn run(spec: &LoopSpec) -> anyhow::Result<LoopRecord> {
    run_with(spec, &mut |_, _| {})
}

/// Run a loop, calling `on_frame(k, sample)` after every frame (progress display).
pub fn run_with(
    spec: &LoopSpec,
    on_frame: &mut dyn FnMut(usize, &Sample),
) -> anyhow::Result<LoopRecord> {
    let mut runner = LoopRunner::new(spec)?;
    let mut k = 0;
    while let Some(sample) = runner.step()? {
        on_frame(k, sample);
        k += 1;
    }
    runner.finish()
}

/// A loop in progress, one frame per [`LoopRunner::step`]: the twin (simulated arm and
/// renderer) on one side, the robot-side stack (tracker, controller) on the other, meeting only
/// at the driver interface and the images.
pub struct LoopRunner<'a> {
    spec: &'a LoopSpec,
    arm: SimulatedArm,
    controller: PoseController,
    renderer: StereoRenderer,
    tracker: Tracker,
    recorder: Option<recording::Recorder>,
    geometry: ManipulatorGeometry,
    wm_t_tip: Pose,
    world_t_tc: Pose,
    true_world_t_tc: Pose,
    world_t_ll: Pose,
    transit: usize,
    hints: Vec<RoiHint>,
    blind_frames: usize,
    samples: Vec<Sample>,
    events: Vec<ModeEvent>,
    stages: StageTimes,
    started: std::time::Instant,
}

impl<'a> LoopRunner<'a> {
    /// Build the twin and the stack for `spec`, the arm settled at the IK of the first target.
    pub fn new(spec: &'a LoopSpec) -> anyhow::Result<Self> {
        let first = spec
            .targets
            .first()
            .context("a run needs at least one target")?;
        let params = &spec.arm;
        let geometry = params.geometry;
        let start = solve_ik(
            &geometry,
            first,
            &ctwin_controller::kinematics::Configuration::default_start(),
            &IkOptions::default(),
        )?
        .configuration;
        let arm = SimulatedArm::new(
            "arm",
            params.clone(),
            start,
            ArmLoad::grams(spec.load_kg * 1e3),
        )?;
        let world_t_tc = params.world_t_tc;
        let config = ControllerConfig {
            dt: spec.dt,
            ..spec.control
        };
        let mut controller = PoseController::new(config, geometry, spec.tc_t_ll, wm_t_tip(params))?;
        if !spec.closed_loop {
            controller.set_operation_transition(true);
        }
        let renderer = StereoRenderer::new(spec.rig.clone(), spec.render)?;
        let catalog = Catalog::committed()?;
        let tracker = Tracker::new(
            spec.tracker_rig.clone(),
            &[catalog.marker(spec.marker_id)?],
            TrackerConfig::default(),
        )?;
        let recorder = match &spec.record {
            Some((path, every)) => Some(recording::Recorder::create(
                path,
                &spec.rig,
                *every,
                recording::flush_every(spec.dt),
            )?),
            None => None,
        };
        Ok(Self {
            spec,
            arm,
            controller,
            renderer,
            tracker,
            recorder,
            geometry,
            wm_t_tip: wm_t_tip(params),
            world_t_tc,
            true_world_t_tc: params.true_world_t_tc(),
            world_t_ll: world_t_tc * spec.tc_t_ll,
            transit: (OCCLUDER_TRANSIT_S / spec.dt).round() as usize,
            hints: Vec::new(),
            blind_frames: 0,
            samples: Vec::with_capacity(spec.targets.len()),
            events: Vec::new(),
            stages: StageTimes::default(),
            started: std::time::Instant::now(),
        })
    }

    /// Frames run so far.
    pub fn frame(&self) -> usize {
        self.samples.len()
    }

    /// Run the next frame; `None` once every target has had its frame.
    pub fn step(&mut self) -> anyhow::Result<Option<&Sample>> {
        let k = self.samples.len();
        let Some(target) = self.spec.targets.get(k) else {
            return Ok(None);
        };
        let spec = self.spec;
        let (w, h) = (spec.rig.left.width, spec.rig.left.height);
        let time = k as f64 * spec.dt;
        let mut clock = Stopwatch::start();
        let mut frame_times = StageTimes::default();
        let state = self
            .arm
            .sim()
            .state()
            .context("the arm has a state")?
            .clone();
        let offset = spec
            .occlusion
            .as_ref()
            .and_then(|window| occluder_offset(window, self.transit, k));
        let scene = frame_scene(
            &self.geometry,
            &state,
            &self.true_world_t_tc,
            &self.world_t_ll,
            spec.marker_id,
            offset,
        );
        frame_times.scene = clock.lap();
        // Render what the tracker will read: while it has lost the marker, its region comes
        // from the controller's vision-anchored pose (vision, then the prediction of eq. 10).
        let [l, r] = self.tracker.regions_needed(&self.hints);
        let x0 = l.x0.min(r.x0).clamp(0, w as i32 - 1) as u32;
        let y0 = l.y0.min(r.y0).clamp(0, h as i32 - 1) as u32;
        let x1 = l.x1.max(r.x1).clamp(x0 as i32 + 1, w as i32) as u32;
        let y1 = l.y1.max(r.y1).clamp(y0 as i32 + 1, h as i32) as u32;
        let roi = Roi {
            x: x0,
            y: y0,
            width: x1 - x0,
            height: y1 - y0,
        };
        let images = self.renderer.render(
            &scene,
            &self.world_t_ll,
            Some(roi),
            spec.seed.wrapping_add(k as u64),
            false,
        )?;
        let left = GreyImage::region_from_rgb(&images.left, w, h, roi.x, roi.y)
            .context("the rendered region lies in the frame")?;
        let right = GreyImage::region_from_rgb(&images.right, w, h, roi.x, roi.y)
            .context("the rendered region lies in the frame")?;
        frame_times.render = clock.lap();
        let estimate = self.tracker.track(&left, &right, &self.hints)?.remove(0);
        frame_times.track = clock.lap();
        // Control through the driver interface.
        let transition =
            !spec.closed_loop || spec.operation_transitions.iter().any(|w| w.contains(&k));
        self.controller.set_operation_transition(transition);
        let q = self.arm.measured_js()?.position;
        let out = self
            .controller
            .step(time, &q, estimate.ll_t_wm.as_ref(), target)?;
        self.arm.servo_jv(&ConfigurationRate(out.rate))?;
        self.events.extend(out.events.iter().cloned());
        self.blind_frames = if estimate.ll_t_wm.is_some() {
            0
        } else {
            self.blind_frames + 1
        };
        // The predicted region comes from the vision-anchored pose, or, once vision no longer
        // vouches for one, from the nominal kinematics with a margin for its error under load.
        let (tip, margin) = match self.controller.anchor() {
            Some(tip) => (*tip, blind_margin(self.blind_frames, spec.dt)),
            None => (out.current, UNANCHORED_MARGIN),
        };
        self.hints = predicted_region(
            &self.tracker,
            spec.marker_id,
            &self.controller.marker_from_tip(&tip),
            self.blind_frames,
            margin,
        )
        .into_iter()
        .collect();
        frame_times.control = clock.lap();
        self.samples.push(Sample {
            time,
            target: *target,
            truth: self.world_t_tc.inverse() * self.true_world_t_tc * state.tc_t_tip(),
            vision: estimate
                .ll_t_wm
                .map(|p| self.controller.tip_from_vision(&p)),
            mode: out.mode,
            pixels: 2 * roi.width as u64 * roi.height as u64,
            configuration: q,
            rate: out.rate.into(),
        });
        let sample = self.samples.last().expect("pushed");
        if let Some(r) = &mut self.recorder {
            r.frame(
                k,
                sample,
                &recording::FrameTruth {
                    world_t_tc: &self.world_t_tc,
                    true_world_t_tc: &self.true_world_t_tc,
                    tc_t_ll: &spec.tc_t_ll,
                    frames: &state.frames,
                    wm_t_tip: &self.wm_t_tip,
                    scene: &scene,
                },
                Some((&images.left, &images.right, roi.x, roi.y)),
            )?;
            out.events.iter().for_each(|e| r.event(e));
        }
        frame_times.record = clock.lap();
        self.arm.advance(spec.dt)?;
        frame_times.sim = clock.lap();
        self.stages.add(&frame_times);
        Ok(self.samples.last())
    }

    /// Close the recording and hand over the record.
    pub fn finish(self) -> anyhow::Result<LoopRecord> {
        if let Some(r) = self.recorder {
            r.close()?;
        }
        let n = self.samples.len().max(1) as f64;
        Ok(LoopRecord {
            wall_per_frame: self.started.elapsed().as_secs_f64() / n,
            stages: self.stages.scaled(1.0 / n),
            samples: self.samples,
            events: self.events,
        })
    }
}

/// Wall-clock laps.
struct Stopwatch(std::time::Instant);

impl Stopwatch {
    fn start() -> Self {
        Self(std::time::Instant::now())
    }

    /// Seconds since the last lap (or the start).
    fn lap(&mut self) -> f64 {
        let now = std::time::Instant::now();
        let s = (now - self.0).as_secs_f64();
        self.0 = now;
        s
    }
}

/// Mean and standard deviation of the position (m) and orientation (rad) errors between the
/// target and the true tip over `samples`.
pub fn following_error(samples: &[Sample]) -> ([f64; 2], [f64; 2]) {
    let (p, r): (Vec<f64>, Vec<f64>) = samples.iter().map(Sample::following_gap).unzip();
    (mean_std(&p), mean_std(&r))
}

/// Mean and standard deviation of the vision errors (position m, orientation rad) between the
/// tracker's tip pose and the truth, over the frames with vision.
pub fn vision_error(samples: &[Sample]) -> ([f64; 2], [f64; 2]) {
    let (p, r): (Vec<f64>, Vec<f64>) = samples.iter().filter_map(Sample::vision_gap).unzip();
    (mean_std(&p), mean_std(&r))
}

fn mean_std(v: &[f64]) -> [f64; 2] {
    if v.is_empty() {
        return [f64::NAN; 2];
    }
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    [
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt(),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_key_slides_in_covers_the_window_and_slides_out() {
        let window = 100..160;
        assert_eq!(occluder_offset(&window, 15, 84), None);
        assert_eq!(occluder_offset(&window, 15, 85), Some(-0.02));
        assert!((occluder_offset(&window, 15, 92).unwrap() + 0.02 * 8.0 / 15.0).abs() < 1e-15);
        assert!(
            window
                .clone()
                .all(|k| occluder_offset(&window, 15, k) == Some(0.0))
        );
        assert!((occluder_offset(&window, 15, 160).unwrap() - 0.02 / 15.0).abs() < 1e-15);
        assert_eq!(occluder_offset(&window, 15, 174), Some(0.02));
        assert_eq!(occluder_offset(&window, 15, 175), None);
    }

    #[test]
    fn a_predicted_region_is_given_only_while_blind_and_grows_with_the_time_blind() {
        let rig = StereoRig::default_endoscope();
        let catalog = Catalog::committed().unwrap();
        let tracker =
            Tracker::new(rig, &[catalog.marker(3).unwrap()], TrackerConfig::default()).unwrap();
        let ll_t_wm = Pose::new(
            Rotation3::from_axis_angle(&Vector3::x_axis(), 1.2),
            Vector3::new(0.0, 0.0, 0.06),
        );
        let dt = 1.0 / 60.0;
        assert!(predicted_region(&tracker, 3, &ll_t_wm, 0, 0.01).is_none());
        assert!(predicted_region(&tracker, 3, &ll_t_wm, 30, 0.01).is_none());
        let width = |n| {
            let r = predicted_region(&tracker, 3, &ll_t_wm, n, blind_margin(n, dt))
                .unwrap()
                .rects[0];
            r.x1 - r.x0
        };
        assert!(width(1) < width(20) && width(20) < width(59));
        // The margin stops growing at 15 mm.
        assert_eq!(width(10 * 60 + 1), width(20 * 60 + 1));
    }
}
