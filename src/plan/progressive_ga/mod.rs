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

mod params;
mod planner;

pub use super::reach::{ReachTask, BALANCE_SLACK, SURFACE_CLEARANCE};
pub use super::GenerationStat;
pub use params::{GaParams, VsParams};
pub use planner::ProgressiveGa;

use super::ga::{self, Individual};
use crate::kin;
use crate::kin::check::KnownObstacle;
use crate::model::RobotModel;
use nalgebra::{Isometry3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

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
