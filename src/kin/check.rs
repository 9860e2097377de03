//! The validity and clearance checker every planner shares (OMPL style): joint limits,
//! self-collision (contact spheres of different limbs), collision with the floor, the
//! wall and the known obstacles, and the smallest clearance with the link and obstacle
//! that give it. Geometry queries are parry's; many obstacles sit in a parry BVH.

use crate::kin;
use crate::model::{JointDrive, LinkId, RobotModel, ShapeKind};
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::bounding_volume::Aabb;
use parry3d::math::{Pose, Vector};
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use parry3d::query;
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
    /// Each BVH leaf: the obstacle it is a place of, and that place.
    leaves: Vec<(usize, Pose)>,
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
            leaves.push((i, to_pose(&o.pose)));
            if o.velocity.norm() > 0.0 && horizon > 0.0 {
                for k in 1..=samples {
                    let dt = horizon * k as f64 / samples as f64;
                    let mut p = o.pose;
                    p.translation.vector += o.velocity * dt;
                    leaves.push((i, to_pose(&p)));
                }
            }
        }
        let aabbs: Vec<Aabb> = leaves
            .iter()
            .map(|(i, p)| obstacles[*i].shape.compute_aabb(p))
            .collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::default(), &aabbs);
        Environment {
            planes,
            obstacles,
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
                pose: crate::kin::convert::pose_to_na(p),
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
}

impl Report {
    pub fn valid(&self) -> bool {
        self.joint_limits.is_empty()
            && self.self_collisions.is_empty()
            && self.surface_collisions.is_empty()
            && self.obstacle_collisions.is_empty()
    }
}

/// Checks configurations of one robot model. Immutable; share it between planners.
pub struct Checker<'m> {
    model: &'m RobotModel,
    /// Per link: its collision shapes with their frames in the link frame.
    shapes: Vec<Vec<(SharedShape, Isometry3<f64>)>>,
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
            cups,
            sphere_limb,
        }
    }

    /// Checks the configuration (base pose and joint vector, model joint order).
    pub fn check(&self, base: &Isometry3<f64>, q: &[f64], env: &Environment) -> Report {
        let poses = kin::forward(self.model, base, q);
        self.check_poses(&poses, q, env)
    }

    /// Checks link poses already computed by [`kin::forward`].
    pub fn check_poses(&self, poses: &[Isometry3<f64>], q: &[f64], env: &Environment) -> Report {
        crate::kin::work::check();
        let m = self.model;
        let mut r = Report::default();
        for (j, jt) in m.joints.iter().enumerate() {
            if jt.drive == JointDrive::Worm && (q[j] < jt.lower - 1e-9 || q[j] > jt.upper + 1e-9) {
                r.joint_limits.push(j);
            }
        }
        // Self-collision: contact spheres of different limbs, after a per-limb box test.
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
        for a in 0..nl {
            for b in a + 1..nl {
                if (0..3).any(|k| lo[a][k] > hi[b][k] || lo[b][k] > hi[a][k]) {
                    continue;
                }
                let hit = (0..centres.len())
                    .filter(|&i| self.sphere_limb[i] == a)
                    .any(|i| {
                        (0..centres.len())
                            .filter(|&k| self.sphere_limb[k] == b)
                            .any(|k| {
                                let rr = m.contact_spheres[i].radius + m.contact_spheres[k].radius;
                                (centres[i] - centres[k]).norm_squared() < rr * rr
                            })
                    });
                if hit {
                    r.self_collisions.push((a, b));
                }
            }
        }
        // Surfaces and obstacles.
        let mut best: Option<Clearance> = None;
        for (link, shapes) in self.shapes.iter().enumerate() {
            for (shape, local) in shapes {
                let pose = to_pose(&(poses[link] * local));
                if !self.cups.contains(&link) {
                    for (n, p) in &env.planes {
                        // The shape's deepest point along −n (its support point).
                        let dir = Vector::new(-n.x as f32, -n.y as f32, -n.z as f32);
                        let Some(sm) = shape.as_support_map() else {
                            continue;
                        };
                        let deepest = sm.support_point(&pose, dir);
                        let height =
                            (deepest - Vector::new(p.x as f32, p.y as f32, p.z as f32)).dot(-dir);
                        if height < 0.0 && !r.surface_collisions.contains(&link) {
                            r.surface_collisions.push(link);
                        }
                    }
                }
                if let Some(c) = nearest_obstacle(
                    env,
                    shape.as_ref(),
                    &pose,
                    best.map(|b| b.distance).unwrap_or(f64::MAX),
                ) {
                    if c.0 <= 0.0 && !r.obstacle_collisions.contains(&(link, c.1)) {
                        r.obstacle_collisions.push((link, c.1));
                    }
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
        r
    }

    /// m: the smallest height of `links`' collision shapes above any steel surface
    /// (negative inside one), by parry support points; infinite without shapes.
    pub fn surface_gap(
        &self,
        poses: &[Isometry3<f64>],
        links: &[LinkId],
        env: &Environment,
    ) -> f64 {
        let mut gap = f64::INFINITY;
        for &link in links {
            for (shape, local) in &self.shapes[link] {
                let Some(sm) = shape.as_support_map() else {
                    continue;
                };
                let pose = to_pose(&(poses[link] * local));
                for (n, p) in &env.planes {
                    let dir = Vector::new(-n.x as f32, -n.y as f32, -n.z as f32);
                    let deepest = sm.support_point(&pose, dir);
                    let h = (deepest - Vector::new(p.x as f32, p.y as f32, p.z as f32)).dot(-dir);
                    gap = gap.min(h as f64);
                }
            }
        }
        gap
    }

    /// Checks the straight joint-space motion from `a` to `b` (base interpolated too) at
    /// `resolution` (rad, largest joint step between checks). Returns the first invalid
    /// state's fraction of the way and report.
    pub fn check_motion(
        &self,
        a: (&Isometry3<f64>, &[f64]),
        b: (&Isometry3<f64>, &[f64]),
        env: &Environment,
        resolution: f64,
    ) -> Result<(), Box<(f64, Report)>> {
        let span =
            a.1.iter()
                .zip(b.1)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
        let n = ((span / resolution.max(1e-6)).ceil() as usize).max(1);
        let mut q = vec![0.0; a.1.len()];
        for i in 0..=n {
            let s = i as f64 / n as f64;
            for (k, v) in q.iter_mut().enumerate() {
                *v = a.1[k] + (b.1[k] - a.1[k]) * s;
            }
            let base = a.0.lerp_slerp(b.0, s);
            let r = self.check(&base, &q, env);
            if !r.valid() {
                return Err(Box::new((s, r)));
            }
        }
        Ok(())
    }
}

/// Best-first search of the obstacle BVH for the obstacle nearest to a shape (m, index),
/// pruning anything not nearer than `max`.
fn nearest_obstacle(
    env: &Environment,
    shape: &dyn Shape,
    pose: &Pose,
    max: f64,
) -> Option<(f64, usize)> {
    if env.obstacles.is_empty() {
        return None;
    }
    let aabb = shape.compute_aabb(pose);
    let max = max.min(f32::MAX as f64 / 2.0) as f32;
    let found = env.bvh.find_best(
        max,
        |node, _| aabb_distance(&aabb, &node.aabb()),
        |leaf, _| {
            let (i, place) = &env.leaves[leaf as usize];
            crate::kin::work::distances(1);
            query::distance(pose, shape, place, env.obstacles[*i].shape.as_ref())
                .ok()
                .map(|d| d.distance)
        },
    );
    found.map(|(leaf, d)| (d as f64, env.leaves[leaf as usize].0))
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
