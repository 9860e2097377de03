//! The rapier world of SPEC section 3: steel floor and wall, the robot as an
//! articulated body, suction cups as fixed joints that can let go, worm joints as
//! self-locking position servos, braked passive ankles, scheduled obstacles.
//!
//! Commands (worm targets, cup vacuum on/off) are applied at one place, the start of
//! [`Sim::step`]; nothing inside the physics calls a planner.

pub mod convert;
mod cup;
pub mod obstacle;

pub use cup::{Cup, CupLoad, CupState, LoadKind, Surface};

use crate::kin;
use crate::model::{JointDrive, RobotModel};
use crate::scenario::{Articulation, Scenario};
use convert::{pose_to_glam, pose_to_na, rot_to_na, vec_to_glam, vec_to_na};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use obstacle::Obstacle;
use rapier3d::prelude::*;

/// Collision groups: the robot does not collide with itself (the kinematic checker
/// handles self-collision); it collides with the surfaces and the obstacles.
pub mod groups {
    use rapier3d::prelude::*;
    pub const ROBOT: Group = Group::GROUP_1;
    pub const ENV: Group = Group::GROUP_2;
    pub const OBSTACLE: Group = Group::GROUP_3;
    pub fn robot() -> InteractionGroups {
        InteractionGroups::new(ROBOT, ENV.union(OBSTACLE), InteractionTestMode::And)
    }
    pub fn env() -> InteractionGroups {
        InteractionGroups::new(ENV, ROBOT, InteractionTestMode::And)
    }
    pub fn obstacle() -> InteractionGroups {
        InteractionGroups::new(OBSTACLE, ROBOT, InteractionTestMode::And)
    }
}

/// Something that happened in the world, with the simulated time (s).
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub time: f64,
    pub kind: EventKind,
}

#[derive(Debug, Clone, PartialEq)]
pub enum EventKind {
    ObstacleSpawned {
        name: String,
    },
    ObstacleDespawned {
        name: String,
    },
    /// The planner learned of the obstacle (after the perception latency).
    ObstaclePerceived {
        name: String,
    },
    CupAttaching {
        limb: String,
        surface: String,
    },
    CupAttached {
        limb: String,
        surface: String,
    },
    CupReleased {
        limb: String,
    },
    /// A holding limit was exceeded: `load` (N or N·m) against `limit`.
    CupLost {
        limb: String,
        kind: LoadKind,
        load: f64,
        limit: f64,
    },
    BrakeEngaged {
        limb: String,
    },
    BrakeReleased {
        limb: String,
    },
    WormStalled {
        joint: String,
        error_deg: f64,
    },
    PhysicsDiverged {
        reason: String,
    },
    /// The planner entered a new phase of its task.
    Phase {
        label: String,
    },
    /// A planner's solve ended.
    Planned {
        planner: String,
        status: String,
        detail: String,
    },
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EventKind::ObstacleSpawned { name } => write!(f, "obstacle '{name}' spawned"),
            EventKind::ObstacleDespawned { name } => write!(f, "obstacle '{name}' vanished"),
            EventKind::ObstaclePerceived { name } => write!(f, "obstacle '{name}' perceived"),
            EventKind::CupAttaching { limb, surface } => {
                write!(f, "cup {limb} attaching to {surface} (vacuum building)")
            }
            EventKind::CupAttached { limb, surface } => {
                write!(f, "cup {limb} attached to {surface}")
            }
            EventKind::CupReleased { limb } => write!(f, "cup {limb} released"),
            EventKind::CupLost {
                limb,
                kind,
                load,
                limit,
            } => {
                write!(
                    f,
                    "cup {limb} LOST: {} {:.2} {} over its limit {:.2}",
                    kind.name(),
                    load,
                    kind.unit(),
                    limit
                )
            }
            EventKind::BrakeEngaged { limb } => write!(f, "ankle brake {limb} engaged"),
            EventKind::BrakeReleased { limb } => write!(f, "ankle brake {limb} released"),
            EventKind::WormStalled { joint, error_deg } => {
                write!(f, "worm joint {joint} stalled ({error_deg:.2} deg behind)")
            }
            EventKind::PhysicsDiverged { reason } => write!(f, "physics diverged: {reason}"),
            EventKind::Phase { label } => write!(f, "phase: {label}"),
            EventKind::Planned {
                planner,
                status,
                detail,
            } => write!(f, "planner {planner}: {status} ({detail})"),
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum JointRef {
    Multibody(MultibodyJointHandle),
    Impulse(ImpulseJointHandle),
    /// One axis (0 roll, 1 pitch, 2 yaw) of a limb's ankle ball joint (hybrid articulation).
    Ball {
        joint: ImpulseJointHandle,
        axis: usize,
    },
}

/// Servo state of one joint. Worm joints track `command` through a speed-limited
/// setpoint; ankle joints are springs centred at 0, or brakes holding `setpoint`.
#[derive(Debug, Clone, Copy)]
pub struct Servo {
    /// rad, what the controller asked for
    pub command: f64,
    /// rad, the speed-limited setpoint the motor tracks
    pub setpoint: f64,
    /// rad/s
    pub setpoint_vel: f64,
    pub stalled: bool,
    /// rad, the spring rest angle actually applied (the setpoint within the torque limit)
    pub rest: f64,
    /// Ankle only: braked.
    pub braked: bool,
    /// The motor parameters written to rapier last (pos, vel, k, d, max).
    written: [f32; 5],
}

/// A link's parent joint, parent link, joint origin (in the parent) and axis.
type LinkJoint = (usize, usize, Isometry3<f64>, nalgebra::Unit<Vector3<f64>>);

/// Measured state of a joint.
#[derive(Debug, Clone, Copy, Default)]
pub struct JointReading {
    /// rad
    pub q: f64,
    /// rad/s
    pub qd: f64,
    /// N·m, estimated from the servo law and its clamp
    pub torque: f64,
}

/// The run's physics state. Built from the immutable model and scenario.
pub struct Sim {
    pub world: PhysicsWorld,
    /// s
    pub dt: f64,
    pub steps: u64,
    pub articulation: Articulation,
    /// Rigid body of each model link.
    pub bodies: Vec<RigidBodyHandle>,
    joints: Vec<JointRef>,
    /// Joint frames (frame 1 on the parent, frame 2 on the child), for impulse readings.
    frames: Vec<(Isometry3<f64>, Isometry3<f64>)>,
    /// Hybrid articulation: the cup link whose body carries this (small ankle) link.
    merged_into: Vec<Option<usize>>,
    /// Per link: its parent joint, the parent link, the joint origin and axis.
    link_joint: Vec<Option<LinkJoint>>,
    /// Multibody articulation: each joint's offset in the generalised coordinates.
    mb_dof: Vec<Option<usize>>,
    pub servos: Vec<Servo>,
    pub cups: Vec<Cup>,
    pub surfaces: Vec<Surface>,
    pub obstacles: Vec<Obstacle>,
    /// Events since the runner last drained them.
    pub events: Vec<Event>,
    pub diverged: Option<String>,
}

/// Joint angular impulse (per substep) to moment (N·m): see `check_cup_loads`.
pub const ANGULAR_IMPULSE_TO_MOMENT: f64 = 0.5;

/// Largest speed (m/s) of a robot link before the run counts as blown up.
pub const DIVERGED_SPEED: f64 = 50.0;

impl Sim {
    /// The start configuration of the scenario: every leg at the stance angles, cups
    /// flush on the floor. Returns the base pose and the joint vector.
    pub fn start_pose(model: &RobotModel, sc: &Scenario) -> (Isometry3<f64>, Vec<f64>) {
        let mut q = vec![0.0; model.joints.len()];
        for (li, l) in model.limbs.iter().enumerate() {
            q[l.worm[0]] = sc.robot.stance_hip_yaw_deg[li].to_radians();
            q[l.worm[1]] = sc.robot.stance_hip_pitch_deg.to_radians();
            q[l.worm[2]] = sc.robot.stance_knee_deg.to_radians();
        }
        let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, sc.robot.base_yaw_deg.to_radians());
        let probe = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), rot);
        // Each cup flush on the floor: the ankle pitch that turns the cup axis straight
        // down (golden-section search over the ankle's range).
        for l in &model.limbs {
            let j = l.ankle[1];
            let misalign = |a: f64, q: &mut Vec<f64>| {
                q[j] = a;
                let poses = kin::forward(model, &probe, q);
                1.0 - kin::cup_face(model, &poses, l.cup_link)
                    .1
                    .dot(&-Vector3::z())
            };
            let (mut lo, mut hi) = (model.joints[j].lower, model.joints[j].upper);
            let g = 0.618_033_988_749_895;
            for _ in 0..80 {
                let a = hi - g * (hi - lo);
                let b = lo + g * (hi - lo);
                if misalign(a, &mut q) < misalign(b, &mut q) {
                    hi = b;
                } else {
                    lo = a;
                }
            }
            q[j] = 0.5 * (lo + hi);
        }
        let poses = kin::forward(model, &probe, &q);
        let lowest = model
            .limbs
            .iter()
            .map(|l| kin::cup_face(model, &poses, l.cup_link).0.z)
            .fold(f64::INFINITY, f64::min);
        let base = Isometry3::from_parts(
            Translation3::new(sc.robot.base_xy[0], sc.robot.base_xy[1], -lowest),
            rot,
        );
        (base, q)
    }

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
        let (base, q0) = Sim::start_pose(model, sc);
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
            let axis_frame = UnitQuaternion::rotation_between(&Vector3::x(), &j.axis)
                .unwrap_or_else(|| {
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
                });
            let f1 = j.origin * Isometry3::from_parts(Translation3::identity(), axis_frame);
            let f2 = Isometry3::from_parts(Translation3::identity(), axis_frame);
            let mut data = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(pose_to_glam(&f1))
                .local_frame2(pose_to_glam(&f2))
                .limits(JointAxis::AngX, [j.lower as f32, j.upper as f32])
                .motor_model(JointAxis::AngX, MotorModel::ForceBased)
                .contacts_enabled(false)
                .build();
            let servo = Servo {
                command: q0[ji],
                setpoint: q0[ji],
                setpoint_vel: 0.0,
                stalled: false,
                rest: q0[ji],
                braked: false,
                written: [f32::NAN; 5],
            };
            let spring = sc.sim.articulation != Articulation::Impulse;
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
                Articulation::Impulse => {
                    JointRef::Impulse(world.insert_impulse_joint(pb, cb, data))
                }
            };
            joints.push(r);
            frames.push((f1, f2));
            servos.push(servo);
        }
        let mut mb_dof = vec![None; model.joints.len()];
        if sc.sim.articulation != Articulation::Impulse {
            // Multibody links start at coordinate 0: displace them to the start angles.
            if let Some(link) = world
                .multibody_joints
                .rigid_body_link(bodies[model.root])
                .copied()
            {
                let mb = world
                    .multibody_joints
                    .get_multibody_mut(link.multibody)
                    .expect("multibody exists");
                let mut disp = vec![0.0f32; mb.ndofs()];
                for lk in mb.links() {
                    let child = bodies.iter().position(|b| *b == lk.rigid_body_handle());
                    if let Some(ci) = child {
                        if let Some(ji) = model.links[ci].parent_joint {
                            disp[lk.assembly_id()] = q0[ji] as f32;
                        }
                    }
                }
                for (i, v) in model_worm_armature(model, mb, &bodies).into_iter() {
                    mb.armature_mut()[i] = v;
                }
                for lk in mb.links() {
                    if let Some(ci) = bodies.iter().position(|b| *b == lk.rigid_body_handle()) {
                        if let Some(ji) = model.links[ci].parent_joint {
                            mb_dof[ji] = Some(lk.assembly_id());
                        }
                    }
                }
                mb.apply_displacements(&disp);
                mb.forward_kinematics(&world.bodies, true);
                mb.update_rigid_bodies(&mut world.bodies, true);
            }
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
        sim.events.clear();
        sim.update_brakes(model);
        sim.events.clear();
        sim
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// World pose of a link.
    pub fn link_pose(&self, link: usize) -> Isometry3<f64> {
        if self.merged_into[link].is_some() {
            // A small ankle link riding on the cup body: from its parent and its angle.
            let (j, parent, origin, axis) =
                self.link_joint[link].expect("merged links have a parent joint");
            let JointRef::Ball { joint, axis: k } = self.joints[j] else {
                unreachable!("merged links hang from ball-joint axes")
            };
            let q = self.ball_angles(joint)[k];
            return self.link_pose(parent) * origin * UnitQuaternion::from_axis_angle(&axis, q);
        }
        pose_to_na(self.world.bodies[self.bodies[link]].position())
    }

    /// World poses of every link.
    pub fn link_poses(&self) -> Vec<Isometry3<f64>> {
        (0..self.bodies.len()).map(|l| self.link_pose(l)).collect()
    }

    /// Face centre and outward axis of a limb's cup (world).
    pub fn cup_face(&self, model: &RobotModel, limb: usize) -> (Vector3<f64>, Vector3<f64>) {
        let p = self.link_pose(model.limbs[limb].cup_link);
        (
            (p * nalgebra::Point3::new(model.cup_geom.face_offset, 0.0, 0.0)).coords,
            p.rotation * Vector3::x(),
        )
    }

    /// Reads angle, rate and estimated torque of joint `j`.
    pub fn joint(&self, model: &RobotModel, j: usize) -> JointReading {
        let (q, qd) = match self.joints[j] {
            JointRef::Multibody(h) => {
                let (mb, id) = self.world.multibody_joints.get(h).expect("joint exists");
                let link = mb.link(id).expect("link exists");
                (
                    link.joint().coords()[3] as f64,
                    mb.joint_velocity(link)[0] as f64,
                )
            }
            JointRef::Ball { joint, axis } => {
                let jt = self
                    .world
                    .impulse_joints
                    .get(joint)
                    .expect("ankle joint exists");
                let f1 = pose_to_na(&jt.data.local_frame1);
                let p1 =
                    self.link_pose(model.joints[model.limbs[model.joints[j].limb].ankle[0]].parent);
                let w1 = vec_to_na(self.world.bodies[jt.body1()].angvel());
                let w2 = vec_to_na(self.world.bodies[jt.body2()].angvel());
                let rel_w = (p1 * f1).rotation.inverse() * (w2 - w1);
                (self.ball_angles(joint)[axis], rel_w[axis])
            }
            JointRef::Impulse(_) => {
                let jt = &model.joints[j];
                let (f1, f2) = self.frames[j];
                let pp = self.link_pose(jt.parent);
                let cp = self.link_pose(jt.child);
                let rel = (pp * f1).inverse() * (cp * f2);
                let r = rel.rotation.quaternion();
                let q = 2.0 * r.i.atan2(r.w);
                let q = if q > std::f64::consts::PI {
                    q - 2.0 * std::f64::consts::PI
                } else if q < -std::f64::consts::PI {
                    q + 2.0 * std::f64::consts::PI
                } else {
                    q
                };
                let wp = vec_to_na(self.world.bodies[self.bodies[jt.parent]].angvel());
                let wc = vec_to_na(self.world.bodies[self.bodies[jt.child]].angvel());
                let axis = (pp * f1).rotation * Vector3::x();
                (q, (wc - wp).dot(&axis))
            }
        };
        let s = &self.servos[j];
        let (pos, vel, k, d, max) = (
            s.written[0] as f64,
            s.written[1] as f64,
            s.written[2] as f64,
            s.written[3] as f64,
            s.written[4] as f64,
        );
        let torque = (k * (pos - q) + d * (vel - qd)).clamp(-max, max);
        JointReading { q, qd, torque }
    }

    /// Sets the worm joints' commanded angles (rad), in model joint order; entries for
    /// ankle joints are ignored.
    pub fn command_worms(&mut self, model: &RobotModel, targets: &[f64]) {
        for (j, jt) in model.joints.iter().enumerate() {
            if jt.drive == JointDrive::Worm {
                self.servos[j].command = targets[j];
            }
        }
    }

    /// Switches a cup's vacuum on: it attaches when the conditions hold.
    pub fn arm_cup(&mut self, limb: usize) {
        if matches!(self.cups[limb].state, CupState::Free | CupState::Lost) {
            self.cups[limb].state = CupState::Armed;
        }
    }

    /// Switches a cup's vacuum off and removes its joint.
    pub fn release_cup(&mut self, model: &RobotModel, limb: usize) {
        if let CupState::Attached { joint, .. } = self.cups[limb].state {
            self.world.remove_impulse_joint(joint);
        }
        if !matches!(self.cups[limb].state, CupState::Free) {
            self.cups[limb].state = CupState::Free;
            let t = self.time();
            self.events.push(Event {
                time: t,
                kind: EventKind::CupReleased {
                    limb: model.limbs[limb].name.clone(),
                },
            });
        }
        self.update_brakes(model);
    }

    /// Number of cups holding.
    pub fn cups_holding(&self) -> usize {
        self.cups
            .iter()
            .filter(|c| matches!(c.state, CupState::Attached { .. }))
            .count()
    }

    /// Advances the world by one physics step.
    pub fn step(&mut self, model: &RobotModel) {
        let t = self.time();
        let step = self.steps;
        // Obstacle schedule, at step granularity.
        for i in 0..self.obstacles.len() {
            let o = &self.obstacles[i];
            let spawn_step = (o.spec.spawn / self.dt).round() as u64;
            if o.body.is_none() && o.spawned_at.is_none() && step >= spawn_step {
                let name = o.spec.name.clone();
                self.obstacles[i].spawn(&mut self.world, t);
                self.events.push(Event {
                    time: t,
                    kind: EventKind::ObstacleSpawned { name },
                });
            }
            let o = &self.obstacles[i];
            if let (Some(d), Some(_)) = (o.spec.despawn, o.body) {
                if step >= (d / self.dt).round() as u64 {
                    let name = o.spec.name.clone();
                    self.obstacles[i].despawn(&mut self.world, t);
                    self.events.push(Event {
                        time: t,
                        kind: EventKind::ObstacleDespawned { name },
                    });
                }
            }
            self.obstacles[i].drive(&mut self.world, t + self.dt);
        }
        self.advance_worms(model);
        self.world.step();
        self.steps += 1;
        self.check_cup_loads(model);
        self.check_divergence();
    }

    /// Moves the worm setpoints toward their commands at no more than the speed limit,
    /// applies the torque limit, detects stalls and writes the servos that changed.
    ///
    /// In the multibody articulation a worm servo is an implicit joint spring (stiffness
    /// `worm.stiffness`, damping `worm.damping`) whose rest angle is the setpoint, clamped
    /// to within `torque limit / stiffness` of the measured angle: the spring never pulls
    /// harder than the drive torque (while the setpoint moves) or the hold torque (while it
    /// rests), so an overloaded joint stalls instead of yielding. With impulse joints the
    /// same law is a rapier position motor with that clamp.
    fn advance_worms(&mut self, model: &RobotModel) {
        let w = model.worm;
        let max_step = w.speed_limit * self.dt;
        let stall = w.stall_error_deg.to_radians();
        let spring = self.articulation == Articulation::Multibody;
        for j in 0..model.joints.len() {
            if model.joints[j].drive != JointDrive::Worm {
                continue;
            }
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
                    self.events.push(Event {
                        time: t,
                        kind: EventKind::WormStalled {
                            joint: model.joints[j].name.clone(),
                            error_deg: err.abs().to_degrees(),
                        },
                    });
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
            s.rest = (s.setpoint + lead).clamp(centre - reach, centre + reach);
            self.write_servo(model, j);
        }
    }

    fn write_servo(&mut self, model: &RobotModel, j: usize) {
        let spring = self.articulation == Articulation::Multibody;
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
            JointRef::Multibody(h) => {
                let dof = self.mb_dof[j];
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
    pub fn update_brakes(&mut self, model: &RobotModel) {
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
            self.events.push(Event {
                time: t,
                kind: if want {
                    EventKind::BrakeEngaged { limb: name }
                } else {
                    EventKind::BrakeReleased { limb: name }
                },
            });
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
    fn ball_angles(&self, joint: ImpulseJointHandle) -> [f64; 3] {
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

    /// The surface whose plane the point is nearest to, within its extent.
    pub fn nearest_surface(&self, p: &Vector3<f64>) -> Option<usize> {
        self.surfaces
            .iter()
            .enumerate()
            .filter(|(_, s)| s.within_extent(p))
            .min_by(|a, b| a.1.distance(p).abs().total_cmp(&b.1.distance(p).abs()))
            .map(|(i, _)| i)
    }

    /// Checks the attach conditions of armed cups (call at control rate).
    pub fn update_cups(&mut self, model: &RobotModel) {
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
                    self.events.push(Event {
                        time: t,
                        kind: EventKind::CupAttaching {
                            limb: model.limbs[li].name.clone(),
                            surface: self.surfaces[s].name.clone(),
                        },
                    });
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

    /// Whether a cup may attach now: the surface it would attach to, or why not.
    pub fn attach_check(&self, model: &RobotModel, limb: usize) -> Result<usize, String> {
        let p = model.cup;
        let (face, axis) = self.cup_face(model, limb);
        let s = self
            .nearest_surface(&face)
            .ok_or("no surface under the cup")?;
        let surf = &self.surfaces[s];
        let d = surf.distance(&face);
        if d.abs() > p.attach_distance {
            return Err(format!(
                "face {:.1} mm from the {} (limit {:.1} mm)",
                d * 1e3,
                surf.name,
                p.attach_distance * 1e3
            ));
        }
        let tilt = axis.dot(&-surf.normal).clamp(-1.0, 1.0).acos().to_degrees();
        if tilt > p.attach_max_tilt_deg {
            return Err(format!(
                "cup tilted {tilt:.1} deg from the {} normal (limit {:.1} deg)",
                surf.name, p.attach_max_tilt_deg
            ));
        }
        let rb = &self.world.bodies[self.bodies[model.limbs[limb].cup_link]];
        let v = vec_to_na(rb.linvel()).norm();
        let w = vec_to_na(rb.angvel()).norm();
        if v > p.attach_max_speed || w > p.attach_max_spin {
            return Err(format!(
                "cup moving {v:.3} m/s, {w:.2} rad/s (limits {:.3}, {:.2})",
                p.attach_max_speed, p.attach_max_spin
            ));
        }
        Ok(s)
    }

    /// Creates the cup's fixed joint to surface `s`, flush with the surface.
    fn attach_now(&mut self, model: &RobotModel, limb: usize, s: usize) {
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
        let h = self.world.insert_impulse_joint(
            surf.body,
            self.bodies[model.limbs[limb].cup_link],
            data,
        );
        let name = surf.name.clone();
        self.cups[limb].state = CupState::Attached {
            joint: h,
            surface: s,
        };
        self.cups[limb].attached_at = Some(face);
        self.cups[limb].ankle_at = Some(cup_pose.translation.vector);
        let t = self.time();
        self.events.push(Event {
            time: t,
            kind: EventKind::CupAttached {
                limb: model.limbs[limb].name.clone(),
                surface: name,
            },
        });
    }

    /// Reads every held cup's load from its joint and lets go of any over a limit.
    fn check_cup_loads(&mut self, model: &RobotModel) {
        // The joint impulse is that of the last substep.
        let substep = self.dt / self.world.integration_parameters.num_solver_iterations as f64;
        let steps = (model.cup.load_window / self.dt).round().max(1.0) as usize;
        let mut lost = Vec::new();
        for (li, cup) in self.cups.iter_mut().enumerate() {
            let CupState::Attached { joint, .. } = cup.state else {
                cup.clear_load();
                continue;
            };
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
            let load = cup.push_load(f, m, steps);
            cup.load = load;
            cup.peak = cup.peak.max(&load);
            if let Some((kind, value, limit)) = load.exceeded(&model.cup) {
                lost.push((li, joint, kind, value, limit));
            }
        }
        for (li, joint, kind, load, limit) in lost {
            self.world.remove_impulse_joint(joint);
            self.cups[li].state = CupState::Lost;
            self.cups[li].lost = Some((kind, load));
            let t = self.time();
            self.events.push(Event {
                time: t,
                kind: EventKind::CupLost {
                    limb: model.limbs[li].name.clone(),
                    kind,
                    load,
                    limit,
                },
            });
            self.update_brakes(model);
        }
    }

    fn check_divergence(&mut self) {
        if self.diverged.is_some() {
            return;
        }
        for (i, h) in self.bodies.iter().enumerate() {
            let rb = &self.world.bodies[*h];
            let p = rb.translation();
            let v = rb.linvel();
            if !(p.is_finite() && v.is_finite()) {
                self.diverged = Some(format!("link #{i} has a non-finite position or velocity"));
            } else if v.length() as f64 > DIVERGED_SPEED {
                self.diverged = Some(format!(
                    "link #{i} moves at {:.1} m/s (limit {DIVERGED_SPEED} m/s)",
                    v.length()
                ));
            }
            if let Some(r) = &self.diverged {
                let t = self.time();
                self.events.push(Event {
                    time: t,
                    kind: EventKind::PhysicsDiverged { reason: r.clone() },
                });
                return;
            }
        }
    }

    /// The smallest distance (m) between a robot collider and a present obstacle, with
    /// the link and the obstacle; `None` when no obstacle is present. Negative distances
    /// are not reported by parry: touching or penetrating reads 0.
    pub fn clearance(&self, model: &RobotModel) -> Option<(f64, usize, usize)> {
        let mut best: Option<(f64, usize, usize)> = None;
        for (oi, o) in self.obstacles.iter().enumerate() {
            let Some(ob) = o.body else { continue };
            for &oc in self.world.bodies[ob].colliders() {
                let oc = &self.world.colliders[oc];
                for (li, h) in self.bodies.iter().enumerate() {
                    if self.merged_into[li].is_some() || model.links[li].collision.is_empty() {
                        continue;
                    }
                    for &rc in self.world.bodies[*h].colliders() {
                        let rc = &self.world.colliders[rc];
                        if let Ok(d) = rapier3d::parry::query::distance(
                            rc.position(),
                            rc.shape(),
                            oc.position(),
                            oc.shape(),
                        ) {
                            let d = d.distance as f64;
                            if best.is_none_or(|b| d < b.0) {
                                best = Some((d, li, oi));
                            }
                        }
                    }
                }
            }
        }
        best
    }

    /// Measured base pose (world).
    pub fn base_pose(&self, model: &RobotModel) -> Isometry3<f64> {
        self.link_pose(model.root)
    }

    /// Rotation of the base (world).
    pub fn base_rotation(&self, model: &RobotModel) -> UnitQuaternion<f64> {
        rot_to_na(*self.world.bodies[self.bodies[model.root]].rotation())
    }
}

/// Servo parameters for a joint: (target pos, target vel, stiffness, damping, max torque).
/// `spring`: the joint is an implicit multibody spring (rest = the clamped setpoint).
fn servo_params(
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
fn ball_joint(model: &RobotModel, limb: usize, targets: [f64; 3], braked: bool) -> GenericJoint {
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

fn model_worm_armature(
    model: &RobotModel,
    mb: &Multibody,
    bodies: &[RigidBodyHandle],
) -> Vec<(usize, f32)> {
    let mut out = Vec::new();
    for lk in mb.links() {
        if let Some(ci) = bodies.iter().position(|b| *b == lk.rigid_body_handle()) {
            if let Some(ji) = model.links[ci].parent_joint {
                if model.joints[ji].drive == JointDrive::Worm {
                    out.push((lk.assembly_id(), model.worm.armature as f32));
                }
            }
        }
    }
    out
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

/// The rapier shape of a model primitive.
pub fn shape_of(k: &crate::model::ShapeKind) -> SharedShape {
    use crate::model::ShapeKind;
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
pub fn shape_frame(k: &crate::model::ShapeKind) -> Isometry3<f64> {
    match k {
        crate::model::ShapeKind::Cylinder { .. } => {
            Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2)
        }
        _ => Isometry3::identity(),
    }
}
