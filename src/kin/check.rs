//! The validity and clearance checker every planner shares (OMPL style): joint limits,
//! self-collision (contact spheres of different limbs), collision with the floor, the
//! wall and the known obstacles, and the smallest clearance with the link and obstacle
//! that give it. Distances are `kin::distance`'s (f64, never above the true distance);
//! many obstacles sit in a parry BVH of their bounding boxes. A motion is checked on its
//! whole way, not only at its poses ([`Checker::check_motion`], `kin::motion`).

use crate::kin;
use crate::kin::distance::{distance, Convex};
use crate::kin::motion::{lowest, MotionBound, Seek};
use crate::model::{JointDrive, LinkId, RobotModel, ShapeKind};
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::bounding_volume::Aabb;
use parry3d::bounding_volume::BoundingVolume;
use parry3d::math::{Pose, Vector};
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::shape::{Shape, SharedShape};

/// An obstacle as perception reports it: a shape at a pose (world).
#[derive(Clone)]
pub struct KnownObstacle {
    pub name: String,
    pub shape: SharedShape,
    pub pose: Isometry3<f64>,
    /// Velocity of its centre as perceived (m/s, world); zero for a fixed obstacle.
    pub velocity: Vector3<f64>,
}

impl std::fmt::Debug for KnownObstacle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KnownObstacle")
            .field("name", &self.name)
            .field("shape", &self.shape.shape_type())
            .field("pose", &self.pose)
            .field("velocity", &self.velocity)
            .finish()
    }
}

/// The static world and the known obstacles, with a BVH over every place the checker
/// counts an obstacle in: where it is, and for a moving one also where it will be over
/// the prediction horizon.
pub struct Environment {
    /// Outward normal and a point of each steel plane.
    planes: Vec<(Vector3<f64>, Vector3<f64>)>,
    obstacles: Vec<KnownObstacle>,
    /// Each obstacle's primitive (from its parry shape).
    convex: Vec<Convex>,
    /// Each BVH leaf: the obstacle it is a place of, and that place.
    leaves: Vec<(usize, Isometry3<f64>)>,
    bvh: Bvh,
    /// s ahead a moving obstacle's places reach.
    horizon: f64,
}

impl Environment {
    /// `planes`: (outward normal, point) of each surface (the floor, the wall). Obstacles
    /// count where they are.
    pub fn new(
        planes: Vec<(Vector3<f64>, Vector3<f64>)>,
        obstacles: Vec<KnownObstacle>,
    ) -> Environment {
        Environment::predicted(planes, obstacles, 0.0, 0)
    }

    /// As [`Environment::new`], and each moving obstacle also counts at `samples` places
    /// ahead along its velocity, evenly up to `horizon` s: a short prediction the checker
    /// keeps every planner clear of.
    pub fn predicted(
        planes: Vec<(Vector3<f64>, Vector3<f64>)>,
        obstacles: Vec<KnownObstacle>,
        horizon: f64,
        samples: usize,
    ) -> Environment {
        let mut leaves = Vec::new();
        for (i, o) in obstacles.iter().enumerate() {
            leaves.push((i, o.pose));
            if o.velocity.norm() > 0.0 && horizon > 0.0 {
                for k in 1..=samples {
                    let dt = horizon * k as f64 / samples as f64;
                    let mut p = o.pose;
                    p.translation.vector += o.velocity * dt;
                    leaves.push((i, p));
                }
            }
        }
        let aabbs: Vec<Aabb> = leaves
            .iter()
            .map(|(i, p)| {
                obstacles[*i]
                    .shape
                    .compute_aabb(&to_pose(p))
                    .loosened(AABB_SLACK)
            })
            .collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::default(), &aabbs);
        let convex = obstacles
            .iter()
            .map(|o| Convex::of_parry(o.shape.as_ref()))
            .collect();
        Environment {
            planes,
            obstacles,
            convex,
            leaves,
            bvh,
            horizon,
        }
    }

    /// The obstacles as perceived (where they are now).
    pub fn obstacles(&self) -> &[KnownObstacle] {
        &self.obstacles
    }

    /// Every place the checker counts an obstacle in (now, and ahead for a moving one),
    /// each as an obstacle of its own name that does not move.
    pub fn places(&self) -> Vec<KnownObstacle> {
        self.leaves
            .iter()
            .map(|(i, p)| KnownObstacle {
                pose: *p,
                velocity: Vector3::zeros(),
                ..self.obstacles[*i].clone()
            })
            .collect()
    }

    /// s ahead the prediction reaches (0: none).
    pub fn horizon(&self) -> f64 {
        self.horizon
    }

    /// (outward normal, point) of each steel surface.
    pub fn planes(&self) -> &[(Vector3<f64>, Vector3<f64>)] {
        &self.planes
    }
}

/// The closest robot–obstacle pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// m; 0 when touching or penetrating
    pub distance: f64,
    pub link: LinkId,
    pub obstacle: usize,
}

/// Everything wrong with a configuration, and its clearance.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// Worm joints outside their limits.
    pub joint_limits: Vec<usize>,
    /// Pairs of limbs whose contact spheres overlap.
    pub self_collisions: Vec<(usize, usize)>,
    /// Links (other than cups) inside a steel surface.
    pub surface_collisions: Vec<LinkId>,
    /// (link, obstacle) pairs in contact.
    pub obstacle_collisions: Vec<(LinkId, usize)>,
    pub clearance: Option<Clearance>,
    /// m: the nearest obstacle to the links checked (every link unless checked with
    /// [`Checker::check_moving`]; then the same as `clearance`); infinite without
    /// obstacles.
    pub moving_clearance: f64,
    /// m: how far the moving links are from any contact, at most as much as a robot point
    /// has to move to make one: the least of their obstacle clearance, their (non-cup)
    /// heights above the steel surfaces and half the gap between the contact spheres of a
    /// moving limb and any other (two limbs close at up to twice a point's speed); −∞ past
    /// a joint limit. The parts that do not move are checked by the rest of the report.
    pub margin: f64,
}

impl Report {
    pub fn valid(&self) -> bool {
        self.joint_limits.is_empty()
            && self.self_collisions.is_empty()
            && self.surface_collisions.is_empty()
            && self.obstacle_collisions.is_empty()
    }
}

/// Which links move in a motion (per link), so that a motion's margin counts only them.
#[derive(Debug, Clone, PartialEq)]
pub struct Moving(pub Vec<bool>);

impl Moving {
    pub fn all(model: &RobotModel) -> Moving {
        Moving(vec![true; model.links.len()])
    }

    /// The links a limb's joints move (everything downstream of them).
    pub fn limb(model: &RobotModel, limb: usize) -> Moving {
        let mut m = vec![false; model.links.len()];
        for j in &model.joints {
            m[j.child] = m[j.parent] || j.limb == limb;
        }
        Moving(m)
    }

    /// The links that move from joints `a` to `b` (everything when the body moves).
    pub fn between(model: &RobotModel, a: &[f64], b: &[f64], body_moves: bool) -> Moving {
        let mut m = vec![body_moves; model.links.len()];
        for (k, j) in model.joints.iter().enumerate() {
            m[j.child] = m[j.parent] || a[k] != b[k];
        }
        Moving(m)
    }
}

/// Checks configurations of one robot model. Immutable; share it between planners.
pub struct Checker<'m> {
    model: &'m RobotModel,
    /// Per link: its collision shapes with their frames in the link frame.
    shapes: Vec<Vec<(SharedShape, Convex, Isometry3<f64>)>>,
    /// How far robot points can move for a joint or body motion.
    bound: MotionBound,
    /// Links exempt from surface checks (the cups touch surfaces by design).
    cups: Vec<LinkId>,
    /// Per contact sphere: its limb.
    sphere_limb: Vec<usize>,
}

impl<'m> Checker<'m> {
    pub fn new(model: &'m RobotModel) -> Checker<'m> {
        let shapes = model
            .links
            .iter()
            .map(|l| {
                l.collision
                    .iter()
                    .map(|s| {
                        (
                            crate::kin::shape::shape_of(&s.kind),
                            Convex::of(&s.kind),
                            s.origin * crate::kin::shape::shape_frame(&s.kind),
                        )
                    })
                    .collect()
            })
            .collect();
        let cups = model.limbs.iter().map(|l| l.cup_link).collect();
        let limb_of_link = |link: LinkId| {
            model.links[link]
                .parent_joint
                .map(|j| model.joints[j].limb)
                .unwrap_or(usize::MAX)
        };
        let sphere_limb = model
            .contact_spheres
            .iter()
            .map(|s| limb_of_link(s.link))
            .collect();
        Checker {
            model,
            shapes,
            bound: MotionBound::new(model),
            cups,
            sphere_limb,
        }
    }

    /// The model's motion bound (lever arms), for callers that check their own motions.
    pub fn motion_bound(&self) -> &MotionBound {
        &self.bound
    }

    /// Checks the configuration (base pose and joint vector, model joint order).
    pub fn check(&self, base: &Isometry3<f64>, q: &[f64], env: &Environment) -> Report {
        let poses = kin::forward(self.model, base, q);
        self.check_poses(&poses, q, env)
    }

    /// Checks link poses already computed by [`kin::forward`].
    pub fn check_poses(&self, poses: &[Isometry3<f64>], q: &[f64], env: &Environment) -> Report {
        self.check_moving(poses, q, env, None)
    }

    /// [`Checker::check_poses`] of the `moving` links only (all: None): the links that do
    /// not move are not checked against surfaces and obstacles, nor two limbs that do not
    /// move against each other (a motion leaves them as its caller's start pose has them).
    pub fn check_moving(
        &self,
        poses: &[Isometry3<f64>],
        q: &[f64],
        env: &Environment,
        moving: Option<&Moving>,
    ) -> Report {
        crate::kin::work::check();
        let m = self.model;
        let moves = |l: LinkId| moving.is_none_or(|mv| mv.0[l]);
        let mut r = Report::default();
        for (j, jt) in m.joints.iter().enumerate() {
            if jt.drive == JointDrive::Worm && (q[j] < jt.lower - 1e-9 || q[j] > jt.upper + 1e-9) {
                r.joint_limits.push(j);
            }
        }
        let mut limb_moves = vec![false; m.limbs.len()];
        for (l, link) in m.links.iter().enumerate() {
            if let Some(j) = link.parent_joint {
                limb_moves[m.joints[j].limb] |= moves(l);
            }
        }
        let self_gap = self.self_gap(poses, &limb_moves, &mut r.self_collisions);
        // Surfaces and obstacles.
        let mut surface_gap = f64::INFINITY;
        r.moving_clearance = f64::INFINITY;
        let mut best: Option<Clearance> = None;
        for (link, shapes) in self.shapes.iter().enumerate() {
            if !moves(link) {
                continue;
            }
            for (shape, convex, local) in shapes {
                let pose = poses[link] * local;
                if !self.cups.contains(&link) {
                    for (n, p) in &env.planes {
                        let height = plane_height(convex, &pose, n, p);
                        surface_gap = surface_gap.min(height);
                        if height < 0.0 && !r.surface_collisions.contains(&link) {
                            r.surface_collisions.push(link);
                        }
                    }
                }
                let max = best.map(|b| b.distance).unwrap_or(f64::MAX);
                if let Some(c) = nearest_obstacle(env, shape.as_ref(), convex, &pose, max) {
                    if c.0 <= 0.0 && !r.obstacle_collisions.contains(&(link, c.1)) {
                        r.obstacle_collisions.push((link, c.1));
                    }
                    r.moving_clearance = r.moving_clearance.min(c.0);
                    if best.is_none_or(|b| c.0 < b.distance) {
                        best = Some(Clearance {
                            distance: c.0,
                            link,
                            obstacle: c.1,
                        });
                    }
                }
            }
        }
        r.clearance = best;
        r.margin = if r.joint_limits.is_empty() {
            r.moving_clearance.min(surface_gap).min(self_gap / 2.0)
        } else {
            f64::NEG_INFINITY
        };
        r
    }

    /// m: a lower bound on the smallest gap between contact spheres of different limbs,
    /// one of which moves (the box gap of two limbs' sphere bounds where those are
    /// apart); pushes those pairs of limbs whose spheres overlap.
    fn self_gap(
        &self,
        poses: &[Isometry3<f64>],
        limb_moves: &[bool],
        hits: &mut Vec<(usize, usize)>,
    ) -> f64 {
        let m = self.model;
        let centres: Vec<Vector3<f64>> = m
            .contact_spheres
            .iter()
            .map(|s| (poses[s.link] * Point3::from(s.center)).coords)
            .collect();
        let nl = m.limbs.len();
        let mut lo = vec![Vector3::repeat(f64::MAX); nl];
        let mut hi = vec![Vector3::repeat(f64::MIN); nl];
        for (i, c) in centres.iter().enumerate() {
            let (l, rad) = (self.sphere_limb[i], m.contact_spheres[i].radius);
            if l < nl {
                lo[l] = lo[l].inf(&c.add_scalar(-rad));
                hi[l] = hi[l].sup(&c.add_scalar(rad));
            }
        }
        let mut gap = f64::INFINITY;
        for a in 0..nl {
            for b in a + 1..nl {
                if !(limb_moves[a] || limb_moves[b]) {
                    continue;
                }
                let apart = (lo[a] - hi[b]).sup(&(lo[b] - hi[a])).sup(&Vector3::zeros());
                if apart.norm() > 0.0 {
                    gap = gap.min(apart.norm());
                    continue;
                }
                let mut pair = f64::INFINITY;
                for i in (0..centres.len()).filter(|&i| self.sphere_limb[i] == a) {
                    for k in (0..centres.len()).filter(|&k| self.sphere_limb[k] == b) {
                        let rr = m.contact_spheres[i].radius + m.contact_spheres[k].radius;
                        pair = pair.min((centres[i] - centres[k]).norm() - rr);
                    }
                }
                if pair < 0.0 {
                    hits.push((a, b));
                }
                gap = gap.min(pair);
            }
        }
        gap
    }

    /// m: the smallest height of `links`' collision shapes above any steel surface
    /// (negative inside one), by support points; infinite without shapes.
    pub fn surface_gap(
        &self,
        poses: &[Isometry3<f64>],
        links: &[LinkId],
        env: &Environment,
    ) -> f64 {
        let mut gap = f64::INFINITY;
        for &link in links {
            for (_, convex, local) in &self.shapes[link] {
                let pose = poses[link] * local;
                for (n, p) in &env.planes {
                    gap = gap.min(plane_height(convex, &pose, n, p));
                }
            }
        }
        gap
    }

    /// Checks the straight motion from `a` to `b` (joints linear, the body's pose by
    /// `Isometry3::lerp_slerp`) on its whole way: every pose on it is valid, not only the
    /// ones checked. Poses are checked where the clearances at the ones already checked do
    /// not cover the way between them, down to [`crate::kin::motion::MOTION_STEP`] of
    /// travel of any robot point (see `kin::motion`). Err: the fraction of the way of the
    /// pose that fails (or is not clear enough for its neighbours) and its report.
    pub fn check_motion(
        &self,
        a: (&Isometry3<f64>, &[f64]),
        b: (&Isometry3<f64>, &[f64]),
        env: &Environment,
    ) -> Result<(), Box<(f64, Report)>> {
        let mut q = vec![0.0; a.1.len()];
        let moving = Moving::between(self.model, a.1, b.1, a.0 != b.0);
        let mut at = |s: f64| {
            for (k, v) in q.iter_mut().enumerate() {
                *v = a.1[k] + (b.1[k] - a.1[k]) * s;
            }
            let base = a.0.lerp_slerp(b.0, s);
            let poses = kin::forward(self.model, &base, &q);
            self.check_moving(&poses, &q, env, Some(&moving))
        };
        let (ra, rb) = (at(0.0), at(1.0));
        let full = |base: &Isometry3<f64>, q: &[f64]| self.check(base, q, env);
        if !full(a.0, a.1).valid() {
            return Err(Box::new((0.0, full(a.0, a.1))));
        }
        if !ra.valid() {
            return Err(Box::new((0.0, ra)));
        }
        // A failing last pose: the walk still looks for an earlier failure.
        let mb = if rb.valid() && full(b.0, b.1).valid() {
            rb.margin
        } else {
            f64::NEG_INFINITY
        };
        let length = self.bound.straight(a, b);
        let found = lowest(
            ra.margin,
            mb,
            Seek::Above(0.0),
            &|s0, s1| (s1 - s0) * length,
            &mut |s| at(s).margin,
        );
        if found.bound > 0.0 {
            Ok(())
        } else {
            Err(Box::new((found.at, at(found.at))))
        }
    }
}

/// m: how far a link shape at `pose` reaches above the plane through `p` with outward
/// normal `n` at its deepest point (negative inside).
fn plane_height(c: &Convex, pose: &Isometry3<f64>, n: &Vector3<f64>, p: &Vector3<f64>) -> f64 {
    (c.support(pose, &-n) - p).dot(n)
}

/// m: the box slack (f32 rounding of a pose) added to every BVH box so that the box
/// distance stays a lower bound of the f64 distance.
const AABB_SLACK: f32 = 1e-5;

/// Best-first search of the obstacle BVH for the obstacle nearest to a link shape (m,
/// index), pruning anything not nearer than `max`: box distances first, then
/// `kin::distance` for the leaves left.
fn nearest_obstacle(
    env: &Environment,
    shape: &dyn Shape,
    convex: &Convex,
    pose: &Isometry3<f64>,
    max: f64,
) -> Option<(f64, usize)> {
    if env.obstacles.is_empty() {
        return None;
    }
    let aabb = shape.compute_aabb(&to_pose(pose)).loosened(AABB_SLACK);
    let max = max.min(f32::MAX as f64 / 2.0) as f32;
    let nearest = std::cell::Cell::new((f64::INFINITY, usize::MAX));
    env.bvh.find_best(
        max,
        |node, _| aabb_distance(&aabb, &node.aabb()),
        |leaf, _| {
            let (i, place) = &env.leaves[leaf as usize];
            let d = distance(convex, pose, &env.convex[*i], place);
            if d < nearest.get().0 {
                nearest.set((d, *i));
            }
            Some(d as f32)
        },
    );
    let (d, i) = nearest.get();
    (i != usize::MAX).then_some((d, i))
}

fn aabb_distance(a: &Aabb, b: &Aabb) -> f32 {
    let gap = (a.mins - b.maxs).max(b.mins - a.maxs).max(Vector::ZERO);
    gap.length()
}

fn to_pose(p: &Isometry3<f64>) -> Pose {
    crate::kin::convert::pose_to_glam(p)
}

/// The parry shape of a scenario obstacle.
pub fn obstacle_shape(kind: &ShapeKind) -> SharedShape {
    crate::kin::shape::shape_of(kind)
}
