//! Faults: the watchdog, a killed process's log, and determinism of every bundled
//! scenario.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{bin, root};

fn tmp(name: &str) -> PathBuf {
    common::tmp("hard", name)
}

fn long_stand(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("worlds/stand.toml"))
        .unwrap()
        .replace("duration = 10.5", "duration = 600.0")
        .replace("duration = 10.0", "duration = 599.0")
        .replace("../models", &root().join("models").display().to_string());
    let p = dir.join("long.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn topics(bytes: &[u8]) -> (Vec<(String, Vec<u8>)>, Option<String>) {
    let mut out = Vec::new();
    let mut err = None;
    for m in mcap::MessageStream::new(bytes).unwrap() {
        match m {
            Ok(m) => out.push((m.channel.topic.clone(), m.data.to_vec())),
            Err(e) => {
                err = Some(e.to_string());
                break;
            }
        }
    }
    (out, err)
}

#[test]
fn the_watchdog_ends_a_long_run_with_the_verdict_timeout() {
    let d = tmp("watchdog");
    let out = d.join("w.mcap");
    let o = Command::new(bin())
        .args(["run", "-q", "--max-wall", "1"])
        .arg(long_stand(&d))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{stdout}");
    assert!(stdout.starts_with("FAIL (timeout)"), "{stdout}");
    let msgs = common::decode_log(&std::fs::read(&out).unwrap());
    let v = common::on(&msgs, "/verdict");
    assert_eq!(v.len(), 1);
    assert_eq!(v[0]["status"], "timeout");
    let _ = std::fs::remove_dir_all(&d);
}

/// The `.partial` files of the log `d/k.mcap`.
fn partials(d: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.starts_with("k.mcap.") && n.ends_with(".partial")
        })
        .collect()
}

/// Runs the long stand with its log at `d/k.mcap`, kills it (SIGKILL) once its `.partial`
/// file holds at least `bytes` (whole chunks whatever the machine's load; at most 300 s)
/// and returns that file; the log's path itself holds nothing.
#[cfg(unix)]
fn killed_run(d: &Path, bytes: u64) -> PathBuf {
    let out = d.join("k.mcap");
    let mut child = Command::new(bin())
        .args(["run", "-q"])
        .arg(long_stand(d))
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while partials(d)
        .first()
        .and_then(|p| std::fs::metadata(p).ok())
        .is_none_or(|m| m.len() < bytes)
    {
        assert!(start.elapsed().as_secs() < 300, "the log did not grow");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    // The log's path never holds a half-written file: what the killed run wrote is its
    // `.partial` file beside it.
    assert!(!out.exists(), "a killed run left a file at the log's path");
    let partial = partials(d);
    assert_eq!(partial.len(), 1, "{partial:?}");
    partial[0].clone()
}

#[cfg(unix)]
#[test]
fn a_killed_run_leaves_a_partial_log_readable_up_to_its_last_complete_chunk() {
    let d = tmp("sigkill");
    // Several chunks (256 kB before compression, 40 kB after) written.
    let out = killed_run(&d, 200_000);
    let bytes = std::fs::read(&out).unwrap();
    assert!(
        mcap::read::Summary::read(&bytes).ok().flatten().is_none(),
        "a killed run has no summary"
    );
    let (msgs, _) = topics(&bytes);
    let tf = msgs.iter().filter(|m| m.0 == "/tf").count();
    assert!(tf > 100, "only {tf} /tf messages readable");
    assert!(msgs.iter().any(|m| m.0 == "/robot_description"));
    // inspect reads it too and says it is not finished.
    let o = Command::new(bin())
        .arg("inspect")
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    let rep: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rep["finished"], false);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn every_bundled_scenario_records_the_same_bytes_twice() {
    let d = tmp("determinism");
    let mut names: Vec<PathBuf> = std::fs::read_dir(root().join("worlds"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 7);
    std::thread::scope(|s| {
        for sc in &names {
            let d = &d;
            s.spawn(move || {
                let stem = sc.file_stem().unwrap().to_string_lossy().to_string();
                // The same command line in two folders: the files must be the same bytes
                // (the command line is in the metadata).
                let files: Vec<Vec<u8>> = (0..2)
                    .map(|i| {
                        let dir = d.join(format!("{stem}-{i}"));
                        std::fs::create_dir_all(&dir).unwrap();
                        Command::new(bin())
                            .current_dir(&dir)
                            .args(["run", "-q"])
                            .arg(sc)
                            .args(["--out", "log.mcap"])
                            .output()
                            .unwrap();
                        std::fs::read(dir.join("log.mcap")).unwrap()
                    })
                    .collect();
                let logs: Vec<_> = files.iter().map(|f| topics(f).0).collect();
                assert_eq!(logs[0].len(), logs[1].len(), "{stem}");
                assert!(logs[0] == logs[1], "{stem}: recordings differ");
                assert!(files[0] == files[1], "{stem}: the files differ");
            });
        }
    });
    let _ = std::fs::remove_dir_all(&d);
}

/// A bundled scenario with `set` inserted after its `[task]` header (or `[[obstacle]]`
/// text appended), parsed as if it sat in `worlds/`.
fn bundled_with(name: &str, edit: impl Fn(String) -> String) -> trilimb::scenario::Scenario {
    let path = root().join("worlds").join(format!("{name}.toml"));
    let text = edit(std::fs::read_to_string(&path).unwrap());
    trilimb::scenario::Scenario::parse(&path, text).unwrap()
}

fn model() -> trilimb::model::RobotModel {
    trilimb::model::RobotModel::load(&root().join("models/three_limb.toml")).unwrap()
}

fn step_drifts(r: &trilimb::run::RunResult) -> Vec<f64> {
    use trilimb::exec::ExecEvent;
    use trilimb::run::EventKind;
    r.events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Exec(ExecEvent::Finished { drift, .. }) => Some(*drift),
            _ => None,
        })
        .collect()
}

/// Issue 25, item 4: `task.drift_limit` was never enforced (the executor's step label was
/// never set, so no step end was judged). With the default limit (20 mm) the scripted
/// stand and the two-grade climb pass and their steps end a measurable distance from the
/// plan; with a limit below that distance the first step to end fails the task and no
/// step is reported finished.
#[test]
fn the_drift_limit_ends_the_task_at_the_first_step_past_it() {
    use trilimb::run::{run, RunOptions};
    let m = model();
    for name in ["stand", "climb_wall"] {
        let free = run(&m, &bundled_with(name, |t| t), &RunOptions::default());
        assert!(free.verdict.passed(), "{name}: {:?}", free.verdict);
        let drifts = step_drifts(&free);
        assert!(!drifts.is_empty(), "{name}: no step finished");
        let first = drifts[0];
        assert!(first > 1e-9, "{name}: first step drift {first} m");
        let tight = bundled_with(name, |t| {
            t.replacen("[task]\n", "[task]\ndrift_limit = 1e-9\n", 1)
        });
        assert_eq!(tight.task.drift_limit, 1e-9);
        let r = run(&m, &tight, &RunOptions::default());
        assert!(
            !r.verdict.passed(),
            "{name}: passed with a 1e-9 m drift limit"
        );
        assert!(!r.metrics.task_complete, "{name}");
        assert!(r.metrics.task_failure.is_some(), "{name}");
        assert!(
            r.verdict.failed().any(|c| c.name == "task_complete"),
            "{name}: {:?}",
            r.verdict
        );
        assert!(
            step_drifts(&r).is_empty(),
            "{name}: a step past the limit finished"
        );
    }
}

/// Records every obstacle's world position at every control tick.
#[derive(Default)]
struct ObstacleTrack(Vec<(f64, Vec<Option<[f64; 3]>>)>);

impl trilimb::run::RunObserver for ObstacleTrack {
    fn start(
        &mut self,
        _: &trilimb::model::RobotModel,
        _: &trilimb::scenario::Scenario,
        _: &trilimb::run::WorldInfo,
        _: &trilimb::run::Snapshot,
        _: u64,
    ) {
    }
    fn tick(&mut self, _: &trilimb::model::RobotModel, t: &trilimb::run::Snapshot) {
        let at = t
            .obstacles
            .iter()
            .map(|o| {
                let p = o.pose.translation.vector;
                o.present.then_some([p.x, p.y, p.z])
            })
            .collect();
        self.0.push((t.time, at));
    }
    fn event(&mut self, _: &trilimb::run::Event) {}
    fn finish(&mut self, _: &trilimb::verdict::Verdict, _: &trilimb::verdict::Metrics, _: f64) {}
}

/// Issue 25, item 5: `[randomize] velocity` on a dynamic obstacle (with `mass`) was
/// reported in the sweep line, but the ball never moved (the draw became a path, which a
/// dynamic body ignores). Now the ball, thrown in the air far from the robot, flies
/// sideways at the drawn speed: over its first 0.15 s in the air it moves 0.3 m/s × 0.15 s
/// along x and y (within 5 mm: contact and the solver's step), as a ball with that
/// `velocity` written in the file does.
#[test]
fn a_randomized_velocity_throws_a_dynamic_obstacle() {
    use trilimb::run::{run_observed, RunOptions};
    let ball = |velocity: &str, randomize: &str| {
        bundled_with("stand", |t| {
            format!(
                "{t}\n[[obstacle]]\nname = \"ball\"\nshape = \"sphere\"\nradius = 0.03\nmass = 0.2\nspawn = 1.0\nxyz = [-1.0, -1.0, 0.6]\n{velocity}\n{randomize}"
            )
        })
    };
    let m = model();
    let flight = |sc: &trilimb::scenario::Scenario| {
        let mut track = ObstacleTrack::default();
        let opts = RunOptions {
            seed: Some(3),
            ..RunOptions::default()
        };
        run_observed(&m, sc, &opts, &mut track);
        let at = |t: f64| {
            track
                .0
                .iter()
                .find(|(time, _)| (*time - t).abs() < 1e-6)
                .and_then(|(_, o)| o[0])
                .unwrap_or_else(|| panic!("no ball at {t} s"))
        };
        let (a, b) = (at(1.05), at(1.20));
        [b[0] - a[0], b[1] - a[1]]
    };
    let drawn = flight(&ball("", "[randomize]\nvelocity = [0.3, 0.3]\n"));
    let written = flight(&ball("velocity = [0.3, 0.3, 0.3]", ""));
    for (k, d) in drawn.iter().enumerate() {
        assert!(
            (d - 0.045).abs() < 0.005,
            "axis {k}: moved {d} m, drawn {drawn:?}"
        );
        assert!(
            (d - written[k]).abs() < 1e-3,
            "{drawn:?} against {written:?}"
        );
    }
}

/// Issue 25, item 23: `inspect` of a SIGKILLed run's `.partial` said "DAMAGED: record with
/// opcode 06 length exceeds limit: 18446744073709551615" (the chunk being written when the
/// run was killed) and exited 2. It now says the log is unfinished, reports every message
/// of its whole chunks (as many as a client reads from the file) and exits 0, as
/// `inspect --help` documents.
#[cfg(unix)]
#[test]
fn inspect_of_a_killed_runs_partial_log_says_unfinished_and_reads_what_is_whole() {
    let d = tmp("partial-inspect");
    for bytes in [150_000, 300_000] {
        let partial = [killed_run(&d, bytes)];
        let bytes = std::fs::read(&partial[0]).unwrap();
        let (whole, _) = topics(&bytes);
        let o = Command::new(bin())
            .arg("inspect")
            .arg(&partial[0])
            .arg("--json")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{err}");
        let rep: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(rep["finished"], false);
        assert!(rep.get("damaged").is_none(), "{rep}");
        assert!(rep["truncated"].is_string(), "{rep}");
        assert!(whole.len() > 100, "{}", whole.len());
        assert_eq!(rep["messages"].as_u64(), Some(whole.len() as u64));
        // The text form says it too.
        let o = Command::new(bin())
            .arg("inspect")
            .arg(&partial[0])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0));
        assert!(!String::from_utf8_lossy(&o.stdout).contains("DAMAGED"));
        std::fs::remove_file(&partial[0]).unwrap();
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// The simulated time a run that lost its log says it was stopped at (s).
fn stopped_at(stderr: &str) -> f64 {
    let after = stderr
        .split("stopped at ")
        .nth(1)
        .unwrap_or_else(|| panic!("{stderr}"));
    after
        .split_whitespace()
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{stderr}"))
}

/// Issue 25, item 10: on a 60 kB disk the climb simulated all 23.4 s before it exited 3
/// (the SDK's writer reports a failed chunk write only in its own log), and `suite` on a
/// full disk exited 1. A write error now stops the run at the next control tick: the climb
/// (two-grade planner, 23.4 s) with a 60 KiB file-size limit (`ulimit -f`, SIGXFSZ
/// ignored: the write fails with EFBIG, as on a full disk; a tmpfs needs root to mount)
/// stops within its first 5 s of simulated time, exits 3 and leaves no file; `suite`
/// exits 3 with the scenario's status `write_error`.
#[cfg(unix)]
#[test]
fn a_log_write_error_stops_the_climb_and_the_suite_with_exit_code_3() {
    let d = tmp("full-climb");
    let sc = d.join("climb.toml");
    let text = std::fs::read_to_string(root().join("worlds/climb_wall.toml"))
        .unwrap()
        .replace("../models", &root().join("models").display().to_string());
    std::fs::write(&sc, text).unwrap();
    let o = common::with_file_limit(
        &d,
        60,
        &["run", "-q", sc.to_str().unwrap(), "--out", "x.mcap"],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("x.mcap") && !err.contains("panicked"), "{err}");
    let t = stopped_at(&err);
    assert!(t < 5.0, "the climb went on to {t} s after its log failed");
    let left: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains("x.mcap"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    // The suite: exit 3, the case's status says why, no log left.
    let suite = d.join("suite");
    std::fs::create_dir_all(&suite).unwrap();
    std::fs::copy(&sc, suite.join("climb.toml")).unwrap();
    let o = common::with_file_limit(&d, 60, &["suite", "suite", "--json"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    let case: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().next().unwrap()).unwrap();
    assert_eq!(case["status"], "write_error", "{case}");
    assert!(case["sim_time"].as_f64().unwrap() < 5.0, "{case}");
    let logs: Vec<_> = std::fs::read_dir(d.join("logs"))
        .map(|r| r.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default();
    assert!(logs.is_empty(), "{logs:?}");
    let _ = std::fs::remove_dir_all(&d);
}

/// Sends `signal` to `child` once its stderr has shown `lines` finished runs, then
/// collects its output. Err: the child ended before.
#[cfg(unix)]
fn signal_after_runs(
    mut child: std::process::Child,
    signal: &str,
    lines: usize,
) -> std::process::Output {
    use std::io::BufRead;
    let stderr = child.stderr.take().unwrap();
    let mut reader = std::io::BufReader::new(stderr);
    let mut seen = String::new();
    let mut done = 0;
    let mut line = String::new();
    while done < lines {
        line.clear();
        if reader.read_line(&mut line).unwrap() == 0 {
            panic!("compare ended before {lines} runs finished: {seen}");
        }
        if line.trim_start().starts_with('[') && line.contains("seed") {
            done += 1;
        }
        seen.push_str(&line);
    }
    assert!(Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut reader, &mut rest).unwrap();
    let mut o = child.wait_with_output().unwrap();
    o.stderr = format!("{seen}{rest}").into_bytes();
    o
}

/// Issue 25, item 22: `compare` had no SIGINT/SIGTERM handling: a kill left no partial
/// table. Sent to a real child once a run has finished, either signal ends it (a physical
/// run going on stops at its next tick, no run starts), with the JSON of the runs that
/// finished on stdout and exit 1.
#[cfg(unix)]
#[test]
fn compare_stopped_by_a_signal_writes_the_runs_that_finished() {
    for (signal, extra) in [("-INT", None), ("-TERM", Some("--kinematic"))] {
        let mut cmd = Command::new(bin());
        cmd.current_dir(root()).args([
            "compare",
            "worlds/reach_static.toml",
            "--planners",
            "progressive_ga",
            "--seeds",
            "0..=39",
            "--json",
        ]);
        if let Some(x) = extra {
            cmd.arg(x);
        }
        let child = cmd
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let start = std::time::Instant::now();
        let o = signal_after_runs(child, signal, 1);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{signal}: {err}");
        let v: serde_json::Value = serde_json::from_slice(&o.stdout)
            .unwrap_or_else(|e| panic!("{signal}: no JSON ({e}): {err}"));
        assert_eq!(v["interrupted"], true);
        let runs = v["runs"].as_array().unwrap().len();
        assert!((1..40).contains(&runs), "{signal}: {runs} runs");
        assert_eq!(v["summary"][0]["runs"].as_u64(), Some(runs as u64));
        // It ended within a run's time of the signal, not after all 40.
        assert!(start.elapsed().as_secs() < 300, "{:?}", start.elapsed());
    }
}
