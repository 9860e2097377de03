//! The `[planning]` table: how long a planner's searches take in simulated time.

use serde::Deserialize;

/// How thinking takes time (`[planning]`): while a planner searches, simulated time goes on
/// (the obstacles move, the robot holds or keeps executing its last command), and its
/// decision applies only once the search would have finished on the robot's computer.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlanningSpec {
    /// `modelled` (default): each search's counted work (`kin::work`) at the calibrated
    /// costs × `cpu_factor` (deterministic); `measured`: each search's thread CPU time ×
    /// `cpu_factor` (not deterministic: the log says so); `free`: searches take no
    /// simulated time (the obstacle waits for the plan).
    #[serde(default)]
    pub clock: PlanningClock,
    /// how many times slower than the calibration machine the robot's computer is
    #[serde(default = "default_cpu_factor")]
    pub cpu_factor: f64,
}

impl Default for PlanningSpec {
    fn default() -> Self {
        PlanningSpec {
            clock: PlanningClock::default(),
            cpu_factor: default_cpu_factor(),
        }
    }
}

fn default_cpu_factor() -> f64 {
    1.0
}

/// Which planning clock a run uses ([`PlanningSpec::clock`]).
#[derive(Debug, Clone, Copy, Default, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PlanningClock {
    /// Searches take no simulated time.
    Free,
    /// Counted work × calibrated costs × `cpu_factor`.
    #[default]
    Modelled,
    /// Thread CPU time × `cpu_factor`.
    Measured,
}

impl PlanningClock {
    pub fn name(self) -> &'static str {
        match self {
            PlanningClock::Free => "free",
            PlanningClock::Modelled => "modelled",
            PlanningClock::Measured => "measured",
        }
    }
}
