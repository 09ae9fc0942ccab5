//! What the controller's side listens to, topic by topic: each arm's state, the twin's own
//! topics and both lenses. Every callback decodes on Zenoh's thread into [`Shared`] (see
//! [`decode_into`]); a payload that does not decode is logged and dropped.

use super::{ArmState, LensImage, Shared, decode_into, keep_recent, link::Link, trim_frames};
use crate::HilError;
use crate::cdr::CdrError;
use crate::convert;
use crate::layout::{RobotLayout, arm};
use crate::msgs::{
    CameraInfo, CompressedImage, Image, JointState, OperatingState, PoseStamped, RosMessage,
    StringStamped,
};
use crate::node::{DropLog, RosNode, RosSubscription};
use ctwin_controller::driver::{JawState, JointState as MeasuredJoints};
use std::sync::Arc;

/// The subscriptions being declared, and what their callbacks share.
pub(super) struct Listener<'a> {
    node: &'a RosNode,
    layout: &'a RobotLayout,
    link: &'a Arc<Link>,
    drops: &'a Arc<DropLog>,
    subscriptions: Vec<RosSubscription>,
}

impl<'a> Listener<'a> {
    pub(super) fn new(
        node: &'a RosNode,
        layout: &'a RobotLayout,
        link: &'a Arc<Link>,
        drops: &'a Arc<DropLog>,
    ) -> Self {
        Self {
            node,
            layout,
            link,
            drops,
            subscriptions: Vec::new(),
        }
    }

    /// Everything: every arm, the twin's topics, both lenses.
    pub(super) fn all(mut self) -> Result<Vec<RosSubscription>, HilError> {
        for k in 0..self.layout.arms().len() {
            self.arm(k)?;
        }
        self.twin_topics()?;
        for lens in 0..2 {
            self.lens(lens)?;
        }
        Ok(self.subscriptions)
    }

    /// Subscribe `topic`, decoding each payload as `M` into the shared state (`camera`: its
    /// bytes count as a frame's).
    fn on<M: RosMessage>(
        &mut self,
        topic: &str,
        camera: bool,
        apply: impl Fn(&mut Shared, M) -> Result<(), CdrError> + Send + Sync + 'static,
    ) -> Result<(), HilError> {
        let decode = decode_into(self.link, self.drops, topic.to_string(), camera, apply);
        self.subscriptions
            .push(self.node.subscribe::<M>(topic, decode)?);
        Ok(())
    }

    /// Arm `k`: its joints (under the robot's joint names), jaw, Cartesian pose, the twin's
    /// truth and its operating state.
    fn arm(&mut self, k: usize) -> Result<(), HilError> {
        let layout = self.layout;
        let names = layout.joint_names(k).clone();
        self.on(
            &layout.arm_topic(k, arm::MEASURED_JS),
            false,
            move |s, m: JointState| {
                let read = || -> Result<MeasuredJoints, CdrError> {
                    Ok(MeasuredJoints {
                        stamp: convert::timestamp(&m.header)?,
                        position: convert::configuration_as(&names, &m)?,
                        velocity: convert::optional_rate_as(&names, &m)?,
                    })
                };
                let arm = &mut s.arms[k];
                match read() {
                    Ok(js) => {
                        took_joints(arm, js);
                        Ok(())
                    }
                    Err(e) => {
                        if arm.js.is_none() {
                            arm.js_refused = Some(e.to_string());
                        }
                        Err(e)
                    }
                }
            },
        )?;
        self.on(
            &layout.arm_topic(k, arm::JAW_MEASURED_JS),
            false,
            move |s, m: JointState| {
                let (position, velocity) = convert::jaw_opening(&m)?;
                s.arms[k].jaw = Some(JawState {
                    stamp: convert::timestamp(&m.header)?,
                    position,
                    velocity,
                    effort: convert::jaw_effort(&m)?,
                });
                Ok(())
            },
        )?;
        self.on(
            &layout.arm_topic(k, arm::MEASURED_CP),
            false,
            move |s, m: PoseStamped| {
                s.arms[k].cp = Some(convert::pose(&m)?);
                Ok(())
            },
        )?;
        self.on(&layout.truth_topic(k), false, move |s, m: PoseStamped| {
            let truths = &mut s.arms[k].truth;
            truths.push_back((convert::timestamp(&m.header)?, convert::pose(&m)?));
            keep_recent(truths, |(t, _)| t.0);
            Ok(())
        })?;
        self.on(
            &layout.arm_topic(k, arm::OPERATING_STATE),
            false,
            move |s, m: OperatingState| {
                s.arms[k].operating_state = Some(m.state);
                s.arms[k].homed = m.is_homed;
                Ok(())
            },
        )
    }

    /// A twin's own topics: the periods its camera has no frame for, and its task's state.
    fn twin_topics(&mut self) -> Result<(), HilError> {
        let layout = self.layout;
        self.on(
            &layout.no_frame_topic(),
            false,
            move |s, m: StringStamped| {
                let stamp = convert::timestamp(&m.header)?;
                s.no_frame_at = Some(s.no_frame_at.map_or(stamp, |t| t.max(stamp)));
                Ok(())
            },
        )?;
        self.on(&layout.task_topic(), false, move |s, m: StringStamped| {
            let states = &mut s.task_states;
            states.push_back((convert::timestamp(&m.header)?, m.string));
            keep_recent(states, |(t, _)| t.0);
            Ok(())
        })
    }

    /// One lens: its image (raw or compressed, as the layout says) and its camera info, each
    /// filed under its own stamp until the pair is complete; anything at or before the last
    /// frame delivered is too late and is not kept.
    fn lens(&mut self, lens: usize) -> Result<(), HilError> {
        let keep = move |s: &mut Shared, stamp: u64, image: LensImage| {
            if s.last_frame.is_none_or(|l| stamp > l.0) {
                s.lenses[lens].entry(stamp).or_default().image = Some(image);
                trim_frames(&mut s.lenses[lens]);
            }
        };
        let layout = self.layout;
        if layout.image_compressed(lens) {
            self.on(
                layout.image_topic(lens),
                true,
                move |s, m: CompressedImage| {
                    let stamp = convert::timestamp(&m.header)?.0;
                    keep(s, stamp, LensImage::Compressed(m));
                    Ok(())
                },
            )?;
        } else {
            self.on(layout.image_topic(lens), true, move |s, m: Image| {
                let stamp = convert::timestamp(&m.header)?.0;
                keep(s, stamp, LensImage::Raw(m));
                Ok(())
            })?;
        }
        self.on(layout.info_topic(lens), true, move |s, m: CameraInfo| {
            let stamp = convert::timestamp(&m.header)?.0;
            s.latest_info[lens] = Some(m.clone());
            if s.last_frame.is_none_or(|l| stamp > l.0) {
                s.lenses[lens].entry(stamp).or_default().info = Some(m);
                trim_frames(&mut s.lenses[lens]);
            }
            Ok(())
        })
    }
}

/// A `measured_js` taken: the latest, the history by stamp, and no refusal left standing.
fn took_joints(arm: &mut ArmState, js: MeasuredJoints) {
    arm.js = Some(js);
    arm.js_history.push_back(js);
    keep_recent(&mut arm.js_history, |js| js.stamp.0);
    arm.js_refused = None;
}
