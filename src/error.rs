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

/// Reads a whole text file, refusing files that are not UTF-8 or absurdly large.
pub fn read_text(path: &Path, max_bytes: u64) -> Result<String> {
    let meta = std::fs::metadata(path)
        .map_err(|e| BadInput::new(path, "", format!("cannot read: {e}")))?;
    if meta.len() > max_bytes {
        return Err(BadInput::new(
            path,
            "",
            format!(
                "file is {} bytes, more than the {max_bytes} allowed",
                meta.len()
            ),
        )
        .into());
    }
    let bytes =
        std::fs::read(path).map_err(|e| BadInput::new(path, "", format!("cannot read: {e}")))?;
    String::from_utf8(bytes).map_err(|e| {
        BadInput::new(
            path,
            format!("byte {}", e.utf8_error().valid_up_to()),
            "not UTF-8 text",
        )
        .into()
    })
}

/// A TOML parse error of `path` as bad input, at the line toml's span names.
pub fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> Error {
    let line = e.span().map(|s| line_of(text, s.start));
    let loc = match line {
        Some(l) => format!("line {l}"),
        None => String::new(),
    };
    BadInput::new(path, loc, e.message().trim().to_string()).into()
}

/// The 1-based line of byte offset `byte` in `text`.
pub fn line_of(text: &str, byte: usize) -> usize {
    text[..byte.min(text.len())]
        .bytes()
        .filter(|b| *b == b'\n')
        .count()
        + 1
}
