//! The procedural tissue texture, made once on the CPU: three octaves of value noise between
//! two flesh tones, darkened along thin "vessel" level lines. Deterministic.

/// Side of the texture (px).
pub const SIZE: u32 = 512;

fn hash(x: i64, y: i64, octave: u64) -> f64 {
    let mut z = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ octave.wrapping_mul(0x1656_67B1_9E37_79F9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

/// Tileable value noise with `cells` cells per side at (u, v) ∈ [0, 1)².
fn value_noise(u: f64, v: f64, cells: i64, octave: u64) -> f64 {
    let (x, y) = (u * cells as f64, v * cells as f64);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let at = |i: i64, j: i64| hash(i.rem_euclid(cells), j.rem_euclid(cells), octave);
    let (i, j) = (x0 as i64, y0 as i64);
    let top = at(i, j) * (1.0 - sx) + at(i + 1, j) * sx;
    let bottom = at(i, j + 1) * (1.0 - sx) + at(i + 1, j + 1) * sx;
    top * (1.0 - sy) + bottom * sy
}

/// RGBA8 texels, row-major.
pub fn tissue_texture() -> Vec<u8> {
    let mut out = Vec::with_capacity((SIZE * SIZE * 4) as usize);
    for y in 0..SIZE {
        for x in 0..SIZE {
            let (u, v) = (
                (x as f64 + 0.5) / SIZE as f64,
                (y as f64 + 0.5) / SIZE as f64,
            );
            let n = 0.55 * value_noise(u, v, 8, 0)
                + 0.3 * value_noise(u, v, 16, 1)
                + 0.15 * value_noise(u, v, 32, 2);
            let w = value_noise(u, v, 6, 3);
            let vessel = if (w - 0.5).abs() < 0.015 { 0.5 } else { 0.0 };
            let mix = |a: f64, b: f64| (a + (b - a) * n) * (1.0 - vessel);
            for c in [mix(0.55, 0.8), mix(0.22, 0.45), mix(0.2, 0.4)] {
                out.push((c.clamp(0.0, 1.0) * 255.0).round() as u8);
            }
            out.push(255);
        }
    }
    out
}
