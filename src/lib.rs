//! trilimb: a physics-simulated test bench for a three-limb wall-climbing robot.
//!
//! Data flows one way: [`model`] and [`scenario`] are loaded and immutable; [`kin`]
//! computes on the model; [`sim`] is the rapier world; [`plan`] produces commands
//! from observations; [`runner`] carries commands and observations across, one tick at
//! a time; [`verdict`] judges the run.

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
