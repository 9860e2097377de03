//! Physical bounds of every number of a robot model. The physics runs in f32 (rapier):
//! a number that is finite in f64 may be infinite (1e39) or zero (1e-300) there, and a
//! mass of a tonne or a cup holding a meganewton is no longer this robot. Each bound is
//! declared once here, with its unit; `model::build` and the URDF reader check every
//! value against its bound, and the error names the file, the key and the bound.

use crate::error::num::short;
use crate::error::{BadInput, Result};
use std::path::Path;

/// An inclusive range of a model number, in the unit of its key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    pub lo: f64,
    pub hi: f64,
}

const fn b(lo: f64, hi: f64) -> Bound {
    Bound { lo, hi }
}

/// kg, the mass of one link (1 mg to 1 t).
pub const LINK_MASS: Bound = b(1e-6, 1000.0);
/// kg·m², each diagonal entry of a link's inertia.
pub const INERTIA: Bound = b(1e-12, 1000.0);
/// m, a collision shape's size (a box side, a radius, a length: 0.1 mm to 10 m) and a
/// contact sphere's radius.
pub const SHAPE_SIZE: Bound = b(1e-4, 10.0);
/// m, each coordinate of an origin (joint, inertial, collision) and of a bar's ends.
pub const OFFSET: Bound = b(-10.0, 10.0);
/// rad, each angle of an origin's rpy.
pub const ANGLE: Bound = b(-100.0, 100.0);
/// rad, a joint limit (one turn either way).
pub const JOINT_LIMIT: Bound = b(-std::f64::consts::TAU, std::f64::consts::TAU);
/// N·m, a joint's effort limit, a drive, hold or brake torque.
pub const TORQUE: Bound = b(1e-6, 1e4);
/// rad/s, a joint's velocity limit, a speed limit, a cup's attach spin.
pub const RATE: Bound = b(1e-6, 100.0);
/// N·m/rad, a servo's, spring's or brake's stiffness.
pub const STIFFNESS: Bound = b(1e-6, 1e7);
/// N·m·s/rad, a damping.
pub const DAMPING: Bound = b(1e-9, 1e5);
/// kg·m², a worm's reflected rotor inertia.
pub const ARMATURE: Bound = b(1e-9, 10.0);
/// deg, an angle threshold (stall error, attach tilt).
pub const THRESHOLD_DEG: Bound = b(1e-6, 90.0);
/// m, the attach distance of a cup.
pub const ATTACH_DISTANCE: Bound = b(1e-6, 0.1);
/// m/s, a cup's attach speed.
pub const SPEED: Bound = b(1e-6, 10.0);
/// s, a cup's vacuum delay and load window.
pub const TIME: Bound = b(1e-6, 60.0);
/// N, a cup's pull-off and shear limits.
pub const FORCE: Bound = b(1e-6, 1e5);
/// A friction coefficient (as the scenario's `limits::FRICTION`).
pub const FRICTION: Bound = b(1e-6, 100.0);

/// `v` (at `key` of `file`) finite and inside `bound`.
pub fn check(file: &Path, key: &str, v: f64, bound: Bound) -> Result<()> {
    if !v.is_finite() || v < bound.lo || v > bound.hi {
        return Err(BadInput::new(
            file,
            key,
            format!(
                "must be a finite number in [{}, {}], got {}",
                short(bound.lo),
                short(bound.hi),
                short(v)
            ),
        )
        .into());
    }
    Ok(())
}

/// Every number of `xyz` and `rpy` (an origin at `key`) inside [`OFFSET`] and [`ANGLE`].
pub fn origin(file: &Path, key: &str, xyz: &[f64; 3], rpy: &[f64; 3]) -> Result<()> {
    for (i, v) in xyz.iter().enumerate() {
        check(file, &format!("{key} xyz[{i}]"), *v, OFFSET)?;
    }
    for (i, v) in rpy.iter().enumerate() {
        check(file, &format!("{key} rpy[{i}]"), *v, ANGLE)?;
    }
    Ok(())
}
