//! The baseline (SPEC §5.5): RRT-Connect (Kuffner & LaValle 2000) in the moving limb's
//! joint space (hip yaw, hip pitch, knee), over the shared validity checker, with random
//! shortcutting of the found path. For reach tasks (`[task.reach]`, `planner =
//! "rrt_connect"`): the same balance shift and release as Method A, then a path from where
//! the limb is to a goal configuration from leg IK of the target, executed on the worm
//! motors with a quintic time scaling; a newly perceived obstacle makes it re-plan from
//! where the limb is commanded.
//!
//! A configuration is valid when the checker finds no joint limit, self-, surface or
//! obstacle collision, the limb keeps `clearance` from every known obstacle, the cup keeps
//! 5 mm from the steel surfaces (`SURFACE_CLEARANCE`, as Method A) and the centre of mass
//! stays within the balance margin (ours, SPEC §2). An edge is valid when every
//! configuration along it is clear of collision and keeps `clearance` (SPEC §5.6): its
//! ends' margins cover the way between them where they exceed half the edge's travel
//! bound, and configurations in between are checked where they do not, down to
//! `kin::motion::MOTION_STEP` of travel of any limb point (`kin::motion::lowest`). The
//! surface margin and the balance line are margins, checked at the configurations.

use super::reach::{self, ReachStage, ReachTask, SURFACE_CLEARANCE};
use super::step::{LimbPath, Polyline, Settle, Step, SwingPath};
use super::{
    Next, Param, PlanEvent, Planner, PlannerKind, Problem, Report, Solution, Telemetry, Termination,
};
use crate::kin;
use crate::kin::check::{KnownObstacle, Moving};
use crate::kin::motion::{lowest, Seek, MARGIN_EPS, MOTION_STEP};
use crate::model::RobotModel;
use crate::plan::param::{declare_params, MIN_EXEC_SPEED, MIN_JOINT_RESOLUTION};
use crate::scenario::limits;
use nalgebra::{Isometry3, Point3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
declare_params! {
    /// Parameters of RRT-Connect (scenario `[task.rrt]`).
    pub struct RrtParams {
        /// Tree extensions before the search gives up.
        max_iterations: usize = 20_000, from 1, to limits::RRT_ITERATIONS;
        /// rad: the largest joint step of one extension.
        step: f64 = 0.1, from MIN_JOINT_RESOLUTION, to 10.0;
        /// rad: the largest joint step between the waypoints of a path the climb's re-plan
        /// densifies (edges themselves are checked on their whole way, see the module).
        resolution: f64 = 0.02, from MIN_JOINT_RESOLUTION, to 10.0;
        /// Random shortcut attempts on the found path.
        shortcut_iterations: usize = 200, from 0, to limits::RRT_ITERATIONS;
        /// m the limb keeps from every known obstacle.
        clearance: f64 = 0.01, from 0.0, to 1.0;
        /// rad/s: peak joint speed of the executed path (as Method A).
        exec_speed: f64 = 0.25, from MIN_EXEC_SPEED, to 10.0;
    }
}

type Q = [f64; 3];

fn dist(a: &Q, b: &Q) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max)
}

/// The space RRT-Connect searches: the moving limb's three joints.
pub struct Space<'a> {
    /// m: how far a configuration is from invalid (> 0: valid): a clearance, changing no
    /// faster than the limb's points move; ≤ 0 for anything else that makes it invalid.
    pub margin: &'a dyn Fn(&Q) -> f64,
    /// m per rad of each joint: the farthest a point it moves can be from its axis
    /// (`kin::motion::MotionBound::lever`).
    pub lever: Q,
}

impl Space<'_> {
    pub fn valid(&self, q: &Q) -> bool {
        (self.margin)(q) > 0.0
    }

    /// Whether the straight joint-space edge from `a` to `b` is valid on its whole way: `b`
    /// valid, and the margin above 0 all along, or, from an `a` already inside the required
    /// clearance (where the limb was when an obstacle appeared), never more than half of
    /// `MOTION_STEP` below `a`'s own.
    pub fn edge_valid(&self, a: &Q, b: &Q) -> bool {
        let (ma, mb) = ((self.margin)(a), (self.margin)(b));
        if mb <= 0.0 || ma == f64::NEG_INFINITY {
            return false;
        }
        let floor = if ma > 0.0 {
            0.0
        } else {
            ma - MOTION_STEP / 2.0
        };
        let travel: f64 = (0..3).map(|k| (b[k] - a[k]).abs() * self.lever[k]).sum();
        let found = lowest(
            ma,
            mb,
            Seek::Above(floor),
            &|s0, s1| (s1 - s0) * travel,
            &mut |u| (self.margin)(&std::array::from_fn(|k| a[k] + (b[k] - a[k]) * u)),
        );
        found.bound > floor
    }
}

struct Tree {
    nodes: Vec<(Q, usize)>,
}

impl Tree {
    fn nearest(&self, q: &Q) -> usize {
        let mut best = 0;
        let mut bd = f64::MAX;
        for (i, (n, _)) in self.nodes.iter().enumerate() {
            let d = (0..3).map(|k| (n[k] - q[k]).powi(2)).sum::<f64>();
            if d < bd {
                bd = d;
                best = i;
            }
        }
        best
    }

    /// Steps from the nearest node toward `q`; Some(index) of the new node.
    fn extend(&mut self, q: &Q, p: &RrtParams, space: &Space) -> Option<usize> {
        let i = self.nearest(q);
        let from = self.nodes[i].0;
        let d = dist(&from, q);
        let to: Q = if d <= p.step {
            *q
        } else {
            std::array::from_fn(|k| from[k] + (q[k] - from[k]) * p.step / d)
        };
        if space.edge_valid(&from, &to) {
            self.nodes.push((to, i));
            Some(self.nodes.len() - 1)
        } else {
            None
        }
    }

    /// Extends toward `q` until it is reached (Some) or blocked (None).
    fn connect(&mut self, q: &Q, p: &RrtParams, space: &Space) -> Option<usize> {
        loop {
            let n = self.extend(q, p, space)?;
            if dist(&self.nodes[n].0, q) < 1e-9 {
                return Some(n);
            }
        }
    }

    fn path_to_root(&self, mut i: usize) -> Vec<Q> {
        let mut v = vec![self.nodes[i].0];
        while i != 0 {
            i = self.nodes[i].1;
            v.push(self.nodes[i].0);
        }
        v
    }
}

/// RRT-Connect from `start` to `goal` in the box [lo, hi]. The path (start first) or None
/// when `max_iterations` or the termination condition ran out.
pub fn rrt_connect(
    start: Q,
    goal: Q,
    bounds: (Q, Q),
    space: &Space,
    p: &RrtParams,
    rng: &mut ChaCha8Rng,
    term: &Termination,
) -> Option<Vec<Q>> {
    if space.edge_valid(&start, &goal) {
        return Some(vec![start, goal]);
    }
    let mut a = Tree {
        nodes: vec![(start, 0)],
    };
    let mut b = Tree {
        nodes: vec![(goal, 0)],
    };
    let mut a_is_start = true;
    for _ in 0..p.max_iterations {
        if term.should_stop() {
            return None;
        }
        let sample: Q = std::array::from_fn(|k| rng.random_range(bounds.0[k]..=bounds.1[k]));
        if let Some(n) = a.extend(&sample, p, space) {
            let q = a.nodes[n].0;
            if let Some(m) = b.connect(&q, p, space) {
                let (from_a, from_b) = (a.path_to_root(n), b.path_to_root(m));
                let mut path: Vec<Q> = from_a.into_iter().rev().collect();
                path.extend(from_b.into_iter().skip(1));
                if !a_is_start {
                    path.reverse();
                }
                return Some(path);
            }
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
    None
}

/// Why [`rrt_connect`] found no path: the budget, or the iterations.
pub fn no_path(p: &RrtParams, term: &Termination) -> String {
    if term.should_stop() {
        "the planning budget ran out".to_string()
    } else {
        format!("no path in {} iterations", p.max_iterations)
    }
}

/// Random shortcutting: join two random points of the path by a straight edge whenever
/// that edge is valid; it ends early (with the path shortened so far) when `term` says.
pub fn shortcut(
    mut path: Vec<Q>,
    iterations: usize,
    space: &Space,
    rng: &mut ChaCha8Rng,
    term: &Termination,
) -> Vec<Q> {
    for _ in 0..iterations {
        if path.len() < 3 || term.should_stop() {
            break;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        if space.edge_valid(&path[i], &path[j]) {
            path.drain(i + 1..j);
        }
    }
    path
}

/// Path length: the sum of the largest joint step of each edge (rad).
pub fn path_length(path: &[Q]) -> f64 {
    path.windows(2).map(|w| dist(&w[0], &w[1])).sum()
}

/// The RRT-Connect planner behind the [`Planner`] trait.
pub struct RrtConnect {
    task: ReachTask,
    params: RrtParams,
    rng: ChaCha8Rng,
    stage: ReachStage,
    known: Vec<KnownObstacle>,
    /// A path is to be searched at the next call (the first, or after a new obstacle).
    replan: bool,
    /// Wall time of each search (s) and the found paths' lengths (rad).
    pub plan_times: Vec<f64>,
    pub path_lengths: Vec<f64>,
}

/// s the limb may take to catch up with the end of its path.
pub const SETTLE_TIMEOUT: f64 = 2.0;

/// deg: the limb has caught up with its path's end within this.
pub const SETTLE_DEG: f64 = 0.5;

impl RrtConnect {
    pub fn new(task: ReachTask, params: RrtParams, seed: u64) -> RrtConnect {
        RrtConnect {
            task,
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
            stage: ReachStage::Prep,
            known: Vec::new(),
            replan: false,
            plan_times: Vec::new(),
            path_lengths: Vec::new(),
        }
    }

    /// Goal configurations: leg IK of the ankle point that puts the cup face on the
    /// target (a few fixed-point steps, the face sits along the shank), every branch.
    fn goals(&self, model: &RobotModel, base: &Isometry3<f64>, q: &[f64]) -> Vec<Q> {
        let limb = &model.limbs[self.task.limb];
        let mut out = Vec::new();
        for branch in 0..4 {
            let mut ankle = self.task.target;
            let mut sol: Option<Q> = None;
            for _ in 0..6 {
                let local = base.inverse_transform_point(&Point3::from(ankle)).coords;
                let Ok(all) = kin::leg_ik_all(model, self.task.limb, &local) else {
                    break;
                };
                let Some(s) = all.get(branch).filter(|s| s.within_limits) else {
                    break;
                };
                let mut qq = q.to_vec();
                for (&j, v) in limb.worm.iter().zip(s.q) {
                    qq[j] = v;
                }
                for &j in &limb.ankle {
                    qq[j] = 0.0;
                }
                let face = kin::cup_face(model, &kin::forward(model, base, &qq), limb.cup_link).0;
                ankle += self.task.target - face;
                sol = Some(s.q);
            }
            if let Some(s) = sol {
                out.push(s);
            }
        }
        out
    }

    /// A path from where the limb is commanded to the goal, shortcut.
    fn plan(&mut self, problem: &Problem, term: &Termination) -> Result<Vec<Q>, String> {
        let model = problem.model;
        let base = problem.plan_base;
        let limb = &model.limbs[self.task.limb];
        let start: Q = limb.worm.map(|j| problem.targets[j]);
        let (checker, env) = (problem.checker, problem.environment);
        let mut q = problem.targets.to_vec();
        for &j in &limb.ankle {
            q[j] = 0.0;
        }
        let task = &self.task;
        let clearance = self.params.clearance;
        let start_face = kin::cup_face(model, &kin::forward(model, &base, &q), limb.cup_link).0;
        let moving = Moving::limb(model, task.limb);
        let margin = |c: &Q| -> f64 {
            let mut qq = q.clone();
            for (&j, v) in limb.worm.iter().zip(c) {
                qq[j] = *v;
            }
            let poses = kin::forward(model, &base, &qq);
            let r = checker.check_moving(&poses, &qq, env, Some(&moving));
            let face = kin::cup_face(model, &poses, limb.cup_link).0;
            let floor_ok = env.planes().iter().all(|(n, pt)| {
                let h = (face - pt).dot(n);
                h >= SURFACE_CLEARANCE.min((start_face - pt).dot(n) - 1e-4)
            });
            let balance_ok = task.support.as_ref().is_none_or(|(line, out, limit)| {
                (kin::center_of_mass(model, &poses) - line[0]).dot(out) <= *limit
            });
            if !(r.valid() && floor_ok && balance_ok) {
                return -1.0;
            }
            // Just at `clearance` is still valid, as before the motion check.
            r.margin.min(r.moving_clearance - clearance + MARGIN_EPS)
        };
        let space = Space {
            margin: &margin,
            lever: limb.worm.map(|j| checker.motion_bound().lever[j]),
        };
        let lo: Q = limb.worm.map(|j| model.joints[j].lower);
        let hi: Q = limb.worm.map(|j| model.joints[j].upper);
        let goals: Vec<Q> = self
            .goals(model, &base, &q)
            .into_iter()
            .filter(|g| space.valid(g))
            .collect();
        let Some(goal) = goals
            .iter()
            .min_by(|a, b| dist(a, &start).total_cmp(&dist(b, &start)))
            .copied()
        else {
            return Err("no valid goal configuration (leg IK of the target)".into());
        };
        let p = self.params;
        let path = rrt_connect(start, goal, (lo, hi), &space, &p, &mut self.rng, term)
            .ok_or_else(|| no_path(&p, term))?;
        Ok(shortcut(
            path,
            p.shortcut_iterations,
            &space,
            &mut self.rng,
            term,
        ))
    }
}

impl Planner for RrtConnect {
    fn kind(&self) -> PlannerKind {
        PlannerKind::RrtConnect
    }

    fn params(&self) -> Vec<Param> {
        self.params.declared()
    }

    /// Checks the target is within the limb's reach; a newly perceived obstacle makes it
    /// re-plan from where the limb is commanded.
    fn solve(&mut self, problem: &Problem, _termination: &Termination) -> Solution {
        self.task.planes = problem.environment.planes().to_vec();
        let names = |v: &[KnownObstacle]| {
            let mut n: Vec<String> = v.iter().map(|o| o.name.clone()).collect();
            n.dedup();
            n
        };
        let changed = names(problem.environment.obstacles()) != names(&self.known);
        // Every place the shared prediction counts a moving obstacle at.
        self.known = problem.environment.places();
        let mut s = reach::check_reach(&self.task, problem);
        if changed && self.stage == ReachStage::Reaching && !self.plan_times.is_empty() {
            self.replan = true;
            s.restart = true;
        }
        s
    }

    fn next(&mut self, problem: &Problem, termination: &Termination, report: &mut Report) -> Next {
        let model = problem.model;
        let obs = problem.start;
        if self.stage == ReachStage::Prep {
            self.stage = ReachStage::Reaching;
            self.replan = true;
            return Next::Steps(reach::prep_steps(&self.task));
        }
        if self.plan_times.is_empty() && self.task.support.is_none() {
            self.task.support = reach::support_line(&self.task, obs);
            report.events.push(PlanEvent::ReachStarted {
                planner: self.kind(),
            });
        }
        if !self.replan {
            let d = reach::measured_distance(model, &self.task, obs);
            if d <= self.task.tolerance {
                report.events.push(PlanEvent::TargetReached { distance: d });
                return Next::Done;
            }
            return Next::Failed(format!("the path ends {:.1} mm from the target", d * 1e3));
        }
        self.replan = false;
        let t0 = std::time::Instant::now();
        let path = match self.plan(problem, termination) {
            Ok(p) => p,
            Err(e) => return Next::Failed(format!("RRT-Connect: {e}")),
        };
        let took = t0.elapsed().as_secs_f64();
        self.plan_times.push(took);
        self.path_lengths.push(path_length(&path));
        report.plan_time = Some(took);
        report.events.push(PlanEvent::PathFound {
            waypoints: path.len(),
            length: path_length(&path),
            millis: took * 1e3,
        });
        report.telemetry.push(Telemetry::CupPath(reach::cup_path(
            model,
            &self.task,
            &problem.plan_base,
            problem.targets,
            &path,
        )));
        let line = Polyline::at_peak_speed(path, self.params.exec_speed, 0.05);
        Next::Steps(vec![Step::Swing {
            limb: self.task.limb,
            path: SwingPath::Joints(LimbPath::Polyline(line)),
            settle: Some(Settle {
                tolerance: SETTLE_DEG.to_radians(),
                timeout: Some(SETTLE_TIMEOUT),
            }),
            approach: None,
        }])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit box with a wall across the middle that leaves a gap near one corner: the
    /// margin is the distance (joint space, rad as m) from the wall.
    fn wall(q: &Q) -> f64 {
        let dx = (q[0] - 0.6).max(0.4 - q[0]);
        let dy = q[1] - 0.8;
        if dx < 0.0 && dy < 0.0 {
            dx.max(dy)
        } else {
            dx.max(0.0).hypot(dy.max(0.0))
        }
    }

    #[test]
    fn rrt_connect_finds_a_valid_path_through_a_gap_and_shortcutting_shortens_it() {
        let p = RrtParams {
            step: 0.05,
            ..RrtParams::default()
        };
        let space = Space {
            margin: &wall,
            lever: [1.0; 3],
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (start, goal) = ([0.1, 0.1, 0.5], [0.9, 0.1, 0.5]);
        let path = rrt_connect(
            start,
            goal,
            ([0.0; 3], [1.0; 3]),
            &space,
            &p,
            &mut rng,
            &Termination::default(),
        )
        .expect("a path exists");
        assert_eq!(path[0], start);
        assert_eq!(*path.last().unwrap(), goal);
        // Every edge clear of the wall, at 1e-4 steps (an independent dense check).
        let clear = |path: &[Q]| {
            path.windows(2).all(|w| {
                (0..=10_000).all(|i| {
                    let u = i as f64 / 1e4;
                    wall(&std::array::from_fn(|k| w[0][k] + (w[1][k] - w[0][k]) * u)) > 0.0
                })
            })
        };
        assert!(clear(&path));
        let before = path_length(&path);
        let short = shortcut(path, 200, &space, &mut rng, &Termination::default());
        assert!(clear(&short));
        assert!(path_length(&short) <= before);
        // Over the wall (q1 ≥ 0.8) and back: at least 1.4 of travel.
        assert!(path_length(&short) >= 1.4, "{}", path_length(&short));
    }

    #[test]
    fn an_edge_whose_ends_are_clear_but_crosses_the_wall_is_refused() {
        let space = Space {
            margin: &wall,
            lever: [1.0; 3],
        };
        let (a, b) = ([0.39, 0.1, 0.5], [0.61, 0.1, 0.5]);
        assert!(space.valid(&a) && space.valid(&b));
        assert!(!space.edge_valid(&a, &b));
    }

    #[test]
    fn rrt_connect_gives_up_when_the_goal_is_walled_off() {
        let p = RrtParams {
            max_iterations: 2_000,
            ..RrtParams::default()
        };
        let sealed = |q: &Q| (0.4 - q[0]).max(q[0] - 0.6);
        let space = Space {
            margin: &sealed,
            lever: [1.0; 3],
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let r = rrt_connect(
            [0.1; 3],
            [0.9, 0.1, 0.1],
            ([0.0; 3], [1.0; 3]),
            &space,
            &p,
            &mut rng,
            &Termination::default(),
        );
        assert!(r.is_none());
    }
}
