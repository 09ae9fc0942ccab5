//! The sandbox's window: controls on the left, the endoscope's views and the free 3-D view in
//! the middle, the error plots at the bottom. It only reads [`Snapshot`]s and sends
//! [`Command`]s; the same code runs in the real window and in the kittest harness.

use crate::engine::Engine;
use crate::session::{Command, Orbit, Snapshot};
use egui::Color32;
use std::path::PathBuf;
use std::time::Instant;

mod controls;
mod panels;
mod views;

use panels::{plots, speed_text};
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
    /// window's device (see [`NativeViews`](crate::session::NativeViews)).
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
