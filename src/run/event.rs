//! Everything that happens in a run, typed: the physics' events, perception, the planner's
//! solves and decisions, the executor's steps.

use crate::exec::ExecEvent;
use crate::plan::{FaultKind, PlanEvent, PlannerKind, Status};
use crate::sim::SimEvent;

/// Something that happened, with the simulated time (s).
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub time: f64,
    pub kind: EventKind,
}

#[derive(Debug, Clone, PartialEq)]
pub enum EventKind {
    /// The physics.
    Sim(SimEvent),
    /// The planners learned of an obstacle (after the perception latency).
    ObstaclePerceived { name: String },
    /// A planner's solve ended with a status or detail other than the last reported one
    /// (a re-check with the same answer is counted, see [`EventKind::Rechecked`]).
    Planned {
        planner: PlannerKind,
        status: Status,
        detail: String,
    },
    /// The planner re-checked its task `count` times since `since` (s) and answered as it
    /// last reported each time (said once, before its next different answer or at the end).
    Rechecked {
        planner: PlannerKind,
        count: usize,
        since: f64,
    },
    /// A planner decided something.
    Plan(PlanEvent),
    /// The planner broke (crashed, hung past its budget, answered nonsense): the run
    /// stops here.
    PlannerFault {
        planner: PlannerKind,
        kind: FaultKind,
        detail: String,
    },
    /// The executor started a step.
    Exec(ExecEvent),
    /// A scheduled disturbance started (`on`) or ended on a robot link: force N, torque
    /// N·m, world frame.
    Disturbance {
        link: String,
        force: [f64; 3],
        torque: [f64; 3],
        on: bool,
    },
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EventKind::Sim(e) => write!(f, "{e}"),
            EventKind::ObstaclePerceived { name } => write!(f, "obstacle '{name}' perceived"),
            EventKind::Planned {
                planner,
                status,
                detail,
            } => write!(f, "planner {planner}: {} ({detail})", status.name()),
            EventKind::Rechecked {
                planner,
                count,
                since,
            } => write!(
                f,
                "planner {planner}: re-checked {count} time(s) since {since:.3} s, the same answer each time"
            ),
            EventKind::Plan(e) => write!(f, "{e}"),
            EventKind::PlannerFault {
                planner,
                kind,
                detail,
            } => match kind {
                FaultKind::Failed => write!(f, "planner {planner} failed: {detail}"),
                FaultKind::Timeout => write!(f, "planner {planner} timed out: {detail}"),
            },
            EventKind::Exec(e) => write!(f, "{e}"),
            EventKind::Disturbance {
                link,
                force,
                torque,
                on: true,
            } => write!(
                f,
                "disturbance on {link}: force ({:.1}, {:.1}, {:.1}) N, torque ({:.2}, {:.2}, {:.2}) N·m",
                force[0], force[1], force[2], torque[0], torque[1], torque[2]
            ),
            EventKind::Disturbance { link, on: false, .. } => {
                write!(f, "disturbance on {link} ends")
            }
        }
    }
}

/// Says each planner answer once: a solve that answers as the last one reported is counted,
/// and the count said when the answer changes or the run ends.
#[derive(Debug, Default)]
pub struct PlannedOnce {
    last: Option<(PlannerKind, Status, String)>,
    /// Re-checks with the last answer, and the time (s) of the first of them.
    repeats: usize,
    since: f64,
}

impl PlannedOnce {
    /// The events a solve at `time` gives (none, one, or the count and the new answer).
    pub fn solved(
        &mut self,
        time: f64,
        planner: PlannerKind,
        status: Status,
        detail: &str,
    ) -> Vec<Event> {
        if self
            .last
            .as_ref()
            .is_some_and(|(p, s, d)| *p == planner && *s == status && d == detail)
        {
            if self.repeats == 0 {
                self.since = time;
            }
            self.repeats += 1;
            return Vec::new();
        }
        let mut out: Vec<Event> = self.flush(time).into_iter().collect();
        self.last = Some((planner, status, detail.to_string()));
        out.push(Event {
            time,
            kind: EventKind::Planned {
                planner,
                status,
                detail: detail.to_string(),
            },
        });
        out
    }

    /// The count of re-checks not yet said, said at `time` (s), if any.
    pub fn flush(&mut self, time: f64) -> Option<Event> {
        let (planner, ..) = self.last.as_ref()?;
        if self.repeats == 0 {
            return None;
        }
        let e = Event {
            time,
            kind: EventKind::Rechecked {
                planner: *planner,
                count: self.repeats,
                since: self.since,
            },
        };
        self.repeats = 0;
        Some(e)
    }
}
