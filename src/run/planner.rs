//! The planner a scenario names, built once from its task table.

use crate::model::RobotModel;
use crate::plan::climb_replan::Avoidance;
use crate::plan::config::PlannerConfig;
use crate::plan::progressive_ga::ProgressiveGa;
use crate::plan::reach::ReachTask;
use crate::plan::rrt_connect::RrtConnect;
use crate::plan::script::ScriptPlanner;
use crate::plan::two_grade::{ClimbMove, TwoGrade};
use crate::plan::{Planner, PlannerKind};
use crate::scenario::Scenario;
use nalgebra::Vector3;

/// The planner a scenario names, with the parameters of `cfg`, seeded with `seed`. Err:
/// a limb the model does not have, or a task the planner cannot take.
pub fn make_planner(
    model: &RobotModel,
    sc: &Scenario,
    cfg: &PlannerConfig,
    seed: u64,
) -> Result<Box<dyn Planner>, String> {
    let limb = |name: &str| {
        model
            .limb_id(name)
            .ok_or_else(|| format!("the model has no limb '{name}'"))
    };
    let kind = cfg.kind;
    let reach = match &sc.task.reach {
        Some(r) => Some(ReachTask {
            limb: limb(&r.limb)?,
            target: Vector3::from(r.target),
            tolerance: r.tolerance,
            balance_margin: r.balance_margin,
            planes: Vec::new(),
            support: None,
        }),
        None => None,
    };
    let ga = cfg.ga;
    match (kind, reach) {
        (PlannerKind::Script, _) => Ok(Box::new(ScriptPlanner::new(model, sc.task.step.clone())?)),
        (PlannerKind::ProgressiveGa, Some(task)) => {
            Ok(Box::new(ProgressiveGa::new(task, ga, seed)))
        }
        (PlannerKind::Vsga, Some(task)) => Ok(Box::new(ProgressiveGa::variable_structure(
            task, ga, cfg.vsga, seed,
        ))),
        (PlannerKind::RrtConnect, Some(task)) => Ok(Box::new(RrtConnect::new(task, cfg.rrt, seed))),
        (kind, None) => {
            let moves = sc
                .task
                .climb
                .as_ref()
                .map(|c| {
                    c.moves
                        .iter()
                        .map(|m| {
                            Ok(ClimbMove {
                                limb: limb(&m.limb)?,
                                target: Vector3::from(m.target),
                            })
                        })
                        .collect::<Result<Vec<_>, String>>()
                })
                .transpose()?
                .unwrap_or_default();
            if moves.is_empty() {
                return Err(format!(
                    "planner {kind} needs a [task.reach] or [[task.climb.move]] task"
                ));
            }
            let mut params = cfg.two_grade;
            let avoidance = match kind {
                PlannerKind::RrtConnect => Avoidance::Rrt(cfg.rrt),
                PlannerKind::ProgressiveGa => Avoidance::Ga { ga, vs: None },
                PlannerKind::Vsga => Avoidance::Ga {
                    ga,
                    vs: Some(cfg.vsga),
                },
                _ => Avoidance::Compliance,
            };
            if avoidance != Avoidance::Compliance {
                return Ok(Box::new(TwoGrade::with_avoidance(
                    moves, params, avoidance, seed,
                )));
            }
            if sc.task.compliance.as_ref().is_some_and(|c| !c.enabled) {
                params.compliance = false;
            }
            Ok(Box::new(TwoGrade::new(
                moves,
                params,
                cfg.rules.clone(),
                seed,
            )))
        }
        (kind, Some(_)) => Err(format!("planner {kind} cannot take a reach task")),
    }
}
