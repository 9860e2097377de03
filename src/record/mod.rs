//! The MCAP sink (SPEC section 6): every run to one chunked, zstd-compressed MCAP file
//! with summary, statistics and indexes; JSON messages with `jsonschema` schemas, Foxglove's
//! well-known ones where one fits, our own generated from the Rust types (schemars), so a
//! schema cannot drift from what is written.

pub mod foxglove;
pub mod inspect;
pub mod messages;

use crate::model::{RobotModel, ShapeKind};
use crate::plan::Telemetry;
use crate::run::{Event, EventKind, RunObserver, Snapshot, WorldInfo};
use crate::scenario::{ObstacleSpec, Scenario};
use crate::sim::SimEvent;
use crate::verdict::{Metrics, Status, Verdict};
use crate::world::CupMode;
use foxglove::*;
use messages::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Chunk size (bytes, before compression): small enough that a killed run loses little.
pub const CHUNK_SIZE: u64 = 256 * 1024;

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

struct Channels {
    tf: u16,
    scene: u16,
    robot_description: u16,
    events: u16,
    joint_states: u16,
    cups: u16,
    clearance: u16,
    plan: u16,
    cup_path: u16,
    planner: u16,
    compliance: u16,
    objective: u16,
    verdict: u16,
}

/// Writes one run to an MCAP file.
pub struct Recorder {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    path: PathBuf,
    ch: Option<Channels>,
    sequence: u32,
    /// Command line, for the metadata record.
    command_line: String,
    cup_states: Vec<CupMode>,
    obstacles_shown: Vec<bool>,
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
    /// Creates the file (and its folder). Nothing is written before the input has been
    /// validated: call this only with a loaded scenario and model.
    pub fn create(path: &Path, command_line: String) -> Result<Recorder, RecordError> {
        let err = |m: String| RecordError {
            path: path.to_path_buf(),
            message: m,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        }
        let file = File::create(path).map_err(|e| err(e.to_string()))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_SIZE))
            .profile("")
            .library(format!("trilimb {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        Ok(Recorder {
            writer: Some(writer),
            path: path.to_path_buf(),
            ch: None,
            sequence: 0,
            command_line,
            cup_states: Vec::new(),
            obstacles_shown: Vec::new(),
            error: None,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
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

    fn setup(&mut self) -> Result<Channels, mcap::McapError> {
        let w = self.writer.as_mut().expect("open");
        let none = BTreeMap::new();
        let mut channel =
            |topic: &str, schema_name: &str, schema: &[u8]| -> Result<u16, mcap::McapError> {
                let s = w.add_schema(schema_name, "jsonschema", schema)?;
                w.add_channel(s, topic, "json", &none)
            };
        Ok(Channels {
            tf: channel(
                topic::TF,
                "foxglove.FrameTransforms",
                FRAME_TRANSFORMS_SCHEMA.as_bytes(),
            )?,
            scene: channel(
                topic::SCENE,
                "foxglove.SceneUpdate",
                SCENE_UPDATE_SCHEMA.as_bytes(),
            )?,
            robot_description: channel(
                topic::ROBOT_DESCRIPTION,
                "std_msgs/String",
                &schema_of::<StringMessage>(),
            )?,
            events: channel(topic::EVENTS, "foxglove.Log", LOG_SCHEMA.as_bytes())?,
            joint_states: channel(
                topic::JOINT_STATES,
                "trilimb.JointStates",
                &schema_of::<JointStates>(),
            )?,
            cups: channel(topic::CUPS, "trilimb.Cups", &schema_of::<Cups>())?,
            clearance: channel(
                topic::CLEARANCE,
                "trilimb.Clearance",
                &schema_of::<Clearance>(),
            )?,
            plan: channel(
                topic::PLAN,
                "foxglove.PosesInFrame",
                POSES_IN_FRAME_SCHEMA.as_bytes(),
            )?,
            cup_path: channel(
                topic::CUP_PATH,
                "foxglove.PosesInFrame",
                POSES_IN_FRAME_SCHEMA.as_bytes(),
            )?,
            planner: channel(
                topic::PLANNER,
                "trilimb.PlannerProgress",
                &schema_of::<crate::plan::GenerationStat>(),
            )?,
            compliance: channel(
                topic::COMPLIANCE,
                "trilimb.Compliance",
                &schema_of::<ComplianceMessage>(),
            )?,
            objective: channel(
                topic::OBJECTIVE,
                "trilimb.Objective",
                &schema_of::<ObjectiveMessage>(),
            )?,
            verdict: channel(
                topic::VERDICT,
                "trilimb.Verdict",
                &schema_of::<VerdictMessage>(),
            )?,
        })
    }

    fn write<T: Serialize>(&mut self, channel: u16, time: f64, msg: &T) {
        let Some(w) = self.writer.as_mut() else {
            return;
        };
        let data = match serde_json::to_vec(msg) {
            Ok(d) => d,
            Err(e) => return self.fail(e),
        };
        let ns = Time::nanos(time);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        if let Err(e) = w.write_to_known_channel(&header, &data) {
            self.fail(e);
        }
    }

    fn channels(&self) -> Option<&Channels> {
        self.ch.as_ref()
    }

    /// Finishes the file (summary, indexes); also done on drop.
    pub fn close(&mut self) -> Result<(), RecordError> {
        if let Some(mut w) = self.writer.take() {
            if let Err(e) = w.finish() {
                self.fail(e);
            }
            match w.into_inner().into_inner() {
                Ok(f) => {
                    if let Err(e) = f.sync_all() {
                        self.fail(e);
                    }
                }
                Err(e) => self.fail(e.error()),
            }
        }
        match &self.error {
            Some(m) => Err(RecordError {
                path: self.path.clone(),
                message: m.clone(),
            }),
            None => Ok(()),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.close();
    }
}

fn schema_of<T: schemars::JsonSchema>() -> Vec<u8> {
    serde_json::to_vec(&schemars::schema_for!(T)).expect("a schema serialises")
}

/// Colours of the scene.
mod colour {
    use super::Color;
    use crate::world::CupMode;
    pub const FLOOR: Color = Color {
        r: 0.55,
        g: 0.57,
        b: 0.6,
        a: 1.0,
    };
    pub const WALL: Color = Color {
        r: 0.45,
        g: 0.47,
        b: 0.52,
        a: 0.6,
    };
    pub const ROBOT: Color = Color {
        r: 0.85,
        g: 0.55,
        b: 0.15,
        a: 1.0,
    };
    pub const BODY: Color = Color {
        r: 0.25,
        g: 0.35,
        b: 0.55,
        a: 1.0,
    };
    pub const OBSTACLE: Color = Color {
        r: 0.8,
        g: 0.1,
        b: 0.6,
        a: 0.8,
    };
    pub fn cup(state: CupMode) -> Color {
        match state {
            CupMode::Attached => Color {
                r: 0.1,
                g: 0.75,
                b: 0.2,
                a: 1.0,
            },
            CupMode::Armed | CupMode::Attaching => Color {
                r: 0.95,
                g: 0.8,
                b: 0.1,
                a: 1.0,
            },
            CupMode::Lost => Color {
                r: 0.9,
                g: 0.1,
                b: 0.1,
                a: 1.0,
            },
            _ => Color {
                r: 0.6,
                g: 0.6,
                b: 0.6,
                a: 1.0,
            },
        }
    }
}

fn v3(x: f64, y: f64, z: f64) -> foxglove::Vector3 {
    foxglove::Vector3 { x, y, z }
}

/// Adds the primitives of a model shape (in its link frame) to an entity.
fn add_shape(e: &mut SceneEntity, kind: &ShapeKind, origin: &Isometry3<f64>, color: Color) {
    match kind {
        ShapeKind::Box { half } => e.cubes.push(CubePrimitive {
            pose: origin.into(),
            size: v3(2.0 * half.x, 2.0 * half.y, 2.0 * half.z),
            color,
        }),
        ShapeKind::Sphere { radius } => e.spheres.push(CubePrimitive {
            pose: origin.into(),
            size: v3(2.0 * radius, 2.0 * radius, 2.0 * radius),
            color,
        }),
        ShapeKind::Cylinder { radius, length } => e.cylinders.push(CylinderPrimitive {
            pose: origin.into(),
            size: v3(2.0 * radius, 2.0 * radius, *length),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color,
        }),
        ShapeKind::Capsule { radius, length } => {
            e.cylinders.push(CylinderPrimitive {
                pose: origin.into(),
                size: v3(2.0 * radius, 2.0 * radius, *length),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color,
            });
            for s in [-0.5, 0.5] {
                let end = origin * Isometry3::translation(0.0, 0.0, s * length);
                e.spheres.push(CubePrimitive {
                    pose: (&end).into(),
                    size: v3(2.0 * radius, 2.0 * radius, 2.0 * radius),
                    color,
                });
            }
        }
    }
}

fn link_entity(model: &RobotModel, link: usize, t: Time, color: Color) -> SceneEntity {
    let l = &model.links[link];
    let mut e = SceneEntity::new(t, &l.name, &format!("link/{}", l.name), true);
    for s in &l.collision {
        add_shape(&mut e, &s.kind, &s.origin, color);
    }
    e
}

fn obstacle_entity(s: &ObstacleSpec, pose: &Isometry3<f64>, t: f64) -> SceneEntity {
    let mut e = SceneEntity::new(
        Time::from_secs(t),
        "world",
        &format!("obstacle/{}", s.name),
        false,
    );
    let kind = s.kind();
    add_shape(&mut e, &kind, pose, colour::OBSTACLE);
    e
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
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
        match self.setup() {
            Ok(c) => self.ch = Some(c),
            Err(e) => return self.fail(e),
        }
        let meta = mcap::records::Metadata {
            name: "trilimb".into(),
            metadata: BTreeMap::from([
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
            ]),
        };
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
        if let Some(w) = self.writer.as_mut() {
            let mut r = w.write_metadata(&meta);
            for (name, media, data) in attachments {
                if r.is_ok() {
                    r = w.attach(&mcap::Attachment {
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
        let Some(ch) = self.channels().map(|c| (c.robot_description, c.scene)) else {
            return;
        };
        self.write(
            ch.0,
            0.0,
            &StringMessage {
                data: model.urdf_text.clone(),
            },
        );
        // The static scene: floor, wall, every robot link's collision shapes.
        let t0 = Time::from_secs(0.0);
        let mut entities = Vec::new();
        for s in &world.surfaces {
            let mut e = SceneEntity::new(t0, "world", &format!("surface/{}", s.name), false);
            let (pose, size, col) = if s.name == "floor" {
                (
                    Isometry3::translation(0.0, 0.0, -0.005),
                    v3(2.0 * s.half_extent[0], 2.0 * s.half_extent[1], 0.01),
                    colour::FLOOR,
                )
            } else {
                (
                    Isometry3::from_parts(
                        Translation3::from(s.center - s.normal * 0.005),
                        UnitQuaternion::identity(),
                    ),
                    v3(0.01, 2.0 * s.half_extent[0], 2.0 * s.half_extent[1]),
                    colour::WALL,
                )
            };
            e.cubes.push(CubePrimitive {
                pose: (&pose).into(),
                size,
                color: col,
            });
            entities.push(e);
        }
        self.cup_states = first.cups.iter().map(|c| c.mode).collect();
        for li in 0..model.links.len() {
            if model.links[li].collision.is_empty() {
                continue;
            }
            let color = match model.limbs.iter().position(|l| l.cup_link == li) {
                Some(limb) => colour::cup(self.cup_states[limb]),
                None if li == model.root => colour::BODY,
                None => colour::ROBOT,
            };
            entities.push(link_entity(model, li, t0, color));
        }
        self.write(
            ch.1,
            0.0,
            &SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
        );
        self.obstacles_shown = vec![false; world.obstacles.len()];
    }

    fn tick(&mut self, model: &RobotModel, tick: &Snapshot) {
        let Some(ch) = self
            .channels()
            .map(|c| (c.tf, c.joint_states, c.cups, c.clearance, c.scene, c.plan))
        else {
            return;
        };
        let t = tick.time;
        let ts = Time::from_secs(t);
        let poses = tick.link_poses;
        let ok = poses.iter().all(|p| {
            finite(p.translation.vector.as_slice()) && finite(p.rotation.coords.as_slice())
        });
        if ok {
            let mut transforms = Vec::with_capacity(model.joints.len() + 1);
            transforms.push(FrameTransform::new(
                ts,
                "world",
                &model.links[model.root].name,
                &poses[model.root],
            ));
            for j in &model.joints {
                let rel = poses[j.parent].inverse() * poses[j.child];
                transforms.push(FrameTransform::new(
                    ts,
                    &model.links[j.parent].name,
                    &model.links[j.child].name,
                    &rel,
                ));
            }
            self.write(ch.0, t, &FrameTransforms { transforms });
        }
        let readings = tick.joints;
        let js = JointStates {
            timestamp: ts,
            name: model.joints.iter().map(|j| j.name.clone()).collect(),
            position: readings.iter().map(|r| q7(r.q)).collect(),
            velocity: readings.iter().map(|r| q7(r.qd)).collect(),
            target: tick.setpoints.iter().map(|s| q7(*s)).collect(),
            torque: readings.iter().map(|r| q7(r.torque)).collect(),
        };
        if finite(&js.position) && finite(&js.velocity) && finite(&js.torque) {
            self.write(ch.1, t, &js);
        }
        let p = model.cup;
        let cups = Cups {
            timestamp: ts,
            cups: tick
                .cups
                .iter()
                .map(|c| CupMessage {
                    limb: c.limb.clone(),
                    state: c.mode.name().to_string(),
                    surface: c.surface.clone(),
                    pull: q7(c.load.pull),
                    press: q7(c.load.press),
                    shear: q7(c.load.shear),
                    peel: q7(c.load.peel),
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
            self.write(ch.2, t, &cups);
        }
        let clearance = match tick.clearance {
            Some(c) => Clearance {
                timestamp: ts,
                min_distance: Some(q7(c.distance)),
                link: Some(model.links[c.link].name.clone()),
                obstacle: tick.obstacles.get(c.obstacle).map(|o| o.spec.name.clone()),
            },
            None => Clearance {
                timestamp: ts,
                min_distance: None,
                link: None,
                obstacle: None,
            },
        };
        if clearance.min_distance.is_none_or(f64::is_finite) {
            self.write(ch.3, t, &clearance);
        }
        // Scene changes: cup colours, obstacles appearing, moving and vanishing.
        let mut update = SceneUpdate {
            deletions: Vec::new(),
            entities: Vec::new(),
        };
        for (li, c) in tick.cups.iter().enumerate() {
            let state = c.mode;
            if self.cup_states.get(li) != Some(&state) {
                self.cup_states[li] = state;
                update.entities.push(link_entity(
                    model,
                    model.limbs[li].cup_link,
                    ts,
                    colour::cup(state),
                ));
            }
        }
        for o in tick.obstacles {
            let oi = o.index;
            if self.obstacles_shown.len() <= oi {
                self.obstacles_shown.resize(oi + 1, false);
            }
            let spec = &o.spec;
            let present = o.present;
            let moving = !spec.path.is_empty() || spec.mass.is_some();
            if present && (!self.obstacles_shown[oi] || moving) {
                update.entities.push(obstacle_entity(spec, &o.pose, t));
            } else if !present && self.obstacles_shown[oi] {
                update.deletions.push(SceneEntityDeletion {
                    timestamp: ts,
                    kind: 0,
                    id: format!("obstacle/{}", spec.name),
                });
            }
            self.obstacles_shown[oi] = present;
        }
        if !update.entities.is_empty() || !update.deletions.is_empty() {
            self.write(ch.4, t, &update);
        }
        if let Some(pb) = &tick.output.planned_base {
            self.write(
                ch.5,
                t,
                &PosesInFrame {
                    timestamp: ts,
                    frame_id: "world".into(),
                    poses: vec![pb.into()],
                },
            );
        }
        let Some((cup_path_ch, planner_ch, comp_ch, obj_ch)) = self
            .channels()
            .map(|c| (c.cup_path, c.planner, c.compliance, c.objective))
        else {
            return;
        };
        for item in &tick.output.report.telemetry {
            match item {
                Telemetry::CupPath(path) => {
                    let poses = path
                        .iter()
                        .map(|p| {
                            (&Isometry3::from_parts(
                                Translation3::from(*p),
                                UnitQuaternion::identity(),
                            ))
                                .into()
                        })
                        .collect();
                    self.write(
                        cup_path_ch,
                        t,
                        &PosesInFrame {
                            timestamp: ts,
                            frame_id: "world".into(),
                            poses,
                        },
                    );
                }
                Telemetry::Generation(g) => self.write(planner_ch, t, g),
                Telemetry::Compliance(c) => {
                    let r = |x: f64| (x * 1e9).round() / 1e9;
                    self.write(
                        comp_ch,
                        t,
                        &ComplianceMessage {
                            timestamp: ts,
                            torque: c.torque.map(r),
                            force: c.force.map(r),
                            fired: c
                                .fired
                                .iter()
                                .map(|(rule, strength)| FiredRule {
                                    rule: rule.clone(),
                                    strength: r(*strength),
                                })
                                .collect(),
                            dtheta: c.dtheta.map(r),
                            dq: c.dq.map(r),
                        },
                    );
                }
                Telemetry::Objective(o) => {
                    let q = o.base.rotation.quaternion();
                    let v = o.base.translation.vector;
                    self.write(
                        obj_ch,
                        t,
                        &ObjectiveMessage {
                            timestamp: ts,
                            base_position: [v.x, v.y, v.z],
                            base_orientation: [q.i, q.j, q.k, q.w],
                            name: model.joints.iter().map(|j| j.name.clone()).collect(),
                            position: o.q.clone(),
                            fitness: o.fitness,
                            collision: o.collision,
                            distance: o.distance,
                            tilt_deg: o.tilt.to_degrees(),
                            balance: o.balance,
                        },
                    );
                }
            }
        }
    }

    fn event(&mut self, e: &Event) {
        let Some(ch) = self.channels().map(|c| c.events) else {
            return;
        };
        let level = match &e.kind {
            EventKind::Sim(SimEvent::CupLost { .. } | SimEvent::WormStalled { .. }) => {
                level::WARNING
            }
            EventKind::Sim(SimEvent::PhysicsDiverged { .. }) => level::ERROR,
            _ => level::INFO,
        };
        self.write(
            ch,
            e.time,
            &Log::new(Time::from_secs(e.time), level, e.kind.to_string()),
        );
    }

    fn finish(&mut self, verdict: &Verdict, _metrics: &Metrics, time: f64) {
        let Some(ch) = self.channels().map(|c| (c.events, c.verdict)) else {
            return;
        };
        let ts = Time::from_secs(time);
        for c in verdict.criteria.iter().filter(|c| !c.passed) {
            let message = format!(
                "criterion {} failed: {} (expected {})",
                c.name, c.measured, c.expected
            );
            self.write(ch.0, time, &Log::new(ts, level::ERROR, message));
        }
        let label = verdict.status.label();
        let level = if verdict.status == Status::Pass {
            level::INFO
        } else {
            level::ERROR
        };
        self.write(
            ch.0,
            time,
            &Log::new(ts, level, format!("verdict: {label}")),
        );
        self.write(ch.1, time, &VerdictMessage::new(ts, verdict));
        if let Err(e) = self.close() {
            self.fail(e);
        }
    }
}
