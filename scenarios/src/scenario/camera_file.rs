//! The `camera` table: the rig, the tracker's calibration, the lens pose, and the registration
//! the controller believes.

use super::ArmScenario;
use super::reader::Reader;
use super::tables::*;
use crate::plant_file::load_plant_file;
use crate::spec::DEFAULT_CAMERA_MM;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::{StereoRig, load_rig};
use ctwin_geometry::toml_location::FileError;
use nalgebra::Vector3;
use std::path::Path;
use toml::Spanned;

impl Reader<'_> {
    /// The `camera` table: the rig, the tracker's calibration and the lens pose (in `{tc}` of
    /// `parent` in the single-arm form, in `{world}` with `[[arm]]`).
    pub(super) fn camera(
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
                *world_t_parent * crate::spec::default_tc_t_ll(),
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

    /// The camera's own clock (`camera.rate_hz`, `latency_ms`, `latency_jitter_ms`,
    /// `exposure_ms`), when any of them is given: the rest default to the control rate, no
    /// latency, no jitter and no exposure. Each arm's controller is told the timing, and a
    /// timing its loop cannot hold is refused here, at the key that set it.
    pub(super) fn camera_clock(
        &self,
        c: Option<&CameraSpec>,
        dt: f64,
        arms: &mut [ArmScenario],
    ) -> Result<Option<ctwin_twin::CameraClock>, FileError> {
        let Some(c) = c else {
            return Ok(None);
        };
        let keys = [
            &c.rate_hz,
            &c.latency_ms,
            &c.latency_jitter_ms,
            &c.exposure_ms,
        ];
        let Some(span) = keys.iter().find_map(|k| k.as_ref().map(|v| v.span())) else {
            return Ok(None);
        };
        let f = &self.fields;
        let period = match &c.rate_hz {
            Some(v) => 1.0 / f.within(v, "camera.rate_hz", 0.1, 1000.0, " Hz")?,
            None => dt,
        };
        let ms = |v: &Option<Spanned<f64>>, field: &str| -> Result<f64, FileError> {
            Ok(match v {
                Some(v) => f.within(v, field, 0.0, 10_000.0, " ms")? * 1e-3,
                None => 0.0,
            })
        };
        let latency = ms(&c.latency_ms, "camera.latency_ms")?;
        let jitter = ms(&c.latency_jitter_ms, "camera.latency_jitter_ms")?;
        let exposure = ms(&c.exposure_ms, "camera.exposure_ms")?;
        if exposure > period {
            let v = c.exposure_ms.as_ref().expect("exposure given");
            return Err(f.error(
                v.span(),
                "camera.exposure_ms",
                format!(
                    "an exposure of {:.1} ms is longer than the {:.1} ms between frames",
                    exposure * 1e3,
                    period * 1e3
                ),
            ));
        }
        if latency < 0.5 * exposure {
            let v = c.latency_ms.as_ref().map_or(span.clone(), |v| v.span());
            return Err(f.error(
                v,
                "camera.latency_ms",
                format!(
                    "a frame arrives after its exposure ends: latency (from mid-exposure) must be at least half the {:.1} ms exposure",
                    exposure * 1e3
                ),
            ));
        }
        let timing = ctwin_controller::control::CameraTiming {
            period,
            latency,
            jitter,
        };
        for arm in arms.iter_mut() {
            timing.check(dt, arm.control.vision_timeout).map_err(|e| {
                let at = c
                    .latency_ms
                    .as_ref()
                    .or(c.rate_hz.as_ref())
                    .map_or(span.clone(), |v| v.span());
                f.error(at, "camera.rate_hz", e.to_string())
            })?;
            arm.control.camera = Some(timing);
        }
        Ok(Some(ctwin_twin::CameraClock {
            period,
            latency,
            jitter,
            exposure,
        }))
    }

    /// The `camera.registration` plant file's `ll_T_tc` (single-arm form only), as the first
    /// arm's believed `tc_T_ll`.
    pub(super) fn registration(
        &self,
        file: &ScenarioFile,
        multi_arm: bool,
        arms: &mut [ArmScenario],
    ) -> Result<(), FileError> {
        let (fields, path) = (&self.fields, self.path);
        let Some(reg) = file.camera.as_ref().and_then(|c| c.registration.as_ref()) else {
            return Ok(());
        };
        {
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
        Ok(())
    }
}
