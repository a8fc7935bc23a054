//! Walking toml's spanned document: the line and column of an offset ([`Ctx`]), a table's
//! entries in file order with typed getters whose errors carry the key's line ([`Entries`]),
//! and the unit-suffixed key names of a clamp.

use super::*;

pub(super) struct Ctx<'a> {
    pub(super) origin: &'a str,
    pub(super) line_starts: Vec<usize>,
}

impl Ctx<'_> {
    pub(super) fn line(&self, offset: usize) -> usize {
        self.line_starts.partition_point(|&s| s <= offset)
    }
    pub(super) fn column(&self, offset: usize) -> usize {
        let line = self.line(offset);
        offset - self.line_starts[line - 1] + 1
    }
    pub(super) fn at(&self, offset: usize, table: &str) -> Box<Location> {
        Box::new(Location {
            origin: self.origin.to_string(),
            line: self.line(offset),
            table: table.to_string(),
        })
    }
}

pub(super) fn type_name(v: &DeValue<'_>) -> &'static str {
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

pub(super) fn as_number(v: &DeValue<'_>) -> Option<f64> {
    match v {
        DeValue::Integer(i) => i64::from_str_radix(i.as_str(), i.radix())
            .ok()
            .map(|i| i as f64),
        DeValue::Float(f) => f.as_str().parse::<f64>().ok(),
        _ => None,
    }
}

/// A table's entries with their key offsets, in file order.
pub(super) struct Entries<'a, 'i> {
    pub(super) items: Vec<(&'a str, usize, &'a Spanned<DeValue<'i>>)>,
    pub(super) table: String,
    pub(super) offset: usize,
}

impl<'a, 'i> Entries<'a, 'i> {
    pub(super) fn new(table: &'a DeTable<'i>, name: &str, offset: usize) -> Self {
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

    pub(super) fn get(&self, key: &str) -> Option<(usize, &'a Spanned<DeValue<'i>>)> {
        self.items
            .iter()
            .find(|(k, _, _)| *k == key)
            .map(|(_, off, v)| (*off, *v))
    }

    pub(super) fn number(
        &self,
        ctx: &Ctx<'_>,
        key: &str,
    ) -> Result<Option<(f64, usize)>, ProtocolError> {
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

    pub(super) fn required_number(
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

    pub(super) fn string(
        &self,
        ctx: &Ctx<'_>,
        key: &str,
    ) -> Result<Option<(String, usize)>, ProtocolError> {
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

    pub(super) fn integer(
        &self,
        ctx: &Ctx<'_>,
        key: &str,
    ) -> Result<Option<(i64, usize)>, ProtocolError> {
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
    pub(super) fn only(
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

pub(super) fn other_suffix(clamp: Clamp) -> String {
    match clamp {
        Clamp::Displacement => "_un".into(),
        Clamp::Force => "_um".into(),
    }
}

/// Unit-free name of a segment key (`to_um` → `to`), for sweep variation.
pub(super) fn canonical(key: &str, clamp: Clamp) -> Option<&'static str> {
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
