//! Command-to-state latency over loopback: a robot server (ideal arms, a pattern camera) and
//! the controller's drivers in one process, through a real Zenoh session on an explicit TCP
//! endpoint. Per period: ask for a region, take the frame, read the state, command, and time
//! the command until the robot's next state arrives. Prints p50/p99 (µs), periods per wall
//! second and bytes per frame.
//!
//!     cargo run --release -p ctwin-hil --example latency [PERIODS] [REGION_PX, 0: whole frames]

use ctwin_controller::driver::{ManipulatorDriver, StereoFrameSource};
use ctwin_controller::kinematics::ConfigurationRate;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use ctwin_hil::client::{ClientConfig, RobotClient};
use ctwin_hil::layout::RobotLayout;
use ctwin_hil::memory::InMemoryRobot;
use ctwin_hil::node::Endpoints;
use ctwin_hil::server::{RobotServer, ServerConfig};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let periods: usize = args.next().map_or(Ok(2000), |a| a.parse())?;
    let side: i32 = args.next().map_or(Ok(100), |a| a.parse())?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let layout = RobotLayout::new("latency", vec!["arm".into()])?;
    let rig = StereoRig::default_endoscope();
    let stop = Arc::new(AtomicBool::new(false));
    let (flag, server_layout, server_rig, listen) =
        (stop.clone(), layout.clone(), rig.clone(), endpoint.clone());
    let server = std::thread::spawn(move || -> Result<_, String> {
        let mut server = RobotServer::new(
            &Endpoints {
                listen: vec![listen],
                connect: vec![],
            },
            server_layout,
            ServerConfig::default(),
        )
        .map_err(|e| e.to_string())?;
        let mut robot = InMemoryRobot::new(1, server_rig, 1.0 / 60.0).map_err(|e| e.to_string())?;
        server.run(&mut robot, &flag).map_err(|e| e.to_string())
    });
    std::thread::sleep(Duration::from_millis(200));
    let client = RobotClient::connect(&endpoint, layout, ClientConfig::default())?;
    let mut source = client.stereo_source(rig.clone());
    let mut arm = client.manipulator(0, None).ok_or("no arm")?;
    // 0: whole frames.
    let region = if side == 0 {
        Rect {
            x0: 0,
            y0: 0,
            x1: rig.left.width as i32,
            y1: rig.left.height as i32,
        }
    } else {
        Rect {
            x0: 900,
            y0: 500,
            x1: 900 + side,
            y1: 500 + side,
        }
    };
    let rate = ConfigurationRate::default();
    let mut latencies = Vec::with_capacity(periods);
    let started = Instant::now();
    let bytes_before = client.frame_bytes_received();
    for _ in 0..periods {
        source.request_regions(&[region, region]);
        source.next_stereo_frame()?.ok_or("no frame")?;
        let js = arm.measured_js()?;
        let sent = Instant::now();
        arm.servo_jv(&rate)?;
        client.wait_measured_after(0, js.stamp, Duration::from_secs(2))?;
        latencies.push(sent.elapsed().as_secs_f64() * 1e6);
    }
    let wall = started.elapsed().as_secs_f64();
    let frame_bytes = (client.frame_bytes_received() - bytes_before) as f64 / periods as f64;
    stop.store(true, Ordering::Relaxed);
    let report = server.join().map_err(|_| "server panicked")??;
    latencies.sort_by(f64::total_cmp);
    let at = |q: f64| latencies[((latencies.len() - 1) as f64 * q).round() as usize];
    println!(
        "command-to-state latency over loopback ({periods} periods, {side}×{side} px regions per lens): p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        at(0.5),
        at(0.99),
        at(1.0)
    );
    println!(
        "{:.0} periods per wall second (request, frame, state, command, next state); {frame_bytes:.0} bytes of image and camera info per frame; robot: {} commands, {} refused, {} dropped",
        periods as f64 / wall,
        report.commands,
        report.refused,
        report.dropped
    );
    Ok(())
}
