//! Foxglove's schemas from ctwin's types: time stamps, poses, frame transforms and the scene
//! as a `SceneUpdate`.

use ctwin_geometry::Pose;
use ctwin_render::Scene;
use ctwin_render::scene::Occluder;
use foxglove::schemas::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, LinePrimitive, Point3, PoseInFrame,
    Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, Timestamp, Vector3,
};

pub(super) fn stamp(time: f64) -> Option<Timestamp> {
    let ns = (time.max(0.0) * 1e9).round() as u64;
    Some(Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

pub(super) fn transform(time: f64, parent: &str, child: &str, p: &Pose) -> FrameTransform {
    let pose = fox_pose(p);
    FrameTransform {
        timestamp: stamp(time),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: pose.position,
        rotation: pose.orientation,
    }
}

pub(super) fn fox_pose(p: &Pose) -> foxglove::schemas::Pose {
    let q = p.quaternion_xyzw();
    foxglove::schemas::Pose {
        position: Some(Vector3 {
            x: p.translation.x,
            y: p.translation.y,
            z: p.translation.z,
        }),
        orientation: Some(Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        }),
    }
}

pub(super) fn pose_in(time: f64, frame: &str, p: &Pose) -> PoseInFrame {
    PoseInFrame {
        timestamp: stamp(time),
        frame_id: frame.into(),
        pose: Some(fox_pose(p)),
    }
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// A tube of `thickness` through the origins of `frames`.
fn line_strip(frames: &[Pose], thickness: f64, c: Option<Color>) -> LinePrimitive {
    LinePrimitive {
        r#type: foxglove::schemas::line_primitive::Type::LineStrip as i32,
        pose: Some(fox_pose(&Pose::identity())),
        thickness,
        scale_invariant: false,
        points: frames
            .iter()
            .map(|p| Point3 {
                x: p.translation.x,
                y: p.translation.y,
                z: p.translation.z,
            })
            .collect(),
        color: c,
        ..LinePrimitive::default()
    }
}

/// A cylinder of `diameter` from `a_t_base` along its z axis for `length`.
fn cylinder_along_z(
    a_t_base: &Pose,
    diameter: f64,
    length: f64,
    c: Option<Color>,
) -> CylinderPrimitive {
    CylinderPrimitive {
        pose: Some(fox_pose(&(*a_t_base * Pose::translation_z(length / 2.0)))),
        size: Some(Vector3 {
            x: diameter,
            y: diameter,
            z: length,
        }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: c,
    }
}

/// The scene's shapes as Foxglove entities in `world` (the instrument's tube as a thick line
/// strip, wrist and marker as cylinders, a needle as a line strip of its wire's thickness, the
/// grape as a sphere, the tissue as a thin box, the key as a cylinder), and
/// the deletion of the occluder when there is none.
pub(super) fn scene_update(time: f64, scene: &Scene) -> SceneUpdate {
    let entity = |id: &str| SceneEntity {
        timestamp: stamp(time),
        frame_id: "world".into(),
        id: id.into(),
        frame_locked: false,
        ..SceneEntity::default()
    };
    let mut entities = Vec::new();
    for (i, instrument) in scene.instruments.iter().enumerate() {
        let mut e = entity(&format!("instrument{i}"));
        e.lines.push(line_strip(
            &instrument.centerline,
            2.0 * instrument.radius,
            colour(0.75, 0.77, 0.8, 1.0),
        ));
        e.cylinders.push(cylinder_along_z(
            &instrument.world_t_wrist,
            2.0 * instrument.radius,
            instrument.wrist_length,
            colour(0.55, 0.57, 0.6, 1.0),
        ));
        entities.push(e);
    }
    for (i, marker) in scene.markers.iter().enumerate() {
        let mut e = entity(&format!("marker{i}"));
        let length = ctwin_assets::geometry::Z_MAX - ctwin_assets::geometry::Z_MIN;
        e.cylinders.push(cylinder_along_z(
            &(marker.world_t_wm * Pose::translation_z(ctwin_assets::geometry::Z_MIN)),
            2.0 * ctwin_assets::geometry::RADIUS * 1.02,
            length,
            colour(0.1, 0.1, 0.1, 1.0),
        ));
        entities.push(e);
    }
    for (i, needle) in scene.needles.iter().enumerate() {
        let mut e = entity(&format!("needle{i}"));
        e.lines.push(line_strip(
            &needle.frames,
            2.0 * needle.radius,
            colour(0.85, 0.87, 0.9, 1.0),
        ));
        entities.push(e);
    }
    for (i, sphere) in scene.spheres.iter().enumerate() {
        let mut e = entity(&format!("sphere{i}"));
        let d = 2.0 * sphere.radius;
        e.spheres.push(foxglove::schemas::SpherePrimitive {
            pose: Some(fox_pose(&Pose::from_translation(sphere.centre.coords))),
            size: Some(Vector3 { x: d, y: d, z: d }),
            color: colour(0.45, 0.6, 0.25, 0.8),
        });
        entities.push(e);
    }
    if let Some(t) = &scene.tissue {
        let mut e = entity("tissue");
        e.cubes.push(CubePrimitive {
            pose: Some(fox_pose(&t.world_t_plane)),
            size: Some(Vector3 {
                x: t.size,
                y: t.size,
                z: 1e-3,
            }),
            color: colour(0.8, 0.45, 0.45, 0.6),
        });
        entities.push(e);
    }
    let mut deletions = Vec::new();
    match scene.occluders.first() {
        Some(Occluder::HexKey {
            world_t_key,
            across_flats,
            length,
        }) => {
            let mut e = entity("occluder");
            e.cylinders.push(cylinder_along_z(
                &(*world_t_key * Pose::translation_z(-length / 2.0)),
                *across_flats,
                *length,
                colour(0.3, 0.3, 0.35, 1.0),
            ));
            entities.push(e);
        }
        Some(Occluder::TissueFlap { world_t_flap, size }) => {
            let mut e = entity("occluder");
            e.cubes.push(CubePrimitive {
                pose: Some(fox_pose(world_t_flap)),
                size: Some(Vector3 {
                    x: *size,
                    y: *size,
                    z: 1e-3,
                }),
                color: colour(0.8, 0.45, 0.45, 1.0),
            });
            entities.push(e);
        }
        None => deletions.push(SceneEntityDeletion {
            timestamp: stamp(time),
            r#type: foxglove::schemas::scene_entity_deletion::Type::MatchingId as i32,
            id: "occluder".into(),
        }),
    }
    SceneUpdate {
        deletions,
        entities,
    }
}
