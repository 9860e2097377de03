//! Method A (SPEC §5.1, paper eqs. 1–4, Steps 1–6): the progressive genetic algorithm.
//! A gene is a step direction S ∈ {−ε, 0, +ε} of one active joint (eq. 3, the paper's
//! {−2, 0, +2} with ε the step angle); an individual is m steps of every active joint
//! (eq. 3); its fitness is C_max − d (eq. 4), d the distance from the cup at the end of the
//! individual's path to the target. Reproduction by fitness proportion, crossover with
//! probability Pc over a random mating pool at a random point, mutation with Pm, and the
//! elitist model. Progressive: plan a phase, execute it on the worm motors, plan the next
//! phase from where the robot is, until the cup reaches the target.
//!
//! Our addition to the paper (SPEC §2, balance): before the moving limb lets go, the body
//! shifts toward the line through the two holding cups (`balance_margin`), by the same
//! balance step the scripted planner uses; the stance legs then hold that pose.

use super::ga::{self, Individual};
use super::script::ScriptPlanner;
use super::{Command, Observation, Param, Planner, Problem, Solution, Status, Termination};
use crate::kin;
use crate::model::RobotModel;
use crate::scenario::Step;
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Parameters of the progressive GA (scenario `[task.ga]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GaParams {
    pub population: usize,
    pub generations: usize,
    /// m, steps per individual
    pub steps: usize,
    /// ε (deg)
    pub step_deg: f64,
    pub pc: f64,
    pub pm: f64,
    /// C_max (m): fitness = C_max − d
    pub c_max: f64,
    /// Phases before the planner gives up.
    pub max_phases: usize,
    /// deg: a phase ends when every active joint is this close to the path's end
    pub follow_deg: f64,
    /// rad/s: peak joint speed while a phase's path is executed (a quintic time scaling
    /// over the whole phase, so the limb starts and stops without a jerk: a worm driven
    /// from rest at full speed kicks the body with its whole drive torque)
    pub exec_speed: f64,
    /// deg: the smallest ε. Our refinement (the paper's ε → 0, m → ∞): each phase's ε is
    /// the step angle that covers twice the remaining distance in m steps at a 0.2 m
    /// lever, clamped to [min_step_deg, step_deg], so the path lattice gets finer near the
    /// target.
    pub min_step_deg: f64,
}

impl Default for GaParams {
    fn default() -> Self {
        GaParams {
            population: 50,
            generations: 30,
            steps: 10,
            step_deg: 2.0,
            pc: 0.8,
            pm: 0.05,
            c_max: 1.0,
            max_phases: 40,
            follow_deg: 0.5,
            exec_speed: 0.4,
            min_step_deg: 0.1,
        }
    }
}

/// A reach task: the moving limb's cup face to a point.
#[derive(Debug, Clone, PartialEq)]
pub struct ReachTask {
    pub limb: usize,
    /// World point the cup face must reach (m).
    pub target: Vector3<f64>,
    /// m
    pub tolerance: f64,
    /// m, see [`crate::scenario::Step::ShiftBody`]
    pub balance_margin: f64,
    /// (outward normal, point) of the steel surfaces: a path whose cup goes within
    /// `SURFACE_CLEARANCE` of one is aborted, like one that breaks a joint limit.
    pub planes: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Balance (ours, SPEC §2): the line through the holding cups (two points, world), the
    /// unit direction from it toward the moving cup's side, and the largest distance the
    /// centre of mass may have on that side. A path step that puts the centre of mass
    /// farther out (the peel moment the two cups share grows with it) aborts the individual.
    pub support: Option<([Vector3<f64>; 2], Vector3<f64>, f64)>,
}

/// m the moving cup keeps from the surfaces along a GA path (ours: the paper's static
/// case has no obstacle, but the floor is one).
pub const SURFACE_CLEARANCE: f64 = 0.005;

/// m the centre of mass may move beyond the balance margin while the limb reaches.
pub const BALANCE_SLACK: f64 = 0.0;

pub use super::GenerationStat;

/// The result of one phase's search.
#[derive(Debug, Clone)]
pub struct PhasePlan {
    /// Joint configurations of the active joints along the elite's path (rad).
    pub path: Vec<[f64; 3]>,
    /// Distance from the path's end to the target (m).
    pub distance: f64,
    pub generations: Vec<GenerationStat>,
}

/// Searches one phase: from `q0` (active joints of `limb`) with the body at `base`.
pub fn plan_phase(
    model: &RobotModel,
    task: &ReachTask,
    p: &GaParams,
    base: &Isometry3<f64>,
    q_all: &[f64],
    phase: usize,
    rng: &mut ChaCha8Rng,
) -> PhasePlan {
    let limb = &model.limbs[task.limb];
    let d0 = (kin::cup_face(model, &kin::forward(model, base, q_all), limb.cup_link).0
        - task.target)
        .norm();
    let eps = (2.0 * d0 / (0.2 * p.steps as f64))
        .clamp(p.min_step_deg.to_radians(), p.step_deg.to_radians());
    let q0 = limb.worm.map(|j| q_all[j]);
    let mut q = q_all.to_vec();
    // The free cup hangs from its sprung ankle along the shank.
    for &j in &limb.ankle {
        q[j] = 0.0;
    }
    // A cup that starts closer than the clearance (e.g. just released) may not go lower.
    let start_face = kin::cup_face(model, &kin::forward(model, base, &q), limb.cup_link).0;
    let floor_of =
        |n: &Vector3<f64>, p: &Vector3<f64>| SURFACE_CLEARANCE.min((start_face - p).dot(n) - 1e-4);
    let mut decode = |genes: &[i8]| -> (Option<Vec<[f64; 3]>>, f64) {
        let mut cur = q0;
        let mut path = Vec::with_capacity(p.steps);
        for step in genes.chunks(3) {
            for k in 0..3 {
                cur[k] += eps * step[k] as f64;
                let jt = &model.joints[limb.worm[k]];
                if cur[k] < jt.lower || cur[k] > jt.upper {
                    // The joint restraint aborts the individual (the paper's "abortion").
                    return (None, f64::INFINITY);
                }
            }
            for k in 0..3 {
                q[limb.worm[k]] = cur[k];
            }
            let poses = kin::forward(model, base, &q);
            let face = kin::cup_face(model, &poses, limb.cup_link).0;
            if task
                .planes
                .iter()
                .any(|(n, p)| (face - p).dot(n) < floor_of(n, p))
            {
                return (None, f64::INFINITY);
            }
            if let Some((line, out, limit)) = &task.support {
                let com = kin::center_of_mass(model, &poses);
                if (com - line[0]).dot(out) > *limit {
                    return (None, f64::INFINITY);
                }
            }
            path.push(cur);
        }
        let face = kin::cup_face(model, &kin::forward(model, base, &q), limb.cup_link).0;
        (Some(path), (face - task.target).norm())
    };
    let fitness = |d: f64| (p.c_max - d).max(0.0);
    let allele = |r: &mut ChaCha8Rng| r.random_range(-1i8..=1);
    let n_genes = 3 * p.steps;
    let mut pop: Vec<Individual<i8>> = (0..p.population)
        .map(|_| {
            let genes: Vec<i8> = (0..n_genes).map(|_| allele(rng)).collect();
            let (_, d) = decode(&genes);
            Individual {
                genes,
                fitness: fitness(d),
            }
        })
        .collect();
    let mut stats = Vec::with_capacity(p.generations);
    for g in 0..p.generations {
        let elite = pop[ga::best(&pop)].clone();
        let mut next = ga::reproduce_proportional(&pop, p.population, rng);
        ga::crossover_pool(&mut next, p.pc, rng);
        for ind in next.iter_mut() {
            ga::mutate(&mut ind.genes, p.pm, rng, allele);
            ind.fitness = fitness(decode(&ind.genes).1);
        }
        // Elitist model: the best so far replaces the worst of the new generation.
        let worst = next
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.fitness.total_cmp(&b.1.fitness))
            .map(|(i, _)| i)
            .unwrap_or(0);
        next[worst] = elite;
        pop = next;
        let (b, m, w) = ga::stats(&pop);
        stats.push(GenerationStat {
            phase,
            generation: g,
            best: b,
            mean: m,
            worst: w,
            pc: p.pc,
            pm: p.pm,
            rules: Vec::new(),
        });
    }
    let elite = &pop[ga::best(&pop)];
    let (path, d) = decode(&elite.genes);
    PhasePlan {
        path: path.unwrap_or_default(),
        distance: d,
        generations: stats,
    }
}

/// The progressive-GA planner behind the [`Planner`] trait.
pub struct ProgressiveGa {
    task: ReachTask,
    params: GaParams,
    rng: ChaCha8Rng,
    prep: ScriptPlanner,
    prepared: bool,
    base: Option<Isometry3<f64>>,
    targets: Vec<f64>,
    /// The phase being executed: its path (start first), cumulative joint-space length,
    /// start time and duration.
    path: Vec<[f64; 3]>,
    arc: Vec<f64>,
    phase_start: f64,
    phase_duration: f64,
    phase: usize,
    done: bool,
    failed: Option<String>,
    /// Every generation of every phase, in order.
    pub history: Vec<GenerationStat>,
    /// Wall time of each phase's search (s).
    pub phase_times: Vec<f64>,
}

impl ProgressiveGa {
    pub fn new(model: &RobotModel, task: ReachTask, params: GaParams, seed: u64) -> ProgressiveGa {
        let limb = model.limbs[task.limb].name.clone();
        let prep = ScriptPlanner::new(vec![
            Step::ShiftBody {
                duration: 3.0,
                by: None,
                unload: Some(limb.clone()),
                center: false,
                margin: task.balance_margin,
            },
            Step::Release { limb },
            Step::Hold { duration: 0.3 },
        ]);
        ProgressiveGa {
            task,
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
            prep,
            prepared: false,
            base: None,
            targets: Vec::new(),
            path: Vec::new(),
            arc: Vec::new(),
            phase_start: 0.0,
            phase_duration: 0.0,
            phase: 0,
            done: false,
            failed: None,
            history: Vec::new(),
            phase_times: Vec::new(),
        }
    }
}

impl Planner for ProgressiveGa {
    fn name(&self) -> &str {
        "progressive_ga"
    }

    fn params(&self) -> Vec<Param> {
        let p = self.params;
        vec![
            Param {
                name: "population",
                value: p.population as f64,
                min: 2.0,
                max: 10_000.0,
                doc: "individuals per generation",
            },
            Param {
                name: "generations",
                value: p.generations as f64,
                min: 1.0,
                max: 10_000.0,
                doc: "generations per phase",
            },
            Param {
                name: "steps",
                value: p.steps as f64,
                min: 1.0,
                max: 1_000.0,
                doc: "m, steps per individual (eq. 3)",
            },
            Param {
                name: "step_deg",
                value: p.step_deg,
                min: 0.01,
                max: 30.0,
                doc: "ε, the step angle (deg)",
            },
            Param {
                name: "pc",
                value: p.pc,
                min: 0.0,
                max: 1.0,
                doc: "crossover probability",
            },
            Param {
                name: "pm",
                value: p.pm,
                min: 0.0,
                max: 1.0,
                doc: "mutation probability",
            },
            Param {
                name: "c_max",
                value: p.c_max,
                min: 0.0,
                max: 100.0,
                doc: "C_max of eq. 4 (m)",
            },
        ]
    }

    /// The goal must be in reach of the moving limb at all: its distance from the hip pitch
    /// axis at most coxa + thigh + shank + face offset.
    fn solve(&mut self, problem: &Problem, _termination: &Termination) -> Solution {
        let m = problem.model;
        self.task.planes = problem.environment.planes().to_vec();
        let g = m.limbs[self.task.limb].geom;
        let hip = problem.start.base * g.hip;
        let reach = g.coxa + g.thigh + g.shank + m.cup_geom.face_offset;
        let d = (self.task.target - hip.translation.vector).norm();
        if d > reach + 0.1 {
            return Solution {
                status: Status::Infeasible,
                detail: format!(
                    "target {:.3} m from the hip, the limb reaches {:.3} m",
                    d, reach
                ),
            };
        }
        Solution {
            status: Status::Exact,
            detail: "target within the limb's reach; phases are planned as the limb moves".into(),
        }
    }

    fn tick(&mut self, model: &RobotModel, obs: &Observation) -> Command {
        if !self.prepared {
            let mut cmd = self.prep.tick(model, obs);
            if cmd.done {
                self.prepared = true;
                self.base = cmd.planned_base;
                self.targets = cmd.worm_targets.clone();
                let held: Vec<Vector3<f64>> = obs
                    .cups
                    .iter()
                    .enumerate()
                    .filter(|(i, c)| *i != self.task.limb && c.holding())
                    .filter_map(|(_, c)| c.anchor)
                    .collect();
                if let [p1, p2] = held[..] {
                    let up = obs.up;
                    let line = (p2 - p1).normalize();
                    let to_cup = obs.cups[self.task.limb].face - p1;
                    let mut out = to_cup - line * to_cup.dot(&line) - up * to_cup.dot(&up);
                    out = out.normalize();
                    self.task.support =
                        Some(([p1, p2], out, self.task.balance_margin + BALANCE_SLACK));
                }
                cmd.phase = Some("progressive GA: reach".into());
            }
            cmd.done = false;
            return cmd;
        }
        let base = self.base.unwrap_or(obs.base);
        let limb = &model.limbs[self.task.limb];
        let mut cmd = Command {
            planned_base: Some(base),
            ..Command::default()
        };
        if !self.done && self.failed.is_none() {
            let elapsed = obs.time - self.phase_start;
            if !self.path.is_empty() && elapsed < self.phase_duration {
                // Follow the polyline at the quintic arc-length profile.
                let total = *self.arc.last().unwrap_or(&0.0);
                let want = super::script::smooth(elapsed / self.phase_duration) * total;
                let i = self
                    .arc
                    .partition_point(|&a| a < want)
                    .clamp(1, self.path.len() - 1);
                let seg = (self.arc[i] - self.arc[i - 1]).max(1e-12);
                let u = ((want - self.arc[i - 1]) / seg).clamp(0.0, 1.0);
                for (k, &j) in limb.worm.iter().enumerate() {
                    self.targets[j] =
                        self.path[i - 1][k] + (self.path[i][k] - self.path[i - 1][k]) * u;
                }
            } else {
                if let Some(end) = self.path.last() {
                    for (k, &j) in limb.worm.iter().enumerate() {
                        self.targets[j] = end[k];
                    }
                }
                let follow = self.params.follow_deg.to_radians();
                let caught_up = limb
                    .worm
                    .iter()
                    .all(|&j| (obs.q[j] - self.targets[j]).abs() <= follow);
                if caught_up {
                    let face =
                        kin::cup_face(model, &kin::forward(model, &obs.base, obs.q), limb.cup_link)
                            .0;
                    let d = (face - self.task.target).norm();
                    if d <= self.task.tolerance {
                        self.done = true;
                        cmd.phase = Some(format!("target reached: {:.1} mm", d * 1e3));
                    } else if self.phase >= self.params.max_phases {
                        self.failed = Some(format!(
                            "no convergence in {} phases ({:.1} mm left)",
                            self.phase,
                            d * 1e3
                        ));
                    } else {
                        let t0 = std::time::Instant::now();
                        let plan = plan_phase(
                            model,
                            &self.task,
                            &self.params,
                            &base,
                            &self.targets,
                            self.phase,
                            &mut self.rng,
                        );
                        self.phase_times.push(t0.elapsed().as_secs_f64());
                        cmd.phase = Some(format!(
                            "GA phase {}: cup {:.1} mm from the target, plan ends {:.1} mm from it",
                            self.phase,
                            d * 1e3,
                            plan.distance * 1e3
                        ));
                        cmd.progress = plan.generations.clone();
                        self.history.extend(plan.generations);
                        let start = limb.worm.map(|j| self.targets[j]);
                        // The planned cup path, for the log.
                        let mut qp = self.targets.clone();
                        for &j in &limb.ankle {
                            qp[j] = 0.0;
                        }
                        let mut cup_path = Vec::with_capacity(plan.path.len() + 1);
                        for cfg in std::iter::once(start).chain(plan.path.iter().copied()) {
                            for (k, &j) in limb.worm.iter().enumerate() {
                                qp[j] = cfg[k];
                            }
                            cup_path.push(
                                kin::cup_face(
                                    model,
                                    &kin::forward(model, &base, &qp),
                                    limb.cup_link,
                                )
                                .0,
                            );
                        }
                        cmd.cup_path = Some(cup_path);
                        self.path = std::iter::once(start).chain(plan.path).collect();
                        self.arc = vec![0.0];
                        for w in self.path.windows(2) {
                            let step = (0..3)
                                .map(|k| (w[1][k] - w[0][k]).abs())
                                .fold(0.0, f64::max);
                            let last = *self.arc.last().unwrap_or(&0.0);
                            self.arc.push(last + step);
                        }
                        // Quintic peak speed is 1.875 × the mean: pick the duration for it.
                        let total = *self.arc.last().unwrap_or(&0.0);
                        self.phase_duration = (1.875 * total / self.params.exec_speed).max(0.05);
                        self.phase_start = obs.time;
                        self.phase += 1;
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
