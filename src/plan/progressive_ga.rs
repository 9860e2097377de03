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
use crate::kin::check::KnownObstacle;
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
            exec_speed: 0.25,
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

/// Searches one phase of the plain progressive GA: from `q_all` (the active joints of the
/// task's limb) with the body at `base`.
pub fn plan_phase(
    model: &RobotModel,
    task: &ReachTask,
    p: &GaParams,
    base: &Isometry3<f64>,
    q_all: &[f64],
    phase: usize,
    rng: &mut ChaCha8Rng,
) -> PhasePlan {
    plan_phase_with(model, task, p, None, &[], false, base, q_all, phase, rng)
}

/// Parameters of the variable-structure GA (SPEC §5.2, paper eqs. 5–9). The paper leaves
/// Δ_i, k_c, k_cm, the oscillation test and the abort threshold undefined; ours are here,
/// each rule switchable on its own (scenario `[task.vsga]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VsParams {
    /// Weights of eq. 5: w1 validity (f1 ∈ {0, 1}), w2 collision amount (f2, m), w3
    /// distance to the target (f3, m), w4 step length (f4, rad of joint travel).
    pub w_valid: f64,
    pub w_collision: f64,
    pub w_distance: f64,
    pub w_step: f64,
    /// m: f2 sums, over the path, how far the moving limb comes inside this clearance of
    /// a known obstacle.
    pub clearance: f64,
    /// Rule 1: abandon the elitist model for a phase when the search oscillates.
    pub abandon_elitism: bool,
    /// The oscillation test: the cup got less than `oscillation_mm` nearer the target
    /// over the last `oscillation_phases` phases.
    pub oscillation_phases: usize,
    pub oscillation_mm: f64,
    /// Rule 2: expectation selection (eqs. 6–7) instead of fitness-proportionate.
    pub expectation_selection: bool,
    /// Rule 3: replace the population with a random one when at least `abort_fraction`
    /// of it is invalid.
    pub repopulate: bool,
    pub abort_fraction: f64,
    /// Rule 4: adaptive Pc and Pm (eqs. 8–9) with constants k_c and k_cm; Δ_i = (f_i − f̄) /
    /// (f_max − f_min).
    pub adaptive: bool,
    pub k_c: f64,
    pub k_cm: f64,
    pub pc_min: f64,
    pub pm_min: f64,
}

impl Default for VsParams {
    fn default() -> Self {
        VsParams {
            w_valid: 0.5,
            w_collision: 5.0,
            w_distance: 1.0,
            w_step: 0.002,
            clearance: 0.03,
            abandon_elitism: true,
            oscillation_phases: 3,
            oscillation_mm: 2.0,
            expectation_selection: true,
            repopulate: true,
            abort_fraction: 0.9,
            adaptive: true,
            k_c: 5.0,
            k_cm: 5.0,
            pc_min: 0.3,
            pm_min: 0.005,
        }
    }
}

/// One individual's evaluation.
struct Eval {
    path: Vec<[f64; 3]>,
    valid: bool,
    distance: f64,
    collision: f64,
    travel: f64,
}

/// The GA engine of both variants. `vs = None`: the plain progressive GA (eq. 4, invalid
/// individuals aborted). `vs = Some(..)`: the variable-structure GA (eq. 5 and its rules);
/// `oscillating` drops the elitist model for this phase when rule 1 is on.
#[allow(clippy::too_many_arguments)]
pub fn plan_phase_with(
    model: &RobotModel,
    task: &ReachTask,
    p: &GaParams,
    vs: Option<&VsParams>,
    obstacles: &[KnownObstacle],
    oscillating: bool,
    base: &Isometry3<f64>,
    q_all: &[f64],
    phase: usize,
    rng: &mut ChaCha8Rng,
) -> PhasePlan {
    let limb = &model.limbs[task.limb];
    let mut q = q_all.to_vec();
    // The free cup hangs from its sprung ankle along the shank.
    for &j in &limb.ankle {
        q[j] = 0.0;
    }
    let start_face = kin::cup_face(model, &kin::forward(model, base, &q), limb.cup_link).0;
    let d0 = (start_face - task.target).norm();
    let eps = (2.0 * d0 / (0.2 * p.steps as f64))
        .clamp(p.min_step_deg.to_radians(), p.step_deg.to_radians());
    let q0 = limb.worm.map(|j| q_all[j]);
    // A cup that starts closer than the clearance (e.g. just released) may not go lower.
    let floor_of = |n: &Vector3<f64>, pt: &Vector3<f64>| {
        SURFACE_CLEARANCE.min((start_face - pt).dot(n) - 1e-4)
    };
    // The moving limb's links that can hit an obstacle, with their parry shapes.
    let checked: Vec<(usize, parry3d::shape::SharedShape, Isometry3<f64>)> = model
        .links
        .iter()
        .enumerate()
        .filter(|(li, l)| {
            !l.collision.is_empty()
                && model.links[*li]
                    .parent_joint
                    .is_some_and(|j| model.joints[j].limb == task.limb)
        })
        .flat_map(|(li, l)| {
            l.collision.iter().map(move |s| {
                (
                    li,
                    crate::sim::shape_of(&s.kind),
                    s.origin * crate::sim::shape_frame(&s.kind),
                )
            })
        })
        .collect();
    let obstacle_poses: Vec<parry3d::math::Pose> = obstacles
        .iter()
        .map(|o| crate::sim::convert::pose_to_glam(&o.pose))
        .collect();
    let mut evaluate = |genes: &[i8]| -> Eval {
        let mut cur = q0;
        let mut e = Eval {
            path: Vec::with_capacity(p.steps),
            valid: true,
            distance: f64::INFINITY,
            collision: 0.0,
            travel: 0.0,
        };
        for step in genes.chunks(3) {
            for k in 0..3 {
                cur[k] += eps * step[k] as f64;
                e.travel += eps * (step[k] as f64).abs();
                let jt = &model.joints[limb.worm[k]];
                if cur[k] < jt.lower || cur[k] > jt.upper {
                    // The joint restraint invalidates the individual (the paper's "abortion").
                    e.valid = false;
                    return e;
                }
                q[limb.worm[k]] = cur[k];
            }
            let poses = kin::forward(model, base, &q);
            let face = kin::cup_face(model, &poses, limb.cup_link).0;
            if task
                .planes
                .iter()
                .any(|(n, pt)| (face - pt).dot(n) < floor_of(n, pt))
            {
                e.valid = false;
                return e;
            }
            if let Some((line, out, limit)) = &task.support {
                if (kin::center_of_mass(model, &poses) - line[0]).dot(out) > *limit {
                    e.valid = false;
                    return e;
                }
            }
            if let Some(vs) = vs {
                for (li, shape, local) in &checked {
                    let pose = crate::sim::convert::pose_to_glam(&(poses[*li] * local));
                    for (o, op) in obstacles.iter().zip(&obstacle_poses) {
                        if let Ok(d) =
                            parry3d::query::distance(&pose, shape.as_ref(), op, o.shape.as_ref())
                        {
                            let d = d.distance as f64;
                            if d <= 0.0 {
                                e.valid = false;
                            }
                            e.collision += (vs.clearance - d).max(0.0);
                        }
                    }
                }
            }
            e.path.push(cur);
        }
        e.distance = (kin::cup_face(model, &kin::forward(model, base, &q), limb.cup_link).0
            - task.target)
            .norm();
        e
    };
    let fitness = |e: &Eval| -> f64 {
        match vs {
            None => {
                if e.valid {
                    (p.c_max - e.distance).max(0.0)
                } else {
                    0.0
                }
            }
            Some(vs) => {
                // eq. 5: C_max − Σ w_i f_i
                let d = if e.distance.is_finite() {
                    e.distance
                } else {
                    p.c_max
                };
                let f1 = if e.valid { 0.0 } else { 1.0 };
                (p.c_max
                    - (vs.w_valid * f1
                        + vs.w_collision * e.collision
                        + vs.w_distance * d
                        + vs.w_step * e.travel))
                    .max(0.0)
            }
        }
    };
    let allele = |r: &mut ChaCha8Rng| r.random_range(-1i8..=1);
    let n_genes = 3 * p.steps;
    let random_pop = |rng: &mut ChaCha8Rng,
                      evaluate: &mut dyn FnMut(&[i8]) -> Eval|
     -> (Vec<Individual<i8>>, Vec<bool>) {
        let mut valid = Vec::with_capacity(p.population);
        let pop = (0..p.population)
            .map(|_| {
                let genes: Vec<i8> = (0..n_genes).map(|_| allele(rng)).collect();
                let e = evaluate(&genes);
                valid.push(e.valid);
                Individual {
                    genes,
                    fitness: fitness(&e),
                }
            })
            .collect();
        (pop, valid)
    };
    let (mut pop, mut valid) = random_pop(rng, &mut evaluate);
    let mut stats = Vec::with_capacity(p.generations);
    for g in 0..p.generations {
        let mut rules = Vec::new();
        let elite = pop[ga::best(&pop)].clone();
        let use_expectation = vs.is_some_and(|v| v.expectation_selection);
        let mut next = if use_expectation {
            rules.push("expectation_selection".to_string());
            ga::reproduce_expectation(&pop, p.population, rng)
        } else {
            ga::reproduce_proportional(&pop, p.population, rng)
        };
        let (f_best, f_mean, f_worst) = ga::stats(&next);
        let adaptive = vs.filter(|v| v.adaptive);
        let (mut pc_used, mut pm_used) = (p.pc, p.pm);
        match adaptive {
            None => {
                ga::crossover_pool(&mut next, p.pc, rng);
                for ind in next.iter_mut() {
                    ga::mutate(&mut ind.genes, p.pm, rng, allele);
                }
            }
            Some(v) => {
                rules.push("adaptive_pc_pm".to_string());
                // Random pairs; each crosses with the Pc of eq. 8 for its fitter parent.
                let mut order: Vec<usize> = (0..next.len()).collect();
                for i in (1..order.len()).rev() {
                    let j = rng.random_range(0..=i);
                    order.swap(i, j);
                }
                let (mut pc_sum, mut pc_n) = (0.0, 0);
                for pair in order.chunks_exact(2) {
                    let f = next[pair[0]].fitness.max(next[pair[1]].fitness);
                    let pc =
                        ga::adaptive_probability(p.pc, f, f_worst, f_best, f_mean, v.k_c, v.pc_min);
                    pc_sum += pc;
                    pc_n += 1;
                    if rng.random_bool(pc) && n_genes >= 2 {
                        let point = rng.random_range(1..n_genes);
                        let (x, y) =
                            ga::crossover_at(&next[pair[0]].genes, &next[pair[1]].genes, point);
                        next[pair[0]].genes = x;
                        next[pair[1]].genes = y;
                    }
                }
                let mut pm_sum = 0.0;
                for ind in next.iter_mut() {
                    let pm = ga::adaptive_probability(
                        p.pm,
                        ind.fitness,
                        f_worst,
                        f_best,
                        f_mean,
                        v.k_cm,
                        v.pm_min,
                    );
                    pm_sum += pm;
                    ga::mutate(&mut ind.genes, pm, rng, allele);
                }
                pc_used = if pc_n > 0 { pc_sum / pc_n as f64 } else { p.pc };
                pm_used = pm_sum / next.len().max(1) as f64;
            }
        }
        valid.clear();
        for ind in next.iter_mut() {
            let e = evaluate(&ind.genes);
            valid.push(e.valid);
            ind.fitness = fitness(&e);
        }
        if oscillating && vs.is_some_and(|v| v.abandon_elitism) {
            rules.push("abandon_elitism".to_string());
        } else {
            // Elitist model: the best so far replaces the worst of the new generation.
            let worst = next
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.fitness.total_cmp(&b.1.fitness))
                .map(|(i, _)| i)
                .unwrap_or(0);
            next[worst] = elite;
            valid[worst] = true;
        }
        pop = next;
        if let Some(v) = vs.filter(|v| v.repopulate) {
            let invalid = valid.iter().filter(|ok| !**ok).count();
            if invalid as f64 >= v.abort_fraction * p.population as f64 {
                rules.push("repopulate".to_string());
                let keep = pop[ga::best(&pop)].clone();
                let (fresh, fresh_valid) = random_pop(rng, &mut evaluate);
                pop = fresh;
                valid = fresh_valid;
                pop[0] = keep;
            }
        }
        let (b, m, w) = ga::stats(&pop);
        stats.push(GenerationStat {
            phase,
            generation: g,
            best: b,
            mean: m,
            worst: w,
            pc: pc_used,
            pm: pm_used,
            rules,
        });
    }
    // The plan is the fittest valid individual (none: stay).
    let mut order: Vec<usize> = (0..pop.len()).collect();
    order.sort_by(|a, b| pop[*b].fitness.total_cmp(&pop[*a].fitness));
    for i in order {
        let e = evaluate(&pop[i].genes);
        if e.valid {
            return PhasePlan {
                path: e.path,
                distance: e.distance,
                generations: stats,
            };
        }
    }
    PhasePlan {
        path: Vec::new(),
        distance: d0,
        generations: stats,
    }
}

/// Balance (ours, SPEC §2) once the moving cup has let go: the line through the two
/// holding cups, the unit direction from it toward the moving cup's side, and the largest
/// distance the centre of mass may have on that side (None unless exactly two hold).
pub fn support_line(
    task: &ReachTask,
    obs: &Observation,
) -> Option<([Vector3<f64>; 2], Vector3<f64>, f64)> {
    let held: Vec<Vector3<f64>> = obs
        .cups
        .iter()
        .enumerate()
        .filter(|(i, c)| *i != task.limb && c.holding())
        .filter_map(|(_, c)| c.anchor)
        .collect();
    let [p1, p2] = held[..] else {
        return None;
    };
    let up = obs.up;
    let line = (p2 - p1).normalize();
    let to_cup = obs.cups[task.limb].face - p1;
    let out = (to_cup - line * to_cup.dot(&line) - up * to_cup.dot(&up)).normalize();
    Some(([p1, p2], out, task.balance_margin + BALANCE_SLACK))
}

/// What a reach planner does before it plans the limb's path: the balance shift toward the
/// holding cups' line (`balance_margin`), release of the moving cup, 0.3 s for the brakes.
pub fn reach_prep(model: &RobotModel, task: &ReachTask) -> ScriptPlanner {
    let limb = model.limbs[task.limb].name.clone();
    ScriptPlanner::new(vec![
        Step::ShiftBody {
            duration: 3.0,
            by: None,
            unload: Some(limb.clone()),
            center: false,
            margin: task.balance_margin,
        },
        Step::Release { limb },
        Step::Hold { duration: 0.3 },
    ])
}

/// Cumulative joint-space length (largest joint step, rad) along a polyline.
pub fn arc_lengths(path: &[[f64; 3]]) -> Vec<f64> {
    let mut arc = vec![0.0];
    for w in path.windows(2) {
        let step = (0..3)
            .map(|k| (w[1][k] - w[0][k]).abs())
            .fold(0.0, f64::max);
        let last = *arc.last().unwrap_or(&0.0);
        arc.push(last + step);
    }
    arc
}

/// The point of a polyline at fraction `u` of its duration, with a quintic arc-length
/// profile (starts and stops at rest).
pub fn polyline_at(path: &[[f64; 3]], arc: &[f64], u: f64) -> [f64; 3] {
    if path.len() < 2 {
        return path.first().copied().unwrap_or([0.0; 3]);
    }
    let total = *arc.last().unwrap_or(&0.0);
    let want = super::script::smooth(u) * total;
    let i = arc.partition_point(|&a| a < want).clamp(1, path.len() - 1);
    let seg = (arc[i] - arc[i - 1]).max(1e-12);
    let v = ((want - arc[i - 1]) / seg).clamp(0.0, 1.0);
    std::array::from_fn(|k| path[i - 1][k] + (path[i][k] - path[i - 1][k]) * v)
}

/// The progressive-GA planner behind the [`Planner`] trait.
pub struct ProgressiveGa {
    task: ReachTask,
    params: GaParams,
    /// Some: the variable-structure GA.
    vs: Option<VsParams>,
    /// Obstacles perception has reported (set by `solve`).
    known: Vec<KnownObstacle>,
    /// The cup's distance to the target at the start of each phase (m).
    phase_distances: Vec<f64>,
    /// How often the oscillation test fired.
    pub oscillations: usize,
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
    /// The variable-structure GA (SPEC §5.2).
    pub fn variable_structure(
        model: &RobotModel,
        task: ReachTask,
        params: GaParams,
        vs: VsParams,
        seed: u64,
    ) -> ProgressiveGa {
        let mut p = ProgressiveGa::new(model, task, params, seed);
        p.vs = Some(vs);
        p
    }

    pub fn new(model: &RobotModel, task: ReachTask, params: GaParams, seed: u64) -> ProgressiveGa {
        let prep = reach_prep(model, &task);
        ProgressiveGa {
            task,
            params,
            vs: None,
            known: Vec::new(),
            phase_distances: Vec::new(),
            oscillations: 0,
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
        if self.vs.is_some() {
            "vsga"
        } else {
            "progressive_ga"
        }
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
        // A newly perceived obstacle: stop the path in progress and re-plan from where the
        // robot is at the next tick.
        let names = |v: &[KnownObstacle]| v.iter().map(|o| o.name.clone()).collect::<Vec<_>>();
        if names(problem.environment.obstacles()) != names(&self.known) && !self.path.is_empty() {
            self.path.clear();
            self.phase_duration = 0.0;
        }
        self.known = problem.environment.obstacles().to_vec();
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
                self.task.support = support_line(&self.task, obs);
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
                let at = polyline_at(&self.path, &self.arc, elapsed / self.phase_duration);
                for (k, &j) in limb.worm.iter().enumerate() {
                    self.targets[j] = at[k];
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
                        self.phase_distances.push(d);
                        let mut oscillating = false;
                        if let Some(v) = &self.vs {
                            let n = self.phase_distances.len();
                            if n > v.oscillation_phases
                                && self.phase_distances[n - 1 - v.oscillation_phases] - d
                                    < v.oscillation_mm * 1e-3
                            {
                                oscillating = true;
                                self.oscillations += 1;
                            }
                        }
                        let plan = plan_phase_with(
                            model,
                            &self.task,
                            &self.params,
                            self.vs.as_ref(),
                            &self.known,
                            oscillating,
                            &base,
                            &self.targets,
                            self.phase,
                            &mut self.rng,
                        );
                        self.phase_times.push(t0.elapsed().as_secs_f64());
                        cmd.plan_time = Some(t0.elapsed().as_secs_f64());
                        cmd.phase = Some(format!(
                            "GA phase {}: cup {:.1} mm from the target, plan ends {:.1} mm from it{}",
                            self.phase,
                            d * 1e3,
                            plan.distance * 1e3,
                            if oscillating { "; oscillation detected: elitist model abandoned" } else { "" }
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
                        self.arc = arc_lengths(&self.path);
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
