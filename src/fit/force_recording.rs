//! A force–indentation series read from a recording: for each included sweep, the probe's
//! depth (the one stimulus path, [`crate::stimulus::sweep_stimulus`], as `predict` reads
//! it) and the force trace ([`TraceKind::Force`], unit N), one point per held step at its
//! steady-state plateau ([`super::plateau`]: the mean over the last half of each hold where
//! the depth is flat, depth and force counted from the rest before the first step).
//!
//! The points carry no `sd_un`: the scatter of a plateau's samples measures the
//! transducer's noise, not how far a point lies from the model (the worm, the contact and
//! the calibration vary between steps far more than the mean of thousands of samples), so
//! the fit estimates σ from the residuals (the F-form interval, docs/fit.md).

use serde::Serialize;

use super::data::ForceData;
use super::plateau::{Plateau, PlateauError, PlateauParams, SkippedHold, find_plateaus};
use crate::analysis::{Exclusions, SweepKey};
use crate::sources::{Recording, SeriesAddress, TraceKind};
use crate::stimulus::{Drive, RecordingRig, StimulusError, sweep_stimulus};

/// Where one point of a recorded series came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ForcePoint {
    /// The sweep, in words (`cell 1, series 2, sweep 3`).
    pub sweep: String,
    /// Cell, series and sweep, from 1.
    pub key: (usize, usize, usize),
    /// The plateau the point is (window, depth, force in N, its noise).
    pub plateau: Plateau,
}

/// A hold that gave no point, with its sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkippedPoint {
    /// The sweep, in words.
    pub sweep: String,
    /// The hold and why it was skipped.
    pub hold: SkippedHold,
}

/// The series read from a recording, and how.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedForce {
    /// The points, ready to fit (depth µm from first contact, force µN, no sd column).
    pub data: ForceData,
    /// Where each point came from, row for row with `data`.
    pub points: Vec<ForcePoint>,
    /// Holds that gave no point.
    pub skipped: Vec<SkippedPoint>,
    /// Sweeps that gave no point at all (excluded by the sidecar, or no held step), with
    /// the reason.
    pub left_out: Vec<(String, String)>,
    /// Where the depth came from, in words (the first sweep's).
    pub depth_source: String,
    /// The force trace's label (the first sweep's).
    pub force_trace: String,
}

/// Why a recording gives no force–indentation series.
#[derive(Debug, thiserror::Error)]
pub enum ForceRecordingError {
    /// The series asked for is not in the recording.
    #[error("{0}")]
    NoSeries(String),
    /// A sweep has no depth the model could be driven by.
    #[error(transparent)]
    Stimulus(#[from] StimulusError),
    /// A sweep has no force trace.
    #[error(
        "{at}: no force trace (traces: {traces}): name it in the rig profile's [rig.traces] \
         (force = {{ label = \"…\" }}) or with --trace force=N; a trace in N is taken by itself"
    )]
    NoForceTrace {
        /// Recording, cell, series and sweep.
        at: String,
        /// The traces the sweep has.
        traces: String,
    },
    /// The force trace is not in newtons.
    #[error("{at}: force trace {label:?} is in {unit:?}: expected N")]
    Unit {
        /// Recording, cell, series and sweep.
        at: String,
        /// The trace's label.
        label: String,
        /// Its unit.
        unit: String,
    },
    /// A sweep's traces cannot be read together.
    #[error("{at}: {why}")]
    Sweep {
        /// Recording, cell, series and sweep.
        at: String,
        /// What is wrong.
        why: String,
    },
    /// Every sweep of a series is excluded.
    #[error("{0}: every sweep is excluded (see the .exclude sidecar); nothing to fit")]
    AllExcluded(String),
    /// No included sweep has a held step.
    #[error("{what}: no held step found in any included sweep ({why})")]
    NoHeldStep {
        /// The recording and series.
        what: String,
        /// What the sweeps showed instead (the first few).
        why: String,
    },
}

impl ForceData {
    /// The force–indentation series of the included sweeps of each of `series` of
    /// `recording` (named `file` in messages): depth by `drive` on `rig`, force from the
    /// force trace, one point per held step by `params` (module docs). Sweeps the
    /// sidecar excludes, and sweeps without a held step, are listed in `left_out`.
    pub fn from_recording(
        recording: &Recording,
        file: &str,
        series: &[SeriesAddress],
        rig: &RecordingRig,
        drive: Drive,
        exclusions: &Exclusions,
        params: &PlateauParams,
    ) -> Result<RecordedForce, ForceRecordingError> {
        let mut out = RecordedForce {
            data: ForceData {
                source: String::new(),
                w_um: Vec::new(),
                force_un: Vec::new(),
                sd_un: None,
            },
            points: Vec::new(),
            skipped: Vec::new(),
            left_out: Vec::new(),
            depth_source: String::new(),
            force_trace: String::new(),
        };
        let mut names = Vec::new();
        let mut why_none = Vec::new();
        for address in series {
            let (cell, si) = (address.cell, address.series);
            names.push(format!("cell {cell}, series {si}"));
            let s = recording
                .series_at(*address)
                .map_err(|why| ForceRecordingError::NoSeries(format!("{file}: {why}")))?;
            let mut included = 0;
            for (wi, sweep) in s.sweeps.iter().enumerate() {
                let label = format!("cell {cell}, series {si}, sweep {}", wi + 1);
                let at = format!("{file}: {label}");
                let key = SweepKey {
                    cell,
                    series: si,
                    sweep: wi + 1,
                };
                if exclusions.is_excluded(cell, si, wi + 1) {
                    let reason = exclusions.reason(key).unwrap_or("excluded").to_string();
                    out.left_out.push((label, format!("excluded: {reason}")));
                    continue;
                }
                included += 1;
                let stim = sweep_stimulus(s, sweep, rig, drive, &at)?;
                let force = sweep.trace(TraceKind::Force).ok_or_else(|| {
                    ForceRecordingError::NoForceTrace {
                        at: at.clone(),
                        traces: crate::stimulus::trace_list(sweep),
                    }
                })?;
                if force.unit != "N" {
                    return Err(ForceRecordingError::Unit {
                        at,
                        label: force.label.clone(),
                        unit: force.unit.clone(),
                    });
                }
                if out.depth_source.is_empty() {
                    out.depth_source = stim.source.to_string();
                    out.force_trace = force.label.clone();
                }
                let bad = |why: String| ForceRecordingError::Sweep {
                    at: at.clone(),
                    why,
                };
                let rate = force.sample_rate_hz();
                if !(rate.is_finite() && rate > 0.0) {
                    return Err(bad(format!(
                        "force trace {:?}: sample rate {rate} Hz",
                        force.label
                    )));
                }
                if (rate - stim.sample_rate_hz).abs() > 1e-6 * rate {
                    return Err(bad(format!(
                        "the force is sampled at {rate} Hz and the depth at {} Hz: the \
                         plateaus need them sample for sample",
                        stim.sample_rate_hz
                    )));
                }
                if (force.t0_s - stim.t0_s).abs() > 0.5 / rate {
                    return Err(bad(format!(
                        "the force starts at {} s and the depth at {} s into the sweep: the \
                         plateaus need them sample for sample",
                        force.t0_s, stim.t0_s
                    )));
                }
                let gaps = sweep.gap_ranges(force);
                let found = match find_plateaus(&stim.depth_um, &force.samples, rate, &gaps, params)
                {
                    Ok(f) => f,
                    Err(e @ (PlateauError::NoMovement | PlateauError::NoRest { .. })) => {
                        why_none.push(format!("{label}: {e}"));
                        out.left_out.push((label, e.to_string()));
                        continue;
                    }
                    Err(e) => return Err(bad(e.to_string())),
                };
                if found.plateaus.is_empty() {
                    let reasons: Vec<String> = found
                        .skipped
                        .iter()
                        .map(|h| format!("hold {}: {}", h.hold, h.reason))
                        .collect();
                    let why = format!("no held step gave a point ({})", reasons.join("; "));
                    why_none.push(format!("{label}: {why}"));
                    out.left_out.push((label.clone(), why));
                }
                for hold in found.skipped {
                    out.skipped.push(SkippedPoint {
                        sweep: label.clone(),
                        hold,
                    });
                }
                for plateau in found.plateaus {
                    out.data.w_um.push(plateau.depth_um);
                    out.data.force_un.push(plateau.force_n * 1e6);
                    out.points.push(ForcePoint {
                        sweep: label.clone(),
                        key: (cell, si, wi + 1),
                        plateau,
                    });
                }
            }
            if included == 0 && !s.sweeps.is_empty() {
                return Err(ForceRecordingError::AllExcluded(format!(
                    "{file}: cell {cell}, series {si}"
                )));
            }
        }
        let what = format!("{file}: {}", names.join(" + "));
        if out.points.is_empty() {
            let why = if why_none.is_empty() {
                "the series has no sweeps".to_string()
            } else {
                let mut w: Vec<String> = why_none.iter().take(3).cloned().collect();
                if why_none.len() > 3 {
                    w.push(format!("and {} more", why_none.len() - 3));
                }
                w.join("; ")
            };
            return Err(ForceRecordingError::NoHeldStep { what, why });
        }
        out.data.source = format!("{what} (force trace {:?})", out.force_trace);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::path::PathBuf;

    use super::*;
    use crate::rig::RigSettings;
    use crate::sources::{AmplifierState, Group, Series, SourceFormat, Sweep, Trace};

    const RATE: f64 = 10_000.0;

    fn trace(label: &str, unit: &str, kind: TraceKind, samples: Vec<f64>) -> Trace {
        Trace {
            label: label.into(),
            unit: unit.into(),
            kind,
            sample_interval_s: 1.0 / RATE,
            t0_s: 0.0,
            samples,
        }
    }

    /// A sweep: 20 ms rest, a step to `w_um` held 100 ms, 20 ms back at rest; force
    /// 0.2 µN/µm plus a 30 nN offset. The command is an efference copy (not filtered).
    fn sweep(w_um: f64, force_unit: Option<&str>) -> Sweep {
        let rig = RigSettings::default();
        let mut depth = vec![0.0; 200];
        depth.extend(std::iter::repeat_n(w_um, 1000));
        depth.extend(std::iter::repeat_n(0.0, 200));
        let command: Vec<f64> = depth.iter().map(|d| d * rig.volts_per_um).collect();
        let force: Vec<f64> = depth.iter().map(|d| 2e-7 * d + 3e-8).collect();
        let mut traces = vec![trace("stim", "V", TraceKind::Command, command)];
        if let Some(u) = force_unit {
            traces.push(trace("Force", u, TraceKind::Force, force));
        }
        Sweep {
            label: "s".into(),
            start_s: 0.0,
            traces,
            rebuilt: vec![],
            gaps: vec![],
        }
    }

    fn recording(sweeps: Vec<Sweep>) -> Recording {
        Recording {
            path: "rec.mcap".into(),
            format: SourceFormat::Synthetic,
            groups: vec![Group {
                label: "cell".into(),
                series: vec![Series {
                    label: "steps".into(),
                    sweeps,
                    amplifier: AmplifierState::default(),
                    metadata: BTreeMap::new(),
                }],
            }],
            metadata: BTreeMap::new(),
            warnings: vec![],
        }
    }

    fn rig() -> RecordingRig {
        RecordingRig::plain(RigSettings {
            command_is_filtered: true,
            ..RigSettings::default()
        })
    }

    fn read(rec: &Recording, ex: &Exclusions) -> Result<RecordedForce, ForceRecordingError> {
        ForceData::from_recording(
            rec,
            "rec.mcap",
            &[SeriesAddress { cell: 1, series: 1 }],
            &rig(),
            Drive::Command,
            ex,
            &PlateauParams::default(),
        )
    }

    fn no_exclusions() -> Exclusions {
        Exclusions::empty(PathBuf::from("rec.mcap.exclude"))
    }

    #[test]
    fn one_point_per_sweep_named_by_its_sweep() {
        let rec = recording(vec![sweep(2.0, Some("N")), sweep(5.0, Some("N"))]);
        let r = read(&rec, &no_exclusions()).unwrap();
        assert_eq!(r.data.w_um.len(), 2);
        for (k, (w, f)) in [(2.0, 0.4), (5.0, 1.0)].into_iter().enumerate() {
            assert!((r.data.w_um[k] - w).abs() < 1e-12, "{:?}", r.data.w_um);
            assert!(
                (r.data.force_un[k] - f).abs() < 1e-9,
                "{:?}",
                r.data.force_un
            );
        }
        assert_eq!(r.points[1].sweep, "cell 1, series 1, sweep 2");
        assert_eq!(r.points[1].key, (1, 1, 2));
        assert!(r.data.sd_un.is_none());
        assert_eq!(r.force_trace, "Force");
        assert!(
            r.data.source.contains("rec.mcap: cell 1, series 1"),
            "{}",
            r.data.source
        );
        assert!(
            r.depth_source.contains("efference copy"),
            "{}",
            r.depth_source
        );
    }

    #[test]
    fn excluded_and_still_sweeps_are_left_out_and_named() {
        let mut still = sweep(0.0, Some("N"));
        still.label = "still".into();
        let rec = recording(vec![sweep(2.0, Some("N")), still, sweep(4.0, Some("N"))]);
        let ex = Exclusions::parse("1.1.3 # bead slipped\n", &PathBuf::from("rec.mcap.exclude"))
            .unwrap();
        let r = read(&rec, &ex).unwrap();
        assert_eq!(r.data.w_um.len(), 1);
        assert_eq!(r.left_out.len(), 2, "{:?}", r.left_out);
        assert!(
            r.left_out[0].1.contains("does not move"),
            "{:?}",
            r.left_out
        );
        assert!(r.left_out[1].1.contains("bead slipped"), "{:?}", r.left_out);
    }

    #[test]
    fn bad_recordings_say_what_is_missing() {
        let e = read(&recording(vec![sweep(2.0, None)]), &no_exclusions())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("rec.mcap: cell 1, series 1, sweep 1: no force trace"),
            "{e}"
        );
        assert!(e.contains("stim [V]"), "{e}");
        let e = read(&recording(vec![sweep(2.0, Some("V"))]), &no_exclusions())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("force trace \"Force\" is in \"V\": expected N"),
            "{e}"
        );
        let e = read(&recording(vec![sweep(0.0, Some("N"))]), &no_exclusions())
            .unwrap_err()
            .to_string();
        assert!(e.contains("no held step found"), "{e}");
        let ex = Exclusions::parse("1.1.1\n", &PathBuf::from("rec.mcap.exclude")).unwrap();
        let e = read(&recording(vec![sweep(2.0, Some("N"))]), &ex)
            .unwrap_err()
            .to_string();
        assert!(e.contains("every sweep is excluded"), "{e}");
    }
}
