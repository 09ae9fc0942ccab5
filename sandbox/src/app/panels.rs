//! The status panel and the live plots, and the texts and colours they share.

use crate::session::Snapshot;
use ctwin_controller::control::Mode;
use ctwin_geometry::Pose;
use egui::Color32;

pub(super) fn speed_text(speed: f64) -> String {
    if speed == 0.0 {
        "as fast as it goes".into()
    } else {
        format!("{speed}× real time")
    }
}

pub(super) fn mode_text(mode: Mode) -> &'static str {
    match mode {
        Mode::ClosedLoop => "closed loop",
        Mode::Predicted => "predicted",
        Mode::OpenLoop => "open loop",
    }
}

pub(super) fn mode_colour(mode: Mode) -> Color32 {
    match mode {
        Mode::ClosedLoop => Color32::from_rgb(60, 170, 90),
        Mode::Predicted => Color32::from_rgb(230, 180, 60),
        Mode::OpenLoop => Color32::from_rgb(210, 80, 70),
    }
}

/// A pose as x, y, z (mm) and roll, pitch, yaw (°): the sliders' units.
pub(super) fn pose_mm_deg(p: &Pose) -> [f64; 6] {
    let (r, pi, y) = p.rpy();
    [
        p.translation.x * 1e3,
        p.translation.y * 1e3,
        p.translation.z * 1e3,
        r.to_degrees(),
        pi.to_degrees(),
        y.to_degrees(),
    ]
}

pub(super) fn pose_from_mm_deg(v: &[f64; 6]) -> Pose {
    Pose::from_rpy(
        v[3].to_radians(),
        v[4].to_radians(),
        v[5].to_radians(),
        nalgebra::Vector3::new(v[0], v[1], v[2]) * 1e-3,
    )
}

/// Each arm's mode and errors, and what the tracker made of its marker in the last frame.
pub(super) fn status_panel(ui: &mut egui::Ui, s: &Snapshot) {
    for arm in &s.arms {
        ui.colored_label(
            mode_colour(arm.mode),
            format!("{}: {} · {}", arm.name, mode_text(arm.mode), arm.law),
        );
        ui.label(format!(
            "  ε_P {:.2} mm · ε_R {:.2}° · load {:.0} g",
            arm.error.0 * 1e3,
            arm.error.1.to_degrees(),
            arm.load_g
        ));
        if let (Some(v), truth) = (&arm.vision, &arm.truth) {
            let (p, r) = ctwin_scenarios::stats::pose_gap(v, truth);
            ui.label(format!(
                "  vision error {:.3} mm · {:.2}°",
                p * 1e3,
                r.to_degrees()
            ));
        }
        match s.markers.iter().find(|m| m.id == arm.marker_id) {
            Some(m) => {
                ui.label(format!(
                    "  marker {}: {:?}{}",
                    m.id,
                    m.status,
                    m.loss.map_or(String::new(), |l| format!(" ({l:?})"))
                ));
                ui.label(format!(
                    "  points {} + {} · RMS {:.2} / {:.2} px",
                    m.points[0].len(),
                    m.points[1].len(),
                    m.rms_px[0],
                    m.rms_px[1]
                ));
            }
            None => {
                ui.label(format!("  marker {}: no frame", arm.marker_id));
            }
        }
        let predicted = s.history[s.arms.iter().position(|a| a.name == arm.name).unwrap_or(0)]
            .iter()
            .filter(|p| p.mode == Mode::Predicted)
            .count();
        ui.label(format!("  predicted frames (last minute): {predicted}"));
        ui.add_space(6.0);
    }
    if s.dropout_left {
        ui.colored_label(
            Color32::from_rgb(255, 120, 80),
            "vision dropout: frames lost",
        );
    }
    if let Some(k) = &s.key {
        ui.label(format!(
            "hex key over {} at {:+.1} mm",
            s.arms[k.arm].name,
            k.offset * 1e3
        ));
    }
    ui.label(if s.mismatch {
        "plant mismatch on"
    } else {
        "plant mismatch off (ideal plant)"
    });
}

/// ε_P and the vision error (mm), ε_R (°), with the mode as a band under them.
pub(super) fn plots(ui: &mut egui::Ui, s: &Snapshot) {
    use egui_plot::{Legend, Line, Plot, PlotPoints, Span};
    let link = egui::Id::unique("sandbox plots");
    let height = (ui.available_height() - 8.0).max(60.0);
    let width = (ui.available_width() / 2.0 - 8.0).max(100.0);
    ui.horizontal(|ui| {
        for (title, unit) in [("position", "mm"), ("orientation", "°")] {
            ui.vertical(|ui| {
                ui.set_width(width);
                Plot::new(title)
                    .height(height)
                    .legend(Legend::default())
                    .link_axis(link, [true, false])
                    .x_axis_label("t (s)")
                    .y_axis_label(format!("{title} ({unit})"))
                    .include_y(0.0)
                    .show(ui, |plot| {
                        for (k, history) in s.history.iter().enumerate() {
                            let name = &s.arms[k].name;
                            let series: Vec<[f64; 2]> = history
                                .iter()
                                .map(|p| {
                                    [
                                        p.time,
                                        if unit == "mm" {
                                            p.position_mm
                                        } else {
                                            p.orientation_deg
                                        },
                                    ]
                                })
                                .collect();
                            let label = if unit == "mm" { "ε_P" } else { "ε_R" };
                            plot.line(Line::new(
                                format!("{name} {label}"),
                                PlotPoints::from(series),
                            ));
                            if unit == "mm" {
                                let vision: Vec<[f64; 2]> = history
                                    .iter()
                                    .filter_map(|p| p.vision_mm.map(|v| [p.time, v]))
                                    .collect();
                                plot.line(Line::new(
                                    format!("{name} vision"),
                                    PlotPoints::from(vision),
                                ));
                            }
                            // The mode timeline: a band per stretch outside closed loop.
                            let mut start: Option<(f64, Mode)> = None;
                            for p in
                                history
                                    .iter()
                                    .chain(std::iter::once(&crate::session::PlotSample {
                                        time: f64::INFINITY,
                                        position_mm: 0.0,
                                        orientation_deg: 0.0,
                                        vision_mm: None,
                                        mode: Mode::ClosedLoop,
                                    }))
                            {
                                match start {
                                    Some((t0, m)) if m != p.mode => {
                                        let end = if p.time.is_finite() { p.time } else { s.time };
                                        plot.span(
                                            Span::new(mode_text(m), t0..=end)
                                                .fill(mode_colour(m).gamma_multiply(0.25)),
                                        );
                                        start = (p.mode != Mode::ClosedLoop)
                                            .then_some((p.time, p.mode));
                                    }
                                    None if p.mode != Mode::ClosedLoop => {
                                        start = Some((p.time, p.mode))
                                    }
                                    _ => {}
                                }
                            }
                        }
                    });
            });
        }
    });
}
