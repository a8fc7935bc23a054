//! Opening any recording by its contents, not its name.

use std::io::Read;
use std::path::{Path, PathBuf};

use super::heka::{self, HekaOptions};
use super::mcap_session::{self, SessionError};
use super::nwb;
use super::{Recording, SourceFormat};

/// Why a file could not be opened as a recording.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The file could not be opened or read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The first bytes match no format wormtouch reads.
    #[error(
        "{}: unsupported format: starts with {found} (expected an MCAP session, magic \
         89 4d 43 41 50 30 0d 0a, a Patchmaster bundle, \"DAT1\"/\"DAT2\", or an NWB file, \
         HDF5 magic 89 48 44 46 0d 0a 1a 0a)",
        path.display()
    )]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
        /// Its first bytes (up to 8), hex.
        found: String,
    },
    /// An MCAP session that failed to read.
    #[error(transparent)]
    Mcap(#[from] SessionError),
    /// A Patchmaster bundle that failed to read.
    #[error(transparent)]
    Patchmaster(#[from] heka::OpenError),
    /// An NWB (HDF5) file that failed to read.
    #[error(transparent)]
    Nwb(#[from] nwb::ReadError),
}

/// The recording format the first bytes of a file announce (MCAP magic, the HDF5
/// signature of NWB, a Patchmaster bundle's `DAT1`/`DAT2`/`DATA`), or `None`: the
/// dispatch of [`open_recording`], for commands that take either a recording or a table.
pub fn format_of(head: &[u8]) -> Option<SourceFormat> {
    if head.starts_with(mcap::MAGIC) {
        Some(SourceFormat::Mcap)
    } else if head.starts_with(&nwb::h5::HDF5_SIGNATURE) {
        Some(SourceFormat::Nwb)
    } else if heka::looks_like_patchmaster(head) {
        Some(SourceFormat::Patchmaster)
    } else {
        None
    }
}

/// Whether the file at `path` is a recording by its first bytes ([`format_of`]); `None`
/// when it cannot be read (the caller's own reader then says why).
pub fn sniff_format(path: &Path) -> Option<SourceFormat> {
    let mut head = Vec::with_capacity(8);
    std::fs::File::open(path)
        .ok()?
        .take(8)
        .read_to_end(&mut head)
        .ok()?;
    format_of(&head)
}

/// Reads a recording, choosing the reader from the file's first bytes: MCAP magic →
/// [`mcap_session::read_session`]; `DAT2` (or the unbundled `DAT1`/`DATA`, which the
/// Patchmaster reader refuses with a message saying what to do) → [`heka::open`] with the
/// default [`HekaOptions`] (0.418 V/µm, samples as stored); the HDF5 signature →
/// [`nwb::read_nwb`] (NWB files with the icephys tables, as `wormtouch export` writes them);
/// anything else is
/// [`OpenError::UnsupportedFormat`].
pub fn open_recording(path: &Path) -> Result<Recording, OpenError> {
    let io = |source| OpenError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut head = Vec::with_capacity(8);
    std::fs::File::open(path)
        .map_err(io)?
        .take(8)
        .read_to_end(&mut head)
        .map_err(io)?;
    match format_of(&head) {
        Some(SourceFormat::Mcap) => return Ok(mcap_session::read_session(path)?),
        Some(SourceFormat::Nwb) => return Ok(nwb::read_nwb(path)?),
        Some(SourceFormat::Patchmaster) => {
            return Ok(heka::open(path, &HekaOptions::default())?);
        }
        _ => {}
    }
    let found = if head.is_empty() {
        "nothing (empty file)".to_string()
    } else {
        let hex: Vec<String> = head.iter().map(|b| format!("{b:02x}")).collect();
        let text: String = head
            .iter()
            .map(|&b| if b.is_ascii_graphic() { b as char } else { '.' })
            .collect();
        format!("{} ({text:?})", hex.join(" "))
    };
    Err(OpenError::UnsupportedFormat {
        path: path.to_path_buf(),
        found,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_and_empty_files_name_their_first_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.bin");
        std::fs::write(&p, b"PK\x03\x04zipzip").unwrap();
        let msg = open_recording(&p).unwrap_err().to_string();
        assert!(msg.contains("50 4b 03 04 7a 69 70 7a"), "{msg}");
        assert!(msg.contains("unsupported format"), "{msg}");
        std::fs::write(&p, b"").unwrap();
        let msg = open_recording(&p).unwrap_err().to_string();
        assert!(msg.contains("empty file"), "{msg}");
        assert_eq!(sniff_format(&p), None);
        assert_eq!(format_of(b"DAT2\0\0\0\0"), Some(SourceFormat::Patchmaster));
        assert_eq!(format_of(mcap::MAGIC), Some(SourceFormat::Mcap));
        assert_eq!(format_of(b"w_um,force_un"), None);
        let missing = dir.path().join("none.mcap");
        assert!(matches!(
            open_recording(&missing),
            Err(OpenError::Io { .. })
        ));
    }
}
