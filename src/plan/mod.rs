//! The planner seam: every planner turns an [`Observation`] into a [`Command`] at the
//! control rate. Planners see the model and what perception reported, never rapier.

pub mod script;

use crate::model::RobotModel;
use nalgebra::{Isometry3, Vector3};

/// What a cup looks like to the controller.
#[derive(Debug, Clone)]
pub struct CupView {
    /// free, armed, attaching, attached, lost
    pub state: &'static str,
    /// Face centre (world, m).
    pub face: Vector3<f64>,
    /// Ankle centre, the origin of the cup link (world, m).
    pub ankle: Vector3<f64>,
    /// Where the face was put down at the last attach (world, m).
    pub anchor: Option<Vector3<f64>>,
    /// Where the ankle centre was when the cup gripped (world, m).
    pub anchor_ankle: Option<Vector3<f64>>,
    /// Outward normal of the surface it holds on, if attached.
    pub normal: Option<Vector3<f64>>,
}

impl CupView {
    pub fn holding(&self) -> bool {
        self.state == "attached"
    }
}

/// An obstacle the perception step has reported (after its latency).
#[derive(Debug, Clone)]
pub struct PerceivedObstacle {
    pub name: String,
    /// World pose when perceived.
    pub pose: Isometry3<f64>,
}

/// One control tick's view of the world.
#[derive(Debug, Clone)]
pub struct Observation<'a> {
    /// s
    pub time: f64,
    /// Measured base pose (world).
    pub base: Isometry3<f64>,
    /// Measured joint angles, model joint order (rad).
    pub q: &'a [f64],
    pub cups: &'a [CupView],
    pub obstacles: &'a [PerceivedObstacle],
    /// Surface normals by cup-view index are in `cups`; the floor normal, for planners
    /// that need the up direction: the opposite of gravity.
    pub up: Vector3<f64>,
}

/// A cup command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CupCommand {
    /// Vacuum on: attach when the conditions hold.
    Arm(usize),
    /// Vacuum off.
    Release(usize),
}

/// What the controller wants this tick.
#[derive(Debug, Clone, Default)]
pub struct Command {
    /// Worm joint targets (rad), model joint order; ankle entries are ignored.
    pub worm_targets: Vec<f64>,
    pub cups: Vec<CupCommand>,
    /// The body pose the plan intends now (for drift measurement).
    pub planned_base: Option<Isometry3<f64>>,
    /// Set when the plan enters a new phase (a label for the event log).
    pub phase: Option<String>,
    /// The task is complete.
    pub done: bool,
    /// The planner gave up, and why.
    pub failed: Option<String>,
}

/// A planner or controller that drives the robot.
pub trait Planner {
    fn name(&self) -> &str;
    /// Called once per control tick.
    fn tick(&mut self, model: &RobotModel, obs: &Observation) -> Command;
}
