//! Scratch: where does the full cube fit the workspace?
use ctwin_controller::kinematics::{Configuration, IkOptions, ManipulatorGeometry, solve_ik};
use ctwin_scenarios::runner::scenario::cube_path;

fn main() {
    let g = ManipulatorGeometry::default();
    for yc in [-20.0, -15.0, -10.0, -5.0, 0.0] {
        for zc in [100.0, 110.0, 120.0, 130.0, 140.0] {
            let path = cube_path(
                [0.02, 0.04, 0.04],
                [0.025, yc * 1e-3, zc * 1e-3],
                0.005,
                std::f64::consts::FRAC_PI_4,
                0.1,
            );
            let mut q = Configuration::default_start();
            let (mut th, mut fmin, mut fmax, mut res): (f64, f64, f64, f64) = (0.0, 1.0, 0.0, 0.0);
            let mut ok = true;
            for (i, t) in path.iter().enumerate() {
                match solve_ik(&g, t, &q, &IkOptions::default()) {
                    Ok(r) => {
                        let v = r.configuration.as_vector();
                        th = th.max(v[2].abs()).max(v[4].abs());
                        fmin = fmin.min(v[1]);
                        fmax = fmax.max(v[1]);
                        res = res.max(r.position_error);
                        q = r.configuration;
                    }
                    Err(e) => {
                        if ok {
                            eprintln!("{yc} {zc}: {i} {e}");
                        }
                        ok = false;
                    }
                }
            }
            println!(
                "yc {yc:5.1} zc {zc:5.1}: max θ {:5.1}°, feed {:5.1}–{:5.1} mm, worst residual {:.3} mm {}",
                th.to_degrees(),
                fmin * 1e3,
                fmax * 1e3,
                res * 1e3,
                if ok { "" } else { "FAIL" }
            );
        }
    }
}
