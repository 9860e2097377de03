//! `trilimb report LOG|SWEEP.jsonl [--out DIR]`: the paper's figures of a run, from its MCAP
//! log, or a sweep's success rates and failure reasons, from its result lines; each figure
//! as PNG and SVG (plotters).

pub mod log;
pub mod path;
pub mod plot;
pub mod sweep;

use std::path::{Path, PathBuf};

/// Why a report was not drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReportError {
    /// The input is not a readable log or sweep output, or holds nothing to draw.
    #[error("{0}")]
    BadInput(String),
    /// A figure could not be written.
    #[error("{0}")]
    Write(String),
}

/// Writes the figures of `input` (an MCAP log or sweep JSON lines) into `out`; returns the
/// files written. Err: the input cannot be read or holds nothing to draw.
pub fn report(input: &Path, out: &Path) -> Result<Vec<PathBuf>, ReportError> {
    use ReportError::BadInput;
    // A regular file of at most 1 GiB (a FIFO would block, /dev/zero never end), and a log
    // that starts as one: refused before it is read.
    let regular = std::fs::metadata(input).is_ok_and(|m| m.is_file());
    let starts_as_log = regular
        && std::fs::File::open(input)
            .and_then(|f| {
                use std::io::Read;
                let mut head = Vec::new();
                f.take(8).read_to_end(&mut head).map(|_| head)
            })
            .is_ok_and(|h| h.starts_with(mcap::MAGIC));
    if starts_as_log {
        crate::record::inspect::check_head(input).map_err(BadInput)?;
    }
    let bytes = crate::error::read_bytes(input, crate::record::inspect::MAX_LOG_BYTES)
        .map_err(|e| BadInput(e.to_string()))?;
    let figures = if bytes.starts_with(mcap::MAGIC) {
        let name = scenario_name(&bytes).unwrap_or_else(|| {
            input
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default()
        });
        log::figures(&bytes, &name).map_err(|e| BadInput(format!("{}: {e}", input.display())))?
    } else {
        let lines = read_lines(input, &bytes).map_err(BadInput)?;
        if lines.is_empty() {
            return Err(BadInput(format!(
                "{}: no sweep result lines",
                input.display()
            )));
        }
        sweep::figures(&lines)
    };
    if figures.is_empty() {
        return Err(BadInput(format!("{}: nothing to draw", input.display())));
    }
    let mut files = Vec::new();
    for f in &figures {
        files.extend(plot::write(f, out).map_err(ReportError::Write)?);
    }
    Ok(files)
}

/// The sweep's figures into `out` (for `sweep --report DIR`).
pub fn sweep_report(
    lines: &[crate::batch::sweep::RunLine],
    out: &Path,
) -> Result<Vec<PathBuf>, String> {
    let mut files = Vec::new();
    for f in &sweep::figures(lines) {
        files.extend(plot::write(f, out)?);
    }
    Ok(files)
}

/// Prints the files written (stderr); passes an error on.
pub fn print_written(r: Result<Vec<PathBuf>, String>) -> Result<(), String> {
    for f in r? {
        say!("figure: {}", f.display());
    }
    Ok(())
}

/// A sweep, or with `vary` (`KEY=FROM:TO:STEP`) the sweep for each value of a key.
pub fn vary_or_sweep(
    model: &crate::model::RobotModel,
    sc: &crate::scenario::Scenario,
    vary: Option<&str>,
    opts: &crate::batch::sweep::SweepOptions,
) -> Result<Vec<crate::batch::sweep::RunLine>, String> {
    match vary {
        None => Ok(crate::batch::sweep::run_sweep(model, sc, opts, &|_| {})),
        Some(spec) => {
            let v = crate::vary::parse(spec)?;
            crate::vary::run(model, sc, &v, opts)
        }
    }
}

/// The scenario (and seed) a log's metadata names.
fn scenario_name(bytes: &[u8]) -> Option<String> {
    for rec in mcap::read::LinearReader::new(bytes).ok()? {
        if let Ok(mcap::records::Record::Metadata(m)) = rec {
            if m.name == "trilimb" {
                let sc = m.metadata.get("scenario")?;
                return Some(match m.metadata.get("seed") {
                    Some(seed) => format!("{sc} (seed {seed})"),
                    None => sc.clone(),
                });
            }
        }
    }
    None
}

/// Sweep result lines (a `--vary` sweep repeats its seeds for each value, so unlike
/// `merge` a seed may appear more than once).
fn read_lines(path: &Path, bytes: &[u8]) -> Result<Vec<crate::batch::sweep::RunLine>, String> {
    let text = std::str::from_utf8(bytes).map_err(|_| {
        format!(
            "{}: neither an MCAP log nor sweep JSON lines",
            path.display()
        )
    })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        out.push(serde_json::from_str(line).map_err(|e| {
            format!(
                "{}: line {}: not a sweep result line: {e}",
                path.display(),
                i + 1
            )
        })?);
    }
    Ok(out)
}
