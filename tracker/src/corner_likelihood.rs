//! Corner likelihood of eq. (1) over a region, computed once and kept for the later stages
//! (edge directions, ray search, sub-pixel refinement), and the 9×9 non-maximum suppression.

use ctwin_geometry::grey::{GreyImage, Rect};

/// ε of eq. (1) (paper: 2, after its reference 18).
pub const EPSILON: f32 = 2.0;
/// Candidates need a corner likelihood above this (intensities in [0, 1]; paper: 0.06).
pub const THRESHOLD: f32 = 0.06;
/// Side of the non-maximum-suppression cells (px; paper: 9).
pub const NMS_CELL: usize = 9;
/// σ of the Gaussian applied before differentiation (px). Small enough for the finest cells
/// of a marker at 120 mm (≈ 2.5 px), large enough to tame sensor noise.
pub const SMOOTHING_SIGMA: f32 = 1.0;

/// The smoothed gradient and the corner likelihood over `rect`.
#[derive(Clone, Debug)]
pub struct CornerMaps {
    /// Region covered (full-frame px).
    pub rect: Rect,
    /// ∂I/∂x of the smoothed image.
    pub ix: Vec<f32>,
    /// ∂I/∂y of the smoothed image.
    pub iy: Vec<f32>,
    /// Corner likelihood, eq. (1).
    pub cl: Vec<f32>,
    /// The smoothing passes' buffers, kept for the next computation that reuses these maps.
    scratch: [Vec<f32>; 2],
}

/// A corner candidate: pixel and its corner likelihood.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// Column (full frame).
    pub x: i32,
    /// Row (full frame).
    pub y: i32,
    /// Corner likelihood.
    pub cl: f32,
}

/// Empty `v`, then `n` zeros.
fn sized(v: &mut Vec<f32>, n: usize) {
    v.clear();
    v.resize(n, 0.0);
}

/// The separable Gaussian `kernel` over `grown` (reading its half-width more around it):
/// the horizontal pass into `horizontal`, the vertical into `smooth` (`grown`'s size).
fn gaussian_smooth(
    image: &GreyImage,
    grown: &Rect,
    kernel: &[f32],
    horizontal: &mut Vec<f32>,
    smooth: &mut Vec<f32>,
) {
    let r = (kernel.len() / 2) as i32;
    let (gw, gh) = (grown.width(), grown.height());
    let src_w = image.rect().width();
    // Horizontal pass over rows grown.y0 - r .. grown.y1 + r.
    let rows = gh + 2 * r as usize;
    sized(horizontal, rows * gw);
    // Both passes run tap by tap over whole rows (each pixel's sum in tap order, as one
    // pixel at a time would add them), so that the rows vectorise.
    let x0 = (grown.x0 - r - image.rect().x0) as usize;
    for j in 0..rows {
        let y = grown.y0 - r + j as i32;
        let row = &image.data()[(y - image.rect().y0) as usize * src_w..][..src_w];
        let out = &mut horizontal[j * gw..][..gw];
        for (k, &w) in kernel.iter().enumerate() {
            let taps = &row[x0 + k..][..gw];
            for (o, &t) in out.iter_mut().zip(taps) {
                *o += t * w;
            }
        }
    }
    sized(smooth, gh * gw);
    for j in 0..gh {
        let out = &mut smooth[j * gw..][..gw];
        for (k, &w) in kernel.iter().enumerate() {
            let taps = &horizontal[(j + k) * gw..][..gw];
            for (o, &t) in out.iter_mut().zip(taps) {
                *o += w * t;
            }
        }
    }
}

/// Eq. (1) at smoothed pixel `(gi, gj)` of `s`: the first derivatives and the corner
/// likelihood `max(c_xy, c_45, 0)`, its first derivatives weighted by `sigma` and its second
/// by `sigma²`.
fn likelihood_at(
    s: &impl Fn(usize, usize) -> f32,
    gi: usize,
    gj: usize,
    sigma: f32,
) -> (f32, f32, f32) {
    let e = EPSILON;
    let inv_sqrt2 = std::f32::consts::FRAC_1_SQRT_2;
    let dx = 0.5 * (s(gi + 1, gj) - s(gi - 1, gj));
    let dy = 0.5 * (s(gi, gj + 1) - s(gi, gj - 1));
    let dxx = s(gi + 1, gj) - 2.0 * s(gi, gj) + s(gi - 1, gj);
    let dyy = s(gi, gj + 1) - 2.0 * s(gi, gj) + s(gi, gj - 1);
    let dxy =
        0.25 * (s(gi + 1, gj + 1) - s(gi - 1, gj + 1) - s(gi + 1, gj - 1) + s(gi - 1, gj - 1));
    let d45 = (dx + dy) * inv_sqrt2;
    let dn45 = (dx - dy) * inv_sqrt2;
    // Mixed second derivative along π/4 and −π/4.
    let d45_45 = 0.5 * (dxx - dyy);
    let (n1, n2) = (sigma, sigma * sigma);
    let c_xy = e * e * n2 * dxy.abs() - 1.5 * e * n1 * (d45.abs() + dn45.abs());
    let c_45 = e * e * n2 * d45_45.abs() - 1.5 * e * n1 * (dx.abs() + dy.abs());
    (dx, dy, c_xy.max(c_45).max(0.0))
}

fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as i32;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

impl CornerMaps {
    /// Compute the maps over `want` ∩ the part of `image` where the filters have support.
    /// Returns `None` when nothing of `want` is usable.
    pub fn compute(image: &GreyImage, want: &Rect) -> Option<Self> {
        Self::compute_with(image, want, SMOOTHING_SIGMA)
    }

    /// As [`compute`](Self::compute) with smoothing `sigma` (px). The likelihood is
    /// scale-normalised (derivatives times σ^order), so one threshold serves every σ.
    pub fn compute_with(image: &GreyImage, want: &Rect, sigma: f32) -> Option<Self> {
        Self::compute_reusing(image, want, sigma, None)
    }

    /// As [`compute_with`](Self::compute_with), in the memory of `spare` (earlier maps no
    /// longer needed) when given: a tracker computing maps every frame allocates nothing once
    /// its buffers have grown to its regions.
    pub fn compute_reusing(
        image: &GreyImage,
        want: &Rect,
        sigma: f32,
        spare: Option<Self>,
    ) -> Option<Self> {
        let kernel = gaussian_kernel(sigma);
        let r = (kernel.len() / 2) as i32;
        let margin = r + 2; // blur support, then two central differences
        let inner = Rect {
            x0: image.rect().x0 + margin,
            y0: image.rect().y0 + margin,
            x1: image.rect().x1 - margin,
            y1: image.rect().y1 - margin,
        };
        let rect = want.intersect(&inner);
        if rect.width() < 3 || rect.height() < 3 {
            return None;
        }
        // Smooth over rect grown by 2 (for the differences), reading r more around it.
        let grown = Rect {
            x0: rect.x0 - 2,
            y0: rect.y0 - 2,
            x1: rect.x1 + 2,
            y1: rect.y1 + 2,
        };
        let gw = grown.width();
        let mut reused = spare.unwrap_or_else(Self::empty);
        let [mut horizontal, mut smooth] = std::mem::take(&mut reused.scratch);
        gaussian_smooth(image, &grown, &kernel, &mut horizontal, &mut smooth);
        let (w, h) = (rect.width(), rect.height());
        let (mut ix, mut iy, mut cl) = (reused.ix, reused.iy, reused.cl);
        for v in [&mut ix, &mut iy, &mut cl] {
            sized(v, w * h);
        }
        for j in 0..h {
            // Rows j + 1 ..= j + 3 of the smoothed region (the map's row j is its j + 2), each
            // read at columns 1 ..= w + 2: a row at a time, with the reads in bounds once.
            let above = &smooth[(j + 1) * gw..][..w + 4];
            let centre = &smooth[(j + 2) * gw..][..w + 4];
            let below = &smooth[(j + 3) * gw..][..w + 4];
            let s = |i: usize, row: usize| match row {
                0 => above[i],
                1 => centre[i],
                _ => below[i],
            };
            let (ix, iy, cl) = (
                &mut ix[j * w..][..w],
                &mut iy[j * w..][..w],
                &mut cl[j * w..][..w],
            );
            for i in 0..w {
                let (dx, dy, likelihood) = likelihood_at(&s, i + 2, 1, sigma);
                ix[i] = dx;
                iy[i] = dy;
                cl[i] = likelihood;
            }
        }
        Some(Self {
            rect,
            ix,
            iy,
            cl,
            scratch: [horizontal, smooth],
        })
    }

    /// Maps of nothing, whose buffers the next computation grows.
    fn empty() -> Self {
        Self {
            rect: Rect {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            },
            ix: Vec::new(),
            iy: Vec::new(),
            cl: Vec::new(),
            scratch: [Vec::new(), Vec::new()],
        }
    }

    /// Index of full-frame pixel (`x`, `y`), if covered.
    #[inline]
    pub fn index(&self, x: i32, y: i32) -> Option<usize> {
        let r = &self.rect;
        (x >= r.x0 && y >= r.y0 && x < r.x1 && y < r.y1)
            .then(|| (y - r.y0) as usize * r.width() + (x - r.x0) as usize)
    }

    /// Corner likelihood at a pixel (0 outside the maps).
    #[inline]
    pub fn cl_at(&self, x: i32, y: i32) -> f32 {
        self.index(x, y).map_or(0.0, |k| self.cl[k])
    }

    /// The strongest pixel of each 9×9 cell of `within` (∩ the maps) above the threshold,
    /// strongest first.
    pub fn candidates(&self, within: &Rect) -> Vec<Candidate> {
        let area = within.intersect(&self.rect);
        let mut out = Vec::new();
        let mut y0 = area.y0;
        while y0 < area.y1 {
            let mut x0 = area.x0;
            while x0 < area.x1 {
                let mut best = Candidate {
                    x: 0,
                    y: 0,
                    cl: THRESHOLD,
                };
                for y in y0..(y0 + NMS_CELL as i32).min(area.y1) {
                    let row = (y - self.rect.y0) as usize * self.rect.width();
                    for x in x0..(x0 + NMS_CELL as i32).min(area.x1) {
                        let v = self.cl[row + (x - self.rect.x0) as usize];
                        if v > best.cl {
                            best = Candidate { x, y, cl: v };
                        }
                    }
                }
                if best.cl > THRESHOLD {
                    out.push(best);
                }
                x0 += NMS_CELL as i32;
            }
            y0 += NMS_CELL as i32;
        }
        out.sort_by(|a, b| b.cl.total_cmp(&a.cl));
        out
    }

    /// Every local maximum (3×3) of `within` above the threshold, strongest first: the
    /// candidates the 9×9 cells of [`candidates`](Self::candidates) leave out. A far marker's
    /// corners lie about an element (≈ 10 px at 120 mm) apart, with its elements' own cell
    /// junctions between them, so a 9×9 cell often holds a corner and a stronger junction and
    /// keeps only the junction.
    pub fn local_maxima(&self, within: &Rect) -> Vec<Candidate> {
        let mut out = self.maxima_in(&within.intersect(&self.rect), THRESHOLD);
        out.sort_by(|a, b| b.cl.total_cmp(&a.cl));
        out
    }

    /// Local maxima (3×3) above `min_cl` in the square of half-side `half` around (`x`, `y`),
    /// nearest first.
    pub fn local_maxima_near(&self, x: f64, y: f64, half: f64, min_cl: f32) -> Vec<Candidate> {
        let window = Rect {
            x0: (x - half).round() as i32,
            y0: (y - half).round() as i32,
            x1: (x + half).round() as i32 + 1,
            y1: (y + half).round() as i32 + 1,
        }
        .intersect(&self.rect);
        let mut out = self.maxima_in(&window, min_cl);
        let d = |c: &Candidate| (c.x as f64 - x).powi(2) + (c.y as f64 - y).powi(2);
        out.sort_by(|a, b| d(a).total_cmp(&d(b)));
        out
    }

    /// Local maxima (3×3, ties to the later pixel) above `min_cl` in `window` (within the
    /// maps), in raster order.
    fn maxima_in(&self, window: &Rect, min_cl: f32) -> Vec<Candidate> {
        let mut out = Vec::new();
        for yy in window.y0..window.y1 {
            for xx in window.x0..window.x1 {
                let v = self.cl_at(xx, yy);
                if v <= min_cl {
                    continue;
                }
                let is_max = (-1..=1).all(|dy| {
                    (-1..=1).all(|dx| {
                        (dx == 0 && dy == 0) || {
                            let o = self.cl_at(xx + dx, yy + dy);
                            o < v || (o == v && (dy, dx) > (0, 0))
                        }
                    })
                });
                if is_max {
                    out.push(Candidate {
                        x: xx,
                        y: yy,
                        cl: v,
                    });
                }
            }
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A whole `w` × `h` frame of `data`.
    fn whole_frame(w: u32, h: u32, data: Vec<f32>) -> GreyImage {
        let rect = Rect {
            x0: 0,
            y0: 0,
            x1: w as i32,
            y1: h as i32,
        };
        GreyImage::new(w, h, rect, data).expect("a whole frame")
    }

    /// The maps as eq. (1) reads, one pixel at a time (the Gaussian's taps summed per pixel,
    /// the derivatives read from the smoothed image by coordinates): the row-wise passes
    /// must give the same numbers to the bit.
    #[test]
    fn row_wise_maps_equal_the_pixel_by_pixel_definition() {
        let (w, h) = (53u32, 41u32);
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let data: Vec<f32> = (0..w * h)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 40) as f32 / (1u64 << 24) as f32
            })
            .collect();
        let image = whole_frame(w, h, data.clone());
        let want = Rect {
            x0: 3,
            y0: 6,
            x1: 47,
            y1: 38,
        };
        let maps = CornerMaps::compute(&image, &want).expect("maps");
        let kernel = gaussian_kernel(SMOOTHING_SIGMA);
        let r = (kernel.len() / 2) as i32;
        let pixel = |x: i32, y: i32| data[(y * w as i32 + x) as usize];
        let horizontal = |x: i32, y: i32| -> f32 {
            let mut acc = 0.0;
            for (k, wk) in kernel.iter().enumerate() {
                acc += pixel(x - r + k as i32, y) * wk;
            }
            acc
        };
        let smooth = |x: i32, y: i32| -> f32 {
            let mut acc = 0.0;
            for (k, wk) in kernel.iter().enumerate() {
                acc += wk * horizontal(x, y - r + k as i32);
            }
            acc
        };
        let (x0, y0) = (maps.rect.x0, maps.rect.y0);
        let s = |i: usize, j: usize| smooth(x0 - 2 + i as i32, y0 - 2 + j as i32);
        let mw = maps.rect.width();
        assert!(mw > 30 && maps.rect.height() > 20, "{:?}", maps.rect);
        for j in 0..maps.rect.height() {
            for i in 0..mw {
                let (dx, dy, c) = likelihood_at(&s, i + 2, j + 2, SMOOTHING_SIGMA);
                let k = j * mw + i;
                assert_eq!(maps.ix[k].to_bits(), dx.to_bits(), "ix at {i}, {j}");
                assert_eq!(maps.iy[k].to_bits(), dy.to_bits(), "iy at {i}, {j}");
                assert_eq!(maps.cl[k].to_bits(), c.to_bits(), "cl at {i}, {j}");
            }
        }
    }

    /// A checkerboard X-corner at (cx, cy), turned by `angle`.
    pub(crate) fn x_corner(cx: f64, cy: f64, angle: f64) -> GreyImage {
        let (w, h) = (64u32, 64u32);
        let (s, c) = angle.sin_cos();
        let mut data = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let mut acc = 0.0;
                for sy in 0..16 {
                    for sx in 0..16 {
                        let dx = x as f64 + (sx as f64 + 0.5) / 16.0 - 0.5 - cx;
                        let dy = y as f64 + (sy as f64 + 0.5) / 16.0 - 0.5 - cy;
                        let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
                        acc += if (u > 0.0) == (v > 0.0) { 0.9 } else { 0.1 };
                    }
                }
                data.push(acc as f32 / 256.0);
            }
        }
        whole_frame(w, h, data)
    }

    #[test]
    fn an_x_corner_is_the_strongest_candidate_at_any_turn() {
        for angle in [0.0, 0.3, std::f64::consts::FRAC_PI_4, 1.2] {
            let img = x_corner(31.3, 30.6, angle);
            let maps = CornerMaps::compute(&img, img.rect()).unwrap();
            let c = maps.candidates(&maps.rect);
            let best = c[0];
            assert!(
                (best.x - 31).abs() <= 1 && (best.y - 31).abs() <= 1,
                "{angle}: {best:?}"
            );
            // Contrast 0.8: far above the threshold at every turn (weakest near 17°, between
            // the two saddle filters).
            eprintln!("turn {angle}: corner likelihood {}", best.cl);
            assert!(best.cl > 2.0 * THRESHOLD, "{}", best.cl);
        }
    }

    #[test]
    fn a_straight_edge_and_a_flat_image_give_no_candidate() {
        let img = x_corner(31.0, 31.0, 0.0)
            .edited(|data| {
                for (k, v) in data.iter_mut().enumerate() {
                    *v = if k % 64 < 30 { 0.1 } else { 0.9 };
                }
            })
            .unwrap();
        let maps = CornerMaps::compute(&img, img.rect()).unwrap();
        assert!(maps.candidates(&maps.rect).is_empty());
        let img = img.filled(0.5);
        let maps = CornerMaps::compute(&img, img.rect()).unwrap();
        assert!(maps.candidates(&maps.rect).is_empty());
    }

    #[test]
    fn local_maxima_keep_the_corner_a_stronger_neighbour_takes_the_cell_of() {
        // Two X-corners 5 px apart in one 9×9 cell: the cells keep one, the maxima both.
        let (w, h) = (48u32, 48u32);
        let mut data = vec![0.0f32; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
                let checker = |cx: f64, cy: f64| ((fx - cx) * (fy - cy)).signum();
                // Corners at (20, 22) and (25, 22), contrast 0.4 and 0.3.
                let v = 0.5
                    + 0.2 * checker(20.0, 22.0) * (fx < 22.5) as i32 as f64
                    + 0.15 * checker(25.0, 22.0) * (fx >= 22.5) as i32 as f64;
                data[(y * w + x) as usize] = v as f32;
            }
        }
        let img = whole_frame(w, h, data);
        let maps = CornerMaps::compute(&img, img.rect()).unwrap();
        let near = |cands: &[Candidate], x: f64| {
            cands.iter().any(|c| {
                (c.x as f64 + 0.5 - x).abs() < 1.5 && (c.y as f64 + 0.5 - 22.0).abs() < 1.5
            })
        };
        let cells = maps.candidates(&maps.rect);
        let maxima = maps.local_maxima(&maps.rect);
        assert!(near(&maxima, 20.0) && near(&maxima, 25.0), "{maxima:?}");
        assert!(!(near(&cells, 20.0) && near(&cells, 25.0)), "{cells:?}");
        assert!(maxima.windows(2).all(|p| p[0].cl >= p[1].cl));
    }
}
