//! Method A behind the [`Planner`] trait: the balance shift and release, then one GA
//! phase at a time, each carried out by the executor before the next is planned from
//! where the limb is.

use super::{plan_phase_until, GaParams, GenerationStat, PhaseContext, VsParams, VsRule};
use crate::kin::check::KnownObstacle;
use crate::plan::reach::{self, ReachStage, ReachTask};
use crate::plan::step::{LimbPath, Polyline, Settle, Step, SwingPath};
use crate::plan::{
    Next, Param, PlanEvent, Planner, PlannerKind, Problem, Report, Solution, Telemetry, Termination,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The progressive-GA planner behind the [`Planner`] trait.
pub struct ProgressiveGa {
    task: ReachTask,
    params: GaParams,
    /// Some: the variable-structure GA.
    vs: Option<VsParams>,
    /// Obstacles perception has reported (set by `solve`).
    known: Vec<KnownObstacle>,
    /// The cup's distance to the target at the start of each phase (m).
    pub phase_distances: Vec<f64>,
    /// Where the limb started each phase (active joints, rad).
    phase_starts: Vec<[f64; 3]>,
    /// The oscillation test's parameters when the planner is the plain GA (it observes,
    /// it cannot act).
    detect: VsParams,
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
            phase_starts: Vec::new(),
            detect: VsParams::default(),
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
        let mut all = self.params.declared();
        if let Some(vs) = &self.vs {
            all.extend(vs.declared());
        }
        all
    }

    /// The goal must be in reach of the moving limb at all. A newly perceived obstacle
    /// stops the phase in progress: the next phase is planned from where the limb is
    /// commanded, with the obstacle known.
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
        self.phase_starts.push(here);
        let test = self.vs.unwrap_or(self.detect);
        let sign = test.oscillation_sign
            && sign_changes(
                &self.phase_distances,
                test.oscillation_window,
                test.oscillation_mm * 1e-3,
            ) >= test.oscillation_sign_changes;
        let n = self.phase_starts.len();
        let from = n.saturating_sub(1 + test.oscillation_window);
        let visited = self.phase_starts[from..n - 1].to_vec();
        let base = problem.plan_base;
        let plan = plan_phase_until(
            model,
            &self.task,
            &self.params,
            self.vs.as_ref(),
            &self.detect,
            &PhaseContext {
                obstacles: &self.known,
                sign_oscillating: sign,
                visited: &visited,
            },
            &base,
            problem.targets,
            self.phase,
            &mut self.rng,
            termination,
        );
        if plan.stopped && plan.path.is_empty() {
            return Next::Failed(format!(
                "GA phase {} stopped by its budget with no valid step yet",
                self.phase
            ));
        }
        if sign || plan.revisits > 0 {
            self.oscillations += 1;
            report.events.push(PlanEvent::Oscillation {
                phase: self.phase,
                sign,
                revisits: plan.revisits,
                elitism_abandoned: plan.rules[VsRule::AbandonElitism.index()],
            });
        }
        for r in VsRule::ALL {
            if plan.rules[r.index()] > 0 {
                report.events.push(PlanEvent::RuleActed {
                    phase: self.phase,
                    rule: r,
                    generations: plan.rules[r.index()],
                });
            }
        }
        let took = t0.elapsed().as_secs_f64();
        self.phase_times.push(took);
        report.plan_time = Some(took);
        report.events.push(PlanEvent::GaPhase {
            phase: self.phase,
            distance: d,
            plan_distance: plan.distance,
            evaluations: plan.evaluations,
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

/// How often the phase distance changed sign over the last `window` changes: of the
/// changes d_k − d_(k−1) of the distances `d` (m, one per phase), those of at least `min`
/// in size, in order, and the number of times two successive ones differ in sign
/// (oscillation test (a), `VsParams::oscillation_sign`).
pub fn sign_changes(d: &[f64], window: usize, min: f64) -> usize {
    let from = d.len().saturating_sub(window + 1);
    let signs: Vec<bool> = d[from..]
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|x| x.abs() >= min)
        .map(|x| x > 0.0)
        .collect();
    signs.windows(2).filter(|w| w[0] != w[1]).count()
}
