//! The endoscope's views with the tracker's overlay, and the 3-D orbit view with its drags.

use super::panels::status_panel;
use super::{KEY_SPAN, SandboxApp};
use crate::session::{Command, ORBIT_SIZE, Orbit, Snapshot};
use ctwin_twin::KeyOverMarker;
use egui::{Color32, Pos2, Rect, Sense, Stroke, StrokeKind, Vec2};

impl SandboxApp {
    pub(super) fn views(&mut self, ui: &mut egui::Ui, s: &Snapshot) {
        let avail = ui.available_size();
        let [cw, ch] = s.camera_size.map(|v| v as f32);
        let lens_w = ((avail.x - 8.0) / 2.0).max(50.0);
        let lens_h = lens_w * ch / cw;
        ui.horizontal(|ui| {
            for lens in 0..2 {
                let (rect, response) =
                    ui.allocate_exact_size(Vec2::new(lens_w, lens_h), Sense::click_and_drag());
                let texture = match (self.textures.native, s.views.as_ref()) {
                    (Some(ids), Some(v)) if v.images.is_none() => Some(ids[lens]),
                    _ if lens == 0 => self.textures.left.as_ref().map(|(_, t)| t.id()),
                    _ => self.textures.right.as_ref().map(|(_, t)| t.id()),
                };
                let painter = ui.painter_at(rect);
                painter.rect_filled(rect, 0.0, Color32::from_gray(20));
                if let Some(id) = texture {
                    painter.image(
                        id,
                        rect,
                        Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                        Color32::WHITE,
                    );
                }
                let to_screen = |p: [f64; 2]| {
                    rect.min
                        + Vec2::new(
                            p[0] as f32 / cw * rect.width(),
                            p[1] as f32 / ch * rect.height(),
                        )
                };
                tracker_overlay(&painter, s, lens, &to_screen);
                if lens == 0 {
                    self.key_drag(&response, rect, s);
                }
                response.widget_info(|| {
                    egui::WidgetInfo::labeled(
                        egui::Role::Image,
                        true,
                        if lens == 0 { "left view" } else { "right view" },
                    )
                });
            }
        });
        ui.horizontal_top(|ui| {
            let avail = ui.available_size();
            let aspect = ORBIT_SIZE[0] as f32 / ORBIT_SIZE[1] as f32;
            let h = (avail.y - 4.0).clamp(120.0, (avail.x * 0.62) / aspect);
            let (rect, response) =
                ui.allocate_exact_size(Vec2::new(h * aspect, h), Sense::click_and_drag());
            response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Image, true, "3-D view"));
            let painter = ui.painter_at(rect);
            painter.rect_filled(rect, 0.0, Color32::from_gray(30));
            if let Some((_, _, t)) = &self.textures.orbit {
                painter.image(
                    t.id(),
                    rect,
                    Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
                    Color32::WHITE,
                );
            }
            let k = rect.width() / ORBIT_SIZE[0] as f32;
            let to_screen = |p: [f64; 2]| rect.min + Vec2::new(p[0] as f32, p[1] as f32) * k;
            for frames in &s.orbit_frames {
                for (axes, width) in frames.iter().zip([3.0, 2.0, 1.0]) {
                    if let Some(a) = axes {
                        draw_axes(&painter, a, width, &to_screen);
                    }
                }
            }
            painter.text(
                rect.left_top() + Vec2::new(6.0, 4.0),
                egui::Align2::LEFT_TOP,
                "3-D view: drag the target (thick axes) or orbit; scroll to zoom\nthick target · medium true tip · thin vision",
                egui::FontId::proportional(12.0),
                Color32::WHITE,
            );
            self.orbit_input(ui, &response, s);
            ui.vertical(|ui| status_panel(ui, s));
        });
    }

    /// Frames the pointer moved over the 3-D view, in its image's pixels.
    fn orbit_px(response: &egui::Response) -> Vec2 {
        response.drag_delta() * (ORBIT_SIZE[0] as f32 / response.rect.width().max(1.0))
    }

    /// A drag that starts on the target's axes moves the target in the view's plane; any other
    /// drag turns the orbit; the wheel zooms.
    fn orbit_input(&mut self, ui: &egui::Ui, response: &egui::Response, s: &Snapshot) {
        let rect = response.rect;
        let target_px = s.orbit_frames.first().and_then(|f| f[0]).map(|a| {
            rect.min
                + Vec2::new(a[0][0] as f32, a[0][1] as f32) * (rect.width() / ORBIT_SIZE[0] as f32)
        });
        let id = response.id.with("dragging target");
        if response.drag_started() {
            let on_target = match (response.interact_pointer_pos(), target_px) {
                (Some(p), Some(t)) => p.distance(t) < 24.0,
                _ => false,
            };
            ui.ctx().data_mut(|d| d.insert_temp(id, on_target));
        }
        if response.dragged() {
            let delta = Self::orbit_px(response);
            let on_target = ui.ctx().data(|d| d.get_temp::<bool>(id)).unwrap_or(false);
            if on_target {
                if let (Some([ax, ay]), Some(arm)) = (s.orbit_drag_axes, s.arms.first()) {
                    let mut target = arm.target;
                    target.translation += ax * delta.x as f64 + ay * delta.y as f64;
                    self.target_edit = None;
                    self.engine.send(Command::Target {
                        arm: 0,
                        target: Some(target),
                    });
                }
            } else {
                self.engine.send(Command::Orbit(Orbit {
                    yaw: s.orbit.yaw - delta.x as f64 * 0.01,
                    pitch: s.orbit.pitch + delta.y as f64 * 0.01,
                    ..s.orbit
                }));
            }
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.engine.send(Command::Orbit(Orbit {
                    distance: (s.orbit.distance * (1.0 - scroll as f64 * 0.002)).clamp(0.05, 1.0),
                    ..s.orbit
                }));
            }
        }
    }

    /// Dragging in the left view moves the key sideways to where the pointer is, measured
    /// from the selected arm's marker at its depth.
    fn key_drag(&mut self, response: &egui::Response, rect: Rect, s: &Snapshot) {
        let Some(key) = s.key.filter(|k| k.arm == self.arm) else {
            return;
        };
        if !(response.dragged() || response.drag_started()) {
            return;
        }
        let Some(pointer) = response.interact_pointer_pos() else {
            return;
        };
        let Some((marker, metres_per_px)) = s.arms[key.arm].marker_in_left else {
            return;
        };
        let [cw, _] = s.camera_size.map(|v| v as f32);
        let px_per_screen = cw / rect.width();
        let marker_x = rect.min.x + marker[0] as f32 / px_per_screen;
        let offset_px = ((pointer.x - marker_x) * px_per_screen) as f64;
        let offset = (offset_px * metres_per_px).clamp(-KEY_SPAN, KEY_SPAN);
        self.key_offset_mm = offset * 1e3;
        self.engine.send(Command::Key(Some(KeyOverMarker {
            arm: key.arm,
            offset,
        })));
    }
}

fn draw_axes(
    painter: &egui::Painter,
    a: &[[f64; 2]; 4],
    width: f32,
    to_screen: &dyn Fn([f64; 2]) -> Pos2,
) {
    let o = to_screen(a[0]);
    for (end, colour) in a[1..].iter().zip([
        Color32::from_rgb(230, 60, 60),
        Color32::from_rgb(60, 210, 60),
        Color32::from_rgb(70, 110, 240),
    ]) {
        painter.line_segment([o, to_screen(*end)], Stroke::new(width, colour));
    }
}

/// The tracker's reading over a lens's view: the regions it read, the points it measured,
/// the fitted marker frame re-projected, each marker's id and status.
fn tracker_overlay(
    painter: &egui::Painter,
    s: &Snapshot,
    lens: usize,
    to_screen: &dyn Fn([f64; 2]) -> Pos2,
) {
    for r in &s.regions[lens] {
        painter.rect_stroke(
            Rect::from_min_max(to_screen([r[0], r[1]]), to_screen([r[2], r[3]])),
            0.0,
            Stroke::new(1.0, Color32::from_rgb(90, 160, 255)),
            StrokeKind::Inside,
        );
    }
    for (k, m) in s.markers.iter().enumerate() {
        for p in &m.points[lens] {
            painter.circle_filled(to_screen(*p), 2.0, Color32::from_rgb(255, 220, 0));
        }
        if let Some(a) = &m.axes[lens] {
            draw_axes(painter, a, 2.0, to_screen);
        }
        let status = match (&m.loss, m.status) {
            (Some(l), _) => format!("marker {}: {:?}", m.id, l),
            (None, st) => format!("marker {}: {:?}", m.id, st),
        };
        let at = m.axes[lens].map_or(
            painter.clip_rect().left_top() + Vec2::new(6.0, 6.0 + 16.0 * k as f32),
            |a| to_screen(a[0]) + Vec2::new(10.0, -22.0),
        );
        painter.text(
            at,
            egui::Align2::LEFT_TOP,
            status,
            egui::FontId::proportional(13.0),
            Color32::WHITE,
        );
    }
    if s.dropout_left {
        painter.text(
            painter.clip_rect().center(),
            egui::Align2::CENTER_CENTER,
            "vision dropout",
            egui::FontId::proportional(18.0),
            Color32::from_rgb(255, 120, 80),
        );
    }
}
