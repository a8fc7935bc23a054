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

/// Largest sample rate accepted, Hz.
const MAX_RATE_HZ: f64 = 1e6;
/// Most sweeps in a family.
const MAX_SWEEPS: usize = 10_000;

struct Ctx<'a> {
    origin: &'a str,
    line_starts: Vec<usize>,
}

impl Ctx<'_> {
    fn line(&self, offset: usize) -> usize {
        self.line_starts.partition_point(|&s| s <= offset)
    }
    fn column(&self, offset: usize) -> usize {
        let line = self.line(offset);
        offset - self.line_starts[line - 1] + 1
    }
    fn at(&self, offset: usize, table: &str) -> Box<Location> {
        Box::new(Location {
            origin: self.origin.to_string(),
            line: self.line(offset),
            table: table.to_string(),
        })
    }
}

fn type_name(v: &DeValue<'_>) -> &'static str {
    match v {
        DeValue::String(_) => "string",
        DeValue::Integer(_) => "integer",
        DeValue::Float(_) => "float",
        DeValue::Boolean(_) => "boolean",
        DeValue::Datetime(_) => "datetime",
        DeValue::Array(_) => "array",
        DeValue::Table(_) => "table",
    }
}

fn as_number(v: &DeValue<'_>) -> Option<f64> {
    match v {
        DeValue::Integer(i) => i64::from_str_radix(i.as_str(), i.radix())
            .ok()
            .map(|i| i as f64),
        DeValue::Float(f) => f.as_str().parse::<f64>().ok(),
        _ => None,
    }
}

/// A table's entries with their key offsets, in file order.
struct Entries<'a, 'i> {
    items: Vec<(&'a str, usize, &'a Spanned<DeValue<'i>>)>,
    table: String,
    offset: usize,
}

impl<'a, 'i> Entries<'a, 'i> {
    fn new(table: &'a DeTable<'i>, name: &str, offset: usize) -> Self {
        let mut items: Vec<_> = table
            .iter()
            .map(|(k, v)| (k.get_ref().as_ref(), k.span().start, v))
            .collect();
        items.sort_by_key(|(_, off, _)| *off);
        Entries {
            items,
            table: name.to_string(),
            offset,
        }
    }

    fn get(&self, key: &str) -> Option<(usize, &'a Spanned<DeValue<'i>>)> {
        self.items
            .iter()
            .find(|(k, _, _)| *k == key)
            .map(|(_, off, v)| (*off, *v))
    }

    fn number(&self, ctx: &Ctx<'_>, key: &str) -> Result<Option<(f64, usize)>, ProtocolError> {
        let Some((off, v)) = self.get(key) else {
            return Ok(None);
        };
        match as_number(v.get_ref()) {
            Some(x) => Ok(Some((x, off))),
            None => Err(ProtocolError::WrongType {
                at: ctx.at(off, &self.table),
                field: key.to_string(),
                found: type_name(v.get_ref()),
                expected: "a number",
            }),
        }
    }

    fn required_number(
        &self,
        ctx: &Ctx<'_>,
        key: &str,
        what: &str,
    ) -> Result<(f64, usize), ProtocolError> {
        self.number(ctx, key)?
            .ok_or_else(|| ProtocolError::MissingField {
                at: ctx.at(self.offset, &self.table),
                field: key.to_string(),
                expected: what.to_string(),
            })
    }

    fn string(&self, ctx: &Ctx<'_>, key: &str) -> Result<Option<(String, usize)>, ProtocolError> {
        let Some((off, v)) = self.get(key) else {
            return Ok(None);
        };
        match v.get_ref() {
            DeValue::String(s) => Ok(Some((s.to_string(), off))),
            other => Err(ProtocolError::WrongType {
                at: ctx.at(off, &self.table),
                field: key.to_string(),
                found: type_name(other),
                expected: "a string",
            }),
        }
    }

    fn integer(&self, ctx: &Ctx<'_>, key: &str) -> Result<Option<(i64, usize)>, ProtocolError> {
        let Some((off, v)) = self.get(key) else {
            return Ok(None);
        };
        let parsed = match v.get_ref() {
            DeValue::Integer(i) => i64::from_str_radix(i.as_str(), i.radix()).ok(),
            _ => None,
        };
        parsed
            .map(|i| Some((i, off)))
            .ok_or_else(|| ProtocolError::WrongType {
                at: ctx.at(off, &self.table),
                field: key.to_string(),
                found: type_name(v.get_ref()),
                expected: "an integer",
            })
    }

    /// Refuses keys not in `allowed`; a key in the other clamp's unit gets its own message.
    fn only(
        &self,
        ctx: &Ctx<'_>,
        allowed: &[String],
        clamp: Option<Clamp>,
    ) -> Result<(), ProtocolError> {
        for (key, off, _) in &self.items {
            if allowed.iter().any(|a| a == key) {
                continue;
            }
            if let Some(clamp) = clamp {
                let (mine, other) = (format!("_{}", clamp.suffix()), other_suffix(clamp));
                let swapped = key.replace(&other, &mine);
                if swapped != *key && allowed.contains(&swapped) {
                    return Err(ProtocolError::WrongClampUnit {
                        at: ctx.at(*off, &self.table),
                        key: key.to_string(),
                        clamp,
                        expected: swapped,
                    });
                }
            }
            return Err(ProtocolError::UnknownKey {
                at: ctx.at(*off, &self.table),
                key: key.to_string(),
                expected: allowed
                    .iter()
                    .map(|a| format!("`{a}`"))
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        Ok(())
    }
}

fn other_suffix(clamp: Clamp) -> String {
    match clamp {
        Clamp::Displacement => "_un".into(),
        Clamp::Force => "_um".into(),
    }
}

/// Unit-free name of a segment key (`to_um` → `to`), for sweep variation.
fn canonical(key: &str, clamp: Clamp) -> Option<&'static str> {
    let s = clamp.suffix();
    [
        (format!("to_{s}"), "to"),
        (format!("depth_{s}"), "depth"),
        (format!("amplitude_{s}"), "amplitude"),
        (format!("speed_{s}_per_s"), "speed"),
        ("duration_ms".to_string(), "duration_ms"),
        ("frequency_hz".to_string(), "frequency_hz"),
        ("cycles".to_string(), "cycles"),
    ]
    .into_iter()
    .find(|(k, _)| k == key)
    .map(|(_, c)| c)
}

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

/// A semantic problem with one field of one segment.
enum Issue {
    Duration(f64),
    Travel { value: f64, reach: f64 },
    Range { value: f64, expected: String },
}

fn check_segment(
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
            let span = super::sample::timeline(std::slice::from_ref(seg));
            let (hi, lo) = span.first().map_or((0.0, 0.0), |sp| (sp.peak, sp.trough));
            level(format!("amplitude_{s}"), amplitude, from + hi, from + lo)
        }
    }
}

fn validate(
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
        let spans = super::sample::timeline(&apply_vary(&protocol.segments, &family.vary, k));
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
