//! The planner a scenario names, built once from its task table: a built-in one, an
//! external process ([`super::external`]), or one of the installed registry's.

use crate::model::RobotModel;
use crate::plan::climb_replan::Avoidance;
use crate::plan::config::PlannerConfig;
use crate::plan::progressive_ga::ProgressiveGa;
use crate::plan::registry::{self, PlannerContext};
use crate::plan::rrt_connect::RrtConnect;
use crate::plan::script::ScriptPlanner;
use crate::plan::two_grade::TwoGrade;
use crate::plan::{Planner, PlannerKind};
use crate::scenario::Scenario;

/// The planner a scenario names, with the parameters of `cfg`, seeded with `seed`. Err:
/// a limb the model does not have, or a task the planner cannot take.
pub fn make_planner(
    model: &RobotModel,
    sc: &Scenario,
    cfg: &PlannerConfig,
    seed: u64,
) -> Result<Box<dyn Planner>, String> {
    let cx = PlannerContext {
        model,
        scenario: sc,
        seed,
    };
    let kind = cfg.kind;
    let reach = cx.reach()?;
    let ga = cfg.ga;
    match (kind, reach) {
        (PlannerKind::Script, _) => Ok(Box::new(ScriptPlanner::new(model, sc.task.step.clone())?)),
        (PlannerKind::External, _) => Ok(Box::new(super::external::ExternalPlanner::new(&cx)?)),
        (PlannerKind::Registered(name), _) => registry::find(name)
            .ok_or_else(|| format!("no planner '{name}' is registered in this binary"))?
            .build(&cx),
        (PlannerKind::ProgressiveGa, Some(task)) => {
            Ok(Box::new(ProgressiveGa::new(task, ga, seed)))
        }
        (PlannerKind::Vsga, Some(task)) => Ok(Box::new(ProgressiveGa::variable_structure(
            task, ga, cfg.vsga, seed,
        ))),
        (PlannerKind::RrtConnect, Some(task)) => Ok(Box::new(RrtConnect::new(task, cfg.rrt, seed))),
        (kind, None) => {
            let moves = cx.climb()?;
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
