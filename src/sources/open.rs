//! Opening any recording by its contents, not its name.

use std::io::Read;
use std::path::{Path, PathBuf};

use super::Recording;
use super::heka::{self, HekaOptions};
use super::mcap_session::{self, SessionError};
use super::nwb;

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
    if head.as_slice() == mcap::MAGIC {
        return Ok(mcap_session::read_session(path)?);
    }
    if head.as_slice() == nwb::h5::HDF5_SIGNATURE {
        return Ok(nwb::read_nwb(path)?);
    }
    if heka::looks_like_patchmaster(&head) {
        return Ok(heka::open(path, &HekaOptions::default())?);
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
        let missing = dir.path().join("none.mcap");
        assert!(matches!(
            open_recording(&missing),
            Err(OpenError::Io { .. })
        ));
    }
}
