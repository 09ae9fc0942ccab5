//! Triangle meshes of the scene's objects, built on the CPU once per frame (f32, world frame).

use crate::scene::{Instrument, MarkerInstance, Needle, Occluder, Scene, Sphere, Tissue};
use ctwin_assets::geometry;
use ctwin_assets::texture::COLUMN0_ANGLE;
use ctwin_geometry::Pose;
use nalgebra::{Point3, Vector3};

/// Surface kinds the shader knows.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Material {
    /// Brushed stainless instrument body.
    Metal = 0,
    /// Printed marker (texture layer in `Vertex::layer`).
    Marker = 1,
    /// Tissue with a procedural texture.
    Tissue = 2,
    /// Dark anodised occluder.
    Occluder = 3,
    /// Unlit white (calibration dots).
    Emissive = 4,
    /// Grape.
    Grape = 5,
}

/// One vertex.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    /// Position, world frame (m).
    pub position: [f32; 3],
    /// Unit normal, world frame.
    pub normal: [f32; 3],
    /// Texture coordinate (marker texture UV).
    pub uv: [f32; 2],
    /// [`Material`].
    pub material: u32,
    /// Marker texture layer.
    pub layer: u32,
}

/// An indexed triangle list.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Vertices.
    pub vertices: Vec<Vertex>,
    /// Triangle indices.
    pub indices: Vec<u32>,
}

fn v3(p: &Vector3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

impl Mesh {
    fn push(
        &mut self,
        p: Vector3<f64>,
        n: Vector3<f64>,
        uv: [f32; 2],
        material: Material,
        layer: u32,
    ) -> u32 {
        self.vertices.push(Vertex {
            position: v3(&p),
            normal: v3(&n),
            uv,
            material: material as u32,
            layer,
        });
        (self.vertices.len() - 1) as u32
    }

    fn quad(&mut self, a: u32, b: u32, c: u32, d: u32) {
        self.indices.extend_from_slice(&[a, b, c, a, c, d]);
    }

    /// A tube of `radius` swept along `frames` (rings in each frame's xy plane), with caps.
    fn tube(&mut self, frames: &[Pose], radius: f64, segments: usize, material: Material) {
        if frames.len() < 2 {
            return;
        }
        let first = self.vertices.len() as u32;
        for f in frames {
            for k in 0..segments {
                let a = 2.0 * std::f64::consts::PI * k as f64 / segments as f64;
                let n = f.rotation * Vector3::new(a.cos(), a.sin(), 0.0);
                self.push(f.translation + n * radius, n, [0.0, 0.0], material, 0);
            }
        }
        let s = segments as u32;
        for i in 0..frames.len() as u32 - 1 {
            for k in 0..s {
                let k1 = (k + 1) % s;
                self.quad(
                    first + i * s + k,
                    first + i * s + k1,
                    first + (i + 1) * s + k1,
                    first + (i + 1) * s + k,
                );
            }
        }
        for (f, sign) in [
            (&frames[0], -1.0),
            (frames.last().expect("two frames"), 1.0),
        ] {
            self.disk(f, radius, segments, sign, material);
        }
    }

    /// A flat disk in a frame's xy plane facing `sign · z`.
    fn disk(&mut self, f: &Pose, radius: f64, segments: usize, sign: f64, material: Material) {
        let n = f.rotation * Vector3::z() * sign;
        let centre = self.push(f.translation, n, [0.0, 0.0], material, 0);
        let ring = self.vertices.len() as u32;
        for k in 0..segments {
            let a = 2.0 * std::f64::consts::PI * k as f64 / segments as f64;
            self.push(
                f.translation + f.rotation * Vector3::new(a.cos(), a.sin(), 0.0) * radius,
                n,
                [0.0, 0.0],
                material,
                0,
            );
        }
        for k in 0..segments as u32 {
            let (a, b) = (ring + k, ring + (k + 1) % segments as u32);
            if sign > 0.0 {
                self.indices.extend_from_slice(&[centre, a, b]);
            } else {
                self.indices.extend_from_slice(&[centre, b, a]);
            }
        }
    }

    /// A box of half extents `h` in frame `f`.
    fn cuboid(&mut self, f: &Pose, h: Vector3<f64>, material: Material) {
        for axis in 0..3 {
            for sign in [-1.0, 1.0] {
                let mut n = Vector3::zeros();
                n[axis] = sign;
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut corner = |su: f64, sv: f64| {
                    let mut p = n.component_mul(&h);
                    p[u] = su * h[u];
                    p[v] = sv * h[v];
                    self.push(
                        f.translation + f.rotation * p,
                        f.rotation * n,
                        [0.0, 0.0],
                        material,
                        0,
                    )
                };
                let (a, b, c, d) = (
                    corner(-1.0, -1.0),
                    corner(1.0, -1.0),
                    corner(1.0, 1.0),
                    corner(-1.0, 1.0),
                );
                if sign > 0.0 {
                    self.quad(a, b, c, d);
                } else {
                    self.quad(a, d, c, b);
                }
            }
        }
    }

    fn instrument(&mut self, inst: &Instrument) {
        self.tube(&inst.centerline, inst.radius, 32, Material::Metal);
        // The spacer disks, the wrist and the blades: the scene's own solids (what a line of
        // sight meets is what is drawn). The centre line's pieces come first, drawn above as
        // one bent tube.
        let pieces = inst.centerline.len().saturating_sub(1);
        for solid in inst.solids().into_iter().skip(pieces) {
            match solid {
                crate::scene::Solid::Tube { a, b, radius } => {
                    self.tube(&[a, b], radius, 32, Material::Metal);
                }
                crate::scene::Solid::Cuboid {
                    world_t_centre,
                    half,
                } => self.cuboid(&world_t_centre, half, Material::Metal),
            }
        }
    }

    /// The marker cylinder with the texture's exact UV mapping: `u = (angle − column0)/2π`,
    /// `v = (v0_z − z) / height`, both over the texture's extent.
    fn marker(&mut self, m: &MarkerInstance, layer: u32, v0_z: f64, height: f64) {
        let segments = 192; // chord sagitta 2 µm at r = 4 mm
        let rings = [v0_z - height, v0_z];
        let first = self.vertices.len() as u32;
        // Exactly the radius the truth and the tracker use (the wrist under it is 2 % thinner).
        let r = geometry::RADIUS;
        for k in 0..=segments {
            let t = k as f64 / segments as f64;
            let angle = COLUMN0_ANGLE + 2.0 * std::f64::consts::PI * t;
            let n = Vector3::new(angle.cos(), angle.sin(), 0.0);
            for &z in &rings {
                let p =
                    m.world_t_wm
                        .transform_point(&Point3::new(r * angle.cos(), r * angle.sin(), z));
                let v = ((v0_z - z) / height) as f32;
                self.push(
                    p.coords,
                    m.world_t_wm.rotation * n,
                    [t as f32, v],
                    Material::Marker,
                    layer,
                );
            }
        }
        for k in 0..segments as u32 {
            let (a, b) = (first + 2 * k, first + 2 * k + 1);
            let (c, d) = (first + 2 * k + 3, first + 2 * k + 2);
            self.quad(a, d, c, b);
        }
        // The sleeve sits on the instrument: close its ends with the instrument's metal so a
        // marker drawn alone never shows its inside.
        for (z, sign) in [(v0_z, 1.0), (v0_z - height, -1.0)] {
            let f = m.world_t_wm * Pose::translation_z(z);
            self.disk(&f, geometry::RADIUS, 64, sign, Material::Metal);
        }
    }

    fn sphere(&mut self, s: &Sphere) {
        let (stacks, slices) = (24, 48);
        let first = self.vertices.len() as u32;
        let material = if s.emissive {
            Material::Emissive
        } else {
            Material::Grape
        };
        for i in 0..=stacks {
            let th = std::f64::consts::PI * i as f64 / stacks as f64;
            for j in 0..=slices {
                let ph = 2.0 * std::f64::consts::PI * j as f64 / slices as f64;
                let n = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                self.push(s.centre.coords + n * s.radius, n, [0.0, 0.0], material, 0);
            }
        }
        let w = slices as u32 + 1;
        for i in 0..stacks as u32 {
            for j in 0..slices as u32 {
                let a = first + i * w + j;
                self.quad(a, a + w, a + w + 1, a + 1);
            }
        }
    }

    fn hex_key(&mut self, pose: &Pose, across_flats: f64, length: f64) {
        let r = across_flats / 3f64.sqrt(); // circumradius
        let ring = |z: f64| -> Vec<Vector3<f64>> {
            (0..6)
                .map(|k| {
                    let a = std::f64::consts::PI / 3.0 * k as f64 + std::f64::consts::PI / 6.0;
                    Vector3::new(r * a.cos(), r * a.sin(), z)
                })
                .collect()
        };
        let (bottom, top) = (ring(-length / 2.0), ring(length / 2.0));
        for k in 0..6 {
            let k1 = (k + 1) % 6;
            let mid = (bottom[k] + bottom[k1]) * 0.5;
            let n = pose.rotation * Vector3::new(mid.x, mid.y, 0.0).normalize();
            let p = |v: &Vector3<f64>| pose.transform_point(&Point3::from(*v)).coords;
            let a = self.push(p(&bottom[k]), n, [0.0, 0.0], Material::Occluder, 0);
            let b = self.push(p(&bottom[k1]), n, [0.0, 0.0], Material::Occluder, 0);
            let c = self.push(p(&top[k1]), n, [0.0, 0.0], Material::Occluder, 0);
            let d = self.push(p(&top[k]), n, [0.0, 0.0], Material::Occluder, 0);
            self.quad(a, b, c, d);
        }
        for (z, sign) in [(length / 2.0, 1.0), (-length / 2.0, -1.0)] {
            let f = *pose * Pose::translation_z(z);
            self.disk(&f, r, 6, sign, Material::Occluder);
        }
    }

    fn tissue(&mut self, t: &Tissue) {
        let h = t.size / 2.0;
        let n = t.world_t_plane.rotation * Vector3::z();
        let p = |x: f64, y: f64| {
            t.world_t_plane
                .transform_point(&Point3::new(x, y, 0.0))
                .coords
        };
        let a = self.push(p(-h, -h), n, [0.0, 0.0], Material::Tissue, 0);
        let b = self.push(p(h, -h), n, [1.0, 0.0], Material::Tissue, 0);
        let c = self.push(p(h, h), n, [1.0, 1.0], Material::Tissue, 0);
        let d = self.push(p(-h, h), n, [0.0, 1.0], Material::Tissue, 0);
        self.quad(a, b, c, d);
    }

    fn needle(&mut self, n: &Needle) {
        self.tube(&n.frames, n.radius, 12, Material::Metal);
    }
}

/// The whole scene as one mesh; `marker_layer(id)` gives each marker's texture layer and the
/// texture's `v0_z` and height (m).
pub fn build_scene_mesh(
    scene: &Scene,
    marker_layer: impl Fn(u32) -> u32,
    v0_z: f64,
    height: f64,
) -> Mesh {
    let mut mesh = Mesh::default();
    if let Some(t) = &scene.tissue {
        mesh.tissue(t);
    }
    for inst in &scene.instruments {
        mesh.instrument(inst);
    }
    for m in &scene.markers {
        mesh.marker(m, marker_layer(m.id), v0_z, height);
    }
    for o in &scene.occluders {
        match o {
            Occluder::HexKey {
                world_t_key,
                across_flats,
                length,
            } => mesh.hex_key(world_t_key, *across_flats, *length),
            Occluder::TissueFlap { world_t_flap, size } => mesh.tissue(&Tissue {
                world_t_plane: *world_t_flap,
                size: *size,
            }),
        }
    }
    for s in &scene.spheres {
        mesh.sphere(s);
    }
    for n in &scene.needles {
        mesh.needle(n);
    }
    mesh
}
