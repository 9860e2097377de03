//! The book under `docs/` against the code, so that it cannot go stale: the generated
//! Reference pages are what the code prints; every key a bundled scenario uses is
//! documented; every documented key is one the parser accepts, with the default the code
//! uses; the channel page names the channels a real log has; the Results index lists every
//! page of `docs/results/`.
//!
//! `TRILIMB_BLESS=1 cargo test --release --test book` rewrites the generated pages.

mod common;

use common::{bin, root};
use std::collections::BTreeSet;
use std::path::Path;
use trilimb::scenario::Scenario;

/// Compares a committed generated page with what the code makes now (or rewrites it).
fn same_as_committed(page: &str, now: &str) {
    let path = root().join(page);
    if std::env::var_os("TRILIMB_BLESS").is_some() {
        std::fs::write(&path, now).unwrap();
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != now {
        let line = committed
            .lines()
            .zip(now.lines())
            .position(|(a, b)| a != b)
            .map_or(committed.lines().count().min(now.lines().count()), |i| i);
        panic!(
            "{page} differs from what the code generates (first at line {}: committed {:?}, now {:?}); \
             run `TRILIMB_BLESS=1 cargo test --release --test book` and commit it",
            line + 1,
            committed.lines().nth(line),
            now.lines().nth(line)
        );
    }
}

#[test]
fn the_cli_reference_is_what_the_parser_prints() {
    let out = std::process::Command::new(bin())
        .args(["docs", "cli"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let now = String::from_utf8(out.stdout).unwrap();
    // The page is the parser's: every command `trilimb --help` lists has its section.
    for c in [
        "run", "suite", "sweep", "merge", "compare", "inspect", "report", "model",
    ] {
        assert!(now.contains(&format!("## `trilimb {c}`")), "{c}");
    }
    same_as_committed("docs/reference/cli.md", &now);
}

#[test]
fn the_planner_parameter_reference_is_the_declarations() {
    let now = trilimb::cli::reference::planner_parameters();
    same_as_committed("docs/reference/planner-parameters.md", &now);
}

#[test]
fn the_channel_reference_is_the_recorder_and_a_real_log_has_those_channels() {
    same_as_committed(
        "docs/reference/channels.md",
        &trilimb::cli::channels::page(),
    );
    // The main job writes every channel: its log's topics and schemas are the page's.
    let dir = common::tmp("book", "channels");
    let log = dir.join("main.mcap");
    let run = std::process::Command::new(bin())
        .current_dir(root())
        .args([
            "run",
            "-q",
            "worlds/climb_wall_sudden_obstacle.toml",
            "--out",
        ])
        .arg(&log)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let out = std::process::Command::new(bin())
        .args(["inspect", "--json"])
        .arg(&log)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let in_log: BTreeSet<(String, String)> = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["topic"].as_str().unwrap().to_string(),
                c["schema"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let documented: BTreeSet<(String, String)> = trilimb::cli::channels::topics()
        .into_iter()
        .map(|(t, s)| (t.to_string(), s))
        .collect();
    assert_eq!(in_log, documented);
    let _ = std::fs::remove_dir_all(&dir);
}

/// One table of the scenario reference: its key path, the bundled file its examples are
/// set in, and its rows.
#[derive(Debug)]
struct Section {
    /// Dotted path with `[]` for an array element: `obstacle[]`, `task.step[]`, "" (top).
    path: String,
    /// For `task.step[]`: the step kind the section is about.
    kind: Option<String>,
    base: String,
    /// TOML inline table that replaces the array element before a probe.
    element: Option<String>,
    rows: Vec<Row>,
}

#[derive(Debug)]
struct Row {
    key: String,
    /// The default cell: a TOML value when in backticks.
    default: Option<String>,
    example: String,
    /// `key = value` pairs the example needs beside it.
    with: Vec<String>,
    /// The type and bounds cells.
    ty: String,
    bounds: String,
}

/// The text between the first pair of backticks of `cell`.
fn ticked(cell: &str) -> Option<String> {
    let a = cell.find('`')?;
    let b = cell[a + 1..].find('`')? + a + 1;
    Some(cell[a + 1..b].to_string())
}

/// Parses the sections of `docs/reference/scenario.md` (marked `<!-- table: ... -->`).
fn scenario_sections() -> Vec<Section> {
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
                path,
                kind,
                base: String::new(),
                element: None,
                rows: vec![],
            };
            for p in parts {
                if let Some(b) = p.strip_prefix("base:") {
                    s.base = b.trim().to_string();
                } else if let Some(e) = p.strip_prefix("element:") {
                    s.element = Some(e.trim().to_string());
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
            let with = match example_cell.split_once(" with ") {
                Some((_, w)) => w
                    .split("`, `")
                    .map(|x| x.trim_matches('`').to_string())
                    .collect(),
                None => vec![],
            };
            s.rows.push(Row {
                key: ticked(cells[0]).unwrap(),
                default: Some(cells[3].trim())
                    .filter(|c| c.starts_with('`'))
                    .and_then(ticked),
                example: ticked(example_cell).unwrap_or_else(|| panic!("no example: {line}")),
                with,
                ty: cells[1].trim().to_string(),
                bounds: cells[4].trim().to_string(),
            });
        }
    }
    out
}

/// The planner tables of the generated `planner-parameters.md`: (table path, key, default).
/// (table, key, default, type, bounds) of every row.
fn planner_rows() -> Vec<(String, String, String, String, String)> {
    let text = trilimb::cli::reference::planner_parameters();
    let mut table = String::new();
    let mut out = vec![];
    for line in text.lines() {
        if let Some(t) = line
            .strip_prefix("## `[")
            .and_then(|t| t.strip_suffix("]`"))
        {
            table = t.to_string();
        } else if line.starts_with("| `") {
            let cells: Vec<&str> = line.trim_matches('|').split(" | ").collect();
            out.push((
                table.clone(),
                ticked(cells[0]).unwrap(),
                cells[2].trim().to_string(),
                cells[1].trim().to_string(),
                cells[3].trim().to_string(),
            ));
        }
    }
    out
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Every documented key path (`obstacle[].radius`).
fn documented() -> BTreeSet<String> {
    let mut d: BTreeSet<String> = scenario_sections()
        .iter()
        .flat_map(|s| {
            s.rows
                .iter()
                .map(|r| join(&s.path, &r.key))
                .collect::<Vec<_>>()
        })
        .collect();
    d.extend(planner_rows().into_iter().map(|(t, k, ..)| join(&t, &k)));
    d
}

fn bundled_scenarios() -> Vec<std::path::PathBuf> {
    let mut v = common::files_with("worlds", "toml");
    v.extend(common::files_with("worlds/sweeps", "toml"));
    v
}

/// Every key path of a TOML value, an array of tables as `key[]`.
fn key_paths(v: &toml::Value, prefix: &str, out: &mut BTreeSet<String>) {
    let Some(t) = v.as_table() else { return };
    for (k, x) in t {
        let p = join(prefix, k);
        out.insert(p.clone());
        match x {
            toml::Value::Array(a) if a.iter().all(|e| e.is_table()) => {
                for e in a {
                    key_paths(e, &format!("{p}[]"), out);
                }
            }
            _ => key_paths(x, &p, out),
        }
    }
}

/// Issue 17 item 28, now against the Reference: every key every bundled scenario uses is
/// documented, at its own table.
#[test]
fn every_key_a_bundled_scenario_uses_is_in_the_reference() {
    let doc = documented();
    let mut missing = vec![];
    let files = bundled_scenarios();
    assert!(files.len() >= 12, "the bundled scenarios are found");
    for f in &files {
        let v: toml::Value = toml::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
        let mut paths = BTreeSet::new();
        key_paths(&v, "", &mut paths);
        for p in paths {
            if !doc.contains(&p) {
                missing.push(format!("{}: {p}", f.display()));
            }
        }
    }
    assert!(missing.is_empty(), "not in docs/reference: {missing:#?}");
}

/// Parses a TOML value written as in a scenario file.
fn value(text: &str) -> toml::Value {
    let t: toml::Table = toml::from_str(&format!("v = {text}"))
        .unwrap_or_else(|e| panic!("not a TOML value: {text}: {e}"));
    t["v"].clone()
}

/// The table at `path` in `root` (created when missing); an array element is the first one
/// of `kind`, replaced by `element` when given unless `keep` (and made from it when the
/// array has none).
fn table_at<'a>(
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
fn parse(base: &Path, doc: &toml::Value) -> Result<Scenario, String> {
    let text = toml::to_string(doc).unwrap();
    let sc = Scenario::parse(base, text).map_err(|e| e.to_string())?;
    trilimb::plan::config::PlannerConfig::of(&sc).map_err(|e| e.to_string())?;
    Ok(sc)
}

/// Every documented key is one the parser accepts: set to its example in the bundled file
/// the section names, the file parses; the same key misspelled is refused, naming it (so
/// the base would have refused an unknown key: the probe can fail).
#[test]
fn every_documented_key_is_accepted_by_the_parser() {
    /// (base file, table path, step kind, element, key, `key = value` pairs to set)
    type Probe = (
        String,
        String,
        Option<String>,
        Option<String>,
        String,
        Vec<String>,
    );
    let mut probes: Vec<Probe> = vec![];
    for s in scenario_sections() {
        for r in &s.rows {
            probes.push((
                s.base.clone(),
                s.path.clone(),
                s.kind.clone(),
                s.element.clone(),
                r.key.clone(),
                vec![format!("{} = {}", r.key, r.example)]
                    .into_iter()
                    .chain(r.with.iter().cloned())
                    .collect(),
            ));
        }
    }
    for (table, key, default, ..) in planner_rows() {
        let base = if table == "task.two_grade" {
            "worlds/climb_wall.toml"
        } else {
            "worlds/reach_static.toml"
        };
        probes.push((
            base.into(),
            table,
            None,
            None,
            key.clone(),
            vec![format!("{key} = {default}")],
        ));
    }
    assert!(probes.len() > 150, "{} probes", probes.len());
    let mut wrong = vec![];
    for (base, path, kind, element, key, pairs) in &probes {
        let base_path = root().join(base);
        let original: toml::Value =
            toml::from_str(&std::fs::read_to_string(&base_path).unwrap()).unwrap();
        let set = |pairs: &[String]| {
            let mut doc = original.clone();
            let t = table_at(&mut doc, path, kind.as_deref(), element.as_deref(), false);
            for p in pairs {
                let (k, v) = p.split_once(" = ").unwrap();
                t.insert(k.trim().to_string(), value(v.trim()));
            }
            doc
        };
        if let Err(e) = parse(&base_path, &set(pairs)) {
            wrong.push(format!(
                "{}: {} refused in {base}: {e}",
                join(path, key),
                pairs.join(", ")
            ));
            continue;
        }
        let typo = format!("{key}_x");
        let mut bad = pairs.clone();
        bad[0] = bad[0].replacen(key.as_str(), &typo, 1);
        match parse(&base_path, &set(&bad)) {
            Ok(_) => wrong.push(format!(
                "{}: a misspelled key is accepted too",
                join(path, key)
            )),
            Err(e) if !e.contains(&typo) => wrong.push(format!(
                "{}: the misspelling's error does not name it: {e}",
                join(path, key)
            )),
            Err(_) => {}
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}

/// The value the parsed scenario holds for a key path that has a default (element `i` of an
/// array), as TOML.
fn actual(sc: &Scenario, path: &str, i: usize) -> Option<toml::Value> {
    use toml::Value as V;
    let f = |x: f64| Some(V::Float(x));
    let arr = |x: &[f64]| Some(V::Array(x.iter().map(|v| V::Float(*v)).collect()));
    let wall = sc.world.wall.as_ref();
    match path {
        "description" => Some(V::String(sc.description.clone())),
        "seed" => Some(V::Integer(sc.seed as i64)),
        "obstacle" => Some(V::Array(vec![])).filter(|_| sc.obstacles.is_empty()),
        "disturbance" => Some(V::Array(vec![])).filter(|_| sc.disturbances.is_empty()),
        "world.gravity" => arr(&sc.world.gravity),
        "world.floor_friction" => f(sc.world.floor_friction),
        "world.wall.x" => f(wall?.x),
        "world.wall.height" => f(wall?.height),
        "world.wall.width" => f(wall?.width),
        "world.wall.friction" => f(wall?.friction),
        "robot.base_xy" => arr(&sc.robot.base_xy),
        "robot.base_yaw_deg" => f(sc.robot.base_yaw_deg),
        "robot.stance_hip_pitch_deg" => f(sc.robot.stance_hip_pitch_deg),
        "robot.stance_knee_deg" => f(sc.robot.stance_knee_deg),
        "robot.stance_hip_yaw_deg" => arr(&sc.robot.stance_hip_yaw_deg),
        "robot.attached" => Some(V::Array(sc.attached().into_iter().map(V::String).collect())),
        "sim.dt" => f(sc.sim.dt),
        "sim.control_rate" => f(sc.sim.control_rate),
        "sim.solver_iterations" => Some(V::Integer(sc.sim.solver_iterations as i64)),
        "sim.articulation" => Some(V::String(sc.sim.articulation.name().into())),
        "perception.latency" => f(sc.perception.latency),
        "perception.prediction_horizon" => f(sc.perception.prediction_horizon),
        "perception.prediction_samples" => {
            Some(V::Integer(sc.perception.prediction_samples as i64))
        }
        "perception.replan_distance" => f(sc.perception.replan_distance),
        "task.planner" => Some(V::String(sc.task.planner.clone())),
        "task.plan_budget" => f(sc.task.plan_budget),
        "task.drift_limit" => f(sc.task.drift_limit),
        "task.attach_tolerance" => f(sc.task.attach_tolerance),
        "task.step" => Some(V::Array(vec![])).filter(|_| sc.task.step.is_empty()),
        "task.step[].center" | "task.step[].margin" | "task.step[].lift" => {
            use trilimb::scenario::Step;
            match (&sc.task.step[i], path) {
                (Step::ShiftBody { center, .. }, "task.step[].center") => Some(V::Boolean(*center)),
                (Step::ShiftBody { margin, .. }, "task.step[].margin") => f(*margin),
                (Step::Swing { lift, .. }, "task.step[].lift") => f(*lift),
                _ => None,
            }
        }
        "task.reach.balance_margin" => f(sc.task.reach.as_ref()?.balance_margin),
        "task.compliance.enabled" => Some(V::Boolean(sc.task.compliance.as_ref()?.enabled)),
        "obstacle[].spawn_jitter" => f(sc.obstacles[i].spawn_jitter),
        "obstacle[].rpy_deg" => arr(&sc.obstacles[i].rpy_deg),
        "obstacle[].friction" => f(sc.obstacles[i].friction),
        "obstacle[].path" => Some(V::Array(vec![])).filter(|_| sc.obstacles[i].path.is_empty()),
        "disturbance[].force" => arr(&sc.disturbances[i].force),
        "disturbance[].torque" => arr(&sc.disturbances[i].torque),
        "criteria.cup_strikes.near" => f(sc.criteria.cup_strikes?.near),
        "criteria.cup_strikes.lift_off" => f(sc.criteria.cup_strikes?.lift_off),
        _ => None,
    }
}

/// Two TOML values equal as a scenario means them (an integer and a float of one value).
fn same(a: &toml::Value, b: &toml::Value) -> bool {
    use toml::Value as V;
    match (a, b) {
        (V::Integer(x), V::Float(y)) | (V::Float(y), V::Integer(x)) => (*x as f64) == *y,
        (V::Array(x), V::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| same(a, b))
        }
        _ => a == b,
    }
}

/// Every default the Reference states is the one the parser uses: the section's bundled
/// file with the key taken out (from an element that has it, or the first) parses to that
/// value.
#[test]
fn every_documented_default_is_the_code_s_default() {
    let mut checked = 0;
    let mut wrong = vec![];
    for s in scenario_sections() {
        for r in s.rows.iter().filter(|r| r.default.is_some()) {
            let want = value(r.default.as_deref().unwrap());
            let base_path = root().join(&s.base);
            let mut doc: toml::Value =
                toml::from_str(&std::fs::read_to_string(&base_path).unwrap()).unwrap();
            // The element index the key's value is read at.
            let index = {
                let (arr, _) = s.path.rsplit_once("[]").unwrap_or(("", ""));
                let t = table_at(
                    &mut doc,
                    &s.path,
                    s.kind.as_deref(),
                    s.element.as_deref(),
                    true,
                );
                t.remove(&r.key);
                for w in &r.with {
                    let (k, v) = w.split_once(" = ").unwrap();
                    t.insert(k.into(), value(v));
                }
                if arr.is_empty() {
                    0
                } else {
                    let list = arr.split('.').try_fold(&doc, |v, k| v.get(k)).unwrap();
                    let list = list.as_array().unwrap();
                    list.iter()
                        .position(|e| {
                            s.kind
                                .as_deref()
                                .is_none_or(|k| e.get("kind").and_then(|x| x.as_str()) == Some(k))
                        })
                        .unwrap()
                }
            };
            let path = join(&s.path, &r.key);
            match parse(&base_path, &doc) {
                Err(e) => wrong.push(format!("{path}: without it {} does not parse: {e}", s.base)),
                Ok(sc) => match actual(&sc, &path, index) {
                    None => wrong.push(format!("{path}: its default is not checked by this test")),
                    Some(got) if !same(&got, &want) => {
                        wrong.push(format!("{path}: documented {want}, the code uses {got}"))
                    }
                    Some(_) => checked += 1,
                },
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
    assert!(checked >= 40, "{checked} defaults checked");
}

/// The Results index (`docs/results/README.md`) links every dated page of the folder, and
/// every page it links exists.
#[test]
fn the_results_index_lists_every_results_page() {
    let dir = root().join("docs/results");
    let index = std::fs::read_to_string(dir.join("README.md")).unwrap();
    let mut pages = BTreeSet::new();
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().to_string();
        if name.ends_with(".md") && name != "README.md" {
            pages.insert(name);
        }
    }
    assert!(!pages.is_empty());
    let unlisted: Vec<_> = pages
        .iter()
        .filter(|p| !index.contains(&format!("]({p})")))
        .collect();
    assert!(
        unlisted.is_empty(),
        "not in docs/results/README.md: {unlisted:?}"
    );
    for (i, _) in index.match_indices("](") {
        let target = &index[i + 2..];
        let target = &target[..target.find(')').unwrap()];
        if !target.contains("://") && !target.starts_with('#') {
            let file = target.split('#').next().unwrap();
            assert!(
                dir.join(file).exists(),
                "the index links {target}, which does not exist"
            );
        }
    }
}

/// The bounds `A to B` of a bounds cell, when it is just that (each number may be followed
/// by a parenthesis naming its constant).
fn simple_bounds(cell: &str) -> Option<(f64, f64)> {
    let strip = |x: &str| x.split(" (").next().unwrap().trim().to_string();
    let (a, b) = cell.split_once(" to ")?;
    let (a, b) = (strip(a), strip(b));
    if b.contains([',', ';']) || cell.contains(';') {
        return None;
    }
    Some((a.parse().ok()?, b.parse().ok()?))
}

/// A number written as TOML of the type the row says (a range `[v, v]` for "2 floats").
fn toml_number(v: f64, ty: &str) -> String {
    match ty {
        "integer" => format!("{}", v as i64),
        "2 floats" => format!("[{v:?}, {v:?}]"),
        _ => format!("{v:?}"),
    }
}

/// Every bound stated as `A to B` is the one the code checks: each end is accepted in the
/// section's bundled file, and a value just past it is refused, naming the key.
#[test]
fn every_simple_documented_bound_is_the_code_s_bound() {
    // (base, path, kind, element, key, type, bounds, companions)
    type Bound = (
        String,
        String,
        Option<String>,
        Option<String>,
        String,
        String,
        (f64, f64),
        Vec<String>,
    );
    let mut rows: Vec<Bound> = vec![];
    for s in scenario_sections() {
        for r in &s.rows {
            if let Some(b) = simple_bounds(&r.bounds) {
                rows.push((
                    s.base.clone(),
                    s.path.clone(),
                    s.kind.clone(),
                    s.element.clone(),
                    r.key.clone(),
                    r.ty.clone(),
                    b,
                    r.with.clone(),
                ));
            }
        }
    }
    for (table, key, _, ty, bounds) in planner_rows() {
        if let Some(b) = simple_bounds(&bounds) {
            let base = if table == "task.two_grade" {
                "worlds/climb_wall.toml"
            } else {
                "worlds/reach_static.toml"
            };
            rows.push((base.into(), table, None, None, key, ty, b, vec![]));
        }
    }
    assert!(rows.len() >= 100, "{} rows with simple bounds", rows.len());
    let mut wrong = vec![];
    for (base, path, kind, element, key, ty, (lo, hi), with) in &rows {
        let base_path = root().join(base);
        let original: toml::Value =
            toml::from_str(&std::fs::read_to_string(&base_path).unwrap()).unwrap();
        let with_value = |v: f64| {
            let mut doc = original.clone();
            let t = table_at(&mut doc, path, kind.as_deref(), element.as_deref(), false);
            for w in with {
                let (k, x) = w.split_once(" = ").unwrap();
                t.insert(k.into(), value(x));
            }
            t.insert(key.clone(), value(&toml_number(v, ty)));
            parse(&base_path, &doc)
        };
        let step = |b: f64| {
            if ty == "integer" {
                1.0
            } else {
                (b.abs() * 1e-6).max(1e-12)
            }
        };
        let name = join(path, key);
        for (at, past) in [(*lo, lo - step(*lo)), (*hi, hi + step(*hi))] {
            if let Err(e) = with_value(at) {
                wrong.push(format!(
                    "{name} = {at} (a documented bound) is refused: {e}"
                ));
            }
            match with_value(past) {
                Ok(_) => wrong.push(format!(
                    "{name} = {past} (past a documented bound) is accepted"
                )),
                Err(e) if !e.contains(key.as_str()) => wrong.push(format!(
                    "{name} = {past} is refused without naming the key: {e}"
                )),
                Err(_) => {}
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}
