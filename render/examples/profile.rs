//! Time a stereo pair under several settings (after a warm-up frame).
use ctwin_controller::Pose;
use ctwin_controller::camera::StereoRig;
use ctwin_render::scene::example_scene;
use ctwin_render::{RenderSettings, Roi, SensorSettings, StereoRenderer};

fn main() {
    let scene = example_scene(3, false);
    for (name, ss, sensor, roi) in [
        ("s1 ideal", 1, SensorSettings::ideal(), None),
        ("s1 default", 1, SensorSettings::default(), None),
        ("s2 ideal", 2, SensorSettings::ideal(), None),
        ("s2 default", 2, SensorSettings::default(), None),
        (
            "s2 roi256",
            2,
            SensorSettings::default(),
            Some(Roi {
                x: 832,
                y: 412,
                width: 256,
                height: 256,
            }),
        ),
    ] {
        let settings = RenderSettings {
            supersampling: ss,
            sensor,
            ..RenderSettings::default()
        };
        let mut r = StereoRenderer::new(StereoRig::default_endoscope(), settings).unwrap();
        r.render(&scene, &Pose::identity(), roi, 0, false).unwrap();
        let t = std::time::Instant::now();
        for k in 0..3 {
            r.render(&scene, &Pose::identity(), roi, k, false).unwrap();
        }
        eprintln!(
            "{name}: {:.1} ms per pair",
            t.elapsed().as_secs_f64() * 1e3 / 3.0
        );
    }
}
