//! `trilimb report`: the figures of a climb's log and of a sweep, and `sweep --vary` with
//! `--report` (the latency study as one command).

use std::path::Path;
use std::process::Command;

mod common;
use common::{bin, root};

fn assert_figure(dir: &Path, name: &str, title_part: &str) {
    let png = std::fs::read(dir.join(format!("{name}.png"))).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{name}.png is a PNG");
    assert!(png.len() > 10_000, "{name}.png has content");
    let svg = std::fs::read_to_string(dir.join(format!("{name}.svg"))).unwrap();
    assert!(svg.contains("<svg"), "{name}.svg is an SVG");
    assert!(svg.contains(title_part), "{name}.svg has its title");
}

#[test]
fn report_draws_the_paper_figures_of_a_climb_log() {
    let d = common::tmp("report", "climb");
    let log = d.join("climb.mcap");
    let o = Command::new(bin())
        .args(["run", "-q"])
        .arg(root().join("worlds/climb_wall_sudden_obstacle.toml"))
        .arg("--out")
        .arg(&log)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    let out = d.join("fig");
    let o = Command::new(bin())
        .arg("report")
        .arg(&log)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for (name, title) in [
        ("joints", "Figs. 3, 5, 7"),
        ("fitness", "Fig. 9"),
        ("compliance", "Figs. 13–15"),
        ("clearance", "criterion min_clearance 7 mm"),
        ("cups", "peel moment"),
        ("cup_path", "side view"),
    ] {
        assert_figure(&out, name, title);
    }
    // Not a log and not sweep output: bad input.
    let o = Command::new(bin())
        .arg("report")
        .arg(root().join("README.md"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_varied_sweep_reports_success_against_the_varied_key() {
    let d = common::tmp("report", "vary");
    let fig = d.join("fig");
    let o = Command::new(bin())
        .current_dir(&d)
        .arg("sweep")
        .arg(root().join("worlds/stand.toml"))
        .args([
            "--runs",
            "2",
            "--vary",
            "perception.latency=0:0.2:0.1",
            "--json",
            "--record",
            "none",
            "--report",
        ])
        .arg(&fig)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let values: Vec<f64> = lines
        .iter()
        .map(|l| l["drawn"]["perception.latency"].as_f64().unwrap())
        .collect();
    assert_eq!(values, [0.0, 0.0, 0.1, 0.1, 0.2, 0.2]);
    assert_figure(&fig, "sweep_success", "perception.latency");
    assert_figure(&fig, "sweep_failures", "failure reasons");
    // The same lines drawn again by `report`.
    let jsonl = d.join("sweep.jsonl");
    std::fs::write(&jsonl, &o.stdout).unwrap();
    let o = Command::new(bin())
        .arg("report")
        .arg(&jsonl)
        .arg("--out")
        .arg(d.join("again"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert_figure(&d.join("again"), "sweep_success", "perception.latency");
    // A key the scenario file does not have is bad input, named.
    let o = Command::new(bin())
        .arg("sweep")
        .arg(root().join("worlds/stand.toml"))
        .args(["--runs", "1", "--vary", "perception.latencyy=0:0.2:0.1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&d);
}
