//! `run --live`: a WebSocket client on 127.0.0.1 connects to the running bench the way
//! Foxglove and Lichtblick do (subprotocol `foxglove.sdk.v1`), subscribes to the scene and
//! the transforms, receives them with the simulated time, and drops obstacles as an
//! operator; the run spawns them, perceives them, and records them like any other.

use foxglove::Decode;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use trilimb::model::RobotModel;
use trilimb::record::live::{
    LiveOptions, CLICKED_BALL_RADIUS, CLICKED_POINT_TOPIC, OPERATOR_TOPIC,
};
use trilimb::record::Recorder;
use trilimb::run::{run_observed, EventKind, RunOptions};
use trilimb::scenario::Scenario;
use trilimb::sim::SimEvent;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

mod common;
use common::root;

type Socket = WebSocket<MaybeTlsStream<TcpStream>>;

fn connect(port: u16) -> Socket {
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
    ws
}

#[test]
fn a_client_sees_the_live_run_and_drops_obstacles_that_the_run_spawns_and_records() {
    let sc = Scenario::load(&root().join("worlds/stand.toml")).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let dir = common::tmp("live", "run");
    let log = dir.join("live.mcap");
    let mut rec = Recorder::create(&log, "test".into()).unwrap();
    // Port 0: a free port chosen by the system; twice real time (10.5 s in about 5 s).
    let port = rec
        .serve_live(&LiveOptions {
            host: "127.0.0.1".into(),
            port: 0,
            rate: 2.0,
        })
        .unwrap();
    let opts = RunOptions {
        operator: rec.operator_inbox(),
        max_wall: Some(60.0),
        ..RunOptions::default()
    };
    let run = std::thread::spawn(move || {
        let r = run_observed(&model, &sc, &opts, &mut rec);
        rec.close().unwrap();
        r
    });

    let started = Instant::now();
    let mut ws = connect(port);
    let mut channels: Vec<(u64, String)> = Vec::new();
    let mut capabilities = Vec::new();
    // serverInfo and the advertisement of every channel come first.
    while channels.is_empty() {
        if let Message::Text(t) = ws.read().unwrap() {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            match v["op"].as_str() {
                Some("serverInfo") => {
                    capabilities = v["capabilities"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|c| c.as_str().unwrap().to_string())
                        .collect()
                }
                Some("advertise") => {
                    for c in v["channels"].as_array().unwrap() {
                        channels.push((
                            c["id"].as_u64().unwrap(),
                            c["topic"].as_str().unwrap().to_string(),
                        ));
                    }
                }
                _ => {}
            }
        }
    }
    assert!(
        capabilities.contains(&"clientPublish".to_string()),
        "{capabilities:?}"
    );
    assert!(
        capabilities.contains(&"time".to_string()),
        "{capabilities:?}"
    );
    let id = |topic: &str| channels.iter().find(|c| c.1 == topic).unwrap().0;
    for t in [
        "/scene",
        "/tf",
        "/joint_states",
        "/cups",
        "/events",
        "/verdict",
    ] {
        assert!(channels.iter().any(|c| c.1 == t), "{t} not advertised");
    }
    ws.send(Message::text(
        serde_json::json!({"op": "subscribe", "subscriptions": [
            {"id": 1, "channelId": id("/scene")},
            {"id": 2, "channelId": id("/tf")},
        ]})
        .to_string(),
    ))
    .unwrap();
    // The operator's channels.
    ws.send(Message::text(
        serde_json::json!({"op": "advertise", "channels": [
            {"id": 7, "topic": OPERATOR_TOPIC, "encoding": "json", "schemaName": "trilimb.OperatorObstacle"},
            {"id": 8, "topic": CLICKED_POINT_TOPIC, "encoding": "json", "schemaName": "geometry_msgs/PointStamped"},
        ]})
        .to_string(),
    ))
    .unwrap();
    let publish = |ws: &mut Socket, channel: u32, v: serde_json::Value| {
        let mut frame = vec![0x01];
        frame.extend_from_slice(&channel.to_le_bytes());
        frame.extend_from_slice(v.to_string().as_bytes());
        ws.send(Message::binary(frame)).unwrap();
    };
    let (mut scene, mut tf, mut sim_time) = (None, None, None::<u64>);
    while scene.is_none() || tf.is_none() || sim_time.is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "no scene, tf or time"
        );
        if let Message::Binary(b) = ws.read().unwrap() {
            match b[0] {
                0x01 => {
                    let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                    let payload = &b[13..];
                    if sub == 1 {
                        scene = Some(foxglove::messages::SceneUpdate::decode(payload).unwrap());
                    } else if sub == 2 {
                        tf = Some(foxglove::messages::FrameTransforms::decode(payload).unwrap());
                    }
                }
                0x02 => sim_time = Some(u64::from_le_bytes(b[1..9].try_into().unwrap())),
                _ => {}
            }
        }
    }
    // A bad drop is ignored; a ball and a clicked point are dropped.
    publish(
        &mut ws,
        7,
        serde_json::json!({"shape": "sphere", "radius": -1.0, "xyz": [0.2, 0.0, 0.1]}),
    );
    publish(
        &mut ws,
        7,
        serde_json::json!({"name": "operator_ball", "shape": "sphere", "radius": 0.03, "xyz": [0.25, 0.25, 0.2]}),
    );
    publish(
        &mut ws,
        8,
        serde_json::json!({"header": {"frame_id": "world"}, "point": {"x": -0.3, "y": 0.3, "z": 0.0}}),
    );
    let scene = scene.unwrap();
    let ids: Vec<&str> = scene.entities.iter().map(|e| e.id.as_str()).collect();
    assert!(
        ids.contains(&"surface/floor") && ids.contains(&"link/base_link"),
        "{ids:?}"
    );
    assert!(tf
        .unwrap()
        .transforms
        .iter()
        .any(|t| t.child_frame_id == "base_link"));
    // Simulated time, not the wall clock.
    assert!(sim_time.unwrap() < 20_000_000_000);
    drop(ws);

    let r = run.join().unwrap();
    assert!(started.elapsed() < Duration::from_secs(60));
    let spawned: Vec<&str> = r
        .events
        .iter()
        .filter_map(|e| match &e.kind {
            EventKind::Sim(SimEvent::ObstacleSpawned { name }) => Some(name.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(
        spawned,
        ["operator_ball", "operator_2"],
        "the bad drop is ignored"
    );
    for name in spawned {
        assert!(r.events.iter().any(|e| e.kind
            == EventKind::ObstaclePerceived {
                name: name.to_string()
            }));
    }
    // Recorded like any other obstacle: in the scene, at the clicked point plus a radius.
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
    let _ = std::fs::remove_dir_all(&dir);
}
