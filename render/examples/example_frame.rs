//! Render the example scene and write `left.png` / `right.png` to the folder given.
use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::scene::example_scene;
use ctwin_render::{RenderSettings, StereoRenderer};

fn main() {
    let out = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "/tmp".into()));
    let occluder = std::env::args().nth(2).is_some();
    let mut r =
        StereoRenderer::new(StereoRig::default_endoscope(), RenderSettings::default()).unwrap();
    let scene = example_scene(3, occluder);
    let t = std::time::Instant::now();
    let f = r.render(&scene, &Pose::identity(), None, 7, true).unwrap();
    eprintln!("rendered in {:.1?}", t.elapsed());
    f.left.save(out.join("left.png")).unwrap();
    f.right.save(out.join("right.png")).unwrap();
    let truth = r.truth(&scene, &Pose::identity());
    let visible = truth.left.markers[0]
        .corners
        .iter()
        .filter(|c| c.visible())
        .count();
    eprintln!("visible corners (left): {visible}");
}
