//! The model loader on an arbitrary URDF with the real sidecar: it may refuse, never panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

const SIDECAR: &str = include_str!("../../models/three_limb.toml");

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = trilimb::model::RobotModel::from_texts(
            std::path::Path::new("s.toml"),
            SIDECAR,
            std::path::Path::new("fuzz.urdf"),
            text.to_string(),
        );
    }
});
