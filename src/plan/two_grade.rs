//! Method B (SPEC §5.3–5.4, paper eqs. 10–16, Steps 1–6, Figs. 9–16): the two-grade
//! search. The first grade is a genetic algorithm over the objective configuration (the
//! body pose and the moving limb's joints; the stance legs' joints come from stance IK, so
//! the holding cups never move), with fitness C_max − Σ w_i f_i (eq. 12). A clamped cubic
//! spline then carries the limb from where it stands to the objective through the phases
//! a real climb needs. The second grade, virtual compliance ([`super::compliance`]),
//! bends the limb away from an obstacle that appears on the way and hands back to the
//! first grade once the limb is clear: the paper's three phases (Fig. 15).
//!
//! Interpretations of the paper (README, "Method B"), each a parameter in
//! [`TwoGradeParams`]:
//! - Genes are real-coded in [0, 1] (the body's offset from its pose at the start of the
//!   move within ±`body_range`, ±`body_z_range`, ±`body_angle_deg`; each moving joint
//!   within its limits). Mutation moves a gene by a normal step of `mutation_sigma`.
//! - Steps 1–6: an inner run starts from a random POPU, drops the individuals that touch or
//!   pierce an obstacle (Step 2: fitness 0, so reproduction never picks them), breeds
//!   (Step 3) with the elitist model (Step 4) and stops when its elite meets the precision
//!   requirement or after `inner_generations` (50) generations; its elite goes into NEW
//!   POPU. Inner runs repeat until NEW POPU holds `new_popu` individuals or the generation
//!   budget is spent; then NEW POPU, filled up to the population by reproduction,
//!   crossover and mutation of its members (Step 5), seeds the final GA, which runs until
//!   generation `generations` (100) overall; its elite is the objective (Step 6).
//! - f1 ∈ {0, 1}: invalid (stance IK fails, a joint limit, a link inside a surface or an
//!   obstacle, self-collision, a stance ankle bent past `ankle_max_deg`, the knee less than
//!   `min_knee_deg` from straight with the cup on the target); f2: the collision
//!   amount, how far the body and the moving limb come inside `clearance` of a known
//!   obstacle or a steel surface (m); f3: the distance from the cup face to the objective
//!   point (m) plus `w_tilt` × the angle between the cup's axis and the wall normal (rad).
//! - Ours (SPEC §2, balance): f4, by how much the peel moment each of the two holding cups
//!   carries while the limb is free (the gravity moment about the line through them, shared
//!   by two) exceeds `peel_budget` (N·m), at the objective and with the cup just lifted.
//! - The best individual is "snapped" onto the wall: leg IK puts the cup face exactly on
//!   the objective point; the spline is then checked at `check_dt` for validity, balance
//!   and clearance; if it fails, the next-fittest individual is tried.

use super::climb_replan::{Avoidance, SwingQuery, GOAL_CLEARANCE};
use super::compliance::{Compliance, ComplianceTick};
use super::spline::CubicSpline;
use super::{
    Command, CupCommand, GenerationStat, Observation, Param, Planner, Problem, Solution, Status,
    Termination,
};
use crate::kin;
use crate::kin::check::{Checker, Environment, KnownObstacle};
use crate::model::{LinkId, RobotModel};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Parameters of the two-grade planner (scenario `[task.two_grade]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TwoGradeParams {
    pub population: usize,
    /// Generations overall (Step 6: the elite after this generation is the objective).
    pub generations: usize,
    /// At most this many generations per inner run (Step 4).
    pub inner_generations: usize,
    /// Size of the NEW POPU array (Steps 4–5).
    pub new_popu: usize,
    /// Generations the final GA runs at least.
    pub final_generations: usize,
    /// First-grade searches (each with fresh random populations) before a move is given
    /// up when no objective yields a valid path.
    pub attempts: usize,
    pub pc: f64,
    pub pm: f64,
    /// Standard deviation of a mutation step, in gene units ([0, 1] spans a gene's range),
    /// and its scale in the final GA (finer steps near the optimum).
    pub mutation_sigma: f64,
    pub final_sigma_scale: f64,
    /// C_max of eq. 12.
    pub c_max: f64,
    /// Weights of eq. 12 (w1 validity, w2 collision amount per m, w3 distance per m) and
    /// ours (balance, per N·m of peel moment over the budget).
    pub w_valid: f64,
    pub w_collision: f64,
    pub w_distance: f64,
    pub w_balance: f64,
    /// m of f3 per rad of cup tilt from the wall normal.
    pub w_tilt: f64,
    /// Precision requirement (Step 4): cup within this of the objective point (m), tilted
    /// at most `precision_tilt_deg`, no collision amount, balanced.
    pub precision: f64,
    pub precision_tilt_deg: f64,
    /// deg: an objective whose cup would meet the wall more tilted than this is not used
    /// (the vacuum grips within the sidecar's attach tilt; the cup also droops on its
    /// sprung ankle).
    pub max_tilt_deg: f64,
    /// m, deg: the body's search range about its pose at the start of the move.
    pub body_range: f64,
    pub body_z_range: f64,
    pub body_angle_deg: f64,
    /// deg a stance ankle may bend (its joints stop at 30°).
    pub ankle_max_deg: f64,
    /// deg: with the cup on the target the knee must be bent at least this much; a leg
    /// near straight cannot press the cup on (seen in `climb_wall_two_cups`: a cup that met
    /// the wall 5.7° tilted with the knee 1.3° from straight and never gripped). 0 = off
    /// (the default: 10 made `climb_wall` seed 4 meet the wall tilted 5.1°).
    pub min_knee_deg: f64,
    /// m the body and the moving limb keep from surfaces and known obstacles (f2).
    pub clearance: f64,
    /// N·m of peel moment each of the two holding cups may carry while a limb is free.
    pub peel_budget: f64,
    /// m/s².
    pub gravity: f64,
    /// m: the cup rises this far off the floor before it moves, and starts its approach
    /// this far out from the wall.
    pub lift: f64,
    pub approach: f64,
    /// m short of the wall plane the approach ends (the vacuum catches a cup within the
    /// sidecar's attach distance; pressing a stiff worm-driven limb into steel would load
    /// the holding cups).
    pub standoff: f64,
    /// rad/s: mean joint speed along the spline (the worms do 1 rad/s; fast limb motion
    /// peels the two holding cups).
    pub exec_speed: f64,
    /// m/s: mean body speed of a weight shift.
    pub body_speed: f64,
    /// s: the spline is checked at this interval.
    pub check_dt: f64,
    /// s after arming before the cup creeps toward the surface at `creep_speed` (m/s), at
    /// most `max_press` (m) past the plane, until the vacuum catches it.
    pub creep_after: f64,
    pub creep_speed: f64,
    pub max_press: f64,
    /// s a cup may take to grip once armed; s the robot holds after a grip.
    pub attach_timeout: f64,
    pub settle: f64,
    /// Second grade: it switches on when the remaining path comes within
    /// `threat_clearance` (m) of a perceived obstacle; the path slows to a stop as the limb
    /// nears `stop_clearance`; it hands back once the limb is `resume_clearance` clear and
    /// the rest of the way is clear by `threat_clearance`.
    pub compliance: bool,
    pub threat_clearance: f64,
    pub stop_clearance: f64,
    pub resume_clearance: f64,
    /// s the second grade may stay on before the move fails.
    pub compliance_timeout: f64,
    /// m: the hand-back needs the phase-3 spline this clear of the obstacle.
    pub resume_path_clearance: f64,
    /// Knots of the phase-3 spline between the hand-back and the approach.
    pub resume_knots: usize,
}

impl Default for TwoGradeParams {
    fn default() -> Self {
        TwoGradeParams {
            population: 50,
            generations: 100,
            inner_generations: 50,
            new_popu: 4,
            final_generations: 10,
            attempts: 3,
            pc: 0.8,
            pm: 0.15,
            mutation_sigma: 0.08,
            final_sigma_scale: 0.25,
            c_max: 10.0,
            w_valid: 5.0,
            w_collision: 50.0,
            w_distance: 20.0,
            w_balance: 2.0,
            w_tilt: 0.3,
            precision: 0.01,
            precision_tilt_deg: 2.0,
            max_tilt_deg: 3.0,
            body_range: 0.09,
            body_z_range: 0.03,
            body_angle_deg: 8.0,
            ankle_max_deg: 25.0,
            min_knee_deg: 0.0,
            clearance: 0.02,
            peel_budget: 1.2,
            gravity: 9.81,
            lift: 0.03,
            approach: 0.03,
            standoff: 0.002,
            exec_speed: 0.15,
            body_speed: 0.015,
            check_dt: 0.05,
            creep_after: 0.4,
            creep_speed: 0.002,
            max_press: 0.001,
            attach_timeout: 3.0,
            settle: 0.5,
            compliance: true,
            threat_clearance: 0.03,
            stop_clearance: 0.008,
            resume_clearance: 0.025,
            compliance_timeout: 20.0,
            resume_knots: 6,
            resume_path_clearance: 0.005,
        }
    }
}

/// One move of a climb: put `limb`'s cup on `target` (a point of a steel surface, world).
#[derive(Debug, Clone, PartialEq)]
pub struct ClimbMove {
    pub limb: usize,
    pub target: Vector3<f64>,
}

/// What one move's first grade works with.
pub struct MoveProblem<'a> {
    pub model: &'a RobotModel,
    pub checker: &'a Checker<'a>,
    pub env: &'a Environment,
    /// Body pose at the start of the move and the joint angles (model order).
    pub base: Isometry3<f64>,
    pub q: Vec<f64>,
    pub limb: usize,
    pub target: Vector3<f64>,
    /// Outward normal of the surface the target is on.
    pub normal: Vector3<f64>,
    /// The holding cups other than the moving one.
    pub stance: Vec<StanceCup>,
    /// Where the moving cup's ankle starts (world) and the normal it lifts along.
    pub start_ankle: Vector3<f64>,
    pub start_normal: Vector3<f64>,
    /// The moving cup's world rotation while it still holds.
    pub start_rotation: UnitQuaternion<f64>,
    /// Up (opposite of gravity).
    pub up: Vector3<f64>,
}

/// A cup that holds while another limb moves.
#[derive(Debug, Clone, PartialEq)]
pub struct StanceCup {
    pub limb: usize,
    /// Ankle centre and face centre where it holds (world, m).
    pub ankle: Vector3<f64>,
    pub face: Vector3<f64>,
    /// Outward normal of its surface.
    pub normal: Vector3<f64>,
    /// The cup's world rotation (fixed while it holds).
    pub rotation: UnitQuaternion<f64>,
}

/// An evaluated objective configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    pub base: Isometry3<f64>,
    /// Every joint (model order): stance legs from stance IK, the moving limb's from the
    /// genes, ankles 0.
    pub q: Vec<f64>,
    pub valid: bool,
    /// f2 (m), f3 (m, without tilt), tilt (rad), f4 (N·m).
    pub collision: f64,
    pub distance: f64,
    pub tilt: f64,
    pub balance: f64,
    pub fitness: f64,
    /// What made it invalid.
    pub reason: Option<String>,
}

impl Objective {
    pub fn precise(&self, p: &TwoGradeParams) -> bool {
        self.valid
            && self.collision <= 0.0
            && self.balance <= 0.0
            && self.distance <= p.precision
            && self.tilt <= p.precision_tilt_deg.to_radians()
    }
}

/// Stance IK (worm joints) and the ankle angles that keep `cups` where they hold with the
/// body at `base`, in place in `q`; the largest ankle angle (rad). Err names the leg.
pub fn hold(
    model: &RobotModel,
    base: &Isometry3<f64>,
    cups: &[StanceCup],
    q: &mut [f64],
) -> Result<f64, String> {
    for c in cups {
        let limb = &model.limbs[c.limb];
        let w = limb.worm;
        let r = [q[w[0]], q[w[1]], q[w[2]]];
        let s = kin::stance_ik(model, c.limb, base, &c.ankle, &r)
            .map_err(|e| format!("stance leg {} cannot hold: {e:?}", limb.name))?;
        for (&j, v) in w.iter().zip(s) {
            q[j] = v;
        }
        for &j in &limb.ankle {
            q[j] = 0.0;
        }
    }
    let poses = kin::forward(model, base, q);
    let mut bend = 0.0f64;
    for c in cups {
        let a = kin::ankle_angles(model, c.limb, &poses, &c.rotation);
        for (&j, v) in model.limbs[c.limb].ankle.iter().zip(a) {
            q[j] = v;
            bend = bend.max(v.abs());
        }
    }
    Ok(bend)
}

/// The body and moving limb links whose surface clearance f2 counts (the cup touches by
/// design).
fn clearance_links(model: &RobotModel, limb: usize) -> Vec<LinkId> {
    let cup = model.limbs[limb].cup_link;
    (0..model.links.len())
        .filter(|&l| {
            l != cup
                && !model.links[l].collision.is_empty()
                && model.links[l]
                    .parent_joint
                    .is_none_or(|j| model.joints[j].limb == limb)
        })
        .collect()
}

/// The peel moment each of two holding cups carries (N·m): the gravity moment about the
/// line through their faces, shared by two. Zero unless exactly two cups hold.
pub fn two_cup_peel(
    model: &RobotModel,
    poses: &[Isometry3<f64>],
    faces: &[Vector3<f64>],
    up: &Vector3<f64>,
    gravity: f64,
) -> f64 {
    let [p1, p2] = faces else {
        return 0.0;
    };
    let Some(line) = (p2 - p1).try_normalize(1e-9) else {
        return 0.0;
    };
    let com = kin::center_of_mass(model, poses);
    let weight = -up * model.total_mass() * gravity;
    ((com - p1).cross(&weight)).dot(&line).abs() / 2.0
}

impl<'a> MoveProblem<'a> {
    /// The first move of a climb from a standing pose with every cup holding where it
    /// stands (`base`, `q`: the body pose and joints; the target's surface normal given).
    #[allow(clippy::too_many_arguments)]
    pub fn standing(
        model: &'a RobotModel,
        checker: &'a Checker<'a>,
        env: &'a Environment,
        base: Isometry3<f64>,
        q: Vec<f64>,
        limb: usize,
        target: Vector3<f64>,
        normal: Vector3<f64>,
    ) -> MoveProblem<'a> {
        let up = Vector3::z();
        let poses = kin::forward(model, &base, &q);
        let cup = |l: usize| {
            let face = kin::cup_face(model, &poses, model.limbs[l].cup_link).0;
            StanceCup {
                limb: l,
                ankle: kin::ankle_over_face(model, &face, &up),
                face,
                normal: up,
                rotation: poses[model.limbs[l].cup_link].rotation,
            }
        };
        let mover = cup(limb);
        MoveProblem {
            model,
            checker,
            env,
            base,
            stance: (0..model.limbs.len())
                .filter(|&l| l != limb)
                .map(cup)
                .collect(),
            q,
            limb,
            target,
            normal,
            start_ankle: mover.ankle,
            start_normal: up,
            start_rotation: mover.rotation,
            up,
        }
    }
}

impl MoveProblem<'_> {
    /// Decodes genes (9 values in [0, 1]) into a body pose and joint vector.
    pub fn decode(&self, p: &TwoGradeParams, g: &[f64]) -> (Isometry3<f64>, Vec<f64>) {
        let s = |x: f64| 2.0 * x - 1.0;
        let a = p.body_angle_deg.to_radians();
        let t = self.base.translation.vector
            + Vector3::new(
                s(g[0]) * p.body_range,
                s(g[1]) * p.body_range,
                s(g[2]) * p.body_z_range,
            );
        let r = self.base.rotation
            * UnitQuaternion::from_euler_angles(s(g[3]) * a, s(g[4]) * a, s(g[5]) * a);
        let mut q = self.q.clone();
        let limb = &self.model.limbs[self.limb];
        for k in 0..3 {
            let jt = &self.model.joints[limb.worm[k]];
            q[limb.worm[k]] = jt.lower + g[6 + k].clamp(0.0, 1.0) * (jt.upper - jt.lower);
        }
        for &j in &limb.ankle {
            q[j] = 0.0;
        }
        (Isometry3::from_parts(Translation3::from(t), r), q)
    }

    /// Genes of a configuration (the inverse of `decode`, for the moving joints only; the
    /// body genes at the middle of their ranges).
    pub fn encode_joints(&self, q: &[f64]) -> [f64; 3] {
        let limb = &self.model.limbs[self.limb];
        std::array::from_fn(|k| {
            let jt = &self.model.joints[limb.worm[k]];
            ((q[limb.worm[k]] - jt.lower) / (jt.upper - jt.lower)).clamp(0.0, 1.0)
        })
    }

    /// Stance IK for every holding leg at `base`, in place; Err names the leg.
    fn stance(&self, base: &Isometry3<f64>, q: &mut [f64]) -> Result<(), String> {
        hold(self.model, base, &self.stance, q).map(|_| ())
    }

    /// The moving cup as it holds at the start of the move.
    fn mover(&self) -> StanceCup {
        StanceCup {
            limb: self.limb,
            ankle: self.start_ankle,
            face: self.start_ankle - self.start_normal * self.model.cup_geom.face_offset,
            normal: self.start_normal,
            rotation: self.start_rotation,
        }
    }

    /// How far the stance ankles bend (rad, the largest of any ankle joint; stance IK has
    /// set them in `q`) and the peel moment (N·m) with the moving cup free, for link
    /// `poses`.
    fn stance_state(&self, poses: &[Isometry3<f64>], q: &[f64], p: &TwoGradeParams) -> (f64, f64) {
        let bend = self
            .stance
            .iter()
            .flat_map(|c| self.model.limbs[c.limb].ankle)
            .map(|j| q[j].abs())
            .fold(0.0, f64::max);
        let faces: Vec<Vector3<f64>> = self.stance.iter().map(|s| s.face).collect();
        (
            bend,
            two_cup_peel(self.model, poses, &faces, &self.up, p.gravity),
        )
    }

    /// eq. 12 (+ our balance term) for a body pose and joint vector.
    pub fn evaluate(&self, p: &TwoGradeParams, base: &Isometry3<f64>, q0: &[f64]) -> Objective {
        let mut q = q0.to_vec();
        let mut o = Objective {
            base: *base,
            q: Vec::new(),
            valid: true,
            collision: 0.0,
            distance: f64::INFINITY,
            tilt: std::f64::consts::PI,
            balance: 0.0,
            fitness: 0.0,
            reason: None,
        };
        if let Err(e) = self.stance(base, &mut q) {
            o.valid = false;
            o.reason = Some(e);
            o.q = q;
            o.fitness = self.fitness(p, &o);
            return o;
        }
        let limb = &self.model.limbs[self.limb];
        let poses = kin::forward(self.model, base, &q);
        let (face, axis) = kin::cup_face(self.model, &poses, limb.cup_link);
        o.distance = (face - self.target).norm();
        o.tilt = axis.dot(&-self.normal).clamp(-1.0, 1.0).acos();
        // The tilt that counts is the one after the snap onto the target (leg IK of the
        // exact wall point from this body pose), since that is where the cup will go.
        let wall_ankle = kin::ankle_over_face(self.model, &self.target, &self.normal);
        let local = base
            .inverse_transform_point(&Point3::from(wall_ankle))
            .coords;
        let w = limb.worm;
        if let Ok(s) = kin::leg_ik(self.model, self.limb, &local, &[q[w[0]], q[w[1]], q[w[2]]]) {
            let mut qs = q.clone();
            for (&j, v) in w.iter().zip(s) {
                qs[j] = v;
            }
            let ps = kin::forward(self.model, base, &qs);
            let axis = kin::cup_face(self.model, &ps, limb.cup_link).1;
            o.tilt = o.tilt.max(axis.dot(&-self.normal).clamp(-1.0, 1.0).acos());
            if -s[2] < p.min_knee_deg.to_radians() {
                o.valid = false;
                o.reason = Some(format!(
                    "the knee is {:.1} deg from straight with the cup on the target (at least {} deg)",
                    -s[2].to_degrees(),
                    p.min_knee_deg
                ));
            }
        }
        let report = self.checker.check_poses(&poses, &q, self.env);
        if !report.valid() {
            o.valid = false;
            o.reason = Some(format!("{report:?}"));
        }
        let (bend, peel) = self.stance_state(&poses, &q, p);
        if bend > p.ankle_max_deg.to_radians() {
            o.valid = false;
            o.reason = Some(format!("a stance ankle bends {:.1} deg", bend.to_degrees()));
        }
        if let Some(c) = report.clearance {
            o.collision += (p.clearance - c.distance).max(0.0);
        }
        let gap =
            self.checker
                .surface_gap(&poses, &clearance_links(self.model, self.limb), self.env);
        o.collision += (p.clearance - gap).max(0.0);
        o.balance = (peel - p.peel_budget).max(0.0);
        // At the end of the weight shift the moving cup still holds where it stood.
        let mut all = self.stance.clone();
        all.push(self.mover());
        let mut qh = q.clone();
        match hold(self.model, base, &all, &mut qh) {
            Ok(b) if b <= p.ankle_max_deg.to_radians() => {}
            Ok(b) => {
                o.valid = false;
                o.reason = Some(format!(
                    "an ankle bends {:.1} deg before the cup lets go",
                    b.to_degrees()
                ));
            }
            Err(e) => {
                o.valid = false;
                o.reason = Some(format!("before the cup lets go: {e}"));
            }
        }
        // The cup just lifted off, with the body already here.
        let lifted = self.start_ankle + self.start_normal * p.lift;
        let local = base.inverse_transform_point(&Point3::from(lifted)).coords;
        let w = limb.worm;
        match kin::leg_ik(self.model, self.limb, &local, &[q[w[0]], q[w[1]], q[w[2]]]) {
            Ok(s) => {
                let mut ql = q.clone();
                for (&j, v) in w.iter().zip(s) {
                    ql[j] = v;
                }
                let lp = kin::forward(self.model, base, &ql);
                let (_, peel_lifted) = self.stance_state(&lp, &ql, p);
                o.balance += (peel_lifted - p.peel_budget).max(0.0);
            }
            Err(e) => {
                o.valid = false;
                o.reason = Some(format!("the lifted cup is out of reach: {e:?}"));
            }
        }
        o.q = q;
        o.fitness = self.fitness(p, &o);
        o
    }

    /// eq. 12: C_max − (w1 f1 + w2 f2 + w3 f3) − w_b f4, floored at 0.
    fn fitness(&self, p: &TwoGradeParams, o: &Objective) -> f64 {
        let f1 = if o.valid { 0.0 } else { 1.0 };
        let f3 = if o.distance.is_finite() {
            o.distance + p.w_tilt * o.tilt
        } else {
            p.c_max
        };
        (p.c_max
            - (p.w_valid * f1 + p.w_collision * o.collision + p.w_distance * f3)
            - p.w_balance * o.balance)
            .max(0.0)
    }

    fn eval_genes(&self, p: &TwoGradeParams, g: &[f64]) -> Objective {
        let (base, q) = self.decode(p, g);
        let mut o = self.evaluate(p, &base, &q);
        // Step 2: an individual that touches or pierces an obstacle is eliminated.
        if !o.valid
            && o.reason
                .as_deref()
                .is_some_and(|r| r.contains("obstacle_collisions: [("))
        {
            o.fitness = 0.0;
        }
        o
    }
}

/// The first grade's result.
#[derive(Debug, Clone)]
pub struct FirstGrade {
    /// Final population, fittest first: (genes, evaluation).
    pub ranked: Vec<(Vec<f64>, Objective)>,
    /// One entry per generation (Fig. 9); `phase` is the inner run (the final GA has the
    /// index after the last inner run).
    pub generations: Vec<GenerationStat>,
    /// Inner runs whose elite met the precision requirement.
    pub precise_runs: usize,
}

/// The first-grade GA (Steps 1–6).
pub fn first_grade(mp: &MoveProblem, p: &TwoGradeParams, rng: &mut ChaCha8Rng) -> FirstGrade {
    let n = p.population.max(2);
    let dims = 9;
    let random =
        |rng: &mut ChaCha8Rng| -> Vec<f64> { (0..dims).map(|_| rng.random::<f64>()).collect() };
    // The start configuration's joints are one gene pattern worth having.
    let start_joints = mp.encode_joints(&mp.q);
    let mut stats = Vec::new();
    let mut used = 0usize;
    let mut new_popu: Vec<(Vec<f64>, Objective)> = Vec::new();
    let mut precise_runs = 0;
    let mut run = 0usize;
    let inner_budget = p.generations.saturating_sub(p.final_generations);
    let evolve = |pop: &mut Vec<(Vec<f64>, Objective)>,
                  rng: &mut ChaCha8Rng,
                  stats: &mut Vec<GenerationStat>,
                  run: usize,
                  generation: usize,
                  sigma: f64| {
        let elite = pop[best(pop)].clone();
        // Reproduction in proportion to fitness above the generation's worst (windowing:
        // with eq. 12's fitness near C_max for every fair individual, plain proportions
        // would barely prefer the best).
        let f_min = pop.iter().map(|x| x.1.fitness).fold(f64::MAX, f64::min);
        let inds: Vec<super::ga::Individual<f64>> = pop
            .iter()
            .map(|(g, o)| super::ga::Individual {
                genes: g.clone(),
                fitness: o.fitness - f_min + 1e-9,
            })
            .collect();
        let mut next = super::ga::reproduce_proportional(&inds, n, rng);
        super::ga::crossover_pool(&mut next, p.pc, rng);
        let mut fresh: Vec<(Vec<f64>, Objective)> = next
            .into_iter()
            .map(|ind| {
                let mut g = ind.genes;
                for x in g.iter_mut() {
                    if rng.random_bool(p.pm) {
                        *x = (*x + sigma * normal(rng)).clamp(0.0, 1.0);
                    }
                }
                let o = mp.eval_genes(p, &g);
                (g, o)
            })
            .collect();
        // Elitist model: the best so far replaces the worst of the new generation.
        let worst = fresh
            .iter()
            .enumerate()
            .min_by(|a, b| a.1 .1.fitness.total_cmp(&b.1 .1.fitness))
            .map(|(i, _)| i)
            .unwrap_or(0);
        fresh[worst] = elite;
        *pop = fresh;
        let f: Vec<f64> = pop.iter().map(|x| x.1.fitness).collect();
        stats.push(GenerationStat {
            phase: run,
            generation,
            best: f.iter().copied().fold(f64::MIN, f64::max),
            mean: f.iter().sum::<f64>() / f.len() as f64,
            worst: f.iter().copied().fold(f64::MAX, f64::min),
            pc: p.pc,
            pm: p.pm,
            rules: Vec::new(),
        });
    };
    while new_popu.len() < p.new_popu.max(1) && used < inner_budget {
        // Step 1: a random POPU (one individual keeps the limb where it is).
        let mut pop: Vec<(Vec<f64>, Objective)> = (0..n)
            .map(|i| {
                let mut g = random(rng);
                if i == 0 {
                    g[..6].iter_mut().for_each(|x| *x = 0.5);
                    g[6..].copy_from_slice(&start_joints);
                }
                let o = mp.eval_genes(p, &g);
                (g, o)
            })
            .collect();
        let mut precise = false;
        for _ in 0..p.inner_generations.max(1) {
            if used >= inner_budget {
                break;
            }
            evolve(&mut pop, rng, &mut stats, run, used, p.mutation_sigma);
            used += 1;
            if pop[best(&pop)].1.precise(p) {
                precise = true;
                break;
            }
        }
        if precise {
            precise_runs += 1;
        }
        new_popu.push(pop[best(&pop)].clone());
        run += 1;
    }
    // Step 5: NEW POPU seeds the final GA, filled up by its own offspring.
    let mut pop = new_popu.clone();
    while pop.len() < n {
        let a = &new_popu[rng.random_range(0..new_popu.len())].0;
        let b = &new_popu[rng.random_range(0..new_popu.len())].0;
        let cut = rng.random_range(1..dims);
        let mut g: Vec<f64> = a[..cut].iter().chain(&b[cut..]).copied().collect();
        for x in g.iter_mut() {
            if rng.random_bool(p.pm) {
                *x = (*x + p.mutation_sigma * normal(rng)).clamp(0.0, 1.0);
            }
        }
        let o = mp.eval_genes(p, &g);
        pop.push((g, o));
    }
    let total = p.generations.max(used + p.final_generations);
    while used < total {
        evolve(
            &mut pop,
            rng,
            &mut stats,
            run,
            used,
            p.mutation_sigma * p.final_sigma_scale,
        );
        used += 1;
    }
    // Step 6: the elite after the last generation (and the rest, fittest first).
    pop.sort_by(|a, b| b.1.fitness.total_cmp(&a.1.fitness));
    FirstGrade {
        ranked: pop,
        generations: stats,
        precise_runs,
    }
}

fn best(pop: &[(Vec<f64>, Objective)]) -> usize {
    let mut b = 0;
    for (i, x) in pop.iter().enumerate() {
        if x.1.fitness > pop[b].1.fitness {
            b = i;
        }
    }
    b
}

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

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
                .map_err(|e| format!("the {what} point is out of reach: {e:?}"))?;
            r = s;
            out.push(s.to_vec());
        }
        Ok((out, 2))
    }

    /// Builds and checks the spline to an objective; Err says why it cannot be used.
    pub fn plan(&self, p: &TwoGradeParams, o: &Objective) -> Result<MovePlan, String> {
        if !o.valid {
            return Err(o.reason.clone().unwrap_or_else(|| "invalid".into()));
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
            let bend =
                hold(self.model, &b, &all, &mut qh).map_err(|e| format!("weight shift: {e}"))?;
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
        let steps = (spline.duration() / p.check_dt).ceil() as usize;
        for i in 0..=steps {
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
            if peel > p.peel_budget * 1.25 {
                return Err(format!(
                    "a holding cup would carry {peel:.2} N·m at t = {t:.2} s"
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

/// What the executor is doing.
#[derive(Debug, Clone)]
enum Stage {
    /// Waiting for the first grade (at the start of each move).
    Plan,
    /// Three-cup weight shift to the objective body pose.
    Shift {
        from: Isometry3<f64>,
        start: f64,
        duration: f64,
    },
    /// Vacuum off, brakes on.
    Release {
        start: f64,
    },
    /// Following the spline (`s` its time), with the second grade on or off.
    Swing {
        s: f64,
    },
    Attach {
        start: f64,
        armed: bool,
    },
    Settle {
        start: f64,
    },
    Done,
}

/// The second grade's state during a swing.
#[derive(Debug, Clone, Default)]
struct Grade2 {
    on: bool,
    /// The obstacles the path ahead was last checked against.
    checked: Vec<String>,
    /// The controller of the moving limb, built when the second grade switches on.
    compliance: Option<Compliance>,
    since: f64,
    /// Accumulated correction of yaw, pitch, knee (rad).
    offset: [f64; 3],
    ticks: usize,
}

/// The two-grade planner behind the [`Planner`] trait.
pub struct TwoGrade {
    moves: Vec<ClimbMove>,
    params: TwoGradeParams,
    /// How the swing reacts to a threatening obstacle: the second grade, or a baseline's
    /// re-plan ([`super::climb_replan`]).
    avoidance: Avoidance,
    rules: Option<super::compliance::RuleBase>,
    rng: ChaCha8Rng,
    index: usize,
    stage: Stage,
    plan: Option<MovePlan>,
    targets: Vec<f64>,
    base_plan: Option<Isometry3<f64>>,
    planes: Vec<(Vector3<f64>, Vector3<f64>)>,
    known: Vec<KnownObstacle>,
    grade2: Grade2,
    /// Obstacles the second grade has taken the limb past (phase 3 done for them).
    handled: Vec<String>,
    /// Per cup: where the plan holds its ankle centre while it grips (world).
    anchors: Vec<Option<Vector3<f64>>>,
    last_time: Option<f64>,
    failed: Option<String>,
    /// Every generation of every move's first grade.
    pub history: Vec<GenerationStat>,
    /// Compliance ticks executed, and the smallest sphere clearance the limb had (m).
    pub compliance_ticks: usize,
    pub objectives: Vec<Objective>,
}

impl TwoGrade {
    /// `rules`: the fuzzy rule base of the second grade (None: compliance off).
    pub fn new(
        moves: Vec<ClimbMove>,
        params: TwoGradeParams,
        rules: Option<super::compliance::RuleBase>,
        seed: u64,
    ) -> TwoGrade {
        TwoGrade {
            moves,
            params,
            avoidance: Avoidance::Compliance,
            rules,
            rng: ChaCha8Rng::seed_from_u64(seed),
            index: 0,
            stage: Stage::Plan,
            plan: None,
            targets: Vec::new(),
            base_plan: None,
            planes: Vec::new(),
            known: Vec::new(),
            grade2: Grade2::default(),
            handled: Vec::new(),
            anchors: Vec::new(),
            last_time: None,
            failed: None,
            history: Vec::new(),
            compliance_ticks: 0,
            objectives: Vec::new(),
        }
    }

    /// The climb of a baseline planner: the first grade's objective and spline, and
    /// `avoidance` instead of the second grade when an obstacle threatens the swing.
    pub fn with_avoidance(
        moves: Vec<ClimbMove>,
        params: TwoGradeParams,
        avoidance: Avoidance,
        seed: u64,
    ) -> TwoGrade {
        TwoGrade {
            avoidance,
            ..TwoGrade::new(moves, params, None, seed)
        }
    }

    fn surface_normal(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.planes
            .iter()
            .min_by(|a, b| ((p - a.1).dot(&a.0).abs()).total_cmp(&(p - b.1).dot(&b.0).abs()))
            .map(|(n, _)| *n)
            .unwrap_or_else(Vector3::z)
    }

    /// Runs the first grade for the current move from the observed state.
    fn plan_move(
        &mut self,
        model: &RobotModel,
        obs: &Observation,
        cmd: &mut Command,
    ) -> Result<(), String> {
        let mv = self.moves[self.index].clone();
        let checker = Checker::new(model);
        let env = Environment::new(self.planes.clone(), self.known.clone());
        let base = self.base_plan.unwrap_or(obs.base);
        let q = if self.targets.is_empty() {
            obs.q.to_vec()
        } else {
            self.targets.clone()
        };
        let measured = kin::forward(model, &obs.base, obs.q);
        let stance = obs
            .cups
            .iter()
            .enumerate()
            .filter(|(l, c)| *l != mv.limb && c.holding())
            .map(|(l, c)| StanceCup {
                limb: l,
                ankle: c.anchor_ankle.unwrap_or(c.ankle),
                face: c.anchor.unwrap_or(c.face),
                normal: c.normal.unwrap_or(obs.up),
                rotation: measured[model.limbs[l].cup_link].rotation,
            })
            .collect();
        let cup = &obs.cups[mv.limb];
        let mp = MoveProblem {
            model,
            checker: &checker,
            env: &env,
            base,
            q,
            limb: mv.limb,
            target: mv.target,
            normal: self.surface_normal(&mv.target),
            stance,
            start_ankle: cup.anchor_ankle.unwrap_or(cup.ankle),
            start_normal: cup.normal.unwrap_or(obs.up),
            start_rotation: measured[model.limbs[mv.limb].cup_link].rotation,
            up: obs.up,
        };
        let t0 = std::time::Instant::now();
        let mut why = Vec::new();
        let mut chosen = None;
        let mut precise_runs = 0;
        for attempt in 0..self.params.attempts.max(1) {
            let mut fg = first_grade(&mp, &self.params, &mut self.rng);
            for g in fg.generations.iter_mut() {
                g.phase += attempt * 1000;
            }
            precise_runs = fg.precise_runs;
            cmd.progress.extend(fg.generations.iter().cloned());
            self.history.extend(fg.generations);
            for (_, o) in &fg.ranked {
                match mp.plan(&self.params, o) {
                    Ok(plan) => {
                        chosen = Some(plan);
                        break;
                    }
                    Err(e) => why.push(e),
                }
            }
            if chosen.is_some() {
                break;
            }
        }
        cmd.plan_time = Some(t0.elapsed().as_secs_f64());
        let Some(plan) = chosen else {
            return Err(format!(
                "first grade: no objective for cup {} yields a valid path ({})",
                model.limbs[mv.limb].name,
                why.first().cloned().unwrap_or_default()
            ));
        };
        let o = &plan.objective;
        say(cmd, format!(
            "first grade: objective for cup {} found (fitness {:.3}, {:.1} mm, tilt {:.1} deg, {} of {} inner runs precise); spline {:.1} s",
            model.limbs[mv.limb].name,
            o.fitness,
            o.distance * 1e3,
            o.tilt.to_degrees(),
            precise_runs,
            self.params.new_popu,
            plan.spline.duration()
        ));
        cmd.cup_path = Some(plan.cup_path.clone());
        cmd.objective = Some(o.clone());
        self.objectives.push(o.clone());
        let from = base;
        let d = (o.base.translation.vector - from.translation.vector).norm();
        let a = from.rotation.angle_to(&o.base.rotation);
        let duration = (1.5 * d / self.params.body_speed)
            .max(1.5 * a / 0.1)
            .max(1.0);
        say(cmd, format!("shift the body's weight toward the holding cups ({:.1} mm, {:.1} deg, {duration:.1} s)", d * 1e3, a.to_degrees()));
        self.stage = Stage::Shift {
            from,
            start: obs.time,
            duration,
        };
        self.plan = Some(plan);
        Ok(())
    }

    /// The sphere clearance (m) of the moving limb (its contact spheres, the paper's
    /// collision model) for joint angles `q` with the body at `base`, against `obstacles`.
    fn limb_clearance(
        &self,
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
            let c =
                crate::sim::convert::vec_to_glam(&(poses[s.link] * Point3::from(s.center)).coords);
            for o in obstacles {
                let pr =
                    o.shape
                        .project_point(&crate::sim::convert::pose_to_glam(&o.pose), c, true);
                let d = (pr.point - c).length() as f64;
                let gap = if pr.is_inside { -d } else { d } - s.radius;
                best = best.min(gap);
            }
        }
        best
    }

    /// Smallest sphere clearance along `spline` from time `s` to its end (body at the
    /// objective pose).
    fn path_clearance(
        &self,
        model: &RobotModel,
        spline: &CubicSpline,
        s: f64,
        obstacles: &[KnownObstacle],
    ) -> f64 {
        let Some(plan) = &self.plan else {
            return f64::INFINITY;
        };
        let li = self.moves[self.index].limb;
        let limb = &model.limbs[li];
        let mut q = plan.objective.q.clone();
        let dur = spline.duration();
        let n = 24;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let t = s + (dur - s) * i as f64 / n as f64;
            let v = spline.at(t);
            for k in 0..3 {
                q[limb.worm[k]] = v[k];
            }
            best = best.min(self.limb_clearance(model, &plan.objective.base, &q, li, obstacles));
        }
        best
    }
}

impl Planner for TwoGrade {
    fn name(&self) -> &str {
        self.avoidance.planner_name()
    }

    fn params(&self) -> Vec<Param> {
        let p = self.params;
        vec![
            Param {
                name: "population",
                value: p.population as f64,
                min: 2.0,
                max: 10_000.0,
                doc: "individuals per generation",
            },
            Param {
                name: "generations",
                value: p.generations as f64,
                min: 1.0,
                max: 100_000.0,
                doc: "generations overall (Step 6)",
            },
            Param {
                name: "inner_generations",
                value: p.inner_generations as f64,
                min: 1.0,
                max: 10_000.0,
                doc: "at most this many per inner run (Step 4)",
            },
            Param {
                name: "new_popu",
                value: p.new_popu as f64,
                min: 1.0,
                max: 10_000.0,
                doc: "size of NEW POPU (Steps 4-5)",
            },
            Param {
                name: "compliance",
                value: if p.compliance { 1.0 } else { 0.0 },
                min: 0.0,
                max: 1.0,
                doc: "second grade on (1) or off (0)",
            },
            Param {
                name: "threat_clearance",
                value: p.threat_clearance,
                min: 0.0,
                max: 1.0,
                doc: "m: the second grade switches on below this",
            },
        ]
    }

    fn set_param(&mut self, name: &str, value: f64) -> Result<(), String> {
        match name {
            "compliance" => self.params.compliance = value != 0.0,
            "threat_clearance" => self.params.threat_clearance = value,
            _ => {
                return Err(format!(
                    "planner 'two_grade' has no settable parameter '{name}'"
                ))
            }
        }
        Ok(())
    }

    /// At the start: checks every move's target lies on a steel surface within the limb's
    /// reach, and runs the first grade of the first move in `tick`. On a newly perceived
    /// obstacle: records it; the executor decides at the next tick whether it threatens the
    /// path (second grade).
    fn solve(&mut self, problem: &Problem, _termination: &Termination) -> Solution {
        self.planes = problem.environment.planes().to_vec();
        self.known = problem.environment.obstacles().to_vec();
        let m = problem.model;
        for mv in &self.moves {
            let on = self
                .planes
                .iter()
                .any(|(n, pt)| (mv.target - pt).dot(n).abs() < 1e-3);
            if !on {
                return Solution {
                    status: Status::Infeasible,
                    detail: format!(
                        "target {:?} of cup {} is not on a steel surface",
                        mv.target.as_slice(),
                        m.limbs[mv.limb].name
                    ),
                };
            }
            let g = m.limbs[mv.limb].geom;
            let hip = problem.start.base * g.hip;
            let reach =
                g.coxa + g.thigh + g.shank + m.cup_geom.face_offset + self.params.body_range * 2.0;
            let d = (mv.target - hip.translation.vector).norm();
            if d > reach {
                return Solution {
                    status: Status::Infeasible,
                    detail: format!(
                        "target {d:.3} m from the hip of limb {}, it reaches {reach:.3} m",
                        m.limbs[mv.limb].name
                    ),
                };
            }
        }
        Solution {
            status: Status::Exact,
            detail: format!(
                "{} move(s); the first grade runs at the start of each",
                self.moves.len()
            ),
        }
    }

    fn tick(&mut self, model: &RobotModel, obs: &Observation) -> Command {
        let mut cmd = Command::default();
        if self.targets.is_empty() {
            self.targets = obs.q.to_vec();
            self.base_plan = Some(obs.base);
        }
        let p = self.params;
        let mut planned_base = self.base_plan.unwrap_or(obs.base);
        if self.failed.is_none() {
            if let Err(e) = self.advance(model, obs, &mut cmd, &mut planned_base) {
                self.failed = Some(e);
            }
        }
        // Stance legs from stance IK of the planned body pose, every tick. A cup's ankle is
        // held where the plan had it when it gripped (FK of the commanded joints from the
        // planned body): the measured point differs by the servos' sag under load, and
        // solving for it would make the limb jump by that much against a rigid hold.
        if self.anchors.is_empty() {
            self.anchors = vec![None; model.limbs.len()];
        }
        for (li, limb) in model.limbs.iter().enumerate() {
            let c = &obs.cups[li];
            if !c.holding() {
                self.anchors[li] = None;
                continue;
            }
            if self.anchors[li].is_none() {
                let mut q = self.targets.clone();
                for &j in &limb.ankle {
                    q[j] = obs.q[j];
                }
                let poses = kin::forward(model, &planned_base, &q);
                self.anchors[li] = Some(poses[limb.cup_link].translation.vector);
            }
            if let Some(anchor) = self.anchors[li] {
                let w = limb.worm;
                let r = [self.targets[w[0]], self.targets[w[1]], self.targets[w[2]]];
                match kin::stance_ik(model, li, &planned_base, &anchor, &r) {
                    Ok(s) => {
                        for (&j, v) in w.iter().zip(s) {
                            self.targets[j] = v;
                        }
                    }
                    Err(e) => {
                        if self.failed.is_none() {
                            self.failed = Some(format!(
                                "leg {} cannot hold the planned body pose: {e:?}",
                                limb.name
                            ));
                        }
                    }
                }
            }
        }
        let _ = p;
        self.base_plan = Some(planned_base);
        cmd.planned_base = Some(planned_base);
        cmd.worm_targets = self.targets.clone();
        cmd.done = matches!(self.stage, Stage::Done);
        cmd.failed = self.failed.clone();
        cmd
    }
}

impl TwoGrade {
    fn advance(
        &mut self,
        model: &RobotModel,
        obs: &Observation,
        cmd: &mut Command,
        planned_base: &mut Isometry3<f64>,
    ) -> Result<(), String> {
        let p = self.params;
        let dt_tick = obs.time - self.last_time.unwrap_or(obs.time);
        self.last_time = Some(obs.time);
        loop {
            match self.stage.clone() {
                Stage::Plan => {
                    if self.index >= self.moves.len() {
                        self.stage = Stage::Done;
                        say(cmd, "climb complete".into());
                        return Ok(());
                    }
                    self.plan_move(model, obs, cmd)?;
                    return Ok(());
                }
                Stage::Shift {
                    from,
                    start,
                    duration,
                } => {
                    let to = self
                        .plan
                        .as_ref()
                        .map(|pl| pl.objective.base)
                        .unwrap_or(from);
                    let u = ((obs.time - start) / duration).clamp(0.0, 1.0);
                    let s = 3.0 * u * u - 2.0 * u * u * u;
                    *planned_base = Isometry3::from_parts(
                        Translation3::from(from.translation.vector.lerp(&to.translation.vector, s)),
                        from.rotation.slerp(&to.rotation, s),
                    );
                    if u >= 1.0 {
                        let l = self.moves[self.index].limb;
                        cmd.cups.push(CupCommand::Release(l));
                        say(cmd, format!("release cup {}", model.limbs[l].name));
                        self.stage = Stage::Release { start: obs.time };
                    }
                    return Ok(());
                }
                Stage::Release { start } => {
                    if obs.time - start >= 0.3 {
                        self.stage = Stage::Swing { s: 0.0 };
                        self.grade2 = Grade2::default();
                        say(
                            cmd,
                            format!(
                                "phase 1 (first grade): cup {} follows the spline",
                                model.limbs[self.moves[self.index].limb].name
                            ),
                        );
                        continue;
                    }
                    return Ok(());
                }
                Stage::Swing { s } => {
                    return self.swing(model, obs, cmd, s, dt_tick);
                }
                Stage::Attach { start, armed } => {
                    let l = self.moves[self.index].limb;
                    if !armed {
                        cmd.cups.push(CupCommand::Arm(l));
                        say(
                            cmd,
                            format!("attach cup {} (vacuum on)", model.limbs[l].name),
                        );
                        self.stage = Stage::Attach { start, armed: true };
                    }
                    // Not caught yet: creep the cup toward the surface along its normal.
                    let waited = obs.time - start - p.creep_after;
                    if waited > 0.0 && !obs.cups[l].holding() {
                        if let Some(plan) = &self.plan {
                            let off = (p.standoff - p.creep_speed * waited).max(-p.max_press);
                            let pt = plan.wall_ankle + plan.normal * off;
                            let local = planned_base
                                .inverse_transform_point(&Point3::from(pt))
                                .coords;
                            let w = model.limbs[l].worm;
                            let r = [self.targets[w[0]], self.targets[w[1]], self.targets[w[2]]];
                            if let Ok(sol) = kin::leg_ik(model, l, &local, &r) {
                                for (&j, v) in w.iter().zip(sol) {
                                    self.targets[j] = v;
                                }
                            }
                        }
                    }
                    if obs.cups[l].holding() {
                        self.stage = Stage::Settle { start: obs.time };
                        say(
                            cmd,
                            format!(
                                "cup {} holds: the weight shifts onto it",
                                model.limbs[l].name
                            ),
                        );
                    } else if obs.time - start > p.attach_timeout {
                        return Err(format!(
                            "cup {} did not grip within {} s ({})",
                            model.limbs[l].name,
                            p.attach_timeout,
                            obs.cups[l].waiting.as_deref().unwrap_or("vacuum building")
                        ));
                    }
                    return Ok(());
                }
                Stage::Settle { start } => {
                    if obs.time - start >= p.settle {
                        self.index += 1;
                        self.stage = Stage::Plan;
                        continue;
                    }
                    return Ok(());
                }
                Stage::Done => return Ok(()),
            }
        }
    }

    fn swing(
        &mut self,
        model: &RobotModel,
        obs: &Observation,
        cmd: &mut Command,
        s: f64,
        dt: f64,
    ) -> Result<(), String> {
        let p = self.params;
        let li = self.moves[self.index].limb;
        let Some(plan) = self.plan.clone() else {
            return Err("no plan".into());
        };
        let duration = plan.spline.duration();
        let approach_at =
            plan.spline.times()[plan.approach_knot.min(plan.spline.times().len() - 1)];
        let mut rate = 1.0;
        let active: Vec<KnownObstacle> = self
            .known
            .iter()
            .filter(|o| !self.handled.contains(&o.name))
            .cloned()
            .collect();
        if !active.is_empty() && self.avoidance != Avoidance::Compliance {
            let names: Vec<String> = active.iter().map(|o| o.name.clone()).collect();
            if names != self.grade2.checked {
                self.grade2.checked = names;
                let ahead = self.path_clearance(model, &plan.spline, s, &active);
                // On the approach already, the rest of the path stays as planned.
                if ahead < p.threat_clearance && s < approach_at {
                    return self.replan(model, cmd, ahead, &active);
                }
            }
        }
        if !active.is_empty()
            && self.avoidance == Avoidance::Compliance
            && p.compliance
            && self.rules.is_some()
        {
            // The rest of the path only shrinks as the spline runs, so whether it is
            // threatened changes only when the set of obstacles does.
            let names: Vec<String> = active.iter().map(|o| o.name.clone()).collect();
            if !self.grade2.on && names != self.grade2.checked {
                self.grade2.checked = names;
                let ahead = self.path_clearance(model, &plan.spline, s, &active);
                if ahead < p.threat_clearance {
                    self.grade2.on = true;
                    self.grade2.since = obs.time;
                    self.grade2.compliance = self
                        .rules
                        .clone()
                        .map(|rules| Compliance::new(model, rules, li));
                    say(cmd, format!(
                        "phase 2 (second grade): virtual compliance on, the path ahead passes {:.1} mm from {}",
                        ahead.max(0.0) * 1e3,
                        active.iter().map(|o| o.name.as_str()).collect::<Vec<_>>().join(", ")
                    ));
                }
            }
            if let Some(comp) = self.grade2.compliance.as_ref().filter(|_| self.grade2.on) {
                let here = self.limb_clearance(model, &obs.base, obs.q, li, &active);
                let poses = kin::forward(model, &obs.base, obs.q);
                let tick: ComplianceTick = comp.tick(model, &poses, &active);
                for k in 0..3 {
                    self.grade2.offset[k] += tick.dq[k];
                }
                self.grade2.ticks += 1;
                self.compliance_ticks += 1;
                rate = ((here - p.stop_clearance) / (p.threat_clearance - p.stop_clearance))
                    .clamp(0.0, 1.0);
                // Never approach the wall bent: wait at the approach knot.
                if s >= approach_at {
                    rate = 0.0;
                }
                cmd.compliance = Some(tick);
                if here >= p.resume_clearance && self.grade2.ticks % 5 == 0 {
                    // Phase 3: the first grade takes over with a spline from where the limb
                    // is commanded through the knots still ahead, the compliance's bend
                    // fading out by the approach knot, or by a later one on the wall
                    // normal (20, then 10 mm out) when the obstacle sits by the first;
                    // only if that spline is clear.
                    let times = plan.spline.times();
                    let mut found = None;
                    let last = times.len().saturating_sub(1);
                    for (until, &at) in times.iter().enumerate().take(last).skip(plan.approach_knot)
                    {
                        let spline = self.resume_spline(&plan, s, at);
                        let clear = self.path_clearance(model, &spline, 0.0, &active);
                        if std::env::var("TG_DEBUG").is_ok() {
                            eprintln!("t {:.2} s {s:.2}/{approach_at:.2} until {until} here {here:.3} clear {clear:.3} offset {:?} T {:?}", obs.time, self.grade2.offset, cmd.compliance.as_ref().map(|c| c.torque));
                        }
                        // A later knot skips part of the approach: it must leave the
                        // baselines' goal clearance, not just the hand-back's.
                        let need = if until == plan.approach_knot {
                            p.resume_path_clearance
                        } else {
                            p.resume_path_clearance.max(GOAL_CLEARANCE)
                        };
                        if clear >= need {
                            found = Some((spline, clear, at));
                            break;
                        }
                    }
                    if let Some((spline, clear, at)) = found {
                        let mut np = plan.clone();
                        let after = times.iter().filter(|&&t| t > at.max(s) + 1e-9).count();
                        np.approach_knot = spline.times().len() - 1 - after;
                        np.spline = spline;
                        self.plan = Some(np);
                        self.grade2 = Grade2::default();
                        self.handled.extend(active.iter().map(|o| o.name.clone()));
                        say(cmd, format!(
                            "phase 3 (first grade): clear of the obstacle ({:.1} mm now, {:.1} mm along the rest), the spline resumes to the objective",
                            here * 1e3,
                            clear * 1e3
                        ));
                        self.stage = Stage::Swing { s: 0.0 };
                        return self.set_swing_targets(model, 0.0);
                    }
                }
                if obs.time - self.grade2.since > p.compliance_timeout {
                    return Err(format!(
                        "second grade: no clear way on after {} s ({:.1} mm from the obstacle)",
                        p.compliance_timeout,
                        here * 1e3
                    ));
                }
            }
        }
        let s_next = (s + dt * rate).min(duration);
        self.stage = Stage::Swing { s: s_next };
        self.set_swing_targets(model, s_next)?;
        if s_next >= duration {
            self.stage = Stage::Attach {
                start: obs.time,
                armed: false,
            };
        }
        Ok(())
    }

    /// A baseline's answer to a threatening obstacle: the rest of the swing re-planned
    /// from where the limb is commanded to the first approach knot that is clear of the
    /// obstacle, then the approach knots after it as planned; the obstacles it was
    /// planned around count as handled.
    fn replan(
        &mut self,
        model: &RobotModel,
        cmd: &mut Command,
        ahead: f64,
        active: &[KnownObstacle],
    ) -> Result<(), String> {
        let p = self.params;
        let li = self.moves[self.index].limb;
        let plan = self.plan.clone().ok_or("no plan")?;
        let limb = &model.limbs[li];
        let start: [f64; 3] = limb.worm.map(|j| self.targets[j]);
        let checker = Checker::new(model);
        let env = Environment::new(self.planes.clone(), self.known.clone());
        let mut q = plan.objective.q.clone();
        for (j, v) in q.iter_mut().enumerate() {
            if model.joints[j].limb != li {
                *v = self.targets[j];
            }
        }
        let clearance = match self.avoidance {
            Avoidance::Rrt(r) => r.clearance,
            _ => 0.0,
        };
        let mut query = SwingQuery {
            model,
            checker: &checker,
            env: &env,
            base: plan.objective.base,
            q,
            limb: li,
            start,
            goal: start,
            clearance,
            links: clearance_links(model, li),
        };
        let who = self.avoidance.planner_name();
        // The goal: the first approach knot `GOAL_CLEARANCE` clear of every known
        // obstacle (the objective's first one may be where the obstacle appeared), else
        // the clearest of them; the rest of the approach follows as planned.
        let knots_all = plan.spline.knots();
        let candidates = plan.approach_knot
            ..knots_all
                .len()
                .saturating_sub(1)
                .max(plan.approach_knot + 1);
        let as_q = |k: usize| [knots_all[k][0], knots_all[k][1], knots_all[k][2]];
        let clear: Vec<(usize, f64)> = candidates
            .map(|k| (k, query.obstacle_clearance(&as_q(k))))
            .collect();
        let chosen = clear
            .iter()
            .find(|(_, c)| *c >= GOAL_CLEARANCE)
            .or_else(|| clear.iter().max_by(|a, b| a.1.total_cmp(&b.1)))
            .map_or(plan.approach_knot, |(k, _)| *k);
        query.goal = as_q(chosen);
        let t0 = std::time::Instant::now();
        let found = query.plan(&self.avoidance, &mut self.rng);
        cmd.plan_time = Some(t0.elapsed().as_secs_f64());
        let names = active
            .iter()
            .map(|o| o.name.as_str())
            .collect::<Vec<_>>()
            .join(", ");
        let r = found.map_err(|e| {
            format!(
                "{who}: the path ahead passes {:.1} mm from {names} and re-planning failed: {e}",
                ahead.max(0.0) * 1e3
            )
        })?;
        if !r.generations.is_empty() {
            cmd.progress.extend(r.generations.iter().cloned());
        }
        let mut knots: Vec<Vec<f64>> = r.path.iter().map(|c| c.to_vec()).collect();
        let approach_knot = knots.len() - 1;
        knots.extend(plan.spline.knots()[chosen + 1..].iter().cloned());
        let spline = CubicSpline::paced(&knots, p.exec_speed, 0.05);
        let mut qp = plan.objective.q.clone();
        let cup_path = knots
            .iter()
            .map(|k| {
                for (&j, v) in limb.worm.iter().zip(k) {
                    qp[j] = *v;
                }
                kin::cup_face(
                    model,
                    &kin::forward(model, &plan.objective.base, &qp),
                    limb.cup_link,
                )
                .0
            })
            .collect::<Vec<_>>();
        say(cmd, format!(
            "{who}: the path ahead passes {:.1} mm from {names}: re-planned from where the limb is ({} waypoints, {:.2} rad, {:.1} ms, {:.1} s)",
            ahead.max(0.0) * 1e3,
            r.path.len(),
            r.length,
            1e3 * t0.elapsed().as_secs_f64(),
            spline.duration()
        ));
        cmd.cup_path = Some(cup_path.clone());
        self.plan = Some(MovePlan {
            spline,
            approach_knot,
            cup_path,
            ..plan
        });
        self.handled.extend(active.iter().map(|o| o.name.clone()));
        self.grade2 = Grade2::default();
        self.stage = Stage::Swing { s: 0.0 };
        self.set_swing_targets(model, 0.0)
    }

    /// The phase-3 spline: the rest of the planned spline with the compliance's bend added
    /// and fading out smoothly by spline time `until` (an approach knot's; sampled at
    /// `resume_knots` points, then the knots after it unchanged), starting from where the
    /// limb is commanded now.
    fn resume_spline(&self, plan: &MovePlan, s: f64, until: f64) -> CubicSpline {
        let p = self.params;
        let times = plan.spline.times();
        let mut knots = Vec::new();
        let end = until.max(s);
        let n = p.resume_knots.max(1);
        for i in 0..=n {
            let u = i as f64 / n as f64;
            let t = s + (end - s) * u;
            let fade = 1.0 - (3.0 * u * u - 2.0 * u * u * u);
            let v: Vec<f64> = plan
                .spline
                .at(t)
                .iter()
                .zip(&self.grade2.offset)
                .map(|(a, o)| a + o * fade)
                .collect();
            knots.push(v);
            if end - s < 1e-9 {
                break;
            }
        }
        for (i, &t) in times.iter().enumerate() {
            if t > end + 1e-9 {
                knots.push(plan.spline.knots()[i].clone());
            }
        }
        if knots.len() < 2 {
            knots.push(plan.spline.at(plan.spline.duration()));
        }
        CubicSpline::paced(&knots, p.exec_speed, 0.2)
    }

    fn set_swing_targets(&mut self, model: &RobotModel, s: f64) -> Result<(), String> {
        let li = self.moves[self.index].limb;
        let plan = self.plan.as_ref().ok_or("no plan")?;
        let v = plan.spline.at(s);
        for (k, (&j, nominal)) in model.limbs[li].worm.iter().zip(&v).enumerate() {
            let jt = &model.joints[j];
            // The bend never drives a joint past its limit.
            let lim = (nominal + self.grade2.offset[k]).clamp(jt.lower, jt.upper);
            self.grade2.offset[k] = lim - nominal;
            self.targets[j] = lim;
        }
        Ok(())
    }
}

/// Adds a phase label to the tick's command (several may happen in one tick).
fn say(cmd: &mut Command, msg: String) {
    cmd.phase = Some(match cmd.phase.take() {
        Some(prev) => format!("{prev}; {msg}"),
        None => msg,
    });
}
