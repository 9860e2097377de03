//! `run --live`: a WebSocket client on 127.0.0.1 connects to the running bench the way
//! Foxglove and Lichtblick do (subprotocol `foxglove.sdk.v1`), decodes what it receives
//! with the schemas the server advertises, joins late and still gets the run's setup,
//! drops obstacles as an operator and reads the answer to every message; the run spawns
//! the good drops, perceives them and records them like any other obstacle.

use base64::Engine;
use std::collections::HashMap;
use std::io::BufRead;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use trilimb::model::RobotModel;
use trilimb::record::live::LiveOptions;
use trilimb::record::operator::{
    CLICKED_BALL_RADIUS, CLICKED_POINT_TOPIC, OPERATOR_TOPIC, STATUS_TOPIC,
};
use trilimb::record::Recorder;
use trilimb::run::{run_observed, EventKind, RunOptions, RunResult};
use trilimb::scenario::Scenario;
use trilimb::sim::SimEvent;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

mod common;
use common::root;

type Socket = WebSocket<MaybeTlsStream<TcpStream>>;

/// A server channel as advertised.
struct Advertised {
    topic: String,
    schema_name: String,
    desc: Option<prost_reflect::MessageDescriptor>,
}

/// What a client receives.
enum Got {
    /// A message on a subscribed topic, decoded to JSON.
    Msg(String, serde_json::Value),
    /// The server's simulated time (ns).
    Time(u64),
    Other,
}

/// A Foxglove WebSocket client that decodes with the advertised schemas.
struct Client {
    ws: Socket,
    capabilities: Vec<String>,
    channels: HashMap<u64, Advertised>,
    /// subscription id → channel id
    subs: HashMap<u32, u64>,
}

impl Client {
    fn connect(port: u16) -> Client {
        let mut req = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (mut ws, resp) = tungstenite::connect(req).expect("the live server accepts a client");
        assert_eq!(
            resp.headers()["sec-websocket-protocol"].to_str().unwrap(),
            "foxglove.sdk.v1"
        );
        if let MaybeTlsStream::Plain(s) = ws.get_mut() {
            s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        }
        let mut c = Client {
            ws,
            capabilities: Vec::new(),
            channels: HashMap::new(),
            subs: HashMap::new(),
        };
        // serverInfo and the advertisement of every channel come first.
        while c.channels.is_empty() {
            c.read();
        }
        c
    }

    fn read(&mut self) -> Got {
        match self.ws.read().expect("the server keeps the connection") {
            Message::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => {
                        self.capabilities = v["capabilities"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|c| c.as_str().unwrap().to_string())
                            .collect()
                    }
                    Some("advertise") => {
                        for ch in v["channels"].as_array().unwrap() {
                            self.advertised(ch);
                        }
                    }
                    _ => {}
                }
                Got::Other
            }
            Message::Binary(b) if b[0] == 0x01 => {
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let ch = &self.channels[&self.subs[&sub]];
                let desc = ch.desc.clone().expect("a protobuf channel");
                let m = prost_reflect::DynamicMessage::decode(desc, &b[13..]).unwrap();
                let options = prost_reflect::SerializeOptions::new()
                    .use_proto_field_name(true)
                    .skip_default_fields(false)
                    .stringify_64_bit_integers(false);
                let v = m
                    .serialize_with_options(serde_json::value::Serializer, &options)
                    .unwrap();
                Got::Msg(ch.topic.clone(), v)
            }
            Message::Binary(b) if b[0] == 0x02 => {
                Got::Time(u64::from_le_bytes(b[1..9].try_into().unwrap()))
            }
            _ => Got::Other,
        }
    }

    fn advertised(&mut self, ch: &serde_json::Value) {
        let schema_name = ch["schemaName"].as_str().unwrap_or("").to_string();
        let desc = (ch["schemaEncoding"] == "protobuf").then(|| {
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(ch["schema"].as_str().unwrap())
                .unwrap();
            prost_reflect::DescriptorPool::decode(bytes.as_slice())
                .unwrap()
                .get_message_by_name(&schema_name)
                .unwrap()
        });
        self.channels.insert(
            ch["id"].as_u64().unwrap(),
            Advertised {
                topic: ch["topic"].as_str().unwrap().to_string(),
                schema_name,
                desc,
            },
        );
    }

    fn channel(&self, topic: &str) -> (u64, &Advertised) {
        let (id, a) = self
            .channels
            .iter()
            .find(|(_, a)| a.topic == topic)
            .unwrap_or_else(|| panic!("{topic} not advertised"));
        (*id, a)
    }

    fn subscribe(&mut self, topics: &[&str]) {
        let mut list = Vec::new();
        for t in topics {
            let id = self.channel(t).0;
            let sub = self.subs.len() as u32 + 1;
            self.subs.insert(sub, id);
            list.push(serde_json::json!({"id": sub, "channelId": id}));
        }
        let msg = serde_json::json!({"op": "subscribe", "subscriptions": list});
        self.ws.send(Message::text(msg.to_string())).unwrap();
    }

    /// Advertises the operator's two topics as a client (channel 7 and 8).
    fn advertise_operator(&mut self) {
        let msg = serde_json::json!({"op": "advertise", "channels": [
            {"id": 7, "topic": OPERATOR_TOPIC, "encoding": "json", "schemaName": "operatorobstacle.OperatorObstacle"},
            {"id": 8, "topic": CLICKED_POINT_TOPIC, "encoding": "json", "schemaName": "geometry_msgs/PointStamped"},
        ]});
        self.ws.send(Message::text(msg.to_string())).unwrap();
    }

    fn publish(&mut self, channel: u32, payload: &[u8]) {
        let mut frame = vec![0x01];
        frame.extend_from_slice(&channel.to_le_bytes());
        frame.extend_from_slice(payload);
        self.ws.send(Message::binary(frame)).unwrap();
    }
}

/// Serves `scenario` live (port 0, `rate`) with a log, on its own thread.
fn serve(
    scenario: &str,
    rate: f64,
    log: &std::path::Path,
) -> (u16, std::thread::JoinHandle<RunResult>) {
    let sc = Scenario::load(&root().join(scenario)).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let mut rec = Recorder::create(log, "test".into()).unwrap();
    let port = rec
        .serve_live(&LiveOptions {
            host: "127.0.0.1".into(),
            port: 0,
            rate,
        })
        .unwrap();
    let opts = RunOptions {
        operator: rec.operator_inbox(),
        max_wall: Some(120.0),
        ..RunOptions::default()
    };
    let run = std::thread::spawn(move || {
        let r = run_observed(&model, &sc, &opts, &mut rec);
        rec.close().unwrap();
        r
    });
    (port, run)
}

fn spawned(r: &RunResult) -> Vec<&str> {
    r.events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Sim(SimEvent::ObstacleSpawned { name }) => Some(name.as_str()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_client_sees_the_live_run_and_drops_obstacles_that_the_run_spawns_and_records() {
    let dir = common::tmp("live", "run");
    let log = dir.join("live.mcap");
    // Twice real time: 10.5 s in about 5 s.
    let (port, run) = serve("worlds/stand.toml", 2.0, &log);
    let started = Instant::now();
    let mut c = Client::connect(port);
    for cap in ["clientPublish", "time"] {
        assert!(c.capabilities.iter().any(|x| x == cap), "{cap}");
    }
    c.subscribe(&["/scene", "/tf", STATUS_TOPIC]);
    c.advertise_operator();
    let (mut scene, mut tf, mut sim_time) = (None, None, None::<u64>);
    while scene.is_none() || tf.is_none() || sim_time.is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "no scene, tf or time"
        );
        match c.read() {
            Got::Msg(t, v) if t == "/scene" => scene = Some(v),
            Got::Msg(t, v) if t == "/tf" => tf = Some(v),
            Got::Time(ns) => sim_time = Some(ns),
            _ => {}
        }
    }
    let ids: Vec<&str> = scene.as_ref().unwrap()["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    assert!(
        ids.contains(&"surface/floor") && ids.contains(&"link/base_link"),
        "{ids:?}"
    );
    assert!(tf.unwrap()["transforms"]
        .as_array()
        .unwrap()
        .iter()
        .any(|t| t["child_frame_id"] == "base_link"));
    // Simulated time, not the wall clock.
    assert!(sim_time.unwrap() < 20_000_000_000);
    // A bad drop is refused; a ball and a clicked point are dropped.
    let drops = [
        (
            7,
            serde_json::json!({"shape": "sphere", "radius": -1.0, "xyz": [0.2, 0.0, 0.1]}),
        ),
        (
            7,
            serde_json::json!({"name": "operator_ball", "shape": "sphere", "radius": 0.03, "xyz": [0.25, 0.25, 0.2]}),
        ),
        (
            8,
            serde_json::json!({"header": {"frame_id": "world"}, "point": {"x": -0.3, "y": 0.3, "z": 0.0}}),
        ),
    ];
    for (ch, d) in &drops {
        c.publish(*ch, d.to_string().as_bytes());
    }
    let mut replies = Vec::new();
    while replies.len() < drops.len() {
        assert!(started.elapsed() < Duration::from_secs(30), "{replies:?}");
        if let Got::Msg(t, v) = c.read() {
            if t == STATUS_TOPIC {
                replies.push(v);
            }
        }
    }
    replies.sort_by_key(|r| r["request"].as_u64());
    assert_eq!(replies[0]["outcome"], "OutOfBounds", "{}", replies[0]);
    assert_eq!(replies[0]["accepted"], false);
    for (r, name) in replies[1..].iter().zip(["operator_ball", "operator_2"]) {
        assert_eq!(r["outcome"], "Accepted", "{r}");
        assert_eq!(r["name"], name);
        assert!(r["spawn_time"].as_f64().unwrap() > 0.0, "{r}");
    }
    drop(c);

    let r = run.join().unwrap();
    assert!(started.elapsed() < Duration::from_secs(60));
    let names = spawned(&r);
    assert_eq!(
        names,
        ["operator_ball", "operator_2"],
        "the bad drop is refused"
    );
    for name in &names {
        assert!(r.events.iter().any(|e| e.kind
            == EventKind::ObstaclePerceived {
                name: name.to_string()
            }));
        // Answered with the time it appeared.
        let at = r
            .events
            .iter()
            .find(|e| matches!(&e.kind, EventKind::Sim(SimEvent::ObstacleSpawned { name: n }) if n == name))
            .unwrap()
            .time;
        assert!(replies
            .iter()
            .any(|x| x["name"] == *name && x["spawn_time"].as_f64() == Some(at)));
    }
    // Recorded like any other obstacle: in the scene, at the clicked point plus a radius;
    // the drops and the answers are in the log too.
    let msgs = common::decode_log(&std::fs::read(&log).unwrap());
    let last = (*common::on(&msgs, "/scene").last().unwrap()).clone();
    let has = |id: &str| {
        last["entities"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["id"] == id)
    };
    assert!(has("obstacle/operator_ball") && has("obstacle/operator_2"));
    let tf = (*common::on(&msgs, "/tf").last().unwrap()).clone();
    let ball = tf["transforms"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["child_frame_id"] == "obstacle/operator_2")
        .unwrap();
    assert!((ball["translation"]["z"].as_f64().unwrap() - CLICKED_BALL_RADIUS).abs() < 1e-6);
    let echoed: Vec<&str> = common::on(&msgs, OPERATOR_TOPIC)
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(echoed, ["operator_ball", "operator_2"]);
    assert_eq!(common::on(&msgs, STATUS_TOPIC).len(), 3);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A client that joins 3 s into a climb gets the robot description, the scene, the plan,
/// the objective, the cup path, the planner's last generation and the running verdict at
/// once (sent only near t = 0, or once a second, to everyone else); every operator
/// message, good or bad, gets an answer with its outcome; no message stops the run.
#[test]
fn a_late_client_gets_the_setup_and_every_operator_message_an_answer() {
    let dir = common::tmp("live", "late");
    let log = dir.join("late.mcap");
    let (port, run) = serve("worlds/climb_wall.toml", 0.0, &log);
    let mut c = Client::connect(port);
    // The operator topic advertises its schema (a client's Publish panel finds it).
    let (_, op) = c.channel(OPERATOR_TOPIC);
    assert_eq!(op.schema_name, "operatorobstacle.OperatorObstacle");
    assert!(op
        .desc
        .as_ref()
        .unwrap()
        .get_field_by_name("radius")
        .is_some());
    c.channel(STATUS_TOPIC);
    // Join late: 3 s of simulated time first.
    let mut now = 0;
    while now < 3_000_000_000 {
        if let Got::Time(ns) = c.read() {
            now = ns;
        }
    }
    let latched = [
        "/robot_description",
        "/scene",
        "/plan",
        "/plan/objective",
        "/plan/cup_path",
        "/planner",
        "/verdict/running",
        "/events",
    ];
    let joined = Instant::now();
    c.subscribe(&latched);
    c.subscribe(&[STATUS_TOPIC]);
    c.advertise_operator();
    let mut got: HashMap<String, (serde_json::Value, u64)> = HashMap::new();
    while latched.iter().any(|t| !got.contains_key(*t)) {
        assert!(
            joined.elapsed() < Duration::from_secs(20),
            "latched: {:?}",
            got.keys().collect::<Vec<_>>()
        );
        match c.read() {
            Got::Msg(t, v) => {
                got.entry(t).or_insert((v, now));
            }
            Got::Time(ns) => now = ns,
            Got::Other => {}
        }
    }
    // The description and the objective came from t = 0, re-sent to this client.
    assert!(got["/robot_description"].0["data"]
        .as_str()
        .unwrap()
        .contains("<robot"));
    let objective = &got["/plan/objective"].0;
    let names = objective["name"].as_array().unwrap().len();
    assert!(names >= 9 && names == objective["position"].as_array().unwrap().len());
    assert!(got["/plan/cup_path"].0["poses"].as_array().unwrap().len() >= 2);
    assert!(
        got["/verdict/running"].0["criteria"]
            .as_array()
            .unwrap()
            .len()
            >= 2
    );
    // The first event this client saw is the run's first, from before it joined.
    let first = got["/events"].0["message"].as_str().unwrap();
    assert!(first.starts_with("[0.000 s] "), "{first}");
    // Every message gets an answer, in order, with its outcome.
    let far = [2.0, 2.0, 0.05];
    let bad: Vec<(u32, Vec<u8>, &str)> = vec![
        (7, b"not json".to_vec(), "Malformed"),
        (7, br#"{"shape": "sphere", "xyz": [2, 2, 0.05]}"#.to_vec(), "Missing"),
        (7, serde_json::json!({"shape": "sphere", "radius": 0.03, "xyz": far, "colour": "red"}).to_string().into_bytes(), "Malformed"),
        (7, serde_json::json!({"shape": "sphere", "radius": 0.03, "xyz": [0.5, 0.5, 1e308]}).to_string().into_bytes(), "OutOfBounds"),
        (7, serde_json::json!({"shape": "box", "size": [0.1, 0.1, 1e-300], "xyz": far}).to_string().into_bytes(), "OutOfBounds"),
        (7, serde_json::json!({"shape": "sphere", "radius": 0.03, "length": 0.2, "xyz": far}).to_string().into_bytes(), "Malformed"),
        (7, serde_json::json!({"shape": "sphere", "radius": 0.03, "xyz": far, "frame_id": "no_such_link"}).to_string().into_bytes(), "UnknownFrame"),
        (7, serde_json::json!({"name": "far_ball", "shape": "sphere", "radius": 0.03, "xyz": far}).to_string().into_bytes(), "Accepted"),
        (7, serde_json::json!({"name": "far_ball", "shape": "sphere", "radius": 0.02, "xyz": [-2.0, 2.0, 0.05]}).to_string().into_bytes(), "DuplicateName"),
        (8, br#"{"point": {"x": 1e308, "y": 0, "z": 0}}"#.to_vec(), "OutOfBounds"),
        (7, vec![b' '; 100_000], "Malformed"),
    ];
    for (ch, payload, _) in &bad {
        c.publish(*ch, payload);
    }
    let mut replies: Vec<serde_json::Value> = Vec::new();
    let sent = Instant::now();
    while replies.len() < bad.len() {
        assert!(sent.elapsed() < Duration::from_secs(20), "{replies:#?}");
        if let Got::Msg(t, v) = c.read() {
            if t == STATUS_TOPIC {
                replies.push(v);
            }
        }
    }
    replies.sort_by_key(|r| r["request"].as_u64());
    for (i, ((_, _, want), r)) in bad.iter().zip(&replies).enumerate() {
        assert_eq!(r["request"].as_u64(), Some(i as u64 + 1), "{r}");
        assert_eq!(r["outcome"], *want, "message {}: {r}", i + 1);
        assert_eq!(r["accepted"], (*want == "Accepted"), "{r}");
        assert_eq!(r["spawn_time"].is_f64(), *want == "Accepted", "{r}");
        assert_eq!(
            r["reason"].as_str().unwrap().is_empty(),
            *want == "Accepted",
            "{r}"
        );
    }
    assert_eq!(replies[8]["name"], "far_ball");
    drop(c);
    // The run went on to its verdict, with the one good drop in its world.
    let r = run.join().unwrap();
    assert_eq!(spawned(&r), ["far_ball"]);
    assert!(r.metrics.sim_time > 5.0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs the binary live on a free port; returns the child, the port, and its stderr lines.
fn live_cli(args: &[&str]) -> (std::process::Child, u16, std::sync::mpsc::Receiver<String>) {
    let mut child = std::process::Command::new(common::bin())
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let port = loop {
        let line = rx
            .recv_timeout(Duration::from_secs(30))
            .expect("the run says where it serves");
        if let Some(rest) = line.strip_prefix("live: ws://127.0.0.1:") {
            let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
            break digits.parse().unwrap();
        }
    };
    (child, port, rx)
}

/// #25 item 17: a tiny rate is no panic, and pacing honours `--max-wall`.
#[test]
fn a_tiny_rate_neither_panics_nor_outlasts_the_wall_clock_limit() {
    let sc = root().join("worlds/stand.toml");
    for rate in ["1e-300", "1e-6"] {
        let started = Instant::now();
        let (child, _, _) = live_cli(&[
            "run",
            "-q",
            sc.to_str().unwrap(),
            "--no-record",
            "--live",
            "127.0.0.1:0",
            "--rate",
            rate,
            "--max-wall",
            "3",
        ]);
        let out = child.wait_with_output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(1), "--rate {rate}: {stdout}");
        assert!(stdout.contains("timeout"), "--rate {rate}: {stdout}");
        assert!(
            started.elapsed() < Duration::from_secs(15),
            "--rate {rate}: {:?}",
            started.elapsed()
        );
    }
}

/// `--wait-for-client`: the run does not start before a client subscribes, and starts
/// once one has; the client sees the run from its first simulated second.
#[test]
fn wait_for_client_starts_the_run_when_a_client_subscribes() {
    let sc = root().join("worlds/stand.toml");
    let (child, port, rx) = live_cli(&[
        "run",
        sc.to_str().unwrap(),
        "--no-record",
        "--live",
        "127.0.0.1:0",
        "--rate",
        "4",
        "--wait-for-client",
        "60",
    ]);
    let mut c = Client::connect(port);
    // Connected but not subscribed: two seconds later the run has not started.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(2) {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(100)) {
            assert!(!line.contains("the run starts"), "{line}");
            assert!(!line.contains("simulated"), "{line}");
        }
    }
    c.subscribe(&["/robot_description", "/tf"]);
    let (mut first_time, mut description) = (None, false);
    while first_time.is_none() || !description {
        match c.read() {
            Got::Time(ns) => {
                first_time.get_or_insert(ns);
            }
            Got::Msg(t, _) if t == "/robot_description" => description = true,
            _ => {}
        }
    }
    assert!(first_time.unwrap() < 1_000_000_000, "{first_time:?}");
    drop(c);
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(rx.try_iter().any(|l| l.contains("a client subscribed")));
}
