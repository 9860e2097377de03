//! `trilimb model` and `trilimb model --fk`.

use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_trilimb")
}

#[test]
fn model_prints_links_joints_and_total_mass() {
    let o = Command::new(bin())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .arg("model")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("total mass 7.700 kg"), "{s}");
    assert!(
        s.contains("a_hip_pitch") && s.contains("worm") && s.contains("pull-off 120 N"),
        "{s}"
    );
}

#[test]
fn model_fk_gives_every_link_pose_per_configuration() {
    let dir = std::env::temp_dir().join(format!("trilimb-fk-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("configs.json");
    std::fs::write(&f, r#"[{"name": "zero"}, {"name": "up", "q": {"a_hip_pitch": 1.5707963267948966}, "base": {"xyz": [0, 0, 0.1], "wxyz": [1, 0, 0, 0]}}]"#).unwrap();
    let o = Command::new(bin())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["model", "--fk"])
        .arg(&f)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v.as_array().unwrap().len(), 2);
    assert_eq!(v[0]["links"].as_object().unwrap().len(), 19);
    let cup = &v[1]["links"]["a_cup"]["xyz"];
    let got = [
        cup[0].as_f64().unwrap(),
        cup[1].as_f64().unwrap(),
        cup[2].as_f64().unwrap(),
    ];
    for (g, e) in got.iter().zip([0.11, 0.0, 0.31]) {
        assert!((g - e).abs() < 1e-9, "{got:?}");
    }
    std::fs::write(&f, r#"[{"name": "typo", "q": {"a_hip_pich": 0.1}}]"#).unwrap();
    let o = Command::new(bin())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["model", "--fk"])
        .arg(&f)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("configs.json") && err.contains("a_hip_pich"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn compare_reports_each_planner_over_the_seeds() {
    let o = Command::new(bin())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "compare",
            "worlds/reach_static.toml",
            "--planners",
            "progressive_ga,vsga",
            "--seeds",
            "1..=2",
            "--json",
        ])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 4);
    let s = v["summary"].as_array().unwrap();
    assert_eq!(s.len(), 2);
    for m in s {
        assert_eq!(m["runs"], 2);
        assert!(m["plan_ms_per_phase"].as_f64().unwrap() > 0.0);
    }
    let bad = Command::new(bin())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["compare", "worlds/reach_static.toml", "--seeds", "5..2"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

/// Issue 25, item 11: `model --fk` with `wxyz = [1e300, 1e300, 0, 0]` printed `[0, 0, 0, 0]`
/// for every link (the quaternion's norm overflowed). Any finite non-zero wxyz is one
/// rotation: this one is 90° about x, so the base link's pose is w = x = √½ (a closed
/// form), as for `[1, 1, 0, 0]` and `[1e-300, 1e-300, 0, 0]`; out-of-range numbers are
/// refused with exit 2, naming the entry.
#[test]
fn model_fk_normalises_any_finite_quaternion_and_bounds_its_numbers() {
    let dir = std::env::temp_dir().join(format!("trilimb-fk-norm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("configs.json");
    let fk = |json: &str| {
        std::fs::write(&f, json).unwrap();
        Command::new(bin())
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["model", "--fk"])
            .arg(&f)
            .output()
            .unwrap()
    };
    for w in ["1e300, 1e300", "1, 1", "1e-300, 1e-300", "-1e308, -1e308"] {
        let o = fk(&format!(
            r#"[{{"name": "x", "base": {{"xyz": [0, 0, 0.1], "wxyz": [{w}, 0, 0]}}}}]"#
        ));
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let q: Vec<f64> = v[0]["links"]["base_link"]["wxyz"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let h = std::f64::consts::FRAC_1_SQRT_2;
        // q and -q are one rotation.
        let s = q[0].signum();
        for (g, e) in q.iter().zip([h, h, 0.0, 0.0]) {
            assert!((g * s - e).abs() < 1e-12, "{w}: {q:?}");
        }
        // Every link moved with the base: none at the origin with a zero quaternion.
        for (name, l) in v[0]["links"].as_object().unwrap() {
            let n: f64 = l["wxyz"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap().powi(2))
                .sum();
            assert!((n - 1.0).abs() < 1e-9, "{w}: {name} {l}");
        }
    }
    for (json, key) in [
        (r#"[{"name": "x", "q": {"a_knee": 1e300}}]"#, "[0].q.a_knee"),
        (
            r#"[{"name": "x", "base": {"xyz": [1e300, 0, 0], "wxyz": [1, 0, 0, 0]}}]"#,
            "[0].base",
        ),
        (
            r#"[{"name": "x", "base": {"xyz": [0, 0, 0], "wxyz": [0, 0, 0, 0]}}]"#,
            "[0].base",
        ),
    ] {
        let o = fk(json);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{json}: {err}");
        assert!(err.contains("configs.json") && err.contains(key), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
