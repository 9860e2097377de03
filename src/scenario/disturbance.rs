//! Disturbances (`[[disturbance]]`): a force and a torque on a named robot link over a time
//! window — a push, or (force × duration) an impulse. What a real cup stance must survive,
//! or lose to.

use serde::Deserialize;

/// One disturbance of the schedule.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSpec {
    /// The robot link pushed (a link of the model, e.g. `base_link`, `a_shank`).
    pub link: String,
    /// s: when it starts.
    pub start: f64,
    /// s it lasts (at least one physics step); an impulse is `force` × `duration`.
    pub duration: f64,
    /// N, world frame, at the link's centre of mass.
    #[serde(default)]
    pub force: [f64; 3],
    /// N·m, world frame.
    #[serde(default)]
    pub torque: [f64; 3],
}
