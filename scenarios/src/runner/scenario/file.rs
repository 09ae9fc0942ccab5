//! Reading a scenario file (the format is documented in the parent module): TOML into the
//! file's own tables, then each value checked and converted to SI once.

use super::tables::*;
use super::{
    ArmScenario, DEFAULT_ANGULAR_SPEED, DEFAULT_CAMERA_MM, ImageEncoding, ImageOptions, Leg,
    OcclusionWindow, OutputOptions, PathKind, Scenario,
};
use super::{campaign_file, faults_file};
use crate::identify::plant_file::load_plant_file;
use crate::units::pose_from_mm_rpy_deg;
use ctwin_assets::catalog::Catalog;
use ctwin_controller::Pose;
use ctwin_controller::camera::{StereoRig, load_rig};
use ctwin_controller::control::ControllerConfig;
use ctwin_controller::task::SutureTask;
use ctwin_controller::toml_location::{Fields, FileError, read_file};
use ctwin_render::RenderSettings;
use ctwin_sim::manipulator::{ArmParameters, Mismatch};
use nalgebra::Vector3;
use std::path::Path;
use toml::Spanned;

/// Load a scenario file.
pub fn load_scenario(path: &Path) -> Result<Scenario, FileError> {
    let source = read_file(path)?;
    parse_scenario(&source, path)
}

/// The checks of one file, with its path for relative rig files.
struct Reader<'a> {
    fields: Fields<'a>,
    path: &'a Path,
    catalog: Catalog,
}

impl Reader<'_> {
    fn or3(
        &self,
        v: &Option<Spanned<[f64; 3]>>,
        field: &str,
        default: [f64; 3],
    ) -> Result<[f64; 3], FileError> {
        v.as_ref()
            .map_or(Ok(default), |v| self.fields.finite3(v, field))
    }

    fn window(
        &self,
        start: &Spanned<f64>,
        end: &Spanned<f64>,
        field: &str,
    ) -> Result<(f64, f64), FileError> {
        let (a, b) = (*start.get_ref(), *end.get_ref());
        if !(a.is_finite() && 0.0 <= a) {
            // The start itself is wrong: point at it, not at the end.
            Err(self.fields.error(
                start.span(),
                &field.replace("end_s", "start_s"),
                format!("expected a finite start_s ≥ 0, got {a}"),
            ))
        } else if b.is_finite() && a < b {
            Ok((a, b))
        } else {
            Err(self.fields.error(
                end.span(),
                field,
                format!("expected 0 ≤ start_s < end_s, got {a} and {b}"),
            ))
        }
    }

    /// The `manipulator` table (fields named after `at`, e.g. `manipulator` or
    /// `arm[1].manipulator`): load (kg), plant and marker.
    fn manipulator(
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

    /// The `control` table: closed loop?, and the controller's settings at `rate` (Hz).
    fn control(
        &self,
        c: &ControlSpec,
        at: &str,
        rate: f64,
    ) -> Result<(bool, ControllerConfig), FileError> {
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
        Ok((closed_loop, control))
    }

    /// The `path` table.
    fn path_kind(&self, p: &PathSpec, at: &str) -> Result<PathKind, FileError> {
        let f = |name: &str| format!("{at}.{name}");
        let need = |o: &Option<Spanned<f64>>, field: &str| -> Result<f64, FileError> {
            match o {
                Some(v) => self.fields.positive(v, &f(field)),
                None => Err(self.fields.error(p.kind.span(), &f(field), "missing")),
            }
        };
        let need3 = |o: &Option<Spanned<[f64; 3]>>, field: &str| -> Result<[f64; 3], FileError> {
            match o {
                Some(v) => self.fields.finite3(v, &f(field)),
                None => Err(self.fields.error(p.kind.span(), &f(field), "missing")),
            }
        };
        Ok(match p.kind.get_ref().as_str() {
            "cube" => {
                let size = need3(&p.size_mm, "size_mm")?;
                if let Some(s) = p
                    .size_mm
                    .as_ref()
                    .filter(|_| size.iter().any(|s| *s <= 0.0))
                {
                    return Err(self.fields.error(
                        s.span(),
                        &f("size_mm"),
                        "expected three positive lengths",
                    ));
                }
                let tilt = match &p.tilt_deg {
                    Some(t) => self.fields.finite(t, &f("tilt_deg"))?.to_radians(),
                    None => std::f64::consts::FRAC_PI_4,
                };
                PathKind::Cube {
                    size: size.map(|v| v * 1e-3),
                    centre: need3(&p.centre_mm, "centre_mm")?.map(|v| v * 1e-3),
                    speed: need(&p.speed_mm_s, "speed_mm_s")? * 1e-3,
                    tilt,
                }
            }
            "hold" => PathKind::Hold {
                target: pose_from_mm_rpy_deg(
                    need3(&p.position_mm, "position_mm")?,
                    self.or3(&p.rpy_deg, &f("rpy_deg"), [0.0; 3])?,
                ),
                duration: need(&p.duration_s, "duration_s")?,
            },
            "waypoints" => self.waypoints(p, at)?,
            other => {
                return Err(self.fields.error(
                    p.kind.span(),
                    &f("kind"),
                    format!("expected \"cube\", \"hold\" or \"waypoints\", got \"{other}\""),
                ));
            }
        })
    }

    fn waypoints(&self, p: &PathSpec, at: &str) -> Result<PathKind, FileError> {
        let f = |name: &str| format!("{at}.{name}");
        let Some(list) = &p.waypoints else {
            return Err(self.fields.error(p.kind.span(), &f("waypoints"), "missing"));
        };
        if list.get_ref().len() < 2 {
            return Err(self.fields.error(
                list.span(),
                &f("waypoints"),
                format!(
                    "expected at least two waypoints, got {}",
                    list.get_ref().len()
                ),
            ));
        }
        let default_speed = match &p.speed_mm_s {
            Some(v) => Some(self.fields.positive(v, &f("speed_mm_s"))? * 1e-3),
            None => None,
        };
        let angular_speed = match &p.angular_speed_deg_s {
            Some(v) => self
                .fields
                .positive(v, &f("angular_speed_deg_s"))?
                .to_radians(),
            None => DEFAULT_ANGULAR_SPEED,
        };
        let mut poses = Vec::new();
        let mut legs = Vec::new();
        for (i, w) in list.get_ref().iter().enumerate() {
            let field = |name: &str| f(&format!("waypoints[{i}].{name}"));
            let pose = pose_from_mm_rpy_deg(
                self.fields.finite3(&w.position_mm, &field("position_mm"))?,
                self.or3(&w.rpy_deg, &field("rpy_deg"), [0.0; 3])?,
            );
            let hold = match &w.hold_s {
                Some(h) => self.fields.non_negative(h, &field("hold_s"))?,
                None => 0.0,
            };
            let speed = match (&w.speed_mm_s, default_speed) {
                (Some(v), _) => self.fields.positive(v, &field("speed_mm_s"))? * 1e-3,
                (None, Some(v)) => v,
                (None, None) if i == 0 => 0.0,
                (None, None) => {
                    return Err(self.fields.error(
                        w.position_mm.span(),
                        &field("speed_mm_s"),
                        format!("missing (and no {at}.speed_mm_s)"),
                    ));
                }
            };
            poses.push(pose);
            if i > 0 {
                legs.push(Leg {
                    target: pose,
                    speed,
                    hold,
                });
            }
        }
        Ok(PathKind::Waypoints {
            start: poses[0],
            legs,
            angular_speed,
        })
    }

    /// One arm from its four tables.
    #[allow(clippy::too_many_arguments)] // the four tables of one arm, named where they are
    fn arm(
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
        let (closed_loop, control) = self.control(c, &prefix("control"), rate)?;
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
        })
    }

    /// The `camera` table: the rig, the tracker's calibration and the lens pose (in `{tc}` of
    /// `parent` in the single-arm form, in `{world}` with `[[arm]]`).
    fn camera(
        &self,
        c: Option<&CameraSpec>,
        world_t_parent: &Pose,
        in_world: bool,
    ) -> Result<(StereoRig, StereoRig, Pose), FileError> {
        let base = self.path.parent().unwrap_or(Path::new("."));
        let rig_at = |v: &Spanned<String>, field: &str| {
            load_rig(&base.join(v.get_ref()))
                .map_err(|e| self.fields.error(v.span(), field, e.to_string()))
        };
        let Some(c) = c else {
            return Ok((
                StereoRig::default_endoscope(),
                StereoRig::default_endoscope(),
                *world_t_parent * super::default_tc_t_ll(),
            ));
        };
        let rig = match &c.rig {
            Some(v) => rig_at(v, "camera.rig")?,
            None => StereoRig::default_endoscope(),
        };
        let tracker_rig = match &c.tracker_rig {
            Some(v) => rig_at(v, "camera.tracker_rig")?,
            None => rig.clone(),
        };
        let [dp, da, dd] = DEFAULT_CAMERA_MM;
        let position = Vector3::from(self.or3(&c.position_mm, "camera.position_mm", dp)?);
        let target = Vector3::from(self.or3(&c.look_at_mm, "camera.look_at_mm", da)?);
        let down = Vector3::from(self.or3(&c.down, "camera.down", dd)?);
        let span = c
            .look_at_mm
            .as_ref()
            .or(c.position_mm.as_ref())
            .or(c.down.as_ref())
            .map_or(0..0, |s| s.span());
        if in_world && (c.position_mm.is_none() || c.look_at_mm.is_none()) {
            return Err(self.fields.error(
                span,
                "camera.position_mm",
                "with [[arm]] tables, give the lens's position_mm and look_at_mm in {world}",
            ));
        }
        let pose = Pose::looking_at(position * 1e-3, target * 1e-3, down).ok_or_else(|| {
            self.fields.error(
                span,
                "camera.look_at_mm",
                "expected a look-at point away from the lens and a `down` across the line of sight",
            )
        })?;
        Ok((rig, tracker_rig, *world_t_parent * pose))
    }
}

/// Arm names become topic and frame names: letters, digits and `_`, starting with a letter.
fn valid_arm_name(name: &str) -> bool {
    name.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Parse a scenario's text (`path` names it in errors; rig files are found relative to it).
pub fn parse_scenario(source: &str, path: &Path) -> Result<Scenario, FileError> {
    let file: ScenarioFile =
        toml::from_str(source).map_err(|e| FileError::toml(path, source, &e))?;
    let fields = Fields::new(path, source);
    let catalog =
        Catalog::committed().map_err(|e| fields.error(file.name.span(), "name", e.to_string()))?;
    let r = Reader {
        fields,
        path,
        catalog,
    };
    let rate = match &file.frame_rate_hz {
        Some(v) => fields.positive(v, "frame_rate_hz")?,
        None => 60.0,
    };
    let duration = match &file.duration_s {
        Some(d) => Some(fields.positive(d, "duration_s")?),
        None => None,
    };
    let multi_arm = file.arm.is_some();
    let mut arms = match (&file.arm, &file.manipulator, &file.control, &file.path) {
        (Some(tables), None, None, None) if file.operation_transition.is_empty() => {
            if tables.get_ref().is_empty() {
                return Err(fields.error(tables.span(), "arm", "expected at least one [[arm]]"));
            }
            let mut arms: Vec<ArmScenario> = Vec::new();
            for (i, t) in tables.get_ref().iter().enumerate() {
                let at = format!("arm[{i}]");
                let name = t.name.get_ref();
                if !valid_arm_name(name) {
                    return Err(fields.error(
                        t.name.span(),
                        &format!("{at}.name"),
                        format!(
                            "expected letters, digits and _ starting with a letter, got {name:?}"
                        ),
                    ));
                }
                if arms.iter().any(|a| &a.name == name) {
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
                let arm = r.arm(
                    name,
                    &at,
                    &t.manipulator,
                    &t.control,
                    t.path.as_ref(),
                    &t.operation_transition,
                    rate,
                )?;
                if let Some(other) = arms.iter().find(|a| a.marker_id == arm.marker_id) {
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
                arms.push(arm);
            }
            arms
        }
        (None, Some(m), Some(c), Some(p)) => {
            vec![r.arm("arm", "", m, c, Some(p), &file.operation_transition, rate)?]
        }
        (Some(tables), ..) => {
            return Err(fields.error(
                tables.span(),
                "arm",
                "with [[arm]] tables, manipulator, control, path and operation_transition go under each arm",
            ));
        }
        (None, m, c, _) => {
            let missing = if m.is_none() {
                "manipulator"
            } else if c.is_none() {
                "control"
            } else {
                "path"
            };
            return Err(fields.error(
                file.name.span(),
                missing,
                "missing (or give [[arm]] tables)",
            ));
        }
    };
    let (rig, tracker_rig, world_t_ll) = if multi_arm {
        r.camera(file.camera.as_ref(), &Pose::identity(), true)?
    } else {
        r.camera(file.camera.as_ref(), &arms[0].params.world_t_tc, false)?
    };
    if let Some(reg) = file.camera.as_ref().and_then(|c| c.registration.as_ref()) {
        if multi_arm {
            return Err(fields.error(
                reg.span(),
                "camera.registration",
                "a registration file is for the single-arm form (with [[arm]] tables each controller's registration follows from the mountings)",
            ));
        }
        let base = path.parent().unwrap_or(Path::new("."));
        let ll_t_tc = load_plant_file(&base.join(reg.get_ref()))
            .map_err(|e| fields.error(reg.span(), "camera.registration", e.to_string()))?
            .ll_t_tc
            .ok_or_else(|| {
                fields.error(
                    reg.span(),
                    "camera.registration",
                    "the file has no [registration] table",
                )
            })?;
        arms[0].believed_tc_t_ll = Some(ll_t_tc.inverse());
    }
    let occlusion = match &file.occlusion {
        None => None,
        Some(o) => {
            let (start, end) = r.window(&o.start_s, &o.end_s, "occlusion.end_s")?;
            let arm = match &o.arm {
                None => 0,
                Some(name) => arms
                    .iter()
                    .position(|a| &a.name == name.get_ref())
                    .ok_or_else(|| {
                        fields.error(
                            name.span(),
                            "occlusion.arm",
                            format!("no arm is named {:?}", name.get_ref()),
                        )
                    })?,
            };
            Some(OcclusionWindow { arm, start, end })
        }
    };
    let output = match &file.output {
        None => OutputOptions::default(),
        Some(o) => {
            let whole = |n: &Option<Spanned<i64>>, field: &str, default: usize| match n {
                None => Ok(default),
                Some(n) => usize::try_from(*n.get_ref()).map_err(|_| {
                    fields.error(
                        n.span(),
                        field,
                        format!("expected a whole number ≥ 0, got {}", n.get_ref()),
                    )
                }),
            };
            let defaults = ImageOptions::default();
            let quality = match &o.jpeg_quality {
                None => 85,
                Some(q) => u8::try_from(*q.get_ref())
                    .ok()
                    .filter(|q| (1..=100).contains(q))
                    .ok_or_else(|| {
                        fields.error(
                            q.span(),
                            "output.jpeg_quality",
                            format!("expected 1 to 100, got {}", q.get_ref()),
                        )
                    })?,
            };
            let format = match &o.image_format {
                None => ImageEncoding::Jpeg { quality },
                Some(f) => match f.get_ref().as_str() {
                    "jpeg" => ImageEncoding::Jpeg { quality },
                    "png" => ImageEncoding::Png,
                    other => {
                        return Err(fields.error(
                            f.span(),
                            "output.image_format",
                            format!("expected \"jpeg\" or \"png\", got \"{other}\""),
                        ));
                    }
                },
            };
            OutputOptions {
                mcap: o.mcap,
                plots: o.plots,
                images: ImageOptions {
                    every: whole(&o.images_every, "output.images_every", defaults.every)?,
                    format,
                    scale: match &o.image_scale {
                        None => defaults.scale,
                        Some(v) => fields.within(v, "output.image_scale", 0.05, 1.0, "")?,
                    },
                    regions_every: whole(
                        &o.regions_every,
                        "output.regions_every",
                        defaults.regions_every,
                    )?,
                },
            }
        }
    };
    let render = match &file.render {
        Some(spec) => spec.settings(path, source)?,
        None => RenderSettings::default(),
    };
    let suture = match &file.suture {
        None => None,
        Some(table) => {
            if arms.len() != 2 || !multi_arm {
                return Err(fields.error(
                    table.span(),
                    "suture",
                    format!(
                        "a suture needs exactly two [[arm]] tables, got {}",
                        arms.len()
                    ),
                ));
            }
            let spec = table.get_ref().spec(&fields)?;
            let task = SutureTask::new(spec.plan).ok_or_else(|| {
                fields.error(
                    table.span(),
                    "suture",
                    "the needle cannot join entry and exit",
                )
            })?;
            // Each arm waits where the task starts it, in its own trocar frame.
            for (k, arm) in arms.iter_mut().enumerate() {
                let world_t_tip = spec.world_t_ph() * spec.home(&task, k);
                arm.path = PathKind::Hold {
                    target: arm.params.world_t_tc.inverse() * world_t_tip,
                    duration: spec.duration,
                };
            }
            Some(spec)
        }
    };
    let randomize = file
        .randomize
        .as_ref()
        .map(|t| {
            campaign_file::randomize(
                &r.fields,
                t,
                &|id| r.catalog.marker(id).is_ok(),
                arms.len(),
                occlusion.is_some(),
            )
        })
        .transpose()?;
    let success = file
        .campaign
        .as_ref()
        .map(|t| campaign_file::success(&r.fields, t))
        .transpose()?
        .unwrap_or_default();
    let faults = file
        .faults
        .as_ref()
        .map(|t| {
            faults_file::faults(&r.fields, t, file.seed, &|w, field| {
                r.window(&w.start_s, &w.end_s, field)
            })
        })
        .transpose()?
        .unwrap_or_default();
    Ok(Scenario {
        name: file.name.get_ref().clone(),
        seed: file.seed,
        randomize,
        success,
        faults,
        dt: 1.0 / rate,
        arms,
        multi_arm,
        rig,
        tracker_rig,
        world_t_ll,
        duration,
        occlusion,
        render,
        output,
        suture,
    })
}
