//! The model loader on an arbitrary sidecar with the real URDF: it may refuse, never panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

const URDF: &str = include_str!("../../models/three_limb.urdf");

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = trilimb::model::RobotModel::from_texts(
            std::path::Path::new("fuzz.toml"),
            text,
            std::path::Path::new("t.urdf"),
            URDF.to_string(),
        );
    }
});
