//! One frame into the recording: the frames' transforms, each arm's poses and state, the
//! suture's state, the replay's records, the tracker's regions and the whole views.

use super::records::{CycleRecord, FrameInfo};
use super::schemas::{pose_in, scene_update, stamp, transform};
use super::{
    CycleState, FrameRecord, Recorder, SutureState, WholeView, encode, log_json, region_calibration,
};
use crate::record::SutureFrame;
use ctwin_geometry::grey::Rect;
use foxglove::schemas::{CompressedImage, FrameTransforms};

impl Recorder {
    /// Record frame `k`.
    pub fn frame(&mut self, k: usize, f: &FrameRecord<'_>) -> anyhow::Result<()> {
        let t = f.report.time;
        let ns = f.report.stamp.0;
        let transforms = self.log_arms(f, t, ns);
        self.tf.log_with_time(&FrameTransforms { transforms }, ns);
        if let Some(scene) = f.scene {
            self.scene.log_with_time(&scene_update(t, scene), ns);
        }
        if let Some(sf) = f.suture {
            self.log_suture(sf, ns);
        }
        self.log_cycles(f, ns)?;
        self.log_frame(k, f, t, ns)?;
        if let Some(view) = &f.view {
            self.log_view(view, t, ns)?;
        }
        if (k + 1).is_multiple_of(self.flush_every)
            && let Some(w) = &self.writer
        {
            w.flush()?;
        }
        Ok(())
    }

    /// Each arm's target, true and vision poses and its plottable state; the frames'
    /// transforms (the lenses', and each arm's believed and true trocar, its shape, target and
    /// vision frames), to be logged together.
    fn log_arms(
        &self,
        f: &FrameRecord<'_>,
        t: f64,
        ns: u64,
    ) -> Vec<foxglove::schemas::FrameTransform> {
        let mut transforms = vec![
            transform(t, "world", "ll", f.world_t_ll),
            transform(t, "ll", "rl", &self.rig.ll_t_rl),
        ];
        for (i, (arm, sample)) in self.arms.iter().zip(f.samples).enumerate() {
            let n = &arm.name;
            let frame = |name: &str| format!("{n}/{name}");
            let tip_t_wm = arm.wm_t_tip.inverse();
            let world_t_tc = *f.world_t_ll * arm.tc_t_ll.inverse();
            transforms.push(transform(t, "world", &frame("tc"), &world_t_tc));
            if let Some(truth) = f.truths.get(i) {
                transforms.push(transform(
                    t,
                    "world",
                    &frame("tc_true"),
                    &truth.true_world_t_tc,
                ));
                for (name, tc_t_frame) in truth.frames.named().into_iter().skip(1) {
                    transforms.push(transform(t, &frame("tc_true"), &frame(name), &tc_t_frame));
                }
                transforms.push(transform(t, &frame("tip"), &frame("wm"), &tip_t_wm));
            }
            transforms.push(transform(
                t,
                &frame("tc"),
                &frame("tip_target"),
                &sample.target,
            ));
            if let Some(v) = &sample.vision {
                transforms.push(transform(t, &frame("tc"), &frame("tip_vision"), v));
                transforms.push(transform(
                    t,
                    &frame("tip_vision"),
                    &frame("wm_vision"),
                    &tip_t_wm,
                ));
            }
            let tc = frame("tc");
            arm.poses[0].log_with_time(&pose_in(t, &tc, &sample.target), ns);
            arm.poses[1].log_with_time(&pose_in(t, &tc, &sample.truth), ns);
            if let Some(v) = &sample.vision {
                arm.poses[2].log_with_time(&pose_in(t, &tc, v), ns);
            }
            let in_mm_deg = |(p, r): (f64, f64)| (p * 1e3, r.to_degrees());
            let (pe, re) = in_mm_deg(sample.following_gap());
            let (vpe, vre) = sample.vision_gap().map_or((f64::NAN, f64::NAN), in_mm_deg);
            arm.state.log_with_time(
                &CycleState {
                    position_error_mm: pe,
                    orientation_error_deg: re,
                    vision_position_error_mm: vpe,
                    vision_orientation_error_deg: vre,
                    mode: sample.mode as u32,
                    configuration: sample.configuration.as_vector().iter().copied().collect(),
                    rate: sample.rate.to_vec(),
                },
                ns,
            );
        }
        transforms
    }

    /// The suture's state as a plottable message.
    fn log_suture(&self, sf: &SutureFrame, ns: u64) {
        let phase = serde_json::to_value(sf.phase)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        self.suture.log_with_time(
            &SutureState {
                phase,
                phase_index: sf.phase as u32,
                grasp_force_n: sf.grasp_force.to_vec(),
                handoff_force_n: sf.handoff_force.unwrap_or(0.0),
                jaw_deg: sf.jaw.iter().map(|j| j.to_degrees()).collect(),
                tear_mm: sf.tear * 1e3,
            },
            ns,
        );
    }

    /// The replay's record of each arm's cycle, and its mode events.
    fn log_cycles(&self, f: &FrameRecord<'_>, ns: u64) -> anyhow::Result<()> {
        if f.report.arms.is_empty() {
            // A cycle that commanded nothing: its states and targets, for a replay's history.
            for ((arm, js), goal) in self.arms.iter().zip(&f.report.measured).zip(f.goals) {
                log_json(&arm.cycle, &state_record(ns, js, goal), ns)?;
            }
            return Ok(());
        }
        for ((arm, cycle), goal) in self.arms.iter().zip(&f.report.arms).zip(f.goals) {
            let record = CycleRecord {
                ll_t_wm: cycle.estimate.as_ref().and_then(|e| e.ll_t_wm),
                vision: cycle.output.vision,
                mode: cycle.output.mode,
                rate: cycle.output.rate.into(),
                commanded: true,
                ..state_record(ns, &cycle.measured, goal)
            };
            log_json(&arm.cycle, &record, ns)?;
            for e in &cycle.output.events {
                Self::event(arm, e);
            }
        }
        Ok(())
    }

    /// The replay's record of the frame (stamp, sequence, regions), and, on the frames the
    /// options ask for, the exact pixels the tracker read with their calibration.
    fn log_frame(&self, k: usize, f: &FrameRecord<'_>, t: f64, ns: u64) -> anyhow::Result<()> {
        let with_regions = self.options.regions_at(k);
        let rect_of = |roi: &ctwin_render::Roi| Rect {
            x0: roi.x as i32,
            y0: roi.y as i32,
            x1: (roi.x + roi.width) as i32,
            y1: (roi.y + roi.height) as i32,
        };
        let regions = f
            .rendered
            .map(|r| [rect_of(&r.left.roi), rect_of(&r.right.roi)]);
        let rect = |r: &Rect| [r.x0, r.y0, r.x1, r.y1];
        let (w, h) = (self.rig.left.width, self.rig.left.height);
        log_json(
            &self.frames,
            &FrameInfo {
                stamp_ns: ns,
                sequence: f.report.sequence.unwrap_or(k as u64),
                frame_size: [w, h],
                regions: regions
                    .as_ref()
                    .map_or([[0; 4]; 2], |r| r.each_ref().map(rect)),
                regions_recorded: with_regions
                    && f.rendered.is_some()
                    && f.report.frame_stamp.is_some(),
                frame_stamp_ns: f.report.frame_stamp.map(|t| t.0),
                frame_stamp_recorded: true,
            },
            ns,
        )?;
        // The pixels of a cycle that read a frame only (between a slow camera's frames the
        // camera still holds the last one's).
        if let (Some(rendered), Some(regions)) = (f.rendered, regions)
            && with_regions
            && f.report.frame_stamp.is_some()
        {
            let cal = self.rig.rectified();
            for (lens, (pixels, c)) in [(&rendered.left, &cal.left), (&rendered.right, &cal.right)]
                .into_iter()
                .enumerate()
            {
                let mut png = Vec::new();
                pixels
                    .image
                    .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
                self.regions[lens].log_with_time(&compressed(png, "png", lens, t), ns);
                self.region_calibrations[lens].log_with_time(
                    &region_calibration(c, lens_frame(lens), &regions[lens], t),
                    ns,
                );
            }
        }
        Ok(())
    }

    /// A whole view of both lenses, encoded as the options say, with its calibration.
    fn log_view(&self, view: &WholeView<'_>, t: f64, ns: u64) -> anyhow::Result<()> {
        let cal = view.rig.rectified();
        for (lens, (img, c)) in [(view.left, &cal.left), (view.right, &cal.right)]
            .into_iter()
            .enumerate()
        {
            let (data, format) = encode(img, self.options.format)?;
            self.images[lens].log_with_time(&compressed(data, format, lens, t), ns);
            let whole = Rect {
                x0: 0,
                y0: 0,
                x1: c.width as i32,
                y1: c.height as i32,
            };
            self.calibrations[lens]
                .log_with_time(&region_calibration(c, lens_frame(lens), &whole, t), ns);
        }
        Ok(())
    }
}

/// The lens frame's name.
fn lens_frame(lens: usize) -> &'static str {
    if lens == 0 { "ll" } else { "rl" }
}

/// An image of lens `lens` at time `t` (s), as Foxglove's `CompressedImage`.
fn compressed(data: Vec<u8>, format: &str, lens: usize, t: f64) -> CompressedImage {
    CompressedImage {
        timestamp: stamp(t),
        frame_id: lens_frame(lens).into(),
        data: data.into(),
        format: format.into(),
    }
}

/// An arm's record of a cycle at `ns` that read `js` towards `goal` and commanded nothing.
fn state_record(
    ns: u64,
    js: &ctwin_controller::driver::JointState,
    goal: &ctwin_controller::control::ArmGoal,
) -> CycleRecord {
    CycleRecord {
        stamp_ns: ns,
        measured: (*js.position.as_vector()).into(),
        measured_stamp_ns: js.stamp.0,
        measured_rate: js.velocity.map(|v| v.0.into()),
        target: goal.target,
        operation_transition: goal.operation_transition,
        ll_t_wm: None,
        vision: None,
        mode: ctwin_controller::control::Mode::OpenLoop,
        rate: [0.0; 6],
        commanded: false,
    }
}
