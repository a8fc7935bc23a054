//! Reading an NWB file back into a [`Recording`], through its icephys tables.
//!
//! The structure comes from the tables NWB defines: each row of the
//! SequentialRecordingsTable is a series (its `stimulus_type` the label), each of its
//! SimultaneousRecordingsTable rows a sweep, each IntracellularRecordingsTable row of those
//! a response trace (and its stimulus, when one is referenced); the electrode of a series'
//! first recording is its cell. The traces that are in no table (photodiode, other traces,
//! rebuilt DA outputs) and the round-trip details (labels, units, trace order, sweep starts,
//! rig and series metadata) come from the `wormtouch_*` attributes and columns the writer
//! adds (`layout`); a file without them reads with names and NWB units instead.

use std::collections::BTreeMap;
use std::path::Path;

use hdf5_metno::Group;

use super::h5::{H5Error, H5File};
use super::layout::{self, path, si_unit};
use super::table::join;
use crate::sources::{
    AmplifierState, Group as Cell, RebuiltOutput, Recording, SampleGap, Series, SourceFormat,
    Sweep, Trace, TraceKind,
};

/// Most elements the reader accepts in one dataset (samples or table rows).
pub const MAX_ELEMENTS: usize = 1 << 28;

/// Why an NWB file could not be read as a recording.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// An HDF5 read failed.
    #[error(transparent)]
    H5(#[from] H5Error),
    /// The file is HDF5 but not an NWB icephys file this reader follows.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        what: String,
    },
}

/// One TimeSeries as read.
struct SeriesRead {
    trace: Trace,
    index: usize,
    sweep_start_s: Option<f64>,
    sweep_label: Option<String>,
}

/// Reads the NWB file at `path` (module docs).
pub fn read_nwb(file: &Path) -> Result<Recording, ReadError> {
    let h5 = H5File::open(file)?;
    let name = file.display().to_string();
    let format = |what: String| ReadError::Format {
        path: name.clone(),
        what,
    };
    let root = h5.root()?;
    let ty = h5
        .read_attr_str(&root, "neurodata_type")
        .unwrap_or_default();
    if ty != "NWBFile" {
        return Err(format(format!(
            "an HDF5 file, but not NWB: the root's neurodata_type is {ty:?}, expected \"NWBFile\""
        )));
    }
    if !h5.exists(path::SEQUENTIAL) || !h5.exists(path::RECORDINGS) {
        return Err(format(
            "an NWB file without the icephys tables (intracellular_recordings, \
             sequential_recordings): wormtouch reads intracellular recordings organized by them"
                .into(),
        ));
    }
    let mut metadata: BTreeMap<String, String> = if h5.has_attr(&root, layout::ATTR_METADATA) {
        let text = h5.read_attr_str(&root, layout::ATTR_METADATA)?;
        serde_json::from_str(&text)
            .map_err(|e| format(format!("root attribute {}: {e}", layout::ATTR_METADATA)))?
    } else {
        BTreeMap::new()
    };
    metadata.insert(
        "nwb_version".into(),
        h5.read_attr_str(&root, "nwb_version").unwrap_or_default(),
    );
    for key in ["identifier", "session_start_time", "session_description"] {
        if let Ok(v) = h5.read_str(&format!("/{key}")) {
            metadata.insert(format!("nwb.{key}"), v);
        }
    }

    let rec = |p: &str| join(path::RECORDINGS, p);
    let responses = h5.read_ts_refs(&rec("responses/response"), MAX_ELEMENTS)?;
    let stimuli = h5.read_ts_refs(&rec("stimuli/stimulus"), MAX_ELEMENTS)?;
    let electrodes = h5.read_refs(&rec("electrodes/electrode"), MAX_ELEMENTS)?;
    if stimuli.len() != responses.len() || electrodes.len() != responses.len() {
        return Err(format(format!(
            "intracellular_recordings: {} responses, {} stimuli, {} electrodes: the category \
             tables must have one row per recording",
            responses.len(),
            stimuli.len(),
            electrodes.len()
        )));
    }
    let simultaneous = ragged(
        &h5,
        path::SIMULTANEOUS,
        "recordings",
        responses.len(),
        &format,
    )?;
    let sequential = ragged(
        &h5,
        path::SEQUENTIAL,
        "simultaneous_recordings",
        simultaneous.len(),
        &format,
    )?;
    let seq = |c: &str| join(path::SEQUENTIAL, c);
    let protocols = h5.read_str_array(&seq("stimulus_type"), MAX_ELEMENTS)?;
    let optional_f64 = |c: &str| -> Result<Option<Vec<f64>>, ReadError> {
        if h5.exists(&seq(c)) {
            Ok(Some(h5.read_f64_array(&seq(c), MAX_ELEMENTS)?))
        } else {
            Ok(None)
        }
    };
    let rs = optional_f64(layout::COL_RS)?;
    let cslow = optional_f64(layout::COL_CSLOW)?;
    let holding = optional_f64(layout::COL_HOLDING)?;
    let series_meta = if h5.exists(&seq(layout::COL_SERIES_METADATA)) {
        let flat = h5.read_str_array(&seq(layout::COL_SERIES_METADATA), MAX_ELEMENTS)?;
        let rows = ragged_index(
            &h5,
            path::SEQUENTIAL,
            layout::COL_SERIES_METADATA,
            flat.len(),
            &format,
        )?;
        Some(
            rows.into_iter()
                .map(|r| {
                    flat[r]
                        .iter()
                        .filter_map(|kv| {
                            kv.split_once('=')
                                .map(|(k, v)| (k.to_string(), v.to_string()))
                        })
                        .collect::<BTreeMap<String, String>>()
                })
                .collect::<Vec<_>>(),
        )
    } else {
        None
    };
    for (what, n) in [
        ("stimulus_type", Some(protocols.len())),
        (layout::COL_RS, rs.as_ref().map(Vec::len)),
        (layout::COL_CSLOW, cslow.as_ref().map(Vec::len)),
        (layout::COL_HOLDING, holding.as_ref().map(Vec::len)),
        (
            layout::COL_SERIES_METADATA,
            series_meta.as_ref().map(Vec::len),
        ),
    ] {
        if let Some(n) = n.filter(|&n| n != sequential.len()) {
            return Err(format(format!(
                "sequential_recordings: column {what} has {n} rows, the table {}",
                sequential.len()
            )));
        }
    }

    // Series outside the tables, by the sweep they belong to.
    let mut extras: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for place in [path::ACQUISITION, path::PRESENTATION] {
        if !h5.exists(place) {
            continue;
        }
        for m in h5.members(place)? {
            let p = join(place, &m);
            let g = h5.group(&p)?;
            if h5.has_attr(&g, layout::ATTR_SWEEP) {
                let key = h5.read_attr_str(&g, layout::ATTR_SWEEP)?;
                extras.entry(key).or_default().push(p);
            }
        }
    }

    let mut gaps = read_gaps(&h5, simultaneous.len(), &format)?;
    let mut cells: Vec<(String, Cell)> = Vec::new();
    for (s, sims) in sequential.iter().enumerate() {
        let first = sims
            .first()
            .and_then(|&i| simultaneous.get(i))
            .and_then(|r| r.first())
            .copied();
        let Some(first) = first else {
            return Err(format(format!(
                "sequential_recordings row {s}: no recordings"
            )));
        };
        let electrode = &electrodes[first];
        let mut sweeps = Vec::new();
        for &sim in sims {
            let mut sweep = read_sweep(
                &h5,
                &simultaneous[sim],
                &responses,
                &stimuli,
                &extras,
                &format,
            )?;
            sweep.gaps = gaps.remove(&sim).unwrap_or_default();
            sweeps.push(sweep);
        }
        let nan_none = |v: &Option<Vec<f64>>| v.as_ref().map(|v| v[s]).filter(|x| x.is_finite());
        let metadata = series_meta
            .as_ref()
            .map(|m| m[s].clone())
            .unwrap_or_default();
        let series = Series {
            label: protocols[s].clone(),
            sweeps,
            amplifier: AmplifierState {
                series_resistance_mohm: nan_none(&rs),
                c_slow_pf: nan_none(&cslow),
                holding_mv: nan_none(&holding),
            },
            metadata,
        };
        match cells.iter_mut().find(|(e, _)| e == electrode) {
            Some((_, cell)) => cell.series.push(series),
            None => {
                let g = h5.group(electrode)?;
                let label = h5
                    .read_str(&join(electrode, "cell_id"))
                    .unwrap_or_else(|_| g.name().rsplit('/').next().unwrap_or("").to_string());
                cells.push((
                    electrode.clone(),
                    Cell {
                        label,
                        series: vec![series],
                    },
                ));
            }
        }
    }
    Ok(Recording {
        path: name.clone(),
        format: SourceFormat::Nwb,
        groups: cells.into_iter().map(|(_, c)| c).collect(),
        metadata,
        warnings: Vec::new(),
    })
}

/// The sample gaps of `invalid_times` (wormtouch's columns: the sweep's simultaneous
/// recording, the start in the sweep, samples, interval) by simultaneous-recording row, in
/// table order; empty when the file has no such table (or it is another writer's, without
/// those columns).
fn read_gaps(
    h5: &H5File,
    simultaneous_rows: usize,
    format: &dyn Fn(String) -> ReadError,
) -> Result<BTreeMap<usize, Vec<SampleGap>>, ReadError> {
    let col = |c: &str| join(path::INVALID_TIMES, c);
    let ours = [
        layout::COL_GAP_SWEEP_ROW,
        layout::COL_GAP_START_IN_SWEEP,
        layout::COL_GAP_SAMPLES,
        layout::COL_GAP_INTERVAL,
    ];
    let mut out: BTreeMap<usize, Vec<SampleGap>> = BTreeMap::new();
    if !ours.iter().all(|c| h5.exists(&col(c))) {
        return Ok(out);
    }
    let rows = h5.read_i64_array(&col(layout::COL_GAP_SWEEP_ROW), MAX_ELEMENTS)?;
    let starts = h5.read_f64_array(&col(layout::COL_GAP_START_IN_SWEEP), MAX_ELEMENTS)?;
    let samples = h5.read_i64_array(&col(layout::COL_GAP_SAMPLES), MAX_ELEMENTS)?;
    let intervals = h5.read_f64_array(&col(layout::COL_GAP_INTERVAL), MAX_ELEMENTS)?;
    if [starts.len(), samples.len(), intervals.len()]
        .iter()
        .any(|&n| n != rows.len())
    {
        return Err(format(format!(
            "{}: columns of {} / {} / {} / {} rows",
            path::INVALID_TIMES,
            rows.len(),
            starts.len(),
            samples.len(),
            intervals.len()
        )));
    }
    for (i, &row) in rows.iter().enumerate() {
        let bad = |what: String| format(format!("{} row {i}: {what}", path::INVALID_TIMES));
        let sim = usize::try_from(row)
            .ok()
            .filter(|&r| r < simultaneous_rows)
            .ok_or_else(|| {
                bad(format!(
                    "names simultaneous recording {row} of {simultaneous_rows}"
                ))
            })?;
        let n =
            usize::try_from(samples[i]).map_err(|_| bad(format!("{} lost samples", samples[i])))?;
        let (start_s, dt) = (starts[i], intervals[i]);
        if !(start_s.is_finite() && dt.is_finite() && dt > 0.0) {
            return Err(bad(format!(
                "gap at {start_s} s with sample interval {dt} s"
            )));
        }
        out.entry(sim).or_default().push(SampleGap {
            start_s,
            samples: n,
            sample_interval_s: dt,
        });
    }
    Ok(out)
}

/// The value ranges of the rows of a ragged column `col` of `table` that holds `values`
/// values: its VectorIndex `<col>_index`, checked.
fn ragged_index(
    h5: &H5File,
    table: &str,
    col: &str,
    values: usize,
    format: &dyn Fn(String) -> ReadError,
) -> Result<Vec<std::ops::Range<usize>>, ReadError> {
    let index = h5.read_i64_array(&join(table, &format!("{col}_index")), MAX_ELEMENTS)?;
    let mut rows = Vec::with_capacity(index.len());
    let mut start = 0usize;
    for (r, &end) in index.iter().enumerate() {
        let end = usize::try_from(end)
            .ok()
            .filter(|&e| e >= start && e <= values);
        let Some(end) = end else {
            return Err(format(format!(
                "{table}: {col}_index row {r} is out of order or past the {values} values"
            )));
        };
        rows.push(start..end);
        start = end;
    }
    Ok(rows)
}

/// The rows of a ragged DynamicTableRegion column `col` of `table`, each index checked
/// against `target_rows`.
fn ragged(
    h5: &H5File,
    table: &str,
    col: &str,
    target_rows: usize,
    format: &dyn Fn(String) -> ReadError,
) -> Result<Vec<Vec<usize>>, ReadError> {
    let data = h5.read_i64_array(&join(table, col), MAX_ELEMENTS)?;
    let ranges = ragged_index(h5, table, col, data.len(), format)?;
    let mut rows = Vec::with_capacity(ranges.len());
    for (r, range) in ranges.into_iter().enumerate() {
        let mut row = Vec::with_capacity(range.len());
        for &i in &data[range] {
            match usize::try_from(i).ok().filter(|&i| i < target_rows) {
                Some(i) => row.push(i),
                None => {
                    return Err(format(format!(
                        "{table}: {col} row {r} names row {i} of a table of {target_rows}"
                    )));
                }
            }
        }
        rows.push(row);
    }
    Ok(rows)
}

/// One sweep: the responses (and stimuli) of its recordings and the series of its key.
fn read_sweep(
    h5: &H5File,
    recordings: &[usize],
    responses: &[(i32, i32, String)],
    stimuli: &[(i32, i32, String)],
    extras: &BTreeMap<String, Vec<String>>,
    format: &dyn Fn(String) -> ReadError,
) -> Result<Sweep, ReadError> {
    let mut paths: Vec<(String, i32, i32)> = Vec::new();
    for &r in recordings {
        let (a, n, p) = &responses[r];
        paths.push((p.clone(), *a, *n));
        let (a, n, p) = &stimuli[r];
        if *a >= 0 && p != &responses[r].2 {
            paths.push((p.clone(), *a, *n));
        }
    }
    let key = match paths.first() {
        Some((p, _, _)) => {
            let g = h5.group(p)?;
            if h5.has_attr(&g, layout::ATTR_SWEEP) {
                Some(h5.read_attr_str(&g, layout::ATTR_SWEEP)?)
            } else {
                None
            }
        }
        None => None,
    };
    if let Some(more) = key.as_ref().and_then(|k| extras.get(k)) {
        for p in more {
            if !paths.iter().any(|(q, _, _)| q == p) {
                paths.push((p.clone(), 0, -1));
            }
        }
    }
    let mut read: Vec<SeriesRead> = Vec::new();
    let mut rebuilt = Vec::new();
    for (n, (p, start, count)) in paths.iter().enumerate() {
        let g = h5.group(p)?;
        let kind = if h5.has_attr(&g, layout::ATTR_KIND) {
            h5.read_attr_str(&g, layout::ATTR_KIND)?
        } else {
            String::new()
        };
        if kind == "photodiode-um" {
            continue; // derived from the photodiode trace, which is read itself
        }
        let (samples, rate, starting, unit) = read_samples(h5, p, *start, *count, format)?;
        if kind == "rebuilt" {
            let num = |a: &str| h5.read_attr_f64(&g, a);
            rebuilt.push(RebuiltOutput {
                dac_channel: num(layout::ATTR_DAC)? as i32,
                position: num(layout::ATTR_POSITION)? as usize,
                unit: text_attr(h5, &g, layout::ATTR_UNIT).unwrap_or(unit),
                amplifier_command: num(layout::ATTR_AMP_COMMAND)? != 0.0,
                samples,
            });
            continue;
        }
        let ty = h5.read_attr_str(&g, "neurodata_type").unwrap_or_default();
        let trace_kind = match kind.as_str() {
            "" => match ty.as_str() {
                "VoltageClampSeries" => TraceKind::Current,
                "CurrentClampSeries" => TraceKind::Voltage,
                // A series in newtons is a force, whatever wrote it.
                _ if unit == "N" => TraceKind::Force,
                _ => TraceKind::Other,
            },
            k => crate::sources::mcap_session::parse_kind(k).unwrap_or(TraceKind::Other),
        };
        let sweep_start_s = h5.read_attr_f64(&g, layout::ATTR_SWEEP_START).ok();
        let t0_s = h5
            .read_attr_f64(&g, layout::ATTR_T0)
            .unwrap_or(starting - sweep_start_s.unwrap_or(starting));
        read.push(SeriesRead {
            trace: Trace {
                label: text_attr(h5, &g, layout::ATTR_LABEL)
                    .unwrap_or_else(|| p.rsplit('/').next().unwrap_or("").to_string()),
                unit: text_attr(h5, &g, layout::ATTR_UNIT).unwrap_or(unit),
                kind: trace_kind,
                sample_interval_s: 1.0 / rate,
                t0_s,
                samples,
            },
            index: h5
                .read_attr_f64(&g, layout::ATTR_TRACE_INDEX)
                .map_or(1_000_000 + n, |i| i as usize),
            sweep_start_s: sweep_start_s.or(Some(starting)),
            sweep_label: text_attr(h5, &g, layout::ATTR_SWEEP_LABEL),
        });
    }
    read.sort_by_key(|r| r.index);
    rebuilt.sort_by_key(|o: &RebuiltOutput| o.position);
    let start_s = read.first().and_then(|r| r.sweep_start_s).unwrap_or(0.0);
    let label = read
        .first()
        .and_then(|r| r.sweep_label.clone())
        .or(key)
        .unwrap_or_default();
    Ok(Sweep {
        label,
        start_s,
        traces: read.into_iter().map(|r| r.trace).collect(),
        rebuilt,
        gaps: Vec::new(),
    })
}

fn text_attr(h5: &H5File, g: &Group, name: &str) -> Option<String> {
    if h5.has_attr(g, name) {
        h5.read_attr_str(g, name).ok()
    } else {
        None
    }
}

/// A TimeSeries' samples (data × conversion + offset, the slice `start..start+count`
/// when `count` ≥ 0), its rate, starting time and SI unit.
fn read_samples(
    h5: &H5File,
    ts: &str,
    start: i32,
    count: i32,
    format: &dyn Fn(String) -> ReadError,
) -> Result<(Vec<f64>, f64, f64, String), ReadError> {
    let t = join(ts, "starting_time");
    if !h5.exists(&t) {
        return Err(format(format!(
            "{ts}: no starting_time (sampled at explicit timestamps): wormtouch reads \
             regularly sampled series only"
        )));
    }
    let starting = h5.read_f64(&t)?;
    let time = h5.dataset(&t)?;
    let rate = h5.read_attr_f64(&time, "rate")?;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(format(format!("{ts}: starting_time rate is {rate} Hz")));
    }
    let data_path = join(ts, "data");
    let d = h5.dataset(&data_path)?;
    let conversion = h5.read_attr_f64(&d, "conversion").unwrap_or(1.0);
    let offset = h5.read_attr_f64(&d, "offset").unwrap_or(0.0);
    let unit = h5.read_attr_str(&d, "unit").unwrap_or_default();
    let mut samples = h5.read_f64_array(&data_path, MAX_ELEMENTS)?;
    if count >= 0 {
        let a = start.max(0) as usize;
        let b = a + count as usize;
        if b > samples.len() {
            return Err(format(format!(
                "{ts}: the tables reference samples {a}..{b}, the data hold {}",
                samples.len()
            )));
        }
        samples.truncate(b);
        samples.drain(..a);
    }
    if conversion != 1.0 || offset != 0.0 {
        for v in &mut samples {
            *v = super::stored::value(*v, conversion, offset);
        }
    }
    Ok((samples, rate, starting, si_unit(&unit).to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sources::nwb::table::{Column, ColumnData, Table, write_table};

    fn file_with(build: impl FnOnce(&H5File)) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.nwb");
        let h5 = H5File::create(&p).unwrap();
        build(&h5);
        h5.close().unwrap();
        (dir, p)
    }

    #[test]
    fn an_hdf5_file_that_is_not_nwb_is_named_as_such() {
        let (_d, p) = file_with(|h5| {
            let root = h5.root().unwrap();
            h5.attr_str(&root, "neurodata_type", "Something").unwrap();
        });
        let e = crate::sources::open_recording(&p).unwrap_err().to_string();
        assert!(e.contains("not NWB") && e.contains("\"Something\""), "{e}");
    }

    #[test]
    fn nwb_without_icephys_tables_says_what_is_missing() {
        let (_d, p) = file_with(|h5| {
            let root = h5.root().unwrap();
            h5.attr_str(&root, "neurodata_type", "NWBFile").unwrap();
        });
        let e = read_nwb(&p).unwrap_err().to_string();
        assert!(e.contains("without the icephys tables"), "{e}");
        assert!(e.contains("x.nwb"), "{e}");
    }

    #[test]
    fn a_ragged_index_past_its_values_is_refused() {
        let (_d, p) = file_with(|h5| {
            let g = h5.create_group("/t").unwrap();
            // A valid table, then its index overwritten to claim more values than exist.
            let t = Table::dynamic(
                "tab",
                "d",
                vec![Column::new(
                    "c",
                    "d",
                    ColumnData::RegionList {
                        table: "/t".into(),
                        rows: vec![vec![0, 1]],
                    },
                )],
            );
            write_table(h5, &g, "/t", &t, 0).unwrap();
            let tab = h5.group("/t/tab").unwrap();
            tab.unlink("c_index").unwrap();
            h5.dataset_array(&tab, "c_index", &[5u64]).unwrap();
        });
        let h5 = H5File::open(&p).unwrap();
        let format = |what: String| ReadError::Format {
            path: "x".into(),
            what,
        };
        let e = ragged(&h5, "/t/tab", "c", 10, &format)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("c_index row 0") && e.contains("past the 2 values"),
            "{e}"
        );
    }
}
