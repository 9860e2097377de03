//! The whole 3D scene as one `foxglove.SceneUpdate`: floor, wall, every link's collision
//! shapes (frame-locked to the link's `/tf` frame), every obstacle in the world (frame-locked
//! to its own `obstacle/<name>` frame, so a moving obstacle moves with `/tf`), each cup in
//! the colour of its state, and the last planned cup path. Every message deletes whatever
//! came before and holds everything, so a client that seeks shows the scene from the last
//! `/scene` message alone.

use super::messages::{q, stamp};
use crate::model::{RobotModel, ShapeKind};
use crate::run::{ObstacleReading, SurfaceInfo};
use crate::scenario::ObstacleSpec;
use crate::world::CupMode;
use foxglove::messages::{
    scene_entity_deletion, Color, CubePrimitive, CylinderPrimitive, LinePrimitive, Point3, Pose,
    Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive, Vector3,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

/// Entity ids: `surface/<name>`, `link/<name>`, `obstacle/<name>`, `plan/cup_path`.
pub mod id {
    pub fn surface(name: &str) -> String {
        format!("surface/{name}")
    }
    pub fn link(name: &str) -> String {
        format!("link/{name}")
    }
    pub fn obstacle(name: &str) -> String {
        format!("obstacle/{name}")
    }
    pub const CUP_PATH: &str = "plan/cup_path";
}

/// The `/tf` frame of an obstacle.
pub fn obstacle_frame(name: &str) -> String {
    format!("obstacle/{name}")
}

/// Colours of the scene.
pub mod colour {
    use crate::world::CupMode;
    use foxglove::messages::Color;
    const fn c(r: f64, g: f64, b: f64, a: f64) -> Color {
        Color { r, g, b, a }
    }
    pub const FLOOR: Color = c(0.55, 0.57, 0.6, 1.0);
    pub const WALL: Color = c(0.45, 0.47, 0.52, 0.6);
    pub const ROBOT: Color = c(0.85, 0.55, 0.15, 1.0);
    pub const BODY: Color = c(0.25, 0.35, 0.55, 1.0);
    pub const OBSTACLE: Color = c(0.8, 0.1, 0.6, 0.8);
    pub const CUP_PATH: Color = c(0.2, 0.6, 1.0, 0.8);
    /// Grey free, yellow armed or attaching, green attached, red lost.
    pub fn cup(state: CupMode) -> Color {
        match state {
            CupMode::Attached => c(0.1, 0.75, 0.2, 1.0),
            CupMode::Armed | CupMode::Attaching => c(0.95, 0.8, 0.1, 1.0),
            CupMode::Lost => c(0.9, 0.1, 0.1, 1.0),
            CupMode::Free => c(0.6, 0.6, 0.6, 1.0),
        }
    }
}

fn v3(x: f64, y: f64, z: f64) -> Vector3 {
    Vector3 { x, y, z }
}

/// A pose as the SDK's message (rounded, see [`q`]).
pub fn pose(p: &Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let r = p.rotation.quaternion();
    Pose {
        position: Some(v3(q(t.x), q(t.y), q(t.z))),
        orientation: Some(Quaternion {
            x: q(r.i),
            y: q(r.j),
            z: q(r.k),
            w: q(r.w),
        }),
    }
}

/// The model shape of a scenario obstacle (its own frame).
pub fn obstacle_kind(s: &ObstacleSpec) -> ShapeKind {
    s.kind()
}

/// Adds the primitives of a model shape (placed at `origin` in the entity's frame).
fn add_shape(e: &mut SceneEntity, kind: &ShapeKind, origin: &Isometry3<f64>, color: Color) {
    let ball = |p: &Isometry3<f64>, r: f64| SpherePrimitive {
        pose: Some(pose(p)),
        size: Some(v3(2.0 * r, 2.0 * r, 2.0 * r)),
        color: Some(color),
    };
    let cylinder = |r: f64, l: f64| CylinderPrimitive {
        pose: Some(pose(origin)),
        size: Some(v3(2.0 * r, 2.0 * r, l)),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: Some(color),
    };
    match kind {
        ShapeKind::Box { half } => e.cubes.push(CubePrimitive {
            pose: Some(pose(origin)),
            size: Some(v3(2.0 * half.x, 2.0 * half.y, 2.0 * half.z)),
            color: Some(color),
        }),
        ShapeKind::Sphere { radius } => e.spheres.push(ball(origin, *radius)),
        ShapeKind::Cylinder { radius, length } => e.cylinders.push(cylinder(*radius, *length)),
        ShapeKind::Capsule { radius, length } => {
            e.cylinders.push(cylinder(*radius, *length));
            for s in [-0.5, 0.5] {
                let end = origin * Isometry3::translation(0.0, 0.0, s * length);
                e.spheres.push(ball(&end, *radius));
            }
        }
    }
}

fn entity(t: f64, frame: &str, id: String, frame_locked: bool) -> SceneEntity {
    SceneEntity {
        timestamp: Some(stamp(t)),
        frame_id: frame.into(),
        id,
        frame_locked,
        ..SceneEntity::default()
    }
}

/// Everything the scene shows at one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneState {
    pub cups: Vec<CupMode>,
    /// Indices (into the run's obstacle list) of the obstacles in the world.
    pub present: Vec<usize>,
    /// The last planned cup path (world, m).
    pub cup_path: Vec<nalgebra::Vector3<f64>>,
}

/// Builds whole-scene messages for one run.
pub struct SceneBuilder {
    surfaces: Vec<SurfaceInfo>,
}

impl SceneBuilder {
    pub fn new(surfaces: &[SurfaceInfo]) -> SceneBuilder {
        SceneBuilder {
            surfaces: surfaces.to_vec(),
        }
    }

    /// The whole scene at time `t` (s).
    pub fn build(
        &self,
        model: &RobotModel,
        t: f64,
        state: &SceneState,
        obstacles: &[ObstacleReading],
    ) -> SceneUpdate {
        let mut entities = Vec::new();
        for s in &self.surfaces {
            let mut e = entity(t, "world", id::surface(&s.name), false);
            // A 10 mm plate behind the surface plane: the floor (normal z) or a wall
            // (normal along x, width along y, height along z).
            let horizontal = s.normal.z.abs() > 0.5;
            let plate = Isometry3::from_parts(
                Translation3::from(s.center - s.normal * 0.005),
                UnitQuaternion::identity(),
            );
            let (w, h) = (2.0 * s.half_extent[0], 2.0 * s.half_extent[1]);
            let (size, color) = if horizontal {
                (v3(w, h, 0.01), colour::FLOOR)
            } else {
                (v3(0.01, w, h), colour::WALL)
            };
            e.cubes.push(CubePrimitive {
                pose: Some(pose(&plate)),
                size: Some(size),
                color: Some(color),
            });
            entities.push(e);
        }
        for (li, l) in model.links.iter().enumerate() {
            if l.collision.is_empty() {
                continue;
            }
            let color = match model.limbs.iter().position(|m| m.cup_link == li) {
                Some(limb) => colour::cup(state.cups.get(limb).copied().unwrap_or(CupMode::Free)),
                None if li == model.root => colour::BODY,
                None => colour::ROBOT,
            };
            let mut e = entity(t, &l.name, id::link(&l.name), true);
            for s in &l.collision {
                add_shape(&mut e, &s.kind, &s.origin, color);
            }
            entities.push(e);
        }
        for &oi in &state.present {
            let Some(o) = obstacles.iter().find(|o| o.index == oi) else {
                continue;
            };
            let name = &o.spec.name;
            let mut e = entity(t, &obstacle_frame(name), id::obstacle(name), true);
            add_shape(
                &mut e,
                &obstacle_kind(&o.spec),
                &Isometry3::identity(),
                colour::OBSTACLE,
            );
            entities.push(e);
        }
        if state.cup_path.len() >= 2 {
            let mut e = entity(t, "world", id::CUP_PATH.into(), false);
            e.lines.push(LinePrimitive {
                r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
                pose: Some(pose(&Isometry3::identity())),
                thickness: 0.003,
                scale_invariant: false,
                points: state
                    .cup_path
                    .iter()
                    .map(|p| Point3 {
                        x: q(p.x),
                        y: q(p.y),
                        z: q(p.z),
                    })
                    .collect(),
                color: Some(colour::CUP_PATH),
                ..LinePrimitive::default()
            });
            entities.push(e);
        }
        SceneUpdate {
            deletions: vec![SceneEntityDeletion {
                timestamp: Some(stamp(t)),
                r#type: scene_entity_deletion::Type::All as i32,
                id: String::new(),
            }],
            entities,
        }
    }
}
