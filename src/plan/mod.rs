//! The planner seam (OMPL style): a [`Problem`] (the model, the shared checker, what
//! perception reported, the current state and what the executor commands), planners that
//! [`Planner::solve`] and plan their [`step::Step`]s under a [`Termination`], and typed
//! [`PlanEvent`]s and [`Telemetry`] for the log. Planners see the model and what
//! perception reported, never the physics; [`crate::exec`] carries their steps out.

pub mod climb_replan;
pub mod compliance;
pub mod config;
pub mod event;
pub mod ga;
pub mod param;
pub mod progressive_ga;
pub mod reach;
pub mod rrt_connect;
pub mod script;
pub mod spline;
pub mod step;
pub mod two_grade;

pub use crate::world::CupMode;
pub use event::{CallKind, ClimbPhase, PlanEvent, PlanningCall, Telemetry};

use crate::kin::check::{Checker, Environment, KnownObstacle};
use crate::model::RobotModel;
use nalgebra::{Isometry3, Vector3};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// What a cup looks like to the planners.
#[derive(Debug, Clone)]
pub struct CupView {
    pub mode: CupMode,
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
    /// Armed but not gripping: which attach condition fails now, in words.
    pub waiting: Option<String>,
}

impl CupView {
    pub fn holding(&self) -> bool {
        self.mode.holding()
    }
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
    /// The obstacles perception reported (as they were one latency ago).
    pub obstacles: &'a [KnownObstacle],
    /// Up: the opposite of gravity.
    pub up: Vector3<f64>,
}

/// The planners there are. Parsed once from the scenario (`task.planner`) or the command
/// line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlannerKind {
    /// The scenario's `[[task.step]]` list, in order.
    Script,
    /// Method A (paper §2): the progressive GA, eq. 4.
    ProgressiveGa,
    /// Method A in dynamic environments: the variable-structure GA, eq. 5 and its rules.
    Vsga,
    /// The baseline: RRT-Connect over the shared checker.
    RrtConnect,
    /// Method B: the two-grade search with virtual compliance.
    TwoGrade,
}

impl PlannerKind {
    pub const ALL: [PlannerKind; 5] = [
        PlannerKind::Script,
        PlannerKind::ProgressiveGa,
        PlannerKind::Vsga,
        PlannerKind::RrtConnect,
        PlannerKind::TwoGrade,
    ];

    /// The name used in scenario files, on the command line and in logs.
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Script => "script",
            PlannerKind::ProgressiveGa => "progressive_ga",
            PlannerKind::Vsga => "vsga",
            PlannerKind::RrtConnect => "rrt_connect",
            PlannerKind::TwoGrade => "two_grade",
        }
    }

    /// The planner of a name, if there is one.
    pub fn from_name(name: &str) -> Option<PlannerKind> {
        PlannerKind::ALL.into_iter().find(|k| k.name() == name)
    }
}

impl std::fmt::Display for PlannerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One generation of a GA search, as logged on `/planner`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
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
    /// Variable-structure rules that acted in this generation.
    pub rules: Vec<String>,
    /// Individuals of the generation that were aborted (invalid).
    pub aborted: usize,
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

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Exact => "exact",
            Status::Approximate => "approximate",
            Status::Timeout => "timeout",
            Status::Infeasible => "infeasible",
        }
    }
}

/// The outcome of [`Planner::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub status: Status,
    /// In words: what was found, or why not.
    pub detail: String,
    /// The steps handed out so far no longer hold (a newly perceived obstacle): the
    /// executor drops them and asks [`Planner::next`] again.
    pub restart: bool,
}

impl Solution {
    pub fn new(status: Status, detail: impl Into<String>) -> Solution {
        Solution {
            status,
            detail: detail.into(),
            restart: false,
        }
    }
}

/// What a planner wants done next.
#[derive(Debug, Clone, PartialEq)]
pub enum Next {
    /// Carry out these steps, then ask again.
    Steps(Vec<step::Step>),
    /// The task is done.
    Done,
    /// The planner gives up, and why.
    Failed(String),
}

/// What a planner reports while it plans: events for the log and the event list, and
/// telemetry for the recorder.
#[derive(Debug, Clone, Default)]
pub struct Report {
    pub events: Vec<PlanEvent>,
    pub telemetry: Vec<Telemetry>,
    /// Wall time (s) of a search finished in this call.
    pub plan_time: Option<f64>,
}

/// The swing the executor is carrying out, as a planner's per-tick corrector sees it: it
/// may slow the path's clock, bend the limb off the path, or replace the path.
#[derive(Debug, Clone)]
pub struct SwingState {
    pub limb: usize,
    pub path: step::LimbPath,
    /// s along the path.
    pub s: f64,
    /// rad added to the path's yaw, pitch and knee (the executor keeps the sum within the
    /// joint limits).
    pub offset: [f64; 3],
    /// Path time where the approach along the surface normal starts.
    pub approach: Option<f64>,
    /// Body pose the plan holds (world).
    pub base: Isometry3<f64>,
}

/// A corrector's answer for one control tick of a swing.
#[derive(Debug, Clone, PartialEq)]
pub enum SwingControl {
    /// Advance the path's clock at `rate` × real time (1: as planned, 0: wait).
    Follow { rate: f64 },
    /// The swing cannot go on: the move fails, and why.
    Fail(String),
    /// The swing's goal no longer holds: the executor drops this swing and the steps after
    /// it and asks [`Planner::next`] again (the planner re-plans its goal).
    Replan,
}

/// When a solve must stop: a time budget and an outside cancellation flag.
#[derive(Debug, Clone, Default)]
pub struct Termination {
    deadline: Option<Instant>,
    /// Flags from outside, any of which stops the search (the run's, the process's).
    cancel: Vec<Arc<AtomicBool>>,
}

impl Termination {
    /// Stops after `budget` of wall time.
    pub fn after(budget: Duration) -> Termination {
        Termination {
            deadline: Instant::now().checked_add(budget),
            cancel: Vec::new(),
        }
    }

    /// Also stops when `flag` is raised.
    pub fn or_cancelled(mut self, flag: Arc<AtomicBool>) -> Termination {
        self.cancel.push(flag);
        self
    }

    /// Also stops at `deadline` (e.g. the run's `--max-wall`), whichever comes first.
    pub fn or_at(mut self, deadline: Option<Instant>) -> Termination {
        self.deadline = match (self.deadline, deadline) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        self
    }

    /// Whether the search must stop now. Cheap (a clock read and an atomic load, tens of
    /// ns): every search calls it inside its loops, at least once per individual, tree
    /// extension or path sample batch, so it stops within 10 ms of CPU of the condition.
    pub fn should_stop(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
            || self.cancel.iter().any(|c| c.load(Ordering::Relaxed))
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

/// A planning problem: the model, the shared checker, what is known of the world, the
/// current state and what the executor commands now. The goal is the planner's own (its
/// task, set when it was made).
pub struct Problem<'a> {
    pub model: &'a RobotModel,
    pub checker: &'a Checker<'a>,
    pub environment: &'a Environment,
    pub start: &'a Observation<'a>,
    /// The body pose the plan holds now (world).
    pub plan_base: Isometry3<f64>,
    /// The joint targets the executor commands now (rad, model order).
    pub targets: &'a [f64],
}

/// A planner: `solve` checks the task (and re-checks it when perception changes);
/// `next` plans the steps the executor carries out next; `swing` may correct a swing in
/// progress every control tick. Every planner implements it, and the runner knows only
/// this trait.
pub trait Planner {
    fn kind(&self) -> PlannerKind;
    /// The planner's parameters.
    fn params(&self) -> Vec<Param> {
        Vec::new()
    }
    /// Checks (or re-checks, when the set of perceived obstacles changes) the task from
    /// `problem.start`. `Infeasible` at the start stops the run before the robot moves.
    fn solve(&mut self, problem: &Problem, termination: &Termination) -> Solution;
    /// The steps to carry out next, once the executor has finished the previous ones.
    fn next(&mut self, problem: &Problem, termination: &Termination, report: &mut Report) -> Next;
    /// Called every control tick of a swing this planner handed out.
    fn swing(
        &mut self,
        _problem: &Problem,
        _swing: &mut SwingState,
        _termination: &Termination,
        _report: &mut Report,
    ) -> SwingControl {
        SwingControl::Follow { rate: 1.0 }
    }
}
