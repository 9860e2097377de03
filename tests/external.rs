//! Planners from outside (issue 32): a Rust binary's registered planner through the whole
//! command line, the Python client's example planner over the external protocol, a
//! bit-identical re-run, `compare` with an external planner beside a built-in one, and
//! every fault at the process boundary ending the run with its verdict, a finished log
//! and the planner's stderr in it.

mod common;

use common::{bin, root, tmp};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const PY_EXAMPLE: &str = "clients/python/examples/reach_and_step.py";
const FAULTS: &str = "tests/external/fault_planner.py";

fn trilimb(args: &[&str]) -> Output {
    Command::new(bin())
        .current_dir(root())
        .args(args)
        .output()
        .unwrap()
}

/// `examples/my_planner.rs`, built as `cargo` builds it for a user (the profile of this
/// test).
fn example() -> PathBuf {
    let exe = Path::new(bin());
    let dir = exe.parent().unwrap();
    let release = dir.ends_with("release");
    let mut c = Command::new(env!("CARGO"));
    c.current_dir(root())
        .args(["build", "--quiet", "--example", "my_planner"]);
    if release {
        c.arg("--release");
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    dir.join("examples").join("my_planner")
}

/// The log's verdict, finished flag and attachments, as `inspect --json` reads them.
fn inspect(log: &Path) -> serde_json::Value {
    let o = trilimb(&["inspect", "--json", log.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The text of a log's attachment.
fn attachment(log: &Path, name: &str) -> Option<String> {
    let bytes = std::fs::read(log).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap()?;
    let index = summary.attachment_indexes.iter().find(|a| a.name == name)?;
    let a = mcap::read::attachment(&bytes, index).unwrap();
    Some(String::from_utf8_lossy(&a.data).to_string())
}

/// `worlds/reach_static.toml` with `planner` as its planner, readable from any folder.
fn reach_static_naming(planner: &str) -> String {
    std::fs::read_to_string(root().join("worlds/reach_static.toml"))
        .unwrap()
        .replace(
            "planner = \"progressive_ga\"",
            &format!("planner = \"{planner}\""),
        )
        .replace(
            "../models/three_limb.toml",
            root().join("models/three_limb.toml").to_str().unwrap(),
        )
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string()
}

#[test]
fn the_rust_example_registers_a_planner_and_passes_reach_static_with_every_command() {
    let exe = example();
    let d = tmp("external", "rust");
    let log = d.join("reach.mcap");
    let run = |args: &[&str]| {
        Command::new(&exe)
            .current_dir(root())
            .args(args)
            .output()
            .unwrap()
    };
    let o = run(&[
        "run",
        "-q",
        "worlds/reach_static.toml",
        "--planner",
        "straight_reach",
        "--out",
        log.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    let v = inspect(&log);
    assert_eq!(v["finished"], true);
    assert_eq!(v["verdict"]["status"], "pass", "{v}");
    // suite: a folder whose scenario names the registered planner.
    let text = reach_static_naming("straight_reach");
    let suite = d.join("suite");
    std::fs::create_dir_all(&suite).unwrap();
    std::fs::write(suite.join("reach_mine.toml"), text).unwrap();
    let o = run(&["suite", suite.to_str().unwrap(), "--json", "--no-record"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    let line: serde_json::Value = serde_json::from_str(stdout(&o).lines().next().unwrap()).unwrap();
    assert_eq!(line["planner"], "straight_reach", "{line}");
    assert_eq!(line["passed"], true, "{line}");
    // sweep, seeds 5 and 6 (not the scenario's own).
    let o = run(&[
        "sweep",
        "worlds/reach_static.toml",
        "--planner",
        "straight_reach",
        "--runs",
        "2",
        "--seed",
        "5",
        "--threads",
        "2",
        "--record",
        "none",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    assert_eq!(stdout(&o).lines().count(), 2);
    // compare: the registered planner's runs in the summary.
    let o = run(&[
        "compare",
        "worlds/reach_static.toml",
        "--planners",
        "straight_reach",
        "--seeds",
        "3",
        "--json",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let s = &v["summary"][0];
    assert_eq!(
        (&s["planner"], &s["passed"]),
        (&"straight_reach".into(), &1.into()),
        "{v}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

fn run_python(scenario: &str, log: &Path) -> Output {
    trilimb(&[
        "run",
        "-q",
        scenario,
        "--external",
        &format!("python3 {PY_EXAMPLE}"),
        "--out",
        log.to_str().unwrap(),
    ])
}

#[test]
fn the_python_example_passes_reach_static_and_step_floor_from_the_cli() {
    let d = tmp("external", "python");
    for sc in ["worlds/reach_static.toml", "worlds/step_floor.toml"] {
        let log = d.join("x.mcap");
        let o = run_python(sc, &log);
        assert_eq!(o.status.code(), Some(0), "{sc}: {}", stdout(&o));
        let v = inspect(&log);
        assert_eq!(v["verdict"]["status"], "pass", "{sc}: {v}");
        assert_eq!(v["finished"], true);
        // The planner wrote nothing on stderr; the attachment is there, empty.
        assert_eq!(
            attachment(&log, "external_planner.stderr.txt").as_deref(),
            Some("")
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn an_external_planners_run_is_bit_identical_on_a_rerun() {
    let d = tmp("external", "rerun");
    let log = d.join("x.mcap");
    let mut logs = Vec::new();
    for _ in 0..2 {
        let o = run_python("worlds/reach_static.toml", &log);
        assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
        logs.push(std::fs::read(&log).unwrap());
    }
    assert!(logs[0].len() > 100_000, "a whole run's log");
    assert!(logs[0] == logs[1], "the two logs differ");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn compare_takes_an_external_planner_beside_a_built_in_one() {
    let o = trilimb(&[
        "compare",
        "worlds/reach_static.toml",
        "--planners",
        "external,rrt_connect",
        "--external",
        &format!("python3 {PY_EXAMPLE}"),
        "--seeds",
        "2",
        "--json",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let runs = v["runs"].as_array().unwrap();
    let planners: Vec<&str> = runs
        .iter()
        .map(|r| r["planner"].as_str().unwrap())
        .collect();
    assert_eq!(planners, ["external", "rrt_connect"], "{v}");
    assert_eq!(runs[0]["passed"], true, "{v}");
    assert_eq!(runs[0]["mode"], "physical");
}

/// A folder of its own with `reach_static` run by the fault planner of `mode`, with a
/// budget of `budget` s: the folder and the scenario file.
fn fault_scenario(mode: &str, budget: f64) -> (PathBuf, PathBuf) {
    // Tests run at once; each call has a folder of its own.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let d = tmp("external", &format!("{mode}-{n}"));
    let text = reach_static_naming("external");
    let script = root().join(FAULTS);
    let sc = d.join("fault.toml");
    std::fs::write(
        &sc,
        format!(
            "{text}\n[task.external]\ncommand = \"python3\"\nargs = [\"{}\", \"{mode}\"]\nbudget = {budget}\n",
            script.display()
        ),
    )
    .unwrap();
    (d, sc)
}

/// `reach_static` with the fault planner of `mode` and a budget of `budget` s, run from
/// the CLI: the exit code, the log's verdict and the stderr attachment.
fn fault(mode: &str, budget: f64) -> (Option<i32>, serde_json::Value, String) {
    let (d, sc) = fault_scenario(mode, budget);
    let log = d.join("fault.mcap");
    let started = std::time::Instant::now();
    let o = Command::new(bin())
        .args([
            "run",
            "-q",
            sc.to_str().unwrap(),
            "--out",
            log.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    // No hang: the hanging planner sleeps an hour.
    assert!(
        started.elapsed().as_secs_f64() < 600.0,
        "{mode}: the run took {:?}",
        started.elapsed()
    );
    assert!(
        !String::from_utf8_lossy(&o.stderr).contains("panicked"),
        "{mode}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v = inspect(&log);
    assert_eq!(v["finished"], true, "{mode}: the log is not finished");
    let stderr = attachment(&log, "external_planner.stderr.txt").expect("the stderr attachment");
    let _ = std::fs::remove_dir_all(&d);
    (o.status.code(), v["verdict"].clone(), stderr)
}

/// The run ended with `status`, its reason naming `names`, the planner's stderr kept.
fn assert_fault(mode: &str, status: &str, names: &str) {
    let (code, verdict, stderr) = fault(mode, 5.0);
    assert_eq!(code, Some(1), "{mode}");
    assert_eq!(verdict["status"], status, "{mode}: {verdict}");
    let reason = verdict["reason"].as_str().unwrap();
    assert!(reason.contains(names), "{mode}: {reason}");
    assert!(
        stderr.contains(&format!("fault_planner: {mode}")),
        "{mode}: {stderr}"
    );
}

#[test]
fn a_crashing_planner_fails_the_run_with_its_exit_status() {
    assert_fault("crash", "planner_failed", "exit status 3");
}

#[test]
fn a_planner_that_exits_early_fails_the_run() {
    assert_fault(
        "exit_early",
        "planner_failed",
        "exited (exit status 0) before answering",
    );
}

#[test]
fn a_hanging_planner_times_out_at_its_budget() {
    let (code, verdict, stderr) = fault("hang", 3.0);
    assert_eq!(code, Some(1));
    assert_eq!(verdict["status"], "timeout", "{verdict}");
    let reason = verdict["reason"].as_str().unwrap();
    assert!(
        reason.contains("no answer to message 3 (next) within its budget of 3 s"),
        "{reason}"
    );
    assert!(stderr.contains("fault_planner: hang"), "{stderr}");
}

#[test]
fn a_line_that_is_not_json_fails_the_run() {
    assert_fault("malformed", "planner_failed", "is not a protocol message");
}

#[test]
fn a_nan_fails_the_run() {
    assert_fault("nan", "planner_failed", "NaN");
}

#[test]
fn a_waypoint_with_the_wrong_joint_count_fails_the_run() {
    assert_fault(
        "joint_count",
        "planner_failed",
        "steps[0].joints[0]: 2 angles",
    );
}

#[test]
fn an_unknown_limb_fails_the_run() {
    assert_fault("unknown_limb", "planner_failed", "no limb 'd'");
}

#[test]
fn a_joint_past_its_limit_fails_the_run() {
    assert_fault("out_of_range", "planner_failed", "(a_knee): 0.5 is outside");
}

#[test]
fn an_answer_to_another_message_fails_the_run() {
    assert_fault(
        "wrong_id",
        "planner_failed",
        "answered message 2 while message 3",
    );
}

#[test]
fn a_program_that_does_not_exist_fails_the_run_naming_the_key() {
    let d = tmp("external", "missing");
    let log = d.join("x.mcap");
    let o = trilimb(&[
        "run",
        "-q",
        "worlds/reach_static.toml",
        "--external",
        "./no-such-planner-here",
        "--out",
        log.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let v = inspect(&log);
    assert_eq!(v["verdict"]["status"], "planner_failed");
    let reason = v["verdict"]["reason"].as_str().unwrap();
    assert!(
        reason.contains("task.external.command") && reason.contains("no-such-planner-here"),
        "{reason}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn planner_external_without_its_table_is_bad_input() {
    let d = tmp("external", "table");
    let sc = d.join("x.toml");
    let text = reach_static_naming("external");
    std::fs::write(&sc, &text).unwrap();
    let o = trilimb(&["run", "-q", "--no-record", sc.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("x.toml") && err.contains("task.external"),
        "{err}"
    );
    std::fs::write(&sc, text.replace("\"external\"", "\"mine\"")).unwrap();
    let o = trilimb(&["run", "-q", "--no-record", sc.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("task.planner") && err.contains("unknown planner 'mine'"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// The fenced blocks of a Markdown file whose info string is `info`, as their lines.
fn blocks(text: &str, info: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut open: Option<Vec<String>> = None;
    for line in text.lines() {
        match (&mut open, line.trim_start().strip_prefix("```")) {
            (None, Some(i)) if i.trim() == info => open = Some(Vec::new()),
            (Some(_), Some(_)) => out.push(open.take().unwrap()),
            (Some(b), None) => b.push(line.to_string()),
            _ => {}
        }
    }
    out
}

#[test]
fn the_guide_quotes_the_example_as_it_is() {
    let guide = std::fs::read_to_string(root().join("docs/guide/write-a-planner.md")).unwrap();
    let example = std::fs::read_to_string(root().join("examples/my_planner.rs")).unwrap();
    let quoted = blocks(&guide, "rust");
    assert!(quoted.len() >= 3, "the guide quotes the example");
    for b in quoted {
        assert!(
            example.contains(&b.join("\n")),
            "not in examples/my_planner.rs:\n{}",
            b.join("\n")
        );
    }
}

/// Whether `doc` has the shape of `real`: the same keys in every object (a null on either
/// side matches anything), arrays compared by their first element.
fn same_shape(doc: &serde_json::Value, real: &serde_json::Value, at: &str) -> Result<(), String> {
    use serde_json::Value::*;
    match (doc, real) {
        (Null, _) | (_, Null) => Ok(()),
        (Object(a), Object(b)) => {
            let (ka, kb): (Vec<_>, Vec<_>) = (a.keys().collect(), b.keys().collect());
            if ka != kb {
                return Err(format!(
                    "{at}: the reference has {ka:?}, the bench sends {kb:?}"
                ));
            }
            a.iter()
                .try_for_each(|(k, v)| same_shape(v, &b[k], &format!("{at}.{k}")))
        }
        (Array(a), Array(b)) => match (a.first(), b.first()) {
            (Some(x), Some(y)) => same_shape(x, y, &format!("{at}[0]")),
            _ => Ok(()),
        },
        (Number(_), Number(_)) | (String(_), String(_)) | (Bool(_), Bool(_)) => Ok(()),
        _ => Err(format!(
            "{at}: the reference has {doc}, the bench sends {real}"
        )),
    }
}

#[test]
fn the_protocol_reference_shows_the_messages_the_bench_sends_and_reads() {
    use trilimb::run::external::protocol::FromPlanner;
    let text = std::fs::read_to_string(root().join("docs/reference/external-protocol.md")).unwrap();
    let mut answers = 0;
    for line in blocks(&text, "json planner").concat() {
        let m: Result<FromPlanner, _> = serde_json::from_str(&line);
        assert!(m.is_ok(), "{line}: {m:?}");
        answers += 1;
    }
    assert!(answers >= 10, "{answers} planner messages");
    // What the bench really sent a planner that records it (with swing ticks).
    let (_, _, recorded) = fault("record", 5.0);
    let sent: Vec<serde_json::Value> = recorded
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let mut shown = std::collections::BTreeSet::new();
    for line in blocks(&text, "json bench").concat() {
        let doc: serde_json::Value = serde_json::from_str(&line).unwrap();
        let kind = doc["type"].as_str().unwrap().to_string();
        let real = sent
            .iter()
            .find(|m| m["type"] == kind.as_str())
            .unwrap_or_else(|| panic!("the bench sent no {kind}"));
        if let Err(e) = same_shape(&doc, real, &kind) {
            panic!("{e}");
        }
        shown.insert(kind);
    }
    let types: std::collections::BTreeSet<String> = sent
        .iter()
        .map(|m| m["type"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(
        shown, types,
        "every message the bench sends is in the reference"
    );
}

/// The Python client's forward kinematics (from the hello alone) against the simulation:
/// every cup face the bench observed, over a whole reach with swing ticks, is where the
/// client puts it from the observation's base pose and joint angles (the simulation holds
/// poses in f32: about 0.2 µm; a wrong axis, offset or joint order is millimetres off).
#[test]
fn the_python_clients_kinematics_put_every_cup_face_where_the_simulation_has_it() {
    use std::io::Write;
    let (_, _, recorded) = fault("record", 5.0);
    let mut child = Command::new("python3")
        .arg(root().join("tests/external/check_fk.py"))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(recorded.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["faces"].as_u64().unwrap() >= 100, "{v}");
    assert!(v["worst"].as_f64().unwrap() < 1e-5, "{v}");
}

/// Simulated seconds from the start of the run's only swing to the task's end (the
/// planner says done at the `next` that follows the swing, on the tick it ends).
fn swing_time(mode: &str) -> f64 {
    use trilimb::exec::{ExecEvent, StepLabel};
    use trilimb::run::EventKind;
    let (d, sc) = fault_scenario(mode, 5.0);
    let (sc, model) = trilimb::batch::load(&sc).unwrap();
    let r = trilimb::run::run(&model, &sc, &trilimb::run::RunOptions::default());
    let _ = std::fs::remove_dir_all(&d);
    let start = r
        .events
        .iter()
        .find(|e| {
            matches!(
                e.kind,
                EventKind::Exec(ExecEvent::Started(StepLabel::Swing { .. }))
            )
        })
        .unwrap_or_else(|| panic!("{mode}: no swing"))
        .time;
    r.metrics.task_time.expect("the task is done") - start
}

/// A planner that asks for swing ticks steers the swing's clock: `follow` at rate 0.5
/// makes a 1 s path take 2 s of simulated time; at rate 1 a 0.5 s path takes 0.5 s.
#[test]
fn swing_ticks_set_the_rate_of_the_swings_clock() {
    let period = 0.01;
    let half = swing_time("half_speed");
    assert!((half - 2.0).abs() <= period + 1e-9, "{half} s");
    let full = swing_time("record");
    assert!((full - 0.5).abs() <= period + 1e-9, "{full} s");
}
