//! The example scene against committed reference renders (regions around the marker), with a
//! tolerance for the small differences between drivers. On a mismatch the test writes
//! `*-actual.png` and `*-difference.png` beside the reference and names the adapter. Set
//! `CTWIN_BLESS=1` to rewrite the references (then look at them).

use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::scene::example_scene;
use ctwin_render::{RenderSettings, Roi, StereoRenderer};
use image::RgbImage;
use std::path::PathBuf;

const ROI: Roi = Roi {
    x: 760,
    y: 440,
    width: 480,
    height: 360,
};

fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference")
}

fn compare(name: &str, actual: &RgbImage, adapter: &str) {
    let path = reference_dir().join(format!("{name}.png"));
    if std::env::var("CTWIN_BLESS").is_ok() {
        std::fs::create_dir_all(reference_dir()).unwrap();
        actual.save(&path).unwrap();
        return;
    }
    let expected = image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    assert_eq!(expected.dimensions(), actual.dimensions());
    let mut total = 0u64;
    let mut large = 0usize;
    let mut diff = RgbImage::new(actual.width(), actual.height());
    for (x, y, a) in actual.enumerate_pixels() {
        let e = expected.get_pixel(x, y);
        let d: Vec<u8> = (0..3).map(|c| a.0[c].abs_diff(e.0[c])).collect();
        total += d.iter().map(|v| *v as u64).sum::<u64>();
        if d.iter().any(|v| *v > 40) {
            large += 1;
        }
        diff.put_pixel(
            x,
            y,
            image::Rgb([
                d[0].saturating_mul(4),
                d[1].saturating_mul(4),
                d[2].saturating_mul(4),
            ]),
        );
    }
    let mean = total as f64 / (3 * actual.width() * actual.height()) as f64;
    let large_fraction = large as f64 / (actual.width() * actual.height()) as f64;
    if mean > 2.0 || large_fraction > 0.005 {
        actual
            .save(reference_dir().join(format!("{name}-actual.png")))
            .unwrap();
        diff.save(reference_dir().join(format!("{name}-difference.png")))
            .unwrap();
        panic!(
            "{name} differs from its reference on {adapter}: mean {mean:.2} levels, {:.3} % of pixels off by > 40",
            large_fraction * 100.0
        );
    }
}

#[test]
fn example_scene_matches_the_reference_renders() {
    let mut renderer =
        StereoRenderer::new(StereoRig::default_endoscope(), RenderSettings::default()).unwrap();
    let adapter = renderer.adapter();
    let frame = renderer
        .render(
            &example_scene(3, false),
            &Pose::identity(),
            Some(ROI),
            7,
            false,
        )
        .unwrap();
    compare("example-left", &frame.left, &adapter);
    compare("example-right", &frame.right, &adapter);
    let occluded = renderer
        .render(
            &example_scene(3, true),
            &Pose::identity(),
            Some(ROI),
            7,
            false,
        )
        .unwrap();
    compare("example-occluded-left", &occluded.left, &adapter);
}
