//! The stages of a control tick: read the physics, perception, planner and executor,
//! commands, physics.

use super::clock::Clocked;
use super::*;
use crate::plan::Telemetry;

impl RunState<'_> {
    /// Reads the physics once for this tick.
    pub(super) fn read(&self) -> Readings {
        let (model, sim) = (self.model, &self.sim);
        let joints: Vec<JointReading> = (0..model.joints.len())
            .map(|j| sim.joint(model, j))
            .collect();
        let q: Vec<f64> = joints.iter().map(|r| r.q).collect();
        let surfaces = sim.surfaces();
        let views = sim
            .cups()
            .iter()
            .enumerate()
            .map(|(li, c)| {
                let (face, _) = sim.cup_face(model, li);
                CupView {
                    mode: c.state.mode(),
                    face,
                    ankle: sim.link_pose(model.limbs[li].cup_link).translation.vector,
                    anchor: c.attached_at,
                    anchor_ankle: c.ankle_at,
                    normal: match c.state {
                        crate::sim::CupState::Attached { surface, .. } => {
                            Some(surfaces[surface].normal)
                        }
                        _ => None,
                    },
                    waiting: match c.state {
                        crate::sim::CupState::Armed => {
                            sim.attach_check(model, li).err().map(|e| e.to_string())
                        }
                        _ => None,
                    },
                }
            })
            .collect();
        let cups = sim
            .cups()
            .iter()
            .map(|c| CupReading {
                limb: c.limb.clone(),
                mode: c.state.mode(),
                surface: c.state.surface().map(|s| surfaces[s].name.clone()),
                load: c.load,
            })
            .collect();
        let t = sim.time();
        let obstacles = sim
            .obstacles()
            .iter()
            .enumerate()
            .map(|(index, o)| ObstacleReading {
                index,
                spec: o.spec.clone(),
                present: o.body.is_some(),
                pose: sim
                    .obstacle_state(index)
                    .map_or_else(|| o.pose_at(t), |(pose, _)| pose),
            })
            .collect();
        Readings {
            time: t,
            link_poses: sim.link_poses(),
            setpoints: (0..model.joints.len())
                .map(|j| sim.servo(j).setpoint)
                .collect(),
            clearance: sim
                .clearance(model)
                .map(|(distance, link, obstacle)| ClearanceReading {
                    distance,
                    link,
                    obstacle,
                }),
            cups,
            obstacles,
            views,
            base: sim.base_pose(model),
            joints,
            q,
        }
    }

    /// Perception: what the planners know of the obstacles this tick.
    pub(super) fn perceive(&mut self) {
        let t = self.sim.time();
        let change = self.perception.update(&self.sim);
        for name in change.appeared {
            self.events.push(Event {
                time: t,
                kind: EventKind::ObstaclePerceived { name },
            });
        }
        if change.set || change.moved {
            let p = &self.sc.perception;
            self.environment = Environment::predicted(
                self.planes.clone(),
                self.perception.known().to_vec(),
                p.prediction_horizon,
                p.prediction_samples,
            );
        }
    }

    /// Whether the planner must re-check its task: at the start, when an obstacle appeared
    /// or vanished, and when one moved `replan_distance` since the last check.
    pub(super) fn must_solve(&self) -> bool {
        let Some(last) = &self.planned_for else {
            return true;
        };
        let known = self.perception.known();
        known.len() != last.len()
            || known.iter().zip(last).any(|(k, (name, at))| {
                k.name != *name
                    || (k.pose.translation.vector - at).norm() >= self.sc.perception.replan_distance
            })
    }

    /// The planner's solve (at the start and whenever perception changed) and the
    /// executor's tick.
    pub(super) fn plan(&mut self, r: &Readings, opts: &RunOptions) -> exec::Output {
        let t = self.sim.time();
        let obs = Observation {
            time: t,
            base: r.base,
            q: &r.q,
            cups: &r.views,
            obstacles: self.perception.known(),
            up: self.up,
        };
        let budget = self.sc.task.plan_budget;
        let deadline = self.wall_deadline;
        let termination = || {
            let mut t =
                Termination::after(std::time::Duration::from_secs_f64(budget)).or_at(deadline);
            for f in [&opts.stop, &opts.interrupt].into_iter().flatten() {
                t = t.or_cancelled(f.clone());
            }
            t
        };
        if self.must_solve() {
            let first = self.planned_for.is_none();
            self.planned_for = Some(
                self.perception
                    .known()
                    .iter()
                    .map(|k| (k.name.clone(), k.pose.translation.vector))
                    .collect(),
            );
            let problem = Problem {
                model: self.model,
                checker: &self.checker,
                environment: &self.environment,
                start: &obs,
                plan_base: self.executor.plan_base(&obs),
                targets: self.executor.targets(&obs),
            };
            let mut clocked = Clocked {
                inner: self.planner.as_mut(),
                clock: &mut self.clock,
                now: t,
            };
            let sol = clocked.solve(&problem, &termination());
            let said = self
                .planned
                .solved(t, self.planner.kind(), sol.status, &sol.detail);
            self.events.extend(said);
            if sol.status == PlanStatus::Infeasible {
                self.meter.fail(
                    t,
                    format!(
                        "planner {}: infeasible: {}",
                        self.planner.kind(),
                        sol.detail
                    ),
                );
                if first {
                    self.meter.set_infeasible();
                    return exec::Output::default();
                }
            }
            if sol.restart {
                self.executor.restart();
            }
        }
        let targets = self.executor.targets(&obs).to_vec();
        let problem = Problem {
            model: self.model,
            checker: &self.checker,
            environment: &self.environment,
            start: &obs,
            plan_base: self.executor.plan_base(&obs),
            targets: &targets,
        };
        let mut clocked = Clocked {
            inner: self.planner.as_mut(),
            clock: &mut self.clock,
            now: t,
        };
        let mut out = self
            .executor
            .tick(self.model, &problem, &mut clocked, &termination);
        out.report.telemetry.extend(
            self.clock
                .take_new_calls()
                .into_iter()
                .map(Telemetry::PlanningCall),
        );
        for e in &out.events {
            self.events.push(Event {
                time: t,
                kind: EventKind::Exec(e.clone()),
            });
        }
        for e in &out.report.events {
            self.events.push(Event {
                time: t,
                kind: EventKind::Plan(e.clone()),
            });
        }
        self.meter
            .update_task(t, self.executor.done(), self.executor.failed(), &out.report);
        out
    }

    /// Commands: queued for the physics, applied at the start of its next step.
    pub(super) fn command(&mut self, out: &exec::Output) {
        if !out.targets.is_empty() {
            self.sim.queue(SimCommand::WormTargets(out.targets.clone()));
        }
        for c in &out.cups {
            self.sim.queue(match *c {
                CupCommand::Arm(l) => SimCommand::ArmCup(l),
                CupCommand::Release(l) => SimCommand::ReleaseCup(l),
            });
        }
    }

    /// One physics step (the disturbances that start or end at it queued first).
    pub(super) fn physics(&mut self) {
        let step = self.sim.steps();
        for (i, &(link, from, to)) in self.disturbances.iter().enumerate() {
            let d = &self.sc.disturbances[i];
            let on = step == from;
            if on || step == to {
                let (force, torque) = if on {
                    (Vector3::from(d.force), Vector3::from(d.torque))
                } else {
                    (Vector3::zeros(), Vector3::zeros())
                };
                self.sim.queue(SimCommand::SetExternalForce {
                    link,
                    force,
                    torque,
                });
                self.events.push(Event {
                    time: self.sim.time(),
                    kind: EventKind::Disturbance {
                        link: d.link.clone(),
                        force: d.force,
                        torque: d.torque,
                        on,
                    },
                });
            }
        }
        self.sim.step(self.model);
        for (time, e) in self.sim.take_events() {
            self.events.push(Event {
                time,
                kind: EventKind::Sim(e),
            });
        }
    }
}
