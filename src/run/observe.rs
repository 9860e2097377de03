//! What observers (the recorder, a live view) see of a run: a snapshot of each control
//! tick, copied out of the physics, never the physics itself.

use super::event::Event;
use crate::exec;
use crate::kin::check::KnownObstacle;
use crate::model::RobotModel;
use crate::scenario::{ObstacleSpec, Scenario};
use crate::sim::{CupLoad, JointReading};
use crate::verdict::{Metrics, Verdict};
use crate::world::CupMode;
use nalgebra::{Isometry3, Vector3};

/// A steel surface, as observers see it.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceInfo {
    pub name: String,
    /// Outward unit normal (world).
    pub normal: Vector3<f64>,
    /// Centre of the plate (world, m) and its half extents in its two in-plane directions.
    pub center: Vector3<f64>,
    pub half_extent: [f64; 2],
}

/// What does not change during a run.
#[derive(Debug, Clone)]
pub struct WorldInfo {
    pub surfaces: Vec<SurfaceInfo>,
    /// The obstacles of the schedule, as the run draws them (spawn jitter, randomisation).
    pub obstacles: Vec<ObstacleSpec>,
}

/// One cup at a tick.
#[derive(Debug, Clone, PartialEq)]
pub struct CupReading {
    pub limb: String,
    pub mode: CupMode,
    /// The surface it holds on or attaches to.
    pub surface: Option<String>,
    /// The load over the cup's load window.
    pub load: CupLoad,
}

/// One obstacle (scheduled, or dropped in by an operator) at a tick.
#[derive(Debug, Clone)]
pub struct ObstacleReading {
    /// Its place in the run's obstacle list (stable for the run).
    pub index: usize,
    pub spec: ObstacleSpec,
    /// In the world now.
    pub present: bool,
    /// World pose (m).
    pub pose: Isometry3<f64>,
}

/// The smallest robot–obstacle distance of a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClearanceReading {
    /// m; 0 when touching or penetrating.
    pub distance: f64,
    pub link: usize,
    /// Index into [`Snapshot::obstacles`].
    pub obstacle: usize,
}

/// One control tick, as an observer sees it.
pub struct Snapshot<'a> {
    /// s
    pub time: f64,
    /// World pose of every link.
    pub link_poses: &'a [Isometry3<f64>],
    /// Angle, rate and torque of every joint, model order.
    pub joints: &'a [JointReading],
    /// The speed-limited setpoint every joint's servo tracks (rad).
    pub setpoints: &'a [f64],
    pub cups: &'a [CupReading],
    pub obstacles: &'a [ObstacleReading],
    pub clearance: Option<ClearanceReading>,
    /// What the executor and the planner produced this tick.
    pub output: &'a exec::Output,
    pub perceived: &'a [KnownObstacle],
}

/// Watches a run from outside: the recorder is one. Called at the start, at every
/// control tick (after the commands are queued), for every event, and at the end.
pub trait RunObserver {
    fn start(
        &mut self,
        model: &RobotModel,
        sc: &Scenario,
        world: &WorldInfo,
        first: &Snapshot,
        seed: u64,
    );
    fn tick(&mut self, model: &RobotModel, tick: &Snapshot);
    fn event(&mut self, event: &Event);
    /// A file the planner handed over when the run ended (before `finish`).
    fn attach(&mut self, _attachment: &crate::plan::Attachment) {}
    fn finish(&mut self, verdict: &Verdict, metrics: &Metrics, time: f64);
    /// s of simulated time between running verdicts (None: this observer wants none).
    fn running_period(&self) -> Option<f64> {
        None
    }
    /// The verdict as the criteria stand at `time` (s), from the first tick on, every
    /// `running_period`.
    fn running(&mut self, _verdict: &Verdict, _time: f64) {}
}

/// An observer that does nothing.
pub struct NoObserver;

impl RunObserver for NoObserver {
    fn start(&mut self, _: &RobotModel, _: &Scenario, _: &WorldInfo, _: &Snapshot, _: u64) {}
    fn tick(&mut self, _: &RobotModel, _: &Snapshot) {}
    fn event(&mut self, _: &Event) {}
    fn finish(&mut self, _: &Verdict, _: &Metrics, _: f64) {}
}
