//! Scratch: closed loop with perfect vision, no rendering.
use ctwin_controller::control::{ControllerConfig, PoseController};
use ctwin_controller::driver::ManipulatorDriver;
use ctwin_controller::kinematics::{Configuration, ConfigurationRate, IkOptions, solve_ik};
use ctwin_scenarios::runner::scenario::load_scenario;
use ctwin_scenarios::runner::wm_t_tip;
use ctwin_sim::manipulator::{ArmLoad, SimulatedArm};

fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).unwrap();
    let s = load_scenario(std::path::Path::new(&path))?;
    let targets = s.targets(false);
    let g = s.arm.geometry;
    let start = solve_ik(
        &g,
        &targets[0],
        &Configuration::default_start(),
        &IkOptions::default(),
    )?;
    eprintln!("start ik residual {:?}", start.configuration);
    let mut arm = SimulatedArm::new(
        "a",
        s.arm.clone(),
        start.configuration,
        ArmLoad::grams(s.load_kg * 1e3),
    )?;
    let mut c = PoseController::new(
        ControllerConfig {
            dt: s.dt,
            ..s.control
        },
        g,
        s.tc_t_ll,
        wm_t_tip(&s.arm),
    )?;
    let w = s.arm.world_t_tc;
    let tw = s.arm.true_world_t_tc();
    for (k, t) in targets.iter().enumerate() {
        let st = arm.sim().state().unwrap().clone();
        let truth = w.inverse() * tw * st.tc_t_tip();
        let ll = c.marker_from_tip(&truth);
        let q = arm.measured_js()?.position;
        let out = c.step(k as f64 * s.dt, &q, Some(&ll), t)?;
        arm.servo_jv(&ConfigurationRate(out.rate))?;
        if k % 60 == 0 {
            let v = q.as_vector();
            let ik = solve_ik(&g, t, &q, &IkOptions::default())
                .map(|r| r.configuration.as_vector()[1] * 1e3);
            println!(
                "t {:5.1} err {:6.2} mm  q [{:6.1}° {:5.1}mm {:6.1}° {:6.1}° {:6.1}° {:6.1}°] target {:?} ik feed {:?}",
                k as f64 * s.dt,
                (t.translation - truth.translation).norm() * 1e3,
                v[0].to_degrees(),
                v[1] * 1e3,
                v[2].to_degrees(),
                v[3].to_degrees(),
                v[4].to_degrees(),
                v[5].to_degrees(),
                (t.translation * 1e3).map(|x| x.round()).as_slice(),
                ik.ok()
            );
        }
        arm.advance(s.dt)?;
    }
    Ok(())
}
