//! The `[randomize]` section: arbitrary ranges, shape lists and seeds on a scenario with an
//! obstacle. Validation may refuse a section; one it accepts draws, for every seed, finite
//! values that keep the obstacle inside the run, and never panics.
#![no_main]
use libfuzzer_sys::{arbitrary, fuzz_target};

const BASE: &str = include_str!("../../worlds/sweeps/reach_dynamic.toml");
const KEYS: [&str; 8] = [
    "obstacle_scale",
    "spawn_delay",
    "position_offset",
    "velocity",
    "perception_latency",
    "cup_limit_scale",
    "drive_torque_scale",
    "friction",
];

/// The bound of each key's values (a little past it is tried too).
const BOUNDS: [f64; 8] = [1000.0, 24.0, 1000.0, 1000.0, 24.0, 1000.0, 1000.0, 100.0];

#[derive(Debug, arbitrary::Arbitrary)]
struct Input {
    /// Per key: absent (None) or a range, in 1/30000 of 1.1 times the key's bound.
    ranges: [Option<(i16, i16)>; 8],
    /// One range end (index mod 16) replaced by this float.
    raw: Option<(u8, f64)>,
    /// Bits 0-2: sphere, box, capsule in the shape list (0: no list, 8 alone: empty).
    shapes: u8,
    seeds: [u64; 3],
}

/// A float as TOML writes it.
fn f(v: f64) -> String {
    if v.is_nan() {
        "nan".to_string()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.to_string()
    } else {
        format!("{v:e}")
    }
}

/// Accepted sections so far (printed every 1,000 with TRILIMB_FUZZ_STATS set).
static DRAWS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

fuzz_target!(|input: Input| {
    // The base scenario's own [randomize] section is replaced by the fuzzed one.
    let base = BASE.split("\n[randomize]").next().unwrap_or(BASE);
    let mut text = format!("{base}\n[randomize]\n");
    let (raw_at, raw) = input
        .raw
        .map_or((usize::MAX, 0.0), |(k, v)| (usize::from(k % 16), v));
    for (n, (k, r)) in KEYS.iter().zip(input.ranges).enumerate() {
        if let Some((a, b)) = r {
            let scale = BOUNDS[n] * 1.1 / 30000.0;
            let a = if raw_at == 2 * n {
                raw
            } else {
                f64::from(a) * scale
            };
            let b = if raw_at == 2 * n + 1 {
                raw
            } else {
                f64::from(b) * scale
            };
            text += &format!("{k} = [{}, {}]\n", f(a), f(b));
        }
    }
    if input.shapes & 15 != 0 {
        let names: Vec<&str> = ["\"sphere\"", "\"box\"", "\"capsule\""]
            .into_iter()
            .enumerate()
            .filter(|(i, _)| input.shapes & (1 << i) != 0)
            .map(|(_, n)| n)
            .collect();
        text += &format!("obstacle_shape = [{}]\n", names.join(", "));
    }
    let path = std::path::Path::new("worlds/sweeps/fuzz.toml");
    let Ok(sc) = trilimb::scenario::Scenario::parse(path, text) else {
        return;
    };
    for seed in input.seeds {
        let s = sc.for_seed(seed);
        let _ = sc.drawn(seed);
        for o in &s.obstacles {
            assert!(o.xyz.iter().all(|v| v.is_finite()), "{o:?}");
            assert!(o.spawn.is_finite() && o.spawn <= s.duration, "{o:?}");
            for w in &o.path {
                assert!(
                    w.t.is_finite() && w.xyz.iter().all(|v| v.is_finite()),
                    "{o:?}"
                );
            }
            for r in [o.radius, o.length].into_iter().flatten() {
                assert!(r.is_finite() && r > 0.0, "{o:?}");
            }
        }
        assert!(s.perception.latency.is_finite());
    }
    let n = DRAWS.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
    if n % 1000 == 0 && std::env::var_os("TRILIMB_FUZZ_STATS").is_some() {
        eprintln!("randomize: {n} sections accepted");
    }
});
