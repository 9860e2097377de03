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

#[cfg(unix)]
#[test]
fn a_killed_run_leaves_a_partial_log_readable_up_to_its_last_complete_chunk() {
    let d = tmp("sigkill");
    let out = d.join("k.mcap");
    let mut child = Command::new(bin())
        .args(["run", "-q"])
        .arg(long_stand(&d))
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Long enough for several 256 kB chunks to be written.
    std::thread::sleep(std::time::Duration::from_secs(6));
    child.kill().unwrap();
    child.wait().unwrap();
    // The log's path never holds a half-written file: what the killed run wrote is its
    // `.partial` file beside it.
    assert!(!out.exists(), "a killed run left a file at the log's path");
    let partial: Vec<PathBuf> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy().to_string();
            n.starts_with("k.mcap.") && n.ends_with(".partial")
        })
        .collect();
    assert_eq!(partial.len(), 1, "{partial:?}");
    let out = partial[0].clone();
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
