//! The closed loop's region frames (`StereoRenderer::render_regions`: each lens its own region,
//! grey, region-sized targets reused) show the same pixels as whole frames of `render`: the
//! Rec. 601 luma of their colour, to within the rounding of one 8-bit step (the region path
//! rounds once, the colour path rounds each channel first), but for the rare pixel whose
//! (sub-)sample centre lies on a triangle edge.

use ctwin_geometry::Pose;
use ctwin_geometry::camera::StereoRig;
use ctwin_render::scene::example_scene;
use ctwin_render::{RenderSettings, Roi, StereoRenderer};

fn luma(p: &image::Rgb<u8>) -> f64 {
    0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64
}

/// Whether grey `g` at `(x, y)` is what a sample falling to the other side of an edge gives:
/// within two steps of the range the whole frame's lumas span around it (its 3×3
/// neighbourhood). A wrong value that no edge explains fails.
fn explained_by_an_edge(full: &image::RgbImage, x: u32, y: u32, g: f64) -> bool {
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for v in y.saturating_sub(1)..=(y + 1).min(full.height() - 1) {
        for u in x.saturating_sub(1)..=(x + 1).min(full.width() - 1) {
            let l = luma(full.get_pixel(u, v));
            lo = lo.min(l);
            hi = hi.max(l);
        }
    }
    hi - lo > 2.0 && g >= lo - 2.0 && g <= hi + 2.0
}

fn check(settings: RenderSettings) {
    let scene = example_scene(3, true);
    let mut renderer = StereoRenderer::new(StereoRig::default_endoscope(), settings).unwrap();
    let full = renderer
        .render(&scene, &Pose::identity(), None, 7, false)
        .unwrap();
    // Each lens its own region, of sizes that grow and shrink the reused targets.
    let cases = [
        [
            Roi {
                x: 800,
                y: 400,
                width: 120,
                height: 90,
            },
            Roi {
                x: 700,
                y: 410,
                width: 100,
                height: 80,
            },
        ],
        [
            Roi {
                x: 600,
                y: 300,
                width: 400,
                height: 380,
            },
            Roi {
                x: 500,
                y: 300,
                width: 420,
                height: 360,
            },
        ],
        [
            Roi {
                x: 0,
                y: 0,
                width: 64,
                height: 48,
            },
            Roi {
                x: 1850,
                y: 1030,
                width: 70,
                height: 50,
            },
        ],
    ];
    for regions in cases {
        let got = renderer
            .render_regions(&scene, &Pose::identity(), regions, 7)
            .unwrap();
        let again = renderer
            .render_regions(&scene, &Pose::identity(), regions, 7)
            .unwrap();
        assert_eq!(got, again, "same scene and seed, same bytes");
        for (lens, (region, image)) in [(&got.left, &full.left), (&got.right, &full.right)]
            .into_iter()
            .enumerate()
        {
            let r = region.roi;
            assert_eq!(region.pixels.len(), (r.width * r.height) as usize);
            let (mut worst, mut sum, mut off) = (0.0f64, 0.0, 0usize);
            for y in 0..r.height {
                for x in 0..r.width {
                    let g = region.pixels[(y * r.width + x) as usize] as f64;
                    let d = (g - luma(image.get_pixel(r.x + x, r.y + y))).abs();
                    worst = worst.max(d);
                    off += usize::from(d > 2.0);
                    assert!(
                        d <= 2.0 || explained_by_an_edge(image, r.x + x, r.y + y, g),
                        "lens {lens} ({}, {}): {g} is no edge's value",
                        r.x + x,
                        r.y + y
                    );
                    sum += d;
                }
            }
            let n = (r.width * r.height) as usize;
            let mean = sum / n as f64;
            // A sample centre right on a triangle edge can fall to the other side in a part's
            // own target (its vertices snap in its own coordinates): at most one sub-sample of
            // a full-contrast edge, in a few pixels per 10⁵.
            let one_sample = 255.0 / (settings.supersampling.pow(2)) as f64;
            assert!(
                mean <= 0.6 && off * 10_000 <= n && worst <= one_sample,
                "lens {lens} {r:?}: mean {mean}, {off} of {n} pixels beyond 2 steps, worst {worst}"
            );
        }
    }
    let outside = Roi {
        x: 1900,
        y: 0,
        width: 64,
        height: 8,
    };
    assert!(
        renderer
            .render_regions(&scene, &Pose::identity(), [outside, cases[0][1]], 1)
            .is_err()
    );
}

#[test]
fn region_frames_equal_the_luma_of_whole_frames_without_supersampling() {
    check(RenderSettings {
        supersampling: 1,
        ..RenderSettings::default()
    });
}

#[test]
fn region_frames_equal_the_luma_of_whole_frames_with_supersampling() {
    check(RenderSettings::default());
}

#[test]
fn region_parts_draw_each_part_and_leave_the_space_between_black() {
    let scene = example_scene(3, false);
    let settings = RenderSettings {
        supersampling: 1,
        ..RenderSettings::default()
    };
    let mut renderer = StereoRenderer::new(StereoRig::default_endoscope(), settings).unwrap();
    let full = renderer
        .render(&scene, &Pose::identity(), None, 3, false)
        .unwrap();
    let a = Roi {
        x: 700,
        y: 400,
        width: 90,
        height: 80,
    };
    let b = Roi {
        x: 1000,
        y: 500,
        width: 60,
        height: 70,
    };
    let parts = [a, b];
    let got = renderer
        .render_region_parts(&scene, &Pose::identity(), [&parts, &parts[..1]], 3)
        .unwrap();
    // The left region is the parts' bounding box; the right lens drew one part.
    assert_eq!(
        got.left.roi,
        Roi {
            x: 700,
            y: 400,
            width: 360,
            height: 170
        }
    );
    assert_eq!(got.right.roi, a);
    let r = got.left.roi;
    let inside = |x: u32, y: u32| {
        parts
            .iter()
            .any(|p| x >= p.x && x < p.x + p.width && y >= p.y && y < p.y + p.height)
    };
    let (mut drawn, mut at_edges) = (0, 0);
    for y in r.y..r.y + r.height {
        for x in r.x..r.x + r.width {
            let g = got.left.pixels[((y - r.y) * r.width + (x - r.x)) as usize];
            if inside(x, y) {
                drawn += 1;
                let g = g as f64;
                if (g - luma(full.left.get_pixel(x, y))).abs() > 2.0 {
                    // A part's own target snaps vertices in its own coordinates: a sample
                    // centre within a sub-pixel step of an edge may fall the other way.
                    assert!(
                        explained_by_an_edge(&full.left, x, y, g),
                        "({x}, {y}): {g} is no edge's value"
                    );
                    at_edges += 1;
                }
            } else {
                assert_eq!(g, 0, "({x}, {y}) lies between the parts");
            }
        }
    }
    assert_eq!(drawn, 90 * 80 + 60 * 70);
    assert!(
        at_edges * 1000 <= drawn,
        "{at_edges} of {drawn} pixels off at edges"
    );
}
