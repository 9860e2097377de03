//! The rapier world of SPEC section 3: steel floor and wall, the robot as an
//! articulated body, suction cups as fixed joints that can let go, worm joints as
//! self-locking position servos, braked passive ankles, scheduled obstacles.
//!
//! Everything from outside reaches the physics as a [`SimCommand`] queued with
//! [`Sim::queue`] and applied at one place, the start of [`Sim::step`]; readings come
//! back through `&self` accessors and the events of [`Sim::take_events`]. Nothing in here
//! calls a planner.

mod attach;
mod build;
mod contact;
mod cup;
mod event;
mod limits;
pub mod obstacle;
mod rooted;
mod servo;

pub use attach::AttachBlocker;
pub use contact::Struck;
pub use cup::{Cup, CupLoad, CupState, LoadKind, Surface};
pub use event::SimEvent;
pub use limits::{LimitRows, LIMIT_MARGIN};
pub use rooted::Switch;

use crate::kin::convert::{pose_to_na, rot_to_na, vec_to_glam, vec_to_na};
use crate::model::{JointDrive, RobotModel};
use crate::scenario::{Articulation, ObstacleSpec};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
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
        InteractionGroups::new(ENV, ROBOT.union(OBSTACLE), InteractionTestMode::And)
    }
    /// Fixed and path-driven obstacles meet only the robot.
    pub fn obstacle() -> InteractionGroups {
        InteractionGroups::new(OBSTACLE, ROBOT, InteractionTestMode::And)
    }
    /// Dynamic obstacles meet the robot, the floor and the wall.
    pub fn dynamic_obstacle() -> InteractionGroups {
        InteractionGroups::new(OBSTACLE, ROBOT.union(ENV), InteractionTestMode::And)
    }
}

/// A change to the world from outside the physics, applied at the start of the next
/// [`Sim::step`].
#[derive(Debug, Clone)]
pub enum SimCommand {
    /// The worm joints' commanded angles (rad), model joint order; ankle entries ignored.
    WormTargets(Vec<f64>),
    /// Vacuum on: the cup attaches when the conditions hold.
    ArmCup(usize),
    /// Vacuum off: the cup's joint is removed.
    ReleaseCup(usize),
    /// A new obstacle, spawned at this step whatever its `spawn` says (an operator's drop
    /// into the running world). Its name must be new.
    AddObstacle(ObstacleSpec),
    /// An external force (N) and torque (N·m), world frame, on a link's body from now on
    /// (zero vectors clear it).
    SetExternalForce {
        link: usize,
        force: Vector3<f64>,
        torque: Vector3<f64>,
    },
}

#[derive(Debug, Clone, Copy)]
pub(crate) enum JointRef {
    Multibody(MultibodyJointHandle),
    /// A multibody joint from the model's child link to its parent (a leg rooted at its
    /// held cup): its coordinate and rate are minus the model joint's.
    Reversed(MultibodyJointHandle),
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
    world: PhysicsWorld,
    /// s
    dt: f64,
    steps: u64,
    articulation: Articulation,
    /// Rigid body of each model link.
    bodies: Vec<RigidBodyHandle>,
    joints: Vec<JointRef>,
    /// Joint frames (frame 1 on the parent, frame 2 on the child), for impulse readings.
    frames: Vec<(Isometry3<f64>, Isometry3<f64>)>,
    /// Hybrid articulation: the cup link whose body carries this (small ankle) link.
    merged_into: Vec<Option<usize>>,
    /// Per link: its parent joint, the parent link, the joint origin and axis.
    link_joint: Vec<Option<LinkJoint>>,
    /// Each multibody joint's offset in its multibody's generalised coordinates.
    mb_dof: Vec<Option<usize>>,
    servos: Vec<Servo>,
    cups: Vec<Cup>,
    surfaces: Vec<Surface>,
    obstacles: Vec<Obstacle>,
    /// Events since they were last taken, with their simulated time (s).
    events: Vec<(f64, SimEvent)>,
    diverged: Option<String>,
    /// Commands queued since the last step, applied first thing in the next.
    queue: Vec<SimCommand>,
    /// When the multibody joints' limit rows exist (see [`LimitRows`]).
    limit_rows: LimitRows,
    /// A cup joint was created since the last step: the next step updates every contact
    /// pair in full (see [`Sim::step`]).
    refilter_contacts: bool,
    /// Cup-rooted articulation: each held leg's momentum at the start of the step.
    leg_momenta: Vec<Option<rooted::Momentum>>,
    /// Cup-rooted articulation: every rebuild so far.
    switches: Vec<rooted::Switch>,
}

/// Joint angular impulse (per substep) to moment (N·m): see `check_cup_loads`.
pub const ANGULAR_IMPULSE_TO_MOMENT: f64 = 0.5;

/// Physics steps a cup that just let go counts as resting where it held (see
/// [`Cup::resting`]).
pub const RESTING_STEPS: u32 = 3;

/// Largest speed (m/s) of a robot link before the run counts as blown up.
pub const DIVERGED_SPEED: f64 = 50.0;

impl Sim {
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
            JointRef::Multibody(h) | JointRef::Reversed(h) => {
                let (mb, id) = self.world.multibody_joints.get(h).expect("joint exists");
                let link = mb.link(id).expect("link exists");
                let sign = if matches!(self.joints[j], JointRef::Reversed(_)) {
                    -1.0
                } else {
                    1.0
                };
                (
                    sign * link.joint().coords()[3] as f64,
                    sign * mb.joint_velocity(link)[0] as f64,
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

    /// Queues a command for the start of the next step.
    pub fn queue(&mut self, command: SimCommand) {
        self.queue.push(command);
    }

    /// The events since the last call, with their simulated time (s).
    pub fn take_events(&mut self) -> Vec<(f64, SimEvent)> {
        std::mem::take(&mut self.events)
    }

    /// The events since they were last taken (without taking them).
    pub fn events(&self) -> &[(f64, SimEvent)] {
        &self.events
    }

    /// Why the physics blew up, once it has.
    pub fn diverged(&self) -> Option<&str> {
        self.diverged.as_deref()
    }

    /// Physics steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The physics step (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The servo state of joint `j`.
    pub fn servo(&self, j: usize) -> &Servo {
        &self.servos[j]
    }

    /// Every suction cup, by limb.
    pub fn cups(&self) -> &[Cup] {
        &self.cups
    }

    /// The steel surfaces.
    pub fn surfaces(&self) -> &[Surface] {
        &self.surfaces
    }

    /// Obstacle `i`'s pose (world) and velocity (m/s) now, while it is present.
    pub fn obstacle_state(&self, i: usize) -> Option<(Isometry3<f64>, Vector3<f64>)> {
        self.obstacles[i].state(&self.world, self.time())
    }

    /// The scheduled obstacles, present or not.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    fn emit(&mut self, time: f64, event: SimEvent) {
        self.events.push((time, event));
    }

    fn apply(&mut self, model: &RobotModel, command: SimCommand) {
        match command {
            SimCommand::WormTargets(q) => self.command_worms(model, &q),
            SimCommand::ArmCup(l) => self.arm_cup(l),
            SimCommand::ReleaseCup(l) => self.release_cup(model, l),
            SimCommand::AddObstacle(mut spec) => {
                if self.obstacles.iter().all(|o| o.spec.name != spec.name) {
                    spec.spawn = self.time();
                    spec.spawn_jitter = 0.0;
                    if let Some(d) = spec.despawn {
                        spec.despawn = Some(d.max(spec.spawn + self.dt));
                    }
                    self.obstacles.push(Obstacle::new(spec));
                }
            }
            SimCommand::SetExternalForce {
                link,
                force,
                torque,
            } => {
                if let Some(rb) = self.world.bodies.get_mut(self.bodies[link]) {
                    rb.reset_forces(true);
                    rb.reset_torques(true);
                    rb.add_force(vec_to_glam(&force), true);
                    rb.add_torque(vec_to_glam(&torque), true);
                }
            }
        }
    }

    /// Sets the worm joints' commanded angles (rad), in model joint order; entries for
    /// ankle joints are ignored.
    fn command_worms(&mut self, model: &RobotModel, targets: &[f64]) {
        for (j, jt) in model.joints.iter().enumerate() {
            if jt.drive == JointDrive::Worm {
                self.servos[j].command = targets[j];
            }
        }
    }

    /// Switches a cup's vacuum on: it attaches when the conditions hold.
    fn arm_cup(&mut self, limb: usize) {
        if matches!(self.cups[limb].state, CupState::Free | CupState::Lost) {
            self.cups[limb].state = CupState::Armed;
        }
    }

    /// Switches a cup's vacuum off and removes its joint.
    fn release_cup(&mut self, model: &RobotModel, limb: usize) {
        let held = matches!(self.cups[limb].state, CupState::Attached { .. });
        if let CupState::Attached { joint, .. } = self.cups[limb].state {
            self.world.remove_impulse_joint(joint);
        }
        if !matches!(self.cups[limb].state, CupState::Free) {
            // Released where it holds: it rests on its plate, it does not strike it.
            self.cups[limb].touching = self.cups[limb].state.surface();
            self.cups[limb].resting = RESTING_STEPS;
            self.cups[limb].state = CupState::Free;
            let t = self.time();
            self.emit(
                t,
                SimEvent::CupReleased {
                    limb: model.limbs[limb].name.clone(),
                },
            );
        }
        if held && self.cup_rooted() {
            self.rebuild_now(model);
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
    ///
    /// First the commands queued since the last step are applied in the order they came
    /// (worm targets, vacuum on and off, external forces), then the armed cups' attach
    /// conditions are checked, the obstacle schedule runs, the worm setpoints advance,
    /// rapier steps, and the cups' loads are read.
    pub fn step(&mut self, model: &RobotModel) {
        for c in std::mem::take(&mut self.queue) {
            self.apply(model, c);
        }
        self.update_cups(model);
        let t = self.time();
        let step = self.steps;
        // Obstacle schedule, at step granularity.
        for i in 0..self.obstacles.len() {
            let o = &self.obstacles[i];
            let spawn_step = (o.spec.spawn / self.dt).round() as u64;
            if o.body.is_none() && o.spawned_at.is_none() && step >= spawn_step {
                let name = o.spec.name.clone();
                self.obstacles[i].spawn(&mut self.world, t);
                self.emit(t, SimEvent::ObstacleSpawned { name });
            }
            let o = &self.obstacles[i];
            if let (Some(d), Some(_)) = (o.spec.despawn, o.body) {
                if step >= (d / self.dt).round() as u64 {
                    let name = o.spec.name.clone();
                    self.obstacles[i].despawn(&mut self.world, t);
                    self.emit(t, SimEvent::ObstacleDespawned { name });
                }
            }
            self.obstacles[i].drive(&mut self.world, t + self.dt);
        }
        self.advance_worms(model);
        self.update_limit_rows(model);
        let before = self.cup_velocities(model);
        // rapier recycles a contact pair that barely moved (keeps its points, skips its
        // filtering), so a cup joint created with contacts off between a cup and the plate
        // it rests on would keep their contact and share the load with it. The step after a
        // joint is created updates every pair in full: the joint's filter clears the pair,
        // and a cleared pair is never recycled.
        let recycling = self.world.integration_parameters.contact_recycling;
        if std::mem::take(&mut self.refilter_contacts) {
            self.world.integration_parameters.contact_recycling = false;
        }
        if self.cup_rooted() {
            self.leg_momenta = self.leg_momenta(model);
        }
        self.world.step();
        self.world.integration_parameters.contact_recycling = recycling;
        self.steps += 1;
        self.check_cup_loads(model);
        self.check_cup_strikes(model, &before);
        self.check_divergence();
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
                self.emit(t, SimEvent::PhysicsDiverged { reason: r.clone() });
                return;
            }
        }
    }

    /// The smallest distance (m) between a robot collider and a present obstacle, with
    /// the link and the obstacle; `None` when no obstacle is present. By `kin::distance`
    /// (never above the true distance); touching or penetrating reads 0.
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
                        let d = crate::kin::distance::shape_distance(
                            &pose_to_na(rc.position()),
                            rc.shape(),
                            &pose_to_na(oc.position()),
                            oc.shape(),
                        );
                        if best.is_none_or(|b| d < b.0) {
                            best = Some((d, li, oi));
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
