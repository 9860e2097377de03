//! `[[obstacle]]`: a scheduled sudden obstacle, its shape and its path.

use super::*;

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
