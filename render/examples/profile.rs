//! Time stereo frames under several settings (after a warm-up frame): whole pairs, a region
//! pair through the colour path, and the closed loop's grey region path, split into what the
//! scene costs and what the remap and the fixed costs do (the same region with the scene
//! emptied, and a region of 8×8 pixels).
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::scene::example_scene;
use ctwin_render::{RenderSettings, Roi, Scene, SensorSettings, StereoRenderer};

fn time(label: &str, mut f: impl FnMut(u64)) {
    f(0);
    let t = std::time::Instant::now();
    for k in 0..5 {
        f(k);
    }
    eprintln!("{label}: {:.1} ms", t.elapsed().as_secs_f64() * 1e3 / 5.0);
}

fn main() {
    let scene = example_scene(3, false);
    let empty = Scene::default();
    let pose = Pose::identity();
    let region = Roi {
        x: 832,
        y: 412,
        width: 300,
        height: 300,
    };
    let tiny = Roi {
        x: 900,
        y: 500,
        width: 8,
        height: 8,
    };
    for ss in [1, 2] {
        for (sensor_name, sensor) in [
            ("default", SensorSettings::default()),
            ("ideal", SensorSettings::ideal()),
        ] {
            let settings = RenderSettings {
                supersampling: ss,
                sensor,
                ..RenderSettings::default()
            };
            let mut r = StereoRenderer::new(StereoRig::default_endoscope(), settings).unwrap();
            let tag = format!("ss{ss} {sensor_name}");
            time(&format!("{tag}: whole 1080p pair"), |k| {
                r.render(&scene, &pose, None, k, false).unwrap();
            });
            time(&format!("{tag}: 300×300 colour region pair"), |k| {
                r.render(&scene, &pose, Some(region), k, false).unwrap();
            });
            time(&format!("{tag}: 300×300 grey regions, scene"), |k| {
                r.render_regions(&scene, &pose, [region; 2], k).unwrap();
            });
            time(&format!("{tag}: 300×300 grey regions, empty scene"), |k| {
                r.render_regions(&empty, &pose, [region; 2], k).unwrap();
            });
            time(&format!("{tag}: 8×8 grey regions"), |k| {
                r.render_regions(&scene, &pose, [tiny; 2], k).unwrap();
            });
        }
    }
}
