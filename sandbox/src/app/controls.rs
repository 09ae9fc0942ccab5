//! The controls panel: loop, target, joints, load, plant, key, camera, scenario, recording.

use super::panels::{mode_text, pose_from_mm_deg, pose_mm_deg};
use super::{DROPOUT_FRAMES, KEY_SPAN, SandboxApp};
use crate::session::{Command, Snapshot};
use ctwin_controller::kinematics::Configuration;
use ctwin_twin::KeyOverMarker;

impl SandboxApp {
    pub(super) fn controls(&mut self, ui: &mut egui::Ui, s: &Snapshot) {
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
}
