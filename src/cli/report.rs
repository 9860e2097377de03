//! `trilimb report`.

use super::{Out, EXIT_BAD_INPUT, EXIT_PASS, EXIT_WRITE_ERROR};
use crate::report::{report as draw, ReportError};
use std::path::{Path, PathBuf};

/// `trilimb report INPUT [--out DIR]`: 0 when the figures are written, 2 when the input is
/// not a log or sweep output (or holds nothing to draw, or is not a regular file of at
/// most 1 GiB) or `DIR` exists as a file, 3 when they cannot be written.
pub fn report(input: &Path, out: Option<&Path>) -> u8 {
    let dir = out.map(Path::to_path_buf).unwrap_or_else(|| {
        PathBuf::from("reports").join(
            input
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| "report".into()),
        )
    });
    if let Err(e) = crate::batch::log::check_output_dir(&dir, "--out", &[input.to_path_buf()]) {
        say!("error: bad input: {e}");
        return EXIT_BAD_INPUT;
    }
    let mut o = Out::default();
    match draw(input, &dir) {
        Ok(files) => {
            for f in files {
                o.line(&f.display().to_string());
            }
            o.finish(EXIT_PASS)
        }
        Err(e) => {
            say!("error: {e}");
            match e {
                ReportError::BadInput(_) => EXIT_BAD_INPUT,
                ReportError::Write(_) => EXIT_WRITE_ERROR,
            }
        }
    }
}
