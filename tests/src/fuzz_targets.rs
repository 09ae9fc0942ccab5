//! The bodies of the fuzz targets (`fuzz/fuzz_targets/*.rs`), kept here so that the corpus the
//! fuzzer grew, and every crash it found, are replayed by an ordinary test
//! (`tests/tests/e2e/fuzz_corpus.rs`) through exactly the code the fuzzer ran.
//!
//! Each body takes arbitrary bytes and must return without panicking, hanging or allocating
//! without bound; what it parses is dropped. Errors are the expected outcome for almost every
//! input, so the bodies ignore them: the property is "no panic", and for the inputs that do
//! parse, that everything downstream of the parser (solving, tracking, converting) refuses
//! bad values instead of panicking.

use ctwin_assets::catalog::Catalog;
use ctwin_geometry::camera::{CameraModel, Distortion, Intrinsics, StereoRig, parse_rig};
use ctwin_geometry::grey::{GreyImage, Rect};
use ctwin_hil::msgs::{
    CameraInfo, Image, JointState, OperatingState, PoseStamped, RegionOfInterest, RegionRequest,
    RosMessage,
};
use ctwin_hil::{convert, keys};
use ctwin_scenarios::plant_file::parse_plant_file;
use ctwin_scenarios::replay::read_recording_bytes;
use ctwin_scenarios::scenario::parse_scenario;
use ctwin_scenarios::scene_file::parse_scene;
use ctwin_sim::rod::spec::parse_rod_spec;
use ctwin_sim::rod::{SolverOptions, solve};
use ctwin_tracker::{RoiHint, Tracker, TrackerConfig};
use std::path::Path;

/// A fuzz target's body.
pub type Body = fn(&[u8]);

/// Every fuzz target, by the name of its `fuzz/fuzz_targets/<name>.rs` and corpus folder.
pub const TARGETS: &[(&str, Body)] = &[
    ("scenario", scenario),
    ("scene", scene),
    ("rig", rig),
    ("rod_spec", rod_spec),
    ("catalog", catalog),
    ("plant", plant),
    ("recording", recording),
    ("tracker", tracker),
    ("cdr", cdr),
];

/// Where fuzzed files pretend to live: a folder that does not exist, so a relative rig, plant
/// or catalog path they name fails to open instead of reading the checkout.
const FUZZ_PATH: &str = "/nonexistent-ctwin-fuzz/input.toml";

fn text(data: &[u8]) -> Option<&str> {
    std::str::from_utf8(data).ok()
}

/// A scenario file (`ctwin run`).
pub fn scenario(data: &[u8]) {
    if let Some(source) = text(data) {
        let _ = parse_scenario(source, Path::new(FUZZ_PATH));
    }
}

/// A scene file (`ctwin render`).
pub fn scene(data: &[u8]) {
    if let Some(source) = text(data) {
        let _ = parse_scene(source, Path::new(FUZZ_PATH));
    }
}

/// A stereo rig file; a rig that parses must project and unproject without panicking.
pub fn rig(data: &[u8]) {
    let Some(source) = text(data) else { return };
    let Ok(rig) = parse_rig(source, Path::new(FUZZ_PATH)) else {
        return;
    };
    let _ = rig.rectified();
    let p = nalgebra::Point3::new(0.01, -0.005, 0.06);
    let _ = rig.project_stereo(&p);
    let _ = rig
        .left
        .unproject(&nalgebra::Point2::new(rig.left.width as f64 * 0.5, 0.0));
}

/// A rod spec (`ctwin rod`), parsed and, when it parses, solved as `ctwin rod` does: the
/// planner must refuse absurd curvatures or lengths rather than allocate without bound.
pub fn rod_spec(data: &[u8]) {
    let Some(source) = text(data) else { return };
    let Ok(chain) = parse_rod_spec(source, Path::new(FUZZ_PATH)) else {
        return;
    };
    let options = SolverOptions {
        max_iterations: 20,
        ..SolverOptions::default()
    };
    let _ = solve(&chain, &options, None);
}

/// A marker catalog (`ctwin track --catalog`, `ctwin markers`): parsed, validated, and when it
/// passes, every default marker looked up and the tracker's templates built from them.
pub fn catalog(data: &[u8]) {
    let Some(source) = text(data) else { return };
    let Ok(catalog) = Catalog::from_json(source) else {
        return;
    };
    let Ok(markers) = catalog.default_set() else {
        return;
    };
    for id in [0, 1, u32::MAX] {
        let _ = catalog.marker(id);
    }
    if !markers.is_empty() {
        let _ = Tracker::new(
            StereoRig::default_endoscope(),
            &markers[..markers.len().min(3)],
            TrackerConfig::default(),
        );
    }
}

/// A plant file (`ctwin identify --out`, `[manipulator] plant`).
pub fn plant(data: &[u8]) {
    if let Some(source) = text(data) {
        let _ = parse_plant_file(source, Path::new(FUZZ_PATH));
    }
}

/// An MCAP recording (`ctwin replay`, `ctwin identify`).
pub fn recording(data: &[u8]) {
    let _ = read_recording_bytes(data, "fuzz.mcap");
}

/// Reads little-endian header fields off the front of the input.
struct Header<'a> {
    data: &'a [u8],
}

impl Header<'_> {
    fn u16(&mut self) -> u16 {
        let (head, rest) = self.data.split_at(self.data.len().min(2));
        self.data = rest;
        head.iter().rev().fold(0, |v, b| (v << 8) | *b as u16)
    }
}

/// The tracker's default markers, made once (their templates take a while).
fn default_markers() -> &'static [ctwin_assets::MarkerDesign] {
    static MARKERS: std::sync::OnceLock<Vec<ctwin_assets::MarkerDesign>> =
        std::sync::OnceLock::new();
    MARKERS.get_or_init(|| {
        Catalog::committed()
            .and_then(|c| c.default_set())
            .map(|set| set.into_iter().take(3).collect())
            .unwrap_or_default()
    })
}

/// A lens of `width` × `height` px with the default endoscope's field of view.
fn lens(width: u32, height: u32) -> Option<CameraModel> {
    let f = 0.78 * width.max(height) as f64;
    CameraModel::new(
        width,
        height,
        Intrinsics {
            fx: f,
            fy: f,
            cx: 0.5 * width as f64,
            cy: 0.5 * height as f64,
            skew: 0.0,
        },
        Distortion::default(),
    )
    .ok()
}

/// The stereo tracker on an arbitrary pair: a frame size (1…1024 px a side), a region of it
/// per lens, optional region hints, and pixels taken from the rest of the input (repeated to
/// fill the region). Tracked twice, so that the second frame follows what the first found.
pub fn tracker(data: &[u8]) {
    let mut h = Header { data };
    let width = (h.u16() % 1024) as u32 + 1;
    let height = (h.u16() % 1024) as u32 + 1;
    let mut region = || {
        let x0 = (h.u16() as u32 % width) as i32;
        let y0 = (h.u16() as u32 % height) as i32;
        let w = h.u16() as i32 % (width as i32 - x0 + 1);
        let hh = h.u16() as i32 % (height as i32 - y0 + 1);
        Rect {
            x0,
            y0,
            x1: x0 + w,
            y1: y0 + hh,
        }
    };
    let rects = [region(), region()];
    let hint = h.u16();
    let pixels = h.data;
    let (Some(left), Some(right)) = (lens(width, height), lens(width, height)) else {
        return;
    };
    let Ok(rig) = StereoRig::new(left, right, StereoRig::default_endoscope().ll_t_rl) else {
        return;
    };
    let markers = default_markers();
    let Ok(mut tracker) = Tracker::new(rig, markers, TrackerConfig::default()) else {
        return;
    };
    let image = |rect: Rect, shift: usize| {
        let n = rect.width() * rect.height();
        let data: Vec<f32> = if pixels.is_empty() {
            vec![0.5; n]
        } else {
            (0..n)
                .map(|i| pixels[(i + shift) % pixels.len()] as f32 / 255.0)
                .collect()
        };
        GreyImage::new(width, height, rect, data)
    };
    let (Ok(l), Ok(r)) = (image(rects[0], 0), image(rects[1], 7)) else {
        return;
    };
    let hints: Vec<RoiHint> = if hint & 1 == 1 && !markers.is_empty() {
        vec![RoiHint {
            id: markers[0].id,
            rects,
        }]
    } else {
        Vec::new()
    };
    for _ in 0..2 {
        if let Ok(estimates) = tracker.track(&l, &r, &hints) {
            for e in &estimates {
                if let Some(pose) = &e.ll_t_wm {
                    assert!(pose.is_finite(), "the tracker reported a non-finite pose");
                }
            }
        }
    }
}

/// The transport's decoders: the first byte picks a message type, the rest is its CDR
/// payload; what decodes is also turned into the controller's types, as the client and the
/// robot server do.
pub fn cdr(data: &[u8]) {
    let Some((&kind, payload)) = data.split_first() else {
        return;
    };
    match kind % 9 {
        0 => {
            if let Ok(m) = JointState::decode(payload) {
                let _ = convert::configuration(&m);
                let _ = convert::configuration_rate(&m);
                let _ = convert::optional_rate(&m);
                let _ = convert::jaw_opening(&m);
                let _ = convert::timestamp(&m.header);
            }
        }
        1 => {
            if let Ok(m) = PoseStamped::decode(payload) {
                let _ = convert::pose(&m);
            }
        }
        2 => {
            // A camera info and its image: two length bytes (little-endian) give where the
            // info's payload ends.
            let mut h = Header { data: payload };
            let split = h.u16() as usize;
            let (a, b) = h.data.split_at(split.min(h.data.len()));
            if let (Ok(info), Ok(image)) = (CameraInfo::decode(a), Image::decode(b)) {
                let _ = convert::grey_image(&image, &info);
            }
        }
        3 => {
            let _ = Image::decode(payload);
        }
        4 => {
            if let Ok(info) = CameraInfo::decode(payload) {
                let _ = convert::rect_of(&info.roi);
            }
        }
        5 => {
            if let Ok(roi) = RegionOfInterest::decode(payload) {
                let _ = convert::rect_of(&roi);
            }
        }
        6 => {
            let _ = OperatingState::decode(payload);
        }
        7 => {
            let _ = RegionRequest::decode(payload);
        }
        _ => {
            let _ = keys::parse_attachment(payload);
        }
    }
}
