//! `trilimb sweep SCENARIO --vary KEY=FROM:TO:STEP`: the sweep's runs repeated for each
//! value of one scenario key (a dotted TOML path such as `perception.latency`), so a study
//! like the paper's question of perception latency is one command. Each value's scenario is
//! the file with that key set, validated like any scenario file; the value goes into each
//! result line's `drawn` under the key, where `report` bins by it.

use crate::batch::sweep::{run_sweep, RunLine, SweepOptions, Varied};
use crate::model::RobotModel;
use crate::scenario::Scenario;

/// A key and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    pub key: String,
    pub values: Vec<f64>,
}

/// The most values one `--vary` may ask for.
pub const MAX_VALUES: usize = 1000;

/// Parses `KEY=FROM:TO:STEP` (TO included) or `KEY=V1,V2,...`: at most [`MAX_VALUES`]
/// values, no value twice (a step finer than the 1e-9 the values are rounded to would
/// repeat them), `seed` refused (a sweep sets each run's seed itself).
pub fn parse(spec: &str) -> Result<Vary, String> {
    let bad =
        |why: &str| format!("--vary {spec}: {why} (expected KEY=FROM:TO:STEP or KEY=V1,V2,...)");
    let (key, range) = spec.split_once('=').ok_or_else(|| bad("no '='"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(bad("the key is not a dotted TOML path"));
    }
    if key == "seed" {
        return Err(format!(
            "--vary {spec}: every run of a sweep has its own seed (--seed, --runs), the scenario's `seed` is not used: vary another key"
        ));
    }
    let num = |s: &str| -> Result<f64, String> {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(&format!("'{s}' is not a finite number")))
    };
    let values: Vec<f64> = if range.contains(':') {
        let p: Vec<&str> = range.split(':').collect();
        if p.len() != 3 {
            return Err(bad("FROM:TO:STEP needs three numbers"));
        }
        let (a, b, step) = (num(p[0])?, num(p[1])?, num(p[2])?);
        if step <= 0.0 || b < a {
            return Err(bad("need FROM <= TO and STEP > 0"));
        }
        // Counted in f64: (TO - FROM) / STEP may be far past any integer type.
        let n = ((b - a) / step + 1e-9).floor() + 1.0;
        if !n.is_finite() || n > MAX_VALUES as f64 {
            return Err(bad(&format!(
                "{} values, more than {MAX_VALUES}",
                crate::error::num::fixed(n, 0)
            )));
        }
        (0..n as usize)
            .map(|i| ((a + i as f64 * step) * 1e9).round() / 1e9)
            .collect()
    } else {
        let n = range.split(',').count();
        if n > MAX_VALUES {
            return Err(bad(&format!("{n} values, more than {MAX_VALUES}")));
        }
        range.split(',').map(num).collect::<Result<Vec<_>, _>>()?
    };
    if let Some((i, v)) = values
        .iter()
        .enumerate()
        .find(|(i, v)| values[..*i].contains(v))
    {
        return Err(bad(&format!(
            "value {v} comes twice (value {} and {}): each value is one sweep",
            values.iter().position(|x| x == v).unwrap_or(0) + 1,
            i + 1
        )));
    }
    Ok(Vary {
        key: key.to_string(),
        values,
    })
}

/// The `[randomize]` item that draws `key` for every run, overriding the file's value (so a
/// sweep varying it would bin by a value no run used). Items that add to a value
/// (`wall_offset`, `position_offset`) leave it meaningful to vary; keys of `[[obstacle]]`
/// entries cannot be varied (they are in a list).
fn drawn_by(sc: &Scenario, key: &str) -> Option<&'static str> {
    let r = sc.randomize.as_ref()?;
    [
        (
            "perception.latency",
            r.perception_latency.is_some(),
            "perception_latency",
        ),
        ("world.floor_friction", r.friction.is_some(), "friction"),
        ("world.wall.friction", r.friction.is_some(), "friction"),
    ]
    .into_iter()
    .find(|(k, drawn, _)| *k == key && *drawn)
    .map(|(_, _, item)| item)
}

/// The scenario with `key` set to `value` (named `<name>@<key>=<value>`, so logs of
/// different values do not share a file name). Err: the file with that value is not a valid
/// scenario (unknown key, out of range...), or `[randomize]` draws the key per run.
pub fn variant(sc: &Scenario, key: &str, value: f64) -> Result<Scenario, String> {
    if let Some(item) = drawn_by(sc, key) {
        return Err(format!(
            "--vary {key}: [randomize] {item} draws it for every run of {}, replacing the file's value: take {item} out of [randomize] to vary it",
            sc.path.display()
        ));
    }
    let mut doc: toml::Table = sc
        .text
        .parse()
        .map_err(|e| format!("{}: {e}", sc.path.display()))?;
    let parts: Vec<&str> = key.split('.').collect();
    let mut table = &mut doc;
    for p in &parts[..parts.len() - 1] {
        table = table
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| format!("--vary {key}: '{p}' is not a table"))?;
    }
    let last = parts[parts.len() - 1];
    let v = match table.get(last) {
        Some(toml::Value::Integer(_)) if value.fract() == 0.0 => toml::Value::Integer(value as i64),
        _ => toml::Value::Float(value),
    };
    table.insert(last.to_string(), v);
    let text = toml::to_string(&doc).map_err(|e| e.to_string())?;
    let mut out =
        Scenario::parse(&sc.path, text).map_err(|e| format!("--vary {key}={value}: {e}"))?;
    out.name = format!("{}@{key}={value}", sc.name);
    // What the command line set over the file (`--planner`, `--external`) holds for every
    // value: the text re-parsed above does not have it.
    out.task.planner = sc.task.planner.clone();
    out.task.external = sc.task.external.clone();
    Ok(out)
}

/// Runs the sweep for each value in turn (each in parallel over its seeds).
pub fn run(
    model: &RobotModel,
    sc: &Scenario,
    vary: &Vary,
    opts: &SweepOptions,
) -> Result<Vec<RunLine>, String> {
    let variants: Vec<Scenario> = vary
        .values
        .iter()
        .map(|v| variant(sc, &vary.key, *v))
        .collect::<Result<_, _>>()?;
    let seeds = crate::batch::sweep::seeds(opts.base_seed, opts.runs, opts.shard).len() as u64;
    let total = seeds.saturating_mul(vary.values.len() as u64);
    if total > crate::batch::MAX_RUNS {
        return Err(format!(
            "--vary {}: {} values x {seeds} runs = {total} runs, more than the {} a sweep may have",
            vary.key,
            vary.values.len(),
            crate::batch::MAX_RUNS
        ));
    }
    // Every value's lines carry the digest of the file as given (the variant's text is that
    // file with the key set), so `merge` knows them for one sweep.
    let inputs = crate::batch::inputs_digest(sc, model);
    let mut lines = Vec::new();
    for (v, s) in vary.values.iter().zip(&variants) {
        if opts.stop.load(std::sync::atomic::Ordering::SeqCst) {
            break;
        }
        if opts.progress {
            say!("{} = {v}:", vary.key);
        }
        for mut l in run_sweep(model, s, opts, &|_| {}) {
            if let Some(o) = l.drawn.as_object_mut() {
                o.insert(vary.key.clone(), serde_json::json!(v));
            } else {
                l.drawn = serde_json::json!({ vary.key.clone(): v });
            }
            l.inputs = Some(inputs.clone());
            l.varied = Some(Varied {
                key: vary.key.clone(),
                value: *v,
            });
            lines.push(l);
        }
    }
    Ok(lines)
}
