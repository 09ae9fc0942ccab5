//! `ctwin render`: one stereo frame of a scene file, with its ground truth.

use super::json;
use clap::Args;
use ctwin_render::{LensTruth, PointTruth, StereoRenderer};
use ctwin_scenarios::scene_file::load_scene;
use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The scene file (TOML; see `render/scenes/example.toml`).
    #[arg(long)]
    pub scene: PathBuf,
    /// Output folder for left.png, right.png and truth.json.
    #[arg(long)]
    pub out: PathBuf,
}

fn point(p: &PointTruth) -> Value {
    json!({
        "index": p.index,
        "pixel": p.pixel,
        "in_view": p.in_view,
        "facing": p.facing,
        "unoccluded": p.unoccluded,
        "visible": p.visible(),
    })
}

fn lens(t: &LensTruth, frame: &str) -> Value {
    json!({
        "markers": t.markers.iter().map(|m| json!({
            "id": m.id,
            format!("{frame}_T_wm"): json::pose(&m.lens_t_wm),
            "corners": m.corners.iter().map(point).collect::<Vec<_>>(),
            "pattern_centres": m.pattern_centres.iter().map(point).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        format!("{frame}_T_tip"): t.tips.iter().map(json::pose).collect::<Vec<_>>(),
    })
}

/// Run `ctwin render`.
pub fn render(args: &RenderArgs) -> anyhow::Result<ExitCode> {
    let job = match load_scene(&args.scene) {
        Ok(j) => j,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    std::fs::create_dir_all(&args.out)?;
    let mut renderer = StereoRenderer::new(job.rig, job.settings)?;
    let t = std::time::Instant::now();
    let frame = renderer.render(&job.scene, &job.world_t_ll, None, job.seed, true)?;
    let elapsed = t.elapsed();
    let truth = renderer.truth(&job.scene, &job.world_t_ll);
    frame.left.save(args.out.join("left.png"))?;
    frame.right.save(args.out.join("right.png"))?;
    let out = json!({
        "scene": args.scene.display().to_string(),
        "image_size": [frame.left.width(), frame.left.height()],
        "left": lens(&truth.left, "ll"),
        "right": lens(&truth.right, "rl"),
    });
    std::fs::write(
        args.out.join("truth.json"),
        serde_json::to_string_pretty(&out)? + "\n",
    )?;
    let visible: usize = truth
        .left
        .markers
        .iter()
        .map(|m| m.corners.iter().filter(|c| c.visible()).count())
        .sum();
    println!(
        "wrote {}/left.png, right.png, truth.json ({} markers, {visible} corners visible in the left image; first frame {:.0?} incl. shader compilation)",
        args.out.display(),
        truth.left.markers.len(),
        elapsed
    );
    Ok(ExitCode::SUCCESS)
}
