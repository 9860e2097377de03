//! `trilimb run --live`: the run served over the Foxglove WebSocket protocol (the SDK's
//! server, on the recorder's context: the same channels as the file), paced to real time or
//! a factor of it, with simulated time broadcast so clients show seconds. A client may
//! publish (JSON) on [`OPERATOR_TOPIC`] to drop an obstacle into the running world, or on
//! [`CLICKED_POINT_TOPIC`] (Lichtblick's "publish point" tool) to drop a ball where it
//! clicked. The listener runs on the server's own runtime and only pushes into the run's
//! [`OperatorInbox`]; the run spawns the obstacle at its next physics step, perception
//! reports it one latency later, and the planner answers it like any other.

use crate::model::RobotModel;
use crate::run::{OperatorInbox, Snapshot};
use crate::scenario::{ObstacleShape, ObstacleSpec};
use foxglove::websocket::{Capability, Client, ClientChannel, ServerListener};
use foxglove::{Context, WebSocketServerHandle};
use nalgebra::{Isometry3, Point3, UnitQuaternion};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Where a client drops an obstacle: `{"shape": "sphere", "radius": 0.03, "xyz": [x, y, z]}`
/// (also `"box"` with `"size": [x, y, z]`, `"capsule"` with `radius` and `length`; optional
/// `"name"`, `"rpy_deg"`, `"frame_id"`).
pub const OPERATOR_TOPIC: &str = "/operator/obstacle";
/// A `geometry_msgs/PointStamped` as JSON: a ball of [`CLICKED_BALL_RADIUS`] is dropped
/// resting on the clicked point.
pub const CLICKED_POINT_TOPIC: &str = "/clicked_point";
/// m
pub const CLICKED_BALL_RADIUS: f64 = 0.03;
/// Friction of a dropped obstacle (the scenario files' default).
pub const OPERATOR_FRICTION: f64 = 0.8;
/// m: the largest obstacle an operator may drop (any dimension).
pub const MAX_OPERATOR_SIZE: f64 = 1.0;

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
        "live: ws://{}:{port} (Foxglove WebSocket; publish JSON on {OPERATOR_TOPIC} or {CLICKED_POINT_TOPIC} to drop an obstacle), {}",
        opts.host,
        if opts.rate > 0.0 {
            format!("paced at {}x real time", opts.rate)
        } else {
            "unpaced".into()
        }
    );
    rec.operator_inbox()
        .ok_or_else(|| "live view not started".into())
}

/// World poses of the named frames of the last tick (to place a clicked point).
type Frames = Arc<Mutex<Vec<(String, Isometry3<f64>)>>>;

/// A running live view.
pub struct Live {
    server: WebSocketServerHandle,
    rate: f64,
    /// Wall clock and simulated time (s) of the first tick.
    origin: Option<(Instant, f64)>,
    frames: Frames,
    inbox: OperatorInbox,
}

impl Live {
    /// Starts the server on `ctx`.
    pub fn start(ctx: &Arc<Context>, opts: &LiveOptions) -> Result<Live, String> {
        let inbox: OperatorInbox = Arc::default();
        let frames: Frames = Arc::default();
        let listener = Arc::new(Operator {
            inbox: inbox.clone(),
            frames: frames.clone(),
            dropped: AtomicUsize::new(0),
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
            frames,
            inbox,
        })
    }

    pub fn port(&self) -> u16 {
        self.server.port()
    }

    pub fn inbox(&self) -> OperatorInbox {
        self.inbox.clone()
    }

    /// Paces the run, broadcasts its time and keeps the frames for clicked points.
    pub fn tick(&mut self, model: &RobotModel, tick: &Snapshot) {
        let t = tick.time;
        let (wall0, t0) = *self.origin.get_or_insert((Instant::now(), t));
        if self.rate > 0.0 {
            let due = wall0 + Duration::from_secs_f64(((t - t0) / self.rate).max(0.0));
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        self.server.broadcast_time(super::messages::nanos(t));
        if let Ok(mut f) = self.frames.lock() {
            f.clear();
            f.push(("world".into(), Isometry3::identity()));
            for (l, p) in model.links.iter().zip(tick.link_poses) {
                f.push((l.name.clone(), *p));
            }
        }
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

/// The server's listener: turns client publishes into obstacles in the inbox.
struct Operator {
    inbox: OperatorInbox,
    frames: Frames,
    dropped: AtomicUsize,
}

impl ServerListener for Operator {
    fn on_message_data(&self, _client: Client, channel: &ClientChannel, payload: &[u8]) {
        let n = self.dropped.load(Ordering::Relaxed) + 1;
        let frames = self.frames.lock().map(|f| f.clone()).unwrap_or_default();
        match parse_drop(&channel.topic, payload, &frames, n) {
            Ok(Some(spec)) => {
                self.dropped.store(n, Ordering::Relaxed);
                if let Ok(mut v) = self.inbox.lock() {
                    v.push(spec);
                }
            }
            Ok(None) => {}
            Err(e) => say!("live: ignored a message on {}: {e}", channel.topic),
        }
    }
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Drop {
    #[serde(default)]
    name: Option<String>,
    shape: ObstacleShape,
    #[serde(default)]
    radius: Option<f64>,
    #[serde(default)]
    size: Option<[f64; 3]>,
    #[serde(default)]
    length: Option<f64>,
    xyz: [f64; 3],
    #[serde(default)]
    rpy_deg: [f64; 3],
    #[serde(default)]
    frame_id: Option<String>,
}

#[derive(serde::Deserialize)]
struct PointStamped {
    #[serde(default)]
    header: Option<Header>,
    point: Xyz,
}

#[derive(serde::Deserialize)]
struct Header {
    #[serde(default)]
    frame_id: String,
}

#[derive(serde::Deserialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

fn to_world(
    frames: &[(String, Isometry3<f64>)],
    frame: &str,
    p: [f64; 3],
) -> Result<[f64; 3], String> {
    if frame.is_empty() || frame == "world" {
        return Ok(p);
    }
    let f = frames
        .iter()
        .find(|(n, _)| n == frame)
        .ok_or_else(|| format!("unknown frame '{frame}'"))?;
    let w = f.1 * Point3::from(p);
    Ok([w.x, w.y, w.z])
}

/// The obstacle a client message asks for (`n`: its number among the operator's drops,
/// for its default name). Ok(None): a topic that drops nothing.
pub fn parse_drop(
    topic: &str,
    payload: &[u8],
    frames: &[(String, Isometry3<f64>)],
    n: usize,
) -> Result<Option<ObstacleSpec>, String> {
    let spec = match topic {
        OPERATOR_TOPIC => {
            let d: Drop = serde_json::from_slice(payload).map_err(|e| e.to_string())?;
            let xyz = to_world(frames, d.frame_id.as_deref().unwrap_or(""), d.xyz)?;
            let mut rpy = d.rpy_deg;
            if let Some(frame) = d
                .frame_id
                .as_deref()
                .filter(|f| !f.is_empty() && *f != "world")
            {
                // An orientation given in a link frame, turned into the world's.
                let f = frames
                    .iter()
                    .find(|(n, _)| n == frame)
                    .map(|f| f.1.rotation);
                let r = f.unwrap_or_else(UnitQuaternion::identity)
                    * UnitQuaternion::from_euler_angles(
                        rpy[0].to_radians(),
                        rpy[1].to_radians(),
                        rpy[2].to_radians(),
                    );
                let (a, b, c) = r.euler_angles();
                rpy = [a.to_degrees(), b.to_degrees(), c.to_degrees()];
            }
            ObstacleSpec {
                name: d.name.unwrap_or_else(|| format!("operator_{n}")),
                shape: d.shape,
                radius: d.radius,
                size: d.size,
                length: d.length,
                spawn: 0.0,
                spawn_jitter: 0.0,
                despawn: None,
                xyz,
                rpy_deg: rpy,
                path: Vec::new(),
                friction: OPERATOR_FRICTION,
                mass: None,
                velocity: None,
            }
        }
        CLICKED_POINT_TOPIC => {
            let p: PointStamped = serde_json::from_slice(payload).map_err(|e| e.to_string())?;
            let frame = p.header.map(|h| h.frame_id).unwrap_or_default();
            let at = to_world(frames, &frame, [p.point.x, p.point.y, p.point.z])?;
            ObstacleSpec {
                name: format!("operator_{n}"),
                shape: ObstacleShape::Sphere,
                radius: Some(CLICKED_BALL_RADIUS),
                size: None,
                length: None,
                spawn: 0.0,
                spawn_jitter: 0.0,
                despawn: None,
                xyz: [at[0], at[1], at[2] + CLICKED_BALL_RADIUS],
                rpy_deg: [0.0; 3],
                path: Vec::new(),
                friction: OPERATOR_FRICTION,
                mass: None,
                velocity: None,
            }
        }
        _ => return Ok(None),
    };
    check(&spec)?;
    Ok(Some(spec))
}

fn check(s: &ObstacleSpec) -> Result<(), String> {
    let dim = |what: &str, v: Option<f64>| match v {
        Some(x) if x.is_finite() && x > 0.0 && x <= MAX_OPERATOR_SIZE => Ok(()),
        Some(x) => Err(format!(
            "{what} {x}: expected a size in (0, {MAX_OPERATOR_SIZE}] m"
        )),
        None => Err(format!("a {:?} needs {what}", s.shape).to_lowercase()),
    };
    match s.shape {
        ObstacleShape::Sphere => dim("radius", s.radius)?,
        ObstacleShape::Capsule | ObstacleShape::Cylinder => {
            dim("radius", s.radius)?;
            dim("length", s.length)?;
        }
        ObstacleShape::Box => {
            let z = s.size.ok_or("a box needs size")?;
            for v in z {
                dim("size", Some(v))?;
            }
        }
    }
    if !s.xyz.iter().chain(&s.rpy_deg).all(|v| v.is_finite()) {
        return Err("xyz and rpy_deg must be finite".into());
    }
    if s.name.is_empty() {
        return Err("empty name".into());
    }
    Ok(())
}
