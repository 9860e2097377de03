//! One run of a scenario. Each control tick has named stages, in this order:
//! perception (what the planners learn, one latency late) → planner and executor (the
//! steps carried out, re-plans) → commands (queued for the physics) → metrics → observers
//! (a snapshot, never the physics) → physics (the control period's steps: the schedule,
//! the queued commands, rapier). A [`RunState`] holds everything a run needs to go on.

pub mod event;
mod metrics;
pub mod observe;
mod perception;
mod planner;

pub use event::{Event, EventKind};
pub use observe::{
    ClearanceReading, CupReading, NoObserver, ObstacleReading, RunObserver, Snapshot, SurfaceInfo,
    WorldInfo,
};
pub use planner::make_planner;

use crate::exec::{self, CupCommand, ExecConfig, Executor};
use crate::kin::check::{Checker, Environment};
use crate::model::RobotModel;
use crate::plan::config::PlannerConfig;
use crate::plan::{CupView, Observation, Planner, Problem, Status as PlanStatus, Termination};
use crate::scenario::Scenario;
use crate::sim::{JointReading, Sim, SimCommand};
use crate::verdict::{judge, Metrics, Status, Verdict};
use metrics::Meter;
use nalgebra::{Isometry3, Vector3};
use perception::Perception;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// How to run.
#[derive(Clone, Default)]
pub struct RunOptions {
    /// Overrides the scenario's seed.
    pub seed: Option<u64>,
    /// Print progress to stderr.
    pub progress: bool,
    /// Set from outside (e.g. a signal handler) to stop the run early.
    pub stop: Option<Arc<AtomicBool>>,
    /// Wall-clock limit (s): a run still going then ends with the verdict `timeout`.
    pub max_wall: Option<f64>,
    /// Obstacles an operator drops into the running world (a live view's client): taken
    /// at every control tick and spawned at the next physics step.
    pub operator: Option<OperatorInbox>,
}

/// Where an operator's obstacles wait for the next control tick.
pub type OperatorInbox = Arc<std::sync::Mutex<Vec<crate::scenario::ObstacleSpec>>>;

/// What a run produced.
pub struct RunResult {
    pub verdict: Verdict,
    pub metrics: Metrics,
    pub events: Vec<Event>,
    /// Joint angles at every control tick (rad), model joint order.
    pub trajectory: Vec<Vec<f64>>,
    pub seed: u64,
    pub steps: u64,
    /// s of wall-clock time
    pub wall_time: f64,
}

/// Runs a loaded scenario on a loaded model.
pub fn run(model: &RobotModel, sc: &Scenario, opts: &RunOptions) -> RunResult {
    run_observed(model, sc, opts, &mut NoObserver)
}

/// Everything a run needs to go on from one control tick to the next.
pub struct RunState<'m> {
    model: &'m RobotModel,
    sc: Scenario,
    sim: Sim,
    planner: Box<dyn Planner>,
    executor: Executor,
    checker: Checker<'m>,
    /// The steel planes (outward normal, point).
    planes: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// What perception has reported, and the environment built from it.
    perception: Perception,
    environment: Environment,
    /// The obstacles (name, position) the planner last solved for.
    planned_for: Option<Vec<(String, Vector3<f64>)>>,
    meter: Meter,
    events: Vec<Event>,
    trajectory: Vec<Vec<f64>>,
    stopped: Option<Status>,
    up: Vector3<f64>,
    /// The scenario's disturbances: link, first and last physics step (the force is on
    /// from the first step to before the last).
    disturbances: Vec<(usize, u64, u64)>,
}

/// Why a run ends before its duration.
enum Stop {
    /// The task is done and its end state held for `end_after_done`: judged like a run
    /// that went the whole duration.
    TaskHeld,
    /// Interrupted or out of wall time.
    Early(Status),
}

/// What one tick read off the physics (the snapshot's owned parts).
struct Readings {
    /// s
    time: f64,
    link_poses: Vec<Isometry3<f64>>,
    joints: Vec<JointReading>,
    setpoints: Vec<f64>,
    cups: Vec<CupReading>,
    obstacles: Vec<ObstacleReading>,
    clearance: Option<ClearanceReading>,
    views: Vec<CupView>,
    q: Vec<f64>,
    base: Isometry3<f64>,
}

/// Runs a loaded scenario, reporting to `observer` as it goes.
pub fn run_observed(
    model: &RobotModel,
    sc: &Scenario,
    opts: &RunOptions,
    observer: &mut dyn RunObserver,
) -> RunResult {
    let wall = std::time::Instant::now();
    let seed = opts.seed.unwrap_or(sc.seed);
    // The seed is the run's only source of randomness: the GA planners seed their RNG from
    // it, and `[randomize]` draws from it.
    let randomized_model = sc
        .randomize
        .as_ref()
        .map(|_| sc.model_for_seed(model, seed));
    let model = randomized_model.as_ref().unwrap_or(model);
    let mut state = match RunState::new(model, sc.for_seed(seed), seed) {
        Ok(s) => s,
        Err(why) => return RunState::refused(model, sc, seed, why, wall),
    };
    let control_every = (1.0 / (state.sc.sim.dt * state.sc.sim.control_rate)).round() as u64;
    let total_steps = (state.sc.duration / state.sc.sim.dt).round() as u64;
    let mut last_progress = 0u64;
    let mut started = false;
    for step in 0..total_steps {
        if step % control_every == 0 {
            match state.should_stop(opts, &wall) {
                Some(Stop::TaskHeld) => break,
                Some(Stop::Early(s)) => {
                    state.stopped = Some(s);
                    break;
                }
                None => {}
            }
            if let Some(inbox) = &opts.operator {
                let dropped = inbox.lock().map(|mut v| std::mem::take(&mut *v));
                for spec in dropped.unwrap_or_default() {
                    state.sim.queue(SimCommand::AddObstacle(spec));
                }
            }
            let r = state.read();
            state.perceive();
            let out = state.plan(&r, opts);
            if !started {
                started = true;
                let first = state.snapshot(&r, &out);
                observer.start(model, &state.sc, &state.world_info(), &first, seed);
                // An infeasible task stops the run before the robot moves.
                if state.meter.infeasible() {
                    state.emit_pending(observer, opts.progress);
                    break;
                }
            }
            state.command(&out);
            state
                .meter
                .measure(model, &state.sc, &r, &out, &state.checker);
            state.trajectory.push(r.q.clone());
            state.emit_pending(observer, opts.progress);
            observer.tick(model, &state.snapshot(&r, &out));
            if opts.progress && step - last_progress >= (1.0 / state.sc.sim.dt) as u64 {
                last_progress = step;
                say!(
                    "[{:7.3} s] {:5.1}% simulated",
                    state.sim.time(),
                    100.0 * step as f64 / total_steps as f64
                );
            }
        }
        state.physics();
        state.emit_pending(observer, opts.progress);
        if state.sim.diverged().is_some() {
            break;
        }
    }
    state.finish(observer, seed, wall)
}

impl<'m> RunState<'m> {
    fn new(model: &'m RobotModel, sc: Scenario, seed: u64) -> Result<RunState<'m>, String> {
        let cfg = PlannerConfig::of(&sc).map_err(|e| e.to_string())?;
        let steps = |t: f64| (t / sc.sim.dt).round() as u64;
        let disturbances = sc
            .disturbances
            .iter()
            .map(|d| {
                let link = model
                    .link_id(&d.link)
                    .ok_or_else(|| format!("the model has no link '{}'", d.link))?;
                Ok((link, steps(d.start), steps(d.start + d.duration)))
            })
            .collect::<Result<Vec<_>, String>>()?;
        let sim = Sim::new(model, &sc);
        let planner = make_planner(model, &sc, &cfg, seed)?;
        let planes: Vec<_> = sim.surfaces().iter().map(|s| (s.normal, s.point)).collect();
        let up = -Vector3::from(sc.world.gravity).normalize();
        let up = if up.iter().all(|v| v.is_finite()) {
            up
        } else {
            Vector3::z()
        };
        let latency = sc.perception.latency;
        let config = ExecConfig {
            drift_limit: sc.task.drift_limit,
            attach_tolerance: sc.task.attach_tolerance,
        };
        Ok(RunState {
            model,
            meter: Meter::new(&sim),
            environment: Environment::new(planes.clone(), Vec::new()),
            sc,
            sim,
            planner,
            executor: Executor::new(config),
            checker: Checker::new(model),
            planes,
            perception: Perception::new(latency),
            planned_for: None,
            events: Vec::new(),
            trajectory: Vec::new(),
            stopped: None,
            up,
            disturbances,
        })
    }

    /// A run that could not start (a planner that cannot take the task): judged a failure
    /// with the reason, no physics.
    fn refused(
        model: &RobotModel,
        sc: &Scenario,
        seed: u64,
        why: String,
        wall: std::time::Instant,
    ) -> RunResult {
        let _ = model;
        let metrics = Metrics {
            task_failure: Some(why),
            infeasible: true,
            ..Metrics::default()
        };
        RunResult {
            verdict: judge(
                &sc.criteria,
                &metrics,
                sc.sim.dt,
                None,
                Some(Status::Infeasible),
            ),
            metrics,
            events: Vec::new(),
            trajectory: Vec::new(),
            seed,
            steps: 0,
            wall_time: wall.elapsed().as_secs_f64(),
        }
    }

    fn should_stop(&self, opts: &RunOptions, wall: &std::time::Instant) -> Option<Stop> {
        // The task is done and its end state has held long enough: the run ends.
        if let (Some(done), Some(hold)) = (self.meter.task_time(), self.sc.end_after_done) {
            if self.sim.time() >= done + hold - 1e-9 {
                return Some(Stop::TaskHeld);
            }
        }
        if opts
            .stop
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
        {
            return Some(Stop::Early(Status::Interrupted));
        }
        if opts
            .max_wall
            .is_some_and(|m| wall.elapsed().as_secs_f64() > m)
        {
            return Some(Stop::Early(Status::Timeout));
        }
        None
    }

    /// Reads the physics once for this tick.
    fn read(&self) -> Readings {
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
    fn perceive(&mut self) {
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
    fn must_solve(&self) -> bool {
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
    fn plan(&mut self, r: &Readings, opts: &RunOptions) -> exec::Output {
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
        let stop = opts.stop.clone().unwrap_or_default();
        let termination = || {
            Termination::after(std::time::Duration::from_secs_f64(budget))
                .or_cancelled(stop.clone())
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
            let sol = self.planner.solve(&problem, &termination());
            self.events.push(Event {
                time: t,
                kind: EventKind::Planned {
                    planner: self.planner.kind(),
                    status: sol.status,
                    detail: sol.detail.clone(),
                },
            });
            if sol.status == PlanStatus::Infeasible {
                self.meter.fail(format!(
                    "planner {}: infeasible: {}",
                    self.planner.kind(),
                    sol.detail
                ));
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
        let out = self
            .executor
            .tick(self.model, &problem, self.planner.as_mut(), &termination);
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
    fn command(&mut self, out: &exec::Output) {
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
    fn physics(&mut self) {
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

    fn world_info(&self) -> WorldInfo {
        WorldInfo {
            surfaces: self
                .sim
                .surfaces()
                .iter()
                .map(|s| SurfaceInfo {
                    name: s.name.clone(),
                    normal: s.normal,
                    center: s.center,
                    half_extent: s.half_extent,
                })
                .collect(),
            obstacles: self
                .sim
                .obstacles()
                .iter()
                .map(|o| o.spec.clone())
                .collect(),
        }
    }

    fn snapshot<'a>(&'a self, r: &'a Readings, out: &'a exec::Output) -> Snapshot<'a> {
        Snapshot {
            time: self.sim.time(),
            link_poses: &r.link_poses,
            joints: &r.joints,
            setpoints: &r.setpoints,
            cups: &r.cups,
            obstacles: &r.obstacles,
            clearance: r.clearance,
            output: out,
            perceived: self.perception.known(),
        }
    }

    /// Hands the events not yet reported to the observer (and stderr).
    fn emit_pending(&mut self, observer: &mut dyn RunObserver, progress: bool) {
        let from = self.meter.reported_events();
        for e in &self.events[from..] {
            if progress {
                say!("[{:7.3} s] {}", e.time, e.kind);
            }
            observer.event(e);
        }
        self.meter.set_reported_events(self.events.len());
    }

    fn finish(
        self,
        observer: &mut dyn RunObserver,
        seed: u64,
        wall: std::time::Instant,
    ) -> RunResult {
        let stopped = match self.stopped {
            None if self.meter.infeasible() => Some(Status::Infeasible),
            s => s,
        };
        let metrics = self
            .meter
            .finish(self.model, &self.sc, &self.sim, &self.events);
        let verdict = judge(
            &self.sc.criteria,
            &metrics,
            self.sc.sim.dt,
            self.sim.diverged(),
            stopped,
        );
        observer.finish(&verdict, &metrics, self.sim.time());
        RunResult {
            verdict,
            metrics,
            events: self.events,
            trajectory: self.trajectory,
            seed,
            steps: self.sim.steps(),
            wall_time: wall.elapsed().as_secs_f64(),
        }
    }
}
