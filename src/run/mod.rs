//! One run of a scenario. Each control tick has named stages, in this order:
//! perception (what the planners learn, one latency late) → planner and executor (the
//! steps carried out, re-plans) → commands (queued for the physics) → metrics → observers
//! (a snapshot, never the physics) → physics (the control period's steps: the schedule,
//! the queued commands, rapier). A [`RunState`] holds everything a run needs to go on.

mod clock;
pub mod event;
pub mod external;
mod metrics;
pub mod observe;
mod perception;
mod planner;
mod stages;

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
use crate::plan::{
    CupView, FaultKind, Observation, Planner, Problem, Status as PlanStatus, Termination,
};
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
    /// The process's stop flag (SIGINT/SIGTERM), when `stop` only follows it at each
    /// control tick (a log sink's flag): searches inside a tick watch it directly, so a
    /// signal stops a long search within milliseconds.
    pub interrupt: Option<Arc<AtomicBool>>,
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
    /// Every planner call that did work, as the planning clock charged it.
    pub planning_calls: Vec<crate::plan::PlanningCall>,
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
    /// The planner's answers, each said once.
    planned: event::PlannedOnce,
    meter: Meter,
    events: Vec<Event>,
    trajectory: Vec<Vec<f64>>,
    stopped: Option<Status>,
    /// Why the planner broke, if it did.
    fault: Option<String>,
    up: Vector3<f64>,
    /// The scenario's disturbances: link, first and last physics step (the force is on
    /// from the first step to before the last).
    disturbances: Vec<(usize, u64, u64)>,
    /// When `--max-wall` runs out: every search stops then too.
    wall_deadline: Option<std::time::Instant>,
    /// What thinking costs in simulated time.
    clock: clock::Clock,
}

/// Why a run ends before its duration.
enum Stop {
    /// The task is done and its end state held for `end_after_done`, or it failed
    /// `end_after_fail` ago: judged like a run that went the whole duration.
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
    state.wall_deadline = opts
        .max_wall
        .and_then(|m| std::time::Duration::try_from_secs_f64(m).ok())
        .and_then(|m| wall.checked_add(m));
    let control_every = (1.0 / (state.sc.sim.dt * state.sc.sim.control_rate)).round() as u64;
    let total_steps = (state.sc.duration / state.sc.sim.dt).round() as u64;
    let mut last_progress = 0u64;
    let mut started = false;
    let mut last_running = f64::NEG_INFINITY;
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
            // A planner that broke stops the run before its answer is carried out.
            if state.planner_broke() {
                state.emit_pending(observer, opts.progress);
                break;
            }
            state.command(&out);
            state
                .meter
                .measure(model, &state.sc, &r, &out, &state.checker);
            state.trajectory.push(r.q.clone());
            state.emit_pending(observer, opts.progress);
            observer.tick(model, &state.snapshot(&r, &out));
            if let Some(period) = observer.running_period() {
                if r.time - last_running >= period - 1e-9 {
                    last_running = r.time;
                    observer.running(&state.running_verdict(), r.time);
                }
            }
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
    // The planner's last answer held to the end: its count is said once.
    if let Some(e) = state.planned.flush(state.sim.time()) {
        state.events.push(e);
        state.emit_pending(observer, opts.progress);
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
        let clock = clock::Clock::new(sc.planning, 1.0 / sc.sim.control_rate);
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
            planned: event::PlannedOnce::default(),
            events: Vec::new(),
            trajectory: Vec::new(),
            stopped: None,
            fault: None,
            up,
            disturbances,
            wall_deadline: None,
            clock,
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
            planning_calls: Vec::new(),
        }
    }

    fn should_stop(&self, opts: &RunOptions, wall: &std::time::Instant) -> Option<Stop> {
        // The task is done and its end state has held long enough: the run ends.
        if let (Some(done), Some(hold)) = (self.meter.task_time(), self.sc.end_after_done) {
            if self.sim.time() >= done + hold - 1e-9 {
                return Some(Stop::TaskHeld);
            }
        }
        // The task has failed and the run has shown what followed for long enough.
        if let (Some(failed), Some(hold)) = (self.meter.failed_at(), self.sc.end_after_fail) {
            if self.sim.time() >= failed + hold - 1e-9 {
                return Some(Stop::TaskHeld);
            }
        }
        if [&opts.stop, &opts.interrupt]
            .into_iter()
            .flatten()
            .any(|f| f.load(Ordering::Relaxed))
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

    /// The verdict as the criteria stand now (the run goes on).
    fn running_verdict(&self) -> Verdict {
        let metrics = self
            .meter
            .now(self.model, &self.sc, &self.sim, &self.events);
        judge(
            &self.sc.criteria,
            &metrics,
            self.sc.sim.dt,
            self.sim.diverged(),
            None,
        )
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

    /// Whether the planner broke in this tick's calls: the run then stops with the
    /// fault's verdict, the fault an event and the task's failure.
    fn planner_broke(&mut self) -> bool {
        let Some(fault) = self.planner.fault() else {
            return false;
        };
        let t = self.sim.time();
        let planner = self.planner.kind();
        self.meter
            .fail(t, format!("planner {planner}: {}", fault.detail));
        self.stopped = Some(match fault.kind {
            FaultKind::Failed => Status::PlannerFailed,
            FaultKind::Timeout => Status::Timeout,
        });
        self.fault = Some(fault.detail.clone());
        self.events.push(Event {
            time: t,
            kind: EventKind::PlannerFault {
                planner,
                kind: fault.kind,
                detail: fault.detail,
            },
        });
        true
    }

    fn finish(
        mut self,
        observer: &mut dyn RunObserver,
        seed: u64,
        wall: std::time::Instant,
    ) -> RunResult {
        for a in self.planner.finish() {
            observer.attach(&a);
        }
        let stopped = match self.stopped {
            None if self.meter.infeasible() => Some(Status::Infeasible),
            s => s,
        };
        let mut metrics = self
            .meter
            .now(self.model, &self.sc, &self.sim, &self.events);
        let calls = self.clock.calls();
        (metrics.planning_latency_p50, metrics.planning_latency_max) = clock::latency_stats(calls);
        metrics.planning_calls = calls.len();
        let mut verdict = judge(
            &self.sc.criteria,
            &metrics,
            self.sc.sim.dt,
            self.sim.diverged(),
            stopped,
        );
        if let Some(why) = self.fault.take() {
            verdict.reason = Some(why);
        }
        observer.finish(&verdict, &metrics, self.sim.time());
        RunResult {
            verdict,
            metrics,
            events: self.events,
            trajectory: self.trajectory,
            seed,
            steps: self.sim.steps(),
            wall_time: wall.elapsed().as_secs_f64(),
            planning_calls: self.clock.calls().to_vec(),
        }
    }
}
