//! `[task.external]`: the process of an external planner (`task.planner = "external"`).

use serde::Deserialize;

/// s of wall time an external planner may take to answer one message by default.
pub const DEFAULT_BUDGET: f64 = 10.0;

/// s: the most an external planner's budget may be (an hour).
pub const MAX_BUDGET: f64 = 3600.0;

/// How to start an external planner and how long it may think.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExternalSpec {
    /// The program: a name looked up on `PATH`, or a path (relative: to the scenario's
    /// folder). It starts in the scenario's folder.
    pub command: String,
    /// Its arguments, as given (relative paths: to the scenario's folder).
    #[serde(default)]
    pub args: Vec<String>,
    /// s of wall time it may take to answer one message (the handshake included); past
    /// it the run ends with the verdict `timeout`.
    #[serde(default = "default_budget")]
    pub budget: f64,
    /// The folder it starts in and relative paths are taken from (None: the scenario's;
    /// `--external` sets the current one).
    #[serde(skip)]
    pub dir: Option<std::path::PathBuf>,
}

fn default_budget() -> f64 {
    DEFAULT_BUDGET
}
