//! The semantic checks of a parsed protocol: each segment's durations, travel and ranges
//! against the rig, each error at the line of the key it concerns.

use super::*;

/// A semantic problem with one field of one segment.
pub(super) enum Issue {
    Duration(f64),
    Travel { value: f64, reach: f64 },
    Range { value: f64, expected: String },
}

pub(super) fn check_segment(
    seg: &Segment,
    from: f64,
    protocol: &Protocol,
    rig: &RigSettings,
) -> Result<(), (String, Issue)> {
    let s = protocol.clamp.suffix();
    let unit = protocol.clamp.unit();
    let displacement = protocol.clamp == Clamp::Displacement;
    let travel = rig.travel_um;
    let duration = |key: &str, v: f64| -> Result<(), (String, Issue)> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err((key.to_string(), Issue::Duration(v)))
        }
    };
    let level = |key: String, v: f64, reach: f64, low: f64| -> Result<(), (String, Issue)> {
        if !v.is_finite() {
            return Err((
                key,
                Issue::Range {
                    value: v,
                    expected: format!("a finite level in {unit}"),
                },
            ));
        }
        if displacement && reach > travel {
            return Err((key, Issue::Travel { value: v, reach }));
        }
        if low < 0.0 {
            let expected = if displacement {
                format!(
                    "0 ≤ depth ≤ {travel} µm (indentation from first contact; reaches {low} µm)"
                )
            } else {
                format!("a force ≥ 0 µN (the bead cannot pull; reaches {low} µN)")
            };
            return Err((key, Issue::Range { value: v, expected }));
        }
        Ok(())
    };
    match *seg {
        Segment::Hold {
            level: l,
            duration_ms,
        } => {
            if let Some(v) = l {
                level(format!("depth_{s}"), v, v, v)?;
            }
            duration("duration_ms", duration_ms)
        }
        Segment::Step { to, duration_ms } => {
            level(format!("to_{s}"), to, to, to)?;
            duration("duration_ms", duration_ms)
        }
        Segment::Ramp { to, pace } => {
            level(format!("to_{s}"), to, to, to)?;
            match pace {
                RampPace::Speed(v) => {
                    if v.is_finite() && v > 0.0 {
                        Ok(())
                    } else {
                        Err((
                            format!("speed_{s}_per_s"),
                            Issue::Range {
                                value: v,
                                expected: format!("a positive speed in {unit}/s"),
                            },
                        ))
                    }
                }
                RampPace::DurationMs(v) => duration("duration_ms", v),
            }
        }
        Segment::Sine {
            amplitude,
            frequency_hz,
            extent,
        } => {
            let nyquist = protocol.sample_rate_hz / 2.0;
            if !(frequency_hz.is_finite() && frequency_hz > 0.0 && frequency_hz < nyquist) {
                return Err((
                    "frequency_hz".into(),
                    Issue::Range {
                        value: frequency_hz,
                        expected: format!(
                            "0 < frequency_hz < {nyquist} Hz (half the {} Hz sample rate)",
                            protocol.sample_rate_hz
                        ),
                    },
                ));
            }
            match extent {
                SineExtent::Cycles(c) => {
                    if !(c.is_finite() && c > 0.0) {
                        return Err((
                            "cycles".into(),
                            Issue::Range {
                                value: c,
                                expected: "a positive number of cycles".into(),
                            },
                        ));
                    }
                }
                SineExtent::DurationMs(d) => duration("duration_ms", d)?,
            }
            if !(amplitude.is_finite() && amplitude >= 0.0) {
                return Err((
                    format!("amplitude_{s}"),
                    Issue::Range {
                        value: amplitude,
                        expected: format!("a zero-to-peak amplitude ≥ 0 {unit}"),
                    },
                ));
            }
            let span = crate::protocol::sample::timeline(std::slice::from_ref(seg));
            let (hi, lo) = span.first().map_or((0.0, 0.0), |sp| (sp.peak, sp.trough));
            level(format!("amplitude_{s}"), amplitude, from + hi, from + lo)
        }
    }
}

pub(super) fn validate(
    ctx: &Ctx<'_>,
    protocol: &Protocol,
    lines: &[SegmentLines],
    interval_line: usize,
    rig: &RigSettings,
) -> Result<(), ProtocolError> {
    let family = &protocol.sweeps;
    let mut longest_ms = 0.0_f64;
    let mut total_samples = 0.0;
    for k in 0..family.count {
        let spans =
            crate::protocol::sample::timeline(&apply_vary(&protocol.segments, &family.vary, k));
        for (i, span) in spans.iter().enumerate() {
            let seg = &span.segment;
            if let Err((field, issue)) = check_segment(seg, span.from, protocol, rig) {
                let table = format!("segment {} ({})", i + 1, seg.kind_name());
                // Point at the vary entry when a variation changed this field in this sweep.
                let varied = family.vary.iter().find(|v| {
                    v.segment == i + 1
                        && v.field == field
                        && (k > 0 || matches!(v.change, VaryChange::Values(_)))
                });
                let (line, table, sweep) = match varied {
                    Some(v) => (
                        v.line,
                        format!("[sweeps] vary → {table}"),
                        format!(" in sweep {}", k + 1),
                    ),
                    None => {
                        let l = &lines[i];
                        let line = l
                            .keys
                            .get(&field)
                            .copied()
                            .unwrap_or_else(|| ctx.line(l.table_offset));
                        (line, table, String::new())
                    }
                };
                let at = Box::new(Location {
                    origin: ctx.origin.to_string(),
                    line,
                    table,
                });
                return Err(match issue {
                    Issue::Duration(value) => ProtocolError::NegativeDuration {
                        at,
                        field,
                        value,
                        sweep,
                    },
                    Issue::Travel { value, reach } => ProtocolError::BeyondTravel {
                        at,
                        field,
                        value,
                        reach_um: reach,
                        travel_um: rig.travel_um,
                        sweep,
                    },
                    Issue::Range { value, expected } => ProtocolError::OutOfRange {
                        at,
                        field,
                        value,
                        expected,
                        sweep,
                    },
                });
            }
        }
        let t = spans.last().map_or(0.0, |sp| sp.end_ms);
        longest_ms = longest_ms.max(t);
        total_samples += t * 1e-3 * protocol.sample_rate_hz;
    }
    if total_samples > MAX_SAMPLES as f64 || !total_samples.is_finite() {
        return Err(ProtocolError::TooLarge {
            origin: ctx.origin.to_string(),
            samples: total_samples.round(),
            sweeps: family.count,
            sweep_ms: longest_ms,
            rate_hz: protocol.sample_rate_hz,
            max: MAX_SAMPLES,
        });
    }
    if family.count > 1 && family.interval_ms < longest_ms {
        return Err(ProtocolError::OutOfRange {
            at: Box::new(Location {
                origin: ctx.origin.to_string(),
                line: interval_line,
                table: "[sweeps]".into(),
            }),
            field: "interval_ms".into(),
            value: family.interval_ms,
            expected: format!("an interval ≥ the longest sweep ({longest_ms} ms), start to start"),
            sweep: String::new(),
        });
    }
    Ok(())
}
