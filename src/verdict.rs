//! Pass/fail: the scenario's criteria judged on what the run measured.

use crate::scenario::Criteria;
use serde::Serialize;

pub use crate::error::num::{fixed, mm, short};

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Pass,
    Fail,
    PhysicsDiverged,
    Interrupted,
    Timeout,
    /// The planner found the task infeasible before the robot moved.
    Infeasible,
    /// The planner broke: it crashed, exited early, or answered what cannot be carried
    /// out (an external planner's malformed or out-of-range message).
    PlannerFailed,
}

impl Status {
    /// The status as a machine-readable word.
    pub fn name(&self) -> &'static str {
        match self {
            Status::Pass => "pass",
            Status::Fail => "fail",
            Status::PhysicsDiverged => "physics_diverged",
            Status::Interrupted => "interrupted",
            Status::Timeout => "timeout",
            Status::Infeasible => "infeasible",
            Status::PlannerFailed => "planner_failed",
        }
    }

    pub fn label(&self) -> &'static str {
        match self {
            Status::Pass => "PASS",
            Status::Fail => "FAIL",
            Status::PhysicsDiverged => "FAIL (physics_diverged)",
            Status::Interrupted => "INTERRUPTED",
            Status::Timeout => "FAIL (timeout)",
            Status::Infeasible => "FAIL (infeasible)",
            Status::PlannerFailed => "FAIL (planner_failed)",
        }
    }
}

/// One criterion with what was measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CriterionResult {
    pub name: String,
    pub passed: bool,
    /// The measured value, in words with units.
    pub measured: String,
    /// The limit or expectation.
    pub expected: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    pub status: Status,
    pub criteria: Vec<CriterionResult>,
    /// Why the run stopped early, if it did.
    pub reason: Option<String>,
}

impl Verdict {
    pub fn passed(&self) -> bool {
        self.status == Status::Pass
    }

    /// The criteria that failed.
    pub fn failed(&self) -> impl Iterator<Item = &CriterionResult> {
        self.criteria.iter().filter(|c| !c.passed)
    }

    /// "criterion: measured" of each failed criterion.
    pub fn failed_measured(&self) -> Vec<String> {
        self.failed()
            .map(|c| format!("{}: {}", c.name, c.measured))
            .collect()
    }
}

/// What the runner measured, the inputs of the verdict.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Metrics {
    /// m, largest distance of the body from its planned position
    pub max_body_drift: f64,
    /// rad, largest worm error from its setpoint
    pub max_tracking_error: f64,
    /// Name of the worm joint with the largest error.
    pub worst_joint: String,
    /// (limb, what broke it, load, time s)
    pub cups_lost: Vec<(String, String, f64, f64)>,
    /// (limb, final distance from the goal m), for cup_at criteria; NaN when not attached.
    pub cup_at_error: Vec<(String, f64)>,
    pub task_complete: bool,
    /// s: when the planner first reported the task done (time to goal).
    pub task_time: Option<f64>,
    pub task_failure: Option<String>,
    /// The planner found the task infeasible before the robot moved.
    pub infeasible: bool,
    /// Largest |actual − scheduled| spawn or despawn time, s; and how many were missed.
    pub schedule_error: f64,
    pub schedule_missed: usize,
    pub stalls: Vec<String>,
    /// m, closest approach of the `cup_reaches` cup to its target.
    pub reach_distance: f64,
    /// s, first time the `cup_reaches` cup was within tolerance.
    pub reach_time: Option<f64>,
    /// m, distance the `cup_reaches` cup travelled.
    pub cup_path_length: f64,
    /// rad, summed travel of that limb's worm joints.
    pub joint_travel: f64,
    /// s, wall time of each planning phase.
    pub plan_times: Vec<f64>,
    /// How often a planner reported an oscillation.
    pub oscillations: usize,
    /// rad, largest excursion of a worm joint past a limit, and the joint.
    pub limit_excess: f64,
    pub limit_joint: String,
    /// (limb, surface it holds on at the end, face distance from the `cup_on` target m).
    pub cup_on: Vec<(String, Option<String>, f64)>,
    /// m, smallest gap between a non-cup link and the floor or wall, and the link.
    pub min_surface_gap: f64,
    pub min_surface_gap_link: String,
    /// m, smallest robot–obstacle clearance seen (infinite without obstacles), and the link.
    pub min_clearance: f64,
    pub min_clearance_link: String,
    /// Every strike of a cup that was not held: (limb, what it struck, approach speed m/s,
    /// time s, whether the criterion allows it).
    pub cup_strikes: Vec<(String, String, f64, f64, bool)>,
    /// (limb, largest pull-off N, shear N, peel N·m) while held.
    pub peak_cup_loads: Vec<(String, f64, f64, f64)>,
    /// s of simulated time run
    pub sim_time: f64,
    /// s of simulated time the planning clock charged: the median and the largest over the
    /// run's planner calls that did work, and how many there were.
    pub planning_latency_p50: f64,
    pub planning_latency_max: f64,
    pub planning_calls: usize,
}

/// Judges `m` against `c`. `diverged` and `stopped` end the run as failures regardless.
pub fn judge(
    c: &Criteria,
    m: &Metrics,
    dt: f64,
    diverged: Option<&str>,
    stopped: Option<Status>,
) -> Verdict {
    let mut out = Vec::new();
    let mut push = |name: &str, passed: bool, measured: String, expected: String| {
        out.push(CriterionResult {
            name: name.into(),
            passed,
            measured,
            expected,
        })
    };
    if let Some(lim) = c.max_body_drift {
        push(
            "max_body_drift",
            m.max_body_drift <= lim,
            mm(m.max_body_drift, 3),
            format!("<= {}", mm(lim, 3)),
        );
    }
    if let Some(lim) = c.max_tracking_error_deg {
        let v = m.max_tracking_error.to_degrees();
        push(
            "max_tracking_error_deg",
            v <= lim,
            format!("{} deg ({})", fixed(v, 3), m.worst_joint),
            format!("<= {} deg", fixed(lim, 3)),
        );
    }
    let lost_names: Vec<&str> = m.cups_lost.iter().map(|l| l.0.as_str()).collect();
    let lost_text = if m.cups_lost.is_empty() {
        "none lost".to_string()
    } else {
        m.cups_lost
            .iter()
            .map(|(l, k, v, t)| format!("{l} lost at {} s ({k} {})", fixed(*t, 3), fixed(*v, 2)))
            .collect::<Vec<_>>()
            .join("; ")
    };
    if let Some(held) = &c.cups_held {
        let bad: Vec<&String> = held
            .iter()
            .filter(|h| lost_names.contains(&h.as_str()))
            .collect();
        push(
            "cups_held",
            bad.is_empty(),
            lost_text.clone(),
            format!("cups {} never lost", held.join(", ")),
        );
    }
    if c.no_cup_lost.is_some() {
        push(
            "no_cup_lost",
            m.cups_lost.is_empty(),
            lost_text.clone(),
            "no cup lost".into(),
        );
    }
    if c.expect_cup_lost.is_some() {
        push(
            "expect_cup_lost",
            !m.cups_lost.is_empty(),
            lost_text.clone(),
            "at least one cup lost".into(),
        );
    }
    if let Some(list) = &c.cup_at {
        for a in list {
            let err = m
                .cup_at_error
                .iter()
                .find(|(l, _)| *l == a.limb)
                .map(|e| e.1)
                .unwrap_or(f64::NAN);
            let measured = if err.is_nan() {
                "not attached".to_string()
            } else {
                format!("{} from the goal", mm(err, 2))
            };
            push(
                &format!("cup_at[{}]", a.limb),
                err.is_finite() && err <= a.tolerance,
                measured,
                format!("attached within {}", mm(a.tolerance, 1)),
            );
        }
    }
    if c.task_complete.is_some() {
        let measured = match (&m.task_failure, m.task_complete) {
            (Some(f), _) => format!("failed: {f}"),
            (None, true) => "complete".into(),
            (None, false) => "not finished".into(),
        };
        push(
            "task_complete",
            m.task_complete && m.task_failure.is_none(),
            measured,
            "every step done".into(),
        );
    }
    if c.obstacles_on_schedule.is_some() {
        push(
            "obstacles_on_schedule",
            m.schedule_missed == 0 && m.schedule_error <= dt * 1.0001,
            format!(
                "largest error {} s, {} missed",
                fixed(m.schedule_error, 4),
                m.schedule_missed
            ),
            format!("<= {} s (one step)", fixed(dt, 4)),
        );
    }
    if let Some(r) = &c.cup_reaches {
        push(
            &format!("cup_reaches[{}]", r.limb),
            m.reach_distance <= r.tolerance,
            format!("closest {} from the target", mm(m.reach_distance, 2)),
            format!("<= {}", mm(r.tolerance, 1)),
        );
    }
    if c.no_joint_limit.is_some() {
        let ok = m.limit_excess <= 0.1f64.to_radians();
        push(
            "no_joint_limit",
            ok,
            if m.limit_excess > 0.0 {
                format!(
                    "{} {} deg past its limit",
                    m.limit_joint,
                    fixed(m.limit_excess.to_degrees(), 2)
                )
            } else {
                "within limits".into()
            },
            "every worm joint within its limits (0.1 deg)".into(),
        );
    }
    if let Some(lim) = c.min_clearance {
        let measured = if m.min_clearance.is_finite() {
            format!("{} ({})", mm(m.min_clearance, 1), m.min_clearance_link)
        } else {
            "no obstacle appeared".to_string()
        };
        push(
            "min_clearance",
            m.min_clearance >= lim,
            measured,
            format!(">= {}", mm(lim, 1)),
        );
    }
    if let Some(lim) = c.surface_clearance {
        push(
            "surface_clearance",
            m.min_surface_gap >= lim,
            format!("{} ({})", mm(m.min_surface_gap, 1), m.min_surface_gap_link),
            format!(">= {}", mm(lim, 1)),
        );
    }
    for a in c.cup_on.iter().flatten() {
        let got = m.cup_on.iter().find(|(l, _, _)| *l == a.limb);
        let (passed, measured) = match got {
            Some((_, Some(s), d)) => (
                *s == a.surface && *d <= a.tolerance,
                format!("on the {s}, {} from the target", mm(*d, 2)),
            ),
            _ => (false, "not attached".to_string()),
        };
        push(
            &format!("cup_on[{}]", a.limb),
            passed,
            measured,
            format!("on the {} within {}", a.surface, mm(a.tolerance, 1)),
        );
    }
    if c.no_collision.is_some() {
        let measured = if m.min_clearance.is_finite() {
            format!(
                "smallest clearance {} ({})",
                mm(m.min_clearance, 1),
                m.min_clearance_link
            )
        } else {
            "no obstacle present".into()
        };
        push(
            "no_collision",
            m.min_clearance > 0.0,
            measured,
            "clearance > 0".into(),
        );
    }
    if let Some(cs) = &c.cup_strikes {
        let bad: Vec<String> = m
            .cup_strikes
            .iter()
            .filter(|s| !s.4)
            .map(|(l, what, v, t, _)| {
                format!("{l} struck {what} at {}/s at {} s", mm(*v, 0), fixed(*t, 2))
            })
            .collect();
        push(
            "cup_strikes",
            bad.is_empty(),
            if bad.is_empty() {
                format!(
                    "{} strike(s), all where the cup attached",
                    m.cup_strikes.len()
                )
            } else {
                bad.join("; ")
            },
            format!(
                "a free cup meets a surface only where it attaches (within {}), at most {}/s",
                mm(cs.near, 0),
                mm(cs.max_speed, 0)
            ),
        );
    }
    if c.no_stall.is_some() {
        push(
            "no_stall",
            m.stalls.is_empty(),
            if m.stalls.is_empty() {
                "none".into()
            } else {
                m.stalls.join(", ")
            },
            "no worm stall".into(),
        );
    }
    push(
        "no_physics_blowup",
        diverged.is_none(),
        diverged.unwrap_or("finite").to_string(),
        "finite, bounded state".into(),
    );
    let all = out.iter().all(|c| c.passed);
    let status = match (stopped, diverged) {
        (Some(s), _) => s,
        (None, Some(_)) => Status::PhysicsDiverged,
        (None, None) if all => Status::Pass,
        _ => Status::Fail,
    };
    Verdict {
        status,
        criteria: out,
        reason: diverged.map(|s| s.to_string()),
    }
}
