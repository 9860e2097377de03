//! Vocabulary the physics, the planners and the recorder share, free of physics handles:
//! what state a suction cup is in.

use serde::Serialize;

/// The state of a suction cup, as every module outside the physics sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CupMode {
    /// Vacuum off, not gripping.
    Free,
    /// Vacuum on, waiting for the attach conditions.
    Armed,
    /// The attach conditions hold; the vacuum is building.
    Attaching,
    /// Held to a surface by its fixed joint.
    Attached,
    /// Let go because a holding limit was exceeded.
    Lost,
}

impl CupMode {
    /// The lower-case name used in logs and tables.
    pub fn name(self) -> &'static str {
        match self {
            CupMode::Free => "free",
            CupMode::Armed => "armed",
            CupMode::Attaching => "attaching",
            CupMode::Attached => "attached",
            CupMode::Lost => "lost",
        }
    }

    /// Whether the cup holds on a surface.
    pub fn holding(self) -> bool {
        self == CupMode::Attached
    }
}

impl std::fmt::Display for CupMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
