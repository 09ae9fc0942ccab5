//! The run's PNG plots (mm and degrees: this is an output edge): `path.png`, the target, true
//! and vision tip paths in `{tc}` in 3D, and `errors.png`, the following and vision errors
//! over time with the frames the controller ran on prediction or open loop shaded.
//!
//! Text is drawn with DejaVu Sans, embedded (its licence is beside it in `fonts/`), so the
//! plots look the same on every machine and need no system fonts.

use ctwin_controller::control::Mode;
use ctwin_scenarios::record::{ArmRecord, Sample};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

mod handoff;
pub use handoff::{read_handoff, write_handoff_plot};

/// A plot could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Drawing failed.
    #[error("drawing {file}: {message}")]
    Draw {
        /// The plot.
        file: String,
        /// What the backend said.
        message: String,
    },
    /// Writing the PNG failed.
    #[error("writing {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The error.
        source: image::ImageError,
    },
    /// There is nothing to plot.
    #[error("no samples to plot")]
    Empty,
}

const FONT: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
const WIDTH: u32 = 1200;
const HEIGHT: u32 = 900;

static REGISTER: Once = Once::new();

/// The target's colour; the true tip's (and the following error's); vision's.
const TARGET: RGBColor = RGBColor(30, 30, 30);
const TRUE: RGBColor = RGBColor(220, 50, 40);
const VISION: RGBColor = RGBColor(40, 90, 220);

/// A legend key: a short line in `colour`.
fn line_key(colour: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
}

/// A legend key: a dot in `colour`.
fn dot_key(colour: RGBColor) -> impl Fn((i32, i32)) -> Circle<(i32, i32), i32> {
    move |(x, y)| Circle::new((x + 12, y), 4, colour.filled())
}

fn register_font() {
    REGISTER.call_once(|| {
        // The embedded font is a valid TrueType file; a failure would only cost the labels.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn draw_error(file: &str) -> impl Fn(String) -> PlotError + '_ {
    move |message| PlotError::Draw {
        file: file.into(),
        message,
    }
}

/// Draw into an RGB buffer with `f`, then write it to `path` as PNG.
fn render_png(
    path: &Path,
    f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), String>,
) -> Result<(), PlotError> {
    register_font();
    let file = path.display().to_string();
    let mut buffer = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| e.to_string())
            .map_err(draw_error(&file))?;
        f(&root).map_err(draw_error(&file))?;
        root.present()
            .map_err(|e| e.to_string())
            .map_err(draw_error(&file))?;
    }
    let image = image::RgbImage::from_raw(WIDTH, HEIGHT, buffer).expect("buffer sized to fit");
    image.save(path).map_err(|source| PlotError::Write {
        path: path.to_path_buf(),
        source,
    })
}

fn mm(p: &ctwin_geometry::Pose) -> (f64, f64, f64) {
    let v = p.translation * 1e3;
    (v.x, v.y, v.z)
}

/// `[min, max]` of `values` widened by 5 % (and to at least `min_span`).
fn padded_range(values: impl Iterator<Item = f64>, min_span: f64) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let span = (hi - lo).max(min_span);
    let mid = (lo + hi) / 2.0;
    (mid - 0.55 * span)..(mid + 0.55 * span)
}

/// Write `path.png` and `errors.png` into `dir` (one pair per arm, `path-<arm>.png` and
/// `errors-<arm>.png`, for several arms); `title` heads them. Returns the files.
pub fn write_plots(dir: &Path, arms: &[ArmRecord], title: &str) -> Result<Vec<PathBuf>, PlotError> {
    if arms.is_empty() || arms.iter().any(|a| a.samples.is_empty()) {
        return Err(PlotError::Empty);
    }
    let mut written = Vec::new();
    for arm in arms {
        let samples = &arm.samples;
        // One arm: path.png and errors.png; several: path-<arm>.png and errors-<arm>.png,
        // each in its own trocar frame.
        let (suffix, title) = if arms.len() == 1 {
            (String::new(), title.to_string())
        } else {
            (
                format!("-{}", arm.name),
                format!("{title}, arm {}", arm.name),
            )
        };
        let path_png = dir.join(format!("path{suffix}.png"));
        let errors_png = dir.join(format!("errors{suffix}.png"));
        render_png(&path_png, |root| draw_path(root, samples, &title))?;
        render_png(&errors_png, |root| draw_errors(root, samples, &title))?;
        written.extend([path_png, errors_png]);
    }
    Ok(written)
}

fn draw_path(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    samples: &[Sample],
    title: &str,
) -> Result<(), String> {
    let all = || {
        samples.iter().flat_map(|s| {
            std::iter::once(s.target)
                .chain(std::iter::once(s.truth))
                .chain(s.vision)
        })
    };
    let xr = padded_range(all().map(|p| mm(&p).0), 5.0);
    let yr = padded_range(all().map(|p| mm(&p).1), 5.0);
    let zr = padded_range(all().map(|p| mm(&p).2), 5.0);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{title}: tip path in {{tc}} (mm)"),
            ("sans-serif", 28),
        )
        .margin(20)
        .build_cartesian_3d(xr, yr, zr)
        .map_err(|e| e.to_string())?;
    chart.with_projection(|mut p| {
        p.pitch = 0.35;
        p.yaw = 0.6;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart
        .configure_axes()
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(LineSeries::new(
            samples.iter().map(|s| mm(&s.target)),
            TARGET.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?
        .label("target")
        .legend(line_key(TARGET));
    chart
        .draw_series(LineSeries::new(
            samples.iter().map(|s| mm(&s.truth)),
            TRUE.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?
        .label("true tip")
        .legend(line_key(TRUE));
    // Vision only where the tracker saw the marker: points, every few frames.
    chart
        .draw_series(
            samples
                .iter()
                .step_by(4)
                .filter_map(|s| s.vision.as_ref())
                .map(|v| Circle::new(mm(v), 2, VISION.filled())),
        )
        .map_err(|e| e.to_string())?
        .label("vision (eq. 7)")
        .legend(dot_key(VISION));
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 18))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.draw(&Text::new(
        "axes: x_tc along the front edge, z_tc into the page, y_tc up the page (mm)",
        (20, HEIGHT as i32 - 30),
        ("sans-serif", 18),
    ))
    .map_err(|e| e.to_string())?;
    Ok(())
}

/// Runs of frames `(first, last)` whose mode is `mode`.
fn mode_spans(samples: &[Sample], mode: Mode) -> Vec<(f64, f64)> {
    let mut spans = Vec::new();
    let mut start = None;
    for (i, s) in samples.iter().enumerate() {
        match (s.mode == mode, start) {
            (true, None) => start = Some(i),
            (false, Some(a)) => {
                spans.push((samples[a].time, s.time));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start {
        let last = samples.last().expect("non-empty");
        spans.push((samples[a].time, last.time));
    }
    spans
}

fn draw_errors(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    samples: &[Sample],
    title: &str,
) -> Result<(), String> {
    let root = root
        .titled(
            &format!("{title}: errors over time (shaded: predicted / open loop)"),
            ("sans-serif", 26),
        )
        .map_err(|e| e.to_string())?;
    let (top, bottom) = root.split_vertically(HEIGHT as i32 / 2 - 20);
    draw_error_panel(
        &top,
        samples,
        "position error (mm)",
        &|s: &Sample| s.following_gap().0 * 1e3,
        &|s: &Sample| s.vision_gap().map(|g| g.0 * 1e3),
    )?;
    draw_error_panel(
        &bottom,
        samples,
        "orientation error (°)",
        &|s: &Sample| s.following_gap().1.to_degrees(),
        &|s: &Sample| s.vision_gap().map(|g| g.1.to_degrees()),
    )
}

fn draw_error_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    samples: &[Sample],
    label: &str,
    following: &dyn Fn(&Sample) -> f64,
    vision: &dyn Fn(&Sample) -> Option<f64>,
) -> Result<(), String> {
    let t_end = samples.last().map_or(1.0, |s| s.time).max(1e-3);
    let top = samples
        .iter()
        .map(|s| following(s).max(vision(s).unwrap_or(0.0)))
        .fold(0.0, f64::max)
        .max(0.5)
        * 1.1;
    let mut chart = time_chart(area, t_end, top, label)?;
    for (mode, colour, name) in [
        (
            Mode::Predicted,
            RGBColor(250, 200, 80),
            "predicted (eq. 10)",
        ),
        (Mode::OpenLoop, RGBColor(190, 190, 190), "open loop"),
    ] {
        let spans = mode_spans(samples, mode);
        if spans.is_empty() {
            continue;
        }
        chart
            .draw_series(
                spans
                    .into_iter()
                    .map(|(a, b)| Rectangle::new([(a, 0.0), (b, top)], colour.mix(0.45).filled())),
            )
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| {
                Rectangle::new([(x, y - 6), (x + 24, y + 6)], colour.mix(0.45).filled())
            });
    }
    chart
        .draw_series(LineSeries::new(
            samples.iter().map(|s| (s.time, following(s))),
            TRUE.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?
        .label("target − true (following)")
        .legend(line_key(TRUE));
    chart
        .draw_series(
            samples
                .iter()
                .filter_map(|s| vision(s).map(|v| Circle::new((s.time, v), 1, VISION.filled()))),
        )
        .map_err(|e| e.to_string())?
        .label("vision − true")
        .legend(dot_key(VISION));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// `suture.png`: the grasp forces and the force between the grips (top) and each arm's
/// position error, target against the true tip (bottom), over time, the suture's phases shaded
/// and named along the top.
pub fn write_suture_plot(
    dir: &Path,
    arms: &[ArmRecord],
    frames: &[ctwin_scenarios::record::SutureFrame],
    title: &str,
) -> Result<PathBuf, PlotError> {
    if frames.is_empty() || arms.iter().any(|a| a.samples.is_empty()) {
        return Err(PlotError::Empty);
    }
    let path = dir.join("suture.png");
    render_png(&path, |root| draw_suture(root, arms, frames, title))?;
    Ok(path)
}

/// The phases as (start, end, name) spans.
fn phase_spans(frames: &[ctwin_scenarios::record::SutureFrame]) -> Vec<(f64, f64, String)> {
    let mut spans: Vec<(f64, f64, String)> = Vec::new();
    for f in frames {
        let name = format!("{:?}", f.phase);
        match spans.last_mut() {
            Some(last) if last.2 == name => last.1 = f.time,
            _ => spans.push((f.time, f.time, name)),
        }
    }
    spans
}

/// A chart of time (`0..t_end`) against `0..top` on `area`, its mesh drawn.
fn time_chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    t_end: f64,
    top: f64,
    y_desc: &str,
) -> Result<ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String>
{
    let mut chart = ChartBuilder::on(area)
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, 0.0..top)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_desc)
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(chart)
}

/// A chart over `0..t_end` × `0..top` on `area` with the phases shaded in turn.
fn phase_chart<'a, 'b>(
    area: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    t_end: f64,
    top: f64,
    y_desc: &str,
    spans: &[(f64, f64, String)],
) -> Result<ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String>
{
    let mut chart = time_chart(area, t_end, top, y_desc)?;
    chart
        .draw_series(spans.iter().enumerate().map(|(i, (a, b, _))| {
            let shade = if i.is_multiple_of(2) {
                RGBColor(235, 235, 245)
            } else {
                RGBColor(250, 245, 225)
            };
            Rectangle::new([(*a, 0.0), (*b, top)], shade.filled())
        }))
        .map_err(|e| e.to_string())?;
    Ok(chart)
}

/// The series' legend in the upper right corner.
fn legend_box<'a, 'b: 'a>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

fn draw_suture(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    arms: &[ArmRecord],
    frames: &[ctwin_scenarios::record::SutureFrame],
    title: &str,
) -> Result<(), String> {
    let root = root
        .titled(
            &format!("{title}: forces and errors by phase"),
            ("sans-serif", 26),
        )
        .map_err(|e| e.to_string())?;
    let (top, bottom) = root.split_vertically(HEIGHT as i32 / 2 - 20);
    let t_end = frames.last().map_or(1.0, |f| f.time).max(1e-3);
    let spans = phase_spans(frames);
    // Forces.
    let f_top = frames
        .iter()
        .flat_map(|f| {
            [
                f.grasp_force[0],
                f.grasp_force[1],
                f.handoff_force.unwrap_or(0.0),
            ]
        })
        .fold(0.0, f64::max)
        .max(0.05)
        * 1.25;
    let mut chart = phase_chart(&top, t_end, f_top, "force (N)", &spans)?;
    chart
        .draw_series(spans.iter().enumerate().map(|(i, (a, _, name))| {
            let y = f_top * if i.is_multiple_of(2) { 0.97 } else { 0.9 };
            Text::new(name.clone(), (*a, y), ("sans-serif", 12))
        }))
        .map_err(|e| e.to_string())?;
    for (k, colour, name) in [(0usize, TRUE, "arm 1 grasp"), (1, VISION, "arm 2 grasp")] {
        chart
            .draw_series(LineSeries::new(
                frames.iter().map(|f| (f.time, f.grasp_force[k])),
                colour.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(line_key(colour));
    }
    chart
        .draw_series(frames.iter().filter_map(|f| {
            f.handoff_force
                .map(|h| Circle::new((f.time, h), 2, TARGET.filled()))
        }))
        .map_err(|e| e.to_string())?
        .label("between the grips (both hold)")
        .legend(|(x, y)| Circle::new((x + 12, y), 3, TARGET.filled()));
    legend_box(&mut chart)?;
    // Errors.
    let e_top = arms
        .iter()
        .flat_map(|a| a.samples.iter().map(|s| s.following_gap().0 * 1e3))
        .fold(0.0, f64::max)
        .max(0.5)
        * 1.1;
    let mut chart = phase_chart(
        &bottom,
        t_end,
        e_top,
        "position error, target − true (mm)",
        &spans,
    )?;
    for (arm, colour) in arms.iter().zip([TRUE, VISION]) {
        chart
            .draw_series(LineSeries::new(
                arm.samples
                    .iter()
                    .map(|s| (s.time, s.following_gap().0 * 1e3)),
                colour.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(format!("arm {}", arm.name))
            .legend(line_key(colour));
    }
    legend_box(&mut chart)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctwin_geometry::Pose;
    use nalgebra::Vector3;

    fn sample(k: usize) -> Sample {
        let t = k as f64 / 60.0;
        let target = Pose::from_translation(Vector3::new(0.02 + 0.01 * t, 0.0, 0.1));
        Sample {
            time: t,
            target,
            truth: Pose::from_translation(target.translation + Vector3::new(0.0, 0.001, 0.0)),
            vision: (k % 50 > 10).then_some(target),
            loss: (k % 50 <= 10).then_some(ctwin_tracker::LossReason::FirstCornerNotFound),
            truth_at_frame: None,
            mode: if k % 50 > 10 {
                Mode::ClosedLoop
            } else {
                Mode::Predicted
            },
            pixels: 0,
            configuration: ctwin_controller::kinematics::Configuration::default_start(),
            rate: [0.0; 6],
        }
    }

    #[test]
    fn mode_spans_cover_the_runs_of_a_mode() {
        let s: Vec<Sample> = (0..120).map(sample).collect();
        let spans = mode_spans(&s, Mode::Predicted);
        // Frames 0–10, 50–60 and 100–110 are predicted.
        assert_eq!(spans.len(), 3);
        assert_eq!(spans[0], (0.0, 11.0 / 60.0));
        assert_eq!(spans[1], (50.0 / 60.0, 61.0 / 60.0));
        assert!(mode_spans(&s, Mode::OpenLoop).is_empty());
    }

    #[test]
    fn plots_are_written_as_pngs_with_drawn_content() {
        let dir = std::env::temp_dir().join(format!("ctwin-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let arm = |name: &str| ArmRecord {
            name: name.into(),
            samples: (0..120).map(sample).collect(),
            events: Vec::new(),
        };
        let files = write_plots(&dir, &[arm("arm")], "test").unwrap();
        assert_eq!(files.len(), 2);
        assert!(files[0].ends_with("path.png") && files[1].ends_with("errors.png"));
        let two = write_plots(&dir, &[arm("left"), arm("right")], "test").unwrap();
        assert_eq!(two.len(), 4);
        assert!(two[2].ends_with("path-right.png"), "{two:?}");
        for f in &files {
            let img = image::open(f).unwrap().to_rgb8();
            assert_eq!(img.dimensions(), (WIDTH, HEIGHT));
            // Not blank: red (the true/following line) and the blue vision marks are drawn.
            let red = img
                .pixels()
                .filter(|p| p[0] > 180 && p[1] < 90 && p[2] < 90)
                .count();
            let blue = img
                .pixels()
                .filter(|p| p[2] > 180 && p[0] < 90 && p[1] < 130)
                .count();
            assert!(
                red > 100 && blue > 20,
                "{}: red {red}, blue {blue}",
                f.display()
            );
        }
        assert!(matches!(write_plots(&dir, &[], "x"), Err(PlotError::Empty)));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
