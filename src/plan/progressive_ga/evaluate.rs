//! One individual's evaluation, shared by the plain progressive GA and the VSGA (SPEC
//! §5.1): the path of its m steps is walked from where the limb is; at the first step that
//! breaks a joint limit, puts the cup within `SURFACE_CLEARANCE` of a steel surface, moves
//! the centre of mass past the balance line or touches a known obstacle, the individual is
//! *aborted* (the paper's "abortion") and its path ends there. The two GAs differ only in
//! how they turn an evaluation into a fitness (eq. 4 or eq. 5).
//!
//! Obstacles are checked on the whole motion of a step, not only at its pose (SPEC §5.6):
//! the clearances at the step's two poses cover the way between them when they exceed
//! half the step's travel bound; where they do not, poses in between are checked down to
//! `kin::motion::MOTION_STEP` of travel of any robot point (`kin::motion::lowest`). The
//! surface margin and the balance line are margins, checked at the poses.

use super::{GaParams, ReachTask, VsParams, SURFACE_CLEARANCE};
use crate::kin;
use crate::kin::check::KnownObstacle;
use crate::kin::distance::{distance, Convex};
use crate::kin::motion::{lowest, MotionBound, Seek};
use crate::model::RobotModel;
use nalgebra::{Isometry3, Vector3};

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
    /// The moving limb's links that can touch an obstacle: link, shape, shape frame in the
    /// link frame, bounding radius (m).
    checked: Vec<(usize, Convex, Isometry3<f64>, f64)>,
    /// The known obstacles: shape, pose, bounding radius (m).
    obstacles: Vec<(Convex, Isometry3<f64>, f64)>,
    /// m per rad of each active joint: the farthest a point it moves can be from its axis.
    lever: [f64; 3],
    /// m: the limb's obstacle clearance where it starts (a lower bound).
    start_clearance: f64,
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
                    let c = Convex::of(&s.kind);
                    (
                        li,
                        c,
                        s.origin * kin::shape::shape_frame(&s.kind),
                        c.bounding_radius(),
                    )
                })
            })
            .collect();
        let bound = MotionBound::new(model);
        let mut e = Evaluator {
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
                .map(|o| {
                    let c = Convex::of_parry(o.shape.as_ref());
                    (c, o.pose, c.bounding_radius())
                })
                .collect(),
            lever: limb.worm.map(|j| bound.lever[j]),
            start_clearance: 0.0,
            clearance,
            evaluations: 0,
        };
        let poses = kin::forward(model, base, &e.q);
        e.start_clearance = e.obstacle_clearance(&poses, f64::INFINITY, &mut 0.0);
        e
    }

    /// m: a lower bound on the moving limb's clearance to the known obstacles at `poses`,
    /// exact for every link–obstacle pair whose bounding balls come within `exact` (else
    /// their gap); adds to `collision` how far each pair is inside the eq. 5 clearance.
    fn obstacle_clearance(&self, poses: &[Isometry3<f64>], exact: f64, collision: &mut f64) -> f64 {
        let within = self.clearance.unwrap_or(0.0);
        let mut best = f64::INFINITY;
        for (li, shape, local, r) in &self.checked {
            let pose = poses[*li] * local;
            for (os, op, or) in &self.obstacles {
                let balls = (pose.translation.vector - op.translation.vector).norm() - r - or;
                let d = if balls >= exact.max(within) {
                    balls
                } else {
                    distance(shape, &pose, os, op)
                };
                *collision += (within - d).max(0.0);
                best = best.min(d);
            }
        }
        best
    }

    /// The limb's poses with its active joints at `a` (rad).
    fn poses_at(&mut self, a: &[f64; 3]) -> Vec<Isometry3<f64>> {
        for (k, &j) in self.worm.iter().enumerate() {
            self.q[j] = a[k];
        }
        kin::forward(self.model, &self.base, &self.q)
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
        let mut last_clearance = self.start_clearance;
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
                // The step's travel bound (m): no point of the limb moves farther.
                let travel: f64 = (0..3)
                    .map(|k| (next[k] - cur[k]).abs() * self.lever[k])
                    .sum();
                let mut collision = 0.0;
                let here = self.obstacle_clearance(&poses, travel, &mut collision);
                if self.clearance.is_some() {
                    e.collision += collision;
                }
                abort = here <= 0.0;
                // The way from the last pose (unchecked from a start already in contact).
                if !abort && (step > 0 || self.start_clearance > 0.0) {
                    let (from, to) = (cur, next);
                    let found = lowest(
                        last_clearance,
                        here,
                        Seek::Above(0.0),
                        &|s0, s1| (s1 - s0) * travel,
                        &mut |s| {
                            let mid = std::array::from_fn(|k| from[k] + (to[k] - from[k]) * s);
                            let p = self.poses_at(&mid);
                            self.obstacle_clearance(&p, travel, &mut 0.0)
                        },
                    );
                    abort = found.bound <= 0.0;
                    for (k, &j) in self.worm.iter().enumerate() {
                        self.q[j] = next[k];
                    }
                }
                last_clearance = here;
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
