//! `trilimb inspect LOG`: what a recording holds, read back with the mcap crate.

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ChannelReport {
    pub topic: String,
    pub schema: String,
    pub encoding: String,
    pub messages: u64,
    /// s of simulated time
    pub first: Option<f64>,
    pub last: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct InspectReport {
    pub file: String,
    pub bytes: u64,
    pub profile: String,
    pub library: String,
    /// Whether the summary section (written when the run finishes) is present.
    pub finished: bool,
    pub messages: u64,
    pub chunks: u64,
    pub channels: Vec<ChannelReport>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub attachments: Vec<(String, String, u64)>,
    /// The `/verdict` message, if the run wrote one.
    pub verdict: Option<serde_json::Value>,
    /// Set when the file ends early (e.g. the process was killed): what stopped reading.
    pub truncated: Option<String>,
}

/// Reads `path` as a trilimb MCAP log.
pub fn inspect(path: &Path) -> Result<InspectReport, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(format!(
            "{}: not an MCAP file (no MCAP magic at the start)",
            path.display()
        ));
    }
    let mut profile = String::new();
    let mut library = String::new();
    let mut metadata = BTreeMap::new();
    let mut attachments = Vec::new();
    let mut chunks = 0u64;
    let mut truncated = None;
    for rec in mcap::read::LinearReader::new(&bytes)
        .map_err(|e| format!("{}: not an MCAP file: {e}", path.display()))?
    {
        match rec {
            Ok(mcap::records::Record::Header(h)) => {
                profile = h.profile;
                library = h.library;
            }
            Ok(mcap::records::Record::Metadata(m)) => {
                metadata.insert(m.name, m.metadata);
            }
            Ok(mcap::records::Record::Attachment { header, data, .. }) => {
                attachments.push((header.name, header.media_type, data.len() as u64))
            }
            Ok(mcap::records::Record::Chunk { .. }) => chunks += 1,
            Ok(_) => {}
            Err(e) => {
                truncated = Some(e.to_string());
                break;
            }
        }
    }
    let summary = mcap::read::Summary::read(&bytes).ok().flatten();
    let mut per: BTreeMap<u16, ChannelReport> = BTreeMap::new();
    let mut verdict = None;
    let mut messages = 0u64;
    if let Ok(stream) = mcap::MessageStream::new(&bytes) {
        for m in stream {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    truncated.get_or_insert(e.to_string());
                    break;
                }
            };
            messages += 1;
            let t = m.log_time as f64 * 1e-9;
            let c = per.entry(m.channel.id).or_insert_with(|| ChannelReport {
                topic: m.channel.topic.clone(),
                schema: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                encoding: m.channel.message_encoding.clone(),
                messages: 0,
                first: None,
                last: None,
            });
            c.messages += 1;
            c.first.get_or_insert(t);
            c.last = Some(t);
            if m.channel.topic == super::topic::VERDICT {
                verdict = m.channel.schema.as_ref().and_then(|s| {
                    let d = super::decode::descriptor(&s.name, &s.encoding, &s.data).ok()?;
                    super::decode::to_json(&d, &m.data).ok()
                });
            }
        }
    }
    if let Some(s) = &summary {
        for (id, ch) in &s.channels {
            per.entry(*id).or_insert_with(|| ChannelReport {
                topic: ch.topic.clone(),
                schema: ch
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                encoding: ch.message_encoding.clone(),
                messages: 0,
                first: None,
                last: None,
            });
        }
    }
    let mut channels: Vec<ChannelReport> = per.into_values().collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    Ok(InspectReport {
        file: path.display().to_string(),
        bytes: bytes.len() as u64,
        profile,
        library,
        finished: summary.is_some(),
        messages,
        chunks,
        channels,
        metadata,
        attachments,
        verdict,
        truncated,
    })
}

impl std::fmt::Display for InspectReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}: {} bytes, library '{}', {} messages in {} chunks, {}",
            self.file,
            self.bytes,
            self.library,
            self.messages,
            self.chunks,
            if self.finished {
                "finished (summary present)"
            } else {
                "NOT finished (no summary)"
            }
        )?;
        if let Some(t) = &self.truncated {
            writeln!(f, "truncated: {t}")?;
        }
        writeln!(f, "channels:")?;
        for c in &self.channels {
            let range = match (c.first, c.last) {
                (Some(a), Some(b)) => format!("{a:.3} .. {b:.3} s"),
                _ => "-".into(),
            };
            writeln!(
                f,
                "  {:<20} {:<26} {:>7} msgs  {}",
                c.topic, c.schema, c.messages, range
            )?;
        }
        for (name, m) in &self.metadata {
            writeln!(f, "metadata '{name}':")?;
            for (k, v) in m {
                writeln!(f, "  {k} = {v}")?;
            }
        }
        writeln!(f, "attachments:")?;
        for (n, t, l) in &self.attachments {
            writeln!(f, "  {n} ({t}, {l} bytes)")?;
        }
        match &self.verdict {
            Some(v) => {
                writeln!(
                    f,
                    "verdict: {}",
                    v.get("status").and_then(|s| s.as_str()).unwrap_or("?")
                )?;
                for c in v
                    .get("criteria")
                    .and_then(|c| c.as_array())
                    .into_iter()
                    .flatten()
                {
                    writeln!(
                        f,
                        "  [{}] {} {} (expected {})",
                        if c["passed"].as_bool() == Some(true) {
                            "ok"
                        } else {
                            "FAIL"
                        },
                        c["name"].as_str().unwrap_or(""),
                        c["measured"].as_str().unwrap_or(""),
                        c["expected"].as_str().unwrap_or("")
                    )?;
                }
                Ok(())
            }
            None => writeln!(f, "verdict: none recorded"),
        }
    }
}
