//! The one distance routine every clearance of the bench and the planners goes through:
//! the checker, the GA's obstacle term, the logged `/clearance` and the verdict's
//! `min_clearance`, the second grade's sphere gaps. In f64, on the model's four
//! primitives, in parry's shape frames (cylinders along y, capsules any segment), so
//! every pose the code base computes for parry stays valid.
//!
//! Why not `parry3d::query::distance`: parry 0.31.1 (f32) returns cylinder–capsule
//! distances up to 6.3 mm too high (issue 25: 46.579 mm where the exact distance is
//! 41.958 mm), at times more than its own distance to one of the capsule's end balls,
//! which lie inside the capsule. Its GJK stops on a stalled simplex and reports the
//! distance between the witness points found so far, an upper bound. Which parry pairs
//! are wrong, and by how much, on 2,000 random poses per pair:
//! `docs/results/2026-12-22-true-clearances.md` (from `tests/distance_oracle.rs`).
//!
//! How: each primitive is a *core* (a point, a segment, a box or a cylinder) swept by a
//! ball of `radius` (a sphere is a point swept, a capsule a segment swept), so
//! distance = max(0, core distance − both radii). Core pairs of a point or two segments
//! have closed forms (exact up to rounding); the others (segment–box, segment–cylinder,
//! box–box, box–cylinder, cylinder–cylinder) run GJK in f64 and return its certified
//! lower bound: the separation along the search direction, which never exceeds the true
//! distance, and stop when it is within [`DISTANCE_TOLERANCE`] of the distance between
//! the witness points (an upper bound). So a distance from here is never above the true
//! one, and at most `DISTANCE_TOLERANCE` below it (measured against an oracle that
//! shares no code with this file or parry in `tests/distance_oracle.rs`).

use crate::model::ShapeKind;
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::shape::Shape;

/// m: GJK stops when its lower bound is this close to its upper bound; the distance it
/// returns is at most this much below the true one, never above it.
pub const DISTANCE_TOLERANCE: f64 = 1e-7;

/// GJK iterations before it returns the lower bound it has (so far never reached on the
/// oracle's random poses: polytope pairs converge in a few, curved ones in tens).
const GJK_ITERATIONS: usize = 128;

/// What a primitive sweeps its ball along, in its own frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Core {
    Point,
    Segment {
        a: Vector3<f64>,
        b: Vector3<f64>,
    },
    /// Centred, half extents.
    Cuboid {
        half: Vector3<f64>,
    },
    /// Centred, along y (parry's axis).
    Cylinder {
        half_height: f64,
        radius: f64,
    },
}

/// A convex primitive: its core swept by a ball of `radius` (m; 0 for a box or cylinder).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Convex {
    pub core: Core,
    pub radius: f64,
}

impl Convex {
    /// The primitive of a model shape, in the parry frame `kin::shape::shape_of` builds it
    /// in (a cylinder is turned onto y by `kin::shape::shape_frame`).
    pub fn of(kind: &ShapeKind) -> Convex {
        match kind {
            ShapeKind::Sphere { radius } => Convex {
                core: Core::Point,
                radius: *radius,
            },
            ShapeKind::Box { half } => Convex {
                core: Core::Cuboid { half: *half },
                radius: 0.0,
            },
            ShapeKind::Cylinder { radius, length } => Convex {
                core: Core::Cylinder {
                    half_height: length / 2.0,
                    radius: *radius,
                },
                radius: 0.0,
            },
            ShapeKind::Capsule { radius, length } => Convex {
                core: Core::Segment {
                    a: Vector3::new(0.0, 0.0, -length / 2.0),
                    b: Vector3::new(0.0, 0.0, length / 2.0),
                },
                radius: *radius,
            },
        }
    }

    /// The primitive of a parry ball, cuboid, capsule or cylinder; None for other shapes.
    pub fn from_parry(s: &dyn Shape) -> Option<Convex> {
        let v = |p: parry3d::math::Vector| Vector3::new(p.x as f64, p.y as f64, p.z as f64);
        if let Some(b) = s.as_ball() {
            Some(Convex {
                core: Core::Point,
                radius: b.radius as f64,
            })
        } else if let Some(c) = s.as_cuboid() {
            Some(Convex {
                core: Core::Cuboid {
                    half: v(c.half_extents),
                },
                radius: 0.0,
            })
        } else if let Some(c) = s.as_capsule() {
            Some(Convex {
                core: Core::Segment {
                    a: v(c.segment.a),
                    b: v(c.segment.b),
                },
                radius: c.radius as f64,
            })
        } else {
            s.as_cylinder().map(|c| Convex {
                core: Core::Cylinder {
                    half_height: c.half_height as f64,
                    radius: c.radius as f64,
                },
                radius: 0.0,
            })
        }
    }

    /// [`Convex::from_parry`], or for another shape (none the bench builds) the ball about
    /// its frame's origin that holds its bounding box.
    pub fn of_parry(s: &dyn Shape) -> Convex {
        Convex::from_parry(s).unwrap_or_else(|| {
            let b = s.compute_local_aabb();
            Convex {
                core: Core::Point,
                radius: b.mins.length().max(b.maxs.length()) as f64,
            }
        })
    }

    /// m: the radius of a ball about the frame's origin holding the whole shape.
    pub fn bounding_radius(&self) -> f64 {
        self.radius
            + match self.core {
                Core::Point => 0.0,
                Core::Segment { a, b } => a.norm().max(b.norm()),
                Core::Cuboid { half } => half.norm(),
                Core::Cylinder {
                    half_height,
                    radius,
                } => half_height.hypot(radius),
            }
    }

    /// m from the shape at `pose` to the world point `p`; 0 inside.
    pub fn point_distance(&self, pose: &Isometry3<f64>, p: &Vector3<f64>) -> f64 {
        crate::kin::work::projections(1);
        let local = pose.inverse_transform_point(&Point3::from(*p)).coords;
        (core_point_distance(&self.core, &local) - self.radius).max(0.0)
    }

    /// The point of the (solid) shape at `pose` nearest to the world point `p`, and
    /// whether `p` is inside; inside, the point is `p` itself (as parry's solid
    /// projection).
    pub fn project_point(&self, pose: &Isometry3<f64>, p: &Vector3<f64>) -> (Vector3<f64>, bool) {
        crate::kin::work::projections(1);
        let local = pose.inverse_transform_point(&Point3::from(*p)).coords;
        let c = core_closest(&self.core, &local);
        let d = (local - c).norm();
        if d <= self.radius {
            return (*p, true);
        }
        let on = c + (local - c) * (self.radius / d);
        ((pose * Point3::from(on)).coords, false)
    }

    /// The shape's support point (world): its farthest point along the world direction `d`,
    /// ball included.
    pub fn support(&self, pose: &Isometry3<f64>, d: &Vector3<f64>) -> Vector3<f64> {
        let local = pose.inverse_transform_vector(d);
        let mut s = core_support(&self.core, &local);
        if self.radius > 0.0 {
            if let Some(n) = local.try_normalize(0.0) {
                s += n * self.radius;
            }
        }
        (pose * Point3::from(s)).coords
    }
}

/// m between two primitives at their poses (world); 0 when they touch or overlap. Never
/// above the true distance, at most [`DISTANCE_TOLERANCE`] below it.
pub fn distance(a: &Convex, pa: &Isometry3<f64>, b: &Convex, pb: &Isometry3<f64>) -> f64 {
    crate::kin::work::distances(1);
    let margin = a.radius + b.radius;
    let core = match (&a.core, &b.core) {
        (Core::Point, _) => core_point_distance(&b.core, &local_of(pb, pa)),
        (_, Core::Point) => core_point_distance(&a.core, &local_of(pa, pb)),
        (Core::Segment { a: a0, b: a1 }, Core::Segment { a: b0, b: b1 }) => segment_segment(
            &(pa * Point3::from(*a0)).coords,
            &(pa * Point3::from(*a1)).coords,
            &(pb * Point3::from(*b0)).coords,
            &(pb * Point3::from(*b1)).coords,
        ),
        _ => {
            let cores = |c: &Convex| Convex {
                core: c.core,
                radius: 0.0,
            };
            return (gjk_lower_bound(&cores(a), pa, &cores(b), pb) - margin).max(0.0);
        }
    };
    (core - margin).max(0.0)
}

/// The parry-shape form of [`distance`] (poses in f64); a shape that is not one of the
/// four primitives (none the bench builds) falls back to parry's own distance.
pub fn shape_distance(
    pa: &Isometry3<f64>,
    a: &dyn Shape,
    pb: &Isometry3<f64>,
    b: &dyn Shape,
) -> f64 {
    match (Convex::from_parry(a), Convex::from_parry(b)) {
        (Some(ca), Some(cb)) => distance(&ca, pa, &cb, pb),
        _ => {
            let g = crate::kin::convert::pose_to_glam;
            parry3d::query::distance(&g(pa), a, &g(pb), b)
                .map(|d| d.distance as f64)
                .unwrap_or(0.0)
        }
    }
}

/// The origin of `of`'s frame in `frame`'s frame.
fn local_of(frame: &Isometry3<f64>, of: &Isometry3<f64>) -> Vector3<f64> {
    frame
        .inverse_transform_point(&Point3::from(of.translation.vector))
        .coords
}

/// The point of a core nearest to `p` (both in the core's frame).
fn core_closest(core: &Core, p: &Vector3<f64>) -> Vector3<f64> {
    match core {
        Core::Point => Vector3::zeros(),
        Core::Segment { a, b } => closest_on_segment(p, a, b),
        Core::Cuboid { half } => p.zip_map(half, |x, h| x.clamp(-h, h)),
        Core::Cylinder {
            half_height,
            radius,
        } => {
            let rho = p.x.hypot(p.z);
            let s = if rho > *radius { radius / rho } else { 1.0 };
            Vector3::new(p.x * s, p.y.clamp(-half_height, *half_height), p.z * s)
        }
    }
}

/// m from a core to `p` (its frame); 0 inside.
fn core_point_distance(core: &Core, p: &Vector3<f64>) -> f64 {
    match core {
        Core::Cylinder {
            half_height,
            radius,
        } => {
            let dr = (p.x.hypot(p.z) - radius).max(0.0);
            let dy = (p.y.abs() - half_height).max(0.0);
            dr.hypot(dy)
        }
        Core::Cuboid { half } => p.zip_map(half, |x, h| (x.abs() - h).max(0.0)).norm(),
        _ => (p - core_closest(core, p)).norm(),
    }
}

fn core_support(core: &Core, d: &Vector3<f64>) -> Vector3<f64> {
    let sign = |x: f64| if x < 0.0 { -1.0 } else { 1.0 };
    match core {
        Core::Point => Vector3::zeros(),
        Core::Segment { a, b } => {
            if d.dot(a) >= d.dot(b) {
                *a
            } else {
                *b
            }
        }
        Core::Cuboid { half } => half.zip_map(d, |h, x| h * sign(x)),
        Core::Cylinder {
            half_height,
            radius,
        } => {
            let rho = d.x.hypot(d.z);
            let (x, z) = if rho > 0.0 {
                (d.x * radius / rho, d.z * radius / rho)
            } else {
                (0.0, 0.0)
            };
            Vector3::new(x, half_height * sign(d.y), z)
        }
    }
}

fn closest_on_segment(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let ab = b - a;
    let l2 = ab.norm_squared();
    if l2 <= 0.0 {
        return *a;
    }
    a + ab * ((p - a).dot(&ab) / l2).clamp(0.0, 1.0)
}

/// m between segments [p0, p1] and [q0, q1] (closed form: the clamped minimiser of the
/// squared distance over the parameter square).
pub fn segment_segment(
    p0: &Vector3<f64>,
    p1: &Vector3<f64>,
    q0: &Vector3<f64>,
    q1: &Vector3<f64>,
) -> f64 {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.norm_squared(), d2.norm_squared(), d2.dot(&r));
    let (s, t);
    if a <= f64::EPSILON && e <= f64::EPSILON {
        return r.norm();
    }
    if a <= f64::EPSILON {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= f64::EPSILON {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            } else {
                t = t0;
                s = s0;
            }
        }
    }
    ((p0 + d1 * s) - (q0 + d2 * t)).norm()
}

/// GJK on the Minkowski difference A − B, in f64. Returns its best lower bound on the
/// distance (m): the largest, over its search directions v, of min over A − B of
/// x·v/|v|, which is exact for any v (the support point is the minimiser), so never above
/// the true distance. It stops when that is within [`DISTANCE_TOLERANCE`] of |v| (v is a
/// point of A − B, so |v| is an upper bound). ≤ 0 when the shapes overlap.
fn gjk_lower_bound(a: &Convex, pa: &Isometry3<f64>, b: &Convex, pb: &Isometry3<f64>) -> f64 {
    let cso = |d: &Vector3<f64>| a.support(pa, d) - b.support(pb, &-d);
    let mut d0 = pb.translation.vector - pa.translation.vector;
    if d0.norm_squared() == 0.0 {
        d0 = Vector3::x();
    }
    let mut simplex = Simplex {
        pts: [cso(&d0); 4],
        n: 1,
    };
    let mut v = simplex.pts[0];
    let mut lower = f64::NEG_INFINITY;
    for _ in 0..GJK_ITERATIONS {
        crate::kin::work::distances(1);
        let vn = v.norm();
        if vn <= DISTANCE_TOLERANCE {
            return 0.0;
        }
        let w = cso(&-v);
        lower = lower.max(v.dot(&w) / vn);
        if vn - lower <= DISTANCE_TOLERANCE {
            return lower;
        }
        if simplex.pts[..simplex.n]
            .iter()
            .any(|p| (p - w).norm_squared() <= 1e-24)
        {
            // No new support point: the simplex cannot improve.
            return lower;
        }
        simplex.pts[simplex.n] = w;
        simplex.n += 1;
        v = simplex.reduce();
        if simplex.n == 4 {
            // The origin is inside the tetrahedron: the shapes overlap.
            return 0.0;
        }
    }
    lower
}

/// Up to four points of A − B.
struct Simplex {
    pts: [Vector3<f64>; 4],
    n: usize,
}

impl Simplex {
    /// The point of the hull nearest to the origin; keeps only the smallest subset whose
    /// hull holds it. Tries every subset: its affine projection of the origin counts when
    /// it lies inside the subset, and the nearest such point is the hull's nearest.
    fn reduce(&mut self) -> Vector3<f64> {
        let n = self.n;
        let mut best: Option<(f64, Vector3<f64>, u32)> = None;
        for mask in 1u32..(1 << n) {
            let Some((x, _)) = self.project(mask) else {
                continue;
            };
            let x2 = x.norm_squared();
            // Prefer fewer points on ties, so the simplex stays small.
            if best
                .is_none_or(|(b, _, m)| x2 < b || (x2 == b && mask.count_ones() < m.count_ones()))
            {
                best = Some((x2, x, mask));
            }
        }
        let Some((_, x, mask)) = best else {
            // Unreachable: a single point projects onto itself.
            return self.pts[0];
        };
        let mut k = 0;
        for i in 0..n {
            if mask & (1 << i) != 0 {
                self.pts[k] = self.pts[i];
                k += 1;
            }
        }
        self.n = k;
        x
    }

    /// The origin's projection onto the affine hull of the points in `mask`, when it lies
    /// inside their hull (every barycentric coordinate ≥ 0) and they are affinely
    /// independent.
    fn project(&self, mask: u32) -> Option<(Vector3<f64>, [f64; 4])> {
        let mut idx = [0usize; 4];
        let mut m = 0;
        for i in 0..self.n {
            if mask & (1 << i) != 0 {
                idx[m] = i;
                m += 1;
            }
        }
        let p0 = self.pts[idx[0]];
        if m == 1 {
            return Some((p0, [1.0, 0.0, 0.0, 0.0]));
        }
        let m = m - 1;
        let e: [Vector3<f64>; 3] = std::array::from_fn(|i| {
            if i < m {
                self.pts[idx[i + 1]] - p0
            } else {
                Vector3::zeros()
            }
        });
        // Gram system G μ = −Eᵀ p0 (at most 3×3; the unused rows are the identity's).
        let mut g = nalgebra::Matrix3::<f64>::identity();
        let mut rhs = Vector3::<f64>::zeros();
        let mut scale: f64 = 0.0;
        for i in 0..m {
            for j in 0..m {
                g[(i, j)] = e[i].dot(&e[j]);
            }
            rhs[i] = -e[i].dot(&p0);
            scale = scale.max(g[(i, i)]);
        }
        if scale == 0.0 || g.determinant().abs() <= 1e-12 * scale.powi(m as i32) {
            return None;
        }
        let mu = g.lu().solve(&rhs)?;
        let mut lambda = [0.0; 4];
        lambda[0] = 1.0 - mu.iter().take(m).sum::<f64>();
        lambda[1..=m].copy_from_slice(&mu.as_slice()[..m]);
        if lambda.iter().any(|&l| l < 0.0) {
            return None;
        }
        let x = (0..=m).map(|i| self.pts[idx[i]] * lambda[i]).sum();
        Some((x, lambda))
    }
}
