//! TOML text → [`Protocol`], walking toml's spanned document so that every error, syntactic
//! or semantic, carries the line of the key it concerns.

use std::collections::BTreeMap;

use toml::Spanned;
use toml::de::{DeTable, DeValue};

use super::error::Location;
use super::{
    Clamp, MAX_SAMPLES, Protocol, ProtocolError, RampPace, Segment, SineExtent, SweepFamily, Vary,
    VaryChange,
};
use crate::rig::RigSettings;

mod check;
mod entries;

use check::validate;
use entries::{Ctx, Entries, as_number, canonical, other_suffix, type_name};

/// Largest sample rate accepted, Hz.
const MAX_RATE_HZ: f64 = 1e6;
/// Most sweeps in a family.
const MAX_SWEEPS: usize = 10_000;

/// Lines of each segment's keys, kept for semantic errors.
struct SegmentLines {
    table_offset: usize,
    keys: BTreeMap<String, usize>,
}

pub(crate) fn parse(
    text: &str,
    origin: &str,
    rig: &RigSettings,
) -> Result<Protocol, ProtocolError> {
    let mut line_starts = vec![0];
    line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
    let ctx = Ctx {
        origin,
        line_starts,
    };
    let doc = DeTable::parse(text).map_err(|e| {
        let off = e.span().map_or(0, |s| s.start);
        ProtocolError::Syntax {
            origin: origin.to_string(),
            line: ctx.line(off),
            column: ctx.column(off),
            message: e.message().trim().to_string(),
        }
    })?;
    let top = Entries::new(doc.get_ref(), "top level", 0);
    let allowed: Vec<String> = [
        "name",
        "description",
        "sample_rate_hz",
        "clamp",
        "segment",
        "sweeps",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    top.only(&ctx, &allowed, None)?;

    let name = top
        .string(&ctx, "name")?
        .map(|(s, _)| s)
        .unwrap_or_default();
    // `description` is free text for people; checked for type only.
    top.string(&ctx, "description")?;
    let clamp = match top.string(&ctx, "clamp")? {
        None => Clamp::Displacement,
        Some((s, off)) => match s.as_str() {
            "displacement" => Clamp::Displacement,
            "force" => Clamp::Force,
            _ => {
                return Err(ProtocolError::UnknownClamp {
                    at: ctx.at(off, "top level"),
                    found: s,
                });
            }
        },
    };
    let sample_rate_hz = match top.number(&ctx, "sample_rate_hz")? {
        None => 10_000.0,
        Some((v, off)) => {
            if !(v.is_finite() && v > 0.0 && v <= MAX_RATE_HZ) {
                return Err(ProtocolError::OutOfRange {
                    at: ctx.at(off, "top level"),
                    field: "sample_rate_hz".into(),
                    value: v,
                    expected: format!("0 < sample_rate_hz ≤ {MAX_RATE_HZ} Hz"),
                    sweep: String::new(),
                });
            }
            v
        }
    };

    // Segments.
    let Some((seg_off, seg_value)) = top.get("segment") else {
        return Err(ProtocolError::MissingField {
            at: ctx.at(0, "top level"),
            field: "segment".into(),
            expected: "at least one [[segment]] table".into(),
        });
    };
    let DeValue::Array(array) = seg_value.get_ref() else {
        return Err(ProtocolError::WrongType {
            at: ctx.at(seg_off, "top level"),
            field: "segment".into(),
            found: type_name(seg_value.get_ref()),
            expected: "an array of tables ([[segment]])",
        });
    };
    if array.is_empty() {
        return Err(ProtocolError::MissingField {
            at: ctx.at(seg_off, "top level"),
            field: "segment".into(),
            expected: "at least one [[segment]] table".into(),
        });
    }
    let mut segments = Vec::new();
    let mut lines = Vec::new();
    for (i, item) in array.iter().enumerate() {
        let (segment, seg_lines) = parse_segment(&ctx, i + 1, item, clamp)?;
        segments.push(segment);
        lines.push(seg_lines);
    }

    // Sweeps.
    let (sweeps, interval_line) = match top.get("sweeps") {
        None => (
            SweepFamily {
                count: 1,
                interval_ms: 0.0,
                vary: Vec::new(),
            },
            0,
        ),
        Some((off, value)) => parse_sweeps(&ctx, off, value, &segments, clamp)?,
    };

    let protocol = Protocol {
        name,
        origin: origin.to_string(),
        sample_rate_hz,
        clamp,
        segments,
        sweeps,
    };
    validate(&ctx, &protocol, &lines, interval_line, rig)?;
    Ok(protocol)
}

fn parse_segment(
    ctx: &Ctx<'_>,
    index: usize,
    item: &Spanned<DeValue<'_>>,
    clamp: Clamp,
) -> Result<(Segment, SegmentLines), ProtocolError> {
    let offset = item.span().start;
    let table_name = format!("segment {index}");
    let DeValue::Table(table) = item.get_ref() else {
        return Err(ProtocolError::WrongType {
            at: ctx.at(offset, &table_name),
            field: "segment".into(),
            found: type_name(item.get_ref()),
            expected: "a table",
        });
    };
    let first = Entries::new(table, &table_name, offset);
    let offset = first.items.first().map_or(offset, |(_, o, _)| *o);
    let first = Entries { offset, ..first };
    let Some((kind, kind_off)) = first.string(ctx, "kind")? else {
        return Err(ProtocolError::MissingField {
            at: ctx.at(offset, &table_name),
            field: "kind".into(),
            expected: "one of \"hold\", \"step\", \"ramp\", \"sine\"".into(),
        });
    };
    let name = format!("segment {index} ({kind})");
    let e = Entries {
        table: name.clone(),
        ..first
    };
    let s = clamp.suffix();
    let keys: Vec<String> = match kind.as_str() {
        "hold" => vec!["kind".into(), format!("depth_{s}"), "duration_ms".into()],
        "step" => vec!["kind".into(), format!("to_{s}"), "duration_ms".into()],
        "ramp" => vec![
            "kind".into(),
            format!("to_{s}"),
            format!("speed_{s}_per_s"),
            "duration_ms".into(),
        ],
        "sine" => vec![
            "kind".into(),
            format!("amplitude_{s}"),
            "frequency_hz".into(),
            "cycles".into(),
            "duration_ms".into(),
        ],
        _ => {
            return Err(ProtocolError::UnknownKind {
                at: ctx.at(kind_off, &table_name),
                found: kind,
            });
        }
    };
    e.only(ctx, &keys, Some(clamp))?;
    let unit = clamp.unit();
    let segment = match kind.as_str() {
        "hold" => Segment::Hold {
            level: e.number(ctx, &keys[1])?.map(|(v, _)| v),
            duration_ms: e
                .required_number(ctx, "duration_ms", "the hold's duration, ms")?
                .0,
        },
        "step" => Segment::Step {
            to: e
                .required_number(ctx, &keys[1], &format!("the level to step to, {unit}"))?
                .0,
            duration_ms: e
                .required_number(ctx, "duration_ms", "how long the step is held, ms")?
                .0,
        },
        "ramp" => {
            let to = e
                .required_number(ctx, &keys[1], &format!("the level to ramp to, {unit}"))?
                .0;
            let speed = e.number(ctx, &keys[2])?;
            let dur = e.number(ctx, "duration_ms")?;
            let pace = match (speed, dur) {
                (Some((v, _)), None) => RampPace::Speed(v),
                (None, Some((v, _))) => RampPace::DurationMs(v),
                (Some(_), Some((_, off))) => {
                    return Err(ProtocolError::Conflict {
                        at: ctx.at(off, &name),
                        field: keys[2].clone(),
                        other: "duration_ms".into(),
                    });
                }
                (None, None) => {
                    return Err(ProtocolError::MissingField {
                        at: ctx.at(offset, &name),
                        field: format!("{} or duration_ms", keys[2]),
                        expected: format!("the ramp's speed in {unit}/s, or its duration in ms"),
                    });
                }
            };
            Segment::Ramp { to, pace }
        }
        _ => {
            let amplitude = e
                .required_number(ctx, &keys[1], &format!("zero-to-peak amplitude, {unit}"))?
                .0;
            let frequency_hz = e.required_number(ctx, "frequency_hz", "frequency, Hz")?.0;
            let cycles = e.number(ctx, "cycles")?;
            let dur = e.number(ctx, "duration_ms")?;
            let extent = match (cycles, dur) {
                (Some((v, _)), None) => SineExtent::Cycles(v),
                (None, Some((v, _))) => SineExtent::DurationMs(v),
                (Some(_), Some((_, off))) => {
                    return Err(ProtocolError::Conflict {
                        at: ctx.at(off, &name),
                        field: "cycles".into(),
                        other: "duration_ms".into(),
                    });
                }
                (None, None) => {
                    return Err(ProtocolError::MissingField {
                        at: ctx.at(offset, &name),
                        field: "cycles or duration_ms".into(),
                        expected: "how long the sine lasts: a number of cycles, or ms".into(),
                    });
                }
            };
            Segment::Sine {
                amplitude,
                frequency_hz,
                extent,
            }
        }
    };
    let keys = e
        .items
        .iter()
        .map(|(k, off, _)| (k.to_string(), ctx.line(*off)))
        .collect();
    Ok((
        segment,
        SegmentLines {
            table_offset: offset,
            keys,
        },
    ))
}

fn parse_sweeps(
    ctx: &Ctx<'_>,
    offset: usize,
    value: &Spanned<DeValue<'_>>,
    segments: &[Segment],
    clamp: Clamp,
) -> Result<(SweepFamily, usize), ProtocolError> {
    let DeValue::Table(table) = value.get_ref() else {
        return Err(ProtocolError::WrongType {
            at: ctx.at(offset, "top level"),
            field: "sweeps".into(),
            found: type_name(value.get_ref()),
            expected: "a table ([sweeps])",
        });
    };
    let e = Entries::new(table, "[sweeps]", offset);
    let allowed: Vec<String> = ["count", "interval_ms", "vary"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    e.only(ctx, &allowed, None)?;
    let Some((count, count_off)) = e.integer(ctx, "count")? else {
        return Err(ProtocolError::MissingField {
            at: ctx.at(offset, "[sweeps]"),
            field: "count".into(),
            expected: "the number of sweeps".into(),
        });
    };
    if !(1..=MAX_SWEEPS as i64).contains(&count) {
        return Err(ProtocolError::OutOfRange {
            at: ctx.at(count_off, "[sweeps]"),
            field: "count".into(),
            value: count as f64,
            expected: format!("1 ≤ count ≤ {MAX_SWEEPS}"),
            sweep: String::new(),
        });
    }
    let count = count as usize;
    let interval_ms = match e.number(ctx, "interval_ms")? {
        Some((v, off)) => {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ProtocolError::NegativeDuration {
                    at: ctx.at(off, "[sweeps]"),
                    field: "interval_ms".into(),
                    value: v,
                    sweep: String::new(),
                });
            }
            v
        }
        None if count == 1 => 0.0,
        None => {
            return Err(ProtocolError::MissingField {
                at: ctx.at(offset, "[sweeps]"),
                field: "interval_ms".into(),
                expected: "the start-to-start interval between sweeps, ms".into(),
            });
        }
    };
    let mut vary = Vec::new();
    if let Some((voff, v)) = e.get("vary") {
        let tables: Vec<&Spanned<DeValue<'_>>> = match v.get_ref() {
            DeValue::Table(_) => vec![v],
            DeValue::Array(items) => items.iter().collect(),
            other => {
                return Err(ProtocolError::WrongType {
                    at: ctx.at(voff, "[sweeps]"),
                    field: "vary".into(),
                    found: type_name(other),
                    expected: "a table {segment, field, step} or an array of them",
                });
            }
        };
        for t in tables {
            vary.push(parse_vary(ctx, voff, t, segments, clamp, count)?);
        }
    }
    let interval_line = e
        .get("interval_ms")
        .map_or(ctx.line(offset), |(off, _)| ctx.line(off));
    Ok((
        SweepFamily {
            count,
            interval_ms,
            vary,
        },
        interval_line,
    ))
}

fn parse_vary(
    ctx: &Ctx<'_>,
    vary_off: usize,
    value: &Spanned<DeValue<'_>>,
    segments: &[Segment],
    clamp: Clamp,
    count: usize,
) -> Result<Vary, ProtocolError> {
    let offset = value.span().start.max(vary_off);
    let name = "[sweeps] vary";
    let DeValue::Table(table) = value.get_ref() else {
        return Err(ProtocolError::WrongType {
            at: ctx.at(offset, name),
            field: "vary".into(),
            found: type_name(value.get_ref()),
            expected: "a table {segment, field, step}",
        });
    };
    let e = Entries::new(table, name, offset);
    let allowed: Vec<String> = ["segment", "field", "step", "values"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    e.only(ctx, &allowed, None)?;
    let Some((seg, seg_off)) = e.integer(ctx, "segment")? else {
        return Err(ProtocolError::MissingField {
            at: ctx.at(offset, name),
            field: "segment".into(),
            expected: "the index of the varied segment, from 1".into(),
        });
    };
    if seg < 1 || seg as usize > segments.len() {
        return Err(ProtocolError::OutOfRange {
            at: ctx.at(seg_off, name),
            field: "segment".into(),
            value: seg as f64,
            expected: format!("a segment index from 1 to {}", segments.len()),
            sweep: String::new(),
        });
    }
    let seg = seg as usize;
    let Some((field, field_off)) = e.string(ctx, "field")? else {
        return Err(ProtocolError::MissingField {
            at: ctx.at(offset, name),
            field: "field".into(),
            expected: "the key of the varied field, e.g. \"to_um\"".into(),
        });
    };
    let target = &segments[seg - 1];
    let mut probe = target.clone();
    let ok = canonical(&field, clamp).is_some_and(|c| probe.field_mut(c).is_some());
    if !ok {
        let mine = format!("_{}", clamp.suffix());
        let swapped = field.replace(&other_suffix(clamp), &mine);
        if swapped != field && canonical(&swapped, clamp).is_some() {
            return Err(ProtocolError::WrongClampUnit {
                at: ctx.at(field_off, name),
                key: field,
                clamp,
                expected: swapped,
            });
        }
        let fields = variable_fields(target, clamp);
        return Err(ProtocolError::BadVary {
            at: ctx.at(field_off, name),
            message: format!(
                "segment {seg} is a {} with no field {field:?} to vary; its numeric fields are {}",
                target.kind_name(),
                fields.join(", ")
            ),
        });
    }
    let step = e.number(ctx, "step")?;
    let values = e.get("values");
    let change = match (step, values) {
        (Some((s, off)), None) => {
            if !s.is_finite() {
                return Err(ProtocolError::OutOfRange {
                    at: ctx.at(off, name),
                    field: "step".into(),
                    value: s,
                    expected: "a finite increment".into(),
                    sweep: String::new(),
                });
            }
            VaryChange::Step(s)
        }
        (None, Some((off, v))) => {
            let DeValue::Array(items) = v.get_ref() else {
                return Err(ProtocolError::WrongType {
                    at: ctx.at(off, name),
                    field: "values".into(),
                    found: type_name(v.get_ref()),
                    expected: "an array of numbers, one per sweep",
                });
            };
            let mut out = Vec::with_capacity(items.len());
            for item in items.iter() {
                match as_number(item.get_ref()) {
                    Some(x) => out.push(x),
                    None => {
                        return Err(ProtocolError::WrongType {
                            at: ctx.at(item.span().start, name),
                            field: "values".into(),
                            found: type_name(item.get_ref()),
                            expected: "a number",
                        });
                    }
                }
            }
            if out.len() != count {
                return Err(ProtocolError::BadVary {
                    at: ctx.at(off, name),
                    message: format!(
                        "values has {} entries; expected one per sweep ({count})",
                        out.len()
                    ),
                });
            }
            VaryChange::Values(out)
        }
        (Some(_), Some((off, _))) => {
            return Err(ProtocolError::Conflict {
                at: ctx.at(off, name),
                field: "step".into(),
                other: "values".into(),
            });
        }
        (None, None) => {
            return Err(ProtocolError::MissingField {
                at: ctx.at(offset, name),
                field: "step".into(),
                expected: "the increment per sweep (or `values`, one per sweep)".into(),
            });
        }
    };
    Ok(Vary {
        segment: seg,
        field,
        change,
        line: ctx.line(offset),
    })
}

fn variable_fields(segment: &Segment, clamp: Clamp) -> Vec<String> {
    let s = clamp.suffix();
    let candidates = [
        format!("depth_{s}"),
        format!("to_{s}"),
        format!("speed_{s}_per_s"),
        format!("amplitude_{s}"),
        "frequency_hz".to_string(),
        "cycles".to_string(),
        "duration_ms".to_string(),
    ];
    candidates
        .into_iter()
        .filter(|k| {
            let mut probe = segment.clone();
            canonical(k, clamp).is_some_and(|c| probe.field_mut(c).is_some())
        })
        .collect()
}

/// The segments of sweep `k` with the family's variation applied.
pub(crate) fn apply_vary(segments: &[Segment], vary: &[Vary], k: usize) -> Vec<Segment> {
    let mut out = segments.to_vec();
    for v in vary {
        let clamp_free =
            canonical(&v.field, Clamp::Displacement).or_else(|| canonical(&v.field, Clamp::Force));
        if let (Some(seg), Some(name)) = (out.get_mut(v.segment - 1), clamp_free)
            && let Some(x) = seg.field_mut(name)
        {
            match &v.change {
                VaryChange::Step(s) => *x += k as f64 * s,
                VaryChange::Values(vals) => {
                    if let Some(val) = vals.get(k) {
                        *x = *val;
                    }
                }
            }
        }
    }
    out
}
