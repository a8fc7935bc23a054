//! Patchmaster bundle → MCAP session (`wormtouch convert`).
//!
//! The chosen groups/series of a bundle are read with [`heka::read_bundle`] and written with
//! the session writer ([`mcap_session::write_recording`]); the `.pgf` stimulation of each
//! converted series goes along as a JSON attachment `patchmaster/<g>-<s> <label>.pgf.json`,
//! and every sweep's rebuilt outputs (`Sweep::rebuilt`, what QC's baseline window is
//! computed from) as `rebuilt/<g>-<s>.toml`. The session is then read back and every sample
//! (traces and rebuilt outputs) compared bit for bit with the Patchmaster reader's, so a conversion that would change a value fails instead of
//! silently writing it.

use std::path::{Path, PathBuf};

use super::heka::{self, HekaOptions};
use super::mcap_session::{self, SessionAttachment, SessionCompression, SessionError};
use super::{Group, Recording};

/// What to convert.
#[derive(Debug, Clone, Default)]
pub struct ConvertOptions {
    /// Only this group (1-based), or all.
    pub group: Option<usize>,
    /// Only this series (1-based, within the group), or all.
    pub series: Option<usize>,
    /// Reader options (zero level, V per µm).
    pub heka: HekaOptions,
    /// Chunk compression of the session.
    pub compression: SessionCompression,
}

/// What a conversion wrote and checked.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConvertReport {
    /// The bundle read.
    pub input: String,
    /// The session written.
    pub output: PathBuf,
    /// Groups written.
    pub groups: usize,
    /// Series written.
    pub series: usize,
    /// Sweeps written.
    pub sweeps: usize,
    /// Traces written (all sweeps).
    pub traces: usize,
    /// Samples written and verified bit for bit.
    pub samples: u64,
    /// Size of the session file, bytes.
    pub bytes: u64,
    /// Reader warnings.
    pub warnings: Vec<String>,
}

/// Why a conversion failed.
#[derive(Debug, thiserror::Error)]
pub enum ConvertError {
    /// The bundle could not be read.
    #[error(transparent)]
    Read(#[from] heka::OpenError),
    /// The selection names a group or series the file does not have.
    #[error("{path}: {what}")]
    Selection {
        /// The bundle.
        path: String,
        /// What is wrong (e.g. `--series 5: group 1 has 4 series`).
        what: String,
    },
    /// The session could not be written or read back.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The session read back differs from the bundle.
    #[error("{output}: read back differs from the bundle at {at}")]
    Mismatch {
        /// The session.
        output: PathBuf,
        /// First difference.
        at: String,
    },
}

/// Keeps only the selected group and series of `rec`.
pub fn select(
    rec: &mut Recording,
    group: Option<usize>,
    series: Option<usize>,
) -> Result<(), String> {
    let n_groups = rec.groups.len();
    let groups: Vec<Group> = std::mem::take(&mut rec.groups);
    let mut kept: Vec<Group> = match group {
        None if series.is_some() && n_groups != 1 => {
            return Err(format!(
                "--series needs --group: the file has {n_groups} groups"
            ));
        }
        None => groups,
        Some(g) if g == 0 || g > n_groups => {
            return Err(format!(
                "--group {g}: the file has {n_groups} group(s), numbered from 1"
            ));
        }
        Some(g) => groups.into_iter().skip(g - 1).take(1).collect(),
    };
    if let Some(s) = series {
        let group = &mut kept[0];
        let n = group.series.len();
        if s == 0 || s > n {
            return Err(format!(
                "--series {s}: group {:?} has {n} series, numbered from 1",
                group.label
            ));
        }
        let one = group.series.swap_remove(s - 1);
        group.series = vec![one];
    }
    rec.groups = kept;
    Ok(())
}

/// Converts `input` (a Patchmaster bundle) to the session `output`, then verifies it.
pub fn convert_patchmaster(
    input: &Path,
    output: &Path,
    options: &ConvertOptions,
) -> Result<ConvertReport, ConvertError> {
    let name = input.display().to_string();
    let bytes = std::fs::read(input).map_err(|source| heka::OpenError::Io {
        path: name.clone(),
        source,
    })?;
    let mut rec = heka::read_bundle(&bytes, &name, &options.heka).map_err(heka::OpenError::from)?;
    let stims = heka::stimulations(&bytes, &name).map_err(heka::OpenError::from)?;

    // Stimulation of each series, by position across groups, before selecting.
    let mut attachments = Vec::new();
    let mut k = 0usize;
    for (g, group) in rec.groups.iter().enumerate() {
        for (s, series) in group.series.iter().enumerate() {
            let keep_g = options.group.is_none_or(|sel| sel == g + 1);
            let keep_s = options.series.is_none_or(|sel| sel == s + 1);
            if let (true, Some(st)) = (keep_g && keep_s, stims.get(k)) {
                let data = serde_json::to_vec_pretty(st).unwrap_or_default();
                let log_time_ns = series
                    .sweeps
                    .first()
                    .map_or(0, |w| (w.start_s.max(0.0) * 1e9).round() as u64);
                attachments.push(SessionAttachment {
                    name: format!("patchmaster/{}-{} {}.pgf.json", g + 1, s + 1, series.label),
                    media_type: "application/json".into(),
                    log_time_ns,
                    data,
                });
            }
            k += 1;
        }
    }
    select(&mut rec, options.group, options.series).map_err(|what| ConvertError::Selection {
        path: name.clone(),
        what,
    })?;
    rec.metadata.insert("source_file".into(), name.clone());
    rec.metadata
        .insert("converted_by".into(), "wormtouch convert".into());

    let summary = mcap_session::write_recording(output, &rec, &attachments, options.compression)?;
    let back = mcap_session::read_session(output)?;
    verify(&rec, &back).map_err(|at| ConvertError::Mismatch {
        output: output.to_path_buf(),
        at,
    })?;

    let all_sweeps = || rec.all_series().flat_map(|(_, s)| s.sweeps.iter());
    Ok(ConvertReport {
        input: name,
        output: output.to_path_buf(),
        groups: rec.groups.len(),
        series: rec.all_series().count(),
        sweeps: all_sweeps().count(),
        traces: all_sweeps().map(|w| w.traces.len()).sum(),
        samples: summary.samples,
        bytes: summary.bytes,
        warnings: rec.warnings.clone(),
    })
}

/// Compares every trace of `a` and `b` (labels, units, kinds, intervals, samples bit for
/// bit); returns where they first differ.
pub fn verify(a: &Recording, b: &Recording) -> Result<(), String> {
    let count = |r: &Recording| r.all_series().count();
    if a.groups.len() != b.groups.len() || count(a) != count(b) {
        return Err(format!(
            "shape: {} groups / {} series vs {} / {}",
            a.groups.len(),
            count(a),
            b.groups.len(),
            count(b)
        ));
    }
    for (g, (ga, gb)) in a.groups.iter().zip(&b.groups).enumerate() {
        if ga.series.len() != gb.series.len() {
            return Err(format!("group {}: series count", g + 1));
        }
        for (s, (sa, sb)) in ga.series.iter().zip(&gb.series).enumerate() {
            if sa.sweeps.len() != sb.sweeps.len() {
                return Err(format!("group {}, series {}: sweep count", g + 1, s + 1));
            }
            for (w, (wa, wb)) in sa.sweeps.iter().zip(&sb.sweeps).enumerate() {
                if wa.traces.len() != wb.traces.len() {
                    return Err(format!(
                        "group {}, series {}, sweep {}: trace count",
                        g + 1,
                        s + 1,
                        w + 1
                    ));
                }
                let at = || format!("group {}, series {}, sweep {}", g + 1, s + 1, w + 1);
                if wa.rebuilt.len() != wb.rebuilt.len() {
                    return Err(format!(
                        "{}: {} vs {} rebuilt outputs",
                        at(),
                        wa.rebuilt.len(),
                        wb.rebuilt.len()
                    ));
                }
                for (oa, ob) in wa.rebuilt.iter().zip(&wb.rebuilt) {
                    let same = oa.dac_channel == ob.dac_channel
                        && oa.position == ob.position
                        && oa.unit == ob.unit
                        && oa.amplifier_command == ob.amplifier_command
                        && oa.samples.len() == ob.samples.len()
                        && oa
                            .samples
                            .iter()
                            .zip(&ob.samples)
                            .all(|(x, y)| x.to_bits() == y.to_bits());
                    if !same {
                        return Err(format!(
                            "{}: rebuilt output DA {} (position {})",
                            at(),
                            oa.dac_channel,
                            oa.position
                        ));
                    }
                }
                for (t, (ta, tb)) in wa.traces.iter().zip(&wb.traces).enumerate() {
                    let at = format!(
                        "group {}, series {}, sweep {}, trace {}",
                        g + 1,
                        s + 1,
                        w + 1,
                        t + 1
                    );
                    if ta.label != tb.label || ta.unit != tb.unit || ta.kind != tb.kind {
                        return Err(format!("{at}: label/unit/kind"));
                    }
                    if ta.sample_interval_s.to_bits() != tb.sample_interval_s.to_bits() {
                        return Err(format!("{at}: sample interval"));
                    }
                    if ta.samples.len() != tb.samples.len() {
                        return Err(format!(
                            "{at}: {} vs {} samples",
                            ta.samples.len(),
                            tb.samples.len()
                        ));
                    }
                    if let Some(i) = ta
                        .samples
                        .iter()
                        .zip(&tb.samples)
                        .position(|(x, y)| x.to_bits() != y.to_bits())
                    {
                        return Err(format!(
                            "{at}, sample {i}: {} vs {}",
                            ta.samples[i], tb.samples[i]
                        ));
                    }
                }
            }
        }
    }
    Ok(())
}
