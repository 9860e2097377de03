//! Issue 25's bad values, each a class: every input is refused with exit code 2, an error
//! naming the file and the key (as a token), no panic, no log, and at once. Scenarios are
//! bundled ones with one key set (through the `toml` crate, so the rest of the file stays
//! as it is); models are copies of the bundled one with one value changed.

mod common;

use common::{bin, root};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

fn tmp(name: &str) -> PathBuf {
    common::tmp("values", name)
}

/// Whether `key` occurs in `text` as a token: not inside a longer name.
fn has_token(text: &str, key: &str) -> bool {
    let word = |c: char| c.is_ascii_alphanumeric() || c == '_';
    text.match_indices(key).any(|(i, _)| {
        let before = text[..i].chars().next_back().is_none_or(|c| !word(c));
        let after = text[i + key.len()..]
            .chars()
            .next()
            .is_none_or(|c| !word(c));
        before && after
    })
}

/// Exit 2, the file and every key named, no panic.
fn assert_refused(o: &Output, file: &str, keys: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{file} {keys:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(file), "does not name {file}: {err}");
    for k in keys {
        assert!(has_token(&err, k), "does not name {k}: {err}");
    }
}

/// `doc` with the dotted `path` set to `value` (tables made as needed).
fn set(doc: &mut toml::Table, path: &str, value: toml::Value) {
    let parts: Vec<&str> = path.split('.').collect();
    let mut t = doc;
    for p in &parts[..parts.len() - 1] {
        t = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .unwrap();
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
}

/// A bundled scenario with `edits` applied, written to `dir/file` with its model and rule
/// paths made absolute.
fn scenario(dir: &Path, base: &str, file: &str, edits: &[(&str, toml::Value)]) -> PathBuf {
    let text = std::fs::read_to_string(root().join("worlds").join(base)).unwrap();
    let mut doc: toml::Table = text.parse().unwrap();
    let models = root().join("models");
    let abs = |s: &str| s.replace("../models", &models.display().to_string());
    let model = doc["robot"]["model"].as_str().unwrap().to_string();
    set(&mut doc, "robot.model", toml::Value::String(abs(&model)));
    if let Some(r) = doc
        .get("task")
        .and_then(|t| t.get("compliance"))
        .and_then(|c| c.get("rules"))
        .and_then(|r| r.as_str())
        .map(abs)
    {
        set(&mut doc, "task.compliance.rules", toml::Value::String(r));
    }
    for (k, v) in edits {
        set(&mut doc, k, v.clone());
    }
    let p = dir.join(file);
    std::fs::write(&p, toml::to_string(&doc).unwrap()).unwrap();
    p
}

fn f(v: f64) -> toml::Value {
    toml::Value::Float(v)
}

/// Runs `trilimb ARGS`; fails the test if it has not ended after `limit`.
fn trilimb(args: &[&std::ffi::OsStr], limit: Duration) -> Output {
    common::output_within(Command::new(bin()).args(args), limit)
        .unwrap_or_else(|| panic!("{args:?} still running after {limit:?}"))
}

/// `trilimb run -q SCENARIO --out LOG`: refused, naming `keys`, and no log (nor its
/// temporary file) written.
fn run_refused(sc: &Path, keys: &[&str]) {
    let name = sc.file_name().unwrap().to_string_lossy().to_string();
    run_refused_naming(sc, &name, keys, Duration::from_secs(30));
}

/// [`run_refused`], the error naming `file` (the scenario, or a file it names).
fn run_refused_naming(sc: &Path, file: &str, keys: &[&str], limit: Duration) {
    let dir = sc.parent().unwrap();
    let log = dir.join("never.mcap");
    let o = trilimb(
        &[
            "run".as_ref(),
            "-q".as_ref(),
            sc.as_os_str(),
            "--out".as_ref(),
            log.as_os_str(),
        ],
        limit,
    );
    assert_refused(&o, file, keys);
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with("never.mcap"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// Issue 25, item 12: keys a shape does not use were not checked (a box with
/// `radius = 7, length = -3` ran and passed). Every key an obstacle's shape does not use
/// is refused, and so is a step key its kind ignores.
#[test]
fn an_obstacle_key_its_shape_does_not_use_is_refused() {
    let d = tmp("shape-keys");
    let cases: [(&str, &str, toml::Value); 7] = [
        ("box", "radius", f(7.0)),
        ("box", "length", f(-3.0)),
        (
            "sphere",
            "size",
            toml::Value::try_from([0.1, 0.1, 0.1]).unwrap(),
        ),
        ("sphere", "length", f(0.1)),
        (
            "capsule",
            "size",
            toml::Value::try_from([0.1, 0.1, 0.1]).unwrap(),
        ),
        (
            "cylinder",
            "size",
            toml::Value::try_from([0.1, 0.1, 0.1]).unwrap(),
        ),
        ("sphere", "radius", f(0.05)),
    ];
    for (i, (shape, key, value)) in cases.into_iter().enumerate() {
        let mut o = toml::Table::new();
        o.insert("name".into(), "thing".into());
        o.insert("shape".into(), shape.into());
        o.insert("spawn".into(), f(1.0));
        o.insert(
            "xyz".into(),
            toml::Value::try_from([0.5, 0.5, 0.1]).unwrap(),
        );
        // Each shape's own keys, then the one it does not use.
        match shape {
            "box" => o.insert(
                "size".into(),
                toml::Value::try_from([0.1, 0.1, 0.1]).unwrap(),
            ),
            "sphere" => o.insert("radius".into(), f(0.05)),
            _ => {
                o.insert("radius".into(), f(0.05));
                o.insert("length".into(), f(0.1))
            }
        };
        o.insert(key.into(), value);
        let sc = scenario(
            &d,
            "stand.toml",
            &format!("shape{i}.toml"),
            &[("obstacle", toml::Value::Array(vec![toml::Value::Table(o)]))],
        );
        if i == 6 {
            // A sphere with only its radius is fine: the check is not a blanket refusal.
            let text = std::fs::read_to_string(&sc).unwrap();
            assert!(trilimb::scenario::Scenario::parse(&sc, text).is_ok());
            continue;
        }
        run_refused(&sc, &[&format!("obstacle[0].{key}")]);
    }
    // The same class in a step: a body shift's `margin` applies only with `unload`.
    let text = std::fs::read_to_string(root().join("worlds/step_floor.toml"))
        .unwrap()
        .replace("../models", &root().join("models").display().to_string())
        .replacen(
            "unload = \"a\"\nmargin = 0.06",
            "by = [0.01, 0.0, 0.0]\nmargin = 0.06",
            1,
        );
    let sc = d.join("margin.toml");
    std::fs::write(&sc, text).unwrap();
    run_refused(&sc, &["task.step[1].margin"]);
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 16: a minimum above its maximum panicked in `clamp`. Every min/max pair
/// of the planner tables is checked; the error names the table and the key.
#[test]
fn every_min_max_pair_of_the_planner_tables_is_checked() {
    let d = tmp("pairs");
    type Case<'a> = (&'a str, &'a [(&'a str, f64)], &'a str);
    let cases: [Case; 4] = [
        (
            "reach_static.toml",
            &[("task.ga.min_step_deg", 5.0), ("task.ga.step_deg", 2.0)],
            "task.ga.min_step_deg",
        ),
        (
            "reach_dynamic.toml",
            &[("task.vsga.pc_min", 0.9), ("task.vsga.pc_max", 0.5)],
            "task.vsga.pc_min",
        ),
        (
            "reach_dynamic.toml",
            &[("task.vsga.pm_min", 0.2), ("task.vsga.pm_max", 0.1)],
            "task.vsga.pm_min",
        ),
        (
            "climb_wall.toml",
            &[
                ("task.two_grade.stop_clearance", 0.03),
                ("task.two_grade.threat_clearance", 0.03),
            ],
            "task.two_grade.stop_clearance",
        ),
    ];
    for (i, (base, edits, key)) in cases.iter().enumerate() {
        let edits: Vec<(&str, toml::Value)> = edits.iter().map(|(k, v)| (*k, f(*v))).collect();
        let sc = scenario(&d, base, &format!("pair{i}.toml"), &edits);
        run_refused(&sc, &[key]);
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 25: `[task.two_grade] attempts = 0` was accepted and the climb never
/// started. Refused.
#[test]
fn zero_first_grade_attempts_are_refused() {
    let d = tmp("attempts");
    let sc = scenario(
        &d,
        "climb_wall.toml",
        "attempts.toml",
        &[("task.two_grade.attempts", toml::Value::Integer(0))],
    );
    run_refused(&sc, &["task.two_grade.attempts"]);
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 24: `rules = "."` said the rule file does not exist: it is a folder. A
/// folder (or device) named where a file belongs is refused as what it is, for the rule
/// file and the model.
#[test]
fn a_folder_where_a_file_belongs_is_refused_as_a_folder() {
    let d = tmp("folder");
    for (i, (key, value)) in [
        ("task.compliance.rules", "."),
        ("robot.model", "."),
        ("robot.model", "/dev/null"),
    ]
    .into_iter()
    .enumerate()
    {
        let sc = scenario(
            &d,
            "climb_wall.toml",
            &format!("folder{i}.toml"),
            &[(key, toml::Value::String(value.into()))],
        );
        run_refused(&sc, &[key]);
        let o = Command::new(bin())
            .args(["run", "-q", "--no-record"])
            .arg(&sc)
            .output()
            .unwrap();
        assert!(
            !String::from_utf8_lossy(&o.stderr).contains("does not exist"),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 26: a start stance outside the joint limits gave `physics_diverged` (2.5e13
/// N of shear) or `infeasible`. Every stance angle outside its joint's limits is bad input.
#[test]
fn a_start_stance_outside_the_joint_limits_is_refused() {
    let d = tmp("stance");
    let cases: [(&str, toml::Value); 5] = [
        ("robot.stance_hip_pitch_deg", f(1e10)),
        ("robot.stance_hip_pitch_deg", f(100.0)),
        ("robot.stance_hip_pitch_deg", f(1e20)),
        ("robot.stance_knee_deg", f(10.0)),
        (
            "robot.stance_hip_yaw_deg",
            toml::Value::try_from([0.0, 75.0, 0.0]).unwrap(),
        ),
    ];
    for (i, (key, v)) in cases.into_iter().enumerate() {
        let sc = scenario(&d, "stand.toml", &format!("stance{i}.toml"), &[(key, v)]);
        let key = if key.ends_with("yaw_deg") {
            "robot.stance_hip_yaw_deg[1]"
        } else {
            key
        };
        run_refused(&sc, &[key]);
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 27: a verdict printed a 300-digit tolerance. Tolerances and limits are
/// bounded (refused past 100 m, naming the key), and the verdict shows every number so
/// that it reads back as the file's value: a 0.1 µm drift limit is not "0.000 mm".
#[test]
fn verdict_numbers_read_back_as_the_file_gives_them() {
    let d = tmp("numbers");
    for (key, v) in [
        ("criteria.max_body_drift", 1e300),
        ("task.drift_limit", 1e300),
        ("criteria.min_clearance", 1e300),
    ] {
        let sc = scenario(&d, "stand.toml", "huge.toml", &[(key, f(v))]);
        run_refused(&sc, &[key]);
    }
    for limit in [1e-7, 99.5] {
        let sc = scenario(
            &d,
            "stand.toml",
            "drift.toml",
            &[("criteria.max_body_drift", f(limit)), ("duration", f(0.5))],
        );
        let o = Command::new(bin())
            .args(["run", "--no-record", "-q"])
            .arg(&sc)
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        let line = out
            .lines()
            .find(|l| has_token(l, "max_body_drift"))
            .unwrap_or_else(|| panic!("{out}"));
        let shown = line
            .split("<= ")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .unwrap_or_else(|| panic!("{line}"));
        let mm: f64 = shown.parse().unwrap_or_else(|_| panic!("{line}"));
        assert!(
            (mm - limit * 1e3).abs() <= 1e-3 * limit * 1e3,
            "{line}: shows {mm} mm for {limit} m"
        );
        assert!(line.len() < 200, "{line}");
    }
    // The formatter itself: at most a dozen characters whatever the magnitude.
    for v in [1e300, -1e300, 1e-300, 123.456, 0.0] {
        let s = trilimb::error::num::fixed(v, 1);
        assert!(s.len() <= 12, "{v}: {s}");
        let back: f64 = s.parse().unwrap();
        assert!((back - v).abs() <= 1e-3 * v.abs().max(0.1), "{v}: {s}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// A copy of the bundled model in `dir` as `<name>.model.toml` and `<name>.urdf`, its
/// sidecar and URDF texts passed through `side` and `urdf`.
fn model(
    dir: &Path,
    name: &str,
    side: impl Fn(String) -> String,
    urdf: impl Fn(String) -> String,
) -> PathBuf {
    let m = root().join("models");
    let s = std::fs::read_to_string(m.join("three_limb.toml"))
        .unwrap()
        .replace("\"three_limb.urdf\"", &format!("\"{name}.urdf\""));
    let u = std::fs::read_to_string(m.join("three_limb.urdf")).unwrap();
    std::fs::write(dir.join(format!("{name}.urdf")), urdf(u)).unwrap();
    let p = dir.join(format!("{name}.model.toml"));
    std::fs::write(&p, side(s)).unwrap();
    p
}

/// `trilimb model SIDECAR` and `trilimb run` of the stand on it: both refused, naming
/// `file` (the sidecar or the URDF) and `keys`.
fn model_refused(sidecar: &Path, file: &str, keys: &[&str], limit: Duration) {
    let o = trilimb(&["model".as_ref(), sidecar.as_os_str()], limit);
    assert_refused(&o, file, keys);
    let sc = scenario(
        sidecar.parent().unwrap(),
        "stand.toml",
        "on_model.toml",
        &[(
            "robot.model",
            toml::Value::String(sidecar.display().to_string()),
        )],
    );
    run_refused_naming(&sc, file, keys, limit);
}

/// Issue 25, item 13: `model` exited 0 on models that `run` refuses or that are wrong (two
/// `<robot>` roots, three limbs named `a`, an unknown `paper_joint_map` key). The model's
/// validation is one, and both commands refuse each.
#[test]
fn model_and_run_refuse_the_same_wrong_models() {
    let d = tmp("model-one");
    let second_root =
        |u: String| format!("{u}\n<robot name=\"other\"><link name=\"x\"/></robot>\n");
    let p = model(&d, "two_roots", |s| s, second_root);
    model_refused(&p, "two_roots.urdf", &["line"], Duration::from_secs(20));
    let all_a = |s: String| {
        s.replace("name = \"b\"", "name = \"a\"")
            .replace("name = \"c\"", "name = \"a\"")
    };
    let p = model(&d, "all_a", all_a, |u| u);
    model_refused(
        &p,
        "all_a.model.toml",
        &["limb[1].name"],
        Duration::from_secs(20),
    );
    let p = model(
        &d,
        "limb_x",
        |s| s.replace("name = \"c\"", "name = \"x\""),
        |u| u,
    );
    model_refused(
        &p,
        "limb_x.model.toml",
        &["limb[2].name"],
        Duration::from_secs(20),
    );
    for key in ["theta99", "theta0", "theta2"] {
        let p = model(
            &d,
            key,
            |s| {
                s.replace(
                    "theta7 = \"knee\"",
                    &format!("theta7 = \"knee\"\n{key} = \"knee\""),
                )
            },
            |u| u,
        );
        let file = format!("{key}.model.toml");
        model_refused(
            &p,
            &file,
            &[&format!("paper_joint_map.{key}")],
            Duration::from_secs(20),
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 14: model numbers were checked only for "finite and > 0", then used as
/// f32 by the physics: 1e39 (infinite in f32) and 1e-300 (zero in f32) passed. Every
/// number is bounded physically; each is refused by `model` and `run`, naming the key.
#[test]
fn model_numbers_are_bounded_physically_and_in_f32() {
    let d = tmp("model-bounds");
    let sidecar: [(&str, &str, &str); 8] = [
        ("armature = 0.02 ", "armature = 1e39 ", "worm.armature"),
        (
            "brake_stiffness = 200.0",
            "brake_stiffness = 1e39",
            "ankle.brake_stiffness",
        ),
        ("friction = 0.9 ", "friction = 1e39 ", "cup.friction"),
        ("damping = 30.0 ", "damping = 1e-300 ", "worm.damping"),
        ("pull_off = 120.0 ", "pull_off = 1e12 ", "cup.pull_off"),
        (
            "speed_limit = 1.0 ",
            "speed_limit = 1e-300 ",
            "worm.speed_limit",
        ),
        (
            "vacuum_delay = 0.3 ",
            "vacuum_delay = 1e30 ",
            "cup.vacuum_delay",
        ),
        ("radius = 0.021", "radius = 1e-300", "bar[0].radius"),
    ];
    let urdf: [(&str, &str, &str); 6] = [
        ("<mass value=\"2.6\"/>", "<mass value=\"1e39\"/>", "<mass>"),
        (
            "<mass value=\"2.6\"/>",
            "<mass value=\"1e-300\"/>",
            "<mass>",
        ),
        ("ixx=\"0.00362375\"", "ixx=\"1e-300\"", "ixx"),
        (
            "<box size=\"0.04 0.03 0.03\"/>",
            "<box size=\"1e-300 0.03 0.03\"/>",
            "size[0]",
        ),
        (
            "<box size=\"0.04 0.03 0.03\"/>",
            "<box size=\"1e39 0.03 0.03\"/>",
            "size[0]",
        ),
        ("effort=\"10\"", "effort=\"1e39\"", "effort"),
    ];
    // Each edit in the sidecar (its first occurrence) or the URDF (every occurrence: a
    // visual comes before its collision shape).
    let edits = sidecar
        .into_iter()
        .map(|e| (e, true))
        .chain(urdf.into_iter().map(|e| (e, false)));
    for (i, ((from, to, key), in_sidecar)) in edits.enumerate() {
        let name = format!("edit{i}");
        let edit = |t: String| {
            assert!(t.contains(from), "{from}");
            if in_sidecar {
                t.replacen(from, to, 1)
            } else {
                t.replace(from, to)
            }
        };
        let p = if in_sidecar {
            model(&d, &name, edit, |u| u)
        } else {
            model(&d, &name, |s| s, edit)
        };
        let file = format!("{name}.{}", if in_sidecar { "model.toml" } else { "urdf" });
        model_refused(&p, &file, &[key], Duration::from_secs(20));
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 19: a 1.4 MB URDF of 200,000 nested elements overflowed the stack
/// (SIGABRT after 77 s) in `model` and `run`. The nesting is bounded before the XML parser
/// recurses: refused within seconds, naming the file and the line.
#[test]
fn a_deeply_nested_urdf_is_refused_before_the_parser_recurses() {
    let d = tmp("nesting");
    let deep = |u: String| {
        let n = 200_000;
        let nest = format!("{}{}", "<x>".repeat(n), "</x>".repeat(n));
        u.replacen(
            "<link name=\"base_link\">",
            &format!("{nest}<link name=\"base_link\">"),
            1,
        )
    };
    let p = model(&d, "deep", |s| s, deep);
    assert!(std::fs::metadata(d.join("deep.urdf")).unwrap().len() > 1_400_000);
    model_refused(&p, "deep.urdf", &["line"], Duration::from_secs(20));
    let _ = std::fs::remove_dir_all(&d);
}

/// Issue 25, item 20: 30,000 collision spheres on one link (a 3 MB URDF) made `run` abort
/// allocating 4 GiB. Collision shapes are bounded per link and in all.
#[test]
fn collision_shapes_are_bounded_per_link_and_in_all() {
    let d = tmp("shapes");
    let sphere = "<collision><geometry><sphere radius=\"0.01\"/></geometry></collision>";
    let one_link = |u: String| {
        u.replacen(
            "<link name=\"base_link\">",
            &format!("<link name=\"base_link\">{}", sphere.repeat(30_000)),
            1,
        )
    };
    let p = model(&d, "one_link", |s| s, one_link);
    model_refused(&p, "one_link.urdf", &["base_link"], Duration::from_secs(20));
    // 22 links with 60 each: within the per-link bound, past the total.
    let every_link = |u: String| u.replace("</link>", &format!("{}</link>", sphere.repeat(60)));
    let p = model(&d, "every_link", |s| s, every_link);
    model_refused(
        &p,
        "every_link.urdf",
        &["<collision>"],
        Duration::from_secs(20),
    );
    let _ = std::fs::remove_dir_all(&d);
}
