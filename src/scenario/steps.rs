//! `[[task.step]]` entries read one at a time, so that an error in one names its line,
//! its index, its kind and its key. The steps are an internally tagged enum (`kind =
//! "swing"`), which serde reads through a buffer that forgets where each value was: the
//! toml crate then reports a missing `duration` of the third step at the first step's line.
//! Here each step's text is read again on its own, by the fields of its kind.

use super::{default_lift, fixed, Step};
use crate::error::{key_at, line_of, BadInput, Result};
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
struct Doc {
    #[serde(default)]
    task: Option<Task>,
}

#[derive(Deserialize)]
struct Task {
    #[serde(default)]
    step: Vec<toml::Spanned<toml::Table>>,
}

// The fields of each kind of step, as in `Step` (the conversions below stop a field from
// being added to one and not the other). `kind` is read so that it is not an unknown field.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Hold {
    #[serde(rename = "kind")]
    _kind: String,
    duration: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ShiftBody {
    #[serde(rename = "kind")]
    _kind: String,
    duration: f64,
    #[serde(default, deserialize_with = "fixed::option")]
    by: Option<[f64; 3]>,
    #[serde(default)]
    unload: Option<String>,
    #[serde(default)]
    center: bool,
    #[serde(default)]
    margin: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Release {
    #[serde(rename = "kind")]
    _kind: String,
    limb: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Swing {
    #[serde(rename = "kind")]
    _kind: String,
    limb: String,
    #[serde(deserialize_with = "fixed::array")]
    by: [f64; 3],
    #[serde(default = "default_lift")]
    lift: f64,
    duration: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Attach {
    #[serde(rename = "kind")]
    _kind: String,
    limb: String,
    timeout: f64,
}

/// The kinds of step, as the `kind` key names them.
pub const KINDS: [&str; 5] = ["hold", "shift_body", "release", "swing", "attach"];

fn parse(kind: &str, body: &str) -> std::result::Result<Step, toml::de::Error> {
    Ok(match kind {
        "hold" => {
            let s: Hold = toml::from_str(body)?;
            Step::Hold {
                duration: s.duration,
            }
        }
        "shift_body" => {
            let s: ShiftBody = toml::from_str(body)?;
            Step::ShiftBody {
                duration: s.duration,
                by: s.by,
                unload: s.unload,
                center: s.center,
                margin: s.margin,
            }
        }
        "release" => {
            let s: Release = toml::from_str(body)?;
            Step::Release { limb: s.limb }
        }
        "swing" => {
            let s: Swing = toml::from_str(body)?;
            Step::Swing {
                limb: s.limb,
                by: s.by,
                lift: s.lift,
                duration: s.duration,
            }
        }
        _ => {
            let s: Attach = toml::from_str(body)?;
            Step::Attach {
                limb: s.limb,
                timeout: s.timeout,
            }
        }
    })
}

/// Checks every `[[task.step]]` of `text` on its own. Ok when they all read (or when the
/// file does not parse far enough to find them: the whole file's parse reports that).
pub(super) fn check(path: &Path, text: &str) -> Result<()> {
    let Ok(doc) = toml::from_str::<Doc>(text) else {
        return Ok(());
    };
    for (i, step) in doc
        .task
        .map(|t| t.step)
        .unwrap_or_default()
        .iter()
        .enumerate()
    {
        let span = step.span();
        let line = line_of(text, span.start);
        let here = |loc: String, problem: String| -> crate::error::Error {
            BadInput::new(path, loc, problem).into()
        };
        let kind = match step.get_ref().get("kind") {
            Some(toml::Value::String(k)) if KINDS.contains(&k.as_str()) => k.clone(),
            Some(toml::Value::String(k)) => {
                return Err(here(
                    format!("line {line}: task.step[{i}].kind"),
                    format!("unknown kind '{k}' (one of {})", KINDS.join(", ")),
                ))
            }
            Some(_) => {
                return Err(here(
                    format!("line {line}: task.step[{i}].kind"),
                    "must be a string".into(),
                ))
            }
            None => {
                return Err(here(
                    format!("line {line}: task.step[{i}]"),
                    format!("missing field `kind` (one of {})", KINDS.join(", ")),
                ))
            }
        };
        let own = &text[span.clone()];
        // An array-of-tables entry: its text after the `[[task.step]]` line. An inline
        // table (`step = [{...}]`) is read from its values, without lines inside it.
        let body_start = match own.starts_with("[[") {
            true => span.start + own.find('\n').map_or(own.len(), |n| n + 1),
            false => {
                let value = toml::Value::Table(step.get_ref().clone());
                if let Err(e) = Step::deserialize(value) {
                    return Err(here(
                        format!("line {line}: task.step[{i}] ({kind})"),
                        e.message().trim().to_string(),
                    ));
                }
                continue;
            }
        };
        if let Err(e) = parse(&kind, &text[body_start..span.end]) {
            let loc = match e.span() {
                Some(s) => {
                    let (a, b) = (body_start + s.start, body_start + s.end);
                    match key_at(text, a, b) {
                        Some(k) => format!("line {}: {k} ({kind})", line_of(text, a)),
                        None => format!("line {line}: task.step[{i}] ({kind})"),
                    }
                }
                None => format!("line {line}: task.step[{i}] ({kind})"),
            };
            return Err(here(loc, e.message().trim().to_string()));
        }
    }
    Ok(())
}
