//! What the physics reports: obstacles appearing and vanishing, cups gripping, letting go
//! and breaking loose, brakes, stalls, a blow-up. Planner and run events live elsewhere.

use super::contact::Struck;
use super::LoadKind;
use nalgebra::Vector3;

/// Something that happened in the physics.
#[derive(Debug, Clone, PartialEq)]
pub enum SimEvent {
    ObstacleSpawned {
        name: String,
    },
    ObstacleDespawned {
        name: String,
    },
    CupAttaching {
        limb: String,
        surface: String,
    },
    CupAttached {
        limb: String,
        surface: String,
        /// Where the face was put (world, m).
        at: Vector3<f64>,
    },
    CupReleased {
        limb: String,
    },
    /// A holding limit was exceeded: `load` (N or N·m) against `limit`.
    CupLost {
        limb: String,
        kind: LoadKind,
        load: f64,
        limit: f64,
    },
    /// A cup that was not held met a surface or an obstacle: its approach speed (m/s,
    /// into the surface, the step before), the contact impulse of that step (N·s), and
    /// whether its vacuum was on (an attach approach).
    CupStruck {
        limb: String,
        what: Struck,
        /// Where the face was (world, m).
        at: Vector3<f64>,
        speed: f64,
        impulse: f64,
        armed: bool,
    },
    BrakeEngaged {
        limb: String,
    },
    BrakeReleased {
        limb: String,
    },
    WormStalled {
        joint: String,
        error_deg: f64,
    },
    PhysicsDiverged {
        reason: String,
    },
    /// The cup-rooted articulation was rebuilt for a new set of held cups, and how far
    /// the links moved doing it.
    Rearticulated {
        switch: super::Switch,
    },
}

impl std::fmt::Display for SimEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SimEvent::ObstacleSpawned { name } => write!(f, "obstacle '{name}' spawned"),
            SimEvent::ObstacleDespawned { name } => write!(f, "obstacle '{name}' vanished"),
            SimEvent::CupAttaching { limb, surface } => {
                write!(f, "cup {limb} attaching to {surface} (vacuum building)")
            }
            SimEvent::CupAttached { limb, surface, at } => write!(
                f,
                "cup {limb} attached to {surface} at ({:.3}, {:.3}, {:.3}) m",
                at.x, at.y, at.z
            ),
            SimEvent::CupReleased { limb } => write!(f, "cup {limb} released"),
            SimEvent::CupLost {
                limb,
                kind,
                load,
                limit,
            } => {
                write!(
                    f,
                    "cup {limb} LOST: {} {:.2} {} over its limit {:.2}",
                    kind.name(),
                    load,
                    kind.unit(),
                    limit
                )
            }
            SimEvent::CupStruck {
                limb,
                what,
                speed,
                impulse,
                armed,
                at,
            } => write!(
                f,
                "cup {limb} struck {what} at {:.1} mm/s ({:.3} N·s{}) at ({:.3}, {:.3}, {:.3}) m",
                speed * 1e3,
                impulse,
                if *armed { ", vacuum on" } else { "" },
                at.x,
                at.y,
                at.z
            ),
            SimEvent::BrakeEngaged { limb } => write!(f, "ankle brake {limb} engaged"),
            SimEvent::BrakeReleased { limb } => write!(f, "ankle brake {limb} released"),
            SimEvent::WormStalled { joint, error_deg } => {
                write!(f, "worm joint {joint} stalled ({error_deg:.2} deg behind)")
            }
            SimEvent::PhysicsDiverged { reason } => write!(f, "physics diverged: {reason}"),
            SimEvent::Rearticulated { switch: s } => write!(
                f,
                "articulation rebuilt: links moved up to {:.1e} m, {:.1e} rad, {:.1e} m/s, \
                 {:.1e} rad/s (gripping cups stopped from {:.1} mm/s)",
                s.position,
                s.rotation,
                s.velocity,
                s.spin,
                s.grip_stop * 1e3
            ),
        }
    }
}
