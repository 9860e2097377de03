//! `[criteria]`: what a run is judged on.

use super::*;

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
    /// s: a cup that meets a surface within `near` of where it was held, at most this
    /// long after it let go there (and no faster than `max_speed`), is leaving its
    /// foothold, not striking (a cup released after a re-grip settles back onto the
    /// spot it left, 16 ms later at 22-41 mm/s with no impulse).
    #[serde(default = "default_lift_off")]
    pub lift_off: f64,
}

fn default_strike_near() -> f64 {
    0.01
}

fn default_lift_off() -> f64 {
    0.5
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
