//! Grey images in [0, 1], possibly a region of a larger frame (an ROI read-out), and the
//! rectangles the tracker works on.

pub use crate::rect::Rect;
use image::{DynamicImage, GrayImage, RgbImage};

/// A grey image (0 black … 1 white) covering `rect` of a full frame of `frame_width` ×
/// `frame_height` pixels. Pixel centres sit at integer full-frame coordinates.
///
/// The fields are private so that every image holds what it says: `rect` inside the frame, one
/// finite sample per pixel of `rect`. Images come from [`GreyImage::new`] (checked) or the
/// conversions below, which cannot break it.
#[derive(Clone, Debug, PartialEq)]
pub struct GreyImage {
    frame_width: u32,
    frame_height: u32,
    rect: Rect,
    data: Vec<f32>,
}

pub use crate::error::GreyImageError;

impl GreyImage {
    /// `data` (row-major samples, 0 black … 1 white) of region `rect` of a `frame_width` ×
    /// `frame_height` frame; refused unless the region lies inside the frame, the
    /// samples fill it exactly and each is finite.
    pub fn new(
        frame_width: u32,
        frame_height: u32,
        rect: Rect,
        data: Vec<f32>,
    ) -> Result<Self, GreyImageError> {
        let inside = rect.x0 >= 0
            && rect.y0 >= 0
            && rect.x1 <= frame_width as i32
            && rect.y1 <= frame_height as i32
            && rect.x1 >= rect.x0
            && rect.y1 >= rect.y0;
        if !inside {
            return Err(GreyImageError::Region {
                rect,
                frame_width,
                frame_height,
            });
        }
        if data.len() != rect.width() * rect.height() {
            return Err(GreyImageError::Samples {
                got: data.len(),
                width: rect.width(),
                height: rect.height(),
            });
        }
        if let Some(index) = data.iter().position(|v| !v.is_finite()) {
            return Err(GreyImageError::NonFinite { index });
        }
        Ok(Self {
            frame_width,
            frame_height,
            rect,
            data,
        })
    }

    /// The same region with every sample replaced by `value` (tests, blank frames).
    pub fn filled(&self, value: f32) -> Self {
        Self {
            data: vec![if value.is_finite() { value } else { 0.0 }; self.data.len()],
            ..self.clone()
        }
    }

    /// The full frame's width (px).
    pub fn frame_width(&self) -> u32 {
        self.frame_width
    }

    /// The full frame's height (px).
    pub fn frame_height(&self) -> u32 {
        self.frame_height
    }

    /// Which part of the frame the samples cover.
    pub fn rect(&self) -> &Rect {
        &self.rect
    }

    /// The samples of [`rect`](Self::rect), row-major.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The image with its samples changed in place by `edit` (a test's smear, a painted
    /// edge); refused when `edit` left a sample NaN or infinite.
    pub fn edited(mut self, edit: impl FnOnce(&mut [f32])) -> Result<Self, GreyImageError> {
        edit(&mut self.data);
        match self.data.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(GreyImageError::NonFinite { index }),
            None => Ok(self),
        }
    }

    /// A whole frame from 8-bit RGB (Rec. 601 luma of the encoded values).
    pub fn from_rgb(image: &RgbImage) -> Self {
        Self::region_from_rgb(image, image.width(), image.height(), 0, 0)
            .unwrap_or_else(|| Self::blank(image.width(), image.height()))
    }

    /// A frame of `width` × `height` holding no samples (a camera that read nothing out).
    pub fn blank(width: u32, height: u32) -> Self {
        Self {
            frame_width: width,
            frame_height: height,
            rect: Rect {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            },
            data: Vec::new(),
        }
    }

    /// A region read out at (`x`, `y`) of a `frame_width` × `frame_height` frame; `None` when
    /// the region does not lie inside the frame.
    pub fn region_from_rgb(
        image: &RgbImage,
        frame_width: u32,
        frame_height: u32,
        x: u32,
        y: u32,
    ) -> Option<Self> {
        let rect = Rect::read_out(x, y, image.width(), image.height())?;
        let data = image
            .pixels()
            .map(|p| (0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32) / 255.0)
            .collect();
        Self::new(frame_width, frame_height, rect, data).ok()
    }

    /// A whole frame from 8-bit grey.
    pub fn from_luma(image: &GrayImage) -> Self {
        Self::region_from_luma(image, image.width(), image.height(), 0, 0)
            .unwrap_or_else(|| Self::blank(image.width(), image.height()))
    }

    /// An 8-bit grey region read out at (`x`, `y`) of a `frame_width` × `frame_height` frame
    /// (a mono camera's region of interest); `None` when it does not lie inside the frame.
    pub fn region_from_luma(
        image: &GrayImage,
        frame_width: u32,
        frame_height: u32,
        x: u32,
        y: u32,
    ) -> Option<Self> {
        let rect = Rect::read_out(x, y, image.width(), image.height())?;
        let data = image.pixels().map(|p| p[0] as f32 / 255.0).collect();
        Self::new(frame_width, frame_height, rect, data).ok()
    }

    /// Any decoded image (16-bit, alpha, grey …), converted to grey.
    pub fn from_dynamic(image: &DynamicImage) -> Self {
        Self::from_rgb(&image.to_rgb8())
    }

    /// Pixel at full-frame (`x`, `y`), if held.
    #[inline]
    pub fn get(&self, x: i32, y: i32) -> Option<f32> {
        let r = &self.rect;
        (x >= r.x0 && y >= r.y0 && x < r.x1 && y < r.y1)
            .then(|| self.data[(y - r.y0) as usize * r.width() + (x - r.x0) as usize])
    }

    /// Bilinear sample at full-frame (`x`, `y`), if its four neighbours are held.
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> Option<f32> {
        let r = &self.rect;
        // Not finite, or outside every frame a tracker reads (and beyond i32): no sample.
        // Inside, `floor` by truncation (without SSE4.1 `f64::floor` is a library call, 3 %
        // of a whole-catalog search).
        if !(x.abs() < 1e9 && y.abs() < 1e9) {
            return None;
        }
        let (xi, yi) = (fast_floor(x), fast_floor(y));
        if xi < r.x0 || yi < r.y0 || xi + 1 >= r.x1 || yi + 1 >= r.y1 {
            return None;
        }
        let (fx, fy) = ((x - xi as f64) as f32, (y - yi as f64) as f32);
        let w = r.width();
        let i = (yi - r.y0) as usize * w + (xi - r.x0) as usize;
        let d = &self.data;
        let top = d[i] + fx * (d[i + 1] - d[i]);
        let bottom = d[i + w] + fx * (d[i + w + 1] - d[i + w]);
        Some(top + fy * (bottom - top))
    }
}

/// `x.floor()` as an integer for |x| < 1e9, without the library call.
#[inline]
fn fast_floor(x: f64) -> i32 {
    let t = x as i32;
    if (t as f64) > x { t - 1 } else { t }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_floor_is_floor() {
        for x in [
            -3.5,
            -3.0,
            -2.999_999,
            -0.5,
            -0.0,
            0.0,
            0.25,
            1.0,
            7.999_999_9,
            1919.5,
            -1e8 - 0.5,
        ] {
            assert_eq!(fast_floor(x), x.floor() as i32, "{x}");
        }
    }

    #[test]
    fn a_rectangle_of_extreme_corners_has_a_size_not_an_overflow() {
        let r = Rect {
            x0: i32::MIN,
            y0: 5,
            x1: i32::MAX,
            y1: -5,
        };
        assert_eq!(r.width(), u32::MAX as usize);
        assert_eq!(r.height(), 0);
        assert!(r.is_empty());
    }

    #[test]
    fn regions_keep_their_frame_coordinates() {
        let mut rgb = RgbImage::new(4, 3);
        rgb.put_pixel(1, 2, image::Rgb([255, 255, 255]));
        let g = GreyImage::region_from_rgb(&rgb, 100, 50, 10, 20).unwrap();
        assert!(
            GreyImage::region_from_rgb(&rgb, 100, 50, 97, 20).is_none(),
            "outside the frame"
        );
        let r = Rect {
            x0: 0,
            y0: 0,
            x1: 2,
            y1: 2,
        };
        assert!(GreyImage::new(10, 10, r, vec![0.5; 4]).is_ok());
        assert!(matches!(
            GreyImage::new(10, 10, r, vec![0.5; 3]),
            Err(GreyImageError::Samples { .. })
        ));
        assert!(matches!(
            GreyImage::new(10, 10, r, vec![0.5, f32::NAN, 0.5, 0.5]),
            Err(GreyImageError::NonFinite { index: 1 })
        ));
        assert!(matches!(
            GreyImage::new(1, 10, r, vec![0.5; 4]),
            Err(GreyImageError::Region { .. })
        ));
        assert_eq!(g.get(11, 22), Some(1.0));
        assert_eq!(g.get(1, 2), None);
        assert!((g.sample(11.0, 21.5).unwrap() - 0.5).abs() < 1e-6);
        assert_eq!(g.sample(13.5, 21.0), None);
        assert_eq!(g.sample(f64::NAN, 21.0), None);
        let r = Rect::square(10.0, 10.0, 4.0);
        assert_eq!((r.width(), r.height()), (4, 4));
        assert!(
            r.intersect(&Rect {
                x0: 20,
                y0: 0,
                x1: 30,
                y1: 5
            })
            .is_empty()
        );
    }
}
