//! The `ctwin` command line: argument parsing, the subcommands, progress and plots. The
//! libraries below do the work; this crate turns flags (mm, degrees) into their calls and
//! their results into text, JSON, PNG plots and exit codes.
#![deny(missing_docs)]

mod args;
mod campaign_cmd;
mod eval_cmd;
mod identify_cmd;
mod json;
mod kinematics_cmd;
mod markers_cmd;
mod plots;
mod profile;
mod render_cmd;
mod replay_cmd;
mod rig_cmd;
mod run_args;
mod run_cmd;
mod run_summary;
mod runtime_dir;
mod sandbox_cmd;
mod serve_cmd;
mod sim_cmd;
mod single_run;
mod suite_cmd;
mod track_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Digital twin of continuum surgical manipulators under vision-based pose control.
#[derive(Debug, Parser)]
#[command(name = "ctwin", version, about, propagate_version = true)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands of `ctwin`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Forward kinematics of a configuration: every frame and the sampled centre line (JSON).
    Fk(kinematics_cmd::FkArgs),
    /// Inverse kinematics of a tip pose in the trocar frame (JSON).
    Ik(kinematics_cmd::IkArgs),
    /// Print a stereo rig (the default one, or a validated rig file) as TOML, or its
    /// calibration messages (K, D, R, P) as JSON.
    Rig(rig_cmd::RigArgs),
    /// Solve the statics of one rod from a spec file (SI units) and print its tip, base wrench
    /// and centre line.
    Rod(sim_cmd::RodArgs),
    /// Solve the simulated arm at a configuration under a tip load and compare it with the
    /// constant-curvature model.
    SimArm(sim_cmd::SimArmArgs),
    /// Wrist-marker design: generate the catalog, write textures and printable sheets.
    Markers(markers_cmd::MarkersArgs),
    /// Render one stereo frame of a scene file: left.png, right.png and truth.json.
    Render(render_cmd::RenderArgs),
    /// Run a closed-loop (or open-loop) scenario on the twin and print its summary.
    Run(run_cmd::RunArgs),
    /// Run a scenario N times with what its `[randomize]` declares drawn afresh per run (on
    /// every core, or one shard of a batch job); `campaign merge` combines shards.
    Campaign(campaign_cmd::CampaignArgs),
    /// Serve a scenario's twin as a robot process over Zenoh (ROS 2 rmw_zenoh keys, CDR
    /// messages, CRTK topic names) until Ctrl-C.
    Serve(serve_cmd::ServeArgs),
    /// Re-run the identical tracker and controllers on a recorded run (MCAP) and compare.
    Replay(replay_cmd::ReplayArgs),
    /// Estimate the camera registration and the plant's parameters from recorded runs (MCAP),
    /// and write them as a plant file scenarios can run.
    Identify(identify_cmd::IdentifyArgs),
    /// Track wrist markers in one stereo pair of images (`ll_T_wm` per marker).
    Track(track_cmd::TrackArgs),
    /// Evaluate a component on rendered frames (`ctwin eval tracker`).
    Eval(eval_cmd::EvalArgs),
    /// An interactive window onto the live twin: drag the target, hang a load, hide the
    /// marker, flip to open loop, watch the tracker and the errors, record to MCAP.
    Sandbox(sandbox_cmd::SandboxArgs),
}

/// Parse the process arguments and run; bad arguments print one line and exit with 2.
pub fn main_entry() -> ExitCode {
    runtime_dir::ensure();
    if !profile::from_env() {
        ctwin_hil::node::log_from_env();
    }
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return usage_error(e),
    };
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn usage_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            ExitCode::SUCCESS
        }
        _ => {
            eprintln!("{}", one_line(&e.to_string()));
            ExitCode::from(2)
        }
    }
}

/// The first line of clap's message, joined with the next when it ends in a colon (clap lists
/// missing arguments on the following lines).
fn one_line(text: &str) -> String {
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    let first = lines
        .next()
        .unwrap_or("error: invalid arguments")
        .to_string();
    match (first.ends_with(':'), lines.next()) {
        (true, Some(next)) if !next.starts_with("Usage") => format!("{first} {next}"),
        _ => first,
    }
}

/// Run a parsed command line, printing to stdout; returns the process exit code.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Fk(args) => kinematics_cmd::fk(&args),
        Command::Ik(args) => kinematics_cmd::ik(&args),
        Command::Rig(args) => rig_cmd::rig(&args),
        Command::Rod(args) => sim_cmd::rod(&args),
        Command::SimArm(args) => sim_cmd::sim_arm(&args),
        Command::Markers(args) => markers_cmd::markers(&args),
        Command::Render(args) => render_cmd::render(&args),
        Command::Campaign(args) => campaign_cmd::campaign(&args),
        Command::Eval(args) => eval_cmd::run(args),
        Command::Track(args) => track_cmd::track(&args),
        Command::Run(args) => run_cmd::run(&args),
        Command::Replay(args) => replay_cmd::run(&args),
        Command::Identify(args) => identify_cmd::run(&args),
        Command::Serve(args) => serve_cmd::run(&args),
        Command::Sandbox(args) => sandbox_cmd::run(&args),
    }
}
