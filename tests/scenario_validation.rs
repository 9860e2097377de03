//! Scenario validation: each kind of bad input is refused with a message that names
//! the file and the key; the CLI exits 2.

use std::path::{Path, PathBuf};
use trilimb::scenario::Scenario;

fn stand_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml"))
        .unwrap()
}

fn refuse(text: &str) -> String {
    let path = PathBuf::from("worlds/broken.toml");
    match Scenario::parse(&path, text.to_string()) {
        Ok(_) => panic!("accepted bad input:\n{text}"),
        Err(e) => {
            assert!(e.is_bad_input());
            let m = e.to_string();
            assert!(
                m.contains("worlds/broken.toml"),
                "message does not name the file: {m}"
            );
            m
        }
    }
}

const OBSTACLE: &str = "\n[[obstacle]]\nname = \"o1\"\nshape = \"box\"\nsize = [0.1, 0.1, 0.1]\nspawn = 2.0\nxyz = [0.5, 0.0, 0.3]\n";

#[test]
fn unknown_key_is_named() {
    let m = refuse(&stand_text().replace("seed = 1", "seed = 1\nsede = 2"));
    assert!(m.contains("sede"), "{m}");
}

#[test]
fn wrong_type_is_named_with_its_line() {
    let m = refuse(&stand_text().replace("duration = 10.5", "duration = \"long\""));
    assert!(m.contains("line 5"), "{m}");
}

#[test]
fn nan_is_refused() {
    let m = refuse(&stand_text().replace("dt = 0.001", "dt = nan"));
    assert!(m.contains("sim.dt") && m.contains("finite"), "{m}");
}

#[test]
fn infinite_duration_is_refused() {
    let m = refuse(&stand_text().replace("duration = 10.5", "duration = inf"));
    assert!(m.contains("duration"), "{m}");
}

#[test]
fn negative_size_is_refused() {
    let m = refuse(
        &(stand_text() + &OBSTACLE.replace("size = [0.1, 0.1, 0.1]", "size = [0.1, -0.1, 0.1]")),
    );
    assert!(
        m.contains("obstacle[0].size[1]") && m.contains("> 0"),
        "{m}"
    );
}

#[test]
fn schedule_out_of_order_is_refused() {
    let late = OBSTACLE.to_string();
    let early = OBSTACLE
        .replace("o1", "o2")
        .replace("spawn = 2.0", "spawn = 1.0");
    let m = refuse(&(stand_text() + &late + &early));
    assert!(
        m.contains("obstacle[1].spawn") && m.contains("time order"),
        "{m}"
    );
}

#[test]
fn despawn_before_spawn_is_refused() {
    let m =
        refuse(&(stand_text() + &OBSTACLE.replace("spawn = 2.0", "spawn = 2.0\ndespawn = 1.0")));
    assert!(m.contains("obstacle[0].despawn"), "{m}");
}

#[test]
fn missing_criteria_is_refused() {
    let text = stand_text();
    let cut = text.find("[criteria]").unwrap();
    let m = refuse(&text[..cut]);
    assert!(m.contains("criteria") && m.contains("trivially"), "{m}");
}

#[test]
fn unknown_limb_is_refused() {
    let m = refuse(&stand_text().replace("no_cup_lost = true", "cups_held = [\"d\"]"));
    assert!(m.contains("criteria.cups_held[0]"), "{m}");
}

#[test]
fn cli_exits_2_on_bad_input_and_names_the_file() {
    let dir = std::env::temp_dir().join(format!("trilimb-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, stand_text().replace("seed = 1", "seed = -1")).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trilimb"))
        .arg("run")
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The step_floor_unbalanced scenario (its cups b and c peel at 1 s) with `criteria` as
/// its criteria table; and the line that table starts on.
fn unbalanced_with(criteria: &str) -> (String, usize) {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/step_floor_unbalanced.toml"),
    )
    .unwrap();
    let cut = text.find("[criteria]").unwrap();
    let line = text[..cut].lines().count() + 1;
    (format!("{}[criteria]\n{criteria}\n", &text[..cut]), line)
}

#[test]
fn a_criteria_table_that_judges_nothing_is_bad_input() {
    // Regression: `no_cup_lost = false` alone judged nothing, and the run printed PASS
    // while cups b and c peeled.
    let (text, line) = unbalanced_with("no_cup_lost = false");
    let m = refuse(&text);
    assert!(m.contains(&format!("line {}", line + 1)), "{m}");
    // An empty list judges nothing either.
    let (text, _) = unbalanced_with("cups_held = []");
    let m = refuse(&text);
    assert!(m.contains("criteria"), "{m}");
}

#[test]
fn a_boolean_criterion_set_to_false_is_refused_beside_others() {
    let (text, line) = unbalanced_with("expect_cup_lost = true\nno_stall = false");
    let m = refuse(&text);
    assert!(m.contains(&format!("line {}", line + 2)), "{m}");
}

#[test]
fn the_cli_refuses_a_criteria_table_that_judges_nothing_with_exit_2() {
    let dir = std::env::temp_dir().join(format!("trilimb-nothing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("judges_nothing.toml");
    let (text, _) = unbalanced_with("no_cup_lost = false");
    // The copy sits elsewhere: its model path must still resolve.
    let text = text.replace(
        "../models/three_limb.toml",
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("models/three_limb.toml")
            .display()
            .to_string(),
    );
    std::fs::write(&file, text).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trilimb"))
        .args(["run", "--no-record"])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("judges_nothing.toml"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
