//! Scratch check: one marker placement, rendered and tracked, errors printed.
use ctwin_scenarios::tracker_eval::*;

fn main() -> anyhow::Result<()> {
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (depth_mm, tilt_deg, roll_deg) = (args[0], args[1], args[2]);
    let p = Placement {
        depth: depth_mm * 1e-3,
        tilt: tilt_deg.to_radians(),
        roll: roll_deg.to_radians(),
        lateral: [0.0, 0.0],
        azimuth: 0.0,
    };
    let pose = ll_t_wm(&p);
    let scene = marker_scene(&[(3, pose)]);
    let mut bench = Bench::new(settings(Noise::Default, false))?;
    let t = std::time::Instant::now();
    let r = bench.track(&scene, &[3], 1)?;
    eprintln!("render+track {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
    let truth = truth_pose(&r.truth, 3).unwrap();
    eprintln!("visible corners {}", visible_corners(&r.truth, 3));
    for e in &r.estimates {
        eprintln!("{e:?}");
        if let Some(est) = e.ll_t_wm {
            let err = pose_error(&est, &truth);
            eprintln!("error {:.3} mm {:.3} deg", err.position * 1e3, err.orientation.to_degrees());
        }
    }
    Ok(())
}
