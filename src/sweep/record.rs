//! One row of a result table: named values in a fixed column order (JSON objects keep the
//! order they are written in, so the gathered CSV's columns read as the records do).

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Named values, in order. Serialized as a JSON object; read back in the same order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Record(pub Vec<(String, serde_json::Value)>);

impl Record {
    /// An empty record.
    pub fn new() -> Record {
        Record(Vec::new())
    }

    /// Appends `key = value` (any serializable value; one that does not serialize is null).
    pub fn push(&mut self, key: &str, value: impl Serialize) {
        self.0.push((
            key.to_string(),
            serde_json::to_value(value).unwrap_or(serde_json::Value::Null),
        ));
    }

    /// The value of `key`, if present.
    pub fn get(&self, key: &str) -> Option<&serde_json::Value> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }

    /// Nested objects spread into dotted keys (`predicted.peak_pa`), so every value is a
    /// scalar or an array: one CSV column per key.
    pub fn flattened(self) -> Record {
        fn spread(prefix: &str, v: serde_json::Value, out: &mut Vec<(String, serde_json::Value)>) {
            match v {
                serde_json::Value::Object(m) => {
                    for (k, v) in m {
                        spread(&format!("{prefix}.{k}"), v, out);
                    }
                }
                other => out.push((prefix.to_string(), other)),
            }
        }
        let mut out = Vec::with_capacity(self.0.len());
        for (k, v) in self.0 {
            spread(&k, v, &mut out);
        }
        Record(out)
    }
}

impl Serialize for Record {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for Record {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Record, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Record;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Record, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = a.next_entry::<String, serde_json::Value>()? {
                    out.push((k, v));
                }
                Ok(Record(out))
            }
        }
        d.deserialize_map(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_column_order_through_json_and_flattens_nested_objects() {
        let mut r = Record::new();
        r.push("zeta", 1.5);
        r.push("alpha", "a");
        r.push("nested", serde_json::json!({"b": 2, "a": [1, 2]}));
        let text = serde_json::to_string(&r).unwrap();
        assert_eq!(
            text,
            r#"{"zeta":1.5,"alpha":"a","nested":{"a":[1,2],"b":2}}"#
        );
        let back: Record = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
        let keys: Vec<String> = back.flattened().0.into_iter().map(|(k, _)| k).collect();
        assert_eq!(keys, ["zeta", "alpha", "nested.a", "nested.b"]);
    }
}
