//! Batch commands: `suite` (every scenario of a folder), `sweep` and `merge` (randomised
//! runs of one scenario, shards), `compare` (planners side by side), and what they share
//! with `run`: loading a scenario with its model, the planner override, log files. They use
//! the runner and the recorder, never the command line (`cli` uses them).

pub mod compare;
pub mod kinematic;
pub mod log;
pub mod suite;
mod summary;
pub mod sweep;

use crate::error::{BadInput, Result};
use crate::model::RobotModel;
use crate::plan::config::PlannerConfig;
use crate::scenario::Scenario;
use std::path::{Path, PathBuf};

/// Most runs one sweep or comparison may ask for (`--runs`, `--seeds`, `--shard I/N`).
pub const MAX_RUNS: u64 = 1_000_000;

/// Most worker threads (`--threads`).
pub const MAX_THREADS: usize = 256;

/// Where a recording goes by default: `logs/<scenario>-s<seed>.mcap`.
pub fn default_log_path(scenario: &str, seed: u64) -> PathBuf {
    PathBuf::from("logs").join(format!("{scenario}-s{seed}.mcap"))
}

/// Loads a scenario and the robot model it names, and checks them against each other.
pub fn load(path: &Path) -> Result<(Scenario, RobotModel)> {
    let sc = Scenario::load(path)?;
    let model = RobotModel::load(&sc.model_path)?;
    sc.check_model(&model)?;
    PlannerConfig::of(&sc)?.check_model(&sc, &model)?;
    Ok((sc, model))
}

/// `--planner P`: runs the scenario's task with planner `P` (one of
/// [`crate::scenario::PLANNERS`]) instead of its own. Err: `P` cannot do the task.
pub fn override_planner(sc: &mut Scenario, p: &str) -> std::result::Result<(), BadInput> {
    let ok = match p {
        "progressive_ga" | "vsga" | "rrt_connect" => {
            sc.task.reach.is_some() || sc.task.climb.is_some()
        }
        "two_grade" => sc.task.climb.is_some() && sc.task.compliance.is_some(),
        "script" => !sc.task.step.is_empty(),
        "external" => sc.task.external.is_some(),
        // A registered planner's factory decides what it takes.
        other => crate::plan::registry::find(other).is_some(),
    };
    if !ok {
        return Err(BadInput::new(
            &sc.path,
            "--planner",
            format!(
                "{p} cannot do this scenario's task (script needs [[task.step]], progressive_ga, vsga and rrt_connect [task.reach] or [task.climb], two_grade [task.climb] and [task.compliance], external [task.external])"
            ),
        ));
    }
    sc.task.planner = p.to_string();
    Ok(())
}

/// `--external "PROGRAM ARG..."`: runs the scenario's task with an external planner
/// started by this command line (split at white space, no quoting; relative paths from
/// the current folder, where it starts), with the budget of the scenario's
/// `[task.external]` if it has one. Err: an empty command.
pub fn set_external(sc: &mut Scenario, command: &str) -> std::result::Result<(), BadInput> {
    let mut words = command.split_whitespace().map(str::to_string);
    let Some(program) = words.next() else {
        return Err(BadInput::new(&sc.path, "--external", "is empty"));
    };
    let budget = sc
        .task
        .external
        .as_ref()
        .map_or(crate::scenario::external::DEFAULT_BUDGET, |e| e.budget);
    sc.task.external = Some(crate::scenario::external::ExternalSpec {
        command: program,
        args: words.collect(),
        budget,
        dir: Some(PathBuf::from(".")),
    });
    sc.task.planner = "external".into();
    Ok(())
}

/// The files a run reads: the scenario, the model's sidecar and URDF, the rule file.
pub fn input_files(sc: &Scenario, model: &RobotModel) -> Vec<PathBuf> {
    let mut v = vec![
        sc.path.clone(),
        model.sidecar_path.clone(),
        model.urdf_path.clone(),
    ];
    if let Some(c) = &sc.task.compliance {
        v.push(sc.path.parent().unwrap_or(Path::new(".")).join(&c.rules));
    }
    v
}

/// A stable digest (FNV-1a, 64 bit) of what decides a run: the scenario, sidecar and URDF
/// texts and the rule base. Sweep result lines carry it, so `merge` refuses to mix sweeps
/// of different inputs that share a scenario name.
pub fn inputs_digest(sc: &Scenario, model: &RobotModel) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let rules = format!("{:?}", PlannerConfig::of(sc).ok().and_then(|c| c.rules));
    for part in [
        sc.text.as_str(),
        model.sidecar_text.as_str(),
        model.urdf_text.as_str(),
        rules.as_str(),
    ] {
        for b in part.bytes().chain([0xff]) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    }
    format!("{h:016x}")
}
