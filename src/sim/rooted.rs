//! The cup-rooted articulation (`[sim] articulation = "cup_rooted"`, issue 27).
//!
//! Each leg whose cup holds is a multibody rooted at its cup: the cup is a fixed body while
//! it holds, and the leg hangs from it through the three ankle axes, the knee and the hip
//! pitch (5 DoF, each joint reversed: child to parent). The body is a rigid body joined to
//! each coxa by the hip yaw, an impulse joint with a position motor. A free leg is a
//! multibody rooted at its coxa (free root: hip pitch, knee, ankle axes, as in the URDF),
//! not at the body: the hip yaw's impulse joint then keeps its small constraint error
//! through a release, where a leg re-rooted at the body would jump by it (55 µm measured on
//! step_floor). At every grip and release the joints are rebuilt for the new set of held
//! cups, with every joint's angle and rate carried over: the rigid bodies keep their poses
//! and velocities, the new multibodies are set to the angles and rates measured just
//! before.
//!
//! A held cup's load is its leg's root wrench, from the leg's momentum balance over the
//! step (see [`Sim::rooted_cup_wrench`]).

use super::{JointRef, Sim};
use crate::kin::convert::{pose_to_glam, pose_to_na, rot_to_na, vec_to_glam, vec_to_na};
use crate::model::{Joint, JointDrive, RobotModel};
use crate::sim::CupState;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// A link's pose, centre-of-mass velocity (m/s) and angular velocity (rad/s), world.
pub(super) type LinkState = (Isometry3<f64>, Vector3<f64>, Vector3<f64>);

/// A revolute joint's rapier data with both frames: frame 1 on the parent link at the
/// joint origin, frame 2 on the child, each with its x axis along the joint axis.
pub(super) fn revolute(j: &Joint) -> (GenericJoint, Isometry3<f64>, Isometry3<f64>) {
    let axis_frame =
        UnitQuaternion::rotation_between(&Vector3::x(), &j.axis).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
        });
    let f1 = j.origin * Isometry3::from_parts(Translation3::identity(), axis_frame);
    let f2 = Isometry3::from_parts(Translation3::identity(), axis_frame);
    let data = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
        .local_frame1(pose_to_glam(&f1))
        .local_frame2(pose_to_glam(&f2))
        .limits(JointAxis::AngX, [j.lower as f32, j.upper as f32])
        .motor_model(JointAxis::AngX, MotorModel::ForceBased)
        .contacts_enabled(false)
        .build();
    (data, f1, f2)
}

/// The same joint from the child to the parent: its angle is minus the model's.
fn reversed(j: &Joint) -> GenericJoint {
    let (_, f1, f2) = revolute(j);
    GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
        .local_frame1(pose_to_glam(&f2))
        .local_frame2(pose_to_glam(&f1))
        .limits(JointAxis::AngX, [-j.upper as f32, -j.lower as f32])
        .motor_model(JointAxis::AngX, MotorModel::ForceBased)
        .contacts_enabled(false)
        .build()
}

/// A leg's links that move while its cup holds (coxa to the last ankle link).
pub(super) fn leg_links(model: &RobotModel, limb: usize) -> [usize; 5] {
    let l = &model.limbs[limb];
    [
        model.joints[l.worm[0]].child,
        model.joints[l.worm[1]].child,
        model.joints[l.worm[2]].child,
        model.joints[l.ankle[0]].child,
        model.joints[l.ankle[1]].child,
    ]
}

/// How far the links moved at one rebuild of the cup-rooted articulation: the largest
/// change over every link of its pose and of its velocity as the new articulation defines
/// them. A cup that grips stops where it is (the grip's own effect, as a fixed joint's
/// would be one step later): its leg's velocities are compared with the cup's rigid motion
/// taken out, and the cup's own speed is `grip_stop`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switch {
    /// s
    pub time: f64,
    /// m, largest link origin displacement
    pub position: f64,
    /// rad, largest link rotation
    pub rotation: f64,
    /// m/s, largest change of a link's centre-of-mass velocity
    pub velocity: f64,
    /// rad/s, largest change of a link's angular velocity
    pub spin: f64,
    /// m/s, the speed of the cups that gripped at this switch (stopped by the grip)
    pub grip_stop: f64,
}

/// Linear momentum (N·s) and angular momentum about the world origin (N·m·s) of a set of
/// links, with the centres of mass (m) they were taken at.
#[derive(Debug, Clone, Default)]
pub(super) struct Momentum {
    pub linear: Vector3<f64>,
    pub angular: Vector3<f64>,
    /// Per link: mass (kg) and centre of mass (world, m).
    pub coms: Vec<(f64, Vector3<f64>)>,
    /// The hip yaw's anchor on the body (world, m) at the start of the step.
    pub hip_anchor: Vector3<f64>,
}

impl Sim {
    /// Whether the articulation is the cup-rooted one.
    pub(super) fn cup_rooted(&self) -> bool {
        self.articulation == crate::scenario::Articulation::CupRooted
    }

    /// Rebuilds the joints for the cups holding now, carrying the measured joint angles and
    /// rates over (cup-rooted articulation).
    pub(super) fn rebuild_now(&mut self, model: &RobotModel) {
        let readings: Vec<_> = (0..model.joints.len())
            .map(|j| self.joint(model, j))
            .collect();
        let q: Vec<f64> = readings.iter().map(|r| r.q).collect();
        let qd: Vec<f64> = readings.iter().map(|r| r.qd).collect();
        let dynamic: Vec<bool> = self
            .bodies
            .iter()
            .map(|&b| self.world.bodies[b].is_dynamic())
            .collect();
        let states = self.link_states();
        let before: Vec<_> = states
            .iter()
            .zip(dynamic)
            .map(|(&(p, v, w), d)| (p, v, w, d))
            .collect();
        self.rebuild_cup_rooted(model, &q, &qd, Some(&states));
        let after = self.link_states();
        let mut sw = Switch {
            time: self.time(),
            position: 0.0,
            rotation: 0.0,
            velocity: 0.0,
            spin: 0.0,
            grip_stop: 0.0,
        };
        for (li, limb) in model.limbs.iter().enumerate() {
            let cup = limb.cup_link;
            let gripped = before[cup].3 && !self.world.bodies[self.bodies[cup]].is_dynamic();
            let (cup_pose, v_cup, w_cup) = (before[cup].0, before[cup].1, before[cup].2);
            let c_cup = cup_pose * nalgebra::Point3::from(model.links[cup].com);
            if gripped {
                sw.grip_stop = sw.grip_stop.max(v_cup.norm());
            }
            let links = leg_links(model, li);
            for l in links.iter().copied().chain([cup]) {
                let (p0, mut v0, mut w0, _) = before[l];
                let (p1, v1, w1) = after[l];
                if gripped {
                    if l == cup {
                        continue;
                    }
                    let c = p0 * nalgebra::Point3::from(model.links[l].com);
                    v0 -= v_cup + w_cup.cross(&(c - c_cup));
                    w0 -= w_cup;
                }
                sw.position = sw
                    .position
                    .max((p1.translation.vector - p0.translation.vector).norm());
                sw.rotation = sw.rotation.max(p1.rotation.angle_to(&p0.rotation));
                sw.velocity = sw.velocity.max((v1 - v0).norm());
                sw.spin = sw.spin.max((w1 - w0).norm());
            }
        }
        let root = model.root;
        let (p0, v0, w0, _) = before[root];
        let (p1, v1, w1) = after[root];
        sw.position = sw
            .position
            .max((p1.translation.vector - p0.translation.vector).norm());
        sw.rotation = sw.rotation.max(p1.rotation.angle_to(&p0.rotation));
        sw.velocity = sw.velocity.max((v1 - v0).norm());
        sw.spin = sw.spin.max((w1 - w0).norm());
        self.switches.push(sw);
        let t = self.time();
        self.emit(t, super::SimEvent::Rearticulated { switch: sw });
    }

    /// The rebuilds of the cup-rooted articulation so far, with how far the links moved.
    pub fn switches(&self) -> &[Switch] {
        &self.switches
    }

    /// Every link's pose, centre-of-mass velocity and angular velocity as the articulation
    /// defines them now: a multibody link's from its multibody's generalised velocity.
    fn link_states(&self) -> Vec<LinkState> {
        self.bodies
            .iter()
            .map(|&b| {
                let rb = &self.world.bodies[b];
                let pose = pose_to_na(rb.position());
                if let Some(link) = self.world.multibody_joints.rigid_body_link(b) {
                    if let Some(mb) = self.world.multibody_joints.get_multibody(link.multibody) {
                        let j = mb.body_jacobian(link.id);
                        let v = j * mb.generalized_velocity();
                        return (
                            pose,
                            Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64),
                            Vector3::new(v[3] as f64, v[4] as f64, v[5] as f64),
                        );
                    }
                }
                (pose, vec_to_na(rb.linvel()), vec_to_na(rb.angvel()))
            })
            .collect()
    }

    /// Builds the cup-rooted joints for the cups holding now, with joint angles `q` (rad)
    /// and rates `qd` (rad/s), model order. Any joints of the robot there are go first.
    ///
    /// `states`: every link's pose, velocity and angular velocity as the articulation
    /// defined them before (none at the start: at rest).
    pub(super) fn rebuild_cup_rooted(
        &mut self,
        model: &RobotModel,
        q: &[f64],
        qd: &[f64],
        states: Option<&[LinkState]>,
    ) {
        // Children first, so that every handle stays valid while its parents go.
        for j in (0..model.joints.len()).rev() {
            match self.joints[j] {
                JointRef::Multibody(h) | JointRef::Reversed(h) => {
                    self.world.remove_multibody_joint(h)
                }
                JointRef::Impulse(h) => {
                    self.world.remove_impulse_joint(h);
                }
                JointRef::Ball { .. } => unreachable!("no ball joints in the cup-rooted build"),
            }
            self.joints[j] = JointRef::Impulse(ImpulseJointHandle::invalid());
            self.mb_dof[j] = None;
        }
        let held: Vec<bool> = self
            .cups
            .iter()
            .map(|c| matches!(c.state, CupState::Attached { .. }))
            .collect();
        for (li, l) in model.limbs.iter().enumerate() {
            let rb = &mut self.world.bodies[self.bodies[l.cup_link]];
            let ty = if held[li] {
                RigidBodyType::Fixed
            } else {
                RigidBodyType::Dynamic
            };
            if rb.body_type() != ty {
                rb.set_body_type(ty, true);
            }
        }
        for (li, l) in model.limbs.iter().enumerate() {
            let chain = [
                l.worm[0], l.worm[1], l.worm[2], l.ankle[0], l.ankle[1], l.ankle[2],
            ];
            let (data, _, _) = revolute(&model.joints[l.worm[0]]);
            let jt = &model.joints[l.worm[0]];
            let h = self.world.insert_impulse_joint(
                self.bodies[jt.parent],
                self.bodies[jt.child],
                data,
            );
            self.joints[l.worm[0]] = JointRef::Impulse(h);
            if held[li] {
                // From the cup up: the cup (fixed) is the root.
                for &j in chain[1..].iter().rev() {
                    let jt = &model.joints[j];
                    let h = self
                        .world
                        .insert_multibody_joint(
                            self.bodies[jt.child],
                            self.bodies[jt.parent],
                            reversed(jt),
                        )
                        .expect("a leg chain is a tree");
                    self.joints[j] = JointRef::Reversed(h);
                }
            } else {
                // From the coxa out, the coxa a free root where it is.
                for &j in &chain[1..] {
                    let jt = &model.joints[j];
                    let (data, _, _) = revolute(jt);
                    let h = self
                        .world
                        .insert_multibody_joint(self.bodies[jt.parent], self.bodies[jt.child], data)
                        .expect("a leg chain is a tree");
                    self.joints[j] = JointRef::Multibody(h);
                }
            }
        }
        if let Some(states) = states {
            // A body's velocity is its multibody's while it is in one: carry that over.
            for (l, &(_, v, w)) in states.iter().enumerate() {
                let rb = &mut self.world.bodies[self.bodies[l]];
                if rb.is_dynamic() {
                    rb.set_linvel(vec_to_glam(&v), false);
                    rb.set_angvel(vec_to_glam(&w), false);
                }
            }
        }
        self.set_multibody_state(model, q, qd);
        for s in &mut self.servos {
            s.written = [f32::NAN; 5];
        }
        for j in 0..model.joints.len() {
            self.write_servo(model, j);
        }
        self.update_limit_rows(model);
    }

    /// Sets every multibody's coordinates and rates to `q`, `qd` (model order; a reversed
    /// joint takes minus both) and the free root's to its body's velocity, then places the
    /// links.
    fn set_multibody_state(&mut self, model: &RobotModel, q: &[f64], qd: &[f64]) {
        let mut multibodies = Vec::new();
        for b in &self.bodies {
            if let Some(link) = self.world.multibody_joints.rigid_body_link(*b) {
                if !multibodies.contains(&link.multibody) {
                    multibodies.push(link.multibody);
                }
            }
        }
        for index in multibodies {
            let mb = self
                .world
                .multibody_joints
                .get_multibody_mut(index)
                .expect("multibody exists");
            // The root's type (free or fixed) settles here; the DoF offsets follow it.
            mb.forward_kinematics(&self.world.bodies, true);
            let root = mb.root().rigid_body_handle();
            let mut disp = vec![0.0f32; mb.ndofs()];
            let mut vel = vec![0.0f32; mb.ndofs()];
            if self.world.bodies[root].is_dynamic() {
                let rb = &self.world.bodies[root];
                let (v, w) = (rb.linvel(), rb.angvel());
                vel[..6].copy_from_slice(&[v.x, v.y, v.z, w.x, w.y, w.z]);
            }
            let links: Vec<(RigidBodyHandle, usize)> = mb
                .links()
                .filter(|lk| !lk.is_root())
                .map(|lk| (lk.rigid_body_handle(), lk.assembly_id()))
                .collect();
            for (body, dof) in links {
                let Some(j) = (0..model.joints.len()).find(|&j| match self.joints[j] {
                    JointRef::Multibody(h) | JointRef::Reversed(h) => {
                        h == MultibodyJointHandle(body.0)
                    }
                    _ => false,
                }) else {
                    continue;
                };
                let sign = if matches!(self.joints[j], JointRef::Reversed(_)) {
                    -1.0
                } else {
                    1.0
                };
                disp[dof] = (sign * q[j]) as f32;
                vel[dof] = (sign * qd[j]) as f32;
                self.mb_dof[j] = Some(dof);
                if model.joints[j].drive == JointDrive::Worm {
                    mb.armature_mut()[dof] = model.worm.armature as f32;
                }
            }
            mb.apply_displacements(&disp);
            mb.generalized_velocity_mut()
                .iter_mut()
                .zip(&vel)
                .for_each(|(g, v)| *g = *v);
            mb.forward_kinematics(&self.world.bodies, true);
            mb.update_rigid_bodies(&mut self.world.bodies, true);
        }
    }

    /// The momentum of each held leg's moving links now (cup-rooted articulation; `None`
    /// for a leg whose cup does not hold).
    pub(super) fn leg_momenta(&self, model: &RobotModel) -> Vec<Option<Momentum>> {
        (0..model.limbs.len())
            .map(|li| {
                let CupState::Attached { .. } = self.cups[li].state else {
                    return None;
                };
                let mut m = Momentum::default();
                for link in leg_links(model, li) {
                    let rb = &self.world.bodies[self.bodies[link]];
                    let mass = model.links[link].mass;
                    let pose = pose_to_na(rb.position());
                    let c = pose * nalgebra::Point3::from(model.links[link].com);
                    let r = pose.rotation.to_rotation_matrix();
                    let inertia = r.matrix() * model.links[link].inertia * r.matrix().transpose();
                    let v = vec_to_na(rb.linvel());
                    let w = vec_to_na(rb.angvel());
                    m.linear += mass * v;
                    m.angular += inertia * w + c.coords.cross(&(mass * v));
                    m.coms.push((mass, c.coords));
                }
                if let JointRef::Impulse(h) = self.joints[model.limbs[li].worm[0]] {
                    if let Some(jt) = self.world.impulse_joints.get(h) {
                        let p1 = pose_to_na(self.world.bodies[jt.body1()].position())
                            * pose_to_na(&jt.data.local_frame1);
                        m.hip_anchor = p1.translation.vector;
                    }
                }
                Some(m)
            })
            .collect()
    }

    /// The force (N) and moment about the world origin (N·m) the held cup of `limb` exerts
    /// on its leg over the last step: the leg's momentum change less gravity and the hip
    /// yaw joint's force and moment on the coxa (rapier reports a joint's last substep
    /// impulse on its body 1, in frame 1; the angular rows act on the quaternion's vector
    /// part, half the angle, except the motor's, which acts on the angle itself).
    pub(super) fn rooted_cup_wrench(
        &self,
        model: &RobotModel,
        limb: usize,
        before: &Momentum,
        after: &Momentum,
        gravity: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let mut f = (after.linear - before.linear) / self.dt;
        let mut m = (after.angular - before.angular) / self.dt;
        for &(mass, c) in &before.coms {
            f -= gravity * mass;
            m -= c.cross(&(gravity * mass));
        }
        if let JointRef::Impulse(h) = self.joints[model.limbs[limb].worm[0]] {
            if let Some(jt) = self.world.impulse_joints.get(h) {
                let substep =
                    self.dt / self.world.integration_parameters.num_solver_iterations as f64;
                let rot = rot_to_na(*self.world.bodies[jt.body1()].rotation())
                    * pose_to_na(&jt.data.local_frame1).rotation;
                let imp = jt.impulses;
                let axis_x = jt.data.motors[3].impulse + jt.data.limits[3].impulse;
                let lin = Vector3::new(imp[0] as f64, imp[1] as f64, imp[2] as f64);
                let ang = Vector3::new(
                    axis_x as f64,
                    imp[4] as f64 * super::ANGULAR_IMPULSE_TO_MOMENT,
                    imp[5] as f64 * super::ANGULAR_IMPULSE_TO_MOMENT,
                );
                // On the coxa: the opposite of what body 1 (the body) gets.
                let f_hip = -(rot * lin) / substep;
                let m_hip = -(rot * ang) / substep;
                f -= f_hip;
                m -= before.hip_anchor.cross(&f_hip) + m_hip;
            }
        }
        (f, m)
    }
}
