//! Building the rapier world of a scenario: the steel surfaces, the robot's bodies at the
//! start pose, its joints in the chosen articulation, the cups that hold at the start.

use super::obstacle::Obstacle;
use super::servo::{ball_joint, servo_params};
use super::{groups, Cup, JointRef, LimitRows, Servo, Sim, Surface};
use crate::kin;
use crate::kin::convert::{pose_to_glam, vec_to_glam};
use crate::kin::shape::{shape_frame, shape_of};
use crate::model::{JointDrive, RobotModel};
use crate::scenario::{Articulation, Scenario};
use nalgebra::{Isometry3, Vector3};
use rapier3d::prelude::*;

impl Sim {
    /// The rapier world of `sc` with the robot at its start pose, the cups of
    /// `robot.attached` holding.
    pub fn new(model: &RobotModel, sc: &Scenario) -> Sim {
        let mut world = PhysicsWorld::new();
        world.gravity = vec_to_glam(&Vector3::from(sc.world.gravity));
        world.integration_parameters.dt = sc.sim.dt as f32;
        world.integration_parameters.num_solver_iterations = sc.sim.solver_iterations;

        // Surfaces: a fixed body each, at the world origin, with a thick slab collider.
        let mut surfaces = Vec::new();
        let floor = world.insert_body(RigidBodyBuilder::fixed());
        world.insert_collider(
            ColliderBuilder::cuboid(2.0, 2.0, 0.05)
                .translation(Vector::new(0.0, 0.0, -0.05))
                .friction(sc.world.floor_friction as f32)
                .collision_groups(groups::env()),
            Some(floor),
        );
        surfaces.push(Surface {
            name: "floor".into(),
            body: floor,
            point: Vector3::zeros(),
            normal: Vector3::z(),
            half_extent: [2.0, 2.0],
            center: Vector3::zeros(),
        });
        if let Some(w) = &sc.world.wall {
            let wall = world.insert_body(RigidBodyBuilder::fixed());
            world.insert_collider(
                ColliderBuilder::cuboid(0.025, (w.width / 2.0) as f32, (w.height / 2.0) as f32)
                    .translation(Vector::new(
                        (w.x + 0.025) as f32,
                        0.0,
                        (w.height / 2.0) as f32,
                    ))
                    .friction(w.friction as f32)
                    .collision_groups(groups::env()),
                Some(wall),
            );
            surfaces.push(Surface {
                name: "wall".into(),
                body: wall,
                point: Vector3::new(w.x, 0.0, 0.0),
                normal: -Vector3::x(),
                half_extent: [w.width / 2.0, w.height / 2.0],
                center: Vector3::new(w.x, 0.0, w.height / 2.0),
            });
        }

        // Robot bodies at the start pose.
        let (base, q0) = kin::start_pose(model, &sc.robot);
        let poses = kin::forward(model, &base, &q0);
        let hybrid = sc.sim.articulation == Articulation::Hybrid;
        // Hybrid: the two small links between the ankle axes ride on the cup's body.
        let mut merged_into: Vec<Option<usize>> = vec![None; model.links.len()];
        if hybrid {
            for l in &model.limbs {
                for &j in &l.ankle[..2] {
                    merged_into[model.joints[j].child] = Some(l.cup_link);
                }
            }
        }
        let mass_of = |li: usize, frame: &Isometry3<f64>| {
            let link = &model.links[li];
            let inertia =
                rapier3d::na::Matrix3::from_iterator(link.inertia.iter().map(|v| *v as f32));
            MassProperties::with_inertia_matrix(
                vec_to_glam(&link.com),
                link.mass as f32,
                glam_mat3(&inertia),
            )
            .transform_by(&pose_to_glam(frame))
        };
        let mut bodies = Vec::with_capacity(model.links.len());
        for (li, link) in model.links.iter().enumerate() {
            if merged_into[li].is_some() {
                bodies.push(RigidBodyHandle::invalid());
                continue;
            }
            let mut mprops = mass_of(li, &Isometry3::identity());
            for (mi, m) in merged_into.iter().enumerate() {
                if *m == Some(li) {
                    mprops += mass_of(mi, &(poses[li].inverse() * poses[mi]));
                }
            }
            let rb = RigidBodyBuilder::dynamic()
                .pose(pose_to_glam(&poses[li]))
                .additional_mass_properties(mprops)
                .angular_damping(0.0)
                .linear_damping(0.0)
                .can_sleep(false);
            let h = world.insert_body(rb);
            for s in &link.collision {
                let friction = if model.limbs.iter().any(|l| l.cup_link == li) {
                    model.cup.friction
                } else {
                    0.5
                };
                world.insert_collider(
                    ColliderBuilder::new(shape_of(&s.kind))
                        .position(pose_to_glam(&(s.origin * shape_frame(&s.kind))))
                        .density(0.0)
                        .friction(friction as f32)
                        .collision_groups(groups::robot()),
                    Some(h),
                );
            }
            bodies.push(h);
        }
        for (li, m) in merged_into.iter().enumerate() {
            if let Some(cup) = m {
                bodies[li] = bodies[*cup];
            }
        }

        // Joints.
        let mut joints = Vec::with_capacity(model.joints.len());
        let mut frames = Vec::with_capacity(model.joints.len());
        let mut servos = Vec::with_capacity(model.joints.len());
        for (ji, j) in model.joints.iter().enumerate() {
            let (mut data, f1, f2) = super::rooted::revolute(j);
            let servo = Servo {
                command: q0[ji],
                setpoint: q0[ji],
                setpoint_vel: 0.0,
                stalled: false,
                rest: q0[ji],
                braked: false,
                written: [f32::NAN; 5],
            };
            // Per leg: the hip yaw (the joint on the body) is an impulse joint with a motor.
            let hip_on_body = j.parent == model.root;
            let spring = match sc.sim.articulation {
                Articulation::Impulse => false,
                Articulation::PerLeg | Articulation::CupRooted => !hip_on_body,
                Articulation::Multibody | Articulation::Hybrid => true,
            };
            let (pos, vel, k, d, max) = servo_params(model, j.drive, &servo, spring);
            let spring_ankle = spring;
            if !spring_ankle {
                data.set_motor(JointAxis::AngX, pos, vel, k, d)
                    .set_motor_max_force(JointAxis::AngX, max);
            }
            let mut servo = servo;
            // Multibody joints get their springs once the multibody exists (below).
            servo.written = if spring_ankle {
                [f32::NAN; 5]
            } else {
                [pos, vel, k, d, max]
            };
            let (pb, cb) = (bodies[j.parent], bodies[j.child]);
            let r = match sc.sim.articulation {
                Articulation::Multibody => JointRef::Multibody(
                    world
                        .insert_multibody_joint(pb, cb, data)
                        .expect("the URDF tree was validated"),
                ),
                Articulation::Hybrid if j.drive == JointDrive::Worm => JointRef::Multibody(
                    world
                        .insert_multibody_joint(pb, cb, data)
                        .expect("the URDF tree was validated"),
                ),
                Articulation::Hybrid => {
                    let limb = &model.limbs[j.limb];
                    let axis = limb.ankle.iter().position(|&a| a == ji).unwrap_or(0);
                    let joint = if axis == 0 {
                        let ball = ball_joint(model, j.limb, [0.0; 3], false);
                        world.insert_impulse_joint(
                            bodies[model.joints[limb.ankle[0]].parent],
                            bodies[limb.cup_link],
                            ball,
                        )
                    } else {
                        match joints[limb.ankle[0]] {
                            JointRef::Ball { joint, .. } => joint,
                            _ => unreachable!("the roll axis comes first in tree order"),
                        }
                    };
                    JointRef::Ball { joint, axis }
                }
                Articulation::PerLeg if !hip_on_body => JointRef::Multibody(
                    world
                        .insert_multibody_joint(pb, cb, data)
                        .expect("the URDF tree was validated"),
                ),
                Articulation::Impulse | Articulation::PerLeg => {
                    JointRef::Impulse(world.insert_impulse_joint(pb, cb, data))
                }
                // Built once the cups that hold at the start are known (below).
                Articulation::CupRooted => JointRef::Impulse(ImpulseJointHandle::invalid()),
            };
            joints.push(r);
            frames.push((f1, f2));
            servos.push(servo);
        }
        let mut mb_dof = vec![None; model.joints.len()];
        // Every multibody (one, or one per leg), each once, in link order.
        let mut multibodies = Vec::new();
        for b in &bodies {
            if let Some(link) = world.multibody_joints.rigid_body_link(*b) {
                if !multibodies.contains(&link.multibody) {
                    multibodies.push(link.multibody);
                }
            }
        }
        for index in multibodies {
            // Multibody links start at coordinate 0: displace them to the start angles.
            let mb = world
                .multibody_joints
                .get_multibody_mut(index)
                .expect("multibody exists");
            // Each non-root link with the model joint it stands for (a root's own parent
            // joint, the per-leg hip yaw, is an impulse joint).
            let link_joints: Vec<(usize, usize)> = mb
                .links()
                .filter(|lk| !lk.is_root())
                .filter_map(|lk| {
                    let ci = bodies.iter().position(|b| *b == lk.rigid_body_handle())?;
                    Some((lk.assembly_id(), model.links[ci].parent_joint?))
                })
                .collect();
            let mut disp = vec![0.0f32; mb.ndofs()];
            for &(dof, ji) in &link_joints {
                disp[dof] = q0[ji] as f32;
                mb_dof[ji] = Some(dof);
                if model.joints[ji].drive == JointDrive::Worm {
                    mb.armature_mut()[dof] = model.worm.armature as f32;
                }
            }
            mb.apply_displacements(&disp);
            mb.forward_kinematics(&world.bodies, true);
            mb.update_rigid_bodies(&mut world.bodies, true);
        }

        let cups = model.limbs.iter().map(|l| Cup::new(&l.name)).collect();
        let obstacles = sc.obstacles.iter().cloned().map(Obstacle::new).collect();
        let mut sim = Sim {
            world,
            dt: sc.sim.dt,
            steps: 0,
            articulation: sc.sim.articulation,
            bodies,
            joints,
            frames,
            merged_into,
            link_joint: model
                .links
                .iter()
                .map(|l| {
                    l.parent_joint.map(|j| {
                        let jt = &model.joints[j];
                        (j, jt.parent, jt.origin, jt.axis)
                    })
                })
                .collect(),
            mb_dof,
            servos,
            cups,
            surfaces,
            obstacles,
            events: Vec::new(),
            diverged: None,
            queue: Vec::new(),
            limit_rows: LimitRows::default(),
            refilter_contacts: false,
            leg_momenta: Vec::new(),
            switches: Vec::new(),
        };
        for j in 0..model.joints.len() {
            sim.write_servo(model, j);
        }
        let attached = sc.attached();
        for (li, l) in model.limbs.iter().enumerate() {
            if attached.contains(&l.name) {
                let (face, _) = sim.cup_face(model, li);
                if let Some(s) = sim.nearest_surface(&face) {
                    sim.attach_now(model, li, s);
                }
            }
        }
        if sim.cup_rooted() {
            sim.rebuild_cup_rooted(model, &q0, &vec![0.0; q0.len()], None);
        }
        sim.events.clear();
        sim.update_brakes(model);
        sim.update_limit_rows(model);
        sim.events.clear();
        sim
    }
}

fn glam_mat3(m: &rapier3d::na::Matrix3<f32>) -> rapier3d::math::Matrix {
    rapier3d::math::Matrix::from_cols_array(&[
        m[(0, 0)],
        m[(1, 0)],
        m[(2, 0)],
        m[(0, 1)],
        m[(1, 1)],
        m[(2, 1)],
        m[(0, 2)],
        m[(1, 2)],
        m[(2, 2)],
    ])
}

#[cfg(test)]
mod tests {
    use crate::model::RobotModel;
    use crate::scenario::{Articulation, Scenario};
    use crate::sim::{JointRef, Sim};
    use std::path::Path;

    /// The per-leg articulation: the hip yaws are impulse joints, every other joint is in
    /// one of three leg multibodies, and the robot stands on its three cups (README
    /// "Speed": 0.083 mm of drift over 10.5 s).
    #[test]
    fn per_leg_articulation_stands_on_three_cups() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/stand.toml");
        let mut sc = Scenario::load(&path).expect("stand.toml");
        sc.sim.articulation = Articulation::PerLeg;
        let model = RobotModel::load(&sc.model_path).expect("model");
        let mut sim = Sim::new(&model, &sc);
        for (j, jt) in model.joints.iter().enumerate() {
            let on_body = jt.parent == model.root;
            assert_eq!(
                matches!(sim.joints[j], JointRef::Impulse(_)),
                on_body,
                "{}",
                jt.name
            );
        }
        assert_eq!(sim.world.multibody_joints.multibodies().count(), 3);
        let start = sim.base_pose(&model).translation.vector;
        for _ in 0..2000 {
            sim.step(&model);
        }
        let drift = (sim.base_pose(&model).translation.vector - start).norm();
        assert!(drift < 2e-4, "base drift {:.4} mm", drift * 1e3);
        assert_eq!(sim.cups_holding(), 3);
        assert!(sim.diverged().is_none());
    }
}
