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
    fn running_period(&self) -> Option<f64> {
        self.rec.running_period()
    }
    fn running(&mut self, v: &Verdict, t: f64) {
        self.rec.running(v, t);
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
    /// The layout `trilimb run` names for this kind of run.
    layout: String,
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
        layout: trilimb::record::layout(&sc).to_string(),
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
        let want = (
            trilimb::record::messages::nanos(e.time),
            trilimb::record::event_text(e.time, &e.kind.to_string()),
        );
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

/// The config keys each panel type reads, in both clients' source: Lichtblick
/// (lichtblick-suite/lichtblick@66adecb, packages/suite-base/src) and Foxglove Studio
/// (foxglove/studio, packages/studio-base/src). A key that only one reads is left out.
fn panel_keys(kind: &str) -> &'static [&'static str] {
    match kind {
        // panels/Plot/utils/config.ts (Lichtblick), panels/Plot/config.ts (Foxglove):
        // PlotConfig.
        "Plot" => &[
            "paths",
            "minXValue",
            "maxXValue",
            "minYValue",
            "maxYValue",
            "showLegend",
            "legendDisplay",
            "showPlotValuesInLegend",
            "showXAxisLabels",
            "showYAxisLabels",
            "isSynced",
            "xAxisVal",
            "xAxisPath",
            "followingViewWidth",
            "sidebarDimension",
        ],
        // panels/RawMessagesCommon/types.ts, panels/RawMessages/types.ts.
        "RawMessages" => &[
            "diffEnabled",
            "diffMethod",
            "diffTopicPath",
            "showFullMessageForDiff",
            "topicPath",
        ],
        // panels/Log/types.ts, panels/Log/index.tsx: the Log panel's type is "RosOut".
        "RosOut" => &["searchTerms", "minLogLevel", "topicToRender"],
        // panels/Publish/types.ts and settings.ts (both).
        "Publish" => &[
            "topicName",
            "datatype",
            "buttonText",
            "buttonTooltip",
            "buttonColor",
            "advancedView",
            "value",
        ],
        // panels/ThreeDeeRender/IRenderer.ts: RendererConfig (both).
        "3D" => &[
            "cameraState",
            "followTf",
            "followMode",
            "scene",
            "transforms",
            "topics",
            "layers",
        ],
        _ => &[],
    }
}

/// The key each client reads a panel's title from: `PANEL_TITLE_CONFIG_KEY` in
/// util/layout.ts (Lichtblick's and Foxglove Studio's).
const TITLE_KEYS: [&str; 2] = ["lichtblickPanelTitle", "foxglovePanelTitle"];

/// The panels the mosaic of `layout` shows.
fn leaves(node: &serde_json::Value, out: &mut Vec<String>) {
    match node {
        serde_json::Value::String(s) => out.push(s.clone()),
        serde_json::Value::Object(o) => {
            for k in ["first", "second"] {
                if let Some(n) = o.get(k) {
                    leaves(n, out);
                }
            }
        }
        _ => {}
    }
}

/// Each kind's layout: every panel it configures is shown, titled in the keys both
/// clients read, with only keys both clients know; legends beside the plot or none; every
/// plotted path names a number each log of that kind carries, or the title says when the
/// plot stays empty; the verdict panel shows the running verdict.
fn check_layouts(all: &[Recorded]) {
    for kind in ["step", "reach", "climb"] {
        let file = format!("foxglove/trilimb-{kind}.layout.json");
        let layout: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(root().join(&file)).unwrap())
                .unwrap_or_else(|e| panic!("{file}: {e}"));
        let logs: Vec<&Recorded> = all.iter().filter(|r| r.layout == file).collect();
        assert!(!logs.is_empty(), "{file}: no bundled scenario of this kind");
        let mut shown = Vec::new();
        leaves(&layout["layout"], &mut shown);
        let configs = layout["configById"].as_object().unwrap();
        for (panel, cfg) in configs {
            assert!(
                shown.contains(panel),
                "{file}: {panel} is configured, not shown"
            );
            let ptype = panel.split('!').next().unwrap();
            let known = panel_keys(ptype);
            assert!(
                !known.is_empty(),
                "{file}: {panel}: a panel type the test does not know"
            );
            let title = cfg[TITLE_KEYS[0]]
                .as_str()
                .unwrap_or_else(|| panic!("{file}: {panel} has no {}", TITLE_KEYS[0]));
            assert_eq!(cfg[TITLE_KEYS[1]].as_str(), Some(title), "{file}: {panel}");
            assert!(
                cfg.get("title").is_none(),
                "{file}: {panel}: `title` is read by neither"
            );
            for key in cfg.as_object().unwrap().keys() {
                assert!(
                    known.contains(&key.as_str()) || TITLE_KEYS.contains(&key.as_str()),
                    "{file}: {panel}: key {key} is not one both clients read"
                );
            }
            if ptype != "Plot" {
                continue;
            }
            assert!(
                matches!(cfg["legendDisplay"].as_str(), Some("left" | "none")),
                "{file}: {panel}: the legend goes beside the plot or nowhere"
            );
            let values: Vec<&str> = cfg["paths"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| p["value"].as_str().unwrap())
                .chain(cfg["xAxisPath"]["value"].as_str())
                .collect();
            for r in &logs {
                let carried = values.iter().all(|value| {
                    let (topic, field) = value[1..].split_once('.').unwrap();
                    let topic = format!("/{topic}");
                    r.msgs
                        .iter()
                        .any(|m| m.topic == topic && resolves(&m.value, field))
                });
                assert!(
                    carried || title.contains("(empty: "),
                    "{file}: {panel} ('{title}') is empty on {} and does not say why",
                    r.name
                );
            }
        }
        assert_eq!(
            configs["RawMessages!verdict"]["topicPath"], "/verdict/running",
            "{file}"
        );
    }
}

#[test]
fn every_bundled_log_decodes_with_its_own_schemas_survives_a_seek_and_feeds_the_layout() {
    let mut seen = (0, 0);
    let all = recorded();
    check_layouts(&all);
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
