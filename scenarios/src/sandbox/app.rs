//! The sandbox's window: controls on the left, the endoscope's views and the free 3-D view in
//! the middle, the error plots at the bottom. It only reads [`Snapshot`]s and sends
//! [`Command`]s; the same code runs in the real window and in the kittest harness.

use super::engine::Engine;
use super::session::{Command, ORBIT_SIZE, Orbit, Snapshot};
use crate::twin::KeyOverMarker;
use ctwin_controller::Pose;
use ctwin_controller::control::Mode;
use ctwin_controller::kinematics::Configuration;
use egui::{Color32, Pos2, Rect, Sense, Stroke, StrokeKind, Vec2};
use std::path::PathBuf;
use std::time::Instant;

/// Frames a vision-dropout click loses.
pub const DROPOUT_FRAMES: u32 = 30;

/// Lateral span (m) the key's slider covers on either side of the marker.
pub const KEY_SPAN: f64 = 0.02;

/// What the window keeps between updates: the latest snapshot, its textures, the edits in
/// progress.
pub struct SandboxApp {
    engine: Engine,
    snapshot: Option<Snapshot>,
    textures: Textures,
    arm: usize,
    scenario_text: String,
    record_text: String,
    key_offset_mm: f64,
    /// The edits of the target (mm, °) and the joints (rad, m), per arm, while a person holds
    /// them; otherwise they follow the twin.
    target_edit: Option<(usize, [f64; 6])>,
    joints_edit: Option<(usize, [f64; 6])>,
    ui_times: UiTimes,
    screenshot: Option<ScreenshotPlan>,
    show_timings: bool,
    /// When the window should close (a screenshot taken), and with what exit code.
    pub exit: Option<Result<(), String>>,
}

#[derive(Default)]
struct Textures {
    /// The window's own textures the session draws the views into, when it does.
    native: Option<[egui::TextureId; 2]>,
    left: Option<(u64, egui::TextureHandle)>,
    right: Option<(u64, egui::TextureHandle)>,
    orbit: Option<(usize, Orbit, egui::TextureHandle)>,
}

/// Run `frames` frames, then save the window to `path` and close.
#[derive(Clone, Debug)]
pub struct ScreenshotPlan {
    /// Where the PNG goes.
    pub path: PathBuf,
    /// Frames to run first.
    pub frames: usize,
    requested: bool,
    settled: u32,
    taken: std::sync::Arc<std::sync::Mutex<Option<std::sync::Arc<egui::ColorImage>>>>,
}

impl ScreenshotPlan {
    /// The plan.
    pub fn new(path: PathBuf, frames: usize) -> Self {
        Self {
            path,
            frames,
            requested: false,
            settled: 0,
            taken: Default::default(),
        }
    }
}

/// The window's own timing: the time its update takes and the time between updates.
#[derive(Default)]
struct UiTimes {
    last: Option<Instant>,
    update_ms: f64,
    interval_ms: f64,
}

impl SandboxApp {
    /// The window over `engine`.
    pub fn new(engine: Engine) -> Self {
        Self {
            engine,
            snapshot: None,
            textures: Textures::default(),
            arm: 0,
            scenario_text: String::new(),
            record_text: "runs/sandbox.mcap".into(),
            key_offset_mm: KEY_SPAN * 1e3,
            target_edit: None,
            joints_edit: None,
            ui_times: UiTimes::default(),
            screenshot: None,
            show_timings: true,
            exit: None,
        }
    }

    /// Without the wall-clock figures in the status line (frames per second, UI time): for
    /// snapshot images that must not change from one pass to the next.
    pub fn without_timings(mut self) -> Self {
        self.show_timings = false;
        self
    }

    /// Show the endoscope views from these textures, which the session draws into on the
    /// window's device (see [`NativeViews`](super::session::NativeViews)).
    pub fn with_native_views(mut self, ids: [egui::TextureId; 2]) -> Self {
        self.textures.native = Some(ids);
        self
    }

    /// Take a screenshot once `plan.frames` frames have run (and start running).
    pub fn with_screenshot(mut self, plan: ScreenshotPlan) -> Self {
        self.engine.send(Command::Run);
        self.screenshot = Some(plan);
        self
    }

    /// The engine (its session when inline: what tests assert on).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    /// The last snapshot shown.
    pub fn snapshot(&self) -> Option<&Snapshot> {
        self.snapshot.as_ref()
    }

    /// UI update time and interval (ms), lately.
    pub fn ui_times_ms(&self) -> (f64, f64) {
        (self.ui_times.update_ms, self.ui_times.interval_ms)
    }

    /// One update of the whole window.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        let started = Instant::now();
        if let Some(last) = self.ui_times.last {
            let interval = started.duration_since(last).as_secs_f64() * 1e3;
            self.ui_times.interval_ms = 0.9 * self.ui_times.interval_ms + 0.1 * interval;
        }
        self.ui_times.last = Some(started);
        if let Some(s) = self.engine.update() {
            if self.scenario_text.is_empty() {
                self.scenario_text = s
                    .source
                    .as_ref()
                    .map_or(String::new(), |p| p.display().to_string());
            }
            self.snapshot = Some(s);
        }
        let Some(snapshot) = self.snapshot.clone() else {
            ui.label("Starting the twin…");
            ui.ctx().request_repaint();
            return;
        };
        self.arm = self.arm.min(snapshot.arms.len().saturating_sub(1));
        self.upload_textures(ui.ctx(), &snapshot);
        egui::Panel::top("toolbar").show(ui, |ui| self.toolbar(ui, &snapshot));
        egui::Panel::left("controls")
            .resizable(false)
            .exact_size(300.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui, &snapshot));
            });
        egui::Panel::bottom("plots")
            .resizable(false)
            .exact_size(220.0)
            .show(ui, |ui| plots(ui, &snapshot));
        egui::CentralPanel::default().show(ui, |ui| self.views(ui, &snapshot));
        self.screenshot_step(ui.ctx(), &snapshot);
        let took = started.elapsed().as_secs_f64() * 1e3;
        self.ui_times.update_ms = 0.9 * self.ui_times.update_ms + 0.1 * took;
        // Running on a worker, the loop wakes the window with each frame it publishes; the
        // window repaints on its own only inline, or to take a screenshot.
        let inline = self.engine.session().is_some();
        if self.screenshot.is_some() || (snapshot.running && inline) {
            ui.ctx().request_repaint();
        } else if !snapshot.running {
            ui.ctx()
                .request_repaint_after(std::time::Duration::from_millis(250));
        }
    }

    fn upload_textures(&mut self, ctx: &egui::Context, s: &Snapshot) {
        let colour = |img: &image::RgbImage| {
            egui::ColorImage::from_rgb([img.width() as usize, img.height() as usize], img.as_raw())
        };
        if let Some((v, [left, right])) =
            s.views.as_ref().and_then(|v| Some((v, v.images.as_ref()?)))
        {
            for (slot, img, name) in [
                (&mut self.textures.left, left, "left lens"),
                (&mut self.textures.right, right, "right lens"),
            ] {
                match slot {
                    Some((version, handle)) if *version != v.version => {
                        handle.set(colour(img), egui::TextureOptions::LINEAR);
                        *version = v.version;
                    }
                    Some(_) => {}
                    None => {
                        *slot = Some((
                            v.version,
                            ctx.load_texture(name, colour(img), egui::TextureOptions::LINEAR),
                        ))
                    }
                }
            }
        }
        if let Some(img) = &s.orbit_view {
            let fresh = self
                .textures
                .orbit
                .as_ref()
                .is_none_or(|(f, o, _)| *f != s.frame || *o != s.orbit);
            if fresh {
                let image = colour(img);
                match &mut self.textures.orbit {
                    Some((f, o, handle)) => {
                        handle.set(image, egui::TextureOptions::LINEAR);
                        *f = s.frame;
                        *o = s.orbit;
                    }
                    None => {
                        self.textures.orbit = Some((
                            s.frame,
                            s.orbit,
                            ctx.load_texture("3-D view", image, egui::TextureOptions::LINEAR),
                        ))
                    }
                }
            }
        }
    }

    fn toolbar(&mut self, ui: &mut egui::Ui, s: &Snapshot) {
        ui.horizontal_wrapped(|ui| {
            if s.running {
                if ui.button("Pause").clicked() {
                    self.engine.send(Command::Pause);
                }
            } else if ui.add_enabled(!s.ended, egui::Button::new("Run")).clicked() {
                self.engine.send(Command::Run);
            }
            if ui
                .add_enabled(!s.ended, egui::Button::new("Step"))
                .clicked()
            {
                self.engine.send(Command::Step);
            }
            let mut speed = s.speed;
            egui::ComboBox::from_label("Speed")
                .selected_text(speed_text(speed))
                .show_ui(ui, |ui| {
                    for v in [0.25, 0.5, 1.0, 2.0, 0.0] {
                        ui.selectable_value(&mut speed, v, speed_text(v));
                    }
                });
            if speed != s.speed {
                self.engine.send(Command::Speed(speed));
            }
            if ui.button("Reset").clicked() {
                self.engine.send(Command::Reset);
                self.target_edit = None;
                self.joints_edit = None;
            }
            ui.separator();
            ui.add(
                egui::TextEdit::singleline(&mut self.scenario_text)
                    .desired_width(260.0)
                    .hint_text("scenario file"),
            );
            if ui.button("Load scenario").clicked() {
                self.engine
                    .send(Command::Load(PathBuf::from(self.scenario_text.trim())));
                self.target_edit = None;
                self.joints_edit = None;
            }
            ui.separator();
            let mut recording = s.recording.is_some();
            if ui.checkbox(&mut recording, "Record MCAP").changed() {
                self.engine.send(Command::Record(
                    recording.then(|| PathBuf::from(self.record_text.trim())),
                ));
            }
            match &s.recording {
                Some(p) => {
                    ui.label(format!("→ {}", p.display()));
                }
                None => {
                    ui.add(
                        egui::TextEdit::singleline(&mut self.record_text)
                            .desired_width(160.0)
                            .hint_text("MCAP file"),
                    );
                }
            }
        });
        ui.horizontal_wrapped(|ui| {
            let (update, interval) = self.ui_times_ms();
            let timings = if self.show_timings {
                format!(
                    " · loop {:.1} frames/s (frame {:.0} ms, views {:.0} ms, 3-D {:.0} ms) · UI {:.1} ms (every {:.0} ms)",
                    s.loop_fps, s.stage_ms[0], s.stage_ms[1], s.stage_ms[2], update, interval
                )
            } else {
                String::new()
            };
            ui.label(format!(
                "{} · frame {} · t {:.2} s{timings}",
                s.scenario, s.frame, s.time
            ));
            if let Some(m) = &s.message {
                ui.colored_label(Color32::from_rgb(230, 180, 80), m);
            }
        });
    }

    fn controls(&mut self, ui: &mut egui::Ui, s: &Snapshot) {
        if s.arms.len() > 1 {
            ui.horizontal(|ui| {
                for (k, a) in s.arms.iter().enumerate() {
                    ui.selectable_value(&mut self.arm, k, &a.name);
                }
            });
        }
        let a = self.arm;
        let arm = &s.arms[a];
        ui.heading(format!("{} (marker {})", arm.name, arm.marker_id));
        ui.label(format!(
            "mode {} · ε_P {:.2} mm · ε_R {:.2}°",
            mode_text(arm.mode),
            arm.error.0 * 1e3,
            arm.error.1.to_degrees()
        ));
        let mut open = arm.open_loop;
        if ui.checkbox(&mut open, "Open loop").changed() {
            self.engine.send(Command::OpenLoop { arm: a, open });
        }
        ui.separator();
        ui.label("Target tc_T_tip");
        let current = pose_mm_deg(&arm.target);
        let mut edit = match self.target_edit {
            Some((k, v)) if k == a => v,
            _ => current,
        };
        let names = [
            "x (mm)",
            "y (mm)",
            "z (mm)",
            "roll (°)",
            "pitch (°)",
            "yaw (°)",
        ];
        let ranges = [
            -60.0..=60.0,
            -60.0..=60.0,
            0.0..=160.0,
            -180.0..=180.0,
            -90.0..=90.0,
            -180.0..=180.0,
        ];
        let mut changed = false;
        for ((v, name), range) in edit.iter_mut().zip(names).zip(ranges) {
            changed |= ui.add(egui::Slider::new(v, range).text(name)).changed();
        }
        if changed {
            self.target_edit = Some((a, edit));
            self.engine.send(Command::Target {
                arm: a,
                target: Some(pose_from_mm_deg(&edit)),
            });
        } else if self
            .target_edit
            .is_some_and(|(k, v)| k == a && v == current)
        {
            self.target_edit = None;
        }
        if ui
            .add_enabled(arm.manual_target, egui::Button::new("Follow the scenario"))
            .clicked()
        {
            self.target_edit = None;
            self.engine.send(Command::Target {
                arm: a,
                target: None,
            });
        }
        ui.separator();
        ui.add_enabled_ui(arm.open_loop, |ui| {
            ui.label("Joints (open loop)");
            let q = arm.joints.as_vector();
            let current = [
                q[0].to_degrees(),
                q[1] * 1e3,
                q[2].to_degrees(),
                q[3].to_degrees(),
                q[4].to_degrees(),
                q[5].to_degrees(),
            ];
            let mut edit = match self.joints_edit {
                Some((k, v)) if k == a => v,
                _ => current,
            };
            let names = ["φ (°)", "feed (mm)", "θ1 (°)", "δ1 (°)", "θ2 (°)", "δ2 (°)"];
            let ranges = [
                -180.0..=180.0,
                0.0..=100.0,
                0.0..=120.0,
                -180.0..=180.0,
                0.0..=120.0,
                -180.0..=180.0,
            ];
            let mut changed = false;
            for ((v, name), range) in edit.iter_mut().zip(names).zip(ranges) {
                changed |= ui.add(egui::Slider::new(v, range).text(name)).changed();
            }
            if changed {
                self.joints_edit = Some((a, edit));
                self.engine.send(Command::Joints {
                    arm: a,
                    joints: Configuration::new(
                        edit[0].to_radians(),
                        edit[1] * 1e-3,
                        edit[2].to_radians(),
                        edit[3].to_radians(),
                        edit[4].to_radians(),
                        edit[5].to_radians(),
                    ),
                });
            }
        });
        ui.separator();
        let mut grams = arm.load_g;
        if ui
            .add(egui::Slider::new(&mut grams, 0.0..=200.0).text("Tip load (g)"))
            .changed()
        {
            self.engine.send(Command::LoadGrams { arm: a, grams });
        }
        let mut mismatch = s.mismatch;
        if ui.checkbox(&mut mismatch, "Plant mismatch").changed() {
            self.engine.send(Command::Mismatch(mismatch));
        }
        ui.separator();
        let mut key = s.key.is_some_and(|k| k.arm == a);
        if ui.checkbox(&mut key, "Hex key over the marker").changed() {
            self.engine.send(Command::Key(key.then_some(KeyOverMarker {
                arm: a,
                offset: self.key_offset_mm * 1e-3,
            })));
        }
        if let Some(k) = s.key.filter(|k| k.arm == a) {
            self.key_offset_mm = k.offset * 1e3;
        }
        let span = KEY_SPAN * 1e3;
        if ui
            .add_enabled(
                key,
                egui::Slider::new(&mut self.key_offset_mm, -span..=span).text("key offset (mm)"),
            )
            .changed()
        {
            self.engine.send(Command::Key(Some(KeyOverMarker {
                arm: a,
                offset: self.key_offset_mm * 1e-3,
            })));
        }
        ui.label("(or drag the key in the left view)");
        if ui
            .button(format!("Vision dropout ({DROPOUT_FRAMES} frames)"))
            .clicked()
        {
            self.engine.send(Command::Dropout {
                frames: DROPOUT_FRAMES,
            });
        }
        ui.separator();
        let mut noise = s.noise * 100.0;
        if ui
            .add(egui::Slider::new(&mut noise, 0.0..=5.0).text("Read noise (% FS)"))
            .changed()
        {
            self.engine.send(Command::Noise(noise / 100.0));
        }
        let mut blur = s.blur;
        if ui
            .add(egui::Slider::new(&mut blur, 0.0..=4.0).text("Defocus blur (px)"))
            .changed()
        {
            self.engine.send(Command::Blur(blur));
        }
    }

    fn views(&mut self, ui: &mut egui::Ui, s: &Snapshot) {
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

    fn screenshot_step(&mut self, ctx: &egui::Context, s: &Snapshot) {
        let Some(plan) = &mut self.screenshot else {
            return;
        };
        let shot = plan.taken.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(image) = shot {
            let [w, h] = image.size;
            let rgba: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
            let result = image::RgbaImage::from_raw(w as u32, h as u32, rgba)
                .ok_or_else(|| "screenshot of the wrong size".to_string())
                .and_then(|img| {
                    if let Some(dir) = plan.path.parent().filter(|d| !d.as_os_str().is_empty()) {
                        std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
                    }
                    img.save(&plan.path)
                        .map_err(|e| format!("{}: {e}", plan.path.display()))
                });
            self.exit = Some(result);
            self.screenshot = None;
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        if s.frame >= plan.frames {
            if s.running {
                self.engine.send(Command::Pause);
            }
            // A few updates with the paused frame's views on screen, then the picture.
            plan.settled += 1;
            if plan.settled > 3 && !plan.requested && s.views.is_some() {
                plan.requested = true;
                let taken = std::sync::Arc::clone(&plan.taken);
                let wake = ctx.clone();
                ctx.send_viewport_cmd(egui::ViewportCommand::Screenshot(
                    egui::ScreenshotCallback::new(move |image| {
                        *taken.lock().unwrap_or_else(|p| p.into_inner()) = Some(image);
                        wake.request_repaint();
                    }),
                ));
            }
        }
    }
}

fn speed_text(speed: f64) -> String {
    if speed == 0.0 {
        "as fast as it goes".into()
    } else {
        format!("{speed}× real time")
    }
}

fn mode_text(mode: Mode) -> &'static str {
    match mode {
        Mode::ClosedLoop => "closed loop",
        Mode::Predicted => "predicted",
        Mode::OpenLoop => "open loop",
    }
}

fn mode_colour(mode: Mode) -> Color32 {
    match mode {
        Mode::ClosedLoop => Color32::from_rgb(60, 170, 90),
        Mode::Predicted => Color32::from_rgb(230, 180, 60),
        Mode::OpenLoop => Color32::from_rgb(210, 80, 70),
    }
}

/// A pose as x, y, z (mm) and roll, pitch, yaw (°): the sliders' units.
fn pose_mm_deg(p: &Pose) -> [f64; 6] {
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

fn pose_from_mm_deg(v: &[f64; 6]) -> Pose {
    Pose::from_rpy(
        v[3].to_radians(),
        v[4].to_radians(),
        v[5].to_radians(),
        nalgebra::Vector3::new(v[0], v[1], v[2]) * 1e-3,
    )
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

/// Each arm's mode and errors, and what the tracker made of its marker in the last frame.
fn status_panel(ui: &mut egui::Ui, s: &Snapshot) {
    for arm in &s.arms {
        ui.colored_label(
            mode_colour(arm.mode),
            format!("{}: {}", arm.name, mode_text(arm.mode)),
        );
        ui.label(format!(
            "  ε_P {:.2} mm · ε_R {:.2}° · load {:.0} g",
            arm.error.0 * 1e3,
            arm.error.1.to_degrees(),
            arm.load_g
        ));
        if let (Some(v), truth) = (&arm.vision, &arm.truth) {
            let (p, r) = crate::runner::pose_gap(v, truth);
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
fn plots(ui: &mut egui::Ui, s: &Snapshot) {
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
                                    .chain(std::iter::once(&super::session::PlotSample {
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
