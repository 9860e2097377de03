//! A planner in another process, in any language (`task.planner = "external"`,
//! `[task.external]`): the bench starts it and talks to it over its standard input and
//! output, one JSON object per line ([`protocol`], `docs/reference/external-protocol.md`),
//! in lockstep with simulated time. At each decision point (a solve, the executor out of
//! steps, a tick of the planner's swing if it asked for those) the bench sends the
//! observation and waits, the simulation standing still, for the answer. A deterministic
//! planner therefore gives the same run bit for bit.
//!
//! A planner that crashes, exits early, answers past its budget or answers what cannot
//! be carried out (malformed JSON, an unknown limb, a waypoint with two angles, an angle
//! past its joint limit, a NaN) is a [`Fault`]: the run stops with `planner_failed` or
//! `timeout`, the log is finished, and the planner's standard error is attached to it.

mod convert;
mod process;
pub mod protocol;
mod steps;

use crate::model::RobotModel;
use crate::plan::registry::PlannerContext;
use crate::plan::{
    Attachment, Fault, FaultKind, Next, Planner, PlannerKind, Problem, Report, Solution, Status,
    SwingControl, SwingState, Termination,
};
use crate::scenario::external::ExternalSpec;
use process::{NoAnswer, Process};
use protocol::{FromPlanner, Hello, ToPlanner, PROTOCOL};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The name of the log attachment that keeps the planner's standard error.
pub const STDERR_ATTACHMENT: &str = "external_planner.stderr.txt";

/// Where the planner process is in its life.
enum Life {
    /// Not started yet: the first decision point starts it.
    Waiting,
    Running(Process),
    /// Stopped (after a fault, or at the end): what its standard error held.
    Over(Option<Vec<u8>>),
}

/// The external planner: the bench's side of the protocol.
pub struct ExternalPlanner {
    spec: ExternalSpec,
    /// The folder it starts in (the scenario's).
    dir: PathBuf,
    model: RobotModel,
    hello: Hello,
    /// s: the longest step (the run's duration).
    duration: f64,
    life: Life,
    next_id: u64,
    swing_ticks: bool,
    fault: Option<Fault>,
}

impl ExternalPlanner {
    /// The planner of the scenario's `[task.external]`. Err: the table is missing.
    pub fn new(cx: &PlannerContext) -> Result<ExternalPlanner, String> {
        let sc = cx.scenario;
        let spec = sc
            .task
            .external
            .clone()
            .ok_or("planner external needs [task.external] command = \"<program>\"")?;
        let dir = spec.dir.clone().unwrap_or_else(|| {
            sc.path
                .parent()
                .filter(|d| !d.as_os_str().is_empty())
                .unwrap_or(Path::new("."))
                .to_path_buf()
        });
        let hello = Hello {
            id: 0,
            protocol: PROTOCOL,
            bench: format!("trilimb {}", env!("CARGO_PKG_VERSION")),
            scenario: sc.name.clone(),
            seed: cx.seed,
            control_period: 1.0 / sc.sim.control_rate,
            duration: sc.duration,
            budget: spec.budget,
            model: convert::model(cx.model),
            world: convert::world(sc),
            task: convert::task(sc),
        };
        Ok(ExternalPlanner {
            spec,
            dir,
            model: cx.model.clone(),
            hello,
            duration: sc.duration,
            life: Life::Waiting,
            next_id: 1,
            swing_ticks: false,
            fault: None,
        })
    }

    /// The program to start: a bare name is looked up on `PATH`; a path is relative
    /// to the scenario's folder.
    fn program(&self) -> PathBuf {
        let c = Path::new(&self.spec.command);
        if c.components().count() > 1 {
            self.dir.join(c)
        } else {
            c.to_path_buf()
        }
    }

    /// Records a fault and stops the process.
    fn broke(&mut self, kind: FaultKind, detail: String) {
        let mut detail = detail;
        if let Life::Running(p) = &mut self.life {
            p.kill();
            let kept = p.stop(process::EXIT_GRACE);
            if let Some(w) = process::last_words(&kept) {
                detail = format!("{detail}; its last line on stderr: {w}");
            }
            self.life = Life::Over(Some(kept));
        }
        if self.fault.is_none() {
            self.fault = Some(Fault { kind, detail });
        }
    }

    /// Sends `msg` and waits for the answer to it. Err: the fault was recorded.
    fn ask(&mut self, msg: &ToPlanner, what: &str) -> Result<FromPlanner, ()> {
        if self.fault.is_some() {
            return Err(());
        }
        if matches!(self.life, Life::Waiting) {
            self.start()?;
        }
        let id = match msg {
            ToPlanner::Hello(h) => h.id,
            ToPlanner::Solve { id, .. }
            | ToPlanner::Next { id, .. }
            | ToPlanner::Swing { id, .. }
            | ToPlanner::End { id } => *id,
        };
        let answer = self.exchange(msg, id, what);
        answer.map_err(|(kind, detail)| self.broke(kind, detail))
    }

    fn exchange(
        &mut self,
        msg: &ToPlanner,
        id: u64,
        what: &str,
    ) -> Result<FromPlanner, (FaultKind, String)> {
        let failed = |d: String| (FaultKind::Failed, d);
        let budget = self.spec.budget;
        let Life::Running(p) = &mut self.life else {
            return Err(failed("the planner is not running".into()));
        };
        let mut line = serde_json::to_vec(msg).map_err(|e| failed(e.to_string()))?;
        line.push(b'\n');
        p.send(line)
            .map_err(|e| failed(format!("message {id} ({what}) could not be sent: {e}")))?;
        let text = loop {
            match p.receive(Duration::from_secs_f64(budget)) {
                Ok(t) if t.trim().is_empty() => continue,
                Ok(t) => break t,
                Err(NoAnswer::Timeout) => {
                    return Err((
                        FaultKind::Timeout,
                        format!(
                            "no answer to message {id} ({what}) within its budget of {budget} s (task.external.budget)"
                        ),
                    ))
                }
                Err(NoAnswer::TooLong) => {
                    return Err(failed(format!(
                        "its answer to message {id} ({what}) is longer than {} bytes",
                        process::MAX_LINE
                    )))
                }
                Err(NoAnswer::Closed { status, error }) => {
                    let how = match (status, error) {
                        (Some(s), _) => format!("it exited ({s})"),
                        (None, Some(e)) => format!("its output failed ({e})"),
                        (None, None) => "it closed its output".into(),
                    };
                    return Err(failed(format!(
                        "{how} before answering message {id} ({what})"
                    )));
                }
            }
        };
        let answer: FromPlanner = serde_json::from_str(&text).map_err(|e| {
            let shown: String = text.chars().take(200).collect();
            failed(format!(
                "its answer to message {id} ({what}) is not a protocol message: {e}: {shown}"
            ))
        })?;
        if answer.id() != id {
            return Err(failed(format!(
                "it answered message {} while message {id} ({what}) was asked",
                answer.id()
            )));
        }
        Ok(answer)
    }

    /// Starts the process and shakes hands.
    fn start(&mut self) -> Result<(), ()> {
        let program = self.program();
        match Process::spawn(&program, &self.spec.args, &self.dir) {
            Ok(p) => self.life = Life::Running(p),
            Err(e) => {
                self.life = Life::Over(None);
                self.fault = Some(Fault {
                    kind: FaultKind::Failed,
                    detail: format!(
                        "task.external.command: cannot start '{}' in {}: {e}",
                        program.display(),
                        self.dir.display()
                    ),
                });
                return Err(());
            }
        }
        let hello = ToPlanner::Hello(Box::new(self.hello.clone()));
        match self.exchange(&hello, 0, "hello") {
            Ok(FromPlanner::Hello {
                protocol,
                swing_ticks,
                ..
            }) if protocol == PROTOCOL => {
                self.swing_ticks = swing_ticks;
                Ok(())
            }
            Ok(FromPlanner::Hello { protocol, .. }) => {
                self.broke(
                    FaultKind::Failed,
                    format!("it speaks protocol {protocol}, the bench speaks {PROTOCOL}"),
                );
                Err(())
            }
            Ok(other) => {
                self.broke(
                    FaultKind::Failed,
                    format!("it answered hello with '{}', not hello", other.name()),
                );
                Err(())
            }
            Err((kind, detail)) => {
                self.broke(kind, detail);
                Err(())
            }
        }
    }

    fn id(&mut self) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        id
    }

    /// The fault in words, for the answer the executor gets from a broken planner.
    fn why(&self) -> String {
        let detail = self
            .fault
            .as_ref()
            .map_or("it broke", |f| f.detail.as_str());
        format!("the external planner: {detail}")
    }

    fn unexpected(&mut self, answer: &FromPlanner, asked: &str, allowed: &str) {
        self.broke(
            FaultKind::Failed,
            format!(
                "it answered message {} ({asked}) with '{}'; {asked} takes {allowed}",
                answer.id(),
                answer.name()
            ),
        );
    }
}

impl Planner for ExternalPlanner {
    fn kind(&self) -> PlannerKind {
        PlannerKind::External
    }

    fn solve(&mut self, problem: &Problem, _termination: &Termination) -> Solution {
        let id = self.id();
        let msg = ToPlanner::Solve {
            id,
            observation: convert::observation(&self.model, problem),
        };
        let Ok(answer) = self.ask(&msg, "solve") else {
            return Solution::new(Status::Timeout, self.why());
        };
        let FromPlanner::Solution {
            status,
            detail,
            restart,
            ..
        } = answer
        else {
            self.unexpected(&answer, "solve", "solution");
            return Solution::new(Status::Timeout, self.why());
        };
        let status = match status.as_str() {
            "exact" => Status::Exact,
            "approximate" => Status::Approximate,
            "timeout" => Status::Timeout,
            "infeasible" => Status::Infeasible,
            other => {
                self.broke(
                    FaultKind::Failed,
                    format!(
                        "message {id} (solve): status '{other}' is not exact, approximate, timeout or infeasible"
                    ),
                );
                return Solution::new(Status::Timeout, self.why());
            }
        };
        Solution {
            status,
            detail,
            restart,
        }
    }

    fn next(&mut self, problem: &Problem, _termination: &Termination, report: &mut Report) -> Next {
        let id = self.id();
        let msg = ToPlanner::Next {
            id,
            observation: convert::observation(&self.model, problem),
        };
        let Ok(answer) = self.ask(&msg, "next") else {
            return Next::Failed(self.why());
        };
        match answer {
            FromPlanner::Steps { steps, work, .. } => {
                let bounds = steps::Bounds {
                    model: &self.model,
                    duration: self.duration,
                    targets: problem.targets,
                };
                let checked = bounds
                    .steps(&steps)
                    .and_then(|s| match work.map(|w| w.seconds) {
                        Some(t) if !t.is_finite() || t < 0.0 => {
                            Err(format!("work.seconds: {t} is not a time"))
                        }
                        t => Ok((s, t)),
                    });
                match checked {
                    Ok((s, t)) => {
                        report.plan_time = t;
                        report.work_seconds = t;
                        Next::Steps(s)
                    }
                    Err(why) => {
                        self.broke(FaultKind::Failed, format!("message {id} (next): {why}"));
                        Next::Failed(self.why())
                    }
                }
            }
            FromPlanner::Done { .. } => Next::Done,
            FromPlanner::Failed { reason, .. } => Next::Failed(reason),
            other => {
                self.unexpected(&other, "next", "steps, done or failed");
                Next::Failed(self.why())
            }
        }
    }

    fn swing(
        &mut self,
        problem: &Problem,
        swing: &mut SwingState,
        _termination: &Termination,
        _report: &mut Report,
    ) -> SwingControl {
        if !self.swing_ticks {
            return SwingControl::Follow { rate: 1.0 };
        }
        let id = self.id();
        let msg = ToPlanner::Swing {
            id,
            observation: convert::observation(&self.model, problem),
            swing: protocol::SwingTick {
                limb: self.model.limbs[swing.limb].name.clone(),
                s: swing.s,
                duration: swing.path.duration(),
                offset: swing.offset,
            },
        };
        let Ok(answer) = self.ask(&msg, "swing") else {
            return SwingControl::Fail(self.why());
        };
        match answer {
            FromPlanner::Follow { rate, offset, .. } => {
                let numbers = std::iter::once(rate).chain(offset.into_iter().flatten());
                if !(0.0..=steps::MAX_RATE).contains(&rate) || !numbers.clone().all(f64::is_finite)
                {
                    self.broke(
                        FaultKind::Failed,
                        format!(
                            "message {id} (swing): rate {rate} is outside [0, {}] or an offset is not finite",
                            steps::MAX_RATE
                        ),
                    );
                    return SwingControl::Fail(self.why());
                }
                if let Some(o) = offset {
                    swing.offset = o;
                }
                SwingControl::Follow { rate }
            }
            FromPlanner::Replan { .. } => SwingControl::Replan,
            FromPlanner::Failed { reason, .. } => SwingControl::Fail(reason),
            other => {
                self.unexpected(&other, "swing", "follow, replan or failed");
                SwingControl::Fail(self.why())
            }
        }
    }

    fn fault(&self) -> Option<Fault> {
        self.fault.clone()
    }

    fn finish(&mut self) -> Vec<Attachment> {
        let kept = match std::mem::replace(&mut self.life, Life::Over(None)) {
            Life::Running(mut p) => {
                let id = self.id();
                let mut line = serde_json::to_vec(&ToPlanner::End { id }).unwrap_or_default();
                line.push(b'\n');
                let _ = p.send(line);
                Some(p.stop(process::EXIT_GRACE))
            }
            Life::Over(kept) => kept,
            Life::Waiting => None,
        };
        kept.map(|data| Attachment {
            name: STDERR_ATTACHMENT.into(),
            media_type: "text/plain".into(),
            data,
        })
        .into_iter()
        .collect()
    }
}
