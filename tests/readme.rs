//! The README against the repository (issue 17, item 28).

mod common;

use common::root;

/// Item 28: the README's "Scenario format" left out keys the bundled scenarios use
/// (`stance_hip_yaw_deg`, the `[randomize]` keys, ...). Every key of every bundled scenario
/// is named there, as `key`.
#[test]
fn the_readme_documents_every_key_a_bundled_scenario_uses() {
    fn keys(v: &toml::Value, out: &mut std::collections::BTreeSet<String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, x) in t {
                    out.insert(k.clone());
                    keys(x, out);
                }
            }
            toml::Value::Array(a) => a.iter().for_each(|x| keys(x, out)),
            _ => {}
        }
    }
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let start = readme
        .find("## Scenario format")
        .expect("a Scenario format section");
    let end = readme[start + 3..]
        .find("\n## ")
        .map_or(readme.len(), |e| start + 3 + e);
    let section = &readme[start..end];
    let mut all = std::collections::BTreeSet::new();
    for dir in ["worlds", "worlds/sweeps"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                let v: toml::Value = toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
                keys(&v, &mut all);
            }
        }
    }
    let missing: Vec<&String> = all
        .iter()
        .filter(|k| {
            // A key as `key`, a table as `[key]`, `[[key]]` or the last part of a dotted one.
            !section.contains(&format!("`{k}`"))
                && !section.contains(&format!("[{k}]"))
                && !section.contains(&format!(".{k}]"))
        })
        .collect();
    assert!(
        missing.is_empty(),
        "not in the README's Scenario format: {missing:?}"
    );
}
