//! Recording a live session into the MCAP session layout (`recordings/README.md`) with
//! [`SessionWriter`]: the [`SessionRecorder`] that `wormtouch live --record` uses.

use std::path::{Path, PathBuf};

use super::{LiveError, SessionRecorder};
use crate::sources::TraceKind;
use crate::sources::mcap_session::{GapMark, SessionError, SessionInfo, SessionWriter, SweepMark};

/// A live recording in an MCAP session file.
pub struct McapRecorder {
    path: PathBuf,
    writer: Option<SessionWriter>,
}

impl std::fmt::Debug for McapRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapRecorder")
            .field("path", &self.path)
            .field("open", &self.writer.is_some())
            .finish()
    }
}

impl McapRecorder {
    /// Creates the session file (metadata, rig, attachments are written and flushed at
    /// once, so even a session killed before its first sample is a valid partial file).
    pub fn create(path: &Path, info: &SessionInfo) -> Result<McapRecorder, SessionError> {
        Ok(McapRecorder {
            path: path.to_path_buf(),
            writer: Some(SessionWriter::create(path, info)?),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn err(&self, source: SessionError) -> LiveError {
        LiveError {
            what: format!("recording {}", self.path.display()),
            source: Box::new(source),
        }
    }

    fn writer(&mut self) -> Result<&mut SessionWriter, LiveError> {
        match self.writer.as_mut() {
            Some(w) => Ok(w),
            None => Err(LiveError {
                what: format!("recording {}", self.path.display()),
                source: "the recording is already closed".into(),
            }),
        }
    }
}

impl SessionRecorder for McapRecorder {
    fn write_block(
        &mut self,
        kind: TraceKind,
        t0_ns: u64,
        dt_ns: u64,
        values: &[f64],
    ) -> Result<(), LiveError> {
        let result = self.writer()?.write_block(kind, t0_ns, dt_ns, values);
        result.map_err(|e| self.err(e))
    }

    fn mark_sweep(&mut self, t_ns: u64, sweep: u32) -> Result<(), LiveError> {
        let mark = SweepMark {
            group: 0,
            series: 0,
            sweep,
            label: String::new(),
            start_ns: t_ns,
            end_ns: 0,
        };
        let result = self.writer()?.mark_sweep(&mark);
        result.map_err(|e| self.err(e))
    }

    fn mark_gap(&mut self, gap: &GapMark) -> Result<(), LiveError> {
        let result = self.writer()?.mark_gap(gap);
        result.map_err(|e| self.err(e))
    }

    fn flush(&mut self) -> Result<(), LiveError> {
        let result = self.writer()?.flush();
        result.map_err(|e| self.err(e))
    }

    fn finish(&mut self) -> Result<(), LiveError> {
        match self.writer.take() {
            Some(w) => w.finish().map(|_| ()).map_err(|e| self.err(e)),
            None => Ok(()),
        }
    }
}
