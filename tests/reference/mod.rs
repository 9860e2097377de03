//! The book's scenario and planner-parameter reference pages as data, for the tests that
//! hold them to the parser (`tests/book.rs`, `tests/book_keys.rs`): each documented key
//! with the bundled file, table and element it is tried at.
#![allow(dead_code)]

use crate::common::root;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use trilimb::scenario::Scenario;

/// Where a table's keys are tried: the bundled file, the key path, the step kind, the
/// element.
#[derive(Debug, Clone)]
pub struct Place {
    pub base: String,
    /// Dotted path with `[]` for an array element: `obstacle[]`, `task.step[]`, "" (top).
    pub path: String,
    /// For `task.step[]`: the step kind the section is about.
    pub kind: Option<String>,
    /// TOML inline table that replaces the array element before a probe.
    pub element: Option<String>,
}

/// One table of the scenario reference: where its keys are tried, and its rows.
#[derive(Debug)]
pub struct Section {
    pub place: Place,
    pub rows: Vec<Row>,
}

#[derive(Debug, Clone)]
pub struct Row {
    pub key: String,
    /// The default cell: a TOML value when in backticks.
    pub default: Option<String>,
    pub example: String,
    /// `key = value` pairs the example needs beside it.
    pub with: Vec<String>,
    /// Keys of the element the example must not have beside it (`and no `key``).
    pub without: Vec<String>,
    /// Keys that bound this one (a minimum and its maximum): a value at a bound is tried
    /// with them at the same value.
    pub partners: Vec<String>,
    /// The type and bounds cells.
    pub ty: String,
    pub bounds: String,
}

/// The text between the first pair of backticks of `cell`.
pub fn ticked(cell: &str) -> Option<String> {
    let a = cell.find('`')?;
    let b = cell[a + 1..].find('`')? + a + 1;
    Some(cell[a + 1..b].to_string())
}

/// Parses the sections of `docs/reference/scenario.md` (marked `<!-- table: ... -->`).
pub fn scenario_sections() -> Vec<Section> {
    let text = std::fs::read_to_string(root().join("docs/reference/scenario.md")).unwrap();
    let mut out: Vec<Section> = Vec::new();
    for line in text.lines() {
        if let Some(spec) = line
            .trim()
            .strip_prefix("<!-- table:")
            .and_then(|s| s.strip_suffix("-->"))
        {
            let mut parts = spec.split(';').map(str::trim);
            let head = parts.next().unwrap();
            let (path, kind) = match head.split_once(" kind=") {
                Some((p, k)) => (p.to_string(), Some(k.to_string())),
                None => (head.to_string(), None),
            };
            let mut s = Section {
                place: Place {
                    base: String::new(),
                    path,
                    kind,
                    element: None,
                },
                rows: vec![],
            };
            for p in parts {
                if let Some(b) = p.strip_prefix("base:") {
                    s.place.base = b.trim().to_string();
                } else if let Some(e) = p.strip_prefix("element:") {
                    s.place.element = Some(e.trim().to_string());
                }
            }
            out.push(s);
        } else if line.starts_with("| `") {
            let cells: Vec<&str> = line.trim_matches('|').split(" | ").collect();
            assert_eq!(
                cells.len(),
                7,
                "a scenario reference row has 7 cells: {line}"
            );
            let s = out.last_mut().expect("a row after a <!-- table --> mark");
            let example_cell = cells[5];
            let (with, without) = match example_cell.split_once(" with ") {
                Some((_, w)) => {
                    let (w, no) = w.split_once(" and no ").unwrap_or((w, ""));
                    let list = |x: &str| -> Vec<String> {
                        x.split("`, `")
                            .map(|x| x.trim_matches('`').to_string())
                            .filter(|x| !x.is_empty())
                            .collect()
                    };
                    (list(w), list(no))
                }
                None => (vec![], vec![]),
            };
            s.rows.push(Row {
                key: ticked(cells[0]).unwrap(),
                default: Some(cells[3].trim())
                    .filter(|c| c.starts_with('`'))
                    .and_then(ticked),
                example: ticked(example_cell).unwrap_or_else(|| panic!("no example: {line}")),
                with,
                without,
                partners: vec![],
                ty: cells[1].trim().to_string(),
                bounds: cells[4].trim().to_string(),
            });
        }
    }
    out
}

/// The rows of the generated `planner-parameters.md`, each with its table's path; a row's
/// example is its default.
pub fn planner_rows() -> Vec<(String, Row)> {
    let text = trilimb::cli::reference::planner_parameters();
    let mut table = String::new();
    let mut out: Vec<(String, Row)> = vec![];
    for line in text.lines() {
        if let Some(t) = line
            .strip_prefix("## `[")
            .and_then(|t| t.strip_suffix("]`"))
        {
            table = t.to_string();
        } else if let Some(pairs) =
            line.strip_prefix("In order (else bad input, naming the first): ")
        {
            for pair in pairs.trim_end_matches('.').split(", ") {
                let keys: Vec<String> = pair.split(' ').filter_map(ticked).collect();
                assert_eq!(keys.len(), 2, "a pair of keys: {pair}");
                for (t, row) in out.iter_mut() {
                    if *t == table {
                        if row.key == keys[0] {
                            row.partners.push(keys[1].clone());
                        } else if row.key == keys[1] {
                            row.partners.push(keys[0].clone());
                        }
                    }
                }
            }
        } else if line.starts_with("| `") {
            let cells: Vec<&str> = line.trim_matches('|').split(" | ").collect();
            out.push((
                table.clone(),
                Row {
                    key: ticked(cells[0]).unwrap(),
                    default: None,
                    example: cells[2].trim().to_string(),
                    with: vec![],
                    without: vec![],
                    partners: vec![],
                    ty: cells[1].trim().to_string(),
                    bounds: cells[3].trim().to_string(),
                },
            ));
        }
    }
    out
}

pub fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Every documented key path (`obstacle[].radius`).
pub fn documented() -> BTreeSet<String> {
    all_documented().iter().map(Documented::name).collect()
}

/// Parses a TOML value written as in a scenario file.
pub fn value(text: &str) -> toml::Value {
    let t: toml::Table = toml::from_str(&format!("v = {text}"))
        .unwrap_or_else(|e| panic!("not a TOML value: {text}: {e}"));
    t["v"].clone()
}

/// The table at `path` in `root` (created when missing); an array element is the first one
/// of `kind`, replaced by `element` when given unless `keep` (and made from it when the
/// array has none).
pub fn table_at<'a>(
    root: &'a mut toml::Value,
    path: &str,
    kind: Option<&str>,
    element: Option<&str>,
    keep: bool,
) -> &'a mut toml::Table {
    let mut cur = root.as_table_mut().unwrap();
    if path.is_empty() {
        return cur;
    }
    let parts: Vec<&str> = path.split('.').collect();
    for (n, part) in parts.iter().enumerate() {
        // An element that has the rest of the path, when there is a rest.
        let next = parts.get(n + 1).map(|p| p.trim_end_matches("[]"));
        let (name, array) = match part.strip_suffix("[]") {
            Some(n) => (n, true),
            None => (*part, false),
        };
        if !array {
            cur = cur
                .entry(name)
                .or_insert_with(|| toml::Value::Table(Default::default()))
                .as_table_mut()
                .unwrap();
            continue;
        }
        let a = cur
            .entry(name)
            .or_insert_with(|| toml::Value::Array(vec![]))
            .as_array_mut()
            .unwrap();
        let fits = |e: &toml::Value| {
            kind.is_none_or(|k| e.get("kind").and_then(|x| x.as_str()) == Some(k))
                && next.is_none_or(|k| e.get(k).is_some())
        };
        let i = a.iter().position(fits);
        let i = match (i, element) {
            (Some(i), Some(e)) if !keep => {
                a[i] = value(e);
                i
            }
            (Some(i), _) => i,
            (None, Some(e)) => {
                a.insert(0, value(e));
                0
            }
            (None, None) => panic!("no element of {path} in the base file"),
        };
        cur = a[i].as_table_mut().unwrap();
    }
    cur
}

/// Parses `doc` as a scenario read from `base` (so its relative paths resolve), with the
/// planner's parameter tables and rule file too.
pub fn parse(base: &Path, doc: &toml::Value) -> Result<Scenario, String> {
    let text = toml::to_string(doc).unwrap();
    let sc = Scenario::parse(base, text).map_err(|e| e.to_string())?;
    trilimb::plan::config::PlannerConfig::of(&sc).map_err(|e| e.to_string())?;
    Ok(sc)
}

/// A documented key and where the tests set it.
pub struct Documented {
    pub place: Place,
    pub row: Row,
}

impl Documented {
    /// The bundled file with `edit` applied to the key's table (the element found as
    /// [`table_at`] does, `keep` as there) and the key's companions set, and its path.
    fn edited(&self, keep: bool, edit: impl FnOnce(&mut toml::Table)) -> (PathBuf, toml::Value) {
        let base = root().join(&self.place.base);
        let mut doc: toml::Value =
            toml::from_str(&std::fs::read_to_string(&base).unwrap()).unwrap();
        let p = &self.place;
        let t = table_at(
            &mut doc,
            &p.path,
            p.kind.as_deref(),
            p.element.as_deref(),
            keep,
        );
        edit(t);
        for k in &self.row.without {
            t.remove(k);
        }
        for w in &self.row.with {
            let (k, v) = w.split_once(" = ").unwrap();
            t.insert(k.trim().to_string(), value(v.trim()));
        }
        (base, doc)
    }

    /// The bundled file with the key taken out (at an element that has it, or the first),
    /// its path, and the index of the element the key belongs to.
    pub fn without(&self) -> (PathBuf, toml::Value, usize) {
        let (base, doc) = self.edited(true, |t| {
            t.remove(&self.row.key);
        });
        let index = match self.place.path.rsplit_once("[]") {
            None => 0,
            Some((arr, _)) => {
                let list = arr.split('.').try_fold(&doc, |v, k| v.get(k)).unwrap();
                let of_kind = |e: &toml::Value| {
                    self.place
                        .kind
                        .as_deref()
                        .is_none_or(|k| e.get("kind").and_then(|x| x.as_str()) == Some(k))
                };
                list.as_array().unwrap().iter().position(of_kind).unwrap()
            }
        };
        (base, doc, index)
    }

    /// The bundled file with `pairs` (`key = value`) set at the key's table, and its path.
    pub fn set(&self, pairs: &[String]) -> (PathBuf, toml::Value) {
        self.edited(false, |t| {
            for p in pairs {
                let (k, v) = p.split_once(" = ").unwrap();
                t.insert(k.trim().to_string(), value(v.trim()));
            }
        })
    }

    pub fn name(&self) -> String {
        join(&self.place.path, &self.row.key)
    }
}

/// Every key of the scenario reference and of the planner tables (whose example is the
/// default, set in a bundled file of that planner).
pub fn all_documented() -> Vec<Documented> {
    let mut v = vec![];
    for s in scenario_sections() {
        for row in s.rows {
            v.push(Documented {
                place: s.place.clone(),
                row,
            });
        }
    }
    for (table, row) in planner_rows() {
        let base = if table == "task.two_grade" {
            "worlds/climb_wall.toml"
        } else {
            "worlds/reach_static.toml"
        };
        let place = Place {
            base: base.into(),
            path: table,
            kind: None,
            element: None,
        };
        v.push(Documented { place, row });
    }
    v
}

/// The bounds `A to B` of a bounds cell, when it is just that (each number may be followed
/// by a parenthesis naming its constant).
pub fn simple_bounds(cell: &str) -> Option<(f64, f64)> {
    let strip = |x: &str| x.split(" (").next().unwrap().trim().to_string();
    let (a, b) = cell.split_once(" to ")?;
    let (a, b) = (strip(a), strip(b));
    if b.contains([',', ';']) || cell.contains(';') {
        return None;
    }
    Some((a.parse().ok()?, b.parse().ok()?))
}

/// A number written as TOML of the type the row says (a range `[v, v]` for "2 floats").
pub fn toml_number(v: f64, ty: &str) -> String {
    match ty {
        "integer" => format!("{}", v as i64),
        "2 floats" => format!("[{v:?}, {v:?}]"),
        _ => format!("{v:?}"),
    }
}
