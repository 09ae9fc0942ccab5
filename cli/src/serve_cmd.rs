//! `ctwin serve`: the twin as a robot process over Zenoh (ROS 2 rmw_zenoh keys, CDR, CRTK
//! names), until Ctrl-C.

use clap::Args;
use ctwin_hil::layout::RobotLayout;
use ctwin_hil::node::Endpoints;
use ctwin_hil::server::{RobotServer, ServerConfig};
use ctwin_scenarios::runner::serve::TwinRobot;
use ctwin_scenarios::scenario::load_scenario;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The namespace of `ctwin serve` and `ctwin run --robot` unless told otherwise.
pub const DEFAULT_NAMESPACE: &str = "ctwin";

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
    let spec = scenario.loop_spec(args.fast, None);
    let layout = match RobotLayout::new(
        &args.namespace,
        spec.arms.iter().map(|a| a.name.clone()).collect(),
    ) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if args.topics {
        for (name, ty, hash, from) in layout.table() {
            let key = ctwin_hil::keys::Topic {
                name: name.clone(),
                ros_type: ty,
                hash,
            }
            .key_expr(args.domain);
            println!("{name}\t{ty}\t{from}\t{key}");
        }
        return Ok(ExitCode::SUCCESS);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))?;
    let config = ServerConfig {
        domain: args.domain,
        ..ServerConfig::default()
    };
    let mut server = match RobotServer::new(
        &Endpoints {
            listen: vec![args.listen.clone()],
            connect: Vec::new(),
        },
        layout,
        config,
    ) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(crate::run_cmd::EXIT_ROBOT));
        }
    };
    let mut robot = TwinRobot::new(&spec)?;
    eprintln!(
        "serving the twin of {} ({} arm{}) on {} as {} (domain {}, zid {}); Ctrl-C to stop",
        scenario.name,
        spec.arms.len(),
        if spec.arms.len() == 1 { "" } else { "s" },
        args.listen,
        server.layout().namespace(),
        args.domain,
        server.zid()
    );
    let result = server.run(&mut robot, &stop);
    let r = server.report();
    eprintln!(
        "robot {}: {} periods, {} frames ({} whole), {} commands, {} refused, {} dropped, {} watchdog holds, {:.0} bytes of image and camera info per frame",
        if result.is_ok() { "DISABLED" } else { "FAULT" },
        r.periods,
        r.frames,
        r.whole_frames,
        r.commands,
        r.refused,
        r.dropped,
        r.holds,
        r.frame_bytes as f64 / r.frames.max(1) as f64
    );
    result?;
    Ok(ExitCode::SUCCESS)
}
