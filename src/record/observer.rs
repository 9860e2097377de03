//! The recorder as the runner's observer: the run's start (the scene, the robot
//! description, the criteria), every tick's channels, events and the verdict.

use super::*;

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
                sc.sim.articulation.name().to_string(),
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
        latch::log(
            &self.ch.robot_description,
            self.latch.as_mut().map(|l| &mut l.robot_description),
            &RobotDescription {
                data: model.urdf_text.clone(),
            },
            nanos(first.time),
        );
        if let Some(l) = &self.live {
            l.reserve(world.obstacles.iter().map(|o| o.name.as_str()));
        }
        self.scene = Some(SceneBuilder::new(&world.surfaces));
        self.shapes = Some(clearance::LinkShapes::new(model));
        self.criterion = sc.criteria.min_clearance;
        self.log_cpu = sc.planning.clock == crate::scenario::PlanningClock::Measured;
        self.state.cups = first.cups.iter().map(|c| c.mode).collect();
        self.state.present = first
            .obstacles
            .iter()
            .filter(|o| o.present)
            .map(|o| o.index)
            .collect();
        self.write_scene(model, first);
    }

    fn attach(&mut self, a: &crate::plan::Attachment) {
        if let Some(f) = &self.file {
            let r = f.writer.attach(&foxglove::McapAttachment {
                log_time: 0,
                create_time: 0,
                name: a.name.clone(),
                media_type: a.media_type.clone(),
                data: std::borrow::Cow::Borrowed(&a.data),
            });
            if let Err(e) = r {
                self.fail(e);
            }
        }
    }

    fn tick(&mut self, model: &RobotModel, tick: &Snapshot) {
        let t = tick.time;
        let (ns, ts) = (nanos(t), stamp(t));
        if let Some(l) = self.live.as_mut() {
            l.tick(model, tick);
        }
        self.serve_clients(t);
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
            latch::log(
                &self.ch.plan,
                self.latch.as_mut().map(|l| &mut l.plan),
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
        self.log_event(e.time, level, e.kind.to_string());
        if let EventKind::Sim(SimEvent::ObstacleSpawned { name }) = &e.kind {
            self.answer_spawn(name, e.time);
        }
    }

    fn finish(&mut self, verdict: &crate::verdict::Verdict, _metrics: &Metrics, time: f64) {
        let ns = nanos(time);
        // The verdict first, then what failed.
        let level = if verdict.status == Status::Pass {
            Level::Info
        } else {
            Level::Error
        };
        let label = verdict.status.label();
        self.log_event(time, level, format!("verdict: {label}"));
        for c in verdict.criteria.iter().filter(|c| !c.passed) {
            let message = format!(
                "criterion {} failed: {} (expected {})",
                c.name, c.measured, c.expected
            );
            self.log_event(time, Level::Error, message);
        }
        let msg = messages::Verdict::new(stamp(time), verdict);
        latch::log(
            &self.ch.verdict,
            self.latch.as_mut().map(|l| &mut l.verdict),
            &msg,
            ns,
        );
        latch::log(
            &self.ch.running,
            self.latch.as_mut().map(|l| &mut l.running),
            &msg,
            ns,
        );
        self.serve_clients(time);
        if let Some(l) = self.live.as_mut() {
            l.finished(time);
        }
        if let Err(e) = self.close() {
            self.fail(e);
        }
    }

    fn running_period(&self) -> Option<f64> {
        Some(SCENE_PERIOD)
    }

    fn running(&mut self, verdict: &crate::verdict::Verdict, time: f64) {
        let msg = messages::Verdict::running(stamp(time), verdict);
        let last = self.latch.as_mut().map(|l| &mut l.running);
        latch::log(&self.ch.running, last, &msg, nanos(time));
    }
}

/// An event as people read it on `/events`: the simulated time first, in seconds from
/// the run's start (the one time format of trilimb's output), then what happened.
pub fn event_text(time: f64, message: &str) -> String {
    format!("[{time:.3} s] {message}")
}

impl Recorder {
    fn log_event(&mut self, time: f64, level: Level, message: String) {
        let msg = log(time, level, event_text(time, &message));
        let ns = nanos(time);
        self.ch.events.log_with_time(&msg, ns);
        if let Some(l) = self.latch.as_mut() {
            l.event(&msg, ns);
        }
    }

    /// A live view's clients: the latched setup to each new subscription, and the answers
    /// to refused operator messages.
    fn serve_clients(&mut self, time: f64) {
        let Some(l) = &self.live else {
            return;
        };
        let subscriptions = l.take_subscriptions();
        let refused = l.take_refusals();
        if let Some(latch) = &self.latch {
            for (sink, channel) in subscriptions {
                latch.resend(&self.ch, sink, channel);
            }
        }
        for a in refused {
            self.answer(&a, None, time);
        }
    }

    /// An obstacle spawned at `time`: the answer to the drop that asked for it, if any, and
    /// its record on `/operator/obstacle`.
    fn answer_spawn(&mut self, name: &str, time: f64) {
        let Some(a) = self.live.as_ref().and_then(|l| l.spawned(name)) else {
            return;
        };
        self.answer(&a, Some(time), time);
    }

    fn answer(&mut self, a: &live::Answer, spawned: Option<f64>, time: f64) {
        let Some(op) = &self.ch.operator else {
            return;
        };
        let ns = nanos(time);
        let reply = OperatorReply {
            timestamp: stamp(time),
            request: a.request,
            topic: a.topic.clone(),
            outcome: a.outcome(),
            accepted: a.refusal.is_none(),
            name: a.name.clone(),
            spawn_time: spawned,
            reason: a
                .refusal
                .as_ref()
                .map(|r| r.reason.clone())
                .unwrap_or_default(),
        };
        latch::log(
            &op.status,
            self.latch.as_mut().map(|l| &mut l.status),
            &reply,
            ns,
        );
        if let (Some(_), Some(spec)) = (spawned, &a.spec) {
            op.obstacle.log_with_time(&operator::echo(spec), ns);
        }
    }
}
