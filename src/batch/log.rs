//! A run's log file, written whole or not at all: the recorder writes a temporary file
//! beside the log (`<log>.<pid>-<n>.partial`), which is renamed to the log's path only
//! once it is finished. So a log path never holds a half-written file: two runs writing
//! the same path leave one whole log (the last to finish), a run killed with SIGKILL leaves
//! only its `.partial` file (readable up to its last complete chunk), and a run that fails
//! to write leaves nothing. A write error stops the run at the next control tick.

use crate::model::RobotModel;
use crate::record::Recorder;
use crate::run::{Event, RunObserver, Snapshot, WorldInfo};
use crate::scenario::Scenario;
use crate::verdict::{Metrics, Verdict};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// Why a log could not be written.
#[derive(Debug, thiserror::Error)]
#[error("writing the log {}: {message}", path.display())]
pub struct LogError {
    /// The log's path (not the temporary file's).
    pub path: PathBuf,
    pub message: String,
}

/// One run's log while it is written; a [`RunObserver`] (the recorder inside it).
pub struct LogSink {
    recorder: Option<Recorder>,
    path: PathBuf,
    partial: PathBuf,
    /// Raised on a write error (and copied from `outer`): the run's stop flag.
    stop: Arc<AtomicBool>,
    /// The process's stop flag (SIGINT/SIGTERM), if any.
    outer: Option<Arc<AtomicBool>>,
}

/// The temporary file `path` is written to: unique in this process and across processes.
fn partial_path(path: &Path) -> PathBuf {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".{}-{n}.partial", std::process::id()));
    path.with_file_name(name)
}

impl LogSink {
    /// Starts the log of `path` (its folder is created). `outer`: the process's stop flag,
    /// which the run's flag ([`LogSink::stop_flag`]) follows.
    pub fn create(
        path: &Path,
        command_line: String,
        outer: Option<Arc<AtomicBool>>,
    ) -> Result<LogSink, LogError> {
        let partial = partial_path(path);
        let recorder = Recorder::create(&partial, command_line).map_err(|e| LogError {
            path: path.to_path_buf(),
            message: e.message,
        })?;
        Ok(LogSink {
            recorder: Some(recorder),
            path: path.to_path_buf(),
            partial,
            stop: Arc::new(AtomicBool::new(false)),
            outer,
        })
    }

    /// The flag to give the run (`RunOptions::stop`): raised by a write error or by the
    /// process's stop flag.
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    /// The recorder inside (to serve the run live as well).
    pub fn recorder_mut(&mut self) -> Option<&mut Recorder> {
        self.recorder.as_mut()
    }

    /// The log's final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The first write error, if any.
    pub fn error(&self) -> Option<&str> {
        self.recorder.as_ref().and_then(|r| r.error())
    }

    /// Finishes the file and moves it to its path. Err: a write error (the temporary file is
    /// removed, nothing is left at the path).
    pub fn finish(mut self) -> Result<PathBuf, LogError> {
        let Some(mut rec) = self.recorder.take() else {
            return Err(self.failed("already finished".into()));
        };
        if let Err(e) = rec.close() {
            let _ = std::fs::remove_file(&self.partial);
            return Err(self.failed(e.message));
        }
        drop(rec);
        std::fs::rename(&self.partial, &self.path).map_err(|e| {
            let _ = std::fs::remove_file(&self.partial);
            self.failed(format!("cannot move the finished file into place: {e}"))
        })?;
        Ok(self.path.clone())
    }

    /// Finishes nothing: the temporary file is removed (a sweep keeps only failing runs).
    pub fn discard(mut self) {
        self.remove();
    }

    fn remove(&mut self) {
        if let Some(rec) = self.recorder.take() {
            drop(rec);
            let _ = std::fs::remove_file(&self.partial);
        }
    }

    fn failed(&self, message: String) -> LogError {
        LogError {
            path: self.path.clone(),
            message,
        }
    }

    fn watch(&mut self) {
        if let Some(r) = self.recorder.as_mut() {
            r.check_write();
        }
        let outer = self
            .outer
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst));
        if outer || self.error().is_some() {
            self.stop.store(true, Ordering::SeqCst);
        }
    }
}

/// A sink dropped without [`LogSink::finish`] (a panic unwinding through the run) leaves no
/// file behind.
impl Drop for LogSink {
    fn drop(&mut self) {
        self.remove();
    }
}

impl RunObserver for LogSink {
    fn start(
        &mut self,
        model: &RobotModel,
        sc: &Scenario,
        world: &WorldInfo,
        first: &Snapshot,
        seed: u64,
    ) {
        if let Some(r) = self.recorder.as_mut() {
            r.start(model, sc, world, first, seed);
        }
        self.watch();
    }
    fn tick(&mut self, model: &RobotModel, tick: &Snapshot) {
        if let Some(r) = self.recorder.as_mut() {
            r.tick(model, tick);
        }
        self.watch();
    }
    fn event(&mut self, event: &Event) {
        if let Some(r) = self.recorder.as_mut() {
            r.event(event);
        }
    }
    fn attach(&mut self, attachment: &crate::plan::Attachment) {
        if let Some(r) = self.recorder.as_mut() {
            r.attach(attachment);
        }
    }
    fn finish(&mut self, verdict: &Verdict, metrics: &Metrics, time: f64) {
        if let Some(r) = self.recorder.as_mut() {
            r.finish(verdict, metrics, time);
        }
    }
    fn running_period(&self) -> Option<f64> {
        self.recorder.as_ref().and_then(|r| r.running_period())
    }
    fn running(&mut self, verdict: &Verdict, time: f64) {
        if let Some(r) = self.recorder.as_mut() {
            r.running(verdict, time);
        }
    }
}

/// `path` as the file system resolves it (its folder canonical, when it exists).
fn resolved(path: &Path) -> PathBuf {
    if let Ok(p) = path.canonicalize() {
        return p;
    }
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    match (dir.canonicalize(), path.file_name()) {
        (Ok(d), Some(n)) => d.join(n),
        _ => path.to_path_buf(),
    }
}

/// Refuses a log path that would replace one of the run's input files, a folder, a device
/// or FIFO, or a file that is not an MCAP log (a log replaces only an older log).
pub fn check_log_path(path: &Path, inputs: &[PathBuf]) -> Result<(), crate::error::BadInput> {
    check_output_file(path, "--out", inputs, "an MCAP log", &|head| {
        head.starts_with(mcap::MAGIC)
    })
}

/// Refuses an output file (`option` names it) that would replace one of the command's
/// input files, a folder, a device or FIFO, or an existing file that is not `kind` (`is_kind`
/// judges its first 64 bytes; an empty file may be replaced): an output replaces only an
/// older output of its own kind.
pub fn check_output_file(
    path: &Path,
    option: &str,
    inputs: &[PathBuf],
    kind: &str,
    is_kind: &dyn Fn(&[u8]) -> bool,
) -> Result<(), crate::error::BadInput> {
    use std::io::Read;
    let bad = |p: String| crate::error::BadInput::new(path, option, p);
    let target = resolved(path);
    if let Some(i) = inputs.iter().find(|i| resolved(i) == target) {
        return Err(bad(format!(
            "is an input of the command ({}): refusing to overwrite it",
            i.display()
        )));
    }
    let Ok(meta) = std::fs::metadata(path) else {
        return Ok(());
    };
    if !meta.is_file() {
        return Err(bad(
            "exists and is not a regular file (a folder, device or FIFO)".into(),
        ));
    }
    let mut head = Vec::new();
    let read = std::fs::File::open(path).and_then(|f| f.take(64).read_to_end(&mut head));
    if read.is_err() || (!head.is_empty() && !is_kind(&head)) {
        return Err(bad(format!(
            "exists and is not {kind}: refusing to overwrite it (remove it, or write elsewhere)"
        )));
    }
    Ok(())
}

/// Refuses an output folder (`option` names it) that exists as something other than a
/// folder, or that is one of the command's input files.
pub fn check_output_dir(
    path: &Path,
    option: &str,
    inputs: &[PathBuf],
) -> Result<(), crate::error::BadInput> {
    let bad = |p: String| crate::error::BadInput::new(path, option, p);
    let target = resolved(path);
    if let Some(i) = inputs.iter().find(|i| resolved(i) == target) {
        return Err(bad(format!(
            "is an input of the command ({}): {option} takes a folder for the figures",
            i.display()
        )));
    }
    match std::fs::metadata(path) {
        Ok(m) if !m.is_dir() => Err(bad(format!(
            "exists and is not a folder: {option} takes a folder for the figures (it is created if missing); give another path or remove the file"
        ))),
        _ => Ok(()),
    }
}
