//! trilimb: a physics-simulated test bench for a three-limb wall-climbing robot.
//!
//! Data flows one way: [`model`] and [`scenario`] are loaded and immutable; [`kin`]
//! computes on the model; [`sim`] is the rapier world; [`plan`] decides (a path, under a
//! time budget) from observations; [`exec`] carries a step out; [`run`] carries commands
//! and observations across, one tick at a time; [`verdict`] judges the run
//! (`tests/layering.rs` holds the order).

/// Writes a line to standard error, and nothing happens if it is closed (`eprintln!`
/// would panic: `trilimb run ... 2>&-`). Defined before the modules, which use it.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

pub mod batch;
pub mod cli;
pub mod error;
pub mod exec;
pub mod kin;
pub mod model;
pub mod plan;
pub mod record;
pub mod report;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod vary;
pub mod verdict;
pub mod world;
