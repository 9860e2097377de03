//! What planners report: typed events (tests and metrics match on these, never on their
//! text) and telemetry for the recorder.

use super::compliance::ComplianceTick;
use super::progressive_ga::VsRule;
use super::two_grade::Objective;
use super::{GenerationStat, PlannerKind};
use nalgebra::Vector3;

/// The paper's three phases of a swing past a sudden obstacle (Fig. 15).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum ClimbPhase {
    /// The limb follows the first grade's spline.
    One,
    /// The second grade (virtual compliance) bends the limb off the spline.
    Two,
    /// The first grade takes over again with a spline from where the limb is.
    Three,
}

/// Something a planner decided.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanEvent {
    /// A reach planner's balance shift and release are done; the limb is free.
    ReachStarted { planner: PlannerKind },
    /// Method A planned a phase: the cup is `distance` (m) from the target, the phase's
    /// path ends `plan_distance` from it.
    GaPhase {
        phase: usize,
        distance: f64,
        plan_distance: f64,
        /// Individuals the phase's search evaluated.
        evaluations: usize,
    },
    /// The variable-structure GA's oscillation test fired in phase `phase`: `sign`, the
    /// phase distance changed sign (test a, the whole phase); `revisits`, generations whose
    /// elite went back to an earlier configuration (test b); `elitism_abandoned`,
    /// generations in which rule 1 dropped the elitist model for it (0 with the rule off).
    Oscillation {
        phase: usize,
        sign: bool,
        revisits: usize,
        elitism_abandoned: usize,
    },
    /// A variable-structure rule acted in `generations` generations of phase `phase`
    /// (reported only when it acted).
    RuleActed {
        phase: usize,
        rule: VsRule,
        generations: usize,
    },
    /// RRT-Connect found a path.
    PathFound {
        waypoints: usize,
        length: f64,
        millis: f64,
    },
    /// The reach task's cup is within its tolerance of the target (`distance` m).
    TargetReached { distance: f64 },
    /// Method B's first grade chose the objective of a move.
    Objective {
        limb: String,
        fitness: f64,
        /// m, rad
        distance: f64,
        tilt: f64,
        /// Inner runs whose elite met the precision requirement, and how many inner runs
        /// filled NEW POPU.
        precise_runs: usize,
        inner_runs: usize,
        /// s of the limb's spline
        spline_duration: f64,
    },
    /// A swing entered one of the paper's phases. `clearance`: the limb's (phase 3) or the
    /// path ahead's (phase 2) sphere clearance (m); `path_clearance`: phase 3's new path.
    SwingPhase {
        phase: ClimbPhase,
        limb: String,
        clearance: Option<f64>,
        path_clearance: Option<f64>,
        obstacles: Vec<String>,
    },
    /// A baseline re-planned the rest of a swing around `obstacles`.
    Replanned {
        planner: PlannerKind,
        ahead: f64,
        obstacles: Vec<String>,
        waypoints: usize,
        length: f64,
        millis: f64,
        duration: f64,
    },
    /// Method B's phase 3 re-plans the goal: the limb returns its cup to where it stood, and
    /// the first grade runs again with the obstacles known (`why`: the approach is blocked,
    /// or no clear hand-back came within `replan_after` s).
    GoalReplanned {
        limb: String,
        why: String,
        obstacles: Vec<String>,
    },
    /// After a goal re-plan the first grade found no valid path yet (`why`): the robot
    /// waits `wait` s in the three-cup stance and plans again.
    MoveWaiting {
        limb: String,
        why: String,
        wait: f64,
    },
    /// A climb's cup holds: its move is done.
    MoveDone { limb: String },
    /// Every move of a climb is done.
    ClimbComplete,
}

impl std::fmt::Display for PlanEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlanEvent::ReachStarted { planner } => write!(f, "{planner}: reach"),
            PlanEvent::GaPhase {
                phase,
                distance,
                plan_distance,
                evaluations,
            } => write!(
                f,
                "GA phase {phase}: cup {:.1} mm from the target, plan ends {:.1} mm from it ({evaluations} evaluations)",
                distance * 1e3,
                plan_distance * 1e3
            ),
            PlanEvent::Oscillation {
                phase,
                sign,
                revisits,
                elitism_abandoned,
            } => {
                write!(f, "oscillation in GA phase {phase}:")?;
                if *sign {
                    write!(f, " the distance to the target changed sign")?;
                }
                if *revisits > 0 {
                    write!(
                        f,
                        "{} the elite went back to an earlier configuration in {revisits} generation(s)",
                        if *sign { ";" } else { "" }
                    )?;
                }
                if *elitism_abandoned > 0 {
                    write!(
                        f,
                        "; elitist model abandoned in {elitism_abandoned} generation(s)"
                    )?;
                }
                Ok(())
            }
            PlanEvent::RuleActed {
                phase,
                rule,
                generations,
            } => write!(
                f,
                "GA phase {phase}: rule {} acted in {generations} generation(s)",
                rule.name()
            ),
            PlanEvent::PathFound {
                waypoints,
                length,
                millis,
            } => write!(
                f,
                "RRT-Connect: path of {waypoints} waypoints, {length:.2} rad, found in {millis:.1} ms"
            ),
            PlanEvent::TargetReached { distance } => {
                write!(f, "target reached: {:.1} mm", distance * 1e3)
            }
            PlanEvent::Objective {
                limb,
                fitness,
                distance,
                tilt,
                precise_runs,
                inner_runs,
                spline_duration,
            } => write!(
                f,
                "first grade: objective for cup {limb} found (fitness {fitness:.3}, {:.1} mm, tilt {:.1} deg, {precise_runs} of {inner_runs} inner runs precise); spline {spline_duration:.1} s",
                distance * 1e3,
                tilt.to_degrees()
            ),
            PlanEvent::SwingPhase {
                phase,
                limb,
                clearance,
                path_clearance,
                obstacles,
            } => match phase {
                ClimbPhase::One => {
                    write!(f, "phase 1 (first grade): cup {limb} follows the spline")
                }
                ClimbPhase::Two => write!(
                    f,
                    "phase 2 (second grade): virtual compliance on, the path ahead passes {:.1} mm from {}",
                    clearance.unwrap_or(0.0).max(0.0) * 1e3,
                    obstacles.join(", ")
                ),
                ClimbPhase::Three => write!(
                    f,
                    "phase 3 (first grade): clear of the obstacle ({:.1} mm now, {:.1} mm along the rest), the spline resumes to the objective",
                    clearance.unwrap_or(0.0) * 1e3,
                    path_clearance.unwrap_or(0.0) * 1e3
                ),
            },
            PlanEvent::Replanned {
                planner,
                ahead,
                obstacles,
                waypoints,
                length,
                millis,
                duration,
            } => write!(
                f,
                "{planner}: the path ahead passes {:.1} mm from {}: re-planned from where the limb is ({waypoints} waypoints, {length:.2} rad, {millis:.1} ms, {duration:.1} s)",
                ahead.max(0.0) * 1e3,
                obstacles.join(", ")
            ),
            PlanEvent::MoveWaiting { limb, why, wait } => write!(
                f,
                "the re-planned move of cup {limb} has no valid path yet ({why}); waiting {wait:.1} s"
            ),
            PlanEvent::GoalReplanned {
                limb,
                why,
                obstacles,
            } => write!(
                f,
                "phase 3 (first grade): the goal of cup {limb} is re-planned ({why}; {}): the cup returns to where it stood, the first grade runs again",
                obstacles.join(", ")
            ),
            PlanEvent::MoveDone { limb } => {
                write!(f, "cup {limb} holds: the weight shifts onto it")
            }
            PlanEvent::ClimbComplete => write!(f, "climb complete"),
        }
    }
}

/// Which planner method a planning call was.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CallKind {
    Solve,
    Next,
    Swing,
}

/// One planner call, as the planning clock charged it (`/planner/calls`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlanningCall {
    pub kind: CallKind,
    /// s of simulated time when the call was made.
    pub start: f64,
    /// s of simulated time it was charged (0 under the free clock).
    pub latency: f64,
    /// s of the thread's CPU time it took on this machine.
    pub cpu: f64,
    /// What it counted.
    pub work: crate::kin::work::Work,
}

/// What a planner hands the recorder besides events.
#[derive(Debug, Clone)]
pub enum Telemetry {
    /// One GA generation (`/planner`, the paper's Fig. 9).
    Generation(GenerationStat),
    /// A newly planned cup path (world points, m; `/plan/cup_path`).
    CupPath(Vec<Vector3<f64>>),
    /// Method B: the objective configuration the first grade chose (`/plan/objective`).
    Objective(Objective),
    /// Method B: the second grade's inputs, fired rules and outputs (`/compliance`).
    Compliance(ComplianceTick),
    /// A planner call the planning clock charged (`/planner/calls`; added by the runner).
    PlanningCall(PlanningCall),
}
