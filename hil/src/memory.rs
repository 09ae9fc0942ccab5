//! A robot process without hardware or twin, for tests, examples and benchmarks of the
//! transport: ideal arms ([`InMemoryManipulator`]) and a camera that paints a known pattern
//! into whatever regions are asked for.

use crate::server::RobotProcess;
use ctwin_controller::DriverError;
use ctwin_controller::driver::{
    InMemoryManipulator, ManipulatorDriver, StereoFrame, StereoFrameSource, Timestamp,
};
use ctwin_controller::kinematics::{Configuration, JointLimits};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::{GreyImage, Rect};

/// The grey value the [`PatternCamera`] paints at pixel (x, y) of the frame of `stamp`.
pub fn pattern(x: i32, y: i32, stamp: Timestamp) -> f32 {
    ((x * 3 + y * 7 + (stamp.0 / 1_000_000) as i32).rem_euclid(256)) as f32 / 255.0
}

/// A camera that paints [`pattern`] into the bounding box of the regions asked for.
pub struct PatternCamera {
    rig: StereoRig,
    parts: [Vec<Rect>; 2],
    exposed: Option<Timestamp>,
}

impl PatternCamera {
    /// A camera of `rig`.
    pub fn new(rig: StereoRig) -> Self {
        Self {
            rig,
            parts: [Vec::new(), Vec::new()],
            exposed: None,
        }
    }

    /// The next frame is of `stamp`.
    pub fn expose(&mut self, stamp: Timestamp) {
        self.exposed = Some(stamp);
    }
}

impl StereoFrameSource for PatternCamera {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn request_region_parts(&mut self, parts: &[Vec<Rect>; 2]) {
        self.parts = parts.clone();
    }

    fn next_stereo_frame(&mut self) -> Result<Option<StereoFrame>, DriverError> {
        let Some(stamp) = self.exposed.take() else {
            return Ok(None);
        };
        let (w, h) = (self.rig.left.width, self.rig.left.height);
        let whole = Rect {
            x0: 0,
            y0: 0,
            x1: w as i32,
            y1: h as i32,
        };
        let lens = |parts: &[Rect]| {
            let r = if parts.is_empty() {
                whole
            } else {
                Rect::bounding(parts).intersect(&whole)
            };
            let data = (r.y0..r.y1)
                .flat_map(|y| (r.x0..r.x1).map(move |x| pattern(x, y, stamp)))
                .collect();
            GreyImage::new(w, h, r, data).map_err(|e| DriverError::Device(e.to_string()))
        };
        Ok(Some(StereoFrame::new(
            stamp,
            0,
            lens(&self.parts[0])?,
            lens(&self.parts[1])?,
        )?))
    }
}

/// Ideal arms and a [`PatternCamera`], stepped every `dt`.
pub struct InMemoryRobot {
    arms: Vec<InMemoryManipulator>,
    camera: PatternCamera,
    dt: f64,
    period: u64,
}

impl InMemoryRobot {
    /// `arms` ideal arms at the default start configuration, a camera of `rig`, period `dt`.
    pub fn new(arms: usize, rig: StereoRig, dt: f64) -> Result<Self, DriverError> {
        let start = Configuration::default_start();
        Ok(Self {
            arms: (0..arms)
                .map(|k| {
                    InMemoryManipulator::new(&format!("arm{k}"), JointLimits::default(), start)
                })
                .collect::<Result<_, _>>()?,
            camera: PatternCamera::new(rig),
            dt,
            period: 0,
        })
    }
}

impl RobotProcess for InMemoryRobot {
    fn arm_count(&self) -> usize {
        self.arms.len()
    }

    fn expose(&mut self) -> Result<(), String> {
        let stamp = self.stamp();
        self.camera.expose(stamp);
        Ok(())
    }

    fn arm(&mut self, k: usize) -> &mut dyn ManipulatorDriver {
        &mut self.arms[k]
    }

    fn camera(&mut self) -> &mut dyn StereoFrameSource {
        &mut self.camera
    }

    fn stamp(&self) -> Timestamp {
        Timestamp((self.period as f64 * self.dt * 1e9).round() as u64)
    }

    fn period(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.dt)
    }

    fn advance(&mut self) -> Result<(), String> {
        for a in &mut self.arms {
            a.advance(self.dt);
        }
        self.period += 1;
        Ok(())
    }

    /// A made-up truth: arm `k` at `(k + 1) · 10 mm` along `z_tc`.
    fn truth_cp(&self, k: usize) -> Option<Pose> {
        Some(Pose::translation_z(0.01 * (k + 1) as f64))
    }
}
