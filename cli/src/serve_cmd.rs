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
        let setups = ctwin_scenarios::runner::arm_setups(&spec)?;
        let answer = ctwin_scenarios::runner::serve::ResetAnswer::of(
            &spec,
            &setups,
            ctwin_controller::driver::Timestamp(0),
            true,
        );
        println!("{}", serde_json::to_string(&answer)?);
        return Ok(ExitCode::SUCCESS);
    }
    let arm_names: Vec<String> = spec.arms.iter().map(|a| a.name.clone()).collect();
    let usage = |e: &dyn std::fmt::Display| {
        eprintln!("error: {e}");
        Ok(ExitCode::from(2))
    };
    let file = match args
        .robot_config
        .as_deref()
        .map(load_robot_config)
        .transpose()
    {
        Ok(f) => f,
        Err(e) => return usage(&e),
    };
    let layout = match &file {
        Some(c) => ctwin_hil::layout::RobotLayout::configured(c, &arm_names),
        None => RobotLayout::new(&args.namespace, arm_names.clone()),
    };
    let layout = match layout {
        Ok(l) if args.compressed => l.with_compressed_images(),
        Ok(l) => l,
        Err(e) => return usage(&e),
    };
    let config = file.clone().unwrap_or_default();
    let encoding = match args.encoding.as_deref().map(Encoding::parse).transpose() {
        Ok(e) => e.unwrap_or(config.camera.encoding),
        Err(e) => return usage(&e),
    };
    let domain = if file.is_some() {
        config.transport.domain
    } else {
        args.domain
    };
    let (endpoints, where_) = match (config.transport.mode, &args.connect) {
        (TransportMode::Client, Some(router)) => (
            Endpoints {
                listen: Vec::new(),
                connect: vec![router.clone()],
            },
            format!("through the router at {router}"),
        ),
        (TransportMode::Client, None) => {
            return usage(&"client mode connects to a router: give --connect ENDPOINT");
        }
        (TransportMode::Peer, Some(_)) => {
            return usage(
                &"--connect is for client mode ([transport] mode = \"client\"); a peer robot --listen s",
            );
        }
        (TransportMode::Peer, None) => (
            Endpoints {
                listen: vec![args.listen.clone()],
                connect: Vec::new(),
            },
            format!("on {}", args.listen),
        ),
    };
    if args.topics {
        for (name, ty, hash, from) in layout.table() {
            let key = ctwin_hil::keys::Topic {
                name: name.clone(),
                ros_type: ty,
                hash,
            }
            .key_expr(domain);
            println!("{name}\t{ty}\t{from}\t{key}");
        }
        return Ok(ExitCode::SUCCESS);
    }
    if let (Some(clock), Some(rate)) = (spec.camera_clock, config.camera.rate_hz) {
        return usage(&format!(
            "the camera's rate is set twice: the scenario's [camera] rate_hz = {:.3} (its own clock) and the robot-connection file's [camera] rate_hz = {rate}; keep one",
            1.0 / clock.period
        ));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;
    let server_config = ServerConfig {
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
    eprintln!(
        "serving the twin of {} ({} arm{}) {where_} as {} (domain {domain}, {encoding}, {}{}, seed {}, zid {}); Ctrl-C to stop",
        scenario.name,
        spec.arms.len(),
        if spec.arms.len() == 1 { "" } else { "s" },
        server.layout().namespace(),
        if config.camera.lock_step {
            "lock-step"
        } else {
            "free-running"
        },
        if args.tracker { ", tracker on" } else { "" },
        spec.seed,
        server.zid()
    );
    let result = server.run(&mut robot, &stop);
    let r = server.report();
    eprintln!(
        "robot {}: {} periods, {} frames ({} whole), {} periods without a frame, {} commands, {} refused, {} dropped, {} watchdog holds, {:.0} bytes of image and camera info per frame",
        if result.is_ok() { "DISABLED" } else { "FAULT" },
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
    result?;
    Ok(ExitCode::SUCCESS)
}
