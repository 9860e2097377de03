//! One budget, obeyed inside every search: a GA or a first grade at the bounds the scenario
//! format allows ends within `--max-wall` and within moments of SIGINT/SIGTERM, with the
//! right verdict and a finished log; work that no budget could bound is refused as input.

mod common;

use common::{bin, root, tmp};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A bundled scenario with its model paths made absolute and `edits` applied (each a
/// line of the file replaced by the given text), written to `dir`.
fn variant(dir: &Path, bundled: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(root().join("worlds").join(bundled)).unwrap();
    text = text.replace(
        "\"../models/",
        &format!("\"{}/", root().join("models").display()),
    );
    for (line, with) in edits {
        assert!(text.contains(line), "{bundled} has no line {line}");
        text = text.replacen(line, with, 1);
    }
    let path = dir.join(bundled);
    std::fs::write(&path, text).unwrap();
    path
}

/// The plain GA at the largest population, generations and steps the format accepts: one
/// phase is ~1e10 step evaluations.
fn ga_at_bounds(dir: &Path) -> PathBuf {
    variant(
        dir,
        "reach_static.toml",
        &[
            ("population = 50", "population = 2000"),
            ("generations = 30", "generations = 10000"),
            ("steps = 10", "steps = 500"),
        ],
    )
}

/// The first grade at its largest population and generations, its spline checked at the
/// finest interval and executed at the slowest speed the format accepts.
fn first_grade_at_bounds(dir: &Path) -> PathBuf {
    variant(
        dir,
        "climb_wall.toml",
        &[(
            "peel_budget = 1.5",
            "peel_budget = 1.5\npopulation = 2000\ngenerations = 10000\n\
             inner_generations = 10000\ncheck_dt = 0.001\nexec_speed = 0.01",
        )],
    )
}

/// The verdict and whether the log is finished, as `trilimb inspect --json` reads them.
fn log_verdict(log: &Path) -> (String, bool) {
    let out = Command::new(bin())
        .args(["inspect", "--json"])
        .arg(log)
        .output()
        .unwrap();
    assert!(out.status.success(), "inspect failed on {}", log.display());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    (
        v["verdict"]["status"]
            .as_str()
            .unwrap_or_default()
            .to_string(),
        v["finished"].as_bool().unwrap_or(false),
    )
}

/// Runs the scenario with `--max-wall`; the wall time the process took and its exit code.
fn run_with_max_wall(scenario: &Path, log: &Path, max_wall: f64) -> (f64, Option<i32>) {
    let t0 = Instant::now();
    let st = Command::new(bin())
        .args(["run", "-q", "--max-wall", &max_wall.to_string(), "--out"])
        .arg(log)
        .arg(scenario)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap();
    (t0.elapsed().as_secs_f64(), st.code())
}

/// Starts the scenario, sends `signal` once `after` has passed, and returns how long the
/// process took to end after the signal and its exit code.
fn run_until_signal(scenario: &Path, log: &Path, signal: &str, after: Duration) -> (f64, i32) {
    let mut child = Command::new(bin())
        .args(["run", "-q", "--max-wall", "120", "--out"])
        .arg(log)
        .arg(scenario)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before the signal"
    );
    let sent = Instant::now();
    assert!(Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let code = child.wait().unwrap().code().unwrap_or(-1);
    (sent.elapsed().as_secs_f64(), code)
}

#[test]
fn a_ga_at_its_bounds_ends_within_max_wall_with_the_verdict_timeout() {
    let d = tmp("budget", "ga-wall");
    let sc = ga_at_bounds(&d);
    let log = d.join("ga.mcap");
    let (took, code) = run_with_max_wall(&sc, &log, 3.0);
    assert!(took < 4.0, "the run took {took:.2} s with --max-wall 3");
    assert_eq!(code, Some(1));
    assert_eq!(log_verdict(&log), ("timeout".to_string(), true));
}

#[test]
fn a_first_grade_at_its_bounds_ends_within_max_wall_with_the_verdict_timeout() {
    let d = tmp("budget", "fg-wall");
    let sc = first_grade_at_bounds(&d);
    let log = d.join("fg.mcap");
    let (took, code) = run_with_max_wall(&sc, &log, 3.0);
    assert!(took < 4.0, "the run took {took:.2} s with --max-wall 3");
    assert_eq!(code, Some(1));
    assert_eq!(log_verdict(&log), ("timeout".to_string(), true));
}

#[test]
fn sigint_stops_a_ga_at_its_bounds_within_a_second() {
    let d = tmp("budget", "ga-int");
    let sc = ga_at_bounds(&d);
    let log = d.join("ga.mcap");
    let (took, code) = run_until_signal(&sc, &log, "-INT", Duration::from_millis(1500));
    assert!(took < 1.0, "the run ended {took:.2} s after SIGINT");
    assert_eq!(code, 1);
    assert_eq!(log_verdict(&log), ("interrupted".to_string(), true));
}

#[test]
fn sigterm_stops_a_first_grade_at_its_bounds_within_a_second() {
    let d = tmp("budget", "fg-term");
    let sc = first_grade_at_bounds(&d);
    let log = d.join("fg.mcap");
    let (took, code) = run_until_signal(&sc, &log, "-TERM", Duration::from_millis(1500));
    assert!(took < 1.0, "the run ended {took:.2} s after SIGTERM");
    assert_eq!(code, 1);
    assert_eq!(log_verdict(&log), ("interrupted".to_string(), true));
}

#[test]
fn work_no_budget_could_bound_is_refused_as_bad_input() {
    let d = tmp("budget", "refused");
    for (bundled, line, with, key) in [
        (
            "climb_wall.toml",
            "peel_budget = 1.5",
            "peel_budget = 1.5\ncheck_dt = 1e-9",
            "check_dt",
        ),
        (
            "climb_wall.toml",
            "peel_budget = 1.5",
            "peel_budget = 1.5\nexec_speed = 1e-9",
            "exec_speed",
        ),
        (
            "reach_static.toml",
            "pm = 0.05",
            "pm = 0.05\nexec_speed = 1e-9",
            "exec_speed",
        ),
    ] {
        let sc = variant(&d, bundled, &[(line, with)]);
        let log = d.join("refused.mcap");
        let out = Command::new(bin())
            .args(["run", "-q", "--out"])
            .arg(&log)
            .arg(&sc)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{key} = 1e-9 was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(key), "the error does not name {key}: {err}");
        assert!(!log.exists(), "a refused run wrote a log");
    }
}
