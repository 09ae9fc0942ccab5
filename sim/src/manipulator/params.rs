//! Parameters of the simulated arm: stiffness and masses, mounting, and the plant mismatch.
//!
//! # Defaults and why
//!
//! The arm is the 2-segment manipulator of docs/design.md §3 (8 mm, L1 = 40 mm, link 10 mm,
//! L2 = 25 mm, tip 15 mm past `2e`). Each segment is one effective Kirchhoff rod standing for
//! its backbone bundle:
//!
//! - **bending stiffness** EI = 0.0989 N m² (segment 1) and 0.0659 N m² (segment 2), torsion
//!   GJ = 0.8 EI, and the **stem** yielding 200 mm behind the trocar with 12.3 N m/rad
//!   (below). These are identified from published data: the paper's OC-120g row (Table I:
//!   ε_P 14.81 mm, ε_R 7.48°, the cube path open loop under 120 g), and nothing else —
//!   `cargo run --release -p ctwin-identify --example calibrate_to_paper` repeats it. Two
//!   numbers identify two parameters: one factor on both segments' EI and GJ, and the stem's
//!   bending stiffness; the stem's pivot and every other value were fixed beforehand. The
//!   physical reading: the earlier defaults (EI 0.015 / 0.010 N m², stem 25 N m/rad at the
//!   trocar), which took all of the sag from the segments' own bending, turned the tip by
//!   about 1°/mm of sag (OC-120g 19.2 mm / 20.1°); the paper's robot turns it by ≈ 0.5°/mm,
//!   which is a tip swinging about a point far behind it — a long stem cantilevered from its
//!   actuation unit, flexing there, with segments ≈ 6.6× stiffer than the bundle of
//!   backbones alone (the actuators hold every backbone's length, so a loaded segment
//!   resists bending through backbone tension, not only their own EI). The pivot's place
//!   (200 mm) is an assumption; fitting with it at 100 or 300 mm gives the same OC-120g and
//!   OC-20g figures to 0.1 mm with other stiffnesses (see the example's output). A 120 g tip
//!   load on the reference configuration `REFERENCE_CONFIGURATION` (φ 0°, d 40 mm, θ1 45°,
//!   δ1 0°, θ2 60°, δ2 180°, stem horizontal, gravity across it) sags it by 12.2 mm beyond
//!   its unloaded shape (2.0 mm at 20 g), inside the 10–20 mm the paper's figures imply;
////! - **masses**: 0.08 kg/m along the segments (≈ 3 g and 2 g), 1 g rigid link, 6 g wrist with
//!   marker carrier and gripper, its centre of mass mid-wrist.
//!
//! The mismatch defaults (all off with [`Mismatch::none`]) are what a real arm of this kind
//! shows after a careful but imperfect calibration, sized so that with no load the open-loop
//! tip error on mid-workspace commands is a few millimetres:
//!
//! - **transmission gain** 0.94 on θ1 and 0.96 on θ2: backbone elongation and friction in the
//!   actuation lose a few percent of the commanded bending (3° of 45° on segment 1 moves the
//!   tip ≈ 2–3 mm);
//! - **bending-plane offset** +1.5° on δ1 and −2° on δ2 (backbone routing tolerances);
//! - **backlash** 0.3° on φ, 0.1 mm on the feed, 1.0° on each bending-vector component
//!   `θ (cos δ, sin δ)` of each segment (the push–pull backbone pairs), so that up- and
//!   down-going commands end about 1 mm apart at the tip (1.04 mm at the reference);
//! - **stem compliance** 12.3 N m/rad in bending (identified, above) and 40 N m/rad in
//!   torsion, concentrated in 5 mm of the stem 200 mm behind the trocar (where it leaves
//!   its actuation unit): most of the sag under a tip load. The trocar does not hold the stem
//!   (the paper's bench has no body wall): it swings through it;
//! - **registration error** of the mounting: the true `world_T_tc` is the believed one times
//!   0.8 mm and 0.4° of error (it tilts gravity and moves the arm in the world; it does not
//!   change the shape in `tc`).
//!
//! With these defaults and no load at all, the reference configuration lands 3.7 mm and 3.3°
//! from its constant-curvature tip (gain, offsets, backlash and the arm's own 11 g on the
//! stem's pivot; the registration error adds its 0.8 mm in the world frame).

use super::super::rod::{ConstitutiveModel, SolverOptions};
use crate::SimError;
use ctwin_controller::kinematics::{Configuration, ManipulatorGeometry};
use ctwin_geometry::Pose;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// The configuration the defaults are tuned on (rad, m).
pub const REFERENCE_CONFIGURATION: [f64; 6] = [
    0.0,
    0.04,
    std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_3,
    std::f64::consts::PI,
];

/// The reference configuration as a [`Configuration`].
pub fn reference_configuration() -> Configuration {
    let r = REFERENCE_CONFIGURATION;
    Configuration::new(r[0], r[1], r[2], r[3], r[4], r[5])
}

/// Backlash widths per actuated channel.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BacklashWidths {
    /// Stem rotation (rad).
    pub phi: f64,
    /// Feed (m).
    pub feed: f64,
    /// Each bending-vector component `θ (cos δ, sin δ)` of segment 1 and 2 (rad).
    pub bending: [f64; 2],
}

/// Rotational compliance of the stem at the trocar (N m/rad).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StemCompliance {
    /// Bending stiffness about x and y of the stem (N m/rad).
    pub bending: f64,
    /// Torsional stiffness about the stem axis (N m/rad).
    pub torsion: f64,
    /// Length of stem over which it is spread (m).
    pub length: f64,
    /// How far behind the trocar the compliant stretch starts (m): 0 puts it at the trocar;
    /// a stem cantilevered from an actuation unit behind the trocar yields about a point
    /// there, and sags at the tip with less rotation per millimetre.
    #[serde(default)]
    pub pivot_behind: f64,
}

/// Everything in which the real arm differs from the constant-curvature model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mismatch {
    /// Achieved over commanded bending angle, per segment.
    pub theta_gain: [f64; 2],
    /// Offset of the achieved bending-plane direction, per segment (rad).
    pub delta_offset: [f64; 2],
    /// Backlash per actuated channel.
    pub backlash: BacklashWidths,
    /// Stem compliance at the trocar; `None` is a rigid stem.
    pub stem_compliance: Option<StemCompliance>,
    /// Registration error: true `world_T_tc` = believed `world_T_tc` · this.
    pub registration: Pose,
}

impl Mismatch {
    /// No mismatch: the arm is its constant-curvature model (up to load deflection).
    pub fn none() -> Self {
        Self {
            theta_gain: [1.0, 1.0],
            delta_offset: [0.0, 0.0],
            backlash: BacklashWidths {
                phi: 0.0,
                feed: 0.0,
                bending: [0.0, 0.0],
            },
            stem_compliance: None,
            registration: Pose::identity(),
        }
    }
}

impl Default for Mismatch {
    /// The documented defaults of the module.
    fn default() -> Self {
        Self {
            theta_gain: [0.94, 0.96],
            delta_offset: [1.5f64.to_radians(), -2.0f64.to_radians()],
            backlash: BacklashWidths {
                phi: 0.3f64.to_radians(),
                feed: 0.1e-3,
                bending: [1.0f64.to_radians(), 1.0f64.to_radians()],
            },
            stem_compliance: Some(StemCompliance {
                bending: 12.32,
                torsion: 40.0,
                length: 5e-3,
                pivot_behind: 0.2,
            }),
            registration: Pose::from_rpy(
                0.4f64.to_radians(),
                0.0,
                -0.2f64.to_radians(),
                Vector3::new(0.8e-3, 0.0, 0.0),
            ),
        }
    }
}

/// The simulated arm's physical parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmParameters {
    /// Nominal geometry and joint limits (shared with the controller's model).
    pub geometry: ManipulatorGeometry,
    /// Constitutive model of both segments.
    pub model: ConstitutiveModel,
    /// Effective bending stiffness EI of segment 1 and 2 (N m²).
    pub bending_stiffness: [f64; 2],
    /// Effective torsional stiffness GJ of segment 1 and 2 (N m²).
    pub torsional_stiffness: [f64; 2],
    /// Shear GA and axial EA stiffness of the segments (N), used by the Cosserat model.
    pub shear_axial_stiffness: [f64; 2],
    /// Mass per unit length of segment 1 and 2 (kg/m).
    pub segment_mass_per_length: [f64; 2],
    /// Mass of the rigid link (kg), centred on it.
    pub link_mass: f64,
    /// Mass of the wrist (marker carrier and gripper) (kg), centred on it.
    pub wrist_mass: f64,
    /// Believed mounting `world_T_tc`.
    pub world_t_tc: Pose,
    /// Gravity in the world frame (m/s²).
    pub gravity: Vector3<f64>,
    /// Plant mismatch.
    pub mismatch: Mismatch,
    /// Rod solver settings.
    pub solver: SolverOptions,
}

/// Default mounting: the stem horizontal along world −x, gravity (world −z) along +y_tc.
pub fn default_mounting() -> Pose {
    let world_r_tc = nalgebra::Matrix3::new(0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    Pose::new(
        nalgebra::Rotation3::from_matrix_unchecked(world_r_tc),
        Vector3::zeros(),
    )
}

impl Default for ArmParameters {
    /// The documented defaults of the module, with the default mismatch.
    fn default() -> Self {
        Self {
            geometry: ManipulatorGeometry::default(),
            model: ConstitutiveModel::Kirchhoff,
            // Identified from the paper's OC-120g row: see the module's documentation.
            bending_stiffness: [0.09889, 0.06593],
            torsional_stiffness: [0.07911, 0.05274],
            shear_axial_stiffness: [2.0e4, 6.0e4],
            segment_mass_per_length: [0.08, 0.08],
            link_mass: 1e-3,
            wrist_mass: 6e-3,
            world_t_tc: default_mounting(),
            gravity: Vector3::new(0.0, 0.0, -9.81),
            mismatch: Mismatch::default(),
            solver: SolverOptions {
                max_step: 4e-3,
                max_turn: 0.07,
                ..SolverOptions::default()
            },
        }
    }
}

impl ArmParameters {
    /// The ideal arm: no mismatch, no weight of its own.
    pub fn ideal() -> Self {
        Self {
            mismatch: Mismatch::none(),
            segment_mass_per_length: [0.0, 0.0],
            link_mass: 0.0,
            wrist_mass: 0.0,
            ..Self::default()
        }
    }

    /// The true mounting `world_T_tc` (believed mounting with the registration error).
    pub fn true_world_t_tc(&self) -> Pose {
        self.world_t_tc * self.mismatch.registration
    }

    /// Gravity in the true trocar frame (m/s²).
    pub fn gravity_in_tc(&self) -> Vector3<f64> {
        self.true_world_t_tc().rotation.inverse() * self.gravity
    }

    /// Check every parameter.
    pub fn validate(&self) -> Result<(), SimError> {
        self.geometry.validate()?;
        let positive = self
            .bending_stiffness
            .iter()
            .chain(&self.torsional_stiffness)
            .chain(&self.shear_axial_stiffness)
            .chain(&self.mismatch.theta_gain)
            .all(|v| v.is_finite() && *v > 0.0);
        let non_negative = self
            .segment_mass_per_length
            .iter()
            .chain([&self.link_mass, &self.wrist_mass])
            .all(|v| v.is_finite() && *v >= 0.0);
        let b = &self.mismatch.backlash;
        let widths = [b.phi, b.feed, b.bending[0], b.bending[1]]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0);
        let compliance = self.mismatch.stem_compliance.is_none_or(|c| {
            [c.bending, c.torsion, c.length]
                .iter()
                .all(|v| v.is_finite() && *v > 0.0)
                && c.pivot_behind.is_finite()
                && c.pivot_behind >= 0.0
        });
        let finite = self.world_t_tc.is_finite()
            && self.mismatch.registration.is_finite()
            && self.gravity.iter().all(|v| v.is_finite())
            && self.mismatch.delta_offset.iter().all(|v| v.is_finite());
        if positive && non_negative && widths && compliance && finite {
            Ok(())
        } else {
            Err(SimError::InvalidInput(
                "arm parameters: stiffness and gains must be positive, masses and backlash non-negative, everything finite".into(),
            ))
        }
    }
}
