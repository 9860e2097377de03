//! trilimb's own message types, encoded as protobuf by the Foxglove SDK's
//! `#[derive(Encode)]`: the schema (a protobuf `FileDescriptorSet`) is generated from the
//! Rust type, so what is written and what the schema says cannot drift apart. Schema names
//! are the SDK's `lowercasename.Name` (e.g. `jointstates.JointStates`); field numbers
//! follow declaration order.

use foxglove::messages::Timestamp;
use foxglove::Encode;

/// Simulated time (s) as log time in nanoseconds (negative times are clamped to 0).
pub fn nanos(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// Simulated time (s) as a protobuf timestamp.
pub fn stamp(t: f64) -> Timestamp {
    let ns = nanos(t);
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

/// Rounds to a multiple of 2⁻²⁴ (≈ 6·10⁻⁸: 0.06 µm, 0.06 µrad, 0.06 µN). Far below what
/// the simulation resolves (its state is f32), and the low 24+ mantissa bits of every value
/// become zero, which zstd compresses: a full-precision f64 pose costs ~3× more on disk.
pub fn q(x: f64) -> f64 {
    const SCALE: f64 = (1u64 << 24) as f64;
    (x * SCALE).round() / SCALE
}

/// The URDF, once, on `/robot_description`.
#[derive(Debug, Clone, Encode)]
pub struct RobotDescription {
    pub data: String,
}

/// Every joint's state at a control tick (model joint order), on `/joint_states`.
#[derive(Debug, Clone, Encode)]
pub struct JointStates {
    pub timestamp: Timestamp,
    pub name: Vec<String>,
    /// rad
    pub position: Vec<f64>,
    /// rad/s
    pub velocity: Vec<f64>,
    /// rad: the servo setpoint (worm joints), the spring centre or brake angle (ankles)
    pub target: Vec<f64>,
    /// N·m, estimated from the servo law and its clamp
    pub torque: Vec<f64>,
}

/// A cup's state (clients show the number and the name, e.g. `3 (Attached)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Encode)]
pub enum CupState {
    Free,
    Armed,
    Attaching,
    Attached,
    Lost,
}

impl From<crate::world::CupMode> for CupState {
    fn from(m: crate::world::CupMode) -> CupState {
        use crate::world::CupMode as M;
        match m {
            M::Free => CupState::Free,
            M::Armed => CupState::Armed,
            M::Attaching => CupState::Attaching,
            M::Attached => CupState::Attached,
            M::Lost => CupState::Lost,
        }
    }
}

/// One cup's state and load against its holding limits.
#[derive(Debug, Clone, Encode)]
pub struct Cup {
    pub limb: String,
    pub state: CupState,
    /// The surface it holds on or attaches to (empty: none).
    pub surface: String,
    /// N pulling the cup off (its holding limit is `pull_limit`).
    pub pull: f64,
    /// N pressing the cup onto the surface.
    pub press: f64,
    /// N
    pub shear: f64,
    /// N·m
    pub peel: f64,
    /// N
    pub pull_limit: f64,
    /// N
    pub shear_limit: f64,
    /// N·m
    pub peel_limit: f64,
}

/// Every cup at a control tick, on `/cups`.
#[derive(Debug, Clone, Encode)]
pub struct Cups {
    pub timestamp: Timestamp,
    pub cups: Vec<Cup>,
}

/// The robot's distance to one obstacle.
#[derive(Debug, Clone, Encode)]
pub struct ObstacleClearance {
    pub obstacle: String,
    /// m, 0 when touching or inside
    pub distance: f64,
    /// The link nearest to it.
    pub link: String,
}

/// Robot–obstacle clearance at a control tick, on `/clearance`: the smallest distance
/// (absent without obstacles) and the distance to each obstacle in the world.
#[derive(Debug, Clone, Encode)]
pub struct Clearance {
    pub timestamp: Timestamp,
    /// m
    pub min_distance: Option<f64>,
    pub link: Option<String>,
    pub obstacle: Option<String>,
    pub obstacles: Vec<ObstacleClearance>,
    /// m, the scenario's `min_clearance` criterion (absent: not judged)
    pub criterion: Option<f64>,
}

/// One generation of a GA search, on `/planner` (the paper's Fig. 9).
#[derive(Debug, Clone, Encode)]
pub struct PlannerProgress {
    pub timestamp: Timestamp,
    /// Index of the planning phase (two-grade: the first grade's inner run).
    pub phase: u64,
    pub generation: u64,
    /// The generation's place among all of the run's generations (from 0): a plot's x
    /// axis, as every generation of one search shares its simulated time.
    pub index: u64,
    pub best: f64,
    pub mean: f64,
    pub worst: f64,
    /// Crossover and mutation probability in force.
    pub pc: f64,
    pub pm: f64,
    /// Variable-structure rules that acted in this generation.
    pub rules: Vec<String>,
}

/// Which planner method a planning call was (`/planner/calls`).
#[derive(Debug, Clone, Copy, Encode)]
pub enum CallKind {
    Solve,
    Next,
    Swing,
}

/// One planner call as the planning clock charged it, on `/planner/calls`: when it was
/// made, the simulated time it took and the work it counted.
#[derive(Debug, Clone, Encode)]
pub struct PlanningCall {
    pub timestamp: Timestamp,
    pub kind: CallKind,
    /// s of simulated time charged (0 under the free clock).
    pub latency: f64,
    /// s of CPU time it took on the machine that ran the bench, under the measured clock
    /// (0 under the modelled and free clocks, so that their logs are the same bytes run
    /// after run).
    pub cpu: f64,
    /// Counted work: forward kinematics, leg IK, validity checks, distance queries, point
    /// projections, fuzzy inferences, GA candidate evaluations.
    pub forward: u64,
    pub ik: u64,
    pub checks: u64,
    pub distances: u64,
    pub projections: u64,
    pub inferences: u64,
    pub evaluations: u64,
}

#[derive(Debug, Clone, Encode)]
pub struct FiredRule {
    pub rule: String,
    pub strength: f64,
}

/// One tick of the second grade (Method B, virtual compliance), on `/compliance`.
#[derive(Debug, Clone, Encode)]
pub struct Compliance {
    pub timestamp: Timestamp,
    /// Virtual bar torques T1 (shank), T2 (thigh), T3 (coxa), eq. 13 (1/mm)
    pub torque: [f64; 3],
    /// Resultant repulsive forces F1–F3, eq. 14 (1/mm²)
    pub force: [f64; 3],
    /// Rules with a non-zero firing strength
    pub fired: Vec<FiredRule>,
    /// Defuzzified outputs Δθ3..Δθ7 (deg per control tick, + = toward clearance)
    pub dtheta: [f64; 5],
    /// Applied to the moving limb's hip yaw, hip pitch, knee (rad)
    pub dq: [f64; 3],
}

/// The objective configuration the first grade of Method B found, on `/plan/objective`.
#[derive(Debug, Clone, Encode)]
pub struct Objective {
    pub timestamp: Timestamp,
    /// Body position (m) and orientation (x, y, z, w) in the world
    pub base_position: [f64; 3],
    pub base_orientation: [f64; 4],
    /// Joint names and angles (rad), model order: the objective configuration
    pub name: Vec<String>,
    pub position: Vec<f64>,
    /// eq. 12 terms: fitness, collision amount f2 (m), distance f3 (m), cup tilt (deg),
    /// balance excess (N·m)
    pub fitness: f64,
    pub collision: f64,
    pub distance: f64,
    pub tilt_deg: f64,
    pub balance: f64,
}

#[derive(Debug, Clone, Encode)]
pub struct Criterion {
    pub name: String,
    pub passed: bool,
    pub measured: String,
    pub expected: String,
}

/// The verdict, once, at the end of the run, on `/verdict` (and as the criteria stand, from
/// t = 0, on `/verdict/running`, whose last message is the verdict).
#[derive(Debug, Clone, Encode)]
pub struct Verdict {
    /// pass, fail, physics_diverged, interrupted, timeout, infeasible; `running` while the
    /// run goes on (first, so a client shows it first)
    pub status: String,
    pub passed: bool,
    /// Why the run stopped early (empty: it did not).
    pub reason: String,
    pub criteria: Vec<Criterion>,
    pub timestamp: Timestamp,
}

impl Verdict {
    /// The verdict as the criteria stand while the run goes on: status `running`,
    /// `passed` whether every criterion holds so far.
    pub fn running(timestamp: Timestamp, v: &crate::verdict::Verdict) -> Verdict {
        Verdict {
            status: "running".into(),
            passed: v.criteria.iter().all(|c| c.passed),
            ..Verdict::new(timestamp, v)
        }
    }

    pub fn new(timestamp: Timestamp, v: &crate::verdict::Verdict) -> Verdict {
        Verdict {
            timestamp,
            status: v.status.name().to_string(),
            passed: v.passed(),
            reason: v.reason.clone().unwrap_or_default(),
            criteria: v
                .criteria
                .iter()
                .map(|c| Criterion {
                    name: c.name.clone(),
                    passed: c.passed,
                    measured: c.measured.clone(),
                    expected: c.expected.clone(),
                })
                .collect(),
        }
    }
}

/// What became of one operator message (clients show the number and the name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Encode)]
pub enum OperatorOutcome {
    /// The obstacle is in the world (`spawn_time` says since when).
    Accepted,
    /// Not JSON, or JSON of the wrong shape (a field of the wrong type, an unknown field).
    Malformed,
    /// A field the shape needs is missing.
    Missing,
    /// A size outside the operator's bounds, or a number that is not finite.
    OutOfBounds,
    /// A name already in the world or dropped before.
    DuplicateName,
    /// A `frame_id` the run has no frame of.
    UnknownFrame,
}

/// The answer to one operator message, on `/operator/status`.
#[derive(Debug, Clone, Encode)]
pub struct OperatorReply {
    pub timestamp: Timestamp,
    /// The message's number among every operator message the run received (from 1).
    pub request: u64,
    /// The topic it came on.
    pub topic: String,
    pub outcome: OperatorOutcome,
    pub accepted: bool,
    /// The obstacle's name (empty when the message named none and was refused).
    pub name: String,
    /// s of simulated time at which the obstacle appeared (absent: refused).
    pub spawn_time: Option<f64>,
    /// Why it was refused, for people (empty when accepted).
    pub reason: String,
}

/// An obstacle an operator dropped, as the run placed it (world frame), on
/// `/operator/obstacle`. A client publishes the same fields as JSON to drop one (see
/// `record::operator`).
#[derive(Debug, Clone, Encode)]
pub struct OperatorObstacle {
    pub name: String,
    /// sphere, box, capsule or cylinder
    pub shape: String,
    /// m (sphere, capsule, cylinder)
    pub radius: Option<f64>,
    /// m, a box's x, y, z sides (empty: not a box)
    pub size: Vec<f64>,
    /// m (capsule, cylinder)
    pub length: Option<f64>,
    /// m, world
    pub xyz: [f64; 3],
    /// deg, roll-pitch-yaw in the world
    pub rpy_deg: [f64; 3],
    /// The frame `xyz` is given in (empty or `world`: the world)
    pub frame_id: String,
}
