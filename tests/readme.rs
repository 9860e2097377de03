//! The README and the Guide against the repository: the README stays a newcomer's page,
//! every shell command they show runs (or, marked `# long-running`, parses), and every
//! count they state is the repository's.
//!
//! The marker convention (also in `docs/README.md`): in a ```` ```sh ```` block of
//! `README.md` or `docs/guide/*.md`, every line is a command, run in order in a scratch
//! copy of the repository's scenarios with `trilimb` on the PATH (`cargo run --release --`
//! stands for `trilimb`). A trailing comment `# exits N` says the exit code it must have
//! (else 0); `# long-running` says it is not run: a `trilimb` command's arguments must then
//! parse (`trilimb parse-args`), and the repository files it names must exist. A `cargo`
//! command (but `cargo run --release --`) must be marked: a test cannot run cargo.

mod common;

use common::{bin, root};
use std::path::{Path, PathBuf};
use std::process::Command;

fn readme() -> String {
    std::fs::read_to_string(root().join("README.md")).unwrap()
}

#[test]
fn the_readme_is_a_short_page_without_issue_numbers() {
    let text = readme();
    let lines = text.lines().count();
    assert!(lines <= 150, "the README has {lines} lines (at most 150)");
    let numbered: Vec<&str> = text
        .lines()
        .filter(|l| {
            l.match_indices('#')
                .any(|(i, _)| l[i + 1..].starts_with(|c: char| c.is_ascii_digit()))
        })
        .collect();
    assert!(
        numbered.is_empty(),
        "issue numbers in the README: {numbered:?}"
    );
    // It links the book (every link resolves: tests/book.rs).
    assert!(text.contains("](docs/README.md)"));
}

/// The files whose `sh` blocks hold commands.
fn command_pages() -> Vec<PathBuf> {
    let mut v = vec![root().join("README.md")];
    let guide = common::files_with("docs/guide", "md");
    v.extend(guide);
    v
}

/// One command of a page: the line, and its trailing comment.
#[derive(Debug, Clone)]
struct Shown {
    line: String,
    comment: String,
}

/// Where a trailing ` # comment` starts, outside quotes.
fn comment_at(line: &str) -> Option<usize> {
    let (mut single, mut double) = (false, false);
    for (i, c) in line.char_indices() {
        match c {
            '\'' if !double => single = !single,
            '"' if !single => double = !double,
            '#' if !single && !double && (i == 0 || line[..i].ends_with(' ')) => return Some(i),
            _ => {}
        }
    }
    None
}

/// The commands of the `sh` blocks of `page`, in order (`\` continuations joined).
fn commands(page: &Path) -> Vec<Shown> {
    let text = std::fs::read_to_string(page).unwrap();
    let mut out = vec![];
    let mut in_sh = false;
    let mut pending = String::new();
    for raw in text.lines() {
        let l = raw.trim();
        if l.starts_with("```") {
            in_sh = !in_sh && (l == "```sh" || l == "```bash");
            continue;
        }
        if !in_sh {
            continue;
        }
        if let Some(head) = l.strip_suffix('\\') {
            pending.push_str(head);
            pending.push(' ');
            continue;
        }
        let full = format!("{pending}{l}");
        pending.clear();
        let (line, comment) = match comment_at(&full) {
            Some(i) => (
                full[..i].trim().to_string(),
                full[i + 1..].trim().to_string(),
            ),
            None => (full.trim().to_string(), String::new()),
        };
        if !line.is_empty() {
            out.push(Shown { line, comment });
        }
    }
    out
}

/// The words of a command line (single and double quotes, no expansion), up to a
/// redirection or a pipe.
fn words(line: &str) -> Vec<String> {
    let mut out = vec![];
    let mut cur = String::new();
    let mut quote = None;
    let mut started = false;
    for c in line.chars() {
        match (quote, c) {
            (None, '\'' | '"') => {
                quote = Some(c);
                started = true;
            }
            (Some(q), c) if c == q => quote = None,
            (None, ' ') => {
                if started {
                    out.push(std::mem::take(&mut cur));
                    started = false;
                }
            }
            (None, '>' | '|') => break,
            (_, c) => {
                cur.push(c);
                started = true;
            }
        }
    }
    if started {
        out.push(cur);
    }
    out
}

/// `cargo run --release -- ARGS` is `trilimb ARGS`.
fn as_trilimb(line: &str) -> String {
    match line.strip_prefix("cargo run --release -- ") {
        Some(rest) => format!("trilimb {rest}"),
        None => line.to_string(),
    }
}

/// A scratch folder with a copy of `worlds/` (commands may add scenarios there) and the
/// model, layout and docs folders linked.
fn scratch(name: &str) -> PathBuf {
    let d = common::tmp("readme", name);
    let copy = |from: &Path, to: &Path| {
        let st = Command::new("cp")
            .arg("-r")
            .arg(from)
            .arg(to)
            .status()
            .unwrap();
        assert!(st.success());
    };
    copy(&root().join("worlds"), &d.join("worlds"));
    // Everything else is linked, read-only in use: the commands write logs/ and reports/
    // (and their own files) into the scratch folder.
    for e in std::fs::read_dir(root()).unwrap() {
        let name = e.unwrap().file_name();
        let n = name.to_string_lossy();
        if !["worlds", "logs", "reports", ".git", "target"].contains(&n.as_ref()) {
            std::os::unix::fs::symlink(root().join(&name), d.join(&name)).unwrap();
        }
    }
    // `target/` is the build folder this test runs from (CARGO_TARGET_DIR may move it).
    let target = Path::new(bin()).parent().unwrap().parent().unwrap();
    std::os::unix::fs::symlink(target, d.join("target")).unwrap();
    d
}

/// Runs `line` with `sh` in `dir` with `path` as the PATH.
fn sh(dir: &Path, path: &str, line: &str) -> std::process::Output {
    Command::new("sh")
        .arg("-c")
        .arg(line)
        .current_dir(dir)
        .env("PATH", path)
        .output()
        .unwrap()
}

/// The command of a run's `  next: COMMAND   or open it in Foxglove` line.
fn hint(stdout: &[u8]) -> Option<String> {
    let text = String::from_utf8_lossy(stdout);
    let line = text.lines().find_map(|l| l.trim().strip_prefix("next: "))?;
    Some(line.split("   or ").next()?.trim().to_string())
}

/// Runs (or checks) every command of one page, counting the `next:` hints it ran; returns
/// what went wrong.
fn check_page(page: &Path, hints: &mut usize) -> Vec<String> {
    let name = page.file_stem().unwrap().to_string_lossy().to_string();
    let shown = commands(page);
    if shown.is_empty() {
        return vec![];
    }
    let dir = scratch(&name);
    let bin_dir = Path::new(bin()).parent().unwrap().to_path_buf();
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut wrong = vec![];
    for s in &shown {
        let line = as_trilimb(&s.line);
        let w = words(&line);
        // A cargo command other than `cargo run --release --` is not run: it would wait
        // for the build folder that the running `cargo test` holds.
        if !s.comment.contains("long-running") && w.first().is_some_and(|x| x == "cargo") {
            wrong.push(format!(
                "{}: `{}` is a cargo command: mark it `# long-running`",
                page.display(),
                s.line
            ));
            continue;
        }
        if s.comment.contains("long-running") {
            if w.first().is_some_and(|x| x == "trilimb") {
                let out = Command::new(bin())
                    .arg("parse-args")
                    .args(&w[1..])
                    .output()
                    .unwrap();
                if !out.status.success() {
                    wrong.push(format!(
                        "{}: `{}` does not parse: {}",
                        page.display(),
                        s.line,
                        String::from_utf8_lossy(&out.stderr)
                    ));
                }
            }
            for f in w.iter().filter(|x| {
                ["worlds/", "deploy/", "foxglove/", "models/"]
                    .iter()
                    .any(|p| x.starts_with(p))
                    && !x.contains('*')
            }) {
                if !root().join(f.split('=').next().unwrap()).exists() {
                    wrong.push(format!(
                        "{}: `{}` names {f}, which does not exist",
                        page.display(),
                        s.line
                    ));
                }
            }
            continue;
        }
        let want: i32 = s
            .comment
            .split_once("exits ")
            .and_then(|(_, n)| n.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok())
            .unwrap_or(0);
        let out = sh(&dir, &path, &line);
        // A run's `next:` hint is a command too: it must run as printed.
        if let Some(next) = hint(&out.stdout) {
            *hints += 1;
            let o = sh(&dir, &path, &next);
            if !o.status.success() {
                wrong.push(format!(
                    "{}: the hint `{next}` of `{}` fails",
                    page.display(),
                    s.line
                ));
            }
        }
        let got = out.status.code().unwrap_or(-1);
        if got != want {
            let tail = |b: &[u8]| {
                let t = String::from_utf8_lossy(b).to_string();
                t.lines().rev().take(8).collect::<Vec<_>>().join(" / ")
            };
            wrong.push(format!(
                "{}: `{}` exited {got}, expected {want}: stderr {} / stdout {}",
                page.display(),
                s.line,
                tail(&out.stderr),
                tail(&out.stdout)
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    wrong
}

/// #25 item 30 and #28 item 6: every command the README and the Guide show runs as shown,
/// in order, with `trilimb` on the PATH, and exits as its comment says.
#[test]
fn every_command_in_the_readme_and_the_guide_runs() {
    let pages = command_pages();
    let total: usize = pages.iter().map(|p| commands(p).len()).sum();
    assert!(total >= 30, "{total} commands found");
    // The README's first run and the install are shown, the install marked.
    let r = commands(&root().join("README.md"));
    assert!(r
        .iter()
        .any(|s| s.line.starts_with("cargo run --release -- run worlds/")));
    assert!(r
        .iter()
        .any(|s| s.line == "cargo install --path ." && s.comment.contains("long-running")));
    let (wrong, hints) = std::thread::scope(|sc| {
        let (a, b) = pages.split_at(pages.len() / 2);
        let h: Vec<_> = [a, b]
            .into_iter()
            .map(|half| {
                sc.spawn(move || {
                    let mut hints = 0;
                    let w: Vec<String> = half
                        .iter()
                        .flat_map(|p| check_page(p, &mut hints))
                        .collect();
                    (w, hints)
                })
            })
            .collect();
        h.into_iter()
            .map(|h| h.join().unwrap())
            .fold((vec![], 0), |(mut w, n), (x, m)| {
                w.extend(x);
                (w, n + m)
            })
    });
    // Every recorded run prints one; the README's first run is one of them.
    assert!(hints >= 3, "{hints} next: hints ran");
    assert!(wrong.is_empty(), "{wrong:#?}");
}

/// The repository's count of what a `<!--n:NAME-->` mark counts.
fn count(name: &str) -> Option<usize> {
    let files = |dir: &str, ext: &str| common::files_with(dir, ext).len();
    Some(match name {
        "scenarios" => files("worlds", "toml"),
        "sweep_files" => files("worlds/sweeps", "toml"),
        "fuzz_targets" => files("fuzz/fuzz_targets", "rs"),
        "bad_input" => std::fs::read_to_string(root().join("tests/bad_input/MANIFEST"))
            .unwrap()
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
            .count(),
        _ => return None,
    })
}

/// #25 item 31: the counts the README and the book state are the repository's. Each is
/// marked `<!--n:NAME-->` before the number; every kind of count is marked somewhere.
#[test]
fn the_counts_the_readme_and_the_book_state_are_true() {
    // The README, the changelog and every page of the book.
    let pages = common::book_pages();
    let mut seen = std::collections::BTreeSet::new();
    let mut wrong = vec![];
    for p in &pages {
        let text = std::fs::read_to_string(p).unwrap();
        for (i, _) in text.match_indices("<!--n:") {
            let rest = &text[i + 6..];
            let name = &rest[..rest.find("-->").unwrap()];
            let digits: String = rest[name.len() + 3..]
                .chars()
                .take_while(|c| c.is_ascii_digit())
                .collect();
            let stated: usize = digits.parse().unwrap_or(usize::MAX);
            match count(name) {
                None => wrong.push(format!("{}: unknown count {name}", p.display())),
                Some(n) if n != stated => wrong.push(format!(
                    "{}: says {stated} {name}, there are {n}",
                    p.display()
                )),
                Some(_) => {
                    seen.insert(name.to_string());
                }
            }
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
    for name in ["scenarios", "sweep_files", "fuzz_targets", "bad_input"] {
        assert!(seen.contains(name), "no page states the count {name}");
    }
}
