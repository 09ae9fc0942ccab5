//! The `camera` table: the rig, the tracker's calibration, the lens pose, and the registration
//! the controller believes.

use super::ArmScenario;
use super::reader::Reader;
use super::tables::*;
use crate::plant_file::load_plant_file;
use crate::spec::DEFAULT_CAMERA_MM;
use ctwin_controller::Pose;
use ctwin_controller::camera::{StereoRig, load_rig};
use ctwin_controller::toml_location::FileError;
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
