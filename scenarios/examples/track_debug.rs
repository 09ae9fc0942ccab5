//! Scratch: stage-by-stage probe of the tracker at the truth's corners.
use ctwin_controller::tracker::{edges, grey::GreyImage, likelihood::CornerMaps, pattern, search};
use ctwin_assets::element::elements;
use ctwin_scenarios::tracker_eval::*;
use nalgebra::Vector2;

fn main() -> anyhow::Result<()> {
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let p = Placement { depth: args[0] * 1e-3, tilt: args[1].to_radians(), roll: args[2].to_radians(), lateral: [0.0, 0.0], azimuth: 0.0 };
    let pose = ll_t_wm(&p);
    let scene = marker_scene(&[(3, pose)]);
    let mut bench = Bench::new(settings(Noise::Default, false))?;
    let frame = bench.renderer.render(&scene, &ctwin_controller::Pose::identity(), None, 1, true)?;
    frame.left.save("/tmp/left.png")?;
    let truth = bench.renderer.truth(&scene, &ctwin_controller::Pose::identity());
    let img = GreyImage::from_rgb(&frame.left);
    let maps = CornerMaps::compute(&img, &img.rect).unwrap();
    let cands = maps.candidates(&maps.rect);
    eprintln!("{} candidates; top {:?}", cands.len(), &cands[..5.min(cands.len())]);
    let design = bench.catalog.marker(3)?;
    let t = pattern::MarkerTemplates::new(&design, &elements());
    let m = &truth.left.markers[0];
    for c in m.corners.iter().filter(|c| c.visible()) {
        let [x, y] = c.pixel.unwrap();
        let near = maps.strongest_near(x, y, 2.0);
        let e = edges::edge_directions(&maps, x, y);
        let fm = near.and_then(|n| search::match_first_corner(&img, &maps, &n, &[t.cycled], None));
        eprintln!("corner {:2} at ({x:7.2},{y:7.2}) cl {:.3} near {:?} edges {:?} first {:?}", c.index, maps.cl_at(x.round() as i32, y.round() as i32), near.map(|n| (n.x, n.y, n.cl)), e.map(|e| (e.first, e.second)), fm.map(|f| (f.parity, f.corner.score, f.corner.pixel - Vector2::new(x, y), f.corner.right, f.corner.up)));
    }
    // Chain from the strongest candidate that matches.
    for cand in cands.iter().take(50) {
        let Some(first) = search::match_first_corner(&img, &maps, cand, &[t.cycled], None) else { continue };
        let fwd = search::ray_search(&img, &maps, &first.corner, first.parity, &t.cycled, 1);
        let bwd = search::ray_search(&img, &maps, &first.corner, first.parity, &t.cycled, -1);
        eprintln!("first at {:?} parity {} score {:.2}: fwd {:?}", first.corner.pixel, first.parity, first.corner.score, fwd.iter().map(|c| (c.pixel.x as i32, c.pixel.y as i32, (c.score*100.0) as i32)).collect::<Vec<_>>());
        eprintln!("   bwd {:?}", bwd.iter().map(|c| (c.pixel.x as i32, c.pixel.y as i32, (c.score*100.0) as i32)).collect::<Vec<_>>());
        let mut indices = vec![]; let mut pixels = vec![];
        for (j, c) in bwd.iter().enumerate().rev() { indices.push(-(j as i32) - 1); pixels.push(c.pixel); }
        indices.push(0); pixels.push(first.corner.pixel);
        for (j, c) in fwd.iter().enumerate() { indices.push(j as i32 + 1); pixels.push(c.pixel); }
        let row = ctwin_controller::tracker::identify::CornerRow { indices, pixels, parity: first.parity };
        eprintln!("truth lens_T_wmA = {:?}", pose * ctwin_controller::Pose::rotation_z(2.0 * ctwin_assets::geometry::BETA));
        let r = ctwin_controller::tracker::identify::identify(&img, &bench.rig.left, &row, &[t.clone()], &[0]);
        match r { Ok(i) => { let e = pose_error(&i.lens_t_wm, &pose); eprintln!("identified: score {:.2} seen {} amb {} corners {:?} err {:.3} mm {:.2} deg", i.score, i.units_seen, i.ambiguous, i.corners.iter().map(|c| c.0).collect::<Vec<_>>(), e.position*1e3, e.orientation.to_degrees()); }
            Err(e) => eprintln!("identify failed: {e}") }
        break;
    }
    Ok(())
}

#[allow(dead_code)]
fn unused() {}
