//! Method B (SPEC §5.3–5.4, paper eqs. 10–16, Steps 1–6, Figs. 9–16): the two-grade
//! search. The first grade ([`first_grade`]) is a genetic algorithm over the objective
//! configuration of a move; a clamped cubic spline ([`motion`]) then carries the limb from
//! where it stands to the objective through the phases a real climb needs, as executor
//! steps (weight shift, release, swing, attach, settle). The second grade, virtual
//! compliance ([`crate::plan::compliance`]), is this planner's per-tick corrector of the
//! swing: it bends the limb away from an obstacle that appears on the way and hands back
//! to the first grade once the limb is clear (the paper's three phases, Fig. 15). The
//! climb baselines share everything but that corrector ([`crate::plan::climb_replan`]).
//!
//! Interpretations of the paper (README, "Method B"), each a parameter in
//! [`TwoGradeParams`]:
//! - Genes are real-coded in [0, 1] (the body's offset from its pose at the start of the
//!   move within ±`body_range`, ±`body_z_range`, ±`body_angle_deg`; each moving joint
//!   within its limits). Mutation moves a gene by a normal step of `mutation_sigma`.
//! - Steps 1–6: an inner run starts from a random POPU, drops the individuals that touch or
//!   pierce an obstacle (Step 2: fitness 0, so reproduction never picks them), breeds
//!   (Step 3) with the elitist model (Step 4) and stops when its elite meets the precision
//!   requirement (within tolerances: `precision`, `precision_tilt_deg`,
//!   `precision_balance`) or after `inner_generations` (50) generations; its elite goes
//!   into NEW POPU. With `fill_new_popu` there are exactly `new_popu` inner runs, so NEW
//!   POPU is always full, and the final GA runs its own `final_generations`; without it
//!   (the default) the inner runs share `generations` − `final_generations` and the final
//!   GA runs on to generation `generations`. NEW POPU, filled up to the population by
//!   reproduction, crossover and mutation of its members (Step 5), seeds the final GA;
//!   its elite is the objective (Step 6).
//! - f1 ∈ {0, 1}: invalid ([`Invalid`]); f2: the collision amount, how far the body and the
//!   moving limb come inside `clearance` of a known obstacle or a steel surface (m); f3: the
//!   distance from the cup face to the objective point (m) plus `w_tilt` × the angle between
//!   the cup's axis and the wall normal (rad).
//! - Ours (SPEC §2, balance): f4, by how much the peel moment each of the two holding cups
//!   carries while the limb is free exceeds `peel_budget` (N·m), at the objective and with
//!   the cup just lifted.
//! - The best individual is "snapped" onto the wall: leg IK puts the cup face exactly on
//!   the objective point; the spline is then checked at `check_dt` for validity, balance
//!   and clearance; if it fails, the next-fittest individual is tried.

pub mod first_grade;
pub mod motion;
mod objective;
pub mod params;
mod stance;
mod swing;
mod threats;
use threats::{positions, Threats};

pub use first_grade::{
    first_grade, first_grade_until, hold, two_cup_peel, FirstGrade, MoveProblem, StanceCup,
};
pub use motion::MovePlan;
pub use objective::{Invalid, Objective};
pub use params::{ClimbMove, TwoGradeParams};

use super::climb_replan::Avoidance;
use super::compliance::{Compliance, RuleBase};
use super::spline::CubicSpline;
use super::step::{Blend, BodyGoal, Creep, LimbPath, Step, SwingPath};
use super::{
    ClimbPhase, Next, Param, PlanEvent, Planner, PlannerKind, Problem, Report, Solution, Status,
    SwingControl, SwingState, Telemetry, Termination,
};
use crate::kin;
use motion::path_clearance;
use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A cubic blend's peak speed over its mean: a weight shift's duration is set so that its
/// peak, not its mean, keeps to `body_speed`.
const CUBIC_PEAK: f64 = 1.5;

/// Where the planner is in the current move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MoveStage {
    /// The first grade of move `index` is still to run.
    Plan,
    /// The move's steps are with the executor.
    Executing,
}

/// The second grade's state during a swing.
#[derive(Debug, Clone, Default)]
struct Grade2 {
    on: bool,
    /// The obstacles (name, position) the path ahead was last checked against.
    checked: Vec<(String, Vector3<f64>)>,
    /// The controller of the moving limb, built when the second grade switches on.
    compliance: Option<Compliance>,
    since: f64,
    ticks: usize,
    /// Phase 1 was announced for this swing.
    announced: bool,
}

/// The two-grade planner behind the [`Planner`] trait.
pub struct TwoGrade {
    moves: Vec<ClimbMove>,
    params: TwoGradeParams,
    /// How the swing reacts to a threatening obstacle: the second grade, or a baseline's
    /// re-plan ([`super::climb_replan`]).
    avoidance: Avoidance,
    rules: Option<RuleBase>,
    rng: ChaCha8Rng,
    index: usize,
    stage: MoveStage,
    plan: Option<MovePlan>,
    grade2: Grade2,
    /// Obstacles the swing has been taken past (phase 3, or a baseline's re-plan).
    handled: Vec<(String, Vector3<f64>)>,
    /// Every generation of every move's first grade.
    pub history: Vec<GenerationStat>,
    /// Compliance ticks executed.
    pub compliance_ticks: usize,
    pub objectives: Vec<Objective>,
    /// Where the moving cup of the current move stood before it let go: the spline's
    /// first two knots (standing, lifted) and the face and normal there.
    home: Option<Home>,
    /// Phase 3 asked to re-plan the goal: the next steps return the cup home.
    retreat: bool,
    /// The cup is on its way back (phase 3's goal re-plan) until the move is planned again:
    /// neither the second grade nor a baseline's re-plan acts on that way.
    homing: bool,
    /// s waited in the three-cup stance for a re-planned move's path to clear.
    waited: f64,
    /// Goal re-plans of the current move so far.
    replans: usize,
}

/// Where a moving cup stood before its move, to return it there.
#[derive(Debug, Clone)]
struct Home {
    knots: [Vec<f64>; 2],
    face: Vector3<f64>,
    ankle: Vector3<f64>,
    normal: Vector3<f64>,
}

use super::GenerationStat;

impl TwoGrade {
    /// `rules`: the fuzzy rule base of the second grade (None: compliance off).
    pub fn new(
        moves: Vec<ClimbMove>,
        params: TwoGradeParams,
        rules: Option<RuleBase>,
        seed: u64,
    ) -> TwoGrade {
        TwoGrade {
            moves,
            params,
            avoidance: Avoidance::Compliance,
            rules,
            rng: ChaCha8Rng::seed_from_u64(seed),
            index: 0,
            stage: MoveStage::Plan,
            plan: None,
            grade2: Grade2::default(),
            handled: Vec::new(),
            history: Vec::new(),
            compliance_ticks: 0,
            objectives: Vec::new(),
            home: None,
            retreat: false,
            homing: false,
            waited: 0.0,
            replans: 0,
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

    /// The outward normal of the surface nearest to `p`.
    fn surface_normal(problem: &Problem, p: &Vector3<f64>) -> Vector3<f64> {
        problem
            .environment
            .planes()
            .iter()
            .min_by(|a, b| ((p - a.1).dot(&a.0).abs()).total_cmp(&(p - b.1).dot(&b.0).abs()))
            .map(|(n, _)| *n)
            .unwrap_or_else(Vector3::z)
    }

    /// Runs the first grade for the current move from the state the executor holds, and
    /// returns the move's steps.
    fn plan_move(
        &mut self,
        problem: &Problem,
        termination: &Termination,
        report: &mut Report,
    ) -> Result<Vec<Step>, String> {
        let model = problem.model;
        let obs = problem.start;
        let p = self.params;
        let mv = self.moves[self.index].clone();
        let base = problem.plan_base;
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
            checker: problem.checker,
            env: problem.environment,
            base,
            q: problem.targets.to_vec(),
            limb: mv.limb,
            target: mv.target,
            normal: Self::surface_normal(problem, &mv.target),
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
        let mut inner_runs = 0;
        for attempt in 0..p.attempts.max(1) {
            if termination.should_stop() {
                why.push(motion::BUDGET_RAN_OUT.to_string());
                break;
            }
            let mut fg = first_grade_until(&mp, &p, &mut self.rng, termination);
            for g in fg.generations.iter_mut() {
                g.phase += attempt * 1000;
            }
            precise_runs = fg.precise_runs();
            inner_runs = fg.inner.len();
            report
                .telemetry
                .extend(fg.generations.iter().cloned().map(Telemetry::Generation));
            self.history.extend(fg.generations);
            for (_, o) in &fg.ranked {
                if termination.should_stop() {
                    why.push(motion::BUDGET_RAN_OUT.to_string());
                    break;
                }
                match mp.plan_until(&p, o, termination) {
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
        report.plan_time = Some(t0.elapsed().as_secs_f64());
        let Some(plan) = chosen else {
            return Err(format!(
                "first grade: no objective for cup {} yields a valid path ({})",
                model.limbs[mv.limb].name,
                why.first().cloned().unwrap_or_default()
            ));
        };
        let o = &plan.objective;
        report.events.push(PlanEvent::Objective {
            limb: model.limbs[mv.limb].name.clone(),
            fitness: o.fitness,
            distance: o.distance,
            tilt: o.tilt,
            precise_runs,
            inner_runs,
            spline_duration: plan.spline.duration(),
        });
        report
            .telemetry
            .push(Telemetry::CupPath(plan.cup_path.clone()));
        report.telemetry.push(Telemetry::Objective(o.clone()));
        self.objectives.push(o.clone());
        let d = (o.base.translation.vector - base.translation.vector).norm();
        let a = base.rotation.angle_to(&o.base.rotation);
        let duration = (CUBIC_PEAK * d / p.body_speed)
            .max(CUBIC_PEAK * a / p.body_turn_speed)
            .max(p.min_shift);
        let times = plan.spline.times();
        let approach = times[plan.approach_knot.min(times.len() - 1)];
        let steps = vec![
            Step::Shift {
                goal: BodyGoal::Pose(o.base),
                duration,
                blend: Blend::Cubic,
            },
            Step::Release { limb: mv.limb },
            Step::Wait {
                duration: p.brake_wait,
            },
            Step::Swing {
                limb: mv.limb,
                path: SwingPath::Joints(LimbPath::Spline(plan.spline.clone())),
                settle: None,
                approach: Some(approach),
            },
            Step::Attach {
                limb: mv.limb,
                timeout: p.attach_timeout,
                creep: Some(Creep {
                    flush: plan.wall_ankle,
                    normal: plan.normal,
                    standoff: p.standoff,
                    after: p.creep_after,
                    speed: p.creep_speed,
                    max_press: p.max_press,
                }),
                target: Some(mv.target),
            },
            Step::Wait { duration: p.settle },
        ];
        let k = plan.spline.knots();
        self.home = Some(Home {
            knots: [k[0].clone(), k[1].clone()],
            face: mp.start_ankle - mp.start_normal * model.cup_geom.face_offset,
            ankle: mp.start_ankle,
            normal: mp.start_normal,
        });
        self.plan = Some(plan);
        self.grade2 = Grade2::default();
        self.homing = false;
        Ok(steps)
    }

    /// The way the moving cup goes back to where it stood (from where the limb is
    /// commanded, through the lifted knot, down to its standoff there) and that standoff
    /// (m), before the first grade re-plans the move with what is known now.
    pub(super) fn retreat_plan(&self, problem: &Problem) -> Option<(CubicSpline, f64)> {
        let home = self.home.as_ref()?;
        let p = self.params;
        let limb = self.moves[self.index].limb;
        let model = problem.model;
        let w = model.limbs[limb].worm;
        let here: Vec<f64> = w.iter().map(|&j| problem.targets[j]).collect();
        // Down to `standoff` over where it stood, its rim clear, then the creep presses it
        // on (as on the wall): the free cup hangs along the shank, tilted from the plate,
        // and a rim that lands while the limb still moves pushes the stance cups off.
        let r = [home.knots[0][0], home.knots[0][1], home.knots[0][2]];
        let at = |h: f64| -> Option<Vec<f64>> {
            let local = problem
                .plan_base
                .inverse_transform_point(&Point3::from(home.ankle + home.normal * h))
                .coords;
            Some(kin::leg_ik(model, limb, &local, &r).ok()?.to_vec())
        };
        let mut q = problem.targets.to_vec();
        for (&j, v) in w.iter().zip(at(0.0)?) {
            q[j] = v;
        }
        for &j in &model.limbs[limb].ankle {
            q[j] = 0.0;
        }
        let axis = kin::cup_face(
            model,
            &kin::forward(model, &problem.plan_base, &q),
            model.limbs[limb].cup_link,
        )
        .1;
        let tilt = axis.dot(&-home.normal).clamp(-1.0, 1.0).acos();
        let rim = model.cup_geom.radius * tilt.sin();
        let standoff = p.standoff + rim;
        let down = at(standoff)?;
        let back = CubicSpline::paced(&[here, home.knots[1].clone(), down], p.exec_speed, 0.4);
        Some((back, standoff))
    }

    /// The steps that take the moving cup back along [`Self::retreat_plan`] and grip
    /// there again.
    fn retreat_steps(&self, problem: &Problem) -> Option<Vec<Step>> {
        let (back, standoff) = self.retreat_plan(problem)?;
        let home = self.home.as_ref()?;
        let p = self.params;
        let limb = self.moves[self.index].limb;
        Some(vec![
            Step::Swing {
                limb,
                path: SwingPath::Joints(LimbPath::Spline(back)),
                settle: None,
                approach: None,
            },
            Step::Attach {
                limb,
                // The creep from the larger standoff (the rim's) takes longer.
                timeout: p.attach_timeout + standoff / p.creep_speed.max(1e-3),
                creep: Some(Creep {
                    flush: home.ankle,
                    normal: home.normal,
                    standoff,
                    after: p.creep_after,
                    speed: p.creep_speed,
                    max_press: p.max_press,
                }),
                target: Some(home.face),
            },
            Step::Wait { duration: p.settle },
        ])
    }
}

impl Planner for TwoGrade {
    fn kind(&self) -> PlannerKind {
        self.avoidance.planner_kind()
    }

    fn params(&self) -> Vec<Param> {
        self.params.declared()
    }

    /// Checks every move's target lies on a steel surface within the limb's reach. The
    /// first grade of each move runs when the executor asks for the move's steps.
    fn solve(&mut self, problem: &Problem, _termination: &Termination) -> Solution {
        let m = problem.model;
        let planes = problem.environment.planes();
        for mv in &self.moves {
            let on = planes
                .iter()
                .any(|(n, pt)| (mv.target - pt).dot(n).abs() < 1e-3);
            if !on {
                return Solution::new(
                    Status::Infeasible,
                    format!(
                        "target ({:.3}, {:.3}, {:.3}) m of cup {} is not on a steel surface",
                        mv.target.x, mv.target.y, mv.target.z, m.limbs[mv.limb].name
                    ),
                );
            }
            let g = m.limbs[mv.limb].geom;
            let hip = problem.start.base * g.hip;
            let reach =
                g.coxa + g.thigh + g.shank + m.cup_geom.face_offset + self.params.body_range * 2.0;
            let d = (mv.target - hip.translation.vector).norm();
            if d > reach {
                return Solution::new(
                    Status::Infeasible,
                    format!(
                        "target {d:.3} m from the hip of limb {}, it reaches {reach:.3} m",
                        m.limbs[mv.limb].name
                    ),
                );
            }
        }
        Solution::new(
            Status::Exact,
            format!(
                "{} move(s); the first grade runs at the start of each",
                self.moves.len()
            ),
        )
    }

    fn next(&mut self, problem: &Problem, termination: &Termination, report: &mut Report) -> Next {
        if self.retreat {
            // Phase 3 re-plans the goal: the cup goes home first; the move is planned
            // again (stage Plan) once it holds there.
            self.retreat = false;
            self.homing = true;
            self.stage = MoveStage::Plan;
            return match self.retreat_steps(problem) {
                Some(steps) => Next::Steps(steps),
                None => Next::Failed("phase 3: no way back to where the cup stood".into()),
            };
        }
        if self.stage == MoveStage::Executing {
            let l = self.moves[self.index].limb;
            report.events.push(PlanEvent::MoveDone {
                limb: problem.model.limbs[l].name.clone(),
            });
            self.index += 1;
            self.replans = 0;
            self.stage = MoveStage::Plan;
        }
        if self.index >= self.moves.len() {
            report.events.push(PlanEvent::ClimbComplete);
            return Next::Done;
        }
        match self.plan_move(problem, termination, report) {
            Ok(steps) => {
                self.stage = MoveStage::Executing;
                self.waited = 0.0;
                Next::Steps(steps)
            }
            // After a goal re-plan the cup holds where it stood: with no valid path yet
            // (the obstacle still in the way) the robot waits and plans again, for at
            // most `compliance_timeout` in all.
            Err(why) if self.replans > 0 && self.waited < self.params.compliance_timeout => {
                self.waited += self.params.replan_after;
                let limb = self.moves[self.index].limb;
                report.events.push(PlanEvent::MoveWaiting {
                    limb: problem.model.limbs[limb].name.clone(),
                    why,
                    wait: self.params.replan_after,
                });
                Next::Steps(vec![Step::Wait {
                    duration: self.params.replan_after,
                }])
            }
            Err(e) => Next::Failed(e),
        }
    }

    fn swing(
        &mut self,
        problem: &Problem,
        swing: &mut SwingState,
        termination: &Termination,
        report: &mut Report,
    ) -> SwingControl {
        let model = problem.model;
        if !self.grade2.announced {
            self.grade2.announced = true;
            report.events.push(PlanEvent::SwingPhase {
                phase: ClimbPhase::One,
                limb: model.limbs[swing.limb].name.clone(),
                clearance: None,
                path_clearance: None,
                obstacles: Vec::new(),
            });
        }
        let p = self.params;
        let threats = Threats::of(self, problem);
        // An obstacle that vanishes while the second grade is on leaves the limb bent:
        // the second grade stays on until its phase 3 hands the swing back (without it
        // the spline would run on with the bend, into the approach).
        if self.homing || (threats.now.is_empty() && !self.grade2.on) {
            return SwingControl::Follow { rate: 1.0 };
        }
        if self.avoidance != Avoidance::Compliance {
            let (Some(plan), LimbPath::Spline(spline)) = (&self.plan, &swing.path) else {
                return SwingControl::Follow { rate: 1.0 };
            };
            if self.changed_since_check(&threats.now) {
                self.grade2.checked = positions(&threats.now);
                let ahead = path_clearance(
                    model,
                    &plan.objective.base,
                    &plan.objective.q,
                    swing.limb,
                    spline,
                    swing.s,
                    &threats.places,
                );
                let approach_at = swing.approach.unwrap_or(spline.duration());
                // On the approach already, the rest of the path stays as planned.
                if ahead < threats.threshold(&p) && swing.s < approach_at {
                    return self.replan(problem, swing, ahead, &threats, termination, report);
                }
            }
            return SwingControl::Follow { rate: 1.0 };
        }
        if !p.compliance || self.rules.is_none() {
            return SwingControl::Follow { rate: 1.0 };
        }
        self.comply(problem, swing, &threats, report)
    }
}
