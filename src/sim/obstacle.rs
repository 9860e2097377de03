//! Sudden obstacles: real rapier bodies spawned and removed on the scenario's schedule.

use super::groups;
use crate::kin::convert::{pose_to_glam, pose_to_na, vec_to_glam, vec_to_na};
use crate::kin::shape::{shape_frame, shape_of};
use crate::scenario::ObstacleSpec;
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

    /// Its collision shape, in the shape's own frame ([`Obstacle::shape_pose`]).
    pub fn shape(&self) -> SharedShape {
        shape_of(&self.spec.kind())
    }

    /// The pose of its collision shape (world) when the obstacle is at `pose`: parry's
    /// cylinders lie along y, the scenario's along z.
    pub fn shape_pose(&self, pose: &Isometry3<f64>) -> Isometry3<f64> {
        pose * shape_frame(&self.spec.kind())
    }

    /// Inserts the obstacle's body into the world at time `t`.
    pub fn spawn(&mut self, world: &mut PhysicsWorld, t: f64) {
        let pose = pose_to_glam(&self.pose_at(t));
        let builder = match (self.spec.mass, self.spec.path.is_empty()) {
            (Some(_), _) => RigidBodyBuilder::dynamic()
                .linvel(vec_to_glam(&Vector3::from(
                    self.spec.velocity.unwrap_or([0.0; 3]),
                )))
                .can_sleep(false),
            (None, true) => RigidBodyBuilder::fixed(),
            (None, false) => RigidBodyBuilder::kinematic_position_based(),
        };
        let body = world.insert_body(builder.pose(pose));
        let kind = self.spec.kind();
        let mut collider = ColliderBuilder::new(self.shape())
            .position(pose_to_glam(&shape_frame(&kind)))
            .friction(self.spec.friction as f32);
        collider = match self.spec.mass {
            // A dynamic obstacle meets the floor and the wall too; its mass is the
            // scenario's, spread as the shape's uniform density.
            Some(m) => {
                let volume = collider.shape.mass_properties(1.0).mass() as f64;
                collider
                    .density((m / volume.max(1e-12)) as f32)
                    .collision_groups(groups::dynamic_obstacle())
            }
            None => collider.collision_groups(groups::obstacle()),
        };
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

    /// Its body's pose (world) and the velocity of its centre (m/s) at simulated time `t`,
    /// while it is present: a dynamic body's own velocity, a path's slope, zero when fixed.
    pub fn state(&self, world: &PhysicsWorld, t: f64) -> Option<(Isometry3<f64>, Vector3<f64>)> {
        let b = world.bodies.get(self.body?)?;
        if b.is_dynamic() {
            return Some((pose_to_na(b.position()), vec_to_na(b.linvel())));
        }
        // Fixed and kinematic bodies are where their schedule puts them (exactly, in f64).
        let v = if self.spec.path.is_empty() {
            Vector3::zeros()
        } else {
            let h = 1e-3;
            (self.pose_at(t + h).translation.vector - self.pose_at(t - h).translation.vector)
                / (2.0 * h)
        };
        Some((self.pose_at(t), v))
    }
}
