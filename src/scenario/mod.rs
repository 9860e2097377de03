//! Scenario files (`worlds/*.toml`): the world, the robot's start, the task, the
//! obstacle schedule and the pass/fail criteria. Parsed strictly, validated, then
//! immutable.

mod disturbance;
pub mod fixed;
mod steps;

pub use disturbance::DisturbanceSpec;

use crate::error::{read_text, BadInput, Result};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Largest scenario file accepted (bytes).
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// The planners a scenario's `task.planner` (and `--planner`) may name.
pub const PLANNERS: [&str; 5] = [
    "script",
    "progressive_ga",
    "vsga",
    "rrt_connect",
    "two_grade",
];

/// Upper bounds of a scenario's counts, sizes and times. Every number that sizes memory
/// or work has one, so that no scenario makes the bench allocate gigabytes or spin: a
/// count of 4e9 is refused, not tried.
pub mod limits {
    /// s of simulated time of one run (the run keeps its joint trajectory, ~60 MB at
    /// this length and 100 Hz).
    pub const DURATION: f64 = 3600.0;
    /// s, the finest physics step.
    pub const MIN_DT: f64 = 1e-5;
    /// Hz, the slowest control rate.
    pub const MIN_CONTROL_RATE: f64 = 1.0;
    /// m/s², the largest gravity (100 g).
    pub const GRAVITY: f64 = 1000.0;
    /// m: coordinates of positions and targets, and wall sizes.
    pub const DISTANCE: f64 = 1000.0;
    /// m: sizes of obstacles, body shifts and swings.
    pub const SIZE: f64 = 100.0;
    /// m: the smallest obstacle radius, box side or capsule length (0.1 mm).
    pub const MIN_SIZE: f64 = 1e-4;
    /// The smallest [randomize] factor.
    pub const MIN_SCALE: f64 = 1e-3;
    /// A friction coefficient.
    pub const FRICTION: f64 = 100.0;
    /// m/s, obstacle speed ([randomize] velocity).
    pub const SPEED: f64 = 1000.0;
    /// A factor of [randomize] (obstacle size, cup limits, drive torque).
    pub const SCALE: f64 = 1000.0;
    /// Entries of `[[obstacle]]`, `[[task.step]]`, `[[task.climb.move]]`, an obstacle's
    /// path and each criteria list.
    pub const LIST: usize = 1000;
    /// GA population (progressive GA, VSGA, first grade); NEW POPU.
    pub const POPULATION: usize = 2000;
    /// GA generations (per phase, per inner run, overall).
    pub const GENERATIONS: usize = 10_000;
    /// Steps m of one GA individual (eq. 3).
    pub const GA_STEPS: usize = 500;
    /// Phases of the progressive GA; the oscillation test's window.
    pub const PHASES: usize = 1000;
    /// First-grade searches (`attempts`).
    pub const ATTEMPTS: usize = 100;
    /// RRT-Connect iterations and shortcut iterations.
    pub const RRT_ITERATIONS: usize = 1_000_000;
    /// Places a moving obstacle counts at over the prediction horizon.
    pub const PREDICTION_SAMPLES: usize = 100;
    /// kg, a dynamic obstacle's mass.
    pub const MASS: f64 = 1000.0;
    /// N (and N·m) of a disturbance.
    pub const FORCE: f64 = 1e5;
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    seed: u64,
    /// s of simulated time
    duration: f64,
    /// s: once the task is done the run goes on this long (its end state must hold) and
    /// ends; absent: the run lasts the whole duration.
    #[serde(default)]
    end_after_done: Option<f64>,
    #[serde(default)]
    world: WorldSpec,
    robot: RobotSpec,
    #[serde(default)]
    sim: SimSpec,
    #[serde(default)]
    perception: PerceptionSpec,
    task: TaskSpec,
    #[serde(default)]
    obstacle: Vec<ObstacleSpec>,
    #[serde(default)]
    disturbance: Vec<DisturbanceSpec>,
    criteria: Option<Criteria>,
    #[serde(default)]
    randomize: Option<RandomizeSpec>,
}

/// Domain randomisation (`[randomize]`): each run draws, with its seed, one value per
/// item from these uniform ranges ([low, high]), so a sweep's runs differ and any run is
/// reproduced by `trilimb run SCENARIO --seed S`. Applied by [`Scenario::for_seed`] and
/// [`Scenario::model_for_seed`].
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RandomizeSpec {
    /// Every obstacle's shape is drawn from this list (a sphere's radius r becomes a
    /// 2r cube or an r-radius capsule of length 2r, and back).
    pub obstacle_shape: Option<Vec<ObstacleShape>>,
    /// Factor on every obstacle's size (radius, size, length).
    #[serde(default, deserialize_with = "fixed::option")]
    pub obstacle_scale: Option<[f64; 2]>,
    /// s added to every obstacle's spawn (and despawn).
    #[serde(default, deserialize_with = "fixed::option")]
    pub spawn_delay: Option<[f64; 2]>,
    /// m added to each coordinate of every obstacle's spawn position (drawn per axis).
    #[serde(default, deserialize_with = "fixed::option")]
    pub position_offset: Option<[f64; 2]>,
    /// m/s: each velocity component of a static obstacle, which then moves in a straight
    /// line from its spawn until the end of the run.
    #[serde(default, deserialize_with = "fixed::option")]
    pub velocity: Option<[f64; 2]>,
    /// s
    #[serde(default, deserialize_with = "fixed::option")]
    pub perception_latency: Option<[f64; 2]>,
    /// Factor on the cups' pull-off, shear and peel limits.
    #[serde(default, deserialize_with = "fixed::option")]
    pub cup_limit_scale: Option<[f64; 2]>,
    /// Factor on the worm joints' drive torque.
    #[serde(default, deserialize_with = "fixed::option")]
    pub drive_torque_scale: Option<[f64; 2]>,
    /// Friction coefficient of the floor, the wall and every obstacle.
    #[serde(default, deserialize_with = "fixed::option")]
    pub friction: Option<[f64; 2]>,
    /// Probability (0 to 1) that a run's static obstacles move at the drawn `velocity`
    /// (absent: they always do when `velocity` is given). Lets one sweep mix still and
    /// moving obstacles.
    pub moving: Option<f64>,
    /// m added to the wall's x, with every climb target on the wall and every `cup_on`
    /// target on the wall (the wall nearer or farther from the robot).
    #[serde(default, deserialize_with = "fixed::option")]
    pub wall_offset: Option<[f64; 2]>,
}

/// The values one run drew from `[randomize]` (absent: not randomised).
#[derive(Debug, Clone, Default, serde::Serialize, PartialEq)]
pub struct Drawn {
    pub obstacle_shape: Vec<String>,
    pub obstacle_scale: Option<f64>,
    pub spawn_delay: Option<f64>,
    pub position_offset: Option<[f64; 3]>,
    pub velocity: Option<[f64; 3]>,
    pub perception_latency: Option<f64>,
    pub cup_limit_scale: Option<f64>,
    pub drive_torque_scale: Option<f64>,
    pub friction: Option<f64>,
    /// Whether the obstacles moved (only with `[randomize] moving`).
    pub moving: Option<bool>,
    pub wall_offset: Option<f64>,
}

/// Surfaces and gravity.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// m/s², world frame
    #[serde(default = "default_gravity", deserialize_with = "fixed::array")]
    pub gravity: [f64; 3],
    #[serde(default = "default_friction")]
    pub floor_friction: f64,
    #[serde(default)]
    pub wall: Option<WallSpec>,
}

impl Default for WorldSpec {
    fn default() -> Self {
        WorldSpec {
            gravity: default_gravity(),
            floor_friction: default_friction(),
            wall: None,
        }
    }
}

/// A vertical steel wall, the plane x = `x` facing −x.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// m
    #[serde(default = "default_wall_x")]
    pub x: f64,
    /// m
    #[serde(default = "default_wall_height")]
    pub height: f64,
    /// m, along y
    #[serde(default = "default_wall_width")]
    pub width: f64,
    #[serde(default = "default_friction")]
    pub friction: f64,
}

/// The robot's model files and start.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Sidecar file of the model, relative to the scenario file.
    pub model: String,
    /// m, the body's start position on the floor
    #[serde(default, deserialize_with = "fixed::array")]
    pub base_xy: [f64; 2],
    #[serde(default)]
    pub base_yaw_deg: f64,
    /// Start stance of every leg (deg): hip pitch and knee; hip yaw is 0.
    #[serde(default = "default_stance_pitch")]
    pub stance_hip_pitch_deg: f64,
    #[serde(default = "default_stance_knee")]
    pub stance_knee_deg: f64,
    /// Start hip yaw of limbs a, b, c (deg): turns each leg about its hip, so the cups can
    /// stand closer together or farther apart than the symmetric stance.
    #[serde(default, deserialize_with = "fixed::array")]
    pub stance_hip_yaw_deg: [f64; 3],
    /// Limbs whose cups hold at t = 0 (default: all).
    #[serde(default)]
    pub attached: Option<Vec<String>>,
}

/// How the physics runs.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSpec {
    /// s, physics step
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// Hz, controller and planner rate
    #[serde(default = "default_control_rate")]
    pub control_rate: f64,
    #[serde(default = "default_iterations")]
    pub solver_iterations: usize,
    #[serde(default)]
    pub articulation: Articulation,
}

impl Default for SimSpec {
    fn default() -> Self {
        SimSpec {
            dt: default_dt(),
            control_rate: default_control_rate(),
            solver_iterations: default_iterations(),
            articulation: Articulation::default(),
        }
    }
}

/// How the robot's joints are simulated (see README, "Articulation").
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Articulation {
    /// One reduced-coordinate multibody: body, legs and ankles.
    #[default]
    Multibody,
    /// A multibody of the body and the legs (worm joints); each passive ankle a ball
    /// joint (impulse joint) to its cup, which is a rigid body of its own.
    Hybrid,
    /// Every link its own rigid body, joined by impulse joints.
    Impulse,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionSpec {
    /// s between an obstacle appearing and the planner learning of it; every control tick
    /// after that, perception reports each known obstacle as it was this long ago
    #[serde(default = "default_latency")]
    pub latency: f64,
    /// s ahead along its perceived velocity that a moving obstacle counts for the checker
    /// every planner shares (0: only where it is)
    #[serde(default = "default_prediction_horizon")]
    pub prediction_horizon: f64,
    /// places over the prediction horizon a moving obstacle counts at
    #[serde(default = "default_prediction_samples")]
    pub prediction_samples: usize,
    /// m a known obstacle moves (as perceived) before the planner re-checks its task
    #[serde(default = "default_replan_distance")]
    pub replan_distance: f64,
}

impl Default for PerceptionSpec {
    fn default() -> Self {
        PerceptionSpec {
            latency: default_latency(),
            prediction_horizon: default_prediction_horizon(),
            prediction_samples: default_prediction_samples(),
            replan_distance: default_replan_distance(),
        }
    }
}

fn default_prediction_horizon() -> f64 {
    1.0
}

fn default_prediction_samples() -> usize {
    4
}

fn default_replan_distance() -> f64 {
    0.005
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// `script`: the steps below, run in order; `progressive_ga`: the reach task below,
    /// planned by the paper's Method A.
    #[serde(default = "default_planner")]
    pub planner: String,
    /// s of wall time one search (a solve, a first grade, a re-plan) may take before its
    /// termination condition stops it.
    #[serde(default = "default_plan_budget")]
    pub plan_budget: f64,
    /// m: at the end of every step the measured body must be this close to its planned
    /// pose, or the task fails.
    #[serde(default = "default_drift_limit")]
    pub drift_limit: f64,
    /// m: a cup must grip with its face this close to its target, or the task fails.
    #[serde(default = "default_attach_tolerance")]
    pub attach_tolerance: f64,
    #[serde(default)]
    pub step: Vec<Step>,
    /// The reach task of the GA planners.
    #[serde(default)]
    pub reach: Option<ReachSpec>,
    /// The planners' parameter tables (`[task.ga]`, `[task.vsga]`, `[task.rrt]`,
    /// `[task.two_grade]`): their types belong to the planners, which parse and check them
    /// (`plan::config`); here they are only known to exist.
    #[serde(default)]
    pub ga: Option<toml::Value>,
    #[serde(default)]
    pub vsga: Option<toml::Value>,
    #[serde(default)]
    pub rrt: Option<toml::Value>,
    /// The climb of the two-grade planner (Method B): cups to put on steel surfaces.
    #[serde(default)]
    pub climb: Option<ClimbSpec>,
    #[serde(default)]
    pub two_grade: Option<toml::Value>,
    /// The second grade's fuzzy rule base.
    #[serde(default)]
    pub compliance: Option<ComplianceSpec>,
}

/// Moves of a climb, in order: each puts one cup on a point of a steel surface.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ClimbSpec {
    #[serde(rename = "move")]
    pub moves: Vec<MoveSpec>,
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MoveSpec {
    pub limb: String,
    /// World point on the floor or the wall where the cup face goes (m).
    #[serde(deserialize_with = "fixed::array")]
    pub target: [f64; 3],
}

/// Virtual compliance: the rule file (relative to the scenario) and whether it runs.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ComplianceSpec {
    pub rules: String,
    #[serde(default = "default_true")]
    pub enabled: bool,
}

fn default_true() -> bool {
    true
}

/// Put `limb`'s cup face on `target` (world, m) within `tolerance` (m).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReachSpec {
    pub limb: String,
    #[serde(deserialize_with = "fixed::array")]
    pub target: [f64; 3],
    pub tolerance: f64,
    /// m: the balance shift before the limb lets go (see `shift_body.margin`)
    #[serde(default = "default_balance_margin")]
    pub balance_margin: f64,
}

fn default_balance_margin() -> f64 {
    0.06
}

/// One step of a scripted task.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Step {
    /// Hold the current pose.
    Hold { duration: f64 },
    /// Move the body by `by` (m, world), or toward the line through the cups other than
    /// `unload`'s until the centre of mass is `margin` m from it (SPEC section 2, balance;
    /// the peel moment the two cups then share is about weight × margin), or to the
    /// centroid of the cups (`center = true`). Height and orientation are kept.
    ShiftBody {
        duration: f64,
        #[serde(default, deserialize_with = "fixed::option")]
        by: Option<[f64; 3]>,
        #[serde(default)]
        unload: Option<String>,
        #[serde(default)]
        center: bool,
        /// m from the line, on the unloaded cup's side, where the centre of mass is put
        #[serde(default)]
        margin: f64,
    },
    /// Switch a cup's vacuum off.
    Release { limb: String },
    /// Lift a free cup by `lift` along the surface normal, carry it by `by` (m, world) and
    /// lower it onto the surface.
    Swing {
        limb: String,
        #[serde(deserialize_with = "fixed::array")]
        by: [f64; 3],
        #[serde(default = "default_lift")]
        lift: f64,
        duration: f64,
    },
    /// Switch a cup's vacuum on and press it on the surface until it grips.
    Attach { limb: String, timeout: f64 },
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleShape {
    Sphere,
    Box,
    Capsule,
    Cylinder,
}

/// One scheduled sudden obstacle.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    pub name: String,
    pub shape: ObstacleShape,
    /// m (sphere, capsule, cylinder)
    #[serde(default)]
    pub radius: Option<f64>,
    /// m, full size (box)
    #[serde(default, deserialize_with = "fixed::option")]
    pub size: Option<[f64; 3]>,
    /// m, length of the capsule's cylinder part, or of the cylinder (along its z)
    #[serde(default)]
    pub length: Option<f64>,
    /// s
    pub spawn: f64,
    /// s: the run's seed delays the spawn by a uniform draw from [0, spawn_jitter) (and the
    /// despawn and path with it), so a seed set varies when the obstacle appears.
    #[serde(default)]
    pub spawn_jitter: f64,
    /// s
    #[serde(default)]
    pub despawn: Option<f64>,
    /// m, world position at spawn
    #[serde(deserialize_with = "fixed::array")]
    pub xyz: [f64; 3],
    #[serde(default, deserialize_with = "fixed::array")]
    pub rpy_deg: [f64; 3],
    /// Waypoints of a moving obstacle, times relative to the spawn (s). Empty: static.
    #[serde(default)]
    pub path: Vec<Waypoint>,
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// kg: a dynamic body (dropped or thrown: gravity, contacts with the robot, the floor
    /// and the wall) instead of a fixed or path-driven one; no `path` then.
    #[serde(default)]
    pub mass: Option<f64>,
    /// m/s, world: a dynamic obstacle's velocity at its spawn.
    #[serde(default)]
    pub velocity: Option<[f64; 3]>,
}

impl ObstacleSpec {
    /// The obstacle as a model primitive (its frame: the obstacle's pose).
    pub fn kind(&self) -> crate::model::ShapeKind {
        use crate::model::ShapeKind;
        let r = self.radius.unwrap_or(0.0);
        let l = self.length.unwrap_or(0.0);
        match self.shape {
            ObstacleShape::Sphere => ShapeKind::Sphere { radius: r },
            ObstacleShape::Capsule => ShapeKind::Capsule {
                radius: r,
                length: l,
            },
            ObstacleShape::Cylinder => ShapeKind::Cylinder {
                radius: r,
                length: l,
            },
            ObstacleShape::Box => {
                let z = self.size.unwrap_or([0.0; 3]);
                ShapeKind::Box {
                    half: nalgebra::Vector3::new(z[0] / 2.0, z[1] / 2.0, z[2] / 2.0),
                }
            }
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    pub t: f64,
    #[serde(deserialize_with = "fixed::array")]
    pub xyz: [f64; 3],
}

/// Where a cup must end up: `limb`'s cup within `tolerance` of its start plus `offset`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CupAt {
    pub limb: String,
    #[serde(deserialize_with = "fixed::array")]
    pub offset: [f64; 3],
    pub tolerance: f64,
}

/// Pass/fail criteria. Every one given is judged; a run passes when all hold.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Criteria {
    /// m, largest distance of the body from its planned position
    pub max_body_drift: Option<f64>,
    /// deg, largest error of a worm joint from its servo setpoint
    pub max_tracking_error_deg: Option<f64>,
    /// These cups must never let go.
    pub cups_held: Option<Vec<String>>,
    /// No cup may let go.
    pub no_cup_lost: Option<Check>,
    /// At least one cup must let go (a scenario built to overload or peel a cup).
    pub expect_cup_lost: Option<Check>,
    pub cup_at: Option<Vec<CupAt>>,
    /// The scripted task must finish within the duration.
    pub task_complete: Option<Check>,
    /// Every obstacle spawns and vanishes within one physics step of its schedule.
    pub obstacles_on_schedule: Option<Check>,
    /// No worm joint stalls.
    pub no_stall: Option<Check>,
    /// `limb`'s cup face comes within `tolerance` of `target` during the run.
    pub cup_reaches: Option<CupReach>,
    /// No worm joint goes past a limit (by more than 0.1°).
    pub no_joint_limit: Option<Check>,
    /// The robot never touches an obstacle.
    pub no_collision: Option<Check>,
    /// m: the robot keeps at least this clearance from every obstacle all run.
    pub min_clearance: Option<f64>,
    /// m: every link but the cups keeps at least this from the floor and the wall all run
    /// (0: no link other than a cup touches a surface).
    pub surface_clearance: Option<f64>,
    /// At the end, these cups hold on the named surface within `tolerance` of `target`.
    pub cup_on: Option<Vec<CupOn>>,
    /// A cup that is not held may meet a surface only where it then attaches (within
    /// `near` m), and no faster than `max_speed` m/s along the surface normal; it may
    /// never strike an obstacle.
    pub cup_strikes: Option<CupStrikes>,
}

/// See [`Criteria::cup_strikes`].
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CupStrikes {
    pub max_speed: f64,
    #[serde(default = "default_strike_near")]
    pub near: f64,
}

fn default_strike_near() -> f64 {
    0.01
}

/// Where a cup must end up: attached to `surface` (`floor` or `wall`), its face within
/// `tolerance` (m) of `target` (world, m).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CupOn {
    pub limb: String,
    pub surface: String,
    #[serde(deserialize_with = "fixed::array")]
    pub target: [f64; 3],
    pub tolerance: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CupReach {
    pub limb: String,
    #[serde(deserialize_with = "fixed::array")]
    pub target: [f64; 3],
    pub tolerance: f64,
}

/// A criterion that is either judged or left out: `true` in the file. `false` would judge
/// nothing (a run could pass without the check being made), so it is bad input: the
/// TOML parser names its line and key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "bool")]
pub struct Check;

impl TryFrom<bool> for Check {
    type Error = &'static str;
    fn try_from(v: bool) -> std::result::Result<Check, Self::Error> {
        if v {
            Ok(Check)
        } else {
            Err("`false` would judge nothing: set it to `true`, or leave the criterion out")
        }
    }
}

impl Criteria {
    /// How many criteria the table judges (an empty list judges nothing).
    pub fn count(&self) -> usize {
        let listed = |v: &Option<Vec<_>>| v.as_ref().is_some_and(|l: &Vec<_>| !l.is_empty());
        [
            self.max_body_drift.is_some(),
            self.max_tracking_error_deg.is_some(),
            self.cups_held.as_ref().is_some_and(|l| !l.is_empty()),
            self.no_cup_lost.is_some(),
            self.expect_cup_lost.is_some(),
            self.cup_at.as_ref().is_some_and(|l| !l.is_empty()),
            self.task_complete.is_some(),
            self.obstacles_on_schedule.is_some(),
            self.no_stall.is_some(),
            self.cup_reaches.is_some(),
            self.no_joint_limit.is_some(),
            self.no_collision.is_some(),
            self.min_clearance.is_some(),
            self.surface_clearance.is_some(),
            listed(&self.cup_on),
            self.cup_strikes.is_some(),
        ]
        .iter()
        .filter(|b| **b)
        .count()
    }
}

/// A loaded, validated scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub path: PathBuf,
    pub text: String,
    pub name: String,
    pub description: String,
    pub seed: u64,
    pub duration: f64,
    /// s the run goes on once the task is done (None: the whole duration).
    pub end_after_done: Option<f64>,
    pub world: WorldSpec,
    pub robot: RobotSpec,
    /// The model sidecar path, resolved against the scenario's folder.
    pub model_path: PathBuf,
    pub sim: SimSpec,
    pub perception: PerceptionSpec,
    pub task: TaskSpec,
    pub obstacles: Vec<ObstacleSpec>,
    /// Pushes on robot links, in the file's order.
    pub disturbances: Vec<DisturbanceSpec>,
    pub criteria: Criteria,
    pub randomize: Option<RandomizeSpec>,
}

impl Scenario {
    /// The scenario as run with `seed`: every obstacle's `spawn_jitter` drawn, then every
    /// `[randomize]` item (a ChaCha8 stream of the seed, in a fixed order), so a scenario
    /// and a seed always give the same run.
    pub fn for_seed(&self, seed: u64) -> Scenario {
        self.draw(seed).0
    }

    /// The values `seed` draws from `[randomize]`.
    pub fn drawn(&self, seed: u64) -> Drawn {
        self.draw(seed).1
    }

    /// The model as run with `seed`: `[randomize]`'s cup-limit and drive-torque factors.
    pub fn model_for_seed(
        &self,
        model: &crate::model::RobotModel,
        seed: u64,
    ) -> crate::model::RobotModel {
        let d = self.drawn(seed);
        let mut m = model.clone();
        if let Some(k) = d.cup_limit_scale {
            m.cup.pull_off *= k;
            m.cup.shear *= k;
            m.cup.peel *= k;
        }
        if let Some(k) = d.drive_torque_scale {
            m.worm.drive_torque *= k;
        }
        m
    }

    fn draw(&self, seed: u64) -> (Scenario, Drawn) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x6f62_7374_6163_6c65);
        let mut sc = self.clone();
        for o in sc.obstacles.iter_mut() {
            let d = if o.spawn_jitter > 0.0 {
                rng.random_range(0.0..o.spawn_jitter)
            } else {
                0.0
            };
            o.spawn += d;
            if let Some(t) = o.despawn.as_mut() {
                *t += d;
            }
            o.spawn_jitter = 0.0;
        }
        let mut d = Drawn::default();
        let Some(r) = self.randomize.clone() else {
            return (sc, d);
        };
        let mut u = |range: Option<[f64; 2]>| -> Option<f64> {
            range.map(|[lo, hi]| {
                if hi > lo {
                    rng.random_range(lo..=hi)
                } else {
                    lo
                }
            })
        };
        d.obstacle_scale = u(r.obstacle_scale);
        d.spawn_delay = u(r.spawn_delay);
        d.position_offset = r
            .position_offset
            .map(|_| [0, 1, 2].map(|_| u(r.position_offset).unwrap_or(0.0)));
        d.velocity = r
            .velocity
            .map(|_| [0, 1, 2].map(|_| u(r.velocity).unwrap_or(0.0)));
        d.perception_latency = u(r.perception_latency);
        d.cup_limit_scale = u(r.cup_limit_scale);
        d.drive_torque_scale = u(r.drive_torque_scale);
        d.friction = u(r.friction);
        let shapes: Vec<Option<ObstacleShape>> = sc
            .obstacles
            .iter()
            .map(|_| {
                r.obstacle_shape
                    .as_ref()
                    .filter(|l| !l.is_empty())
                    .map(|l| l[rng.random_range(0..l.len())])
            })
            .collect();
        // Drawn after every older item, so that adding these keys left the other draws
        // of a seed as they were.
        d.moving = r.moving.map(|p| rng.random_bool(p.clamp(0.0, 1.0)));
        if d.moving == Some(false) {
            d.velocity = None;
        }
        d.wall_offset = r.wall_offset.map(|[lo, hi]| {
            if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                lo
            }
        });
        if let (Some(off), Some(w)) = (d.wall_offset, sc.world.wall.as_mut()) {
            let x0 = w.x;
            w.x += off;
            // What was on the wall stays on it.
            let on_wall = |x: f64| (x - x0).abs() < 1e-9;
            if let Some(c) = sc.task.climb.as_mut() {
                for m in c.moves.iter_mut().filter(|m| on_wall(m.target[0])) {
                    m.target[0] += off;
                }
            }
            if let Some(l) = sc.criteria.cup_on.as_mut() {
                for c in l.iter_mut().filter(|c| c.surface == "wall") {
                    c.target[0] += off;
                }
            }
        }
        for (o, shape) in sc.obstacles.iter_mut().zip(shapes) {
            if let Some(shape) = shape {
                let r0 = o
                    .radius
                    .or(o.size.map(|s| s[0].min(s[1]).min(s[2]) / 2.0))
                    .unwrap_or(0.02);
                match shape {
                    ObstacleShape::Sphere => {
                        o.radius = Some(r0);
                        o.size = None;
                        o.length = None;
                    }
                    ObstacleShape::Box => {
                        o.size = Some([2.0 * r0; 3]);
                        o.radius = None;
                        o.length = None;
                    }
                    ObstacleShape::Capsule | ObstacleShape::Cylinder => {
                        o.radius = Some(r0);
                        o.length = Some(2.0 * r0);
                        o.size = None;
                    }
                }
                o.shape = shape;
                d.obstacle_shape.push(format!("{shape:?}").to_lowercase());
            }
            if let Some(k) = d.obstacle_scale {
                o.radius = o.radius.map(|x| x * k);
                o.length = o.length.map(|x| x * k);
                o.size = o.size.map(|s| s.map(|x| x * k));
            }
            if let Some(dt) = d.spawn_delay {
                o.spawn += dt;
                if let Some(t) = o.despawn.as_mut() {
                    *t += dt;
                }
            }
            if let Some(off) = d.position_offset {
                let shift = |p: &mut [f64; 3]| {
                    for (x, dx) in p.iter_mut().zip(off) {
                        *x += dx;
                    }
                };
                shift(&mut o.xyz);
                for w in o.path.iter_mut() {
                    shift(&mut w.xyz);
                }
            }
            if let (Some(v), true) = (d.velocity, o.path.is_empty()) {
                let t = (sc.duration - o.spawn).max(1e-3);
                o.path = vec![
                    Waypoint { t: 0.0, xyz: o.xyz },
                    Waypoint {
                        t,
                        xyz: [
                            o.xyz[0] + v[0] * t,
                            o.xyz[1] + v[1] * t,
                            o.xyz[2] + v[2] * t,
                        ],
                    },
                ];
            }
            if let Some(f) = d.friction {
                o.friction = f;
            }
        }
        if let Some(l) = d.perception_latency {
            sc.perception.latency = l;
        }
        if let Some(f) = d.friction {
            sc.world.floor_friction = f;
            if let Some(w) = sc.world.wall.as_mut() {
                w.friction = f;
            }
        }
        (sc, d)
    }

    pub fn load(path: &Path) -> Result<Scenario> {
        let text = read_text(path, MAX_SCENARIO_BYTES)?;
        let sc = Scenario::parse(path, text)?;
        if !sc.model_path.is_file() {
            let v = Validator {
                path,
                text: &sc.text,
            };
            return Err(v.bad(
                "robot.model",
                format!("model file {} does not exist", sc.model_path.display()),
            ));
        }
        if let Some(c) = &sc.task.compliance {
            let rules = path.parent().unwrap_or(Path::new(".")).join(&c.rules);
            if !rules.is_file() {
                let v = Validator {
                    path,
                    text: &sc.text,
                };
                return Err(v.bad(
                    "task.compliance.rules",
                    format!("rule file {} does not exist", rules.display()),
                ));
            }
        }
        Ok(sc)
    }

    /// Parses and validates `text` as if read from `path`.
    pub fn parse(path: &Path, text: String) -> Result<Scenario> {
        steps::check(path, &text)?;
        let f: ScenarioFile = toml::from_str(&text).map_err(|e| toml_error(path, &text, &e))?;
        let v = Validator { path, text: &text };
        v.check(&f)?;
        let model_path = path.parent().unwrap_or(Path::new(".")).join(&f.robot.model);
        Ok(Scenario {
            path: path.to_path_buf(),
            name: f.name,
            description: f.description,
            seed: f.seed,
            duration: f.duration,
            end_after_done: f.end_after_done,
            world: f.world,
            robot: f.robot,
            model_path,
            sim: f.sim,
            perception: f.perception,
            task: f.task,
            obstacles: f.obstacle,
            disturbances: f.disturbance,
            criteria: f.criteria.unwrap_or_default(),
            randomize: f.randomize,
            text,
        })
    }

    /// Checks the scenario against the robot model it names: every limb it names is one
    /// of the model's, every disturbed link too (the rule file's bars are checked by
    /// `plan::config`).
    pub fn check_model(&self, model: &crate::model::RobotModel) -> Result<()> {
        let v = Validator {
            path: &self.path,
            text: &self.text,
        };
        for (i, d) in self.disturbances.iter().enumerate() {
            if model.link_id(&d.link).is_none() {
                return Err(v.bad(
                    &format!("disturbance[{i}].link"),
                    format!(
                        "'{}' is not a link of the model {}",
                        d.link,
                        model.urdf_path.display()
                    ),
                ));
            }
        }
        for l in ["a", "b", "c"] {
            if model.limb_id(l).is_none() {
                return Err(v.bad(
                    "robot.model",
                    format!(
                        "the model {} has no limb '{l}' (scenarios name limbs a, b and c)",
                        model.sidecar_path.display()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Limbs attached at the start (names).
    pub fn attached(&self) -> Vec<String> {
        self.robot
            .attached
            .clone()
            .unwrap_or_else(|| vec!["a".into(), "b".into(), "c".into()])
    }
}

pub use crate::error::{line_of, toml_error};

/// A number as an error message shows it: 1e308 as `1e308`, not as 309 digits.
fn num(v: f64) -> String {
    if v.is_finite() && v != 0.0 && (v.abs() >= 1e6 || v.abs() < 1e-4) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Checks of a scenario's values, each error naming the file, the key and its line.
pub struct Validator<'a> {
    path: &'a Path,
    text: &'a str,
}

impl<'a> Validator<'a> {
    /// The checks of `text`, read from `path`.
    pub fn new(path: &'a Path, text: &'a str) -> Validator<'a> {
        Validator { path, text }
    }
}

impl Validator<'_> {
    /// Bad input at `key`, with the line of the key when it can be found.
    pub fn bad(&self, key: &str, problem: impl Into<String>) -> crate::error::Error {
        let loc = match locate(self.text, key) {
            Some(l) => format!("line {l}: {key}"),
            None => key.to_string(),
        };
        BadInput::new(self.path, loc, problem).into()
    }

    pub fn finite(&self, key: &str, v: f64) -> Result<()> {
        if !v.is_finite() {
            return Err(self.bad(key, format!("must be a finite number, got {v}")));
        }
        Ok(())
    }

    pub fn positive(&self, key: &str, v: f64) -> Result<()> {
        self.finite(key, v)?;
        if v <= 0.0 {
            return Err(self.bad(key, format!("must be > 0, got {}", num(v))));
        }
        Ok(())
    }

    pub fn non_negative(&self, key: &str, v: f64) -> Result<()> {
        self.finite(key, v)?;
        if v < 0.0 {
            return Err(self.bad(key, format!("must be >= 0, got {}", num(v))));
        }
        Ok(())
    }

    /// A finite number in `[lo, hi]`.
    pub fn within(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
        self.finite(key, v)?;
        if v < lo || v > hi {
            return Err(self.bad(
                key,
                format!("must be in [{}, {}], got {}", num(lo), num(hi), num(v)),
            ));
        }
        Ok(())
    }

    /// A count in `1..=max` (every count has an upper bound: a count is memory and time).
    pub fn count(&self, key: &str, v: usize, max: usize) -> Result<()> {
        if v == 0 || v > max {
            return Err(self.bad(key, format!("must be in 1..={max}, got {v}")));
        }
        Ok(())
    }

    /// A list of at most `max` entries.
    pub fn list(&self, key: &str, len: usize, max: usize) -> Result<()> {
        if len > max {
            return Err(self.bad(key, format!("has {len} entries, at most {max} allowed")));
        }
        Ok(())
    }

    fn limb(&self, key: &str, name: &str) -> Result<()> {
        if !["a", "b", "c"].contains(&name) {
            return Err(self.bad(key, format!("'{name}' is not a limb (a, b or c)")));
        }
        Ok(())
    }

    /// The climb task (every climb planner uses it).
    fn climb(&self, f: &ScenarioFile) -> Result<()> {
        let c =
            f.task.climb.as_ref().ok_or_else(|| {
                self.bad("task.climb", "the two-grade planner needs a climb task")
            })?;
        if c.moves.is_empty() {
            return Err(self.bad("task.climb.move", "has no move"));
        }
        self.list("task.climb.move", c.moves.len(), limits::LIST)?;
        for (i, m) in c.moves.iter().enumerate() {
            self.limb(&format!("task.climb.move[{i}].limb"), &m.limb)?;
            for (k, v) in m.target.iter().enumerate() {
                self.finite(&format!("task.climb.move[{i}].target[{k}]"), *v)?;
            }
        }
        Ok(())
    }

    fn check(&self, f: &ScenarioFile) -> Result<()> {
        if f.name.trim().is_empty() {
            return Err(self.bad("name", "must not be empty"));
        }
        if !f
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(self.bad(
                "name",
                "may hold only letters, digits, '_' and '-' (it names the log file)",
            ));
        }
        if f.name.len() > 100 {
            return Err(self.bad("name", "is longer than 100 characters"));
        }
        self.positive("duration", f.duration)?;
        if f.duration > limits::DURATION {
            return Err(self.bad(
                "duration",
                format!(
                    "{} s is longer than the {} s a run may last",
                    f.duration,
                    limits::DURATION
                ),
            ));
        }
        if let Some(h) = f.end_after_done {
            self.within("end_after_done", h, 0.0, f.duration)?;
        }
        for (i, g) in f.world.gravity.iter().enumerate() {
            self.finite(&format!("world.gravity[{i}]"), *g)?;
        }
        let g = f.world.gravity.iter().map(|g| g * g).sum::<f64>().sqrt();
        if g == 0.0 || g > limits::GRAVITY {
            return Err(self.bad(
                "world.gravity",
                format!(
                    "its magnitude {} m/s² must be above 0 and at most {} m/s²",
                    num(g),
                    limits::GRAVITY
                ),
            ));
        }
        self.within(
            "world.floor_friction",
            f.world.floor_friction,
            0.0,
            limits::FRICTION,
        )?;
        if let Some(w) = &f.world.wall {
            for (k, v) in [("x", w.x), ("height", w.height), ("width", w.width)] {
                self.positive(&format!("world.wall.{k}"), v)?;
                self.within(&format!("world.wall.{k}"), v, 0.0, limits::DISTANCE)?;
            }
            self.within("world.wall.friction", w.friction, 0.0, limits::FRICTION)?;
        }
        for (i, v) in f.robot.base_xy.iter().enumerate() {
            let d = limits::DISTANCE;
            self.within(&format!("robot.base_xy[{i}]"), *v, -d, d)?;
        }
        self.finite("robot.base_yaw_deg", f.robot.base_yaw_deg)?;
        self.finite("robot.stance_hip_pitch_deg", f.robot.stance_hip_pitch_deg)?;
        self.finite("robot.stance_knee_deg", f.robot.stance_knee_deg)?;
        for (i, v) in f.robot.stance_hip_yaw_deg.iter().enumerate() {
            self.finite(&format!("robot.stance_hip_yaw_deg[{i}]"), *v)?;
        }
        if let Some(a) = &f.robot.attached {
            for (i, l) in a.iter().enumerate() {
                self.limb(&format!("robot.attached[{i}]"), l)?;
            }
            if let Some((i, l)) = a.iter().enumerate().find(|(i, l)| a[..*i].contains(l)) {
                return Err(self.bad(
                    &format!("robot.attached[{i}]"),
                    format!("'{l}' is listed twice"),
                ));
            }
            if a.len() < 2 {
                return Err(self.bad("robot.attached", "at least two cups must hold at the start"));
            }
        }
        self.positive("sim.dt", f.sim.dt)?;
        if f.sim.dt < limits::MIN_DT {
            return Err(self.bad(
                "sim.dt",
                format!(
                    "{} s is finer than the {} s allowed",
                    f.sim.dt,
                    limits::MIN_DT
                ),
            ));
        }
        if f.sim.dt > 0.01 {
            return Err(self.bad(
                "sim.dt",
                format!(
                    "{} s is too coarse for this robot (at most 0.01 s)",
                    f.sim.dt
                ),
            ));
        }
        self.positive("sim.control_rate", f.sim.control_rate)?;
        if f.sim.control_rate < limits::MIN_CONTROL_RATE {
            return Err(self.bad(
                "sim.control_rate",
                format!(
                    "{} Hz is below the {} Hz allowed (the planner and the servos act only at control ticks)",
                    num(f.sim.control_rate),
                    limits::MIN_CONTROL_RATE
                ),
            ));
        }
        let ratio = 1.0 / (f.sim.dt * f.sim.control_rate);
        if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-6 {
            return Err(self.bad("sim.control_rate", format!("the control period must be a whole number of physics steps (dt {} s, rate {} Hz)", f.sim.dt, f.sim.control_rate)));
        }
        if f.sim.solver_iterations == 0 || f.sim.solver_iterations > 64 {
            return Err(self.bad(
                "sim.solver_iterations",
                format!("must be 1..=64, got {}", f.sim.solver_iterations),
            ));
        }
        // The run's first control tick is at 0 s; a run shorter than one control period
        // would never see a second one.
        let period = 1.0 / f.sim.control_rate;
        if f.duration < period {
            return Err(self.bad(
                "duration",
                format!(
                    "{} s is shorter than one control period ({period} s at {} Hz)",
                    f.duration, f.sim.control_rate
                ),
            ));
        }
        self.within("perception.latency", f.perception.latency, 0.0, f.duration)?;
        let p = &f.perception;
        self.within(
            "perception.prediction_horizon",
            p.prediction_horizon,
            0.0,
            60.0,
        )?;
        self.list(
            "perception.prediction_samples",
            p.prediction_samples,
            limits::PREDICTION_SAMPLES,
        )?;
        self.within(
            "perception.replan_distance",
            p.replan_distance,
            0.0,
            limits::SIZE,
        )?;
        self.within("task.plan_budget", f.task.plan_budget, 1e-3, 3600.0)?;
        self.within("task.drift_limit", f.task.drift_limit, 0.0, limits::SIZE)?;
        self.within(
            "task.attach_tolerance",
            f.task.attach_tolerance,
            0.0,
            limits::SIZE,
        )?;
        self.list("task.step", f.task.step.len(), limits::LIST)?;
        self.list("obstacle", f.obstacle.len(), limits::LIST)?;
        self.list("disturbance", f.disturbance.len(), limits::LIST)?;
        for (i, d) in f.disturbance.iter().enumerate() {
            let k = format!("disturbance[{i}]");
            if d.link.trim().is_empty() {
                return Err(self.bad(&format!("{k}.link"), "names no link"));
            }
            self.within(&format!("{k}.start"), d.start, 0.0, f.duration)?;
            self.within(&format!("{k}.duration"), d.duration, f.sim.dt, f.duration)?;
            for (j, v) in d.force.iter().enumerate() {
                self.within(
                    &format!("{k}.force[{j}]"),
                    *v,
                    -limits::FORCE,
                    limits::FORCE,
                )?;
            }
            for (j, v) in d.torque.iter().enumerate() {
                self.within(
                    &format!("{k}.torque[{j}]"),
                    *v,
                    -limits::FORCE,
                    limits::FORCE,
                )?;
            }
        }
        match f.task.planner.as_str() {
            "script" => {
                if f.task.step.is_empty() {
                    return Err(self.bad("task", "has no step"));
                }
            }
            "progressive_ga" | "vsga" | "rrt_connect" => {
                if f.task.reach.is_none() && f.task.climb.is_some() {
                    self.climb(f)?;
                } else {
                    let r = f.task.reach.as_ref().ok_or_else(|| {
                        self.bad(
                            "task.reach",
                            "the GA and RRT-Connect planners need a reach task or a climb task",
                        )
                    })?;
                    self.limb("task.reach.limb", &r.limb)?;
                    for (i, v) in r.target.iter().enumerate() {
                        self.finite(&format!("task.reach.target[{i}]"), *v)?;
                    }
                    self.positive("task.reach.tolerance", r.tolerance)?;
                    self.finite("task.reach.balance_margin", r.balance_margin)?;
                }
            }
            "two_grade" => {
                self.climb(f)?;
                if f.task.compliance.is_none() {
                    return Err(self.bad(
                        "task.compliance",
                        "the two-grade planner needs [task.compliance] rules = \"<file>\"",
                    ));
                }
            }
            other => {
                return Err(self.bad(
                    "task.planner",
                    format!(
                    "unknown planner '{other}' (available: script, progressive_ga, vsga, rrt_connect, two_grade)"
                ),
                ));
            }
        }
        // A step's duration or timeout: at least one control period, at most a run.
        let step_time = |key: String, v: f64| -> Result<()> {
            self.positive(&key, v)?;
            self.within(&key, v, period, limits::DURATION)
        };
        let size = limits::SIZE;
        for (i, s) in f.task.step.iter().enumerate() {
            let k = format!("task.step[{i}]");
            match s {
                Step::Hold { duration } => step_time(format!("{k}.duration"), *duration)?,
                Step::ShiftBody {
                    duration,
                    by,
                    unload,
                    center,
                    margin,
                } => {
                    step_time(format!("{k}.duration"), *duration)?;
                    self.within(&format!("{k}.margin"), *margin, -size, size)?;
                    let n = by.is_some() as u8 + unload.is_some() as u8 + *center as u8;
                    if n != 1 {
                        return Err(self.bad(
                            &k,
                            "shift_body needs exactly one of `by`, `unload` or `center = true`",
                        ));
                    }
                    if let Some(b) = by {
                        for (j, v) in b.iter().enumerate() {
                            self.within(&format!("{k}.by[{j}]"), *v, -size, size)?;
                        }
                    }
                    if let Some(l) = unload {
                        self.limb(&format!("{k}.unload"), l)?;
                    }
                }
                Step::Release { limb } => self.limb(&format!("{k}.limb"), limb)?,
                Step::Swing {
                    limb,
                    by,
                    lift,
                    duration,
                } => {
                    self.limb(&format!("{k}.limb"), limb)?;
                    step_time(format!("{k}.duration"), *duration)?;
                    self.positive(&format!("{k}.lift"), *lift)?;
                    self.within(&format!("{k}.lift"), *lift, 0.0, size)?;
                    for (j, v) in by.iter().enumerate() {
                        self.within(&format!("{k}.by[{j}]"), *v, -size, size)?;
                    }
                }
                Step::Attach { limb, timeout } => {
                    self.limb(&format!("{k}.limb"), limb)?;
                    step_time(format!("{k}.timeout"), *timeout)?;
                }
            }
        }
        let mut last_spawn = f64::NEG_INFINITY;
        let mut names = std::collections::HashSet::new();
        for (i, o) in f.obstacle.iter().enumerate() {
            let k = format!("obstacle[{i}]");
            if o.name.is_empty() || !names.insert(o.name.as_str()) {
                return Err(self.bad(
                    &format!("{k}.name"),
                    format!("'{}' is empty or used twice", o.name),
                ));
            }
            self.non_negative(&format!("{k}.spawn"), o.spawn)?;
            self.non_negative(&format!("{k}.spawn_jitter"), o.spawn_jitter)?;
            if o.spawn < last_spawn {
                return Err(self.bad(&format!("{k}.spawn"), format!("{} s is earlier than the obstacle before it ({last_spawn} s): the schedule must be in time order", o.spawn)));
            }
            last_spawn = o.spawn;
            if o.spawn > f.duration {
                return Err(self.bad(
                    &format!("{k}.spawn"),
                    format!(
                        "{} s is after the end of the run ({} s)",
                        o.spawn, f.duration
                    ),
                ));
            }
            // The latest spawn a seed can draw: the jitter and [randomize]'s spawn delay
            // must keep it inside the run, or the obstacle silently never appears.
            let delay = f
                .randomize
                .as_ref()
                .and_then(|r| r.spawn_delay)
                .map_or(0.0, |[_, hi]| hi.max(0.0));
            if o.spawn + o.spawn_jitter + delay > f.duration {
                let key = if o.spawn_jitter > 0.0 || delay == 0.0 {
                    format!("{k}.spawn_jitter")
                } else {
                    "randomize.spawn_delay".to_string()
                };
                return Err(self.bad(
                    &key,
                    format!(
                        "spawn {} s + spawn_jitter {} s + the largest [randomize] spawn_delay {} s is after the end of the run ({} s): a seed could draw a spawn that never happens",
                        num(o.spawn), num(o.spawn_jitter), num(delay), f.duration
                    ),
                ));
            }
            if let Some(d) = o.despawn {
                self.within(&format!("{k}.despawn"), d, 0.0, limits::DURATION)?;
                if d <= o.spawn {
                    return Err(self.bad(
                        &format!("{k}.despawn"),
                        format!("{d} s is not after the spawn time {} s", o.spawn),
                    ));
                }
            }
            match o.shape {
                ObstacleShape::Sphere => {
                    let r = o.radius.ok_or_else(|| {
                        self.bad(&format!("{k}.radius"), "a sphere needs `radius`")
                    })?;
                    self.positive(&format!("{k}.radius"), r)?;
                    self.within(&format!("{k}.radius"), r, limits::MIN_SIZE, limits::SIZE)?;
                }
                ObstacleShape::Capsule | ObstacleShape::Cylinder => {
                    let what = format!("{:?}", o.shape).to_lowercase();
                    let r = o.radius.ok_or_else(|| {
                        self.bad(&format!("{k}.radius"), format!("a {what} needs `radius`"))
                    })?;
                    self.positive(&format!("{k}.radius"), r)?;
                    self.within(&format!("{k}.radius"), r, limits::MIN_SIZE, limits::SIZE)?;
                    let l = o.length.ok_or_else(|| {
                        self.bad(&format!("{k}.length"), format!("a {what} needs `length`"))
                    })?;
                    self.positive(&format!("{k}.length"), l)?;
                    self.within(&format!("{k}.length"), l, limits::MIN_SIZE, limits::SIZE)?;
                }
                ObstacleShape::Box => {
                    let s = o
                        .size
                        .ok_or_else(|| self.bad(&format!("{k}.size"), "a box needs `size`"))?;
                    for (j, v) in s.iter().enumerate() {
                        self.positive(&format!("{k}.size[{j}]"), *v)?;
                        self.within(
                            &format!("{k}.size[{j}]"),
                            *v,
                            limits::MIN_SIZE,
                            limits::SIZE,
                        )?;
                    }
                }
            }
            if let Some(m) = o.mass {
                self.positive(&format!("{k}.mass"), m)?;
                self.within(&format!("{k}.mass"), m, 0.0, limits::MASS)?;
                if !o.path.is_empty() {
                    return Err(self.bad(
                        &format!("{k}.mass"),
                        "a dynamic obstacle (with `mass`) moves by physics: it takes no `path`",
                    ));
                }
            }
            if let Some(v) = o.velocity {
                if o.mass.is_none() {
                    return Err(self.bad(
                        &format!("{k}.velocity"),
                        "only a dynamic obstacle (with `mass`) has a starting `velocity`",
                    ));
                }
                for (j, x) in v.iter().enumerate() {
                    self.within(
                        &format!("{k}.velocity[{j}]"),
                        *x,
                        -limits::SPEED,
                        limits::SPEED,
                    )?;
                }
            }
            let d = limits::DISTANCE;
            for (j, v) in o.xyz.iter().enumerate() {
                self.within(&format!("{k}.xyz[{j}]"), *v, -d, d)?;
            }
            for (j, v) in o.rpy_deg.iter().enumerate() {
                self.finite(&format!("{k}.rpy_deg[{j}]"), *v)?;
            }
            self.within(&format!("{k}.friction"), o.friction, 0.0, limits::FRICTION)?;
            self.list(&format!("{k}.path"), o.path.len(), limits::LIST)?;
            let mut last_t = f64::NEG_INFINITY;
            for (j, w) in o.path.iter().enumerate() {
                let wk = format!("{k}.path[{j}].t");
                self.within(&wk, w.t, 0.0, limits::DURATION)?;
                if w.t <= last_t {
                    return Err(self.bad(
                        &wk,
                        format!("{} s is not after the waypoint before it ({last_t} s)", w.t),
                    ));
                }
                last_t = w.t;
                for (m, v) in w.xyz.iter().enumerate() {
                    self.within(&format!("{k}.path[{j}].xyz[{m}]"), *v, -d, d)?;
                }
            }
        }
        let c = f.criteria.as_ref().ok_or_else(|| {
            self.bad(
                "criteria",
                "missing: a scenario without pass/fail criteria would pass trivially",
            )
        })?;
        if c.count() == 0 {
            return Err(self.bad(
                "criteria",
                "is empty: a scenario without pass/fail criteria would pass trivially",
            ));
        }
        for (k, n) in [
            ("cups_held", c.cups_held.as_ref().map_or(0, |l| l.len())),
            ("cup_at", c.cup_at.as_ref().map_or(0, |l| l.len())),
            ("cup_on", c.cup_on.as_ref().map_or(0, |l| l.len())),
        ] {
            self.list(&format!("criteria.{k}"), n, limits::LIST)?;
        }
        if let Some(v) = c.max_body_drift {
            self.positive("criteria.max_body_drift", v)?;
        }
        if let Some(v) = c.cup_strikes {
            self.positive("criteria.cup_strikes.max_speed", v.max_speed)?;
            self.positive("criteria.cup_strikes.near", v.near)?;
        }
        if let Some(v) = c.max_tracking_error_deg {
            self.positive("criteria.max_tracking_error_deg", v)?;
        }
        if let Some(l) = &c.cups_held {
            for (i, n) in l.iter().enumerate() {
                self.limb(&format!("criteria.cups_held[{i}]"), n)?;
            }
        }
        if let Some(l) = &c.cup_at {
            for (i, a) in l.iter().enumerate() {
                self.limb(&format!("criteria.cup_at[{i}].limb"), &a.limb)?;
                self.positive(&format!("criteria.cup_at[{i}].tolerance"), a.tolerance)?;
                for (j, v) in a.offset.iter().enumerate() {
                    self.finite(&format!("criteria.cup_at[{i}].offset[{j}]"), *v)?;
                }
            }
        }
        if let Some(r) = &f.randomize {
            // Each range within bounds, so that a draw is a sane number (and `hi - lo`
            // cannot overflow to infinity).
            for (k, v, lo, max) in [
                ("obstacle_scale", r.obstacle_scale, Some(0.0), limits::SCALE),
                ("spawn_delay", r.spawn_delay, Some(0.0), f.duration),
                ("position_offset", r.position_offset, None, limits::DISTANCE),
                ("velocity", r.velocity, None, limits::SPEED),
                (
                    "perception_latency",
                    r.perception_latency,
                    Some(0.0),
                    f.duration,
                ),
                (
                    "cup_limit_scale",
                    r.cup_limit_scale,
                    Some(0.0),
                    limits::SCALE,
                ),
                (
                    "drive_torque_scale",
                    r.drive_torque_scale,
                    Some(0.0),
                    limits::SCALE,
                ),
                ("friction", r.friction, Some(0.0), limits::FRICTION),
                ("wall_offset", r.wall_offset, None, limits::DISTANCE),
            ] {
                if let Some([a, b]) = v {
                    let key = format!("randomize.{k}");
                    self.within(&key, a, -max, max)?;
                    self.within(&key, b, -max, max)?;
                    if b < a {
                        return Err(self.bad(&key, format!("range [{a}, {b}] is reversed")));
                    }
                    if lo.is_some_and(|lo| a < lo || (a == lo && k.ends_with("scale"))) {
                        return Err(self.bad(&key, format!("range [{a}, {b}] must be above 0")));
                    }
                    if k.ends_with("scale") && a < limits::MIN_SCALE {
                        return Err(self.bad(
                            &key,
                            format!(
                                "range [{a}, {b}]: a factor must be at least {}",
                                limits::MIN_SCALE
                            ),
                        ));
                    }
                }
            }
            if let Some(p) = r.moving {
                self.within("randomize.moving", p, 0.0, 1.0)?;
                if r.velocity.is_none() {
                    return Err(self.bad(
                        "randomize.moving",
                        "is the probability of moving at the drawn velocity: give randomize.velocity too",
                    ));
                }
            }
            if r.wall_offset.is_some() && f.world.wall.is_none() {
                return Err(self.bad("randomize.wall_offset", "the scenario has no [world.wall]"));
            }
            if let Some(l) = &r.obstacle_shape {
                if l.is_empty() {
                    return Err(self.bad("randomize.obstacle_shape", "the list is empty"));
                }
                self.list("randomize.obstacle_shape", l.len(), limits::LIST)?;
            }
        }
        if let Some(v) = c.min_clearance {
            self.non_negative("criteria.min_clearance", v)?;
        }
        if let Some(v) = c.surface_clearance {
            self.non_negative("criteria.surface_clearance", v)?;
        }
        if let Some(l) = &c.cup_on {
            for (i, a) in l.iter().enumerate() {
                self.limb(&format!("criteria.cup_on[{i}].limb"), &a.limb)?;
                self.positive(&format!("criteria.cup_on[{i}].tolerance"), a.tolerance)?;
                for (j, v) in a.target.iter().enumerate() {
                    self.finite(&format!("criteria.cup_on[{i}].target[{j}]"), *v)?;
                }
                if a.surface != "floor" && a.surface != "wall" {
                    return Err(self.bad(
                        &format!("criteria.cup_on[{i}].surface"),
                        format!("'{}' is not floor or wall", a.surface),
                    ));
                }
            }
        }
        if let Some(r) = &c.cup_reaches {
            self.limb("criteria.cup_reaches.limb", &r.limb)?;
            self.positive("criteria.cup_reaches.tolerance", r.tolerance)?;
            for (i, v) in r.target.iter().enumerate() {
                self.finite(&format!("criteria.cup_reaches.target[{i}]"), *v)?;
            }
        }
        if c.no_cup_lost.is_some() && c.expect_cup_lost.is_some() {
            return Err(self.bad(
                "criteria.expect_cup_lost",
                "contradicts criteria.no_cup_lost: no run could pass",
            ));
        }
        Ok(())
    }
}

/// Best-effort line of a dotted key path such as `obstacle[1].size[0]` in TOML text:
/// finds the n-th `[[obstacle]]` (or `[obstacle]`) header, then the key after it.
fn locate(text: &str, key: &str) -> Option<usize> {
    let mut start_line = 0usize;
    let parts: Vec<&str> = key.split('.').collect();
    let lines: Vec<&str> = text.lines().collect();
    let mut section = String::new();
    for (pi, part) in parts.iter().enumerate() {
        let (name, idx) = match part.find('[') {
            Some(b) => (
                &part[..b],
                part[b + 1..part.find(']')?].parse::<usize>().ok(),
            ),
            None => (*part, None),
        };
        if !section.is_empty() {
            section.push('.');
        }
        section.push_str(name);
        let last = pi + 1 == parts.len();
        if let (Some(i), false) = (idx, last) {
            // An array of tables: find its i-th header.
            let header = format!("[[{section}]]");
            let mut seen = 0;
            let mut found = None;
            for (ln, l) in lines.iter().enumerate().skip(start_line) {
                if l.trim() == header {
                    if seen == i {
                        found = Some(ln);
                        break;
                    }
                    seen += 1;
                }
            }
            start_line = found? + 1;
            section.clear();
        } else if !last {
            let header = format!("[{section}]");
            if let Some(ln) = lines
                .iter()
                .skip(start_line)
                .position(|l| l.trim() == header)
            {
                start_line += ln + 1;
                section.clear();
            }
        } else {
            for (ln, l) in lines.iter().enumerate().skip(start_line) {
                let t = l.trim_start();
                if t.starts_with(name) && t[name.len()..].trim_start().starts_with('=') {
                    return Some(ln + 1);
                }
                if ln > start_line && t.starts_with('[') && section.is_empty() {
                    break;
                }
            }
            return if start_line > 0 {
                Some(start_line)
            } else {
                None
            };
        }
    }
    None
}

fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}
fn default_friction() -> f64 {
    0.8
}
fn default_wall_x() -> f64 {
    0.30
}
fn default_wall_height() -> f64 {
    1.0
}
fn default_wall_width() -> f64 {
    2.0
}
fn default_stance_pitch() -> f64 {
    20.0
}
fn default_stance_knee() -> f64 {
    -120.0
}
fn default_dt() -> f64 {
    0.001
}
fn default_control_rate() -> f64 {
    100.0
}
fn default_iterations() -> usize {
    1
}
fn default_latency() -> f64 {
    0.1
}
fn default_drift_limit() -> f64 {
    0.02
}

fn default_attach_tolerance() -> f64 {
    0.01
}

fn default_plan_budget() -> f64 {
    5.0
}

fn default_planner() -> String {
    "script".into()
}
fn default_lift() -> f64 {
    0.03
}
