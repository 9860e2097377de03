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
use super::reach::{self, ReachStage};
pub use super::reach::{ReachTask, BALANCE_SLACK, SURFACE_CLEARANCE};
use super::step::{LimbPath, Polyline, Settle, Step, SwingPath};
use super::{
    Next, Param, PlanEvent, Planner, PlannerKind, Problem, Report, Solution, Telemetry, Termination,
};
use crate::kin;
use crate::kin::check::KnownObstacle;
use crate::model::RobotModel;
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
                    crate::kin::shape::shape_of(&s.kind),
                    s.origin * crate::kin::shape::shape_frame(&s.kind),
                )
            })
        })
        .collect();
    let obstacle_poses: Vec<parry3d::math::Pose> = obstacles
        .iter()
        .map(|o| crate::kin::convert::pose_to_glam(&o.pose))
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
                    let pose = crate::kin::convert::pose_to_glam(&(poses[*li] * local));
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
    stage: ReachStage,
    /// A newly perceived obstacle stopped the phase in progress: the limb settles where
    /// it is commanded before the next phase is planned.
    settle_first: bool,
    phase: usize,
    /// Every generation of every phase, in order.
    pub history: Vec<GenerationStat>,
    /// Wall time of each phase's search (s).
    pub phase_times: Vec<f64>,
}

impl ProgressiveGa {
    /// The variable-structure GA (SPEC §5.2).
    pub fn variable_structure(
        task: ReachTask,
        params: GaParams,
        vs: VsParams,
        seed: u64,
    ) -> ProgressiveGa {
        let mut p = ProgressiveGa::new(task, params, seed);
        p.vs = Some(vs);
        p
    }

    pub fn new(task: ReachTask, params: GaParams, seed: u64) -> ProgressiveGa {
        ProgressiveGa {
            task,
            params,
            vs: None,
            known: Vec::new(),
            phase_distances: Vec::new(),
            oscillations: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            stage: ReachStage::Prep,
            settle_first: false,
            phase: 0,
            history: Vec::new(),
            phase_times: Vec::new(),
        }
    }
}

impl Planner for ProgressiveGa {
    fn kind(&self) -> PlannerKind {
        if self.vs.is_some() {
            PlannerKind::Vsga
        } else {
            PlannerKind::ProgressiveGa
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

    /// The goal must be in reach of the moving limb at all. A newly perceived obstacle
    /// stops the phase in progress: the next phase is planned from where the limb is
    /// commanded, with the obstacle known.
    fn solve(&mut self, problem: &Problem, _termination: &Termination) -> Solution {
        self.task.planes = problem.environment.planes().to_vec();
        let names = |v: &[KnownObstacle]| v.iter().map(|o| o.name.clone()).collect::<Vec<_>>();
        let changed = names(problem.environment.obstacles()) != names(&self.known);
        self.known = problem.environment.obstacles().to_vec();
        let mut s = reach::check_reach(&self.task, problem);
        if changed && self.stage == ReachStage::Reaching && self.phase > 0 {
            s.restart = true;
            self.settle_first = true;
        }
        s
    }

    fn next(&mut self, problem: &Problem, termination: &Termination, report: &mut Report) -> Next {
        let model = problem.model;
        let obs = problem.start;
        if self.stage == ReachStage::Prep {
            self.stage = ReachStage::Reaching;
            return Next::Steps(reach::prep_steps(&self.task));
        }
        let limb = &model.limbs[self.task.limb];
        let here = limb.worm.map(|j| problem.targets[j]);
        if self.settle_first {
            self.settle_first = false;
            let tol = self.params.follow_deg.to_radians();
            return Next::Steps(vec![reach::settle_here(self.task.limb, here, tol)]);
        }
        if self.phase == 0 && self.task.support.is_none() {
            self.task.support = reach::support_line(&self.task, obs);
            report.events.push(PlanEvent::ReachStarted {
                planner: self.kind(),
            });
        }
        let d = reach::measured_distance(model, &self.task, obs);
        if d <= self.task.tolerance {
            report.events.push(PlanEvent::TargetReached { distance: d });
            return Next::Done;
        }
        if self.phase >= self.params.max_phases {
            return Next::Failed(format!(
                "no convergence in {} phases ({:.1} mm left)",
                self.phase,
                d * 1e3
            ));
        }
        if termination.should_stop() {
            return Next::Failed("stopped before the next GA phase".into());
        }
        let t0 = std::time::Instant::now();
        self.phase_distances.push(d);
        let mut oscillating = false;
        if let Some(v) = &self.vs {
            let n = self.phase_distances.len();
            if n > v.oscillation_phases
                && self.phase_distances[n - 1 - v.oscillation_phases] - d < v.oscillation_mm * 1e-3
            {
                oscillating = true;
                self.oscillations += 1;
                report.events.push(PlanEvent::Oscillation {
                    phase: self.phase,
                    elitism_abandoned: v.abandon_elitism,
                });
            }
        }
        let base = problem.plan_base;
        let plan = plan_phase_with(
            model,
            &self.task,
            &self.params,
            self.vs.as_ref(),
            &self.known,
            oscillating,
            &base,
            problem.targets,
            self.phase,
            &mut self.rng,
        );
        let took = t0.elapsed().as_secs_f64();
        self.phase_times.push(took);
        report.plan_time = Some(took);
        report.events.push(PlanEvent::GaPhase {
            phase: self.phase,
            distance: d,
            plan_distance: plan.distance,
        });
        report
            .telemetry
            .extend(plan.generations.iter().cloned().map(Telemetry::Generation));
        self.history.extend(plan.generations);
        let path: Vec<[f64; 3]> = std::iter::once(here).chain(plan.path).collect();
        report.telemetry.push(Telemetry::CupPath(reach::cup_path(
            model,
            &self.task,
            &base,
            problem.targets,
            &path,
        )));
        self.phase += 1;
        let line = Polyline::at_peak_speed(path, self.params.exec_speed, 0.05);
        Next::Steps(vec![Step::Swing {
            limb: self.task.limb,
            path: SwingPath::Joints(LimbPath::Polyline(line)),
            settle: Some(Settle {
                tolerance: self.params.follow_deg.to_radians(),
                timeout: None,
            }),
            approach: None,
        }])
    }
}
