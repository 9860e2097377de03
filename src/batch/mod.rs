//! Batch commands: `suite` (every scenario of a folder), `sweep` and `merge` (randomised
//! runs of one scenario, shards), `compare` (planners side by side). They use the runner
//! and the recorder, never the command line (`cli` uses them).

pub mod compare;
pub mod suite;
pub mod sweep;

use std::path::PathBuf;

/// Where a recording goes by default: `logs/<scenario>-s<seed>.mcap`.
pub fn default_log_path(scenario: &str, seed: u64) -> PathBuf {
    PathBuf::from("logs").join(format!("{scenario}-s{seed}.mcap"))
}
