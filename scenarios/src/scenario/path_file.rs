//! An arm's `path` table: the paper's cube, a hold, or waypoints.

use super::reader::Reader;
use super::tables::*;
use super::{DEFAULT_ANGULAR_SPEED, Leg, PathKind};
use crate::units::pose_from_mm_rpy_deg;
use ctwin_geometry::toml_location::FileError;
use toml::Spanned;

impl Reader<'_> {
    /// The `path` table.
    pub(super) fn path_kind(&self, p: &PathSpec, at: &str) -> Result<PathKind, FileError> {
        let f = |name: &str| format!("{at}.{name}");
        let need = |o: &Option<Spanned<f64>>, field: &str| -> Result<f64, FileError> {
            match o {
                Some(v) => self.fields.positive(v, &f(field)),
                None => Err(self.fields.error(p.kind.span(), &f(field), "missing")),
            }
        };
        let need3 = |o: &Option<Spanned<[f64; 3]>>, field: &str| -> Result<[f64; 3], FileError> {
            match o {
                Some(v) => self.fields.finite3(v, &f(field)),
                None => Err(self.fields.error(p.kind.span(), &f(field), "missing")),
            }
        };
        Ok(match p.kind.get_ref().as_str() {
            "cube" => {
                let size = need3(&p.size_mm, "size_mm")?;
                if let Some(s) = p
                    .size_mm
                    .as_ref()
                    .filter(|_| size.iter().any(|s| *s <= 0.0))
                {
                    return Err(self.fields.error(
                        s.span(),
                        &f("size_mm"),
                        "expected three positive lengths",
                    ));
                }
                let tilt = match &p.tilt_deg {
                    Some(t) => self.fields.finite(t, &f("tilt_deg"))?.to_radians(),
                    None => std::f64::consts::FRAC_PI_4,
                };
                PathKind::Cube {
                    size: size.map(|v| v * 1e-3),
                    centre: need3(&p.centre_mm, "centre_mm")?.map(|v| v * 1e-3),
                    speed: need(&p.speed_mm_s, "speed_mm_s")? * 1e-3,
                    tilt,
                }
            }
            "hold" => PathKind::Hold {
                target: pose_from_mm_rpy_deg(
                    need3(&p.position_mm, "position_mm")?,
                    self.or3(&p.rpy_deg, &f("rpy_deg"), [0.0; 3])?,
                ),
                duration: need(&p.duration_s, "duration_s")?,
            },
            "waypoints" => self.waypoints(p, at)?,
            other => {
                return Err(self.fields.error(
                    p.kind.span(),
                    &f("kind"),
                    format!("expected \"cube\", \"hold\" or \"waypoints\", got \"{other}\""),
                ));
            }
        })
    }

    fn waypoints(&self, p: &PathSpec, at: &str) -> Result<PathKind, FileError> {
        let f = |name: &str| format!("{at}.{name}");
        let Some(list) = &p.waypoints else {
            return Err(self.fields.error(p.kind.span(), &f("waypoints"), "missing"));
        };
        if list.get_ref().len() < 2 {
            return Err(self.fields.error(
                list.span(),
                &f("waypoints"),
                format!(
                    "expected at least two waypoints, got {}",
                    list.get_ref().len()
                ),
            ));
        }
        let default_speed = match &p.speed_mm_s {
            Some(v) => Some(self.fields.positive(v, &f("speed_mm_s"))? * 1e-3),
            None => None,
        };
        let angular_speed = match &p.angular_speed_deg_s {
            Some(v) => self
                .fields
                .positive(v, &f("angular_speed_deg_s"))?
                .to_radians(),
            None => DEFAULT_ANGULAR_SPEED,
        };
        let mut poses = Vec::new();
        let mut legs = Vec::new();
        for (i, w) in list.get_ref().iter().enumerate() {
            let field = |name: &str| f(&format!("waypoints[{i}].{name}"));
            let pose = pose_from_mm_rpy_deg(
                self.fields.finite3(&w.position_mm, &field("position_mm"))?,
                self.or3(&w.rpy_deg, &field("rpy_deg"), [0.0; 3])?,
            );
            let hold = match &w.hold_s {
                Some(h) => self.fields.non_negative(h, &field("hold_s"))?,
                None => 0.0,
            };
            let speed = match (&w.speed_mm_s, default_speed) {
                (Some(v), _) => self.fields.positive(v, &field("speed_mm_s"))? * 1e-3,
                (None, Some(v)) => v,
                (None, None) if i == 0 => 0.0,
                (None, None) => {
                    return Err(self.fields.error(
                        w.position_mm.span(),
                        &field("speed_mm_s"),
                        format!("missing (and no {at}.speed_mm_s)"),
                    ));
                }
            };
            poses.push(pose);
            if i > 0 {
                legs.push(Leg {
                    target: pose,
                    speed,
                    hold,
                });
            }
        }
        Ok(PathKind::Waypoints {
            start: poses[0],
            legs,
            angular_speed,
        })
    }
}
