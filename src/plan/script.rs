//! Scripted tasks: the steps of a scenario's `[[task.step]]` list, handed to the
//! executor in order. Its `solve` checks them kinematically before the robot moves.

use super::step::{self, AnkleSwing, Blend, BodyGoal, SwingPath};
use super::{Next, Planner, PlannerKind, Problem, Report, Solution, Status, Termination};
use crate::kin;
use crate::model::RobotModel;
use crate::scenario::Step;
use nalgebra::{Isometry3, Point3, Translation3, Vector3};

/// The scripted-task planner.
pub struct ScriptPlanner {
    steps: Vec<Step>,
    /// Model limb index of each limb name the script uses.
    limbs: Vec<(String, usize)>,
    checked: bool,
    handed_out: bool,
}

impl ScriptPlanner {
    /// A planner for `steps`; Err names a limb the model does not have.
    pub fn new(model: &RobotModel, steps: Vec<Step>) -> Result<Self, String> {
        let mut limbs = Vec::new();
        for s in &steps {
            let name = match s {
                Step::Release { limb } | Step::Swing { limb, .. } | Step::Attach { limb, .. } => {
                    Some(limb)
                }
                Step::ShiftBody { unload, .. } => unload.as_ref(),
                Step::Hold { .. } => None,
            };
            if let Some(n) = name {
                let id = model
                    .limb_id(n)
                    .ok_or_else(|| format!("the model has no limb '{n}'"))?;
                limbs.push((n.clone(), id));
            }
        }
        Ok(ScriptPlanner {
            steps,
            limbs,
            checked: false,
            handed_out: false,
        })
    }

    fn limb(&self, name: &str) -> usize {
        self.limbs
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, id)| *id)
            .expect("every limb name was resolved in ScriptPlanner::new")
    }
}

impl Planner for ScriptPlanner {
    fn kind(&self) -> PlannerKind {
        PlannerKind::Script
    }

    /// Checks the script kinematically before it runs: the body pose after every step and
    /// every swing's path (start, lifted, carried, set down) must be reachable by leg IK,
    /// and every holding leg by stance IK. A script that cannot be executed is
    /// `Infeasible`, naming the step and the leg.
    fn solve(&mut self, problem: &Problem, termination: &Termination) -> Solution {
        if self.checked {
            return Solution::new(Status::Exact, "the script does not depend on obstacles");
        }
        self.checked = true;
        let (model, obs) = (problem.model, problem.start);
        let mut base = obs.base;
        let mut q = obs.q.to_vec();
        let mut holding: Vec<bool> = obs.cups.iter().map(|c| c.holding()).collect();
        let mut ankle: Vec<Vector3<f64>> = obs
            .cups
            .iter()
            .map(|c| c.anchor_ankle.unwrap_or(c.ankle))
            .collect();
        let mut cups = obs.cups.to_vec();
        // From the step in progress on: a re-plan checks what is left to do.
        for (i, step) in self.steps.iter().enumerate() {
            if termination.should_stop() {
                return Solution::new(Status::Timeout, format!("stopped before checking step {i}"));
            }
            let mut views = obs.clone();
            views.cups = &cups;
            match step {
                Step::ShiftBody {
                    by, unload, margin, ..
                } => {
                    base = if let Some(b) = by {
                        Isometry3::from_parts(
                            Translation3::from(base.translation.vector + Vector3::from(*b)),
                            base.rotation,
                        )
                    } else if let Some(u) = unload {
                        step::balance_pose(model, &views, &base, self.limb(u), *margin, &q)
                    } else {
                        step::centroid_pose(&views, &base)
                    };
                }
                Step::Release { limb } => holding[self.limb(limb)] = false,
                Step::Swing { limb, by, lift, .. } => {
                    let l = self.limb(limb);
                    let n = obs.up;
                    let start = ankle[l];
                    let goal = start + Vector3::from(*by);
                    for (what, p) in [
                        ("lifted", start + n * *lift),
                        ("carried", goal + n * *lift),
                        ("set down", goal),
                    ] {
                        let local = base.inverse_transform_point(&Point3::from(p)).coords;
                        let reference = [
                            q[model.limbs[l].worm[0]],
                            q[model.limbs[l].worm[1]],
                            q[model.limbs[l].worm[2]],
                        ];
                        match kin::leg_ik(model, l, &local, &reference) {
                            Ok(s) => {
                                for (&j, v) in model.limbs[l].worm.iter().zip(s) {
                                    q[j] = v;
                                }
                            }
                            Err(e) => {
                                return Solution::new(
                                    Status::Infeasible,
                                    format!(
                                    "step {i} ({}): leg {limb} cannot reach the {what} point: {e}",
                                    step_label(step)
                                ),
                                )
                            }
                        }
                    }
                    ankle[l] = goal;
                }
                Step::Attach { limb, .. } => {
                    let l = self.limb(limb);
                    holding[l] = true;
                    cups[l].mode = super::CupMode::Attached;
                    cups[l].anchor_ankle = Some(ankle[l]);
                    cups[l].anchor = Some(ankle[l] - obs.up * model.cup_geom.face_offset);
                    cups[l].normal = Some(obs.up);
                }
                Step::Hold { .. } => {}
            }
            for (l, h) in holding.iter().enumerate() {
                if !*h {
                    if matches!(step, Step::Release { .. }) {
                        cups[l].mode = super::CupMode::Free;
                    }
                    continue;
                }
                let reference = [
                    q[model.limbs[l].worm[0]],
                    q[model.limbs[l].worm[1]],
                    q[model.limbs[l].worm[2]],
                ];
                match kin::stance_ik(model, l, &base, &ankle[l], &reference) {
                    Ok(s) => {
                        for (&j, v) in model.limbs[l].worm.iter().zip(s) {
                            q[j] = v;
                        }
                    }
                    Err(e) => {
                        return Solution::new(
                            Status::Infeasible,
                            format!(
                                "step {i} ({}): stance leg {} cannot hold the body pose: {e}",
                                step_label(step),
                                model.limbs[l].name
                            ),
                        )
                    }
                }
            }
        }
        Solution::new(
            Status::Exact,
            format!("{} steps, every pose reachable", self.steps.len()),
        )
    }

    /// The scenario's steps on the first call, then done.
    fn next(
        &mut self,
        _problem: &Problem,
        _termination: &Termination,
        _report: &mut Report,
    ) -> Next {
        if self.handed_out {
            return Next::Done;
        }
        self.handed_out = true;
        Next::Steps(self.steps.iter().map(|s| self.to_exec(s)).collect())
    }
}

impl ScriptPlanner {
    /// A scenario step as the executor carries it out.
    fn to_exec(&self, s: &Step) -> step::Step {
        let limb = |name: &str| self.limb(name);
        match s {
            Step::Hold { duration } => step::Step::Wait {
                duration: *duration,
            },
            Step::ShiftBody {
                duration,
                by,
                unload,
                margin,
                ..
            } => step::Step::Shift {
                goal: match (by, unload) {
                    (Some(b), _) => BodyGoal::By(Vector3::from(*b)),
                    (None, Some(u)) => BodyGoal::Unload {
                        limb: limb(u),
                        margin: *margin,
                    },
                    (None, None) => BodyGoal::Centroid,
                },
                duration: *duration,
                blend: Blend::Quintic,
            },
            Step::Release { limb: l } => step::Step::Release { limb: limb(l) },
            Step::Swing {
                limb: l,
                by,
                lift,
                duration,
            } => step::Step::Swing {
                limb: limb(l),
                path: SwingPath::Ankle(AnkleSwing {
                    by: Vector3::from(*by),
                    lift: *lift,
                    duration: *duration,
                }),
                settle: None,
                approach: None,
            },
            Step::Attach { limb: l, timeout } => step::Step::Attach {
                limb: limb(l),
                timeout: *timeout,
                creep: None,
                target: None,
            },
        }
    }
}

fn step_label(s: &Step) -> String {
    match s {
        Step::Hold { duration } => format!("hold {duration} s"),
        Step::ShiftBody { by: Some(b), .. } => {
            format!("shift body by ({:.3}, {:.3}, {:.3}) m", b[0], b[1], b[2])
        }
        Step::ShiftBody {
            unload: Some(l), ..
        } => format!("shift body over the cups other than {l} (balance)"),
        Step::ShiftBody { .. } => "shift body to the centroid of the cups".into(),
        Step::Release { limb } => format!("release cup {limb}"),
        Step::Swing { limb, by, .. } => format!(
            "swing cup {limb} by ({:.3}, {:.3}, {:.3}) m",
            by[0], by[1], by[2]
        ),
        Step::Attach { limb, .. } => format!("attach cup {limb}"),
    }
}
