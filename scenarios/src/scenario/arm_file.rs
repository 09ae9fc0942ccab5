//! A scenario's arms: the single-arm form's `manipulator`, `control`, `path` and
//! `operation_transition`, or one `[[arm]]` table per arm with a unique name and marker.

use super::reader::Reader;
use super::tables::*;
use super::{ArmScenario, PathKind};
use crate::plant_file::load_plant_file;
use crate::units::pose_from_mm_rpy_deg;
use ctwin_controller::control::{ControllerConfig, GainMode};
use ctwin_geometry::Pose;
use ctwin_geometry::toml_location::FileError;
use ctwin_sim::manipulator::{ArmParameters, Mismatch};
use std::path::Path;

impl Reader<'_> {
    /// Every arm of `file` at `rate` (Hz): its `[[arm]]` tables, or the single-arm form.
    pub(super) fn arms(
        &self,
        file: &ScenarioFile,
        rate: f64,
    ) -> Result<Vec<ArmScenario>, FileError> {
        let fields = &self.fields;
        match (&file.arm, &file.manipulator, &file.control, &file.path) {
            (Some(tables), None, None, None) if file.operation_transition.is_empty() => {
                if tables.get_ref().is_empty() {
                    return Err(fields.error(
                        tables.span(),
                        "arm",
                        "expected at least one [[arm]]",
                    ));
                }
                let mut arms: Vec<ArmScenario> = Vec::new();
                for (i, t) in tables.get_ref().iter().enumerate() {
                    let arm = self.arm_table(file, i, t, &arms, rate)?;
                    arms.push(arm);
                }
                Ok(arms)
            }
            (None, Some(m), Some(c), Some(p)) => Ok(vec![self.arm(
                "arm",
                "",
                m,
                c,
                Some(p),
                &file.operation_transition,
                rate,
            )?]),
            (Some(tables), ..) => Err(fields.error(
                tables.span(),
                "arm",
                "with [[arm]] tables, manipulator, control, path and operation_transition go under each arm",
            )),
            (None, m, c, _) => {
                let missing = if m.is_none() {
                    "manipulator"
                } else if c.is_none() {
                    "control"
                } else {
                    "path"
                };
                Err(fields.error(
                    file.name.span(),
                    missing,
                    "missing (or give [[arm]] tables)",
                ))
            }
        }
    }

    /// `[[arm]]` table `i`, `t`: a unique, valid name, a path unless a `[suture]` plans it, and
    /// a marker no arm before it (`earlier`) carries.
    fn arm_table(
        &self,
        file: &ScenarioFile,
        i: usize,
        t: &ArmTable,
        earlier: &[ArmScenario],
        rate: f64,
    ) -> Result<ArmScenario, FileError> {
        let fields = &self.fields;
        let at = format!("arm[{i}]");
        let name = t.name.get_ref();
        if !valid_arm_name(name) {
            return Err(fields.error(
                t.name.span(),
                &format!("{at}.name"),
                format!("expected letters, digits and _ starting with a letter, got {name:?}"),
            ));
        }
        if earlier.iter().any(|a| &a.name == name) {
            return Err(fields.error(
                t.name.span(),
                &format!("{at}.name"),
                format!("two arms are named {name:?}"),
            ));
        }
        match (&t.path, &file.suture) {
            (None, None) => {
                return Err(fields.error(
                    t.name.span(),
                    &format!("{at}.path"),
                    "missing (each arm needs a path, unless a [suture] plans them)",
                ));
            }
            (Some(_), Some(_)) => {
                return Err(fields.error(
                    t.name.span(),
                    &format!("{at}.path"),
                    "a [suture] plans its arms' motion: give them no path",
                ));
            }
            _ => {}
        }
        let arm = self.arm(
            name,
            &at,
            &t.manipulator,
            &t.control,
            t.path.as_ref(),
            &t.operation_transition,
            rate,
        )?;
        if let Some(other) = earlier.iter().find(|a| a.marker_id == arm.marker_id) {
            let span = t
                .manipulator
                .marker_id
                .as_ref()
                .map_or(t.name.span(), |m| m.span());
            return Err(fields.error(
                span,
                &format!("{at}.manipulator.marker_id"),
                format!(
                    "marker {} is on arm {:?} already",
                    arm.marker_id, other.name
                ),
            ));
        }
        Ok(arm)
    }

    /// The `manipulator` table (fields named after `at`, e.g. `manipulator` or
    /// `arm[1].manipulator`): load (kg), plant and marker.
    pub(super) fn manipulator(
        &self,
        m: &ManipulatorSpec,
        at: &str,
    ) -> Result<(f64, ArmParameters, u32), FileError> {
        let f = |name: &str| format!("{at}.{name}");
        let load_g = self
            .fields
            .within(&m.load_g, &f("load_g"), 0.0, 500.0, " g")?;
        let mut arm = ArmParameters::default();
        if !m.mismatch {
            arm.mismatch = Mismatch::none();
        }
        if m.mounting_position_mm.is_some() || m.mounting_rpy_deg.is_some() {
            let (roll, pitch, yaw) = arm.world_t_tc.rpy();
            let default_rpy = [roll, pitch, yaw].map(f64::to_degrees);
            arm.world_t_tc = pose_from_mm_rpy_deg(
                self.or3(
                    &m.mounting_position_mm,
                    &f("mounting_position_mm"),
                    [0.0; 3],
                )?,
                self.or3(&m.mounting_rpy_deg, &f("mounting_rpy_deg"), default_rpy)?,
            );
        }
        if let Some(g) = &m.geometry {
            let geometry = &mut arm.geometry;
            for (value, field, target) in [
                (
                    &g.outer_diameter_mm,
                    "outer_diameter_mm",
                    &mut geometry.outer_diameter,
                ),
                (
                    &g.segment1_length_mm,
                    "segment1_length_mm",
                    &mut geometry.segment1_length,
                ),
                (
                    &g.rigid_link_mm,
                    "rigid_link_mm",
                    &mut geometry.rigid_link_length,
                ),
                (
                    &g.segment2_length_mm,
                    "segment2_length_mm",
                    &mut geometry.segment2_length,
                ),
                (&g.tip_offset_mm, "tip_offset_mm", &mut geometry.tip_offset),
            ] {
                if let Some(v) = value {
                    *target = self.fields.positive(v, &f(&format!("geometry.{field}")))? * 1e-3;
                }
            }
        }
        if let Some(file) = &m.plant {
            if !m.mismatch {
                return Err(self.fields.error(
                    file.span(),
                    &f("plant"),
                    "a plant file gives the plant's mismatch: leave mismatch = true",
                ));
            }
            let base = self.path.parent().unwrap_or(Path::new("."));
            let plant = load_plant_file(&base.join(file.get_ref()))
                .map_err(|e| self.fields.error(file.span(), &f("plant"), e.to_string()))?
                .plant
                .ok_or_else(|| {
                    self.fields
                        .error(file.span(), &f("plant"), "the file has no [plant] table")
                })?;
            arm = plant.apply(&arm);
        }
        arm.validate()
            .map_err(|e| self.fields.error(m.load_g.span(), at, e.to_string()))?;
        let marker_id = match &m.marker_id {
            Some(id) => {
                self.catalog.marker(*id.get_ref()).map_err(|e| {
                    self.fields.error(
                        id.span(),
                        &f("marker_id"),
                        format!("expected a marker of the committed catalog: {e}"),
                    )
                })?;
                *id.get_ref()
            }
            None => 3,
        };
        Ok((load_g * 1e-3, arm, marker_id))
    }

    /// The `control` table: closed loop?, the controller's settings at `rate` (Hz), and the
    /// registered controller it names in place of a built-in law.
    pub(super) fn control(
        &self,
        c: &ControlSpec,
        at: &str,
        rate: f64,
    ) -> Result<(bool, ControllerConfig, Option<String>), FileError> {
        let f = |name: &str| format!("{at}.{name}");
        let closed_loop = match c.mode.get_ref().as_str() {
            "closed" => true,
            "open" => false,
            other => {
                return Err(self.fields.error(
                    c.mode.span(),
                    &f("mode"),
                    format!("expected \"closed\" or \"open\", got \"{other}\""),
                ));
            }
        };
        let mut control = ControllerConfig {
            dt: 1.0 / rate,
            ..ControllerConfig::default()
        };
        if let Some(v) = &c.vision_timeout_s {
            control.vision_timeout = self.fields.non_negative(v, &f("vision_timeout_s"))?;
        }
        if let Some(v) = &c.feed_forward {
            control.feed_forward = self.fields.within(v, &f("feed_forward"), 0.0, 1.0, "")?;
        }
        let mut controller = None;
        if let Some(v) = &c.law {
            match choose_law(v.get_ref(), &mut control) {
                Ok(plugin) => controller = plugin,
                Err(why) => return Err(self.fields.error(v.span(), &f("law"), why)),
            }
        }
        if let Some(v) = &c.gains {
            control.gains = match v.get_ref().as_str() {
                "derived" => GainMode::Derived,
                "fixed" => GainMode::Fixed,
                other => {
                    return Err(self.fields.error(
                        v.span(),
                        &f("gains"),
                        format!("expected \"derived\" or \"fixed\", got \"{other}\""),
                    ));
                }
            };
        }
        if let Some(on) = c.delay_compensation {
            control.delay_compensation = on;
        }
        // The gains of the law in force (the tracking law's P are its own; D is shared).
        let [p_position, p_orientation] = control.configured_p_mut();
        for (v, name, p) in [
            (&c.p_position_per_s, "p_position_per_s", p_position),
            (&c.p_orientation_per_s, "p_orientation_per_s", p_orientation),
        ] {
            if let Some(v) = v {
                *p = self.fields.within(v, &f(name), 0.0, 1000.0, " /s")?;
            }
        }
        if let Some(v) = &c.d_position {
            control.d_v = self.fields.within(v, &f("d_position"), 0.0, 100.0, "")?;
        }
        if let Some(v) = &c.d_orientation {
            control.d_w = self.fields.within(v, &f("d_orientation"), 0.0, 100.0, "")?;
        }
        if let Err(e) = control.validate() {
            let span = c
                .p_position_per_s
                .as_ref()
                .or(c.p_orientation_per_s.as_ref())
                .map_or(c.mode.span(), |v| v.span());
            return Err(self
                .fields
                .error(span, &f("p_position_per_s"), e.to_string()));
        }
        Ok((closed_loop, control, controller))
    }

    /// One arm from its four tables.
    #[allow(clippy::too_many_arguments)] // the four tables of one arm, named where they are
    pub(super) fn arm(
        &self,
        name: &str,
        at: &str,
        m: &ManipulatorSpec,
        c: &ControlSpec,
        p: Option<&PathSpec>,
        transitions: &[WindowSpec],
        rate: f64,
    ) -> Result<ArmScenario, FileError> {
        let prefix = |t: &str| {
            if at.is_empty() {
                t.to_string()
            } else {
                format!("{at}.{t}")
            }
        };
        let (load_kg, params, marker_id) = self.manipulator(m, &prefix("manipulator"))?;
        let (closed_loop, control, controller) = self.control(c, &prefix("control"), rate)?;
        // A suture's arms have no path: the task plans theirs (filled in after the table).
        let path = match p {
            Some(p) => self.path_kind(p, &prefix("path"))?,
            None => PathKind::Hold {
                target: Pose::identity(),
                duration: 1.0,
            },
        };
        let operation_transitions = transitions
            .iter()
            .map(|o| self.window(&o.start_s, &o.end_s, &prefix("operation_transition.end_s")))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ArmScenario {
            name: name.to_string(),
            load_kg,
            params,
            marker_id,
            closed_loop,
            control,
            path,
            operation_transitions,
            believed_tc_t_ll: None,
            controller,
        })
    }
}

/// Set `control` to the law `name`: a built-in law goes into its settings (`Ok(None)`), a
/// registered controller is returned by name; anything else is an error listing the laws.
pub(crate) fn choose_law(
    name: &str,
    control: &mut ControllerConfig,
) -> Result<Option<String>, String> {
    if let Some(law) = ctwin_controller::control::ControlLaw::from_name(name) {
        control.law = law;
        Ok(None)
    } else if ctwin_controller::plugin::is_law(name) {
        Ok(Some(name.to_string()))
    } else {
        Err(format!(
            "unknown law \"{name}\" (known: {})",
            ctwin_controller::plugin::law_names().join(", ")
        ))
    }
}

/// Arm names become topic and frame names: letters, digits and `_`, starting with a letter.
fn valid_arm_name(name: &str) -> bool {
    name.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}
