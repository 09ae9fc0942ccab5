//! `ctwin track`: the wrist-marker tracker on one stereo pair of image files.

use clap::Args;
use ctwin_assets::catalog::Catalog;
use ctwin_geometry::camera::load_rig;
use ctwin_geometry::grey::GreyImage;
use ctwin_tracker::{TrackStatus, Tracker, TrackerConfig};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `ctwin track`.
#[derive(Debug, Args)]
pub struct TrackArgs {
    /// Left image (PNG or JPEG).
    #[arg(long)]
    pub left: PathBuf,
    /// Right image (PNG or JPEG).
    #[arg(long)]
    pub right: PathBuf,
    /// The stereo rig (TOML, e.g. `geometry/rigs/default.toml`).
    #[arg(long)]
    pub rig: PathBuf,
    /// Marker ids to look for, comma-separated (default: the catalog's default set of 15).
    #[arg(long, value_delimiter = ',')]
    pub markers: Option<Vec<u32>>,
    /// A marker catalog (JSON) instead of the committed one.
    #[arg(long)]
    pub catalog: Option<PathBuf>,
    /// Print JSON (one object with a `markers` list) instead of a table.
    #[arg(long)]
    pub json: bool,
}

fn usage(message: String) -> anyhow::Result<ExitCode> {
    eprintln!("error: {message}");
    Ok(ExitCode::from(2))
}

fn load_image(path: &Path) -> Result<GreyImage, String> {
    let img = image::ImageReader::open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .with_guessed_format()
        .map_err(|e| format!("{}: {e}", path.display()))?
        .decode()
        .map_err(|e| format!("{}: cannot decode: {e}", path.display()))?;
    Ok(GreyImage::from_dynamic(&img))
}

/// Run `ctwin track`: bad files, images of the wrong size and unknown markers are usage errors
/// (one line, exit 2); an image without markers gives every marker `lost`.
pub fn track(args: &TrackArgs) -> anyhow::Result<ExitCode> {
    let rig = match load_rig(&args.rig) {
        Ok(r) => r,
        Err(e) => return usage(e.to_string()),
    };
    let catalog = match &args.catalog {
        None => Catalog::committed()?,
        Some(p) => {
            let text = match std::fs::read_to_string(p) {
                Ok(t) => t,
                Err(e) => return usage(format!("{}: {e}", p.display())),
            };
            match Catalog::from_json(&text) {
                Ok(c) => c,
                Err(e) => return usage(format!("{}: {e}", p.display())),
            }
        }
    };
    let designs = match &args.markers {
        None => match catalog.default_set() {
            Ok(d) => d,
            Err(e) => return usage(format!("catalog: {e}")),
        },
        Some(ids) => match ids.iter().map(|&id| catalog.marker(id)).collect() {
            Ok(d) => d,
            Err(e) => return usage(format!("--markers: {e}")),
        },
    };
    let (left, right) = match (load_image(&args.left), load_image(&args.right)) {
        (Ok(l), Ok(r)) => (l, r),
        (Err(e), _) | (_, Err(e)) => return usage(e),
    };
    let mut tracker = match Tracker::new(rig, &designs, TrackerConfig::default()) {
        Ok(t) => t,
        Err(e) => return usage(e.to_string()),
    };
    let estimates = match tracker.track(&left, &right, &[]) {
        Ok(e) => e,
        Err(e) => return usage(e.to_string()),
    };
    let finite = |v: f64| if v.is_finite() { json!(v) } else { json!(null) };
    let rows: Vec<_> = estimates
        .iter()
        .map(|e| {
            let (position, rotation) = match &e.ll_t_wm {
                Some(p) => {
                    let t = p.translation * 1e3;
                    let m = p.rotation.matrix();
                    (
                        json!([t.x, t.y, t.z]),
                        json!([
                            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
                        ]),
                    )
                }
                None => (json!(null), json!(null)),
            };
            json!({
                "id": e.id,
                "status": e.status,
                "position_mm": position,
                "rotation": rotation,
                "rms_px": [finite(e.rms_px[0]), finite(e.rms_px[1])],
                "corners": e.corners,
                "points": e.points,
            })
        })
        .collect();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({ "frame": "ll_T_wm", "markers": rows }))?
        );
    } else {
        println!("id    status     x mm      y mm      z mm   rms px (l/r)  corners (l/r)");
        for e in &estimates {
            let status = match e.status {
                TrackStatus::Tracked => "tracked",
                TrackStatus::Lost => "lost",
                TrackStatus::Ambiguous => "ambiguous",
            };
            match &e.ll_t_wm {
                Some(p) => {
                    let t = p.translation * 1e3;
                    println!(
                        "{:<5} {:<9} {:8.3}  {:8.3}  {:8.3}   {:.2}/{:.2}      {}/{}",
                        e.id,
                        status,
                        t.x,
                        t.y,
                        t.z,
                        e.rms_px[0],
                        e.rms_px[1],
                        e.corners[0],
                        e.corners[1]
                    );
                }
                None => println!("{:<5} {status}", e.id),
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
