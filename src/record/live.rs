//! `trilimb run --live`: the run served over the Foxglove WebSocket protocol (the SDK's
//! server, on the recorder's context: the same channels as the file), paced to real time or
//! a factor of it, with simulated time broadcast so clients show seconds. A client that
//! subscribes late gets the run's setup again (see `record::latch`); with
//! `--wait-for-client` the run starts only once a client has subscribed. Operators drop
//! obstacles and get answers (see [`super::operator`]). The listener runs on the server's
//! own runtime and only hands data to the run's thread: the obstacles to the run's
//! [`OperatorInbox`], the answers and subscriptions to [`Shared`].

use super::messages::OperatorOutcome;
use super::operator::{self, Names, Refusal, CLICKED_POINT_TOPIC, OPERATOR_TOPIC};
use crate::model::RobotModel;
use crate::run::{OperatorInbox, Snapshot};
use foxglove::websocket::{Capability, ChannelView, Client, ClientChannel, ServerListener};
use foxglove::{ChannelId, Context, SinkId, WebSocketServerHandle};
use nalgebra::Isometry3;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

pub use super::operator::CLICKED_BALL_RADIUS;

/// The longest the run sleeps at once while pacing or waiting for a client: it looks at
/// the stop flag and the wall-clock limit this often.
pub const SLEEP_SLICE: Duration = Duration::from_millis(20);
/// s: how long `--wait-for-client` waits when it is given no number.
pub const DEFAULT_CLIENT_WAIT: f64 = 60.0;

/// How to serve a run live.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Host to bind (e.g. 127.0.0.1).
    pub host: String,
    /// Port (0: any free port).
    pub port: u16,
    /// Simulated seconds per wall-clock second (1: real time; 0: as fast as it runs).
    pub rate: f64,
}

impl LiveOptions {
    /// From `HOST:PORT` (default 127.0.0.1:8765) and a rate.
    pub fn parse(addr: &str, rate: f64) -> Result<LiveOptions, String> {
        let (host, port) = addr
            .rsplit_once(':')
            .ok_or_else(|| format!("--live {addr}: expected HOST:PORT"))?;
        let port = port
            .parse()
            .map_err(|_| format!("--live {addr}: the port is not a number 0..65535"))?;
        if host.is_empty() {
            return Err(format!("--live {addr}: no host"));
        }
        if !(rate.is_finite() && rate >= 0.0) {
            return Err(format!(
                "--rate {rate}: expected a factor >= 0 (0: unpaced)"
            ));
        }
        Ok(LiveOptions {
            host: host.trim_matches(['[', ']']).to_string(),
            port,
            rate,
        })
    }
}

/// `run --live ADDR --rate R`: serves the run through `recorder` (made without a file when
/// the run is not recorded), prints where, and returns the operator's inbox.
pub fn serve(rec: &mut super::Recorder, addr: &str, rate: f64) -> Result<OperatorInbox, String> {
    let opts = LiveOptions::parse(addr, rate)?;
    let port = rec.serve_live(&opts)?;
    say!(
        "live: ws://{}:{port} (Foxglove WebSocket; drop an obstacle by publishing JSON such as {} on {OPERATOR_TOPIC}, answers on {}), {}",
        opts.host,
        r#"{"shape": "sphere", "radius": 0.03, "xyz": [0.25, 0.2, 0.2]}"#,
        operator::STATUS_TOPIC,
        if opts.rate > 0.0 {
            format!("paced at {}x real time", opts.rate)
        } else {
            "unpaced".into()
        }
    );
    rec.operator_inbox()
        .ok_or_else(|| "live view not started".into())
}

/// An operator message's answer, waiting for the run's thread to log it.
#[derive(Debug, Clone)]
pub struct Answer {
    pub request: u64,
    pub topic: String,
    pub name: String,
    /// None: accepted, waiting for its spawn.
    pub refusal: Option<Refusal>,
    /// The obstacle an accepted drop asked for.
    pub spec: Option<crate::scenario::ObstacleSpec>,
}

/// What the server's listener and the run's thread share.
#[derive(Default)]
pub struct Shared {
    /// World poses of `world` and every link at the last tick (to place a drop).
    frames: Vec<(String, Isometry3<f64>)>,
    names: Names,
    /// Drops accepted so far (for default names).
    drops: usize,
    /// Operator messages received so far.
    requests: u64,
    /// Refusals not yet logged.
    refused: Vec<Answer>,
    /// Accepted drops waiting for their spawn.
    accepted: Vec<Answer>,
    /// (client's sink, channel) subscriptions not yet answered with the latched setup.
    subscriptions: Vec<(SinkId, ChannelId)>,
}

/// A running live view.
pub struct Live {
    server: WebSocketServerHandle,
    rate: f64,
    /// Wall clock and simulated time (s) of the first tick.
    origin: Option<(Instant, f64)>,
    shared: Arc<Mutex<Shared>>,
    subscribed: Arc<AtomicBool>,
    inbox: OperatorInbox,
    /// Pacing stops sleeping at once when this is set (a signal) or past the deadline.
    stop: Option<Arc<AtomicBool>>,
    deadline: Option<Instant>,
}

fn lock(m: &Mutex<Shared>) -> std::sync::MutexGuard<'_, Shared> {
    // A panic elsewhere cannot leave `Shared` half-changed in a way that matters here.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Live {
    /// Starts the server on `ctx`.
    pub fn start(ctx: &Arc<Context>, opts: &LiveOptions) -> Result<Live, String> {
        let inbox: OperatorInbox = Arc::default();
        let shared: Arc<Mutex<Shared>> = Arc::default();
        let subscribed: Arc<AtomicBool> = Arc::default();
        let listener = Arc::new(Operator {
            inbox: inbox.clone(),
            shared: shared.clone(),
            subscribed: subscribed.clone(),
        });
        let server = ctx
            .websocket_server()
            .name("trilimb")
            .bind(opts.host.clone(), opts.port)
            .capabilities([Capability::Time, Capability::ClientPublish])
            .supported_encodings(["json"])
            .listener(listener)
            .start_blocking()
            .map_err(|e| format!("--live {}:{}: {e}", opts.host, opts.port))?;
        Ok(Live {
            server,
            rate: opts.rate,
            origin: None,
            shared,
            subscribed,
            inbox,
            stop: None,
            deadline: None,
        })
    }

    pub fn port(&self) -> u16 {
        self.server.port()
    }

    pub fn inbox(&self) -> OperatorInbox {
        self.inbox.clone()
    }

    /// Pacing honours `stop` and the wall-clock `deadline` (a run's `--max-wall`).
    pub fn limits(&mut self, stop: Option<Arc<AtomicBool>>, deadline: Option<Instant>) {
        self.stop = stop;
        self.deadline = deadline;
    }

    /// Whether a client has subscribed to a channel.
    pub fn subscribed(&self) -> bool {
        self.subscribed.load(Ordering::Relaxed)
    }

    fn must_stop(&self) -> bool {
        self.stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
            || self.deadline.is_some_and(|d| Instant::now() >= d)
    }

    /// Waits until a client has subscribed, `timeout` s have passed, or the run must stop;
    /// true if a client subscribed.
    pub fn wait_for_client(&self, timeout: f64) -> bool {
        let until = Duration::try_from_secs_f64(timeout.max(0.0))
            .ok()
            .and_then(|d| Instant::now().checked_add(d));
        while !self.subscribed() && !self.must_stop() {
            let now = Instant::now();
            if until.is_some_and(|u| now >= u) {
                break;
            }
            std::thread::sleep(SLEEP_SLICE);
        }
        self.subscribed()
    }

    /// The scenario's obstacle names: drops may not reuse them.
    pub fn reserve<'a>(&self, names: impl IntoIterator<Item = &'a str>) {
        lock(&self.shared).names.reserve(names);
    }

    /// Paces the run, broadcasts its time and keeps the frames drops are placed in.
    pub fn tick(&mut self, model: &RobotModel, tick: &Snapshot) {
        let t = tick.time;
        let (wall0, t0) = *self.origin.get_or_insert((Instant::now(), t));
        if self.rate > 0.0 {
            // None: further than the clock can count (a tiny rate): sleep until stopped.
            let due = Duration::try_from_secs_f64(((t - t0) / self.rate).max(0.0))
                .ok()
                .and_then(|d| wall0.checked_add(d));
            while !self.must_stop() {
                let now = Instant::now();
                let left = match due {
                    Some(d) if d <= now => break,
                    Some(d) => d - now,
                    None => SLEEP_SLICE,
                };
                std::thread::sleep(left.min(SLEEP_SLICE));
            }
        }
        self.server.broadcast_time(super::messages::nanos(t));
        let mut s = lock(&self.shared);
        s.frames.clear();
        s.frames.push(("world".into(), Isometry3::identity()));
        for (l, p) in model.links.iter().zip(tick.link_poses) {
            s.frames.push((l.name.clone(), *p));
        }
    }

    /// Subscriptions made since the last call.
    pub fn take_subscriptions(&self) -> Vec<(SinkId, ChannelId)> {
        std::mem::take(&mut lock(&self.shared).subscriptions)
    }

    /// Refusals not yet logged.
    pub fn take_refusals(&self) -> Vec<Answer> {
        std::mem::take(&mut lock(&self.shared).refused)
    }

    /// The accepted drop an obstacle that just spawned answers, if it is one.
    pub fn spawned(&self, name: &str) -> Option<Answer> {
        let mut s = lock(&self.shared);
        let i = s.accepted.iter().position(|a| a.name == name)?;
        Some(s.accepted.remove(i))
    }

    /// The run is over: clients get a moment to receive the verdict.
    pub fn finished(&mut self, time: f64) {
        self.server.broadcast_time(super::messages::nanos(time));
        std::thread::sleep(Duration::from_millis(300));
    }

    pub fn stop(self) {
        self.server.stop().wait_blocking();
    }
}

/// The server's listener: turns client publishes into obstacles in the inbox and answers,
/// and notes subscriptions.
struct Operator {
    inbox: OperatorInbox,
    shared: Arc<Mutex<Shared>>,
    subscribed: Arc<AtomicBool>,
}

impl ServerListener for Operator {
    fn on_message_data(&self, _client: Client, channel: &ClientChannel, payload: &[u8]) {
        let topic = channel.topic.as_str();
        if topic != OPERATOR_TOPIC && topic != CLICKED_POINT_TOPIC {
            return; // not for the operator (e.g. a client's own /initialpose)
        }
        let mut s = lock(&self.shared);
        s.requests += 1;
        let request = s.requests;
        let mut answer = Answer {
            request,
            topic: topic.to_string(),
            name: String::new(),
            refusal: None,
            spec: None,
        };
        let n = s.drops + 1;
        let parsed = match operator::parse_drop(topic, payload, &s.frames, n) {
            Ok(Some(spec)) => {
                answer.name = spec.name.clone();
                s.names.take(&spec.name).map(|()| Some(spec))
            }
            other => other,
        };
        match parsed {
            Ok(None) => {}
            Ok(Some(spec)) => {
                s.drops = n;
                answer.spec = Some(spec.clone());
                s.accepted.push(answer);
                if let Ok(mut v) = self.inbox.lock() {
                    v.push(spec);
                }
            }
            Err(r) => {
                say!(
                    "live: refused operator message {request} on {topic}: {}",
                    r.reason
                );
                answer.refusal = Some(r);
                s.refused.push(answer);
            }
        }
    }

    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        if let Some(sink) = client.sink_id() {
            lock(&self.shared).subscriptions.push((sink, channel.id()));
        }
        self.subscribed.store(true, Ordering::Relaxed);
    }
}

impl Answer {
    /// The outcome of an answer whose obstacle spawned (`Accepted`) or was refused.
    pub fn outcome(&self) -> OperatorOutcome {
        self.refusal
            .as_ref()
            .map_or(OperatorOutcome::Accepted, |r| r.outcome)
    }
}
