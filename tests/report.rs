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

/// Every text of a figure is drawn with real glyphs (the bundled font has each character),
/// and no panel's axis is a single value.
fn assert_printable(figs: &[trilimb::report::plot::Figure]) {
    use trilimb::report::plot::missing_glyphs;
    for f in figs {
        let mut texts = vec![f.title.clone()];
        for p in &f.panels {
            texts.extend([p.title.clone(), p.x_label.clone(), p.y_label.clone()]);
            texts.extend(p.series.iter().map(|s| s.label.clone()));
            texts.extend(p.x_names.iter().cloned());
            texts.extend(p.hlines.iter().map(|h| h.label.clone()));
            texts.extend(p.note.iter().cloned());
        }
        for t in texts {
            assert!(
                missing_glyphs(&t).is_empty(),
                "{}: '{t}' has {:?}",
                f.name,
                missing_glyphs(&t)
            );
        }
    }
}

/// #31 item 4 and 5 on the run the issue measured: `climb_wall_moving_obstacle` logged 136
/// events, 113 of them the same planner status, one per 5 mm re-check of the moving bar.
/// Said once, the log holds each distinct happening and one count: what the run did
/// (spawn, perception, the phases, the cup's release, strike, attach and hold, the shift
/// and swing steps; 22 distinct lines measured on b78e516), the verdict, and the count
/// of re-checks. 30 leaves room for a different seed's extra phase change, not for one line
/// per re-check. The cup-path figure draws the bar, a capsule, along its path in its real
/// shape, and the wall and floor.
#[test]
fn the_moving_obstacle_run_says_each_event_once_and_its_figure_shows_the_bar_moving() {
    let d = common::tmp("report", "moving");
    let log = d.join("moving.mcap");
    let o = Command::new(bin())
        .args(["run", "-q"])
        .arg(root().join("worlds/climb_wall_moving_obstacle.toml"))
        .arg("--out")
        .arg(&log)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let bytes = std::fs::read(&log).unwrap();
    let msgs = common::decode_log(&bytes);
    let events: Vec<&str> = common::on(&msgs, "/events")
        .iter()
        .map(|e| e["message"].as_str().unwrap())
        .collect();
    // 136 before the events were said once; 25 when this test was written; 33 since the
    // exact distances, with which the second grade switches on and hands back twice (four
    // distinct phase lines). What keeps spam out is the next check: no line repeats.
    assert!(events.len() <= 35, "{} events: {events:#?}", events.len());
    // Every line differs from the one before it (no repeats), and the re-checks were
    // counted, not dropped.
    let text = |e: &&str| {
        e.split_once("] ")
            .map(|x| x.1.to_string())
            .unwrap_or_default()
    };
    for w in events.windows(2) {
        assert_ne!(text(&w[0]), text(&w[1]), "{w:?}");
    }
    let rechecks: usize = events
        .iter()
        .filter_map(|e| e.split("re-checked ").nth(1))
        .filter_map(|r| r.split(' ').next()?.parse::<usize>().ok())
        .sum();
    assert!(rechecks >= 50, "{rechecks} re-checks counted: {events:#?}");
    // The verdict first, then what failed (nothing here).
    assert!(
        events.last().unwrap().contains("verdict: PASS"),
        "{events:#?}"
    );

    let figs = trilimb::report::log::figures(&bytes, "moving").unwrap();
    assert_printable(&figs);
    let path = figs.iter().find(|f| f.name == "cup_path").unwrap();
    use trilimb::report::plot::Style;
    for (panel, along) in path.panels.iter().zip([1usize, 2]) {
        let outlines: Vec<&trilimb::report::plot::Series> = path_outlines(panel, Style::Outline);
        assert_eq!(outlines.len(), 3, "{}: spawn, closest, last", panel.title);
        // The capsule's real footprint: 2 x 15 mm across, 60 mm + 2 x 15 mm long, not a dot.
        for o in &outlines {
            let ext = |k: usize| {
                let v = o.points.iter().map(|p| if k == 0 { p.0 } else { p.1 });
                v.clone().fold(f64::NEG_INFINITY, f64::max) - v.fold(f64::INFINITY, f64::min)
            };
            assert!(
                ext(0).max(ext(1)) > 0.029,
                "{}: {:?}",
                panel.title,
                (ext(0), ext(1))
            );
        }
        // It moved: seen from above, where it sweeps along y, its first and last outlines
        // are far apart (its centre travels 0.6 m).
        let centre = |o: &trilimb::report::plot::Series| {
            let n = o.points.len() as f64;
            let (x, y) = o
                .points
                .iter()
                .fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
            (x / n, y / n)
        };
        if along == 1 {
            let (a, b) = (centre(outlines[0]), centre(outlines[2]));
            assert!((a.0 - b.0).hypot(a.1 - b.1) > 0.1, "{}", panel.title);
        }
        let surfaces = path_outlines(panel, Style::Surface);
        // The wall in both views; the floor seen edge-on only from the side.
        assert_eq!(surfaces.len(), along, "{}", panel.title);
        let wall = surfaces
            .iter()
            .find(|s| s.label.starts_with("wall"))
            .unwrap();
        assert!(wall
            .points
            .iter()
            .all(|p| (p.0 - wall.points[0].0).abs() < 1e-9));
    }
    let _ = std::fs::remove_dir_all(&d);
}

fn path_outlines(
    p: &trilimb::report::plot::Panel,
    style: trilimb::report::plot::Style,
) -> Vec<&trilimb::report::plot::Series> {
    p.series.iter().filter(|s| s.style == style).collect()
}

/// The sweep figures: units on the swept axis, the summary's three bins, integer counts,
/// and "no failures" rather than an empty chart when every run passed.
#[test]
fn sweep_figures_have_units_the_summarys_bins_and_say_no_failures() {
    use trilimb::batch::sweep::RunLine;
    let line = |seed: u64, latency: f64, passed: bool| -> RunLine {
        serde_json::from_value(serde_json::json!({
            "scenario": "s", "planner": "script", "seed": seed, "passed": passed,
            "status": if passed { "pass" } else { "fail" },
            "failed": if passed { vec![] } else { vec!["task_complete"] },
            "drawn": {"perception_latency": latency, "position_offset": [latency, 0.0, 0.0]},
            "measured": [], "sim_time": 1.0, "time_to_goal": null, "min_clearance": null,
            "log": null, "timing": {"wall": 1.0, "plan_median": null},
        }))
        .unwrap_or_else(|e| panic!("{e}"))
    };
    let all_pass: Vec<RunLine> = (0..12)
        .map(|i| line(i, 0.1 + 0.02 * i as f64, true))
        .collect();
    let figs = trilimb::report::sweep::figures(&all_pass);
    assert_printable(&figs);
    let success = figs.iter().find(|f| f.name == "sweep_success").unwrap();
    let p = &success.panels[0];
    assert_eq!(p.x_label, "perception_latency (s)");
    assert_eq!(
        p.series[0].points.len(),
        trilimb::batch::sweep::CATEGORY_BINS
    );
    let offset = success
        .panels
        .iter()
        .find(|p| p.x_label.starts_with("position_offset[0]"))
        .unwrap();
    assert_eq!(offset.x_label, "position_offset[0] x (m)");
    let failures = figs.iter().find(|f| f.name == "sweep_failures").unwrap();
    assert!(failures.panels[0]
        .note
        .as_deref()
        .unwrap()
        .starts_with("no failures"));
    let mixed: Vec<RunLine> = (0..12)
        .map(|i| line(i, 0.1 + 0.02 * i as f64, i % 3 != 0))
        .collect();
    let figs = trilimb::report::sweep::figures(&mixed);
    let failures = figs.iter().find(|f| f.name == "sweep_failures").unwrap();
    assert!(failures.panels[0].note.is_none() && failures.panels[0].integer_y);
    assert_eq!(failures.panels[0].series[0].points, [(0.0, 4.0)]);
    // Tick labels for people: no "-0".
    assert_eq!(trilimb::report::plot::tick(-1e-17, 0.2), "0.0");
    assert_eq!(trilimb::report::plot::tick(-0.25, 0.05), "-0.25");
}

/// A `--vary` sweep of four values (7 runs each, passing 7, 5, 2, 0): the summary and the
/// figure give one bin per value, with its own count, not three equal-width bins that
/// lump two values together.
#[test]
fn a_varied_key_gets_one_bin_per_value_in_the_summary_and_the_figure() {
    use trilimb::batch::sweep::{categories, RunLine};
    let values = [1.0, 10.0, 30.0, 100.0];
    let passing = [7, 5, 2, 0];
    let mut lines: Vec<RunLine> = Vec::new();
    for (v, k) in values.iter().zip(passing) {
        for seed in 0..7u64 {
            let passed = seed < k;
            lines.push(
                serde_json::from_value(serde_json::json!({
                    "scenario": format!("s@planning.cpu_factor={v}"), "planner": "vsga",
                    "seed": seed, "passed": passed,
                    "status": if passed { "pass" } else { "fail" },
                    "failed": if passed { vec![] } else { vec!["task_complete"] },
                    "drawn": {"planning.cpu_factor": v, "spawn_delay": 0.1 * seed as f64},
                    "varied": {"key": "planning.cpu_factor", "value": v},
                    "measured": [], "sim_time": 1.0, "time_to_goal": null,
                    "min_clearance": null, "log": null,
                    "timing": {"wall": 1.0, "plan_median": null},
                }))
                .unwrap_or_else(|e| panic!("{e}")),
            );
        }
    }
    let t = categories(&lines);
    let per: Vec<(u64, u64)> = t
        .iter()
        .filter(|(n, _)| n.starts_with("planning.cpu_factor"))
        .map(|(_, c)| *c)
        .collect();
    assert_eq!(per, vec![(7, 7), (5, 7), (2, 7), (0, 7)]);
    // A drawn key keeps the three equal-width bins.
    let drawn = t
        .iter()
        .filter(|(n, _)| n.starts_with("spawn_delay"))
        .count();
    assert_eq!(drawn, 3);
    let figs = trilimb::report::sweep::figures(&lines);
    let success = figs.iter().find(|f| f.name == "sweep_success").unwrap();
    let p = success
        .panels
        .iter()
        .find(|p| p.x_label.starts_with("planning.cpu_factor"))
        .unwrap();
    let points: Vec<(f64, f64)> = p.series[0].points.clone();
    let expect: Vec<(f64, f64)> = values
        .iter()
        .zip(passing)
        .map(|(v, k)| (*v, 100.0 * k as f64 / 7.0))
        .collect();
    assert_eq!(points.len(), 4);
    for (a, b) in points.iter().zip(&expect) {
        assert!(
            (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9,
            "{points:?}"
        );
    }
}
