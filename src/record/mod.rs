//! The recorder (SPEC section 6), written through the official Foxglove SDK: every run gets
//! its own `foxglove::Context` with its channels, an MCAP writer (chunked, zstd, summary and
//! indexes) and, with `run --live`, a WebSocket server on the same context, so the file and
//! the live view carry the same channels. Every channel is protobuf: Foxglove's well-known
//! types where one fits, ours derived with `#[derive(Encode)]` (see [`messages`]). Times are
//! simulated time; log time = publish time = the message's timestamp.

pub mod clearance;
pub mod decode;
pub mod inspect;
pub mod latch;
pub mod live;
pub mod messages;
mod observer;
pub use observer::event_text;
pub mod operator;
pub mod scene;

use crate::model::RobotModel;
use crate::plan::Telemetry;
use crate::run::{Event, EventKind, RunObserver, Snapshot, WorldInfo};
use crate::scenario::Scenario;
use crate::sim::SimEvent;
use crate::verdict::{Metrics, Status};
use foxglove::messages::{
    log::Level, FrameTransform, FrameTransforms, Log, PosesInFrame, Quaternion, SceneUpdate,
    Vector3,
};
use foxglove::{Channel, Context, McapWriteOptions, McapWriterHandle};
use messages::*;
use nalgebra::Isometry3;
use scene::{SceneBuilder, SceneState};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Chunk size (bytes, before compression): small enough that a killed run loses little.
pub const CHUNK_SIZE: u64 = 256 * 1024;

/// s of simulated time after which the whole scene is sent again even if nothing changed
/// (it is always sent when something does: a cup's state, an obstacle, a new cup path).
pub const SCENE_PERIOD: f64 = 1.0;

/// Channels of a trilimb log (topic names).
pub mod topic {
    pub const TF: &str = "/tf";
    pub const SCENE: &str = "/scene";
    pub const ROBOT_DESCRIPTION: &str = "/robot_description";
    pub const EVENTS: &str = "/events";
    pub const JOINT_STATES: &str = "/joint_states";
    pub const CUPS: &str = "/cups";
    pub const CLEARANCE: &str = "/clearance";
    pub const PLAN: &str = "/plan";
    pub const CUP_PATH: &str = "/plan/cup_path";
    pub const PLANNER: &str = "/planner";
    pub const PLANNING_CALLS: &str = "/planner/calls";
    pub const COMPLIANCE: &str = "/compliance";
    pub const OBJECTIVE: &str = "/plan/objective";
    pub const VERDICT: &str = "/verdict";
    /// The verdict as the criteria stand, from t = 0 (`SCENE_PERIOD` apart), then final.
    pub const RUNNING_VERDICT: &str = "/verdict/running";
    pub use super::operator::{OPERATOR_TOPIC as OPERATOR, STATUS_TOPIC as OPERATOR_STATUS};
}

/// The Foxglove/Lichtblick layout (in the repository's `foxglove/` folder) for a kind of
/// run: a climb, a reach, or a scripted step (also a plain stand).
pub fn layout(sc: &Scenario) -> &'static str {
    if sc.task.climb.is_some() {
        "foxglove/trilimb-climb.layout.json"
    } else if sc.task.reach.is_some() {
        "foxglove/trilimb-reach.layout.json"
    } else {
        "foxglove/trilimb-step.layout.json"
    }
}

/// The operator's channels (live view only).
struct OperatorChannels {
    status: Channel<OperatorReply>,
    obstacle: Channel<OperatorObstacle>,
}

/// One run's channels, built on the run's own context.
struct Channels {
    tf: Channel<FrameTransforms>,
    scene: Channel<SceneUpdate>,
    robot_description: Channel<RobotDescription>,
    events: Channel<Log>,
    joint_states: Channel<JointStates>,
    cups: Channel<Cups>,
    clearance: Channel<Clearance>,
    plan: Channel<PosesInFrame>,
    cup_path: Channel<PosesInFrame>,
    planner: Channel<PlannerProgress>,
    planning_calls: Channel<messages::PlanningCall>,
    compliance: Channel<Compliance>,
    objective: Channel<Objective>,
    verdict: Channel<messages::Verdict>,
    running: Channel<messages::Verdict>,
    operator: Option<OperatorChannels>,
}

impl Channels {
    fn new(ctx: &Arc<Context>) -> Channels {
        Channels {
            tf: ctx.channel_builder(topic::TF).build(),
            scene: ctx.channel_builder(topic::SCENE).build(),
            robot_description: ctx.channel_builder(topic::ROBOT_DESCRIPTION).build(),
            events: ctx.channel_builder(topic::EVENTS).build(),
            joint_states: ctx.channel_builder(topic::JOINT_STATES).build(),
            cups: ctx.channel_builder(topic::CUPS).build(),
            clearance: ctx.channel_builder(topic::CLEARANCE).build(),
            plan: ctx.channel_builder(topic::PLAN).build(),
            cup_path: ctx.channel_builder(topic::CUP_PATH).build(),
            planner: ctx.channel_builder(topic::PLANNER).build(),
            planning_calls: ctx.channel_builder(topic::PLANNING_CALLS).build(),
            compliance: ctx.channel_builder(topic::COMPLIANCE).build(),
            objective: ctx.channel_builder(topic::OBJECTIVE).build(),
            verdict: ctx.channel_builder(topic::VERDICT).build(),
            running: ctx.channel_builder(topic::RUNNING_VERDICT).build(),
            operator: None,
        }
    }
}

/// The MCAP file of a run.
struct LogFile {
    writer: McapWriterHandle<BufWriter<WatchedFile>>,
    /// The first write error of the file, shared with it.
    error: Arc<std::sync::Mutex<Option<String>>>,
}

/// The log's file as the MCAP writer sees it: the first write error is kept where the
/// recorder reads it at every control tick ([`Recorder::check_write`]), since the SDK's
/// writer reports a failed chunk write only in its own log and goes on.
struct WatchedFile {
    file: File,
    error: Arc<std::sync::Mutex<Option<String>>>,
}

impl WatchedFile {
    fn keep<T>(&self, r: std::io::Result<T>) -> std::io::Result<T> {
        if let Err(e) = &r {
            let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| e.to_string());
        }
        r
    }
}

impl std::io::Write for WatchedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let r = self.file.write(buf);
        self.keep(r)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let r = self.file.flush();
        self.keep(r)
    }
}

impl std::io::Seek for WatchedFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        let r = self.file.seek(pos);
        self.keep(r)
    }
}

/// Records one run: to an MCAP file, to a live view, or both.
pub struct Recorder {
    ctx: Arc<Context>,
    ch: Channels,
    file: Option<LogFile>,
    path: Option<PathBuf>,
    /// Command line, for the metadata record.
    command_line: String,
    scene: Option<SceneBuilder>,
    state: SceneState,
    /// s of the last whole-scene message.
    last_scene: f64,
    shapes: Option<clearance::LinkShapes>,
    /// m, the scenario's `min_clearance`.
    criterion: Option<f64>,
    /// Whether `/planner/calls` carries each call's CPU time: only under the measured
    /// clock, where the run depends on it anyway; otherwise a log is the same bytes run
    /// after run.
    log_cpu: bool,
    live: Option<live::Live>,
    /// What a late client is sent again (live view only).
    latch: Option<latch::Latch>,
    /// GA generations logged so far.
    generations: u64,
    error: Option<String>,
}

/// A recorder failure (I/O or MCAP encoding).
#[derive(Debug, thiserror::Error)]
#[error("recording {path}: {message}")]
pub struct RecordError {
    pub path: PathBuf,
    pub message: String,
}

impl Recorder {
    /// Creates the log (and its folder). Nothing is written before the input has been
    /// validated: call this only with a loaded scenario and model. The caller gives it a
    /// temporary name and renames it once finished (`batch::log::LogSink`).
    pub fn create(path: &Path, command_line: String) -> Result<Recorder, RecordError> {
        let err = |m: String| RecordError {
            path: path.to_path_buf(),
            message: m,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        }
        let error = Arc::new(std::sync::Mutex::new(None));
        let file = WatchedFile {
            file: File::create(path).map_err(|e| err(e.to_string()))?,
            error: error.clone(),
        };
        let ctx = Context::new();
        let options = McapWriteOptions::new()
            .compression(Some(foxglove::McapCompression::Zstd))
            .chunk_size(Some(CHUNK_SIZE))
            .profile("");
        let writer = ctx
            .mcap_writer_with_options(options)
            .create(BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        let mut r = Recorder::on(ctx, command_line);
        r.file = Some(LogFile { writer, error });
        r.path = Some(path.to_path_buf());
        Ok(r)
    }

    /// A recorder without a file (for a live view alone).
    pub fn without_file(command_line: String) -> Recorder {
        Recorder::on(Context::new(), command_line)
    }

    fn on(ctx: Arc<Context>, command_line: String) -> Recorder {
        Recorder {
            ch: Channels::new(&ctx),
            ctx,
            file: None,
            path: None,
            command_line,
            scene: None,
            state: SceneState {
                cups: Vec::new(),
                present: Vec::new(),
                cup_path: Vec::new(),
            },
            last_scene: f64::NEG_INFINITY,
            shapes: None,
            criterion: None,
            log_cpu: false,
            live: None,
            latch: None,
            generations: 0,
            error: None,
        }
    }

    /// Serves the run live over the Foxglove WebSocket protocol (see [`live`]). Returns the
    /// port it listens on.
    pub fn serve_live(&mut self, opts: &live::LiveOptions) -> Result<u16, String> {
        let l = live::Live::start(&self.ctx, opts)?;
        let port = l.port();
        self.live = Some(l);
        self.latch = Some(latch::Latch::default());
        self.ch.operator = Some(OperatorChannels {
            status: self.ctx.channel_builder(topic::OPERATOR_STATUS).build(),
            obstacle: self.ctx.channel_builder(topic::OPERATOR).build(),
        });
        Ok(port)
    }

    /// Pacing of a live view stops when `stop` is set or at `deadline` (`--max-wall`).
    pub fn live_limits(
        &mut self,
        stop: Option<Arc<std::sync::atomic::AtomicBool>>,
        deadline: Option<std::time::Instant>,
    ) {
        if let Some(l) = self.live.as_mut() {
            l.limits(stop, deadline);
        }
    }

    /// `--wait-for-client`: waits until a live client has subscribed (true), `timeout` s
    /// have passed or the run must stop (false). True at once without a live view.
    pub fn wait_for_client(&self, timeout: f64) -> bool {
        self.live
            .as_ref()
            .is_none_or(|l| l.wait_for_client(timeout))
    }

    /// Where the operator's obstacles arrive (live view only): hand it to
    /// [`crate::run::RunOptions::operator`].
    pub fn operator_inbox(&self) -> Option<crate::run::OperatorInbox> {
        self.live.as_ref().map(|l| l.inbox())
    }

    /// Whether it writes a file.
    pub fn has_file(&self) -> bool {
        self.path.is_some()
    }

    /// The finished log's path (empty: no file).
    pub fn path(&self) -> &Path {
        self.path.as_deref().unwrap_or(Path::new(""))
    }

    /// The first error met while writing, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Takes up a write error the file met since the last call (the caller stops the run
    /// on [`Recorder::error`]).
    pub fn check_write(&mut self) {
        let e = self
            .file
            .as_ref()
            .and_then(|f| f.error.lock().unwrap_or_else(|p| p.into_inner()).clone());
        if let Some(e) = e {
            self.fail(e);
        }
    }

    fn fail(&mut self, e: impl std::fmt::Display) {
        if self.error.is_none() {
            self.error = Some(e.to_string());
        }
    }

    /// Finishes the file (summary, indexes) and gives it its name; stops a live view. Also
    /// done on drop.
    pub fn close(&mut self) -> Result<(), RecordError> {
        if let Some(l) = self.live.take() {
            l.stop();
        }
        self.check_write();
        if let Some(f) = self.file.take() {
            match f.writer.close() {
                Ok(w) => match w.into_inner() {
                    Ok(watched) => {
                        if let Err(e) = watched.file.sync_all() {
                            self.fail(e);
                        }
                    }
                    Err(e) => self.fail(e.error()),
                },
                Err(e) => self.fail(e),
            }
            if let Some(e) = f.error.lock().unwrap_or_else(|p| p.into_inner()).clone() {
                self.fail(e);
            }
        }
        match &self.error {
            Some(m) => Err(RecordError {
                path: self.path.clone().unwrap_or_default(),
                message: m.clone(),
            }),
            None => Ok(()),
        }
    }

    fn write_scene(&mut self, model: &RobotModel, tick: &Snapshot) {
        self.last_scene = tick.time;
        if let Some(b) = &self.scene {
            if self.ch.scene.has_sinks() || self.latch.is_some() {
                let msg = b.build(model, tick.time, &self.state, tick.obstacles);
                let last = self.latch.as_mut().map(|l| &mut l.scene);
                latch::log(&self.ch.scene, last, &msg, nanos(tick.time));
            }
        }
    }

    fn transforms(&self, model: &RobotModel, tick: &Snapshot) -> Option<FrameTransforms> {
        let poses = tick.link_poses;
        let finite = |p: &Isometry3<f64>| {
            p.translation.vector.iter().all(|x| x.is_finite())
                && p.rotation.coords.iter().all(|x| x.is_finite())
        };
        if !poses.iter().all(finite) {
            return None;
        }
        let ts = stamp(tick.time);
        let tf = |parent: &str, child: &str, p: &Isometry3<f64>| {
            let t = p.translation.vector;
            let r = p.rotation.quaternion();
            FrameTransform {
                timestamp: Some(ts),
                parent_frame_id: parent.into(),
                child_frame_id: child.into(),
                translation: Some(Vector3 {
                    x: q(t.x),
                    y: q(t.y),
                    z: q(t.z),
                }),
                rotation: Some(Quaternion {
                    x: q(r.i),
                    y: q(r.j),
                    z: q(r.k),
                    w: q(r.w),
                }),
            }
        };
        let mut transforms = Vec::with_capacity(model.joints.len() + 1 + tick.obstacles.len());
        transforms.push(tf(
            "world",
            &model.links[model.root].name,
            &poses[model.root],
        ));
        for j in &model.joints {
            let rel = poses[j.parent].inverse() * poses[j.child];
            transforms.push(tf(
                &model.links[j.parent].name,
                &model.links[j.child].name,
                &rel,
            ));
        }
        for o in tick.obstacles.iter().filter(|o| o.present) {
            if finite(&o.pose) {
                transforms.push(tf("world", &scene::obstacle_frame(&o.spec.name), &o.pose));
            }
        }
        Some(FrameTransforms { transforms })
    }

    fn log_telemetry(&mut self, model: &RobotModel, tick: &Snapshot) {
        let t = tick.time;
        let (ns, ts) = (nanos(t), stamp(t));
        for item in &tick.output.report.telemetry {
            match item {
                Telemetry::CupPath(path) => {
                    self.state.cup_path = path.clone();
                    let poses = path
                        .iter()
                        .map(|p| scene::pose(&Isometry3::translation(p.x, p.y, p.z)))
                        .collect();
                    let msg = PosesInFrame {
                        timestamp: Some(ts),
                        frame_id: "world".into(),
                        poses,
                    };
                    let last = self.latch.as_mut().map(|l| &mut l.cup_path);
                    latch::log(&self.ch.cup_path, last, &msg, ns);
                }
                Telemetry::Generation(g) => latch::log(
                    &self.ch.planner,
                    self.latch.as_mut().map(|l| &mut l.planner),
                    &PlannerProgress {
                        timestamp: ts,
                        phase: g.phase as u64,
                        generation: g.generation as u64,
                        index: {
                            self.generations += 1;
                            self.generations - 1
                        },
                        best: g.best,
                        mean: g.mean,
                        worst: g.worst,
                        pc: g.pc,
                        pm: g.pm,
                        rules: g.rules.clone(),
                    },
                    ns,
                ),
                Telemetry::Compliance(c) => self.ch.compliance.log_with_time(
                    &Compliance {
                        timestamp: ts,
                        torque: c.torque,
                        force: c.force,
                        fired: c
                            .fired
                            .iter()
                            .map(|(rule, strength)| FiredRule {
                                rule: rule.clone(),
                                strength: *strength,
                            })
                            .collect(),
                        dtheta: c.dtheta,
                        dq: c.dq,
                    },
                    ns,
                ),
                Telemetry::PlanningCall(c) => self.ch.planning_calls.log_with_time(
                    &messages::PlanningCall {
                        timestamp: stamp(c.start),
                        kind: match c.kind {
                            crate::plan::CallKind::Solve => messages::CallKind::Solve,
                            crate::plan::CallKind::Next => messages::CallKind::Next,
                            crate::plan::CallKind::Swing => messages::CallKind::Swing,
                        },
                        latency: c.latency,
                        cpu: if self.log_cpu { c.cpu } else { 0.0 },
                        forward: c.work.forward,
                        ik: c.work.ik,
                        checks: c.work.checks,
                        distances: c.work.distances,
                        projections: c.work.projections,
                        inferences: c.work.inferences,
                        evaluations: c.work.evaluations,
                    },
                    nanos(c.start),
                ),
                Telemetry::Objective(o) => {
                    let r = o.base.rotation.quaternion();
                    let v = o.base.translation.vector;
                    latch::log(
                        &self.ch.objective,
                        self.latch.as_mut().map(|l| &mut l.objective),
                        &Objective {
                            timestamp: ts,
                            base_position: [v.x, v.y, v.z],
                            base_orientation: [r.i, r.j, r.k, r.w],
                            name: model.joints.iter().map(|j| j.name.clone()).collect(),
                            position: o.q.clone(),
                            fitness: o.fitness,
                            collision: o.collision,
                            distance: o.distance,
                            tilt_deg: o.tilt.to_degrees(),
                            balance: o.balance,
                        },
                        ns,
                    );
                }
            }
        }
    }

    fn log_clearance(&mut self, model: &RobotModel, tick: &Snapshot) {
        if !self.ch.clearance.has_sinks() {
            return;
        }
        let mut obstacles = Vec::new();
        if let Some(shapes) = &self.shapes {
            for o in tick.obstacles.iter().filter(|o| o.present) {
                let (d, link) = shapes.distance(tick.link_poses, o);
                if d.is_finite() {
                    obstacles.push(ObstacleClearance {
                        obstacle: o.spec.name.clone(),
                        distance: q(d),
                        link: model.links[link].name.clone(),
                    });
                }
            }
        }
        let nearest = tick.clearance.filter(|c| c.distance.is_finite());
        let msg = Clearance {
            timestamp: stamp(tick.time),
            min_distance: nearest.map(|c| q(c.distance)),
            link: nearest.map(|c| model.links[c.link].name.clone()),
            obstacle: nearest
                .and_then(|c| tick.obstacles.get(c.obstacle).map(|o| o.spec.name.clone())),
            obstacles,
            criterion: self.criterion,
        };
        self.ch.clearance.log_with_time(&msg, nanos(tick.time));
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.close();
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn log(t: f64, level: Level, message: String) -> Log {
    Log {
        timestamp: Some(stamp(t)),
        level: level as i32,
        message,
        name: "trilimb".into(),
        file: String::new(),
        line: 0,
    }
}
