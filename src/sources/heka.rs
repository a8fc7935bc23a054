//! HEKA Patchmaster `.dat` bundles, read directly.
//!
//! A bundle (`DAT2`) is a 256-byte header ([`bundle`]) naming its sub-files: the raw
//! samples (`.dat` item), the pulsed tree `.pul` (groups → series → sweeps → traces; [`pul`]),
//! the stimulus tree `.pgf` ([`pgf`]) and, from PatchMaster v2x90.3 on, the amplifier tree
//! `.amp` ([`amp`]). All trees share one format ([`tree`]); every record kind is a view over
//! its bytes with named offsets ([`bytes::Record`]), in the byte order decided once per tree.
//! [`read_bundle`] turns a bundle into a [`Recording`]; the field choices (series resistance
//! = 1/G-series, C-slow, holding, trace kinds, the zero level, the rebuilt command) are
//! documented on [`read_bundle`] and in `docs/patchmaster.md`.
//!
//! Layouts and the disagreements between readers are collected, with sources, in
//! `shared/reference/heka-format.md`.

pub mod amp;
pub mod bundle;
pub mod bytes;
pub mod pgf;
pub mod pul;
mod recording;
pub mod samples;
pub mod tree;

use std::path::Path;

pub use bytes::ByteOrder;
pub use pgf::{RebuildError, StimChannel, StimSegment, Stimulation};
pub use recording::{guess_trace_kind, read_bundle, sample_storage, stimulations};
pub use samples::DataFormat;

use super::Recording;

/// What is wrong with a bundle, without the file name (see [`HekaError`]).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The file has no bytes.
    #[error("file is empty (0 bytes)")]
    Empty,
    /// The first bytes are not a bundle signature.
    #[error(
        "byte 0: signature {found:?} is not a bundled Patchmaster file (expected \"DAT2\"; \
         \"DAT1\"/\"DATA\" files keep their trees in separate .pul/.pgf files: re-save them \
         as a bundle in PatchMaster)"
    )]
    Signature {
        /// The bytes found, as text.
        found: String,
    },
    /// Fewer bytes than a structure needs.
    #[error("{at}: needs {needed} bytes at byte {offset}, {remaining} bytes remain")]
    Truncated {
        /// Where (tree path or header).
        at: String,
        /// Absolute byte offset.
        offset: usize,
        /// Bytes needed.
        needed: usize,
        /// Bytes left in the sub-file.
        remaining: usize,
    },
    /// A bundle item does not fit in the file.
    #[error("bundle item {extension}: bytes {start}..{} lie outside the file ({file_len} bytes)", start + length)]
    ItemOutOfFile {
        /// Its extension.
        extension: String,
        /// Claimed start.
        start: usize,
        /// Claimed length.
        length: usize,
        /// Actual file length.
        file_len: usize,
    },
    /// A sub-file the reader needs is not in the bundle.
    #[error("the bundle has no {0} item")]
    MissingItem(&'static str),
    /// A tree does not start with the tree magic.
    #[error(
        "{tree}: bytes {found:?} at byte {offset} are not the tree magic (\"Tree\" or \"eerT\")"
    )]
    BadTreeMagic {
        /// Which tree.
        tree: &'static str,
        /// Absolute offset of the tree.
        offset: usize,
        /// The four bytes found.
        found: [u8; 4],
    },
    /// A record claims more children than the remaining bytes can hold.
    #[error(
        "{at}: claims {count} children, which need at least {needed} bytes; {remaining} bytes remain"
    )]
    TooManyChildren {
        /// Tree path of the parent.
        at: String,
        /// The claimed count.
        count: usize,
        /// Minimum bytes those children take.
        needed: usize,
        /// Bytes left in the tree.
        remaining: usize,
    },
    /// A trace's samples do not fit in the file.
    #[error(
        "{at}: claims {points} samples of {format:?} at byte {offset}, {remaining} bytes remain"
    )]
    SamplesOutOfFile {
        /// Tree path of the trace.
        at: String,
        /// Claimed sample count.
        points: usize,
        /// Sample format.
        format: DataFormat,
        /// Claimed offset.
        offset: usize,
        /// Bytes from that offset to the end of the file.
        remaining: usize,
    },
    /// The traces together claim more sample bytes than the file has.
    #[error("the traces claim {claimed} bytes of samples in total, the file has {file_len} bytes")]
    SamplesExceedFile {
        /// Sum of the claimed sample bytes.
        claimed: usize,
        /// Size of the file.
        file_len: usize,
    },
    /// A field holds a value the reader cannot use.
    #[error("{at}: {field} = {found}, expected {expected}")]
    BadField {
        /// Tree path.
        at: String,
        /// Field name (as HEKA names it).
        field: &'static str,
        /// The value found.
        found: String,
        /// What would have been valid.
        expected: String,
    },
}

/// A bundle that could not be read: the file and what is wrong, e.g.
/// `cell3.dat: .pul group 1, series 2, sweep 4, trace 1: claims 9000000 samples of Int16 at byte 256, 1200 bytes remain`.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct HekaError {
    /// The file, as given.
    pub path: String,
    /// What is wrong.
    #[source]
    pub source: Error,
}

/// The file could not be opened or read.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// An I/O error.
    #[error("{path}: cannot read Patchmaster file: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The bytes are not a readable bundle.
    #[error(transparent)]
    Format(#[from] HekaError),
}

/// What to do with a trace's zero level `TrZeroData` (heka-format.md §1.6: sources disagree).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZeroLevel {
    /// Samples as stored: raw × scaler (HEKA's FileFormat: data are stored *not*
    /// zero-subtracted; pyheka; bit-exact conversions). The zero level goes to metadata.
    #[default]
    Keep,
    /// raw × scaler − ZeroData: HEKA's "zero-subtracted trace" (load-heka-python option).
    Subtract,
    /// raw × scaler + ZeroData: what the lab's importer, sigTOOL and heka_reader do.
    Add,
}

/// Options of the Patchmaster reader.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HekaOptions {
    /// The zero-level policy.
    pub zero: ZeroLevel,
}

impl Default for HekaOptions {
    fn default() -> Self {
        HekaOptions {
            zero: ZeroLevel::Keep,
        }
    }
}

/// Whether `bytes` start like a bundle (`DAT2`) or another Patchmaster `.dat` kind.
pub fn looks_like_patchmaster(bytes: &[u8]) -> bool {
    bytes.starts_with(b"DAT2") || bytes.starts_with(b"DAT1") || bytes.starts_with(b"DATA")
}

/// Reads the bundle at `path` into a [`Recording`].
pub fn open(path: &Path, options: &HekaOptions) -> Result<Recording, OpenError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| OpenError::Io {
        path: name.clone(),
        source,
    })?;
    Ok(read_bundle(&bytes, &name, options)?)
}
