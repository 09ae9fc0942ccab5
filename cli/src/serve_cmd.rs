//! `ctwin serve`: the twin as a robot process over Zenoh (ROS 2 rmw_zenoh keys, CDR, CRTK
//! names), until Ctrl-C.

use crate::run_args::DEFAULT_NAMESPACE;
use clap::Args;
use ctwin_hil::encoding::Encoding;
use ctwin_hil::layout::RobotLayout;
use ctwin_hil::node::Endpoints;
use ctwin_hil::robot_config::{TransportMode, load_robot_config};
use ctwin_hil::server::{RobotServer, ServerConfig};
use ctwin_scenarios::runner::serve::TwinRobot;
use ctwin_scenarios::scenario::load_scenario;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Arguments of `ctwin serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// The scenario whose twin to serve (its arms, plant, endoscope; its path is the
    /// controller's business).
    #[arg(long)]
    pub scenario: PathBuf,
    /// The Zenoh endpoint to listen on.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub listen: String,
    /// The robot's ROS namespace.
    #[arg(long, default_value = DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// The ROS domain.
    #[arg(long, default_value_t = 0)]
    pub domain: u32,
    /// The CI-sized variant of the scenario (as `ctwin run --fast`).
    #[arg(long)]
    pub fast: bool,
    /// Print the topics (name, type, who publishes, Zenoh key expression) and exit.
    #[arg(long)]
    pub topics: bool,
    /// Play the robot a robot-connection file describes (namespaces, joint names, topics,
    /// encoding, lens offset, CRTK enable/home, client mode). It replaces `--namespace` and
    /// `--domain`.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["namespace", "domain"])]
    pub robot_config: Option<PathBuf>,
    /// In client mode (`[transport] mode = "client"`): the router to connect to, instead of
    /// listening.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// The raw images' encoding: mono8, mono16, rgb8, bgr8, rgba8, bgra8, yuv422 (UYVY),
    /// yuv422_yuy2 (YUYV). Default: the file's `[camera] encoding`, else mono8.
    #[arg(long)]
    pub encoding: Option<String>,
    /// Publish JPEG `CompressedImage`s on `…/image_raw/compressed` (when the file does not
    /// name compressed topics itself).
    #[arg(long)]
    pub compressed: bool,
    /// Run ctwin's tracker on the robot's side and publish each arm's wrist marker as
    /// `<arm>/tracker/marker_pose` (`geometry_msgs/PoseStamped`, frame `ll`) and
    /// `<arm>/tracker/marker_pose_covariance` (`PoseWithCovarianceStamped`), as an optical
    /// tracking system would. The images are served as before.
    #[arg(long)]
    pub tracker: bool,
    /// The seed of every random source, in place of the scenario's (a reset may change it).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Print what a reset would answer (JSON: period, each arm's registration, geometry,
    /// limits and path) and exit, without serving.
    #[arg(long)]
    pub describe: bool,
}

/// Run `ctwin serve`: a bad scenario exits 2; a listen endpoint that cannot be opened, 3.
pub fn run(args: &ServeArgs) -> anyhow::Result<ExitCode> {
    let scenario = match load_scenario(&args.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let mut spec = scenario.loop_spec(args.fast, None);
    if let Some(seed) = args.seed {
        spec.seed = seed;
    }
    if args.describe {
        describe(&spec)?;
        return Ok(ExitCode::SUCCESS);
    }
    let usage = |e: &dyn std::fmt::Display| {
        eprintln!("error: {e}");
        Ok(ExitCode::from(2))
    };
    let robot_side = match RobotSide::of(args, &spec) {
        Ok(r) => r,
        Err(e) => return usage(&e),
    };
    if args.topics {
        print_topics(&robot_side.layout, robot_side.server.domain);
        return Ok(ExitCode::SUCCESS);
    }
    if let Err(e) = robot_side.one_camera_rate(&spec) {
        return usage(&e);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;
    let RobotSide {
        layout,
        server: server_config,
        endpoints,
        where_,
    } = robot_side;
    let (domain, encoding) = (server_config.domain, server_config.encoding);
    let mode = match server_config.free_running {
        false => "lock-step",
        true => "free-running",
    };
    let mut server = match RobotServer::new(&endpoints, layout, server_config) {
        Ok(s) => s,
        // An endpoint or TLS file the transport refuses is bad input.
        Err(e @ ctwin_hil::HilError::Config(_)) => return usage(&e),
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(crate::run_args::EXIT_ROBOT));
        }
    };
    let mut robot = TwinRobot::new(&spec)?;
    if args.tracker {
        robot = match robot.with_tracker() {
            Ok(r) => r,
            Err(e) => return usage(&format!("{e:#}")),
        };
    }
    let tracker = if args.tracker { ", tracker on" } else { "" };
    eprintln!(
        "serving the twin of {} ({} arm{}) {where_} as {} (domain {domain}, {encoding}, {mode}{tracker}, seed {}, zid {}); Ctrl-C to stop",
        scenario.name,
        spec.arms.len(),
        if spec.arms.len() == 1 { "" } else { "s" },
        server.layout().namespace(),
        spec.seed,
        server.zid()
    );
    let result = server.run(&mut robot, &stop);
    print_report(&server.report(), result.is_ok());
    result?;
    Ok(ExitCode::SUCCESS)
}

/// `--describe`: what a reset would answer, as JSON on stdout.
fn describe(spec: &ctwin_scenarios::spec::LoopSpec) -> anyhow::Result<()> {
    let setups = ctwin_scenarios::runner::arm_setups(spec)?;
    let answer = ctwin_scenarios::runner::serve::ResetAnswer::of(
        spec,
        &setups,
        ctwin_controller::driver::Timestamp(0),
        true,
    );
    println!("{}", serde_json::to_string(&answer)?);
    Ok(())
}

/// What the robot side is, from the arguments and the robot-connection file: its topics,
/// its server's settings and where it is found. An error is the user's (exit 2).
struct RobotSide {
    layout: RobotLayout,
    server: ServerConfig,
    endpoints: Endpoints,
    /// Where, in words, for the banner.
    where_: String,
}

impl RobotSide {
    /// A camera on its own clock (the scenario's rate) may not be given a rate by the file too.
    fn one_camera_rate(&self, spec: &ctwin_scenarios::spec::LoopSpec) -> Result<(), String> {
        match (spec.camera_clock, self.server.frame_rate_hz) {
            (Some(clock), Some(rate)) => Err(format!(
                "the camera's rate is set twice: the scenario's [camera] rate_hz = {:.3} (its own clock) and the robot-connection file's [camera] rate_hz = {rate}; keep one",
                1.0 / clock.period
            )),
            _ => Ok(()),
        }
    }

    fn of(args: &ServeArgs, spec: &ctwin_scenarios::spec::LoopSpec) -> Result<Self, String> {
        let arm_names: Vec<String> = spec.arms.iter().map(|a| a.name.clone()).collect();
        let file = args
            .robot_config
            .as_deref()
            .map(load_robot_config)
            .transpose()
            .map_err(|e| e.to_string())?;
        let layout = match &file {
            Some(c) => RobotLayout::configured(c, &arm_names),
            None => RobotLayout::new(&args.namespace, arm_names),
        }
        .map_err(|e| e.to_string())?;
        let layout = if args.compressed {
            layout.with_compressed_images()
        } else {
            layout
        };
        let config = file.clone().unwrap_or_default();
        let encoding = match args.encoding.as_deref().map(Encoding::parse).transpose() {
            Ok(e) => e.unwrap_or(config.camera.encoding),
            Err(e) => return Err(e.to_string()),
        };
        let domain = if file.is_some() {
            config.transport.domain
        } else {
            args.domain
        };
        let (endpoints, where_) = endpoints(args, config.transport.mode)?;
        let server = ServerConfig {
            domain,
            mode: config.transport.mode,
            encoding,
            lens_offset: config.camera.lens_offset,
            crtk_enable: config.arms.iter().any(|a| a.enable),
            free_running: !config.camera.lock_step,
            state_rate_hz: config.arms[0].state_rate_hz,
            frame_rate_hz: config.camera.rate_hz,
            allow: config.robot.allow.clone(),
            tls: config.transport.tls.clone(),
            ..ServerConfig::default()
        };
        Ok(Self {
            layout,
            server,
            endpoints,
            where_,
        })
    }
}

/// Listen (a peer) or connect to a router (a client), and where that is in words.
fn endpoints(args: &ServeArgs, mode: TransportMode) -> Result<(Endpoints, String), String> {
    match (mode, &args.connect) {
        (TransportMode::Client, Some(router)) => Ok((
            Endpoints {
                listen: Vec::new(),
                connect: vec![router.clone()],
            },
            format!("through the router at {router}"),
        )),
        (TransportMode::Client, None) => {
            Err("client mode connects to a router: give --connect ENDPOINT".into())
        }
        (TransportMode::Peer, Some(_)) => Err(
            "--connect is for client mode ([transport] mode = \"client\"); a peer robot --listen s"
                .into(),
        ),
        (TransportMode::Peer, None) => Ok((
            Endpoints {
                listen: vec![args.listen.clone()],
                connect: Vec::new(),
            },
            format!("on {}", args.listen),
        )),
    }
}

/// `--topics`: name, type, who publishes, Zenoh key expression, one topic a line.
fn print_topics(layout: &RobotLayout, domain: u32) {
    for (name, ty, hash, from) in layout.table() {
        let key = ctwin_hil::keys::Topic {
            name: name.clone(),
            ros_type: ty,
            hash,
        }
        .key_expr(domain);
        println!("{name}\t{ty}\t{from}\t{key}");
    }
}

/// The robot's closing report, with the command latency's quantiles when it measured them.
fn print_report(r: &ctwin_hil::server::ServeReport, ok: bool) {
    eprintln!(
        "robot {}: {} periods, {} frames ({} whole), {} periods without a frame, {} commands, {} refused, {} dropped, {} watchdog holds, {:.0} bytes of image and camera info per frame",
        if ok { "DISABLED" } else { "FAULT" },
        r.periods,
        r.frames,
        r.whole_frames,
        r.periods_without_frame,
        r.commands,
        r.refused,
        r.dropped,
        r.holds,
        r.frame_bytes as f64 / r.frames.max(1) as f64
    );
    if !r.command_latency_s.is_empty() {
        let mut l = r.command_latency_s.clone();
        l.sort_by(f64::total_cmp);
        let at = |q: f64| l[((l.len() - 1) as f64 * q).round() as usize] * 1e3;
        eprintln!(
            "robot: from a frame's stamp to its command's arrival p50 {:.1} ms, p99 {:.1} ms over {} commands",
            at(0.5),
            at(0.99),
            l.len()
        );
    }
}
