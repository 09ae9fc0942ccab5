//! Per-lens geometry of the two render passes: the undistorted intermediate pinhole (with a
//! margin and supersampling) and the look-up table that sends every output pixel to its place
//! in it, computed with the controller's camera model (the only copy of the projection maths).

use crate::RenderError;
use ctwin_geometry::camera::CameraModel;

/// The intermediate image and the remap table of one lens.
#[derive(Clone, Debug)]
pub struct LensView {
    /// The lens.
    pub camera: CameraModel,
    /// Supersampling factor of the intermediate image.
    pub scale: u32,
    /// Intermediate width (px).
    pub width: u32,
    /// Intermediate height (px).
    pub height: u32,
    /// Intermediate focal lengths (px).
    pub fx: f64,
    /// Intermediate focal length y (px).
    pub fy: f64,
    /// Intermediate principal point, framebuffer convention (pixel centres at +0.5) (px).
    pub cx: f64,
    /// Intermediate principal point y (px).
    pub cy: f64,
    /// For each output pixel (row-major), its position in the intermediate framebuffer (px).
    pub lut: Vec<[f32; 2]>,
}

impl LensView {
    /// Build the intermediate pinhole covering every output pixel with `margin` output pixels
    /// to spare (for blur taps), at `scale` intermediate pixels per output pixel.
    pub fn new(camera: &CameraModel, scale: u32, margin: f64) -> Result<Self, RenderError> {
        if camera.intrinsics.skew != 0.0 {
            return Err(RenderError::Unsupported("cameras with skew".into()));
        }
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut normalized = Vec::with_capacity(w * h);
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for v in 0..h {
            for u in 0..w {
                let ray = camera
                    .unproject(&nalgebra::Point2::new(u as f64, v as f64))
                    .map_err(|e| {
                        RenderError::Unsupported(format!(
                            "lens model not invertible over the image: {e}"
                        ))
                    })?;
                xmin = xmin.min(ray.x);
                xmax = xmax.max(ray.x);
                ymin = ymin.min(ray.y);
                ymax = ymax.max(ray.y);
                normalized.push((ray.x, ray.y));
            }
        }
        let k = &camera.intrinsics;
        let s = scale.max(1) as f64;
        let (fx, fy) = (s * k.fx, s * k.fy);
        let pad = s * margin + 1.0;
        // Intermediate pixel (OpenCV) u_i = fx x − fx xmin + pad; framebuffer adds 0.5.
        let cx = -fx * xmin + pad + 0.5;
        let cy = -fy * ymin + pad + 0.5;
        let width = (fx * (xmax - xmin) + 2.0 * pad).ceil() as u32 + 1;
        let height = (fy * (ymax - ymin) + 2.0 * pad).ceil() as u32 + 1;
        let lut = normalized
            .iter()
            .map(|&(x, y)| [(fx * x + cx) as f32, (fy * y + cy) as f32])
            .collect();
        Ok(Self {
            camera: camera.clone(),
            scale: scale.max(1),
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            lut,
        })
    }

    /// Bounding box (x, y, w, h) in the intermediate image of the output region, grown by
    /// `grow` intermediate pixels and clamped to the image.
    pub fn source_box(&self, roi: &crate::roi::Roi, grow: f64) -> (u32, u32, u32, u32) {
        let w = self.camera.width as usize;
        let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
        for v in roi.y..roi.y + roi.height {
            for u in roi.x..roi.x + roi.width {
                let [a, b] = self.lut[v as usize * w + u as usize];
                x0 = x0.min(a);
                x1 = x1.max(a);
                y0 = y0.min(b);
                y1 = y1.max(b);
            }
        }
        let g = grow as f32;
        let clamp = |v: f32, hi: u32| v.max(0.0).min(hi as f32) as u32;
        let (bx0, by0) = (
            clamp((x0 - g).floor(), self.width),
            clamp((y0 - g).floor(), self.height),
        );
        let (bx1, by1) = (
            clamp((x1 + g).ceil(), self.width),
            clamp((y1 + g).ceil(), self.height),
        );
        (bx0, by0, (bx1 - bx0).max(1), (by1 - by0).max(1))
    }
}
