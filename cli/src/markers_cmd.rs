//! `ctwin markers …`: the marker design generator, textures, printable sheets.

use clap::{Args, Subcommand};
use ctwin_assets::catalog::Catalog;
use ctwin_assets::sheet::sheet_svg;
use ctwin_assets::texture::render_texture;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin markers`.
#[derive(Debug, Args)]
pub struct MarkersArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: MarkersCommand,
}

/// `ctwin markers` subcommands.
#[derive(Debug, Subcommand)]
pub enum MarkersCommand {
    /// Run the design procedure and write the catalog (the committed one is
    /// `assets/markers.json`; the output reproduces it byte for byte).
    Generate {
        /// Where to write it.
        #[arg(long, default_value = "assets/markers.json")]
        out: PathBuf,
        /// Do not write: compare with the file at --out and fail if it differs.
        #[arg(long)]
        check: bool,
    },
    /// Write a marker's unwrapped cylinder texture (PNG) and, beside it, its mapping (JSON).
    Texture {
        /// Marker id.
        #[arg(long)]
        id: u32,
        /// Resolution (px/mm); the width is rounded to whole pixels and the exact scale recorded.
        #[arg(long, default_value_t = 40.0)]
        px_per_mm: f64,
        /// Output PNG; the JSON goes to the same path with extension .json.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write a 1:1 printable SVG sheet of marker strips.
    Sheet {
        /// Marker ids, comma separated.
        #[arg(long, value_delimiter = ',', required = true, num_args = 1..)]
        ids: Vec<u32>,
        /// Output SVG.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write a picture of the 26 pattern elements (PNG).
    Elements {
        /// Output PNG.
        #[arg(long, default_value = "assets/elements.png")]
        out: PathBuf,
    },
}

fn usage(message: String) -> anyhow::Result<ExitCode> {
    eprintln!("error: {message}");
    Ok(ExitCode::from(2))
}

/// Run `ctwin markers`.
pub fn markers(args: &MarkersArgs) -> anyhow::Result<ExitCode> {
    match &args.command {
        MarkersCommand::Generate { out, check } => {
            let catalog = Catalog::generate();
            let text = catalog.to_json();
            let c = &catalog.counts;
            println!(
                "units: {} cycled, {} distinctive ({} groups of six); markers: {} (paper: 69 cycled, 166 distinctive, 1862 markers)",
                c.cycled, c.distinctive, c.groups, c.markers
            );
            if *check {
                let existing = std::fs::read_to_string(out).unwrap_or_default();
                if existing != text {
                    eprintln!(
                        "error: {} differs from the generated catalog",
                        out.display()
                    );
                    return Ok(ExitCode::from(1));
                }
                println!("{} is up to date", out.display());
            } else {
                std::fs::write(out, text)?;
                println!("wrote {}", out.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        MarkersCommand::Texture { id, px_per_mm, out } => {
            let catalog = Catalog::committed()?;
            let design = match catalog.marker(*id) {
                Ok(d) => d,
                Err(e) => return usage(e.to_string()),
            };
            let (img, map) = match render_texture(&catalog.element_set(), &design, *px_per_mm) {
                Ok(v) => v,
                Err(e) => return usage(e.to_string()),
            };
            img.save(out)?;
            let json_path = out.with_extension("json");
            std::fs::write(&json_path, serde_json::to_string_pretty(&map)? + "\n")?;
            println!(
                "wrote {} ({}×{} px, {:.4} px/mm) and {}",
                out.display(),
                map.width_px,
                map.height_px,
                map.px_per_mm,
                json_path.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        MarkersCommand::Sheet { ids, out } => {
            let catalog = Catalog::committed()?;
            let mut designs = Vec::new();
            for id in ids {
                match catalog.marker(*id) {
                    Ok(d) => designs.push(d),
                    Err(e) => return usage(e.to_string()),
                }
            }
            std::fs::write(out, sheet_svg(&catalog.element_set(), &designs))?;
            println!("wrote {} ({} strips at 1:1)", out.display(), designs.len());
            Ok(ExitCode::SUCCESS)
        }
        MarkersCommand::Elements { out } => {
            let elements = ctwin_assets::element::elements();
            let (cell, gap, per_row) = (12u32, 16u32, 13u32);
            let side = 4 * cell;
            let width = per_row * (side + gap) + gap;
            let height = 2 * (side + gap) + gap;
            let mut img = image::RgbImage::from_pixel(width, height, image::Rgb([200, 200, 200]));
            for (k, e) in elements.iter().enumerate() {
                let (gx, gy) = (k as u32 % per_row, k as u32 / per_row);
                let (x0, y0) = (gap + gx * (side + gap), gap + gy * (side + gap));
                for y in 0..side {
                    for x in 0..side {
                        let black = e.black((y / cell) as usize, (x / cell) as usize);
                        let v = if black { 0 } else { 255 };
                        img.put_pixel(x0 + x, y0 + y, image::Rgb([v, v, v]));
                    }
                }
            }
            img.save(out)?;
            println!(
                "wrote {} (elements 0–12 top row, their negatives 13–25 below)",
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}
