//! The live twin behind the sandbox, without any window: the runner's own loop (the same
//! [`LoopRunner`] and control cycle as `ctwin run`) plus what a person changes while it runs.
//! Everything the window shows comes out of [`Session::snapshot`]; everything it does goes
//! in as a [`Command`], so the loop can run on its own thread or inline in a test.

use anyhow::Context;
use ctwin_controller::kinematics::{Configuration, forward_kinematics};
use ctwin_geometry::Pose;
use ctwin_render::{GpuContext, StereoRenderer};
use ctwin_scenarios::runner::{LiveControls, LoopRunner};
use ctwin_scenarios::scenario::{Scenario, load_scenario};
use ctwin_scenarios::spec::{LoopSpec, Recording};
use ctwin_sim::manipulator::Mismatch;
use ctwin_twin::KeyOverMarker;
use image::RgbImage;
use nalgebra::Vector3;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;

mod orbit;
mod snapshot;
mod view_worker;
mod views;

pub use orbit::Orbit;
use orbit::default_orbit;
use snapshot::mean_into;
pub use snapshot::{ArmView, MarkerOverlay, PlotSample, Snapshot, StereoView};
pub use views::NativeViews;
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
    /// The views' own thread, when they are drawn apart from the loop.
    view_worker: Option<view_worker::ViewWorker>,
    /// The orbit of the last 3-D view asked of the views' thread.
    orbit_requested: Option<Orbit>,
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
            view_worker: None,
            orbit_requested: None,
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

    /// Draw the endoscope's and the 3-D views on a thread of their own, with their own
    /// device, so that the loop never waits for them (a loop behind a window on a software
    /// adapter). Views drawn into the window's textures ([`set_native_views`](Self::set_native_views),
    /// a GPU adapter) stay on the loop's device. `false` when the thread could not start (the
    /// views are then drawn in line).
    pub fn draw_views_apart(&mut self) -> bool {
        if self.native.is_some() {
            return false;
        }
        self.view_worker = view_worker::ViewWorker::spawn().ok();
        self.view_worker.is_some()
    }

    /// Whether views drawn apart wait to be shown (a new snapshot shows them).
    pub fn views_drawn(&self) -> bool {
        self.view_worker
            .as_ref()
            .is_some_and(view_worker::ViewWorker::has_drawn)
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
                    images: ctwin_scenarios::spec::ImageOptions {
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

    /// Note something for the status line.
    pub fn set_message(&mut self, message: String) {
        self.message = Some(message);
    }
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
