//! Recordings read one sweep at a time, so that a consumer that walks a file sweep by
//! sweep (`wormtouch export`) holds one sweep's samples, not the file's.
//!
//! [`RecordingIndex::open`] reads a recording's layout and metadata; [`RecordingIndex::
//! load_sweep`] reads one sweep. MCAP sessions with a chunk index are read so
//! ([`mcap_session::LazySession`]: the whole-file reader's own layout and sweep-cutting
//! code on the chunks of the sweep's window, so every sweep is bit for bit
//! [`open_recording`]'s); other files (Patchmaster bundles, NWB, MCAP sessions without an
//! index) are read whole by [`open_recording`] and handed out sweep by sweep.

use std::path::Path;

use super::mcap_session::{self, LazySession};
use super::{OpenError, Recording, SourceFormat, Sweep, open_recording, sniff_format};

/// Where the samples come from.
enum Loader {
    /// Read whole: the recording, samples and all.
    Whole(Recording),
    /// Read a sweep at a time.
    Mcap(Box<LazySession>),
}

/// A recording's layout with its sweeps read on demand (module docs).
pub struct RecordingIndex {
    skeleton: Recording,
    loader: Loader,
    /// Warnings raised by the sweeps read so far (a trace that stops, an unrecorded gap).
    pub sweep_warnings: Vec<String>,
}

impl RecordingIndex {
    /// Opens `path`: the layout of a chunk-indexed MCAP session, else the whole recording.
    pub fn open(path: &Path) -> Result<RecordingIndex, OpenError> {
        if sniff_format(path) == Some(SourceFormat::Mcap)
            && let Some(lazy) = LazySession::open(path)?
        {
            return Ok(RecordingIndex {
                skeleton: lazy.skeleton().clone(),
                loader: Loader::Mcap(Box::new(lazy)),
                sweep_warnings: Vec::new(),
            });
        }
        let whole = open_recording(path)?;
        Ok(RecordingIndex::of_recording(whole))
    }

    /// A recording already in memory, handed out sweep by sweep.
    pub fn of_recording(whole: Recording) -> RecordingIndex {
        let skeleton = Recording {
            path: whole.path.clone(),
            format: whole.format,
            groups: skeleton_groups(&whole),
            metadata: whole.metadata.clone(),
            warnings: whole.warnings.clone(),
        };
        RecordingIndex {
            skeleton,
            loader: Loader::Whole(whole),
            sweep_warnings: Vec::new(),
        }
    }
}

/// The groups of `whole` without samples (see [`RecordingIndex::recording`]).
fn skeleton_groups(whole: &Recording) -> Vec<super::Group> {
    whole
        .groups
        .iter()
        .map(|g| super::Group {
            label: g.label.clone(),
            series: g
                .series
                .iter()
                .map(|s| super::Series {
                    label: s.label.clone(),
                    sweeps: s
                        .sweeps
                        .iter()
                        .map(|w| Sweep::layout_only(w.label.clone(), w.start_s))
                        .collect(),
                    amplifier: s.amplifier.clone(),
                    metadata: s.metadata.clone(),
                })
                .collect(),
        })
        .collect()
}

impl RecordingIndex {
    /// The layout and metadata: every cell, series and sweep with its label and start, the
    /// recording's and series' metadata and amplifier state, the reader's warnings; the
    /// sweeps hold no traces, rebuilt outputs or gaps.
    pub fn recording(&self) -> &Recording {
        &self.skeleton
    }

    /// Whether sweeps are read from the file one at a time (else the file was read whole).
    pub fn is_lazy(&self) -> bool {
        matches!(self.loader, Loader::Mcap(_))
    }

    /// Sweep `k` of series `s` of cell `g` (from 0), as [`open_recording`] reads it.
    pub fn load_sweep(&mut self, g: usize, s: usize, k: usize) -> Result<Sweep, OpenError> {
        match &mut self.loader {
            Loader::Whole(rec) => rec
                .groups
                .get(g)
                .and_then(|x| x.series.get(s))
                .and_then(|x| x.sweeps.get(k))
                .cloned()
                .ok_or_else(|| {
                    OpenError::Mcap(mcap_session::SessionError::new(
                        Path::new(&rec.path),
                        mcap_session::SessionErrorKind::InvalidInput(format!(
                            "no sweep {}.{}.{}",
                            g + 1,
                            s + 1,
                            k + 1
                        )),
                    ))
                }),
            Loader::Mcap(lazy) => {
                let (sweep, warnings) = lazy.load_sweep(g, s, k)?;
                self.sweep_warnings.extend(warnings);
                Ok(sweep)
            }
        }
    }

    /// Series `s` of cell `g` (from 0) with all its sweeps (for analyses that need the
    /// whole series: QC).
    pub fn load_series(&mut self, g: usize, s: usize) -> Result<super::Series, OpenError> {
        let Some(series) = self.skeleton.groups.get(g).and_then(|x| x.series.get(s)) else {
            return Err(OpenError::Mcap(mcap_session::SessionError::new(
                Path::new(&self.skeleton.path),
                mcap_session::SessionErrorKind::InvalidInput(format!(
                    "no series {}.{}",
                    g + 1,
                    s + 1
                )),
            )));
        };
        let mut out = series.clone();
        for k in 0..out.sweeps.len() {
            out.sweeps[k] = self.load_sweep(g, s, k)?;
        }
        Ok(out)
    }
}
