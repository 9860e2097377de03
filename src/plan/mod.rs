//! The planner seam: every planner turns an [`Observation`] into a [`Command`] at the
//! control rate. Planners see the model and what perception reported, never rapier.

pub mod script;

use crate::kin::check::{Checker, Environment};
use crate::model::RobotModel;
use nalgebra::{Isometry3, Vector3};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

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
    /// Armed but not gripping: which attach condition fails now.
    pub waiting: Option<String>,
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
    /// Search progress made this tick (GA planners: one entry per generation).
    pub progress: Vec<GenerationStat>,
    /// A newly planned cup path (world points, m).
    pub cup_path: Option<Vec<Vector3<f64>>>,
    /// Wall time (s) of a planning phase finished this tick.
    pub plan_time: Option<f64>,
    /// Method B: the objective configuration the first grade found this tick.
    pub objective: Option<two_grade::Objective>,
    /// Method B: the second grade's inputs, fired rules and outputs this tick.
    pub compliance: Option<compliance::ComplianceTick>,
}

/// One generation of a GA search, as logged on `/planner`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct GenerationStat {
    /// Index of the planning phase.
    pub phase: usize,
    pub generation: usize,
    pub best: f64,
    pub mean: f64,
    pub worst: f64,
    /// Crossover and mutation probability in force.
    pub pc: f64,
    pub pm: f64,
    /// Variable-structure rules that fired in this generation.
    pub rules: Vec<String>,
}

/// How a solve ended (OMPL's planner status).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// A plan that reaches the goal exactly.
    Exact,
    /// A plan that gets as near as the planner could.
    Approximate,
    /// The termination condition stopped the search first.
    Timeout,
    /// No plan exists for this problem (e.g. a goal out of reach).
    Infeasible,
}

/// The outcome of [`Planner::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub status: Status,
    /// In words: what was found, or why not.
    pub detail: String,
}

/// When a solve must stop: a time budget and an outside cancellation flag.
#[derive(Debug, Clone, Default)]
pub struct Termination {
    deadline: Option<Instant>,
    cancel: Option<Arc<AtomicBool>>,
}

impl Termination {
    /// Stops after `budget` of wall time.
    pub fn after(budget: Duration) -> Termination {
        Termination {
            deadline: Some(Instant::now() + budget),
            cancel: None,
        }
    }

    /// Also stops when `flag` is raised.
    pub fn or_cancelled(mut self, flag: Arc<AtomicBool>) -> Termination {
        self.cancel = Some(flag);
        self
    }

    pub fn should_stop(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
            || self
                .cancel
                .as_ref()
                .is_some_and(|c| c.load(Ordering::Relaxed))
    }
}

/// A declared planner parameter, so tools can list and set it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Param {
    pub name: &'static str,
    pub value: f64,
    pub min: f64,
    pub max: f64,
    pub doc: &'static str,
}

/// A planning problem: the model, the shared checker, what is known of the world, and
/// the current state. The goal is the planner's own (its task, set when it was made).
pub struct Problem<'a> {
    pub model: &'a RobotModel,
    pub checker: &'a Checker<'a>,
    pub environment: &'a Environment,
    pub start: &'a Observation<'a>,
}

/// A planner: `solve` (re)plans from the current state under a termination condition;
/// `tick` executes the plan, once per control tick. Every planner implements it, and the
/// runner knows only this trait.
pub trait Planner {
    fn name(&self) -> &str;
    /// The planner's parameters.
    fn params(&self) -> Vec<Param> {
        Vec::new()
    }
    /// Sets a declared parameter.
    fn set_param(&mut self, name: &str, _value: f64) -> Result<(), String> {
        Err(format!(
            "planner '{}' has no parameter '{name}'",
            self.name()
        ))
    }
    /// Plans (or re-plans, when the runner learns of a new obstacle) from `problem.start`.
    fn solve(&mut self, problem: &Problem, termination: &Termination) -> Solution;
    /// Called once per control tick.
    fn tick(&mut self, model: &RobotModel, obs: &Observation) -> Command;
}
pub mod climb_replan;
pub mod compliance;
pub mod ga;
pub mod progressive_ga;
pub mod rrt_connect;
pub mod spline;
pub mod two_grade;
