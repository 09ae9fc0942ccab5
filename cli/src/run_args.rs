//! What `ctwin run` is told, and what its exit status says: shared by the single run, the
//! suite and `ctwin serve`, below all three.

use clap::Args;
use std::path::PathBuf;

/// The namespace of `ctwin serve` and `ctwin run --robot` unless told otherwise.
pub const DEFAULT_NAMESPACE: &str = "ctwin";

/// Arguments of `ctwin run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The scenario file (TOML; see `scenarios/scenarios/`).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Output folder (summary.json).
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// A CI-sized run: the cube at a quarter of its size, a hold at half its length. Labelled
    /// as such in the output.
    #[arg(long)]
    pub fast: bool,
    /// Run the identical control cycle on a robot process over Zenoh at this endpoint
    /// (`tcp/127.0.0.1:7447`, e.g. a `ctwin serve` of the same scenario) instead of the
    /// in-process twin. No robot there, or a robot lost mid-run, exits with 3.
    #[arg(long, value_name = "ENDPOINT")]
    pub robot: Option<String>,
    /// The robot's ROS namespace (with `--robot`).
    #[arg(long, default_value = DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// The ROS domain (with `--robot`).
    #[arg(long, default_value_t = 0)]
    pub domain: u32,
    /// The robot-connection file (with `--robot`; TOML, see docs/robot.md): peer or client
    /// mode, the arms' namespaces, joint names and commands, the cameras' topics, pairing and
    /// calibration. It replaces `--namespace` and `--domain`.
    #[arg(long, value_name = "FILE", requires = "robot", conflicts_with_all = ["namespace", "domain"])]
    pub robot_config: Option<PathBuf>,
    /// The control law of every arm, over the scenario's `[control] law`: `paper_pd` (eq. 9),
    /// `tracking`, or a registered controller's name. On the Table I suite, `tracking` adds
    /// ctwin's tracking law as a column beside the paper's law.
    #[arg(long, value_name = "NAME")]
    pub law: Option<String>,
}

/// Exit status of a run whose robot was not found or was lost.
pub const EXIT_ROBOT: u8 = 3;

/// Exit status of a run that ended but did not converge: a closed-loop arm's vision was
/// rejected in too many frames, or its mode switched back and forth (`summary.json`'s
/// `converged` and each arm's `convergence` say which, with the counts).
pub const EXIT_NOT_CONVERGED: u8 = 4;
