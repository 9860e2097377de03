//! Loading the model and the scenario (issue 17): linear in the URDF's size, the same
//! tree order whatever the file's order, `[randomize]` draws that stay finite, TOML errors
//! that name the line, the step and the key.

mod common;

use common::root;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    common::tmp("loading", name)
}

/// `worlds/stand.toml` as `name`, lasting `duration` s, with the model path made absolute.
fn stand(dir: &Path, file: &str, name: &str, duration: f64) -> PathBuf {
    let text = std::fs::read_to_string(root().join("worlds/stand.toml"))
        .unwrap()
        .replace("name = \"stand\"", &format!("name = \"{name}\""))
        .replace("duration = 10.5", &format!("duration = {duration}"))
        .replace("duration = 10.0", &format!("duration = {}", duration - 0.5))
        .replace("../models", &root().join("models").display().to_string());
    let p = dir.join(file);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `cmd`, killing it if it has not finished after `limit`; None when it hung.
fn run_within(cmd: &mut Command, limit: Duration) -> Option<Output> {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return Some(child.wait_with_output().unwrap());
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn assert_bad_input(o: &Output, names: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(names), "the error should name {names}: {err}");
}

fn trilimb(args: &[&str]) -> Command {
    let mut c = Command::new(common::bin());
    c.args(args);
    c
}

/// Item 13: ordering the kinematic tree was O(n³); a 10,000-link chain hung `model` and
/// `run`. Loading is linear now: the chain is read and refused (it is not the robot) fast.
#[test]
fn a_ten_thousand_link_urdf_is_loaded_and_refused_in_seconds() {
    let d = tmp("chain");
    let n = 10_000;
    let inertial = r#"<inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>"#;
    let mut urdf = String::from("<?xml version=\"1.0\"?>\n<robot name=\"chain\">\n");
    urdf += &format!("<link name=\"base_link\">{inertial}</link>\n");
    for i in 1..n {
        urdf += &format!("<link name=\"l{i}\">{inertial}</link>\n");
    }
    // Joints listed from the tip back to the root: the order the passes were slowest on.
    for i in (1..n).rev() {
        let parent = if i == 1 {
            "base_link".to_string()
        } else {
            format!("l{}", i - 1)
        };
        urdf += &format!("<joint name=\"j{i}\" type=\"revolute\"><parent link=\"{parent}\"/><child link=\"l{i}\"/><axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>\n");
    }
    urdf += "</robot>\n";
    std::fs::write(d.join("chain.urdf"), urdf).unwrap();
    let side = std::fs::read_to_string(root().join("models/three_limb.toml"))
        .unwrap()
        .replace("urdf = \"three_limb.urdf\"", "urdf = \"chain.urdf\"");
    let side_path = d.join("chain.toml");
    std::fs::write(&side_path, side).unwrap();
    let start = Instant::now();
    let o = run_within(
        &mut trilimb(&["model", side_path.to_str().unwrap()]),
        Duration::from_secs(60),
    )
    .expect("loading a 10,000-link chain hung");
    assert_bad_input(&o, "a_hip_yaw");
    assert!(
        start.elapsed() < Duration::from_secs(10),
        "took {:?}",
        start.elapsed()
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 13: the tree order, now computed in one walk, is the URDF's own order where the
/// file lists parents first (so the bundled model, and every run on it, is unchanged), and
/// a tree order (each joint after its parent) for a file listing children first.
#[test]
fn the_tree_order_is_the_files_order_or_a_tree_order() {
    let d = tmp("reverse");
    let urdf = std::fs::read_to_string(root().join("models/three_limb.urdf")).unwrap();
    let mut joints = Vec::new();
    let mut rest = urdf.clone();
    while let Some(a) = rest.find("<joint ") {
        let line_start = rest[..a].rfind('\n').map_or(0, |i| i + 1);
        let b = rest[a..].find("</joint>").unwrap() + a + "</joint>".len() + 1;
        joints.push(rest[line_start..b].to_string());
        rest.replace_range(line_start..b, "");
    }
    assert_eq!(joints.len(), 18);
    let in_file: Vec<String> = joints
        .iter()
        .map(|j| {
            j.split("name=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap()
                .to_string()
        })
        .collect();
    joints.reverse();
    let reversed = rest.replace("</robot>", &format!("{}</robot>", joints.concat()));
    std::fs::write(d.join("rev.urdf"), reversed).unwrap();
    let side = std::fs::read_to_string(root().join("models/three_limb.toml"))
        .unwrap()
        .replace("urdf = \"three_limb.urdf\"", "urdf = \"rev.urdf\"");
    std::fs::write(d.join("rev.toml"), side).unwrap();
    let a = trilimb::model::RobotModel::load(&root().join("models/three_limb.toml")).unwrap();
    let b = trilimb::model::RobotModel::load(&d.join("rev.toml")).unwrap();
    let names = |m: &trilimb::model::RobotModel| -> Vec<String> {
        m.joints.iter().map(|j| j.name.clone()).collect()
    };
    assert_eq!(
        names(&a),
        in_file,
        "the bundled model keeps the file's order"
    );
    let mut sorted = (names(&a), names(&b));
    sorted.0.sort();
    sorted.1.sort();
    assert_eq!(sorted.0, sorted.1);
    for (i, j) in b.joints.iter().enumerate() {
        assert!(
            b.links[j.parent].parent_joint.is_none_or(|p| p < i),
            "joint {} comes before its parent",
            j.name
        );
    }
    for (la, lb) in a.limbs.iter().zip(&b.limbs) {
        let worm = |m: &trilimb::model::RobotModel, l: &trilimb::model::Limb| -> Vec<String> {
            l.worm.iter().map(|&j| m.joints[j].name.clone()).collect()
        };
        assert_eq!(worm(&a, la), worm(&b, lb));
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Item 27: an error inside `[[task.step]]` was reported at the first step's line, without
/// the step's index, kind or key; other type errors named the line but not the key.
#[test]
fn toml_errors_name_the_line_the_step_and_the_key() {
    let base = std::fs::read_to_string(root().join("worlds/stand.toml")).unwrap();
    let steps = base.replace(
        "[[task.step]]\nkind = \"hold\"\nduration = 10.0\n",
        "[[task.step]]\nkind = \"hold\"\nduration = 1.0\n\n[[task.step]]\nkind = \"hold\"\nduration = \"6.0\"\n\n[[task.step]]\nkind = \"swing\"\nlimb = \"a\"\nby = [0.0, 0.01, 0.0]\n",
    );
    let line_of = |text: &str, needle: &str, nth: usize| {
        let at = text.match_indices(needle).nth(nth).unwrap().0;
        text[..at].matches('\n').count() + 1
    };
    // The scenario, then the planner's parameter tables (`plan::config`) it names.
    let err = |text: String| {
        let r = trilimb::scenario::Scenario::parse(Path::new("x.toml"), text)
            .and_then(|sc| trilimb::plan::config::PlannerConfig::of(&sc).map(|_| sc));
        match r {
            Err(trilimb::error::Error::BadInput(b)) => b,
            other => panic!("not bad input: {:?}", other.map(|s| s.name)),
        }
    };
    // The wrong type in step 1 (0-based): its line and key.
    let e = err(steps.clone());
    assert_eq!(
        e.location,
        format!(
            "line {}: task.step[1].duration (hold)",
            line_of(&steps, "duration = \"6.0\"", 0)
        )
    );
    // A missing duration in step 2: the step's own line, index and kind.
    let fixed = steps.replace("duration = \"6.0\"", "duration = 6.0");
    let e = err(fixed.clone());
    assert_eq!(
        e.location,
        format!(
            "line {}: task.step[2] (swing)",
            line_of(&fixed, "[[task.step]]", 2)
        )
    );
    assert!(e.problem.contains("duration"), "{}", e.problem);
    // Outside the steps: the key with its table.
    let wrong = std::fs::read_to_string(root().join("worlds/reach_static.toml"))
        .unwrap()
        .replace("pm = 0.05", "pm = \"0.05\"");
    let e = err(wrong.clone());
    assert_eq!(
        e.location,
        format!("line {}: task.ga.pm", line_of(&wrong, "pm = \"0.05\"", 0))
    );
}

/// Item 2: `[randomize] position_offset = [-1e308, 1e308]` panicked in the draw. Ranges
/// are bounded; at their bounds every seed draws finite values without a panic.
#[test]
fn randomize_ranges_at_their_bounds_draw_finite_values() {
    use trilimb::scenario::limits;
    let d = tmp("draw");
    let sc = stand(&d, "s.toml", "s", 10.0);
    let text = std::fs::read_to_string(&sc).unwrap()
        + "\n[[obstacle]]\nname = \"ball\"\nshape = \"sphere\"\nradius = 0.02\nspawn = 1.0\nxyz = [0.3, 0.0, 0.3]\n"
        + &format!(
            "\n[randomize]\nobstacle_shape = [\"sphere\", \"box\", \"capsule\"]\nobstacle_scale = [0.5, {}]\nspawn_delay = [0.0, 9.0]\nposition_offset = [{}, {}]\nvelocity = [{}, {}]\nperception_latency = [0.0, 10.0]\ncup_limit_scale = [0.1, {}]\ndrive_torque_scale = [0.1, {}]\nfriction = [0.0, {}]\n",
            limits::SCALE,
            -limits::DISTANCE,
            limits::DISTANCE,
            -limits::SPEED,
            limits::SPEED,
            limits::SCALE,
            limits::SCALE,
            limits::FRICTION
        );
    let sc = trilimb::scenario::Scenario::parse(&d.join("s.toml"), text).unwrap();
    for seed in 0..200 {
        let s = sc.for_seed(seed);
        let o = &s.obstacles[0];
        assert!(o.xyz.iter().all(|v| v.is_finite()));
        assert!(o.spawn.is_finite() && o.spawn <= s.duration);
        assert!(o
            .path
            .iter()
            .all(|w| w.t.is_finite() && w.xyz.iter().all(|v| v.is_finite())));
    }
    for (k, v) in [
        ("position_offset", "[-1e308, 1e308]"),
        ("velocity", "[-1e308, 1e308]"),
    ] {
        let bad = std::fs::read_to_string(root().join("worlds/stand.toml")).unwrap()
            + &format!("\n[randomize]\n{k} = {v}\n");
        let e = trilimb::scenario::Scenario::parse(Path::new("x.toml"), bad).unwrap_err();
        assert!(e.to_string().contains(&format!("randomize.{k}")), "{e}");
    }
    let _ = std::fs::remove_dir_all(&d);
}
