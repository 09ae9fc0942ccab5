//! The transport's costs: one lock-step period over loopback (region request, frame, state,
//! command, next state) with 100 px regions, and the CDR encoding and decoding of one whole
//! 1920×1080 `mono8` image.

use criterion::{Criterion, criterion_group, criterion_main};
use ctwin_controller::driver::{ManipulatorDriver, StereoFrameSource};
use ctwin_controller::kinematics::ConfigurationRate;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use ctwin_hil::client::{ClientConfig, RobotClient};
use ctwin_hil::layout::RobotLayout;
use ctwin_hil::memory::InMemoryRobot;
use ctwin_hil::msgs::{Header, Image, RosMessage};
use ctwin_hil::node::Endpoints;
use ctwin_hil::server::{RobotServer, ServerConfig};
use std::hint::black_box;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

fn period(c: &mut Criterion) {
    let endpoint = ctwin_hil::node::free_loopback_endpoint().unwrap();
    let layout = RobotLayout::new("bench", vec!["arm".into()]).unwrap();
    let rig = StereoRig::default_endoscope();
    let stop = Arc::new(AtomicBool::new(false));
    let (flag, l, r, e) = (stop.clone(), layout.clone(), rig.clone(), endpoint.clone());
    let server = std::thread::spawn(move || {
        let mut server = RobotServer::new(
            &Endpoints {
                listen: vec![e],
                connect: vec![],
            },
            l,
            ServerConfig::default(),
        )
        .unwrap();
        let mut robot = InMemoryRobot::new(1, r, 1.0 / 60.0).unwrap();
        server.run(&mut robot, &flag).unwrap();
    });
    std::thread::sleep(Duration::from_millis(200));
    let client = RobotClient::connect(&endpoint, layout, ClientConfig::default()).unwrap();
    let mut source = client.stereo_source(rig);
    let mut arm = client.manipulator(0, None).unwrap();
    let region = Rect {
        x0: 900,
        y0: 500,
        x1: 1000,
        y1: 600,
    };
    c.bench_function("lock-step period over loopback, 100 px regions", |b| {
        b.iter(|| {
            source.request_regions(&[region, region]);
            black_box(source.next_stereo_frame().unwrap().unwrap());
            black_box(arm.measured_js().unwrap());
            arm.servo_jv(&ConfigurationRate::default()).unwrap();
        })
    });
    stop.store(true, Ordering::Relaxed);
    server.join().unwrap();
}

fn cdr(c: &mut Criterion) {
    let image = Image {
        header: Header::at(16_666_667, "ll"),
        height: 1080,
        width: 1920,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: 1920,
        data: (0..1920 * 1080).map(|i| (i % 251) as u8).collect(),
    };
    let payload = image.encode();
    c.bench_function("CDR encode 1920×1080 mono8 Image", |b| {
        b.iter(|| black_box(image.encode()))
    });
    c.bench_function("CDR decode 1920×1080 mono8 Image", |b| {
        b.iter(|| black_box(Image::decode(&payload).unwrap()))
    });
}

criterion_group!(benches, period, cdr);
criterion_main!(benches);
