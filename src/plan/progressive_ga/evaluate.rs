//! One individual's evaluation, shared by the plain progressive GA and the VSGA (SPEC
//! §5.1): the path of its m steps is walked from where the limb is; at the first step that
//! breaks a joint limit, puts the cup within `SURFACE_CLEARANCE` of a steel surface, moves
//! the centre of mass past the balance line or touches a known obstacle, the individual is
//! *aborted* (the paper's "abortion") and its path ends there. The two GAs differ only in
//! how they turn an evaluation into a fitness (eq. 4 or eq. 5).

use super::{GaParams, ReachTask, VsParams, SURFACE_CLEARANCE};
use crate::kin;
use crate::kin::check::KnownObstacle;
use crate::model::RobotModel;
use nalgebra::{Isometry3, Vector3};
use parry3d::shape::SharedShape;

/// What walking an individual's path found.
#[derive(Debug, Clone, PartialEq)]
pub struct Eval {
    /// Active-joint configurations along the path up to the abort (rad).
    pub path: Vec<[f64; 3]>,
    /// Where the path ends (the last valid configuration; the start if none).
    pub end: [f64; 3],
    /// The step (0-based) at which the individual was aborted; None: valid.
    pub aborted_at: Option<usize>,
    /// m from the cup at the path's end to the target (f3).
    pub distance: f64,
    /// m: how far the moving limb came inside `VsParams::clearance` of a known obstacle,
    /// summed over its links, the obstacles and the steps walked (f2; only with eq. 5).
    pub collision: f64,
    /// rad of joint travel (f4).
    pub travel: f64,
}

impl Eval {
    pub fn valid(&self) -> bool {
        self.aborted_at.is_none()
    }
}

/// Eq. 4: `C_max − d`, floored at 0; an aborted individual has fitness 0.
pub fn fitness_eq4(p: &GaParams, e: &Eval) -> f64 {
    if e.valid() {
        (p.c_max - e.distance).max(0.0)
    } else {
        0.0
    }
}

/// Eq. 5: `C_max − (w1 f1 + w2 f2 + w3 f3 + w4 f4)`, floored at 0: f1 = 1 for an aborted
/// individual, f2 its collision amount, f3 the distance from where its path ends to the
/// target, f4 its joint travel.
pub fn fitness_eq5(p: &GaParams, vs: &VsParams, e: &Eval) -> f64 {
    let f1 = if e.valid() { 0.0 } else { 1.0 };
    (p.c_max
        - (vs.w_valid * f1
            + vs.w_collision * e.collision
            + vs.w_distance * e.distance
            + vs.w_step * e.travel))
        .max(0.0)
}

/// Walks individuals' paths for one phase.
pub struct Evaluator<'a> {
    model: &'a RobotModel,
    task: &'a ReachTask,
    base: Isometry3<f64>,
    /// Scratch joint vector (every joint; the free cup's ankle at 0).
    q: Vec<f64>,
    worm: [usize; 3],
    cup_link: usize,
    /// Where the limb starts (active joints, rad) and the cup face there (world, m).
    pub q0: [f64; 3],
    pub start_face: Vector3<f64>,
    /// rad: this phase's step angle ε.
    pub eps: f64,
    /// The moving limb's links that can touch an obstacle, with their shapes.
    checked: Vec<(usize, SharedShape, Isometry3<f64>)>,
    obstacles: Vec<(SharedShape, parry3d::math::Pose)>,
    /// Some(m): measure the collision amount within this clearance (eq. 5); None: only
    /// whether a link touches an obstacle.
    clearance: Option<f64>,
    /// Individuals evaluated so far (the search's cost: the same budget for every variant).
    pub evaluations: usize,
}

impl<'a> Evaluator<'a> {
    /// From the limb's joints `q_all` (model order) with the body at `base`; `clearance`:
    /// see the field.
    pub fn new(
        model: &'a RobotModel,
        task: &'a ReachTask,
        p: &GaParams,
        obstacles: &[KnownObstacle],
        clearance: Option<f64>,
        base: &Isometry3<f64>,
        q_all: &[f64],
    ) -> Evaluator<'a> {
        let limb = &model.limbs[task.limb];
        let mut q = q_all.to_vec();
        // The free cup hangs from its sprung ankle along the shank.
        for &j in &limb.ankle {
            q[j] = 0.0;
        }
        let start_face = kin::cup_face(model, &kin::forward(model, base, &q), limb.cup_link).0;
        let d0 = (start_face - task.target).norm();
        let eps = (2.0 * d0 / (0.2 * p.steps as f64))
            .clamp(p.min_step_deg.to_radians(), p.step_deg.to_radians());
        let checked = model
            .links
            .iter()
            .enumerate()
            .filter(|(li, l)| {
                !l.collision.is_empty()
                    && model.links[*li]
                        .parent_joint
                        .is_some_and(|j| model.joints[j].limb == task.limb)
            })
            .flat_map(|(li, l)| {
                l.collision.iter().map(move |s| {
                    (
                        li,
                        kin::shape::shape_of(&s.kind),
                        s.origin * kin::shape::shape_frame(&s.kind),
                    )
                })
            })
            .collect();
        Evaluator {
            model,
            task,
            base: *base,
            worm: limb.worm,
            cup_link: limb.cup_link,
            q0: limb.worm.map(|j| q_all[j]),
            q,
            start_face,
            eps,
            checked,
            obstacles: obstacles
                .iter()
                .map(|o| (o.shape.clone(), kin::convert::pose_to_glam(&o.pose)))
                .collect(),
            clearance,
            evaluations: 0,
        }
    }

    /// m from the start to the target.
    pub fn start_distance(&self) -> f64 {
        (self.start_face - self.task.target).norm()
    }

    /// Walks the path of `genes` (3 per step, each −1, 0 or +1 times ε).
    pub fn eval(&mut self, genes: &[i8]) -> Eval {
        self.evaluations += 1;
        kin::work::evaluation();
        let model = self.model;
        let mut cur = self.q0;
        let mut e = Eval {
            path: Vec::with_capacity(genes.len() / 3),
            end: cur,
            aborted_at: None,
            distance: self.start_distance(),
            collision: 0.0,
            travel: 0.0,
        };
        for (k, &j) in self.worm.iter().enumerate() {
            self.q[j] = self.q0[k];
        }
        // A cup that starts closer than the clearance (e.g. just released) may not go lower.
        let start_face = self.start_face;
        let floor_of = |n: &Vector3<f64>, pt: &Vector3<f64>| {
            SURFACE_CLEARANCE.min((start_face - pt).dot(n) - 1e-4)
        };
        for (step, s) in genes.chunks(3).enumerate() {
            let mut next = cur;
            let mut inside = true;
            for k in 0..3 {
                next[k] += self.eps * s[k] as f64;
                let jt = &model.joints[self.worm[k]];
                inside &= next[k] >= jt.lower && next[k] <= jt.upper;
            }
            if !inside {
                // The joint restraint aborts the individual.
                e.aborted_at = Some(step);
                break;
            }
            for (k, &j) in self.worm.iter().enumerate() {
                self.q[j] = next[k];
            }
            let poses = kin::forward(model, &self.base, &self.q);
            let face = kin::cup_face(model, &poses, self.cup_link).0;
            let mut abort = self
                .task
                .planes
                .iter()
                .any(|(n, pt)| (face - pt).dot(n) < floor_of(n, pt));
            if let Some((line, out, limit)) = &self.task.support {
                abort |= (kin::center_of_mass(model, &poses) - line[0]).dot(out) > *limit;
            }
            if !abort {
                'links: for (li, shape, local) in &self.checked {
                    let pose = kin::convert::pose_to_glam(&(poses[*li] * local));
                    for (os, op) in &self.obstacles {
                        kin::work::distances(1);
                        match self.clearance {
                            None => {
                                if parry3d::query::intersection_test(
                                    &pose,
                                    shape.as_ref(),
                                    op,
                                    os.as_ref(),
                                )
                                .is_ok_and(|i| i.intersecting)
                                {
                                    abort = true;
                                    break 'links;
                                }
                            }
                            Some(c) => {
                                if let Ok(d) =
                                    parry3d::query::distance(&pose, shape.as_ref(), op, os.as_ref())
                                {
                                    let d = d.distance as f64;
                                    e.collision += (c - d).max(0.0);
                                    if d <= 0.0 {
                                        abort = true;
                                    }
                                }
                            }
                        }
                    }
                }
            }
            if abort {
                e.aborted_at = Some(step);
                break;
            }
            e.travel += (0..3).map(|k| (next[k] - cur[k]).abs()).sum::<f64>();
            cur = next;
            e.path.push(cur);
            e.end = cur;
            e.distance = (face - self.task.target).norm();
        }
        e
    }
}
