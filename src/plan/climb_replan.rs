//! The baselines on the climb task (README, "Baselines on the climb"). Every planner of a
//! climb shares the first grade's objective, its spline and the phases of a real climb
//! (weight shift, release, lift, approach along the wall normal, vacuum, creep, hold); what
//! differs is how the swing reacts when a perceived obstacle threatens the path ahead.
//! Method B bends the limb by virtual compliance; a baseline stops following the spline and
//! re-plans the rest of the swing, from where the limb is commanded to the first approach
//! knot (`approach` out from the wall, 30/20/10 mm) that is `GOAL_CLEARANCE` clear of every
//! known obstacle (else the clearest), around what it knows:
//! - `rrt_connect`: RRT-Connect in the moving limb's joint space over the shared validity
//!   checker (joint limits, self-, surface- and obstacle collision, `[task.rrt] clearance`
//!   from every known obstacle), shortcut, then densified to `resolution` so that the
//!   spline through the waypoints stays on the checked edges;
//! - `progressive_ga` / `vsga`: Method A's GA phases toward the cup-face point of that
//!   knot until the cup is within `GA_TOLERANCE` of it, then the exact knot. The plain
//!   progressive GA does not model obstacles (as in the reach task); the variable-structure
//!   GA's collision term does.

use super::progressive_ga::{plan_phase_with, GaParams, ReachTask, VsParams};
use super::rrt_connect::{no_path, path_length, rrt_connect, shortcut, RrtParams, Space};
use super::{GenerationStat, PlannerKind, Termination};
use crate::kin;
use crate::kin::check::{Checker, Environment, Moving};
use crate::kin::motion::MARGIN_EPS;
use crate::model::{LinkId, RobotModel};
use nalgebra::{Isometry3, Vector3};
use rand_chacha::ChaCha8Rng;

type Q = [f64; 3];

/// m: a re-plan aims at the first approach knot this clear of every known obstacle.
pub const GOAL_CLEARANCE: f64 = 0.01;

/// m: a GA re-plan ends when the cup face is this close to the approach point.
pub const GA_TOLERANCE: f64 = 0.005;

/// How a climb's swing reacts to an obstacle that threatens the path ahead.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Avoidance {
    /// Method B: the second grade (virtual compliance).
    Compliance,
    /// Re-plan the rest of the swing with RRT-Connect.
    Rrt(RrtParams),
    /// Re-plan the rest of the swing with Method A's GA (`vs`: the variable-structure GA).
    Ga { ga: GaParams, vs: Option<VsParams> },
}

impl Avoidance {
    /// The planner this avoidance runs under.
    pub fn planner_kind(&self) -> PlannerKind {
        match self {
            Avoidance::Compliance => PlannerKind::TwoGrade,
            Avoidance::Rrt(_) => PlannerKind::RrtConnect,
            Avoidance::Ga { vs: None, .. } => PlannerKind::ProgressiveGa,
            Avoidance::Ga { vs: Some(_), .. } => PlannerKind::Vsga,
        }
    }
}

/// A re-planned swing: the moving limb's joint waypoints from the start to the goal.
#[derive(Debug, Clone)]
pub struct Replanned {
    pub path: Vec<Q>,
    /// rad: the sum of each edge's largest joint step.
    pub length: f64,
    /// The GA's generations (empty for RRT-Connect).
    pub generations: Vec<GenerationStat>,
}

/// One re-planning query: the body held at `base`, every joint at `q` but the moving
/// limb's, which goes from `start` to `goal`.
pub struct SwingQuery<'a> {
    pub model: &'a RobotModel,
    pub checker: &'a Checker<'a>,
    pub env: &'a Environment,
    pub base: Isometry3<f64>,
    pub q: Vec<f64>,
    pub limb: usize,
    pub start: Q,
    pub goal: Q,
    /// m kept from every known obstacle (RRT-Connect's validity).
    pub clearance: f64,
    /// The body and moving-limb links (not the cup) that must stay off the surfaces.
    pub links: Vec<LinkId>,
}

impl SwingQuery<'_> {
    fn joints(&self, c: &Q) -> Vec<f64> {
        let limb = &self.model.limbs[self.limb];
        let mut q = self.q.clone();
        for (&j, v) in limb.worm.iter().zip(c) {
            q[j] = *v;
        }
        for &j in &limb.ankle {
            q[j] = 0.0;
        }
        q
    }

    /// The shared validity: no joint limit, no collision of any kind, the links off the
    /// surfaces and `clearance` from every known obstacle.
    pub fn valid(&self, c: &Q) -> bool {
        self.valid_within(c, self.clearance)
    }

    /// [`Self::valid`] with another obstacle clearance (m).
    fn valid_within(&self, c: &Q, clearance: f64) -> bool {
        self.margin_within(c, clearance) > 0.0
    }

    /// m: how far `c` is from invalid at obstacle clearance `clearance` (> 0: valid; see
    /// `rrt_connect::Space::margin`).
    fn margin_within(&self, c: &Q, clearance: f64) -> f64 {
        let q = self.joints(c);
        let poses = kin::forward(self.model, &self.base, &q);
        let moving = Moving::limb(self.model, self.limb);
        let r = self
            .checker
            .check_moving(&poses, &q, self.env, Some(&moving));
        if !r.valid() {
            return -1.0;
        }
        r.margin
            .min(r.moving_clearance - clearance + MARGIN_EPS)
            .min(self.checker.surface_gap(&poses, &self.links, self.env) + MARGIN_EPS)
    }

    /// What makes `c` invalid at obstacle clearance `clearance`, in words (empty when it
    /// is valid).
    pub fn why_invalid(&self, c: &Q, clearance: f64) -> String {
        let q = self.joints(c);
        let poses = kin::forward(self.model, &self.base, &q);
        let r = self.checker.check_poses(&poses, &q, self.env);
        let mut why = Vec::new();
        if !r.joint_limits.is_empty() {
            why.push("a joint limit".to_string());
        }
        if !r.self_collisions.is_empty() {
            why.push("self-collision".to_string());
        }
        if !r.surface_collisions.is_empty() {
            why.push("a surface collision".to_string());
        }
        for (link, o) in &r.obstacle_collisions {
            why.push(format!(
                "{} touches {}",
                self.model.links[*link].name,
                self.env.obstacles()[*o].name
            ));
        }
        if let Some(k) = r.clearance.filter(|k| k.distance < clearance) {
            why.push(format!("{:.1} mm from an obstacle", k.distance * 1e3));
        }
        let gap = self.checker.surface_gap(&poses, &self.links, self.env);
        if gap < 0.0 {
            why.push(format!("a link {:.1} mm inside a surface", -gap * 1e3));
        }
        why.join(", ")
    }

    /// The cup face with the limb at `c` (world).
    pub fn face(&self, c: &Q) -> Vector3<f64> {
        let q = self.joints(c);
        let poses = kin::forward(self.model, &self.base, &q);
        kin::cup_face(self.model, &poses, self.model.limbs[self.limb].cup_link).0
    }

    /// Re-plans with `avoidance` (not `Compliance`). Err says why no path was found.
    pub fn plan(
        &self,
        avoidance: &Avoidance,
        rng: &mut ChaCha8Rng,
        term: &Termination,
    ) -> Result<Replanned, String> {
        match avoidance {
            Avoidance::Compliance => Err("virtual compliance does not re-plan".into()),
            Avoidance::Rrt(p) => self.rrt(p, rng, term),
            Avoidance::Ga { ga, vs } => self.ga(ga, vs.as_ref(), rng, term),
        }
    }

    fn rrt(
        &self,
        p: &RrtParams,
        rng: &mut ChaCha8Rng,
        term: &Termination,
    ) -> Result<Replanned, String> {
        // The obstacle may have appeared closer to the limb than the clearance, or next to
        // the approach configuration the objective fixed: the path may then come as close
        // as its ends are (less a tenth of a millimetre), never closer, and never touch.
        let ends = self
            .obstacle_clearance(&self.start)
            .min(self.obstacle_clearance(&self.goal));
        let clearance = self.clearance.min(ends - 1e-4).max(0.0);
        let margin = |c: &Q| self.margin_within(c, clearance);
        let space = Space {
            margin: &margin,
            lever: self.model.limbs[self.limb]
                .worm
                .map(|j| self.checker.motion_bound().lever[j]),
        };
        let valid = |c: &Q| space.valid(c);
        if !valid(&self.start) {
            return Err("the limb is colliding where it is".into());
        }
        if !valid(&self.goal) {
            return Err(format!(
                "the approach configuration is not valid ({})",
                self.why_invalid(&self.goal, clearance)
            ));
        }
        let limb = &self.model.limbs[self.limb];
        let lo: Q = limb.worm.map(|j| self.model.joints[j].lower);
        let hi: Q = limb.worm.map(|j| self.model.joints[j].upper);
        let path = rrt_connect(self.start, self.goal, (lo, hi), &space, p, rng, term)
            .ok_or_else(|| no_path(p, term))?;
        let path = shortcut(path, p.shortcut_iterations, &space, rng, term);
        let length = path_length(&path);
        Ok(Replanned {
            path: densify(&path, p.resolution.max(0.01) * 2.0),
            length,
            generations: Vec::new(),
        })
    }

    /// m from the nearest known obstacle with the limb at `c` (infinite: none known).
    pub fn obstacle_clearance(&self, c: &Q) -> f64 {
        let q = self.joints(c);
        let poses = kin::forward(self.model, &self.base, &q);
        let r = self.checker.check_poses(&poses, &q, self.env);
        if !r.obstacle_collisions.is_empty() {
            return 0.0;
        }
        r.clearance.map_or(f64::INFINITY, |k| k.distance)
    }

    fn ga(
        &self,
        ga: &GaParams,
        vs: Option<&VsParams>,
        rng: &mut ChaCha8Rng,
        term: &Termination,
    ) -> Result<Replanned, String> {
        let limb = &self.model.limbs[self.limb];
        let task = ReachTask {
            limb: self.limb,
            target: self.face(&self.goal),
            tolerance: GA_TOLERANCE,
            balance_margin: 0.0,
            planes: self.env.planes().to_vec(),
            support: None,
        };
        let mut q = self.joints(&self.start);
        let mut path = vec![self.start];
        let mut generations = Vec::new();
        let mut distance = (self.face(&self.start) - task.target).norm();
        // Every place the shared prediction counts a moving obstacle at.
        let places = self.env.places();
        for phase in 0..ga.max_phases {
            if distance <= GA_TOLERANCE {
                break;
            }
            if term.should_stop() {
                return Err("the planning budget ran out".into());
            }
            let pp = plan_phase_with(
                self.model, &task, ga, vs, &places, false, &self.base, &q, phase, rng, term,
            );
            generations.extend(pp.generations);
            let Some(end) = pp.path.last().copied() else {
                return Err(format!("phase {phase}: no valid individual"));
            };
            path.extend(pp.path);
            for (&j, v) in limb.worm.iter().zip(end) {
                q[j] = v;
            }
            distance = pp.distance;
        }
        if distance > GA_TOLERANCE {
            return Err(format!(
                "after {} phases the cup is {:.1} mm from the approach point",
                ga.max_phases,
                distance * 1e3
            ));
        }
        path.push(self.goal);
        let length = path_length(&path);
        Ok(Replanned {
            path,
            length,
            generations,
        })
    }
}

/// Waypoints inserted along each edge so that no joint moves more than `step` (rad)
/// between two of them.
pub fn densify(path: &[Q], step: f64) -> Vec<Q> {
    let mut out = Vec::with_capacity(path.len());
    for w in path.windows(2) {
        let d = (0..3)
            .map(|k| (w[1][k] - w[0][k]).abs())
            .fold(0.0, f64::max);
        let n = (d / step).ceil().max(1.0) as usize;
        for i in 0..n {
            let u = i as f64 / n as f64;
            out.push(std::array::from_fn(|k| w[0][k] + (w[1][k] - w[0][k]) * u));
        }
    }
    if let Some(l) = path.last() {
        out.push(*l);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn densify_keeps_the_corners_and_bounds_the_step() {
        let path = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.5, -0.5]];
        let d = densify(&path, 0.1);
        assert_eq!(d.first(), Some(&path[0]));
        assert_eq!(d.last(), Some(&path[2]));
        assert!(d.contains(&path[1]));
        for w in d.windows(2) {
            let step = (0..3)
                .map(|k| (w[1][k] - w[0][k]).abs())
                .fold(0.0, f64::max);
            assert!(step <= 0.1 + 1e-12 && step > 0.0, "step {step}");
        }
        assert_eq!(d.len(), 10 + 5 + 1);
    }
}
