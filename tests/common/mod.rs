//! Helpers shared by the integration tests that drive the real binary.
#![allow(dead_code)]

use std::path::PathBuf;

/// The `trilimb` binary under test.
pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_trilimb")
}

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh temporary folder for one test (`group` and `name` keep tests apart).
pub fn tmp(group: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trilimb-{group}-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `seeds` of a scenario on two threads, results in seed order.
pub fn run_seeds(
    m: &trilimb::model::RobotModel,
    sc: &trilimb::scenario::Scenario,
    seeds: &[u64],
) -> Vec<trilimb::run::RunResult> {
    use trilimb::run::{run, RunOptions};
    let mut out: Vec<Option<trilimb::run::RunResult>> = (0..seeds.len()).map(|_| None).collect();
    std::thread::scope(|s| {
        for (chunk, slots) in seeds
            .chunks(seeds.len().div_ceil(2))
            .zip(out.chunks_mut(seeds.len().div_ceil(2)))
        {
            s.spawn(move || {
                for (seed, slot) in chunk.iter().zip(slots.iter_mut()) {
                    let opts = RunOptions {
                        seed: Some(*seed),
                        ..RunOptions::default()
                    };
                    *slot = Some(run(m, sc, &opts));
                }
            });
        }
    });
    out.into_iter().map(|r| r.expect("ran")).collect()
}

/// Starts `cmd` with its output captured, sends it SIGINT after `ms` milliseconds and
/// waits for it.
pub fn interrupt_after(cmd: &mut std::process::Command, ms: u64) -> std::process::Output {
    let child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(ms));
    assert!(std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    child.wait_with_output().unwrap()
}
