//! The twin: simulated arms and a rendered endoscope behind the controller's driver traits.
//!
//! - each arm's [`SimulatedArm`](ctwin_sim::manipulator::SimulatedArm) is its
//!   [`ManipulatorDriver`];
//! - the [`TwinCamera`] is the [`StereoFrameSource`](ctwin_controller::driver::StereoFrameSource);
//! - the ground truth (true shapes, mounting, the scene) is the separate [`GroundTruth`]
//!   interface, read only by recordings and statistics, never by the control cycle.
//!
//! A frame of the twin: [`Twin::expose`] shows the world as it is to the camera,
//! the control cycle runs on [`Twin::devices`], then [`Twin::advance`] lets the period pass.
#![deny(missing_docs)]

mod arm;
mod camera;
pub mod coupling;
mod error;
mod task;

pub use arm::{TwinArm, wm_t_tip};
use camera::Exposure;
pub use camera::{LensPixels, RenderedRegion, TwinCamera, WholeViewRequest};
pub use coupling::CouplingSettings;
pub use task::{CouplingStats, TimedEvent, TwinTask};

use ctwin_controller::driver::{ManipulatorDriver, Timestamp};
use ctwin_controller::kinematics::Frames;
use ctwin_geometry::Pose;
use ctwin_render::scene::Occluder;
use ctwin_render::{Scene, Tissue};
use nalgebra::{Rotation3, Vector3};

pub use error::TwinError;

/// A hex key in front of one arm's marker: `offset` (m) to the side of the line of sight (0:
/// right over it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeyOverMarker {
    /// Which arm's marker.
    pub arm: usize,
    /// Lateral offset (m).
    pub offset: f64,
}

/// The truth of one arm at the last exposure.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmTruth {
    /// True `tc_T_tip`, in the believed trocar frame (where targets are given).
    pub tc_t_tip: Pose,
    /// Every frame of the arm, in the true trocar frame.
    pub frames: Frames,
    /// `world_T_tc` as the controller believes it.
    pub world_t_tc: Pose,
    /// `world_T_tc` as it is.
    pub true_world_t_tc: Pose,
    /// `wm_T_tip`.
    pub wm_t_tip: Pose,
}

/// What only a simulation knows: for recordings and statistics, never for the control cycle.
pub trait GroundTruth {
    /// Arm `k`'s truth.
    fn arm_truth(&self, k: usize) -> Result<ArmTruth, TwinError>;
    /// The true pose of the endoscope's left lens, `world_T_ll`.
    fn world_t_ll(&self) -> &Pose;
    /// What the last exposure showed.
    fn scene(&self) -> &Scene;
}

/// The endoscope's own clock (SI): it exposes once a `period` (not the control period),
/// each exposure integrating over `exposure` seconds (the arm's motion over it blurs the
/// image), stamped at mid-exposure, and arriving `latency` after that stamp plus a seeded
/// `jitter` (uniform in `[0, jitter]`), in order, never before the exposure ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraClock {
    /// Time between exposures (s).
    pub period: f64,
    /// From mid-exposure to arrival (s).
    pub latency: f64,
    /// The latency's seeded spread (s).
    pub jitter: f64,
    /// Exposure time (s): the motion it integrates is rendered at the control period's
    /// instants within it (none below one period).
    pub exposure: f64,
}

impl CameraClock {
    /// Whether its numbers are a clock: positive period, finite non-negative rest.
    pub fn is_valid(&self) -> bool {
        self.period.is_finite()
            && self.period > 0.0
            && [self.latency, self.jitter, self.exposure]
                .iter()
                .all(|v| v.is_finite() && *v >= 0.0)
    }
}

/// Simulated arms and one rendered endoscope.
pub struct Twin {
    arms: Vec<TwinArm>,
    camera: TwinCamera,
    world_t_ll: Pose,
    tissue: Option<Tissue>,
    dt: f64,
    frame: u64,
    seed: u64,
    scene: Scene,
    task: Option<TwinTask>,
    /// The camera's own clock (`None`: an exposure every period, arriving at once).
    clock: Option<CameraClock>,
    /// When the next exposure ends (s).
    next_exposure: f64,
    /// Exposures taken so far on the clock (the jitter's stream).
    exposures: u64,
    /// The last periods' instants (before this one), for exposures that span several.
    recent: std::collections::VecDeque<Exposure>,
}

impl Twin {
    /// `arms` seen by `camera` from `world_t_ll`, stepped every `dt` seconds, sensor noise
    /// seeded from `seed` (frame `k` uses `seed + k`); tissue 140 mm in front of the lens.
    pub fn new(
        arms: Vec<TwinArm>,
        camera: TwinCamera,
        world_t_ll: Pose,
        dt: f64,
        seed: u64,
    ) -> Self {
        let tissue = Some(Tissue {
            world_t_plane: world_t_ll
                * Pose::from_rpy(std::f64::consts::PI, 0.0, 0.0, Vector3::new(0.0, 0.0, 0.14)),
            size: 0.4,
        });
        Self {
            arms,
            camera,
            world_t_ll,
            tissue,
            dt,
            frame: 0,
            seed,
            scene: Scene::default(),
            task: None,
            clock: None,
            next_exposure: 0.0,
            exposures: 0,
            recent: std::collections::VecDeque::new(),
        }
    }

    /// Put the camera on its own clock (from the next exposure on).
    pub fn with_camera_clock(mut self, clock: CameraClock) -> Result<Self, TwinError> {
        if !clock.is_valid() {
            return Err(TwinError::Clock(format!("{clock:?}")));
        }
        self.clock = Some(clock);
        self.next_exposure = self.frame as f64 * self.dt;
        Ok(self)
    }

    /// The camera's clock, if it has its own.
    pub fn camera_clock(&self) -> Option<&CameraClock> {
        self.clock.as_ref()
    }

    /// The twin with the suture's task physics (needle, grape, grasps) beside the arms.
    pub fn with_task(mut self, task: TwinTask) -> Self {
        self.task = Some(task);
        self
    }

    /// The task physics, if any (ground truth).
    pub fn task(&self) -> Option<&TwinTask> {
        self.task.as_ref()
    }

    /// Replace the tissue background (`None`: none).
    pub fn set_tissue(&mut self, tissue: Option<Tissue>) {
        self.tissue = tissue;
    }

    /// The arms.
    pub fn arms(&self) -> &[TwinArm] {
        &self.arms
    }

    /// The arms, to change their loads or plants between frames.
    pub fn arms_mut(&mut self) -> &mut [TwinArm] {
        &mut self.arms
    }

    /// The camera (its last rendered pixels, its adapter).
    pub fn camera(&self) -> &TwinCamera {
        &self.camera
    }

    /// The camera, to ask it for a whole view.
    pub fn camera_mut(&mut self) -> &mut TwinCamera {
        &mut self.camera
    }

    /// Frames exposed so far.
    pub fn frame(&self) -> u64 {
        self.frame
    }

    /// The stamp of frame `k`: `k · dt` on the twin's clock (ns), the simulated arms'
    /// clocks' reading after `k` periods, so that a lock-step frame and the joint states
    /// read with it carry the same stamp.
    pub fn stamp_of(&self, k: u64) -> Timestamp {
        Timestamp((k as f64 * self.dt * 1e9).round() as u64)
    }

    /// Move the endoscope to `world_t_ll` (a camera drifting off its registration): the
    /// next exposure is taken from there; the tissue stays where it was.
    pub fn set_world_t_ll(&mut self, world_t_ll: Pose) {
        self.world_t_ll = world_t_ll;
    }

    /// Show the world as it is now to the camera (its next frame), with a hex key over a
    /// marker when `key` says so.
    pub fn expose(&mut self, key: Option<KeyOverMarker>) -> Result<(), TwinError> {
        let mut scene = Scene {
            tissue: self.tissue,
            ..Scene::default()
        };
        for arm in &self.arms {
            let (instrument, marker) = arm.instrument()?;
            scene.instruments.push(instrument);
            scene.markers.push(marker);
        }
        if let Some(task) = &self.task {
            let (needle, grape) = task.scene_parts();
            scene.needles.push(needle);
            scene.spheres.push(grape);
        }
        if let Some(key) = key {
            let marker = scene
                .markers
                .get(key.arm)
                .ok_or(TwinError::NoArm(key.arm))?;
            scene.occluders.push(hex_key_over(
                &self.world_t_ll,
                &marker.world_t_wm,
                key.offset,
            ));
        }
        let stamp = self.stamp_of(self.frame);
        let seed = self.seed.wrapping_add(self.frame);
        match self.clock {
            None => self
                .camera
                .expose(scene.clone(), self.world_t_ll, stamp, seed),
            Some(clock) => self.expose_on_clock(&clock, &scene, stamp, seed),
        }
        self.scene = scene;
        Ok(())
    }

    /// On the camera's own clock: when an exposure ends now it is taken over the instants it
    /// spans (the last periods' and this one); the last periods' instants are kept only when
    /// an exposure spans more than one.
    fn expose_on_clock(&mut self, clock: &CameraClock, scene: &Scene, stamp: Timestamp, seed: u64) {
        let now = self.frame as f64 * self.dt;
        let spans = (clock.exposure / self.dt + 1e-9).floor() as usize + 1;
        let instant = || Exposure {
            scene: scene.clone(),
            world_t_ll: self.world_t_ll,
            stamp,
            seed,
        };
        self.camera.set_now(stamp);
        if now + 1e-9 * self.dt >= self.next_exposure {
            while self.next_exposure <= now + 1e-9 * self.dt {
                self.next_exposure += clock.period;
            }
            let mut subs: Vec<Exposure> = self.recent.iter().cloned().collect();
            subs.push(instant());
            let mid = subs.iter().map(|e| e.stamp.as_secs_f64()).sum::<f64>() / subs.len() as f64;
            let u = unit_draw(self.seed, self.exposures);
            self.exposures += 1;
            let arrival = (mid + clock.latency + u * clock.jitter).max(now);
            self.camera.expose_over(
                subs,
                Timestamp::from_secs_f64(mid).unwrap_or(stamp),
                Timestamp::from_secs_f64(arrival).unwrap_or(stamp),
            );
        }
        if spans > 1 {
            self.recent.push_back(instant());
            while self.recent.len() > spans - 1 {
                self.recent.pop_front();
            }
        }
    }

    /// The devices the control cycle talks to: the camera and each arm's driver, in order.
    pub fn devices(&mut self) -> (&mut TwinCamera, Vec<&mut dyn ManipulatorDriver>) {
        let drivers = self
            .arms
            .iter_mut()
            .map(|a| a.driver() as &mut dyn ManipulatorDriver)
            .collect();
        (&mut self.camera, drivers)
    }

    /// Arm `k`'s driver.
    pub fn arm_driver(&mut self, k: usize) -> Option<&mut dyn ManipulatorDriver> {
        self.arms
            .get_mut(k)
            .map(|a| a.driver() as &mut dyn ManipulatorDriver)
    }

    /// Let one period pass: every arm integrates its command and is solved again.
    pub fn advance(&mut self) -> Result<(), TwinError> {
        for arm in &mut self.arms {
            arm.advance(self.dt)?;
        }
        if let Some(task) = &mut self.task {
            let time = (self.frame + 1) as f64 * self.dt;
            task.advance(&mut self.arms, time, self.dt)?;
        }
        self.frame += 1;
        Ok(())
    }
}

impl GroundTruth for Twin {
    fn arm_truth(&self, k: usize) -> Result<ArmTruth, TwinError> {
        let arm = self.arms.get(k).ok_or(TwinError::NoArm(k))?;
        Ok(ArmTruth {
            tc_t_tip: arm.true_tip()?,
            frames: arm.state()?.frames,
            world_t_tc: *arm.world_t_tc(),
            true_world_t_tc: *arm.true_world_t_tc(),
            wm_t_tip: *arm.wm_t_tip(),
        })
    }

    fn world_t_ll(&self) -> &Pose {
        &self.world_t_ll
    }

    fn scene(&self) -> &Scene {
        &self.scene
    }
}

/// A uniform draw in `[0, 1)` for the `k`-th exposure of a run seeded `seed` (SplitMix64):
/// the same run, the same jitter.
fn unit_draw(seed: u64, k: u64) -> f64 {
    let mut z = seed
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(k.wrapping_add(0x5eed_c10c))
        .wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// A hex key 12 mm in front of the marker at `world_t_wm`, across the image's vertical,
/// `offset` (m) to the side of the line of sight.
fn hex_key_over(world_t_ll: &Pose, world_t_wm: &Pose, offset: f64) -> Occluder {
    let ll_p = world_t_ll
        .inverse()
        .transform_point(&world_t_wm.translation.into());
    let at = world_t_ll.transform_point(&nalgebra::Point3::new(
        ll_p.x + offset,
        ll_p.y,
        ll_p.z - 0.012,
    ));
    Occluder::HexKey {
        world_t_key: Pose::new(
            world_t_ll.rotation
                * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            at.coords,
        ),
        across_flats: 8e-3,
        length: 0.08,
    }
}
