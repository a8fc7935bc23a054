//! The six MCAP conformance files yield exactly the records of their `.json` files
//! (foxglove/mcap `tests/conformance`), read through wormtouch's streaming record reader.

use std::collections::BTreeMap;

use mcap::records::Record;
use serde_json::{Value, json};
use wormtouch::sources::mcap_session::{DEFAULT_RECORD_LIMIT, RecordReader};

use crate::common::sample;

fn bytes(b: &[u8]) -> Vec<String> {
    b.iter().map(|x| x.to_string()).collect()
}

fn counts(m: &BTreeMap<u16, u64>) -> BTreeMap<String, String> {
    m.iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// The conformance suite's JSON form of a record (fields sorted, numbers as strings).
fn as_json(r: &Record<'_>) -> Value {
    let (ty, fields) = match r {
        Record::Header(h) => (
            "Header",
            json!([["library", h.library], ["profile", h.profile]]),
        ),
        Record::Footer(f) => (
            "Footer",
            json!([
                ["summary_crc", f.summary_crc.to_string()],
                ["summary_offset_start", f.summary_offset_start.to_string()],
                ["summary_start", f.summary_start.to_string()]
            ]),
        ),
        Record::Schema { header, data } => (
            "Schema",
            json!([
                ["data", bytes(data)],
                ["encoding", header.encoding],
                ["id", header.id.to_string()],
                ["name", header.name]
            ]),
        ),
        Record::Channel(c) => (
            "Channel",
            json!([
                ["id", c.id.to_string()],
                ["message_encoding", c.message_encoding],
                ["metadata", c.metadata],
                ["schema_id", c.schema_id.to_string()],
                ["topic", c.topic]
            ]),
        ),
        Record::Message { header, data } => (
            "Message",
            json!([
                ["channel_id", header.channel_id.to_string()],
                ["data", bytes(data)],
                ["log_time", header.log_time.to_string()],
                ["publish_time", header.publish_time.to_string()],
                ["sequence", header.sequence.to_string()]
            ]),
        ),
        Record::ChunkIndex(i) => (
            "ChunkIndex",
            json!([
                ["chunk_length", i.chunk_length.to_string()],
                ["chunk_start_offset", i.chunk_start_offset.to_string()],
                ["compressed_size", i.compressed_size.to_string()],
                ["compression", i.compression],
                ["message_end_time", i.message_end_time.to_string()],
                ["message_index_length", i.message_index_length.to_string()],
                ["message_index_offsets", counts(&i.message_index_offsets)],
                ["message_start_time", i.message_start_time.to_string()],
                ["uncompressed_size", i.uncompressed_size.to_string()]
            ]),
        ),
        Record::Attachment { header, data, .. } => (
            "Attachment",
            json!([
                ["create_time", header.create_time.to_string()],
                ["data", bytes(data)],
                ["log_time", header.log_time.to_string()],
                ["media_type", header.media_type],
                ["name", header.name]
            ]),
        ),
        Record::AttachmentIndex(i) => (
            "AttachmentIndex",
            json!([
                ["create_time", i.create_time.to_string()],
                ["data_size", i.data_size.to_string()],
                ["length", i.length.to_string()],
                ["log_time", i.log_time.to_string()],
                ["media_type", i.media_type],
                ["name", i.name],
                ["offset", i.offset.to_string()]
            ]),
        ),
        Record::Statistics(s) => (
            "Statistics",
            json!([
                ["attachment_count", s.attachment_count.to_string()],
                ["channel_count", s.channel_count.to_string()],
                ["channel_message_counts", counts(&s.channel_message_counts)],
                ["chunk_count", s.chunk_count.to_string()],
                ["message_count", s.message_count.to_string()],
                ["message_end_time", s.message_end_time.to_string()],
                ["message_start_time", s.message_start_time.to_string()],
                ["metadata_count", s.metadata_count.to_string()],
                ["schema_count", s.schema_count.to_string()]
            ]),
        ),
        Record::Metadata(m) => (
            "Metadata",
            json!([["metadata", m.metadata], ["name", m.name]]),
        ),
        Record::MetadataIndex(i) => (
            "MetadataIndex",
            json!([
                ["length", i.length.to_string()],
                ["name", i.name],
                ["offset", i.offset.to_string()]
            ]),
        ),
        Record::SummaryOffset(s) => (
            "SummaryOffset",
            json!([
                ["group_length", s.group_length.to_string()],
                ["group_opcode", s.group_opcode.to_string()],
                ["group_start", s.group_start.to_string()]
            ]),
        ),
        Record::DataEnd(d) => (
            "DataEnd",
            json!([["data_section_crc", d.data_section_crc.to_string()]]),
        ),
        other => panic!(
            "record not in the conformance vocabulary: opcode {:#x}",
            other.opcode()
        ),
    };
    json!({"type": ty, "fields": fields})
}

fn check(case: &str) {
    let expected: Value =
        serde_json::from_slice(&std::fs::read(sample(&format!("{case}.json"))).unwrap()).unwrap();
    let expected = expected["records"].as_array().unwrap().clone();
    let file = std::fs::File::open(sample(&format!("{case}.mcap"))).unwrap();
    // One byte at a time would be slow; 7-byte reads still split every record.
    struct Small(std::fs::File);
    impl std::io::Read for Small {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = buf.len().min(7);
            self.0.read(&mut buf[..n])
        }
    }
    let got: Vec<Value> = RecordReader::new(Small(file), DEFAULT_RECORD_LIMIT)
        .map(|r| r.unwrap_or_else(|e| panic!("{case}: {e}")))
        .filter(|r| !matches!(r, Record::MessageIndex(_)))
        .map(|r| as_json(&r))
        .collect();
    assert_eq!(got.len(), expected.len(), "{case}: record count");
    for (i, (g, e)) in got.iter().zip(&expected).enumerate() {
        assert_eq!(g, e, "{case}: record {i}");
    }
}

#[test]
fn ten_messages_streaming_only() {
    check("TenMessages");
}

#[test]
fn ten_messages_fully_indexed() {
    check("TenMessages-ch-chx-mx-rch-rsh-st-sum");
}

#[test]
fn ten_messages_padded_records() {
    check("TenMessages-ch-chx-mx-pad-rch-rsh-st-sum");
}

#[test]
fn one_attachment() {
    check("OneAttachment-ax-st-sum");
}

#[test]
fn one_metadata() {
    check("OneMetadata-mdx-st-sum");
}

#[test]
fn one_schemaless_message() {
    check("OneSchemalessMessage-ch-chx-mx-st-sum");
}

#[test]
fn conformance_files_are_not_sessions_and_say_why() {
    let err = wormtouch::sources::open_recording(&sample("TenMessages.mcap"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no wormtouch sample topics"), "{err}");
    assert!(err.contains("example (Example, a)"), "{err}");
}
