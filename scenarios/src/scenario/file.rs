//! Reading a scenario file (the format is documented in the parent module): TOML into the
//! file's own tables, then each table checked and converted to SI once by its own reader
//! (`arm_file`, `path_file`, `camera_file`, `output_file`, `suture_file`, `faults_file`,
//! `campaign_file`).

use super::reader::Reader;
use super::tables::*;
use super::{ArmScenario, PathKind, Scenario};
use super::{campaign_file, faults_file};
use crate::spec::SutureSpec;
use ctwin_assets::catalog::Catalog;
use ctwin_controller::task::SutureTask;
use ctwin_geometry::Pose;
use ctwin_geometry::toml_location::{Fields, FileError, read_file};
use ctwin_render::RenderSettings;
use std::path::Path;

/// Load a scenario file.
pub fn load_scenario(path: &Path) -> Result<Scenario, FileError> {
    let source = read_file(path)?;
    parse_scenario(&source, path)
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
    let mut arms = r.arms(&file, rate)?;
    let (rig, tracker_rig, world_t_ll) = if multi_arm {
        r.camera(file.camera.as_ref(), &Pose::identity(), true)?
    } else {
        r.camera(file.camera.as_ref(), &arms[0].params.world_t_tc, false)?
    };
    r.registration(&file, multi_arm, &mut arms)?;
    let camera_clock = r.camera_clock(file.camera.as_ref(), 1.0 / rate, &mut arms)?;
    let occlusion = r.occlusion(&file, &arms)?;
    let output = r.output(&file)?;
    let render = match &file.render {
        Some(spec) => spec.settings(path, source)?,
        None => RenderSettings::default(),
    };
    let suture = suture(&fields, &file, multi_arm, &mut arms)?;
    let randomize = file
        .randomize
        .as_ref()
        .map(|t| {
            campaign_file::randomize(
                &r.fields,
                t,
                &|id| r.catalog.marker(id).is_ok(),
                r.catalog.counts.markers as u32,
                arms.len(),
                occlusion.is_some(),
                suture.is_some(),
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
    let marker_source = match file.tracker.as_ref().and_then(|t| t.source.as_ref()) {
        Some(v) if v.get_ref() == ctwin_controller::plugin::BUILT_IN_MARKER_SOURCE => None,
        Some(v) if ctwin_controller::plugin::is_marker_source(v.get_ref()) => {
            Some(v.get_ref().clone())
        }
        Some(v) => {
            return Err(fields.error(
                v.span(),
                "tracker.source",
                format!(
                    "unknown marker source \"{}\" (known: {})",
                    v.get_ref(),
                    ctwin_controller::plugin::marker_source_names().join(", ")
                ),
            ));
        }
        None => None,
    };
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
        marker_source,
        camera_clock,
    })
}

/// The `[suture]` table: the task's plan and physics, each arm waiting where the task starts it.
fn suture(
    fields: &Fields<'_>,
    file: &ScenarioFile,
    multi_arm: bool,
    arms: &mut [ArmScenario],
) -> Result<Option<SutureSpec>, FileError> {
    Ok(match &file.suture {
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
            let spec = table.get_ref().spec(fields)?;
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
    })
}
