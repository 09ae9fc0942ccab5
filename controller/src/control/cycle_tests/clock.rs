//! The cycle on the arms' clock: a stale frame is dropped and the arms still commanded,
//! missing frames are ridden out then bridged by the prediction, and a camera whose frames
//! are older than every joint state is neither waited on nor rejected once it can be judged.

use super::*;

#[test]
fn stale_frames_are_dropped_and_missing_frames_are_bridged_by_the_prediction() {
    let t = target(0.0);
    let design = marker(3);
    let (mut arm, mut camera, mut cycle) = one_arm(&t);
    let goal = [ArmGoal {
        target: t,
        operation_transition: false,
    }];
    // No frame before the first: the joint state is kept, the arm told to hold.
    let r = cycle.step(&mut camera, &mut [&mut arm], &goal).unwrap();
    assert_eq!(r.outcome, CycleOutcome::NotStarted);
    arm.advance(DT);
    let mut run =
        |camera: &mut SyntheticCamera, arm: &mut InMemoryManipulator, frame: Option<u64>| {
            if let Some(f) = frame {
                let q = position(&arm.measured_js().unwrap());
                camera.expose(stamp(f), f, &[(&q, &design)]);
            }
            let r = cycle.step(camera, &mut [arm], &goal).unwrap();
            arm.advance(DT);
            r
        };
    for f in 1..30 {
        let r = run(&mut camera, &mut arm, Some(f));
        assert_eq!(r.outcome, CycleOutcome::Stepped);
        assert!((r.time - f as f64 * DT).abs() < 1e-9, "{}", r.time);
    }
    // A frame as old as the last: dropped, and the arm is still commanded on its joints.
    let stale = run(&mut camera, &mut arm, Some(29));
    assert_eq!(stale.outcome, CycleOutcome::FrameStale);
    assert_eq!(stale.arms.len(), 1);
    assert!(stale.arms[0].estimate.is_none());
    // One frame that does not come is ridden out in closed loop (its correction carried by
    // the kinematics); more are a vision loss, bridged by the prediction.
    let missing: Vec<Mode> = (0..4)
        .map(|_| {
            let r = run(&mut camera, &mut arm, None);
            assert_eq!(r.outcome, CycleOutcome::FrameMissing);
            assert!(r.arms[0].estimate.is_none());
            r.arms[0].output.mode
        })
        .collect();
    // The stale frame's cycle and the first missing one are within 2.5 periods of the last
    // frame; the rest are not.
    assert_eq!(
        missing,
        [
            Mode::ClosedLoop,
            Mode::Predicted,
            Mode::Predicted,
            Mode::Predicted
        ]
    );
    // A frame exposed now: vision returns; the cycle's time is the joints' (now).
    // (the first cycle, 29 frames, the stale one and 4 missing: the 35th period)
    let now = 35;
    let back = run(&mut camera, &mut arm, Some(now));
    assert_eq!(back.outcome, CycleOutcome::Stepped);
    assert!((back.time - now as f64 * DT).abs() < 1e-9, "{}", back.time);
    assert_eq!(back.arms[0].output.mode, Mode::ClosedLoop);
    let counters = cycle.counters();
    assert_eq!((counters.stale_frames, counters.missing_frames), (1, 4));
}

#[test]
fn a_first_frame_older_than_every_joint_state_is_dropped_and_the_run_goes_on() {
    let t = target(0.004);
    let design = marker(3);
    let (mut arm, mut camera, mut cycle) = one_arm(&target(0.0));
    let goal = [ArmGoal {
        target: t,
        operation_transition: false,
    }];
    // The arm's clock starts at 1 s; the camera's first frame was exposed at 0.7 s, before
    // any joint state the cycle heard, and arrives 300 ms late; so does every later one.
    arm.advance(1.0);
    let latency = (0.3 / DT).round() as u64;
    let start = (1.0 / DT).round() as u64;
    let mut outcomes = Vec::new();
    let mut history: Vec<Configuration> = Vec::new();
    for k in start..start + 120 {
        let q = position(&arm.measured_js().unwrap());
        history.push(q);
        // The frame of k − latency shows the arm as it was then.
        let f = k - latency;
        let q_then = if f >= start {
            history[(f - start) as usize]
        } else {
            history[0]
        };
        camera.expose(stamp(f), f, &[(&q_then, &design)]);
        let r = cycle.step(&mut camera, &mut [&mut arm], &goal).unwrap();
        outcomes.push(r.outcome);
        if let Some(a) = r.arms.first() {
            // A late frame is judged against the joints at its stamp: never rejected.
            assert!(
                a.output
                    .events
                    .iter()
                    .all(|e| e.cause != crate::control::ModeCause::VisionRejected),
                "{:?}",
                a.output.events
            );
        }
        arm.advance(DT);
    }
    // The frames exposed before the first state are dropped (no hang), then the loop runs.
    let too_old = outcomes
        .iter()
        .filter(|o| **o == CycleOutcome::FrameTooOld)
        .count();
    assert_eq!(too_old as u64, latency, "{outcomes:?}");
    assert_eq!(cycle.counters().too_old_frames, latency);
    assert_eq!(outcomes[latency as usize], CycleOutcome::Stepped);
    assert_eq!(cycle.controller(0).unwrap().mode(), Mode::ClosedLoop);
    // The measured timing says 300 ms.
    let timing = cycle.camera_timing().unwrap();
    assert!((timing.latency - 0.3).abs() < 1e-3, "{timing:?}");
    assert!(
        true_error(&mut arm, &t) < 0.5e-3,
        "{}",
        true_error(&mut arm, &t)
    );
}
