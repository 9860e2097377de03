//! The fuzzy rule file (`[task.compliance] rules`) on arbitrary bytes: it may refuse,
//! never panic; a rule base it accepts infers finite joint corrections for any torques.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The last 24 bytes (when there are more) are three bar torques; the rest the file.
    let (text, torques) = match data.len().checked_sub(24) {
        Some(n) if n > 0 => data.split_at(n),
        _ => (data, &[][..]),
    };
    let Ok(text) = std::str::from_utf8(text) else {
        return;
    };
    let Ok(rb) =
        trilimb::plan::compliance::RuleBase::parse(std::path::Path::new("fuzz.toml"), text)
    else {
        return;
    };
    let mut t = [0.0, 0.2, 1.5];
    for (i, c) in torques.chunks(8).enumerate().take(3) {
        let v = f64::from_le_bytes(c.try_into().unwrap_or([0; 8]));
        // Torques are sums of 1/d^2 terms: finite and non-negative.
        t[i] = if v.is_finite() { v.abs() } else { 0.0 };
    }
    let inf = rb.infer(t);
    assert!(
        inf.dtheta.iter().all(|d| d.is_finite()),
        "{t:?} -> {:?}",
        inf.dtheta
    );
});
