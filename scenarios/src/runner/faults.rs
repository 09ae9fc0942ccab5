//! Injected faults (`[faults]`): the twin's camera and drivers wrapped so that frames drop,
//! come late, freeze, lose rows or flash, encoders read noisy or offset, `servo_jv` is
//! refused and `measured_js` times out, each drawn from the faults' own seeded streams. The
//! wrappers also watch every command that reaches a driver: its rates, their change since the
//! last accepted command, the joints against their limits, and finiteness.

use crate::record::FaultCounts;
use crate::seeded::Stream;
use crate::spec::Faults;
use ctwin_controller::CycleError;
use ctwin_controller::DriverError;
use ctwin_controller::control::{ArmGoal, ControlCycle, CycleReport, MotionLimits};
use ctwin_controller::driver::{
    JawState, JointState, ManipulatorDriver, StereoFrame, StereoFrameSource,
};
use ctwin_controller::kinematics::{Configuration, ConfigurationRate, ManipulatorGeometry};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::{GreyImage, Rect};
use nalgebra::{Vector3, Vector6};
use std::cell::RefCell;
use std::collections::VecDeque;

/// Relative slack of the limit checks: the limiter's own rounding, nothing more.
const SLACK: f64 = 1e-9;

/// One arm's command watch.
struct Watch {
    limits: MotionLimits,
    geometry: ManipulatorGeometry,
    accepted: Vector6<f64>,
    accepted_at: Option<f64>,
}

/// The faults of one run, with their streams and counts.
pub struct FaultInjector {
    faults: Faults,
    dt: f64,
    camera_rng: Stream,
    arm_rngs: Vec<Stream>,
    watches: Vec<Watch>,
    queue: VecDeque<(f64, StereoFrame)>,
    frozen: Option<StereoFrame>,
    drift_axes: (Vector3<f64>, Vector3<f64>),
    /// The time of the cycle being run (s).
    now: f64,
    /// The counts so far.
    counts: FaultCounts,
}

impl FaultInjector {
    /// Faults for a run at period `dt` whose arms have `limits` and `geometries`.
    pub fn new(faults: &Faults, dt: f64, arms: &[(MotionLimits, ManipulatorGeometry)]) -> Self {
        let mut axes = Stream::for_run(faults.seed, 3000);
        let mut unit = || {
            let v = Vector3::new(axes.normal(), axes.normal(), axes.normal());
            v / v.norm().max(1e-12)
        };
        let drift_axes = (unit(), unit());
        Self {
            faults: faults.clone(),
            dt,
            camera_rng: Stream::for_run(faults.seed, 1000),
            arm_rngs: (0..arms.len())
                .map(|a| Stream::for_run(faults.seed, 2000 + a as u64))
                .collect(),
            watches: arms
                .iter()
                .map(|(limits, geometry)| Watch {
                    limits: *limits,
                    geometry: *geometry,
                    accepted: Vector6::zeros(),
                    accepted_at: None,
                })
                .collect(),
            queue: VecDeque::new(),
            frozen: None,
            drift_axes,
            now: 0.0,
            counts: FaultCounts::default(),
        }
    }

    /// Start the cycle at `time` (s).
    pub fn begin_cycle(&mut self, time: f64) {
        self.now = time;
    }

    /// The endoscope's drift `ll_T_ll'` at `time`: the true lens pose is the believed one
    /// times this.
    pub fn drift(&self, time: f64) -> Pose {
        let (t, r) = self.drift_axes;
        let rot = r * self.faults.drift_rad_per_s * time;
        Pose::from_rpy(rot.x, rot.y, rot.z, t * self.faults.drift_m_per_s * time)
    }

    /// Record the drift reached at `time`.
    pub fn note_drift(&mut self, time: f64) {
        self.counts.drift_final_mm = self.faults.drift_m_per_s * time * 1e3;
        self.counts.drift_final_deg = (self.faults.drift_rad_per_s * time).to_degrees();
    }

    /// The camera seen through the faults.
    pub fn camera<'a>(
        faults: &'a RefCell<Self>,
        inner: &'a mut dyn StereoFrameSource,
    ) -> FaultyCamera<'a> {
        FaultyCamera { inner, faults }
    }

    /// Arm `a`'s driver seen through the faults.
    pub fn driver<'a>(
        faults: &'a RefCell<Self>,
        a: usize,
        inner: &'a mut dyn ManipulatorDriver,
    ) -> FaultyDriver<'a> {
        FaultyDriver {
            inner,
            faults,
            arm: a,
        }
    }

    fn in_frozen_window(&self, time: f64) -> bool {
        self.faults
            .frozen
            .iter()
            .any(|(a, b)| (*a..*b).contains(&time))
    }

    /// One fresh frame through the faults: kept for delivery (with its arrival time) or
    /// dropped.
    fn admit(&mut self, frame: StereoFrame) -> Result<(), DriverError> {
        let f = &self.faults;
        let rng = &mut self.camera_rng;
        // Always six draws per frame, so one fault's probability does not move another's.
        let [u_drop, u_late, u_delay, u_rows, u_row_at, u_flash] = [(); 6].map(|_| rng.unit());
        if u_drop < f.drop_probability {
            self.counts.frames_dropped += 1;
            return Ok(());
        }
        let time = frame.stamp().as_secs_f64();
        let mut frame = frame;
        if self.in_frozen_window(time) {
            let held = self.frozen.get_or_insert_with(|| frame.clone());
            frame = StereoFrame::new(
                frame.stamp(),
                frame.sequence(),
                held.left().clone(),
                held.right().clone(),
            )?;
            self.counts.frames_frozen += 1;
        } else {
            self.frozen = None;
        }
        if u_rows < f.rows_lost_probability {
            frame = map_images(&frame, |img| {
                lose_rows(img, u_row_at, self.faults.rows_lost)
            })?;
            self.counts.frames_rows_lost += 1;
        }
        if u_flash < f.flash_probability {
            frame = map_images(&frame, |img| Ok(img.filled(1.0)))?;
            self.counts.frames_flashed += 1;
        }
        let delay = if u_late < f.late_probability {
            self.counts.frames_late += 1;
            let d = f.late_s[0] + (f.late_s[1] - f.late_s[0]) * u_delay;
            if d >= self.dt {
                self.counts.frames_late_missed_cycle += 1;
            }
            d
        } else {
            0.0
        };
        self.queue.push_back((time + delay, frame));
        Ok(())
    }

    /// The newest frame that has arrived by this cycle's deadline (its time plus a period);
    /// older ones it supersedes are dropped, as a camera driver keeps only its newest.
    fn deliver(&mut self) -> Option<StereoFrame> {
        let deadline = self.now + self.dt * (1.0 - 1e-6);
        let mut newest = None;
        let mut later = VecDeque::new();
        while let Some((arrival, frame)) = self.queue.pop_front() {
            if arrival <= deadline {
                newest = Some(frame);
            } else {
                later.push_back((arrival, frame));
            }
        }
        self.queue = later;
        newest
    }

    /// Finish the run's counts with the cycle's and the record's.
    pub fn finish(
        mut self,
        counters: &ctwin_controller::control::CycleCounters,
        arms: &[crate::record::ArmRecord],
        closed_loop: &[bool],
    ) -> FaultCounts {
        self.counts.cycles_without_frame = counters.missing_frames;
        self.counts.stale_frames = counters.stale_frames;
        self.counts.frozen_frames_detected = counters.frozen_frames;
        for (arm, closed) in arms.iter().zip(closed_loop) {
            if !closed {
                continue;
            }
            let mut since: Option<f64> = None;
            let mut seen_closed = false;
            for s in &arm.samples {
                let is_closed = s.mode == ctwin_controller::control::Mode::ClosedLoop;
                match (is_closed, since) {
                    (true, Some(t0)) => {
                        self.counts.recoveries += 1;
                        self.counts.worst_recovery_s =
                            self.counts.worst_recovery_s.max(s.time - t0);
                        since = None;
                    }
                    (false, None) if seen_closed => since = Some(s.time),
                    _ => {}
                }
                seen_closed |= is_closed;
            }
            if since.is_some() {
                self.counts.unrecovered += 1;
            }
        }
        self.counts
    }
}

/// Both images of `frame` through `f`.
fn map_images(
    frame: &StereoFrame,
    f: impl Fn(&GreyImage) -> Result<GreyImage, DriverError>,
) -> Result<StereoFrame, DriverError> {
    StereoFrame::new(
        frame.stamp(),
        frame.sequence(),
        f(frame.left())?,
        f(frame.right())?,
    )
    .map_err(DriverError::from)
}

/// `img` with a band of `rows` rows read as black, starting at the fraction `at` of its
/// height.
fn lose_rows(img: &GreyImage, at: f64, rows: u32) -> Result<GreyImage, DriverError> {
    let rect: Rect = *img.rect();
    let (w, h) = (rect.width(), rect.height());
    let mut data = img.data().to_vec();
    let first = ((at * h as f64) as usize).min(h);
    for y in first..(first + rows as usize).min(h) {
        data[y * w..(y + 1) * w].fill(0.0);
    }
    GreyImage::new(img.frame_width(), img.frame_height(), rect, data)
        .map_err(|e| DriverError::Device(format!("corrupting a frame: {e}")))
}

/// The camera through the faults.
pub struct FaultyCamera<'a> {
    inner: &'a mut dyn StereoFrameSource,
    faults: &'a RefCell<FaultInjector>,
}

impl StereoFrameSource for FaultyCamera<'_> {
    fn rig(&self) -> &StereoRig {
        self.inner.rig()
    }

    fn request_regions(&mut self, regions: &[Rect; 2]) {
        self.inner.request_regions(regions);
    }

    fn request_region_parts(&mut self, parts: &[Vec<Rect>; 2]) {
        self.inner.request_region_parts(parts);
    }

    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        let mut faults = self.faults.borrow_mut();
        if let Some(frame) = self.inner.next_stereo_frame()? {
            faults.admit(frame)?;
        }
        Ok(faults.deliver())
    }
}

/// One arm's driver through the faults, its commands watched.
pub struct FaultyDriver<'a> {
    inner: &'a mut dyn ManipulatorDriver,
    faults: &'a RefCell<FaultInjector>,
    arm: usize,
}

impl ManipulatorDriver for FaultyDriver<'_> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn measured_js(&mut self) -> Result<JointState, DriverError> {
        let mut guard = self.faults.borrow_mut();
        let injector = &mut *guard;
        let f = &injector.faults;
        let rng = &mut injector.arm_rngs[self.arm];
        let u_timeout = rng.unit();
        let noise: [f64; 6] = [(); 6].map(|_| rng.normal());
        if u_timeout < f.measured_timeout_probability {
            injector.counts.measured_timeouts += 1;
            return Err(DriverError::Transient("measured_js timed out".into()));
        }
        let mut state = self.inner.measured_js()?;
        let watch = &injector.watches[self.arm];
        let bounds = watch.geometry.limits.bounds();
        let psi = *state.position.as_vector();
        if (0..6).any(|k| {
            let [lo, hi] = bounds[k];
            let tol = SLACK * (1.0 + lo.abs().max(hi.abs()).min(1e3));
            psi[k] < lo - tol || psi[k] > hi + tol
        }) {
            injector.counts.joint_limit_violations += 1;
        }
        let offset_on = f.encoder_offset_at.is_some_and(|t| injector.now >= t);
        let mut q = psi;
        for k in 0..6 {
            let (sigma, offset) = if k == 1 {
                (f.encoder_noise_m, f.encoder_offset_m)
            } else {
                (f.encoder_noise_rad, f.encoder_offset_rad)
            };
            q[k] += sigma * noise[k] + if offset_on { offset } else { 0.0 };
        }
        if offset_on {
            injector.counts.offset_reads += 1;
        }
        state.position = Configuration::from_vector(q);
        Ok(state)
    }

    fn servo_jp(&mut self, goal: &Configuration) -> Result<(), DriverError> {
        self.inner.servo_jp(goal)
    }

    fn servo_jv(&mut self, rate: &ConfigurationRate) -> Result<(), DriverError> {
        let mut guard = self.faults.borrow_mut();
        let injector = &mut *guard;
        let refused =
            injector.arm_rngs[self.arm].unit() < injector.faults.servo_refused_probability;
        let now = injector.now;
        let counts = &mut injector.counts;
        let watch = &mut injector.watches[self.arm];
        let r = rate.0;
        counts.commands_checked += 1;
        if !r.iter().all(|v| v.is_finite()) {
            counts.non_finite_commands += 1;
        } else {
            let l = &watch.limits;
            if (0..6).any(|k| r[k].abs() > l.max_rate[k] * (1.0 + SLACK) + 1e-12) {
                counts.rate_violations += 1;
            }
            if let Some(at) = watch.accepted_at {
                let dt = now - at;
                if dt > 0.0
                    && (0..6).any(|k| {
                        (r[k] - watch.accepted[k]).abs()
                            > l.max_rate_change[k] * dt * (1.0 + 1e-6) + 1e-12
                    })
                {
                    counts.acceleration_violations += 1;
                }
            }
        }
        if refused {
            counts.servo_refused += 1;
            return Err(DriverError::Transient("servo_jv refused".into()));
        }
        self.inner.servo_jv(rate)?;
        watch.accepted = r;
        watch.accepted_at = Some(now);
        Ok(())
    }

    fn measured_cp(&mut self) -> Result<Option<Pose>, DriverError> {
        self.inner.measured_cp()
    }

    fn jaw_measured_js(&mut self) -> Result<Option<JawState>, DriverError> {
        self.inner.jaw_measured_js()
    }

    fn jaw_servo_jp(&mut self, angle: f64) -> Result<(), DriverError> {
        self.inner.jaw_servo_jp(angle)
    }
}

/// One control cycle with the twin's camera and drivers behind the faults' wrappers.
pub(super) fn step_through(
    faults: &RefCell<FaultInjector>,
    cycle: &mut ControlCycle,
    camera: &mut dyn StereoFrameSource,
    drivers: &mut [&mut dyn ManipulatorDriver],
    goals: &[ArmGoal],
) -> Result<CycleReport, CycleError> {
    let mut faulty_camera = FaultInjector::camera(faults, camera);
    let mut faulty: Vec<FaultyDriver<'_>> = drivers
        .iter_mut()
        .enumerate()
        .map(|(a, d)| FaultInjector::driver(faults, a, &mut **d))
        .collect();
    let mut faulty_dyn: Vec<&mut dyn ManipulatorDriver> = faulty
        .iter_mut()
        .map(|d| d as &mut dyn ManipulatorDriver)
        .collect();
    cycle.step(&mut faulty_camera, &mut faulty_dyn, goals)
}
