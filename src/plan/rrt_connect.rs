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
//! configuration along it at `resolution` is.

use super::progressive_ga::{
    arc_lengths, polyline_at, reach_prep, support_line, ReachTask, SURFACE_CLEARANCE,
};
use super::script::ScriptPlanner;
use super::{Command, Observation, Param, Planner, Problem, Solution, Status, Termination};
use crate::kin;
use crate::kin::check::{Checker, Environment, KnownObstacle};
use crate::model::RobotModel;
use nalgebra::{Isometry3, Point3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Parameters of RRT-Connect (scenario `[task.rrt]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RrtParams {
    /// Tree extensions before the search gives up.
    pub max_iterations: usize,
    /// rad: the largest joint step of one extension.
    pub step: f64,
    /// rad: edges are checked at this joint resolution.
    pub resolution: f64,
    /// Random shortcut attempts on the found path.
    pub shortcut_iterations: usize,
    /// m the limb keeps from every known obstacle.
    pub clearance: f64,
    /// rad/s: peak joint speed of the executed path (as Method A).
    pub exec_speed: f64,
}

impl Default for RrtParams {
    fn default() -> Self {
        RrtParams {
            max_iterations: 20_000,
            step: 0.1,
            resolution: 0.02,
            shortcut_iterations: 200,
            clearance: 0.01,
            exec_speed: 0.25,
        }
    }
}

type Q = [f64; 3];

fn dist(a: &Q, b: &Q) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f64::max)
}

/// Whether the straight joint-space edge from `a` to `b` is valid at `resolution`.
pub fn edge_valid(a: &Q, b: &Q, resolution: f64, valid: &dyn Fn(&Q) -> bool) -> bool {
    let n = (dist(a, b) / resolution.max(1e-6)).ceil().max(1.0) as usize;
    (1..=n).all(|i| {
        let u = i as f64 / n as f64;
        valid(&std::array::from_fn(|k| a[k] + (b[k] - a[k]) * u))
    })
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
    fn extend(&mut self, q: &Q, p: &RrtParams, valid: &dyn Fn(&Q) -> bool) -> Option<usize> {
        let i = self.nearest(q);
        let from = self.nodes[i].0;
        let d = dist(&from, q);
        let to: Q = if d <= p.step {
            *q
        } else {
            std::array::from_fn(|k| from[k] + (q[k] - from[k]) * p.step / d)
        };
        if valid(&to) && edge_valid(&from, &to, p.resolution, valid) {
            self.nodes.push((to, i));
            Some(self.nodes.len() - 1)
        } else {
            None
        }
    }

    /// Extends toward `q` until it is reached (Some) or blocked (None).
    fn connect(&mut self, q: &Q, p: &RrtParams, valid: &dyn Fn(&Q) -> bool) -> Option<usize> {
        loop {
            let n = self.extend(q, p, valid)?;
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
    valid: &dyn Fn(&Q) -> bool,
    p: &RrtParams,
    rng: &mut ChaCha8Rng,
    term: &Termination,
) -> Option<Vec<Q>> {
    if edge_valid(&start, &goal, p.resolution, valid) {
        return Some(vec![start, goal]);
    }
    let mut a = Tree {
        nodes: vec![(start, 0)],
    };
    let mut b = Tree {
        nodes: vec![(goal, 0)],
    };
    let mut a_is_start = true;
    for it in 0..p.max_iterations {
        if it % 64 == 0 && term.should_stop() {
            return None;
        }
        let sample: Q = std::array::from_fn(|k| rng.random_range(bounds.0[k]..=bounds.1[k]));
        if let Some(n) = a.extend(&sample, p, valid) {
            let q = a.nodes[n].0;
            if let Some(m) = b.connect(&q, p, valid) {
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

/// Random shortcutting: join two random points of the path by a straight edge whenever
/// that edge is valid.
pub fn shortcut(
    mut path: Vec<Q>,
    iterations: usize,
    resolution: f64,
    valid: &dyn Fn(&Q) -> bool,
    rng: &mut ChaCha8Rng,
) -> Vec<Q> {
    for _ in 0..iterations {
        if path.len() < 3 {
            break;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        if edge_valid(&path[i], &path[j], resolution, valid) {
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
    prep: ScriptPlanner,
    prepared: bool,
    base: Option<Isometry3<f64>>,
    targets: Vec<f64>,
    known: Vec<KnownObstacle>,
    replan: bool,
    path: Vec<Q>,
    arc: Vec<f64>,
    start_time: f64,
    duration: f64,
    done: bool,
    failed: Option<String>,
    /// Wall time of each search (s) and the found paths' lengths (rad).
    pub plan_times: Vec<f64>,
    pub path_lengths: Vec<f64>,
}

impl RrtConnect {
    pub fn new(model: &RobotModel, task: ReachTask, params: RrtParams, seed: u64) -> RrtConnect {
        let prep = reach_prep(model, &task);
        RrtConnect {
            task,
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
            prep,
            prepared: false,
            base: None,
            targets: Vec::new(),
            known: Vec::new(),
            replan: false,
            path: Vec::new(),
            arc: Vec::new(),
            start_time: 0.0,
            duration: 0.0,
            done: false,
            failed: None,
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

    fn plan(&mut self, model: &RobotModel) -> Result<(), String> {
        let t0 = std::time::Instant::now();
        let base = self.base.ok_or("no body pose")?;
        let limb = &model.limbs[self.task.limb];
        let start: Q = limb.worm.map(|j| self.targets[j]);
        let checker = Checker::new(model);
        let env = Environment::new(self.task.planes.clone(), self.known.clone());
        let mut q = self.targets.clone();
        for &j in &limb.ankle {
            q[j] = 0.0;
        }
        let task = &self.task;
        let clearance = self.params.clearance;
        let start_face = kin::cup_face(model, &kin::forward(model, &base, &q), limb.cup_link).0;
        let valid = |c: &Q| -> bool {
            let mut qq = q.clone();
            for (&j, v) in limb.worm.iter().zip(c) {
                qq[j] = *v;
            }
            let poses = kin::forward(model, &base, &qq);
            let r = checker.check_poses(&poses, &qq, &env);
            if !r.valid() || r.clearance.is_some_and(|c| c.distance < clearance) {
                return false;
            }
            let face = kin::cup_face(model, &poses, limb.cup_link).0;
            let floor_ok = task.planes.iter().all(|(n, pt)| {
                let h = (face - pt).dot(n);
                h >= SURFACE_CLEARANCE.min((start_face - pt).dot(n) - 1e-4)
            });
            let balance_ok = task.support.as_ref().is_none_or(|(line, out, limit)| {
                (kin::center_of_mass(model, &poses) - line[0]).dot(out) <= *limit
            });
            floor_ok && balance_ok
        };
        let lo: Q = limb.worm.map(|j| model.joints[j].lower);
        let hi: Q = limb.worm.map(|j| model.joints[j].upper);
        let goals: Vec<Q> = self
            .goals(model, &base, &q)
            .into_iter()
            .filter(|g| valid(g))
            .collect();
        let Some(goal) = goals
            .iter()
            .min_by(|a, b| dist(a, &start).total_cmp(&dist(b, &start)))
            .copied()
        else {
            return Err("no valid goal configuration (leg IK of the target)".into());
        };
        let term = Termination::after(std::time::Duration::from_secs(5));
        let p = self.params;
        let path = rrt_connect(start, goal, (lo, hi), &valid, &p, &mut self.rng, &term)
            .ok_or_else(|| format!("no path in {} iterations", p.max_iterations))?;
        let path = shortcut(
            path,
            p.shortcut_iterations,
            p.resolution,
            &valid,
            &mut self.rng,
        );
        self.path_lengths.push(path_length(&path));
        self.arc = arc_lengths(&path);
        self.duration = (1.875 * self.arc.last().copied().unwrap_or(0.0) / p.exec_speed).max(0.05);
        self.path = path;
        self.plan_times.push(t0.elapsed().as_secs_f64());
        Ok(())
    }
}

impl Planner for RrtConnect {
    fn name(&self) -> &str {
        "rrt_connect"
    }

    fn params(&self) -> Vec<Param> {
        let p = self.params;
        vec![
            Param {
                name: "max_iterations",
                value: p.max_iterations as f64,
                min: 1.0,
                max: 1e7,
                doc: "tree extensions before giving up",
            },
            Param {
                name: "step",
                value: p.step,
                min: 1e-3,
                max: 1.0,
                doc: "rad, largest joint step of one extension",
            },
            Param {
                name: "clearance",
                value: p.clearance,
                min: 0.0,
                max: 0.5,
                doc: "m kept from known obstacles",
            },
        ]
    }

    /// Checks the target is within the limb's reach; a newly perceived obstacle makes the
    /// executor re-plan from where the limb is commanded.
    fn solve(&mut self, problem: &Problem, _termination: &Termination) -> Solution {
        self.task.planes = problem.environment.planes().to_vec();
        let names = |v: &[KnownObstacle]| v.iter().map(|o| o.name.clone()).collect::<Vec<_>>();
        if names(problem.environment.obstacles()) != names(&self.known) {
            self.replan = true;
        }
        self.known = problem.environment.obstacles().to_vec();
        let m = problem.model;
        let g = m.limbs[self.task.limb].geom;
        let hip = problem.start.base * g.hip;
        let reach = g.coxa + g.thigh + g.shank + m.cup_geom.face_offset;
        let d = (self.task.target - hip.translation.vector).norm();
        if d > reach + 0.1 {
            return Solution {
                status: Status::Infeasible,
                detail: format!("target {d:.3} m from the hip, the limb reaches {reach:.3} m"),
            };
        }
        Solution {
            status: Status::Exact,
            detail: "target within reach; the path is searched once the limb is free".into(),
        }
    }

    fn tick(&mut self, model: &RobotModel, obs: &Observation) -> Command {
        if !self.prepared {
            let mut cmd = self.prep.tick(model, obs);
            if cmd.done {
                self.prepared = true;
                self.base = cmd.planned_base;
                self.targets = cmd.worm_targets.clone();
                self.task.support = support_line(&self.task, obs);
                self.replan = true;
                cmd.phase = Some("RRT-Connect: reach".into());
            }
            cmd.done = false;
            return cmd;
        }
        let mut cmd = Command {
            planned_base: self.base,
            ..Command::default()
        };
        let limb = &model.limbs[self.task.limb];
        if !self.done && self.failed.is_none() {
            if self.replan {
                self.replan = false;
                match self.plan(model) {
                    Ok(()) => {
                        self.start_time = obs.time;
                        cmd.plan_time = self.plan_times.last().copied();
                        cmd.phase = Some(format!(
                            "RRT-Connect: path of {} waypoints, {:.2} rad, found in {:.1} ms",
                            self.path.len(),
                            self.path_lengths.last().copied().unwrap_or(0.0),
                            1e3 * self.plan_times.last().copied().unwrap_or(0.0)
                        ));
                        let base = self.base.unwrap_or(obs.base);
                        let mut qp = self.targets.clone();
                        for &j in &limb.ankle {
                            qp[j] = 0.0;
                        }
                        cmd.cup_path = Some(
                            self.path
                                .iter()
                                .map(|c| {
                                    for (&j, v) in limb.worm.iter().zip(c) {
                                        qp[j] = *v;
                                    }
                                    kin::cup_face(
                                        model,
                                        &kin::forward(model, &base, &qp),
                                        limb.cup_link,
                                    )
                                    .0
                                })
                                .collect(),
                        );
                    }
                    Err(e) => self.failed = Some(format!("RRT-Connect: {e}")),
                }
            }
            if !self.path.is_empty() {
                let u = ((obs.time - self.start_time) / self.duration).min(1.0);
                let at = polyline_at(&self.path, &self.arc, u);
                for (k, &j) in limb.worm.iter().enumerate() {
                    self.targets[j] = at[k];
                }
                let caught_up = limb
                    .worm
                    .iter()
                    .enumerate()
                    .all(|(k, &j)| (obs.q[j] - at[k]).abs() <= 0.5f64.to_radians());
                if u >= 1.0 && caught_up {
                    let face =
                        kin::cup_face(model, &kin::forward(model, &obs.base, obs.q), limb.cup_link)
                            .0;
                    let d = (face - self.task.target).norm();
                    if d <= self.task.tolerance {
                        self.done = true;
                        cmd.phase = Some(format!("target reached: {:.1} mm", d * 1e3));
                    } else if obs.time - self.start_time > self.duration + 2.0 {
                        self.failed =
                            Some(format!("the path ends {:.1} mm from the target", d * 1e3));
                    }
                }
            }
        }
        cmd.worm_targets = self.targets.clone();
        cmd.done = self.done;
        cmd.failed = self.failed.clone();
        cmd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit box with a wall across the middle that leaves a gap near one corner.
    fn valid(q: &Q) -> bool {
        !(q[0] > 0.4 && q[0] < 0.6 && q[1] < 0.8)
    }

    #[test]
    fn rrt_connect_finds_a_valid_path_through_a_gap_and_shortcutting_shortens_it() {
        let p = RrtParams {
            step: 0.05,
            resolution: 0.01,
            ..RrtParams::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (start, goal) = ([0.1, 0.1, 0.5], [0.9, 0.1, 0.5]);
        let path = rrt_connect(
            start,
            goal,
            ([0.0; 3], [1.0; 3]),
            &valid,
            &p,
            &mut rng,
            &Termination::default(),
        )
        .expect("a path exists");
        assert_eq!(path[0], start);
        assert_eq!(*path.last().unwrap(), goal);
        for w in path.windows(2) {
            assert!(edge_valid(&w[0], &w[1], 0.01, &valid));
        }
        let before = path_length(&path);
        let short = shortcut(path, 200, 0.01, &valid, &mut rng);
        for w in short.windows(2) {
            assert!(edge_valid(&w[0], &w[1], 0.01, &valid));
        }
        assert!(path_length(&short) <= before);
        // Over the wall (q1 ≥ 0.8) and back: at least 1.4 of travel.
        assert!(path_length(&short) >= 1.4, "{}", path_length(&short));
    }

    #[test]
    fn rrt_connect_gives_up_when_the_goal_is_walled_off() {
        let p = RrtParams {
            max_iterations: 2_000,
            ..RrtParams::default()
        };
        let sealed = |q: &Q| !(q[0] > 0.4 && q[0] < 0.6);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let r = rrt_connect(
            [0.1; 3],
            [0.9, 0.1, 0.1],
            ([0.0; 3], [1.0; 3]),
            &sealed,
            &p,
            &mut rng,
            &Termination::default(),
        );
        assert!(r.is_none());
    }
}
