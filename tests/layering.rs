//! The module graph, read from the sources: every `crate::<module>` a file names. Data
//! flows one way (README, "Layout"): a module uses only modules before it in `ORDER`, so
//! the graph has no cycle, and the planners never see the physics.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, first to last.
const ORDER: [&str; 16] = [
    "world", "error", "model", "scenario", "kin", "plan", "exec", "verdict", "sim", "run",
    "record", "batch", "vary", "report", "cli", "main",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module a source file belongs to.
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel
        .components()
        .next()?
        .as_os_str()
        .to_string_lossy()
        .to_string();
    let name = first.trim_end_matches(".rs").to_string();
    (name != "lib").then_some(name)
}

/// The code of a file without its comments (line comments and doc comments).
fn code(text: &str) -> String {
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Module → the modules it names.
type Graph = BTreeMap<String, BTreeSet<String>>;

/// The graph (`crate::x` in a library file, `trilimb::x` in main) and each file's code.
fn graph() -> (Graph, Vec<(PathBuf, String)>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut g = Graph::new();
    let mut texts = Vec::new();
    for f in files {
        let Some(m) = module_of(&src, &f) else {
            continue;
        };
        let text = code(&std::fs::read_to_string(&f).unwrap());
        let prefix = if m == "main" { "trilimb::" } else { "crate::" };
        let deps = g.entry(m.clone()).or_default();
        for (i, _) in text.match_indices(prefix) {
            let rest = &text[i + prefix.len()..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !name.is_empty() && name != m {
                deps.insert(name);
            }
        }
        // `use crate::{a, b}` names several at once.
        for (i, _) in text.match_indices(&format!("{prefix}{{")) {
            let rest = &text[i + prefix.len() + 1..];
            let inner = &rest[..rest.find('}').unwrap_or(0)];
            for part in inner.split(',') {
                let name = part.trim().split("::").next().unwrap_or("").to_string();
                if !name.is_empty() && name != m {
                    deps.insert(name);
                }
            }
        }
        texts.push((f, text));
    }
    (g, texts)
}

#[test]
fn every_module_uses_only_the_layers_before_it() {
    let (g, _) = graph();
    let rank = |m: &str| ORDER.iter().position(|x| *x == m);
    let mut wrong = Vec::new();
    for (m, deps) in &g {
        let Some(rm) = rank(m) else {
            wrong.push(format!("module {m} is not in the layer order"));
            continue;
        };
        for d in deps {
            match rank(d) {
                Some(rd) if rd < rm => {}
                Some(_) => wrong.push(format!("{m} uses {d}, a later layer")),
                None => wrong.push(format!("{m} uses {d}, not in the layer order")),
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}

#[test]
fn the_planners_and_the_executor_never_name_the_physics() {
    let (_, texts) = graph();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut wrong = Vec::new();
    for (f, text) in texts {
        let rel = f.strip_prefix(&src).unwrap().to_string_lossy().to_string();
        if !(rel.starts_with("plan/") || rel.starts_with("exec/") || rel.starts_with("kin/")) {
            continue;
        }
        for bad in ["crate::sim", "rapier3d", "crate::run"] {
            if text.contains(bad) {
                wrong.push(format!("{rel} names {bad}"));
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}
