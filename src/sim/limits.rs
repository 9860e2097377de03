//! Joint limits of the multibody, as constraint rows only where they can act.
//!
//! rapier gives every limited multibody axis a constraint row (and a solve with the dense
//! mass matrix) every step, but a row whose joint is within its limits at the start of the
//! step has impulse bounds [0, 0]: it never pushes, and the step is the same without it.
//! So with [`LimitRows::NearStop`] (the default) a joint's limit row exists only while the
//! joint is within [`LIMIT_MARGIN`] (plus twice what its rate covers in a step) of a stop;
//! farther away it is removed. The physics is unchanged bit for bit: the test
//! `limit_rows_near_a_stop_change_nothing` below drives a leg into its stops both ways and
//! compares every pose at every step.

use super::{JointRef, Sim};
use crate::model::RobotModel;
use rapier3d::prelude::*;

/// rad: a multibody joint this close to a stop (or closer than twice its travel in one
/// step) has its limit row.
pub const LIMIT_MARGIN: f64 = 0.2;

/// When the multibody joints' limit rows exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LimitRows {
    /// Every limited joint, every step: rapier's own behaviour (7-24% slower, measured in
    /// README "Speed"); kept to compare against.
    Always,
    /// Only joints within [`LIMIT_MARGIN`] of a stop: the same results, fewer rows.
    #[default]
    NearStop,
}

impl Sim {
    /// How the multibody's limit rows are kept from the next step on.
    pub fn set_limit_rows(&mut self, model: &RobotModel, rows: LimitRows) {
        self.limit_rows = rows;
        self.update_limit_rows(model);
    }

    /// Adds the limit rows of the multibody joints near a stop and removes the others.
    pub(super) fn update_limit_rows(&mut self, model: &RobotModel) {
        for (j, jt) in model.joints.iter().enumerate() {
            let (JointRef::Multibody(h) | JointRef::Reversed(h)) = self.joints[j] else {
                continue;
            };
            // A reversed joint's coordinate runs the other way, between minus the limits.
            let (lower, upper) = if matches!(self.joints[j], JointRef::Reversed(_)) {
                (-jt.upper, -jt.lower)
            } else {
                (jt.lower, jt.upper)
            };
            let Some((mb, id)) = self.world.multibody_joints.get_mut(h) else {
                continue;
            };
            let Some(link) = mb.link(id) else { continue };
            let want = match self.limit_rows {
                LimitRows::Always => true,
                LimitRows::NearStop => {
                    let q = link.joint().coords()[3] as f64;
                    let qd = mb.joint_velocity(link)[0] as f64;
                    let room = (q - lower).min(upper - q);
                    room < LIMIT_MARGIN + 2.0 * qd.abs() * self.dt
                }
            };
            let Some(link) = mb.link_mut(id) else {
                continue;
            };
            let has = link.joint.data.limit_axes.contains(JointAxesMask::ANG_X);
            if want != has {
                link.joint.data.limit_axes.set(JointAxesMask::ANG_X, want);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::LimitRows;
    use crate::model::RobotModel;
    use crate::scenario::Scenario;
    use crate::sim::{Sim, SimCommand};
    use nalgebra::Isometry3;
    use std::path::Path;

    fn bits(p: &Isometry3<f64>) -> [u64; 7] {
        let (t, r) = (p.translation.vector, p.rotation.coords);
        [t.x, t.y, t.z, r.x, r.y, r.z, r.w].map(f64::to_bits)
    }

    /// Limit rows only near a stop (the default) against rapier's row on every limited
    /// axis: a freed leg driven into its stops moves the same, bit for bit.
    #[test]
    fn limit_rows_near_a_stop_change_nothing() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml");
        let sc = Scenario::load(&path).expect("stand.toml");
        let model = RobotModel::load(&sc.model_path).expect("model");
        let mut sims = [LimitRows::Always, LimitRows::NearStop].map(|rows| {
            let mut sim = Sim::new(&model, &sc);
            sim.set_limit_rows(&model, rows);
            sim.queue(SimCommand::ReleaseCup(0));
            sim.step(&model);
            sim
        });
        // Leg a: hip yaw past its lower stop, hip pitch and knee past their upper stops.
        let mut targets: Vec<f64> = (0..model.joints.len())
            .map(|j| sims[0].joint(&model, j).q)
            .collect();
        let [yaw, pitch, knee] = model.limbs[0].worm;
        targets[yaw] = model.joints[yaw].lower - 0.3;
        targets[pitch] = model.joints[pitch].upper + 0.3;
        targets[knee] = model.joints[knee].upper + 0.3;
        for sim in &mut sims {
            sim.queue(SimCommand::WormTargets(targets.clone()));
        }
        let mut closest = f64::INFINITY;
        for _ in 0..5000 {
            for sim in &mut sims {
                sim.step(&model);
            }
            let [a, b] = &sims;
            for (pa, pb) in a.link_poses().iter().zip(b.link_poses()) {
                assert_eq!(bits(pa), bits(&pb), "poses differ at {:.3} s", a.time());
            }
            for j in [yaw, pitch, knee] {
                let (q, jt) = (a.joint(&model, j).q, &model.joints[j]);
                closest = closest.min((q - jt.lower).min(jt.upper - q));
            }
        }
        // The stops were reached: the limit rows acted.
        assert!(
            closest < 0.01,
            "closest approach to a stop {closest:.4} rad"
        );
    }
}
