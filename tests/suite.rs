//! `trilimb suite`: the bundled suite passes, a mixed folder gives the right exit code,
//! table, JSON lines and JUnit report, and SIGINT finishes the logs already open.

mod common;

use common::{bin, root};
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    common::tmp("suite", name)
}

/// stand.toml with an absolute model path and the given duration, written as `name`.
fn stand(dir: &Path, name: &str, duration: f64, extra_criteria: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("worlds/stand.toml"))
        .unwrap()
        .replace("duration = 10.5", &format!("duration = {duration}"))
        .replace("duration = 10.0", &format!("duration = {}", duration - 0.5))
        .replace("../models", &root().join("models").display().to_string())
        .replace("name = \"stand\"", &format!("name = \"{name}\""))
        .replace("[criteria]", &format!("[criteria]\n{extra_criteria}"));
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn count(hay: &str, needle: &str) -> usize {
    hay.matches(needle).count()
}

#[test]
fn the_bundled_suite_passes_with_one_test_case_per_scenario() {
    let d = tmp("bundled");
    let junit = d.join("junit.xml");
    let o = Command::new(bin())
        .args(["suite", "--no-record", "--junit"])
        .arg(&junit)
        .arg(root().join("worlds"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}");
    let n = common::files_with("worlds", "toml").len();
    assert!(
        stdout.contains(&format!("{n} of {n} scenarios passed")),
        "{stdout}"
    );
    let x = std::fs::read_to_string(&junit).unwrap();
    assert_eq!(count(&x, "<testcase "), n);
    assert!(x.contains("failures=\"0\" errors=\"0\""), "{x}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_mixed_folder_reports_each_case_and_exits_with_the_worst_outcome() {
    let d = tmp("mixed");
    let worlds = d.join("worlds");
    std::fs::create_dir_all(&worlds).unwrap();
    stand(&worlds, "a_pass", 1.0, "");
    // Standing still never moves cup a 100 mm: a scenario that wants it there fails.
    stand(
        &worlds,
        "b_fail",
        1.0,
        "cup_at = [{ limb = \"a\", offset = [0.1, 0.0, 0.0], tolerance = 0.001 }]",
    );
    std::fs::write(
        worlds.join("c_bad.toml"),
        "name = \"c_bad\"\nduration = -1\n",
    )
    .unwrap();
    let junit = d.join("report.xml");
    let o = Command::new(bin())
        .current_dir(&d)
        .args(["suite", "worlds", "--junit"])
        .arg(&junit)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(2), "bad input wins: {stdout}");
    assert!(stdout.contains("| a_pass | script | PASS |"), "{stdout}");
    assert!(stdout.contains("| b_fail | script | FAIL |"), "{stdout}");
    assert!(
        stdout.contains("cup_at[a]: 100.00 mm from the goal"),
        "{stdout}"
    );
    assert!(stdout.contains("| c_bad | - | BAD_INPUT |"), "{stdout}");
    assert!(stdout.contains("1 of 3 scenarios passed"), "{stdout}");
    // Each run that ran was recorded under the working folder.
    assert!(d.join("logs/a_pass-s1.mcap").is_file());
    assert!(d.join("logs/b_fail-s1.mcap").is_file());
    let x = std::fs::read_to_string(&junit).unwrap();
    assert_eq!(count(&x, "<testcase "), 3);
    assert_eq!(count(&x, "<failure "), 1);
    assert_eq!(count(&x, "<error "), 1);
    assert_eq!(count(&x, "<testcase "), count(&x, "</testcase>"));
    assert!(x.contains("tests=\"3\" failures=\"1\" errors=\"1\""), "{x}");
    // Without the bad file: exit 1; --json gives one parseable line per scenario.
    std::fs::remove_file(worlds.join("c_bad.toml")).unwrap();
    let o = Command::new(bin())
        .current_dir(&d)
        .args(["suite", "worlds", "--json", "--no-record"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["status"], "pass");
    assert_eq!(lines[1]["status"], "fail");
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn sigint_during_a_suite_finishes_the_open_logs_as_interrupted() {
    let d = tmp("sigint");
    let worlds = d.join("worlds");
    std::fs::create_dir_all(&worlds).unwrap();
    for n in ["long_a", "long_b"] {
        stand(&worlds, n, 600.0, "");
    }
    let mut cmd = Command::new(bin());
    cmd.current_dir(&d)
        .args(["suite", "worlds", "--threads", "2"]);
    let o = common::interrupt_after(&mut cmd, 2000);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stdout}");
    assert!(
        stderr.contains("interrupted: 2 of 2 scenarios ran"),
        "{stderr}"
    );
    for n in ["long_a", "long_b"] {
        assert!(
            stdout.contains(&format!("| {n} | script | INTERRUPTED |")),
            "{stdout}"
        );
        let bytes = std::fs::read(d.join(format!("logs/{n}-s1.mcap"))).unwrap();
        let msgs = common::decode_log(&bytes);
        let verdict = common::on(&msgs, "/verdict");
        assert_eq!(verdict.len(), 1, "a verdict message");
        assert_eq!(verdict[0]["status"], "interrupted");
    }
    let _ = std::fs::remove_dir_all(&d);
}
