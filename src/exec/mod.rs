//! The step executor: carries out any planner's [`Step`]s, one control tick at a time,
//! on the model alone (leg and stance IK, no physics). It shifts the weight with every
//! holding leg on stance IK of the planned body pose (SPEC §2: never joint-space
//! interpolation of a closed chain), releases and arms cups, waits, swings a free limb
//! along its path (with the planner's per-tick corrector, e.g. Method B's virtual
//! compliance), and presses a cup on until it grips. When it runs out of steps it asks
//! the planner for the next ones. Its output is joint targets and cup commands, which the
//! runner queues for the physics.

mod event;
mod steps;

pub use event::{ExecEvent, StepLabel};

use crate::error::num::mm;
use crate::kin;
use crate::model::RobotModel;
use crate::plan::step::{AnklePath, LimbPath, Settle, Step, SwingPath};
use crate::plan::{
    Next, Observation, Planner, Problem, Report, SwingControl, SwingState, Termination,
};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use std::collections::VecDeque;

/// Most steps that may start and finish within one control tick (a guard against a
/// planner that keeps handing out empty work).
const MAX_STEPS_PER_TICK: usize = 64;

/// A cup command for the physics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CupCommand {
    /// Vacuum on: attach when the conditions hold.
    Arm(usize),
    /// Vacuum off.
    Release(usize),
}

/// What the executor wants this tick.
#[derive(Debug, Clone, Default)]
pub struct Output {
    /// Worm joint targets (rad), model joint order; ankle entries are ignored.
    pub targets: Vec<f64>,
    pub cups: Vec<CupCommand>,
    /// The body pose the plan intends now (for drift measurement).
    pub planned_base: Option<Isometry3<f64>>,
    pub events: Vec<ExecEvent>,
    /// What the planner reported while it was called this tick.
    pub report: Report,
    /// The face error of an attach that just ended, for its Finished event.
    pending_attach_error: Option<f64>,
}

/// The step being carried out.
#[derive(Debug, Clone)]
enum Active {
    Shift {
        from: Isometry3<f64>,
        to: Isometry3<f64>,
        start: f64,
        duration: f64,
        blend: crate::plan::step::Blend,
    },
    Wait {
        start: f64,
        duration: f64,
    },
    Swing {
        state: SwingState,
        settle: Option<Settle>,
        /// When the path's clock reached its end (s).
        ended: Option<f64>,
    },
    Attach {
        limb: usize,
        start: f64,
        timeout: f64,
        creep: Option<crate::plan::step::Creep>,
        /// Where the face must grip (world, m).
        target: Option<Vector3<f64>>,
    },
}

/// The executor's end-condition limits (scenario `[task]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecConfig {
    /// m the measured body may be from its planned pose when a step ends.
    pub drift_limit: f64,
    /// m a cup's face may grip from its target.
    pub attach_tolerance: f64,
}

impl Default for ExecConfig {
    fn default() -> Self {
        ExecConfig {
            drift_limit: 0.02,
            attach_tolerance: 0.01,
        }
    }
}

/// The cup and target of an attach step.
fn attach_of(a: &Active) -> Option<(usize, Option<Vector3<f64>>)> {
    match a {
        Active::Attach { limb, target, .. } => Some((*limb, *target)),
        _ => None,
    }
}

/// Carries out a planner's steps.
#[derive(Debug, Clone, Default)]
pub struct Executor {
    config: ExecConfig,
    /// Per cup: the plan holds on it (it gripped, or held at the start, and was not
    /// released since). One that lets go fails the task.
    held: Vec<bool>,
    /// The step being carried out, as the log names it.
    label: Option<StepLabel>,
    /// Where the last ankle swing set its cup down (face, world, m).
    set_down: Option<Vector3<f64>>,
    /// The body pose the plan holds (world).
    base: Option<Isometry3<f64>>,
    targets: Vec<f64>,
    /// Per cup: where the plan holds its ankle centre while it grips (world). It is where
    /// the commanded joints put the ankle from the planned body when the cup gripped, not
    /// where it was measured: the servos sag about a millimetre under load, and solving
    /// for the measured point makes the limb jump by that much against a rigid hold.
    anchors: Vec<Option<Vector3<f64>>>,
    queue: VecDeque<Step>,
    active: Option<Active>,
    last_time: Option<f64>,
    done: bool,
    failed: Option<String>,
}

impl Executor {
    pub fn new(config: ExecConfig) -> Executor {
        Executor {
            config,
            ..Executor::default()
        }
    }

    /// The planner said the task is done and nothing is left to carry out.
    pub fn done(&self) -> bool {
        self.done
    }

    /// Why the task failed, once it has.
    pub fn failed(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    /// The body pose the plan holds now (the measured one before the first tick).
    pub fn plan_base(&self, obs: &Observation) -> Isometry3<f64> {
        self.base.unwrap_or(obs.base)
    }

    /// The joint targets commanded now (the measured joints before the first tick).
    pub fn targets<'a>(&'a self, obs: &'a Observation) -> &'a [f64] {
        if self.targets.is_empty() {
            obs.q
        } else {
            &self.targets
        }
    }

    /// Drops the steps left and holds where the plan is; the planner is asked for new
    /// ones at the next tick.
    pub fn restart(&mut self) {
        self.queue.clear();
        self.active = None;
        self.label = None;
        self.done = false;
    }

    /// One control tick. `problem` is the planning problem of this tick (its `plan_base`
    /// and `targets` are this executor's, from [`Self::plan_base`] and [`Self::targets`]).
    pub fn tick(
        &mut self,
        model: &RobotModel,
        problem: &Problem,
        planner: &mut dyn Planner,
        termination: &dyn Fn() -> Termination,
    ) -> Output {
        let obs = problem.start;
        let t = obs.time;
        if self.targets.is_empty() {
            self.targets = obs.q.to_vec();
            self.base = Some(obs.base);
            self.anchors = vec![None; model.limbs.len()];
            self.held = obs.cups.iter().map(|c| c.holding()).collect();
        }
        let dt = t - self.last_time.unwrap_or(t);
        self.last_time = Some(t);
        let mut out = Output::default();
        for _ in 0..MAX_STEPS_PER_TICK {
            if self.failed.is_some() || self.done {
                break;
            }
            let Some(active) = self.active.take() else {
                if let Some(step) = self.queue.pop_front() {
                    let (a, label) = self.begin(model, obs, step, &mut out);
                    out.events.push(ExecEvent::Started(label.clone()));
                    // The step's end conditions are judged against it (`end_step`).
                    self.label = Some(label);
                    // A step advances on the tick it starts (its clock at zero).
                    let attach = attach_of(&a);
                    self.active = Some(a);
                    if self.advance(model, problem, planner, termination, 0.0, true, &mut out) {
                        self.active = None;
                        self.step_done(model, obs, attach, &mut out);
                        continue;
                    }
                    break;
                }
                let p = self.problem_now(problem);
                match planner.next(&p, &termination(), &mut out.report) {
                    Next::Steps(steps) if steps.is_empty() => break,
                    Next::Steps(steps) => self.queue.extend(steps),
                    Next::Done => self.done = true,
                    Next::Failed(why) => self.failed = Some(why),
                }
                continue;
            };
            let attach = attach_of(&active);
            self.active = Some(active);
            if self.advance(model, problem, planner, termination, dt, false, &mut out) {
                self.active = None;
                self.step_done(model, obs, attach, &mut out);
                continue;
            }
            break;
        }
        self.check_held(model, obs);
        self.hold_stance(model, obs);
        out.targets = self.targets.clone();
        out.planned_base = self.base;
        out
    }

    /// The problem with this executor's current plan in it.
    fn problem_now<'a>(&'a self, problem: &Problem<'a>) -> Problem<'a> {
        Problem {
            model: problem.model,
            checker: problem.checker,
            environment: problem.environment,
            start: problem.start,
            plan_base: self.base.unwrap_or(problem.plan_base),
            targets: &self.targets,
        }
    }

    /// A step that finished: an attach's cup is held from now on and its face error
    /// judged, then the step's end conditions.
    fn step_done(
        &mut self,
        model: &RobotModel,
        obs: &Observation,
        attach: Option<(usize, Option<Vector3<f64>>)>,
        out: &mut Output,
    ) {
        if let Some((limb, target)) = attach {
            self.held[limb] = true;
            self.attached_error(model, obs, limb, target, out);
        }
        self.end_step(obs, out);
    }

    /// A step's end conditions: the body within the drift limit (`task.drift_limit`, m)
    /// of its planned pose, judged at the end of every step (a step the planner dropped
    /// for a re-plan has no end); logged.
    fn end_step(&mut self, obs: &Observation, out: &mut Output) {
        let Some(step) = self.label.take() else {
            return;
        };
        let base = self.base.unwrap_or(obs.base);
        let drift = (obs.base.translation.vector - base.translation.vector).norm();
        if drift > self.config.drift_limit && self.failed.is_none() {
            self.failed = Some(format!(
                "after the step ({}) the body is {} from its plan (limit {})",
                ExecEvent::Started(step.clone()),
                mm(drift, 1),
                mm(self.config.drift_limit, 1)
            ));
        }
        let attach_error = out.pending_attach_error.take();
        if self.failed.is_none() {
            out.events.push(ExecEvent::Finished {
                step,
                drift,
                attach_error,
            });
        }
    }

    /// An attach's end condition: the face gripped within the tolerance of its target.
    fn attached_error(
        &mut self,
        model: &RobotModel,
        obs: &Observation,
        limb: usize,
        target: Option<Vector3<f64>>,
        out: &mut Output,
    ) {
        let Some(target) = target else {
            return;
        };
        let face = obs.cups[limb].anchor.unwrap_or(obs.cups[limb].face);
        let e = (face - target).norm();
        out.pending_attach_error = Some(e);
        if e > self.config.attach_tolerance && self.failed.is_none() {
            self.failed = Some(format!(
                "cup {} gripped {} from its target (tolerance {})",
                model.limbs[limb].name,
                mm(e, 1),
                mm(self.config.attach_tolerance, 1)
            ));
        }
    }

    /// Every cup the plan holds on must still hold: one that let go fails the task.
    fn check_held(&mut self, model: &RobotModel, obs: &Observation) {
        if self.failed.is_some() {
            return;
        }
        for (l, held) in self.held.iter().enumerate() {
            if *held && !obs.cups[l].holding() {
                let during = self
                    .label
                    .clone()
                    .map(|s| format!(" during the step ({})", ExecEvent::Started(s)))
                    .unwrap_or_default();
                self.failed = Some(format!(
                    "cup {} let go{during} (it is {})",
                    model.limbs[l].name, obs.cups[l].mode
                ));
                return;
            }
        }
    }

    /// Every holding leg from stance IK of the planned body pose, its ankle held where the
    /// plan had it when the cup gripped.
    fn hold_stance(&mut self, model: &RobotModel, obs: &Observation) {
        let base = self.base.unwrap_or(obs.base);
        for (li, limb) in model.limbs.iter().enumerate() {
            if !obs.cups[li].holding() {
                self.anchors[li] = None;
                continue;
            }
            let anchor = *self.anchors[li].get_or_insert_with(|| {
                let mut q = self.targets.clone();
                for &j in &limb.ankle {
                    q[j] = obs.q[j];
                }
                kin::forward(model, &base, &q)[limb.cup_link]
                    .translation
                    .vector
            });
            let w = limb.worm;
            let r = w.map(|j| self.targets[j]);
            match kin::stance_ik(model, li, &base, &anchor, &r) {
                Ok(s) => {
                    for (&j, v) in w.iter().zip(s) {
                        self.targets[j] = v;
                    }
                }
                Err(e) => {
                    if self.failed.is_none() {
                        self.failed = Some(format!(
                            "leg {} cannot hold the planned body pose at t = {:.3} s: {e}",
                            limb.name, obs.time
                        ));
                    }
                }
            }
        }
    }
}
