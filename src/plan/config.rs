//! A scenario's planner and its parameters. The parameter tables of `[task]` (`ga`,
//! `vsga`, `rrt`, `two_grade`) belong to the planners: they are parsed here by the
//! planners' own types (so the TOML parser's spans name the line and the key) and checked
//! against their bounds; the fuzzy rule file of `[task.compliance]` is read here too.

use super::compliance::RuleBase;
use super::progressive_ga::{GaParams, VsParams};
use super::rrt_connect::RrtParams;
use super::two_grade::TwoGradeParams;
use super::PlannerKind;
use crate::error::{toml_error, Result};
use crate::model::RobotModel;
use crate::scenario::{Scenario, Validator};
use serde::Deserialize;
use std::path::Path;

/// The planner a scenario names and every parameter it runs with.
#[derive(Debug, Clone)]
pub struct PlannerConfig {
    pub kind: PlannerKind,
    pub ga: GaParams,
    pub vsga: VsParams,
    pub rrt: RrtParams,
    pub two_grade: TwoGradeParams,
    /// The second grade's fuzzy rule base (`[task.compliance] rules`), when given.
    pub rules: Option<RuleBase>,
}

/// The parameter tables as the file has them.
#[derive(Debug, Default, Deserialize)]
struct Tables {
    #[serde(default)]
    ga: Option<GaParams>,
    #[serde(default)]
    vsga: Option<VsParams>,
    #[serde(default)]
    rrt: Option<RrtParams>,
    #[serde(default)]
    two_grade: Option<TwoGradeParams>,
}

/// The scenario file, read for its `[task]` tables only.
#[derive(Debug, Default, Deserialize)]
struct File {
    #[serde(default)]
    task: Tables,
}

impl PlannerConfig {
    /// The planner and parameters of `sc` (its text parsed again for the parameter
    /// tables). Bad input names the file, the line and the key.
    pub fn of(sc: &Scenario) -> Result<PlannerConfig> {
        let v = Validator::new(&sc.path, &sc.text);
        let kind = PlannerKind::from_name(&sc.task.planner).ok_or_else(|| {
            v.bad(
                "task.planner",
                format!(
                    "unknown planner '{}' (available: {})",
                    sc.task.planner,
                    super::registry::names().join(", ")
                ),
            )
        })?;
        let f: File = toml::from_str(&sc.text).map_err(|e| toml_error(&sc.path, &sc.text, &e))?;
        let t = f.task;
        check_tables(&v, &t)?;
        let rules = match &sc.task.compliance {
            None => None,
            Some(c) => {
                let file = sc.path.parent().unwrap_or(Path::new(".")).join(&c.rules);
                Some(RuleBase::load(&file).map_err(|e| {
                    let inner = match e {
                        crate::error::Error::BadInput(b) => b.to_string(),
                        other => other.to_string(),
                    };
                    v.bad("task.compliance.rules", inner)
                })?)
            }
        };
        Ok(PlannerConfig {
            kind,
            ga: t.ga.unwrap_or_default(),
            vsga: t.vsga.unwrap_or_default(),
            rrt: t.rrt.unwrap_or_default(),
            two_grade: t.two_grade.unwrap_or_default(),
            rules,
        })
    }

    /// Checks the rule file against the model: each bar (`bars`, link-name suffixes) names
    /// a link of every limb that carries contact spheres (a bar without spheres would feel
    /// no obstacle, and its rules would never fire).
    pub fn check_model(&self, sc: &Scenario, model: &RobotModel) -> Result<()> {
        let (Some(c), Some(rules)) = (&sc.task.compliance, &self.rules) else {
            return Ok(());
        };
        let v = Validator::new(&sc.path, &sc.text);
        let file = sc.path.parent().unwrap_or(Path::new(".")).join(&c.rules);
        for (i, bar) in rules.bars.iter().enumerate() {
            for limb in &model.limbs {
                let name = format!("{}_{bar}", limb.name);
                let Some(link) = model.link_id(&name) else {
                    return Err(v.bad(
                        "task.compliance.rules",
                        format!(
                            "{}: bars[{i}]: '{bar}' names link '{name}', which is not in the model {}",
                            file.display(),
                            model.urdf_path.display()
                        ),
                    ));
                };
                if !model.contact_spheres.iter().any(|s| s.link == link) {
                    return Err(v.bad(
                        "task.compliance.rules",
                        format!(
                            "{}: bars[{i}]: link '{name}' carries no contact spheres (sidecar [[bar]] of {})",
                            file.display(),
                            model.sidecar_path.display()
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Each parameter table against its declared ranges (`plan::param`).
fn check_tables(chk: &Validator, t: &Tables) -> Result<()> {
    let named = |table: &str, r: std::result::Result<(), (&str, String)>| {
        r.map_err(|(k, m)| chk.bad(&format!("task.{table}.{k}"), m))
    };
    if let Some(p) = &t.ga {
        named("ga", p.check())?;
    }
    if let Some(p) = &t.vsga {
        named("vsga", p.check())?;
    }
    if let Some(p) = &t.rrt {
        named("rrt", p.check())?;
    }
    if let Some(p) = &t.two_grade {
        named("two_grade", p.check())?;
    }
    Ok(())
}
