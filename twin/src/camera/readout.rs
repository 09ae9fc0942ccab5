//! How the twin's camera reads out a frame: the closed loop's grey regions per lens, or the
//! colour union for recordings and views, each averaged over the instants of the exposure.

use super::{Exposure, LensPixels, RenderedRegion, TwinCamera};
use ctwin_controller::DriverError;
use ctwin_geometry::grey::GreyImage;
use ctwin_render::Roi;
use image::{DynamicImage, GrayImage, RgbImage};

/// Both lenses' grey images of a frame, and their pixels as rendered (for recordings).
pub(super) type LensFrame = (GreyImage, GreyImage, RenderedRegion);

pub(super) fn render_failed(e: ctwin_render::RenderError) -> DriverError {
    DriverError::Device(format!("renderer: {e}"))
}

fn outside(roi: &Roi) -> DriverError {
    DriverError::Device(format!("rendered region {roi:?} outside the frame"))
}

impl TwinCamera {
    /// The closed loop's path: each lens renders its own regions, grey, once per instant of
    /// the exposure, averaged (motion blur over the exposure; one instant: none).
    pub(super) fn render_grey_parts(
        &mut self,
        subs: &[Exposure],
        parts: &[Vec<Roi>; 2],
    ) -> Result<LensFrame, DriverError> {
        let area = |r: &Roi| r.width as u64 * r.height as u64;
        let drawn: u64 = parts.iter().flatten().map(area).sum();
        let (w, h) = (
            self.renderer.rig().left.width,
            self.renderer.rig().left.height,
        );
        let last = subs.last().expect("a take has an instant");
        let mut r = self
            .renderer
            .render_region_parts(
                &last.scene,
                &last.world_t_ll,
                [&parts[0], &parts[1]],
                last.seed,
            )
            .map_err(render_failed)?;
        if subs.len() > 1 {
            let mut sums: [Vec<u32>; 2] =
                [&r.left, &r.right].map(|g| g.pixels.iter().map(|&v| v as u32).collect());
            for sub in &subs[..subs.len() - 1] {
                let o = self
                    .renderer
                    .render_region_parts(
                        &sub.scene,
                        &sub.world_t_ll,
                        [&parts[0], &parts[1]],
                        last.seed,
                    )
                    .map_err(render_failed)?;
                for (sum, g) in sums.iter_mut().zip([&o.left, &o.right]) {
                    for (a, &v) in sum.iter_mut().zip(&g.pixels) {
                        *a += v as u32;
                    }
                }
            }
            let n = subs.len() as u32;
            for (sum, g) in sums.iter().zip([&mut r.left, &mut r.right]) {
                for (v, &a) in g.pixels.iter_mut().zip(sum) {
                    *v = ((a + n / 2) / n) as u8;
                }
            }
        }
        let lens = |g: ctwin_render::GreyRegion| -> Result<(GreyImage, LensPixels), DriverError> {
            let img = GrayImage::from_raw(g.roi.width, g.roi.height, g.pixels)
                .ok_or_else(|| outside(&g.roi))?;
            let grey = GreyImage::region_from_luma(&img, w, h, g.roi.x, g.roi.y)
                .ok_or_else(|| outside(&g.roi))?;
            Ok((
                grey,
                LensPixels {
                    roi: g.roi,
                    image: DynamicImage::ImageLuma8(img),
                },
            ))
        };
        let (l, lp) = lens(r.left)?;
        let (rr, rp) = lens(r.right)?;
        Ok((
            l,
            rr,
            RenderedRegion {
                left: lp,
                right: rp,
                drawn,
            },
        ))
    }

    /// With MSAA: one colour region covering both lenses' parts, turned grey.
    pub(super) fn render_colour_union(
        &mut self,
        subs: &[Exposure],
        parts: &[Vec<Roi>; 2],
    ) -> Result<LensFrame, DriverError> {
        let exposure = subs.last().expect("a take has an instant");
        let area = |r: &Roi| r.width as u64 * r.height as u64;
        let (w, h) = (
            self.renderer.rig().left.width,
            self.renderer.rig().left.height,
        );
        let roi = parts
            .iter()
            .flatten()
            .skip(1)
            .fold(parts[0][0], |u, r| u.union(r));
        let mut images = self
            .renderer
            .render(
                &exposure.scene,
                &exposure.world_t_ll,
                Some(roi),
                exposure.seed,
                false,
            )
            .map_err(render_failed)?;
        if subs.len() > 1 {
            // The exposure's other instants, averaged in colour (motion blur, as the grey
            // path does; the last instant's sensor noise seed for all).
            let mut sums: [Vec<u32>; 2] = [&images.left, &images.right]
                .map(|img| img.as_raw().iter().map(|&v| v as u32).collect());
            for sub in &subs[..subs.len() - 1] {
                let o = self
                    .renderer
                    .render(&sub.scene, &sub.world_t_ll, Some(roi), exposure.seed, false)
                    .map_err(render_failed)?;
                for (sum, img) in sums.iter_mut().zip([&o.left, &o.right]) {
                    for (a, &v) in sum.iter_mut().zip(img.as_raw()) {
                        *a += v as u32;
                    }
                }
            }
            let n = subs.len() as u32;
            for (sum, img) in sums.iter().zip([&mut images.left, &mut images.right]) {
                for (v, &a) in img.iter_mut().zip(sum) {
                    *v = ((a + n / 2) / n) as u8;
                }
            }
        }
        let grey = |img: &RgbImage| {
            GreyImage::region_from_rgb(img, w, h, roi.x, roi.y).ok_or_else(|| outside(&roi))
        };
        let (l, r) = (grey(&images.left)?, grey(&images.right)?);
        let lens = |image: RgbImage| LensPixels {
            roi,
            image: DynamicImage::ImageRgb8(image),
        };
        Ok((
            l,
            r,
            RenderedRegion {
                left: lens(images.left),
                right: lens(images.right),
                drawn: 2 * area(&roi),
            },
        ))
    }
}
