//! Scenario files (`worlds/*.toml`): the world, the robot's start, the task, the
//! obstacle schedule and the pass/fail criteria. Parsed strictly, validated, then
//! immutable.

mod criteria;
mod defaults;
use defaults::*;
mod disturbance;
pub mod external;
mod obstacle;
pub use criteria::{Check, Criteria, CupAt, CupOn, CupReach, CupStrikes};
pub use obstacle::{ObstacleShape, ObstacleSpec, Waypoint};
pub mod fixed;
mod planning;
pub use planning::{PlanningClock, PlanningSpec};
mod randomize;
pub use randomize::{Drawn, RandomizeSpec};
mod steps;
mod validate;
mod validate_criteria;
mod validate_items;
pub use validate::Validator;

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
    /// s: once the task has failed (the planner gave up, a holding cup was lost) the
    /// run goes on this long and ends; its verdict is a fail whatever follows. Absent:
    /// the run lasts the whole duration.
    #[serde(default)]
    end_after_fail: Option<f64>,
    #[serde(default)]
    world: WorldSpec,
    robot: RobotSpec,
    #[serde(default)]
    sim: SimSpec,
    #[serde(default)]
    perception: PerceptionSpec,
    #[serde(default)]
    planning: PlanningSpec,
    task: TaskSpec,
    #[serde(default)]
    obstacle: Vec<ObstacleSpec>,
    #[serde(default)]
    disturbance: Vec<DisturbanceSpec>,
    criteria: Option<Criteria>,
    #[serde(default)]
    randomize: Option<RandomizeSpec>,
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
    /// The body a rigid body of its own; each leg a multibody rooted at its coxa (hip
    /// pitch, knee, the three ankle axes and the cup), joined to the body by its hip yaw
    /// as an impulse joint with a position motor (README "Speed", articulation table).
    PerLeg,
    /// Each leg whose cup holds a multibody rooted at its cup (a fixed body while held:
    /// ankle axes, knee, hip pitch); the free legs a multibody rooted at the body; the body
    /// a rigid body joined to each held leg's coxa by its hip yaw, an impulse joint with a
    /// position motor. Rebuilt at every grip and release (issue 27,
    /// docs/results/2026-12-22-physics.md).
    CupRooted,
}

impl Articulation {
    /// The name a scenario file gives it (`[sim] articulation`).
    pub fn name(self) -> &'static str {
        match self {
            Articulation::Multibody => "multibody",
            Articulation::Hybrid => "hybrid",
            Articulation::Impulse => "impulse",
            Articulation::PerLeg => "per_leg",
            Articulation::CupRooted => "cup_rooted",
        }
    }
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
    #[serde(default)]
    pub external: Option<external::ExternalSpec>,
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
    /// s the run goes on once the task has failed (None: the whole duration).
    pub end_after_fail: Option<f64>,
    pub world: WorldSpec,
    pub robot: RobotSpec,
    /// The model sidecar path, resolved against the scenario's folder.
    pub model_path: PathBuf,
    pub sim: SimSpec,
    pub perception: PerceptionSpec,
    pub planning: PlanningSpec,
    pub task: TaskSpec,
    pub obstacles: Vec<ObstacleSpec>,
    /// Pushes on robot links, in the file's order.
    pub disturbances: Vec<DisturbanceSpec>,
    pub criteria: Criteria,
    pub randomize: Option<RandomizeSpec>,
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Scenario> {
        let text = read_text(path, MAX_SCENARIO_BYTES)?;
        let sc = Scenario::parse(path, text)?;
        let v = Validator::new(path, &sc.text);
        input_file(&v, "robot.model", "model file", &sc.model_path)?;
        if let Some(c) = &sc.task.compliance {
            let rules = path.parent().unwrap_or(Path::new(".")).join(&c.rules);
            input_file(&v, "task.compliance.rules", "rule file", &rules)?;
        }
        Ok(sc)
    }

    /// Parses and validates `text` as if read from `path`.
    pub fn parse(path: &Path, text: String) -> Result<Scenario> {
        steps::check(path, &text)?;
        let f: ScenarioFile = toml::from_str(&text).map_err(|e| toml_error(path, &text, &e))?;
        let v = Validator::new(path, &text);
        v.check(&f)?;
        let model_path = path.parent().unwrap_or(Path::new(".")).join(&f.robot.model);
        Ok(Scenario {
            path: path.to_path_buf(),
            name: f.name,
            description: f.description,
            seed: f.seed,
            duration: f.duration,
            end_after_done: f.end_after_done,
            end_after_fail: f.end_after_fail,
            world: f.world,
            robot: f.robot,
            model_path,
            sim: f.sim,
            perception: f.perception,
            planning: f.planning,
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
        let v = Validator::new(&self.path, &self.text);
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
        // The start stance: every worm joint inside its limits (a stance past them
        // starts the physics in a violated limit, which blows up or is infeasible).
        for limb in &model.limbs {
            // `stance_hip_yaw_deg` lists limbs a, b, c.
            let Some(li) = ["a", "b", "c"].iter().position(|n| *n == limb.name) else {
                continue;
            };
            let stance = [
                (
                    format!("robot.stance_hip_yaw_deg[{li}]"),
                    self.robot.stance_hip_yaw_deg[li],
                    limb.worm[0],
                ),
                (
                    "robot.stance_hip_pitch_deg".to_string(),
                    self.robot.stance_hip_pitch_deg,
                    limb.worm[1],
                ),
                (
                    "robot.stance_knee_deg".to_string(),
                    self.robot.stance_knee_deg,
                    limb.worm[2],
                ),
            ];
            for (key, deg, j) in stance {
                let jt = &model.joints[j];
                let (lo, hi) = (jt.lower.to_degrees(), jt.upper.to_degrees());
                if !(lo..=hi).contains(&deg) {
                    return Err(v.bad(
                        &key,
                        format!(
                            "{} deg is outside joint '{}''s limits [{:.1}, {:.1}] deg ({})",
                            validate::num(deg),
                            jt.name,
                            lo,
                            hi,
                            model.urdf_path.display()
                        ),
                    ));
                }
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

/// A file a scenario names (`key`): it must exist and be a regular file (not a folder, a
/// device or a FIFO, which would block or be read without end).
fn input_file(v: &Validator, key: &str, what: &str, file: &Path) -> Result<()> {
    let problem = match std::fs::metadata(file) {
        Err(_) => "does not exist",
        Ok(m) if m.is_dir() => "is a folder, not a file",
        Ok(m) if !m.is_file() => "is not a regular file (a device or FIFO)",
        Ok(_) => return Ok(()),
    };
    Err(v.bad(key, format!("{what} {} {problem}", file.display())))
}

pub use crate::error::{line_of, toml_error};
