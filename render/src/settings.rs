//! Render and sensor settings with documented defaults.

use serde::{Deserialize, Serialize};

/// Sensor effects, applied in the remap pass.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorSettings {
    /// Gaussian read noise σ, in units of full scale.
    pub read_noise: f32,
    /// Shot noise: variance per unit of signal (full scale).
    pub shot_noise: f32,
    /// Vignetting: gain `1 / (1 + k r²)²`, r the distance from the principal point over the
    /// half diagonal.
    pub vignetting: f32,
    /// Defocus blur radius (output px); 0 is sharp.
    pub defocus_px: f32,
    /// Motion blur extent in the image (output px).
    pub motion_blur_px: [f32; 2],
    /// Display gamma of the output encoding.
    pub gamma: f32,
}

impl SensorSettings {
    /// How far (output px) the remap's filter taps reach from a pixel: the bilinear footprint
    /// plus the defocus radius and the motion-blur length. The intermediate image keeps this
    /// margin, and a region renders this much around itself.
    pub fn blur_reach_px(&self) -> f64 {
        2.0 + self.defocus_px as f64 + self.motion_blur_px[0].hypot(self.motion_blur_px[1]) as f64
    }

    /// No noise, no blur, no vignetting, linear output: for geometric tests.
    pub fn ideal() -> Self {
        Self {
            read_noise: 0.0,
            shot_noise: 0.0,
            vignetting: 0.0,
            defocus_px: 0.0,
            motion_blur_px: [0.0, 0.0],
            gamma: 1.0,
        }
    }
}

impl Default for SensorSettings {
    /// A 3-D endoscope frame: read noise 0.8 % of full scale, shot noise 0.02 % per unit
    /// signal (≈ 1.4 % at full scale), vignetting k = 0.35 (corners at 57 %), gamma 2.2. No
    /// defocus or motion blur by default (each costs eight extra filter taps per pixel); set
    /// them per scenario.
    fn default() -> Self {
        Self {
            read_noise: 0.008,
            shot_noise: 0.0002,
            vignetting: 0.35,
            defocus_px: 0.0,
            motion_blur_px: [0.0, 0.0],
            gamma: 2.2,
        }
    }
}

/// Light at the lens and exposure.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightSettings {
    /// Radiant intensity of the light at the lens, such that a white diffuse surface facing the
    /// lens at distance d receives `power / d²` (d in m).
    pub power: f32,
    /// Ambient term.
    pub ambient: f32,
    /// Exposure multiplier.
    pub exposure: f32,
    /// Automatic exposure, as an endoscope's camera control unit meters on the instrument: the
    /// exposure is scaled by `(d / 60 mm)²` (clamped to 1/8…4), `d` the distance from the left
    /// lens to the nearest wrist marker's surface (or instrument tip), so that the label reads the same
    /// at every working distance instead of burning out at 30 mm.
    pub auto_exposure: bool,
}

/// Distance the fixed exposure is set for (m).
pub const EXPOSURE_REFERENCE_DISTANCE: f64 = 0.06;

impl LightSettings {
    /// The exposure multiplier for a frame whose metered distance is `distance` (m).
    pub fn exposure_at(&self, distance: Option<f64>) -> f32 {
        match (self.auto_exposure, distance) {
            (true, Some(d)) if d.is_finite() && d > 0.0 => {
                let gain = (d / EXPOSURE_REFERENCE_DISTANCE).powi(2).clamp(0.125, 4.0);
                self.exposure * gain as f32
            }
            _ => self.exposure,
        }
    }
}

impl Default for LightSettings {
    /// Exposed so that white at 60 mm facing the lens reads about 0.8 of full scale, with
    /// automatic exposure on.
    fn default() -> Self {
        Self {
            power: 0.0036,
            ambient: 0.03,
            exposure: 0.8,
            auto_exposure: true,
        }
    }
}

/// Everything that shapes a frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderSettings {
    /// Supersampling of the intermediate image (1 = no anti-aliasing, 2 = 2×2).
    pub supersampling: u32,
    /// Multisample anti-aliasing of the scene pass: 1 (off) or 4 samples per intermediate
    /// pixel. Edges only; textures are filtered by their mipmaps either way.
    pub msaa_samples: u32,
    /// Sensor effects.
    pub sensor: SensorSettings,
    /// Lighting.
    pub light: LightSettings,
    /// Texture resolution of the wrist markers (px/mm).
    pub marker_px_per_mm: f64,
    /// Anisotropic filtering of the markers' labels: the most texels along a footprint's long
    /// axis (1 = off, trilinear only; 2, 4, 8 or 16), where the adapter has it (else 1).
    /// 8 by default. Measured on Mesa's lavapipe (22.3), trilinear filtering put the tracker's
    /// orientation error in closed loop at a quarter of the anisotropic filter's (fast cube
    /// 0.037° against 0.161°, the two-arm cube 0.06 / 0.08° against 0.44 / 0.58°) and drew a
    /// region frame a third faster, but it blurs a label seen obliquely: two of the tracker's
    /// far and shallow regression frames then fail to read their identity, and the suture's
    /// switch lowers the hand-off force 1.94× (against 2× with the default). See
    /// `docs/renderer.md`.
    #[serde(default = "default_anisotropy")]
    pub marker_anisotropy: u16,
}

/// The anisotropy clamps a renderer takes ([`RenderSettings::marker_anisotropy`]): wgpu's.
pub const MARKER_ANISOTROPY_CLAMPS: [u16; 5] = [1, 2, 4, 8, 16];

fn default_anisotropy() -> u16 {
    8
}

impl Default for RenderSettings {
    /// 2×2 supersampling, default sensor and light, markers at 40 px/mm, 8× anisotropic.
    fn default() -> Self {
        Self {
            supersampling: 2,
            msaa_samples: 1,
            sensor: SensorSettings::default(),
            light: LightSettings::default(),
            marker_px_per_mm: 40.0,
            marker_anisotropy: default_anisotropy(),
        }
    }
}
