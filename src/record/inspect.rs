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
    /// The MCAP header's profile (omitted when the writer left it empty).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub profile: Option<String>,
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
    /// Everything before it is reported.
    pub truncated: Option<String>,
    /// Set when a record is damaged (a chunk's CRC, a length past its limit, a record that
    /// does not parse): what stopped reading. Everything before it is reported, and
    /// `trilimb inspect` exits 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damaged: Option<String>,
}

/// Sorts a reader error into the report: the end of the file cut a record short
/// (`truncated`, as when a run is killed), or a record is damaged. `in_cut`: the error
/// arose inside the file's last record, which runs past the end of the file (see
/// [`cut_record`]): that is the chunk the writer was writing when it stopped, so the file
/// is unfinished, not damaged, whatever the reader makes of the chunk's partial data.
fn stop(
    e: mcap::McapError,
    in_cut: bool,
    truncated: &mut Option<String>,
    damaged: &mut Option<String>,
) {
    match e {
        mcap::McapError::UnexpectedEof => {
            truncated.get_or_insert(e.to_string());
        }
        _ if in_cut => {
            truncated.get_or_insert(
                "the file ends inside a record the writer had not finished (the run was stopped while writing it); every record before it is whole"
                    .to_string(),
            );
        }
        _ => {
            damaged.get_or_insert(e.to_string());
        }
    }
}

/// The offset of the top-level record that runs past the end of `bytes`, if one does (a
/// killed run's last chunk: its length is written once it is done, u64::MAX until then).
/// Walks the records' opcode and length fields only.
pub fn cut_record(bytes: &[u8]) -> Option<usize> {
    let mut off = mcap::MAGIC.len();
    while off < bytes.len() {
        let Some(len) = bytes.get(off + 1..off + 9) else {
            return Some(off);
        };
        let len = u64::from_le_bytes(len.try_into().ok()?);
        match (off as u64 + 9).checked_add(len) {
            Some(end) if end <= bytes.len() as u64 => off = end as usize,
            _ => return Some(off),
        }
        // The footer's closing magic is not a record: a finished file ends here.
        if bytes.len() - off == mcap::MAGIC.len() && bytes[off..].starts_with(mcap::MAGIC) {
            return None;
        }
    }
    None
}

/// Largest log `inspect` reads (bytes): the whole file is held in memory.
pub const MAX_LOG_BYTES: u64 = 1 << 30;

/// Largest record, and largest chunk once decompressed, `inspect` accepts (bytes). A
/// chunk's header states its uncompressed size, and a damaged header can state anything:
/// the reader checks this bound before it allocates (trilimb writes 256 kB chunks).
pub const MAX_RECORD_BYTES: usize = 64 << 20;

/// Reads `path` as a trilimb MCAP log. Err: the file cannot be read, is not a regular
/// file, is larger than [`MAX_LOG_BYTES`] or is not an MCAP file (checked on its first
/// bytes, before the rest is read).
pub fn inspect(path: &Path) -> Result<InspectReport, String> {
    check_head(path)?;
    let bytes = crate::error::read_bytes(path, MAX_LOG_BYTES).map_err(|e| e.to_string())?;
    inspect_bytes(&path.display().to_string(), &bytes)
}

/// Whether `bytes` (the first bytes of a file of `file_len` bytes) start as an MCAP log
/// does: the magic, then a Header record (opcode 0x01) no longer than the file. Err says
/// what is wrong, for a message about `file`.
pub fn head_ok(file: &str, bytes: &[u8], file_len: u64) -> Result<(), String> {
    let m = mcap::MAGIC.len();
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(format!(
            "{file}: not an MCAP file (no MCAP magic at the start)"
        ));
    }
    let (Some(&op), Some(len)) = (bytes.get(m), bytes.get(m + 1..m + 9)) else {
        return Err(format!(
            "{file}: not an MCAP file (it ends after the magic)"
        ));
    };
    let len = u64::from_le_bytes(len.try_into().unwrap_or([0xff; 8]));
    if op != 0x01 || len > file_len {
        return Err(format!(
            "{file}: not an MCAP file (the magic is not followed by a header record)"
        ));
    }
    Ok(())
}

/// [`head_ok`] on the first bytes of `path`, read without reading the rest (a 1 GiB file of
/// the magic and zeros is refused at once). A folder, device or FIFO is refused by
/// [`crate::error::read_bytes`]'s checks first.
pub fn check_head(path: &Path) -> Result<(), String> {
    use std::io::Read;
    let name = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| format!("{name}: {e}"))?;
    if !meta.is_file() {
        // read_bytes says what it is.
        return crate::error::read_bytes(path, 0)
            .map(|_| ())
            .map_err(|e| e.to_string());
    }
    let mut head = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(17).read_to_end(&mut head))
        .map_err(|e| format!("{name}: {e}"))?;
    head_ok(&name, &head, meta.len())
}

/// s of a log time in ns (a division, so that 29.88 s prints as 29.88).
fn seconds(ns: u64) -> f64 {
    ns as f64 / 1e9
}

/// [`inspect`] on the bytes of a file named `file`.
pub fn inspect_bytes(file: &str, bytes: &[u8]) -> Result<InspectReport, String> {
    head_ok(file, bytes, bytes.len() as u64)?;
    let mut profile = String::new();
    let mut library = String::new();
    let mut metadata = BTreeMap::new();
    let mut attachments = Vec::new();
    let mut chunks = 0u64;
    let mut truncated = None;
    let mut damaged = None;
    let cut = cut_record(bytes);
    // Top-level records, chunks not opened (the mcap reader bounds every length by the
    // file's size here).
    for rec in mcap::read::LinearReader::new(bytes)
        .map_err(|e| format!("{file}: not an MCAP file: {e}"))?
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
                // This pass reads whole records (it knows no offsets): a length past the
                // end of the file is the cut record.
                let in_cut = cut.is_some()
                    && matches!(e, mcap::McapError::RecordTooLarge { len, .. } if len > bytes.len() as u64);
                stop(e, in_cut, &mut truncated, &mut damaged);
                break;
            }
        }
    }
    let summary = mcap::read::Summary::read(bytes).ok().flatten();
    let mut per: BTreeMap<u16, ChannelReport> = BTreeMap::new();
    let mut verdict = None;
    let mut messages = 0u64;
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    // Each schema's encoding and data, to decode the verdict with.
    let mut full: BTreeMap<u16, (String, Vec<u8>)> = BTreeMap::new();
    let mut known: BTreeMap<u16, (String, String, u16)> = BTreeMap::new();
    let on_message = |per: &mut BTreeMap<u16, ChannelReport>,
                      known: &BTreeMap<u16, (String, String, u16)>,
                      schemas: &BTreeMap<u16, String>,
                      channel: u16,
                      log_time: u64| {
        let (topic, encoding, schema) = known.get(&channel)?;
        let t = seconds(log_time);
        let c = per.entry(channel).or_insert_with(|| ChannelReport {
            topic: topic.clone(),
            schema: schemas.get(schema).cloned().unwrap_or_default(),
            encoding: encoding.clone(),
            messages: 0,
            first: None,
            last: None,
        });
        c.messages += 1;
        c.first.get_or_insert(t);
        c.last = Some(t);
        Some(c.topic.clone())
    };
    // Every record, chunks decompressed, each length and each chunk's uncompressed size
    // checked against MAX_RECORD_BYTES before anything is allocated for it.
    let mut reader = mcap::sans_io::LinearReader::new_with_options(
        mcap::sans_io::LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(MAX_RECORD_BYTES),
    );
    let mut rest = bytes;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(mcap::sans_io::LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            Ok(mcap::sans_io::LinearReadEvent::Record { data, opcode }) => {
                match mcap::parse_record(opcode, data) {
                    Ok(mcap::records::Record::Schema { header, data }) => {
                        full.insert(header.id, (header.encoding.clone(), data.to_vec()));
                        schemas.insert(header.id, header.name);
                    }
                    Ok(mcap::records::Record::Channel(c)) => {
                        known.insert(c.id, (c.topic, c.message_encoding, c.schema_id));
                    }
                    Ok(mcap::records::Record::Message { header, data }) => {
                        messages += 1;
                        let topic = on_message(
                            &mut per,
                            &known,
                            &schemas,
                            header.channel_id,
                            header.log_time,
                        );
                        if topic.as_deref() == Some(super::topic::VERDICT) {
                            // Decoded with the channel's own schema, as a client does.
                            verdict = known
                                .get(&header.channel_id)
                                .and_then(|(_, _, sid)| {
                                    let (enc, bytes) = full.get(sid)?;
                                    let name = schemas.get(sid)?;
                                    super::decode::descriptor(name, enc, bytes).ok()
                                })
                                .and_then(|d| super::decode::to_json(&d, &data).ok());
                        }
                    }
                    Ok(_) => {}
                    Err(e) => {
                        let in_cut = cut.is_some_and(|c| bytes.len() - rest.len() > c);
                        stop(e, in_cut, &mut truncated, &mut damaged);
                        break;
                    }
                }
            }
            Err(e) => {
                let in_cut = cut.is_some_and(|c| bytes.len() - rest.len() > c);
                stop(e, in_cut, &mut truncated, &mut damaged);
                break;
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
        file: file.to_string(),
        bytes: bytes.len() as u64,
        profile: Some(profile).filter(|p| !p.is_empty()),
        library,
        finished: summary.is_some(),
        messages,
        chunks,
        channels,
        metadata,
        attachments,
        verdict,
        truncated,
        damaged,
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
        if let Some(t) = &self.damaged {
            writeln!(f, "DAMAGED: {t}")?;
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
                        "  {:<6} {} {} (expected {})",
                        if c["passed"].as_bool() == Some(true) {
                            "[ok]"
                        } else {
                            "[FAIL]"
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
