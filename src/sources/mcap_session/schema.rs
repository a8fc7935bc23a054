//! The protobuf messages of the session layout and the schema embedded for them.
//!
//! Two message types, both in package `wormtouch` (file `wormtouch/session.proto`):
//!
//! ```proto
//! syntax = "proto3";
//! package wormtouch;
//! message SampleBlock {
//!   uint64 t0_ns = 1;                 // device time of the first sample, ns
//!   uint64 dt_ns = 2;                 // sample interval, ns (rounded)
//!   repeated double samples = 3;      // values in the channel's SI unit (packed)
//!   double sample_interval_s = 4;     // exact sample interval, s (0: use dt_ns)
//! }
//! message SweepMarker {
//!   uint32 group = 1;                 // cell index, from 0
//!   uint32 series = 2;                // series index within the cell, from 0
//!   uint32 sweep = 3;                 // sweep index within the series, from 0
//!   string label = 4;
//!   uint64 start_ns = 5;              // device time of the sweep start, ns
//!   uint64 end_ns = 6;                // device time just after its last sample (0: open)
//! }
//! ```
//!
//! The schema data of each MCAP schema record is a serialized
//! `google.protobuf.FileDescriptorSet` holding that file, built here with `prost-types`
//! (no `protoc`), which is what the official readers (Python `mcap-protobuf-support`,
//! Foxglove, PlotJuggler) need to decode the messages.

use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

/// Full name of the sample-block message (the MCAP schema name).
pub const SAMPLE_BLOCK_SCHEMA: &str = "wormtouch.SampleBlock";
/// Full name of the sweep-marker message (the MCAP schema name).
pub const SWEEP_MARKER_SCHEMA: &str = "wormtouch.SweepMarker";
/// Message and schema encoding of every wormtouch channel.
pub const PROTOBUF: &str = "protobuf";
/// Name of the `.proto` file inside the descriptor set.
pub const PROTO_FILE: &str = "wormtouch/session.proto";

/// One block of consecutive samples of one trace (topic).
#[derive(Clone, PartialEq, prost::Message)]
pub struct SampleBlock {
    /// Device time of the first sample, ns.
    #[prost(uint64, tag = "1")]
    pub t0_ns: u64,
    /// Sample interval, ns (rounded to the nearest ns).
    #[prost(uint64, tag = "2")]
    pub dt_ns: u64,
    /// The samples, in the unit named by the channel's `unit` metadata (SI: A or V).
    #[prost(double, repeated, tag = "3")]
    pub samples: Vec<f64>,
    /// The exact sample interval, s; 0 when only `dt_ns` is known.
    #[prost(double, tag = "4")]
    pub sample_interval_s: f64,
}

impl SampleBlock {
    /// The sample interval in seconds: `sample_interval_s` when set, else `dt_ns`.
    pub fn interval_s(&self) -> f64 {
        if self.sample_interval_s > 0.0 && self.sample_interval_s.is_finite() {
            self.sample_interval_s
        } else {
            self.dt_ns as f64 / 1e9
        }
    }
}

/// The start of one sweep, on its own topic.
#[derive(Clone, PartialEq, prost::Message)]
pub struct SweepMarker {
    /// Group (cell) index, from 0.
    #[prost(uint32, tag = "1")]
    pub group: u32,
    /// Series index within the group, from 0.
    #[prost(uint32, tag = "2")]
    pub series: u32,
    /// Sweep index within the series, from 0.
    #[prost(uint32, tag = "3")]
    pub sweep: u32,
    /// Sweep label (e.g. `sweep 3`).
    #[prost(string, tag = "4")]
    pub label: String,
    /// Device time of the sweep start, ns.
    #[prost(uint64, tag = "5")]
    pub start_ns: u64,
    /// Device time just after the sweep's last sample, ns; 0 = until the next marker.
    #[prost(uint64, tag = "6")]
    pub end_ns: u64,
}

fn field(name: &str, json: &str, number: i32, label: Label, ty: Type) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.to_string()),
        number: Some(number),
        label: Some(label as i32),
        r#type: Some(ty as i32),
        json_name: Some(json.to_string()),
        ..Default::default()
    }
}

/// The `wormtouch/session.proto` file descriptor (both messages).
pub fn file_descriptor() -> FileDescriptorProto {
    let opt = Label::Optional;
    let sample_block = DescriptorProto {
        name: Some("SampleBlock".to_string()),
        field: vec![
            field("t0_ns", "t0Ns", 1, opt, Type::Uint64),
            field("dt_ns", "dtNs", 2, opt, Type::Uint64),
            field("samples", "samples", 3, Label::Repeated, Type::Double),
            field("sample_interval_s", "sampleIntervalS", 4, opt, Type::Double),
        ],
        ..Default::default()
    };
    let sweep_marker = DescriptorProto {
        name: Some("SweepMarker".to_string()),
        field: vec![
            field("group", "group", 1, opt, Type::Uint32),
            field("series", "series", 2, opt, Type::Uint32),
            field("sweep", "sweep", 3, opt, Type::Uint32),
            field("label", "label", 4, opt, Type::String),
            field("start_ns", "startNs", 5, opt, Type::Uint64),
            field("end_ns", "endNs", 6, opt, Type::Uint64),
        ],
        ..Default::default()
    };
    FileDescriptorProto {
        name: Some(PROTO_FILE.to_string()),
        package: Some("wormtouch".to_string()),
        message_type: vec![sample_block, sweep_marker],
        syntax: Some("proto3".to_string()),
        ..Default::default()
    }
}

/// The serialized `FileDescriptorSet` stored as the data of both schema records.
pub fn descriptor_set_bytes() -> Vec<u8> {
    FileDescriptorSet {
        file: vec![file_descriptor()],
    }
    .encode_to_vec()
}

/// Checks that a schema's descriptor set declares `full_name` with the fields wormtouch
/// decodes (number and type), so a file written from a different `.proto` is refused
/// instead of misread. Returns what differs.
pub fn check_descriptor(data: &[u8], full_name: &str) -> Result<(), String> {
    let set = FileDescriptorSet::decode(data)
        .map_err(|e| format!("schema data is not a FileDescriptorSet: {e}"))?;
    let expected = file_descriptor();
    let short = full_name.rsplit('.').next().unwrap_or(full_name);
    let want = expected
        .message_type
        .iter()
        .find(|m| m.name() == short)
        .ok_or_else(|| format!("wormtouch has no message {full_name}"))?;
    let found = set
        .file
        .iter()
        .filter(|f| f.package() == "wormtouch")
        .flat_map(|f| f.message_type.iter())
        .find(|m| m.name() == short)
        .ok_or_else(|| format!("descriptor set does not define {full_name}"))?;
    for wf in &want.field {
        let Some(ff) = found.field.iter().find(|f| f.number() == wf.number()) else {
            // Proto3 fields may be left out of a schema only if unused; require the
            // ones that carry data.
            if wf.number() == 4 && short == "SampleBlock" {
                continue;
            }
            return Err(format!(
                "{full_name}: field {} ({}) missing",
                wf.number(),
                wf.name()
            ));
        };
        if ff.r#type() != wf.r#type()
            || (ff.label() == Label::Repeated) != (wf.label() == Label::Repeated)
        {
            return Err(format!(
                "{full_name}: field {} is {:?} {:?}, expected {:?} {:?}",
                wf.number(),
                ff.label(),
                ff.r#type(),
                wf.label(),
                wf.r#type()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_block_wire_format_is_packed_doubles() {
        // Hand-encoded proto3: field 1 varint 5, field 3 packed (wire type 2) two doubles.
        let block = SampleBlock {
            t0_ns: 5,
            dt_ns: 0,
            samples: vec![1.0, -2.5],
            sample_interval_s: 0.0,
        };
        let mut expected = vec![0x08, 0x05, 0x1a, 16];
        expected.extend_from_slice(&1.0f64.to_le_bytes());
        expected.extend_from_slice(&(-2.5f64).to_le_bytes());
        assert_eq!(block.encode_to_vec(), expected);
    }

    #[test]
    fn own_descriptor_passes_its_check_and_a_changed_one_fails() {
        let bytes = descriptor_set_bytes();
        check_descriptor(&bytes, SAMPLE_BLOCK_SCHEMA).unwrap();
        check_descriptor(&bytes, SWEEP_MARKER_SCHEMA).unwrap();
        let mut fd = file_descriptor();
        fd.message_type[0].field[2].r#type = Some(Type::Float as i32);
        let bad = FileDescriptorSet { file: vec![fd] }.encode_to_vec();
        let err = check_descriptor(&bad, SAMPLE_BLOCK_SCHEMA).unwrap_err();
        assert!(err.contains("field 3"), "{err}");
        assert!(check_descriptor(b"\xff\xff", SAMPLE_BLOCK_SCHEMA).is_err());
    }
}
