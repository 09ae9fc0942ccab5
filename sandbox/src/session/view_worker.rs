//! The endoscope's whole views and the 3-D view, drawn on a thread of their own with
//! renderers on a device of their own, so that the loop never waits for them.
//!
//! On lavapipe a pair of whole views takes ~200 ms and the 3-D view ~70 ms: drawn on the
//! loop's thread every ten frames they cost the loop a third of its rate. Here the loop hands
//! over what to draw (the frame's scene, pose and seed) and goes on; a newer request replaces
//! one not yet started (views are for looking at: the newest is the one wanted), and the
//! session picks the pictures up when they are done. Used when the loop runs behind a window
//! on a software adapter; tests (the loop inline) and a GPU adapter (the views drawn into the
//! window's textures on its own device) draw in line as before.

use super::orbit::Orbit;
use super::snapshot::paste_region;
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::{RemadeRenderer, RenderSettings, Scene};
use ctwin_twin::{RenderedRegion, WholeViewRequest};
use image::RgbImage;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Instant;

/// The 3-D view to draw.
pub(super) struct OrbitRequest {
    pub scene: Scene,
    pub world_t_cam: Pose,
    pub rig: StereoRig,
    pub settings: RenderSettings,
    pub frame: usize,
    pub orbit: Orbit,
}

/// Views drawn, waiting to be picked up.
#[derive(Default)]
pub(super) struct Drawn {
    /// Both lenses (the tracker's regions pasted in) and the wall time it took (ms).
    pub endoscope: Option<([Arc<RgbImage>; 2], f64)>,
    /// The 3-D view of frame and orbit, and its wall time (ms).
    pub orbit: Option<(usize, Orbit, Arc<RgbImage>, f64)>,
    /// What went wrong last.
    pub error: Option<String>,
}

#[derive(Default)]
struct Pending {
    endoscope: Option<(WholeViewRequest, Option<RenderedRegion>)>,
    orbit: Option<OrbitRequest>,
    stop: bool,
}

struct Shared {
    pending: Mutex<Pending>,
    wake: Condvar,
    drawn: Mutex<Drawn>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The views' thread.
pub(super) struct ViewWorker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl ViewWorker {
    pub(super) fn spawn() -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            pending: Mutex::new(Pending::default()),
            wake: Condvar::new(),
            drawn: Mutex::new(Drawn::default()),
        });
        let worker_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("ctwin-sandbox-views".into())
            .spawn(move || draw_views(&worker_shared))?;
        Ok(Self {
            shared,
            thread: Some(thread),
        })
    }

    /// Draw the endoscope's views of `request`, `rendered`'s regions pasted in.
    pub(super) fn endoscope(&self, request: WholeViewRequest, rendered: Option<RenderedRegion>) {
        lock(&self.shared.pending).endoscope = Some((request, rendered));
        self.shared.wake.notify_one();
    }

    /// Draw the 3-D view of `request`.
    pub(super) fn orbit(&self, request: OrbitRequest) {
        lock(&self.shared.pending).orbit = Some(request);
        self.shared.wake.notify_one();
    }

    /// Whether anything drawn waits to be picked up.
    pub(super) fn has_drawn(&self) -> bool {
        let d = lock(&self.shared.drawn);
        d.endoscope.is_some() || d.orbit.is_some() || d.error.is_some()
    }

    /// What was drawn since last asked.
    pub(super) fn take(&self) -> Drawn {
        std::mem::take(&mut *lock(&self.shared.drawn))
    }
}

impl Drop for ViewWorker {
    fn drop(&mut self) {
        lock(&self.shared.pending).stop = true;
        self.shared.wake.notify_one();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn draw_views(shared: &Shared) {
    // Renderers of their own, made for the rig and settings of the first request and again
    // when those change; the 3-D view's on the endoscope's device once that is open.
    let mut endoscope_renderer = RemadeRenderer::new();
    let mut orbit_renderer: Option<RemadeRenderer> = None;
    loop {
        let (endoscope, orbit) = {
            let mut p = lock(&shared.pending);
            while !p.stop && p.endoscope.is_none() && p.orbit.is_none() {
                p = shared.wake.wait(p).unwrap_or_else(|e| e.into_inner());
            }
            if p.stop {
                return;
            }
            (p.endoscope.take(), p.orbit.take())
        };
        if let Some((request, rendered)) = endoscope {
            let started = Instant::now();
            let drawn = endoscope_renderer
                .get(&request.rig, request.settings)
                .map_err(anyhow::Error::from)
                .and_then(|r| Ok(request.render(r)?));
            let mut d = lock(&shared.drawn);
            match drawn {
                Ok((mut left, mut right)) => {
                    if let Some(r) = rendered {
                        paste_region(&mut left, &r.left);
                        paste_region(&mut right, &r.right);
                    }
                    let ms = started.elapsed().as_secs_f64() * 1e3;
                    d.endoscope = Some(([Arc::new(left), Arc::new(right)], ms));
                }
                Err(e) => d.error = Some(format!("endoscope views: {e:#}")),
            }
        }
        if let Some(o) = orbit {
            let started = Instant::now();
            let renderer = orbit_renderer.get_or_insert_with(|| {
                endoscope_renderer
                    .gpu()
                    .cloned()
                    .map_or_else(RemadeRenderer::new, RemadeRenderer::on)
            });
            let drawn = renderer
                .get(&o.rig, o.settings)
                .map_err(anyhow::Error::from)
                .and_then(|r| Ok(r.render(&o.scene, &o.world_t_cam, None, 0, false)?));
            let mut d = lock(&shared.drawn);
            match drawn {
                Ok(images) => {
                    let ms = started.elapsed().as_secs_f64() * 1e3;
                    d.orbit = Some((o.frame, o.orbit, Arc::new(images.left), ms));
                }
                Err(e) => d.error = Some(format!("3-D view: {e:#}")),
            }
        }
    }
}
