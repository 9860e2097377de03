//! Issue 17, "no panic, no lie, no silent loss": each test pins down one finding of the
//! break-it pass (its item number in the name's doc comment). The bad-input files of the
//! same findings are in `tests/bad_input/` (see its MANIFEST).

mod common;

use common::{bin, root};
use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    common::tmp("robust", name)
}

/// `worlds/stand.toml` as `name`, lasting `duration` s, with the model path made absolute.
fn stand(dir: &Path, file: &str, name: &str, duration: f64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("worlds/stand.toml"))
        .unwrap()
        .replace("name = \"stand\"", &format!("name = \"{name}\""))
        .replace("duration = 10.5", &format!("duration = {duration}"))
        .replace("duration = 10.0", &format!("duration = {}", duration - 0.5))
        .replace("../models", &root().join("models").display().to_string());
    let p = dir.join(file);
    std::fs::write(&p, text).unwrap();
    p
}

use common::output_within as run_within;

fn trilimb(args: &[&str]) -> Command {
    let mut c = Command::new(bin());
    c.args(args);
    c
}

fn assert_bad_input(o: &Output, names: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(names), "the error should name {names}: {err}");
}

/// Item 12: devices and FIFOs are not regular files; reading one never ends (`/dev/zero`
/// reports a size of 0) or never starts (a FIFO waits for a writer). Every file trilimb
/// reads is refused unless it is a regular file, at once.
#[cfg(unix)]
#[test]
fn devices_and_fifos_are_refused_as_inputs_without_reading_them() {
    let d = tmp("fifo");
    let fifo = d.join("scenario.toml");
    let _ = std::fs::remove_file(&fifo);
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let fifo = fifo.to_str().unwrap();
    // A sidecar whose URDF is /dev/zero.
    let side = std::fs::read_to_string(root().join("models/three_limb.toml"))
        .unwrap()
        .replace("urdf = \"three_limb.urdf\"", "urdf = \"/dev/zero\"");
    let side_path = d.join("zero.model.toml");
    std::fs::write(&side_path, side).unwrap();
    let side_path = side_path.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["run", "-q", "/dev/zero"], "/dev/zero"),
        (vec!["run", "-q", fifo], "scenario.toml"),
        (vec!["model", side_path], "/dev/zero"),
        (vec!["model", "--fk", "/dev/zero"], "/dev/zero"),
        (vec!["inspect", "/dev/zero"], "/dev/zero"),
        (vec!["inspect", fifo], "scenario.toml"),
        (vec!["merge", "/dev/zero"], "/dev/zero"),
        (vec!["merge", fifo], "scenario.toml"),
    ];
    for (args, names) in cases {
        let o = run_within(&mut trilimb(&args), Duration::from_secs(20))
            .unwrap_or_else(|| panic!("trilimb {args:?} hung"));
        assert_bad_input(&o, names);
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 14: `--runs 2^64-1 --shard 0/2^64-1` scanned every index before its first run, and
/// `--threads 100000` aborted. Counts have upper bounds and are refused at once.
#[test]
fn absurd_run_shard_and_thread_counts_are_refused_at_once() {
    let sc = root().join("worlds/stand.toml");
    let sc = sc.to_str().unwrap();
    let max = u64::MAX.to_string();
    let shard = format!("0/{max}");
    for args in [
        vec!["sweep", sc, "--runs", &max, "--shard", &shard],
        vec!["sweep", sc, "--runs", "2", "--shard", &shard],
        vec!["sweep", sc, "--runs", "2", "--threads", "100000"],
        vec!["suite", "--threads", "100000"],
        vec!["sweep", sc, "--runs", "0"],
    ] {
        let o = run_within(&mut trilimb(&args), Duration::from_secs(20))
            .unwrap_or_else(|| panic!("trilimb {args:?} hung"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    }
}

/// Item 21: `--max-wall nan` switched the watchdog off.
#[test]
fn a_non_finite_max_wall_is_refused() {
    let sc = root().join("worlds/stand.toml");
    for v in ["nan", "inf", "-1", "0"] {
        let o = trilimb(&["run", "--no-record", sc.to_str().unwrap()])
            .arg(format!("--max-wall={v}"))
            .output()
            .unwrap();
        assert_bad_input(&o, "--max-wall");
    }
}

/// Item 22: `--seed 2^64-1 --runs 2` wrapped around to seed 0.
#[test]
fn a_sweep_whose_last_seed_overflows_is_refused() {
    let sc = root().join("worlds/stand.toml");
    let max = u64::MAX.to_string();
    let o = trilimb(&[
        "sweep",
        sc.to_str().unwrap(),
        "--seed",
        &max,
        "--runs",
        "2",
        "--record",
        "none",
    ])
    .output()
    .unwrap();
    assert_bad_input(&o, "--seed");
}

/// Item 23: `--runs 0`, `merge` without files and `merge` of an empty file reported
/// "0/0 = 0.0%" and exited 0.
#[test]
fn a_sweep_or_merge_of_no_runs_is_refused() {
    let d = tmp("noruns");
    let empty = d.join("empty.jsonl");
    std::fs::write(&empty, "").unwrap();
    let o = trilimb(&["merge"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = trilimb(&["merge", empty.to_str().unwrap()])
        .output()
        .unwrap();
    assert_bad_input(&o, "empty.jsonl");
    let sc = root().join("worlds/stand.toml");
    let o = trilimb(&["sweep", sc.to_str().unwrap(), "--runs", "0"])
        .output()
        .unwrap();
    assert_bad_input(&o, "--runs");
    // A shard that holds no seed is a mistake in the array job, not an empty success.
    let o = trilimb(&[
        "sweep",
        sc.to_str().unwrap(),
        "--runs",
        "2",
        "--shard",
        "5/10",
    ])
    .output()
    .unwrap();
    assert_bad_input(&o, "5/10");
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 11: `--out` equal to the scenario file overwrote the scenario. A log replaces only
/// an older log: never an input, a folder, or a file that is not MCAP.
#[test]
fn the_log_never_overwrites_an_input_or_a_file_that_is_not_a_log() {
    let d = tmp("out");
    let sc = stand(&d, "s.toml", "s", 1.0);
    let before = std::fs::read(&sc).unwrap();
    let notes = d.join("notes.txt");
    std::fs::write(&notes, "my notes").unwrap();
    let side = root().join("models/three_limb.toml");
    for out in [
        sc.clone(),
        side.clone(),
        root().join("models/three_limb.urdf"),
        notes.clone(),
        d.clone(),
    ] {
        let o = trilimb(&["run", "-q", sc.to_str().unwrap(), "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert_bad_input(&o, "--out");
    }
    assert_eq!(std::fs::read(&sc).unwrap(), before);
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "my notes");
    // An older log is replaced.
    let log = d.join("s.mcap");
    for _ in 0..2 {
        let o = trilimb(&["run", "-q", sc.to_str().unwrap(), "--out"])
            .arg(&log)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0));
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// The log files of folder `d` (finished ones: `.mcap`) and the temporary ones left.
fn logs_in(d: &Path) -> (Vec<PathBuf>, Vec<PathBuf>) {
    let mut done = Vec::new();
    let mut partial = Vec::new();
    for e in std::fs::read_dir(d).into_iter().flatten() {
        let p = e.unwrap().path();
        let n = p.file_name().unwrap().to_string_lossy().to_string();
        if n.ends_with(".partial") {
            partial.push(p);
        } else if n.ends_with(".mcap") {
            done.push(p);
        }
    }
    done.sort();
    (done, partial)
}

/// A whole log: every message reads, and the summary is there.
fn assert_whole_log(path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    assert!(
        mcap::read::Summary::read(&bytes).unwrap().is_some(),
        "{}: no summary",
        path.display()
    );
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        m.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

/// Item 7: two suite entries with the same name wrote one `logs/<name>-s1.mcap` at once
/// (a corrupt file, both reported PASS with it). Each entry now has its own log.
#[test]
fn two_suite_entries_with_one_name_write_two_whole_logs() {
    let d = tmp("dupname");
    let w = d.join("worlds");
    std::fs::create_dir_all(&w).unwrap();
    stand(&w, "a.toml", "twin", 1.0);
    stand(&w, "b.toml", "twin", 1.0);
    let o = Command::new(bin())
        .current_dir(&d)
        .args(["suite", "worlds", "--json", "--threads", "2"])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let cases: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let logs: Vec<String> = cases
        .iter()
        .map(|c| c["log"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(logs.len(), 2);
    assert_ne!(logs[0], logs[1], "two entries share a log");
    let (done, partial) = logs_in(&d.join("logs"));
    assert_eq!(done.len(), 2, "{done:?}");
    assert!(partial.is_empty(), "{partial:?}");
    for l in &done {
        assert_whole_log(l);
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 7: two `run`s with the same `--out` at once interleaved their writes. Each writes
/// its own temporary file and renames it when finished: the path holds one whole log.
#[test]
fn two_runs_writing_one_log_path_at_once_leave_one_whole_log() {
    let d = tmp("sameout");
    let sc = stand(&d, "s.toml", "s", 2.0);
    let log = d.join("one.mcap");
    let children: Vec<std::process::Child> = (0..2)
        .map(|_| {
            Command::new(bin())
                .args(["run", "-q", sc.to_str().unwrap(), "--out"])
                .arg(&log)
                .stdout(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for mut c in children {
        assert!(c.wait().unwrap().success());
    }
    let (done, partial) = logs_in(&d);
    assert_eq!(done, vec![log.clone()]);
    assert!(partial.is_empty(), "{partial:?}");
    assert_whole_log(&log);
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 10: with a full disk a run simulated to the end, printed PASS, then an I/O error,
/// and exited 1 like a failed run. A write error now stops the run with exit code 3 and
/// leaves no half-written log.
#[cfg(unix)]
#[test]
fn a_log_that_cannot_be_written_stops_the_run_with_exit_code_3() {
    let d = tmp("full");
    let sc = stand(&d, "long.toml", "long", 60.0);
    let start = Instant::now();
    let o = common::with_file_limit(
        &d,
        100,
        &["run", "-q", sc.to_str().unwrap(), "--out", "x.mcap"],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("x.mcap"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        !String::from_utf8_lossy(&o.stdout).contains("PASS"),
        "a run that lost its log is not reported as passed"
    );
    // 60 s simulated take ~7 s; the write error stops the run within the first seconds.
    assert!(
        start.elapsed() < Duration::from_secs(60),
        "{:?}",
        start.elapsed()
    );
    let (done, partial) = logs_in(&d);
    assert!(
        done.is_empty() && partial.is_empty(),
        "{done:?} {partial:?}"
    );
    // The same in a sweep that records.
    let o = common::with_file_limit(
        &d,
        100,
        &[
            "sweep",
            sc.to_str().unwrap(),
            "--runs",
            "2",
            "--record",
            "all",
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (done, partial) = logs_in(&d.join("logs"));
    assert!(
        done.is_empty() && partial.is_empty(),
        "{done:?} {partial:?}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 10: standard output on a full device is a write error too (exit 3), not a panic.
#[cfg(target_os = "linux")]
#[test]
fn a_full_standard_output_is_exit_code_3() {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = Command::new(bin())
        .args(["model"])
        .current_dir(root())
        .stdout(full)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Item 6: `... | head -1` made trilimb panic ("failed printing to stdout: Broken pipe",
/// exit 101). A closed standard output ends the output quietly.
#[test]
fn a_closed_standard_output_is_a_quiet_exit() {
    let d = tmp("pipe");
    // Enough configurations that the output overflows the pipe's buffer.
    let configs: Vec<serde_json::Value> = (0..500)
        .map(|i| serde_json::json!({"name": format!("c{i}"), "q": {"a_knee": -0.001 * i as f64}}))
        .collect();
    let fk = d.join("configs.json");
    std::fs::write(&fk, serde_json::to_string(&configs).unwrap()).unwrap();
    let mut child = Command::new(bin())
        .current_dir(root())
        .args(["model", "--fk"])
        .arg(&fk)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // The reader is gone (as `head -1` exits).
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert_eq!(first.trim(), "[");
    assert_eq!(status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}

/// `run`'s progress lines went through `eprintln!`, which panics when standard error is
/// closed (`trilimb run ... 2>&-`): the run must end as it would with a terminal, its log
/// whole.
#[test]
fn a_closed_standard_error_does_not_stop_a_run() {
    let d = tmp("closed_stderr");
    let sc = stand(&d, "s.toml", "s", 2.0);
    let log = d.join("s.mcap");
    let mut child = Command::new(bin())
        .current_dir(&d)
        .arg("run")
        .arg(&sc)
        .arg("--out")
        .arg(&log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The reader of standard error is gone before the first progress line.
    drop(child.stderr.take());
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0), "{out}");
    assert!(out.starts_with("PASS"), "{out}");
    let msgs = common::decode_log(&std::fs::read(&log).unwrap());
    assert_eq!(common::on(&msgs, "/verdict").len(), 1);
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 9: a SIGKILLed `sweep --json` lost every result: lines were written at the end.
/// Each line is now written as soon as every earlier seed has finished.
#[cfg(unix)]
#[test]
fn sweep_lines_are_written_as_runs_finish() {
    let d = tmp("stream");
    let sc = stand(&d, "s.toml", "s", 3.0);
    let mut child = Command::new(bin())
        .current_dir(&d)
        .args([
            "sweep",
            sc.to_str().unwrap(),
            "--runs",
            "4",
            "--threads",
            "1",
            "--json",
            "--record",
            "none",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut first = String::new();
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    out.read_line(&mut first).unwrap();
    // The first line came while the other runs were still to go.
    let still_running = child.try_wait().unwrap().is_none();
    child.kill().unwrap();
    child.wait().unwrap();
    let line: serde_json::Value = serde_json::from_str(&first).unwrap();
    assert_eq!(line["seed"], 0);
    assert!(
        still_running,
        "the first line came only when the sweep ended"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// The JSON lines of a sweep of `sc` (seeds `seed`..), and its exit code.
fn sweep_lines(dir: &Path, sc: &Path, seed: u64, runs: u64) -> (i32, Vec<serde_json::Value>) {
    let o = Command::new(bin())
        .current_dir(dir)
        .args(["sweep"])
        .arg(sc)
        .args(["--json", "--record", "none", "--runs", &runs.to_string()])
        .args(["--seed", &seed.to_string()])
        .output()
        .unwrap();
    let lines = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    (o.status.code().unwrap(), lines)
}

fn write_lines(path: &Path, lines: &[serde_json::Value]) {
    let text: String = lines.iter().map(|l| format!("{l}\n")).collect();
    std::fs::write(path, text).unwrap();
}

/// Item 8: `merge` of files from different scenarios or planners merged them under the
/// first file's label; interrupted runs counted as failures and their seeds blocked a
/// rerun as duplicates.
#[test]
fn merge_refuses_other_sweeps_and_lets_a_rerun_replace_an_interrupted_run() {
    let d = tmp("merge");
    let a = stand(&d, "a.toml", "alpha", 1.0);
    let b = stand(&d, "b.toml", "beta", 1.0);
    let (code, mut first) = sweep_lines(&d, &a, 0, 3);
    assert_eq!(code, 0);
    let (_, rerun) = sweep_lines(&d, &a, 1, 1);
    let (_, other) = sweep_lines(&d, &b, 3, 1);
    let f = |n: &str| d.join(n);
    write_lines(&f("other.jsonl"), &other);
    write_lines(&f("first.jsonl"), &first);
    let merge = |files: &[&str]| {
        let mut c = trilimb(&["merge", "--json"]);
        for x in files {
            c.arg(f(x));
        }
        c.output().unwrap()
    };
    // Another scenario.
    let o = merge(&["first.jsonl", "other.jsonl"]);
    assert_bad_input(&o, "other.jsonl");
    // Another planner under the same scenario name.
    let mut planner = first.clone();
    planner[0]["planner"] = "vsga".into();
    write_lines(&f("planner.jsonl"), &planner[..1]);
    assert_bad_input(&merge(&["first.jsonl", "planner.jsonl"]), "planner.jsonl");
    // The same name and planner, other inputs (the scenario file was edited).
    let edited = stand(&d, "a2.toml", "alpha", 1.5);
    let (_, edited) = sweep_lines(&d, &edited, 5, 1);
    write_lines(&f("edited.jsonl"), &edited);
    assert_bad_input(&merge(&["first.jsonl", "edited.jsonl"]), "edited.jsonl");
    // Seed 1 was interrupted: it is reported apart and the merge exits 1 ...
    first[1]["status"] = "interrupted".into();
    first[1]["passed"] = false.into();
    write_lines(&f("first.jsonl"), &first);
    let o = merge(&["first.jsonl"]);
    assert_eq!(o.status.code(), Some(1));
    let report = String::from_utf8_lossy(&o.stderr);
    assert!(
        report.contains("2 runs"),
        "the interrupted run is not counted: {report}"
    );
    // ... and its rerun replaces it.
    write_lines(&f("rerun.jsonl"), &rerun);
    let o = merge(&["first.jsonl", "rerun.jsonl"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let merged: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(merged.len(), 3);
    assert_eq!(merged[1]["status"], "pass");
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 24: a sweep with failing runs exited 0. Exit codes of sweep and merge: 0 every run
/// passed, 1 one failed, 2 bad input.
#[test]
fn a_sweep_with_a_failing_run_exits_1() {
    let d = tmp("sweepfail");
    let sc = stand(&d, "s.toml", "s", 1.0);
    // A drift limit no run can keep.
    let text = std::fs::read_to_string(&sc)
        .unwrap()
        .replace("max_body_drift = 0.001", "max_body_drift = 0.0000001");
    std::fs::write(&sc, text).unwrap();
    let (code, lines) = sweep_lines(&d, &sc, 0, 2);
    assert_eq!(lines.len(), 2);
    assert_eq!(code, 1);
    write_lines(&d.join("r.jsonl"), &lines);
    let o = trilimb(&["merge"]).arg(d.join("r.jsonl")).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 3: one panicking scenario took down the whole suite (exit 101, no table, no JUnit,
/// the others' results lost). The panic is caught and reported as that case's error.
#[test]
fn a_panicking_scenario_is_an_error_case_and_the_suite_goes_on() {
    let d = tmp("panic");
    let files = vec![
        stand(&d, "a.toml", "calm", 1.0),
        stand(&d, "b.toml", "boom", 1.0),
        stand(&d, "c.toml", "calm2", 1.0),
    ];
    let opts = trilimb::batch::suite::SuiteOptions {
        record: true,
        threads: 2,
        stop: std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
        max_wall: 60.0,
        progress: false,
        command_line: "test".into(),
    };
    // The logs go to ./logs (the suite's folder for logs).
    let runner = |m: &trilimb::model::RobotModel,
                  sc: &trilimb::scenario::Scenario,
                  o: &trilimb::run::RunOptions,
                  obs: &mut dyn trilimb::run::RunObserver| {
        if sc.name == "boom" {
            panic!("a bug in the run of {}", sc.name);
        }
        trilimb::run::run_observed(m, sc, o, obs)
    };
    let cases = trilimb::batch::suite::run_suite_with(&files, &opts, &runner);
    assert_eq!(cases.len(), 3);
    assert_eq!(cases[0].status, "pass");
    assert_eq!(cases[2].status, "pass");
    assert_eq!(cases[1].status, "error");
    assert!(cases[1].error.as_deref().unwrap().contains("boom"));
    assert!(cases[1].log.is_none());
    assert_eq!(trilimb::batch::suite::exit_code(&cases), 1);
    let junit = trilimb::batch::suite::junit("t", &cases, 1.0);
    assert!(junit.contains("errors=\"1\""), "{junit}");
    // The panicking run's temporary log is gone; the others' logs are whole.
    for c in [&cases[0], &cases[2]] {
        assert_whole_log(c.log.as_ref().unwrap());
    }
    let (_, partial) = logs_in(Path::new("logs"));
    assert!(partial.is_empty(), "{partial:?}");
    for c in [&cases[0], &cases[2]] {
        let _ = std::fs::remove_file(c.log.as_ref().unwrap());
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// A recorded run of `stand` for `duration` s: its log's bytes.
fn stand_log(d: &Path, duration: f64) -> Vec<u8> {
    let sc = stand(d, "s.toml", "s", duration);
    let log = d.join("s.mcap");
    let o = trilimb(&["run", "-q", sc.to_str().unwrap(), "--out"])
        .arg(&log)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    std::fs::read(&log).unwrap()
}

/// Item 5: `inspect` on a log with 8 zeroed bytes inside a chunk aborted ("memory
/// allocation of 7215364742206988414 bytes failed"): the mcap reader allocated what a
/// damaged length said. Every record's and chunk's size is bounded before anything is
/// allocated: a damaged log reads up to the damage, and never aborts.
#[test]
fn a_damaged_log_is_reported_not_an_abort() {
    let d = tmp("damaged");
    let bytes = stand_log(&d, 4.0);
    let mut damaged = 0;
    for at in (8..bytes.len() - 8).step_by(37) {
        let mut b = bytes.clone();
        b[at..at + 8].fill(0);
        // In this process: an abort would end the test.
        let rep = trilimb::record::inspect::inspect_bytes("x.mcap", &b);
        if rep.is_ok_and(|r| r.damaged.is_some()) {
            damaged += 1;
        }
    }
    assert!(damaged > 0, "no variant was found damaged");
    // Through the binary: exit 2, the report of what reads on stdout.
    let mut b = bytes.clone();
    let mid = bytes.len() / 2;
    b[mid..mid + 8].fill(0);
    let p = d.join("bad.mcap");
    std::fs::write(&p, &b).unwrap();
    let o = trilimb(&["inspect", p.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(2) || o.status.code() == Some(0),
        "{err}"
    );
    assert!(
        !err.contains("panicked") && !err.contains("memory allocation"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 31: `inspect --json` gave `"profile": ""` and `"last": 29.880000000000003`.
#[test]
fn inspect_json_has_no_empty_profile_and_round_times() {
    let d = tmp("inspectjson");
    let bytes = stand_log(&d, 3.0);
    std::fs::write(d.join("t.mcap"), &bytes).unwrap();
    let o = trilimb(&["inspect", "--json"])
        .arg(d.join("t.mcap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    let text = String::from_utf8_lossy(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(v["profile"].is_null() || v["profile"].as_str().is_some_and(|p| !p.is_empty()));
    for c in v["channels"].as_array().unwrap() {
        for k in ["first", "last"] {
            if let Some(t) = c[k].as_f64() {
                // Log times are whole ms here: the number prints with at most 3 decimals.
                let s = t.to_string();
                let decimals = s.split_once('.').map_or(0, |(_, f)| f.len());
                assert!(decimals <= 3, "{} {k} = {s}", c["topic"]);
            }
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 31: the JUnit `time` was the sum of the test cases, not the suite's wall time.
#[test]
fn the_junit_suite_time_is_the_wall_time() {
    let case = |t: f64| trilimb::batch::suite::SuiteCase {
        file: "a.toml".into(),
        scenario: "a".into(),
        planner: "script".into(),
        seed: 1,
        status: "pass".into(),
        passed: true,
        failed: vec![],
        error: None,
        sim_time: 1.0,
        wall_time: t,
        log: None,
    };
    let x = trilimb::batch::suite::junit("s", &[case(2.0), case(3.0)], 3.25);
    assert!(
        x.contains("<testsuite name=\"s\" tests=\"2\" failures=\"0\" errors=\"0\" time=\"3.250\""),
        "{x}"
    );
}

/// Item 31: the `[FAIL]` rows of the verdict table were one column off the `[ok]` rows.
#[test]
fn the_verdict_rows_line_up() {
    let d = tmp("align");
    let sc = stand(&d, "s.toml", "s", 1.0);
    let text = std::fs::read_to_string(&sc)
        .unwrap()
        .replace("max_body_drift = 0.001", "max_body_drift = 0.0000001");
    std::fs::write(&sc, text).unwrap();
    let o = trilimb(&["run", "-q", "--no-record", sc.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let out = String::from_utf8_lossy(&o.stdout);
    let column = |name: &str| {
        out.lines()
            .find(|l| l.contains(name))
            .and_then(|l| l.find(name))
            .unwrap()
    };
    assert_eq!(column("max_body_drift"), column("no_cup_lost"), "{out}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 29: the `run` output ended with the log path and no next step, and did not say
/// why a run ended before its duration.
#[test]
fn run_says_how_to_look_at_the_log_and_why_it_ended_early() {
    let d = tmp("nextstep");
    let sc = stand(&d, "s.toml", "s", 3.0);
    let text = std::fs::read_to_string(&sc)
        .unwrap()
        .replace("duration = 3\n", "duration = 3\nend_after_done = 0.5\n")
        .replace("duration = 2.5", "duration = 0.5");
    std::fs::write(&sc, text).unwrap();
    let log = d.join("s.mcap");
    let o = trilimb(&["run", "-q", sc.to_str().unwrap(), "--out"])
        .arg(&log)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}");
    let inspect = format!("trilimb inspect {}", log.display());
    assert!(out.contains(&inspect), "{out}");
    assert!(out.contains("foxglove/trilimb-step.layout.json"), "{out}");
    assert!(out.contains("end_after_done"), "{out}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 13: `--max-wall` did not cover loading. A budget spent before the run starts ends
/// it as a timeout, before anything is recorded.
#[test]
fn the_wall_clock_limit_covers_loading() {
    let d = tmp("wall");
    let sc = stand(&d, "s.toml", "s", 1.0);
    let log = d.join("w.mcap");
    let o = trilimb(&[
        "run",
        "-q",
        sc.to_str().unwrap(),
        "--max-wall",
        "0.000001",
        "--out",
    ])
    .arg(&log)
    .output()
    .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("timeout"));
    assert!(!log.exists());
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 30: the help of `sweep`, `inspect`, `merge` and `compare` had arguments without a
/// description; `--planner` did not list the planners; `--threads` showed "[default: 0]".
#[test]
fn every_argument_of_every_command_is_described() {
    for cmd in [
        "run", "model", "compare", "suite", "sweep", "merge", "inspect",
    ] {
        let o = trilimb(&[cmd, "--help"]).output().unwrap();
        assert_eq!(o.status.code(), Some(0));
        let help = String::from_utf8_lossy(&o.stdout);
        if let Some(at) = help.find("--threads") {
            let threads = &help[at..];
            let end = threads[2..]
                .find("\n      --")
                .map_or(threads.len(), |e| e + 2);
            assert!(!threads[..end].contains("[default: 0]"), "{cmd}: {help}");
        }
        // Each argument is a line "  <ARG>", "      --x <X>" or "  -q, --y", its
        // description after two spaces or on the next line, indented further.
        let lines: Vec<&str> = help.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            let t = l.trim_start();
            let indent = l.len() - t.len();
            if (2..=6).contains(&indent) && (t.starts_with('-') || t.starts_with('<')) {
                let inline = t
                    .split_once("  ")
                    .is_some_and(|(_, d)| !d.trim().is_empty());
                let next = lines.get(i + 1).copied().unwrap_or("");
                let below = next.len() - next.trim_start().len() > indent + 2;
                assert!(inline || below, "{cmd}: {t} has no description:\n{help}");
            }
        }
    }
    for cmd in ["run", "sweep"] {
        let help = trilimb(&[cmd, "--help"]).output().unwrap();
        let help = String::from_utf8_lossy(&help.stdout);
        for p in trilimb::scenario::PLANNERS {
            assert!(help.contains(p), "{cmd} --help does not list {p}");
        }
    }
    let o = trilimb(&["run", "worlds/stand.toml", "--planner", "foo"])
        .current_dir(root())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(err.contains("foo") && err.contains("two_grade"), "{err}");
}

/// Item 30: `compare` refused `rrt_connect`, printed nothing while it ran, and wrote seed
/// ranges `A..B` (B excluded) where `sweep` writes `A..=B`.
#[test]
fn compare_takes_rrt_connect_reports_progress_and_inclusive_seed_ranges() {
    let o = Command::new(bin())
        .current_dir(root())
        .args([
            "compare",
            "worlds/reach_static.toml",
            "--planners",
            "rrt_connect",
            "--seeds",
            "0..=1",
            "--json",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 2);
    // One progress line per run on stderr, as it finishes.
    assert_eq!(
        err.lines().filter(|l| l.contains("rrt_connect")).count(),
        2,
        "{err}"
    );
    // The exclusive form is refused with the way to write it.
    let o = Command::new(bin())
        .current_dir(root())
        .args(["compare", "worlds/reach_static.toml", "--seeds", "0..10"])
        .output()
        .unwrap();
    assert_bad_input(&o, "..=");
}
