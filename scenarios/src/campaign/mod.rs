//! Monte-Carlo campaigns (`ctwin campaign`): a scenario run N times with what its
//! `[randomize]` declares drawn afresh per run, on every local core, one summary per run and a
//! `campaign.json` of success rate and percentiles.
//!
//! A campaign scales to a batch scheduler unchanged: run `i`'s draws depend only on the
//! scenario's seed and `i` ([`draw`]), so `--shard I/K` runs the indices `i ≡ I (mod K)` on one
//! machine, and [`report::merge`] combines the shards' folders into the campaign.json one
//! machine would have written (everything but the `timing` section, which is wall clock).

pub mod draw;
pub mod report;

use crate::record::LoopRecord;
use crate::scenario::Scenario;
use crate::stats::{following_error, following_error_max, vision_error};
use ctwin_controller::control::Mode;
use report::{ArmResult, CampaignId, RunResult, RunTiming, SutureResult};
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Which part of a campaign one machine runs: the runs `i` with `i mod count == index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard (0-based, below `count`).
    pub index: u64,
    /// How many shards the campaign is cut into.
    pub count: u64,
}

impl Shard {
    /// The whole campaign.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// `"I/K"`, 0 ≤ I < K (a Slurm array's `SLURM_ARRAY_TASK_ID`, a Kubernetes Indexed Job's
    /// `JOB_COMPLETION_INDEX`).
    pub fn parse(text: &str) -> Result<Self, String> {
        let (i, k) = text
            .split_once('/')
            .ok_or_else(|| format!("expected I/K (e.g. 0/4), got {text:?}"))?;
        let index: u64 = i
            .trim()
            .parse()
            .map_err(|_| format!("shard index {i:?} is not a whole number"))?;
        let count: u64 = k
            .trim()
            .parse()
            .map_err(|_| format!("shard count {k:?} is not a whole number"))?;
        if count == 0 || index >= count {
            return Err(format!(
                "expected 0 ≤ I < K, got {index}/{count} (shards count from 0)"
            ));
        }
        Ok(Self { index, count })
    }

    /// This shard's run indices of a campaign of `runs`.
    pub fn runs(&self, runs: u64) -> Vec<u64> {
        (self.index..runs).step_by(self.count as usize).collect()
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// How to run a campaign.
#[derive(Clone, Copy, Debug)]
pub struct CampaignPlan {
    /// Runs in the whole campaign.
    pub runs: u64,
    /// This machine's part.
    pub shard: Shard,
    /// Runs at the same time.
    pub jobs: usize,
    /// CI-sized runs (`ctwin run --fast`).
    pub fast: bool,
    /// Keep the runs already in the output folder (a campaign stopped part-way goes on
    /// where it stopped); the folder must be of this campaign.
    pub resume: bool,
}

/// Run one drawn scenario and reduce it to its result.
fn run_one(scenario: &Scenario, run: u64, drawn: draw::Drawn, fast: bool) -> RunResult {
    let started = std::time::Instant::now();
    let mut s = scenario.clone();
    // A campaign keeps summaries only: no recording, no plots.
    s.output.mcap = false;
    s.output.plots = false;
    let spec = s.loop_spec(fast, None);
    let outcome = crate::runner::run(&spec);
    let wall = started.elapsed().as_secs_f64();
    match outcome {
        Ok(record) => result_of(&s, run, drawn, &record, wall),
        Err(e) => RunResult {
            run,
            drawn,
            arms: Vec::new(),
            suture: None,
            faults: None,
            success: false,
            failure: Some(format!("the run failed: {e:#}")),
            timing: RunTiming {
                wall_s: wall,
                frames_per_wall_second: None,
            },
        },
    }
}

/// A finished run's figures and whether it meets the scenario's criterion.
fn result_of(
    s: &Scenario,
    run: u64,
    drawn: draw::Drawn,
    record: &LoopRecord,
    wall: f64,
) -> RunResult {
    let settle = s.settle_frames();
    let arms: Vec<ArmResult> = record
        .arms
        .iter()
        .map(|a| {
            let path = &a.samples[settle.min(a.samples.len().saturating_sub(1))..];
            let (p, r) = following_error(path);
            let (vp, vr) = vision_error(&a.samples);
            let [pmax, rmax] = following_error_max(path);
            let count = |m: Mode| a.samples.iter().filter(|x| x.mode == m).count();
            ArmResult {
                name: a.name.clone(),
                position_mm_mean: p[0] * 1e3,
                position_mm_max: pmax * 1e3,
                rotation_deg_mean: r[0].to_degrees(),
                rotation_deg_max: rmax.to_degrees(),
                vision_mm_mean: vp[0].is_finite().then_some(vp[0] * 1e3),
                vision_deg_mean: vr[0].is_finite().then_some(vr[0].to_degrees()),
                frames_with_vision: a.samples.iter().filter(|x| x.vision.is_some()).count(),
                predicted_frames: count(Mode::Predicted),
                open_loop_frames: count(Mode::OpenLoop),
            }
        })
        .collect();
    let c = &s.success;
    let mut failure = arms
        .iter()
        .find(|a| {
            !(a.position_mm_mean <= c.max_position * 1e3
                && a.rotation_deg_mean <= c.max_rotation.to_degrees())
        })
        .map(|a| {
            format!(
                "arm {}: mean ε_P {:.3} mm / ε_R {:.3}° beyond {:.3} mm / {:.3}°",
                a.name,
                a.position_mm_mean,
                a.rotation_deg_mean,
                c.max_position * 1e3,
                c.max_rotation.to_degrees()
            )
        });
    let suture = record.suture.as_ref().map(|r| SutureResult {
        success: r.outcome.success,
        reason: r.outcome.reason.map(|f| format!("{f:?}")),
        completion_s: r.outcome.completion_s,
        entry_error_mm: r.outcome.entry_error_mm,
        exit_error_mm: r.outcome.exit_error_mm,
        tissue_tear_mm: r.outcome.tissue_tear_mm,
        handoff_peak_force_n: r.outcome.handoff_peak_force_n,
    });
    if let Some(st) = suture.as_ref().filter(|st| !st.success) {
        failure = Some(format!(
            "suture failed: {}",
            st.reason.as_deref().unwrap_or("not completed")
        ));
    } else if let Some(st) = suture
        .as_ref()
        .filter(|st| st.tissue_tear_mm * 1e-3 > c.max_tear)
    {
        failure = Some(format!(
            "suture failed: tissue torn {:.3} mm beyond {:.3} mm",
            st.tissue_tear_mm,
            c.max_tear * 1e3
        ));
    }
    RunResult {
        run,
        drawn,
        arms,
        suture,
        faults: record.faults.clone(),
        success: failure.is_none(),
        failure,
        timing: RunTiming {
            wall_s: wall,
            frames_per_wall_second: Some(1.0 / record.wall_per_frame),
        },
    }
}

/// The runs of this shard (`todo`) that a stopped campaign left in `out`, which must be of
/// campaign `id`; none when `out` holds no campaign yet.
fn resumed_runs(out: &Path, id: &CampaignId, todo: &[u64]) -> anyhow::Result<Vec<RunResult>> {
    if !out.join("campaign.json").exists() {
        return Ok(Vec::new());
    }
    let (report, runs) = report::read_folder(out)?;
    anyhow::ensure!(
        report.campaign == *id,
        "--resume: {} holds another campaign ({} runs of {} [{}]); give another --out",
        out.display(),
        report.campaign.runs,
        report.campaign.scenario,
        report.campaign.scenario_hash
    );
    Ok(runs.into_iter().filter(|r| todo.contains(&r.run)).collect())
}

/// Run this shard of a campaign into `out` (`runs/run-NNNNNN.json` per run, then
/// `campaign.json`), calling `on_run` as each run ends. Returns the shard's report.
pub fn run_campaign(
    scenario: &Scenario,
    source: &str,
    plan: &CampaignPlan,
    out: &Path,
    on_run: &(dyn Fn(&RunResult, usize, usize) + Sync),
) -> anyhow::Result<report::CampaignReport> {
    let randomize = scenario.randomize.clone().unwrap_or_default();
    let id = CampaignId::new(scenario, source, plan.runs, plan.fast);
    let runs_dir = out.join("runs");
    std::fs::create_dir_all(&runs_dir)?;
    let mut todo = plan.shard.runs(plan.runs);
    let shards = vec![plan.shard.to_string()];
    let kept = if plan.resume {
        resumed_runs(out, &id, &todo)?
    } else {
        Vec::new()
    };
    todo.retain(|run| !kept.iter().any(|r| r.run == *run));
    // campaign.json from the start and after every run: a shard stopped part-way (a
    // preempted batch job) still merges, its missing runs listed.
    report::CampaignReport::new(id.clone(), shards.clone(), kept.clone()).write(out)?;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let mut results = kept;
    results.reserve(todo.len());
    let results = Mutex::new(results);
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..plan.jobs.max(1).min(todo.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&run) = todo.get(k) else { break };
                    let result = match draw::draw(scenario, &randomize, run) {
                        Ok((s, drawn)) => run_one(&s, run, drawn, plan.fast),
                        Err(e) => RunResult::failed(run, format!("the draw failed: {e:#}")),
                    };
                    if let Err(e) = report::write_run(&runs_dir, &result) {
                        first_error
                            .lock()
                            .unwrap_or_else(|p| p.into_inner())
                            .get_or_insert(e);
                        break;
                    }
                    let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                    on_run(&result, n, todo.len());
                    let mut all = results.lock().unwrap_or_else(|p| p.into_inner());
                    all.push(result);
                    let so_far =
                        report::CampaignReport::new(id.clone(), shards.clone(), all.clone());
                    if let Err(e) = so_far.write(out) {
                        first_error
                            .lock()
                            .unwrap_or_else(|p| p.into_inner())
                            .get_or_insert(e);
                        break;
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    let results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    let report = report::CampaignReport::new(id, shards, results);
    report.write(out)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_partition_the_runs() {
        assert_eq!(Shard::parse("2/4"), Ok(Shard { index: 2, count: 4 }));
        for bad in ["4/4", "1", "a/2", "0/0", "-1/3", "1/x"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let mut all: Vec<u64> = (0..3)
            .flat_map(|i| Shard { index: i, count: 3 }.runs(10))
            .collect();
        all.sort();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        assert_eq!(Shard { index: 1, count: 3 }.runs(10), vec![1, 4, 7]);
    }
}
