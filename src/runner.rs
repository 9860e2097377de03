//! One run: schedule → physics step → perception → planner → motor targets and cup
//! commands, with a fixed physics step and a lower control rate; then the verdict.

use crate::kin::check::{Checker, Environment, KnownObstacle};
use crate::model::{JointDrive, RobotModel};
use crate::plan::climb_replan::Avoidance;
use crate::plan::progressive_ga::{ProgressiveGa, ReachTask};
use crate::plan::two_grade::{ClimbMove, TwoGrade};
use crate::plan::{
    script::ScriptPlanner, Command, CupCommand, CupView, Observation, PerceivedObstacle, Planner,
    Problem, Status as PlanStatus, Termination,
};
use crate::scenario::Scenario;
use crate::sim::{CupState, Event, EventKind, Sim};
use crate::verdict::{judge, Metrics, Status, Verdict};

use nalgebra::Vector3;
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
}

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

/// Watches a run from outside: the recorder is one. Called at the start, at every
/// control tick (after the planner's command is applied), for every event, and at the end.
pub trait RunObserver {
    fn start(&mut self, model: &RobotModel, sc: &Scenario, sim: &Sim, seed: u64);
    fn tick(&mut self, tick: &Tick);
    fn event(&mut self, event: &Event);
    fn finish(&mut self, verdict: &Verdict, metrics: &Metrics, time: f64);
}

/// One control tick, as an observer sees it.
pub struct Tick<'a> {
    /// s
    pub time: f64,
    pub model: &'a RobotModel,
    pub sim: &'a Sim,
    /// Measured joint angles (rad), model joint order.
    pub q: &'a [f64],
    pub command: &'a Command,
    pub perceived: &'a [PerceivedObstacle],
}

/// An observer that does nothing.
pub struct NoObserver;

impl RunObserver for NoObserver {
    fn start(&mut self, _: &RobotModel, _: &Scenario, _: &Sim, _: u64) {}
    fn tick(&mut self, _: &Tick) {}
    fn event(&mut self, _: &Event) {}
    fn finish(&mut self, _: &Verdict, _: &Metrics, _: f64) {}
}

/// Wall-clock budget of one solve (s).
pub const PLAN_BUDGET: f64 = 5.0;

/// What the planner may know of the world: the steel surfaces and the perceived obstacles.
fn environment(sim: &Sim, perceived: &[PerceivedObstacle]) -> Environment {
    let planes = sim.surfaces.iter().map(|s| (s.normal, s.point)).collect();
    let obstacles = perceived
        .iter()
        .filter_map(|p| {
            sim.obstacles
                .iter()
                .find(|o| o.spec.name == p.name)
                .map(|o| KnownObstacle {
                    name: p.name.clone(),
                    shape: o.shape(),
                    pose: p.pose,
                })
        })
        .collect();
    Environment::new(planes, obstacles)
}

/// The planner a scenario names.
pub fn make_planner(model: &RobotModel, sc: &Scenario, seed: u64) -> Box<dyn Planner> {
    let reach_task = |r: &crate::scenario::ReachSpec| ReachTask {
        limb: model.limb_id(&r.limb).unwrap_or(0),
        target: Vector3::from(r.target),
        tolerance: r.tolerance,
        balance_margin: r.balance_margin,
        planes: Vec::new(),
        support: None,
    };
    match (sc.task.planner.as_str(), &sc.task.reach) {
        (name @ ("progressive_ga" | "vsga"), Some(r)) => {
            let task = reach_task(r);
            let ga = sc.task.ga.unwrap_or_default();
            if name == "vsga" {
                Box::new(ProgressiveGa::variable_structure(
                    model,
                    task,
                    ga,
                    sc.task.vsga.unwrap_or_default(),
                    seed,
                ))
            } else {
                Box::new(ProgressiveGa::new(model, task, ga, seed))
            }
        }
        ("rrt_connect", Some(r)) => {
            let task = reach_task(r);
            Box::new(crate::plan::rrt_connect::RrtConnect::new(
                model,
                task,
                sc.task.rrt.unwrap_or_default(),
                seed,
            ))
        }
        (name @ ("two_grade" | "progressive_ga" | "vsga" | "rrt_connect"), None) => {
            let moves = sc
                .task
                .climb
                .as_ref()
                .map(|c| {
                    c.moves
                        .iter()
                        .map(|m| ClimbMove {
                            limb: model.limb_id(&m.limb).unwrap_or(0),
                            target: Vector3::from(m.target),
                        })
                        .collect()
                })
                .unwrap_or_default();
            let mut params = sc.task.two_grade.unwrap_or_default();
            let ga = sc.task.ga.unwrap_or_default();
            let avoidance = match name {
                "rrt_connect" => Avoidance::Rrt(sc.task.rrt.unwrap_or_default()),
                "progressive_ga" => Avoidance::Ga { ga, vs: None },
                "vsga" => Avoidance::Ga {
                    ga,
                    vs: Some(sc.task.vsga.unwrap_or_default()),
                },
                _ => Avoidance::Compliance,
            };
            if avoidance != Avoidance::Compliance {
                return Box::new(TwoGrade::with_avoidance(moves, params, avoidance, seed));
            }
            if sc.task.compliance.as_ref().is_some_and(|c| !c.enabled) {
                params.compliance = false;
            }
            Box::new(TwoGrade::new(
                moves,
                params,
                sc.compliance_rules.clone(),
                seed,
            ))
        }
        // Validation admits only the planners listed here.
        _ => Box::new(ScriptPlanner::new(sc.task.step.clone())),
    }
}

/// Runs a loaded scenario on a loaded model.
pub fn run(model: &RobotModel, sc: &Scenario, opts: &RunOptions) -> RunResult {
    run_observed(model, sc, opts, &mut NoObserver)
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
    // The seed is the run's only source of randomness: the GA planners seed their RNG from it.
    let seeded = sc.for_seed(seed);
    let randomized_model = sc
        .randomize
        .as_ref()
        .map(|_| sc.model_for_seed(model, seed));
    let model = randomized_model.as_ref().unwrap_or(model);
    let sc = &seeded;
    let mut sim = Sim::new(model, sc);
    let mut planner = make_planner(model, sc, seed);
    let control_every = (1.0 / (sc.sim.dt * sc.sim.control_rate)).round() as u64;
    let total_steps = (sc.duration / sc.sim.dt).round() as u64;
    let up = -Vector3::from(sc.world.gravity).normalize();
    let start_anchor: Vec<Option<Vector3<f64>>> = sim.cups.iter().map(|c| c.attached_at).collect();

    let mut metrics = Metrics {
        reach_distance: f64::INFINITY,
        min_clearance: f64::INFINITY,
        min_surface_gap: f64::INFINITY,
        ..Metrics::default()
    };
    let mut events: Vec<Event> = Vec::new();
    let mut trajectory = Vec::new();
    let mut perceived: Vec<PerceivedObstacle> = Vec::new();
    let mut q = vec![0.0; model.joints.len()];
    let mut stopped = None;
    let mut last_progress = 0u64;
    let mut notified = 0usize;
    let checker = Checker::new(model);
    let static_env = environment(&sim, &[]);
    let non_cup_links: Vec<(usize, ())> = (0..model.links.len())
        .filter(|l| {
            !model.links[*l].collision.is_empty() && !model.limbs.iter().any(|b| b.cup_link == *l)
        })
        .map(|l| (l, ()))
        .collect();
    let mut planned_for: Vec<String> = Vec::new();
    let mut prev_reach: Option<(Vector3<f64>, Vec<f64>)> = None;
    observer.start(model, sc, &sim, seed);

    for step in 0..total_steps {
        if step % control_every == 0 {
            // The task is done and its end state has held long enough: the run ends.
            if let (Some(done), Some(hold)) = (metrics.task_time, sc.end_after_done) {
                if sim.time() >= done + hold - 1e-9 {
                    break;
                }
            }
            if let Some(flag) = &opts.stop {
                if flag.load(Ordering::Relaxed) {
                    stopped = Some(Status::Interrupted);
                    break;
                }
            }
            if opts
                .max_wall
                .is_some_and(|m| wall.elapsed().as_secs_f64() > m)
            {
                stopped = Some(Status::Timeout);
                break;
            }
            sim.update_cups(model);
            let t = sim.time();
            for (j, qj) in q.iter_mut().enumerate() {
                *qj = sim.joint(model, j).q;
            }
            // Perception: an obstacle is known `latency` s after it appeared.
            for o in &sim.obstacles {
                if let (Some(at), Some(_)) = (o.spawned_at, o.body) {
                    if t + 1e-9 >= at + sc.perception.latency
                        && !perceived.iter().any(|p| p.name == o.spec.name)
                    {
                        perceived.push(PerceivedObstacle {
                            name: o.spec.name.clone(),
                            pose: o.pose_at(t),
                        });
                        let e = Event {
                            time: t,
                            kind: EventKind::ObstaclePerceived {
                                name: o.spec.name.clone(),
                            },
                        };
                        if opts.progress {
                            eprintln!("[{t:7.3} s] {}", e.kind);
                        }
                        events.push(e);
                    }
                }
            }
            perceived.retain(|p| {
                sim.obstacles
                    .iter()
                    .any(|o| o.spec.name == p.name && o.body.is_some())
            });
            let cups: Vec<CupView> = sim
                .cups
                .iter()
                .enumerate()
                .map(|(li, c)| {
                    let (face, _) = sim.cup_face(model, li);
                    let normal = match c.state {
                        CupState::Attached { surface, .. } => Some(sim.surfaces[surface].normal),
                        _ => None,
                    };
                    let ankle = sim.link_pose(model.limbs[li].cup_link).translation.vector;
                    CupView {
                        state: c.state.name(),
                        face,
                        ankle,
                        anchor: c.attached_at,
                        anchor_ankle: c.ankle_at,
                        normal,
                        waiting: match c.state {
                            CupState::Armed => sim.attach_check(model, li).err(),
                            _ => None,
                        },
                    }
                })
                .collect();
            let base = sim.base_pose(model);
            let known: Vec<&str> = perceived.iter().map(|p| p.name.as_str()).collect();
            let replan = step == 0 || known != planned_for;
            let obs = Observation {
                time: t,
                base,
                q: &q,
                cups: &cups,
                obstacles: &perceived,
                up,
            };
            if replan {
                planned_for = perceived.iter().map(|p| p.name.clone()).collect();
                let env = environment(&sim, &perceived);
                let problem = Problem {
                    model,
                    checker: &checker,
                    environment: &env,
                    start: &obs,
                };
                let term = Termination::after(std::time::Duration::from_secs_f64(PLAN_BUDGET))
                    .or_cancelled(opts.stop.clone().unwrap_or_default());
                let sol = planner.solve(&problem, &term);
                let e = Event {
                    time: t,
                    kind: EventKind::Planned {
                        planner: planner.name().to_string(),
                        status: format!("{:?}", sol.status).to_lowercase(),
                        detail: sol.detail.clone(),
                    },
                };
                if opts.progress {
                    eprintln!("[{t:7.3} s] {}", e.kind);
                }
                events.push(e);
                if matches!(sol.status, PlanStatus::Infeasible) && metrics.task_failure.is_none() {
                    metrics.task_failure = Some(format!(
                        "planner {}: infeasible: {}",
                        planner.name(),
                        sol.detail
                    ));
                }
            }
            let cmd: Command = planner.tick(model, &obs);
            let tick_cmd = cmd.clone();
            if let Some(pb) = cmd.planned_base {
                let d = (base.translation.vector - pb.translation.vector).norm();
                metrics.max_body_drift = metrics.max_body_drift.max(d);
            }
            for (j, jt) in model.joints.iter().enumerate() {
                if jt.drive == JointDrive::Worm {
                    let e = (q[j] - sim.servos[j].setpoint).abs();
                    if e > metrics.max_tracking_error {
                        metrics.max_tracking_error = e;
                        metrics.worst_joint = jt.name.clone();
                    }
                }
            }
            if let Some(r) = &sc.criteria.cup_reaches {
                let li = model.limb_id(&r.limb).unwrap_or(0);
                let face = sim.cup_face(model, li).0;
                let d = (face - Vector3::from(r.target)).norm();
                metrics.reach_distance = metrics.reach_distance.min(d);
                if d <= r.tolerance && metrics.reach_time.is_none() {
                    metrics.reach_time = Some(t);
                }
                if let Some((pf, pq)) = &prev_reach {
                    metrics.cup_path_length += (face - pf).norm();
                    metrics.joint_travel += model.limbs[li]
                        .worm
                        .iter()
                        .map(|&j| (q[j] - pq[j]).abs())
                        .sum::<f64>();
                }
                prev_reach = Some((face, q.clone()));
            }
            for (j, jt) in model.joints.iter().enumerate() {
                if jt.drive == JointDrive::Worm {
                    let excess = (jt.lower - q[j]).max(q[j] - jt.upper);
                    if excess > metrics.limit_excess {
                        metrics.limit_excess = excess;
                        metrics.limit_joint = jt.name.clone();
                    }
                }
            }
            if sc.criteria.surface_clearance.is_some() {
                let poses = sim.link_poses();
                for (l, _) in non_cup_links.iter() {
                    let g = checker.surface_gap(&poses, &[*l], &static_env);
                    if g < metrics.min_surface_gap {
                        metrics.min_surface_gap = g;
                        metrics.min_surface_gap_link = model.links[*l].name.clone();
                    }
                }
            }
            if sc.criteria.no_collision.is_some() || sc.criteria.min_clearance.is_some() {
                if let Some((d, link, _)) = sim.clearance(model) {
                    if d < metrics.min_clearance {
                        metrics.min_clearance = d;
                        metrics.min_clearance_link = model.links[link].name.clone();
                    }
                }
            }
            sim.command_worms(model, &cmd.worm_targets);
            for c in &cmd.cups {
                match *c {
                    CupCommand::Arm(l) => sim.arm_cup(l),
                    CupCommand::Release(l) => sim.release_cup(model, l),
                }
            }
            if let Some(pt) = cmd.plan_time {
                metrics.plan_times.push(pt);
            }
            if let Some(p) = &cmd.phase {
                if p.contains("oscillation detected") {
                    metrics.oscillations += 1;
                }
                let e = Event {
                    time: t,
                    kind: EventKind::Phase { label: p.clone() },
                };
                if opts.progress {
                    eprintln!("[{t:7.3} s] {}", e.kind);
                }
                events.push(e);
            }
            metrics.task_complete = cmd.done;
            if cmd.done && metrics.task_time.is_none() {
                metrics.task_time = Some(t);
            }
            if cmd.failed.is_some() && metrics.task_failure.is_none() {
                metrics.task_failure = cmd.failed.clone();
            }
            trajectory.push(q.clone());
            for e in &events[notified..] {
                observer.event(e);
            }
            observer.tick(&Tick {
                time: t,
                model,
                sim: &sim,
                q: &q,
                command: &tick_cmd,
                perceived: &perceived,
            });
            if opts.progress && step - last_progress >= (1.0 / sc.sim.dt) as u64 {
                last_progress = step;
                eprintln!(
                    "[{t:7.3} s] {:5.1}% simulated",
                    100.0 * step as f64 / total_steps as f64
                );
            }
        }
        sim.step(model);
        for e in sim.events.drain(..) {
            if opts.progress {
                eprintln!("[{:7.3} s] {}", e.time, e.kind);
            }
            observer.event(&e);
            events.push(e);
        }
        notified = events.len();
        if sim.diverged.is_some() {
            break;
        }
    }

    metrics.sim_time = sim.time();
    metrics.peak_cup_loads = sim
        .cups
        .iter()
        .map(|c| (c.limb.clone(), c.peak.pull, c.peak.shear, c.peak.peel))
        .collect();
    for e in &events {
        if let EventKind::CupLost {
            limb, kind, load, ..
        } = &e.kind
        {
            metrics
                .cups_lost
                .push((limb.clone(), kind.name().to_string(), *load, e.time));
        }
        if let EventKind::WormStalled { joint, .. } = &e.kind {
            metrics.stalls.push(format!("{joint} at {:.3} s", e.time));
        }
    }
    for c in sc.criteria.cup_on.iter().flatten() {
        let li = model.limb_id(&c.limb).unwrap_or(0);
        let (surface, d) = match sim.cups[li].state {
            CupState::Attached { surface, .. } => (
                Some(sim.surfaces[surface].name.clone()),
                (sim.cup_face(model, li).0 - Vector3::from(c.target)).norm(),
            ),
            _ => (None, f64::NAN),
        };
        metrics.cup_on.push((c.limb.clone(), surface, d));
    }
    for c in sc.criteria.cup_at.iter().flatten() {
        let li = model.limb_id(&c.limb).unwrap_or(0);
        let err = match (
            sim.cups[li].state,
            sim.cups[li].attached_at,
            start_anchor[li],
        ) {
            (CupState::Attached { .. }, Some(now), Some(start)) => {
                (now - (start + Vector3::from(c.offset))).norm()
            }
            _ => f64::NAN,
        };
        metrics.cup_at_error.push((c.limb.clone(), err));
    }
    let end = sim.time();
    for o in &sim.obstacles {
        let check = |scheduled: f64, actual: Option<f64>, m: &mut Metrics| {
            if scheduled < end - sc.sim.dt {
                match actual {
                    Some(a) => m.schedule_error = m.schedule_error.max((a - scheduled).abs()),
                    None => m.schedule_missed += 1,
                }
            }
        };
        check(o.spec.spawn, o.spawned_at, &mut metrics);
        if let Some(d) = o.spec.despawn {
            check(d, o.despawned_at, &mut metrics);
        }
    }
    let verdict = judge(
        &sc.criteria,
        &metrics,
        sc.sim.dt,
        sim.diverged.as_deref(),
        stopped,
    );
    observer.finish(&verdict, &metrics, sim.time());
    RunResult {
        verdict,
        metrics,
        events,
        trajectory,
        seed,
        steps: sim.steps,
        wall_time: wall.elapsed().as_secs_f64(),
    }
}
