//! The planner seam (OMPL style): a [`Problem`] (the model, the shared checker, what
//! perception reported, the current state and what the executor commands), planners that
//! [`Planner::solve`] and plan their [`step::Step`]s under a [`Termination`], and typed
//! [`PlanEvent`]s and [`Telemetry`] for the log. Planners see the model and what
//! perception reported, never the physics; [`crate::exec`] carries their steps out.
//!
//! A planner written outside trilimb implements [`Planner`] and is named in a
//! [`registry::Registry`] that a binary hands to `trilimb::cli::main_with` (the Guide's
//! "Write a planner"); one in another process speaks the protocol of
//! `crate::run::external`.

pub mod climb_replan;
pub mod compliance;
pub mod config;
pub mod event;
pub mod ga;
pub mod param;
pub mod progressive_ga;
pub mod reach;
pub mod registry;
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
/// line: a built-in one, an external process, or one a binary registered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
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
    /// A planner in another process, any language (`[task.external]`, the protocol of
    /// `crate::run::external`).
    External,
    /// A planner a binary registered under this name ([`registry::Registry`]).
    Registered(&'static str),
}

impl PlannerKind {
    /// The built-in planners.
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
            PlannerKind::External => "external",
            PlannerKind::Registered(name) => name,
        }
    }

    /// The planner of a name, if there is one: a built-in one, `external`, or one in the
    /// installed registry ([`registry::install`]).
    pub fn from_name(name: &str) -> Option<PlannerKind> {
        PlannerKind::ALL
            .into_iter()
            .chain([PlannerKind::External])
            .find(|k| k.name() == name)
            .or_else(|| registry::find(name).map(|e| PlannerKind::Registered(e.name())))
    }
}

impl std::fmt::Display for PlannerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl serde::Serialize for PlannerKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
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
    /// s the planner says this call's work takes on the calibration machine (a planner in
    /// another process, whose work the bench cannot count): the modelled planning clock
    /// charges it × `cpu_factor`, beside any work counted here.
    pub work_seconds: Option<f64>,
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

/// A planner that broke rather than gave up: the run stops at once with the verdict of
/// its kind (`planner_failed`, `timeout`), the reason in words.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    pub kind: FaultKind,
    /// What went wrong, naming the message, the field or the exit status.
    pub detail: String,
}

/// How a planner broke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// It crashed, exited early, or answered what cannot be carried out (malformed or
    /// out-of-range): the verdict `planner_failed`.
    Failed,
    /// It took longer than its budget to answer: the verdict `timeout`.
    Timeout,
}

/// A file a planner hands the run's log when the run ends (e.g. an external planner's
/// standard error), kept as an MCAP attachment.
#[derive(Debug, Clone, PartialEq)]
pub struct Attachment {
    pub name: String,
    /// e.g. `text/plain`
    pub media_type: String,
    pub data: Vec<u8>,
}

/// A planner: the one seam between the bench and whatever decides the robot's motion.
/// The runner knows only this trait; every built-in planner implements it, and so can a
/// user's (register it in a [`registry::Registry`]).
///
/// **What it sees.** Each call gets a [`Problem`]: the [`RobotModel`] (links, joints,
/// limits, leg geometry), the shared validity and clearance [`Checker`], the
/// [`Environment`] built from what perception reported (obstacles one latency late, with
/// their perceived velocities), the measured [`Observation`] of this control tick (time,
/// base pose, joint angles, cups) and what the executor commands now (`plan_base`,
/// `targets`). It never sees the physics. Its task (a reach, a climb, a script) is its
/// own, given when it was made ([`registry::PlannerContext`]).
///
/// **What it returns.** [`Next::Steps`]: [`step::Step`]s (shift the body, release a cup,
/// wait, swing a free limb along a joint or ankle path, attach a cup) that
/// [`crate::exec`] carries out with simulated motors, asking again when they are done;
/// [`Next::Done`] or [`Next::Failed`]. During its own swings, [`Planner::swing`] may
/// slow, bend or re-plan the limb every control tick ([`SwingControl`]).
///
/// **Its budget.** Every call gets a [`Termination`] (the scenario's `task.plan_budget`
/// of wall time, and the run's stop flag): a search polls
/// [`Termination::should_stop`] and returns its best so far. Simulated time does not
/// advance while a planner thinks (the run is in lockstep with it), so a deterministic
/// planner gives the same run bit for bit.
///
/// **When it is called.** `solve` at the first control tick and whenever the set of
/// perceived obstacles changes (or one moves `perception.replan_distance`); `next` when
/// the executor has run out of steps; `swing` every control tick of a swing it handed
/// out; `finish` once, when the run ends.
pub trait Planner {
    /// Which planner this is (its name in logs and reports).
    fn kind(&self) -> PlannerKind;
    /// The planner's parameters.
    fn params(&self) -> Vec<Param> {
        Vec::new()
    }
    /// Checks (or re-checks, when the set of perceived obstacles changes) the task from
    /// `problem.start`. `Infeasible` at the start stops the run before the robot moves;
    /// `restart` drops the steps handed out so far.
    fn solve(&mut self, problem: &Problem, termination: &Termination) -> Solution;
    /// The steps to carry out next, once the executor has finished the previous ones.
    /// Events and telemetry for the log go into `report` (`report.plan_time`: the seconds
    /// a search of this call took).
    fn next(&mut self, problem: &Problem, termination: &Termination, report: &mut Report) -> Next;
    /// Called every control tick of a swing this planner handed out; `swing.offset` may
    /// be changed to bend the limb off its path.
    fn swing(
        &mut self,
        _problem: &Problem,
        _swing: &mut SwingState,
        _termination: &Termination,
        _report: &mut Report,
    ) -> SwingControl {
        SwingControl::Follow { rate: 1.0 }
    }
    /// Whether the planner broke (checked after every call): the run stops with the
    /// fault's verdict. A planner that only gives up returns [`Next::Failed`] instead.
    fn fault(&self) -> Option<Fault> {
        None
    }
    /// The run has ended: release what the planner holds (a process, a connection) and
    /// hand over files for the log.
    fn finish(&mut self) -> Vec<Attachment> {
        Vec::new()
    }
}
