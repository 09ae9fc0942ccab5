//! A suture suite's `suture.png`: the force between the grips over the hand-over, every run
//! of the suite on one chart (time from the instant both jaws hold the needle), so that the
//! switch's effect and the dwell's are seen side by side.

use super::{PlotError, legend_box, line_key, render_png};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One run's hand-over: its name and (time since both held, force between the grips).
pub struct Handoff {
    /// The run's name.
    pub name: String,
    /// Whether arm 2 was switched to open loop while both held.
    pub switched: bool,
    /// (s since both held, N).
    pub force: Vec<(f64, f64)>,
}

/// The hand-over of a run from its `suture.csv` (`time_s`, …, `handoff_force_n`): the frames
/// both jaws held the needle, timed from the first.
pub fn read_handoff(csv: &Path, name: &str, switched: bool) -> anyhow::Result<Handoff> {
    let text = std::fs::read_to_string(csv)?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| anyhow::anyhow!("{}: no column {name}", csv.display()))
    };
    let (t, f) = (column("time_s")?, column("handoff_force_n")?);
    let mut force = Vec::new();
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        let (Some(time), Some(value)) = (cells.get(t), cells.get(f)) else {
            continue;
        };
        if value.is_empty() {
            continue;
        }
        force.push((time.parse::<f64>()?, value.parse::<f64>()?));
    }
    let start = force.first().map_or(0.0, |p| p.0);
    for p in &mut force {
        p.0 -= start;
    }
    Ok(Handoff {
        name: name.to_string(),
        switched,
        force,
    })
}

/// `dir/suture.png` of `runs`.
pub fn write_handoff_plot(dir: &Path, runs: &[Handoff], title: &str) -> Result<PathBuf, PlotError> {
    if runs.iter().all(|r| r.force.is_empty()) {
        return Err(PlotError::Empty);
    }
    let path = dir.join("suture.png");
    render_png(&path, |root| {
        let root = root
            .titled(
                &format!("{title}: force between the grips while both hold"),
                ("sans-serif", 26),
            )
            .map_err(|e| e.to_string())?;
        let t_end = runs
            .iter()
            .flat_map(|r| r.force.last().map(|p| p.0))
            .fold(0.5, f64::max);
        let top = runs
            .iter()
            .flat_map(|r| r.force.iter().map(|p| p.1))
            .fold(0.05, f64::max)
            * 1.2;
        let mut chart = ChartBuilder::on(&root)
            .margin(20)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t_end, 0.0..top)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("time since both jaws hold the needle (s)")
            .y_desc("force between the grips (N)")
            .label_style(("sans-serif", 16))
            .draw()
            .map_err(|e| e.to_string())?;
        // Switched runs in blues, the others in reds, darker for longer dwells.
        let (mut blues, mut reds) = (0u8, 0u8);
        for r in runs {
            let shade = if r.switched {
                blues += 1;
                blues
            } else {
                reds += 1;
                reds
            };
            let k = 255u8.saturating_sub(shade.saturating_mul(60));
            let colour = if r.switched {
                RGBColor(20, k / 2, 200)
            } else {
                RGBColor(210, k / 2, 20)
            };
            chart
                .draw_series(LineSeries::new(
                    r.force.iter().copied(),
                    colour.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?
                .label(format!(
                    "{} ({})",
                    r.name,
                    if r.switched { "switch" } else { "no switch" }
                ))
                .legend(line_key(colour));
        }
        legend_box(&mut chart)
    })?;
    Ok(path)
}
