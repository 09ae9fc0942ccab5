//! The `occlusion` and `output` tables.

use super::reader::Reader;
use super::tables::*;
use super::{ArmScenario, OcclusionWindow, OutputOptions};
use crate::spec::{ImageEncoding, ImageOptions};
use ctwin_geometry::toml_location::FileError;
use toml::Spanned;

impl Reader<'_> {
    /// The `occlusion` table: the window a hex key hides an arm's marker.
    pub(super) fn occlusion(
        &self,
        file: &ScenarioFile,
        arms: &[ArmScenario],
    ) -> Result<Option<OcclusionWindow>, FileError> {
        let (fields, r) = (&self.fields, self);
        Ok(match &file.occlusion {
            None => None,
            Some(o) => {
                let (start, end) = r.window(&o.start_s, &o.end_s, "occlusion.end_s")?;
                let arm = match &o.arm {
                    None => 0,
                    Some(name) => arms
                        .iter()
                        .position(|a| &a.name == name.get_ref())
                        .ok_or_else(|| {
                            fields.error(
                                name.span(),
                                "occlusion.arm",
                                format!("no arm is named {:?}", name.get_ref()),
                            )
                        })?,
                };
                Some(OcclusionWindow { arm, start, end })
            }
        })
    }

    /// The `output` table: MCAP, plots, and the images a recording keeps.
    pub(super) fn output(&self, file: &ScenarioFile) -> Result<OutputOptions, FileError> {
        let fields = &self.fields;
        Ok(match &file.output {
            None => OutputOptions::default(),
            Some(o) => {
                let whole = |n: &Option<Spanned<i64>>, field: &str, default: usize| match n {
                    None => Ok(default),
                    Some(n) => usize::try_from(*n.get_ref()).map_err(|_| {
                        fields.error(
                            n.span(),
                            field,
                            format!("expected a whole number ≥ 0, got {}", n.get_ref()),
                        )
                    }),
                };
                let defaults = ImageOptions::default();
                let quality = match &o.jpeg_quality {
                    None => 85,
                    Some(q) => u8::try_from(*q.get_ref())
                        .ok()
                        .filter(|q| (1..=100).contains(q))
                        .ok_or_else(|| {
                            fields.error(
                                q.span(),
                                "output.jpeg_quality",
                                format!("expected 1 to 100, got {}", q.get_ref()),
                            )
                        })?,
                };
                let format = match &o.image_format {
                    None => ImageEncoding::Jpeg { quality },
                    Some(f) => match f.get_ref().as_str() {
                        "jpeg" => ImageEncoding::Jpeg { quality },
                        "png" => ImageEncoding::Png,
                        other => {
                            return Err(fields.error(
                                f.span(),
                                "output.image_format",
                                format!("expected \"jpeg\" or \"png\", got \"{other}\""),
                            ));
                        }
                    },
                };
                OutputOptions {
                    mcap: o.mcap,
                    plots: o.plots,
                    images: ImageOptions {
                        every: whole(&o.images_every, "output.images_every", defaults.every)?,
                        format,
                        scale: match &o.image_scale {
                            None => defaults.scale,
                            Some(v) => fields.within(v, "output.image_scale", 0.05, 1.0, "")?,
                        },
                        regions_every: whole(
                            &o.regions_every,
                            "output.regions_every",
                            defaults.regions_every,
                        )?,
                    },
                }
            }
        })
    }
}
