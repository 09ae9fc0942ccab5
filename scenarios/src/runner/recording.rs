//! MCAP recording of a run with Foxglove's schemas (DESIGN.md §10), one context per run so
//! that concurrent runs never mix:
//! - `/ll/image`, `/rl/image`: `CompressedImage` (PNG, every `images_every` frames, the
//!   rendered regions placed in a black full frame), with `/ll/calibration`, `/rl/calibration`;
//! - `/tf`: `FrameTransforms` of every frame of DESIGN.md §2 each cycle: `world → tc` (the
//!   believed mounting, where targets are given), `world → tc_true` (the simulator's, with the
//!   registration error), `tc_true → 1b, 1e, 2b, 2e, tip` (the true shape), `tip → wm`,
//!   `tc → ll → rl`, `tc → tip_target`, and `tc → tip_vision → wm_vision` when the tracker
//!   saw the marker. (`wm0`, the tracker's intermediate frame, never leaves the tracker.)
//! - `/scene`: the instrument (tube, wrist, marker), the tissue and the occluder as a
//!   `SceneUpdate` in `world`;
//! - `/tip/target`, `/tip/true`, `/tip/vision`: `PoseInFrame` in `tc`;
//! - `/control/state` (errors, mode, configuration, rate) and `/control/mode_switch`: JSON
//!   schema messages that plot in Foxglove.
//!
//! The file is flushed (its open chunk finished) every second of run time, so a run killed
//! midway leaves a file a reader opens up to its last second.

use super::Sample;
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_controller::control::ModeEvent;
use ctwin_controller::kinematics::Frames;
use ctwin_render::Scene;
use ctwin_render::scene::Occluder;
use foxglove::schemas::{
    CameraCalibration, Color, CompressedImage, CubePrimitive, CylinderPrimitive, FrameTransform,
    FrameTransforms, LinePrimitive, Point3, PoseInFrame, Quaternion, SceneEntity,
    SceneEntityDeletion, SceneUpdate, Timestamp, Vector3,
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
    scene: Channel<SceneUpdate>,
    poses: [Channel<PoseInFrame>; 3],
    state: Channel<CycleState>,
    switches: Channel<ModeSwitch>,
    rig: StereoRig,
    /// Images every this many frames (0: none).
    pub images_every: usize,
    /// Finish the open chunk every this many frames.
    flush_every: usize,
}

/// Frames in one second of run time at period `dt`: how often a recording is flushed.
pub fn flush_every(dt: f64) -> usize {
    (1.0 / dt).round().max(1.0) as usize
}

/// The truth of one frame, for the transforms and the scene.
pub struct FrameTruth<'a> {
    /// Believed mounting `world_T_tc`.
    pub world_t_tc: &'a Pose,
    /// True mounting.
    pub true_world_t_tc: &'a Pose,
    /// Registration `tc_T_ll`.
    pub tc_t_ll: &'a Pose,
    /// The true frames of the arm, in the true trocar frame.
    pub frames: &'a Frames,
    /// `wm_T_tip`.
    pub wm_t_tip: &'a Pose,
    /// What was rendered.
    pub scene: &'a Scene,
}

fn stamp(time: f64) -> Option<Timestamp> {
    let ns = (time.max(0.0) * 1e9).round() as u64;
    Some(Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

fn transform(time: f64, parent: &str, child: &str, p: &Pose) -> FrameTransform {
    let pose = fox_pose(p);
    FrameTransform {
        timestamp: stamp(time),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: pose.position,
        rotation: pose.orientation,
    }
}

fn fox_pose(p: &Pose) -> foxglove::schemas::Pose {
    let q = p.quaternion_xyzw();
    foxglove::schemas::Pose {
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
    }
}

fn pose_in(time: f64, frame: &str, p: &Pose) -> PoseInFrame {
    PoseInFrame {
        timestamp: stamp(time),
        frame_id: frame.into(),
        pose: Some(fox_pose(p)),
    }
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// A cylinder of `diameter` from `a_t_base` along its z axis for `length`.
fn cylinder_along_z(
    a_t_base: &Pose,
    diameter: f64,
    length: f64,
    c: Option<Color>,
) -> CylinderPrimitive {
    CylinderPrimitive {
        pose: Some(fox_pose(&(*a_t_base * Pose::translation_z(length / 2.0)))),
        size: Some(Vector3 {
            x: diameter,
            y: diameter,
            z: length,
        }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: c,
    }
}

/// The scene's shapes as Foxglove entities in `world` (the instrument's tube as a thick line
/// strip, wrist and marker as cylinders, the tissue as a thin box, the key as a cylinder), and
/// the deletion of the occluder when there is none.
fn scene_update(time: f64, scene: &Scene) -> SceneUpdate {
    let entity = |id: &str| SceneEntity {
        timestamp: stamp(time),
        frame_id: "world".into(),
        id: id.into(),
        frame_locked: false,
        ..SceneEntity::default()
    };
    let mut entities = Vec::new();
    for (i, instrument) in scene.instruments.iter().enumerate() {
        let mut e = entity(&format!("instrument{i}"));
        e.lines.push(LinePrimitive {
            r#type: foxglove::schemas::line_primitive::Type::LineStrip as i32,
            pose: Some(fox_pose(&Pose::identity())),
            thickness: 2.0 * instrument.radius,
            scale_invariant: false,
            points: instrument
                .centerline
                .iter()
                .map(|p| Point3 {
                    x: p.translation.x,
                    y: p.translation.y,
                    z: p.translation.z,
                })
                .collect(),
            color: colour(0.75, 0.77, 0.8, 1.0),
            ..LinePrimitive::default()
        });
        e.cylinders.push(cylinder_along_z(
            &instrument.world_t_wrist,
            2.0 * instrument.radius,
            instrument.wrist_length,
            colour(0.55, 0.57, 0.6, 1.0),
        ));
        entities.push(e);
    }
    for (i, marker) in scene.markers.iter().enumerate() {
        let mut e = entity(&format!("marker{i}"));
        let length = ctwin_assets::geometry::Z_MAX - ctwin_assets::geometry::Z_MIN;
        e.cylinders.push(cylinder_along_z(
            &(marker.world_t_wm * Pose::translation_z(ctwin_assets::geometry::Z_MIN)),
            2.0 * ctwin_assets::geometry::RADIUS * 1.02,
            length,
            colour(0.1, 0.1, 0.1, 1.0),
        ));
        entities.push(e);
    }
    if let Some(t) = &scene.tissue {
        let mut e = entity("tissue");
        e.cubes.push(CubePrimitive {
            pose: Some(fox_pose(&t.world_t_plane)),
            size: Some(Vector3 {
                x: t.size,
                y: t.size,
                z: 1e-3,
            }),
            color: colour(0.8, 0.45, 0.45, 0.6),
        });
        entities.push(e);
    }
    let mut deletions = Vec::new();
    match scene.occluders.first() {
        Some(Occluder::HexKey {
            world_t_key,
            across_flats,
            length,
        }) => {
            let mut e = entity("occluder");
            e.cylinders.push(cylinder_along_z(
                &(*world_t_key * Pose::translation_z(-length / 2.0)),
                *across_flats,
                *length,
                colour(0.3, 0.3, 0.35, 1.0),
            ));
            entities.push(e);
        }
        None => deletions.push(SceneEntityDeletion {
            timestamp: stamp(time),
            r#type: foxglove::schemas::scene_entity_deletion::Type::MatchingId as i32,
            id: "occluder".into(),
        }),
    }
    SceneUpdate {
        deletions,
        entities,
    }
}

impl Recorder {
    /// Create `path` (it must not exist yet), recording images every `images_every` frames
    /// (0: none) and finishing the open chunk every `flush_every` frames.
    pub fn create(
        path: &Path,
        rig: &StereoRig,
        images_every: usize,
        flush_every: usize,
    ) -> anyhow::Result<Self> {
        let context = Context::new();
        let writer = context.mcap_writer().create_new_buffered_file(path)?;
        let ch = |topic: &str| context.channel_builder(topic);
        Ok(Self {
            images: [ch("/ll/image").build(), ch("/rl/image").build()],
            calibrations: [ch("/ll/calibration").build(), ch("/rl/calibration").build()],
            tf: ch("/tf").build(),
            scene: ch("/scene").build(),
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
            flush_every: flush_every.max(1),
        })
    }

    /// Record frame `k` of `sample` with its `truth` and `images`, the rendered region of
    /// both lenses with its origin.
    pub fn frame(
        &mut self,
        k: usize,
        sample: &Sample,
        truth: &FrameTruth<'_>,
        images: Option<(&RgbImage, &RgbImage, u32, u32)>,
    ) -> anyhow::Result<()> {
        let t = sample.time;
        let tip_t_wm = truth.wm_t_tip.inverse();
        let mut transforms = vec![
            transform(t, "world", "tc", truth.world_t_tc),
            transform(t, "world", "tc_true", truth.true_world_t_tc),
        ];
        for (name, tc_t_frame) in truth.frames.named().into_iter().skip(1) {
            transforms.push(transform(t, "tc_true", name, &tc_t_frame));
        }
        transforms.extend([
            transform(t, "tip", "wm", &tip_t_wm),
            transform(t, "tc", "ll", truth.tc_t_ll),
            transform(t, "ll", "rl", &self.rig.ll_t_rl),
            transform(t, "tc", "tip_target", &sample.target),
        ]);
        if let Some(v) = &sample.vision {
            transforms.push(transform(t, "tc", "tip_vision", v));
            transforms.push(transform(t, "tip_vision", "wm_vision", &tip_t_wm));
        }
        self.tf
            .log_with_time(&FrameTransforms { transforms }, (t * 1e9) as u64);
        self.scene
            .log_with_time(&scene_update(t, truth.scene), (t * 1e9) as u64);
        self.poses[0].log_with_time(&pose_in(t, "tc", &sample.target), (t * 1e9) as u64);
        self.poses[1].log_with_time(&pose_in(t, "tc", &sample.truth), (t * 1e9) as u64);
        if let Some(v) = &sample.vision {
            self.poses[2].log_with_time(&pose_in(t, "tc", v), (t * 1e9) as u64);
        }
        let in_mm_deg = |(p, r): (f64, f64)| (p * 1e3, r.to_degrees());
        let (pe, re) = in_mm_deg(sample.following_gap());
        let (vpe, vre) = sample.vision_gap().map_or((f64::NAN, f64::NAN), in_mm_deg);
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
        if (k + 1).is_multiple_of(self.flush_every)
            && let Some(w) = &self.writer
        {
            w.flush()?;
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
