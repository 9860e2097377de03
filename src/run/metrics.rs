//! The metrics stage: what a run measures every control tick and at its end, the inputs
//! of the verdict.

use super::event::{Event, EventKind};
use super::Readings;
use crate::exec;
use crate::kin::check::{Checker, Environment};
use crate::model::{JointDrive, RobotModel};
use crate::plan::{PlanEvent, Report};
use crate::scenario::Scenario;
use crate::sim::{CupState, Sim, SimEvent};
use crate::verdict::Metrics;
use nalgebra::Vector3;

/// Accumulates a run's metrics.
pub(super) struct Meter {
    m: Metrics,
    /// Where each cup's face was attached at the start (world, m).
    start_anchor: Vec<Option<Vector3<f64>>>,
    /// Links with collision shapes that are not cups (surface clearance).
    non_cup_links: Vec<usize>,
    static_env: Environment,
    prev_reach: Option<(Vector3<f64>, Vec<f64>)>,
    /// Events handed to the observer so far.
    reported: usize,
    /// s: when the task failed.
    failed_at: Option<f64>,
}

impl Meter {
    pub(super) fn new(sim: &Sim) -> Meter {
        Meter {
            m: Metrics {
                reach_distance: f64::INFINITY,
                min_clearance: f64::INFINITY,
                min_surface_gap: f64::INFINITY,
                ..Metrics::default()
            },
            start_anchor: sim.cups().iter().map(|c| c.attached_at).collect(),
            non_cup_links: Vec::new(),
            static_env: Environment::new(
                sim.surfaces().iter().map(|s| (s.normal, s.point)).collect(),
                Vec::new(),
            ),
            prev_reach: None,
            reported: 0,
            failed_at: None,
        }
    }

    pub(super) fn task_time(&self) -> Option<f64> {
        self.m.task_time
    }

    pub(super) fn infeasible(&self) -> bool {
        self.m.infeasible
    }

    pub(super) fn set_infeasible(&mut self) {
        self.m.infeasible = true;
    }

    /// s: when the task failed (the first failure).
    pub(super) fn failed_at(&self) -> Option<f64> {
        self.failed_at
    }

    /// The task failed at `t` (the first reason counts).
    pub(super) fn fail(&mut self, t: f64, why: String) {
        if self.m.task_failure.is_none() {
            self.m.task_failure = Some(why);
            self.failed_at = Some(t);
        }
    }

    pub(super) fn reported_events(&self) -> usize {
        self.reported
    }

    pub(super) fn set_reported_events(&mut self, n: usize) {
        self.reported = n;
    }

    /// The executor's and planner's state of the task after this tick.
    pub(super) fn update_task(&mut self, t: f64, done: bool, failed: Option<&str>, r: &Report) {
        if let Some(pt) = r.plan_time {
            self.m.plan_times.push(pt);
        }
        self.m.oscillations += r
            .events
            .iter()
            .filter(|e| matches!(e, PlanEvent::Oscillation { .. }))
            .count();
        self.m.task_complete = done;
        if done && self.m.task_time.is_none() {
            self.m.task_time = Some(t);
        }
        if let Some(f) = failed {
            self.fail(t, f.to_string());
        }
    }

    /// Everything measured every control tick.
    pub(super) fn measure(
        &mut self,
        model: &RobotModel,
        sc: &Scenario,
        r: &Readings,
        out: &exec::Output,
        checker: &Checker,
    ) {
        let m = &mut self.m;
        let q = &r.q;
        if let Some(pb) = out.planned_base {
            let d = (r.base.translation.vector - pb.translation.vector).norm();
            m.max_body_drift = m.max_body_drift.max(d);
        }
        for (j, jt) in model.joints.iter().enumerate() {
            if jt.drive != JointDrive::Worm {
                continue;
            }
            let e = (q[j] - r.setpoints[j]).abs();
            if e > m.max_tracking_error {
                m.max_tracking_error = e;
                m.worst_joint = jt.name.clone();
            }
            let excess = (jt.lower - q[j]).max(q[j] - jt.upper);
            if excess > m.limit_excess {
                m.limit_excess = excess;
                m.limit_joint = jt.name.clone();
            }
        }
        if let Some(c) = &sc.criteria.cup_reaches {
            if let Some(li) = model.limb_id(&c.limb) {
                let face = r.views[li].face;
                let d = (face - Vector3::from(c.target)).norm();
                m.reach_distance = m.reach_distance.min(d);
                if d <= c.tolerance && m.reach_time.is_none() {
                    m.reach_time = Some(r.time);
                }
                if let Some((pf, pq)) = &self.prev_reach {
                    m.cup_path_length += (face - pf).norm();
                    m.joint_travel += model.limbs[li]
                        .worm
                        .iter()
                        .map(|&j| (q[j] - pq[j]).abs())
                        .sum::<f64>();
                }
                self.prev_reach = Some((face, q.clone()));
            }
        }
        if sc.criteria.surface_clearance.is_some() {
            if self.non_cup_links.is_empty() {
                self.non_cup_links = (0..model.links.len())
                    .filter(|l| {
                        !model.links[*l].collision.is_empty()
                            && !model.limbs.iter().any(|b| b.cup_link == *l)
                    })
                    .collect();
            }
            for &l in &self.non_cup_links {
                let g = checker.surface_gap(&r.link_poses, &[l], &self.static_env);
                if g < m.min_surface_gap {
                    m.min_surface_gap = g;
                    m.min_surface_gap_link = model.links[l].name.clone();
                }
            }
        }
        if let Some(c) = r.clearance {
            if c.distance < m.min_clearance {
                m.min_clearance = c.distance;
                m.min_clearance_link = model.links[c.link].name.clone();
            }
        }
    }

    /// The metrics as they stand now (at the end of the run: the end-of-run metrics).
    pub(super) fn now(
        &self,
        model: &RobotModel,
        sc: &Scenario,
        sim: &Sim,
        events: &[Event],
    ) -> Metrics {
        let mut out = self.m.clone();
        let m = &mut out;
        m.sim_time = sim.time();
        m.peak_cup_loads = sim
            .cups()
            .iter()
            .map(|c| (c.limb.clone(), c.peak.pull, c.peak.shear, c.peak.peel))
            .collect();
        for e in events {
            match &e.kind {
                EventKind::Sim(SimEvent::CupLost {
                    limb, kind, load, ..
                }) => m
                    .cups_lost
                    .push((limb.clone(), kind.name().to_string(), *load, e.time)),
                EventKind::Sim(SimEvent::WormStalled { joint, .. }) => {
                    m.stalls.push(format!("{joint} at {:.3} s", e.time))
                }
                _ => {}
            }
        }
        let limits = sc.criteria.cup_strikes;
        for (i, e) in events.iter().enumerate() {
            let EventKind::Sim(SimEvent::CupStruck {
                limb,
                what,
                at,
                speed,
                ..
            }) = &e.kind
            else {
                continue;
            };
            // Allowed: a surface, slowly, where the cup then attaches (measured in the
            // surface's plane: a tilted cup's rim meets it with the face still above).
            let attaches_here = |surface: &str| {
                let n = sim
                    .surfaces()
                    .iter()
                    .find(|s| s.name == surface)
                    .map_or_else(Vector3::zeros, |s| s.normal);
                events[i..].iter().any(|later| {
                    matches!(&later.kind, EventKind::Sim(SimEvent::CupAttached { limb: l, surface: s, at: a })
                        if l == limb && s == surface
                            && limits.is_some_and(|c| {
                                let d = a - at;
                                (d - n * d.dot(&n)).norm() <= c.near
                            }))
                })
            };
            // Also allowed: the cup settling back, within `lift_off` after it let go, onto
            // the spot where it was held (its last grip in this run, or its start).
            let left_here = || {
                let Some(c) = limits else {
                    return false;
                };
                let before = &events[..i];
                let Some(r) = before.iter().rposition(|ev| {
                    matches!(&ev.kind, EventKind::Sim(SimEvent::CupReleased { limb: l }) if l == limb)
                }) else {
                    return false;
                };
                if e.time - before[r].time > c.lift_off {
                    return false;
                }
                let held = before[..r]
                    .iter()
                    .rev()
                    .find_map(|ev| match &ev.kind {
                        EventKind::Sim(SimEvent::CupAttached { limb: l, at: a, .. })
                            if l == limb =>
                        {
                            Some(*a)
                        }
                        _ => None,
                    })
                    .or_else(|| {
                        sim.cups()
                            .iter()
                            .position(|cup| &cup.limb == limb)
                            .and_then(|li| self.start_anchor[li])
                    });
                held.is_some_and(|h| (h - at).norm() <= c.near)
            };
            let allowed = match what {
                crate::sim::Struck::Surface(s) => {
                    limits.is_some_and(|c| *speed <= c.max_speed)
                        && (attaches_here(s) || left_here())
                }
                crate::sim::Struck::Obstacle(_) => false,
            };
            m.cup_strikes
                .push((limb.clone(), what.to_string(), *speed, e.time, allowed));
        }
        for c in sc.criteria.cup_on.iter().flatten() {
            let Some(li) = model.limb_id(&c.limb) else {
                continue;
            };
            let (surface, d) = match sim.cups()[li].state {
                CupState::Attached { surface, .. } => (
                    Some(sim.surfaces()[surface].name.clone()),
                    (sim.cup_face(model, li).0 - Vector3::from(c.target)).norm(),
                ),
                _ => (None, f64::NAN),
            };
            m.cup_on.push((c.limb.clone(), surface, d));
        }
        for c in sc.criteria.cup_at.iter().flatten() {
            let Some(li) = model.limb_id(&c.limb) else {
                continue;
            };
            let cup = &sim.cups()[li];
            let err = match (cup.state, cup.attached_at, self.start_anchor[li]) {
                (CupState::Attached { .. }, Some(now), Some(start)) => {
                    (now - (start + Vector3::from(c.offset))).norm()
                }
                _ => f64::NAN,
            };
            m.cup_at_error.push((c.limb.clone(), err));
        }
        let end = sim.time();
        for o in sim.obstacles() {
            let mut check = |scheduled: f64, actual: Option<f64>| {
                if scheduled < end - sc.sim.dt {
                    match actual {
                        Some(a) => m.schedule_error = m.schedule_error.max((a - scheduled).abs()),
                        None => m.schedule_missed += 1,
                    }
                }
            };
            check(o.spec.spawn, o.spawned_at);
            if let Some(d) = o.spec.despawn {
                check(d, o.despawned_at);
            }
        }
        out
    }
}
