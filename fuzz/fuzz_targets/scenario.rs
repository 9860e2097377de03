//! The scenario parser and validator on arbitrary bytes: it may refuse, never panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ =
            trilimb::scenario::Scenario::parse(std::path::Path::new("fuzz.toml"), text.to_string());
    }
});
