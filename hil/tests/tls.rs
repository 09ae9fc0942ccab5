//! Mutual TLS over loopback: certificates made here (rcgen) for one authority, a robot, a
//! controller and a router, and a stranger's from another authority. Only holders of the
//! authority's certificates reach the robot; nothing of anyone else's arrives.

use ctwin_controller::driver::{ManipulatorDriver, StereoFrameSource};
use ctwin_controller::kinematics::ConfigurationRate;
use ctwin_geometry::camera::StereoRig;
use ctwin_geometry::grey::Rect;
use ctwin_hil::HilError;
use ctwin_hil::client::{ClientConfig, RobotClient};
use ctwin_hil::layout::{RobotLayout, arm};
use ctwin_hil::memory::InMemoryRobot;
use ctwin_hil::msgs::JointState;
use ctwin_hil::node::{Endpoints, RosNode};
use ctwin_hil::robot_config::{TlsFiles, TransportMode};
use ctwin_hil::server::{RobotServer, ServeReport, ServerConfig};
use nalgebra::Vector6;
use rcgen::{
    BasicConstraints, CertificateParams, CertifiedIssuer, DnType, ExtendedKeyUsagePurpose, IsCa,
    KeyPair,
};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use std::time::Duration;
use zenoh::Wait;

const DT: f64 = 0.01;

fn small_rig() -> StereoRig {
    StereoRig::default_endoscope().scaled(0.1).unwrap()
}

fn layout() -> RobotLayout {
    RobotLayout::new("tls_robot", vec!["left".into(), "right".into()]).unwrap()
}

/// A free loopback endpoint of `scheme` (`quic/`: a free UDP port; `tls/`: a free TCP one).
fn secure_endpoint(scheme: &str) -> String {
    let port = if scheme == "quic/" {
        std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port()
    } else {
        std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port()
    };
    format!("{scheme}127.0.0.1:{port}")
}

/// The same port as plain TCP.
fn plain(endpoint: &str) -> String {
    let (_, address) = endpoint.split_once('/').unwrap();
    format!("tcp/{address}")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ctwin-tls-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// An authority that signs certificates for 127.0.0.1 (the name every side dials here).
struct Authority {
    issuer: CertifiedIssuer<'static, KeyPair>,
    ca: PathBuf,
    dir: PathBuf,
}

impl Authority {
    fn new(dir: &Path, name: &str) -> Self {
        let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params
            .distinguished_name
            .push(DnType::CommonName, format!("{name} lab CA"));
        let issuer = CertifiedIssuer::self_signed(params, KeyPair::generate().unwrap()).unwrap();
        let ca = dir.join(format!("{name}-ca.pem"));
        std::fs::write(&ca, issuer.pem()).unwrap();
        Self {
            issuer,
            ca,
            dir: dir.to_path_buf(),
        }
    }

    /// A certificate and key for `who`, valid as server and client on 127.0.0.1.
    fn sign(&self, who: &str) -> TlsFiles {
        let mut params =
            CertificateParams::new(vec!["127.0.0.1".to_string(), "localhost".to_string()]).unwrap();
        params.distinguished_name.push(DnType::CommonName, who);
        params.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let key = KeyPair::generate().unwrap();
        let cert = params.signed_by(&key, &self.issuer).unwrap();
        let (cert_path, key_path) = (
            self.dir.join(format!("{who}.pem")),
            self.dir.join(format!("{who}.key")),
        );
        std::fs::write(&cert_path, cert.pem()).unwrap();
        std::fs::write(&key_path, key.serialize_pem()).unwrap();
        TlsFiles {
            ca: self.ca.clone(),
            cert: cert_path,
            key: key_path,
        }
    }
}

struct Served {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Result<ServeReport, HilError>>,
}

impl Served {
    fn finish(self) -> ServeReport {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap().unwrap()
    }
}

fn serve(endpoints: Endpoints, config: ServerConfig) -> Served {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let (ready_tx, ready) = mpsc::channel();
    let handle = std::thread::spawn(move || {
        let mut server = RobotServer::new(&endpoints, layout(), config)?;
        let mut robot = InMemoryRobot::new(2, small_rig(), DT).unwrap();
        ready_tx.send(()).unwrap();
        server.run(&mut robot, &flag)
    });
    ready.recv_timeout(Duration::from_secs(10)).unwrap();
    Served { stop, handle }
}

/// A bare Zenoh peer dialling `endpoint` with the given settings (no TLS ones: plain), that
/// listens to every key and publishes `servo_jv` to both arms; returns how many samples of
/// others it heard in a second, `None` when its session could not even open (a client
/// whose router refused it).
fn intruder_hears(endpoint: &str, tls: &[(&str, String)]) -> Option<usize> {
    let mut config = zenoh::Config::default();
    let mut settings = vec![
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".into()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
    ];
    settings.extend(tls.iter().cloned());
    for (key, value) in settings {
        config.insert_json5(key, &value).unwrap();
    }
    let session = zenoh::open(config).wait().ok()?;
    let heard = Arc::new(AtomicUsize::new(0));
    let count = heard.clone();
    let _everything = session
        .declare_subscriber("**")
        .callback(move |sample| {
            // Its own commands come back to it locally.
            if !sample.key_expr().as_str().contains(arm::SERVO_JV) {
                count.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .unwrap();
    let node = RosNode::new(session, 0, layout().controller_node()).unwrap();
    let l = layout();
    let rate = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let command = ctwin_hil::convert::joint_state(Default::default(), None, Some(&rate));
    let publishers: Vec<_> = (0..2)
        .map(|k| {
            node.publisher::<JointState>(&l.arm_topic(k, arm::SERVO_JV))
                .unwrap()
        })
        .collect();
    for _ in 0..10 {
        std::thread::sleep(Duration::from_millis(100));
        for p in &publishers {
            p.send(&command).unwrap();
        }
    }
    Some(heard.load(Ordering::Relaxed))
}

fn json(path: &Path) -> String {
    format!("\"{}\"", path.display())
}

/// One frame, one command to each arm, the next frame: how far arm 0's stem turned.
fn one_commanded_period(client: &RobotClient) -> f64 {
    let mut source = client.stereo_source(small_rig());
    let mut arms: Vec<_> = (0..2)
        .map(|k| client.manipulator(k, None).unwrap())
        .collect();
    let rate = ConfigurationRate(Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0));
    source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
    source.next_stereo_frame().unwrap().unwrap();
    let before = arms[0].measured_js().unwrap();
    for a in &mut arms {
        a.servo_jv(&rate).unwrap();
    }
    source.request_regions(&[Rect::square(50.0, 30.0, 10.0); 2]);
    source.next_stereo_frame().unwrap().unwrap();
    let after = arms[0].measured_js().unwrap();
    after.position.as_vector()[0] - before.position.as_vector()[0]
}

#[test]
fn with_mutual_tls_over_quic_only_a_certified_controller_reaches_the_robot() {
    only_a_certified_controller_reaches_the_robot("quic/", true);
}

/// Over `tls/` (TCP) the handshake refuses the same peers; the certified controller's loop
/// is left out here: zenoh 1.10's TLS link breaks under two-way traffic (see `ctwin_hil::tls`).
#[test]
fn with_mutual_tls_over_tcp_the_uncertified_are_refused() {
    only_a_certified_controller_reaches_the_robot("tls/", false);
}

fn only_a_certified_controller_reaches_the_robot(scheme: &str, run_a_period: bool) {
    let dir = scratch(&format!("peer-{}", scheme.trim_end_matches('/')));
    let lab = Authority::new(&dir, "lab");
    let other = Authority::new(&dir, "other");
    let robot_files = lab.sign("robot");
    let endpoint = secure_endpoint(scheme);
    let served = serve(
        Endpoints {
            listen: vec![endpoint.clone()],
            connect: vec![],
        },
        ServerConfig {
            tls: Some(robot_files),
            ..ServerConfig::default()
        },
    );
    let quick = |tls: Option<TlsFiles>| ClientConfig {
        tls,
        find_timeout: Duration::from_millis(1500),
        ..ClientConfig::default()
    };

    // No certificate: plain TCP to the TLS port, or TLS that trusts the robot but shows
    // nothing of its own. Neither hears a sample nor lands a command.
    if scheme == "tls/" {
        assert_eq!(intruder_hears(&plain(&endpoint), &[]), Some(0));
    }
    let trusting = [("transport/link/tls/root_ca_certificate", json(&lab.ca))];
    assert_eq!(intruder_hears(&endpoint, &trusting), Some(0));
    // A certificate from another authority: the controller finds no robot.
    let stranger = other.sign("stranger");
    let refused = RobotClient::connect(&endpoint, layout(), quick(Some(stranger)));
    match refused {
        Err(HilError::NoRobot { .. }) => {}
        Err(e) => panic!("expected no robot, got {e}"),
        Ok(_) => panic!("a stranger's certificate reached the robot"),
    }

    // The lab's controller: found, framed, obeyed for exactly one period.
    let client = RobotClient::connect(&endpoint, layout(), quick(Some(lab.sign("controller"))))
        .expect("a certified controller reaches the robot");
    let expected_commands = if run_a_period {
        let moved = one_commanded_period(&client);
        assert!((moved - 0.5 * DT).abs() < 1e-12, "{moved}");
        2
    } else {
        0
    };
    drop(client);
    let report = served.finish();
    // Only the certified controller's commands (one per arm) ever arrived.
    assert_eq!(report.commands, expected_commands, "{report:?}");
    assert_eq!(report.unauthorized, 0, "{report:?}");
}

#[test]
fn through_a_router_over_quic_both_sides_need_the_labs_certificates() {
    let dir = scratch("router");
    let lab = Authority::new(&dir, "lab");
    let router_endpoint = secure_endpoint("quic/");
    let _router =
        ctwin_hil::node::open_router(&router_endpoint, Some(&lab.sign("router"))).unwrap();
    let served = serve(
        Endpoints {
            listen: vec![],
            connect: vec![router_endpoint.clone()],
        },
        ServerConfig {
            mode: TransportMode::Client,
            tls: Some(lab.sign("robot")),
            ..ServerConfig::default()
        },
    );
    // A client of the router that trusts it but shows no certificate of its own hears
    // nothing through it (its session does not even open: a client needs its router).
    let trusting = [
        ("mode", "\"client\"".to_string()),
        ("transport/link/tls/root_ca_certificate", json(&lab.ca)),
    ];
    assert!(matches!(
        intruder_hears(&router_endpoint, &trusting),
        None | Some(0)
    ));
    let client = RobotClient::connect(
        &router_endpoint,
        layout(),
        ClientConfig {
            mode: TransportMode::Client,
            tls: Some(lab.sign("controller")),
            ..ClientConfig::default()
        },
    )
    .expect("the robot through the router");
    let moved = one_commanded_period(&client);
    assert!((moved - 0.5 * DT).abs() < 1e-12, "{moved}");
    // The same bare peer as the intruder's, with the lab's certificate: it hears the robot
    // and its commands land (so the intruders' silence above is the certificate's doing).
    let insider = lab.sign("insider");
    let with_certificate = [
        ("mode", "\"client\"".to_string()),
        ("transport/link/tls/root_ca_certificate", json(&insider.ca)),
        (
            "transport/link/tls/connect_certificate",
            json(&insider.cert),
        ),
        ("transport/link/tls/connect_private_key", json(&insider.key)),
        ("transport/link/tls/enable_mtls", "true".into()),
    ];
    assert!(intruder_hears(&router_endpoint, &with_certificate).is_some_and(|n| n > 0));
    drop(client);
    let commands = served.finish().commands;
    assert!((3..=22).contains(&commands), "{commands}");
}
