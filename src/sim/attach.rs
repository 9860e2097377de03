//! Suction cups gripping and letting go: the attach conditions, the vacuum delay, the
//! fixed joint that holds a cup flush on its plate, and the holding limits read off that
//! joint every physics step.

use super::{Sim, SimEvent, ANGULAR_IMPULSE_TO_MOMENT};
use crate::kin::convert::{pose_to_glam, pose_to_na, vec_to_na};
use crate::model::RobotModel;
use crate::sim::CupState;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// Why a cup cannot attach now (the first attach condition that fails).
#[derive(Debug, Clone, PartialEq)]
pub enum AttachBlocker {
    /// No steel plate under the face.
    NoSurface,
    /// The face is `distance` (m) from the plate, beyond `limit`.
    TooFar {
        surface: String,
        distance: f64,
        limit: f64,
    },
    /// The cup axis is `tilt_deg` from the plate normal, beyond `limit_deg`.
    Tilted {
        surface: String,
        tilt_deg: f64,
        limit_deg: f64,
    },
    /// The cup moves at `speed` m/s and `spin` rad/s, beyond the limits.
    Moving {
        speed: f64,
        spin: f64,
        speed_limit: f64,
        spin_limit: f64,
    },
}

impl std::fmt::Display for AttachBlocker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AttachBlocker::NoSurface => write!(f, "no surface under the cup"),
            AttachBlocker::TooFar {
                surface,
                distance,
                limit,
            } => write!(
                f,
                "face {:.1} mm from the {surface} (limit {:.1} mm)",
                distance * 1e3,
                limit * 1e3
            ),
            AttachBlocker::Tilted {
                surface,
                tilt_deg,
                limit_deg,
            } => write!(
                f,
                "cup tilted {tilt_deg:.1} deg from the {surface} normal (limit {limit_deg:.1} deg)"
            ),
            AttachBlocker::Moving {
                speed,
                spin,
                speed_limit,
                spin_limit,
            } => write!(
                f,
                "cup moving {speed:.3} m/s, {spin:.2} rad/s (limits {speed_limit:.3}, {spin_limit:.2})"
            ),
        }
    }
}

/// A held cup's force (N) and moment (N·m) on the plate in the hold's frame 1, and frame
/// 1's rotation into the world.
type Frame1Load = (Vector3<f64>, Vector3<f64>, UnitQuaternion<f64>);

impl Sim {
    /// The surface whose plane the point is nearest to, within its extent.
    pub fn nearest_surface(&self, p: &Vector3<f64>) -> Option<usize> {
        self.surfaces
            .iter()
            .enumerate()
            .filter(|(_, s)| s.within_extent(p))
            .min_by(|a, b| a.1.distance(p).abs().total_cmp(&b.1.distance(p).abs()))
            .map(|(i, _)| i)
    }

    /// Checks the attach conditions of armed cups (every physics step).
    pub(super) fn update_cups(&mut self, model: &RobotModel) {
        let t = self.time();
        let p = model.cup;
        for li in 0..self.cups.len() {
            let state = self.cups[li].state;
            if !matches!(state, CupState::Armed | CupState::Attaching { .. }) {
                continue;
            }
            let ok = self.attach_check(model, li);
            match (state, ok) {
                (CupState::Armed, Ok(s)) => {
                    self.cups[li].state = CupState::Attaching {
                        since: t,
                        surface: s,
                    };
                    self.emit(
                        t,
                        SimEvent::CupAttaching {
                            limb: model.limbs[li].name.clone(),
                            surface: self.surfaces[s].name.clone(),
                        },
                    );
                }
                (CupState::Attaching { since, surface }, Ok(s))
                    if s == surface && t - since >= p.vacuum_delay - 1e-9 =>
                {
                    self.attach_now(model, li, s);
                    self.update_brakes(model);
                }
                (CupState::Attaching { surface, .. }, Ok(s)) if s == surface => {}
                (CupState::Attaching { .. }, _) => self.cups[li].state = CupState::Armed,
                _ => {}
            }
        }
    }

    /// Whether a cup may attach now: the surface it would attach to, or what stops it.
    pub fn attach_check(&self, model: &RobotModel, limb: usize) -> Result<usize, AttachBlocker> {
        let p = model.cup;
        let (face, axis) = self.cup_face(model, limb);
        let s = self
            .nearest_surface(&face)
            .ok_or(AttachBlocker::NoSurface)?;
        let surf = &self.surfaces[s];
        let d = surf.distance(&face);
        if d.abs() > p.attach_distance {
            return Err(AttachBlocker::TooFar {
                surface: surf.name.clone(),
                distance: d,
                limit: p.attach_distance,
            });
        }
        let tilt = axis.dot(&-surf.normal).clamp(-1.0, 1.0).acos().to_degrees();
        if tilt > p.attach_max_tilt_deg {
            return Err(AttachBlocker::Tilted {
                surface: surf.name.clone(),
                tilt_deg: tilt,
                limit_deg: p.attach_max_tilt_deg,
            });
        }
        let rb = &self.world.bodies[self.bodies[model.limbs[limb].cup_link]];
        let v = vec_to_na(rb.linvel()).norm();
        // The tilting rate: the angular velocity across the cup's axis. A roll about its own
        // axis leaves the lip flat on the surface, so it does not keep the seal from forming
        // (a free cup pressed on the wall was seen rolling at 0.9 rad/s for seconds, its
        // tilting rate 0.33 rad/s, and never gripped).
        let av = vec_to_na(rb.angvel());
        let w = (av - axis * av.dot(&axis)).norm();
        if v > p.attach_max_speed || w > p.attach_max_spin {
            return Err(AttachBlocker::Moving {
                speed: v,
                spin: w,
                speed_limit: p.attach_max_speed,
                spin_limit: p.attach_max_spin,
            });
        }
        Ok(s)
    }

    /// Creates the cup's fixed joint to surface `s`, flush with the surface.
    pub(super) fn attach_now(&mut self, model: &RobotModel, limb: usize, s: usize) {
        let surf = &self.surfaces[s];
        let cup_pose = self.link_pose(model.limbs[limb].cup_link);
        let (face, axis) = self.cup_face(model, limb);
        // The vacuum holds the cup where it caught it (within `attach_distance` and
        // `attach_max_tilt_deg` of flush): the joint is created with zero error, so that
        // gripping causes no impulse. Frame 1, on the surface body (which sits at the world
        // origin), has x into the surface and y, z in the plane (the cup's roll kept); frame
        // 2 is the same frame seen from the cup.
        let align = UnitQuaternion::rotation_between(&axis, &-surf.normal)
            .unwrap_or_else(UnitQuaternion::identity);
        let f1 = Isometry3::from_parts(Translation3::from(face), align * cup_pose.rotation);
        let f2 = cup_pose.inverse() * f1;
        // While held, the joint carries compression too: no contact between cup and plate
        // (contact and joint fighting over the same few tenths of a millimetre would make
        // the joint's load, which the holding limits judge, a solver artefact).
        let data = GenericJointBuilder::new(JointAxesMask::LOCKED_FIXED_AXES)
            .local_frame1(pose_to_glam(&f1))
            .local_frame2(pose_to_glam(&f2))
            .contacts_enabled(false)
            .build();
        // Cup-rooted: the cup itself becomes a fixed body where it is (the rebuild below).
        let h = if self.cup_rooted() {
            ImpulseJointHandle::invalid()
        } else {
            self.world.insert_impulse_joint(
                surf.body,
                self.bodies[model.limbs[limb].cup_link],
                data,
            )
        };
        let name = surf.name.clone();
        // A cup resting on the plate already touches it: see `refilter_contacts`.
        self.refilter_contacts = true;
        self.cups[limb].state = CupState::Attached {
            joint: h,
            surface: s,
        };
        self.cups[limb].attached_at = Some(face);
        self.cups[limb].frame = Some(f1);
        self.cups[limb].ankle_at = Some(cup_pose.translation.vector);
        // At the start (step 0) the build makes the joints once every cup is in.
        if self.cup_rooted() && self.steps > 0 {
            self.rebuild_now(model);
        }
        let t = self.time();
        self.emit(
            t,
            SimEvent::CupAttached {
                limb: model.limbs[limb].name.clone(),
                surface: name,
                at: face,
            },
        );
    }

    /// Reads every held cup's load from its joint and lets go of any over a limit.
    pub(super) fn check_cup_loads(&mut self, model: &RobotModel) {
        // The joint impulse is that of the last substep.
        let substep = self.dt / self.world.integration_parameters.num_solver_iterations as f64;
        let steps = (model.cup.load_window / self.dt).round().max(1.0) as usize;
        let mut lost = Vec::new();
        let rooted = self.rooted_frame1_loads(model);
        for (li, cup) in self.cups.iter_mut().enumerate() {
            let CupState::Attached { joint, .. } = cup.state else {
                cup.clear_load();
                continue;
            };
            let (f, m, frame1) = if let Some(r) = rooted[li] {
                r
            } else {
                let Some(j) = self.world.impulse_joints.get(joint) else {
                    continue;
                };
                let imp = j.impulses;
                let f = Vector3::new(imp[0] as f64, imp[1] as f64, imp[2] as f64) / substep;
                // rapier's angular joint rows act on the quaternion's vector part (half the
                // rotation angle), so the angular impulse is twice the moment: calibrated by
                // `tests/physics.rs::cup_reads_an_applied_moment`.
                let m = Vector3::new(imp[3] as f64, imp[4] as f64, imp[5] as f64) / substep
                    * ANGULAR_IMPULSE_TO_MOMENT;
                let frame1 = (pose_to_na(self.world.bodies[j.body1()].position())
                    * pose_to_na(&j.data.local_frame1))
                .rotation;
                (f, m, frame1)
            };
            let load = cup.push_load(f, m, &frame1, steps);
            cup.load = load;
            cup.peak = cup.peak.max(&load);
            if let Some((kind, value, limit)) = load.exceeded(&model.cup) {
                lost.push((li, joint, kind, value, limit));
            }
        }
        let any_lost = !lost.is_empty();
        for (li, joint, kind, load, limit) in lost {
            self.world.remove_impulse_joint(joint);
            self.cups[li].touching = self.cups[li].state.surface();
            self.cups[li].resting = super::RESTING_STEPS;
            self.cups[li].state = CupState::Lost;
            self.cups[li].lost = Some((kind, load));
            let t = self.time();
            self.emit(
                t,
                SimEvent::CupLost {
                    limb: model.limbs[li].name.clone(),
                    kind,
                    load,
                    limit,
                },
            );
            self.update_brakes(model);
        }
        if any_lost && self.cup_rooted() {
            self.rebuild_now(model);
            self.update_brakes(model);
        }
    }

    /// Cup-rooted articulation: each held cup's force and moment as a fixed joint's frame 1
    /// would read them (on the plate, frame 1 axes; moment about the face centre), from
    /// its leg's root wrench over the last step and the cup's own weight.
    fn rooted_frame1_loads(&self, model: &RobotModel) -> Vec<Option<Frame1Load>> {
        let after = if self.cup_rooted() {
            self.leg_momenta(model)
        } else {
            vec![None; model.limbs.len()]
        };
        let g = vec_to_na(self.world.gravity);
        (0..model.limbs.len())
            .map(|li| {
                let (Some(b), Some(a), Some(frame)) = (
                    self.leg_momenta.get(li).cloned().flatten(),
                    after[li].as_ref(),
                    self.cups[li].frame,
                ) else {
                    return None;
                };
                let (f_leg, m_leg) = self.rooted_cup_wrench(model, li, &b, a, &g);
                let cup = model.limbs[li].cup_link;
                let pose = self.link_pose(cup);
                let c = (pose * nalgebra::Point3::from(model.links[cup].com)).coords;
                let w = model.links[cup].mass * g;
                // The plate holds the cup against the leg's pull and the cup's weight.
                let f_plate = f_leg - w;
                let m_plate = m_leg - c.cross(&w);
                let p = frame.translation.vector;
                let m_face = m_plate - p.cross(&f_plate);
                let r = frame.rotation;
                Some((r.inverse() * -f_plate, r.inverse() * -m_face, r))
            })
            .collect()
    }
}
