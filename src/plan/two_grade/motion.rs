//! A move's motion (SPEC §5.3): the clamped cubic spline of the moving limb's joints
//! from where it stands through the phases of a climb (lift, out from the wall, along the
//! wall normal onto the wall), checked before it is used; and the sphere clearances the
//! second grade works with.

use super::first_grade::{clearance_links, hold, MoveProblem};
use super::objective::Objective;
use super::params::TwoGradeParams;
use crate::kin;
use crate::kin::check::{KnownObstacle, Moving};
use crate::kin::distance::Convex;
use crate::kin::motion::{lowest, MotionBound, Seek, MARGIN_EPS};
use crate::model::RobotModel;
use crate::plan::spline::CubicSpline;
use crate::plan::step::Blend;
use crate::plan::Termination;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};

/// A move's motion, planned: the objective, the limb's spline and the knots' labels.
#[derive(Debug, Clone)]
pub struct MovePlan {
    pub objective: Objective,
    /// Moving limb's joint spline (yaw, pitch, knee), body at the objective pose.
    pub spline: CubicSpline,
    /// Index of the knot where the approach along the wall normal starts.
    pub approach_knot: usize,
    /// Cup face along the spline (world), for the log.
    pub cup_path: Vec<Vector3<f64>>,
    /// The ankle centre with the cup flush on the target, and the surface normal.
    pub wall_ankle: Vector3<f64>,
    pub normal: Vector3<f64>,
}

impl MoveProblem<'_> {
    /// The limb's knots with the body at `base`: where it stands, lifted, out from the
    /// wall, then along the wall normal onto the wall (pressed). Err: a knot out of reach.
    fn knots(
        &self,
        p: &TwoGradeParams,
        base: &Isometry3<f64>,
        q: &[f64],
    ) -> Result<(Vec<Vec<f64>>, usize), String> {
        let limb = &self.model.limbs[self.limb];
        let w = limb.worm;
        let wall_ankle = kin::ankle_over_face(self.model, &self.target, &self.normal);
        let mut pts = vec![
            ("start", self.start_ankle),
            ("lifted", self.start_ankle + self.start_normal * p.lift),
        ];
        for k in (1..=3).rev() {
            pts.push((
                "approach",
                wall_ankle + self.normal * (p.approach * k as f64 / 3.0),
            ));
        }
        pts.push(("on the wall", wall_ankle + self.normal * p.standoff));
        let mut out = Vec::with_capacity(pts.len());
        let mut r = [q[w[0]], q[w[1]], q[w[2]]];
        for (i, (what, pt)) in pts.iter().enumerate() {
            let local = base.inverse_transform_point(&Point3::from(*pt)).coords;
            // The first knot is where the weight shift leaves the limb (its cup still on
            // the floor, the body at `base`), not where it stood before the shift: starting
            // from there made the servos jump to the spline at their speed limit as the
            // swing began, and that jerk peeled the holding cups.
            let seed = if i == 0 {
                [self.q[w[0]], self.q[w[1]], self.q[w[2]]]
            } else {
                r
            };
            let s = kin::leg_ik(self.model, self.limb, &local, &seed)
                .map_err(|e| format!("the {what} point is out of reach: {e}"))?;
            r = s;
            out.push(s.to_vec());
        }
        Ok((out, 2))
    }

    /// Builds and checks the spline to an objective; Err says why it cannot be used.
    pub fn plan(&self, p: &TwoGradeParams, o: &Objective) -> Result<MovePlan, String> {
        self.plan_until(p, o, &Termination::default())
    }

    /// [`MoveProblem::plan`] under `term`, checked at every path sample.
    pub fn plan_until(
        &self,
        p: &TwoGradeParams,
        o: &Objective,
        term: &Termination,
    ) -> Result<MovePlan, String> {
        if let Some(why) = o.invalid.first() {
            return Err(why.to_string());
        }
        if o.tilt > p.max_tilt_deg.to_radians() {
            return Err(format!(
                "the cup would meet the wall tilted {:.1} deg (at most {} deg)",
                o.tilt.to_degrees(),
                p.max_tilt_deg
            ));
        }
        // The three-cup weight shift from the start pose to the objective's body pose.
        let mut all = self.stance.clone();
        all.push(self.mover());
        let mut qh = self.q.clone();
        for i in 0..=8 {
            let u = i as f64 / 8.0;
            let b = Isometry3::from_parts(
                Translation3::from(
                    self.base
                        .translation
                        .vector
                        .lerp(&o.base.translation.vector, u),
                ),
                self.base.rotation.slerp(&o.base.rotation, u),
            );
            let bend = hold(self.model, &b, &all, &mut qh).map_err(|(l, e)| {
                format!(
                    "weight shift: stance leg {} cannot hold: {e}",
                    self.model.limbs[l].name
                )
            })?;
            if bend > p.ankle_max_deg.to_radians() {
                return Err(format!(
                    "weight shift: an ankle bends {:.1} deg at {:.0}%",
                    bend.to_degrees(),
                    u * 100.0
                ));
            }
        }
        let (knots, approach_knot) = self.knots(p, &o.base, &o.q)?;
        let spline = CubicSpline::paced(&knots, p.exec_speed, 0.4);
        let limb = &self.model.limbs[self.limb];
        let links = clearance_links(self.model, self.limb);
        let mut q = o.q.clone();
        let mut cup_path = Vec::new();
        // Per sample: its time and margin (m) for the check of the way between samples.
        let mut marks: Vec<(f64, f64)> = Vec::new();
        let steps = (spline.duration() / p.check_dt).ceil() as usize;
        for i in 0..=steps {
            if term.should_stop() {
                return Err(BUDGET_RAN_OUT.into());
            }
            let t = spline.duration() * i as f64 / steps.max(1) as f64;
            let s = spline.at(t);
            for k in 0..3 {
                q[limb.worm[k]] = s[k];
            }
            let poses = kin::forward(self.model, &o.base, &q);
            cup_path.push(kin::cup_face(self.model, &poses, limb.cup_link).0);
            let r = self.checker.check_poses(&poses, &q, self.env);
            if !r.joint_limits.is_empty() || !r.self_collisions.is_empty() {
                return Err(format!(
                    "the path breaks a joint limit or self-collides at t = {t:.2} s"
                ));
            }
            if !r.surface_collisions.is_empty()
                || self.checker.surface_gap(&poses, &links, self.env) < 0.0
            {
                return Err(format!("the path enters a surface at t = {t:.2} s"));
            }
            if let Some(c) = r.clearance {
                if c.distance < p.threat_clearance {
                    return Err(format!(
                        "the path passes {:.1} mm from {} at t = {t:.2} s",
                        c.distance * 1e3,
                        self.env.obstacles()[c.obstacle].name
                    ));
                }
            }
            let (_, peel) = self.stance_state(&poses, &q, p);
            if peel > p.peel_budget * p.path_peel_factor {
                return Err(format!(
                    "a holding cup would carry {peel:.2} N·m at t = {t:.2} s"
                ));
            }
            marks.push((t, self.path_margin(p, &o.base, &q)));
        }
        // And on the way between the samples (SPEC §5.6, `kin::motion`).
        for w in marks.windows(2) {
            let ((t0, m0), (t1, m1)) = (w[0], w[1]);
            let at = |s: f64| t0 + (t1 - t0) * s;
            let mut qm = o.q.clone();
            let found = lowest(
                m0,
                m1,
                Seek::Above(-MARGIN_EPS),
                &|s0, s1| {
                    let travel = spline.variation(at(s0), at(s1));
                    self.checker.motion_bound().joints(&limb.worm, &travel)
                },
                &mut |s| {
                    for (&j, v) in limb.worm.iter().zip(spline.at(at(s))) {
                        qm[j] = v;
                    }
                    self.path_margin(p, &o.base, &qm)
                },
            );
            if found.bound <= -MARGIN_EPS {
                return Err(format!(
                    "the path comes within {:.1} mm of the obstacles or a surface between t = {t0:.2} and {t1:.2} s",
                    (p.threat_clearance + found.bound).max(0.0) * 1e3
                ));
            }
        }
        let mut objective = o.clone();
        let end = spline.at(spline.duration());
        for (&j, v) in limb.worm.iter().zip(&end) {
            objective.q[j] = *v;
        }
        Ok(MovePlan {
            objective,
            spline,
            approach_knot,
            cup_path,
            wall_ankle: kin::ankle_over_face(self.model, &self.target, &self.normal),
            normal: self.normal,
        })
    }
}

impl MoveProblem<'_> {
    /// m: how far the path's pose with the body at `base` and joints `q` is from being
    /// refused for contact: the moving limb's obstacle clearance less `threat_clearance`,
    /// its surface gap, half its self gap; −∞ past a joint limit
    /// (`kin::check::Report::margin`).
    fn path_margin(&self, p: &TwoGradeParams, base: &Isometry3<f64>, q: &[f64]) -> f64 {
        let poses = kin::forward(self.model, base, q);
        let moving = Moving::limb(self.model, self.limb);
        let r = self
            .checker
            .check_moving(&poses, q, self.env, Some(&moving));
        r.margin.min(r.moving_clearance - p.threat_clearance)
    }
}

/// The sphere clearance (m) of `limb` (its contact spheres, the paper's collision model)
/// for joint angles `q` with the body at `base`, against `obstacles`.
pub fn limb_clearance(
    model: &RobotModel,
    base: &Isometry3<f64>,
    q: &[f64],
    limb: usize,
    obstacles: &[KnownObstacle],
) -> f64 {
    let poses = kin::forward(model, base, q);
    let mut best = f64::INFINITY;
    for s in &model.contact_spheres {
        if model.links[s.link]
            .parent_joint
            .is_none_or(|j| model.joints[j].limb != limb)
        {
            continue;
        }
        let c = (poses[s.link] * Point3::from(s.center)).coords;
        for o in obstacles {
            let gap = Convex::of_parry(o.shape.as_ref()).point_distance(&o.pose, &c) - s.radius;
            best = best.min(gap);
        }
    }
    best
}

/// Smallest sphere clearance of `limb` along `spline` from time `s` to its end, with the
/// body at `base` and the other joints at `q`: a lower bound on the whole way (within
/// `kin::motion::MOTION_STEP / 2` of the lowest), from `PATH_SAMPLES` samples and more
/// where they do not cover the way between them (`kin::motion::lowest`).
pub fn path_clearance(
    model: &RobotModel,
    base: &Isometry3<f64>,
    q: &[f64],
    limb: usize,
    spline: &CubicSpline,
    s: f64,
    obstacles: &[KnownObstacle],
) -> f64 {
    let worm = model.limbs[limb].worm;
    let bound = MotionBound::new(model);
    let mut q = q.to_vec();
    let dur = spline.duration();
    let n = PATH_SAMPLES;
    let time = |i: f64| s + (dur - s) * i / n as f64;
    let mut clearance_at = |t: f64| {
        let v = spline.at(t);
        for k in 0..3 {
            q[worm[k]] = v[k];
        }
        limb_clearance(model, base, &q, limb, obstacles)
    };
    let samples: Vec<f64> = (0..=n).map(|i| clearance_at(time(i as f64))).collect();
    let least = samples.iter().copied().fold(f64::INFINITY, f64::min);
    let mut best = least;
    for i in 0..n {
        let (t0, t1) = (time(i as f64), time(i as f64 + 1.0));
        let at = |u: f64| t0 + (t1 - t0) * u;
        let found = lowest(
            samples[i],
            samples[i + 1],
            Seek::Lowest(best),
            &|u0, u1| bound.joints(&worm, &spline.variation(at(u0), at(u1))),
            &mut |u| clearance_at(at(u)),
        );
        best = best.min(found.bound);
    }
    best
}

/// Why a search gave up when its termination condition stopped it.
pub const BUDGET_RAN_OUT: &str = "the planning budget ran out";

/// Samples of the rest of a path where [`path_clearance`] checks it.
pub const PATH_SAMPLES: usize = 24;

/// The phase-3 spline: the rest of `spline` from time `s` with the compliance's bend
/// `offset` added and fading out smoothly by spline time `until` (an approach knot's;
/// sampled at `resume_knots` points, then the knots after it unchanged), starting from
/// where the limb is commanded now.
pub fn resume_spline(
    p: &TwoGradeParams,
    spline: &CubicSpline,
    offset: &[f64; 3],
    s: f64,
    until: f64,
) -> CubicSpline {
    let times = spline.times();
    let mut knots = Vec::new();
    let end = until.max(s);
    let n = p.resume_knots.max(1);
    for i in 0..=n {
        let u = i as f64 / n as f64;
        let t = s + (end - s) * u;
        let fade = 1.0 - Blend::Cubic.at(u);
        let v: Vec<f64> = spline
            .at(t)
            .iter()
            .zip(offset)
            .map(|(a, o)| a + o * fade)
            .collect();
        knots.push(v);
        if end - s < 1e-9 {
            break;
        }
    }
    for (i, &t) in times.iter().enumerate() {
        if t > end + 1e-9 {
            knots.push(spline.knots()[i].clone());
        }
    }
    if knots.len() < 2 {
        knots.push(spline.at(spline.duration()));
    }
    CubicSpline::paced(&knots, p.exec_speed, 0.2)
}

/// The phase-3 spline that un-bends first: from where the limb is commanded now, the
/// compliance's bend `offset` fades out with the spline held at time `s`, and then the
/// rest of `spline` follows unchanged from the knot after `s`: the limb goes back onto
/// the path the first grade checked, where the fade of [`resume_spline`] along the path
/// ahead would take a large bend through a surface. `order` lists the joints (0 hip yaw,
/// 1 hip pitch, 2 knee) in the order they un-bend, one after the other, each over
/// `resume_knots` samples; one entry `[0, 1, 2]` in a single group un-bends them
/// together (see [`UNBEND_ORDERS`]). Also the index, in the new spline, of `spline`'s
/// knot `knot` (where `s` is past it, the last knot of the fade).
pub fn unbend_spline(
    p: &TwoGradeParams,
    spline: &CubicSpline,
    offset: &[f64; 3],
    s: f64,
    order: &[&[usize]],
    knot: usize,
) -> (CubicSpline, usize) {
    let times = spline.times();
    let n = p.resume_knots.max(1);
    let here = spline.at(s);
    let mut bend = *offset;
    let mut knots: Vec<Vec<f64>> = vec![here.iter().zip(&bend).map(|(a, o)| a + o).collect()];
    for group in order {
        let from = bend;
        for i in 1..=n {
            let u = i as f64 / n as f64;
            let fade = 1.0 - Blend::Cubic.at(u);
            for &j in group.iter() {
                bend[j] = from[j] * fade;
            }
            knots.push(here.iter().zip(&bend).map(|(a, o)| a + o).collect());
        }
    }
    let faded = knots.len() - 1;
    let first_ahead = times.iter().filter(|&&t| t <= s + 1e-9).count();
    knots.extend(spline.knots()[first_ahead..].iter().cloned());
    let at = if knot >= first_ahead {
        faded + 1 + (knot - first_ahead)
    } else {
        faded
    };
    (CubicSpline::paced(&knots, p.exec_speed, 0.2), at)
}

/// The orders [`unbend_spline`] tries, first to last: all three joints together, then
/// each joint alone in turn (every permutation).
pub const UNBEND_ORDERS: [&[&[usize]]; 7] = [
    &[&[0, 1, 2]],
    &[&[0], &[1], &[2]],
    &[&[0], &[2], &[1]],
    &[&[1], &[0], &[2]],
    &[&[1], &[2], &[0]],
    &[&[2], &[0], &[1]],
    &[&[2], &[1], &[0]],
];
