//! What the climb planners do when an obstacle threatens a swing: Method B's second
//! grade (virtual compliance, phases 2 and 3 of Fig. 15), or a baseline's re-plan of the
//! rest of the swing.

use super::first_grade::clearance_links;
use super::motion::{
    limb_clearance, path_clearance, resume_spline, unbend_spline, MovePlan, PATH_SAMPLES,
    UNBEND_ORDERS,
};
use super::{positions, Grade2, Threats, TwoGrade};
use crate::kin;
use crate::kin::check::KnownObstacle;
use crate::plan::climb_replan::{Avoidance, SwingQuery, GOAL_CLEARANCE};
use crate::plan::compliance::{Compliance, ComplianceTick};
use crate::plan::spline::CubicSpline;
use crate::plan::step::LimbPath;
use crate::plan::{
    ClimbPhase, PlanEvent, Problem, Report, SwingControl, SwingState, Telemetry, Termination,
};

/// s of spline time the second grade looks ahead for the free cup's gap to the surfaces.
const SURFACE_LOOKAHEAD: f64 = 0.3;

/// m between the free cup and the nearest steel surface with the limb at `spline`'s time
/// `t` plus `offset`, the body at the objective's pose.
fn cup_surface_gap(
    problem: &Problem,
    plan: &MovePlan,
    spline: &CubicSpline,
    t: f64,
    offset: &[f64; 3],
    limb: usize,
) -> f64 {
    let model = problem.model;
    let l = &model.limbs[limb];
    let mut q = plan.objective.q.clone();
    for (k, (&j, v)) in l.worm.iter().zip(spline.at(t)).enumerate() {
        q[j] = v + offset[k];
    }
    for &j in &l.ankle {
        q[j] = 0.0;
    }
    let poses = kin::forward(model, &plan.objective.base, &q);
    problem
        .checker
        .surface_gap(&poses, &[l.cup_link], problem.environment)
}

impl TwoGrade {
    /// The swing has been taken past these obstacles where they are now.
    fn handle(&mut self, now: &[KnownObstacle]) {
        for o in now {
            self.handled.retain(|(n, _)| *n != o.name);
            self.handled
                .push((o.name.clone(), o.pose.translation.vector));
        }
    }

    /// Phase 3's re-plan of the goal: the cup goes back to where it stood and grips, then
    /// the first grade runs again with what is known now (counted in `replans`).
    /// Only when the way back is `resume_path_clearance` clear of the obstacles at
    /// `places` (their predicted places); else None, and the swing goes on as it was.
    fn replan_goal(
        &mut self,
        problem: &Problem,
        limb: usize,
        places: &[KnownObstacle],
        why: String,
        obstacles: Vec<String>,
        report: &mut Report,
    ) -> Option<SwingControl> {
        let (back, _) = self.retreat_plan(problem)?;
        let clear = path_clearance(
            problem.model,
            &problem.plan_base,
            problem.targets,
            limb,
            &back,
            0.0,
            places,
        );
        if clear < self.params.resume_path_clearance {
            return None;
        }
        self.replans += 1;
        self.retreat = true;
        report.events.push(PlanEvent::GoalReplanned {
            limb: problem.model.limbs[limb].name.clone(),
            why,
            obstacles,
        });
        Some(SwingControl::Replan)
    }

    /// The second grade, one tick: switch on when the path ahead is threatened, bend the
    /// limb, slow the clock near the obstacle, hand back (phase 3) once clear.
    pub(super) fn comply(
        &mut self,
        problem: &Problem,
        swing: &mut SwingState,
        threats: &Threats,
        report: &mut Report,
    ) -> SwingControl {
        let model = problem.model;
        let obs = problem.start;
        let (now, places) = (&threats.now[..], &threats.places[..]);
        let p = self.params;
        let li = swing.limb;
        let Some(plan) = self.plan.clone() else {
            return SwingControl::Fail("no plan".into());
        };
        let LimbPath::Spline(spline) = &swing.path else {
            return SwingControl::Follow { rate: 1.0 };
        };
        let approach_at = swing.approach.unwrap_or(spline.duration());
        let s = swing.s;
        // The rest of the path only shrinks as the spline runs, so whether it is
        // threatened changes only when the obstacles appear, vanish or move.
        let names = threats.names();
        if !self.grade2.on && self.changed_since_check(now) {
            self.grade2.checked = positions(now);
            let ahead = path_clearance(
                model,
                &plan.objective.base,
                &plan.objective.q,
                li,
                spline,
                s,
                places,
            );
            if ahead < threats.threshold(&p) {
                self.grade2.on = true;
                self.grade2.since = obs.time;
                self.grade2.compliance = self
                    .rules
                    .clone()
                    .map(|rules| Compliance::new(model, rules, li));
                report.events.push(PlanEvent::SwingPhase {
                    phase: ClimbPhase::Two,
                    limb: model.limbs[li].name.clone(),
                    clearance: Some(ahead),
                    path_clearance: None,
                    obstacles: names.clone(),
                });
            }
        }
        let Some(comp) = self.grade2.compliance.as_ref().filter(|_| self.grade2.on) else {
            return SwingControl::Follow { rate: 1.0 };
        };
        let here = limb_clearance(model, &obs.base, obs.q, li, now);
        let poses = kin::forward(model, &obs.base, obs.q);
        let tick = comp.tick(model, &poses, now);
        // The bend never takes the free cup nearer a surface than `cup_clearance` (the
        // cup meets a surface only on its final approach). The gap is computed on the
        // objective's body pose with the commanded joints; where the cup as sensed now
        // is nearer than that (the stance legs sag, the motors lag, the cup hangs
        // tilted), the shortfall counts against the bend too.
        let gap_with =
            |offset: &[f64; 3]| cup_surface_gap(problem, &plan, spline, swing.s, offset, li);
        let bent: [f64; 3] = std::array::from_fn(|k| swing.offset[k] + tick.dq[k]);
        let (before, after) = (gap_with(&swing.offset), gap_with(&bent));
        let sensed =
            problem
                .checker
                .surface_gap(&poses, &[model.limbs[li].cup_link], problem.environment);
        let shortfall = (sensed - before).min(0.0);
        // The free cup's gap with the offset it keeps this tick.
        let mut here_gap = before;
        if after + shortfall >= p.cup_clearance || after >= before {
            swing.offset = bent;
            here_gap = after;
        }
        self.grade2.ticks += 1;
        self.compliance_ticks += 1;
        // Ours, not the paper's: the clock slows with the limb's clearance, to a stop at
        // `stop_clearance` (`clock_slowdown`).
        // With the two equal the slowdown is a step: full rate above `stop_clearance`.
        let band = p.threat_clearance - p.stop_clearance;
        let mut rate = if p.clock_slowdown && band > 0.0 {
            ((here - p.stop_clearance) / band).clamp(0.0, 1.0)
        } else if p.clock_slowdown {
            if here > p.stop_clearance {
                1.0
            } else {
                0.0
            }
        } else {
            1.0
        };
        // Never approach the wall bent: wait at the approach knot.
        if s >= approach_at {
            rate = 0.0;
        }
        // Nor let the clock carry the bent cup into a surface: it stops where the path
        // just ahead (with the bend as it is) brings the cup nearer a surface than
        // `cup_clearance`, as commanded or as the cup is sensed now.
        if rate > 0.0 {
            let next = (s + SURFACE_LOOKAHEAD).min(approach_at);
            let ahead = cup_surface_gap(problem, &plan, spline, next, &swing.offset, li);
            let closing = here_gap - ahead;
            if closing > 0.0 && (ahead < p.cup_clearance || sensed - closing < p.cup_clearance) {
                rate = 0.0;
            }
        }
        report.telemetry.push(Telemetry::Compliance(ComplianceTick {
            clearance: here,
            rate,
            ..tick
        }));
        if here >= p.resume_clearance && self.grade2.ticks.is_multiple_of(5) {
            // Phase 3: the first grade takes over with a spline from where the limb is
            // commanded through the knots still ahead, the compliance's bend fading out by
            // the approach knot, or by a later one on the wall normal (20, then 10 mm out)
            // when the obstacle sits by the first; only if that spline is clear.
            let times = spline.times();
            let last = times.len().saturating_sub(1);
            // A candidate's clearance from the obstacles where they will be, and whether
            // its free cup stays `cup_clearance` off the surfaces up to spline time
            // `until` (`bias` added to each gap).
            let clear_of = |sp: &CubicSpline| {
                path_clearance(
                    model,
                    &plan.objective.base,
                    &plan.objective.q,
                    li,
                    sp,
                    0.0,
                    places,
                )
            };
            let cup_clear = |sp: &CubicSpline, until: f64, bias: f64| {
                (0..=PATH_SAMPLES).all(|i| {
                    let t = until * i as f64 / PATH_SAMPLES as f64;
                    cup_surface_gap(problem, &plan, sp, t, &[0.0; 3], li) + bias >= p.cup_clearance
                })
            };
            let mut found = None;
            for (until, &at) in times.iter().enumerate().take(last).skip(plan.approach_knot) {
                let resumed = resume_spline(&p, spline, &swing.offset, s, at);
                let clear = clear_of(&resumed);
                // A later knot skips part of the approach: it must leave the baselines'
                // goal clearance, not just the hand-back's.
                let need = if until == plan.approach_knot {
                    p.resume_path_clearance
                } else {
                    p.resume_path_clearance.max(GOAL_CLEARANCE)
                };
                // The free cup stays `cup_clearance` off the surfaces up to the resumed
                // spline's approach knot (from there on the path is the planned
                // approach): the knots ahead of `at` are the old ones, but the cubic
                // between them is new.
                let times_ahead = times.iter().filter(|&&t| t > at.max(s) + 1e-9).count();
                let rt = resumed.times();
                let until_t = rt[(rt.len() - 1).saturating_sub(times_ahead)];
                if clear >= need && cup_clear(&resumed, until_t, 0.0) {
                    let knot = rt.len() - 1 - times_ahead;
                    found = Some((resumed, clear, knot));
                    break;
                }
            }
            // Where every fade along the path ahead takes the bent cup through a surface
            // (a large bend near the floor or the wall), the limb un-bends in place first,
            // back onto the checked path, and goes on along it; the cup as sensed now
            // being nearer the surfaces than commanded counts against it, as for the bend.
            for order in &UNBEND_ORDERS {
                if found.is_some() {
                    break;
                }
                let (resumed, knot) =
                    unbend_spline(&p, spline, &swing.offset, s, order, plan.approach_knot);
                if !cup_clear(&resumed, resumed.times()[knot], shortfall) {
                    continue;
                }
                let clear = clear_of(&resumed);
                if clear >= p.resume_path_clearance {
                    found = Some((resumed, clear, knot));
                }
            }
            if let Some((resumed, clear, knot)) = found {
                let mut np = plan.clone();
                np.approach_knot = knot;
                np.spline = resumed.clone();
                self.plan = Some(np);
                self.grade2 = Grade2 {
                    announced: true,
                    ..Grade2::default()
                };
                self.handle(now);
                report.events.push(PlanEvent::SwingPhase {
                    phase: ClimbPhase::Three,
                    limb: model.limbs[li].name.clone(),
                    clearance: Some(here),
                    path_clearance: Some(clear),
                    obstacles: names,
                });
                swing.approach = Some(resumed.times()[knot.min(resumed.times().len() - 1)]);
                swing.path = LimbPath::Spline(resumed);
                swing.s = 0.0;
                swing.offset = [0.0; 3];
                return SwingControl::Follow { rate: 0.0 };
            }
        }
        // Phase 3 re-plans the goal at once when the obstacle blocks it (no approach knot
        // is `GOAL_CLEARANCE` clear of where the obstacles will be), or when the second
        // grade finds no clear way on within `replan_after` (`replan_when_stuck`): the cup returns to where it
        // stood and the first grade runs again, the obstacle known.
        if self.replans < p.max_replans && self.grade2.ticks.is_multiple_of(5) {
            let knots = spline.knots();
            let mut q = plan.objective.q.clone();
            let w = model.limbs[li].worm;
            let blocked = (plan.approach_knot..knots.len()).all(|k| {
                for (i, &j) in w.iter().enumerate() {
                    q[j] = knots[k][i];
                }
                limb_clearance(model, &plan.objective.base, &q, li, places) < GOAL_CLEARANCE
            });
            if blocked {
                let why = format!(
                    "no approach knot is {:.0} mm clear of {}",
                    GOAL_CLEARANCE * 1e3,
                    names.join(", ")
                );
                if let Some(c) = self.replan_goal(problem, li, places, why, names.clone(), report) {
                    return c;
                }
            }
        }
        if p.replan_when_stuck
            && obs.time - self.grade2.since > p.replan_after
            && self.replans < p.max_replans
        {
            let why = format!(
                "no clear hand-back in {} s, {:.1} mm from the obstacle",
                p.replan_after,
                here * 1e3
            );
            if let Some(c) = self.replan_goal(problem, li, places, why, names.clone(), report) {
                return c;
            }
        }
        if obs.time - self.grade2.since > p.compliance_timeout {
            return SwingControl::Fail(format!(
                "second grade: no clear way on after {} s ({:.1} mm from the obstacle)",
                p.compliance_timeout,
                here * 1e3
            ));
        }
        SwingControl::Follow { rate }
    }

    /// A baseline's answer to a threatening obstacle: the rest of the swing re-planned
    /// from where the limb is commanded to the first approach knot that is clear of the
    /// obstacle, then the approach knots after it as planned; the obstacles it was
    /// planned around count as handled.
    pub(super) fn replan(
        &mut self,
        problem: &Problem,
        swing: &mut SwingState,
        ahead: f64,
        threats: &Threats,
        termination: &Termination,
        report: &mut Report,
    ) -> SwingControl {
        let model = problem.model;
        let p = self.params;
        let li = swing.limb;
        let Some(plan) = self.plan.clone() else {
            return SwingControl::Fail("no plan".into());
        };
        let LimbPath::Spline(spline) = &swing.path else {
            return SwingControl::Follow { rate: 1.0 };
        };
        let limb = &model.limbs[li];
        let start: [f64; 3] = limb.worm.map(|j| problem.targets[j]);
        let mut q = plan.objective.q.clone();
        for (j, v) in q.iter_mut().enumerate() {
            if model.joints[j].limb != li {
                *v = problem.targets[j];
            }
        }
        let clearance = match self.avoidance {
            Avoidance::Rrt(r) => r.clearance,
            _ => 0.0,
        };
        let mut query = SwingQuery {
            model,
            checker: problem.checker,
            env: problem.environment,
            base: plan.objective.base,
            q,
            limb: li,
            start,
            goal: start,
            clearance,
            links: clearance_links(model, li),
        };
        let who = self.avoidance.planner_kind();
        // The goal: the first approach knot `GOAL_CLEARANCE` clear of every known
        // obstacle (the objective's first one may be where the obstacle appeared), else
        // the clearest of them; the rest of the approach follows as planned.
        let knots_all = spline.knots();
        let candidates = plan.approach_knot
            ..knots_all
                .len()
                .saturating_sub(1)
                .max(plan.approach_knot + 1);
        let as_q = |k: usize| [knots_all[k][0], knots_all[k][1], knots_all[k][2]];
        let clear: Vec<(usize, f64)> = candidates
            .map(|k| (k, query.obstacle_clearance(&as_q(k))))
            .collect();
        let names = threats.names();
        let open = clear.iter().find(|(_, c)| *c >= GOAL_CLEARANCE);
        if open.is_none() && self.replans < p.max_replans {
            // Every approach knot is blocked: the goal itself is re-planned (phase 3).
            let why = format!(
                "{who}: no approach knot is {:.0} mm clear of {}",
                GOAL_CLEARANCE * 1e3,
                names.join(", ")
            );
            if let Some(c) =
                self.replan_goal(problem, li, &threats.places, why, names.clone(), report)
            {
                return c;
            }
        }
        let chosen = open
            .or_else(|| clear.iter().max_by(|a, b| a.1.total_cmp(&b.1)))
            .map_or(plan.approach_knot, |(k, _)| *k);
        query.goal = as_q(chosen);
        let t0 = std::time::Instant::now();
        let found = query.plan(&self.avoidance, &mut self.rng, termination);
        let took = t0.elapsed().as_secs_f64();
        report.plan_time = Some(took);
        let r = match found {
            Ok(r) => r,
            Err(e) if self.replans < p.max_replans => {
                let why = format!("{who}: re-planning the swing failed: {e}");
                return match self.replan_goal(problem, li, &threats.places, why, names, report) {
                    Some(c) => c,
                    None => SwingControl::Fail(format!("{who}: re-planning failed: {e}")),
                };
            }
            Err(e) => {
                return SwingControl::Fail(format!(
                    "{who}: the path ahead passes {:.1} mm from {} and re-planning failed: {e}",
                    ahead.max(0.0) * 1e3,
                    names.join(", ")
                ))
            }
        };
        report
            .telemetry
            .extend(r.generations.iter().cloned().map(Telemetry::Generation));
        let mut knots: Vec<Vec<f64>> = r.path.iter().map(|c| c.to_vec()).collect();
        let approach_knot = knots.len() - 1;
        knots.extend(spline.knots()[chosen + 1..].iter().cloned());
        let new = CubicSpline::paced(&knots, p.exec_speed, 0.05);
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
        report.events.push(PlanEvent::Replanned {
            planner: who,
            ahead,
            obstacles: names,
            waypoints: r.path.len(),
            length: r.length,
            millis: took * 1e3,
            duration: new.duration(),
        });
        report.telemetry.push(Telemetry::CupPath(cup_path.clone()));
        self.plan = Some(MovePlan {
            spline: new.clone(),
            approach_knot,
            cup_path,
            ..plan
        });
        self.handle(&threats.now);
        self.grade2 = Grade2 {
            announced: true,
            ..Grade2::default()
        };
        swing.approach = Some(new.times()[approach_knot.min(new.times().len() - 1)]);
        swing.path = LimbPath::Spline(new);
        swing.s = 0.0;
        swing.offset = [0.0; 3];
        SwingControl::Follow { rate: 0.0 }
    }
}
