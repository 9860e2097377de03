//! What the reach planners (progressive GA, VSGA, RRT-Connect) share: the task, the
//! balance shift and release before the limb lets go (our addition, SPEC §2), the
//! support line the centre of mass must stay behind, and the reach check.

use super::step::{Blend, BodyGoal, LimbPath, Polyline, Settle, Step, SwingPath};
use super::{Observation, Problem, Solution, Status};
use crate::kin;
use crate::model::RobotModel;
use nalgebra::Vector3;

/// A reach task: the moving limb's cup face to a point.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachTask {
    pub limb: usize,
    /// World point the cup face must reach (m).
    pub target: Vector3<f64>,
    /// m
    pub tolerance: f64,
    /// m, see [`BodyGoal::Unload`]
    pub balance_margin: f64,
    /// (outward normal, point) of the steel surfaces: a path whose cup goes within
    /// `SURFACE_CLEARANCE` of one is aborted, like one that breaks a joint limit.
    pub planes: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Balance (ours, SPEC §2): the line through the holding cups (two points, world), the
    /// unit direction from it toward the moving cup's side, and the largest distance the
    /// centre of mass may have on that side. A path step that puts the centre of mass
    /// farther out (the peel moment the two cups share grows with it) aborts the individual.
    pub support: Option<([Vector3<f64>; 2], Vector3<f64>, f64)>,
}

/// m the moving cup keeps from the surfaces along a GA path (ours: the paper's static
/// case has no obstacle, but the floor is one).
pub const SURFACE_CLEARANCE: f64 = 0.005;

/// m the centre of mass may move beyond the balance margin while the limb reaches.
pub const BALANCE_SLACK: f64 = 0.0;

/// s the balance shift before a reach takes.
pub const SHIFT_DURATION: f64 = 3.0;

/// s the robot holds after the release, while the ankle brakes engage.
pub const BRAKE_WAIT: f64 = 0.3;

/// m beyond the limb's length a reach target may lie (the body can lean).
pub const REACH_SLACK: f64 = 0.1;

/// Where a reach planner is in its task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReachStage {
    /// The balance shift and release are still to be handed out.
    Prep,
    /// The limb is free and reaches; its paths are planned as it moves.
    Reaching,
}

/// The steps before a reach: the balance shift toward the holding cups' line
/// (`balance_margin`), the release of the moving cup, the wait for the brakes.
pub fn prep_steps(task: &ReachTask) -> Vec<Step> {
    vec![
        Step::Shift {
            goal: BodyGoal::Unload {
                limb: task.limb,
                margin: task.balance_margin,
            },
            duration: SHIFT_DURATION,
            blend: Blend::Quintic,
        },
        Step::Release { limb: task.limb },
        Step::Wait {
            duration: BRAKE_WAIT,
        },
    ]
}

/// A swing that holds the limb where it is commanded until the joints have caught up
/// (within `tolerance` rad): what a re-plan waits for before it measures the cup.
pub fn settle_here(limb: usize, at: [f64; 3], tolerance: f64) -> Step {
    Step::Swing {
        limb,
        path: SwingPath::Joints(LimbPath::Polyline(Polyline::new(vec![at], 0.0))),
        settle: Some(Settle {
            tolerance,
            timeout: None,
        }),
        approach: None,
    }
}

/// Balance (ours, SPEC §2) once the moving cup has let go: the line through the two
/// holding cups, the unit direction from it toward the moving cup's side, and the largest
/// distance the centre of mass may have on that side (None unless exactly two hold).
pub fn support_line(
    task: &ReachTask,
    obs: &Observation,
) -> Option<([Vector3<f64>; 2], Vector3<f64>, f64)> {
    let held: Vec<Vector3<f64>> = obs
        .cups
        .iter()
        .enumerate()
        .filter(|(i, c)| *i != task.limb && c.holding())
        .filter_map(|(_, c)| c.anchor)
        .collect();
    let [p1, p2] = held[..] else {
        return None;
    };
    let up = obs.up;
    let line = (p2 - p1).normalize();
    let to_cup = obs.cups[task.limb].face - p1;
    let out = (to_cup - line * to_cup.dot(&line) - up * to_cup.dot(&up)).normalize();
    Some(([p1, p2], out, task.balance_margin + BALANCE_SLACK))
}

/// The reach check every reach planner's `solve` makes: the goal within the moving limb's
/// reach (coxa + thigh + shank + face offset from the hip, plus `REACH_SLACK`).
pub fn check_reach(task: &ReachTask, problem: &Problem) -> Solution {
    let m = problem.model;
    let g = m.limbs[task.limb].geom;
    let hip = problem.start.base * g.hip;
    let reach = g.coxa + g.thigh + g.shank + m.cup_geom.face_offset;
    let d = (task.target - hip.translation.vector).norm();
    if d > reach + REACH_SLACK {
        return Solution::new(
            Status::Infeasible,
            format!("target {d:.3} m from the hip, the limb reaches {reach:.3} m"),
        );
    }
    Solution::new(Status::Exact, "target within the limb's reach")
}

/// The measured distance (m) of the task's cup face from its target.
pub fn measured_distance(model: &RobotModel, task: &ReachTask, obs: &Observation) -> f64 {
    let limb = &model.limbs[task.limb];
    let face = kin::cup_face(model, &kin::forward(model, &obs.base, obs.q), limb.cup_link).0;
    (face - task.target).norm()
}

/// The cup face along a path of the task limb's joints with the body at `base` (world),
/// for the log.
pub fn cup_path(
    model: &RobotModel,
    task: &ReachTask,
    base: &nalgebra::Isometry3<f64>,
    targets: &[f64],
    path: &[[f64; 3]],
) -> Vec<Vector3<f64>> {
    let limb = &model.limbs[task.limb];
    let mut q = targets.to_vec();
    for &j in &limb.ankle {
        q[j] = 0.0;
    }
    path.iter()
        .map(|c| {
            for (&j, v) in limb.worm.iter().zip(c) {
                q[j] = *v;
            }
            kin::cup_face(model, &kin::forward(model, base, &q), limb.cup_link).0
        })
        .collect()
}
