//! Planners a binary adds to the bench: a [`Registry`] of names and factories, installed
//! once per process ([`install`], done by `trilimb::cli::main_with`). A scenario names a
//! registered planner in `task.planner` like a built-in one, and every command (`run`,
//! `suite`, `sweep`, `compare`) can run it.

use super::reach::ReachTask;
use super::two_grade::ClimbMove;
use super::Planner;
use crate::model::RobotModel;
use crate::scenario::Scenario;
use nalgebra::Vector3;
use std::sync::{Arc, OnceLock};

/// What a factory gets to build a planner for one run.
pub struct PlannerContext<'a> {
    pub model: &'a RobotModel,
    /// The scenario as the run uses it (its `[randomize]` values drawn for `seed`).
    pub scenario: &'a Scenario,
    /// The run's seed: the only source of randomness a planner may use.
    pub seed: u64,
}

impl PlannerContext<'_> {
    /// The model's index of a limb name. Err: the model has no such limb.
    pub fn limb(&self, name: &str) -> Result<usize, String> {
        self.model
            .limb_id(name)
            .ok_or_else(|| format!("the model has no limb '{name}'"))
    }

    /// The scenario's `[task.reach]`, if it has one.
    pub fn reach(&self) -> Result<Option<ReachTask>, String> {
        self.scenario
            .task
            .reach
            .as_ref()
            .map(|r| {
                Ok(ReachTask {
                    limb: self.limb(&r.limb)?,
                    target: Vector3::from(r.target),
                    tolerance: r.tolerance,
                    balance_margin: r.balance_margin,
                    planes: Vec::new(),
                    support: None,
                })
            })
            .transpose()
    }

    /// The scenario's `[[task.climb.move]]` list (empty without a climb).
    pub fn climb(&self) -> Result<Vec<ClimbMove>, String> {
        let Some(c) = &self.scenario.task.climb else {
            return Ok(Vec::new());
        };
        c.moves
            .iter()
            .map(|m| {
                Ok(ClimbMove {
                    limb: self.limb(&m.limb)?,
                    target: Vector3::from(m.target),
                })
            })
            .collect()
    }
}

/// Builds a planner for one run. Err: the planner cannot take the scenario's task (the
/// run is refused with this reason).
pub type Factory =
    Arc<dyn Fn(&PlannerContext) -> Result<Box<dyn Planner>, String> + Send + Sync + 'static>;

/// One registered planner.
#[derive(Clone)]
pub struct Entry {
    name: &'static str,
    doc: &'static str,
    factory: Factory,
}

impl Entry {
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// One line on what the planner does (for `--help`).
    pub fn doc(&self) -> &'static str {
        self.doc
    }

    /// A planner for one run.
    pub fn build(&self, cx: &PlannerContext) -> Result<Box<dyn Planner>, String> {
        (self.factory)(cx)
    }
}

/// Why a name cannot be registered.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RegistryError {
    #[error("planner name '{0}' is taken (a built-in planner or one registered before)")]
    Taken(&'static str),
    #[error("planner name '{0}' is not a lower-case identifier (a-z, 0-9, _; a letter first)")]
    BadName(&'static str),
    #[error("a registry is already installed in this process")]
    Installed,
}

/// Planners by name, beside the built-in ones.
#[derive(Clone, Default)]
pub struct Registry {
    entries: Vec<Entry>,
}

impl Registry {
    /// An empty registry: the built-in planners only.
    pub fn new() -> Registry {
        Registry::default()
    }

    /// Adds `factory` under `name` (a lower-case identifier no built-in planner has).
    pub fn register<F>(
        &mut self,
        name: &'static str,
        doc: &'static str,
        factory: F,
    ) -> Result<&mut Registry, RegistryError>
    where
        F: Fn(&PlannerContext) -> Result<Box<dyn Planner>, String> + Send + Sync + 'static,
    {
        let mut chars = name.chars();
        let ident = chars.next().is_some_and(|c| c.is_ascii_lowercase())
            && chars.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if !ident {
            return Err(RegistryError::BadName(name));
        }
        let builtin = super::PlannerKind::ALL
            .iter()
            .map(|k| k.name())
            .chain([super::PlannerKind::External.name()])
            .any(|n| n == name);
        if builtin || self.get(name).is_some() {
            return Err(RegistryError::Taken(name));
        }
        self.entries.push(Entry {
            name,
            doc,
            factory: Arc::new(factory),
        });
        Ok(self)
    }

    /// The planner registered under `name`.
    pub fn get(&self, name: &str) -> Option<&Entry> {
        self.entries.iter().find(|e| e.name == name)
    }

    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }
}

static INSTALLED: OnceLock<Registry> = OnceLock::new();

/// Makes `registry` the process's: scenarios and commands can name its planners from now
/// on. Once per process (a binary's `main` does it).
pub fn install(registry: Registry) -> Result<(), RegistryError> {
    INSTALLED
        .set(registry)
        .map_err(|_| RegistryError::Installed)
}

/// The registered planner of a name, in the installed registry.
pub fn find(name: &str) -> Option<&'static Entry> {
    INSTALLED.get().and_then(|r| r.get(name))
}

/// Every planner name a scenario may give: the built-in ones, `external`, and the
/// installed registry's.
pub fn names() -> Vec<&'static str> {
    let mut v: Vec<&'static str> = super::PlannerKind::ALL.iter().map(|k| k.name()).collect();
    v.push(super::PlannerKind::External.name());
    if let Some(r) = INSTALLED.get() {
        v.extend(r.entries.iter().map(|e| e.name));
    }
    v
}
