//! Helpers shared by the integration tests that drive the real binary.
#![allow(dead_code)]

use std::path::PathBuf;

/// The `trilimb` binary under test.
pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_trilimb")
}

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The files of the repository folder `dir` whose name ends in `.ext`, sorted.
pub fn files_with(dir: &str, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    v.sort();
    v
}

/// Every Markdown file of the book, the README and the changelog.
pub fn book_pages() -> Vec<PathBuf> {
    let mut pages = vec![root().join("README.md"), root().join("CHANGELOG.md")];
    let mut stack = vec![root().join("docs")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "md") {
                pages.push(p);
            }
        }
    }
    pages.sort();
    pages
}

/// A fresh temporary folder for one test (`group` and `name` keep tests apart).
pub fn tmp(group: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trilimb-{group}-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `seeds` of a scenario on two threads, results in seed order.
pub fn run_seeds(
    m: &trilimb::model::RobotModel,
    sc: &trilimb::scenario::Scenario,
    seeds: &[u64],
) -> Vec<trilimb::run::RunResult> {
    use trilimb::run::{run, RunOptions};
    let mut out: Vec<Option<trilimb::run::RunResult>> = (0..seeds.len()).map(|_| None).collect();
    std::thread::scope(|s| {
        for (chunk, slots) in seeds
            .chunks(seeds.len().div_ceil(2))
            .zip(out.chunks_mut(seeds.len().div_ceil(2)))
        {
            s.spawn(move || {
                for (seed, slot) in chunk.iter().zip(slots.iter_mut()) {
                    let opts = RunOptions {
                        seed: Some(*seed),
                        ..RunOptions::default()
                    };
                    *slot = Some(run(m, sc, &opts));
                }
            });
        }
    });
    out.into_iter().map(|r| r.expect("ran")).collect()
}

/// The simulated times of a run's events that `want` picks, in order.
pub fn event_times(
    r: &trilimb::run::RunResult,
    want: impl Fn(&trilimb::run::EventKind) -> bool,
) -> Vec<f64> {
    r.events
        .iter()
        .filter(|e| want(&e.kind))
        .map(|e| e.time)
        .collect()
}

/// Starts `cmd` with its output captured, sends it SIGINT after `ms` milliseconds and
/// waits for it.
pub fn interrupt_after(cmd: &mut std::process::Command, ms: u64) -> std::process::Output {
    let child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(ms));
    assert!(std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    child.wait_with_output().unwrap()
}

/// One message of a log, decoded the way a client does it: the channel's schema (a
/// protobuf FileDescriptorSet) parsed with prost-reflect, the message decoded with it (no
/// unknown fields anywhere), then shown as JSON (protobuf field names, defaults written).
pub struct Decoded {
    pub topic: String,
    pub schema_name: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub value: serde_json::Value,
}

fn no_unknown_fields(m: &prost_reflect::DynamicMessage, topic: &str) {
    assert_eq!(
        m.unknown_fields().count(),
        0,
        "{topic}: {} has fields its schema does not declare",
        prost_reflect::ReflectMessage::descriptor(m).full_name()
    );
    for (_, v) in m.fields() {
        let items: Vec<&prost_reflect::Value> = match v {
            prost_reflect::Value::List(l) => l.iter().collect(),
            other => vec![other],
        };
        for i in items {
            if let prost_reflect::Value::Message(inner) = i {
                no_unknown_fields(inner, topic);
            }
        }
    }
}

/// Every message of a finished or cut-short log, decoded (panics on any that does not
/// decode with its channel's schema).
pub fn decode_log(bytes: &[u8]) -> Vec<Decoded> {
    use std::collections::HashMap;
    let mut descs: HashMap<u16, prost_reflect::MessageDescriptor> = HashMap::new();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        let Ok(m) = m else { break };
        let s = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(s.encoding, "protobuf", "{}", m.channel.topic);
        assert_eq!(
            m.channel.message_encoding, "protobuf",
            "{}",
            m.channel.topic
        );
        let desc = descs
            .entry(m.channel.id)
            .or_insert_with(|| {
                let pool =
                    prost_reflect::DescriptorPool::decode(s.data.as_ref()).unwrap_or_else(|e| {
                        panic!("{}: schema {} does not parse: {e}", m.channel.topic, s.name)
                    });
                pool.get_message_by_name(&s.name).unwrap_or_else(|| {
                    panic!(
                        "{}: schema {} has no message {}",
                        m.channel.topic, s.name, s.name
                    )
                })
            })
            .clone();
        let msg =
            prost_reflect::DynamicMessage::decode(desc, m.data.as_ref()).unwrap_or_else(|e| {
                panic!(
                    "{} at {}: does not decode: {e}",
                    m.channel.topic, m.log_time
                )
            });
        no_unknown_fields(&msg, &m.channel.topic);
        let options = prost_reflect::SerializeOptions::new()
            .use_proto_field_name(true)
            .skip_default_fields(false)
            .stringify_64_bit_integers(false);
        let value = msg
            .serialize_with_options(serde_json::value::Serializer, &options)
            .unwrap();
        out.push(Decoded {
            topic: m.channel.topic.clone(),
            schema_name: s.name.clone(),
            log_time: m.log_time,
            publish_time: m.publish_time,
            value,
        });
    }
    out
}

/// The decoded messages of one topic.
pub fn on<'a>(msgs: &'a [Decoded], topic: &str) -> Vec<&'a serde_json::Value> {
    msgs.iter()
        .filter(|m| m.topic == topic)
        .map(|m| &m.value)
        .collect()
}

/// Runs `args` under a shell whose file-size limit is `kib` KiB with SIGXFSZ ignored: a
/// write past the limit fails with EFBIG, as on a full disk (which needs root to stage).
#[cfg(unix)]
pub fn with_file_limit(dir: &std::path::Path, kib: u32, args: &[&str]) -> std::process::Output {
    let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
    std::process::Command::new("bash")
        .current_dir(dir)
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f {kib}; exec '{}' {}",
            bin(),
            quoted.join(" ")
        ))
        .output()
        .unwrap()
}

/// Runs `cmd` (stdin closed, output captured), killing it if it has not finished after
/// `limit`; None when it hung.
pub fn output_within(
    cmd: &mut std::process::Command,
    limit: std::time::Duration,
) -> Option<std::process::Output> {
    use std::process::Stdio;
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return Some(child.wait_with_output().unwrap());
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}
