//! The defaults of the scenario keys that have one (serde's `default = "..."`).

pub(super) fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}
pub(super) fn default_friction() -> f64 {
    0.8
}
pub(super) fn default_wall_x() -> f64 {
    0.30
}
pub(super) fn default_wall_height() -> f64 {
    1.0
}
pub(super) fn default_wall_width() -> f64 {
    2.0
}
pub(super) fn default_stance_pitch() -> f64 {
    20.0
}
pub(super) fn default_stance_knee() -> f64 {
    -120.0
}
pub(super) fn default_dt() -> f64 {
    0.001
}
pub(super) fn default_control_rate() -> f64 {
    100.0
}
pub(super) fn default_iterations() -> usize {
    1
}
pub(super) fn default_latency() -> f64 {
    0.1
}
pub(super) fn default_drift_limit() -> f64 {
    0.02
}

pub(super) fn default_attach_tolerance() -> f64 {
    0.01
}

pub(super) fn default_plan_budget() -> f64 {
    5.0
}

pub(super) fn default_planner() -> String {
    "script".into()
}
pub(super) fn default_lift() -> f64 {
    0.03
}
