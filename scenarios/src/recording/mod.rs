//! MCAP recording of a run with Foxglove's schemas (docs/design.md §11), one context per run so
//! that concurrent runs never mix. Topics (`<arm>` is each arm's name):
//! - `/ll/image`, `/rl/image`: `CompressedImage`, the endoscope's whole view every
//!   `images_every` frames (JPEG or PNG, at `image_scale` of the camera's resolution), with
//!   `/ll/calibration`, `/rl/calibration` for that resolution;
//! - `/ll/region`, `/rl/region`: the pixels the tracker read (lossless grey PNG, or colour with
//!   MSAA) every `regions_every` frames, with `/ll/region_calibration`,
//!   `/rl/region_calibration` (the principal point shifted by the region's corner);
//! - `/tf`: `FrameTransforms` of every frame of docs/design.md §2 each cycle: `world → ll → rl`
//!   (the endoscope), and per arm `world → <arm>/tc` (the believed mounting, where targets are
//!   given), `world → <arm>/tc_true` (the simulator's, with the registration error),
//!   `<arm>/tc_true → <arm>/1b, 1e, 2b, 2e, tip` (the true shape), `<arm>/tip → <arm>/wm`,
//!   `<arm>/tc → <arm>/tip_target`, and `<arm>/tc → <arm>/tip_vision → <arm>/wm_vision` when
//!   the tracker saw the marker (`wm0`, the tracker's intermediate frame, never leaves it);
//! - `/scene`: the instruments (tube, wrist, marker), the tissue and the occluder as a
//!   `SceneUpdate` in `world`;
//! - `/<arm>/tip/target`, `/<arm>/tip/true`, `/<arm>/tip/vision`: `PoseInFrame` in `<arm>/tc`;
//! - `/suture/state` (a suture run: phase, grasp forces, the force between the grips, jaws,
//!   tear), with the needle and the grape in `/scene`;
//! - `/<arm>/control/state` (errors, mode, configuration, rate) and
//!   `/<arm>/control/mode_switch`: messages that plot in Foxglove;
//! - `/ctwin/setup`, `/camera/frame`, `/<arm>/control/cycle`: JSON records from which
//!   `ctwin replay` re-runs the cycle ([`crate::recording::records`]).
//!
//! The file is flushed (its open chunk finished) every second of run time, so a run killed
//! midway leaves a file a reader opens up to its last second.

mod background;
mod frame;
mod schemas;

pub use background::{BackgroundRecorder, OwnedFrame};

pub mod records;

use crate::record::Sample;
use crate::spec::{ImageEncoding, ImageOptions, KnownLoad};
use ctwin_controller::control::{ArmGoal, ArmSetup, CycleReport, ModeEvent};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use ctwin_render::Scene;
use ctwin_tracker::TrackerConfig;
use ctwin_twin::{ArmTruth, RenderedRegion};
use foxglove::schemas::{CameraCalibration, CompressedImage, FrameTransforms};
use foxglove::{Channel, Context, McapWriterHandle, PartialMetadata, RawChannel, Schema};
use records::{
    ArmSetupRecord, FRAME_TOPIC, RECORD_FORMAT, RigRecord, SETUP_TOPIC, SetupRecord, cycle_topic,
};
use schemas::stamp;
use serde::Serialize;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;

/// Errors and state of one arm's cycle, as a plottable message.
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

/// The suture's state in a frame, as a plottable message.
#[derive(Debug, Serialize, foxglove::Encode)]
struct SutureState {
    phase: String,
    /// The phase's number in the task's order (0 approach 1 … 12 done).
    phase_index: u32,
    /// Each arm's grasp force (N), 0 when its jaw holds nothing.
    grasp_force_n: Vec<f64>,
    /// The force between the grips while both hold (N), else 0.
    handoff_force_n: f64,
    /// Each arm's jaw opening (°).
    jaw_deg: Vec<f64>,
    /// The tissue's tear so far (mm).
    tear_mm: f64,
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

/// One arm's channels.
struct ArmChannels {
    name: String,
    /// `tc_T_ll` the controller believes.
    tc_t_ll: Pose,
    /// `wm_T_tip` of its instrument.
    wm_t_tip: Pose,
    poses: [Channel<foxglove::schemas::PoseInFrame>; 3],
    state: Channel<CycleState>,
    switches: Channel<ModeSwitch>,
    cycle: Arc<RawChannel>,
}

/// A whole view of both lenses and the rig it was rendered through.
pub struct WholeView<'a> {
    /// Left lens.
    pub left: &'a image::RgbImage,
    /// Right lens.
    pub right: &'a image::RgbImage,
    /// The (scaled) rig.
    pub rig: &'a StereoRig,
}

/// What a run is, for the recording's setup record.
pub struct RunSetup<'a> {
    /// The scenario's name.
    pub scenario: &'a str,
    /// Nominal period (s).
    pub dt: f64,
    /// The rig that renders (its calibration messages).
    pub rig: &'a StereoRig,
    /// The calibration the tracker reads the images with.
    pub tracker_rig: &'a StereoRig,
    /// The tracker's settings.
    pub tracker: &'a TrackerConfig,
    /// The registered marker source in place of ctwin's tracker, if one ran.
    pub marker_source: Option<&'a str>,
    /// The arms as the cycle was built.
    pub arms: &'a [ArmSetup],
    /// Each arm's known load, in the arms' order (empty: none known, e.g. over a robot).
    pub loads: &'a [KnownLoad],
}

/// Everything one frame records.
pub struct FrameRecord<'a> {
    /// The cycle's report.
    pub report: &'a CycleReport,
    /// What each arm was asked.
    pub goals: &'a [ArmGoal],
    /// Each arm's sample.
    pub samples: &'a [Sample],
    /// Each arm's truth (none over a robot that is not the twin).
    pub truths: &'a [ArmTruth],
    /// The endoscope's pose.
    pub world_t_ll: &'a Pose,
    /// What was rendered (the twin's scene; none over a robot).
    pub scene: Option<&'a Scene>,
    /// The pixels the camera delivered.
    pub rendered: Option<&'a RenderedRegion>,
    /// The whole view, on the frames that record one.
    pub view: Option<WholeView<'a>>,
    /// The suture's state, in a suture run.
    pub suture: Option<&'a crate::record::SutureFrame>,
}

/// An open recording.
pub struct Recorder {
    _context: Arc<Context>,
    writer: Option<McapWriterHandle<BufWriter<File>>>,
    images: [Channel<CompressedImage>; 2],
    calibrations: [Channel<CameraCalibration>; 2],
    regions: [Channel<CompressedImage>; 2],
    region_calibrations: [Channel<CameraCalibration>; 2],
    tf: Channel<FrameTransforms>,
    scene: Channel<foxglove::schemas::SceneUpdate>,
    suture: Channel<SutureState>,
    frames: Arc<RawChannel>,
    arms: Vec<ArmChannels>,
    rig: StereoRig,
    options: ImageOptions,
    /// Finish the open chunk every this many frames.
    flush_every: usize,
}

/// Frames in one second of run time at period `dt`: how often a recording is flushed.
pub fn flush_every(dt: f64) -> usize {
    (1.0 / dt).round().max(1.0) as usize
}

/// `img` encoded as `format`, and the name Foxglove's `CompressedImage` gives the format.
fn encode(img: &image::RgbImage, format: ImageEncoding) -> anyhow::Result<(Vec<u8>, &'static str)> {
    let mut data = Vec::new();
    match format {
        ImageEncoding::Png => {
            img.write_to(
                &mut std::io::Cursor::new(&mut data),
                image::ImageFormat::Png,
            )?;
            Ok((data, "png"))
        }
        ImageEncoding::Jpeg { quality } => {
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut data, quality)
                .encode_image(img)?;
            Ok((data, "jpeg"))
        }
    }
}

/// A JSON channel (Foxglove plots and shows these as they are).
fn json_channel(
    context: &Arc<Context>,
    topic: &str,
    schema: &str,
) -> anyhow::Result<Arc<RawChannel>> {
    Ok(context
        .channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(
            schema,
            "jsonschema",
            &b"{\"type\":\"object\"}"[..],
        ))
        .build_raw()?)
}

fn log_json(channel: &RawChannel, value: &impl Serialize, ns: u64) -> anyhow::Result<()> {
    channel.log_with_meta(
        &serde_json::to_vec(value)?,
        PartialMetadata { log_time: Some(ns) },
    );
    Ok(())
}

/// The calibration message of `lens` for an image of `region` of its frame.
fn region_calibration(
    lens: &ctwin_geometry::camera::LensCalibration,
    frame: &str,
    region: &Rect,
    time: f64,
) -> CameraCalibration {
    let (x, y) = (region.x0 as f64, region.y0 as f64);
    let mut k = lens.K;
    k[2] -= x;
    k[5] -= y;
    let mut p = lens.P;
    p[2] -= x;
    p[6] -= y;
    CameraCalibration {
        timestamp: stamp(time),
        frame_id: frame.into(),
        width: region.width() as u32,
        height: region.height() as u32,
        distortion_model: lens.distortion_model.clone(),
        d: lens.D.to_vec(),
        k: k.to_vec(),
        r: lens.R.to_vec(),
        p: p.to_vec(),
    }
}

impl Recorder {
    /// Create `path` (it must not exist yet) for the run `setup`, keeping `images`, and
    /// finishing the open chunk every `flush_every` frames.
    pub fn create(
        path: &Path,
        setup: &RunSetup<'_>,
        images: ImageOptions,
        flush_every: usize,
    ) -> anyhow::Result<Self> {
        let context = Context::new();
        let writer = context.mcap_writer().create_new_buffered_file(path)?;
        let ch = |topic: &str| context.channel_builder(topic);
        let mut arms = Vec::new();
        for a in setup.arms {
            let n = &a.name;
            arms.push(ArmChannels {
                name: n.clone(),
                tc_t_ll: a.tc_t_ll,
                wm_t_tip: a.wm_t_tip,
                poses: [
                    ch(&format!("/{n}/tip/target")).build(),
                    ch(&format!("/{n}/tip/true")).build(),
                    ch(&format!("/{n}/tip/vision")).build(),
                ],
                state: ch(&format!("/{n}/control/state")).build(),
                switches: ch(&format!("/{n}/control/mode_switch")).build(),
                cycle: json_channel(&context, &cycle_topic(n), "ctwin.CycleRecord")?,
            });
        }
        let recorder = Self {
            images: [ch("/ll/image").build(), ch("/rl/image").build()],
            calibrations: [ch("/ll/calibration").build(), ch("/rl/calibration").build()],
            regions: [ch("/ll/region").build(), ch("/rl/region").build()],
            region_calibrations: [
                ch("/ll/region_calibration").build(),
                ch("/rl/region_calibration").build(),
            ],
            tf: ch("/tf").build(),
            scene: ch("/scene").build(),
            suture: ch("/suture/state").build(),
            frames: json_channel(&context, FRAME_TOPIC, "ctwin.FrameInfo")?,
            arms,
            writer: Some(writer),
            rig: setup.rig.clone(),
            options: images,
            flush_every: flush_every.max(1),
            _context: context.clone(),
        };
        let record = SetupRecord {
            format: RECORD_FORMAT,
            scenario: setup.scenario.to_string(),
            dt: setup.dt,
            tracker_rig: RigRecord::of(setup.tracker_rig),
            tracker: *setup.tracker,
            marker_source: setup.marker_source.map(str::to_string),
            arms: setup
                .arms
                .iter()
                .enumerate()
                .map(|(k, a)| ArmSetupRecord {
                    name: a.name.clone(),
                    marker_id: a.marker.id,
                    geometry: a.geometry,
                    tc_t_ll: a.tc_t_ll,
                    wm_t_tip: a.wm_t_tip,
                    control: a.config,
                    controller: a.controller.clone(),
                    load: setup.loads.get(k).copied(),
                })
                .collect(),
        };
        let setup_channel = json_channel(&context, SETUP_TOPIC, "ctwin.SetupRecord")?;
        log_json(&setup_channel, &record, 0)?;
        Ok(recorder)
    }

    /// Record a mode switch or rejected measurement of `arm`.
    fn event(arm: &ArmChannels, e: &ModeEvent) {
        arm.switches.log_with_time(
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
