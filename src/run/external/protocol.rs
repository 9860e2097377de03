//! The messages of the external-planner protocol, both directions, version
//! [`PROTOCOL`]: one JSON object per line, `type` names the message, `id` pairs an answer
//! with its question. `docs/reference/external-protocol.md` is the reference; its
//! examples are parsed by these types in `tests/external.rs`.

use serde::{Deserialize, Serialize};

/// The protocol version both sides state in their `hello`.
pub const PROTOCOL: u32 = 1;

/// A pose in the world: position (m) and orientation as a unit quaternion (w, x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    pub xyz: [f64; 3],
    pub wxyz: [f64; 4],
}

/// A message from the bench to the planner.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ToPlanner {
    /// The first message: who the bench is, the model, the world, the task.
    Hello(Box<Hello>),
    /// Check (or re-check, the perceived obstacles changed) the task; answer `solution`.
    Solve { id: u64, observation: Observation },
    /// The executor has carried out every step: answer `steps`, `done` or `failed`.
    Next { id: u64, observation: Observation },
    /// A control tick of a swing the planner handed out (only to a planner whose `hello`
    /// asked for `swing_ticks`): answer `follow`, `replan` or `failed`.
    Swing {
        id: u64,
        observation: Observation,
        swing: SwingTick,
    },
    /// The run is over: the planner should exit (it is stopped after a grace period).
    End { id: u64 },
}

/// The bench's `hello`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hello {
    pub id: u64,
    pub protocol: u32,
    /// `trilimb <version>`
    pub bench: String,
    pub scenario: String,
    pub seed: u64,
    /// s between two control ticks (decisions happen on control ticks).
    pub control_period: f64,
    /// s of simulated time the run lasts at most.
    pub duration: f64,
    /// s of wall time the planner may take per answer.
    pub budget: f64,
    pub model: ModelMsg,
    pub world: WorldMsg,
    pub task: TaskMsg,
}

/// The robot's kinematics: enough for forward kinematics and any IK of one's own.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelMsg {
    pub name: String,
    /// Link names; the root (the body) first.
    pub links: Vec<String>,
    pub root: String,
    /// In model order: `q` of an observation has one angle per joint, in this order.
    pub joints: Vec<JointMsg>,
    pub limbs: Vec<LimbMsg>,
    /// m from the cup link's origin (the ankle centre) along its +x axis to the face.
    pub cup_face_offset: f64,
    /// kg
    pub mass: f64,
}

/// One revolute joint: child pose = parent pose · origin · rotation(axis, q).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointMsg {
    pub name: String,
    pub parent: String,
    pub child: String,
    /// The joint frame in the parent link's frame.
    pub origin: Pose,
    /// Rotation axis in the joint frame (unit).
    pub axis: [f64; 3],
    /// rad
    pub lower: f64,
    pub upper: f64,
    /// rad/s
    pub velocity: f64,
    /// `worm` (driven, self-locking) or `ankle` (passive, braked).
    pub drive: String,
    pub limb: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimbMsg {
    pub name: String,
    /// Indices into `joints`: hip yaw, hip pitch, knee.
    pub worm: [usize; 3],
    /// Indices into `joints`: ankle roll, pitch, yaw.
    pub ankle: [usize; 3],
    pub cup_link: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldMsg {
    /// Unit vector opposite to gravity.
    pub up: [f64; 3],
    /// m/s²
    pub gravity: [f64; 3],
    /// The steel planes cups can hold on.
    pub surfaces: Vec<SurfaceMsg>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SurfaceMsg {
    pub name: String,
    /// Outward unit normal and a point of the plane (m, world).
    pub normal: [f64; 3],
    pub point: [f64; 3],
}

/// The scenario's task, as its file states it (with `[randomize]` drawn for the seed).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskMsg {
    pub reach: Option<ReachMsg>,
    /// Cups to put on points of the steel surfaces, in order.
    pub climb: Vec<MoveMsg>,
    /// A scripted task's `[[task.step]]` list, in the scenario file's terms.
    pub steps: Vec<ScriptStep>,
    /// m the clearance a planner keeps from obstacles (`criteria.min_clearance`), if set.
    pub min_clearance: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReachMsg {
    pub limb: String,
    /// m, world: where the cup face must go.
    pub target: [f64; 3],
    /// m
    pub tolerance: f64,
    /// m: the balance shift before the limb lets go (a `shift` with `unload`).
    pub balance_margin: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MoveMsg {
    pub limb: String,
    pub target: [f64; 3],
}

/// A `[[task.step]]` entry, as the scenario file has it.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ScriptStep {
    Hold {
        duration: f64,
    },
    ShiftBody {
        duration: f64,
        by: Option<[f64; 3]>,
        unload: Option<String>,
        center: bool,
        margin: f64,
    },
    Release {
        limb: String,
    },
    Swing {
        limb: String,
        by: [f64; 3],
        lift: f64,
        duration: f64,
    },
    Attach {
        limb: String,
        timeout: f64,
    },
}

/// What the planner knows at a decision point: the fields a built-in planner sees.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Observation {
    /// s of simulated time
    pub time: f64,
    /// Measured body pose.
    pub base: Pose,
    /// Measured joint angles (rad), model joint order.
    pub q: Vec<f64>,
    pub cups: Vec<CupMsg>,
    /// What perception reported (one latency late), with the perceived velocities.
    pub obstacles: Vec<ObstacleMsg>,
    /// What the executor commands now: the body pose the plan holds and the joint
    /// targets (rad).
    pub plan_base: Pose,
    pub targets: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CupMsg {
    pub limb: String,
    /// `free`, `armed`, `attaching`, `attached` or `lost`.
    pub mode: String,
    /// m, world: the face centre and the ankle centre (the cup link's origin).
    pub face: [f64; 3],
    pub ankle: [f64; 3],
    /// Where the face and the ankle were when the cup last gripped.
    pub anchor: Option<[f64; 3]>,
    pub anchor_ankle: Option<[f64; 3]>,
    /// Outward normal of the surface it holds on.
    pub normal: Option<[f64; 3]>,
    /// Armed but not gripping: which attach condition fails, in words.
    pub waiting: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObstacleMsg {
    pub name: String,
    pub shape: ShapeMsg,
    pub pose: Pose,
    /// m/s, world, as perceived
    pub velocity: [f64; 3],
}

/// An obstacle's shape (m), centred on its pose; capsules and cylinders along local z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ShapeMsg {
    Sphere {
        radius: f64,
    },
    Box {
        half_extents: [f64; 3],
    },
    Capsule {
        radius: f64,
        half_height: f64,
    },
    Cylinder {
        radius: f64,
        half_height: f64,
    },
    /// Another shape, bounded by a sphere of this radius.
    Other {
        radius: f64,
    },
}

/// A swing in progress, as the executor carries it out.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SwingTick {
    pub limb: String,
    /// s along the path, and the path's duration.
    pub s: f64,
    pub duration: f64,
    /// rad added to the path's yaw, pitch and knee so far.
    pub offset: [f64; 3],
}

/// A message from the planner to the bench.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum FromPlanner {
    /// The answer to the bench's `hello`.
    Hello {
        id: u64,
        protocol: u32,
        /// The planner's name, for the log.
        #[serde(default)]
        name: String,
        /// Whether it wants a `swing` message every control tick of its swings.
        #[serde(default)]
        swing_ticks: bool,
    },
    /// The answer to `solve`.
    Solution {
        id: u64,
        /// `exact`, `approximate`, `timeout` or `infeasible`.
        status: String,
        #[serde(default)]
        detail: String,
        /// Drop the steps handed out so far.
        #[serde(default)]
        restart: bool,
    },
    /// An answer to `next`: carry these out, then ask again.
    Steps {
        id: u64,
        steps: Vec<StepMsg>,
        #[serde(default)]
        work: Option<Work>,
    },
    /// An answer to `next`: the task is done.
    Done { id: u64 },
    /// An answer to `next` or `swing`: the planner gives up, and why.
    Failed { id: u64, reason: String },
    /// An answer to `swing`: advance the path's clock at `rate` × real time (1: as
    /// planned, 0: wait), with the limb bent by `offset` (rad, yaw, pitch, knee).
    Follow {
        id: u64,
        rate: f64,
        #[serde(default)]
        offset: Option<[f64; 3]>,
    },
    /// An answer to `swing`: drop this swing and the steps after it; `next` follows.
    Replan { id: u64 },
}

impl FromPlanner {
    /// The id of the message this answers.
    pub fn id(&self) -> u64 {
        match self {
            FromPlanner::Hello { id, .. }
            | FromPlanner::Solution { id, .. }
            | FromPlanner::Steps { id, .. }
            | FromPlanner::Done { id }
            | FromPlanner::Failed { id, .. }
            | FromPlanner::Follow { id, .. }
            | FromPlanner::Replan { id } => *id,
        }
    }

    /// The message's `type`.
    pub fn name(&self) -> &'static str {
        match self {
            FromPlanner::Hello { .. } => "hello",
            FromPlanner::Solution { .. } => "solution",
            FromPlanner::Steps { .. } => "steps",
            FromPlanner::Done { .. } => "done",
            FromPlanner::Failed { .. } => "failed",
            FromPlanner::Follow { .. } => "follow",
            FromPlanner::Replan { .. } => "replan",
        }
    }
}

/// The planner's own account of the work an answer took.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Work {
    /// s the search took (measured, or modelled for a deterministic log); reported as
    /// the phase's planning time.
    pub seconds: f64,
}

/// A step the planner hands out (`kind` names it).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum StepMsg {
    /// Hold everything for `duration` s.
    Wait { duration: f64 },
    /// Move the body in `duration` s, every holding leg on stance IK, to exactly one of:
    /// `by` (m, world), `unload` (the centre of mass `margin` m past the line through the
    /// other holding cups, on this limb's side), `centroid` (over the holding cups),
    /// `pose`. `blend`: `quintic` (default) or `cubic`.
    Shift {
        duration: f64,
        #[serde(default)]
        by: Option<[f64; 3]>,
        #[serde(default)]
        unload: Option<String>,
        #[serde(default)]
        margin: Option<f64>,
        #[serde(default)]
        centroid: Option<bool>,
        #[serde(default)]
        pose: Option<Pose>,
        #[serde(default)]
        blend: Option<String>,
    },
    /// Switch a cup's vacuum off.
    Release { limb: String },
    /// Carry a free limb in `duration` s along `joints` (waypoints of its yaw, pitch and
    /// knee, rad, after the joints commanded when the step starts), or lift it by `lift`
    /// (m), carry its ankle by `ankle_by` (m, world) and lower it. `settle`: the swing
    /// ends once its joints are within `tolerance` rad of the path's end, or `timeout`
    /// s after the path ended.
    Swing {
        limb: String,
        duration: f64,
        #[serde(default)]
        joints: Option<Vec<Vec<f64>>>,
        #[serde(default)]
        ankle_by: Option<[f64; 3]>,
        #[serde(default)]
        lift: Option<f64>,
        #[serde(default)]
        settle: Option<SettleMsg>,
    },
    /// Switch a cup's vacuum on and hold until it grips, at most `timeout` s; with
    /// `target` (m, world) it must grip within the scenario's attach tolerance of it.
    Attach {
        limb: String,
        timeout: f64,
        #[serde(default)]
        target: Option<[f64; 3]>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettleMsg {
    pub tolerance: f64,
    #[serde(default)]
    pub timeout: Option<f64>,
}
