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
    /// A planner's solve ended.
    Planned {
        planner: PlannerKind,
        status: Status,
        detail: String,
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
