//! What the renderer draws, in the world frame (m), with no dependency on the simulator: the
//! simulator (or the kinematics, or a recording) fills it.

use ctwin_controller::Pose;
use nalgebra::Point3;

/// A continuum instrument: its sampled centre line and what hangs on it.
#[derive(Clone, Debug, PartialEq)]
pub struct Instrument {
    /// Centre-line frames, base to the end ring of the last segment (z = backbone tangent).
    pub centerline: Vec<Pose>,
    /// Outer radius (m).
    pub radius: f64,
    /// Arc-length spacing of the spacer disks drawn along the centre line (m); 0 for none.
    pub disk_spacing: f64,
    /// Pose of the wrist base (the end ring of segment 2), world frame.
    pub world_t_wrist: Pose,
    /// Length of the wrist (marker carrier) and gripper beyond the wrist base (m).
    pub wrist_length: f64,
    /// The tip frame `{tip}`, world frame.
    pub world_t_tip: Pose,
}

/// A wrist marker: catalog id and its frame `{wm}` in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerInstance {
    /// Marker id in the catalog.
    pub id: u32,
    /// `world_T_wm`.
    pub world_t_wm: Pose,
}

/// Something that hides what is behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Occluder {
    /// A hex key: a hexagonal prism along its z axis, centred on its frame.
    HexKey {
        /// Pose of the key's centre, world frame.
        world_t_key: Pose,
        /// Width across flats (m).
        across_flats: f64,
        /// Length (m).
        length: f64,
    },
}

/// A sphere (a grape; calibration dots when emissive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// Centre, world frame (m).
    pub centre: Point3<f64>,
    /// Radius (m).
    pub radius: f64,
    /// Emissive white (unlit) instead of a lit grape.
    pub emissive: bool,
}

/// A curved needle: a tube along sampled frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Needle {
    /// Frames along the needle, world frame.
    pub frames: Vec<Pose>,
    /// Wire radius (m).
    pub radius: f64,
}

/// Tissue behind the instruments: a textured plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tissue {
    /// Pose of the plane's centre; the plane is its xy plane, facing +z.
    pub world_t_plane: Pose,
    /// Side of the square patch (m).
    pub size: f64,
}

/// Everything in view.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    /// Instruments.
    pub instruments: Vec<Instrument>,
    /// Wrist markers.
    pub markers: Vec<MarkerInstance>,
    /// Occluders.
    pub occluders: Vec<Occluder>,
    /// Spheres.
    pub spheres: Vec<Sphere>,
    /// Needles.
    pub needles: Vec<Needle>,
    /// Tissue background, if any.
    pub tissue: Option<Tissue>,
}
