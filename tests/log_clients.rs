//! Every bundled scenario's log read the way a Foxglove-compatible client reads it: each
//! channel's protobuf schema parsed and every message decoded with it; every run event on
//! `/events`; and the scene whole after a seek (the last `/scene` message at or before a
//! time alone holds everything in the world then).

use std::path::PathBuf;
use trilimb::model::RobotModel;
use trilimb::record::Recorder;
use trilimb::run::{run_observed, Event, RunObserver, RunOptions, Snapshot, WorldInfo};
use trilimb::scenario::Scenario;
use trilimb::verdict::{Metrics, Verdict};
use trilimb::world::CupMode;

mod common;
use common::{on, root, Decoded};

/// What was in the world at one control tick.
#[derive(Debug, Clone)]
struct Truth {
    time: f64,
    obstacles: Vec<String>,
    cups: Vec<CupMode>,
}

/// Passes everything to the recorder and keeps the truth of every tick beside it.
struct Tee {
    rec: Recorder,
    truth: Vec<Truth>,
    events: Vec<Event>,
}

impl RunObserver for Tee {
    fn start(&mut self, m: &RobotModel, sc: &Scenario, w: &WorldInfo, first: &Snapshot, s: u64) {
        self.truth.push(truth(first));
        self.rec.start(m, sc, w, first, s);
    }
    fn tick(&mut self, m: &RobotModel, tick: &Snapshot) {
        self.truth.push(truth(tick));
        self.rec.tick(m, tick);
    }
    fn event(&mut self, e: &Event) {
        self.events.push(e.clone());
        self.rec.event(e);
    }
    fn finish(&mut self, v: &Verdict, m: &Metrics, t: f64) {
        self.rec.finish(v, m, t);
    }
}

fn truth(s: &Snapshot) -> Truth {
    Truth {
        time: s.time,
        obstacles: s
            .obstacles
            .iter()
            .filter(|o| o.present)
            .map(|o| o.spec.name.clone())
            .collect(),
        cups: s.cups.iter().map(|c| c.mode).collect(),
    }
}

struct Recorded {
    name: String,
    model: RobotModel,
    msgs: Vec<Decoded>,
    truth: Vec<Truth>,
    events: Vec<Event>,
    has_wall: bool,
}

fn record(path: &std::path::Path, dir: &std::path::Path) -> Recorded {
    let sc = Scenario::load(path).unwrap();
    let model = RobotModel::load(&sc.model_path).unwrap();
    let out = dir.join(format!("{}.mcap", sc.name));
    let mut tee = Tee {
        rec: Recorder::create(&out, "test".into()).unwrap(),
        truth: Vec::new(),
        events: Vec::new(),
    };
    run_observed(&model, &sc, &RunOptions::default(), &mut tee);
    tee.rec.close().unwrap();
    let msgs = common::decode_log(&std::fs::read(&out).unwrap());
    Recorded {
        name: sc.name.clone(),
        has_wall: sc.world.wall.is_some(),
        model,
        msgs,
        truth: tee.truth,
        events: tee.events,
    }
}

fn bundled() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("worlds"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    v
}

/// Every bundled scenario, recorded once (two at a time).
fn recorded() -> Vec<Recorded> {
    let dir = common::tmp("clients", "logs");
    let files = bundled();
    assert!(files.len() >= 9);
    let mut out: Vec<Option<Recorded>> = (0..files.len()).map(|_| None).collect();
    let half = files.len().div_ceil(2);
    std::thread::scope(|s| {
        for (chunk, slots) in files.chunks(half).zip(out.chunks_mut(half)) {
            let dir = &dir;
            s.spawn(move || {
                for (f, slot) in chunk.iter().zip(slots.iter_mut()) {
                    *slot = Some(record(f, dir));
                }
            });
        }
    });
    let _ = std::fs::remove_dir_all(&dir);
    out.into_iter().map(|r| r.unwrap()).collect()
}

/// A small deterministic generator for the seek times.
fn uniform(state: &mut u64) -> f64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

fn ids(scene: &serde_json::Value) -> Vec<String> {
    scene["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap().to_string())
        .collect()
}

/// Returns how many of the 20 times had an obstacle in the world, and how many a cup not
/// attached (so the check is not vacuous).
fn check_seek(r: &Recorded) -> (usize, usize) {
    let mut seen = (0, 0);
    let scenes: Vec<&Decoded> = r.msgs.iter().filter(|m| m.topic == "/scene").collect();
    let tfs: Vec<&Decoded> = r.msgs.iter().filter(|m| m.topic == "/tf").collect();
    let end = r.truth.last().unwrap().time;
    let mut rng = 0x2545_f491_4f6c_dd1d_u64 ^ r.name.len() as u64;
    let links: Vec<String> = r
        .model
        .links
        .iter()
        .filter(|l| !l.collision.is_empty())
        .map(|l| format!("link/{}", l.name))
        .collect();
    for _ in 0..20 {
        let t = uniform(&mut rng) * end;
        let ns = (t * 1e9).round() as u64;
        let scene = scenes
            .iter()
            .rev()
            .find(|m| m.log_time <= ns)
            .unwrap_or_else(|| panic!("{}: no /scene message at or before {t:.3} s", r.name));
        let truth = r
            .truth
            .iter()
            .rev()
            .find(|x| (x.time * 1e9).round() as u64 <= ns)
            .unwrap();
        seen.0 += usize::from(!truth.obstacles.is_empty());
        seen.1 += usize::from(truth.cups.iter().any(|c| *c != CupMode::Attached));
        let v = &scene.value;
        // It replaces whatever came before...
        assert!(
            v["deletions"]
                .as_array()
                .unwrap()
                .iter()
                .any(|d| d["type"] == "ALL"),
            "{} at {t:.3} s: the scene does not clear what came before",
            r.name
        );
        // ...and holds everything in the world then.
        let have = ids(v);
        let mut want = vec!["surface/floor".to_string()];
        if r.has_wall {
            want.push("surface/wall".into());
        }
        want.extend(links.iter().cloned());
        want.extend(truth.obstacles.iter().map(|o| format!("obstacle/{o}")));
        for w in &want {
            assert!(have.contains(w), "{} at {t:.3} s: {w} missing", r.name);
        }
        let obstacles = have.iter().filter(|i| i.starts_with("obstacle/")).count();
        assert_eq!(
            obstacles,
            truth.obstacles.len(),
            "{} at {t:.3} s: {have:?} vs {:?}",
            r.name,
            truth.obstacles
        );
        // Each cup in the colour of its state then.
        for (limb, mode) in r.model.limbs.iter().zip(&truth.cups) {
            let id = format!("link/{}", r.model.links[limb.cup_link].name);
            let e = v["entities"]
                .as_array()
                .unwrap()
                .iter()
                .find(|e| e["id"] == id.as_str())
                .unwrap();
            let c = trilimb::record::scene::colour::cup(*mode);
            let got = &e["cylinders"][0]["color"];
            assert_eq!(
                (got["r"].as_f64(), got["g"].as_f64(), got["b"].as_f64()),
                (Some(c.r), Some(c.g), Some(c.b)),
                "{} at {t:.3} s: cup {} is {mode:?}",
                r.name,
                limb.name
            );
        }
        // Obstacles are frame-locked to their own frames, which the last /tf holds.
        if let Some(tf) = tfs.iter().rev().find(|m| m.log_time <= ns) {
            let frames: Vec<&str> = tf.value["transforms"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| f["child_frame_id"].as_str().unwrap())
                .collect();
            for o in &truth.obstacles {
                assert!(frames.contains(&format!("obstacle/{o}").as_str()));
            }
        }
    }
    seen
}

fn check_events(r: &Recorded) {
    let logged: Vec<(u64, &str)> = r
        .msgs
        .iter()
        .filter(|m| m.topic == "/events")
        .map(|m| (m.log_time, m.value["message"].as_str().unwrap()))
        .collect();
    for e in &r.events {
        let want = (trilimb::record::messages::nanos(e.time), e.kind.to_string());
        assert!(
            logged.iter().any(|(t, m)| *t == want.0 && *m == want.1),
            "{}: event at {} s not on /events",
            r.name,
            e.time
        );
    }
}

/// A Plot path of the layout (`/topic.field[i].field`) resolved in a decoded message.
fn resolves(v: &serde_json::Value, path: &str) -> bool {
    let mut cur = v;
    for part in path.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, i)) => (n, i.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        cur = &cur[name];
        if let Some(i) = index {
            cur = &cur[i];
        }
    }
    cur.is_number()
}

/// Every plotted path of foxglove/trilimb.layout.json names a number some log carries.
fn check_layout(all: &[Recorded]) {
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("foxglove/trilimb.layout.json")).unwrap(),
    )
    .unwrap();
    for (panel, cfg) in layout["configById"].as_object().unwrap() {
        for p in cfg["paths"].as_array().into_iter().flatten() {
            let value = p["value"].as_str().unwrap();
            if value.parse::<f64>().is_ok() {
                continue; // a reference line
            }
            let (topic, field) = value[1..].split_once('.').unwrap();
            let topic = format!("/{topic}");
            assert!(
                all.iter()
                    .flat_map(|r| r.msgs.iter())
                    .any(|m| m.topic == topic && resolves(&m.value, field)),
                "{panel}: {value} is not in any bundled log"
            );
        }
        if let Some(t) = cfg["topicPath"].as_str() {
            assert!(all.iter().flat_map(|r| r.msgs.iter()).any(|m| m.topic == t));
        }
    }
}

#[test]
fn every_bundled_log_decodes_with_its_own_schemas_survives_a_seek_and_feeds_the_layout() {
    let mut seen = (0, 0);
    let all = recorded();
    check_layout(&all);
    for r in all {
        // decode_log already parsed every schema and decoded every message; every channel
        // with messages is one a client knows how to read.
        assert!(!r.msgs.is_empty(), "{}", r.name);
        for m in &r.msgs {
            assert!(
                m.schema_name.starts_with("foxglove.") || !m.schema_name.contains('/'),
                "{}: {}",
                r.name,
                m.schema_name
            );
        }
        assert_eq!(on(&r.msgs, "/verdict").len(), 1, "{}", r.name);
        check_events(&r);
        let s = check_seek(&r);
        seen = (seen.0 + s.0, seen.1 + s.1);
    }
    assert!(seen.0 >= 10 && seen.1 >= 10, "{seen:?}");
}
