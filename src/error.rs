//! Typed errors of the library. Bad input (exit code 2) always names the file and
//! the key or line that is wrong.

use std::fmt;
use std::path::{Path, PathBuf};

/// Input that trilimb refuses: a scenario, URDF or sidecar file that is malformed,
/// inconsistent or out of range.
#[derive(Debug, Clone, PartialEq)]
pub struct BadInput {
    /// The file that holds the problem.
    pub file: PathBuf,
    /// The key path (`obstacle[1].size`), XML element or line that is wrong.
    pub location: String,
    /// What is wrong, in words.
    pub problem: String,
}

impl BadInput {
    pub fn new(file: &Path, location: impl Into<String>, problem: impl Into<String>) -> Self {
        BadInput {
            file: file.to_path_buf(),
            location: location.into(),
            problem: problem.into(),
        }
    }
}

impl fmt::Display for BadInput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.location.is_empty() {
            write!(f, "{}: {}", self.file.display(), self.problem)
        } else {
            write!(
                f,
                "{}: {}: {}",
                self.file.display(),
                self.location,
                self.problem
            )
        }
    }
}

impl std::error::Error for BadInput {}

/// Every error the library returns.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("bad input: {0}")]
    BadInput(#[from] BadInput),
    #[error("{context}: {source}")]
    Io {
        context: String,
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// True when the error is the user's input (exit code 2).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Error::BadInput(_))
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// Reads a whole regular file of at most `max_bytes` bytes. Anything else is bad input:
/// a folder, a FIFO (opening it would wait for a writer forever), a device such as
/// `/dev/zero` (its size reads 0 but it never ends), a file that is larger. The size is
/// checked before reading and the read itself stops after `max_bytes + 1` bytes, so a file
/// that grows meanwhile cannot exhaust memory either.
pub fn read_bytes(path: &Path, max_bytes: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let cannot = |e: std::io::Error| BadInput::new(path, "", format!("cannot read: {e}"));
    // stat before open: opening a FIFO blocks until someone writes to it.
    let meta = std::fs::metadata(path).map_err(cannot)?;
    check_regular(path, &meta, max_bytes)?;
    let file = std::fs::File::open(path).map_err(cannot)?;
    // The path may have been replaced between the two calls: check what was opened.
    check_regular(path, &file.metadata().map_err(cannot)?, max_bytes)?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(cannot)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(path, bytes.len() as u64, max_bytes));
    }
    Ok(bytes)
}

fn too_large(path: &Path, len: u64, max_bytes: u64) -> Error {
    BadInput::new(
        path,
        "",
        format!("file is {len} bytes, more than the {max_bytes} allowed"),
    )
    .into()
}

fn check_regular(path: &Path, meta: &std::fs::Metadata, max_bytes: u64) -> Result<()> {
    if !meta.is_file() {
        let what = if meta.is_dir() {
            "a folder"
        } else {
            "not a regular file (a device, FIFO or socket)"
        };
        return Err(
            BadInput::new(path, "", format!("is {what}: only regular files are read")).into(),
        );
    }
    if meta.len() > max_bytes {
        return Err(too_large(path, meta.len(), max_bytes));
    }
    Ok(())
}

/// Reads a whole text file as [`read_bytes`] does, refusing files that are not UTF-8.
pub fn read_text(path: &Path, max_bytes: u64) -> Result<String> {
    let bytes = read_bytes(path, max_bytes)?;
    String::from_utf8(bytes).map_err(|e| {
        BadInput::new(
            path,
            format!("byte {}", e.utf8_error().valid_up_to()),
            "not UTF-8 text",
        )
        .into()
    })
}

/// Turns a TOML syntax or type error into bad input naming the line and, when the error
/// points at a key or at a key's value, the key (`line 52: task.ga.c_max`).
pub fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> Error {
    let loc = match e.span() {
        Some(s) => {
            let line = line_of(text, s.start);
            match key_at(text, s.start, s.end) {
                Some(k) => format!("line {line}: {k}"),
                None => format!("line {line}"),
            }
        }
        None => String::new(),
    };
    BadInput::new(path, loc, e.message().trim().to_string()).into()
}

/// The 1-based line of byte `byte` of `text`.
pub fn line_of(text: &str, byte: usize) -> usize {
    text.as_bytes()[..byte.min(text.len())]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

/// Characters a bare TOML key (or a dotted one) is made of.
fn is_key_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '"' | '\'')
}

/// A table header line (`[world.wall]`, `[[obstacle]]`): its name and whether it is an
/// array of tables.
fn header(line: &str) -> Option<(&str, bool)> {
    let t = line.split('#').next().unwrap_or("").trim();
    let (name, array) = if let Some(n) = t.strip_prefix("[[").and_then(|n| n.strip_suffix("]]")) {
        (n, true)
    } else {
        (t.strip_prefix('[')?.strip_suffix(']')?, false)
    };
    let name = name.trim();
    (!name.is_empty() && name.chars().all(|c| is_key_char(c) || c == ' ')).then_some((name, array))
}

/// The dotted path of the key a TOML error at `start..end` names: the span itself when it
/// is a key (an unknown field), else the key whose value holds the span (a wrong type, a
/// wrong length), prefixed with its table (`obstacle[1].size`). None when the span is a
/// whole table (a missing field) or the text cannot be read back.
pub fn key_at(text: &str, start: usize, end: usize) -> Option<String> {
    let start = start.min(text.len());
    let end = end.clamp(start, text.len());
    if !text.is_char_boundary(start) || !text.is_char_boundary(end) {
        return None;
    }
    let span = &text[start..end];
    let after = text[end..].trim_start_matches([' ', '\t']);
    let key_pos;
    let key: String;
    if !span.is_empty() && span.chars().all(is_key_char) && after.starts_with('=') {
        key_pos = start;
        key = span.to_string();
    } else {
        // Walk back to the `=` of the key whose value holds the span, stepping over closed
        // arrays and inline tables.
        let mut depth = 0usize;
        let mut eq = None;
        for (i, c) in text[..start].char_indices().rev().take(100_000) {
            match c {
                ']' | '}' => depth += 1,
                '[' | '{' if depth > 0 => depth -= 1,
                '=' if depth == 0 => {
                    eq = Some(i);
                    break;
                }
                '\n' => {
                    let line_end = text[i + 1..].find('\n').map_or(text.len(), |n| i + 1 + n);
                    if header(&text[i + 1..line_end]).is_some() {
                        return None;
                    }
                }
                _ => {}
            }
        }
        let eq = eq?;
        let before = text[..eq].trim_end_matches([' ', '\t']);
        let k_start = before
            .char_indices()
            .rev()
            .take_while(|(_, c)| is_key_char(*c))
            .last()
            .map(|(i, _)| i)?;
        key_pos = k_start;
        key = before[k_start..].to_string();
    }
    if key.is_empty() {
        return None;
    }
    // The table the key sits in: the last header before it (the n-th of an array of tables).
    let mut table: Option<(String, bool)> = None;
    let mut count: std::collections::HashMap<String, usize> = Default::default();
    for line in text[..key_pos].lines() {
        if let Some((name, array)) = header(line) {
            if array {
                *count.entry(name.to_string()).or_default() += 1;
            }
            table = Some((name.to_string(), array));
        }
    }
    Some(match table {
        None => key,
        Some((name, false)) => format!("{name}.{key}"),
        Some((name, true)) => format!("{name}[{}].{key}", count[&name] - 1),
    })
}

/// How messages and verdicts show numbers: short, for people, whatever the magnitude.
pub mod num {
    /// A number for people: `decimals` places where that shows it, else four significant
    /// digits in scientific notation (a tolerance of 1e300 m is `1.000e303 mm`, not 304
    /// digits; 2e-7 mm with one decimal is `2.000e-7`, not `0.0`). Non-finite values as Rust
    /// writes them (`inf`, `NaN`).
    pub fn fixed(v: f64, decimals: usize) -> String {
        let shown = format!("{v:.decimals$}");
        let rounds_away = v != 0.0
            && shown
                .trim_start_matches('-')
                .chars()
                .all(|c| c == '0' || c == '.');
        if v.is_finite() && (v.abs() >= 1e6 || rounds_away) {
            format!("{v:.3e}")
        } else {
            shown
        }
    }

    /// A number as an error message shows it: as written where that is short (`0.25`,
    /// `1500`), else in scientific notation (`1e308`, not 309 digits; `1e-300`).
    pub fn short(v: f64) -> String {
        if v.is_finite() && v != 0.0 && (v.abs() >= 1e6 || v.abs() < 1e-4) {
            format!("{v:e}")
        } else {
            format!("{v}")
        }
    }

    /// A length in m shown in mm for people (see [`fixed`]).
    pub fn mm(metres: f64, decimals: usize) -> String {
        format!("{} mm", fixed(metres * 1e3, decimals))
    }
}
