//! Issue 25's output paths and inputs that are not files: every output refuses to replace
//! an input or another kind of file (exit 2, the option and the file named, the file
//! unchanged); `report` refuses what is not a regular file, or too large, before reading
//! it; options that would be ignored are refused.

mod common;

use common::{bin, root};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    common::tmp("outputs", name)
}

fn assert_refused(o: &Output, names: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in names {
        assert!(err.contains(n), "does not name {n}: {err}");
    }
}

/// A suite folder with the 10.5 s stand, its model path made absolute.
fn suite_dir(d: &Path) -> PathBuf {
    let s = d.join("suite");
    std::fs::create_dir_all(&s).unwrap();
    let text = std::fs::read_to_string(root().join("worlds/stand.toml"))
        .unwrap()
        .replace("../models", &root().join("models").display().to_string());
    std::fs::write(s.join("stand.toml"), text).unwrap();
    s
}

/// Issue 25, item 15: `suite DIR --junit DIR/stand.toml` overwrote the scenario with the
/// JUnit XML and exited 0. Every output path refuses a file the command reads (the
/// scenario, its model sidecar and URDF) and a file of another kind, before anything runs;
/// an older JUnit report is replaced.
#[test]
fn every_output_path_refuses_an_input_file() {
    let d = tmp("junit");
    let s = suite_dir(&d);
    let scenario = s.join("stand.toml");
    let before = std::fs::read(&scenario).unwrap();
    let other = d.join("notes.txt");
    std::fs::write(&other, "my notes\n").unwrap();
    for target in [
        scenario.clone(),
        root().join("models/three_limb.toml"),
        root().join("models/three_limb.urdf"),
        other.clone(),
        d.clone(),
    ] {
        let t0 = Instant::now();
        let o = Command::new(bin())
            .current_dir(&d)
            .args(["suite", "--no-record"])
            .arg(&s)
            .arg("--junit")
            .arg(&target)
            .output()
            .unwrap();
        assert_refused(&o, &["--junit", &target.display().to_string()]);
        // Refused before the 10.5 s scenario ran.
        assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    }
    assert_eq!(std::fs::read(&scenario).unwrap(), before);
    assert_eq!(std::fs::read_to_string(&other).unwrap(), "my notes\n");
    // An older report is replaced.
    let report = d.join("junit.xml");
    std::fs::write(&report, "<?xml version=\"1.0\"?><testsuites/>").unwrap();
    let short = std::fs::read_to_string(&scenario)
        .unwrap()
        .replace("duration = 10.5", "duration = 0.5")
        .replace("duration = 10.0", "duration = 0.4");
    std::fs::write(&scenario, short).unwrap();
    let o = Command::new(bin())
        .current_dir(&d)
        .args(["suite", "--no-record"])
        .arg(&s)
        .arg("--junit")
        .arg(&report)
        .output()
        .unwrap();
    assert!(o.status.code() == Some(0) || o.status.code() == Some(1));
    assert!(std::fs::read_to_string(&report).unwrap().contains("stand"));
    // The figures' folder of `report` and of `sweep --report`: not an input, not a file.
    let log = d.join("stand.mcap");
    let o = Command::new(bin())
        .current_dir(&d)
        .args(["run", "-q"])
        .arg(&scenario)
        .arg("--out")
        .arg(&log)
        .output()
        .unwrap();
    assert!(log.exists(), "{}", String::from_utf8_lossy(&o.stderr));
    let log_bytes = std::fs::read(&log).unwrap();
    let o = Command::new(bin())
        .arg("report")
        .arg(&log)
        .arg("--out")
        .arg(&log)
        .output()
        .unwrap();
    assert_refused(&o, &["--out", "stand.mcap"]);
    assert_eq!(std::fs::read(&log).unwrap(), log_bytes);
    let o = Command::new(bin())
        .current_dir(&d)
        .arg("sweep")
        .arg(&scenario)
        .args(["--runs", "1", "--record", "none", "--report"])
        .arg(&scenario)
        .output()
        .unwrap();
    assert_refused(&o, &["--report", "stand.toml"]);
    assert!(std::fs::read_to_string(&scenario)
        .unwrap()
        .contains("[criteria]"));
    let _ = std::fs::remove_dir_all(&d);
}

/// Runs `trilimb ARGS` with a limit of `kib` KiB of address space; fails the test if it
/// has not ended after `limit`.
#[cfg(unix)]
fn bounded(args: &[&str], kib: u64, limit: Duration) -> Output {
    let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
    let mut cmd = Command::new("bash");
    cmd.arg("-c").arg(format!(
        "ulimit -v {kib}; exec '{}' {}",
        bin(),
        quoted.join(" ")
    ));
    common::output_within(&mut cmd, limit)
        .unwrap_or_else(|| panic!("{args:?} still running after {limit:?}"))
}

/// Issue 25, item 21: `report` on a FIFO blocked forever, on `/dev/zero` read 1 GB then
/// ran out of memory, and a 1 GiB file of the MCAP magic and zeros took `report` 120 s and
/// `inspect` 42 s and 1 GB. Each is refused at once (within 5 s, in 600 MB of address
/// space, less than the file), exit 2, naming the file.
#[cfg(unix)]
#[test]
fn report_and_inspect_refuse_what_is_not_a_log_before_reading_it() {
    let d = tmp("report-inputs");
    let fifo = d.join("pipe");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let big = d.join("zeros.mcap");
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&big).unwrap();
        f.write_all(mcap::MAGIC).unwrap();
        f.set_len(1 << 30).unwrap();
    }
    let huge_lines = d.join("huge.jsonl");
    std::fs::File::create(&huge_lines)
        .unwrap()
        .set_len((1 << 30) + 1)
        .unwrap();
    let out = d.join("figures");
    let cases = [
        (fifo.display().to_string(), "pipe"),
        ("/dev/zero".to_string(), "/dev/zero"),
        (big.display().to_string(), "zeros.mcap"),
        (huge_lines.display().to_string(), "huge.jsonl"),
        (d.display().to_string(), "report-inputs"),
    ];
    for (input, name) in &cases {
        let o = bounded(
            &["report", input, "--out", out.to_str().unwrap()],
            600_000,
            Duration::from_secs(5),
        );
        assert_refused(&o, &[name]);
        let o = bounded(&["inspect", input], 600_000, Duration::from_secs(5));
        assert_refused(&o, &[name]);
    }
    assert!(!out.exists(), "figures were written");
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 29: `--rate` without `--live` was silently ignored; `report --out FILE`
/// said only "File exists (os error 17)". `--rate` without `--live` is refused (exit 2, both
/// options named; `run --help` says so), and `report --out` on an existing file names
/// the option and the file and leaves it as it was.
#[test]
fn an_option_that_would_be_ignored_is_refused_and_report_out_says_what_to_do() {
    let o = Command::new(bin())
        .current_dir(root())
        .args(["run", "worlds/stand.toml", "--no-record", "--rate", "2"])
        .output()
        .unwrap();
    assert_refused(&o, &["--rate", "--live"]);
    assert!(o.stdout.is_empty());
    let help = Command::new(bin())
        .args(["run", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    let rate = help
        .split("--rate")
        .nth(1)
        .unwrap_or_else(|| panic!("{help}"));
    assert!(rate.contains("--live"), "{help}");
    let d = tmp("report-out");
    let file = d.join("figures");
    std::fs::write(&file, "keep me").unwrap();
    let lines = d.join("lines.jsonl");
    std::fs::write(
        &lines,
        r#"{"scenario":"s","planner":"script","seed":0,"drawn":{"friction":0.5},"status":"pass","passed":true,"failed":[],"measured":[],"sim_time":1.0,"time_to_goal":null,"min_clearance":null,"log":null,"timing":{"wall":1.0,"plan_median":null}}"#,
    )
    .unwrap();
    let o = Command::new(bin())
        .arg("report")
        .arg(&lines)
        .arg("--out")
        .arg(&file)
        .output()
        .unwrap();
    assert_refused(&o, &["--out", &file.display().to_string()]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains("os error"));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep me");
    let _ = std::fs::remove_dir_all(&d);
}
