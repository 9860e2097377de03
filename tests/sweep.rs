//! `trilimb sweep` and `trilimb merge`: reproducible runs, shards that merge into the
//! unsharded result, the same results on one and two threads, the success rate the README
//! claims, and SIGINT.

mod common;

use common::{bin, root};
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    common::tmp("sweep", name)
}

/// A 1 s stand whose cup limits are drawn so low that some seeds lose a cup.
fn weak_stand(dir: &Path, duration: f64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("worlds/stand.toml"))
        .unwrap()
        .replace("duration = 10.5", &format!("duration = {duration}"))
        .replace("duration = 10.0", &format!("duration = {}", duration - 0.5))
        .replace("../models", &root().join("models").display().to_string())
        + "\n[randomize]\ncup_limit_scale = [0.005, 0.06]\nfriction = [0.6, 1.0]\nperception_latency = [0.0, 0.3]\n";
    let p = dir.join("weak_stand.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn sweep(dir: &Path, args: &[&str]) -> (i32, String, String) {
    let o = Command::new(bin())
        .current_dir(dir)
        .arg("sweep")
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).to_string(),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

/// The exit code a sweep or merge of `lines` must give: 0 only when every run passed.
fn expected_code(lines: &[serde_json::Value]) -> i32 {
    if lines.iter().all(|r| r["passed"] == true) {
        0
    } else {
        1
    }
}

/// The run lines without their wall-clock part.
fn lines(json: &str) -> Vec<serde_json::Value> {
    json.lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("timing");
            v
        })
        .collect()
}

#[test]
fn a_failing_sweep_run_reproduces_alone_with_its_seed() {
    let d = tmp("repro");
    let sc = weak_stand(&d, 1.0);
    let s = sc.to_str().unwrap();
    let (code, out, err) = sweep(&d, &[s, "--runs", "12", "--json", "--record", "none"]);
    let runs = lines(&out);
    assert_eq!(code, 1, "a sweep with a failing run exits 1: {err}");
    assert_eq!(runs.len(), 12);
    let failing: Vec<&serde_json::Value> = runs.iter().filter(|r| r["passed"] == false).collect();
    assert!(
        !failing.is_empty() && failing.len() < 12,
        "want a mix: {err}"
    );
    assert!(
        err.contains(&format!("success {}/12", 12 - failing.len())),
        "{err}"
    );
    for r in failing.iter().take(2) {
        let seed = r["seed"].as_u64().unwrap().to_string();
        let o = Command::new(bin())
            .args(["run", "-q", "--no-record", s, "--seed", &seed])
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert_eq!(o.status.code(), Some(1), "{stdout}");
        for m in r["measured"].as_array().unwrap() {
            let (name, measured) = m.as_str().unwrap().split_once(": ").unwrap();
            let line = stdout
                .lines()
                .find(|l| l.contains("[FAIL]") && l.contains(name))
                .unwrap_or_else(|| panic!("seed {seed}: {name} did not fail alone:\n{stdout}"));
            assert!(line.contains(measured), "seed {seed}: {line} vs {measured}");
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn three_shards_merged_give_exactly_the_unsharded_sweep() {
    let d = tmp("shards");
    let sc = weak_stand(&d, 1.0);
    let s = sc.to_str().unwrap();
    let common = [s, "--runs", "15", "--seed", "100", "--record", "none"];
    let (_, whole_json, whole_report) = sweep(&d, &[&common[..], &["--json"]].concat());
    let (_, whole_text, _) = sweep(&d, &common);
    assert_eq!(
        whole_text, whole_report,
        "the report is the same with and without --json"
    );
    let mut files = Vec::new();
    for i in 0..3 {
        let shard = format!("{i}/3");
        let (code, out, err) = sweep(&d, &[&common[..], &["--json", "--shard", &shard]].concat());
        assert_eq!(code, expected_code(&lines(&out)), "{err}");
        assert_eq!(out.lines().count(), 5);
        let f = d.join(format!("shard{i}.jsonl"));
        std::fs::write(&f, out).unwrap();
        files.push(f);
    }
    // The Slurm array variables pick the same shard as --shard.
    let o = Command::new(bin())
        .current_dir(&d)
        .args(["sweep"])
        .args(&common[..])
        .arg("--json")
        .env("SLURM_ARRAY_TASK_ID", "1")
        .env("SLURM_ARRAY_TASK_COUNT", "3")
        .output()
        .unwrap();
    assert_eq!(
        lines(&String::from_utf8_lossy(&o.stdout)),
        lines(&std::fs::read_to_string(&files[1]).unwrap())
    );
    let merged = Command::new(bin())
        .arg("merge")
        .args(&files)
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(
        merged.status.code(),
        Some(expected_code(&lines(&whole_json)))
    );
    assert_eq!(
        lines(&String::from_utf8_lossy(&merged.stdout)),
        lines(&whole_json)
    );
    let merged_text = Command::new(bin())
        .arg("merge")
        .args(&files)
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&merged_text.stdout), whole_text);
    // A seed twice is refused.
    let twice = Command::new(bin())
        .arg("merge")
        .arg(&files[0])
        .arg(&files[0])
        .output()
        .unwrap();
    assert_eq!(twice.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_twenty_run_sweep_gives_the_same_results_on_one_and_two_threads() {
    let d = tmp("threads");
    let sc = weak_stand(&d, 1.0);
    let s = sc.to_str().unwrap();
    let run = |t: &str| {
        let (code, out, err) = sweep(
            &d,
            &[
                s,
                "--runs",
                "20",
                "--json",
                "--record",
                "none",
                "--threads",
                t,
            ],
        );
        assert_eq!(code, expected_code(&lines(&out)), "{err}");
        lines(&out)
    };
    let (one, two) = (run("1"), run("2"));
    assert_eq!(one.len(), 20);
    assert_eq!(one, two);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_bundled_reach_dynamic_sweep_keeps_the_success_rate_the_readme_claims() {
    // README: 20/20 over seeds 0..19, 95% Wilson interval 83.9%..100%.
    let d = tmp("claim");
    let sc = root().join("worlds/sweeps/reach_dynamic.toml");
    let (code, out, err) = sweep(
        &d,
        &[
            sc.to_str().unwrap(),
            "--runs",
            "20",
            "--json",
            "--record",
            "none",
        ],
    );
    let runs = lines(&out);
    assert_eq!(code, expected_code(&runs), "{err}");
    let passed = runs.iter().filter(|r| r["passed"] == true).count();
    assert_eq!(passed, 20, "{passed}/20 passed:\n{err}");
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn sigint_during_a_sweep_finishes_the_open_logs_and_reports_what_completed() {
    let d = tmp("sigint");
    let sc = weak_stand(&d, 600.0);
    let mut cmd = Command::new(bin());
    cmd.current_dir(&d).args([
        "sweep",
        sc.to_str().unwrap(),
        "--runs",
        "4",
        "--threads",
        "2",
        "--record",
        "all",
    ]);
    let o = common::interrupt_after(&mut cmd, 2000);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    let logs: Vec<PathBuf> = std::fs::read_dir(d.join("logs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(logs.len(), 2, "one log per started run: {logs:?}");
    for log in &logs {
        let bytes = std::fs::read(log).unwrap();
        let msgs = common::decode_log(&bytes);
        let status = common::on(&msgs, "/verdict")
            .first()
            .map(|v| v["status"].clone());
        assert_eq!(
            status,
            Some(serde_json::json!("interrupted")),
            "{}",
            log.display()
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// `weak_stand` without its `[randomize]` friction and latency (so those keys can be
/// varied), with a second stand key left to vary.
fn plain_stand(dir: &Path) -> PathBuf {
    let p = weak_stand(dir, 1.0);
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace("friction = [0.6, 1.0]\n", "")
        .replace("perception_latency = [0.0, 0.3]\n", "");
    let q = dir.join("plain_stand.toml");
    std::fs::write(&q, text).unwrap();
    q
}

fn assert_refused(code: i32, err: &str, names: &[&str]) {
    assert_eq!(code, 2, "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in names {
        assert!(err.contains(n), "does not name {n}: {err}");
    }
}

/// Issue 25, item 6: `--vary` of a key `[randomize]` draws for every run (friction,
/// perception latency) binned the runs by a value none of them used, and `--vary seed=`
/// changed nothing: both refused (exit 2, the key and the `[randomize]` item named), no
/// run started, no log written.
#[test]
fn vary_refuses_a_key_every_run_overrides() {
    let d = tmp("vary-drawn");
    let sc = weak_stand(&d, 1.0);
    let s = sc.to_str().unwrap();
    for (spec, item) in [
        ("world.floor_friction=0.5,0.9", "friction"),
        ("world.wall.friction=0.5,0.9", "friction"),
        ("perception.latency=0:0.2:0.1", "perception_latency"),
        ("seed=1,2", "--seed"),
    ] {
        let (code, out, err) = sweep(&d, &[s, "--runs", "2", "--vary", spec, "--record", "all"]);
        let key = spec.split('=').next().unwrap();
        assert_refused(code, &err, &[key, item]);
        assert!(out.is_empty(), "{out}");
        assert!(!d.join("logs").exists(), "{spec}: a log was written");
    }
    // Without the [randomize] item the same key is varied.
    let plain = plain_stand(&d);
    let (code, out, err) = sweep(
        &d,
        &[
            plain.to_str().unwrap(),
            "--runs",
            "1",
            "--vary",
            "world.floor_friction=0.5,0.9",
            "--json",
            "--record",
            "none",
        ],
    );
    assert!(code == 0 || code == 1, "{err}");
    let runs = lines(&out);
    assert_eq!(runs.len(), 2, "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 7: `KEY=0:1:1e-300` overflowed the value count to 0 (an empty sweep,
/// exit 1) and a list had no bound (2,000 values ran). Every count past 1,000 values, a
/// value given twice (also by a step finer than the values' rounding) and more runs in
/// all than a sweep may have are refused before any run, naming the key.
#[test]
fn vary_bounds_its_value_count_however_it_is_written() {
    let d = tmp("vary-count");
    let sc = plain_stand(&d);
    let s = sc.to_str().unwrap();
    let list: Vec<String> = (0..2000).map(|i| format!("{}", i as f64 * 1e-4)).collect();
    let list = format!("world.floor_friction={}", list.join(","));
    for spec in [
        "world.floor_friction=0:1:1e-300",
        "world.floor_friction=0:1:1e-308",
        "world.floor_friction=0:1e300:1",
        "world.floor_friction=0:1e-10:1e-12",
        "world.floor_friction=0.5,0.5",
        list.as_str(),
    ] {
        let start = std::time::Instant::now();
        let (code, out, err) = sweep(&d, &[s, "--runs", "2", "--vary", spec, "--record", "none"]);
        assert_refused(code, &err, &["world.floor_friction"]);
        assert!(out.is_empty(), "{out}");
        assert!(start.elapsed().as_secs() < 20, "{:?}", start.elapsed());
    }
    let (code, _, err) = sweep(
        &d,
        &[
            s,
            "--runs",
            "1000000",
            "--vary",
            "world.floor_friction=0.5,0.6",
            "--record",
            "none",
        ],
    );
    assert_refused(code, &err, &["world.floor_friction", "1000000"]);
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 8: `merge` refused every `--vary` output (each value's lines carry their
/// own scenario name and digest). Two shards of a `--vary` sweep now merge into exactly
/// the unsharded sweep's lines (value by value, seed by seed), and a shard of another
/// varied key is still refused.
#[test]
fn shards_of_a_vary_sweep_merge_into_the_unsharded_sweep() {
    let d = tmp("vary-merge");
    let sc = plain_stand(&d);
    let s = sc.to_str().unwrap();
    let base = [
        s,
        "--runs",
        "4",
        "--vary",
        "world.floor_friction=0.4,0.9",
        "--json",
        "--record",
        "none",
        "--threads",
        "2",
    ];
    let (code, whole, err) = sweep(&d, &base);
    assert!(code == 0 || code == 1, "{err}");
    assert_eq!(lines(&whole).len(), 8, "{err}");
    let mut files = Vec::new();
    for i in 0..2 {
        let shard = format!("{i}/2");
        let (_, out, err) = sweep(&d, &[&base[..], &["--shard", &shard]].concat());
        assert_eq!(lines(&out).len(), 4, "{err}");
        let f = d.join(format!("vshard{i}.jsonl"));
        std::fs::write(&f, out).unwrap();
        files.push(f);
    }
    let o = Command::new(bin())
        .arg("merge")
        .args(&files)
        .arg("--json")
        .output()
        .unwrap();
    let merged = String::from_utf8_lossy(&o.stdout).to_string();
    assert_eq!(
        o.status.code(),
        Some(expected_code(&lines(&whole))),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(lines(&merged), lines(&whole));
    // A shard of another varied key is another sweep.
    let (_, out, err) = sweep(
        &d,
        &[
            s,
            "--runs",
            "2",
            "--vary",
            "perception.latency=0.1",
            "--json",
            "--record",
            "none",
        ],
    );
    let f = d.join("other.jsonl");
    std::fs::write(&f, out).unwrap();
    assert!(
        !lines(&std::fs::read_to_string(&f).unwrap()).is_empty(),
        "{err}"
    );
    let o = Command::new(bin())
        .arg("merge")
        .arg(&files[0])
        .arg(&f)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("other.jsonl"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 9: `JOB_COMPLETION_INDEX` without `TRILIMB_SHARDS` silently ran every
/// seed in every pod. Half of either pair of sharding variables is refused (exit 2, both
/// variables named), before any run.
#[test]
fn half_a_shard_pair_in_the_environment_is_refused() {
    let d = tmp("half-shard");
    let sc = plain_stand(&d);
    for (set, other) in [
        ("JOB_COMPLETION_INDEX", "TRILIMB_SHARDS"),
        ("TRILIMB_SHARDS", "JOB_COMPLETION_INDEX"),
        ("SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT"),
        ("SLURM_ARRAY_TASK_COUNT", "SLURM_ARRAY_TASK_ID"),
    ] {
        let o = Command::new(bin())
            .current_dir(&d)
            .env_remove("JOB_COMPLETION_INDEX")
            .env_remove("TRILIMB_SHARDS")
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("SLURM_ARRAY_TASK_COUNT")
            .env(set, "1")
            .args(["sweep", sc.to_str().unwrap(), "--runs", "4", "--json"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_refused(o.status.code().unwrap_or(-1), &err, &[set, other]);
        assert!(o.stdout.is_empty());
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// `--planner` held for the first value only of a `--vary` sweep (each value re-read the
/// file): every value's runs now use the planner asked for, and the value the file
/// already has gives the same run as the sweep without `--vary`.
#[test]
fn vary_keeps_the_planner_the_command_line_asked_for() {
    let d = tmp("vary-planner");
    let s = root().join("worlds/reach_static.toml");
    let s = s.to_str().unwrap();
    let common = [s, "--runs", "1", "--seed", "3", "--planner", "rrt_connect"];
    let args = |extra: &[&'static str]| {
        let mut a: Vec<&str> = common.to_vec();
        a.extend_from_slice(extra);
        a.extend_from_slice(&["--record", "none", "--json"]);
        a
    };
    let (_, plain, err) = sweep(&d, &args(&[]));
    let plain = lines(&plain);
    assert_eq!(plain.len(), 1, "{err}");
    let (_, varied, err) = sweep(&d, &args(&["--vary", "planning.cpu_factor=1,2"]));
    let varied = lines(&varied);
    assert_eq!(varied.len(), 2, "{err}");
    for l in &varied {
        assert_eq!(l["planner"], "rrt_connect", "{l}");
    }
    for k in ["status", "sim_time", "time_to_goal", "min_clearance"] {
        assert_eq!(varied[0][k], plain[0][k], "{k}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
