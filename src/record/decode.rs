//! Reading a log back the way a client does: each channel's schema (a protobuf
//! `FileDescriptorSet`) is parsed with prost-reflect and every message decoded with it, so
//! `inspect` and `report` read any trilimb log by what it says about itself.

use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, SerializeOptions};
use std::collections::HashMap;

/// The message type of a protobuf schema record.
pub fn descriptor(
    schema_name: &str,
    encoding: &str,
    data: &[u8],
) -> Result<MessageDescriptor, String> {
    if encoding != "protobuf" {
        return Err(format!(
            "schema {schema_name}: encoding {encoding}, not protobuf"
        ));
    }
    let pool = DescriptorPool::decode(data)
        .map_err(|e| format!("schema {schema_name}: not a FileDescriptorSet: {e}"))?;
    pool.get_message_by_name(schema_name)
        .ok_or_else(|| format!("schema {schema_name}: the descriptor set has no such message"))
}

/// One message as JSON: protobuf field names, default values written, enums by name,
/// 64-bit integers as numbers.
pub fn to_json(desc: &MessageDescriptor, data: &[u8]) -> Result<serde_json::Value, String> {
    let m = DynamicMessage::decode(desc.clone(), data)
        .map_err(|e| format!("{}: {e}", desc.full_name()))?;
    let options = SerializeOptions::new()
        .use_proto_field_name(true)
        .skip_default_fields(false)
        .stringify_64_bit_integers(false);
    m.serialize_with_options(serde_json::value::Serializer, &options)
        .map_err(|e| format!("{}: {e}", desc.full_name()))
}

/// A decoded message: topic, log time (s), content.
#[derive(Debug, Clone)]
pub struct Decoded {
    pub topic: String,
    pub time: f64,
    pub value: serde_json::Value,
}

/// Every message of `topics` (all when empty) in log order, decoded. A file cut short
/// (a killed run) is read up to its last complete chunk.
pub fn read(bytes: &[u8], topics: &[&str]) -> Result<Vec<Decoded>, String> {
    let mut descs: HashMap<u16, MessageDescriptor> = HashMap::new();
    let mut out = Vec::new();
    let stream = mcap::MessageStream::new(bytes).map_err(|e| format!("not an MCAP file: {e}"))?;
    for m in stream {
        let Ok(m) = m else { break };
        if !topics.is_empty() && !topics.contains(&m.channel.topic.as_str()) {
            continue;
        }
        let desc = match descs.get(&m.channel.id) {
            Some(d) => d.clone(),
            None => {
                let s = m
                    .channel
                    .schema
                    .as_ref()
                    .ok_or_else(|| format!("{}: channel without a schema", m.channel.topic))?;
                let d = descriptor(&s.name, &s.encoding, &s.data)?;
                descs.insert(m.channel.id, d.clone());
                d
            }
        };
        out.push(Decoded {
            topic: m.channel.topic.clone(),
            time: m.log_time as f64 * 1e-9,
            value: to_json(&desc, &m.data)?,
        });
    }
    Ok(out)
}
