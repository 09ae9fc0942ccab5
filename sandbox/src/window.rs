//! The sandbox's native window (eframe over wgpu): the session, its engine thread and the app,
//! with the endoscope's views drawn into the window's own textures on a GPU adapter.

use crate::session::NativeViews;
use crate::{Engine, SandboxApp, ScreenshotPlan, Session};
use std::path::Path;
use std::sync::{Arc, Mutex};

/// How a window ended.
#[derive(Debug, Default)]
pub struct WindowEnd {
    /// The scenario's session could not be opened in the window: why.
    pub open_failed: Option<String>,
    /// The window toolkit failed: its message.
    pub window_error: Option<String>,
    /// How a screenshot plan ended (`None`: the window was closed before it did).
    pub exit: Option<Result<(), String>>,
    /// The loop's figures when the plan ended (frames, frame rate, stage times).
    pub figures: Option<String>,
}

/// Open the window onto `scenario` at `size` (px), run it until it is closed or `plan`'s
/// screenshot is taken.
pub fn run_window(scenario: &Path, size: [f32; 2], plan: Option<ScreenshotPlan>) -> WindowEnd {
    let exit: Arc<Mutex<Option<Result<(), String>>>> = Arc::new(Mutex::new(None));
    let failed: Arc<Mutex<Option<String>>> = Arc::new(Mutex::new(None));
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("ctwin sandbox")
            .with_inner_size(size),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let scenario = scenario.to_path_buf();
    let figures: Arc<Mutex<Option<String>>> = Arc::new(Mutex::new(None));
    let (exit_app, failed_app, figures_app) =
        (Arc::clone(&exit), Arc::clone(&failed), Arc::clone(&figures));
    let result = eframe::run_native(
        "ctwin sandbox",
        options,
        Box::new(move |cc| {
            // The twin renders on the window's own device, and the endoscope's views are
            // drawn into the window's textures, when the adapter is a GPU. On a software
            // adapter (lavapipe) one device means one queue for the twin and the window, and
            // the loop then ran at half the rate (6 against 13 frames/s on two cores): there
            // the twin opens its own device and the views come through the CPU.
            // CTWIN_SANDBOX_SHARE_GPU=1 or 0 overrides.
            let share = match std::env::var("CTWIN_SANDBOX_SHARE_GPU").as_deref() {
                Ok("1") => true,
                Ok("0") => false,
                _ => cc
                    .wgpu_render_state
                    .as_ref()
                    .is_some_and(|rs| rs.adapter.get_info().device_type != wgpu::DeviceType::Cpu),
            };
            let gpu = cc.wgpu_render_state.as_ref().filter(|_| share).map(|rs| {
                ctwin_render::GpuContext::from_device(
                    rs.device.clone(),
                    rs.queue.clone(),
                    &rs.adapter,
                )
            });
            let mut session = match Session::open(&scenario, gpu) {
                Ok(s) => s,
                Err(e) => {
                    *failed_app.lock().unwrap_or_else(|p| p.into_inner()) = Some(format!("{e:#}"));
                    return Err(e.into());
                }
            };
            // The endoscope views are drawn into textures of the window's device and shown
            // from there: no copy through the CPU.
            let native = match (
                cc.wgpu_render_state.as_ref().filter(|_| share),
                session.view_size(),
            ) {
                (Some(rs), Ok((w, h))) => {
                    let make = |label: &str| {
                        rs.device
                            .create_texture(&wgpu::TextureDescriptor {
                                label: Some(label),
                                size: wgpu::Extent3d {
                                    width: w,
                                    height: h,
                                    depth_or_array_layers: 1,
                                },
                                mip_level_count: 1,
                                sample_count: 1,
                                dimension: wgpu::TextureDimension::D2,
                                format: wgpu::TextureFormat::Rgba8Unorm,
                                usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                                    | wgpu::TextureUsages::TEXTURE_BINDING,
                                view_formats: &[],
                            })
                            .create_view(&Default::default())
                    };
                    let views = [make("left view"), make("right view")];
                    let mut renderer = rs.renderer.write();
                    let ids = [0, 1].map(|k| {
                        renderer.register_native_texture(
                            &rs.device,
                            &views[k],
                            wgpu::FilterMode::Linear,
                        )
                    });
                    session.set_native_views(NativeViews { views });
                    Some(ids)
                }
                _ => None,
            };
            let ctx = cc.egui_ctx.clone();
            let engine = Engine::threaded(session, Box::new(move || ctx.request_repaint()));
            let mut app = SandboxApp::new(engine);
            if let Some(ids) = native {
                app = app.with_native_views(ids);
            }
            if let Some(plan) = plan {
                app = app.with_screenshot(plan);
            }
            Ok(Box::new(Window {
                app,
                exit: exit_app,
                figures: figures_app,
            }))
        }),
    );
    WindowEnd {
        open_failed: failed.lock().unwrap_or_else(|p| p.into_inner()).take(),
        window_error: result.err().map(|e| e.to_string()),
        exit: exit.lock().unwrap_or_else(|p| p.into_inner()).take(),
        figures: figures.lock().unwrap_or_else(|p| p.into_inner()).take(),
    }
}

struct Window {
    app: SandboxApp,
    exit: Arc<Mutex<Option<Result<(), String>>>>,
    figures: Arc<Mutex<Option<String>>>,
}

impl eframe::App for Window {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.app.show(ui);
        if let Some(s) = self.app.snapshot() {
            let (update, interval) = self.app.ui_times_ms();
            *self.figures.lock().unwrap_or_else(|p| p.into_inner()) = Some(format!(
                "{} frames of {}: loop {:.1} frames per wall second (a frame {:.1} ms, the endoscope's views {:.1} ms and the 3-D view {:.1} ms each time they are drawn), window update {:.1} ms every {:.0} ms",
                s.frame,
                s.scenario,
                s.loop_fps,
                s.stage_ms[0],
                s.stage_ms[1],
                s.stage_ms[2],
                update,
                interval
            ));
        }
        if let Some(exit) = self.app.exit.take() {
            *self.exit.lock().unwrap_or_else(|p| p.into_inner()) = Some(exit);
        }
    }
}
