//! The recorder (SPEC section 6), written through the official Foxglove SDK: every run gets
//! its own `foxglove::Context` with its channels, an MCAP writer (chunked, zstd, summary and
//! indexes) and, with `run --live`, a WebSocket server on the same context, so the file and
//! the live view carry the same channels. Every channel is protobuf: Foxglove's well-known
//! types where one fits, ours derived with `#[derive(Encode)]` (see [`messages`]). Times are
//! simulated time; log time = publish time = the message's timestamp.

pub mod clearance;
pub mod decode;
pub mod inspect;
pub mod live;
pub mod messages;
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
    pub const COMPLIANCE: &str = "/compliance";
    pub const OBJECTIVE: &str = "/plan/objective";
    pub const VERDICT: &str = "/verdict";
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
    compliance: Channel<Compliance>,
    objective: Channel<Objective>,
    verdict: Channel<messages::Verdict>,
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
            compliance: ctx.channel_builder(topic::COMPLIANCE).build(),
            objective: ctx.channel_builder(topic::OBJECTIVE).build(),
            verdict: ctx.channel_builder(topic::VERDICT).build(),
        }
    }
}

/// The MCAP file of a run.
struct LogFile {
    writer: McapWriterHandle<BufWriter<File>>,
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
    live: Option<live::Live>,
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
        let file = File::create(path).map_err(|e| err(e.to_string()))?;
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
        r.file = Some(LogFile { writer });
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
            live: None,
            error: None,
        }
    }

    /// Serves the run live over the Foxglove WebSocket protocol (see [`live`]). Returns the
    /// port it listens on.
    pub fn serve_live(&mut self, opts: &live::LiveOptions) -> Result<u16, String> {
        let l = live::Live::start(&self.ctx, opts)?;
        let port = l.port();
        self.live = Some(l);
        Ok(port)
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
        if let Some(f) = self.file.take() {
            match f.writer.close() {
                Ok(w) => match w.into_inner() {
                    Ok(file) => {
                        if let Err(e) = file.sync_all() {
                            self.fail(e);
                        }
                    }
                    Err(e) => self.fail(e.error()),
                },
                Err(e) => self.fail(e),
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
            if self.ch.scene.has_sinks() {
                let msg = b.build(model, tick.time, &self.state, tick.obstacles);
                self.ch.scene.log_with_time(&msg, nanos(tick.time));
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
                    self.ch.cup_path.log_with_time(&msg, ns);
                }
                Telemetry::Generation(g) => self.ch.planner.log_with_time(
                    &PlannerProgress {
                        timestamp: ts,
                        phase: g.phase as u64,
                        generation: g.generation as u64,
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
                Telemetry::Objective(o) => {
                    let r = o.base.rotation.quaternion();
                    let v = o.base.translation.vector;
                    self.ch.objective.log_with_time(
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

impl RunObserver for Recorder {
    fn start(
        &mut self,
        model: &RobotModel,
        sc: &Scenario,
        world: &WorldInfo,
        first: &Snapshot,
        seed: u64,
    ) {
        let meta = BTreeMap::from([
            ("scenario".to_string(), sc.name.clone()),
            ("scenario_file".to_string(), sc.path.display().to_string()),
            ("seed".to_string(), seed.to_string()),
            (
                "trilimb_version".to_string(),
                env!("CARGO_PKG_VERSION").to_string(),
            ),
            ("command_line".to_string(), self.command_line.clone()),
            (
                "articulation".to_string(),
                format!("{:?}", sc.sim.articulation).to_lowercase(),
            ),
        ]);
        let file_name = |p: &Path| {
            p.file_name()
                .map(|f| f.to_string_lossy().to_string())
                .unwrap_or_default()
        };
        let attachments = [
            (file_name(&sc.path), "application/toml", sc.text.as_bytes()),
            (
                file_name(&model.urdf_path),
                "application/xml",
                model.urdf_text.as_bytes(),
            ),
            (
                file_name(&model.sidecar_path),
                "application/toml",
                model.sidecar_text.as_bytes(),
            ),
        ];
        if let Some(f) = &self.file {
            let mut r = f.writer.write_metadata("trilimb", meta);
            for (name, media, data) in attachments {
                if r.is_ok() {
                    r = f.writer.attach(&foxglove::McapAttachment {
                        log_time: 0,
                        create_time: 0,
                        name,
                        media_type: media.into(),
                        data: std::borrow::Cow::Borrowed(data),
                    });
                }
            }
            if let Err(e) = r {
                self.fail(e);
            }
        }
        self.ch.robot_description.log_with_time(
            &RobotDescription {
                data: model.urdf_text.clone(),
            },
            nanos(first.time),
        );
        self.scene = Some(SceneBuilder::new(&world.surfaces));
        self.shapes = Some(clearance::LinkShapes::new(model));
        self.criterion = sc.criteria.min_clearance;
        self.state.cups = first.cups.iter().map(|c| c.mode).collect();
        self.state.present = first
            .obstacles
            .iter()
            .filter(|o| o.present)
            .map(|o| o.index)
            .collect();
        self.write_scene(model, first);
    }

    fn tick(&mut self, model: &RobotModel, tick: &Snapshot) {
        let t = tick.time;
        let (ns, ts) = (nanos(t), stamp(t));
        if let Some(l) = self.live.as_mut() {
            l.tick(model, tick);
        }
        if self.ch.tf.has_sinks() {
            if let Some(tf) = self.transforms(model, tick) {
                self.ch.tf.log_with_time(&tf, ns);
            }
        }
        if self.ch.joint_states.has_sinks() {
            let r = tick.joints;
            let js = JointStates {
                timestamp: ts,
                name: model.joints.iter().map(|j| j.name.clone()).collect(),
                position: r.iter().map(|r| q(r.q)).collect(),
                velocity: r.iter().map(|r| q(r.qd)).collect(),
                target: tick.setpoints.iter().map(|s| q(*s)).collect(),
                torque: r.iter().map(|r| q(r.torque)).collect(),
            };
            if finite(&js.position) && finite(&js.velocity) && finite(&js.torque) {
                self.ch.joint_states.log_with_time(&js, ns);
            }
        }
        if self.ch.cups.has_sinks() {
            let p = model.cup;
            let cups = Cups {
                timestamp: ts,
                cups: tick
                    .cups
                    .iter()
                    .map(|c| Cup {
                        limb: c.limb.clone(),
                        state: c.mode.into(),
                        surface: c.surface.clone().unwrap_or_default(),
                        pull: q(c.load.pull),
                        press: q(c.load.press),
                        shear: q(c.load.shear),
                        peel: q(c.load.peel),
                        pull_limit: p.pull_off,
                        shear_limit: p.shear,
                        peel_limit: p.peel,
                    })
                    .collect(),
            };
            if cups
                .cups
                .iter()
                .all(|c| finite(&[c.pull, c.press, c.shear, c.peel]))
            {
                self.ch.cups.log_with_time(&cups, ns);
            }
        }
        self.log_clearance(model, tick);
        if let Some(pb) = &tick.output.planned_base {
            self.ch.plan.log_with_time(
                &PosesInFrame {
                    timestamp: Some(ts),
                    frame_id: "world".into(),
                    poses: vec![scene::pose(pb)],
                },
                ns,
            );
        }
        self.log_telemetry(model, tick);
        // The whole scene, whenever it changed and every SCENE_PERIOD.
        let cups: Vec<_> = tick.cups.iter().map(|c| c.mode).collect();
        let present: Vec<usize> = tick
            .obstacles
            .iter()
            .filter(|o| o.present)
            .map(|o| o.index)
            .collect();
        let changed = cups != self.state.cups
            || present != self.state.present
            || tick
                .output
                .report
                .telemetry
                .iter()
                .any(|x| matches!(x, Telemetry::CupPath(_)));
        self.state.cups = cups;
        self.state.present = present;
        if changed || t - self.last_scene >= SCENE_PERIOD - 1e-9 {
            self.write_scene(model, tick);
        }
    }

    fn event(&mut self, e: &Event) {
        let level = match &e.kind {
            EventKind::Sim(SimEvent::CupLost { .. } | SimEvent::WormStalled { .. }) => {
                Level::Warning
            }
            EventKind::Sim(SimEvent::PhysicsDiverged { .. }) => Level::Error,
            _ => Level::Info,
        };
        self.ch
            .events
            .log_with_time(&log(e.time, level, e.kind.to_string()), nanos(e.time));
    }

    fn finish(&mut self, verdict: &crate::verdict::Verdict, _metrics: &Metrics, time: f64) {
        let ns = nanos(time);
        for c in verdict.criteria.iter().filter(|c| !c.passed) {
            let message = format!(
                "criterion {} failed: {} (expected {})",
                c.name, c.measured, c.expected
            );
            self.ch
                .events
                .log_with_time(&log(time, Level::Error, message), ns);
        }
        let level = if verdict.status == Status::Pass {
            Level::Info
        } else {
            Level::Error
        };
        let label = verdict.status.label();
        self.ch
            .events
            .log_with_time(&log(time, level, format!("verdict: {label}")), ns);
        self.ch
            .verdict
            .log_with_time(&messages::Verdict::new(stamp(time), verdict), ns);
        if let Some(l) = self.live.as_mut() {
            l.finished(time);
        }
        if let Err(e) = self.close() {
            self.fail(e);
        }
    }
}
