//! What a planner hands the executor: the steps of a robot's task (shift the weight,
//! release a cup, wait, swing a limb along a path, press a cup on until it grips). A
//! planner decides the steps and their paths; [`crate::exec`] carries them out for every
//! planner alike, so planners differ only in what they decide.

use super::spline::CubicSpline;
use super::Observation;
use crate::kin;
use crate::model::RobotModel;
use nalgebra::{Isometry3, Translation3, Vector3};

/// How a body motion blends from rest to rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Blend {
    /// 3u² − 2u³: zero velocity at both ends (Method B's weight shift).
    Cubic,
    /// 10u³ − 15u⁴ + 6u⁵: zero velocity and acceleration at both ends (scripted shifts).
    Quintic,
}

impl Blend {
    /// The blended fraction at `u` ∈ [0, 1].
    pub fn at(self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        match self {
            Blend::Cubic => 3.0 * u * u - 2.0 * u * u * u,
            Blend::Quintic => smooth(u),
        }
    }
}

/// Quintic smoothstep: zero velocity and acceleration at both ends.
pub fn smooth(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
}

/// Where a body shift goes, resolved by the executor when the step starts (from the body
/// pose the plan holds then).
#[derive(Debug, Clone, PartialEq)]
pub enum BodyGoal {
    /// This pose (world).
    Pose(Isometry3<f64>),
    /// Moved by this vector (m, world); height and orientation kept.
    By(Vector3<f64>),
    /// Toward the line through the holding cups other than `limb`'s until the centre of
    /// mass is `margin` m from it on `limb`'s side (our balance addition, SPEC §2).
    Unload { limb: usize, margin: f64 },
    /// Over the centroid of the holding cups, same height and orientation.
    Centroid,
}

impl BodyGoal {
    /// The pose this goal means with the body at `from` and the joints commanded at
    /// `targets`.
    pub fn resolve(
        &self,
        model: &RobotModel,
        obs: &Observation,
        from: &Isometry3<f64>,
        targets: &[f64],
    ) -> Isometry3<f64> {
        match self {
            BodyGoal::Pose(p) => *p,
            BodyGoal::By(v) => Isometry3::from_parts(
                Translation3::from(from.translation.vector + v),
                from.rotation,
            ),
            BodyGoal::Unload { limb, margin } => {
                balance_pose(model, obs, from, *limb, *margin, targets)
            }
            BodyGoal::Centroid => centroid_pose(obs, from),
        }
    }
}

/// A joint-space polyline of one limb's three worm joints, run with a quintic profile of
/// its arc length (starts and stops at rest).
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    points: Vec<[f64; 3]>,
    arc: Vec<f64>,
    duration: f64,
}

impl Polyline {
    /// `points` (start first) run in `duration` s.
    pub fn new(points: Vec<[f64; 3]>, duration: f64) -> Polyline {
        let arc = arc_lengths(&points);
        Polyline {
            points,
            arc,
            duration,
        }
    }

    /// `points` run at `peak_speed` rad/s at the profile's peak (a quintic peaks at 1.875 ×
    /// its mean), at least `min_duration` s.
    pub fn at_peak_speed(points: Vec<[f64; 3]>, peak_speed: f64, min_duration: f64) -> Polyline {
        let total = *arc_lengths(&points).last().unwrap_or(&0.0);
        Polyline::new(points, (1.875 * total / peak_speed).max(min_duration))
    }

    pub fn points(&self) -> &[[f64; 3]] {
        &self.points
    }

    /// rad: the largest-joint arc length.
    pub fn length(&self) -> f64 {
        *self.arc.last().unwrap_or(&0.0)
    }

    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The joints at time `t` (s).
    pub fn at(&self, t: f64) -> [f64; 3] {
        polyline_at(&self.points, &self.arc, t / self.duration.max(1e-12))
    }
}

/// Cumulative joint-space length (largest joint step, rad) along a polyline.
pub fn arc_lengths(path: &[[f64; 3]]) -> Vec<f64> {
    let mut arc = vec![0.0];
    for w in path.windows(2) {
        let step = (0..3)
            .map(|k| (w[1][k] - w[0][k]).abs())
            .fold(0.0, f64::max);
        let last = *arc.last().unwrap_or(&0.0);
        arc.push(last + step);
    }
    arc
}

/// The point of a polyline at fraction `u` of its duration, with a quintic arc-length
/// profile (starts and stops at rest).
pub fn polyline_at(path: &[[f64; 3]], arc: &[f64], u: f64) -> [f64; 3] {
    if path.len() < 2 {
        return path.first().copied().unwrap_or([0.0; 3]);
    }
    let total = *arc.last().unwrap_or(&0.0);
    let want = smooth(u) * total;
    let i = arc.partition_point(|&a| a < want).clamp(1, path.len() - 1);
    let seg = (arc[i] - arc[i - 1]).max(1e-12);
    let v = ((want - arc[i - 1]) / seg).clamp(0.0, 1.0);
    std::array::from_fn(|k| path[i - 1][k] + (path[i][k] - path[i - 1][k]) * v)
}

/// A scripted swing of the ankle centre: lift along the normal of the surface the cup left
/// (first quarter), carry by `by` (middle half), lower (last quarter), each with a smooth
/// profile; the limb follows by leg IK. Resolved when the step starts, from where the
/// ankle is commanded.
#[derive(Debug, Clone, PartialEq)]
pub struct AnkleSwing {
    /// m, world
    pub by: Vector3<f64>,
    /// m along the surface normal
    pub lift: f64,
    /// s
    pub duration: f64,
}

/// The ankle path of an [`AnkleSwing`] once its start is known.
#[derive(Debug, Clone, PartialEq)]
pub struct AnklePath {
    /// Ankle centre at the start and at the end, touching the surface (world, m).
    pub start: Vector3<f64>,
    pub goal: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub lift: f64,
    pub duration: f64,
}

impl AnklePath {
    /// Ankle position at time `t` (s).
    pub fn at(&self, t: f64) -> Vector3<f64> {
        let u = t / self.duration.max(1e-12);
        let up = self.normal * self.lift;
        if u < 0.25 {
            self.start + up * smooth(u / 0.25)
        } else if u < 0.75 {
            self.start + up + (self.goal - self.start) * smooth((u - 0.25) / 0.5)
        } else {
            self.goal + up * (1.0 - smooth((u - 0.75) / 0.25))
        }
    }
}

/// The path of a swinging limb.
#[derive(Debug, Clone, PartialEq)]
pub enum LimbPath {
    /// A clamped cubic spline of the limb's three worm joints (yaw, pitch, knee; rad).
    Spline(CubicSpline),
    /// A joint-space polyline with a quintic profile.
    Polyline(Polyline),
    /// An ankle-centre path followed by leg IK.
    Ankle(AnklePath),
}

impl LimbPath {
    /// s
    pub fn duration(&self) -> f64 {
        match self {
            LimbPath::Spline(s) => s.duration(),
            LimbPath::Polyline(p) => p.duration(),
            LimbPath::Ankle(a) => a.duration,
        }
    }
}

/// When a swing counts as done besides reaching the path's end: the limb's worm joints
/// within `tolerance` (rad) of the path's end, or `timeout` s after the path ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settle {
    pub tolerance: f64,
    pub timeout: Option<f64>,
}

/// How a cup that has not gripped yet creeps toward its surface: after `after` s, along
/// the surface normal at `speed` m/s, from `standoff` m out to at most `max_press` m past
/// the plane, with the ankle over `flush` (where the ankle centre is with the face flush).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Creep {
    pub flush: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub standoff: f64,
    pub after: f64,
    pub speed: f64,
    pub max_press: f64,
}

/// One step of a task, in the robot's terms.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Move the body to `goal` in `duration` s with every holding leg on stance IK.
    Shift {
        goal: BodyGoal,
        duration: f64,
        blend: Blend,
    },
    /// Switch a cup's vacuum off; the limb holds its joints.
    Release { limb: usize },
    /// Hold everything for `duration` s (brakes engaging, a settle).
    Wait { duration: f64 },
    /// Carry a free limb along a path (`approach`: path time where the approach along the
    /// surface normal starts, if the path has one).
    Swing {
        limb: usize,
        path: SwingPath,
        settle: Option<Settle>,
        approach: Option<f64>,
    },
    /// Switch a cup's vacuum on and hold (or creep) until it grips, at most `timeout` s;
    /// it must grip with its face within the executor's attach tolerance of `target`
    /// (world, m; none: where the swing before it set the cup down).
    Attach {
        limb: usize,
        timeout: f64,
        creep: Option<Creep>,
        target: Option<Vector3<f64>>,
    },
}

/// A swing's path as planned: joint space, or an ankle swing resolved at the start.
#[derive(Debug, Clone, PartialEq)]
pub enum SwingPath {
    Joints(LimbPath),
    Ankle(AnkleSwing),
}

/// The body pose (same height and orientation) that puts the centre of mass `margin` m
/// from the line through the holding cups other than `unload`'s, on the unloaded cup's
/// side (0: on the line). Our addition to the paper (SPEC section 2, balance): found by a few
/// fixed-point iterations of stance IK + forward kinematics.
pub fn balance_pose(
    model: &RobotModel,
    obs: &Observation,
    from: &Isometry3<f64>,
    unload: usize,
    margin: f64,
    targets: &[f64],
) -> Isometry3<f64> {
    let others: Vec<usize> = (0..model.limbs.len())
        .filter(|&l| l != unload && obs.cups[l].holding())
        .collect();
    if others.len() != 2 {
        return *from;
    }
    let up = obs.up;
    let flat = |v: Vector3<f64>| v - up * v.dot(&up);
    let p1 = flat(
        obs.cups[others[0]]
            .anchor
            .unwrap_or(obs.cups[others[0]].face),
    );
    let p2 = flat(
        obs.cups[others[1]]
            .anchor
            .unwrap_or(obs.cups[others[1]].face),
    );
    let line = (p2 - p1).normalize();
    let away = {
        let u = flat(obs.cups[unload].face) - p1;
        -(u - line * u.dot(&line)).normalize()
    };
    let mut pose = *from;
    let mut q = targets.to_vec();
    for _ in 0..8 {
        for (li, limb) in model.limbs.iter().enumerate() {
            let c = &obs.cups[li];
            if let (Some(a), true) = (c.anchor_ankle, c.holding()) {
                let r = [q[limb.worm[0]], q[limb.worm[1]], q[limb.worm[2]]];
                if let Ok(s) = kin::stance_ik(model, li, &pose, &a, &r) {
                    for (&j, v) in limb.worm.iter().zip(s) {
                        q[j] = v;
                    }
                }
            }
        }
        let com = flat(kin::center_of_mass(model, &kin::forward(model, &pose, &q)));
        let rel = com - p1;
        let off = rel - line * rel.dot(&line);
        let err = off + away * margin;
        pose.translation.vector -= err;
        if err.norm() < 1e-5 {
            break;
        }
    }
    pose
}

/// The body pose over the centroid of the holding cups, same height and orientation.
pub fn centroid_pose(obs: &Observation, from: &Isometry3<f64>) -> Isometry3<f64> {
    let held: Vec<Vector3<f64>> = obs
        .cups
        .iter()
        .filter(|c| c.holding())
        .filter_map(|c| c.anchor)
        .collect();
    if held.is_empty() {
        return *from;
    }
    let c = held.iter().sum::<Vector3<f64>>() / held.len() as f64;
    let up = obs.up;
    let mut t = from.translation.vector;
    let d = c - t;
    t += d - up * d.dot(&up);
    Isometry3::from_parts(Translation3::from(t), from.rotation)
}
