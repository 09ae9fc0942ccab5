//! The endoscope's whole views (every few frames, the tracker's regions pasted in) and the
//! 3-D view from the free orbit camera.

use super::snapshot::{ArmView, StereoView, axes_in, mean_into, paste_region};
use super::view_worker::OrbitRequest;
use super::{ORBIT_SIZE, Session, VIEW_SCALE};
use ctwin_geometry::Pose;
use ctwin_geometry::camera::{CameraModel, Distortion, Intrinsics, StereoRig};
use ctwin_render::{RenderSettings, StereoRenderer};
use ctwin_twin::GroundTruth;
use nalgebra::Vector3;
use std::sync::Arc;

/// The 3-D view's renderer: no supersampling, no MSAA, an ideal sensor.
fn orbit_settings() -> RenderSettings {
    RenderSettings {
        supersampling: 1,
        msaa_samples: 1,
        sensor: ctwin_render::SensorSettings::ideal(),
        ..RenderSettings::default()
    }
}

/// Textures on the window's device that the whole views are drawn into, so that they reach
/// the screen without a copy through the CPU (`Rgba8Unorm`, the size of
/// [`Session::view_size`]).
pub struct NativeViews {
    /// Left and right lens.
    pub views: [wgpu::TextureView; 2],
}

impl Session {
    /// The whole views of the last frame with the tracker's regions of it pasted in (what
    /// the tracker saw, grey, in place).
    pub(super) fn render_views(&mut self) -> anyhow::Result<()> {
        let version = self.views.as_ref().map_or(0, |v| v.version + 1);
        if let Some(native) = &self.native {
            let [left, right] = &native.views;
            let drawn = self
                .runner
                .twin_mut()
                .camera_mut()
                .whole_view_into(VIEW_SCALE, [left, right])?;
            if drawn {
                self.views = Some(StereoView {
                    images: None,
                    version,
                });
            }
            return Ok(());
        }
        let rendered = self.runner.twin().camera().last_rendered().cloned();
        let Some((mut left, mut right, _)) = self
            .runner
            .twin_mut()
            .camera_mut()
            .whole_view(VIEW_SCALE)?
            .map(|(l, r, rig)| (l, r, rig.clone()))
        else {
            return Ok(());
        };
        if let Some(r) = rendered {
            paste_region(&mut left, &r.left);
            paste_region(&mut right, &r.right);
        }
        self.views = Some(StereoView {
            images: Some([Arc::new(left), Arc::new(right)]),
            version,
        });
        Ok(())
    }

    /// The free camera's pose in the world and the rig it renders through.
    pub(super) fn orbit_camera(&self) -> Option<(Pose, StereoRig)> {
        let centre = self.orbit_centre;
        let o = self.orbit;
        let eye = centre
            + o.distance
                * Vector3::new(
                    o.pitch.cos() * o.yaw.cos(),
                    o.pitch.cos() * o.yaw.sin(),
                    o.pitch.sin(),
                );
        let world_t_cam = Pose::looking_at(eye, centre, -Vector3::z())?;
        let [w, h] = ORBIT_SIZE;
        let f = 0.9 * w as f64;
        let camera = CameraModel::new(
            w,
            h,
            Intrinsics {
                fx: f,
                fy: f,
                cx: w as f64 / 2.0,
                cy: h as f64 / 2.0,
                skew: 0.0,
            },
            Distortion::none(),
        )
        .ok()?;
        let rig = StereoRig::new(
            camera.clone(),
            camera,
            Pose::from_translation(Vector3::new(0.004, 0.0, 0.0)),
        )
        .ok()?;
        Some((world_t_cam, rig))
    }

    /// Pick up what the views' thread drew.
    pub(super) fn collect_drawn_views(&mut self) {
        let Some(worker) = &self.view_worker else {
            return;
        };
        let drawn = worker.take();
        if let Some((images, ms)) = drawn.endoscope {
            let version = self.views.as_ref().map_or(0, |v| v.version + 1);
            self.views = Some(StereoView {
                images: Some(images),
                version,
            });
            mean_into(&mut self.stage_ms[1], ms);
        }
        if let Some((frame, orbit, image, ms)) = drawn.orbit {
            self.orbit_view = Some((frame, orbit, image));
            mean_into(&mut self.stage_ms[2], ms);
        }
        if let Some(e) = drawn.error {
            self.message = Some(e);
        }
    }

    /// Ask the views' thread for the endoscope's views of the last frame (the tracker's
    /// regions pasted in) and the 3-D view.
    pub(super) fn request_views(&mut self) -> anyhow::Result<()> {
        let camera = self.runner.twin().camera();
        if let (Some(worker), Some(request)) =
            (&self.view_worker, camera.whole_view_request(VIEW_SCALE)?)
        {
            worker.endoscope(request, camera.last_rendered().cloned());
        }
        self.request_orbit();
        Ok(())
    }

    /// Ask the views' thread for the 3-D view from the orbit as it is now.
    pub(super) fn request_orbit(&mut self) {
        let (Some(worker), Some((world_t_cam, rig))) = (&self.view_worker, self.orbit_camera())
        else {
            return;
        };
        worker.orbit(OrbitRequest {
            scene: self.runner.twin().scene().clone(),
            world_t_cam,
            rig,
            settings: orbit_settings(),
            frame: self.runner.frame(),
            orbit: self.orbit,
        });
        self.orbit_requested = Some(self.orbit);
    }

    pub(super) fn render_orbit(&mut self) -> anyhow::Result<()> {
        let frame = self.runner.frame();
        if self
            .orbit_view
            .as_ref()
            .is_some_and(|(f, o, _)| *f == frame && *o == self.orbit)
        {
            return Ok(());
        }
        let Some((world_t_cam, rig)) = self.orbit_camera() else {
            return Ok(());
        };
        if self.orbit_renderer.is_none() {
            let gpu = self.runner.twin().camera().gpu().clone();
            self.orbit_renderer = Some(StereoRenderer::with_gpu(gpu, rig, orbit_settings())?);
        }
        let renderer = self.orbit_renderer.as_mut().expect("made above");
        let scene = self.runner.twin().scene().clone();
        let images = renderer.render(&scene, &world_t_cam, None, 0, false)?;
        self.orbit_view = Some((frame, self.orbit, Arc::new(images.left)));
        Ok(())
    }

    /// Each arm's target, true and vision frames projected into the 3-D view, and the drag
    /// axes at the first arm's target.
    #[allow(clippy::type_complexity)]
    pub(super) fn orbit_overlay(
        &self,
        arms: &[ArmView],
    ) -> (Vec<[Option<[[f64; 2]; 4]>; 3]>, Option<[Vector3<f64>; 2]>) {
        let Some((world_t_cam, rig)) = self.orbit_camera() else {
            return (Vec::new(), None);
        };
        let cam_t_world = world_t_cam.inverse();
        let spec = self.runner.spec();
        let frames = arms
            .iter()
            .zip(&spec.arms)
            .map(|(arm, a)| {
                let cam_t_tc = cam_t_world * a.params.world_t_tc;
                let project = |p: &Pose| axes_in(&rig.left, &(cam_t_tc * *p), 0.008);
                [
                    project(&arm.target),
                    project(&arm.truth),
                    arm.vision.as_ref().and_then(project),
                ]
            })
            .collect();
        let drag = arms.first().zip(spec.arms.first()).and_then(|(arm, a)| {
            let cam_t_tc = cam_t_world * a.params.world_t_tc;
            let depth = (cam_t_tc * arm.target).translation.z;
            (depth > 1e-3).then(|| {
                let tc_r_cam = cam_t_tc.rotation.inverse();
                let per_px = depth / rig.left.intrinsics.fx;
                [
                    tc_r_cam * Vector3::x() * per_px,
                    tc_r_cam * Vector3::y() * per_px,
                ]
            })
        });
        (frames, drag)
    }
}
