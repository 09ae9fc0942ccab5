//! A campaign's files: one `runs/run-NNNNNN.json` per run and `campaign.json` (success rate,
//! percentiles), and the merge of shards' folders into one campaign.

use super::draw::Drawn;
use crate::record::FaultCounts;
use crate::scenario::{Scenario, SuccessCriterion};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Which campaign a folder belongs to: shards merge only when these agree.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignId {
    /// The scenario's name.
    pub scenario: String,
    /// XXH3-64 of the scenario file's text (hex): the same file, not only the same name.
    pub scenario_hash: String,
    /// Runs in the whole campaign.
    pub runs: u64,
    /// CI-sized runs.
    pub fast: bool,
    /// The control law every arm ran under (`ctwin campaign --law` or the file's); campaigns
    /// written before there was a choice read as `None` (the paper's).
    #[serde(default)]
    pub law: Option<String>,
    /// Success: the largest mean ε_P (mm) and ε_R (°) of any arm.
    pub max_position_mm: f64,
    /// See `max_position_mm`.
    pub max_rotation_deg: f64,
}

impl CampaignId {
    /// The campaign of `runs` runs of `scenario` (whose file reads `source`).
    pub fn new(scenario: &Scenario, source: &str, runs: u64, fast: bool) -> Self {
        let SuccessCriterion {
            max_position,
            max_rotation,
            // A suture's bound, in the scenario file and so in its hash.
            max_tear: _,
        } = scenario.success;
        Self {
            scenario: scenario.name.clone(),
            scenario_hash: format!("{:016x}", xxhash_rust::xxh3::xxh3_64(source.as_bytes())),
            runs,
            fast,
            law: scenario.law(),
            max_position_mm: max_position * 1e3,
            max_rotation_deg: max_rotation.to_degrees(),
        }
    }
}

/// One arm's figures of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmResult {
    /// The arm.
    pub name: String,
    /// Mean ε_P over the path (mm).
    pub position_mm_mean: f64,
    /// Largest ε_P over the path (mm).
    pub position_mm_max: f64,
    /// Mean ε_R over the path (°).
    pub rotation_deg_mean: f64,
    /// Largest ε_R over the path (°).
    pub rotation_deg_max: f64,
    /// Mean vision error (mm), when vision ever came.
    pub vision_mm_mean: Option<f64>,
    /// Mean vision error (°).
    pub vision_deg_mean: Option<f64>,
    /// Frames with a vision pose.
    pub frames_with_vision: usize,
    /// Frames predicted.
    pub predicted_frames: usize,
    /// Frames in open loop.
    pub open_loop_frames: usize,
}

/// A suture run's outcome.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SutureResult {
    /// The needle is through.
    pub success: bool,
    /// Why not.
    pub reason: Option<String>,
    /// When it was done (s).
    pub completion_s: Option<f64>,
    /// The puncture's distance from the planned entry (mm).
    #[serde(default)]
    pub entry_error_mm: Option<f64>,
    /// The exit's distance from the planned exit (mm).
    #[serde(default)]
    pub exit_error_mm: Option<f64>,
    /// The grape's damage: tear and bruise (mm).
    #[serde(default)]
    pub tissue_tear_mm: f64,
    /// Peak force between the grips over the hand-over (N).
    #[serde(default)]
    pub handoff_peak_force_n: Option<f64>,
}

/// Wall-clock figures: they differ between machines and runs, so they are kept apart.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunTiming {
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Frames per wall second.
    pub frames_per_wall_second: Option<f64>,
}

/// One run of a campaign.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Its index in the campaign.
    pub run: u64,
    /// What it drew.
    pub drawn: Drawn,
    /// Per arm.
    pub arms: Vec<ArmResult>,
    /// The suture's outcome, for a suture.
    pub suture: Option<SutureResult>,
    /// The injected faults and the limit checks, for a scenario with `[faults]`.
    pub faults: Option<FaultCounts>,
    /// Whether it meets the criterion.
    pub success: bool,
    /// Why not.
    pub failure: Option<String>,
    /// Wall clock.
    pub timing: RunTiming,
}

impl RunResult {
    /// A run that never ran.
    pub fn failed(run: u64, why: String) -> Self {
        Self {
            run,
            drawn: Drawn::default(),
            arms: Vec::new(),
            suture: None,
            faults: None,
            success: false,
            failure: Some(why),
            timing: RunTiming {
                wall_s: 0.0,
                frames_per_wall_second: None,
            },
        }
    }

    /// The run without its wall-clock figures: what must agree between machines.
    pub fn deterministic_part(&self) -> Self {
        Self {
            timing: RunTiming {
                wall_s: 0.0,
                frames_per_wall_second: None,
            },
            ..self.clone()
        }
    }
}

/// p50, p90, p99 and the largest value (nearest rank).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// How many values.
    pub n: usize,
}

impl Percentiles {
    /// Of `values` (non-finite ones are left out); `None` when none is left.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let rank = |p: f64| v[((p / 100.0 * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Self {
            p50: rank(50.0),
            p90: rank(90.0),
            p99: rank(99.0),
            max: v[v.len() - 1],
            n: v.len(),
        })
    }
}

/// Success count and rate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuccessRate {
    /// Runs that met the criterion.
    pub count: usize,
    /// Over the runs completed.
    pub rate: f64,
}

/// A failed run, in one line.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// Its index.
    pub run: u64,
    /// Why.
    pub why: String,
}

/// The campaign's wall-clock figures (not deterministic).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignTiming {
    /// Frames per wall second over the runs.
    pub frames_per_wall_second: Option<Percentiles>,
    /// Sum of the runs' wall times (s).
    pub run_wall_s_total: f64,
}

/// `campaign.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignReport {
    /// Which campaign.
    pub campaign: CampaignId,
    /// The shards it was made of (`"I/K"`).
    pub shards: Vec<String>,
    /// Runs whose summaries are here.
    pub runs_completed: usize,
    /// Runs of the campaign missing from it (a shard not yet merged, or lost).
    pub missing_runs: Vec<u64>,
    /// The runs meeting the criterion.
    pub success: SuccessRate,
    /// Percentiles over runs (each run's worst arm): mean and largest ε_P (mm), ε_R (°), and
    /// the mean vision error (mm, °).
    pub percentiles: BTreeMap<String, Option<Percentiles>>,
    /// Every run that did not succeed.
    pub failures: Vec<Failure>,
    /// How many failed for each kind of reason.
    #[serde(default)]
    pub failure_reasons: BTreeMap<String, usize>,
    /// Fault counts and limit violations summed over the runs (with `[faults]`).
    pub faults: Option<FaultCounts>,
    /// Wall clock.
    pub timing: CampaignTiming,
}

impl CampaignReport {
    /// The report of `results` (any order) of campaign `id`.
    pub fn new(id: CampaignId, mut shards: Vec<String>, mut results: Vec<RunResult>) -> Self {
        results.sort_by_key(|r| r.run);
        shards.sort();
        shards.dedup();
        let have: std::collections::BTreeSet<u64> = results.iter().map(|r| r.run).collect();
        let missing_runs: Vec<u64> = (0..id.runs).filter(|i| !have.contains(i)).collect();
        let worst = |f: &dyn Fn(&ArmResult) -> Option<f64>| {
            results
                .iter()
                .filter(|r| !r.arms.is_empty())
                .map(|r| r.arms.iter().filter_map(f).fold(f64::NAN, f64::max))
                .collect::<Vec<f64>>()
        };
        let mut percentiles = BTreeMap::new();
        type Metric<'a> = (&'a str, &'a dyn Fn(&ArmResult) -> Option<f64>);
        let metrics: [Metric<'_>; 6] = [
            ("position_mm_mean", &|a| Some(a.position_mm_mean)),
            ("position_mm_max", &|a| Some(a.position_mm_max)),
            ("rotation_deg_mean", &|a| Some(a.rotation_deg_mean)),
            ("rotation_deg_max", &|a| Some(a.rotation_deg_max)),
            ("vision_mm_mean", &|a| a.vision_mm_mean),
            ("vision_deg_mean", &|a| a.vision_deg_mean),
        ];
        for (name, f) in metrics {
            percentiles.insert(name.to_string(), Percentiles::of(worst(f)));
        }
        type SutureMetric<'a> = (&'a str, &'a dyn Fn(&SutureResult) -> Option<f64>);
        let suture_metrics: [SutureMetric<'_>; 4] = [
            ("suture_entry_mm", &|s| s.entry_error_mm),
            ("suture_exit_mm", &|s| s.exit_error_mm),
            ("suture_tear_mm", &|s| Some(s.tissue_tear_mm)),
            ("suture_handoff_peak_n", &|s| s.handoff_peak_force_n),
        ];
        if results.iter().any(|r| r.suture.is_some()) {
            for (name, f) in suture_metrics {
                let values = results.iter().filter_map(|r| r.suture.as_ref().and_then(f));
                percentiles.insert(name.to_string(), Percentiles::of(values));
            }
        }
        let mut failure_reasons = BTreeMap::new();
        for r in results.iter().filter(|r| !r.success) {
            let why = r.failure.as_deref().unwrap_or("unknown");
            // The reason's kind: up to its first detail (a brace, a parenthesis or a number).
            let end = why
                .char_indices()
                .find(|(_, c)| matches!(c, '{' | '(') || c.is_ascii_digit())
                .map_or(why.len(), |(i, _)| i);
            let kind = why[..end].trim().to_string();
            *failure_reasons.entry(kind).or_insert(0usize) += 1;
        }
        let count = results.iter().filter(|r| r.success).count();
        let faults = results
            .iter()
            .filter_map(|r| r.faults.as_ref())
            .fold(None, |acc: Option<FaultCounts>, f| {
                Some(acc.map_or_else(|| f.clone(), |a| a.plus(f)))
            });
        Self {
            shards,
            runs_completed: results.len(),
            missing_runs,
            success: SuccessRate {
                count,
                rate: if results.is_empty() {
                    0.0
                } else {
                    count as f64 / results.len() as f64
                },
            },
            percentiles,
            failures: results
                .iter()
                .filter(|r| !r.success)
                .map(|r| Failure {
                    run: r.run,
                    why: r.failure.clone().unwrap_or_default(),
                })
                .collect(),
            failure_reasons,
            faults,
            timing: CampaignTiming {
                frames_per_wall_second: Percentiles::of(
                    results
                        .iter()
                        .filter_map(|r| r.timing.frames_per_wall_second),
                ),
                run_wall_s_total: results.iter().map(|r| r.timing.wall_s).sum(),
            },
            campaign: id,
        }
    }

    /// Write `out/campaign.json`.
    pub fn write(&self, out: &Path) -> anyhow::Result<PathBuf> {
        let path = out.join("campaign.json");
        std::fs::write(&path, serde_json::to_string_pretty(self)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(path)
    }

    /// The report without its wall-clock part and shard list: what the same campaign gives
    /// whatever the sharding.
    pub fn deterministic_part(&self) -> Self {
        Self {
            shards: Vec::new(),
            timing: CampaignTiming {
                frames_per_wall_second: None,
                run_wall_s_total: 0.0,
            },
            ..self.clone()
        }
    }
}

/// The file of run `run` in a `runs/` folder.
pub fn run_file(runs_dir: &Path, run: u64) -> PathBuf {
    runs_dir.join(format!("run-{run:06}.json"))
}

/// Write one run's summary.
pub fn write_run(runs_dir: &Path, result: &RunResult) -> anyhow::Result<()> {
    let path = run_file(runs_dir, result.run);
    std::fs::write(&path, serde_json::to_string_pretty(result)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

/// Read a campaign folder: its `campaign.json` and every `runs/run-*.json`.
pub fn read_folder(dir: &Path) -> anyhow::Result<(CampaignReport, Vec<RunResult>)> {
    let path = dir.join("campaign.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{}: not a campaign folder (no campaign.json)",
            dir.display()
        )
    })?;
    let report: CampaignReport = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a ctwin campaign.json", path.display()))?;
    let mut runs = Vec::new();
    let runs_dir = dir.join("runs");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&runs_dir)
        .with_context(|| format!("{}: no runs/ folder", dir.display()))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("run-") && n.ends_with(".json"))
        })
        .collect();
    names.sort();
    for p in names {
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let r: RunResult = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a campaign run summary", p.display()))?;
        if r.run >= report.campaign.runs {
            anyhow::bail!(
                "{}: run {} is outside the campaign's {} runs",
                p.display(),
                r.run,
                report.campaign.runs
            );
        }
        runs.push(r);
    }
    Ok((report, runs))
}

/// Combine shards' folders into `out` (its `runs/` and `campaign.json`). The folders must be
/// of one campaign; a run found twice must agree (up to wall clock).
pub fn merge(dirs: &[PathBuf], out: &Path) -> anyhow::Result<CampaignReport> {
    anyhow::ensure!(!dirs.is_empty(), "no campaign folders to merge");
    let mut id: Option<(CampaignId, PathBuf)> = None;
    let mut shards = Vec::new();
    let mut by_run: BTreeMap<u64, (RunResult, PathBuf)> = BTreeMap::new();
    for dir in dirs {
        let (report, runs) = read_folder(dir)?;
        match &id {
            None => id = Some((report.campaign.clone(), dir.clone())),
            Some((first, first_dir)) if *first != report.campaign => anyhow::bail!(
                "{} is of another campaign than {} ({} runs of {} [{}] against {} runs of {} [{}])",
                dir.display(),
                first_dir.display(),
                report.campaign.runs,
                report.campaign.scenario,
                report.campaign.scenario_hash,
                first.runs,
                first.scenario,
                first.scenario_hash
            ),
            Some(_) => {}
        }
        shards.extend(report.shards);
        for r in runs {
            match by_run.get(&r.run) {
                Some((seen, at)) if seen.deterministic_part() != r.deterministic_part() => {
                    anyhow::bail!(
                        "run {} differs between {} and {}",
                        r.run,
                        at.display(),
                        dir.display()
                    )
                }
                Some(_) => {}
                None => {
                    by_run.insert(r.run, (r, dir.clone()));
                }
            }
        }
    }
    let (id, _) = id.expect("at least one folder");
    let runs_dir = out.join("runs");
    std::fs::create_dir_all(&runs_dir)?;
    let results: Vec<RunResult> = by_run.into_values().map(|(r, _)| r).collect();
    for r in &results {
        write_run(&runs_dir, r)?;
    }
    let report = CampaignReport::new(id, shards, results);
    report.write(out)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_are_counted_by_their_kind_not_their_numbers() {
        let id = CampaignId {
            scenario: "s".into(),
            scenario_hash: "0".into(),
            runs: 4,
            fast: true,
            law: None,
            max_position_mm: 1.0,
            max_rotation_deg: 1.0,
        };
        let results = vec![
            RunResult::failed(0, "suture failed: MissedGrasp { arm: 0 }".into()),
            RunResult::failed(1, "suture failed: MissedGrasp { arm: 1 }".into()),
            RunResult::failed(
                2,
                "suture failed: tissue torn 0.343 mm beyond 0.100 mm".into(),
            ),
            RunResult::failed(
                3,
                "suture failed: tissue torn 0.822 mm beyond 0.100 mm".into(),
            ),
        ];
        let r = CampaignReport::new(id, vec!["0/1".into()], results);
        let kinds: Vec<(&str, usize)> = r
            .failure_reasons
            .iter()
            .map(|(k, n)| (k.as_str(), *n))
            .collect();
        assert_eq!(
            kinds,
            vec![
                ("suture failed: MissedGrasp", 2),
                ("suture failed: tissue torn", 2)
            ]
        );
    }

    #[test]
    fn percentiles_take_the_nearest_rank() {
        let p = Percentiles::of((1..=100).map(f64::from)).unwrap();
        assert_eq!(
            (p.p50, p.p90, p.p99, p.max, p.n),
            (50.0, 90.0, 99.0, 100.0, 100)
        );
        let one = Percentiles::of([3.0, f64::NAN]).unwrap();
        assert_eq!((one.p50, one.p99, one.n), (3.0, 3.0, 1));
        assert!(Percentiles::of([f64::NAN]).is_none());
        let p = Percentiles::of([5.0, 1.0, 4.0, 2.0, 3.0]).unwrap();
        assert_eq!((p.p50, p.p90, p.max), (3.0, 5.0, 5.0));
    }
}
