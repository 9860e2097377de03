//! Cup strikes: a cup that is not held meeting the floor, the wall or an obstacle. Every
//! physics step the contacts of each free cup are read from rapier's narrow phase; a
//! contact that begins is an event with the cup's approach speed (along the surface
//! normal, from the step before) and the contact impulse of that step.

use super::{Sim, SimEvent};
use crate::kin::convert::vec_to_na;
use crate::model::RobotModel;
use crate::sim::CupState;
use nalgebra::Vector3;

/// m: two shapes this close (or overlapping) touch.
pub const TOUCH: f64 = 5e-4;

/// What a cup struck.
#[derive(Debug, Clone, PartialEq)]
pub enum Struck {
    /// A steel surface (its name).
    Surface(String),
    /// An obstacle (its name).
    Obstacle(String),
}

impl std::fmt::Display for Struck {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Struck::Surface(n) => write!(f, "the {n}"),
            Struck::Obstacle(n) => write!(f, "obstacle '{n}'"),
        }
    }
}

impl Sim {
    /// Each cup's linear velocity (world, m/s) before the step.
    pub(super) fn cup_velocities(&self, model: &RobotModel) -> Vec<Vector3<f64>> {
        model
            .limbs
            .iter()
            .map(|l| vec_to_na(self.world.bodies[self.bodies[l.cup_link]].linvel()))
            .collect()
    }

    /// Reads every free cup's contacts after a step; emits a strike where one begins.
    pub(super) fn check_cup_strikes(&mut self, model: &RobotModel, before: &[Vector3<f64>]) {
        let t = self.time();
        for (li, limb) in model.limbs.iter().enumerate() {
            if matches!(self.cups[li].state, CupState::Attached { .. }) {
                // Held: contacts with its plate are off; it counts as resting there.
                self.cups[li].touching = self.cups[li].state.surface();
                continue;
            }
            let body = &self.world.bodies[self.bodies[limb.cup_link]];
            let mut hit: Option<(Struck, Vector3<f64>, usize)> = None;
            let mut impulse = 0.0f64;
            for &c in body.colliders() {
                for pair in self.world.narrow_phase.contact_pairs_with(c) {
                    // Touching: a contact point within `TOUCH` (rapier also keeps
                    // predicted contacts of shapes still apart).
                    let touching = pair
                        .manifolds()
                        .iter()
                        .any(|m| m.points.iter().any(|p| (p.dist as f64) <= TOUCH));
                    if !touching {
                        continue;
                    }
                    let other = if pair.collider1 == c {
                        pair.collider2
                    } else {
                        pair.collider1
                    };
                    let Some(owner) = self.world.colliders.get(other).and_then(|o| o.parent())
                    else {
                        continue;
                    };
                    impulse += pair.total_impulse_magnitude() as f64;
                    if let Some(si) = self.surfaces.iter().position(|s| s.body == owner) {
                        let s = &self.surfaces[si];
                        hit = Some((Struck::Surface(s.name.clone()), s.normal, si));
                    } else if let Some(o) = self.obstacles.iter().find(|o| o.body == Some(owner)) {
                        let n = pair
                            .manifolds()
                            .first()
                            .map(|m| vec_to_na(m.data.normal))
                            .unwrap_or_else(Vector3::zeros);
                        hit = hit.or(Some((Struck::Obstacle(o.spec.name.clone()), n, usize::MAX)));
                    }
                }
            }
            let was = self.cups[li].touching;
            if self.cups[li].resting > 0 {
                // Just let go where it held: it rests there, it does not strike.
                self.cups[li].resting -= 1;
                if hit.is_none() {
                    continue;
                }
            }
            self.cups[li].touching = hit.as_ref().map(|h| h.2);
            if let (None, Some((what, normal, _))) = (was, hit) {
                // Approach speed: how fast the cup moved into the surface before the step.
                let speed = (-before[li].dot(&normal)).max(0.0);
                let held_next = matches!(
                    self.cups[li].state,
                    CupState::Armed | CupState::Attaching { .. }
                );
                let at = self.cup_face(model, li).0;
                self.emit(
                    t,
                    SimEvent::CupStruck {
                        limb: limb.name.clone(),
                        what,
                        at,
                        speed,
                        impulse,
                        armed: held_next,
                    },
                );
            }
        }
    }
}
