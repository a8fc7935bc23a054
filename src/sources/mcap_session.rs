//! MCAP sessions: wormtouch's recording layout, written and read.
//!
//! A session is one MCAP file (`recordings/README.md` has the layout for other tools):
//! one topic per trace (`/command`, `/photodiode`, `/current`, `/voltage`), each message a
//! protobuf [`SampleBlock`] of consecutive samples in SI units with the schema embedded as
//! a `FileDescriptorSet`; sweep starts as [`SweepMarker`]s on `/sweeps`; metadata records
//! for the session, the rig calibration, each cell and each series; the protocol and scene
//! as attachments. Log time is device time, ns.
//!
//! * [`SessionWriter`] streams a session crash-safely (the live recorder);
//!   [`write_recording`] writes a whole [`Recording`](crate::sources::Recording).
//! * [`read_session`] reads a file into a `Recording`, recovering a file cut off mid-write.
//! * [`IndexedSession`] seeks by device time through the chunk index.
//! * [`RecordReader`] streams raw MCAP records in bounded memory (also the conformance
//!   reader of the tests).

mod chunk;
mod error;
mod index;
mod layout;
mod lazy;
mod reader;
mod rebuilt;
mod records;
mod schema;
mod writer;

pub use chunk::ChunkError;
pub use error::{SessionError, SessionErrorKind};
pub use index::{IndexedSession, IndexedTrace};
pub use layout::{
    CELL_KEY_PREFIX, CELL_RECORD, CellInfo, GAP_RECORD, GapMark, LAYOUT_VERSION,
    PROTOCOL_ATTACHMENT_PREFIX, RIG_KEY_PREFIX, RIG_RECORD, SCENE_ATTACHMENT, SERIES_RECORD,
    SESSION_RECORD, SWEEP_TOPIC, SeriesInfo, SessionAttachment, SessionCompression, SessionInfo,
    SweepMark, TOML_MEDIA_TYPE, TraceSpec, default_unit, kind_name, kind_topic, parse_kind,
    rig_from_map, rig_map,
};
pub use lazy::LazySession;
pub use reader::{TimedBlock, read_session, read_session_bytes};
pub use records::{DEFAULT_RECORD_LIMIT, READ_STEP, RecordError, RecordFault, RecordReader};
pub use schema::{
    PROTO_FILE, SAMPLE_BLOCK_SCHEMA, SWEEP_MARKER_SCHEMA, SampleBlock, SweepMarker,
    descriptor_set_bytes, file_descriptor,
};
pub use writer::{
    CHUNK_MAX_BYTES, CHUNK_SPAN_NS, RECORDING_BLOCK_SAMPLES, SessionWriter, WriteSummary,
    write_recording,
};
