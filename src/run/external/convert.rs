//! From the bench's types to the protocol's messages: the `hello` (model, world, task)
//! and the observation of a decision point.

use super::protocol::*;
use crate::kin::check::KnownObstacle;
use crate::model::{JointDrive, RobotModel};
use crate::plan::{Observation as PlanObservation, Problem};
use crate::scenario::{Scenario, Step};
use nalgebra::{Isometry3, Vector3};

pub fn pose(p: &Isometry3<f64>) -> Pose {
    let q = p.rotation.quaternion();
    Pose {
        xyz: v3(&p.translation.vector),
        wxyz: [q.w, q.i, q.j, q.k],
    }
}

/// A vector's components (a negative zero written as zero).
pub fn v3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x + 0.0, v.y + 0.0, v.z + 0.0]
}

/// The model's kinematics as the protocol sends them.
pub fn model(m: &RobotModel) -> ModelMsg {
    let link = |i: usize| m.links[i].name.clone();
    ModelMsg {
        name: m.name.clone(),
        links: m.links.iter().map(|l| l.name.clone()).collect(),
        root: link(m.root),
        joints: m
            .joints
            .iter()
            .map(|j| JointMsg {
                name: j.name.clone(),
                parent: link(j.parent),
                child: link(j.child),
                origin: pose(&j.origin),
                axis: v3(&j.axis),
                lower: j.lower,
                upper: j.upper,
                velocity: j.velocity,
                drive: match j.drive {
                    JointDrive::Worm => "worm",
                    JointDrive::Ankle => "ankle",
                }
                .to_string(),
                limb: m.limbs[j.limb].name.clone(),
            })
            .collect(),
        limbs: m
            .limbs
            .iter()
            .map(|l| LimbMsg {
                name: l.name.clone(),
                worm: l.worm,
                ankle: l.ankle,
                cup_link: link(l.cup_link),
            })
            .collect(),
        cup_face_offset: m.cup_geom.face_offset,
        mass: m.total_mass(),
    }
}

/// The steel planes of the scenario's world: the floor (z = 0, facing up) and the wall
/// if it has one (x = `wall.x`, facing −x).
pub fn world(sc: &Scenario) -> WorldMsg {
    let g = Vector3::from(sc.world.gravity);
    let up = if g.norm() > 0.0 {
        -g.normalize()
    } else {
        Vector3::z()
    };
    let mut surfaces = vec![SurfaceMsg {
        name: "floor".into(),
        normal: [0.0, 0.0, 1.0],
        point: [0.0; 3],
    }];
    if let Some(w) = &sc.world.wall {
        surfaces.push(SurfaceMsg {
            name: "wall".into(),
            normal: [-1.0, 0.0, 0.0],
            point: [w.x, 0.0, 0.0],
        });
    }
    WorldMsg {
        up: v3(&up),
        gravity: sc.world.gravity,
        surfaces,
    }
}

/// The scenario's task in the protocol's terms.
pub fn task(sc: &Scenario) -> TaskMsg {
    let t = &sc.task;
    TaskMsg {
        reach: t.reach.as_ref().map(|r| ReachMsg {
            limb: r.limb.clone(),
            target: r.target,
            tolerance: r.tolerance,
            balance_margin: r.balance_margin,
        }),
        climb: t
            .climb
            .iter()
            .flat_map(|c| &c.moves)
            .map(|m| MoveMsg {
                limb: m.limb.clone(),
                target: m.target,
            })
            .collect(),
        steps: t
            .step
            .iter()
            .map(|s| match s.clone() {
                Step::Hold { duration } => ScriptStep::Hold { duration },
                Step::ShiftBody {
                    duration,
                    by,
                    unload,
                    center,
                    margin,
                } => ScriptStep::ShiftBody {
                    duration,
                    by,
                    unload,
                    center,
                    margin,
                },
                Step::Release { limb } => ScriptStep::Release { limb },
                Step::Swing {
                    limb,
                    by,
                    lift,
                    duration,
                } => ScriptStep::Swing {
                    limb,
                    by,
                    lift,
                    duration,
                },
                Step::Attach { limb, timeout } => ScriptStep::Attach { limb, timeout },
            })
            .collect(),
        min_clearance: sc.criteria.min_clearance,
    }
}

fn shape(o: &KnownObstacle) -> ShapeMsg {
    let s = &o.shape;
    if let Some(b) = s.as_ball() {
        ShapeMsg::Sphere {
            radius: f64::from(b.radius),
        }
    } else if let Some(c) = s.as_cuboid() {
        let h = c.half_extents;
        ShapeMsg::Box {
            half_extents: [f64::from(h.x), f64::from(h.y), f64::from(h.z)],
        }
    } else if let Some(c) = s.as_capsule() {
        ShapeMsg::Capsule {
            radius: f64::from(c.radius),
            half_height: f64::from(c.half_height()),
        }
    } else if let Some(c) = s.as_cylinder() {
        ShapeMsg::Cylinder {
            radius: f64::from(c.radius),
            half_height: f64::from(c.half_height),
        }
    } else {
        ShapeMsg::Other {
            radius: f64::from(s.compute_local_bounding_sphere().radius),
        }
    }
}

/// The observation of a decision point.
pub fn observation(m: &RobotModel, problem: &Problem) -> Observation {
    let o: &PlanObservation = problem.start;
    Observation {
        time: o.time,
        base: pose(&o.base),
        q: o.q.to_vec(),
        cups: o
            .cups
            .iter()
            .zip(&m.limbs)
            .map(|(c, l)| CupMsg {
                limb: l.name.clone(),
                mode: c.mode.name().to_string(),
                face: v3(&c.face),
                ankle: v3(&c.ankle),
                anchor: c.anchor.as_ref().map(v3),
                anchor_ankle: c.anchor_ankle.as_ref().map(v3),
                normal: c.normal.as_ref().map(v3),
                waiting: c.waiting.clone(),
            })
            .collect(),
        obstacles: o
            .obstacles
            .iter()
            .map(|k| ObstacleMsg {
                name: k.name.clone(),
                shape: shape(k),
                pose: pose(&k.pose),
                velocity: v3(&k.velocity),
            })
            .collect(),
        plan_base: pose(&problem.plan_base),
        targets: problem.targets.to_vec(),
    }
}
