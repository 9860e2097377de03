//! Sudden obstacles: real rapier bodies spawned and removed on the scenario's schedule.

use super::groups;
use crate::kin::convert::pose_to_glam;
use crate::scenario::{ObstacleShape, ObstacleSpec};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// State of one scheduled obstacle during a run.
#[derive(Debug, Clone)]
pub struct Obstacle {
    pub spec: ObstacleSpec,
    pub body: Option<RigidBodyHandle>,
    /// Simulated time it appeared and vanished (s).
    pub spawned_at: Option<f64>,
    pub despawned_at: Option<f64>,
}

impl Obstacle {
    pub fn new(spec: ObstacleSpec) -> Self {
        Obstacle {
            spec,
            body: None,
            spawned_at: None,
            despawned_at: None,
        }
    }

    /// World pose at simulated time `t` (s), following the path if it has one.
    pub fn pose_at(&self, t: f64) -> Isometry3<f64> {
        let s = &self.spec;
        let rot = UnitQuaternion::from_euler_angles(
            s.rpy_deg[0].to_radians(),
            s.rpy_deg[1].to_radians(),
            s.rpy_deg[2].to_radians(),
        );
        let mut p = Vector3::from(s.xyz);
        let local_t = t - s.spawn;
        if let Some(first) = s.path.first() {
            p = Vector3::from(first.xyz);
            for w in s.path.windows(2) {
                if local_t >= w[0].t {
                    let a = Vector3::from(w[0].xyz);
                    let b = Vector3::from(w[1].xyz);
                    let u = ((local_t - w[0].t) / (w[1].t - w[0].t)).clamp(0.0, 1.0);
                    p = a + (b - a) * u;
                }
            }
        }
        Isometry3::from_parts(Translation3::from(p), rot)
    }

    pub fn shape(&self) -> SharedShape {
        let s = &self.spec;
        match s.shape {
            ObstacleShape::Sphere => SharedShape::ball(s.radius.unwrap_or(0.0) as f32),
            ObstacleShape::Capsule => SharedShape::capsule_z(
                (s.length.unwrap_or(0.0) / 2.0) as f32,
                s.radius.unwrap_or(0.0) as f32,
            ),
            ObstacleShape::Box => {
                let z = s.size.unwrap_or([0.0; 3]);
                SharedShape::cuboid(
                    (z[0] / 2.0) as f32,
                    (z[1] / 2.0) as f32,
                    (z[2] / 2.0) as f32,
                )
            }
        }
    }

    /// Inserts the obstacle's body into the world at time `t`.
    pub fn spawn(&mut self, world: &mut PhysicsWorld, t: f64) {
        let pose = pose_to_glam(&self.pose_at(t));
        let builder = if self.spec.path.is_empty() {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::kinematic_position_based()
        };
        let body = world.insert_body(builder.pose(pose));
        let collider = ColliderBuilder::new(self.shape())
            .friction(self.spec.friction as f32)
            .collision_groups(groups::obstacle());
        world.insert_collider(collider, Some(body));
        self.body = Some(body);
        self.spawned_at = Some(t);
    }

    /// Moves a path-following obstacle to where it is at the end of the coming step.
    pub fn drive(&self, world: &mut PhysicsWorld, t_next: f64) {
        if let (Some(h), false) = (self.body, self.spec.path.is_empty()) {
            if let Some(rb) = world.bodies.get_mut(h) {
                rb.set_next_kinematic_position(pose_to_glam(&self.pose_at(t_next)));
            }
        }
    }

    pub fn despawn(&mut self, world: &mut PhysicsWorld, t: f64) {
        if let Some(h) = self.body.take() {
            world.remove_body_with_colliders(h, true);
            self.despawned_at = Some(t);
        }
    }

    /// World velocity of the obstacle's centre (m/s), for reports.
    pub fn speed(&self, world: &PhysicsWorld) -> f64 {
        self.body
            .and_then(|h| world.bodies.get(h))
            .map(|b| b.linvel().length() as f64)
            .unwrap_or(0.0)
    }
}
