//! Which of the mesh's triangles a part's scene pass can see: the mesh cut into runs of
//! `CHUNK_TRIANGLES` consecutive triangles, each with its box in the world, and a part draws
//! only the runs whose box reaches its target.
//!
//! Lavapipe runs the vertex stage, the clipper and the binner of every triangle of a draw on
//! one thread before any pixel of it is shaded, however small the scissor. A closed-loop frame
//! draws the whole scene once per part and lens (four times for two markers), and with two
//! arms most of its ~23 000 triangles lie outside each part. Skipping a run whose every
//! triangle falls outside the target changes no pixel: a triangle outside the viewport draws
//! nothing, and no triangle's raster depends on another's.

use super::ViewUniform;
use std::ops::Range;

/// Triangles per run: few enough that a run is local (a stretch of a rod, a piece of the
/// tissue), enough that the boxes cost little beside the mesh.
pub(super) const CHUNK_TRIANGLES: usize = 128;

/// Margin (target pixels) on each side of the target within which a run is kept: the
/// projection here is not the shader's to the last bit.
const MARGIN_PX: f32 = 2.0;

/// A run of triangles' box in the world (m): its least and greatest corner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct ChunkBox {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

/// The boxes of `indices`' runs of [`CHUNK_TRIANGLES`] triangles over `positions`.
pub(super) fn chunk_boxes(positions: impl Fn(u32) -> [f32; 3], indices: &[u32]) -> Vec<ChunkBox> {
    indices
        .chunks(3 * CHUNK_TRIANGLES)
        .map(|run| {
            let mut b = ChunkBox {
                min: [f32::INFINITY; 3],
                max: [f32::NEG_INFINITY; 3],
            };
            for &i in run {
                let p = positions(i);
                for k in 0..3 {
                    b.min[k] = b.min[k].min(p[k]);
                    b.max[k] = b.max[k].max(p[k]);
                }
            }
            b
        })
        .collect()
}

/// Whether any of `b` can reach the target of `view` (its size, its intrinsics with the
/// principal point at the target's corner): conservatively yes when a corner is not in front
/// of the near plane (the clipper decides then) or a coordinate is not finite.
fn reaches(b: &ChunkBox, view: &ViewUniform) -> bool {
    let m = &view.lens_from_world;
    let [fx, fy, cx, cy] = view.intrinsics;
    let (w, h, near) = (view.size[0], view.size[1], view.size[2]);
    let (mut u0, mut v0, mut u1, mut v1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for corner in 0..8 {
        let c = [
            if corner & 1 == 0 { b.min[0] } else { b.max[0] },
            if corner & 2 == 0 { b.min[1] } else { b.max[1] },
            if corner & 4 == 0 { b.min[2] } else { b.max[2] },
        ];
        // Column-major, as the shader multiplies it.
        let p = |row: usize| m[row] * c[0] + m[4 + row] * c[1] + m[8 + row] * c[2] + m[12 + row];
        let (x, y, z) = (p(0), p(1), p(2));
        if !(z > near && x.is_finite() && y.is_finite()) {
            return true;
        }
        let (u, v) = (fx * x / z + cx, fy * y / z + cy);
        u0 = u0.min(u);
        u1 = u1.max(u);
        v0 = v0.min(v);
        v1 = v1.max(v);
    }
    u1 >= -MARGIN_PX && u0 <= w + MARGIN_PX && v1 >= -MARGIN_PX && v0 <= h + MARGIN_PX
}

/// The index ranges of the runs of `boxes` that reach `view`'s target, neighbours merged,
/// into `out` (cleared first); `index_count` ends the last run.
pub(super) fn visible_ranges(
    boxes: &[ChunkBox],
    index_count: u32,
    view: &ViewUniform,
    out: &mut Vec<Range<u32>>,
) {
    out.clear();
    let run = (3 * CHUNK_TRIANGLES) as u32;
    for (k, b) in boxes.iter().enumerate() {
        if !reaches(b, view) {
            continue;
        }
        let (start, end) = (k as u32 * run, ((k as u32 + 1) * run).min(index_count));
        match out.last_mut() {
            Some(last) if last.end == start => last.end = end,
            _ => out.push(start..end),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A lens at the world's origin looking along +z, a 100×100 target with its principal
    /// point at its centre, f = 100 px.
    fn view() -> ViewUniform {
        let mut m = [0.0; 16];
        m[0] = 1.0;
        m[5] = 1.0;
        m[10] = 1.0;
        m[15] = 1.0;
        ViewUniform {
            lens_from_world: m,
            intrinsics: [100.0, 100.0, 50.0, 50.0],
            size: [100.0, 100.0, 0.01, 1.0],
            light: [0.0; 4],
        }
    }

    fn cube(centre: [f32; 3], half: f32) -> ChunkBox {
        ChunkBox {
            min: centre.map(|c| c - half),
            max: centre.map(|c| c + half),
        }
    }

    #[test]
    fn a_run_in_view_is_kept_one_beside_it_is_not() {
        let v = view();
        // 0.1 m ahead: the target spans ±0.05 m.
        assert!(reaches(&cube([0.0, 0.0, 0.1], 0.001), &v));
        assert!(reaches(&cube([0.049, 0.0, 0.1], 0.001), &v));
        assert!(!reaches(&cube([0.06, 0.0, 0.1], 0.001), &v));
        assert!(!reaches(&cube([0.0, -0.07, 0.1], 0.001), &v));
        // A box larger than the view, around it, is kept.
        assert!(reaches(&cube([0.0, 0.0, 0.1], 0.5), &v));
    }

    #[test]
    fn a_run_behind_or_across_the_near_plane_is_left_to_the_clipper() {
        let v = view();
        assert!(reaches(&cube([1.0, 0.0, 0.005], 0.001), &v));
        assert!(reaches(&cube([0.0, 0.0, -0.5], 0.001), &v));
        let nan = ChunkBox {
            min: [f32::NAN; 3],
            max: [f32::NAN; 3],
        };
        assert!(reaches(&nan, &v));
    }

    #[test]
    fn kept_runs_merge_into_ranges_and_the_last_ends_at_the_index_count() {
        let v = view();
        let inside = cube([0.0, 0.0, 0.1], 0.001);
        let outside = cube([1.0, 0.0, 0.1], 0.001);
        let run = (3 * CHUNK_TRIANGLES) as u32;
        let mut out = Vec::new();
        visible_ranges(
            &[inside, inside, outside, inside],
            3 * run + 30,
            &v,
            &mut out,
        );
        assert_eq!(out, vec![0..2 * run, 3 * run..3 * run + 30]);
        visible_ranges(&[outside, outside], 2 * run, &v, &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn boxes_hold_their_runs_vertices() {
        let positions = [[0.0, 0.0, 0.0], [1.0, -2.0, 3.0], [0.5, 4.0, -1.0]];
        let indices: Vec<u32> = (0..(3 * CHUNK_TRIANGLES + 3) as u32)
            .map(|i| i % 3)
            .collect();
        let boxes = chunk_boxes(|i| positions[i as usize], &indices);
        assert_eq!(boxes.len(), 2);
        assert_eq!(boxes[0].min, [0.0, -2.0, -1.0]);
        assert_eq!(boxes[0].max, [1.0, 4.0, 3.0]);
    }
}
