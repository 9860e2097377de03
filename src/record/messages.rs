//! trilimb's own message types. Their JSON schemas are generated from these types, so
//! what is written and what the schema says cannot drift apart.

use super::foxglove::Time;
use crate::verdict::Verdict;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// `std_msgs/String`: the URDF on `/robot_description`.
#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
pub struct StringMessage {
    pub data: String,
}

/// Every joint's state at a control tick (model joint order).
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct JointStates {
    pub timestamp: Time,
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

/// One cup's state and load against its holding limits.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct CupMessage {
    pub limb: String,
    /// free, armed, attaching, attached, lost
    pub state: String,
    pub surface: Option<String>,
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

#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct Cups {
    pub timestamp: Time,
    pub cups: Vec<CupMessage>,
}

/// The smallest robot–obstacle distance; all null when no obstacle is present.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct Clearance {
    pub timestamp: Time,
    /// m
    pub min_distance: Option<f64>,
    pub link: Option<String>,
    pub obstacle: Option<String>,
}

#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct CriterionMessage {
    pub name: String,
    pub passed: bool,
    pub measured: String,
    pub expected: String,
}

/// The verdict, once, at the end of the run.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct VerdictMessage {
    pub timestamp: Time,
    /// pass, fail, physics_diverged, interrupted, timeout
    pub status: String,
    pub passed: bool,
    pub reason: Option<String>,
    pub criteria: Vec<CriterionMessage>,
}

impl VerdictMessage {
    pub fn new(timestamp: Time, v: &Verdict) -> VerdictMessage {
        VerdictMessage {
            timestamp,
            status: serde_json::to_value(v.status)
                .ok()
                .and_then(|s| s.as_str().map(str::to_string))
                .unwrap_or_default(),
            passed: v.passed(),
            reason: v.reason.clone(),
            criteria: v
                .criteria
                .iter()
                .map(|c| CriterionMessage {
                    name: c.name.clone(),
                    passed: c.passed,
                    measured: c.measured.clone(),
                    expected: c.expected.clone(),
                })
                .collect(),
        }
    }
}

/// One tick of the second grade (Method B, virtual compliance) on `/compliance`.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct ComplianceMessage {
    pub timestamp: Time,
    /// Virtual bar torques T1 (shank), T2 (thigh), T3 (coxa), eq. 13 (1/mm)
    pub torque: [f64; 3],
    /// Resultant repulsive forces F1-F3, eq. 14 (1/mm²)
    pub force: [f64; 3],
    /// Rules with a non-zero firing strength
    pub fired: Vec<FiredRule>,
    /// Defuzzified outputs Δθ3..Δθ7 (deg per control tick, + = toward clearance)
    pub dtheta: [f64; 5],
    /// Applied to the moving limb's hip yaw, hip pitch, knee (rad)
    pub dq: [f64; 3],
}

#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct FiredRule {
    pub rule: String,
    pub strength: f64,
}

/// The objective configuration the first grade of Method B found, on `/plan/objective`.
#[derive(Debug, Clone, Serialize, JsonSchema)]
pub struct ObjectiveMessage {
    pub timestamp: Time,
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
