//! The robot's distance to each obstacle in the world, for `/clearance`: the same model
//! shapes the physics is built from (`kin::shape`), at the links' measured poses, by
//! `kin::distance`.

use super::scene::obstacle_kind;
use crate::kin::distance::{distance, Convex};
use crate::kin::shape::shape_frame;
use crate::model::RobotModel;
use crate::run::ObstacleReading;
use nalgebra::Isometry3;

/// Every link collision shape of a model, in its link frame.
pub struct LinkShapes {
    shapes: Vec<(usize, Isometry3<f64>, Convex)>,
}

impl LinkShapes {
    pub fn new(model: &RobotModel) -> LinkShapes {
        let mut shapes = Vec::new();
        for (li, l) in model.links.iter().enumerate() {
            for s in &l.collision {
                shapes.push((li, s.origin * shape_frame(&s.kind), Convex::of(&s.kind)));
            }
        }
        LinkShapes { shapes }
    }

    /// (distance in m, nearest link) from the robot at `link_poses` to obstacle `o`.
    pub fn distance(&self, link_poses: &[Isometry3<f64>], o: &ObstacleReading) -> (f64, usize) {
        let kind = obstacle_kind(&o.spec);
        let shape = Convex::of(&kind);
        let at = o.pose * shape_frame(&kind);
        let mut best = (f64::INFINITY, 0);
        for (li, origin, s) in &self.shapes {
            let Some(p) = link_poses.get(*li) else {
                continue;
            };
            let d = distance(s, &(p * origin), &shape, &at);
            if d < best.0 {
                best = (d, *li);
            }
        }
        best
    }
}
