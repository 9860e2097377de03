//! The bad-input corpus (`tests/bad_input/`, listed in its MANIFEST): every file is refused
//! with exit code 2, an error naming the file and the offending key or line, no panic and
//! no log file left behind. Commands: `run` (a scenario), `model` (a sidecar), `rules` (a
//! fuzzy rule file, read by the library as `trilimb run` reads a scenario's rules).

use std::path::PathBuf;
use std::process::Command;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/bad_input")
}

#[test]
fn every_file_of_the_corpus_is_refused_with_a_named_error() {
    let manifest = std::fs::read_to_string(dir().join("MANIFEST")).unwrap();
    let out_dir = std::env::temp_dir().join(format!("trilimb-bad-corpus-{}", std::process::id()));
    std::fs::create_dir_all(&out_dir).unwrap();
    let mut checked = 0;
    let mut problems = Vec::new();
    for line in manifest
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let parts: Vec<&str> = line.split(" | ").collect();
        let (file, command, expect) = (parts[0], parts[1], parts[2]);
        let path = dir().join(file);
        let log = out_dir.join(format!("{file}.mcap"));
        if command == "rules" {
            match trilimb::plan::compliance::RuleBase::load(&path) {
                Ok(_) => problems.push(format!("{file}: the rule file loads")),
                Err(e) => {
                    let e = e.to_string();
                    if !e.contains(expect) || !e.contains(file) || !e.contains("bad input") {
                        problems.push(format!("{file}: {e}"));
                    }
                }
            }
            checked += 1;
            continue;
        }
        let o = match command {
            "run" => Command::new(env!("CARGO_BIN_EXE_trilimb"))
                .args(["run", "-q"])
                .arg(&path)
                .arg("--out")
                .arg(&log)
                .output()
                .unwrap(),
            _ => Command::new(env!("CARGO_BIN_EXE_trilimb"))
                .arg("model")
                .arg(&path)
                .output()
                .unwrap(),
        };
        let err = String::from_utf8_lossy(&o.stderr);
        let name = file.trim_end_matches(".toml").trim_end_matches(".model");
        let names_file = err.contains(name);
        if o.status.code() != Some(2)
            || !err.contains(expect)
            || !names_file
            || err.contains("panicked")
            || log.exists()
        {
            problems.push(format!("{file}: exit {:?}, stderr: {err}", o.status.code()));
        }
        checked += 1;
    }
    assert!(checked >= 40, "only {checked} files in the corpus");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    let _ = std::fs::remove_dir_all(&out_dir);
}

/// Regression (issue 17, item 25): `rules_unknown_set.toml` sat in the corpus without a
/// MANIFEST line, so no test read it. Every file of the folder is listed, or is named by a
/// listed file (a sidecar's URDF, a scenario's rule file).
#[test]
fn every_file_of_the_corpus_is_listed_or_used_by_a_listed_file() {
    let manifest = std::fs::read_to_string(dir().join("MANIFEST")).unwrap();
    let listed: Vec<&str> = manifest
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| l.split(" | ").next().unwrap())
        .collect();
    let texts: Vec<String> = listed
        .iter()
        .map(|f| String::from_utf8_lossy(&std::fs::read(dir().join(f)).unwrap()).to_string())
        .collect();
    let mut orphans = Vec::new();
    for e in std::fs::read_dir(dir()).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        if name == "MANIFEST" || listed.contains(&name.as_str()) {
            continue;
        }
        if !texts.iter().any(|t| t.contains(&format!("\"{name}\""))) {
            orphans.push(name);
        }
    }
    assert!(orphans.is_empty(), "not in the MANIFEST: {orphans:?}");
}

#[test]
fn a_fifty_megabyte_file_is_refused_without_reading_it_all() {
    let d = std::env::temp_dir().join(format!("trilimb-big-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let big = d.join("huge.toml");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len(50 << 20).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_trilimb"))
        .args(["run", "-q", "--no-record"])
        .arg(&big)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("huge.toml") && err.contains("bytes"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}
