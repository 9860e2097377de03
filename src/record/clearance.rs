//! The robot's distance to each obstacle in the world, for `/clearance`: the same model
//! shapes the physics is built from (`kin::shape`), at the links' measured poses.

use super::scene::obstacle_kind;
use crate::kin::convert::pose_to_glam;
use crate::kin::shape::{shape_frame, shape_of};
use crate::model::RobotModel;
use crate::run::ObstacleReading;
use nalgebra::Isometry3;
use parry3d::query;
use parry3d::shape::SharedShape;

/// Every link collision shape of a model, in its link frame.
pub struct LinkShapes {
    shapes: Vec<(usize, Isometry3<f64>, SharedShape)>,
}

impl LinkShapes {
    pub fn new(model: &RobotModel) -> LinkShapes {
        let mut shapes = Vec::new();
        for (li, l) in model.links.iter().enumerate() {
            for s in &l.collision {
                shapes.push((li, s.origin * shape_frame(&s.kind), shape_of(&s.kind)));
            }
        }
        LinkShapes { shapes }
    }

    /// (distance in m, nearest link) from the robot at `link_poses` to obstacle `o`.
    pub fn distance(&self, link_poses: &[Isometry3<f64>], o: &ObstacleReading) -> (f64, usize) {
        let kind = obstacle_kind(&o.spec);
        let shape = shape_of(&kind);
        let at = pose_to_glam(&(o.pose * shape_frame(&kind)));
        let mut best = (f64::INFINITY, 0);
        for (li, origin, s) in &self.shapes {
            let Some(p) = link_poses.get(*li) else {
                continue;
            };
            if let Ok(d) = query::distance(
                &pose_to_glam(&(p * origin)),
                s.as_ref(),
                &at,
                shape.as_ref(),
            ) {
                let d = d.distance as f64;
                if d < best.0 {
                    best = (d, *li);
                }
            }
        }
        best
    }
}
