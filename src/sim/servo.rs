//! The joints' drives: worm servos (speed-limited setpoint, drive and hold torque, stall)
//! and the passive ankles (spring-centred, or braked while their cup is one of two that
//! hold), in the multibody as implicit joint springs, elsewhere as rapier motors.

use super::{JointRef, Servo, Sim, SimEvent};
use crate::kin::convert::{pose_to_glam, pose_to_na};
use crate::model::{JointDrive, RobotModel};
use crate::scenario::Articulation;
use crate::sim::CupState;
use nalgebra::UnitQuaternion;
use rapier3d::prelude::*;

impl Sim {
    /// Moves the worm setpoints toward their commands at no more than the speed limit,
    /// applies the torque limit, detects stalls and writes the servos that changed.
    ///
    /// In the multibody articulation a worm servo is an implicit joint spring (stiffness
    /// `worm.stiffness`, damping `worm.damping`) whose rest angle is the setpoint, clamped
    /// to within `torque limit / stiffness` of the measured angle: the spring never pulls
    /// harder than the drive torque (while the setpoint moves) or the hold torque (while it
    /// rests), so an overloaded joint stalls instead of yielding. With impulse joints the
    /// same law is a rapier position motor with that clamp.
    pub(super) fn advance_worms(&mut self, model: &RobotModel) {
        let w = model.worm;
        let max_step = w.speed_limit * self.dt;
        let stall = w.stall_error_deg.to_radians();
        for j in 0..model.joints.len() {
            if model.joints[j].drive != JointDrive::Worm {
                continue;
            }
            let spring = self.is_spring(j);
            let s = self.servos[j];
            if !spring && s.command == s.setpoint && s.setpoint_vel == 0.0 {
                continue;
            }
            let reading = self.joint(model, j);
            let s = &mut self.servos[j];
            let err = s.setpoint - reading.q;
            if err.abs() > stall {
                if !s.stalled {
                    s.stalled = true;
                    let t = self.steps as f64 * self.dt;
                    self.events.push((
                        t,
                        SimEvent::WormStalled {
                            joint: model.joints[j].name.clone(),
                            error_deg: err.abs().to_degrees(),
                        },
                    ));
                }
                // A stalled worm does not wind its setpoint further ahead.
                s.setpoint_vel = 0.0;
            } else {
                if err.abs() < stall / 2.0 {
                    s.stalled = false;
                }
                let delta = (s.command - s.setpoint).clamp(-max_step, max_step);
                s.setpoint += delta;
                s.setpoint_vel = delta / self.dt;
            }
            let limit = if s.setpoint_vel == 0.0 {
                w.hold_torque
            } else {
                w.drive_torque
            };
            // The multibody damping acts on the joint rate alone; leading the rest angle by
            // damping/stiffness × setpoint rate makes the spring a PD on the setpoint's
            // angle and rate: k·(sp − q) + d·(sp_rate − q_rate). The joint torque
            // k·(rest − q) − d·q_rate is kept within ±limit by clamping the rest angle.
            let lead = w.damping / w.stiffness * s.setpoint_vel;
            let centre = reading.q + w.damping * reading.qd / w.stiffness;
            let reach = limit / w.stiffness;
            // A non-finite reading (the physics blew up) leaves the rest angle as it was:
            // the divergence check ends the run after this step.
            if centre.is_finite() && lead.is_finite() {
                s.rest = (s.setpoint + lead).clamp(centre - reach, centre + reach);
            }
            self.write_servo(model, j);
        }
    }

    /// Whether joint `j`'s servo is an implicit multibody joint spring (rest angle the
    /// clamped setpoint) rather than a rapier motor: every joint of the one multibody, the
    /// multibody joints of the per-leg articulation.
    pub(super) fn is_spring(&self, j: usize) -> bool {
        match self.articulation {
            Articulation::Multibody => true,
            Articulation::PerLeg => matches!(self.joints[j], JointRef::Multibody(_)),
            Articulation::CupRooted => {
                matches!(
                    self.joints[j],
                    JointRef::Multibody(_) | JointRef::Reversed(_)
                )
            }
            Articulation::Hybrid | Articulation::Impulse => false,
        }
    }

    pub(super) fn write_servo(&mut self, model: &RobotModel, j: usize) {
        let spring = self.is_spring(j);
        let (pos, vel, k, d, max) =
            servo_params(model, model.joints[j].drive, &self.servos[j], spring);
        let new = [pos, vel, k, d, max];
        if new == self.servos[j].written {
            return;
        }
        self.servos[j].written = new;
        let set = |data: &mut GenericJoint| {
            data.set_motor(JointAxis::AngX, pos, vel, k, d)
                .set_motor_max_force(JointAxis::AngX, max);
        };
        match self.joints[j] {
            JointRef::Multibody(h) | JointRef::Reversed(h) => {
                let dof = self.mb_dof[j];
                let pos = if matches!(self.joints[j], JointRef::Reversed(_)) {
                    -pos
                } else {
                    pos
                };
                if let Some((mb, id)) = self.world.multibody_joints.get_mut(h) {
                    // Every multibody joint is an implicit joint spring (no constraint
                    // row): worms at their clamped setpoint, ankles centred or braked.
                    if let Some(i) = dof {
                        mb.damping_mut()[i] = d;
                    }
                    if let Some(l) = mb.link_mut(id) {
                        l.joint.set_spring(3, k, pos);
                    }
                }
            }
            JointRef::Impulse(h) => {
                if let Some(jt) = self.world.impulse_joints.get_mut(h, true) {
                    set(&mut jt.data);
                }
            }
            // The ball joint's motors are set whole by `set_ball_brake`.
            JointRef::Ball { .. } => {}
        }
    }

    /// Engages the ankle brakes of the cups that are two of only two holding; frees the
    /// others (SPEC section 2, ankle brakes).
    pub(super) fn update_brakes(&mut self, model: &RobotModel) {
        let holding = self.cups_holding();
        for (li, limb) in model.limbs.iter().enumerate() {
            let want = holding == 2 && matches!(self.cups[li].state, CupState::Attached { .. });
            let was = self.servos[limb.ankle[0]].braked;
            if want == was {
                continue;
            }
            if let JointRef::Ball { joint, .. } = self.joints[limb.ankle[0]] {
                self.set_ball_brake(model, li, joint, want);
            }
            for &j in &limb.ankle {
                let q = self.joint(model, j).q;
                let s = &mut self.servos[j];
                s.braked = want;
                s.setpoint = if want { q } else { 0.0 };
                s.command = s.setpoint;
                self.write_servo(model, j);
            }
            let t = self.time();
            let name = limb.name.clone();
            self.emit(
                t,
                if want {
                    SimEvent::BrakeEngaged { limb: name }
                } else {
                    SimEvent::BrakeReleased { limb: name }
                },
            );
        }
    }

    /// The cup's rotation relative to the shank's ankle frame, for a limb's ball joint.
    fn ball_rotation(&self, joint: ImpulseJointHandle) -> UnitQuaternion<f64> {
        let jt = self
            .world
            .impulse_joints
            .get(joint)
            .expect("ankle joint exists");
        let p1 = pose_to_na(self.world.bodies[jt.body1()].position());
        let p2 = pose_to_na(self.world.bodies[jt.body2()].position());
        (p1 * pose_to_na(&jt.data.local_frame1)).rotation.inverse() * p2.rotation
    }

    /// Roll, pitch and yaw (rad) of a limb's ankle ball joint, decomposed in the URDF's
    /// axis order (x, then y, then z).
    pub(super) fn ball_angles(&self, joint: ImpulseJointHandle) -> [f64; 3] {
        xyz_angles(&self.ball_rotation(joint))
    }

    /// Brakes (or frees) an ankle ball joint: braked, stiff angular motors hold the angles
    /// it has now, in rapier's own per-axis measure (2·asin of the relative rotation's
    /// vector part), so that engaging causes no jump; free, it is spring-centred at zero.
    fn set_ball_brake(
        &mut self,
        model: &RobotModel,
        limb: usize,
        joint: ImpulseJointHandle,
        on: bool,
    ) {
        let rel = self.ball_rotation(joint);
        let q = rel.quaternion();
        let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
        let measure = |v: f64| 2.0 * (sign * v).clamp(-1.0, 1.0).asin();
        let hold = if on {
            [measure(q.i), measure(q.j), measure(q.k)]
        } else {
            [0.0; 3]
        };
        let data = ball_joint(model, limb, hold, on);
        if let Some(jt) = self.world.impulse_joints.get_mut(joint, true) {
            jt.data = data;
        }
    }
}
/// Servo parameters for a joint: (target pos, target vel, stiffness, damping, max torque).
/// `spring`: the joint is an implicit multibody spring (rest = the clamped setpoint).
pub(super) fn servo_params(
    model: &RobotModel,
    drive: JointDrive,
    s: &Servo,
    spring: bool,
) -> (f32, f32, f32, f32, f32) {
    match drive {
        JointDrive::Worm => {
            let w = model.worm;
            // Self-locking: the gear holds up to the hold torque while the setpoint rests;
            // while driven, the motor delivers at most its drive torque.
            let max = if s.setpoint_vel == 0.0 {
                w.hold_torque
            } else {
                w.drive_torque
            };
            if spring {
                (
                    s.rest as f32,
                    0.0,
                    w.stiffness as f32,
                    w.damping as f32,
                    max as f32,
                )
            } else {
                (
                    s.setpoint as f32,
                    s.setpoint_vel as f32,
                    w.stiffness as f32,
                    w.damping as f32,
                    max as f32,
                )
            }
        }
        JointDrive::Ankle => {
            let a = model.ankle;
            if s.braked {
                (
                    s.setpoint as f32,
                    0.0,
                    a.brake_stiffness as f32,
                    a.brake_damping as f32,
                    a.brake_torque as f32,
                )
            } else {
                (
                    0.0,
                    0.0,
                    a.stiffness as f32,
                    a.damping as f32,
                    a.brake_torque as f32,
                )
            }
        }
    }
}
/// A limb's ankle as one ball joint between shank and cup (hybrid articulation): frame 1
/// at the ankle centre in the shank frame, frame 2 the cup frame. Its angular motors hold
/// `targets` (rapier's per-axis measure): springs at zero while free, stiff while braked.
pub(super) fn ball_joint(
    model: &RobotModel,
    limb: usize,
    targets: [f64; 3],
    braked: bool,
) -> GenericJoint {
    let l = &model.limbs[limb];
    let a = model.ankle;
    let f1 = model.joints[l.ankle[0]].origin;
    let mut b = GenericJointBuilder::new(JointAxesMask::LIN_AXES)
        .local_frame1(pose_to_glam(&f1))
        .contacts_enabled(false);
    let (k, d) = if braked {
        (a.brake_stiffness, a.brake_damping)
    } else {
        (a.stiffness, a.damping)
    };
    for (i, axis) in [JointAxis::AngX, JointAxis::AngY, JointAxis::AngZ]
        .into_iter()
        .enumerate()
    {
        let jt = &model.joints[l.ankle[i]];
        b = b
            .motor_model(axis, MotorModel::ForceBased)
            .motor_position(axis, targets[i] as f32, k as f32, d as f32)
            .motor_max_force(axis, a.brake_torque as f32)
            .limits(axis, [jt.lower as f32, jt.upper as f32]);
    }
    b.build()
}

/// Angles (x, y, z) with `r = Rx(x)·Ry(y)·Rz(z)` (rad).
fn xyz_angles(r: &UnitQuaternion<f64>) -> [f64; 3] {
    let m = r.to_rotation_matrix();
    let m = m.matrix();
    let y = m[(0, 2)].clamp(-1.0, 1.0).asin();
    let x = (-m[(1, 2)]).atan2(m[(2, 2)]);
    let z = (-m[(0, 1)]).atan2(m[(0, 0)]);
    [x, y, z]
}
