//! The planning clock: thinking takes simulated time.
//!
//! On the paper's robot the planner ran on the robot's own computer while the obstacle
//! moved. Here every planner call (`solve`, `next`, `swing`) is charged a latency: under
//! [`PlanningClock::Modelled`] its counted work ([`crate::kin::work`]) at the calibrated
//! costs ([`WorkCosts::CALIBRATED`]) × `cpu_factor` (deterministic), under
//! [`PlanningClock::Measured`] its thread CPU time × `cpu_factor` (not deterministic),
//! under [`PlanningClock::Free`] nothing. While the computer is busy:
//! - a decision of `next` (new steps) is held back: the executor has no steps, so the
//!   robot holds where the plan has it (the stance held by the executor);
//! - a decision of `swing` (a bend, a slow-down, a new path) is held back: the swing goes on
//!   at the last rate with the last bend, i.e. the robot keeps executing its last command;
//! - no new call reaches the planner (its computer is busy), so a search that takes 0.5 s
//!   blinds the corrector for 0.5 s.
//!
//! A decision is applied at the first control tick at or after `start + latency − period`:
//! each tick has one control period of computing in it, so a call that fits in one period
//! acts on the tick it was made (as with the free clock).

use crate::kin::work::{self, WorkCosts};
use crate::plan::step::LimbPath;
use crate::plan::{
    CallKind, Next, Param, Planner, PlannerKind, PlanningCall, Problem, Report, Solution,
    SwingControl, SwingState, Termination,
};
use crate::scenario::{PlanningClock, PlanningSpec};

/// A decision held back until the computer is done.
enum Pending {
    Next(Next),
    Swing {
        /// The path of the swing it was made for (a decision for another swing is stale).
        for_path: LimbPath,
        decided: Box<SwingState>,
        control: SwingControl,
    },
}

/// The planning clock of one run.
pub struct Clock {
    spec: PlanningSpec,
    /// s: the control period.
    period: f64,
    /// s: when the computer is free again.
    busy_until: f64,
    pending: Option<Pending>,
    /// The rate of the last `Follow` the executor got (what it keeps doing while busy).
    last_rate: f64,
    /// Every call that did work, in order.
    calls: Vec<PlanningCall>,
    /// Calls not yet handed to the recorder.
    unreported: usize,
}

impl Clock {
    pub fn new(spec: PlanningSpec, control_period: f64) -> Clock {
        Clock {
            spec,
            period: control_period,
            busy_until: f64::NEG_INFINITY,
            pending: None,
            last_rate: 1.0,
            calls: Vec::new(),
            unreported: 0,
        }
    }

    /// Every call that did work so far.
    pub fn calls(&self) -> &[PlanningCall] {
        &self.calls
    }

    /// The calls made since the last time this was asked (for the recorder).
    pub fn take_new_calls(&mut self) -> Vec<PlanningCall> {
        let new = self.calls[self.unreported..].to_vec();
        self.unreported = self.calls.len();
        new
    }

    /// Whether the computer is still busy at `now` (s).
    fn busy(&self, now: f64) -> bool {
        now < self.busy_until - self.period - 1e-9
    }

    /// Runs `f` as one planner call made at `now`, charging it; true when its decision must
    /// wait (the computer is busy past this tick).
    /// `f` returns its result and the seconds of work the planner reported itself (a
    /// planner in another process), which the modelled clock charges beside the counted work.
    fn charge<T>(
        &mut self,
        kind: CallKind,
        now: f64,
        f: impl FnOnce() -> (T, Option<f64>),
    ) -> (T, bool) {
        let (w0, c0) = (work::snapshot(), work::thread_cpu());
        let (out, reported) = f();
        let (w, cpu) = (work::snapshot().since(w0), work::thread_cpu() - c0);
        let reported = reported.filter(|s| s.is_finite() && *s > 0.0);
        let latency = match self.spec.clock {
            PlanningClock::Free => 0.0,
            PlanningClock::Modelled => {
                (WorkCosts::CALIBRATED.seconds(&w) + reported.unwrap_or(0.0)) * self.spec.cpu_factor
            }
            PlanningClock::Measured => cpu * self.spec.cpu_factor,
        };
        if !w.is_empty() || reported.is_some() {
            self.calls.push(PlanningCall {
                kind,
                start: now,
                latency,
                cpu,
                work: w,
            });
        }
        self.busy_until = self.busy_until.max(now) + latency;
        (out, self.busy(now))
    }
}

/// A planner seen through the clock: the runner hands this to the executor every tick.
pub struct Clocked<'a> {
    pub inner: &'a mut dyn Planner,
    pub clock: &'a mut Clock,
    /// s: this tick's simulated time.
    pub now: f64,
}

impl Planner for Clocked<'_> {
    fn kind(&self) -> PlannerKind {
        self.inner.kind()
    }

    fn params(&self) -> Vec<Param> {
        self.inner.params()
    }

    /// A re-check always runs (perception changed); it occupies the computer, so decisions
    /// after it wait for it.
    fn solve(&mut self, problem: &Problem, termination: &Termination) -> Solution {
        let inner = &mut *self.inner;
        self.clock
            .charge(CallKind::Solve, self.now, || {
                (inner.solve(problem, termination), None)
            })
            .0
    }

    fn next(&mut self, problem: &Problem, termination: &Termination, report: &mut Report) -> Next {
        let now = self.now;
        if !self.clock.busy(now) {
            if let Some(Pending::Next(_)) = &self.clock.pending {
                let Some(Pending::Next(n)) = self.clock.pending.take() else {
                    unreachable!()
                };
                return n;
            }
        }
        if self.clock.busy(now) {
            return Next::Steps(Vec::new());
        }
        // A swing decision still waiting belongs to a swing that has ended.
        self.clock.pending = None;
        let inner = &mut *self.inner;
        let (next, wait) = self.clock.charge(CallKind::Next, now, || {
            report.work_seconds = None;
            let n = inner.next(problem, termination, report);
            (n, report.work_seconds.take())
        });
        if wait {
            self.clock.pending = Some(Pending::Next(next));
            return Next::Steps(Vec::new());
        }
        next
    }

    fn swing(
        &mut self,
        problem: &Problem,
        swing: &mut SwingState,
        termination: &Termination,
        report: &mut Report,
    ) -> SwingControl {
        let now = self.now;
        let keep_on = SwingControl::Follow {
            rate: self.clock.last_rate,
        };
        if self.clock.busy(now) {
            return keep_on;
        }
        if let Some(Pending::Swing { for_path, .. }) = &self.clock.pending {
            let same = *for_path == swing.path;
            let Some(Pending::Swing {
                decided, control, ..
            }) = self.clock.pending.take()
            else {
                unreachable!()
            };
            if same {
                return self.apply(swing, *decided, control);
            }
        }
        let mut trial = swing.clone();
        let inner = &mut *self.inner;
        let (control, wait) = self.clock.charge(CallKind::Swing, now, || {
            report.work_seconds = None;
            let c = inner.swing(problem, &mut trial, termination, report);
            (c, report.work_seconds.take())
        });
        if wait {
            self.clock.pending = Some(Pending::Swing {
                for_path: swing.path.clone(),
                decided: Box::new(trial),
                control,
            });
            return keep_on;
        }
        self.apply(swing, trial, control)
    }
}

impl Clocked<'_> {
    /// Applies a corrector's decision to the swing in progress: its bend, and its path if
    /// it replaced it (then with the new path's clock).
    fn apply(
        &mut self,
        swing: &mut SwingState,
        decided: SwingState,
        control: SwingControl,
    ) -> SwingControl {
        swing.offset = decided.offset;
        if decided.path != swing.path {
            swing.path = decided.path;
            swing.s = decided.s;
            swing.approach = decided.approach;
        }
        swing.base = decided.base;
        if let SwingControl::Follow { rate } = control {
            self.clock.last_rate = rate;
        }
        control
    }
}

/// The median and the largest latency of the calls (s); zeros without calls.
pub fn latency_stats(calls: &[PlanningCall]) -> (f64, f64) {
    if calls.is_empty() {
        return (0.0, 0.0);
    }
    let mut l: Vec<f64> = calls.iter().map(|c| c.latency).collect();
    l.sort_by(f64::total_cmp);
    let n = l.len();
    let median = if n % 2 == 1 {
        l[n / 2]
    } else {
        0.5 * (l[n / 2 - 1] + l[n / 2])
    };
    (median, l[n - 1])
}
