//! `trilimb sweep SCENARIO --vary KEY=FROM:TO:STEP`: the sweep's runs repeated for each
//! value of one scenario key (a dotted TOML path such as `perception.latency`), so a study
//! like the paper's question of perception latency is one command. Each value's scenario is
//! the file with that key set, validated like any scenario file; the value goes into each
//! result line's `drawn` under the key, where `report` bins by it.

use crate::batch::sweep::{run_sweep, RunLine, SweepOptions};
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

/// Parses `KEY=FROM:TO:STEP` (TO included) or `KEY=V1,V2,...`.
pub fn parse(spec: &str) -> Result<Vary, String> {
    let bad =
        |why: &str| format!("--vary {spec}: {why} (expected KEY=FROM:TO:STEP or KEY=V1,V2,...)");
    let (key, range) = spec.split_once('=').ok_or_else(|| bad("no '='"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(bad("the key is not a dotted TOML path"));
    }
    let num = |s: &str| -> Result<f64, String> {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(&format!("'{s}' is not a finite number")))
    };
    let values = if range.contains(':') {
        let p: Vec<&str> = range.split(':').collect();
        if p.len() != 3 {
            return Err(bad("FROM:TO:STEP needs three numbers"));
        }
        let (a, b, step) = (num(p[0])?, num(p[1])?, num(p[2])?);
        if step <= 0.0 || b < a {
            return Err(bad("need FROM <= TO and STEP > 0"));
        }
        let n = ((b - a) / step + 1e-9).floor() as usize + 1;
        if n > MAX_VALUES {
            return Err(bad(&format!("{n} values, more than {MAX_VALUES}")));
        }
        (0..n)
            .map(|i| ((a + i as f64 * step) * 1e9).round() / 1e9)
            .collect()
    } else {
        range.split(',').map(num).collect::<Result<Vec<_>, _>>()?
    };
    Ok(Vary {
        key: key.to_string(),
        values,
    })
}

/// The scenario with `key` set to `value` (named `<name>@<key>=<value>`, so logs of
/// different values do not share a file name). Err: the file with that value is not a valid
/// scenario (unknown key, out of range...), or `[randomize]` draws the key per run.
pub fn variant(sc: &Scenario, key: &str, value: f64) -> Result<Scenario, String> {
    if key == "perception.latency"
        && sc
            .randomize
            .as_ref()
            .is_some_and(|r| r.perception_latency.is_some())
    {
        return Err(format!(
            "--vary {key}: [randomize] perception_latency draws it for every run"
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
            lines.push(l);
        }
    }
    Ok(lines)
}
