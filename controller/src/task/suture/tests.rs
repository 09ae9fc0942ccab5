//! The suture state machine against ideal arms: tips go where they are told (or stay), jaws
//! close at 180°/s and hold the needle when they close within 1 mm of the wire, the needle
//! moves with the jaw that holds it.

use super::*;

const DT: f64 = 1.0 / 60.0;

/// Two ideal arms, their jaws and the needle.
struct Bench {
    tips: [Pose; 2],
    jaws: [f64; 2],
    /// Which arm holds the needle, and `jaw_T_nd`.
    held: [Option<Pose>; 2],
    ph_t_nd: Pose,
    /// Tip error added to where arm 0 goes once it holds the needle (m, `{ph}`).
    arm0_offset: Vector3<f64>,
    /// Arm 0 does not move.
    arm0_stuck: bool,
}

impl Bench {
    fn new(plan: &SuturePlan) -> Self {
        Self {
            tips: [
                Pose::new(plan.ph_t_nd_start.rotation, Vector3::new(-0.03, 0.0, 0.04)),
                Pose::new(plan.ph_t_nd_start.rotation, Vector3::new(0.03, 0.0, 0.04)),
            ],
            jaws: [plan.jaw_open; 2],
            held: [None, None],
            ph_t_nd: plan.ph_t_nd_start,
            arm0_offset: Vector3::zeros(),
            arm0_stuck: false,
        }
    }

    fn views(&self) -> [ArmView; 2] {
        std::array::from_fn(|k| ArmView {
            ph_t_tip: Some(self.tips[k]),
            jaw_opening: self.jaws[k],
            holding: self.held[k].is_some(),
        })
    }

    fn apply(&mut self, c: &SutureCommand, needle: &NeedleGeometry) {
        for k in 0..2 {
            if let Some(g) = c.goals[k]
                && !(k == 0 && self.arm0_stuck)
            {
                self.tips[k] = g;
                if k == 0 && self.held[0].is_some() {
                    self.tips[k].translation += self.arm0_offset;
                }
            }
            let was = self.jaws[k];
            let rate = 180f64.to_radians() * DT;
            self.jaws[k] += (c.jaw[k] - self.jaws[k]).clamp(-rate, rate);
            if self.jaws[k] <= 0.035 && was > 0.035 {
                // Closing: a grasp if the wire is within 1 mm.
                let nd_tip = self.ph_t_nd.inverse() * self.tips[k];
                let (_, d) = needle.nearest(&Point3::from(nd_tip.translation));
                if d <= 1e-3 {
                    self.held[k] = Some(self.tips[k].inverse() * self.ph_t_nd);
                }
            }
            if self.jaws[k] > 0.035 {
                self.held[k] = None;
                // A closed jaw on nothing closes fully.
            }
        }
        // The needle goes with the jaw that has held it longest (arm 0 first).
        if let Some(j) = self.held[0] {
            self.ph_t_nd = self.tips[0] * j;
        } else if let Some(j) = self.held[1] {
            self.ph_t_nd = self.tips[1] * j;
        }
        for k in 0..2 {
            if self.held[k].is_none() && self.jaws[k] <= 0.035 {
                self.jaws[k] = self.jaws[k].min(c.jaw[k]);
            }
        }
    }
}

/// Run until done or failed (at most 120 s); the commands seen.
fn run(
    task: &mut SutureTask,
    bench: &mut Bench,
) -> (Result<(), SutureFailure>, Vec<SutureCommand>) {
    let needle = task.plan().needle;
    let mut seen = Vec::new();
    for k in 0..7200 {
        let t = k as f64 * DT;
        match task.step(t, &bench.views()) {
            Ok(c) => {
                bench.apply(&c, &needle);
                seen.push(c);
                if task.phase() == SuturePhase::Done {
                    return (Ok(()), seen);
                }
            }
            Err(e) => return (Err(e), seen),
        }
    }
    panic!("neither done nor failed");
}

#[test]
fn the_entry_pose_puts_the_tip_at_the_entry_and_the_arc_through_the_exit() {
    let plan = SuturePlan::default();
    let (entry, exit) = (Point3::from(plan.entry), Point3::from(plan.exit));
    let (pose, turn) = entry_pose(&plan.needle, &entry, &exit).unwrap();
    assert!((pose.transform_point(&plan.needle.tip()) - entry).norm() < 1e-12);
    // Turned by `turn` about its centre, the tip is at the exit, and on the way it dips below
    // the chord (into the grape).
    let turned = |th: f64| {
        (pose * Pose::from_rotation(Rotation3::from_axis_angle(&Vector3::z_axis(), th)))
            .transform_point(&plan.needle.tip())
    };
    assert!((turned(turn) - exit).norm() < 1e-9, "{:?}", turned(turn));
    assert!(turned(0.5 * turn).z < entry.z - 1e-3);
    // A chord longer than the needle's diameter cannot be sewn.
    assert!(
        entry_pose(
            &plan.needle,
            &Point3::new(-7e-3, 0.0, 0.0),
            &Point3::new(7e-3, 0.0, 0.0)
        )
        .is_none()
    );
}

#[test]
fn the_suture_runs_its_phases_in_order_with_arm_2_open_loop_only_while_both_hold() {
    let plan = SuturePlan::default();
    let mut task = SutureTask::new(plan).unwrap();
    let mut bench = Bench::new(&plan);
    let (result, seen) = run(&mut task, &mut bench);
    assert_eq!(result, Ok(()));
    let phases: Vec<SuturePhase> = task.timeline().iter().map(|p| p.0).collect();
    use SuturePhase::*;
    assert_eq!(
        phases,
        vec![
            Approach1,
            Descend1,
            Grasp1,
            ToEntry,
            Insert,
            Approach2,
            Descend2,
            Grasp2,
            BothHold,
            Release1,
            Retreat1,
            PullThrough,
            Done
        ]
    );
    for c in &seen {
        let both = matches!(c.phase, BothHold | Release1);
        assert_eq!(c.open_loop, [false, both], "{:?}", c.phase);
    }
    // Insertion goals turn about the needle's centre: arm 0's jaw stays at the grasp radius
    // from it.
    let centre = task.ph_t_nd_entry().translation;
    let grasp_radius = plan.needle.point(plan.grasp_at[0]).coords.norm();
    for c in seen.iter().filter(|c| c.phase == Insert) {
        let r = (c.goals[0].unwrap().translation - centre).norm();
        assert!((r - grasp_radius).abs() < 1e-9, "{r}");
    }
    // The needle ended with arm 2, pulled through: its tail past the entry point.
    assert!(bench.held[1].is_some() && bench.held[0].is_none());
    let tail = bench.ph_t_nd.transform_point(&plan.needle.point(0.0));
    let entry = Point3::from(plan.entry);
    assert!((tail - entry).norm() > 1e-3, "tail {tail:?}");
}

#[test]
fn a_missed_grasp_a_drop_an_entry_off_target_and_a_stuck_arm_end_the_task_with_their_reason() {
    let plan = SuturePlan::default();
    // The needle is 3 mm from where the plan has it: the jaw closes on nothing.
    let mut task = SutureTask::new(plan).unwrap();
    let mut bench = Bench::new(&plan);
    bench.ph_t_nd.translation.x += 3e-3;
    assert_eq!(
        run(&mut task, &mut bench).0,
        Err(SutureFailure::MissedGrasp { arm: 0 })
    );

    // Arm 0, holding the needle, settles 1.5 mm off its goals, with a reach tolerance that
    // lets it: the entry is refused before insertion.
    let loose = SuturePlan {
        reach_tolerance: 3e-3,
        ..plan
    };
    let mut task = SutureTask::new(loose).unwrap();
    let mut bench = Bench::new(&loose);
    bench.arm0_offset = Vector3::new(0.0, 1.5e-3, 0.0);
    let r = run(&mut task, &mut bench).0;
    assert!(
        matches!(r, Err(SutureFailure::EntryBeyondTolerance { error }) if (error - 1.5e-3).abs() < 1e-5),
        "{r:?}"
    );

    // The needle lost from arm 0 during insertion.
    let mut task = SutureTask::new(plan).unwrap();
    let mut bench = Bench::new(&plan);
    let needle = plan.needle;
    for k in 0..7200 {
        let c = task.step(k as f64 * DT, &bench.views());
        let Ok(c) = c else {
            assert_eq!(c, Err(SutureFailure::Dropped { arm: 0 }));
            break;
        };
        bench.apply(&c, &needle);
        if c.phase == SuturePhase::Insert {
            bench.held[0] = None;
        }
        assert!(k < 7199, "never failed");
    }

    // An arm that does not move: the approach times out.
    let mut task = SutureTask::new(plan).unwrap();
    let mut bench = Bench::new(&plan);
    bench.arm0_stuck = true;
    assert_eq!(
        run(&mut task, &mut bench).0,
        Err(SutureFailure::Timeout {
            phase: SuturePhase::Approach1
        })
    );
}
