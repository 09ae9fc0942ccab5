//! `frames.csv`: every frame of the identity sweep, its draw and what the tracker made of it,
//! for studying a sweep beyond its bins (the deviations against the true errors, misses by
//! pose).

use super::{Draw, Outcome, Reading};
use ctwin_tracker::TrackStatus;
use serde::Serialize;

/// One frame's draw and what the tracker made of it: the rows of `frames.csv`, for studying
/// a sweep beyond its bins (the deviations against the true errors, misses by pose).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameRow {
    /// Frame index (`--only` runs it again).
    pub frame: usize,
    /// What was drawn.
    pub draw: Draw,
    /// A lens saw enough corners.
    pub in_view: bool,
    /// The drawn marker's status.
    pub status: TrackStatus,
    /// Why it was not tracked, when in view and not.
    pub loss: Option<String>,
    /// True position (mm) and orientation (deg) error, when tracked.
    pub error_mm_deg: Option<[f64; 2]>,
    /// What the tracker reported of it, when tracked.
    pub reading: Option<Reading>,
    /// Ids reported other than the drawn one.
    pub wrong: Vec<u32>,
}

/// The header of `frames.csv`.
pub const FRAMES_CSV_HEADER: &str = "frame,id,depth_mm,tilt_deg,roll_deg,noise,blur,hidden_fraction,\
in_view,status,loss,error_mm,error_deg,std_mm,std_deg,points_left,points_right,corners_left,\
corners_right,wrong";

/// Every frame as a CSV row under [`FRAMES_CSV_HEADER`]; empty fields where a value does not
/// apply (no error of an untracked frame).
pub fn frames_csv(rows: &[FrameRow]) -> String {
    let mut out = String::from(FRAMES_CSV_HEADER);
    out.push('\n');
    let opt = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v:.6}"));
    for r in rows {
        let d = &r.draw;
        let reading = r.reading.as_ref();
        let pair = |f: fn(&Reading) -> [usize; 2], l: usize| {
            reading.map_or_else(String::new, |x| f(x)[l].to_string())
        };
        let row = [
            r.frame.to_string(),
            d.id.to_string(),
            format!("{:.3}", d.depth_mm),
            format!("{:.3}", d.tilt_deg),
            format!("{:.3}", d.roll_deg),
            name_of(&d.noise),
            d.blur.to_string(),
            format!("{:.3}", d.hidden_fraction),
            r.in_view.to_string(),
            name_of(&r.status),
            r.loss.clone().unwrap_or_default(),
            opt(r.error_mm_deg.map(|e| e[0])),
            opt(r.error_mm_deg.map(|e| e[1])),
            opt(reading.map(|x| x.std_mm_deg[0])),
            opt(reading.map(|x| x.std_mm_deg[1])),
            pair(|x| x.points, 0),
            pair(|x| x.points, 1),
            pair(|x| x.corners, 0),
            pair(|x| x.corners, 1),
            r.wrong
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(" "),
        ];
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// A unit enum's serde name (`default`, `tracked`).
fn name_of(v: &impl Serialize) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// The row of one frame's outcome.
pub(super) fn frame_row(o: &Outcome) -> FrameRow {
    FrameRow {
        frame: o.frame,
        draw: o.draw,
        in_view: o.in_view,
        status: o.status,
        loss: (o.in_view && o.status != TrackStatus::Tracked).then(|| miss_reason(o)),
        error_mm_deg: o.error.map(|(mm, deg)| [mm, deg]),
        reading: o.reading,
        wrong: o.wrong.clone(),
    }
}

/// Why an in-view frame was missed: the tracker's reason, else its status.
pub(super) fn miss_reason(o: &Outcome) -> String {
    match o.loss {
        Some(r) => serde_json::to_value(r)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_else(|| format!("{r:?}")),
        None => format!("{:?}", o.status).to_lowercase(),
    }
}
