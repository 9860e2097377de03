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
