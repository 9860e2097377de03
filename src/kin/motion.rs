//! Motion between checked poses (SPEC §5.6, issue 25): a path is checked on the whole
//! motion between its poses, not only at them.
//!
//! The bound. Along a motion that turns joint j by Δq_j (rad) and moves the body by Δt
//! (m) and turns it by θ (rad), no point of the robot (its collision shapes, contact
//! spheres, centres of mass) travels farther than
//!     D = |Δt| + θ·R_base + Σ_j |Δq_j|·R_j,
//! where R_j is the farthest any such point downstream of joint j can be from the joint's
//! origin (a point on its axis) in any configuration: the sum of the joint offsets down
//! the chain plus the farthest shape point of each link, from the model
//! ([`MotionBound::new`]). (A point's speed is at most |ṫ| + |ω|·|p − base| + Σ|q̇_j|·|p −
//! o_j|; integrate.) For a joint path that is not straight, Σ|Δq_j| is its total variation.
//!
//! The check. A clearance (a distance from the robot to obstacles or surfaces) changes
//! by at most the displacement. So between two checked poses s0, s1 with clearances c0,
//! c1 and displacement bound L, the clearance is at least (c0 + c1 − L)/2 everywhere.
//! [`lowest`] refines the motion where that bound is not enough (conservative
//! advancement): a motion it passes keeps its required clearance at every pose on it, not
//! just at the checked ones. It refines down to samples [`MOTION_STEP`] apart (in
//! displacement), where clearance at the samples above the requirement plus 0.5 mm
//! suffices; a motion that cannot be shown clear at that spacing is refused, although it
//! may pass within 0.5 mm without touching. Only next to the motion's first and last pose
//! it refines further (to 1 µm), so a limb that starts close to an obstacle can still
//! move away.
//! Far from obstacles a step costs no extra check; near one, about D / MOTION_STEP.

use crate::model::RobotModel;
use nalgebra::Isometry3;

/// m: the most any robot point may move between two checked poses of a motion where the
/// checks at the poses do not already cover it (then each pose needs its required
/// clearance plus half this), away from the motion's ends. One value for every planner's
/// path check.
pub const MOTION_STEP: f64 = 1e-3;

/// m: a margin this small still counts as clear (a pose exactly at its required
/// clearance is valid); far below any clearance that matters.
pub const MARGIN_EPS: f64 = 1e-9;

/// Next to a motion's first and last pose samples go down to this fraction of
/// [`MOTION_STEP`] (1 µm), so a limb that starts or ends within 0.5 mm of an obstacle can
/// still move away or arrive along a way that does not touch it.
const END_REFINEMENT: f64 = 1.0 / 1024.0;

/// Deepest refinement (halvings of a motion's parameter) [`lowest`] makes; 2^-40 of a
/// motion is far below any displacement that matters.
const MAX_DEPTH: u32 = 40;

/// Per joint and for the body: how far a robot point can be from the joint's axis.
#[derive(Debug, Clone)]
pub struct MotionBound {
    /// m, per joint (model order): the farthest a point downstream of the joint can be
    /// from its origin.
    pub lever: Vec<f64>,
    /// m: the farthest any robot point can be from the base frame's origin.
    pub base: f64,
}

impl MotionBound {
    pub fn new(model: &RobotModel) -> MotionBound {
        // Each link's own points: its collision shapes (with their parry frame), its
        // contact spheres and its centre of mass.
        let mut reach: Vec<f64> = model
            .links
            .iter()
            .map(|l| {
                let shapes = l.collision.iter().map(|s| {
                    let frame = s.origin * crate::kin::shape::shape_frame(&s.kind);
                    frame.translation.vector.norm()
                        + crate::kin::distance::Convex::of(&s.kind).bounding_radius()
                });
                shapes.fold(l.com.norm(), f64::max)
            })
            .collect();
        for s in &model.contact_spheres {
            reach[s.link] = reach[s.link].max(s.center.norm() + s.radius);
        }
        let face = model.cup_geom.face_offset.abs() + model.cup_geom.radius;
        for l in &model.limbs {
            reach[l.cup_link] = reach[l.cup_link].max(face);
        }
        // Children after parents in the joint list (as `kin::forward` walks it), so
        // backwards every child's subtree is complete before its parent uses it.
        for j in model.joints.iter().rev() {
            let via = j.origin.translation.vector.norm() + reach[j.child];
            reach[j.parent] = reach[j.parent].max(via);
        }
        MotionBound {
            lever: model.joints.iter().map(|j| reach[j.child]).collect(),
            base: reach[model.root],
        }
    }

    /// m: the most any robot point moves on the straight motion from `a` to `b` (joints
    /// linear, the body's translation linear and its rotation a slerp, as
    /// `Isometry3::lerp_slerp`).
    pub fn straight(&self, a: (&Isometry3<f64>, &[f64]), b: (&Isometry3<f64>, &[f64])) -> f64 {
        let joints: f64 =
            a.1.iter()
                .zip(b.1)
                .zip(&self.lever)
                .map(|((x, y), r)| (x - y).abs() * r)
                .sum();
        let turn = a.0.rotation.angle_to(&b.0.rotation);
        (b.0.translation.vector - a.0.translation.vector).norm() + turn * self.base + joints
    }

    /// m: the most any robot point moves when only `joints` turn, by `travel` (rad, the
    /// total variation of each).
    pub fn joints(&self, joints: &[usize], travel: &[f64]) -> f64 {
        joints
            .iter()
            .zip(travel)
            .map(|(&j, t)| self.lever[j] * t.abs())
            .sum()
    }
}

/// What [`lowest`] found along a motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lowest {
    /// m: a lower bound on the function along the whole motion (a sample's value when
    /// the search stopped at one at or below the floor).
    pub bound: f64,
    /// The motion parameter of the lowest sample.
    pub at: f64,
    /// Samples evaluated beyond the two ends.
    pub samples: usize,
}

/// What [`lowest`] is asked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Seek {
    /// Whether the function stays above this (m) along the motion: refines only where the
    /// bound is not above it, stops at the first sample at or below it.
    Above(f64),
    /// Its lowest value, to within `MOTION_STEP / 2`; the value is a known upper bound
    /// of it (the lowest of other samples of the same motion; infinity: none).
    Lowest(f64),
}

/// The lowest a clearance `f` (m, changing at most as fast as the robot's points move)
/// can be along a motion s ∈ [0, 1], from its values at the ends `f0`, `f1` and samples
/// where needed; `disp(s0, s1)` bounds how far any robot point moves from s0 to s1 (m).
/// Samples are taken depth first, so with [`Seek::Above`] the first sample at or below
/// the floor is the earliest such one found.
pub fn lowest(
    f0: f64,
    f1: f64,
    seek: Seek,
    disp: &dyn Fn(f64, f64) -> f64,
    f: &mut dyn FnMut(f64) -> f64,
) -> Lowest {
    let mut out = Lowest {
        bound: f64::INFINITY,
        at: 0.0,
        samples: 0,
    };
    let mut best = (f0, 0.0);
    if f1 < f0 {
        best = (f1, 1.0);
    }
    let mut known = match seek {
        Seek::Lowest(k) => k,
        Seek::Above(_) => f64::INFINITY,
    };
    if let Seek::Above(floor) = seek {
        // The first pose already fails; a failing last pose is reported after any earlier
        // failure the walk finds.
        if f0 <= floor {
            out.bound = f0;
            return out;
        }
    }
    // Intervals still to check (s0, c0, s1, c1, depth), the earliest on top.
    let mut stack = vec![(0.0, f0, 1.0, f1, 0u32)];
    while let Some((s0, c0, s1, c1, depth)) = stack.pop() {
        let l = disp(s0, s1);
        let bound = ((c0 + c1 - l) / 2.0).min(c0).min(c1);
        let target = match seek {
            Seek::Above(floor) => floor,
            Seek::Lowest(_) => known.min(best.0) - MOTION_STEP / 2.0,
        };
        if bound > target {
            out.bound = out.bound.min(bound);
            continue;
        }
        // The way out of the motion's first pose and into its last is refined further, so
        // that a limb that starts (or is to end) close to an obstacle can move away (or
        // get there) along a way that does not touch it.
        let at_an_end = s0 == 0.0 || s1 == 1.0;
        let finest = if at_an_end {
            MOTION_STEP * END_REFINEMENT
        } else {
            MOTION_STEP
        };
        if l <= finest || depth >= MAX_DEPTH {
            out.bound = out.bound.min(bound);
            if matches!(seek, Seek::Above(_)) {
                // Samples this close and still not clear: refused here.
                out.at = if c0 <= c1 { s0 } else { s1 };
                return out;
            }
            continue;
        }
        let sm = 0.5 * (s0 + s1);
        let cm = f(sm);
        out.samples += 1;
        if cm < best.0 {
            best = (cm, sm);
        }
        known = known.min(cm);
        if let Seek::Above(floor) = seek {
            if cm <= floor {
                out.bound = cm;
                out.at = sm;
                return out;
            }
        }
        stack.push((sm, cm, s1, c1, depth + 1));
        stack.push((s0, c0, sm, cm, depth + 1));
    }
    out.at = best.1;
    out.bound = out.bound.min(best.0);
    out
}
