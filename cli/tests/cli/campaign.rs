//! `ctwin campaign`: the same campaign, whole or cut into shards (by hand, by the documented
//! Slurm array script, by the documented Kubernetes Indexed Job's command), merges into the
//! same campaign.json and the same run summaries.

use crate::common::{ctwin, stderr_lines};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A short randomised hold (0.4 s), small enough to run many times in CI.
const SCENARIO: &str = "name = \"tiny-campaign\"\nseed = 5\n[manipulator]\nload_g = 20.0\n\
    [control]\nmode = \"closed\"\n[path]\nkind = \"hold\"\nposition_mm = [16.7, 0.0, 117.5]\n\
    duration_s = 0.4\n[render]\nsupersampling = 1\n[randomize]\nload_g = [0.0, 150.0]\n\
    mismatch_scale = [0.5, 1.5]\nnoise_scale = [0.5, 2.0]\nmarker_ids = [0, 1, 2]\n\
    [campaign]\nmax_position_mm = 1.0\nmax_rotation_deg = 2.0\n";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ctwin-campaign-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn read(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// campaign.json without what may differ between machines and cuts (wall clock, shards).
fn deterministic(mut v: Value) -> Value {
    v.as_object_mut().unwrap().remove("timing");
    v.as_object_mut().unwrap().remove("shards");
    v
}

/// Every run summary of a folder, without its wall clock, by file name.
fn runs_of(dir: &Path) -> Vec<(String, Value)> {
    let mut runs: Vec<(String, Value)> = std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            let mut v = read(&p);
            v.as_object_mut().unwrap().remove("timing");
            (p.file_name().unwrap().to_string_lossy().into_owned(), v)
        })
        .collect();
    runs.sort_by(|a, b| a.0.cmp(&b.0));
    runs
}

fn assert_same_campaign(whole: &Path, merged: &Path) {
    assert_eq!(
        deterministic(read(&whole.join("campaign.json"))),
        deterministic(read(&merged.join("campaign.json"))),
        "{} and {} differ",
        whole.display(),
        merged.display()
    );
    assert_eq!(runs_of(whole), runs_of(merged));
}

fn ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_campaign_merges_to_the_same_result_however_it_is_sharded() {
    let dir = scratch("shards");
    let scenario = dir.join("tiny.toml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let s = scenario.to_str().unwrap();
    let whole = dir.join("whole");
    ok(&ctwin(&[
        "campaign",
        "--scenario",
        s,
        "--runs",
        "5",
        "--jobs",
        "2",
        "--out",
        whole.to_str().unwrap(),
    ]));
    let report = read(&whole.join("campaign.json"));
    assert_eq!(report["runs_completed"], 5);
    assert_eq!(report["missing_runs"], serde_json::json!([]));
    assert_eq!(report["campaign"]["runs"], 5);
    let p = &report["percentiles"]["position_mm_mean"];
    assert_eq!(p["n"], 5);
    assert!(p["p50"].as_f64().unwrap() <= p["p90"].as_f64().unwrap());
    assert!(p["p90"].as_f64().unwrap() <= p["max"].as_f64().unwrap());
    let successes = report["success"]["count"].as_u64().unwrap();
    assert_eq!(
        successes + report["failures"].as_array().unwrap().len() as u64,
        5
    );
    // The draws differ between runs and follow the declared ranges.
    let runs = runs_of(&whole);
    let loads: Vec<f64> = runs
        .iter()
        .map(|(_, r)| r["drawn"]["load_g"][0].as_f64().unwrap())
        .collect();
    assert!(loads.iter().all(|l| (0.0..=150.0).contains(l)), "{loads:?}");
    assert!(loads.windows(2).any(|w| w[0] != w[1]), "{loads:?}");
    for (_, r) in &runs {
        let id = r["drawn"]["marker_ids"][0].as_u64().unwrap();
        assert!(id <= 2, "{id}");
    }

    // Cut into three shards, run one after another (one of them on one job), then merged.
    let mut shards = Vec::new();
    for i in 0..3 {
        let out = dir.join(format!("shard-{i}"));
        let jobs = if i == 1 { "1" } else { "2" };
        let shard = format!("{i}/3");
        ok(&ctwin(&[
            "campaign",
            "--scenario",
            s,
            "--runs",
            "5",
            "--jobs",
            jobs,
            "--shard",
            &shard,
            "--out",
            out.to_str().unwrap(),
        ]));
        shards.push(out);
    }
    // A partial merge says what is missing and exits 1.
    let partial = dir.join("partial");
    let out = ctwin(&[
        "campaign",
        "merge",
        "--out",
        partial.to_str().unwrap(),
        shards[0].to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(
        read(&partial.join("campaign.json"))["missing_runs"],
        serde_json::json!([1, 2, 4])
    );
    let merged = dir.join("merged");
    let mut args = vec!["campaign", "merge", "--out", merged.to_str().unwrap()];
    args.extend(shards.iter().map(|p| p.to_str().unwrap()));
    ok(&ctwin(&args));
    assert_same_campaign(&whole, &merged);
    assert_eq!(
        read(&merged.join("campaign.json"))["shards"],
        serde_json::json!(["0/3", "1/3", "2/3"])
    );

    // A campaign stopped part-way (shard 0's runs only) resumed: the runs there are kept as
    // they are, the others run, and the result is the whole campaign's.
    let resumed = dir.join("resumed");
    std::fs::create_dir_all(resumed.join("runs")).unwrap();
    for entry in std::fs::read_dir(shards[0].join("runs")).unwrap() {
        let p = entry.unwrap().path();
        std::fs::copy(&p, resumed.join("runs").join(p.file_name().unwrap())).unwrap();
    }
    std::fs::copy(
        shards[0].join("campaign.json"),
        resumed.join("campaign.json"),
    )
    .unwrap();
    let kept = std::fs::read(resumed.join("runs/run-000003.json")).unwrap();
    let args = |runs: &'static str| {
        vec![
            "campaign".to_string(),
            "--scenario".into(),
            s.into(),
            "--runs".into(),
            runs.into(),
            "--jobs".into(),
            "2".into(),
            "--resume".into(),
            "--out".into(),
            resumed.to_str().unwrap().into(),
        ]
    };
    let resume = |runs| {
        let a = args(runs);
        ctwin(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let out = resume("5");
    ok(&out);
    let log = String::from_utf8_lossy(&out.stderr);
    assert_eq!(log.matches("] run ").count(), 3, "{log}");
    assert_eq!(
        std::fs::read(resumed.join("runs/run-000003.json")).unwrap(),
        kept,
        "a kept run is not run again"
    );
    assert_same_campaign(&whole, &resumed);
    // Resuming into another campaign's folder is refused, and says why.
    let out = resume("6");
    assert!(!out.status.success());
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        log.contains("--resume") && log.contains("another campaign"),
        "{log}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_documented_slurm_array_and_kubernetes_job_commands_run_a_campaign() {
    let dir = scratch("cluster");
    let scenario = dir.join("tiny.toml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let whole = dir.join("whole");
    ok(&ctwin(&[
        "campaign",
        "--scenario",
        scenario.to_str().unwrap(),
        "--runs",
        "4",
        "--out",
        whole.to_str().unwrap(),
    ]));
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_ctwin"));
    let cluster = root().join("docs/cluster");

    // Slurm: the array script as two array tasks would run it, then the merge script.
    let slurm = dir.join("slurm");
    for task in 0..2 {
        let out = Command::new("bash")
            .arg(cluster.join("slurm-campaign.sh"))
            .env("SLURM_ARRAY_TASK_ID", task.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "2")
            .env("SLURM_CPUS_PER_TASK", "2")
            .env("SCENARIO", &scenario)
            .env("RUNS", "4")
            .env("OUT", &slurm)
            .env("CTWIN", &bin)
            .output()
            .unwrap();
        ok(&out);
    }
    let out = Command::new("bash")
        .arg(cluster.join("slurm-merge.sh"))
        .env("OUT", &slurm)
        .env("CTWIN", &bin)
        .output()
        .unwrap();
    ok(&out);
    assert_same_campaign(&whole, &slurm.join("merged"));

    // Kubernetes: the shell command of each manifest's container, with the index a pod of an
    // Indexed Job gets, and `ctwin` on PATH as in the image.
    let command_of = |manifest: &str| -> (String, Option<u64>) {
        let text = std::fs::read_to_string(cluster.join(manifest)).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let at = lines
            .iter()
            .position(|l| l.trim() == "- >-")
            .expect("a folded args entry");
        let command: Vec<&str> = lines[at + 1..]
            .iter()
            .take_while(|l| l.starts_with("              "))
            .map(|l| l.trim())
            .collect();
        let completions = lines
            .iter()
            .find_map(|l| l.trim().strip_prefix("completions: "))
            .map(|n| n.parse().unwrap());
        (command.join(" "), completions)
    };
    let (job, completions) = command_of("k8s-campaign-job.yaml");
    let completions = completions.expect("the job says its completions");
    assert!(
        job.contains(&format!("/{completions}\"")),
        "the shard count in {job:?} is not the job's {completions} completions"
    );
    let path = format!(
        "{}:{}",
        bin.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let k8s = dir.join("k8s");
    for index in 0..completions {
        let out = Command::new("/bin/sh")
            .arg("-c")
            .arg(&job)
            .env("JOB_COMPLETION_INDEX", index.to_string())
            .env("SCENARIO", &scenario)
            .env("RUNS", "4")
            .env("OUT", &k8s)
            .env("PATH", &path)
            .output()
            .unwrap();
        ok(&out);
    }
    let (merge, _) = command_of("k8s-campaign-merge.yaml");
    let out = Command::new("/bin/sh")
        .arg("-c")
        .arg(&merge)
        .env("OUT", &k8s)
        .env("PATH", &path)
        .output()
        .unwrap();
    ok(&out);
    assert_same_campaign(&whole, &k8s.join("merged"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_campaign_arguments_and_mixed_folders_are_refused_in_one_line() {
    let dir = scratch("bad");
    let scenario = dir.join("tiny.toml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let s = scenario.to_str().unwrap();
    for args in [
        vec!["campaign", "--scenario", s, "--runs", "0"],
        vec!["campaign", "--scenario", s, "--runs", "3", "--shard", "3/3"],
        vec!["campaign", "--scenario", s, "--runs", "3", "--shard", "x"],
        vec!["campaign", "--scenario", s, "--runs", "3", "--jobs", "0"],
        vec![
            "campaign",
            "--scenario",
            "/nonexistent/s.toml",
            "--runs",
            "3",
        ],
        vec!["campaign", "--runs", "3"],
    ] {
        let out = ctwin(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let lines = stderr_lines(&out);
        assert_eq!(lines.len(), 1, "{args:?}: {lines:?}");
        assert!(lines[0].starts_with("error: "), "{lines:?}");
    }
    // A bad [randomize] names its line and field.
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        SCENARIO.replace("load_g = [0.0, 150.0]", "load_g = [150.0, 0.0]"),
    )
    .unwrap();
    let out = ctwin(&[
        "campaign",
        "--scenario",
        bad.to_str().unwrap(),
        "--runs",
        "2",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let line = stderr_lines(&out).join("\n");
    assert!(
        line.contains("bad.toml:") && line.contains("randomize.load_g"),
        "{line}"
    );
    // Folders of two campaigns do not merge.
    let (a, b) = (dir.join("a"), dir.join("b"));
    ok(&ctwin(&[
        "campaign",
        "--scenario",
        s,
        "--runs",
        "1",
        "--out",
        a.to_str().unwrap(),
    ]));
    ok(&ctwin(&[
        "campaign",
        "--scenario",
        s,
        "--runs",
        "2",
        "--shard",
        "1/2",
        "--out",
        b.to_str().unwrap(),
    ]));
    let out = ctwin(&[
        "campaign",
        "merge",
        "--out",
        dir.join("m").to_str().unwrap(),
        a.to_str().unwrap(),
        b.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr_lines(&out)[0].contains("another campaign"),
        "{:?}",
        stderr_lines(&out)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
