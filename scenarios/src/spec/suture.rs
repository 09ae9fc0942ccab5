//! What a suture run does beside its two arms.

use ctwin_controller::task::{SuturePlan, SutureTask};
use ctwin_geometry::Pose;
use ctwin_sim::task::TaskSpec;

/// What a suture run does beside its two arms. The phantom frame `{ph}` is the grape's
/// centre with the world's axes (z up, against gravity).
#[derive(Clone, Debug, PartialEq)]
pub struct SutureSpec {
    /// The task's plan, in `{ph}`.
    pub plan: SuturePlan,
    /// The task physics; its phantom centre is `{ph}`'s origin in `{world}`.
    pub physics: TaskSpec,
    /// The paper's operation transition: arm 2 open loop while both hold the needle. Off:
    /// both arms stay closed loop (the internal force the switch avoids).
    pub switch: bool,
    /// Fault injection: arm 1's jaw forced open at this time (s), wherever the needle is.
    pub drop_at: Option<f64>,
    /// Longest the run may take (s).
    pub duration: f64,
}

impl SutureSpec {
    /// `world_T_ph`.
    pub fn world_t_ph(&self) -> Pose {
        Pose::from_translation(self.physics.phantom.centre.into())
    }

    /// `world_T_nd` where the needle waits in its stand.
    pub fn world_t_nd_start(&self) -> Pose {
        self.world_t_ph() * self.plan.ph_t_nd_start
    }

    /// Where arm `k` waits at the start (`ph_T_tip`): 15 mm back along its jaw's axis from its
    /// first grasp (arm 1 on the needle in its stand, arm 2 on the needle after the
    /// insertion), out of the needle's plane, which the needle moves in until arm 2 takes it.
    pub fn home(&self, task: &SutureTask, k: usize) -> Pose {
        let grasp = if k == 0 {
            task.grasp_pose(0, &self.plan.ph_t_nd_start)
        } else {
            task.grasp_pose(1, &task.planned_needle(task.insert_turn()))
        };
        Pose::new(
            grasp.rotation,
            grasp.translation - grasp.rotation * nalgebra::Vector3::z() * 15e-3,
        )
    }
}

/// What a campaign draws of a suture's geometry (SI).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SutureDraw {
    /// The phantom moved by this from where the file puts it (m).
    pub phantom_offset: nalgebra::Vector3<f64>,
    /// The grape's radius (m).
    pub phantom_radius: f64,
    /// The needle's arc radius (m).
    pub needle_radius: f64,
    /// The needle's wire diameter (m).
    pub wire_diameter: f64,
    /// Each grasp moved along the arc by this (rad).
    pub grasp_offset: [f64; 2],
}

impl SutureSpec {
    /// The suture on another grape with another needle: the entry and exit keep their place
    /// across the top as a fraction of the needle's diameter and sit on the new grape's
    /// surface; the stand keeps its height above the entry pose; the grasps move along the arc.
    pub fn redrawn(&self, d: &SutureDraw) -> anyhow::Result<SutureSpec> {
        use ctwin_controller::task::{NeedleGeometry, entry_pose};
        use nalgebra::Point3;
        let finite = [d.phantom_radius, d.needle_radius, d.wire_diameter]
            .iter()
            .chain(d.phantom_offset.iter())
            .chain(d.grasp_offset.iter())
            .all(|v| v.is_finite());
        anyhow::ensure!(finite, "a suture draw must be finite");
        let old = &self.plan;
        let (old_entry, _) = entry_pose(
            &old.needle,
            &Point3::from(old.entry),
            &Point3::from(old.exit),
        )
        .ok_or_else(|| anyhow::anyhow!("the suture's entry pose does not exist"))?;
        let height = old.ph_t_nd_start.translation.z - old_entry.translation.z;
        let scale = d.needle_radius / old.needle.radius;
        let on_surface = |p: &[f64; 3]| -> anyhow::Result<[f64; 3]> {
            let (x, y) = (p[0] * scale, p[1] * scale);
            let z2 = d.phantom_radius.powi(2) - x * x - y * y;
            anyhow::ensure!(
                z2 > 0.0,
                "the entry and exit do not fit on a grape of {:.1} mm",
                d.phantom_radius * 1e3
            );
            Ok([x, y, z2.sqrt()])
        };
        let (entry, exit) = (on_surface(&old.entry)?, on_surface(&old.exit)?);
        let needle = NeedleGeometry {
            radius: d.needle_radius,
            arc: old.needle.arc,
        };
        anyhow::ensure!(
            entry_pose(&needle, &Point3::from(entry), &Point3::from(exit)).is_some(),
            "no entry pose for a needle of {:.1} mm",
            d.needle_radius * 1e3
        );
        let mut s = self.clone();
        s.plan.needle = needle;
        s.plan.entry = entry;
        s.plan.exit = exit;
        s.plan.ph_t_nd_start = SuturePlan::raised_entry_pose(&needle, &entry, &exit, height);
        for (a, off) in s.plan.grasp_at.iter_mut().zip(d.grasp_offset) {
            *a = (*a + off).clamp(0.0, needle.arc);
        }
        let p = &mut s.physics;
        for (c, off) in p.phantom.centre.iter_mut().zip(d.phantom_offset.iter()) {
            *c += off;
        }
        p.phantom.radius = d.phantom_radius;
        p.needle.radius = d.needle_radius;
        p.needle.wire_diameter = d.wire_diameter;
        p.validate()?;
        Ok(s)
    }
}
