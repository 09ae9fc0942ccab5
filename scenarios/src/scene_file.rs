//! The render scene file of `ctwin render` (TOML, mm and degrees at this edge):
//!
//! ```toml
//! seed = 7                            # sensor-noise seed
//! [camera]                            # pose of the left lens {ll} in the world
//! rig = "default"                     # or a rig file, relative to this file
//! translation_mm = [0.0, 0.0, 0.0]
//! rpy_deg = [0.0, 0.0, 0.0]           # R = Rz(yaw) Ry(pitch) Rx(roll)
//! [render]
//! supersampling = 2                   # 1 (no anti-aliasing) to 4
//! msaa_samples = 1                    # 1 (off) or 4: multisampling, alone or with the above
//! marker_anisotropy = 8               # 1 (off: trilinear), 2, 4, 8 or 16: the labels' filter
//! sensor = "endoscope"                # or "ideal" (no noise, blur, vignetting; linear)
//! [[instrument]]
//! source = "kinematics"               # or "sim" (Cosserat rod under its weight and load)
//! config = [0.0, 0.0, 25.0, 90.0, 25.0, 270.0]   # φ°, d mm, θ1°, δ1°, θ2°, δ2°
//! trocar_translation_mm = [-75.0, -14.0, 62.0]    # world_T_tc
//! trocar_rpy_deg = [0.0, 90.0, 0.0]
//! marker_id = 3                       # optional wrist marker
//! load_g = 0.0                        # sim only: tip load
//! mismatch = true                     # sim only: plant mismatch on
//! [[occluder]]
//! kind = "hex_key"
//! translation_mm = [2.0, 4.0, 42.0]
//! rpy_deg = [90.0, 0.0, 30.0]
//! across_flats_mm = 3.0
//! length_mm = 80.0
//! [tissue]
//! distance_mm = 160.0                 # plane facing the lens, along its optical axis
//! ```
//!
//! The world frame is the simulator's: gravity along world −z. With the camera at the origin
//! and no rotation (as in the example) that is along the lens's −z, towards the lens; rotate
//! the camera to look down on the scene.

use crate::units::{MM_PER_M, configuration_from_deg_mm, pose_from_mm_rpy_deg};
use ctwin_controller::kinematics::ManipulatorGeometry;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::{StereoRig, load_rig};
use ctwin_geometry::toml_location::{Fields, FileError, read_file};
use ctwin_render::scene::instrument_from_kinematics;
use ctwin_render::settings::MARKER_ANISOTROPY_CLAMPS;
use ctwin_render::{
    Instrument, MarkerInstance, Occluder, RenderSettings, Scene, SensorSettings, Tissue,
};
use ctwin_sim::manipulator::{ArmLoad, ArmParameters, ArmSim, Mismatch};
use serde::Deserialize;
use std::path::Path;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default)]
    seed: u64,
    camera: CameraSpec,
    #[serde(default)]
    render: Option<RenderSpec>,
    #[serde(default)]
    instrument: Vec<InstrumentSpec>,
    #[serde(default)]
    occluder: Vec<OccluderSpec>,
    #[serde(default)]
    tissue: Option<TissueSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraSpec {
    #[serde(default)]
    rig: Option<Spanned<String>>,
    translation_mm: Spanned<[f64; 3]>,
    rpy_deg: Spanned<[f64; 3]>,
}

/// A `[render]` table (scene files and scenario files share it).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RenderSpec {
    #[serde(default)]
    supersampling: Option<Spanned<u32>>,
    #[serde(default)]
    msaa_samples: Option<Spanned<u32>>,
    #[serde(default)]
    marker_anisotropy: Option<Spanned<u16>>,
    #[serde(default)]
    sensor: Option<Spanned<String>>,
}

impl RenderSpec {
    /// The settings this table gives (defaults for what it leaves out); `path` and `source`
    /// name the file in errors.
    pub(crate) fn settings(&self, path: &Path, source: &str) -> Result<RenderSettings, FileError> {
        let fields = Fields::new(path, source);
        let fail = |span: std::ops::Range<usize>, field: &str, message: String| {
            fields.error(span, field, message)
        };
        let r = self;
        let mut settings = RenderSettings::default();
        if let Some(s) = &r.supersampling {
            if !(1..=4).contains(s.get_ref()) {
                return Err(fail(
                    s.span(),
                    "render.supersampling",
                    format!("expected 1 to 4, got {}", s.get_ref()),
                ));
            }
            settings.supersampling = *s.get_ref();
        }
        if let Some(s) = &r.msaa_samples {
            if ![1, 4].contains(s.get_ref()) {
                return Err(fail(
                    s.span(),
                    "render.msaa_samples",
                    format!("expected 1 or 4, got {}", s.get_ref()),
                ));
            }
            settings.msaa_samples = *s.get_ref();
        }
        if let Some(s) = &r.marker_anisotropy {
            if !MARKER_ANISOTROPY_CLAMPS.contains(s.get_ref()) {
                return Err(fail(
                    s.span(),
                    "render.marker_anisotropy",
                    format!("expected 1 (off), 2, 4, 8 or 16, got {}", s.get_ref()),
                ));
            }
            settings.marker_anisotropy = *s.get_ref();
        }
        if let Some(s) = &r.sensor {
            settings.sensor = match s.get_ref().as_str() {
                "endoscope" | "default" => SensorSettings::default(),
                "ideal" => SensorSettings::ideal(),
                other => {
                    return Err(fail(
                        s.span(),
                        "render.sensor",
                        format!("expected \"endoscope\" or \"ideal\", got \"{other}\""),
                    ));
                }
            };
        }
        Ok(settings)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InstrumentSpec {
    source: Spanned<String>,
    config: Spanned<[f64; 6]>,
    trocar_translation_mm: Spanned<[f64; 3]>,
    trocar_rpy_deg: Spanned<[f64; 3]>,
    #[serde(default)]
    marker_id: Option<Spanned<u32>>,
    #[serde(default)]
    load_g: Option<Spanned<f64>>,
    #[serde(default)]
    mismatch: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OccluderSpec {
    kind: Spanned<String>,
    translation_mm: Spanned<[f64; 3]>,
    rpy_deg: Spanned<[f64; 3]>,
    across_flats_mm: Spanned<f64>,
    length_mm: Spanned<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TissueSpec {
    distance_mm: Spanned<f64>,
}

/// A parsed scene file, ready to render.
pub struct RenderJob {
    /// The stereo rig.
    pub rig: StereoRig,
    /// Render settings.
    pub settings: RenderSettings,
    /// `world_T_ll`.
    pub world_t_ll: Pose,
    /// What to draw.
    pub scene: Scene,
    /// Noise seed.
    pub seed: u64,
}

/// Read a scene file.
pub fn load_scene(path: &Path) -> Result<RenderJob, FileError> {
    let source = read_file(path)?;
    parse_scene(&source, path)
}

/// A scene file's text; `path` names it in errors and places a relative rig file.
pub fn parse_scene(source: &str, path: &Path) -> Result<RenderJob, FileError> {
    let file: SceneFile = toml::from_str(source).map_err(|e| FileError::toml(path, source, &e))?;
    let fields = Fields::new(path, source);
    let fail = |span: std::ops::Range<usize>, field: &str, message: String| {
        fields.error(span, field, message)
    };
    let finite3 = |v: &Spanned<[f64; 3]>, field: &str| fields.finite3(v, field);
    let rig = match &file.camera.rig {
        None => StereoRig::default_endoscope(),
        Some(s) if s.get_ref() == "default" => StereoRig::default_endoscope(),
        Some(s) => {
            let rig_path = path.parent().unwrap_or(Path::new(".")).join(s.get_ref());
            load_rig(&rig_path).map_err(|e| fail(s.span(), "camera.rig", e.to_string()))?
        }
    };
    let world_t_ll = pose_from_mm_rpy_deg(
        finite3(&file.camera.translation_mm, "camera.translation_mm")?,
        finite3(&file.camera.rpy_deg, "camera.rpy_deg")?,
    );
    let settings = match &file.render {
        Some(r) => r.settings(path, source)?,
        None => RenderSettings::default(),
    };
    let mut scene = Scene::default();
    let geometry = ManipulatorGeometry::default();
    let marker_count = ctwin_assets::Catalog::committed()
        .map(|c| c.counts.markers)
        .unwrap_or(0);
    for (i, spec) in file.instrument.iter().enumerate() {
        let field = |f: &str| format!("instrument[{i}].{f}");
        let c = spec.config.get_ref();
        if !c.iter().all(|x| x.is_finite()) {
            return Err(fail(
                spec.config.span(),
                &field("config"),
                "expected six finite numbers".into(),
            ));
        }
        let q = configuration_from_deg_mm(*c);
        if !geometry.limits.contains(&q) {
            return Err(fail(
                spec.config.span(),
                &field("config"),
                "outside the joint limits (feed 0–100 mm, φ ±180°, |θ| ≤ 120°)".into(),
            ));
        }
        let world_t_tc = pose_from_mm_rpy_deg(
            finite3(&spec.trocar_translation_mm, &field("trocar_translation_mm"))?,
            finite3(&spec.trocar_rpy_deg, &field("trocar_rpy_deg"))?,
        );
        let (instrument, world_t_wm) = match spec.source.get_ref().as_str() {
            "kinematics" => instrument_from_kinematics(&geometry, &q, &world_t_tc),
            "sim" => {
                let load = spec.load_g.as_ref().map(|l| *l.get_ref()).unwrap_or(0.0);
                if !(load.is_finite() && load >= 0.0) {
                    let span = spec
                        .load_g
                        .as_ref()
                        .map(|l| l.span())
                        .unwrap_or(spec.source.span());
                    return Err(fail(
                        span,
                        &field("load_g"),
                        "expected a non-negative mass in grams".into(),
                    ));
                }
                sim_instrument(
                    &geometry,
                    &q,
                    &world_t_tc,
                    load,
                    spec.mismatch.unwrap_or(true),
                )
                .map_err(|e| fail(spec.source.span(), &field("source"), e.to_string()))?
            }
            other => {
                return Err(fail(
                    spec.source.span(),
                    &field("source"),
                    format!("expected \"kinematics\" or \"sim\", got \"{other}\""),
                ));
            }
        };
        scene.instruments.push(instrument);
        if let Some(id) = &spec.marker_id {
            if *id.get_ref() as usize >= marker_count {
                return Err(fail(
                    id.span(),
                    &field("marker_id"),
                    format!(
                        "no marker {} in the catalog (ids 0..{marker_count})",
                        id.get_ref()
                    ),
                ));
            }
            scene.markers.push(MarkerInstance {
                id: *id.get_ref(),
                world_t_wm,
            });
        }
    }
    for (i, o) in file.occluder.iter().enumerate() {
        let field = |f: &str| format!("occluder[{i}].{f}");
        if o.kind.get_ref() != "hex_key" {
            return Err(fail(
                o.kind.span(),
                &field("kind"),
                format!("expected \"hex_key\", got \"{}\"", o.kind.get_ref()),
            ));
        }
        let positive =
            |v: &Spanned<f64>, f: &str| fields.positive(v, &field(f)).map(|x| x / MM_PER_M);
        scene.occluders.push(Occluder::HexKey {
            world_t_key: pose_from_mm_rpy_deg(
                finite3(&o.translation_mm, &field("translation_mm"))?,
                finite3(&o.rpy_deg, &field("rpy_deg"))?,
            ),
            across_flats: positive(&o.across_flats_mm, "across_flats_mm")?,
            length: positive(&o.length_mm, "length_mm")?,
        });
    }
    if let Some(t) = &file.tissue {
        let d = fields.positive(&t.distance_mm, "tissue.distance_mm")?;
        let ll_t_plane = Pose::from_rpy(
            std::f64::consts::PI,
            0.0,
            0.0,
            nalgebra::Vector3::new(0.0, 0.0, d / MM_PER_M),
        );
        scene.tissue = Some(Tissue {
            world_t_plane: world_t_ll * ll_t_plane,
            size: 4.0 * d / MM_PER_M,
        });
    }
    Ok(RenderJob {
        rig,
        settings,
        world_t_ll,
        scene,
        seed: file.seed,
    })
}

/// The simulated arm's shape as an instrument (true trocar frame = the file's mounting).
fn sim_instrument(
    geometry: &ManipulatorGeometry,
    q: &ctwin_controller::kinematics::Configuration,
    world_t_tc: &Pose,
    load_g: f64,
    mismatch: bool,
) -> Result<(Instrument, Pose), ctwin_sim::SimError> {
    let mut params = ArmParameters {
        world_t_tc: *world_t_tc,
        ..ArmParameters::default()
    };
    if !mismatch {
        params.mismatch = Mismatch::none();
    }
    let mut sim = ArmSim::new(params.clone())?;
    let state = sim.step(q, None, 0.0, &ArmLoad::grams(load_g))?;
    let world_t_true_tc = params.true_world_t_tc();
    let centerline = state
        .centerline
        .iter()
        .map(|p| world_t_true_tc * *p)
        .collect();
    Ok(Instrument::with_marker(
        geometry,
        centerline,
        world_t_true_tc * state.frames.tc_t_2e,
        world_t_true_tc * state.frames.tc_t_tip,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example_text() -> String {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../render/scenes/example.toml"
        ))
        .unwrap()
    }

    fn job_of(text: &str) -> Result<RenderJob, FileError> {
        let dir =
            std::env::temp_dir().join(format!("ctwin-scene-{}-{}", std::process::id(), text.len()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("scene.toml");
        std::fs::write(&path, text).unwrap();
        let job = load_scene(&path);
        std::fs::remove_dir_all(&dir).ok();
        job
    }

    #[test]
    fn a_simulated_instrument_sags_under_its_load() {
        let kinematic = job_of(&example_text()).unwrap();
        let simulated = job_of(&example_text().replacen(
            "source = \"kinematics\"",
            "source = \"sim\"\nload_g = 120.0",
            1,
        ))
        .unwrap();
        let a = kinematic.scene.markers[0].world_t_wm.translation;
        let b = simulated.scene.markers[0].world_t_wm.translation;
        // The default mounting's gravity (world −z) is the lens's −z here: the wrist moves by
        // the sag of 120 g plus the mismatch, centimetre-scale at this reach.
        let moved = (a - b).norm();
        assert!(moved > 5e-3 && moved < 0.05, "{moved}");
    }

    #[test]
    fn bad_scene_fields_are_named() {
        for (from, to, field) in [
            (
                "source = \"kinematics\"",
                "source = \"magic\"",
                "instrument[0].source",
            ),
            (
                "marker_id = 3",
                "marker_id = 999999",
                "instrument[0].marker_id",
            ),
            (
                "distance_mm = 160.0",
                "distance_mm = -1.0",
                "tissue.distance_mm",
            ),
            (
                "config = [0.0, 0.0, 25.0, 90.0, 25.0, 270.0]",
                "config = [0.0, 0.0, 150.0, 90.0, 25.0, 270.0]",
                "instrument[0].config",
            ),
            (
                "sensor = \"endoscope\"",
                "sensor = \"fancy\"",
                "render.sensor",
            ),
        ] {
            let text = example_text().replacen(from, to, 1);
            let e = job_of(&text)
                .err()
                .unwrap_or_else(|| panic!("{to} accepted"));
            assert_eq!(e.field, field, "{e}");
            assert!(e.line > 0);
        }
    }
}
