//! The recording on its own thread: the loop hands each frame over, owned, and goes on; the
//! thread encodes (PNG regions, JPEG views), renders the whole views with a renderer of its
//! own (its own device and queue) and writes the MCAP.
//!
//! Frames are written in the order they come, each whole, exactly as [`Recorder::frame`]
//! writes them on the loop's thread: the file is the same, byte for byte. A bounded queue
//! keeps memory bounded: a loop that outruns its recording waits for it, a frame at a time.

use super::{FrameRecord, Recorder, WholeView};
use crate::record::{Sample, SutureFrame};
use ctwin_controller::control::{ArmGoal, CycleReport};
use ctwin_geometry::Pose;
use ctwin_render::{RemadeRenderer, Scene};
use ctwin_twin::{ArmTruth, RenderedRegion, WholeViewRequest};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

/// Frames the loop may be ahead of its recording.
const QUEUE: usize = 32;

/// One frame's record, owned.
pub struct OwnedFrame {
    /// The frame's number.
    pub k: usize,
    /// The cycle's report.
    pub report: CycleReport,
    /// What each arm was asked.
    pub goals: Vec<ArmGoal>,
    /// Each arm's sample.
    pub samples: Vec<Sample>,
    /// Each arm's truth.
    pub truths: Vec<ArmTruth>,
    /// The endoscope's pose.
    pub world_t_ll: Pose,
    /// What was rendered.
    pub scene: Option<Scene>,
    /// The pixels the camera delivered.
    pub rendered: Option<RenderedRegion>,
    /// The whole view to draw, on the frames that record one.
    pub view: Option<WholeViewRequest>,
    /// The suture's state.
    pub suture: Option<SutureFrame>,
}

/// A recording written on its own thread.
pub struct BackgroundRecorder {
    frames: Option<SyncSender<OwnedFrame>>,
    worker: Option<JoinHandle<anyhow::Result<()>>>,
}

impl BackgroundRecorder {
    /// Hand `recorder` to a thread of its own.
    pub fn spawn(recorder: Recorder) -> anyhow::Result<Self> {
        let (frames, inbox) = sync_channel(QUEUE);
        let worker = std::thread::Builder::new()
            .name("ctwin-recording".into())
            .spawn(move || write_frames(recorder, inbox))?;
        Ok(Self {
            frames: Some(frames),
            worker: Some(worker),
        })
    }

    /// Queue `frame` (waits only while the queue is full). The thread's error, if it stopped.
    pub fn frame(&mut self, frame: OwnedFrame) -> anyhow::Result<()> {
        if self
            .frames
            .as_ref()
            .is_some_and(|tx| tx.send(frame).is_ok())
        {
            return Ok(());
        }
        // The thread ended early: its error says why.
        Err(self
            .join()
            .err()
            .unwrap_or_else(|| anyhow::anyhow!("the recording's thread stopped without an error")))
    }

    /// Write what is queued and finish the file.
    pub fn close(mut self) -> anyhow::Result<()> {
        self.join()
    }

    fn join(&mut self) -> anyhow::Result<()> {
        self.frames = None;
        match self.worker.take() {
            Some(worker) => worker
                .join()
                .map_err(|_| anyhow::anyhow!("the recording's thread panicked"))?,
            None => Ok(()),
        }
    }
}

impl Drop for BackgroundRecorder {
    fn drop(&mut self) {
        if let Err(e) = self.join() {
            eprintln!("warning: the recording did not finish: {e:#}");
        }
    }
}

/// The thread: each frame in order, then the file's end.
fn write_frames(mut recorder: Recorder, inbox: Receiver<OwnedFrame>) -> anyhow::Result<()> {
    // A device of its own: the loop's queue never waits for a view.
    let mut viewer = RemadeRenderer::new();
    for f in inbox {
        let view = match &f.view {
            Some(request) => Some(request.render(viewer.get(&request.rig, request.settings)?)?),
            None => None,
        };
        recorder.frame(
            f.k,
            &FrameRecord {
                report: &f.report,
                goals: &f.goals,
                samples: &f.samples,
                truths: &f.truths,
                world_t_ll: &f.world_t_ll,
                scene: f.scene.as_ref(),
                rendered: f.rendered.as_ref(),
                view: match (&view, &f.view) {
                    (Some((left, right)), Some(request)) => Some(WholeView {
                        left,
                        right,
                        rig: &request.rig,
                    }),
                    _ => None,
                },
                suture: f.suture.as_ref(),
            },
        )?;
    }
    recorder.close()
}
