//! The analyses an export stores, as DynamicTables of the `icephys` processing module:
//! QC per sweep and per series, the measured responses per stimulus, the predicted current
//! per sweep (its mean and SD as TimeSeries in the module, referenced from the table) and
//! the scene it was predicted with. Rows are gathered while sweeps are written (a few
//! numbers each) and the tables written at the end; each row points at its sweep (a row of
//! the SimultaneousRecordingsTable) or series (a row of the SequentialRecordingsTable).

use crate::analysis::{DetectedStimulus, QcRow, Response};
use crate::sources::nwb::layout::path;
use crate::sources::nwb::table::{Column, ColumnData, Table};

/// Name of the processing module that holds the analyses.
pub const MODULE: &str = "icephys";

/// What one sweep is called in the tables: cell, series, sweep (from 1, the export's
/// numbering) and its row of the SimultaneousRecordingsTable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SweepRef {
    /// Cell, from 1.
    pub cell: usize,
    /// Series within the cell, from 1.
    pub series: usize,
    /// Sweep within the series, from 1 (as in the input).
    pub sweep: usize,
    /// Row of the SimultaneousRecordingsTable.
    pub row: usize,
}

/// A predicted sweep: where its mean and SD TimeSeries are and what produced them.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictedRow {
    /// The sweep.
    pub at: SweepRef,
    /// Path of the mean TimeSeries, and its samples.
    pub mean: (String, usize),
    /// Path of the SD TimeSeries.
    pub sd: String,
    /// Drive that gave the depth (`command`, `photodiode`).
    pub drive: String,
    /// Realizations averaged.
    pub realizations: usize,
    /// Depth samples clamped to the library's range.
    pub clamped_samples: usize,
    /// Peak of the predicted mean current, pA (largest |value|, its sign kept).
    pub peak_pa: f64,
}

/// The rows gathered during an export.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Analyses {
    qc_sweeps: Vec<(SweepRef, QcRow)>,
    qc_series: Vec<(usize, QcRow)>,
    measured: Vec<(SweepRef, DetectedStimulus, Response, usize)>,
    predicted: Vec<PredictedRow>,
    scene: Option<(String, String, String)>,
}

fn opt(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

impl Analyses {
    /// A QC row of one sweep.
    pub fn qc_sweep(&mut self, at: SweepRef, row: QcRow) {
        self.qc_sweeps.push((at, row));
    }

    /// A QC row of a whole series (`sequential`: its row of the SequentialRecordingsTable).
    pub fn qc_series(&mut self, sequential: usize, row: QcRow) {
        self.qc_series.push((sequential, row));
    }

    /// The measured response to the `number`-th (from 1) stimulus of a sweep.
    pub fn measured(
        &mut self,
        at: SweepRef,
        stimulus: DetectedStimulus,
        response: Response,
        number: usize,
    ) {
        self.measured.push((at, stimulus, response, number));
    }

    /// A predicted sweep.
    pub fn predicted(&mut self, row: PredictedRow) {
        self.predicted.push(row);
    }

    /// The scene predictions were made with: its key, TOML and where it came from.
    pub fn set_scene(&mut self, key: String, toml: String, origin: String) {
        self.scene = Some((key, toml, origin));
    }

    /// Rows gathered: (QC sweep rows, QC series rows, measured responses, predicted sweeps).
    pub fn counts(&self) -> (usize, usize, usize, usize) {
        (
            self.qc_sweeps.len(),
            self.qc_series.len(),
            self.measured.len(),
            self.predicted.len(),
        )
    }

    /// The tables to write: those with rows (an empty table is left out), and the scene
    /// when there are predictions.
    pub fn tables(&self, qc: bool, measure: bool, predict: bool) -> Vec<Table> {
        let mut out = Vec::new();
        let sweep_cols = |refs: Vec<SweepRef>| {
            vec![
                Column::new(
                    "simultaneous_recording",
                    "The sweep: a row of /general/intracellular_ephys/simultaneous_recordings",
                    ColumnData::Region {
                        table: path::SIMULTANEOUS.into(),
                        rows: refs.iter().map(|r| r.row as i64).collect(),
                    },
                ),
                Column::new(
                    "cell",
                    "Cell, from 1 (electrode cell_id order)",
                    ColumnData::I64(refs.iter().map(|r| r.cell as i64).collect()),
                ),
                Column::new(
                    "series",
                    "Series within the cell, from 1",
                    ColumnData::I64(refs.iter().map(|r| r.series as i64).collect()),
                ),
                Column::new(
                    "sweep",
                    "Sweep within the series, from 1, as numbered in the input",
                    ColumnData::I64(refs.iter().map(|r| r.sweep as i64).collect()),
                ),
            ]
        };
        if qc {
            let rows = &self.qc_sweeps;
            let mut cols = sweep_cols(rows.iter().map(|(r, _)| *r).collect());
            cols.extend(qc_columns(rows.iter().map(|(_, q)| q)));
            let f =
                |g: fn(&QcRow) -> f64| ColumnData::F64(rows.iter().map(|(_, q)| g(q)).collect());
            cols.push(Column::new("baseline_from_ms", "Start of the baseline window the holding current was measured in, ms from the sweep start", f(|q| q.baseline.as_ref().map_or(f64::NAN, |b| b.from_ms))));
            cols.push(Column::new(
                "baseline_to_ms",
                "End of the baseline window, ms from the sweep start",
                f(|q| q.baseline.as_ref().map_or(f64::NAN, |b| b.to_ms)),
            ));
            out.push(Table::dynamic(
                "qc_sweeps",
                "wormtouch QC of each voltage-clamp sweep against the inclusion criteria \
                 (holding current at -60 mV no more negative than -10 pA, Rs below 210 MOhm, \
                 unless set otherwise): docs/nwb.md",
                cols,
            ));
            let rows = &self.qc_series;
            let mut cols = vec![
                Column::new(
                    "sequential_recording",
                    "The series: a row of /general/intracellular_ephys/sequential_recordings",
                    ColumnData::Region {
                        table: path::SEQUENTIAL.into(),
                        rows: rows.iter().map(|(s, _)| *s as i64).collect(),
                    },
                ),
                Column::new(
                    "cell",
                    "Cell, from 1",
                    ColumnData::I64(rows.iter().map(|(_, q)| q.cell as i64).collect()),
                ),
                Column::new(
                    "series",
                    "Series within the cell, from 1",
                    ColumnData::I64(rows.iter().map(|(_, q)| q.series as i64).collect()),
                ),
            ];
            cols.extend(qc_columns(rows.iter().map(|(_, q)| q)));
            out.push(Table::dynamic(
                "qc_series",
                "wormtouch QC summary of each series (holding current: the mean over its \
                 sweeps; a current-clamp series is not judged)",
                cols,
            ));
        }
        if measure {
            let rows = &self.measured;
            let mut cols = sweep_cols(rows.iter().map(|(r, ..)| *r).collect());
            let f = |g: &dyn Fn(&DetectedStimulus, &Response) -> f64| {
                ColumnData::F64(rows.iter().map(|(_, s, r, _)| g(s, r)).collect())
            };
            cols.push(Column::new(
                "stimulus",
                "Stimulus number within the sweep, from 1",
                ColumnData::I64(rows.iter().map(|r| r.3 as i64).collect()),
            ));
            cols.push(Column::new(
                "kind",
                "step, ramp, sine-onset or sine-offset",
                ColumnData::Text(
                    rows.iter()
                        .map(|(_, s, ..)| s.kind.name().to_string())
                        .collect(),
                ),
            ));
            cols.push(Column::new(
                "start_ms",
                "Start of the stimulus, ms from the sweep start",
                f(&|s, _| s.start_ms),
            ));
            cols.push(Column::new(
                "stop_ms",
                "End of the stimulus, ms from the sweep start",
                f(&|s, _| s.stop_ms),
            ));
            cols.push(Column::new(
                "size_um",
                "Size of the movement, um (positive: indenting)",
                f(&|s, _| s.size_um),
            ));
            cols.push(Column::new(
                "position_um",
                "Position after the movement, um",
                f(&|s, _| s.position_um),
            ));
            cols.push(Column::new(
                "velocity_um_per_s",
                "Size over duration, um/s",
                f(&|s, _| s.velocity_um_per_s),
            ));
            cols.push(Column::new(
                "detected",
                "Whether a peak above threshold was found",
                ColumnData::Bool(rows.iter().map(|(_, _, r, _)| r.detected).collect()),
            ));
            cols.push(Column::new("peak_pa", "Peak of the smoothed, leak-subtracted current, pA, sign kept (0 when not detected)", f(&|_, r| r.peak_pa)));
            cols.push(Column::new(
                "t_peak_ms",
                "Stimulus start to peak, ms (NaN: none)",
                f(&|s, r| r.peak_time_ms.map_or(f64::NAN, |t| t - s.start_ms)),
            ));
            cols.push(Column::new(
                "tau_act_ms",
                "Stimulus start to first half-maximum, ms (NaN: none)",
                f(&|_, r| opt(r.activation_ms)),
            ));
            cols.push(Column::new(
                "t_half_ms",
                "Peak to first fall to half, ms (NaN: none)",
                f(&|_, r| opt(r.decay_half_ms)),
            ));
            cols.push(Column::new(
                "tau_decay_ms",
                "Single-exponential decay time constant, ms (NaN: no converged fit)",
                f(&|_, r| {
                    r.decay_fit
                        .as_ref()
                        .filter(|d| d.converged)
                        .map_or(f64::NAN, |d| d.tau)
                }),
            ));
            cols.push(Column::new(
                "charge_pc",
                "Charge from the stimulus start to its end + 150 ms, pC",
                f(&|_, r| r.charge_pc),
            ));
            out.push(Table::dynamic(
                "measured_responses",
                "wormtouch measure: the lab's measurement of each stimulus' response \
                 (docs/measure.md)",
                cols,
            ));
        }
        if predict {
            let rows = &self.predicted;
            let mut cols = sweep_cols(rows.iter().map(|r| r.at).collect());
            cols.push(Column::new(
                "mean",
                "The predicted current's mean over realizations (a TimeSeries of this module)",
                ColumnData::TimeSeries(
                    rows.iter()
                        .map(|r| (0, r.mean.1 as i32, r.mean.0.clone()))
                        .collect(),
                ),
            ));
            cols.push(Column::new(
                "sd",
                "The SD across realizations (a TimeSeries of this module)",
                ColumnData::TimeSeries(
                    rows.iter()
                        .map(|r| (0, r.mean.1 as i32, r.sd.clone()))
                        .collect(),
                ),
            ));
            cols.push(Column::new(
                "drive",
                "What gave the model's depth: command or photodiode",
                ColumnData::Text(rows.iter().map(|r| r.drive.clone()).collect()),
            ));
            cols.push(Column::new(
                "realizations",
                "Realizations averaged",
                ColumnData::I64(rows.iter().map(|r| r.realizations as i64).collect()),
            ));
            cols.push(Column::new(
                "clamped_samples",
                "Depth samples clamped to the deformation library's range",
                ColumnData::I64(rows.iter().map(|r| r.clamped_samples as i64).collect()),
            ));
            cols.push(Column::new(
                "peak_pa",
                "Largest |mean current|, pA, sign kept",
                ColumnData::F64(rows.iter().map(|r| r.peak_pa).collect()),
            ));
            let key = self.scene.as_ref().map(|s| s.0.clone()).unwrap_or_default();
            cols.push(Column::new(
                "scene_key",
                "Key of the scene (a row of prediction_scene)",
                ColumnData::Text(rows.iter().map(|_| key.clone()).collect()),
            ));
            out.push(Table::dynamic(
                "predicted_currents",
                "The current predicted by the model of Sanzeni et al. 2019 for each sweep's \
                 stimulus (mean and SD over realizations)",
                cols,
            ));
            if let Some((key, toml, origin)) = self.scene.as_ref().filter(|_| !rows.is_empty()) {
                out.push(Table::dynamic(
                    "prediction_scene",
                    "The scene (mechanics, neuron, channels, rig) the predictions were made with",
                    vec![
                        Column::new(
                            "scene_key",
                            "SHA-256 of the scene's canonical JSON",
                            ColumnData::Text(vec![key.clone()]),
                        ),
                        Column::new(
                            "scene_toml",
                            "The scene with every default filled in, TOML",
                            ColumnData::Text(vec![toml.clone()]),
                        ),
                        Column::new(
                            "origin",
                            "Where the scene came from",
                            ColumnData::Text(vec![origin.clone()]),
                        ),
                    ],
                ));
            }
        }
        out.retain(|t| t.rows() > 0);
        out
    }
}

/// The QC columns shared by the sweep and series tables.
fn qc_columns<'a>(rows: impl Iterator<Item = &'a QcRow> + Clone) -> Vec<Column> {
    let f =
        |g: fn(&QcRow) -> Option<f64>| ColumnData::F64(rows.clone().map(|q| opt(g(q))).collect());
    let b = |g: fn(&QcRow) -> bool| ColumnData::Bool(rows.clone().map(g).collect());
    vec![
        Column::new(
            "holding_current_pa",
            "Holding current, pA (NaN: unknown)",
            f(|q| q.holding_current_pa),
        ),
        Column::new(
            "holding_potential_mv",
            "Holding potential, mV (NaN: unknown)",
            f(|q| q.holding_potential_mv),
        ),
        Column::new(
            "series_resistance_mohm",
            "Series resistance, MOhm (NaN: unknown)",
            f(|q| q.series_resistance_mohm),
        ),
        Column::new(
            "current_clamp",
            "Recorded in current clamp (the criteria do not apply)",
            b(|q| q.current_clamp),
        ),
        Column::new(
            "judged",
            "Whether the criteria were applied",
            b(|q| q.judged),
        ),
        Column::new(
            "pass",
            "Whether every criterion was checked and met",
            b(|q| q.pass),
        ),
        Column::new(
            "reasons",
            "Why not, reasons separated by '; ' (empty when passing)",
            ColumnData::Text(rows.map(|q| q.reasons.join("; ")).collect()),
        ),
    ]
}
