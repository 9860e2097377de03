//! The book under `docs/` against the code, so that it cannot go stale: the generated
//! Reference pages are what the code prints; every key a bundled scenario uses is
//! documented; the channel page names the channels a real log has; the Results index lists
//! every page of `docs/results/`. (The documented keys against the parser:
//! `tests/book_keys.rs`.)
//!
//! `TRILIMB_BLESS=1 cargo test --release --test book` rewrites the generated pages.

mod common;
mod reference;

use common::{bin, root};
use reference::{documented, join};
use std::collections::BTreeSet;

/// Compares a committed generated page with what the code makes now (or rewrites it).
fn same_as_committed(page: &str, now: &str) {
    let path = root().join(page);
    if std::env::var_os("TRILIMB_BLESS").is_some() {
        std::fs::write(&path, now).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != now {
        let line = committed
            .lines()
            .zip(now.lines())
            .position(|(a, b)| a != b)
            .map_or(committed.lines().count().min(now.lines().count()), |i| i);
        panic!(
            "{page} differs from what the code generates (first at line {}: committed {:?}, now {:?}); \
             run `TRILIMB_BLESS=1 cargo test --release --test book` and commit it",
            line + 1,
            committed.lines().nth(line),
            now.lines().nth(line)
        );
    }
}

#[test]
fn the_cli_reference_is_what_the_parser_prints() {
    let out = std::process::Command::new(bin())
        .args(["docs", "cli"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let now = String::from_utf8(out.stdout).unwrap();
    // The page is the parser's: every command `trilimb --help` lists has its section.
    for c in [
        "run", "suite", "sweep", "merge", "compare", "inspect", "report", "model",
    ] {
        assert!(now.contains(&format!("## `trilimb {c}`")), "{c}");
    }
    same_as_committed("docs/reference/cli.md", &now);
}

#[test]
fn the_planner_parameter_reference_is_the_declarations() {
    let now = trilimb::cli::reference::planner_parameters();
    same_as_committed("docs/reference/planner-parameters.md", &now);
}

#[test]
fn the_channel_reference_is_the_recorder_and_a_real_log_has_those_channels() {
    same_as_committed(
        "docs/reference/channels.md",
        &trilimb::cli::channels::page(),
    );
    // The main job writes every channel: its log's topics and schemas are the page's.
    let dir = common::tmp("book", "channels");
    let log = dir.join("main.mcap");
    let run = std::process::Command::new(bin())
        .current_dir(root())
        .args([
            "run",
            "-q",
            "worlds/climb_wall_sudden_obstacle.toml",
            "--out",
        ])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let out = std::process::Command::new(bin())
        .args(["inspect", "--json"])
        .arg(&log)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let in_log: BTreeSet<(String, String)> = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["topic"].as_str().unwrap().to_string(),
                c["schema"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let documented: BTreeSet<(String, String)> = trilimb::cli::channels::topics()
        .into_iter()
        .map(|(t, s)| (t.to_string(), s))
        .collect();
    assert_eq!(in_log, documented);
    let _ = std::fs::remove_dir_all(&dir);
}

fn bundled_scenarios() -> Vec<std::path::PathBuf> {
    let mut v = common::files_with("worlds", "toml");
    v.extend(common::files_with("worlds/sweeps", "toml"));
    v
}

/// Every key path of a TOML value, an array of tables as `key[]`.
fn key_paths(v: &toml::Value, prefix: &str, out: &mut BTreeSet<String>) {
    let Some(t) = v.as_table() else { return };
    for (k, x) in t {
        let p = join(prefix, k);
        out.insert(p.clone());
        match x {
            toml::Value::Array(a) if a.iter().all(|e| e.is_table()) => {
                for e in a {
                    key_paths(e, &format!("{p}[]"), out);
                }
            }
            _ => key_paths(x, &p, out),
        }
    }
}

/// Issue 17 item 28, now against the Reference: every key every bundled scenario uses is
/// documented, at its own table.
#[test]
fn every_key_a_bundled_scenario_uses_is_in_the_reference() {
    let doc = documented();
    let mut missing = vec![];
    let files = bundled_scenarios();
    assert!(files.len() >= 12, "the bundled scenarios are found");
    for f in &files {
        let v: toml::Value = toml::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
        let mut paths = BTreeSet::new();
        key_paths(&v, "", &mut paths);
        for p in paths {
            if !doc.contains(&p) {
                missing.push(format!("{}: {p}", f.display()));
            }
        }
    }
    assert!(missing.is_empty(), "not in docs/reference: {missing:#?}");
}

/// The Results index (`docs/results/README.md`) links every dated page of the folder (that
/// every link resolves is `every_link_in_the_book_resolves`).
#[test]
fn the_results_index_lists_every_results_page() {
    let dir = root().join("docs/results");
    let index = std::fs::read_to_string(dir.join("README.md")).unwrap();
    let mut pages = BTreeSet::new();
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        if name.ends_with(".md") && name != "README.md" {
            pages.insert(name);
        }
    }
    assert!(!pages.is_empty());
    let unlisted: Vec<_> = pages
        .iter()
        .filter(|p| !index.contains(&format!("]({p})")))
        .collect();
    assert!(
        unlisted.is_empty(),
        "not in docs/results/README.md: {unlisted:?}"
    );
}

/// Every relative link and image of the book points at a file that exists (outside code
/// blocks; anchors are not checked).
#[test]
fn every_link_in_the_book_resolves() {
    let mut broken = vec![];
    let pages = common::book_pages();
    assert!(pages.len() >= 30, "{} pages", pages.len());
    for page in &pages {
        let text = std::fs::read_to_string(page).unwrap();
        let mut fenced = false;
        for line in text.lines() {
            if line.trim_start().starts_with("```") {
                fenced = !fenced;
            }
            if fenced {
                continue;
            }
            for (i, _) in line.match_indices("](") {
                let rest = &line[i + 2..];
                let Some(end) = rest.find(')') else { continue };
                let target = rest[..end].split('#').next().unwrap();
                if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                    continue;
                }
                let file = page.parent().unwrap().join(target);
                if !file.exists() {
                    broken.push(format!("{}: {target}", page.display()));
                }
            }
        }
    }
    assert!(broken.is_empty(), "broken links: {broken:#?}");
}
