//! `ctwin sandbox`: the interactive window onto the live twin.

use crate::sandbox::session::NativeViews;
use crate::sandbox::{Engine, SandboxApp, ScreenshotPlan, Session};
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

/// Arguments of `ctwin sandbox`.
#[derive(Debug, Args)]
pub struct SandboxArgs {
    /// The scenario to open (one arm or two, the suture too).
    #[arg(long, default_value = "scenarios/scenarios/cube-120g-closed.toml")]
    pub scenario: PathBuf,
    /// Run this many frames, save a screenshot of the window here (PNG) and exit.
    #[arg(long, requires = "frames")]
    pub screenshot: Option<PathBuf>,
    /// Frames to run before the screenshot.
    #[arg(long, requires = "screenshot")]
    pub frames: Option<usize>,
    /// Window size (px), width × height.
    #[arg(long, default_value = "1400x940", value_parser = window_size)]
    pub size: [f32; 2],
}

fn window_size(text: &str) -> Result<[f32; 2], String> {
    let (w, h) = text
        .split_once('x')
        .ok_or_else(|| format!("'{text}' is not WIDTHxHEIGHT"))?;
    let parse = |v: &str| {
        v.trim()
            .parse::<f32>()
            .ok()
            .filter(|v| v.is_finite() && (200.0..=8000.0).contains(v))
            .ok_or_else(|| format!("'{v}' is not a size of 200–8000 px"))
    };
    Ok([parse(w)?, parse(h)?])
}

/// Exit code when there is no display to open the window on.
pub const EXIT_NO_DISPLAY: u8 = 2;

/// Run `ctwin sandbox`.
pub fn run(args: &SandboxArgs) -> anyhow::Result<ExitCode> {
    if std::env::var_os("DISPLAY").is_none_or(|d| d.is_empty()) {
        eprintln!(
            "error: ctwin sandbox needs an X11 display and DISPLAY is not set (headless: xvfb-run ctwin sandbox …)"
        );
        return Ok(ExitCode::from(EXIT_NO_DISPLAY));
    }
    if let Err(e) = crate::runner::scenario::load_scenario(&args.scenario) {
        eprintln!("error: {e}");
        return Ok(ExitCode::from(2));
    }
    let exit: Arc<Mutex<Option<Result<(), String>>>> = Arc::new(Mutex::new(None));
    let failed: Arc<Mutex<Option<String>>> = Arc::new(Mutex::new(None));
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("ctwin sandbox")
            .with_inner_size(args.size),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let scenario = args.scenario.clone();
    let plan = args
        .screenshot
        .clone()
        .zip(args.frames)
        .map(|(path, frames)| ScreenshotPlan::new(path, frames));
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
    if let Some(why) = failed.lock().unwrap_or_else(|p| p.into_inner()).take() {
        eprintln!("error: {why}");
        return Ok(ExitCode::from(1));
    }
    if let Err(e) = result {
        eprintln!("error: the window could not run: {e}");
        return Ok(ExitCode::from(1));
    }
    match exit.lock().unwrap_or_else(|p| p.into_inner()).take() {
        Some(Err(why)) => {
            eprintln!("error: screenshot: {why}");
            Ok(ExitCode::from(1))
        }
        Some(Ok(())) => {
            if let Some(f) = figures.lock().unwrap_or_else(|p| p.into_inner()).take() {
                println!("{f}");
            }
            if let Some(p) = &args.screenshot {
                println!("wrote {}", p.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        None if args.screenshot.is_some() => {
            eprintln!("error: the window closed before the screenshot was taken");
            Ok(ExitCode::from(1))
        }
        None => Ok(ExitCode::SUCCESS),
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
