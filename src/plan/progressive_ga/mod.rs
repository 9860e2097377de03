//! Method A (SPEC §5.1, paper eqs. 1–4, Steps 1–6): the progressive genetic algorithm.
//! A gene is a step direction S ∈ {−ε, 0, +ε} of one active joint (eq. 3, the paper's
//! {−2, 0, +2} with ε the step angle); an individual is m steps of every active joint
//! (eq. 3); its fitness is C_max − d (eq. 4), d the distance from the cup at the end of the
//! individual's path to the target. Reproduction by fitness proportion, crossover with
//! probability Pc over a random mating pool at a random point, mutation with Pm, and the
//! elitist model. Progressive: plan a phase, execute it on the worm motors, plan the next
//! phase from where the robot is, until the cup reaches the target.
//!
//! The plain GA and the variable-structure GA share one evaluation ([`evaluate`]): an
//! individual whose path breaks a joint limit, nears a surface, unbalances the body or
//! touches a known obstacle is aborted, in both. They differ only in eq. 4 vs eq. 5 and in
//! the VSGA's four rules ([`VsRule`]), each switchable, each reported only when it acts.
//!
//! Our addition to the paper (SPEC §2, balance): before the moving limb lets go, the body
//! shifts toward the line through the two holding cups (`balance_margin`), by the same
//! balance step the scripted planner uses; the stance legs then hold that pose.

pub mod evaluate;
mod params;
mod planner;

pub use super::reach::{ReachTask, BALANCE_SLACK, SURFACE_CLEARANCE};
pub use super::GenerationStat;
pub use evaluate::{fitness_eq4, fitness_eq5, Eval, Evaluator};
pub use params::{GaParams, VsParams};
pub use planner::{sign_changes, ProgressiveGa};

use super::ga::{self, Adaptive, Individual};
use super::Termination;
use crate::kin::check::KnownObstacle;
use crate::model::RobotModel;
use nalgebra::Isometry3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// The variable-structure GA's four changes to the plain GA (paper, "Variable structure
/// genetic algorithm").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VsRule {
    /// Rule 1: the elitist model is abandoned in a generation where the search oscillates.
    AbandonElitism,
    /// Rule 2: expectation selection (eqs. 6–7) instead of fitness proportion.
    ExpectationSelection,
    /// Rule 3: a random population replaces one in which almost all individuals aborted.
    Repopulate,
    /// Rule 4: adaptive crossover and mutation probabilities (eqs. 8–9).
    AdaptiveRates,
}

impl VsRule {
    pub const ALL: [VsRule; 4] = [
        VsRule::AbandonElitism,
        VsRule::ExpectationSelection,
        VsRule::Repopulate,
        VsRule::AdaptiveRates,
    ];

    /// The name in logs (`/planner` `rules`) and tables.
    pub fn name(self) -> &'static str {
        match self {
            VsRule::AbandonElitism => "abandon_elitism",
            VsRule::ExpectationSelection => "expectation_selection",
            VsRule::Repopulate => "repopulate",
            VsRule::AdaptiveRates => "adaptive_pc_pm",
        }
    }

    /// Its index in [`PhasePlan::rules`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Whether `vs` switches it on.
    pub fn on(self, vs: &VsParams) -> bool {
        match self {
            VsRule::AbandonElitism => vs.abandon_elitism,
            VsRule::ExpectationSelection => vs.expectation_selection,
            VsRule::Repopulate => vs.repopulate,
            VsRule::AdaptiveRates => vs.adaptive,
        }
    }
}

/// What a phase's search knows besides the problem: the obstacles, whether the phase
/// distance test (a) found the search oscillating before this phase, and where the limb
/// started the phases of the oscillation window before this one (test b).
#[derive(Debug, Clone, Copy, Default)]
pub struct PhaseContext<'a> {
    pub obstacles: &'a [KnownObstacle],
    pub sign_oscillating: bool,
    /// Active-joint configurations (rad), oldest first, the current start excluded.
    pub visited: &'a [[f64; 3]],
}

/// The result of one phase's search.
#[derive(Debug, Clone)]
pub struct PhasePlan {
    /// Joint configurations of the active joints along the elite's path (rad).
    pub path: Vec<[f64; 3]>,
    /// Distance from the path's end to the target (m).
    pub distance: f64,
    pub generations: Vec<GenerationStat>,
    /// Generations in which each rule acted, by [`VsRule::index`].
    pub rules: [usize; 4],
    /// Generations whose elite went back to an earlier configuration (test b). The test
    /// runs for the plain GA too (it cannot act on it).
    pub revisits: usize,
    /// Individuals evaluated: never more than population × (generations + 1).
    pub evaluations: usize,
    /// The termination condition stopped the phase before its budget was spent.
    pub stopped: bool,
}

/// Searches one phase of the plain progressive GA: from `q_all` (the active joints of the
/// task's limb) with the body at `base`, no obstacles known.
pub fn plan_phase(
    model: &RobotModel,
    task: &ReachTask,
    p: &GaParams,
    base: &Isometry3<f64>,
    q_all: &[f64],
    phase: usize,
    rng: &mut ChaCha8Rng,
) -> PhasePlan {
    let unbounded = Termination::default();
    plan_phase_with(
        model,
        task,
        p,
        None,
        &[],
        false,
        base,
        q_all,
        phase,
        rng,
        &unbounded,
    )
}

/// One phase of either GA with the known `obstacles`, under `term`. `vs = None`: the plain
/// progressive GA (eq. 4, no rules); `Some`: the variable-structure GA. `oscillating`: test
/// (a) fired before this phase.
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
    term: &Termination,
) -> PhasePlan {
    let ctx = PhaseContext {
        obstacles,
        sign_oscillating: oscillating,
        visited: &[],
    };
    plan_phase_until(
        model,
        task,
        p,
        vs,
        &VsParams::default(),
        &ctx,
        base,
        q_all,
        phase,
        rng,
        term,
    )
}

/// Whether two active-joint configurations are within `tol` rad on every joint.
fn close(a: &[f64; 3], b: &[f64; 3], tol: f64) -> bool {
    (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
}

/// The GA engine of both variants (Steps 1–5 of one phase). `vs`: the VSGA's parameters
/// (None: the plain GA); `detect`: the oscillation test's parameters when `vs` is None (the
/// plain GA runs test (b) as an observer only).
#[allow(clippy::too_many_arguments)]
pub fn plan_phase_ctx(
    model: &RobotModel,
    task: &ReachTask,
    p: &GaParams,
    vs: Option<&VsParams>,
    detect: &VsParams,
    ctx: &PhaseContext,
    base: &Isometry3<f64>,
    q_all: &[f64],
    phase: usize,
    rng: &mut ChaCha8Rng,
) -> PhasePlan {
    let unbounded = Termination::default();
    plan_phase_until(
        model, task, p, vs, detect, ctx, base, q_all, phase, rng, &unbounded,
    )
}

/// [`plan_phase_ctx`] under `term`, checked before every individual's evaluation: a phase
/// that must stop returns the fittest valid individual evaluated so far
/// ([`PhasePlan::stopped`]).
#[allow(clippy::too_many_arguments)]
pub fn plan_phase_until(
    model: &RobotModel,
    task: &ReachTask,
    p: &GaParams,
    vs: Option<&VsParams>,
    detect: &VsParams,
    ctx: &PhaseContext,
    base: &Isometry3<f64>,
    q_all: &[f64],
    phase: usize,
    rng: &mut ChaCha8Rng,
    term: &Termination,
) -> PhasePlan {
    let stopped = std::cell::Cell::new(false);
    // An individual left unevaluated when the search stops: aborted, fitness 0.
    let evaluate = |ev: &mut Evaluator, genes: &[i8]| -> Option<Eval> {
        if stopped.get() || term.should_stop() {
            stopped.set(true);
            return None;
        }
        Some(ev.eval(genes))
    };
    let test = vs.unwrap_or(detect);
    let eq5 = vs.filter(|v| v.fitness_eq5);
    let mut ev = Evaluator::new(
        model,
        task,
        p,
        ctx.obstacles,
        eq5.map(|v| v.clearance),
        base,
        q_all,
    );
    let d0 = ev.start_distance();
    let fitness = |e: &Eval| match eq5 {
        Some(v) => fitness_eq5(p, v, e),
        None => fitness_eq4(p, e),
    };
    let on = |r: VsRule| vs.is_some_and(|v| r.on(v));
    let allele = |r: &mut ChaCha8Rng| r.random_range(-1i8..=1);
    let n = p.population;
    let n_genes = 3 * p.steps;
    // Step 2: a random population; each individual with its evaluation's validity and end.
    type Meta = (bool, [f64; 3]);
    let random_pop =
        |rng: &mut ChaCha8Rng, ev: &mut Evaluator| -> (Vec<Individual<i8>>, Vec<Meta>) {
            let mut meta = Vec::with_capacity(n);
            let pop = (0..n)
                .map(|_| {
                    let genes: Vec<i8> = (0..n_genes).map(|_| allele(rng)).collect();
                    let e = evaluate(ev, &genes);
                    meta.push(e.as_ref().map_or((false, ev.q0), |e| (e.valid(), e.end)));
                    Individual {
                        genes,
                        fitness: e.as_ref().map_or(0.0, &fitness),
                    }
                })
                .collect();
            (pop, meta)
        };
    let (mut pop, mut meta) = random_pop(rng, &mut ev);
    let mut stats = Vec::with_capacity(p.generations);
    let mut rules_acted = [0usize; 4];
    let mut revisits = 0;
    // Distinct consecutive elites of this phase (their path ends).
    let mut elites: Vec<[f64; 3]> = Vec::new();
    let tol = test.revisit_deg.to_radians();
    let adaptive = vs.map(|v| {
        (
            Adaptive {
                p0: p.pc,
                k: v.k_c,
                p_min: v.pc_min,
                p_max: v.pc_max,
            },
            Adaptive {
                p0: p.pm,
                k: v.k_cm,
                p_min: v.pm_min,
                p_max: v.pm_max,
            },
        )
    });
    // Where the elitist model put the elite: it stays the elite unless strictly beaten (a
    // tie does not make the elite jump to another configuration).
    let mut elite_slot: Option<usize> = None;
    // The phase's evaluation budget (GaParams::generations): the same for every variant.
    let budget = n * (p.generations + 1);
    let mut g = 0;
    while ev.evaluations + n <= budget && !stopped.get() {
        let mut acted = [false; 4];
        let e = match (ga::best(&pop), elite_slot) {
            (b, Some(s)) if pop[s].fitness >= pop[b].fitness => s,
            (b, _) => b,
        };
        let (elite, elite_meta) = (pop[e].clone(), meta[e]);
        // Oscillation test (b): the elite goes back to an earlier configuration.
        let mut revisit = false;
        if test.oscillation_revisit {
            let end = elite_meta.1;
            let new_elite = elites.last().is_none_or(|l| !close(l, &end, tol));
            revisit = ctx.visited.iter().any(|v| close(v, &end, tol))
                || (new_elite && elites.iter().rev().skip(1).any(|v| close(v, &end, tol)));
            if new_elite {
                elites.push(end);
            }
        }
        revisits += revisit as usize;
        let oscillating = ctx.sign_oscillating || revisit;
        // Step 4: reproduction, crossover, mutation.
        let (_, f_mean_now, _) = ga::stats(&pop);
        let mut next = if on(VsRule::ExpectationSelection) && f_mean_now > 0.0 {
            acted[VsRule::ExpectationSelection.index()] = true;
            ga::reproduce_expectation(&pop, n, rng)
        } else {
            ga::reproduce_proportional(&pop, n, rng)
        };
        let (f_best, f_mean, f_worst) = ga::stats(&next);
        let (mut pc_used, mut pm_used) = (p.pc, p.pm);
        match adaptive.filter(|_| on(VsRule::AdaptiveRates)) {
            None => {
                ga::crossover_pool(&mut next, p.pc, rng);
                for ind in next.iter_mut() {
                    ga::mutate(&mut ind.genes, p.pm, rng, allele);
                }
            }
            Some((ac, am)) => {
                acted[VsRule::AdaptiveRates.index()] = f_best > f_worst;
                // Random pairs; each crosses with the Pc of eq. 8 for its fitter parent.
                let mut order: Vec<usize> = (0..next.len()).collect();
                for i in (1..order.len()).rev() {
                    let j = rng.random_range(0..=i);
                    order.swap(i, j);
                }
                let (mut pc_sum, mut pc_n) = (0.0, 0);
                for pair in order.chunks_exact(2) {
                    let f = next[pair[0]].fitness.max(next[pair[1]].fitness);
                    let pc = ga::adaptive_probability(&ac, f, f_worst, f_best, f_mean);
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
                    let pm = ga::adaptive_probability(&am, ind.fitness, f_worst, f_best, f_mean);
                    pm_sum += pm;
                    ga::mutate(&mut ind.genes, pm, rng, allele);
                }
                pc_used = if pc_n > 0 { pc_sum / pc_n as f64 } else { p.pc };
                pm_used = pm_sum / next.len().max(1) as f64;
            }
        }
        // Step 3 for the new generation.
        let mut next_meta = Vec::with_capacity(n);
        for ind in next.iter_mut() {
            let e = evaluate(&mut ev, &ind.genes);
            next_meta.push(e.as_ref().map_or((false, ev.q0), |e| (e.valid(), e.end)));
            ind.fitness = e.as_ref().map_or(0.0, &fitness);
        }
        elite_slot = None;
        if oscillating && on(VsRule::AbandonElitism) {
            acted[VsRule::AbandonElitism.index()] = true;
        } else if let Some(worst) =
            (0..next.len()).min_by(|a, b| next[*a].fitness.total_cmp(&next[*b].fitness))
        {
            // Elitist model: the best so far replaces the worst of the new generation,
            // with its own validity.
            next[worst] = elite;
            next_meta[worst] = elite_meta;
            elite_slot = Some(worst);
        }
        let aborted = next_meta.iter().filter(|m| !m.0).count();
        pop = next;
        meta = next_meta;
        // A re-population costs a population's evaluations; it happens only while the
        // budget leaves a generation to evolve the new population.
        if on(VsRule::Repopulate)
            && vs.is_some_and(|v| aborted as f64 >= v.abort_fraction * n as f64)
            && ev.evaluations + 2 * n <= budget
        {
            acted[VsRule::Repopulate.index()] = true;
            let keep = vs.is_some_and(|v| v.repopulate_keep_elite);
            let b = ga::best(&pop);
            let (best, best_meta) = (pop[b].clone(), meta[b]);
            let (fresh, fresh_meta) = random_pop(rng, &mut ev);
            pop = fresh;
            meta = fresh_meta;
            elite_slot = None;
            if keep && !pop.is_empty() {
                pop[0] = best;
                meta[0] = best_meta;
                elite_slot = Some(0);
            }
        }
        let (b, m, w) = ga::stats(&pop);
        let mut rules = Vec::new();
        for r in VsRule::ALL {
            if acted[r.index()] {
                rules_acted[r.index()] += 1;
                rules.push(r.name().to_string());
            }
        }
        stats.push(GenerationStat {
            phase,
            generation: g,
            best: b,
            mean: m,
            worst: w,
            pc: pc_used,
            pm: pm_used,
            rules,
            aborted,
        });
        g += 1;
    }
    let evaluations = ev.evaluations;
    // The plan is the fittest valid individual (none: stay).
    let mut order: Vec<usize> = (0..pop.len()).filter(|&i| meta[i].0).collect();
    order.sort_by(|a, b| pop[*b].fitness.total_cmp(&pop[*a].fitness));
    if let Some(&i) = order.first() {
        let e = ev.eval(&pop[i].genes);
        return PhasePlan {
            path: e.path,
            distance: e.distance,
            generations: stats,
            rules: rules_acted,
            revisits,
            evaluations,
            stopped: stopped.get(),
        };
    }
    PhasePlan {
        path: Vec::new(),
        distance: d0,
        generations: stats,
        rules: rules_acted,
        revisits,
        evaluations,
        stopped: stopped.get(),
    }
}
