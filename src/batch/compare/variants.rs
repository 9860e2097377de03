//! The planners `compare` can run by name: the reach planners and the VSGA ablations (the
//! paper's four rules switched off one or all at a time).

use crate::plan::config::PlannerConfig;
use crate::plan::progressive_ga::VsParams;
use crate::plan::PlannerKind;
use crate::scenario::Scenario;

/// A planner `compare` can run: a reach planner, with an edit of the VSGA's rules.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    pub name: &'static str,
    pub kind: PlannerKind,
    /// What the variant changes in the scenario's `[task.vsga]` (VSGA variants only).
    pub edit: Option<fn(&mut VsParams)>,
    pub doc: &'static str,
}

fn rules_off(v: &mut VsParams) {
    v.abandon_elitism = false;
    v.expectation_selection = false;
    v.repopulate = false;
    v.adaptive = false;
}

/// Every planner `compare` takes, by name.
pub const VARIANTS: [Variant; 14] = [
    Variant {
        name: "progressive_ga",
        kind: PlannerKind::ProgressiveGa,
        edit: None,
        doc: "the plain progressive GA: eq. 4, no rules",
    },
    Variant {
        name: "vsga",
        kind: PlannerKind::Vsga,
        edit: None,
        doc: "the variable-structure GA: eq. 5 and the four rules",
    },
    Variant {
        name: "rrt_connect",
        kind: PlannerKind::RrtConnect,
        edit: None,
        doc: "the baseline: RRT-Connect",
    },
    Variant {
        name: "vsga-no-abandon",
        kind: PlannerKind::Vsga,
        edit: Some(|v| v.abandon_elitism = false),
        doc: "the VSGA without rule 1 (abandon the elitist model)",
    },
    Variant {
        name: "vsga-no-expectation",
        kind: PlannerKind::Vsga,
        edit: Some(|v| v.expectation_selection = false),
        doc: "the VSGA without rule 2 (expectation selection)",
    },
    Variant {
        name: "vsga-no-repopulate",
        kind: PlannerKind::Vsga,
        edit: Some(|v| v.repopulate = false),
        doc: "the VSGA without rule 3 (random re-population)",
    },
    Variant {
        name: "vsga-no-adaptive",
        kind: PlannerKind::Vsga,
        edit: Some(|v| v.adaptive = false),
        doc: "the VSGA without rule 4 (adaptive Pc, Pm)",
    },
    Variant {
        name: "vsga-no-rules",
        kind: PlannerKind::Vsga,
        edit: Some(rules_off),
        doc: "eq. 5 alone: the plain GA with the VSGA's fitness",
    },
    Variant {
        name: "vsga-rules-only-fitness4",
        kind: PlannerKind::Vsga,
        edit: Some(|v| v.fitness_eq5 = false),
        doc: "the four rules alone: the plain GA's eq. 4 with the VSGA's rules",
    },
    Variant {
        name: "vsga-only-abandon",
        kind: PlannerKind::Vsga,
        edit: Some(|v| {
            rules_off(v);
            v.abandon_elitism = true;
        }),
        doc: "eq. 5 and rule 1 only",
    },
    Variant {
        name: "vsga-only-expectation",
        kind: PlannerKind::Vsga,
        edit: Some(|v| {
            rules_off(v);
            v.expectation_selection = true;
        }),
        doc: "eq. 5 and rule 2 only",
    },
    Variant {
        name: "vsga-only-repopulate",
        kind: PlannerKind::Vsga,
        edit: Some(|v| {
            rules_off(v);
            v.repopulate = true;
        }),
        doc: "eq. 5 and rule 3 only",
    },
    Variant {
        name: "vsga-only-adaptive",
        kind: PlannerKind::Vsga,
        edit: Some(|v| {
            rules_off(v);
            v.adaptive = true;
        }),
        doc: "eq. 5 and rule 4 only",
    },
    Variant {
        name: "vsga-keep-elite",
        kind: PlannerKind::Vsga,
        edit: Some(|v| v.repopulate_keep_elite = true),
        doc: "the VSGA whose re-population keeps the best individual",
    },
];

/// The names of [`VARIANTS`], `external` (the scenario's `[task.external]`) and the
/// registered planners, for the command line.
pub fn variant_names() -> Vec<&'static str> {
    let others = crate::plan::registry::names()
        .into_iter()
        .filter(|n| !crate::scenario::PLANNERS.contains(n));
    VARIANTS.iter().map(|v| v.name).chain(others).collect()
}

/// The variant of a name.
pub fn variant(name: &str) -> Option<Variant> {
    VARIANTS
        .iter()
        .copied()
        .find(|v| v.name == name)
        .or_else(|| {
            let kind = PlannerKind::from_name(name)
                .filter(|k| matches!(k, PlannerKind::External | PlannerKind::Registered(_)))?;
            Some(Variant {
                name: kind.name(),
                kind,
                edit: None,
                doc: "a planner from outside: external, or one the binary registered",
            })
        })
}

impl Variant {
    /// The planner configuration of `sc` with this variant's planner and rule edit.
    pub fn config(&self, sc: &Scenario) -> crate::error::Result<PlannerConfig> {
        let mut cfg = PlannerConfig::of(sc)?;
        cfg.kind = self.kind;
        if let Some(edit) = self.edit {
            edit(&mut cfg.vsga);
        }
        Ok(cfg)
    }

    /// `sc` as a scenario file that runs this variant: `task.planner` and every
    /// `[task.vsga]` value the variant sets, written into its text (the runner reads the
    /// parameter tables from the text).
    pub fn scenario(&self, sc: &Scenario) -> crate::error::Result<Scenario> {
        let cfg = self.config(sc)?;
        let mut doc: toml::Table = toml::from_str(&sc.text)
            .map_err(|e| crate::error::toml_error(&sc.path, &sc.text, &e))?;
        let task = doc
            .entry("task")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(t) = task {
            t.insert("planner".into(), self.kind.name().into());
            // `--external` gives the table outside the file.
            if let Some(e) = &sc.task.external {
                let mut ext = toml::Table::new();
                ext.insert("command".into(), e.command.clone().into());
                ext.insert("args".into(), e.args.clone().into());
                ext.insert("budget".into(), e.budget.into());
                t.insert("external".into(), toml::Value::Table(ext));
            }
            if self.edit.is_some() {
                // The file's own [task.vsga] values stay; the rule switches are the
                // variant's (they are all it edits).
                let mut vs = match t.get("vsga") {
                    Some(toml::Value::Table(v)) => v.clone(),
                    _ => toml::Table::new(),
                };
                let v = &cfg.vsga;
                for (k, b) in [
                    ("fitness_eq5", v.fitness_eq5),
                    ("abandon_elitism", v.abandon_elitism),
                    ("oscillation_sign", v.oscillation_sign),
                    ("oscillation_revisit", v.oscillation_revisit),
                    ("expectation_selection", v.expectation_selection),
                    ("repopulate", v.repopulate),
                    ("repopulate_keep_elite", v.repopulate_keep_elite),
                    ("adaptive", v.adaptive),
                ] {
                    vs.insert(k.into(), toml::Value::Boolean(b));
                }
                t.insert("vsga".into(), toml::Value::Table(vs));
            }
        }
        let text = toml::to_string(&doc).map_err(|e| {
            crate::error::BadInput::new(&sc.path, "task", format!("cannot write: {e}"))
        })?;
        let mut out = Scenario::parse(&sc.path, text)?;
        out.task.planner = self.kind.name().to_string();
        out.task.external = sc.task.external.clone();
        Ok(out)
    }
}
