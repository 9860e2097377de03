//! Recordings read back with the mcap crate: channels, schemas, counts, times, schema
//! validity of every message, the verdict, and files finished on failure, blow-up and
//! interruption.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{bin, on, root, Decoded};

fn tmp(name: &str) -> PathBuf {
    common::tmp("rec", name)
}

/// Writes a scenario into `dir` (models resolved against the repository).
fn scenario(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(format!("{name}.toml"));
    let models = root().join("models").display().to_string();
    std::fs::write(&p, text.replace("../models", &models)).unwrap();
    p
}

fn run(scenario: &Path, out: &Path) -> (i32, String) {
    let o = Command::new(bin())
        .args(["run", "-q"])
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).to_string(),
    )
}

/// Decodes a finished log (client-style, see `common::decode_log`) and returns its
/// messages with each topic's schema name.
fn read(path: &Path) -> (Vec<Decoded>, BTreeMap<String, String>) {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::read::Summary::read(&bytes)
        .unwrap()
        .expect("the file has a summary: it was finished");
    assert!(summary.stats.is_some(), "statistics are written");
    assert!(
        !summary.chunk_indexes.is_empty(),
        "chunk indexes are written"
    );
    let mut schemas = BTreeMap::new();
    for ch in summary.channels.values() {
        let s = ch.schema.as_ref().expect("every channel has a schema");
        assert_eq!(s.encoding, "protobuf");
        assert_eq!(ch.message_encoding, "protobuf");
        schemas.insert(ch.topic.clone(), s.name.clone());
    }
    (common::decode_log(&bytes), schemas)
}

fn verdict(msgs: &[Decoded]) -> serde_json::Value {
    let v = on(msgs, "/verdict");
    assert_eq!(v.len(), 1, "exactly one verdict");
    v[0].clone()
}

#[test]
fn recording_has_the_channels_schemas_and_decodable_messages() {
    let d = tmp("full");
    let out = d.join("obstacle_schedule.mcap");
    let (code, stdout) = run(&root().join("worlds/obstacle_schedule.toml"), &out);
    assert_eq!(code, 0, "{stdout}");
    assert!(
        stdout.contains(&format!("log: {}", out.display())),
        "{stdout}"
    );
    // No temporary file is left beside the finished log.
    let dir = out.parent().unwrap();
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".partial"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    let (msgs, schemas) = read(&out);
    // A scripted run writes no GA or two-grade telemetry (those channels are checked with
    // the GA and two-grade runs below); the planning clock charges its planner's one call
    // that did work (the steps' IK at the start) on /planner/calls.
    let expected: BTreeMap<&str, &str> = BTreeMap::from([
        ("/planner/calls", "planningcall.PlanningCall"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/scene", "foxglove.SceneUpdate"),
        ("/robot_description", "robotdescription.RobotDescription"),
        ("/events", "foxglove.Log"),
        ("/joint_states", "jointstates.JointStates"),
        ("/cups", "cups.Cups"),
        ("/clearance", "clearance.Clearance"),
        ("/plan", "foxglove.PosesInFrame"),
        ("/verdict", "verdict.Verdict"),
        ("/verdict/running", "verdict.Verdict"),
    ]);
    let got: BTreeMap<&str, &str> = schemas
        .iter()
        .map(|(t, n)| (t.as_str(), n.as_str()))
        .collect();
    assert_eq!(got, expected);
    // One /tf per control tick: 6 s at 100 Hz.
    assert_eq!(on(&msgs, "/tf").len(), 600);
    assert_eq!(on(&msgs, "/robot_description").len(), 1);
    // Times: log = publish, monotonic per channel.
    let mut last: HashMap<&str, u64> = HashMap::new();
    for m in &msgs {
        assert_eq!(m.log_time, m.publish_time);
        let l = last.entry(m.topic.as_str()).or_insert(0);
        assert!(m.log_time >= *l, "{} goes back in time", m.topic);
        *l = m.log_time;
    }
    // Each obstacle appears in the scene (and gets its own /tf frame) while it is in the
    // world, with its distance on /clearance; none is left at the end.
    let scene_ids = |v: &serde_json::Value| -> Vec<String> {
        v["entities"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["id"].as_str().unwrap().to_string())
            .collect()
    };
    let scenes = on(&msgs, "/scene");
    for name in ["sphere_over", "box_side", "capsule_passing"] {
        let id = format!("obstacle/{name}");
        assert!(scenes.iter().any(|s| scene_ids(s).contains(&id)), "{id}");
        assert!(on(&msgs, "/tf").iter().any(|t| t["transforms"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f["child_frame_id"] == id)));
        assert!(on(&msgs, "/clearance").iter().any(|c| c["obstacles"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o["obstacle"] == name && o["distance"].as_f64().unwrap() > 0.0)));
    }
    let last_scene = scene_ids(scenes.last().unwrap());
    assert!(!last_scene.iter().any(|i| i.starts_with("obstacle/")));
    assert!(last_scene.contains(&"surface/floor".to_string()));
    assert_eq!(verdict(&msgs)["status"], "pass");
    // The running verdict from t = 0, once a simulated second, ending with the verdict.
    let running: Vec<&Decoded> = msgs
        .iter()
        .filter(|m| m.topic == "/verdict/running")
        .collect();
    assert_eq!(running[0].log_time, 0);
    assert_eq!(running[0].value["status"], "running");
    assert!(running.len() >= 6, "{}", running.len());
    assert_eq!(running.last().unwrap().value, verdict(&msgs));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn the_logged_verdict_is_the_cli_verdict_on_a_failing_run() {
    let d = tmp("fail");
    let text = std::fs::read_to_string(root().join("worlds/stand.toml"))
        .unwrap()
        .replace("max_body_drift = 0.001", "max_body_drift = 0.000000001")
        .replace("duration = 10.5", "duration = 1.5")
        .replace("duration = 10.0", "duration = 1.0");
    let sc = scenario(&d, "strict", &text);
    let out = d.join("strict.mcap");
    let (code, stdout) = run(&sc, &out);
    assert_eq!(code, 1, "{stdout}");
    assert!(stdout.starts_with("FAIL"), "{stdout}");
    let (msgs, _) = read(&out);
    let v = verdict(&msgs);
    assert_eq!(v["status"], "fail");
    let failed: Vec<&str> = v["criteria"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["passed"] == false)
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(failed, ["max_body_drift"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_blown_up_run_still_leaves_a_finished_log_with_its_verdict() {
    let d = tmp("diverge");
    // A box driven through the robot at 2 km/s flings the links past any sane speed.
    let text = std::fs::read_to_string(root().join("worlds/stand.toml")).unwrap().replace("duration = 10.5", "duration = 2.0").replace("duration = 10.0", "duration = 1.5")
        + "\n[[obstacle]]\nname = \"bullet\"\nshape = \"box\"\nsize = [0.3, 0.3, 0.3]\nspawn = 0.5\nxyz = [-20.0, 0.0, 0.1]\npath = [{ t = 0.0, xyz = [-20.0, 0.0, 0.1] }, { t = 0.02, xyz = [20.0, 0.0, 0.1] }]\n";
    let sc = scenario(&d, "bullet", &text);
    let out = d.join("bullet.mcap");
    let (code, stdout) = run(&sc, &out);
    assert_eq!(code, 1, "{stdout}");
    assert!(stdout.contains("physics_diverged"), "{stdout}");
    let (msgs, _) = read(&out);
    assert_eq!(verdict(&msgs)["status"], "physics_diverged");
    let _ = std::fs::remove_dir_all(&d);
}

#[cfg(unix)]
#[test]
fn an_interrupted_run_finishes_its_log_with_the_verdict_interrupted() {
    interrupted_by("INT");
}

#[cfg(unix)]
#[test]
fn a_terminated_run_finishes_its_log_with_the_verdict_interrupted() {
    interrupted_by("TERM");
}

#[cfg(unix)]
fn interrupted_by(signal: &str) {
    let d = tmp(&format!("sig{signal}"));
    let text = std::fs::read_to_string(root().join("worlds/stand.toml"))
        .unwrap()
        .replace("duration = 10.5", "duration = 600.0")
        .replace("duration = 10.0", "duration = 599.0");
    let sc = scenario(&d, "long", &text);
    let out = d.join("long.mcap");
    let child = Command::new(bin())
        .args(["run", "-q"])
        .arg(&sc)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{stdout}");
    assert!(stdout.starts_with("INTERRUPTED"), "{stdout}");
    let (msgs, _) = read(&out);
    assert_eq!(verdict(&msgs)["status"], "interrupted");
    assert!(msgs.iter().filter(|m| m.topic == "/tf").count() > 10);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn two_recordings_of_the_same_scenario_and_seed_hold_identical_messages() {
    let d = tmp("det");
    let a = d.join("a.mcap");
    let b = d.join("b.mcap");
    assert_eq!(run(&root().join("worlds/step_floor.toml"), &a).0, 0);
    assert_eq!(run(&root().join("worlds/step_floor.toml"), &b).0, 0);
    let (ma, _) = read(&a);
    let (mb, _) = read(&b);
    assert_eq!(ma.len(), mb.len());
    for (x, y) in ma.iter().zip(&mb) {
        assert_eq!((&x.topic, x.log_time), (&y.topic, y.log_time));
        assert!(x.value == y.value, "{} at {} differs", x.topic, x.log_time);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn no_record_writes_no_file_and_bad_input_leaves_no_log() {
    let d = tmp("none");
    let out = d.join("x.mcap");
    let o = Command::new(bin())
        .args(["run", "-q", "--no-record"])
        .arg(root().join("worlds/overload.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert!(!out.exists());
    let bad = scenario(
        &d,
        "bad",
        &std::fs::read_to_string(root().join("worlds/stand.toml"))
            .unwrap()
            .replace("seed = 1", "seed = \"one\""),
    );
    let (code, _) = run(&bad, &out);
    assert_eq!(code, 2);
    assert!(!out.exists(), "bad input left a log behind");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn inspect_reports_channels_metadata_attachments_and_verdict() {
    let d = tmp("inspect");
    let out = d.join("overload.mcap");
    assert_eq!(run(&root().join("worlds/overload.toml"), &out).0, 0);
    let o = Command::new(bin())
        .arg("inspect")
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    let rep: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rep["finished"], true);
    assert_eq!(rep["metadata"]["trilimb"]["scenario"], "overload");
    assert_eq!(rep["metadata"]["trilimb"]["seed"], "1");
    let att: Vec<&str> = rep["attachments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a[0].as_str().unwrap())
        .collect();
    assert_eq!(att, ["overload.toml", "three_limb.urdf", "three_limb.toml"]);
    assert_eq!(rep["verdict"]["status"], "pass");
    let tf = rep["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/tf")
        .unwrap();
    assert_eq!(tf["messages"], 300);
    let text = Command::new(bin())
        .arg("inspect")
        .arg(&out)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&text.stdout).contains("verdict: pass"));
    let not_mcap = Command::new(bin())
        .arg("inspect")
        .arg(root().join("README.md"))
        .output()
        .unwrap();
    assert_eq!(not_mcap.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_ga_run_records_its_generations_and_planned_cup_paths() {
    let d = tmp("ga");
    let out = d.join("reach.mcap");
    let (code, stdout) = run(&root().join("worlds/reach_static.toml"), &out);
    assert_eq!(code, 0, "{stdout}");
    let (msgs, schemas) = read(&out);
    assert_eq!(schemas["/planner"], "plannerprogress.PlannerProgress");
    assert_eq!(schemas["/plan/cup_path"], "foxglove.PosesInFrame");
    let gens = on(&msgs, "/planner");
    let paths = on(&msgs, "/plan/cup_path").len();
    assert_eq!(gens.len(), 30 * paths, "30 generations per planned phase");
    // The elitist model (the plain GA never abandons it): within a phase the recorded best
    // fitness never falls from one generation to the next, and it rises somewhere.
    let f = |g: &serde_json::Value, k: &str| g[k].as_f64().unwrap();
    let mut rose = false;
    for w in gens.windows(2) {
        if f(w[0], "phase") == f(w[1], "phase") {
            assert!(f(w[1], "best") >= f(w[0], "best") - 1e-12, "{w:?}");
            rose |= f(w[1], "best") > f(w[0], "best");
        }
    }
    assert!(rose, "the best fitness never improved");
    // The last planned cup path is in the scene.
    assert!(on(&msgs, "/scene").iter().any(|s| s["entities"]
        .as_array()
        .unwrap()
        .iter()
        .any(|e| e["id"] == "plan/cup_path")));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_two_grade_run_records_fitness_objective_compliance_and_clearance() {
    let d = tmp("two_grade");
    let out = d.join("climb.mcap");
    let (code, stdout) = run(&root().join("worlds/climb_wall_sudden_obstacle.toml"), &out);
    assert_eq!(code, 0, "{stdout}");
    let (msgs, schemas) = read(&out);
    assert_eq!(schemas["/compliance"], "compliance.Compliance");
    assert_eq!(schemas["/plan/objective"], "objective.Objective");
    // The first grade's fitness per generation (Fig. 9): at least the paper's 100.
    let gens = on(&msgs, "/planner");
    assert!(gens.len() >= 100, "{} generations", gens.len());
    assert_eq!(on(&msgs, "/plan/objective").len(), 1);
    // The second grade logged its inputs, rules and outputs while it was on.
    let comp = on(&msgs, "/compliance");
    assert!(comp.len() > 50, "{} compliance ticks", comp.len());
    assert!(comp.iter().any(|c| c["torque"][1].as_f64().unwrap() > 0.0));
    assert!(comp
        .iter()
        .any(|c| !c["fired"].as_array().unwrap().is_empty()));
    // The criterion travels with the clearance, so a plot can draw its line.
    let cl = on(&msgs, "/clearance");
    assert!(cl.iter().all(|c| c["criterion"].as_f64() == Some(0.007)));
    let _ = std::fs::remove_dir_all(&d);
}
