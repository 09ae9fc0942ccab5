//! `ctwin campaign`: a scenario run N times with its `[randomize]`, sharded for a batch
//! scheduler if asked; `ctwin campaign merge` combines the shards.

use clap::{Args, Subcommand};
use ctwin_scenarios::campaign::report::{CampaignReport, merge};
use ctwin_scenarios::campaign::{CampaignPlan, Shard, run_campaign};
use ctwin_scenarios::scenario::parse_scenario;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `ctwin campaign`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct CampaignArgs {
    /// `merge`, or nothing to run a campaign.
    #[command(subcommand)]
    pub merge: Option<MergeCommand>,
    /// The scenario (TOML) to run; its `[randomize]` says what each run draws afresh, its
    /// `[campaign]` what a success is.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Runs in the whole campaign.
    #[arg(long)]
    pub runs: Option<u64>,
    /// Runs at the same time (default: this machine's cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only shard I of K (0 ≤ I < K): the runs i with i mod K = I. The same campaign, cut
    /// any way, merges into the same result.
    #[arg(long, value_name = "I/K")]
    pub shard: Option<String>,
    /// Output folder: campaign.json and runs/run-NNNNNN.json [default: runs/campaign/NAME].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// CI-sized runs (as `ctwin run --fast`).
    #[arg(long)]
    pub fast: bool,
    /// The control law of every arm of every run, over the file's (as `ctwin run --law`).
    #[arg(long, value_name = "NAME")]
    pub law: Option<String>,
    /// Keep the runs already in --out (of this same campaign) and run only the others: a
    /// campaign stopped part-way goes on.
    #[arg(long)]
    pub resume: bool,
}

/// `ctwin campaign merge`.
#[derive(Debug, Subcommand)]
pub enum MergeCommand {
    /// Combine shards' folders into one campaign.json (and runs/) in --out.
    Merge {
        /// The shards' output folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where the merged campaign goes.
        #[arg(long)]
        out: PathBuf,
    },
}

fn usage(message: String) -> anyhow::Result<ExitCode> {
    eprintln!("error: {message}");
    Ok(ExitCode::from(2))
}

/// Print a report's headline figures.
fn print_report(report: &CampaignReport, out: &std::path::Path) {
    let c = &report.campaign;
    println!(
        "campaign {} ({} runs{}{}; shards {}): {} of {} completed, success {} ({:.1} %; mean ε_P ≤ {:.3} mm and ε_R ≤ {:.3}°{})",
        c.scenario,
        c.runs,
        if c.fast { ", FAST (CI-sized)" } else { "" },
        c.law
            .as_ref()
            .map_or(String::new(), |l| format!(", law {l}")),
        report.shards.join(", "),
        report.runs_completed,
        c.runs,
        report.success.count,
        report.success.rate * 100.0,
        c.max_position_mm,
        c.max_rotation_deg,
        if report.runs_completed > 0 && report.missing_runs.is_empty() {
            ""
        } else {
            "; runs missing"
        }
    );
    println!("  | figure (worst arm per run) | p50 | p90 | p99 | max |");
    println!("  |---|---|---|---|---|");
    for (name, p) in &report.percentiles {
        match p {
            Some(p) => println!(
                "  | {name} | {:.3} | {:.3} | {:.3} | {:.3} |",
                p.p50, p.p90, p.p99, p.max
            ),
            None => println!("  | {name} | — | — | — | — |"),
        }
    }
    if let Some(p) = &report.timing.frames_per_wall_second {
        println!(
            "  | frames per wall second | {:.1} | {:.1} | {:.1} | {:.1} |",
            p.p50, p.p90, p.p99, p.max
        );
    }
    if let Some(f) = &report.faults {
        println!(
            "  faults: {} dropped, {} late, {} frozen, {} rows lost, {} flashed, {} servo_jv refused, {} measured_js timeouts; limit violations {}",
            f.frames_dropped,
            f.frames_late,
            f.frames_frozen,
            f.frames_rows_lost,
            f.frames_flashed,
            f.servo_refused,
            f.measured_timeouts,
            f.violations()
        );
    }
    for f in report.failures.iter().take(10) {
        println!("  run {} failed: {}", f.run, f.why);
    }
    if report.failures.len() > 10 {
        println!("  … and {} more failed runs", report.failures.len() - 10);
    }
    println!("  wrote {}", out.join("campaign.json").display());
}

/// Run `ctwin campaign`. Bad arguments or a bad scenario: exit 2. A merge with runs missing
/// writes what it has and exits 1.
pub fn campaign(args: &CampaignArgs) -> anyhow::Result<ExitCode> {
    if let Some(MergeCommand::Merge { dirs, out }) = &args.merge {
        let report = match merge(dirs, out) {
            Ok(r) => r,
            Err(e) => return usage(format!("{e:#}")),
        };
        print_report(&report, out);
        if !report.missing_runs.is_empty() {
            eprintln!(
                "error: {} of the campaign's {} runs are missing (first: run {})",
                report.missing_runs.len(),
                report.campaign.runs,
                report.missing_runs[0]
            );
            return Ok(ExitCode::from(1));
        }
        return Ok(ExitCode::SUCCESS);
    }
    let Some(path) = &args.scenario else {
        return usage("campaign needs --scenario FILE --runs N (or `campaign merge DIR…`)".into());
    };
    let Some(runs) = args.runs.filter(|n| *n > 0) else {
        return usage("--runs N (N ≥ 1) is required".into());
    };
    let shard = match args.shard.as_deref().map(Shard::parse).transpose() {
        Ok(s) => s.unwrap_or(Shard::WHOLE),
        Err(e) => return usage(format!("--shard: {e}")),
    };
    let jobs = match args.jobs {
        Some(0) => return usage("--jobs must be at least 1".into()),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let source = match ctwin_geometry::toml_location::read_file(path) {
        Ok(s) => s,
        Err(e) => return usage(e.to_string()),
    };
    let mut scenario = match parse_scenario(&source, path) {
        Ok(s) => s,
        Err(e) => return usage(e.to_string()),
    };
    if let Some(law) = &args.law
        && let Err(why) = scenario.set_law(law)
    {
        return usage(format!("--law: {why}"));
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/campaign").join(&scenario.name));
    let plan = CampaignPlan {
        runs,
        shard,
        jobs,
        fast: args.fast,
        resume: args.resume,
    };
    let todo = shard.runs(runs).len();
    eprintln!(
        "campaign {}: {todo} of {runs} runs (shard {shard}) on {jobs} jobs into {}{}",
        scenario.name,
        out.display(),
        if args.resume {
            " (resuming: the runs already there are kept)"
        } else {
            ""
        }
    );
    let report = run_campaign(&scenario, &source, &plan, &out, &|r, n, total| {
        let worst = r
            .arms
            .iter()
            .map(|a| a.position_mm_mean)
            .fold(f64::NAN, f64::max);
        eprintln!(
            "  [{n}/{total}] run {}: {} (ε_P {:.3} mm, {:.1} s)",
            r.run,
            if r.success {
                "ok".to_string()
            } else {
                format!("FAILED: {}", r.failure.as_deref().unwrap_or("?"))
            },
            worst,
            r.timing.wall_s
        );
    })?;
    print_report(&report, &out);
    Ok(ExitCode::SUCCESS)
}
