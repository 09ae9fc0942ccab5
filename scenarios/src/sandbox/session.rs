//! The live twin behind the sandbox, without any window: the runner's own loop (the same
//! [`LoopRunner`] and control cycle as `ctwin run`) plus what a person changes while it runs.
//! Everything the window shows comes out of [`Session::snapshot`]; everything it does goes
//! in as a [`Command`], so the loop can run on its own thread or inline in a test.

use crate::runner::scenario::{Scenario, load_scenario};
use crate::runner::{LiveControls, LoopRunner, LoopSpec, Recording, pose_gap};
use crate::twin::{GroundTruth, KeyOverMarker};
use anyhow::Context;
use ctwin_controller::Pose;
use ctwin_controller::camera::{CameraModel, Distortion, Intrinsics, StereoRig};
use ctwin_controller::control::{CycleOutcome, Mode};
use ctwin_controller::kinematics::{Configuration, forward_kinematics};
use ctwin_controller::tracker::{LossReason, TrackStatus};
use ctwin_render::{GpuContext, RenderSettings, StereoRenderer};
use ctwin_sim::manipulator::Mismatch;
use image::RgbImage;
use nalgebra::{Point3, Vector3};
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Plot samples kept per arm (a minute at 60 Hz).
pub const HISTORY: usize = 3600;

/// Scale of the endoscope views against the camera's resolution.
pub const VIEW_SCALE: f64 = 0.5;

/// Size of the free 3-D view (px).
pub const ORBIT_SIZE: [u32; 2] = [480, 320];

/// Something a person does to the live twin.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// Run continuously.
    Run,
    /// Stop after the frame in progress.
    Pause,
    /// Run exactly one frame (pauses first).
    Step,
    /// Pace the loop at this multiple of real time (`0`: as fast as it goes).
    Speed(f64),
    /// Force an arm into open loop (`true`) or closed loop (`false`).
    OpenLoop {
        /// Which arm.
        arm: usize,
        /// Open loop.
        open: bool,
    },
    /// Replace an arm's target (`tc_T_tip`, believed trocar frame); `None`: the scenario's.
    Target {
        /// Which arm.
        arm: usize,
        /// The target.
        target: Option<Pose>,
    },
    /// Open loop at a joint configuration: its nominal forward kinematics becomes the target.
    Joints {
        /// Which arm.
        arm: usize,
        /// The configuration.
        joints: Configuration,
    },
    /// An arm's tip mass (g).
    LoadGrams {
        /// Which arm.
        arm: usize,
        /// Grams.
        grams: f64,
    },
    /// The plant's mismatch (gains, offsets, backlash, stem compliance, registration) on or
    /// off.
    Mismatch(bool),
    /// The hex key over an arm's marker, `offset` (m) to the side of the line of sight;
    /// `None`: no key.
    Key(Option<KeyOverMarker>),
    /// Lose the next frames (a vision dropout).
    Dropout {
        /// How many.
        frames: u32,
    },
    /// Sensor read noise (σ, share of full scale).
    Noise(f64),
    /// Defocus blur radius (px of the camera).
    Blur(f64),
    /// Start writing an MCAP recording here (`None`: stop).
    Record(Option<PathBuf>),
    /// Rebuild the twin from the scenario as it was loaded.
    Reset,
    /// Load another scenario file.
    Load(PathBuf),
    /// The free 3-D view's orbit.
    Orbit(Orbit),
}

/// The free camera of the 3-D view: on a sphere about the workspace, looking at its centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// Azimuth about the world's vertical (rad).
    pub yaw: f64,
    /// Elevation (rad).
    pub pitch: f64,
    /// Distance from the centre (m).
    pub distance: f64,
}

impl Default for Orbit {
    /// From the side and a little above, 180 mm away.
    fn default() -> Self {
        Self {
            yaw: -2.2,
            pitch: 0.45,
            distance: 0.18,
        }
    }
}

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
    /// Left and right lens (at [`VIEW_SCALE`]), with the tracker's regions pasted in; `None`
    /// when they were drawn into the window's own textures ([`NativeViews`]).
    pub images: Option<[Arc<RgbImage>; 2]>,
    /// Increases whenever the views change.
    pub version: u64,
}

/// Textures on the window's device that the whole views are drawn into, so that they reach
/// the screen without a copy through the CPU (`Rgba8Unorm`, the size of
/// [`Session::view_size`]).
pub struct NativeViews {
    /// Left and right lens.
    pub views: [wgpu::TextureView; 2],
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
    /// Per arm, in the 3-D view (px of [`ORBIT_SIZE`]): target, true and vision tip frames,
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

/// The live twin and what has been done to it.
pub struct Session {
    scenario: Scenario,
    source: Option<PathBuf>,
    gpu: Option<GpuContext>,
    runner: LoopRunner,
    running: bool,
    speed: f64,
    mismatch: bool,
    history: Vec<VecDeque<PlotSample>>,
    views: Option<StereoView>,
    views_frame: Option<usize>,
    orbit: Orbit,
    /// The point the free camera turns about: the middle of the trocars, the first targets
    /// and the lens (world frame).
    orbit_centre: Vector3<f64>,
    orbit_renderer: Option<StereoRenderer>,
    orbit_view: Option<(usize, Orbit, Arc<RgbImage>)>,
    recording: Option<PathBuf>,
    message: Option<String>,
    ended: bool,
    fps: FpsMeter,
    view_every: usize,
    native: Option<NativeViews>,
    stage_ms: [f64; 3],
}

/// Frames between whole views while running (the tracker's regions are pasted in each frame).
pub const VIEW_EVERY: usize = 10;

impl Session {
    /// The session of a scenario file, in the CI-sized (`fast`) form when asked, rendering on
    /// `gpu` when given (a window's device).
    pub fn open(path: &Path, gpu: Option<GpuContext>) -> anyhow::Result<Self> {
        let scenario = load_scenario(path).map_err(|e| anyhow::anyhow!("{e}"))?;
        Self::new(scenario, Some(path.to_path_buf()), gpu)
    }

    /// The session of `scenario`.
    pub fn new(
        scenario: Scenario,
        source: Option<PathBuf>,
        gpu: Option<GpuContext>,
    ) -> anyhow::Result<Self> {
        let runner = Self::build_runner(&scenario, gpu.clone())?;
        let arms = runner.spec().arms.len();
        let mismatch = scenario.arms.iter().any(|a| a.has_mismatch());
        let (orbit_centre, orbit) = default_orbit(runner.spec());
        let mut session = Self {
            scenario,
            source,
            gpu,
            runner,
            running: false,
            speed: 1.0,
            mismatch,
            history: vec![VecDeque::with_capacity(HISTORY); arms],
            views: None,
            views_frame: None,
            orbit: Orbit::default(),
            orbit_centre: Vector3::zeros(),
            orbit_renderer: None,
            orbit_view: None,
            recording: None,
            message: None,
            ended: false,
            fps: FpsMeter::default(),
            view_every: VIEW_EVERY,
            native: None,
            stage_ms: [0.0; 3],
        };
        session.orbit = orbit;
        session.orbit_centre = orbit_centre;
        Ok(session)
    }

    fn build_runner(scenario: &Scenario, gpu: Option<GpuContext>) -> anyhow::Result<LoopRunner> {
        let spec: LoopSpec = scenario.loop_spec(false, None);
        let mut runner = LoopRunner::shared_on(Arc::new(spec), gpu)?;
        let arms = runner.spec().arms.len();
        runner.set_live(LiveControls {
            endless: true,
            targets: vec![None; arms],
            open_loop: vec![None; arms],
            key: None,
        });
        Ok(runner)
    }

    /// The runner (the twin, the cycle, their records): what tests assert on.
    pub fn runner(&self) -> &LoopRunner {
        &self.runner
    }

    /// The size (px) of the endoscope views.
    pub fn view_size(&self) -> anyhow::Result<(u32, u32)> {
        Ok(self.runner.twin().camera().whole_view_size(VIEW_SCALE)?)
    }

    /// Draw the endoscope views into `native` from now on (the window's textures).
    pub fn set_native_views(&mut self, native: NativeViews) {
        self.native = Some(native);
    }

    /// Frames between whole views while running.
    pub fn set_view_every(&mut self, frames: usize) {
        self.view_every = frames.max(1);
    }

    /// Running (not paused).
    pub fn running(&self) -> bool {
        self.running && !self.ended
    }

    /// The pace (multiple of real time; 0 as fast as it goes).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The loop's period (s).
    pub fn dt(&self) -> f64 {
        self.runner.spec().dt
    }

    /// Do what a person asked. A step runs its frame here.
    pub fn apply(&mut self, command: Command) -> anyhow::Result<()> {
        let arms = self.runner.spec().arms.len();
        let check = |arm: usize| {
            anyhow::ensure!(arm < arms, "no arm {arm} (the scenario has {arms})");
            Ok(())
        };
        match command {
            Command::Run => self.running = true,
            Command::Pause => self.running = false,
            Command::Step => {
                self.running = false;
                self.step()?;
            }
            Command::Speed(s) => {
                anyhow::ensure!(s.is_finite() && s >= 0.0, "speed must be ≥ 0, got {s}");
                self.speed = s;
            }
            Command::OpenLoop { arm, open } => {
                check(arm)?;
                let mut live = self.runner.live().clone();
                live.open_loop[arm] = Some(open);
                self.runner.set_live(live);
            }
            Command::Target { arm, target } => {
                check(arm)?;
                if let Some(t) = &target {
                    anyhow::ensure!(t.is_finite(), "the target is not finite");
                }
                let mut live = self.runner.live().clone();
                live.targets[arm] = target;
                self.runner.set_live(live);
            }
            Command::Joints { arm, joints } => {
                check(arm)?;
                anyhow::ensure!(joints.is_finite(), "the joints are not finite");
                let geometry = &self.runner.spec().arms[arm].params.geometry;
                let joints = geometry.limits.clamp(&joints);
                let target = forward_kinematics(geometry, &joints).tc_t_tip;
                let mut live = self.runner.live().clone();
                live.targets[arm] = Some(target);
                live.open_loop[arm] = Some(true);
                self.runner.set_live(live);
            }
            Command::LoadGrams { arm, grams } => {
                check(arm)?;
                anyhow::ensure!(
                    grams.is_finite() && (0.0..=1000.0).contains(&grams),
                    "a tip load must be 0–1000 g, got {grams}"
                );
                self.runner.twin_mut().arms_mut()[arm].set_tip_mass(grams * 1e-3);
            }
            Command::Mismatch(on) => {
                let specs = self.runner.spec().arms.clone();
                for (arm, spec) in self.runner.twin_mut().arms_mut().iter_mut().zip(&specs) {
                    let mut params = spec.params.clone();
                    if !on {
                        params.mismatch = Mismatch::none();
                    }
                    arm.set_params(&params)?;
                }
                self.mismatch = on;
            }
            Command::Key(key) => {
                if let Some(k) = &key {
                    check(k.arm)?;
                    anyhow::ensure!(k.offset.is_finite(), "the key's offset is not finite");
                }
                let mut live = self.runner.live().clone();
                live.key = Some(key);
                self.runner.set_live(live);
            }
            Command::Dropout { frames } => self.runner.twin_mut().camera_mut().drop_frames(frames),
            Command::Noise(sigma) => {
                anyhow::ensure!(
                    sigma.is_finite() && (0.0..=0.2).contains(&sigma),
                    "read noise must be 0–0.2 of full scale, got {sigma}"
                );
                let mut sensor = self.runner.twin().camera().settings().sensor;
                sensor.read_noise = sigma as f32;
                self.runner.twin_mut().camera_mut().set_sensor(sensor)?;
            }
            Command::Blur(px) => {
                anyhow::ensure!(
                    px.is_finite() && (0.0..=8.0).contains(&px),
                    "defocus blur must be 0–8 px, got {px}"
                );
                let mut sensor = self.runner.twin().camera().settings().sensor;
                sensor.defocus_px = px as f32;
                self.runner.twin_mut().camera_mut().set_sensor(sensor)?;
            }
            Command::Record(None) => {
                self.runner.stop_recording()?;
                if let Some(p) = self.recording.take() {
                    self.message = Some(format!("recording closed: {}", p.display()));
                }
            }
            Command::Record(Some(path)) => {
                anyhow::ensure!(!path.exists(), "{} exists: name a new file", path.display());
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("creating {}", dir.display()))?;
                }
                self.runner.start_recording(&Recording {
                    path: path.clone(),
                    // The tracker's regions of every frame (lossless), so that `ctwin replay`
                    // can re-run the tracker and controllers on what the sandbox saw.
                    images: crate::runner::recording::ImageOptions {
                        regions_every: 1,
                        ..Default::default()
                    },
                    scenario: self.scenario.name.clone(),
                })?;
                self.message = Some(format!("recording to {}", path.display()));
                self.recording = Some(path);
            }
            Command::Reset => {
                let running = self.running;
                let speed = self.speed;
                self.apply(Command::Record(None))?;
                let native = self.native.take();
                *self = Self::new(self.scenario.clone(), self.source.clone(), self.gpu.clone())?;
                self.native = native;
                self.running = running;
                self.speed = speed;
            }
            Command::Load(path) => {
                self.apply(Command::Record(None))?;
                let mut next = Self::open(&path, self.gpu.clone())?;
                next.native = self.native.take();
                *self = next;
                self.message = Some(format!("loaded {}", path.display()));
            }
            Command::Orbit(orbit) => {
                anyhow::ensure!(
                    orbit.yaw.is_finite()
                        && orbit.pitch.is_finite()
                        && orbit.distance.is_finite()
                        && orbit.distance > 0.02,
                    "the orbit must be finite and at least 20 mm away"
                );
                self.orbit = Orbit {
                    pitch: orbit.pitch.clamp(-1.5, 1.5),
                    distance: orbit.distance.min(1.0),
                    ..orbit
                };
            }
        }
        Ok(())
    }

    /// Run one frame: the runner's step, then the plots' samples.
    pub fn step(&mut self) -> anyhow::Result<()> {
        if self.ended {
            return Ok(());
        }
        let started = std::time::Instant::now();
        let stepped = self.runner.step()?;
        let took = started.elapsed().as_secs_f64() * 1e3;
        let Some(samples) = stepped else {
            self.ended = true;
            self.running = false;
            self.message = Some("the scenario has ended: Reset runs it again".into());
            return Ok(());
        };
        for (history, s) in self.history.iter_mut().zip(samples) {
            let (p, r) = s.following_gap();
            if history.len() == HISTORY {
                history.pop_front();
            }
            history.push_back(PlotSample {
                time: s.time,
                position_mm: p * 1e3,
                orientation_deg: r.to_degrees(),
                vision_mm: s.vision_gap().map(|(p, _)| p * 1e3),
                mode: s.mode,
            });
        }
        self.fps.tick();
        mean_into(&mut self.stage_ms[0], took);
        Ok(())
    }

    /// Everything to show now. The whole views are rendered again when `fresh_views` or when
    /// [`VIEW_EVERY`] frames have passed; the 3-D view when the frame or the orbit changed.
    pub fn snapshot(&mut self, fresh_views: bool) -> anyhow::Result<Snapshot> {
        let frame = self.runner.frame();
        let stale = self
            .views_frame
            .is_none_or(|f| f != frame && (fresh_views || frame >= f + self.view_every));
        if frame > 0 && (stale || self.views.is_none()) {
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
            let mode = self
                .runner
                .cycle()
                .controller(a)
                .map_or(Mode::OpenLoop, |c| c.mode());
            arms.push(ArmView {
                name: arm_spec.name.clone(),
                marker_id: arm_spec.marker_id,
                mode,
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

    /// Note something for the status line.
    pub fn set_message(&mut self, message: String) {
        self.message = Some(message);
    }

    /// The whole views of the last frame with the tracker's regions of it pasted in (what
    /// the tracker saw, grey, in place).
    fn render_views(&mut self) -> anyhow::Result<()> {
        let version = self.views.as_ref().map_or(0, |v| v.version + 1);
        if let Some(native) = &self.native {
            let [left, right] = &native.views;
            let drawn = self
                .runner
                .twin_mut()
                .camera_mut()
                .whole_view_into(VIEW_SCALE, [left, right])?;
            if drawn {
                self.views = Some(StereoView {
                    images: None,
                    version,
                });
            }
            return Ok(());
        }
        let rendered = self.runner.twin().camera().last_rendered().cloned();
        let Some((mut left, mut right, _)) = self
            .runner
            .twin_mut()
            .camera_mut()
            .whole_view(VIEW_SCALE)?
            .map(|(l, r, rig)| (l, r, rig.clone()))
        else {
            return Ok(());
        };
        if let Some(r) = rendered {
            paste_region(&mut left, &r.left);
            paste_region(&mut right, &r.right);
        }
        self.views = Some(StereoView {
            images: Some([Arc::new(left), Arc::new(right)]),
            version,
        });
        Ok(())
    }

    /// The free camera's pose in the world and the rig it renders through.
    fn orbit_camera(&self) -> Option<(Pose, StereoRig)> {
        let centre = self.orbit_centre;
        let o = self.orbit;
        let eye = centre
            + o.distance
                * Vector3::new(
                    o.pitch.cos() * o.yaw.cos(),
                    o.pitch.cos() * o.yaw.sin(),
                    o.pitch.sin(),
                );
        let world_t_cam = Pose::looking_at(eye, centre, -Vector3::z())?;
        let [w, h] = ORBIT_SIZE;
        let f = 0.9 * w as f64;
        let camera = CameraModel::new(
            w,
            h,
            Intrinsics {
                fx: f,
                fy: f,
                cx: w as f64 / 2.0,
                cy: h as f64 / 2.0,
                skew: 0.0,
            },
            Distortion::none(),
        )
        .ok()?;
        let rig = StereoRig::new(
            camera.clone(),
            camera,
            Pose::from_translation(Vector3::new(0.004, 0.0, 0.0)),
        )
        .ok()?;
        Some((world_t_cam, rig))
    }

    fn render_orbit(&mut self) -> anyhow::Result<()> {
        let frame = self.runner.frame();
        if self
            .orbit_view
            .as_ref()
            .is_some_and(|(f, o, _)| *f == frame && *o == self.orbit)
        {
            return Ok(());
        }
        let Some((world_t_cam, rig)) = self.orbit_camera() else {
            return Ok(());
        };
        if self.orbit_renderer.is_none() {
            let gpu = self.runner.twin().camera().gpu().clone();
            let settings = RenderSettings {
                supersampling: 1,
                msaa_samples: 1,
                sensor: ctwin_render::SensorSettings::ideal(),
                ..RenderSettings::default()
            };
            self.orbit_renderer = Some(StereoRenderer::with_gpu(gpu, rig, settings)?);
        }
        let renderer = self.orbit_renderer.as_mut().expect("made above");
        let scene = self.runner.twin().scene().clone();
        let images = renderer.render(&scene, &world_t_cam, None, 0, false)?;
        self.orbit_view = Some((frame, self.orbit, Arc::new(images.left)));
        Ok(())
    }

    /// Each arm's target, true and vision frames projected into the 3-D view, and the drag
    /// axes at the first arm's target.
    #[allow(clippy::type_complexity)]
    fn orbit_overlay(
        &self,
        arms: &[ArmView],
    ) -> (Vec<[Option<[[f64; 2]; 4]>; 3]>, Option<[Vector3<f64>; 2]>) {
        let Some((world_t_cam, rig)) = self.orbit_camera() else {
            return (Vec::new(), None);
        };
        let cam_t_world = world_t_cam.inverse();
        let spec = self.runner.spec();
        let frames = arms
            .iter()
            .zip(&spec.arms)
            .map(|(arm, a)| {
                let cam_t_tc = cam_t_world * a.params.world_t_tc;
                let project = |p: &Pose| axes_in(&rig.left, &(cam_t_tc * *p), 0.008);
                [
                    project(&arm.target),
                    project(&arm.truth),
                    arm.vision.as_ref().and_then(project),
                ]
            })
            .collect();
        let drag = arms.first().zip(spec.arms.first()).and_then(|(arm, a)| {
            let cam_t_tc = cam_t_world * a.params.world_t_tc;
            let depth = (cam_t_tc * arm.target).translation.z;
            (depth > 1e-3).then(|| {
                let tc_r_cam = cam_t_tc.rotation.inverse();
                let per_px = depth / rig.left.intrinsics.fx;
                [
                    tc_r_cam * Vector3::x() * per_px,
                    tc_r_cam * Vector3::y() * per_px,
                ]
            })
        });
        (frames, drag)
    }
}

/// The free camera's centre (the middle of the trocars, the arms' first targets and the
/// lens) and its first orbit: from beside the endoscope, turned 35° and raised 20°, a little
/// further out than the lens, so that the tissue is behind what it shows.
fn default_orbit(spec: &LoopSpec) -> (Vector3<f64>, Orbit) {
    let lens = spec.world_t_ll.translation;
    let mut points = vec![lens];
    for a in &spec.arms {
        points.push(a.params.world_t_tc.translation);
        if let Some(t) = a.targets.first() {
            points.push((a.params.world_t_tc * *t).translation);
        }
    }
    let centre = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let back = lens - centre;
    let distance = (1.8 * back.norm()).clamp(0.12, 0.5);
    let yaw = back.y.atan2(back.x) + 35f64.to_radians();
    let pitch = (back.z / back.norm().max(1e-9)).asin() + 20f64.to_radians();
    (
        centre,
        Orbit {
            yaw,
            pitch: pitch.clamp(-1.4, 1.4),
            distance,
        },
    )
}

/// `ll_T_wm`'s axes projected into `camera` (origin, x, y, z ends), `length` long.
fn axes_in(camera: &CameraModel, lens_t_frame: &Pose, length: f64) -> Option<[[f64; 2]; 4]> {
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

fn marker_overlay(rig: &StereoRig, e: &ctwin_controller::tracker::MarkerEstimate) -> MarkerOverlay {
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

/// A lens's rendered region (full-resolution pixels, grey) pasted into a whole view at
/// [`VIEW_SCALE`], nearest pixel.
fn paste_region(view: &mut RgbImage, region: &crate::twin::LensPixels) {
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

/// A running mean that forgets slowly (a tenth of each new value).
fn mean_into(mean: &mut f64, value: f64) {
    *mean = if *mean == 0.0 {
        value
    } else {
        0.9 * *mean + 0.1 * value
    };
}

/// Frames per wall second over the last second or so.
#[derive(Default)]
struct FpsMeter {
    ticks: VecDeque<std::time::Instant>,
}

impl FpsMeter {
    fn tick(&mut self) {
        let now = std::time::Instant::now();
        self.ticks.push_back(now);
        while self
            .ticks
            .front()
            .is_some_and(|t| now.duration_since(*t).as_secs_f64() > 2.0)
        {
            self.ticks.pop_front();
        }
    }

    fn rate(&self) -> f64 {
        match (self.ticks.front(), self.ticks.back()) {
            (Some(a), Some(b)) if self.ticks.len() > 1 => {
                (self.ticks.len() - 1) as f64 / b.duration_since(*a).as_secs_f64().max(1e-9)
            }
            _ => 0.0,
        }
    }
}
