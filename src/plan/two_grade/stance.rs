//! The cups that hold while a limb moves: stance IK with the ankles that keep them where
//! they hold, the links whose surface clearance counts, and the two-cup peel moment.

use crate::kin;
use crate::kin::IkFailure;
use crate::model::{LinkId, RobotModel};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// A cup that holds while another limb moves.
#[derive(Debug, Clone, PartialEq)]
pub struct StanceCup {
    pub limb: usize,
    /// Ankle centre and face centre where it holds (world, m).
    pub ankle: Vector3<f64>,
    pub face: Vector3<f64>,
    /// Outward normal of its surface.
    pub normal: Vector3<f64>,
    /// The cup's world rotation (fixed while it holds).
    pub rotation: UnitQuaternion<f64>,
}

/// Stance IK (worm joints) and the ankle angles that keep `cups` where they hold with the
/// body at `base`, in place in `q`; the largest ankle angle (rad). Err: the leg that
/// cannot hold, and why.
pub fn hold(
    model: &RobotModel,
    base: &Isometry3<f64>,
    cups: &[StanceCup],
    q: &mut [f64],
) -> Result<f64, (usize, IkFailure)> {
    for c in cups {
        let limb = &model.limbs[c.limb];
        let w = limb.worm;
        let r = [q[w[0]], q[w[1]], q[w[2]]];
        let s = kin::stance_ik(model, c.limb, base, &c.ankle, &r).map_err(|e| (c.limb, e))?;
        for (&j, v) in w.iter().zip(s) {
            q[j] = v;
        }
        for &j in &limb.ankle {
            q[j] = 0.0;
        }
    }
    let poses = kin::forward(model, base, q);
    let mut bend = 0.0f64;
    for c in cups {
        let a = kin::ankle_angles(model, c.limb, &poses, &c.rotation);
        for (&j, v) in model.limbs[c.limb].ankle.iter().zip(a) {
            q[j] = v;
            bend = bend.max(v.abs());
        }
    }
    Ok(bend)
}

/// The body and moving limb links whose surface clearance f2 counts (the cup touches by
/// design).
pub fn clearance_links(model: &RobotModel, limb: usize) -> Vec<LinkId> {
    let cup = model.limbs[limb].cup_link;
    (0..model.links.len())
        .filter(|&l| {
            l != cup
                && !model.links[l].collision.is_empty()
                && model.links[l]
                    .parent_joint
                    .is_none_or(|j| model.joints[j].limb == limb)
        })
        .collect()
}

/// The peel moment each of two holding cups carries (N·m): the gravity moment about the
/// line through their faces, shared by two. Zero unless exactly two cups hold.
pub fn two_cup_peel(
    model: &RobotModel,
    poses: &[Isometry3<f64>],
    faces: &[Vector3<f64>],
    up: &Vector3<f64>,
    gravity: f64,
) -> f64 {
    let [p1, p2] = faces else {
        return 0.0;
    };
    let Some(line) = (p2 - p1).try_normalize(1e-9) else {
        return 0.0;
    };
    let com = kin::center_of_mass(model, poses);
    let weight = -up * model.total_mass() * gravity;
    ((com - p1).cross(&weight)).dot(&line).abs() / 2.0
}
