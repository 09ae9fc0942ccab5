//! A renderer kept for the rig and settings it was asked for, its settings changed in place
//! when they change, and made again (on the same device) only for another rig or sampling:
//! what a worker that draws views on a device of its own needs (the recording's whole views,
//! the sandbox's views), written once.

use super::StereoRenderer;
use crate::{GpuContext, RenderError, RenderSettings};
use ctwin_geometry::camera::StereoRig;

/// A renderer for the last rig and settings asked for, on a device opened once.
#[derive(Default)]
pub struct RemadeRenderer {
    gpu: Option<GpuContext>,
    made: Option<(StereoRig, RenderSettings, StereoRenderer)>,
}

impl RemadeRenderer {
    /// No device and no renderer yet: the first [`get`](Self::get) opens a device of its own.
    pub fn new() -> Self {
        Self::default()
    }

    /// On `gpu` (for example one a sibling `RemadeRenderer` opened).
    pub fn on(gpu: GpuContext) -> Self {
        Self {
            gpu: Some(gpu),
            made: None,
        }
    }

    /// The device, once opened.
    pub fn gpu(&self) -> Option<&GpuContext> {
        self.gpu.as_ref()
    }

    /// The renderer for `rig` and `settings`: the last one when the rig is the same (its
    /// settings changed in place when they differ, see [`StereoRenderer::set_settings`]),
    /// else a new one on this object's device (opened on the first call).
    pub fn get(
        &mut self,
        rig: &StereoRig,
        settings: RenderSettings,
    ) -> Result<&mut StereoRenderer, RenderError> {
        let kept = match &mut self.made {
            Some((r, s, renderer)) if r == rig => {
                *s == settings || {
                    let changed = renderer.set_settings(settings).is_ok();
                    if changed {
                        *s = settings;
                    }
                    changed
                }
            }
            _ => false,
        };
        if !kept {
            let gpu = match &self.gpu {
                Some(g) => g.clone(),
                None => self.gpu.insert(GpuContext::new()?).clone(),
            };
            let renderer = StereoRenderer::with_gpu(gpu, rig.clone(), settings)?;
            self.made = Some((rig.clone(), settings, renderer));
        }
        Ok(&mut self.made.as_mut().expect("made above").2)
    }
}
