//! MCAP recording of a run with Foxglove's schemas (DESIGN.md §10), one context per run so
//! that concurrent runs never mix: per-lens `CompressedImage` (PNG, every `images_every`
//! frames, the rendered regions placed in a black full frame) with `CameraCalibration`,
//! `FrameTransforms` (world → tc → ll → rl, tc → tip, tip_target, tip_vision), the target, true
//! and vision poses as `PoseInFrame`, and the configuration, errors, mode and mode switches as
//! JSON-schema messages that plot in Foxglove.

use super::Sample;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::control::ModeEvent;
use foxglove::schemas::{
    CameraCalibration, CompressedImage, FrameTransform, FrameTransforms, PoseInFrame, Quaternion,
    Timestamp, Vector3,
};
use foxglove::{Channel, Context, McapWriterHandle};
use image::RgbImage;
use serde::Serialize;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;

/// Errors and state of one cycle, as a plottable message.
#[derive(Debug, Serialize, foxglove::Encode)]
struct CycleState {
    position_error_mm: f64,
    orientation_error_deg: f64,
    vision_position_error_mm: f64,
    vision_orientation_error_deg: f64,
    /// 0 closed loop, 1 predicted, 2 open loop.
    mode: u32,
    configuration: Vec<f64>,
    rate: Vec<f64>,
}

/// A mode switch or a rejected measurement.
#[derive(Debug, Serialize, foxglove::Encode)]
struct ModeSwitch {
    time_s: f64,
    from: String,
    to: String,
    cause: String,
    detail: String,
}

/// An open recording.
pub struct Recorder {
    _context: Arc<Context>,
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    images: [Channel<CompressedImage>; 2],
    calibrations: [Channel<CameraCalibration>; 2],
    tf: Channel<FrameTransforms>,
    poses: [Channel<PoseInFrame>; 3],
    state: Channel<CycleState>,
    switches: Channel<ModeSwitch>,
    rig: StereoRig,
    /// Images every this many frames (0: none).
    pub images_every: usize,
}

fn stamp(time: f64) -> Option<Timestamp> {
    let ns = (time.max(0.0) * 1e9).round() as u64;
    Some(Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

fn transform(time: f64, parent: &str, child: &str, p: &Pose) -> FrameTransform {
    let q = p.quaternion_xyzw();
    FrameTransform {
        timestamp: stamp(time),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(Vector3 {
            x: p.translation.x,
            y: p.translation.y,
            z: p.translation.z,
        }),
        rotation: Some(Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        }),
    }
}

fn pose_in(time: f64, frame: &str, p: &Pose) -> PoseInFrame {
    let q = p.quaternion_xyzw();
    PoseInFrame {
        timestamp: stamp(time),
        frame_id: frame.into(),
        pose: Some(foxglove::schemas::Pose {
            position: Some(Vector3 {
                x: p.translation.x,
                y: p.translation.y,
                z: p.translation.z,
            }),
            orientation: Some(Quaternion {
                x: q[0],
                y: q[1],
                z: q[2],
                w: q[3],
            }),
        }),
    }
}

impl Recorder {
    /// Create `path` (it must not exist yet).
    pub fn create(path: &Path, rig: &StereoRig, images_every: usize) -> anyhow::Result<Self> {
        let context = Context::new();
        let writer = context.mcap_writer().create_new_buffered_file(path)?;
        let ch = |topic: &str| context.channel_builder(topic);
        Ok(Self {
            images: [ch("/ll/image").build(), ch("/rl/image").build()],
            calibrations: [ch("/ll/calibration").build(), ch("/rl/calibration").build()],
            tf: ch("/tf").build(),
            poses: [
                ch("/tip/target").build(),
                ch("/tip/true").build(),
                ch("/tip/vision").build(),
            ],
            state: ch("/control/state").build(),
            switches: ch("/control/mode_switch").build(),
            writer: Some(writer),
            _context: context,
            rig: rig.clone(),
            images_every,
        })
    }

    /// Record frame `k` at `time` (s): `world_t_tc` the believed mounting, `tc_t_ll` the
    /// registration, `images` the rendered region of both lenses with its origin.
    pub fn frame(
        &self,
        k: usize,
        sample: &Sample,
        world_t_tc: &Pose,
        tc_t_ll: &Pose,
        images: Option<(&RgbImage, &RgbImage, u32, u32)>,
    ) -> anyhow::Result<()> {
        let t = sample.time;
        let mut transforms = vec![
            transform(t, "world", "tc", world_t_tc),
            transform(t, "tc", "ll", tc_t_ll),
            transform(t, "ll", "rl", &self.rig.ll_t_rl),
            transform(t, "tc", "tip", &sample.truth),
            transform(t, "tc", "tip_target", &sample.target),
        ];
        if let Some(v) = &sample.vision {
            transforms.push(transform(t, "tc", "tip_vision", v));
        }
        self.tf
            .log_with_time(&FrameTransforms { transforms }, (t * 1e9) as u64);
        self.poses[0].log_with_time(&pose_in(t, "tc", &sample.target), (t * 1e9) as u64);
        self.poses[1].log_with_time(&pose_in(t, "tc", &sample.truth), (t * 1e9) as u64);
        if let Some(v) = &sample.vision {
            self.poses[2].log_with_time(&pose_in(t, "tc", v), (t * 1e9) as u64);
        }
        let err = |a: &Pose, b: &Pose| {
            (
                (a.translation - b.translation).norm() * 1e3,
                ctwin_controller::pose::angle_error(&a.rotation, &b.rotation)
                    .norm()
                    .to_degrees(),
            )
        };
        let (pe, re) = err(&sample.target, &sample.truth);
        let (vpe, vre) = sample
            .vision
            .map_or((f64::NAN, f64::NAN), |v| err(&v, &sample.truth));
        self.state.log_with_time(
            &CycleState {
                position_error_mm: pe,
                orientation_error_deg: re,
                vision_position_error_mm: vpe,
                vision_orientation_error_deg: vre,
                mode: sample.mode as u32,
                configuration: sample.configuration.as_vector().iter().copied().collect(),
                rate: sample.rate.to_vec(),
            },
            (t * 1e9) as u64,
        );
        if let Some((left, right, x, y)) = images
            && self.images_every > 0
            && k.is_multiple_of(self.images_every)
        {
            let cal = self.rig.rectified();
            for (lens, (img, c)) in [(left, &cal.left), (right, &cal.right)]
                .into_iter()
                .enumerate()
            {
                let frame = if lens == 0 { "ll" } else { "rl" };
                let mut full = RgbImage::new(c.width, c.height);
                image::imageops::replace(&mut full, img, x as i64, y as i64);
                let mut png = Vec::new();
                full.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
                self.images[lens].log_with_time(
                    &CompressedImage {
                        timestamp: stamp(t),
                        frame_id: frame.into(),
                        data: png.into(),
                        format: "png".into(),
                    },
                    (t * 1e9) as u64,
                );
                self.calibrations[lens].log_with_time(
                    &CameraCalibration {
                        timestamp: stamp(t),
                        frame_id: frame.into(),
                        width: c.width,
                        height: c.height,
                        distortion_model: c.distortion_model.clone(),
                        d: c.D.to_vec(),
                        k: c.K.to_vec(),
                        r: c.R.to_vec(),
                        p: c.P.to_vec(),
                    },
                    (t * 1e9) as u64,
                );
            }
        }
        Ok(())
    }

    /// Record a mode switch or rejected measurement.
    pub fn event(&self, e: &ModeEvent) {
        self.switches.log_with_time(
            &ModeSwitch {
                time_s: e.time,
                from: format!("{:?}", e.from),
                to: format!("{:?}", e.to),
                cause: format!("{:?}", e.cause),
                detail: e.detail.clone(),
            },
            (e.time * 1e9) as u64,
        );
    }

    /// Finish the file (also done, less carefully, when dropped).
    pub fn close(mut self) -> anyhow::Result<()> {
        if let Some(w) = self.writer.take() {
            w.close()?;
        }
        Ok(())
    }
}
