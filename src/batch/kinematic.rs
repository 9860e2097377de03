//! A reach run on the model alone (`trilimb compare --kinematic`): the scenario's planner
//! and the real step executor, tick by tick at the control rate, with the physics
//! replaced by ideal tracking (the measured joints are the commanded ones, the holding
//! cups hold wherever the plan puts the body, a released cup is free at once). Obstacles
//! appear and vanish on the scenario's schedule (with the seed's jitter and `[randomize]`
//! draws) and are perceived one latency late, as in a physical run.
//!
//! What it judges: the task's cup reaches its target (the planner's `TargetReached`)
//! within the scenario's duration, and no link of the robot touches an obstacle that is
//! there (the real schedule, perceived or not) or breaks a joint limit on the way. What it
//! cannot judge: cup loads (no cup is ever lost) and anything dynamic. It exists for the
//! GA ablations, where stance-cup physics must not decide the result and 200 physical
//! runs per variant do not fit.

use crate::exec::{CupCommand, ExecConfig, Executor};
use crate::kin;
use crate::kin::check::{Checker, Environment, KnownObstacle};
use crate::model::RobotModel;
use crate::plan::config::PlannerConfig;
use crate::plan::{CupMode, CupView, Observation, PlanEvent, Planner, Problem, Termination};
use crate::scenario::Scenario;
use crate::sim::Sim;
use nalgebra::{Isometry3, Vector3};

/// The outcome of one kinematic run.
#[derive(Debug, Clone)]
pub struct KinematicRun {
    /// Reached, no obstacle touched, no joint limit broken.
    pub passed: bool,
    /// s (simulated) when the cup was within its tolerance.
    pub reach_time: Option<f64>,
    /// m: the smallest robot–obstacle clearance over the run (infinite: no obstacle).
    pub min_clearance: f64,
    /// Why it failed, in words (None when it passed).
    pub failure: Option<String>,
    /// Every planner event with its time (s).
    pub events: Vec<(f64, PlanEvent)>,
    /// Wall time (s) of each search.
    pub plan_times: Vec<f64>,
    /// m the task's cup face travelled; rad of joint travel of its limb.
    pub cup_path_length: f64,
    pub joint_travel: f64,
    /// The task's cup face every tenth of a second (s, world m).
    pub cup_trace: Vec<(f64, Vector3<f64>)>,
}

/// The cups as the planners see them: the holding ones where they were put down, the
/// free ones where the joints put them.
fn views(
    model: &RobotModel,
    poses: &[Isometry3<f64>],
    modes: &[CupMode],
    anchors: &[(Vector3<f64>, Vector3<f64>)],
    up: &Vector3<f64>,
) -> Vec<CupView> {
    (0..model.limbs.len())
        .map(|l| {
            let holding = modes[l].holding();
            let (face, _) = kin::cup_face(model, poses, model.limbs[l].cup_link);
            CupView {
                mode: modes[l],
                face: if holding { anchors[l].0 } else { face },
                ankle: if holding {
                    anchors[l].1
                } else {
                    poses[model.limbs[l].cup_link].translation.vector
                },
                anchor: holding.then_some(anchors[l].0),
                anchor_ankle: holding.then_some(anchors[l].1),
                normal: holding.then_some(*up),
                waiting: None,
            }
        })
        .collect()
}

/// The planning problem of this tick: the executor's plan base and `targets`.
fn problem<'a>(
    model: &'a RobotModel,
    checker: &'a Checker<'a>,
    environment: &'a Environment,
    obs: &'a Observation<'a>,
    executor: &Executor,
    targets: &'a [f64],
) -> Problem<'a> {
    Problem {
        model,
        checker,
        environment,
        start: obs,
        plan_base: executor.plan_base(obs),
        targets,
    }
}

/// Runs `sc` (a reach task) with `seed` and the planner of `cfg` on the model alone.
pub fn run_kinematic(
    model: &RobotModel,
    sc: &Scenario,
    cfg: &PlannerConfig,
    seed: u64,
) -> Result<KinematicRun, String> {
    let sc = sc.for_seed(seed);
    let model = &sc.model_for_seed(model, seed);
    let Some(reach) = &sc.task.reach else {
        return Err("the kinematic mode needs a reach task ([task.reach])".into());
    };
    if sc
        .obstacles
        .iter()
        .any(|o| o.mass.is_some() || !o.path.is_empty())
    {
        return Err("the kinematic mode takes static obstacles only".into());
    }
    let mut planner: Box<dyn Planner> = crate::run::make_planner(model, &sc, cfg, seed)?;
    let limb = model
        .limb_id(&reach.limb)
        .ok_or_else(|| format!("no limb '{}'", reach.limb))?;
    let target = Vector3::from(reach.target);
    // The world's surfaces and the obstacles' geometry, as the physical run has them.
    let sim = Sim::new(model, &sc);
    let planes: Vec<(Vector3<f64>, Vector3<f64>)> =
        sim.surfaces().iter().map(|s| (s.normal, s.point)).collect();
    let obstacle_at = |i: usize| -> KnownObstacle {
        let o = &sim.obstacles()[i];
        KnownObstacle {
            name: o.spec.name.clone(),
            shape: o.shape(),
            pose: o.shape_pose(&o.pose_at(o.spec.spawn)),
            velocity: Vector3::zeros(),
        }
    };
    let present = |i: usize, t: f64| {
        let s = &sim.obstacles()[i].spec;
        t + 1e-9 >= s.spawn && s.despawn.is_none_or(|d| t < d)
    };
    let up = Vector3::z();
    let checker = Checker::new(model);
    let (mut base, mut q) = kin::start_pose(model, &sc.robot);
    let attached = sc.attached();
    let mut modes: Vec<CupMode> = model
        .limbs
        .iter()
        .map(|l| {
            if attached.contains(&l.name) {
                CupMode::Attached
            } else {
                CupMode::Free
            }
        })
        .collect();
    let poses0 = kin::forward(model, &base, &q);
    let anchors: Vec<(Vector3<f64>, Vector3<f64>)> = model
        .limbs
        .iter()
        .map(|l| {
            let face = kin::cup_face(model, &poses0, l.cup_link).0;
            (face, poses0[l.cup_link].translation.vector)
        })
        .collect();
    let cup_rot: Vec<_> = model
        .limbs
        .iter()
        .map(|l| poses0[l.cup_link].rotation)
        .collect();
    let mut executor = Executor::new(ExecConfig {
        drift_limit: sc.task.drift_limit,
        attach_tolerance: sc.task.attach_tolerance,
    });
    let dt = 1.0 / sc.sim.control_rate;
    let steps = (sc.duration / dt).round() as u64;
    let latency = sc.perception.latency;
    let mut known_names: Option<Vec<String>> = None;
    let mut environment = Environment::new(planes.clone(), Vec::new());
    let mut out = KinematicRun {
        passed: false,
        reach_time: None,
        min_clearance: f64::INFINITY,
        failure: None,
        events: Vec::new(),
        plan_times: Vec::new(),
        cup_path_length: 0.0,
        joint_travel: 0.0,
        cup_trace: Vec::new(),
    };
    let mut last_face: Option<Vector3<f64>> = None;
    let budget = sc.task.plan_budget;
    let termination = || Termination::after(std::time::Duration::from_secs_f64(budget));
    for k in 0..=steps {
        let t = k as f64 * dt;
        // Perception: what is known now (one latency late).
        let known: Vec<KnownObstacle> = (0..sim.obstacles().len())
            .filter(|&i| present(i, t - latency))
            .map(obstacle_at)
            .collect();
        let names: Vec<String> = known.iter().map(|o| o.name.clone()).collect();
        let poses = kin::forward(model, &base, &q);
        let cups = views(model, &poses, &modes, &anchors, &up);
        let obs = Observation {
            time: t,
            base,
            q: &q,
            cups: &cups,
            obstacles: &known,
            up,
        };
        if known_names.as_ref() != Some(&names) {
            environment = Environment::new(planes.clone(), known.clone());
            let targets = executor.targets(&obs);
            let problem = problem(model, &checker, &environment, &obs, &executor, targets);
            let sol = planner.solve(&problem, &termination());
            if sol.status == crate::plan::Status::Infeasible {
                out.failure = Some(format!("infeasible: {}", sol.detail));
                return Ok(out);
            }
            if sol.restart {
                executor.restart();
            }
            known_names = Some(names);
        }
        let targets = executor.targets(&obs).to_vec();
        let problem = problem(model, &checker, &environment, &obs, &executor, &targets);
        let o = executor.tick(model, &problem, planner.as_mut(), &termination);
        if let Some(pt) = o.report.plan_time {
            out.plan_times.push(pt);
        }
        for e in &o.report.events {
            if let PlanEvent::TargetReached { .. } = e {
                out.reach_time.get_or_insert(t);
            }
            out.events.push((t, e.clone()));
        }
        for c in &o.cups {
            match *c {
                CupCommand::Release(l) => modes[l] = CupMode::Free,
                CupCommand::Arm(l) => modes[l] = CupMode::Attached,
            }
        }
        // Ideal tracking: the body where the plan holds it, the worm joints at their
        // targets, the holding ankles where they keep the cups, a free ankle sprung to 0.
        let before = q.clone();
        if let Some(b) = o.planned_base {
            base = b;
        }
        for lm in &model.limbs {
            for &j in &lm.worm {
                q[j] = o.targets[j];
            }
        }
        for (l, lm) in model.limbs.iter().enumerate() {
            for &j in &lm.ankle {
                q[j] = 0.0;
            }
            if modes[l].holding() {
                let p = kin::forward(model, &base, &q);
                let a = kin::ankle_angles(model, l, &p, &cup_rot[l]);
                for (&j, v) in lm.ankle.iter().zip(a) {
                    q[j] = v;
                }
            }
        }
        out.joint_travel += model.limbs[limb]
            .worm
            .iter()
            .map(|&j| (q[j] - before[j]).abs())
            .sum::<f64>();
        // Judged against what is really there.
        let real: Vec<KnownObstacle> = (0..sim.obstacles().len())
            .filter(|&i| present(i, t))
            .map(obstacle_at)
            .collect();
        let poses = kin::forward(model, &base, &q);
        let face = kin::cup_face(model, &poses, model.limbs[limb].cup_link).0;
        if let Some(f) = last_face {
            out.cup_path_length += (face - f).norm();
        }
        last_face = Some(face);
        if k % ((0.1 / dt).round() as u64).max(1) == 0 {
            out.cup_trace.push((t, face));
        }
        let report = checker.check_poses(&poses, &q, &Environment::new(Vec::new(), real));
        if let Some(c) = report.clearance {
            out.min_clearance = out.min_clearance.min(c.distance.max(0.0));
        }
        if !report.obstacle_collisions.is_empty() {
            out.min_clearance = 0.0;
            out.failure = Some(format!("the robot touched an obstacle at {t:.2} s"));
            return Ok(out);
        }
        if !report.joint_limits.is_empty() {
            out.failure = Some(format!("a joint limit was broken at {t:.2} s"));
            return Ok(out);
        }
        if let Some(why) = executor.failed() {
            out.failure = Some(why.to_string());
            return Ok(out);
        }
        if executor.done() {
            let d = (face - target).norm();
            out.passed = out.reach_time.is_some() && d <= reach.tolerance + 1e-9;
            if !out.passed {
                out.failure = Some(format!("done {:.1} mm from the target", d * 1e3));
            }
            return Ok(out);
        }
    }
    out.failure = Some(format!("not reached in {} s", sc.duration));
    Ok(out)
}
