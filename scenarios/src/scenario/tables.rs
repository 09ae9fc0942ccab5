//! The tables of a scenario file as TOML gives them, every value still in the file's units and
//! with its place in the file (`Spanned`), for the checks of [`super::file`].

use serde::Deserialize;
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ScenarioFile {
    pub(super) name: Spanned<String>,
    #[serde(default)]
    pub(super) seed: u64,
    #[serde(default)]
    pub(super) frame_rate_hz: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) duration_s: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) manipulator: Option<ManipulatorSpec>,
    #[serde(default)]
    pub(super) camera: Option<CameraSpec>,
    #[serde(default)]
    pub(super) control: Option<ControlSpec>,
    #[serde(default)]
    pub(super) path: Option<PathSpec>,
    #[serde(default)]
    pub(super) occlusion: Option<OcclusionSpec>,
    #[serde(default)]
    pub(super) operation_transition: Vec<WindowSpec>,
    #[serde(default)]
    pub(super) arm: Option<Spanned<Vec<ArmTable>>>,
    #[serde(default)]
    pub(super) render: Option<crate::scene_file::RenderSpec>,
    #[serde(default)]
    pub(super) output: Option<OutputSpec>,
    #[serde(default)]
    pub(super) suture: Option<Spanned<super::suture_file::SutureTable>>,
    #[serde(default)]
    pub(super) randomize: Option<RandomizeTable>,
    #[serde(default)]
    pub(super) campaign: Option<CampaignTable>,
    #[serde(default)]
    pub(super) faults: Option<FaultsTable>,
    #[serde(default)]
    pub(super) tracker: Option<TrackerTable>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RandomizeTable {
    pub(super) load_g: Option<Spanned<[f64; 2]>>,
    pub(super) mismatch_scale: Option<Spanned<[f64; 2]>>,
    pub(super) registration_mm: Option<Spanned<f64>>,
    pub(super) registration_deg: Option<Spanned<f64>>,
    pub(super) calibration_px: Option<Spanned<f64>>,
    pub(super) light_scale: Option<Spanned<[f64; 2]>>,
    pub(super) noise_scale: Option<Spanned<[f64; 2]>>,
    pub(super) blur_px: Option<Spanned<[f64; 2]>>,
    pub(super) marker_ids: Option<Spanned<MarkerIds>>,
    pub(super) occlusion_start_s: Option<Spanned<[f64; 2]>>,
    pub(super) seed: Option<bool>,
    pub(super) suture_phantom_mm: Option<Spanned<f64>>,
    pub(super) suture_phantom_radius_mm: Option<Spanned<[f64; 2]>>,
    pub(super) suture_needle_radius_mm: Option<Spanned<[f64; 2]>>,
    pub(super) suture_needle_wire_mm: Option<Spanned<[f64; 2]>>,
    pub(super) suture_grasp_deg: Option<Spanned<f64>>,
}

/// `marker_ids`: a list, or `"catalog"` for every marker of the catalog.
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum MarkerIds {
    List(Vec<u32>),
    Named(String),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FaultsTable {
    pub(super) seed: Option<u64>,
    pub(super) drop_probability: Option<Spanned<f64>>,
    pub(super) late_probability: Option<Spanned<f64>>,
    pub(super) late_ms: Option<Spanned<[f64; 2]>>,
    #[serde(default)]
    pub(super) frozen: Vec<WindowSpec>,
    pub(super) rows_lost_probability: Option<Spanned<f64>>,
    pub(super) rows_lost: Option<Spanned<i64>>,
    pub(super) flash_probability: Option<Spanned<f64>>,
    pub(super) encoder_noise_deg: Option<Spanned<f64>>,
    pub(super) encoder_noise_mm: Option<Spanned<f64>>,
    pub(super) encoder_offset_at_s: Option<Spanned<f64>>,
    pub(super) encoder_offset_deg: Option<Spanned<f64>>,
    pub(super) encoder_offset_mm: Option<Spanned<f64>>,
    pub(super) servo_refused_probability: Option<Spanned<f64>>,
    pub(super) measured_timeout_probability: Option<Spanned<f64>>,
    pub(super) drift_mm_per_s: Option<Spanned<f64>>,
    pub(super) drift_deg_per_s: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CampaignTable {
    pub(super) max_position_mm: Option<Spanned<f64>>,
    pub(super) max_rotation_deg: Option<Spanned<f64>>,
    pub(super) max_tear_mm: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ArmTable {
    pub(super) name: Spanned<String>,
    pub(super) manipulator: ManipulatorSpec,
    pub(super) control: ControlSpec,
    #[serde(default)]
    pub(super) path: Option<PathSpec>,
    #[serde(default)]
    pub(super) operation_transition: Vec<WindowSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ManipulatorSpec {
    pub(super) load_g: Spanned<f64>,
    #[serde(default = "yes")]
    pub(super) mismatch: bool,
    #[serde(default)]
    pub(super) marker_id: Option<Spanned<u32>>,
    #[serde(default)]
    pub(super) mounting_position_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) mounting_rpy_deg: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) geometry: Option<GeometrySpec>,
    #[serde(default)]
    pub(super) plant: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GeometrySpec {
    #[serde(default)]
    pub(super) outer_diameter_mm: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) segment1_length_mm: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) rigid_link_mm: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) segment2_length_mm: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) tip_offset_mm: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CameraSpec {
    #[serde(default)]
    pub(super) rig: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) tracker_rig: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) position_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) look_at_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) down: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) registration: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) rate_hz: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) latency_ms: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) latency_jitter_ms: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) exposure_ms: Option<Spanned<f64>>,
}

pub(super) fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ControlSpec {
    pub(super) mode: Spanned<String>,
    #[serde(default)]
    pub(super) vision_timeout_s: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) feed_forward: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) law: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) gains: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) p_position_per_s: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) p_orientation_per_s: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) d_position: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) d_orientation: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) delay_compensation: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TrackerTable {
    #[serde(default)]
    pub(super) source: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PathSpec {
    pub(super) kind: Spanned<String>,
    #[serde(default)]
    pub(super) size_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) centre_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) speed_mm_s: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) tilt_deg: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) position_mm: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) rpy_deg: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) duration_s: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) angular_speed_deg_s: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) waypoints: Option<Spanned<Vec<WaypointSpec>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WaypointSpec {
    pub(super) position_mm: Spanned<[f64; 3]>,
    #[serde(default)]
    pub(super) rpy_deg: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    pub(super) speed_mm_s: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) hold_s: Option<Spanned<f64>>,
}

/// A time window (s): `[[operation_transition]]`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WindowSpec {
    pub(super) start_s: Spanned<f64>,
    pub(super) end_s: Spanned<f64>,
}

/// `[occlusion]`: a window and, with `[[arm]]`, whose marker.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct OcclusionSpec {
    pub(super) start_s: Spanned<f64>,
    pub(super) end_s: Spanned<f64>,
    #[serde(default)]
    pub(super) arm: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct OutputSpec {
    #[serde(default = "yes")]
    pub(super) mcap: bool,
    #[serde(default)]
    pub(super) images_every: Option<Spanned<i64>>,
    #[serde(default)]
    pub(super) image_format: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) jpeg_quality: Option<Spanned<i64>>,
    #[serde(default)]
    pub(super) image_scale: Option<Spanned<f64>>,
    #[serde(default)]
    pub(super) regions_every: Option<Spanned<i64>>,
    #[serde(default = "yes")]
    pub(super) plots: bool,
}
