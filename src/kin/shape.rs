//! Model primitives as parry shapes: the one place both the checker and the physics get
//! their collision geometry from.

use crate::model::ShapeKind;
use nalgebra::{Isometry3, Vector3};
use parry3d::shape::SharedShape;

/// The parry shape of a model primitive (the physics uses the same shapes).
pub fn shape_of(k: &ShapeKind) -> SharedShape {
    match k {
        ShapeKind::Box { half } => SharedShape::cuboid(half.x as f32, half.y as f32, half.z as f32),
        // parry cylinders lie along y; `shape_frame` turns them onto the URDF's z.
        ShapeKind::Cylinder { radius, length } => {
            SharedShape::cylinder((*length / 2.0) as f32, *radius as f32)
        }
        ShapeKind::Sphere { radius } => SharedShape::ball(*radius as f32),
        ShapeKind::Capsule { radius, length } => {
            SharedShape::capsule_z((*length / 2.0) as f32, *radius as f32)
        }
    }
}

/// The extra rotation from a URDF shape frame to the parry shape's own frame.
pub fn shape_frame(k: &ShapeKind) -> Isometry3<f64> {
    match k {
        ShapeKind::Cylinder { .. } => {
            Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2)
        }
        _ => Isometry3::identity(),
    }
}
