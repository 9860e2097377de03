//! An oracle for the distance between two model primitives that shares no code with
//! `kin::distance` or parry: closed forms of a point's distance to a box, a cylinder, a
//! segment and a sphere, written here, and a branch-and-bound over the surface of one
//! shape that proves an interval [lo, hi] holding the true distance (see [`oracle`]).
#![allow(dead_code)]

use nalgebra::{Isometry3, Vector3};
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use trilimb::model::ShapeKind;

/// The oracle's shapes, in URDF frames (cylinder and capsule along local z).
pub fn point_distance(kind: &ShapeKind, pose: &Isometry3<f64>, p: &Vector3<f64>) -> f64 {
    let l = pose.inverse_transform_point(&(*p).into()).coords;
    let d = match kind {
        ShapeKind::Sphere { radius } => l.norm() - radius,
        ShapeKind::Box { half } => {
            let o = Vector3::new(
                (l.x.abs() - half.x).max(0.0),
                (l.y.abs() - half.y).max(0.0),
                (l.z.abs() - half.z).max(0.0),
            );
            (o.x * o.x + o.y * o.y + o.z * o.z).sqrt()
        }
        ShapeKind::Cylinder { radius, length } => {
            let dr = ((l.x * l.x + l.y * l.y).sqrt() - radius).max(0.0);
            let dz = (l.z.abs() - length / 2.0).max(0.0);
            (dr * dr + dz * dz).sqrt()
        }
        ShapeKind::Capsule { radius, length } => {
            let z = l.z.clamp(-length / 2.0, length / 2.0);
            (l.x * l.x + l.y * l.y + (l.z - z) * (l.z - z)).sqrt() - radius
        }
    };
    d.max(0.0)
}

/// A patch of a surface (or of a segment): a parameter box and how to map it.
#[derive(Clone, Copy)]
enum Patch {
    /// Box face: centre, two unit edge directions (world), half sizes along them.
    Face {
        c: Vector3<f64>,
        u: Vector3<f64>,
        v: Vector3<f64>,
        hu: f64,
        hv: f64,
    },
    /// Cylinder side (frame, radius): angle [a0, a1], height [z0, z1].
    Side { a: (f64, f64), z: (f64, f64) },
    /// Cylinder cap at height z: radius [r0, r1], angle [a0, a1].
    Cap {
        z: f64,
        r: (f64, f64),
        a: (f64, f64),
    },
    /// Segment from p to q (world), parameter [t0, t1].
    Seg {
        p: Vector3<f64>,
        q: Vector3<f64>,
        t: (f64, f64),
    },
}

struct Surface<'a> {
    pose: &'a Isometry3<f64>,
    radius: f64,
}

impl Patch {
    /// The patch's centre point (world) and a radius within which every patch point lies.
    fn centre(&self, s: &Surface) -> (Vector3<f64>, f64) {
        let w = |x: f64, y: f64, z: f64| (s.pose * nalgebra::Point3::new(x, y, z)).coords;
        match *self {
            Patch::Face { c, hu, hv, .. } => (c, (hu * hu + hv * hv).sqrt()),
            Patch::Side { a, z } => {
                let (am, zm) = ((a.0 + a.1) / 2.0, (z.0 + z.1) / 2.0);
                // chord ≤ arc: |Δ|² ≤ (r Δa)² + Δz²
                let (da, dz) = (s.radius * (a.1 - a.0) / 2.0, (z.1 - z.0) / 2.0);
                (
                    w(s.radius * am.cos(), s.radius * am.sin(), zm),
                    (da * da + dz * dz).sqrt(),
                )
            }
            Patch::Cap { z, r, a } => {
                let (rm, am) = ((r.0 + r.1) / 2.0, (a.0 + a.1) / 2.0);
                // radially to the point's radius, then along its arc (radius ≤ r1)
                (
                    w(rm * am.cos(), rm * am.sin(), z),
                    (r.1 - r.0) / 2.0 + r.1 * (a.1 - a.0) / 2.0,
                )
            }
            Patch::Seg { p, q, t } => {
                let tm = (t.0 + t.1) / 2.0;
                (p + (q - p) * tm, (q - p).norm() * (t.1 - t.0) / 2.0)
            }
        }
    }

    fn split(&self) -> Vec<Patch> {
        match *self {
            Patch::Face { c, u, v, hu, hv } => {
                let (hu, hv) = (hu / 2.0, hv / 2.0);
                [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)]
                    .iter()
                    .map(|(a, b)| Patch::Face {
                        c: c + u * (a * hu) + v * (b * hv),
                        u,
                        v,
                        hu,
                        hv,
                    })
                    .collect()
            }
            Patch::Side { a, z } => {
                let (am, zm) = ((a.0 + a.1) / 2.0, (z.0 + z.1) / 2.0);
                [
                    ((a.0, am), (z.0, zm)),
                    ((a.0, am), (zm, z.1)),
                    ((am, a.1), (z.0, zm)),
                    ((am, a.1), (zm, z.1)),
                ]
                .iter()
                .map(|&(a, z)| Patch::Side { a, z })
                .collect()
            }
            Patch::Cap { z, r, a } => {
                let (rm, am) = ((r.0 + r.1) / 2.0, (a.0 + a.1) / 2.0);
                [
                    ((r.0, rm), (a.0, am)),
                    ((r.0, rm), (am, a.1)),
                    ((rm, r.1), (a.0, am)),
                    ((rm, r.1), (am, a.1)),
                ]
                .iter()
                .map(|&(r, a)| Patch::Cap { z, r, a })
                .collect()
            }
            Patch::Seg { p, q, t } => {
                let tm = (t.0 + t.1) / 2.0;
                vec![
                    Patch::Seg { p, q, t: (t.0, tm) },
                    Patch::Seg { p, q, t: (tm, t.1) },
                ]
            }
        }
    }
}

/// The patches covering a box's or cylinder's surface, or a capsule's segment.
fn patches(kind: &ShapeKind, pose: &Isometry3<f64>) -> (Vec<Patch>, f64) {
    let tau = std::f64::consts::TAU;
    match kind {
        ShapeKind::Box { half } => {
            let axes = [Vector3::x(), Vector3::y(), Vector3::z()];
            let mut out = Vec::new();
            for k in 0..3 {
                let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                for sign in [-1.0, 1.0] {
                    out.push(Patch::Face {
                        c: (pose * nalgebra::Point3::from(axes[k] * (sign * half[k]))).coords,
                        u: pose.rotation * axes[i],
                        v: pose.rotation * axes[j],
                        hu: half[i],
                        hv: half[j],
                    });
                }
            }
            (out, 0.0)
        }
        ShapeKind::Cylinder { radius, length } => {
            let h = length / 2.0;
            let mut out = Vec::new();
            for k in 0..8 {
                let a = (tau * k as f64 / 8.0, tau * (k + 1) as f64 / 8.0);
                out.push(Patch::Side { a, z: (-h, h) });
                for z in [-h, h] {
                    out.push(Patch::Cap {
                        z,
                        r: (0.0, *radius),
                        a,
                    });
                }
            }
            (out, *radius)
        }
        ShapeKind::Capsule { radius, length } => {
            let e = |z: f64| (pose * nalgebra::Point3::new(0.0, 0.0, z)).coords;
            (
                vec![Patch::Seg {
                    p: e(-length / 2.0),
                    q: e(length / 2.0),
                    t: (0.0, 1.0),
                }],
                *radius,
            )
        }
        ShapeKind::Sphere { radius } => (
            vec![Patch::Seg {
                p: pose.translation.vector,
                q: pose.translation.vector,
                t: (0.0, 1.0),
            }],
            *radius,
        ),
    }
}

struct Entry(f64, Patch);
impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.0 == o.0
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0) // min-heap on the lower bound
    }
}

/// An interval [lo, hi] (m) that holds the distance between shape `a` at `pa` and `b` at
/// `pb`, |hi − lo| ≤ `eps` unless `max_pops` ran out. Proof: the distance is the minimum
/// over the points x of A's surface (or, for a capsule or sphere, of its core segment or
/// centre, less its radius) of g(x) = dist(x, B), unless B lies inside A (then B's centre
/// is in A, tested first, and the distance is 0); g is 1-Lipschitz, so on a patch whose
/// points are all within ρ of its centre c, g ≥ g(c) − ρ. Best-first on that bound, hi
/// is the smallest g(c) seen (a real point's distance) and lo the smallest bound left.
pub fn oracle(
    a: &ShapeKind,
    pa: &Isometry3<f64>,
    b: &ShapeKind,
    pb: &Isometry3<f64>,
    eps: f64,
    max_pops: usize,
) -> (f64, f64) {
    // Sample the shape with the cheaper surface: a sphere or capsule core first.
    let rank = |k: &ShapeKind| match k {
        ShapeKind::Sphere { .. } => 0,
        ShapeKind::Capsule { .. } => 1,
        _ => 2,
    };
    let (a, pa, b, pb) = if rank(b) < rank(a) {
        (b, pb, a, pa)
    } else {
        (a, pa, b, pb)
    };
    if point_distance(a, pa, &pb.translation.vector) == 0.0 && rank(a) == 2 {
        return (0.0, 0.0);
    }
    let (list, radius) = patches(a, pa);
    let surface = Surface { pose: pa, radius };
    let core_radius = match a {
        ShapeKind::Sphere { radius } | ShapeKind::Capsule { radius, .. } => *radius,
        _ => 0.0,
    };
    let g = |x: &Vector3<f64>| (point_distance(b, pb, x) - core_radius).max(0.0);
    let mut heap = BinaryHeap::new();
    let mut hi = f64::INFINITY;
    for p in list {
        let (c, rho) = p.centre(&surface);
        let gc = g(&c);
        hi = hi.min(gc);
        heap.push(Entry((gc - rho).max(0.0), p));
    }
    let mut pops = 0;
    while let Some(Entry(lb, p)) = heap.pop() {
        if hi - lb <= eps || pops >= max_pops {
            return (lb.max(0.0), hi);
        }
        pops += 1;
        for q in p.split() {
            let (c, rho) = q.centre(&surface);
            let gc = g(&c);
            hi = hi.min(gc);
            heap.push(Entry((gc - rho).max(0.0), q));
        }
    }
    (hi, hi)
}
