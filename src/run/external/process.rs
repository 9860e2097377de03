//! The planner's process: started with piped standard streams, written by one thread
//! (a planner that stops reading cannot block the bench), read line by line by another
//! (so an answer can be waited for with a deadline), its standard error kept by a third.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Longest line the planner may send (bytes).
pub const MAX_LINE: u64 = 16 << 20;

/// Most bytes of the planner's standard error kept for the log.
pub const MAX_STDERR: usize = 1 << 20;

/// s to wait for the process to exit once its output has closed, or after `end`.
pub const EXIT_GRACE: f64 = 1.0;

/// What the reader thread saw.
enum Line {
    Text(String),
    TooLong,
    /// End of output (or a read error, in words).
    Closed(Option<String>),
}

/// Why no answer came.
#[derive(Debug, Clone, PartialEq)]
pub enum NoAnswer {
    /// Nothing within the budget.
    Timeout,
    /// The output closed: the process exited (its status, if known) or closed it.
    Closed {
        status: Option<String>,
        error: Option<String>,
    },
    TooLong,
}

/// A running planner process.
pub struct Process {
    child: Child,
    input: Option<Sender<Vec<u8>>>,
    lines: Receiver<Line>,
    stderr: Arc<Mutex<Vec<u8>>>,
    stderr_closed: Receiver<()>,
    /// Set once the writer thread failed (the planner closed its input).
    write_error: Arc<Mutex<Option<String>>>,
}

impl Process {
    /// Starts `program args…` in `dir`.
    pub fn spawn(program: &Path, args: &[String], dir: &Path) -> std::io::Result<Process> {
        let mut child = Command::new(program)
            .args(args)
            .current_dir(dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()?;
        let (stdin, stdout, stderr) =
            match (child.stdin.take(), child.stdout.take(), child.stderr.take()) {
                (Some(a), Some(b), Some(c)) => (a, b, c),
                _ => {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(std::io::Error::other("no pipe to the process"));
                }
            };
        let write_error = Arc::new(Mutex::new(None));
        let input = writer(stdin, write_error.clone());
        let (line_tx, lines) = mpsc::channel();
        std::thread::spawn(move || read_lines(stdout, &line_tx));
        let kept = Arc::new(Mutex::new(Vec::new()));
        let (closed_tx, stderr_closed) = mpsc::channel();
        let k = kept.clone();
        std::thread::spawn(move || {
            keep_stderr(stderr, &k);
            let _ = closed_tx.send(());
        });
        Ok(Process {
            child,
            input: Some(input),
            lines,
            stderr: kept,
            stderr_closed,
            write_error,
        })
    }

    /// Queues one line for the planner. Err: it closed its input.
    pub fn send(&self, line: Vec<u8>) -> Result<(), String> {
        if let Some(e) = self.write_error.lock().ok().and_then(|e| e.clone()) {
            return Err(e);
        }
        match &self.input {
            Some(tx) => tx.send(line).map_err(|_| "its input is closed".to_string()),
            None => Err("its input is closed".to_string()),
        }
    }

    /// The next line, waiting at most `budget`.
    pub fn receive(&mut self, budget: Duration) -> Result<String, NoAnswer> {
        match self.lines.recv_timeout(budget) {
            Ok(Line::Text(s)) => Ok(s),
            Ok(Line::TooLong) => Err(NoAnswer::TooLong),
            Ok(Line::Closed(error)) => Err(NoAnswer::Closed {
                status: self.exit_within(EXIT_GRACE).map(describe),
                error,
            }),
            Err(RecvTimeoutError::Timeout) => Err(NoAnswer::Timeout),
            Err(RecvTimeoutError::Disconnected) => Err(NoAnswer::Closed {
                status: self.exit_within(EXIT_GRACE).map(describe),
                error: None,
            }),
        }
    }

    /// The exit status, waiting at most `grace` s for it.
    fn exit_within(&mut self, grace: f64) -> Option<ExitStatus> {
        let until = Instant::now() + Duration::from_secs_f64(grace);
        loop {
            match self.child.try_wait() {
                Ok(Some(s)) => return Some(s),
                Ok(None) if Instant::now() < until => {
                    std::thread::sleep(Duration::from_millis(5));
                }
                _ => return None,
            }
        }
    }

    /// Closes its input, lets it exit within `grace` s, stops it otherwise; its
    /// standard error as kept.
    pub fn stop(&mut self, grace: f64) -> Vec<u8> {
        self.input = None;
        if self.exit_within(grace).is_none() {
            self.kill();
        }
        // Its standard error closes with it (unless a child of its own holds it open).
        let _ = self
            .stderr_closed
            .recv_timeout(Duration::from_secs_f64(grace));
        self.stderr.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// Stops the process now.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The last line of a standard error (for a fault's reason), at most 300 characters.
pub fn last_words(stderr: &[u8]) -> Option<String> {
    let text = String::from_utf8_lossy(stderr);
    let line = text.lines().rev().find(|l| !l.trim().is_empty())?.trim();
    Some(line.chars().take(300).collect())
}

impl Drop for Process {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.kill();
        }
    }
}

fn describe(s: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit status {c}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => s.to_string(),
    }
}

fn writer(mut stdin: ChildStdin, error: Arc<Mutex<Option<String>>>) -> Sender<Vec<u8>> {
    let (tx, rx) = mpsc::channel::<Vec<u8>>();
    std::thread::spawn(move || {
        for line in rx {
            if let Err(e) = stdin.write_all(&line).and_then(|_| stdin.flush()) {
                if let Ok(mut slot) = error.lock() {
                    *slot = Some(format!("it closed its input ({e})"));
                }
                return;
            }
        }
    });
    tx
}

fn read_lines(stdout: impl Read, tx: &Sender<Line>) {
    let mut r = BufReader::new(stdout);
    loop {
        let mut buf = Vec::new();
        match (&mut r).take(MAX_LINE + 1).read_until(b'\n', &mut buf) {
            Ok(0) => {
                let _ = tx.send(Line::Closed(None));
                return;
            }
            Ok(_) if buf.len() as u64 > MAX_LINE => {
                let _ = tx.send(Line::TooLong);
                return;
            }
            Ok(_) => {
                let text = String::from_utf8_lossy(&buf).trim_end().to_string();
                if tx.send(Line::Text(text)).is_err() {
                    return;
                }
            }
            Err(e) => {
                let _ = tx.send(Line::Closed(Some(e.to_string())));
                return;
            }
        }
    }
}

fn keep_stderr(stderr: impl Read, kept: &Mutex<Vec<u8>>) {
    let mut r = BufReader::new(stderr);
    let mut buf = [0u8; 8192];
    let mut dropped = 0usize;
    loop {
        match r.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                if let Ok(mut k) = kept.lock() {
                    let room = MAX_STDERR.saturating_sub(k.len()).min(n);
                    k.extend_from_slice(&buf[..room]);
                    dropped += n - room;
                }
            }
        }
    }
    if dropped > 0 {
        if let Ok(mut k) = kept.lock() {
            k.extend_from_slice(format!("\n[{dropped} more bytes not kept]\n").as_bytes());
        }
    }
}
